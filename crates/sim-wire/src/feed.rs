//! The stream of messages a detector receives from the simulated publishers.
//!
//! Messages are sent on the publishers' epoch-aligned grid (every `k * period` microseconds of
//! the clock: each LiDAR's scans at its rate, inclinometer samples and the LHD's pose at 50 Hz,
//! the truck's pose and the truth at the truth rate), with the scenario time the [`Timeline`]
//! gives the instant, and the noise the publishers key by the instant: a feed over a timeline
//! starting at `U` carries the very messages `lidar-publisher --once --start-utime U` and
//! `angle-publisher --once --start-utime U` publish. Every simulated LiDAR is streamed as
//! [`LidarStream`] says (its channel, its id, its rate, its clock offset in the stamp). Each
//! message arrives `delay + U(0, jitter)` after the instant it was sent unless it is lost, and
//! the feed yields them in order of arrival; one publisher's messages arrive in the order it sent
//! them. At one instant the LiDAR publisher sends its scans in sensor order; the angle publisher
//! the LHD's pose and the truck's, then the inclinometer sample, then the truth.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use lcm_codec::Message;
use lhd_msgs::channels::{LHD_ANGLES, LHD_POSE, SIM_TRUTH, TRUCK_POSE};
use lhd_sim::{Simulation, Timeline};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::lidars::LidarStream;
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
    /// Every LiDAR's scans on its channel, those of the grid instants in `cloud_window` (clock
    /// microseconds, inclusive) when it is set.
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
pub struct Event<'a> {
    /// Its channel.
    pub channel: &'a str,
    /// Its encoded bytes.
    pub data: Vec<u8>,
    /// Its stamp (`utime`), clock microseconds: the instant it was sent, plus the sensor's clock
    /// offset for a LiDAR's scan.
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

/// One LiDAR's scans in the feed.
#[derive(Debug, Clone)]
struct LidarSlots<'a> {
    stream: LidarStream,
    /// Its channel (the simulation's, for the events' lifetime).
    channel: &'a str,
    slots: Slots,
}

/// Which publisher sends a message: its messages arrive in the order it sent them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Publisher {
    Lidar = 0,
    Angle = 1,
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
    lidars: Vec<LidarSlots<'a>>,
    truth: Slots,
    min_delay: i64,
    rng: ChaCha8Rng,
    heap: BinaryHeap<Reverse<(i64, u64, usize)>>,
    /// The last arrival from each publisher (0: lidar-publisher, 1: angle-publisher): one
    /// publisher's messages arrive in the order it sent them (one socket, one path).
    last_arrival: [i64; 2],
    store: Vec<Option<Event<'a>>>,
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
        let streams_of_lidars = LidarStream::all(sim);
        for (what, p) in [("angle", ap), ("truth", truth_period_us)]
            .into_iter()
            .chain(streams_of_lidars.iter().map(|l| ("lidar", l.period_us)))
        {
            if p < 1 {
                return Err(FeedError::Period(what));
            }
        }
        let start = timeline.start_utime;
        let lidars = streams_of_lidars
            .into_iter()
            .zip(sim.lidars())
            .map(|(stream, l)| LidarSlots {
                slots: Slots::new(start, stream.period_us),
                channel: l.config().channel.as_str(),
                stream,
            })
            .collect();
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
            lidars,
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
        for l in &mut self.lidars {
            l.slots = Slots::new(first, l.slots.period);
        }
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
            for l in &self.lidars {
                n = n.min(l.slots.next);
            }
        }
        if self.streams.poses || self.streams.truth {
            n = n.min(self.truth.next);
        }
        n
    }

    /// A message `publisher` sends at `sent` (clock microseconds), stamped `stamp`.
    fn push(
        &mut self,
        publisher: Publisher,
        channel: &'a str,
        data: Vec<u8>,
        (sent, stamp): (i64, i64),
        delay: f64,
    ) {
        let publisher = publisher as usize;
        if self.transport.loss > 0.0 && self.rng.random::<f64>() < self.transport.loss {
            return;
        }
        let jitter = if self.transport.jitter > 0.0 {
            self.rng.random_range(0.0..=self.transport.jitter)
        } else {
            0.0
        };
        let arrival = sent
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
        // The scans due at this instant, in sensor order: as the LiDAR publisher sends them.
        for j in 0..self.lidars.len() {
            if !(self.streams.clouds && self.lidars[j].slots.next == stamp) {
                continue;
            }
            let in_window = self
                .streams
                .cloud_window
                .is_none_or(|(a, b)| stamp >= a && stamp <= b);
            let l = &self.lidars[j];
            if in_window {
                let m = l.stream.scan(self.sim, t, stamp, l.slots.seq, false);
                let (channel, utime) = (l.channel, m.utime);
                let data = Self::encode(&m);
                self.push(
                    Publisher::Lidar,
                    channel,
                    data,
                    (stamp, utime),
                    tr.lidar_delay,
                );
            }
            let s = &mut self.lidars[j].slots;
            s.seq += 1;
            s.next += s.period;
        }
        // The poses first (the LHD's, and the truck's when due), then the sample they place,
        // then the truth: as the angle publisher sends them.
        let angle_due = (self.streams.angles || self.streams.poses) && self.angles.next == stamp;
        let truth_due = (self.streams.poses || self.streams.truth) && self.truth.next == stamp;
        if angle_due && self.streams.poses {
            let m = messages::lhd_pose(self.sim, t, stamp, self.angles.seq);
            self.push(
                Publisher::Angle,
                LHD_POSE,
                Self::encode(&m),
                (stamp, stamp),
                tr.pose_delay,
            );
        }
        if truth_due && self.streams.poses {
            let m = messages::truck_pose(self.sim, t, stamp, self.truth.seq);
            self.push(
                Publisher::Angle,
                TRUCK_POSE,
                Self::encode(&m),
                (stamp, stamp),
                tr.pose_delay,
            );
        }
        if angle_due {
            if self.streams.angles {
                let k = stamp / self.angles.period;
                let s = self.sim.inclination_sample_on(&self.timeline, k);
                let m = messages::inclination(&s, stamp, self.angles.seq);
                self.push(
                    Publisher::Angle,
                    LHD_ANGLES,
                    Self::encode(&m),
                    (stamp, stamp),
                    tr.angle_delay,
                );
            }
            self.angles.seq += 1;
            self.angles.next += self.angles.period;
        }
        if truth_due {
            if self.streams.truth {
                let m = messages::truth(self.sim, t, stamp, self.truth.seq);
                self.push(
                    Publisher::Angle,
                    SIM_TRUTH,
                    Self::encode(&m),
                    (stamp, stamp),
                    tr.pose_delay,
                );
            }
            self.truth.seq += 1;
            self.truth.next += self.truth.period;
        }
        true
    }
}

impl<'a> Iterator for Feed<'a> {
    type Item = Event<'a>;

    fn next(&mut self) -> Option<Event<'a>> {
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
