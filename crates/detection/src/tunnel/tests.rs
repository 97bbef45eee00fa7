use super::*;
use crate::state::State;
use lhd_geometry::{Obb, TriangulatedHull};
use lhd_kinematics::WorkingDevice;
use lhd_pointcloud::Point;
use lhd_pointcloud::synthetic::{Frame, Hit, Lidar, Scene, SceneBox};
use lhd_pointcloud::{reference, voxel_grid};
use nalgebra::Vector3;
use nalgebra::{Isometry3, Point3};

fn detector(mode: Mode, refine: bool) -> TunnelDetector {
    TunnelDetector::new(TunnelConfig {
        mode,
        distance: DistanceConfig {
            refine,
            ..DistanceConfig::default()
        },
        ..TunnelConfig::default()
    })
    .unwrap()
}

fn frame(scene: &Scene, lidar: &Lidar) -> Frame {
    scene.scan(lidar, 11)
}

fn prediction(b: &SceneBox) -> Prediction {
    let bucket = Obb::new(&b.pose, b.half);
    Prediction {
        bucket,
        machine: Vec::new(),
        tooth_tip_base: None,
        bucket_vertices: bucket.vertices().to_vec(),
    }
}

/// Per voxel of the detector's grid: true when most of its points hit the bucket (box 0).
fn bucket_truth(cfg: &TunnelConfig, f: &Frame) -> Vec<bool> {
    let kept: Vec<(Point, Hit)> = f
        .points
        .iter()
        .zip(&f.hits)
        .filter(|(p, _)| lhd_pointcloud::dist2(p, &[0.0; 3]) < cfg.max_range * cfg.max_range)
        .map(|(p, h)| (*p, *h))
        .collect();
    let pts: Vec<Point> = kept.iter().map(|k| k.0).collect();
    let g = voxel_grid(&pts, cfg.voxel_leaf).unwrap();
    let mut votes = vec![(0usize, 0usize); g.len()];
    for (i, &v) in g.voxel_of_point.iter().enumerate() {
        let e = &mut votes[v as usize];
        if kept[i].1 == Hit::Box(0) {
            e.0 += 1;
        }
        e.1 += 1;
    }
    votes.iter().map(|&(b, n)| 2 * b > n).collect()
}

/// (share of bucket-labelled voxels that are truly bucket, share of true bucket voxels found).
fn bucket_precision_recall(r: &TunnelResult, truth: &[bool]) -> (f64, f64) {
    assert_eq!(r.roles.len(), truth.len());
    let labelled = r.roles.iter().filter(|&&x| x == Role::Bucket).count();
    let hits = r
        .roles
        .iter()
        .zip(truth)
        .filter(|&(&x, &t)| x == Role::Bucket && t)
        .count();
    let real = truth.iter().filter(|&&t| t).count();
    (
        hits as f64 / labelled.max(1) as f64,
        hits as f64 / real.max(1) as f64,
    )
}

#[test]
fn paper_mode_is_right_at_half_and_fifth_metre_gaps() {
    for (gap, want) in [
        (0.5, None),
        (0.2, Some(State::Warning)),
        (0.8, Some(State::Clear)),
    ] {
        let d = detector(Mode::Paper, true);
        let f = frame(&Scene::drift_with_bucket(gap), &Lidar::default());
        let r = d.judge(&f.points, BucketPose::NotUsed);
        assert_ne!(r.state, State::Fault, "gap {gap}: {:?}", r.fault);
        assert!(
            (r.clearance - gap).abs() < 0.03,
            "gap {gap}: clearance {}",
            r.clearance
        );
        if let Some(s) = want {
            assert_eq!(r.state, s, "gap {gap}");
        }
        let (precision, recall) = bucket_precision_recall(&r, &bucket_truth(d.config(), &f));
        assert!(
            precision > 0.99 && recall > 0.95,
            "gap {gap}: {precision} {recall}"
        );
    }
}

#[test]
fn refinement_removes_the_voxel_centroid_bias() {
    // paper-notes.md point 1: at 0.13-0.14 m the voxel distance reads above 0.15 m.
    for gap in [0.12, 0.13, 0.14] {
        let f = frame(&Scene::drift_with_bucket(gap), &Lidar::default());
        let raw = detector(Mode::Paper, false).judge(&f.points, BucketPose::NotUsed);
        let refined = detector(Mode::Paper, true).judge(&f.points, BucketPose::NotUsed);
        assert!(
            raw.voxel_clearance > gap + 0.01,
            "gap {gap}: voxel clearance {} shows no bias",
            raw.voxel_clearance
        );
        assert!(
            (refined.clearance - gap).abs() < 0.03 && refined.clearance < raw.clearance,
            "gap {gap}: refined {} raw {}",
            refined.clearance,
            raw.clearance
        );
        assert_eq!(
            refined.state,
            State::Collision,
            "gap {gap}: {}",
            refined.clearance
        );
    }
}

#[test]
fn refined_clearance_is_the_exact_minimum_over_original_points() {
    let lidar = Lidar {
        columns: 160,
        rows: 80,
        ..Lidar::default()
    };
    for gap in [0.05, 0.3, 0.6] {
        let d = detector(Mode::Kinematic, true);
        let scene = Scene::drift_with_bucket(gap);
        let f = frame(&scene, &lidar);
        let r = d.judge(
            &f.points,
            BucketPose::Predicted(&prediction(&scene.boxes[0])),
        );
        assert_ne!(r.state, State::Fault, "{:?}", r.fault);
        let kept = lhd_pointcloud::range_filter(&f.points, d.config().max_range).unwrap();
        let g = voxel_grid(&kept.points, d.config().voxel_leaf).unwrap();
        let of = |role: Role| -> Vec<Point> {
            kept.points
                .iter()
                .zip(&g.voxel_of_point)
                .filter(|(_, v)| r.roles[**v as usize] == role)
                .map(|(p, _)| *p)
                .collect()
        };
        let (want, _, _) =
            reference::closest_pair(&of(Role::Bucket), &of(Role::Environment)).unwrap();
        assert!(r.clearance <= r.observed_clearance);
        assert!(
            (r.observed_clearance - want).abs() < 1e-12,
            "gap {gap}: {} vs {want}",
            r.observed_clearance
        );
    }
}

#[test]
fn judging_the_wire_arrays_is_judging_the_points() {
    let scene = Scene::drift_with_bucket(0.2);
    let f = frame(&scene, &Lidar::default());
    let (x, y, z): (Vec<f32>, Vec<f32>, Vec<f32>) = (
        f.points.iter().map(|p| p[0]).collect(),
        f.points.iter().map(|p| p[1]).collect(),
        f.points.iter().map(|p| p[2]).collect(),
    );
    let pred = prediction(&scene.boxes[0]);
    for (mode, pose) in [
        (Mode::Paper, BucketPose::NotUsed),
        (Mode::Kinematic, BucketPose::Predicted(&pred)),
    ] {
        let d = detector(mode, true);
        let mut a = d.judge(&f.points, pose);
        let mut b = d.judge_xyz(&x, &y, &z, pose);
        assert_ne!(a.state, State::Fault, "{:?}", a.fault);
        (a.times, b.times) = (StageTimes::default(), StageTimes::default());
        // (Debug text: a NaN clearance, as paper mode's model clearance, equals itself.)
        assert!(
            format!("{a:?}") == format!("{b:?}"),
            "{mode:?}: results differ"
        );
        // Arrays of different lengths are FAULT, never a guess.
        let r = d.judge_xyz(&x, &y[1..], &z, pose);
        assert_eq!(r.state, State::Fault);
        assert!(r.fault.unwrap().to_string().contains("differ in length"));
    }
}

#[test]
fn model_clearance_is_the_exact_minimum_over_original_points() {
    // The model distance skips voxels by their centroids and radii: it must still be the
    // minimum of the hull distance over every original point of the environment.
    let lidar = Lidar {
        columns: 160,
        rows: 80,
        ..Lidar::default()
    };
    for gap in [0.05, 0.3, 0.6, 0.9] {
        let d = detector(Mode::Kinematic, true);
        let scene = Scene::drift_with_bucket(gap);
        let f = frame(&scene, &lidar);
        let pred = prediction(&scene.boxes[0]);
        let r = d.judge(&f.points, BucketPose::Predicted(&pred));
        assert_ne!(r.state, State::Fault, "{:?}", r.fault);
        let kept = lhd_pointcloud::range_filter(&f.points, d.config().max_range).unwrap();
        let g = voxel_grid(&kept.points, d.config().voxel_leaf).unwrap();
        let hull =
            parry3d_f64::shape::ConvexPolyhedron::from_convex_hull(&pred.bucket_vertices).unwrap();
        let hd = TriangulatedHull::new(&hull);
        let want = kept
            .points
            .iter()
            .zip(&g.voxel_of_point)
            .filter(|(_, v)| r.roles[**v as usize] == Role::Environment)
            .map(|(p, _)| hd.distance_to_point(&Point3::new(p[0] as f64, p[1] as f64, p[2] as f64)))
            .fold(f64::INFINITY, f64::min);
        assert!(want.is_finite() && want > 0.0, "gap {gap}: {want}");
        assert_eq!(r.model_clearance, want, "gap {gap}");
    }
}

#[test]
fn paper_mode_merges_the_bucket_into_the_tunnel_below_five_centimetres() {
    let d = detector(Mode::Paper, true);
    for gap in [0.02, 0.03] {
        let f = frame(&Scene::drift_with_bucket(gap), &Lidar::default());
        let r = d.judge(&f.points, BucketPose::NotUsed);
        let (precision, recall) = bucket_precision_recall(&r, &bucket_truth(d.config(), &f));
        // What happens: the bucket joins the tunnel's cluster, and the "second largest
        // cluster" is a fragment elsewhere (or there is none: FAULT). Either way, the paper's
        // bucket segment is not the bucket.
        assert!(
            r.state == State::Fault || recall < 0.1,
            "gap {gap}: {:?} sizes {:?} precision {precision} recall {recall}",
            r.state,
            r.counts.largest
        );
    }
}

#[test]
fn kinematic_mode_is_right_down_to_contact() {
    let d = detector(Mode::Kinematic, true);
    for (gap, want) in [
        (0.0, State::Collision),
        (0.02, State::Collision),
        (0.05, State::Collision),
        (0.1, State::Collision),
        (0.25, State::Warning),
        (0.8, State::Clear),
    ] {
        let scene = Scene::drift_with_bucket(gap);
        let f = frame(&scene, &Lidar::default());
        let r = d.judge(
            &f.points,
            BucketPose::Predicted(&prediction(&scene.boxes[0])),
        );
        assert_eq!(
            r.state, want,
            "gap {gap}: clearance {} {:?}",
            r.clearance, r.fault
        );
        // Beyond the bucket margin plus a voxel, the clearance is the true one: the gap, or
        // the floor 0.7 m under the bucket (hidden behind the bucket from the LiDAR, but
        // the model's distance sees the floor around it).
        if gap >= 0.15 {
            let measured = r.observed_clearance.min(r.model_clearance);
            assert!(
                (measured - gap.min(0.7)).abs() < 0.03,
                "gap {gap}: {measured}"
            );
            // The wall beside the bucket (or the floor under it) is hidden behind it; its
            // plane, continued, is at the true distance, reported minus the margin and at
            // most the allowance for carrying a surface that rough that far into the shadow.
            if let Some(h) = r.hidden {
                let sh = d.config().shadow;
                let most = sh.roughness_allowance(h.roughness, h.carried);
                let below = gap.min(0.7) - sh.margin - h.clearance;
                assert!(
                    below > -0.01 && below < most + 0.01,
                    "gap {gap}: hidden {h:?}"
                );
            }
            assert!(r.clearance <= measured);
        } else {
            assert!(r.clearance < d.config().thresholds.collision, "gap {gap}");
        }
        let (precision, recall) = bucket_precision_recall(&r, &bucket_truth(d.config(), &f));
        assert!(
            recall > 0.95 && (gap < 0.1 || precision > 0.95),
            "gap {gap}: {precision} {recall}"
        );
    }
}

#[test]
fn kinematic_mode_removes_the_machine_and_faults_without_a_bucket() {
    let d = detector(Mode::Kinematic, true);
    let mut scene = Scene::drift_with_bucket(0.3);
    // The front frame's top under the LiDAR and a boom arm, both in view.
    let chassis = SceneBox::aabb([-0.6, -1.5, -2.1], [2.3, 1.5, -0.6]);
    let arm = SceneBox::aabb([2.0, 0.85, -1.0], [3.7, 1.15, -0.65]);
    scene.boxes.push(chassis);
    scene.boxes.push(arm);
    let f = frame(&scene, &Lidar::default());
    let mut p = prediction(&scene.boxes[0]);
    p.machine = vec![
        Obb::new(&chassis.pose, chassis.half),
        Obb::new(&arm.pose, arm.half),
    ];
    let r = d.judge(&f.points, BucketPose::Predicted(&p));
    assert!(r.counts.machine > 100, "{:?}", r.counts);
    let measured = r.observed_clearance.min(r.model_clearance);
    assert!((measured - 0.3).abs() < 0.03, "{measured}");
    // The wall beside the bucket is hidden: its continuation, minus the margin and the
    // allowance for how far a surface that rough is carried, is reported.
    let sh = d.config().shadow;
    let most = sh.margin
        + r.hidden
            .map_or(0.0, |h| sh.roughness_allowance(h.roughness, h.carried));
    assert!(
        r.clearance > 0.3 - most - 0.02 && r.clearance <= measured,
        "{}",
        r.clearance
    );
    // Without the machine boxes the arm (0.35 m from the bucket) becomes environment.
    let bare = d.judge(
        &f.points,
        BucketPose::Predicted(&prediction(&scene.boxes[0])),
    );
    assert!(bare.clearance < 0.3, "{}", bare.clearance);

    // Predicted bucket 10 m ahead of where it is (out of range): not seen.
    let mut wrong = prediction(&scene.boxes[0]);
    wrong.bucket.centre.x += 10.0;
    let r = d.judge(&f.points, BucketPose::Predicted(&wrong));
    assert_eq!(r.state, State::Fault);
    assert!(
        matches!(r.fault, Some(FaultReason::BucketNotSeen { .. })),
        "{:?}",
        r.fault
    );
    assert!(r.clearance.is_nan());

    let stale = FaultReason::StaleAngles {
        age_ms: 400,
        limit_ms: 60,
    };
    let r = d.judge(&f.points, BucketPose::Unavailable(&stale));
    assert_eq!((r.state, r.fault), (State::Fault, Some(stale)));
    assert_eq!(
        d.judge(&f.points, BucketPose::NotUsed).fault,
        Some(FaultReason::NoAngles)
    );
}

#[test]
fn too_few_points_or_clusters_is_fault_and_nan_is_counted() {
    let d = detector(Mode::Paper, true);
    let mut pts = vec![[f32::NAN, 0.0, 0.0]; 50];
    pts.extend((0..100).map(|i| [1.0, i as f32 * 0.01, 0.0]));
    let r = d.judge(&pts, BucketPose::NotUsed);
    assert_eq!(r.state, State::Fault);
    assert_eq!(
        r.fault,
        Some(FaultReason::TooFewPoints {
            in_range: 100,
            min: 200
        })
    );
    assert_eq!(
        (r.counts.raw, r.counts.non_finite, r.counts.in_range),
        (150, 50, 100)
    );
    // One plane: one cluster, no bucket.
    let plane: Vec<Point> = (0..2500)
        .map(|i| {
            [
                2.05,
                (i % 50) as f32 * 0.05 - 1.175,
                (i / 50) as f32 * 0.05 - 1.175,
            ]
        })
        .collect();
    let r = d.judge(&plane, BucketPose::NotUsed);
    assert_eq!(
        r.fault,
        Some(FaultReason::TooFewClusters { clusters: 1 }),
        "{:?} {}",
        r.counts,
        r.clearance
    );
    assert_eq!(d.judge(&[], BucketPose::NotUsed).state, State::Fault);
}

#[test]
fn config_is_validated() {
    let ok = TunnelConfig::default();
    assert!(ok.validate().is_ok());
    let mut c = ok;
    c.kinematic.bucket_margin = 0.2;
    assert!(matches!(
        c.validate(),
        Err(ConfigError::BucketMargin { .. })
    ));
    let mut c = ok;
    c.distance.refine_below = 0.6;
    assert!(matches!(c.validate(), Err(ConfigError::RefineBelow { .. })));
    let mut c = ok;
    c.voxel_leaf = 0.0;
    assert!(c.validate().is_err());
    let mut c = ok;
    c.dbscan.min_pts = 0;
    assert!(c.validate().is_err());
    let mut c = ok;
    c.thresholds.warning = 0.1;
    assert!(c.validate().is_err());
}

#[test]
fn machine_model_puts_the_bucket_ahead_of_the_lidar() {
    // The shared default geometry (config/machine.toml).
    let device = WorkingDevice::new(crate::truck::tests::device_cfg()).unwrap();
    let m = MachineModel {
        device,
        lidars: vec![LidarMount {
            id: "lidar".into(),
            t_bl: Isometry3::translation(-2.0, 0.0, 2.6),
            clock_offset_us: 0,
        }],
        chassis: vec![
            Obb::from_min_max(Point3::new(-2.6, -1.5, 0.5), Point3::new(0.3, 1.5, 2.0)),
            Obb::from_min_max(Point3::new(-7.0, -1.5, 0.5), Point3::new(-2.6, 1.5, 2.3)),
        ],
    };
    // Boom level, bucket level: the hinge is at B (3.2, 0, 1.9), i.e. L (5.2, 0, -0.7).
    let q = lhd_kinematics::JointAngles {
        boom: 0.0,
        bucket: 0.0,
    };
    let incl = m.device.inclinations(&q, 0.0, 0.0);
    let p = m.predict(&incl, &m.lidars[0].t_bl).unwrap();
    let v = p.bucket.vertices();
    let (xmin, xmax) = v.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, p| {
        (a.0.min(p.x), a.1.max(p.x))
    });
    let (ymin, ymax) = v.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, p| {
        (a.0.min(p.y), a.1.max(p.y))
    });
    assert!(
        (xmin - 5.05).abs() < 0.01 && xmax > 6.75 && xmax < 7.0,
        "{xmin} {xmax}"
    );
    assert!((ymin + 1.5).abs() < 1e-9 && (ymax - 1.5).abs() < 1e-9);
    let hinge = Point3::new(5.2, 0.0, -0.7);
    assert!(
        p.bucket
            .contains_point(&(hinge + Vector3::new(0.1, 0.0, 0.0)), 0.0)
    );
    // Two boom arms and two chassis boxes; the front frame lies under the LiDAR.
    assert_eq!(p.machine.len(), 4);
    assert!(
        p.machine
            .iter()
            .any(|b| b.contains_point(&Point3::new(1.0, 0.0, -1.0), 0.0))
    );
}
