//! `truck-detector`: the bucket-vs-truck detector as a program.
//!
//! Subscribes to `LHD_ANGLES` (`inclination_t`), `TRUCK_POSE` (`truck_pose_t`, unless the
//! configuration fixes the truck's pose) and `LHD_POSE` (`lhd_pose_t`), and publishes one
//! `TRUCK_COLLISION` (`collision_status_t`) per admitted angle sample, and FAULT every angle
//! period while the input is stale. Everything between a message and a status is
//! `lhd_app::detectors::TruckDriver` and the session under it; this program parses arguments,
//! opens LCM or a log, and publishes.
//!
//! `--log FILE` runs offline over an LCM log instead: every event goes through the same driver at
//! its receive time, and one JSON line per status goes to stdout.

mod convert;

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Context, Result};
use clap::Parser;
use lhd_app::cli::CommonArgs;
use lhd_app::detectors::{DetectorConfig, TruckDriver, TruckFile, TruckJudged, load_detector};
use lhd_app::heartbeat::{Health, Heartbeat};
use lhd_app::rate::RateMeter;
use lhd_app::shutdown::Shutdown;
use lhd_detection::State;

use crate::convert::verdict_json;

const PROGRAM: &str = "truck-detector";

const ABOUT: &str =
    "Bucket-vs-truck collision detector: inclinations + kinematics + oriented boxes";

const LONG_ABOUT: &str = "\
Bucket-vs-truck collision detector (the paper's Algorithm 2).

Subscribes to LHD_ANGLES (inclination_t), TRUCK_POSE (truck_pose_t; or uses a fixed truck pose
from the configuration) and LHD_POSE (lhd_pose_t: places a truck pose given in the world frame at
each sample's instant), and publishes one TRUCK_COLLISION (collision_status_t) for every angle
sample: CLEAR, WARNING (within truck.thresholds.warning), COLLISION (below
truck.thresholds.collision, or penetrating) or FAULT (no or stale angles or poses, bad sensor
status, out-of-range values) with the reason. Inputs stamped in the future, stale on arrival,
duplicated or out of order are rejected and counted. FAULT is published every angle period while
the input is stale, even if no message arrives. The clearance is the exact distance between the
bucket's convex hull and the truck's boxes; the SAT value of the bucket's box is reported alongside.

Configuration: config/truck-detector.toml and the machine description it names
(config/machine.toml: working device, truck). `--set section.key=value` overrides a value of the
detector's file (e.g. `--set truck.thresholds.collision=0.2`, `--set timing.stale_periods=4`);
`--set machine.section.key=value` one of the machine description (e.g. `--set
machine.truck.model=naive`). Ctrl-C or SIGTERM stops it cleanly.";

const EXAMPLES: &str = "\
Examples:
  truck-detector                                         # judge LHD_ANGLES, TRUCK_POSE, LHD_POSE from the bus, until Ctrl-C
  truck-detector --log run.lcmlog                        # every sample of a recorded log, one JSON line per status
  truck-detector --log run.lcmlog --set truck.thresholds.collision=0.2 --set timing.stale_periods=4
  truck-detector --log run.lcmlog --set machine.truck.model=naive
  truck-detector --log damaged.lcmlog                    # damaged regions are reported and skipped

Exit status: 0 done, 1 failure while working, 2 usage or configuration error.";

#[derive(Debug, Parser)]
#[command(version, about = ABOUT, long_about = LONG_ABOUT, after_help = EXAMPLES)]
struct Cli {
    /// Machine description (working device and truck, TOML). Default: `machine_config` of the
    /// configuration, next to the configuration file.
    #[arg(long, value_name = "FILE")]
    machine: Option<PathBuf>,

    /// Offline mode: feed every event of this LCM log through the detector at its receive time
    /// and print one JSON line per status on stdout (publishes nothing).
    #[arg(long, value_name = "FILE")]
    log: Option<PathBuf>,

    /// Configuration file, `--set KEY=VALUE` overrides (keys `machine.KEY` go to the machine
    /// description), `--lcm-url`, `-v`.
    #[command(flatten)]
    common: CommonArgs,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    lhd_app::init_tracing(cli.common.verbose);
    lhd_app::exit::report(PROGRAM, run(cli).map(|()| lhd_app::exit::Exit::Ok))
}

fn run(cli: Cli) -> Result<()> {
    let path = match &cli.common.config {
        Some(p) => p.clone(),
        None => lhd_app::config::default_path("truck-detector.toml")?,
    };
    let cfg: DetectorConfig<TruckFile> =
        load_detector(&path, &cli.common.set, cli.machine.as_deref())?;
    tracing::info!(
        "configuration: {}, machine: {}",
        cfg.path.display(),
        cfg.machine_path.display()
    );
    let driver = TruckDriver::new(&cfg.file, &cfg.machine)?;
    match &cli.log {
        Some(log) => offline(driver, log),
        None => live(&cfg, driver, &cli.common),
    }
}

/// What the LCM handler hands to the main loop: (channel, payload, receive time).
fn live(
    cfg: &DetectorConfig<TruckFile>,
    mut driver: TruckDriver,
    common: &CommonArgs,
) -> Result<()> {
    let file = &cfg.file;
    // Before any thread is started (the signal handler's, LCM's): they inherit the policy.
    let prio = file.program.realtime_priority;
    lhd_app::realtime::apply(prio, "program.realtime_priority")?;
    if prio > 0 {
        tracing::info!("{PROGRAM}: SCHED_FIFO priority {prio}");
    }
    let shutdown = Shutdown::install()?;
    let url = common.resolve_lcm_url(Some(&file.lcm_url));
    let lcm = lcm::Lcm::new(url.as_deref()).context("cannot create the LCM instance")?;
    tracing::info!(
        "judging {} on {}, publishing {}",
        driver.inputs().join(" + "),
        lcm.url(),
        file.channels.status
    );
    let (inbox, subs) = lhd_app::bus::subscribe_inbox(&lcm, &driver.inputs())?;
    let mut hb = Heartbeat::new(
        PROGRAM,
        Duration::from_secs_f64(file.program.heartbeat_period),
    );
    let mut rate = RateMeter::new(Duration::from_secs(2));
    let mut last_state = State::Fault;
    let mut last_reason = String::from("starting");
    let mut counts = [0i64; 4];
    let mut publish_errors = 0i64;

    while !shutdown.requested() {
        let now = lhd_app::clock::now_utime();
        let wait = driver
            .next_deadline()
            .map_or(20_000, |d| d.saturating_sub(now).clamp(0, 20_000));
        if let Err(e) = lcm.handle_timeout(Duration::from_micros(wait as u64)) {
            tracing::warn!("LCM dispatch failed: {e}");
            std::thread::sleep(Duration::from_millis(5));
        }
        let messages = std::mem::take(&mut *inbox.borrow_mut());
        let mut judged: Vec<TruckJudged> = Vec::new();
        for (channel, data, recv) in &messages {
            hb.received += 1;
            judged.extend(driver.message(channel, data, *recv));
        }
        judged.extend(driver.poll(lhd_app::clock::now_utime()));
        for j in judged {
            let mut msg = j.status;
            msg.utime = lhd_app::clock::now_utime();
            match lcm.publish_msg(&file.channels.status, &msg) {
                Ok(()) => hb.published += 1,
                Err(e) => {
                    publish_errors += 1;
                    tracing::warn!("cannot publish {}: {e}", file.channels.status);
                }
            }
            let v = &j.verdict;
            rate.tick();
            counts[v.state.as_i8() as usize] += 1;
            let reason = v.fault.as_ref().map(|f| f.to_string()).unwrap_or_default();
            if v.state != last_state || (v.state == State::Fault && reason != last_reason) {
                tracing::info!(
                    "{} {}",
                    v.state,
                    if v.state == State::Fault {
                        reason.clone()
                    } else {
                        format!("clearance {:.3} m ({})", v.clearance, v.part)
                    }
                );
            }
            last_state = v.state;
            last_reason = reason;
        }
        let c = driver.session().counters();
        hb.dropped = c.streams.iter().map(|(_, s)| s.rejected() as i64).sum();
        for (stream, s) in &c.streams {
            hb.set_counter(&format!("{}_rejected", stream.name()), s.rejected() as i64);
            hb.set_counter(
                &format!("{}_undecodable", stream.name()),
                s.undecodable as i64,
            );
        }
        hb.set_counter("clear", counts[0]);
        hb.set_counter("warning", counts[1]);
        hb.set_counter("collision", counts[2]);
        hb.set_counter("fault", counts[3]);
        hb.set_counter("publish_errors", publish_errors);
        let (health, detail) = match last_state {
            State::Fault => (Health::Fault, last_reason.clone()),
            s => (Health::Ok, s.name().to_string()),
        };
        let hz = rate.rate_hz();
        if let Err(e) = hb.publish_if_due(&lcm, health, &detail, hz) {
            tracing::warn!("cannot publish the heartbeat: {e}");
        }
    }
    drop(subs);
    tracing::info!(
        "stopped: {} statuses ({} clear, {} warning, {} collision, {} fault); inputs {}",
        counts.iter().sum::<i64>(),
        counts[0],
        counts[1],
        counts[2],
        counts[3],
        driver.session().counters().summary()
    );
    Ok(())
}

fn offline(mut driver: TruckDriver, log: &Path) -> Result<()> {
    // Its errors name the file; damaged regions are reported as they are skipped.
    let mut input = lhd_app::log_input::LogInput::open(log)?;
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    let write =
        |j: &TruckJudged, out: &mut std::io::BufWriter<std::io::StdoutLock<'_>>| -> Result<bool> {
            if let Err(err) = writeln!(out, "{}", verdict_json(j)) {
                if err.kind() == std::io::ErrorKind::BrokenPipe {
                    return Ok(false);
                }
                return Err(err).context("cannot write to stdout");
            }
            Ok(true)
        };
    while let Some(e) = input.next_event()? {
        while let Some(d) = driver.next_deadline()
            && d <= e.timestamp_us
        {
            match driver.poll(d) {
                Some(j) => {
                    if !write(&j, &mut out)? {
                        return Ok(());
                    }
                }
                None => {
                    if driver.next_deadline().is_some_and(|n| n <= d) {
                        break;
                    }
                }
            }
        }
        if let Some(j) = driver.message(&e.channel, &e.data, e.timestamp_us)
            && !write(&j, &mut out)?
        {
            return Ok(());
        }
    }
    out.flush().context("cannot write to stdout")?;
    let c = driver.session().counters();
    let read = input.stats();
    eprintln!(
        "{PROGRAM}: {} events, {} statuses ({} FAULT), {} bytes skipped in {}; inputs {}",
        read.events,
        c.verdicts,
        c.faults,
        read.skipped_bytes,
        log.display(),
        c.summary()
    );
    input.finish()?;
    Ok(())
}
