//! `lhd-replay`: plays, inspects, exports and repairs LCM log files (ours or `lcm-logger`'s).
//!
//! * `play LOG`: publishes the log with its original timing scaled by `--speed` (or `--fast`),
//!   `--loop`, `--start`/`--end` offsets in seconds, a channel regex and renaming, a progress bar
//!   with the log time, and pause/resume from the keyboard (space) on a terminal.
//! * `info LOG`: channels, counts, rates, sizes, duration and message types (`--json`).
//! * `export LOG --out DIR`: point clouds as PLY (ASCII, binary) or PCD (ascii, binary,
//!   binary_compressed) files, other channels as CSV or JSON lines; `export LOG --mcap FILE`:
//!   one MCAP file for Foxglove Studio (`mcap_export.rs`).
//! * `repair LOG OUT`: a clean copy with every intact event.
//! * `import BAG.mcap OUT`: a ROS 2 bag as an LCM log (`mcap_import.rs`, `config/ros2-import.toml`).
//!
//! A damaged log (cut off, garbage inside) yields every intact event; each command says what it
//! skipped, the same way (`lhd_app::log_input`), and a log without one valid event is an error.

mod cloud_files;
mod export;
mod foxglove;
mod info;
mod mcap_export;
mod mcap_import;
mod play;
mod ros2;
mod types;

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use lcm_log::LogWriter;
use lhd_app::exit::{Exit, UsageContext};
use lhd_app::log_input::LogInput;

const EXAMPLES: &str = "\
Examples:
  lhd-replay info run.lcmlog
  lhd-replay info run.lcmlog --json
  lhd-replay play run.lcmlog --speed 4
  lhd-replay play run.lcmlog --loop --channels 'LIDAR_POINTS|LHD_ANGLES'     # until Ctrl-C
  lhd-replay play run.lcmlog --start 0.5 --end 1.5 --rename 'LIDAR_POINTS=REPLAY_POINTS'
  lhd-replay play run.lcmlog --fast --set replay.wait_slice_ms=5
  lhd-replay export run.lcmlog --out exported --cloud-format pcd --format jsonl
  lhd-replay repair damaged.lcmlog clean.lcmlog --overwrite

Exit status: 0 done, 1 failure while working, 2 usage or configuration error.";

#[derive(Debug, Parser)]
#[command(
    version,
    about = "Play, inspect, export and repair LCM log files",
    after_help = EXAMPLES
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Publish a log over LCM with its original timing (scaled).
    Play(play::PlayArgs),
    /// Describe a log: channels, counts, rates, sizes, duration, types.
    Info(info::InfoArgs),
    /// Write the messages of a log to files: point clouds as PLY/PCD, the rest as CSV/JSON lines.
    Export(export::ExportArgs),
    /// Write a clean copy of a damaged log: every intact event, nothing else.
    Repair(RepairArgs),
    /// Read a ROS 2 bag (rosbag2 MCAP: sensor_msgs/PointCloud2, Float64 angles) into an LCM log.
    Import(mcap_import::ImportArgs),
}

#[derive(Debug, clap::Args)]
struct RepairArgs {
    /// The damaged log.
    input: PathBuf,
    /// The clean copy to write.
    output: PathBuf,
    /// Overwrite OUTPUT if it exists.
    #[arg(long)]
    overwrite: bool,
    /// Renumber the events 0, 1, 2, ... (default: keep their numbers).
    #[arg(long)]
    renumber: bool,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let verbose = match &cli.command {
        Command::Play(a) => a.common.verbose,
        _ => 0,
    };
    lhd_app::init_tracing(verbose);
    let r = match cli.command {
        Command::Play(a) => play::run(a),
        Command::Info(a) => info::run(a),
        Command::Export(a) => export::run(a),
        Command::Repair(a) => repair(a),
        Command::Import(a) => mcap_import::run(a),
    };
    lhd_app::exit::report("lhd-replay", r)
}

fn repair(a: RepairArgs) -> Result<Exit> {
    let mut log = LogInput::open(&a.input)?;
    let mut writer = LogWriter::create(&a.output, a.overwrite).usage()?;
    let mut kept = 0u64;
    while let Some(mut e) = log.next_event()? {
        if a.renumber {
            e.event_number = kept as i64;
        }
        writer
            .write_event(&e)
            .with_context(|| format!("writing {}", a.output.display()))?;
        kept += 1;
    }
    writer
        .sync()
        .with_context(|| format!("writing {}", a.output.display()))?;
    drop(writer);
    let stats = match log.finish() {
        Ok(s) => s,
        Err(e) => {
            // Nothing to keep: leave no empty "clean copy" behind.
            let _ = std::fs::remove_file(&a.output);
            return Err(e);
        }
    };
    println!(
        "repaired {} -> {}: {} events kept, {} damaged regions ({} bytes) dropped",
        a.input.display(),
        a.output.display(),
        kept,
        stats.skipped_regions,
        stats.skipped_bytes
    );
    Ok(Exit::Ok)
}
