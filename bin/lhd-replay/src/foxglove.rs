//! Foxglove's message schemas in their JSON encoding (`jsonschema` schemas, `json` messages),
//! the ones Foxglove Studio's 3D panel draws without a plugin: `foxglove.PointCloud`,
//! `foxglove.FrameTransform`, `foxglove.SceneUpdate`; and JSON schemas of our LCM types, whose
//! numeric fields Studio's Plot panel plots.
//!
//! The field names, nesting and enum values follow Foxglove's published schemas (the
//! `schemas/jsonschema` folder of the foxglove-sdk repository); only the properties written
//! here are listed, as the JSON encoding allows.

use base64::Engine as _;
use lhd_geometry::Obb;
use lhd_msgs::PointCloud;
use nalgebra::{Isometry3, Point3, UnitQuaternion};
use serde_json::{Value, json};

/// `foxglove.PointCloud`.
pub const POINT_CLOUD: &str = "foxglove.PointCloud";
/// `foxglove.FrameTransform`.
pub const FRAME_TRANSFORM: &str = "foxglove.FrameTransform";
/// `foxglove.SceneUpdate`.
pub const SCENE_UPDATE: &str = "foxglove.SceneUpdate";

fn time_schema() -> Value {
    json!({"type": "object", "title": "time", "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}},
        "required": ["sec", "nsec"]})
}

fn vector3_schema() -> Value {
    json!({"title": "foxglove.Vector3", "type": "object", "properties": {
        "x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}},
        "required": ["x", "y", "z"]})
}

fn quaternion_schema() -> Value {
    json!({"title": "foxglove.Quaternion", "type": "object", "properties": {
        "x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"},
        "w": {"type": "number"}}, "required": ["x", "y", "z", "w"]})
}

fn pose_schema() -> Value {
    json!({"title": "foxglove.Pose", "type": "object", "properties": {
        "position": vector3_schema(), "orientation": quaternion_schema()},
        "required": ["position", "orientation"]})
}

fn color_schema() -> Value {
    json!({"title": "foxglove.Color", "type": "object", "properties": {
        "r": {"type": "number", "minimum": 0, "maximum": 1},
        "g": {"type": "number", "minimum": 0, "maximum": 1},
        "b": {"type": "number", "minimum": 0, "maximum": 1},
        "a": {"type": "number", "minimum": 0, "maximum": 1}},
        "required": ["r", "g", "b", "a"]})
}

/// The JSON schema of one of Foxglove's types.
pub fn schema(name: &str) -> Option<Value> {
    let s = match name {
        POINT_CLOUD => json!({
            "title": POINT_CLOUD, "type": "object",
            "properties": {
                "timestamp": time_schema(),
                "frame_id": {"type": "string"},
                "pose": pose_schema(),
                "point_stride": {"type": "integer", "minimum": 0},
                "fields": {"type": "array", "items": {
                    "title": "foxglove.PackedElementField", "type": "object",
                    "properties": {
                        "name": {"type": "string"},
                        "offset": {"type": "integer", "minimum": 0},
                        // foxglove.NumericType: UNKNOWN 0, UINT8 1, INT8 2, UINT16 3,
                        // INT16 4, UINT32 5, INT32 6, FLOAT32 7, FLOAT64 8.
                        "type": {"type": "integer", "minimum": 0, "maximum": 8}},
                    "required": ["name", "offset", "type"]}},
                "data": {"type": "string", "contentEncoding": "base64"}},
            "required": ["timestamp", "frame_id", "pose", "point_stride", "fields", "data"]}),
        FRAME_TRANSFORM => json!({
            "title": FRAME_TRANSFORM, "type": "object",
            "properties": {
                "timestamp": time_schema(),
                "parent_frame_id": {"type": "string"},
                "child_frame_id": {"type": "string"},
                "translation": vector3_schema(),
                "rotation": quaternion_schema()},
            "required": ["timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation"]}),
        SCENE_UPDATE => {
            let shape = json!({"type": "object", "properties": {
                "pose": pose_schema(), "size": vector3_schema(), "color": color_schema()},
                "required": ["pose", "size", "color"]});
            let line = json!({"title": "foxglove.LinePrimitive", "type": "object", "properties": {
                // foxglove.LineType: LINE_STRIP 0, LINE_LOOP 1, LINE_LIST 2.
                "type": {"type": "integer", "minimum": 0, "maximum": 2},
                "pose": pose_schema(),
                "thickness": {"type": "number", "minimum": 0},
                "scale_invariant": {"type": "boolean"},
                "points": {"type": "array", "items": vector3_schema()},
                "color": color_schema(),
                "colors": {"type": "array", "items": color_schema()},
                "indices": {"type": "array", "items": {"type": "integer", "minimum": 0}}},
                "required": ["type", "pose", "thickness", "scale_invariant", "points", "color", "colors", "indices"]});
            let text = json!({"title": "foxglove.TextPrimitive", "type": "object", "properties": {
                "pose": pose_schema(), "billboard": {"type": "boolean"},
                "font_size": {"type": "number", "minimum": 0},
                "scale_invariant": {"type": "boolean"}, "color": color_schema(),
                "text": {"type": "string"}},
                "required": ["pose", "billboard", "font_size", "scale_invariant", "color", "text"]});
            let empty = json!({"type": "array", "maxItems": 0});
            json!({
                "title": SCENE_UPDATE, "type": "object",
                "properties": {
                    "deletions": {"type": "array", "items": {"type": "object"}},
                    "entities": {"type": "array", "items": {
                        "title": "foxglove.SceneEntity", "type": "object",
                        "properties": {
                            "timestamp": time_schema(),
                            "frame_id": {"type": "string"},
                            "id": {"type": "string"},
                            "lifetime": {"type": "object", "title": "duration", "properties": {
                                "sec": {"type": "integer"},
                                "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}},
                                "required": ["sec", "nsec"]},
                            "frame_locked": {"type": "boolean"},
                            "metadata": {"type": "array", "items": {"type": "object", "properties": {
                                "key": {"type": "string"}, "value": {"type": "string"}},
                                "required": ["key", "value"]}},
                            "arrows": empty, "cylinders": empty, "triangles": empty, "models": empty,
                            "cubes": {"type": "array", "items": shape.clone()},
                            "spheres": {"type": "array", "items": shape},
                            "lines": {"type": "array", "items": line},
                            "texts": {"type": "array", "items": text}},
                        "required": ["timestamp", "frame_id", "id", "lifetime", "frame_locked",
                            "metadata", "arrows", "cubes", "spheres", "cylinders", "lines",
                            "triangles", "texts", "models"]}}},
                "required": ["deletions", "entities"]})
        }
        _ => return None,
    };
    Some(s)
}

/// Foxglove's time from microseconds since the Unix epoch (negative stamps become 0).
pub fn time(utime: i64) -> Value {
    let us = utime.max(0);
    json!({"sec": us / 1_000_000, "nsec": (us % 1_000_000) * 1000})
}

fn vector(p: [f64; 3]) -> Value {
    json!({"x": p[0], "y": p[1], "z": p[2]})
}

fn quaternion(q: &UnitQuaternion<f64>) -> Value {
    json!({"x": q.i, "y": q.j, "z": q.k, "w": q.w})
}

fn pose(iso: &Isometry3<f64>) -> Value {
    json!({"position": vector(iso.translation.vector.into()), "orientation": quaternion(&iso.rotation)})
}

/// An RGBA colour.
pub type Rgba = [f64; 4];

fn color(c: Rgba) -> Value {
    json!({"r": c[0], "g": c[1], "b": c[2], "a": c[3]})
}

/// `point_cloud_t` as `foxglove.PointCloud`: float32 x, y, z, then intensity, label and role
/// (as float32, so any of them can colour the points) when present; little-endian.
pub fn point_cloud(m: &PointCloud) -> Value {
    let n = m.x.len().min(m.y.len()).min(m.z.len());
    let has_i = m.intensity.len() == n && n > 0;
    let has_l = m.label.len() == n && n > 0;
    let has_r = m.role.len() == n && n > 0;
    let mut names = vec!["x", "y", "z"];
    for (has, name) in [(has_i, "intensity"), (has_l, "label"), (has_r, "role")] {
        if has {
            names.push(name);
        }
    }
    let stride = 4 * names.len();
    let mut data = Vec::with_capacity(n * stride);
    for i in 0..n {
        for v in [m.x[i], m.y[i], m.z[i]] {
            data.extend_from_slice(&v.to_le_bytes());
        }
        if has_i {
            data.extend_from_slice(&m.intensity[i].to_le_bytes());
        }
        if has_l {
            data.extend_from_slice(&f32::from(m.label[i]).to_le_bytes());
        }
        if has_r {
            data.extend_from_slice(&f32::from(m.role[i]).to_le_bytes());
        }
    }
    let fields: Vec<Value> = names
        .iter()
        .enumerate()
        .map(|(k, name)| json!({"name": name, "offset": 4 * k, "type": 7}))
        .collect();
    json!({
        "timestamp": time(m.utime),
        "frame_id": m.frame,
        "pose": pose(&Isometry3::identity()),
        "point_stride": stride,
        "fields": fields,
        "data": base64::engine::general_purpose::STANDARD.encode(&data),
    })
}

/// `child` in `parent` at `utime`.
pub fn frame_transform(utime: i64, parent: &str, child: &str, iso: &Isometry3<f64>) -> Value {
    json!({
        "timestamp": time(utime),
        "parent_frame_id": parent,
        "child_frame_id": child,
        "translation": vector(iso.translation.vector.into()),
        "rotation": quaternion(&iso.rotation),
    })
}

/// What one scene entity draws.
#[derive(Debug, Default)]
pub struct Entity {
    /// Boxes and their colours.
    pub cubes: Vec<(Obb, Rgba)>,
    /// Spheres (centre, diameter, colour).
    pub spheres: Vec<(Point3<f64>, f64, Rgba)>,
    /// Line segments (a LINE_LIST: pairs of points) and their colour.
    pub lines: Vec<(Vec<Point3<f64>>, Rgba)>,
    /// A label at a point.
    pub text: Option<(Point3<f64>, String, Rgba)>,
}

/// A `foxglove.SceneUpdate` with one entity `id` in `frame_id` at `utime`, replacing the
/// previous one of that id (lifetime 0: until replaced).
pub fn scene_update(utime: i64, frame_id: &str, id: &str, e: &Entity) -> Value {
    let obb_pose = |b: &Obb| {
        let rot = UnitQuaternion::from_matrix(&b.axes);
        pose(&Isometry3::from_parts(b.centre.coords.into(), rot))
    };
    let at = |p: &Point3<f64>| pose(&Isometry3::translation(p.x, p.y, p.z));
    let cubes: Vec<Value> = e
        .cubes
        .iter()
        .map(|(b, c)| json!({"pose": obb_pose(b), "size": vector((b.half_extents * 2.0).into()), "color": color(*c)}))
        .collect();
    let spheres: Vec<Value> = e
        .spheres
        .iter()
        .map(|(p, d, c)| json!({"pose": at(p), "size": vector([*d; 3]), "color": color(*c)}))
        .collect();
    let lines: Vec<Value> = e
        .lines
        .iter()
        .map(|(pts, c)| {
            json!({"type": 2, "pose": pose(&Isometry3::identity()), "thickness": 3.0,
                "scale_invariant": true,
                "points": pts.iter().map(|p| vector([p.x, p.y, p.z])).collect::<Vec<_>>(),
                "color": color(*c), "colors": [], "indices": []})
        })
        .collect();
    let texts: Vec<Value> = e
        .text
        .iter()
        .map(|(p, t, c)| {
            json!({"pose": at(p), "billboard": true, "font_size": 14.0, "scale_invariant": true,
                "color": color(*c), "text": t})
        })
        .collect();
    json!({
        "deletions": [],
        "entities": [{
            "timestamp": time(utime), "frame_id": frame_id, "id": id,
            "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": true, "metadata": [],
            "arrows": [], "cubes": cubes, "spheres": spheres, "cylinders": [], "lines": lines,
            "triangles": [], "texts": texts, "models": []}],
    })
}

/// The JSON schema of a flat message: one property per field, from the first message's
/// values (numbers may be null: NaN; arrays of numbers; strings).
pub fn flat_schema(title: &str, sample: &serde_json::Map<String, Value>) -> Value {
    let props: serde_json::Map<String, Value> = sample
        .iter()
        .map(|(k, v)| {
            let t = match v {
                Value::String(_) => json!({"type": "string"}),
                Value::Array(a) if a.iter().all(|x| x.is_string()) && !a.is_empty() => {
                    json!({"type": "array", "items": {"type": "string"}})
                }
                Value::Array(_) => {
                    json!({"type": "array", "items": {"type": ["number", "string", "null"]}})
                }
                Value::Number(n) if n.is_i64() || n.is_u64() => json!({"type": "integer"}),
                _ => json!({"type": ["number", "null"]}),
            };
            (k.clone(), t)
        })
        .collect();
    let required: Vec<&String> = sample.keys().collect();
    json!({"title": title, "type": "object", "properties": props, "required": required})
}
