//! `lhd-replay import BAG.mcap OUT.lcmlog`: a ROS 2 bag (rosbag2's MCAP storage, CDR
//! messages) as an LCM log the detectors judge offline (`tunnel-detector --log OUT.lcmlog`).
//!
//! `config/ros2-import.toml` maps the topics: one `sensor_msgs/msg/PointCloud2` topic to
//! `point_cloud_t` (NaN points dropped and counted, intensity from a named field), and up to
//! four `std_msgs/msg/Float64`/`Float32` topics to `inclination_t`. Other topics are counted and
//! left out. The bag is read into memory (split very long recordings with `ros2 bag`); a bag
//! cut off mid-recording is imported up to its last readable message and says so.

use lhd_app::exit::{Exit, UsageContext};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use lcm_codec::Message;
use lhd_app::cli::CommonArgs;
use lhd_msgs::{Inclination, PointCloud};
use serde::Deserialize;

use crate::ros2::{self, Float32, Float64, PointCloud2};

const POINT_CLOUD2: &str = "sensor_msgs/msg/PointCloud2";
const FLOAT64: &str = "std_msgs/msg/Float64";
const FLOAT32: &str = "std_msgs/msg/Float32";

#[derive(Debug, clap::Args)]
pub struct ImportArgs {
    /// The bag: an `.mcap` file of rosbag2 (CDR messages).
    bag: PathBuf,
    /// The LCM log to write.
    out: PathBuf,
    /// Replace OUT if it exists.
    #[arg(long)]
    overwrite: bool,
    /// `--config FILE` (default: config/ros2-import.toml) and `--set key=value`.
    #[command(flatten)]
    common: CommonArgs,
}

/// `config/ros2-import.toml`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImportConfig {
    /// `[points]`.
    pub points: PointsConfig,
    /// `[angles]`.
    pub angles: AnglesConfig,
}

/// `[points]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PointsConfig {
    pub topic: String,
    pub channel: String,
    pub sensor_id: String,
    pub intensity_field: String,
    pub stamp: Stamp,
}

/// `points.stamp`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Stamp {
    Header,
    Log,
}

/// `[angles]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AnglesConfig {
    pub channel: String,
    pub boom_topic: String,
    pub bucket_topic: String,
    pub chassis_pitch_topic: String,
    pub chassis_roll_topic: String,
    pub unit: Unit,
    pub chassis_pitch: f64,
    pub chassis_roll: f64,
}

/// `angles.unit`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Unit {
    Rad,
    Deg,
}

/// What an import did.
#[derive(Debug, Default)]
pub struct Summary {
    /// The PointCloud2 topic imported.
    pub points_topic: String,
    /// Clouds written.
    pub clouds: u64,
    /// Points written, over all clouds.
    pub points: u64,
    /// Points dropped for a NaN or infinite coordinate.
    pub nan_points: u64,
    /// Inclination samples written.
    pub angle_samples: u64,
    /// Messages of mapped topics that did not decode, per topic.
    pub undecodable: BTreeMap<String, u64>,
    /// Messages of other topics, per topic.
    pub skipped: BTreeMap<String, u64>,
    /// The bag ended in damage (read up to there).
    pub damaged: Option<String>,
}

/// The four angle roles.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Angle {
    Boom,
    Bucket,
    Pitch,
    Roll,
}

/// Topic -> (schema name, message encoding) of every message's channel.
fn channels(bag: &[u8]) -> Result<BTreeMap<String, (String, String)>> {
    let mut out = BTreeMap::new();
    if let Ok(Some(s)) = mcap::Summary::read(bag) {
        for c in s.channels.values() {
            let schema = c.schema.as_ref().map_or(String::new(), |s| s.name.clone());
            out.insert(c.topic.clone(), (schema, c.message_encoding.clone()));
        }
        return Ok(out);
    }
    // No summary (a bag cut off while recording): look at the messages.
    for m in mcap::MessageStream::new(bag).context("not an MCAP file")? {
        let Ok(m) = m else { break };
        out.entry(m.channel.topic.clone()).or_insert_with(|| {
            let schema = m
                .channel
                .schema
                .as_ref()
                .map_or(String::new(), |s| s.name.clone());
            (schema, m.channel.message_encoding.clone())
        });
    }
    Ok(out)
}

fn nanos_to_us(ns: u64) -> i64 {
    i64::try_from(ns / 1000).unwrap_or(i64::MAX)
}

/// Imports `bag` (the file's bytes) into the log `out`.
pub fn import(bag: &[u8], cfg: &ImportConfig, out: &Path, overwrite: bool) -> Result<Summary> {
    let topics = channels(bag)?;
    let points_topic = if cfg.points.topic.is_empty() {
        let clouds: Vec<&String> = topics
            .iter()
            .filter(|(_, (s, _))| s == POINT_CLOUD2)
            .map(|(t, _)| t)
            .collect();
        match clouds.as_slice() {
            [one] => (*one).clone(),
            [] => bail!(
                "the bag has no {POINT_CLOUD2} topic (topics: {:?})",
                topics.keys().collect::<Vec<_>>()
            ),
            many => bail!(
                "the bag has several {POINT_CLOUD2} topics {many:?}: choose one with --set points.topic=TOPIC"
            ),
        }
    } else {
        cfg.points.topic.clone()
    };
    let check = |topic: &str, want: &[&str]| -> Result<()> {
        match topics.get(topic) {
            None => bail!(
                "topic {topic} is not in the bag (topics: {:?})",
                topics.keys().collect::<Vec<_>>()
            ),
            Some((schema, enc)) if !want.contains(&schema.as_str()) || enc != "cdr" => bail!(
                "topic {topic} is {schema} in {enc} encoding, {} in cdr expected",
                want.join(" or ")
            ),
            Some(_) => Ok(()),
        }
    };
    check(&points_topic, &[POINT_CLOUD2])?;
    let a = &cfg.angles;
    let mut angle_topics: BTreeMap<String, Angle> = BTreeMap::new();
    for (topic, role) in [
        (&a.boom_topic, Angle::Boom),
        (&a.bucket_topic, Angle::Bucket),
        (&a.chassis_pitch_topic, Angle::Pitch),
        (&a.chassis_roll_topic, Angle::Roll),
    ] {
        if !topic.is_empty() {
            check(topic, &[FLOAT64, FLOAT32])?;
            angle_topics.insert(topic.clone(), role);
        }
    }
    let scale = match a.unit {
        Unit::Rad => 1.0,
        Unit::Deg => std::f64::consts::PI / 180.0,
    };
    let mut log = lcm_log::LogWriter::create(out, overwrite)
        .with_context(|| format!("cannot create {}", out.display()))?;
    let mut s = Summary {
        points_topic: points_topic.clone(),
        ..Summary::default()
    };
    let mut latest: [Option<f64>; 4] = [None, None, Some(a.chassis_pitch), Some(a.chassis_roll)];
    let mut angle_seq = 0i64;
    for m in mcap::MessageStream::new(bag).context("not an MCAP file")? {
        let m = match m {
            Ok(m) => m,
            Err(e) => {
                s.damaged = Some(e.to_string());
                break;
            }
        };
        let topic = &m.channel.topic;
        let log_us = nanos_to_us(m.log_time);
        if *topic == points_topic {
            let converted = ros2::decode::<PointCloud2>(&m.data).and_then(|c| {
                let p = c.points(Some(&cfg.points.intensity_field))?;
                Ok((c.header, p))
            });
            let (header, p) = match converted {
                Ok(v) => v,
                Err(e) => {
                    tracing::warn!("{topic} message {}: {e}", m.sequence);
                    *s.undecodable.entry(topic.clone()).or_default() += 1;
                    continue;
                }
            };
            let utime = match cfg.points.stamp {
                Stamp::Header => {
                    i64::from(header.stamp.sec) * 1_000_000 + i64::from(header.stamp.nanosec / 1000)
                }
                Stamp::Log => log_us,
            };
            let n = p.xyz.len();
            let msg = PointCloud {
                utime,
                seq: s.clouds as i64,
                frame: cfg.points.sensor_id.clone(),
                num_points: n as i32,
                x: p.xyz.iter().map(|q| q[0]).collect(),
                y: p.xyz.iter().map(|q| q[1]).collect(),
                z: p.xyz.iter().map(|q| q[2]).collect(),
                num_intensity: p.intensity.len() as i32,
                intensity: p.intensity,
                ..PointCloud::default()
            };
            log.write(utime, &cfg.points.channel, &msg.encode()?)
                .with_context(|| format!("writing {}", out.display()))?;
            s.clouds += 1;
            s.points += n as u64;
            s.nan_points += p.dropped as u64;
        } else if let Some(&role) = angle_topics.get(topic) {
            let schema = m.channel.schema.as_ref().map_or("", |s| s.name.as_str());
            let v = if schema == FLOAT32 {
                ros2::decode::<Float32>(&m.data).map(|f| f64::from(f.data))
            } else {
                ros2::decode::<Float64>(&m.data).map(|f| f.data)
            };
            let v = match v {
                Ok(v) => v * scale,
                Err(e) => {
                    tracing::warn!("{topic} message {}: {e}", m.sequence);
                    *s.undecodable.entry(topic.clone()).or_default() += 1;
                    continue;
                }
            };
            let k = role as usize;
            latest[k] = Some(v);
            if matches!(role, Angle::Boom | Angle::Bucket)
                && let [Some(boom), Some(bucket), Some(pitch), Some(roll)] = latest
            {
                let msg = Inclination {
                    utime: log_us,
                    seq: angle_seq,
                    boom_inclination: boom,
                    bucket_inclination: bucket,
                    chassis_pitch: pitch,
                    chassis_roll: roll,
                    boom_status: Inclination::STATUS_OK,
                    bucket_status: Inclination::STATUS_OK,
                    chassis_status: Inclination::STATUS_OK,
                };
                log.write(log_us, &a.channel, &msg.encode()?)
                    .with_context(|| format!("writing {}", out.display()))?;
                angle_seq += 1;
                s.angle_samples += 1;
            }
        } else {
            *s.skipped.entry(topic.clone()).or_default() += 1;
        }
    }
    log.sync()
        .with_context(|| format!("writing {}", out.display()))?;
    Ok(s)
}

pub fn run(a: ImportArgs) -> Result<Exit> {
    let (cfg, _): (ImportConfig, PathBuf) = a.common.load_config("ros2-import.toml")?;
    let bag = std::fs::read(&a.bag)
        .with_context(|| format!("cannot read {}", a.bag.display()))
        .usage()?;
    let s = import(&bag, &cfg, &a.out, a.overwrite)
        .with_context(|| format!("importing {}", a.bag.display()))?;
    println!(
        "{}: {} clouds ({} points, {} NaN points dropped) -> {}",
        s.points_topic, s.clouds, s.points, s.nan_points, cfg.points.channel
    );
    println!(
        "{} angle samples -> {}",
        s.angle_samples, cfg.angles.channel
    );
    for (t, n) in &s.skipped {
        println!("{t}: {n} messages of an unmapped topic skipped");
    }
    for (t, n) in &s.undecodable {
        println!("{t}: {n} undecodable messages skipped");
    }
    if let Some(e) = &s.damaged {
        println!("the bag is damaged and was read up to: {e}");
    }
    println!("wrote {}", a.out.display());
    // A damaged bag or messages that could not be read are a failure of the import (1).
    Ok(Exit::failure_if(
        !s.undecodable.is_empty() || s.damaged.is_some() || s.clouds == 0,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ros2::{Header, PointField, Time};

    fn config(overrides: &[&str]) -> ImportConfig {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/ros2-import.toml");
        let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
        lhd_app::config::load(&p, &o).unwrap()
    }

    fn cloud(k: u32, with_nan: bool) -> PointCloud2 {
        let mut data = Vec::new();
        for i in 0..4u32 {
            let x = if with_nan && i == 2 {
                f32::NAN
            } else {
                k as f32 + i as f32
            };
            for v in [x, -(i as f32), 0.5] {
                data.extend(v.to_le_bytes());
            }
            data.extend((i as f32 * 10.0).to_le_bytes());
        }
        PointCloud2 {
            header: Header {
                stamp: Time {
                    sec: 1_700_000_000 + k as i32,
                    nanosec: 250_000_000,
                },
                frame_id: "os_sensor".into(),
            },
            height: 2,
            width: 2,
            fields: ["x", "y", "z", "intensity"]
                .iter()
                .enumerate()
                .map(|(j, n)| PointField {
                    name: (*n).into(),
                    offset: 4 * j as u32,
                    datatype: 7,
                    count: 1,
                })
                .collect(),
            is_bigendian: false,
            point_step: 16,
            row_step: 32,
            data,
            is_dense: !with_nan,
        }
    }

    /// A rosbag2-like MCAP: clouds on /points, angles in degrees on /boom and /bucket (Float64)
    /// and /pitch (Float32), /tf_static in another encoding, one truncated cloud.
    fn bag(path: &Path, second_cloud_topic: bool) {
        let f = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
        // Small chunks, as a long recording has many: a cut-off file keeps its first ones.
        let mut w = mcap::WriteOptions::new()
            .profile("ros2")
            .chunk_size(Some(256))
            .create(f)
            .unwrap();
        let pc = w
            .add_schema(POINT_CLOUD2, "ros2msg", ros2::POINT_CLOUD2_MSG.as_bytes())
            .unwrap();
        let f64s = w.add_schema(FLOAT64, "ros2msg", b"float64 data\n").unwrap();
        let f32s = w.add_schema(FLOAT32, "ros2msg", b"float32 data\n").unwrap();
        let tfs = w
            .add_schema("tf2_msgs/msg/TFMessage", "ros2msg", b"...")
            .unwrap();
        let meta = BTreeMap::new();
        let points = w.add_channel(pc, "/points", "cdr", &meta).unwrap();
        let boom = w.add_channel(f64s, "/boom", "cdr", &meta).unwrap();
        let bucket = w.add_channel(f64s, "/bucket", "cdr", &meta).unwrap();
        let pitch = w.add_channel(f32s, "/pitch", "cdr", &meta).unwrap();
        let tf = w.add_channel(tfs, "/tf_static", "cdr", &meta).unwrap();
        let other =
            second_cloud_topic.then(|| w.add_channel(pc, "/other_points", "cdr", &meta).unwrap());
        let mut seq = 0;
        let mut put = |w: &mut mcap::Writer<_>, ch: u16, t_ms: u64, data: &[u8]| {
            seq += 1;
            w.write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: ch,
                    sequence: seq,
                    log_time: t_ms * 1_000_000,
                    publish_time: t_ms * 1_000_000,
                },
                data,
            )
            .unwrap();
        };
        put(&mut w, tf, 0, &[0, 1, 0, 0, 9]);
        put(
            &mut w,
            pitch,
            1,
            &ros2::encode(&Float32 { data: 2.0 }).unwrap(),
        );
        for k in 0..3u32 {
            let t = 10 + 100 * u64::from(k);
            put(
                &mut w,
                boom,
                t,
                &ros2::encode(&Float64 {
                    data: 10.0 + f64::from(k),
                })
                .unwrap(),
            );
            put(
                &mut w,
                bucket,
                t + 1,
                &ros2::encode(&Float64 { data: -5.0 }).unwrap(),
            );
            put(
                &mut w,
                points,
                t + 2,
                &ros2::encode(&cloud(k, k == 1)).unwrap(),
            );
        }
        let mut cut = ros2::encode(&cloud(9, false)).unwrap();
        cut.truncate(40);
        put(&mut w, points, 400, &cut);
        if let Some(o) = other {
            put(&mut w, o, 401, &ros2::encode(&cloud(0, false)).unwrap());
        }
        w.finish().unwrap();
    }

    fn events(path: &Path) -> Vec<lcm_log::Event> {
        lcm_log::LogReader::open(path)
            .unwrap()
            .map(|e| e.unwrap())
            .collect()
    }

    #[test]
    fn a_bag_becomes_clouds_and_angles() {
        let dir = tempfile::tempdir().unwrap();
        let bagp = dir.path().join("b.mcap");
        bag(&bagp, false);
        let out = dir.path().join("b.lcmlog");
        let cfg = config(&[
            "angles.boom_topic=/boom",
            "angles.bucket_topic=/bucket",
            "angles.chassis_pitch_topic=/pitch",
            "angles.unit=deg",
        ]);
        let s = import(&std::fs::read(&bagp).unwrap(), &cfg, &out, false).unwrap();
        assert_eq!(s.points_topic, "/points");
        assert_eq!((s.clouds, s.points, s.nan_points), (3, 11, 1));
        assert_eq!(s.undecodable.get("/points"), Some(&1));
        assert_eq!(s.skipped.get("/tf_static"), Some(&1));
        // Boom then bucket: the first sample needs both, so 1 + 2 + 2.
        assert_eq!(s.angle_samples, 5);
        assert!(s.damaged.is_none());
        let ev = events(&out);
        let clouds: Vec<PointCloud> = ev
            .iter()
            .filter(|e| e.channel == "LIDAR_POINTS")
            .map(|e| PointCloud::decode(&e.data).unwrap())
            .collect();
        assert_eq!(clouds.len(), 3);
        let c = &clouds[1];
        assert_eq!(c.frame, "lidar");
        assert_eq!(c.utime, 1_700_000_001_250_000);
        assert_eq!(c.x, vec![1.0, 2.0, 4.0]);
        assert_eq!(c.intensity, vec![0.0, 10.0, 30.0]);
        assert_eq!(clouds[0].seq, 0);
        assert_eq!(clouds[2].seq, 2);
        let angles: Vec<Inclination> = ev
            .iter()
            .filter(|e| e.channel == "LHD_ANGLES")
            .map(|e| Inclination::decode(&e.data).unwrap())
            .collect();
        let a = &angles[0];
        assert!((a.boom_inclination - 10f64.to_radians()).abs() < 1e-12);
        assert!((a.bucket_inclination + 5f64.to_radians()).abs() < 1e-12);
        assert!((a.chassis_pitch - 2f64.to_radians()).abs() < 1e-7);
        assert_eq!(a.chassis_roll, 0.0);
        assert_eq!(a.utime, 11_000);
        // Stamped with the bag's log time instead.
        let out2 = dir.path().join("c.lcmlog");
        let cfg = config(&[
            "points.stamp=log",
            "points.intensity_field=",
            "points.sensor_id=lidar_left",
        ]);
        import(&std::fs::read(&bagp).unwrap(), &cfg, &out2, false).unwrap();
        let c = PointCloud::decode(&events(&out2)[0].data).unwrap();
        assert_eq!(
            (c.utime, c.num_intensity, c.frame.as_str()),
            (12_000, 0, "lidar_left")
        );
    }

    #[test]
    fn ambiguous_missing_and_mistyped_topics_are_errors() {
        let dir = tempfile::tempdir().unwrap();
        let bagp = dir.path().join("b.mcap");
        bag(&bagp, true);
        let bytes = std::fs::read(&bagp).unwrap();
        let out = dir.path().join("x.lcmlog");
        let e = import(&bytes, &config(&[]), &out, true)
            .unwrap_err()
            .to_string();
        assert!(e.contains("several") && e.contains("/other_points"), "{e}");
        let e = import(&bytes, &config(&["points.topic=/nope"]), &out, true)
            .unwrap_err()
            .to_string();
        assert!(e.contains("/nope") && e.contains("/points"), "{e}");
        let e = import(&bytes, &config(&["points.topic=/boom"]), &out, true)
            .unwrap_err()
            .to_string();
        assert!(e.contains("std_msgs/msg/Float64"), "{e}");
        let e = import(
            &bytes,
            &config(&["points.topic=/points", "angles.boom_topic=/points"]),
            &out,
            true,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("PointCloud2"), "{e}");
        assert!(import(b"not an mcap file", &config(&[]), &out, true).is_err());
    }

    #[test]
    fn a_cut_off_bag_is_read_up_to_the_damage() {
        let dir = tempfile::tempdir().unwrap();
        let bagp = dir.path().join("b.mcap");
        bag(&bagp, false);
        let bytes = std::fs::read(&bagp).unwrap();
        // Without its summary and end: the recorder was killed.
        let cut = &bytes[..bytes.len() * 2 / 3];
        let out = dir.path().join("x.lcmlog");
        let s = import(cut, &config(&["points.topic=/points"]), &out, true).unwrap();
        assert!(s.damaged.is_some());
        assert!(s.clouds <= 3);
    }
}
