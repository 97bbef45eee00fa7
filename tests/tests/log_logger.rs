//! `lhd-logger` as a program: rotation by size and time, a valid file after SIGINT/SIGTERM,
//! refusing to overwrite, an unwritable folder, a full disk (file-size limit), sequence-gap
//! reports (summary and heartbeat), and a short loss soak (1.4 MB clouds at 10 Hz plus 50 Hz
//! angles: every message on file).

mod log_util;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use lcm::Lcm;
use lcm_codec::Message;
use lhd_msgs::{Inclination, PointCloud};
use log_util::*;

fn publish_all(url: &str, msgs: &[(String, Vec<u8>)], gap: Duration) {
    let lcm = Lcm::new(Some(url)).unwrap();
    for (c, d) in msgs {
        lcm.publish(c, d).unwrap();
        std::thread::sleep(gap);
    }
}

fn test_messages(n: u32, size: usize) -> Vec<(String, Vec<u8>)> {
    (0..n)
        .map(|i| ("LGT_DATA".to_owned(), payload(i, size)))
        .collect()
}

/// The events of several files, in order, as (channel, data); checks each file is clean and
/// numbered from 0.
fn read_files(files: &[PathBuf]) -> Vec<(String, Vec<u8>)> {
    let mut all = Vec::new();
    for f in files {
        let (events, skipped) = read_log(f);
        assert_eq!(skipped, 0, "{} is damaged", f.display());
        for (i, e) in events.iter().enumerate() {
            assert_eq!(e.event_number, i as i64, "{}", f.display());
        }
        all.extend(events.into_iter().map(|e| (e.channel, e.data)));
    }
    all
}

/// FILE, FILE.01, FILE.02, ... that exist.
fn rotated(file: &Path) -> Vec<PathBuf> {
    let mut v = vec![file.to_path_buf()];
    for i in 1.. {
        let p = PathBuf::from(format!("{}.{i:02}", file.display()));
        if !p.exists() {
            break;
        }
        v.push(p);
    }
    v
}

#[test]
fn rotates_by_size_without_losing_or_splitting_events() {
    let url = lcm::udpm::test_url();
    let dir = tempdir();
    let file = file_in(&dir, "size.lcmlog");
    let limit: u64 = 100 * 1024;
    let logger = start_lhd_logger(
        &url,
        &[
            "--channels",
            "LGT_.*",
            "--set",
            "logger.rotate_size_mib=0.09765625", // 100 KiB
            file.to_str().unwrap(),
        ],
    );
    let sent = test_messages(30, 20_000);
    publish_all(&url, &sent, Duration::from_millis(5));
    std::thread::sleep(Duration::from_millis(300));
    assert_success(&logger.interrupt(Duration::from_secs(10)), "lhd-logger");
    let files = rotated(&file);
    // 30 events of 20 036 bytes (header, channel, data) in files of at most 100 KiB:
    // 5 events per file -> 6 files.
    let per_file = limit / (28 + 8 + 20_000);
    assert_eq!(files.len() as u64, 30u64.div_ceil(per_file), "{files:?}");
    for f in &files {
        let len = std::fs::metadata(f).unwrap().len();
        assert!(len <= limit, "{} has {len} bytes", f.display());
    }
    assert_eq!(read_files(&files), sent);
}

#[test]
fn rotates_by_time() {
    let url = lcm::udpm::test_url();
    let dir = tempdir();
    let file = file_in(&dir, "time.lcmlog");
    let logger = start_lhd_logger(
        &url,
        &[
            "--channels",
            "LGT_.*",
            "--set",
            "logger.rotate_interval_s=0.5",
            "--set",
            "logger.rotate_size_mib=0",
            "--set",
            "logger.max_total_gib=0",
            file.to_str().unwrap(),
        ],
    );
    let sent = test_messages(40, 100); // 40 x 50 ms = 2 s (longer on a loaded machine)
    let t = Instant::now();
    publish_all(&url, &sent, Duration::from_millis(50));
    let span = t.elapsed().as_secs_f64();
    std::thread::sleep(Duration::from_millis(300));
    assert_success(&logger.interrupt(Duration::from_secs(10)), "lhd-logger");
    let files = rotated(&file);
    // A new file with the first message after each 0.5 s.
    let (lo, hi) = (
        (span / 0.5).floor() as usize,
        (span / 0.5).ceil() as usize + 1,
    );
    assert!(
        (lo..=hi).contains(&files.len()),
        "{span:.2} s of messages with 0.5 s files gave {} files",
        files.len()
    );
    assert_eq!(read_files(&files), sent);
}

/// The logger holds everything in memory (huge flush interval); the signal must write it out.
fn signal_leaves_a_valid_file(sig: &str) {
    let url = lcm::udpm::test_url();
    let dir = tempdir();
    let file = file_in(&dir, "sig.lcmlog");
    let hb = Collector::start(&url, "HEARTBEAT_LOGGER_.*");
    let logger = start_lhd_logger(
        &url,
        &[
            "--channels",
            "LGT_.*",
            "--set",
            "logger.flush_interval_s=1000",
            "--set",
            "logger.heartbeat_period_s=0.1",
            file.to_str().unwrap(),
        ],
    );
    let sent = test_messages(12, 3_000);
    publish_all(&url, &sent, Duration::from_millis(2));
    // Wait until the logger says it has them all.
    let start = Instant::now();
    while !heartbeats(&hb)
        .iter()
        .any(|h| h.received == sent.len() as i64)
    {
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "heartbeat never counted them"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    assert_eq!(
        std::fs::metadata(&file).unwrap().len(),
        0,
        "nothing written before the signal (all buffered)"
    );
    logger.signal(sig);
    let out = logger.wait(Duration::from_secs(10));
    assert_success(&out, "lhd-logger");
    assert!(
        stderr(&out).contains("12 received, 12 written"),
        "{}",
        stderr(&out)
    );
    assert_eq!(read_files(&[file]), sent);
}

#[test]
fn sigint_leaves_a_valid_file() {
    signal_leaves_a_valid_file("INT");
}

#[test]
fn sigterm_leaves_a_valid_file() {
    signal_leaves_a_valid_file("TERM");
}

#[test]
fn refuses_to_overwrite_unless_told() {
    let url = lcm::udpm::test_url();
    let dir = tempdir();
    let file = file_in(&dir, "exists.lcmlog");
    std::fs::write(&file, b"precious").unwrap();
    let out = Proc::spawn(
        &mut lhd_logger_cmd(&url, &["--duration", "0.2", file.to_str().unwrap()]),
        "lhd-logger",
    )
    .wait(Duration::from_secs(10));
    assert!(!out.status.success());
    assert!(
        stderr(&out).contains("refusing to overwrite"),
        "{}",
        stderr(&out)
    );
    assert_eq!(std::fs::read(&file).unwrap(), b"precious");

    let out = Proc::spawn(
        &mut lhd_logger_cmd(
            &url,
            &["--duration", "0.3", "--overwrite", file.to_str().unwrap()],
        ),
        "lhd-logger",
    )
    .wait(Duration::from_secs(10));
    assert_success(&out, "lhd-logger --overwrite");
    let (_, skipped) = read_log(&file);
    assert_eq!(skipped, 0, "a fresh valid log replaced the old bytes");
}

/// A folder this process cannot write: a read-only tmpfs when running as root (root ignores
/// permission bits), else a folder without write permission.
struct ReadOnlyDir {
    path: PathBuf,
    mounted: bool,
    _dir: tempfile::TempDir,
}

impl ReadOnlyDir {
    fn new() -> Self {
        let dir = tempdir();
        let path = dir.path().join("ro");
        std::fs::create_dir(&path).unwrap();
        let uid = std::fs::read_to_string("/proc/self/status")
            .unwrap()
            .lines()
            .find_map(|l| {
                l.strip_prefix("Uid:")
                    .map(|r| r.split_whitespace().next().unwrap_or("").to_owned())
            })
            .unwrap();
        let mounted = if uid == "0" {
            let st = Command::new("mount")
                .args(["-t", "tmpfs", "-o", "ro,size=64k", "tmpfs"])
                .arg(&path)
                .status()
                .unwrap();
            assert!(st.success(), "root but cannot mount a read-only tmpfs");
            true
        } else {
            use std::os::unix::fs::PermissionsExt;
            std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o555)).unwrap();
            false
        };
        Self {
            path,
            mounted,
            _dir: dir,
        }
    }
}

impl Drop for ReadOnlyDir {
    fn drop(&mut self) {
        if self.mounted {
            let _ = Command::new("umount").arg(&self.path).status();
        } else {
            use std::os::unix::fs::PermissionsExt;
            let _ = std::fs::set_permissions(&self.path, std::fs::Permissions::from_mode(0o755));
        }
    }
}

#[test]
fn unwritable_folder_is_a_clear_error() {
    let url = lcm::udpm::test_url();
    let ro = ReadOnlyDir::new();
    let file = ro.path.join("x.lcmlog");
    let out = Proc::spawn(
        &mut lhd_logger_cmd(&url, &["--duration", "0.2", file.to_str().unwrap()]),
        "lhd-logger",
    )
    .wait(Duration::from_secs(10));
    // Found at start, before anything is received: a usage error (exit status 2).
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    let err = stderr(&out);
    let folder = ro.path.display().to_string();
    assert!(
        err.contains("cannot write into the folder") && err.contains(&folder),
        "{err}"
    );
    assert!(
        err.contains("Read-only file system") || err.contains("Permission denied"),
        "{err}"
    );
    // Automatic names in that folder: the same.
    let out = Proc::spawn(
        &mut lhd_logger_cmd(
            &url,
            &[
                "--duration",
                "0.2",
                "--set",
                &format!("logger.output_dir={:?}", ro.path.display().to_string()),
            ],
        ),
        "lhd-logger",
    )
    .wait(Duration::from_secs(10));
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("cannot write into the folder"),
        "{}",
        stderr(&out)
    );
}

#[test]
fn full_disk_stops_with_a_clear_error_and_keeps_a_valid_file() {
    // A file-size limit (prlimit) makes writes fail past 300 000 bytes, as a full disk does.
    let url = lcm::udpm::test_url();
    let dir = tempdir();
    let file = file_in(&dir, "full.lcmlog");
    let limit = 300_000u64;
    let mut cmd = Command::new("prlimit");
    cmd.arg(format!("--fsize={limit}"))
        .arg("--")
        .arg(lhd_system_tests::bin("lhd-logger"))
        .args(["--lcm-url", &url, "--channels", "LGT_.*"])
        .args(["--set", "logger.flush_interval_s=0.05", "--json-summary"])
        .arg(&file);
    let logger = start_ready(&url, &mut cmd);
    let sent = test_messages(40, 25_000); // 1 MB: more than fits
    publish_all(&url, &sent, Duration::from_millis(10));
    let out = logger.wait(Duration::from_secs(20));
    assert!(!out.status.success(), "the logger must fail");
    let err = stderr(&out);
    assert!(
        err.contains("File too large") && err.contains("full.lcmlog"),
        "{err}"
    );
    assert!(
        err.contains("complete events"),
        "says what stays valid: {err}"
    );
    let len = std::fs::metadata(&file).unwrap().len();
    assert!(len > 0 && len <= limit, "{len} bytes");
    let got = read_files(&[file]);
    assert!(!got.is_empty());
    assert_eq!(
        got[..],
        sent[..got.len()],
        "a clean prefix of what was sent"
    );
}

fn inclination(seq: i64) -> Vec<u8> {
    Inclination {
        utime: seq * 20_000,
        seq,
        boom_inclination: 0.1,
        ..Inclination::default()
    }
    .encode()
    .unwrap()
}

#[test]
fn sequence_gaps_are_reported_per_channel_in_the_summary_and_heartbeat() {
    let url = lcm::udpm::test_url();
    let dir = tempdir();
    let file = file_in(&dir, "gaps.lcmlog");
    let hb = Collector::start(&url, "HEARTBEAT_LOGGER_.*");
    let logger = start_lhd_logger(
        &url,
        &[
            "--channels",
            "LHD_ANGLES|OTHER_ANGLES",
            "--json-summary",
            "--set",
            "logger.heartbeat_period_s=0.1",
            file.to_str().unwrap(),
        ],
    );
    // LHD_ANGLES: 0..=19 without 5, 6, 7 and 12; OTHER_ANGLES: complete.
    let mut msgs = Vec::new();
    for s in 0..=20 {
        if s < 20 && ![5, 6, 7, 12].contains(&s) {
            msgs.push(("LHD_ANGLES".to_owned(), inclination(s)));
        }
        msgs.push(("OTHER_ANGLES".to_owned(), inclination(s)));
    }
    publish_all(&url, &msgs, Duration::from_millis(2));
    let start = Instant::now();
    let seen = loop {
        let found = heartbeats(&hb)
            .into_iter()
            .find(|h| counter(h, "LHD_ANGLES.lost") == Some(4) && h.received == msgs.len() as i64);
        if let Some(h) = found {
            break h;
        }
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "no heartbeat with the gap count"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    assert_eq!(counter(&seen, "OTHER_ANGLES.lost"), Some(0));
    assert_eq!(seen.dropped, 4);
    let out = logger.interrupt(Duration::from_secs(10));
    assert_success(&out, "lhd-logger");
    let summary: serde_json::Value = serde_json::from_str(stdout(&out).trim()).unwrap();
    assert_eq!(summary["channels"]["LHD_ANGLES"]["lost"], 4);
    assert_eq!(summary["channels"]["LHD_ANGLES"]["gaps"], 2);
    assert_eq!(summary["channels"]["OTHER_ANGLES"]["lost"], 0);
    assert_eq!(summary["written"], msgs.len());
    assert!(stderr(&out).contains("LHD_ANGLES: 16 received, 16 written, 4 lost in 2 gaps"));
    assert_eq!(read_files(&[file]), msgs);
}

/// The soak benchmark's short version: 10 s of 1.4 MB clouds at 10 Hz and 50 Hz angles.
#[test]
fn short_soak_every_cloud_and_angle_on_file() {
    const SECONDS: u32 = 10;
    let url = lcm::udpm::test_url();
    let dir = tempdir();
    let file = file_in(&dir, "soak.lcmlog");
    let logger = start_lhd_logger(
        &url,
        &[
            "--channels",
            "LIDAR_POINTS|LHD_ANGLES",
            "--json-summary",
            file.to_str().unwrap(),
        ],
    );
    let n = 115_200; // 480 x 240 rays
    let cloud = PointCloud {
        frame: "lidar".into(),
        num_points: n as i32,
        x: (0..n).map(|i| i as f32 * 0.001).collect(),
        y: vec![0.5; n],
        z: vec![-0.25; n],
        ..PointCloud::default()
    }
    .encode()
    .unwrap();
    assert!(cloud.len() > 1_380_000);
    let lcm = Lcm::new(Some(&url)).unwrap();
    let start = Instant::now();
    let (mut clouds, mut angles) = (0i64, 0i64);
    // 50 Hz ticks; a cloud every 5th.
    for tick in 0..(SECONDS * 50) {
        let due = start + Duration::from_millis(20 * tick as u64);
        if let Some(d) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(d);
        }
        lcm.publish("LHD_ANGLES", &inclination(angles)).unwrap();
        angles += 1;
        if tick % 5 == 0 {
            let mut c = cloud.clone();
            c[16..24].copy_from_slice(&clouds.to_be_bytes());
            lcm.publish("LIDAR_POINTS", &c).unwrap();
            clouds += 1;
        }
    }
    std::thread::sleep(Duration::from_millis(500));
    let out = logger.interrupt(Duration::from_secs(20));
    assert_success(&out, "lhd-logger");
    let summary: serde_json::Value = serde_json::from_str(stdout(&out).trim()).unwrap();
    assert_eq!(summary["lost"], 0, "{}", stderr(&out));
    let (events, skipped) = read_log(&file);
    assert_eq!(skipped, 0);
    let seqs = |ch: &str| -> Vec<i64> {
        events
            .iter()
            .filter(|e| e.channel == ch)
            .map(|e| i64::from_be_bytes(e.data[16..24].try_into().unwrap()))
            .collect()
    };
    assert_eq!(seqs("LIDAR_POINTS"), (0..clouds).collect::<Vec<_>>());
    assert_eq!(seqs("LHD_ANGLES"), (0..angles).collect::<Vec<_>>());
    assert!(
        events
            .iter()
            .filter(|e| e.channel == "LIDAR_POINTS")
            .all(|e| e.data.len() == cloud.len())
    );
}

/// The logger rotates by default and deletes the oldest files of its run to stay under
/// `max_total_gib`; what is left is the newest events, intact and in order.
#[test]
fn keeps_at_most_the_configured_total_deleting_the_oldest_files() {
    let url = lcm::udpm::test_url();
    let dir = tempdir();
    let file = file_in(&dir, "capped.lcmlog");
    let rotate: u64 = 100 * 1024;
    let cap: u64 = 300 * 1024;
    let logger = start_lhd_logger(
        &url,
        &[
            "--channels",
            "LGT_.*",
            "--json-summary",
            "--set",
            &format!(
                "logger.rotate_size_mib={}",
                rotate as f64 / (1 << 20) as f64
            ),
            "--set",
            &format!("logger.max_total_gib={}", cap as f64 / (1u64 << 30) as f64),
            file.to_str().unwrap(),
        ],
    );
    let sent = test_messages(30, 20_000);
    publish_all(&url, &sent, Duration::from_millis(5));
    std::thread::sleep(Duration::from_millis(300));
    let out = logger.interrupt(Duration::from_secs(10));
    assert_success(&out, "lhd-logger");
    let summary: serde_json::Value = serde_json::from_str(stdout(&out).trim()).unwrap();
    let names = |key: &str| -> Vec<PathBuf> {
        summary[key]
            .as_array()
            .unwrap_or_else(|| panic!("{key} in {summary}"))
            .iter()
            .map(|v| PathBuf::from(v.as_str().unwrap()))
            .collect()
    };
    let (files, deleted) = (names("files"), names("deleted"));
    // 6 files of 5 events (100 180 bytes each); room for 2 finished ones beside a full current
    // one: the first 3 are deleted.
    assert_eq!(files.len(), 6, "{summary}");
    assert_eq!(deleted, files[..3].to_vec(), "{summary}");
    for f in &deleted {
        assert!(!f.exists(), "{} still on disk", f.display());
    }
    let kept = &files[3..];
    let on_disk: u64 = kept
        .iter()
        .map(|f| std::fs::metadata(f).unwrap().len())
        .sum();
    assert!(on_disk <= cap, "{on_disk} bytes kept, cap {cap}");
    assert_eq!(read_files(kept), sent[15..].to_vec());
    assert!(
        stderr(&out).contains("(deleted: logger.max_total_gib)"),
        "{}",
        stderr(&out)
    );
}

/// A publisher of angles with sequence numbers from `first`, `n` messages at 50 Hz.
fn publish_angles(url: &str, first: i64, n: i64) {
    let lcm = Lcm::new(Some(url)).unwrap();
    for s in first..first + n {
        lcm.publish("LHD_ANGLES", &inclination(s)).unwrap();
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn summary_of(out: &std::process::Output) -> serde_json::Value {
    serde_json::from_str(stdout(out).trim())
        .unwrap_or_else(|e| panic!("{e}: {}\n{}", stdout(out), stderr(out)))
}

/// Two loggers on one bus: each has its own heartbeat channel, and neither takes the other's
/// heartbeats (or anything else) for losses.
#[test]
fn two_loggers_on_one_bus_report_no_loss_and_have_their_own_heartbeats() {
    let url = lcm::udpm::test_url();
    let dir = tempdir();
    let hb = Collector::start(&url, "HEARTBEAT_LOGGER.*");
    let args = |name: &str| {
        vec![
            "--json-summary".to_owned(),
            "--set".to_owned(),
            "logger.heartbeat_period_s=0.1".to_owned(),
            file_in(&dir, name).display().to_string(),
        ]
    };
    let a_args = args("a.lcmlog");
    let b_args = args("b.lcmlog");
    let a = start_lhd_logger(&url, &a_args.iter().map(String::as_str).collect::<Vec<_>>());
    let b = start_lhd_logger(&url, &b_args.iter().map(String::as_str).collect::<Vec<_>>());
    publish_angles(&url, 0, 100); // 2 s: about 20 heartbeats of each logger
    let (out_a, out_b) = (
        a.interrupt(Duration::from_secs(10)),
        b.interrupt(Duration::from_secs(10)),
    );
    let channels: std::collections::BTreeSet<String> =
        hb.finish().into_iter().map(|g| g.channel).collect();
    assert_eq!(
        channels.len(),
        2,
        "one heartbeat channel per logger: {channels:?}"
    );
    assert!(
        channels.iter().all(|c| c.starts_with("HEARTBEAT_LOGGER_")),
        "{channels:?}"
    );
    for out in [&out_a, &out_b] {
        assert_success(out, "lhd-logger");
        let s = summary_of(out);
        assert_eq!(s["lost"], 0, "{}", stderr(out));
        assert_eq!(s["channels"]["LHD_ANGLES"]["received"], 100, "{s}");
        assert!(!stderr(out).contains("WARN"), "{}", stderr(out));
    }
}

/// Recording a replay beside the live publisher: the replay's sequence is a second stream of the
/// channel, not hundreds of lost messages.
#[test]
fn a_replay_beside_the_live_system_is_not_counted_as_losses() {
    let url = lcm::udpm::test_url();
    let dir = tempdir();
    let old = file_in(&dir, "old.lcmlog");
    let events: Vec<(i64, String, Vec<u8>)> = (0..100)
        .map(|s| {
            (
                1_000_000 + s * 20_000,
                "LHD_ANGLES".to_owned(),
                inclination(s),
            )
        })
        .collect();
    write_log(&old, &events);
    let rec = file_in(&dir, "rec.lcmlog");
    let logger = start_lhd_logger(&url, &["--json-summary", rec.to_str().unwrap()]);
    let replay = Proc::spawn(
        Command::new(lhd_system_tests::bin("lhd-replay"))
            .args(["play", "--no-progress", "--lcm-url", &url])
            .arg(&old),
        "lhd-replay",
    );
    publish_angles(&url, 5000, 100);
    assert_success(&replay.wait(Duration::from_secs(20)), "lhd-replay");
    let out = logger.interrupt(Duration::from_secs(10));
    assert_success(&out, "lhd-logger");
    let s = summary_of(&out);
    let angles = &s["channels"]["LHD_ANGLES"];
    assert_eq!(angles["received"], 200, "{s}");
    assert_eq!(angles["lost"], 0, "{}", stderr(&out));
    assert_eq!(angles["streams"], 2, "{s}");
    assert_eq!(s["lost"], 0, "{}", stderr(&out));
}
