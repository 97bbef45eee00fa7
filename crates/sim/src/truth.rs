//! Exact clearances from the meshes: bucket to tunnel (walls, roof, floor, end faces, pile) and
//! bucket to truck, signed (negative when they intersect).
//!
//! Separated: the exact minimum distance between the bucket's convex parts and the meshes
//! (parry's BVH distance query). Intersecting: minus the penetration depth, taken as the larger of
//! (a) the deepest bucket vertex inside the solid, measured to the solid's surface, and (b) parry's
//! deepest contact between a bucket part and one surface triangle or truck box.

use nalgebra::{Isometry3, Point3};
use parry3d_f64::query;
use parry3d_f64::shape::{Shape, TriMesh};

use crate::lhd::LhdModel;
use crate::scene::{Scene, TunnelPart, signed_projection};
use crate::truck::TruckModel;

/// A signed clearance between the bucket and something, with the closest points (world frame).
#[derive(Clone, Debug, PartialEq)]
pub struct Clearance {
    /// Signed distance, m; negative = penetration depth.
    pub distance: f64,
    /// Closest (or deepest) point on the bucket, world frame.
    pub bucket_point: Point3<f64>,
    /// Closest point on the other object, world frame.
    pub other_point: Point3<f64>,
    /// Name of the nearest part (`left_wall`, `roof`, `pile`, `tail`, ...).
    pub part: String,
}

fn closest(
    pos1: &Isometry3<f64>,
    g1: &dyn Shape,
    pos2: &Isometry3<f64>,
    g2: &dyn Shape,
) -> Option<(f64, Point3<f64>, Point3<f64>)> {
    match query::closest_points(pos1, g1, pos2, g2, f64::MAX).ok()? {
        query::ClosestPoints::WithinMargin(a, b) => Some(((a - b).norm(), a, b)),
        query::ClosestPoints::Intersecting => None,
        query::ClosestPoints::Disjoint => None,
    }
}

/// Signed clearance of the bucket (`T_WK`) to a closed, oriented solid mesh in the world frame
/// whose "inside" (parry's pseudo-normal test) is the forbidden region.
fn clearance_to_solid(
    lhd: &LhdModel,
    bucket: &Isometry3<f64>,
    solid: &TriMesh,
) -> (f64, Point3<f64>, Point3<f64>) {
    let id = Isometry3::identity();
    let mut best = (f64::INFINITY, Point3::origin(), Point3::origin());
    let mut depth = 0.0_f64;
    let mut deep = None;
    for part in &lhd.bucket_parts {
        if let Some(c) = closest(bucket, &part.shape, &id, solid) {
            if c.0 < best.0 {
                best = c;
            }
        } else {
            // Touching or intersecting: the deepest triangle contact.
            if let Ok(Some(c)) = query::contact(bucket, &part.shape, &id, solid, 0.0)
                && -c.dist >= depth
            {
                depth = -c.dist;
                deep = Some((c.point1, c.point2));
            }
        }
        for v in &part.vertices {
            let w = bucket * v;
            let (sd, on) = signed_projection(solid, &w);
            if sd < 0.0 && -sd >= depth {
                depth = -sd;
                deep = Some((w, on));
            }
        }
    }
    match deep {
        Some((a, b)) => (-depth, a, b),
        None => best,
    }
}

/// Bucket to tunnel and pile.
pub fn tunnel_clearance(lhd: &LhdModel, bucket: &Isometry3<f64>, scene: &Scene) -> Clearance {
    let rock = clearance_to_solid(lhd, bucket, &scene.tunnel);
    let pile = clearance_to_solid(lhd, bucket, &scene.pile);
    if pile.0 < rock.0 {
        Clearance {
            distance: pile.0,
            bucket_point: pile.1,
            other_point: pile.2,
            part: TunnelPart::Pile.name().to_string(),
        }
    } else {
        Clearance {
            distance: rock.0,
            bucket_point: rock.1,
            other_point: rock.2,
            part: scene.classify(&rock.2).name().to_string(),
        }
    }
}

/// Bucket to the truck's parts (`T_WT`): exact convex-convex distances, penetration depth by
/// parry's contact query when they intersect.
pub fn truck_clearance(
    lhd: &LhdModel,
    bucket: &Isometry3<f64>,
    truck: &TruckModel,
    truck_pose: &Isometry3<f64>,
) -> Clearance {
    let mut out = Clearance {
        distance: f64::INFINITY,
        bucket_point: Point3::origin(),
        other_point: Point3::origin(),
        part: String::new(),
    };
    for tp in &truck.parts {
        for bp in &lhd.bucket_parts {
            let c = match closest(bucket, &bp.shape, truck_pose, &tp.part.shape) {
                Some(c) => Some(c),
                None => match query::contact(bucket, &bp.shape, truck_pose, &tp.part.shape, 0.0) {
                    Ok(Some(c)) => Some((c.dist.min(0.0), c.point1, c.point2)),
                    _ => Some((
                        0.0,
                        bucket.translation.vector.into(),
                        truck_pose.translation.vector.into(),
                    )),
                },
            };
            if let Some((d, a, b)) = c
                && d < out.distance
            {
                out = Clearance {
                    distance: d,
                    bucket_point: a,
                    other_point: b,
                    part: tp.name.clone(),
                };
            }
        }
    }
    out
}
