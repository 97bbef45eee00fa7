//! Exact DBSCAN on a uniform grid.
//!
//! Definitions (Ester et al. 1996, as the paper uses them): the neighbourhood of `p` is every
//! point `q` with `|p - q| <= eps`, `p` included; `p` is a *core* point when its neighbourhood
//! has at least `min_pts` points. Clusters are the connected components of the graph of core
//! points joined when within `eps`; a non-core point within `eps` of a core point is a *border*
//! point and joins the cluster of its nearest core neighbour (ties: the lower input index); every
//! other point is noise.
//!
//! The core partition is order-independent and equals a brute-force computation
//! ([`crate::reference::dbscan`]) exactly. Border assignment by nearest core point makes the
//! whole labelling deterministic too.
//!
//! Memory is bounded by `O(n)` whatever the density: points are bucketed into cubic cells of
//! side `eps` (so neighbours lie in the 27 surrounding cells), neighbour counts are accumulated
//! pair by pair over each cell and its 13 "forward" neighbours, and core points are joined with
//! a union-find. Cells are sorted by a dense key (radix sort); the neighbour cells of a cell are
//! found by pointers sweeping the sorted keys, 3 consecutive cells per column. No neighbour list
//! of points is ever stored (Open3D's DBSCAN stores all of them and runs out
//! of memory on dense clouds).

use serde::Deserialize;

use crate::keys::{self, CellsError};
use crate::{Point, dist2};

/// Label of a noise point.
pub const NOISE: i32 = -1;

/// DBSCAN's two parameters.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DbscanParams {
    /// Neighbourhood radius (metres), inclusive. The paper: 0.11.
    pub eps: f64,
    /// Minimum neighbourhood size of a core point, the point itself included. The paper: 4.
    pub min_pts: usize,
}

impl Default for DbscanParams {
    fn default() -> Self {
        DbscanParams {
            eps: 0.11,
            min_pts: 4,
        }
    }
}

/// Why DBSCAN could not run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DbscanError {
    /// `eps` is NaN, infinite or not positive.
    #[error("DBSCAN eps must be a finite length > 0 m, got {0}")]
    BadEps(f64),
    /// `min_pts` is zero.
    #[error("DBSCAN min_pts must be at least 1")]
    BadMinPts,
    /// A point is not finite, or its cell index does not fit.
    #[error("point {index} {point:?} cannot be placed on the eps grid (non-finite or too far)")]
    NotRepresentable {
        /// Index of the point.
        index: usize,
        /// The point.
        point: Point,
    },
    /// The cloud spans more than 2^21 cells of size eps along an axis.
    #[error("cloud spans {cells} cells of {eps} m along axis {axis} (at most 2^21)")]
    ExtentTooLarge {
        /// 0 = x, 1 = y, 2 = z.
        axis: usize,
        /// Cells spanned.
        cells: i128,
        /// The eps.
        eps: f64,
    },
}

/// A DBSCAN labelling. Cluster ids are ranked: cluster 0 is the largest, ties broken by the
/// lowest input index in the cluster.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Clustering {
    labels: Vec<i32>,
    sizes: Vec<usize>,
    core: Vec<bool>,
    work_bytes: usize,
}

impl Clustering {
    /// Cluster id per input point (`0..num_clusters()`), or [`NOISE`].
    pub fn labels(&self) -> &[i32] {
        &self.labels
    }

    /// Size (core + border points) of each cluster, descending.
    pub fn sizes(&self) -> &[usize] {
        &self.sizes
    }

    /// Number of clusters.
    pub fn num_clusters(&self) -> usize {
        self.sizes.len()
    }

    /// Whether point `i` is a core point.
    pub fn is_core(&self, i: usize) -> bool {
        self.core[i]
    }

    /// The core flag of every point.
    pub fn core(&self) -> &[bool] {
        &self.core
    }

    /// Number of noise points.
    pub fn noise(&self) -> usize {
        self.labels.iter().filter(|&&l| l == NOISE).count()
    }

    /// Input indices of the points of cluster `k`, ascending.
    pub fn members(&self, k: usize) -> Vec<usize> {
        let k = k as i32;
        (0..self.labels.len())
            .filter(|&i| self.labels[i] == k)
            .collect()
    }

    /// Peak bytes of working memory the run allocated (excluding this result).
    pub fn work_bytes(&self) -> usize {
        self.work_bytes
    }

    /// Builds a clustering from raw labels (cluster ids in `0..raw.len()`, negative for noise)
    /// and core flags, ranking clusters by size (ties: lowest first index). Used by the fast
    /// implementation, the reference and the baseline alike.
    pub fn from_raw(raw: &[i64], core: Vec<bool>) -> Clustering {
        let n = raw.len();
        // slot[r] = cluster number in first-seen order; first[k], size[k].
        let mut slot = vec![u32::MAX; n];
        let mut size: Vec<usize> = Vec::new();
        for &r in raw {
            if r < 0 {
                continue;
            }
            let r = r as usize;
            assert!(r < n, "raw cluster id {r} out of range");
            if slot[r] == u32::MAX {
                slot[r] = size.len() as u32;
                size.push(0);
            }
            size[slot[r] as usize] += 1;
        }
        // First-seen order is ascending first index, so a stable sort by size gives the ties.
        let mut order: Vec<usize> = (0..size.len()).collect();
        order.sort_by_key(|&k| std::cmp::Reverse(size[k]));
        let mut rank = vec![0i32; size.len()];
        for (r, &k) in order.iter().enumerate() {
            rank[k] = r as i32;
        }
        let labels = raw
            .iter()
            .map(|&r| {
                if r < 0 {
                    NOISE
                } else {
                    rank[slot[r as usize] as usize]
                }
            })
            .collect();
        let sizes = order.iter().map(|&k| size[k]).collect();
        Clustering {
            labels,
            sizes,
            core,
            work_bytes: 0,
        }
    }
}

fn find(parent: &mut [u32], mut i: u32) -> u32 {
    while parent[i as usize] != i {
        let p = parent[i as usize];
        parent[i as usize] = parent[p as usize];
        i = p;
    }
    i
}

/// Runs exact DBSCAN.
///
/// # Example
/// ```
/// use lhd_pointcloud::{dbscan, DbscanParams, NOISE};
/// let pts = [[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.2, 0.0, 0.0], [5.0, 0.0, 0.0]];
/// let c = dbscan(&pts, &DbscanParams { eps: 0.11, min_pts: 2 }).unwrap();
/// assert_eq!(c.labels(), &[0, 0, 0, NOISE]);
/// assert_eq!(c.sizes(), &[3]);
/// ```
pub fn dbscan(points: &[Point], params: &DbscanParams) -> Result<Clustering, DbscanError> {
    let eps = params.eps;
    if !eps.is_finite() || eps <= 0.0 {
        return Err(DbscanError::BadEps(eps));
    }
    if params.min_pts == 0 {
        return Err(DbscanError::BadMinPts);
    }
    let n = points.len();
    if n == 0 {
        return Ok(Clustering::default());
    }
    let eps2 = eps * eps;
    // Cells slightly larger than eps: two points within eps are then in adjacent cells even
    // after the rounding of p / cell.
    let cell = eps * (1.0 + 1e-7);
    let grid = keys::cells(points, cell).map_err(|e| match e {
        CellsError::NotRepresentable { index } => DbscanError::NotRepresentable {
            index,
            point: points[index],
        },
        CellsError::ExtentTooLarge { axis, cells } => {
            DbscanError::ExtentTooLarge { axis, cells, eps }
        }
    })?;

    // Dense cell keys with one cell of padding on every side, so that the key of a neighbour
    // cell is `key + delta` (a constant per offset) and never underflows.
    let bits = |e: i64| 64 - ((e + 1) as u64).leading_zeros(); // holds 0..=e+1
    let (by, bz) = (bits(grid.extent[1]), bits(grid.extent[2]));
    let total_bits = bits(grid.extent[0]) + by + bz;
    let key_of = |c: [u32; 3]| -> u64 {
        ((c[0] as u64 + 1) << (by + bz)) | ((c[1] as u64 + 1) << bz) | (c[2] as u64 + 1)
    };
    let delta = |dx: i64, dy: i64, dz: i64| -> u64 { ((dx << (by + bz)) + (dy << bz) + dz) as u64 };
    let keys_in: Vec<u64> = (0..n).map(|i| key_of(grid.rel(i))).collect();
    // Points sorted by cell (stable radix sort: within a cell, input order).
    let order = keys::radix_order(&keys_in, total_bits);
    let sp: Vec<Point> = order.iter().map(|&i| points[i as usize]).collect();
    let mut start: Vec<u32> = Vec::new();
    let mut cell_key: Vec<u64> = Vec::new();
    for (s, &i) in order.iter().enumerate() {
        let k = keys_in[i as usize];
        if cell_key.last() != Some(&k) {
            start.push(s as u32);
            cell_key.push(k);
        }
    }
    drop(keys_in);
    let ncells = cell_key.len();
    start.push(n as u32);

    // For every cell and each of the 9 columns (dx, dy) around it, the points of the cells
    // (x + dx, y + dy, z - 1 ..= z + 1): consecutive cells in key order, so one slice of `sp`.
    // Found by 9 pointers sweeping forward once over the sorted cells (keys + delta are
    // increasing): no hashing, no search.
    let mut cols: Vec<[(u32, u32); 9]> = vec![[(0, 0); 9]; ncells];
    for (o, col) in (0..9).map(|o| (o, [o as i64 / 3 - 1, o as i64 % 3 - 1])) {
        let lo_d = delta(col[0], col[1], -1);
        let hi_d = delta(col[0], col[1], 1);
        let mut p = 0usize;
        for c in 0..ncells {
            let lo = cell_key[c].wrapping_add(lo_d);
            let hi = cell_key[c].wrapping_add(hi_d);
            while p < ncells && cell_key[p] < lo {
                p += 1;
            }
            let mut e = p;
            while e < ncells && cell_key[e] <= hi {
                e += 1;
            }
            cols[c][o] = (start[p], start[e]);
        }
    }
    let range = |c: usize| start[c] as usize..start[c + 1] as usize;
    // The forward half of a cell's neighbourhood: the columns (0, 1), (1, -1), (1, 0), (1, 1)
    // whole, and in its own column the cells after it.
    let forward = |c: usize| {
        let own = (start[c + 1], cols[c][4].1);
        [own, cols[c][5], cols[c][6], cols[c][7], cols[c][8]]
            .into_iter()
            .map(|(a, b)| a as usize..b as usize)
    };

    // Pass 1: neighbourhood sizes, each pair once.
    let mut count = vec![1u32; n];
    for c in 0..ncells {
        let r = range(c);
        // Branch-free: a mispredicted branch per pair cost more than the distance itself.
        for i in r.clone() {
            for j in i + 1..r.end {
                let w = (dist2(&sp[i], &sp[j]) <= eps2) as u32;
                count[i] += w;
                count[j] += w;
            }
        }
        for r2 in forward(c) {
            for i in r.clone() {
                let mut ci = 0;
                for j in r2.clone() {
                    let w = (dist2(&sp[i], &sp[j]) <= eps2) as u32;
                    ci += w;
                    count[j] += w;
                }
                count[i] += ci;
            }
        }
    }
    let min_pts = params.min_pts.min(u32::MAX as usize) as u32;
    let core: Vec<bool> = count.iter().map(|&k| k >= min_pts).collect();
    drop(count);

    // Pass 2: join core points within eps.
    let mut parent: Vec<u32> = (0..n as u32).collect();
    for c in 0..ncells {
        let r = range(c);
        for i in r.clone() {
            if !core[i] {
                continue;
            }
            // Most core neighbours are already in i's set after a few unions: test the roots
            // first (a well-predicted branch), the distance only for pairs that would join.
            let mut ri = find(&mut parent, i as u32);
            for r2 in std::iter::once(i + 1..r.end).chain(forward(c)) {
                for j in r2 {
                    if !core[j] {
                        continue;
                    }
                    let rj = find(&mut parent, j as u32);
                    if rj != ri && dist2(&sp[i], &sp[j]) <= eps2 {
                        let lo = ri.min(rj);
                        parent[ri.max(rj) as usize] = lo;
                        ri = lo;
                    }
                }
            }
        }
    }

    // Pass 3: border points join their nearest core neighbour; raw label = root (sorted index).
    let mut raw = vec![-1i64; n];
    for (c, col) in cols.iter().enumerate() {
        for i in range(c) {
            if core[i] {
                raw[order[i] as usize] = find(&mut parent, i as u32) as i64;
                continue;
            }
            let mut best: Option<(f64, u32, usize)> = None; // (d2, original index, sorted index)
            for &(a, b) in col {
                for j in a as usize..b as usize {
                    if !core[j] {
                        continue;
                    }
                    let d = dist2(&sp[i], &sp[j]);
                    if d <= eps2 {
                        let cand = (d, order[j], j);
                        if best.is_none_or(|b| (cand.0, cand.1) < (b.0, b.1)) {
                            best = Some(cand);
                        }
                    }
                }
            }
            if let Some((_, _, j)) = best {
                raw[order[i] as usize] = find(&mut parent, j as u32) as i64;
            }
        }
    }
    let mut core_orig = vec![false; n];
    for (s, &i) in order.iter().enumerate() {
        core_orig[i as usize] = core[s];
    }
    // Peak working set, counted generously (everything as if alive at once).
    let work_bytes = n * 24 // absolute cells inside keys::cells
        + n * 8 // dense keys
        + n * 32 // radix sort buffers
        + order.capacity() * 4
        + sp.capacity() * 12
        + start.capacity() * 4
        + cell_key.capacity() * 8
        + cols.capacity() * 72
        + n * 4 // counts
        + parent.capacity() * 4
        + core.capacity()
        + raw.capacity() * 8;
    let mut out = Clustering::from_raw(&raw, core_orig);
    out.work_bytes = work_bytes;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eps_is_inclusive_and_border_points_join() {
        // 0, 1, 2 on a line with eps 1: the middle is core (3 >= 3), the ends are border.
        let pts = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [2.0, 0.0, 0.0],
            [3.5, 0.0, 0.0],
        ];
        let c = dbscan(
            &pts,
            &DbscanParams {
                eps: 1.0,
                min_pts: 3,
            },
        )
        .unwrap();
        assert_eq!(c.labels(), &[0, 0, 0, NOISE]);
        assert_eq!(c.core(), &[false, true, false, false]);
    }

    #[test]
    fn bad_parameters_are_errors() {
        let p = [[0.0; 3]];
        assert!(
            dbscan(
                &p,
                &DbscanParams {
                    eps: 0.0,
                    min_pts: 1
                }
            )
            .is_err()
        );
        assert!(
            dbscan(
                &p,
                &DbscanParams {
                    eps: f64::NAN,
                    min_pts: 1
                }
            )
            .is_err()
        );
        assert!(
            dbscan(
                &p,
                &DbscanParams {
                    eps: 0.1,
                    min_pts: 0
                }
            )
            .is_err()
        );
        assert!(matches!(
            dbscan(&[[0.0; 3], [f32::NAN, 0.0, 0.0]], &DbscanParams::default()),
            Err(DbscanError::NotRepresentable { index: 1, .. })
        ));
    }

    #[test]
    fn min_pts_one_makes_every_point_core() {
        let c = dbscan(
            &[[0.0; 3], [9.0, 0.0, 0.0]],
            &DbscanParams {
                eps: 0.1,
                min_pts: 1,
            },
        )
        .unwrap();
        assert_eq!(c.sizes(), &[1, 1]);
        assert_eq!(c.labels(), &[0, 1]);
    }
}
