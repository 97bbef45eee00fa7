//! The detector on the simulator's frames (crate `lhd-sim`, `config/sim.toml`, the shipped
//! scenarios), judged frame by frame against the simulator's exact truth, in both segmentation
//! modes: the paper's three wall scenarios and the near-contact pass.

use std::path::Path;

use lhd_detection::State;
use lhd_detection::tunnel::{
    BucketPose, MachineModel, Mode, TunnelConfig, TunnelDetector, TunnelResult,
};
use lhd_kinematics::{Inclinations, MachineConfig};
use lhd_sim::{Scenario, ScenarioFile, SimConfig, Simulation};

fn config_dir() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../config"))
}

fn read<T: serde::de::DeserializeOwned>(name: &str) -> T {
    let p = config_dir().join(name);
    toml::from_str(&std::fs::read_to_string(&p).unwrap())
        .unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

type Row = (f64, f64, String, TunnelResult, TunnelResult);

/// Per frame: (t, truth clearance, nearest part, paper result, kinematic result), with the
/// shipped configuration.
fn run(scenario: &str, every: usize) -> Vec<Row> {
    run_with(scenario, every, read("sim.toml"), read("machine.toml"))
}

/// [`run`] with the simulator's and the machine model's configuration given.
fn run_with(scenario: &str, every: usize, cfg: SimConfig, machine: MachineConfig) -> Vec<Row> {
    let file: ScenarioFile = read(&format!("scenarios/{scenario}.toml"));
    let sc = Scenario::new(file, cfg.scene.truck_pose).unwrap();
    let sim = Simulation::new(cfg, sc, 7).unwrap();
    let model = MachineModel::from_config(&machine).unwrap();
    let paper = TunnelDetector::new(TunnelConfig {
        mode: Mode::Paper,
        ..TunnelConfig::default()
    })
    .unwrap();
    let kin = TunnelDetector::new(TunnelConfig::default()).unwrap();
    let period = sim.lidar_period();
    let n = (sim.duration() / period).floor() as usize;
    let mut out = Vec::new();
    for k in (0..=n).step_by(every) {
        let t = k as f64 * period;
        let frame = sim.lidar_frame(t);
        let tt = sim.truth(t).tunnel;
        let truth = tt.distance;
        let s = sim.inclinations(t);
        let incl = Inclinations {
            boom: s.boom,
            bucket: s.bucket,
            chassis_pitch: s.pitch,
            chassis_roll: s.roll,
        };
        let p = paper.judge(&frame.points, BucketPose::NotUsed);
        let prediction = model.predict(&incl).unwrap();
        let q = kin.judge(&frame.points, BucketPose::Predicted(&prediction));
        out.push((t, truth, tt.part, p, q));
    }
    out
}

/// The state the truth calls for, or `None` within `tol` of a threshold (either side is right).
fn expected(truth: f64, tol: f64) -> Option<State> {
    let th = lhd_detection::Thresholds::default();
    if (truth - th.collision).abs() < tol || (truth - th.warning).abs() < tol {
        None
    } else {
        Some(th.classify(truth))
    }
}

fn report(name: &str, rows: &[Row]) {
    for (t, truth, part, p, q) in rows {
        eprintln!(
            "{name} t={t:5.1} truth {truth:6.3} {part:10} | paper {:9} {:6.3} sizes {:?} | kinematic {:9} {:6.3} (obs {:6.3} model {:6.3} hidden {:6.3}) bucket {} {:?}",
            p.state.name(),
            p.clearance,
            p.counts.largest,
            q.state.name(),
            q.clearance,
            q.observed_clearance,
            q.model_clearance,
            q.hidden.map_or(f64::NAN, |h| h.clearance),
            q.counts.bucket,
            q.fault
        );
    }
}

fn severity(s: State) -> u8 {
    match s {
        State::Clear => 0,
        State::Warning => 1,
        State::Collision => 2,
        State::Fault => 3,
    }
}

/// Frames where `r` says less than the truth calls for (a miss), and more (a false alarm).
fn misses_and_false_alarms(
    rows: &[Row],
    pick: impl Fn(&Row) -> &TunnelResult,
) -> (Vec<f64>, Vec<f64>) {
    let (mut miss, mut false_alarm) = (Vec::new(), Vec::new());
    for row in rows {
        if let Some(want) = expected(row.1, 0.04) {
            let got = pick(row).state;
            if severity(got) < severity(want) {
                miss.push(row.0);
            } else if severity(got) > severity(want) {
                false_alarm.push(row.0);
            }
        }
    }
    (miss, false_alarm)
}

/// The kinematic mode on a wall scenario: no miss, and false alarms only near the threshold.
fn assert_kinematic_judges_the_wall(name: &str, rows: &[Row]) {
    let (miss, fa) = misses_and_false_alarms(rows, |r| &r.4);
    eprintln!("{name}: kinematic misses at {miss:?}, false alarms at {fa:?}");
    assert!(
        miss.is_empty(),
        "{name}: kinematic mode missed at t = {miss:?}"
    );
    // The wall beside the bucket is hidden from the LiDAR, and the rock continued into that
    // shadow is read conservatively (its margin grows with the wall's roughness and how far it
    // is carried): some of the 41 judged frames (truth 0.22 m) go to COLLISION (6 of wall_left,
    // 11 of wall_right, 7 of wall_left with the tilted mount, on 2026-12-21), but never where
    // the truth is 0.1 m or more above the threshold. lhd-eval measures the false-alarm rate over the whole suite.
    let th = lhd_detection::Thresholds::default();
    let far: Vec<f64> = rows
        .iter()
        .filter(|r| fa.contains(&r.0) && r.1 >= th.collision + 0.1)
        .map(|r| r.0)
        .collect();
    assert!(
        far.is_empty() && fa.len() <= rows.len() / 2,
        "{name}: kinematic false alarms at t = {fa:?}, 0.1 m or more above the threshold at {far:?}"
    );
}

#[test]
fn paper_scenarios_one_and_three_walls_are_judged_frame_by_frame() {
    for name in ["wall_left", "wall_right"] {
        let rows = run(name, 5);
        report(name, &rows);
        assert_kinematic_judges_the_wall(name, &rows);
        let (miss, fa) = misses_and_false_alarms(&rows, |r| &r.3);
        eprintln!("{name}: paper misses at {miss:?}, false alarms at {fa:?}");
    }
}

#[test]
fn paper_scenario_two_centre_is_judged_where_the_nearest_surface_is_visible() {
    let rows = run("wall_centre", 5);
    report("wall_centre", &rows);
    // With the boom down (t < 2 s, t > 18 s) the nearest surface is the floor under the bucket,
    // hidden from the LiDAR by the bucket: the paper's mode cannot see it. Judged here: the
    // frames whose nearest part is the roof or a wall.
    let visible: Vec<_> = rows.iter().filter(|r| r.2 != "floor").cloned().collect();
    assert!(visible.len() > 20);
    let (miss, fa) = misses_and_false_alarms(&visible, |r| &r.4);
    assert!(
        miss.is_empty() && fa.is_empty(),
        "kinematic misses {miss:?} false alarms {fa:?}"
    );
}

#[test]
fn near_contact_shows_the_paper_modes_failure_and_the_kinematic_modes_alarm() {
    let rows = run("near_contact", 2);
    report("near_contact", &rows);
    let close: Vec<_> = rows.iter().filter(|r| r.1 < 0.1).collect();
    assert!(close.len() >= 4);
    for (t, truth, _, paper, kin) in close.iter().map(|r| (r.0, r.1, &r.2, &r.3, &r.4)) {
        // The paper's segmentation measures from the wrong segment: never an alarm here.
        assert_ne!(paper.state, State::Collision, "t={t}");
        // The kinematic mode measures from the predicted bucket: always closer to the truth.
        assert!(
            kin.clearance < paper.clearance - 0.1,
            "t={t}: {} vs {}",
            kin.clearance,
            paper.clearance
        );
        // The rock beside the bucket's front corner is hidden behind the bucket; the surface
        // continued into that shadow (minus its margin) raises the alarm on every such frame,
        // without reading the wall much closer than it is.
        assert_eq!(kin.state, State::Collision, "t={t}: {}", kin.clearance);
        // Not much closer than the truth minus the margins the continuation declares.
        let sh = TunnelConfig::default().shadow;
        let allowance = kin.hidden.map_or(0.0, |h| {
            h.rms * sh.rms_factor + sh.roughness_allowance(h.roughness, h.carried)
        });
        assert!(
            kin.clearance >= truth - sh.margin - allowance - 0.03,
            "t={t}: {} below truth {truth} (allowance {allowance})",
            kin.clearance
        );
    }
    // At the closest approach the kinematic mode raises COLLISION.
    let closest = rows.iter().min_by(|a, b| a.1.total_cmp(&b.1)).unwrap();
    assert_eq!(
        closest.4.state,
        State::Collision,
        "t={}: {}",
        closest.0,
        closest.4.clearance
    );
}

/// A LiDAR mounted tilted (pitched down, rolled and yawed a little), written with the same
/// `[roll, pitch, yaw]` in `sim.toml` and `machine.toml`, is the same mount to the simulator and
/// to the detector's machine model: the kinematic mode finds the bucket where the sensor sees it.
#[test]
fn a_tilted_lidar_mount_means_the_same_to_the_simulator_and_the_machine_model() {
    let rpy = [0.04, 0.15, -0.06];
    let mut cfg: SimConfig = read("sim.toml");
    cfg.lidar.rpy = rpy;
    let mut machine: MachineConfig = read("machine.toml");
    machine.lidar_mount.rpy = rpy;
    assert_eq!(machine.lidar_mount.position, cfg.lidar.position);

    // The transforms themselves.
    let sim_mount = lhd_sim::lidar::Lidar::new(&cfg.lidar).mount();
    let model_mount = machine.lidar_mount.t_bl().unwrap();
    assert!(
        (sim_mount.to_homogeneous() - model_mount.to_homogeneous()).amax() < 1e-12,
        "simulator {sim_mount} vs machine model {model_mount}"
    );
    // Positive pitch tips the optical axis down in both.
    assert!((sim_mount.rotation * nalgebra::Vector3::x()).z < -0.1);

    // And the detector on the frames: the bucket is seen every frame, no alarm is missed.
    let rows = run_with("wall_left", 5, cfg, machine);
    report("wall_left tilted", &rows);
    for r in &rows {
        assert!(
            r.4.counts.bucket > 0 && r.4.state != State::Fault,
            "t={}: kinematic {} bucket points {} ({:?})",
            r.0,
            r.4.state.name(),
            r.4.counts.bucket,
            r.4.fault
        );
    }
    assert_kinematic_judges_the_wall("wall_left, tilted mount", &rows);
}
