//! LCM messages to the sessions' plain inputs, and verdicts to `collision_status_t`.

use std::time::Duration;

use lhd_detection::session::TunnelVerdict;
use lhd_detection::truck::{TruckVerdict, unit_quaternion};
use lhd_detection::tunnel::Basis;
use lhd_detection::{
    AngleSample, Cloud, PoseFrame, PoseSample, SensorStatus, Thresholds, TruckPoseSample,
};
use lhd_kinematics::Inclinations;
use lhd_msgs::{CollisionStatus, Inclination, LhdPose, PointCloud, TruckPose};
use nalgebra::{Isometry3, Point3, Translation3};

fn inclinometer_status(v: i8) -> SensorStatus {
    match v {
        Inclination::STATUS_OK => SensorStatus::Ok,
        Inclination::STATUS_DEGRADED => SensorStatus::Degraded,
        Inclination::STATUS_FAILED => SensorStatus::Failed,
        Inclination::STATUS_NO_DATA => SensorStatus::NoData,
        other => SensorStatus::Unknown(other),
    }
}

fn pose_status(v: i8) -> SensorStatus {
    // truck_pose_t and lhd_pose_t share their STATUS_* values.
    match v {
        TruckPose::STATUS_OK => SensorStatus::Ok,
        TruckPose::STATUS_UNCERTAIN => SensorStatus::Degraded,
        TruckPose::STATUS_LOST => SensorStatus::Failed,
        other => SensorStatus::Unknown(other),
    }
}

/// The session's input for one `inclination_t`.
pub fn angle_sample(m: &Inclination) -> AngleSample {
    AngleSample {
        utime: m.utime,
        inclinations: Inclinations {
            boom: m.boom_inclination,
            bucket: m.bucket_inclination,
            chassis_pitch: m.chassis_pitch,
            chassis_roll: m.chassis_roll,
        },
        boom_status: inclinometer_status(m.boom_status),
        bucket_status: inclinometer_status(m.bucket_status),
        chassis_status: inclinometer_status(m.chassis_status),
    }
}

/// A pose from a position and a `[w, x, y, z]` quaternion; an orientation that is not a unit
/// quaternion gives a NaN pose, which the sessions reject as invalid (and count).
fn pose(position: [f64; 3], orientation: [f64; 4]) -> Isometry3<f64> {
    match unit_quaternion(orientation) {
        Some(r) => Isometry3::from_parts(Translation3::from(position), r),
        None => Isometry3::translation(f64::NAN, f64::NAN, f64::NAN),
    }
}

/// The session's input for one `truck_pose_t` (an unknown `frame` value gives a NaN pose: rejected
/// as invalid).
pub fn truck_pose_sample(m: &TruckPose) -> TruckPoseSample {
    let (frame, valid) = match m.frame {
        TruckPose::FRAME_WORLD => (PoseFrame::World, true),
        TruckPose::FRAME_BASE => (PoseFrame::Base, true),
        _ => (PoseFrame::Base, false),
    };
    let mut p = pose(m.position, m.orientation);
    if !valid {
        p = Isometry3::translation(f64::NAN, f64::NAN, f64::NAN);
    }
    TruckPoseSample {
        sample: PoseSample {
            utime: m.utime,
            pose: p,
            status: pose_status(m.status),
        },
        frame,
    }
}

/// The session's input for one `lhd_pose_t`.
pub fn lhd_pose_sample(m: &LhdPose) -> PoseSample {
    PoseSample {
        utime: m.utime,
        pose: pose(m.position, m.orientation),
        status: pose_status(m.status),
    }
}

/// The session's input for one `point_cloud_t` (its arrays move, nothing is copied).
pub fn cloud(m: PointCloud) -> Cloud {
    Cloud {
        sensor: m.frame,
        utime: m.utime,
        seq: m.seq,
        x: m.x,
        y: m.y,
        z: m.z,
    }
}

fn arr(p: &Point3<f64>) -> [f64; 3] {
    [p.x, p.y, p.z]
}

fn micros(d: Duration) -> i32 {
    d.as_micros().min(i32::MAX as u128) as i32
}

/// The `collision_status_t` of a tunnel verdict: `seq` is the detector's status counter, the
/// publication time `utime` is when the verdict was ready (judged + processing).
pub fn tunnel_status(v: &TunnelVerdict, thresholds: Thresholds, seq: i64) -> CollisionStatus {
    let r = &v.result;
    let nan3 = [f64::NAN; 3];
    let (cb, co) = match r.closest {
        Some((b, o)) => (b.map(|x| x as f64), o.map(|x| x as f64)),
        None => (nan3, nan3),
    };
    let took = Duration::from_micros(r.times.total_us);
    CollisionStatus {
        utime: v.judged.saturating_add(r.times.total_us as i64),
        source_utime: v.source_utime,
        seq,
        detector: "tunnel".into(),
        state: r.state.as_i8(),
        clearance: r.clearance,
        threshold: thresholds.collision,
        warning_distance: thresholds.warning,
        sat_value: f64::NAN,
        closest_bucket: cb,
        closest_other: co,
        frame: v.sensor.clone(),
        // "tunnel_hidden": the closest rock is inferred behind the bucket (not measured).
        part: match (r.closest.is_some(), r.decided_by) {
            (false, _) => String::new(),
            (true, Basis::Hidden) => "tunnel_hidden".into(),
            (true, _) => "tunnel".into(),
        },
        tooth_tip: v.tooth_tip().map_or(nan3, |p| arr(&p)),
        fault_reason: r.fault.as_ref().map(|f| f.to_string()).unwrap_or_default(),
        processing_us: micros(took),
    }
}

/// The `collision_status_t` of a truck verdict judged at `judged` in `took`.
pub fn truck_status(
    v: &TruckVerdict,
    thresholds: Thresholds,
    seq: i64,
    judged: i64,
    took: Duration,
) -> CollisionStatus {
    CollisionStatus {
        utime: judged.saturating_add(took.as_micros().min(i64::MAX as u128) as i64),
        source_utime: v.source_stamp_us,
        seq,
        detector: "truck".into(),
        state: v.state.as_i8(),
        clearance: v.clearance,
        threshold: thresholds.collision,
        warning_distance: thresholds.warning,
        sat_value: v.sat_value,
        closest_bucket: arr(&v.closest_bucket),
        closest_other: arr(&v.closest_truck),
        frame: "base".into(),
        part: v.part.into(),
        tooth_tip: arr(&v.tooth_tip),
        fault_reason: v.fault.as_ref().map(|f| f.to_string()).unwrap_or_default(),
        processing_us: micros(took),
    }
}

/// The labelled downsampled cloud of a tunnel verdict (`point_cloud_t` with label and role).
pub fn labelled_cloud(v: &TunnelVerdict) -> PointCloud {
    let r = &v.result;
    let n = r.voxels.len();
    let labels = r.labels.len() == n;
    let roles = r.roles.len() == n;
    PointCloud {
        utime: v.source_utime,
        seq: v.seq,
        frame: v.sensor.clone(),
        num_points: n as i32,
        x: r.voxels.iter().map(|p| p[0]).collect(),
        y: r.voxels.iter().map(|p| p[1]).collect(),
        z: r.voxels.iter().map(|p| p[2]).collect(),
        num_intensity: 0,
        intensity: Vec::new(),
        num_labels: if labels { n as i32 } else { 0 },
        label: if labels {
            r.labels
                .iter()
                .map(|&l| l.clamp(-1, i16::MAX as i32) as i16)
                .collect()
        } else {
            Vec::new()
        },
        num_roles: if roles { n as i32 } else { 0 },
        role: if roles {
            r.roles.iter().map(|x| x.as_i8()).collect()
        } else {
            Vec::new()
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn poses_that_are_no_rotation_or_name_no_frame_are_invalid() {
        let m = TruckPose {
            utime: 5,
            seq: 1,
            frame: TruckPose::FRAME_WORLD,
            position: [1.0, 2.0, 3.0],
            orientation: [1.0, 0.0, 0.0, 0.0],
            status: TruckPose::STATUS_UNCERTAIN,
        };
        let s = truck_pose_sample(&m);
        assert!(s.sample.is_finite());
        assert_eq!(
            (s.frame, s.sample.status),
            (PoseFrame::World, SensorStatus::Degraded)
        );
        let bad_q = TruckPose {
            orientation: [2.0, 0.0, 0.0, 0.0],
            ..m.clone()
        };
        assert!(!truck_pose_sample(&bad_q).sample.is_finite());
        let bad_frame = TruckPose { frame: 7, ..m };
        assert!(!truck_pose_sample(&bad_frame).sample.is_finite());
    }

    #[test]
    fn inclinometer_statuses_map_one_to_one() {
        for (v, s) in [
            (Inclination::STATUS_OK, SensorStatus::Ok),
            (Inclination::STATUS_DEGRADED, SensorStatus::Degraded),
            (Inclination::STATUS_FAILED, SensorStatus::Failed),
            (Inclination::STATUS_NO_DATA, SensorStatus::NoData),
            (42, SensorStatus::Unknown(42)),
        ] {
            let m = Inclination {
                boom_status: v,
                ..Inclination::default()
            };
            assert_eq!(angle_sample(&m).boom_status, s);
        }
    }
}
