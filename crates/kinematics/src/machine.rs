//! The whole machine description of `config/machine.toml`: working device, LiDAR mount, the
//! LHD's chassis boxes and the truck.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion};
use serde::Deserialize;

use lhd_geometry::Obb;
use lhd_geometry::truck::TruckConfig;

use crate::{KinematicsError, WorkingDeviceConfig};

/// The LiDAR frame L in B.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LidarMountConfig {
    /// Optical centre in B, metres.
    pub position: [f64; 3],
    /// `[roll, pitch, yaw]`, `R_BL = Rz(yaw) Ry(pitch) Rx(roll)`.
    pub rpy: [f64; 3],
}

impl LidarMountConfig {
    /// `T_BL`, or an error for non-finite values.
    pub fn t_bl(&self) -> Result<Isometry3<f64>, KinematicsError> {
        for v in self.position.iter().chain(&self.rpy) {
            if !v.is_finite() {
                return Err(KinematicsError::NotFinite {
                    what: "lidar mount",
                    value: *v,
                });
            }
        }
        let [x, y, z] = self.position;
        let [r, p, yaw] = self.rpy;
        Ok(Isometry3::from_parts(
            Translation3::new(x, y, z),
            UnitQuaternion::from_euler_angles(r, p, yaw),
        ))
    }
}

/// A named axis-aligned box in B.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NamedBoxConfig {
    /// Part name.
    pub name: String,
    /// Minimum corner.
    pub min: [f64; 3],
    /// Maximum corner.
    pub max: [f64; 3],
}

impl NamedBoxConfig {
    /// The checked box.
    pub fn obb(&self) -> Result<Obb, lhd_geometry::GeometryError> {
        Obb::from_config(
            &self.name,
            &lhd_geometry::AabbConfig {
                min: self.min,
                max: self.max,
            },
        )
    }

    /// Whether `p` (in B) is inside the box, grown by `margin`.
    pub fn contains(&self, p: &Point3<f64>, margin: f64) -> bool {
        (0..3).all(|i| p[i] >= self.min[i] - margin && p[i] <= self.max[i] + margin)
    }
}

/// `config/machine.toml`, whole.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MachineConfig {
    /// Boom and bucket.
    pub working_device: WorkingDeviceConfig,
    /// LiDAR mount.
    pub lidar_mount: LidarMountConfig,
    /// The LHD's own frame as boxes in B.
    pub chassis: Vec<NamedBoxConfig>,
    /// The truck.
    pub truck: TruckConfig,
    /// The inclinometers' lag, compensated by the detectors.
    #[serde(default)]
    pub inclinometer_lag: crate::LagConfig,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_machine_toml_parses_and_builds() {
        let text = include_str!("../../../config/machine.toml");
        let m: MachineConfig = toml::from_str(text).expect("machine.toml");
        crate::WorkingDevice::new(m.working_device.clone()).unwrap();
        let t = m.lidar_mount.t_bl().unwrap();
        assert!((t.translation.vector - nalgebra::Vector3::new(-2.0, 0.0, 2.6)).norm() < 1e-12);
        assert_eq!(m.chassis.len(), 2);
        for c in &m.chassis {
            c.obb().unwrap();
        }
        let truck = lhd_geometry::truck::TruckModel::from_config(&m.truck).unwrap();
        assert_eq!(truck.parts().len(), 7);
    }

    #[test]
    fn lidar_pitch_tips_the_axis_down() {
        let m = LidarMountConfig {
            position: [0.0; 3],
            rpy: [0.0, 0.2, 0.0],
        };
        let x = m.t_bl().unwrap().rotation * nalgebra::Vector3::x();
        assert!(x.z < 0.0);
    }
}
