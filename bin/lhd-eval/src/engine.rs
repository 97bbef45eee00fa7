//! One run: the simulator and every detector variant in-process, frame by frame, against truth.

use anyhow::{Context, Result, anyhow};
use lhd_detection::truck::{
    AngleSample as TruckAngles, SensorStatus, TruckDetector, TruckDetectorConfig, TruckPoseSample,
};
use lhd_detection::tunnel::{
    AngleHistory, AngleSample, BucketPose, FaultReason, MachineModel, Mode, TunnelConfig,
    TunnelDetector,
};
use lhd_detection::{Freshness, State, Thresholds};
use lhd_geometry::truck::{TruckConfig, TruckModelKind};
use lhd_kinematics::{
    Inclinations, LagCompensator, LagConfig, LidarMountConfig, NamedBoxConfig, WorkingDevice,
    WorkingDeviceConfig,
};
use lhd_sim::{InclinationSample, Scenario, SimConfig, Simulation};
use std::time::Instant;

use crate::config::{Detector, EvalConfig, Overrides, Sources, section, table};
use crate::suite::RunSpec;

/// `TunnelConfig::default()` as TOML: used only when `config/tunnel-detector.toml` is missing.
/// The truck detector's defaults as TOML: used only when `config/truck-detector.toml` is missing.
const TRUCK_DEFAULTS: &str = r#"
[detector]
collision_threshold = 0.15
warning_distance = 0.5
angle_period_s = 0.02
truck_pose_period_s = 0.1
stale_periods = 3.0
bucket_box = "exact"
accept_degraded_sensors = false
accept_uncertain_truck_pose = false
truck_pose = { source = "topic" }
"#;

const TUNNEL_DEFAULTS: &str = r#"
[tunnel]
mode = "kinematic"
max_range = 7.0
voxel_leaf = 0.1
min_points = 200
dbscan = { eps = 0.11, min_pts = 4 }
thresholds = { collision = 0.15, warning = 0.5 }
distance = { refine = true, refine_below = 1.0, margin = 0.0 }
kinematic = { bucket_margin = 0.05, machine_margin = 0.1, min_bucket_voxels = 10, min_environment_cluster = 1 }
"#;

/// The tunnel detector of one variant, with the machine model its kinematic mode needs.
#[derive(Debug, Clone)]
pub struct TunnelJudge {
    pub det: TunnelDetector,
    pub model: MachineModel,
}

/// The truck detector of one variant (crate lhd-detection's `TruckDetector`).
#[derive(Debug, Clone)]
pub struct TruckJudge {
    pub det: TruckDetector,
    pub kind: TruckModelKind,
}

/// A detector configuration judged on the shared simulated data.
#[derive(Debug, Clone)]
pub struct Variant {
    pub name: String,
    pub tunnel: Option<TunnelJudge>,
    pub truck: Option<TruckJudge>,
    /// Short description of the settings that differ (for tables).
    pub label: String,
    /// The inclinometer lag compensation of the variant's machine description.
    pub lag: LagConfig,
}

impl Variant {
    pub fn build(
        name: &str,
        detectors: &[Detector],
        o: &Overrides,
        src: &Sources,
    ) -> Result<Variant> {
        let mname = src.machine.0.display().to_string();
        let machine = table(&src.machine.1, &mname, &o.machine)?;
        let wd: WorkingDeviceConfig = section(&machine, "working_device", &mname)?
            .ok_or_else(|| anyhow!("{mname} has no [working_device]"))?;
        let device = WorkingDevice::new(wd).with_context(|| format!("{mname} [working_device]"))?;
        let lag: LagConfig = section(&machine, "inclinometer_lag", &mname)?.unwrap_or_default();
        LagCompensator::new(lag).with_context(|| format!("{mname} [inclinometer_lag]"))?;

        let tunnel = if detectors.contains(&Detector::Tunnel) {
            let (tname, ttext) = match &src.tunnel {
                Some((p, t)) => (p.display().to_string(), t.as_str()),
                None => ("built-in tunnel defaults".to_string(), TUNNEL_DEFAULTS),
            };
            let t = table(ttext, &tname, &o.tunnel)?;
            let tc: TunnelConfig =
                section(&t, "tunnel", &tname)?.ok_or_else(|| anyhow!("{tname} has no [tunnel]"))?;
            let det = TunnelDetector::new(tc).with_context(|| format!("{tname} [tunnel]"))?;
            let mount: LidarMountConfig = section(&machine, "lidar_mount", &mname)?
                .ok_or_else(|| anyhow!("{mname} has no [lidar_mount]"))?;
            let boxes: Vec<NamedBoxConfig> =
                section(&machine, "chassis", &mname)?.unwrap_or_default();
            let chassis = boxes
                .iter()
                .map(|b| b.obb())
                .collect::<Result<Vec<_>, _>>()
                .with_context(|| format!("{mname} [[chassis]]"))?;
            Some(TunnelJudge {
                det,
                model: MachineModel {
                    device: device.clone(),
                    t_bl: mount
                        .t_bl()
                        .with_context(|| format!("{mname} [lidar_mount]"))?,
                    chassis,
                },
            })
        } else {
            None
        };

        let truck = if detectors.contains(&Detector::Truck) {
            let tc: TruckConfig = section(&machine, "truck", &mname)?
                .ok_or_else(|| anyhow!("{mname} has no [truck]"))?;
            let (tname, ttext) = match &src.truck {
                Some((p, t)) => (p.display().to_string(), t.as_str()),
                None => (
                    "built-in truck detector defaults".to_string(),
                    TRUCK_DEFAULTS,
                ),
            };
            let t = table(ttext, &tname, &o.truck)?;
            let dc: TruckDetectorConfig = section(&t, "detector", &tname)?
                .ok_or_else(|| anyhow!("{tname} has no [detector]"))?;
            let wd: WorkingDeviceConfig = section(&machine, "working_device", &mname)?
                .ok_or_else(|| anyhow!("{mname} has no [working_device]"))?;
            Some(TruckJudge {
                det: TruckDetector::new(dc, wd, &tc)
                    .with_context(|| format!("{tname} [detector] with {mname}"))?,
                kind: tc.model,
            })
        } else {
            None
        };
        let label = {
            let mut parts = Vec::new();
            if let Some(t) = &tunnel {
                parts.push(
                    match t.det.config().mode {
                        Mode::Paper => "paper",
                        Mode::Kinematic => "kinematic",
                    }
                    .to_string(),
                );
            }
            if let Some(t) = &truck {
                parts.push(match t.kind {
                    TruckModelKind::Parts => "open-top".to_string(),
                    TruckModelKind::Naive => "naive box".to_string(),
                });
            }
            parts.join(", ")
        };
        Ok(Variant {
            name: name.to_string(),
            tunnel,
            truck,
            label,
            lag,
        })
    }
}

/// One judged input.
#[derive(Debug, Clone)]
pub struct FrameRec {
    /// Scenario time, s.
    pub t: f64,
    /// True clearance, m.
    pub truth: f64,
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

fn to_incl(s: &InclinationSample) -> Inclinations {
    Inclinations {
        boom: s.boom,
        bucket: s.bucket,
        chassis_pitch: s.pitch,
        chassis_roll: s.roll,
    }
}

fn us(t: f64) -> i64 {
    (t * 1e6).round() as i64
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
    let mut series = Vec::new();

    // Tunnel: every LiDAR frame (or every frame_stride-th).
    if work.tunnel && variants.iter().any(|v| v.tunnel.is_some()) {
        let period = sim.lidar_period();
        let n = (duration / period + 1e-9).floor() as usize + 1;
        let mut out: Vec<Series> = variants
            .iter()
            .enumerate()
            .filter_map(|(i, v)| {
                v.tunnel.as_ref().map(|t| Series {
                    variant: i,
                    detector: Detector::Tunnel,
                    thresholds: t.det.config().thresholds,
                    recs: Vec::with_capacity(n),
                })
            })
            .collect();
        let fresh = Freshness {
            max_age_us: us(cfg.run.angle_max_age),
        };
        for k in (0..n).step_by(cfg.run.frame_stride) {
            let t = k as f64 * period;
            let truth = sim.truth(t).tunnel.distance;
            let frame = sim.lidar_frame(t);
            // The inclinations the detector holds at frame time: samples up to the frame's time.
            let mut si = 0;
            for v in variants {
                let Some(j) = &v.tunnel else { continue };
                let hist = angle_history(&sim, t, v.lag)?;
                let r = match j.det.config().mode {
                    Mode::Paper => j.det.judge(&frame.points, BucketPose::NotUsed),
                    Mode::Kinematic => match hist.at(us(t), &fresh) {
                        Ok(incl) => match j.model.predict(&incl) {
                            Ok(p) => j.det.judge(&frame.points, BucketPose::Predicted(&p)),
                            Err(e) => {
                                let reason = FaultReason::Kinematics(e.to_string());
                                j.det.judge(&frame.points, BucketPose::Unavailable(&reason))
                            }
                        },
                        Err(reason) => j.det.judge(&frame.points, BucketPose::Unavailable(&reason)),
                    },
                };
                out[si].recs.push(FrameRec {
                    t,
                    truth,
                    state: r.state,
                    clearance: r.clearance,
                    fault: r.fault.map(|f| f.to_string()),
                });
                si += 1;
            }
        }
        series.extend(out);
    }

    // Truck and tooth tip: every inclinometer sample.
    let rate = sim.config().inclinometers.rate_hz;
    let n = (duration * rate + 1e-9).floor() as i64 + 1;
    let want_truck = work.truck && variants.iter().any(|v| v.truck.is_some());
    let mut truck_out: Vec<Series> = if want_truck {
        variants
            .iter()
            .enumerate()
            .filter_map(|(i, v)| {
                v.truck.as_ref().map(|t| Series {
                    variant: i,
                    detector: Detector::Truck,
                    thresholds: t.det.thresholds(),
                    recs: Vec::with_capacity(n as usize),
                })
            })
            .collect()
    } else {
        Vec::new()
    };
    let mut tooth = Vec::new();
    if want_truck || work.tooth {
        let device = variants
            .first()
            .and_then(|v| {
                v.truck
                    .as_ref()
                    .map(|t| t.det.device().clone())
                    .or(v.tunnel.as_ref().map(|t| t.model.device.clone()))
            })
            .ok_or_else(|| anyhow!("no detector variant to take the working device from"))?;
        let dt = 1.0 / rate;
        let mut lags = variants
            .iter()
            .map(|v| LagCompensator::new(v.lag))
            .collect::<Result<Vec<_>, _>>()?;
        for k in 0..n {
            let t = k as f64 * dt;
            let s = sim.inclination_sample(k);
            // Each variant's compensation of the reading; the tooth tip uses the first's.
            let per_variant: Vec<_> = lags
                .iter_mut()
                .map(|l| l.push(us(s.stamp), &to_incl(&s)))
                .collect();
            let incl = per_variant[0];
            let state = sim.state_at(t);
            if work.tooth {
                let a = sim.state_at((t - dt).max(0.0));
                let b = sim.state_at((t + dt).min(duration));
                let span = ((t + dt).min(duration) - (t - dt).max(0.0)).max(1e-9);
                let speed = ((b.q1 - a.q1).abs() + (b.q2 - a.q2).abs()) / span;
                let truth_tip = sim.lhd().tooth_tip_in_base(state.q1, state.q2);
                let err = match device.joint_angles(&incl) {
                    Ok(q) => (device.pose(&q).tooth_tip - truth_tip).norm(),
                    Err(_) => f64::NAN,
                };
                tooth.push(ToothRec {
                    err,
                    moving: speed > cfg.run.moving_speed,
                });
            }
            if want_truck {
                let poses = sim.lhd_poses(t);
                let truth = lhd_sim::truth::truck_clearance(
                    sim.lhd(),
                    &poses.bucket,
                    sim.truck(),
                    &sim.truck_in_world(t),
                )
                .distance;
                let pose = TruckPoseSample {
                    t_bt: sim.truck_pose_in_base(t),
                    status: SensorStatus::Ok,
                    stamp_us: us(t),
                };
                let mut si = 0;
                for (v, incl) in variants.iter().zip(&per_variant) {
                    let Some(j) = &v.truck else { continue };
                    let angles = TruckAngles {
                        inclinations: *incl,
                        boom_status: SensorStatus::Ok,
                        bucket_status: SensorStatus::Ok,
                        chassis_status: SensorStatus::Ok,
                        stamp_us: us(t),
                    };
                    let r = j.det.judge(Some(&angles), Some(&pose), us(t));
                    truck_out[si].recs.push(FrameRec {
                        t,
                        truth,
                        state: r.state,
                        clearance: r.clearance,
                        fault: (r.state == State::Fault).then_some(r.fault_reason),
                    });
                    si += 1;
                }
            }
        }
    }
    series.extend(truck_out);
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

/// The inclinations the tunnel detector holds at frame time `t`: the samples up to `t`,
/// lag-compensated in order as the program does, the last six kept.
fn angle_history(sim: &Simulation, t: f64, lag: LagConfig) -> Result<AngleHistory> {
    let i0 = sim.inclination_index(t);
    let mut lag = LagCompensator::new(lag)?;
    let mut hist = AngleHistory::new(8);
    for i in (i0 - 12)..=i0 {
        let s = sim.inclination_sample(i);
        let incl = lag.push(us(s.stamp), &to_incl(&s));
        if i > i0 - 6 {
            hist.push(AngleSample {
                utime: us(s.stamp),
                inclinations: incl,
                usable: true,
            });
        }
    }
    Ok(hist)
}

/// Prints the truth and each tunnel variant's verdict at `t`, points in the base frame B.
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
    let frame = sim.lidar_frame(t);
    let mut hits: std::collections::BTreeMap<String, usize> = Default::default();
    for h in &frame.hits {
        *hits.entry(format!("{h:?}")).or_default() += 1;
    }
    println!("frame: {} points, hits {hits:?}", frame.points.len());
    let fresh = Freshness {
        max_age_us: us(cfg.run.angle_max_age),
    };
    for v in variants {
        let hist = angle_history(&sim, t, v.lag)?;
        let Some(j) = &v.tunnel else { continue };
        let pred = hist
            .at(us(t), &fresh)
            .ok()
            .and_then(|i| j.model.predict(&i).ok());
        let r = match (j.det.config().mode, &pred) {
            (Mode::Paper, _) => j.det.judge(&frame.points, BucketPose::NotUsed),
            (Mode::Kinematic, Some(pr)) => j.det.judge(&frame.points, BucketPose::Predicted(pr)),
            (Mode::Kinematic, None) => j.det.judge(&frame.points, BucketPose::NotUsed),
        };
        let to_b = |q: &[f32; 3]| {
            j.model.t_bl * nalgebra::Point3::new(q[0] as f64, q[1] as f64, q[2] as f64)
        };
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
        if let Some(h) = &r.hidden {
            println!(
                "  hidden surface: clearance {:.4}, bucket sample {} -> foot {} in B, fit rms {:.4} over {} voxels, carried {:.2} m from the nearest seen voxel, roughness {:.4}",
                h.clearance,
                p(&(j.model.t_bl * h.sample)),
                p(&(j.model.t_bl * h.foot)),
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
        if let Some(pr) = &pred {
            let bb = pr.bucket.transformed(&j.model.t_bl);
            println!(
                "  predicted bucket box in B: centre {} half {:?}",
                p(&bb.centre),
                bb.half_extents.as_slice()
            );
        }
    }
    Ok(())
}
