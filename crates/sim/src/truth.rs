//! Exact clearances from the meshes: bucket to tunnel (walls, roof, floor, end faces, pile) and
//! bucket to truck, signed (negative when they intersect), and the bucket's clearance to each
//! class of surface (walls, roof, floor, pile, truck, machine) with its closest pair.
//!
//! Separated: the exact minimum distance between the bucket's convex parts and the meshes
//! (parry's BVH distance query). Intersecting: minus the penetration depth, taken as the larger of
//! (a) the deepest bucket vertex inside the solid, measured to the solid's surface, and (b) parry's
//! deepest contact between a bucket part and one surface triangle or truck box.

use nalgebra::{Isometry3, Point3};
use parry3d_f64::query::{self, PointQueryWithLocation};
use parry3d_f64::shape::{Shape, TriMesh};

use crate::lhd::{LhdModel, LhdPoses};
use crate::mesh::ConvexPart;
use crate::scene::{Class, Scene, TunnelPart, signed_projection};
use crate::truck::TruckModel;

/// A signed distance and its two points (bucket, other), world frame.
type Pair = (f64, Point3<f64>, Point3<f64>);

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
) -> Option<Pair> {
    match query::closest_points(pos1, g1, pos2, g2, f64::MAX).ok()? {
        query::ClosestPoints::WithinMargin(a, b) => Some(((a - b).norm(), a, b)),
        query::ClosestPoints::Intersecting => None,
        query::ClosestPoints::Disjoint => None,
    }
}

/// Signed clearance of the bucket (`T_WK`) to a closed, oriented solid mesh in the world frame
/// whose "inside" (parry's pseudo-normal test) is the forbidden region.
fn clearance_to_solid(lhd: &LhdModel, bucket: &Isometry3<f64>, solid: &TriMesh) -> Pair {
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

/// As [`clearance_to_solid`] for a solid given in its own frame at `pose` (points in the world).
fn clearance_to_posed_solid(
    lhd: &LhdModel,
    bucket: &Isometry3<f64>,
    solid: &TriMesh,
    pose: &Isometry3<f64>,
) -> Pair {
    let (d, a, b) = clearance_to_solid(lhd, &(pose.inverse() * bucket), solid);
    (d, pose * a, pose * b)
}

fn clearance(c: Pair, part: &str) -> Clearance {
    Clearance {
        distance: c.0,
        bucket_point: c.1,
        other_point: c.2,
        part: part.to_string(),
    }
}

/// No such object in the world.
fn absent() -> Clearance {
    Clearance {
        distance: f64::INFINITY,
        bucket_point: Point3::origin(),
        other_point: Point3::origin(),
        part: String::new(),
    }
}

/// Bucket to tunnel (with its pillars) and piles.
pub fn tunnel_clearance(lhd: &LhdModel, bucket: &Isometry3<f64>, scene: &Scene) -> Clearance {
    let rock = clearance_to_solid(lhd, bucket, &scene.tunnel);
    let pile = clearance_to_solid(lhd, bucket, &scene.pile);
    let pillar = scene
        .pillars
        .as_ref()
        .map(|p| clearance_to_solid(lhd, bucket, p));
    if let Some(p) = pillar
        && p.0 < rock.0
        && p.0 <= pile.0
    {
        return clearance(p, TunnelPart::Pillar.name());
    }
    if pile.0 < rock.0 {
        clearance(pile, TunnelPart::Pile.name())
    } else {
        let part = scene.classify(&rock.2).name();
        clearance(rock, part)
    }
}

/// The bucket's clearance to each class.
#[derive(Clone, Debug, PartialEq)]
pub struct ClassClearances {
    /// Drift and bay walls, end faces, pillars.
    pub walls: Clearance,
    /// The roof.
    pub roof: Clearance,
    /// The floor.
    pub floor: Clearance,
    /// The ore piles.
    pub pile: Clearance,
    /// The truck (boxes and payload).
    pub truck: Clearance,
    /// The machine's own front and rear frames.
    pub machine: Clearance,
}

impl ClassClearances {
    /// The clearance to one class.
    pub fn get(&self, c: Class) -> &Clearance {
        match c {
            Class::Walls => &self.walls,
            Class::Roof => &self.roof,
            Class::Floor => &self.floor,
            Class::Pile => &self.pile,
            Class::Truck => &self.truck,
            Class::Machine => &self.machine,
        }
    }

    /// The smallest clearance over some classes (e.g. the hazards), with its class.
    pub fn min_over(&self, classes: &[Class]) -> Option<(Class, &Clearance)> {
        classes
            .iter()
            .map(|&c| (c, self.get(c)))
            .min_by(|a, b| a.1.distance.total_cmp(&b.1.distance))
    }
}

/// The bucket to the walls, roof and floor of the tunnel mesh, each signed: the unsigned distance
/// to that class's triangles when clear of it; when the bucket is in the rock, minus the depth of
/// its deepest vertex whose nearest rock surface is of that class (or of parry's deepest contact
/// with that class's triangles).
fn rock_classes(lhd: &LhdModel, bucket: &Isometry3<f64>, scene: &Scene) -> [Clearance; 3] {
    let id = Isometry3::identity();
    let meshes = scene.class_meshes();
    let classes = [
        (Class::Walls, &meshes.walls),
        (Class::Roof, &meshes.roof),
        (Class::Floor, &meshes.floor),
    ];
    // Depth of the bucket's vertices inside the rock, by the class of their nearest surface.
    let mut deep: [Option<Pair>; 3] = [None; 3];
    for part in &lhd.bucket_parts {
        for v in &part.vertices {
            let w = bucket * v;
            let (proj, (tri, _)) = scene.tunnel.project_local_point_and_get_location(&w, false);
            if proj.is_inside {
                let depth = (proj.point - w).norm();
                let k = match scene.tunnel_part(tri).class() {
                    Class::Roof => 1,
                    Class::Floor => 2,
                    _ => 0,
                };
                if deep[k].is_none_or(|d| depth > d.0) {
                    deep[k] = Some((depth, w, proj.point));
                }
            }
        }
    }
    classes.map(|(class, mesh)| {
        let k = match class {
            Class::Roof => 1,
            Class::Floor => 2,
            _ => 0,
        };
        let Some(mesh) = mesh else { return absent() };
        let mut best: Option<Pair> = None;
        let mut touching = false;
        for part in &lhd.bucket_parts {
            match closest(bucket, &part.shape, &id, mesh) {
                Some(c) if best.is_none_or(|b| c.0 < b.0) => best = Some(c),
                Some(_) => {}
                None => {
                    touching = true;
                    if let Ok(Some(c)) = query::contact(bucket, &part.shape, &id, mesh, 0.0)
                        && deep[k].is_none_or(|d| -c.dist > d.0)
                        && c.dist < 0.0
                    {
                        deep[k] = Some((-c.dist, c.point1, c.point2));
                    }
                }
            }
        }
        let nearest = |p: &Point3<f64>| match class {
            Class::Walls => scene.classify(p).name(),
            Class::Roof => TunnelPart::Roof.name(),
            _ => TunnelPart::Floor.name(),
        };
        match (deep[k], best) {
            (Some((d, a, b)), _) => clearance((-d, a, b), nearest(&b)),
            (None, _) if touching => {
                let p = bucket.translation.vector.into();
                clearance((0.0, p, p), nearest(&p))
            }
            (None, Some(c)) => clearance(c, nearest(&c.2)),
            (None, None) => absent(),
        }
    })
}

/// The bucket to convex parts (the truck's boxes, the machine's frames), each at its pose:
/// exact distances, minus the penetration depth when they intersect.
fn to_convex_parts<'a>(
    lhd: &LhdModel,
    bucket: &Isometry3<f64>,
    parts: impl IntoIterator<Item = (&'a str, &'a ConvexPart, Isometry3<f64>)>,
) -> Clearance {
    let mut out = absent();
    for (name, part, pose) in parts {
        for bp in &lhd.bucket_parts {
            let c = match closest(bucket, &bp.shape, &pose, &part.shape) {
                Some(c) => c,
                None => match query::contact(bucket, &bp.shape, &pose, &part.shape, 0.0) {
                    Ok(Some(c)) => (c.dist.min(0.0), c.point1, c.point2),
                    _ => (
                        0.0,
                        bucket.translation.vector.into(),
                        pose.translation.vector.into(),
                    ),
                },
            };
            if c.0 < out.distance {
                out = clearance(c, name);
            }
        }
    }
    out
}

/// The bucket's clearance to every class at one instant.
pub fn class_clearances(
    lhd: &LhdModel,
    poses: &LhdPoses,
    scene: &Scene,
    truck: &TruckModel,
    truck_pose: &Isometry3<f64>,
) -> ClassClearances {
    let bucket = &poses.bucket;
    let [mut walls, roof, floor] = rock_classes(lhd, bucket, scene);
    if let Some(p) = &scene.pillars {
        let c = clearance_to_solid(lhd, bucket, p);
        if c.0 < walls.distance {
            walls = clearance(c, TunnelPart::Pillar.name());
        }
    }
    let pile = clearance(
        clearance_to_solid(lhd, bucket, &scene.pile),
        TunnelPart::Pile.name(),
    );
    let [front, rear] = &lhd.frame_parts;
    let machine = to_convex_parts(
        lhd,
        bucket,
        [
            ("front_frame", front, poses.base),
            ("rear_frame", rear, poses.rear),
        ],
    );
    ClassClearances {
        walls,
        roof,
        floor,
        pile,
        truck: truck_clearance(lhd, bucket, truck, truck_pose),
        machine,
    }
}

/// Bucket to the truck's parts (`T_WT`): exact convex-convex distances, penetration depth by
/// parry's contact query when they intersect; and to its payload (a closed mesh), if it has one.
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
    if let Some(heap) = &truck.payload {
        let c = clearance_to_posed_solid(lhd, bucket, heap, truck_pose);
        if c.0 < out.distance {
            out = clearance(c, "payload");
        }
    }
    out
}
