//! Scenarios: machine and truck motion as time-parameterised keyframes.
//!
//! A keyframe gives the time and any of the state's fields; a field left out keeps the value of
//! the previous keyframe (the first keyframe's missing fields are 0, the truck's its parking pose
//! from the scene). Between keyframes every field is interpolated, linearly or with a smoothstep
//! (zero velocity at each keyframe). Before the first keyframe and after the last the state holds.

use serde::Deserialize;

use crate::SimError;
use crate::config::{LhdConfig, PlanarPose};
use crate::lhd::MachineState;

/// How the state moves between two keyframes.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Interpolation {
    /// Constant velocity between keyframes.
    #[default]
    Linear,
    /// Cubic ease in and out (velocity zero at each keyframe).
    Smoothstep,
}

/// One keyframe as written in a scenario file.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Keyframe {
    /// Time, s, from the scenario's start.
    pub t: f64,
    /// LHD base origin, world x, m.
    pub x: Option<f64>,
    /// LHD base origin, world y, m.
    pub y: Option<f64>,
    /// LHD heading, rad.
    pub yaw: Option<f64>,
    /// Chassis pitch, rad.
    pub pitch: Option<f64>,
    /// Chassis roll, rad.
    pub roll: Option<f64>,
    /// Boom angle, rad.
    pub q1: Option<f64>,
    /// Bucket angle, rad.
    pub q2: Option<f64>,
    /// Truck origin, world x, m.
    pub truck_x: Option<f64>,
    /// Truck origin, world y, m.
    pub truck_y: Option<f64>,
    /// Truck heading, rad.
    pub truck_yaw: Option<f64>,
}

/// A scenario file.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ScenarioFile {
    /// Short name, reported in the truth (`wall_left`, ...).
    pub name: String,
    /// What happens, for people.
    #[serde(default)]
    pub description: String,
    /// Interpolation between keyframes.
    #[serde(default)]
    pub interpolation: Interpolation,
    /// Optional length, s (at least the last keyframe's time); publishers loop over it.
    pub duration: Option<f64>,
    /// The keyframes, in increasing time.
    pub keyframes: Vec<Keyframe>,
}

/// Everything that moves, at one instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WorldState {
    /// The LHD.
    pub machine: MachineState,
    /// The truck, in the world.
    pub truck: PlanarPose,
}

const FIELDS: usize = 10;

fn from_array(a: &[f64; FIELDS]) -> WorldState {
    WorldState {
        machine: MachineState {
            x: a[0],
            y: a[1],
            yaw: a[2],
            pitch: a[3],
            roll: a[4],
            q1: a[5],
            q2: a[6],
        },
        truck: PlanarPose {
            x: a[7],
            y: a[8],
            yaw: a[9],
        },
    }
}

/// A validated scenario: resolved keyframes ready to interpolate.
#[derive(Clone, Debug, PartialEq)]
pub struct Scenario {
    name: String,
    description: String,
    interpolation: Interpolation,
    duration: f64,
    times: Vec<f64>,
    states: Vec<[f64; FIELDS]>,
}

impl Scenario {
    /// Resolves a scenario file against the truck's default parking pose.
    pub fn new(file: ScenarioFile, truck_parking: PlanarPose) -> Result<Self, SimError> {
        let bad = |m: String| SimError::Scenario(format!("{}: {m}", file.name));
        if file.keyframes.is_empty() {
            return Err(bad("no keyframes".into()));
        }
        let mut cur = [0.0; FIELDS];
        cur[7] = truck_parking.x;
        cur[8] = truck_parking.y;
        cur[9] = truck_parking.yaw;
        let mut times = Vec::new();
        let mut states = Vec::new();
        for (i, k) in file.keyframes.iter().enumerate() {
            if !k.t.is_finite() || k.t < 0.0 {
                return Err(bad(format!("keyframe {i}: t must be finite and >= 0")));
            }
            if let Some(&prev) = times.last()
                && k.t <= prev
            {
                return Err(bad(format!(
                    "keyframe {i}: times must increase ({} after {prev})",
                    k.t
                )));
            }
            let vals = [
                k.x,
                k.y,
                k.yaw,
                k.pitch,
                k.roll,
                k.q1,
                k.q2,
                k.truck_x,
                k.truck_y,
                k.truck_yaw,
            ];
            for (c, v) in cur.iter_mut().zip(vals) {
                if let Some(v) = v {
                    if !v.is_finite() {
                        return Err(bad(format!("keyframe {i}: non-finite value")));
                    }
                    *c = v;
                }
            }
            times.push(k.t);
            states.push(cur);
        }
        let last = *times.last().unwrap_or(&0.0);
        let duration = file.duration.unwrap_or(last);
        if !(duration.is_finite() && duration >= last && duration > 0.0) {
            return Err(bad(format!(
                "duration {duration} must be positive and at least the last keyframe's time {last}"
            )));
        }
        Ok(Self {
            name: file.name,
            description: file.description,
            interpolation: file.interpolation,
            duration,
            times,
            states,
        })
    }

    /// Checks every keyframe's joint angles against the true machine's limits.
    pub fn check_joint_limits(&self, lhd: &LhdConfig) -> Result<(), SimError> {
        for (t, s) in self.times.iter().zip(&self.states) {
            let (q1, q2) = (s[5], s[6]);
            if q1 < lhd.q1_range[0] - 1e-9 || q1 > lhd.q1_range[1] + 1e-9 {
                return Err(SimError::Scenario(format!(
                    "{}: q1 = {q1} at t = {t} is outside {:?}",
                    self.name, lhd.q1_range
                )));
            }
            if q2 < lhd.q2_range[0] - 1e-9 || q2 > lhd.q2_range[1] + 1e-9 {
                return Err(SimError::Scenario(format!(
                    "{}: q2 = {q2} at t = {t} is outside {:?}",
                    self.name, lhd.q2_range
                )));
            }
        }
        Ok(())
    }

    /// The scenario's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Its description.
    pub fn description(&self) -> &str {
        &self.description
    }

    /// Its length, s.
    pub fn duration(&self) -> f64 {
        self.duration
    }

    /// The state at time `t` (clamped to the keyframes' span).
    pub fn state_at(&self, t: f64) -> WorldState {
        let n = self.times.len();
        if n == 1 || t <= self.times[0] {
            return from_array(&self.states[0]);
        }
        if t >= self.times[n - 1] {
            return from_array(&self.states[n - 1]);
        }
        // First keyframe strictly after t.
        let k = self.times.partition_point(|&tk| tk <= t);
        let (t0, t1) = (self.times[k - 1], self.times[k]);
        let mut u = (t - t0) / (t1 - t0);
        if self.interpolation == Interpolation::Smoothstep {
            u = u * u * (3.0 - 2.0 * u);
        }
        let (a, b) = (&self.states[k - 1], &self.states[k]);
        let mut out = [0.0; FIELDS];
        for i in 0..FIELDS {
            out[i] = a[i] + (b[i] - a[i]) * u;
        }
        from_array(&out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parking() -> PlanarPose {
        PlanarPose {
            x: 16.0,
            y: 0.0,
            yaw: 0.0,
        }
    }

    #[test]
    fn fields_carry_forward_and_interpolate() {
        let file: ScenarioFile = toml::from_str(
            r#"
            name = "t"
            [[keyframes]]
            t = 0.0
            x = 1.0
            q1 = -0.4
            [[keyframes]]
            t = 2.0
            x = 3.0
            [[keyframes]]
            t = 4.0
            q1 = 0.4
            truck_x = 20.0
            "#,
        )
        .unwrap();
        let s = Scenario::new(file, parking()).unwrap();
        assert_eq!(s.duration(), 4.0);
        let m = s.state_at(1.0);
        assert_eq!(m.machine.x, 2.0);
        assert_eq!(m.machine.q1, -0.4);
        assert_eq!(m.truck.x, 16.0);
        let m = s.state_at(3.0);
        assert_eq!(m.machine.x, 3.0);
        assert!((m.machine.q1 - 0.0).abs() < 1e-12);
        assert!((m.truck.x - 18.0).abs() < 1e-12);
        assert_eq!(s.state_at(-1.0).machine.x, 1.0);
        assert_eq!(s.state_at(99.0).machine.q1, 0.4);
    }

    #[test]
    fn bad_scenarios_are_rejected() {
        let file = ScenarioFile {
            name: "bad".into(),
            description: String::new(),
            interpolation: Interpolation::Linear,
            duration: None,
            keyframes: vec![
                Keyframe {
                    t: 1.0,
                    ..Default::default()
                },
                Keyframe {
                    t: 1.0,
                    ..Default::default()
                },
            ],
        };
        assert!(matches!(
            Scenario::new(file, parking()),
            Err(SimError::Scenario(_))
        ));
        assert!(toml::from_str::<ScenarioFile>("name = \"x\"\nkeyframes = []\nbogus = 1").is_err());
    }
}
