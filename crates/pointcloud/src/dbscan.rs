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
//! a union-find. No neighbour list is ever stored (Open3D's DBSCAN stores all of them and runs out
//! of memory on dense clouds).

use serde::Deserialize;

use crate::keys::{self, CellsError, KeyMap};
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

    /// Builds a clustering from raw labels (any non-negative ids, `NOISE` for noise) and core
    /// flags, ranking clusters by size. Used by the references and the baseline.
    pub fn from_raw(raw: &[i64], core: Vec<bool>) -> Clustering {
        let mut ids: Vec<(i64, usize, usize)> = Vec::new(); // (raw id, size, first index)
        let mut map = std::collections::HashMap::new();
        for (i, &r) in raw.iter().enumerate() {
            if r < 0 {
                continue;
            }
            let e = map.entry(r).or_insert_with(|| {
                ids.push((r, 0, i));
                ids.len() - 1
            });
            ids[*e].1 += 1;
        }
        let mut order: Vec<usize> = (0..ids.len()).collect();
        order.sort_by_key(|&k| (std::cmp::Reverse(ids[k].1), ids[k].2));
        let mut rank = vec![0i32; ids.len()];
        for (r, &k) in order.iter().enumerate() {
            rank[k] = r as i32;
        }
        let labels = raw
            .iter()
            .map(|&r| if r < 0 { NOISE } else { rank[map[&r]] })
            .collect();
        let sizes = order.iter().map(|&k| ids[k].1).collect();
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

fn union(parent: &mut [u32], a: u32, b: u32) {
    let (ra, rb) = (find(parent, a), find(parent, b));
    if ra != rb {
        // Lower index becomes the root: keeps the structure independent of visiting order.
        let (lo, hi) = if ra < rb { (ra, rb) } else { (rb, ra) };
        parent[hi as usize] = lo;
    }
}

/// Forward neighbour offsets: the 13 of the 26 that are lexicographically positive.
const FORWARD: [[i64; 3]; 13] = {
    let mut out = [[0i64; 3]; 13];
    let mut n = 0;
    let mut dx = -1;
    while dx <= 1 {
        let mut dy = -1;
        while dy <= 1 {
            let mut dz = -1;
            while dz <= 1 {
                if dx > 0 || (dx == 0 && (dy > 0 || (dy == 0 && dz > 0))) {
                    out[n] = [dx, dy, dz];
                    n += 1;
                }
                dz += 1;
            }
            dy += 1;
        }
        dx += 1;
    }
    out
};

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

    // Points sorted by cell.
    let mut order: Vec<(u64, u32)> = grid
        .rel
        .iter()
        .enumerate()
        .map(|(i, c)| (keys::pack(*c), i as u32))
        .collect();
    order.sort_unstable();
    let sp: Vec<Point> = order.iter().map(|&(_, i)| points[i as usize]).collect();
    let mut start: Vec<u32> = Vec::new();
    let mut coords: Vec<[u32; 3]> = Vec::new();
    let mut map = KeyMap::with_capacity(n / 2 + 8);
    for (s, &(k, i)) in order.iter().enumerate() {
        if s == 0 || order[s - 1].0 != k {
            map.get_or_insert(k);
            start.push(s as u32);
            coords.push(grid.rel[i as usize]);
        }
    }
    let ncells = start.len();
    start.push(n as u32);
    let lookup = |c: [u32; 3], d: [i64; 3]| -> Option<usize> {
        let mut q = [0u32; 3];
        for k in 0..3 {
            let v = c[k] as i64 + d[k];
            if v < 0 || v >= grid.extent[k] {
                return None;
            }
            q[k] = v as u32;
        }
        map.get(keys::pack(q)).map(|id| id as usize)
    };
    // Forward neighbour cells as compressed rows.
    let mut fwd_start = Vec::with_capacity(ncells + 1);
    let mut fwd: Vec<u32> = Vec::new();
    for &c in &coords {
        fwd_start.push(fwd.len() as u32);
        for d in FORWARD {
            if let Some(id) = lookup(c, d) {
                fwd.push(id as u32);
            }
        }
    }
    fwd_start.push(fwd.len() as u32);
    let range = |c: usize| start[c] as usize..start[c + 1] as usize;

    // Pass 1: neighbourhood sizes, each pair once (counting stops mattering at min_pts).
    let min_pts = params.min_pts.min(u32::MAX as usize) as u32;
    let mut count = vec![1u32; n];
    for c in 0..ncells {
        let r = range(c);
        for i in r.clone() {
            for j in i + 1..r.end {
                if (count[i] < min_pts || count[j] < min_pts) && dist2(&sp[i], &sp[j]) <= eps2 {
                    count[i] += 1;
                    count[j] += 1;
                }
            }
        }
        for &nc in &fwd[fwd_start[c] as usize..fwd_start[c + 1] as usize] {
            let r2 = range(nc as usize);
            for i in r.clone() {
                for j in r2.clone() {
                    if (count[i] < min_pts || count[j] < min_pts) && dist2(&sp[i], &sp[j]) <= eps2 {
                        count[i] += 1;
                        count[j] += 1;
                    }
                }
            }
        }
    }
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
            for j in i + 1..r.end {
                if core[j] && dist2(&sp[i], &sp[j]) <= eps2 {
                    union(&mut parent, i as u32, j as u32);
                }
            }
            for &nc in &fwd[fwd_start[c] as usize..fwd_start[c + 1] as usize] {
                for j in range(nc as usize) {
                    if core[j] && dist2(&sp[i], &sp[j]) <= eps2 {
                        union(&mut parent, i as u32, j as u32);
                    }
                }
            }
        }
    }

    // Pass 3: border points join their nearest core neighbour; raw label = root (sorted index).
    let mut raw = vec![-1i64; n];
    for (c, &cc) in coords.iter().enumerate() {
        for i in range(c) {
            if core[i] {
                raw[order[i].1 as usize] = find(&mut parent, i as u32) as i64;
                continue;
            }
            let mut best: Option<(f64, u32, usize)> = None; // (d2, original index, sorted index)
            for dx in -1..=1 {
                for dy in -1..=1 {
                    for dz in -1..=1 {
                        let Some(nc) = lookup(cc, [dx, dy, dz]) else {
                            continue;
                        };
                        for j in range(nc) {
                            if !core[j] {
                                continue;
                            }
                            let d = dist2(&sp[i], &sp[j]);
                            if d <= eps2 {
                                let cand = (d, order[j].1, j);
                                if best.is_none_or(|b| (cand.0, cand.1) < (b.0, b.1)) {
                                    best = Some(cand);
                                }
                            }
                        }
                    }
                }
            }
            if let Some((_, _, j)) = best {
                raw[order[i].1 as usize] = find(&mut parent, j as u32) as i64;
            }
        }
    }
    let mut core_orig = vec![false; n];
    for (s, &(_, i)) in order.iter().enumerate() {
        core_orig[i as usize] = core[s];
    }
    let work_bytes = order.capacity() * 16
        + sp.capacity() * 12
        + start.capacity() * 4
        + coords.capacity() * 12
        + map.heap_bytes()
        + fwd_start.capacity() * 4
        + fwd.capacity() * 4
        + n * 4 // counts (freed before the parent array exists, counted anyway)
        + parent.capacity() * 4
        + core.capacity()
        + raw.capacity() * 8
        + grid.rel.capacity() * 12
        + n * 24; // the absolute cells inside keys::cells
    let mut out = Clustering::from_raw(&raw, core_orig);
    out.work_bytes = work_bytes;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn forward_offsets_are_half_of_the_neighbours() {
        for d in FORWARD {
            assert!(!FORWARD.contains(&[-d[0], -d[1], -d[2]]));
        }
        assert_eq!(FORWARD.len(), 13);
    }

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
