//! Unit and property tests of the reader and writer.

use std::io::{self, Write};

use proptest::prelude::*;

use crate::reader::SkipReason;
use crate::*;

fn ev(n: i64, ts: i64, ch: &str, data: &[u8]) -> Event {
    Event {
        event_number: n,
        timestamp_us: ts,
        channel: ch.to_owned(),
        data: data.to_vec(),
    }
}

fn encode(events: &[Event]) -> Vec<u8> {
    let mut w = LogWriter::from_writer(Vec::new());
    for e in events {
        w.write_event(e).unwrap();
    }
    w.into_inner().unwrap()
}

/// Reads everything: (events, skipped regions).
fn read_all(bytes: &[u8], known_len: bool) -> (Vec<Event>, Vec<Skipped>) {
    let mut r = LogReader::new(bytes);
    if known_len {
        r = r.with_total_len(bytes.len() as u64);
    }
    let events: Vec<Event> = r.by_ref().collect::<Result<_, _>>().unwrap();
    (events, r.skipped().to_vec())
}

fn sample_events() -> Vec<Event> {
    (0..6)
        .map(|i| {
            ev(
                i,
                1_700_000_000_000_000 + i * 20_000,
                if i % 2 == 0 {
                    "LHD_ANGLES"
                } else {
                    "LIDAR_POINTS"
                },
                &vec![i as u8; (i as usize) * 7 + 1],
            )
        })
        .collect()
}

#[test]
fn header_layout_is_lcms() {
    let bytes = encode(&[ev(0x0102030405060708, 0x1112131415161718, "AB", &[9, 8, 7])]);
    let expected: Vec<u8> = [
        &[0xED, 0xA1, 0xDA, 0x01][..],
        &[1, 2, 3, 4, 5, 6, 7, 8],
        &[0x11, 0x12, 0x13, 0x14, 0x15, 0x16, 0x17, 0x18],
        &[0, 0, 0, 2],
        &[0, 0, 0, 3],
        b"AB",
        &[9, 8, 7],
    ]
    .concat();
    assert_eq!(bytes, expected);
}

#[test]
fn write_assigns_consecutive_numbers_and_write_event_keeps_them() {
    let mut w = LogWriter::from_writer(Vec::new());
    assert_eq!(w.write(10, "A", b"x").unwrap(), 0);
    assert_eq!(w.write(11, "A", b"y").unwrap(), 1);
    w.write_event(&ev(41, 12, "B", b"z")).unwrap();
    assert_eq!(w.write(13, "A", b"w").unwrap(), 42);
    assert_eq!(w.events_written(), 4);
    let bytes = w.into_inner().unwrap();
    let (events, skipped) = read_all(&bytes, true);
    assert!(skipped.is_empty());
    let nums: Vec<i64> = events.iter().map(|e| e.event_number).collect();
    assert_eq!(nums, [0, 1, 41, 42]);
    assert_eq!(events[2], ev(41, 12, "B", b"z"));
}

#[test]
fn round_trip_and_byte_accounting() {
    let events = sample_events();
    let bytes = encode(&events);
    let total: usize = events.iter().map(Event::encoded_len).sum();
    assert_eq!(bytes.len(), total);
    for known in [false, true] {
        let (got, skipped) = read_all(&bytes, known);
        assert_eq!(got, events);
        assert!(skipped.is_empty());
    }
}

#[test]
fn empty_input_is_an_empty_log() {
    let (got, skipped) = read_all(&[], true);
    assert!(got.is_empty() && skipped.is_empty());
}

#[test]
fn writer_rejects_bad_channels() {
    let mut w = LogWriter::from_writer(Vec::new());
    assert!(matches!(
        w.write(0, "", b""),
        Err(LogError::InvalidEvent(_))
    ));
    let long = "X".repeat(MAX_CHANNEL_LEN + 1);
    assert!(matches!(
        w.write(0, &long, b""),
        Err(LogError::InvalidEvent(_))
    ));
    // A rejected event does not poison the writer or use up a number.
    assert_eq!(w.write(0, "OK", b"").unwrap(), 0);
}

#[test]
fn truncation_at_every_byte_keeps_every_whole_event() {
    let events = sample_events();
    let bytes = encode(&events);
    let mut ends = Vec::new();
    let mut acc = 0;
    for e in &events {
        acc += e.encoded_len();
        ends.push(acc);
    }
    for cut in 0..=bytes.len() {
        for known in [false, true] {
            let (got, skipped) = read_all(&bytes[..cut], known);
            let whole = ends.iter().filter(|&&end| end <= cut).count();
            assert_eq!(got, events[..whole], "cut at {cut}");
            let last_end = if whole == 0 { 0 } else { ends[whole - 1] };
            if cut == last_end {
                assert!(skipped.is_empty(), "cut at {cut}: {skipped:?}");
            } else {
                assert_eq!(skipped.len(), 1, "cut at {cut}: {skipped:?}");
                assert_eq!(skipped[0].offset, last_end as u64);
                assert_eq!(skipped[0].bytes, (cut - last_end) as u64);
            }
        }
    }
}

#[test]
fn truncated_event_reports_its_size() {
    for known in [false, true] {
        truncated_event_reports_its_size_with(known);
    }
}

fn truncated_event_reports_its_size_with(known_len: bool) {
    let events = sample_events();
    let bytes = encode(&events);
    let cut = bytes.len() - 3;
    let mut r = LogReader::new(&bytes[..cut]);
    if known_len {
        r = r.with_total_len(cut as u64);
    }
    let mut items = Vec::new();
    while let Some(i) = r.next_item().unwrap() {
        items.push(i);
    }
    let Some(LogItem::Skipped(s)) = items.last() else {
        panic!("no skip reported: {items:?}")
    };
    assert_eq!(
        s.reason,
        SkipReason::Truncated {
            needed: events[5].encoded_len() as u64,
            available: (events[5].encoded_len() - 3) as u64
        }
    );
    assert!(s.to_string().contains("cut off"), "{s}");
}

#[test]
fn garbage_between_events_is_skipped_and_reported_in_order() {
    let events = sample_events();
    let a = encode(&events[..3]);
    let b = encode(&events[3..]);
    let garbage = vec![0x55u8; 1000];
    let bytes = [a.clone(), garbage.clone(), b].concat();
    let mut r = LogReader::new(&bytes[..]);
    let mut items = Vec::new();
    while let Some(i) = r.next_item().unwrap() {
        items.push(i);
    }
    assert_eq!(items.len(), 7);
    assert_eq!(
        items[3],
        LogItem::Skipped(Skipped {
            offset: a.len() as u64,
            bytes: 1000,
            reason: SkipReason::NoSyncWord
        })
    );
    let got: Vec<&Event> = items
        .iter()
        .filter_map(|i| match i {
            LogItem::Event(e) => Some(e),
            LogItem::Skipped(_) => None,
        })
        .collect();
    assert_eq!(got, events.iter().collect::<Vec<_>>());
    assert_eq!(r.skipped_bytes(), 1000);
}

/// Garbage of 64-200 KiB (more than one read chunk) before an event whose sync word falls at
/// every alignment around the reader's read boundaries: the event, and all after it, are read,
/// and exactly the garbage is reported. The garbage is full of sync-word prefixes
/// (`ED A1 DA` followed by something else), so partial matches sit on the boundaries too.
///
/// The reader resynchronises in windows of the bytes it has; it keeps the last 3 of a window
/// for the next one, because a sync word may straddle the two reads. The windows end at
/// multiples of the read chunk (the first ends at twice the chunk: the first read already
/// holds the event before the garbage), so the sync word is put from 16 bytes before to
/// 16 bytes after each of them.
#[test]
fn resynchronises_over_garbage_larger_than_a_read_at_every_alignment() {
    use crate::reader::READ_CHUNK;
    let events = sample_events();
    let before = encode(&events[..1]);
    let after = encode(&events[1..]);
    let pattern = [0x55u8, 0xED, 0xA1, 0xDA];
    let mut checked = 0;
    for boundary in [2 * READ_CHUNK, 3 * READ_CHUNK] {
        for sync_at in boundary - 16..=boundary + 16 {
            let garbage_len = sync_at - before.len();
            assert!((64 * 1024..=200 * 1024).contains(&garbage_len));
            let garbage: Vec<u8> = pattern.iter().copied().cycle().take(garbage_len).collect();
            let bytes = [before.clone(), garbage, after.clone()].concat();
            for known_len in [false, true] {
                let (got, skipped) = read_all(&bytes, known_len);
                assert_eq!(
                    got, events,
                    "sync word at {sync_at} ({} bytes of garbage), known length {known_len}",
                    garbage_len
                );
                assert_eq!(
                    skipped,
                    vec![Skipped {
                        offset: before.len() as u64,
                        bytes: garbage_len as u64,
                        reason: SkipReason::NoSyncWord
                    }],
                    "sync word at {sync_at}"
                );
                checked += 1;
            }
        }
    }
    assert_eq!(checked, 2 * 33 * 2);
}

#[test]
fn damaged_length_does_not_swallow_the_following_events() {
    let events = sample_events();
    let mut bytes = encode(&events);
    // Event 1's data length claims 1 MB: more than the file (with a known length), and within
    // the limits when the length is unknown — either way events 2.. must come back.
    let off1 = events[0].encoded_len();
    bytes[off1 + 24..off1 + 28].copy_from_slice(&1_000_000u32.to_be_bytes());
    for known in [false, true] {
        let (got, skipped) = read_all(&bytes, known);
        let mut want = vec![events[0].clone()];
        want.extend_from_slice(&events[2..]);
        assert_eq!(got, want, "known length: {known}");
        assert_eq!(skipped.len(), 1);
        assert_eq!(skipped[0].offset, off1 as u64);
        assert_eq!(skipped[0].bytes, events[1].encoded_len() as u64);
    }
}

#[test]
fn small_damaged_length_prefers_the_header_inside() {
    let events = sample_events();
    let mut bytes = encode(&events);
    // Event 2's data length grows by 10: the event now overlaps event 3's header.
    let off2 = events[0].encoded_len() + events[1].encoded_len();
    let dl = events[2].data.len() as u32 + 10;
    bytes[off2 + 24..off2 + 28].copy_from_slice(&dl.to_be_bytes());
    let (got, skipped) = read_all(&bytes, true);
    let mut want = events[..2].to_vec();
    want.extend_from_slice(&events[3..]);
    assert_eq!(got, want);
    assert_eq!(skipped.len(), 1);
    assert!(matches!(skipped[0].reason, SkipReason::Overlapped { .. }));
}

#[test]
fn a_length_that_claims_exactly_the_following_events_does_not_hide_them() {
    let events = sample_events();
    let mut bytes = encode(&events);
    // Event 2's data length grows by the size of events 3 and 4: it then ends exactly where
    // event 5 starts, followed by a sync word, yet events 3 and 4 chain up inside it.
    let off2 = events[0].encoded_len() + events[1].encoded_len();
    let dl = (events[2].data.len() + events[3].encoded_len() + events[4].encoded_len()) as u32;
    bytes[off2 + 24..off2 + 28].copy_from_slice(&dl.to_be_bytes());
    for known in [false, true] {
        let (got, skipped) = read_all(&bytes, known);
        let mut want = events[..2].to_vec();
        want.extend_from_slice(&events[3..]);
        assert_eq!(got, want);
        assert_eq!(skipped.len(), 1);
        assert_eq!(skipped[0].offset, off2 as u64);
        assert_eq!(skipped[0].bytes, events[2].encoded_len() as u64);
        assert!(matches!(skipped[0].reason, SkipReason::Overlapped { .. }));
    }
}

#[test]
fn huge_claimed_lengths_on_a_stream_do_not_allocate_them() {
    // A header claiming 256 MiB of data with 100 bytes behind it: read as truncated, quickly.
    let mut bytes = Vec::new();
    bytes.extend_from_slice(&SYNC_WORD.to_be_bytes());
    bytes.extend_from_slice(&[0; 16]);
    bytes.extend_from_slice(&4u32.to_be_bytes());
    bytes.extend_from_slice(&(MAX_DATA_LEN as u32).to_be_bytes());
    bytes.extend_from_slice(&[0x41; 100]);
    let (got, skipped) = read_all(&bytes, false);
    assert!(got.is_empty());
    assert_eq!(skipped.len(), 1);
    assert_eq!(skipped[0].bytes, bytes.len() as u64);
    // Beyond the limit: implausible.
    bytes[24..28].copy_from_slice(&u32::MAX.to_be_bytes());
    let (_, skipped) = read_all(&bytes, false);
    assert!(matches!(
        skipped[0].reason,
        SkipReason::ImplausibleHeader { .. }
    ));
}

#[test]
fn non_utf8_channel_is_skipped() {
    let events = sample_events();
    let mut bytes = encode(&events[..2]);
    bytes[HEADER_LEN] = 0xFF;
    let (got, skipped) = read_all(&bytes, true);
    assert_eq!(got, events[1..2]);
    assert_eq!(skipped[0].reason, SkipReason::BadChannel);
}

#[test]
fn create_refuses_to_overwrite_unless_told() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("a.lcmlog");
    {
        let mut w = LogWriter::create(&p, false).unwrap();
        w.write(1, "A", b"first").unwrap();
    }
    assert!(matches!(
        LogWriter::create(&p, false),
        Err(LogError::Exists { .. })
    ));
    let got: Vec<Event> = LogReader::open(&p).unwrap().map(Result::unwrap).collect();
    assert_eq!(got, [ev(0, 1, "A", b"first")]);
    {
        let mut w = LogWriter::create(&p, true).unwrap();
        w.write(2, "B", b"second").unwrap();
        w.sync().unwrap();
    }
    let got: Vec<Event> = LogReader::open(&p).unwrap().map(Result::unwrap).collect();
    assert_eq!(got, [ev(0, 2, "B", b"second")]);
    assert!(matches!(
        LogReader::open(dir.path().join("missing")),
        Err(LogError::Open { .. })
    ));
    assert!(matches!(
        LogWriter::create(dir.path().join("no/such/dir/x"), false),
        Err(LogError::Open { .. })
    ));
}

/// A sink that accepts `room` bytes, then fails like a full disk (after a partial write).
struct FullAfter {
    data: Vec<u8>,
    room: usize,
}

impl Write for FullAfter {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let n = buf.len().min(self.room - self.data.len());
        if n == 0 {
            return Err(io::Error::from_raw_os_error(28)); // ENOSPC
        }
        self.data.extend_from_slice(&buf[..n]);
        Ok(n)
    }
    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
}

#[test]
fn disk_full_reports_the_valid_length_and_refuses_more() {
    let events = sample_events();
    let first = events[0].encoded_len() + events[1].encoded_len();
    let mut w = LogWriter::from_writer(FullAfter {
        data: Vec::new(),
        room: first + 10,
    })
    .with_buffer_size(0);
    w.write_event(&events[0]).unwrap();
    w.write_event(&events[1]).unwrap();
    assert_eq!(w.events_flushed(), 2);
    match w.write_event(&events[2]) {
        Err(LogError::Write {
            valid_len,
            truncated,
            ..
        }) => {
            assert_eq!(valid_len, first as u64);
            assert!(!truncated, "a plain writer cannot be truncated");
        }
        other => panic!("expected a write error, got {other:?}"),
    }
    assert!(w.has_failed());
    assert_eq!(w.events_written(), 2, "the failed event is not counted");
    assert!(matches!(w.write_event(&events[3]), Err(LogError::Failed)));
}

#[test]
fn disk_full_on_dev_full_is_a_clear_error() {
    // /dev/full accepts the open and fails every write with ENOSPC.
    let mut w = LogWriter::create("/dev/full", true).unwrap();
    w.write(1, "A", b"x").unwrap();
    let err = w.flush().unwrap_err();
    assert!(matches!(err, LogError::Write { valid_len: 0, .. }), "{err}");
    let cause = std::error::Error::source(&err)
        .map(ToString::to_string)
        .unwrap_or_default();
    assert!(cause.contains("No space left"), "{err}: {cause}");
}

/// Where a damage goes, in the original (undamaged) log's byte offsets.
#[derive(Debug, Clone)]
enum Damage {
    /// Insert these bytes before original byte `at`.
    Splice { at: usize, bytes: Vec<u8> },
}

fn arb_event() -> impl Strategy<Value = (String, Vec<u8>)> {
    ("[A-Z_]{1,20}", prop::collection::vec(any::<u8>(), 0..300))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    /// Random logs, random garbage spliced in, a random cut: every event whose bytes are
    /// untouched comes back, in order, and every byte is either in a returned event or reported.
    #[test]
    fn damaged_logs_yield_every_intact_event(
        raw in prop::collection::vec(arb_event(), 1..25),
        splices in prop::collection::vec((any::<prop::sample::Index>(), prop::collection::vec(any::<u8>(), 1..200)), 0..4),
        cut in any::<prop::sample::Index>(),
        cut_it in any::<bool>(),
        known in any::<bool>(),
    ) {
        let events: Vec<Event> = raw.iter().enumerate()
            .map(|(i, (c, d))| ev(i as i64, 1000 + i as i64, c, d)).collect();
        let clean = encode(&events);
        let mut spans = Vec::new();
        let mut acc = 0;
        for e in &events {
            spans.push((acc, acc + e.encoded_len()));
            acc += e.encoded_len();
        }
        let damages: Vec<Damage> = splices.into_iter()
            .map(|(i, bytes)| Damage::Splice { at: i.index(clean.len() + 1), bytes }).collect();
        let cut_at = if cut_it { cut.index(clean.len() + 1) } else { clean.len() };
        // An event is intact when no splice falls strictly inside it and the cut is not inside.
        let intact: Vec<&Event> = events.iter().zip(&spans)
            .filter(|(_, (s, e))| *e <= cut_at && damages.iter().all(|Damage::Splice { at, .. }| at <= s || at >= e))
            .map(|(ev, _)| ev).collect();
        // Build the damaged file: splices (in offset order), then the cut in original offsets.
        let mut sorted = damages.clone();
        sorted.sort_by_key(|Damage::Splice { at, .. }| *at);
        let mut bytes = Vec::new();
        let mut pos = 0;
        for Damage::Splice { at, bytes: g } in sorted.iter().filter(|d| matches!(d, Damage::Splice { at, .. } if *at <= cut_at)) {
            bytes.extend_from_slice(&clean[pos..*at]);
            pos = *at;
            bytes.extend_from_slice(g);
        }
        bytes.extend_from_slice(&clean[pos..cut_at]);

        let (got, skipped) = read_all(&bytes, known);
        // Every intact event, in order (damaged ones may come back too, with wrong data).
        let mut it = got.iter();
        for want in &intact {
            prop_assert!(it.any(|g| g == *want), "missing intact event {}", want.event_number);
        }
        // Byte accounting: events + skipped regions cover the file exactly.
        let covered: u64 = got.iter().map(|e| e.encoded_len() as u64).sum::<u64>()
            + skipped.iter().map(|s| s.bytes).sum::<u64>();
        prop_assert_eq!(covered, bytes.len() as u64);
        // Skipped regions are in order and do not overlap.
        for w in skipped.windows(2) {
            prop_assert!(w[0].offset + w[0].bytes <= w[1].offset);
        }
        if bytes == clean { prop_assert!(skipped.is_empty()); }
    }

    /// Any bytes at all: the reader ends without panicking and accounts for every byte.
    #[test]
    fn arbitrary_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..2000), known in any::<bool>()) {
        let (got, skipped) = read_all(&bytes, known);
        let covered: u64 = got.iter().map(|e| e.encoded_len() as u64).sum::<u64>()
            + skipped.iter().map(|s| s.bytes).sum::<u64>();
        prop_assert_eq!(covered, bytes.len() as u64);
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(500))]

    /// Garbage that looks like log data: a fragment of the log itself (real headers inside)
    /// spliced in at an event boundary. Every original event still comes back.
    #[test]
    fn spliced_log_fragments_do_not_hide_intact_events(
        raw in prop::collection::vec(arb_event(), 2..20),
        at in any::<prop::sample::Index>(),
        from in any::<prop::sample::Index>(),
        len in 1usize..400,
    ) {
        let events: Vec<Event> = raw.iter().enumerate()
            .map(|(i, (c, d))| ev(i as i64, 1000 + i as i64, c, d)).collect();
        let clean = encode(&events);
        let mut bounds = vec![0];
        for e in &events { bounds.push(bounds.last().unwrap() + e.encoded_len()); }
        let at = bounds[at.index(bounds.len())];
        let from = from.index(clean.len());
        let frag = &clean[from..(from + len).min(clean.len())];
        let bytes = [&clean[..at], frag, &clean[at..]].concat();
        let (got, _) = read_all(&bytes, true);
        let mut it = got.iter();
        for want in &events {
            prop_assert!(it.any(|g| g == want), "missing event {}: at {at} from {from} len {} bounds {bounds:?} got {:?} skipped {:?}", want.event_number, frag.len(),
                got.iter().map(|g| (g.event_number, g.encoded_len())).collect::<Vec<_>>(), read_all(&bytes, true).1);
        }
    }
}
