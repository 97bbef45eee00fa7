//! `ouster-publisher` as a program, on the three real captures of `tests/data/ouster/`:
//! `--pcap --out` writes one whole frame per capture that `tunnel-detector --log` judges;
//! `--pcap` replays on LCM; live, packets sent to its UDP port on loopback come out as a cloud,
//! with the heartbeat's counters; bad metadata is a clear error.

use std::cell::RefCell;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::rc::Rc;
use std::time::{Duration, Instant};

use lcm_codec::Message;
use lhd_msgs::{Heartbeat, PointCloud};

/// (capture, valid returns of its one frame).
const CAPTURES: [(&str, usize); 3] = [
    ("OS-0-32-U1_v2.2.0_1024x10", 21631),
    ("OS-1-32-G_v2.1.1_1024x10", 27310),
    ("OS-2-32-U0_v2.0.0_1024x10", 28541),
];

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn data(name: &str, ext: &str) -> String {
    root()
        .join("tests/data/ouster")
        .join(format!("{name}.{ext}"))
        .to_string_lossy()
        .into_owned()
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
    finish(spawn(name, args), name, Duration::from_secs(60))
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The capture's UDP payloads to port 7502 and their capture times (µs), read here with a
/// few lines of pcap and Ethernet/IPv4/UDP offsets (the captures hold no IP fragments).
fn lidar_payloads(name: &str) -> Vec<(Vec<u8>, i64)> {
    let b = std::fs::read(data(name, "pcap")).unwrap();
    assert_eq!(
        &b[..4],
        &[0xd4, 0xc3, 0xb2, 0xa1],
        "little-endian microsecond pcap"
    );
    let u32_at = |o: usize| u32::from_le_bytes(b[o..o + 4].try_into().unwrap());
    let mut out = Vec::new();
    let mut off = 24;
    while off + 16 <= b.len() {
        let (sec, usec, len) = (u32_at(off), u32_at(off + 4), u32_at(off + 8) as usize);
        let pkt = &b[off + 16..off + 16 + len];
        off += 16 + len;
        let ip = &pkt[14..];
        let ihl = usize::from(ip[0] & 15) * 4;
        let port = u16::from_be_bytes([ip[ihl + 2], ip[ihl + 3]]);
        if port == 7502 {
            out.push((
                ip[ihl + 8..].to_vec(),
                i64::from(sec) * 1_000_000 + i64::from(usec),
            ));
        }
    }
    out
}

fn events(path: &Path) -> Vec<lcm_log::Event> {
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

#[test]
fn captures_become_logs_of_whole_frames_that_the_tunnel_detector_judges() {
    let dir = tempfile::tempdir().unwrap();
    for (name, returns) in CAPTURES {
        let log = dir.path().join(format!("{name}.lcmlog"));
        let out = run(
            "ouster-publisher",
            &[
                "--metadata",
                &data(name, "json"),
                "--pcap",
                &data(name, "pcap"),
                "--out",
                log.to_str().unwrap(),
            ],
        );
        assert!(out.status.success(), "{name}: {}", stderr(&out));
        let ev = events(&log);
        assert_eq!(ev.len(), 1, "{name}: one whole frame");
        assert_eq!(ev[0].channel, "LIDAR_POINTS");
        let m = PointCloud::decode(&ev[0].data).unwrap();
        assert_eq!(m.num_points as usize, returns, "{name}");
        assert_eq!(m.intensity.len(), returns);
        assert_eq!(m.frame, "lidar");
        assert_eq!(m.seq, 0);
        // The sensors' clocks were not synchronised: stamped with the capture time of the
        // frame's first packet.
        assert_eq!(m.utime, lidar_payloads(name)[0].1, "{name}");
        assert_eq!(ev[0].timestamp_us, m.utime);
        assert!(stderr(&out).contains("stamped with the host's clock"));

        let judged = run(
            "tunnel-detector",
            &["--log", log.to_str().unwrap(), "--json"],
        );
        assert!(judged.status.success(), "{name}: {}", stderr(&judged));
        let lines: Vec<serde_json::Value> = String::from_utf8_lossy(&judged.stdout)
            .lines()
            .map(|l| serde_json::from_str(l).expect("JSON line"))
            .collect();
        assert_eq!(lines.len(), 1, "{name}: every frame judged");
        assert_eq!(lines[0]["counts"]["raw"], returns as u64);
        let state = lines[0]["state"].as_str().unwrap();
        assert!(
            ["CLEAR", "WARNING", "COLLISION", "FAULT"].contains(&state),
            "{state}"
        );
        // Without inclinometers the default (kinematic) mode cannot know: FAULT, said so.
        assert_eq!(state, "FAULT");
        assert!(
            stderr(&judged).contains("1 statuses (1 frames, 1 FAULT)"),
            "{}",
            stderr(&judged)
        );
    }
}

/// Collects the clouds on `channel` and the publisher's heartbeats.
struct Listener {
    _subs: Vec<lcm::Subscription>,
    lcm: lcm::Lcm,
    clouds: Rc<RefCell<Vec<PointCloud>>>,
    beats: Rc<RefCell<Vec<Heartbeat>>>,
}

fn listen(url: &str, channel: &str) -> Listener {
    let lcm = lcm::Lcm::new(Some(url)).unwrap();
    let clouds = Rc::new(RefCell::new(Vec::new()));
    let beats = Rc::new(RefCell::new(Vec::new()));
    let c = clouds.clone();
    let b = beats.clone();
    let subs = vec![
        lcm.subscribe_msg::<PointCloud, _>(channel, move |_, m, _| {
            c.borrow_mut().push(m.expect("decodes"))
        })
        .unwrap(),
        lcm.subscribe_msg::<Heartbeat, _>("HEARTBEAT_OUSTER_PUBLISHER", move |_, m, _| {
            b.borrow_mut().push(m.expect("decodes"))
        })
        .unwrap(),
    ];
    Listener {
        _subs: subs,
        lcm,
        clouds,
        beats,
    }
}

impl Listener {
    fn until(&self, limit: Duration, mut done: impl FnMut(&Self) -> bool) {
        let t0 = Instant::now();
        while t0.elapsed() < limit && !done(self) {
            self.lcm.handle_timeout(Duration::from_millis(20)).unwrap();
        }
    }
}

fn counter(h: &Heartbeat, name: &str) -> Option<i64> {
    h.counter_names
        .iter()
        .position(|n| n == name)
        .map(|i| h.counter_values[i])
}

#[test]
fn live_packets_on_loopback_become_a_cloud_and_counted_heartbeats() {
    let url = lcm::udpm::test_url();
    let (name, returns) = CAPTURES[1];
    let port = lcm::udpm::free_port();
    let rx = listen(&url, "OUSTER_TEST");
    let child = spawn(
        "ouster-publisher",
        &[
            "--metadata",
            &data(name, "json"),
            "--lcm-url",
            &url,
            "--set",
            "ouster.bind_address=127.0.0.1",
            "--set",
            &format!("ouster.udp_port={port}"),
            "--set",
            "output.channel=OUSTER_TEST",
            "--set",
            "output.sensor_id=lidar_front",
            "--set",
            "output.heartbeat_period_s=0.2",
            "--duration",
            "4",
        ],
    );
    // Wait for the first heartbeat (the socket is bound before it), then send.
    rx.until(Duration::from_secs(3), |l| !l.beats.borrow().is_empty());
    assert!(!rx.beats.borrow().is_empty(), "no heartbeat");
    assert_eq!(
        rx.beats.borrow()[0].state,
        Heartbeat::FAULT,
        "no packet yet: FAULT"
    );
    let tx = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let packets = lidar_payloads(name);
    // A garbage datagram and a truncated packet first: counted, harmless.
    tx.send_to(b"not an ouster packet", ("127.0.0.1", port))
        .unwrap();
    tx.send_to(&packets[0].0[..100], ("127.0.0.1", port))
        .unwrap();
    for (p, _) in &packets {
        tx.send_to(p, ("127.0.0.1", port)).unwrap();
        std::thread::sleep(Duration::from_micros(500));
    }
    rx.until(Duration::from_secs(3), |l| {
        !l.clouds.borrow().is_empty()
            && l.beats
                .borrow()
                .iter()
                .any(|h| counter(h, "frames") == Some(1))
    });
    let out = finish(child, "ouster-publisher", Duration::from_secs(20));
    assert!(out.status.success(), "{}", stderr(&out));
    let clouds = rx.clouds.borrow();
    assert_eq!(clouds.len(), 1, "{}", stderr(&out));
    assert_eq!(clouds[0].num_points as usize, returns);
    assert_eq!(clouds[0].frame, "lidar_front");
    // Live: stamped with the host's receive time.
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_micros() as i64;
    assert!((now - clouds[0].utime).abs() < 30_000_000);
    let beats = rx.beats.borrow();
    let last = beats
        .iter()
        .find(|h| counter(h, "frames") == Some(1))
        .expect("a heartbeat after the frame");
    assert_eq!(counter(last, "packets"), Some(66));
    assert_eq!(counter(last, "bad_packets"), Some(2));
    assert_eq!(counter(last, "dropped_columns"), Some(0));
    assert_eq!(counter(last, "points_last_frame"), Some(returns as i64));
}

#[test]
fn a_capture_replays_on_lcm_at_its_recorded_pace() {
    let url = lcm::udpm::test_url();
    let (name, returns) = CAPTURES[0];
    let rx = listen(&url, "LIDAR_POINTS");
    let child = spawn(
        "ouster-publisher",
        &[
            "--metadata",
            &data(name, "json"),
            "--pcap",
            &data(name, "pcap"),
            "--lcm-url",
            &url,
            "--speed",
            "0.5",
        ],
    );
    let t0 = Instant::now();
    rx.until(Duration::from_secs(10), |l| !l.clouds.borrow().is_empty());
    let out = finish(child, "ouster-publisher", Duration::from_secs(20));
    assert!(out.status.success(), "{}", stderr(&out));
    // The capture spans 98 ms of packets: at half speed, about 0.2 s.
    assert!(t0.elapsed() > Duration::from_millis(150));
    let clouds = rx.clouds.borrow();
    assert_eq!(clouds.len(), 1);
    assert_eq!(clouds[0].num_points as usize, returns);
}

#[test]
fn bad_metadata_and_mismatched_captures_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("x.lcmlog");
    // No metadata at all.
    let out = run(
        "ouster-publisher",
        &[
            "--pcap",
            &data(CAPTURES[0].0, "pcap"),
            "--out",
            log.to_str().unwrap(),
        ],
    );
    assert!(!out.status.success());
    assert!(stderr(&out).contains("--metadata"), "{}", stderr(&out));
    // A metadata file that is not one.
    let bad = dir.path().join("bad.json");
    std::fs::write(&bad, r#"{"lidar_mode": "1024x10"}"#).unwrap();
    let out = run(
        "ouster-publisher",
        &[
            "--metadata",
            bad.to_str().unwrap(),
            "--pcap",
            &data(CAPTURES[0].0, "pcap"),
            "--out",
            log.to_str().unwrap(),
        ],
    );
    assert!(!out.status.success());
    assert!(stderr(&out).contains("bad.json"), "{}", stderr(&out));
    // The OS-1's metadata (LEGACY, 6464-byte packets) for the OS-0's capture (8448 bytes):
    // every packet counted as bad, no frame, a non-zero exit that says why.
    let out = run(
        "ouster-publisher",
        &[
            "--metadata",
            &data(CAPTURES[1].0, "json"),
            "--pcap",
            &data(CAPTURES[0].0, "pcap"),
            "--out",
            log.to_str().unwrap(),
            "--overwrite",
        ],
    );
    assert!(!out.status.success());
    let e = stderr(&out);
    assert!(e.contains("64 bad packets (64 wrong size"), "{e}");
    assert!(e.contains("no whole frame"), "{e}");
}
