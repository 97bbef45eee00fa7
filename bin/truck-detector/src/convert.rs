//! The offline mode's JSON lines.

use lhd_app::detectors::TruckJudged;
use nalgebra::Point3;

fn arr(p: &Point3<f64>) -> [f64; 3] {
    [p.x, p.y, p.z]
}

/// One JSON line of the offline mode (NaN becomes null).
pub fn verdict_json(j: &TruckJudged) -> String {
    let v = &j.verdict;
    let j = serde_json::json!({
        "utime": j.judged,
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
        "fault_reason": v.fault.as_ref().map(|f| f.to_string()).unwrap_or_default(),
        "processing_us": j.took.as_secs_f64() * 1e6,
    });
    j.to_string()
}
