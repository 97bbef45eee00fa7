//! The static mine: a rough drift with an arched roof along a centre line (straight along +x, or
//! bending), a wider and higher loading bay, optionally a narrower section, end faces, ore piles
//! and rock pillars, as parry triangle meshes in the world frame `W`. The floor may rise along
//! the drift (grade) and across it (cross-fall); the walls and roof may be blocky blasted rock or
//! smooth shotcrete.

use std::sync::OnceLock;

use nalgebra::Point3;
use parry3d_f64::query::PointQueryWithLocation;
use parry3d_f64::shape::TriMesh;

use crate::SimError;
use crate::config::SceneConfig;
use crate::mesh::MeshBuilder;
use crate::noise::{hash, rock_noise};

mod axis;
mod rock;
mod solids;

pub use axis::{Axis, Station, Terrain};

/// The drift's nominal cross-section at one x (before roughness).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Section {
    /// Width, m.
    pub width: f64,
    /// Vertical wall height, m.
    pub wall_height: f64,
    /// Height of the roof at the centre line, m.
    pub crown_height: f64,
}

impl Section {
    /// Radius and centre height of the circular roof arc through (+-w/2, wall) and (0, crown).
    fn arch(&self) -> (f64, f64) {
        let half = self.width / 2.0;
        let rise = self.crown_height - self.wall_height;
        let r = (half * half + rise * rise) / (2.0 * rise);
        (r, self.crown_height - r)
    }

    /// Nominal roof height at lateral position `y` (|y| <= w/2).
    pub fn roof_height(&self, y: f64) -> f64 {
        let (r, zc) = self.arch();
        zc + (r * r - y * y).max(0.0).sqrt()
    }
}

/// Which surface of the mine a point belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum TunnelPart {
    /// The floor.
    Floor,
    /// The wall on the +y side.
    LeftWall,
    /// The wall on the -y side.
    RightWall,
    /// The arched roof.
    Roof,
    /// One of the two end faces.
    EndFace,
    /// The ore pile.
    Pile,
    /// A rock pillar.
    Pillar,
}

/// The classes of what the bucket can meet, as the truth reports them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Class {
    /// Drift and bay walls, end faces and pillars.
    Walls,
    /// The roof (back).
    Roof,
    /// The floor.
    Floor,
    /// Ore piles.
    Pile,
    /// The truck (its boxes and its payload).
    Truck,
    /// The LHD itself (its front and rear frames).
    Machine,
}

impl Class {
    /// Every class, in report order.
    pub const ALL: [Class; 6] = [
        Class::Walls,
        Class::Roof,
        Class::Floor,
        Class::Pile,
        Class::Truck,
        Class::Machine,
    ];

    /// Lower-case name, as in configuration files and reports.
    pub fn name(self) -> &'static str {
        match self {
            Class::Walls => "walls",
            Class::Roof => "roof",
            Class::Floor => "floor",
            Class::Pile => "pile",
            Class::Truck => "truck",
            Class::Machine => "machine",
        }
    }
}

impl TunnelPart {
    /// Lower-case name, as reported in the truth.
    pub fn name(self) -> &'static str {
        match self {
            TunnelPart::Floor => "floor",
            TunnelPart::LeftWall => "left_wall",
            TunnelPart::RightWall => "right_wall",
            TunnelPart::Roof => "roof",
            TunnelPart::EndFace => "end_face",
            TunnelPart::Pile => "pile",
            TunnelPart::Pillar => "pillar",
        }
    }

    /// The truth class of this surface.
    pub fn class(self) -> Class {
        match self {
            TunnelPart::Floor => Class::Floor,
            TunnelPart::Roof => Class::Roof,
            TunnelPart::Pile => Class::Pile,
            TunnelPart::LeftWall
            | TunnelPart::RightWall
            | TunnelPart::EndFace
            | TunnelPart::Pillar => Class::Walls,
        }
    }
}

/// The static mine meshes.
#[derive(Clone)]
pub struct Scene {
    config: SceneConfig,
    axis: Axis,
    terrain: Terrain,
    /// Drift and bay surface with end faces, closed; normals point into the open space, so a point
    /// "inside" this mesh (parry's pseudo-normal test) is inside the rock.
    pub tunnel: TriMesh,
    /// The surface each tunnel triangle belongs to.
    tunnel_parts: Vec<TunnelPart>,
    /// Ore piles, closed; normals point out of the piles.
    pub pile: TriMesh,
    /// Rock pillars, closed, normals out of the rock (`None` without pillars).
    pub pillars: Option<TriMesh>,
    /// The tunnel's triangles split by class, built on first use (for the truth by class).
    by_class: OnceLock<ClassMeshes>,
}

/// The tunnel's surfaces by class, as separate (open) meshes.
#[derive(Clone)]
pub struct ClassMeshes {
    /// Walls and end faces.
    pub walls: Option<TriMesh>,
    /// The roof.
    pub roof: Option<TriMesh>,
    /// The floor.
    pub floor: Option<TriMesh>,
}

impl std::fmt::Debug for ClassMeshes {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let n = |m: &Option<TriMesh>| m.as_ref().map_or(0, |m| m.num_triangles());
        f.debug_struct("ClassMeshes")
            .field("walls", &n(&self.walls))
            .field("roof", &n(&self.roof))
            .field("floor", &n(&self.floor))
            .finish()
    }
}

impl std::fmt::Debug for Scene {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Scene")
            .field("tunnel_triangles", &self.tunnel.num_triangles())
            .field("pile_triangles", &self.pile.num_triangles())
            .field(
                "pillar_triangles",
                &self.pillars.as_ref().map_or(0, |p| p.num_triangles()),
            )
            .finish()
    }
}

fn smoothstep(e0: f64, e1: f64, x: f64) -> f64 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// Ring layout: numbers of intervals on each segment of the section (same at every x).
#[derive(Clone, Copy, Debug)]
struct Ring {
    floor: usize,
    wall: usize,
    arch: usize,
}

impl Ring {
    fn len(&self) -> usize {
        self.floor + 2 * self.wall + self.arch
    }
}

impl Scene {
    /// Builds the meshes (a few hundred thousand triangles at the default 0.15 m spacing).
    pub fn new(config: &SceneConfig) -> Result<Self, SimError> {
        let axis = Axis::new(config);
        let terrain = Terrain::new(config);
        let (tunnel, tunnel_parts) = build_tunnel(config, &axis, &terrain)?;
        let mut piles = MeshBuilder::default();
        for (i, p) in std::iter::once(&config.pile)
            .chain(&config.piles)
            .enumerate()
        {
            solids::append_pile(
                &mut piles,
                p,
                solids::pile_seed(config.seed, i),
                config.mesh_spacing,
                &terrain,
            );
        }
        let pile = piles.build("pile", true)?;
        let pillars = if config.pillars.is_empty() {
            None
        } else {
            let top = config.crown_height.max(config.bay_crown_height) + 1.0;
            let mut mb = MeshBuilder::default();
            for (i, p) in config.pillars.iter().enumerate() {
                solids::append_pillar(
                    &mut mb,
                    p,
                    hash(&[config.seed, 5, i as u64]),
                    config.mesh_spacing,
                    (-0.3, top),
                    &terrain,
                );
            }
            Some(mb.build("pillars", true)?)
        };
        Ok(Self {
            config: config.clone(),
            axis,
            terrain,
            tunnel,
            tunnel_parts,
            pile,
            pillars,
            by_class: OnceLock::new(),
        })
    }

    /// The scene's configuration.
    pub fn config(&self) -> &SceneConfig {
        &self.config
    }

    /// The drift's centre line.
    pub fn axis(&self) -> &Axis {
        &self.axis
    }

    /// The floor's plane (grade and cross-fall).
    pub fn terrain(&self) -> &Terrain {
        &self.terrain
    }

    /// Nominal cross-section at station `s` (drift, bay, narrowing, or a blend in the
    /// transitions); the station is x along a straight drift.
    pub fn section(&self, s: f64) -> Section {
        section_at(&self.config, s)
    }

    /// The surface tunnel triangle `i` belongs to.
    pub fn tunnel_part(&self, triangle: u32) -> TunnelPart {
        self.tunnel_parts[triangle as usize]
    }

    /// The tunnel's surfaces split by class (built on the first call).
    pub fn class_meshes(&self) -> &ClassMeshes {
        self.by_class.get_or_init(|| {
            let mut parts = [
                MeshBuilder::default(),
                MeshBuilder::default(),
                MeshBuilder::default(),
            ];
            let v = self.tunnel.vertices();
            for (t, part) in self.tunnel.indices().iter().zip(&self.tunnel_parts) {
                let k = match part.class() {
                    Class::Roof => 1,
                    Class::Floor => 2,
                    _ => 0,
                };
                let mb = &mut parts[k];
                let base = mb.vertices.len() as u32;
                mb.vertices.extend(t.iter().map(|&i| v[i as usize]));
                mb.indices.push([base, base + 1, base + 2]);
            }
            let [walls, roof, floor] = parts.map(|mb| {
                (!mb.indices.is_empty())
                    .then(|| mb.build("class", false).ok())
                    .flatten()
            });
            ClassMeshes { walls, roof, floor }
        })
    }

    /// Signed distance of a world point to the rock (walls, roof, floor, end faces, pillars):
    /// positive in the open space, negative inside the rock.
    pub fn signed_distance_to_rock(&self, p: &Point3<f64>) -> f64 {
        let d = signed_projection(&self.tunnel, p).0;
        match &self.pillars {
            Some(m) => d.min(signed_projection(m, p).0),
            None => d,
        }
    }

    /// Signed distance of a world point to the ore piles: negative inside a pile.
    pub fn signed_distance_to_pile(&self, p: &Point3<f64>) -> f64 {
        signed_projection(&self.pile, p).0
    }

    /// Names the tunnel surface that a point on (or near) the tunnel mesh belongs to.
    pub fn classify(&self, p: &Point3<f64>) -> TunnelPart {
        let c = &self.config;
        let (x, y, z) = if self.axis.is_straight() && self.terrain.is_level() {
            (p.x, p.y, p.z)
        } else {
            let (s, lat) = self.axis.project(p.x, p.y);
            (s, lat, p.z - self.terrain.height_at_station(s, lat))
        };
        let blocks = c
            .blocky
            .map_or(0.0, |b| b.step_height / 2.0 + b.facet_slope * b.block_size);
        let tol = c.mesh_spacing + c.roughness + blocks;
        if x <= c.x_min + tol || x >= c.x_max - tol {
            return TunnelPart::EndFace;
        }
        if z <= c.floor_roughness + 0.05 {
            return TunnelPart::Floor;
        }
        let s = self.section(x);
        if z <= s.wall_height {
            if y >= 0.0 {
                TunnelPart::LeftWall
            } else {
                TunnelPart::RightWall
            }
        } else {
            TunnelPart::Roof
        }
    }
}

/// Signed distance of `p` to an oriented closed mesh (negative behind its faces, by parry's
/// angle-weighted pseudo-normals) and the closest point on it.
pub fn signed_projection(mesh: &TriMesh, p: &Point3<f64>) -> (f64, Point3<f64>) {
    let (proj, _) = mesh.project_local_point_and_get_location(p, false);
    let d = (proj.point - p).norm();
    (if proj.is_inside { -d } else { d }, proj.point)
}

fn section_at(c: &SceneConfig, x: f64) -> Section {
    let b = smoothstep(c.bay_x_start - c.bay_transition, c.bay_x_start, x)
        * (1.0
            - smoothstep(
                c.bay_x_start + c.bay_length,
                c.bay_x_start + c.bay_length + c.bay_transition,
                x,
            ));
    let lerp = |a: f64, b2: f64| a + (b2 - a) * b;
    let mut s = Section {
        width: lerp(c.drift_width, c.bay_width),
        wall_height: lerp(c.wall_height, c.bay_wall_height),
        crown_height: lerp(c.crown_height, c.bay_crown_height),
    };
    if let Some(n) = c.narrowing.as_ref().filter(|n| n.length > 0.0) {
        let w = smoothstep(n.start - n.transition, n.start, x)
            * (1.0 - smoothstep(n.start + n.length, n.start + n.length + n.transition, x));
        s.width += (n.width - s.width) * w;
    }
    s
}

fn ring_layout(c: &SceneConfig) -> Ring {
    let sp = c.mesh_spacing;
    let arch_len = |s: Section| {
        let (r, _) = s.arch();
        2.0 * r * (s.width / 2.0 / r).min(1.0).asin()
    };
    let drift = section_at(c, c.x_min);
    let bay = section_at(c, c.bay_x_start + c.bay_length / 2.0);
    Ring {
        floor: (drift.width.max(bay.width) / sp).ceil().max(4.0) as usize,
        wall: (drift.wall_height.max(bay.wall_height) / sp)
            .ceil()
            .max(2.0) as usize,
        arch: (arch_len(drift).max(arch_len(bay)) / sp).ceil().max(4.0) as usize,
    }
}

/// Nominal ring points at a section (counter-clockwise seen from +x: floor towards +y, up the
/// left wall, over the roof, down the right wall), each with the unit direction into the rock and
/// the segment it lies on (0 floor, 1 walls, 2 roof).
fn ring_points(s: &Section, ring: &Ring) -> Vec<(f64, f64, f64, f64, u8)> {
    let half = s.width / 2.0;
    let mut out = Vec::with_capacity(ring.len());
    for j in 0..ring.floor {
        let y = -half + s.width * j as f64 / ring.floor as f64;
        out.push((y, 0.0, 0.0, -1.0, 0));
    }
    for j in 0..ring.wall {
        let z = s.wall_height * j as f64 / ring.wall as f64;
        out.push((half, z, 1.0, 0.0, 1));
    }
    let (r, zc) = s.arch();
    let a0 = ((s.wall_height - zc) / r).clamp(-1.0, 1.0).asin(); // angle of the left springing
    let a1 = std::f64::consts::PI - a0;
    for j in 0..ring.arch {
        let a = a0 + (a1 - a0) * j as f64 / ring.arch as f64;
        let (ny, nz) = (a.cos(), a.sin());
        out.push((r * ny, zc + r * nz, ny, nz, 2));
    }
    for j in 0..ring.wall {
        let z = s.wall_height * (1.0 - j as f64 / ring.wall as f64);
        out.push((-half, z, -1.0, 0.0, 1));
    }
    out
}

fn build_tunnel(
    c: &SceneConfig,
    axis: &Axis,
    terrain: &Terrain,
) -> Result<(TriMesh, Vec<TunnelPart>), SimError> {
    let ring = ring_layout(c);
    let m = ring.len();
    let nx = ((c.x_max - c.x_min) / c.mesh_spacing).ceil().max(2.0) as usize;
    let rock = rock::Rock::new(c);
    let floor_seed = hash(&[c.seed, 2]);
    let plain = axis.is_straight() && terrain.is_level();
    let place = |s: f64, lat: f64, z: f64| {
        if plain {
            Point3::new(s, lat, z)
        } else {
            let w = axis.to_world(s, lat);
            Point3::new(w.x, w.y, z + terrain.height_at_station(s, lat))
        }
    };
    let mut mb = MeshBuilder::default();
    mb.vertices.reserve((nx + 1) * m + 2);
    for i in 0..=nx {
        let x = c.x_min + (c.x_max - c.x_min) * i as f64 / nx as f64;
        let s = section_at(c, x);
        let pts = ring_points(&s, &ring);
        // Perimeter coordinate for the noise: arc length along the nominal ring.
        let mut arc = 0.0;
        let mut prev: Option<(f64, f64)> = None;
        for (y, z, ny, nz, seg) in pts {
            if let Some((py, pz)) = prev {
                arc += ((y - py).powi(2) + (z - pz).powi(2)).sqrt();
            }
            prev = Some((y, z));
            let d = match seg {
                0 => c.floor_roughness * rock_noise(floor_seed, c.roughness_wavelength, x, y),
                _ => rock.displacement(x, arc, seg == 2),
            };
            // Outward (into rock) displacement by |noise|-shifted amplitude: the mean surface stays
            // on the nominal section, peaks reach +-amplitude.
            mb.vertices.push(place(x, y + ny * d, z + nz * d));
        }
    }
    // The surface of each ring point's quad: floor, left wall, roof, right wall (ring order).
    let part_of = |j: usize| {
        if j < ring.floor {
            TunnelPart::Floor
        } else if j < ring.floor + ring.wall {
            TunnelPart::LeftWall
        } else if j < ring.floor + ring.wall + ring.arch {
            TunnelPart::Roof
        } else {
            TunnelPart::RightWall
        }
    };
    let mut parts = Vec::with_capacity(2 * nx * m + 2 * m);
    for i in 0..nx {
        for j in 0..m {
            let a = (i * m + j) as u32;
            let b = ((i + 1) * m + j) as u32;
            let cc = ((i + 1) * m + (j + 1) % m) as u32;
            let d = (i * m + (j + 1) % m) as u32;
            mb.indices.push([a, b, cc]);
            mb.indices.push([a, cc, d]);
            parts.push(part_of(j));
            parts.push(part_of(j));
        }
    }
    // End faces: fans around a centre point; normals point into the drift.
    for (i, x, flip) in [(0usize, c.x_min, false), (nx, c.x_max, true)] {
        let s = section_at(c, x);
        let centre = mb.vertices.len() as u32;
        mb.vertices.push(place(x, 0.0, s.crown_height / 2.0));
        for j in 0..m {
            let p = (i * m + j) as u32;
            let q = (i * m + (j + 1) % m) as u32;
            mb.indices
                .push(if flip { [centre, q, p] } else { [centre, p, q] });
            parts.push(TunnelPart::EndFace);
        }
    }
    Ok((mb.build("tunnel", true)?, parts))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_config;

    #[test]
    fn tunnel_normals_point_into_the_drift_and_sign_is_right() {
        let cfg = test_config().scene;
        let scene = Scene::new(&cfg).unwrap();
        // A point in the middle of the drift is in free space; one beyond the wall is in rock.
        let free = Point3::new(0.0, 0.0, 1.5);
        assert!(scene.signed_distance_to_rock(&free) > 1.0);
        let rock = Point3::new(0.0, cfg.drift_width / 2.0 + cfg.roughness + 0.5, 1.5);
        assert!(scene.signed_distance_to_rock(&rock) < -0.3);
        let below = Point3::new(3.0, 0.5, -0.5);
        assert!(scene.signed_distance_to_rock(&below) < -0.4);
        let above = Point3::new(3.0, 0.0, cfg.crown_height + 1.0);
        assert!(scene.signed_distance_to_rock(&above) < -0.5);
        // In the bay the section is wider: a point 3.5 m off the centre line is free there.
        let bay = Point3::new(cfg.bay_x_start + cfg.bay_length / 2.0, 3.5, 2.0);
        assert!(scene.signed_distance_to_rock(&bay) > 0.2);
        assert!(scene.signed_distance_to_rock(&Point3::new(0.0, 3.5, 2.0)) < 0.0);
    }

    #[test]
    fn roughness_stays_within_its_amplitude() {
        let cfg = test_config().scene;
        let scene = Scene::new(&cfg).unwrap();
        for v in scene.tunnel.vertices() {
            if v.x > cfg.x_min + 0.5
                && v.x < cfg.bay_x_start - 2.0
                && v.z > 0.3
                && v.z < cfg.wall_height - 0.3
            {
                let off = v.y.abs() - cfg.drift_width / 2.0;
                assert!(
                    off.abs() <= cfg.roughness + 1e-9,
                    "wall vertex {v} off by {off}"
                );
            }
        }
    }

    #[test]
    fn pile_is_closed_and_signed() {
        let cfg = test_config().scene;
        let scene = Scene::new(&cfg).unwrap();
        let p = &cfg.pile;
        assert!(scene.signed_distance_to_pile(&Point3::new(p.x, p.y, p.height * 0.5)) < 0.0);
        assert!(scene.signed_distance_to_pile(&Point3::new(p.x, p.y, p.height + 1.0)) > 0.5);
    }
}
