//! The tunnel detector's driver: messages in, statuses out, through a [`TunnelSession`].

use anyhow::{Context, Result};
use lcm_codec::Message;
use lhd_detection::Stream;
use lhd_detection::session::{TunnelSession, TunnelVerdict};
use lhd_kinematics::MachineConfig;
use lhd_msgs::{CollisionStatus, Inclination, PointCloud};

use super::files::TunnelFile;
use super::wire;

/// A verdict and the status that says it.
#[derive(Debug, Clone)]
pub struct TunnelJudged {
    /// What the session decided.
    pub verdict: TunnelVerdict,
    /// The `collision_status_t` to publish (its `utime` is when the verdict was ready; a live
    /// program stamps it again when it publishes).
    pub status: CollisionStatus,
}

/// The tunnel detector between the bus and its session.
#[derive(Debug, Clone)]
pub struct TunnelDriver {
    session: TunnelSession,
    points: Vec<String>,
    angles: String,
    seq: i64,
}

impl TunnelDriver {
    /// The driver of `file` with the machine description `machine`.
    pub fn new(file: &TunnelFile, machine: &MachineConfig) -> Result<Self> {
        let session = TunnelSession::new(&file.session(), machine)
            .context("invalid tunnel detector configuration")?;
        Ok(TunnelDriver {
            session,
            points: file.channels.points.names().to_vec(),
            angles: file.channels.angles.clone(),
            seq: 0,
        })
    }

    /// The channels to subscribe to: every point-cloud channel, then the inclinometers'.
    pub fn inputs(&self) -> Vec<String> {
        let mut c = self.points.clone();
        if self.session.needs_angles() {
            c.push(self.angles.clone());
        }
        c
    }

    /// One message received at `now` (microseconds) on `channel`: a cloud on any of the
    /// point-cloud channels, a sample on the inclinometers'; other channels are ignored.
    pub fn message(&mut self, channel: &str, data: &[u8], now: i64) -> Vec<TunnelJudged> {
        let verdicts = if self.points.iter().any(|p| p == channel) {
            match PointCloud::decode(data) {
                Ok(m) => self.session.cloud(wire::cloud(m), now),
                Err(e) => self.session.undecodable(Stream::Clouds, e.to_string(), now),
            }
        } else if channel == self.angles && self.session.needs_angles() {
            match Inclination::decode(data) {
                Ok(m) => self.session.angles(wire::angle_sample(&m), now),
                Err(e) => self.session.undecodable(Stream::Angles, e.to_string(), now),
            }
        } else {
            Vec::new()
        };
        self.statuses(verdicts)
    }

    /// The watchdogs at `now` (call at the latest at [`TunnelDriver::next_deadline`]).
    pub fn poll(&mut self, now: i64) -> Vec<TunnelJudged> {
        let v = self.session.poll(now);
        self.statuses(v)
    }

    /// Judges a frame still waiting for inclinations (the end of a log).
    pub fn flush(&mut self, now: i64) -> Vec<TunnelJudged> {
        let v = self.session.flush(now);
        self.statuses(v)
    }

    /// When [`TunnelDriver::poll`] has work next.
    pub fn next_deadline(&self) -> Option<i64> {
        self.session.next_deadline()
    }

    /// The session.
    pub fn session(&self) -> &TunnelSession {
        &self.session
    }

    fn statuses(&mut self, verdicts: Vec<TunnelVerdict>) -> Vec<TunnelJudged> {
        let th = self.session.detector().config().thresholds;
        verdicts
            .into_iter()
            .map(|verdict| {
                self.seq += 1;
                let status = wire::tunnel_status(&verdict, th, self.seq);
                TunnelJudged { verdict, status }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use lhd_detection::FaultReason;

    use super::*;
    use crate::detectors::{DetectorConfig, load_detector};

    const T0: i64 = 1_700_000_000_000_000;

    /// The shipped files with `sets`, in paper mode (a frame is judged when it arrives).
    fn driver(sets: &[&str]) -> TunnelDriver {
        let mut sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        sets.push("tunnel.mode=paper".into());
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/tunnel-detector.toml");
        let cfg: DetectorConfig<TunnelFile> = load_detector(&path, &sets, None).unwrap();
        TunnelDriver::new(&cfg.file, &cfg.machine).unwrap()
    }

    /// A small cloud of `sensor` stamped `utime`: a wall 2 m ahead of it.
    fn cloud(sensor: &str, utime: i64, seq: i64) -> Vec<u8> {
        let mut m = PointCloud {
            utime,
            seq,
            frame: sensor.into(),
            ..PointCloud::default()
        };
        for i in 0..200 {
            m.x.push(2.0);
            m.y.push((i % 20) as f32 * 0.1 - 1.0);
            m.z.push((i / 20) as f32 * 0.1 - 0.5);
        }
        m.num_points = m.x.len() as i32;
        m.encode().unwrap()
    }

    const TWO: [&str; 2] = [
        "channels.points=[\"LIDAR_POINTS\", \"LIDAR_POINTS_LEFT\"]",
        "machine.lidars=[{ id = \"lidar\", position = [-2.0, 0.0, 2.6], rpy = [0.0, 0.0, 0.0] }, \
         { id = \"left\", position = [0.4, 1.4, 2.1], rpy = [0.0, 0.25, 0.35], clock_offset = -0.003 }]",
    ];

    #[test]
    fn clouds_on_every_configured_channel_are_judged_in_their_own_mount() {
        let mut d = driver(&TWO);
        assert_eq!(d.inputs(), ["LIDAR_POINTS", "LIDAR_POINTS_LEFT"]);
        let a = d.message("LIDAR_POINTS", &cloud("lidar", T0, 0), T0 + 1_000);
        // The left sensor's clock is 3 ms late: machine.toml's clock_offset brings it back.
        let b = d.message(
            "LIDAR_POINTS_LEFT",
            &cloud("left", T0 + 3_000, 0),
            T0 + 1_200,
        );
        for (v, sensor) in [(&a, "lidar"), (&b, "left")] {
            assert_eq!(v.len(), 1, "{sensor}: {v:?}");
            let v = &v[0].verdict;
            assert_eq!((v.sensor.as_str(), v.source_utime), (sensor, T0));
            assert!(
                !matches!(v.result.fault, Some(FaultReason::UnknownLidar { .. })),
                "{sensor}: {:?}",
                v.result.fault
            );
        }
        // A channel that is not configured is not listened to.
        assert!(
            d.message(
                "LIDAR_POINTS_RIGHT",
                &cloud("left", T0 + 103_000, 1),
                T0 + 100_000
            )
            .is_empty()
        );
        // A configured channel carrying a sensor the machine does not have: FAULT.
        let c = d.message(
            "LIDAR_POINTS_LEFT",
            &cloud("right", T0 + 100_000, 0),
            T0 + 100_500,
        );
        assert_eq!(c.len(), 1);
        assert_eq!(c[0].status.state, lhd_detection::State::Fault.as_i8());
        assert_eq!(
            c[0].verdict.result.fault,
            Some(FaultReason::UnknownLidar {
                sensor: "right".into()
            })
        );
    }

    #[test]
    fn one_channel_is_still_a_string_and_the_inputs_follow_the_mode() {
        let one = driver(&[]);
        assert_eq!(one.inputs(), ["LIDAR_POINTS"]);
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/tunnel-detector.toml");
        let two: Vec<String> = TWO.iter().map(|s| s.to_string()).collect();
        let kin: DetectorConfig<TunnelFile> = load_detector(&path, &two, None).unwrap();
        let kin = TunnelDriver::new(&kin.file, &kin.machine).unwrap();
        assert_eq!(
            kin.inputs(),
            ["LIDAR_POINTS", "LIDAR_POINTS_LEFT", "LHD_ANGLES"]
        );
        for bad in [
            "channels.points=[]",
            "channels.points=[\"A\", \"A\"]",
            "channels.points=[\"\"]",
            "channels.points=3",
        ] {
            let e = load_detector::<TunnelFile>(&path, &[bad.into()], None)
                .map(|_| ())
                .expect_err(bad);
            assert!(format!("{e:#}").contains("channels"), "{bad}: {e:#}");
        }
    }
}
