//! The exact minimum distance between the *original* points of two sets of voxels (the
//! refinement of a voxel-level clearance, `paper-notes.md` point 1), without gathering and
//! indexing all originals near the contact.
//!
//! Bounds: every original point `p` of voxel `v` lies in `v`'s cube
//! `[i * leaf, (i + 1) * leaf]` (per axis, `i = floor(p / leaf)`, with a rounding slack), so
//! `|p - c_v| <= r_v`, the distance from the voxel's centroid `c_v` to the farthest corner of
//! its cube, and `|p - c_v| <= rho_v`, the voxel's own radius (its farthest member, computed
//! once per voxel when first needed). Any pair of originals of voxels `a` and `b` is therefore at
//! least `max(|c_a - c_b| - rho_a - rho_b, gap(cube_a, cube_b))` apart, and a point `p` of `a` is
//! at least `|p - c_b| - rho_b` from every member of `b`.
//!
//! Search: the upper bound `U` starts at the exact minimum over the originals of a seed voxel
//! pair (the voxel-level closest pair, already within a few centimetres of the answer). The `a`
//! voxels are taken in blocks of 3 x 3 x 3 voxel indices, each block with the box of its
//! voxels' cubes; one query of the index over the `b` centroids per block finds the `b` voxels
//! that can hold a point within `U` of the box, and of those only the ones whose cube comes
//! within `U` of the box are paired with the block's voxels. A voxel pair whose bound is below
//! `U` is compared point by point, a row skipped when its point is at least `U` from the other
//! voxel's ball, `U` shrinking as pairs are found. On two surfaces about a metre apart this
//! queries the index ten times less often than one query per `a` voxel, and computes a tenth of
//! the point pairs. Everything skipped has a bound of at least `U`, so the result is exactly the
//! minimum over all pairs of originals (ties: the first pair found, in the order of the blocks).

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

/// Upper bound of `|p - c|` over the points `p` of the cube of voxel `index` (leaf `leaf`),
/// for the voxel's centroid `c`, with a margin for the rounding of `floor(p / leaf)` and of
/// this computation.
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
    // Each voxel's own radius (farthest member from its centroid), computed when first needed
    // (NaN: not yet).
    let mut tight = vec![f64::NAN; grid.len()];
    let rv = |v: usize, tight: &mut Vec<f64>| {
        if tight[v].is_nan() {
            tight[v] = member_radius(grid, members, originals, v);
        }
        tight[v]
    };
    // Point by point, `rb` the own radius of `vb`: a point of `va` at `|p - c_b| > U + rb` from
    // `vb`'s centroid is farther than `U` from all of `vb`'s members (the radius carries a
    // rounding slack of 1e-9 m, far above the rounding of these sums), so its row is skipped.
    let compare = |va: usize, vb: usize, rb: f64, best: &mut OriginalPair, best_d2: &mut f64| {
        best.voxel_pairs += 1;
        let (ma, mb) = (members.of(va), members.of(vb));
        let cb = grid.centroids[vb];
        let mut reach2 = (best_d2.sqrt() + rb).powi(2);
        for &i in ma {
            let p = originals[i as usize];
            if dist2(&p, &cb) > reach2 {
                continue;
            }
            best.point_pairs += mb.len();
            for &j in mb {
                let d2 = dist2(&p, &originals[j as usize]);
                if d2 < *best_d2 {
                    *best_d2 = d2;
                    best.a_index = i as usize;
                    best.b_index = j as usize;
                    reach2 = (d2.sqrt() + rb).powi(2);
                }
            }
        }
    };
    // The start: the seed pair, else the first `a` voxel and its nearest `b` voxel.
    let start = match seed {
        Some((i, j)) if i < a_ids.len() && j < b_ids.len() => Some((a_ids[i], b_ids[j])),
        _ => a_ids.first().and_then(|&va| {
            b_index
                .nearest(&grid.centroids[va])
                .map(|n| (va, b_ids[n.index]))
        }),
    };
    let (sa, sb) = start?;
    let rb = rv(sb, &mut tight);
    compare(sa, sb, rb, &mut best, &mut best_d2);
    if best.a_index == usize::MAX {
        return None;
    }

    // The `a` voxels in groups (blocks of GROUP^3 voxels), each with the box of its voxels'
    // cubes, which holds all their originals. Per group, one query of the `b` index finds the
    // `b` voxels whose centroid lies within `U + rb_max` of the box (a sphere around its centre
    // covers that): no other `b` voxel has an original within `U` of the group's. The start's
    // `U` is already within a few centimetres of the final one, so no ordering is needed.
    // Every `b` member is within `rb_max` of its centroid.
    let rb_max = b_ids
        .iter()
        .map(|&v| cube_radius2(&grid.centroids[v], &grid.indices[v], leaf))
        .fold(0.0f64, f64::max)
        .sqrt()
        * (1.0 + 1e-12)
        + 1e-9;
    let a_groups = groups(grid, a_ids);
    let mut near: Vec<usize> = Vec::new();
    for g in &a_groups {
        let centre = [0, 1, 2].map(|k| ((g.bounds.lo[k] + g.bounds.hi[k]) / 2.0) as f32);
        // With a slack for the rounding of the centre to f32 (relative 6e-8).
        let far = centre.iter().fold(0.0f64, |m, &c| m.max((c as f64).abs()));
        let half = g.bounds.half_diagonal() * (1.0 + 1e-9) + 1e-6 * (1.0 + far);
        near.clear();
        b_index.for_each_within(&centre, half + best_d2.sqrt() + rb_max, |j, _| near.push(j));
        for &j in &near {
            let vb = b_ids[j];
            // The group's box against the `b` voxel's cube.
            if beyond(g.bounds.gap2(&cube_box(&grid.indices[vb], leaf)), best_d2) {
                continue;
            }
            let cb = grid.centroids[vb];
            for &(va, ra_cube) in &g.voxels {
                if (va, vb) == (sa, sb) {
                    continue;
                }
                let u = best_d2.sqrt();
                let dc = dist2(&grid.centroids[va], &cb).sqrt();
                // First with the cubes' radii (no member read), then with the voxels' own.
                if dc - ra_cube - rb_max >= u {
                    continue;
                }
                let rb = rv(vb, &mut tight);
                let lb = (dc - rv(va, &mut tight) - rb).max(cube_gap(
                    &grid.indices[va],
                    &grid.indices[vb],
                    leaf,
                ));
                // A point pair of two voxels whose bound is at least `u` cannot be strictly
                // closer, so skipping it changes no result, only the work.
                if lb < u {
                    compare(va, vb, rb, &mut best, &mut best_d2);
                }
            }
        }
    }
    best.distance = best_d2.sqrt();
    best.a = originals[best.a_index];
    best.b = originals[best.b_index];
    Some(best)
}

/// Voxels per axis of a group of `a` voxels.
const GROUP: i64 = 3;

/// True when a lower bound `g2` of squared distances (a box gap) shows that no pair can be
/// strictly closer than `best_d2`: with a relative margin far above the rounding of the gap
/// and of the pairs' own `dist2` (each a few units in the last place).
#[inline]
fn beyond(g2: f64, best_d2: f64) -> bool {
    g2 * (1.0 - 1e-9) >= best_d2
}

/// An axis-aligned box.
#[derive(Debug, Clone, Copy)]
struct Aabb {
    lo: [f64; 3],
    hi: [f64; 3],
}

impl Aabb {
    /// Squared gap between two boxes (0 when they overlap).
    fn gap2(&self, o: &Aabb) -> f64 {
        let mut s = 0.0;
        for k in 0..3 {
            let d = (o.lo[k] - self.hi[k]).max(self.lo[k] - o.hi[k]).max(0.0);
            s += d * d;
        }
        s
    }

    fn half_diagonal(&self) -> f64 {
        let mut s = 0.0;
        for k in 0..3 {
            let d = (self.hi[k] - self.lo[k]) / 2.0;
            s += d * d;
        }
        s.sqrt()
    }
}

/// The box of the voxel cubes from index `lo` to index `hi` (inclusive), a hair larger than the
/// cubes so that it holds every point `floor(p / leaf)` placed in them (the same slack as
/// [`cube_radius2`]).
fn index_box(lo: &[i64; 3], hi: &[i64; 3], leaf: f64) -> Aabb {
    let mut b = Aabb {
        lo: [0.0; 3],
        hi: [0.0; 3],
    };
    for k in 0..3 {
        let l = lo[k] as f64 * leaf;
        let h = (hi[k] + 1) as f64 * leaf;
        let slack = 1e-12 * (l.abs() + h.abs() + leaf);
        b.lo[k] = l - slack;
        b.hi[k] = h + slack;
    }
    b
}

fn cube_box(index: &[i64; 3], leaf: f64) -> Aabb {
    index_box(index, index, leaf)
}

/// Voxels grouped by block of [`GROUP`]^3 voxel indices, with the box of their cubes.
struct Group {
    bounds: Aabb,
    /// Each voxel with its [`cube_radius`].
    voxels: Vec<(usize, f64)>,
}

fn groups(grid: &VoxelGrid, ids: &[usize]) -> Vec<Group> {
    let mut keyed: Vec<([i64; 3], usize)> = ids
        .iter()
        .map(|&v| (grid.indices[v].map(|i| i.div_euclid(GROUP)), v))
        .collect();
    keyed.sort_unstable();
    let mut out: Vec<Group> = Vec::new();
    let mut span: Option<([i64; 3], [i64; 3], [i64; 3])> = None; // key, lowest, highest index
    let mut voxels = Vec::new();
    let mut flush = |span: &Option<([i64; 3], [i64; 3], [i64; 3])>,
                     voxels: &mut Vec<(usize, f64)>| {
        if let Some((_, lo, hi)) = span {
            out.push(Group {
                bounds: index_box(lo, hi, grid.leaf),
                voxels: std::mem::take(voxels),
            });
        }
    };
    for (key, v) in keyed {
        let i = grid.indices[v];
        match &mut span {
            Some((k, lo, hi)) if *k == key => {
                for a in 0..3 {
                    lo[a] = lo[a].min(i[a]);
                    hi[a] = hi[a].max(i[a]);
                }
            }
            _ => {
                flush(&span, &mut voxels);
                span = Some((key, i, i));
            }
        }
        voxels.push((v, cube_radius(&grid.centroids[v], &i, grid.leaf)));
    }
    flush(&span, &mut voxels);
    out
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
