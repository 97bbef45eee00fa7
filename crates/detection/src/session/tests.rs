//! The sessions against their contract: what waits for what, what is stale, what is rejected,
//! and that a moving LHD does not move a truck given in the world frame.

use lhd_kinematics::{Inclinations, JointAngles, MachineConfig};
use lhd_pointcloud::synthetic::{Lidar, Scene};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use super::*;
use crate::fault::FaultReason;
use crate::inputs::{
    AngleSample, Cloud, Inclinometer, PoseFrame, PoseSample, SensorStatus, Stream, TruckPoseSample,
};
use crate::state::State;
use crate::truck::TruckPoseSource;
use crate::tunnel::{Mode, TunnelConfig};

const T0: i64 = 1_700_000_000_000_000;

fn machine() -> MachineConfig {
    toml::from_str(include_str!("../../../../config/machine.toml")).unwrap()
}

fn tunnel_cfg(mode: Mode) -> TunnelSessionConfig {
    TunnelSessionConfig {
        timing: TunnelTiming {
            lidar_period: 0.1,
            angle_period: 0.02,
            stale_periods: 3.0,
            angle_wait: 0.03,
            angle_history: 64,
        },
        inputs: TunnelInputs {
            accept_degraded_sensors: false,
            clock_tolerance: 0.02,
        },
        tunnel: TunnelConfig {
            mode,
            ..TunnelConfig::default()
        },
    }
}

fn frame(utime: i64, sensor: &str) -> Cloud {
    let f = Scene::drift_with_bucket(0.3).scan(&Lidar::default(), 3);
    Cloud {
        sensor: sensor.into(),
        utime,
        seq: 1,
        x: f.points.iter().map(|p| p[0]).collect(),
        y: f.points.iter().map(|p| p[1]).collect(),
        z: f.points.iter().map(|p| p[2]).collect(),
    }
}

fn incl(boom: f64) -> Inclinations {
    let m = crate::tunnel::MachineModel::from_config(&machine()).unwrap();
    m.device.inclinations(
        &JointAngles {
            boom,
            bucket: -boom,
        },
        0.0,
        0.0,
    )
}

fn no_lag() -> lhd_kinematics::LagConfig {
    lhd_kinematics::LagConfig {
        time_constant: 0.0,
        rate_window: 0.1,
    }
}

/// The boom angle the verdict's prediction used (from the predicted tooth tip's height).
fn boom_used(v: &TunnelVerdict) -> f64 {
    let m = crate::tunnel::MachineModel::from_config(&machine()).unwrap();
    let tip = v.tooth_tip().expect("a prediction");
    let mut best = (f64::INFINITY, 0.0);
    for k in 0..=2000 {
        let b = -0.4 + k as f64 * 0.0005;
        let p = m.device.pose(&JointAngles {
            boom: b,
            bucket: -b,
        });
        let e = (p.tooth_tip - tip).norm();
        if e < best.0 {
            best = (e, b);
        }
    }
    best.1
}

#[test]
fn paper_mode_judges_each_frame_at_once() {
    let mut s = TunnelSession::new(&tunnel_cfg(Mode::Paper), &machine()).unwrap();
    let v = s.cloud(frame(T0, "lidar"), T0 + 2_000);
    assert_eq!(v.len(), 1);
    assert_eq!(v[0].sensor, "lidar");
    assert_eq!(v[0].source_utime, T0);
    assert_ne!(v[0].result.state, State::Fault, "{:?}", v[0].result.fault);
    assert_eq!(s.next_deadline(), Some(T0 + 2_000 + 300_000));
}

#[test]
fn a_kinematic_frame_waits_for_the_sample_at_its_capture_time() {
    let mut s =
        TunnelSession::with_lag(&tunnel_cfg(Mode::Kinematic), &machine(), no_lag()).unwrap();
    assert!(
        s.angles(AngleSample::ok(T0 - 20_000, incl(0.0)), T0 - 19_000)
            .is_empty()
    );
    // The frame at T0 arrives before the sample at T0: it waits.
    assert!(s.cloud(frame(T0, "lidar"), T0 + 1_000).is_empty());
    assert_eq!(s.next_deadline(), Some(T0 + 1_000 + 30_000));
    // The sample at T0 releases it, judged with the angles at T0 (interpolation, not a hold).
    let v = s.angles(AngleSample::ok(T0, incl(0.2)), T0 + 1_500);
    assert_eq!(v.len(), 1);
    assert_eq!((v[0].received, v[0].judged), (T0 + 1_000, T0 + 1_500));
    assert!(
        (boom_used(&v[0]) - 0.2).abs() < 1e-3,
        "{}",
        boom_used(&v[0])
    );
    // A frame between samples is interpolated when the later one is there.
    s.angles(AngleSample::ok(T0 + 20_000, incl(0.3)), T0 + 20_500);
    let v = s.cloud(frame(T0 + 10_000, "lidar"), T0 + 21_000);
    assert_eq!(v.len(), 1);
    assert!((boom_used(&v[0]) - 0.25).abs() < 1e-3);
    // No sample comes: judged at the deadline with the newest one held.
    assert!(
        s.cloud(frame(T0 + 100_000, "lidar"), T0 + 101_000)
            .is_empty()
    );
    assert!(s.poll(T0 + 130_999).is_empty());
    let v = s.poll(T0 + 131_000);
    assert_eq!(v.len(), 1);
    assert_eq!(v[0].judged, T0 + 131_000);
    // 80 ms from the newest sample: stale.
    assert_eq!(
        v[0].result.fault,
        Some(FaultReason::StaleAngles {
            age_ms: 80,
            limit_ms: 60
        })
    );
    // A new frame while one waits: the waiting one is judged first.
    assert!(
        s.cloud(frame(T0 + 200_000, "lidar"), T0 + 200_500)
            .is_empty()
    );
    let v = s.cloud(frame(T0 + 300_000, "lidar"), T0 + 300_500);
    assert_eq!(v.len(), 1);
    assert_eq!(v[0].source_utime, T0 + 200_000);
    assert_eq!(s.flush(T0 + 301_000).len(), 1);
}

#[test]
fn bad_frames_and_silence_are_fault() {
    let mut s = TunnelSession::new(&tunnel_cfg(Mode::Paper), &machine()).unwrap();
    let v = s.cloud(frame(T0, "left_lidar"), T0);
    assert_eq!(
        v[0].result.fault,
        Some(FaultReason::UnknownLidar {
            sensor: "left_lidar".into()
        })
    );
    let v = s.cloud(frame(T0 + 50_000, "lidar"), T0);
    assert!(matches!(
        v[0].result.fault,
        Some(FaultReason::FrameRejected { .. })
    ));
    let v = s.undecodable(Stream::Clouds, "truncated".into(), T0);
    assert!(matches!(
        v[0].result.fault,
        Some(FaultReason::Undecodable { .. })
    ));
    assert!(s.poll(T0 + 299_999).is_empty());
    let v = s.poll(T0 + 300_000);
    assert_eq!(
        v[0].result.fault,
        Some(FaultReason::NoFrame {
            sensor: "lidar".into(),
            age_ms: 300
        })
    );
    // Repeated every period while silent, not more often.
    assert!(s.poll(T0 + 350_000).is_empty());
    assert_eq!(s.next_deadline(), Some(T0 + 400_000));
    assert_eq!(s.poll(T0 + 400_000).len(), 1);
    // A frame ends the silence.
    assert_eq!(s.cloud(frame(T0 + 450_000, "lidar"), T0 + 451_000).len(), 1);
    assert!(s.poll(T0 + 500_000).is_empty());
    let c = s.counters();
    assert_eq!(c.verdicts, 6);
    assert_eq!(c.faults, 5);
    let clouds = c.stream(Stream::Clouds);
    assert_eq!(
        (
            clouds.accepted,
            clouds.future,
            clouds.invalid,
            clouds.undecodable
        ),
        (1, 1, 1, 1)
    );
}

#[test]
fn one_sample_from_the_far_future_does_not_take_the_detector_out_of_service() {
    // The old angle history kept such a sample forever and faulted every frame after it.
    let mut s =
        TunnelSession::with_lag(&tunnel_cfg(Mode::Kinematic), &machine(), no_lag()).unwrap();
    s.angles(AngleSample::ok(i64::MAX - 5, incl(0.1)), T0);
    s.angles(AngleSample::ok(T0 + 3_600_000_000, incl(0.1)), T0);
    for k in 0..10 {
        let t = T0 + k * 20_000;
        s.angles(AngleSample::ok(t, incl(0.1)), t + 500);
    }
    let v = s.cloud(frame(T0 + 180_000, "lidar"), T0 + 181_000);
    assert_eq!(v.len(), 1);
    assert!(v[0].result.fault.is_none(), "{:?}", v[0].result.fault);
    assert_eq!(s.counters().stream(Stream::Angles).future, 2);
}

#[test]
fn each_lidar_has_its_mount_and_clock() {
    let mut m = machine();
    let mut side = m.lidars[0].clone();
    side.id = "side".into();
    side.position = [-2.0, 1.0, 2.6];
    side.clock_offset = 0.5;
    m.lidars.push(side);
    let mut s = TunnelSession::with_lag(&tunnel_cfg(Mode::Kinematic), &m, no_lag()).unwrap();
    for k in 0..20 {
        let t = T0 + k * 20_000;
        s.angles(AngleSample::ok(t, incl(0.0)), t);
    }
    let v = s.cloud(frame(T0 + 300_000, "lidar"), T0 + 380_000);
    let w = s.cloud(frame(T0 - 200_000, "side"), T0 + 380_000);
    assert_eq!((v.len(), w.len()), (1, 1));
    // The side sensor's clock runs 0.5 s behind: its frame is at T0 + 300 ms too.
    assert_eq!(w[0].source_utime, T0 + 300_000);
    let (pv, pw) = (
        v[0].prediction.as_ref().unwrap(),
        w[0].prediction.as_ref().unwrap(),
    );
    // Same bucket, seen from 1 m further left: 1 m further right in the side sensor's frame.
    let d = pw.bucket.centre - pv.bucket.centre;
    assert!((d - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-9, "{d:?}");
    // Each LiDAR falls silent on its own.
    let silent: Vec<String> = s
        .poll(T0 + 380_000 + 300_000)
        .into_iter()
        .map(|v| v.sensor)
        .collect();
    assert_eq!(silent, ["lidar", "side"]);
}

fn truck_cfg() -> TruckSessionConfig {
    TruckSessionConfig {
        timing: TruckTiming {
            angle_period: 0.02,
            truck_pose_period: 0.1,
            lhd_pose_period: 0.02,
            stale_periods: 3.0,
        },
        inputs: TruckInputs {
            accept_degraded_sensors: false,
            accept_uncertain_poses: false,
            clock_tolerance: 0.02,
        },
        truck: crate::truck::tests::det_cfg(),
    }
}

fn truck_session(cfg: &TruckSessionConfig) -> TruckSession {
    TruckSession::with_lag(cfg, &machine(), no_lag()).unwrap()
}

fn world_pose(utime: i64, pose: Isometry3<f64>) -> PoseSample {
    PoseSample {
        utime,
        pose,
        status: SensorStatus::Ok,
    }
}

/// The truck over the bed case of the detector's tests, as (angles at `t`, `T_BT`).
fn over_bed(s: &TruckSession, gap: f64, t: i64) -> (AngleSample, Isometry3<f64>) {
    let (mut a, p) = crate::truck::tests::bucket_over_bed(s.detector(), gap);
    a.utime = t;
    (a, p)
}

#[test]
fn missing_stale_and_bad_truck_inputs_are_fault() {
    let cfg = truck_cfg();
    let mut s = truck_session(&cfg);
    let (a, t_bt) = over_bed(&s, 0.6, T0);
    assert_eq!(s.poll(T0), None);
    let v = s.angles(a, T0).unwrap();
    assert_eq!(v.fault, Some(FaultReason::NoTruckPose));
    // Without a truck the bucket's pose is still known and reported.
    assert!(v.tooth_tip.x.is_finite(), "{v:?}");
    s.truck_pose(
        TruckPoseSample {
            sample: world_pose(T0, t_bt),
            frame: PoseFrame::Base,
        },
        T0,
    );
    let v = s
        .angles(
            AngleSample {
                utime: T0 + 20_000,
                ..a
            },
            T0 + 20_000,
        )
        .unwrap();
    assert!(v.fault.is_none(), "{v:?}");
    assert!((v.clearance - 0.45).abs() < 1e-6, "{v:?}");
    // The watchdog: nothing new for three angle periods is FAULT, stale at 60 ms.
    assert_eq!(s.next_deadline(), Some(T0 + 40_000));
    assert_eq!(s.poll(T0 + 40_000), None);
    assert_eq!(s.poll(T0 + 60_000), None);
    let v = s.poll(T0 + 80_001).unwrap();
    assert_eq!(
        v.fault,
        Some(FaultReason::StaleAngles {
            age_ms: 60,
            limit_ms: 60
        })
    );
    // Truck pose: three periods of 100 ms.
    let v = s
        .angles(
            AngleSample {
                utime: T0 + 300_001,
                ..a
            },
            T0 + 300_001,
        )
        .unwrap();
    assert_eq!(
        v.fault,
        Some(FaultReason::StaleTruckPose {
            age_ms: 300,
            limit_ms: 300
        })
    );
    // Sensor statuses, named.
    let mut s = truck_session(&cfg);
    s.truck_pose(
        TruckPoseSample {
            sample: world_pose(T0, t_bt),
            frame: PoseFrame::Base,
        },
        T0,
    );
    for (k, (sensor, status)) in [
        (Inclinometer::Boom, SensorStatus::Failed),
        (Inclinometer::Bucket, SensorStatus::NoData),
        (Inclinometer::Chassis, SensorStatus::Degraded),
        (Inclinometer::Boom, SensorStatus::Unknown(9)),
    ]
    .into_iter()
    .enumerate()
    {
        let mut b = AngleSample {
            utime: T0 + k as i64 * 1000,
            ..a
        };
        match sensor {
            Inclinometer::Boom => b.boom_status = status,
            Inclinometer::Bucket => b.bucket_status = status,
            Inclinometer::Chassis => b.chassis_status = status,
        }
        let v = s.angles(b, T0 + k as i64 * 1000).unwrap();
        assert_eq!(v.fault, Some(FaultReason::SensorStatus { sensor, status }));
        assert!(
            v.fault
                .as_ref()
                .unwrap()
                .to_string()
                .contains(sensor.name())
        );
    }
    // Inclinations no joint angle explains.
    let mut high = AngleSample {
        utime: T0 + 10_000,
        ..a
    };
    high.inclinations.boom = 1.3;
    assert!(matches!(
        s.angles(high, T0 + 10_000).unwrap().fault,
        Some(FaultReason::Kinematics(_))
    ));
    // NaN inclinations and a non-finite pose are rejected and counted, never judged.
    let mut nan = AngleSample {
        utime: T0 + 11_000,
        ..a
    };
    nan.inclinations.boom = f64::NAN;
    assert_eq!(s.angles(nan, T0 + 11_000), None);
    let mut bad = world_pose(T0 + 11_000, t_bt);
    bad.pose.translation.vector.x = f64::INFINITY;
    s.truck_pose(
        TruckPoseSample {
            sample: bad,
            frame: PoseFrame::Base,
        },
        T0 + 11_000,
    );
    let c = s.counters();
    assert_eq!(c.stream(Stream::Angles).invalid, 1);
    assert_eq!(c.stream(Stream::TruckPose).invalid, 1);
}

#[test]
fn degraded_and_uncertain_inputs_only_when_configured() {
    let mut cfg = truck_cfg();
    let mut s = truck_session(&cfg);
    let (mut a, t_bt) = over_bed(&s, 0.6, T0);
    a.boom_status = SensorStatus::Degraded;
    let mut p = world_pose(T0, t_bt);
    p.status = SensorStatus::Degraded;
    let tp = TruckPoseSample {
        sample: p,
        frame: PoseFrame::Base,
    };
    s.truck_pose(tp, T0);
    assert!(s.angles(a, T0).unwrap().fault.is_some());
    cfg.inputs.accept_degraded_sensors = true;
    let mut s = truck_session(&cfg);
    s.truck_pose(tp, T0);
    assert_eq!(
        s.angles(a, T0).unwrap().fault,
        Some(FaultReason::TruckPoseStatus(SensorStatus::Degraded))
    );
    cfg.inputs.accept_uncertain_poses = true;
    let mut s = truck_session(&cfg);
    s.truck_pose(tp, T0);
    assert!(s.angles(a, T0).unwrap().fault.is_none());
}

#[test]
fn a_fixed_truck_pose_needs_no_messages() {
    let probe = truck_session(&truck_cfg());
    let (a, t_bt) = over_bed(&probe, 0.6, T0);
    let mut cfg = truck_cfg();
    let q = t_bt.rotation.quaternion();
    cfg.truck.truck_pose = TruckPoseSource::Fixed {
        position: t_bt.translation.vector.into(),
        orientation: [q.w, q.i, q.j, q.k],
    };
    let mut s = truck_session(&cfg);
    assert!(!s.needs_truck_pose());
    let v = s.angles(a, T0).unwrap();
    assert!(
        v.fault.is_none() && (v.clearance - 0.45).abs() < 1e-6,
        "{v:?}"
    );
}

/// The LHD base in the world at `t` for an LHD driving along x at 1 m/s and turning at
/// 0.2 rad/s.
fn lhd_in_world(t: i64) -> Isometry3<f64> {
    let s = (t - T0) as f64 * 1e-6;
    Isometry3::from_parts(
        Translation3::new(s, 0.1 * s * s, 0.0),
        UnitQuaternion::from_euler_angles(0.0, 0.0, 0.2 * s),
    )
}

#[test]
fn a_truck_in_the_world_stays_put_while_the_lhd_moves() {
    // The truck pose comes at 10 Hz, the LHD's pose and the angles at 50 Hz. Each sample must
    // see the truck where it is at that sample's instant: given in the world frame, or in the
    // base frame at its own stamp and carried forward by the LHD's motion.
    for frame in [PoseFrame::World, PoseFrame::Base] {
        let mut s = truck_session(&truck_cfg());
        let (a, t_bt0) = over_bed(&s, 0.4, T0);
        // Where the truck is in the world: T_BT at T0 seen from the LHD's pose at T0.
        let t_wt = lhd_in_world(T0) * t_bt0;
        let mut worst = 0.0f64;
        for k in 0..50 {
            let t = T0 + k * 20_000;
            s.lhd_pose(world_pose(t, lhd_in_world(t)), t + 300);
            if k % 5 == 0 {
                let pose = match frame {
                    PoseFrame::World => t_wt,
                    PoseFrame::Base => lhd_in_world(t).inverse() * t_wt,
                };
                s.truck_pose(
                    TruckPoseSample {
                        sample: world_pose(t, pose),
                        frame,
                    },
                    t + 400,
                );
            }
            let v = s.angles(AngleSample { utime: t, ..a }, t + 500).unwrap();
            assert!(v.fault.is_none(), "{frame:?} {k}: {v:?}");
            let truth = s
                .detector()
                .judge(&a.inclinations, &(lhd_in_world(t).inverse() * t_wt), t);
            worst = worst.max((v.clearance - truth.clearance).abs());
        }
        assert!(worst < 1e-9, "{frame:?}: {worst}");
    }
    // Without LHD poses a world-frame truck cannot be placed.
    let mut s = truck_session(&truck_cfg());
    let (a, t_bt) = over_bed(&s, 0.4, T0);
    s.truck_pose(
        TruckPoseSample {
            sample: world_pose(T0, t_bt),
            frame: PoseFrame::World,
        },
        T0,
    );
    assert_eq!(s.angles(a, T0).unwrap().fault, Some(FaultReason::NoLhdPose));
}

#[test]
fn stamps_out_of_order_or_from_the_future_are_rejected() {
    let mut s = truck_session(&truck_cfg());
    let (a, t_bt) = over_bed(&s, 0.6, T0);
    let tp = |u: i64| TruckPoseSample {
        sample: world_pose(u, t_bt),
        frame: PoseFrame::Base,
    };
    s.truck_pose(tp(T0), T0);
    assert!(s.angles(a, T0).is_some());
    assert_eq!(s.angles(a, T0 + 1_000), None, "duplicate");
    assert_eq!(
        s.angles(AngleSample { utime: T0 - 1, ..a }, T0 + 1_000),
        None
    );
    assert_eq!(
        s.angles(
            AngleSample {
                utime: i64::MIN,
                ..a
            },
            T0 + 1_000
        ),
        None
    );
    assert_eq!(
        s.angles(
            AngleSample {
                utime: T0 + 20_001 + 1_000,
                ..a
            },
            T0 + 1_000
        ),
        None
    );
    s.truck_pose(tp(i64::MAX), T0);
    let c = s.counters();
    let angles = c.stream(Stream::Angles);
    assert_eq!(
        (
            angles.accepted,
            angles.duplicate,
            angles.out_of_order,
            angles.too_old,
            angles.future
        ),
        (1, 1, 1, 1, 1)
    );
    assert_eq!(c.stream(Stream::TruckPose).future, 1);
    // The good stream goes on.
    assert!(
        s.angles(
            AngleSample {
                utime: T0 + 20_000,
                ..a
            },
            T0 + 20_000
        )
        .unwrap()
        .fault
        .is_none()
    );
}
