//! Java interoperability: upstream `lcm-gen -j` classes of `lcmtypes/`, compiled with `javac`
//! into a jar, decode what our Rust code publishes over real UDP multicast.
//!
//! A small Java program subscribes to `JAVA_.*`, decodes each message with the class its
//! channel names, re-encodes it with the Java encoder and prints the bytes in hex. The Java
//! encoding of what Java decoded must be exactly our bytes (so Java read every field as we
//! wrote it).

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use lcm_codec::Message;

use crate::conformance::SplitMix;

const LCM_JAR: &str = "/usr/share/java/lcm.jar";

const JAVA_MAIN: &str = r#"
import lcm.lcm.*;
import java.io.*;
import java.util.*;

public class LhdJavaCheck implements LCMSubscriber {
    static final Map<String, String> seen = new TreeMap<>();
    static int expected;

    public static void main(String[] args) throws Exception {
        LCM lcm = new LCM(args[0]);
        expected = Integer.parseInt(args[1]);
        lcm.subscribe("JAVA_.*", new LhdJavaCheck());
        System.out.println("READY");
        System.out.flush();
        long end = System.currentTimeMillis() + 60000;
        synchronized (seen) {
            while (seen.size() < expected && System.currentTimeMillis() < end) seen.wait(200);
            for (Map.Entry<String, String> e : seen.entrySet())
                System.out.println(e.getKey() + " " + e.getValue());
            System.out.println("DONE " + seen.size());
        }
        System.out.flush();
        System.exit(0);
    }

    static LCMEncodable decode(String type, LCMDataInputStream ins) throws IOException {
        switch (type) {
            case "point_cloud_t": return new lhd.point_cloud_t(ins);
            case "inclination_t": return new lhd.inclination_t(ins);
            case "truck_pose_t": return new lhd.truck_pose_t(ins);
            case "lhd_pose_t": return new lhd.lhd_pose_t(ins);
            case "sim_truth_t": return new lhd.sim_truth_t(ins);
            case "collision_status_t": return new lhd.collision_status_t(ins);
            case "heartbeat_t": return new lhd.heartbeat_t(ins);
            default: throw new IOException("unknown type " + type);
        }
    }

    public void messageReceived(LCM lcm, String channel, LCMDataInputStream ins) {
        String result;
        try {
            String type = channel.split("_", 3)[2];
            LCMEncodable m = decode(type, ins);
            ByteArrayOutputStream bos = new ByteArrayOutputStream();
            m.encode(new DataOutputStream(bos));
            StringBuilder sb = new StringBuilder();
            for (byte b : bos.toByteArray()) sb.append(String.format("%02x", b));
            result = sb.toString();
        } catch (Exception e) {
            result = "ERROR:" + e.toString().replace(' ', '_');
        }
        synchronized (seen) {
            if (!seen.containsKey(channel)) seen.put(channel, result);
            seen.notifyAll();
        }
    }
}
"#;

fn run(cmd: &mut Command) {
    let out = cmd
        .output()
        .unwrap_or_else(|e| panic!("cannot run {cmd:?}: {e} (is it installed?)"));
    assert!(
        out.status.success(),
        "{cmd:?} failed: {}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Builds `dir/lhd_types.jar` from `lcmtypes/` with `lcm-gen -j` and `javac`, plus the check
/// program's class in `dir/main`.
fn build_jar(dir: &Path) -> (PathBuf, PathBuf) {
    let lcmtypes = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../lcmtypes");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&lcmtypes)
        .expect("lcmtypes")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|x| x == "lcm"))
        .collect();
    files.sort();
    let src = dir.join("src");
    run(Command::new("lcm-gen")
        .arg("-j")
        .arg("--jpath")
        .arg(&src)
        .args(&files));
    let sources: Vec<PathBuf> = std::fs::read_dir(src.join("lhd"))
        .expect("generated java")
        .map(|e| e.expect("entry").path())
        .collect();
    assert_eq!(sources.len(), files.len(), "one Java class per type");
    let classes = dir.join("classes");
    run(Command::new("javac")
        .args(["-nowarn", "-cp", LCM_JAR, "-d"])
        .arg(&classes)
        .args(&sources));
    let jar = dir.join("lhd_types.jar");
    run(Command::new("jar")
        .arg("cf")
        .arg(&jar)
        .arg("-C")
        .arg(&classes)
        .arg("."));
    let main_dir = dir.join("main");
    std::fs::create_dir_all(&main_dir).expect("mkdir");
    std::fs::write(main_dir.join("LhdJavaCheck.java"), JAVA_MAIN).expect("write java");
    let cp = format!("{LCM_JAR}:{}", jar.display());
    run(Command::new("javac")
        .args(["-nowarn", "-cp", &cp, "-d"])
        .arg(&main_dir)
        .arg(main_dir.join("LhdJavaCheck.java")));
    (jar, main_dir)
}

/// Kills the Java process if the test fails half-way.
struct KillOnDrop(Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

#[test]
fn java_decodes_what_rust_publishes_over_multicast() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let (jar, main_dir) = build_jar(tmp.path());

    // Three random messages of every type, plus a 5000-point cloud (fragmented on the wire).
    let mut rng = SplitMix(0x5eed);
    let mut messages: BTreeMap<String, Vec<u8>> = BTreeMap::new();
    let mut add = |k: usize, name: &str, bytes: Vec<u8>| {
        let short = name.trim_start_matches("lhd.");
        messages.insert(format!("JAVA_{k}_{short}"), bytes);
    };
    for k in 0..3 {
        let mut g = || rng.next_u64();
        add(
            k,
            crate::PointCloud::TYPE_NAME,
            crate::PointCloud::lcm_random(&mut g, 0)
                .encode()
                .expect("encode"),
        );
        add(
            k,
            crate::Inclination::TYPE_NAME,
            crate::Inclination::lcm_random(&mut g, 0)
                .encode()
                .expect("encode"),
        );
        add(
            k,
            crate::TruckPose::TYPE_NAME,
            crate::TruckPose::lcm_random(&mut g, 0)
                .encode()
                .expect("encode"),
        );
        add(
            k,
            crate::LhdPose::TYPE_NAME,
            crate::LhdPose::lcm_random(&mut g, 0)
                .encode()
                .expect("encode"),
        );
        add(
            k,
            crate::SimTruth::TYPE_NAME,
            crate::SimTruth::lcm_random(&mut g, 0)
                .encode()
                .expect("encode"),
        );
        add(
            k,
            crate::CollisionStatus::TYPE_NAME,
            crate::CollisionStatus::lcm_random(&mut g, 0)
                .encode()
                .expect("encode"),
        );
        add(
            k,
            crate::Heartbeat::TYPE_NAME,
            crate::Heartbeat::lcm_random(&mut g, 0)
                .encode()
                .expect("encode"),
        );
    }
    let n = 5000;
    let big = crate::PointCloud {
        utime: 1_700_000_000_000_000,
        seq: 42,
        frame: "lidar".into(),
        num_points: n,
        x: (0..n).map(|i| i as f32 * 0.01).collect(),
        y: (0..n).map(|i| -(i as f32) * 0.02).collect(),
        z: (0..n).map(|i| (i % 7) as f32).collect(),
        num_intensity: n,
        intensity: (0..n).map(|i| (i % 255) as f32).collect(),
        ..crate::PointCloud::default()
    };
    add(
        9,
        crate::PointCloud::TYPE_NAME,
        big.encode().expect("encode"),
    );

    let url = lcm::udpm::test_url();
    let cp = format!("{LCM_JAR}:{}:{}", jar.display(), main_dir.display());
    let child = Command::new("java")
        .args([
            "-Djava.net.preferIPv4Stack=true",
            "-cp",
            &cp,
            "LhdJavaCheck",
            &url,
            &messages.len().to_string(),
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("start java");
    let mut child = KillOnDrop(child);
    let stdout = child.0.stdout.take().expect("stdout");
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines() {
            let Ok(line) = line else { break };
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    let first = rx
        .recv_timeout(Duration::from_secs(60))
        .expect("Java program starts");
    assert_eq!(first, "READY");

    let lcm = lcm::Lcm::new(Some(&url)).expect("lcm");
    let deadline = Instant::now() + Duration::from_secs(60);
    let mut lines = Vec::new();
    'outer: while Instant::now() < deadline {
        for (channel, bytes) in &messages {
            lcm.publish(channel, bytes).expect("publish");
        }
        while let Ok(line) = rx.recv_timeout(Duration::from_millis(200)) {
            let done = line.starts_with("DONE");
            lines.push(line);
            if done {
                break 'outer;
            }
        }
    }
    assert_eq!(
        lines.last().map(String::as_str),
        Some(format!("DONE {}", messages.len()).as_str()),
        "{lines:?}"
    );
    let received: BTreeMap<&str, &str> = lines[..lines.len() - 1]
        .iter()
        .map(|l| l.split_once(' ').expect("channel hex"))
        .collect();
    assert_eq!(received.len(), messages.len());
    for (channel, bytes) in &messages {
        let theirs = received
            .get(channel.as_str())
            .unwrap_or_else(|| panic!("Java did not report {channel}"));
        assert_eq!(
            *theirs,
            hex(bytes),
            "{channel}: Java's re-encoding differs from our bytes"
        );
    }
}
