//! Denavit-Hartenberg chains and the LHD working device: inclinations to joint angles, tooth tip
//! and bucket key points.
//!
//! Frames and angles follow `ARCHITECTURE.md` ("Frames and conventions"):
//! the LHD base frame `B` (x forward, y left, z up, origin on the ground below the boom pivot),
//! the boom joint angle `q1` (boom line above B's x axis, about -y), the bucket joint angle `q2`
//! (bucket relative to the boom line, same axis) and the bucket frame `K` (origin at the hinge
//! pin, axes parallel to B's at `q1 + q2 = 0`).
//!
//! Nothing here reads files: configuration structs derive `Deserialize` and callers pass them in.
#![warn(missing_docs)]

mod device;
mod dh;
mod lag;
mod machine;

pub use device::{
    DevicePose, Inclinations, JointAngles, JointCandidates, SensorOffsets, WorkingDevice,
    WorkingDeviceConfig,
};
pub use dh::{DhChain, DhLink};
pub use lag::{LagCompensator, LagConfig, LagError};
pub use machine::{LidarMountConfig, MachineConfig, NamedBoxConfig};

/// Everything that can go wrong in this crate.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum KinematicsError {
    /// A value is NaN or infinite.
    #[error("{what} is not finite: {value}")]
    NotFinite {
        /// Which value.
        what: &'static str,
        /// The value.
        value: f64,
    },
    /// A DH chain got the wrong number of joint values.
    #[error("DH chain has {expected} joints, got {got} values")]
    JointCount {
        /// Number of links.
        expected: usize,
        /// Number of values given.
        got: usize,
    },
    /// A configuration value is out of its allowed range.
    #[error("invalid working-device configuration: {0}")]
    Config(String),
    /// The chassis tilts more than the configured maximum.
    #[error("chassis {what} {value:.4} rad exceeds the accepted tilt of {max:.4} rad")]
    TiltOutOfRange {
        /// "pitch" or "roll".
        what: &'static str,
        /// The corrected value.
        value: f64,
        /// The configured maximum.
        max: f64,
    },
    /// No joint angle within its limits explains the measured inclination.
    #[error(
        "{joint} inclination {inclination:.4} rad gives no joint angle within [{min:.4}, {max:.4}] rad (candidates {candidates:?})"
    )]
    JointOutOfRange {
        /// "boom" or "bucket".
        joint: &'static str,
        /// The measured inclination (offset included).
        inclination: f64,
        /// Lower joint limit.
        min: f64,
        /// Upper joint limit.
        max: f64,
        /// The joint angles the inclination allows (0, 1 or 2), none within the limits.
        candidates: Vec<f64>,
    },
    /// Two different joint-angle sets within the limits explain the measurement: a sensor that
    /// reads the angle above the horizontal cannot tell an axis tilted past the vertical from
    /// its mirror image. Callers that must decide use [`WorkingDevice::joint_angle_candidates`]
    /// and check both.
    #[error("inclinations are ambiguous: bucket joint {first:.4} or {second:.4} rad")]
    Ambiguous {
        /// One solution's bucket angle q2.
        first: f64,
        /// The other's.
        second: f64,
    },
}
