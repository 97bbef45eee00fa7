//! The sessions' settings: the `[timing]` and `[inputs]` sections of both detectors' files, with
//! the same key names for the same concept.

use serde::Deserialize;

use crate::truck::TruckDetectorConfig;
use crate::tunnel::TunnelConfig;

/// Why session settings were rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SessionConfigError {
    /// A period or time that must be positive and finite is not.
    #[error("{name} must be a positive number of seconds, got {value}")]
    NotPositive {
        /// The key.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// A time that must be finite and not negative is not.
    #[error("{name} must be a finite number of seconds >= 0, got {value}")]
    Negative {
        /// The key.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// Another value out of range.
    #[error("{0}")]
    Range(String),
}

fn positive(name: &'static str, value: f64) -> Result<(), SessionConfigError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(SessionConfigError::NotPositive { name, value })
    }
}

fn non_negative(name: &'static str, value: f64) -> Result<(), SessionConfigError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(SessionConfigError::Negative { name, value })
    }
}

/// `[timing]` of `config/tunnel-detector.toml`, seconds.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TunnelTiming {
    /// Expected period of each LiDAR's frames.
    pub lidar_period: f64,
    /// Expected period of the inclinometer samples.
    pub angle_period: f64,
    /// An input older than this many of its periods is stale: a LiDAR silent that long gives
    /// FAULT (repeated every period), inclinations that far from a frame's time are not used.
    pub stale_periods: f64,
    /// Kinematic mode: a frame waits at most this long after its arrival for an inclination
    /// sample stamped at or after its capture time (it is then interpolated, not held).
    pub angle_wait: f64,
    /// Inclinometer samples kept for interpolation.
    pub angle_history: usize,
}

/// `[inputs]` of `config/tunnel-detector.toml`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TunnelInputs {
    /// Use inclinometers that report DEGRADED (usable, out of spec).
    pub accept_degraded_sensors: bool,
    /// Inputs stamped more than this far in the future of the receiving clock are rejected,
    /// seconds: the largest clock difference between a sender and this computer.
    pub clock_tolerance: f64,
}

/// Everything a [`super::TunnelSession`] needs besides the machine description.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TunnelSessionConfig {
    /// `[timing]`.
    pub timing: TunnelTiming,
    /// `[inputs]`.
    pub inputs: TunnelInputs,
    /// `[tunnel]`: the detector on one frame.
    pub tunnel: TunnelConfig,
}

impl TunnelSessionConfig {
    /// Checks every value of `[timing]` and `[inputs]` (`[tunnel]` is checked by the detector).
    pub fn validate(&self) -> Result<(), SessionConfigError> {
        let t = &self.timing;
        positive("timing.lidar_period", t.lidar_period)?;
        positive("timing.angle_period", t.angle_period)?;
        positive("timing.stale_periods", t.stale_periods)?;
        non_negative("timing.angle_wait", t.angle_wait)?;
        non_negative("inputs.clock_tolerance", self.inputs.clock_tolerance)?;
        if t.angle_history < 2 {
            return Err(SessionConfigError::Range(format!(
                "timing.angle_history must be at least 2, got {}",
                t.angle_history
            )));
        }
        Ok(())
    }
}

/// `[timing]` of `config/truck-detector.toml`, seconds.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TruckTiming {
    /// Expected period of the inclinometer samples.
    pub angle_period: f64,
    /// Expected period of the truck poses.
    pub truck_pose_period: f64,
    /// Expected period of the LHD's own poses.
    pub lhd_pose_period: f64,
    /// An input older than this many of its periods is stale (FAULT).
    pub stale_periods: f64,
}

/// `[inputs]` of `config/truck-detector.toml`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TruckInputs {
    /// Use inclinometers that report DEGRADED (usable, out of spec).
    pub accept_degraded_sensors: bool,
    /// Use truck and LHD poses whose estimator reports UNCERTAIN.
    pub accept_uncertain_poses: bool,
    /// Inputs stamped more than this far in the future of the receiving clock are rejected,
    /// seconds.
    pub clock_tolerance: f64,
}

/// Everything a [`super::TruckSession`] needs besides the machine description.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TruckSessionConfig {
    /// `[timing]`.
    pub timing: TruckTiming,
    /// `[inputs]`.
    pub inputs: TruckInputs,
    /// `[truck]`: the detector on one sample.
    pub truck: TruckDetectorConfig,
}

impl TruckSessionConfig {
    /// Checks every value of `[timing]` and `[inputs]` (`[truck]` is checked by the detector).
    pub fn validate(&self) -> Result<(), SessionConfigError> {
        let t = &self.timing;
        positive("timing.angle_period", t.angle_period)?;
        positive("timing.truck_pose_period", t.truck_pose_period)?;
        positive("timing.lhd_pose_period", t.lhd_pose_period)?;
        positive("timing.stale_periods", t.stale_periods)?;
        non_negative("inputs.clock_tolerance", self.inputs.clock_tolerance)?;
        Ok(())
    }
}
