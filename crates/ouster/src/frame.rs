//! Whole frames from lidar packets.
//!
//! A frame is one rotation: the columns of one frame id, placed by their measurement id (so
//! columns that arrive out of order land where they belong). It is handed out
//!
//! - as soon as every column of the column window has arrived, or
//! - when a packet of a newer frame arrives (the rest of the old one was lost), or
//! - when the caller says the stream paused or ended ([`FrameAssembler::flush`]).
//!
//! A frame that is missing more than `1 - min_column_fraction` of its columns is not handed out
//! (a lost packet is a blind wedge of 16 columns; by default only whole frames pass) and is
//! counted. A packet of a frame that was already handed out or superseded is late and dropped;
//! a run of late packets longer than a frame means the sensor restarted its frame ids, and the
//! assembler follows it. Nothing that arrives can panic it: every problem is a counter.

use crate::metadata::SensorInfo;
use crate::packet::{LidarPacket, PacketError};
use crate::profile::{PacketLayout, Pixel};
use crate::xyz::XyzLut;

/// Which pixel value becomes a point's intensity.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum IntensityField {
    /// Calibrated reflectivity.
    #[default]
    Reflectivity,
    /// Signal photons (0 in the low-bandwidth profile).
    Signal,
    /// Ambient near-infrared photons.
    NearIr,
    /// No intensity.
    None,
}

/// Which clock stamps a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TimeSource {
    /// The sensor's timestamp when its clock is on the Unix epoch (PTP or GPS synchronised:
    /// after 2000-01-01), else the host's.
    #[default]
    Auto,
    /// Always the sensor's first valid column timestamp (plus the configured offset).
    Sensor,
    /// Always the host time of the frame's first packet.
    Host,
}

/// What the assembler is told besides the metadata.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AssemblerConfig {
    /// Fraction of the column window a frame needs to be handed out (1.0: whole frames only).
    pub min_column_fraction: f64,
    /// Which value becomes the intensity.
    pub intensity: IntensityField,
    /// Also make points of the second return (dual profiles).
    pub second_return: bool,
    /// Check the non-legacy packets' initialization id against the metadata's.
    pub check_init_id: bool,
}

impl Default for AssemblerConfig {
    fn default() -> Self {
        AssemblerConfig {
            min_column_fraction: 1.0,
            intensity: IntensityField::Reflectivity,
            second_return: false,
            check_init_id: true,
        }
    }
}

/// What the assembler has seen since it was made.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct AssemblerStats {
    /// Payloads handed to [`FrameAssembler::push_packet`].
    pub packets: u64,
    /// Payloads that were not a lidar packet of this sensor (any [`PacketError`]).
    pub bad_packets: u64,
    /// Of those, the wrong size.
    pub wrong_size: u64,
    /// Of those, another initialization id or packet type.
    pub wrong_header: u64,
    /// Columns whose measurement id is beyond the frame.
    pub bad_columns: u64,
    /// Columns the sensor marked invalid.
    pub invalid_columns: u64,
    /// Columns received twice in one frame (the second copy is ignored).
    pub duplicate_columns: u64,
    /// Packets of a frame already handed out or superseded.
    pub late_packets: u64,
    /// Times the frame id jumped backwards for good (sensor restart).
    pub resyncs: u64,
    /// Frames handed out.
    pub frames: u64,
    /// Frames not handed out: fewer columns than `min_column_fraction`.
    pub incomplete_frames: u64,
    /// Columns of the window that never arrived, over every frame closed (handed out or not).
    pub dropped_columns: u64,
    /// Pixels without a return (range 0), dropped.
    pub zero_range: u64,
}

/// One assembled rotation.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// The sensor's frame id.
    pub frame_id: u16,
    /// Points, sensor frame, metres (column by column, top beam first; second returns after
    /// the first returns of their column).
    pub points: Vec<[f32; 3]>,
    /// One value per point, unless the intensity is off (then empty).
    pub intensity: Vec<f32>,
    /// Columns of the window received (valid or not).
    pub columns_received: usize,
    /// Columns in the window.
    pub columns_expected: usize,
    /// Columns received but marked invalid.
    pub invalid_columns: usize,
    /// The earliest timestamp of a valid column, ns (sensor clock).
    pub first_timestamp_ns: Option<u64>,
    /// The host time (µs since the Unix epoch) the frame's first packet arrived.
    pub host_utime: i64,
}

/// 2000-01-01T00:00:00Z in ns: a sensor clock past it runs on the Unix epoch.
const EPOCH_2000_NS: u64 = 946_684_800_000_000_000;

impl Frame {
    /// The frame's capture time, µs since the Unix epoch, and whether the sensor's clock gave
    /// it (else the host's). `sensor_offset_us` is added to sensor time (e.g. -37 s for a PTP
    /// grandmaster on TAI).
    pub fn utime(&self, source: TimeSource, sensor_offset_us: i64) -> (i64, bool) {
        let sensor = self.first_timestamp_ns.map(|ns| {
            let us = i64::try_from(ns / 1000).unwrap_or(i64::MAX);
            (us.saturating_add(sensor_offset_us), ns)
        });
        match (source, sensor) {
            (TimeSource::Sensor, Some((us, _))) => (us, true),
            (TimeSource::Auto, Some((us, ns))) if ns >= EPOCH_2000_NS => (us, true),
            _ => (self.host_utime, false),
        }
    }
}

/// The frame being filled.
#[derive(Debug)]
struct Building {
    frame_id: u16,
    host_utime: i64,
    /// Per measurement id: the column's pixels (empty = not received) and its header.
    pixels: Vec<Vec<Pixel>>,
    timestamp_ns: Vec<u64>,
    received: Vec<bool>,
    valid: Vec<bool>,
    in_window: usize,
    invalid: usize,
}

/// Packets in, frames out.
#[derive(Debug)]
pub struct FrameAssembler {
    layout: PacketLayout,
    init_id: Option<u32>,
    columns: usize,
    rows: usize,
    window: Vec<bool>,
    window_len: usize,
    lut: XyzLut,
    config: AssemblerConfig,
    current: Option<Building>,
    /// The frame id handed out or superseded last.
    last_closed: Option<u16>,
    late_run: u64,
    packets_per_frame: u64,
    stats: AssemblerStats,
}

/// Why an assembler could not be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AssemblerError {
    /// `min_column_fraction` outside (0, 1].
    #[error("min_column_fraction {0} is not in (0, 1]")]
    Fraction(f64),
}

impl FrameAssembler {
    /// An assembler for the sensor `info` describes.
    pub fn new(info: &SensorInfo, config: AssemblerConfig) -> Result<Self, AssemblerError> {
        if !(config.min_column_fraction > 0.0 && config.min_column_fraction <= 1.0) {
            return Err(AssemblerError::Fraction(config.min_column_fraction));
        }
        let mut window = vec![false; info.columns_per_frame];
        for c in info.window_columns() {
            window[c] = true;
        }
        let window_len = info.columns_in_window();
        Ok(FrameAssembler {
            layout: PacketLayout::new(
                info.profile,
                info.columns_per_packet,
                info.pixels_per_column,
            ),
            init_id: if config.check_init_id {
                info.initialization_id
            } else {
                None
            },
            columns: info.columns_per_frame,
            rows: info.pixels_per_column,
            window,
            window_len,
            lut: XyzLut::new(info),
            config,
            current: None,
            last_closed: None,
            late_run: 0,
            packets_per_frame: window_len.div_ceil(info.columns_per_packet) as u64,
            stats: AssemblerStats::default(),
        })
    }

    /// The counters.
    pub fn stats(&self) -> &AssemblerStats {
        &self.stats
    }

    /// The layout packets must have.
    pub fn layout(&self) -> PacketLayout {
        self.layout
    }

    /// Takes one UDP payload that arrived at `host_utime` (µs since the Unix epoch); returns
    /// the frames it completed or closed (usually none, sometimes one).
    pub fn push_packet(&mut self, payload: &[u8], host_utime: i64) -> Vec<Frame> {
        self.stats.packets += 1;
        let packet = match LidarPacket::parse(self.layout, payload, self.init_id) {
            Ok(p) => p,
            Err(e) => {
                self.stats.bad_packets += 1;
                match e {
                    PacketError::WrongSize { .. } => self.stats.wrong_size += 1,
                    PacketError::NotLidar(_) | PacketError::OtherInitId { .. } => {
                        self.stats.wrong_header += 1
                    }
                }
                return Vec::new();
            }
        };
        let mut out = Vec::new();
        let mut late_counted = false;
        for col in packet.columns() {
            let m = usize::from(col.measurement_id);
            if m >= self.columns {
                self.stats.bad_columns += 1;
                continue;
            }
            // Which frame does it belong to?
            let current = self.current.as_ref().map(|b| b.frame_id);
            if current != Some(col.frame_id) {
                if self.is_late(col.frame_id, current) {
                    if !late_counted {
                        self.stats.late_packets += 1;
                        self.late_run += 1;
                        late_counted = true;
                    }
                    if self.late_run <= self.packets_per_frame {
                        continue;
                    }
                    // A frame's worth of "late" packets: the sensor's frame ids restarted.
                    self.stats.resyncs += 1;
                    self.last_closed = None;
                }
                if let Some(f) = self.close() {
                    out.push(f);
                }
                self.current = Some(self.start(col.frame_id, host_utime));
            }
            if !late_counted {
                self.late_run = 0;
            }
            let b = self.current.as_mut().expect("a frame was just started");
            if b.received[m] {
                self.stats.duplicate_columns += 1;
                continue;
            }
            b.received[m] = true;
            b.valid[m] = col.valid;
            b.timestamp_ns[m] = col.timestamp_ns;
            if self.window[m] {
                b.in_window += 1;
            }
            if col.valid {
                b.pixels[m].extend(col.pixels());
            } else {
                b.invalid += 1;
                self.stats.invalid_columns += 1;
            }
            if b.in_window == self.window_len
                && let Some(f) = self.close()
            {
                out.push(f);
            }
        }
        out
    }

    /// Closes the frame being filled (the stream paused or ended): hands it out if it has
    /// enough columns.
    pub fn flush(&mut self) -> Option<Frame> {
        self.close()
    }

    /// True when `frame_id` is not newer than both the frame being filled and the last one
    /// closed (modulo 2^16: newer = up to half the id space ahead).
    fn is_late(&self, frame_id: u16, current: Option<u16>) -> bool {
        let behind_or_same = |reference: u16| {
            let ahead = frame_id.wrapping_sub(reference);
            ahead == 0 || ahead >= 0x8000
        };
        match (current, self.last_closed) {
            (Some(c), _) => behind_or_same(c) && frame_id != c,
            (None, Some(l)) => behind_or_same(l),
            (None, None) => false,
        }
    }

    fn start(&self, frame_id: u16, host_utime: i64) -> Building {
        Building {
            frame_id,
            host_utime,
            pixels: vec![Vec::new(); self.columns],
            timestamp_ns: vec![0; self.columns],
            received: vec![false; self.columns],
            valid: vec![false; self.columns],
            in_window: 0,
            invalid: 0,
        }
    }

    fn close(&mut self) -> Option<Frame> {
        let b = self.current.take()?;
        self.last_closed = Some(b.frame_id);
        self.stats.dropped_columns += (self.window_len - b.in_window) as u64;
        let needed = (self.config.min_column_fraction * self.window_len as f64).ceil() as usize;
        if b.in_window < needed {
            self.stats.incomplete_frames += 1;
            return None;
        }
        let mut points = Vec::with_capacity(b.in_window * self.rows);
        let mut intensity = Vec::new();
        let want_intensity = self.config.intensity != IntensityField::None;
        let mut first_ts: Option<u64> = None;
        for m in 0..self.columns {
            if !(b.received[m] && b.valid[m]) {
                continue;
            }
            first_ts = Some(first_ts.map_or(b.timestamp_ns[m], |t| t.min(b.timestamp_ns[m])));
            let returns = if self.config.second_return && self.layout.profile.is_dual() {
                2
            } else {
                1
            };
            for ret in 0..returns {
                for (row, p) in b.pixels[m].iter().enumerate() {
                    let (range, value) = match (ret, self.config.intensity) {
                        (0, IntensityField::Signal) => (p.range_mm, p.signal),
                        (0, _) => (p.range_mm, p.reflectivity),
                        (_, IntensityField::Signal) => (p.range2_mm, p.signal2),
                        (_, _) => (p.range2_mm, p.reflectivity2),
                    };
                    if range == 0 {
                        self.stats.zero_range += 1;
                        continue;
                    }
                    let Some(xyz) = self.lut.point(m, row, range) else {
                        continue;
                    };
                    points.push(xyz.map(|v| v as f32));
                    if want_intensity {
                        intensity.push(match self.config.intensity {
                            IntensityField::NearIr => f32::from(p.near_ir),
                            _ => f32::from(value),
                        });
                    }
                }
            }
        }
        self.stats.frames += 1;
        Some(Frame {
            frame_id: b.frame_id,
            points,
            intensity,
            columns_received: b.in_window,
            columns_expected: self.window_len,
            invalid_columns: b.invalid,
            first_timestamp_ns: first_ts,
            host_utime: b.host_utime,
        })
    }
}
