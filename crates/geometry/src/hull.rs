//! Exact distances from points to a convex hull, prepared once for many points.

use nalgebra::{Point3, Vector3};
use parry3d_f64::shape::ConvexPolyhedron;

/// Exact Euclidean distance from points to a convex hull (0 inside it), and the closest point
/// on it: the same values as parry's `distance_to_local_point(p, true)` and
/// `project_local_point(p, true)` on a [`ConvexPolyhedron`] (which iterate GJK to a tolerance),
/// in a fraction of the time.
///
/// The hull's faces are fanned into triangles. A point with every triangle's plane on its
/// inner side is inside (distance 0); otherwise the closest point lies on the boundary, so the
/// distance is the smallest point-triangle distance. A triangle's plane distance `|s|` is a
/// lower bound of the distance to the triangle, so the triangles facing the point are measured
/// first and every other one only when `|s|` is below the best so far (which for a point
/// outside a convex hull never happens): the minimum is exact.
#[derive(Debug, Clone)]
pub struct TriangulatedHull {
    /// Triangles: vertices `a, b, c` and the unit normal pointing out of the hull.
    tris: Vec<([Vector3<f64>; 3], Vector3<f64>)>,
}

impl TriangulatedHull {
    /// The triangles of `hull`'s faces (each face's vertices ordered around its normal and
    /// fanned from the first).
    pub fn new(hull: &ConvexPolyhedron) -> Self {
        let pts = hull.points();
        let adj = hull.vertices_adj_to_face();
        let mut tris = Vec::new();
        for f in hull.faces() {
            let n = f.normal.into_inner();
            let a = f.first_vertex_or_edge as usize;
            let ids = &adj[a..a + f.num_vertices_or_edges as usize];
            let vs: Vec<Vector3<f64>> = ids.iter().map(|&i| pts[i as usize].coords).collect();
            let c = vs.iter().sum::<Vector3<f64>>() / vs.len() as f64;
            let u = (vs[0] - c).normalize();
            let w = n.cross(&u);
            let mut ang: Vec<(f64, Vector3<f64>)> = vs
                .iter()
                .map(|v| ((v - c).dot(&w).atan2((v - c).dot(&u)), *v))
                .collect();
            ang.sort_by(|x, y| x.0.total_cmp(&y.0));
            for k in 1..ang.len().saturating_sub(1) {
                let t = [ang[0].1, ang[k].1, ang[k + 1].1];
                let m = (t[1] - t[0]).cross(&(t[2] - t[0]));
                let norm = m.norm();
                if norm > 0.0 {
                    // Oriented as the face (outwards).
                    let m = if m.dot(&n) < 0.0 { -m } else { m } / norm;
                    tris.push((t, m));
                }
            }
        }
        TriangulatedHull { tris }
    }

    /// Distance from `p` to the hull, 0 inside.
    pub fn distance_to_point(&self, p: &Point3<f64>) -> f64 {
        self.project_point(p).0
    }

    /// [`TriangulatedHull::distance_to_point`] when it can be at most `limit`, `None` when the planes of
    /// the faces alone show that it is more: the hull lies inside every face's plane, so a
    /// point's signed distance to any of them is at most its distance to the hull. Costs one
    /// dot product per triangle when it answers `None` (a point facing one face of the hull
    /// has its distance to that face's plane as its distance to the hull).
    pub fn distance_to_point_within(&self, p: &Point3<f64>, limit: f64) -> Option<f64> {
        let v = p.coords;
        let lower = self
            .tris
            .iter()
            .map(|(t, n)| n.dot(&(v - t[0])))
            .fold(f64::NEG_INFINITY, f64::max);
        if lower > limit {
            return None;
        }
        Some(self.distance_to_point(p))
    }

    /// Distance from `p` to the hull and the closest point of the (solid) hull: `p` itself
    /// inside.
    pub fn project_point(&self, p: &Point3<f64>) -> (f64, Point3<f64>) {
        let p = p.coords;
        let mut s = [0.0f64; 64];
        let many = self.tris.len() > s.len();
        let mut inside = true;
        let mut best = (f64::INFINITY, p);
        for (k, (t, n)) in self.tris.iter().enumerate() {
            let sk = n.dot(&(p - t[0]));
            inside &= sk <= 0.0;
            if many {
                // More triangles than the plane buffer: measure the facing ones now.
                if sk > 0.0 && sk < best.0 {
                    let q = closest_on_triangle(&p, t);
                    let d = (p - q).norm();
                    if d < best.0 {
                        best = (d, q);
                    }
                }
            } else {
                s[k] = sk;
            }
        }
        if inside {
            return (0.0, Point3::from(p));
        }
        if !many {
            for (k, (t, _)) in self.tris.iter().enumerate() {
                if s[k] > 0.0 && s[k] < best.0 {
                    let q = closest_on_triangle(&p, t);
                    let d = (p - q).norm();
                    if d < best.0 {
                        best = (d, q);
                    }
                }
            }
        }
        for (k, (t, n)) in self.tris.iter().enumerate() {
            let sk = if many { n.dot(&(p - t[0])) } else { s[k] };
            if sk <= 0.0 && -sk < best.0 {
                let q = closest_on_triangle(&p, t);
                let d = (p - q).norm();
                if d < best.0 {
                    best = (d, q);
                }
            }
        }
        (best.0, Point3::from(best.1))
    }
}

/// The point of triangle `t` closest to `p` (Ericson, Real-Time Collision Detection, 5.1.5).
fn closest_on_triangle(p: &Vector3<f64>, t: &[Vector3<f64>; 3]) -> Vector3<f64> {
    let (a, b, c) = (t[0], t[1], t[2]);
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(&ap);
    let d2 = ac.dot(&ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = p - b;
    let d3 = ab.dot(&bp);
    let d4 = ac.dot(&bp);
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return a + ab * (d1 / (d1 - d3));
    }
    let cp = p - c;
    let d5 = ab.dot(&cp);
    let d6 = ac.dot(&cp);
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return a + ac * (d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    let denom = 1.0 / (va + vb + vc);
    a + ab * (vb * denom) + ac * (vc * denom)
}

#[cfg(test)]
mod tests {
    use super::*;
    use parry3d_f64::query::PointQuery;

    fn cube() -> ConvexPolyhedron {
        let mut v = Vec::new();
        for x in [3.5, 4.5] {
            for y in [-0.5, 0.5] {
                for z in [-0.5, 0.5] {
                    v.push(Point3::new(x, y, z));
                }
            }
        }
        ConvexPolyhedron::from_convex_hull(&v).unwrap()
    }

    fn bucket_hull() -> ConvexPolyhedron {
        let profile = [
            (-0.15, 0.95),
            (-0.15, -0.25),
            (0.20, -0.40),
            (1.60, -0.35),
            (0.90, 0.55),
        ];
        let iso =
            nalgebra::Isometry3::new(Vector3::new(3.2, -0.4, -0.9), Vector3::new(0.1, -0.35, 0.2));
        let mut v = Vec::new();
        for y in [-1.5, 1.5] {
            for (x, z) in profile {
                v.push(iso * Point3::new(x, y, z));
            }
            v.push(iso * Point3::new(1.75, y, -0.35));
        }
        ConvexPolyhedron::from_convex_hull(&v).unwrap()
    }

    /// A hull of more triangles than `TriangulatedHull::project_point`'s plane buffer (64): points near a
    /// sphere.
    #[test]
    fn hull_distance_matches_parry_on_a_many_sided_hull() {
        let mut v = Vec::new();
        for i in 0..80 {
            // A Fibonacci sphere of radius 1.2 around (3, 1, -0.5).
            let z = 1.0 - (i as f64 + 0.5) * 2.0 / 80.0;
            let r = (1.0 - z * z).sqrt();
            let a = i as f64 * 2.399963229728653;
            v.push(Point3::new(
                3.0 + 1.2 * r * a.cos(),
                1.0 + 1.2 * r * a.sin(),
                -0.5 + 1.2 * z,
            ));
        }
        let hull = ConvexPolyhedron::from_convex_hull(&v).unwrap();
        let hd = TriangulatedHull::new(&hull);
        assert!(hd.tris.len() > 64, "{} triangles", hd.tris.len());
        for i in 0..2000 {
            let t = i as f64 * 0.7548776662466927;
            let p = Point3::new(
                3.0 + 2.5 * (t * 3.1).sin(),
                1.0 + 2.5 * (t * 1.7).cos(),
                -0.5 + 2.5 * (t * 2.3).sin(),
            );
            let want = hull.distance_to_local_point(&p, true);
            let (got, q) = hd.project_point(&p);
            assert!((got - want).abs() <= 1e-9, "{p:?}: {got} vs parry {want}");
            assert!(hull.distance_to_local_point(&q, true) <= 1e-9);
        }
    }

    #[test]
    fn hull_distance_matches_parry() {
        let mut s = 987654321u64;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        };
        for hull in [cube(), bucket_hull()] {
            let hd = TriangulatedHull::new(&hull);
            let c: Vector3<f64> = hull.points().iter().map(|p| p.coords).sum::<Vector3<f64>>()
                / hull.points().len() as f64;
            let mut inside = 0;
            for k in 0..4000 {
                // Points near the hull (inside and out), some far, some on its vertices.
                let scale = [0.5, 1.5, 3.0, 10.0][k % 4];
                let p = Point3::from(c + Vector3::new(rnd(), rnd(), rnd()) * scale);
                let want = hull.distance_to_local_point(&p, true);
                let (got, q) = hd.project_point(&p);
                assert!((got - want).abs() <= 1e-9, "{p:?}: {got} vs parry {want}");
                // The closest point is on the (solid) hull and at that distance.
                assert!(hull.distance_to_local_point(&q, true) <= 1e-9);
                assert!(((p - q).norm() - got).abs() <= 1e-12);
                let proj = hull.project_local_point(&p, true).point;
                assert!((proj - q).norm() <= 1e-6, "{p:?}: {q:?} vs parry {proj:?}");
                inside += (got == 0.0) as usize;
            }
            assert!(inside > 100 && inside < 3000, "{inside} inside");
            for v in hull.points() {
                assert_eq!(hd.distance_to_point(v), 0.0);
            }
        }
    }
}
