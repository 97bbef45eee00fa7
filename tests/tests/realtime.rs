//! `realtime_priority`: both detectors run every one of their threads under SCHED_FIFO at the
//! configured priority (CI runs as root), or, without the permission, stop at once with an error
//! that names the key and how to grant it; a priority out of range is refused at start.
//! `program.retain_heap`: the tunnel detector runs with glibc's tunables that keep its freed heap
//! memory for the next frame, unless told not to.

mod log_util;

use std::process::Command;
use std::time::{Duration, Instant};

use log_util::*;

/// `(rt_priority, policy)` of every thread of `pid`, from `/proc/PID/task/*/stat` (fields 40
/// and 41; policy 1 = SCHED_FIFO, 0 = normal).
fn thread_policies(pid: u32) -> Vec<(u32, u32)> {
    let mut out = Vec::new();
    for t in std::fs::read_dir(format!("/proc/{pid}/task")).expect("task folder") {
        let Ok(stat) = std::fs::read_to_string(t.expect("task").path().join("stat")) else {
            continue; // a thread that just ended
        };
        // Fields after the command name, which may contain spaces: field n is f[n - 3].
        let f: Vec<&str> = stat[stat.rfind(')').expect("comm") + 2..]
            .split_whitespace()
            .collect();
        out.push((
            f[37].parse().expect("rt_priority"),
            f[38].parse().expect("policy"),
        ));
    }
    out
}

/// Starts `program` with `sets` on a private bus; checks it runs all its threads under
/// SCHED_FIFO `priority` once its heartbeat arrives, or exits with the permission error.
fn check(program: &str, heartbeat: &str, key: &str, sets: &[&str], priority: u32) {
    let url = lcm::udpm::test_url();
    let hb = Collector::start(&url, heartbeat);
    let mut cmd = Command::new(lhd_system_tests::bin(program));
    cmd.arg("--lcm-url").arg(&url);
    for s in sets {
        cmd.args(["--set", s]);
    }
    cmd.args(["--set", &format!("{key}={priority}")]);
    let mut p = Proc::spawn(&mut cmd, program);
    let t = Instant::now();
    loop {
        if !p.running() {
            // Only acceptable without the permission, and then with the fix in the message.
            let e = p.stderr_so_far();
            assert!(
                e.contains(key) && e.contains("CAP_SYS_NICE"),
                "{program} exited: {e}"
            );
            return;
        }
        if hb.count() > 0 {
            break;
        }
        assert!(
            t.elapsed() < Duration::from_secs(20),
            "{program}: no heartbeat"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    let threads = thread_policies(p.pid());
    assert!(threads.len() >= 2, "{program}: threads {threads:?}");
    assert!(
        threads.iter().all(|&t| t == (priority, 1)),
        "{program}: (rt_priority, policy) of its threads {threads:?}"
    );
    let out = p.interrupt(Duration::from_secs(10));
    assert_success(&out, program);
}

#[test]
fn detectors_run_every_thread_under_sched_fifo() {
    check(
        "tunnel-detector",
        "HEARTBEAT_TUNNEL_DETECTOR",
        "program.realtime_priority",
        &["tunnel.mode=paper"],
        5,
    );
    check(
        "truck-detector",
        "HEARTBEAT_TRUCK_DETECTOR",
        "program.realtime_priority",
        &[],
        6,
    );
}

#[test]
fn a_priority_above_99_is_refused_at_start() {
    for (program, key) in [
        ("tunnel-detector", "program.realtime_priority"),
        ("truck-detector", "program.realtime_priority"),
    ] {
        let out = Command::new(lhd_system_tests::bin(program))
            .args(["--lcm-url", &lcm::udpm::test_url()])
            .args(["--set", &format!("{key}=100")])
            .output()
            .expect("run");
        assert!(!out.status.success(), "{program} accepted priority 100");
        let e = stderr(&out);
        assert!(e.contains(key) && e.contains("1-99"), "{program}: {e}");
    }
}

/// Whether `pid` was started with `GLIBC_TUNABLES` setting the heap's trim threshold (from
/// `/proc/PID/environ`, the environment it was executed with; glibc cuts that copy after the
/// first tunable it parses, so only the first of `lhd_app::memory::TUNABLES` is looked for).
fn started_with_tunables(pid: u32) -> bool {
    let env = std::fs::read(format!("/proc/{pid}/environ")).expect("environ");
    let var = format!("{}=", lhd_app::memory::VAR);
    let key = lhd_app::memory::TUNABLES[0].0.as_bytes();
    env.split(|&b| b == 0).any(|kv| {
        kv.strip_prefix(var.as_bytes())
            .is_some_and(|v| v.windows(key.len()).any(|w| w == key))
    })
}

#[test]
fn tunnel_detector_keeps_its_heap_memory_unless_told_not_to() {
    for retain in [true, false] {
        let url = lcm::udpm::test_url();
        let hb = Collector::start(&url, "HEARTBEAT_TUNNEL_DETECTOR");
        let mut cmd = Command::new(lhd_system_tests::bin("tunnel-detector"));
        cmd.arg("--lcm-url").arg(&url);
        cmd.args(["--set", "tunnel.mode=paper"]);
        cmd.args(["--set", &format!("program.retain_heap={retain}")]);
        cmd.env_remove(lhd_app::memory::VAR);
        let mut p = Proc::spawn(&mut cmd, "tunnel-detector");
        let t = Instant::now();
        while hb.count() == 0 {
            assert!(p.running(), "tunnel-detector exited: {}", p.stderr_so_far());
            assert!(t.elapsed() < Duration::from_secs(20), "no heartbeat");
            std::thread::sleep(Duration::from_millis(10));
        }
        // Executed again with the tunables (the same process, so the same id), or not at all.
        assert_eq!(
            started_with_tunables(p.pid()),
            retain,
            "retain_heap = {retain}"
        );
        let out = p.interrupt(Duration::from_secs(10));
        assert_success(&out, "tunnel-detector");
    }
}
