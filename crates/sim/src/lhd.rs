//! The LHD as the simulator sees it: its true geometry and the rigid transforms that pose it.
//!
//! Deliberately independent of `lhd-kinematics` (the detector's model): the conventions are the
//! ones in ARCHITECTURE.md, the numbers come from the simulator's own `[lhd]` configuration, so a
//! calibration error between the world and the detector is just a different number in a file.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use parry3d_f64::shape::TriMesh;

use crate::SimError;
use crate::config::{BoxConfig, LhdConfig};
use crate::mesh::{ConvexPart, MeshBuilder};

/// The machine's state: where the LHD stands and how its working device is set.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MachineState {
    /// Base origin, world x, m.
    pub x: f64,
    /// Base origin, world y, m.
    pub y: f64,
    /// Heading about world z, rad.
    pub yaw: f64,
    /// Front-frame pitch, rad, positive nose up.
    pub pitch: f64,
    /// Front-frame roll, rad, positive left side up.
    pub roll: f64,
    /// Boom joint angle, rad.
    pub q1: f64,
    /// Bucket joint angle, rad.
    pub q2: f64,
    /// Height of the base origin above the world's z = 0, m (the floor under it on a graded
    /// drift; 0 on the level floor).
    pub z: f64,
    /// Articulation angle, rad: the front frame turned left relative to the rear frame.
    pub articulation: f64,
}

/// `Rz(yaw) * Ry(-pitch) * Rx(roll)`: the attitude convention of ARCHITECTURE.md.
pub fn attitude(yaw: f64, pitch: f64, roll: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
        * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -pitch)
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), roll)
}

/// Rotation by `angle` about the base's -y axis (positive raises / curls).
fn about_minus_y(angle: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -angle)
}

impl MachineState {
    /// `T_WB`: the base frame in the world (its origin on the floor, at height `z`).
    pub fn base_pose(&self) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(self.x, self.y, self.z),
            attitude(self.yaw, self.pitch, self.roll),
        )
    }
}

/// The LHD's parts as meshes in their own body frames, and its true dimensions.
#[derive(Clone)]
pub struct LhdModel {
    config: LhdConfig,
    /// Front and rear frames, in `B` (at zero articulation).
    pub chassis: TriMesh,
    /// The front frame alone, in `B`.
    pub front_frame: TriMesh,
    /// The rear frame alone, in the rear frame's reference (`B` at zero articulation).
    pub rear_frame: TriMesh,
    /// The front and rear frames' convex boxes (in `B` and the rear reference), for distances.
    pub frame_parts: [ConvexPart; 2],
    /// The two boom arms, in the boom frame (origin at the pivot, x along the boom line).
    pub boom: TriMesh,
    /// Bucket and teeth, in `K`.
    pub bucket: TriMesh,
    /// The bucket's convex parts in `K` (shell and tooth bar), for exact distances.
    pub bucket_parts: Vec<ConvexPart>,
}

impl std::fmt::Debug for LhdModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LhdModel")
            .field("config", &self.config)
            .finish_non_exhaustive()
    }
}

impl LhdModel {
    /// Builds the meshes from the true geometry.
    pub fn new(config: &LhdConfig) -> Result<Self, SimError> {
        let id = Isometry3::identity();
        let mut chassis = MeshBuilder::default();
        let mut single = Vec::with_capacity(2);
        let mut frame_parts = Vec::with_capacity(2);
        for (b, what) in [
            (&config.front_frame, "front frame"),
            (&config.rear_frame, "rear frame"),
        ] {
            let p = ConvexPart::cuboid(b, what)?;
            chassis.append(&p.vertices, &p.indices, &id);
            let mut one = MeshBuilder::default();
            one.append(&p.vertices, &p.indices, &id);
            single.push(one.build(what, false)?);
            frame_parts.push(p);
        }
        let rear_frame = single.pop().expect("two frames");
        let front_frame = single.pop().expect("two frames");
        let [front_part, rear_part]: [ConvexPart; 2] = frame_parts
            .try_into()
            .map_err(|_| SimError::Mesh("chassis".into()))?;
        let mut boom = MeshBuilder::default();
        let (hw, ht) = (config.boom_arm_width / 2.0, config.boom_arm_thickness / 2.0);
        for side in [-1.0, 1.0] {
            let y = side * config.boom_arm_y;
            let b = BoxConfig {
                min: [0.0, y - hw, -ht],
                max: [config.boom_length, y + hw, ht],
            };
            let p = ConvexPart::cuboid(&b, "boom arm")?;
            boom.append(&p.vertices, &p.indices, &id);
        }
        let hwb = config.bucket_width / 2.0;
        let shell = ConvexPart::prism_xz(&config.bucket_profile, -hwb, hwb, "bucket")?;
        // The teeth: a bar from the cutting edge (the profile's vertex nearest the tooth tip) out to
        // the tooth tip's x, centred on the tip's z.
        let tip = config.tooth_tip;
        let edge = config
            .bucket_profile
            .iter()
            .copied()
            .min_by(|a, b| {
                let da = (a[0] - tip[0]).powi(2) + (a[1] - tip[2]).powi(2);
                let db = (b[0] - tip[0]).powi(2) + (b[1] - tip[2]).powi(2);
                da.total_cmp(&db)
            })
            .ok_or_else(|| SimError::Config("lhd.bucket_profile is empty".into()))?;
        let ht = config.tooth_thickness / 2.0;
        let teeth = ConvexPart::cuboid(
            &BoxConfig {
                min: [edge[0] - 0.05, -hwb, tip[2] - ht],
                max: [tip[0], hwb, tip[2] + ht],
            },
            "tooth bar",
        )?;
        let mut bucket = MeshBuilder::default();
        bucket.append(&shell.vertices, &shell.indices, &id);
        bucket.append(&teeth.vertices, &teeth.indices, &id);
        Ok(Self {
            config: config.clone(),
            chassis: chassis.build("chassis", false)?,
            front_frame,
            rear_frame,
            frame_parts: [front_part, rear_part],
            boom: boom.build("boom", false)?,
            bucket: bucket.build("bucket", false)?,
            bucket_parts: vec![shell, teeth],
        })
    }

    /// The true geometry.
    pub fn config(&self) -> &LhdConfig {
        &self.config
    }

    /// Boom frame in `B`: origin at the pivot, rotated by `q1` about -y.
    pub fn boom_in_base(&self, q1: f64) -> Isometry3<f64> {
        let p = self.config.boom_pivot;
        Isometry3::from_parts(Translation3::new(p[0], p[1], p[2]), about_minus_y(q1))
    }

    /// Bucket hinge in `B`.
    pub fn hinge_in_base(&self, q1: f64) -> Point3<f64> {
        self.boom_in_base(q1) * Point3::new(self.config.boom_length, 0.0, 0.0)
    }

    /// `T_BK`: the bucket frame in `B` (origin at the hinge, rotated by `q1 + q2` about -y).
    pub fn bucket_in_base(&self, q1: f64, q2: f64) -> Isometry3<f64> {
        let h = self.hinge_in_base(q1);
        Isometry3::from_parts(Translation3::from(h.coords), about_minus_y(q1 + q2))
    }

    /// The tooth tip in `B`.
    pub fn tooth_tip_in_base(&self, q1: f64, q2: f64) -> Point3<f64> {
        let t = self.config.tooth_tip;
        self.bucket_in_base(q1, q2) * Point3::new(t[0], t[1], t[2])
    }

    /// The rear frame's reference in `B` for an articulation angle: turned by `-articulation`
    /// about the vertical axis through the joint.
    pub fn rear_in_base(&self, articulation: f64) -> Isometry3<f64> {
        if articulation == 0.0 {
            return Isometry3::identity();
        }
        let [jx, jy] = self.config.joint();
        let j = Translation3::new(jx, jy, 0.0);
        j * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -articulation) * j.inverse()
    }

    /// Poses of chassis, boom and bucket in the world for a machine state.
    pub fn poses(&self, s: &MachineState) -> LhdPoses {
        let base = s.base_pose();
        LhdPoses {
            base,
            rear: base * self.rear_in_base(s.articulation),
            boom: base * self.boom_in_base(s.q1),
            bucket: base * self.bucket_in_base(s.q1, s.q2),
        }
    }

    /// The base pose (x, y, yaw of `B`) of a machine whose REAR frame stands at (x, y, yaw), for
    /// an articulation angle: `B = R * T(j) * Rz(articulation) * T(-j)` in the plane.
    pub fn front_from_rear(&self, x: f64, y: f64, yaw: f64, articulation: f64) -> (f64, f64, f64) {
        if articulation == 0.0 {
            return (x, y, yaw);
        }
        let [jx, jy] = self.config.joint();
        let yb = yaw + articulation;
        let rot = |a: f64| (jx * a.cos() - jy * a.sin(), jx * a.sin() + jy * a.cos());
        let (ax, ay) = rot(yaw);
        let (bx, by) = rot(yb);
        (x + ax - bx, y + ay - by, yb)
    }
}

/// World poses of the LHD's rigid bodies at one instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LhdPoses {
    /// `T_WB`.
    pub base: Isometry3<f64>,
    /// The rear frame's reference in `W` (`T_WB` at zero articulation).
    pub rear: Isometry3<f64>,
    /// Boom frame in `W`.
    pub boom: Isometry3<f64>,
    /// `T_WK`.
    pub bucket: Isometry3<f64>,
}

/// The boom and bucket inclinometers' true readings (no noise) by the model of ARCHITECTURE.md:
/// `incl = asin(z_W . (R_WB d))` with `d = (cos a, 0, sin a)`, `a = q1` or `q1 + q2`.
pub fn true_inclinations(s: &MachineState) -> (f64, f64) {
    let r = attitude(s.yaw, s.pitch, s.roll);
    let incl = |a: f64| {
        let d = r * Vector3::new(a.cos(), 0.0, a.sin());
        d.z.clamp(-1.0, 1.0).asin()
    };
    (incl(s.q1), incl(s.q1 + s.q2))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_config;

    fn close(a: f64, b: f64, tol: f64) {
        assert!((a - b).abs() <= tol, "{a} vs {b}");
    }

    #[test]
    fn tooth_tip_follows_the_shared_geometry() {
        let m = LhdModel::new(&test_config().lhd).unwrap();
        // q1 = q2 = 0: hinge at (3.2, 0, 1.9), tip 1.75 further and 0.35 lower.
        let t = m.tooth_tip_in_base(0.0, 0.0);
        close(t.x, 3.2 + 1.75, 1e-12);
        close(t.z, 1.9 - 0.35, 1e-12);
        // Raising the boom by q1 moves the hinge on a circle about the pivot.
        let q1 = 0.6;
        let h = m.hinge_in_base(q1);
        close(h.x, 3.2 * q1.cos(), 1e-12);
        close(h.z, 1.9 + 3.2 * q1.sin(), 1e-12);
        // q2 > 0 curls: the tip rises relative to the boom.
        assert!(m.tooth_tip_in_base(0.0, 0.3).z > t.z);
    }

    #[test]
    fn articulation_turns_one_frame_about_the_joint() {
        let m = LhdModel::new(&test_config().lhd).unwrap();
        let [jx, jy] = m.config().joint();
        let s = MachineState {
            x: 3.0,
            y: 1.0,
            yaw: 0.4,
            articulation: 0.3,
            ..Default::default()
        };
        let p = m.poses(&s);
        // The joint is where both frames put it; the rear frame is turned by -0.3 relative to B.
        let j = Point3::new(jx, jy, 0.0);
        assert!((p.base * j - p.rear * j).norm() < 1e-12);
        let rel = (p.base.inverse() * p.rear).rotation.euler_angles().2;
        close(rel, -0.3, 1e-12);
        // Placed by its rear frame, the machine's front frame swings about the joint.
        let (x, y, yaw) = m.front_from_rear(3.0, 1.0, 0.4, 0.3);
        close(yaw, 0.7, 1e-12);
        let front = MachineState {
            x,
            y,
            yaw,
            articulation: 0.3,
            ..Default::default()
        };
        let q = m.poses(&front);
        let rear_given = MachineState {
            x: 3.0,
            y: 1.0,
            yaw: 0.4,
            ..Default::default()
        }
        .base_pose();
        assert!((q.rear.translation.vector - rear_given.translation.vector).norm() < 1e-12);
        assert!(q.rear.rotation.angle_to(&rear_given.rotation) < 1e-12);
        // The bucket moved: 0.3 rad about a joint ~6 m behind the hinge.
        let tip = |p: &LhdPoses| p.bucket * Point3::new(1.75, 0.0, -0.35);
        assert!((tip(&q) - tip(&m.poses(&rear_given_state()))).norm() > 1.5);
    }

    fn rear_given_state() -> MachineState {
        MachineState {
            x: 3.0,
            y: 1.0,
            yaw: 0.4,
            ..Default::default()
        }
    }

    #[test]
    fn attitude_signs_follow_the_conventions() {
        // Pitch positive nose up: the base x axis points upwards.
        let r = attitude(0.0, 0.2, 0.0);
        assert!((r * Vector3::x()).z > 0.0);
        // Roll positive left side up: the base y axis points upwards.
        let r = attitude(0.0, 0.0, 0.2);
        assert!((r * Vector3::y()).z > 0.0);
    }

    /// The inclinometer model inverted by hand: pitch only, then pitch and roll.
    #[test]
    fn inclinometer_model_inverts_to_the_joint_angles() {
        for &(pitch, roll) in &[
            (0.0, 0.0),
            (0.12, 0.0),
            (-0.08, 0.0),
            (0.1, 0.07),
            (-0.05, -0.11),
        ] {
            for &(q1, q2) in &[(-0.4, 0.3), (0.2, -0.6), (0.8, -0.9), (0.0, 0.5)] {
                let s = MachineState {
                    pitch,
                    roll,
                    q1,
                    q2,
                    yaw: 1.1,
                    ..Default::default()
                };
                let (boom, bucket) = true_inclinations(&s);
                // sin(incl) = A cos a + C sin a = R sin(a + phi), A = R sin phi, C = R cos phi.
                let a_ = pitch.sin();
                let c_ = pitch.cos() * roll.cos();
                let rr = (a_ * a_ + c_ * c_).sqrt();
                let phi = a_.atan2(c_);
                let a_boom = (boom.sin() / rr).asin() - phi;
                let a_bucket = (bucket.sin() / rr).asin() - phi;
                close(a_boom, q1, 1e-9);
                close(a_bucket - a_boom, q2, 1e-9);
                if roll == 0.0 {
                    // Pitch only: the inclination is simply pitch + a.
                    close(boom, pitch + q1, 1e-9);
                }
            }
        }
    }
}
