//! Exact signed distances and closest points with parry (GJK for the distance, EPA for the
//! penetration depth), independent of the separating axis test.
//!
//! parry's own `query::distance` on two `Cuboid`s is not used for boxes: for that pair it
//! dispatches to a SAT-based shortcut. Here every pair goes through the generic support-map
//! (GJK / EPA) path.
//!
//! EPA's penetration depth is not always right: on about 0.06 % of random overlapping box
//! pairs parry 0.25's EPA returns a depth several times smaller than the overlap along its own
//! normal (see the SAT oracle test). [`signed_distance_convex_obb`] therefore takes distances
//! from GJK and penetration depths from an exact separating-axis computation for convex
//! polyhedra ([`sat_convex_obb`]); EPA only supplies the witness points of a penetration.

use nalgebra::{Isometry3, Point3, Vector3};
use parry3d_f64::query::ClosestPoints;
use parry3d_f64::query::details::{
    closest_points_support_map_support_map, contact_support_map_support_map,
    distance_support_map_support_map,
};
use parry3d_f64::shape::{ConvexPolyhedron, SupportMap};

use crate::{GeometryError, Obb, Real};

/// Queries look for contacts up to this far apart (metres); farther pairs are only distances.
pub const PREDICTION: Real = 1.0e4;

/// An exact signed distance with its closest points (both in the reference frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExactContact {
    /// Distance between the shapes; negative: penetration depth.
    pub distance: Real,
    /// Closest (or deepest) point on the first shape.
    pub point1: Point3<Real>,
    /// Closest (or deepest) point on the second shape.
    pub point2: Point3<Real>,
}

/// Signed distance and closest points between two convex support-mapped shapes at `pos1`,
/// `pos2`.
pub fn signed_distance<G1, G2>(
    pos1: &Isometry3<Real>,
    g1: &G1,
    pos2: &Isometry3<Real>,
    g2: &G2,
) -> Result<ExactContact, GeometryError>
where
    G1: ?Sized + SupportMap,
    G2: ?Sized + SupportMap,
{
    let pos12 = pos1.inv_mul(pos2);
    match contact_support_map_support_map(&pos12, g1, g2, PREDICTION) {
        Some(c) if c.dist.is_finite() => Ok(ExactContact {
            distance: c.dist,
            point1: pos1 * c.point1,
            point2: pos2 * c.point2,
        }),
        Some(c) => Err(GeometryError::Query(format!(
            "non-finite distance {}",
            c.dist
        ))),
        None => Err(GeometryError::Query(format!(
            "no contact within {PREDICTION} m (shapes too far apart or degenerate)"
        ))),
    }
}

/// Exact signed distance between two boxes (GJK / EPA).
///
/// # Example
/// ```
/// use lhd_geometry::{exact::signed_distance_obb_obb, Obb};
/// use nalgebra::Point3;
/// let a = Obb::from_min_max(Point3::new(0.0, 0.0, 0.0), Point3::new(1.0, 1.0, 1.0));
/// let b = Obb::from_min_max(Point3::new(2.0, 2.0, 0.0), Point3::new(3.0, 3.0, 1.0));
/// let d = signed_distance_obb_obb(&a, &b).unwrap().distance;
/// assert!((d - 2f64.sqrt()).abs() < 1e-6);
/// ```
pub fn signed_distance_obb_obb(a: &Obb, b: &Obb) -> Result<ExactContact, GeometryError> {
    signed_distance(&a.pose(), &a.cuboid(), &b.pose(), &b.cuboid())
}

/// Exact distance between two boxes (GJK), 0 when they intersect.
pub fn distance_obb_obb(a: &Obb, b: &Obb) -> Real {
    let pos12 = a.pose().inv_mul(&b.pose());
    distance_support_map_support_map(&pos12, &a.cuboid(), &b.cuboid())
}

/// parry's own boolean box-box test (`query::intersection_test`; SAT-based in parry), for
/// comparison in benchmarks.
pub fn parry_intersection_test_obb_obb(a: &Obb, b: &Obb) -> bool {
    parry3d_f64::query::intersection_test(&a.pose(), &a.cuboid(), &b.pose(), &b.cuboid())
        .unwrap_or(true)
}

/// The convex hull of `points` as a parry shape.
pub fn convex_hull(points: &[Point3<Real>]) -> Result<ConvexPolyhedron, GeometryError> {
    if points.len() < 4 {
        return Err(GeometryError::TooFewPoints {
            needed: 4,
            got: points.len(),
        });
    }
    if points
        .iter()
        .any(|p| !p.coords.iter().all(|v| v.is_finite()))
    {
        return Err(GeometryError::NotFinite { what: "hull point" });
    }
    ConvexPolyhedron::from_convex_hull(points).ok_or_else(|| {
        GeometryError::Query("convex hull of the points failed (flat or degenerate)".into())
    })
}

/// A convex polyhedron prepared for exact queries: its parry hull plus the distinct face
/// normals and edge directions (the separating-axis candidates), all in its own frame.
#[derive(Debug, Clone)]
pub struct ConvexShape {
    hull: ConvexPolyhedron,
    points: Vec<Point3<Real>>,
    normals: Vec<Vector3<Real>>,
    edge_dirs: Vec<Vector3<Real>>,
}

fn push_distinct(list: &mut Vec<Vector3<Real>>, v: Vector3<Real>) {
    // Directions are axes: v and -v are the same candidate.
    if !list.iter().any(|u| u.cross(&v).norm() < 1e-9) {
        list.push(v);
    }
}

impl ConvexShape {
    /// The convex hull of `points` (at least 4, not coplanar), in their frame.
    pub fn from_points(points: &[Point3<Real>]) -> Result<ConvexShape, GeometryError> {
        let hull = convex_hull(points)?;
        let mut normals = Vec::new();
        for f in hull.faces() {
            push_distinct(&mut normals, f.normal.into_inner());
        }
        let mut edge_dirs = Vec::new();
        let faces = hull.faces();
        for e in hull.edges() {
            // Triangulation diagonals lie between two coplanar faces: not real edges. (Extra
            // axes would not be wrong, only slower: any axis gives a valid bound.)
            let (f0, f1) = (
                faces[e.faces[0] as usize].normal,
                faces[e.faces[1] as usize].normal,
            );
            if f0.cross(&f1).norm() > 1e-9 {
                push_distinct(&mut edge_dirs, e.dir.into_inner());
            }
        }
        let points = hull.points().to_vec();
        Ok(ConvexShape {
            hull,
            points,
            normals,
            edge_dirs,
        })
    }

    /// The parry shape.
    pub fn hull(&self) -> &ConvexPolyhedron {
        &self.hull
    }

    /// The hull's vertices, in the shape's frame.
    pub fn points(&self) -> &[Point3<Real>] {
        &self.points
    }

    /// Number of distinct face normals and edge directions.
    pub fn feature_counts(&self) -> (usize, usize) {
        (self.normals.len(), self.edge_dirs.len())
    }
}

/// The separating axis test between a convex polyhedron at `pose` and a box, over all face
/// normals of both and all cross products of their edge directions (nearly parallel pairs
/// skipped, as in [`crate::sat_obb_obb`]). Same signed result: positive, a lower bound of the
/// distance; negative, minus the exact penetration depth.
pub fn sat_convex_obb(shape: &ConvexShape, pose: &Isometry3<Real>, b: &Obb) -> Real {
    // Work in the box's frame: the box is axis aligned there.
    let to_box = Isometry3::from_parts(
        nalgebra::Translation3::from(b.centre.coords),
        nalgebra::UnitQuaternion::from_matrix(&b.axes),
    )
    .inv_mul(pose);
    let rot = to_box.rotation.to_rotation_matrix();
    let mut pts = [Point3::origin(); 64];
    let n = shape.points.len().min(64);
    let mut heap = Vec::new();
    let pts: &[Point3<Real>] = if shape.points.len() <= 64 {
        for (d, p) in pts.iter_mut().zip(&shape.points) {
            *d = to_box * p;
        }
        &pts[..n]
    } else {
        heap.extend(shape.points.iter().map(|p| to_box * p));
        &heap
    };
    let h = b.half_extents;
    let mut best = Real::NEG_INFINITY;
    let mut test = |axis: Vector3<Real>| {
        let (mut lo, mut hi) = (Real::INFINITY, Real::NEG_INFINITY);
        for p in pts {
            let d = p.coords.dot(&axis);
            lo = lo.min(d);
            hi = hi.max(d);
        }
        let r = h.x * axis.x.abs() + h.y * axis.y.abs() + h.z * axis.z.abs();
        let s = (lo - r).max(-r - hi);
        if s > best {
            best = s;
        }
    };
    for k in 0..3 {
        test(Vector3::ith(k, 1.0));
    }
    for nrm in &shape.normals {
        test(rot * nrm);
    }
    for e in &shape.edge_dirs {
        let e = rot * e;
        for k in 0..3 {
            let c = e.cross(&Vector3::ith(k, 1.0));
            let len = c.norm();
            if len >= crate::EDGE_PARALLEL_TOLERANCE {
                test(c / len);
            }
        }
    }
    best
}

/// Exact signed distance and closest points between a convex polyhedron at `pose` and a box:
/// GJK when apart, the exact convex SAT depth (negative) when they overlap, with EPA's witness
/// points (approximate) in that case.
pub fn signed_distance_convex_obb(
    shape: &ConvexShape,
    pose: &Isometry3<Real>,
    b: &Obb,
) -> Result<ExactContact, GeometryError> {
    let bpose = b.pose();
    let cub = b.cuboid();
    let pos12 = pose.inv_mul(&bpose);
    match closest_points_support_map_support_map(&pos12, &shape.hull, &cub, PREDICTION) {
        ClosestPoints::WithinMargin(p1, p2) => {
            let point1 = pose * p1;
            let point2 = bpose * p2;
            let d = (point2 - point1).norm();
            if d > 0.0 {
                return Ok(ExactContact {
                    distance: d,
                    point1,
                    point2,
                });
            }
        }
        ClosestPoints::Disjoint => {
            return Err(GeometryError::Query(format!(
                "shapes farther apart than {PREDICTION} m"
            )));
        }
        ClosestPoints::Intersecting => {}
    }
    let depth = -sat_convex_obb(shape, pose, b).min(0.0);
    let (point1, point2) =
        match contact_support_map_support_map(&pos12, &shape.hull, &cub, PREDICTION) {
            Some(c) => (pose * c.point1, bpose * c.point2),
            None => {
                let c = pose * Point3::origin();
                (c, c)
            }
        };
    Ok(ExactContact {
        distance: -depth,
        point1,
        point2,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// On boxes, the convex SAT equals the box SAT, and the exact signed distance agrees with
    /// GJK (apart) and with the box SAT depth (overlapping).
    #[test]
    fn convex_queries_agree_with_box_queries() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let unit = Obb::from_min_max(Point3::new(-0.5, -1.0, -0.25), Point3::new(0.5, 1.0, 0.25));
        let shape = ConvexShape::from_points(&unit.vertices()).unwrap();
        assert_eq!(shape.feature_counts(), (3, 3));
        for _ in 0..5000 {
            let pose = Isometry3::new(
                Vector3::new(
                    rng.random_range(-2.0..2.0),
                    rng.random_range(-2.0..2.0),
                    rng.random_range(-2.0..2.0),
                ),
                Vector3::new(
                    rng.random_range(-3.0..3.0),
                    rng.random_range(-3.0..3.0),
                    rng.random_range(-3.0..3.0),
                ),
            );
            let other = Obb::new(
                &Isometry3::new(
                    Vector3::zeros(),
                    Vector3::new(rng.random_range(-3.0..3.0), 0.4, -0.2),
                ),
                Vector3::new(
                    rng.random_range(0.1..1.5),
                    rng.random_range(0.1..1.5),
                    rng.random_range(0.1..1.5),
                ),
            );
            let a = unit.transformed(&pose);
            let box_sat = crate::sat_obb_obb(&a, &other).value;
            let conv_sat = sat_convex_obb(&shape, &pose, &other);
            assert!((box_sat - conv_sat).abs() < 1e-9, "{box_sat} vs {conv_sat}");
            let e = signed_distance_convex_obb(&shape, &pose, &other).unwrap();
            if box_sat > 0.0 {
                let gjk = distance_obb_obb(&a, &other);
                assert!((e.distance - gjk).abs() < 1e-7, "{} vs {gjk}", e.distance);
                assert!(((e.point2 - e.point1).norm() - e.distance).abs() < 1e-9);
            } else {
                assert!((e.distance - box_sat).abs() < 1e-9);
            }
        }
    }

    #[test]
    fn hull_needs_a_volume() {
        let flat = [
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(0.0, 1.0, 0.0),
        ];
        assert!(ConvexShape::from_points(&flat).is_err());
        let nan = [Point3::new(f64::NAN, 0.0, 0.0); 5];
        assert!(ConvexShape::from_points(&nan).is_err());
    }
}
