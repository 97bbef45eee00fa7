//! The static mine: a rough drift along +x with an arched roof, a wider and higher loading bay,
//! end faces, and an ore pile, as parry triangle meshes in the world frame `W`.

use nalgebra::Point3;
use parry3d_f64::query::PointQueryWithLocation;
use parry3d_f64::shape::TriMesh;

use crate::SimError;
use crate::config::{PileConfig, SceneConfig};
use crate::mesh::MeshBuilder;
use crate::noise::{hash, rock_noise};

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
        }
    }
}

/// The static mine meshes.
#[derive(Clone)]
pub struct Scene {
    config: SceneConfig,
    /// Drift and bay surface with end faces, closed; normals point into the open space, so a point
    /// "inside" this mesh (parry's pseudo-normal test) is inside the rock.
    pub tunnel: TriMesh,
    /// Ore pile, closed; normals point out of the pile.
    pub pile: TriMesh,
}

impl std::fmt::Debug for Scene {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Scene")
            .field("tunnel_triangles", &self.tunnel.num_triangles())
            .field("pile_triangles", &self.pile.num_triangles())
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
        let tunnel = build_tunnel(config)?;
        let pile = build_pile(&config.pile, config.seed, config.mesh_spacing)?;
        Ok(Self {
            config: config.clone(),
            tunnel,
            pile,
        })
    }

    /// The scene's configuration.
    pub fn config(&self) -> &SceneConfig {
        &self.config
    }

    /// Nominal cross-section at `x` (drift, bay, or a blend in the transitions).
    pub fn section(&self, x: f64) -> Section {
        section_at(&self.config, x)
    }

    /// Signed distance of a world point to the rock (walls, roof, floor, end faces): positive in
    /// the open space, negative inside the rock.
    pub fn signed_distance_to_rock(&self, p: &Point3<f64>) -> f64 {
        signed_projection(&self.tunnel, p).0
    }

    /// Signed distance of a world point to the ore pile: negative inside the pile.
    pub fn signed_distance_to_pile(&self, p: &Point3<f64>) -> f64 {
        signed_projection(&self.pile, p).0
    }

    /// Names the tunnel surface that a point on (or near) the tunnel mesh belongs to.
    pub fn classify(&self, p: &Point3<f64>) -> TunnelPart {
        let c = &self.config;
        let tol = c.mesh_spacing + c.roughness;
        if p.x <= c.x_min + tol || p.x >= c.x_max - tol {
            return TunnelPart::EndFace;
        }
        if p.z <= c.floor_roughness + 0.05 {
            return TunnelPart::Floor;
        }
        let s = self.section(p.x);
        if p.z <= s.wall_height {
            if p.y >= 0.0 {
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
    Section {
        width: lerp(c.drift_width, c.bay_width),
        wall_height: lerp(c.wall_height, c.bay_wall_height),
        crown_height: lerp(c.crown_height, c.bay_crown_height),
    }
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

fn build_tunnel(c: &SceneConfig) -> Result<TriMesh, SimError> {
    let ring = ring_layout(c);
    let m = ring.len();
    let nx = ((c.x_max - c.x_min) / c.mesh_spacing).ceil().max(2.0) as usize;
    let wall_seed = hash(&[c.seed, 1]);
    let floor_seed = hash(&[c.seed, 2]);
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
                _ => c.roughness * rock_noise(wall_seed, c.roughness_wavelength, x, arc),
            };
            // Outward (into rock) displacement by |noise|-shifted amplitude: the mean surface stays
            // on the nominal section, peaks reach +-amplitude.
            mb.vertices.push(Point3::new(x, y + ny * d, z + nz * d));
        }
    }
    for i in 0..nx {
        for j in 0..m {
            let a = (i * m + j) as u32;
            let b = ((i + 1) * m + j) as u32;
            let cc = ((i + 1) * m + (j + 1) % m) as u32;
            let d = (i * m + (j + 1) % m) as u32;
            mb.indices.push([a, b, cc]);
            mb.indices.push([a, cc, d]);
        }
    }
    // End faces: fans around a centre point; normals point into the drift.
    for (i, x, flip) in [(0usize, c.x_min, false), (nx, c.x_max, true)] {
        let s = section_at(c, x);
        let centre = mb.vertices.len() as u32;
        mb.vertices.push(Point3::new(x, 0.0, s.crown_height / 2.0));
        for j in 0..m {
            let p = (i * m + j) as u32;
            let q = (i * m + (j + 1) % m) as u32;
            mb.indices
                .push(if flip { [centre, q, p] } else { [centre, p, q] });
        }
    }
    mb.build("tunnel", true)
}

fn build_pile(p: &PileConfig, seed: u64, spacing: f64) -> Result<TriMesh, SimError> {
    let nx = ((2.0 * p.half_length / spacing).ceil() as usize).max(4);
    let ny = ((2.0 * p.half_width / spacing).ceil() as usize).max(4);
    let pile_seed = hash(&[seed, 3]);
    let bottom = -0.1;
    let mut mb = MeshBuilder::default();
    let idx =
        |i: usize, j: usize, layer: usize| (layer * (nx + 1) * (ny + 1) + i * (ny + 1) + j) as u32;
    for layer in 0..2 {
        for i in 0..=nx {
            for j in 0..=ny {
                let u = -1.0 + 2.0 * i as f64 / nx as f64;
                let v = -1.0 + 2.0 * j as f64 / ny as f64;
                let x = p.x + u * p.half_length;
                let y = p.y + v * p.half_width;
                let z = if layer == 0 {
                    let r2 = u * u + v * v;
                    let shape = (1.0 - r2).max(0.0).powf(0.7);
                    let bump =
                        p.roughness * rock_noise(pile_seed, 0.8, x, y) * shape.min(0.2) * 5.0;
                    (bottom + 0.05 + p.height * shape + bump).max(bottom + 0.05)
                } else {
                    bottom
                };
                mb.vertices.push(Point3::new(x, y, z));
            }
        }
    }
    for i in 0..nx {
        for j in 0..ny {
            // Top (normals up) and bottom (normals down).
            mb.indices
                .push([idx(i, j, 0), idx(i + 1, j, 0), idx(i + 1, j + 1, 0)]);
            mb.indices
                .push([idx(i, j, 0), idx(i + 1, j + 1, 0), idx(i, j + 1, 0)]);
            mb.indices
                .push([idx(i, j, 1), idx(i + 1, j + 1, 1), idx(i + 1, j, 1)]);
            mb.indices
                .push([idx(i, j, 1), idx(i, j + 1, 1), idx(i + 1, j + 1, 1)]);
        }
    }
    // Sides: walk the boundary counter-clockwise seen from above.
    let mut boundary = Vec::new();
    for i in 0..nx {
        boundary.push((i, 0));
    }
    for j in 0..ny {
        boundary.push((nx, j));
    }
    for i in (1..=nx).rev() {
        boundary.push((i, ny));
    }
    for j in (1..=ny).rev() {
        boundary.push((0, j));
    }
    for k in 0..boundary.len() {
        let (i0, j0) = boundary[k];
        let (i1, j1) = boundary[(k + 1) % boundary.len()];
        mb.indices
            .push([idx(i0, j0, 1), idx(i1, j1, 1), idx(i1, j1, 0)]);
        mb.indices
            .push([idx(i0, j0, 1), idx(i1, j1, 0), idx(i0, j0, 0)]);
    }
    mb.build("pile", true)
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
