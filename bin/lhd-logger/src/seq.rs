//! Per-channel counts and sequence-gap detection from the `seq` field of our messages.

use std::collections::BTreeMap;

use lcm_codec::Message;
use lhd_msgs::{CollisionStatus, Heartbeat, Inclination, LhdPose, PointCloud, SimTruth, TruckPose};
use serde::Serialize;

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

/// The sequence number of a message of one of our types (`None` for other types or short data).
pub fn seq_of(data: &[u8]) -> Option<i64> {
    let fp = u64::from_be_bytes(data.get(..8)?.try_into().ok()?);
    let off = seq_offset(fp)?;
    Some(i64::from_be_bytes(data.get(off..off + 8)?.try_into().ok()?))
}

/// What was seen on one channel.
#[derive(Debug, Default, Clone, Serialize)]
pub struct ChannelCounts {
    /// Messages received.
    pub received: u64,
    /// Bytes received.
    pub bytes: u64,
    /// Messages missing according to the sequence numbers (sum of gap sizes).
    pub lost: u64,
    /// Number of gaps.
    pub gaps: u64,
    /// Messages whose sequence number did not increase (publisher restarted, or reordering).
    pub resets: u64,
    /// Messages without a sequence number we know (not one of our types).
    pub unsequenced: u64,
    #[serde(skip)]
    last_seq: Option<i64>,
}

/// A gap found in a channel's sequence numbers.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SeqEvent {
    /// `missing` messages between `after` and `next`.
    Gap {
        /// The last sequence number seen before the gap.
        after: i64,
        /// The sequence number that arrived.
        next: i64,
        /// How many are missing.
        missing: u64,
    },
    /// The sequence number went back (or repeated): counting starts again from it.
    Reset {
        /// The last sequence number seen.
        after: i64,
        /// The sequence number that arrived.
        next: i64,
    },
}

/// Counts per channel.
#[derive(Debug, Default)]
pub struct Tracker {
    /// By channel name.
    pub channels: BTreeMap<String, ChannelCounts>,
}

impl Tracker {
    /// Records one message; returns the gap or reset it reveals, if any.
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
        let ev = match c.last_seq {
            None => None,
            Some(last) if seq == last.wrapping_add(1) => None,
            Some(last) if seq > last => {
                let missing = (seq - last - 1) as u64;
                c.lost += missing;
                c.gaps += 1;
                Some(SeqEvent::Gap {
                    after: last,
                    next: seq,
                    missing,
                })
            }
            Some(last) => {
                c.resets += 1;
                Some(SeqEvent::Reset {
                    after: last,
                    next: seq,
                })
            }
        };
        c.last_seq = Some(seq);
        ev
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
    fn gaps_and_resets_are_counted_per_channel() {
        let mut t = Tracker::default();
        let msg = |s| encoded_with_seq(s).remove(1);
        assert_eq!(t.record("A", &msg(5)), None);
        assert_eq!(t.record("A", &msg(6)), None);
        assert_eq!(
            t.record("A", &msg(9)),
            Some(SeqEvent::Gap {
                after: 6,
                next: 9,
                missing: 2
            })
        );
        assert_eq!(t.record("B", &msg(100)), None, "channels are independent");
        assert_eq!(
            t.record("A", &msg(1)),
            Some(SeqEvent::Reset { after: 9, next: 1 })
        );
        assert_eq!(t.record("A", &msg(2)), None);
        assert_eq!(t.record("C", b"not ours"), None);
        let a = &t.channels["A"];
        assert_eq!((a.received, a.lost, a.gaps, a.resets), (5, 2, 1, 1));
        assert_eq!(t.channels["C"].unsequenced, 1);
        assert_eq!(t.received(), 7);
        assert_eq!(t.lost(), 2);
    }
}
