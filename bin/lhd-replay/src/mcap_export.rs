//! `lhd-replay export LOG --mcap FILE.mcap`: an LCM log as an MCAP file that Foxglove Studio
//! opens without a plugin.
//!
//! Encoding: Foxglove's own schemas in JSON (`jsonschema` schemas, `json` messages, zstd
//! chunks). Studio draws `foxglove.PointCloud`, `foxglove.SceneUpdate` and
//! `foxglove.FrameTransform` natively whatever their encoding; JSON needs no generated code or
//! message definitions on our side (protobuf would need compiled descriptors, ROS 2 CDR
//! hand-written serialisers and `.msg` texts), every message can be checked against its schema
//! here, and a person can read it. It costs size (point data is base64), which the chunk
//! compression mostly takes back.
//!
//! | LCM | MCAP topic | schema |
//! |---|---|---|
//! | `point_cloud_t` on CHANNEL | `/CHANNEL` | `foxglove.PointCloud` (frame = the message's `frame`) |
//! | `inclination_t`, `collision_status_t`, `truck_pose_t`, `lhd_pose_t`, `heartbeat_t`, `sim_truth_t` | `/CHANNEL` | `lhd.<type>`: every field, plottable |
//! | the LiDAR mount (`machine.toml`), with each cloud in frame `lidar` | `/tf` | `foxglove.FrameTransform` `base` -> `lidar` |
//! | `truck_pose_t` | `/tf`, `/scene/truck` | `world` -> `truck` (FRAME_WORLD) or `base` -> `truck` (FRAME_BASE); the truck's boxes in `truck` |
//! | `lhd_pose_t` | `/tf` | `world` -> `base` |
//! | `inclination_t` | `/tf`, `/scene/bucket` | `base` -> `bucket` (the kinematics); the bucket's box in `base` |
//! | `collision_status_t` | `/scene/closest/CHANNEL` | the closest pair as a line and two spheres, coloured by state |
//!
//! Messages of other types are counted and left out. Set Studio's 3D panel's display frame to
//! `base`.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use anyhow::{Context, Result, bail};
use lcm_codec::Message;
use lcm_log::Event;
use lhd_app::log_input::LogInput;
use lhd_geometry::Obb;
use lhd_geometry::truck::TruckModel;
use lhd_kinematics::{Inclinations, MachineConfig, WorkingDevice};
use lhd_msgs::{CollisionStatus, Heartbeat, Inclination, LhdPose, PointCloud, SimTruth, TruckPose};
use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion};
use serde_json::Value;

use crate::export::{cell_json, fields};
use crate::foxglove::{self, Entity, Rgba};
use crate::types;

/// What the scene is drawn from (`config/machine.toml`).
pub struct Scene {
    t_bl: Isometry3<f64>,
    device: WorkingDevice,
    truck: TruckModel,
}

impl std::fmt::Debug for Scene {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Scene")
            .field("t_bl", &self.t_bl)
            .finish_non_exhaustive()
    }
}

impl Scene {
    /// The scene of a machine description.
    pub fn new(m: &MachineConfig) -> Result<Scene> {
        Ok(Scene {
            t_bl: m
                .lidars
                .first()
                .context("machine description has no [[lidars]]")?
                .t_bl()
                .context("lidars[0]")?,
            device: WorkingDevice::new(m.working_device.clone()).context("working_device")?,
            truck: TruckModel::from_config(&m.truck).context("truck")?,
        })
    }
}

/// Counts of what was written and left out.
#[derive(Debug, Default)]
pub struct Summary {
    /// Messages per topic.
    pub topics: BTreeMap<String, u64>,
    /// Events of types the exporter does not know, per LCM channel.
    pub unknown: BTreeMap<String, u64>,
    /// Events that did not decode, per LCM channel.
    pub undecodable: BTreeMap<String, u64>,
    /// Inclination samples no bucket pose could be computed for.
    pub no_bucket_pose: u64,
}

const BUCKET: Rgba = [1.0, 0.55, 0.0, 0.6];
const TRUCK: Rgba = [0.6, 0.6, 0.65, 0.35];

fn state_colour(state: i8) -> Rgba {
    match state {
        CollisionStatus::CLEAR => [0.1, 0.8, 0.2, 1.0],
        CollisionStatus::WARNING => [1.0, 0.85, 0.0, 1.0],
        CollisionStatus::COLLISION => [1.0, 0.1, 0.1, 1.0],
        _ => [0.8, 0.0, 0.8, 1.0],
    }
}

fn type_name(fp: u64) -> Option<&'static str> {
    Some(if fp == Inclination::FINGERPRINT {
        "lhd.inclination_t"
    } else if fp == CollisionStatus::FINGERPRINT {
        "lhd.collision_status_t"
    } else if fp == TruckPose::FINGERPRINT {
        "lhd.truck_pose_t"
    } else if fp == LhdPose::FINGERPRINT {
        "lhd.lhd_pose_t"
    } else if fp == SimTruth::FINGERPRINT {
        "lhd.sim_truth_t"
    } else if fp == Heartbeat::FINGERPRINT {
        "lhd.heartbeat_t"
    } else {
        return None;
    })
}

struct Writer {
    mcap: mcap::Writer<BufWriter<File>>,
    schemas: BTreeMap<String, u16>,
    channels: BTreeMap<String, (u16, u32)>,
    summary: Summary,
}

impl Writer {
    fn schema(&mut self, name: &str, schema: impl FnOnce() -> Value) -> Result<u16> {
        if let Some(id) = self.schemas.get(name) {
            return Ok(*id);
        }
        let text = serde_json::to_vec(&schema())?;
        let id = self.mcap.add_schema(name, "jsonschema", &text)?;
        self.schemas.insert(name.to_owned(), id);
        Ok(id)
    }

    fn write(
        &mut self,
        topic: &str,
        schema_name: &str,
        schema: impl FnOnce() -> Value,
        log_time_us: i64,
        msg: &Value,
    ) -> Result<()> {
        if !self.channels.contains_key(topic) {
            let sid = self.schema(schema_name, schema)?;
            let cid = self
                .mcap
                .add_channel(sid, topic, "json", &BTreeMap::new())?;
            self.channels.insert(topic.to_owned(), (cid, 0));
        }
        let (cid, seq) = self.channels.get_mut(topic).context("channel just added")?;
        *seq += 1;
        let t = (log_time_us.max(0) as u64) * 1000;
        self.mcap.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: *cid,
                sequence: *seq,
                log_time: t,
                publish_time: t,
            },
            &serde_json::to_vec(msg)?,
        )?;
        *self.summary.topics.entry(topic.to_owned()).or_default() += 1;
        Ok(())
    }

    fn tf(
        &mut self,
        t: i64,
        utime: i64,
        parent: &str,
        child: &str,
        iso: &Isometry3<f64>,
    ) -> Result<()> {
        let m = foxglove::frame_transform(utime, parent, child, iso);
        self.write(
            "/tf",
            foxglove::FRAME_TRANSFORM,
            || foxglove::schema(foxglove::FRAME_TRANSFORM).unwrap_or_default(),
            t,
            &m,
        )
    }

    fn scene(
        &mut self,
        topic: &str,
        t: i64,
        utime: i64,
        frame: &str,
        id: &str,
        e: &Entity,
    ) -> Result<()> {
        let m = foxglove::scene_update(utime, frame, id, e);
        self.write(
            topic,
            foxglove::SCENE_UPDATE,
            || foxglove::schema(foxglove::SCENE_UPDATE).unwrap_or_default(),
            t,
            &m,
        )
    }
}

/// A pose message's position and (w, x, y, z) quaternion, when they are finite and the
/// quaternion is not near zero.
fn pose_iso(position: [f64; 3], orientation: [f64; 4]) -> Option<Isometry3<f64>> {
    let [qw, qx, qy, qz] = orientation;
    let q = Quaternion::new(qw, qx, qy, qz);
    (position.iter().chain(&orientation).all(|v| v.is_finite()) && q.norm() > 0.5).then(|| {
        Isometry3::from_parts(
            Translation3::from(position),
            UnitQuaternion::from_quaternion(q),
        )
    })
}

fn bad(summary: &mut Summary, e: &Event, err: impl std::fmt::Display) {
    tracing::warn!("event {} on {}: {err}", e.event_number, e.channel);
    *summary.undecodable.entry(e.channel.clone()).or_default() += 1;
}

fn event(w: &mut Writer, scene: Option<&Scene>, e: &Event) -> Result<()> {
    let t = e.timestamp_us;
    let topic = format!("/{}", e.channel);
    let Some(fp) = types::fingerprint(&e.data) else {
        *w.summary.unknown.entry(e.channel.clone()).or_default() += 1;
        return Ok(());
    };
    if fp == PointCloud::FINGERPRINT {
        let m = match PointCloud::decode(&e.data) {
            Ok(m) => m,
            Err(err) => {
                bad(&mut w.summary, e, err);
                return Ok(());
            }
        };
        if let Some(s) = scene
            && m.frame == "lidar"
        {
            w.tf(t, m.utime, "base", "lidar", &s.t_bl)?;
        }
        let msg = foxglove::point_cloud(&m);
        return w.write(
            &topic,
            foxglove::POINT_CLOUD,
            || foxglove::schema(foxglove::POINT_CLOUD).unwrap_or_default(),
            t,
            &msg,
        );
    }
    let Some(name) = type_name(fp) else {
        *w.summary.unknown.entry(e.channel.clone()).or_default() += 1;
        return Ok(());
    };
    let row = match fields(&e.data) {
        Some(Ok(row)) => row,
        Some(Err(err)) => {
            bad(&mut w.summary, e, err);
            return Ok(());
        }
        None => return Ok(()),
    };
    let obj: serde_json::Map<String, Value> = row
        .iter()
        .map(|(k, c)| ((*k).to_owned(), cell_json(c)))
        .collect();
    let flat = obj.clone();
    w.write(
        &topic,
        name,
        || foxglove::flat_schema(name, &flat),
        t,
        &Value::Object(obj),
    )?;
    let Some(s) = scene else { return Ok(()) };
    // The decodes below succeeded once already (fields()).
    if fp == Inclination::FINGERPRINT
        && let Ok(m) = Inclination::decode(&e.data)
    {
        let incl = Inclinations {
            boom: m.boom_inclination,
            bucket: m.bucket_inclination,
            chassis_pitch: m.chassis_pitch,
            chassis_roll: m.chassis_roll,
        };
        match s.device.joint_angles(&incl) {
            Ok(q) => {
                let (_, k) = s.device.frames(&q);
                w.tf(t, m.utime, "base", "bucket", &k)?;
                let (c, h) = s.device.bucket_box_local();
                let e = Entity {
                    cubes: vec![(Obb::new(&(k * c), h), BUCKET)],
                    ..Entity::default()
                };
                w.scene("/scene/bucket", t, m.utime, "base", "bucket", &e)?;
            }
            Err(_) => w.summary.no_bucket_pose += 1,
        }
    } else if fp == TruckPose::FINGERPRINT
        && let Ok(m) = TruckPose::decode(&e.data)
    {
        if let Some(iso) = pose_iso(m.position, m.orientation) {
            let parent = if m.frame == TruckPose::FRAME_WORLD {
                "world"
            } else {
                "base"
            };
            w.tf(t, m.utime, parent, "truck", &iso)?;
            let e = Entity {
                cubes: s.truck.parts().iter().map(|p| (p.local, TRUCK)).collect(),
                ..Entity::default()
            };
            w.scene("/scene/truck", t, m.utime, "truck", "truck", &e)?;
        }
    } else if fp == LhdPose::FINGERPRINT
        && let Ok(m) = LhdPose::decode(&e.data)
        && let Some(iso) = pose_iso(m.position, m.orientation)
    {
        w.tf(t, m.utime, "world", "base", &iso)?;
    } else if fp == CollisionStatus::FINGERPRINT
        && let Ok(m) = CollisionStatus::decode(&e.data)
    {
        let a = Point3::from(m.closest_bucket);
        let b = Point3::from(m.closest_other);
        let colour = state_colour(m.state);
        let e = if a.iter().chain(b.iter()).all(|v| v.is_finite()) && !m.frame.is_empty() {
            Entity {
                spheres: vec![(a, 0.08, colour), (b, 0.08, colour)],
                lines: vec![(vec![a, b], colour)],
                text: Some((
                    nalgebra::center(&a, &b),
                    format!("{} {:.3} m {}", m.detector, m.clearance, m.part),
                    colour,
                )),
                ..Entity::default()
            }
        } else {
            // Nothing to draw (FAULT): an empty entity clears the previous pair.
            Entity::default()
        };
        let frame = if m.frame.is_empty() {
            "base"
        } else {
            m.frame.as_str()
        };
        w.scene(
            &format!("/scene/closest{topic}"),
            t,
            m.utime,
            frame,
            "closest",
            &e,
        )?;
    }
    Ok(())
}

/// Writes the events of `log` whose channel matches `re` into `out`.
pub fn export(
    log: &Path,
    out: &Path,
    overwrite: bool,
    re: &regex::Regex,
    scene: Option<&Scene>,
) -> Result<Summary> {
    if out.exists() && !overwrite {
        bail!("{} exists (pass --overwrite to replace it)", out.display());
    }
    let file = File::create(out).with_context(|| format!("cannot create {}", out.display()))?;
    let mcap = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .profile("")
        .library(concat!("lhd-replay ", env!("CARGO_PKG_VERSION")))
        .create(BufWriter::new(file))
        .context("MCAP writer")?;
    let mut w = Writer {
        mcap,
        schemas: BTreeMap::new(),
        channels: BTreeMap::new(),
        summary: Summary::default(),
    };
    let mut input = LogInput::open(log)?;
    while let Some(e) = input.next_event()? {
        if re.is_match(&e.channel) {
            event(&mut w, scene, &e).with_context(|| format!("writing {}", out.display()))?
        }
    }
    input.finish()?;
    w.mcap
        .finish()
        .with_context(|| format!("finishing {}", out.display()))?;
    Ok(w.summary)
}

#[cfg(test)]
mod tests {
    use super::*;
    use base64::Engine as _;

    fn machine() -> MachineConfig {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/machine.toml");
        lhd_app::config::load(&p, &[]).unwrap()
    }

    fn cloud(seq: i64) -> PointCloud {
        PointCloud {
            utime: 1_700_000_000_000_000 + seq * 100_000,
            seq,
            frame: "lidar".into(),
            num_points: 3,
            x: vec![1.0, 2.0, 3.5],
            y: vec![0.0, -1.0, 0.25],
            z: vec![0.5, 0.5, -2.0],
            num_intensity: 3,
            intensity: vec![10.0, 20.0, 30.0],
            ..PointCloud::default()
        }
    }

    fn status(state: i8, clearance: f64) -> CollisionStatus {
        CollisionStatus {
            utime: 1_700_000_000_050_000,
            source_utime: 1_700_000_000_000_000,
            seq: 1,
            detector: "tunnel".into(),
            state,
            clearance,
            threshold: 0.15,
            warning_distance: 0.3,
            sat_value: f64::NAN,
            closest_bucket: [5.0, 1.0, 0.5],
            closest_other: [5.0, 1.3, 0.5],
            frame: "lidar".into(),
            part: "tunnel".into(),
            tooth_tip: [f64::NAN; 3],
            fault_reason: String::new(),
            processing_us: 2000,
        }
    }

    /// A log with one message of each kind, plus garbage and an unknown type.
    fn write_log(path: &Path) {
        let mut w = lcm_log::LogWriter::create(path, true).unwrap();
        let t0 = 1_700_000_000_000_000;
        w.write(t0, "LIDAR_POINTS", &cloud(0).encode().unwrap())
            .unwrap();
        let incl = Inclination {
            utime: t0 + 10_000,
            seq: 0,
            boom_inclination: 0.1,
            bucket_inclination: 0.05,
            chassis_pitch: 0.0,
            chassis_roll: 0.0,
            ..Inclination::default()
        };
        w.write(t0 + 10_000, "LHD_ANGLES", &incl.encode().unwrap())
            .unwrap();
        let pose = TruckPose {
            utime: t0 + 20_000,
            seq: 0,
            position: [8.0, 0.5, 0.0],
            orientation: [1.0, 0.0, 0.0, 0.0],
            status: 0,
            frame: TruckPose::FRAME_BASE,
        };
        w.write(t0 + 20_000, "TRUCK_POSE", &pose.encode().unwrap())
            .unwrap();
        w.write(
            t0 + 50_000,
            "TUNNEL_COLLISION",
            &status(CollisionStatus::WARNING, 0.3).encode().unwrap(),
        )
        .unwrap();
        let mut fault = status(CollisionStatus::FAULT, f64::NAN);
        fault.closest_bucket = [f64::NAN; 3];
        w.write(t0 + 60_000, "TUNNEL_COLLISION", &fault.encode().unwrap())
            .unwrap();
        w.write(t0 + 100_000, "LIDAR_POINTS", &cloud(1).encode().unwrap())
            .unwrap();
        let mut hb = Heartbeat {
            utime: t0,
            program: "x".into(),
            ..Heartbeat::default()
        };
        hb.num_counters = 1;
        hb.counter_names = vec!["frames".into()];
        hb.counter_values = vec![3];
        w.write(t0 + 110_000, "HEARTBEAT_X", &hb.encode().unwrap())
            .unwrap();
        w.write(t0 + 120_000, "SOMEONE_ELSE", &[1, 2, 3]).unwrap();
        let mut broken = cloud(2).encode().unwrap();
        broken.truncate(30);
        w.write(t0 + 130_000, "LIDAR_POINTS", &broken).unwrap();
        w.sync().unwrap();
    }

    #[test]
    fn export_reads_back_with_valid_schemas_and_every_event() {
        let dir = tempfile::tempdir().unwrap();
        let log = dir.path().join("a.lcmlog");
        write_log(&log);
        let out = dir.path().join("a.mcap");
        let scene = Scene::new(&machine()).unwrap();
        let re = regex::Regex::new("^(?:.*)$").unwrap();
        let s = export(&log, &out, false, &re, Some(&scene)).unwrap();
        assert_eq!(s.undecodable.get("LIDAR_POINTS"), Some(&1));
        assert_eq!(s.unknown.get("SOMEONE_ELSE"), Some(&1));
        assert_eq!(s.no_bucket_pose, 0);
        // A second export refuses to overwrite.
        assert!(export(&log, &out, false, &re, Some(&scene)).is_err());

        let bytes = std::fs::read(&out).unwrap();
        let mut by_topic: BTreeMap<String, Vec<(u64, Value)>> = BTreeMap::new();
        let mut validators = BTreeMap::new();
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            let schema = m
                .channel
                .schema
                .as_ref()
                .expect("every channel has a schema");
            assert_eq!(schema.encoding, "jsonschema");
            assert_eq!(m.channel.message_encoding, "json");
            let v = validators.entry(schema.name.clone()).or_insert_with(|| {
                let s: Value = serde_json::from_slice(&schema.data).expect("the schema is JSON");
                assert!(
                    jsonschema::meta::is_valid(&s),
                    "{} is not a JSON Schema",
                    schema.name
                );
                jsonschema::validator_for(&s).unwrap()
            });
            let msg: Value = serde_json::from_slice(&m.data).unwrap();
            if let Err(e) = v.validate(&msg) {
                panic!("{} on {}: {e}", schema.name, m.channel.topic);
            }
            by_topic
                .entry(m.channel.topic.clone())
                .or_default()
                .push((m.log_time, msg));
        }
        let count = |t: &str| by_topic.get(t).map_or(0, Vec::len);
        assert_eq!(count("/LIDAR_POINTS"), 2);
        assert_eq!(count("/LHD_ANGLES"), 1);
        assert_eq!(count("/TRUCK_POSE"), 1);
        assert_eq!(count("/TUNNEL_COLLISION"), 2);
        assert_eq!(count("/HEARTBEAT_X"), 1);
        assert_eq!(count("/scene/bucket"), 1);
        assert_eq!(count("/scene/truck"), 1);
        assert_eq!(count("/scene/closest/TUNNEL_COLLISION"), 2);
        // Two clouds (base -> lidar), one bucket pose, one truck pose.
        assert_eq!(count("/tf"), 4);
        assert_eq!(
            s.topics.values().sum::<u64>() as usize,
            by_topic.values().map(Vec::len).sum::<usize>()
        );
        let schemas: Vec<&str> = validators.keys().map(String::as_str).collect();
        for name in [
            "foxglove.PointCloud",
            "foxglove.FrameTransform",
            "foxglove.SceneUpdate",
            "lhd.inclination_t",
            "lhd.collision_status_t",
            "lhd.truck_pose_t",
            "lhd.heartbeat_t",
        ] {
            assert!(schemas.contains(&name), "{name} missing from {schemas:?}");
        }

        // The cloud: log time kept, points bit for bit.
        let (t, pc) = &by_topic["/LIDAR_POINTS"][1];
        assert_eq!(*t, 1_700_000_000_100_000 * 1000);
        assert_eq!(pc["timestamp"]["sec"], 1_700_000_000);
        assert_eq!(pc["timestamp"]["nsec"], 100_000_000);
        assert_eq!(pc["frame_id"], "lidar");
        assert_eq!(pc["point_stride"], 16);
        let names: Vec<&str> = pc["fields"]
            .as_array()
            .unwrap()
            .iter()
            .map(|f| f["name"].as_str().unwrap())
            .collect();
        assert_eq!(names, ["x", "y", "z", "intensity"]);
        let data = base64::engine::general_purpose::STANDARD
            .decode(pc["data"].as_str().unwrap())
            .unwrap();
        let f: Vec<f32> = data
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes(b.try_into().unwrap()))
            .collect();
        let c = cloud(1);
        assert_eq!(
            f,
            vec![
                c.x[0], c.y[0], c.z[0], 10.0, c.x[1], c.y[1], c.z[1], 20.0, c.x[2], c.y[2], c.z[2],
                30.0
            ]
        );
        // Plottable statuses: numbers, NaN as null.
        let (_, st) = &by_topic["/TUNNEL_COLLISION"][0];
        assert_eq!(st["state"], 1);
        assert_eq!(st["clearance"], 0.3);
        assert!(st["sat_value"].is_null());
        // The closest pair: a line between the two points, then an empty entity for the FAULT.
        let (_, cp) = &by_topic["/scene/closest/TUNNEL_COLLISION"][0];
        let line = &cp["entities"][0]["lines"][0]["points"];
        assert_eq!(line[0]["y"], 1.0);
        assert_eq!(line[1]["y"], 1.3);
        let (_, cp) = &by_topic["/scene/closest/TUNNEL_COLLISION"][1];
        assert_eq!(cp["entities"][0]["lines"].as_array().unwrap().len(), 0);
        // The transforms: the LiDAR mount of machine.toml, the truck pose.
        let tfs = &by_topic["/tf"];
        let lidar = tfs
            .iter()
            .find(|(_, m)| m["child_frame_id"] == "lidar")
            .unwrap();
        assert_eq!(lidar.1["parent_frame_id"], "base");
        assert_eq!(lidar.1["translation"]["x"], scene.t_bl.translation.x);
        let truck = tfs
            .iter()
            .find(|(_, m)| m["child_frame_id"] == "truck")
            .unwrap();
        assert_eq!(truck.1["translation"]["x"], 8.0);
        // The truck's boxes, one cube per part of machine.toml's model.
        let (_, tr) = &by_topic["/scene/truck"][0];
        assert_eq!(
            tr["entities"][0]["cubes"].as_array().unwrap().len(),
            scene.truck.parts().len()
        );
        // The bucket's box where the kinematics put it.
        let (_, bk) = &by_topic["/scene/bucket"][0];
        let q = scene
            .device
            .joint_angles(&Inclinations {
                boom: 0.1,
                bucket: 0.05,
                chassis_pitch: 0.0,
                chassis_roll: 0.0,
            })
            .unwrap();
        let (_, k) = scene.device.frames(&q);
        let (c, _) = scene.device.bucket_box_local();
        let centre = (k * c).translation.vector;
        let got = &bk["entities"][0]["cubes"][0]["pose"]["position"];
        assert!((got["x"].as_f64().unwrap() - centre.x).abs() < 1e-9);
        assert!((got["z"].as_f64().unwrap() - centre.z).abs() < 1e-9);

        // The summary section lists every channel and schema.
        let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
        assert_eq!(summary.channels.len(), by_topic.len());
        assert_eq!(
            summary.stats.as_ref().unwrap().message_count as usize,
            by_topic.values().map(Vec::len).sum::<usize>()
        );
    }

    #[test]
    fn without_a_machine_no_scene_and_no_transforms() {
        let dir = tempfile::tempdir().unwrap();
        let log = dir.path().join("a.lcmlog");
        write_log(&log);
        let out = dir.path().join("a.mcap");
        let re = regex::Regex::new("^(?:LIDAR_POINTS|LHD_ANGLES)$").unwrap();
        let s = export(&log, &out, false, &re, None).unwrap();
        assert_eq!(
            s.topics.keys().collect::<Vec<_>>(),
            ["/LHD_ANGLES", "/LIDAR_POINTS"]
        );
    }
}
