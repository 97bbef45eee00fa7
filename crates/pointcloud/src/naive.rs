//! The obvious implementation of the same pipeline, as a benchmark baseline: a `std` `HashMap`
//! of voxels (SipHash on `(i64, i64, i64)`), and textbook DBSCAN that asks a k-d tree for the
//! neighbourhood of every point it visits (one allocated radius query per point).
//! Results are identical to the fast versions (tests check it); only the speed differs.

use std::collections::HashMap;

use kiddo::SquaredEuclidean;
use kiddo::immutable::float::kdtree::ImmutableKdTree;

use crate::dbscan::{Clustering, DbscanParams};
use crate::{Point, dist2};

/// Voxel centroids through a `HashMap`, sorted by voxel index at the end.
pub fn voxel_grid(points: &[Point], leaf: f64) -> Vec<Point> {
    let mut m: HashMap<(i64, i64, i64), ([f64; 3], u32)> = HashMap::new();
    for p in points {
        let k = (
            (p[0] as f64 / leaf).floor() as i64,
            (p[1] as f64 / leaf).floor() as i64,
            (p[2] as f64 / leaf).floor() as i64,
        );
        let e = m.entry(k).or_insert(([0.0; 3], 0));
        for (s, &c) in e.0.iter_mut().zip(p) {
            *s += c as f64;
        }
        e.1 += 1;
    }
    let mut v: Vec<_> = m.into_iter().collect();
    v.sort_unstable_by_key(|e| e.0);
    v.into_iter()
        .map(|(_, (s, n))| {
            let nf = n as f64;
            [(s[0] / nf) as f32, (s[1] / nf) as f32, (s[2] / nf) as f32]
        })
        .collect()
}

/// Textbook DBSCAN with one radius query per point (core test) and breadth-first expansion.
pub fn dbscan(points: &[Point], params: &DbscanParams) -> Clustering {
    let n = points.len();
    let p64: Vec<[f64; 3]> = points
        .iter()
        .map(|p| [p[0] as f64, p[1] as f64, p[2] as f64])
        .collect();
    let tree: ImmutableKdTree<f64, u32, 3, 32> = ImmutableKdTree::new_from_slice(&p64);
    let eps2 = params.eps * params.eps;
    let region = |i: usize| -> Vec<usize> {
        // Query a hair wider, then decide with the crate's own distance function.
        tree.within_unsorted::<SquaredEuclidean>(&p64[i], eps2 * (1.0 + 1e-9) + 1e-300)
            .into_iter()
            .map(|nn| nn.item as usize)
            .filter(|&j| dist2(&points[i], &points[j]) <= eps2)
            .collect()
    };
    let core: Vec<bool> = (0..n).map(|i| region(i).len() >= params.min_pts).collect();
    let mut raw = vec![-1i64; n];
    let mut next = 0i64;
    let mut queue = std::collections::VecDeque::new();
    for s in 0..n {
        if !core[s] || raw[s] >= 0 {
            continue;
        }
        raw[s] = next;
        queue.push_back(s);
        while let Some(i) = queue.pop_front() {
            for j in region(i) {
                if core[j] && raw[j] < 0 {
                    raw[j] = next;
                    queue.push_back(j);
                }
            }
        }
        next += 1;
    }
    for i in 0..n {
        if core[i] {
            continue;
        }
        let best = region(i).into_iter().filter(|&j| core[j]).min_by(|&a, &b| {
            dist2(&points[i], &points[a])
                .total_cmp(&dist2(&points[i], &points[b]))
                .then(a.cmp(&b))
        });
        if let Some(j) = best {
            raw[i] = raw[j];
        }
    }
    Clustering::from_raw(&raw, core)
}
