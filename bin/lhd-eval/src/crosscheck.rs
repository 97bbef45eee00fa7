//! `lhd-eval crosscheck`: the real programs against the in-process path, frame by frame.
//!
//! For each scenario: a private bus (a free multicast port); `tunnel-detector` and
//! `truck-detector` with the evaluation's detector files; `lidar-publisher` and `angle-publisher`
//! with its simulator file, `--once --start-utime U` (U a few seconds ahead, so everything runs
//! before the scenario starts); every `TUNNEL_COLLISION` and `TRUCK_COLLISION` recorded until the
//! scenario is over. Then the same scenario in-process: the feed of the same messages (stamps,
//! noise) from half a second before U, through the detectors' drivers, as `lhd-eval` runs.
//! The statuses are matched by `source_utime` over the scenario; a frame passes when both say
//! the same state and their clearances agree within the tolerance (both NaN in FAULT).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use lcm_codec::Message;
use lhd_msgs::CollisionStatus;
use lhd_msgs::channels::{TRUCK_COLLISION, TUNNEL_COLLISION};
use serde::Serialize;

use crate::config::{Detector, EvalConfig, Sources};
use crate::engine::{self, Variant, Work};
use crate::suite::RunSpec;

/// The outcome for one detector on one scenario.
#[derive(Debug, Clone, Default, Serialize)]
pub struct DetectorCheck {
    pub detector: &'static str,
    /// Statuses on samples of the scenario, live and in-process.
    pub live: usize,
    pub in_process: usize,
    /// Samples both judged.
    pub matched: usize,
    /// Of those, a different state.
    pub state_differs: usize,
    /// Of those, the same state but clearances further apart than the tolerance.
    pub clearance_differs: usize,
    /// Largest clearance difference over the matched samples, metres.
    pub max_clearance_diff: f64,
    /// Judged in-process but no live status (lost, or not judged).
    pub missing_live: usize,
    /// A live status the in-process path did not give.
    pub missing_in_process: usize,
    /// The first few disagreements, for the report.
    pub examples: Vec<String>,
}

impl DetectorCheck {
    /// Every input both paths judged agrees. A live status may be missing for an instant the
    /// live publishers skipped when the host fell behind (they skip rather than publish late);
    /// up to 5 % of the in-process statuses (at least 2) may be missing so, and are reported.
    pub fn passed(&self) -> bool {
        let allowed_missing = (self.in_process / 20).max(2);
        self.matched > 0
            && self.state_differs == 0
            && self.clearance_differs == 0
            && self.missing_live <= allowed_missing
            && self.missing_in_process == 0
    }
}

/// One scenario.
#[derive(Debug, Clone, Serialize)]
pub struct ScenarioCheck {
    pub scenario: String,
    pub start_utime: i64,
    pub detectors: Vec<DetectorCheck>,
}

/// (state, clearance) per source stamp.
type Verdicts = BTreeMap<i64, (i8, f64)>;

/// Statuses as received: (from the tunnel detector, payload).
type Inbox = std::rc::Rc<std::cell::RefCell<Vec<(bool, Vec<u8>)>>>;

fn sibling(name: &str) -> Result<PathBuf> {
    let exe = std::env::current_exe().context("cannot locate lhd-eval")?;
    let p = exe.parent().context("lhd-eval has no folder")?.join(name);
    if !p.is_file() {
        bail!(
            "{} not found next to lhd-eval: build every program (`cargo build --workspace --bins`)",
            p.display()
        );
    }
    Ok(p)
}

struct Programs(Vec<(String, Child)>);

impl Programs {
    fn spawn(&mut self, name: &str, args: &[String], log_dir: &Path) -> Result<()> {
        let log = std::fs::File::create(log_dir.join(format!("{name}.log")))
            .with_context(|| format!("cannot create the log of {name}"))?;
        let child = Command::new(sibling(name)?)
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .with_context(|| format!("cannot start {name}"))?;
        self.0.push((name.to_string(), child));
        Ok(())
    }

    /// Fails when a detector has exited, or a publisher with an error (with `--once` a
    /// publisher ends by itself after the scenario).
    fn check_running(&mut self, log_dir: &Path) -> Result<()> {
        for (name, c) in &mut self.0 {
            let publisher = name.ends_with("-publisher");
            if let Some(st) = c.try_wait()?
                && !(publisher && st.success())
            {
                let log = std::fs::read_to_string(log_dir.join(format!("{name}.log")))
                    .unwrap_or_default();
                bail!("{name} exited ({st}) during the cross-check:\n{log}");
            }
        }
        Ok(())
    }
}

impl Drop for Programs {
    fn drop(&mut self) {
        for (_, c) in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Runs the programs live on `spec` and records their statuses by source stamp.
fn live(
    spec: &RunSpec,
    src: &Sources,
    scenario_file: &Path,
    start_utime: i64,
    duration: f64,
    log_dir: &Path,
) -> Result<(Verdicts, Verdicts)> {
    let url = lcm::udpm::test_url();
    let mut progs = Programs(Vec::new());
    let s = |v: &str| v.to_string();
    for (name, config) in [
        ("tunnel-detector", &src.tunnel),
        ("truck-detector", &src.truck),
    ] {
        progs.spawn(
            name,
            &[
                s("--lcm-url"),
                url.clone(),
                s("--config"),
                config.display().to_string(),
            ],
            log_dir,
        )?;
    }
    let lcm = lcm::Lcm::new(Some(&url)).with_context(|| format!("LCM on {url}"))?;
    let got: Inbox = Default::default();
    let mut subs = Vec::new();
    for (tunnel, ch) in [(true, TUNNEL_COLLISION), (false, TRUCK_COLLISION)] {
        let g = got.clone();
        subs.push(lcm.subscribe(ch, move |m| g.borrow_mut().push((tunnel, m.data.to_vec())))?);
    }
    let mut publisher_args = vec![
        s("--lcm-url"),
        url.clone(),
        s("--config"),
        src.sim.0.display().to_string(),
        s("--scenario"),
        scenario_file.display().to_string(),
        s("--seed"),
        spec.seed.to_string(),
        s("--once"),
        s("--start-utime"),
        start_utime.to_string(),
    ];
    for kv in &spec.sim_set {
        publisher_args.push(s("--set"));
        publisher_args.push(kv.clone());
    }
    progs.spawn("angle-publisher", &publisher_args, log_dir)?;
    progs.spawn("lidar-publisher", &publisher_args, log_dir)?;
    let end = start_utime + (duration * 1e6).round() as i64 + 1_500_000;
    let mut last_check = Instant::now();
    while lhd_app::clock::now_utime() < end {
        lcm.handle_timeout(Duration::from_millis(50))?;
        if last_check.elapsed() > Duration::from_millis(500) {
            progs.check_running(log_dir)?;
            last_check = Instant::now();
        }
    }
    progs.check_running(log_dir)?;
    drop(progs);
    let (mut tunnel, mut truck) = (Verdicts::new(), Verdicts::new());
    for (is_tunnel, data) in got.borrow().iter() {
        let m = CollisionStatus::decode(data).context("a status that does not decode")?;
        if m.source_utime == 0 {
            continue;
        }
        let map = if *is_tunnel { &mut tunnel } else { &mut truck };
        // The first status of an input is its verdict; a later one with the same source stamp
        // is the watchdog's FAULT once the inputs stopped (after the publishers' end).
        map.entry(m.source_utime).or_insert((m.state, m.clearance));
    }
    Ok((tunnel, truck))
}

fn compare(
    detector: &'static str,
    live: &Verdicts,
    inproc: &Verdicts,
    span: (i64, i64),
    tolerance: f64,
) -> DetectorCheck {
    let within = |t: &i64| *t >= span.0 && *t <= span.1;
    let mut c = DetectorCheck {
        detector,
        live: live.keys().filter(|t| within(t)).count(),
        in_process: inproc.keys().filter(|t| within(t)).count(),
        ..DetectorCheck::default()
    };
    for (t, (state, clearance)) in inproc.iter().filter(|(t, _)| within(t)) {
        let Some((ls, lc)) = live.get(t) else {
            c.missing_live += 1;
            if c.examples.len() < 5 {
                c.examples
                    .push(format!("{detector} at U+{} us: no live status", t - span.0));
            }
            continue;
        };
        c.matched += 1;
        if ls != state {
            c.state_differs += 1;
            if c.examples.len() < 5 {
                c.examples.push(format!(
                    "{detector} at U+{} us: live state {ls} clearance {lc:.4}, in-process {state} {clearance:.4}",
                    t - span.0
                ));
            }
            continue;
        }
        let both_nan = lc.is_nan() && clearance.is_nan();
        let d = if both_nan {
            0.0
        } else {
            (lc - clearance).abs()
        };
        if d.is_nan() || d > tolerance {
            c.clearance_differs += 1;
            if c.examples.len() < 5 {
                c.examples.push(format!(
                    "{detector} at U+{} us: live clearance {lc:.5}, in-process {clearance:.5}",
                    t - span.0
                ));
            }
        }
        if d.is_finite() {
            c.max_clearance_diff = c.max_clearance_diff.max(d);
        }
    }
    c.missing_in_process = live
        .keys()
        .filter(|t| within(t) && !inproc.contains_key(t))
        .count();
    c
}

/// Runs the cross-check on `spec` (read from `scenario_file`).
pub fn check(
    spec: &RunSpec,
    scenario_file: &Path,
    src: &Sources,
    cfg: &EvalConfig,
    lead: f64,
    tolerance: f64,
) -> Result<ScenarioCheck> {
    let sim = engine::simulation(spec, src, &[])?;
    let duration = sim.duration();
    // Scenario time 0 a few seconds ahead, on the LiDAR's grid.
    let lp = sim.lidar_period_us();
    let ahead = lhd_app::clock::now_utime() + (lead * 1e6) as i64;
    let start = (ahead / lp + 1) * lp;
    let log_dir = tempfile::tempdir().context("a folder for the programs' logs")?;
    eprintln!(
        "crosscheck {}: the programs live, scenario time 0 at {start} ({lead} s ahead), {duration} s",
        spec.name
    );
    let (live_tunnel, live_truck) =
        live(spec, src, scenario_file, start, duration, log_dir.path())?;

    eprintln!("crosscheck {}: the same in-process", spec.name);
    let variant = Variant::build(
        "default",
        &[Detector::Tunnel, Detector::Truck],
        &Default::default(),
        src,
    )?;
    let work = Work {
        tunnel: true,
        truck: true,
        tooth: false,
    };
    let mut cfg = cfg.clone();
    cfg.run.start_utime = start;
    let outs = engine::judged(&sim, &cfg, &variant, work, start - 500_000)?;
    let span = (start, start + (duration * 1e6).round() as i64);
    let mut tunnel = Verdicts::new();
    for j in &outs.tunnel {
        if j.verdict.source_utime != 0 {
            tunnel.insert(j.verdict.source_utime, (j.status.state, j.status.clearance));
        }
    }
    let mut truck = Verdicts::new();
    for j in &outs.truck {
        if j.verdict.source_stamp_us != 0 {
            truck.insert(
                j.verdict.source_stamp_us,
                (j.status.state, j.status.clearance),
            );
        }
    }
    Ok(ScenarioCheck {
        scenario: spec.name.clone(),
        start_utime: start,
        detectors: vec![
            compare("tunnel", &live_tunnel, &tunnel, span, tolerance),
            compare("truck", &live_truck, &truck, span, tolerance),
        ],
    })
}

/// Prints the table of checks.
pub fn print(checks: &[ScenarioCheck]) {
    println!(
        "{:<26} {:<7} {:>6} {:>6} {:>7} {:>6} {:>6} {:>9} {:>6} {:>6}  result",
        "scenario",
        "det",
        "live",
        "inproc",
        "matched",
        "state",
        "clear",
        "max mm",
        "-live",
        "-inpr"
    );
    for s in checks {
        for d in &s.detectors {
            println!(
                "{:<26} {:<7} {:>6} {:>6} {:>7} {:>6} {:>6} {:>9.3} {:>6} {:>6}  {}",
                s.scenario,
                d.detector,
                d.live,
                d.in_process,
                d.matched,
                d.state_differs,
                d.clearance_differs,
                d.max_clearance_diff * 1e3,
                d.missing_live,
                d.missing_in_process,
                if d.passed() { "ok" } else { "DIFFERS" }
            );
            for e in &d.examples {
                println!("    {e}");
            }
        }
    }
}
