//! Messages to the detector's plain structs and back.

use std::time::Duration;

use lhd_detection::truck::{
    AngleSample, SensorStatus, TruckDetector, TruckPoseSample, TruckVerdict, unit_quaternion,
};
use lhd_kinematics::Inclinations;
use lhd_msgs::{CollisionStatus, Inclination, TruckPose};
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

/// The detector's input for one `inclination_t`.
pub fn angle_sample(m: &Inclination) -> AngleSample {
    AngleSample {
        inclinations: Inclinations {
            boom: m.boom_inclination,
            bucket: m.bucket_inclination,
            chassis_pitch: m.chassis_pitch,
            chassis_roll: m.chassis_roll,
        },
        boom_status: inclinometer_status(m.boom_status),
        bucket_status: inclinometer_status(m.bucket_status),
        chassis_status: inclinometer_status(m.chassis_status),
        stamp_us: m.utime,
    }
}

/// The detector's input for one `truck_pose_t`, or why it is unusable.
pub fn truck_pose_sample(m: &TruckPose) -> Result<TruckPoseSample, String> {
    let rot = unit_quaternion(m.orientation).ok_or_else(|| {
        format!(
            "truck pose orientation is not a unit quaternion: {:?}",
            m.orientation
        )
    })?;
    if !m.position.iter().all(|v| v.is_finite()) {
        return Err(format!(
            "truck pose position is not finite: {:?}",
            m.position
        ));
    }
    let status = match m.status {
        TruckPose::STATUS_OK => SensorStatus::Ok,
        TruckPose::STATUS_UNCERTAIN => SensorStatus::Degraded,
        TruckPose::STATUS_LOST => SensorStatus::Failed,
        other => SensorStatus::Unknown(other),
    };
    Ok(TruckPoseSample {
        t_bt: Isometry3::from_parts(Translation3::from(m.position), rot),
        status,
        stamp_us: m.utime,
    })
}

fn arr(p: &Point3<f64>) -> [f64; 3] {
    [p.x, p.y, p.z]
}

/// The `collision_status_t` of a verdict.
pub fn status_message(
    det: &TruckDetector,
    v: &TruckVerdict,
    seq: i64,
    now_us: i64,
    took: Duration,
) -> CollisionStatus {
    let t = det.thresholds();
    CollisionStatus {
        utime: now_us,
        source_utime: v.source_stamp_us,
        seq,
        detector: "truck".into(),
        state: v.state.as_i8(),
        clearance: v.clearance,
        threshold: t.collision,
        warning_distance: t.warning,
        sat_value: v.sat_value,
        closest_bucket: arr(&v.closest_bucket),
        closest_other: arr(&v.closest_truck),
        frame: "base".into(),
        part: v.part.into(),
        tooth_tip: arr(&v.tooth_tip),
        fault_reason: v.fault_reason.clone(),
        processing_us: took.as_micros().min(i32::MAX as u128) as i32,
    }
}

/// One JSON line of the offline mode (NaN becomes null).
pub fn verdict_json(v: &TruckVerdict, now_us: i64, took: Duration) -> String {
    let j = serde_json::json!({
        "utime": now_us,
        "source_utime": v.source_stamp_us,
        "state": v.state.name(),
        "clearance": v.clearance,
        "sat_value": v.sat_value,
        "sat_value_other_box": v.sat_value_other_box,
        "part": v.part,
        "sat_part": v.sat_part,
        "tooth_tip": arr(&v.tooth_tip),
        "closest_bucket": arr(&v.closest_bucket),
        "closest_truck": arr(&v.closest_truck),
        "boom_angle": v.joint_angles.map(|q| q.boom),
        "bucket_angle": v.joint_angles.map(|q| q.bucket),
        "candidates": v.candidates,
        "fault_reason": v.fault_reason,
        "processing_us": took.as_secs_f64() * 1e6,
    });
    j.to_string()
}
