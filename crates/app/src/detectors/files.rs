//! `config/tunnel-detector.toml` and `config/truck-detector.toml`, and the machine description
//! each names: one loader for both detectors and every program that runs them.
//!
//! The two files share their layout and key names: `lcm_url`, `machine_config`, `[channels]`,
//! `[program]`, `[timing]`, `[inputs]`, then the detector's own `[tunnel]` or `[truck]` (each with
//! its `thresholds`). Every key is required: the shipped files are the defaults.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use lhd_detection::session::{
    TruckInputs, TruckSessionConfig, TruckTiming, TunnelInputs, TunnelSessionConfig, TunnelTiming,
};
use lhd_detection::truck::TruckDetectorConfig;
use lhd_detection::tunnel::TunnelConfig;
use lhd_kinematics::MachineConfig;
use serde::Deserialize;
use serde::de::DeserializeOwned;

/// The point-cloud channels of the tunnel detector: `points = "LIDAR_POINTS"`, or a list,
/// `points = ["LIDAR_POINTS", "LIDAR_POINTS_LEFT"]`, one channel per LiDAR (or several LiDARs on
/// one channel: each cloud's `frame` names its sensor).
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(try_from = "OneOrMany")]
pub struct PointChannels(Vec<String>);

#[derive(Deserialize)]
#[serde(untagged)]
enum OneOrMany {
    One(String),
    Many(Vec<String>),
}

impl TryFrom<OneOrMany> for PointChannels {
    type Error = String;

    fn try_from(v: OneOrMany) -> Result<Self, String> {
        let list = match v {
            OneOrMany::One(c) => vec![c],
            OneOrMany::Many(l) => l,
        };
        if list.is_empty() || list.iter().any(|c| c.trim().is_empty()) {
            return Err(
                "channels.points must be a channel name or a non-empty list of channel names"
                    .into(),
            );
        }
        for (i, c) in list.iter().enumerate() {
            if list[..i].contains(c) {
                return Err(format!("channels.points names `{c}` twice"));
            }
        }
        Ok(PointChannels(list))
    }
}

impl PointChannels {
    /// The channels, in the file's order.
    pub fn names(&self) -> &[String] {
        &self.0
    }
}

/// `[channels]` of the tunnel detector.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TunnelChannels {
    /// Point clouds in: one channel or several.
    pub points: PointChannels,
    /// Inclinometer samples in (kinematic mode).
    pub angles: String,
    /// Statuses out.
    pub status: String,
    /// Labelled clouds out.
    pub labels: String,
}

/// `[program]` of the tunnel detector.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TunnelProgram {
    /// Heartbeat period, seconds.
    pub heartbeat_period: f64,
    /// SCHED_FIFO priority (0 = normal scheduling).
    pub realtime_priority: u8,
    /// Keep freed heap memory for the next frame ([`crate::memory`]).
    pub retain_heap: bool,
    /// Publish the labelled cloud of every frame.
    pub publish_labels: bool,
}

/// `config/tunnel-detector.toml`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TunnelFile {
    /// LCM URL ("" = `$LCM_DEFAULT_URL`, else LCM's default).
    pub lcm_url: String,
    /// The machine description, next to this file unless absolute.
    pub machine_config: String,
    /// `[channels]`.
    pub channels: TunnelChannels,
    /// `[program]`.
    pub program: TunnelProgram,
    /// `[timing]`.
    pub timing: TunnelTiming,
    /// `[inputs]`.
    pub inputs: TunnelInputs,
    /// `[tunnel]`.
    pub tunnel: TunnelConfig,
}

impl TunnelFile {
    /// The session's part of the file.
    pub fn session(&self) -> TunnelSessionConfig {
        TunnelSessionConfig {
            timing: self.timing,
            inputs: self.inputs,
            tunnel: self.tunnel,
        }
    }
}

/// `[channels]` of the truck detector.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TruckChannels {
    /// Inclinometer samples in.
    pub angles: String,
    /// Truck poses in.
    pub truck_pose: String,
    /// The LHD's own poses in.
    pub lhd_pose: String,
    /// Statuses out.
    pub status: String,
}

/// `[program]` of the truck detector.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TruckProgram {
    /// Heartbeat period, seconds.
    pub heartbeat_period: f64,
    /// SCHED_FIFO priority (0 = normal scheduling).
    pub realtime_priority: u8,
}

/// `config/truck-detector.toml`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TruckFile {
    /// LCM URL ("" = `$LCM_DEFAULT_URL`, else LCM's default).
    pub lcm_url: String,
    /// The machine description, next to this file unless absolute.
    pub machine_config: String,
    /// `[channels]`.
    pub channels: TruckChannels,
    /// `[program]`.
    pub program: TruckProgram,
    /// `[timing]`.
    pub timing: TruckTiming,
    /// `[inputs]`.
    pub inputs: TruckInputs,
    /// `[truck]`.
    pub truck: TruckDetectorConfig,
}

impl TruckFile {
    /// The session's part of the file.
    pub fn session(&self) -> TruckSessionConfig {
        TruckSessionConfig {
            timing: self.timing,
            inputs: self.inputs,
            truck: self.truck.clone(),
        }
    }
}

/// What both detector files have.
pub trait DetectorFile: DeserializeOwned {
    /// `machine_config`.
    fn machine_config(&self) -> &str;
    /// Checks what deserialising cannot (ranges), naming the keys.
    fn validate(&self, machine: &MachineConfig) -> Result<()>;
    /// `program.heartbeat_period` and `program.realtime_priority`.
    fn program(&self) -> (f64, u8);
}

fn check_program(heartbeat_period: f64, realtime_priority: u8) -> Result<()> {
    if !(heartbeat_period.is_finite() && heartbeat_period > 0.0) {
        anyhow::bail!(
            "program.heartbeat_period must be a positive number of seconds, got {heartbeat_period}"
        );
    }
    crate::realtime::validate(realtime_priority, "program.realtime_priority")
}

impl DetectorFile for TunnelFile {
    fn machine_config(&self) -> &str {
        &self.machine_config
    }
    fn validate(&self, machine: &MachineConfig) -> Result<()> {
        check_program(
            self.program.heartbeat_period,
            self.program.realtime_priority,
        )?;
        // Building the session checks [timing], [inputs], [tunnel] and the machine.
        lhd_detection::session::TunnelSession::new(&self.session(), machine)?;
        Ok(())
    }
    fn program(&self) -> (f64, u8) {
        (
            self.program.heartbeat_period,
            self.program.realtime_priority,
        )
    }
}

impl DetectorFile for TruckFile {
    fn machine_config(&self) -> &str {
        &self.machine_config
    }
    fn validate(&self, machine: &MachineConfig) -> Result<()> {
        check_program(
            self.program.heartbeat_period,
            self.program.realtime_priority,
        )?;
        lhd_detection::session::TruckSession::new(&self.session(), machine)?;
        Ok(())
    }
    fn program(&self) -> (f64, u8) {
        (
            self.program.heartbeat_period,
            self.program.realtime_priority,
        )
    }
}

/// A detector's file, the machine description it names, and where both came from.
#[derive(Debug, Clone)]
pub struct DetectorConfig<T> {
    /// The detector's file.
    pub file: T,
    /// The machine description.
    pub machine: MachineConfig,
    /// The detector file's path.
    pub path: PathBuf,
    /// The machine description's path.
    pub machine_path: PathBuf,
}

/// `--set` overrides for the machine description (`machine.KEY=VALUE`, prefix removed) and for
/// the detector's own file (the rest).
pub fn split_machine_sets(sets: &[String]) -> (Vec<String>, Vec<String>) {
    let mut own = Vec::new();
    let mut machine = Vec::new();
    for s in sets {
        match s.trim_start().strip_prefix("machine.") {
            Some(rest) => machine.push(rest.to_string()),
            None => own.push(s.clone()),
        }
    }
    (own, machine)
}

/// Loads the detector file at `path` with the `--set` overrides `sets` (those starting with
/// `machine.` go to the machine description), then the machine description it names (looked up
/// next to the file, then in the config folders) or `machine` when given, and validates both.
pub fn load_detector<T: DetectorFile>(
    path: &Path,
    sets: &[String],
    machine: Option<&Path>,
) -> Result<DetectorConfig<T>> {
    let (own, machine_sets) = split_machine_sets(sets);
    let file: T = crate::config::load(path, &own)?;
    let machine_path = match machine {
        Some(p) => p.to_path_buf(),
        None => find_beside(file.machine_config(), path)?,
    };
    let mc: MachineConfig = crate::config::load(&machine_path, &machine_sets)
        .with_context(|| format!("machine description {}", machine_path.display()))?;
    file.validate(&mc)
        .with_context(|| format!("{} with {}", path.display(), machine_path.display()))?;
    Ok(DetectorConfig {
        file,
        machine: mc,
        path: path.to_path_buf(),
        machine_path,
    })
}

/// `name` as given when absolute or when it exists, else next to `config_file`, else in the
/// config folders.
pub fn find_beside(name: &str, config_file: &Path) -> Result<PathBuf> {
    let p = PathBuf::from(name);
    if p.is_absolute() {
        return Ok(p);
    }
    if let Some(dir) = config_file.parent() {
        let q = dir.join(name);
        if q.is_file() {
            return Ok(q);
        }
    }
    if p.is_file() {
        return Ok(p);
    }
    crate::config::default_path(name)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shipped(name: &str) -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../config")
            .join(name)
    }

    #[test]
    fn both_shipped_files_load_and_overrides_reach_each_file() {
        let t: DetectorConfig<TunnelFile> = load_detector(
            &shipped("tunnel-detector.toml"),
            &[
                "tunnel.mode=paper".into(),
                "tunnel.thresholds.collision=0.12".into(),
                "machine.lidars.0.position=[-2.0, 0.0, 2.7]".into(),
            ],
            None,
        )
        .unwrap();
        assert_eq!(t.file.tunnel.mode, lhd_detection::tunnel::Mode::Paper);
        assert_eq!(t.file.tunnel.thresholds.collision, 0.12);
        assert_eq!(t.machine.lidars[0].position, [-2.0, 0.0, 2.7]);
        let k: DetectorConfig<TruckFile> = load_detector(
            &shipped("truck-detector.toml"),
            &["truck.thresholds.collision=0.2".into()],
            None,
        )
        .unwrap();
        assert_eq!(k.file.truck.thresholds.collision, 0.2);
        assert_eq!(k.machine_path, t.machine_path);
        // The same concept has the same key in both files.
        for key in [
            "timing.angle_period=0.01",
            "timing.stale_periods=4",
            "inputs.clock_tolerance=0.01",
            "inputs.accept_degraded_sensors=true",
            "program.heartbeat_period=2",
        ] {
            load_detector::<TunnelFile>(&shipped("tunnel-detector.toml"), &[key.into()], None)
                .unwrap_or_else(|e| panic!("tunnel {key}: {e:#}"));
            load_detector::<TruckFile>(&shipped("truck-detector.toml"), &[key.into()], None)
                .unwrap_or_else(|e| panic!("truck {key}: {e:#}"));
        }
    }

    #[test]
    fn bad_values_and_misspelled_keys_are_errors_naming_them() {
        for (file, set, needle) in [
            (
                "tunnel-detector.toml",
                "tunnel.kinematic.bucket_margin=0.3",
                "bucket_margin",
            ),
            (
                "tunnel-detector.toml",
                "tunnel.voxel_leaf_size=0.2",
                "voxel_leaf_size",
            ),
            (
                "tunnel-detector.toml",
                "timing.lidar_period=0",
                "timing.lidar_period",
            ),
            (
                "tunnel-detector.toml",
                "timing.angle_history=1",
                "timing.angle_history",
            ),
            ("tunnel-detector.toml", "machine.lidars.0.id=\"\"", ""),
            (
                "truck-detector.toml",
                "truck.clearance_margin=-1",
                "clearance_margin",
            ),
            (
                "truck-detector.toml",
                "timing.truck_pose_period=-0.1",
                "timing.truck_pose_period",
            ),
            (
                "truck-detector.toml",
                "inputs.clock_tolerance=nan",
                "inputs.clock_tolerance",
            ),
            (
                "truck-detector.toml",
                "program.realtime_priority=120",
                "realtime_priority",
            ),
            (
                "truck-detector.toml",
                "program.watchdog_period_s=0.1",
                "watchdog_period_s",
            ),
        ] {
            let r = if file.starts_with("tunnel") {
                load_detector::<TunnelFile>(&shipped(file), &[set.into()], None).map(|_| ())
            } else {
                load_detector::<TruckFile>(&shipped(file), &[set.into()], None).map(|_| ())
            };
            if needle.is_empty() {
                // An empty id is accepted: nothing sends it, frames of other ids are FAULT.
                continue;
            }
            let e = format!("{:#}", r.expect_err(set));
            assert!(e.contains(needle), "{set}: {e}");
        }
    }

    #[test]
    fn the_built_in_defaults_are_the_shipped_files() {
        let t: DetectorConfig<TunnelFile> =
            load_detector(&shipped("tunnel-detector.toml"), &[], None).unwrap();
        assert_eq!(t.file.tunnel, TunnelConfig::default());
        assert_eq!(
            t.machine.inclinometer_lag,
            lhd_kinematics::LagConfig::default()
        );
    }

    /// Every "(default X)" / "Default X." in a shipped file's comments is the value of the key
    /// it documents (the key line after the comment block).
    #[test]
    fn documented_defaults_are_the_values() {
        for name in [
            "tunnel-detector.toml",
            "truck-detector.toml",
            "machine.toml",
            "sim.toml",
            "eval.toml",
            "logger.toml",
            "launch.toml",
        ] {
            let path = shipped(name);
            let Ok(text) = std::fs::read_to_string(&path) else {
                continue;
            };
            crate::config::check_documented_defaults(&text)
                .unwrap_or_else(|e| panic!("{name}: {e}"));
        }
    }
}
