//! `lhd-launch`: the whole system in one command.
//!
//! Reads a launch file (`config/launch.toml` by default) listing programs and their arguments,
//! picks a private multicast port, starts each program as its own process with `--lcm-url` set to
//! it, shows a live line per detector (state, clearance, rate, true distance), and stops cleanly
//! after `--duration` or on Ctrl-C with a summary of alarms against `SIM_TRUTH`.

mod config;
mod monitor;
mod procs;

use anyhow::{Context, Result};
use clap::Parser;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// Start the lhd-guard programs of a launch file and watch them.
#[derive(Debug, Parser)]
#[command(version, about, long_about = None)]
struct Args {
    #[command(flatten)]
    common: lhd_app::cli::CommonArgs,

    /// Stop after this many seconds (overrides `duration_s`; 0 = until Ctrl-C).
    #[arg(long, value_name = "SECONDS")]
    duration: Option<f64>,

    /// Scenario file handed to the programs through `{scenario}` (overrides `scenario`).
    #[arg(long, value_name = "FILE")]
    scenario: Option<PathBuf>,

    /// Folder for this run's process logs and LCM log (overrides `out_dir`).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,

    /// Print the commands that would run, and exit.
    #[arg(long)]
    dry_run: bool,
}

fn main() -> ExitCode {
    let args = Args::parse();
    lhd_app::init_tracing(args.common.verbose);
    match run(args) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("lhd-launch: error: {e:#}");
            ExitCode::from(2)
        }
    }
}

fn run(args: Args) -> Result<ExitCode> {
    let (mut cfg, _path): (config::LaunchConfig, _) = args.common.load_config("launch.toml")?;
    if let Some(d) = args.duration {
        cfg.duration_s = d;
    }
    if let Some(s) = &args.scenario {
        cfg.scenario = s.display().to_string();
    }
    if let Some(o) = &args.out {
        cfg.out_dir = o.display().to_string();
    }
    cfg.validate()?;

    let url = match args.common.lcm_url.clone() {
        Some(u) => u,
        None => cfg.network.url(),
    };
    let run_dir = cfg.run_dir();
    let plan = procs::plan(&cfg, &url, &run_dir)?;
    if args.dry_run {
        for p in &plan {
            println!("{}", p.command_line());
        }
        return Ok(ExitCode::SUCCESS);
    }
    std::fs::create_dir_all(&run_dir)
        .with_context(|| format!("cannot create the run folder {}", run_dir.display()))?;

    let shutdown = lhd_app::shutdown::Shutdown::install()?;
    println!("lhd-launch: {} programs on {url}", plan.len());
    println!("lhd-launch: logs in {}", run_dir.display());
    println!("lhd-launch: watch with: scripts/lcm-spy.sh --lcm-url '{url}'");

    let lcm = lcm::Lcm::new(Some(&url)).with_context(|| format!("cannot open LCM on {url}"))?;
    let mon = monitor::Monitor::subscribe(&lcm, cfg.display.clone())?;

    let mut group = procs::Group::start(plan)?;
    let started = Instant::now();
    let duration = (cfg.duration_s > 0.0).then(|| Duration::from_secs_f64(cfg.duration_s));
    let mut live = monitor::LiveView::new(cfg.display.refresh_s);
    let mut exit_note = None;
    while !shutdown.requested() {
        if duration.is_some_and(|d| started.elapsed() >= d) {
            break;
        }
        if let Err(e) = lcm.handle_timeout(Duration::from_millis(50)) {
            tracing::warn!("LCM receive error: {e}");
        }
        if let Some(note) = group.check_exits() {
            // A program that ends on its own (a publisher at the end of its --duration) is
            // reported; the others keep running so its absence shows as FAULT.
            println!("\nlhd-launch: {note}");
            if group.all_exited() {
                exit_note = Some("every program has exited".to_string());
                break;
            }
        }
        live.maybe_print(&mut mon.borrow());
    }
    live.finish();
    if let Some(n) = exit_note {
        println!("lhd-launch: {n}");
    }
    println!("lhd-launch: stopping...");
    group.stop(Duration::from_secs_f64(cfg.stop_timeout_s));
    // Statuses still in flight.
    let _ = lcm.handle_timeout(Duration::from_millis(100));
    let summary = mon.borrow().summary();
    println!("{summary}");
    println!("lhd-launch: logs in {}", run_dir.display());
    Ok(if mon.borrow().missed() > 0 {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}
