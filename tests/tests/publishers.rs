//! `lidar-publisher` and `angle-publisher` as programs: started a second apart they agree on the
//! bucket's pose; offline logs hold exactly the library's frames and samples; recorded PCD/PLY
//! scans are published in order; bad input is a clear error.

use std::cell::RefCell;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::rc::Rc;
use std::time::{Duration, Instant};

use lcm_codec::Message;
use lhd_msgs::{Inclination, PointCloud, SimTruth, TruckPose};
use lhd_sim::{Scenario, ScenarioFile, SimConfig, Simulation, Timeline};
use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use parry3d_f64::query::PointQuery;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn config() -> SimConfig {
    let text = std::fs::read_to_string(root().join("config/sim.toml")).expect("config/sim.toml");
    toml::from_str(&text).expect("sim.toml parses")
}

/// The simulation the publishers run by default (truck_loading), with a seed.
fn simulation(seed: u64) -> Simulation {
    let cfg = config();
    let text = std::fs::read_to_string(root().join("config/scenarios/truck_loading.toml")).unwrap();
    let file: ScenarioFile = toml::from_str(&text).unwrap();
    let sc = Scenario::new(file, cfg.scene.truck_pose).unwrap();
    Simulation::new(cfg, sc, seed).unwrap()
}

fn now_utime() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_micros() as i64
}

fn spawn(name: &str, args: &[&str]) -> Child {
    Command::new(lhd_system_tests::bin(name))
        .args(args)
        .current_dir(root())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("cannot start {name}: {e}"))
}

/// Waits for a child started by this test, killing it (by its own handle) after `limit`.
fn finish(mut child: Child, name: &str, limit: Duration) -> Output {
    let t0 = Instant::now();
    while t0.elapsed() < limit {
        if let Ok(Some(_)) = child.try_wait() {
            return child.wait_with_output().expect("output");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = child.kill();
    let out = child.wait_with_output().expect("output");
    panic!(
        "{name} did not stop within {limit:?}; stderr:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn run(name: &str, args: &[&str]) -> Output {
    finish(spawn(name, args), name, Duration::from_secs(120))
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn assert_ok(o: &Output, what: &str) {
    assert!(o.status.success(), "{what} failed: {}", stderr(o));
}

fn log_events(path: &Path) -> Vec<lcm_log::Event> {
    let mut r = lcm_log::LogReader::open(path).expect("log opens");
    let mut out = Vec::new();
    while let Some(item) = r.next_item().expect("log reads") {
        match item {
            lcm_log::LogItem::Event(e) => out.push(e),
            lcm_log::LogItem::Skipped(s) => panic!("damaged log: {s:?}"),
        }
    }
    out
}

fn points_of(m: &PointCloud) -> Vec<[f32; 3]> {
    (0..m.x.len()).map(|i| [m.x[i], m.y[i], m.z[i]]).collect()
}

fn bits(p: &[[f32; 3]]) -> Vec<u32> {
    p.iter().flat_map(|q| q.map(f32::to_bits)).collect()
}

/// `T_BK` from a truth message: its bucket orientation and tooth tip (the hinge is the tip minus
/// the rotated tooth-tip offset of the configuration).
fn bucket_pose(t: &SimTruth, cfg: &SimConfig) -> Isometry3<f64> {
    let q = t.bucket_orientation;
    let r = UnitQuaternion::from_quaternion(Quaternion::new(q[0], q[1], q[2], q[3]));
    let tip = Vector3::from(t.tooth_tip_base);
    let k = Vector3::from(cfg.lhd.tooth_tip);
    Isometry3::from_parts(Translation3::from(tip - r * k), r)
}

/// Points of a cloud (LiDAR frame) within 3 cm of the bucket posed at `bk` (base frame).
fn near_bucket(sim: &Simulation, cloud: &[[f32; 3]], bk: &Isometry3<f64>) -> usize {
    let lb = sim.lidar().mount();
    let kb = bk.inverse();
    cloud
        .iter()
        .filter(|p| {
            let k = kb * (lb * Point3::new(p[0] as f64, p[1] as f64, p[2] as f64));
            sim.lhd().bucket.distance_to_local_point(&k, false) < 0.03
        })
        .count()
}

#[test]
fn publishers_started_a_second_apart_agree_on_the_bucket() {
    let url = lcm::udpm::test_url();
    // Scenario time 0 nine seconds ago: the boom is rising as the LHD enters the bay.
    let start = now_utime() - 9_000_000;
    let start_s = start.to_string();
    let common = [
        "--lcm-url",
        url.as_str(),
        "--start-utime",
        start_s.as_str(),
        "--seed",
        "5",
    ];

    let lcm = lcm::Lcm::new(Some(&url)).expect("lcm");
    let clouds: Rc<RefCell<Vec<PointCloud>>> = Rc::default();
    let truths: Rc<RefCell<Vec<SimTruth>>> = Rc::default();
    let c2 = clouds.clone();
    let _s1 = lcm
        .subscribe_msg::<PointCloud, _>("LIDAR_POINTS", move |_, m, _| {
            c2.borrow_mut().push(m.expect("decodes"))
        })
        .unwrap();
    let t2 = truths.clone();
    let _s2 = lcm
        .subscribe_msg::<SimTruth, _>("SIM_TRUTH", move |_, m, _| {
            t2.borrow_mut().push(m.expect("decodes"))
        })
        .unwrap();

    let mut a_args = common.to_vec();
    a_args.extend(["--duration", "5"]);
    let angles = spawn("angle-publisher", &a_args);
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(1) {
        lcm.handle_timeout(Duration::from_millis(50)).unwrap();
    }
    let mut l_args = common.to_vec();
    l_args.extend(["--duration", "3"]);
    let mut lidar = spawn("lidar-publisher", &l_args);
    let deadline = Instant::now() + Duration::from_secs(30);
    while Instant::now() < deadline {
        lcm.handle_timeout(Duration::from_millis(50)).unwrap();
        if let Ok(Some(_)) = lidar.try_wait() {
            break;
        }
    }
    // Drain what is still in flight.
    for _ in 0..10 {
        lcm.handle_timeout(Duration::from_millis(20)).unwrap();
    }
    let _ = lidar.kill();
    let l_out = lidar.wait_with_output().unwrap();
    assert_ok(&l_out, "lidar-publisher");
    let a_out = finish(angles, "angle-publisher", Duration::from_secs(20));
    assert_ok(&a_out, "angle-publisher");

    let clouds = clouds.borrow();
    let truths = truths.borrow();
    assert!(
        clouds.len() >= 5,
        "only {} scans received: {}",
        clouds.len(),
        stderr(&l_out)
    );
    assert!(truths.len() >= 30, "only {} truths received", truths.len());
    for w in clouds.windows(2) {
        assert!(
            w[1].seq == w[0].seq + 1 || w[1].seq > w[0].seq,
            "sequence numbers increase"
        );
        assert_eq!(
            w[1].utime % 100_000,
            0,
            "scans are stamped on the 10 Hz grid"
        );
    }

    let sim = simulation(5);
    let cfg = config();
    let tl = Timeline::new(start, sim.duration(), true);
    let mut pairs = 0;
    let mut checked_bits = 0;
    let mut controls = 0;
    for c in clouds.iter() {
        let Some(tr) = truths.iter().find(|t| t.utime == c.utime) else {
            continue;
        };
        pairs += 1;
        let cloud = points_of(c);
        // The truth of one process puts the bucket where the other process's LiDAR sees it.
        let here = near_bucket(&sim, &cloud, &bucket_pose(tr, &cfg));
        assert!(
            here >= 100,
            "only {here} scan points on the bucket the truth describes"
        );
        // Against the earliest truth, when the bucket was elsewhere, far fewer fit.
        let old = &truths[0];
        let moved = (Vector3::from(old.tooth_tip_base) - Vector3::from(tr.tooth_tip_base)).norm();
        if moved > 0.8 {
            let there = near_bucket(&sim, &cloud, &bucket_pose(old, &cfg));
            assert!(
                there * 4 < here,
                "{there} of {here} points also fit a bucket {moved:.2} m away"
            );
            controls += 1;
        }
        // Both agree with the library, bit for bit.
        let t = tl.scenario_time(c.utime);
        let truth = sim.truth(t);
        assert_eq!(
            tr.tooth_tip_base,
            <[f64; 3]>::from(truth.tooth_tip_base.coords)
        );
        assert_eq!(tr.tunnel_distance, truth.tunnel.distance);
        if checked_bits < 2 {
            let f = sim.lidar_frame_keyed(t, c.utime);
            assert_eq!(
                bits(&cloud),
                bits(&f.points),
                "scan at {} differs from the library's",
                c.utime
            );
            checked_bits += 1;
        }
    }
    assert!(
        pairs >= 5,
        "only {pairs} scans had a truth of the same instant"
    );
    assert!(controls >= 1, "the bucket should have moved during the run");
}

#[test]
fn offline_logs_hold_the_library_frames_and_samples() {
    let dir = tempfile::tempdir().unwrap();
    let scans = dir.path().join("scans.lcmlog");
    let angles = dir.path().join("angles.lcmlog");
    let start: i64 = 1_765_432_100_000_000;
    let s = start.to_string();
    let out = run(
        "lidar-publisher",
        &[
            "--out",
            scans.to_str().unwrap(),
            "--start-utime",
            &s,
            "--duration",
            "0.5",
            "--seed",
            "2",
        ],
    );
    assert_ok(&out, "lidar-publisher --out");
    let out = run(
        "angle-publisher",
        &[
            "--out",
            angles.to_str().unwrap(),
            "--start-utime",
            &s,
            "--duration",
            "0.5",
            "--seed",
            "2",
        ],
    );
    assert_ok(&out, "angle-publisher --out");

    let sim = simulation(2);
    let tl = Timeline::new(start, sim.duration(), true);
    let ev = log_events(&scans);
    assert_eq!(ev.len(), 5, "0.5 s at 10 Hz");
    for (k, e) in ev.iter().enumerate() {
        assert_eq!(e.channel, "LIDAR_POINTS");
        assert_eq!(e.timestamp_us, start + k as i64 * 100_000);
        let m = PointCloud::decode(&e.data).unwrap();
        assert_eq!(m.seq, k as i64);
        assert_eq!(m.utime, e.timestamp_us);
        assert_eq!(m.frame, "lidar");
        if k == 3 {
            let f = sim.lidar_frame_keyed(tl.scenario_time(m.utime), m.utime);
            assert_eq!(bits(&points_of(&m)), bits(&f.points));
        }
    }
    // A second run with the same seed writes the same bytes.
    let again = dir.path().join("again.lcmlog");
    let out = run(
        "lidar-publisher",
        &[
            "--out",
            again.to_str().unwrap(),
            "--start-utime",
            &s,
            "--duration",
            "0.2",
            "--seed",
            "2",
        ],
    );
    assert_ok(&out, "lidar-publisher --out again");
    let ev2 = log_events(&again);
    assert_eq!(ev2[..], ev[..2]);

    let ev = log_events(&angles);
    let count = |c: &str| ev.iter().filter(|e| e.channel == c).count();
    assert_eq!(count("LHD_ANGLES"), 25, "0.5 s at 50 Hz");
    assert_eq!(count("TRUCK_POSE"), 5);
    assert_eq!(count("SIM_TRUTH"), 5);
    assert!(
        ev.windows(2)
            .all(|w| w[0].timestamp_us <= w[1].timestamp_us),
        "in time order"
    );
    for e in ev.iter().filter(|e| e.channel == "LHD_ANGLES") {
        let m = Inclination::decode(&e.data).unwrap();
        let k = m.utime / sim.inclination_period_us();
        assert_eq!(m.utime % sim.inclination_period_us(), 0);
        let s = sim.inclination_sample_on(&tl, k);
        assert_eq!(
            (m.boom_inclination, m.bucket_inclination),
            (s.boom, s.bucket)
        );
        assert_eq!(m.boom_status, Inclination::STATUS_OK);
    }
    // The truck in the world, and the LHD's own pose at every angle sample's instant (both
    // published before the sample): together they place the truck in the moving base frame.
    let mut lhd_poses = 0;
    for e in ev.iter().filter(|e| e.channel == "TRUCK_POSE") {
        let m = TruckPose::decode(&e.data).unwrap();
        assert_eq!(m.frame, TruckPose::FRAME_WORLD);
        let p = sim.truck_in_world(tl.scenario_time(m.utime));
        assert_eq!(
            m.position,
            [p.translation.x, p.translation.y, p.translation.z]
        );
    }
    for (i, e) in ev
        .iter()
        .enumerate()
        .filter(|(_, e)| e.channel == "LHD_POSE")
    {
        let m = lhd_msgs::LhdPose::decode(&e.data).unwrap();
        let p = sim.state_at(tl.scenario_time(m.utime)).base_pose();
        assert_eq!(
            m.position,
            [p.translation.x, p.translation.y, p.translation.z]
        );
        // The truck's pose (when due) comes between the LHD's pose and the sample.
        let next = ev[i + 1..]
            .iter()
            .find(|e| e.channel != "TRUCK_POSE")
            .unwrap();
        assert_eq!(next.channel, "LHD_ANGLES");
        assert_eq!(Inclination::decode(&next.data).unwrap().utime, m.utime);
        lhd_poses += 1;
    }
    assert_eq!(
        lhd_poses,
        ev.iter().filter(|e| e.channel == "LHD_ANGLES").count()
    );
}

fn write_scans(dir: &Path) -> Vec<Vec<[f32; 3]>> {
    let a = vec![[1.0f32, 2.0, 3.0], [4.5, -1.0, 0.25]];
    let b = vec![[0.5f32, 0.5, 0.5], [7.0, 8.0, 9.0], [-1.0, -2.0, -3.0]];
    let c = vec![[10.0f32, 0.0, 1.0]];
    std::fs::write(
        dir.join("01.pcd"),
        "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 3\nHEIGHT 1\nPOINTS 3\nDATA ascii\n\
         1 2 3\nnan 0 0\n4.5 -1 0.25\n",
    )
    .unwrap();
    let mut bin = b"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 3\nHEIGHT 1\nPOINTS 3\nDATA binary\n".to_vec();
    for p in &b {
        for v in p {
            bin.extend(v.to_le_bytes());
        }
    }
    std::fs::write(dir.join("02.pcd"), bin).unwrap();
    std::fs::write(
        dir.join("03.ply"),
        b"ply\nformat binary_little_endian 1.0\nelement vertex 99\nend_header\n",
    )
    .unwrap();
    let mut ply = b"ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n".to_vec();
    for v in &c[0] {
        ply.extend(v.to_le_bytes());
    }
    std::fs::write(dir.join("04.ply"), ply).unwrap();
    std::fs::write(dir.join("notes.txt"), "not a scan").unwrap();
    vec![a, b, c]
}

#[test]
fn recorded_scans_are_published_in_order_and_bad_files_skipped() {
    let dir = tempfile::tempdir().unwrap();
    let scans = dir.path().join("scans");
    std::fs::create_dir(&scans).unwrap();
    let expected = write_scans(&scans);
    let log = dir.path().join("scans.lcmlog");
    let start = "1765432100000000";
    let out = run(
        "lidar-publisher",
        &[
            "--scans",
            scans.to_str().unwrap(),
            "--out",
            log.to_str().unwrap(),
            "--start-utime",
            start,
            "--rate",
            "5",
        ],
    );
    assert_ok(&out, "lidar-publisher --scans --out");
    assert!(stderr(&out).contains("1 unreadable"), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("1 NaN points dropped"),
        "{}",
        stderr(&out)
    );
    let ev = log_events(&log);
    assert_eq!(ev.len(), 3);
    for (k, (e, want)) in ev.iter().zip(&expected).enumerate() {
        let m = PointCloud::decode(&e.data).unwrap();
        assert_eq!(points_of(&m), *want);
        assert_eq!(m.utime, 1_765_432_100_000_000 + k as i64 * 200_000);
    }

    // Live: the files go out on LCM at the given rate.
    let url = lcm::udpm::test_url();
    let lcm = lcm::Lcm::new(Some(&url)).unwrap();
    let got: Rc<RefCell<Vec<PointCloud>>> = Rc::default();
    let g2 = got.clone();
    let _s = lcm
        .subscribe_msg::<PointCloud, _>("LIDAR_POINTS", move |_, m, _| {
            g2.borrow_mut().push(m.expect("decodes"))
        })
        .unwrap();
    let mut child = spawn(
        "lidar-publisher",
        &[
            "--scans",
            scans.to_str().unwrap(),
            "--lcm-url",
            &url,
            "--rate",
            "10",
        ],
    );
    let deadline = Instant::now() + Duration::from_secs(10);
    while Instant::now() < deadline && got.borrow().len() < 3 {
        lcm.handle_timeout(Duration::from_millis(50)).unwrap();
    }
    let out = finish_soon(&mut child);
    assert_ok(&out, "lidar-publisher --scans");
    let got = got.borrow();
    assert_eq!(got.len(), 3);
    assert_eq!(points_of(&got[2]), expected[2]);
    let dt = got[2].utime - got[0].utime;
    assert_eq!(
        dt, 200_000,
        "two periods of 100 ms between the first and the last"
    );
}

fn finish_soon(child: &mut Child) -> Output {
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(5) {
        if let Ok(Some(_)) = child.try_wait() {
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = child.kill();
    let mut out = Output {
        status: child.wait().unwrap(),
        stdout: Vec::new(),
        stderr: Vec::new(),
    };
    if let Some(mut e) = child.stderr.take() {
        use std::io::Read;
        let _ = e.read_to_end(&mut out.stderr);
    }
    out
}

#[test]
fn bad_input_is_a_clear_error() {
    let out = run(
        "lidar-publisher",
        &[
            "--scenario",
            "/nonexistent/scenario.toml",
            "--out",
            "/tmp/never.lcmlog",
        ],
    );
    assert!(!out.status.success());
    assert!(
        stderr(&out).contains("cannot read scenario"),
        "{}",
        stderr(&out)
    );
    let out = run(
        "angle-publisher",
        &["--set", "lidar.bogus=1", "--duration", "0"],
    );
    assert!(!out.status.success());
    assert!(stderr(&out).contains("bogus"), "{}", stderr(&out));
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.toml");
    std::fs::write(
        &bad,
        "name = \"x\"\n[[keyframes]]\nt = 0.0\nq1 = 2.0\n[[keyframes]]\nt = 1.0\n",
    )
    .unwrap();
    let out = run(
        "angle-publisher",
        &["--scenario", bad.to_str().unwrap(), "--duration", "0"],
    );
    assert!(!out.status.success());
    assert!(stderr(&out).contains("outside"), "{}", stderr(&out));
    let out = run(
        "lidar-publisher",
        &["--scans", dir.path().to_str().unwrap(), "--duration", "0"],
    );
    assert!(!out.status.success());
    assert!(
        stderr(&out).contains("no .pcd or .ply files"),
        "{}",
        stderr(&out)
    );
}
