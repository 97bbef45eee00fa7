//! Small mesh helpers: convex parts from corner points, boxes, prisms, merged triangle meshes.

use nalgebra::{Isometry3, Point3};
use parry3d_f64::shape::{ConvexPolyhedron, TriMesh, TriMeshFlags};
use parry3d_f64::transformation::convex_hull;

use crate::SimError;
use crate::config::BoxConfig;

/// A triangle soup being assembled: vertices and counter-clockwise (outward) triangles.
#[derive(Clone, Debug, Default)]
pub struct MeshBuilder {
    /// Vertices, m.
    pub vertices: Vec<Point3<f64>>,
    /// Triangles as vertex indices, counter-clockwise seen from outside.
    pub indices: Vec<[u32; 3]>,
}

impl MeshBuilder {
    /// Appends another mesh (optionally moved by `pose`).
    pub fn append(
        &mut self,
        vertices: &[Point3<f64>],
        indices: &[[u32; 3]],
        pose: &Isometry3<f64>,
    ) {
        let base = self.vertices.len() as u32;
        self.vertices.extend(vertices.iter().map(|p| pose * p));
        self.indices.extend(
            indices
                .iter()
                .map(|t| [t[0] + base, t[1] + base, t[2] + base]),
        );
    }

    /// Closes a slab whose `2 (n + 1) (m + 1)` vertices from `base` on are two layers of an
    /// `(n + 1) x (m + 1)` grid, `base + layer (n + 1)(m + 1) + i (m + 1) + j`, layer 0 the top
    /// and 1 the bottom: the triangles of the top (normals up), the bottom (normals down) and the
    /// sides along the grid's boundary, counter-clockwise seen from above.
    pub fn close_slab(&mut self, base: u32, n: usize, m: usize) {
        let idx = |i: usize, j: usize, layer: usize| {
            base + (layer * (n + 1) * (m + 1) + i * (m + 1) + j) as u32
        };
        for i in 0..n {
            for j in 0..m {
                self.indices
                    .push([idx(i, j, 0), idx(i + 1, j, 0), idx(i + 1, j + 1, 0)]);
                self.indices
                    .push([idx(i, j, 0), idx(i + 1, j + 1, 0), idx(i, j + 1, 0)]);
                self.indices
                    .push([idx(i, j, 1), idx(i + 1, j + 1, 1), idx(i + 1, j, 1)]);
                self.indices
                    .push([idx(i, j, 1), idx(i, j + 1, 1), idx(i + 1, j + 1, 1)]);
            }
        }
        let boundary: Vec<(usize, usize)> = (0..n)
            .map(|i| (i, 0))
            .chain((0..m).map(|j| (n, j)))
            .chain((1..=n).rev().map(|i| (i, m)))
            .chain((1..=m).rev().map(|j| (0, j)))
            .collect();
        for k in 0..boundary.len() {
            let (i0, j0) = boundary[k];
            let (i1, j1) = boundary[(k + 1) % boundary.len()];
            self.indices
                .push([idx(i0, j0, 1), idx(i1, j1, 1), idx(i1, j1, 0)]);
            self.indices
                .push([idx(i0, j0, 1), idx(i1, j1, 0), idx(i0, j0, 0)]);
        }
    }

    /// Builds the parry triangle mesh (with its BVH); `oriented` computes pseudo-normals so point
    /// queries can tell inside from outside.
    pub fn build(self, what: &str, oriented: bool) -> Result<TriMesh, SimError> {
        let flags = if oriented {
            TriMeshFlags::ORIENTED
        } else {
            TriMeshFlags::empty()
        };
        TriMesh::with_flags(self.vertices, self.indices, flags)
            .map_err(|e| SimError::Mesh(format!("{what}: {e:?}")))
    }
}

/// A convex part: the parry polyhedron (for distances) and its hull triangles (for ray casts).
#[derive(Clone, Debug)]
pub struct ConvexPart {
    /// The polyhedron, for exact distance and contact queries.
    pub shape: ConvexPolyhedron,
    /// Hull vertices.
    pub vertices: Vec<Point3<f64>>,
    /// Hull triangles (outward).
    pub indices: Vec<[u32; 3]>,
}

impl ConvexPart {
    /// The convex hull of `points`.
    pub fn hull(points: &[Point3<f64>], what: &str) -> Result<Self, SimError> {
        let shape = ConvexPolyhedron::from_convex_hull(points)
            .ok_or_else(|| SimError::Mesh(format!("{what}: degenerate convex hull")))?;
        let (vertices, indices) = convex_hull(points);
        Ok(Self {
            shape,
            vertices,
            indices,
        })
    }

    /// An axis-aligned box.
    pub fn cuboid(b: &BoxConfig, what: &str) -> Result<Self, SimError> {
        let mut pts = Vec::with_capacity(8);
        for &x in &[b.min[0], b.max[0]] {
            for &y in &[b.min[1], b.max[1]] {
                for &z in &[b.min[2], b.max[2]] {
                    pts.push(Point3::new(x, y, z));
                }
            }
        }
        Self::hull(&pts, what)
    }

    /// A prism: the convex polygon `profile` in the x-z plane, extruded over y in `[y0, y1]`.
    pub fn prism_xz(profile: &[[f64; 2]], y0: f64, y1: f64, what: &str) -> Result<Self, SimError> {
        let pts: Vec<_> = profile
            .iter()
            .flat_map(|p| [Point3::new(p[0], y0, p[1]), Point3::new(p[0], y1, p[1])])
            .collect();
        Self::hull(&pts, what)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hull_triangles_face_outwards() {
        let b = BoxConfig {
            min: [-1.0, -2.0, 0.0],
            max: [1.0, 2.0, 3.0],
        };
        let part = ConvexPart::cuboid(&b, "box").unwrap();
        let c = Point3::new(0.0, 0.0, 1.5);
        assert_eq!(part.indices.len(), 12);
        for t in &part.indices {
            let [a, b, d] = t.map(|i| part.vertices[i as usize]);
            let n = (b - a).cross(&(d - a));
            assert!(n.dot(&(a - c)) > 0.0, "inward triangle");
        }
    }
}
