//! `lhd-replay import` on a ROS 2 bag this test writes (there is no ROS here): a real Ouster
//! frame as `sensor_msgs/msg/PointCloud2` (CDR, rosbag2's MCAP layout) and inclinations as
//! `std_msgs/msg/Float64` become an LCM log that `tunnel-detector --log` judges frame by frame;
//! and `lhd-replay export --mcap` of that log reads back with the same clouds.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use lcm_codec::Message;
use lhd_msgs::PointCloud;
use serde::Serialize;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn run(name: &str, args: &[&str]) -> Output {
    Command::new(lhd_system_tests::bin(name))
        .args(args)
        .current_dir(root())
        .output()
        .unwrap_or_else(|e| panic!("cannot run {name}: {e}"))
}

fn ok(o: &Output, what: &str) -> String {
    let e = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "{what}: {e}");
    String::from_utf8_lossy(&o.stdout).into_owned()
}

// The ROS 2 messages, written here independently of lhd-replay's reader.
#[derive(Serialize)]
struct Time {
    sec: i32,
    nanosec: u32,
}
#[derive(Serialize)]
struct Header {
    stamp: Time,
    frame_id: String,
}
#[derive(Serialize)]
struct PointField {
    name: String,
    offset: u32,
    datatype: u8,
    count: u32,
}
#[derive(Serialize)]
struct PointCloud2 {
    header: Header,
    height: u32,
    width: u32,
    fields: Vec<PointField>,
    is_bigendian: bool,
    point_step: u32,
    row_step: u32,
    #[serde(with = "serde_bytes")]
    data: Vec<u8>,
    is_dense: bool,
}
#[derive(Serialize)]
struct Float64 {
    data: f64,
}

fn cdr<T: Serialize>(m: &T) -> Vec<u8> {
    let mut out = vec![0, 1, 0, 0];
    out.extend(cdr_encoding::to_vec::<T, byteorder::LittleEndian>(m).unwrap());
    out
}

/// The Ouster OS-1 capture's frame, as ouster-publisher writes it.
fn ouster_frame(dir: &Path) -> PointCloud {
    let log = dir.join("ouster.lcmlog");
    let data = root().join("tests/data/ouster");
    ok(
        &run(
            "ouster-publisher",
            &[
                "--metadata",
                data.join("OS-1-32-G_v2.1.1_1024x10.json").to_str().unwrap(),
                "--pcap",
                data.join("OS-1-32-G_v2.1.1_1024x10.pcap").to_str().unwrap(),
                "--out",
                log.to_str().unwrap(),
            ],
        ),
        "ouster-publisher",
    );
    let e = lcm_log::LogReader::open(&log)
        .unwrap()
        .next()
        .unwrap()
        .unwrap();
    PointCloud::decode(&e.data).unwrap()
}

fn write_bag(path: &Path, frame: &PointCloud, frames: u32) {
    let f = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut w = mcap::WriteOptions::new().profile("ros2").create(f).unwrap();
    let pc = w
        .add_schema(
            "sensor_msgs/msg/PointCloud2",
            "ros2msg",
            b"std_msgs/Header header\n...",
        )
        .unwrap();
    let fl = w
        .add_schema("std_msgs/msg/Float64", "ros2msg", b"float64 data\n")
        .unwrap();
    let meta = BTreeMap::new();
    let points = w.add_channel(pc, "/ouster/points", "cdr", &meta).unwrap();
    let boom = w.add_channel(fl, "/lhd/boom", "cdr", &meta).unwrap();
    let bucket = w.add_channel(fl, "/lhd/bucket", "cdr", &meta).unwrap();
    let n = frame.x.len();
    let mut data = Vec::with_capacity(n * 16);
    for i in 0..n {
        for v in [frame.x[i], frame.y[i], frame.z[i], frame.intensity[i]] {
            data.extend(v.to_le_bytes());
        }
    }
    let t0: u64 = 1_765_432_100_000_000_000;
    let mut seq = 0;
    let mut put = |w: &mut mcap::Writer<_>, ch: u16, t: u64, bytes: Vec<u8>| {
        seq += 1;
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: ch,
                sequence: seq,
                log_time: t,
                publish_time: t,
            },
            &bytes,
        )
        .unwrap();
    };
    // Angles at 50 Hz from before the first frame, frames at 10 Hz.
    for k in 0..(frames * 5 + 5) {
        let t = t0 + u64::from(k) * 20_000_000;
        put(&mut w, boom, t, cdr(&Float64 { data: 0.1 }));
        put(&mut w, bucket, t + 1000, cdr(&Float64 { data: 0.05 }));
        if k >= 5 && k % 5 == 0 {
            let s = t / 1_000_000_000;
            let msg = PointCloud2 {
                header: Header {
                    stamp: Time {
                        sec: s as i32,
                        nanosec: (t - s * 1_000_000_000) as u32,
                    },
                    frame_id: "os_sensor".into(),
                },
                height: 1,
                width: n as u32,
                fields: ["x", "y", "z", "intensity"]
                    .iter()
                    .enumerate()
                    .map(|(j, name)| PointField {
                        name: (*name).into(),
                        offset: 4 * j as u32,
                        datatype: 7,
                        count: 1,
                    })
                    .collect(),
                is_bigendian: false,
                point_step: 16,
                row_step: 16 * n as u32,
                data: data.clone(),
                is_dense: true,
            };
            put(&mut w, points, t + 2000, cdr(&msg));
        }
    }
    w.finish().unwrap();
}

#[test]
fn a_ros2_bag_becomes_a_log_the_tunnel_detector_judges() {
    let dir = tempfile::tempdir().unwrap();
    let frame = ouster_frame(dir.path());
    assert_eq!(frame.num_points, 27310);
    let bag = dir.path().join("run.mcap");
    write_bag(&bag, &frame, 3);
    let log = dir.path().join("run.lcmlog");
    let out = run(
        "lhd-replay",
        &[
            "import",
            bag.to_str().unwrap(),
            log.to_str().unwrap(),
            "--set",
            "angles.boom_topic=/lhd/boom",
            "--set",
            "angles.bucket_topic=/lhd/bucket",
        ],
    );
    let text = ok(&out, "lhd-replay import");
    assert!(
        text.contains("/ouster/points: 3 clouds (81930 points, 0 NaN points dropped)"),
        "{text}"
    );
    assert!(text.contains("39 angle samples"), "{text}");
    // The clouds are the frame, point for point.
    let mut clouds = Vec::new();
    for e in lcm_log::LogReader::open(&log).unwrap() {
        let e = e.unwrap();
        if e.channel == "LIDAR_POINTS" {
            clouds.push(PointCloud::decode(&e.data).unwrap());
        }
    }
    assert_eq!(clouds.len(), 3);
    assert_eq!(clouds[2].x, frame.x);
    assert_eq!(clouds[2].intensity, frame.intensity);
    assert_eq!(clouds[1].utime - clouds[0].utime, 100_000);

    let judged = run(
        "tunnel-detector",
        &["--log", log.to_str().unwrap(), "--json"],
    );
    let stdout = ok(&judged, "tunnel-detector --log");
    let lines: Vec<serde_json::Value> = stdout
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 3, "every frame judged");
    for l in &lines {
        assert_eq!(l["counts"]["raw"], 27310);
        // The angles arrived: whatever it decides, it is not for want of inclinometers.
        assert_ne!(l["fault_reason"], "no inclination samples", "{l}");
    }

    // And out again for Foxglove.
    let mcap_out = dir.path().join("run_foxglove.mcap");
    let text = ok(
        &run(
            "lhd-replay",
            &[
                "export",
                log.to_str().unwrap(),
                "--mcap",
                mcap_out.to_str().unwrap(),
            ],
        ),
        "lhd-replay export --mcap",
    );
    assert!(text.contains("/LIDAR_POINTS: 3 messages"), "{text}");
    assert!(text.contains("/LHD_ANGLES: 39 messages"), "{text}");
    assert!(text.contains("/scene/bucket: 39 messages"), "{text}");
    let bytes = std::fs::read(&mcap_out).unwrap();
    let n = mcap::MessageStream::new(&bytes)
        .unwrap()
        .filter(|m| m.as_ref().unwrap().channel.topic == "/LIDAR_POINTS")
        .count();
    assert_eq!(n, 3);
}
