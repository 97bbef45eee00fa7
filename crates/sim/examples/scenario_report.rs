//! Prints the ground truth of a scenario over time (and one frame's timing): a tool for tuning
//! scenario files. `cargo run -p lhd-sim --release --example scenario_report -- FILE [STEP]`
use std::time::Instant;

use lhd_sim::{Scenario, ScenarioFile, SimConfig, Simulation};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let path = args.get(1).expect("usage: scenario_report FILE [STEP]");
    let step: f64 = args.get(2).map(|s| s.parse().expect("STEP")).unwrap_or(0.5);
    let config: SimConfig =
        toml::from_str(&std::fs::read_to_string("config/sim.toml").expect("config/sim.toml"))
            .expect("config");
    let file: ScenarioFile =
        toml::from_str(&std::fs::read_to_string(path).expect("scenario")).expect("scenario");
    let t0 = Instant::now();
    let sim = Simulation::new(
        config.clone(),
        Scenario::new(file, config.scene.truck_pose).expect("scenario"),
        1,
    )
    .expect("sim");
    println!("build {:?}, {:?}", t0.elapsed(), sim.scene());
    let mut t = 0.0;
    let (mut min_tun, mut min_truck) = (f64::INFINITY, f64::INFINITY);
    while t <= sim.duration() + 1e-9 {
        let tr = sim.truth(t);
        let f0 = Instant::now();
        let f = sim.lidar_frame(t);
        let ft = f0.elapsed();
        let bucket = f
            .hits
            .iter()
            .filter(|h| **h == lhd_sim::Hit::Bucket)
            .count();
        let m = tr.machine;
        println!(
            "t {t:5.1} x {:6.2} y {:5.2} yaw {:5.2} q1 {:5.2} q2 {:5.2} tip_w ({:6.2},{:5.2},{:5.2}) tunnel {:7.3} {:10} truck {:7.3} {:10} | pts {} bucket {} {:?}",
            m.x,
            m.y,
            m.yaw,
            m.q1,
            m.q2,
            tr.tooth_tip_world.x,
            tr.tooth_tip_world.y,
            tr.tooth_tip_world.z,
            tr.tunnel.distance,
            tr.tunnel.part,
            tr.truck_clearance.distance,
            tr.truck_clearance.part,
            f.points.len(),
            bucket,
            ft
        );
        min_tun = min_tun.min(tr.tunnel.distance);
        min_truck = min_truck.min(tr.truck_clearance.distance);
        t += step;
    }
    println!("min tunnel {min_tun:.3} min truck {min_truck:.3}");
}
