//! The stream of messages a detector receives from the simulated publishers.
//!
//! Messages are stamped on the publishers' epoch-aligned grid (every `k * period` microseconds of
//! the clock: scans at the LiDAR's rate, inclinometer samples and the LHD's pose at 50 Hz, the
//! truck's pose and the truth at the truth rate), with the scenario time the [`Timeline`] gives
//! the stamp, and the noise the publishers key by the stamp: a feed over a timeline starting at
//! `U` carries the very messages `lidar-publisher --once --start-utime U` and `angle-publisher
//! --once --start-utime U` publish. Each arrives `delay + U(0, jitter)` after its stamp unless
//! it is lost, and the feed yields them in order of arrival; one publisher's messages arrive in
//! the order it sent them. At one instant the angle publisher sends the LHD's pose and the
//! truck's, then the inclinometer sample, then the truth.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use lcm_codec::Message;
use lhd_msgs::channels::{LHD_ANGLES, LHD_POSE, LIDAR_POINTS, SIM_TRUTH, TRUCK_POSE};
use lhd_sim::{Simulation, Timeline};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::messages;

/// How messages travel from the publishers to a detector (`config/eval.toml` `[transport]`),
/// seconds.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Transport {
    /// From a scan's stamp to its arrival (the publisher sends it at its stamp; a cloud of 1.4 MB
    /// then takes this long to arrive).
    pub lidar_delay: f64,
    /// From an inclinometer sample's stamp to its arrival.
    pub angle_delay: f64,
    /// From a pose's (truck or LHD) stamp to its arrival.
    pub pose_delay: f64,
    /// A uniform random delay in `[0, jitter]` added to every message.
    pub jitter: f64,
    /// The fraction of messages lost, in `[0, 1)`.
    pub loss: f64,
    /// Seed of the jitter and the losses.
    pub seed: u64,
}

impl Transport {
    /// No delay, no jitter, no loss.
    pub fn ideal() -> Self {
        Transport {
            lidar_delay: 0.0,
            angle_delay: 0.0,
            pose_delay: 0.0,
            jitter: 0.0,
            loss: 0.0,
            seed: 0,
        }
    }

    /// Checks the values.
    pub fn validate(&self) -> Result<(), FeedError> {
        for (name, v) in [
            ("transport.lidar_delay", self.lidar_delay),
            ("transport.angle_delay", self.angle_delay),
            ("transport.pose_delay", self.pose_delay),
            ("transport.jitter", self.jitter),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(FeedError::Transport(format!(
                    "{name} must be a finite number of seconds >= 0, got {v}"
                )));
            }
        }
        if !(0.0..1.0).contains(&self.loss) {
            return Err(FeedError::Transport(format!(
                "transport.loss must be in [0, 1), got {}",
                self.loss
            )));
        }
        Ok(())
    }
}

/// Why a feed could not be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FeedError {
    /// Bad transport settings.
    #[error("{0}")]
    Transport(String),
    /// A period that is not positive.
    #[error("{0} period must be at least 1 microsecond")]
    Period(&'static str),
}

/// Which messages the feed carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Streams {
    /// Scans on `LIDAR_POINTS`, those stamped in `cloud_window` (clock microseconds, inclusive)
    /// when it is set.
    pub clouds: bool,
    /// Only the scans stamped in this span.
    pub cloud_window: Option<(i64, i64)>,
    /// Inclinometer samples on `LHD_ANGLES`.
    pub angles: bool,
    /// The truck's pose on `TRUCK_POSE` and the LHD's on `LHD_POSE`.
    pub poses: bool,
    /// The truth on `SIM_TRUTH`.
    pub truth: bool,
}

/// One message as it arrives.
#[derive(Debug, Clone, PartialEq)]
pub struct Event {
    /// Its channel.
    pub channel: &'static str,
    /// Its encoded bytes.
    pub data: Vec<u8>,
    /// Its stamp (`utime`), clock microseconds.
    pub stamp: i64,
    /// When it arrives, clock microseconds.
    pub arrival: i64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Slots {
    period: i64,
    next: i64,
    seq: i64,
}

impl Slots {
    fn new(first: i64, period: i64) -> Self {
        // The first multiple of `period` at or after `first`.
        let k = first.div_euclid(period) + i64::from(first.rem_euclid(period) != 0);
        Slots {
            period,
            next: k * period,
            seq: 0,
        }
    }
}

/// The messages of one run, in order of arrival (an iterator of [`Event`]).
#[derive(Debug)]
pub struct Feed<'a> {
    sim: &'a Simulation,
    timeline: Timeline,
    transport: Transport,
    streams: Streams,
    end: i64,
    angles: Slots,
    lidar: Slots,
    truth: Slots,
    min_delay: i64,
    rng: ChaCha8Rng,
    heap: BinaryHeap<Reverse<(i64, u64, usize)>>,
    /// The last arrival from each publisher (0: lidar-publisher, 1: angle-publisher): one
    /// publisher's messages arrive in the order it sent them (one socket, one path).
    last_arrival: [i64; 2],
    store: Vec<Option<Event>>,
    free: Vec<usize>,
    order: u64,
}

fn us(s: f64) -> i64 {
    (s * 1e6).round() as i64
}

impl<'a> Feed<'a> {
    /// The messages stamped from `timeline.start_utime` to the end of the scenario (inclusive),
    /// the truth and truck pose every `truth_period_us`.
    pub fn new(
        sim: &'a Simulation,
        timeline: Timeline,
        streams: Streams,
        transport: Transport,
        truth_period_us: i64,
    ) -> Result<Self, FeedError> {
        transport.validate()?;
        let ap = sim.inclination_period_us();
        let lp = sim.lidar_period_us();
        for (what, p) in [("angle", ap), ("lidar", lp), ("truth", truth_period_us)] {
            if p < 1 {
                return Err(FeedError::Period(what));
            }
        }
        let start = timeline.start_utime;
        let min_delay = [
            (streams.clouds, transport.lidar_delay),
            (streams.angles, transport.angle_delay),
            (streams.poses || streams.truth, transport.pose_delay),
        ]
        .iter()
        .filter(|(on, _)| *on)
        .map(|(_, d)| us(*d))
        .min()
        .unwrap_or(0);
        Ok(Feed {
            sim,
            timeline,
            transport,
            streams,
            end: start.saturating_add(timeline.duration_us),
            angles: Slots::new(start, ap),
            lidar: Slots::new(start, lp),
            truth: Slots::new(start, truth_period_us),
            min_delay,
            rng: ChaCha8Rng::seed_from_u64(transport.seed ^ (start as u64).rotate_left(17)),
            heap: BinaryHeap::new(),
            last_arrival: [i64::MIN; 2],
            store: Vec::new(),
            free: Vec::new(),
            order: 0,
        })
    }

    /// The same feed with its first stamp at `first` instead of the timeline's start (before
    /// it, the scenario's first state is held, as the publishers do when started early with
    /// `--once`).
    pub fn starting_at(mut self, first: i64) -> Self {
        self.angles = Slots::new(first, self.angles.period);
        self.lidar = Slots::new(first, self.lidar.period);
        self.truth = Slots::new(first, self.truth.period);
        self
    }

    /// The timeline the stamps follow.
    pub fn timeline(&self) -> &Timeline {
        &self.timeline
    }

    fn next_stamp(&self) -> i64 {
        let mut n = i64::MAX;
        if self.streams.angles || self.streams.poses {
            n = n.min(self.angles.next);
        }
        if self.streams.clouds {
            n = n.min(self.lidar.next);
        }
        if self.streams.poses || self.streams.truth {
            n = n.min(self.truth.next);
        }
        n
    }

    fn push(&mut self, channel: &'static str, data: Vec<u8>, stamp: i64, delay: f64) {
        let publisher = usize::from(channel != LIDAR_POINTS);
        if self.transport.loss > 0.0 && self.rng.random::<f64>() < self.transport.loss {
            return;
        }
        let jitter = if self.transport.jitter > 0.0 {
            self.rng.random_range(0.0..=self.transport.jitter)
        } else {
            0.0
        };
        let arrival = stamp
            .saturating_add(us(delay + jitter))
            .max(self.last_arrival[publisher]);
        self.last_arrival[publisher] = arrival;
        let ev = Event {
            channel,
            data,
            stamp,
            arrival,
        };
        let slot = match self.free.pop() {
            Some(i) => {
                self.store[i] = Some(ev);
                i
            }
            None => {
                self.store.push(Some(ev));
                self.store.len() - 1
            }
        };
        self.heap.push(Reverse((arrival, self.order, slot)));
        self.order += 1;
    }

    fn encode<M: Message>(m: &M) -> Vec<u8> {
        // Messages built from finite simulated values always have consistent lengths.
        m.encode().unwrap_or_default()
    }

    /// Generates everything stamped at the next instant.
    fn generate(&mut self) -> bool {
        let stamp = self.next_stamp();
        if stamp > self.end {
            return false;
        }
        let t = self.timeline.scenario_time(stamp);
        let tr = self.transport;
        if self.streams.clouds && self.lidar.next == stamp {
            let in_window = self
                .streams
                .cloud_window
                .is_none_or(|(a, b)| stamp >= a && stamp <= b);
            if in_window {
                let frame = self.sim.lidar_frame_keyed(t, stamp);
                let m = messages::scan(&frame, messages::LIDAR_ID, stamp, self.lidar.seq, false);
                self.push(LIDAR_POINTS, Self::encode(&m), stamp, tr.lidar_delay);
            }
            self.lidar.seq += 1;
            self.lidar.next += self.lidar.period;
        }
        // The poses first (the LHD's, and the truck's when due), then the sample they place,
        // then the truth: as the angle publisher sends them.
        let angle_due = (self.streams.angles || self.streams.poses) && self.angles.next == stamp;
        let truth_due = (self.streams.poses || self.streams.truth) && self.truth.next == stamp;
        if angle_due && self.streams.poses {
            let m = messages::lhd_pose(self.sim, t, stamp, self.angles.seq);
            self.push(LHD_POSE, Self::encode(&m), stamp, tr.pose_delay);
        }
        if truth_due && self.streams.poses {
            let m = messages::truck_pose(self.sim, t, stamp, self.truth.seq);
            self.push(TRUCK_POSE, Self::encode(&m), stamp, tr.pose_delay);
        }
        if angle_due {
            if self.streams.angles {
                let k = stamp / self.angles.period;
                let s = self.sim.inclination_sample_on(&self.timeline, k);
                let m = messages::inclination(&s, stamp, self.angles.seq);
                self.push(LHD_ANGLES, Self::encode(&m), stamp, tr.angle_delay);
            }
            self.angles.seq += 1;
            self.angles.next += self.angles.period;
        }
        if truth_due {
            if self.streams.truth {
                let m = messages::truth(self.sim, t, stamp, self.truth.seq);
                self.push(SIM_TRUTH, Self::encode(&m), stamp, tr.pose_delay);
            }
            self.truth.seq += 1;
            self.truth.next += self.truth.period;
        }
        true
    }
}

impl Iterator for Feed<'_> {
    type Item = Event;

    fn next(&mut self) -> Option<Event> {
        loop {
            // The earliest message held is next once nothing still to be generated can arrive
            // before it.
            let bound = self.next_stamp().saturating_add(self.min_delay);
            if let Some(Reverse((arrival, _, slot))) = self.heap.peek().copied()
                && (arrival <= bound || self.next_stamp() > self.end)
            {
                self.heap.pop();
                self.free.push(slot);
                return self.store[slot].take();
            }
            if !self.generate() && self.heap.is_empty() {
                return None;
            }
        }
    }
}
