//! Each stage of the pipeline on a frame file, N times: minimum and median per stage.
//!
//! The frame file is the one `DETECTOR_FRAME_CACHE` of `tunnel-detector`'s `detector` bench
//! writes (four little-endian `f64` inclinations, then `f32` x, y, z per point):
//! `cargo run --release -p lhd-pointcloud --example frame_stages -- FILE [N]`.

use std::time::{Duration, Instant};

use lhd_pointcloud::nearest::closest_pair_indexed;
use lhd_pointcloud::refine::closest_original_pair;
use lhd_pointcloud::{DbscanParams, NearestIndex, Point, dbscan, range_filter, voxel_grid};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let bytes = std::fs::read(&args[1]).expect("frame file");
    let n: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(200);
    let pts: Vec<Point> = bytes[32..]
        .chunks_exact(12)
        .map(|c| [0, 1, 2].map(|k| f32::from_le_bytes(c[4 * k..4 * k + 4].try_into().unwrap())))
        .collect();
    let params = DbscanParams {
        eps: 0.11,
        min_pts: 4,
    };
    if args.iter().any(|a| a == "--check") {
        // The fast DBSCAN against the brute-force reference on this frame's voxels.
        let f = range_filter(&pts, 8.5).unwrap();
        let g = voxel_grid(&f.points, 0.1).unwrap();
        let fast = dbscan(&g.centroids, &params).unwrap();
        let slow = lhd_pointcloud::reference::dbscan(&g.centroids, &params);
        assert_eq!(fast.labels(), slow.labels());
        assert_eq!(fast.core(), slow.core());
        println!(
            "dbscan == reference on {} voxels ({} clusters)",
            g.len(),
            fast.num_clusters()
        );
    }
    let names = [
        "range_filter",
        "voxel_grid",
        "voxel_members",
        "dbscan",
        "voxel_closest_pair",
        "closest_original_pair",
    ];
    let mut times: Vec<Vec<Duration>> = vec![Vec::new(); names.len()];
    for _ in 0..n {
        let t = Instant::now();
        let f = range_filter(&pts, 8.5).unwrap();
        times[0].push(t.elapsed());
        let t = Instant::now();
        let g = voxel_grid(&f.points, 0.1).unwrap();
        times[1].push(t.elapsed());
        let t = Instant::now();
        let members = g.members();
        times[2].push(t.elapsed());
        let t = Instant::now();
        let cl = dbscan(&g.centroids, &params).unwrap();
        times[3].push(t.elapsed());
        let ids =
            |k: i32| -> Vec<usize> { (0..g.len()).filter(|&v| cl.labels()[v] == k).collect() };
        let (tunnel, bucket) = (ids(0), ids(1));
        let tc: Vec<Point> = tunnel.iter().map(|&v| g.centroids[v]).collect();
        let bc: Vec<Point> = bucket.iter().map(|&v| g.centroids[v]).collect();
        let t = Instant::now();
        let index = NearestIndex::new(&tc);
        let pair = closest_pair_indexed(&bc, &index).unwrap();
        times[4].push(t.elapsed());
        let seed = Some((pair.query_index, pair.target_index));
        let t = Instant::now();
        let r = closest_original_pair(&g, members, &f.points, &bucket, &tunnel, &index, seed);
        times[5].push(t.elapsed());
        std::hint::black_box(r);
    }
    let mut sum = 0.0;
    for (name, t) in names.iter().zip(&mut times) {
        t.sort();
        let med = t[t.len() / 2].as_secs_f64() * 1e6;
        sum += med;
        println!(
            "{name:>22}: min {:7.1} us  median {:7.1} us",
            t[0].as_secs_f64() * 1e6,
            med
        );
    }
    println!("{:>22}: {sum:.1} us (sum of medians)", "total");
}
