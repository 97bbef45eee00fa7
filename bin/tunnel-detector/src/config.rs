//! `config/tunnel-detector.toml` and the machine file it names.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use lhd_detection::tunnel::TunnelConfig;
use lhd_kinematics::MachineConfig;
use serde::Deserialize;

/// Channel names.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Channels {
    pub points: String,
    pub angles: String,
    pub status: String,
    pub labels: String,
}

/// Periods and time-outs (seconds).
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Timing {
    pub lidar_period: f64,
    pub frame_timeout_periods: f64,
    pub angle_period: f64,
    pub angle_timeout_periods: f64,
    pub angle_history: usize,
    pub heartbeat_period: f64,
    /// SCHED_FIFO priority of the detector's threads (0 = normal scheduling).
    #[serde(default)]
    pub realtime_priority: u8,
    /// Keep freed heap memory for the next frame (glibc's tunables, see `lhd_app::memory`).
    #[serde(default = "lhd_app::config::yes")]
    pub retain_heap: bool,
}

/// Optional outputs.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Output {
    pub publish_labels: bool,
}

/// The file as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct Raw {
    lcm_url: String,
    machine_config: String,
    channels: Channels,
    timing: Timing,
    output: Output,
    tunnel: TunnelConfig,
}

/// The validated configuration.
#[derive(Debug, Clone)]
pub struct Config {
    pub lcm_url: String,
    pub channels: Channels,
    pub timing: Timing,
    pub output: Output,
    pub tunnel: TunnelConfig,
    pub machine: MachineConfig,
}

impl Config {
    /// Loads `--config` (or the default file) with the `--set` overrides; overrides starting
    /// with `machine.` go to the machine file.
    pub fn load(args: &lhd_app::cli::CommonArgs) -> Result<Config> {
        let (own, machine_sets): (Vec<String>, Vec<String>) = args
            .set
            .iter()
            .cloned()
            .partition(|s| !s.starts_with("machine."));
        let machine_sets: Vec<String> = machine_sets
            .iter()
            .map(|s| s["machine.".len()..].to_string())
            .collect();
        let path = match &args.config {
            Some(p) => p.clone(),
            None => lhd_app::config::default_path("tunnel-detector.toml")?,
        };
        let raw: Raw = lhd_app::config::load(&path, &own)?;
        tracing::info!("configuration: {}", path.display());
        let machine_path = find_beside(&raw.machine_config, &path)?;
        let machine: MachineConfig = lhd_app::config::load(&machine_path, &machine_sets)?;
        tracing::info!("machine: {}", machine_path.display());
        let t = &raw.timing;
        for (name, v) in [
            ("timing.lidar_period", t.lidar_period),
            ("timing.frame_timeout_periods", t.frame_timeout_periods),
            ("timing.angle_period", t.angle_period),
            ("timing.angle_timeout_periods", t.angle_timeout_periods),
            ("timing.heartbeat_period", t.heartbeat_period),
        ] {
            if !(v.is_finite() && v > 0.0) {
                bail!(
                    "{}: {name} must be a positive number of seconds, got {v}",
                    path.display()
                );
            }
        }
        lhd_app::realtime::validate(t.realtime_priority, "timing.realtime_priority")
            .with_context(|| path.display().to_string())?;
        if t.angle_history < 2 {
            bail!(
                "{}: timing.angle_history must be at least 2",
                path.display()
            );
        }
        raw.tunnel
            .validate()
            .with_context(|| format!("{}: [tunnel]", path.display()))?;
        Ok(Config {
            lcm_url: raw.lcm_url,
            channels: raw.channels,
            timing: raw.timing,
            output: raw.output,
            tunnel: raw.tunnel,
            machine,
        })
    }
}

/// `name` as given when it exists or is absolute, else next to `config_file`, else in the
/// config folders.
fn find_beside(name: &str, config_file: &Path) -> Result<PathBuf> {
    let p = PathBuf::from(name);
    if p.is_absolute() || p.is_file() {
        return Ok(p);
    }
    if let Some(dir) = config_file.parent() {
        let q = dir.join(name);
        if q.is_file() {
            return Ok(q);
        }
    }
    lhd_app::config::default_path(name)
}

/// The URL to use, with a large receive buffer unless the URL sets one (point clouds are
/// dropped silently with the kernel's default buffer).
pub fn large_buffer_url(url: Option<String>) -> Result<String> {
    let url = url.unwrap_or_else(|| lcm::DEFAULT_URL.to_string());
    if !url.starts_with("udpm://") {
        return Ok(url);
    }
    let parsed: lcm::udpm::UdpmUrl = url.parse().with_context(|| format!("LCM URL {url}"))?;
    Ok(match parsed.recv_buf_size {
        Some(_) => url,
        None => parsed
            .with_recv_buf_size(lcm::udpm::LARGE_RECV_BUF)
            .to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn large_buffer_is_added_unless_set() {
        assert_eq!(
            large_buffer_url(Some("udpm://239.255.76.67:7700?ttl=0".into())).unwrap(),
            "udpm://239.255.76.67:7700?ttl=0&recv_buf_size=4194304"
        );
        assert_eq!(
            large_buffer_url(Some(
                "udpm://239.255.76.67:7700?ttl=0&recv_buf_size=1000".into()
            ))
            .unwrap(),
            "udpm://239.255.76.67:7700?ttl=0&recv_buf_size=1000"
        );
        assert!(
            large_buffer_url(None)
                .unwrap()
                .contains("recv_buf_size=4194304")
        );
        assert_eq!(large_buffer_url(Some("memq://".into())).unwrap(), "memq://");
        assert!(large_buffer_url(Some("udpm://1.2.3.4:7667".into())).is_err());
    }

    #[test]
    fn shipped_config_loads_and_overrides_apply() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config");
        let args = lhd_app::cli::CommonArgs {
            config: Some(dir.join("tunnel-detector.toml")),
            set: vec![
                "tunnel.mode=paper".into(),
                "tunnel.thresholds.collision=0.12".into(),
                "machine.lidar_mount.position=[-2.0, 0.0, 2.7]".into(),
            ],
            ..Default::default()
        };
        let c = Config::load(&args).unwrap();
        assert_eq!(c.tunnel.mode, lhd_detection::tunnel::Mode::Paper);
        assert_eq!(c.tunnel.thresholds.collision, 0.12);
        assert_eq!(c.machine.lidar_mount.position, [-2.0, 0.0, 2.7]);
        let bad = lhd_app::cli::CommonArgs {
            set: vec!["tunnel.kinematic.bucket_margin=0.3".into()],
            ..args.clone()
        };
        assert!(Config::load(&bad).is_err());
        let typo = lhd_app::cli::CommonArgs {
            set: vec!["tunnel.voxel_leaf_size=0.2".into()],
            ..args
        };
        assert!(Config::load(&typo).is_err());
    }
}
