//! The one packet path of live and replayed packets: payload -> frame assembler ->
//! `point_cloud_t` -> LCM or a log file, with the counters and the heartbeat.

use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use lhd_app::heartbeat::{Health, Heartbeat};
use lhd_app::rate::RateMeter;
use lhd_msgs::PointCloud;
use lhd_ouster::{AssemblerStats, Frame, FrameAssembler, TimeSource};

use crate::PROGRAM;

/// Where the frames go.
pub enum Sink {
    /// Published on LCM.
    Lcm(lcm::Lcm),
    /// Written into a log (no LCM, no heartbeat).
    Log(lcm_log::LogWriter<std::fs::File>, std::path::PathBuf),
}

impl std::fmt::Debug for Sink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Sink::Lcm(l) => write!(f, "Lcm({})", l.url()),
            Sink::Log(_, p) => write!(f, "Log({})", p.display()),
        }
    }
}

impl Sink {
    /// A log file, refusing to replace one unless `overwrite`.
    pub fn log(path: &Path, overwrite: bool) -> Result<Sink> {
        let w = lcm_log::LogWriter::create(path, overwrite)
            .with_context(|| format!("cannot create log {}", path.display()))?;
        Ok(Sink::Log(w, path.to_path_buf()))
    }
}

/// How frames are stamped and named.
#[derive(Debug, Clone)]
pub struct Stamping {
    /// Which clock.
    pub source: TimeSource,
    /// Added to sensor time, µs.
    pub sensor_offset_us: i64,
    /// `point_cloud_t.frame`.
    pub sensor_id: String,
    /// The LCM channel.
    pub channel: String,
}

/// Assembler, output and counters.
#[derive(Debug)]
pub struct Pipeline {
    asm: FrameAssembler,
    sink: Sink,
    stamping: Stamping,
    seq: i64,
    /// Which clock stamped the last frame (true: the sensor's).
    sensor_clock: Option<bool>,
    output_errors: u64,
    points_last: usize,
    last_packet: Option<Instant>,
    hb: Heartbeat,
    rate: RateMeter,
    stale_after: Duration,
    reported: AssemblerStats,
}

impl Pipeline {
    /// A pipeline into `sink`.
    pub fn new(
        asm: FrameAssembler,
        sink: Sink,
        stamping: Stamping,
        heartbeat_period: Duration,
        stale_after: Duration,
    ) -> Self {
        Pipeline {
            asm,
            sink,
            stamping,
            seq: 0,
            sensor_clock: None,
            output_errors: 0,
            points_last: 0,
            last_packet: None,
            hb: Heartbeat::new(PROGRAM, heartbeat_period),
            rate: RateMeter::new(Duration::from_secs(5)),
            stale_after,
            reported: AssemblerStats::default(),
        }
    }

    /// Frames handed to the sink.
    pub fn frames_out(&self) -> i64 {
        self.seq
    }

    /// One UDP payload that arrived at `host_utime`.
    pub fn packet(&mut self, payload: &[u8], host_utime: i64) -> Result<()> {
        self.last_packet = Some(Instant::now());
        self.hb.received += 1;
        let bad_before = self.asm.stats().bad_packets;
        let frames = self.asm.push_packet(payload, host_utime);
        if self.asm.stats().bad_packets > bad_before && self.asm.stats().bad_packets <= 5 {
            // The first few are worth a line each (a wrong profile or port shows at once).
            let want = self.asm.layout().packet_size();
            tracing::warn!(
                "not a lidar packet of this sensor: {} bytes ({want} expected for {}), counted",
                payload.len(),
                self.asm.layout().profile.name()
            );
        }
        for f in frames {
            self.emit(f)?;
        }
        Ok(())
    }

    /// Closes the frame being filled when no packet came for `timeout` (live) or always
    /// (`timeout` = None: end of input).
    pub fn flush(&mut self, timeout: Option<Duration>) -> Result<()> {
        let due = match timeout {
            None => true,
            Some(t) => self.last_packet.is_some_and(|p| p.elapsed() >= t),
        };
        if due && let Some(f) = self.asm.flush() {
            self.emit(f)?;
        }
        Ok(())
    }

    fn emit(&mut self, f: Frame) -> Result<()> {
        let (utime, sensor) = f.utime(self.stamping.source, self.stamping.sensor_offset_us);
        if self.sensor_clock != Some(sensor) {
            tracing::info!(
                "frames stamped with the {} clock (time_source {:?}; sensor time of frame {}: {:?} ns)",
                if sensor { "sensor's" } else { "host's" },
                self.stamping.source,
                f.frame_id,
                f.first_timestamp_ns
            );
            self.sensor_clock = Some(sensor);
        }
        let n = f.points.len();
        let msg = PointCloud {
            utime,
            seq: self.seq,
            frame: self.stamping.sensor_id.clone(),
            num_points: n as i32,
            x: f.points.iter().map(|p| p[0]).collect(),
            y: f.points.iter().map(|p| p[1]).collect(),
            z: f.points.iter().map(|p| p[2]).collect(),
            num_intensity: f.intensity.len() as i32,
            intensity: f.intensity,
            ..PointCloud::default()
        };
        tracing::debug!(
            "frame {} ({}): {n} points, {}/{} columns",
            self.seq,
            f.frame_id,
            f.columns_received,
            f.columns_expected
        );
        self.seq += 1;
        self.points_last = n;
        let data = lcm::Message::encode(&msg).context("cannot encode a point cloud")?;
        match &mut self.sink {
            Sink::Log(w, path) => {
                w.write(utime, &self.stamping.channel, &data)
                    .with_context(|| format!("cannot write to {}", path.display()))?;
            }
            Sink::Lcm(lcm) => match lcm.publish(&self.stamping.channel, &data) {
                Ok(()) => {
                    self.hb.published += 1;
                    self.rate.tick();
                }
                Err(e) => {
                    self.output_errors += 1;
                    tracing::warn!("frame {} not published: {e}", self.seq - 1);
                }
            },
        }
        Ok(())
    }

    /// Publishes the heartbeat when one is due (LCM output only).
    pub fn heartbeat(&mut self) {
        let Sink::Lcm(lcm) = &self.sink else { return };
        if !self.hb.due(Instant::now()) {
            return;
        }
        let s = *self.asm.stats();
        for (name, v) in [
            ("packets", s.packets),
            ("frames", s.frames),
            ("dropped_columns", s.dropped_columns),
            ("bad_packets", s.bad_packets),
            ("late_packets", s.late_packets),
            ("incomplete_frames", s.incomplete_frames),
            ("invalid_columns", s.invalid_columns),
            ("publish_errors", self.output_errors),
        ] {
            self.hb.set_counter(name, v as i64);
        }
        self.hb
            .set_counter("points_last_frame", self.points_last as i64);
        self.hb
            .set_counter("sensor_clock", i64::from(self.sensor_clock == Some(true)));
        self.hb.dropped = (s.bad_packets + s.late_packets + s.incomplete_frames) as i64;
        let rate = self.rate.rate_hz();
        let silent = self
            .last_packet
            .is_none_or(|t| t.elapsed() > self.stale_after);
        let troubled = s.bad_packets > self.reported.bad_packets
            || s.dropped_columns > self.reported.dropped_columns
            || s.late_packets > self.reported.late_packets;
        let (health, detail) = if silent {
            (
                Health::Fault,
                match self.last_packet {
                    None => "no lidar packet yet".to_string(),
                    Some(t) => format!("no lidar packet for {:.2} s", t.elapsed().as_secs_f64()),
                },
            )
        } else if troubled {
            (
                Health::Degraded,
                format!(
                    "{rate:.1} Hz; since the last heartbeat {} bad packets, {} dropped columns, {} late packets",
                    s.bad_packets - self.reported.bad_packets,
                    s.dropped_columns - self.reported.dropped_columns,
                    s.late_packets - self.reported.late_packets
                ),
            )
        } else {
            (
                Health::Ok,
                format!("{rate:.1} Hz, {} points", self.points_last),
            )
        };
        self.reported = s;
        if let Err(e) = self.hb.publish_if_due(lcm, health, &detail, rate) {
            tracing::warn!("heartbeat not published: {e}");
        }
    }

    /// Flushes a log sink; returns a one-line summary.
    pub fn finish(mut self) -> Result<String> {
        if let Sink::Log(w, path) = &mut self.sink {
            w.sync()
                .with_context(|| format!("cannot flush {}", path.display()))?;
        }
        let s = self.asm.stats();
        Ok(format!(
            "{} frames out ({} points in the last), {} packets, {} bad packets ({} wrong size, {} wrong header), {} late packets, {} incomplete frames dropped, {} dropped columns, {} invalid columns, {} zero-range pixels dropped, {} publish errors; stamped with the {} clock",
            self.seq,
            self.points_last,
            s.packets,
            s.bad_packets,
            s.wrong_size,
            s.wrong_header,
            s.late_packets,
            s.incomplete_frames,
            s.dropped_columns,
            s.invalid_columns,
            s.zero_range,
            self.output_errors,
            match self.sensor_clock {
                Some(true) => "sensor's",
                Some(false) => "host's",
                None => "(no frame)",
            }
        ))
    }
}
