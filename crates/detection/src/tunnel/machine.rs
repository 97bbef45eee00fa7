//! The LHD as the tunnel detector needs it, and the bucket volumes it predicts per frame.

use lhd_geometry::Obb;
use lhd_kinematics::{Inclinations, KinematicsError, MachineConfig, WorkingDevice};
use nalgebra::{Isometry3, Point3};

use crate::fault::FaultReason;

/// The predicted volumes of the LHD in the LiDAR frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Prediction {
    /// The bucket's box.
    pub bucket: Obb,
    /// Boom arms and chassis.
    pub machine: Vec<Obb>,
    /// The tooth tip in the LHD base frame B, when known.
    pub tooth_tip_base: Option<Point3<f64>>,
    /// Vertices whose convex hull is the bucket (its key points), in the LiDAR frame: the
    /// model the kinematic mode also measures against, seen or not.
    pub bucket_vertices: Vec<Point3<f64>>,
}

/// What the detector knows about the bucket's pose for this frame.
#[derive(Debug, Clone, Copy)]
pub enum BucketPose<'a> {
    /// Paper mode: nothing needed.
    NotUsed,
    /// The predicted volumes.
    Predicted(&'a Prediction),
    /// No usable prediction, and why (kinematic mode: FAULT).
    Unavailable(&'a FaultReason),
}

/// One LiDAR of the machine: its id, its frame L in B and the offset of its clock.
#[derive(Debug, Clone, PartialEq)]
pub struct LidarMount {
    /// The sensor's id (`point_cloud_t.frame`).
    pub id: String,
    /// LiDAR frame L in base frame B.
    pub t_bl: Isometry3<f64>,
    /// Added to the sensor's stamps to bring them to the machine's clock, microseconds.
    pub clock_offset_us: i64,
}

/// The LHD's geometry as the tunnel detector needs it: the working device, the LiDARs and the
/// chassis boxes.
#[derive(Debug, Clone)]
pub struct MachineModel {
    /// The working device (kinematics).
    pub device: WorkingDevice,
    /// The LiDARs (at least one, ids unique).
    pub lidars: Vec<LidarMount>,
    /// Chassis boxes in B (front and rear frame).
    pub chassis: Vec<Obb>,
}

/// Why a machine model could not be built from `config/machine.toml`.
#[derive(Debug, thiserror::Error)]
pub enum MachineError {
    /// Bad working device or LiDAR mount.
    #[error(transparent)]
    Kinematics(#[from] KinematicsError),
    /// A bad chassis box.
    #[error("chassis box: {0}")]
    Chassis(#[from] lhd_geometry::GeometryError),
    /// No LiDAR, or two with one id.
    #[error("lidars: {0}")]
    Lidars(String),
}

impl MachineModel {
    /// The model of `config/machine.toml`: working device, LiDARs, chassis boxes.
    pub fn from_config(cfg: &MachineConfig) -> Result<Self, MachineError> {
        if cfg.lidars.is_empty() {
            return Err(MachineError::Lidars(
                "at least one [[lidars]] table is needed".into(),
            ));
        }
        let mut lidars: Vec<LidarMount> = Vec::with_capacity(cfg.lidars.len());
        for l in &cfg.lidars {
            if lidars.iter().any(|m| m.id == l.id) {
                return Err(MachineError::Lidars(format!("id {:?} is used twice", l.id)));
            }
            lidars.push(LidarMount {
                id: l.id.clone(),
                t_bl: l.t_bl()?,
                clock_offset_us: (l.clock_offset * 1e6).round() as i64,
            });
        }
        Ok(MachineModel {
            device: WorkingDevice::new(cfg.working_device.clone())?,
            lidars,
            chassis: cfg
                .chassis
                .iter()
                .map(|c| c.obb())
                .collect::<Result<_, _>>()?,
        })
    }

    /// The LiDAR with id `id` and its index.
    pub fn lidar(&self, id: &str) -> Option<(usize, &LidarMount)> {
        self.lidars.iter().enumerate().find(|(_, l)| l.id == id)
    }

    /// The bucket box, boom arm boxes and chassis boxes in the frame of the LiDAR mounted at
    /// `t_bl`, for `incl`.
    pub fn predict(
        &self,
        incl: &Inclinations,
        t_bl: &Isometry3<f64>,
    ) -> Result<Prediction, KinematicsError> {
        let q = self.device.joint_angles(incl)?;
        let pose = self.device.pose(&q);
        let t_lb = t_bl.inverse();
        let (box_k, half) = self.device.bucket_box_local();
        let bucket = Obb::new(&(t_lb * pose.bucket * box_k), half);
        let mut machine: Vec<Obb> = self
            .device
            .boom_boxes(&pose)
            .into_iter()
            .map(|(iso, h)| Obb::new(&(t_lb * iso), h))
            .collect();
        machine.extend(self.chassis.iter().map(|c| c.transformed(&t_lb)));
        Ok(Prediction {
            bucket,
            machine,
            tooth_tip_base: Some(pose.tooth_tip),
            bucket_vertices: pose.key_points.iter().map(|k| t_lb * k).collect(),
        })
    }
}
