//! The README's "Watching it in lcm-spy" and "Recording and replaying" blocks, run as written.
//!
//! The commands are read from README.md (so they follow whatever it says), and run with
//! `bash -c` in a scratch folder laid out like the checkout (`target/`, `config/`, `scripts/` and
//! `lcmtypes/` link to it). Only what the README itself says is substituted: `URL` is the bus
//! `lhd-launch` printed, `URL2` a bus of its own for the replay; commands marked "until Ctrl-C"
//! get SIGINT after a few seconds, as a person would; `damaged.lcmlog` is `run.lcmlog` cut inside
//! an event. lcm-spy runs under Xvfb with a main class that starts `lcm.spy.Spy` and prints its
//! channel table (what is on screen) after a while; every channel must be at its rate.
//! (The "On a fresh machine" block is what CI runs: `.ci/run` takes it from the README.)

mod log_util;

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader, Read};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use lcm_codec::Message;
use log_util::{Collector, read_log};

const ROOT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/..");

/// One command of a README block.
#[derive(Debug, Clone)]
struct Line {
    command: String,
    until_interrupted: bool,
}

/// The commands of the first ```sh block after the heading `## {section}`.
fn readme_block(section: &str) -> Vec<Line> {
    let text = std::fs::read_to_string(Path::new(ROOT).join("README.md")).expect("README.md");
    let heading = format!("## {section}");
    let after = text
        .split_once(&format!("\n{heading}\n"))
        .unwrap_or_else(|| panic!("README has no section {heading:?}"))
        .1;
    let block = after
        .split_once("```sh\n")
        .expect("a sh block")
        .1
        .split_once("```")
        .expect("its end")
        .0;
    block
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let (command, comment) = match l.split_once("  #") {
                Some((c, k)) => (c.trim(), k),
                None => (l.trim(), ""),
            };
            Line {
                command: command.to_owned(),
                until_interrupted: comment.contains("until Ctrl-C"),
            }
        })
        .collect()
}

/// A scratch folder laid out like the checkout.
fn checkout_like() -> tempfile::TempDir {
    let d = tempfile::tempdir().expect("tempdir");
    let link = |from: &Path, to: &str| {
        std::os::unix::fs::symlink(from, d.path().join(to)).expect("symlink");
    };
    let bins = lhd_system_tests::bin_dir();
    let profile = bins.file_name().expect("profile").to_owned();
    std::fs::create_dir(d.path().join("target")).expect("mkdir");
    std::os::unix::fs::symlink(&bins, d.path().join("target").join(profile)).expect("symlink");
    for dir in ["config", "scripts", "lcmtypes"] {
        link(&Path::new(ROOT).join(dir), dir);
    }
    d
}

struct Running {
    child: Child,
    name: String,
}

impl Running {
    fn interrupt(self) -> Option<i32> {
        nix::sys::signal::kill(
            nix::unistd::Pid::from_raw(self.child.id() as i32),
            nix::sys::signal::Signal::SIGINT,
        )
        .expect("SIGINT");
        self.wait(Duration::from_secs(20))
    }

    fn wait(mut self, limit: Duration) -> Option<i32> {
        let end = Instant::now() + limit;
        loop {
            if let Some(s) = self.child.try_wait().expect("try_wait") {
                return s.code();
            }
            assert!(
                Instant::now() < end,
                "{} did not end in {limit:?}",
                self.name
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

impl Drop for Running {
    /// SIGINT first, so that an `lhd-launch` stops its programs (a SIGKILL would leave them
    /// running), then SIGKILL what is left after 10 s.
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = nix::sys::signal::kill(
                nix::unistd::Pid::from_raw(self.child.id() as i32),
                nix::sys::signal::Signal::SIGINT,
            );
            let end = Instant::now() + Duration::from_secs(10);
            while Instant::now() < end && matches!(self.child.try_wait(), Ok(None)) {
                std::thread::sleep(Duration::from_millis(50));
            }
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// `bash -c "exec COMMAND"` in `dir` with `URL`/`URL2` substituted.
fn command(line: &Line, dir: &Path, subs: &[(&str, &str)]) -> Command {
    let mut text = line.command.clone();
    for (from, to) in subs {
        text = text.replace(&format!("'{from}'"), &format!("'{to}'"));
    }
    let mut c = Command::new("bash");
    c.arg("-c").arg(format!("exec {text}")).current_dir(dir);
    c
}

fn run(line: &Line, dir: &Path, subs: &[(&str, &str)]) -> String {
    let out = command(line, dir, subs).output().expect("bash");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        out.status.success(),
        "`{}` failed ({:?}):\n{text}",
        line.command,
        out.status
    );
    text
}

fn start(line: &Line, dir: &Path, subs: &[(&str, &str)]) -> Running {
    let child = command(line, dir, subs)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("bash");
    Running {
        child,
        name: line.command.clone(),
    }
}

fn rmem_default() -> u64 {
    std::fs::read_to_string("/proc/sys/net/core/rmem_default")
        .ok()
        .and_then(|t| t.trim().parse().ok())
        .unwrap_or(0)
}

/// Starts Xvfb on a free display (reported through `-displayfd`).
fn start_xvfb() -> (Running, String) {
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
    let mut number = String::new();
    let mut byte = [0u8; 1];
    while out.read(&mut byte).expect("display number") == 1 && byte[0] != b'\n' {
        number.push(char::from(byte[0]));
    }
    assert!(!number.is_empty(), "Xvfb display");
    (
        Running {
            child,
            name: "Xvfb".into(),
        },
        format!(":{number}"),
    )
}

/// Starts `lcm.spy.Spy` as a person would, waits `SPY_WAIT_MS`, prints its channel table.
const SPY_TABLE: &str = r#"
import javax.swing.*;
import java.lang.reflect.*;

public class SpyTable {
    public static void main(String[] args) throws Exception {
        String url = null;
        for (String a : args) if (a.startsWith("--lcm-url=")) url = a.substring(10);
        lcm.spy.Spy spy = new lcm.spy.Spy(url);
        Field tf = lcm.spy.Spy.class.getDeclaredField("channelTable");
        tf.setAccessible(true);
        final JTable table = (JTable) tf.get(spy);
        Thread.sleep(Long.parseLong(System.getenv("SPY_WAIT_MS")));
        SwingUtilities.invokeAndWait(() -> {
            StringBuilder h = new StringBuilder("HEADER");
            for (int c = 0; c < table.getColumnCount(); c++) h.append('\t').append(table.getColumnName(c).trim());
            System.out.println(h);
            for (int r = 0; r < table.getRowCount(); r++) {
                StringBuilder sb = new StringBuilder("ROW");
                for (int c = 0; c < table.getColumnCount(); c++) sb.append('\t').append(String.valueOf(table.getValueAt(r, c)).trim());
                System.out.println(sb);
            }
            System.out.println("END");
        });
        System.out.flush();
        System.exit(0);
    }
}
"#;

/// The URL in `lhd-launch: N programs on URL`.
fn launch_url(launch: &mut Child) -> (String, mpsc::Receiver<String>) {
    let out = launch.stdout.take().expect("stdout");
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for l in BufReader::new(out).lines().map_while(Result::ok) {
            if tx.send(l).is_err() {
                break;
            }
        }
    });
    let end = Instant::now() + Duration::from_secs(60);
    while Instant::now() < end {
        if let Ok(l) = rx.recv_timeout(Duration::from_millis(200))
            && let Some((_, url)) = l.split_once(" programs on ")
        {
            return (url.trim().to_owned(), rx);
        }
    }
    panic!("lhd-launch printed no URL");
}

/// LIDAR_POINTS sequence numbers in a log.
fn cloud_seqs(log: &Path) -> Vec<i64> {
    let (events, skipped) = read_log(log);
    assert_eq!(skipped, 0, "{} is damaged", log.display());
    events
        .iter()
        .filter(|e| e.channel == "LIDAR_POINTS")
        .map(|e| lhd_msgs::PointCloud::decode(&e.data).expect("a cloud").seq)
        .collect()
}

/// Messages per channel, without liblcm's own `LCM_SELF_TEST` (every instance may send one).
fn per_channel<'a>(channels: impl Iterator<Item = &'a str>) -> BTreeMap<String, usize> {
    let mut m = BTreeMap::new();
    for c in channels.filter(|c| *c != "LCM_SELF_TEST") {
        *m.entry(c.to_owned()).or_default() += 1;
    }
    m
}

/// Plays `line` onto `url2` and checks that a subscriber there got every event of `log`.
fn plays_every_event(line: &Line, dir: &Path, url2: &str, log: &Path) {
    let want = {
        let (events, _) = read_log(log);
        per_channel(events.iter().map(|e| e.channel.as_str()))
    };
    let total: usize = want.values().sum();
    let got = Collector::start(url2, ".*");
    let out = run(line, dir, &[("URL2", url2)]);
    got.wait_for(total, Duration::from_secs(20));
    got.wait_quiet(Duration::from_millis(500), Duration::from_secs(5));
    let got = got.finish();
    let got = per_channel(got.iter().map(|g| g.channel.as_str()));
    // What lhd-replay says it published (its summary: `  CHANNEL: count` per channel): every
    // event of the log, exactly. (Debian's lcm-logplayer says nothing.)
    if line.command.contains("lhd-replay") {
        check_said(line, &out, &want);
    }
    // What a subscriber heard of it: the same, but for UDP's own losses. On this 2-core machine
    // running the whole suite a listener once missed 1 of 349 small messages beside the 1.4 MB
    // clouds: at most 1 % + 1 of a channel, never one that was not published.
    for (ch, &n) in &want {
        let heard = got.get(ch).copied().unwrap_or(0);
        assert!(
            heard <= n && (n - heard) * 100 <= n + 100,
            "`{}`: a subscriber heard {heard} of the {n} messages on {ch}: {got:?}",
            line.command
        );
    }
    assert!(
        got.keys().all(|ch| want.contains_key(ch)),
        "channels that are not in the log: {got:?}"
    );
}

/// lhd-replay's per-channel counts in its summary are those of the log.
fn check_said(line: &Line, out: &str, want: &BTreeMap<String, usize>) {
    let said: BTreeMap<String, usize> = out
        .lines()
        .filter_map(|l| {
            let (ch, n) = l.strip_prefix("  ")?.rsplit_once(": ")?;
            Some((ch.to_owned(), n.trim().parse().ok()?))
        })
        .filter(|(ch, _)| want.contains_key(ch))
        .collect();
    assert_eq!(
        &said, want,
        "`{}` published every event:\n{out}",
        line.command
    );
}

#[test]
fn the_readme_watching_and_recording_blocks_work_as_written() {
    let rmem = rmem_default();
    assert!(
        rmem >= 4_194_304,
        "net.core.rmem_default is {rmem} bytes: lcm-spy and lcm-logger would lose the point \
         clouds. scripts/setup.sh raises it when run as root; here it could not (not root?). \
         As root: `sysctl -w net.core.rmem_default=8388608`"
    );
    let watch = readme_block("Watching it in lcm-spy");
    let record = readme_block("Recording and replaying");
    assert_eq!(watch.len(), 2, "{watch:?}");
    assert!(watch[0].command.contains("lhd-launch") && watch[0].until_interrupted);
    assert!(watch[1].command.contains("lcm-spy.sh"));
    let dir = checkout_like();
    let d = dir.path();

    // The whole system, until Ctrl-C.
    let mut launch = command(&watch[0], d, &[])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("lhd-launch");
    let (url, _launch_lines) = launch_url(&mut launch);
    let launch = Running {
        child: launch,
        name: "lhd-launch".into(),
    };
    let subs = [("URL", url.as_str())];

    // lcm-spy, under Xvfb, through the script; its table after 12 s.
    let (_xvfb, display) = start_xvfb();
    let spy_dir = tempfile::tempdir().expect("tempdir");
    std::fs::write(spy_dir.path().join("SpyTable.java"), SPY_TABLE).expect("write");
    let javac = Command::new("javac")
        .args([
            "-nowarn",
            "-cp",
            "/usr/share/java/lcm.jar:/usr/share/java/jchart2d.jar",
            "-d",
        ])
        .arg(spy_dir.path())
        .arg(spy_dir.path().join("SpyTable.java"))
        .output()
        .expect("javac");
    assert!(
        javac.status.success(),
        "{}",
        String::from_utf8_lossy(&javac.stderr)
    );
    let spy = command(&watch[1], d, &subs)
        .env("DISPLAY", &display)
        .env("LCM_SPY_MAIN", "SpyTable")
        .env("LCM_SPY_EXTRA_CP", spy_dir.path())
        .env("SPY_WAIT_MS", "12000")
        .output()
        .expect("lcm-spy.sh");
    let spy_out = String::from_utf8_lossy(&spy.stdout);
    let spy_err = String::from_utf8_lossy(&spy.stderr);
    assert!(spy.status.success(), "lcm-spy: {spy_out}\n{spy_err}");
    assert!(!spy_err.contains("WARNING"), "{spy_err}");
    let header: Vec<&str> = spy_out
        .lines()
        .find(|l| l.starts_with("HEADER"))
        .unwrap_or_else(|| panic!("no table: {spy_out}\n{spy_err}"))
        .split('\t')
        .skip(1)
        .collect();
    let col = |name: &str| header.iter().position(|h| *h == name).expect(name);
    let (c_ch, c_hz, c_bad) = (col("Channel"), col("Hz"), col("Undecodable"));
    let rows: BTreeMap<String, (f64, String)> = spy_out
        .lines()
        .filter(|l| l.starts_with("ROW"))
        .map(|l| {
            let cells: Vec<&str> = l.split('\t').skip(1).collect();
            (
                cells[c_ch].to_owned(),
                (cells[c_hz].parse().unwrap_or(-1.0), cells[c_bad].to_owned()),
            )
        })
        .collect();
    // The sensors publish on a fixed clock: lcm-spy must show their rate within 5 %. The
    // detectors publish one status per input, and on a loaded machine may fall a little behind
    // (a 9.0 Hz tunnel detector was seen here at load 11): within 20 %. (lcm-spy's rate of a
    // 1 Hz heartbeat flickers between 0 and 1 over its short window: only their rows are
    // checked.)
    let rates = [
        ("LIDAR_POINTS", 10.0, 0.05),
        ("SIM_TRUTH", 10.0, 0.05),
        ("TRUCK_POSE", 10.0, 0.05),
        ("LHD_ANGLES", 50.0, 0.05),
        ("TUNNEL_COLLISION", 10.0, 0.2),
        ("TRUCK_COLLISION", 50.0, 0.2),
    ];
    for (channel, hz, tolerance) in rates {
        let (shown, bad) = rows
            .get(channel)
            .unwrap_or_else(|| panic!("lcm-spy has no row for {channel}: {rows:?}"));
        assert!(
            (shown - hz).abs() <= tolerance * hz,
            "lcm-spy shows {channel} at {shown} Hz, not {hz}: {rows:?}"
        );
        assert_eq!(bad, "0", "{channel}: undecodable messages");
    }
    for program in [
        "LIDAR_PUBLISHER",
        "ANGLE_PUBLISHER",
        "TUNNEL_DETECTOR",
        "TRUCK_DETECTOR",
    ] {
        let channel = format!("HEARTBEAT_{program}");
        let (_, bad) = rows
            .get(&channel)
            .unwrap_or_else(|| panic!("lcm-spy has no row for {channel}: {rows:?}"));
        assert_eq!(bad, "0", "{channel}: undecodable messages");
    }
    assert!(
        rows.keys().any(|c| c.starts_with("HEARTBEAT_LOGGER_")),
        "the logger's heartbeat: {rows:?}"
    );

    // Recording with our logger and Debian's, until Ctrl-C.
    let loggers: Vec<(Line, Running)> = record
        .iter()
        .filter(|l| l.until_interrupted)
        .map(|l| (l.clone(), start(l, d, &subs)))
        .collect();
    assert_eq!(loggers.len(), 2, "{record:?}");
    std::thread::sleep(Duration::from_secs(7));
    for (line, p) in loggers {
        assert_eq!(p.interrupt(), Some(0), "`{}` after Ctrl-C", line.command);
    }
    assert_eq!(launch.interrupt(), Some(0), "lhd-launch after Ctrl-C");

    // Both loggers have the clouds: consecutive sequence numbers, the same ones. Normally every
    // one; on this test machine at load 11 Debian's lcm-logger once missed 1 of 68 (liblcm
    // 1.3.1 loses a fragmented message whose fragments arrive out of order, and its reader
    // thread shares two cores with the whole suite): at most 2 % lost, each.
    let ours = cloud_seqs(&d.join("run.lcmlog"));
    let debians = cloud_seqs(&d.join("debian.lcmlog"));
    for (name, seqs) in [("run.lcmlog", &ours), ("debian.lcmlog", &debians)] {
        assert!(seqs.len() >= 40, "{name}: {} clouds in 7 s", seqs.len());
        let span = (seqs[seqs.len() - 1] - seqs[0] + 1) as usize;
        let lost = span - seqs.len();
        eprintln!("{name}: {} clouds, {lost} lost", seqs.len());
        assert!(
            lost * 50 <= span,
            "{name}: {lost} of {span} clouds lost between seq {} and {}",
            seqs[0],
            seqs[seqs.len() - 1]
        );
    }
    let common = ours.iter().filter(|s| debians.contains(s)).count();
    assert!(
        common * 50 >= ours.len().max(debians.len()) * 48,
        "the two loggers saw the same clouds (but their first and last moments): {common} in \
         common of {} and {}",
        ours.len(),
        debians.len()
    );

    // The rest of the block, in order.
    let url2 = lcm::udpm::test_url();
    let log = d.join("run.lcmlog");
    for line in record.iter().filter(|l| !l.until_interrupted) {
        if line.command.contains("'URL2'") {
            plays_every_event(line, d, &url2, &log);
            continue;
        }
        if line.command.contains("damaged.lcmlog") {
            // Cut inside the last event (a power loss while writing it).
            let bytes = std::fs::read(&log).expect("run.lcmlog");
            let (events, _) = read_log(&log);
            let last = events.last().expect("events").encoded_len();
            std::fs::write(d.join("damaged.lcmlog"), &bytes[..bytes.len() - last / 2])
                .expect("write");
        }
        run(line, d, &subs);
    }
    let frames = std::fs::read_to_string(d.join("frames.jsonl")).expect("frames.jsonl");
    assert!(
        frames.lines().count() * 10 >= ours.len() * 9,
        "{} frames",
        frames.lines().count()
    );
    let truck = std::fs::read_to_string(d.join("truck.jsonl")).expect("truck.jsonl");
    assert!(!truck.is_empty());
    assert!(
        std::fs::read_dir(d.join("exported"))
            .expect("exported/")
            .count()
            > 0,
        "nothing exported"
    );
    let (clean, skipped) = read_log(&d.join("clean.lcmlog"));
    assert_eq!(skipped, 0);
    assert_eq!(
        clean.len() + 1,
        read_log(&log).0.len(),
        "all but the cut event"
    );
}
