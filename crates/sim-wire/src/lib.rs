//! The simulated sensors on the wire: the LCM messages `lidar-publisher` and `angle-publisher`
//! send for a [`Simulation`] ([`messages`]), how each simulated LiDAR is streamed ([`lidars`]:
//! its channel, id, rate and clock offset), and the stream of them a detector receives
//! ([`feed`]): each message stamped on the publishers' epoch-aligned time grid and arriving after
//! a transport delay, with jitter and loss. The evaluation and the benches judge what this gives
//! them through the detectors' drivers, so they see what the programs see.
//!
//! [`Simulation`]: lhd_sim::Simulation
#![warn(missing_docs)]

pub mod feed;
pub mod lidars;
pub mod messages;

pub use feed::{Event, Feed, FeedError, Streams, Transport};
pub use lidars::LidarStream;
