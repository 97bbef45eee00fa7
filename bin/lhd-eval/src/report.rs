//! Reports: per run and per group, as JSON and as readable tables.

use anyhow::Result;
use serde::Serialize;
use std::collections::BTreeMap;

use crate::config::{Detector, EvalConfig};
use crate::engine::{RunOut, Variant};
use crate::metrics::{DetectorStats, ToothStats, merge, score, tooth_stats};

#[derive(Debug, Clone, Serialize)]
pub struct DetRow {
    pub variant: String,
    pub detector: Detector,
    pub collision_threshold: f64,
    pub warning_distance: f64,
    #[serde(flatten)]
    pub stats: DetectorStats,
}

#[derive(Debug, Clone, Serialize)]
pub struct RunRow {
    pub name: String,
    pub group: String,
    pub seed: u64,
    pub duration_s: f64,
    pub wall_s: f64,
    pub tooth_tip: ToothStats,
    pub detectors: Vec<DetRow>,
}

#[derive(Debug, Clone, Serialize)]
pub struct GroupRow {
    pub group: String,
    pub runs: usize,
    pub tooth_tip: ToothStats,
    pub detectors: Vec<DetRow>,
}

#[derive(Debug, Clone, Serialize)]
pub struct VariantInfo {
    pub name: String,
    pub label: String,
    pub detectors: Vec<Detector>,
}

#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub tool: &'static str,
    pub definitions: &'static str,
    /// The configuration files judged (or "built-in defaults" when a file was missing).
    pub sources: BTreeMap<&'static str, String>,
    pub wall_s: f64,
    pub variants: Vec<VariantInfo>,
    /// Runs of named scenario files, in full.
    pub runs: Vec<RunRow>,
    /// Monte Carlo runs, one compact line each: name, seed, and per variant/detector
    /// (truth-alarm frames, missed, false alarms, faults, smallest true clearance).
    pub monte_carlo_runs: Vec<CompactRun>,
    pub groups: Vec<GroupRow>,
}

#[derive(Debug, Clone, Serialize)]
pub struct CompactRun {
    pub name: String,
    pub seed: u64,
    /// `variant/detector` -> [truth_alarm_frames, missed, false_alarms, faults, min_truth m].
    pub detectors: BTreeMap<String, (usize, usize, usize, usize, f64)>,
}

pub const DEFINITIONS: &str = "truth alarm: true clearance < collision threshold; flagged: truth alarm and COLLISION; \
missed: truth alarm and CLEAR or WARNING; fault_in_alarm: truth alarm and FAULT; false alarm: true clearance >= threshold \
and COLLISION; false_alarm_rate = false alarms / frames with true clearance >= threshold; false_alarms_far (FA+10): \
false alarms with true clearance >= threshold + 0.1 m; clearance_error = detected - true \
over non-FAULT frames with true clearance < run.error_below; true clearance: to the nearest class of [scoring] hazards \
the detector watches (tunnel: walls, roof, floor, pile; truck: truck), the other classes are working surfaces, reported per \
class (contact: true clearance to the class < threshold) and never scored as missed; latency: first truth-alarm frame of an episode to the first \
COLLISION in it, scenario seconds";

fn rows_for(r: &RunOut, variants: &[Variant], cfg: &EvalConfig) -> Vec<DetRow> {
    r.series
        .iter()
        .map(|s| DetRow::of(&variants[s.variant].name, &r.name, s, cfg))
        .collect()
}

impl DetRow {
    /// The score of series `s` of run `run`, as variant `variant`.
    fn of(variant: &str, run: &str, s: &crate::engine::Series, cfg: &EvalConfig) -> DetRow {
        DetRow {
            variant: variant.to_string(),
            detector: s.detector,
            collision_threshold: s.thresholds.collision,
            warning_distance: s.thresholds.warning,
            stats: score(
                run,
                &s.recs,
                s.thresholds.collision,
                cfg.run.error_below,
                &cfg.scoring.hazard_classes().unwrap_or_default(),
            ),
        }
    }
}

fn merge_rows(rows: &[&DetRow]) -> Vec<DetRow> {
    let mut by: BTreeMap<(String, Detector), Vec<&DetRow>> = BTreeMap::new();
    let mut order = Vec::new();
    for r in rows {
        let k = (r.variant.clone(), r.detector);
        if !by.contains_key(&k) {
            order.push(k.clone());
        }
        by.entry(k).or_default().push(r);
    }
    order
        .into_iter()
        .map(|k| {
            let v = &by[&k];
            let stats: Vec<&DetectorStats> = v.iter().map(|r| &r.stats).collect();
            DetRow {
                variant: k.0.clone(),
                detector: k.1,
                collision_threshold: v[0].collision_threshold,
                warning_distance: v[0].warning_distance,
                stats: merge(&stats),
            }
        })
        .collect()
}

impl Report {
    pub fn new(
        cfg: &EvalConfig,
        src: &crate::config::Sources,
        variants: &[Variant],
        runs: &[RunOut],
        wall_s: f64,
    ) -> Report {
        let rows: Vec<RunRow> = runs
            .iter()
            .map(|r| RunRow {
                name: r.name.clone(),
                group: r.group.clone(),
                seed: r.seed,
                duration_s: r.duration,
                wall_s: r.wall_s,
                tooth_tip: tooth_stats(&r.tooth),
                detectors: rows_for(r, variants, cfg),
            })
            .collect();
        let mut groups = Vec::new();
        let mut names: Vec<String> = Vec::new();
        for r in &rows {
            if !names.contains(&r.group) {
                names.push(r.group.clone());
            }
        }
        names.push("all".to_string());
        for g in names {
            let members: Vec<&RunRow> =
                rows.iter().filter(|r| g == "all" || r.group == g).collect();
            let det: Vec<&DetRow> = members.iter().flat_map(|r| r.detectors.iter()).collect();
            let tooth: Vec<_> = runs
                .iter()
                .filter(|r| g == "all" || r.group == g)
                .flat_map(|r| r.tooth.iter().copied())
                .collect();
            groups.push(GroupRow {
                group: g,
                runs: members.len(),
                tooth_tip: tooth_stats(&tooth),
                detectors: merge_rows(&det),
            });
        }
        let sources = BTreeMap::from([
            ("sim", src.sim.0.display().to_string()),
            ("tunnel_detector", src.tunnel.display().to_string()),
            ("truck_detector", src.truck.display().to_string()),
        ]);
        Report {
            tool: "lhd-eval",
            definitions: DEFINITIONS,
            sources,
            wall_s,
            variants: variants
                .iter()
                .map(|v| VariantInfo {
                    name: v.name.clone(),
                    label: v.label.clone(),
                    detectors: [
                        v.tunnel.as_ref().map(|_| Detector::Tunnel),
                        v.truck.as_ref().map(|_| Detector::Truck),
                    ]
                    .into_iter()
                    .flatten()
                    .collect(),
                })
                .collect(),
            monte_carlo_runs: rows
                .iter()
                .filter(|r| r.group != "scenario")
                .map(|r| CompactRun {
                    name: r.name.clone(),
                    seed: r.seed,
                    detectors: r
                        .detectors
                        .iter()
                        .map(|d| {
                            let s = &d.stats;
                            (
                                format!("{}/{}", d.variant, d.detector.name()),
                                (
                                    s.truth_alarm_frames,
                                    s.missed,
                                    s.false_alarms,
                                    s.faults,
                                    s.min_truth.unwrap_or(f64::NAN),
                                ),
                            )
                        })
                        .collect(),
                })
                .collect(),
            runs: rows.into_iter().filter(|r| r.group == "scenario").collect(),
            groups,
        }
    }

    pub fn to_json(&self) -> Result<serde_json::Value> {
        Ok(serde_json::to_value(self)?)
    }

    /// Misses of the default configuration (the first variant) over everything.
    pub fn default_missed(&self) -> usize {
        let first = self.variants.first().map(|v| v.name.as_str()).unwrap_or("");
        self.groups
            .iter()
            .filter(|g| g.group == "all")
            .flat_map(|g| g.detectors.iter())
            .filter(|d| d.variant == first)
            .map(|d| d.stats.missed)
            .sum()
    }

    pub fn print_table(&self) {
        println!("{}", header());
        for r in &self.runs {
            for d in &r.detectors {
                println!("{}", line(&r.name, d));
            }
        }
        for g in &self.groups {
            let name = format!("[{}: {} runs]", g.group, g.runs);
            for d in &g.detectors {
                println!("{}", line(&name, d));
            }
        }
        println!();
        print_classes(&self.groups);
        println!();
        println!(
            "tooth-tip error (cm), kinematics vs the simulator's true tooth tip, config/sim.toml sensors:"
        );
        println!(
            "{:<26} {:>24} {:>24} {:>24}",
            "run", "all mean/min/max", "static", "moving"
        );
        for r in &self.runs {
            println!("{}", tooth_line(&r.name, &r.tooth_tip));
        }
        for g in &self.groups {
            println!("{}", tooth_line(&format!("[{}]", g.group), &g.tooth_tip));
        }
        let misses: Vec<&DetRow> = self
            .groups
            .iter()
            .filter(|g| g.group == "all")
            .flat_map(|g| g.detectors.iter())
            .filter(|d| d.stats.missed > 0)
            .collect();
        for d in misses {
            println!();
            println!(
                "MISSED ({} {}): {} frames; worst true clearance {:.3} m; first examples:",
                d.detector.name(),
                d.variant,
                d.stats.missed,
                d.stats.worst_missed_truth.unwrap_or(f64::NAN)
            );
            for (run, t, truth, state, c) in &d.stats.missed_examples {
                println!("  {run} t={t:.2}s true {truth:.3} m, said {state} at {c:.3} m");
            }
        }
        println!(
            "\n{} runs in {:.1} s wall time. Definitions: {}",
            self.runs.len() + self.monte_carlo_runs.len(),
            self.wall_s,
            DEFINITIONS
        );
    }
}

fn f(x: Option<f64>, scale: f64, prec: usize) -> String {
    match x {
        Some(v) if v.is_finite() => format!("{:.*}", prec, v * scale),
        _ => "-".into(),
    }
}

fn header() -> String {
    format!(
        "{:<26} {:<6} {:<12} {:>6} {:>6} {:>6} {:>5} {:>5} {:>5} {:>8} {:>6} {:>5} {:>5} {:>20} {:>7} {:>7}",
        "run",
        "det",
        "variant",
        "frames",
        "alarm",
        "flag",
        "miss",
        "f@al",
        "FA",
        "FA/frame",
        "FA+10",
        "warn",
        "fault",
        "err cm mean/p95/max",
        "lat s",
        "min m"
    )
}

fn line(name: &str, d: &DetRow) -> String {
    let s = &d.stats;
    let e = &s.clearance_error;
    format!(
        "{:<26} {:<6} {:<12} {:>6} {:>6} {:>6} {:>5} {:>5} {:>5} {:>8.5} {:>6} {:>5} {:>5} {:>20} {:>7} {:>7}",
        name,
        d.detector.name(),
        d.variant,
        s.frames,
        s.truth_alarm_frames,
        s.flagged,
        s.missed,
        s.fault_in_alarm,
        s.false_alarms,
        s.false_alarm_rate,
        s.false_alarms_far,
        s.warnings,
        s.faults,
        format!(
            "{}/{}/{}",
            f(e.mean, 100.0, 1),
            f(e.p95_abs, 100.0, 1),
            f(e.max_abs, 100.0, 1)
        ),
        f(s.latency_max, 1.0, 2),
        f(s.min_truth, 1.0, 3),
    )
}

/// Per group and class: frames within the threshold of the class and what each detector said
/// (a working surface, `*`, is reported, never scored).
fn print_classes(groups: &[GroupRow]) {
    println!(
        "by class (* = working surface, not scored): frames within the collision threshold of the class"
    );
    println!(
        "{:<26} {:<6} {:<12} {:<9} {:>7} {:>6} {:>6} {:>10} {:>7}",
        "group", "det", "variant", "class", "contact", "COLL", "FAULT", "clear/warn", "min m"
    );
    for g in groups {
        for d in &g.detectors {
            for k in &d.stats.classes {
                println!(
                    "{:<26} {:<6} {:<12} {:<9} {:>7} {:>6} {:>6} {:>10} {:>7}",
                    format!("[{}]", g.group),
                    d.detector.name(),
                    d.variant,
                    format!("{}{}", k.class, if k.hazard { "" } else { "*" }),
                    k.contact_frames,
                    k.collision,
                    k.fault,
                    k.not_alarmed,
                    f(k.min_truth, 1.0, 3),
                );
            }
            if d.stats.false_alarms_at_work > 0 {
                println!(
                    "{:<26} {:<6} {:<12} false alarms at a working surface: {} of {}",
                    format!("[{}]", g.group),
                    d.detector.name(),
                    d.variant,
                    d.stats.false_alarms_at_work,
                    d.stats.false_alarms
                );
            }
        }
    }
}

fn tip(t: &crate::metrics::TipStats) -> String {
    format!(
        "{}/{}/{}",
        f(t.mean, 100.0, 2),
        f(t.min, 100.0, 2),
        f(t.max, 100.0, 2)
    )
}

fn tooth_line(name: &str, t: &ToothStats) -> String {
    format!(
        "{:<26} {:>24} {:>24} {:>24}",
        name,
        tip(&t.all),
        tip(&t.r#static),
        tip(&t.moving)
    )
}

/// One value of a sweep, totals over every run.
#[derive(Debug, Clone, Serialize)]
pub struct SweepPoint {
    pub value: String,
    pub detectors: Vec<DetRow>,
}

impl SweepPoint {
    pub fn new(value: &str, runs: &[RunOut], variant: usize, cfg: &EvalConfig) -> SweepPoint {
        let mut rows = Vec::new();
        for r in runs {
            for s in r.series.iter().filter(|s| s.variant == variant) {
                rows.push(DetRow::of(value, &r.name, s, cfg));
            }
        }
        let refs: Vec<&DetRow> = rows.iter().collect();
        SweepPoint {
            value: value.to_string(),
            detectors: merge_rows(&refs),
        }
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct Sweep {
    pub param: String,
    pub runs: usize,
    pub wall_s: f64,
    pub points: Vec<SweepPoint>,
}

impl Sweep {
    pub fn print_table(&self) {
        println!(
            "sweep of {} over {} runs ({:.1} s)",
            self.param, self.runs, self.wall_s
        );
        println!("{}", header());
        for p in &self.points {
            for d in &p.detectors {
                println!(
                    "{}",
                    line(&format!("{}={}", short(&self.param), p.value), d)
                );
            }
        }
    }
}

fn short(p: &str) -> &str {
    p.rsplit(['.', ':']).next().unwrap_or(p)
}

/// Tooth-tip error under one inclinometer profile.
#[derive(Debug, Clone, Serialize)]
pub struct ToothProfile {
    pub profile: String,
    pub overrides: Vec<String>,
    pub total: ToothStats,
    pub runs: Vec<(String, ToothStats)>,
}

impl ToothProfile {
    pub fn new(name: &str, set: &[String], runs: &[RunOut]) -> ToothProfile {
        let all: Vec<_> = runs.iter().flat_map(|r| r.tooth.iter().copied()).collect();
        ToothProfile {
            profile: name.to_string(),
            overrides: set.to_vec(),
            total: tooth_stats(&all),
            runs: runs
                .iter()
                .map(|r| (r.name.clone(), tooth_stats(&r.tooth)))
                .collect(),
        }
    }
}

pub fn print_tooth(rows: &[ToothProfile]) {
    println!(
        "tooth-tip error (cm): |kinematics(inclinometers) - true tooth tip|, every 50 Hz sample"
    );
    println!("paper: mean 1.41, min 0, max 2.52");
    println!(
        "{:<12} {:<22} {:>24} {:>24} {:>24} {:>6}",
        "profile", "run", "all mean/min/max", "static", "moving", "rej"
    );
    for p in rows {
        for (name, t) in &p.runs {
            println!("{:<12} {}", p.profile, tooth_line_r(name, t));
        }
        println!("{:<12} {}", p.profile, tooth_line_r("[total]", &p.total));
    }
}

fn tooth_line_r(name: &str, t: &ToothStats) -> String {
    format!(
        "{:<22} {:>24} {:>24} {:>24} {:>6}",
        name,
        tip(&t.all),
        tip(&t.r#static),
        tip(&t.moving),
        t.rejected
    )
}
