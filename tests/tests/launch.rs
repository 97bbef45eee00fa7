//! `lhd-launch` starts the whole system from `config/launch.toml` on a private bus, shows the
//! detectors, and ends with a summary against the truth; from any folder; a program that dies
//! ends the launch with exit status 1 (or not, with `--keep-going`), `--duration 0` runs until
//! Ctrl-C, a scenario that does not exist is an error at start.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

const ROOT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/..");

fn launch() -> Command {
    let mut c = Command::new(lhd_system_tests::bin("lhd-launch"));
    c.current_dir(ROOT);
    c
}

fn output_text(o: &Output) -> String {
    format!(
        "{}\n--- stderr ---\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// A small launch file in `dir`: the angle publisher and the truck detector (light on the CPU),
/// plus the given extra `[[process]]` entries.
fn light_launch_file(dir: &Path, extra: &str) -> PathBuf {
    let scenario = Path::new(ROOT).join("config/scenarios/truck_loading.toml");
    let text = format!(
        r#"duration_s = 30.0
scenario = {scenario:?}
out_dir = "runs"
stop_timeout_s = 5.0
[network]
group = "239.255.76.67"
port = 0
ttl = 0
recv_buf_size = 4194304
[display]
refresh_s = 0.5
silent_after_s = 1.0
truth_match_s = 0.05
[[process]]
name = "angle-publisher"
program = "angle-publisher"
args = ["--scenario", "{{scenario}}"]
[[process]]
name = "truck-detector"
program = "truck-detector"
start_delay_s = 0.2
{extra}
"#
    );
    let f = dir.join("launch.toml");
    std::fs::write(&f, text).expect("write launch file");
    f
}

/// A running `lhd-launch` whose stdout lines are collected as they come.
struct Running {
    child: std::process::Child,
    lines: mpsc::Receiver<String>,
    seen: Vec<String>,
}

impl Running {
    fn start(cmd: &mut Command) -> Running {
        let mut child = cmd
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("start lhd-launch");
        let out = child.stdout.take().expect("stdout");
        let (tx, lines) = mpsc::channel();
        std::thread::spawn(move || {
            for l in BufReader::new(out).lines().map_while(Result::ok) {
                if tx.send(l).is_err() {
                    break;
                }
            }
        });
        Running {
            child,
            lines,
            seen: Vec::new(),
        }
    }

    /// Waits for a line containing `what`, returns it.
    fn wait_line(&mut self, what: &str, limit: Duration) -> String {
        let end = Instant::now() + limit;
        while Instant::now() < end {
            if let Ok(l) = self.lines.recv_timeout(Duration::from_millis(100)) {
                self.seen.push(l.clone());
                if l.contains(what) {
                    return l;
                }
            }
        }
        panic!("no line with {what:?} in {limit:?}: {:#?}", self.seen);
    }

    /// Waits for the exit (at most `limit`); returns the code and every line.
    fn finish(mut self, limit: Duration) -> (Option<i32>, String) {
        let end = Instant::now() + limit;
        let status = loop {
            if let Some(s) = self.child.try_wait().expect("try_wait") {
                break s;
            }
            if Instant::now() > end {
                let _ = self.child.kill();
                panic!("lhd-launch did not end in {limit:?}: {:#?}", self.seen);
            }
            std::thread::sleep(Duration::from_millis(50));
        };
        while let Ok(l) = self.lines.recv_timeout(Duration::from_millis(500)) {
            self.seen.push(l);
        }
        (status.code(), self.seen.join("\n"))
    }

    fn signal(&self, sig: nix::sys::signal::Signal) {
        nix::sys::signal::kill(nix::unistd::Pid::from_raw(self.child.id() as i32), sig)
            .expect("signal lhd-launch");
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

#[test]
fn dry_run_lists_every_program_on_one_private_url() {
    let out = launch()
        .args(["--dry-run", "--set", "network.port=0"])
        .output()
        .expect("runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 5, "{text}");
    for p in [
        "lhd-logger",
        "angle-publisher",
        "lidar-publisher",
        "truck-detector",
        "tunnel-detector",
    ] {
        assert!(lines.iter().any(|l| l.contains(p)), "{p} missing: {text}");
    }
    // One URL for all, not LCM's default port.
    let urls: Vec<&str> = lines
        .iter()
        .map(|l| {
            l.split("--lcm-url ")
                .nth(1)
                .expect("url passed")
                .trim_matches('\'')
        })
        .collect();
    assert!(urls.iter().all(|u| *u == urls[0]), "{urls:?}");
    assert!(!urls[0].contains(":7667"), "{}", urls[0]);
}

#[test]
fn bad_launch_files_are_clear_errors() {
    let out = launch()
        .args(["--dry-run", "--set", "dureation_s=3"])
        .output()
        .expect("runs");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("dureation_s"));
}

/// The shipped launch file from another folder than the checkout (its scenario path is relative
/// to the launch file): both detectors judged against the truth, every program ran to the end.
#[test]
fn short_run_from_any_folder_reports_both_detectors_against_the_truth() {
    let dir = tempfile::tempdir().expect("tempdir");
    let elsewhere = tempfile::tempdir().expect("tempdir");
    let out = Command::new(lhd_system_tests::bin("lhd-launch"))
        .current_dir(elsewhere.path())
        .arg("--config")
        .arg(Path::new(ROOT).join("config/launch.toml"))
        .args(["--duration", "8", "--out"])
        .arg(dir.path())
        .output()
        .expect("runs");
    let text = output_text(&out);
    assert!(out.status.success(), "{text}");
    assert!(text.contains("=== summary ==="), "{text}");
    for ch in ["TRUCK_COLLISION", "TUNNEL_COLLISION"] {
        let line = text
            .lines()
            .find(|l| l.starts_with(&format!("{ch}:")))
            .unwrap_or_else(|| panic!("no summary for {ch}: {text}"));
        let n: u64 = line
            .split_whitespace()
            .nth(1)
            .and_then(|w| w.parse().ok())
            .expect("count");
        assert!(n > 0, "{line}");
    }
    assert!(!text.contains("no SIM_TRUTH"), "{text}");
    assert_eq!(text.matches("against the truth").count(), 2, "{text}");
    assert!(text.contains("every program ran to the end"), "{text}");
    // Every program stopped cleanly on SIGINT, and the logger left a log.
    assert!(!text.contains("killed"), "{text}");
    assert!(!text.contains("died"), "{text}");
    let run = std::fs::read_dir(dir.path())
        .expect("run dir")
        .next()
        .expect("one run")
        .expect("entry")
        .path();
    assert!(
        run.join("run.lcmlog")
            .metadata()
            .map(|m| m.len() > 0)
            .unwrap_or(false),
        "no log in {}",
        run.display()
    );
    assert_eq!(
        std::fs::read_dir(elsewhere.path()).expect("cwd").count(),
        0,
        "nothing written into the current folder"
    );
}

#[test]
fn a_scenario_that_does_not_exist_is_an_error_at_start() {
    let dir = tempfile::tempdir().expect("tempdir");
    let t = Instant::now();
    let out = launch()
        .args([
            "--duration",
            "20",
            "--scenario",
            "config/scenarios/truck_loadin.toml",
            "--out",
        ])
        .arg(dir.path())
        .output()
        .expect("runs");
    let text = output_text(&out);
    assert_eq!(out.status.code(), Some(2), "{text}");
    assert!(t.elapsed() < Duration::from_secs(10), "{text}");
    assert!(
        text.contains("scenario file config/scenarios/truck_loadin.toml not found"),
        "{text}"
    );
    assert!(!text.contains("started"), "no program started: {text}");
    let out = launch()
        .args(["--duration=-1", "--dry-run"])
        .output()
        .expect("runs");
    assert_eq!(out.status.code(), Some(2), "{}", output_text(&out));
}

const QUITTER: &str = r#"
[[process]]
name = "quitter"
program = "sh"
args = ["-c", "echo 'quitter: this line is in its log'; sleep 1; echo 'quitter: giving up' >&2; exit 3"]
pass_url = false
"#;

/// A program that exits with an error ends the launch at once: exit status 1, a message naming
/// it with the last lines of its log, and the summary says it died.
#[test]
fn a_program_that_dies_ends_the_launch_with_its_last_log_lines() {
    let dir = tempfile::tempdir().expect("tempdir");
    let file = light_launch_file(dir.path(), QUITTER);
    let t = Instant::now();
    let out = launch().arg("--config").arg(&file).output().expect("runs");
    let text = output_text(&out);
    assert_eq!(out.status.code(), Some(1), "{text}");
    assert!(t.elapsed() < Duration::from_secs(20), "ended early: {text}");
    assert!(text.contains("quitter died (exit status: 3)"), "{text}");
    assert!(text.contains("| quitter: giving up"), "{text}");
    assert!(
        text.contains("| quitter: this line is in its log"),
        "{text}"
    );
    assert!(
        text.contains("programs that died: quitter (exit status: 3)"),
        "{text}"
    );
    // The runs folder is relative to the launch file.
    assert!(dir.path().join("runs").is_dir(), "{text}");
}

/// `--keep-going`: the others run to the end, the summary names the dead program, the status
/// is still 1.
#[test]
fn keep_going_runs_to_the_end_and_still_fails() {
    let dir = tempfile::tempdir().expect("tempdir");
    let file = light_launch_file(dir.path(), QUITTER);
    let t = Instant::now();
    let out = launch()
        .arg("--config")
        .arg(&file)
        .args(["--keep-going", "--duration", "4"])
        .output()
        .expect("runs");
    let text = output_text(&out);
    assert_eq!(out.status.code(), Some(1), "{text}");
    assert!(
        t.elapsed() >= Duration::from_secs(4),
        "ran to the end: {text}"
    );
    assert!(text.contains("TRUCK_COLLISION:"), "{text}");
    assert!(text.contains("programs that died: quitter"), "{text}");
}

/// A program killed with SIGKILL while the launch runs ends it with status 1, naming it.
#[test]
fn a_program_killed_later_ends_the_launch() {
    let dir = tempfile::tempdir().expect("tempdir");
    let file = light_launch_file(dir.path(), "");
    let mut run = Running::start(launch().arg("--config").arg(&file));
    let line = run.wait_line("started angle-publisher", Duration::from_secs(30));
    let pid: i32 = line
        .split("pid")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|p| p.parse().ok())
        .unwrap_or_else(|| panic!("pid in {line:?}"));
    run.wait_line(" Hz", Duration::from_secs(30)); // a live line: the detector publishes
    nix::sys::signal::kill(
        nix::unistd::Pid::from_raw(pid),
        nix::sys::signal::Signal::SIGKILL,
    )
    .expect("kill the angle publisher");
    let t = Instant::now();
    let (code, text) = run.finish(Duration::from_secs(20));
    assert_eq!(code, Some(1), "{text}");
    assert!(t.elapsed() < Duration::from_secs(15), "{text}");
    assert!(
        text.contains("angle-publisher died (signal: 9 (SIGKILL))"),
        "{text}"
    );
    assert!(
        text.contains("programs that died: angle-publisher"),
        "{text}"
    );
}

/// `--duration 0` runs until Ctrl-C, then stops cleanly with the summary.
#[test]
fn duration_zero_runs_until_interrupted() {
    let dir = tempfile::tempdir().expect("tempdir");
    let file = light_launch_file(dir.path(), "");
    let mut run = Running::start(
        launch()
            .arg("--config")
            .arg(&file)
            .args(["--duration", "0"]),
    );
    run.wait_line("running until Ctrl-C", Duration::from_secs(30));
    run.wait_line(" Hz", Duration::from_secs(30)); // a live line: the detector publishes
    std::thread::sleep(Duration::from_secs(3));
    assert!(
        run.child.try_wait().expect("try_wait").is_none(),
        "still running: {:#?}",
        run.seen
    );
    run.signal(nix::sys::signal::Signal::SIGINT);
    let (code, text) = run.finish(Duration::from_secs(20));
    assert_eq!(code, Some(0), "{text}");
    assert!(text.contains("=== summary ==="), "{text}");
    assert!(text.contains("every program ran to the end"), "{text}");
}
