//! Compensation of the inclinometers' low-pass lag.
//!
//! An inclinometer that filters its reading with a first-order low-pass of time constant `tau`
//! reads `y` with `tau * dy/dt = x - y`: the true angle is `x = y + tau * dy/dt`. While the boom
//! moves at 0.15 rad/s, a 50 ms lag puts the bucket's tooth tip about 4 cm behind where it is,
//! on the optimistic side when the bucket moves towards an obstacle. The compensator estimates
//! `dy/dt` per channel by a least-squares line through the samples of the last `rate_window`
//! seconds and returns `y + tau * dy/dt`.
//!
//! Noise: the slope of a line through `n` samples spread over `w` seconds has a standard deviation
//! of about `sigma * sqrt(12 / n) / w`; with `tau = 0.05`, `w = 0.1`, 50 Hz, the compensated
//! reading's noise is about 1.5 times the sensor's.

use std::collections::VecDeque;

use serde::Deserialize;

use crate::Inclinations;

/// Settings (`config/machine.toml` `[inclinometer_lag]`).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LagConfig {
    /// The inclinometers' first-order time constant (seconds); 0 disables the compensation.
    /// Default 0.05.
    pub time_constant: f64,
    /// The rate is estimated over the samples of this many seconds (seconds). Default 0.1.
    pub rate_window: f64,
}

impl Default for LagConfig {
    fn default() -> Self {
        LagConfig {
            time_constant: 0.05,
            rate_window: 0.1,
        }
    }
}

/// Why a lag configuration was rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LagError {
    /// A setting is negative, NaN or infinite (or the window is zero).
    #[error("inclinometer_lag.{name} = {value}: must be finite and {need}")]
    Invalid {
        /// The setting.
        name: &'static str,
        /// Its value.
        value: f64,
        /// What it must be.
        need: &'static str,
    },
}

/// The compensator: feed it every sample in time order.
#[derive(Debug, Clone)]
pub struct LagCompensator {
    cfg: LagConfig,
    samples: VecDeque<(i64, [f64; 4])>,
}

impl Default for LagCompensator {
    /// The default configuration (50 ms, 0.1 s window).
    fn default() -> Self {
        LagCompensator {
            cfg: LagConfig::default(),
            samples: VecDeque::new(),
        }
    }
}

fn channels(i: &Inclinations) -> [f64; 4] {
    [i.boom, i.bucket, i.chassis_pitch, i.chassis_roll]
}

impl LagCompensator {
    /// Validates `cfg`.
    pub fn new(cfg: LagConfig) -> Result<Self, LagError> {
        if !(cfg.time_constant.is_finite() && cfg.time_constant >= 0.0) {
            return Err(LagError::Invalid {
                name: "time_constant",
                value: cfg.time_constant,
                need: ">= 0",
            });
        }
        if !(cfg.rate_window.is_finite() && cfg.rate_window > 0.0) {
            return Err(LagError::Invalid {
                name: "rate_window",
                value: cfg.rate_window,
                need: "> 0",
            });
        }
        Ok(LagCompensator {
            cfg,
            samples: VecDeque::new(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &LagConfig {
        &self.cfg
    }

    /// Forgets every sample (a gap, a restart, a log played again).
    pub fn reset(&mut self) {
        self.samples.clear();
    }

    /// Adds the sample read at `stamp_us` and returns the compensated inclinations. A stamp not
    /// after the previous one starts over (replays, loops); with a single sample in the window
    /// the reading is returned as it is.
    pub fn push(&mut self, stamp_us: i64, reading: &Inclinations) -> Inclinations {
        if self.samples.back().is_some_and(|&(t, _)| stamp_us <= t) {
            self.reset();
        }
        self.samples.push_back((stamp_us, channels(reading)));
        let window_us = (self.cfg.rate_window * 1e6).round() as i64;
        while self
            .samples
            .front()
            .is_some_and(|&(t, _)| stamp_us - t > window_us)
        {
            self.samples.pop_front();
        }
        if self.cfg.time_constant == 0.0 || self.samples.len() < 2 {
            return *reading;
        }
        // Least-squares slope per channel, times relative to the newest sample (seconds).
        let n = self.samples.len() as f64;
        let ts: Vec<f64> = self
            .samples
            .iter()
            .map(|&(t, _)| (t - stamp_us) as f64 * 1e-6)
            .collect();
        let t_mean = ts.iter().sum::<f64>() / n;
        let stt: f64 = ts.iter().map(|t| (t - t_mean).powi(2)).sum();
        if stt <= 0.0 {
            return *reading;
        }
        let mut out = channels(reading);
        for (c, o) in out.iter_mut().enumerate() {
            let y_mean = self.samples.iter().map(|s| s.1[c]).sum::<f64>() / n;
            let sty: f64 = self
                .samples
                .iter()
                .zip(&ts)
                .map(|(s, t)| (t - t_mean) * (s.1[c] - y_mean))
                .sum();
            *o += self.cfg.time_constant * sty / stt;
        }
        Inclinations {
            boom: out[0],
            bucket: out[1],
            chassis_pitch: out[2],
            chassis_roll: out[3],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn incl(v: f64) -> Inclinations {
        Inclinations {
            boom: v,
            bucket: -v,
            chassis_pitch: 0.5 * v,
            chassis_roll: 0.0,
        }
    }

    /// A first-order sensor, simulated finely, on a ramp: the compensated reading is the truth.
    #[test]
    fn a_lagged_ramp_is_brought_back_to_the_truth() {
        let tau = 0.05;
        let rate = 0.15; // rad/s
        let mut c = LagCompensator::new(LagConfig::default()).unwrap();
        let (mut y, dt) = (0.0f64, 1e-4);
        let mut last = None;
        for k in 0..=20_000 {
            let t = k as f64 * dt;
            let x = rate * t;
            y += (x - y) * dt / tau;
            if k % 200 == 0 {
                last = Some((t, x, y, c.push((t * 1e6).round() as i64, &incl(y))));
            }
        }
        let (_, x, y, out) = last.unwrap();
        // The raw reading trails by rate * tau = 7.5 mrad; compensated, within 0.1 mrad.
        assert!((x - y - rate * tau).abs() < 1e-4, "raw lag {}", x - y);
        assert!((out.boom - x).abs() < 1e-4, "{} vs {x}", out.boom);
        assert!((out.bucket + x).abs() < 1e-4);
        assert!((out.chassis_pitch - 0.5 * x).abs() < 1e-4);
        assert_eq!(out.chassis_roll, 0.0);
    }

    #[test]
    fn still_readings_disabled_single_samples_and_time_going_back_pass_through() {
        let mut c = LagCompensator::new(LagConfig::default()).unwrap();
        for k in 0..10 {
            let o = c.push(k * 20_000, &incl(0.3));
            assert!((o.boom - 0.3).abs() < 1e-12);
        }
        // A stamp in the past (a log played again) starts over: no rate from one sample.
        let o = c.push(0, &incl(0.9));
        assert_eq!(o, incl(0.9));
        let mut off = LagCompensator::new(LagConfig {
            time_constant: 0.0,
            ..Default::default()
        })
        .unwrap();
        off.push(0, &incl(0.0));
        assert_eq!(off.push(20_000, &incl(0.1)), incl(0.1));
        // Old samples leave the window: after a jump long ago the rate is zero again.
        let mut c = LagCompensator::new(LagConfig::default()).unwrap();
        c.push(0, &incl(0.0));
        c.push(20_000, &incl(1.0));
        let o = c.push(1_000_000, &incl(1.0));
        assert_eq!(o, incl(1.0));
    }

    #[test]
    fn bad_settings_are_rejected() {
        for (tc, w) in [
            (-0.1, 0.1),
            (f64::NAN, 0.1),
            (0.05, 0.0),
            (0.05, f64::INFINITY),
        ] {
            assert!(
                LagCompensator::new(LagConfig {
                    time_constant: tc,
                    rate_window: w
                })
                .is_err(),
                "{tc} {w}"
            );
        }
    }
}
