//! What `lidar-publisher` and `angle-publisher` share (angle-publisher includes this file with
//! `#[path]`): loading `config/sim.toml` and the scenario, the time model, pacing, messages.
//!
//! # Time model
//! Both programs map the wall clock to scenario time with the same [`Timeline`]: by default
//! scenario time = (microseconds since the Unix epoch) modulo (scenario length), so two publishers
//! started at different moments, even on different machines with synchronised clocks, put the
//! machine in the same state at the same instant without talking to each other. `--start-utime U`
//! moves scenario time 0 to the clock time U (both programs must be given the same U), `--once`
//! plays the scenario once from its start (holding the last state afterwards) instead of looping.
//! Messages are stamped at epoch-aligned instants (k * period): 10 Hz scans at 0.0, 0.1, 0.2 s,
//! truth and truck pose at the same instants, 50 Hz angles at every 20 ms. A scan is computed
//! before its instant (lidar-publisher's `schedule.rs` says when) and published when it comes,
//! so its `utime` is the instant the scene was in that state. Sensor noise is keyed by the
//! message instant, so every loop has fresh noise and a given instant is reproducible.

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, Result};
use lhd_app::cli::CommonArgs;
use lhd_app::exit::UsageContext;
use lhd_sim::config::PublishersConfig;
use lhd_sim::key::{Layer, line_of, locate};
use lhd_sim::{Scenario, ScenarioFile, SimConfig, SimError, Simulation, Timeline};

/// Flags of the simulator source, shared by both publishers.
#[derive(Debug, Clone, clap::Args)]
pub struct SimArgs {
    /// Scenario file (TOML keyframes). Default: `publishers.scenario` of the configuration,
    /// looked up in the configuration folder.
    #[arg(long, value_name = "FILE")]
    pub scenario: Option<PathBuf>,
    /// Sensor-noise seed. Default: `publishers.seed`.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Clock time (microseconds since the Unix epoch) of scenario time 0. Default: 0, i.e.
    /// scenario time = wall-clock time modulo the scenario's length.
    #[arg(long, value_name = "UTIME")]
    pub start_utime: Option<i64>,
    /// Play the scenario once from `--start-utime` (default: now) instead of looping.
    #[arg(long)]
    pub once: bool,
    /// Stop after this many seconds (default: forever; with `--out`: one scenario length, or
    /// until its end with `--once`).
    #[arg(long, value_name = "SECONDS")]
    pub duration: Option<f64>,
    /// Write the messages straight into this LCM log, faster than real time, instead of
    /// publishing them.
    #[arg(long, value_name = "FILE")]
    pub out: Option<PathBuf>,
    /// Replace an existing `--out` file.
    #[arg(long)]
    pub overwrite: bool,
}

/// The loaded simulator and its settings.
pub struct Setup {
    /// The simulation.
    pub sim: Simulation,
    /// The `[publishers]` section.
    pub publishers: PublishersConfig,
    /// The time model.
    pub timeline: Timeline,
}

/// Keys of `[publishers]` that only lidar-publisher reads and validates (its scan scheduling,
/// see its `schedule.rs`). `lhd_sim::config::PublishersConfig` accepts them as optional values
/// for the other readers of the file; they are taken out of the table and read here first.
pub const LIDAR_ONLY_KEYS: [&str; 6] = [
    "lidar_schedule",
    "lidar_lead_percentile",
    "lidar_lead_factor",
    "lidar_lead_margin_ms",
    "lidar_lead_window",
    "lidar_quiet_ms",
];

/// The path of `sim.toml`: `--config`, else the default file.
fn config_path(common: &CommonArgs) -> Result<PathBuf> {
    match &common.config {
        Some(p) => Ok(p.clone()),
        None => lhd_app::config::default_path("sim.toml"),
    }
}

/// `sim.toml` (`--config`, else the default file) as a TOML table, with the `--set` overrides
/// and then `extra` applied; also returns its path.
pub fn config_table(common: &CommonArgs, extra: &[String]) -> Result<(toml::Table, PathBuf)> {
    let path = config_path(common)?;
    let mut set = common.set.clone();
    set.extend(extra.iter().cloned());
    let table: toml::Table = lhd_app::config::load(&path, &set)?;
    Ok((table, path))
}

/// The simulator configuration from a table, without the [`LIDAR_ONLY_KEYS`].
fn sim_config(mut table: toml::Table, path: &Path) -> Result<SimConfig> {
    if let Some(toml::Value::Table(p)) = table.get_mut("publishers") {
        for k in LIDAR_ONLY_KEYS {
            p.remove(k);
        }
    }
    toml::Value::Table(table)
        .try_into()
        .map_err(|e| anyhow::anyhow!("{}: {}", path.display(), e.to_string().trim_end()))
        .context("invalid configuration")
        .usage()
}

/// The simulator configuration (`sim.toml` with the overrides, see [`config_table`]), without
/// the [`LIDAR_ONLY_KEYS`]. (lidar-publisher's `--scans` reads it; angle-publisher, which includes
/// this file, does not.)
#[allow(dead_code)]
pub fn load_sim_config(common: &CommonArgs, extra: &[String]) -> Result<(SimConfig, PathBuf)> {
    let (table, path) = config_table(common, extra)?;
    let config = sim_config(table, &path)?;
    tracing::info!("configuration: {}", path.display());
    Ok((config, path))
}

/// Loads `sim.toml` and the scenario, whose `[sim]` overrides apply over the file and under the
/// command line's (`--set`, then `extra`). A value out of range is an error naming the file and
/// line (or the `--set`) that gave it, and its key.
pub fn load(common: &CommonArgs, args: &SimArgs, extra: &[String]) -> Result<Setup> {
    // The scenario's file: --scenario, or [publishers] scenario (after the command line's --set).
    let (first, config_path) = config_table(common, extra)?;
    let sim_text = std::fs::read_to_string(&config_path)
        .with_context(|| format!("cannot read configuration file {}", config_path.display()))
        .usage()?;
    let sim_name = config_path.display().to_string();
    let mut cli_set = common.set.clone();
    cli_set.extend(extra.iter().cloned());
    let scenario_path = match &args.scenario {
        Some(p) => p.clone(),
        None => {
            let rel = first
                .get("publishers")
                .and_then(|p| p.get("scenario"))
                .and_then(|s| s.as_str())
                .context("the configuration has no [publishers] scenario")
                .usage()?;
            config_path.parent().unwrap_or(Path::new(".")).join(rel)
        }
    };
    let scenario_text = std::fs::read_to_string(&scenario_path)
        .with_context(|| format!("cannot read scenario {}", scenario_path.display()))
        .usage()?;
    let scenario_name = scenario_path.display().to_string();
    let mut file: ScenarioFile = toml::from_str(&scenario_text)
        .with_context(|| format!("scenario {}", scenario_path.display()))
        .usage()?;
    let scenario_set = file.sim_set();
    file.sim.clear();
    let mut set = scenario_set.clone();
    set.extend(cli_set.iter().cloned());
    let table: toml::Table = lhd_app::config::load_str(&sim_text, &sim_name, &set)
        .with_context(|| format!("with the [sim] of scenario {scenario_name}"))
        .usage()?;
    let mut config = sim_config(table, &config_path)?;
    tracing::info!("configuration: {}", config_path.display());
    if !scenario_set.is_empty() {
        tracing::info!("scenario {scenario_name} sets {}", scenario_set.join(" "));
    }
    let publishers = config
        .publishers
        .take()
        .context("the configuration has no [publishers] section")
        .usage()?;
    if !(publishers.heartbeat_period_s > 0.0
        && publishers.truth_rate_hz > 0.0
        && publishers.scans_rate_hz > 0.0
        && (0.0..=1.0).contains(&publishers.behind_warning_fraction))
    {
        return Err(lhd_app::exit::usage(format!(
            "{}: [publishers] needs positive periods and rates and a warning fraction in [0, 1]",
            config_path.display()
        )));
    }
    // Where a bad value came from: the scenario file for its own keys; for the configuration's,
    // the last of sim.toml, the scenario's [sim] and the command line that set it.
    let layers = [
        Layer::File {
            name: &sim_name,
            text: &sim_text,
        },
        Layer::Overrides {
            name: &scenario_name,
            text: &scenario_text,
            table: "sim",
        },
        Layer::Set {
            name: "--set",
            set: &cli_set,
        },
    ];
    let located = |e: SimError| -> anyhow::Error {
        let at = match &e {
            SimError::ScenarioValue { key, .. } => {
                line_of(&scenario_text, key).map(|l| format!("{scenario_name}:{l}"))
            }
            SimError::ConfigValue { key, .. } => locate(key, &layers),
            _ => None,
        };
        match at {
            Some(at) => anyhow::anyhow!("{at}: {e}"),
            None => anyhow::anyhow!(e),
        }
    };
    let scenario = Scenario::new(file, config.scene.truck_pose)
        .map_err(located)
        .usage()?;
    let seed = args.seed.unwrap_or(publishers.seed);
    let sim = Simulation::new(config, scenario, seed)
        .map_err(located)
        .context("cannot build the simulated mine")
        .usage()?;
    let start = match (args.start_utime, args.once) {
        (Some(u), _) => u,
        (None, true) => lhd_app::clock::now_utime(),
        (None, false) => 0,
    };
    let timeline = Timeline::new(start, sim.duration(), !args.once);
    tracing::info!(
        "scenario {} ({}, {:.1} s) from {}, seed {seed}, {}",
        sim.scenario().name(),
        sim.scenario().description(),
        sim.duration(),
        scenario_path.display(),
        if args.once {
            format!("played once from utime {start}")
        } else if start == 0 {
            "looped on the wall clock (epoch-aligned)".to_string()
        } else {
            format!("looped from utime {start}")
        }
    );
    Ok(Setup {
        sim,
        publishers,
        timeline,
    })
}

/// The clock-time span `[begin, end)` to write with `--out`: from `--start-utime` (or now; with
/// `--once`, the scenario's start) for `--duration` seconds, by default one scenario length.
pub fn offline_span(args: &SimArgs, setup: &Setup) -> (i64, i64) {
    let begin = if args.once {
        setup.timeline.start_utime
    } else {
        args.start_utime.unwrap_or_else(lhd_app::clock::now_utime)
    };
    let len = args
        .duration
        .map(|d| (d * 1e6).round() as i64)
        .unwrap_or(setup.timeline.duration_us);
    (begin, begin.saturating_add(len.max(0)))
}

/// First multiple of `period` strictly after `utime`.
pub fn next_slot(utime: i64, period: i64) -> i64 {
    utime.div_euclid(period) + 1
}

/// Sleeps until the wall clock reaches `utime` (in slices, so a shutdown is noticed); returns
/// false when the shutdown flag was raised.
pub fn sleep_until(utime: i64, shutdown: &lhd_app::shutdown::Shutdown) -> bool {
    loop {
        if shutdown.requested() {
            return false;
        }
        let now = lhd_app::clock::now_utime();
        if now >= utime {
            return true;
        }
        let wait = (utime - now).min(50_000);
        std::thread::sleep(Duration::from_micros(wait as u64));
    }
}

/// A progress bar for `--out` runs.
pub fn progress(total: u64, what: &str) -> indicatif::ProgressBar {
    let pb = indicatif::ProgressBar::new(total);
    let style = indicatif::ProgressStyle::with_template(
        "{msg} [{bar:40}] {pos}/{len} ({per_sec}, eta {eta})",
    )
    .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
    .progress_chars("=> ");
    pb.set_style(style);
    pb.set_message(what.to_string());
    pb
}

/// Writes messages into an LCM log.
pub struct LogOut {
    writer: lcm_log::LogWriter<std::fs::File>,
    path: PathBuf,
}

impl LogOut {
    /// Creates the log (refuses to replace an existing file unless `overwrite`).
    pub fn create(path: &Path, overwrite: bool) -> Result<Self> {
        let writer = lcm_log::LogWriter::create(path, overwrite)
            .with_context(|| format!("cannot create log {}", path.display()))?;
        Ok(Self {
            writer,
            path: path.to_path_buf(),
        })
    }

    /// Appends one message.
    pub fn write<M: lcm::Message>(&mut self, utime: i64, channel: &str, msg: &M) -> Result<()> {
        let data = msg.encode().context("cannot encode a message")?;
        self.writer
            .write(utime, channel, &data)
            .with_context(|| format!("cannot write to {}", self.path.display()))?;
        Ok(())
    }

    /// Flushes and syncs; returns the number of events written.
    pub fn finish(mut self) -> Result<u64> {
        self.writer
            .sync()
            .with_context(|| format!("cannot flush {}", self.path.display()))?;
        Ok(self.writer.events_written())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn common(set: &[&str]) -> CommonArgs {
        CommonArgs {
            config: Some(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/sim.toml")),
            set: set.iter().map(|s| s.to_string()).collect(),
            lcm_url: None,
            verbose: 0,
        }
    }

    fn args(scenario: &Path) -> SimArgs {
        SimArgs {
            scenario: Some(scenario.to_path_buf()),
            seed: None,
            start_utime: None,
            once: false,
            duration: None,
            out: None,
            overwrite: false,
        }
    }

    fn scenario_file(name: &str, text: &str) -> PathBuf {
        let p = std::env::temp_dir().join(format!("sim-setup-{}-{name}", std::process::id()));
        std::fs::write(&p, text).unwrap();
        p
    }

    const BASE: &str = "name = \"s\"\n[[keyframes]]\nt = 0.0\n[[keyframes]]\nt = 1.0\n";

    #[test]
    fn a_scenarios_sim_table_applies_over_the_file_and_under_set() {
        let p = scenario_file(
            "over.toml",
            &format!("{BASE}\n[sim]\n\"lidar.dust_density\" = 0.0\n\"scene.roughness\" = 0.1\n"),
        );
        let s = load(&common(&["scene.roughness=0.02"]), &args(&p), &[]).unwrap();
        std::fs::remove_file(&p).unwrap();
        assert_eq!(s.sim.config().lidar.dust_density, 0.0);
        assert_eq!(s.sim.config().scene.roughness, 0.02);
    }

    #[test]
    fn out_of_range_values_name_their_file_line_and_key() {
        let cases = [
            (
                "rough.toml",
                format!("{BASE}\n[sim]\n\"scene.roughness\" = -0.1\n"),
                vec![],
                ":8: ",
                "scene.roughness",
            ),
            (
                "sunk.toml",
                format!("{BASE}truck_z = -0.5\n"),
                vec![],
                ":6: ",
                "keyframes[1].truck_z",
            ),
            (
                "mount.toml",
                BASE.to_string(),
                vec!["lidar.position=[-1.0, 0.0, 1.2]"],
                "--set lidar.position",
                "lidar.position",
            ),
        ];
        for (name, text, set, at, key) in cases {
            let p = scenario_file(name, &text);
            let e = match load(&common(&set), &args(&p), &[]) {
                Ok(_) => panic!("{name} loaded"),
                Err(e) => format!("{e:#}"),
            };
            std::fs::remove_file(&p).unwrap();
            assert!(e.contains(at) && e.contains(key), "{name}: {e}");
            if !at.starts_with("--") {
                assert!(e.contains(name), "{e}");
            }
        }
    }
}
