//! The simulated mine: a rough drift with an arched roof and a loading bay, an ore pile, a parked
//! truck with a real bed, the LHD posed by its own rigid transforms, a LiDAR cast against it all,
//! inclinometers, keyframed scenarios and exact ground truth from the meshes.
//!
//! Pure: no LCM, no files. The binaries deserialise [`SimConfig`] and [`ScenarioFile`] from TOML
//! and call [`Simulation`]. Every query is a function of `(config, scenario, seed, t)` only.
//!
//! # Example
//! ```no_run
//! # fn demo(config: lhd_sim::SimConfig, file: lhd_sim::ScenarioFile) -> Result<(), lhd_sim::SimError> {
//! let scenario = lhd_sim::Scenario::new(file, config.scene.truck_pose)?;
//! let sim = lhd_sim::Simulation::new(config, scenario, 42)?;
//! let frame = sim.lidar_frame(1.0); // points in the LiDAR frame
//! let angles = sim.inclinations(1.0); // latest 50 Hz sample at t = 1 s
//! let truth = sim.truth(1.0); // exact clearances, tooth tip
//! println!("{} points, tunnel clearance {:.3} m", frame.points.len(), truth.tunnel.distance);
//! # let _ = angles; Ok(()) }
//! ```
#![warn(missing_docs)]

pub mod config;
pub mod inclinometer;
pub mod key;
pub mod lhd;
pub mod lidar;
pub mod mesh;
pub mod montecarlo;
mod noise;
pub mod scenario;
pub mod scene;
pub mod simulation;
pub mod truck;
pub mod truth;

pub use config::SimConfig;
pub use inclinometer::InclinationSample;
pub use key::KeyPath;
pub use lhd::MachineState;
pub use lidar::{Frame, Hit};
pub use montecarlo::{RunSpec, SweepLevel};
pub use scenario::{Scenario, ScenarioFile, WorldState};
pub use simulation::{Simulation, Timeline, TruckPoseEstimate, Truth, check_run, quaternion_wxyz};
pub use truth::Clearance;

/// Errors of the simulator.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// A configuration value is out of range or inconsistent.
    #[error("invalid simulator configuration: {0}")]
    Config(String),
    /// A scenario is malformed or leaves the machine's limits.
    #[error("invalid scenario: {0}")]
    Scenario(String),
    /// A mesh could not be built.
    #[error("mesh construction failed: {0}")]
    Mesh(String),
    /// A configuration value out of its physical range, or inconsistent with another: names the
    /// key (in `config/sim.toml`'s terms, after overrides) so a program can name its file and line.
    #[error("invalid simulator configuration: {key}: {message}")]
    ConfigValue {
        /// The key, e.g. `scene.blocky.step_height`.
        key: KeyPath,
        /// What is wrong.
        message: String,
    },
    /// A scenario value out of range: names the key in the scenario file.
    #[error("invalid scenario {scenario}: {key}: {message}")]
    ScenarioValue {
        /// The scenario's name.
        scenario: String,
        /// The key, e.g. `keyframes[3].truck_z`.
        key: KeyPath,
        /// What is wrong.
        message: String,
    },
    /// A Monte Carlo generator file is malformed: names the key in the file.
    #[error("invalid Monte Carlo file: {key}: {message}")]
    Generator {
        /// The key, e.g. `vars.offset` or `sim."scene.roughness"`.
        key: KeyPath,
        /// What is wrong.
        message: String,
    },
}

impl SimError {
    /// The key a value error names, if it names one.
    pub fn key(&self) -> Option<&KeyPath> {
        match self {
            SimError::ConfigValue { key, .. }
            | SimError::ScenarioValue { key, .. }
            | SimError::Generator { key, .. } => Some(key),
            _ => None,
        }
    }
}

/// The shipped default configuration, for unit tests.
#[cfg(test)]
pub(crate) fn test_config() -> SimConfig {
    toml::from_str(include_str!("../../../config/sim.toml")).expect("config/sim.toml parses")
}
