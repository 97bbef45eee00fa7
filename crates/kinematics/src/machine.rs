//! The whole machine description of `config/machine.toml`: working device, LiDAR mount, the
//! LHD's chassis boxes and the truck.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion};
use serde::Deserialize;

use lhd_geometry::Obb;
use lhd_geometry::truck::TruckConfig;

use crate::{KinematicsError, WorkingDeviceConfig};

/// One LiDAR on the machine: its id, its frame L in B and its clock.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LidarMountConfig {
    /// The sensor's id: the `frame` its `point_cloud_t` messages carry.
    pub id: String,
    /// Optical centre in B, metres.
    pub position: [f64; 3],
    /// `[roll, pitch, yaw]`, `R_BL = Rz(yaw) Ry(pitch) Rx(roll)`.
    pub rpy: [f64; 3],
    /// Added to the sensor's time stamps to bring them to the machine's clock, seconds.
    #[serde(default)]
    pub clock_offset: f64,
}

impl LidarMountConfig {
    /// `T_BL`, or an error for non-finite values.
    pub fn t_bl(&self) -> Result<Isometry3<f64>, KinematicsError> {
        for v in self
            .position
            .iter()
            .chain(&self.rpy)
            .chain([&self.clock_offset])
        {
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
    /// The LiDARs (at least one; ids unique).
    pub lidars: Vec<LidarMountConfig>,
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
        assert_eq!(m.lidars.len(), 1);
        assert_eq!(m.lidars[0].id, "lidar");
        let t = m.lidars[0].t_bl().unwrap();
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
            id: "lidar".into(),
            position: [0.0; 3],
            rpy: [0.0, 0.2, 0.0],
            clock_offset: 0.0,
        };
        let x = m.t_bl().unwrap().rotation * nalgebra::Vector3::x();
        assert!(x.z < 0.0);
    }
}
