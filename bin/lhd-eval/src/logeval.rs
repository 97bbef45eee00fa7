//! Scoring a recorded LCM log: the detectors' `TUNNEL_COLLISION` / `TRUCK_COLLISION` statuses
//! against the `SIM_TRUTH` recorded in the same log, matched by the status's `source_utime`.

use anyhow::{Context, Result, bail};
use lcm_codec::Message;
use lhd_app::log_input::LogInput;
use lhd_detection::State;
use lhd_msgs::channels::{SIM_TRUTH, TRUCK_COLLISION, TUNNEL_COLLISION};
use lhd_msgs::{CollisionStatus, SimTruth};
use serde::Serialize;
use std::path::Path;

use crate::config::{Detector, EvalConfig};
use crate::engine::FrameRec;
use crate::metrics::{DetectorStats, score};

/// A status is matched to the truth sample nearest its `source_utime` within this window.
const MATCH_WINDOW_US: i64 = 30_000;

#[derive(Debug, Serialize)]
struct LogReport {
    tool: &'static str,
    file: String,
    events: u64,
    skipped_bytes: u64,
    truth_samples: usize,
    undecodable: usize,
    unmatched: usize,
    definitions: &'static str,
    detectors: Vec<LogDet>,
}

#[derive(Debug, Serialize)]
struct LogDet {
    detector: Detector,
    collision_threshold: f64,
    #[serde(flatten)]
    stats: DetectorStats,
}

pub fn cmd_log(
    cfg: &EvalConfig,
    file: &Path,
    json: bool,
    out: Option<&Path>,
) -> Result<lhd_app::exit::Exit> {
    // Its errors name the file; damaged regions are reported as they are skipped.
    let mut log = LogInput::open(file)?;
    let mut truth: Vec<(i64, f64, f64)> = Vec::new();
    let mut statuses: Vec<(Detector, CollisionStatus)> = Vec::new();
    let mut undecodable = 0usize;
    while let Some(ev) = log.next_event()? {
        match ev.channel.as_str() {
            c if c == SIM_TRUTH => match SimTruth::decode(&ev.data) {
                Ok(m) => truth.push((m.utime, m.tunnel_distance, m.truck_distance)),
                Err(_) => undecodable += 1,
            },
            c if c == TUNNEL_COLLISION || c == TRUCK_COLLISION => {
                match CollisionStatus::decode(&ev.data) {
                    Ok(m) => {
                        let d = if c == TUNNEL_COLLISION {
                            Detector::Tunnel
                        } else {
                            Detector::Truck
                        };
                        statuses.push((d, m));
                    }
                    Err(_) => undecodable += 1,
                }
            }
            _ => {}
        }
    }
    if truth.is_empty() {
        bail!(
            "{} contains no decodable {SIM_TRUTH} messages: nothing to score against",
            file.display()
        );
    }
    truth.sort_by_key(|t| t.0);
    let t0 = truth[0].0;
    let mut unmatched = 0;
    let mut dets = Vec::new();
    for d in [Detector::Tunnel, Detector::Truck] {
        let mut recs = Vec::new();
        let mut thr = f64::NAN;
        for (_, m) in statuses.iter().filter(|(k, _)| *k == d) {
            let i = truth.partition_point(|t| t.0 < m.source_utime);
            let cand = [i.checked_sub(1), Some(i)]
                .into_iter()
                .flatten()
                .filter(|&j| j < truth.len())
                .min_by_key(|&j| (truth[j].0 - m.source_utime).abs());
            let Some(j) = cand.filter(|&j| (truth[j].0 - m.source_utime).abs() <= MATCH_WINDOW_US)
            else {
                unmatched += 1;
                continue;
            };
            thr = m.threshold;
            let state = State::from_i8(m.state).unwrap_or(State::Fault);
            recs.push(FrameRec {
                t: (m.source_utime - t0) as f64 / 1e6,
                truth: if d == Detector::Tunnel {
                    truth[j].1
                } else {
                    truth[j].2
                },
                by_class: Vec::new(),
                state,
                clearance: m.clearance,
                fault: (state == State::Fault).then(|| m.fault_reason.clone()),
            });
        }
        if recs.is_empty() {
            continue;
        }
        recs.sort_by(|a, b| a.t.total_cmp(&b.t));
        dets.push(LogDet {
            detector: d,
            collision_threshold: thr,
            stats: score(
                &file.display().to_string(),
                &recs,
                thr,
                cfg.run.error_below,
                &[],
            ),
        });
    }
    let rep = LogReport {
        tool: "lhd-eval log",
        file: file.display().to_string(),
        events: log.stats().events,
        skipped_bytes: log.stats().skipped_bytes,
        truth_samples: truth.len(),
        undecodable,
        unmatched,
        definitions: crate::report::DEFINITIONS,
        detectors: dets,
    };
    let text = serde_json::to_string_pretty(&rep)?;
    if let Some(p) = out {
        std::fs::write(p, format!("{text}\n"))
            .with_context(|| format!("cannot write {}", p.display()))?;
    }
    if json {
        println!("{text}");
    } else {
        println!(
            "{}: {} events, {} truth samples, {} undecodable, {} statuses without truth within {} ms",
            rep.file,
            rep.events,
            rep.truth_samples,
            rep.undecodable,
            rep.unmatched,
            MATCH_WINDOW_US / 1000
        );
        for d in &rep.detectors {
            let s = &d.stats;
            println!(
                "{:<7} frames {:>6}  truth alarms {:>5}  flagged {:>5}  missed {:>4}  fault@alarm {:>4}  false alarms {:>4} ({:.5}/frame)  warnings {:>5}  faults {:>5}  latency max {}",
                d.detector.name(),
                s.frames,
                s.truth_alarm_frames,
                s.flagged,
                s.missed,
                s.fault_in_alarm,
                s.false_alarms,
                s.false_alarm_rate,
                s.warnings,
                s.faults,
                s.latency_max.map_or("-".into(), |l| format!("{l:.2} s"))
            );
        }
        if rep.detectors.is_empty() {
            println!("no {TUNNEL_COLLISION} or {TRUCK_COLLISION} statuses matched the truth");
        }
    }
    Ok(lhd_app::exit::Exit::Ok)
}
