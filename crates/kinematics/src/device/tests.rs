use super::*;
use nalgebra::Rotation3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The shipped `config/machine.toml` `[working_device]` table.
pub(crate) fn shipped_config() -> WorkingDeviceConfig {
    let text = include_str!("../../../../config/machine.toml");
    let v: toml::Table = toml::from_str(text).expect("machine.toml parses");
    v["working_device"]
        .clone()
        .try_into()
        .expect("working_device table")
}

fn device() -> WorkingDevice {
    WorkingDevice::new(shipped_config()).unwrap()
}

fn close(a: Point3<f64>, b: Point3<f64>, tol: f64) -> bool {
    (a - b).norm() <= tol
}

#[test]
fn shipped_defaults_are_the_shared_geometry() {
    let c = shipped_config();
    assert_eq!(c.boom_pivot, [0.0, 0.0, 1.9]);
    assert_eq!(c.boom_length, 3.2);
    assert_eq!(c.boom_limits, [-0.5, 0.85]);
    assert_eq!(c.bucket_limits, [-1.0, 1.0]);
    assert_eq!(c.bucket_width, 3.0);
    assert_eq!(c.tooth_tip, [1.75, 0.0, -0.35]);
    assert_eq!(c.bucket_profile.len(), 5);
}

/// Hand-worked tooth tips (the bucket profile rotated about the hinge by hand).
#[test]
fn forward_kinematics_matches_hand_worked_poses() {
    let d = device();
    let check = |q1: f64, q2: f64, tip: [f64; 3], hinge: [f64; 3]| {
        let p = d.pose(&JointAngles {
            boom: q1,
            bucket: q2,
        });
        let tip = Point3::from(tip);
        let hinge = Point3::from(hinge);
        assert!(
            close(p.tooth_tip, tip, 1e-5),
            "q=({q1},{q2}): tip {} vs {tip}",
            p.tooth_tip
        );
        assert!(close(p.bucket * Point3::origin(), hinge, 1e-5), "hinge");
        assert!(
            close(p.boom * Point3::new(3.2, 0.0, 0.0), hinge, 1e-5),
            "boom frame"
        );
    };
    // Level boom and bucket: hinge 3.2 m ahead of the pivot, tip = hinge + (1.75, 0, -0.35).
    check(0.0, 0.0, [4.95, 0.0, 1.55], [3.2, 0.0, 1.9]);
    // Boom lowered 0.5 rad, bucket back to level: hinge (3.2 cos .5, 0, 1.9 - 3.2 sin .5).
    check(
        -0.5,
        0.5,
        [4.558264, 0.0, 0.015838],
        [2.808264, 0.0, 0.365838],
    );
    // Bucket dumped by 90 degrees: (1.75, -0.35) in K becomes (-0.35, -1.75).
    check(
        0.0,
        -std::f64::consts::FRAC_PI_2,
        [2.85, 0.0, 0.15],
        [3.2, 0.0, 1.9],
    );
    // Boom up 30 degrees: hinge (2.771281, 0, 3.5); tip offset (1.690544, 0, 0.571891).
    check(
        std::f64::consts::FRAC_PI_6,
        0.0,
        [4.461825, 0.0, 4.071891],
        [2.771281, 0.0, 3.5],
    );
    // Boom up 30 degrees, bucket curled 60 degrees (K at 90 deg): offset (0.35, 0, 1.75).
    check(
        std::f64::consts::FRAC_PI_6,
        std::f64::consts::FRAC_PI_3,
        [3.121281, 0.0, 5.25],
        [2.771281, 0.0, 3.5],
    );
}

#[test]
fn forward_kinematics_agrees_with_the_dh_chain() {
    let d = device();
    let chain = d.dh_chain();
    let f = chain.frames(&[0.4, -0.3]).unwrap();
    let p = d.pose(&JointAngles {
        boom: 0.4,
        bucket: -0.3,
    });
    assert!((f[2].translation.vector - p.bucket.translation.vector).norm() < 1e-12);
    // The bucket frame's x axis is frame 2's x axis; its y is B's y (frame 2's -z).
    let kx = p.bucket.rotation * Vector3::x();
    let ky = p.bucket.rotation * Vector3::y();
    assert!((kx - f[2].rotation * Vector3::x()).norm() < 1e-12);
    assert!((ky - Vector3::y()).norm() < 1e-12);
    assert!((ky + f[2].rotation * Vector3::z()).norm() < 1e-12);
}

/// The inclinometer model written independently with rotation matrices:
/// `incl = asin(z_W . (R_WB d))`, `R_WB = Ry(-pitch) Rx(roll)`.
fn reading(a: f64, pitch: f64, roll: f64) -> f64 {
    let r_wb = Rotation3::from_axis_angle(&Vector3::y_axis(), -pitch)
        * Rotation3::from_axis_angle(&Vector3::x_axis(), roll);
    let d = Vector3::new(a.cos(), 0.0, a.sin());
    (r_wb * d).z.asin()
}

#[test]
fn inclinations_to_joint_angles_level_and_pitched() {
    let d = device();
    // Level: the readings are the absolute angles.
    let q = d
        .joint_angles(&Inclinations {
            boom: 0.3,
            bucket: 0.1,
            chassis_pitch: 0.0,
            chassis_roll: 0.0,
        })
        .unwrap();
    assert!((q.boom - 0.3).abs() < 1e-12 && (q.bucket + 0.2).abs() < 1e-12);
    // Pitched 0.1 rad nose up, no roll: every reading grows by the pitch.
    let q = d
        .joint_angles(&Inclinations {
            boom: 0.4,
            bucket: 0.2,
            chassis_pitch: 0.1,
            chassis_roll: 0.0,
        })
        .unwrap();
    assert!((q.boom - 0.3).abs() < 1e-12, "{q:?}");
    assert!((q.bucket + 0.2).abs() < 1e-12, "{q:?}");
}

#[test]
fn inclinations_to_joint_angles_with_pitch_and_roll() {
    // Near the fold two solutions merge into their midpoint: within half the ambiguity
    // tolerance (0.002 rad) of the truth.
    const TOL: f64 = 1.0e-3 + 1e-9;
    let d = device();
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    for _ in 0..2000 {
        let q = JointAngles {
            boom: rng.random_range(-0.5..0.85),
            bucket: rng.random_range(-1.0..1.0),
        };
        let (pitch, roll) = (rng.random_range(-0.3..0.3), rng.random_range(-0.3..0.3));
        let m = Inclinations {
            boom: reading(q.boom, pitch, roll),
            bucket: reading(q.boom + q.bucket, pitch, roll),
            chassis_pitch: pitch,
            chassis_roll: roll,
        };
        // The crate's own forward model agrees with the matrix form.
        let m2 = d.inclinations(&q, pitch, roll);
        assert!((m.boom - m2.boom).abs() < 1e-12 && (m.bucket - m2.bucket).abs() < 1e-12);
        let c = d.joint_angle_candidates(&m).unwrap();
        let found = c
            .as_slice()
            .iter()
            .any(|c| (c.boom - q.boom).abs() < TOL && (c.bucket - q.bucket).abs() < TOL);
        assert!(found, "true {q:?} not among {:?}", c.as_slice());
        match d.joint_angles(&m) {
            Ok(got) => {
                assert!(c.is_unique());
                assert!((got.boom - q.boom).abs() < TOL && (got.bucket - q.bucket).abs() < TOL);
            }
            Err(KinematicsError::Ambiguous { .. }) => {
                // Only when the bucket axis is steep (its mirror about the vertical is reachable).
                let a = q.boom + q.bucket;
                assert!(a.abs() > 0.5, "ambiguous at bucket axis angle {a}");
                assert!(!c.is_unique());
            }
            Err(e) => panic!("{e}"),
        }
    }
}

#[test]
fn roll_matters() {
    // With 0.3 rad of roll the naive "reading minus pitch" is wrong; the model is not.
    let d = device();
    let q = JointAngles {
        boom: 0.6,
        bucket: -0.4,
    };
    let m = Inclinations {
        boom: reading(0.6, 0.1, 0.3),
        bucket: reading(0.2, 0.1, 0.3),
        chassis_pitch: 0.1,
        chassis_roll: 0.3,
    };
    assert!((m.boom - 0.1 - 0.6).abs() > 0.01);
    let got = d.joint_angles(&m).unwrap();
    assert!((got.boom - q.boom).abs() < 1e-9 && (got.bucket - q.bucket).abs() < 1e-9);
}

#[test]
fn mounting_offsets_are_removed() {
    let mut cfg = shipped_config();
    cfg.sensors = SensorOffsets {
        boom: 0.05,
        bucket: -0.03,
        chassis_pitch: 0.01,
        chassis_roll: -0.02,
    };
    let d = WorkingDevice::new(cfg).unwrap();
    let q = JointAngles {
        boom: 0.2,
        bucket: 0.3,
    };
    let m = Inclinations {
        boom: reading(0.2, 0.1, 0.05) + 0.05,
        bucket: reading(0.5, 0.1, 0.05) - 0.03,
        chassis_pitch: 0.1 + 0.01,
        chassis_roll: 0.05 - 0.02,
    };
    assert_eq!(d.inclinations(&q, 0.1, 0.05), m);
    let got = d.joint_angles(&m).unwrap();
    assert!((got.boom - q.boom).abs() < 1e-9 && (got.bucket - q.bucket).abs() < 1e-9);
}

#[test]
fn bucket_past_vertical_is_ambiguous() {
    let d = device();
    // q1 + q2 = 1.7 rad: the axis is past the vertical; its mirror 1.44 rad gives q2 = 0.64.
    let m = d.inclinations(
        &JointAngles {
            boom: 0.8,
            bucket: 0.9,
        },
        0.0,
        0.0,
    );
    assert!(matches!(
        d.joint_angles(&m),
        Err(KinematicsError::Ambiguous { .. })
    ));
    let c = d.joint_angle_candidates(&m).unwrap();
    let mut q2: Vec<f64> = c.as_slice().iter().map(|c| c.bucket).collect();
    q2.sort_by(f64::total_cmp);
    assert_eq!(q2.len(), 2);
    assert!((q2[0] - (std::f64::consts::PI - 1.7 - 0.8)).abs() < 1e-9);
    assert!((q2[1] - 0.9).abs() < 1e-9);
}

#[test]
fn bad_inclinations_are_errors() {
    let d = device();
    let level = |boom, bucket| Inclinations {
        boom,
        bucket,
        chassis_pitch: 0.0,
        chassis_roll: 0.0,
    };
    assert!(matches!(
        d.joint_angles(&level(f64::NAN, 0.0)),
        Err(KinematicsError::NotFinite { .. })
    ));
    assert!(matches!(
        d.joint_angles(&level(0.0, f64::INFINITY)),
        Err(KinematicsError::NotFinite { .. })
    ));
    // Boom above its limit (0.85 + tolerance).
    assert!(matches!(
        d.joint_angles(&level(1.2, 1.2)),
        Err(KinematicsError::JointOutOfRange { joint: "boom", .. })
    ));
    // Bucket 1.5 rad below the boom: beyond -1.0.
    assert!(matches!(
        d.joint_angles(&level(0.0, -1.5)),
        Err(KinematicsError::JointOutOfRange {
            joint: "bucket",
            ..
        })
    ));
    // Readings beyond +-90 degrees are not inclinations.
    assert!(d.joint_angles(&level(0.0, 2.0)).is_err());
    let tilted = Inclinations {
        boom: 0.0,
        bucket: 0.0,
        chassis_pitch: 0.6,
        chassis_roll: 0.0,
    };
    assert!(matches!(
        d.joint_angles(&tilted),
        Err(KinematicsError::TiltOutOfRange { .. })
    ));
    // Within the tolerance just outside a limit is accepted.
    assert!(d.joint_angles(&level(0.86, 0.86)).is_ok());
}

#[test]
fn key_points_stay_rigid() {
    let d = device();
    let local = d.key_points_local();
    assert_eq!(local.len(), 12);
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for _ in 0..500 {
        let q = JointAngles {
            boom: rng.random_range(-3.0..3.0),
            bucket: rng.random_range(-3.0..3.0),
        };
        let p = d.pose(&q);
        for i in 0..local.len() {
            for j in 0..local.len() {
                let dl = (local[i] - local[j]).norm();
                let db = (p.key_points[i] - p.key_points[j]).norm();
                assert!((dl - db).abs() < 1e-12);
            }
            let tip_l = (local[i] - d.tooth_tip_local()).norm();
            assert!(((p.key_points[i] - p.tooth_tip).norm() - tip_l).abs() < 1e-12);
        }
        // The hinge stays at boom_length from the pivot.
        let hinge = p.bucket * Point3::origin();
        assert!(((hinge - Point3::new(0.0, 0.0, 1.9)).norm() - 3.2).abs() < 1e-12);
        // The bucket frame stays in the machine plane: K's y is B's y.
        assert!((p.bucket.rotation * Vector3::y() - Vector3::y()).norm() < 1e-12);
    }
}

#[test]
fn bucket_box_bounds_the_key_points_tightly() {
    let d = device();
    let (c, h) = d.bucket_box_local();
    assert!((h - Vector3::new(0.95, 1.5, 0.675)).norm() < 1e-12);
    assert!((c.translation.vector - Vector3::new(0.8, 0.0, 0.275)).norm() < 1e-12);
}

#[test]
fn boom_boxes_follow_the_boom() {
    let d = device();
    let p = d.pose(&JointAngles {
        boom: 0.3,
        bucket: 0.0,
    });
    let boxes = d.boom_boxes(&p);
    assert_eq!(boxes.len(), 2);
    for (iso, half) in boxes {
        assert!((half - Vector3::new(1.6, 0.15, 0.175)).norm() < 1e-12);
        let c = iso * Point3::origin();
        assert!((c.y.abs() - 1.0).abs() < 1e-12);
        assert!((c.x - 1.6 * 0.3f64.cos()).abs() < 1e-12);
        assert!((c.z - 1.9 - 1.6 * 0.3f64.sin()).abs() < 1e-12);
    }
}

#[test]
fn bad_configs_are_rejected() {
    let mut c = shipped_config();
    c.bucket_profile.swap(0, 2); // no longer convex
    assert!(matches!(
        WorkingDevice::new(c),
        Err(KinematicsError::Config(_))
    ));
    let mut c = shipped_config();
    c.boom_length = -1.0;
    assert!(WorkingDevice::new(c).is_err());
    let mut c = shipped_config();
    c.boom_limits = [0.5, 0.2];
    assert!(WorkingDevice::new(c).is_err());
    let mut c = shipped_config();
    c.tooth_tip[0] = f64::NAN;
    assert!(WorkingDevice::new(c).is_err());
}
