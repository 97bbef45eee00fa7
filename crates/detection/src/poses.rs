//! The LHD's own pose in the world (`T_WB`, `lhd_pose_t`), held to place a truck pose at the
//! instant of an inclinometer sample: the truck detector judges at 50 Hz while the truck's pose
//! arrives at 10 Hz, and the LHD base frame moves in between.

use std::collections::VecDeque;

use nalgebra::{Isometry3, Translation3};

use crate::admission::{Rejection, StreamCounters, StreamGate};
use crate::fault::FaultReason;
use crate::inputs::PoseSample;
use crate::state::Freshness;

/// The latest poses of the LHD base frame in the world, in time order.
#[derive(Debug, Clone)]
pub struct LhdPoseTrack {
    gate: StreamGate,
    poses: VecDeque<PoseSample>,
    capacity: usize,
}

impl LhdPoseTrack {
    /// A track keeping `capacity` poses (at least 2), admitting stamps at most `tolerance_us`
    /// in the future and `max_age_us` in the past of the receiving clock.
    pub fn new(capacity: usize, tolerance_us: i64, max_age_us: i64) -> Self {
        LhdPoseTrack {
            gate: StreamGate::new(tolerance_us, max_age_us),
            poses: VecDeque::with_capacity(capacity.max(2)),
            capacity: capacity.max(2),
        }
    }

    /// Admits `p` received at `now`; see [`StreamGate::admit`].
    pub fn push(&mut self, p: PoseSample, now: i64) -> Result<(), Rejection> {
        self.gate.admit(p.utime, now, p.is_finite())?;
        self.poses.push_back(p);
        while self.poses.len() > self.capacity {
            self.poses.pop_front();
        }
        Ok(())
    }

    /// Counts a message that could not be decoded.
    pub fn count_undecodable(&mut self) {
        self.gate.count_undecodable();
    }

    /// What was admitted and rejected.
    pub fn counters(&self) -> &StreamCounters {
        self.gate.counters()
    }

    /// True when no pose has been admitted.
    pub fn is_empty(&self) -> bool {
        self.poses.is_empty()
    }

    /// `T_WB` at time `t`: interpolated between the poses around `t` (translation linearly,
    /// rotation by slerp); past the newest pose, carried forward at the velocity of the last two
    /// (for at most `fresh.max_age_us`); before the oldest, the oldest. Every pose used must be
    /// within `fresh.max_age_us` of `t` and have a usable status (`accept_uncertain` admits
    /// UNCERTAIN).
    pub fn at(
        &self,
        t: i64,
        fresh: &Freshness,
        accept_uncertain: bool,
    ) -> Result<Isometry3<f64>, FaultReason> {
        let (first, last) = match (self.poses.front(), self.poses.back()) {
            (Some(a), Some(b)) => (a, b),
            _ => return Err(FaultReason::NoLhdPose),
        };
        let limit_ms = fresh.max_age_us / 1000;
        let check = |p: &PoseSample| {
            if !fresh.is_fresh(p.utime, t) {
                return Err(FaultReason::StaleLhdPose {
                    age_ms: t.saturating_sub(p.utime).saturating_abs() / 1000,
                    limit_ms,
                });
            }
            if !p.status.usable(accept_uncertain) {
                return Err(FaultReason::LhdPoseStatus(p.status));
            }
            Ok(())
        };
        if t >= last.utime {
            check(last)?;
            let n = self.poses.len();
            if t == last.utime || n < 2 {
                return Ok(last.pose);
            }
            let prev = &self.poses[n - 2];
            if check(prev).is_err() || last.utime == prev.utime {
                return Ok(last.pose);
            }
            let w = (t - prev.utime) as f64 / (last.utime - prev.utime) as f64;
            return Ok(blend(&prev.pose, &last.pose, w));
        }
        if t <= first.utime {
            check(first)?;
            return Ok(first.pose);
        }
        let i = self.poses.partition_point(|x| x.utime <= t);
        let (a, b) = (&self.poses[i - 1], &self.poses[i]);
        check(a)?;
        check(b)?;
        let w = (t - a.utime) as f64 / (b.utime - a.utime) as f64;
        Ok(blend(&a.pose, &b.pose, w))
    }
}

/// The pose a fraction `w` of the way from `a` to `b` (`w` > 1 carries the motion on).
fn blend(a: &Isometry3<f64>, b: &Isometry3<f64>, w: f64) -> Isometry3<f64> {
    let t = a.translation.vector + (b.translation.vector - a.translation.vector) * w;
    let rel = a.rotation.inverse() * b.rotation;
    let r = a.rotation * rel.powf(w);
    Isometry3::from_parts(Translation3::from(t), r)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::inputs::SensorStatus;
    use nalgebra::{UnitQuaternion, Vector3};

    fn pose(utime: i64, x: f64, yaw: f64) -> PoseSample {
        PoseSample {
            utime,
            pose: Isometry3::from_parts(
                Translation3::new(x, 0.0, 0.0),
                UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
            ),
            status: SensorStatus::Ok,
        }
    }

    #[test]
    fn poses_are_interpolated_and_carried_forward() {
        let fresh = Freshness { max_age_us: 60_000 };
        let mut t = LhdPoseTrack::new(16, 20_000, 60_000);
        assert_eq!(t.at(0, &fresh, false), Err(FaultReason::NoLhdPose));
        t.push(pose(1_000_000, 1.0, 0.0), 1_000_000).unwrap();
        t.push(pose(1_020_000, 1.04, 0.02), 1_020_000).unwrap();
        let mid = t.at(1_010_000, &fresh, false).unwrap();
        assert!((mid.translation.vector - Vector3::new(1.02, 0.0, 0.0)).norm() < 1e-12);
        assert!((mid.rotation.euler_angles().2 - 0.01).abs() < 1e-12);
        // 10 ms past the newest: at the same speed.
        let ahead = t.at(1_030_000, &fresh, false).unwrap();
        assert!((ahead.translation.vector.x - 1.06).abs() < 1e-12);
        assert!((ahead.rotation.euler_angles().2 - 0.03).abs() < 1e-12);
        assert!(matches!(
            t.at(1_100_000, &fresh, false),
            Err(FaultReason::StaleLhdPose { age_ms: 80, .. })
        ));
        let mut lost = pose(1_040_000, 1.08, 0.04);
        lost.status = SensorStatus::Failed;
        t.push(lost, 1_040_000).unwrap();
        assert_eq!(
            t.at(1_040_000, &fresh, false),
            Err(FaultReason::LhdPoseStatus(SensorStatus::Failed))
        );
        // Not finite: rejected.
        let mut nan = pose(1_060_000, f64::NAN, 0.0);
        nan.status = SensorStatus::Ok;
        assert_eq!(t.push(nan, 1_060_000), Err(Rejection::Invalid));
    }
}
