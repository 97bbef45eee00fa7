//! Inclinometers: the model of ARCHITECTURE.md plus white noise, a first-order low-pass lag,
//! bias and quantisation, sampled at a fixed rate.
//!
//! A sample is a pure function of (seed, sample index): the low-pass filter is re-run over a
//! window of past samples long enough for the start value to be forgotten (8 time constants, the
//! start value's weight is below e^-8), so no state is carried between calls.

use crate::config::{InclinometersConfig, SensorConfig};
use crate::lhd::{MachineState, true_inclinations};
use crate::noise::hash;

/// One inclinometer sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InclinationSample {
    /// Sample index (sample time = index / rate).
    pub index: i64,
    /// Sample time, s of scenario time.
    pub stamp: f64,
    /// Boom sensor reading, rad.
    pub boom: f64,
    /// Bucket sensor reading, rad.
    pub bucket: f64,
    /// Chassis pitch reading, rad.
    pub pitch: f64,
    /// Chassis roll reading, rad.
    pub roll: f64,
}

/// A standard normal variate from two hashed uniforms (Box-Muller).
fn gauss(seed: u64, channel: u64, index: i64) -> f64 {
    let h1 = hash(&[seed, channel, index as u64, 1]);
    let h2 = hash(&[seed, channel, index as u64, 2]);
    let u1 = ((h1 >> 11) as f64 + 0.5) / (1u64 << 53) as f64;
    let u2 = (h2 >> 11) as f64 / (1u64 << 53) as f64;
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// The true values of the four channels (boom, bucket, pitch, roll) for a state.
pub fn true_channels(s: &MachineState) -> [f64; 4] {
    let (boom, bucket) = true_inclinations(s);
    [boom, bucket, s.pitch, s.roll]
}

/// Samples the sensors: sample number `index` of a stream at `config.rate_hz`, whose noise is
/// drawn from `(seed, index)`. `state_of` gives the machine's true state at the instant of a sample
/// index (so the caller decides which clock the indices count on).
pub fn sample_indexed(
    config: &InclinometersConfig,
    seed: u64,
    index: i64,
    state_of: impl Fn(i64) -> MachineState,
) -> InclinationSample {
    let dt = 1.0 / config.rate_hz;
    let sensors: [&SensorConfig; 4] = [
        &config.boom,
        &config.bucket,
        &config.chassis_pitch,
        &config.chassis_roll,
    ];
    let tau = sensors.iter().map(|s| s.time_constant).fold(0.0, f64::max);
    let window = ((8.0 * tau / dt).ceil() as i64).min(100_000);
    let mut y = true_channels(&state_of(index - window));
    for k in (index - window + 1)..=index {
        let x = true_channels(&state_of(k));
        for c in 0..4 {
            let s = sensors[c];
            let xk = x[c] + s.noise_std * gauss(seed, c as u64, k);
            let alpha = if s.time_constant > 0.0 {
                1.0 - (-dt / s.time_constant).exp()
            } else {
                1.0
            };
            y[c] += alpha * (xk - y[c]);
        }
    }
    if window == 0 {
        // No filter at all: apply the noise of this sample.
        let x = true_channels(&state_of(index));
        for c in 0..4 {
            y[c] = x[c] + sensors[c].noise_std * gauss(seed, c as u64, index);
        }
    }
    let out: Vec<f64> = (0..4)
        .map(|c| {
            let s = sensors[c];
            let v = y[c] + s.bias;
            if s.quantum > 0.0 {
                (v / s.quantum).round() * s.quantum
            } else {
                v
            }
        })
        .collect();
    InclinationSample {
        index,
        stamp: index as f64 * dt,
        boom: out[0],
        bucket: out[1],
        pitch: out[2],
        roll: out[3],
    }
}

/// Samples the sensors with indices counted from scenario time 0: sample `index` is taken at
/// `index / rate`; `state` gives the machine's true state at a scenario time.
pub fn sample(
    config: &InclinometersConfig,
    seed: u64,
    index: i64,
    state: impl Fn(f64) -> MachineState,
) -> InclinationSample {
    let dt = 1.0 / config.rate_hz;
    sample_indexed(config, seed, index, |k| state(k as f64 * dt))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ideal() -> InclinometersConfig {
        let s = SensorConfig {
            noise_std: 0.0,
            bias: 0.0,
            quantum: 0.0,
            time_constant: 0.0,
        };
        InclinometersConfig {
            rate_hz: 50.0,
            boom: s,
            bucket: s,
            chassis_pitch: s,
            chassis_roll: s,
        }
    }

    fn ramp(t: f64) -> MachineState {
        MachineState {
            q1: 0.1 * t,
            q2: -0.05 * t,
            pitch: 0.05,
            ..Default::default()
        }
    }

    #[test]
    fn ideal_sensors_read_the_model() {
        let s = sample(&ideal(), 1, 100, ramp);
        let truth = true_channels(&ramp(2.0));
        assert_eq!(s.stamp, 2.0);
        assert!((s.boom - truth[0]).abs() < 1e-12);
        assert!((s.bucket - truth[1]).abs() < 1e-12);
        assert_eq!(s.pitch, 0.05);
    }

    #[test]
    fn bias_quantisation_and_lag() {
        let mut c = ideal();
        c.boom.bias = 0.01;
        c.boom.quantum = 0.001;
        c.bucket.time_constant = 0.2;
        let s = sample(&c, 1, 100, ramp);
        let truth = true_channels(&ramp(2.0));
        assert!((s.boom - (truth[0] + 0.01)).abs() <= 0.0005 + 1e-12);
        assert!(((s.boom / 0.001).round() * 0.001 - s.boom).abs() < 1e-12);
        // A first-order lag on a ramp of slope v trails by about v * tau.
        let slope = true_channels(&ramp(2.0))[1] - true_channels(&ramp(1.98))[1];
        let lag = (truth[1] - s.bucket) / (slope / 0.02);
        assert!((lag - 0.2).abs() < 0.03, "lag {lag}");
    }

    #[test]
    fn noise_is_repeatable_and_has_the_configured_spread() {
        let mut c = ideal();
        c.boom.noise_std = 0.01;
        let truth = true_channels(&ramp(0.0))[0];
        let errs: Vec<f64> = (0..2000)
            .map(|k| sample(&c, 9, k, |_| ramp(0.0)).boom - truth)
            .collect();
        let again = sample(&c, 9, 5, |_| ramp(0.0)).boom - truth;
        assert_eq!(errs[5], again);
        let mean = errs.iter().sum::<f64>() / errs.len() as f64;
        let sd = (errs.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / errs.len() as f64).sqrt();
        assert!(
            mean.abs() < 0.001 && (sd - 0.01).abs() < 0.001,
            "mean {mean} sd {sd}"
        );
    }
}
