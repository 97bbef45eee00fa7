//! Wall and CPU time of default scans (run under `/usr/bin/time` for the CPU share):
//! `cargo run -p lhd-sim --release --example frame_time -- [N]`
use lhd_sim::{Scenario, ScenarioFile, SimConfig, Simulation};

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .map(|s| s.parse().expect("N"))
        .unwrap_or(50);
    let config: SimConfig =
        toml::from_str(&std::fs::read_to_string("config/sim.toml").expect("config"))
            .expect("config");
    let file: ScenarioFile =
        toml::from_str(&std::fs::read_to_string("config/scenarios/truck_loading.toml").expect("s"))
            .expect("s");
    let sim = Simulation::new(
        config.clone(),
        Scenario::new(file, config.scene.truck_pose).expect("s"),
        1,
    )
    .expect("sim");
    let t0 = std::time::Instant::now();
    let mut pts = 0;
    for k in 0..n {
        pts += sim
            .lidar_frame(k as f64 * 0.7 % sim.duration())
            .points
            .len();
    }
    let el = t0.elapsed();
    println!(
        "{n} frames, {:.1} ms per frame (wall), {} points per frame",
        el.as_secs_f64() * 1e3 / n as f64,
        pts / n
    );
}
