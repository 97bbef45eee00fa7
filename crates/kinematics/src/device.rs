//! The LHD working device: boom pivot on the front frame, boom (pivot to bucket hinge), bucket.
//!
//! Built on a two-link standard DH chain. Frame 0 sits at the boom pivot with its z axis along
//! B's -y (the joint axis, so a positive joint angle raises the boom) and its x axis along B's x;
//! link 1 is `(theta 0, d 0, a boom_length, alpha 0)` with joint `q1`, link 2 is
//! `(0, 0, 0, 0)` with joint `q2`. Frame 2 re-labelled with y along B's y is the bucket frame `K`.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use serde::Deserialize;
use std::f64::consts::{FRAC_PI_2, PI};

use crate::{DhLink, KinematicsError};

/// Mounting offsets of the inclinometers (radians). A sensor reads its true inclination plus
/// its offset; the model subtracts the offset before inverting.
#[derive(Debug, Clone, Copy, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorOffsets {
    /// Boom inclinometer offset.
    pub boom: f64,
    /// Bucket inclinometer offset.
    pub bucket: f64,
    /// Chassis pitch offset.
    pub chassis_pitch: f64,
    /// Chassis roll offset.
    pub chassis_roll: f64,
}

/// The working device's geometry, as read from `config/machine.toml` `[working_device]`.
/// Lengths in metres, angles in radians; points in B (pivot) or K (bucket).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorkingDeviceConfig {
    /// Boom pivot in the base frame B.
    pub boom_pivot: [f64; 3],
    /// Boom pivot to bucket hinge pin.
    pub boom_length: f64,
    /// Boom joint q1 range `[min, max]`.
    pub boom_limits: [f64; 2],
    /// Bucket joint q2 range `[min, max]` (negative dumps).
    pub bucket_limits: [f64; 2],
    /// Joint values this far outside their limits are still accepted (sensor noise).
    pub limit_tolerance: f64,
    /// Two solutions closer than this (both joints) count as one.
    pub ambiguity_tolerance: f64,
    /// Largest accepted |chassis pitch| and |chassis roll| (after offsets).
    pub max_chassis_tilt: f64,
    /// Bucket width along the pin (y in K from -width/2 to +width/2).
    pub bucket_width: f64,
    /// Convex profile of the bucket in K's x-z plane, `[x, z]` per vertex, in order.
    pub bucket_profile: Vec<[f64; 2]>,
    /// Tooth tip (middle of the cutting teeth) in K. Its x and z also give the two tooth-tip
    /// ends at y = +-width/2, which are key points.
    pub tooth_tip: [f64; 3],
    /// Boom arm box width (along y).
    pub boom_arm_width: f64,
    /// Boom arm box thickness (perpendicular to the boom line, in the machine plane).
    pub boom_arm_thickness: f64,
    /// y of each boom arm's centre line in B.
    pub boom_arm_y: Vec<f64>,
    /// Inclinometer mounting offsets.
    pub sensors: SensorOffsets,
}

/// What the inclinometers measure (radians, offsets included, as on the wire).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Inclinations {
    /// Boom sensor: its axis (along the boom line) above the horizontal.
    pub boom: f64,
    /// Bucket sensor: its axis (along K's x) above the horizontal.
    pub bucket: f64,
    /// Front-frame pitch, positive nose up.
    pub chassis_pitch: f64,
    /// Front-frame roll, positive left side up.
    pub chassis_roll: f64,
}

/// Joint angles (radians): `q1` boom, `q2` bucket relative to the boom line.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct JointAngles {
    /// q1: boom line above B's x axis.
    pub boom: f64,
    /// q2: bucket relative to the boom line.
    pub bucket: f64,
}

/// The joint-angle sets (1 to 4, normally 1) that explain one set of inclinations.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointCandidates {
    angles: [JointAngles; 4],
    len: usize,
}

impl JointCandidates {
    /// The candidates, at least one.
    pub fn as_slice(&self) -> &[JointAngles] {
        &self.angles[..self.len]
    }
    /// True when exactly one candidate exists.
    pub fn is_unique(&self) -> bool {
        self.len == 1
    }
}

/// The working device's pose in B for one set of joint angles.
#[derive(Debug, Clone, PartialEq)]
pub struct DevicePose {
    /// Boom frame in B: origin at the pivot, x along the boom line towards the hinge, y along
    /// B's y.
    pub boom: Isometry3<f64>,
    /// Bucket frame K in B.
    pub bucket: Isometry3<f64>,
    /// Tooth tip in B.
    pub tooth_tip: Point3<f64>,
    /// The bucket's key points in B (same order as [`WorkingDevice::key_points_local`]).
    pub key_points: Vec<Point3<f64>>,
}

/// The working device, validated and ready to compute poses.
#[derive(Debug, Clone)]
pub struct WorkingDevice {
    cfg: WorkingDeviceConfig,
    base: Isometry3<f64>,
    links: [DhLink; 2],
    relabel: UnitQuaternion<f64>,
    key_points: Vec<Point3<f64>>,
    tooth_tip: Point3<f64>,
    box_centre: Point3<f64>,
    box_half: Vector3<f64>,
}

fn cfg_err(msg: impl Into<String>) -> KinematicsError {
    KinematicsError::Config(msg.into())
}

fn check_finite(what: &'static str, v: f64) -> Result<(), KinematicsError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(KinematicsError::NotFinite { what, value: v })
    }
}

/// Wraps an angle into (-pi, pi].
fn wrap(a: f64) -> f64 {
    let mut a = a % (2.0 * PI);
    if a > PI {
        a -= 2.0 * PI;
    } else if a <= -PI {
        a += 2.0 * PI;
    }
    a
}

impl WorkingDevice {
    /// Validates the configuration and builds the device.
    pub fn new(cfg: WorkingDeviceConfig) -> Result<Self, KinematicsError> {
        for v in cfg.boom_pivot {
            check_finite("boom pivot", v)?;
        }
        for v in cfg.tooth_tip {
            check_finite("tooth tip", v)?;
        }
        let positive = [
            ("boom_length", cfg.boom_length),
            ("bucket_width", cfg.bucket_width),
            ("boom_arm_width", cfg.boom_arm_width),
            ("boom_arm_thickness", cfg.boom_arm_thickness),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(cfg_err(format!("{name} must be > 0, got {v}")));
            }
        }
        let non_negative = [
            ("limit_tolerance", cfg.limit_tolerance),
            ("ambiguity_tolerance", cfg.ambiguity_tolerance),
        ];
        for (name, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err(cfg_err(format!("{name} must be >= 0, got {v}")));
            }
        }
        if !(cfg.max_chassis_tilt.is_finite()
            && cfg.max_chassis_tilt > 0.0
            && cfg.max_chassis_tilt < 1.4)
        {
            return Err(cfg_err(format!(
                "max_chassis_tilt must be in (0, 1.4) rad, got {}",
                cfg.max_chassis_tilt
            )));
        }
        for (name, [lo, hi]) in [
            ("boom_limits", cfg.boom_limits),
            ("bucket_limits", cfg.bucket_limits),
        ] {
            if !(lo.is_finite() && hi.is_finite() && lo < hi && lo > -PI && hi < PI) {
                return Err(cfg_err(format!(
                    "{name} must be [min, max] with -pi < min < max < pi, got [{lo}, {hi}]"
                )));
            }
        }
        for v in &cfg.boom_arm_y {
            check_finite("boom arm y", *v)?;
        }
        let s = cfg.sensors;
        for v in [s.boom, s.bucket, s.chassis_pitch, s.chassis_roll] {
            check_finite("sensor offset", v)?;
        }
        check_convex(&cfg.bucket_profile)?;

        let hw = cfg.bucket_width / 2.0;
        let mut key_points = Vec::with_capacity(2 * cfg.bucket_profile.len() + 2);
        for [x, z] in &cfg.bucket_profile {
            key_points.push(Point3::new(*x, -hw, *z));
            key_points.push(Point3::new(*x, hw, *z));
        }
        let [tx, ty, tz] = cfg.tooth_tip;
        key_points.push(Point3::new(tx, -hw, tz));
        key_points.push(Point3::new(tx, hw, tz));
        let mut lo = Vector3::repeat(f64::INFINITY);
        let mut hi = Vector3::repeat(f64::NEG_INFINITY);
        for p in &key_points {
            lo = lo.inf(&p.coords);
            hi = hi.sup(&p.coords);
        }
        let [px, py, pz] = cfg.boom_pivot;
        let base = Isometry3::from_parts(
            Translation3::new(px, py, pz),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), FRAC_PI_2),
        );
        let links = [
            DhLink {
                theta: 0.0,
                d: 0.0,
                a: cfg.boom_length,
                alpha: 0.0,
            },
            DhLink {
                theta: 0.0,
                d: 0.0,
                a: 0.0,
                alpha: 0.0,
            },
        ];
        Ok(WorkingDevice {
            base,
            links,
            relabel: UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -FRAC_PI_2),
            tooth_tip: Point3::new(tx, ty, tz),
            box_centre: Point3::from((lo + hi) / 2.0),
            box_half: (hi - lo) / 2.0,
            key_points,
            cfg,
        })
    }

    /// The configuration this device was built from.
    pub fn config(&self) -> &WorkingDeviceConfig {
        &self.cfg
    }

    /// The DH chain of the device (frame 0 at the pivot, in B).
    pub fn dh_chain(&self) -> crate::DhChain {
        crate::DhChain {
            base: self.base,
            links: self.links.to_vec(),
        }
    }

    /// The bucket's key points in K: each profile vertex at y = -width/2 and +width/2, then the
    /// two tooth-tip ends.
    pub fn key_points_local(&self) -> &[Point3<f64>] {
        &self.key_points
    }

    /// The tooth tip in K.
    pub fn tooth_tip_local(&self) -> Point3<f64> {
        self.tooth_tip
    }

    /// The exact (tightest axis-aligned in K) box of the bucket's key points: its centre pose
    /// in K and its half extents.
    pub fn bucket_box_local(&self) -> (Isometry3<f64>, Vector3<f64>) {
        (
            Isometry3::from_parts(
                Translation3::from(self.box_centre.coords),
                UnitQuaternion::identity(),
            ),
            self.box_half,
        )
    }

    /// The inclinometer model (ARCHITECTURE.md): what the sensors read for joint angles `q` and
    /// a chassis at `pitch`, `roll` (true values; offsets are added to the readings).
    pub fn inclinations(&self, q: &JointAngles, pitch: f64, roll: f64) -> Inclinations {
        let s = self.cfg.sensors;
        let a_ = pitch.sin();
        let c_ = pitch.cos() * roll.cos();
        let read = |a: f64| (a_ * a.cos() + c_ * a.sin()).clamp(-1.0, 1.0).asin();
        Inclinations {
            boom: read(q.boom) + s.boom,
            bucket: read(q.boom + q.bucket) + s.bucket,
            chassis_pitch: pitch + s.chassis_pitch,
            chassis_roll: roll + s.chassis_roll,
        }
    }

    /// Every joint-angle set within the limits (plus `limit_tolerance`) that explains `m`.
    ///
    /// A sensor that reads the angle of its axis above the horizontal cannot tell an axis at
    /// angle `a` from one mirrored about the vertical, so a bucket curled back at a raised boom
    /// has two solutions; both are returned (closer than `ambiguity_tolerance` count as one).
    pub fn joint_angle_candidates(
        &self,
        m: &Inclinations,
    ) -> Result<JointCandidates, KinematicsError> {
        check_finite("boom inclination", m.boom)?;
        check_finite("bucket inclination", m.bucket)?;
        check_finite("chassis pitch", m.chassis_pitch)?;
        check_finite("chassis roll", m.chassis_roll)?;
        let off = self.cfg.sensors;
        let pitch = m.chassis_pitch - off.chassis_pitch;
        let roll = m.chassis_roll - off.chassis_roll;
        let max = self.cfg.max_chassis_tilt;
        if pitch.abs() > max {
            return Err(KinematicsError::TiltOutOfRange {
                what: "pitch",
                value: pitch,
                max,
            });
        }
        if roll.abs() > max {
            return Err(KinematicsError::TiltOutOfRange {
                what: "roll",
                value: roll,
                max,
            });
        }
        // sin(incl) = A cos a + C sin a = R sin(a + phi).
        let a_ = pitch.sin();
        let c_ = pitch.cos() * roll.cos();
        let r = a_.hypot(c_);
        let phi = a_.atan2(c_);
        let tol = self.cfg.limit_tolerance;
        let axis = |reading: f64| -> [Option<f64>; 2] {
            let v = reading;
            if v.abs() > FRAC_PI_2 + 1e-9 {
                return [None, None];
            }
            let u = v.sin() / r;
            if u.abs() > 1.0 + 1e-12 {
                return [None, None];
            }
            let b = u.clamp(-1.0, 1.0).asin();
            [Some(wrap(b - phi)), Some(wrap(PI - b - phi))]
        };
        let within = |v: f64, [lo, hi]: [f64; 2]| v >= lo - tol && v <= hi + tol;

        let boom_sol = axis(m.boom - off.boom);
        let mut q1s: [f64; 2] = [0.0; 2];
        let mut n1 = 0;
        for q1 in boom_sol.into_iter().flatten() {
            if within(q1, self.cfg.boom_limits)
                && (n1 == 0 || (q1 - q1s[0]).abs() > self.cfg.ambiguity_tolerance)
            {
                q1s[n1] = q1;
                n1 += 1;
            }
        }
        if n1 == 0 {
            return Err(KinematicsError::JointOutOfRange {
                joint: "boom",
                inclination: m.boom,
                min: self.cfg.boom_limits[0],
                max: self.cfg.boom_limits[1],
                candidates: boom_sol.into_iter().flatten().collect(),
            });
        }
        let bucket_sol = axis(m.bucket - off.bucket);
        let mut out = JointCandidates {
            angles: [JointAngles::default(); 4],
            len: 0,
        };
        let mut rejected = Vec::new();
        for &q1 in &q1s[..n1] {
            for a in bucket_sol.into_iter().flatten() {
                let q2 = wrap(a - q1);
                if !within(q2, self.cfg.bucket_limits) {
                    rejected.push(q2);
                    continue;
                }
                let cand = JointAngles {
                    boom: q1,
                    bucket: q2,
                };
                // Two solutions this close are the two sides of the fold (the axis near the
                // vertical): keep their midpoint, which is within half the tolerance of both.
                let tol = self.cfg.ambiguity_tolerance;
                let dup = out.angles[..out.len].iter_mut().find(|c| {
                    (c.boom - cand.boom).abs() <= tol && (c.bucket - cand.bucket).abs() <= tol
                });
                match dup {
                    Some(c) => {
                        c.boom = (c.boom + cand.boom) / 2.0;
                        c.bucket = (c.bucket + cand.bucket) / 2.0;
                    }
                    None => {
                        out.angles[out.len] = cand;
                        out.len += 1;
                    }
                }
            }
        }
        if out.len == 0 {
            return Err(KinematicsError::JointOutOfRange {
                joint: "bucket",
                inclination: m.bucket,
                min: self.cfg.bucket_limits[0],
                max: self.cfg.bucket_limits[1],
                candidates: rejected,
            });
        }
        Ok(out)
    }

    /// The joint angles for measured inclinations. Non-finite values, a chassis tilted beyond
    /// `max_chassis_tilt`, readings no joint angle within the limits explains, and ambiguous
    /// readings (see [`Self::joint_angle_candidates`]) are errors.
    pub fn joint_angles(&self, m: &Inclinations) -> Result<JointAngles, KinematicsError> {
        let c = self.joint_angle_candidates(m)?;
        match c.as_slice() {
            [one] => Ok(*one),
            [a, b, ..] => Err(KinematicsError::Ambiguous {
                first: a.bucket,
                second: b.bucket,
            }),
            [] => unreachable!("joint_angle_candidates returns at least one"),
        }
    }

    /// The boom frame and the bucket frame K in B (no key points).
    #[inline]
    pub fn frames(&self, q: &JointAngles) -> (Isometry3<f64>, Isometry3<f64>) {
        let f1 = self.base * self.links[0].transform(q.boom);
        let f2 = f1 * self.links[1].transform(q.bucket);
        let boom = Isometry3::from_parts(self.base.translation, f1.rotation * self.relabel);
        let mut bucket = f2;
        bucket.rotation = f2.rotation * self.relabel;
        (boom, bucket)
    }

    /// The device's pose for joint angles `q`: boom and bucket frames, tooth tip, key points.
    pub fn pose(&self, q: &JointAngles) -> DevicePose {
        let (boom, bucket) = self.frames(q);
        DevicePose {
            boom,
            bucket,
            tooth_tip: bucket * self.tooth_tip,
            key_points: self.key_points.iter().map(|p| bucket * p).collect(),
        }
    }

    /// The boom arms as boxes in B (centre pose, half extents), one per `boom_arm_y`.
    pub fn boom_boxes(&self, pose: &DevicePose) -> Vec<(Isometry3<f64>, Vector3<f64>)> {
        let l = self.cfg.boom_length;
        let half = Vector3::new(
            l / 2.0,
            self.cfg.boom_arm_width / 2.0,
            self.cfg.boom_arm_thickness / 2.0,
        );
        self.cfg
            .boom_arm_y
            .iter()
            .map(|&y| {
                let y_in_boom = y - self.cfg.boom_pivot[1];
                (
                    pose.boom * Isometry3::translation(l / 2.0, y_in_boom, 0.0),
                    half,
                )
            })
            .collect()
    }
}

fn check_convex(profile: &[[f64; 2]]) -> Result<(), KinematicsError> {
    if profile.len() < 3 {
        return Err(cfg_err("bucket_profile needs at least 3 vertices"));
    }
    for [x, z] in profile {
        check_finite("bucket profile vertex", *x)?;
        check_finite("bucket profile vertex", *z)?;
    }
    let n = profile.len();
    let mut sign = 0.0f64;
    for i in 0..n {
        let [x0, z0] = profile[i];
        let [x1, z1] = profile[(i + 1) % n];
        let [x2, z2] = profile[(i + 2) % n];
        let cross = (x1 - x0) * (z2 - z1) - (z1 - z0) * (x2 - x1);
        if cross.abs() < 1e-12 {
            return Err(cfg_err(format!(
                "bucket_profile has collinear or repeated vertices at {}",
                (i + 1) % n
            )));
        }
        if sign == 0.0 {
            sign = cross.signum();
        } else if cross.signum() != sign {
            return Err(cfg_err(format!(
                "bucket_profile is not convex at vertex {}",
                (i + 1) % n
            )));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests;
