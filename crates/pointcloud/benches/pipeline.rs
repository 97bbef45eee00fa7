//! The paper's pipeline on the default analytic frame (480 x 240 rays, drift + bucket 0.2 m from
//! the wall): each stage, the whole (filter, voxel, DBSCAN, segmentation, distance), and the
//! obvious implementation; then scaling over 10k, 100k and 1M points.
//!
//! `cargo bench -p lhd-pointcloud --bench pipeline`. Bytes per point are printed to stderr.

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use lhd_pointcloud::synthetic::{Lidar, Scene};
use lhd_pointcloud::{DbscanParams, Point, closest_pair, dbscan, naive, range_filter, voxel_grid};

const D_MAX: f64 = 7.0;
const LEAF: f64 = 0.1;
const PARAMS: DbscanParams = DbscanParams {
    eps: 0.11,
    min_pts: 4,
};

fn frame(columns: usize, rows: usize) -> Vec<Point> {
    let lidar = Lidar {
        columns,
        rows,
        ..Lidar::default()
    };
    Scene::drift_with_bucket(0.2).scan(&lidar, 7).points
}

/// Largest cluster = tunnel, second = bucket, their closest pair (the paper's Algorithm 2).
fn segment_and_measure(voxels: &[Point], c: &lhd_pointcloud::Clustering) -> Option<f64> {
    if c.num_clusters() < 2 {
        return None;
    }
    let mut tunnel = Vec::with_capacity(c.sizes()[0]);
    let mut bucket = Vec::with_capacity(c.sizes()[1]);
    for (p, &l) in voxels.iter().zip(c.labels()) {
        match l {
            0 => tunnel.push(*p),
            1 => bucket.push(*p),
            _ => {}
        }
    }
    closest_pair(&bucket, &tunnel).map(|p| p.distance)
}

fn pipeline(raw: &[Point]) -> Option<f64> {
    let f = range_filter(raw, D_MAX).ok()?;
    let g = voxel_grid(&f.points, LEAF).ok()?;
    let c = dbscan(&g.centroids, &PARAMS).ok()?;
    segment_and_measure(&g.centroids, &c)
}

fn naive_pipeline(raw: &[Point]) -> Option<f64> {
    let f = range_filter(raw, D_MAX).ok()?;
    let v = naive::voxel_grid(&f.points, LEAF);
    let c = naive::dbscan(&v, &PARAMS);
    segment_and_measure(&v, &c)
}

fn default_frame(c: &mut Criterion) {
    let raw = frame(480, 240);
    let f = range_filter(&raw, D_MAX).unwrap();
    let g = voxel_grid(&f.points, LEAF).unwrap();
    let cl = dbscan(&g.centroids, &PARAMS).unwrap();
    eprintln!(
        "default frame: {} rays with a return, {} in range, {} voxels, {} clusters, largest {:?}",
        raw.len(),
        f.points.len(),
        g.len(),
        cl.num_clusters(),
        &cl.sizes()[..cl.num_clusters().min(3)]
    );
    let mut grp = c.benchmark_group("default_frame");
    grp.bench_function("range_filter", |b| {
        b.iter(|| range_filter(black_box(&raw), D_MAX))
    });
    grp.bench_function("voxel_grid", |b| {
        b.iter(|| voxel_grid(black_box(&f.points), LEAF))
    });
    grp.bench_function("dbscan", |b| {
        b.iter(|| dbscan(black_box(&g.centroids), &PARAMS))
    });
    grp.bench_function("segment_and_distance", |b| {
        b.iter(|| segment_and_measure(black_box(&g.centroids), &cl))
    });
    grp.bench_function("whole_pipeline", |b| b.iter(|| pipeline(black_box(&raw))));
    grp.bench_function("naive_voxel_grid", |b| {
        b.iter(|| naive::voxel_grid(black_box(&f.points), LEAF))
    });
    grp.bench_function("naive_dbscan", |b| {
        b.iter(|| naive::dbscan(black_box(&g.centroids), &PARAMS))
    });
    grp.bench_function("naive_whole_pipeline", |b| {
        b.iter(|| naive_pipeline(black_box(&raw)))
    });
    grp.finish();
}

/// Uniform points at a fixed density (about 2,000 per cubic metre, i.e. about 9 per eps-ball),
/// in a cube that grows with n: time and memory should grow linearly.
fn uniform_cloud(n: usize) -> Vec<Point> {
    let side = (n as f64 / 2000.0).cbrt();
    let mut s = 0x1234_5678_9abc_def0u64;
    let mut u = || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        ((s >> 11) as f64 / (1u64 << 53) as f64 * side) as f32
    };
    (0..n).map(|_| [u(), u(), u()]).collect()
}

fn scaling(c: &mut Criterion) {
    let mut grp = c.benchmark_group("scaling");
    grp.sample_size(10);
    for n in [10_000usize, 100_000, 1_000_000] {
        let pts = uniform_cloud(n);
        let g = voxel_grid(&pts, 0.05).unwrap();
        let cl = dbscan(&pts, &PARAMS).unwrap();
        eprintln!(
            "n = {n}: voxel grid result {:.1} B/point ({} voxels), dbscan working set {:.1} B/point ({} clusters)",
            g.heap_bytes() as f64 / n as f64,
            g.len(),
            cl.work_bytes() as f64 / n as f64,
            cl.num_clusters()
        );
        grp.bench_with_input(BenchmarkId::new("voxel_grid", n), &pts, |b, p| {
            b.iter(|| voxel_grid(p, 0.05))
        });
        grp.bench_with_input(BenchmarkId::new("dbscan", n), &pts, |b, p| {
            b.iter(|| dbscan(p, &PARAMS))
        });
        // A frame with n rays (2:1 grid), through the whole pipeline.
        let cols = ((2 * n) as f64).sqrt().round() as usize;
        let raw = frame(cols, n / cols);
        grp.bench_with_input(BenchmarkId::new("whole_pipeline_rays", n), &raw, |b, r| {
            b.iter(|| pipeline(r))
        });
    }
    grp.finish();
}

criterion_group!(benches, default_frame, scaling);
criterion_main!(benches);
