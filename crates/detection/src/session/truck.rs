//! The truck detector's session: inclinometer samples, truck poses and the LHD's own poses in,
//! one verdict per inclinometer sample (and FAULT when the input falls silent) out.

use lhd_kinematics::{LagConfig, MachineConfig};
use nalgebra::Isometry3;

use super::{SessionCounters, us};
use crate::admission::StreamGate;
use crate::angles::AngleTrack;
use crate::fault::FaultReason;
use crate::inputs::{AngleSample, PoseFrame, PoseSample, Stream, TruckPoseSample};
use crate::poses::LhdPoseTrack;
use crate::session::config::TruckSessionConfig;
use crate::state::Freshness;
use crate::truck::{TruckDetector, TruckVerdict};

/// Why a session could not be built.
#[derive(Debug, thiserror::Error)]
pub enum TruckSessionError {
    /// `[timing]` or `[inputs]`.
    #[error(transparent)]
    Session(#[from] super::SessionConfigError),
    /// `[truck]` or the machine description's working device and truck.
    #[error(transparent)]
    Detector(#[from] crate::truck::TruckDetectorError),
    /// The inclinometer lag compensation.
    #[error("machine description [inclinometer_lag]: {0}")]
    Lag(#[from] lhd_kinematics::LagError),
}

/// The truck detector's session (see the [module docs](super)).
///
/// Each admitted inclinometer sample is judged at its own instant: the truck's pose is placed
/// in the LHD base frame of that instant. A truck pose given in the world frame (`T_WT`) is
/// combined with the LHD's pose at the sample's time (`T_WB`, interpolated, or carried forward
/// at the LHD's last velocity for at most its stale period); a truck pose given in the base
/// frame (`T_BT` at its own stamp) is carried forward by the LHD's motion since its stamp when
/// LHD poses arrive, and used as it is when none do (then the LHD must stand still between
/// truck poses: the evaluation shows the error when it does not).
#[derive(Debug, Clone)]
pub struct TruckSession {
    detector: TruckDetector,
    angles: AngleTrack,
    truck_gate: StreamGate,
    truck: Option<TruckPoseSample>,
    lhd: LhdPoseTrack,
    accept_degraded: bool,
    accept_uncertain: bool,
    angle_fresh: Freshness,
    truck_fresh: Freshness,
    lhd_fresh: Freshness,
    angle_period_us: i64,
    started: Option<i64>,
    last_check: Option<i64>,
    verdicts: u64,
    faults: u64,
}

impl TruckSession {
    /// Validates `cfg` and the machine description (working device, truck) and builds the
    /// session.
    pub fn new(
        cfg: &TruckSessionConfig,
        machine: &MachineConfig,
    ) -> Result<Self, TruckSessionError> {
        Self::with_lag(cfg, machine, machine.inclinometer_lag)
    }

    /// [`TruckSession::new`] with another inclinometer lag compensation than the machine
    /// description's.
    pub fn with_lag(
        cfg: &TruckSessionConfig,
        machine: &MachineConfig,
        lag: LagConfig,
    ) -> Result<Self, TruckSessionError> {
        cfg.validate()?;
        let detector = TruckDetector::new(
            cfg.truck.clone(),
            machine.working_device.clone(),
            &machine.truck,
        )?;
        let t = &cfg.timing;
        let tolerance = us(cfg.inputs.clock_tolerance);
        let angle_fresh = Freshness::from_periods(t.angle_period, t.stale_periods);
        let truck_fresh = Freshness::from_periods(t.truck_pose_period, t.stale_periods);
        let lhd_fresh = Freshness::from_periods(t.lhd_pose_period, t.stale_periods);
        // Enough LHD poses to reach back to the oldest truck pose still fresh.
        let lhd_capacity = ((truck_fresh.max_age_us + lhd_fresh.max_age_us)
            / us(t.lhd_pose_period).max(1)) as usize
            + 4;
        Ok(TruckSession {
            detector,
            angles: AngleTrack::new(lag, 4, tolerance, angle_fresh.max_age_us)?,
            truck_gate: StreamGate::new(tolerance, truck_fresh.max_age_us),
            truck: None,
            lhd: LhdPoseTrack::new(lhd_capacity, tolerance, lhd_fresh.max_age_us),
            accept_degraded: cfg.inputs.accept_degraded_sensors,
            accept_uncertain: cfg.inputs.accept_uncertain_poses,
            angle_fresh,
            truck_fresh,
            lhd_fresh,
            angle_period_us: us(t.angle_period),
            started: None,
            last_check: None,
            verdicts: 0,
            faults: 0,
        })
    }

    /// The detector on one sample.
    pub fn detector(&self) -> &TruckDetector {
        &self.detector
    }

    /// True when the truck's pose comes from messages (not fixed by configuration).
    pub fn needs_truck_pose(&self) -> bool {
        self.detector.fixed_truck_pose().is_none()
    }

    /// An inclinometer sample received at `now`: judged at once when admitted (a rejected
    /// sample gives no verdict; the watchdog says FAULT once the last admitted one is stale).
    pub fn angles(&mut self, s: AngleSample, now: i64) -> Option<TruckVerdict> {
        self.start(now);
        self.angles.push(s, now).ok()?;
        self.last_check = Some(now);
        Some(self.judge_latest(now))
    }

    /// A truck pose received at `now`.
    pub fn truck_pose(&mut self, p: TruckPoseSample, now: i64) {
        self.start(now);
        if self
            .truck_gate
            .admit(p.sample.utime, now, p.sample.is_finite())
            .is_ok()
        {
            self.truck = Some(p);
        }
    }

    /// The LHD's own pose (`T_WB`) received at `now`.
    pub fn lhd_pose(&mut self, p: PoseSample, now: i64) {
        self.start(now);
        let _ = self.lhd.push(p, now);
    }

    /// A message on `stream` that could not be decoded: counted.
    pub fn undecodable(&mut self, stream: Stream, now: i64) {
        self.start(now);
        match stream {
            Stream::Angles => self.angles.count_undecodable(),
            Stream::TruckPose => self.truck_gate.count_undecodable(),
            Stream::LhdPose => self.lhd.count_undecodable(),
            Stream::Clouds => {}
        }
    }

    /// The watchdog at `now`: when no verdict was given for an angle period, or the latest
    /// inclinometer sample has just gone stale, the latest input is judged again and a FAULT
    /// (stale or missing input) is returned; nothing otherwise.
    pub fn poll(&mut self, now: i64) -> Option<TruckVerdict> {
        self.start(now);
        let since = self.last_check.or(self.started)?;
        let period_over = now.saturating_sub(since) >= self.angle_period_us;
        let went_stale = self.stale_at().is_some_and(|s| now >= s && since < s);
        if !(period_over || went_stale) {
            return None;
        }
        self.last_check = Some(now);
        let v = self.judge_at(now);
        // Only a FAULT is news between samples.
        v.fault.as_ref()?;
        self.verdicts += 1;
        self.faults += 1;
        Some(v)
    }

    /// When [`TruckSession::poll`] has work next (`None` before the first input): an angle
    /// period after the last verdict, or the instant the latest sample goes stale if sooner.
    pub fn next_deadline(&self) -> Option<i64> {
        let since = self.last_check.or(self.started)?;
        let next = since.saturating_add(self.angle_period_us);
        Some(match self.stale_at() {
            Some(s) if s > since => next.min(s),
            _ => next,
        })
    }

    /// The first instant at which the latest admitted sample is stale.
    fn stale_at(&self) -> Option<i64> {
        let a = self.angles.history().latest()?;
        Some(
            a.utime
                .saturating_add(self.angle_fresh.max_age_us)
                .saturating_add(1),
        )
    }

    /// Verdicts given and what each input stream let in.
    pub fn counters(&self) -> SessionCounters {
        let mut streams = vec![(Stream::Angles, *self.angles.counters())];
        if self.needs_truck_pose() {
            streams.push((Stream::TruckPose, *self.truck_gate.counters()));
        }
        streams.push((Stream::LhdPose, *self.lhd.counters()));
        SessionCounters {
            verdicts: self.verdicts,
            faults: self.faults,
            streams,
        }
    }

    fn start(&mut self, now: i64) {
        self.started.get_or_insert(now);
    }

    fn judge_latest(&mut self, now: i64) -> TruckVerdict {
        let v = self.judge_at(now);
        self.verdicts += 1;
        if v.fault.is_some() {
            self.faults += 1;
        }
        v
    }

    fn judge_at(&self, now: i64) -> TruckVerdict {
        let Some(a) = self.angles.history().latest() else {
            return TruckVerdict::fault(FaultReason::NoAngles, 0);
        };
        if !self.angle_fresh.is_fresh(a.utime, now) {
            let reason = FaultReason::StaleAngles {
                age_ms: now.saturating_sub(a.utime) / 1000,
                limit_ms: self.angle_fresh.max_age_us / 1000,
            };
            return TruckVerdict::fault(reason, a.utime);
        }
        if let Some((sensor, status)) = a.unusable_sensor(self.accept_degraded) {
            return TruckVerdict::fault(FaultReason::SensorStatus { sensor, status }, a.utime);
        }
        match self.truck_in_base(a.utime, now) {
            Ok(t_bt) => self.detector.judge(&a.inclinations, &t_bt, a.utime),
            Err(reason) => self
                .detector
                .fault_with_bucket(reason, &a.inclinations, a.utime),
        }
    }

    /// `T_BT` at the instant `t` (an inclinometer sample's), judged at `now`.
    fn truck_in_base(&self, t: i64, now: i64) -> Result<Isometry3<f64>, FaultReason> {
        if let Some(p) = self.detector.fixed_truck_pose() {
            return Ok(p);
        }
        let tp = self.truck.as_ref().ok_or(FaultReason::NoTruckPose)?;
        let s = &tp.sample;
        if !self.truck_fresh.is_fresh(s.utime, now) {
            return Err(FaultReason::StaleTruckPose {
                age_ms: now.saturating_sub(s.utime) / 1000,
                limit_ms: self.truck_fresh.max_age_us / 1000,
            });
        }
        if !s.status.usable(self.accept_uncertain) {
            return Err(FaultReason::TruckPoseStatus(s.status));
        }
        let lhd_at = |u: i64| self.lhd.at(u, &self.lhd_fresh, self.accept_uncertain);
        match tp.frame {
            PoseFrame::World => Ok(lhd_at(t)?.inverse() * s.pose),
            PoseFrame::Base if self.lhd.is_empty() => Ok(s.pose),
            PoseFrame::Base => Ok(lhd_at(t)?.inverse() * lhd_at(s.utime)? * s.pose),
        }
    }
}
