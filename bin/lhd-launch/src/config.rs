//! The launch file.

use anyhow::Result;
use lhd_app::exit::usage;
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// `config/launch.toml`. Paths in it are relative to the folder of the launch file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LaunchConfig {
    /// Seconds to run; 0 runs until Ctrl-C.
    pub duration_s: f64,
    /// Scenario file, substituted for `{scenario}` in the programs' arguments.
    pub scenario: String,
    /// Parent folder of the run folders (`{out}` is `out_dir/launch-<unix time>`).
    pub out_dir: String,
    /// The launch file's folder (`{dir}` in arguments), set by [`LaunchConfig::resolve_paths`].
    #[serde(skip)]
    pub dir: PathBuf,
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
    /// Program: a workspace binary name (found beside lhd-launch, else on PATH) or a path
    /// (relative to the launch file's folder).
    pub program: String,
    /// Arguments; `{scenario}`, `{out}`, `{url}` and `{dir}` (the launch file's folder) are
    /// substituted. `--lcm-url {url}` is added unless `pass_url = false`.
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

/// `path` relative to `dir` (unchanged when absolute), with `.` and `..` taken out.
fn under(dir: &Path, path: &str) -> String {
    use std::path::Component;
    let p = Path::new(path);
    if p.is_absolute() {
        return path.to_owned();
    }
    let mut out = PathBuf::new();
    for c in dir.join(p).components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir
                if matches!(out.components().next_back(), Some(Component::Normal(_))) =>
            {
                out.pop();
            }
            other => out.push(other),
        }
    }
    out.display().to_string()
}

impl LaunchConfig {
    /// Makes the launch file's relative paths (`scenario`, `out_dir`, programs given as paths)
    /// relative to its folder `dir`, so that the launch works from any folder.
    pub fn resolve_paths(&mut self, dir: &Path) {
        self.dir = dir.to_path_buf();
        self.scenario = under(dir, &self.scenario);
        self.out_dir = under(dir, &self.out_dir);
        for p in &mut self.processes {
            if Path::new(&p.program).components().count() > 1 {
                p.program = under(dir, &p.program);
            }
        }
    }

    /// Checks values that serde cannot, and that the scenario exists. Every error is a usage
    /// error (exit status 2).
    pub fn validate(&self) -> Result<()> {
        if !self.duration_s.is_finite() || self.duration_s < 0.0 {
            return Err(usage(format!(
                "the duration must be >= 0 seconds (0 runs until Ctrl-C), got {}",
                self.duration_s
            )));
        }
        if !self.display.refresh_s.is_finite() || self.display.refresh_s <= 0.0 {
            return Err(usage("display.refresh_s must be > 0"));
        }
        if !self.stop_timeout_s.is_finite() || self.stop_timeout_s < 0.0 {
            return Err(usage("stop_timeout_s must be >= 0"));
        }
        if self.processes.iter().filter(|p| p.enabled).count() == 0 {
            return Err(usage(
                "the launch file starts no program ([[process]] entries)",
            ));
        }
        let mut names: Vec<&str> = self.processes.iter().map(|p| p.name.as_str()).collect();
        names.sort();
        if let Some(w) = names.windows(2).find(|w| w[0] == w[1]) {
            return Err(usage(format!("two processes are named `{}`", w[0])));
        }
        let uses_scenario = self
            .processes
            .iter()
            .filter(|p| p.enabled)
            .any(|p| p.args.iter().any(|a| a.contains("{scenario}")));
        if uses_scenario && !Path::new(&self.scenario).is_file() {
            return Err(usage(format!(
                "scenario file {} not found (`scenario` of the launch file is relative to its \
                 folder; --scenario to the current folder)",
                self.scenario
            )));
        }
        Ok(())
    }

    /// This run's folder.
    pub fn run_dir(&self) -> PathBuf {
        let t = lhd_app::clock::now_utime() / 1_000_000;
        PathBuf::from(&self.out_dir).join(format!("launch-{t}"))
    }
}

#[cfg(test)]
mod tests {
    use super::under;
    use std::path::Path;

    #[test]
    fn paths_are_made_relative_to_the_launch_file() {
        let d = Path::new("/repo/config");
        assert_eq!(
            under(d, "scenarios/a.toml"),
            "/repo/config/scenarios/a.toml"
        );
        assert_eq!(under(d, "../out"), "/repo/out");
        assert_eq!(under(d, "./x/../y"), "/repo/config/y");
        assert_eq!(under(d, "/abs/s.toml"), "/abs/s.toml");
        assert_eq!(under(Path::new("config"), "../out"), "out");
    }
}
