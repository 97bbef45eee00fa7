//! The sensitivity report: the runs of generator files with `[[sweep]]` tables (each factor of
//! the world swept alone, the same draws at every level), scored per factor and level for the
//! default configuration (the first variant).

use anyhow::{Result, bail};
use serde::Serialize;

use crate::config::EvalConfig;
use crate::engine::RunOut;
use crate::report::{DetRow, SweepPoint};
use crate::suite::RunSpec;

/// One factor: its levels in the order the file gives them.
#[derive(Debug, Clone, Serialize)]
pub struct Factor {
    /// The factor's name (`blocky_step`).
    pub factor: String,
    /// The simulator key it sets (`scene.blocky.step_height`).
    pub key: String,
    /// Runs per level.
    pub runs: usize,
    /// Per level, the totals over its runs.
    pub levels: Vec<SweepPoint>,
}

impl Factor {
    /// The rows of `detector` at every level, when it had anything to say in the factor (an
    /// alarm to catch, a false alarm or a FAULT).
    pub fn rows_of(&self, detector: crate::config::Detector) -> Option<Vec<(&str, &DetRow)>> {
        let rows: Vec<(&str, &DetRow)> = self
            .levels
            .iter()
            .filter_map(|l| {
                l.detectors
                    .iter()
                    .find(|d| d.detector == detector)
                    .map(|d| (l.value.as_str(), d))
            })
            .collect();
        rows.iter()
            .any(|(_, d)| d.stats.truth_alarm_frames + d.stats.false_alarms + d.stats.faults > 0)
            .then_some(rows)
    }
}

/// A factor's levels, each with its runs.
type Levels = Vec<(String, Vec<RunOut>)>;

/// Every factor of the runs.
#[derive(Debug, Clone, Serialize)]
pub struct Sensitivity {
    pub tool: &'static str,
    /// The configuration judged (the first `[[variants]]` entry).
    pub variant: String,
    pub wall_s: f64,
    pub factors: Vec<Factor>,
}

impl Sensitivity {
    /// Groups `runs` (in the order of `specs`, which made them) by factor and level; runs
    /// outside a sweep are ignored. An error when no run belongs to a sweep.
    pub fn new(
        specs: &[RunSpec],
        runs: &[RunOut],
        variant: &str,
        cfg: &EvalConfig,
        wall_s: f64,
    ) -> Result<Sensitivity> {
        // (factor, key) -> level -> runs, each in first-seen order.
        let mut factors: Vec<(String, String, Levels)> = Vec::new();
        for (spec, run) in specs.iter().zip(runs) {
            let Some(s) = &spec.sweep else { continue };
            let f = match factors.iter().position(|f| f.0 == s.factor && f.1 == s.key) {
                Some(i) => &mut factors[i],
                None => {
                    factors.push((s.factor.clone(), s.key.clone(), Vec::new()));
                    factors.last_mut().expect("just pushed")
                }
            };
            match f.2.iter_mut().find(|l| l.0 == s.level) {
                Some(l) => l.1.push(run.clone()),
                None => f.2.push((s.level.clone(), vec![run.clone()])),
            }
        }
        if factors.is_empty() {
            bail!("no run belongs to a sweep: give generator files with [[sweep]] tables");
        }
        let factors = factors
            .into_iter()
            .map(|(factor, key, levels)| Factor {
                runs: levels.first().map_or(0, |l| l.1.len()),
                levels: levels
                    .iter()
                    .map(|(level, runs)| SweepPoint::new(level, runs, 0, cfg))
                    .collect(),
                factor,
                key,
            })
            .collect();
        Ok(Sensitivity {
            tool: "lhd-eval sensitivity",
            variant: variant.to_string(),
            wall_s,
            factors,
        })
    }

    pub fn print_table(&self) {
        println!(
            "sensitivity of the {} configuration: each factor swept alone, the same draws at every level",
            self.variant
        );
        println!(
            "{:<22} {:<26} {:<6} {:>5} {:>6} {:>6} {:>6} {:>5} {:>8} {:>6} {:>8}",
            "factor",
            "level",
            "det",
            "runs",
            "alarm",
            "missed",
            "f@al",
            "FA",
            "FA/clear",
            "FAULT",
            "FAULT/fr"
        );
        for f in &self.factors {
            for det in [
                crate::config::Detector::Tunnel,
                crate::config::Detector::Truck,
            ] {
                let Some(rows) = f.rows_of(det) else { continue };
                for (level, d) in rows {
                    let s = &d.stats;
                    println!(
                        "{:<22} {:<26} {:<6} {:>5} {:>6} {:>6} {:>6} {:>5} {:>8.4} {:>6} {:>8.4}",
                        f.factor,
                        level,
                        det.name(),
                        f.runs,
                        s.truth_alarm_frames,
                        s.missed,
                        s.fault_in_alarm,
                        s.false_alarms,
                        s.false_alarm_rate,
                        s.faults,
                        s.faults as f64 / s.frames.max(1) as f64
                    );
                }
            }
        }
        println!(
            "\n{} factors in {:.1} s wall time. missed and f@al (FAULT in alarm) count truth-alarm frames; \
FA/clear is per frame clear of every hazard; FAULT/fr per frame.",
            self.factors.len(),
            self.wall_s
        );
    }
}
