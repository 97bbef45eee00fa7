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
//! on dense clouds). Distances are `dist2`'s on coordinates converted to `f64` once. Union-find
//! hangs the larger root under the smaller, so in ascending order one step from each point
//! reaches its root at the end. Branches whose outcome follows the data (the sweeps' steps, new
//! cells, union-find's common cases, a point's root) are arithmetic: on the detector's frames a
//! mispredicted branch cost more than the few instructions it saves.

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
    /// The cloud spans more than 2^21 cells of size eps along an axis, or so many along all
    /// three that a cell key (each axis padded by a cell) would not fit 64 bits (two axes of
    /// 2^21 - 1 cells or more; `axis` is then the widest).
    #[error(
        "cloud spans {cells} cells of {eps} m along axis {axis} (at most 2^21, and the cell keys of all three axes together at most 64 bits)"
    )]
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
                // Only roots gain children and every root is the least index of its set, so
                // nothing hangs under j > i yet: when j is its own parent it is alone and
                // joins i's root directly; when it hangs off i's root, directly or one step
                // below, it is joined already (then hung directly off the root). The common
                // cases as one test: a minimum of differences is 0 when one of them is (three
                // separate branches were each unpredictable).
                let pj = parent[j];
                let ppj = parent[pj as usize];
                if (pj ^ *ri).min(pj ^ j as u32).min(ppj ^ *ri) == 0 {
                    parent[j] = *ri;
                    return;
                }
                let rj = find(parent, j as u32);
                if rj != *ri {
                    let lo = (*ri).min(rj);
                    parent[(*ri).max(rj) as usize] = lo;
                    *ri = lo;
                }
                parent[j] = *ri; // j's root now: its later checks take the fast path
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
    let (cells, lo, extent) = cell_coords(points, cell).map_err(|e| match e {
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
    if total_bits > 64 {
        // The padded keys and their neighbours' (`key + delta`) would wrap.
        let axis = (0..3).rev().max_by_key(|&k| extent[k]).unwrap_or(0);
        return Err(DbscanError::ExtentTooLarge {
            axis,
            cells: extent[axis] as i128,
            eps,
        });
    }
    let key_of = |c: &[i32; 3]| -> u64 {
        let r = |k: usize| (c[k].wrapping_sub(lo[k]) as u32 as u64) + 1;
        (r(0) << (by + bz)) | (r(1) << bz) | r(2)
    };
    let delta = |dx: i64, dy: i64, dz: i64| -> u64 { ((dx << (by + bz)) + (dy << bz) + dz) as u64 };
    // Points sorted by cell (within a cell, by input index): one radix sort of
    // `key << idx_bits | i` when it fits a u64, else the general radix sort. Then, in one pass
    // over the sorted points, the input index of each, its coordinates in f64 (the distances are
    // then `dist2`'s, bit for bit) and the first point and key of every cell.
    let idx_bits = 64 - (n as u64).leading_zeros();
    let (order, mut start, mut cell_key) = if total_bits + idx_bits <= 64 {
        let mut packed: Vec<u64> = cells
            .iter()
            .zip(0u64..)
            .map(|(c, i)| (key_of(c) << idx_bits) | i)
            .collect();
        drop(cells);
        keys::radix_sort_bits(&mut packed, idx_bits, idx_bits + total_bits);
        let (start, cell_key) = cell_starts(packed.iter().map(|&k| k >> idx_bits), n);
        let mask = (1u64 << idx_bits) - 1;
        let order: Vec<u32> = packed.iter().map(|&k| (k & mask) as u32).collect();
        (order, start, cell_key)
    } else {
        let keys_in: Vec<u64> = cells.iter().map(key_of).collect();
        drop(cells);
        let order = keys::radix_order(&keys_in, total_bits);
        let (start, cell_key) = cell_starts(order.iter().map(|&i| keys_in[i as usize]), n);
        (order, start, cell_key)
    };
    let sp: Vec<[f64; 3]> = order
        .iter()
        .map(|&i| points[i as usize].map(|x| x as f64))
        .collect();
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
    let mut overflow: Vec<Spilled> = Vec::new();
    let mut ptr = [(0usize, 0usize); 4];
    for c in 0..ncells {
        let key = cell_key[c];
        // The forward ranges of the cell: `i + 1 .. end0` for point i (its own cell's rest and
        // the next cell of its column), then the four column windows.
        let (a0, a1) = (start[c] as usize, start[c + 1] as usize);
        let end0 = own_end(c) as u32;
        let mut rest = [(0u32, 0u32); 4];
        for (o, &(lo_d, hi_d)) in cols_d.iter().enumerate() {
            let (mut p, mut e) = ptr[o];
            let lo = key.wrapping_add(lo_d);
            let hi = key.wrapping_add(hi_d);
            // Pointers move about one cell per cell on average: two conditional steps
            // without a branch (a mispredicted loop exit cost more), then the rare rest.
            p += (cell_key[p] < lo) as usize;
            p += (cell_key[p] < lo) as usize;
            while cell_key[p] < lo {
                p += 1;
            }
            e = e.max(p);
            e += (cell_key[e] <= hi) as usize;
            e += (cell_key[e] <= hi) as usize;
            while cell_key[e] <= hi {
                e += 1;
            }
            ptr[o] = (p, e);
            rest[o] = (start[p], start[e]);
        }
        let mut spill = false;
        for i in a0..a1 {
            let pi = sp[i];
            let mut acc = 0u32;
            let slots = &mut nb[i * (K + 1)..(i + 1) * (K + 1)];
            let mut scan = |a: usize, b: usize, acc: &mut u32| {
                for ((q, k), j) in sp[a..b].iter().zip(&mut count[a..b]).zip(a as u32..) {
                    let w = (d2(&pi, q) <= eps2) as u32;
                    // Slot `acc` (the next free one, or the sink K while acc = K); beyond K
                    // the slots wrap, but then the point spills and they are not read.
                    slots[*acc as usize & K] = j;
                    *acc += w;
                    *k += w;
                }
            };
            scan(i + 1, end0 as usize, &mut acc);
            for &(a, b) in &rest {
                scan(a as usize, b as usize, &mut acc);
            }
            count[i] += acc;
            nfwd[i] = acc.min(K as u32 + 1) as u8;
            spill |= acc as usize > K;
        }
        if spill {
            overflow.push((a1 as u32, end0, rest));
        }
    }
    let min_pts = params.min_pts.min(u32::MAX as usize) as u32;
    let core: Vec<bool> = count.iter().map(|&k| k >= min_pts).collect();
    drop(count);

    // Pass 2, over the same pairs: core points within eps are joined (union-find), and a border
    // point keeps its nearest core neighbour (ties: the lower input index), as (squared
    // distance, input index, sorted index).
    let mut parent: Vec<u32> = Vec::with_capacity(n + 1);
    parent.extend(0..n as u32);
    let mut best: Vec<(f64, u32, u32)> = vec![(f64::INFINITY, u32::MAX, u32::MAX); n];
    let st = Pass2 {
        core: &core,
        sp: &sp,
        order: &order,
    };
    // Points in sorted order; a spilled point's cell is the first kept cell ending after it.
    let mut spilled = 0usize;
    for i in 0..n {
        let k = nfwd[i] as usize;
        if k == 0 {
            continue;
        }
        // i's root, kept current as it joins others (most neighbours are already in its set).
        let mut ri = if core[i] {
            find(&mut parent, i as u32)
        } else {
            0
        };
        if k <= K {
            for &j in &nb[i * (K + 1)..i * (K + 1) + k] {
                st.link(i, j as usize, &mut ri, &mut parent, &mut best);
            }
            continue;
        }
        while overflow[spilled].0 as usize <= i {
            spilled += 1;
        }
        let (_, end0, cols) = overflow[spilled];
        let pi = sp[i];
        let own = (i as u32 + 1, end0);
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
    drop(nb);
    // Every parent is at most its child (joins hang the larger root under the smaller, path
    // halving only shortens), so in ascending order one step reaches the root: the parent's
    // own parent is already its root.
    for s in 0..n {
        parent[s] = parent[parent[s] as usize];
    }
    // The cluster of every sorted point as its root (a core point's own, a border point's
    // nearest core neighbour's), `n` for noise (a sentinel root), without a branch.
    parent.push(n as u32);
    let root_of = |s: usize| -> usize {
        let via = if core[s] { s as u32 } else { best[s].2 };
        parent[(via as usize).min(n)] as usize
    };
    // Per root: size and lowest input index; clusters ranked by size, ties by lowest index
    // (the order of `Clustering::from_raw`).
    let mut size_first: Vec<(u32, u32)> = vec![(0, u32::MAX); n + 1];
    for s in 0..n {
        let e = &mut size_first[root_of(s)];
        e.0 += 1;
        e.1 = e.1.min(order[s]);
    }
    let mut ranked: Vec<(std::cmp::Reverse<u32>, u32, u32)> = (0..n)
        .filter(|&s| core[s] && parent[s] as usize == s)
        .map(|s| {
            (
                std::cmp::Reverse(size_first[s].0),
                size_first[s].1,
                s as u32,
            )
        })
        .collect();
    ranked.sort_unstable();
    for (k, &(_, _, r)) in ranked.iter().enumerate() {
        size_first[r as usize].0 = k as u32;
    }
    size_first[n].0 = NOISE as u32;
    let mut labels = vec![NOISE; n];
    let mut core_orig = vec![false; n];
    for s in 0..n {
        let i = order[s] as usize;
        labels[i] = size_first[root_of(s)].0 as i32;
        core_orig[i] = core[s];
    }
    // Peak working set, counted generously (everything as if alive at once).
    let work_bytes = n * 12 // cell coordinates
        + n * 8 // packed sort keys
        + n * 8 // radix sort buffer
        + order.capacity() * 4
        + sp.capacity() * 24
        + start.capacity() * 4
        + cell_key.capacity() * 8
        + overflow.capacity() * 40
        + n * 4 // counts
        + n * (K + 1) * 4 // neighbour slots
        + nfwd.capacity()
        + parent.capacity() * 4
        + core.capacity()
        + best.capacity() * 16
        + size_first.capacity() * 8
        + ranked.capacity() * 12
        + labels.capacity() * 4
        + core_orig.capacity();
    let out = Clustering {
        labels,
        sizes: ranked.iter().map(|e| e.0.0 as usize).collect(),
        core: core_orig,
        work_bytes,
    };
    Ok(out)
}

/// The first sorted point and the key of every cell, from the keys of the sorted points
/// (branch-free: a new cell at every other point or so is not predictable).
#[inline]
fn cell_starts(keys: impl Iterator<Item = u64>, n: usize) -> (Vec<u32>, Vec<u64>) {
    let mut start = vec![0u32; n + 2];
    let mut cell_key = vec![0u64; n + 1];
    let mut m = 0usize;
    let mut last = u64::MAX; // never a key: keys are padded by one cell
    for (s, k) in keys.enumerate() {
        let new = (k != last) as usize;
        start[m] = s as u32;
        cell_key[m] = k;
        m += new;
        last = k;
    }
    start.truncate(m);
    cell_key.truncate(m);
    (start, cell_key)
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

/// A cell with a point of more than `K` forward neighbours: the end of its points, the end of
/// its own forward range, its four column windows (sorted indices).
type Spilled = (u32, u32, [(u32, u32); 4]);

/// Cell of every point, minimum cell, extent per axis.
type CellCoords = (Vec<[i32; 3]>, [i32; 3], [i64; 3]);

/// Cell coordinates of every point, the minimum cell and the extent per axis (the coordinates
/// minus the minimum are below `2^21`).
/// Fast path: quotients by multiplication, floored through the `1.5 * 2^52` addition, for
/// clouds whose quotients are all below `2^20` (no exact floor is needed here, only a
/// consistent one: the cell's margin covers the rounding). Otherwise the general
/// [`keys::cells`], which reports the errors (its cells come back relative, minimum 0).
fn cell_coords(points: &[Point], cell: f64) -> Result<CellCoords, CellsError> {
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
        let rel = (0..points.len())
            .map(|i| g.rel(i).map(|x| x as i32))
            .collect();
        return Ok((rel, [0; 3], g.extent));
    }
    Ok((abs, lo, [0, 1, 2].map(|k| (hi[k] - lo[k]) as i64 + 1)))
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
    fn far_points_take_the_general_cell_path_and_match_the_reference() {
        // Quotients p / eps beyond 2^20: the cells come from `keys::cells` (relative cells,
        // minimum 0) instead of the fast floor.
        let mut pts = Vec::new();
        for i in 0..60 {
            let d = (i % 20) as f32 * 0.0004;
            let k = (i / 20) as f32;
            pts.push([2000.0 + d, -3000.0 + 0.01 * k, 1500.0 - d]);
        }
        let params = DbscanParams {
            eps: 0.001,
            min_pts: 3,
        };
        assert!(2000.0 / params.eps > (1u64 << 20) as f64);
        let c = dbscan(&pts, &params).unwrap();
        let r = crate::reference::dbscan(&pts, &params);
        assert_eq!(c.labels(), r.labels());
        assert_eq!(c.core(), r.core());
        assert_eq!(c.sizes(), r.sizes());
        assert!(c.num_clusters() >= 1);
    }

    #[test]
    fn keys_wider_than_64_bits_are_an_error_not_a_wrong_answer() {
        // 2^21 cells of eps along every axis: each padded axis needs 22 bits, 66 in all (the
        // keys used to wrap silently and split these clusters).
        let mut pts = Vec::new();
        for base in [
            [0.0f32, 0.0, 0.0],
            [2097.142, 2097.142, 2097.142],
            [1048.57, 2097.1515, 2097.1515],
        ] {
            for i in 0..20 {
                pts.push([base[0] + i as f32 * 0.0005, base[1], base[2]]);
            }
        }
        let params = DbscanParams {
            eps: 0.001,
            min_pts: 3,
        };
        assert!(matches!(
            dbscan(&pts, &params),
            Err(DbscanError::ExtentTooLarge { axis: 0, .. })
        ));
        // Without the far corner (64 bits) it runs and matches the reference.
        let near = &pts[..40];
        let c = dbscan(near, &params).unwrap();
        assert_eq!(c.labels(), crate::reference::dbscan(near, &params).labels());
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
