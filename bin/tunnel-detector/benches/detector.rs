//! The whole detector (range filter, voxel grid, DBSCAN, segmentation, distance, refinement) on
//! the default simulated frame: `config/sim.toml`, scenario `wall_left` at t = 0 (480 x 240 rays,
//! 115,200 rays cast), in both segmentation modes.
//!
//! Two measurements of each: `wall` (criterion's usual wall-clock time) and `cpu` (this thread's
//! CPU time from `getrusage(RUSAGE_THREAD)`), because on a shared 2-core machine the wall time
//! includes waiting for the CPU. Stage times (µs) of one run are printed to stderr.
//!
//! Then each stage alone on the same frame (group `stages_default_sim_frame`), including the exact
//! refinement `lhd_pointcloud::refine::closest_original_pair`.
//!
//! `cargo bench -p tunnel-detector --bench detector`
//!
//! For instruction counts (repeatable on a loaded machine), `DETECTOR_REPEAT=N` skips criterion
//! and runs `N` times whatever `DETECTOR_ONLY` names (`stages`, `paper`, `kinematic`; default all),
//! e.g. `DETECTOR_REPEAT=5 DETECTOR_ONLY=kinematic valgrind --tool=callgrind target/release/deps/detector-*`,
//! then `callgrind_annotate --inclusive=yes` and divide by `N`. `DETECTOR_CHECK=K` compares the
//! stages with the brute-force references on K frames (see [`check`]).

use std::path::Path;
use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group};
use lhd_detection::tunnel::{
    BucketPose, MachineModel, Mode, Prediction, TunnelConfig, TunnelDetector,
};
use lhd_kinematics::{Inclinations, MachineConfig};
use lhd_sim::{Scenario, ScenarioFile, SimConfig, Simulation};

fn read<T: serde::de::DeserializeOwned>(name: &str) -> T {
    let p = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../config")).join(name);
    toml::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap()
}

fn thread_cpu() -> Duration {
    use nix::sys::resource::{UsageWho, getrusage};
    let u = getrusage(UsageWho::RUSAGE_THREAD).expect("getrusage");
    let t = u.user_time();
    let s = u.system_time();
    Duration::from_micros(
        (t.tv_sec() * 1_000_000 + t.tv_usec() + s.tv_sec() * 1_000_000 + s.tv_usec()) as u64,
    )
}

/// The default simulated frame (its points) and the predicted machine at its time. With
/// `DETECTOR_FRAME_CACHE=FILE` the points and inclinations are read from `FILE` when it exists,
/// else simulated and written there (so that runs under valgrind skip the simulator's setup).
fn setup() -> (Vec<[f32; 3]>, Prediction) {
    let cache = std::env::var("DETECTOR_FRAME_CACHE").ok();
    // A cache of the wrong length (truncated, another format) is ignored and rewritten.
    let cached = cache
        .as_ref()
        .and_then(|p| std::fs::read(p).ok())
        .filter(|b| b.len() >= 32 && (b.len() - 32) % 12 == 0);
    let (points, incl) = match cached {
        Some(b) => {
            let f = |i: usize| f64::from_le_bytes(b[8 * i..8 * i + 8].try_into().unwrap());
            let incl = Inclinations {
                boom: f(0),
                bucket: f(1),
                chassis_pitch: f(2),
                chassis_roll: f(3),
            };
            let points = b[32..]
                .chunks_exact(12)
                .map(|c| {
                    [0, 1, 2].map(|k| f32::from_le_bytes(c[4 * k..4 * k + 4].try_into().unwrap()))
                })
                .collect();
            (points, incl)
        }
        None => {
            let cfg: SimConfig = read("sim.toml");
            let file: ScenarioFile = read("scenarios/wall_left.toml");
            let sc = Scenario::new(file, cfg.scene.truck_pose).unwrap();
            let sim = Simulation::new(cfg, sc, 7).unwrap();
            let frame = sim.lidar_frame(0.0);
            let s = sim.inclinations(0.0);
            let incl = Inclinations {
                boom: s.boom,
                bucket: s.bucket,
                chassis_pitch: s.pitch,
                chassis_roll: s.roll,
            };
            eprintln!(
                "default simulated frame: {} rays, {} returns",
                frame.rays,
                frame.points.len()
            );
            if let Some(p) = &cache {
                let mut b = Vec::new();
                for x in [
                    incl.boom,
                    incl.bucket,
                    incl.chassis_pitch,
                    incl.chassis_roll,
                ] {
                    b.extend_from_slice(&x.to_le_bytes());
                }
                for q in &frame.points {
                    for x in q {
                        b.extend_from_slice(&x.to_le_bytes());
                    }
                }
                std::fs::write(p, b).unwrap();
            }
            (frame.points, incl)
        }
    };
    let model = MachineModel::from_config(&read::<MachineConfig>("machine.toml")).unwrap();
    let prediction = model.predict(&incl).unwrap();
    (points, prediction)
}

fn bench(c: &mut Criterion) {
    let (points, prediction) = setup();
    stages(c, &points);

    let mut grp = c.benchmark_group("detector_default_sim_frame");
    for mode in [Mode::Paper, Mode::Kinematic] {
        let det = TunnelDetector::new(TunnelConfig {
            mode,
            ..TunnelConfig::default()
        })
        .unwrap();
        let pose = match mode {
            Mode::Paper => BucketPose::NotUsed,
            Mode::Kinematic => BucketPose::Predicted(&prediction),
        };
        let r = det.judge(&points, pose);
        eprintln!(
            "{mode:?}: {} clearance {:.3}; counts {:?}; stage times {:?}",
            r.state, r.clearance, r.counts, r.times
        );
        let name = format!("{mode:?}").to_lowercase();
        grp.bench_function(format!("{name}/wall"), |b| {
            b.iter(|| det.judge(&points, pose))
        });
        grp.bench_function(format!("{name}/cpu"), |b| {
            b.iter_custom(|iters| {
                let t0 = thread_cpu();
                let w0 = Instant::now();
                for _ in 0..iters {
                    std::hint::black_box(det.judge(&points, pose));
                }
                let cpu = thread_cpu() - t0;
                // getrusage ticks coarsely on some kernels: never report less than nothing.
                if cpu.is_zero() { w0.elapsed() } else { cpu }
            })
        });
    }
    grp.finish();
}

/// Each stage of the paper mode alone on the same frame, with the detector's default parameters
/// (`TunnelConfig::default()`: range 8.5 m, leaf 0.1 m, eps 0.11 m, min_pts 4), and the exact
/// refinement on original points
/// by `lhd_pointcloud::refine::closest_original_pair` (largest cluster = tunnel, second = bucket).
fn stages(c: &mut Criterion, raw: &[[f32; 3]]) {
    use lhd_pointcloud::nearest::closest_pair_indexed;
    use lhd_pointcloud::refine::closest_original_pair;
    use lhd_pointcloud::{DbscanParams, NearestIndex, dbscan, range_filter, voxel_grid};
    let d = TunnelConfig::default();
    let params: DbscanParams = d.dbscan;
    let f = range_filter(raw, d.max_range).unwrap();
    let g = voxel_grid(&f.points, d.voxel_leaf).unwrap();
    let members = g.members();
    let cl = dbscan(&g.centroids, &params).unwrap();
    let ids = |k: i32| -> Vec<usize> { (0..g.len()).filter(|&v| cl.labels()[v] == k).collect() };
    let (tunnel, bucket) = (ids(0), ids(1));
    let tc: Vec<[f32; 3]> = tunnel.iter().map(|&v| g.centroids[v]).collect();
    let bc: Vec<[f32; 3]> = bucket.iter().map(|&v| g.centroids[v]).collect();
    let index = NearestIndex::new(&tc);
    let pair = closest_pair_indexed(&bc, &index).unwrap();
    let seed = Some((pair.query_index, pair.target_index));
    let refined =
        closest_original_pair(&g, &members, &f.points, &bucket, &tunnel, &index, seed).unwrap();
    eprintln!(
        "stages: {} in range, {} voxels, clusters {:?}, voxel-level clearance {:.4} m, on original points {:.4} m ({} voxel pairs, {} point pairs)",
        f.points.len(),
        g.len(),
        &cl.sizes()[..cl.num_clusters().min(3)],
        pair.distance,
        refined.distance,
        refined.voxel_pairs,
        refined.point_pairs
    );
    let mut grp = c.benchmark_group("stages_default_sim_frame");
    grp.bench_function("range_filter", |b| {
        b.iter(|| range_filter(raw, d.max_range))
    });
    grp.bench_function("voxel_grid", |b| {
        b.iter(|| voxel_grid(&f.points, d.voxel_leaf))
    });
    grp.bench_function("voxel_members", |b| b.iter(|| g.members()));
    grp.bench_function("dbscan", |b| b.iter(|| dbscan(&g.centroids, &params)));
    grp.bench_function("voxel_closest_pair", |b| {
        b.iter(|| closest_pair_indexed(&bc, &NearestIndex::new(&tc)))
    });
    grp.bench_function("closest_original_pair", |b| {
        b.iter(|| closest_original_pair(&g, &members, &f.points, &bucket, &tunnel, &index, seed))
    });
    grp.finish();
}

/// `DETECTOR_REPEAT=N`: every stage and the whole detector `N` times, no criterion.
fn repeat(n: usize) {
    let only = std::env::var("DETECTOR_ONLY").unwrap_or_default();
    let (points, prediction) = setup();
    let pts = &points;
    if only.is_empty() || only == "stages" {
        use lhd_pointcloud::nearest::closest_pair_indexed;
        use lhd_pointcloud::refine::closest_original_pair;
        use lhd_pointcloud::{NearestIndex, dbscan, range_filter, voxel_grid};
        let d = TunnelConfig::default();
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
            let mut lap = {
                let mut t = Instant::now();
                let times = &mut times;
                move |k: usize| {
                    times[k].push(t.elapsed());
                    t = Instant::now();
                }
            };
            let f = range_filter(pts, d.max_range).unwrap();
            lap(0);
            let g = voxel_grid(&f.points, d.voxel_leaf).unwrap();
            lap(1);
            let members = g.members();
            lap(2);
            let cl = dbscan(&g.centroids, &d.dbscan).unwrap();
            lap(3);
            let ids =
                |k: i32| -> Vec<usize> { (0..g.len()).filter(|&v| cl.labels()[v] == k).collect() };
            let (tunnel, bucket) = (ids(0), ids(1));
            let tc: Vec<[f32; 3]> = tunnel.iter().map(|&v| g.centroids[v]).collect();
            let bc: Vec<[f32; 3]> = bucket.iter().map(|&v| g.centroids[v]).collect();
            lap(4);
            let index = NearestIndex::new(&tc);
            let pair = closest_pair_indexed(&bc, &index).unwrap();
            lap(4);
            let seed = Some((pair.query_index, pair.target_index));
            std::hint::black_box(closest_original_pair(
                &g, &members, &f.points, &bucket, &tunnel, &index, seed,
            ));
            lap(5);
        }
        for (name, t) in names.iter().zip(&mut times) {
            if name == &"voxel_closest_pair" {
                // Two laps per run: the cluster gathering (not a stage), then the pair.
                *t = t.iter().skip(1).step_by(2).copied().collect();
            }
            t.sort();
            eprintln!(
                "{name}: min {:.1} us, median {:.1} us",
                t[0].as_secs_f64() * 1e6,
                t[t.len() / 2].as_secs_f64() * 1e6
            );
        }
    }
    for mode in [Mode::Paper, Mode::Kinematic] {
        let name = format!("{mode:?}").to_lowercase();
        if !(only.is_empty() || only == name) {
            continue;
        }
        let det = TunnelDetector::new(TunnelConfig {
            mode,
            ..TunnelConfig::default()
        })
        .unwrap();
        let pose = match mode {
            Mode::Paper => BucketPose::NotUsed,
            Mode::Kinematic => BucketPose::Predicted(&prediction),
        };
        let mut t = Vec::new();
        for _ in 0..n {
            let t0 = Instant::now();
            let r = std::hint::black_box(det.judge(pts, pose));
            t.push(t0.elapsed());
            if t.len() == 1 {
                eprintln!(
                    "{name}: {} {:.9} closest {:?} counts {:?}",
                    r.state, r.clearance, r.closest, r.counts
                );
                eprintln!("{name}: {:?}", r.times);
            }
        }
        t.sort();
        eprintln!(
            "{name} judge: min {:.1} us, median {:.1} us",
            t[0].as_secs_f64() * 1e6,
            t[t.len() / 2].as_secs_f64() * 1e6
        );
    }
}

criterion_group!(benches, bench);

/// `DETECTOR_CHECK=K`: the stages against the brute-force references on K frames of the default
/// scenario (every 0.5 s from t = 0): voxel centroids, DBSCAN labels and core flags, and the
/// voxel-level closest pair (distance, both points) against brute force over all pairs.
fn check(frames: usize) {
    use lhd_pointcloud::{dbscan, range_filter, reference, voxel_grid};
    let cfg: SimConfig = read("sim.toml");
    let file: ScenarioFile = read("scenarios/wall_left.toml");
    let sc = Scenario::new(file, cfg.scene.truck_pose).unwrap();
    let sim = Simulation::new(cfg, sc, 7).unwrap();
    let d = TunnelConfig::default();
    for k in 0..frames {
        let t = 0.5 * k as f64;
        let frame = sim.lidar_frame(t);
        let f = range_filter(&frame.points, d.max_range).unwrap();
        let g = voxel_grid(&f.points, d.voxel_leaf).unwrap();
        let want = reference::voxel_centroids(&f.points, d.voxel_leaf);
        assert_eq!(g.len(), want.len(), "t {t}: voxels");
        for (v, (idx, c, n)) in want.iter().enumerate() {
            assert_eq!(
                (g.indices[v], g.centroids[v], g.counts[v]),
                (*idx, *c, *n),
                "t {t}"
            );
        }
        let cl = dbscan(&g.centroids, &d.dbscan).unwrap();
        let r = reference::dbscan(&g.centroids, &d.dbscan);
        assert_eq!(cl.labels(), r.labels(), "t {t}: labels");
        assert_eq!(cl.core(), r.core(), "t {t}: core flags");
        let ids = |l: i32| -> Vec<[f32; 3]> {
            (0..g.len())
                .filter(|&v| cl.labels()[v] == l)
                .map(|v| g.centroids[v])
                .collect()
        };
        let (tunnel, bucket) = (ids(0), ids(1));
        let pair = lhd_pointcloud::closest_pair(&bucket, &tunnel);
        let brute = reference::closest_pair(&bucket, &tunnel);
        match (pair, brute) {
            (Some(p), Some((dist, i, j))) => {
                assert_eq!(p.distance, dist, "t {t}: closest pair distance");
                assert_eq!(
                    lhd_pointcloud::dist2(&bucket[i], &tunnel[j]),
                    lhd_pointcloud::dist2(&p.query, &p.target)
                );
            }
            (None, None) => {}
            (p, b) => panic!("t {t}: {p:?} vs {b:?}"),
        }
        eprintln!(
            "t {t:4.1}: {} in range, {} voxels, {} clusters: voxel grid, DBSCAN and closest pair equal the references",
            f.points.len(),
            g.len(),
            cl.num_clusters()
        );
    }
}

fn main() {
    if let Some(k) = std::env::var("DETECTOR_CHECK")
        .ok()
        .and_then(|s| s.parse().ok())
    {
        check(k);
        return;
    }
    if let Some(n) = std::env::var("DETECTOR_REPEAT")
        .ok()
        .and_then(|s| s.parse().ok())
    {
        repeat(n);
        return;
    }
    benches();
    Criterion::default().configure_from_args().final_summary();
}
