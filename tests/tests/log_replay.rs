//! `lhd-replay` as a program: timing at speed 1 and 4, as fast as possible, offsets, channel
//! selection and renaming, looping, damaged logs (every intact event played, the damage
//! reported, `repair`), `info` and `export`.

mod log_util;

use std::path::Path;
use std::process::{Command, Output};
use std::time::Duration;

use lcm_codec::Message;
use lhd_msgs::{CollisionStatus, Inclination, PointCloud};
use log_util::*;

const T0: i64 = 1_765_000_000_000_000;

fn replay(args: &[&str]) -> Output {
    Proc::spawn(
        Command::new(lhd_system_tests::bin("lhd-replay")).args(args),
        "lhd-replay",
    )
    .wait(Duration::from_secs(60))
}

fn play(url: &str, log: &Path, extra: &[&str]) -> Output {
    let mut args = vec!["play", "--lcm-url", url];
    args.extend_from_slice(extra);
    args.push(log.to_str().unwrap());
    let out = replay(&args);
    assert_success(&out, "lhd-replay play");
    out
}

/// Events at the given millisecond offsets on channel `RPL_A`, payload = index.
fn log_at(path: &Path, offsets_ms: &[i64]) -> Vec<(i64, String, Vec<u8>)> {
    let events: Vec<(i64, String, Vec<u8>)> = offsets_ms
        .iter()
        .enumerate()
        .map(|(i, ms)| (T0 + ms * 1000, "RPL_A".to_owned(), payload(i as u32, 50)))
        .collect();
    write_log(path, &events);
    events
}

/// Plays a log with known gaps and returns how far each message's arrival (relative to the
/// first) is from the log's spacing divided by `speed`, in ms.
fn timing_errors(speed: f64, offsets: &[i64]) -> Vec<f64> {
    let url = lcm::udpm::test_url();
    let dir = tempdir();
    let log = file_in(&dir, "gaps.lcmlog");
    log_at(&log, offsets);
    let got = Collector::start(&url, "RPL_A");
    play(&url, &log, &["--speed", &speed.to_string()]);
    got.wait_for(offsets.len(), Duration::from_secs(5));
    let got = got.finish();
    assert_eq!(got.len(), offsets.len(), "every message arrives");
    got.iter()
        .zip(offsets)
        .map(|(g, &off)| {
            let seen = g.at.duration_since(got[0].at).as_secs_f64() * 1e3;
            seen - off as f64 / speed
        })
        .collect()
}

fn timing_at(speed: f64) {
    let offsets = [0, 100, 150, 400, 410, 420, 900];
    // 15 ms per message, for a loaded 2-core CI machine. A scheduling hiccup there (another
    // process holding both cores) can delay one wake-up by more, so a run may be repeated, up
    // to 3 runs; a player with wrong timing fails all of them.
    let tolerance_ms = 15.0;
    let mut runs = Vec::new();
    for _ in 0..3 {
        let errors = timing_errors(speed, &offsets);
        if errors.iter().all(|e| e.abs() <= tolerance_ms) {
            return;
        }
        runs.push(errors);
    }
    panic!(
        "speed {speed}: arrival errors (ms) per message {offsets:?} beyond {tolerance_ms} ms in every run: {runs:.1?}"
    );
}

#[test]
fn replays_with_the_original_spacing_at_speed_1() {
    timing_at(1.0);
}

#[test]
fn replays_with_the_spacing_scaled_at_speed_4() {
    timing_at(4.0);
}

#[test]
fn fast_mode_ignores_the_timing_and_sends_everything() {
    let url = lcm::udpm::test_url();
    let dir = tempdir();
    let log = file_in(&dir, "slow.lcmlog");
    // 20 events over 19 s of log time.
    let offsets: Vec<i64> = (0..20).map(|i| i * 1000).collect();
    let events = log_at(&log, &offsets);
    let got = Collector::start(&url, "RPL_A");
    let t = std::time::Instant::now();
    play(&url, &log, &["--fast"]);
    assert!(t.elapsed() < Duration::from_secs(5), "{:?}", t.elapsed());
    got.wait_for(events.len(), Duration::from_secs(5));
    let data: Vec<Vec<u8>> = got.finish().into_iter().map(|g| g.data).collect();
    assert_eq!(data, events.iter().map(|e| e.2.clone()).collect::<Vec<_>>());
}

#[test]
fn start_end_offsets_channel_regex_and_renaming() {
    let url = lcm::udpm::test_url();
    let dir = tempdir();
    let log = file_in(&dir, "mixed.lcmlog");
    // 0..=9 s, one event per 100 ms alternating channels RPL_A, RPL_B, OTHER.
    let chans = ["RPL_A", "RPL_B", "OTHER"];
    let events: Vec<(i64, String, Vec<u8>)> = (0..100)
        .map(|i| {
            (
                T0 + i * 100_000,
                chans[i as usize % 3].to_owned(),
                payload(i as u32, 20),
            )
        })
        .collect();
    write_log(&log, &events);
    let got = Collector::start(&url, ".*");
    play(
        &url,
        &log,
        &[
            "--fast",
            "--start",
            "2.0",
            "--end",
            "5.0",
            "--channels",
            "RPL_.*",
            "--rename",
            "RPL_(.)=REPLAYED_$1",
        ],
    );
    got.wait_quiet(Duration::from_millis(300), Duration::from_secs(5));
    let got: Vec<(String, Vec<u8>)> = got
        .finish()
        .into_iter()
        .map(|g| (g.channel, g.data))
        .collect();
    let want: Vec<(String, Vec<u8>)> = events
        .iter()
        .filter(|(t, c, _)| {
            let rel = (t - T0) as f64 * 1e-6;
            (2.0..=5.0).contains(&rel) && c.starts_with("RPL_")
        })
        .map(|(_, c, d)| (c.replace("RPL_", "REPLAYED_"), d.clone()))
        .collect();
    assert_eq!(want.len(), 20, "the test's own arithmetic");
    assert_eq!(got, want);
}

#[test]
fn loop_starts_again_until_interrupted() {
    let url = lcm::udpm::test_url();
    let dir = tempdir();
    let log = file_in(&dir, "short.lcmlog");
    log_at(&log, &[0, 50, 100]); // a 0.1 s log
    let got = Collector::start(&url, "RPL_A");
    let p = Proc::spawn(
        Command::new(lhd_system_tests::bin("lhd-replay"))
            .args(["play", "--loop", "--lcm-url", &url])
            .arg(&log),
        "lhd-replay",
    );
    assert!(
        got.wait_for(12, Duration::from_secs(10)),
        "at least 4 passes"
    );
    let out = p.interrupt(Duration::from_secs(10));
    assert_success(&out, "lhd-replay play --loop");
    assert!(stderr(&out).contains("interrupted"), "{}", stderr(&out));
    let got = got.finish();
    // The passes repeat the log in order.
    for (i, g) in got.iter().enumerate() {
        assert_eq!(g.data, payload((i % 3) as u32, 50));
    }
}

/// A log of `n` events, then damaged: garbage spliced in after event 3, event 7's header
/// overwritten, and the file cut in the middle of the last event. Returns the intact events.
fn damaged_log(path: &Path, n: usize) -> Vec<(String, Vec<u8>)> {
    let events: Vec<(i64, String, Vec<u8>)> = (0..n)
        .map(|i| {
            (
                T0 + i as i64 * 1000,
                "RPL_A".to_owned(),
                payload(i as u32, 300),
            )
        })
        .collect();
    let clean = path.with_extension("clean");
    write_log(&clean, &events);
    let bytes = std::fs::read(&clean).unwrap();
    let len = |i: usize| 28 + events[i].1.len() + events[i].2.len();
    let start = |i: usize| (0..i).map(len).sum::<usize>();
    let mut out = Vec::new();
    out.extend_from_slice(&bytes[..start(4)]);
    out.extend_from_slice(&[0x5a; 777]); // garbage between events 3 and 4
    let mut rest = bytes[start(4)..bytes.len() - 100].to_vec(); // cut inside the last event
    let e7 = start(7) - start(4);
    rest[e7..e7 + 8].copy_from_slice(b"GARBAGE!"); // event 7's sync word and number
    out.extend_from_slice(&rest);
    std::fs::write(path, out).unwrap();
    events
        .into_iter()
        .enumerate()
        .filter(|(i, _)| *i != 7 && *i != n - 1)
        .map(|(_, (_, c, d))| (c, d))
        .collect()
}

#[test]
fn damaged_log_plays_every_intact_event_reports_the_damage_and_repairs() {
    let url = lcm::udpm::test_url();
    let dir = tempdir();
    let log = file_in(&dir, "damaged.lcmlog");
    let intact = damaged_log(&log, 12);
    assert_eq!(intact.len(), 10);

    let got = Collector::start(&url, "RPL_A");
    let out = play(&url, &log, &["--fast"]);
    got.wait_for(intact.len(), Duration::from_secs(5));
    got.wait_quiet(Duration::from_millis(200), Duration::from_secs(2));
    let got: Vec<(String, Vec<u8>)> = got
        .finish()
        .into_iter()
        .map(|g| (g.channel, g.data))
        .collect();
    assert_eq!(got, intact);
    let err = stderr(&out);
    assert!(err.contains("skipped 777 bytes"), "{err}");
    assert!(err.contains("cut off"), "{err}");
    assert!(
        err.contains("10 events read, 1343 bytes skipped in 3 damaged regions"),
        "{err}"
    );

    // info reports the damage.
    let out = replay(&["info", "--json", log.to_str().unwrap()]);
    assert_success(&out, "info");
    let info: serde_json::Value = serde_json::from_str(&stdout(&out)).unwrap();
    assert_eq!(info["events"], 10);
    assert_eq!(info["skipped"].as_array().unwrap().len(), 3);

    // repair writes a clean copy that Debian's player plays in full.
    let fixed = file_in(&dir, "fixed.lcmlog");
    let out = replay(&["repair", log.to_str().unwrap(), fixed.to_str().unwrap()]);
    assert_success(&out, "repair");
    assert!(stdout(&out).contains("10 events kept"), "{}", stdout(&out));
    let (events, skipped) = read_log(&fixed);
    assert_eq!(skipped, 0);
    let copy: Vec<(String, Vec<u8>)> = events.into_iter().map(|e| (e.channel, e.data)).collect();
    assert_eq!(copy, intact);
    let got = Collector::start(&url, "RPL_A");
    let out = Proc::spawn(
        Command::new("lcm-logplayer")
            .arg(format!("--lcm-url={url}"))
            .arg(&fixed),
        "lcm-logplayer",
    )
    .wait(Duration::from_secs(30));
    assert_success(&out, "lcm-logplayer on the repaired log");
    got.wait_for(intact.len(), Duration::from_secs(5));
    assert_eq!(got.finish().len(), intact.len());
    // repair refuses to overwrite.
    let out = replay(&["repair", log.to_str().unwrap(), fixed.to_str().unwrap()]);
    assert!(!out.status.success());
    assert!(
        stderr(&out).contains("refusing to overwrite"),
        "{}",
        stderr(&out)
    );
}

fn cloud(seq: i64, n: usize) -> PointCloud {
    PointCloud {
        utime: T0 + seq * 100_000,
        seq,
        frame: "lidar".into(),
        num_points: n as i32,
        x: (0..n).map(|i| i as f32 * 0.5).collect(),
        y: (0..n).map(|i| -(i as f32)).collect(),
        z: vec![1.25; n],
        num_intensity: n as i32,
        intensity: (0..n).map(|i| i as f32 * 10.0).collect(),
        ..PointCloud::default()
    }
}

fn angles(seq: i64) -> Inclination {
    Inclination {
        utime: T0 + seq * 20_000,
        seq,
        boom_inclination: 0.25 + seq as f64 * 0.01,
        bucket_inclination: -0.5,
        chassis_pitch: 0.0,
        chassis_roll: f64::NAN,
        boom_status: Inclination::STATUS_OK,
        ..Inclination::default()
    }
}

/// A log of 3 clouds (10 Hz), 15 angle samples (50 Hz), one status and one unknown message.
fn typed_log(path: &Path) {
    let mut events = Vec::new();
    for s in 0..3 {
        events.push((
            T0 + s * 100_000,
            "LIDAR_POINTS".to_owned(),
            cloud(s, 4 + s as usize).encode().unwrap(),
        ));
        for k in 0..5 {
            let a = s * 5 + k;
            events.push((
                T0 + a * 20_000 + 1,
                "LHD_ANGLES".to_owned(),
                angles(a).encode().unwrap(),
            ));
        }
    }
    let status = CollisionStatus {
        utime: T0,
        seq: 1,
        detector: "tunnel".into(),
        state: CollisionStatus::WARNING,
        clearance: 0.3,
        closest_bucket: [1.0, 2.0, 3.0],
        frame: "lidar".into(),
        part: "left, wall".into(),
        ..CollisionStatus::default()
    };
    events.push((
        T0 + 250_000,
        "TUNNEL_COLLISION".into(),
        status.encode().unwrap(),
    ));
    events.push((T0 + 260_000, "SOMEONE_ELSE".into(), vec![1, 2, 3]));
    events.sort_by_key(|e| e.0);
    write_log(path, &events);
}

#[test]
fn info_names_channels_types_counts_and_rates() {
    let dir = tempdir();
    let log = file_in(&dir, "typed.lcmlog");
    typed_log(&log);
    let out = replay(&["info", "--json", log.to_str().unwrap()]);
    assert_success(&out, "info");
    let info: serde_json::Value = serde_json::from_str(&stdout(&out)).unwrap();
    assert_eq!(info["events"], 20);
    let ch = &info["channels"];
    assert_eq!(ch["LIDAR_POINTS"]["count"], 3);
    assert_eq!(ch["LIDAR_POINTS"]["types"][0], "lhd.point_cloud_t");
    assert_eq!(ch["LHD_ANGLES"]["count"], 15);
    assert_eq!(ch["LHD_ANGLES"]["types"][0], "lhd.inclination_t");
    assert_eq!(ch["TUNNEL_COLLISION"]["types"][0], "lhd.collision_status_t");
    assert_eq!(ch["SOMEONE_ELSE"]["types"][0], "unknown");
    let rate = ch["LHD_ANGLES"]["rate_hz"].as_f64().unwrap();
    assert!((rate - 50.0).abs() < 0.01, "{rate}");
    let rate = ch["LIDAR_POINTS"]["rate_hz"].as_f64().unwrap();
    assert!((rate - 10.0).abs() < 0.01, "{rate}");
    assert!((info["duration_s"].as_f64().unwrap() - 0.28).abs() < 1e-6);
    assert_eq!(ch["SOMEONE_ELSE"]["bytes"], 3);
    // The table form names the same.
    let out = replay(&["info", log.to_str().unwrap()]);
    assert_success(&out, "info");
    let text = stdout(&out);
    assert!(
        text.contains("lhd.point_cloud_t") && text.contains("20 events"),
        "{text}"
    );
}

#[test]
fn export_writes_ply_pcd_csv_and_json_lines() {
    let dir = tempdir();
    let log = file_in(&dir, "typed.lcmlog");
    typed_log(&log);
    let out_dir = dir.path().join("ply_csv");
    let out = replay(&[
        "export",
        log.to_str().unwrap(),
        "--out",
        out_dir.to_str().unwrap(),
    ]);
    assert_success(&out, "export");
    // Clouds: one PLY per message, with the points.
    let ply = std::fs::read_to_string(out_dir.join("LIDAR_POINTS_000002.ply")).unwrap();
    let (head, body) = ply.split_once("end_header\n").unwrap();
    assert!(head.starts_with("ply\nformat ascii 1.0\n"));
    assert!(head.contains("element vertex 6\n") && head.contains("property float intensity"));
    let rows: Vec<Vec<f32>> = body
        .lines()
        .map(|l| l.split(' ').map(|v| v.parse().unwrap()).collect())
        .collect();
    let c = cloud(2, 6);
    assert_eq!(rows.len(), 6);
    for (i, r) in rows.iter().enumerate() {
        assert_eq!(r, &vec![c.x[i], c.y[i], c.z[i], c.intensity[i]]);
    }
    let index = std::fs::read_to_string(out_dir.join("LIDAR_POINTS_clouds.csv")).unwrap();
    assert_eq!(index.lines().count(), 4);
    assert!(
        index
            .lines()
            .nth(3)
            .unwrap()
            .starts_with("LIDAR_POINTS_000002.ply,")
    );
    // Angles: CSV with a header and one row per message; NaN spelled out.
    let csv = std::fs::read_to_string(out_dir.join("LHD_ANGLES.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(
        header[..6],
        [
            "event_number",
            "log_timestamp_us",
            "utime",
            "seq",
            "boom_inclination",
            "bucket_inclination"
        ]
    );
    let rows: Vec<Vec<String>> = lines
        .map(|l| l.split(',').map(str::to_owned).collect())
        .collect();
    assert_eq!(rows.len(), 15);
    for (k, r) in rows.iter().enumerate() {
        let a = angles(k as i64);
        assert_eq!(r[3], k.to_string());
        assert_eq!(r[4].parse::<f64>().unwrap(), a.boom_inclination);
        assert_eq!(
            r[header.iter().position(|h| *h == "chassis_roll").unwrap()],
            "NaN"
        );
    }
    // Fixed arrays become columns; text with a comma is quoted.
    let st = std::fs::read_to_string(out_dir.join("TUNNEL_COLLISION.csv")).unwrap();
    assert!(
        st.lines()
            .next()
            .unwrap()
            .contains("closest_bucket_0,closest_bucket_1,closest_bucket_2")
    );
    assert!(
        st.contains(",1.0,2.0,3.0,") && st.contains("\"left, wall\""),
        "{st}"
    );
    // Unknown types are kept as hex.
    let other = std::fs::read_to_string(out_dir.join("SOMEONE_ELSE.csv")).unwrap();
    assert!(
        other.lines().nth(1).unwrap().ends_with(",3,010203"),
        "{other}"
    );

    // PCD and JSON lines.
    let out_dir = dir.path().join("pcd_jsonl");
    let out = replay(&[
        "export",
        log.to_str().unwrap(),
        "--out",
        out_dir.to_str().unwrap(),
        "--cloud-format",
        "pcd",
        "--format",
        "jsonl",
        "--channels",
        "LIDAR_POINTS|LHD_ANGLES",
    ]);
    assert_success(&out, "export pcd/jsonl");
    let pcd = std::fs::read_to_string(out_dir.join("LIDAR_POINTS_000000.pcd")).unwrap();
    assert!(pcd.contains("FIELDS x y z intensity\n") && pcd.contains("POINTS 4\nDATA ascii\n"));
    assert_eq!(pcd.split_once("DATA ascii\n").unwrap().1.lines().count(), 4);
    let jl = std::fs::read_to_string(out_dir.join("LHD_ANGLES.jsonl")).unwrap();
    let objs: Vec<serde_json::Value> = jl
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(objs.len(), 15);
    assert_eq!(objs[4]["seq"], 4);
    assert_eq!(
        objs[4]["boom_inclination"].as_f64().unwrap(),
        angles(4).boom_inclination
    );
    assert!(objs[4]["chassis_roll"].is_null(), "NaN is null in JSON");
    assert!(
        !out_dir.join("TUNNEL_COLLISION.jsonl").exists(),
        "channel filter"
    );
    // No overwriting without --overwrite.
    let out = replay(&[
        "export",
        log.to_str().unwrap(),
        "--out",
        out_dir.to_str().unwrap(),
        "--cloud-format",
        "pcd",
    ]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("--overwrite"), "{}", stderr(&out));
}

#[test]
fn space_pauses_and_resumes_on_a_terminal() {
    use std::io::Write;
    // script(1) runs the player on a pseudo-terminal and forwards our pipe to it as key presses.
    let url = lcm::udpm::test_url();
    let dir = tempdir();
    let log = file_in(&dir, "keys.lcmlog");
    log_at(&log, &[0, 1500, 2000]);
    let got = Collector::start(&url, "RPL_A");
    let cmd = format!(
        "{} play --lcm-url '{url}' '{}'",
        lhd_system_tests::bin("lhd-replay").display(),
        log.display()
    );
    let mut child = Command::new("script")
        .args(["-qfec", &cmd, "/dev/null"])
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("script(1) (package bsdutils)");
    assert!(got.wait_for(1, Duration::from_secs(10)), "first message");
    let mut keys = child.stdin.take().unwrap();
    std::thread::sleep(Duration::from_millis(200));
    keys.write_all(b" ").unwrap(); // pause at about log +0.2 s
    keys.flush().unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    assert_eq!(got.count(), 1, "paused: the message due at +1.5 s is held");
    keys.write_all(b" ").unwrap(); // resume
    keys.flush().unwrap();
    assert!(got.wait_for(3, Duration::from_secs(5)), "resumed");
    let st = child.wait().unwrap();
    assert!(st.success(), "{st:?}");
    let got = got.finish();
    let t = |i: usize| got[i].at.duration_since(got[0].at).as_secs_f64();
    // Held for the 1.5 s pause (due at +3.0 s instead of +1.5 s), then the spacing continues.
    assert!(t(1) > 2.5, "second message at +{:.2} s", t(1));
    assert!(
        (t(2) - t(1) - 0.5).abs() < 0.1,
        "{:.3} s apart",
        t(2) - t(1)
    );
}

/// The commands of `lhd-replay` that read a log, each with `LOG` standing for the log and `DIR`
/// for a fresh folder.
/// Every program and command that reads a log: (program, arguments).
const LOG_READERS: &[(&str, &[&str])] = &[
    ("lhd-replay", &["info", "LOG"]),
    ("lhd-replay", &["info", "--json", "LOG"]),
    ("lhd-replay", &["play", "--fast", "LOG"]),
    ("lhd-replay", &["export", "LOG", "--out", "DIR/export"]),
    ("lhd-replay", &["export", "LOG", "--mcap", "DIR/run.mcap"]),
    ("lhd-replay", &["repair", "LOG", "DIR/clean.lcmlog"]),
    ("tunnel-detector", &["--log", "LOG", "--json"]),
    ("truck-detector", &["--log", "LOG"]),
];

fn run_reader(reader: &(&str, &[&str]), url: &str, log: &Path, dir: &Path) -> Output {
    let (program, cmd) = *reader;
    let args: Vec<String> = cmd
        .iter()
        .map(|a| {
            a.replace("LOG", log.to_str().unwrap())
                .replace("DIR", dir.to_str().unwrap())
        })
        .collect();
    let mut c = Command::new(lhd_system_tests::bin(program));
    c.args(&args).env("LCM_DEFAULT_URL", url);
    Proc::spawn(&mut c, program).wait(Duration::from_secs(30))
}

/// Every command that reads a log reports the damage with the same lines, and a log without one
/// valid event (empty, random bytes, cut off inside its only event) is an error (exit status 1)
/// that says so; a missing log is a usage error (2).
#[test]
fn damaged_and_empty_logs_are_reported_the_same_way_by_every_command() {
    let url = lcm::udpm::test_url();
    let dir = tempdir();
    let damaged = file_in(&dir, "damaged.lcmlog");
    damaged_log(&damaged, 12);
    let want_lines = [
        format!(
            "{}: skipped 777 bytes at offset 1332: no sync word where an event should start",
            damaged.display()
        ),
        format!(
            "{}: 10 events read, 1343 bytes skipped in 3 damaged regions",
            damaged.display()
        ),
    ];
    let random = file_in(&dir, "random.lcmlog");
    let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
    let bytes: Vec<u8> = (0..50_000)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x as u8
        })
        .collect();
    std::fs::write(&random, bytes).unwrap();
    let empty = file_in(&dir, "empty.lcmlog");
    std::fs::write(&empty, b"").unwrap();
    let cut = file_in(&dir, "cut.lcmlog");
    write_log(&cut, &[(1, "RPL_A".to_owned(), vec![7u8; 1000])]);
    let len = std::fs::metadata(&cut).unwrap().len();
    let f = std::fs::OpenOptions::new().write(true).open(&cut).unwrap();
    f.set_len(len - 10).unwrap();

    for cmd in LOG_READERS {
        let work = tempfile::tempdir_in(dir.path()).unwrap();
        let out = run_reader(cmd, &url, &damaged, work.path());
        assert_success(&out, &format!("{cmd:?} on a damaged log"));
        let err = stderr(&out);
        for want in &want_lines {
            assert!(
                err.lines().any(|l| l == want),
                "{cmd:?}: no line {want:?} in\n{err}"
            );
        }
        for (log, why) in [
            (&random, "random bytes"),
            (&empty, "the file is empty"),
            (&cut, "cut off"),
        ] {
            let work = tempfile::tempdir_in(dir.path()).unwrap();
            let out = run_reader(cmd, &url, log, work.path());
            let err = stderr(&out);
            assert_eq!(out.status.code(), Some(1), "{cmd:?} on {why}: {err}");
            let want = format!("{}: error: {}: no valid event", cmd.0, log.display());
            assert!(err.contains(&want), "{cmd:?} on {why}: {err}");
            assert!(
                !work.path().join("clean.lcmlog").exists(),
                "{cmd:?}: no empty copy left behind"
            );
        }
        let work = tempfile::tempdir_in(dir.path()).unwrap();
        let missing = dir.path().join("missing.lcmlog");
        let out = run_reader(cmd, &url, &missing, work.path());
        assert_eq!(out.status.code(), Some(2), "{cmd:?}: {}", stderr(&out));
        let err = stderr(&out);
        assert_eq!(err.matches("missing.lcmlog").count(), 1, "said once: {err}");
    }
}
