//! The logger's loss soak (issue 7): `lhd-logger` records 1.4 MB point clouds at 10 Hz, 50 Hz
//! inclinometer samples and the two detectors' statuses at 10 Hz for 10 minutes over real
//! multicast on loopback; then every message must be on file (sequence numbers complete per
//! channel) and the logger must report no gap.
//!
//! ```text
//! cargo bench -p lhd-logger --bench soak                    # 600 s
//! cargo bench -p lhd-logger --bench soak -- --seconds 60    # shorter
//! ```
//! (`--profile dev` works too.) The system tests run a 10 s version of this on every CI run.

use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use lcm_codec::Message;
use lhd_msgs::{CollisionStatus, Inclination, PointCloud};

fn free_port() -> u16 {
    lcm::udpm::free_port()
}

fn main() {
    let mut seconds = 600u64;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--seconds" => {
                seconds = args
                    .next()
                    .and_then(|v| v.parse().ok())
                    .expect("--seconds N")
            }
            "--bench" => {} // passed by `cargo bench`
            other => panic!("unknown argument {other}"),
        }
    }
    let url = format!(
        "udpm://239.255.76.67:{}?ttl=0&recv_buf_size={}",
        free_port(),
        lcm::udpm::LARGE_RECV_BUF
    );
    let dir = std::env::temp_dir().join(format!("lhd-soak-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let file = dir.join("soak.lcmlog");
    let logger_bin = PathBuf::from(env!("CARGO_BIN_EXE_lhd-logger"));
    let logger = Command::new(&logger_bin)
        .args(["--lcm-url", &url, "--json-summary"])
        .args([
            "--channels",
            "LIDAR_POINTS|LHD_ANGLES|TUNNEL_COLLISION|TRUCK_COLLISION",
        ])
        .args(["--set", "logger.rotate_size_mib=0"])
        .args(["--set", "logger.max_total_gib=0"])
        .arg(&file)
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("start lhd-logger");
    std::thread::sleep(Duration::from_secs(2)); // subscribed well before the first message

    let n = 115_200; // 480 x 240 rays
    let cloud = PointCloud {
        frame: "lidar".into(),
        num_points: n as i32,
        x: (0..n).map(|i| (i % 480) as f32 * 0.01).collect(),
        y: (0..n).map(|i| (i / 480) as f32 * 0.01).collect(),
        z: vec![-0.25; n],
        ..PointCloud::default()
    }
    .encode()
    .expect("encode cloud");
    let status = |detector: &str| {
        CollisionStatus {
            detector: detector.into(),
            frame: "lidar".into(),
            part: "tunnel".into(),
            ..CollisionStatus::default()
        }
        .encode()
        .expect("encode status")
    };
    let (tunnel, truck) = (status("tunnel"), status("truck"));
    let angles = Inclination::default().encode().expect("encode angles");

    let lcm = lcm::Lcm::new(Some(&url)).expect("publisher");
    let mut counts = [0i64; 4];
    let start = Instant::now();
    let ticks = seconds * 50;
    let mut late = 0u64;
    for tick in 0..ticks {
        let due = start + Duration::from_millis(20 * tick);
        match due.checked_duration_since(Instant::now()) {
            Some(d) => std::thread::sleep(d),
            None => late += 1,
        }
        let mut send = |i: usize, ch: &str, base: &[u8], off: usize| {
            let mut m = base.to_vec();
            m[off..off + 8].copy_from_slice(&counts[i].to_be_bytes());
            lcm.publish(ch, &m).expect("publish");
            counts[i] += 1;
        };
        send(1, "LHD_ANGLES", &angles, 16);
        if tick % 5 == 0 {
            send(0, "LIDAR_POINTS", &cloud, 16);
            send(2, "TUNNEL_COLLISION", &tunnel, 24);
            send(3, "TRUCK_COLLISION", &truck, 24);
        }
        if tick % 500 == 0 {
            eprintln!("soak: {} s / {seconds} s", tick / 50);
        }
    }
    let elapsed = start.elapsed();
    std::thread::sleep(Duration::from_secs(1));
    nix::sys::signal::kill(
        nix::unistd::Pid::from_raw(logger.id() as i32),
        nix::sys::signal::Signal::SIGINT,
    )
    .expect("SIGINT to the logger");
    let out = logger.wait_with_output().expect("logger output");
    let summary = String::from_utf8_lossy(&out.stdout).into_owned();

    // Every message on file, in order, per channel.
    let mut r = lcm_log::LogReader::open(&file).expect("open log");
    let mut seen: std::collections::BTreeMap<String, Vec<i64>> = Default::default();
    for e in r.by_ref() {
        let e = e.expect("read");
        let off = if e.channel.ends_with("_COLLISION") {
            24
        } else {
            16
        };
        let seq = i64::from_be_bytes(e.data[off..off + 8].try_into().expect("8 bytes"));
        seen.entry(e.channel).or_default().push(seq);
    }
    let file_len = std::fs::metadata(&file).map(|m| m.len()).unwrap_or(0);
    let names = [
        "LIDAR_POINTS",
        "LHD_ANGLES",
        "TUNNEL_COLLISION",
        "TRUCK_COLLISION",
    ];
    let mut ok = out.status.success() && r.skipped().is_empty();
    println!(
        "soak: {seconds} s ({:.1} s wall), file {} MB, {:.1} MB/s, {late} late publisher ticks",
        elapsed.as_secs_f64(),
        file_len / 1_000_000,
        file_len as f64 / 1e6 / elapsed.as_secs_f64()
    );
    for (i, name) in names.iter().enumerate() {
        let got = seen.get(*name).cloned().unwrap_or_default();
        let complete = got == (0..counts[i]).collect::<Vec<_>>();
        ok &= complete;
        println!(
            "soak: {name}: sent {}, on file {}, {}",
            counts[i],
            got.len(),
            if complete {
                "complete and in order"
            } else {
                "MISSING OR OUT OF ORDER"
            }
        );
    }
    println!("soak: logger summary {}", summary.trim());
    let _ = std::fs::remove_dir_all(&dir);
    if ok {
        println!("soak: PASS, every message on file");
    } else {
        println!("soak: FAIL");
        std::process::exit(1);
    }
}
