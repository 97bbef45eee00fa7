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
//! - [`exit`]: the one exit-code table (0 done, 1 failure, 2 usage) and how `main` reports errors;
//! - [`log_input`]: reading a log with the damage reported the same way everywhere;
//! - [`output`]: output folders checked at start;
//! - [`help`]: the `Examples:` of a `--help` text, and running each in a test.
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
pub mod exit;
pub mod heartbeat;
pub mod help;
pub mod log_input;
pub mod memory;
pub mod output;
pub mod rate;
pub mod realtime;
pub mod shutdown;

/// Sets up `tracing` output on stderr. `verbose` raises the level (0: info, 1: debug, 2+: trace);
/// `RUST_LOG` wins when set. Colours only when stderr is a terminal and `NO_COLOR` is not set
/// (never escape codes in a file or a pipe).
pub fn init_tracing(verbose: u8) {
    use std::io::IsTerminal;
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
        .with_ansi(colour_on_stderr(
            std::io::stderr().is_terminal(),
            std::env::var_os("NO_COLOR").is_some_and(|v| !v.is_empty()),
        ))
        .with_target(false)
        .try_init();
}

/// Whether log lines on stderr get colours: on a terminal, unless `NO_COLOR` is set.
fn colour_on_stderr(terminal: bool, no_color: bool) -> bool {
    terminal && !no_color
}

#[cfg(test)]
mod tests {
    #[test]
    fn colour_only_on_a_terminal_without_no_color() {
        assert!(super::colour_on_stderr(true, false));
        assert!(!super::colour_on_stderr(false, false));
        assert!(!super::colour_on_stderr(true, true));
    }
}
