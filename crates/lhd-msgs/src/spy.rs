//! `scripts/lcm-spy.sh` checked the way a person would: under Xvfb, with our messages being
//! published, lcm-spy's channel table must show every channel with our type name and no
//! undecodable message.
//!
//! The script runs, builds the types jar and starts Java exactly as for a person, except that
//! its main class is a checker (`LCM_SPY_MAIN`) that starts `lcm.spy.Spy`, waits, and prints
//! the cells of Spy's channel table (what is on screen). A screenshot is taken too
//! (`import -window root`) and must be a real image of the display.

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader, Read};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use lcm_codec::Message;

use crate::channels;
use crate::conformance::SplitMix;

const CHECKER: &str = r#"
import javax.swing.*;
import java.lang.reflect.*;
import java.util.*;

public class SpyCheck {
    public static void main(String[] args) throws Exception {
        String url = null;
        for (String a : args) if (a.startsWith("--lcm-url=")) url = a.substring(10);
        int expected = Integer.parseInt(System.getenv("SPY_CHECK_CHANNELS"));
        lcm.spy.Spy spy = new lcm.spy.Spy(url);
        Field tf = lcm.spy.Spy.class.getDeclaredField("channelTable");
        tf.setAccessible(true);
        final JTable table = (JTable) tf.get(spy);
        long end = System.currentTimeMillis() + 60000;
        while (System.currentTimeMillis() < end) {
            final List<String> rows = new ArrayList<>();
            SwingUtilities.invokeAndWait(() -> {
                StringBuilder h = new StringBuilder("HEADER");
                for (int c = 0; c < table.getColumnCount(); c++) h.append('\t').append(table.getColumnName(c));
                rows.add(h.toString());
                for (int r = 0; r < table.getRowCount(); r++) {
                    StringBuilder sb = new StringBuilder("ROW");
                    for (int c = 0; c < table.getColumnCount(); c++) sb.append('\t').append(String.valueOf(table.getValueAt(r, c)).trim());
                    rows.add(sb.toString());
                }
            });
            boolean enough = rows.size() - 1 >= expected;
            for (String r : rows.subList(1, rows.size())) {
                String[] cells = r.split("\t");
                if (cells.length < 4 || Integer.parseInt(cells[3].trim()) < 5) enough = false;
            }
            if (enough) {
                System.out.println("SETTLED");
                System.out.flush();
                Thread.sleep(4000);  // the test takes its screenshot now (Spy repaints once a second)
                for (String r : rows) System.out.println(r);
                System.out.println("END");
                System.out.flush();
                System.exit(0);
            }
            Thread.sleep(250);
        }
        System.out.println("TIMEOUT");
        System.exit(1);
    }
}
"#;

struct KillOnDrop(Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Starts Xvfb on a free display (Xvfb picks it and reports it through `-displayfd`).
fn start_xvfb() -> (KillOnDrop, String) {
    let mut child = Command::new("Xvfb")
        .args([
            "-displayfd",
            "1",
            "-screen",
            "0",
            "1280x800x24",
            "-nolisten",
            "tcp",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("start Xvfb (apt-get install xvfb)");
    let mut out = child.stdout.take().expect("stdout");
    let guard = KillOnDrop(child);
    let mut number = String::new();
    let mut byte = [0u8; 1];
    while out.read(&mut byte).expect("read display number") == 1 && byte[0] != b'\n' {
        number.push(char::from(byte[0]));
    }
    assert!(
        !number.is_empty() && number.chars().all(|c| c.is_ascii_digit()),
        "Xvfb display {number:?}"
    );
    (guard, format!(":{number}"))
}

#[test]
fn lcm_spy_shows_our_types_and_nothing_undecodable() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let tmp = tempfile::tempdir().expect("tempdir");
    let checker_dir = tmp.path().join("checker");
    std::fs::create_dir_all(&checker_dir).expect("mkdir");
    std::fs::write(checker_dir.join("SpyCheck.java"), CHECKER).expect("write checker");
    let out = Command::new("javac")
        .args([
            "-nowarn",
            "-cp",
            "/usr/share/java/lcm.jar:/usr/share/java/jchart2d.jar",
            "-d",
        ])
        .arg(&checker_dir)
        .arg(checker_dir.join("SpyCheck.java"))
        .output()
        .expect("javac");
    assert!(
        out.status.success(),
        "javac: {}",
        String::from_utf8_lossy(&out.stderr)
    );

    // What we publish: every type on its default channel.
    let mut rng = SplitMix(99);
    let mut g = move || rng.next_u64();
    let mut messages: Vec<(String, &'static str, Vec<u8>)> = Vec::new();
    let mut add = |channel: &str, type_name: &'static str, bytes: Vec<u8>| {
        messages.push((channel.to_owned(), type_name, bytes))
    };
    add(
        channels::LIDAR_POINTS,
        crate::PointCloud::TYPE_NAME,
        crate::PointCloud::lcm_random(&mut g, 0)
            .encode()
            .expect("encode"),
    );
    add(
        channels::LHD_ANGLES,
        crate::Inclination::TYPE_NAME,
        crate::Inclination::lcm_random(&mut g, 0)
            .encode()
            .expect("encode"),
    );
    add(
        channels::TRUCK_POSE,
        crate::TruckPose::TYPE_NAME,
        crate::TruckPose::lcm_random(&mut g, 0)
            .encode()
            .expect("encode"),
    );
    add(
        channels::LHD_POSE,
        crate::LhdPose::TYPE_NAME,
        crate::LhdPose::lcm_random(&mut g, 0)
            .encode()
            .expect("encode"),
    );
    add(
        channels::SIM_TRUTH,
        crate::SimTruth::TYPE_NAME,
        crate::SimTruth::lcm_random(&mut g, 0)
            .encode()
            .expect("encode"),
    );
    add(
        channels::TUNNEL_COLLISION,
        crate::CollisionStatus::TYPE_NAME,
        crate::CollisionStatus::lcm_random(&mut g, 0)
            .encode()
            .expect("encode"),
    );
    add(
        channels::TRUCK_COLLISION,
        crate::CollisionStatus::TYPE_NAME,
        crate::CollisionStatus::lcm_random(&mut g, 0)
            .encode()
            .expect("encode"),
    );
    add(
        &channels::heartbeat("spy-test"),
        crate::Heartbeat::TYPE_NAME,
        crate::Heartbeat::lcm_random(&mut g, 0)
            .encode()
            .expect("encode"),
    );

    let (_xvfb, display) = start_xvfb();
    let url = lcm::udpm::test_url();
    let jar = tmp.path().join("build/lhd_types.jar");
    let spy = Command::new(root.join("scripts/lcm-spy.sh"))
        .arg("--lcm-url")
        .arg(&url)
        .env("DISPLAY", &display)
        .env("LHD_TYPES_JAR", &jar)
        .env("LCM_SPY_MAIN", "SpyCheck")
        .env("LCM_SPY_EXTRA_CP", &checker_dir)
        .env("SPY_CHECK_CHANNELS", messages.len().to_string())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start scripts/lcm-spy.sh");
    let mut spy = KillOnDrop(spy);
    let (tx, rx) = mpsc::channel();
    let stdout = spy.0.stdout.take().expect("stdout");
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines() {
            let Ok(line) = line else { break };
            if tx.send(line).is_err() {
                break;
            }
        }
    });

    let lcm = lcm::Lcm::new(Some(&url)).expect("lcm");
    let deadline = Instant::now() + Duration::from_secs(120);
    let mut lines = Vec::new();
    let mut screenshot = None;
    'outer: while Instant::now() < deadline {
        for (channel, _, bytes) in &messages {
            lcm.publish(channel, bytes).expect("publish");
        }
        while let Ok(line) = rx.recv_timeout(Duration::from_millis(100)) {
            if line == "SETTLED" {
                for _ in 0..25 {
                    for (channel, _, bytes) in &messages {
                        lcm.publish(channel, bytes).expect("publish");
                    }
                    std::thread::sleep(Duration::from_millis(100));
                }
                let png = tmp.path().join("spy.png");
                let shot = Command::new("import")
                    .args(["-window", "root"])
                    .arg(&png)
                    .env("DISPLAY", &display)
                    .status();
                screenshot = Some((shot.map(|s| s.success()).unwrap_or(false), png));
            }
            let end = line == "END" || line == "TIMEOUT";
            lines.push(line);
            if end {
                break 'outer;
            }
        }
    }
    let mut stderr = String::new();
    if let Some(mut e) = spy.0.stderr.take() {
        let _ = spy.0.wait();
        let _ = e.read_to_string(&mut stderr);
    }
    assert_eq!(
        lines.last().map(String::as_str),
        Some("END"),
        "lcm-spy checker: {lines:?}\n{stderr}"
    );
    assert!(jar.is_file(), "the script built the types jar");
    assert!(stderr.contains("built"), "{stderr}");

    let header: Vec<&str> = lines
        .iter()
        .find(|l| l.starts_with("HEADER"))
        .expect("header")
        .split('\t')
        .skip(1)
        .collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| h.trim() == name)
            .unwrap_or_else(|| panic!("column {name} in {header:?}"))
    };
    let (c_channel, c_type, c_num, c_undecodable) = (
        col("Channel"),
        col("Type"),
        col("Num Msgs"),
        col("Undecodable"),
    );
    let rows: BTreeMap<String, Vec<String>> = lines
        .iter()
        .filter(|l| l.starts_with("ROW"))
        .map(|l| {
            let cells: Vec<String> = l.split('\t').skip(1).map(str::to_owned).collect();
            (cells[c_channel].clone(), cells)
        })
        .collect();
    for (channel, type_name, _) in &messages {
        let row = rows
            .get(channel)
            .unwrap_or_else(|| panic!("lcm-spy has no row for {channel}: {rows:?}"));
        let short = type_name.trim_start_matches("lhd.");
        assert_eq!(row[c_type], short, "{channel}: type shown");
        assert!(
            row[c_num].parse::<u64>().expect("count") >= 5,
            "{channel}: {row:?}"
        );
        assert_eq!(row[c_undecodable], "0", "{channel}: undecodable messages");
    }
    assert_eq!(rows.len(), messages.len(), "{rows:?}");

    let (ok, png) = screenshot.expect("screenshot taken");
    assert!(ok, "import -window root failed");
    let size = std::fs::metadata(&png).map(|m| m.len()).unwrap_or(0);
    assert!(size > 1000, "screenshot {} has {size} bytes", png.display());
    if let Some(dir) = std::env::var_os("LHD_SPY_SCREENSHOT_DIR") {
        let _ = std::fs::copy(&png, PathBuf::from(dir).join("lcm-spy.png"));
    }
}

#[test]
fn lcm_spy_script_rebuilds_the_jar_only_when_stale() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let tmp = tempfile::tempdir().expect("tempdir");
    // A main class that exits at once stands in for lcm-spy.
    let exit_dir = tmp.path().join("exit");
    std::fs::create_dir_all(&exit_dir).expect("mkdir");
    std::fs::write(
        exit_dir.join("ExitAtOnce.java"),
        "public class ExitAtOnce { public static void main(String[] a) { System.out.println(String.join(\" \", a)); } }",
    )
    .expect("write");
    let out = Command::new("javac")
        .arg("-d")
        .arg(&exit_dir)
        .arg(exit_dir.join("ExitAtOnce.java"))
        .output()
        .expect("javac");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let jar = tmp.path().join("build/lhd_types.jar");
    let launch = || {
        let out = Command::new(root.join("scripts/lcm-spy.sh"))
            .args(["--lcm-url", "udpm://239.255.76.67:7667?ttl=0"])
            .env("LHD_TYPES_JAR", &jar)
            .env("LCM_SPY_MAIN", "ExitAtOnce")
            .env("LCM_SPY_EXTRA_CP", &exit_dir)
            .output()
            .expect("run scripts/lcm-spy.sh");
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        (
            String::from_utf8_lossy(&out.stdout).into_owned(),
            String::from_utf8_lossy(&out.stderr).contains("built"),
        )
    };
    let (args, built) = launch();
    assert!(built && jar.is_file(), "missing jar is built");
    assert_eq!(
        args.trim(),
        "--lcm-url=udpm://239.255.76.67:7667?ttl=0",
        "the URL reaches lcm-spy"
    );
    assert!(!launch().1, "a fresh jar is not rebuilt");
    let status = Command::new("touch")
        .args(["-d", "2000-01-01"])
        .arg(&jar)
        .status()
        .expect("touch");
    assert!(status.success());
    assert!(launch().1, "a jar older than lcmtypes/ is rebuilt");
    let listing = Command::new("jar")
        .arg("tf")
        .arg(&jar)
        .output()
        .expect("jar tf");
    let listing = String::from_utf8_lossy(&listing.stdout);
    for t in crate::TYPES {
        let class = format!("{}.class", t.0.replace('.', "/"));
        assert!(listing.contains(&class), "{class} in the jar: {listing}");
    }
}
