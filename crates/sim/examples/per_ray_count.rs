//! Noise-free ranges of N default scans, one parry-BVH walk per ray on this thread (instruction
//! counts under callgrind: run with N = 1 and N = 3 and take the difference).
use lhd_sim::lidar::Lidar;
use lhd_sim::{Scenario, ScenarioFile, SimConfig, Simulation};

fn main() {
    let n: usize = std::env::args().nth(1).map_or(1, |s| s.parse().expect("N"));
    let config: SimConfig =
        toml::from_str(&std::fs::read_to_string("config/sim.toml").expect("config")).expect("c");
    let file: ScenarioFile =
        toml::from_str(&std::fs::read_to_string("config/scenarios/truck_loading.toml").expect("s"))
            .expect("s");
    let sc = Scenario::new(file, config.scene.truck_pose).expect("s");
    let sim = Simulation::new(config, sc, 1).expect("sim");
    let mut hits = 0;
    for k in 0..n {
        let t = k as f64 * 0.7;
        let w = sim.world_at(t);
        let targets = sim.lidar_targets(&w);
        let prepared = Lidar::prepare(&targets);
        let wl = sim.lidar_in_world(t);
        for d in sim.lidar().directions().iter() {
            hits += sim.lidar().cast_exact(&wl, d, &prepared).is_some() as usize;
        }
    }
    println!("{hits} hits");
}
