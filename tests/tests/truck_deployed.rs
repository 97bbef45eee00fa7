//! The truck detector as deployed, scored against the simulator's truth at every sample: the
//! angle publisher's log (`--out`: inclinometers, the LHD's pose, the truck's pose in the world)
//! judged by `truck-detector --log`. Before the truck pose was given in the world frame with the
//! LHD's own pose, the program judged a 10 Hz truck pose expressed in a base frame that moves:
//! on `truck_lower_onto_walls` 14 of 294 truth-alarm samples read WARNING (true 0.140-0.148 m,
//! read 0.155-0.157 m), while the evaluation, handing the detector a fresh pose every sample,
//! said none were missed.

mod log_util;

use std::path::Path;
use std::process::Command;

use lhd_sim::{Scenario, ScenarioFile, SimConfig, Simulation, Timeline};
use log_util::*;

const START: i64 = 1_700_000_000_000_000;

fn config_dir() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../config")
}

/// (truth-alarm samples, missed, FAULT) of the deployed truck detector on `scenario`.
fn deployed(scenario: &str) -> (usize, usize, usize, Vec<String>) {
    let dir = tempdir();
    let log = file_in(&dir, "angles.lcm");
    let scen = config_dir().join(format!("scenarios/{scenario}.toml"));
    let out = Command::new(lhd_system_tests::bin("angle-publisher"))
        .arg("--scenario")
        .arg(&scen)
        .args(["--once", "--start-utime", &START.to_string(), "--out"])
        .arg(&log)
        .output()
        .unwrap();
    assert_success(&out, "angle-publisher --out");
    let out = Command::new(lhd_system_tests::bin("truck-detector"))
        .arg("--log")
        .arg(&log)
        .output()
        .unwrap();
    assert_success(&out, "truck-detector --log");
    let lines: Vec<serde_json::Value> = stdout(&out)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    // The truth at each sample's instant, from the same simulation the publisher ran (its
    // default seed, config/sim.toml).
    let read = |p: &Path| std::fs::read_to_string(p).unwrap();
    let cfg: SimConfig = toml::from_str(&read(&config_dir().join("sim.toml"))).unwrap();
    let seed = cfg.publishers.as_ref().unwrap().seed;
    let file: ScenarioFile = toml::from_str(&read(&scen)).unwrap();
    let sc = Scenario::new(file, cfg.scene.truck_pose).unwrap();
    let sim = Simulation::new(cfg, sc, seed).unwrap();
    let tl = Timeline::new(START, sim.duration(), false);
    let (mut alarms, mut missed, mut faults) = (0, 0, 0);
    let mut examples = Vec::new();
    for l in &lines {
        let stamp = l["source_utime"].as_i64().unwrap();
        let t = tl.scenario_time(stamp);
        let poses = sim.lhd_poses(t);
        let truth = lhd_sim::truth::truck_clearance(
            sim.lhd(),
            &poses.bucket,
            sim.truck(),
            &sim.truck_in_world(t),
        )
        .distance;
        let state = l["state"].as_str().unwrap();
        if state == "FAULT" {
            faults += 1;
        }
        if truth < 0.15 {
            alarms += 1;
            if state == "CLEAR" || state == "WARNING" {
                missed += 1;
                examples.push(format!("t={t:.2} true {truth:.3} read {}", l["clearance"]));
            }
        }
    }
    assert!(
        lines.len() as f64 >= sim.duration() * 50.0,
        "{} statuses",
        lines.len()
    );
    (alarms, missed, faults, examples)
}

#[test]
fn the_deployed_truck_detector_misses_nothing_on_the_truck_scenarios() {
    for scenario in ["truck_lower_onto_walls", "truck_loading"] {
        let (alarms, missed, faults, examples) = deployed(scenario);
        eprintln!("{scenario}: {alarms} truth-alarm samples, {missed} missed, {faults} FAULT");
        assert_eq!(missed, 0, "{scenario}: missed {examples:?}");
        // The poses come before the sample at every instant: not even a start-up FAULT.
        assert_eq!(faults, 0, "{scenario}");
        if scenario == "truck_lower_onto_walls" {
            assert!(alarms >= 290, "{scenario}: {alarms} truth alarms");
        }
    }
}
