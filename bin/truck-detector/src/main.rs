//! `truck-detector`: the bucket-vs-truck detector as a program.
//!
//! Subscribes to `LHD_ANGLES` (`inclination_t`) and `TRUCK_POSE` (`truck_pose_t`, unless the
//! configuration fixes the truck's pose) and publishes one `TRUCK_COLLISION`
//! (`collision_status_t`) per angle sample. A watchdog publishes FAULT when the input goes stale
//! even if nothing arrives. All judging is `lhd_detection::truck::TruckDetector`; this program
//! only converts messages, keeps the latest inputs, and publishes.
//!
//! `--log FILE` runs offline over an LCM log instead: every angle message is judged as fast as
//! possible (the time is the log's receive time) and one JSON line per result goes to stdout.

mod convert;

use std::cell::RefCell;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::rc::Rc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::Parser;
use lhd_app::cli::CommonArgs;
use lhd_app::heartbeat::{Health, Heartbeat};
use lhd_app::rate::RateMeter;
use lhd_app::shutdown::Shutdown;
use lhd_detection::State;
use lhd_detection::truck::{
    AngleSample, TruckDetector, TruckDetectorConfig, TruckPoseSample, TruckVerdict,
};
use lhd_kinematics::MachineConfig;
use lhd_msgs::{CollisionStatus, Inclination, TruckPose};
use serde::Deserialize;

use crate::convert::{angle_sample, status_message, truck_pose_sample, verdict_json};

const ABOUT: &str =
    "Bucket-vs-truck collision detector: inclinations + kinematics + oriented boxes";

const LONG_ABOUT: &str = "\
Bucket-vs-truck collision detector (the paper's Algorithm 2).

Subscribes to LHD_ANGLES (inclination_t) and TRUCK_POSE (truck_pose_t; or uses a fixed truck pose
from the configuration) and publishes one TRUCK_COLLISION (collision_status_t) for every angle
sample: CLEAR, WARNING (within detector.warning_distance), COLLISION (below
detector.collision_threshold, or penetrating) or FAULT (no or stale angles or truck pose, bad
sensor status, out-of-range values) with the reason. A watchdog publishes FAULT when the input
goes stale even if no message arrives. The clearance is the exact distance between the bucket's
convex hull and the truck's boxes; the SAT value of the bucket's box is reported alongside.

Configuration: config/truck-detector.toml (detector and program) and the machine description it
names (config/machine.toml: working device, truck). `--set section.key=value` overrides a value
of the detector's file (e.g. `--set detector.collision_threshold=0.2`, `--set
detector.angle_period_s=0.1`); `--set machine.section.key=value` one of the machine description
(e.g. `--set machine.truck.model=naive`). Ctrl-C or SIGTERM stops it cleanly.";

#[derive(Debug, Parser)]
#[command(version, about = ABOUT, long_about = LONG_ABOUT)]
struct Cli {
    /// Machine description (working device and truck, TOML). Default: `program.machine_config`
    /// of the configuration, relative to the configuration file's folder.
    #[arg(long, value_name = "FILE")]
    machine: Option<PathBuf>,

    /// Offline mode: judge every LHD_ANGLES message of this LCM log as fast as possible and print
    /// one JSON line per result on stdout (publishes nothing). Time is the log's receive time.
    #[arg(long, value_name = "FILE")]
    log: Option<PathBuf>,

    /// Configuration file, `--set KEY=VALUE` overrides (keys `machine.KEY` go to the machine
    /// description), `--lcm-url`, `-v`.
    #[command(flatten)]
    common: CommonArgs,
}

/// `[program]` of `config/truck-detector.toml` (documented there).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct ProgramConfig {
    lcm_url: String,
    machine_config: PathBuf,
    angles_channel: String,
    truck_pose_channel: String,
    status_channel: String,
    watchdog_period_s: f64,
    heartbeat_period_s: f64,
    /// SCHED_FIFO priority of the detector's threads (0 = normal scheduling).
    #[serde(default)]
    realtime_priority: u8,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct FileConfig {
    detector: TruckDetectorConfig,
    program: ProgramConfig,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    lhd_app::init_tracing(cli.common.verbose);
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("truck-detector: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// Loads both files, the `--set machine.*` overrides going to the machine description.
fn load(cli: &Cli) -> Result<(FileConfig, MachineConfig)> {
    let (machine_sets, own_sets): (Vec<String>, Vec<String>) = cli
        .common
        .set
        .iter()
        .cloned()
        .partition(|s| s.trim_start().starts_with("machine."));
    let machine_sets: Vec<String> = machine_sets
        .iter()
        .map(|s| s.trim_start().trim_start_matches("machine.").to_string())
        .collect();
    let path = match &cli.common.config {
        Some(p) => p.clone(),
        None => lhd_app::config::default_path("truck-detector.toml")?,
    };
    let cfg: FileConfig = lhd_app::config::load(&path, &own_sets)?;
    tracing::info!("configuration: {}", path.display());
    let mpath = match &cli.machine {
        Some(p) => p.clone(),
        None if cfg.program.machine_config.is_absolute() => cfg.program.machine_config.clone(),
        None => path
            .parent()
            .unwrap_or(Path::new("."))
            .join(&cfg.program.machine_config),
    };
    let machine: MachineConfig = lhd_app::config::load(&mpath, &machine_sets)
        .with_context(|| format!("machine description {}", mpath.display()))?;
    tracing::info!("machine description: {}", mpath.display());
    for (name, v) in [
        ("program.watchdog_period_s", cfg.program.watchdog_period_s),
        ("program.heartbeat_period_s", cfg.program.heartbeat_period_s),
    ] {
        if !(v.is_finite() && v > 0.0) {
            bail!("{name} must be > 0 seconds, got {v}");
        }
    }
    lhd_app::realtime::validate(cfg.program.realtime_priority, "program.realtime_priority")?;
    Ok((cfg, machine))
}

fn run(cli: Cli) -> Result<()> {
    let (cfg, machine) = load(&cli)?;
    let det = TruckDetector::new(
        cfg.detector.clone(),
        machine.working_device.clone(),
        &machine.truck,
    )
    .context("invalid detector configuration")?;
    let lag = lhd_kinematics::LagCompensator::new(machine.inclinometer_lag)
        .context("invalid machine configuration")?;
    match &cli.log {
        Some(log) => offline(&det, lag, &cfg.program, log),
        None => live(&det, lag, &cfg.program, &cli.common),
    }
}

/// What the handlers share with the main loop.
#[derive(Debug, Default)]
struct Inputs {
    angles: Option<AngleSample>,
    /// The latest truck pose, or why the latest message was unusable.
    pose: Option<Result<TruckPoseSample, String>>,
    /// Angle samples waiting to be judged (normally at most one).
    pending: Vec<AngleSample>,
    /// The inclinometers' lag compensation (`machine.toml [inclinometer_lag]`).
    lag: lhd_kinematics::LagCompensator,
    last_angle_seq: Option<i64>,
    received: i64,
    undecodable: i64,
    angle_gaps: i64,
}

fn judge(
    det: &TruckDetector,
    angles: Option<&AngleSample>,
    pose: Option<&Result<TruckPoseSample, String>>,
    now: i64,
) -> TruckVerdict {
    if !det.has_fixed_truck_pose()
        && let Some(Err(reason)) = pose
    {
        return TruckVerdict::fault(reason.clone(), angles.map_or(0, |a| a.stamp_us));
    }
    det.judge(angles, pose.and_then(|p| p.as_ref().ok()), now)
}

fn live(
    det: &TruckDetector,
    lag: lhd_kinematics::LagCompensator,
    prog: &ProgramConfig,
    common: &CommonArgs,
) -> Result<()> {
    // Before any thread is started (the signal handler's, LCM's): they inherit the policy.
    lhd_app::realtime::apply(prog.realtime_priority, "program.realtime_priority")?;
    if prog.realtime_priority > 0 {
        tracing::info!(
            "truck-detector: SCHED_FIFO priority {}",
            prog.realtime_priority
        );
    }
    let shutdown = Shutdown::install()?;
    let url = common.resolve_lcm_url(Some(&prog.lcm_url));
    let lcm = lcm::Lcm::new(url.as_deref()).context("cannot create the LCM instance")?;
    tracing::info!(
        "judging {} against {} on {}, publishing {}",
        prog.angles_channel,
        if det.has_fixed_truck_pose() {
            "a fixed truck pose".to_string()
        } else {
            prog.truck_pose_channel.clone()
        },
        lcm.url(),
        prog.status_channel
    );
    let inputs = Rc::new(RefCell::new(Inputs {
        lag,
        ..Inputs::default()
    }));
    let _angles_sub = {
        let inputs = inputs.clone();
        lcm.subscribe_msg::<Inclination, _>(
            &regex_escape(&prog.angles_channel),
            move |_, msg, _| {
                let mut i = inputs.borrow_mut();
                i.received += 1;
                match msg {
                    Ok(m) => {
                        if let Some(prev) = i.last_angle_seq
                            && m.seq != prev.wrapping_add(1)
                        {
                            i.angle_gaps += 1;
                        }
                        i.last_angle_seq = Some(m.seq);
                        let mut s = angle_sample(&m);
                        s.inclinations = i.lag.push(s.stamp_us, &s.inclinations);
                        i.angles = Some(s);
                        i.pending.push(s);
                    }
                    Err(e) => {
                        i.undecodable += 1;
                        tracing::debug!("undecodable angle message: {e}");
                    }
                }
            },
        )?
    };
    let _pose_sub = if det.has_fixed_truck_pose() {
        None
    } else {
        let inputs = inputs.clone();
        Some(lcm.subscribe_msg::<TruckPose, _>(
            &regex_escape(&prog.truck_pose_channel),
            move |_, msg, _| {
                let mut i = inputs.borrow_mut();
                i.received += 1;
                match msg {
                    Ok(m) => i.pose = Some(truck_pose_sample(&m)),
                    Err(e) => {
                        i.undecodable += 1;
                        tracing::debug!("undecodable truck pose: {e}");
                    }
                }
            },
        )?)
    };

    let mut hb = Heartbeat::new(
        "truck-detector",
        Duration::from_secs_f64(prog.heartbeat_period_s),
    );
    let mut rate = RateMeter::new(Duration::from_secs(2));
    let watchdog = Duration::from_secs_f64(prog.watchdog_period_s);
    let angle_period_us = (det.config().angle_period_s * 1e6) as i64;
    let mut seq: i64 = 0;
    let mut last_publish_us = i64::MIN;
    let mut last_state = State::Fault;
    let mut last_reason = String::from("starting");
    let mut counts = [0i64; 4];
    let mut publish_errors = 0i64;

    while !shutdown.requested() {
        if let Err(e) = lcm.handle_timeout(watchdog) {
            tracing::warn!("LCM dispatch failed: {e}");
            std::thread::sleep(watchdog);
        }
        let (pending, latest, pose) = {
            let mut i = inputs.borrow_mut();
            (std::mem::take(&mut i.pending), i.angles, i.pose.clone())
        };
        let mut verdicts = Vec::with_capacity(pending.len().max(1));
        for a in &pending {
            let t0 = Instant::now();
            let now = lhd_app::clock::now_utime();
            let v = judge(det, Some(a), pose.as_ref(), now);
            verdicts.push((v, t0.elapsed(), now));
        }
        // Watchdog: nothing judged for an angle period -> judge the latest input again; publish
        // only a FAULT (stale or missing input), at most once per angle period.
        let now = lhd_app::clock::now_utime();
        if pending.is_empty() && now.saturating_sub(last_publish_us) >= angle_period_us {
            let t0 = Instant::now();
            let v = judge(det, latest.as_ref(), pose.as_ref(), now);
            if v.state == State::Fault {
                verdicts.push((v, t0.elapsed(), now));
            }
        }
        for (v, took, now) in verdicts {
            seq += 1;
            let msg: CollisionStatus = status_message(det, &v, seq, now, took);
            match lcm.publish_msg(&prog.status_channel, &msg) {
                Ok(()) => hb.published += 1,
                Err(e) => {
                    publish_errors += 1;
                    tracing::warn!("cannot publish {}: {e}", prog.status_channel);
                }
            }
            last_publish_us = now;
            rate.tick();
            counts[v.state.as_i8() as usize] += 1;
            if v.state != last_state || (v.state == State::Fault && v.fault_reason != last_reason) {
                tracing::info!(
                    "{} {}",
                    v.state,
                    if v.state == State::Fault {
                        v.fault_reason.clone()
                    } else {
                        format!("clearance {:.3} m ({})", v.clearance, v.part)
                    }
                );
            }
            last_state = v.state;
            last_reason = v.fault_reason.clone();
        }
        {
            let i = inputs.borrow();
            hb.received = i.received;
            hb.dropped = i.undecodable + i.angle_gaps;
            hb.set_counter("undecodable", i.undecodable);
            hb.set_counter("angle_gaps", i.angle_gaps);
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
    tracing::info!(
        "stopped: {} statuses ({} clear, {} warning, {} collision, {} fault)",
        seq,
        counts[0],
        counts[1],
        counts[2],
        counts[3]
    );
    Ok(())
}

/// LCM subscribes by (anchored) regular expression: a channel name is matched literally.
fn regex_escape(channel: &str) -> String {
    let mut out = String::with_capacity(channel.len());
    for c in channel.chars() {
        if "\\.+*?()|[]{}^$".contains(c) {
            out.push('\\');
        }
        out.push(c);
    }
    out
}

fn offline(
    det: &TruckDetector,
    mut lag: lhd_kinematics::LagCompensator,
    prog: &ProgramConfig,
    log: &Path,
) -> Result<()> {
    let reader = lcm_log::LogReader::open(log)
        .with_context(|| format!("cannot open the log {}", log.display()))?;
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    let mut pose: Option<Result<TruckPoseSample, String>> = None;
    let (mut judged, mut undecodable) = (0u64, 0u64);
    let mut reader = reader;
    while let Some(item) = reader
        .next_item()
        .with_context(|| format!("reading {}", log.display()))?
    {
        let e = match item {
            lcm_log::LogItem::Event(e) => e,
            lcm_log::LogItem::Skipped(s) => {
                tracing::warn!("{}: {s}", log.display());
                continue;
            }
        };
        if e.channel == prog.truck_pose_channel && !det.has_fixed_truck_pose() {
            match <TruckPose as lcm::Message>::decode(&e.data) {
                Ok(m) => pose = Some(truck_pose_sample(&m)),
                Err(_) => undecodable += 1,
            }
        } else if e.channel == prog.angles_channel {
            let m = match <Inclination as lcm::Message>::decode(&e.data) {
                Ok(m) => m,
                Err(_) => {
                    undecodable += 1;
                    continue;
                }
            };
            let mut a = angle_sample(&m);
            a.inclinations = lag.push(a.stamp_us, &a.inclinations);
            let t0 = Instant::now();
            let v = judge(det, Some(&a), pose.as_ref(), e.timestamp_us);
            let took = t0.elapsed();
            judged += 1;
            let line = verdict_json(&v, e.timestamp_us, took);
            if let Err(err) = writeln!(out, "{line}") {
                if err.kind() == std::io::ErrorKind::BrokenPipe {
                    return Ok(());
                }
                return Err(err).context("cannot write to stdout");
            }
        }
    }
    out.flush().context("cannot write to stdout")?;
    eprintln!(
        "truck-detector: {judged} angle samples judged, {undecodable} undecodable messages, {} bytes skipped in {}",
        reader.skipped_bytes(),
        log.display()
    );
    Ok(())
}
