//! What every lhd-guard program shares, so each binary stays a thin wiring of a pure library to
//! LCM, configuration and the command line:
//!
//! - [`bus`]: URLs with a receive buffer for point clouds, channel names as LCM regexes;
//! - [`config`]: TOML files under `config/`, `--set section.key=value` overrides, strict keys;
//! - [`cli`]: the flags every program has (`--config`, `--set`, `--lcm-url`, `-v`);
//! - [`shutdown`]: a flag raised by Ctrl-C / SIGTERM;
//! - [`clock`]: microsecond wall-clock stamps as LCM messages carry them;
//! - [`rate`]: a rate meter for loop and message rates;
//! - [`heartbeat`]: the `heartbeat_t` every program publishes about once a second;
//! - [`realtime`]: real-time (SCHED_FIFO) scheduling for the detectors;
//! - [`detectors`]: the detectors' configuration files, message conversions and drivers (the
//!   one path from a received message to a published status).
//!
//! This crate is part of the binaries' edge: it reads files and the environment, and uses
//! `anyhow` for context chains. Pure libraries never depend on it.
#![warn(missing_docs)]

pub mod bus;
pub mod cli;
pub mod clock;
pub mod config;
pub mod detectors;
pub mod heartbeat;
pub mod memory;
pub mod rate;
pub mod realtime;
pub mod shutdown;

/// Sets up `tracing` output on stderr. `verbose` raises the level (0: info, 1: debug, 2+: trace);
/// `RUST_LOG` wins when set.
pub fn init_tracing(verbose: u8) {
    use tracing_subscriber::EnvFilter;
    let level = match verbose {
        0 => "info",
        1 => "debug",
        _ => "trace",
    };
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new(level));
    // A second call (tests) is harmless.
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .try_init();
}
