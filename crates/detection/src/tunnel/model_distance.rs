//! Kinematic mode: the exact distance from the predicted bucket hull to the environment's
//! original points.

use lhd_geometry::TriangulatedHull;
use lhd_pointcloud::Point;
use parry3d_f64::bounding_volume::{Aabb, BoundingVolume};
use parry3d_f64::query::PointQuery;

use super::detector::{TunnelDetector, to_p3};

impl TunnelDetector {
    /// Distance from the predicted bucket (convex hull of its vertices) to the environment:
    /// voxels within `refine_below` of the hull's bounding box first, then the original points
    /// of the voxels that can hold the minimum (an original lies within `delta` of its voxel's
    /// centroid, so voxels farther than `d_voxel + 2 delta` cannot). Returns the distance, the
    /// closest point on the hull and the environment point, or `None` when no environment voxel
    /// is that close.
    pub(super) fn model_distance(
        &self,
        hull: &parry3d_f64::shape::ConvexPolyhedron,
        grid: &lhd_pointcloud::VoxelGrid,
        originals: &[Point],
        env: &[Point],
        env_ids: &[usize],
    ) -> Option<(f64, Point, Point)> {
        let members = grid.members();
        // Exact point-to-hull distances (parry's GJK agrees to 1e-9 m, at twice the cost).
        let hd = TriangulatedHull::new(hull);
        let delta = self.cfg.delta();
        let reach = self.cfg.distance.refine_below + delta;
        let bounds = Aabb::from_points_ref(hull.points());
        let grown = bounds.loosened(reach);
        let inside = |q: &Point| grown.contains_local_point(&to_p3(q));
        // The hull lies in the box of its vertices, so the distance to that box is a lower bound
        // of the distance to the hull (and costs a few operations, not a hull query). Candidates
        // by that bound, nearest first: (bound, position in env, hull distance once computed).
        let mut cand: Vec<(f64, usize, f64)> = env
            .iter()
            .enumerate()
            .filter(|(_, q)| inside(q))
            .map(|(j, q)| (bounds.distance_to_local_point(&to_p3(q), true), j, f64::NAN))
            .collect();
        cand.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        // The voxel level: the least hull distance of a candidate centroid (those within `reach`
        // count), exact once the bound of the next candidate exceeds it.
        let slack = 1e-9;
        let mut d_v = f64::INFINITY;
        for c in cand.iter_mut() {
            if c.0 - slack > d_v {
                break;
            }
            // Only a centroid that can be nearer than the least so far needs its distance.
            if let Some(d) = hd.distance_to_point_within(&to_p3(&env[c.1]), d_v.min(reach) + slack)
            {
                c.2 = d;
                if d <= reach {
                    d_v = d_v.min(d);
                }
            }
        }
        if !d_v.is_finite() {
            return None;
        }
        // The originals of the voxels whose centroid is within `cut` (and `reach`) of the hull.
        // The distance to the hull changes by at most the distance moved, and an original is
        // within `delta` (within its voxel's own radius) of its centroid: a voxel whose bound,
        // less `delta`, exceeds the best original so far ends the search (the bounds ascend), one
        // whose centroid is more than its own radius beyond it is skipped. The minimum is over
        // `(distance, voxel, original)`: the same original whatever the order of the search.
        let cut = d_v + 2.0 * delta;
        let mut best: Option<(f64, usize, u32, Point)> = None;
        for c in cand.iter_mut() {
            let (lb, j) = (c.0, c.1);
            if lb - slack > cut || best.is_some_and(|b| lb - delta - slack > b.0) {
                break;
            }
            if c.2.is_nan() {
                // Beyond `cut`, `reach`, or more than `delta` beyond the best original: skipped
                // below whatever its exact distance.
                let limit = best.map_or(f64::INFINITY, |b| b.0 + delta + slack);
                match hd
                    .distance_to_point_within(&to_p3(&env[j]), limit.min(cut).min(reach) + slack)
                {
                    Some(d) => c.2 = d,
                    None => continue,
                }
            }
            let d = c.2;
            if d > cut || d > reach {
                continue;
            }
            if let Some(b) = best {
                if d - delta - slack > b.0 {
                    continue;
                }
                let rho =
                    lhd_pointcloud::refine::member_radius(grid, members, originals, env_ids[j]);
                if d - rho - slack > b.0 {
                    continue;
                }
            }
            for &i in members.of(env_ids[j]) {
                let q = originals[i as usize];
                // An original whose planes put it beyond the best so far can neither beat nor
                // tie it.
                let di = match best {
                    None => hd.distance_to_point(&to_p3(&q)),
                    Some(b) => match hd.distance_to_point_within(&to_p3(&q), b.0 + slack) {
                        Some(d) => d,
                        None => continue,
                    },
                };
                if best.is_none_or(|b| di < b.0 || (di == b.0 && (j, i) < (b.1, b.2))) {
                    best = Some((di, j, i, q));
                }
            }
        }
        let (d, _, _, q) = best?;
        let proj = hd.project_point(&to_p3(&q)).1;
        Some((d, [proj.x as f32, proj.y as f32, proj.z as f32], q))
    }
}
