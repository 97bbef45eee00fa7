//! The inclinometer samples a detector holds, interpolated to a frame's time.

use lhd_kinematics::Inclinations;

use crate::fault::FaultReason;
use crate::state::Freshness;

/// One inclinometer sample, as the detector keeps it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AngleSample {
    /// Sample time (microseconds).
    pub utime: i64,
    /// The four inclinations.
    pub inclinations: Inclinations,
    /// False when a sensor reported FAILED or NO_DATA.
    pub usable: bool,
}

/// The latest inclinometer samples, to interpolate to a frame's time.
#[derive(Debug, Clone)]
pub struct AngleHistory {
    samples: std::collections::VecDeque<AngleSample>,
    capacity: usize,
}

impl AngleHistory {
    /// Keeps the last `capacity` samples (at least 2).
    pub fn new(capacity: usize) -> Self {
        AngleHistory {
            samples: std::collections::VecDeque::with_capacity(capacity.max(2)),
            capacity: capacity.max(2),
        }
    }

    /// Adds a sample. Samples older than the newest are inserted in order; duplicates of a time
    /// stamp replace the earlier sample.
    pub fn push(&mut self, s: AngleSample) {
        let pos = self.samples.partition_point(|x| x.utime < s.utime);
        if pos < self.samples.len() && self.samples[pos].utime == s.utime {
            self.samples[pos] = s;
        } else {
            self.samples.insert(pos, s);
        }
        while self.samples.len() > self.capacity {
            self.samples.pop_front();
        }
    }

    /// Number of samples held.
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// The inclinations at time `t`: linear interpolation between the samples around `t` (which
    /// must be usable and within `fresh.max_age_us` of `t`), or the nearest sample when `t` is
    /// outside the held span but within `fresh.max_age_us` of it. No extrapolation.
    pub fn at(&self, t: i64, fresh: &Freshness) -> Result<Inclinations, FaultReason> {
        let (first, last) = match (self.samples.front(), self.samples.back()) {
            (Some(a), Some(b)) => (a, b),
            _ => return Err(FaultReason::NoAngles),
        };
        let age = |s: &AngleSample| (t - s.utime).abs() / 1000;
        let single = |s: &AngleSample| {
            if !fresh.is_fresh(s.utime, t) {
                Err(FaultReason::StaleAngles { age_ms: age(s) })
            } else if !s.usable {
                Err(FaultReason::SensorStatus)
            } else {
                Ok(s.inclinations)
            }
        };
        if t >= last.utime {
            return single(last);
        }
        if t <= first.utime {
            return single(first);
        }
        let i = self.samples.partition_point(|x| x.utime <= t);
        let (a, b) = (&self.samples[i - 1], &self.samples[i]);
        if !fresh.is_fresh(a.utime, t) || !fresh.is_fresh(t, b.utime) {
            return Err(FaultReason::StaleAngles {
                age_ms: age(a).max(age(b)),
            });
        }
        if !a.usable || !b.usable {
            return Err(FaultReason::SensorStatus);
        }
        let w = (t - a.utime) as f64 / (b.utime - a.utime) as f64;
        let lerp = |x: f64, y: f64| x + (y - x) * w;
        let (x, y) = (&a.inclinations, &b.inclinations);
        Ok(Inclinations {
            boom: lerp(x.boom, y.boom),
            bucket: lerp(x.bucket, y.bucket),
            chassis_pitch: lerp(x.chassis_pitch, y.chassis_pitch),
            chassis_roll: lerp(x.chassis_roll, y.chassis_roll),
        })
    }
}
