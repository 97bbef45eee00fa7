//! LCM over real UDP multicast on loopback (`ttl=0`), each test on its own port: the wrapper
//! between instances, large messages with a large receive buffer, and `lcm-example` as
//! separate processes.

use std::cell::RefCell;
use std::io::{BufRead, BufReader};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::rc::Rc;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use lcm::Lcm;
use lcm::udpm::{self, UdpmUrl};

/// The payload of message `seq` of `size` bytes: recognisable and different per message.
fn payload(seq: u32, size: usize) -> Vec<u8> {
    let mut data: Vec<u8> = (0..size)
        .map(|i| (i as u32).wrapping_mul(31).wrapping_add(seq) as u8)
        .collect();
    data[..4].copy_from_slice(&seq.to_be_bytes());
    data
}

/// Dispatches on `lcm` until `done` holds or `limit` passes.
fn handle_until(lcm: &Lcm, limit: Duration, mut done: impl FnMut() -> bool) {
    let start = Instant::now();
    while !done() && start.elapsed() < limit {
        lcm.handle_timeout(Duration::from_millis(50)).unwrap();
    }
}

#[test]
fn one_instance_publishes_another_receives() {
    let url = udpm::test_url();
    let subscriber = Lcm::new(Some(&url)).unwrap();
    type Log = Vec<(String, Vec<u8>)>;
    let got: Rc<RefCell<Log>> = Rc::default();
    let sink = got.clone();
    let _sub = subscriber
        .subscribe("LOOP_.*", move |m| {
            sink.borrow_mut()
                .push((m.channel.to_owned(), m.data.to_vec()))
        })
        .unwrap();

    let publisher = Lcm::new(Some(&url)).unwrap();
    let sent: Vec<(String, Vec<u8>)> = (0..10)
        .map(|i| (format!("LOOP_{}", i % 3), payload(i, 100 + i as usize)))
        .collect();
    for (ch, data) in &sent {
        publisher.publish(ch, data).unwrap();
    }
    publisher.publish("IGNORED", b"not for us").unwrap();
    handle_until(&subscriber, Duration::from_secs(20), || {
        got.borrow().len() >= sent.len()
    });
    // Allow a stray late message to show up before comparing.
    subscriber
        .handle_timeout(Duration::from_millis(100))
        .unwrap();
    assert_eq!(*got.borrow(), sent);
}

#[test]
fn large_messages_at_10_hz_for_3_s_arrive_complete() {
    const SIZE: usize = 1_400_000;
    const COUNT: u32 = 30;
    let url = UdpmUrl::new(udpm::DEFAULT_GROUP, udpm::free_port())
        .with_recv_buf_size(udpm::LARGE_RECV_BUF)
        .to_string();
    let kernel = udpm::check_receive_buffer(udpm::LARGE_RECV_BUF);

    let subscriber = Lcm::new(Some(&url)).unwrap();
    let received: Rc<RefCell<Vec<u32>>> = Rc::default();
    let corrupt = Rc::new(std::cell::Cell::new(0));
    let (r, c) = (received.clone(), corrupt.clone());
    let _sub = subscriber
        .subscribe("CLOUD", move |m| {
            let seq = m
                .data
                .get(..4)
                .map(|b| u32::from_be_bytes([b[0], b[1], b[2], b[3]]));
            match seq {
                Some(seq) if m.data == payload(seq, SIZE) => r.borrow_mut().push(seq),
                _ => c.set(c.get() + 1),
            }
        })
        .unwrap();

    // The publisher runs on its own thread with its own instance (`Lcm` is not `Send`).
    let pub_url = url.clone();
    let publisher = std::thread::spawn(move || {
        let lcm = Lcm::new(Some(&pub_url)).unwrap();
        let start = Instant::now();
        for seq in 0..COUNT {
            let due = start + Duration::from_millis(100) * seq;
            if let Some(wait) = due.checked_duration_since(Instant::now()) {
                std::thread::sleep(wait);
            }
            lcm.publish("CLOUD", &payload(seq, SIZE)).unwrap();
        }
        start.elapsed()
    });

    let start = Instant::now();
    handle_until(&subscriber, Duration::from_secs(60), || {
        received.borrow().len() + corrupt.get() >= COUNT as usize
    });
    let publish_time = publisher.join().unwrap();
    // Pick up anything still in flight.
    while subscriber
        .handle_timeout(Duration::from_millis(300))
        .unwrap()
    {}

    assert_eq!(corrupt.get(), 0, "corrupt messages");
    assert_eq!(
        *received.borrow(),
        (0..COUNT).collect::<Vec<_>>(),
        "{} of {COUNT} 1.4 MB messages arrived in {:?} (published in {publish_time:?}); \
         kernel receive-buffer check: {}",
        received.borrow().len(),
        start.elapsed(),
        kernel.as_deref().unwrap_or("ok"),
    );
    assert!(
        publish_time >= Duration::from_millis(2900),
        "publisher ran at more than 10 Hz: {publish_time:?}"
    );
}

/// A child process whose stdout lines arrive on a channel.
struct Program {
    child: Child,
    lines: mpsc::Receiver<String>,
}

impl Program {
    fn spawn(cmd: &mut Command) -> Program {
        let mut child = cmd
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("spawning lcm-example");
        let stdout = child.stdout.take().unwrap();
        let (tx, lines) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        Program { child, lines }
    }

    /// Waits for a line starting with `prefix`; panics after `limit`.
    fn wait_for_line(&self, prefix: &str, limit: Duration) -> String {
        let deadline = Instant::now() + limit;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.lines.recv_timeout(left) {
                Ok(line) if line.starts_with(prefix) => return line,
                Ok(_) => {}
                Err(e) => panic!("no line starting with {prefix:?} within {limit:?}: {e}"),
            }
        }
    }

    /// Waits for the exit; kills the process and panics after `limit`. Returns the status and
    /// every stdout line not consumed yet.
    fn finish(mut self, limit: Duration) -> (ExitStatus, Vec<String>) {
        let deadline = Instant::now() + limit;
        let status = loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                break status;
            }
            if Instant::now() > deadline {
                let _ = self.child.kill();
                let _ = self.child.wait();
                panic!("lcm-example did not exit within {limit:?}");
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        let mut rest = Vec::new();
        // The reader thread ends at EOF, which follows the exit.
        while let Ok(line) = self.lines.recv_timeout(Duration::from_secs(5)) {
            rest.push(line);
        }
        (status, rest)
    }
}

impl Drop for Program {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

#[test]
fn lcm_example_publisher_and_listener_as_processes() {
    let exe = lhd_system_tests::bin("lcm-example");
    let url = udpm::test_url();

    // The listener takes its URL from LCM_DEFAULT_URL, the publisher from --lcm-url.
    let listener = Program::spawn(
        Command::new(&exe)
            .env("LCM_DEFAULT_URL", &url)
            .args(["listen", "--channel-regex", "EXAMPLE.*", "--count", "20"])
            .args(["--idle-timeout", "30"]),
    );
    let ready = listener.wait_for_line("listening", Duration::from_secs(30));
    assert_eq!(ready, format!("listening to /EXAMPLE.*/ via {url}"));

    let publisher = Program::spawn(Command::new(&exe).args(["--lcm-url", &url]).args([
        "publish",
        "--channel",
        "EXAMPLE_PROC",
        "--rate",
        "40",
        "--count",
        "20",
        "--size",
        "200000",
    ]));
    let (pub_status, pub_out) = publisher.finish(Duration::from_secs(60));
    assert!(pub_status.success(), "publisher failed: {pub_out:?}");
    assert_eq!(
        pub_out
            .last()
            .map(|l| l.starts_with("published 20 messages")),
        Some(true)
    );

    let (status, out) = listener.finish(Duration::from_secs(60));
    assert!(status.success(), "listener failed: {out:?}");
    let messages: Vec<&String> = out
        .iter()
        .filter(|l| l.starts_with("EXAMPLE_PROC "))
        .collect();
    assert_eq!(messages.len(), 20, "{out:?}");
    for (seq, line) in messages.iter().enumerate() {
        assert!(
            line.starts_with(&format!("EXAMPLE_PROC  200000 bytes  seq {seq}  rate ")),
            "{line}"
        );
    }
    assert_eq!(
        out.last().map(String::as_str),
        Some("summary EXAMPLE_PROC: received 20 missed 0 corrupt 0")
    );
}

#[test]
fn lcm_example_rejects_bad_input_without_touching_the_network() {
    let exe = lhd_system_tests::bin("lcm-example");
    for args in [
        &["--lcm-url", "nosuch://x", "listen"][..],
        &["publish", "--rate", "0"],
        &["publish", "--size", "3"],
        &["listen", "--idle-timeout=-1"],
    ] {
        let out = Command::new(&exe).args(args).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        // Usage errors (README's exit-status table), from clap or the program itself.
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains("error: "), "{args:?}: {err}");
    }
}

#[test]
fn lcm_example_stops_cleanly_on_sigint_with_a_summary() {
    let exe = lhd_system_tests::bin("lcm-example");
    let url = udpm::test_url();
    let listener = Program::spawn(Command::new(&exe).args(["--lcm-url", &url, "listen"]));
    listener.wait_for_line("listening", Duration::from_secs(30));
    let publisher = Program::spawn(Command::new(&exe).args(["--lcm-url", &url]).args([
        "publish",
        "--channel",
        "TICK",
        "--rate",
        "20",
        "--size",
        "64",
    ]));
    // The listener prints one line per message: wait for three, then interrupt both.
    for _ in 0..3 {
        listener.wait_for_line("TICK ", Duration::from_secs(30));
    }
    for p in [&publisher, &listener] {
        let ok = Command::new("kill")
            .args(["-INT", &p.child.id().to_string()])
            .status()
            .unwrap();
        assert!(ok.success());
    }
    let (status, out) = publisher.finish(Duration::from_secs(30));
    assert!(status.success(), "publisher: {status:?} {out:?}");
    assert!(
        out.last().is_some_and(|l| l.starts_with("published ")),
        "{out:?}"
    );
    let (status, out) = listener.finish(Duration::from_secs(30));
    assert!(status.success(), "listener: {status:?} {out:?}");
    let summary = out.last().expect("a summary line");
    assert!(summary.starts_with("summary TICK: received "), "{summary}");
    assert!(summary.ends_with(" missed 0 corrupt 0"), "{summary}");
}
