//! Nearest-neighbour search (the paper's Algorithm 2, step 3): an index over one segment, the
//! nearest neighbour of every point of the other, and the closest pair over *all* of them (the
//! paper stops at the first point under the threshold; a detector must report the minimum).
//!
//! The index is a dense uniform grid (compressed rows, cells ordered x, y, z so that a run of
//! cells along z is one slice) searched shell by shell around the query: after the shell of
//! Chebyshev radius `k - 1`, every unseen point is at least `(k - 1) h` away, so the search stops
//! as soon as the best distance is within that bound or the query radius. For the closest pair the
//! radius shrinks to the best distance so far, so most queries look at a handful of cells.
//! (kiddo's `ImmutableKdTree`, used by [`crate::naive`], was about ten times slower here per query
//! on voxel-grid output; its mutable `KdTree` panics when many points share a coordinate.)

use crate::{Point, dist2};

/// A uniform-grid index over a fixed set of points. Non-finite points are ignored.
#[derive(Debug, Clone)]
pub struct NearestIndex {
    h: f64,
    origin: [f64; 3],
    dims: [i64; 3],
    offsets: Vec<u32>,
    points: Vec<Point>,
    ids: Vec<u32>,
    len: usize,
}

/// Default cell size of the index (metres): a few voxel-grid points per cell on a surface.
pub const DEFAULT_CELL: f64 = 0.25;

impl NearestIndex {
    /// Builds the index with the default cell size (`O(n)`, counting sort).
    pub fn new(points: &[Point]) -> Self {
        Self::with_cell(points, DEFAULT_CELL)
    }

    /// Builds the index with cells of about `cell` metres (enlarged when the bounding box would
    /// need more than `8 n + 4096` cells, so memory stays `O(n)`).
    pub fn with_cell(points: &[Point], cell: f64) -> Self {
        let finite: Vec<u32> = (0..points.len() as u32)
            .filter(|&i| points[i as usize].iter().all(|c| c.is_finite()))
            .collect();
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for &i in &finite {
            let p = points[i as usize];
            for k in 0..3 {
                lo[k] = lo[k].min(p[k] as f64);
                hi[k] = hi[k].max(p[k] as f64);
            }
        }
        if finite.is_empty() {
            return NearestIndex {
                h: 1.0,
                origin: [0.0; 3],
                dims: [0; 3],
                offsets: vec![0],
                points: Vec::new(),
                ids: Vec::new(),
                len: 0,
            };
        }
        let budget = (8 * finite.len() + 4096) as f64;
        let mut h = if cell.is_finite() && cell > 0.0 {
            cell
        } else {
            DEFAULT_CELL
        };
        let ncells = |h: f64| -> f64 {
            (0..3)
                .map(|k| ((hi[k] - lo[k]) / h).floor() + 1.0)
                .product()
        };
        while ncells(h) > budget {
            h *= (ncells(h) / budget).cbrt().max(1.01);
        }
        let dims = [0, 1, 2].map(|k| ((hi[k] - lo[k]) / h).floor() as i64 + 1);
        let cell_of = |p: &Point| -> usize {
            let c = each3(|k| (((p[k] as f64 - lo[k]) / h) as i64).clamp(0, dims[k] - 1));
            ((c[0] * dims[1] + c[1]) * dims[2] + c[2]) as usize
        };
        let n_cells = (dims[0] * dims[1] * dims[2]) as usize;
        // Counting sort (stable). `offsets[c + 2]` counts cell c, the exclusive prefix then
        // makes `offsets[c + 1]` the start of cell c, which the scatter advances to its end,
        // i.e. the start of cell c + 1: the row offsets, without a second array.
        let mut offsets = vec![0u32; n_cells + 2];
        let cells: Vec<u32> = finite
            .iter()
            .map(|&i| cell_of(&points[i as usize]) as u32)
            .collect();
        for &c in &cells {
            offsets[c as usize + 2] += 1;
        }
        for c in 2..n_cells + 2 {
            offsets[c] += offsets[c - 1];
        }
        let mut sorted = vec![[0f32; 3]; finite.len()];
        let mut ids = vec![0u32; finite.len()];
        for (&i, &c) in finite.iter().zip(&cells) {
            let f = &mut offsets[c as usize + 1];
            let at = *f as usize;
            sorted[at] = points[i as usize];
            ids[at] = i;
            *f += 1;
        }
        offsets.pop();
        NearestIndex {
            h,
            origin: lo,
            dims,
            offsets,
            points: sorted,
            ids,
            len: points.len(),
        }
    }

    /// Number of points given to [`NearestIndex::new`] (finite or not).
    pub fn len(&self) -> usize {
        self.len
    }

    /// True when the index holds no (finite) points.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The nearest indexed point to `q`, or `None` when the index is empty or `q` is not finite.
    #[inline]
    pub fn nearest(&self, q: &Point) -> Option<Neighbour> {
        self.nearest_within(q, f64::INFINITY)
    }

    /// The nearest indexed point within distance `r` (inclusive) of `q`, if any.
    pub fn nearest_within(&self, q: &Point, r: f64) -> Option<Neighbour> {
        if self.points.is_empty() || !q.iter().all(|c| c.is_finite()) || r.is_nan() || r < 0.0 {
            return None;
        }
        let h = self.h;
        let qc = each3(|k| floor_clamped((q[k] as f64 - self.origin[k]) / h, -1e15, 1e15));
        let outside = (0..3)
            .map(|k| (-qc[k]).max(qc[k] - (self.dims[k] - 1)).max(0))
            .max()
            .unwrap_or(0);
        let span = *self.dims.iter().max().unwrap_or(&0);
        let mut best_d2 = if r.is_finite() { r * r } else { f64::INFINITY };
        let mut best: Option<u32> = None;
        let mut k = outside;
        loop {
            if k > outside + span {
                break;
            }
            let reach = (k - 1).max(0) as f64 * h;
            if k > 0 && (reach * reach >= best_d2 || (r.is_finite() && reach > r)) {
                break;
            }
            let x0 = (qc[0] - k).max(0);
            let x1 = (qc[0] + k).min(self.dims[0] - 1);
            let y0 = (qc[1] - k).max(0);
            let y1 = (qc[1] + k).min(self.dims[1] - 1);
            let mut x = x0;
            while x <= x1 {
                let mut y = y0;
                while y <= y1 {
                    let rim = (x - qc[0]).abs() == k || (y - qc[1]).abs() == k;
                    let column = (x * self.dims[1] + y) * self.dims[2];
                    let mut scan = |z0: i64, z1: i64| {
                        let z0 = z0.max(0);
                        let z1 = z1.min(self.dims[2] - 1);
                        if z0 > z1 {
                            return;
                        }
                        let a = self.offsets[(column + z0) as usize] as usize;
                        let b = self.offsets[(column + z1 + 1) as usize] as usize;
                        for (j, p) in self.points[a..b].iter().enumerate() {
                            let d2 = dist2(q, p);
                            if d2 <= best_d2 && (d2 < best_d2 || best.is_none()) {
                                best_d2 = d2;
                                best = Some((a + j) as u32);
                            }
                        }
                    };
                    if rim {
                        scan(qc[2] - k, qc[2] + k);
                    } else {
                        scan(qc[2] - k, qc[2] - k);
                        scan(qc[2] + k, qc[2] + k);
                    }
                    y += 1;
                }
                x += 1;
            }
            k += 1;
        }
        best.map(|s| Neighbour {
            index: self.ids[s as usize] as usize,
            distance: best_d2.sqrt(),
            point: self.points[s as usize],
        })
    }

    /// The cell range (inclusive, per axis) that the cube of half-side `r` around `q` touches,
    /// a hair wider than `r` so that rounding never hides a point at distance `r`; empty on an
    /// axis (`lo > hi`) when the cube misses the grid there.
    fn cells_within(&self, q: &Point, r: f64) -> ([i64; 3], [i64; 3]) {
        let h = self.h;
        let rr = r * (1.0 + 1e-9) + 1e-12;
        let lo = each3(|k| {
            floor_clamped(
                (q[k] as f64 - rr - self.origin[k]) / h,
                0.0,
                (self.dims[k] - 1) as f64,
            )
        });
        let hi = each3(|k| {
            floor_clamped(
                (q[k] as f64 + rr - self.origin[k]) / h,
                -1.0,
                (self.dims[k] - 1) as f64,
            )
        });
        (lo, hi)
    }

    /// Calls `f(index, squared distance)` for every indexed point within distance `r`
    /// (inclusive) of `q`, in no particular order. Nothing for a non-finite `q` or a negative or
    /// NaN `r`.
    pub fn for_each_within(&self, q: &Point, r: f64, mut f: impl FnMut(usize, f64)) {
        if self.points.is_empty() || !q.iter().all(|c| c.is_finite()) || r.is_nan() || r < 0.0 {
            return;
        }
        let r2 = r * r;
        let (lo, hi) = self.cells_within(q, r);
        for x in lo[0]..=hi[0] {
            for y in lo[1]..=hi[1] {
                if lo[2] > hi[2] {
                    continue;
                }
                let column = (x * self.dims[1] + y) * self.dims[2];
                let a = self.offsets[(column + lo[2]) as usize] as usize;
                let b = self.offsets[(column + hi[2] + 1) as usize] as usize;
                if b - a < 16 {
                    for (s, p) in self.points[a..b].iter().enumerate() {
                        let d2 = dist2(q, p);
                        if d2 <= r2 {
                            f(self.ids[a + s] as usize, d2);
                        }
                    }
                    continue;
                }
                // A long column: the points within r of up to 64 at a time as a bit mask
                // (branch-free: a fraction of its points is within r, and a branch per point
                // mispredicts), then only those, in order.
                let mut d2s = [0.0f64; 64];
                for (c, chunk) in self.points[a..b].chunks(64).enumerate() {
                    let mut mask = 0u64;
                    for (t, (p, d)) in chunk.iter().zip(d2s.iter_mut()).enumerate() {
                        *d = dist2(q, p);
                        mask |= ((*d <= r2) as u64) << t;
                    }
                    let base = a + 64 * c;
                    while mask != 0 {
                        let t = mask.trailing_zeros() as usize;
                        mask &= mask - 1;
                        f(self.ids[base + t] as usize, d2s[t]);
                    }
                }
            }
        }
    }

    /// Heap bytes.
    pub fn heap_bytes(&self) -> usize {
        self.offsets.capacity() * 4 + self.points.capacity() * 12 + self.ids.capacity() * 4
    }
}

/// `[f(0), f(1), f(2)]`, inlined (`[0, 1, 2].map(f)` was a call per use, once per point in the
/// index build).
#[inline(always)]
pub(crate) fn each3<T>(f: impl Fn(usize) -> T) -> [T; 3] {
    [f(0), f(1), f(2)]
}

/// `floor(v)` clamped to `[lo, hi]` (integers, `|lo|, |hi| <= 2^52`), without the libm call
/// `f64::floor` is on baseline x86-64: the same value as `v.floor().clamp(lo, hi) as i64` for
/// every `v` that is not NaN.
#[inline(always)]
fn floor_clamped(v: f64, lo: f64, hi: f64) -> i64 {
    let c = v.clamp(lo, hi);
    let t = c as i64;
    t - ((t as f64) > c) as i64
}

/// A query's nearest neighbour.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Neighbour {
    /// Index of the point in the input of the index.
    pub index: usize,
    /// Distance from the query (metres).
    pub distance: f64,
    /// The point.
    pub point: Point,
}

/// The closest pair between two point sets.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClosestPair {
    /// Euclidean distance (metres).
    pub distance: f64,
    /// Index into the query set.
    pub query_index: usize,
    /// Index into the indexed set.
    pub target_index: usize,
    /// The query point.
    pub query: Point,
    /// The target point.
    pub target: Point,
}

/// The closest pair between `queries` and the points of `index`, over all queries (ties: the
/// lowest query index). `None` when either set is empty.
///
/// The queries are first searched within one cell of the index (a query's search is then a
/// handful of cells instead of shells out to the nearest target of the first queries); a nearest
/// neighbour within a radius is the same point as without it whenever it lies within that
/// radius. When no pair lies that close, the sets are apart and the search turns round (see
/// `closest_pair_far`: the queries indexed, every target against them). Either way the result
/// is that of one unbounded pass of the queries in order.
pub fn closest_pair_indexed(queries: &[Point], index: &NearestIndex) -> Option<ClosestPair> {
    if queries.is_empty() || index.is_empty() {
        return None;
    }
    if let Some(p) = closest_pair_within(queries, index, index.h) {
        return Some(p);
    }
    closest_pair_far(queries, index).or_else(|| closest_pair_within(queries, index, f64::INFINITY))
}

/// [`closest_pair_indexed`] when no pair lies within one cell: the sets are apart (the bucket
/// raised over the truck, far from the walls), where a search from every query would sweep
/// shells of empty cells out to the far target. Instead the queries are indexed and every target
/// looks for the queries within the best distance so far: most targets are farther than that from
/// all the queries' cells and cost one box test. The minimum is taken over `(distance, query
/// index)`, so the query is the one the unbounded pass keeps (the lowest index among the closest),
/// and that query's nearest target is then asked of `index` (its tie rule). `None` only if the
/// winner's nearest target does not reproduce the distance (never expected; the caller then runs
/// the unbounded pass).
fn closest_pair_far(queries: &[Point], index: &NearestIndex) -> Option<ClosestPair> {
    // An upper bound from the first finite query (a single unbounded search).
    let first = queries.iter().find(|q| q.iter().all(|c| c.is_finite()))?;
    let mut best = (index.nearest(first)?.distance, usize::MAX);
    let qindex = NearestIndex::new(queries);
    // The queries' bounding box: a target farther than the best distance from it is farther
    // from every query. Whole columns of target cells are skipped by it (with a cell of slack
    // for the rounding of the cell assignment), then single targets (exactly: the box distance
    // is at most the distance to any query, in floating point too, both being sums of squared
    // exact differences rounded alike).
    let (mut qlo, mut qhi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    for q in &qindex.points {
        for k in 0..3 {
            qlo[k] = qlo[k].min(q[k] as f64);
            qhi[k] = qhi[k].max(q[k] as f64);
        }
    }
    let gap = |v: f64, lo: f64, hi: f64| (lo - v).max(v - hi).max(0.0);
    let h = index.h;
    let o = index.origin;
    for x in 0..index.dims[0] {
        // Inclusive of the best distance (a hair wider for the rounding of `r * r`): a query
        // with a lower index at the same distance must be seen.
        let r = best.0 * (1.0 + 1e-9);
        let cx = o[0] + (x as f64 + 0.5) * h;
        let gx = (gap(cx, qlo[0], qhi[0]) - h).max(0.0);
        if gx > r {
            continue;
        }
        for y in 0..index.dims[1] {
            let r = best.0 * (1.0 + 1e-9);
            let cy = o[1] + (y as f64 + 0.5) * h;
            let gy = (gap(cy, qlo[1], qhi[1]) - h).max(0.0);
            if gx * gx + gy * gy > r * r {
                continue;
            }
            let z0 = floor_clamped(
                (qlo[2] - r - o[2]) / h - 1.0,
                0.0,
                (index.dims[2] - 1) as f64,
            );
            let z1 = floor_clamped(
                (qhi[2] + r - o[2]) / h + 1.0,
                -1.0,
                (index.dims[2] - 1) as f64,
            );
            if z0 > z1 {
                continue;
            }
            let column = (x * index.dims[1] + y) * index.dims[2];
            let a = index.offsets[(column + z0) as usize] as usize;
            let b = index.offsets[(column + z1 + 1) as usize] as usize;
            for t in &index.points[a..b] {
                let r = best.0 * (1.0 + 1e-9);
                let g = [0, 1, 2].map(|k| gap(t[k] as f64, qlo[k], qhi[k]));
                if g[0] * g[0] + g[1] * g[1] + g[2] * g[2] > r * r {
                    continue;
                }
                qindex.for_each_within(t, r, |qi, d2| {
                    let d = d2.sqrt();
                    if d < best.0 || (d == best.0 && qi < best.1) {
                        best = (d, qi);
                    }
                });
            }
        }
    }
    let qi = best.1;
    let q = queries.get(qi)?;
    let n = index.nearest_within(q, best.0 * (1.0 + 1e-9))?;
    (n.distance == best.0).then_some(ClosestPair {
        distance: n.distance,
        query_index: qi,
        target_index: n.index,
        query: *q,
        target: n.point,
    })
}

/// [`closest_pair_indexed`] among the pairs within distance `r0` (inclusive).
fn closest_pair_within(queries: &[Point], index: &NearestIndex, r0: f64) -> Option<ClosestPair> {
    let mut best: Option<ClosestPair> = None;
    for (qi, q) in queries.iter().enumerate() {
        // Only a strictly closer target matters: search within the best distance so far.
        let r = best.map_or(r0, |b| b.distance);
        if let Some(n) = index.nearest_within(q, r)
            && best.is_none_or(|b| n.distance < b.distance)
        {
            best = Some(ClosestPair {
                distance: n.distance,
                query_index: qi,
                target_index: n.index,
                query: *q,
                target: n.point,
            });
        }
    }
    best
}

/// The closest pair between `queries` (the bucket) and `targets` (the tunnel): an index over the
/// targets, the nearest target of every query (pruned by the best distance so far).
///
/// # Example
/// ```
/// use lhd_pointcloud::closest_pair;
/// let p = closest_pair(&[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]], &[[1.0, 0.5, 0.0], [5.0, 0.0, 0.0]]).unwrap();
/// assert_eq!((p.query_index, p.target_index), (1, 0));
/// assert!((p.distance - 0.5).abs() < 1e-12);
/// ```
pub fn closest_pair(queries: &[Point], targets: &[Point]) -> Option<ClosestPair> {
    if queries.is_empty() || targets.is_empty() {
        return None;
    }
    closest_pair_indexed(queries, &NearestIndex::new(targets))
}

/// Distance from every query to its nearest target (`+inf` when there are no targets).
pub fn nearest_distances(queries: &[Point], index: &NearestIndex) -> Vec<f64> {
    queries
        .iter()
        .map(|q| index.nearest(q).map_or(f64::INFINITY, |n| n.distance))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn many_equal_coordinates_do_not_panic() {
        // Voxel-grid-like output: thousands of points on one plane x = 0.05.
        let pts: Vec<Point> = (0..5000)
            .map(|i| [0.05, (i % 70) as f32 * 0.1, (i / 70) as f32 * 0.1])
            .collect();
        let idx = NearestIndex::new(&pts);
        let n = idx.nearest(&[0.0, 0.31, 0.42]).unwrap();
        assert_eq!(pts[n.index], [0.05, 0.3, 0.4]);
        assert_eq!(n.point, pts[n.index]);
        assert!((n.distance - dist2(&[0.0, 0.31, 0.42], &pts[n.index]).sqrt()).abs() < 1e-15);
        // Far outside the grid, and within a radius.
        let far = idx.nearest(&[-100.0, 3.0, 2.0]).unwrap();
        assert_eq!(pts[far.index], [0.05, 3.0, 2.0]);
        assert!(idx.nearest_within(&[-100.0, 3.0, 2.0], 99.0).is_none());
        assert!(idx.nearest_within(&[-1.0, 3.0, 2.0], 1.06).is_some());
    }

    #[test]
    fn floor_clamped_is_floor_then_clamp() {
        for v in [
            -1e300,
            -1e16,
            -2.5,
            -2.0,
            -1e-300,
            -0.0,
            0.0,
            0.3,
            1.0,
            2.9999999,
            1e15,
            5e15,
            1e300,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ] {
            for (lo, hi) in [(-1e15, 1e15), (0.0, 7.0), (-1.0, 7.0), (0.0, 0.0)] {
                assert_eq!(
                    floor_clamped(v, lo, hi),
                    v.floor().clamp(lo, hi) as i64,
                    "{v} in [{lo}, {hi}]"
                );
            }
        }
    }

    /// `for_each_within` reports the points in the order of the plain scan of its cells (the
    /// bit-mask path for long columns included).
    #[test]
    fn for_each_within_keeps_the_scan_order() {
        let mut s = 99u64;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64) as f32
        };
        // Dense columns (hundreds of points per cell column) and sparse ones.
        let mut pts: Vec<Point> = (0..3000)
            .map(|_| [rnd() * 2.0, rnd() * 0.3, rnd() * 3.0])
            .collect();
        pts.extend((0..300).map(|_| [rnd() * 8.0 - 3.0, rnd() * 8.0 - 3.0, rnd() * 8.0]));
        for cell in [0.25, 0.7, 2.0] {
            let idx = NearestIndex::with_cell(&pts, cell);
            for k in 0..200 {
                let q = [rnd() * 6.0 - 2.0, rnd() * 4.0 - 2.0, rnd() * 6.0];
                let r: f64 = [0.05, 0.3, 1.0, 2.5][k % 4];
                let mut got = Vec::new();
                idx.for_each_within(&q, r, |i, d2| got.push((i, d2)));
                // The plain scan of the same cells.
                let mut want = Vec::new();
                let rr = r * (1.0 + 1e-9) + 1e-12;
                let c = |v: f64, k: usize, lo: f64| {
                    floor_clamped((v - idx.origin[k]) / idx.h, lo, (idx.dims[k] - 1) as f64)
                };
                let lo = [0, 1, 2].map(|k| c(q[k] as f64 - rr, k, 0.0));
                let hi = [0, 1, 2].map(|k| c(q[k] as f64 + rr, k, -1.0));
                for x in lo[0]..=hi[0] {
                    for y in lo[1]..=hi[1] {
                        if lo[2] > hi[2] {
                            continue;
                        }
                        let column = (x * idx.dims[1] + y) * idx.dims[2];
                        let a = idx.offsets[(column + lo[2]) as usize] as usize;
                        let b = idx.offsets[(column + hi[2] + 1) as usize] as usize;
                        for j in a..b {
                            let d2 = dist2(&q, &idx.points[j]);
                            if d2 <= r * r {
                                want.push((idx.ids[j] as usize, d2));
                            }
                        }
                    }
                }
                assert_eq!(got, want);
            }
        }
    }

    #[test]
    fn empty_sets_give_none() {
        assert!(closest_pair(&[], &[[0.0; 3]]).is_none());
        assert!(closest_pair(&[[0.0; 3]], &[]).is_none());
        assert!(NearestIndex::new(&[]).nearest(&[0.0; 3]).is_none());
    }
}
