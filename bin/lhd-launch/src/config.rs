//! The launch file.

use anyhow::{Result, bail};
use serde::Deserialize;
use std::path::PathBuf;

/// `config/launch.toml`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LaunchConfig {
    /// Seconds to run; 0 runs until Ctrl-C.
    pub duration_s: f64,
    /// Scenario file, substituted for `{scenario}` in the programs' arguments.
    pub scenario: String,
    /// Parent folder of the run folders (`{out}` is `out_dir/launch-<unix time>`).
    pub out_dir: String,
    /// Seconds a program gets to exit after SIGINT before it is killed.
    pub stop_timeout_s: f64,
    /// The private multicast bus.
    pub network: Network,
    /// The live view.
    pub display: Display,
    /// The programs, started in this order.
    #[serde(rename = "process")]
    pub processes: Vec<Process>,
}

/// Where the programs talk.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Network {
    /// Multicast group.
    pub group: std::net::Ipv4Addr,
    /// UDP port; 0 picks a free one, private to this launch.
    pub port: u16,
    /// Multicast TTL: 0 stays on this host, 1 reaches the machine's LAN.
    pub ttl: u8,
    /// Receive buffer asked of the kernel, bytes (point clouds are about 1.4 MB).
    pub recv_buf_size: usize,
}

impl Network {
    /// The udpm URL.
    pub fn url(&self) -> String {
        let port = if self.port == 0 {
            lcm::udpm::free_port()
        } else {
            self.port
        };
        lcm::udpm::UdpmUrl::new(self.group, port)
            .with_ttl(self.ttl)
            .with_recv_buf_size(self.recv_buf_size)
            .to_string()
    }
}

/// The live view and the summary.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Display {
    /// Seconds between live lines.
    pub refresh_s: f64,
    /// A detector silent this long is shown as SILENT.
    pub silent_after_s: f64,
    /// Largest gap between a status's source stamp and the nearest truth sample, seconds.
    pub truth_match_s: f64,
}

/// One program to start.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Process {
    /// Name shown to the user and used for its log file.
    pub name: String,
    /// Program: a workspace binary name (found beside lhd-launch) or a path.
    pub program: String,
    /// Arguments; `{scenario}`, `{out}` and `{url}` are substituted. `--lcm-url {url}` is added
    /// unless `pass_url = false`.
    #[serde(default)]
    pub args: Vec<String>,
    /// Seconds to wait after starting the previous program.
    #[serde(default)]
    pub start_delay_s: f64,
    /// Add `--lcm-url URL` to the arguments.
    #[serde(default = "lhd_app::config::yes")]
    pub pass_url: bool,
    /// Set to false to keep an entry in the file without starting it.
    #[serde(default = "lhd_app::config::yes")]
    pub enabled: bool,
}

impl LaunchConfig {
    /// Checks values that serde cannot.
    pub fn validate(&self) -> Result<()> {
        if !self.duration_s.is_finite() || self.duration_s < 0.0 {
            bail!("duration_s must be >= 0, got {}", self.duration_s);
        }
        if !self.display.refresh_s.is_finite() || self.display.refresh_s <= 0.0 {
            bail!("display.refresh_s must be > 0");
        }
        if !self.stop_timeout_s.is_finite() || self.stop_timeout_s < 0.0 {
            bail!("stop_timeout_s must be >= 0");
        }
        if self.processes.iter().filter(|p| p.enabled).count() == 0 {
            bail!("the launch file starts no program ([[process]] entries)");
        }
        let mut names: Vec<&str> = self.processes.iter().map(|p| p.name.as_str()).collect();
        names.sort();
        if let Some(w) = names.windows(2).find(|w| w[0] == w[1]) {
            bail!("two processes are named `{}`", w[0]);
        }
        Ok(())
    }

    /// This run's folder.
    pub fn run_dir(&self) -> PathBuf {
        let t = lhd_app::clock::now_utime() / 1_000_000;
        PathBuf::from(&self.out_dir).join(format!("launch-{t}"))
    }
}
