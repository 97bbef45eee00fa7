//! `truck-detector` end to end over multicast (each test on its own port): angle samples and
//! truck poses in, one `TRUCK_COLLISION` per sample out; FAULT from the watchdog when the input
//! goes stale; bad input never kills it; Ctrl-C stops it cleanly; `--log` offline mode.

use std::cell::RefCell;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::rc::Rc;
use std::time::{Duration, Instant};

use lcm::{Lcm, Message};
use lhd_msgs::{CollisionStatus, Heartbeat, Inclination, TruckPose};

fn config_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../config")
}

struct Detector {
    child: Child,
}

impl Detector {
    fn start(url: &str, sets: &[&str]) -> Detector {
        let mut cmd = Command::new(lhd_system_tests::bin("truck-detector"));
        cmd.arg("--config")
            .arg(config_dir().join("truck-detector.toml"))
            .arg("--lcm-url")
            .arg(url);
        for s in sets {
            cmd.arg("--set").arg(s);
        }
        let child = cmd
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start truck-detector");
        Detector { child }
    }

    /// SIGINT, then the exit status and stderr.
    fn interrupt(mut self) -> (std::process::ExitStatus, String) {
        let pid = self.child.id().to_string();
        let ok = Command::new("kill").args(["-INT", &pid]).status().unwrap();
        assert!(ok.success());
        let start = Instant::now();
        loop {
            if let Some(st) = self.child.try_wait().unwrap() {
                let mut err = String::new();
                use std::io::Read;
                self.child
                    .stderr
                    .take()
                    .unwrap()
                    .read_to_string(&mut err)
                    .unwrap();
                return (st, err);
            }
            assert!(
                start.elapsed() < Duration::from_secs(5),
                "no exit 5 s after SIGINT"
            );
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

impl Drop for Detector {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn now_us() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_micros() as i64
}

/// Level chassis: the sensors read the absolute angles (q1 and q1 + q2).
fn angles(seq: i64, q1: f64, q2: f64) -> Inclination {
    Inclination {
        utime: now_us(),
        seq,
        boom_inclination: q1,
        bucket_inclination: q1 + q2,
        chassis_pitch: 0.0,
        chassis_roll: 0.0,
        boom_status: Inclination::STATUS_OK,
        bucket_status: Inclination::STATUS_OK,
        chassis_status: Inclination::STATUS_OK,
    }
}

/// The truck across the LHD's path (its x axis along B's -y). With the bucket at q = (0, 0)
/// the bucket's heel line is at x = 3.4, z = 1.5 in B; `wall_dz` puts the near side wall's top
/// that far above it (negative: below, i.e. clear), its thickness centred under the heel.
fn truck_pose(seq: i64, wall_dz: f64, far: bool) -> TruckPose {
    let s = std::f64::consts::FRAC_1_SQRT_2;
    TruckPose {
        utime: now_us(),
        seq,
        position: if far {
            [30.0, 2.85, -1.35]
        } else {
            [3.4 + 1.45, 2.85, 1.5 + wall_dz - 2.9]
        },
        orientation: [s, 0.0, 0.0, -s],
        // In the base frame, and no LHD_POSE: the detector takes it as the LHD standing still.
        frame: TruckPose::FRAME_BASE,
        status: TruckPose::STATUS_OK,
    }
}

type Received = Rc<RefCell<Vec<(CollisionStatus, Instant)>>>;

fn listen(lcm: &Lcm) -> (Received, lcm::Subscription) {
    let got: Received = Rc::new(RefCell::new(Vec::new()));
    let sink = got.clone();
    let sub = lcm
        .subscribe_msg::<CollisionStatus, _>("TRUCK_COLLISION", move |_, m, _| {
            sink.borrow_mut()
                .push((m.expect("our status decodes"), Instant::now()))
        })
        .unwrap();
    (got, sub)
}

/// Dispatches for `d`.
fn pump(lcm: &Lcm, d: Duration) {
    let end = Instant::now() + d;
    while Instant::now() < end {
        lcm.handle_timeout(Duration::from_millis(2)).unwrap();
    }
}

/// Waits until a status satisfying `f` has arrived (after index `from`); returns its index.
fn wait_for(
    lcm: &Lcm,
    got: &Received,
    from: usize,
    timeout: Duration,
    f: impl Fn(&CollisionStatus) -> bool,
) -> usize {
    let end = Instant::now() + timeout;
    loop {
        if let Some(i) = got.borrow().iter().skip(from).position(|(m, _)| f(m)) {
            return from + i;
        }
        assert!(
            Instant::now() < end,
            "no matching status within {timeout:?}; got {:?}",
            got.borrow().last()
        );
        lcm.handle_timeout(Duration::from_millis(5)).unwrap();
    }
}

#[test]
fn angles_in_statuses_out_and_stale_input_gives_fault() {
    let url = lcm::udpm::test_url();
    // 20 Hz angles: stale after 3 periods = 150 ms; truck pose stale after 3 x 0.1 s.
    let det = Detector::start(&url, &["timing.angle_period=0.05"]);
    let lcm = Lcm::new(Some(&url)).unwrap();
    let (got, _sub) = listen(&lcm);
    let hb_count = Rc::new(RefCell::new(0));
    let hb_sink = hb_count.clone();
    let _hb = lcm
        .subscribe_msg::<Heartbeat, _>("HEARTBEAT_TRUCK_DETECTOR", move |_, m, _| {
            assert_eq!(m.unwrap().program, "truck-detector");
            *hb_sink.borrow_mut() += 1;
        })
        .unwrap();

    // Before any input: FAULT from the watchdog, saying why.
    let i = wait_for(&lcm, &got, 0, Duration::from_secs(10), |m| {
        m.state == CollisionStatus::FAULT
    });
    assert!(
        got.borrow()[i]
            .0
            .fault_reason
            .contains("no inclination samples"),
        "{:?}",
        got.borrow()[i].0
    );

    // Phase A: truck far away, 20 samples -> 20 CLEAR statuses, one per sample.
    let mut seq = 0;
    let mut pose_seq = 0;
    lcm.publish_msg("TRUCK_POSE", &truck_pose(pose_seq, 0.0, true))
        .unwrap();
    pump(&lcm, Duration::from_millis(20));
    let start = got.borrow().len();
    let mut sent = Vec::new();
    for _ in 0..20 {
        // The truck pose at 40 Hz too (it goes stale after 0.3 s).
        pose_seq += 1;
        lcm.publish_msg("TRUCK_POSE", &truck_pose(pose_seq, 0.0, true))
            .unwrap();
        seq += 1;
        let m = angles(seq, 0.0, 0.0);
        sent.push(m.utime);
        lcm.publish_msg("LHD_ANGLES", &m).unwrap();
        pump(&lcm, Duration::from_millis(25));
    }
    pump(&lcm, Duration::from_millis(50));
    let answers: Vec<CollisionStatus> = got.borrow()[start..]
        .iter()
        .map(|(m, _)| m.clone())
        .filter(|m| sent.contains(&m.source_utime))
        .collect();
    assert_eq!(
        answers.len(),
        20,
        "one status per angle sample: {answers:#?}"
    );
    for (m, s) in answers.iter().zip(&sent) {
        assert_eq!(m.source_utime, *s);
        assert_eq!(m.state, CollisionStatus::CLEAR, "{m:?}");
        assert_eq!(m.detector, "truck");
        assert_eq!(m.frame, "base");
        assert_eq!(m.threshold, 0.15);
        // The SAT value bounds the exact clearance from below; the reported clearance is the
        // exact one minus `clearance_margin` (0.02 m in config/truck-detector.toml).
        assert!(
            m.clearance > 20.0 && m.sat_value > 0.0 && m.sat_value <= m.clearance + 0.02 + 1e-9
        );
        // Tooth tip at q = (0, 0), worked by hand: pivot (0, 0, 1.9) + (3.2 + 1.75, 0, -0.35).
        let tip = [4.95, 0.0, 1.55];
        assert!(
            (0..3).all(|k| (m.tooth_tip[k] - tip[k]).abs() < 1e-9),
            "{:?}",
            m.tooth_tip
        );
        assert!(m.fault_reason.is_empty());
    }
    assert!(answers.windows(2).all(|w| w[1].seq > w[0].seq));

    // Phase B: the near side wall's top 5 cm into the bucket's heel -> COLLISION, right_wall.
    pose_seq += 1;
    lcm.publish_msg("TRUCK_POSE", &truck_pose(pose_seq, 0.05, false))
        .unwrap();
    pump(&lcm, Duration::from_millis(20));
    let from = got.borrow().len();
    seq += 1;
    lcm.publish_msg("LHD_ANGLES", &angles(seq, 0.0, 0.0))
        .unwrap();
    let i = wait_for(&lcm, &got, from, Duration::from_secs(2), |m| {
        m.state != CollisionStatus::FAULT
    });
    let m = got.borrow()[i].0.clone();
    assert_eq!(m.state, CollisionStatus::COLLISION, "{m:?}");
    assert_eq!(m.part, "right_wall");
    // 5 cm into the wall, minus the 0.02 m clearance_margin.
    assert!(
        m.clearance < 0.0 && m.clearance >= -0.05 - 0.02 - 1e-6,
        "{m:?}"
    );
    // 30 cm above the wall: WARNING.
    pose_seq += 1;
    lcm.publish_msg("TRUCK_POSE", &truck_pose(pose_seq, -0.3, false))
        .unwrap();
    pump(&lcm, Duration::from_millis(20));
    let from = got.borrow().len();
    seq += 1;
    lcm.publish_msg("LHD_ANGLES", &angles(seq, 0.0, 0.0))
        .unwrap();
    let i = wait_for(&lcm, &got, from, Duration::from_secs(2), |m| {
        m.state != CollisionStatus::FAULT
    });
    let m = got.borrow()[i].0.clone();
    assert_eq!(m.state, CollisionStatus::WARNING, "{m:?}");
    assert!((m.clearance - (0.3 - 0.02)).abs() < 1e-6, "{m:?}");

    // Phase C: angles stop. FAULT must come once the last sample is older than three periods
    // (150 ms), not before, and promptly after: the watchdog wakes at the instant the sample goes
    // stale (the slack is the host's scheduling: LCM's receive thread, this test's 5 ms pump).
    let last_sent = Instant::now();
    let from = got.borrow().len();
    let i = wait_for(&lcm, &got, from, Duration::from_secs(2), |m| {
        m.state == CollisionStatus::FAULT
    });
    let (m, at) = got.borrow()[i].clone();
    let waited = at.duration_since(last_sent);
    // The age is the watchdog's wake-up time minus the sample's: the limit, plus the host's
    // scheduling (151 ms seen on a loaded CI host).
    let age: f64 = m
        .fault_reason
        .strip_prefix("inclinations stale: ")
        .and_then(|r| r.strip_suffix(" ms from the time judged, limit 150 ms"))
        .and_then(|a| a.parse().ok())
        .unwrap_or_else(|| panic!("unexpected reason: {m:?}"));
    assert!((150.0..=200.0).contains(&age), "{m:?}");
    assert!(m.clearance.is_nan() && m.sat_value.is_nan());
    assert!(
        waited >= Duration::from_millis(140),
        "FAULT too early: {waited:?}"
    );
    assert!(
        waited <= Duration::from_millis(150 + 50),
        "FAULT too late: {waited:?}"
    );
    // ... and it keeps saying so while nothing arrives.
    pump(&lcm, Duration::from_millis(300));
    let faults = got.borrow()[i..]
        .iter()
        .filter(|(m, _)| m.state == CollisionStatus::FAULT)
        .count();
    assert!(faults >= 3, "{faults} FAULT statuses in 300 ms");

    // Phase D: angles flow again but the truck pose stops: FAULT naming TRUCK_POSE after 0.3 s.
    let pose_sent = Instant::now();
    let mut stale_pose_seen = None;
    while pose_sent.elapsed() < Duration::from_millis(800) {
        seq += 1;
        lcm.publish_msg("LHD_ANGLES", &angles(seq, 0.0, 0.0))
            .unwrap();
        pump(&lcm, Duration::from_millis(25));
        if stale_pose_seen.is_none()
            && got
                .borrow()
                .iter()
                .rev()
                .take(3)
                .any(|(m, _)| m.fault_reason.contains("truck pose stale"))
        {
            stale_pose_seen = Some(pose_sent.elapsed());
        }
    }
    let t = stale_pose_seen.expect("no truck pose stale FAULT");
    // The pose was sent before phase C (over 0.45 s ago): stale immediately.
    assert!(t < Duration::from_millis(200), "{t:?}");

    assert!(*hb_count.borrow() >= 1, "no heartbeat");
    let (st, err) = det.interrupt();
    assert!(st.success(), "exit {st:?}: {err}");
    assert!(err.contains("stopped"), "{err}");
}

#[test]
fn bad_input_is_fault_never_a_crash() {
    let url = lcm::udpm::test_url();
    // A fixed truck pose from the command line (far away): TRUCK_POSE is ignored.
    let det = Detector::start(
        &url,
        &[
            r#"truck.truck_pose={ source = "fixed", position = [30.0, 0.0, 0.0], orientation = [1.0, 0.0, 0.0, 0.0] }"#,
        ],
    );
    let lcm = Lcm::new(Some(&url)).unwrap();
    let (got, _sub) = listen(&lcm);
    wait_for(&lcm, &got, 0, Duration::from_secs(10), |m| {
        m.state == CollisionStatus::FAULT
    });
    let mut seq = 0;
    let ask = |m: Inclination, lcm: &Lcm| {
        let from = got.borrow().len();
        let stamp = m.utime;
        lcm.publish_msg("LHD_ANGLES", &m).unwrap();
        let i = wait_for(lcm, &got, from, Duration::from_secs(2), |s| {
            s.source_utime == stamp
        });
        got.borrow()[i].0.clone()
    };
    // Garbage and foreign messages on the channel: ignored (counted).
    lcm.publish("LHD_ANGLES", b"not an inclination").unwrap();
    lcm.publish("LHD_ANGLES", &truck_pose(0, 0.0, true).encode().unwrap())
        .unwrap();
    seq += 1;
    let ok = ask(angles(seq, 0.0, 0.0), &lcm);
    assert_eq!(ok.state, CollisionStatus::CLEAR, "fixed far truck: {ok:?}");
    // Samples that cannot be used are rejected: no status, counted; the ones after are judged.
    let rejected = |m: Inclination, lcm: &Lcm| {
        let from = got.borrow().len();
        let stamp = m.utime;
        lcm.publish_msg("LHD_ANGLES", &m).unwrap();
        pump(lcm, Duration::from_millis(150));
        assert!(
            got.borrow()[from..]
                .iter()
                .all(|(s, _)| s.source_utime != stamp),
            "a status for the rejected sample at {stamp}"
        );
    };
    seq += 1;
    let mut m = angles(seq, 0.0, 0.0);
    m.boom_inclination = f64::NAN;
    rejected(m, &lcm);
    seq += 1;
    let mut m = angles(seq, 0.0, 0.0);
    m.utime -= 10_000_000; // 10 s old
    rejected(m, &lcm);
    seq += 1;
    let mut m = angles(seq, 0.0, 0.0);
    m.utime += 10_000_000; // 10 s in the future
    rejected(m, &lcm);
    seq += 1;
    let mut m = angles(seq, 0.0, 0.0);
    m.bucket_status = Inclination::STATUS_FAILED;
    let v = ask(m, &lcm);
    assert!(
        v.state == CollisionStatus::FAULT && v.fault_reason == "bucket inclinometer status FAILED",
        "{v:?}"
    );
    seq += 1;
    let v = ask(angles(seq, 1.4, 0.0), &lcm);
    assert!(
        v.state == CollisionStatus::FAULT && v.fault_reason.contains("boom"),
        "{v:?}"
    );
    // Still alive and judging. (The lag compensation's rate estimate spans 0.1 s of samples:
    // the 1.4 rad jump just before makes the next samples' compensated readings impossible,
    // FAULT, for that long. After it, the reading is the sample's own.)
    pump(&lcm, Duration::from_millis(150));
    seq += 1;
    let v = ask(angles(seq, 0.0, 0.0), &lcm);
    assert_eq!(v.state, CollisionStatus::CLEAR, "{v:?}");
    let (st, err) = det.interrupt();
    assert!(st.success(), "{err}");
}

#[test]
fn offline_log_mode_prints_one_json_line_per_sample() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.lcmlog");
    let mut w = lcm_log::LogWriter::create(&path, false).unwrap();
    let t0 = 1_700_000_000_000_000i64;
    let mut pose = truck_pose(0, 0.05, false);
    pose.utime = t0;
    w.write(t0, "TRUCK_POSE", &pose.encode().unwrap()).unwrap();
    let n = 500;
    for k in 0..n {
        let t = t0 + 20_000 * (k + 1);
        let mut m = angles(k, 0.0, 0.0);
        m.utime = t;
        if k == n - 1 {
            m.utime = t - 1_000_000; // stale by the log's clock: rejected
        }
        w.write(t, "LHD_ANGLES", &m.encode().unwrap()).unwrap();
    }
    w.write(t0, "LHD_ANGLES", b"garbage").unwrap();
    w.flush().unwrap();
    drop(w);
    let out = Command::new(lhd_system_tests::bin("truck-detector"))
        .arg("--config")
        .arg(config_dir().join("truck-detector.toml"))
        .args(["--set", "timing.truck_pose_period=100.0", "--log"])
        .arg(&path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    let lines: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    // The watchdog at the first sample's time, 20 ms after the truck pose (the log's clock), had
    // no sample yet: FAULT. Then one line per admitted sample; the stale one is rejected and
    // counted, the garbage too.
    assert_eq!(lines.len(), n as usize, "{:?}", lines.last());
    assert_eq!(lines[0]["state"], "FAULT");
    assert_eq!(lines[0]["fault_reason"], "no inclination samples");
    for l in &lines[1..] {
        assert_eq!(l["state"], "COLLISION", "{l}");
        assert_eq!(l["part"], "right_wall");
        assert!(l["clearance"].as_f64().unwrap() < 0.0);
    }
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains(&format!("angles {} accepted, 2 rejected (0 future, 1 too old, 0 duplicate, 0 out of order, 0 invalid, 1 undecodable)", n - 1)),
        "{err}"
    );
}

#[test]
fn help_and_bad_configuration() {
    let out = Command::new(lhd_system_tests::bin("truck-detector"))
        .arg("--help")
        .output()
        .unwrap();
    assert!(out.status.success());
    let help = String::from_utf8_lossy(&out.stdout);
    for opt in [
        "--config",
        "--set",
        "--lcm-url",
        "--log",
        "--machine",
        "machine.truck.model",
    ] {
        assert!(help.contains(opt), "--help lacks {opt}");
    }
    let out = Command::new(lhd_system_tests::bin("truck-detector"))
        .arg("--config")
        .arg(config_dir().join("truck-detector.toml"))
        .args([
            "--set",
            "truck.colision_threshold=0.2",
            "--log",
            "/nonexistent",
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("colision_threshold"));
    let out = Command::new(lhd_system_tests::bin("truck-detector"))
        .arg("--config")
        .arg(config_dir().join("truck-detector.toml"))
        .args([
            "--set",
            "machine.truck.bed.wall_thickness=-1",
            "--log",
            "/nonexistent",
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("wall_thickness"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
