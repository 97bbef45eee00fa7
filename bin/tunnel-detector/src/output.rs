//! What the program prints and writes besides its statuses: JSON lines and PLY files.

use std::io::Write;
use std::path::Path;

use anyhow::{Context, Result};
use lhd_app::detectors::TunnelJudged;
use lhd_detection::tunnel::TunnelResult;
use serde_json::json;

fn state_name(s: i8) -> &'static str {
    lhd_detection::State::from_i8(s).map_or("?", |s| s.name())
}

/// One JSON line for a status (a judged frame, or a FAULT that is not one: an undecodable
/// message, a silent LiDAR).
pub fn json_line(j: &TunnelJudged) -> String {
    let s = &j.status;
    let v = &j.verdict;
    let r = &v.result;
    if v.source_utime == 0 {
        return json!({
            "seq": serde_json::Value::Null,
            "utime": s.utime,
            "sensor": v.sensor,
            "state": state_name(s.state),
            "clearance": serde_json::Value::Null,
            "fault_reason": s.fault_reason,
        })
        .to_string();
    }
    let c = &r.counts;
    let t = &r.times;
    json!({
        "seq": v.seq,
        "utime": v.source_utime,
        "sensor": v.sensor,
        "received": v.received,
        "judged": v.judged,
        "state": state_name(s.state),
        "clearance": r.clearance,
        "voxel_clearance": r.voxel_clearance,
        "observed_clearance": r.observed_clearance,
        "model_clearance": r.model_clearance,
        "hidden_clearance": r.hidden.map(|h| h.clearance),
        "hidden_carried": r.hidden.map(|h| h.carried),
        "hidden_roughness": r.hidden.map(|h| h.roughness),
        "decided_by": r.decided_by.as_str(),
        "fault_reason": s.fault_reason,
        "closest_bucket": r.closest.map(|p| p.0),
        "closest_tunnel": r.closest.map(|p| p.1),
        "counts": {
            "raw": c.raw,
            "non_finite": c.non_finite,
            "in_range": c.in_range,
            "voxels": c.voxels,
            "clusters": c.clusters,
            "largest": c.largest,
            "noise": c.noise,
            "bucket": c.bucket,
            "tunnel": c.environment,
            "machine": c.machine,
            "refined_voxel_pairs": c.refined.0,
            "refined_point_pairs": c.refined.1,
        },
        "times_us": {
            "filter": t.filter_us,
            "voxel": t.voxel_us,
            "dbscan": t.dbscan_us,
            "segment": t.segment_us,
            "distance": t.distance_us,
            "refine": t.refine_us,
            "model": t.model_us,
            "hidden": t.hidden_us,
            "total": t.total_us,
        },
    })
    .to_string()
}

/// Writes the voxels of a result as `frame_SEQ.ply` (ASCII) with `label` and `role` properties.
pub fn write_ply(dir: &Path, seq: i64, r: &TunnelResult) -> Result<()> {
    let path = dir.join(format!("frame_{seq:06}.ply"));
    let file = std::fs::File::create(&path)
        .with_context(|| format!("cannot create {}", path.display()))?;
    let mut w = std::io::BufWriter::new(file);
    let n = r.voxels.len();
    write!(
        w,
        "ply\nformat ascii 1.0\ncomment tunnel-detector frame {seq}; label -1 = noise; \
         role 0 other, 1 tunnel/environment, 2 bucket, 3 machine\nelement vertex {n}\n\
         property float x\nproperty float y\nproperty float z\nproperty int label\n\
         property uchar role\nend_header\n"
    )?;
    for (i, p) in r.voxels.iter().enumerate() {
        let label = r.labels.get(i).copied().unwrap_or(-1);
        let role = r.roles.get(i).map_or(0, |x| x.as_i8());
        writeln!(w, "{} {} {} {label} {role}", p[0], p[1], p[2])?;
    }
    w.flush()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}
