//! Speed of one default LiDAR frame (115,200 rays), of its noise-free ranges by the grid caster
//! and by one BVH walk per ray, and of the ground truth.
use criterion::{Criterion, criterion_group, criterion_main};
use lhd_sim::lidar::Lidar;
use lhd_sim::{Scenario, ScenarioFile, SimConfig, Simulation};
use rayon::prelude::*;

fn sim() -> Simulation {
    let config: SimConfig = toml::from_str(include_str!("../../../config/sim.toml")).unwrap();
    let file: ScenarioFile =
        toml::from_str(include_str!("../../../config/scenarios/truck_loading.toml")).unwrap();
    let scenario = Scenario::new(file, config.scene.truck_pose).unwrap();
    Simulation::new(config, scenario, 1).unwrap()
}

fn bench(c: &mut Criterion) {
    let s = sim();
    let mut g = c.benchmark_group("sim");
    g.sample_size(20);
    let mut t = 0.0;
    g.bench_function("lidar_frame_default", |b| {
        b.iter(|| {
            t = (t + 0.1) % s.duration();
            s.lidar_frame(t)
        })
    });
    // The same noise-free ranges two ways: the scan's grid caster, and one parry-BVH walk per
    // ray (the caster scans used before), both in parallel.
    g.bench_function("exact_ranges_grid", |b| b.iter(|| s.lidar_exact(14.0)));
    g.bench_function("exact_ranges_per_ray_bvh", |b| {
        let w = s.world_at(14.0);
        let targets = s.lidar_targets(&w);
        let prepared = Lidar::prepare(&targets);
        let wl = s.lidar_in_world(14.0);
        b.iter(|| {
            s.lidar()
                .directions()
                .par_iter()
                .map(|d| s.lidar().cast_exact(&wl, d, &prepared))
                .collect::<Vec<_>>()
        })
    });
    g.bench_function("truth", |b| b.iter(|| s.truth(12.0)));
    g.bench_function("inclinations", |b| b.iter(|| s.inclinations(12.0)));
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
