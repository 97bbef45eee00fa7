//! The bucket-vs-truck detector (the paper's Algorithm 2, kinematics-based), as a pure function
//! of one inclination sample, one truck pose and the current time.
//!
//! Pipeline: inclinations (boom, bucket, chassis pitch and roll; mounting offsets removed) ->
//! joint angles (the inclinometer model of ARCHITECTURE.md) -> bucket frame and key points in B
//! -> bucket box (the exact box of the bucket in its frame K, or the paper's PCA box of the key
//! points) -> SAT against every truck box (the open-top bed's parts, cab, chassis; or the naive
//! single box) -> exact clearance between the bucket's convex hull and the truck boxes.
//!
//! **Which value drives the state.** The state comes from the exact clearance: the distance
//! between the bucket's convex hull (the key points) and the nearest truck box, from GJK, or
//! minus the exact penetration depth when they overlap. The SAT value is reported alongside:
//! positive, it is only a lower bound of the *box's* clearance, which is itself at most the
//! hull's clearance (the hull lies inside the box); negative, the box overlaps a truck part,
//! which the hull may not. Because the hull is inside the box, the exact clearance is never
//! below a positive SAT value, so the state is never less cautious than the SAT's. One guard
//! on top: when the SAT says the box overlaps a part, the state is never CLEAR (at least
//! WARNING), whatever the hull's clearance.
//!
//! **Ambiguous readings.** A sensor that reads its axis' angle above the horizontal cannot tell
//! an axis steeper than the vertical from its mirror image; with a raised boom and a curled
//! bucket both joint-angle solutions can lie within the limits. The detector then checks every
//! solution and reports the worst (smallest clearance), never a guess.
//!
//! **FAULT** (never CLEAR when the detector does not know): no angle sample, a stale one, a
//! sensor status that is not OK (DEGRADED is accepted only with `accept_degraded_sensors`), an
//! inclination no joint angle within the limits explains, a tilt beyond the limit, non-finite
//! values; no truck pose, a stale one, status LOST (UNCERTAIN only with
//! `accept_uncertain_truck_pose`), a non-finite pose.

use lhd_geometry::exact::{ConvexShape, signed_distance_convex_obb};
use lhd_geometry::truck::{TruckConfig, TruckModel};
use lhd_geometry::{GeometryError, Obb, sat_obb_obb};
use lhd_kinematics::{
    Inclinations, JointAngles, KinematicsError, WorkingDevice, WorkingDeviceConfig,
};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion};
use serde::Deserialize;

use crate::state::{Freshness, State, Thresholds, ThresholdsError};

/// Which box wraps the bucket for the SAT.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BucketBox {
    /// The bucket's known box in its frame K, moved by the bucket's pose (tight, cheap).
    Exact,
    /// The PCA box of the key points in B, as in the paper (larger; see the report).
    Pca,
}

/// Where the truck's pose comes from.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(rename_all = "lowercase", tag = "source", deny_unknown_fields)]
pub enum TruckPoseSource {
    /// From the `TRUCK_POSE` messages passed to [`TruckDetector::judge`].
    Topic,
    /// A fixed, configured pose; messages are ignored.
    Fixed {
        /// Truck origin in B, metres.
        position: [f64; 3],
        /// Truck frame -> B, unit quaternion `[w, x, y, z]`.
        orientation: [f64; 4],
    },
}

/// The detector's tunables (`config/truck-detector.toml` `[detector]`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TruckDetectorConfig {
    /// COLLISION below this clearance, metres (the paper's 0.15).
    pub collision_threshold: f64,
    /// WARNING below this clearance, metres.
    pub warning_distance: f64,
    /// Subtracted from the exact clearance before the thresholds, metres: the error of the
    /// kinematic chain (inclinometer noise and quantum, what remains of their lag, calibration).
    /// Default 0.02.
    #[serde(default = "default_clearance_margin")]
    pub clearance_margin: f64,
    /// Expected period of the angle samples, seconds (50 Hz: 0.02).
    pub angle_period_s: f64,
    /// Expected period of the truck pose messages, seconds.
    pub truck_pose_period_s: f64,
    /// Inputs older than this many expected periods are stale (FAULT).
    pub stale_periods: f64,
    /// Which bucket box the SAT uses.
    pub bucket_box: BucketBox,
    /// Accept sensors reporting DEGRADED (usable but out of spec).
    pub accept_degraded_sensors: bool,
    /// Accept truck poses reporting UNCERTAIN.
    pub accept_uncertain_truck_pose: bool,
    /// Truck pose source.
    pub truck_pose: TruckPoseSource,
}

fn default_clearance_margin() -> f64 {
    0.02
}

/// Why a configuration was rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TruckDetectorError {
    /// Thresholds.
    #[error(transparent)]
    Thresholds(#[from] ThresholdsError),
    /// Working device.
    #[error(transparent)]
    Kinematics(#[from] KinematicsError),
    /// Truck or bucket geometry.
    #[error(transparent)]
    Geometry(#[from] GeometryError),
    /// Another value.
    #[error("invalid truck detector configuration: {0}")]
    Config(String),
}

/// A sensor's self-reported status (`inclination_t::STATUS_*`, `truck_pose_t::STATUS_*`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SensorStatus {
    /// Good.
    Ok,
    /// Usable, out of spec (inclinometer DEGRADED, truck pose UNCERTAIN).
    Degraded,
    /// Do not use (FAILED, LOST).
    Failed,
    /// Silent.
    NoData,
    /// A value this program does not know.
    Unknown(i8),
}

/// One inclination sample with its sensors' statuses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AngleSample {
    /// What the inclinometers read (offsets included).
    pub inclinations: Inclinations,
    /// Boom sensor status.
    pub boom_status: SensorStatus,
    /// Bucket sensor status.
    pub bucket_status: SensorStatus,
    /// Chassis sensor status.
    pub chassis_status: SensorStatus,
    /// Sample time, microseconds.
    pub stamp_us: i64,
}

/// One truck pose: `T_BT`, the truck frame in B.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruckPoseSample {
    /// Truck frame in B.
    pub t_bt: Isometry3<f64>,
    /// The estimator's status.
    pub status: SensorStatus,
    /// Estimate time, microseconds.
    pub stamp_us: i64,
}

/// The detector's verdict on one angle sample.
#[derive(Debug, Clone, PartialEq)]
pub struct TruckVerdict {
    /// CLEAR / WARNING / COLLISION / FAULT.
    pub state: State,
    /// Exact signed clearance bucket hull to truck minus `clearance_margin`, metres (negative:
    /// penetration). NaN in FAULT.
    pub clearance: f64,
    /// The SAT value of the bucket box against the nearest part (lower bound of the box's
    /// clearance, or minus its penetration depth). NaN in FAULT.
    pub sat_value: f64,
    /// The SAT value with the other bucket box kind (PCA when `bucket_box` is exact and the
    /// other way round), for comparison. NaN in FAULT.
    pub sat_value_other_box: f64,
    /// The truck part that is closest or hit ("" in FAULT).
    pub part: &'static str,
    /// The truck part the SAT found closest ("" in FAULT).
    pub sat_part: &'static str,
    /// Closest point on the bucket, in B (NaN in FAULT).
    pub closest_bucket: Point3<f64>,
    /// Closest point on the truck, in B (NaN in FAULT).
    pub closest_truck: Point3<f64>,
    /// Tooth tip in B (NaN when the angles are unusable).
    pub tooth_tip: Point3<f64>,
    /// The joint angles used (the worst candidate when ambiguous).
    pub joint_angles: Option<JointAngles>,
    /// How many joint-angle solutions the inclinations allowed (0 in FAULT before kinematics).
    pub candidates: usize,
    /// Why the state is FAULT; empty otherwise.
    pub fault_reason: String,
    /// Stamp of the angle sample judged (0 when there was none).
    pub source_stamp_us: i64,
}

fn nan_point() -> Point3<f64> {
    Point3::new(f64::NAN, f64::NAN, f64::NAN)
}

impl TruckVerdict {
    /// A FAULT verdict with its reason.
    pub fn fault(reason: String, source_stamp_us: i64) -> TruckVerdict {
        TruckVerdict {
            state: State::Fault,
            clearance: f64::NAN,
            sat_value: f64::NAN,
            sat_value_other_box: f64::NAN,
            part: "",
            sat_part: "",
            closest_bucket: nan_point(),
            closest_truck: nan_point(),
            tooth_tip: nan_point(),
            joint_angles: None,
            candidates: 0,
            fault_reason: reason,
            source_stamp_us,
        }
    }
}

/// The bucket-vs-truck detector.
#[derive(Debug, Clone)]
pub struct TruckDetector {
    cfg: TruckDetectorConfig,
    thresholds: Thresholds,
    angle_fresh: Freshness,
    pose_fresh: Freshness,
    device: WorkingDevice,
    truck: TruckModel,
    hull: ConvexShape,
    fixed_pose: Option<Isometry3<f64>>,
}

/// The unit quaternion `[w, x, y, z]` as a rotation, or `None` when it is not finite or not
/// of unit length (within 1e-6).
pub fn unit_quaternion(q: [f64; 4]) -> Option<UnitQuaternion<f64>> {
    let [w, x, y, z] = q;
    let quat = nalgebra::Quaternion::new(w, x, y, z);
    if !q.iter().all(|v| v.is_finite()) || (quat.norm() - 1.0).abs() > 1e-6 {
        return None;
    }
    Some(UnitQuaternion::from_quaternion(quat))
}

fn status_problem(
    name: &str,
    s: SensorStatus,
    accept_degraded: bool,
    degraded_word: &str,
) -> Option<String> {
    match s {
        SensorStatus::Ok => None,
        SensorStatus::Degraded if accept_degraded => None,
        SensorStatus::Degraded => Some(format!("{name} status {degraded_word}")),
        SensorStatus::Failed => Some(format!("{name} status FAILED")),
        SensorStatus::NoData => Some(format!("{name} status NO_DATA")),
        SensorStatus::Unknown(v) => Some(format!("{name} status unknown ({v})")),
    }
}

impl TruckDetector {
    /// Validates everything and builds the detector.
    pub fn new(
        cfg: TruckDetectorConfig,
        device: WorkingDeviceConfig,
        truck: &TruckConfig,
    ) -> Result<TruckDetector, TruckDetectorError> {
        let thresholds = Thresholds::new(cfg.collision_threshold, cfg.warning_distance)?;
        for (name, v) in [
            ("angle_period_s", cfg.angle_period_s),
            ("truck_pose_period_s", cfg.truck_pose_period_s),
            ("stale_periods", cfg.stale_periods),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(TruckDetectorError::Config(format!(
                    "{name} must be > 0, got {v}"
                )));
            }
        }
        if !(cfg.clearance_margin.is_finite() && cfg.clearance_margin >= 0.0) {
            return Err(TruckDetectorError::Config(format!(
                "clearance_margin must be finite and >= 0, got {}",
                cfg.clearance_margin
            )));
        }
        let fixed_pose = match cfg.truck_pose {
            TruckPoseSource::Topic => None,
            TruckPoseSource::Fixed {
                position,
                orientation,
            } => {
                let rot = unit_quaternion(orientation).ok_or_else(|| {
                    TruckDetectorError::Config(format!(
                        "truck_pose.orientation must be a unit quaternion [w, x, y, z], got {orientation:?}"
                    ))
                })?;
                if !position.iter().all(|v| v.is_finite()) {
                    return Err(TruckDetectorError::Config(format!(
                        "truck_pose.position must be finite, got {position:?}"
                    )));
                }
                Some(Isometry3::from_parts(Translation3::from(position), rot))
            }
        };
        let device = WorkingDevice::new(device)?;
        let truck = TruckModel::from_config(truck)?;
        let hull = ConvexShape::from_points(device.key_points_local())?;
        Ok(TruckDetector {
            angle_fresh: Freshness::from_periods(cfg.angle_period_s, cfg.stale_periods),
            pose_fresh: Freshness::from_periods(cfg.truck_pose_period_s, cfg.stale_periods),
            thresholds,
            cfg,
            device,
            truck,
            hull,
            fixed_pose,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &TruckDetectorConfig {
        &self.cfg
    }

    /// The thresholds in force.
    pub fn thresholds(&self) -> Thresholds {
        self.thresholds
    }

    /// The working device.
    pub fn device(&self) -> &WorkingDevice {
        &self.device
    }

    /// The truck model.
    pub fn truck(&self) -> &TruckModel {
        &self.truck
    }

    /// Age limit of the angle samples, microseconds.
    pub fn angle_max_age_us(&self) -> i64 {
        self.angle_fresh.max_age_us
    }

    /// Age limit of the truck poses, microseconds (irrelevant for a fixed pose).
    pub fn truck_pose_max_age_us(&self) -> i64 {
        self.pose_fresh.max_age_us
    }

    /// True when the truck pose is fixed by configuration.
    pub fn has_fixed_truck_pose(&self) -> bool {
        self.fixed_pose.is_some()
    }

    /// The bucket box of kind `kind` for bucket frame `k` (in B).
    pub fn bucket_box(&self, kind: BucketBox, k: &Isometry3<f64>) -> Obb {
        match kind {
            BucketBox::Exact => {
                let (c, h) = self.device.bucket_box_local();
                Obb::new(&(k * c), h)
            }
            BucketBox::Pca => {
                let mut pts = [Point3::origin(); 16];
                let local = self.device.key_points_local();
                let n = local.len().min(16);
                for (d, p) in pts.iter_mut().zip(local) {
                    *d = k * p;
                }
                // 12 finite key points: PCA cannot fail; fall back to the exact box if it did.
                Obb::from_points_pca(&pts[..n])
                    .unwrap_or_else(|_| self.bucket_box(BucketBox::Exact, k))
            }
        }
    }

    /// Judges one angle sample against the latest truck pose at time `now_us`.
    /// `angles` is the latest sample (or `None` if none arrived yet), `truck_pose` the latest
    /// truck pose (ignored with a fixed pose).
    pub fn judge(
        &self,
        angles: Option<&AngleSample>,
        truck_pose: Option<&TruckPoseSample>,
        now_us: i64,
    ) -> TruckVerdict {
        let Some(a) = angles else {
            return TruckVerdict::fault("no LHD_ANGLES received".into(), 0);
        };
        let stamp = a.stamp_us;
        if !self.angle_fresh.is_fresh(stamp, now_us) {
            return TruckVerdict::fault(
                format!(
                    "LHD_ANGLES stale: sample age {:.1} ms, limit {:.1} ms",
                    (now_us - stamp) as f64 / 1e3,
                    self.angle_fresh.max_age_us as f64 / 1e3
                ),
                stamp,
            );
        }
        let acc = self.cfg.accept_degraded_sensors;
        for (name, s) in [
            ("boom inclinometer", a.boom_status),
            ("bucket inclinometer", a.bucket_status),
            ("chassis inclinometer", a.chassis_status),
        ] {
            if let Some(p) = status_problem(name, s, acc, "DEGRADED") {
                return TruckVerdict::fault(p, stamp);
            }
        }
        let cands = match self.device.joint_angle_candidates(&a.inclinations) {
            Ok(c) => c,
            Err(e) => return TruckVerdict::fault(format!("inclinations unusable: {e}"), stamp),
        };
        let t_bt = match self.truck_pose_in(truck_pose, now_us) {
            Ok(t) => t,
            Err(reason) => {
                // The bucket's pose is known: report the tooth tip even though the truck is not.
                let mut v = TruckVerdict::fault(reason, stamp);
                if let [q] = cands.as_slice() {
                    let (_, k) = self.device.frames(q);
                    v.tooth_tip = k * self.device.tooth_tip_local();
                    v.joint_angles = Some(*q);
                }
                v.candidates = cands.as_slice().len();
                return v;
            }
        };
        let mut parts = Vec::with_capacity(self.truck.parts().len());
        self.truck.boxes_in(&t_bt, &mut parts);

        let other_kind = match self.cfg.bucket_box {
            BucketBox::Exact => BucketBox::Pca,
            BucketBox::Pca => BucketBox::Exact,
        };
        let mut worst: Option<TruckVerdict> = None;
        for q in cands.as_slice() {
            let v = match self.judge_pose(q, &parts, other_kind, stamp) {
                Ok(v) => v,
                Err(e) => return TruckVerdict::fault(format!("exact distance failed: {e}"), stamp),
            };
            let worse = |w: &TruckVerdict| {
                v.clearance < w.clearance
                    || (v.clearance == w.clearance && v.sat_value < w.sat_value)
            };
            if worst.as_ref().is_none_or(worse) {
                worst = Some(v);
            }
        }
        let mut v = match worst {
            Some(v) => v,
            None => return TruckVerdict::fault("no joint-angle solution".into(), stamp),
        };
        v.candidates = cands.as_slice().len();
        v
    }

    /// The truck pose to use at `now_us`, or why there is none.
    fn truck_pose_in(
        &self,
        truck_pose: Option<&TruckPoseSample>,
        now_us: i64,
    ) -> Result<Isometry3<f64>, String> {
        match (self.fixed_pose, truck_pose) {
            (Some(p), _) => Ok(p),
            (None, None) => Err("no TRUCK_POSE received".into()),
            (None, Some(tp)) => {
                if !self.pose_fresh.is_fresh(tp.stamp_us, now_us) {
                    return Err(format!(
                        "TRUCK_POSE stale: age {:.1} ms, limit {:.1} ms",
                        (now_us - tp.stamp_us) as f64 / 1e3,
                        self.pose_fresh.max_age_us as f64 / 1e3
                    ));
                }
                if let Some(p) = status_problem(
                    "truck pose",
                    tp.status,
                    self.cfg.accept_uncertain_truck_pose,
                    "UNCERTAIN",
                ) {
                    return Err(p);
                }
                let finite = tp.t_bt.translation.vector.iter().all(|v| v.is_finite())
                    && tp.t_bt.rotation.coords.iter().all(|v| v.is_finite());
                if !finite {
                    return Err("truck pose is not finite".into());
                }
                Ok(tp.t_bt)
            }
        }
    }

    fn judge_pose(
        &self,
        q: &JointAngles,
        parts: &[Obb],
        other_kind: BucketBox,
        stamp: i64,
    ) -> Result<TruckVerdict, GeometryError> {
        let (_, k) = self.device.frames(q);
        let bucket = self.bucket_box(self.cfg.bucket_box, &k);
        let other = self.bucket_box(other_kind, &k);
        let names = self.truck.parts();
        // SAT against every part; remember each part's value for pruning below.
        let mut sat = Vec::with_capacity(parts.len());
        let mut sat_best = (f64::INFINITY, 0usize);
        let mut other_best = f64::INFINITY;
        for (i, p) in parts.iter().enumerate() {
            let s = sat_obb_obb(&bucket, p).value;
            sat.push(s);
            if s < sat_best.0 {
                sat_best = (s, i);
            }
            other_best = other_best.min(sat_obb_obb(&other, p).value);
        }
        // Exact clearance, nearest SAT first; a part whose positive SAT value (a lower bound of
        // the hull's distance to it: the hull lies in the box) is at least the best clearance
        // so far cannot be nearer.
        let mut order: Vec<usize> = (0..parts.len()).collect();
        order.sort_by(|&a, &b| sat[a].total_cmp(&sat[b]));
        let mut best: Option<(usize, lhd_geometry::exact::ExactContact)> = None;
        for i in order {
            if let Some((_, b)) = &best
                && sat[i] > 0.0
                && sat[i] >= b.distance
            {
                continue;
            }
            let c = signed_distance_convex_obb(&self.hull, &k, &parts[i])?;
            if best.as_ref().is_none_or(|(_, b)| c.distance < b.distance) {
                best = Some((i, c));
            }
        }
        let (part_i, contact) = match best {
            Some(b) => b,
            None => return Err(GeometryError::Config("the truck model has no parts".into())),
        };
        let clearance = contact.distance - self.cfg.clearance_margin;
        let mut state = self.thresholds.classify(clearance);
        if sat_best.0 <= 0.0 && state == State::Clear {
            state = State::Warning;
        }
        Ok(TruckVerdict {
            state,
            clearance,
            sat_value: sat_best.0,
            sat_value_other_box: other_best,
            part: names[part_i].name,
            sat_part: names[sat_best.1].name,
            closest_bucket: contact.point1,
            closest_truck: contact.point2,
            tooth_tip: k * self.device.tooth_tip_local(),
            joint_angles: Some(*q),
            candidates: 1,
            fault_reason: String::new(),
            source_stamp_us: stamp,
        })
    }
}

#[cfg(test)]
pub(crate) mod tests;
