//! Latency of the tunnel detector over multicast (issue 6): from the publication of a LiDAR
//! frame to the publication of its status, with the simulated LiDAR publisher at its rate.
//!
//! Starts the release `tunnel-detector` (this package's binary), `angle-publisher` (kinematic
//! mode only) and `lidar-publisher` (default scan, `lidar.rate_hz` = 10 Hz) on a private
//! multicast port (`lcm::udpm::test_url()`), listens to `LIDAR_POINTS` and `TUNNEL_COLLISION`,
//! and matches each status to its frame (`collision_status_t.source_utime` = the frame's
//! `utime`). A frame's publication instant is its arrival at this listener, a status's its
//! arrival here too: both on the same clock and the same path. After a warm-up it measures for
//! `--seconds` (default 30) and prints frames, statuses, the latency percentiles, frames without
//! a status, and the publisher's achieved rate and skipped scans. It measures; it asserts
//! nothing about time.
//!
//! The latency is split in two: the detector's own time per frame (the status's
//! `processing_us`: from the decoded frame to the finished status) and the rest (latency minus
//! processing: the transport, the decoding of the 1.3 MB message and the scheduling of the
//! detector's thread). The CPU time and the minor page faults of each program in the window
//! (from `/proc/PID/stat`) are printed too, and the whole machine's busy, idle and steal time
//! (`/proc/stat`), to see who competes with the detector for the cores (and whether a program
//! faults its memory in again every frame: about 2 us per page here).
//!
//! **Machine pauses.** This VM (Firecracker, 2 vCPUs) stops as a whole now and then: every CPU
//! at once, for 5-90 ms, with no steal time accounted. No guest program can avoid that, so the
//! bench measures it beside the latency. A pause monitor runs one thread per CPU, each pinned to
//! its CPU (`taskset -p` on its own thread id) and at SCHED_FIFO priority 2 (`chrt`; a busy
//! core then does not delay it; `--monitor-policy other` leaves the default policy), sleeping
//! 1 ms in a loop and recording every wake-up more than `--pause-threshold-ms` (default 5) late
//! as the interval [expected wake, actual wake] on the `Instant` clock of the arrivals. A
//! machine pause is a moment inside such an interval of every thread (their intersection); the
//! bench prints their count, rate, total and longest in the window. A frame is touched by a
//! pause when one overlaps [its arrival, its status's arrival], or in a second count the wider
//! [its publication (its `utime`, on this clock), its status's arrival]: the detector may get
//! the frame before this listener does, and a pause while the frame travels delays it as well.
//! A third count takes the wider window against a stall of ANY one monitor thread (the union):
//! one CPU not running this program's highest-priority thread, either its vCPU not run by the
//! host or kernel work on it. For each of the three, the latency and processing percentiles of
//! the frames NOT touched show what the software does outside the stalls, and the five slowest
//! frames outside the machine pauses are listed with each thread's stall time in them. The
//! monitor costs about 2,000 wake-ups a second (the bench process uses about 9 % of a core, with
//! its listener). On a machine shared with other work (builds), `--detector-policy fifo` starts
//! the detector under `chrt -f 1` and puts this listener at the same priority, so that only the
//! pauses, not the other programs, delay them: a diagnostic, not the production setting.
//!
//! ```text
//! cargo build --release -p lidar-publisher -p angle-publisher -p tunnel-detector
//! cargo bench -p tunnel-detector --bench latency -- [--seconds 30] [--mode kinematic|paper] [--warmup 3]
//!     [--scenario FILE] [--lidar-set publishers.lidar_schedule=ahead] [--pause-threshold-ms 5]
//!     [--monitor-policy fifo|other] [--detector-policy other|fifo]
//! ```

use std::cell::RefCell;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::rc::Rc;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use lcm::{Lcm, Message};
use lhd_msgs::CollisionStatus;
use lhd_msgs::channels::{LIDAR_POINTS, TUNNEL_COLLISION};

const HELP: &str = "\
latency: publication of a LiDAR frame to publication of its tunnel status, over multicast

options:
  --seconds S       measuring time after the warm-up (default 30)
  --warmup S        frames of the first S seconds are not counted (default 3)
  --mode M          kinematic (default; starts angle-publisher too) or paper
  --scenario FILE   scenario of both publishers (default: their configuration's), e.g.
                    config/scenarios/realistic/blocky_walls.toml
  --lidar-set K=V   passed to lidar-publisher as `--set K=V` (repeatable), e.g.
                    publishers.lidar_schedule=ahead
  --pause-threshold-ms T
                    a pause monitor's 1 ms sleep waking more than T ms late counts as a
                    stall of its thread (default 5)
  --monitor-policy P
                    scheduling of the pause monitor's threads: fifo (default; SCHED_FIFO 2
                    via `chrt`, so a busy core does not delay them) or other (the default
                    time-sharing policy)
  --detector-policy P
                    scheduling of tunnel-detector and of this bench's listener: other
                    (default) or fifo (`chrt -f 1`: other programs' work on the cores,
                    e.g. builds, no longer delays them; a diagnostic, to see the software
                    apart from the CPU contention)
  --help            this text

Needs the release publishers: cargo build --release -p lidar-publisher -p angle-publisher";

struct Args {
    seconds: f64,
    warmup: f64,
    mode: String,
    scenario: Option<String>,
    lidar_set: Vec<String>,
    pause_threshold: Duration,
    monitor_fifo: bool,
    detector_fifo: bool,
}

/// A scenario file as given, or relative to the workspace root (`cargo bench` runs this bench
/// in its package's folder), made absolute for the publishers.
fn scenario_path(p: &str) -> Result<String, String> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    [PathBuf::from(p), root.join(p)]
        .into_iter()
        .find(|c| c.is_file())
        .and_then(|c| c.canonicalize().ok())
        .map(|c| c.display().to_string())
        .ok_or(format!(
            "--scenario {p}: no such file, here or in the workspace root"
        ))
}

fn parse_args() -> Result<Args, String> {
    let mut a = Args {
        seconds: 30.0,
        warmup: 3.0,
        mode: "kinematic".into(),
        scenario: None,
        lidar_set: Vec::new(),
        pause_threshold: Duration::from_millis(5),
        monitor_fifo: true,
        detector_fifo: false,
    };
    let mut it = std::env::args().skip(1);
    while let Some(arg) = it.next() {
        let mut value = |name: &str| it.next().ok_or(format!("{name} needs a value"));
        match arg.as_str() {
            "--bench" => {} // passed by `cargo bench`
            "--seconds" => a.seconds = num(&value("--seconds")?)?,
            "--warmup" => a.warmup = num(&value("--warmup")?)?,
            "--mode" => a.mode = value("--mode")?,
            "--scenario" => a.scenario = Some(scenario_path(&value("--scenario")?)?),
            "--lidar-set" => a.lidar_set.push(value("--lidar-set")?),
            "--pause-threshold-ms" => {
                a.pause_threshold =
                    Duration::from_secs_f64(num(&value("--pause-threshold-ms")?)? / 1e3)
            }
            "--monitor-policy" => match value("--monitor-policy")?.as_str() {
                "fifo" => a.monitor_fifo = true,
                "other" => a.monitor_fifo = false,
                v => return Err(format!("--monitor-policy must be fifo or other, not {v:?}")),
            },
            "--detector-policy" => match value("--detector-policy")?.as_str() {
                "fifo" => a.detector_fifo = true,
                "other" => a.detector_fifo = false,
                v => {
                    return Err(format!(
                        "--detector-policy must be fifo or other, not {v:?}"
                    ));
                }
            },
            "--help" | "-h" => {
                println!("{HELP}");
                std::process::exit(0);
            }
            // `cargo bench -p tunnel-detector -- FILTER --criterion-flag` passes its arguments to
            // every bench of the package: not ours, noted and ignored.
            other => eprintln!("latency: ignoring argument {other:?} (see --help)"),
        }
    }
    if a.mode != "kinematic" && a.mode != "paper" {
        return Err(format!(
            "--mode must be kinematic or paper, not {:?}",
            a.mode
        ));
    }
    Ok(a)
}

fn num(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v >= 0.0 => Ok(v),
        _ => Err(format!("not a non-negative number: {s:?}")),
    }
}

/// A release binary of the workspace, next to this package's `tunnel-detector`.
fn bin(name: &str) -> Result<PathBuf, String> {
    let det = Path::new(env!("CARGO_BIN_EXE_tunnel-detector"));
    if name == "tunnel-detector" {
        return Ok(det.to_path_buf());
    }
    let p = det.with_file_name(name);
    if p.exists() {
        Ok(p)
    } else {
        Err(format!(
            "{} not built: run `cargo build --release -p {name}` first",
            p.display()
        ))
    }
}

/// Child processes, stopped (SIGTERM, then SIGKILL) when dropped, also on a panic.
struct Procs(Vec<(String, Child, PathBuf)>);

impl Procs {
    /// Starts a release binary; with `fifo`, under `chrt -f 1` (SCHED_FIFO priority 1; `chrt`
    /// execs it, the process id stays the program's).
    fn spawn(&mut self, name: &str, args: &[&str], dir: &Path, fifo: bool) -> Result<(), String> {
        let log = dir.join(format!("{name}.stderr"));
        let file = std::fs::File::create(&log).map_err(|e| format!("{}: {e}", log.display()))?;
        let mut cmd = if fifo {
            let mut c = Command::new("chrt");
            c.args(["-f", "1"]).arg(bin(name)?);
            c
        } else {
            Command::new(bin(name)?)
        };
        let child = cmd
            .args(args)
            .stdout(Stdio::null())
            .stderr(file)
            .spawn()
            .map_err(|e| format!("cannot start {name}: {e}"))?;
        self.0.push((name.to_owned(), child, log));
        Ok(())
    }

    fn stop(&mut self, name: &str) {
        if let Some(i) = self.0.iter().position(|p| p.0 == name) {
            let (n, mut c, log) = self.0.remove(i);
            stop_child(&n, &mut c, &log);
        }
    }

    /// CPU time (user + system) and minor page faults of each running child, and of this
    /// bench (listener and pause monitor), so far.
    fn usage(&self) -> Vec<(String, Option<(Duration, u64)>)> {
        self.0
            .iter()
            .map(|(n, c, _)| (n.clone(), proc_usage(c.id())))
            .chain([("this bench".to_owned(), proc_usage(std::process::id()))])
            .collect()
    }

    fn check_running(&mut self) -> Result<(), String> {
        for (name, c, log) in &mut self.0 {
            if let Ok(Some(st)) = c.try_wait() {
                return Err(format!("{name} exited ({st}): {}", tail(log)));
            }
        }
        Ok(())
    }
}

impl Drop for Procs {
    fn drop(&mut self) {
        while let Some((n, mut c, log)) = self.0.pop() {
            stop_child(&n, &mut c, &log);
        }
    }
}

fn stop_child(name: &str, c: &mut Child, log: &Path) {
    let _ = Command::new("kill")
        .args(["-TERM", &c.id().to_string()])
        .status();
    let t = Instant::now();
    while t.elapsed() < Duration::from_secs(5) {
        if let Ok(Some(_)) = c.try_wait() {
            let last = tail(log);
            if !last.is_empty() {
                println!("{name}: {last}");
            }
            return;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = c.kill();
    let _ = c.wait();
    println!("{name}: killed after 5 s without exiting on SIGTERM");
}

/// CPU time (user + system) and minor page faults of a process so far, from `/proc/PID/stat`
/// (None if unreadable).
fn proc_usage(pid: u32) -> Option<(Duration, u64)> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // Fields after the command name (which is in parentheses and may contain spaces): state is
    // field 3, minflt 10, utime 14 and stime 15 (clock ticks).
    let rest = stat.rsplit_once(')')?.1;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let field = |n: usize| f.get(n - 3)?.parse::<u64>().ok();
    let ticks = field(14)? + field(15)?;
    let hz = clock_ticks_per_second();
    Some((Duration::from_secs_f64(ticks as f64 / hz), field(10)?))
}

/// The first eight fields of /proc/stat's `cpu` line (clock ticks of all CPUs): user, nice,
/// system, idle, iowait, irq, softirq, steal.
fn machine_cpu() -> Option<[u64; 8]> {
    let stat = std::fs::read_to_string("/proc/stat").ok()?;
    let line = stat.lines().find(|l| l.starts_with("cpu "))?;
    let v: Vec<u64> = line
        .split_whitespace()
        .skip(1)
        .take(8)
        .map(|x| x.parse().ok())
        .collect::<Option<_>>()?;
    v.try_into().ok()
}

/// `getconf CLK_TCK` (100 on Linux unless the kernel is unusual).
fn clock_ticks_per_second() -> f64 {
    Command::new("getconf")
        .arg("CLK_TCK")
        .output()
        .ok()
        .and_then(|o| String::from_utf8(o.stdout).ok())
        .and_then(|s| s.trim().parse::<f64>().ok())
        .filter(|v| *v > 0.0)
        .unwrap_or(100.0)
}

/// The last line of a log file.
fn tail(log: &Path) -> String {
    std::fs::read_to_string(log)
        .unwrap_or_default()
        .lines()
        .last()
        .unwrap_or("")
        .to_owned()
}

fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "?".into())
}

fn now_utime() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_micros() as i64)
}

/// One pause-monitor thread per CPU: each pins itself to its CPU (`taskset -p` on its own thread
/// id, no `unsafe`), optionally takes SCHED_FIFO priority 1 (`chrt`), then sleeps 1 ms in a loop
/// and records every wake-up later than the threshold as the interval [expected wake, actual
/// wake] on the `Instant` clock of the frame and status arrivals. A stall seen by every thread
/// at once (the intersection of their intervals) is a pause of the whole machine: no guest
/// program ran on any CPU then.
struct PauseMonitor {
    stop: Arc<AtomicBool>,
    threads: Vec<std::thread::JoinHandle<Stalls>>,
}

/// What one monitor thread saw.
struct Stalls {
    /// How the thread was set up: "CPU n SCHED_FIFO 2", or why not.
    setup: String,
    wakes: u64,
    late: Vec<(Instant, Instant)>,
}

impl PauseMonitor {
    fn start(threshold: Duration, fifo: bool) -> Self {
        let cpus = std::thread::available_parallelism().map_or(2, |n| n.get());
        let stop = Arc::new(AtomicBool::new(false));
        let threads = (0..cpus)
            .map(|cpu| {
                let stop = stop.clone();
                std::thread::spawn(move || {
                    let setup = setup_monitor_thread(cpu, fifo);
                    let period = Duration::from_millis(1);
                    let (mut wakes, mut late) = (0u64, Vec::new());
                    while !stop.load(Ordering::Relaxed) {
                        let before = Instant::now();
                        std::thread::sleep(period);
                        let woke = Instant::now();
                        wakes += 1;
                        let expected = before + period;
                        if woke.saturating_duration_since(expected) > threshold {
                            late.push((expected, woke));
                        }
                    }
                    Stalls { setup, wakes, late }
                })
            })
            .collect();
        Self { stop, threads }
    }

    fn finish(self) -> Vec<Stalls> {
        self.stop.store(true, Ordering::Relaxed);
        self.threads
            .into_iter()
            .filter_map(|t| t.join().ok())
            .collect()
    }
}

/// Pins the calling thread to `cpu` and, if `fifo`, gives it SCHED_FIFO priority 2 (above a
/// detector started with `--detector-policy fifo`, at 1), with the
/// `taskset` and `chrt` programs on its thread id; returns what was done.
fn setup_monitor_thread(cpu: usize, fifo: bool) -> String {
    // `/proc/thread-self` -> "PID/task/TID".
    let tid = match std::fs::read_link("/proc/thread-self") {
        Ok(p) => p
            .file_name()
            .map(|f| f.to_string_lossy().into_owned())
            .unwrap_or_default(),
        Err(e) => return format!("not pinned (/proc/thread-self: {e})"),
    };
    let run = |prog: &str, args: &[&str]| {
        Command::new(prog)
            .args(args)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|st| st.success())
    };
    let mut setup = if run("taskset", &["-p", "-c", &cpu.to_string(), &tid]) {
        format!("CPU {cpu}")
    } else {
        format!("CPU {cpu}: NOT pinned (taskset failed)")
    };
    if fifo {
        if run("chrt", &["-f", "-p", "2", &tid]) {
            setup.push_str(" SCHED_FIFO 2");
        } else {
            setup.push_str(" NOT SCHED_FIFO (chrt failed)");
        }
    }
    setup
}

/// The intersection of sorted lists of disjoint intervals: the moments inside an interval of
/// every list.
fn intersect_all(lists: &[Vec<(Instant, Instant)>]) -> Vec<(Instant, Instant)> {
    let Some((first, others)) = lists.split_first() else {
        return Vec::new();
    };
    let mut acc = first.clone();
    for b in others {
        let mut out = Vec::new();
        let (mut i, mut j) = (0, 0);
        while i < acc.len() && j < b.len() {
            let lo = acc[i].0.max(b[j].0);
            let hi = acc[i].1.min(b[j].1);
            if lo < hi {
                out.push((lo, hi));
            }
            if acc[i].1 < b[j].1 {
                i += 1;
            } else {
                j += 1;
            }
        }
        acc = out;
    }
    acc
}

/// The union of sorted lists of disjoint intervals, as one sorted list of disjoint intervals.
fn union_all(lists: &[Vec<(Instant, Instant)>]) -> Vec<(Instant, Instant)> {
    let mut all: Vec<(Instant, Instant)> = lists.iter().flatten().copied().collect();
    all.sort();
    let mut out: Vec<(Instant, Instant)> = Vec::new();
    for (a, b) in all {
        match out.last_mut() {
            Some(last) if a <= last.1 => last.1 = last.1.max(b),
            _ => out.push((a, b)),
        }
    }
    out
}

/// The parts of `intervals` inside [from, to).
fn clip(intervals: &[(Instant, Instant)], from: Instant, to: Instant) -> Vec<(Instant, Instant)> {
    intervals
        .iter()
        .map(|&(a, b)| (a.max(from), b.min(to)))
        .filter(|(a, b)| a < b)
        .collect()
}

/// Whether [a, b] overlaps one of the sorted, disjoint `pauses`.
fn touches(pauses: &[(Instant, Instant)], a: Instant, b: Instant) -> bool {
    // The first pause ending after a.
    let k = pauses.partition_point(|p| p.1 <= a);
    pauses.get(k).is_some_and(|p| p.0 < b)
}

fn state_name(s: i8) -> &'static str {
    match s {
        CollisionStatus::CLEAR => "CLEAR",
        CollisionStatus::WARNING => "WARNING",
        CollisionStatus::COLLISION => "COLLISION",
        CollisionStatus::FAULT => "FAULT",
        _ => "?",
    }
}

/// Frames split by whether a machine pause touched them: the count of touched ones, the sorted
/// latencies and processing times of the others.
#[derive(Default)]
struct Split {
    touched: usize,
    lat: Vec<Duration>,
    processing: Vec<Duration>,
    /// The others, to show the slowest.
    frames: Vec<Untouched>,
}

/// A frame no pause touched.
#[derive(Clone)]
struct Untouched {
    processing: Duration,
    latency: Duration,
    seq: i64,
    state: i8,
    /// [its utime (or arrival) on this clock, its status's arrival].
    window: (Instant, Instant),
}

#[derive(Default)]
struct Seen {
    /// (utime, seq, arrival, arrival wall clock - utime in µs) of every frame.
    frames: Vec<(i64, i64, Instant, i64)>,
    /// (source_utime, state, arrival, processing_us, utime) of every status.
    statuses: Vec<(i64, i8, Instant, i32, i64)>,
    /// (arrival, fault reason) of every FAULT status.
    faults: Vec<(Instant, String)>,
    undecodable: usize,
    heartbeats: usize,
}

/// `p`-th percentile (nearest rank) of sorted values.
fn percentile(sorted: &[Duration], p: f64) -> Duration {
    let k = ((p / 100.0) * sorted.len() as f64).ceil() as usize;
    sorted[k.clamp(1, sorted.len()) - 1]
}

fn ms(d: Duration) -> String {
    format!("{:.2} ms", d.as_secs_f64() * 1e3)
}

fn run(args: &Args) -> Result<(), String> {
    let url = lcm::udpm::test_url();
    let dir = std::env::temp_dir().join(format!("lhd-latency-{}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let lcm = Lcm::new(Some(&url)).map_err(|e| format!("LCM {url}: {e}"))?;
    let seen = Rc::new(RefCell::new(Seen::default()));
    let s = seen.clone();
    let frames = lcm
        .subscribe(LIDAR_POINTS, move |m| {
            let at = Instant::now();
            let wall = now_utime();
            // utime and seq are the first fields after the 8-byte fingerprint: read them without
            // decoding the 1.3 MB message, so a status arriving meanwhile is not delayed.
            let field = |k: usize| {
                m.data
                    .get(8 + 8 * k..16 + 8 * k)
                    .and_then(|b| b.try_into().ok())
                    .map(i64::from_be_bytes)
            };
            let mut s = s.borrow_mut();
            match (field(0), field(1)) {
                (Some(utime), Some(seq)) => s.frames.push((utime, seq, at, wall - utime)),
                _ => s.undecodable += 1,
            }
        })
        .map_err(|e| e.to_string())?;
    frames.set_queue_capacity(100).map_err(|e| e.to_string())?;
    let s = seen.clone();
    let _statuses = lcm
        .subscribe(TUNNEL_COLLISION, move |m| {
            let at = Instant::now();
            let mut s = s.borrow_mut();
            match CollisionStatus::decode(m.data) {
                Ok(st) => {
                    if st.state == CollisionStatus::FAULT {
                        s.faults.push((at, st.fault_reason.clone()));
                    }
                    s.statuses
                        .push((st.source_utime, st.state, at, st.processing_us, st.utime));
                }
                Err(_) => s.undecodable += 1,
            }
        })
        .map_err(|e| e.to_string())?;
    let s = seen.clone();
    let _hb = lcm
        .subscribe("HEARTBEAT_TUNNEL_DETECTOR", move |_| {
            s.borrow_mut().heartbeats += 1
        })
        .map_err(|e| e.to_string())?;

    println!(
        "latency bench: mode {}{}, url {url}, warm-up {} s, measuring {} s; load average {}",
        args.mode,
        if args.detector_fifo {
            ", tunnel-detector and this listener at SCHED_FIFO 1"
        } else {
            ""
        },
        args.warmup,
        args.seconds,
        load_average()
    );
    let monitor = PauseMonitor::start(args.pause_threshold, args.monitor_fifo);
    if args.detector_fifo {
        // This listener too, so that its own scheduling does not shift the arrivals; children
        // (and threads) started from now on get the default policy back (`-R`).
        let pid = std::process::id().to_string();
        let ok = Command::new("chrt")
            .args(["-f", "-R", "-p", "1", &pid])
            .stdout(Stdio::null())
            .status()
            .is_ok_and(|st| st.success());
        if !ok {
            return Err("--detector-policy fifo: chrt on this listener failed".into());
        }
    }
    let mut procs = Procs(Vec::new());
    let mode = format!("tunnel.mode={}", args.mode);
    procs.spawn(
        "tunnel-detector",
        &["--lcm-url", &url, "--set", &mode],
        &dir,
        args.detector_fifo,
    )?;
    let t = Instant::now();
    while seen.borrow().heartbeats == 0 {
        procs.check_running()?;
        if t.elapsed() > Duration::from_secs(30) {
            return Err("no heartbeat from tunnel-detector within 30 s".into());
        }
        lcm.handle_timeout(Duration::from_millis(50))
            .map_err(|e| e.to_string())?;
    }
    let scenario: Vec<&str> = match &args.scenario {
        Some(f) => vec!["--scenario", f],
        None => Vec::new(),
    };
    if args.mode == "kinematic" {
        let angle_args = [&["--lcm-url", url.as_str()][..], &scenario].concat();
        procs.spawn("angle-publisher", &angle_args, &dir, false)?;
    }
    let mut lidar_args = vec!["--lcm-url".to_string(), url.clone()];
    lidar_args.extend(scenario.iter().map(|s| s.to_string()));
    for kv in &args.lidar_set {
        lidar_args.push("--set".into());
        lidar_args.push(kv.clone());
    }
    let lidar_args: Vec<&str> = lidar_args.iter().map(String::as_str).collect();
    procs.spawn("lidar-publisher", &lidar_args, &dir, false)?;

    let start = Instant::now();
    let measure_from = start + Duration::from_secs_f64(args.warmup);
    let measure_to = measure_from + Duration::from_secs_f64(args.seconds);
    let mut last_check = Instant::now();
    let mut cpu_from = None;
    while Instant::now() < measure_to {
        lcm.handle_timeout(Duration::from_millis(50))
            .map_err(|e| e.to_string())?;
        if cpu_from.is_none() && Instant::now() >= measure_from {
            cpu_from = Some((Instant::now(), procs.usage(), machine_cpu()));
        }
        if last_check.elapsed() > Duration::from_secs(1) {
            procs.check_running()?;
            last_check = Instant::now();
        }
    }
    let cpu_to = (Instant::now(), procs.usage(), machine_cpu());
    let load_end = load_average();
    // The publisher stops; the last frames' statuses may still come.
    procs.stop("lidar-publisher");
    let drain = Instant::now();
    while drain.elapsed() < Duration::from_millis(500) {
        lcm.handle_timeout(Duration::from_millis(50))
            .map_err(|e| e.to_string())?;
    }
    let stalls = monitor.finish();
    procs.stop("angle-publisher");
    procs.stop("tunnel-detector");

    let seen = seen.borrow();
    let window: Vec<_> = seen
        .frames
        .iter()
        .filter(|f| f.2 >= measure_from && f.2 < measure_to)
        .collect();
    let status_of: HashMap<i64, (i8, Instant, i32, i64)> = seen
        .statuses
        .iter()
        .filter(|s| s.0 != 0)
        .map(|s| (s.0, (s.1, s.2, s.3, s.4)))
        .collect();
    // From the frame's stamp (the instant the publisher publishes it) to the status's stamp (its
    // publication by the detector): both from this machine's clock, no listener in between.
    let mut stamp_to_stamp = Vec::new();
    let mut lat = Vec::new();
    let mut processing = Vec::new();
    let mut rest = Vec::new();
    let mut missed = 0usize;
    let mut early = 0usize;
    let mut states: HashMap<i8, usize> = HashMap::new();
    let lates: Vec<Vec<(Instant, Instant)>> = stalls.iter().map(|s| s.late.clone()).collect();
    let pauses = intersect_all(&lates);
    // The frames a machine pause touched, and the others' figures, for two windows: [0] from
    // the frame's arrival here (the latency's own span), [1] from its publication (its utime on
    // this clock: the detector may have the frame before this listener does, and a pause while
    // the frame travels or is decoded delays the detector too).
    // [2]: the same wider window, against a stall of ANY monitor thread (one CPU not running
    // this program's highest-priority thread: a vCPU the host did not run, or kernel work).
    let any_stall = union_all(&lates);
    let mut split: [Split; 3] = Default::default();
    for f in &window {
        match status_of.get(&f.0) {
            Some(&(state, at, proc_us, status_utime)) => {
                stamp_to_stamp.push(Duration::from_micros((status_utime - f.0).max(0) as u64));
                *states.entry(state).or_default() += 1;
                if at < f.2 {
                    early += 1;
                }
                let l = at.saturating_duration_since(f.2);
                let p = Duration::from_micros(proc_us.max(0) as u64);
                lat.push(l);
                processing.push(p);
                rest.push(l.saturating_sub(p));
                // The frame's publication stamp on this clock: its arrival less its lateness.
                let stamp_at =
                    f.2.checked_sub(Duration::from_micros(f.3.max(0) as u64))
                        .unwrap_or(f.2);
                let windows = [
                    (f.2, &pauses),
                    (stamp_at.min(f.2), &pauses),
                    (stamp_at.min(f.2), &any_stall),
                ];
                for (sp, (from, against)) in split.iter_mut().zip(windows) {
                    if touches(against, from, at.max(f.2)) {
                        sp.touched += 1;
                    } else {
                        sp.lat.push(l);
                        sp.processing.push(p);
                        sp.frames.push(Untouched {
                            processing: p,
                            latency: l,
                            seq: f.1,
                            state,
                            window: (from, at.max(f.2)),
                        });
                    }
                }
            }
            None => missed += 1,
        }
    }
    lat.sort();
    processing.sort();
    rest.sort();
    for sp in &mut split {
        sp.lat.sort();
        sp.processing.sort();
    }
    stamp_to_stamp.sort();
    let n = window.len();
    let span = match (window.first(), window.last()) {
        (Some(a), Some(b)) if n > 1 => b.2.duration_since(a.2).as_secs_f64(),
        _ => 0.0,
    };
    let rate = if span > 0.0 {
        (n - 1) as f64 / span
    } else {
        0.0
    };
    let seq_gaps: i64 = window
        .windows(2)
        .map(|w| (w[1].1 - w[0].1 - 1).max(0))
        .sum();
    let mut lateness: Vec<i64> = window.iter().map(|f| f.3).collect();
    lateness.sort();
    let statuses_in_window = seen
        .statuses
        .iter()
        .filter(|s| s.2 >= measure_from && s.2 < measure_to + Duration::from_millis(500))
        .count();
    let fault_no_frame = seen
        .statuses
        .iter()
        .filter(|s| s.0 == 0 && s.2 >= measure_from && s.2 < measure_to)
        .count();

    println!("frames received in the window: {n} ({rate:.2} Hz)");
    println!(
        "publisher seq gaps (scans skipped or lost): {seq_gaps}; frame arrival minus its utime: median {} µs, max {} µs",
        lateness.get(lateness.len() / 2).copied().unwrap_or(0),
        lateness.last().copied().unwrap_or(0)
    );
    println!(
        "statuses: {statuses_in_window} (states of matched ones: {})",
        [
            (CollisionStatus::CLEAR, "CLEAR"),
            (CollisionStatus::WARNING, "WARNING"),
            (CollisionStatus::COLLISION, "COLLISION"),
            (CollisionStatus::FAULT, "FAULT"),
        ]
        .iter()
        .map(|(k, name)| format!("{name} {}", states.get(k).copied().unwrap_or(0)))
        .collect::<Vec<_>>()
        .join(", ")
    );
    println!(
        "frames without a status: {missed}; statuses without a frame (FAULT while silent): {fault_no_frame}; undecodable: {}",
        seen.undecodable
    );
    let mut reasons: Vec<(String, usize)> = Vec::new();
    for (at, why) in &seen.faults {
        if *at >= measure_from && *at < measure_to {
            // The reason without its numbers, to group like faults.
            let key: String = why
                .chars()
                .map(|c| {
                    if c.is_ascii_digit() || c == '.' {
                        '#'
                    } else {
                        c
                    }
                })
                .collect();
            match reasons.iter_mut().find(|r| r.0 == key) {
                Some(r) => r.1 += 1,
                None => reasons.push((key, 1)),
            }
        }
    }
    for (why, k) in &reasons {
        println!("  FAULT x{k}: {why}");
    }
    if lat.is_empty() {
        println!("no frame was matched to a status: no latency");
    } else {
        println!(
            "latency frame -> status ({} frames): p50 {}, p90 {}, p99 {}, max {}{}",
            lat.len(),
            ms(percentile(&lat, 50.0)),
            ms(percentile(&lat, 90.0)),
            ms(percentile(&lat, 99.0)),
            ms(*lat.last().unwrap_or(&Duration::ZERO)),
            if early > 0 {
                format!(" ({early} statuses arrived before their frame here: counted as 0)")
            } else {
                String::new()
            }
        );
    }
    let quartet = |v: &[Duration]| {
        format!(
            "p50 {}, p90 {}, p99 {}, max {}",
            ms(percentile(v, 50.0)),
            ms(percentile(v, 90.0)),
            ms(percentile(v, 99.0)),
            ms(*v.last().unwrap_or(&Duration::ZERO))
        )
    };
    if !processing.is_empty() {
        println!(
            "detector processing (processing_us, {} frames): {}",
            processing.len(),
            quartet(&processing)
        );
        println!(
            "latency minus processing (transport, decoding, scheduling): {}",
            quartet(&rest)
        );
        println!(
            "frame utime -> status utime (publisher's stamp to detector's stamp, same clock): {}",
            quartet(&stamp_to_stamp)
        );
    }
    let in_window = clip(&pauses, measure_from, measure_to);
    let total: Duration = in_window.iter().map(|p| p.1 - p.0).sum();
    let longest = in_window
        .iter()
        .map(|p| p.1 - p.0)
        .max()
        .unwrap_or_default();
    println!(
        "pause monitor ({} threads, 1 ms sleeps, late by > {}): {}",
        stalls.len(),
        ms(args.pause_threshold),
        stalls
            .iter()
            .map(|s| format!(
                "[{}: {} wake-ups, {} late in the window]",
                s.setup,
                s.wakes,
                clip(&s.late, measure_from, measure_to).len()
            ))
            .collect::<Vec<_>>()
            .join(" ")
    );
    println!(
        "machine pauses (every monitor thread stalled at once) in the window: {} ({:.2} /s; {} longer than 20 ms), total {} ({:.2} % of the window), longest {}",
        in_window.len(),
        in_window.len() as f64 / args.seconds.max(1e-9),
        in_window
            .iter()
            .filter(|p| p.1 - p.0 > Duration::from_millis(20))
            .count(),
        ms(total),
        100.0 * total.as_secs_f64() / args.seconds.max(1e-9),
        ms(longest)
    );
    let spans = [
        "[arrival, status arrival] overlaps a machine pause",
        "[utime, status arrival] overlaps a machine pause",
        "[utime, status arrival] overlaps a stall of any one monitor thread",
    ];
    for (sp, span) in split.iter().zip(spans) {
        if lat.is_empty() {
            break;
        }
        println!(
            "frames whose {span}: {} of {} ({:.1} %)",
            sp.touched,
            lat.len(),
            100.0 * sp.touched as f64 / lat.len() as f64
        );
        if !sp.lat.is_empty() {
            println!(
                "  the {} others: latency {}; detector processing {}",
                sp.lat.len(),
                quartet(&sp.lat),
                quartet(&sp.processing)
            );
        }
    }
    // The slowest frames outside the pauses (wider window): what the pauses do not explain.
    // The slowest frames outside the pauses (wider window): what the pauses do not explain,
    // with the stall time each monitor thread alone saw in the frame's window.
    let mut slow = split[1].frames.clone();
    slow.sort_by_key(|f| std::cmp::Reverse(f.processing));
    if !slow.is_empty() {
        println!(
            "  slowest of them (processing / latency, frame seq, state, stall of each monitor thread alone in [utime, status]): {}",
            slow.iter()
                .take(5)
                .map(|f| {
                    let (a, b) = f.window;
                    let alone: Vec<String> = lates
                        .iter()
                        .map(|v| ms(clip(v, a, b).iter().map(|x| x.1 - x.0).sum()))
                        .collect();
                    format!(
                        "{} / {} #{} {} [{}]",
                        ms(f.processing),
                        ms(f.latency),
                        f.seq,
                        state_name(f.state),
                        alone.join(", ")
                    )
                })
                .collect::<Vec<_>>()
                .join("; ")
        );
    }
    if let Some((t_from, from, machine_from)) = &cpu_from {
        let (t_from, from) = (*t_from, from);
        let wall = cpu_to.0.duration_since(t_from).as_secs_f64().max(1e-9);
        let mut ours = 0.0;
        let mut faults = Vec::new();
        let parts: Vec<String> = cpu_to
            .1
            .iter()
            .map(|(name, to)| {
                let before = from.iter().find(|f| &f.0 == name).and_then(|f| f.1);
                match (before, to) {
                    (Some(a), Some(b)) => {
                        let pct = 100.0 * b.0.saturating_sub(a.0).as_secs_f64() / wall;
                        ours += pct;
                        faults.push(format!("{name} {}", b.1.saturating_sub(a.1)));
                        format!("{name} {pct:.0} %")
                    }
                    _ => format!("{name} ?"),
                }
            })
            .collect();
        println!("CPU in the window (100 % = one core): {}", parts.join(", "));
        // A page fault costs about 2 us on this kind of VM: a program that gives its memory
        // back to the kernel after every frame pays that again for every page of the next one.
        println!(
            "minor page faults in the window ({} frames published): {}",
            window.len(),
            faults.join(", ")
        );
        if let (Some(a), Some(b)) = (machine_from, &cpu_to.2) {
            let hz = clock_ticks_per_second();
            let d = |i: usize| b[i].saturating_sub(a[i]) as f64 / hz;
            let pct = |x: f64| 100.0 * x / wall;
            // /proc/stat: user nice system idle iowait irq softirq steal.
            let busy: f64 = [0, 1, 2, 5, 6].iter().map(|&i| d(i)).sum();
            println!(
                "whole machine in the window (/proc/stat, 100 % = one core): busy {:.0} % (other programs than the above {:.0} %), idle {:.0} %, steal {:.0} %",
                pct(busy),
                (pct(busy) - ours).max(0.0),
                pct(d(3) + d(4)),
                pct(d(7))
            );
        }
    }
    println!("load average at the end: {load_end}");
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

fn main() {
    let args = match parse_args() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("latency: {e}");
            std::process::exit(2);
        }
    };
    if let Err(e) = run(&args) {
        eprintln!("latency: error: {e}");
        std::process::exit(1);
    }
}
