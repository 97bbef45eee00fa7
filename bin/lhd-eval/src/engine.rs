//! One run: the simulated publishers' messages, as a detector receives them (stamped on the
//! publishers' time grid, delayed, jittered and lost as `[transport]` says), through every
//! variant's detector drivers (the programs' own code path: decode, session, status), scored
//! against the simulator's truth at each status's source instant.

use std::collections::HashMap;
use std::time::Instant;

use anyhow::{Context, Result, anyhow};
use lhd_app::detectors::{
    DetectorConfig, TruckDriver, TruckFile, TunnelDriver, TunnelFile, TunnelJudged, load_detector,
};
use lhd_detection::tunnel::Mode;
use lhd_detection::{State, Thresholds};
use lhd_geometry::truck::TruckModelKind;
use lhd_sim::scene::Class;
use lhd_sim::{Scenario, SimConfig, Simulation, Timeline};
use lhd_sim_wire::{Feed, Streams};

use crate::config::{Detector, EvalConfig, Overrides, Sources};
use crate::suite::RunSpec;

/// A detector configuration judged on the shared simulated data: the detector files as the
/// programs load them, with the variant's overrides.
#[derive(Debug, Clone)]
pub struct Variant {
    pub name: String,
    pub tunnel: Option<DetectorConfig<TunnelFile>>,
    pub truck: Option<DetectorConfig<TruckFile>>,
    /// Short description of the settings that differ (for tables).
    pub label: String,
    /// What it was built from (to build it again over a run's own detector overrides).
    pub detectors: Vec<Detector>,
    pub overrides: Overrides,
}

/// `FILE:KEY=VALUE` overrides of a detector file and the machine description, as `--set`.
fn sets(own: &[String], machine: &[String]) -> Vec<String> {
    own.iter()
        .cloned()
        .chain(machine.iter().map(|m| format!("machine.{m}")))
        .collect()
}

impl Variant {
    pub fn build(
        name: &str,
        detectors: &[Detector],
        o: &Overrides,
        src: &Sources,
    ) -> Result<Variant> {
        let tunnel = if detectors.contains(&Detector::Tunnel) {
            Some(
                load_detector::<TunnelFile>(&src.tunnel, &sets(&o.tunnel, &o.machine), None)
                    .with_context(|| format!("{}", src.tunnel.display()))?,
            )
        } else {
            None
        };
        let truck = if detectors.contains(&Detector::Truck) {
            Some(
                load_detector::<TruckFile>(&src.truck, &sets(&o.truck, &o.machine), None)
                    .with_context(|| format!("{}", src.truck.display()))?,
            )
        } else {
            None
        };
        let mut parts = Vec::new();
        if let Some(t) = &tunnel {
            parts.push(
                match t.file.tunnel.mode {
                    Mode::Paper => "paper",
                    Mode::Kinematic => "kinematic",
                }
                .to_string(),
            );
        }
        if let Some(t) = &truck {
            parts.push(match t.machine.truck.model {
                TruckModelKind::Parts => "open-top".to_string(),
                TruckModelKind::Naive => "naive box".to_string(),
            });
        }
        Ok(Variant {
            name: name.to_string(),
            tunnel,
            truck,
            label: parts.join(", "),
            detectors: detectors.to_vec(),
            overrides: o.clone(),
        })
    }
}

/// One judged input.
#[derive(Debug, Clone)]
pub struct FrameRec {
    /// Scenario time of the input judged (of the decision, for a FAULT about no input), s.
    pub t: f64,
    /// True clearance to the nearest hazard (`[scoring] hazards`) the detector watches, m
    /// (infinite when it watches none).
    pub truth: f64,
    /// True clearance to each class the detector watches, m (empty when the truth has no
    /// classes, as SIM_TRUTH in a log).
    pub by_class: Vec<(Class, f64)>,
    pub state: State,
    /// Reported clearance (NaN in FAULT), m.
    pub clearance: f64,
    pub fault: Option<String>,
}

/// Everything one detector of one variant said over a run.
#[derive(Debug, Clone)]
pub struct Series {
    pub variant: usize,
    pub detector: Detector,
    pub thresholds: Thresholds,
    pub recs: Vec<FrameRec>,
}

/// Tooth-tip error of one inclinometer sample.
#[derive(Debug, Clone, Copy)]
pub struct ToothRec {
    /// |estimated - true| tooth tip, m; NaN when the kinematics rejected the sample.
    pub err: f64,
    pub moving: bool,
}

/// The outcome of one run.
#[derive(Debug, Clone)]
pub struct RunOut {
    pub name: String,
    pub group: String,
    pub seed: u64,
    pub duration: f64,
    pub series: Vec<Series>,
    pub tooth: Vec<ToothRec>,
    pub wall_s: f64,
}

/// Builds the simulation of a run.
pub fn simulation(spec: &RunSpec, src: &Sources, extra_sim: &[String]) -> Result<Simulation> {
    let mut set = spec.sim_set.clone();
    set.extend(extra_sim.iter().cloned());
    let sname = src.sim.0.display().to_string();
    let sim_cfg: SimConfig = lhd_app::config::load_str(&src.sim.1, &sname, &set)?;
    let scenario = Scenario::new(spec.scenario.clone(), sim_cfg.scene.truck_pose)?;
    Ok(Simulation::new(sim_cfg, scenario, spec.seed)?)
}

/// What to compute in a run.
#[derive(Debug, Clone, Copy)]
pub struct Work {
    pub tunnel: bool,
    pub truck: bool,
    pub tooth: bool,
}

/// The truth of one instant for one detector: per class it watches, and over its hazards.
#[derive(Debug, Clone)]
struct ClassTruth {
    hazard: f64,
    by_class: Vec<(Class, f64)>,
}

impl ClassTruth {
    /// `classes` (with whether each is a hazard) at the clearances `clearance` gives.
    fn of(classes: &[(Class, bool)], clearance: impl Fn(Class) -> f64) -> ClassTruth {
        let by_class: Vec<(Class, f64)> = classes.iter().map(|&(c, _)| (c, clearance(c))).collect();
        let hazard = classes
            .iter()
            .zip(&by_class)
            .filter(|((_, h), _)| *h)
            .map(|(_, (_, d))| *d)
            .fold(f64::INFINITY, f64::min);
        ClassTruth { hazard, by_class }
    }
}

/// The run's clock: scenario time 0 at `run.start_utime`, played once.
fn timeline(sim: &Simulation, cfg: &EvalConfig) -> Timeline {
    Timeline::new(cfg.run.start_utime, sim.duration(), false)
}

fn truth_period_us(sim: &Simulation) -> i64 {
    let hz = sim
        .config()
        .publishers
        .as_ref()
        .map_or(10.0, |p| p.truth_rate_hz);
    (1e6 / hz).round() as i64
}

/// The drivers of every variant and what they said.
struct Judges {
    tunnel: Vec<(usize, TunnelDriver, Vec<TunnelJudged>)>,
    truck: Vec<(usize, TruckDriver, Vec<lhd_app::detectors::TruckJudged>)>,
}

impl Judges {
    fn new(variants: &[Variant], work: Work) -> Result<Judges> {
        let mut j = Judges {
            tunnel: Vec::new(),
            truck: Vec::new(),
        };
        for (i, v) in variants.iter().enumerate() {
            if work.tunnel
                && let Some(t) = &v.tunnel
            {
                j.tunnel
                    .push((i, TunnelDriver::new(&t.file, &t.machine)?, Vec::new()));
            }
            if (work.truck || work.tooth)
                && let Some(t) = &v.truck
            {
                j.truck
                    .push((i, TruckDriver::new(&t.file, &t.machine)?, Vec::new()));
            }
        }
        Ok(j)
    }

    /// Every watchdog due before `now`, then the message.
    fn feed(&mut self, channel: &str, data: &[u8], now: i64) {
        for (_, d, out) in &mut self.tunnel {
            while let Some(t) = d.next_deadline()
                && t <= now
            {
                let v = d.poll(t);
                let stuck = v.is_empty() && d.next_deadline() == Some(t);
                out.extend(v);
                if stuck {
                    break;
                }
            }
            out.extend(d.message(channel, data, now));
        }
        for (_, d, out) in &mut self.truck {
            while let Some(t) = d.next_deadline()
                && t <= now
            {
                let v = d.poll(t);
                let stuck = v.is_none() && d.next_deadline() == Some(t);
                out.extend(v);
                if stuck {
                    break;
                }
            }
            out.extend(d.message(channel, data, now));
        }
    }

    fn finish(&mut self, now: i64) {
        for (_, d, out) in &mut self.tunnel {
            out.extend(d.flush(now));
        }
    }
}

/// What one variant's drivers said over a run.
#[derive(Debug, Default)]
pub struct Judged {
    pub tunnel: Vec<TunnelJudged>,
    pub truck: Vec<lhd_app::detectors::TruckJudged>,
}

/// The run fed to one variant's drivers, the feed's first stamp at `first` (the scenario's
/// first state held before `run.start_utime`).
pub fn judged(
    sim: &Simulation,
    cfg: &EvalConfig,
    variant: &Variant,
    work: Work,
    first: i64,
) -> Result<Judged> {
    let mut judges = Judges::new(std::slice::from_ref(variant), work)?;
    let work = Work {
        tunnel: !judges.tunnel.is_empty(),
        ..work
    };
    let mut last = first;
    for ev in feed(sim, cfg, work, None)?.starting_at(first) {
        last = ev.arrival;
        judges.feed(ev.channel, &ev.data, ev.arrival);
    }
    judges.finish(last);
    Ok(Judged {
        tunnel: judges.tunnel.pop().map(|t| t.2).unwrap_or_default(),
        truck: judges.truck.pop().map(|t| t.2).unwrap_or_default(),
    })
}

/// The feed of a run: the messages the detectors of `work` need.
fn feed<'a>(
    sim: &'a Simulation,
    cfg: &EvalConfig,
    work: Work,
    cloud_window: Option<(i64, i64)>,
) -> Result<Feed<'a>> {
    let streams = Streams {
        clouds: work.tunnel,
        cloud_window,
        angles: true,
        poses: work.truck || work.tooth,
        truth: false,
    };
    Ok(Feed::new(
        sim,
        timeline(sim, cfg),
        streams,
        cfg.transport,
        truth_period_us(sim),
    )?)
}

/// Runs one scenario through every variant.
pub fn run(
    spec: &RunSpec,
    src: &Sources,
    extra_sim: &[String],
    variants: &[Variant],
    cfg: &EvalConfig,
    work: Work,
) -> Result<RunOut> {
    let t0 = Instant::now();
    let sim = simulation(spec, src, extra_sim).with_context(|| format!("run {}", spec.name))?;
    let duration = sim.duration();
    let tl = timeline(&sim, cfg);
    let mut judges = Judges::new(variants, work)?;
    let want_tunnel = !judges.tunnel.is_empty();
    let work = Work {
        tunnel: want_tunnel,
        ..work
    };
    let mut last = tl.start_utime;
    for ev in feed(&sim, cfg, work, None)? {
        last = ev.arrival;
        judges.feed(ev.channel, &ev.data, ev.arrival);
    }
    judges.finish(last);

    let scen_t = |utime: i64| tl.scenario_time(utime);
    let mut series = Vec::new();
    let tunnel_classes = cfg.scoring.classes_of(Detector::Tunnel);
    let truck_classes = cfg.scoring.classes_of(Detector::Truck);
    let mut tunnel_truth: HashMap<i64, ClassTruth> = HashMap::new();
    for (vi, d, out) in &judges.tunnel {
        let mut recs = Vec::with_capacity(out.len());
        for j in out {
            let v = &j.verdict;
            let when = if v.source_utime != 0 {
                v.source_utime
            } else {
                v.received
            };
            let truth = tunnel_truth.entry(when).or_insert_with(|| {
                let classes = sim.truth(scen_t(when)).classes;
                ClassTruth::of(&tunnel_classes, |c| classes.get(c).distance)
            });
            recs.push(FrameRec {
                t: scen_t(when),
                truth: truth.hazard,
                by_class: truth.by_class.clone(),
                state: v.result.state,
                clearance: v.result.clearance,
                fault: v.result.fault.as_ref().map(|f| f.to_string()),
            });
        }
        series.push(Series {
            variant: *vi,
            detector: Detector::Tunnel,
            thresholds: d.session().detector().config().thresholds,
            recs,
        });
    }

    let mut tooth = Vec::new();
    let mut truck_truth: HashMap<i64, ClassTruth> = HashMap::new();
    let truck_clearance = |t: f64| {
        let poses = sim.lhd_poses(t);
        lhd_sim::truth::truck_clearance(
            sim.lhd(),
            &poses.bucket,
            sim.truck(),
            &sim.truck_in_world(t),
        )
        .distance
    };
    for (k, (vi, d, out)) in judges.truck.iter().enumerate() {
        let mut recs = Vec::with_capacity(out.len());
        for j in out {
            let v = &j.verdict;
            let when = if v.source_stamp_us != 0 {
                v.source_stamp_us
            } else {
                j.judged
            };
            let t = scen_t(when);
            if work.truck {
                let truth = truck_truth.entry(when).or_insert_with(|| {
                    let d = truck_clearance(t);
                    ClassTruth::of(&truck_classes, |_| d)
                });
                recs.push(FrameRec {
                    t,
                    truth: truth.hazard,
                    by_class: truth.by_class.clone(),
                    state: v.state,
                    clearance: v.clearance,
                    fault: v.fault.as_ref().map(|f| f.to_string()),
                });
            }
            // The tooth tip of the first variant's truck detector (from the same lag-compensated
            // inclinations) against the true one, every sample.
            if work.tooth && k == 0 && v.source_stamp_us != 0 {
                let dt = sim.inclination_period_us() as f64 * 1e-6;
                let a = sim.state_at((t - dt).max(0.0));
                let b = sim.state_at((t + dt).min(duration));
                let span = ((t + dt).min(duration) - (t - dt).max(0.0)).max(1e-9);
                let speed = ((b.q1 - a.q1).abs() + (b.q2 - a.q2).abs()) / span;
                let state = sim.state_at(t);
                let truth_tip = sim.lhd().tooth_tip_in_base(state.q1, state.q2);
                let err = if v.candidates == 1 {
                    (v.tooth_tip - truth_tip).norm()
                } else {
                    f64::NAN
                };
                tooth.push(ToothRec {
                    err,
                    moving: speed > cfg.run.moving_speed,
                });
            }
        }
        if work.truck {
            series.push(Series {
                variant: *vi,
                detector: Detector::Truck,
                thresholds: d.session().detector().thresholds(),
                recs,
            });
        }
    }
    Ok(RunOut {
        name: spec.name.clone(),
        group: spec.group.clone(),
        seed: spec.seed,
        duration,
        series,
        tooth,
        wall_s: t0.elapsed().as_secs_f64(),
    })
}

/// Prints the truth and each tunnel variant's verdict on the frame at `t`, points in the base
/// frame B: the run is fed as in [`run`] (inclinometer samples from the start, the scans from
/// one second before `t`).
pub fn explain(
    spec: &RunSpec,
    src: &Sources,
    variants: &[Variant],
    cfg: &EvalConfig,
    t: f64,
) -> Result<()> {
    let sim = simulation(spec, src, &[])?;
    if !spec.sim_set.is_empty() {
        println!(
            "{}: simulator overrides {}",
            spec.name,
            spec.sim_set.join(" ")
        );
    }
    let tl = timeline(&sim, cfg);
    let lp = sim.lidar_period_us();
    let stamp = tl.start_utime + ((t * 1e6).round() as i64 / lp) * lp;
    let t = tl.scenario_time(stamp);
    let truth = sim.truth(t);
    let t_bw = sim.world_at(t).machine.base_pose().inverse();
    let p = |q: &nalgebra::Point3<f64>| format!("({:.3}, {:.3}, {:.3})", q.x, q.y, q.z);
    println!(
        "{} t={t}: true tunnel clearance {:.4} m to {} (bucket {} -> other {} in B); truck {:.4} m to {}",
        spec.name,
        truth.tunnel.distance,
        truth.tunnel.part,
        p(&(t_bw * truth.tunnel.bucket_point)),
        p(&(t_bw * truth.tunnel.other_point)),
        truth.truck_clearance.distance,
        truth.truck_clearance.part
    );
    println!("tooth tip in B {}", p(&truth.tooth_tip_base));
    let frame = sim.lidar_frame_keyed(t, stamp);
    let mut hits: std::collections::BTreeMap<String, usize> = Default::default();
    for h in &frame.hits {
        *hits.entry(format!("{h:?}")).or_default() += 1;
    }
    println!("frame: {} points, hits {hits:?}", frame.points.len());
    let work = Work {
        tunnel: true,
        truck: false,
        tooth: false,
    };
    let mut judges = Judges::new(variants, work)?;
    let mut last = tl.start_utime;
    for ev in feed(&sim, cfg, work, Some((stamp - 1_000_000, stamp)))? {
        if ev.stamp > stamp + 200_000 {
            break;
        }
        last = ev.arrival;
        judges.feed(ev.channel, &ev.data, ev.arrival);
    }
    judges.finish(last);
    for (vi, d, out) in &judges.tunnel {
        let v = &variants[*vi];
        let Some(j) = out.iter().find(|j| j.verdict.source_utime == stamp) else {
            println!("variant {}: no verdict on the frame at {stamp}", v.name);
            continue;
        };
        let r = &j.verdict.result;
        let mount = d
            .session()
            .machine()
            .lidar(&j.verdict.sensor)
            .map(|(_, m)| m.t_bl)
            .ok_or_else(|| anyhow!("no mount for {}", j.verdict.sensor))?;
        let to_b =
            |q: &[f32; 3]| mount * nalgebra::Point3::new(q[0] as f64, q[1] as f64, q[2] as f64);
        println!(
            "variant {} ({}): {} clearance {:.4} by {} (voxel {:.4}, observed {:.4}, model {:.4}) fault {:?}",
            v.name,
            v.label,
            r.state,
            r.clearance,
            r.decided_by.as_str(),
            r.voxel_clearance,
            r.observed_clearance,
            r.model_clearance,
            r.fault
        );
        println!(
            "  frame received {} us after its capture, judged {} us after that",
            j.verdict.received - stamp,
            j.verdict.judged - j.verdict.received
        );
        if let Some(h) = &r.hidden {
            println!(
                "  hidden surface: clearance {:.4}, bucket sample {} -> foot {} in B, fit rms {:.4} over {} voxels, carried {:.2} m from the nearest seen voxel, roughness {:.4}",
                h.clearance,
                p(&(mount * h.sample)),
                p(&(mount * h.foot)),
                h.rms,
                h.points,
                h.carried,
                h.roughness
            );
        }
        if let Some((a, b)) = &r.closest {
            // What the simulator says each of the two points hit.
            let hit = |q: &[f32; 3]| {
                frame
                    .points
                    .iter()
                    .zip(&frame.hits)
                    .min_by(|x, y| {
                        let d = |u: &[f32; 3]| (0..3).map(|k| (u[k] - q[k]).powi(2)).sum::<f32>();
                        d(x.0).total_cmp(&d(y.0))
                    })
                    .map(|(_, h)| format!("{h:?}"))
                    .unwrap_or_default()
            };
            println!(
                "  closest bucket {} ({}) -> environment {} ({}) in B",
                p(&to_b(a)),
                hit(a),
                p(&to_b(b)),
                hit(b)
            );
        }
        println!("  counts {:?}", r.counts);
        println!("  times (us) {:?}", r.times);
        if let Some(pr) = &j.verdict.prediction {
            let bb = pr.bucket.transformed(&mount);
            println!(
                "  predicted bucket box in B: centre {} half {:?}",
                p(&bb.centre),
                bb.half_extents.as_slice()
            );
        }
    }
    Ok(())
}
