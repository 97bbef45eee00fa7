//! Our log files against Debian's LCM tools, both directions, event for event and byte for
//! byte: `lcm-logger` records what we publish and our reader returns exactly those bytes;
//! `lcm-logplayer` plays our writer's logs to our subscriber; `lhd-logger` records what
//! `lcm-logplayer` plays; `lcm-logger` records what `lhd-replay` plays.

mod log_util;

use std::process::Command;
use std::time::Duration;

use lcm::Lcm;
use log_util::*;

/// Messages of varied sizes (up to a fragmented 200 kB one) on two channels.
fn messages(n: u32) -> Vec<(String, Vec<u8>)> {
    (0..n)
        .map(|i| {
            let size = match i % 5 {
                0 => 10,
                1 => 1_000,
                2 => 70_000, // more than one UDP datagram: fragmented
                3 => 200_000,
                _ => 1 + i as usize,
            };
            (format!("IOP_{}", i % 2), payload(i, size))
        })
        .collect()
}

/// A log of `msgs` spaced `gap_us` apart.
fn as_log(msgs: &[(String, Vec<u8>)], gap_us: i64) -> Vec<(i64, String, Vec<u8>)> {
    msgs.iter()
        .enumerate()
        .map(|(i, (c, d))| {
            (
                1_700_000_000_000_000 + i as i64 * gap_us,
                c.clone(),
                d.clone(),
            )
        })
        .collect()
}

fn only_test_channels(events: Vec<lcm_log::Event>) -> Vec<(String, Vec<u8>)> {
    events
        .into_iter()
        .filter(|e| e.channel.starts_with("IOP_"))
        .map(|e| (e.channel, e.data))
        .collect()
}

#[test]
fn lcm_logger_records_what_we_publish_and_our_reader_returns_those_bytes() {
    let url = lcm::udpm::test_url();
    let dir = tempdir();
    let file = file_in(&dir, "debian.lcmlog");
    let logger = start_lcm_logger(&url, &file);
    let sent = messages(20);
    let lcm = Lcm::new(Some(&url)).unwrap();
    for (c, d) in &sent {
        lcm.publish(c, d).unwrap();
        std::thread::sleep(Duration::from_millis(10));
    }
    std::thread::sleep(Duration::from_millis(500)); // lcm-logger flushes every 100 ms
    let out = logger.interrupt(Duration::from_secs(10));
    let (events, skipped) = read_log(&file);
    assert_eq!(
        skipped,
        0,
        "lcm-logger's file read with damage; {}",
        stderr(&out)
    );
    // Event numbers are consecutive from 0 and timestamps non-decreasing.
    for (i, e) in events.iter().enumerate() {
        assert_eq!(e.event_number, i as i64);
    }
    assert!(
        events
            .windows(2)
            .all(|w| w[0].timestamp_us <= w[1].timestamp_us)
    );
    assert_eq!(only_test_channels(events), sent);
}

#[test]
fn lcm_logplayer_plays_our_log_to_our_subscriber_event_for_event() {
    let url = lcm::udpm::test_url();
    let dir = tempdir();
    let file = file_in(&dir, "ours.lcmlog");
    let sent = messages(20);
    write_log(&file, &as_log(&sent, 20_000));
    let got = Collector::start(&url, "IOP_.*");
    let out = Proc::spawn(
        Command::new("lcm-logplayer")
            .arg(format!("--lcm-url={url}"))
            .arg(&file),
        "lcm-logplayer",
    )
    .wait(Duration::from_secs(30));
    assert_success(&out, "lcm-logplayer");
    got.wait_for(sent.len(), Duration::from_secs(5));
    got.wait_quiet(Duration::from_millis(200), Duration::from_secs(2));
    let got: Vec<(String, Vec<u8>)> = got
        .finish()
        .into_iter()
        .map(|g| (g.channel, g.data))
        .collect();
    assert_eq!(got, sent);
}

#[test]
fn lhd_logger_records_what_lcm_logplayer_plays() {
    let url = lcm::udpm::test_url();
    let dir = tempdir();
    let source = file_in(&dir, "source.lcmlog");
    let recorded = file_in(&dir, "recorded.lcmlog");
    let sent = messages(25);
    let log = as_log(&sent, 20_000);
    write_log(&source, &log);
    let logger = start_lhd_logger(&url, &["--channels", "IOP_.*", recorded.to_str().unwrap()]);
    let out = Proc::spawn(
        Command::new("lcm-logplayer")
            .arg(format!("--lcm-url={url}"))
            .arg(&source),
        "lcm-logplayer",
    )
    .wait(Duration::from_secs(30));
    assert_success(&out, "lcm-logplayer");
    std::thread::sleep(Duration::from_millis(300));
    let out = logger.interrupt(Duration::from_secs(10));
    assert_success(&out, "lhd-logger");
    let (events, skipped) = read_log(&recorded);
    assert_eq!(skipped, 0);
    // Only the channels asked for, numbered from 0, and byte for byte what was played.
    for (i, e) in events.iter().enumerate() {
        assert_eq!(e.event_number, i as i64);
    }
    let got: Vec<(String, Vec<u8>)> = events
        .iter()
        .map(|e| (e.channel.clone(), e.data.clone()))
        .collect();
    assert_eq!(got, sent);
    // Receive times keep the original spacing (20 ms), loosely.
    let span = events.last().unwrap().timestamp_us - events[0].timestamp_us;
    let want = log.last().unwrap().0 - log[0].0;
    assert!(
        (span - want).abs() < 200_000,
        "recorded span {span} us, played span {want} us"
    );
    // And lcm-logplayer can play our recording in turn (a valid file for Debian's tools).
    let got = Collector::start(&url, "IOP_.*");
    let out = Proc::spawn(
        Command::new("lcm-logplayer")
            .arg(format!("--lcm-url={url}"))
            .arg(&recorded),
        "lcm-logplayer",
    )
    .wait(Duration::from_secs(30));
    assert_success(&out, "lcm-logplayer on lhd-logger's file");
    got.wait_for(sent.len(), Duration::from_secs(5));
    let got: Vec<(String, Vec<u8>)> = got
        .finish()
        .into_iter()
        .map(|g| (g.channel, g.data))
        .collect();
    assert_eq!(got, sent);
}

#[test]
fn lcm_logger_records_what_lhd_replay_plays() {
    let url = lcm::udpm::test_url();
    let dir = tempdir();
    let source = file_in(&dir, "source.lcmlog");
    let recorded = file_in(&dir, "debian.lcmlog");
    let sent = messages(25);
    write_log(&source, &as_log(&sent, 10_000));
    let logger = start_lcm_logger(&url, &recorded);
    let out = Proc::spawn(
        Command::new(lhd_system_tests::bin("lhd-replay"))
            .args(["play", "--lcm-url", &url])
            .arg(&source),
        "lhd-replay",
    )
    .wait(Duration::from_secs(30));
    assert_success(&out, "lhd-replay play");
    std::thread::sleep(Duration::from_millis(500));
    let _ = logger.interrupt(Duration::from_secs(10));
    let (events, skipped) = read_log(&recorded);
    assert_eq!(skipped, 0);
    assert_eq!(only_test_channels(events), sent);
}
