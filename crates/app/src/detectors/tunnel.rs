//! The tunnel detector's driver: messages in, statuses out, through a [`TunnelSession`].

use anyhow::{Context, Result};
use lcm_codec::Message;
use lhd_detection::Stream;
use lhd_detection::session::{TunnelSession, TunnelVerdict};
use lhd_kinematics::MachineConfig;
use lhd_msgs::{CollisionStatus, Inclination, PointCloud};

use super::files::TunnelFile;
use super::wire;

/// A verdict and the status that says it.
#[derive(Debug, Clone)]
pub struct TunnelJudged {
    /// What the session decided.
    pub verdict: TunnelVerdict,
    /// The `collision_status_t` to publish (its `utime` is when the verdict was ready; a live
    /// program stamps it again when it publishes).
    pub status: CollisionStatus,
}

/// The tunnel detector between the bus and its session.
#[derive(Debug, Clone)]
pub struct TunnelDriver {
    session: TunnelSession,
    points: String,
    angles: String,
    seq: i64,
}

impl TunnelDriver {
    /// The driver of `file` with the machine description `machine`.
    pub fn new(file: &TunnelFile, machine: &MachineConfig) -> Result<Self> {
        let session = TunnelSession::new(&file.session(), machine)
            .context("invalid tunnel detector configuration")?;
        Ok(TunnelDriver {
            session,
            points: file.channels.points.clone(),
            angles: file.channels.angles.clone(),
            seq: 0,
        })
    }

    /// The channels to subscribe to.
    pub fn inputs(&self) -> Vec<String> {
        let mut c = vec![self.points.clone()];
        if self.session.needs_angles() {
            c.push(self.angles.clone());
        }
        c
    }

    /// One message received at `now` (microseconds) on `channel`; other channels are ignored.
    pub fn message(&mut self, channel: &str, data: &[u8], now: i64) -> Vec<TunnelJudged> {
        let verdicts = if channel == self.points {
            match PointCloud::decode(data) {
                Ok(m) => self.session.cloud(wire::cloud(m), now),
                Err(e) => self.session.undecodable(Stream::Clouds, e.to_string(), now),
            }
        } else if channel == self.angles && self.session.needs_angles() {
            match Inclination::decode(data) {
                Ok(m) => self.session.angles(wire::angle_sample(&m), now),
                Err(e) => self.session.undecodable(Stream::Angles, e.to_string(), now),
            }
        } else {
            Vec::new()
        };
        self.statuses(verdicts)
    }

    /// The watchdogs at `now` (call at the latest at [`TunnelDriver::next_deadline`]).
    pub fn poll(&mut self, now: i64) -> Vec<TunnelJudged> {
        let v = self.session.poll(now);
        self.statuses(v)
    }

    /// Judges a frame still waiting for inclinations (the end of a log).
    pub fn flush(&mut self, now: i64) -> Vec<TunnelJudged> {
        let v = self.session.flush(now);
        self.statuses(v)
    }

    /// When [`TunnelDriver::poll`] has work next.
    pub fn next_deadline(&self) -> Option<i64> {
        self.session.next_deadline()
    }

    /// The session.
    pub fn session(&self) -> &TunnelSession {
        &self.session
    }

    fn statuses(&mut self, verdicts: Vec<TunnelVerdict>) -> Vec<TunnelJudged> {
        let th = self.session.detector().config().thresholds;
        verdicts
            .into_iter()
            .map(|verdict| {
                self.seq += 1;
                let status = wire::tunnel_status(&verdict, th, self.seq);
                TunnelJudged { verdict, status }
            })
            .collect()
    }
}
