//! The world's factors do what they say: blocky rock, shotcrete, bends, narrowing, pillars, pile
//! shapes, grade and cross-fall (the machine's attitude from the terrain), articulation, and the
//! world's truck against its nominal model.

use lhd_sim::config::{
    BendConfig, BlockyConfig, NarrowingConfig, PayloadConfig, PileShape, PillarConfig,
    ShotcreteConfig, TruckVariation,
};
use lhd_sim::scene::{Scene, TunnelPart};
use lhd_sim::{Scenario, ScenarioFile, SimConfig, SimError, Simulation};
use nalgebra::Point3;

fn config() -> SimConfig {
    toml::from_str(include_str!("../../../config/sim.toml")).expect("config/sim.toml")
}

fn sim_with(config: SimConfig, scenario: &str) -> Result<Simulation, SimError> {
    let file: ScenarioFile = toml::from_str(scenario).expect("scenario toml");
    let sc = Scenario::new(file, config.scene.truck_pose)?;
    Simulation::new(config, sc, 1)
}

const STILL: &str = "name = \"still\"\n[[keyframes]]\nt = 0.0\nx = 0.0\n[[keyframes]]\nt = 1.0\n";

/// Lateral offsets from the nominal wall of the left wall's vertices at height ~`z`, by x.
fn left_wall_profile(scene: &Scene, z: f64) -> Vec<(f64, f64)> {
    let c = scene.config();
    let mut v: Vec<(f64, f64)> = scene
        .tunnel
        .vertices()
        .iter()
        .filter(|p| p.y > 0.0 && (p.z - z).abs() < c.mesh_spacing / 2.0 && p.x > -15.0 && p.x < 1.0)
        .map(|p| (p.x, p.y - c.drift_width / 2.0))
        .collect();
    v.sort_by(|a, b| a.0.total_cmp(&b.0));
    v
}

#[test]
fn a_blocky_wall_has_steps_of_the_configured_height() {
    let mut c = config().scene;
    c.roughness = 0.0;
    c.mesh_spacing = 0.05;
    (c.x_min, c.x_max) = (-16.0, 2.0);
    c.blocky = Some(BlockyConfig {
        step_height: 0.15,
        block_size: 0.6,
        facet_slope: 0.0,
        roof: true,
    });
    let scene = Scene::new(&c).unwrap();
    let prof = left_wall_profile(&scene, 1.5);
    assert!(prof.len() > 250);
    let jumps: Vec<f64> = prof.windows(2).map(|w| (w[1].1 - w[0].1).abs()).collect();
    let steps: Vec<f64> = jumps.iter().copied().filter(|&j| j > 1e-9).collect();
    // Flat block faces between the steps, steps up to (and close to) 15 cm.
    assert!(
        steps.len() * 3 < jumps.len(),
        "{} of {}",
        steps.len(),
        jumps.len()
    );
    let max = steps.iter().copied().fold(0.0, f64::max);
    assert!((0.12..=0.15 + 1e-9).contains(&max), "largest step {max}");
    assert!(prof.iter().all(|p| p.1.abs() <= 0.075 + 1e-9));
    // Without blocks the same wall is flat.
    c.blocky = None;
    let flat = Scene::new(&c).unwrap();
    assert!(
        left_wall_profile(&flat, 1.5)
            .iter()
            .all(|p| p.1.abs() < 1e-9)
    );
}

#[test]
fn shotcrete_smooths_the_blocks_in_its_zone() {
    let mut c = config().scene;
    c.roughness = 0.1;
    c.blocky = Some(BlockyConfig {
        step_height: 0.2,
        block_size: 0.5,
        facet_slope: 0.1,
        roof: true,
    });
    c.shotcrete = Some(ShotcreteConfig {
        zones: vec![[-14.0, -6.0]],
        roughness: 0.01,
        blend: 0.5,
    });
    let scene = Scene::new(&c).unwrap();
    let prof = left_wall_profile(&scene, 1.5);
    let dev = |a: f64, b: f64| {
        prof.iter()
            .filter(|p| p.0 > a && p.0 < b)
            .map(|p| p.1.abs())
            .fold(0.0, f64::max)
    };
    assert!(
        dev(-13.0, -7.0) <= 0.01 + 1e-9,
        "sprayed {}",
        dev(-13.0, -7.0)
    );
    assert!(dev(-4.0, 0.5) > 0.1, "bare {}", dev(-4.0, 0.5));
}

#[test]
fn a_bend_carries_the_drift_along_its_centre_line() {
    let mut c = config().scene;
    c.bend = Some(BendConfig {
        start: 0.0,
        length: 10.0,
        curvature: 0.06,
    });
    let scene = Scene::new(&c).unwrap();
    let axis = scene.axis();
    let half = c.drift_width / 2.0;
    for s in [-5.0, 2.0, 6.0, 9.5, 12.0] {
        let free = axis.to_world(s, 0.0);
        let rock = axis.to_world(s, half + c.roughness + 0.3);
        assert!(
            scene.signed_distance_to_rock(&Point3::new(free.x, free.y, 1.5)) > 1.4,
            "s {s}"
        );
        assert!(
            scene.signed_distance_to_rock(&Point3::new(rock.x, rock.y, 1.5)) < -0.2,
            "s {s}"
        );
        let wall = axis.to_world(s, -half);
        assert_eq!(
            scene.classify(&Point3::new(wall.x, wall.y, 1.5)),
            TunnelPart::RightWall
        );
    }
    // After the bend the drift heads 0.6 rad to the left: a point straight along +x from the
    // bend's end is in the rock.
    let end = axis.to_world(10.0, 0.0);
    assert!(scene.signed_distance_to_rock(&Point3::new(end.x + 8.0, end.y, 1.5)) < 0.0);
}

#[test]
fn a_narrowing_brings_the_walls_in() {
    let mut c = config().scene;
    c.narrowing = Some(NarrowingConfig {
        start: 0.0,
        length: 4.0,
        width: 4.0,
        transition: 1.0,
    });
    let scene = Scene::new(&c).unwrap();
    assert!((scene.section(2.0).width - 4.0).abs() < 1e-12);
    assert!((scene.section(-3.0).width - c.drift_width).abs() < 1e-12);
    let p = Point3::new(2.0, 2.2, 1.5);
    assert!(scene.signed_distance_to_rock(&p) < -0.1);
    assert!(scene.signed_distance_to_rock(&Point3::new(-5.0, 2.2, 1.5)) > 0.1);
}

#[test]
fn a_pillar_is_rock_in_the_drift_and_classed_as_walls() {
    let mut c = config().scene;
    c.pillars = vec![PillarConfig {
        x: 20.0,
        y: 2.0,
        half_length: 1.0,
        half_width: 0.8,
        yaw: 0.3,
        roughness: 0.03,
    }];
    let scene = Scene::new(&c).unwrap();
    assert!(scene.signed_distance_to_rock(&Point3::new(20.0, 2.0, 2.0)) < -0.5);
    let d = scene.signed_distance_to_rock(&Point3::new(20.0, 0.0, 2.0));
    assert!((0.9..1.3).contains(&d), "{d}");
    assert_eq!(TunnelPart::Pillar.class(), lhd_sim::scene::Class::Walls);
}

#[test]
fn every_pile_shape_is_a_closed_solid_with_its_peak() {
    for shape in [
        PileShape::Mound,
        PileShape::Cone,
        PileShape::Ridge,
        PileShape::Plateau,
        PileShape::Face,
    ] {
        let mut c = config().scene;
        c.pile.shape = shape;
        c.pile.roughness = 0.0;
        let scene = Scene::new(&c).unwrap();
        let p = &c.pile;
        let top = scene
            .pile
            .vertices()
            .iter()
            .map(|v| v.z)
            .fold(f64::MIN, f64::max);
        assert!(
            (top - (p.height - 0.05)).abs() < 0.06,
            "{shape:?}: top {top}"
        );
        // Inside just under the peak's column, outside above it.
        let peak_x = if shape == PileShape::Face {
            p.x - p.half_length * 0.9
        } else {
            p.x
        };
        let inside = Point3::new(peak_x, p.y, 0.2);
        assert!(scene.signed_distance_to_pile(&inside) < 0.0, "{shape:?}");
        let above = Point3::new(peak_x, p.y, p.height + 0.5);
        assert!(scene.signed_distance_to_pile(&above) > 0.3, "{shape:?}");
    }
    // Several piles in one mesh.
    let mut c = config().scene;
    let mut second = c.pile.clone();
    second.x = 30.0;
    second.shape = PileShape::Cone;
    c.piles = vec![second];
    let scene = Scene::new(&c).unwrap();
    assert!(scene.signed_distance_to_pile(&Point3::new(30.0, 0.0, 0.3)) < 0.0);
    assert!(scene.signed_distance_to_pile(&Point3::new(c.pile.x, 0.0, 0.3)) < 0.0);
}

#[test]
fn a_grade_and_a_cross_fall_give_the_machine_and_the_truck_their_attitude() {
    let mut c = config();
    c.scene.grade = 0.08;
    c.scene.cross_fall = -0.03;
    for noise in [
        &mut c.inclinometers.chassis_pitch,
        &mut c.inclinometers.chassis_roll,
    ] {
        noise.noise_std = 0.0;
        noise.quantum = 0.0;
        noise.time_constant = 0.0;
    }
    let sim = sim_with(c, "name = \"g\"\n[[keyframes]]\nt = 0.0\nx = 5.0\ny = 0.4\n[[keyframes]]\nt = 2.0\nx = 7.0\nyaw = 0.5\n").unwrap();
    let m = sim.state_at(0.0);
    assert!((m.pitch - 0.08f64.atan()).abs() < 1e-9, "pitch {}", m.pitch);
    let b = -0.03 / (1.0f64 + 0.08 * 0.08 + 0.03 * 0.03).sqrt();
    assert!((m.roll - b.asin()).abs() < 1e-9, "roll {}", m.roll);
    assert!((m.z - (0.08 * 5.0 - 0.03 * 0.4)).abs() < 1e-12);
    // The inclinometers read the terrain's attitude.
    let s = sim.inclinations(0.0);
    assert!((s.pitch - m.pitch).abs() < 1e-12 && (s.roll - m.roll).abs() < 1e-12);
    // Turned 0.5 rad the machine climbs less and leans towards the slope.
    let m2 = sim.state_at(2.0);
    let g = (0.08 * 0.5f64.cos() - 0.03 * 0.5f64.sin()).atan();
    assert!((m2.pitch - g).abs() < 1e-9);
    // The truck stands on the floor too.
    let t = sim.truck_in_world(0.0);
    let tp = sim.config().scene.truck_pose;
    assert!((t.translation.vector.z - 0.08 * tp.x).abs() < 1e-9);
    // The floor is under the wheels: the base origin is on the terrain's plane.
    let base = sim.lhd_poses(0.0).base;
    let floor = sim
        .scene()
        .terrain()
        .height(base.translation.vector.x, base.translation.vector.y);
    assert!((base.translation.vector.z - floor).abs() < 1e-12);
}

#[test]
fn articulation_swings_the_front_frame_when_the_rear_frame_is_placed() {
    let text = |art: f64| {
        format!(
            "name = \"a\"\nduration = 1.0\npose_frame = \"rear\"\n[[keyframes]]\nt = 0.0\nx = 1.0\ny = 0.2\nyaw = 0.1\narticulation = {art}\n"
        )
    };
    let straight = sim_with(config(), &text(0.0)).unwrap();
    let bent = sim_with(config(), &text(0.35)).unwrap();
    let (a, b) = (straight.truth(0.0), bent.truth(0.0));
    let [jx, jy] = straight.lhd().config().joint();
    let joint = straight.lhd_poses(0.0).base * Point3::new(jx, jy, 0.0);
    // The tooth tip turned by 0.35 rad about the joint, at the same distance from it.
    let (ra, rb) = (a.tooth_tip_world - joint, b.tooth_tip_world - joint);
    assert!((ra.norm() - rb.norm()).abs() < 1e-9);
    let turn = rb.y.atan2(rb.x) - ra.y.atan2(ra.x);
    assert!((turn - 0.35).abs() < 1e-9, "turned {turn}");
    // The rear frame stayed where the keyframes put it.
    let rear = |s: &Simulation| s.lhd_poses(0.0).rear;
    assert!((rear(&straight).translation.vector - rear(&bent).translation.vector).norm() < 1e-12);
    // Placed by the front frame (the default), the same angle leaves the bucket where it was.
    let front = |art: f64| {
        sim_with(config(), &format!("name = \"f\"\nduration = 1.0\n[[keyframes]]\nt = 0.0\nx = 1.0\narticulation = {art}\n")).unwrap()
    };
    let (f0, f1) = (front(0.0), front(0.35));
    assert_eq!(f0.truth(0.0).tooth_tip_world, f1.truth(0.0).tooth_tip_world);
    assert!(
        (f0.lhd_poses(0.0).rear.translation.vector - f1.lhd_poses(0.0).rear.translation.vector)
            .norm()
            > 0.1
    );
}

#[test]
fn the_world_truck_differs_from_the_nominal_by_the_configured_amounts() {
    let nominal = config();
    let mut c = config();
    c.truck.variation = Some(TruckVariation {
        raise: 0.15,
        scale: [1.0, 1.0, 1.0],
        side_walls_out: 0.05,
        front_wall_shift: 0.2,
        tail_shift: -0.1,
        wall_height: 0.1,
    });
    let sim = sim_with(c, STILL).unwrap();
    let part = |n: &str| {
        let p = nominal.truck.parts.iter().find(|p| p.name == n).unwrap();
        (p.min, p.max)
    };
    let world = |n: &str| *sim.truck().part_box(n).unwrap();
    let (lo, hi) = part("left_wall");
    let w = world("left_wall");
    assert!(
        (w.min[1] - (lo[1] + 0.05)).abs() < 1e-12
            && (w.max[2] - (hi[2] + 0.1 + 0.15)).abs() < 1e-12
    );
    let (lo, _) = part("right_wall");
    assert!((world("right_wall").min[1] - (lo[1] - 0.05)).abs() < 1e-12);
    let (lo, _) = part("front_wall");
    assert!((world("front_wall").min[0] - (lo[0] + 0.2)).abs() < 1e-12);
    let (lo, _) = part("tail");
    assert!((world("tail").min[0] - (lo[0] - 0.1)).abs() < 1e-12);
    let (lo, hi) = part("cab");
    let cab = world("cab");
    assert!((cab.min[2] - (lo[2] + 0.15)).abs() < 1e-12 && (cab.max[0] - hi[0]).abs() < 1e-12);
    assert_eq!(sim.truck().parts.len(), nominal.truck.parts.len());
}

#[test]
fn a_payload_heaps_in_the_bed_and_the_truth_sees_it() {
    let mut c = config();
    c.truck.payload = Some(PayloadConfig {
        fill: 0.8,
        heap: 0.9,
        roughness: 0.0,
    });
    let sim = sim_with(c, STILL).unwrap();
    let heap = sim.truck().payload.as_ref().unwrap();
    let top = heap.vertices().iter().map(|v| v.z).fold(f64::MIN, f64::max);
    let floor_top = sim.truck().part_box("floor").unwrap().max[2];
    assert!(
        (top - (floor_top + 0.01 + 0.8 + 0.9)).abs() < 0.02,
        "top {top}"
    );
    // A point just above the heap's peak, in the world.
    let t_wt = sim.truck_in_world(0.0);
    let tail = sim.truck().part_box("tail").unwrap().max[0];
    let front = sim.truck().part_box("front_wall").unwrap().min[0];
    let peak = t_wt * Point3::new((tail + front) / 2.0, 0.0, top + 0.2);
    let d = lhd_sim::scene::signed_projection(heap, &(t_wt.inverse() * peak)).0;
    assert!((d - 0.2).abs() < 0.05, "{d}");
}

#[test]
fn a_truck_under_the_floor_is_rejected_with_its_key() {
    let e = sim_with(
        config(),
        "name = \"sunk\"\n[[keyframes]]\nt = 0.0\n[[keyframes]]\nt = 1.0\ntruck_z = -0.3\n",
    )
    .unwrap_err();
    assert_eq!(e.key().unwrap().to_string(), "keyframes[1].truck_z", "{e}");
    let mut c = config();
    c.truck.variation = Some(TruckVariation {
        raise: -0.6,
        scale: [1.0, 1.0, 1.0],
        side_walls_out: 0.0,
        front_wall_shift: 0.0,
        tail_shift: 0.0,
        wall_height: 0.0,
    });
    let e = sim_with(c, STILL).unwrap_err();
    assert_eq!(e.key().unwrap().to_string(), "truck.variation.raise", "{e}");
}

#[test]
fn a_raised_and_tilted_truck_is_posed_in_three_dimensions() {
    let sim = sim_with(
        config(),
        "name = \"tilt\"\nduration = 1.0\n[[keyframes]]\nt = 0.0\ntruck_z = 0.15\ntruck_pitch = 0.05\ntruck_roll = -0.04\n",
    )
    .unwrap();
    let t = sim.truck_in_world(0.0);
    assert!((t.translation.vector.z - 0.15).abs() < 1e-12);
    let x = t.rotation * nalgebra::Vector3::x();
    let y = t.rotation * nalgebra::Vector3::y();
    assert!((x.z - 0.05f64.sin()).abs() < 1e-12);
    assert!(y.z < 0.0);
}

#[test]
fn the_truck_pose_source_delays_and_errs_by_the_configured_amounts() {
    use lhd_sim::config::{PoseStamp, TruckPoseSourceConfig};
    let moving =
        "name = \"m\"\n[[keyframes]]\nt = 0.0\nx = 2.0\n[[keyframes]]\nt = 10.0\nx = 12.0\n";
    let mut c = config();
    c.truck_pose_source = Some(TruckPoseSourceConfig {
        delay_s: 0.4,
        stamp: PoseStamp::Measured,
        position_noise: 0.0,
        yaw_noise: 0.0,
        position_bias: [0.1, 0.0, 0.0],
        yaw_bias: 0.0,
    });
    let sim = sim_with(c.clone(), moving).unwrap();
    let e = sim.truck_pose_estimate(5.0);
    assert!((e.stamp - 4.6).abs() < 1e-12 && (e.describes - 4.6).abs() < 1e-12);
    // The LHD moves at 1 m/s: T_BT 0.4 s ago is 0.4 m farther, plus the 0.1 m bias along T's x.
    let true_then = sim.truck_pose_in_base(4.6);
    let d = e.in_base.translation.vector - true_then.translation.vector;
    assert!((d - true_then.rotation * nalgebra::Vector3::new(0.1, 0.0, 0.0)).norm() < 1e-12);
    let now = sim.truck_pose_in_base(5.0);
    assert!((true_then.translation.vector.x - now.translation.vector.x - 0.4).abs() < 1e-9);
    // Stamped when published, the same delay is hidden.
    c.truck_pose_source.as_mut().unwrap().stamp = PoseStamp::Published;
    assert_eq!(
        sim_with(c.clone(), moving)
            .unwrap()
            .truck_pose_estimate(5.0)
            .stamp,
        5.0
    );
    // White noise of the configured size, repeatable.
    let src = c.truck_pose_source.as_mut().unwrap();
    src.position_noise = 0.05;
    src.position_bias = [0.0; 3];
    src.delay_s = 0.0;
    let sim = sim_with(c, moving).unwrap();
    let errs: Vec<f64> = (0..2000)
        .map(|k| {
            let t = k as f64 * 0.005;
            sim.truck_pose_estimate(t).in_world.translation.vector.y
                - sim.truck_in_world(t).translation.vector.y
        })
        .collect();
    let sd = (errs.iter().map(|e| e * e).sum::<f64>() / errs.len() as f64).sqrt();
    assert!((sd - 0.05).abs() < 0.005, "sd {sd}");
    assert_eq!(sim.truck_pose_estimate(3.0), sim.truck_pose_estimate(3.0));
    // Without a source the estimate is the truth.
    let exact = sim_with(config(), moving).unwrap();
    assert_eq!(
        exact.truck_pose_estimate(2.0).in_base,
        exact.truck_pose_in_base(2.0)
    );
}
