//! Conversions between messages and the detector's plain types, JSON lines and PLY files.

use std::io::Write;
use std::path::Path;

use anyhow::{Context, Result};
use lhd_detection::tunnel::TunnelResult;
use lhd_msgs::{CollisionStatus, PointCloud};
use serde_json::json;

/// The labelled downsampled cloud of a result (`point_cloud_t` with label and role).
pub fn labelled_cloud(src: &PointCloud, r: &TunnelResult) -> PointCloud {
    let n = r.voxels.len();
    PointCloud {
        utime: src.utime,
        seq: src.seq,
        frame: src.frame.clone(),
        num_points: n as i32,
        x: r.voxels.iter().map(|p| p[0]).collect(),
        y: r.voxels.iter().map(|p| p[1]).collect(),
        z: r.voxels.iter().map(|p| p[2]).collect(),
        num_intensity: 0,
        intensity: Vec::new(),
        num_labels: if r.labels.len() == n { n as i32 } else { 0 },
        label: if r.labels.len() == n {
            r.labels
                .iter()
                .map(|&l| l.clamp(-1, i16::MAX as i32) as i16)
                .collect()
        } else {
            Vec::new()
        },
        num_roles: if r.roles.len() == n { n as i32 } else { 0 },
        role: if r.roles.len() == n {
            r.roles.iter().map(|x| x.as_i8()).collect()
        } else {
            Vec::new()
        },
    }
}

fn state_name(s: i8) -> &'static str {
    lhd_detection::State::from_i8(s).map_or("?", |s| s.name())
}

/// One JSON line for a judged frame.
pub fn json_line(cloud: &PointCloud, s: &CollisionStatus, r: &TunnelResult) -> String {
    let c = &r.counts;
    let t = &r.times;
    json!({
        "seq": cloud.seq,
        "utime": cloud.utime,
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

/// One JSON line for a FAULT that is not a frame (undecodable input, silence).
pub fn json_fault(s: &CollisionStatus) -> String {
    json!({
        "seq": serde_json::Value::Null,
        "utime": s.source_utime,
        "state": state_name(s.state),
        "clearance": serde_json::Value::Null,
        "fault_reason": s.fault_reason,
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
