//! Tests of the safe wrapper on liblcm's in-process `memq://` provider.

use std::cell::{Cell, RefCell};
use std::panic::{self, AssertUnwindSafe};
use std::rc::Rc;
use std::time::{Duration, Instant};

use lcm::{DecodeError, EncodeError, Error, Lcm, Message, ReceivedMessage, Subscription};

/// A hand-written message type for the typed API: `{ int64_t utime; string name; }`.
#[derive(Debug, Clone, PartialEq)]
struct Probe {
    utime: i64,
    name: String,
}

/// Another type with a different fingerprint: `{ int32_t x; }`.
#[derive(Debug, Clone, PartialEq)]
struct Other {
    x: i32,
}

fn take<'a>(data: &'a [u8], at: &mut usize, n: usize) -> Result<&'a [u8], DecodeError> {
    let available = data.len().saturating_sub(*at);
    if available < n {
        return Err(DecodeError::ShortBuffer {
            offset: *at,
            needed: n,
            available,
        });
    }
    let s = &data[*at..*at + n];
    *at += n;
    Ok(s)
}

fn check_fingerprint<M: Message>(data: &[u8], at: &mut usize) -> Result<(), DecodeError> {
    let got = u64::from_be_bytes(take(data, at, 8)?.try_into().unwrap());
    if got != M::FINGERPRINT {
        return Err(DecodeError::WrongFingerprint {
            type_name: M::TYPE_NAME,
            expected: M::FINGERPRINT,
            got,
        });
    }
    Ok(())
}

impl Message for Probe {
    const FINGERPRINT: u64 = 0xe602_2004_74eb_fe71;
    const TYPE_NAME: &'static str = "test.probe_t";

    fn encode(&self) -> Result<Vec<u8>, EncodeError> {
        if self.name.contains('\0') {
            return Err(EncodeError::Invalid {
                field: "name",
                reason: "string contains a NUL",
            });
        }
        let mut out = Self::FINGERPRINT.to_be_bytes().to_vec();
        out.extend(self.utime.to_be_bytes());
        out.extend((self.name.len() as i32 + 1).to_be_bytes());
        out.extend(self.name.as_bytes());
        out.push(0);
        Ok(out)
    }

    fn decode(data: &[u8]) -> Result<Self, DecodeError> {
        let mut at = 0;
        check_fingerprint::<Self>(data, &mut at)?;
        let utime = i64::from_be_bytes(take(data, &mut at, 8)?.try_into().unwrap());
        let len = i32::from_be_bytes(take(data, &mut at, 4)?.try_into().unwrap());
        if len < 1 || len as usize > data.len() - at {
            return Err(DecodeError::InvalidLength {
                field: "name",
                length: len.into(),
            });
        }
        let bytes = take(data, &mut at, len as usize)?;
        let (nul, text) = bytes.split_last().unwrap();
        if *nul != 0 {
            return Err(DecodeError::InvalidString {
                field: "name",
                reason: "no terminating NUL",
            });
        }
        let name = String::from_utf8(text.to_vec()).map_err(|_| DecodeError::InvalidString {
            field: "name",
            reason: "not UTF-8",
        })?;
        if at != data.len() {
            return Err(DecodeError::TrailingBytes {
                count: data.len() - at,
            });
        }
        Ok(Probe { utime, name })
    }
}

impl Message for Other {
    const FINGERPRINT: u64 = 0x0123_4567_89ab_cdef;
    const TYPE_NAME: &'static str = "test.other_t";

    fn encode(&self) -> Result<Vec<u8>, EncodeError> {
        let mut out = Self::FINGERPRINT.to_be_bytes().to_vec();
        out.extend(self.x.to_be_bytes());
        Ok(out)
    }

    fn decode(data: &[u8]) -> Result<Self, DecodeError> {
        let mut at = 0;
        check_fingerprint::<Self>(data, &mut at)?;
        let x = i32::from_be_bytes(take(data, &mut at, 4)?.try_into().unwrap());
        Ok(Other { x })
    }
}

fn memq() -> Lcm {
    Lcm::new(Some("memq://")).expect("memq:// is always available")
}

type Log = Rc<RefCell<Vec<(String, Vec<u8>)>>>;

/// Subscribes a handler that records (channel, data) of every message.
fn recorder(lcm: &Lcm, regex: &str) -> (Subscription, Log) {
    let log: Log = Rc::default();
    let sink = log.clone();
    let sub = lcm
        .subscribe(regex, move |m: &ReceivedMessage<'_>| {
            sink.borrow_mut()
                .push((m.channel.to_owned(), m.data.to_vec()))
        })
        .unwrap();
    (sub, log)
}

/// Handles until nothing is left (memq delivers synchronously, so zero timeout suffices).
fn drain(lcm: &Lcm) -> usize {
    let mut n = 0;
    while lcm.handle_timeout(Duration::from_millis(10)).unwrap() {
        n += 1;
        assert!(n < 10_000, "handle_timeout never ran dry");
    }
    n
}

fn channels(log: &Log) -> Vec<String> {
    log.borrow().iter().map(|(c, _)| c.clone()).collect()
}

#[test]
fn publish_then_subscribe_receives_exact_bytes() {
    let lcm = memq();
    assert_eq!(lcm.url(), "memq://");
    let (_sub, log) = recorder(&lcm, "EXAMPLE");
    let times = Rc::new(Cell::new(0_i64));
    let t = times.clone();
    let _sub2 = lcm
        .subscribe("EXAMPLE", move |m| t.set(m.recv_utime))
        .unwrap();
    let payload: Vec<u8> = (0..=255).collect();
    lcm.publish("EXAMPLE", &payload).unwrap();
    lcm.publish("EXAMPLE", b"").unwrap();
    assert!(lcm.handle_timeout(Duration::from_secs(1)).unwrap());
    assert_eq!(drain(&lcm), 1);
    assert_eq!(
        *log.borrow(),
        vec![
            ("EXAMPLE".to_owned(), payload),
            ("EXAMPLE".to_owned(), Vec::new())
        ]
    );
    // recv_utime is wall-clock microseconds: after 2020-01-01.
    assert!(times.get() > 1_577_836_800_000_000, "{}", times.get());
}

#[test]
fn handle_blocks_until_a_message_is_there() {
    let lcm = memq();
    let (_sub, log) = recorder(&lcm, "A");
    lcm.publish("A", b"1").unwrap();
    lcm.handle().unwrap();
    assert_eq!(channels(&log), ["A"]);
}

#[test]
fn regex_subscription_matches_whole_channel_names() {
    let lcm = memq();
    let (_sub, log) = recorder(&lcm, "POSE_.*");
    let (_all, all) = recorder(&lcm, ".*");
    for ch in ["POSE_1", "OTHER", "POSE_", "xPOSE_2", "POSE_LHD", "POSE"] {
        lcm.publish(ch, ch.as_bytes()).unwrap();
    }
    drain(&lcm);
    assert_eq!(channels(&log), ["POSE_1", "POSE_", "POSE_LHD"]);
    assert_eq!(all.borrow().len(), 6);
    for (ch, data) in log.borrow().iter() {
        assert_eq!(ch.as_bytes(), &data[..]);
    }
}

#[test]
fn typed_subscription_decodes_and_reports_foreign_data() {
    let lcm = memq();
    type Decoded = Vec<(String, Result<Probe, DecodeError>)>;
    let results: Rc<RefCell<Decoded>> = Rc::default();
    let sink = results.clone();
    let _sub = lcm
        .subscribe_msg::<Probe, _>("PROBE.*", move |ch, r, raw| {
            assert_eq!(ch, raw.channel);
            sink.borrow_mut().push((ch.to_owned(), r))
        })
        .unwrap();
    let probe = Probe {
        utime: 1_700_000_000_000_000,
        name: "bucket".into(),
    };
    lcm.publish_msg("PROBE", &probe).unwrap();
    lcm.publish_msg("PROBE_B", &Other { x: 7 }).unwrap();
    lcm.publish("PROBE_C", &[1, 2, 3]).unwrap();
    drain(&lcm);

    let results = results.borrow();
    assert_eq!(results.len(), 3);
    assert_eq!(results[0], ("PROBE".to_owned(), Ok(probe)));
    assert_eq!(
        results[1],
        (
            "PROBE_B".to_owned(),
            Err(DecodeError::WrongFingerprint {
                type_name: "test.probe_t",
                expected: Probe::FINGERPRINT,
                got: Other::FINGERPRINT,
            })
        )
    );
    assert!(
        matches!(results[2].1, Err(DecodeError::ShortBuffer { .. })),
        "{:?}",
        results[2]
    );
}

#[test]
fn typed_publish_reports_encode_errors() {
    let lcm = memq();
    let bad = Probe {
        utime: 0,
        name: "a\0b".into(),
    };
    match lcm.publish_msg("PROBE", &bad) {
        Err(Error::Encode { channel, source }) => {
            assert_eq!(channel, "PROBE");
            assert!(matches!(source, EncodeError::Invalid { field: "name", .. }));
        }
        other => panic!("expected an encode error, got {other:?}"),
    }
}

#[test]
fn dropping_a_subscription_unsubscribes() {
    let lcm = memq();
    let (sub, log) = recorder(&lcm, "A");
    let (_keep, kept) = recorder(&lcm, "A");
    lcm.publish("A", b"1").unwrap();
    drain(&lcm);
    drop(sub);
    lcm.publish("A", b"2").unwrap();
    drain(&lcm);
    assert_eq!(log.borrow().len(), 1);
    assert_eq!(kept.borrow().len(), 2);
}

#[test]
fn a_handler_may_drop_its_own_subscription() {
    let lcm = memq();
    // Two handlers on the same channel: the first drops itself on its first message. In
    // liblcm 1.3.1 an immediate lcm_unsubscribe here would corrupt the dispatch loop.
    let slot: Rc<RefCell<Option<Subscription>>> = Rc::default();
    let calls = Rc::new(Cell::new(0));
    let (s, c) = (slot.clone(), calls.clone());
    let sub = lcm
        .subscribe("A", move |_| {
            c.set(c.get() + 1);
            drop(s.borrow_mut().take());
        })
        .unwrap();
    *slot.borrow_mut() = Some(sub);
    let (_after, after) = recorder(&lcm, "A");

    for i in 0..3_u8 {
        lcm.publish("A", &[i]).unwrap();
    }
    drain(&lcm);
    assert_eq!(calls.get(), 1, "the self-dropped handler ran again");
    assert!(slot.borrow().is_none());
    assert_eq!(after.borrow().len(), 3, "a later handler missed messages");
}

#[test]
fn a_handler_may_drop_another_subscription_which_then_misses_that_message() {
    let lcm = memq();
    let victim_slot: Rc<RefCell<Option<Subscription>>> = Rc::default();
    let vs = victim_slot.clone();
    let _killer = lcm
        .subscribe("A", move |_| drop(vs.borrow_mut().take()))
        .unwrap();
    let (victim, victim_log) = recorder(&lcm, "A");
    *victim_slot.borrow_mut() = Some(victim);
    let (_other, other_log) = recorder(&lcm, "A");

    lcm.publish("A", b"x").unwrap();
    lcm.publish("A", b"y").unwrap();
    drain(&lcm);
    assert!(victim_log.borrow().is_empty());
    assert_eq!(other_log.borrow().len(), 2);
}

#[test]
fn a_panicking_handler_resumes_after_handle_and_lcm_stays_usable() {
    let lcm = memq();
    let armed = Rc::new(Cell::new(true));
    let a = armed.clone();
    let _bomb = lcm
        .subscribe("BOOM", move |m| {
            if a.get() {
                panic!("handler exploded on {} bytes", m.data.len());
            }
        })
        .unwrap();
    let (_sub, log) = recorder(&lcm, ".*");

    lcm.publish("BOOM", b"abc").unwrap();
    let caught = panic::catch_unwind(AssertUnwindSafe(|| {
        lcm.handle_timeout(Duration::from_secs(1))
    }));
    let payload = caught.expect_err("the handler's panic must resume from handle_timeout");
    let text = payload
        .downcast_ref::<String>()
        .expect("panic payload is the formatted message");
    assert_eq!(text, "handler exploded on 3 bytes");
    // Handlers after the panicking one are skipped for that message.
    assert!(log.borrow().is_empty());

    armed.set(false);
    lcm.publish("BOOM", b"d").unwrap();
    lcm.publish("CALM", b"e").unwrap();
    drain(&lcm);
    assert_eq!(channels(&log), ["BOOM", "CALM"]);
}

#[test]
fn handle_timeout_returns_false_when_nothing_arrives() {
    let lcm = memq();
    let (_sub, log) = recorder(&lcm, ".*");
    let start = Instant::now();
    assert!(!lcm.handle_timeout(Duration::from_millis(50)).unwrap());
    // It waited (lower bound only: a loaded machine may wait longer).
    assert!(
        start.elapsed() >= Duration::from_millis(40),
        "{:?}",
        start.elapsed()
    );
    assert!(!lcm.handle_timeout(Duration::ZERO).unwrap());
    assert!(log.borrow().is_empty());
}

#[test]
fn queue_capacity_is_settable_and_range_checked() {
    // memq:// does not enforce queue capacities (liblcm 1.3.1 does that in the udpm receive
    // thread): the dropping behaviour is tested on loopback multicast in `udpm_loopback.rs`.
    let lcm = memq();
    let (sub, log) = recorder(&lcm, "Q");
    sub.set_queue_capacity(2).unwrap();
    sub.set_queue_capacity(0).unwrap(); // no limit
    assert!(matches!(
        sub.set_queue_capacity(usize::MAX),
        Err(Error::OutOfRange {
            value: u64::MAX,
            ..
        })
    ));
    lcm.publish("Q", b"q").unwrap();
    drain(&lcm);
    assert_eq!(log.borrow().len(), 1);
}

#[test]
fn handle_inside_a_handler_is_refused() {
    let lcm = Rc::new(memq());
    let weak = Rc::downgrade(&lcm);
    let seen: Rc<RefCell<Vec<String>>> = Rc::default();
    let s = seen.clone();
    let _sub = lcm
        .subscribe("A", move |_| {
            let lcm = weak.upgrade().unwrap();
            let r = lcm.handle_timeout(Duration::ZERO);
            s.borrow_mut().push(format!("{r:?}"));
        })
        .unwrap();
    lcm.publish("A", b"").unwrap();
    drain(&lcm);
    assert_eq!(*seen.borrow(), ["Err(Reentrant)"]);
}

#[test]
fn subscriptions_outlive_their_lcm_safely() {
    let lcm = memq();
    let (sub, _log) = recorder(&lcm, "A");
    drop(lcm);
    assert_eq!(sub.channel_regex(), "A");
    sub.set_queue_capacity(5).unwrap();
    drop(sub); // unsubscribes, then destroys the C instance
}

#[test]
fn bad_urls_give_clear_errors() {
    for url in [
        "nosuch://x",
        "not a url",
        "udpm://300.1.1.1:7667",
        "udpm://239.255.76.67:7667?ttl=abc",
        "udpm://239.255.76.67:7667?tll=0",
    ] {
        match Lcm::new(Some(url)) {
            Err(e @ Error::InvalidUrl(_)) => {
                let text = e.to_string();
                assert!(text.contains(url), "{text}");
                assert!(!text.contains('\n'), "one line: {text}");
            }
            other => panic!("{url}: expected Error::InvalidUrl, got {other:?}"),
        }
    }
    assert!(matches!(
        Lcm::new(Some("memq://\0")),
        Err(Error::Nul { what: "URL", .. })
    ));
}

/// liblcm 1.3.1 aborts the process in `lcm_handle` on a tcpq URL whose server does not answer
/// (glibc: "bit out of range 0 - FD_SETSIZE on fd_set"): such a URL never reaches it.
#[test]
fn a_tcpq_url_without_a_server_is_an_error_not_an_abort() {
    let free = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
    let port = free.local_addr().expect("addr").port();
    drop(free);
    for url in [
        format!("tcpq://127.0.0.1:{port}"),
        "tcpq://localhost:1".to_owned(),
    ] {
        match Lcm::new(Some(&url)) {
            Err(Error::InvalidUrl(e)) => {
                assert!(e.reason.starts_with("no tcpq server answers"), "{e}")
            }
            Ok(lcm) => {
                // What main did: the instance was created, and the first dispatch aborted.
                let _ = lcm.handle_timeout(Duration::from_millis(10));
                panic!("{url}: accepted");
            }
            Err(other) => panic!("{url}: expected Error::InvalidUrl, got {other:?}"),
        }
    }
}

#[test]
fn bad_channels_and_regexes_are_rejected() {
    let lcm = memq();
    let long = "C".repeat(lcm::MAX_CHANNEL_LEN + 1);
    assert!(matches!(
        lcm.publish(&long, b""),
        Err(Error::ChannelTooLong {
            len: 64,
            max: 63,
            ..
        })
    ));
    lcm.publish(&long[1..], b"").unwrap();
    assert!(matches!(
        lcm.publish("A\0B", b""),
        Err(Error::Nul {
            what: "channel",
            ..
        })
    ));
    assert!(matches!(
        lcm.subscribe("A\0", |_| ()),
        Err(Error::Nul { .. })
    ));
    assert!(matches!(
        lcm.subscribe("(unclosed", |_| ()),
        Err(Error::Subscribe { .. })
    ));
}

#[test]
fn handlers_may_publish_and_subscribe() {
    // A detector's pattern: publish a result from inside the handler of its input. And a handler
    // that subscribes a new handler while the dispatch runs.
    let lcm = Rc::new(memq());
    let weak = Rc::downgrade(&lcm);
    let _echo = lcm
        .subscribe("IN", move |m| {
            let lcm = weak.upgrade().unwrap();
            let mut reply = b"re:".to_vec();
            reply.extend_from_slice(m.data);
            lcm.publish("OUT", &reply).unwrap();
        })
        .unwrap();
    let (_out, out_log) = recorder(&lcm, "OUT");

    let late: Rc<RefCell<Vec<(Subscription, Log)>>> = Rc::default();
    let (weak, l) = (Rc::downgrade(&lcm), late.clone());
    let _spawner = lcm
        .subscribe("SPAWN", move |_| {
            let lcm = weak.upgrade().unwrap();
            l.borrow_mut().push(recorder(&lcm, "LATE"));
        })
        .unwrap();

    lcm.publish("IN", b"a").unwrap();
    lcm.publish("SPAWN", b"").unwrap();
    lcm.publish("IN", b"b").unwrap();
    drain(&lcm);
    lcm.publish("LATE", b"z").unwrap();
    drain(&lcm);
    let outs: Vec<Vec<u8>> = out_log.borrow().iter().map(|(_, d)| d.clone()).collect();
    assert_eq!(outs, [b"re:a".to_vec(), b"re:b".to_vec()]);
    let late = late.borrow();
    assert_eq!(late.len(), 1);
    assert_eq!(channels(&late[0].1), ["LATE"]);
}
