//! lcm-spy runs on Debian's `lcm.jar` (LCM Java 1.3.1), which never sets its socket's receive
//! buffer: it gets the kernel's `net.core.rmem_default`. With Debian's 212,992 bytes a Java
//! subscriber received 0 of 100 point clouds (1.4 MB at 10 Hz) and lcm-spy showed
//! `LIDAR_POINTS` at 0.00 Hz; `scripts/setup.sh` raises the default (as root).
//!
//! Here a small Java subscriber compiled against that `lcm.jar` counts the clouds of the real
//! `lidar-publisher` (full resolution, 10 Hz): it must get at least 95 % of them, each one once.
//! When the system setting is too small the test fails and says how to fix it.

use std::io::{BufRead, BufReader, Write};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

const LCM_JAR: &str = "/usr/share/java/lcm.jar";
/// What Java subscribers need (measured, 10 s of clouds: 0 of 100 with 212,992 bytes, 1 with
/// 2 MiB, 100 with 4 MiB), as `scripts/lcm-spy.sh` checks it.
const RMEM_NEEDED: u64 = 4_194_304;

const COUNTER: &str = r#"
import lcm.lcm.*;
import java.io.*;
import java.util.*;

public class CloudCounter implements LCMSubscriber {
    static final TreeSet<Long> seqs = new TreeSet<>();
    static int messages = 0;

    public static void main(String[] args) throws Exception {
        LCM lcm = new LCM(args[0]);
        lcm.subscribe("LIDAR_POINTS", new CloudCounter());
        System.out.println("READY");
        System.out.flush();
        new BufferedReader(new InputStreamReader(System.in)).readLine();
        synchronized (seqs) {
            System.out.println("COUNT " + messages + " DISTINCT " + seqs.size()
                + " FIRST " + (seqs.isEmpty() ? -1 : seqs.first())
                + " LAST " + (seqs.isEmpty() ? -1 : seqs.last()));
        }
        System.out.flush();
        System.exit(0);
    }

    public void messageReceived(LCM lcm, String channel, LCMDataInputStream ins) {
        try {
            ins.readLong();               // fingerprint
            ins.readLong();               // utime
            long seq = ins.readLong();
            synchronized (seqs) { messages++; seqs.add(seq); }
        } catch (IOException e) {
            System.out.println("BAD " + e);
        }
    }
}
"#;

fn rmem_default() -> u64 {
    std::fs::read_to_string("/proc/sys/net/core/rmem_default")
        .ok()
        .and_then(|t| t.trim().parse().ok())
        .unwrap_or(0)
}

#[test]
fn a_java_subscriber_on_debians_lcm_jar_gets_every_point_cloud() {
    let rmem = rmem_default();
    assert!(
        rmem >= RMEM_NEEDED,
        "net.core.rmem_default is {rmem} bytes: Java LCM (lcm-spy) gets that receive buffer and \
         loses the 1.4 MB point clouds. scripts/setup.sh raises it when run as root; here it could \
         not (not root?). As root: `sysctl -w net.core.rmem_default=8388608`"
    );
    let dir = tempfile::tempdir().expect("tempdir");
    std::fs::write(dir.path().join("CloudCounter.java"), COUNTER).expect("write");
    let out = Command::new("javac")
        .args(["-nowarn", "-cp", LCM_JAR, "-d"])
        .arg(dir.path())
        .arg(dir.path().join("CloudCounter.java"))
        .output()
        .expect("javac (apt-get install default-jdk-headless)");
    assert!(
        out.status.success(),
        "javac: {}",
        String::from_utf8_lossy(&out.stderr)
    );

    let url = lcm::udpm::test_url();
    // The Java side gets the URL without recv_buf_size (it ignores the option anyway).
    let plain = url.split('&').next().expect("url").to_owned();
    let mut java = Command::new("java")
        .arg("-Djava.net.preferIPv4Stack=true")
        .arg("-cp")
        .arg(format!("{LCM_JAR}:{}", dir.path().display()))
        .arg("CloudCounter")
        .arg(&plain)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("java");
    let stdout = java.stdout.take().expect("stdout");
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for l in BufReader::new(stdout).lines().map_while(Result::ok) {
            if tx.send(l).is_err() {
                break;
            }
        }
    });
    assert_eq!(
        rx.recv_timeout(Duration::from_secs(60)).as_deref(),
        Ok("READY"),
        "the Java subscriber did not start"
    );

    let publisher = Command::new(lhd_system_tests::bin("lidar-publisher"))
        .args(["--lcm-url", &url, "--duration", "6"])
        .output()
        .expect("lidar-publisher");
    let err = String::from_utf8_lossy(&publisher.stderr);
    assert!(publisher.status.success(), "lidar-publisher: {err}");
    let published: u64 = err
        .lines()
        .rev()
        .find_map(|l| {
            l.strip_prefix("lidar-publisher: ")?
                .split(" scans published")
                .next()?
                .parse()
                .ok()
        })
        .unwrap_or_else(|| panic!("no count in {err}"));
    // On a loaded machine the publisher itself may skip late scans (54 in 6 s at load 11):
    // what counts is the share of what it published.
    assert!(published >= 30, "{published} scans in 6 s: {err}");

    std::thread::sleep(Duration::from_millis(500));
    java.stdin
        .take()
        .expect("stdin")
        .write_all(b"stop\n")
        .expect("tell java to stop");
    let line = rx
        .recv_timeout(Duration::from_secs(20))
        .expect("the Java subscriber's count");
    let _ = java.wait();
    let words: Vec<&str> = line.split_whitespace().collect();
    let num = |key: &str| -> i64 {
        let i = words.iter().position(|w| *w == key).expect(key);
        words[i + 1].parse().expect("number")
    };
    let (count, distinct) = (num("COUNT") as u64, num("DISTINCT") as u64);
    eprintln!(
        "{published} clouds published, the Java subscriber got {count} ({distinct} distinct)"
    );
    assert_eq!(count, distinct, "a cloud delivered twice: {line}");
    assert!(
        count * 100 >= published * 95,
        "the Java subscriber got {count} of {published} clouds: {line}"
    );
}
