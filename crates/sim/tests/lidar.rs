//! The LiDAR models do what they say: multi-beam rows at the preset elevations, the footprint
//! caster against per-ray BVH walks on every pattern, the rosette's changing rays, motion
//! distortion by velocity x time, dropout by incidence and range, dust's last return, mixed
//! pixels at edges, and several sensors with their own mounts, ids and clocks.

use lhd_sim::config::{Caster, MultiBeamConfig, PatternKind, ReturnMode, RosetteConfig};
use lhd_sim::lidar::{Lidar, Target, presets};
use lhd_sim::mesh::MeshBuilder;
use lhd_sim::{Hit, Scenario, ScenarioFile, SimConfig, Simulation};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

fn config() -> SimConfig {
    toml::from_str(include_str!("../../../config/sim.toml")).expect("config/sim.toml")
}

fn clean(c: &mut SimConfig) {
    c.lidar.range_noise = 0.0;
    c.lidar.dropout = 0.0;
    c.lidar.dust_density = 0.0;
}

fn shipped(name: &str) -> ScenarioFile {
    let path = format!(
        "{}/../../config/scenarios/{name}.toml",
        env!("CARGO_MANIFEST_DIR")
    );
    toml::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn sim(c: SimConfig, file: ScenarioFile, seed: u64) -> Simulation {
    let sc = Scenario::new(file, c.scene.truck_pose).unwrap();
    Simulation::new(c, sc, seed).unwrap()
}

fn multibeam(c: &mut SimConfig, preset: &str) {
    c.lidar.pattern = PatternKind::Multibeam;
    c.lidar.multibeam = Some(MultiBeamConfig {
        preset: Some(preset.into()),
        ..Default::default()
    });
}

/// A closed box around the origin, normals inwards (a room), as a mesh.
fn room(half: [f64; 3]) -> parry3d_f64::shape::TriMesh {
    let p = lhd_sim::mesh::ConvexPart::cuboid(
        &lhd_sim::config::BoxConfig {
            min: [-half[0], -half[1], -half[2]],
            max: half,
        },
        "room",
    )
    .unwrap();
    let mut mb = MeshBuilder::default();
    mb.append(&p.vertices, &p.indices, &Isometry3::identity());
    mb.build("room", false).unwrap()
}

/// A square plate of half side `half` at x = `dist`, facing the origin (a subdivided quad).
fn plate(dist: f64, half: f64) -> parry3d_f64::shape::TriMesh {
    let mb = MeshBuilder {
        vertices: vec![
            Point3::new(dist, -half, -half),
            Point3::new(dist, half, -half),
            Point3::new(dist, half, half),
            Point3::new(dist, -half, half),
        ],
        indices: vec![[0, 1, 2], [0, 2, 3]],
    };
    mb.build("plate", false).unwrap()
}

fn elevation(p: &[f32; 3]) -> f64 {
    let (x, y, z) = (p[0] as f64, p[1] as f64, p[2] as f64);
    z.atan2((x * x + y * y).sqrt())
}

#[test]
fn multibeam_rows_are_at_the_preset_elevations_and_offsets() {
    for name in ["ouster-os0-32", "ouster-os1-32", "ouster-os2-32"] {
        let p = presets::preset(name).unwrap();
        let mut c = config().lidar;
        c.pattern = PatternKind::Multibeam;
        c.multibeam = Some(MultiBeamConfig {
            preset: Some(name.into()),
            ..Default::default()
        });
        c.azimuth_fov_deg = 360.0;
        c.range_noise = 0.0;
        c.dropout = 0.0;
        c.dust_density = 0.0;
        c.max_range = 200.0;
        let lidar = Lidar::new(&c);
        assert_eq!(lidar.num_rays(), 32 * 1024, "{name}");
        let mesh = room([20.0, 20.0, 20.0]);
        let targets = [Target {
            mesh: &mesh,
            pose: Isometry3::identity(),
            hit: Hit::Tunnel,
        }];
        let f = lidar.scan(&Isometry3::identity(), &targets, 1, 0, 0.0);
        assert_eq!(f.points.len(), 32 * 1024);
        let mut want: Vec<f64> = p.elevations_deg.iter().map(|e| e.to_radians()).collect();
        want.sort_by(f64::total_cmp);
        // Row-major by ascending elevation: every point of row j is at beam j's elevation.
        for (k, pt) in f.points.iter().enumerate() {
            let el = elevation(pt);
            assert!(
                (el - want[k / 1024]).abs() < 1e-6,
                "{name} point {k}: {el} vs {}",
                want[k / 1024]
            );
        }
        // Each beam's azimuth is its column's minus its offset.
        let step = 360.0 / 1024.0;
        let mut beams: Vec<(f64, f64)> = p
            .elevations_deg
            .iter()
            .copied()
            .zip(p.azimuth_offsets_deg.iter().copied())
            .collect();
        beams.sort_by(|a, b| a.0.total_cmp(&b.0));
        for (j, &(_, off)) in beams.iter().enumerate() {
            let pt = f.points[j * 1024 + 512];
            let az = (pt[1] as f64).atan2(pt[0] as f64).to_degrees();
            let want_az = -180.0 + 512.5 * step - off;
            assert!(
                (az - want_az).abs() < 1e-4,
                "{name} beam {j}: {az} vs {want_az}"
            );
        }
    }
}

/// The footprint caster and one BVH walk per ray give the same hits on every ray.
fn casters_agree(mut c: SimConfig, scenario: &str, times: &[f64]) {
    clean(&mut c);
    c.lidar.caster = Caster::Grid;
    let grid = sim(c.clone(), shipped(scenario), 1);
    c.lidar.caster = Caster::Bvh;
    let bvh = sim(c, shipped(scenario), 1);
    let mut hits = 0;
    for &t in times {
        let (a, b) = (grid.lidar_exact(t), bvh.lidar_exact(t));
        assert_eq!(a.len(), b.len());
        for (k, (x, y)) in a.iter().zip(&b).enumerate() {
            match (x, y) {
                (Some((r, h)), Some((rr, hh))) => {
                    assert!((r - rr).abs() < 1e-9, "t={t} ray {k}: {r} vs {rr}");
                    assert_eq!(h, hh, "t={t} ray {k}");
                    hits += 1;
                }
                (None, None) => {}
                _ => panic!("t={t} ray {k}: grid {x:?}, bvh {y:?}"),
            }
        }
    }
    assert!(hits > 1000, "{hits}");
}

/// A scan of a moving machine fired over 0.1 s in 10 time slices: the footprint caster (each
/// slice's narrow sector fed the triangles its mesh's BVH keeps in view) and one BVH walk per
/// ray, each ray from its own slice's pose, give the same points.
#[test]
fn sliced_scans_of_a_moving_machine_match_per_ray_bvh_walks() {
    let mut c = config();
    clean(&mut c);
    c.lidar.scan_time_s = 0.1;
    c.lidar.motion_slices = 10;
    // Blocky rock (many small faces near every slice's edges), the machine driving at 2 m/s
    // with boom and bucket moving.
    let b = c.scene.blocky.as_mut().expect("[scene.blocky] in sim.toml");
    b.step_height = 0.15;
    let file: ScenarioFile = toml::from_str(
        "name = \"drive\"\n[[keyframes]]\nt = 0.0\nx = 0.0\nq1 = -0.2\nq2 = 0.3\n[[keyframes]]\nt = 4.0\nx = 8.0\nq1 = 0.3\nq2 = -0.1\n",
    )
    .unwrap();
    c.lidar.caster = Caster::Grid;
    let grid = sim(c.clone(), file.clone(), 1);
    c.lidar.caster = Caster::Bvh;
    let bvh = sim(c, file, 1);
    for t in [0.5, 2.2] {
        let (a, b) = (grid.lidar_frame(t), bvh.lidar_frame(t));
        assert_eq!(a.points.len(), b.points.len(), "t={t}");
        assert!(a.points.len() > 50_000, "t={t}: {}", a.points.len());
        let mut buckets = 0;
        for (k, (p, q)) in a.points.iter().zip(&b.points).enumerate() {
            for i in 0..3 {
                assert!(
                    (p[i] - q[i]).abs() < 1e-5,
                    "t={t} point {k}: {p:?} vs {q:?}"
                );
            }
            assert_eq!(a.hits[k], b.hits[k], "t={t} point {k}");
            buckets += usize::from(a.hits[k] == Hit::Bucket);
        }
        assert!(buckets > 100, "t={t}: {buckets} bucket points");
        // The rays fire over the whole scan (the other tests show what that does to points).
        let (t0, t1) = a
            .times
            .iter()
            .fold((f32::MAX, f32::MIN), |(lo, hi), &x| (lo.min(x), hi.max(x)));
        assert!(t0 < 0.01 && t1 > 0.09, "t={t}: firing times {t0}..{t1}");
    }
}

#[test]
fn the_footprint_caster_matches_per_ray_bvh_walks_on_multibeam_patterns() {
    let mut c = config();
    multibeam(&mut c, "ouster-os1-32");
    c.lidar.azimuth_fov_deg = 360.0;
    c.lidar.rpy = [0.05, 0.3, -0.2];
    casters_agree(c.clone(), "truck_loading", &[3.0, 14.0]);
    // Wide beams (OS0, +-45 deg) tilted down, only the front half kept, sliced in time.
    multibeam(&mut c, "ouster-os0-32");
    c.lidar.azimuth_fov_deg = 180.0;
    c.lidar.rpy = [0.0, 0.5, 0.0];
    c.lidar.scan_time_s = 0.1;
    c.lidar.motion_slices = 7;
    casters_agree(c, "wall_strike", &[4.5]);
}

#[test]
fn the_rosette_changes_its_rays_every_scan_within_its_circle() {
    let mut c = config();
    clean(&mut c);
    c.lidar.pattern = PatternKind::Rosette;
    c.lidar.rosette = Some(RosetteConfig {
        points: 5000,
        radius_deg: 30.0,
        rotor_hz: [110.0, -77.3],
    });
    let s = sim(c, shipped("wall_left"), 1);
    let lidar = s.lidar();
    let a = lidar.rays_at(1.0).0.into_owned();
    let b = lidar.rays_at(1.1).0.into_owned();
    assert_eq!(a.len(), 5000);
    assert!(
        a.iter()
            .zip(&b)
            .filter(|(x, y)| (*x - *y).norm() > 1e-3)
            .count()
            > 4000
    );
    for d in a.iter().chain(&b) {
        assert!(d.x.acos().to_degrees() <= 30.0 + 1e-6);
    }
    // Its scan, cast one BVH walk per ray with the chassis as a target, puts every point where
    // cast_exact says.
    let f = s.lidar_frame(1.0);
    assert_eq!(f.rays, 5000);
    let w = s.world_at(1.0);
    let prepared = Lidar::prepare(&s.lidar_targets(&w));
    let wl = s.lidar_in_world(1.0);
    let mut k = 0;
    for d in &a {
        if let Some((r, h)) = lidar.cast_exact(&wl, d, &prepared) {
            if r < lidar.config().min_range {
                continue;
            }
            let p = d * r;
            let q = f.points[k];
            assert!((p.x - q[0] as f64).abs() < 1e-4 && (p.z - q[2] as f64).abs() < 1e-4);
            assert_eq!(f.hits[k], h);
            k += 1;
        }
    }
    assert_eq!(k, f.points.len());
}

#[test]
fn motion_distortion_shifts_points_by_velocity_times_firing_time() {
    let mut c = config();
    clean(&mut c);
    c.lidar.azimuth_resolution_deg = 3.0;
    c.lidar.elevation_resolution_deg = 3.0;
    c.lidar.scan_time_s = 0.1;
    c.lidar.motion_slices = 40; // one slice per column: every ray at its own instant
    // Every ray returns: some hit the machine's frame close by, some the far end face.
    c.lidar.min_range = 0.0;
    c.lidar.max_range = 100.0;
    // Driving along the drift at 2 m/s, boom and bucket moving too.
    let file: ScenarioFile = toml::from_str(
        "name = \"drive\"\n[[keyframes]]\nt = 0.0\nx = 0.0\nq1 = -0.2\nq2 = 0.3\n[[keyframes]]\nt = 4.0\nx = 8.0\nq1 = 0.3\nq2 = -0.1\n",
    )
    .unwrap();
    let s = sim(c.clone(), file.clone(), 1);
    let t = 1.0;
    let f = s.lidar_frame(t);
    assert_eq!(f.rays, 40 * 20);
    assert_eq!(f.points.len(), f.rays);
    let mut still = c.clone();
    still.lidar.scan_time_s = 0.0;
    let s0 = sim(still, file, 1);
    let mut max_shift: f64 = 0.0;
    for (k, (p, &dt)) in f.points.iter().zip(&f.times).enumerate() {
        let col = k % 40;
        let want_dt = (col as f64 + 0.5) / 40.0 * 0.1;
        assert!((dt as f64 - want_dt).abs() < 1e-6);
        // The point is what an instantaneous scan at its own firing instant sees on that ray.
        let at_own = s0.lidar_frame(t + dt as f64);
        let q = at_own.points[k];
        for a in 0..3 {
            assert!((p[a] - q[a]).abs() < 2e-5, "ray {k}: {p:?} vs {q:?}");
        }
        // Placed in the world by the pose at the scan's instant instead, a static point is off
        // by the distance travelled since: 2 m/s x its firing time (the machine drives
        // straight).
        if f.hits[k] == Hit::Tunnel {
            let pl = Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
            let own = s.lidar_in_world(t + dt as f64) * pl;
            let stamp = s.lidar_in_world(t) * pl;
            let v = (s.state_at(t + dt as f64).x - s.state_at(t).x) / dt as f64;
            assert!((v - 2.0).abs() < 0.05, "{v}");
            assert!(((own - stamp).norm() - v * dt as f64).abs() < 1e-4);
            max_shift = max_shift.max((own - stamp).norm());
        }
    }
    assert!(max_shift > 0.18, "{max_shift}");
}

#[test]
fn dropout_grows_with_range_and_incidence() {
    let mut c = config().lidar;
    c.range_noise = 0.0;
    c.dropout = 0.0;
    c.dust_density = 0.0;
    c.azimuth_fov_deg = 20.0;
    c.elevation_fov_deg = 20.0;
    c.azimuth_resolution_deg = 0.1;
    c.elevation_resolution_deg = 0.1;
    c.max_range = 100.0;
    c.dropout_range_50 = 12.0;
    let lidar = Lidar::new(&c);
    let rate = |dist: f64, tilt: f64| {
        let mesh = plate(0.0, 30.0);
        let pose = Isometry3::from_parts(
            Translation3::new(dist, 0.0, 0.0),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), tilt),
        );
        let targets = [Target {
            mesh: &mesh,
            pose,
            hit: Hit::Tunnel,
        }];
        let f = lidar.scan(&Isometry3::identity(), &targets, 5, 0, 0.0);
        f.points.len() as f64 / f.rays as f64
    };
    let (near, far) = (rate(6.0, 0.0), rate(14.0, 0.0));
    let grazing = rate(6.0, 1.35);
    // Head-on at 6 m nearly all return; at 14 m (beyond the half range) fewer than half; the
    // same 6 m at 77 deg incidence loses about half (r50 x sqrt(cos 77 deg) = 5.7 m).
    assert!(near > 0.99, "{near}");
    assert!(far < 0.4, "{far}");
    assert!((0.25..0.75).contains(&grazing), "{grazing}");
    // Off by default: every ray returns.
    let mut off = c.clone();
    off.dropout_range_50 = 0.0;
    let lidar = Lidar::new(&off);
    let mesh = plate(14.0, 30.0);
    let targets = [Target {
        mesh: &mesh,
        pose: Isometry3::identity(),
        hit: Hit::Tunnel,
    }];
    let f = lidar.scan(&Isometry3::identity(), &targets, 5, 0, 0.0);
    assert_eq!(f.points.len(), f.rays);
}

#[test]
fn the_last_return_sees_through_dust_and_dual_gives_both() {
    let mut c = config().lidar;
    c.range_noise = 0.0;
    c.dropout = 0.0;
    c.dust_density = 0.4;
    c.dust_max_range = 10.0;
    c.min_range = 0.0;
    c.azimuth_fov_deg = 20.0;
    c.elevation_fov_deg = 20.0;
    c.azimuth_resolution_deg = 0.5;
    c.elevation_resolution_deg = 0.5;
    let mesh = plate(5.0, 10.0);
    let targets = [Target {
        mesh: &mesh,
        pose: Isometry3::identity(),
        hit: Hit::Truck,
    }];
    let count = |mode: ReturnMode| {
        let mut c = c.clone();
        c.return_mode = mode;
        let f = Lidar::new(&c).scan(&Isometry3::identity(), &targets, 3, 0, 0.0);
        let dust = f.hits.iter().filter(|h| **h == Hit::Dust).count();
        (dust, f.hits.len() - dust, f.rays)
    };
    let (dust, surface, rays) = count(ReturnMode::First);
    // P(dust before 5 m) = 1 - exp(-0.4 x 5) = 0.86.
    assert!(
        (dust as f64 / rays as f64 - 0.86).abs() < 0.03,
        "{dust} of {rays}"
    );
    assert_eq!(dust + surface, rays);
    let (dust, surface, rays) = count(ReturnMode::Last);
    assert_eq!((dust, surface), (0, rays));
    let (dust_d, surface_d, _) = count(ReturnMode::Dual);
    assert_eq!(surface_d, rays);
    assert!((dust_d as f64 / rays as f64 - 0.86).abs() < 0.03);
}

#[test]
fn beam_divergence_mixes_ranges_at_edges_only() {
    let mut c = config().lidar;
    c.range_noise = 0.0;
    c.dropout = 0.0;
    c.dust_density = 0.0;
    c.azimuth_fov_deg = 30.0;
    c.elevation_fov_deg = 10.0;
    c.azimuth_resolution_deg = 0.4;
    c.elevation_resolution_deg = 0.4;
    // A plate 4 m ahead covering the left half of the view, a wall 10 m ahead behind it.
    let front = {
        let mb = MeshBuilder {
            vertices: vec![
                Point3::new(4.0, 0.0, -3.0),
                Point3::new(4.0, 3.0, -3.0),
                Point3::new(4.0, 3.0, 3.0),
                Point3::new(4.0, 0.0, 3.0),
            ],
            indices: vec![[0, 1, 2], [0, 2, 3]],
        };
        mb.build("front", false).unwrap()
    };
    let back = plate(10.0, 20.0);
    let targets = [
        Target {
            mesh: &front,
            pose: Isometry3::identity(),
            hit: Hit::Bucket,
        },
        Target {
            mesh: &back,
            pose: Isometry3::identity(),
            hit: Hit::Tunnel,
        },
    ];
    // Points neither on the plate (x = 4) nor on the wall (x = 10), and all points.
    let between = |div: f64| {
        let mut c = c.clone();
        c.beam_divergence_mrad = div;
        let f = Lidar::new(&c).scan(&Isometry3::identity(), &targets, 1, 0, 0.0);
        let mid = f
            .points
            .iter()
            .filter(|p| p[0] > 4.01 && p[0] < 9.99)
            .count();
        (mid, f.points.len())
    };
    let (mid0, n0) = between(0.0);
    assert_eq!(mid0, 0);
    let (mid, n) = between(8.0);
    assert_eq!(n, n0);
    // One column of rays straddles the plate's edge: 25 rows of mixed points at most.
    assert!((5..=2 * 25).contains(&mid), "{mid} mixed points");
}

fn with_left_sensor(c: &mut SimConfig) {
    let t: toml::Table = toml::from_str(
        "id = \"left\"\nchannel = \"LIDAR_POINTS_LEFT\"\nposition = [0.5, 1.2, 2.1]\nrpy = [0.0, 0.2, 0.3]\nclock_offset_s = 0.02\nazimuth_resolution_deg = 1.0\nelevation_resolution_deg = 1.0",
    )
    .unwrap();
    c.lidars.push(t);
}

#[test]
fn several_lidars_have_their_own_mounts_ids_clocks_and_frames() {
    let mut c = config();
    clean(&mut c);
    let plain = sim(c.clone(), shipped("wall_left"), 4);
    with_left_sensor(&mut c);
    let s = sim(c.clone(), shipped("wall_left"), 4);
    assert_eq!(s.lidars().len(), 2);
    let sensors = c.sensors().unwrap();
    assert_eq!(sensors[1].id, "left");
    assert_eq!(sensors[1].channel, "LIDAR_POINTS_LEFT");
    // Inherited from [lidar].
    assert_eq!(sensors[1].max_range, c.lidar.max_range);
    let t = 11.0;
    let frames = s.lidar_frames(t);
    assert_eq!(frames[0].sensor, "lidar");
    assert_eq!(frames[1].sensor, "left");
    assert!((frames[1].sensor_stamp - (t + 0.02)).abs() < 1e-12);
    assert_eq!(frames[0].sensor_stamp, t);
    assert_eq!(frames[1].rays, 120 * 60);
    // The first sensor's frame is the one without the second sensor.
    assert_eq!(frames[0], plain.lidar_frame(t));
    // The second sensor's points, placed by its own mount, lie on what they hit.
    let w = s.world_at(t);
    let wl = s.sensor_in_world(1, &w);
    let mut on_rock = 0;
    for (p, h) in frames[1].points.iter().zip(&frames[1].hits) {
        if *h == Hit::Tunnel {
            let q = wl * Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
            assert!(s.scene().signed_distance_to_rock(&q).abs() < 1e-3);
            on_rock += 1;
        }
    }
    assert!(on_rock > 1000);
    // It sees the bucket from its own place.
    assert!(frames[1].hits.iter().filter(|h| **h == Hit::Bucket).count() > 10);
    // Ids must differ.
    let mut dup = c.clone();
    dup.lidars[0].insert("id".into(), toml::Value::String("lidar".into()));
    let e = dup.validate().unwrap_err();
    assert_eq!(e.key().unwrap().to_string(), "lidars[0].id", "{e}");
    // A misspelled key of an extra sensor names it.
    let mut typo = c.clone();
    typo.lidars[0].insert("positon".into(), toml::Value::Float(1.0));
    let e = typo.sensors().unwrap_err();
    assert!(
        e.to_string().contains("positon") && e.to_string().contains("lidars[0]"),
        "{e}"
    );
}

#[test]
fn a_rear_mounted_lidar_follows_the_rear_frame_through_the_articulation() {
    let mut c = config();
    clean(&mut c);
    let t: toml::Table = toml::from_str(
        "id = \"rear\"\nbody = \"rear\"\nposition = [-7.2, 0.0, 2.5]\nrpy = [0.0, 0.1, 3.14159]\nazimuth_resolution_deg = 1.0\nelevation_resolution_deg = 1.0",
    )
    .unwrap();
    c.lidars.push(t);
    let file: ScenarioFile = toml::from_str(
        "name = \"turn\"\n[[keyframes]]\nt = 0.0\nx = 0.0\n[[keyframes]]\nt = 2.0\nx = 2.0\narticulation = 0.3\n",
    )
    .unwrap();
    let s = sim(c, file, 2);
    let w = s.world_at(2.0);
    let poses = s.lhd().poses(&w.machine);
    let wl = s.sensor_in_world(1, &w);
    assert!(
        (wl.translation.vector - (poses.rear * s.lidars()[1].mount()).translation.vector).norm()
            < 1e-12
    );
    // Its points land on the rock through the turned frame.
    let f = s.sensor_frame(1, 2.0);
    let mut n = 0;
    for (p, h) in f.points.iter().zip(&f.hits) {
        if *h == Hit::Tunnel {
            let q = wl * Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
            assert!(s.scene().signed_distance_to_rock(&q).abs() < 1e-3);
            n += 1;
        }
    }
    assert!(n > 1000);
    // The front sensor still sees its own front frame (rigid with it).
    assert!(s.lidar_frame(2.0).hits.contains(&Hit::Chassis));
}

#[test]
fn frames_with_every_factor_do_not_depend_on_the_thread_count() {
    let mut c = config();
    multibeam(&mut c, "ouster-os1-32");
    c.lidar.scan_time_s = 0.1;
    c.lidar.beam_divergence_mrad = 3.0;
    c.lidar.dropout_range_50 = 40.0;
    c.lidar.return_mode = ReturnMode::Dual;
    c.lidar.dust_density = 0.05;
    with_left_sensor(&mut c);
    let s = sim(c, shipped("wall_strike"), 9);
    let frames = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| s.lidar_frames(4.2))
    };
    let one = frames(1);
    assert_eq!(one, frames(3));
    assert!(one[0].points.len() > 5000);
    assert!(one[0].times.iter().any(|&t| t > 0.03));
}
