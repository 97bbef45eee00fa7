use super::*;
use crate::inputs::AngleSample;
use lhd_geometry::AabbConfig;
use lhd_geometry::truck::{BedConfig, TruckModelKind};
use lhd_kinematics::SensorOffsets;
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The shared default geometry (as in config/machine.toml; the system test checks the shipped
/// files end to end).
pub(crate) fn device_cfg() -> WorkingDeviceConfig {
    WorkingDeviceConfig {
        boom_pivot: [0.0, 0.0, 1.9],
        boom_length: 3.2,
        boom_limits: [-0.5, 0.85],
        bucket_limits: [-1.0, 1.0],
        limit_tolerance: 0.02,
        ambiguity_tolerance: 0.002,
        max_chassis_tilt: 0.35,
        bucket_width: 3.0,
        bucket_profile: vec![
            [-0.15, 0.95],
            [-0.15, -0.25],
            [0.20, -0.40],
            [1.60, -0.35],
            [0.90, 0.55],
        ],
        tooth_tip: [1.75, 0.0, -0.35],
        boom_arm_width: 0.3,
        boom_arm_thickness: 0.35,
        boom_arm_y: vec![-1.0, 1.0],
        sensors: SensorOffsets::default(),
    }
}

pub(crate) fn truck_cfg(model: TruckModelKind) -> TruckConfig {
    TruckConfig {
        model,
        bed: BedConfig {
            length: 5.6,
            width: 3.0,
            floor_bottom: 1.4,
            floor_thickness: 0.1,
            wall_thickness: 0.1,
            side_wall_top: 2.9,
            front_wall_top: 3.1,
            tail_top: 1.9,
        },
        cab: AabbConfig {
            min: [5.8, -1.5, 0.6],
            max: [7.6, -0.3, 2.6],
        },
        chassis: AabbConfig {
            min: [0.0, -1.5, 0.4],
            max: [7.6, 1.5, 1.4],
        },
        naive: AabbConfig {
            min: [0.0, -1.5, 0.4],
            max: [5.7, 1.5, 3.1],
        },
    }
}

pub(crate) fn det_cfg() -> TruckDetectorConfig {
    TruckDetectorConfig {
        thresholds: Thresholds {
            collision: 0.15,
            warning: 0.5,
        },
        clearance_margin: 0.0,
        bucket_box: BucketBox::Exact,
        truck_pose: TruckPoseSource::Topic,
    }
}

fn detector(model: TruckModelKind) -> TruckDetector {
    TruckDetector::new(det_cfg(), device_cfg(), &truck_cfg(model)).unwrap()
}

pub(crate) const NOW: i64 = 1_000_000_000;

pub(crate) fn angles_for(d: &TruckDetector, q: JointAngles) -> AngleSample {
    AngleSample::ok(NOW - 5_000, d.device().inclinations(&q, 0.0, 0.0))
}

fn pose(t_bt: Isometry3<f64>) -> Isometry3<f64> {
    t_bt
}

/// The truck parked across the LHD's path (its x axis along B's -y), so that the point
/// `(x_t, y_t, z_t)` of T lands on `at` in B.
fn truck_across(at: Point3<f64>, t_point: Point3<f64>) -> Isometry3<f64> {
    let rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -std::f64::consts::FRAC_PI_2);
    let t = at - rot * t_point;
    Isometry3::from_parts(Translation3::from(t), rot)
}

/// Bucket level (q1 + q2 = 0) over the bed's middle, its box bottom `gap` above the floor.
pub(crate) fn bucket_over_bed(d: &TruckDetector, gap: f64) -> (AngleSample, Isometry3<f64>) {
    let q = JointAngles {
        boom: 0.5,
        bucket: -0.5,
    };
    let (_, k) = d.device().frames(&q);
    let b = d.bucket_box(BucketBox::Exact, &k);
    let bottom = b.centre.z - b.half_extents.z;
    // Bed middle in T: x halfway between the tail's inner face and the front wall, y = 0.
    let bed_mid = Point3::new((0.1 + 5.6) / 2.0, 0.0, 1.5);
    let t = truck_across(Point3::new(b.centre.x, b.centre.y, bottom - gap), bed_mid);
    (angles_for(d, q), pose(t))
}

#[test]
fn bucket_inside_open_bed_is_no_alarm_but_naive_box_alarms() {
    for gap in [0.3, 0.6, 1.0] {
        let parts = detector(TruckModelKind::Parts);
        let (a, p) = bucket_over_bed(&parts, gap);
        let v = parts.judge(&a.inclinations, &p, a.utime);
        assert_ne!(v.state, State::Collision, "gap {gap}: {v:?}");
        assert_ne!(v.state, State::Fault, "{v:?}");
        // The bucket is 0.45 m from each side wall horizontally and `gap` above the floor.
        assert!(v.clearance >= gap.min(0.45) - 1e-6, "{v:?}");
        assert!(v.sat_value > 0.0, "{v:?}");
        if gap < 0.45 {
            assert_eq!(v.part, "floor");
        }
        let naive = detector(TruckModelKind::Naive);
        let v = naive.judge(&a.inclinations, &p, a.utime);
        assert_eq!(v.state, State::Collision, "naive gap {gap}: {v:?}");
        assert!(v.clearance < 0.0 && v.sat_value < 0.0);
        assert_eq!(v.part, "truck");
    }
}

#[test]
fn the_clearance_margin_is_subtracted_before_the_thresholds() {
    let exact = detector(TruckModelKind::Parts);
    let margined = TruckDetector::new(
        TruckDetectorConfig {
            clearance_margin: 0.05,
            ..det_cfg()
        },
        device_cfg(),
        &truck_cfg(TruckModelKind::Parts),
    )
    .unwrap();
    // 0.17 m above the bed floor: WARNING exactly, COLLISION with 5 cm of margin.
    let (a, p) = bucket_over_bed(&exact, 0.17);
    let v0 = exact.judge(&a.inclinations, &p, a.utime);
    let v1 = margined.judge(&a.inclinations, &p, a.utime);
    assert!((v0.clearance - 0.17).abs() < 1e-6, "{v0:?}");
    assert!((v0.clearance - v1.clearance - 0.05).abs() < 1e-9);
    assert_eq!((v0.state, v1.state), (State::Warning, State::Collision));
    for bad in [-0.01, f64::NAN] {
        let cfg = TruckDetectorConfig {
            clearance_margin: bad,
            ..det_cfg()
        };
        assert!(TruckDetector::new(cfg, device_cfg(), &truck_cfg(TruckModelKind::Parts)).is_err());
    }
}

/// The truck placed so that its near side wall (right_wall: y_T in [-1.5, -1.4], which faces
/// the LHD with this pose) has its top `dz` below the bucket's lowest key point, its
/// thickness centred under it.
fn bucket_over_near_wall(
    d: &TruckDetector,
    q: JointAngles,
    dz: f64,
) -> (AngleSample, Isometry3<f64>) {
    let p = d.device().pose(&q);
    let low = p
        .key_points
        .iter()
        .copied()
        .min_by(|a, b| a.z.total_cmp(&b.z))
        .unwrap();
    let wall_top_mid = Point3::new(2.85, -1.45, 2.9);
    let t = truck_across(Point3::new(low.x, 0.0, low.z - dz), wall_top_mid);
    (angles_for(d, q), pose(t))
}

#[test]
fn bucket_striking_side_wall_top_is_collision_naming_the_wall() {
    let d = detector(TruckModelKind::Parts);
    for q in [
        JointAngles {
            boom: 0.5,
            bucket: -0.5,
        },
        JointAngles {
            boom: 0.7,
            bucket: -0.2,
        },
    ] {
        // 5 cm into the wall top.
        let (a, p) = bucket_over_near_wall(&d, q, -0.05);
        let v = d.judge(&a.inclinations, &p, a.utime);
        assert_eq!(v.state, State::Collision, "{v:?}");
        assert_eq!(v.part, "right_wall", "{v:?}");
        assert!(v.clearance < 0.0 && v.clearance >= -0.05 - 1e-6, "{v:?}");
        assert!(v.sat_value < 0.0);
        // 10 cm above it: still below the 0.15 m threshold.
        let (a, p) = bucket_over_near_wall(&d, q, 0.10);
        let v = d.judge(&a.inclinations, &p, a.utime);
        assert_eq!(v.state, State::Collision, "{v:?}");
        assert_eq!(v.part, "right_wall");
        assert!((v.clearance - 0.10).abs() < 1e-6, "{v:?}");
        assert!(v.sat_value > 0.0 && v.sat_value <= v.clearance + 1e-9);
        // 30 cm above: WARNING; 80 cm: CLEAR.
        let (a, p) = bucket_over_near_wall(&d, q, 0.30);
        assert_eq!(d.judge(&a.inclinations, &p, a.utime).state, State::Warning);
        let (a, p) = bucket_over_near_wall(&d, q, 0.80);
        let v = d.judge(&a.inclinations, &p, a.utime);
        assert_eq!(v.state, State::Clear, "{v:?}");
        assert!((v.clearance - 0.80).abs() < 1e-6, "{v:?}");
        // The closest points are 0.8 m apart, the one on the bucket is its lowest point.
        assert!(((v.closest_truck - v.closest_bucket).norm() - 0.8).abs() < 1e-6);
    }
}

#[test]
fn ambiguous_inclinations_take_the_worst_solution() {
    let d = detector(TruckModelKind::Parts);
    // Boom high, bucket curled 0.9 rad: the bucket axis is 1.7 rad up, past the vertical; the
    // mirror solution has q2 = pi - 1.7 - 0.8.
    let truth = JointAngles {
        boom: 0.8,
        bucket: 0.9,
    };
    let mirror = JointAngles {
        boom: 0.8,
        bucket: std::f64::consts::PI - 1.7 - 0.8,
    };
    let a = angles_for(&d, truth);
    // Put the wall just under the mirror pose's lowest point: the mirror collides.
    let (_, p_mirror) = bucket_over_near_wall(&d, mirror, -0.02);
    let v = d.judge(&a.inclinations, &p_mirror, a.utime);
    assert_eq!(v.candidates, 2);
    assert_eq!(v.state, State::Collision, "{v:?}");
    // And the same with the wall under the true pose.
    let (_, p_truth) = bucket_over_near_wall(&d, truth, -0.02);
    let v = d.judge(&a.inclinations, &p_truth, a.utime);
    assert_eq!(v.state, State::Collision, "{v:?}");
    let q = v.joint_angles.unwrap();
    assert!(
        (q.bucket - truth.bucket).abs() < 1e-9,
        "worst is the true pose here: {q:?}"
    );
}

/// Random poses: the verdict's values are consistent with each other and with an exact
/// distance computed independently (parry's dispatcher on the hull and each part's cuboid).
#[test]
fn verdicts_are_consistent_on_random_poses() {
    let d = detector(TruckModelKind::Parts);
    let hull =
        parry3d_f64::shape::ConvexPolyhedron::from_convex_hull(d.device().key_points_local())
            .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut states = [0usize; 4];
    let mut gaps = Vec::new();
    let (mut box_only_overlap, mut penetrating) = (0usize, 0usize);
    for _ in 0..3000 {
        let q = JointAngles {
            boom: rng.random_range(-0.5..0.85),
            bucket: rng.random_range(-1.0..1.0),
        };
        let yaw = rng.random_range(-3.2..3.2);
        let t = Isometry3::new(
            Vector3::new(
                rng.random_range(2.0..9.0),
                rng.random_range(-6.0..6.0),
                rng.random_range(-1.5..1.5),
            ),
            Vector3::z() * yaw,
        );
        let a = angles_for(&d, q);
        let v = d.judge(&a.inclinations, &t, a.utime);
        states[v.state.as_i8() as usize] += 1;
        if v.state == State::Fault {
            assert!(
                matches!(v.fault, Some(FaultReason::Kinematics(_))) || v.candidates == 0,
                "{v:?}"
            );
            continue;
        }
        if v.sat_value > 0.0 {
            assert!(v.clearance >= v.sat_value - 1e-9, "{v:?}");
            if v.clearance < 1.0 {
                gaps.push(v.clearance - v.sat_value);
            }
        } else {
            assert_ne!(v.state, State::Clear, "{v:?}");
            if v.clearance > 0.0 {
                box_only_overlap += 1;
            }
        }
        if v.clearance < 0.0 {
            penetrating += 1;
        }
        if v.candidates == 1 {
            // The angles the detector used (near the fold the two solutions merge into their
            // midpoint, up to 1 mrad from the truth).
            let used = v.joint_angles.unwrap();
            assert!(
                (used.boom - q.boom).abs() < 1.001e-3 && (used.bucket - q.bucket).abs() < 1.001e-3
            );
            let q = used;
            let (_, k) = d.device().frames(&q);
            let mut exact = f64::INFINITY;
            for part in d.truck().parts() {
                let b = part.local.transformed(&t);
                let dist = parry3d_f64::query::distance(&k, &hull, &b.pose(), &b.cuboid()).unwrap();
                exact = exact.min(dist);
            }
            if v.clearance > 0.0 {
                assert!(
                    (v.clearance - exact).abs() < 1e-6,
                    "{} vs {exact}",
                    v.clearance
                );
                assert!(((v.closest_truck - v.closest_bucket).norm() - v.clearance).abs() < 1e-6);
            } else {
                assert!(exact < 1e-9);
            }
            assert!((v.tooth_tip - d.device().pose(&q).tooth_tip).norm() < 1e-12);
        }
    }
    gaps.sort_by(f64::total_cmp);
    eprintln!(
        "states {states:?}; SAT overlap but hull clear: {box_only_overlap}, hull penetrating: \
         {penetrating}; exact - SAT (separated, clearance < 1 m): median {:.3} m, max {:.3} m \
         over {}",
        gaps[gaps.len() / 2],
        gaps[gaps.len() - 1],
        gaps.len()
    );
    // The sweep covers every non-fault state.
    assert!(
        states[0] > 100 && states[1] > 50 && states[2] > 50,
        "{states:?}"
    );
}

/// How much larger the paper's PCA box is than the bucket's known box (the figure is pose
/// independent: both boxes move rigidly with the bucket).
#[test]
fn pca_box_is_larger_than_the_exact_box() {
    let d = detector(TruckModelKind::Parts);
    let mut ratios = Vec::new();
    for q in [
        JointAngles {
            boom: 0.0,
            bucket: 0.0,
        },
        JointAngles {
            boom: 0.6,
            bucket: -0.9,
        },
    ] {
        let (_, k) = d.device().frames(&q);
        let exact = d.bucket_box(BucketBox::Exact, &k);
        let pca = d.bucket_box(BucketBox::Pca, &k);
        let pose = d.device().pose(&q);
        for p in &pose.key_points {
            assert!(exact.contains_point(p, 1e-9) && pca.contains_point(p, 1e-9));
        }
        ratios.push(pca.volume() / exact.volume());
    }
    eprintln!("PCA / exact bucket box volume: {ratios:?}");
    assert!((ratios[0] - ratios[1]).abs() < 1e-6);
    assert!(ratios[0] > 1.0, "{ratios:?}");
}
