//! Per-channel counts and sequence-gap detection from the `seq` field of our messages, per
//! publisher.
//!
//! A channel can carry several publishers' counters at once: two loggers' heartbeats, a replay
//! beside the live system, a publisher restarted from 0. Each counter is a *stream*, and a gap is
//! only counted inside one stream:
//! - a heartbeat names its publisher (program and pid): its stream is that publisher's;
//! - any other message continues the stream whose last number it directly follows, else the one
//!   it is ahead of by at most `gap_limit` (the closest), and otherwise starts a new stream
//!   (another publisher, or one that restarted). The last [`MAX_STREAMS`] streams of a channel
//!   are followed.

use std::collections::BTreeMap;

use lcm_codec::Message;
use lhd_msgs::{CollisionStatus, Heartbeat, Inclination, LhdPose, PointCloud, SimTruth, TruckPose};
use serde::Serialize;

/// Streams followed per channel; the one heard from least recently is forgotten first.
pub const MAX_STREAMS: usize = 8;

/// Byte offset of the `seq` field (an int64) in an encoded message of one of our types,
/// fingerprint included: after the fingerprint (8) and `utime` (8), or also `source_utime` (8).
pub fn seq_offset(fingerprint: u64) -> Option<usize> {
    const AFTER_UTIME: usize = 16;
    match fingerprint {
        f if f == PointCloud::FINGERPRINT
            || f == Inclination::FINGERPRINT
            || f == Heartbeat::FINGERPRINT
            || f == SimTruth::FINGERPRINT
            || f == TruckPose::FINGERPRINT
            || f == LhdPose::FINGERPRINT =>
        {
            Some(AFTER_UTIME)
        }
        f if f == CollisionStatus::FINGERPRINT => Some(AFTER_UTIME + 8),
        _ => None,
    }
}

fn fingerprint(data: &[u8]) -> Option<u64> {
    Some(u64::from_be_bytes(data.get(..8)?.try_into().ok()?))
}

/// The sequence number of a message of one of our types (`None` for other types or short data).
pub fn seq_of(data: &[u8]) -> Option<i64> {
    let off = seq_offset(fingerprint(data)?)?;
    Some(i64::from_be_bytes(data.get(off..off + 8)?.try_into().ok()?))
}

/// `program[pid]` of a heartbeat (read from its header, without decoding the rest); `None` for
/// other messages.
pub fn publisher_of(data: &[u8]) -> Option<String> {
    if fingerprint(data)? != Heartbeat::FINGERPRINT {
        return None;
    }
    // fingerprint, utime, seq, then `program` (int32 length with its NUL, bytes, NUL), `pid`.
    const PROGRAM: usize = 24;
    let len = i32::from_be_bytes(data.get(PROGRAM..PROGRAM + 4)?.try_into().ok()?);
    let len = usize::try_from(len).ok().filter(|&n| n >= 1)?;
    let name = data.get(PROGRAM + 4..PROGRAM + 4 + len - 1)?;
    let pid_at = PROGRAM + 4 + len;
    let pid = i32::from_be_bytes(data.get(pid_at..pid_at + 4)?.try_into().ok()?);
    Some(format!("{}[{pid}]", String::from_utf8_lossy(name)))
}

#[derive(Debug, Clone)]
struct Stream {
    publisher: Option<String>,
    last_seq: i64,
    /// The channel's message count when it was last continued (for forgetting the oldest).
    last_used: u64,
}

/// What was seen on one channel.
#[derive(Debug, Default, Clone, Serialize)]
pub struct ChannelCounts {
    /// Messages received.
    pub received: u64,
    /// Bytes received.
    pub bytes: u64,
    /// Messages missing according to the sequence numbers (sum of gap sizes, within streams).
    pub lost: u64,
    /// Number of gaps.
    pub gaps: u64,
    /// Sequence streams seen: 1 for one publisher that never restarted.
    pub streams: u64,
    /// Messages without a sequence number we know (not one of our types).
    pub unsequenced: u64,
    #[serde(skip)]
    active: Vec<Stream>,
}

/// What a message revealed about its channel's sequence numbers.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SeqEvent {
    /// `missing` messages between `after` and `next` of one stream.
    Gap {
        /// The last sequence number seen before the gap.
        after: i64,
        /// The sequence number that arrived.
        next: i64,
        /// How many are missing.
        missing: u64,
    },
    /// A second (third, ...) stream began on the channel: another publisher, or one restarted.
    NewStream {
        /// Its first sequence number.
        first: i64,
        /// Its publisher, when the message names it.
        publisher: Option<String>,
        /// Streams seen on the channel, this one included.
        streams: u64,
    },
}

/// Counts per channel.
#[derive(Debug)]
pub struct Tracker {
    /// By channel name.
    pub channels: BTreeMap<String, ChannelCounts>,
    gap_limit: u64,
}

impl Tracker {
    /// A tracker that counts a jump of at most `gap_limit` numbers as lost messages (a larger
    /// one starts a new stream).
    pub fn new(gap_limit: u64) -> Self {
        Tracker {
            channels: BTreeMap::new(),
            gap_limit,
        }
    }

    /// Records one message; returns the gap or new stream it reveals, if any.
    pub fn record(&mut self, channel: &str, data: &[u8]) -> Option<SeqEvent> {
        let c = match self.channels.get_mut(channel) {
            Some(c) => c,
            None => self.channels.entry(channel.to_owned()).or_default(),
        };
        c.received += 1;
        c.bytes += data.len() as u64;
        let Some(seq) = seq_of(data) else {
            c.unsequenced += 1;
            return None;
        };
        let publisher = publisher_of(data);
        let now = c.received;
        let limit = self.gap_limit;
        let ahead = |s: &Stream| {
            (seq > s.last_seq && (seq - s.last_seq) as u64 <= limit.saturating_add(1))
                .then_some(s.last_seq)
        };
        let found = match &publisher {
            Some(p) => c
                .active
                .iter()
                .position(|s| s.publisher.as_ref() == Some(p))
                .filter(|&i| ahead(&c.active[i]).is_some()),
            None => c
                .active
                .iter()
                .position(|s| s.publisher.is_none() && s.last_seq.wrapping_add(1) == seq)
                .or_else(|| {
                    c.active
                        .iter()
                        .enumerate()
                        .filter(|(_, s)| s.publisher.is_none())
                        .filter_map(|(i, s)| ahead(s).map(|last| (i, last)))
                        .max_by_key(|&(_, last)| last)
                        .map(|(i, _)| i)
                }),
        };
        if let Some(i) = found {
            let s = &mut c.active[i];
            let after = s.last_seq;
            s.last_seq = seq;
            s.last_used = now;
            if seq == after.wrapping_add(1) {
                return None;
            }
            let missing = (seq - after - 1) as u64;
            c.lost += missing;
            c.gaps += 1;
            return Some(SeqEvent::Gap {
                after,
                next: seq,
                missing,
            });
        }
        // A new stream (a keyed publisher that went back replaces its old stream).
        if let Some(p) = &publisher {
            c.active.retain(|s| s.publisher.as_ref() != Some(p));
        }
        if c.active.len() >= MAX_STREAMS
            && let Some(oldest) = c
                .active
                .iter()
                .enumerate()
                .min_by_key(|(_, s)| s.last_used)
                .map(|(i, _)| i)
        {
            c.active.swap_remove(oldest);
        }
        c.active.push(Stream {
            publisher: publisher.clone(),
            last_seq: seq,
            last_used: now,
        });
        c.streams += 1;
        (c.streams > 1).then_some(SeqEvent::NewStream {
            first: seq,
            publisher,
            streams: c.streams,
        })
    }

    /// Messages received on all channels.
    pub fn received(&self) -> u64 {
        self.channels.values().map(|c| c.received).sum()
    }

    /// Messages lost (sequence gaps) on all channels.
    pub fn lost(&self) -> u64 {
        self.channels.values().map(|c| c.lost).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn encoded_with_seq(seq: i64) -> Vec<Vec<u8>> {
        vec![
            PointCloud {
                seq,
                utime: -1,
                ..PointCloud::default()
            }
            .encode()
            .unwrap(),
            Inclination {
                seq,
                utime: -1,
                ..Inclination::default()
            }
            .encode()
            .unwrap(),
            Heartbeat {
                seq,
                utime: -1,
                ..Heartbeat::default()
            }
            .encode()
            .unwrap(),
            SimTruth {
                seq,
                utime: -1,
                ..SimTruth::default()
            }
            .encode()
            .unwrap(),
            TruckPose {
                seq,
                utime: -1,
                ..TruckPose::default()
            }
            .encode()
            .unwrap(),
            LhdPose {
                seq,
                utime: -1,
                ..LhdPose::default()
            }
            .encode()
            .unwrap(),
            CollisionStatus {
                seq,
                utime: -1,
                source_utime: -2,
                ..CollisionStatus::default()
            }
            .encode()
            .unwrap(),
        ]
    }

    fn angles(seq: i64) -> Vec<u8> {
        encoded_with_seq(seq).remove(1)
    }

    fn heartbeat(program: &str, pid: i32, seq: i64) -> Vec<u8> {
        Heartbeat {
            seq,
            program: program.into(),
            pid,
            detail: "something".into(),
            ..Heartbeat::default()
        }
        .encode()
        .unwrap()
    }

    #[test]
    fn seq_is_read_from_every_one_of_our_types() {
        for data in encoded_with_seq(0x0102_0304_0506_0708) {
            assert_eq!(seq_of(&data), Some(0x0102_0304_0506_0708));
        }
        assert_eq!(
            lhd_msgs::TYPES.len(),
            7,
            "a new type needs its seq offset here"
        );
        assert_eq!(seq_of(b"short"), None);
        assert_eq!(seq_of(&[0u8; 64]), None);
    }

    #[test]
    fn a_heartbeat_names_its_publisher() {
        assert_eq!(
            publisher_of(&heartbeat("logger", 4242, 7)).as_deref(),
            Some("logger[4242]")
        );
        assert_eq!(publisher_of(&angles(1)), None);
        let mut cut = heartbeat("logger", 1, 1);
        cut.truncate(30);
        assert_eq!(
            publisher_of(&cut),
            None,
            "short data is not read past its end"
        );
    }

    #[test]
    fn gaps_are_counted_per_channel() {
        let mut t = Tracker::new(1000);
        assert_eq!(t.record("A", &angles(5)), None);
        assert_eq!(t.record("A", &angles(6)), None);
        assert_eq!(
            t.record("A", &angles(9)),
            Some(SeqEvent::Gap {
                after: 6,
                next: 9,
                missing: 2
            })
        );
        assert_eq!(
            t.record("B", &angles(100)),
            None,
            "channels are independent"
        );
        assert_eq!(t.record("C", b"not ours"), None);
        let a = &t.channels["A"];
        assert_eq!((a.received, a.lost, a.gaps, a.streams), (3, 2, 1, 1));
        assert_eq!(t.channels["C"].unsequenced, 1);
        assert_eq!(t.received(), 5);
        assert_eq!(t.lost(), 2);
    }

    #[test]
    fn two_loggers_heartbeats_on_one_channel_are_two_streams() {
        let mut t = Tracker::new(1000);
        for seq in 1..=20 {
            assert_eq!(t.record("HB", &heartbeat("logger", 100, seq)), None);
            let other = t.record("HB", &heartbeat("logger", 200, seq));
            if seq == 1 {
                assert!(matches!(
                    other,
                    Some(SeqEvent::NewStream { streams: 2, .. })
                ));
            } else {
                assert_eq!(other, None, "seq {seq}");
            }
        }
        let c = &t.channels["HB"];
        assert_eq!((c.lost, c.gaps, c.streams), (0, 0, 2));
        // A gap inside one publisher's stream is still a gap.
        assert_eq!(
            t.record("HB", &heartbeat("logger", 100, 23)),
            Some(SeqEvent::Gap {
                after: 20,
                next: 23,
                missing: 2
            })
        );
    }

    #[test]
    fn a_replay_beside_the_live_publisher_is_its_own_stream() {
        let mut t = Tracker::new(1000);
        let mut events = Vec::new();
        // Live at 5000.., a replay of an older run at 100.., interleaved; then the replay loops.
        for k in 0..300 {
            events.push(t.record("LIDAR_POINTS", &angles(5000 + k)));
            events.push(t.record("LIDAR_POINTS", &angles(100 + k)));
        }
        for k in 0..10 {
            events.push(t.record("LIDAR_POINTS", &angles(k)));
        }
        let c = &t.channels["LIDAR_POINTS"];
        assert_eq!((c.lost, c.gaps, c.streams), (0, 0, 3), "{events:?}");
        let new: Vec<_> = events.iter().flatten().collect();
        assert_eq!(
            new,
            vec![
                &SeqEvent::NewStream {
                    first: 100,
                    publisher: None,
                    streams: 2
                },
                &SeqEvent::NewStream {
                    first: 0,
                    publisher: None,
                    streams: 3
                }
            ]
        );
        // A real gap of the live stream is still counted, not taken for another stream.
        assert_eq!(
            t.record("LIDAR_POINTS", &angles(5304)),
            Some(SeqEvent::Gap {
                after: 5299,
                next: 5304,
                missing: 4
            })
        );
    }

    #[test]
    fn a_jump_beyond_the_limit_or_back_is_a_new_stream_not_a_loss() {
        let mut t = Tracker::new(10);
        t.record("A", &angles(1));
        assert_eq!(
            t.record("A", &angles(12)),
            Some(SeqEvent::Gap {
                after: 1,
                next: 12,
                missing: 10
            })
        );
        assert!(matches!(
            t.record("A", &angles(30)),
            Some(SeqEvent::NewStream { first: 30, .. })
        ));
        assert!(matches!(
            t.record("A", &angles(0)),
            Some(SeqEvent::NewStream { first: 0, .. })
        ));
        let c = &t.channels["A"];
        assert_eq!((c.lost, c.streams), (10, 3));
    }

    #[test]
    fn only_the_last_streams_are_followed() {
        let mut t = Tracker::new(5);
        for s in 0..(MAX_STREAMS as i64 + 4) {
            t.record("A", &angles(s * 100));
        }
        assert_eq!(t.channels["A"].active.len(), MAX_STREAMS);
        assert_eq!(t.record("A", &angles(1101)), None, "the newest are kept");
    }
}
