//! Publishes a plausible message of every `lcmtypes/` type on its default channel, 10 times a
//! second, to try lcm-spy (`scripts/lcm-spy.sh`) or other LCM tools.
//!
//! ```text
//! cargo run -p lhd-msgs --example publish_samples -- [--lcm-url URL] [--count N]
//! ```

use std::time::{Duration, SystemTime, UNIX_EPOCH};

use lhd_msgs::{
    CollisionStatus, Heartbeat, Inclination, LhdPose, PointCloud, SimTruth, TruckPose, channels,
};

fn now_us() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| i64::try_from(d.as_micros()).unwrap_or(i64::MAX))
}

fn cloud(seq: i64) -> PointCloud {
    let n = 2000;
    let t = seq as f32 * 0.1;
    PointCloud {
        utime: now_us(),
        seq,
        frame: "lidar".into(),
        num_points: n,
        x: (0..n).map(|i| 5.0 + (i % 40) as f32 * 0.1).collect(),
        y: (0..n).map(|i| -2.0 + (i / 40) as f32 * 0.08).collect(),
        z: (0..n).map(|i| ((i as f32) * 0.01 + t).sin()).collect(),
        num_intensity: n,
        intensity: (0..n).map(|i| (i % 100) as f32).collect(),
        ..PointCloud::default()
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut url = None;
    let mut count: i64 = i64::MAX;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--lcm-url" => url = args.next(),
            "--count" => count = args.next().ok_or("--count needs a number")?.parse()?,
            other => return Err(format!("unknown argument {other}").into()),
        }
    }
    let lcm = lcm::Lcm::new(url.as_deref())?;
    eprintln!("publish_samples: publishing on {}", lcm.url());
    for seq in 0..count {
        let t = seq as f64 * 0.1;
        lcm.publish_msg(channels::LIDAR_POINTS, &cloud(seq))?;
        lcm.publish_msg(
            channels::LHD_ANGLES,
            &Inclination {
                utime: now_us(),
                seq,
                boom_inclination: 0.3 + 0.2 * t.sin(),
                bucket_inclination: 0.1 * t.cos(),
                chassis_pitch: 0.02,
                chassis_roll: -0.01,
                ..Inclination::default()
            },
        )?;
        lcm.publish_msg(
            channels::TRUCK_POSE,
            &TruckPose {
                utime: now_us(),
                seq,
                frame: TruckPose::FRAME_WORLD,
                position: [6.0, 0.2, 0.0],
                orientation: [1.0, 0.0, 0.0, 0.0],
                status: TruckPose::STATUS_OK,
            },
        )?;
        lcm.publish_msg(
            channels::LHD_POSE,
            &LhdPose {
                utime: now_us(),
                seq,
                position: [0.1 * seq as f64, 0.0, 0.0],
                orientation: [1.0, 0.0, 0.0, 0.0],
                status: LhdPose::STATUS_OK,
            },
        )?;
        lcm.publish_msg(
            channels::SIM_TRUTH,
            &SimTruth {
                utime: now_us(),
                seq,
                scenario: "demo".into(),
                boom_angle: 0.3,
                tunnel_distance: 1.2 + 0.5 * t.sin(),
                truck_distance: 0.8,
                truck_part: "left_wall".into(),
                bucket_orientation: [1.0, 0.0, 0.0, 0.0],
                ..SimTruth::default()
            },
        )?;
        for (channel, detector) in [
            (channels::TUNNEL_COLLISION, "tunnel"),
            (channels::TRUCK_COLLISION, "truck"),
        ] {
            lcm.publish_msg(
                channel,
                &CollisionStatus {
                    utime: now_us(),
                    source_utime: now_us(),
                    seq,
                    detector: detector.into(),
                    state: CollisionStatus::CLEAR,
                    clearance: 1.0,
                    threshold: 0.1,
                    warning_distance: 0.5,
                    sat_value: f64::NAN,
                    frame: "base".into(),
                    part: "tunnel".into(),
                    processing_us: 800,
                    ..CollisionStatus::default()
                },
            )?;
        }
        if seq % 10 == 0 {
            lcm.publish_msg(
                &channels::heartbeat("publish-samples"),
                &Heartbeat {
                    utime: now_us(),
                    seq: seq / 10,
                    program: "publish-samples".into(),
                    pid: i32::try_from(std::process::id()).unwrap_or(-1),
                    state: Heartbeat::OK,
                    detail: "ok".into(),
                    published: seq * 7,
                    rate_hz: 10.0,
                    num_counters: 1,
                    counter_names: vec!["clouds".into()],
                    counter_values: vec![seq],
                    ..Heartbeat::default()
                },
            )?;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    Ok(())
}
