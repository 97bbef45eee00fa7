//! Several simulated LiDARs on the wire: every sensor streamed on its own channel with its own id,
//! rate and clock offset, and the one-LiDAR feed as it was.

use std::path::Path;

use lcm_codec::Message;
use lhd_msgs::PointCloud;
use lhd_msgs::channels::LIDAR_POINTS;
use lhd_sim::{Scenario, ScenarioFile, SimConfig, Simulation, Timeline};
use lhd_sim_wire::{Event, Feed, LidarStream, Streams, Transport, messages};

const START: i64 = 1_700_000_000_000_000;

/// `config/sim.toml` with `extra` LiDAR tables (`[[lidars]]`).
fn config(extra: &str) -> SimConfig {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/sim.toml");
    let text = std::fs::read_to_string(&p).expect("config/sim.toml");
    toml::from_str(&format!("{text}\n{extra}")).expect("a valid simulator configuration")
}

/// A second sensor on the front frame's left corner, at 20 Hz on a coarse grid, its clock 3 ms
/// late.
const LEFT: &str = "[[lidars]]\nid = \"left\"\nchannel = \"LIDAR_POINTS_LEFT\"\n\
    position = [0.4, 1.4, 2.1]\nrpy = [0.0, 0.25, 0.35]\nclock_offset_s = 0.003\nrate_hz = 20.0\n\
    azimuth_resolution_deg = 2.0\nelevation_resolution_deg = 2.0\n";

fn simulation(cfg: SimConfig) -> Simulation {
    let file: ScenarioFile = toml::from_str(
        "name = \"short\"\n[[keyframes]]\nt = 0.0\nx = -1.0\nq1 = 0.1\n[[keyframes]]\nt = 0.3\nx = -0.7\nq1 = 0.3\n",
    )
    .expect("scenario");
    let sc = Scenario::new(file, cfg.scene.truck_pose).expect("scenario");
    Simulation::new(cfg, sc, 5).expect("simulation")
}

fn clouds_only() -> Streams {
    Streams {
        clouds: true,
        cloud_window: None,
        angles: true,
        poses: false,
        truth: false,
    }
}

fn transport() -> Transport {
    Transport {
        lidar_delay: 0.002,
        angle_delay: 0.0002,
        ..Transport::ideal()
    }
}

fn feed(sim: &Simulation, transport: Transport) -> Vec<Event<'_>> {
    let tl = Timeline::new(START, sim.duration(), false);
    Feed::new(sim, tl, clouds_only(), transport, 100_000)
        .expect("feed")
        .collect()
}

#[test]
fn every_lidar_is_fed_on_its_channel_with_its_id_rate_and_clock() {
    let sim = simulation(config(LEFT));
    let ev = feed(&sim, transport());
    let on = |ch: &str| -> Vec<(&Event<'_>, PointCloud)> {
        ev.iter()
            .filter(|e| e.channel == ch)
            .map(|e| (e, PointCloud::decode(&e.data).expect("a cloud")))
            .collect()
    };
    let first = on(LIDAR_POINTS);
    let left = on("LIDAR_POINTS_LEFT");
    // 0.3 s, both ends included: 4 scans at 10 Hz, 7 at 20 Hz.
    assert_eq!((first.len(), left.len()), (4, 7));
    for (scans, id, period, offset) in [
        (&first, "lidar", 100_000, 0),
        (&left, "left", 50_000, 3_000),
    ] {
        for (k, (e, m)) in scans.iter().enumerate() {
            let instant = START + k as i64 * period;
            assert_eq!(m.frame, id);
            assert_eq!(m.seq, k as i64);
            // Stamped with the instant plus the sensor's clock offset, sent at the instant.
            assert_eq!((m.utime, e.stamp), (instant + offset, instant + offset));
            assert_eq!(e.arrival, instant + 2_000, "{id} scan {k}");
            assert!(m.num_points > 0);
        }
    }
    // In order of arrival; at a shared instant the first sensor's scan first.
    assert!(ev.windows(2).all(|w| w[0].arrival <= w[1].arrival));
    let at_start: Vec<&str> = ev
        .iter()
        .filter(|e| e.arrival == START + 2_000)
        .map(|e| e.channel)
        .collect();
    assert_eq!(at_start, [LIDAR_POINTS, "LIDAR_POINTS_LEFT"]);
    // The messages are lidar-publisher's: `LidarStream::scan` of each instant.
    let streams = LidarStream::all(&sim);
    let tl = Timeline::new(START, sim.duration(), false);
    for (e, m) in &left {
        let instant = e.stamp - 3_000;
        let want = streams[1].scan(&sim, tl.scenario_time(instant), instant, m.seq, false);
        assert_eq!(e.data, want.encode().expect("encodes"));
    }
}

#[test]
fn a_second_lidar_leaves_the_first_ones_stream_as_it_was() {
    let one = simulation(config(""));
    let two = simulation(config(LEFT));
    let a = feed(&one, transport());
    let b = feed(&two, transport());
    let first = |ev: &[Event<'_>]| -> Vec<(i64, i64, Vec<u8>)> {
        ev.iter()
            .filter(|e| e.channel == LIDAR_POINTS)
            .map(|e| (e.stamp, e.arrival, e.data.clone()))
            .collect()
    };
    assert_eq!(first(&a), first(&b));
    assert!(!first(&a).is_empty());
}

#[test]
fn the_one_lidar_feed_is_the_first_sensors_scans_on_lidar_points() {
    let sim = simulation(config(""));
    let tl = Timeline::new(START, sim.duration(), false);
    let jittered = Transport {
        jitter: 0.0008,
        seed: 11,
        ..transport()
    };
    let ev = feed(&sim, jittered);
    let clouds: Vec<&Event<'_>> = ev.iter().filter(|e| e.channel != "LHD_ANGLES").collect();
    assert_eq!(clouds.len(), 4);
    for (k, e) in clouds.iter().enumerate() {
        let stamp = START + k as i64 * 100_000;
        // As the feed built them before there were several LiDARs.
        let frame = sim.lidar_frame_keyed(tl.scenario_time(stamp), stamp);
        let m = messages::scan(&frame, messages::LIDAR_ID, stamp, k as i64, false);
        assert_eq!(
            (e.channel, e.stamp, &e.data),
            (LIDAR_POINTS, stamp, &m.encode().expect("encodes"))
        );
        assert!((2_000..=2_800).contains(&(e.arrival - stamp)));
    }
    // The same seed, the same jitter: the run is reproducible.
    assert_eq!(ev, feed(&sim, jittered));
}
