//! Speed of one default LiDAR frame (115,200 rays) and of the ground truth.
use criterion::{Criterion, criterion_group, criterion_main};
use lhd_sim::{Scenario, ScenarioFile, SimConfig, Simulation};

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
    g.bench_function("truth", |b| b.iter(|| s.truth(12.0)));
    g.bench_function("inclinations", |b| b.iter(|| s.inclinations(12.0)));
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
