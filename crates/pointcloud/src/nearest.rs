//! Nearest-neighbour search (the paper's Algorithm 2, step 3): a k-d tree over one segment, the
//! nearest neighbour of every point of the other, and the closest pair over *all* of them (the
//! paper stops at the first point under the threshold; a detector must report the minimum).
//!
//! The tree is kiddo's `ImmutableKdTree`: its mutable `KdTree` panics when many points share a
//! coordinate on a split axis, which voxel-grid output does.

use kiddo::SquaredEuclidean;
use kiddo::immutable::float::kdtree::ImmutableKdTree;

use crate::{Point, dist2};

/// A k-d tree over a fixed set of points.
#[derive(Debug, Clone)]
pub struct NearestIndex {
    tree: ImmutableKdTree<f64, u32, 3, 32>,
    points: Vec<Point>,
}

impl NearestIndex {
    /// Builds the tree (`O(n log n)`).
    pub fn new(points: &[Point]) -> Self {
        let p64: Vec<[f64; 3]> = points
            .iter()
            .map(|p| [p[0] as f64, p[1] as f64, p[2] as f64])
            .collect();
        NearestIndex {
            tree: ImmutableKdTree::new_from_slice(&p64),
            points: points.to_vec(),
        }
    }

    /// Number of indexed points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// True when the index holds no points.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The nearest indexed point to `q`: `(index, distance)`, or `None` when empty.
    #[inline]
    pub fn nearest(&self, q: &Point) -> Option<(usize, f64)> {
        if self.points.is_empty() {
            return None;
        }
        let nn =
            self.tree
                .nearest_one::<SquaredEuclidean>(&[q[0] as f64, q[1] as f64, q[2] as f64]);
        let i = nn.item as usize;
        Some((i, dist2(q, &self.points[i]).sqrt()))
    }

    /// Heap bytes, approximately (tree leaves and stems plus the point copy).
    pub fn heap_bytes(&self) -> usize {
        // leaves: 3 f64 + one u32 item per point; stems about one f64 per 32 points.
        self.points.len() * (24 + 4 + 12) + self.points.len() / 4
    }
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
pub fn closest_pair_indexed(queries: &[Point], index: &NearestIndex) -> Option<ClosestPair> {
    let mut best: Option<ClosestPair> = None;
    for (qi, q) in queries.iter().enumerate() {
        let (ti, d) = index.nearest(q)?;
        if best.is_none_or(|b| d < b.distance) {
            best = Some(ClosestPair {
                distance: d,
                query_index: qi,
                target_index: ti,
                query: *q,
                target: index.points[ti],
            });
        }
    }
    best
}

/// The closest pair between `queries` (the bucket) and `targets` (the tunnel): a tree over the
/// targets, the nearest target of every query.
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
        .map(|q| index.nearest(q).map_or(f64::INFINITY, |(_, d)| d))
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
        let (i, d) = idx.nearest(&[0.0, 0.31, 0.42]).unwrap();
        assert_eq!(pts[i], [0.05, 0.3, 0.4]);
        assert!((d - dist2(&[0.0, 0.31, 0.42], &pts[i]).sqrt()).abs() < 1e-15);
    }

    #[test]
    fn empty_sets_give_none() {
        assert!(closest_pair(&[], &[[0.0; 3]]).is_none());
        assert!(closest_pair(&[[0.0; 3]], &[]).is_none());
        assert!(NearestIndex::new(&[]).nearest(&[0.0; 3]).is_none());
    }
}
