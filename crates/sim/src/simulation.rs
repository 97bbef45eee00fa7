//! The simulation: a configured world playing a scenario, queried by time.
//!
//! Every query is a pure function of `(config, scenario, seed, t)`: no hidden state, so two
//! processes (or the evaluation tool in-process) that ask about the same instant get the same
//! answer, bit for bit.

use nalgebra::{Isometry3, Point3, UnitQuaternion};

use crate::SimError;
use crate::config::{PlanarPose, SimConfig};
use crate::inclinometer::{self, InclinationSample};
use crate::lhd::{LhdModel, LhdPoses, MachineState};
use crate::lidar::{Frame, Hit, Lidar, Target};
use crate::scenario::{Scenario, WorldState};
use crate::scene::Scene;
use crate::truck::{TruckModel, truck_pose};
use crate::truth::{self, Clearance};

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
    lidar: Lidar,
}

impl Simulation {
    /// Builds the world (meshes and BVHs, well under a second at the default resolution).
    pub fn new(config: SimConfig, scenario: Scenario, seed: u64) -> Result<Self, SimError> {
        config.validate()?;
        scenario.check_joint_limits(&config.lhd)?;
        let scene = Scene::new(&config.scene)?;
        let lhd = LhdModel::new(&config.lhd)?;
        let truck = TruckModel::new(&config.truck)?;
        let lidar = Lidar::new(&config.lidar);
        Ok(Self {
            config,
            scenario,
            seed,
            scene,
            lhd,
            truck,
            lidar,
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

    /// The LiDAR model.
    pub fn lidar(&self) -> &Lidar {
        &self.lidar
    }

    /// Scenario length, s.
    pub fn duration(&self) -> f64 {
        self.scenario.duration()
    }

    /// Everything that moves, at scenario time `t`.
    pub fn world_at(&self, t: f64) -> WorldState {
        self.scenario.state_at(t)
    }

    /// The machine's true state at `t`.
    pub fn state_at(&self, t: f64) -> MachineState {
        self.scenario.state_at(t).machine
    }

    /// World poses of the LHD's bodies at `t`.
    pub fn lhd_poses(&self, t: f64) -> LhdPoses {
        self.lhd.poses(&self.state_at(t))
    }

    /// `T_WT` at `t`.
    pub fn truck_in_world(&self, t: f64) -> Isometry3<f64> {
        truck_pose(&self.scenario.state_at(t).truck)
    }

    /// `T_BT`: the truck in the LHD's base frame at `t` (what `TRUCK_POSE` carries).
    pub fn truck_pose_in_base(&self, t: f64) -> Isometry3<f64> {
        let w = self.scenario.state_at(t);
        w.machine.base_pose().inverse() * truck_pose(&w.truck)
    }

    /// `T_WL` at `t`.
    pub fn lidar_in_world(&self, t: f64) -> Isometry3<f64> {
        self.state_at(t).base_pose() * self.lidar.mount()
    }

    /// Scan period, s.
    pub fn lidar_period(&self) -> f64 {
        1.0 / self.config.lidar.rate_hz
    }

    /// The scan captured at scenario time `t` (all rays at that instant). Its noise depends only on
    /// `(seed, t rounded to the microsecond)`.
    pub fn lidar_frame(&self, t: f64) -> Frame {
        let w = self.scenario.state_at(t);
        let poses = self.lhd.poses(&w.machine);
        let id = Isometry3::identity();
        // Near, small bodies first: their hits shorten the search in the big tunnel BVH.
        let targets = [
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
                mesh: &self.lhd.chassis,
                pose: poses.base,
                hit: Hit::Chassis,
            },
            Target {
                mesh: &self.truck.mesh,
                pose: truck_pose(&w.truck),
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
        let key = (t * 1e6).round() as i64;
        self.lidar.scan(
            &(poses.base * self.lidar.mount()),
            &targets,
            self.seed,
            key,
            t,
        )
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

    /// The latest inclinometer sample at `t`.
    pub fn inclinations(&self, t: f64) -> InclinationSample {
        self.inclination_sample(self.inclination_index(t))
    }

    /// Ground truth at `t`.
    pub fn truth(&self, t: f64) -> Truth {
        let w = self.scenario.state_at(t);
        let m = w.machine;
        let poses = self.lhd.poses(&m);
        let tip_base = self.lhd.tooth_tip_in_base(m.q1, m.q2);
        Truth {
            t,
            machine: m,
            truck: w.truck,
            tooth_tip_base: tip_base,
            tooth_tip_world: poses.base * tip_base,
            bucket_in_base: self.lhd.bucket_in_base(m.q1, m.q2),
            tunnel: truth::tunnel_clearance(&self.lhd, &poses.bucket, &self.scene),
            truck_clearance: truth::truck_clearance(
                &self.lhd,
                &poses.bucket,
                &self.truck,
                &truck_pose(&w.truck),
            ),
        }
    }
}

/// Quaternion as (w, x, y, z), the wire order of the messages.
pub fn quaternion_wxyz(q: &UnitQuaternion<f64>) -> [f64; 4] {
    [q.w, q.i, q.j, q.k]
}
