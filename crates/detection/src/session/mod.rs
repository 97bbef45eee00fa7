//! Detection sessions: the one code path from timestamped inputs to verdicts.
//!
//! A session takes the inputs of one detector as they arrive (inclinometer samples, poses,
//! point clouds tagged with the LiDAR they came from), each with the time it was received
//! (`now`, microseconds in the machine's clock: the computer's clock live, the log's receive
//! time offline, the simulated arrival time in the evaluation), and gives the verdicts. It owns
//! everything between a message and a verdict: the time-stamp checks of every stream
//! ([`crate::admission`]), the inclinometers' lag compensation, the angle history and its
//! interpolation to a frame's capture time, the kinematic prediction, staleness, the sensor-status
//! policy, the truck pose's placement at each sample's instant, and the watchdogs that say FAULT
//! when an input falls silent. The programs, their offline modes, the evaluation and the benches
//! all drive the same sessions; they only decode, call and publish.
//!
//! Driving a session: call the input methods as inputs arrive, and [`TunnelSession::poll`] /
//! [`TruckSession::poll`] at the latest at [`TunnelSession::next_deadline`] /
//! [`TruckSession::next_deadline`] (the watchdogs, and the frame waiting for its inclination
//! sample). Every method returns the verdicts it produced, in order.

mod config;
#[cfg(test)]
mod tests;
mod truck;
mod tunnel;

pub use config::{
    SessionConfigError, TruckInputs, TruckSessionConfig, TruckTiming, TunnelInputs,
    TunnelSessionConfig, TunnelTiming,
};
pub use truck::{TruckSession, TruckSessionError};
pub use tunnel::{TunnelSession, TunnelSessionError, TunnelVerdict};

use crate::admission::StreamCounters;
use crate::inputs::Stream;

/// What a session has judged and what its input streams let in.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct SessionCounters {
    /// Verdicts given.
    pub verdicts: u64,
    /// Of which FAULT.
    pub faults: u64,
    /// Per input stream.
    pub streams: Vec<(Stream, StreamCounters)>,
}

impl SessionCounters {
    /// The input counters in one line: `clouds 116 accepted, 0 rejected (...); angles ...`.
    pub fn summary(&self) -> String {
        self.streams
            .iter()
            .map(|(s, k)| {
                format!(
                    "{} {} accepted, {} rejected ({} future, {} too old, {} duplicate, {} out of order, {} invalid, {} undecodable)",
                    s.name(),
                    k.accepted,
                    k.rejected(),
                    k.future,
                    k.too_old,
                    k.duplicate,
                    k.out_of_order,
                    k.invalid,
                    k.undecodable
                )
            })
            .collect::<Vec<_>>()
            .join("; ")
    }

    /// The counters of `stream` (zero when the session has no such stream).
    pub fn stream(&self, stream: Stream) -> StreamCounters {
        self.streams
            .iter()
            .find(|(s, _)| *s == stream)
            .map(|(_, c)| *c)
            .unwrap_or_default()
    }
}

fn us(seconds: f64) -> i64 {
    (seconds * 1e6).round() as i64
}
