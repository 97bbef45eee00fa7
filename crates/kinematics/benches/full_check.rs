//! One full check of the bucket-vs-truck detector, as the issue defines it: inclinations ->
//! joint angles -> key points -> bucket OBB -> SAT against every truck part; and the same box
//! tests done with parry, for comparison.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use lhd_geometry::exact::{
    ConvexShape, parry_intersection_test_obb_obb, signed_distance_convex_obb,
};
use lhd_geometry::truck::{TruckModel, sat_against_parts};
use lhd_geometry::{Obb, sat_obb_obb};
use lhd_kinematics::{Inclinations, JointAngles, MachineConfig, WorkingDevice};
use nalgebra::{Isometry3, Vector3};

struct Setup {
    device: WorkingDevice,
    truck: TruckModel,
    t_bt: Isometry3<f64>,
    m: Inclinations,
    hull: ConvexShape,
}

fn setup() -> Setup {
    let cfg: MachineConfig = toml::from_str(include_str!("../../../config/machine.toml")).unwrap();
    let device = WorkingDevice::new(cfg.working_device).unwrap();
    let truck = TruckModel::from_config(&cfg.truck).unwrap();
    // A loading pose: boom raised, bucket level, chassis pitched and rolled a little; the truck
    // across the LHD's path with its near wall about 0.3 m below the bucket.
    let q = JointAngles {
        boom: 0.5,
        bucket: -0.45,
    };
    let m = device.inclinations(&q, 0.03, -0.02);
    let t_bt = Isometry3::new(
        Vector3::new(4.2, 2.85, 0.1),
        Vector3::z() * -std::f64::consts::FRAC_PI_2,
    );
    let hull = ConvexShape::from_points(device.key_points_local()).unwrap();
    Setup {
        device,
        truck,
        t_bt,
        m,
        hull,
    }
}

/// The bucket box (exact, from K) for one sample, and the truck boxes in B.
#[inline]
fn boxes(s: &Setup, m: &Inclinations, parts: &mut Vec<Obb>) -> Obb {
    let q = s.device.joint_angles(m).unwrap();
    let pose = s.device.pose(&q);
    black_box(&pose.key_points);
    let (c, h) = s.device.bucket_box_local();
    s.truck.boxes_in(&s.t_bt, parts);
    Obb::new(&(pose.bucket * c), h)
}

fn full_check(c: &mut Criterion) {
    let s = setup();
    let mut parts = Vec::with_capacity(8);
    let mut g = c.benchmark_group("full_check");
    g.bench_function("sat_exact_box", |b| {
        b.iter(|| {
            let bucket = boxes(&s, black_box(&s.m), &mut parts);
            black_box(sat_against_parts(&bucket, &parts))
        })
    });
    g.bench_function("sat_pca_box", |b| {
        b.iter(|| {
            let q = s.device.joint_angles(black_box(&s.m)).unwrap();
            let pose = s.device.pose(&q);
            let bucket = Obb::from_points_pca(&pose.key_points).unwrap();
            s.truck.boxes_in(&s.t_bt, &mut parts);
            black_box(sat_against_parts(&bucket, &parts))
        })
    });
    g.bench_function("parry_intersection_test", |b| {
        b.iter(|| {
            let bucket = boxes(&s, black_box(&s.m), &mut parts);
            black_box(
                parts
                    .iter()
                    .filter(|p| parry_intersection_test_obb_obb(&bucket, p))
                    .count(),
            )
        })
    });
    g.bench_function("parry_cuboid_distance", |b| {
        b.iter(|| {
            let bucket = boxes(&s, black_box(&s.m), &mut parts);
            let (bp, bc) = (bucket.pose(), bucket.cuboid());
            let mut best = f64::INFINITY;
            for p in &parts {
                best = best
                    .min(parry3d_f64::query::distance(&bp, &bc, &p.pose(), &p.cuboid()).unwrap());
            }
            black_box(best)
        })
    });
    g.bench_function("sat_plus_exact_hull_clearance", |b| {
        b.iter(|| {
            let q = s.device.joint_angles(black_box(&s.m)).unwrap();
            let pose = s.device.pose(&q);
            let (c, h) = s.device.bucket_box_local();
            s.truck.boxes_in(&s.t_bt, &mut parts);
            let bucket = Obb::new(&(pose.bucket * c), h);
            let sat = sat_against_parts(&bucket, &parts);
            let mut best = f64::INFINITY;
            for p in &parts {
                best = best.min(
                    signed_distance_convex_obb(&s.hull, &pose.bucket, p)
                        .unwrap()
                        .distance,
                );
            }
            black_box((sat, best))
        })
    });
    g.finish();

    let mut g = c.benchmark_group("pieces");
    g.bench_function("joint_angles", |b| {
        b.iter(|| s.device.joint_angles(black_box(&s.m)).unwrap())
    });
    let q = s.device.joint_angles(&s.m).unwrap();
    g.bench_function("pose_with_key_points", |b| {
        b.iter(|| s.device.pose(black_box(&q)))
    });
    let pose = s.device.pose(&q);
    g.bench_function("pca_obb_12_points", |b| {
        b.iter(|| Obb::from_points_pca(black_box(&pose.key_points)).unwrap())
    });
    let bucket = boxes(&s, &s.m, &mut parts);
    g.bench_function("sat_obb_obb_one_pair", |b| {
        b.iter(|| sat_obb_obb(black_box(&bucket), black_box(&parts[1])))
    });
    g.bench_function("parry_intersection_test_one_pair", |b| {
        b.iter(|| parry_intersection_test_obb_obb(black_box(&bucket), black_box(&parts[1])))
    });
    g.bench_function("gjk_distance_one_pair", |b| {
        b.iter(|| lhd_geometry::exact::distance_obb_obb(black_box(&bucket), black_box(&parts[1])))
    });
    g.bench_function("exact_hull_box_one_pair", |b| {
        b.iter(|| {
            signed_distance_convex_obb(&s.hull, black_box(&pose.bucket), black_box(&parts[1]))
                .unwrap()
        })
    });
    g.finish();
}

criterion_group!(benches, full_check);
criterion_main!(benches);
