//! Closed solids standing on the floor: ore piles of several shapes, and rock pillars.

use nalgebra::Point3;

use crate::config::{PileConfig, PileShape, PillarConfig};
use crate::mesh::MeshBuilder;
use crate::noise::{hash, rock_noise};

use super::axis::Terrain;

/// Height of a pile's surface (a fraction of its peak) at footprint coordinates `u, v` in [-1, 1].
fn pile_shape(shape: PileShape, u: f64, v: f64) -> f64 {
    let r2 = u * u + v * v;
    match shape {
        PileShape::Mound => (1.0 - r2).max(0.0).powf(0.7),
        PileShape::Cone => (1.0 - r2.sqrt()).max(0.0),
        PileShape::Ridge => (1.0 - v.abs()).max(0.0) * (1.0 - u.powi(4)).max(0.0),
        PileShape::Plateau => (2.0 * (1.0 - r2)).clamp(0.0, 1.0),
        PileShape::Face => (1.0 - v * v).max(0.0) * ((1.0 - u) / 2.0).max(0.0).powf(0.7),
    }
}

/// Appends one closed pile (top, bottom and sides; normals out of the pile) to `mb`.
pub(crate) fn append_pile(
    mb: &mut MeshBuilder,
    p: &PileConfig,
    pile_seed: u64,
    spacing: f64,
    terrain: &Terrain,
) {
    let nx = ((2.0 * p.half_length / spacing).ceil() as usize).max(4);
    let ny = ((2.0 * p.half_width / spacing).ceil() as usize).max(4);
    let bottom = -0.1;
    let base = mb.vertices.len() as u32;
    for layer in 0..2 {
        for i in 0..=nx {
            for j in 0..=ny {
                let u = -1.0 + 2.0 * i as f64 / nx as f64;
                let v = -1.0 + 2.0 * j as f64 / ny as f64;
                let x = p.x + u * p.half_length;
                let y = p.y + v * p.half_width;
                let mut z = if layer == 0 {
                    let shape = pile_shape(p.shape, u, v);
                    let bump =
                        p.roughness * rock_noise(pile_seed, 0.8, x, y) * shape.min(0.2) * 5.0;
                    (bottom + 0.05 + p.height * shape + bump).max(bottom + 0.05)
                } else {
                    bottom
                };
                if !terrain.is_level() {
                    z += terrain.height(x, y);
                }
                mb.vertices.push(Point3::new(x, y, z));
            }
        }
    }
    mb.close_slab(base, nx, ny);
}

/// Seed of pile number `i` (0 = `scene.pile`, then `scene.piles` in order).
pub(crate) fn pile_seed(scene_seed: u64, i: usize) -> u64 {
    if i == 0 {
        hash(&[scene_seed, 3])
    } else {
        hash(&[scene_seed, 3, i as u64])
    }
}

/// Appends one pillar: a rounded box (a superellipse of exponent 6 in plan) from `z0` to `z1`
/// above the floor under it, its faces roughened outward; closed, normals out of the rock.
pub(crate) fn append_pillar(
    mb: &mut MeshBuilder,
    p: &PillarConfig,
    seed: u64,
    spacing: f64,
    (z0, z1): (f64, f64),
    terrain: &Terrain,
) {
    const N: f64 = 6.0;
    let (a, b) = (p.half_length, p.half_width);
    let m = ((4.0 * (a + b) / spacing).ceil() as usize).max(16);
    let nz = (((z1 - z0) / spacing).ceil() as usize).max(2);
    let (cy, sy) = (p.yaw.cos(), p.yaw.sin());
    let ring: Vec<(f64, f64, f64, f64)> = (0..m)
        .map(|j| {
            let t = std::f64::consts::TAU * j as f64 / m as f64;
            let (c, s) = (t.cos(), t.sin());
            let x = a * c.signum() * c.abs().powf(2.0 / N);
            let y = b * s.signum() * s.abs().powf(2.0 / N);
            // Outward normal: the gradient of |x/a|^N + |y/b|^N.
            let gx = x.signum() * (x / a).abs().powf(N - 1.0) / a;
            let gy = y.signum() * (y / b).abs().powf(N - 1.0) / b;
            let g = (gx * gx + gy * gy).sqrt().max(1e-12);
            (x, y, gx / g, gy / g)
        })
        .collect();
    let base = mb.vertices.len() as u32;
    let floor = terrain.height(p.x, p.y);
    let mut arc = 0.0;
    let mut arcs = Vec::with_capacity(m);
    for j in 0..m {
        if j > 0 {
            arc +=
                ((ring[j].0 - ring[j - 1].0).powi(2) + (ring[j].1 - ring[j - 1].1).powi(2)).sqrt();
        }
        arcs.push(arc);
    }
    for k in 0..=nz {
        let z = z0 + (z1 - z0) * k as f64 / nz as f64;
        for (j, &(x, y, nx, ny)) in ring.iter().enumerate() {
            let d = p.roughness * rock_noise(seed, 1.0, arcs[j], z);
            let (lx, ly) = (x + nx * d, y + ny * d);
            mb.vertices.push(Point3::new(
                p.x + cy * lx - sy * ly,
                p.y + sy * lx + cy * ly,
                floor + z,
            ));
        }
    }
    let id = |k: usize, j: usize| base + (k * m + j % m) as u32;
    for k in 0..nz {
        for j in 0..m {
            mb.indices.push([id(k, j), id(k, j + 1), id(k + 1, j + 1)]);
            mb.indices.push([id(k, j), id(k + 1, j + 1), id(k + 1, j)]);
        }
    }
    for (k, up) in [(0, false), (nz, true)] {
        let c = mb.vertices.len() as u32;
        mb.vertices.push(Point3::new(
            p.x,
            p.y,
            floor + z0 + (z1 - z0) * k as f64 / nz as f64,
        ));
        for j in 0..m {
            mb.indices.push(if up {
                [c, id(k, j), id(k, j + 1)]
            } else {
                [c, id(k, j + 1), id(k, j)]
            });
        }
    }
}
