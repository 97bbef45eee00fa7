//! `TRUCK_POSE` carries what the truck's pose source says (`[truck_pose_source]`: bias, noise,
//! delay, stamp), not the simulator's true pose.

use std::path::Path;

use lhd_sim::{Scenario, ScenarioFile, SimConfig, Simulation};
use lhd_sim_wire::messages;

const START: i64 = 1_700_000_000_000_000;

fn simulation(source: &str) -> Simulation {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/sim.toml");
    let text = std::fs::read_to_string(&p).expect("config/sim.toml");
    let mut table: toml::Table = toml::from_str(&text).expect("config/sim.toml is TOML");
    table.insert(
        "truck_pose_source".into(),
        toml::Value::Table(toml::from_str(source).expect("a [truck_pose_source] table")),
    );
    let cfg: SimConfig = table.try_into().expect("a valid simulator configuration");
    let file: ScenarioFile = toml::from_str(
        "name = \"short\"\n[[keyframes]]\nt = 0.0\nx = -1.0\n[[keyframes]]\nt = 1.0\nx = 0.0\n",
    )
    .expect("scenario");
    let sc = Scenario::new(file, cfg.scene.truck_pose).expect("scenario");
    Simulation::new(cfg, sc, 5).expect("simulation")
}

#[test]
fn an_exact_source_publishes_the_true_pose_at_its_stamp() {
    let sim = simulation("delay_s = 0.0");
    let m = messages::truck_pose(&sim, 0.5, START + 500_000, 3);
    let truth = sim.truck_in_world(0.5);
    let p = truth.translation.vector;
    assert_eq!(m.position, [p.x, p.y, p.z]);
    assert_eq!(m.utime, START + 500_000);
    assert_eq!(m.seq, 3);
}

#[test]
fn a_biased_late_source_publishes_its_error_and_its_stamp() {
    let sim = simulation("delay_s = 0.1\nstamp = \"measured\"\nposition_bias = [0.05, -0.02, 0.0]");
    let m = messages::truck_pose(&sim, 0.5, START + 500_000, 0);
    let est = sim.truck_pose_estimate(0.5);
    let e = est.in_world.translation.vector;
    assert_eq!(m.position, [e.x, e.y, e.z]);
    let truth = sim.truck_in_world(0.4).translation.vector;
    let off = (e - truth).norm();
    assert!(
        (off - 0.05_f64.hypot(0.02)).abs() < 1e-9,
        "the bias, in the truck's frame: {off}"
    );
    assert_eq!(m.utime, START + 400_000, "stamped when it was measured");

    let hidden = simulation("delay_s = 0.1\nstamp = \"published\"");
    let m = messages::truck_pose(&hidden, 0.5, START + 500_000, 0);
    assert_eq!(
        m.utime,
        START + 500_000,
        "a hidden delay: stamped when published"
    );
}

#[test]
fn a_noisy_source_differs_from_sample_to_sample() {
    let sim = simulation("position_noise = 0.05");
    let a = messages::truck_pose(&sim, 0.5, START + 500_000, 0);
    let b = messages::truck_pose(&sim, 0.6, START + 600_000, 1);
    let truth = sim.truck_in_world(0.5).translation.vector;
    assert_ne!(a.position, [truth.x, truth.y, truth.z]);
    assert_ne!(a.position, b.position);
}
