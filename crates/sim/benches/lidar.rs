//! Speed of one default LiDAR frame (115,200 rays), of realistic frames (several factors of
//! issue 16 on), of noise-free ranges by the footprint caster and by one BVH walk per ray (for
//! the grid, a multi-beam and the rosette pattern), and of the ground truth.
//! `cargo bench -p lhd-sim --bench lidar`; `LIDAR_BENCH_ONLY=realistic` runs the groups whose
//! name contains it.
use criterion::{Criterion, criterion_group, criterion_main};
use lhd_sim::config::{Caster, MultiBeamConfig, PatternKind, ReturnMode, RosetteConfig};
use lhd_sim::lidar::Lidar;
use lhd_sim::{Scenario, ScenarioFile, SimConfig, Simulation};
use rayon::prelude::*;

fn config() -> SimConfig {
    toml::from_str(include_str!("../../../config/sim.toml")).unwrap()
}

fn sim_with(config: SimConfig) -> Simulation {
    let file: ScenarioFile =
        toml::from_str(include_str!("../../../config/scenarios/truck_loading.toml")).unwrap();
    let scenario = Scenario::new(file, config.scene.truck_pose).unwrap();
    Simulation::new(config, scenario, 1).unwrap()
}

/// The default sensor with several factors on: blocky rock, rays firing over 0.1 s in 10 time
/// slices (motion distortion), 3 mrad beam divergence (edges cast again), dropout by range and
/// incidence, dual returns in dust.
fn realistic(mut c: SimConfig) -> SimConfig {
    let b = c.scene.blocky.as_mut().expect("[scene.blocky] in sim.toml");
    b.step_height = 0.15;
    b.facet_slope = 0.05;
    c.lidar.scan_time_s = 0.1;
    c.lidar.motion_slices = 10;
    c.lidar.beam_divergence_mrad = 3.0;
    c.lidar.dropout_range_50 = 40.0;
    c.lidar.return_mode = ReturnMode::Dual;
    c.lidar.dust_density = 0.02;
    c
}

fn multibeam(mut c: SimConfig, caster: Caster) -> SimConfig {
    c.lidar.pattern = PatternKind::Multibeam;
    c.lidar.multibeam = Some(MultiBeamConfig {
        preset: Some("ouster-os1-32".into()),
        ..Default::default()
    });
    c.lidar.azimuth_fov_deg = 360.0;
    c.lidar.caster = caster;
    c
}

fn rosette(mut c: SimConfig) -> SimConfig {
    c.lidar.pattern = PatternKind::Rosette;
    c.lidar.rosette = Some(RosetteConfig {
        points: 20_000,
        radius_deg: 35.0,
        rotor_hz: [110.0, -77.3],
    });
    c
}

fn two_lidars(mut c: SimConfig) -> SimConfig {
    c.lidars.push(
        toml::from_str(
            "id = \"left\"\nchannel = \"LIDAR_POINTS_LEFT\"\nposition = [0.4, 1.4, 2.1]\nrpy = [0.0, 0.25, 0.35]\nazimuth_resolution_deg = 0.5\nelevation_resolution_deg = 0.5",
        )
        .unwrap(),
    );
    c
}

fn bench(c: &mut Criterion) {
    let only = std::env::var("LIDAR_BENCH_ONLY").unwrap_or_default();
    let mut g = c.benchmark_group("sim");
    g.sample_size(20);
    let frames: Vec<(&str, SimConfig)> = vec![
        ("lidar_frame_default", config()),
        ("lidar_frame_realistic", realistic(config())),
        (
            "lidar_frame_realistic_multibeam",
            realistic(multibeam(config(), Caster::Auto)),
        ),
        (
            "lidar_frame_realistic_rosette",
            realistic(rosette(config())),
        ),
        (
            "lidar_frames_realistic_two_lidars",
            realistic(two_lidars(config())),
        ),
    ];
    for (name, cfg) in frames {
        if !name.contains(only.as_str()) {
            continue;
        }
        let s = sim_with(cfg);
        let mut t = 0.0;
        g.bench_function(name, |b| {
            b.iter(|| {
                t = (t + 0.1) % s.duration();
                s.lidar_frames(t)
            })
        });
    }
    // The same noise-free ranges two ways: the scan's footprint caster, and one parry-BVH walk
    // per ray (the caster scans used before), both in parallel.
    let casts: Vec<(&str, Option<SimConfig>)> = vec![
        ("exact_ranges_grid", Some(config())),
        ("exact_ranges_per_ray_bvh", None),
        (
            "exact_ranges_multibeam_grid",
            Some(multibeam(config(), Caster::Grid)),
        ),
        (
            "exact_ranges_multibeam_bvh",
            Some(multibeam(config(), Caster::Bvh)),
        ),
        ("exact_ranges_rosette_bvh", Some(rosette(config()))),
    ];
    let default = sim_with(config());
    for (name, cfg) in casts {
        if !name.contains(only.as_str()) {
            continue;
        }
        match cfg {
            Some(cfg) => {
                let s = sim_with(cfg);
                g.bench_function(name, |b| b.iter(|| s.lidar_exact(14.0)));
            }
            None => {
                let s = &default;
                g.bench_function(name, |b| {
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
            }
        }
    }
    if "truth".contains(only.as_str()) || only.is_empty() {
        g.bench_function("truth", |b| b.iter(|| default.truth(12.0)));
    }
    if "inclinations".contains(only.as_str()) || only.is_empty() {
        g.bench_function("inclinations", |b| b.iter(|| default.inclinations(12.0)));
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
