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
//! **FAULT** here: an inclination no joint angle within the limits explains, a tilt beyond the
//! limit, non-finite values, a failed distance query. Missing, stale and badly stamped inputs and
//! sensor statuses are the [`crate::session::TruckSession`]'s.

use lhd_geometry::exact::{ConvexShape, signed_distance_convex_obb};
use lhd_geometry::truck::{TruckConfig, TruckModel};
use lhd_geometry::{GeometryError, Obb, sat_obb_obb};
use lhd_kinematics::{
    Inclinations, JointAngles, KinematicsError, WorkingDevice, WorkingDeviceConfig,
};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion};
use serde::Deserialize;

use crate::fault::FaultReason;
use crate::state::{State, Thresholds, ThresholdsError};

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

/// The detector's tunables (`[truck]` of `config/truck-detector.toml`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TruckDetectorConfig {
    /// COLLISION below `collision` (the paper's 0.15 m), WARNING below `warning`.
    pub thresholds: Thresholds,
    /// Subtracted from the exact clearance before the thresholds, metres: the error of the
    /// kinematic chain (inclinometer noise and quantum, what remains of their lag, calibration).
    pub clearance_margin: f64,
    /// Which bucket box the SAT uses.
    pub bucket_box: BucketBox,
    /// Truck pose source.
    pub truck_pose: TruckPoseSource,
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
    /// Why the state is FAULT; `None` otherwise.
    pub fault: Option<FaultReason>,
    /// Stamp of the angle sample judged (0 when there was none).
    pub source_stamp_us: i64,
}

fn nan_point() -> Point3<f64> {
    Point3::new(f64::NAN, f64::NAN, f64::NAN)
}

impl TruckVerdict {
    /// A FAULT verdict with its reason.
    pub fn fault(reason: FaultReason, source_stamp_us: i64) -> TruckVerdict {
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
            fault: Some(reason),
            source_stamp_us,
        }
    }
}

/// The bucket-vs-truck detector: the geometry of one judgement. What arrives when, and whether
/// it is fresh, is the [`crate::session::TruckSession`]'s business.
#[derive(Debug, Clone)]
pub struct TruckDetector {
    cfg: TruckDetectorConfig,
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

impl TruckDetector {
    /// Validates everything and builds the detector.
    pub fn new(
        cfg: TruckDetectorConfig,
        device: WorkingDeviceConfig,
        truck: &TruckConfig,
    ) -> Result<TruckDetector, TruckDetectorError> {
        cfg.thresholds.validate()?;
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
        self.cfg.thresholds
    }

    /// The working device.
    pub fn device(&self) -> &WorkingDevice {
        &self.device
    }

    /// The truck model.
    pub fn truck(&self) -> &TruckModel {
        &self.truck
    }

    /// The truck's pose in B when the configuration fixes it.
    pub fn fixed_truck_pose(&self) -> Option<Isometry3<f64>> {
        self.fixed_pose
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

    /// A FAULT verdict for a sample whose truck is unknown (`reason`): the bucket's pose is, so
    /// the tooth tip is reported when the inclinations have one joint-angle solution.
    pub fn fault_with_bucket(
        &self,
        reason: FaultReason,
        inclinations: &Inclinations,
        stamp: i64,
    ) -> TruckVerdict {
        let mut v = TruckVerdict::fault(reason, stamp);
        if let Ok(cands) = self.device.joint_angle_candidates(inclinations) {
            if let [q] = cands.as_slice() {
                let (_, k) = self.device.frames(q);
                v.tooth_tip = k * self.device.tooth_tip_local();
                v.joint_angles = Some(*q);
            }
            v.candidates = cands.as_slice().len();
        }
        v
    }

    /// Judges the bucket given by `inclinations` (lag-compensated readings) against the truck at
    /// `t_bt` (the truck frame in B at the same instant); `stamp` is the sample's time. Every
    /// joint-angle solution the inclinations allow is checked and the worst is reported.
    pub fn judge(
        &self,
        inclinations: &Inclinations,
        t_bt: &Isometry3<f64>,
        stamp: i64,
    ) -> TruckVerdict {
        let cands = match self.device.joint_angle_candidates(inclinations) {
            Ok(c) => c,
            Err(e) => return TruckVerdict::fault(FaultReason::Kinematics(e), stamp),
        };
        let mut parts = Vec::with_capacity(self.truck.parts().len());
        self.truck.boxes_in(t_bt, &mut parts);

        let other_kind = match self.cfg.bucket_box {
            BucketBox::Exact => BucketBox::Pca,
            BucketBox::Pca => BucketBox::Exact,
        };
        let mut worst: Option<TruckVerdict> = None;
        for q in cands.as_slice() {
            let v = match self.judge_pose(q, &parts, other_kind, stamp) {
                Ok(v) => v,
                Err(e) => return TruckVerdict::fault(FaultReason::Geometry(e), stamp),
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
            None => return TruckVerdict::fault(FaultReason::NoJointSolution, stamp),
        };
        v.candidates = cands.as_slice().len();
        v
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
        let mut state = self.cfg.thresholds.classify(clearance);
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
            fault: None,
            source_stamp_us: stamp,
        })
    }
}

#[cfg(test)]
pub(crate) mod tests;
