//! The whole system's faults (issue 8), with the real programs over multicast, each test on its
//! own port:
//! - a killed publisher makes its detector report FAULT within three periods, and the detector
//!   recovers when the publisher returns;
//! - a restarted detector resumes without a restart of the others;
//! - garbage, truncated and wrong-type messages on every input channel, at rate, crash nothing,
//!   are counted, and the detectors recover when the garbage stops.
//!
//! The LiDAR runs at half resolution here (0.5 deg, 28,800 rays) to keep two cores free enough
//! for the timing; the detectors run their shipped configuration, and the deadlines are read
//! from it: FAULT must come within the configured stale period plus [`SCHEDULING_ALLOWANCE`],
//! never before it, with the reason the detector gives for exactly that fault.

mod log_util;

use std::process::Command;
use std::time::{Duration, Instant};

use lcm::Lcm;
use lcm_codec::Message;
use lhd_msgs::{CollisionStatus, Heartbeat, Inclination, PointCloud, TruckPose};
use log_util::*;

const SCENARIO: &str = "wall_centre.toml";

/// How late a FAULT may be beyond the configured stale period: the detector's wake-up after the
/// deadline, its scheduling and the status's way to the test's subscriber, on the two shared
/// cores of the test machine with the suite running. Measured (2026-12-21, this 2-core host,
/// load 8-10): the tunnel detector said "no LiDAR frame for 318-319 ms" for a 300 ms limit, the
/// truck detector "sample age 64.0-65.7 ms" for a 60 ms limit, i.e. 4-19 ms late; the allowance
/// is five times the worst of that. (The previous tests allowed 400 ms: a 60 ms limit set to
/// 600 ms still passed.)
const SCHEDULING_ALLOWANCE: Duration = Duration::from_millis(100);

fn config(name: &str) -> String {
    format!("{}/../config/{name}", env!("CARGO_MANIFEST_DIR"))
}

/// A number of a shipped configuration file, `section.key`.
fn config_number(file: &str, key: &str) -> f64 {
    let text = std::fs::read_to_string(config(file)).expect("read the configuration");
    let table: toml::Table = toml::from_str(&text).expect("TOML");
    let (section, k) = key.split_once('.').expect("section.key");
    table[section][k]
        .as_float()
        .or_else(|| table[section][k].as_integer().map(|i| i as f64))
        .unwrap_or_else(|| panic!("{file}: {key} is not a number"))
}

/// The tunnel detector's promise: FAULT once no frame came for this long.
fn tunnel_frame_timeout() -> Duration {
    Duration::from_secs_f64(
        config_number("tunnel-detector.toml", "timing.lidar_period")
            * config_number("tunnel-detector.toml", "timing.stale_periods"),
    )
}

/// The tunnel detector's limit on the age of the angles at a frame's time (kinematic mode).
fn tunnel_angle_timeout() -> Duration {
    Duration::from_secs_f64(
        config_number("tunnel-detector.toml", "timing.angle_period")
            * config_number("tunnel-detector.toml", "timing.stale_periods"),
    )
}

/// The truck detector's promise: FAULT once the angles are older than this.
fn truck_angle_timeout() -> Duration {
    Duration::from_secs_f64(
        config_number("truck-detector.toml", "timing.angle_period")
            * config_number("truck-detector.toml", "timing.stale_periods"),
    )
}

/// The milliseconds in `reason` read with the pattern `prefix{N} ms...`.
fn ms_after(reason: &str, prefix: &str) -> Option<f64> {
    reason
        .strip_prefix(prefix)?
        .split(" ms")
        .next()?
        .trim()
        .parse()
        .ok()
}

fn lidar_publisher(url: &str) -> Proc {
    let mut c = Command::new(lhd_system_tests::bin("lidar-publisher"));
    c.args([
        "--lcm-url",
        url,
        "--scenario",
        &config(&format!("scenarios/{SCENARIO}")),
    ])
    .args(["--set", "lidar.azimuth_resolution_deg=0.5"])
    .args(["--set", "lidar.elevation_resolution_deg=0.5"]);
    Proc::spawn(&mut c, "lidar-publisher")
}

fn angle_publisher(url: &str) -> Proc {
    let mut c = Command::new(lhd_system_tests::bin("angle-publisher"));
    c.args([
        "--lcm-url",
        url,
        "--scenario",
        &config(&format!("scenarios/{SCENARIO}")),
    ]);
    Proc::spawn(&mut c, "angle-publisher")
}

fn tunnel_detector(url: &str) -> Proc {
    let mut c = Command::new(lhd_system_tests::bin("tunnel-detector"));
    c.args(["--lcm-url", url]);
    Proc::spawn(&mut c, "tunnel-detector")
}

fn truck_detector(url: &str) -> Proc {
    let mut c = Command::new(lhd_system_tests::bin("truck-detector"));
    c.args(["--lcm-url", url]);
    Proc::spawn(&mut c, "truck-detector")
}

/// The decoded statuses received after `since`.
fn statuses_since(c: &Collector, since: Instant) -> Vec<(CollisionStatus, Instant)> {
    c.snapshot()
        .into_iter()
        .filter(|g| g.at >= since)
        .map(|g| {
            (
                CollisionStatus::decode(&g.data).expect("status decodes"),
                g.at,
            )
        })
        .collect()
}

/// Waits until a status other than FAULT arrives after `since`; returns when it arrived.
fn wait_not_fault(
    c: &Collector,
    since: Instant,
    limit: Duration,
    what: &str,
    procs: &mut [&mut Proc],
) -> Instant {
    let start = Instant::now();
    loop {
        if let Some((_, at)) = statuses_since(c, since)
            .into_iter()
            .find(|(s, _)| s.state != CollisionStatus::FAULT)
        {
            return at;
        }
        for p in procs.iter_mut() {
            assert!(
                p.running(),
                "{what}: a program exited: {}",
                p.stderr_so_far()
            );
        }
        assert!(
            start.elapsed() < limit,
            "{what}: no non-FAULT status within {limit:?}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The first FAULT status after `since`, with the delay from `since`.
fn first_fault_after(
    c: &Collector,
    since: Instant,
    limit: Duration,
) -> Option<(CollisionStatus, Duration)> {
    let start = Instant::now();
    while start.elapsed() < limit {
        if let Some((s, at)) = statuses_since(c, since)
            .into_iter()
            .find(|(s, _)| s.state == CollisionStatus::FAULT)
        {
            return Some((s, at - since));
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    None
}

/// The first FAULT after `since` (a kill), which must come within `limit` plus the scheduling
/// allowance; prints the delay and the reason.
fn fault_within(c: &Collector, since: Instant, limit: Duration, what: &str) -> CollisionStatus {
    let (fault, delay) = first_fault_after(c, since, Duration::from_secs(5))
        .unwrap_or_else(|| panic!("{what}: no FAULT within 5 s"));
    eprintln!("{what}: FAULT {delay:?} later: {}", fault.fault_reason);
    assert!(
        delay <= limit + SCHEDULING_ALLOWANCE,
        "{what}: FAULT came {delay:?} later; the limit is {limit:?} (+ {SCHEDULING_ALLOWANCE:?}): {}",
        fault.fault_reason
    );
    fault
}

/// The measured age in a reason is at or beyond the limit (never early) and within the
/// allowance beyond it.
fn assert_age(what: &str, reason: &str, age_ms: Option<f64>, limit: Duration) {
    let age = age_ms.unwrap_or_else(|| panic!("{what}: unexpected reason {reason:?}"));
    let limit_ms = limit.as_secs_f64() * 1e3;
    assert!(
        age >= limit_ms && age <= limit_ms + SCHEDULING_ALLOWANCE.as_secs_f64() * 1e3,
        "{what}: {reason:?}: age {age} ms for a limit of {limit_ms} ms"
    );
}

/// SIGKILL and wait (what dropping a `Proc` does): no chance to say goodbye.
fn kill(p: Proc) {
    drop(p);
}

#[test]
fn killed_publishers_give_fault_within_three_periods_and_recovery() {
    let url = lcm::udpm::test_url();
    let tunnel = Collector::start(&url, "TUNNEL_COLLISION");
    let truck = Collector::start(&url, "TRUCK_COLLISION");
    let mut td = tunnel_detector(&url);
    let mut kd = truck_detector(&url);
    let angles = angle_publisher(&url);
    let lidar = lidar_publisher(&url);
    let t0 = Instant::now();
    wait_not_fault(
        &tunnel,
        t0,
        Duration::from_secs(60),
        "tunnel before",
        &mut [&mut td],
    );
    wait_not_fault(
        &truck,
        t0,
        Duration::from_secs(60),
        "truck before",
        &mut [&mut kd],
    );

    // The LiDAR dies: the tunnel detector has no frame for three periods (0.3 s) -> FAULT, at
    // most the timeout after the kill (the last frame came before it).
    kill(lidar);
    let killed = Instant::now();
    let timeout = tunnel_frame_timeout();
    let fault = fault_within(&tunnel, killed, timeout, "tunnel, LiDAR killed");
    let prefix = "no LiDAR frame from lidar for ";
    assert_age(
        "tunnel, LiDAR killed",
        &fault.fault_reason,
        ms_after(&fault.fault_reason, prefix),
        timeout,
    );
    // It keeps saying FAULT while the LiDAR is away (never a stale CLEAR), once a period, with
    // the silence growing.
    std::thread::sleep(Duration::from_millis(800));
    let late: Vec<_> = statuses_since(&tunnel, killed + Duration::from_millis(700));
    assert!(
        !late.is_empty(),
        "the detector went silent instead of reporting FAULT"
    );
    for (s, _) in &late {
        assert_eq!(s.state, CollisionStatus::FAULT, "non-FAULT without a LiDAR");
        let silent = ms_after(&s.fault_reason, prefix)
            .unwrap_or_else(|| panic!("unexpected reason {:?}", s.fault_reason));
        assert!(
            silent >= 700.0,
            "{:?} 700 ms after the kill",
            s.fault_reason
        );
    }

    // The LiDAR returns: the detector recovers.
    let lidar = lidar_publisher(&url);
    let back = Instant::now();
    wait_not_fault(
        &tunnel,
        back,
        Duration::from_secs(60),
        "tunnel after the LiDAR returned",
        &mut [&mut td],
    );

    // The angle publisher dies: the truck detector (50 Hz angles, three periods = 60 ms) and the
    // kinematic tunnel detector both say FAULT.
    kill(angles);
    let killed = Instant::now();
    let limit = truck_angle_timeout();
    let fault = fault_within(&truck, killed, limit, "truck, angles killed");
    let limit_ms = limit.as_secs_f64() * 1e3;
    let reason = &fault.fault_reason;
    assert!(
        reason.ends_with(&format!(", limit {limit_ms:.0} ms")),
        "the configured limit in {reason:?}"
    );
    assert_age(
        "truck, angles killed",
        reason,
        ms_after(reason, "inclinations stale: "),
        limit,
    );
    // The tunnel detector judges a frame (at most one frame period, its wait for the angles and
    // their timeout later) without angles near its time.
    let frame_period =
        Duration::from_secs_f64(config_number("tunnel-detector.toml", "timing.lidar_period"))
            + Duration::from_secs_f64(config_number("tunnel-detector.toml", "timing.angle_wait"));
    let angle_limit = tunnel_angle_timeout();
    let tfault = fault_within(
        &tunnel,
        killed,
        frame_period + angle_limit,
        "kinematic tunnel, angles killed",
    );
    let reason = &tfault.fault_reason;
    let age = ms_after(reason, "inclinations stale: ")
        .unwrap_or_else(|| panic!("unexpected reason {reason:?}"));
    assert!(
        age > angle_limit.as_secs_f64() * 1e3,
        "{reason:?}: stale only beyond {angle_limit:?}"
    );

    let _angles = angle_publisher(&url);
    let back = Instant::now();
    wait_not_fault(
        &truck,
        back,
        Duration::from_secs(60),
        "truck after the angles returned",
        &mut [&mut kd],
    );
    wait_not_fault(
        &tunnel,
        back,
        Duration::from_secs(60),
        "tunnel after the angles returned",
        &mut [&mut td],
    );
    assert!(td.running() && kd.running());
    drop(lidar);
}

#[test]
fn restarted_detector_resumes_without_restarting_the_others() {
    let url = lcm::udpm::test_url();
    let tunnel = Collector::start(&url, "TUNNEL_COLLISION");
    let mut angles = angle_publisher(&url);
    let mut lidar = lidar_publisher(&url);
    let mut td = tunnel_detector(&url);
    let t0 = Instant::now();
    wait_not_fault(
        &tunnel,
        t0,
        Duration::from_secs(60),
        "first detector",
        &mut [&mut td],
    );
    let (pa, pl) = (angles.pid(), lidar.pid());

    kill(td);
    std::thread::sleep(Duration::from_millis(500));
    let mut td = tunnel_detector(&url);
    let again = Instant::now();
    wait_not_fault(
        &tunnel,
        again,
        Duration::from_secs(60),
        "restarted detector",
        &mut [&mut td],
    );
    assert!(
        angles.running() && lidar.running(),
        "a publisher died meanwhile"
    );
    assert_eq!(
        (angles.pid(), lidar.pid()),
        (pa, pl),
        "publishers were restarted"
    );
}

/// Bad messages of every kind for a channel whose real type is `M`.
fn garbage_for<M: Message + Clone>(good: &M, i: usize) -> Vec<u8> {
    let bytes = good.encode().expect("encodes");
    match i % 4 {
        // Random bytes.
        0 => (0..(i * 37) % 200 + 1)
            .map(|k| ((k * 131 + i * 7) % 251) as u8)
            .collect(),
        // Truncated.
        1 => bytes[..bytes.len() / 2].to_vec(),
        // Wrong type (a heartbeat).
        2 => Heartbeat {
            program: "intruder".into(),
            ..Heartbeat::default()
        }
        .encode()
        .expect("encodes"),
        // Right fingerprint, corrupted body.
        _ => {
            let mut b = bytes.clone();
            for x in b.iter_mut().skip(8).take(32) {
                *x = 0xff;
            }
            b
        }
    }
}

#[test]
fn garbage_on_every_channel_is_counted_and_crashes_nothing() {
    let url = lcm::udpm::test_url();
    let tunnel = Collector::start(&url, "TUNNEL_COLLISION");
    let truck = Collector::start(&url, "TRUCK_COLLISION");
    let beats = Collector::start(&url, "HEARTBEAT_.*");
    let mut td = tunnel_detector(&url);
    let mut kd = truck_detector(&url);
    let mut angles = angle_publisher(&url);
    let mut lidar = lidar_publisher(&url);
    let t0 = Instant::now();
    wait_not_fault(
        &tunnel,
        t0,
        Duration::from_secs(60),
        "tunnel before",
        &mut [&mut td],
    );
    wait_not_fault(
        &truck,
        t0,
        Duration::from_secs(60),
        "truck before",
        &mut [&mut kd],
    );

    // 3 s of garbage at 50 Hz on each input channel, beside the real traffic.
    let cloud = PointCloud {
        num_points: 3,
        x: vec![1.0; 3],
        y: vec![0.0; 3],
        z: vec![0.0; 3],
        ..PointCloud::default()
    };
    let incl = Inclination::default();
    let pose = TruckPose {
        orientation: [1.0, 0.0, 0.0, 0.0],
        ..TruckPose::default()
    };
    let lcm = Lcm::new(Some(&url)).expect("lcm");
    let start = Instant::now();
    let mut sent = 0usize;
    while start.elapsed() < Duration::from_secs(3) {
        lcm.publish("LIDAR_POINTS", &garbage_for(&cloud, sent))
            .expect("publish");
        lcm.publish("LHD_ANGLES", &garbage_for(&incl, sent))
            .expect("publish");
        lcm.publish("TRUCK_POSE", &garbage_for(&pose, sent))
            .expect("publish");
        sent += 1;
        std::thread::sleep(Duration::from_millis(20));
    }
    eprintln!("sent {sent} bad messages on each of 3 channels");
    for p in [&mut td, &mut kd, &mut angles, &mut lidar] {
        assert!(
            p.running(),
            "a program died of garbage: {}",
            p.stderr_so_far()
        );
    }
    // Counted: each detector's heartbeat reports dropped/undecodable input.
    std::thread::sleep(Duration::from_millis(1500));
    for program in ["tunnel-detector", "truck-detector"] {
        let last = beats
            .snapshot()
            .into_iter()
            .filter_map(|g| Heartbeat::decode(&g.data).ok())
            .rfind(|h| h.program == program)
            .unwrap_or_else(|| panic!("no heartbeat from {program}"));
        let counted = last.dropped
            + last
                .counter_names
                .iter()
                .zip(&last.counter_values)
                .filter(|(n, _)| {
                    n.contains("undecodable") || n.contains("rejected") || n.contains("bad")
                })
                .map(|(_, v)| *v)
                .sum::<i64>();
        eprintln!(
            "{program}: dropped {} counters {:?} {:?}",
            last.dropped, last.counter_names, last.counter_values
        );
        assert!(
            counted >= sent as i64 / 2,
            "{program} counted {counted} of {sent}+ bad messages"
        );
    }
    // And they recover once the garbage stops.
    let after = Instant::now();
    wait_not_fault(
        &tunnel,
        after,
        Duration::from_secs(60),
        "tunnel after garbage",
        &mut [&mut td],
    );
    wait_not_fault(
        &truck,
        after,
        Duration::from_secs(60),
        "truck after garbage",
        &mut [&mut kd],
    );
}
