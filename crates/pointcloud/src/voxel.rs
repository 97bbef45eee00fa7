//! Voxel-grid downsampling (the paper's Algorithm 1, step 2): one centroid per non-empty voxel.
//!
//! Voxel index `floor(p / leaf)` per axis, computed in `f64` and held as `i64` (PCL's `int32`
//! index overflows for small leaves or far points; here that case is an error, never a silent
//! pass-through). Output voxels are sorted by their index (x-major, then y, then z), so the output
//! is a deterministic function of the input set and order. The grid also holds every voxel's
//! input points ([`VoxelGrid::members`]), built with it.

use crate::Point;
use crate::keys::{self, CellsError, KeyMap};

mod fast;

/// Why a cloud could not be downsampled.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum VoxelError {
    /// The leaf size is NaN, infinite or not positive.
    #[error("voxel leaf size must be a finite length > 0 m, got {0}")]
    BadLeaf(f64),
    /// A point's voxel index is not finite or does not fit a 64-bit integer (NaN input, or a far
    /// point with a tiny leaf).
    #[error("point {index} {point:?} has no representable voxel index for leaf {leaf} m")]
    NotRepresentable {
        /// Index of the point in the input.
        index: usize,
        /// The point.
        point: Point,
        /// The leaf size.
        leaf: f64,
    },
    /// The cloud spans more voxels along one axis than the grid holds (2^21).
    #[error("cloud spans {cells} voxels along axis {axis} at leaf {leaf} m (at most 2^21)")]
    ExtentTooLarge {
        /// 0 = x, 1 = y, 2 = z.
        axis: usize,
        /// Voxels spanned.
        cells: i128,
        /// The leaf size.
        leaf: f64,
    },
}

/// The downsampled cloud.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct VoxelGrid {
    /// Leaf size used (metres).
    pub leaf: f64,
    /// Centroid of each non-empty voxel, sorted by voxel index.
    pub centroids: Vec<Point>,
    /// Absolute voxel index (`floor(p / leaf)`) of each centroid.
    pub indices: Vec<[i64; 3]>,
    /// Number of input points in each voxel.
    pub counts: Vec<u32>,
    /// For every input point, the voxel (index into `centroids`) it fell into.
    pub voxel_of_point: Vec<u32>,
    /// The input points of every voxel (the inverse of `voxel_of_point`), built with the grid.
    members: VoxelMembers,
}

impl VoxelGrid {
    /// Number of voxels.
    pub fn len(&self) -> usize {
        self.centroids.len()
    }

    /// True when there are no voxels.
    pub fn is_empty(&self) -> bool {
        self.centroids.is_empty()
    }

    /// The input points of every voxel, as compressed rows: the points of voxel `v` are
    /// `points[offsets[v]..offsets[v + 1]]` (indices into the input, ascending). Built with the
    /// grid (the fast path's counting sort of the points by voxel), so this costs nothing.
    pub fn members(&self) -> &VoxelMembers {
        &self.members
    }

    /// Heap bytes held by this result.
    pub fn heap_bytes(&self) -> usize {
        self.centroids.capacity() * 12
            + self.indices.capacity() * 24
            + self.counts.capacity() * 4
            + self.voxel_of_point.capacity() * 4
            + self.members.offsets.capacity() * 4
            + self.members.points.capacity() * 4
    }
}

/// The input points of each voxel (see [`VoxelGrid::members`]).
#[derive(Debug, Clone, PartialEq)]
pub struct VoxelMembers {
    /// Row offsets, one more than there are voxels.
    pub offsets: Vec<u32>,
    /// Input point indices, grouped by voxel.
    pub points: Vec<u32>,
}

impl Default for VoxelMembers {
    /// The members of an empty grid.
    fn default() -> Self {
        VoxelMembers {
            offsets: vec![0],
            points: Vec::new(),
        }
    }
}

impl VoxelMembers {
    /// The members of the voxels `voxel_of_point` assigns, `counts` points each: a counting
    /// sort of the point indices by voxel.
    fn from_voxels(counts: &[u32], voxel_of_point: &[u32]) -> Self {
        let mut offsets = vec![0u32; counts.len() + 1];
        for (v, c) in counts.iter().enumerate() {
            offsets[v + 1] = offsets[v] + c;
        }
        let mut fill = offsets.clone();
        let mut points = vec![0u32; voxel_of_point.len()];
        for (i, &v) in voxel_of_point.iter().enumerate() {
            points[fill[v as usize] as usize] = i as u32;
            fill[v as usize] += 1;
        }
        VoxelMembers { offsets, points }
    }

    /// The input indices of voxel `v`.
    pub fn of(&self, v: usize) -> &[u32] {
        &self.points[self.offsets[v] as usize..self.offsets[v + 1] as usize]
    }
}

/// Downsamples `points` to the centroid of each non-empty voxel of size `leaf`.
///
/// Centroids are means computed in `f64` in input order, then rounded to `f32`.
///
/// # Example
/// ```
/// use lhd_pointcloud::voxel_grid;
/// let g = voxel_grid(&[[0.01, 0.0, 0.0], [0.03, 0.0, 0.0], [0.25, 0.0, 0.0]], 0.1).unwrap();
/// assert_eq!(g.centroids, vec![[0.02, 0.0, 0.0], [0.25, 0.0, 0.0]]);
/// assert_eq!(g.counts, vec![2, 1]);
/// assert_eq!(g.voxel_of_point, vec![0, 0, 1]);
/// ```
pub fn voxel_grid(points: &[Point], leaf: f64) -> Result<VoxelGrid, VoxelError> {
    if !leaf.is_finite() || leaf <= 0.0 {
        return Err(VoxelError::BadLeaf(leaf));
    }
    match fast::voxel_grid(points, leaf) {
        Some(r) => r,
        None => voxel_grid_general(points, leaf),
    }
}

/// The general path: any finite input, with the overflow errors. [`fast::voxel_grid`] gives the
/// same result on the clouds it accepts.
fn voxel_grid_general(points: &[Point], leaf: f64) -> Result<VoxelGrid, VoxelError> {
    let cells = keys::cells(points, leaf).map_err(|e| match e {
        CellsError::NotRepresentable { index } => VoxelError::NotRepresentable {
            index,
            point: points[index],
            leaf,
        },
        CellsError::ExtentTooLarge { axis, cells } => {
            VoxelError::ExtentTooLarge { axis, cells, leaf }
        }
    })?;

    // Accumulate per voxel in first-seen order, in one sequential pass over the points (a hash
    // map from dense keys; consecutive LiDAR returns mostly share a voxel, so the last key is
    // cached). Then sort the voxels (not the points) by key and renumber. Sorting the points
    // instead (radix) was slower: the gather in sorted order misses the cache.
    let mut map = KeyMap::with_capacity(points.len() / 8 + 16);
    let mut sums: Vec<[f64; 3]> = Vec::new();
    let mut counts: Vec<u32> = Vec::new();
    let mut first: Vec<u32> = Vec::new();
    let mut voxel_of_point = Vec::with_capacity(points.len());
    let mut last: Option<(u64, u32)> = None;
    for (i, p) in points.iter().enumerate() {
        let key = cells.dense_key(cells.rel(i));
        let id = match last {
            Some((k, id)) if k == key => id,
            _ => {
                let (id, new) = map.get_or_insert(key);
                if new {
                    sums.push([0.0; 3]);
                    counts.push(0);
                    first.push(i as u32);
                }
                last = Some((key, id));
                id
            }
        };
        let s = &mut sums[id as usize];
        s[0] += p[0] as f64;
        s[1] += p[1] as f64;
        s[2] += p[2] as f64;
        counts[id as usize] += 1;
        voxel_of_point.push(id);
    }
    let mut order: Vec<(u64, u32)> = first
        .iter()
        .enumerate()
        .map(|(id, &i)| (cells.dense_key(cells.rel(i as usize)), id as u32))
        .collect();
    order.sort_unstable();
    let mut rank = vec![0u32; order.len()];
    for (r, &(_, id)) in order.iter().enumerate() {
        rank[id as usize] = r as u32;
    }
    let mut grid = VoxelGrid {
        leaf,
        centroids: Vec::with_capacity(order.len()),
        indices: Vec::with_capacity(order.len()),
        counts: Vec::with_capacity(order.len()),
        voxel_of_point,
        members: VoxelMembers::default(),
    };
    for &(_, id) in &order {
        let (s, n) = (sums[id as usize], counts[id as usize]);
        let nf = n as f64;
        grid.centroids
            .push([(s[0] / nf) as f32, (s[1] / nf) as f32, (s[2] / nf) as f32]);
        grid.counts.push(n);
        grid.indices.push(cells.abs[first[id as usize] as usize]);
    }
    for v in &mut grid.voxel_of_point {
        *v = rank[*v as usize];
    }
    grid.members = VoxelMembers::from_voxels(&grid.counts, &grid.voxel_of_point);
    Ok(grid)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn negative_coordinates_floor_not_truncate() {
        let g = voxel_grid(&[[-0.05, 0.0, 0.0], [0.05, 0.0, 0.0]], 0.1).unwrap();
        assert_eq!(g.len(), 2);
        assert_eq!(g.indices, vec![[-1, 0, 0], [0, 0, 0]]);
    }

    #[test]
    fn errors_instead_of_overflow() {
        assert_eq!(voxel_grid(&[], 0.0).unwrap_err(), VoxelError::BadLeaf(0.0));
        assert!(voxel_grid(&[], f64::NAN).is_err());
        // PCL's int32 index overflows here (30 m / 1e-8 m = 3e9); we report the extent instead.
        let far = [[0.0, 0.0, 0.0], [30.0, 0.0, 0.0]];
        assert!(matches!(
            voxel_grid(&far, 1e-8).unwrap_err(),
            VoxelError::ExtentTooLarge { axis: 0, .. }
        ));
        assert!(matches!(
            voxel_grid(&[[f32::MAX, 0.0, 0.0]], 1e-30).unwrap_err(),
            VoxelError::NotRepresentable { index: 0, .. }
        ));
        assert!(matches!(
            voxel_grid(&[[f32::NAN, 0.0, 0.0]], 0.1).unwrap_err(),
            VoxelError::NotRepresentable { index: 0, .. }
        ));
        // A single far point with a small leaf is fine: only the extent is limited.
        let g = voxel_grid(&[[1000.0, -1000.0, 5.0]], 1e-4).unwrap();
        assert_eq!(g.centroids, vec![[1000.0, -1000.0, 5.0]]);
    }

    /// The members are each voxel's points in input order, for even and odd lengths, runs and
    /// returns to earlier voxels.
    #[test]
    fn members_are_each_voxels_points_in_input_order() {
        let mut s = 5u64;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64) as f32
        };
        for n in [0usize, 1, 2, 3, 4, 5, 17, 1000, 1001] {
            // Runs of points in one voxel, and returns to earlier voxels, as scans have.
            let mut pts = Vec::new();
            while pts.len() < n {
                let p = [rnd(), rnd(), rnd() * 0.3];
                for _ in 0..(1 + (rnd() * 4.0) as usize).min(n - pts.len()) {
                    pts.push([p[0] + rnd() * 0.01, p[1], p[2]]);
                }
            }
            let g = voxel_grid(&pts, 0.1).unwrap_or_default();
            let m = g.members();
            let mut want: Vec<Vec<u32>> = vec![Vec::new(); g.len()];
            for (i, &v) in g.voxel_of_point.iter().enumerate() {
                want[v as usize].push(i as u32);
            }
            assert_eq!(m.offsets.len(), g.len() + 1);
            for (v, w) in want.iter().enumerate() {
                assert_eq!(m.of(v), &w[..], "n {n} voxel {v}");
            }
        }
    }

    /// The fast path gives exactly the general path's grid (centroids bit for bit, indices,
    /// counts, `voxel_of_point`, members) on scan-like clouds with runs and returns to earlier
    /// voxels, uniform clouds, clouds with many more voxels than the voxel cache has entries
    /// (evictions), negative coordinates, and a simulated LiDAR frame at several leaves. The
    /// fast path takes the frames and small clouds, not the sparse ones (more blocks than its
    /// bound), which the general path then takes.
    #[test]
    fn fast_path_equals_general_path_bit_for_bit() {
        let mut s = 11u64;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64) as f32
        };
        // (cloud, leaf, whether the fast path must take it)
        let mut clouds: Vec<(Vec<Point>, f64, bool)> = Vec::new();
        for (n, spread) in [
            (1usize, 1.0f32),
            (7, 0.3),
            (40, 5.0),
            (300, 2.0),
            (5000, 8.0),
            (60_000, 20.0),
        ] {
            // Scan-like: runs of points in one voxel, and returns to earlier voxels.
            let mut pts: Vec<Point> = Vec::new();
            while pts.len() < n {
                let p = if pts.len() > 10 && rnd() < 0.3 {
                    pts[(rnd() * (pts.len() - 1) as f32) as usize]
                } else {
                    [
                        (rnd() - 0.5) * spread,
                        (rnd() - 0.5) * spread,
                        (rnd() - 0.3) * spread * 0.2,
                    ]
                };
                for _ in 0..(1 + (rnd() * 5.0) as usize).min(n - pts.len()) {
                    pts.push([
                        p[0] + rnd() * 0.02,
                        p[1] - rnd() * 0.02,
                        p[2] + rnd() * 0.01,
                    ]);
                }
            }
            clouds.push((pts.clone(), 0.1, n <= 40));
            clouds.push((pts, 0.037, n <= 40));
            // Uniform: nearly every point its own voxel.
            let uni: Vec<Point> = (0..n)
                .map(|_| {
                    [
                        (rnd() - 0.5) * spread,
                        (rnd() - 0.5) * spread,
                        (rnd() - 0.5) * spread,
                    ]
                })
                .collect();
            clouds.push((uni, 0.05, n <= 40));
        }
        let frame = crate::synthetic::Scene::drift_with_bucket(0.1)
            .scan(&crate::synthetic::Lidar::default(), 3)
            .points;
        let frame = crate::range_filter(&frame, 8.5).unwrap().points;
        for leaf in [0.1, 0.05, 0.3] {
            clouds.push((frame.clone(), leaf, true));
        }
        let bits = |g: &VoxelGrid| -> Vec<[u32; 3]> {
            g.centroids.iter().map(|c| c.map(f32::to_bits)).collect()
        };
        let (mut taken, mut most_voxels) = (0, 0);
        for (k, (pts, leaf, must)) in clouds.iter().enumerate() {
            let Some(fast) = fast::voxel_grid(pts, *leaf) else {
                assert!(!must, "cloud {k}: the fast path must take it");
                continue;
            };
            let fast = fast.unwrap();
            taken += 1;
            most_voxels = most_voxels.max(fast.len());
            let general = voxel_grid_general(pts, *leaf).unwrap();
            assert_eq!(bits(&fast), bits(&general), "cloud {k}: centroids");
            assert_eq!(fast, general, "cloud {k}");
            assert_eq!(fast.members(), general.members(), "cloud {k}: members");
            assert_eq!(fast.members().offsets.len(), fast.len() + 1);
        }
        assert!(taken >= 10, "{taken} clouds on the fast path");
        assert!(
            most_voxels > 4 * 4096,
            "{most_voxels} voxels: no evictions tested"
        );
    }

    #[test]
    fn members_invert_voxel_of_point() {
        let pts = [[0.01, 0.0, 0.0], [0.5, 0.0, 0.0], [0.02, 0.0, 0.0]];
        let g = voxel_grid(&pts, 0.1).unwrap();
        let m = g.members();
        assert_eq!(m.of(0), &[0, 2]);
        assert_eq!(m.of(1), &[1]);
    }
}
