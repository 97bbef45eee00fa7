//! The whole verdict of the truck detector on one angle sample (`TruckDetector::judge`): the
//! full check plus the exact hull clearance, the other box kind's SAT value and the bookkeeping.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use lhd_detection::truck::{
    AngleSample, SensorStatus, TruckDetector, TruckDetectorConfig, TruckPoseSample,
};
use lhd_kinematics::{JointAngles, MachineConfig};
use nalgebra::{Isometry3, Vector3};

#[derive(serde::Deserialize)]
struct File {
    detector: TruckDetectorConfig,
    #[allow(dead_code)]
    program: toml::Table,
}

fn judge(c: &mut Criterion) {
    let machine: MachineConfig =
        toml::from_str(include_str!("../../../config/machine.toml")).unwrap();
    let file: File = toml::from_str(include_str!("../../../config/truck-detector.toml")).unwrap();
    let det = TruckDetector::new(file.detector, machine.working_device, &machine.truck).unwrap();
    let now = 1_000_000_000;
    let mut g = c.benchmark_group("judge");
    for (name, t_bt) in [
        // The truck across the LHD's path, its near wall under the bucket's back.
        (
            "truck_near",
            Isometry3::new(
                Vector3::new(4.2, 2.85, 0.1),
                Vector3::z() * -std::f64::consts::FRAC_PI_2,
            ),
        ),
        ("truck_far", Isometry3::translation(30.0, 0.0, 0.0)),
    ] {
        let q = JointAngles {
            boom: 0.5,
            bucket: -0.45,
        };
        let a = AngleSample {
            inclinations: det.device().inclinations(&q, 0.03, -0.02),
            boom_status: SensorStatus::Ok,
            bucket_status: SensorStatus::Ok,
            chassis_status: SensorStatus::Ok,
            stamp_us: now - 1000,
        };
        let p = TruckPoseSample {
            t_bt,
            status: SensorStatus::Ok,
            stamp_us: now - 1000,
        };
        g.bench_function(name, |b| {
            b.iter(|| det.judge(Some(black_box(&a)), Some(black_box(&p)), now))
        });
    }
    g.finish();
}

criterion_group!(benches, judge);
criterion_main!(benches);
