//! `config/ouster-publisher.toml`: every key documented there.

use std::path::{Path, PathBuf};

use anyhow::{Result, bail};
use lhd_ouster::{AssemblerConfig, IntensityField, TimeSource};
use serde::Deserialize;

/// The whole file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// `[ouster]`.
    pub ouster: OusterConfig,
    /// `[output]`.
    pub output: OutputConfig,
}

/// `[ouster]`: the sensor and its packets.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OusterConfig {
    pub metadata: String,
    pub bind_address: String,
    pub udp_port: u16,
    pub multicast_group: String,
    pub recv_buffer_bytes: usize,
    pub min_column_fraction: f64,
    pub intensity: Intensity,
    pub second_return: bool,
    pub check_init_id: bool,
    pub time_source: Clock,
    pub sensor_time_offset_s: f64,
    pub frame_timeout_ms: u64,
    pub stale_after_s: f64,
}

/// `[output]`: where the frames go.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputConfig {
    pub channel: String,
    pub sensor_id: String,
    pub lcm_url: String,
    pub heartbeat_period_s: f64,
}

/// `ouster.intensity`.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Intensity {
    Reflectivity,
    Signal,
    NearIr,
    None,
}

/// `ouster.time_source`.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Clock {
    Auto,
    Sensor,
    Host,
}

impl Config {
    /// Checks the ranges the types do not.
    pub fn validate(&self) -> Result<()> {
        let o = &self.ouster;
        if !(o.min_column_fraction > 0.0 && o.min_column_fraction <= 1.0) {
            bail!(
                "ouster.min_column_fraction = {} is not in (0, 1]",
                o.min_column_fraction
            );
        }
        if !o.sensor_time_offset_s.is_finite() {
            bail!("ouster.sensor_time_offset_s must be finite");
        }
        if o.frame_timeout_ms == 0 {
            bail!("ouster.frame_timeout_ms must be positive");
        }
        if !(o.stale_after_s > 0.0 && o.stale_after_s.is_finite()) {
            bail!("ouster.stale_after_s must be positive");
        }
        if !(self.output.heartbeat_period_s > 0.0 && self.output.heartbeat_period_s.is_finite()) {
            bail!("output.heartbeat_period_s must be positive");
        }
        if self.output.channel.is_empty() || self.output.sensor_id.is_empty() {
            bail!("output.channel and output.sensor_id must not be empty");
        }
        if !o.multicast_group.is_empty() {
            let ip: std::net::Ipv4Addr = o.multicast_group.parse().map_err(|_| {
                anyhow::anyhow!(
                    "ouster.multicast_group `{}` is not an IPv4 address",
                    o.multicast_group
                )
            })?;
            if !ip.is_multicast() {
                bail!("ouster.multicast_group {ip} is not a multicast address");
            }
        }
        Ok(())
    }

    /// What the frame assembler needs.
    pub fn assembler(&self) -> AssemblerConfig {
        let o = &self.ouster;
        AssemblerConfig {
            min_column_fraction: o.min_column_fraction,
            intensity: match o.intensity {
                Intensity::Reflectivity => IntensityField::Reflectivity,
                Intensity::Signal => IntensityField::Signal,
                Intensity::NearIr => IntensityField::NearIr,
                Intensity::None => IntensityField::None,
            },
            second_return: o.second_return,
            check_init_id: o.check_init_id,
        }
    }

    /// `ouster.time_source`.
    pub fn time_source(&self) -> TimeSource {
        match self.ouster.time_source {
            Clock::Auto => TimeSource::Auto,
            Clock::Sensor => TimeSource::Sensor,
            Clock::Host => TimeSource::Host,
        }
    }

    /// The metadata file: `--metadata`, else `ouster.metadata` relative to the config's folder.
    pub fn metadata_path(&self, cli: Option<&Path>, config_path: &Path) -> Result<PathBuf> {
        if let Some(p) = cli {
            return Ok(p.to_path_buf());
        }
        if self.ouster.metadata.is_empty() {
            bail!(
                "no sensor metadata: pass --metadata FILE.json or set ouster.metadata in {}",
                config_path.display()
            );
        }
        let p = PathBuf::from(&self.ouster.metadata);
        Ok(if p.is_relative() {
            config_path.parent().unwrap_or(Path::new(".")).join(p)
        } else {
            p
        })
    }

    /// The lidar port: `ouster.udp_port`, else the metadata's, else 7502.
    pub fn lidar_port(&self, from_metadata: Option<u16>) -> u16 {
        match self.ouster.udp_port {
            0 => from_metadata.unwrap_or(7502),
            p => p,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shipped(overrides: &[&str]) -> Result<Config> {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/ouster-publisher.toml");
        let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
        let c: Config = lhd_app::config::load(&path, &o)?;
        c.validate()?;
        Ok(c)
    }

    #[test]
    fn the_shipped_file_loads_and_overrides_apply() {
        let c = shipped(&[]).unwrap();
        assert_eq!(c.output.channel, "LIDAR_POINTS");
        assert_eq!(c.output.sensor_id, "lidar");
        assert_eq!(c.time_source(), TimeSource::Auto);
        assert_eq!(c.assembler(), AssemblerConfig::default());
        assert_eq!(c.lidar_port(None), 7502);
        assert_eq!(c.lidar_port(Some(7000)), 7000);
        let c = shipped(&[
            "ouster.intensity=signal",
            "ouster.time_source=host",
            "ouster.udp_port=9000",
            "output.sensor_id=lidar_left",
        ])
        .unwrap();
        assert_eq!(c.assembler().intensity, IntensityField::Signal);
        assert_eq!(c.time_source(), TimeSource::Host);
        assert_eq!(c.lidar_port(Some(7000)), 9000);
        assert_eq!(c.output.sensor_id, "lidar_left");
    }

    #[test]
    fn bad_values_are_errors_that_name_the_key() {
        for (o, key) in [
            ("ouster.min_column_fraction=0", "min_column_fraction"),
            ("ouster.min_column_fraction=1.5", "min_column_fraction"),
            ("ouster.intensity=colour", "colour"),
            ("ouster.udp_prot=1", "udp_prot"),
            ("ouster.multicast_group=10.0.0.1", "multicast"),
            ("output.heartbeat_period_s=0", "heartbeat_period_s"),
        ] {
            let e = format!("{:#}", shipped(&[o]).unwrap_err());
            assert!(e.contains(key), "{o}: {e}");
        }
    }

    #[test]
    fn the_metadata_path_is_relative_to_the_config_file() {
        let c = shipped(&["ouster.metadata=sensors/os1.json"]).unwrap();
        let p = c
            .metadata_path(None, Path::new("/etc/lhd/ouster-publisher.toml"))
            .unwrap();
        assert_eq!(p, Path::new("/etc/lhd/sensors/os1.json"));
        let p = c
            .metadata_path(Some(Path::new("x.json")), Path::new("/etc/a.toml"))
            .unwrap();
        assert_eq!(p, Path::new("x.json"));
        let c = shipped(&[]).unwrap();
        assert!(c.metadata_path(None, Path::new("a.toml")).is_err());
    }
}
