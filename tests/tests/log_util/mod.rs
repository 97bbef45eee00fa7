//! Helpers shared by the log tests (`log_*.rs`): processes that are stopped when a test ends, a
//! subscriber thread that records what arrives, payloads, and readiness checks.
#![allow(dead_code)] // each test file uses a part

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Output, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, mpsc};
use std::time::{Duration, Instant};

use lcm::Lcm;
use lcm_log::{Event, LogReader, LogWriter};

/// A child process killed (if still running) when dropped. Its stdout and stderr go to files
/// (a pipe nobody reads could fill up and block it).
pub struct Proc {
    pub child: Option<Child>,
    pub name: String,
    out: tempfile::NamedTempFile,
    err: tempfile::NamedTempFile,
}

impl Proc {
    pub fn spawn(cmd: &mut Command, name: &str) -> Proc {
        let out = tempfile::NamedTempFile::new().expect("stdout file");
        let err = tempfile::NamedTempFile::new().expect("stderr file");
        let child = cmd
            .stdin(Stdio::null())
            .stdout(out.reopen().expect("stdout file"))
            .stderr(err.reopen().expect("stderr file"))
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {name}: {e}"));
        Proc {
            child: Some(child),
            name: name.to_owned(),
            out,
            err,
        }
    }

    pub fn pid(&self) -> u32 {
        self.child.as_ref().expect("running").id()
    }

    /// Whether it is still running.
    pub fn running(&mut self) -> bool {
        self.child
            .as_mut()
            .is_some_and(|c| c.try_wait().ok().flatten().is_none())
    }

    /// What it wrote to stderr so far.
    pub fn stderr_so_far(&self) -> String {
        std::fs::read_to_string(self.err.path()).unwrap_or_default()
    }

    /// Sends a signal by name (`INT`, `TERM`).
    pub fn signal(&self, sig: &str) {
        use nix::sys::signal::{Signal, kill};
        let sig = match sig {
            "INT" => Signal::SIGINT,
            "TERM" => Signal::SIGTERM,
            other => panic!("signal {other} not used by the tests"),
        };
        let pid = nix::unistd::Pid::from_raw(self.pid() as i32);
        kill(pid, sig).unwrap_or_else(|e| panic!("kill({pid}, {sig}): {e}"));
    }

    fn output(&self, status: ExitStatus) -> Output {
        Output {
            status,
            stdout: std::fs::read(self.out.path()).unwrap_or_default(),
            stderr: std::fs::read(self.err.path()).unwrap_or_default(),
        }
    }

    /// Waits for the process to exit (at most `limit`), returning its output.
    pub fn wait(mut self, limit: Duration) -> Output {
        let mut child = self.child.take().expect("running");
        let start = Instant::now();
        loop {
            if let Some(st) = child.try_wait().expect("try_wait") {
                return self.output(st);
            }
            if start.elapsed() > limit {
                let _ = child.kill();
                let st = child.wait().expect("wait");
                panic!(
                    "{} did not exit within {limit:?}; stderr:\n{}",
                    self.name,
                    stderr(&self.output(st))
                );
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// SIGINT, then wait.
    pub fn interrupt(self, limit: Duration) -> Output {
        self.signal("INT");
        self.wait(limit)
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Some(c) = &mut self.child {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

pub fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

pub fn assert_success(o: &Output, what: &str) {
    assert!(
        o.status.success(),
        "{what} failed ({:?}); stderr:\n{}",
        o.status,
        stderr(o)
    );
}

pub fn status_code(s: ExitStatus) -> Option<i32> {
    s.code()
}

/// One message as the collector saw it.
#[derive(Debug, Clone)]
pub struct Got {
    pub channel: String,
    pub data: Vec<u8>,
    pub at: Instant,
}

/// A thread with its own `Lcm` that records every message on `regex` until stopped.
pub struct Collector {
    got: Arc<Mutex<Vec<Got>>>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Collector {
    /// Starts and returns once subscribed.
    pub fn start(url: &str, regex: &str) -> Collector {
        let got: Arc<Mutex<Vec<Got>>> = Arc::default();
        let stop = Arc::new(AtomicBool::new(false));
        let (ready_tx, ready_rx) = mpsc::channel();
        let (g, s, url, regex) = (got.clone(), stop.clone(), url.to_owned(), regex.to_owned());
        let thread = std::thread::spawn(move || {
            let lcm = Lcm::new(Some(&url)).expect("collector's Lcm");
            let sink = g.clone();
            let sub = lcm
                .subscribe(&regex, move |m| {
                    let at = Instant::now();
                    sink.lock().unwrap().push(Got {
                        channel: m.channel.to_owned(),
                        data: m.data.to_vec(),
                        at,
                    })
                })
                .expect("subscribe");
            sub.set_queue_capacity(10_000).expect("queue capacity");
            ready_tx.send(()).expect("ready");
            while !s.load(Ordering::SeqCst) {
                lcm.handle_timeout(Duration::from_millis(20))
                    .expect("handle");
            }
        });
        ready_rx
            .recv_timeout(Duration::from_secs(10))
            .expect("collector subscribed");
        Collector {
            got,
            stop,
            thread: Some(thread),
        }
    }

    pub fn count(&self) -> usize {
        self.got.lock().unwrap().len()
    }

    pub fn snapshot(&self) -> Vec<Got> {
        self.got.lock().unwrap().clone()
    }

    /// Waits until `n` messages arrived or `limit` passed.
    pub fn wait_for(&self, n: usize, limit: Duration) -> bool {
        let start = Instant::now();
        while self.count() < n {
            if start.elapsed() > limit {
                return false;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        true
    }

    /// Waits until nothing new arrived for `quiet`.
    pub fn wait_quiet(&self, quiet: Duration, limit: Duration) {
        let start = Instant::now();
        let mut last = self.count();
        let mut since = Instant::now();
        while start.elapsed() < limit {
            std::thread::sleep(Duration::from_millis(20));
            let n = self.count();
            if n != last {
                last = n;
                since = Instant::now();
            } else if since.elapsed() >= quiet {
                return;
            }
        }
    }

    /// Stops and returns everything received.
    pub fn finish(mut self) -> Vec<Got> {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            t.join().expect("collector thread");
        }
        self.snapshot()
    }
}

impl Drop for Collector {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The payload of message `i` of `size` bytes: recognisable, different per message.
pub fn payload(i: u32, size: usize) -> Vec<u8> {
    let mut d: Vec<u8> = (0..size.max(4))
        .map(|k| {
            (k as u32)
                .wrapping_mul(2_654_435_761)
                .wrapping_add(i)
                .rotate_left(7) as u8
        })
        .collect();
    d[..4].copy_from_slice(&i.to_be_bytes());
    d
}

/// Reads a whole log: events and the number of skipped regions.
pub fn read_log(path: &Path) -> (Vec<Event>, usize) {
    let mut r = LogReader::open(path).expect("open log");
    let events: Vec<Event> = r.by_ref().collect::<Result<_, _>>().expect("read log");
    let skipped = r.skipped().len();
    (events, skipped)
}

/// Writes a log of `(timestamp_us, channel, data)`.
pub fn write_log(path: &Path, events: &[(i64, String, Vec<u8>)]) {
    let mut w = LogWriter::create(path, false).expect("create log");
    for (t, ch, d) in events {
        w.write(*t, ch, d).expect("write");
    }
    w.sync().expect("sync");
}

/// Starts Debian's `lcm-logger` on `url` into `file` and returns once it records (probe
/// messages on `LOGGER_PROBE` until the file grows; it flushes every 100 ms).
pub fn start_lcm_logger(url: &str, file: &Path) -> Proc {
    let p = Proc::spawn(
        Command::new("lcm-logger")
            .arg(format!("--lcm-url={url}"))
            .arg("--quiet")
            .arg(file),
        "lcm-logger",
    );
    let lcm = Lcm::new(Some(url)).expect("probe Lcm");
    let start = Instant::now();
    loop {
        lcm.publish("LOGGER_PROBE", b"probe").expect("probe");
        std::thread::sleep(Duration::from_millis(50));
        if std::fs::metadata(file).map(|m| m.len()).unwrap_or(0) > 0 {
            return p;
        }
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "lcm-logger did not start recording"
        );
    }
}

/// `lhd-logger --lcm-url URL ARGS...`.
pub fn lhd_logger_cmd(url: &str, args: &[&str]) -> Command {
    let mut c = Command::new(lhd_system_tests::bin("lhd-logger"));
    c.arg("--lcm-url").arg(url).args(args);
    c
}

/// Starts `cmd` (an `lhd-logger`, possibly wrapped) and returns once it is subscribed (its first
/// heartbeat, on `HEARTBEAT_LOGGER_<PID>`, arrived).
pub fn start_ready(url: &str, cmd: &mut Command) -> Proc {
    let mut p = Proc::spawn(cmd, "lhd-logger");
    let hb = Collector::start(url, "HEARTBEAT_LOGGER_[0-9]+");
    let start = Instant::now();
    // A wrapper (e.g. a shell setting a limit) execs the logger, so the pid is the logger's.
    let mine = format!("HEARTBEAT_LOGGER_{}", p.pid());
    while !hb.snapshot().iter().any(|g| g.channel == mine) {
        if !p.running() {
            panic!("lhd-logger exited early: {}", p.stderr_so_far());
        }
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "lhd-logger sent no heartbeat on {mine}"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    p
}

/// Starts our `lhd-logger` and returns once it is subscribed.
pub fn start_lhd_logger(url: &str, args: &[&str]) -> Proc {
    start_ready(url, &mut lhd_logger_cmd(url, args))
}

/// Decodes the heartbeats received so far.
pub fn heartbeats(c: &Collector) -> Vec<lhd_msgs::Heartbeat> {
    use lcm_codec::Message;
    c.snapshot()
        .iter()
        .filter_map(|g| lhd_msgs::Heartbeat::decode(&g.data).ok())
        .collect()
}

/// A heartbeat counter's value.
pub fn counter(hb: &lhd_msgs::Heartbeat, name: &str) -> Option<i64> {
    hb.counter_names
        .iter()
        .position(|n| n == name)
        .map(|i| hb.counter_values[i])
}

/// A temporary folder for one test.
pub fn tempdir() -> tempfile::TempDir {
    tempfile::tempdir().expect("tempdir")
}

pub fn file_in(d: &tempfile::TempDir, name: &str) -> PathBuf {
    d.path().join(name)
}
