//! One message of each kind, as the simulated publishers build it.

use lhd_msgs::{Inclination, LhdPose, PointCloud, SimTruth, TruckPose};
use lhd_sim::{Frame, Hit, InclinationSample, Simulation, quaternion_wxyz};
use nalgebra::Isometry3;

/// The id the simulated LiDAR's clouds carry (`point_cloud_t.frame`).
pub const LIDAR_ID: &str = "lidar";

/// `inclination_t` of one inclinometer sample, stamped `utime`.
pub fn inclination(s: &InclinationSample, utime: i64, seq: i64) -> Inclination {
    Inclination {
        utime,
        seq,
        boom_inclination: s.boom,
        bucket_inclination: s.bucket,
        chassis_pitch: s.pitch,
        chassis_roll: s.roll,
        boom_status: Inclination::STATUS_OK,
        bucket_status: Inclination::STATUS_OK,
        chassis_status: Inclination::STATUS_OK,
    }
}

fn parts(p: &Isometry3<f64>) -> ([f64; 3], [f64; 4]) {
    (
        [p.translation.x, p.translation.y, p.translation.z],
        quaternion_wxyz(&p.rotation),
    )
}

/// `truck_pose_t` published at scenario time `t` (clock time `utime`): what the truck's pose
/// source says then (`[truck_pose_source]`: the truck `delay_s` earlier, with its bias and
/// noise, stamped when it was measured or when published), in the world frame (it does not move
/// with the LHD). An exact source gives the true pose, stamped `utime`.
pub fn truck_pose(sim: &Simulation, t: f64, utime: i64, seq: i64) -> TruckPose {
    let est = sim.truck_pose_estimate(t);
    let (position, orientation) = parts(&est.in_world);
    TruckPose {
        utime: utime + ((est.stamp - t) * 1e6).round() as i64,
        seq,
        frame: TruckPose::FRAME_WORLD,
        position,
        orientation,
        status: TruckPose::STATUS_OK,
    }
}

/// `lhd_pose_t` at scenario time `t`: the LHD base frame in the world (what the machine's
/// localisation reports), stamped `utime`.
pub fn lhd_pose(sim: &Simulation, t: f64, utime: i64, seq: i64) -> LhdPose {
    let (position, orientation) = parts(&sim.state_at(t).base_pose());
    LhdPose {
        utime,
        seq,
        position,
        orientation,
        status: LhdPose::STATUS_OK,
    }
}

/// `sim_truth_t` at scenario time `t`, stamped `utime`.
pub fn truth(sim: &Simulation, t: f64, utime: i64, seq: i64) -> SimTruth {
    let tr = sim.truth(t);
    let m = tr.machine;
    SimTruth {
        utime,
        seq,
        scenario: sim.scenario().name().to_string(),
        boom_angle: m.q1,
        bucket_angle: m.q2,
        chassis_pitch: m.pitch,
        chassis_roll: m.roll,
        lhd_position: [m.x, m.y, 0.0],
        lhd_yaw: m.yaw,
        tooth_tip_base: tr.tooth_tip_base.coords.into(),
        tooth_tip_world: tr.tooth_tip_world.coords.into(),
        bucket_orientation: quaternion_wxyz(&tr.bucket_in_base.rotation),
        tunnel_distance: tr.tunnel.distance,
        truck_distance: tr.truck_clearance.distance,
        truck_part: tr.truck_clearance.part,
    }
}

/// The `point_cloud_t` role of what a ray hit.
pub fn role(h: Hit) -> i8 {
    match h {
        Hit::Tunnel | Hit::Pile => PointCloud::ROLE_ENVIRONMENT,
        Hit::Bucket => PointCloud::ROLE_BUCKET,
        Hit::Chassis | Hit::Boom => PointCloud::ROLE_MACHINE,
        Hit::Truck | Hit::Dust => PointCloud::ROLE_OTHER,
    }
}

/// `point_cloud_t` of points in the frame of the sensor `sensor`, stamped `utime`.
pub fn cloud(points: &[[f32; 3]], sensor: &str, utime: i64, seq: i64) -> PointCloud {
    PointCloud {
        utime,
        seq,
        frame: sensor.into(),
        num_points: points.len() as i32,
        x: points.iter().map(|p| p[0]).collect(),
        y: points.iter().map(|p| p[1]).collect(),
        z: points.iter().map(|p| p[2]).collect(),
        ..PointCloud::default()
    }
}

/// `point_cloud_t` of a simulated scan (with each point's role when `with_roles`).
pub fn scan(frame: &Frame, sensor: &str, utime: i64, seq: i64, with_roles: bool) -> PointCloud {
    let mut m = cloud(&frame.points, sensor, utime, seq);
    if with_roles {
        m.num_roles = frame.hits.len() as i32;
        m.role = frame.hits.iter().map(|h| role(*h)).collect();
    }
    m
}
