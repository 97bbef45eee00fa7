//! Scenarios: machine and truck motion as time-parameterised keyframes.
//!
//! A keyframe gives the time and any of the state's fields; a field left out keeps the value of
//! the previous keyframe (the first keyframe's missing fields are 0, the truck's its parking pose
//! from the scene). Between keyframes every field is interpolated, linearly or with a smoothstep
//! (zero velocity at each keyframe). Before the first keyframe and after the last the state holds.
//!
//! The state here is what the keyframes say. The world adds to it what the terrain decides (the
//! machine's and the truck's height, pitch and roll on a graded floor) and, with
//! `pose_frame = "rear"`, where the front frame is for the rear frame's pose and the articulation
//! (see `Simulation::world_at`).

use serde::Deserialize;

use crate::SimError;
use crate::config::{LhdConfig, PlanarPose};
use crate::key::KeyPath;
use crate::lhd::MachineState;

/// Which body the keyframes' `x`, `y` and `yaw` place.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum PoseFrame {
    /// The front frame's base `B` (the default, and the meaning of every scenario before
    /// articulation existed): an articulation angle swings the rear frame about the joint.
    #[default]
    Front,
    /// The rear frame (its reference coincides with `B` at zero articulation): an articulation
    /// angle swings the front frame, with the boom, the bucket and a front-mounted LiDAR.
    Rear,
}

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
    /// Articulation angle, rad: the front frame turned left (counter-clockwise seen from above)
    /// relative to the rear frame, about the joint at `lhd.articulation_joint`.
    pub articulation: Option<f64>,
    /// Truck height above the floor under its origin, m (added to the terrain's).
    pub truck_z: Option<f64>,
    /// Truck pitch, rad, positive nose (cab) up (added to the terrain's).
    pub truck_pitch: Option<f64>,
    /// Truck roll, rad, positive left side up (added to the terrain's).
    pub truck_roll: Option<f64>,
}

impl Keyframe {
    /// The fields a keyframe may give besides `t`, as written in a file.
    pub const FIELDS: [&'static str; 14] = [
        "x",
        "y",
        "yaw",
        "pitch",
        "roll",
        "q1",
        "q2",
        "truck_x",
        "truck_y",
        "truck_yaw",
        "articulation",
        "truck_z",
        "truck_pitch",
        "truck_roll",
    ];

    /// The field named `name` (one of [`FIELDS`](Self::FIELDS)), for generators.
    pub fn field_mut(&mut self, name: &str) -> Option<&mut Option<f64>> {
        Some(match name {
            "x" => &mut self.x,
            "y" => &mut self.y,
            "yaw" => &mut self.yaw,
            "pitch" => &mut self.pitch,
            "roll" => &mut self.roll,
            "q1" => &mut self.q1,
            "q2" => &mut self.q2,
            "truck_x" => &mut self.truck_x,
            "truck_y" => &mut self.truck_y,
            "truck_yaw" => &mut self.truck_yaw,
            "articulation" => &mut self.articulation,
            "truck_z" => &mut self.truck_z,
            "truck_pitch" => &mut self.truck_pitch,
            "truck_roll" => &mut self.truck_roll,
            _ => return None,
        })
    }

    fn values(&self) -> [Option<f64>; FIELDS] {
        [
            self.x,
            self.y,
            self.yaw,
            self.pitch,
            self.roll,
            self.q1,
            self.q2,
            self.truck_x,
            self.truck_y,
            self.truck_yaw,
            self.articulation,
            self.truck_z,
            self.truck_pitch,
            self.truck_roll,
        ]
    }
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
    /// Which body the keyframes place (`front`, the default, or `rear`).
    #[serde(default)]
    pub pose_frame: PoseFrame,
    /// Optional length, s (at least the last keyframe's time); publishers loop over it.
    pub duration: Option<f64>,
    /// The keyframes, in increasing time.
    pub keyframes: Vec<Keyframe>,
    /// Overrides of the simulator configuration this scenario needs (its world and sensors):
    /// `"scene.roughness" = 0.1`, `"lidar.position" = [-2.0, 0.0, 2.6]`. The programs apply them
    /// over `config/sim.toml` and before their own `--set`; the library does not read them.
    #[serde(default)]
    pub sim: toml::Table,
}

impl ScenarioFile {
    /// The `[sim]` overrides as `KEY=VALUE` strings, in key order.
    pub fn sim_set(&self) -> Vec<String> {
        let mut keys: Vec<&String> = self.sim.keys().collect();
        keys.sort();
        keys.into_iter()
            .map(|k| format!("{k}={}", crate::montecarlo::format_value(&self.sim[k])))
            .collect()
    }
}

/// Everything that moves, at one instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WorldState {
    /// The LHD.
    pub machine: MachineState,
    /// The truck, in the world.
    pub truck: PlanarPose,
    /// The truck's height, pitch and roll (zero on a level floor unless a scenario sets them).
    pub truck_attitude: TruckAttitude,
}

/// What the truck's pose has beyond a planar one.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TruckAttitude {
    /// Height of the truck frame's origin above the world's z = 0, m.
    pub z: f64,
    /// Pitch, rad, positive nose (cab) up.
    pub pitch: f64,
    /// Roll, rad, positive left side up.
    pub roll: f64,
}

const FIELDS: usize = 14;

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
            z: 0.0,
            articulation: a[10],
        },
        truck: PlanarPose {
            x: a[7],
            y: a[8],
            yaw: a[9],
        },
        truck_attitude: TruckAttitude {
            z: a[11],
            pitch: a[12],
            roll: a[13],
        },
    }
}

/// A validated scenario: resolved keyframes ready to interpolate.
#[derive(Clone, Debug, PartialEq)]
pub struct Scenario {
    name: String,
    description: String,
    interpolation: Interpolation,
    pose_frame: PoseFrame,
    duration: f64,
    times: Vec<f64>,
    states: Vec<[f64; FIELDS]>,
}

impl Scenario {
    /// Resolves a scenario file against the truck's default parking pose.
    pub fn new(file: ScenarioFile, truck_parking: PlanarPose) -> Result<Self, SimError> {
        let name = file.name.clone();
        let bad = |key: KeyPath, message: String| SimError::ScenarioValue {
            scenario: name.clone(),
            key,
            message,
        };
        let kf = KeyPath::default().key("keyframes");
        if file.keyframes.is_empty() {
            return Err(bad(kf, "no keyframes".into()));
        }
        let mut cur = [0.0; FIELDS];
        cur[7] = truck_parking.x;
        cur[8] = truck_parking.y;
        cur[9] = truck_parking.yaw;
        let mut times = Vec::new();
        let mut states = Vec::new();
        for (i, k) in file.keyframes.iter().enumerate() {
            let at = kf.index(i);
            if !k.t.is_finite() || k.t < 0.0 {
                return Err(bad(at.key("t"), "t must be finite and >= 0".into()));
            }
            if let Some(&prev) = times.last()
                && k.t <= prev
            {
                return Err(bad(
                    at.key("t"),
                    format!("times must increase ({} after {prev})", k.t),
                ));
            }
            for ((c, v), field) in cur.iter_mut().zip(k.values()).zip(Keyframe::FIELDS) {
                if let Some(v) = v {
                    if !v.is_finite() {
                        return Err(bad(at.key(field), "non-finite value".into()));
                    }
                    *c = v;
                }
            }
            let (art, pitch, roll) = (cur[10], cur[12], cur[13]);
            let quarter = std::f64::consts::FRAC_PI_4;
            for (v, field, limit) in [
                (art, "articulation", 0.8),
                (pitch, "truck_pitch", quarter),
                (roll, "truck_roll", quarter),
                (cur[3], "pitch", quarter),
                (cur[4], "roll", quarter),
            ] {
                if v.abs() > limit {
                    return Err(bad(
                        at.key(field),
                        format!("{v} rad is outside [-{limit}, {limit}]"),
                    ));
                }
            }
            times.push(k.t);
            states.push(cur);
        }
        let last = *times.last().unwrap_or(&0.0);
        let duration = file.duration.unwrap_or(last);
        if !(duration.is_finite() && duration >= last && duration > 0.0) {
            return Err(bad(
                KeyPath::default().key("duration"),
                format!(
                    "duration {duration} must be positive and at least the last keyframe's time {last}"
                ),
            ));
        }
        Ok(Self {
            name: file.name,
            description: file.description,
            interpolation: file.interpolation,
            pose_frame: file.pose_frame,
            duration,
            times,
            states,
        })
    }

    /// Checks every keyframe's joint angles against the true machine's limits.
    pub fn check_joint_limits(&self, lhd: &LhdConfig) -> Result<(), SimError> {
        for (i, (t, s)) in self.times.iter().zip(&self.states).enumerate() {
            for (v, field, range) in [(s[5], "q1", lhd.q1_range), (s[6], "q2", lhd.q2_range)] {
                if v < range[0] - 1e-9 || v > range[1] + 1e-9 {
                    return Err(SimError::ScenarioValue {
                        scenario: self.name.clone(),
                        key: KeyPath::default().key("keyframes").index(i).key(field),
                        message: format!(
                            "{field} = {v} at t = {t} is outside the joint's range {range:?}"
                        ),
                    });
                }
            }
        }
        Ok(())
    }

    /// The keyframes' times and resolved states (every field, in [`Keyframe::FIELDS`] order),
    /// for checks against the world.
    pub fn keyframe_states(&self) -> impl Iterator<Item = (f64, WorldState)> + '_ {
        self.times
            .iter()
            .zip(&self.states)
            .map(|(t, s)| (*t, from_array(s)))
    }

    /// Which body the keyframes place.
    pub fn pose_frame(&self) -> PoseFrame {
        self.pose_frame
    }

    /// Whether any keyframe articulates the machine.
    pub fn articulates(&self) -> bool {
        self.states.iter().any(|s| s[10] != 0.0)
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
            pose_frame: PoseFrame::Front,
            sim: toml::Table::new(),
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
        let e = Scenario::new(file, parking()).unwrap_err();
        assert_eq!(
            e.key().map(|k| k.to_string()).as_deref(),
            Some("keyframes[1].t")
        );
        assert!(toml::from_str::<ScenarioFile>("name = \"x\"\nkeyframes = []\nbogus = 1").is_err());
    }
}
