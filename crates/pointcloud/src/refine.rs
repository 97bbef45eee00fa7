//! The exact minimum distance between the *original* points of two sets of voxels (the
//! refinement of a voxel-level clearance, `paper-notes.md` point 1), without gathering and
//! indexing all originals near the contact.
//!
//! Bound: every original point `p` of voxel `v` lies in `v`'s cube
//! `[i * leaf, (i + 1) * leaf]` (per axis, `i = floor(p / leaf)`), so `|p - c_v| <= r_v`, the
//! distance from the voxel's centroid `c_v` to the farthest corner of its cube (plus a rounding
//! slack). Any pair of originals of voxels `a` and `b` is therefore at least
//! `max(|c_a - c_b| - r_a - r_b, gap(cube_a, cube_b))` apart.
//!
//! Search: the upper bound `U` starts at the exact minimum over the originals of a seed voxel
//! pair (the voxel-level closest pair). An `a` voxel matters only when some `b` centroid lies
//! within `U + r_a + max r_b` of its centroid (one query of the index over the `b` centroids);
//! those `a` voxels are visited nearest first, and for each the `b` voxels within
//! `U + r_a + max r_b` whose pair bound is below `U` are compared point by point, `U` shrinking as
//! pairs are found. Before a comparison the bound is tightened with the two voxels' own radii
//! (their farthest member from the centroid, at most the cube's, computed once per voxel when
//! first needed): on two surfaces about a metre apart it skips five pairs in six. Pairs skipped have a bound of at least `U`, so the result is exactly the
//! minimum over all pairs of originals (ties: the first pair found).

use crate::nearest::NearestIndex;
use crate::voxel::{VoxelGrid, VoxelMembers};
use crate::{Point, dist2};

/// The closest pair of original points between two voxel sets.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OriginalPair {
    /// Euclidean distance (metres).
    pub distance: f64,
    /// Index into the originals of the point of set `a`.
    pub a_index: usize,
    /// Index into the originals of the point of set `b`.
    pub b_index: usize,
    /// The point of set `a`.
    pub a: Point,
    /// The point of set `b`.
    pub b: Point,
    /// Voxel pairs compared point by point.
    pub voxel_pairs: usize,
    /// Pairs of original points whose distance was computed.
    pub point_pairs: usize,
}

/// Upper bound of `|p - c|` over the points `p` of the cube of voxel `index` (leaf `leaf`),
/// for the voxel's centroid `c`, with a margin for the rounding of `floor(p / leaf)` and of
/// this computation.
/// The distance from voxel `v`'s centroid to its farthest member (an original point of the voxel),
/// plus the rounding slack of [`cube_radius`]: every member lies within it. At most the cube's
/// radius, usually much less.
pub fn member_radius(
    grid: &VoxelGrid,
    members: &VoxelMembers,
    originals: &[Point],
    v: usize,
) -> f64 {
    let c = grid.centroids[v];
    let m = members
        .of(v)
        .iter()
        .map(|&i| dist2(&originals[i as usize], &c))
        .fold(0.0f64, f64::max);
    m.sqrt() * (1.0 + 1e-12) + 1e-9
}

fn cube_radius(c: &Point, index: &[i64; 3], leaf: f64) -> f64 {
    cube_radius2(c, index, leaf).sqrt() * (1.0 + 1e-12) + 1e-9
}

/// The square of [`cube_radius`] before its final margin.
#[inline]
fn cube_radius2(c: &Point, index: &[i64; 3], leaf: f64) -> f64 {
    let mut s = 0.0;
    for k in 0..3 {
        let lo = index[k] as f64 * leaf;
        let hi = (index[k] + 1) as f64 * leaf;
        let slack = 1e-12 * (lo.abs() + hi.abs() + leaf);
        let ck = c[k] as f64;
        let e = (ck - lo).max(hi - ck) + slack;
        s += e * e;
    }
    s
}

/// Gap between the cubes of two voxels (a lower bound of the distance between their points),
/// slightly reduced for rounding.
fn cube_gap(a: &[i64; 3], b: &[i64; 3], leaf: f64) -> f64 {
    let mut s = 0.0;
    for k in 0..3 {
        let d = (a[k] - b[k]).unsigned_abs().saturating_sub(1) as f64 * leaf;
        s += d * d;
    }
    (s.sqrt() * (1.0 - 1e-9) - 1e-9).max(0.0)
}

/// The exact closest pair between the original points of the voxels `a_ids` and those of the
/// voxels `b_ids` of `grid` (voxel ids, i.e. indices into `grid.centroids`).
///
/// `originals` are the points `grid` was built from, `members` is `grid.members()`, `b_index`
/// is a [`NearestIndex`] over the centroids of `b_ids` in that order (entry `j` is voxel
/// `b_ids[j]`), and `seed` optionally names a pair `(i, j)` of positions in `a_ids` and `b_ids`
/// to start from (the voxel-level closest pair: the tighter the start, the less is searched).
/// Returns `None` when either set has no points.
///
/// # Example
/// ```
/// use lhd_pointcloud::{NearestIndex, voxel_grid, refine::closest_original_pair};
/// let pts = [[0.01, 0.0, 0.0], [0.09, 0.0, 0.0], [0.31, 0.0, 0.0], [0.22, 0.0, 0.0]];
/// let g = voxel_grid(&pts, 0.1).unwrap(); // voxels x = 0, 2, 3
/// let (a, b) = (vec![0], vec![1, 2]);
/// let idx = NearestIndex::new(&b.iter().map(|&v| g.centroids[v]).collect::<Vec<_>>());
/// let p = closest_original_pair(&g, &g.members(), &pts, &a, &b, &idx, Some((0, 0))).unwrap();
/// assert_eq!((p.a_index, p.b_index), (1, 3));
/// assert!((p.distance - 0.13).abs() < 1e-6);
/// ```
pub fn closest_original_pair(
    grid: &VoxelGrid,
    members: &VoxelMembers,
    originals: &[Point],
    a_ids: &[usize],
    b_ids: &[usize],
    b_index: &NearestIndex,
    seed: Option<(usize, usize)>,
) -> Option<OriginalPair> {
    let leaf = grid.leaf;
    let radius = |v: usize| cube_radius(&grid.centroids[v], &grid.indices[v], leaf);
    let mut best = OriginalPair {
        distance: f64::INFINITY,
        a_index: usize::MAX,
        b_index: usize::MAX,
        a: [f32::NAN; 3],
        b: [f32::NAN; 3],
        voxel_pairs: 0,
        point_pairs: 0,
    };
    let mut best_d2 = f64::INFINITY;
    let compare = |va: usize, vb: usize, best: &mut OriginalPair, best_d2: &mut f64| {
        best.voxel_pairs += 1;
        let (ma, mb) = (members.of(va), members.of(vb));
        best.point_pairs += ma.len() * mb.len();
        for &i in ma {
            let p = originals[i as usize];
            for &j in mb {
                let d2 = dist2(&p, &originals[j as usize]);
                if d2 < *best_d2 {
                    *best_d2 = d2;
                    best.a_index = i as usize;
                    best.b_index = j as usize;
                }
            }
        }
    };
    let mut seeded = None;
    if let Some((i, j)) = seed
        && i < a_ids.len()
        && j < b_ids.len()
    {
        compare(a_ids[i], b_ids[j], &mut best, &mut best_d2);
        seeded = Some((a_ids[i], b_ids[j]));
    }
    let rb_max = b_ids
        .iter()
        .map(|&v| cube_radius2(&grid.centroids[v], &grid.indices[v], leaf))
        .fold(0.0f64, f64::max)
        .sqrt()
        * (1.0 + 1e-12)
        + 1e-9;
    // The a voxels that can matter, nearest first.
    // (centroid distance to the nearest b centroid, voxel, r_a, that b voxel's position)
    let mut cand: Vec<(f64, usize, f64, usize)> = Vec::new();
    for &va in a_ids {
        let ra = radius(va);
        let reach = best_d2.sqrt() + ra + rb_max;
        if best_d2.is_finite() {
            // Seeded: only the distance to the nearest b centroid is needed (its voxel starts
            // the search only without a seed), and one scan of the cells within reach finds it.
            if let Some(d2) = b_index.min_d2_within(&grid.centroids[va], reach) {
                cand.push((d2.sqrt(), va, ra, usize::MAX));
            }
        } else if let Some(n) = b_index.nearest_within(&grid.centroids[va], reach) {
            cand.push((n.distance, va, ra, n.index));
        }
    }
    cand.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
    let mut near: Vec<usize> = Vec::new();
    // Each voxel's own radius, computed when first needed (NaN: not yet).
    let mut tight = vec![f64::NAN; grid.len()];
    for &(d, va, ra, jn) in &cand {
        if best_d2.is_infinite() {
            // No (usable) seed: start from this voxel and its nearest b voxel.
            compare(va, b_ids[jn], &mut best, &mut best_d2);
            seeded = Some((va, b_ids[jn]));
        }
        let u = best_d2.sqrt();
        if d - ra - rb_max >= u {
            break; // sorted: no later a voxel can do better
        }
        let ca = grid.centroids[va];
        near.clear();
        b_index.for_each_within(&ca, u + ra + rb_max, |j, _| near.push(j));
        near.sort_unstable();
        for &j in &near {
            let vb = b_ids[j];
            if seeded == Some((va, vb)) {
                continue;
            }
            let u = best_d2.sqrt();
            let dc = dist2(&ca, &grid.centroids[vb]).sqrt();
            let lb =
                (dc - ra - radius(vb)).max(cube_gap(&grid.indices[va], &grid.indices[vb], leaf));
            if lb >= u {
                continue;
            }
            // The same bound with the voxels' own radii (their farthest member from the
            // centroid, found once per voxel): a point pair of two voxels whose bound is at least
            // `u` cannot be strictly closer, so skipping it changes no result, only the work.
            let rv = |v: usize, tight: &mut Vec<f64>| {
                if tight[v].is_nan() {
                    tight[v] = member_radius(grid, members, originals, v);
                }
                tight[v]
            };
            if dc - rv(va, &mut tight) - rv(vb, &mut tight) < u {
                compare(va, vb, &mut best, &mut best_d2);
            }
        }
    }
    if best.a_index == usize::MAX {
        return None;
    }
    best.distance = best_d2.sqrt();
    best.a = originals[best.a_index];
    best.b = originals[best.b_index];
    Some(best)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::voxel_grid;

    #[test]
    fn cube_bounds_hold_for_every_point() {
        let pts: Vec<Point> = (0..2000)
            .map(|i| {
                let h = (i as u32).wrapping_mul(2_654_435_761);
                [
                    (h % 1000) as f32 * 0.00731 - 3.0,
                    ((h >> 10) % 1000) as f32 * 0.00517 - 2.0,
                    ((h >> 20) % 1000) as f32 * 0.00313,
                ]
            })
            .collect();
        for leaf in [0.1, 0.05, 0.37] {
            let g = voxel_grid(&pts, leaf).unwrap();
            for (i, p) in pts.iter().enumerate() {
                let v = g.voxel_of_point[i] as usize;
                let r = cube_radius(&g.centroids[v], &g.indices[v], leaf);
                assert!(dist2(p, &g.centroids[v]).sqrt() <= r);
                assert!(r <= leaf * 3f64.sqrt() + 1e-6);
            }
            for (i, p) in pts.iter().enumerate().step_by(37) {
                for (j, q) in pts.iter().enumerate().step_by(41) {
                    let (a, b) = (g.voxel_of_point[i] as usize, g.voxel_of_point[j] as usize);
                    let gap = cube_gap(&g.indices[a], &g.indices[b], leaf);
                    assert!(dist2(p, q).sqrt() >= gap);
                }
            }
        }
    }
}
