//! The simulation: a configured world playing a scenario, queried by time.
//!
//! Every query is a pure function of `(config, scenario, seed, t)`: no hidden state, so two
//! processes (or the evaluation tool in-process) that ask about the same instant get the same
//! answer, bit for bit.

use nalgebra::{Isometry3, Point3, UnitQuaternion};

use crate::SimError;
use crate::config::Body;
use crate::config::{PlanarPose, SimConfig};
use crate::inclinometer::{self, InclinationSample};
use crate::key::KeyPath;
use crate::lhd::{LhdModel, LhdPoses, MachineState};
use crate::lidar::{Frame, Hit, Lidar, Target, View};
use crate::noise::hash;
use crate::scenario::{PoseFrame, Scenario, WorldState};
use crate::scene::Scene;
use crate::truck::{TruckModel, truck_pose_3d};
use crate::truth::{self, ClassClearances, Clearance};

/// Ground truth at one instant.
#[derive(Clone, Debug, PartialEq)]
pub struct Truth {
    /// Scenario time, s.
    pub t: f64,
    /// True machine state (joint angles, pose, pitch and roll).
    pub machine: MachineState,
    /// True truck pose in the world.
    pub truck: PlanarPose,
    /// Tooth tip in the base frame `B`, m.
    pub tooth_tip_base: Point3<f64>,
    /// Tooth tip in the world, m.
    pub tooth_tip_world: Point3<f64>,
    /// `T_BK`: the bucket frame in the base frame.
    pub bucket_in_base: Isometry3<f64>,
    /// Bucket to tunnel (walls, roof, floor, end faces and pile).
    pub tunnel: Clearance,
    /// Bucket to truck.
    pub truck_clearance: Clearance,
    /// Bucket to each class (walls, roof, floor, pile, truck, machine), each with its closest
    /// pair. `tunnel` is the least of walls, roof, floor and pile; `truck_clearance` is `truck`.
    pub classes: ClassClearances,
}

/// What the truck's pose publisher says at one instant (see `[truck_pose_source]`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TruckPoseEstimate {
    /// The estimated `T_WT`.
    pub in_world: Isometry3<f64>,
    /// The estimated `T_BT` (relative to the LHD's base at the instant it describes).
    pub in_base: Isometry3<f64>,
    /// Its stamp, s of scenario time: the instant it describes (`stamp = "measured"`) or the
    /// instant it is published (`"published"`).
    pub stamp: f64,
    /// The instant it describes, s.
    pub describes: f64,
}

/// A simulated world playing a scenario.
#[derive(Debug)]
pub struct Simulation {
    config: SimConfig,
    scenario: Scenario,
    seed: u64,
    scene: Scene,
    lhd: LhdModel,
    truck: TruckModel,
    /// The LiDARs: `[lidar]` first, then `[[lidars]]`.
    lidars: Vec<Lidar>,
    /// Per LiDAR: the machine's frames it must cast (those not rigid with it), with their labels.
    moving_frames: Vec<Vec<MachineFrame>>,
}

/// One of the machine's frames, cast as a moving body by a LiDAR it is not rigid with.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum MachineFrame {
    Front,
    Rear,
    /// Both (the rosette: nothing is rigid with its changing rays; no articulation).
    Chassis,
}

impl Simulation {
    /// Builds the world (meshes and BVHs, well under a second at the default resolution).
    pub fn new(config: SimConfig, scenario: Scenario, seed: u64) -> Result<Self, SimError> {
        config.validate()?;
        scenario.check_joint_limits(&config.lhd)?;
        let scene = Scene::new(&config.scene)?;
        let lhd = LhdModel::new(&config.lhd)?;
        let truck = TruckModel::new(&config.truck, hash(&[config.scene.seed, 6]))?;
        check_truck_on_the_floor(&scenario, &truck)?;
        let articulates = scenario.articulates();
        let mut lidars = Vec::new();
        let mut moving_frames = Vec::new();
        for (i, c) in config.sensors()?.iter().enumerate() {
            let mut lidar = Lidar::try_new(c).map_err(|m| SimError::ConfigValue {
                key: if i == 0 {
                    KeyPath::dotted("lidar")
                } else {
                    KeyPath::default().key("lidars").index(i - 1)
                },
                message: m,
            })?;
            // The frame the sensor is on moves with it: its returns are the same every scan
            // (both frames when the machine does not articulate). The other frame of an
            // articulating machine is cast like the other bodies; so is everything for the
            // rosette, whose rays change from scan to scan.
            let (rigid, other, frame) = match (articulates, c.body) {
                (false, _) => (&lhd.chassis, None, MachineFrame::Chassis),
                (true, Body::Front) => (
                    &lhd.front_frame,
                    Some(MachineFrame::Rear),
                    MachineFrame::Front,
                ),
                (true, Body::Rear) => (
                    &lhd.rear_frame,
                    Some(MachineFrame::Front),
                    MachineFrame::Rear,
                ),
            };
            let mut moving: Vec<MachineFrame> = other.into_iter().collect();
            if !lidar.attach_rigid(rigid, Hit::Chassis) {
                moving.insert(0, frame);
            }
            lidars.push(lidar);
            moving_frames.push(moving);
        }
        Ok(Self {
            config,
            scenario,
            seed,
            scene,
            lhd,
            truck,
            lidars,
            moving_frames,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &SimConfig {
        &self.config
    }

    /// The scenario.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// The sensor-noise seed.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// The static scene.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The LHD's true model.
    pub fn lhd(&self) -> &LhdModel {
        &self.lhd
    }

    /// The truck's model.
    pub fn truck(&self) -> &TruckModel {
        &self.truck
    }

    /// The first LiDAR (`[lidar]`).
    pub fn lidar(&self) -> &Lidar {
        &self.lidars[0]
    }

    /// Every LiDAR: `[lidar]` first, then `[[lidars]]` in order.
    pub fn lidars(&self) -> &[Lidar] {
        &self.lidars
    }

    /// Scenario length, s.
    pub fn duration(&self) -> f64 {
        self.scenario.duration()
    }

    /// Everything that moves, at scenario time `t`: the scenario's keyframes, with the front
    /// frame placed from the rear frame's pose when the scenario gives that (`pose_frame =
    /// "rear"`), and on a graded floor the machine's and the truck's height, pitch and roll from
    /// the terrain under them (the keyframes' pitch, roll and truck height are added to those).
    pub fn world_at(&self, t: f64) -> WorldState {
        let mut w = self.scenario.state_at(t);
        let m = &mut w.machine;
        if self.scenario.pose_frame() == PoseFrame::Rear {
            (m.x, m.y, m.yaw) = self.lhd.front_from_rear(m.x, m.y, m.yaw, m.articulation);
        }
        let terrain = self.scene.terrain();
        if !terrain.is_level() {
            let (pitch, roll) = terrain.attitude(m.x, m.y, m.yaw);
            m.z = terrain.height(m.x, m.y);
            m.pitch += pitch;
            m.roll += roll;
            let tr = w.truck;
            let (pitch, roll) = terrain.attitude(tr.x, tr.y, tr.yaw);
            w.truck_attitude.z += terrain.height(tr.x, tr.y);
            w.truck_attitude.pitch += pitch;
            w.truck_attitude.roll += roll;
        }
        w
    }

    /// The machine's true state at `t`.
    pub fn state_at(&self, t: f64) -> MachineState {
        self.world_at(t).machine
    }

    /// World poses of the LHD's bodies at `t`.
    pub fn lhd_poses(&self, t: f64) -> LhdPoses {
        self.lhd.poses(&self.state_at(t))
    }

    /// `T_WT` at `t`.
    pub fn truck_in_world(&self, t: f64) -> Isometry3<f64> {
        let w = self.world_at(t);
        truck_pose_3d(&w.truck, &w.truck_attitude)
    }

    /// `T_BT`: the truck in the LHD's base frame at `t` (the true pose; what `TRUCK_POSE`
    /// carries from an exact source).
    pub fn truck_pose_in_base(&self, t: f64) -> Isometry3<f64> {
        let w = self.world_at(t);
        w.machine.base_pose().inverse() * truck_pose_3d(&w.truck, &w.truck_attitude)
    }

    /// `T_WL` of the first LiDAR at `t`.
    pub fn lidar_in_world(&self, t: f64) -> Isometry3<f64> {
        self.sensor_in_world(0, &self.world_at(t))
    }

    /// `T_WL` of LiDAR `i` in the state `w`.
    pub fn sensor_in_world(&self, i: usize, w: &WorldState) -> Isometry3<f64> {
        let lidar = &self.lidars[i];
        let poses = self.lhd.poses(&w.machine);
        match lidar.config().body {
            Body::Front => poses.base * lidar.mount(),
            Body::Rear => poses.rear * lidar.mount(),
        }
    }

    /// Scan period of the first LiDAR, s.
    pub fn lidar_period(&self) -> f64 {
        1.0 / self.config.lidar.rate_hz
    }

    /// The first LiDAR's scan captured at scenario time `t`. Its noise depends only on
    /// `(seed, t rounded to the microsecond)`.
    pub fn lidar_frame(&self, t: f64) -> Frame {
        self.lidar_frame_keyed(t, (t * 1e6).round() as i64)
    }

    /// The first LiDAR's scan at scenario time `t` with its noise drawn from `(seed, noise_key)`;
    /// a publisher that loops a scenario keys each scan by its wall-clock stamp so loops differ.
    pub fn lidar_frame_keyed(&self, t: f64, noise_key: i64) -> Frame {
        self.sensor_frame_keyed(0, t, noise_key)
    }

    /// LiDAR `i`'s scan captured at scenario time `t` (its rays from `t` on when they fire over
    /// time): points in that sensor's frame, its id, its stamp with its clock offset, each
    /// point's firing time. Noise from `(seed of sensor i, t to the microsecond)`.
    pub fn sensor_frame(&self, i: usize, t: f64) -> Frame {
        self.sensor_frame_keyed(i, t, (t * 1e6).round() as i64)
    }

    /// Every LiDAR's scan at `t`.
    pub fn lidar_frames(&self, t: f64) -> Vec<Frame> {
        (0..self.lidars.len())
            .map(|i| self.sensor_frame(i, t))
            .collect()
    }

    /// LiDAR `i`'s scan at `t` with its noise drawn from `(seed of sensor i, noise_key)`; the
    /// first sensor's seed is the simulation's, the others' are derived from it.
    pub fn sensor_frame_keyed(&self, i: usize, t: f64, noise_key: i64) -> Frame {
        let lidar = &self.lidars[i];
        let views = self.views(i, t);
        let seed = if i == 0 {
            self.seed
        } else {
            hash(&[self.seed, i as u64, 0x5e45])
        };
        lidar.scan_views(&views, seed, noise_key, t)
    }

    /// The time slices' views of LiDAR `i`'s scan at `t`: the sensor and the bodies at each
    /// slice's instant.
    pub fn views(&self, i: usize, t: f64) -> Vec<View<'_>> {
        self.lidars[i]
            .slice_times()
            .into_iter()
            .map(|dt| {
                let w = self.world_at(t + dt);
                View {
                    lidar_in_world: self.sensor_in_world(i, &w),
                    targets: self.sensor_targets(i, &w),
                }
            })
            .collect()
    }

    /// Noise-free nearest hit (range, label) of every ray of the first LiDAR's scan at `t`,
    /// row-major, all rays at `t`: what the surfaces alone return, before dust, dropouts, range
    /// noise and the range limits.
    pub fn lidar_exact(&self, t: f64) -> Vec<Option<(f64, Hit)>> {
        let w = self.world_at(t);
        self.lidars[0].cast_scan(&self.sensor_in_world(0, &w), &self.lidar_targets(&w))
    }

    /// The first LiDAR's targets in the state `w` (see [`sensor_targets`](Self::sensor_targets)).
    pub fn lidar_targets(&self, w: &WorldState) -> Vec<Target<'_>> {
        self.sensor_targets(0, w)
    }

    /// The moving and static meshes LiDAR `i`'s rays are cast against, nearest first, in the
    /// state `w` (the frames rigid with the sensor are cast once at start-up and are not among
    /// them).
    pub fn sensor_targets(&self, i: usize, w: &WorldState) -> Vec<Target<'_>> {
        let poses = self.lhd.poses(&w.machine);
        let id = Isometry3::identity();
        let mut targets = vec![
            Target {
                mesh: &self.lhd.bucket,
                pose: poses.bucket,
                hit: Hit::Bucket,
            },
            Target {
                mesh: &self.lhd.boom,
                pose: poses.boom,
                hit: Hit::Boom,
            },
            Target {
                mesh: &self.truck.mesh,
                pose: truck_pose_3d(&w.truck, &w.truck_attitude),
                hit: Hit::Truck,
            },
            Target {
                mesh: &self.scene.tunnel,
                pose: id,
                hit: Hit::Tunnel,
            },
            Target {
                mesh: &self.scene.pile,
                pose: id,
                hit: Hit::Pile,
            },
        ];
        if let Some(p) = &self.scene.pillars {
            targets.push(Target {
                mesh: p,
                pose: id,
                hit: Hit::Tunnel,
            });
        }
        for f in &self.moving_frames[i] {
            let (mesh, pose) = match f {
                MachineFrame::Front => (&self.lhd.front_frame, poses.base),
                MachineFrame::Rear => (&self.lhd.rear_frame, poses.rear),
                MachineFrame::Chassis => (&self.lhd.chassis, poses.base),
            };
            targets.push(Target {
                mesh,
                pose,
                hit: Hit::Chassis,
            });
        }
        targets
    }

    /// Index of the inclinometer sample current at `t` (the latest at or before `t`).
    pub fn inclination_index(&self, t: f64) -> i64 {
        (t * self.config.inclinometers.rate_hz + 1e-9).floor() as i64
    }

    /// Inclinometer sample number `index` (taken at `index / rate`).
    pub fn inclination_sample(&self, index: i64) -> InclinationSample {
        inclinometer::sample(&self.config.inclinometers, self.seed, index, |t| {
            self.state_at(t)
        })
    }

    /// Inclinometer sample number `index` on a clock: the sample is taken at clock time
    /// `index * inclination_period_us()`, where the machine is in the state of scenario time
    /// `timeline.scenario_time(...)`. Its noise depends on `(seed, index)` only.
    pub fn inclination_sample_on(&self, timeline: &Timeline, index: i64) -> InclinationSample {
        let p = self.inclination_period_us();
        inclinometer::sample_indexed(&self.config.inclinometers, self.seed, index, |k| {
            self.state_at(timeline.scenario_time(k.saturating_mul(p)))
        })
    }

    /// Inclinometer sample period, whole microseconds.
    pub fn inclination_period_us(&self) -> i64 {
        ((1e6 / self.config.inclinometers.rate_hz).round() as i64).max(1)
    }

    /// LiDAR scan period, whole microseconds.
    pub fn lidar_period_us(&self) -> i64 {
        self.sensor_period_us(0)
    }

    /// LiDAR `i`'s scan period, whole microseconds.
    pub fn sensor_period_us(&self, i: usize) -> i64 {
        ((1e6 / self.lidars[i].config().rate_hz).round() as i64).max(1)
    }

    /// The latest inclinometer sample at `t`.
    pub fn inclinations(&self, t: f64) -> InclinationSample {
        self.inclination_sample(self.inclination_index(t))
    }

    /// What the truck pose's publisher says at scenario time `t`: the true pose `delay_s` earlier
    /// with its bias and white noise (drawn from `(seed, t to the microsecond)`), stamped as
    /// configured. Without `[truck_pose_source]`: the true pose at `t`, stamped `t`.
    pub fn truck_pose_estimate(&self, t: f64) -> TruckPoseEstimate {
        let Some(src) = &self.config.truck_pose_source else {
            let w = self.world_at(t);
            let t_wt = truck_pose_3d(&w.truck, &w.truck_attitude);
            return TruckPoseEstimate {
                in_world: t_wt,
                in_base: w.machine.base_pose().inverse() * t_wt,
                stamp: t,
                describes: t,
            };
        };
        let at = t - src.delay_s;
        let w = self.world_at(at);
        let key = (t * 1e6).round() as i64;
        let g = |k: u64| {
            let h1 = hash(&[self.seed, 0x7a, key as u64, k, 1]);
            let h2 = hash(&[self.seed, 0x7a, key as u64, k, 2]);
            let u1 = ((h1 >> 11) as f64 + 0.5) / (1u64 << 53) as f64;
            let u2 = (h2 >> 11) as f64 / (1u64 << 53) as f64;
            (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
        };
        let b = src.position_bias;
        let err = Isometry3::from_parts(
            nalgebra::Translation3::new(
                b[0] + src.position_noise * g(0),
                b[1] + src.position_noise * g(1),
                b[2] + src.position_noise * g(2),
            ),
            UnitQuaternion::from_axis_angle(
                &nalgebra::Vector3::z_axis(),
                src.yaw_bias + src.yaw_noise * g(3),
            ),
        );
        let t_wt = truck_pose_3d(&w.truck, &w.truck_attitude) * err;
        TruckPoseEstimate {
            in_world: t_wt,
            in_base: w.machine.base_pose().inverse() * t_wt,
            stamp: match src.stamp {
                crate::config::PoseStamp::Measured => at,
                crate::config::PoseStamp::Published => t,
            },
            describes: at,
        }
    }

    /// Ground truth at `t`.
    pub fn truth(&self, t: f64) -> Truth {
        let w = self.world_at(t);
        let m = w.machine;
        let poses = self.lhd.poses(&m);
        let tip_base = self.lhd.tooth_tip_in_base(m.q1, m.q2);
        let truck_pose = truck_pose_3d(&w.truck, &w.truck_attitude);
        let classes =
            truth::class_clearances(&self.lhd, &poses, &self.scene, &self.truck, &truck_pose);
        Truth {
            t,
            machine: m,
            truck: w.truck,
            tooth_tip_base: tip_base,
            tooth_tip_world: poses.base * tip_base,
            bucket_in_base: self.lhd.bucket_in_base(m.q1, m.q2),
            tunnel: truth::tunnel_clearance(&self.lhd, &poses.bucket, &self.scene),
            truck_clearance: classes.truck.clone(),
            classes,
        }
    }
}

/// Every check a run's inputs get before its world is built (configuration ranges, the
/// scenario's values and joint limits, a truck above the floor), without building any mesh but
/// the truck's boxes: for loaders that want to report a bad file before running anything.
pub fn check_run(config: &SimConfig, file: &crate::ScenarioFile) -> Result<(), SimError> {
    config.validate()?;
    let scenario = Scenario::new(file.clone(), config.scene.truck_pose)?;
    scenario.check_joint_limits(&config.lhd)?;
    let truck = TruckModel::new(&config.truck, 0)?;
    check_truck_on_the_floor(&scenario, &truck)
}

/// A truck standing below the floor (its height, or its lowest part after the variation): an
/// error naming the keyframe's `truck_z`, or the variation's `raise`.
fn check_truck_on_the_floor(scenario: &Scenario, truck: &TruckModel) -> Result<(), SimError> {
    let lowest = truck
        .boxes
        .iter()
        .map(|(_, b)| b.min[2])
        .fold(f64::INFINITY, f64::min);
    const TOL: f64 = 0.05;
    if lowest < -TOL {
        return Err(SimError::ConfigValue {
            key: KeyPath::dotted("truck.variation.raise"),
            message: format!(
                "puts the truck's lowest part {:.3} m under the floor",
                -lowest
            ),
        });
    }
    for (i, (t, w)) in scenario.keyframe_states().enumerate() {
        let z = w.truck_attitude.z;
        if z < -TOL || lowest + z < -TOL {
            return Err(SimError::ScenarioValue {
                scenario: scenario.name().to_string(),
                key: KeyPath::default().key("keyframes").index(i).key("truck_z"),
                message: if z < -TOL {
                    format!(
                        "truck_z = {z} at t = {t} puts the truck's wheels (its frame's origin, on \
                         the ground) {:.3} m under the floor",
                        -z
                    )
                } else {
                    format!(
                        "truck_z = {z} at t = {t} puts the truck's lowest part {:.3} m under the floor",
                        -(lowest + z)
                    )
                },
            });
        }
    }
    Ok(())
}

/// Maps a clock in microseconds (e.g. since the Unix epoch) to scenario time.
///
/// Two processes that share a timeline agree on the scenario's state at every clock instant, with
/// no communication: the publishers use `start_utime = 0` (the Unix epoch) by default and loop,
/// so scenario time is wall-clock time modulo the scenario's length.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Timeline {
    /// Clock time of scenario time 0, microseconds.
    pub start_utime: i64,
    /// Scenario length, microseconds (at least 1).
    pub duration_us: i64,
    /// Repeat the scenario; otherwise hold its first state before the start and its last after.
    pub looped: bool,
}

impl Timeline {
    /// A timeline for a scenario of `duration` seconds starting at `start_utime`.
    pub fn new(start_utime: i64, duration: f64, looped: bool) -> Self {
        Self {
            start_utime,
            duration_us: ((duration * 1e6).round() as i64).max(1),
            looped,
        }
    }

    /// Scenario time (s) at clock time `utime`.
    pub fn scenario_time(&self, utime: i64) -> f64 {
        let d = utime.saturating_sub(self.start_utime);
        let us = if self.looped {
            d.rem_euclid(self.duration_us)
        } else {
            d.clamp(0, self.duration_us)
        };
        us as f64 / 1e6
    }

    /// How many times the scenario has restarted at `utime` (0 during the first run).
    pub fn loop_index(&self, utime: i64) -> i64 {
        utime
            .saturating_sub(self.start_utime)
            .div_euclid(self.duration_us)
    }
}

/// Quaternion as (w, x, y, z), the wire order of the messages.
pub fn quaternion_wxyz(q: &UnitQuaternion<f64>) -> [f64; 4] {
    [q.w, q.i, q.j, q.k]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timeline_loops_on_the_epoch_and_holds_when_not_looped() {
        let tl = Timeline::new(0, 20.0, true);
        assert_eq!(tl.scenario_time(1_700_000_003_500_000), 3.5);
        assert_eq!(tl.loop_index(1_700_000_003_500_000), 85_000_000);
        assert_eq!(tl.scenario_time(-1_000_000), 19.0);
        let once = Timeline::new(5_000_000, 20.0, false);
        assert_eq!(once.scenario_time(0), 0.0);
        assert_eq!(once.scenario_time(7_000_000), 2.0);
        assert_eq!(once.scenario_time(90_000_000), 20.0);
    }
}
