//! Brute-force references: the definitions written down as directly as possible, `O(n^2)` where
//! the definition is. Test oracles for the fast implementations (and for other crates' tests).

use std::collections::BTreeMap;

use crate::dbscan::{Clustering, DbscanParams};
use crate::{Point, dist2};

/// Voxel centroids by definition: group by `floor(p / leaf)` in a `BTreeMap` (sorted by index),
/// mean in `f64` in input order. Returns `(index, centroid, count)` per voxel. Panics on points
/// whose index does not fit (the fast version returns an error there).
pub fn voxel_centroids(points: &[Point], leaf: f64) -> Vec<([i64; 3], Point, u32)> {
    let mut m: BTreeMap<[i64; 3], ([f64; 3], u32)> = BTreeMap::new();
    for p in points {
        let k = [0, 1, 2].map(|a| (p[a] as f64 / leaf).floor() as i64);
        let e = m.entry(k).or_insert(([0.0; 3], 0));
        for (s, &c) in e.0.iter_mut().zip(p) {
            *s += c as f64;
        }
        e.1 += 1;
    }
    m.into_iter()
        .map(|(k, (s, n))| {
            let nf = n as f64;
            (
                k,
                [(s[0] / nf) as f32, (s[1] / nf) as f32, (s[2] / nf) as f32],
                n,
            )
        })
        .collect()
}

/// DBSCAN by definition: every pairwise distance, core flags from neighbourhood sizes, core
/// components by flood fill, border points to the nearest core neighbour (ties: lower index).
pub fn dbscan(points: &[Point], params: &DbscanParams) -> Clustering {
    let n = points.len();
    let eps2 = params.eps * params.eps;
    let core: Vec<bool> = (0..n)
        .map(|i| {
            (0..n)
                .filter(|&j| dist2(&points[i], &points[j]) <= eps2)
                .count()
                >= params.min_pts
        })
        .collect();
    let mut raw = vec![-1i64; n];
    let mut next = 0i64;
    for s in 0..n {
        if !core[s] || raw[s] >= 0 {
            continue;
        }
        raw[s] = next;
        let mut stack = vec![s];
        while let Some(i) = stack.pop() {
            for j in 0..n {
                if core[j] && raw[j] < 0 && dist2(&points[i], &points[j]) <= eps2 {
                    raw[j] = next;
                    stack.push(j);
                }
            }
        }
        next += 1;
    }
    for i in 0..n {
        if core[i] {
            continue;
        }
        let best = (0..n)
            .filter(|&j| core[j] && dist2(&points[i], &points[j]) <= eps2)
            .min_by(|&a, &b| {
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

/// Minimum distance between two sets by checking every pair: `(distance, query index, target
/// index)`, or `None` when a set is empty.
pub fn closest_pair(queries: &[Point], targets: &[Point]) -> Option<(f64, usize, usize)> {
    let mut best: Option<(f64, usize, usize)> = None;
    for (i, q) in queries.iter().enumerate() {
        for (j, t) in targets.iter().enumerate() {
            let d = dist2(q, t).sqrt();
            if best.is_none_or(|b| d < b.0) {
                best = Some((d, i, j));
            }
        }
    }
    best
}
