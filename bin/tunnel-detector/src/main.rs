//! `tunnel-detector`: the bucket-vs-tunnel detector.
//!
//! Live: subscribes to `channels.points` (`LIDAR_POINTS`, or a list: one channel per LiDAR; each
//! cloud is judged in the mount of the sensor its `frame` names) and, in kinematic mode, to
//! `LHD_ANGLES`, and publishes a `collision_status_t` on `TUNNEL_COLLISION` for every frame (FAULT
//! for an undecodable or badly stamped one, and every period while a LiDAR is silent); optionally
//! the labelled cloud on `TUNNEL_LABELS`; a heartbeat on `HEARTBEAT_TUNNEL_DETECTOR` with the
//! input counters.
//!
//! Offline: `--log FILE` feeds every event of an LCM log, at its receive time, through the same
//! driver (the log's time is the clock); `--json` prints one JSON line per status; `--dump DIR`
//! writes each frame's voxels as PLY with cluster label and role.
//!
//! Everything between a message and a status is `lhd_app::detectors::TunnelDriver` and the
//! session under it: this file parses arguments, opens LCM or the log, and publishes.
//!
//! ```text
//! tunnel-detector [--config FILE] [--set KEY=VALUE]... [--lcm-url URL] [--json] [--dump DIR]
//! tunnel-detector --log FILE [--json] [--dump DIR] [--set ...]
//! ```

mod output;

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Context, Result};
use clap::Parser;
use lcm::Lcm;
use lhd_app::detectors::{DetectorConfig, TunnelDriver, TunnelFile, TunnelJudged, load_detector};
use lhd_app::heartbeat::{Health, Heartbeat};
use lhd_detection::State;

/// Name of the program (heartbeat channel, config file).
const PROGRAM: &str = "tunnel-detector";

const EXAMPLES: &str = "\
Examples:
  tunnel-detector                                        # judge LIDAR_POINTS (and LHD_ANGLES) from the bus, until Ctrl-C
  tunnel-detector --log run.lcmlog --json                # every frame of a recorded log, one JSON line per status
  tunnel-detector --log run.lcmlog --set tunnel.mode=paper --set tunnel.thresholds.collision=0.12
  tunnel-detector --log run.lcmlog --dump frames         # each frame's labelled voxels as PLY files
  tunnel-detector --log damaged.lcmlog                   # damaged regions are reported and skipped

Exit status: 0 done, 1 failure while working, 2 usage or configuration error.";

#[derive(Debug, Parser)]
#[command(
    version,
    about = "Bucket-vs-tunnel collision detector on LiDAR frames",
    after_help = EXAMPLES
)]
struct Cli {
    #[command(flatten)]
    common: lhd_app::cli::CommonArgs,
    /// Judge every frame of this LCM log as fast as possible instead of listening.
    #[arg(long, value_name = "FILE")]
    log: Option<PathBuf>,
    /// Print one JSON line per status on stdout (state, clearance, counts, stage times).
    #[arg(long)]
    json: bool,
    /// Write each frame's voxels as PLY (with label and role) into this folder.
    #[arg(long, value_name = "DIR")]
    dump: Option<PathBuf>,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    lhd_app::init_tracing(cli.common.verbose);
    lhd_app::exit::report(PROGRAM, run(cli).map(|()| lhd_app::exit::Exit::Ok))
}

fn run(cli: Cli) -> Result<()> {
    let path = match &cli.common.config {
        Some(p) => p.clone(),
        None => lhd_app::config::default_path("tunnel-detector.toml")?,
    };
    let cfg: DetectorConfig<TunnelFile> = load_detector(&path, &cli.common.set, None)?;
    // First, before any thread: on success this executes the program again and does not return.
    if cfg.file.program.retain_heap
        && let Err(e) = lhd_app::memory::retain_heap()
    {
        tracing::warn!(
            "{PROGRAM}: cannot execute itself again with {} set ({e}): freed heap memory may be \
             returned to the kernel and faulted in again every frame",
            lhd_app::memory::VAR
        );
    }
    tracing::info!(
        "configuration: {}, machine: {}",
        cfg.path.display(),
        cfg.machine_path.display()
    );
    if let Some(dir) = &cli.dump {
        lhd_app::output::writable_dir(dir)?;
    }
    let driver = TunnelDriver::new(&cfg.file, &cfg.machine)?;
    let mut out = Output {
        json: cli.json,
        dump: cli.dump.clone(),
        frames: 0,
        faults: 0,
    };
    match &cli.log {
        Some(log) => offline(driver, &mut out, log),
        None => live(&cfg, &cli, driver, &mut out),
    }
}

/// What happens to each status besides publishing it.
struct Output {
    json: bool,
    dump: Option<PathBuf>,
    frames: u64,
    faults: u64,
}

impl Output {
    fn judged(&mut self, j: &TunnelJudged) {
        if j.verdict.seq != 0 || j.verdict.source_utime != 0 {
            self.frames += 1;
        }
        if j.verdict.result.state == State::Fault {
            self.faults += 1;
        }
        if self.json {
            println!("{}", output::json_line(j));
        }
        if let Some(dir) = &self.dump
            && j.verdict.source_utime != 0
            && let Err(e) = output::write_ply(dir, j.verdict.seq, &j.verdict.result)
        {
            tracing::warn!("PLY dump of frame {}: {e:#}", j.verdict.seq);
        }
    }
}

/// Offline: every event of a log through the driver, the log's receive times as the clock.
fn offline(mut driver: TunnelDriver, out: &mut Output, path: &std::path::Path) -> Result<()> {
    // Its errors name the file; damaged regions are reported as they are skipped.
    let mut log = lhd_app::log_input::LogInput::open(path)?;
    let mut last = 0i64;
    while let Some(ev) = log.next_event()? {
        // The watchdogs that were due before this event, at their time.
        while let Some(d) = driver.next_deadline()
            && d <= ev.timestamp_us
        {
            for j in driver.poll(d) {
                out.judged(&j);
            }
        }
        last = ev.timestamp_us;
        for j in driver.message(&ev.channel, &ev.data, ev.timestamp_us) {
            out.judged(&j);
        }
    }
    for j in driver.flush(last) {
        out.judged(&j);
    }
    let c = driver.session().counters();
    let read = log.stats();
    eprintln!(
        "{PROGRAM}: {} events, {} statuses ({} frames, {} FAULT), {} bytes skipped in {}; inputs {}",
        read.events,
        c.verdicts,
        out.frames,
        out.faults,
        read.skipped_bytes,
        path.display(),
        c.summary()
    );
    log.finish()?;
    Ok(())
}

/// What the LCM handler hands to the main loop: (channel, payload, receive time).
fn live(
    cfg: &DetectorConfig<TunnelFile>,
    cli: &Cli,
    mut driver: TunnelDriver,
    out: &mut Output,
) -> Result<()> {
    let file = &cfg.file;
    // Before any thread is started (the signal handler's, LCM's): they inherit the policy.
    let prio = file.program.realtime_priority;
    lhd_app::realtime::apply(prio, "program.realtime_priority")?;
    if prio > 0 {
        tracing::info!("{PROGRAM}: SCHED_FIFO priority {prio}");
    }
    let shutdown = lhd_app::shutdown::Shutdown::install()?;
    let url = lhd_app::bus::large_buffer_url(cli.common.resolve_lcm_url(Some(&file.lcm_url)))?;
    let lcm = Lcm::new(Some(&url)).with_context(|| format!("creating LCM on {url}"))?;
    tracing::info!(
        "{PROGRAM}: {:?} mode, {} -> {} on {}",
        file.tunnel.mode,
        driver.inputs().join(" + "),
        file.channels.status,
        lcm.url()
    );
    let (inbox, subs) = lhd_app::bus::subscribe_inbox(&lcm, &driver.inputs())?;
    let mut heartbeat = Heartbeat::new(
        PROGRAM,
        Duration::from_secs_f64(file.program.heartbeat_period),
    );
    let mut rate = lhd_app::rate::RateMeter::new(Duration::from_secs(5));
    let mut last_state = State::Fault;
    let mut last_frame_at: Option<i64> = None;
    let mut publish_errors = 0i64;
    let mut detail = String::from("waiting for the first frame");
    let stale_us = (file.timing.lidar_period * file.timing.stale_periods * 1e6) as i64;
    let publish = |lcm: &Lcm, j: TunnelJudged, hb: &mut Heartbeat, errors: &mut i64| {
        let mut status = j.status;
        status.utime = lhd_app::clock::now_utime();
        match lcm.publish_msg(&file.channels.status, &status) {
            Ok(()) => hb.published += 1,
            Err(e) => {
                *errors += 1;
                tracing::warn!("publishing {}: {e}", file.channels.status);
            }
        }
        if file.program.publish_labels && j.verdict.source_utime != 0 {
            let labels = lhd_app::detectors::wire::labelled_cloud(&j.verdict);
            if let Err(e) = lcm.publish_msg(&file.channels.labels, &labels) {
                *errors += 1;
                tracing::warn!("publishing {}: {e}", file.channels.labels);
            }
        }
    };

    while !shutdown.requested() {
        let now = lhd_app::clock::now_utime();
        let wait = driver
            .next_deadline()
            .map_or(20_000, |d| d.saturating_sub(now).clamp(0, 20_000));
        lcm.handle_timeout(Duration::from_micros(wait as u64))
            .context("LCM receive")?;
        let messages = std::mem::take(&mut *inbox.borrow_mut());
        let mut judged = Vec::new();
        for (channel, data, recv) in &messages {
            heartbeat.received += 1;
            judged.extend(driver.message(channel, data, *recv));
        }
        judged.extend(driver.poll(lhd_app::clock::now_utime()));
        for j in judged {
            out.judged(&j);
            if j.verdict.source_utime != 0 {
                rate.tick();
                last_frame_at = Some(j.verdict.received);
            }
            last_state = j.verdict.result.state;
            detail = match &j.verdict.result.fault {
                None => format!(
                    "{} clearance {:.3} m",
                    last_state, j.verdict.result.clearance
                ),
                Some(f) => format!("FAULT: {f}"),
            };
            publish(&lcm, j, &mut heartbeat, &mut publish_errors);
        }
        let now = lhd_app::clock::now_utime();
        let health = if last_frame_at.is_none_or(|t| now - t >= stale_us) {
            Health::Fault
        } else if last_state == State::Fault {
            Health::Degraded
        } else {
            Health::Ok
        };
        let c = driver.session().counters();
        heartbeat.dropped = c.streams.iter().map(|(_, s)| s.rejected() as i64).sum();
        heartbeat.set_counter("frames", out.frames as i64);
        heartbeat.set_counter("faults", out.faults as i64);
        for (stream, s) in &c.streams {
            heartbeat.set_counter(&format!("{}_rejected", stream.name()), s.rejected() as i64);
            heartbeat.set_counter(
                &format!("{}_undecodable", stream.name()),
                s.undecodable as i64,
            );
        }
        heartbeat.set_counter("publish_errors", publish_errors);
        if let Err(e) = heartbeat.publish_if_due(&lcm, health, &detail, rate.rate_hz()) {
            tracing::warn!("publishing the heartbeat: {e}");
        }
    }
    drop(subs);
    let c = driver.session().counters();
    eprintln!(
        "{PROGRAM}: stopped after {} frames ({} FAULT statuses); inputs {}",
        out.frames,
        out.faults,
        c.summary()
    );
    Ok(())
}
