//! The truck detector's driver: messages in, statuses out, through a [`TruckSession`].

use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use lcm_codec::Message;
use lhd_detection::Stream;
use lhd_detection::session::TruckSession;
use lhd_detection::truck::TruckVerdict;
use lhd_kinematics::MachineConfig;
use lhd_msgs::{CollisionStatus, Inclination, LhdPose, TruckPose};

use super::files::TruckFile;
use super::wire;

/// A verdict and the status that says it.
#[derive(Debug, Clone)]
pub struct TruckJudged {
    /// What the session decided.
    pub verdict: TruckVerdict,
    /// When it was asked (the input's receive time, or the watchdog's time).
    pub judged: i64,
    /// How long judging took.
    pub took: Duration,
    /// The `collision_status_t` to publish.
    pub status: CollisionStatus,
}

/// The truck detector between the bus and its session.
#[derive(Debug, Clone)]
pub struct TruckDriver {
    session: TruckSession,
    angles: String,
    truck_pose: String,
    lhd_pose: String,
    seq: i64,
}

impl TruckDriver {
    /// The driver of `file` with the machine description `machine`.
    pub fn new(file: &TruckFile, machine: &MachineConfig) -> Result<Self> {
        let session = TruckSession::new(&file.session(), machine)
            .context("invalid truck detector configuration")?;
        Ok(TruckDriver {
            session,
            angles: file.channels.angles.clone(),
            truck_pose: file.channels.truck_pose.clone(),
            lhd_pose: file.channels.lhd_pose.clone(),
            seq: 0,
        })
    }

    /// The channels to subscribe to (an empty channel name is none).
    pub fn inputs(&self) -> Vec<String> {
        let mut c = vec![self.angles.clone()];
        if self.session.needs_truck_pose() {
            c.push(self.truck_pose.clone());
        }
        c.push(self.lhd_pose.clone());
        c.retain(|s| !s.is_empty());
        c
    }

    /// One message received at `now` (microseconds) on `channel`; other channels are ignored.
    pub fn message(&mut self, channel: &str, data: &[u8], now: i64) -> Option<TruckJudged> {
        if channel.is_empty() {
            return None;
        }
        if channel == self.angles {
            let t0 = Instant::now();
            let v = match Inclination::decode(data) {
                Ok(m) => self.session.angles(wire::angle_sample(&m), now),
                Err(_) => {
                    self.session.undecodable(Stream::Angles, now);
                    None
                }
            };
            return v.map(|v| self.judged(v, now, t0.elapsed()));
        }
        if channel == self.truck_pose && self.session.needs_truck_pose() {
            match TruckPose::decode(data) {
                Ok(m) => self.session.truck_pose(wire::truck_pose_sample(&m), now),
                Err(_) => self.session.undecodable(Stream::TruckPose, now),
            }
        } else if channel == self.lhd_pose {
            match LhdPose::decode(data) {
                Ok(m) => self.session.lhd_pose(wire::lhd_pose_sample(&m), now),
                Err(_) => self.session.undecodable(Stream::LhdPose, now),
            }
        }
        None
    }

    /// The watchdog at `now` (call at the latest at [`TruckDriver::next_deadline`]).
    pub fn poll(&mut self, now: i64) -> Option<TruckJudged> {
        let t0 = Instant::now();
        let v = self.session.poll(now)?;
        Some(self.judged(v, now, t0.elapsed()))
    }

    /// When [`TruckDriver::poll`] has work next.
    pub fn next_deadline(&self) -> Option<i64> {
        self.session.next_deadline()
    }

    /// The session.
    pub fn session(&self) -> &TruckSession {
        &self.session
    }

    fn judged(&mut self, verdict: TruckVerdict, judged: i64, took: Duration) -> TruckJudged {
        self.seq += 1;
        let th = self.session.detector().thresholds();
        let status = wire::truck_status(&verdict, th, self.seq, judged, took);
        TruckJudged {
            verdict,
            judged,
            took,
            status,
        }
    }
}
