//! The two detectors as the programs, their offline modes and the evaluation run them: one
//! configuration loader for both files ([`files`]), the conversions between LCM messages and the
//! sessions' plain inputs and verdicts ([`wire`]), and a driver per detector ([`TunnelDriver`],
//! [`TruckDriver`]) that takes a message as it arrives (channel, bytes, receive time), decodes
//! it, hands it to the detector's session and returns the statuses to publish.
//!
//! Whoever holds a driver only moves bytes: the live program from its LCM subscriptions, the
//! `--log` mode from a log file, `lhd-eval` from the simulated publishers' messages.

pub mod files;
mod truck;
mod tunnel;
pub mod wire;

pub use files::{DetectorConfig, TruckFile, TunnelFile, load_detector};
pub use truck::{TruckDriver, TruckJudged};
pub use tunnel::{TunnelDriver, TunnelJudged};
