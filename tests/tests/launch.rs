//! `lhd-launch` starts the whole system from `config/launch.toml` on a private bus, shows the
//! detectors, and ends with a summary against the truth.

use std::process::Command;

fn launch() -> Command {
    let mut c = Command::new(lhd_system_tests::bin("lhd-launch"));
    c.current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/.."));
    c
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

#[test]
fn short_run_reports_both_detectors_against_the_truth() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = launch()
        .args(["--duration", "8", "--out"])
        .arg(dir.path())
        .output()
        .expect("runs");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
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
    assert!(text.contains("against the truth"), "{text}");
    // Every program stopped cleanly on SIGINT, and the logger left a log.
    assert!(!text.contains("killed"), "{text}");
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
}
