//! Property tests: the fast voxel grid, DBSCAN and nearest neighbour against the brute-force
//! references in `lhd_pointcloud::reference`, on random clouds with duplicates, collinear and
//! grid-aligned points, and on empty and single-point clouds.

use lhd_pointcloud::{
    DbscanParams, NOISE, NearestIndex, Point, closest_pair, dbscan, dist2, naive, reference,
    voxel_grid,
};
use proptest::prelude::*;

/// Random clouds of several kinds: uniform blobs, duplicates, points on a line, points on a
/// lattice whose spacing equals eps or the leaf (the boundary cases of `<=` and `floor`).
fn cloud() -> impl Strategy<Value = Vec<Point>> {
    let uniform = prop::collection::vec(prop::array::uniform3(-1.0f32..1.0), 0..120);
    let duplicates = (
        prop::collection::vec(prop::array::uniform3(-0.3f32..0.3), 1..8),
        1usize..12,
    )
        .prop_map(|(base, k)| {
            base.iter()
                .flat_map(|p| std::iter::repeat_n(*p, k))
                .collect()
        });
    let collinear = prop::collection::vec(-2.0f32..2.0, 0..80)
        .prop_map(|t| t.into_iter().map(|s| [s, 0.5 * s, -0.25 * s]).collect());
    let lattice = prop::collection::vec(prop::array::uniform3(-6i32..6), 0..150).prop_map(|v| {
        v.into_iter()
            .map(|c| [c[0] as f32 * 0.1, c[1] as f32 * 0.1, c[2] as f32 * 0.1])
            .collect()
    });
    // Binary-exact spacing: distances of exactly eps = 0.125 or 0.25 occur.
    let exact_lattice =
        prop::collection::vec(prop::array::uniform3(-5i32..5), 0..150).prop_map(|v| {
            v.into_iter()
                .map(|c| {
                    [
                        c[0] as f32 * 0.125,
                        c[1] as f32 * 0.125,
                        c[2] as f32 * 0.125,
                    ]
                })
                .collect()
        });
    let single = prop::array::uniform3(-100.0f32..100.0).prop_map(|p| vec![p]);
    prop_oneof![
        uniform,
        duplicates,
        collinear,
        lattice,
        exact_lattice,
        single,
        Just(Vec::new())
    ]
}

/// Clouds for the voxel grid in addition to [`cloud`]: scan-like walks (runs of points sharing
/// a voxel, and returns to earlier voxels, as LiDAR returns arrive) and far points whose
/// quotients `p / leaf` exceed the single-precision fast path (exact division per coordinate).
fn voxel_cloud() -> impl Strategy<Value = Vec<Point>> {
    let walk = (
        prop::array::uniform3(-1.0f32..1.0),
        prop::collection::vec((prop::array::uniform3(-0.03f32..0.03), 0u8..20), 0..300),
    )
        .prop_map(|(start, steps)| {
            let mut p = start;
            let mut out = Vec::new();
            for (d, jump) in steps {
                if jump == 0 {
                    p = start;
                }
                for k in 0..3 {
                    p[k] += d[k];
                }
                out.push(p);
            }
            out
        });
    let far = prop::collection::vec(prop::array::uniform3(-3000.0f32..3000.0), 0..60);
    let near_far =
        prop::collection::vec((prop::array::uniform3(-1.0f32..1.0), any::<bool>()), 0..100)
            .prop_map(|v| {
                v.into_iter()
                    .map(|(p, f)| if f { [p[0] * 2000.0, p[1], p[2]] } else { p })
                    .collect()
            });
    prop_oneof![cloud(), walk, far, near_far]
}

/// The partition of core points, as a canonical form: for each core point, the smallest core
/// index in its cluster.
fn core_partition(c: &lhd_pointcloud::Clustering) -> Vec<Option<usize>> {
    let labels = c.labels();
    (0..labels.len())
        .map(|i| {
            c.is_core(i)
                .then(|| (0..labels.len()).find(|&j| c.is_core(j) && labels[j] == labels[i]))
                .flatten()
        })
        .collect()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    #[test]
    fn voxel_centroids_match_reference(pts in voxel_cloud(), leaf in prop_oneof![Just(0.1), Just(0.125), 0.01f64..0.5]) {
        let g = voxel_grid(&pts, leaf).unwrap();
        let r = reference::voxel_centroids(&pts, leaf);
        prop_assert_eq!(g.len(), r.len());
        for (v, (idx, c, n)) in r.iter().enumerate() {
            prop_assert_eq!(g.indices[v], *idx);
            prop_assert_eq!(g.centroids[v], *c);
            prop_assert_eq!(g.counts[v], *n);
        }
        // Each point is in the voxel it claims.
        for (i, p) in pts.iter().enumerate() {
            let v = g.voxel_of_point[i] as usize;
            let want = [0, 1, 2].map(|a| (p[a] as f64 / leaf).floor() as i64);
            prop_assert_eq!(g.indices[v], want);
        }
        prop_assert_eq!(naive::voxel_grid(&pts, leaf), g.centroids);
    }

    #[test]
    fn dbscan_matches_reference(
        pts in cloud(),
        eps in prop_oneof![Just(0.1), Just(0.11), Just(0.125), Just(0.25), 0.02f64..0.4],
        min_pts in 1usize..7,
    ) {
        let params = DbscanParams { eps, min_pts };
        let fast = dbscan(&pts, &params).unwrap();
        let slow = reference::dbscan(&pts, &params);
        prop_assert_eq!(fast.core(), slow.core());
        prop_assert_eq!(core_partition(&fast), core_partition(&slow));
        // With border points by nearest core neighbour, the whole labelling is determined.
        prop_assert_eq!(fast.labels(), slow.labels());
        prop_assert_eq!(fast.sizes(), slow.sizes());
        let base = naive::dbscan(&pts, &params);
        prop_assert_eq!(base.labels(), fast.labels());
        // Definitions hold: noise points have no core point within eps; sizes add up.
        let eps2 = eps * eps;
        for (i, &l) in fast.labels().iter().enumerate() {
            if l == NOISE {
                prop_assert!(!(0..pts.len()).any(|j| fast.is_core(j) && dist2(&pts[i], &pts[j]) <= eps2));
            }
        }
        prop_assert_eq!(fast.sizes().iter().sum::<usize>() + fast.noise(), pts.len());
    }

    #[test]
    fn nearest_within_matches_brute_force(
        pts in cloud(),
        q in prop::array::uniform3(-3.0f32..3.0),
        r in prop_oneof![Just(f64::INFINITY), 0.0f64..2.0],
        cell in prop_oneof![Just(0.25), 0.01f64..1.0],
    ) {
        let idx = NearestIndex::with_cell(&pts, cell);
        let want = pts.iter().map(|p| dist2(&q, p).sqrt()).filter(|&d| d <= r).fold(None, |m: Option<f64>, d| Some(m.map_or(d, |m| m.min(d))));
        let got = idx.nearest_within(&q, r);
        match (got, want) {
            (None, None) => {}
            (Some(n), Some(d)) => {
                prop_assert!((n.distance - d).abs() <= 1e-12, "{} vs {}", n.distance, d);
                prop_assert_eq!(n.point, pts[n.index]);
            }
            (g, w) => prop_assert!(false, "index {:?} vs brute force {:?}", g, w),
        }
    }

    #[test]
    fn for_each_within_matches_brute_force(
        pts in cloud(),
        q in prop::array::uniform3(-3.0f32..3.0),
        r in prop_oneof![Just(f64::INFINITY), 0.0f64..2.0],
        cell in prop_oneof![Just(0.25), 0.01f64..1.0],
    ) {
        let idx = NearestIndex::with_cell(&pts, cell);
        let mut got = Vec::new();
        idx.for_each_within(&q, r, |i, d2| got.push((i, d2)));
        got.sort_by_key(|g| g.0);
        let want: Vec<(usize, f64)> = pts
            .iter()
            .enumerate()
            .map(|(i, p)| (i, dist2(&q, p)))
            .filter(|&(_, d2)| d2 <= r * r)
            .collect();
        prop_assert_eq!(got, want);
    }

    #[test]
    fn closest_pair_matches_reference(a in cloud(), b in cloud()) {
        let fast = closest_pair(&a, &b);
        let slow = reference::closest_pair(&a, &b);
        match (fast, slow) {
            (None, None) => {}
            (Some(f), Some((d, _, _))) => {
                prop_assert!((f.distance - d).abs() <= 1e-12, "{} vs {}", f.distance, d);
                prop_assert_eq!(f.query, a[f.query_index]);
                prop_assert_eq!(f.target, b[f.target_index]);
                prop_assert!((dist2(&f.query, &f.target).sqrt() - f.distance).abs() <= 1e-15);
            }
            (f, s) => prop_assert!(false, "fast {:?} vs reference {:?}", f, s),
        }
    }

    /// The radius-seeded closest pair is the one unbounded pass over the queries (the same
    /// distance, query, target and tie-breaking), for several cell sizes of the index.
    #[test]
    fn closest_pair_indexed_equals_one_unbounded_pass(
        a in cloud(),
        b in cloud(),
        shift in prop_oneof![
            prop::array::uniform3(-3.0f32..3.0),
            // Binary-exact shifts: the lattices' ties survive, also between sets far apart.
            prop::array::uniform3(-24i32..24).prop_map(|k| k.map(|c| c as f32 * 0.125)),
        ],
        cell in prop_oneof![Just(0.25), Just(0.1), Just(0.05), 0.02f64..2.0],
    ) {
        // Shifted targets: the closest pair is sometimes beyond the first cell (the sets apart:
        // the turned-round search), sometimes within it.
        let b: Vec<Point> = b.iter().map(|p| [p[0] + shift[0], p[1] + shift[1], p[2] + shift[2]]).collect();
        let index = NearestIndex::with_cell(&b, cell);
        let mut want: Option<lhd_pointcloud::ClosestPair> = None;
        for (qi, q) in a.iter().enumerate() {
            let r = want.map_or(f64::INFINITY, |w| w.distance);
            if let Some(n) = index.nearest_within(q, r)
                && want.is_none_or(|w| n.distance < w.distance)
            {
                want = Some(lhd_pointcloud::ClosestPair {
                    distance: n.distance,
                    query_index: qi,
                    target_index: n.index,
                    query: *q,
                    target: n.point,
                });
            }
        }
        prop_assert_eq!(lhd_pointcloud::nearest::closest_pair_indexed(&a, &index), want);
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    #[test]
    fn closest_original_pair_matches_brute_force(
        pts in voxel_cloud(),
        leaf in prop_oneof![Just(0.1), 0.02f64..0.4],
        split in any::<u64>(),
        seeded in any::<bool>(),
    ) {
        let g = voxel_grid(&pts, leaf).unwrap();
        // Voxels to a or b by a hash of their index (b the larger share, like the tunnel).
        let (mut a, mut b) = (Vec::new(), Vec::new());
        for v in 0..g.len() {
            let h = (v as u64 ^ split).wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 60;
            if h < 5 { a.push(v) } else { b.push(v) }
        }
        let members = g.members();
        let originals = |ids: &[usize]| -> Vec<usize> {
            ids.iter().flat_map(|&v| members.of(v).iter().map(|&i| i as usize)).collect()
        };
        let (oa, ob) = (originals(&a), originals(&b));
        let bc: Vec<Point> = b.iter().map(|&v| g.centroids[v]).collect();
        let ac: Vec<Point> = a.iter().map(|&v| g.centroids[v]).collect();
        let idx = NearestIndex::new(&bc);
        let seed = if seeded {
            lhd_pointcloud::nearest::closest_pair_indexed(&ac, &idx).map(|p| (p.query_index, p.target_index))
        } else {
            None
        };
        let got = lhd_pointcloud::refine::closest_original_pair(&g, members, &pts, &a, &b, &idx, seed);
        let pa: Vec<Point> = oa.iter().map(|&i| pts[i]).collect();
        let pb: Vec<Point> = ob.iter().map(|&i| pts[i]).collect();
        match (got, reference::closest_pair(&pa, &pb)) {
            (None, None) => {}
            (Some(p), Some((d, _, _))) => {
                prop_assert_eq!(p.distance, d);
                prop_assert!(oa.contains(&p.a_index) && ob.contains(&p.b_index));
                prop_assert_eq!(dist2(&pts[p.a_index], &pts[p.b_index]).sqrt(), d);
                prop_assert_eq!((p.a, p.b), (pts[p.a_index], pts[p.b_index]));
            }
            (g, r) => prop_assert!(false, "fast {:?} vs brute force {:?}", g, r),
        }
    }
}

#[test]
fn closest_original_pair_on_a_lidar_frame_matches_brute_force() {
    // The analytic drift with the bucket 5 cm from the wall: the detector's refinement case.
    let pts = lhd_pointcloud::synthetic::Scene::drift_with_bucket(0.05)
        .scan(&lhd_pointcloud::synthetic::Lidar::default(), 5)
        .points;
    let f = lhd_pointcloud::range_filter(&pts, 7.0).unwrap().points;
    let g = voxel_grid(&f, 0.1).unwrap();
    let c = dbscan(&g.centroids, &DbscanParams::default()).unwrap();
    assert!(c.num_clusters() >= 2);
    let ids = |k: i32| -> Vec<usize> { (0..g.len()).filter(|&v| c.labels()[v] == k).collect() };
    let (tunnel, bucket) = (ids(0), ids(1));
    let tc: Vec<Point> = tunnel.iter().map(|&v| g.centroids[v]).collect();
    let bc: Vec<Point> = bucket.iter().map(|&v| g.centroids[v]).collect();
    let idx = NearestIndex::new(&tc);
    let vp = lhd_pointcloud::nearest::closest_pair_indexed(&bc, &idx).unwrap();
    let m = g.members();
    let p = lhd_pointcloud::refine::closest_original_pair(
        &g,
        m,
        &f,
        &bucket,
        &tunnel,
        &idx,
        Some((vp.query_index, vp.target_index)),
    )
    .unwrap();
    let orig = |ids: &[usize]| -> Vec<Point> {
        ids.iter()
            .flat_map(|&v| m.of(v).iter().map(|&i| f[i as usize]))
            .collect()
    };
    let (d, _, _) = reference::closest_pair(&orig(&bucket), &orig(&tunnel)).unwrap();
    assert_eq!(p.distance, d);
    assert!(
        p.distance < vp.distance,
        "{} vs voxel level {}",
        p.distance,
        vp.distance
    );
    eprintln!(
        "refined {:.4} m (voxel level {:.4} m): {} voxel pairs, {} point pairs",
        p.distance, vp.distance, p.voxel_pairs, p.point_pairs
    );
}

#[test]
fn voxel_grid_matches_reference_on_a_lidar_frame() {
    // 480 x 240 rays in scan order: the fast path's runs, blocks and revisits at full size.
    let pts = lhd_pointcloud::synthetic::Scene::drift_with_bucket(0.05)
        .scan(&lhd_pointcloud::synthetic::Lidar::default(), 3)
        .points;
    assert!(pts.len() > 50_000);
    for leaf in [0.1, 0.05, 0.3] {
        let g = voxel_grid(&pts, leaf).unwrap();
        let r = reference::voxel_centroids(&pts, leaf);
        assert_eq!(g.len(), r.len());
        for (v, (idx, c, n)) in r.iter().enumerate() {
            assert_eq!((g.indices[v], g.centroids[v], g.counts[v]), (*idx, *c, *n));
        }
        for (i, p) in pts.iter().enumerate() {
            let want = [0, 1, 2].map(|a| (p[a] as f64 / leaf).floor() as i64);
            assert_eq!(g.indices[g.voxel_of_point[i] as usize], want);
        }
    }
}

#[test]
fn a_dense_blob_uses_memory_linear_in_points() {
    // 5,000 points in a 10 cm cube: every point is everyone's neighbour (25 million pairs), the
    // case where stored neighbour lists explode. Memory stays a few dozen bytes per point.
    let mut pts = Vec::new();
    for i in 0..5_000u32 {
        let h = i.wrapping_mul(2_654_435_761);
        pts.push([
            (h % 97) as f32 * 0.001,
            ((h >> 8) % 89) as f32 * 0.001,
            ((h >> 16) % 83) as f32 * 0.001,
        ]);
    }
    let c = dbscan(
        &pts,
        &DbscanParams {
            eps: 0.2,
            min_pts: 4,
        },
    )
    .unwrap();
    assert_eq!(c.sizes(), &[5_000]);
    assert!(c.work_bytes() < 200 * pts.len(), "{} bytes", c.work_bytes());
}

/// Points for the range filter: runs inside and outside the range (as a scan gives them),
/// points exactly at the range, NaN and infinite coordinates, lengths that are not a multiple of
/// the filter's chunk.
fn range_cloud() -> impl Strategy<Value = Vec<Point>> {
    let special = prop_oneof![
        4 => prop::array::uniform3(-9.0f32..9.0),
        1 => Just([7.0f32, 0.0, 0.0]),
        1 => Just([0.0f32, -7.0, 0.0]),
        1 => Just([f32::NAN, 1.0, 0.0]),
        1 => Just([0.0f32, f32::INFINITY, 0.0]),
        1 => Just([0.0f32, 0.0, f32::NEG_INFINITY]),
    ];
    prop::collection::vec((special, 1usize..90), 0..12).prop_map(|runs| {
        runs.into_iter()
            .flat_map(|(p, k)| std::iter::repeat_n(p, k))
            .collect()
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    #[test]
    fn range_filter_matches_a_plain_filter(pts in range_cloud(), d_max in prop_oneof![Just(7.0), 0.5f64..12.0, Just(f64::INFINITY)]) {
        let finite = |p: &Point| p.iter().all(|c| c.is_finite());
        let want: Vec<Point> = pts
            .iter()
            .copied()
            .filter(|p| finite(p) && dist2(p, &[0.0; 3]) < d_max * d_max)
            .collect();
        let non_finite = pts.iter().filter(|p| !finite(p)).count();
        let got = lhd_pointcloud::range_filter(&pts, d_max).unwrap();
        prop_assert_eq!(&got.points, &want);
        prop_assert_eq!(got.non_finite, non_finite);
        prop_assert_eq!(got.out_of_range, pts.len() - want.len() - non_finite);
        let (x, y, z): (Vec<f32>, Vec<f32>, Vec<f32>) =
            (pts.iter().map(|p| p[0]).collect(), pts.iter().map(|p| p[1]).collect(), pts.iter().map(|p| p[2]).collect());
        prop_assert_eq!(lhd_pointcloud::range_filter_xyz(&x, &y, &z, d_max).unwrap(), got);
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(100))]

    /// Far from the origin (f32 coordinates then carry only a few millimetres of fraction): two
    /// noisy patches facing each other, as a wall and a bucket would, split by x.
    #[test]
    fn closest_original_pair_far_from_the_origin(
        offset in prop_oneof![Just(0.0f32), 100.0f32..3000.0],
        gap in 0.01f32..1.2,
        pts in prop::collection::vec(prop::array::uniform3(0.0f32..1.0), 20..300),
    ) {
        let cloud: Vec<Point> = pts
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let x = if i % 2 == 0 { p[0] * 0.05 } else { 0.05 + gap + p[0] * 0.05 };
                [offset + x, offset + p[1] * 1.5, -offset + p[2] * 1.5]
            })
            .collect();
        let g = voxel_grid(&cloud, 0.1).unwrap();
        let split = offset + 0.05 + gap / 2.0;
        let (a, b): (Vec<usize>, Vec<usize>) = (0..g.len()).partition(|&v| g.centroids[v][0] < split);
        prop_assume!(!a.is_empty() && !b.is_empty());
        let members = g.members();
        let idx = NearestIndex::new(&b.iter().map(|&v| g.centroids[v]).collect::<Vec<_>>());
        let got = lhd_pointcloud::refine::closest_original_pair(&g, members, &cloud, &a, &b, &idx, None).unwrap();
        let orig = |ids: &[usize]| -> Vec<Point> {
            ids.iter().flat_map(|&v| members.of(v).iter().map(|&i| cloud[i as usize])).collect()
        };
        let (d, _, _) = reference::closest_pair(&orig(&a), &orig(&b)).unwrap();
        prop_assert_eq!(got.distance, d);
    }
}
