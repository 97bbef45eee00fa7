//! Time stamps and values from the network are hostile (issue "One code path", item 5): ten
//! seconds at 200 Hz on every input channel of random bytes, truncated messages, wrong
//! fingerprints, and right fingerprints with random field values (time stamps anywhere in i64,
//! NaN and infinite values, large arrays); then the real publishers start, and both detectors
//! must leave FAULT within 2 s and stay out (at most 5 % FAULT statuses afterwards).

mod log_util;

use std::process::Command;
use std::time::{Duration, Instant};

use lcm::Lcm;
use lcm_codec::Message;
use lhd_msgs::{CollisionStatus, Inclination, LhdPose, PointCloud, TruckPose};
use log_util::*;

fn config(name: &str) -> String {
    format!("{}/../config/{name}", env!("CARGO_MANIFEST_DIR"))
}

/// A small xorshift generator: the flood is the same on every run.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n.max(1)
    }
    /// Any i64, or one near now (an hour either side), or near a period boundary.
    fn stamp(&mut self, now: i64) -> i64 {
        match self.below(4) {
            0 => self.next() as i64,
            1 => now + (self.below(7_200_000_000) as i64 - 3_600_000_000),
            2 => i64::MAX - self.below(1000) as i64,
            _ => i64::MIN + self.below(1000) as i64,
        }
    }
    fn float(&mut self) -> f64 {
        match self.below(6) {
            0 => f64::NAN,
            1 => f64::INFINITY,
            2 => -f64::INFINITY,
            3 => f64::from_bits(self.next()),
            _ => (self.below(2_000_000) as f64 - 1_000_000.0) * 1e-5,
        }
    }
    fn f32(&mut self) -> f32 {
        self.float() as f32
    }
}

fn random_inclination(r: &mut Rng, now: i64) -> Inclination {
    Inclination {
        utime: r.stamp(now),
        seq: r.next() as i64,
        boom_inclination: r.float(),
        bucket_inclination: r.float(),
        chassis_pitch: r.float(),
        chassis_roll: r.float(),
        boom_status: r.next() as i8,
        bucket_status: r.next() as i8,
        chassis_status: r.next() as i8,
    }
}

fn random_pose(r: &mut Rng) -> ([f64; 3], [f64; 4]) {
    (
        [r.float(), r.float(), r.float()],
        [r.float(), r.float(), r.float(), r.float()],
    )
}

fn random_truck_pose(r: &mut Rng, now: i64) -> TruckPose {
    let (position, orientation) = random_pose(r);
    TruckPose {
        utime: r.stamp(now),
        seq: r.next() as i64,
        frame: r.next() as i8,
        position,
        orientation,
        status: r.next() as i8,
    }
}

fn random_lhd_pose(r: &mut Rng, now: i64) -> LhdPose {
    let (position, orientation) = random_pose(r);
    LhdPose {
        utime: r.stamp(now),
        seq: r.next() as i64,
        position,
        orientation,
        status: r.next() as i8,
    }
}

fn random_cloud(r: &mut Rng, now: i64) -> PointCloud {
    // Up to 120,000 points (1.4 MB), the size of a real frame.
    let n = r.below(120_000) as usize;
    let mut c = PointCloud {
        utime: r.stamp(now),
        seq: r.next() as i64,
        frame: if r.below(2) == 0 {
            "lidar".into()
        } else {
            format!("s{}", r.below(100))
        },
        num_points: n as i32,
        x: (0..n).map(|_| r.f32()).collect(),
        y: (0..n).map(|_| r.f32()).collect(),
        z: (0..n).map(|_| r.f32()).collect(),
        ..PointCloud::default()
    };
    if r.below(2) == 0 {
        c.num_intensity = n as i32;
        c.intensity = vec![1.0; n];
    }
    c
}

/// One bad message for a channel whose right encoding is `good`: random bytes, `good`
/// truncated, `good` with its fingerprint changed, another type's message, or `good` itself
/// (random field values with the right fingerprint).
fn mangle(r: &mut Rng, good: Vec<u8>, other: &[u8]) -> Vec<u8> {
    match r.below(5) {
        0 => (0..r.below(600)).map(|_| r.next() as u8).collect(),
        1 => {
            let n = r.below(good.len() as u64) as usize;
            good[..n].to_vec()
        }
        2 => {
            let mut b = good;
            if let Some(x) = b.get_mut(r.below(8) as usize) {
                *x ^= 1 + r.below(255) as u8;
            }
            b
        }
        3 => other.to_vec(),
        _ => good,
    }
}

fn fault_fraction(s: &[(CollisionStatus, Instant)]) -> f64 {
    let f = s
        .iter()
        .filter(|(m, _)| m.state == CollisionStatus::FAULT)
        .count();
    f as f64 / s.len().max(1) as f64
}

#[test]
fn a_flood_of_hostile_messages_then_the_real_publishers_and_both_detectors_recover() {
    let url = lcm::udpm::test_url();
    let tunnel = Collector::start(&url, "TUNNEL_COLLISION");
    let truck = Collector::start(&url, "TRUCK_COLLISION");
    let mut td = Proc::spawn(
        Command::new(lhd_system_tests::bin("tunnel-detector")).args(["--lcm-url", &url]),
        "tunnel-detector",
    );
    let mut kd = Proc::spawn(
        Command::new(lhd_system_tests::bin("truck-detector")).args(["--lcm-url", &url]),
        "truck-detector",
    );
    std::thread::sleep(Duration::from_millis(500));

    let lcm = Lcm::new(Some(&url)).expect("lcm");
    let mut r = Rng(0x5eed_1234_abcd_0001);
    let other = Inclination::default().encode().unwrap();
    let start = Instant::now();
    let mut sent = 0u64;
    // 200 Hz on each channel for 10 s.
    let mut next = start;
    while start.elapsed() < Duration::from_secs(10) {
        let now = lhd_app::clock::now_utime();
        let msgs = [
            (
                "LHD_ANGLES",
                random_inclination(&mut r, now).encode().unwrap(),
            ),
            (
                "TRUCK_POSE",
                random_truck_pose(&mut r, now).encode().unwrap(),
            ),
            ("LHD_POSE", random_lhd_pose(&mut r, now).encode().unwrap()),
        ];
        for (ch, good) in msgs {
            let bad = mangle(&mut r, good, &other);
            lcm.publish(ch, &bad).expect("publish");
            sent += 1;
        }
        // Clouds are big: one in ten of them a full-size random cloud, the rest small.
        let cloud = if r.below(10) == 0 {
            random_cloud(&mut r, now)
        } else {
            let mut c = random_cloud(&mut r, now);
            c.num_points = c.num_points.min(64);
            c.x.truncate(64);
            c.y.truncate(64);
            c.z.truncate(64);
            if c.num_intensity > 0 {
                c.num_intensity = c.num_points;
                c.intensity.truncate(c.num_points as usize);
            }
            c
        };
        let bad = mangle(&mut r, cloud.encode().unwrap(), &other);
        lcm.publish("LIDAR_POINTS", &bad).expect("publish");
        sent += 1;
        next += Duration::from_millis(5);
        if let Some(d) = next.checked_duration_since(Instant::now()) {
            std::thread::sleep(d);
        }
    }
    eprintln!(
        "flooded {sent} messages in {:.1} s",
        start.elapsed().as_secs_f64()
    );
    for p in [&mut td, &mut kd] {
        assert!(p.running(), "a detector died: {}", p.stderr_so_far());
    }

    // The real publishers.
    let mut lidar = Proc::spawn(
        Command::new(lhd_system_tests::bin("lidar-publisher"))
            .args([
                "--lcm-url",
                &url,
                "--scenario",
                &config("scenarios/wall_centre.toml"),
            ])
            .args(["--set", "lidar.azimuth_resolution_deg=0.5"])
            .args(["--set", "lidar.elevation_resolution_deg=0.5"]),
        "lidar-publisher",
    );
    let mut angles = Proc::spawn(
        Command::new(lhd_system_tests::bin("angle-publisher")).args([
            "--lcm-url",
            &url,
            "--scenario",
            &config("scenarios/wall_centre.toml"),
        ]),
        "angle-publisher",
    );
    let real = Instant::now();
    std::thread::sleep(Duration::from_secs(10));
    for p in [&mut td, &mut kd, &mut lidar, &mut angles] {
        assert!(p.running(), "a program died: {}", p.stderr_so_far());
    }
    let statuses = |c: &Collector| -> Vec<(CollisionStatus, Instant)> {
        c.snapshot()
            .into_iter()
            .filter(|g| g.at >= real)
            .map(|g| {
                (
                    CollisionStatus::decode(&g.data).expect("status decodes"),
                    g.at,
                )
            })
            .collect()
    };
    // The publishers take a moment to start: count from their first message, seen as the first
    // status whose source is a real sample (stamped after they started).
    let real_utime = lhd_app::clock::now_utime() - 10_000_000;
    for (name, got) in [("tunnel", statuses(&tunnel)), ("truck", statuses(&truck))] {
        let first_real = got
            .iter()
            .position(|(m, _)| m.source_utime >= real_utime)
            .unwrap_or_else(|| panic!("{name}: no status on a real sample"));
        let out = got[first_real..]
            .iter()
            .position(|(m, _)| m.state != CollisionStatus::FAULT)
            .map(|i| i + first_real)
            .unwrap_or_else(|| {
                panic!(
                    "{name}: never left FAULT; last: {:?}",
                    got.last().map(|g| &g.0.fault_reason)
                )
            });
        let took = got[out].1.duration_since(got[first_real].1);
        let after = &got[out..];
        let frac = fault_fraction(after);
        let mut reasons: std::collections::BTreeMap<&str, usize> = Default::default();
        for (m, _) in after
            .iter()
            .filter(|(m, _)| m.state == CollisionStatus::FAULT)
        {
            *reasons.entry(m.fault_reason.as_str()).or_default() += 1;
        }
        eprintln!(
            "{name}: first real sample judged {:.2} s after the publishers started, out of FAULT \
             {:.2} s later, then {} statuses, {:.1} % FAULT",
            got[first_real].1.duration_since(real).as_secs_f64(),
            took.as_secs_f64(),
            after.len(),
            100.0 * frac
        );
        assert!(
            took <= Duration::from_secs(2),
            "{name}: {took:?} to leave FAULT"
        );
        assert!(after.len() >= 20, "{name}: {} statuses", after.len());
        assert!(
            frac <= 0.05,
            "{name}: {:.1} % FAULT after recovering",
            100.0 * frac
        );
    }
}
