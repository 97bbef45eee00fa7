//! Tests of the wrapper on real UDP multicast (loopback, `ttl=0`, a fresh port per test).

use std::cell::RefCell;
use std::rc::Rc;
use std::time::{Duration, Instant};

use lcm::udpm::{self, UdpmUrl};
use lcm::{Lcm, Subscription};

type Log = Rc<RefCell<Vec<u8>>>;

fn recorder(lcm: &Lcm, channel: &str) -> (Subscription, Log) {
    let log: Log = Rc::default();
    let sink = log.clone();
    let sub = lcm
        .subscribe(channel, move |m| sink.borrow_mut().push(m.data[0]))
        .unwrap();
    (sub, log)
}

/// Dispatches until `done` holds or `limit` passes.
fn handle_until(lcm: &Lcm, limit: Duration, mut done: impl FnMut() -> bool) {
    let start = Instant::now();
    while !done() && start.elapsed() < limit {
        lcm.handle_timeout(Duration::from_millis(50)).unwrap();
    }
}

#[test]
fn publish_and_receive_on_loopback() {
    let url = udpm::test_url();
    let lcm = Lcm::new(Some(&url)).unwrap();
    assert_eq!(lcm.url(), url);
    let (_sub, log) = recorder(&lcm, "HELLO");
    for i in 0..5 {
        lcm.publish("HELLO", &[i]).unwrap();
    }
    handle_until(&lcm, Duration::from_secs(10), || log.borrow().len() == 5);
    assert_eq!(*log.borrow(), [0, 1, 2, 3, 4]);
}

#[test]
fn queue_capacity_drops_what_does_not_fit() {
    let lcm = Lcm::new(Some(&udpm::test_url())).unwrap();
    let (small, small_log) = recorder(&lcm, "SMALL");
    small.set_queue_capacity(2).unwrap();
    let (_default, default_log) = recorder(&lcm, "DEFAULT");
    let (unlimited, unlimited_log) = recorder(&lcm, "UNLIMITED");
    unlimited.set_queue_capacity(0).unwrap();

    // Prime the receive path, then publish bursts without dispatching.
    lcm.publish("UNLIMITED", &[255]).unwrap();
    handle_until(&lcm, Duration::from_secs(10), || {
        unlimited_log.borrow().len() == 1
    });
    unlimited_log.borrow_mut().clear();
    for i in 0..50 {
        for ch in ["SMALL", "DEFAULT", "UNLIMITED"] {
            lcm.publish(ch, &[i]).unwrap();
        }
    }
    // Give liblcm's receive thread time to queue (or drop) all 150 datagrams before anything
    // is dispatched, then drain.
    std::thread::sleep(Duration::from_millis(1500));
    handle_until(&lcm, Duration::from_secs(20), || {
        unlimited_log.borrow().len() == 50
    });
    while lcm.handle_timeout(Duration::from_millis(200)).unwrap() {}

    assert_eq!(*unlimited_log.borrow(), (0..50).collect::<Vec<u8>>());
    // liblcm 1.3.1 keeps the oldest messages and drops new ones when a queue is full; it lets
    // one message more than the capacity through (a receive in flight).
    let small = small_log.borrow();
    assert!(
        small[..] == [0, 1] || small[..] == [0, 1, 2],
        "capacity 2 let {small:?} through"
    );
    let default = default_log.borrow();
    assert!(
        (30..=31).contains(&default.len()),
        "default capacity 30 let {} through",
        default.len()
    );
    assert_eq!(default[..30], (0..30).collect::<Vec<u8>>()[..]);
}

#[test]
fn url_helpers_build_urls_liblcm_accepts() {
    let url = UdpmUrl::new(udpm::DEFAULT_GROUP, udpm::free_port())
        .with_ttl(0)
        .with_recv_buf_size(udpm::LARGE_RECV_BUF);
    let lcm = Lcm::new(Some(&url.to_string())).unwrap();
    assert_eq!(lcm.url().parse::<UdpmUrl>(), Ok(url));
}
