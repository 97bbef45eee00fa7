//! Listens to the detectors and the simulator's truth: the live view and the final summary.

use crate::config::Display;
use anyhow::Result;
use lhd_app::rate::RateMeter;
use lhd_msgs::{CollisionStatus, SimTruth, channels};
use std::cell::RefCell;
use std::collections::{BTreeMap, VecDeque};
use std::fmt::Write as _;
use std::io::{IsTerminal, Write};
use std::rc::Rc;
use std::time::{Duration, Instant};

const STATE_NAMES: [&str; 4] = ["CLEAR", "WARNING", "COLLISION", "FAULT"];

fn state_name(s: i8) -> &'static str {
    usize::try_from(s)
        .ok()
        .and_then(|i| STATE_NAMES.get(i))
        .copied()
        .unwrap_or("?")
}

/// What one detector channel did.
#[derive(Debug)]
struct DetectorStats {
    channel: String,
    last: Option<CollisionStatus>,
    last_rx: Instant,
    rate: RateMeter,
    by_state: [u64; 4],
    /// Statuses matched to a truth sample.
    judged: u64,
    /// Truth below the threshold.
    truth_alarms: u64,
    /// ... flagged COLLISION.
    caught: u64,
    /// ... reported CLEAR or WARNING.
    missed: u64,
    /// ... reported FAULT.
    faulted_in_alarm: u64,
    /// COLLISION while the truth was at or above the threshold.
    false_alarms: u64,
    /// |detected - true| clearance error, for statuses with a finite clearance.
    errors: Vec<f64>,
}

impl DetectorStats {
    fn new(channel: &str) -> Self {
        DetectorStats {
            channel: channel.to_string(),
            last: None,
            last_rx: Instant::now(),
            rate: RateMeter::new(Duration::from_secs(2)),
            by_state: [0; 4],
            judged: 0,
            truth_alarms: 0,
            caught: 0,
            missed: 0,
            faulted_in_alarm: 0,
            false_alarms: 0,
            errors: Vec::new(),
        }
    }
}

/// Everything the monitor heard.
#[derive(Debug)]
pub struct MonitorState {
    cfg: Display,
    detectors: BTreeMap<String, DetectorStats>,
    /// (utime, tunnel distance, truck distance), the last seconds of truth.
    truth: VecDeque<(i64, f64, f64)>,
    truth_count: u64,
    undecodable: u64,
}

impl MonitorState {
    fn on_status(&mut self, channel: &str, s: CollisionStatus) {
        let d = self
            .detectors
            .entry(channel.to_string())
            .or_insert_with(|| DetectorStats::new(channel));
        d.rate.tick();
        d.last_rx = Instant::now();
        if let Some(c) = usize::try_from(s.state)
            .ok()
            .and_then(|i| d.by_state.get_mut(i))
        {
            *c += 1;
        }
        let max_gap = (self.cfg.truth_match_s * 1e6) as i64;
        let truth = self
            .truth
            .iter()
            .min_by_key(|(t, _, _)| (t - s.source_utime).abs())
            .filter(|(t, _, _)| (t - s.source_utime).abs() <= max_gap)
            .map(|&(_, tunnel, truck)| if s.detector == "truck" { truck } else { tunnel });
        if let Some(true_d) = truth {
            d.judged += 1;
            let alarm = true_d < s.threshold;
            if alarm {
                d.truth_alarms += 1;
                match s.state {
                    CollisionStatus::COLLISION => d.caught += 1,
                    CollisionStatus::FAULT => d.faulted_in_alarm += 1,
                    _ => d.missed += 1,
                }
            } else if s.state == CollisionStatus::COLLISION {
                d.false_alarms += 1;
            }
            if s.clearance.is_finite() && true_d.is_finite() {
                d.errors.push(s.clearance - true_d);
            }
        }
        d.last = Some(s);
    }

    fn on_truth(&mut self, t: SimTruth) {
        self.truth_count += 1;
        self.truth
            .push_back((t.utime, t.tunnel_distance, t.truck_distance));
        while self.truth.len() > 2000 {
            self.truth.pop_front();
        }
    }

    /// Statuses that were CLEAR or WARNING while the truth was below the threshold.
    pub fn missed(&self) -> u64 {
        self.detectors.values().map(|d| d.missed).sum()
    }

    fn live_lines(&mut self) -> Vec<String> {
        let silent = Duration::from_secs_f64(self.cfg.silent_after_s);
        let mut lines = Vec::new();
        if self.detectors.is_empty() {
            lines.push("waiting for TUNNEL_COLLISION / TRUCK_COLLISION ...".to_string());
        }
        for d in self.detectors.values_mut() {
            let rate = d.rate.rate_hz();
            let mut line = format!("{:<17}", d.channel);
            match &d.last {
                Some(s) if d.last_rx.elapsed() < silent => {
                    let _ = write!(line, " {:<9}", state_name(s.state));
                    if s.clearance.is_finite() {
                        let _ = write!(line, " clearance {:>7.3} m", s.clearance);
                    } else {
                        line.push_str(" clearance     --- m");
                    }
                    let _ = write!(line, " {:>5.1} Hz", rate);
                    if !s.part.is_empty() {
                        let _ = write!(line, " {}", s.part);
                    }
                    if !s.fault_reason.is_empty() {
                        let _ = write!(line, " ({})", s.fault_reason);
                    }
                }
                _ => {
                    let _ = write!(
                        line,
                        " SILENT for {:.1} s",
                        d.last_rx.elapsed().as_secs_f64()
                    );
                }
            }
            lines.push(line);
        }
        if let Some(&(_, tunnel, truck)) = self.truth.back() {
            lines.push(format!(
                "truth             tunnel {tunnel:>7.3} m   truck {truck:>7.3} m"
            ));
        }
        lines
    }

    /// The end-of-run summary.
    pub fn summary(&self) -> String {
        let mut s = String::from("\n=== summary ===\n");
        if self.detectors.is_empty() {
            s.push_str("no detector status was received\n");
        }
        for d in self.detectors.values() {
            let total: u64 = d.by_state.iter().sum();
            let _ = writeln!(
                s,
                "{}: {} statuses (CLEAR {}, WARNING {}, COLLISION {}, FAULT {})",
                d.channel, total, d.by_state[0], d.by_state[1], d.by_state[2], d.by_state[3]
            );
            if self.truth_count == 0 {
                s.push_str("  no SIM_TRUTH: alarms cannot be checked against the truth\n");
                continue;
            }
            let _ = writeln!(
                s,
                "  against the truth ({} matched): {} truly below threshold -> {} COLLISION, {} missed, {} FAULT; {} false alarms",
                d.judged, d.truth_alarms, d.caught, d.missed, d.faulted_in_alarm, d.false_alarms
            );
            if !d.errors.is_empty() {
                let mut abs: Vec<f64> = d.errors.iter().map(|e| e.abs()).collect();
                abs.sort_by(f64::total_cmp);
                let mean = d.errors.iter().sum::<f64>() / d.errors.len() as f64;
                let p95 = abs[((abs.len() as f64 * 0.95) as usize).min(abs.len() - 1)];
                let _ = writeln!(
                    s,
                    "  clearance error detected - true: mean {:+.3} m, |p95| {:.3} m, |max| {:.3} m",
                    mean,
                    p95,
                    abs[abs.len() - 1]
                );
            }
        }
        if self.undecodable > 0 {
            let _ = writeln!(s, "undecodable messages: {}", self.undecodable);
        }
        s
    }
}

/// The subscriptions and the shared state.
pub struct Monitor {
    state: Rc<RefCell<MonitorState>>,
    _subs: Vec<lcm::Subscription>,
}

impl std::fmt::Debug for Monitor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Monitor").finish_non_exhaustive()
    }
}

impl Monitor {
    /// Subscribes to both detectors' statuses and the truth.
    pub fn subscribe(lcm: &lcm::Lcm, cfg: Display) -> Result<Monitor> {
        let state = Rc::new(RefCell::new(MonitorState {
            cfg,
            detectors: BTreeMap::new(),
            truth: VecDeque::new(),
            truth_count: 0,
            undecodable: 0,
        }));
        let mut subs = Vec::new();
        for ch in [channels::TUNNEL_COLLISION, channels::TRUCK_COLLISION] {
            let st = state.clone();
            subs.push(
                lcm.subscribe_msg::<CollisionStatus, _>(ch, move |channel, msg, _| {
                    let mut st = st.borrow_mut();
                    match msg {
                        Ok(m) => st.on_status(channel, m),
                        Err(_) => st.undecodable += 1,
                    }
                })?,
            );
        }
        let st = state.clone();
        subs.push(
            lcm.subscribe_msg::<SimTruth, _>(channels::SIM_TRUTH, move |_, msg, _| {
                let mut st = st.borrow_mut();
                match msg {
                    Ok(m) => st.on_truth(m),
                    Err(_) => st.undecodable += 1,
                }
            })?,
        );
        Ok(Monitor { state, _subs: subs })
    }

    /// The state heard so far.
    pub fn borrow(&self) -> std::cell::RefMut<'_, MonitorState> {
        self.state.borrow_mut()
    }
}

/// Prints the live lines: rewritten in place on a terminal, every few seconds otherwise.
#[derive(Debug)]
pub struct LiveView {
    every: Duration,
    last: Option<Instant>,
    tty: bool,
    printed: usize,
}

impl LiveView {
    /// A view refreshed every `refresh_s` seconds (5x slower when not on a terminal).
    pub fn new(refresh_s: f64) -> Self {
        let tty = std::io::stdout().is_terminal();
        let every = Duration::from_secs_f64(if tty { refresh_s } else { refresh_s * 5.0 });
        LiveView {
            every,
            last: None,
            tty,
            printed: 0,
        }
    }

    /// Prints when a refresh is due.
    pub fn maybe_print(&mut self, state: &mut MonitorState) {
        if self.last.is_some_and(|t| t.elapsed() < self.every) {
            return;
        }
        self.last = Some(Instant::now());
        let lines = state.live_lines();
        let mut out = std::io::stdout().lock();
        if self.tty {
            if self.printed > 0 {
                let _ = write!(out, "\x1b[{}A", self.printed);
            }
            for l in &lines {
                let _ = writeln!(out, "\x1b[2K{l}");
            }
            self.printed = lines.len();
        } else {
            for l in &lines {
                let _ = writeln!(out, "{l}");
            }
        }
        let _ = out.flush();
    }

    /// Ends the in-place block.
    pub fn finish(&mut self) {
        self.printed = 0;
    }
}
