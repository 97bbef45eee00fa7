//! The tunnel detector's session: clouds from one or more LiDARs and inclinometer samples in,
//! one verdict per frame (and FAULT for silence) out.

use lhd_kinematics::{LagConfig, MachineConfig};
use nalgebra::Point3;

use super::{SessionCounters, us};
use crate::admission::{StreamCounters, StreamGate};
use crate::angles::AngleTrack;
use crate::fault::FaultReason;
use crate::inputs::{AngleSample, Cloud, Stream};
use crate::session::config::TunnelSessionConfig;
use crate::state::Freshness;
use crate::tunnel::{
    BucketPose, LidarMount, MachineModel, Mode, Prediction, TunnelDetector, TunnelResult,
};

/// Why a session could not be built.
#[derive(Debug, thiserror::Error)]
pub enum TunnelSessionError {
    /// `[timing]` or `[inputs]`.
    #[error(transparent)]
    Session(#[from] super::SessionConfigError),
    /// `[tunnel]`.
    #[error("[tunnel]: {0}")]
    Tunnel(#[from] crate::tunnel::ConfigError),
    /// The machine description.
    #[error("machine description: {0}")]
    Machine(#[from] crate::tunnel::MachineError),
    /// The inclinometer lag compensation.
    #[error("machine description [inclinometer_lag]: {0}")]
    Lag(#[from] lhd_kinematics::LagError),
}

/// One verdict of the tunnel detector.
#[derive(Debug, Clone, PartialEq)]
pub struct TunnelVerdict {
    /// The LiDAR whose frame (or silence) this is about; empty when not known (an undecodable
    /// message).
    pub sensor: String,
    /// The frame's scan counter (0 when not a frame).
    pub seq: i64,
    /// The frame's capture time in the machine's clock (0 when not a frame).
    pub source_utime: i64,
    /// When the frame arrived (the `now` of its input), or when the FAULT was decided.
    pub received: i64,
    /// When it was judged (the `now` of the call that returned it).
    pub judged: i64,
    /// The detector's result.
    pub result: TunnelResult,
    /// Kinematic mode: the predicted volumes used (bucket box, machine boxes, hull), in the
    /// LiDAR's frame.
    pub prediction: Option<Prediction>,
}

impl TunnelVerdict {
    /// The tooth tip in B, when the kinematics gave one.
    pub fn tooth_tip(&self) -> Option<Point3<f64>> {
        self.prediction.as_ref().and_then(|p| p.tooth_tip_base)
    }
}

#[derive(Debug, Clone)]
struct LidarStream {
    mount: LidarMount,
    gate: StreamGate,
    /// Arrival of its last admitted frame.
    last_frame: Option<i64>,
    /// The last silence FAULT.
    last_silence: Option<i64>,
}

#[derive(Debug, Clone)]
struct Pending {
    lidar: usize,
    cloud: Cloud,
    capture: i64,
    received: i64,
    deadline: i64,
}

/// The tunnel detector's session (see the [module docs](super)).
#[derive(Debug, Clone)]
pub struct TunnelSession {
    detector: TunnelDetector,
    machine: MachineModel,
    lidars: Vec<LidarStream>,
    angles: AngleTrack,
    accept_degraded: bool,
    angle_fresh: Freshness,
    lidar_stale_us: i64,
    lidar_period_us: i64,
    angle_wait_us: i64,
    /// Clouds that were no frame of a known LiDAR (undecodable, unknown id).
    other_clouds: StreamCounters,
    pending: Option<Pending>,
    started: Option<i64>,
    verdicts: u64,
    faults: u64,
}

impl TunnelSession {
    /// Validates `cfg` and the machine description and builds the session.
    pub fn new(
        cfg: &TunnelSessionConfig,
        machine: &MachineConfig,
    ) -> Result<Self, TunnelSessionError> {
        Self::with_lag(cfg, machine, machine.inclinometer_lag)
    }

    /// [`TunnelSession::new`] with another inclinometer lag compensation than the machine
    /// description's.
    pub fn with_lag(
        cfg: &TunnelSessionConfig,
        machine: &MachineConfig,
        lag: LagConfig,
    ) -> Result<Self, TunnelSessionError> {
        cfg.validate()?;
        let detector = TunnelDetector::new(cfg.tunnel)?;
        let machine = MachineModel::from_config(machine)?;
        let t = &cfg.timing;
        let tolerance = us(cfg.inputs.clock_tolerance);
        let lidar_stale_us = us(t.lidar_period * t.stale_periods);
        let angle_fresh = Freshness::from_periods(t.angle_period, t.stale_periods);
        let lidars = machine
            .lidars
            .iter()
            .map(|m| LidarStream {
                mount: m.clone(),
                gate: StreamGate::new(tolerance, lidar_stale_us),
                last_frame: None,
                last_silence: None,
            })
            .collect();
        Ok(TunnelSession {
            detector,
            lidars,
            angles: AngleTrack::new(lag, t.angle_history, tolerance, angle_fresh.max_age_us)?,
            accept_degraded: cfg.inputs.accept_degraded_sensors,
            angle_fresh,
            lidar_stale_us,
            lidar_period_us: us(t.lidar_period),
            angle_wait_us: us(t.angle_wait),
            machine,
            other_clouds: StreamCounters::default(),
            pending: None,
            started: None,
            verdicts: 0,
            faults: 0,
        })
    }

    /// The detector on one frame.
    pub fn detector(&self) -> &TunnelDetector {
        &self.detector
    }

    /// The machine model (working device, LiDARs, chassis).
    pub fn machine(&self) -> &MachineModel {
        &self.machine
    }

    /// True in kinematic mode (the session needs inclinometer samples).
    pub fn needs_angles(&self) -> bool {
        self.detector.config().mode == Mode::Kinematic
    }

    /// An inclinometer sample received at `now`. Returns the frame that was waiting for it, if
    /// any, judged.
    pub fn angles(&mut self, s: AngleSample, now: i64) -> Vec<TunnelVerdict> {
        self.start(now);
        let _ = self.angles.push(s, now);
        let mut out = Vec::new();
        if let Some(p) = &self.pending
            && self.angles.newest().is_some_and(|n| n >= p.capture)
        {
            self.judge_pending(now, &mut out);
        }
        out
    }

    /// A point cloud received at `now`. Returns the verdicts it settles: a frame still waiting
    /// is judged first; this one is judged at once unless, in kinematic mode, the inclination
    /// sample at its capture time has not arrived yet (it then waits, at most
    /// `timing.angle_wait`). A frame of an unknown LiDAR, or whose stamp is rejected, is FAULT.
    pub fn cloud(&mut self, cloud: Cloud, now: i64) -> Vec<TunnelVerdict> {
        self.start(now);
        let mut out = Vec::new();
        let Some(i) = self.lidars.iter().position(|l| l.mount.id == cloud.sensor) else {
            self.other_clouds.invalid += 1;
            let reason = FaultReason::UnknownLidar {
                sensor: cloud.sensor.clone(),
            };
            out.push(self.fault(cloud.sensor, reason, now));
            return out;
        };
        let l = &mut self.lidars[i];
        let capture = cloud.utime.saturating_add(l.mount.clock_offset_us);
        if let Err(why) = l.gate.admit(capture, now, true) {
            let reason = FaultReason::FrameRejected {
                sensor: cloud.sensor.clone(),
                why,
            };
            out.push(self.fault(cloud.sensor, reason, now));
            return out;
        }
        l.last_frame = Some(now);
        if self.pending.is_some() {
            self.judge_pending(now, &mut out);
        }
        let pending = Pending {
            lidar: i,
            cloud,
            capture,
            received: now,
            deadline: now.saturating_add(self.angle_wait_us),
        };
        let waits = self.needs_angles()
            && self.angle_wait_us > 0
            && self.angles.newest().is_none_or(|n| n < capture);
        self.pending = Some(pending);
        if !waits {
            self.judge_pending(now, &mut out);
        }
        out
    }

    /// A message on `stream` that could not be decoded, received at `now`: counted; for a
    /// cloud, a FAULT verdict (a frame was lost).
    pub fn undecodable(&mut self, stream: Stream, error: String, now: i64) -> Vec<TunnelVerdict> {
        self.start(now);
        match stream {
            Stream::Clouds => {
                self.other_clouds.undecodable += 1;
                let reason = FaultReason::Undecodable { stream, error };
                vec![self.fault(String::new(), reason, now)]
            }
            Stream::Angles => {
                self.angles.count_undecodable();
                Vec::new()
            }
            Stream::TruckPose | Stream::LhdPose => Vec::new(),
        }
    }

    /// The watchdogs at `now`: a frame whose wait for inclinations is over is judged; a LiDAR
    /// silent for its stale period gives FAULT, repeated every LiDAR period while it stays
    /// silent (counted from the first input the session saw).
    pub fn poll(&mut self, now: i64) -> Vec<TunnelVerdict> {
        self.start(now);
        let mut out = Vec::new();
        if self.pending.as_ref().is_some_and(|p| now >= p.deadline) {
            self.judge_pending(now, &mut out);
        }
        let started = self.started.unwrap_or(now);
        for i in 0..self.lidars.len() {
            let l = &self.lidars[i];
            let since = l.last_frame.unwrap_or(started);
            let age = now.saturating_sub(since);
            let repeat = l
                .last_silence
                .is_none_or(|t| now.saturating_sub(t) >= self.lidar_period_us);
            if age >= self.lidar_stale_us && repeat {
                let sensor = l.mount.id.clone();
                self.lidars[i].last_silence = Some(now);
                let reason = FaultReason::NoFrame {
                    sensor: sensor.clone(),
                    age_ms: age / 1000,
                };
                out.push(self.fault(sensor, reason, now));
            }
        }
        out
    }

    /// When [`TunnelSession::poll`] has work next (`None` before the first input).
    pub fn next_deadline(&self) -> Option<i64> {
        let started = self.started?;
        let mut next = self.pending.as_ref().map_or(i64::MAX, |p| p.deadline);
        for l in &self.lidars {
            let silent_at = l
                .last_frame
                .unwrap_or(started)
                .saturating_add(self.lidar_stale_us);
            let at = match l.last_silence {
                Some(t) => silent_at.max(t.saturating_add(self.lidar_period_us)),
                None => silent_at,
            };
            next = next.min(at);
        }
        Some(next)
    }

    /// Judges the waiting frame now, if any (e.g. at the end of a log).
    pub fn flush(&mut self, now: i64) -> Vec<TunnelVerdict> {
        let mut out = Vec::new();
        self.judge_pending(now, &mut out);
        out
    }

    /// Verdicts given and what each input stream let in.
    pub fn counters(&self) -> SessionCounters {
        let mut clouds = self.other_clouds;
        for l in &self.lidars {
            let c = l.gate.counters();
            clouds.accepted += c.accepted;
            clouds.future += c.future;
            clouds.too_old += c.too_old;
            clouds.duplicate += c.duplicate;
            clouds.out_of_order += c.out_of_order;
            clouds.invalid += c.invalid;
            clouds.undecodable += c.undecodable;
        }
        let mut streams = vec![(Stream::Clouds, clouds)];
        if self.needs_angles() {
            streams.push((Stream::Angles, *self.angles.counters()));
        }
        SessionCounters {
            verdicts: self.verdicts,
            faults: self.faults,
            streams,
        }
    }

    fn start(&mut self, now: i64) {
        self.started.get_or_insert(now);
    }

    fn fault(&mut self, sensor: String, reason: FaultReason, now: i64) -> TunnelVerdict {
        self.count(TunnelVerdict {
            sensor,
            seq: 0,
            source_utime: 0,
            received: now,
            judged: now,
            result: TunnelResult::fault(reason),
            prediction: None,
        })
    }

    fn count(&mut self, v: TunnelVerdict) -> TunnelVerdict {
        self.verdicts += 1;
        if v.result.fault.is_some() {
            self.faults += 1;
        }
        v
    }

    fn judge_pending(&mut self, now: i64, out: &mut Vec<TunnelVerdict>) {
        let Some(p) = self.pending.take() else {
            return;
        };
        let mount = &self.lidars[p.lidar].mount;
        let (x, y, z) = (&p.cloud.x, &p.cloud.y, &p.cloud.z);
        let (result, prediction) = match self.detector.config().mode {
            Mode::Paper => (self.detector.judge_xyz(x, y, z, BucketPose::NotUsed), None),
            Mode::Kinematic => {
                let prediction = self
                    .angles
                    .history()
                    .at(p.capture, &self.angle_fresh, self.accept_degraded)
                    .and_then(|incl| {
                        self.machine
                            .predict(&incl, &mount.t_bl)
                            .map_err(FaultReason::Kinematics)
                    });
                match prediction {
                    Ok(pr) => (
                        self.detector.judge_xyz(x, y, z, BucketPose::Predicted(&pr)),
                        Some(pr),
                    ),
                    Err(reason) => (
                        self.detector
                            .judge_xyz(x, y, z, BucketPose::Unavailable(&reason)),
                        None,
                    ),
                }
            }
        };
        let v = TunnelVerdict {
            sensor: p.cloud.sensor,
            seq: p.cloud.seq,
            source_utime: p.capture,
            received: p.received,
            judged: now,
            result,
            prediction,
        };
        out.push(self.count(v));
    }
}
