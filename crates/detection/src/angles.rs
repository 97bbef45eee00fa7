//! The inclinometer samples a detector holds: admitted through a [`StreamGate`], lag-compensated
//! in time order, kept in a short history and interpolated to the instant judged.

use std::collections::VecDeque;

use lhd_kinematics::{Inclinations, LagCompensator, LagConfig, LagError};

use crate::admission::{Rejection, StreamCounters, StreamGate};
use crate::fault::FaultReason;
use crate::inputs::AngleSample;
use crate::state::Freshness;

/// The latest inclinometer samples (already lag-compensated), in time order.
#[derive(Debug, Clone)]
pub struct AngleHistory {
    samples: VecDeque<AngleSample>,
    capacity: usize,
}

impl AngleHistory {
    /// Keeps the last `capacity` samples (at least 2).
    pub fn new(capacity: usize) -> Self {
        AngleHistory {
            samples: VecDeque::with_capacity(capacity.max(2)),
            capacity: capacity.max(2),
        }
    }

    /// Adds a sample. Samples older than the newest are inserted in order; a sample with the
    /// time stamp of one held replaces it. (The [`AngleTrack`] only ever appends newer ones.)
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

    /// The newest sample.
    pub fn latest(&self) -> Option<&AngleSample> {
        self.samples.back()
    }

    /// The inclinations at time `t`: linear interpolation between the samples around `t` (which
    /// must be usable and within `fresh.max_age_us` of `t`), or the nearest sample when `t` is
    /// outside the held span but within `fresh.max_age_us` of it. No extrapolation. A sensor
    /// status other than OK is usable only when `accept_degraded` and it is DEGRADED.
    pub fn at(
        &self,
        t: i64,
        fresh: &Freshness,
        accept_degraded: bool,
    ) -> Result<Inclinations, FaultReason> {
        let (first, last) = match (self.samples.front(), self.samples.back()) {
            (Some(a), Some(b)) => (a, b),
            _ => return Err(FaultReason::NoAngles),
        };
        let limit_ms = fresh.max_age_us / 1000;
        let age = |s: &AngleSample| t.saturating_sub(s.utime).saturating_abs() / 1000;
        let usable = |s: &AngleSample| match s.unusable_sensor(accept_degraded) {
            Some((sensor, status)) => Err(FaultReason::SensorStatus { sensor, status }),
            None => Ok(()),
        };
        let single = |s: &AngleSample| {
            if !fresh.is_fresh(s.utime, t) {
                return Err(FaultReason::StaleAngles {
                    age_ms: age(s),
                    limit_ms,
                });
            }
            usable(s)?;
            Ok(s.inclinations)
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
                limit_ms,
            });
        }
        usable(a)?;
        usable(b)?;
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

/// One detector's inclinometer stream: the gate, the lag compensation and the history.
#[derive(Debug, Clone)]
pub struct AngleTrack {
    gate: StreamGate,
    lag: LagCompensator,
    history: AngleHistory,
}

impl AngleTrack {
    /// A track keeping `capacity` samples, compensating the lag of `lag`, admitting samples at
    /// most `tolerance_us` in the future and `max_age_us` in the past of the receiving clock.
    pub fn new(
        lag: LagConfig,
        capacity: usize,
        tolerance_us: i64,
        max_age_us: i64,
    ) -> Result<Self, LagError> {
        Ok(AngleTrack {
            gate: StreamGate::new(tolerance_us, max_age_us),
            lag: LagCompensator::new(lag)?,
            history: AngleHistory::new(capacity),
        })
    }

    /// Admits `s` received at `now` (see [`StreamGate::admit`]); an admitted sample is
    /// lag-compensated and stored. A rejected one changes nothing but the counters.
    pub fn push(&mut self, s: AngleSample, now: i64) -> Result<(), Rejection> {
        self.gate.admit(s.utime, now, s.is_finite())?;
        let compensated = AngleSample {
            inclinations: self.lag.push(s.utime, &s.inclinations),
            ..s
        };
        self.history.push(compensated);
        Ok(())
    }

    /// Counts a message that could not be decoded.
    pub fn count_undecodable(&mut self) {
        self.gate.count_undecodable();
    }

    /// The held (compensated) samples.
    pub fn history(&self) -> &AngleHistory {
        &self.history
    }

    /// Stamp of the newest admitted sample.
    pub fn newest(&self) -> Option<i64> {
        self.gate.newest()
    }

    /// What was admitted and rejected.
    pub fn counters(&self) -> &StreamCounters {
        self.gate.counters()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::inputs::{Inclinometer, SensorStatus};

    fn sample(utime: i64, boom: f64, usable: bool) -> AngleSample {
        let incl = Inclinations {
            boom,
            bucket: 0.0,
            chassis_pitch: 0.0,
            chassis_roll: 0.0,
        };
        let mut s = AngleSample::ok(utime, incl);
        if !usable {
            s.boom_status = SensorStatus::Failed;
        }
        s
    }

    #[test]
    fn angles_are_interpolated_to_the_frame_time_and_checked() {
        let fresh = Freshness { max_age_us: 60_000 };
        let mut h = AngleHistory::new(8);
        assert_eq!(h.at(0, &fresh, false), Err(FaultReason::NoAngles));
        h.push(sample(1_000_000, 0.1, true));
        h.push(sample(1_020_000, 0.3, true));
        let i = h.at(1_005_000, &fresh, false).unwrap();
        assert!((i.boom - 0.15).abs() < 1e-12);
        // Past the newest: the newest, while fresh.
        assert_eq!(h.at(1_050_000, &fresh, false).unwrap().boom, 0.3);
        assert_eq!(
            h.at(1_090_000, &fresh, false),
            Err(FaultReason::StaleAngles {
                age_ms: 70,
                limit_ms: 60
            })
        );
        // A FAILED sensor around the time is FAULT with the sensor named.
        h.push(sample(1_040_000, 0.5, false));
        assert_eq!(
            h.at(1_030_000, &fresh, false),
            Err(FaultReason::SensorStatus {
                sensor: Inclinometer::Boom,
                status: SensorStatus::Failed
            })
        );
        // DEGRADED only when accepted.
        let mut d = sample(1_060_000, 0.5, true);
        d.bucket_status = SensorStatus::Degraded;
        h.push(d);
        assert!(h.at(1_060_000, &fresh, false).is_err());
        assert!(h.at(1_060_000, &fresh, true).is_ok());
        for i in 0..20 {
            h.push(sample(2_000_000 + i, 0.0, true));
        }
        assert_eq!(h.len(), 8);
    }

    #[test]
    fn a_track_stores_only_admitted_samples() {
        let lag = LagConfig {
            time_constant: 0.0,
            rate_window: 0.1,
        };
        let mut t = AngleTrack::new(lag, 64, 20_000, 60_000).unwrap();
        let now = 10_000_000;
        assert!(t.push(sample(now, 0.1, true), now).is_ok());
        // Far in the future, NaN, stale: rejected, never stored.
        assert!(t.push(sample(i64::MAX / 2, 0.2, true), now).is_err());
        assert!(t.push(sample(now + 1_000, f64::NAN, true), now).is_err());
        assert!(t.push(sample(now - 100_000, 0.2, true), now).is_err());
        assert_eq!(t.history().len(), 1);
        assert!(
            t.push(sample(now + 20_000, 0.3, true), now + 20_000)
                .is_ok()
        );
        assert_eq!(t.newest(), Some(now + 20_000));
        let c = t.counters();
        assert_eq!((c.accepted, c.future, c.invalid, c.too_old), (2, 1, 1, 1));
    }
}
