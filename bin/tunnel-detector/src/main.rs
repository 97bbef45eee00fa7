//! `tunnel-detector`: the bucket-vs-tunnel detector.
//!
//! Live: subscribes to `LIDAR_POINTS` (and `LHD_ANGLES` in kinematic mode), publishes a
//! `collision_status_t` on `TUNNEL_COLLISION` for every frame (FAULT for an undecodable one) and,
//! timer-driven, FAULT every period while no frame has arrived for three periods; optionally the
//! labelled cloud on `TUNNEL_LABELS`; a heartbeat on `HEARTBEAT_TUNNEL_DETECTOR`.
//!
//! Offline: `--log FILE` judges every frame of an LCM log as fast as possible (angles from the
//! same log); `--json` prints one JSON line per frame; `--dump DIR` writes each frame's voxels as
//! PLY with cluster label and role.
//!
//! ```text
//! tunnel-detector [--config FILE] [--set KEY=VALUE]... [--lcm-url URL] [--json] [--dump DIR]
//! tunnel-detector --log FILE [--json] [--dump DIR] [--set ...]
//! ```

mod config;
mod output;

use std::cell::RefCell;
use std::path::PathBuf;
use std::process::ExitCode;
use std::rc::Rc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use clap::Parser;
use lcm::{Lcm, Message};
use lhd_app::heartbeat::{Health, Heartbeat};
use lhd_detection::tunnel::{
    AngleHistory, AngleSample, BucketPose, FaultReason, MachineModel, Mode, TunnelDetector,
    TunnelResult,
};
use lhd_detection::{Freshness, State};
use lhd_msgs::{CollisionStatus, Inclination, PointCloud};

use crate::config::Config;

/// Name of the program (heartbeat channel, config file).
const PROGRAM: &str = "tunnel-detector";

#[derive(Debug, Parser)]
#[command(version, about = "Bucket-vs-tunnel collision detector on LiDAR frames")]
struct Cli {
    #[command(flatten)]
    common: lhd_app::cli::CommonArgs,
    /// Judge every frame of this LCM log as fast as possible instead of listening.
    #[arg(long, value_name = "FILE")]
    log: Option<PathBuf>,
    /// Print one JSON line per frame on stdout (state, clearance, counts, stage times).
    #[arg(long)]
    json: bool,
    /// Write each frame's voxels as PLY (with label and role) into this folder.
    #[arg(long, value_name = "DIR")]
    dump: Option<PathBuf>,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    lhd_app::init_tracing(cli.common.verbose);
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{PROGRAM}: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> Result<()> {
    let cfg = Config::load(&cli.common)?;
    // First, before any thread: on success this executes the program again and does not return.
    if cfg.timing.retain_heap
        && let Err(e) = lhd_app::memory::retain_heap()
    {
        tracing::warn!(
            "{PROGRAM}: cannot execute itself again with {} set ({e}): freed heap memory may be \
             returned to the kernel and faulted in again every frame",
            lhd_app::memory::VAR
        );
    }
    if let Some(dir) = &cli.dump {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot create dump folder {}", dir.display()))?;
    }
    let mut judge = Judge::new(&cfg, cli.json, cli.dump.clone())?;
    match &cli.log {
        Some(path) => offline(&cfg, &mut judge, path),
        None => live(&cfg, &cli, judge),
    }
}

/// Everything needed to turn one decoded frame into a verdict.
struct Judge {
    detector: TunnelDetector,
    machine: Option<MachineModel>,
    angles: AngleHistory,
    /// The inclinometers' lag compensation, applied before the history.
    lag: lhd_kinematics::LagCompensator,
    angle_fresh: Freshness,
    json: bool,
    dump: Option<std::path::PathBuf>,
    seq: i64,
    frames: u64,
    faults: u64,
}

impl Judge {
    fn new(cfg: &Config, json: bool, dump: Option<PathBuf>) -> Result<Self> {
        let detector = TunnelDetector::new(cfg.tunnel).context("invalid [tunnel] configuration")?;
        let machine = match cfg.tunnel.mode {
            Mode::Kinematic => Some(
                MachineModel::from_config(&cfg.machine).context("invalid machine configuration")?,
            ),
            Mode::Paper => None,
        };
        Ok(Judge {
            detector,
            machine,
            angles: AngleHistory::new(cfg.timing.angle_history),
            lag: lhd_kinematics::LagCompensator::new(cfg.machine.inclinometer_lag)
                .context("invalid machine configuration")?,
            angle_fresh: Freshness::from_periods(
                cfg.timing.angle_period,
                cfg.timing.angle_timeout_periods,
            ),
            json,
            dump,
            seq: 0,
            frames: 0,
            faults: 0,
        })
    }

    fn add_angles(&mut self, m: &Inclination) {
        let ok = |s: i8| s == Inclination::STATUS_OK || s == Inclination::STATUS_DEGRADED;
        let reading = lhd_kinematics::Inclinations {
            boom: m.boom_inclination,
            bucket: m.bucket_inclination,
            chassis_pitch: m.chassis_pitch,
            chassis_roll: m.chassis_roll,
        };
        self.angles.push(AngleSample {
            utime: m.utime,
            inclinations: self.lag.push(m.utime, &reading),
            usable: ok(m.boom_status) && ok(m.bucket_status) && ok(m.chassis_status),
        });
    }

    /// Judges one frame; returns the status to publish and the result.
    fn frame(&mut self, cloud: &PointCloud) -> (CollisionStatus, TunnelResult) {
        let t0 = Instant::now();
        self.frames += 1;
        // The wire's coordinate arrays go to the range filter as they are (no gathered copy).
        let (x, y, z) = (&cloud.x, &cloud.y, &cloud.z);
        let mut tooth_tip = None;
        let result = match &self.machine {
            None => self.detector.judge_xyz(x, y, z, BucketPose::NotUsed),
            Some(model) => {
                let prediction = self
                    .angles
                    .at(cloud.utime, &self.angle_fresh)
                    .and_then(|incl| {
                        model
                            .predict(&incl)
                            .map_err(|e| FaultReason::Kinematics(e.to_string()))
                    });
                match &prediction {
                    Ok(p) => {
                        tooth_tip = p.tooth_tip_base;
                        self.detector.judge_xyz(x, y, z, BucketPose::Predicted(p))
                    }
                    Err(reason) => {
                        self.detector
                            .judge_xyz(x, y, z, BucketPose::Unavailable(reason))
                    }
                }
            }
        };
        let status = self.status(cloud.utime, &result, tooth_tip, t0);
        if self.json {
            println!("{}", output::json_line(cloud, &status, &result));
        }
        if let Some(dir) = &self.dump
            && let Err(e) = output::write_ply(dir, cloud.seq, &result)
        {
            tracing::warn!("PLY dump of frame {}: {e:#}", cloud.seq);
        }
        (status, result)
    }

    /// A FAULT status for input that is not a frame (undecodable) or for silence.
    fn fault(&mut self, source_utime: i64, reason: FaultReason) -> CollisionStatus {
        let r = TunnelResult::fault(reason);
        let status = self.status(source_utime, &r, None, Instant::now());
        if self.json {
            println!("{}", output::json_fault(&status));
        }
        status
    }

    fn status(
        &mut self,
        source_utime: i64,
        r: &TunnelResult,
        tooth_tip: Option<nalgebra::Point3<f64>>,
        t0: Instant,
    ) -> CollisionStatus {
        self.seq += 1;
        if r.state == State::Fault {
            self.faults += 1;
        }
        let th = self.detector.config().thresholds;
        let nan3 = [f64::NAN; 3];
        let (cb, co) = match r.closest {
            Some((b, o)) => (b.map(|v| v as f64), o.map(|v| v as f64)),
            None => (nan3, nan3),
        };
        CollisionStatus {
            utime: lhd_app::clock::now_utime(),
            source_utime,
            seq: self.seq,
            detector: "tunnel".into(),
            state: r.state.as_i8(),
            clearance: r.clearance,
            threshold: th.collision,
            warning_distance: th.warning,
            sat_value: f64::NAN,
            closest_bucket: cb,
            closest_other: co,
            frame: "lidar".into(),
            // "tunnel_hidden": the closest rock is inferred behind the bucket (not measured).
            part: match (r.closest.is_some(), r.decided_by) {
                (false, _) => String::new(),
                (true, lhd_detection::tunnel::Basis::Hidden) => "tunnel_hidden".into(),
                (true, _) => "tunnel".into(),
            },
            tooth_tip: tooth_tip.map_or(nan3, |p| [p.x, p.y, p.z]),
            fault_reason: r.fault.as_ref().map(|f| f.to_string()).unwrap_or_default(),
            processing_us: t0.elapsed().as_micros().min(i32::MAX as u128) as i32,
        }
    }
}

/// Offline: every frame of a log, as fast as possible.
fn offline(cfg: &Config, judge: &mut Judge, path: &std::path::Path) -> Result<()> {
    let reader = lcm_log::LogReader::open(path)
        .with_context(|| format!("cannot open log {}", path.display()))?;
    let mut undecodable = 0u64;
    for item in reader {
        let ev = item.with_context(|| format!("reading {}", path.display()))?;
        if ev.channel == cfg.channels.angles && judge.machine.is_some() {
            match Inclination::decode(&ev.data) {
                Ok(m) => judge.add_angles(&m),
                Err(e) => {
                    undecodable += 1;
                    tracing::warn!("undecodable {} event {}: {e}", ev.channel, ev.event_number);
                }
            }
        } else if ev.channel == cfg.channels.points {
            match PointCloud::decode(&ev.data) {
                Ok(cloud) => {
                    judge.frame(&cloud);
                }
                Err(e) => {
                    undecodable += 1;
                    judge.fault(ev.timestamp_us, FaultReason::Undecodable(e.to_string()));
                }
            }
        }
    }
    eprintln!(
        "{PROGRAM}: {} frames judged, {} FAULT, {undecodable} undecodable messages",
        judge.frames, judge.faults
    );
    Ok(())
}

/// What the LCM handlers hand to the main loop.
#[derive(Default)]
struct Inbox {
    /// Decoded frames (or the decode error) with their receive time.
    frames: Vec<(Result<PointCloud, String>, i64)>,
    angles: Vec<Inclination>,
    undecodable_angles: u64,
    received: i64,
}

fn live(cfg: &Config, cli: &Cli, mut judge: Judge) -> Result<()> {
    // Before any thread is started (the signal handler's, LCM's): they inherit the policy.
    lhd_app::realtime::apply(cfg.timing.realtime_priority, "timing.realtime_priority")?;
    if cfg.timing.realtime_priority > 0 {
        tracing::info!(
            "{PROGRAM}: SCHED_FIFO priority {}",
            cfg.timing.realtime_priority
        );
    }
    let shutdown = lhd_app::shutdown::Shutdown::install()?;
    let url = config::large_buffer_url(cli.common.resolve_lcm_url(Some(&cfg.lcm_url)))?;
    let lcm = Lcm::new(Some(&url)).with_context(|| format!("creating LCM on {url}"))?;
    tracing::info!(
        "{PROGRAM}: {:?} mode, {} -> {} on {}",
        cfg.tunnel.mode,
        cfg.channels.points,
        cfg.channels.status,
        lcm.url()
    );
    let inbox = Rc::new(RefCell::new(Inbox::default()));
    let ib = inbox.clone();
    let _points = lcm.subscribe_msg::<PointCloud, _>(
        &regex_literal(&cfg.channels.points),
        move |_, msg, raw| {
            let mut ib = ib.borrow_mut();
            ib.received += 1;
            ib.frames
                .push((msg.map_err(|e| e.to_string()), raw.recv_utime));
        },
    )?;
    let _angles = if judge.machine.is_some() {
        let ib = inbox.clone();
        Some(lcm.subscribe_msg::<Inclination, _>(
            &regex_literal(&cfg.channels.angles),
            move |_, msg, _| {
                let mut ib = ib.borrow_mut();
                ib.received += 1;
                match msg {
                    Ok(m) => ib.angles.push(m),
                    Err(_) => ib.undecodable_angles += 1,
                }
            },
        )?)
    } else {
        None
    };

    let period = Duration::from_secs_f64(cfg.timing.lidar_period);
    let timeout = period.mul_f64(cfg.timing.frame_timeout_periods);
    let mut heartbeat = Heartbeat::new(
        PROGRAM,
        Duration::from_secs_f64(cfg.timing.heartbeat_period),
    );
    let mut rate = lhd_app::rate::RateMeter::new(Duration::from_secs(5));
    let mut last_frame = Instant::now();
    let mut last_fault_tick = Instant::now();
    let mut last_state = State::Fault;
    let mut undecodable_frames = 0i64;
    let mut publish_errors = 0i64;
    let mut detail = String::from("waiting for the first frame");

    while !shutdown.requested() {
        lcm.handle_timeout(Duration::from_millis(20))
            .context("LCM receive")?;
        let (frames, angles) = {
            let mut ib = inbox.borrow_mut();
            heartbeat.received = ib.received;
            (
                std::mem::take(&mut ib.frames),
                std::mem::take(&mut ib.angles),
            )
        };
        for a in &angles {
            judge.add_angles(a);
        }
        for (frame, recv_utime) in frames {
            last_frame = Instant::now();
            last_fault_tick = last_frame;
            rate.tick();
            let status = match frame {
                Ok(cloud) => {
                    let (status, result) = judge.frame(&cloud);
                    if cfg.output.publish_labels {
                        let labels = output::labelled_cloud(&cloud, &result);
                        if let Err(e) = lcm.publish_msg(&cfg.channels.labels, &labels) {
                            publish_errors += 1;
                            tracing::warn!("publishing {}: {e}", cfg.channels.labels);
                        }
                    }
                    status
                }
                Err(e) => {
                    undecodable_frames += 1;
                    heartbeat.dropped += 1;
                    tracing::warn!("undecodable message on {}: {e}", cfg.channels.points);
                    judge.fault(recv_utime, FaultReason::Undecodable(e))
                }
            };
            last_state = State::from_i8(status.state).unwrap_or(State::Fault);
            detail = if status.fault_reason.is_empty() {
                format!("{} clearance {:.3} m", last_state, status.clearance)
            } else {
                format!("FAULT: {}", status.fault_reason)
            };
            match lcm.publish_msg(&cfg.channels.status, &status) {
                Ok(()) => heartbeat.published += 1,
                Err(e) => {
                    publish_errors += 1;
                    tracing::warn!("publishing {}: {e}", cfg.channels.status);
                }
            }
        }
        // Silence: FAULT every period once three periods have passed without a frame.
        let now = Instant::now();
        if now.duration_since(last_frame) >= timeout
            && now.duration_since(last_fault_tick) >= period
        {
            last_fault_tick = now;
            let age_ms = now.duration_since(last_frame).as_millis() as i64;
            let status = judge.fault(0, FaultReason::NoFrame { age_ms });
            last_state = State::Fault;
            detail = status.fault_reason.clone();
            match lcm.publish_msg(&cfg.channels.status, &status) {
                Ok(()) => heartbeat.published += 1,
                Err(e) => {
                    publish_errors += 1;
                    tracing::warn!("publishing {}: {e}", cfg.channels.status);
                }
            }
        }
        let health = if now.duration_since(last_frame) >= timeout {
            Health::Fault
        } else if last_state == State::Fault {
            Health::Degraded
        } else {
            Health::Ok
        };
        heartbeat.set_counter("frames", judge.frames as i64);
        heartbeat.set_counter("faults", judge.faults as i64);
        heartbeat.set_counter("undecodable_frames", undecodable_frames);
        heartbeat.set_counter(
            "undecodable_angles",
            inbox.borrow().undecodable_angles as i64,
        );
        heartbeat.set_counter("publish_errors", publish_errors);
        if let Err(e) = heartbeat.publish_if_due(&lcm, health, &detail, rate.rate_hz()) {
            tracing::warn!("publishing the heartbeat: {e}");
        }
    }
    eprintln!(
        "{PROGRAM}: stopped after {} frames ({} FAULT, {undecodable_frames} undecodable)",
        judge.frames, judge.faults
    );
    Ok(())
}

/// A channel name as an LCM (POSIX extended) regex matching exactly that name.
fn regex_literal(name: &str) -> String {
    let mut s = String::with_capacity(name.len() + 4);
    for c in name.chars() {
        if "\\.^$|?*+()[]{}".contains(c) {
            s.push('\\');
        }
        s.push(c);
    }
    s
}
