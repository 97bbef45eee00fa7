//! Scores: what each detector said against the truth (definitions in `config/eval.toml`).

use lhd_detection::State;
use lhd_sim::scene::Class;
use serde::Serialize;

use crate::engine::{FrameRec, ToothRec};

/// Summary of a sample of numbers (NaN-free); all fields `None` when empty.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct ErrStats {
    /// Number of values.
    pub n: usize,
    /// Mean of the signed values, m.
    pub mean: Option<f64>,
    /// 95th percentile of the absolute values, m.
    pub p95_abs: Option<f64>,
    /// Largest absolute value, m.
    pub max_abs: Option<f64>,
    /// Largest signed value (detected above true: the optimistic side), m.
    pub max_over: Option<f64>,
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    // Nearest rank.
    let rank = ((p / 100.0) * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

impl ErrStats {
    pub fn of(values: &[f64]) -> Self {
        if values.is_empty() {
            return ErrStats::default();
        }
        let mut abs: Vec<f64> = values.iter().map(|v| v.abs()).collect();
        abs.sort_by(f64::total_cmp);
        ErrStats {
            n: values.len(),
            mean: Some(values.iter().sum::<f64>() / values.len() as f64),
            p95_abs: Some(percentile(&abs, 95.0)),
            max_abs: abs.last().copied(),
            max_over: values.iter().copied().max_by(f64::total_cmp),
        }
    }
}

/// The score of one detector over a set of frames.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct DetectorStats {
    /// Inputs judged (LiDAR frames or inclinometer samples).
    pub frames: usize,
    /// Frames whose true clearance is below the collision threshold.
    pub truth_alarm_frames: usize,
    /// ... of which the detector called COLLISION.
    pub flagged: usize,
    /// ... of which it called CLEAR or WARNING.
    pub missed: usize,
    /// ... of which it called FAULT.
    pub fault_in_alarm: usize,
    /// Frames with true clearance >= threshold that it called COLLISION.
    pub false_alarms: usize,
    /// false_alarms / frames with true clearance >= threshold.
    pub false_alarm_rate: f64,
    /// False alarms whose true clearance is at least [`FAR`] above the threshold: not a
    /// near-threshold call but a wrong one.
    pub false_alarms_far: usize,
    /// WARNING verdicts.
    pub warnings: usize,
    /// FAULT verdicts.
    pub faults: usize,
    /// The most common fault reasons with counts.
    pub fault_reasons: Vec<(String, usize)>,
    /// Detected minus true clearance over non-FAULT frames with true clearance below `error_below`.
    pub clearance_error: ErrStats,
    /// Maximal runs of truth-alarm frames.
    pub alarm_episodes: usize,
    /// ... with a COLLISION inside.
    pub caught_episodes: usize,
    /// Mean alarm latency over caught episodes, s.
    pub latency_mean: Option<f64>,
    /// Largest alarm latency, s.
    pub latency_max: Option<f64>,
    /// Smallest true clearance, m.
    pub min_truth: Option<f64>,
    /// Smallest true clearance among missed frames (how bad the worst miss is), m.
    pub worst_missed_truth: Option<f64>,
    /// Up to 10 missed frames: (run, time s, true clearance m, verdict, reported clearance m).
    pub missed_examples: Vec<(String, f64, f64, String, f64)>,
    /// Up to 10 false alarms: (run, time s, true clearance m, reported clearance m).
    pub false_alarm_examples: Vec<(String, f64, f64, f64)>,
    /// False alarms on frames where a working surface (a class not in `[scoring] hazards`, e.g.
    /// the pile being dug) was within the threshold: what the detector cannot tell from a hazard.
    pub false_alarms_at_work: usize,
    /// Per class watched: frames within the threshold of it and what the detector said.
    pub classes: Vec<ClassStats>,
    /// Every alarm latency, s (for merging).
    #[serde(skip)]
    pub latencies: Vec<f64>,
    /// Every clearance error, m (for merging).
    #[serde(skip)]
    pub errors: Vec<f64>,
}

/// Frames within the collision threshold of one class, and the detector's verdicts on them.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct ClassStats {
    /// The class (`walls`, `pile`, ...).
    pub class: String,
    /// A hazard (scored) or a working surface (reported only).
    pub hazard: bool,
    /// Frames whose true clearance to this class is below the threshold.
    pub contact_frames: usize,
    /// ... of which the detector called COLLISION.
    pub collision: usize,
    /// ... FAULT.
    pub fault: usize,
    /// ... CLEAR or WARNING (for a hazard: missed).
    pub not_alarmed: usize,
    /// Smallest true clearance to this class, m.
    pub min_truth: Option<f64>,
}

impl ClassStats {
    fn add(&mut self, o: &ClassStats) {
        self.contact_frames += o.contact_frames;
        self.collision += o.collision;
        self.fault += o.fault;
        self.not_alarmed += o.not_alarmed;
        self.min_truth = min_opt(self.min_truth, o.min_truth);
    }
}

fn min_opt(a: Option<f64>, b: Option<f64>) -> Option<f64> {
    match (a, b) {
        (Some(x), Some(y)) => Some(x.min(y)),
        (x, None) => x,
        (None, y) => y,
    }
}

/// How far above the threshold a false alarm's true clearance must be to count as far (metres).
pub const FAR: f64 = 0.1;

/// Scores one series against its hazard truth (`FrameRec::truth`), and per class
/// (`FrameRec::by_class`, `hazards` naming the scored ones). `run` names the run in the examples.
pub fn score(
    run: &str,
    recs: &[FrameRec],
    collision: f64,
    error_below: f64,
    hazards: &[Class],
) -> DetectorStats {
    let mut s = DetectorStats {
        frames: recs.len(),
        ..Default::default()
    };
    for r in recs {
        for &(c, d) in &r.by_class {
            let i = match s.classes.iter().position(|k| k.class == c.name()) {
                Some(i) => i,
                None => {
                    s.classes.push(ClassStats {
                        class: c.name().to_string(),
                        hazard: hazards.contains(&c),
                        ..Default::default()
                    });
                    s.classes.len() - 1
                }
            };
            let k = &mut s.classes[i];
            k.min_truth = min_opt(k.min_truth, Some(d));
            if d < collision {
                k.contact_frames += 1;
                match r.state {
                    State::Collision => k.collision += 1,
                    State::Fault => k.fault += 1,
                    State::Clear | State::Warning => k.not_alarmed += 1,
                }
            }
        }
    }
    let mut errs = Vec::new();
    let mut clear_truth = 0usize;
    let mut reasons: std::collections::BTreeMap<String, usize> = Default::default();
    let mut latencies = Vec::new();
    let mut episode: Option<(f64, bool)> = None; // (start, caught)
    for r in recs {
        let alarm = r.truth < collision;
        s.min_truth = Some(s.min_truth.map_or(r.truth, |m: f64| m.min(r.truth)));
        match r.state {
            State::Warning => s.warnings += 1,
            State::Fault => {
                s.faults += 1;
                let key = r.fault.clone().unwrap_or_default();
                // Group reasons by their text before any number.
                let key = key
                    .split(|c: char| c.is_ascii_digit())
                    .next()
                    .unwrap_or("")
                    .trim()
                    .to_string();
                *reasons.entry(key).or_default() += 1;
            }
            _ => {}
        }
        if r.state != State::Fault && r.truth < error_below && r.clearance.is_finite() {
            errs.push(r.clearance - r.truth);
        }
        if alarm {
            s.truth_alarm_frames += 1;
            match r.state {
                State::Collision => s.flagged += 1,
                State::Fault => s.fault_in_alarm += 1,
                State::Clear | State::Warning => {
                    s.missed += 1;
                    s.worst_missed_truth = Some(
                        s.worst_missed_truth
                            .map_or(r.truth, |m: f64| m.min(r.truth)),
                    );
                    if s.missed_examples.len() < 10 {
                        s.missed_examples.push((
                            run.to_string(),
                            r.t,
                            r.truth,
                            r.state.name().to_string(),
                            r.clearance,
                        ));
                    }
                }
            }
            let ep = episode.get_or_insert((r.t, false));
            if r.state == State::Collision && !ep.1 {
                ep.1 = true;
                latencies.push(r.t - ep.0);
            }
        } else {
            clear_truth += 1;
            if r.state == State::Collision {
                s.false_alarms += 1;
                if r.by_class
                    .iter()
                    .any(|&(c, d)| d < collision && !hazards.contains(&c))
                {
                    s.false_alarms_at_work += 1;
                }
                if r.truth >= collision + FAR {
                    s.false_alarms_far += 1;
                }
                if s.false_alarm_examples.len() < 10 {
                    s.false_alarm_examples
                        .push((run.to_string(), r.t, r.truth, r.clearance));
                }
            }
            if let Some((_, caught)) = episode.take() {
                s.alarm_episodes += 1;
                s.caught_episodes += caught as usize;
            }
        }
    }
    if let Some((_, caught)) = episode.take() {
        s.alarm_episodes += 1;
        s.caught_episodes += caught as usize;
    }
    s.false_alarm_rate = if clear_truth > 0 {
        s.false_alarms as f64 / clear_truth as f64
    } else {
        0.0
    };
    let mut rs: Vec<(String, usize)> = reasons.into_iter().collect();
    rs.sort_by_key(|r| std::cmp::Reverse(r.1));
    rs.truncate(5);
    s.fault_reasons = rs;
    s.clearance_error = ErrStats::of(&errs);
    s.errors = errs;
    if !latencies.is_empty() {
        s.latency_mean = Some(latencies.iter().sum::<f64>() / latencies.len() as f64);
        s.latency_max = latencies.iter().copied().max_by(f64::total_cmp);
    }
    s.latencies = latencies;
    s
}

/// Tooth-tip error statistics, split static / moving.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct ToothStats {
    pub all: TipStats,
    pub r#static: TipStats,
    pub moving: TipStats,
    /// Samples the kinematics rejected (ambiguous or out of range).
    pub rejected: usize,
}

/// Mean, min and max of the tooth-tip error, m.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct TipStats {
    pub n: usize,
    pub mean: Option<f64>,
    pub min: Option<f64>,
    pub max: Option<f64>,
}

impl TipStats {
    fn of<'a>(v: impl Iterator<Item = &'a f64>) -> Self {
        let v: Vec<f64> = v.copied().collect();
        if v.is_empty() {
            return TipStats::default();
        }
        TipStats {
            n: v.len(),
            mean: Some(v.iter().sum::<f64>() / v.len() as f64),
            min: v.iter().copied().min_by(f64::total_cmp),
            max: v.iter().copied().max_by(f64::total_cmp),
        }
    }
}

pub fn tooth_stats(recs: &[ToothRec]) -> ToothStats {
    let ok: Vec<&ToothRec> = recs.iter().filter(|r| r.err.is_finite()).collect();
    ToothStats {
        all: TipStats::of(ok.iter().map(|r| &r.err)),
        r#static: TipStats::of(ok.iter().filter(|r| !r.moving).map(|r| &r.err)),
        moving: TipStats::of(ok.iter().filter(|r| r.moving).map(|r| &r.err)),
        rejected: recs.len() - ok.len(),
    }
}

/// Merges scores of several runs: counts add, statistics are recomputed from the raw values.
pub fn merge(parts: &[&DetectorStats]) -> DetectorStats {
    let mut s = DetectorStats::default();
    let mut reasons: std::collections::BTreeMap<String, usize> = Default::default();
    let mut lat = Vec::new();
    let mut errs = Vec::new();
    for p in parts {
        errs.extend(p.errors.iter().copied());
        s.frames += p.frames;
        s.truth_alarm_frames += p.truth_alarm_frames;
        s.flagged += p.flagged;
        s.missed += p.missed;
        s.fault_in_alarm += p.fault_in_alarm;
        s.false_alarms += p.false_alarms;
        s.false_alarms_far += p.false_alarms_far;
        s.false_alarms_at_work += p.false_alarms_at_work;
        for k in &p.classes {
            match s.classes.iter_mut().find(|m| m.class == k.class) {
                Some(m) => m.add(k),
                None => s.classes.push(k.clone()),
            }
        }
        s.warnings += p.warnings;
        s.faults += p.faults;
        s.alarm_episodes += p.alarm_episodes;
        s.caught_episodes += p.caught_episodes;
        for (k, n) in &p.fault_reasons {
            *reasons.entry(k.clone()).or_default() += n;
        }
        lat.extend(p.latencies.iter().copied());
        s.min_truth = min_opt(s.min_truth, p.min_truth);
        s.worst_missed_truth = min_opt(s.worst_missed_truth, p.worst_missed_truth);
        for e in &p.missed_examples {
            if s.missed_examples.len() < 10 {
                s.missed_examples.push(e.clone());
            }
        }
        for e in &p.false_alarm_examples {
            if s.false_alarm_examples.len() < 10 {
                s.false_alarm_examples.push(e.clone());
            }
        }
    }
    let clear = s.frames - s.truth_alarm_frames;
    s.false_alarm_rate = if clear > 0 {
        s.false_alarms as f64 / clear as f64
    } else {
        0.0
    };
    let mut rs: Vec<(String, usize)> = reasons.into_iter().collect();
    rs.sort_by_key(|r| std::cmp::Reverse(r.1));
    rs.truncate(5);
    s.fault_reasons = rs;
    if !lat.is_empty() {
        s.latency_mean = Some(lat.iter().sum::<f64>() / lat.len() as f64);
        s.latency_max = lat.iter().copied().max_by(f64::total_cmp);
    }
    s.latencies = lat;
    s.clearance_error = ErrStats::of(&errs);
    s.errors = errs;
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(t: f64, truth: f64, state: State, clearance: f64) -> FrameRec {
        FrameRec {
            t,
            truth,
            by_class: Vec::new(),
            state,
            clearance,
            fault: (state == State::Fault).then(|| "no frame for 300 ms".to_string()),
        }
    }

    #[test]
    fn counts_follow_the_definitions() {
        let recs = vec![
            rec(0.0, 1.0, State::Clear, 1.01),
            rec(0.1, 0.3, State::Warning, 0.31),
            rec(0.2, 0.14, State::Warning, 0.16),   // missed
            rec(0.3, 0.10, State::Collision, 0.11), // caught, latency 0.1
            rec(0.4, 0.05, State::Fault, f64::NAN),
            rec(0.5, 0.20, State::Collision, 0.12), // false alarm
            rec(0.6, 0.10, State::Collision, 0.09), // second episode, latency 0
        ];
        let s = score("r", &recs, 0.15, 1.0, &[]);
        assert_eq!(s.frames, 7);
        assert_eq!(s.truth_alarm_frames, 4);
        assert_eq!(s.flagged, 2);
        assert_eq!(s.missed, 1);
        assert_eq!(s.fault_in_alarm, 1);
        assert_eq!(s.false_alarms, 1);
        assert!((s.false_alarm_rate - 1.0 / 3.0).abs() < 1e-12);
        assert_eq!(s.warnings, 2);
        assert_eq!(s.faults, 1);
        assert_eq!(s.alarm_episodes, 2);
        assert_eq!(s.caught_episodes, 2);
        assert!((s.latency_max.unwrap() - 0.1).abs() < 1e-9);
        assert_eq!(s.worst_missed_truth, Some(0.14));
        // Non-FAULT frames with true clearance below 1.0 m: t = 0.1, 0.2, 0.3, 0.5, 0.6.
        assert_eq!(s.clearance_error.n, 5);
        assert!((s.clearance_error.max_over.unwrap() - 0.02).abs() < 1e-9);
        assert!((s.clearance_error.max_abs.unwrap() - 0.08).abs() < 1e-9);
        let m = merge(&[&s, &s]);
        assert_eq!(m.missed, 2);
        assert_eq!(m.latencies.len(), 4);
    }

    #[test]
    fn working_surfaces_are_reported_not_scored() {
        // Walls are a hazard, the pile a working surface; the truth is the walls' clearance.
        let at = |t: f64, walls: f64, pile: f64, state: State| FrameRec {
            by_class: vec![(Class::Walls, walls), (Class::Pile, pile)],
            ..rec(t, walls, state, 0.5)
        };
        let recs = vec![
            at(0.0, 0.40, 0.05, State::Clear), // digging, not alarmed: not a miss
            at(0.1, 0.40, 0.02, State::Collision), // alarm while digging: a false alarm at work
            at(0.2, 0.10, 0.30, State::Warning), // a wall missed
            at(0.3, 0.10, 0.10, State::Collision), // both near: caught
            at(0.4, 0.50, 0.50, State::Collision), // a plain false alarm
        ];
        let s = score("r", &recs, 0.15, 1.0, &[Class::Walls]);
        assert_eq!(s.truth_alarm_frames, 2);
        assert_eq!(s.missed, 1);
        assert_eq!(s.false_alarms, 2);
        assert_eq!(s.false_alarms_at_work, 1);
        let walls = &s.classes[0];
        assert_eq!((walls.class.as_str(), walls.hazard), ("walls", true));
        assert_eq!(
            (walls.contact_frames, walls.collision, walls.not_alarmed),
            (2, 1, 1)
        );
        let pile = &s.classes[1];
        assert_eq!((pile.class.as_str(), pile.hazard), ("pile", false));
        assert_eq!(
            (pile.contact_frames, pile.collision, pile.not_alarmed),
            (3, 2, 1)
        );
        assert_eq!(pile.min_truth, Some(0.02));
        let m = merge(&[&s, &s]);
        assert_eq!(m.false_alarms_at_work, 2);
        assert_eq!(m.classes[1].contact_frames, 6);
    }

    #[test]
    fn percentiles_use_nearest_rank() {
        let v: Vec<f64> = (1..=100).map(|i| i as f64).collect();
        let e = ErrStats::of(&v);
        assert_eq!(e.p95_abs, Some(95.0));
        assert_eq!(e.max_abs, Some(100.0));
        assert_eq!(ErrStats::of(&[]).n, 0);
    }
}
