//! `tunnel-detector` as a program over multicast: frames in, statuses out (one per frame, the
//! right state and clearance); the LiDAR stopped gives FAULT within three periods and recovery
//! when it returns; garbage on the channel is counted and answered with FAULT, never a crash;
//! SIGTERM stops it cleanly. Also offline over a log with `--json` and `--dump`.

mod log_util;

use std::process::Command;
use std::time::{Duration, Instant};

use lcm::Lcm;
use lcm_codec::Message;
use lhd_msgs::{CollisionStatus, PointCloud};
use lhd_pointcloud::synthetic::{Lidar, Scene};
use log_util::*;

/// A light frame (240 x 120 rays) of the analytic drift with the bucket `gap` from the wall.
fn cloud(gap: f64, seq: i64, utime: i64) -> PointCloud {
    let lidar = Lidar {
        columns: 240,
        rows: 120,
        ..Lidar::default()
    };
    let f = Scene::drift_with_bucket(gap).scan(&lidar, seq as u64);
    let n = f.points.len();
    PointCloud {
        utime,
        seq,
        frame: "lidar".into(),
        num_points: n as i32,
        x: f.points.iter().map(|p| p[0]).collect(),
        y: f.points.iter().map(|p| p[1]).collect(),
        z: f.points.iter().map(|p| p[2]).collect(),
        ..PointCloud::default()
    }
}

fn now_utime() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_micros() as i64
}

fn detector_cmd(url: &str, args: &[&str]) -> Command {
    let mut c = Command::new(lhd_system_tests::bin("tunnel-detector"));
    c.arg("--lcm-url")
        .arg(url)
        .args([
            "--set",
            "tunnel.mode=paper",
            "--set",
            "tunnel.min_points=100",
        ])
        .args(args);
    c
}

/// Starts the detector and returns once its first heartbeat arrived.
fn start(url: &str, args: &[&str]) -> Proc {
    let hb = Collector::start(url, "HEARTBEAT_TUNNEL_DETECTOR");
    let mut p = Proc::spawn(&mut detector_cmd(url, args), "tunnel-detector");
    let t = Instant::now();
    while hb.count() == 0 {
        assert!(p.running(), "tunnel-detector exited: {}", p.stderr_so_far());
        assert!(t.elapsed() < Duration::from_secs(20), "no heartbeat");
        std::thread::sleep(Duration::from_millis(10));
    }
    p
}

fn statuses(c: &Collector) -> Vec<(CollisionStatus, Instant)> {
    c.snapshot()
        .iter()
        .map(|g| {
            (
                CollisionStatus::decode(&g.data).expect("status decodes"),
                g.at,
            )
        })
        .collect()
}

#[test]
fn frames_in_statuses_out_fault_on_silence_and_garbage_then_recovery() {
    let url = lcm::udpm::test_url();
    let status = Collector::start(&url, "TUNNEL_COLLISION");
    let hb = Collector::start(&url, "HEARTBEAT_TUNNEL_DETECTOR");
    let mut det = start(&url, &[]);
    let lcm = Lcm::new(Some(&url)).unwrap();
    // Frames are prepared before timing starts (ray casting is not the detector's time).
    let frames: Vec<PointCloud> = (0..10).map(|i| cloud(0.2, i, 0)).collect();

    // 1. Ten frames at 10 Hz: ten statuses, WARNING (0.2 m is inside the 0.5 m warning distance).
    let mut sent = Vec::new();
    for mut f in frames.clone() {
        f.utime = now_utime();
        sent.push((f.utime, Instant::now()));
        lcm.publish_msg("LIDAR_POINTS", &f).unwrap();
        std::thread::sleep(Duration::from_millis(100));
    }
    let last_frame = Instant::now() - Duration::from_millis(100);
    // 2. Silence: FAULT within three periods (0.3 s) plus the loop's tick.
    std::thread::sleep(Duration::from_millis(700));
    let got = statuses(&status);
    let per_frame: Vec<_> = got.iter().filter(|(s, _)| s.source_utime != 0).collect();
    assert_eq!(
        per_frame.len(),
        10,
        "{:#?}",
        got.iter().map(|g| &g.0).collect::<Vec<_>>()
    );
    let mut latency = Vec::new();
    for ((s, at), (utime, t_sent)) in per_frame.iter().zip(&sent) {
        assert_eq!(s.source_utime, *utime);
        assert_eq!(s.state, CollisionStatus::WARNING, "{s:?}");
        assert!(
            (s.clearance - 0.2).abs() < 0.04,
            "clearance {}",
            s.clearance
        );
        assert_eq!(s.detector, "tunnel");
        latency.push(at.duration_since(*t_sent));
    }
    latency.sort();
    eprintln!(
        "publication-to-status latency (debug build): median {:?}, max {:?}",
        latency[5], latency[9]
    );
    // Silence FAULTs before the first frame (the detector says FAULT from its start until
    // frames come) are not the ones measured here: those after the last frame are.
    let silent: Vec<_> = got
        .iter()
        .filter(|(s, at)| s.source_utime == 0 && *at >= last_frame)
        .collect();
    assert!(!silent.is_empty(), "no FAULT while the LiDAR was silent");
    let first = silent[0];
    assert_eq!(first.0.state, CollisionStatus::FAULT);
    assert!(
        first.0.fault_reason.contains("no LiDAR frame"),
        "{}",
        first.0.fault_reason
    );
    assert!(first.0.clearance.is_nan());
    let delay = first.1.duration_since(last_frame);
    assert!(
        delay >= Duration::from_millis(290) && delay <= Duration::from_millis(450),
        "FAULT {delay:?} after the last frame"
    );
    // Repeated every period while silent (about 4 in the remaining 0.4 s).
    assert!(silent.len() >= 2, "{} silence FAULTs", silent.len());

    // 3. Garbage on the channel: FAULT "undecodable", counted, and the detector keeps going.
    let before = status.count();
    lcm.publish("LIDAR_POINTS", b"not a point cloud").unwrap();
    let mut f = frames[0].clone();
    f.utime = now_utime();
    f.seq = 100;
    lcm.publish_msg("LIDAR_POINTS", &f).unwrap();
    assert!(status.wait_for(before + 2, Duration::from_secs(5)));
    let got = statuses(&status);
    let tail: Vec<_> = got[before..].iter().map(|(s, _)| s).collect();
    let garbage = tail
        .iter()
        .find(|s| s.fault_reason.contains("undecodable"))
        .expect("undecodable FAULT");
    assert_eq!(garbage.state, CollisionStatus::FAULT);
    // 4. Recovery: the frame after the garbage is judged normally.
    let recovered = tail
        .iter()
        .find(|s| s.source_utime == f.utime)
        .expect("status of the frame after garbage");
    assert_eq!(recovered.state, CollisionStatus::WARNING);
    assert!(det.running(), "{}", det.stderr_so_far());
    // The heartbeat counts the garbage.
    std::thread::sleep(Duration::from_millis(1200));
    let beats = heartbeats(&hb);
    let last = beats.last().expect("heartbeats");
    assert_eq!(counter(last, "clouds_undecodable"), Some(1), "{last:?}");
    assert_eq!(counter(last, "frames"), Some(11));
    assert!(last.dropped >= 1);

    // 5. SIGTERM: a clean exit with a summary.
    det.signal("TERM");
    let out = det.wait(Duration::from_secs(10));
    assert_success(&out, "tunnel-detector");
    assert!(
        stderr(&out).contains("stopped after 11 frames"),
        "{}",
        stderr(&out)
    );
}

#[test]
fn offline_log_gives_json_lines_and_ply_dumps() {
    let dir = tempdir();
    let log = file_in(&dir, "frames.lcmlog");
    let dump = dir.path().join("dump");
    let mut events = Vec::new();
    for (i, gap) in [0.5, 0.2, 0.1].iter().enumerate() {
        let c = cloud(*gap, i as i64, 1_000_000 + i as i64 * 100_000);
        events.push((c.utime, "LIDAR_POINTS".to_string(), c.encode().unwrap()));
    }
    events.push((1_400_000, "LIDAR_POINTS".to_string(), vec![1, 2, 3]));
    write_log(&log, &events);
    let out = detector_cmd(
        "udpm://239.255.76.67:1?ttl=0",
        &[
            "--json",
            "--dump",
            dump.to_str().unwrap(),
            "--log",
            log.to_str().unwrap(),
        ],
    )
    .output()
    .expect("run tunnel-detector");
    assert_success(&out, "tunnel-detector --log");
    let lines: Vec<serde_json::Value> = stdout(&out)
        .lines()
        .map(|l| serde_json::from_str(l).expect("a JSON line"))
        .collect();
    assert_eq!(lines.len(), 4, "{}", stdout(&out));
    let states: Vec<&str> = lines.iter().map(|l| l["state"].as_str().unwrap()).collect();
    assert_eq!(states, ["CLEAR", "WARNING", "COLLISION", "FAULT"]);
    for (l, gap) in lines.iter().zip([0.5, 0.2, 0.1]) {
        let c = l["clearance"].as_f64().unwrap();
        assert!((c - gap).abs() < 0.04, "{l}");
        let counts = &l["counts"];
        assert!(counts["in_range"].as_u64().unwrap() <= counts["raw"].as_u64().unwrap());
        assert!(counts["voxels"].as_u64().unwrap() > 1000);
        assert!(counts["bucket"].as_u64().unwrap() > 50);
        assert!(l["times_us"]["total"].as_u64().is_some());
    }
    assert!(
        lines[3]["fault_reason"]
            .as_str()
            .unwrap()
            .contains("undecodable")
    );
    // One PLY per judged frame, with label and role per vertex.
    let ply = std::fs::read_to_string(dump.join("frame_000001.ply")).unwrap();
    let n: usize = ply
        .lines()
        .find_map(|l| l.strip_prefix("element vertex "))
        .unwrap()
        .parse()
        .unwrap();
    assert_eq!(n as u64, lines[1]["counts"]["voxels"].as_u64().unwrap());
    let body: Vec<&str> = ply
        .lines()
        .skip_while(|l| *l != "end_header")
        .skip(1)
        .collect();
    assert_eq!(body.len(), n);
    let roles: Vec<i32> = body
        .iter()
        .map(|l| l.split(' ').nth(4).unwrap().parse().unwrap())
        .collect();
    assert!(roles.contains(&1) && roles.contains(&2));
    assert!(ply.contains("property int label") && ply.contains("property uchar role"));
    assert!(
        stderr(&out).contains("4 statuses (3 frames, 1 FAULT)"),
        "{}",
        stderr(&out)
    );
}

/// Kinematic mode over multicast: a simulated frame (`wall_left` at t = 0, truth 0.228 m) with
/// the matching inclinometer samples gives WARNING; the same frame with no angles, or with
/// angles whose sensors report failure, gives FAULT with the reason.
#[test]
fn kinematic_mode_uses_the_angles_and_faults_without_them() {
    use lhd_msgs::Inclination;
    use lhd_sim::{Scenario, ScenarioFile, SimConfig, Simulation};
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../config");
    let read = |name: &str| std::fs::read_to_string(dir.join(name)).unwrap();
    let cfg: SimConfig = toml::from_str(&read("sim.toml")).unwrap();
    let file: ScenarioFile = toml::from_str(&read("scenarios/wall_left.toml")).unwrap();
    let sc = Scenario::new(file, cfg.scene.truck_pose).unwrap();
    let sim = Simulation::new(cfg, sc, 7).unwrap();
    let frame = sim.lidar_frame(0.0);
    let s = sim.inclinations(0.0);
    let truth = sim.truth(0.0).tunnel.distance;
    let cloud_at = |utime: i64, seq: i64| PointCloud {
        utime,
        seq,
        frame: "lidar".into(),
        num_points: frame.points.len() as i32,
        x: frame.points.iter().map(|p| p[0]).collect(),
        y: frame.points.iter().map(|p| p[1]).collect(),
        z: frame.points.iter().map(|p| p[2]).collect(),
        ..PointCloud::default()
    };
    let angle_at = |utime: i64, seq: i64, status: i8| Inclination {
        utime,
        seq,
        boom_inclination: s.boom,
        bucket_inclination: s.bucket,
        chassis_pitch: s.pitch,
        chassis_roll: s.roll,
        boom_status: status,
        bucket_status: Inclination::STATUS_OK,
        chassis_status: Inclination::STATUS_OK,
    };

    let url = lcm::udpm::test_url();
    let status = Collector::start(&url, "TUNNEL_COLLISION");
    let hb = Collector::start(&url, "HEARTBEAT_TUNNEL_DETECTOR");
    let mut p = Proc::spawn(
        Command::new(lhd_system_tests::bin("tunnel-detector"))
            .arg("--lcm-url")
            .arg(&url)
            .args(["--set", "tunnel.mode=kinematic"]),
        "tunnel-detector",
    );
    let t = Instant::now();
    while hb.count() == 0 {
        assert!(p.running(), "exited: {}", p.stderr_so_far());
        assert!(t.elapsed() < Duration::from_secs(20), "no heartbeat");
        std::thread::sleep(Duration::from_millis(10));
    }
    let lcm = Lcm::new(Some(&url)).unwrap();
    let wait_for = |utime: i64| -> CollisionStatus {
        let t = Instant::now();
        loop {
            if let Some((s, _)) = statuses(&status)
                .into_iter()
                .find(|(s, _)| s.source_utime == utime)
            {
                return s;
            }
            assert!(
                t.elapsed() < Duration::from_secs(10),
                "no status for frame {utime}"
            );
            std::thread::sleep(Duration::from_millis(10));
        }
    };

    // 1. No angles yet: FAULT.
    let t1 = now_utime();
    lcm.publish_msg("LIDAR_POINTS", &cloud_at(t1, 1)).unwrap();
    let s1 = wait_for(t1);
    assert_eq!(s1.state, CollisionStatus::FAULT);
    assert!(
        s1.fault_reason.contains("no inclination samples"),
        "{}",
        s1.fault_reason
    );

    // 2. Samples around the frame time: the verdict of the truth (WARNING at 0.228 m).
    let t2 = now_utime();
    for k in 0..4 {
        lcm.publish_msg(
            "LHD_ANGLES",
            &angle_at(t2 - 60_000 + k * 20_000, k, Inclination::STATUS_OK),
        )
        .unwrap();
    }
    std::thread::sleep(Duration::from_millis(50));
    lcm.publish_msg("LIDAR_POINTS", &cloud_at(t2, 2)).unwrap();
    let s2 = wait_for(t2);
    assert_eq!(s2.state, CollisionStatus::WARNING, "{s2:?}");
    // Measured to within 4 cm; the rock hidden behind the bucket, continued from what is seen
    // (minus its margin), may read a few centimetres closer.
    assert!(
        s2.clearance < truth + 0.04 && s2.clearance > truth - 0.07,
        "clearance {} truth {truth}",
        s2.clearance
    );
    assert!(
        s2.tooth_tip.iter().all(|v| v.is_finite()),
        "{:?}",
        s2.tooth_tip
    );

    // 3. The boom sensor reports failure: FAULT.
    let t3 = now_utime();
    for k in 0..4 {
        lcm.publish_msg(
            "LHD_ANGLES",
            &angle_at(t3 - 60_000 + k * 20_000, 10 + k, Inclination::STATUS_FAILED),
        )
        .unwrap();
    }
    std::thread::sleep(Duration::from_millis(50));
    lcm.publish_msg("LIDAR_POINTS", &cloud_at(t3, 3)).unwrap();
    let s3 = wait_for(t3);
    assert_eq!(s3.state, CollisionStatus::FAULT);
    assert!(s3.fault_reason.contains("status"), "{}", s3.fault_reason);

    // 4. Angles too old for the next frame: FAULT (stale).
    std::thread::sleep(Duration::from_millis(200));
    let t4 = now_utime();
    lcm.publish_msg("LIDAR_POINTS", &cloud_at(t4, 4)).unwrap();
    let s4 = wait_for(t4);
    assert_eq!(s4.state, CollisionStatus::FAULT);
    assert!(s4.fault_reason.contains("stale"), "{}", s4.fault_reason);
}
