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
//! side `eps` (so neighbours lie in the 27 surrounding cells) and sorted by cell key (radix);
//! every cell's forward half-neighbourhood (13 cells) is at most 5 slices of the sorted points,
//! found by pointers sweeping the sorted keys. Pass 1 counts neighbourhoods pair by pair over
//! those slices (branch-free, each pair once) and keeps each point's first `K = 7` forward
//! neighbours in fixed slots; pass 2 joins core points with a union-find and keeps each border
//! point's nearest core neighbour, from the kept slots, searching again only for points with
//! more forward neighbours. The slots are a fixed 32 bytes per point: no neighbour list that
//! grows with density is ever stored (Open3D's DBSCAN stores all of them and runs out of memory
//! on dense clouds). Distances are `dist2`'s on coordinates converted to `f64` once.

use serde::Deserialize;

use crate::Point;
use crate::keys::{self, CellsError};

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

/// What pass 2 reads: core flags, sorted coordinates, input index of each sorted point.
struct Pass2<'a> {
    core: &'a [bool],
    sp: &'a [[f64; 3]],
    order: &'a [u32],
}

impl Pass2<'_> {
    /// The pair (i, j) within eps (sorted indices): join two core points (`ri` is i's root,
    /// kept current), or offer a core point to its border neighbour.
    #[inline(always)]
    fn link(
        &self,
        i: usize,
        j: usize,
        ri: &mut u32,
        parent: &mut [u32],
        best: &mut [(f64, u32, u32)],
    ) {
        if self.core[i] {
            if self.core[j] {
                if parent[j] == *ri {
                    return; // already joined (the common case): skip the walk
                }
                let rj = find(parent, j as u32);
                if rj != *ri {
                    let lo = (*ri).min(rj);
                    parent[(*ri).max(rj) as usize] = lo;
                    *ri = lo;
                }
            } else {
                let d = d2(&self.sp[i], &self.sp[j]);
                offer(&mut best[j], d, self.order[i], i as u32);
            }
        } else if self.core[j] {
            let d = d2(&self.sp[i], &self.sp[j]);
            offer(&mut best[i], d, self.order[j], j as u32);
        }
    }
}

#[inline]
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
    // after the rounding of p / cell (relative margin 1e-7, far above the rounding of the
    // quotients).
    let cell = eps * (1.0 + 1e-7);
    let (rel, extent) = cell_coords(points, cell).map_err(|e| match e {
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
    let (by, bz) = (bits(extent[1]), bits(extent[2]));
    let total_bits = bits(extent[0]) + by + bz;
    let key_of = |c: [u32; 3]| -> u64 {
        ((c[0] as u64 + 1) << (by + bz)) | ((c[1] as u64 + 1) << bz) | (c[2] as u64 + 1)
    };
    let delta = |dx: i64, dy: i64, dz: i64| -> u64 { ((dx << (by + bz)) + (dy << bz) + dz) as u64 };
    // Points sorted by cell (within a cell, by input index), and the key of each sorted point:
    // one radix sort of `key << idx_bits | i` when it fits a u64, else the general radix sort.
    let idx_bits = 64 - (n as u64).leading_zeros();
    let (order, sorted_keys): (Vec<u32>, Vec<u64>) = if total_bits + idx_bits <= 64 {
        let mut packed: Vec<u64> = rel
            .iter()
            .enumerate()
            .map(|(i, &c)| (key_of(c) << idx_bits) | i as u64)
            .collect();
        keys::radix_sort_bits(&mut packed, idx_bits, idx_bits + total_bits);
        let mask = (1u64 << idx_bits) - 1;
        packed
            .iter()
            .map(|&k| ((k & mask) as u32, k >> idx_bits))
            .unzip()
    } else {
        let keys_in: Vec<u64> = rel.iter().map(|&c| key_of(c)).collect();
        let order = keys::radix_order(&keys_in, total_bits);
        let sorted = order.iter().map(|&i| keys_in[i as usize]).collect();
        (order, sorted)
    };
    drop(rel);
    // Coordinates in f64 once (the distances are then `dist2`'s, bit for bit).
    let sp: Vec<[f64; 3]> = order
        .iter()
        .map(|&i| points[i as usize].map(|x| x as f64))
        .collect();
    let mut start: Vec<u32> = Vec::with_capacity(n + 2);
    let mut cell_key: Vec<u64> = Vec::with_capacity(n + 1);
    let mut last = u64::MAX; // never a key: keys are padded by one cell
    for (s, &k) in sorted_keys.iter().enumerate() {
        if k != last {
            start.push(s as u32);
            cell_key.push(k);
            last = k;
        }
    }
    drop(sorted_keys);
    let ncells = cell_key.len();
    start.push(n as u32);
    cell_key.push(u64::MAX); // sentinel: stops the sweeps below
    start.push(n as u32);

    // The forward half of a cell's neighbourhood is 5 slices of the sorted points: the rest of
    // its own cell with the next cell of its column (z + 1), and the columns (0, 1), (1, -1),
    // (1, 0), (1, 1), each the cells z - 1 ..= z + 1 (consecutive in key order). The columns
    // are found by two pointers per offset sweeping forward once over the sorted keys
    // (`key + delta` increases with the key), during pass 1.
    let cols_d: [(u64, u64); 4] =
        [(0, 1), (1, -1), (1, 0), (1, 1)].map(|(dx, dy)| (delta(dx, dy, -1), delta(dx, dy, 1)));
    let own_end = |c: usize| -> usize {
        if cell_key[c + 1] == cell_key[c] + 1 {
            start[c + 2] as usize
        } else {
            start[c + 1] as usize
        }
    };

    // Pass 1: neighbourhood sizes, each pair once. Branch-free: a mispredicted branch per pair
    // cost more than the distance itself. The first K forward neighbours of each point are kept
    // for pass 2 (a fixed K + 1 slots per point, the last one a sink: memory does not grow with
    // density); the column slices of a cell with a point that has more are kept for pass 2.
    let mut count = vec![1u32; n];
    let mut nb = vec![0u32; n * (K + 1)];
    let mut nfwd = vec![0u8; n];
    let mut overflow: Vec<(u32, [(u32, u32); 4])> = Vec::new();
    let mut ptr = [(0usize, 0usize); 4];
    for c in 0..ncells {
        let key = cell_key[c];
        let mut cols = [(0u32, 0u32); 4];
        for (o, &(lo_d, hi_d)) in cols_d.iter().enumerate() {
            let (mut p, mut e) = ptr[o];
            let lo = key.wrapping_add(lo_d);
            let hi = key.wrapping_add(hi_d);
            while cell_key[p] < lo {
                p += 1;
            }
            e = e.max(p);
            while cell_key[e] <= hi {
                e += 1;
            }
            ptr[o] = (p, e);
            cols[o] = (start[p], start[e]);
        }
        let (a0, own) = (start[c] as usize, own_end(c));
        let mut spill = false;
        for i in a0..start[c + 1] as usize {
            let pi = sp[i];
            let mut acc = 0u32;
            let slots = &mut nb[i * (K + 1)..(i + 1) * (K + 1)];
            let mut scan = |a: usize, b: usize, acc: &mut u32| {
                for ((q, k), j) in sp[a..b].iter().zip(&mut count[a..b]).zip(a as u32..) {
                    let w = (d2(&pi, q) <= eps2) as u32;
                    slots[(*acc as usize).min(K)] = j;
                    *acc += w;
                    *k += w;
                }
            };
            scan(i + 1, own, &mut acc);
            for &(a, b) in &cols {
                scan(a as usize, b as usize, &mut acc);
            }
            count[i] += acc;
            nfwd[i] = acc.min(K as u32 + 1) as u8;
            spill |= acc as usize > K;
        }
        if spill {
            overflow.push((c as u32, cols));
        }
    }
    let min_pts = params.min_pts.min(u32::MAX as usize) as u32;
    let core: Vec<bool> = count.iter().map(|&k| k >= min_pts).collect();
    drop(count);

    // Pass 2, over the same pairs: core points within eps are joined (union-find), and a border
    // point keeps its nearest core neighbour (ties: the lower input index), as (squared
    // distance, input index, sorted index).
    let mut parent: Vec<u32> = (0..n as u32).collect();
    let mut best: Vec<(f64, u32, u32)> = vec![(f64::INFINITY, u32::MAX, u32::MAX); n];
    let st = Pass2 {
        core: &core,
        sp: &sp,
        order: &order,
    };
    let mut spilled = overflow.iter().peekable();
    for c in 0..ncells {
        let cols = match spilled.peek() {
            Some(&&(oc, cols)) if oc as usize == c => {
                spilled.next();
                Some(cols)
            }
            _ => None,
        };
        for i in start[c] as usize..start[c + 1] as usize {
            // i's root, kept current as it joins others (most neighbours are already in its set).
            let mut ri = if core[i] {
                find(&mut parent, i as u32)
            } else {
                0
            };
            let k = nfwd[i] as usize;
            if k <= K {
                for &j in &nb[i * (K + 1)..i * (K + 1) + k] {
                    st.link(i, j as usize, &mut ri, &mut parent, &mut best);
                }
                continue;
            }
            let cols = cols.expect("the slices of a cell with a spilled point are kept");
            let pi = sp[i];
            let own = (i as u32 + 1, own_end(c) as u32);
            for &(a, b) in std::iter::once(&own).chain(&cols) {
                // The neighbours within eps as a bit mask (branch-free), then only those.
                let mut base = a as usize;
                while base < b as usize {
                    let end = (b as usize).min(base + 64);
                    let mut mask = 0u64;
                    for (t, q) in sp[base..end].iter().enumerate() {
                        mask |= ((d2(&pi, q) <= eps2) as u64) << t;
                    }
                    while mask != 0 {
                        let j = base + mask.trailing_zeros() as usize;
                        mask &= mask - 1;
                        st.link(i, j, &mut ri, &mut parent, &mut best);
                    }
                    base = end;
                }
            }
        }
    }
    let mut raw = vec![-1i64; n];
    let mut core_orig = vec![false; n];
    for s in 0..n {
        let root = if core[s] {
            Some(s as u32)
        } else if best[s].2 != u32::MAX {
            Some(best[s].2)
        } else {
            None
        };
        let i = order[s] as usize;
        if let Some(j) = root {
            raw[i] = find(&mut parent, j) as i64;
        }
        core_orig[i] = core[s];
    }
    // Peak working set, counted generously (everything as if alive at once).
    let work_bytes = n * 12 // cell coordinates
        + n * 8 // packed sort keys
        + n * 8 // sorted keys
        + order.capacity() * 4
        + sp.capacity() * 24
        + start.capacity() * 4
        + cell_key.capacity() * 8
        + overflow.capacity() * 36
        + n * 4 // counts
        + nb.capacity() * 4
        + nfwd.capacity()
        + parent.capacity() * 4
        + core.capacity()
        + best.capacity() * 16
        + raw.capacity() * 8
        + core_orig.capacity();
    let mut out = Clustering::from_raw(&raw, core_orig);
    out.work_bytes = work_bytes;
    Ok(out)
}

/// Forward neighbours kept per point between the passes.
const K: usize = 7;

/// `dist2` of two points already in `f64` (the same operations in the same order).
#[inline(always)]
fn d2(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    let (x, y, z) = (a[0] - b[0], a[1] - b[1], a[2] - b[2]);
    x * x + y * y + z * z
}

/// A border point's candidate core neighbour (input index `j`, sorted index `s`): keep the
/// nearer, then the lower input index.
#[inline]
fn offer(best: &mut (f64, u32, u32), d: f64, j: u32, s: u32) {
    if (d, j) < (best.0, best.1) {
        *best = (d, j, s);
    }
}

/// Cell coordinates of every point relative to the minimum cell, and the extent per axis.
/// Fast path: quotients by multiplication, floored through the `1.5 * 2^52` addition, for
/// clouds whose quotients are all below `2^20` (no exact floor is needed here, only a
/// consistent one: the cell's margin covers the rounding). Otherwise the general
/// [`keys::cells`], which reports the errors.
fn cell_coords(points: &[Point], cell: f64) -> Result<(Vec<[u32; 3]>, [i64; 3]), CellsError> {
    const LIMIT: f64 = (1u64 << 20) as f64;
    const MAGIC: f64 = 6_755_399_441_055_744.0; // 1.5 * 2^52
    let inv = 1.0 / cell;
    let mut ok = true;
    let mut abs: Vec<[i32; 3]> = Vec::with_capacity(points.len());
    let mut lo = [i32::MAX; 3];
    let mut hi = [i32::MIN; 3];
    for p in points {
        let mut c = [0i32; 3];
        for k in 0..3 {
            let q = p[k] as f64 * inv;
            ok &= q.abs() < LIMIT; // false for NaN
            let y = q + MAGIC;
            let r = y - MAGIC;
            let n = (y.to_bits() as i64).wrapping_sub(MAGIC.to_bits() as i64) as i32;
            c[k] = n.wrapping_sub((q < r) as i32);
            lo[k] = lo[k].min(c[k]);
            hi[k] = hi[k].max(c[k]);
        }
        abs.push(c);
    }
    if !ok {
        let g = keys::cells(points, cell)?;
        let rel = (0..points.len()).map(|i| g.rel(i)).collect();
        return Ok((rel, g.extent));
    }
    let rel = abs
        .iter()
        .map(|c| crate::nearest::each3(|k| (c[k] - lo[k]) as u32))
        .collect();
    Ok((rel, [0, 1, 2].map(|k| (hi[k] - lo[k]) as i64 + 1)))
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
    fn wide_clouds_take_the_radix_path_and_match_the_reference() {
        // About 10^6 cells of eps per axis (60 key bits) and 40 points (6 index bits): the
        // packed key does not fit a u64, so the points are ordered by the general radix sort.
        let mut pts = Vec::new();
        for i in 0..20 {
            let d = i as f32 * 0.0004;
            pts.push([d, 0.0, 0.0]);
            pts.push([1000.0 + d, 1000.0, 1000.0 - d]);
        }
        let params = DbscanParams {
            eps: 0.001,
            min_pts: 3,
        };
        let c = dbscan(&pts, &params).unwrap();
        let r = crate::reference::dbscan(&pts, &params);
        assert_eq!(c.labels(), r.labels());
        assert_eq!(c.core(), r.core());
        assert_eq!(c.sizes(), &[20, 20]);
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
