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
use lhd_app::exit::{Exit, UsageContext};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

const EXAMPLES: &str = "\
Examples:
  lhd-launch --duration 5                                  # the whole system for 5 s, then a summary
  lhd-launch --duration 0                                  # runs until Ctrl-C
  lhd-launch --duration 5 --scenario config/scenarios/wall_left.toml
  lhd-launch --duration 5 --keep-going --set display.refresh_s=1
  lhd-launch --dry-run --set network.port=7667             # the commands, on LCM's default port

Paths in the launch file are relative to its folder; --scenario and --out to the current folder.
A program that exits with an error, or is killed, ends the launch with exit status 1 and the last
lines of its log (--keep-going: the others keep running, the status is still 1).

Exit status: 0 done, 1 failure while working (a program died, or alarms were missed), 2 usage or
configuration error.";

/// Start the lhd-guard programs of a launch file and watch them.
#[derive(Debug, Parser)]
#[command(version, about, long_about = None, after_help = EXAMPLES)]
struct Args {
    #[command(flatten)]
    common: lhd_app::cli::CommonArgs,

    /// Stop after this many seconds (overrides `duration_s`); 0 runs until Ctrl-C.
    #[arg(long, value_name = "SECONDS")]
    duration: Option<f64>,

    /// Scenario file handed to the programs through `{scenario}` (overrides `scenario`),
    /// relative to the current folder.
    #[arg(long, value_name = "FILE")]
    scenario: Option<PathBuf>,

    /// Folder for this run's process logs and LCM log (overrides `out_dir`), relative to the
    /// current folder.
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,

    /// When a program dies, keep the others running to the end (the exit status is still 1).
    #[arg(long)]
    keep_going: bool,

    /// Print the commands that would run, and exit.
    #[arg(long)]
    dry_run: bool,
}

/// How many lines of a dead program's log are shown.
const LAST_LINES: usize = 12;

fn main() -> ExitCode {
    let args = Args::parse();
    lhd_app::init_tracing(args.common.verbose);
    lhd_app::exit::report("lhd-launch", run(args))
}

fn report_death(ex: &procs::Exited) {
    println!(
        "\nlhd-launch: {} died ({}); the last lines of {}:",
        ex.name,
        ex.status,
        ex.log.display()
    );
    for l in ex.last_lines(LAST_LINES) {
        println!("  | {l}");
    }
}

fn run(args: Args) -> Result<Exit> {
    let (mut cfg, path): (config::LaunchConfig, _) = args.common.load_config("launch.toml")?;
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(std::path::Path::new("."));
    let dir =
        std::path::absolute(dir).with_context(|| format!("the folder of {}", path.display()))?;
    cfg.resolve_paths(&dir);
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
    let plan = procs::plan(&cfg, &url, &run_dir).usage()?;
    if args.dry_run {
        for p in &plan {
            println!("{}", p.command_line());
        }
        return Ok(Exit::Ok);
    }
    // The bus first: a URL that cannot be used stops the launch before anything is created.
    let lcm = lcm::Lcm::new(Some(&url)).with_context(|| format!("cannot open LCM on {url}"))?;
    lhd_app::output::writable_dir(&run_dir)?;
    let mon = monitor::Monitor::subscribe(&lcm, cfg.display.clone())?;

    let shutdown = lhd_app::shutdown::Shutdown::install()?;
    println!("lhd-launch: {} programs on {url}", plan.len());
    println!("lhd-launch: logs in {}", run_dir.display());
    println!("lhd-launch: watch with: scripts/lcm-spy.sh --lcm-url '{url}'");
    println!("lhd-launch: record with: lcm-logger --lcm-url='{url}' FILE");
    if cfg.duration_s == 0.0 {
        println!("lhd-launch: running until Ctrl-C");
    }

    let mut group = procs::Group::start(plan)?;
    let started = Instant::now();
    let duration = (cfg.duration_s > 0.0).then(|| Duration::from_secs_f64(cfg.duration_s));
    let mut live = monitor::LiveView::new(cfg.display.refresh_s);
    let mut died: Vec<procs::Exited> = Vec::new();
    let mut end_note = None;
    while !shutdown.requested() {
        if duration.is_some_and(|d| started.elapsed() >= d) {
            break;
        }
        if let Err(e) = lcm.handle_timeout(Duration::from_millis(50)) {
            tracing::warn!("LCM receive error: {e}");
        }
        for ex in group.check_exits() {
            if ex.failed() {
                report_death(&ex);
                died.push(ex);
            } else {
                // A program that ends on its own with success (a publisher given a
                // --duration) is reported; the others keep running, its absence shows as FAULT.
                println!("\nlhd-launch: {} finished ({})", ex.name, ex.status);
            }
        }
        if !died.is_empty() && !args.keep_going {
            end_note = Some(format!(
                "stopping the launch: {} died (--keep-going keeps the others running)",
                names(&died)
            ));
            break;
        }
        if group.all_exited() {
            end_note = Some("every program has exited".to_string());
            break;
        }
        live.maybe_print(&mut mon.borrow());
    }
    live.finish();
    if let Some(n) = end_note {
        println!("lhd-launch: {n}");
    }
    println!("lhd-launch: stopping...");
    for ex in group.stop(Duration::from_secs_f64(cfg.stop_timeout_s)) {
        if ex.failed() {
            println!(
                "lhd-launch: {} did not stop cleanly ({}{})",
                ex.name,
                ex.status,
                if ex.killed { ", killed" } else { "" }
            );
            report_death(&ex);
            died.push(ex);
        }
    }
    // Statuses still in flight.
    let _ = lcm.handle_timeout(Duration::from_millis(100));
    let summary = mon.borrow().summary();
    println!("{summary}");
    if died.is_empty() {
        println!("every program ran to the end");
    } else {
        println!("programs that died: {}", with_status(&died));
    }
    println!("lhd-launch: logs in {}", run_dir.display());
    Ok(Exit::failure_if(
        !died.is_empty() || mon.borrow().missed() > 0,
    ))
}

fn names(died: &[procs::Exited]) -> String {
    died.iter()
        .map(|e| e.name.as_str())
        .collect::<Vec<_>>()
        .join(", ")
}

fn with_status(died: &[procs::Exited]) -> String {
    died.iter()
        .map(|e| format!("{} ({})", e.name, e.status))
        .collect::<Vec<_>>()
        .join(", ")
}
