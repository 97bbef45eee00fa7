//! `Lcm::fileno` in a poll(2) loop, the use it exists for.
#![allow(unsafe_code)] // poll(2) through libc; the lcm crate is allowed unsafe code

use std::cell::RefCell;
use std::rc::Rc;
use std::time::{Duration, Instant};

use lcm::{Lcm, udpm};

/// Whether `fd` is readable within `timeout`.
fn readable(fd: i32, timeout: Duration) -> bool {
    let mut pfd = libc::pollfd {
        fd,
        events: libc::POLLIN,
        revents: 0,
    };
    let millis = timeout.as_millis().min(i32::MAX as u128) as i32;
    // SAFETY: one valid pollfd for the duration of the call.
    let n = unsafe { libc::poll(&mut pfd, 1, millis) };
    assert!(n >= 0, "poll failed: {}", std::io::Error::last_os_error());
    n == 1 && pfd.revents & libc::POLLIN != 0
}

fn check_poll_loop(url: &str) {
    let lcm = Lcm::new(Some(url)).unwrap();
    let got: Rc<RefCell<Vec<Vec<u8>>>> = Rc::default();
    let sink = got.clone();
    let _sub = lcm
        .subscribe("POLL", move |m| sink.borrow_mut().push(m.data.to_vec()))
        .unwrap();
    let fd = lcm.fileno();
    assert!(fd >= 0, "{url}: fileno {fd}");
    assert!(
        !readable(fd, Duration::ZERO),
        "{url}: readable before any message"
    );

    lcm.publish("POLL", b"ping").unwrap();
    let start = Instant::now();
    while got.borrow().is_empty() {
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "{url}: nothing arrived"
        );
        if readable(fd, Duration::from_millis(100)) {
            lcm.handle().unwrap(); // does not block: the descriptor said a message waits
        }
    }
    assert_eq!(*got.borrow(), [b"ping".to_vec()]);
}

#[test]
fn fileno_signals_waiting_messages_on_udpm() {
    check_poll_loop(&udpm::test_url());
}

#[test]
fn fileno_signals_waiting_messages_on_memq() {
    check_poll_loop("memq://");
}
