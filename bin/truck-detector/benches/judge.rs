//! The truck detector's work on one angle sample, two ways: the geometry alone
//! (`TruckDetector::judge`: kinematics, SAT against every box, the exact hull clearance) and the
//! program's whole path for a message (`TruckDriver::message`: decode, admission, lag
//! compensation, the truck pose placed at the sample's instant, the verdict, the status), on a
//! stream of samples with their LHD and truck poses as the publishers send them.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use lcm_codec::Message;
use lhd_app::detectors::{DetectorConfig, TruckDriver, TruckFile, load_detector};
use lhd_kinematics::JointAngles;
use lhd_msgs::{Inclination, LhdPose, TruckPose};
use nalgebra::{Isometry3, Vector3};

fn config() -> DetectorConfig<TruckFile> {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/truck-detector.toml");
    load_detector(&path, &[], None).unwrap()
}

fn judge(c: &mut Criterion) {
    let cfg = config();
    let driver = TruckDriver::new(&cfg.file, &cfg.machine).unwrap();
    let det = driver.session().detector().clone();
    let mut g = c.benchmark_group("judge");
    let q = JointAngles {
        boom: 0.5,
        bucket: -0.45,
    };
    let incl = det.device().inclinations(&q, 0.03, -0.02);
    let near = Isometry3::new(
        Vector3::new(4.2, 2.85, 0.1),
        Vector3::z() * -std::f64::consts::FRAC_PI_2,
    );
    for (name, t_bt) in [
        // The truck across the LHD's path, its near wall under the bucket's back.
        ("truck_near", near),
        ("truck_far", Isometry3::translation(30.0, 0.0, 0.0)),
    ] {
        g.bench_function(name, |b| {
            b.iter(|| det.judge(black_box(&incl), black_box(&t_bt), 0))
        });
    }
    g.finish();

    // The program's path: 50 Hz samples with the LHD's pose, the truck's pose at 10 Hz, each
    // message decoded and handed over at its arrival.
    let t0 = 1_700_000_000_000_000i64;
    let mut stream = Vec::new();
    for k in 0..500i64 {
        let t = t0 + k * 20_000;
        let lhd = LhdPose {
            utime: t,
            seq: k,
            position: [0.02 * k as f64, 0.0, 0.0],
            orientation: [1.0, 0.0, 0.0, 0.0],
            status: LhdPose::STATUS_OK,
        };
        stream.push(("LHD_POSE", lhd.encode().unwrap(), t));
        let a = Inclination {
            utime: t,
            seq: k,
            boom_inclination: incl.boom,
            bucket_inclination: incl.bucket,
            chassis_pitch: incl.chassis_pitch,
            chassis_roll: incl.chassis_roll,
            ..Inclination::default()
        };
        stream.push(("LHD_ANGLES", a.encode().unwrap(), t));
        if k % 5 == 0 {
            let p = near.translation.vector;
            let r = near.rotation.quaternion();
            let tp = TruckPose {
                utime: t,
                seq: k,
                frame: TruckPose::FRAME_WORLD,
                position: [p.x, p.y, p.z],
                orientation: [r.w, r.i, r.j, r.k],
                status: TruckPose::STATUS_OK,
            };
            stream.push(("TRUCK_POSE", tp.encode().unwrap(), t));
        }
    }
    let mut g = c.benchmark_group("driver");
    g.sample_size(20);
    g.bench_function("stream_500_samples", |b| {
        b.iter(|| {
            let mut d = TruckDriver::new(&cfg.file, &cfg.machine).unwrap();
            let mut n = 0usize;
            for (ch, data, t) in &stream {
                n += d.message(ch, data, t + 300).is_some() as usize;
            }
            assert_eq!(n, 500);
            n
        })
    });
    g.finish();
}

criterion_group!(benches, judge);
criterion_main!(benches);
