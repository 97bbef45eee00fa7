//! The bucket-vs-tunnel and bucket-vs-truck detectors as pure functions of plain inputs
//! (points, inclinations, poses), the CLEAR / WARNING / COLLISION / FAULT logic they share, and
//! the sessions that turn timestamped inputs into verdicts ([`session`]).
//!
//! Nothing here knows LCM, files or clocks: callers pass time stamps in.
#![warn(missing_docs)]

pub mod admission;
pub mod angles;
pub mod fault;
pub mod inputs;
pub mod poses;
pub mod session;
pub mod shadow;
pub mod state;
pub mod truck;
pub mod tunnel;

pub use fault::FaultReason;
pub use inputs::{
    AngleSample, Cloud, PoseFrame, PoseSample, SensorStatus, Stream, TruckPoseSample,
};
pub use state::{Freshness, State, Thresholds, ThresholdsError};
