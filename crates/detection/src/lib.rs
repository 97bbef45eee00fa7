//! The bucket-vs-tunnel and bucket-vs-truck detectors as pure functions of plain inputs
//! (points, inclinations, poses), and the CLEAR / WARNING / COLLISION / FAULT logic they share.
//!
//! Nothing here knows LCM, files or clocks: callers pass time stamps in.
#![warn(missing_docs)]

pub mod angles;
pub mod fault;
pub mod shadow;
pub mod state;
pub mod truck;
pub mod tunnel;

pub use state::{Freshness, State, Thresholds, ThresholdsError};
