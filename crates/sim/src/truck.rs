//! The mining truck: named boxes in the truck frame `T` (bed floor, walls, tail, cab, chassis).

use nalgebra::{Isometry3, Translation3};
use parry3d_f64::shape::TriMesh;

use crate::SimError;
use crate::config::{BoxConfig, PlanarPose, TruckConfig};
use crate::lhd::attitude;
use crate::mesh::{ConvexPart, MeshBuilder};

/// One named part of the truck.
#[derive(Clone, Debug)]
pub struct TruckPart {
    /// Part name, e.g. `left_wall`.
    pub name: String,
    /// Its convex shape in `T`.
    pub part: ConvexPart,
}

/// The truck's geometry.
#[derive(Clone)]
pub struct TruckModel {
    /// The parts in `T`.
    pub parts: Vec<TruckPart>,
    /// All parts as one mesh in `T`, for ray casting.
    pub mesh: TriMesh,
}

impl std::fmt::Debug for TruckModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TruckModel")
            .field(
                "parts",
                &self.parts.iter().map(|p| &p.name).collect::<Vec<_>>(),
            )
            .finish()
    }
}

impl TruckModel {
    /// Builds the parts and the merged mesh.
    pub fn new(config: &TruckConfig) -> Result<Self, SimError> {
        let mut mb = MeshBuilder::default();
        let mut parts = Vec::with_capacity(config.parts.len());
        for p in &config.parts {
            let part = ConvexPart::cuboid(
                &BoxConfig {
                    min: p.min,
                    max: p.max,
                },
                &p.name,
            )?;
            mb.append(&part.vertices, &part.indices, &Isometry3::identity());
            parts.push(TruckPart {
                name: p.name.clone(),
                part,
            });
        }
        Ok(Self {
            parts,
            mesh: mb.build("truck", false)?,
        })
    }
}

/// `T_WT` for a truck standing level on the floor at a planar pose.
pub fn truck_pose(p: &PlanarPose) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::new(p.x, p.y, 0.0), attitude(p.yaw, 0.0, 0.0))
}
