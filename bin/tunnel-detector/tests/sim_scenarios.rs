//! The detector on the simulator's frames (crate `lhd-sim`, `config/sim.toml`, the shipped
//! scenarios), through the program's own path (the simulated publishers' messages, delayed as on
//! the bus, into the detector's driver and session with the shipped `config/tunnel-detector.toml`),
//! judged frame by frame against the simulator's exact truth, in both segmentation modes: the
//! paper's three wall scenarios and the near-contact pass.

use std::path::Path;

use lhd_app::detectors::{DetectorConfig, TunnelDriver, TunnelFile, load_detector};
use lhd_detection::State;
use lhd_detection::tunnel::{TunnelConfig, TunnelResult};
use lhd_sim::{Scenario, ScenarioFile, SimConfig, Simulation, Timeline};
use lhd_sim_wire::{Feed, Streams, Transport};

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
fn run(scenario: &str) -> Vec<Row> {
    run_with(scenario, read("sim.toml"), &[])
}

fn driver(sets: &[String]) -> TunnelDriver {
    let cfg: DetectorConfig<TunnelFile> =
        load_detector(&config_dir().join("tunnel-detector.toml"), sets, None).unwrap();
    TunnelDriver::new(&cfg.file, &cfg.machine).unwrap()
}

/// [`run`] with the simulator's configuration and `--set` overrides of the detector's files.
fn run_with(scenario: &str, cfg: SimConfig, sets: &[String]) -> Vec<Row> {
    let file: ScenarioFile = read(&format!("scenarios/{scenario}.toml"));
    let sc = Scenario::new(file, cfg.scene.truck_pose).unwrap();
    let sim = Simulation::new(cfg, sc, 7).unwrap();
    let mut paper_sets = sets.to_vec();
    paper_sets.push("tunnel.mode=paper".into());
    let mut paper = driver(&paper_sets);
    let mut kin = driver(sets);
    let tl = Timeline::new(1_700_000_000_000_000, sim.duration(), false);
    let streams = Streams {
        clouds: true,
        cloud_window: None,
        angles: true,
        poses: false,
        truth: false,
    };
    let transport = Transport {
        lidar_delay: 0.002,
        angle_delay: 0.0002,
        ..Transport::ideal()
    };
    let (mut p_out, mut k_out) = (Vec::new(), Vec::new());
    for ev in Feed::new(&sim, tl, streams, transport, 100_000).unwrap() {
        p_out.extend(paper.message(ev.channel, &ev.data, ev.arrival));
        k_out.extend(kin.message(ev.channel, &ev.data, ev.arrival));
    }
    k_out.extend(kin.flush(tl.start_utime + tl.duration_us + 10_000));
    assert_eq!(
        p_out.len(),
        k_out.len(),
        "one verdict per frame in each mode"
    );
    p_out
        .into_iter()
        .zip(k_out)
        .map(|(p, k)| {
            assert_eq!(p.verdict.source_utime, k.verdict.source_utime);
            let t = tl.scenario_time(p.verdict.source_utime);
            let tt = sim.truth(t).tunnel;
            (t, tt.distance, tt.part, p.verdict.result, k.verdict.result)
        })
        .collect()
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

/// The kinematic mode on a wall scenario: no miss, false alarms only near the threshold and at
/// most `max_false_alarms` of the frames.
fn assert_kinematic_judges_the_wall(name: &str, rows: &[Row], max_false_alarms: usize) {
    let (miss, fa) = misses_and_false_alarms(rows, |r| &r.4);
    eprintln!("{name}: kinematic misses at {miss:?}, false alarms at {fa:?}");
    assert!(
        miss.is_empty(),
        "{name}: kinematic mode missed at t = {miss:?}"
    );
    // The wall beside the bucket is hidden from the LiDAR, and the rock continued into that
    // shadow is read conservatively (its margin grows with the wall's roughness and how far it
    // is carried): of the 201 frames (truth 0.22 m beside the wall) 36 of wall_left, 57 of
    // wall_right and 33 of wall_left with the tilted mount go to COLLISION (2026-12-21, through
    // the driver), never where the truth is 0.1 m or more above the threshold. The bounds are
    // those counts and 10 % more: a change that raises the false alarms fails here.
    let th = lhd_detection::Thresholds::default();
    let far: Vec<f64> = rows
        .iter()
        .filter(|r| fa.contains(&r.0) && r.1 >= th.collision + 0.1)
        .map(|r| r.0)
        .collect();
    assert!(
        far.is_empty(),
        "{name}: kinematic false alarms 0.1 m or more above the threshold at t = {far:?}"
    );
    assert!(
        fa.len() <= max_false_alarms,
        "{name}: {} kinematic false alarms (at most {max_false_alarms}) at t = {fa:?}",
        fa.len()
    );
}

#[test]
fn paper_scenarios_one_and_three_walls_are_judged_frame_by_frame() {
    // (scenario, most kinematic false alarms, paper misses measured on 2026-12-21).
    for (name, max_fa, paper_misses) in [("wall_left", 40, 8), ("wall_right", 63, 15)] {
        let rows = run(name);
        assert_eq!(rows.len(), 201, "{name}: every frame of the 20 s scenario");
        report(name, &rows);
        assert_kinematic_judges_the_wall(name, &rows, max_fa);
        // The paper's segmentation misses where the bucket, raised beside the wall, merges
        // into the wall's cluster: on these very frames, by this many (within two).
        let (miss, fa) = misses_and_false_alarms(&rows, |r| &r.3);
        eprintln!("{name}: paper misses at {miss:?}, false alarms at {fa:?}");
        assert!(
            miss.len().abs_diff(paper_misses) <= 2,
            "{name}: the paper mode missed {} frames (measured {paper_misses}) at t = {miss:?}",
            miss.len()
        );
        assert!(
            miss.iter().all(|t| (9.5..14.5).contains(t)),
            "{name}: {miss:?}"
        );
    }
}

#[test]
fn paper_scenario_two_centre_is_judged_where_the_nearest_surface_is_visible() {
    let rows = run("wall_centre");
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
    let rows = run("near_contact");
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
    let sets = vec![format!("machine.lidars.0.rpy={rpy:?}")];
    let machine =
        load_detector::<TunnelFile>(&config_dir().join("tunnel-detector.toml"), &sets, None)
            .unwrap()
            .machine;
    assert_eq!(machine.lidars[0].rpy, rpy);
    assert_eq!(machine.lidars[0].position, cfg.lidar.position);

    // The transforms themselves.
    let sim_mount = lhd_sim::lidar::Lidar::new(&cfg.lidar).mount();
    let model_mount = machine.lidars[0].t_bl().unwrap();
    assert!(
        (sim_mount.to_homogeneous() - model_mount.to_homogeneous()).amax() < 1e-12,
        "simulator {sim_mount} vs machine model {model_mount}"
    );
    // Positive pitch tips the optical axis down in both.
    assert!((sim_mount.rotation * nalgebra::Vector3::x()).z < -0.1);

    // And the detector on the frames: the bucket is seen every frame, no alarm is missed.
    let rows = run_with("wall_left", cfg, &sets);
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
    assert_kinematic_judges_the_wall("wall_left, tilted mount", &rows, 37);
}
