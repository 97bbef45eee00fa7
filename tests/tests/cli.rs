//! The command-line conventions every program follows (README, "Command-line conventions"):
//! `--help` ends with examples that work (each is run here) and the exit-status table; one exit
//! status per kind of error (2 for usage and configuration errors: a bad flag, key or LCM URL,
//! an input that does not exist; 1 for failures while working); colour only on a terminal;
//! an error said once, on one line.

use std::path::Path;
use std::process::{Command, Output};
use std::time::Duration;

use lhd_app::help::{RunOptions, run_examples};
use lhd_system_tests::{bin, bin_dir};

const ROOT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/..");

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A folder where the examples run: `config/` of the checkout (a link), a short recorded
/// `run.lcmlog` and a `damaged.lcmlog`.
fn example_folder() -> tempfile::TempDir {
    let d = tempfile::tempdir().expect("tempdir");
    std::os::unix::fs::symlink(Path::new(ROOT).join("config"), d.path().join("config"))
        .expect("link config/");
    let run = d.path().join("run.lcmlog");
    let out = Command::new(bin("lidar-publisher"))
        .current_dir(d.path())
        .args(["--duration", "2", "--out"])
        .arg(&run)
        .output()
        .expect("lidar-publisher --out");
    assert!(out.status.success(), "{}", stderr(&out));
    let mut bytes = std::fs::read(&run).expect("read run.lcmlog");
    let mid = bytes.len() / 2;
    bytes.splice(mid..mid, vec![0x5a; 5000]);
    std::fs::write(d.path().join("damaged.lcmlog"), bytes).expect("write damaged.lcmlog");
    d
}

/// Runs every example of `program --help` in [`example_folder`] on a bus of its own; checks that
/// there are at least three, that each exits 0, and that the help ends with the exit statuses.
fn examples_of(program: &str) {
    let url = lcm::udpm::test_url();
    let opts = RunOptions {
        interrupt_after: Duration::from_secs(3),
        timeout: Duration::from_secs(90),
        env: vec![("LCM_DEFAULT_URL".into(), url)],
    };
    let dir = example_folder();
    let runs = run_examples(&bin_dir(), program, dir.path(), &opts).expect("run examples");
    assert!(
        runs.len() >= 3,
        "{program}: at least three examples, got {}",
        runs.len()
    );
    let failures: Vec<String> = runs
        .iter()
        .filter(|r| !r.ok())
        .map(|r| {
            format!(
                "{}: exit {:?}{}\n{}",
                r.example.command,
                r.code,
                if r.interrupted { " (after SIGINT)" } else { "" },
                r.output
            )
        })
        .collect();
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
    let help = Command::new(bin(program))
        .arg("--help")
        .output()
        .expect("--help");
    let help = String::from_utf8_lossy(&help.stdout);
    assert!(
        help.contains("Exit status: 0 done, 1 failure while working"),
        "{program}: the exit statuses at the end of --help:\n{help}"
    );
    if help.contains("--set") {
        assert!(
            runs.iter().any(|r| r.example.command.contains("--set ")),
            "{program}: an example of --set with a real key"
        );
    }
}

#[test]
fn help_examples_of_lhd_logger_run() {
    examples_of("lhd-logger");
}

#[test]
fn help_examples_of_lhd_replay_run() {
    examples_of("lhd-replay");
}

#[test]
fn help_examples_of_lhd_launch_run() {
    examples_of("lhd-launch");
}

#[test]
fn help_examples_of_lidar_publisher_run() {
    examples_of("lidar-publisher");
}

#[test]
fn help_examples_of_lcm_example_run() {
    examples_of("lcm-example");
}

#[test]
fn help_examples_of_angle_publisher_run() {
    examples_of("angle-publisher");
}

#[test]
fn help_examples_of_tunnel_detector_run() {
    examples_of("tunnel-detector");
}

#[test]
fn help_examples_of_truck_detector_run() {
    examples_of("truck-detector");
}

#[test]
fn help_examples_of_lhd_eval_run() {
    examples_of("lhd-eval");
}

/// One usage error per row: the program, its arguments; every one must exit 2 with a one-line
/// error that names the culprit.
#[test]
fn usage_and_configuration_errors_exit_2_with_one_line() {
    let bad_url = "udpm://239.255.76.67:7667?tll=0";
    let cases: Vec<(&str, Vec<&str>, &str)> = vec![
        // A bad --lcm-url is refused by the shared flag: every program.
        ("tunnel-detector", vec!["--lcm-url", bad_url], "tll"),
        ("truck-detector", vec!["--lcm-url", bad_url], "tll"),
        ("angle-publisher", vec!["--lcm-url", bad_url], "tll"),
        ("lidar-publisher", vec!["--lcm-url", bad_url], "tll"),
        ("lhd-logger", vec!["--lcm-url", bad_url], "tll"),
        ("lhd-launch", vec!["--lcm-url", bad_url], "tll"),
        (
            "lhd-replay",
            vec!["play", "x.lcmlog", "--lcm-url", bad_url],
            "tll",
        ),
        ("lcm-example", vec!["--lcm-url", bad_url, "listen"], "tll"),
        (
            "lhd-logger",
            vec!["--lcm-url", "udpm://239.255.76.67:7667?ttl=abc"],
            "ttl=`abc`",
        ),
        (
            "lhd-logger",
            vec!["--lcm-url", "nosuch://x"],
            "unknown provider",
        ),
        // A tcpq server that does not answer: refused before liblcm (which aborted).
        (
            "lhd-logger",
            vec!["--lcm-url", "tcpq://localhost:1"],
            "no tcpq server answers",
        ),
        (
            "lhd-launch",
            vec!["--duration", "1", "--lcm-url", "tcpq://localhost:1"],
            "no tcpq server answers",
        ),
        (
            "lidar-publisher",
            vec!["--lcm-url", "tcpq://localhost:1"],
            "no tcpq server answers",
        ),
        (
            "lcm-example",
            vec!["--lcm-url", "tcpq://localhost:1", "listen"],
            "no tcpq server answers",
        ),
        // Configuration keys and values.
        (
            "lhd-logger",
            vec!["--set", "logger.rotate_sise_mib=1"],
            "rotate_sise_mib",
        ),
        (
            "lhd-logger",
            vec!["--set", "logger.max_total_gib=-1"],
            "max_total_gib",
        ),
        (
            "lidar-publisher",
            vec!["--set", "lidar.rate_hzz=5"],
            "rate_hzz",
        ),
        ("lhd-launch", vec!["--set", "duration_s=-1"], "duration"),
        (
            "lhd-replay",
            vec!["play", "x.lcmlog", "--set", "replay.speedd=2"],
            "speedd",
        ),
        // Inputs that do not exist.
        (
            "lhd-replay",
            vec!["info", "/nonexistent/run.lcmlog"],
            "/nonexistent/run.lcmlog",
        ),
        (
            "lidar-publisher",
            vec!["--scenario", "/nonexistent/s.toml"],
            "/nonexistent/s.toml",
        ),
        (
            "lhd-launch",
            vec!["--scenario", "/nonexistent/s.toml"],
            "/nonexistent/s.toml",
        ),
        (
            "tunnel-detector",
            vec!["--log", "/nonexistent/run.lcmlog"],
            "/nonexistent/run.lcmlog",
        ),
        (
            "truck-detector",
            vec!["--log", "/nonexistent/run.lcmlog"],
            "/nonexistent/run.lcmlog",
        ),
        (
            "lhd-eval",
            vec!["delays", "/nonexistent/run.lcmlog"],
            "/nonexistent/run.lcmlog",
        ),
        // Keys the configuration does not have, values out of range.
        (
            "tunnel-detector",
            vec!["--set", "tunnel.thresholds.colision=0.1"],
            "colision",
        ),
        (
            "truck-detector",
            vec!["--set", "truck.thresholds.colision=0.1"],
            "colision",
        ),
        ("lhd-eval", vec!["--set", "run.seedd=1"], "seedd"),
        ("angle-publisher", vec!["--rate", "0"], "--rate"),
        // Bad flags (clap).
        ("lhd-logger", vec!["--no-such-flag"], "--no-such-flag"),
        ("lcm-example", vec!["publish", "--rate", "0"], "--rate"),
    ];
    let mut wrong = Vec::new();
    let cwd = tempfile::tempdir().expect("tempdir");
    for (program, args, culprit) in &cases {
        let out = Command::new(bin(program))
            .current_dir(cwd.path())
            .args(args)
            .env_remove("LCM_DEFAULT_URL")
            .output()
            .expect("run");
        let err = stderr(&out);
        let error_lines: Vec<&str> = err.lines().filter(|l| l.contains("error")).collect();
        let said_once = error_lines.len() == 1 && error_lines[0].contains(culprit);
        if out.status.code() != Some(2) || !said_once {
            wrong.push(format!(
                "{program} {}: exit {:?}, want 2 and one error line naming {culprit:?}:\n{err}",
                args.join(" "),
                out.status.code()
            ));
        }
    }
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
    assert_eq!(
        std::fs::read_dir(cwd.path()).expect("cwd").count(),
        0,
        "nothing created before the error"
    );
}

/// Log lines on stderr have no colour codes when stderr is a file or a pipe (here, a pipe).
#[test]
fn no_colour_codes_in_pipes() {
    let dir = tempfile::tempdir().expect("tempdir");
    let log = dir.path().join("x.lcmlog");
    let runs: Vec<(&str, Vec<String>)> = vec![
        (
            "lidar-publisher",
            vec![
                "--duration".into(),
                "0.5".into(),
                "--out".into(),
                log.display().to_string(),
            ],
        ),
        (
            "angle-publisher",
            vec![
                "--duration".into(),
                "0.5".into(),
                "--out".into(),
                dir.path().join("a.lcmlog").display().to_string(),
            ],
        ),
        (
            "truck-detector",
            vec!["--log".into(), log.display().to_string()],
        ),
        (
            "tunnel-detector",
            vec!["--log".into(), log.display().to_string()],
        ),
        ("lhd-launch", vec!["--dry-run".into()]),
        (
            "lhd-logger",
            vec![
                "--duration".into(),
                "0.5".into(),
                dir.path().join("rec.lcmlog").display().to_string(),
            ],
        ),
        (
            "lhd-replay",
            vec!["play".into(), "--fast".into(), log.display().to_string()],
        ),
    ];
    let url = lcm::udpm::test_url();
    for (program, args) in &runs {
        let out = Command::new(bin(program))
            .current_dir(ROOT)
            .args(args)
            .env("LCM_DEFAULT_URL", &url)
            .env_remove("NO_COLOR")
            .output()
            .expect("run");
        let err = stderr(&out);
        assert!(err.contains("INFO"), "{program}: some log lines: {err}");
        assert!(
            !err.contains('\u{1b}'),
            "{program}: escape codes in a pipe: {err:?}"
        );
    }
}
