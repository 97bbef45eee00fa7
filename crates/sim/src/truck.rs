//! The mining truck: named boxes in the truck frame `T` (bed floor, walls, tail, cab, chassis),
//! moved from the nominal by the configured variation, and an optional heap of ore in the bed.

use nalgebra::{Isometry3, Point3, Translation3};
use parry3d_f64::shape::TriMesh;

use crate::SimError;
use crate::config::{BoxConfig, PayloadConfig, PlanarPose, TruckConfig, TruckVariation};
use crate::lhd::attitude;
use crate::mesh::{ConvexPart, MeshBuilder};
use crate::noise::rock_noise;
use crate::scenario::TruckAttitude;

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
    /// The parts in `T` (the world's: after the variation).
    pub parts: Vec<TruckPart>,
    /// The world's parts' boxes in `T` (after the variation), by name.
    pub boxes: Vec<(String, BoxConfig)>,
    /// The heap of ore in the bed, closed (normals out of the ore), in `T`.
    pub payload: Option<TriMesh>,
    /// All parts (and the payload) as one mesh in `T`, for ray casting.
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
    /// Builds the parts (the nominal ones moved by the variation), the payload and the merged
    /// mesh; `seed` shapes the payload's surface.
    pub fn new(config: &TruckConfig, seed: u64) -> Result<Self, SimError> {
        let mut mb = MeshBuilder::default();
        let mut parts = Vec::with_capacity(config.parts.len());
        let mut boxes = Vec::with_capacity(config.parts.len());
        for p in &config.parts {
            let b = match config.variation.as_ref().filter(|v| !v.is_none()) {
                Some(v) => vary(
                    &p.name,
                    &BoxConfig {
                        min: p.min,
                        max: p.max,
                    },
                    v,
                ),
                None => BoxConfig {
                    min: p.min,
                    max: p.max,
                },
            };
            let part = ConvexPart::cuboid(&b, &p.name)?;
            mb.append(&part.vertices, &part.indices, &Isometry3::identity());
            parts.push(TruckPart {
                name: p.name.clone(),
                part,
            });
            boxes.push((p.name.clone(), b));
        }
        let payload = match config
            .payload
            .as_ref()
            .filter(|p| p.fill > 0.0 || p.heap > 0.0)
        {
            Some(pc) => {
                let heap = build_payload(&boxes, pc, seed)?;
                mb.append(&heap.vertices, &heap.indices, &Isometry3::identity());
                Some(heap.build("payload", true)?)
            }
            None => None,
        };
        Ok(Self {
            parts,
            boxes,
            payload,
            mesh: mb.build("truck", false)?,
        })
    }

    /// The box of the part named `name` (after the variation).
    pub fn part_box(&self, name: &str) -> Option<&BoxConfig> {
        self.boxes.iter().find(|(n, _)| n == name).map(|(_, b)| b)
    }
}

/// A nominal part moved by the variation (see [`TruckVariation`]).
pub fn vary(name: &str, b: &BoxConfig, v: &TruckVariation) -> BoxConfig {
    let (mut lo, mut hi) = (b.min, b.max);
    match name {
        "left_wall" => {
            lo[1] += v.side_walls_out;
            hi[1] += v.side_walls_out;
        }
        "right_wall" => {
            lo[1] -= v.side_walls_out;
            hi[1] -= v.side_walls_out;
        }
        "front_wall" => {
            lo[0] += v.front_wall_shift;
            hi[0] += v.front_wall_shift;
        }
        "tail" => {
            lo[0] += v.tail_shift;
            hi[0] += v.tail_shift;
        }
        _ => {}
    }
    if matches!(name, "left_wall" | "right_wall" | "front_wall" | "tail") {
        hi[2] += v.wall_height;
    }
    if name == "floor" {
        // The floor spans the bed between the (moved) side walls and up to the front wall.
        lo[1] -= v.side_walls_out;
        hi[1] += v.side_walls_out;
        hi[0] += v.front_wall_shift;
        lo[0] += v.tail_shift;
    }
    let s = v.scale;
    BoxConfig {
        min: [lo[0] * s[0], lo[1] * s[1], lo[2] * s[2] + v.raise],
        max: [hi[0] * s[0], hi[1] * s[1], hi[2] * s[2] + v.raise],
    }
}

/// The payload: a level fill between the bed's walls with a heap above it, closed.
fn build_payload(
    boxes: &[(String, BoxConfig)],
    pc: &PayloadConfig,
    seed: u64,
) -> Result<MeshBuilder, SimError> {
    let get = |n: &str| {
        boxes
            .iter()
            .find(|(b, _)| b == n)
            .map(|(_, b)| *b)
            .ok_or_else(|| {
                SimError::Config(format!("truck.payload needs a truck part named `{n}`"))
            })
    };
    let (floor, left, right, front, tail) = (
        get("floor")?,
        get("left_wall")?,
        get("right_wall")?,
        get("front_wall")?,
        get("tail")?,
    );
    // Inside the walls, with a centimetre's clearance so no face lies on a wall's.
    let gap = 0.01;
    let (x0, x1) = (tail.max[0] + gap, front.min[0] - gap);
    let (y0, y1) = (right.max[1] + gap, left.min[1] - gap);
    let z0 = floor.max[2] + gap;
    if !(x1 > x0 && y1 > y0) {
        return Err(SimError::Config(
            "truck.payload: the bed between the walls is empty".into(),
        ));
    }
    let (n, m) = (24usize, 12usize);
    let mut mb = MeshBuilder::default();
    for layer in 0..2 {
        for i in 0..=n {
            for j in 0..=m {
                let u = -1.0 + 2.0 * i as f64 / n as f64;
                let v = -1.0 + 2.0 * j as f64 / m as f64;
                let x = x0 + (x1 - x0) * i as f64 / n as f64;
                let y = y0 + (y1 - y0) * j as f64 / m as f64;
                let z = if layer == 0 {
                    let shape = ((1.0 - u * u) * (1.0 - v * v)).max(0.0).sqrt();
                    let bump = pc.roughness * rock_noise(seed, 0.5, x, y) * shape;
                    (z0 + pc.fill + pc.heap * shape + bump).max(z0 + 0.02)
                } else {
                    z0
                };
                mb.vertices.push(Point3::new(x, y, z));
            }
        }
    }
    mb.close_slab(0, n, m);
    Ok(mb)
}

/// `T_WT` for a truck standing level on the floor at a planar pose.
pub fn truck_pose(p: &PlanarPose) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::new(p.x, p.y, 0.0), attitude(p.yaw, 0.0, 0.0))
}

/// `T_WT` for a truck at a planar pose with a height, pitch and roll.
pub fn truck_pose_3d(p: &PlanarPose, a: &TruckAttitude) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(p.x, p.y, a.z),
        attitude(p.yaw, a.pitch, a.roll),
    )
}
