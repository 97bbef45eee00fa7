//! The simulator against independent oracles: analytic ray ranges, brute-force mesh distances,
//! bit-for-bit repeatability, and the shipped scenarios' stated properties.

use lhd_sim::lidar::{Lidar, Target, cast_ray_mesh};
use lhd_sim::mesh::{ConvexPart, MeshBuilder};
use lhd_sim::{Hit, Scenario, ScenarioFile, SimConfig, Simulation};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use parry3d_f64::query::PointQuery;
use parry3d_f64::shape::Triangle;

fn default_config() -> SimConfig {
    toml::from_str(include_str!("../../../config/sim.toml")).expect("config/sim.toml")
}

fn scenario(config: &SimConfig, text: &str) -> Scenario {
    let file: ScenarioFile = toml::from_str(text).expect("scenario toml");
    Scenario::new(file, config.scene.truck_pose).expect("scenario")
}

fn shipped(config: &SimConfig, name: &str) -> Scenario {
    let path = format!(
        "{}/../../config/scenarios/{name}.toml",
        env!("CARGO_MANIFEST_DIR")
    );
    scenario(
        config,
        &std::fs::read_to_string(path).expect("shipped scenario"),
    )
}

/// A coarse, noise-free LiDAR for tests that do not need the full 115,200 rays.
fn coarse_clean(config: &mut SimConfig) {
    config.lidar.azimuth_resolution_deg = 1.0;
    config.lidar.elevation_resolution_deg = 1.0;
    config.lidar.range_noise = 0.0;
    config.lidar.dropout = 0.0;
    config.lidar.dust_density = 0.0;
}

// ---------------------------------------------------------------------------------------------
// Ray casts against analytic shapes.

fn quad_mesh(z: f64, half: f64) -> parry3d_f64::shape::TriMesh {
    let mb = MeshBuilder {
        vertices: vec![
            Point3::new(-half, -half, z),
            Point3::new(half, -half, z),
            Point3::new(half, half, z),
            Point3::new(-half, half, z),
        ],
        indices: vec![[0, 1, 2], [0, 2, 3]],
    };
    mb.build("plane", false).unwrap()
}

fn cylinder_mesh(radius: f64, z0: f64, z1: f64, facets: usize) -> parry3d_f64::shape::TriMesh {
    let mut mb = MeshBuilder::default();
    for k in 0..facets {
        let a = std::f64::consts::TAU * k as f64 / facets as f64;
        mb.vertices
            .push(Point3::new(radius * a.cos(), radius * a.sin(), z0));
        mb.vertices
            .push(Point3::new(radius * a.cos(), radius * a.sin(), z1));
    }
    for k in 0..facets {
        let (a0, a1) = (2 * k as u32, 2 * k as u32 + 1);
        let (b0, b1) = (
            2 * ((k + 1) % facets) as u32,
            2 * ((k + 1) % facets) as u32 + 1,
        );
        mb.indices.push([a0, b0, b1]);
        mb.indices.push([a0, b1, a1]);
    }
    mb.build("cylinder", false).unwrap()
}

#[test]
fn ray_casts_against_a_plane_return_the_exact_range() {
    let plane = quad_mesh(-1.7, 100.0);
    let o = Point3::new(0.3, -0.2, 0.0);
    for k in 0..200 {
        let el = -0.05 - 1.4 * k as f64 / 200.0;
        let az = 0.37 * k as f64;
        let d = Vector3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
        let expected = 1.7 / (-d.z);
        let got = cast_ray_mesh(&plane, &o, &d, 1e6).expect("hit");
        assert!(
            (got - expected).abs() < 1e-9 * expected,
            "{got} vs {expected}"
        );
    }
    // Upwards rays miss; a short max range misses.
    assert!(cast_ray_mesh(&plane, &o, &Vector3::new(0.0, 0.0, 1.0), 1e6).is_none());
    assert!(cast_ray_mesh(&plane, &o, &Vector3::new(0.0, 0.0, -1.0), 1.6).is_none());
}

#[test]
fn ray_casts_against_a_box_return_the_exact_range() {
    let b = ConvexPart::cuboid(
        &lhd_sim::config::BoxConfig {
            min: [2.0, -1.0, -0.5],
            max: [3.0, 1.0, 0.5],
        },
        "box",
    )
    .unwrap();
    let mut mb = MeshBuilder::default();
    mb.append(&b.vertices, &b.indices, &Isometry3::identity());
    let mesh = mb.build("box", false).unwrap();
    let o = Point3::origin();
    for k in 0..100 {
        // Directions towards the front face x = 2 (|y| < 1, |z| < 0.5 there).
        let y = -0.9 + 1.8 * k as f64 / 100.0;
        let z = 0.45 * ((k as f64) * 0.7).sin();
        let d = Vector3::new(2.0, y, z).normalize();
        let expected = 2.0 / d.x;
        let got = cast_ray_mesh(&mesh, &o, &d, 100.0).expect("hit");
        assert!((got - expected).abs() < 1e-12, "{got} vs {expected}");
    }
    // From inside the box the ray leaves through the back face x = 3.
    let got = cast_ray_mesh(&mesh, &Point3::new(2.5, 0.0, 0.0), &Vector3::x(), 100.0).unwrap();
    assert!((got - 0.5).abs() < 1e-12);
    // Posed and cast through `Lidar::cast_exact`, the same box gives the same ranges.
    let mut cfg = default_config().lidar;
    cfg.max_range = 100.0;
    let lidar = Lidar::new(&cfg);
    let pose = Isometry3::from_parts(
        Translation3::new(5.0, 1.0, 2.0),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.4),
    );
    let target = [Target {
        mesh: &mesh,
        pose,
        hit: Hit::Truck,
    }];
    let prepared = Lidar::prepare(&target);
    let (r, hit) = lidar
        .cast_exact(&pose, &Vector3::new(1.0, 0.0, 0.0), &prepared)
        .unwrap();
    assert_eq!(hit, Hit::Truck);
    assert!((r - 2.0).abs() < 1e-12);
}

#[test]
fn ray_casts_against_a_cylinder_match_the_analytic_range() {
    let radius = 2.0;
    let facets = 512;
    let mesh = cylinder_mesh(radius, -5.0, 5.0, facets);
    // A faceted cylinder lies between the inscribed and the true radius.
    let sagitta = radius * (1.0 - (std::f64::consts::PI / facets as f64).cos());
    // From outside, aimed at the axis: range = distance - radius.
    for k in 0..50 {
        let a = 0.13 * k as f64;
        let dist = 6.0 + k as f64 * 0.1;
        let o = Point3::new(dist * a.cos(), dist * a.sin(), 0.3);
        let d = -Vector3::new(a.cos(), a.sin(), 0.0);
        let got = cast_ray_mesh(&mesh, &o, &d, 100.0).unwrap();
        let expected = dist - radius;
        assert!(
            got >= expected - 1e-12 && got <= expected + sagitta + 1e-12,
            "{got} vs {expected}"
        );
    }
    // From the axis outwards with elevation: range = radius / cos(el), up to the sagitta.
    for k in 0..50 {
        let el = -0.6 + 1.2 * k as f64 / 50.0;
        let az = 0.71 * k as f64;
        let d = Vector3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
        let got = cast_ray_mesh(&mesh, &Point3::origin(), &d, 100.0).unwrap();
        let expected = radius / el.cos();
        let tol = sagitta / el.cos() + 1e-12;
        assert!(
            got <= expected + 1e-12 && got >= expected - tol,
            "{got} vs {expected}"
        );
    }
}

/// Nearest hit of one world ray by parry's own `RayCast` on every mesh of the scene at `t`.
fn parry_reference(
    sim: &Simulation,
    t: f64,
    origin: &Point3<f64>,
    dir: &Vector3<f64>,
) -> Vec<(f64, Hit)> {
    use parry3d_f64::query::{Ray, RayCast};
    let p = sim.lhd_poses(t);
    let id = Isometry3::identity();
    let ray = Ray::new(*origin, *dir);
    let max = sim.config().lidar.max_range;
    let meshes = [
        (&sim.lhd().chassis, p.base, Hit::Chassis),
        (&sim.lhd().bucket, p.bucket, Hit::Bucket),
        (&sim.lhd().boom, p.boom, Hit::Boom),
        (&sim.truck().mesh, sim.truck_in_world(t), Hit::Truck),
        (&sim.scene().tunnel, id, Hit::Tunnel),
        (&sim.scene().pile, id, Hit::Pile),
    ];
    let mut hits: Vec<(f64, Hit)> = meshes
        .iter()
        .filter_map(|(m, pose, h)| m.cast_ray(pose, &ray, max, true).map(|r| (r, *h)))
        .collect();
    hits.sort_by(|a, b| a.0.total_cmp(&b.0));
    hits
}

#[test]
fn grid_caster_agrees_with_parry_on_random_rays() {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2026);
    // The default sensor, then tilted sensors with wide fields of view (several projection
    // sectors, rays near the zenith, behind the sensor and through the machine).
    let mut configs = vec![default_config()];
    for (az, el, res) in [(360.0, 170.0, 1.0), (200.0, 90.0, 0.7), (45.0, 20.0, 0.1)] {
        let mut c = default_config();
        c.lidar.azimuth_fov_deg = az;
        c.lidar.elevation_fov_deg = el;
        c.lidar.azimuth_resolution_deg = res;
        c.lidar.elevation_resolution_deg = res;
        c.lidar.rpy = [
            rng.random_range(-0.3..0.3),
            rng.random_range(-0.4..0.4),
            rng.random_range(-1.0..1.0),
        ];
        configs.push(c);
    }
    let (mut checked, mut hit) = (0, 0);
    let mut labels = std::collections::HashSet::new();
    for config in configs {
        let max = config.lidar.max_range;
        for name in ["truck_loading", "wall_left", "wall_strike"] {
            let sim = Simulation::new(config.clone(), shipped(&config, name), 1).unwrap();
            for _ in 0..2 {
                let t = rng.random_range(0.0..sim.duration());
                let exact = sim.lidar_exact(t);
                let wl = sim.lidar_in_world(t);
                let o = Point3::from(wl.translation.vector);
                assert_eq!(exact.len(), sim.lidar().num_rays());
                for _ in 0..1500 {
                    let k = rng.random_range(0..exact.len());
                    let d = wl.rotation * sim.lidar().directions()[k];
                    let reference = parry_reference(&sim, t, &o, &d);
                    checked += 1;
                    match (exact[k], reference.first()) {
                        (Some((r, h)), Some(&(rr, rh))) => {
                            assert!(
                                (r - rr).abs() < 1e-6,
                                "{name} t={t} ray {k}: {r} ({h:?}) vs parry {rr} ({rh:?})"
                            );
                            // The label is parry's unless another body is as near (a tie).
                            let tie = reference
                                .iter()
                                .any(|&(x, y)| y == h && (x - rr).abs() < 1e-6);
                            assert!(tie, "{name} t={t} ray {k}: {h:?} vs parry {rh:?}");
                            hit += 1;
                            labels.insert(h);
                        }
                        (None, None) => {}
                        (got, want) => {
                            // Only a surface at the very range limit may differ.
                            let r = got.map(|x| x.0).or(want.map(|x| x.0)).unwrap();
                            assert!(
                                r > max - 1e-6,
                                "{name} t={t} ray {k}: {got:?} vs parry {want:?}"
                            );
                        }
                    }
                }
            }
        }
    }
    assert!(hit > checked / 2, "{hit} of {checked} rays hit something");
    for h in [
        Hit::Tunnel,
        Hit::Truck,
        Hit::Bucket,
        Hit::Boom,
        Hit::Chassis,
    ] {
        assert!(labels.contains(&h), "no ray checked against {h:?}");
    }
}

#[test]
fn grid_caster_matches_the_per_ray_bvh_cast_on_every_ray_of_default_frames() {
    let config = default_config();
    let sim = Simulation::new(config.clone(), shipped(&config, "truck_loading"), 1).unwrap();
    let max = config.lidar.max_range;
    let mut hits = 0;
    for t in [5.0, 14.0] {
        let grid = sim.lidar_exact(t);
        let w = sim.world_at(t);
        let targets = sim.lidar_targets(&w);
        let prepared = Lidar::prepare(&targets);
        let wl = sim.lidar_in_world(t);
        let base_inv = sim.lhd_poses(t).base.inverse();
        let o_b = base_inv * Point3::from(wl.translation.vector);
        for (k, d) in sim.lidar().directions().iter().enumerate() {
            let mut want = sim.lidar().cast_exact(&wl, d, &prepared);
            // The chassis, cast in the base frame as the sensor's rigid bodies are.
            let d_b = base_inv.rotation * (wl.rotation * d);
            if let Some(r) = cast_ray_mesh(&sim.lhd().chassis, &o_b, &d_b, max)
                && want.is_none_or(|(x, _)| r <= x)
            {
                want = Some((r, Hit::Chassis));
            }
            match (grid[k], want) {
                (Some((r, h)), Some((rr, hh))) => {
                    assert!((r - rr).abs() < 1e-9, "t={t} ray {k}: {r} vs {rr}");
                    assert_eq!(h, hh, "t={t} ray {k}");
                    hits += 1;
                }
                (None, None) => {}
                (a, b) => panic!("t={t} ray {k}: grid {a:?}, per ray {b:?}"),
            }
        }
    }
    assert!(hits > sim.lidar().num_rays(), "{hits} hits in two frames");
}

#[test]
fn a_noise_free_scan_puts_every_return_on_the_surface_it_hit() {
    let mut config = default_config();
    coarse_clean(&mut config);
    let sc = shipped(&config, "truck_loading");
    let sim = Simulation::new(config, sc, 3).unwrap();
    let t = 14.0;
    let frame = sim.lidar_frame(t);
    let wl = sim.lidar_in_world(t);
    assert_eq!(frame.rays, 120 * 60);
    assert_eq!(frame.points.len() + frame.no_return, frame.rays);
    let mut seen = std::collections::HashSet::new();
    for (p, h) in frame.points.iter().zip(&frame.hits) {
        let pl = Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
        let w = wl * pl;
        let d = match h {
            Hit::Tunnel => sim.scene().signed_distance_to_rock(&w).abs(),
            Hit::Pile => sim.scene().signed_distance_to_pile(&w).abs(),
            Hit::Bucket => {
                let k = sim.lhd_poses(t).bucket.inverse() * w;
                sim.lhd().bucket.distance_to_local_point(&k, false)
            }
            Hit::Truck => {
                let k = sim.truck_in_world(t).inverse() * w;
                sim.truck().mesh.distance_to_local_point(&k, false)
            }
            Hit::Chassis => {
                let k = sim.lhd_poses(t).base.inverse() * w;
                sim.lhd().chassis.distance_to_local_point(&k, false)
            }
            Hit::Boom => {
                let k = sim.lhd_poses(t).boom.inverse() * w;
                sim.lhd().boom.distance_to_local_point(&k, false)
            }
            Hit::Dust => panic!("no dust configured"),
        };
        // f32 output: a few micrometres at 30 m.
        assert!(
            d < 2e-5 * (1.0 + pl.coords.norm()),
            "{h:?} point {w} is {d} m off its surface"
        );
        seen.insert(*h);
    }
    for h in [
        Hit::Tunnel,
        Hit::Truck,
        Hit::Bucket,
        Hit::Boom,
        Hit::Chassis,
    ] {
        assert!(seen.contains(&h), "the scan at the truck should see {h:?}");
    }
}

// ---------------------------------------------------------------------------------------------
// Truth distances against brute force.

type Tri = [Point3<f64>; 3];

fn seg_seg(p1: &Point3<f64>, q1: &Point3<f64>, p2: &Point3<f64>, q2: &Point3<f64>) -> f64 {
    // Closest points of two segments (Ericson, Real-Time Collision Detection, 5.1.9).
    let d1 = q1 - p1;
    let d2 = q2 - p2;
    let r = p1 - p2;
    let (a, e, f) = (d1.dot(&d1), d2.dot(&d2), d2.dot(&r));
    let (s, t);
    if a <= 1e-18 && e <= 1e-18 {
        return r.norm();
    }
    if a <= 1e-18 {
        s = 0.0;
        t = (f / e).clamp(0.0, 1.0);
    } else {
        let c = d1.dot(&r);
        if e <= 1e-18 {
            t = 0.0;
            s = (-c / a).clamp(0.0, 1.0);
        } else {
            let b = d1.dot(&d2);
            let denom = a * e - b * b;
            let mut ss = if denom > 1e-18 {
                ((b * f - c * e) / denom).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let mut tt = (b * ss + f) / e;
            if tt < 0.0 {
                tt = 0.0;
                ss = (-c / a).clamp(0.0, 1.0);
            } else if tt > 1.0 {
                tt = 1.0;
                ss = ((b - c) / a).clamp(0.0, 1.0);
            }
            s = ss;
            t = tt;
        }
    }
    ((p1 + d1 * s) - (p2 + d2 * t)).norm()
}

fn point_tri(p: &Point3<f64>, t: &Tri) -> f64 {
    Triangle::new(t[0], t[1], t[2]).distance_to_local_point(p, false)
}

/// Whether the segment `p q` crosses the triangle (Moller-Trumbore on the segment).
fn seg_crosses_tri(p: &Point3<f64>, q: &Point3<f64>, t: &Tri) -> bool {
    let d = q - p;
    let e1 = t[1] - t[0];
    let e2 = t[2] - t[0];
    let h = d.cross(&e2);
    let det = e1.dot(&h);
    if det.abs() < 1e-15 {
        return false;
    }
    let s = p - t[0];
    let u = s.dot(&h) / det;
    let qv = s.cross(&e1);
    let v = d.dot(&qv) / det;
    let w = e2.dot(&qv) / det;
    (0.0..=1.0).contains(&u) && v >= 0.0 && u + v <= 1.0 && (0.0..=1.0).contains(&w)
}

/// Minimum distance between two triangle sets: 0 if an edge of one crosses a face of the other,
/// else the least of vertex-face (both ways) and edge-edge distances.
fn brute_force(a: &[Tri], b: &[Tri]) -> f64 {
    let mut best = f64::INFINITY;
    for ta in a {
        for tb in b {
            for i in 0..3 {
                if seg_crosses_tri(&ta[i], &ta[(i + 1) % 3], tb)
                    || seg_crosses_tri(&tb[i], &tb[(i + 1) % 3], ta)
                {
                    return 0.0;
                }
            }
            for v in ta {
                best = best.min(point_tri(v, tb));
            }
            for v in tb {
                best = best.min(point_tri(v, ta));
            }
            for i in 0..3 {
                for j in 0..3 {
                    best = best.min(seg_seg(&ta[i], &ta[(i + 1) % 3], &tb[j], &tb[(j + 1) % 3]));
                }
            }
        }
    }
    best
}

fn tris(vertices: &[Point3<f64>], indices: &[[u32; 3]], pose: &Isometry3<f64>) -> Vec<Tri> {
    indices
        .iter()
        .map(|t| t.map(|i| pose * vertices[i as usize]))
        .collect()
}

fn bucket_tris(sim: &Simulation, t: f64) -> Vec<Tri> {
    let pose = sim.lhd_poses(t).bucket;
    sim.lhd()
        .bucket_parts
        .iter()
        .flat_map(|p| tris(&p.vertices, &p.indices, &pose))
        .collect()
}

/// Triangles of `all` whose bounding box comes within `margin` of the box around `near`.
fn near(all: Vec<Tri>, near: &[Tri], margin: f64) -> Vec<Tri> {
    let mut lo = Point3::new(f64::INFINITY, f64::INFINITY, f64::INFINITY);
    let mut hi = -lo;
    for t in near {
        for v in t {
            lo = lo.inf(v);
            hi = hi.sup(v);
        }
    }
    all.into_iter()
        .filter(|t| {
            (0..3).all(|a| {
                let tmin = t.iter().map(|v| v[a]).fold(f64::INFINITY, f64::min);
                let tmax = t.iter().map(|v| v[a]).fold(f64::NEG_INFINITY, f64::max);
                tmax >= lo[a] - margin && tmin <= hi[a] + margin
            })
        })
        .collect()
}

const POSES: &str = r#"
name = "poses"
[[keyframes]]
t = 0.0
x = 0.0
y = 0.8
q1 = 0.1
q2 = 0.0
[[keyframes]]
t = 1.0
x = 1.0
y = -0.85
yaw = 0.02
q1 = -0.1
q2 = 0.3
[[keyframes]]
t = 2.0
x = 3.0
y = 0.0
q1 = 0.45
q2 = -0.45
[[keyframes]]
t = 3.0
x = 5.0
y = 0.2
q1 = -0.45
q2 = 0.45
pitch = 0.03
roll = -0.02
[[keyframes]]
t = 4.0
x = 14.2
y = 0.1
q1 = 0.75
q2 = -0.6
[[keyframes]]
t = 5.0
x = 13.4
y = -0.2
q1 = 0.2
q2 = 0.6
"#;

#[test]
fn truth_distances_agree_with_brute_force_over_vertices_edges_and_faces() {
    let config = default_config();
    let sc = scenario(&config, POSES);
    let sim = Simulation::new(config, sc, 0).unwrap();
    let tunnel = tris(
        sim.scene().tunnel.vertices(),
        sim.scene().tunnel.indices(),
        &Isometry3::identity(),
    );
    let pile = tris(
        sim.scene().pile.vertices(),
        sim.scene().pile.indices(),
        &Isometry3::identity(),
    );
    for t in [0.0, 1.0, 2.0, 3.0, 4.0, 5.0] {
        let truth = sim.truth(t);
        let bucket = bucket_tris(&sim, t);
        let d = truth.tunnel.distance;
        assert!(d > 0.0, "pose at t = {t} should be clear of the rock");
        let mut cand = near(tunnel.clone(), &bucket, d + 0.2);
        cand.extend(near(pile.clone(), &bucket, d + 0.2));
        assert!(!cand.is_empty());
        let bf = brute_force(&bucket, &cand);
        assert!(
            (bf - d).abs() < 1e-6,
            "t = {t}: truth {d} vs brute force {bf}"
        );
        // The reported closest points are that far apart.
        let gap = (truth.tunnel.bucket_point - truth.tunnel.other_point).norm();
        assert!((gap - d).abs() < 1e-6);

        let truck_pose = sim.truck_in_world(t);
        let truck: Vec<Tri> = sim
            .truck()
            .parts
            .iter()
            .flat_map(|p| tris(&p.part.vertices, &p.part.indices, &truck_pose))
            .collect();
        let dt = truth.truck_clearance.distance;
        let bf = brute_force(&bucket, &truck);
        if dt > 0.0 {
            assert!(
                (bf - dt).abs() < 1e-6,
                "t = {t}: truck truth {dt} vs brute force {bf}"
            );
        } else {
            assert!(bf < 1e-9);
        }
    }
    // The poses near the walls name them.
    assert_eq!(sim.truth(0.0).tunnel.part, "left_wall");
    assert_eq!(sim.truth(1.0).tunnel.part, "right_wall");
    assert_eq!(sim.truth(2.0).tunnel.part, "roof");
    assert_eq!(sim.truth(3.0).tunnel.part, "floor");
}

#[test]
fn truth_by_class_agrees_with_brute_force() {
    let config = default_config();
    let sc = scenario(&config, POSES);
    let sim = Simulation::new(config, sc, 0).unwrap();
    let meshes = sim.scene().class_meshes();
    let id = Isometry3::identity();
    let class_tris = |m: &Option<parry3d_f64::shape::TriMesh>| {
        let m = m.as_ref().expect("class mesh");
        tris(m.vertices(), m.indices(), &id)
    };
    let (walls, roof, floor) = (
        class_tris(&meshes.walls),
        class_tris(&meshes.roof),
        class_tris(&meshes.floor),
    );
    let pile = tris(sim.scene().pile.vertices(), sim.scene().pile.indices(), &id);
    // Every tunnel triangle is in exactly one class.
    assert_eq!(
        walls.len() + roof.len() + floor.len(),
        sim.scene().tunnel.num_triangles()
    );
    for t in [0.0, 1.0, 2.0, 3.0, 4.0, 5.0] {
        let truth = sim.truth(t);
        let c = &truth.classes;
        let bucket = bucket_tris(&sim, t);
        for (name, got, all) in [
            ("walls", &c.walls, &walls),
            ("roof", &c.roof, &roof),
            ("floor", &c.floor, &floor),
            ("pile", &c.pile, &pile),
        ] {
            let d = got.distance;
            assert!(d > 0.0, "t = {t}: {name} {d}");
            let cand = near(all.clone(), &bucket, d + 0.05);
            let bf = if cand.is_empty() {
                f64::INFINITY
            } else {
                brute_force(&bucket, &cand)
            };
            assert!(
                (bf - d).abs() < 1e-6,
                "t = {t}: {name} truth {d} vs brute force {bf}"
            );
            let gap = (got.bucket_point - got.other_point).norm();
            assert!(
                (gap - d).abs() < 1e-6,
                "{name}: closest pair {gap} apart, not {d}"
            );
        }
        // The tunnel truth is the least of its classes, and the truck truth is the truck class.
        let least = [&c.walls, &c.roof, &c.floor, &c.pile]
            .iter()
            .map(|c| c.distance)
            .fold(f64::INFINITY, f64::min);
        assert!((least - truth.tunnel.distance).abs() < 1e-9, "t = {t}");
        assert_eq!(c.truck, truth.truck_clearance);
        // The machine class: the bucket to the front and rear frames' boxes.
        let poses = sim.lhd_poses(t);
        let [front, rear] = &sim.lhd().frame_parts;
        let mut frames = tris(&front.vertices, &front.indices, &poses.base);
        frames.extend(tris(&rear.vertices, &rear.indices, &poses.rear));
        let bf = brute_force(&bucket, &frames);
        assert!(
            (bf - c.machine.distance).abs() < 1e-6,
            "t = {t}: machine {} vs {bf}",
            c.machine.distance
        );
    }
    assert_eq!(sim.truth(0.0).classes.walls.part, "left_wall");
    assert_eq!(sim.truth(2.0).classes.roof.part, "roof");
    let hazards = [lhd_sim::scene::Class::Walls, lhd_sim::scene::Class::Roof];
    let (class, _) = sim.truth(3.0).classes.min_over(&hazards).unwrap();
    assert_eq!(class, lhd_sim::scene::Class::Walls);
}

#[test]
fn digging_into_the_floor_is_negative_for_the_floor_class_only() {
    let mut config = default_config();
    config.scene.roughness = 0.0;
    config.scene.floor_roughness = 0.0;
    // Boom down, bucket tipped forward, the machine pitched nose-down until the cutting edge is
    // about 8 cm into the flat floor (the edge is about 4.95 m ahead of the base origin).
    let sim_at = |pitch: f64| {
        let text = format!(
            "name = \"dig\"\nduration = 1.0\n[[keyframes]]\nt = 0.0\nq1 = -0.45\nq2 = -0.2\npitch = {pitch}\n"
        );
        Simulation::new(config.clone(), scenario(&config, &text), 0).unwrap()
    };
    let lowest = |sim: &Simulation| {
        let pose = sim.lhd_poses(0.0).bucket;
        sim.lhd()
            .bucket_parts
            .iter()
            .flat_map(|p| p.vertices.iter().map(move |v| (pose * v).z))
            .fold(f64::INFINITY, f64::min)
    };
    let pitch = -((lowest(&sim_at(0.0)) + 0.08) / 4.95).atan();
    let sim = sim_at(pitch);
    let edge = lowest(&sim);
    assert!(edge < -0.02, "edge at {edge}");
    let c = sim.truth(0.0).classes;
    assert!(
        (c.floor.distance - edge).abs() < 1e-6,
        "floor {} vs edge {edge}",
        c.floor.distance
    );
    assert!(c.walls.distance > 0.5 && c.roof.distance > 1.0);
    assert_eq!(sim.truth(0.0).tunnel.part, "floor");
}

#[test]
fn penetration_is_negative_with_the_depth_into_a_flat_wall() {
    let mut config = default_config();
    config.scene.roughness = 0.0;
    config.scene.floor_roughness = 0.0;
    let half = config.scene.drift_width / 2.0;
    // The bucket (3 m wide, level) with its left side 0.12 m beyond the flat left wall, and one
    // 0.07 m clear of it.
    let y_in = half - 1.5 + 0.12;
    let y_out = half - 1.5 - 0.07;
    let text = format!(
        "name = \"p\"\n[[keyframes]]\nt = 0.0\nx = 0.0\ny = {y_in}\nq1 = 0.0\nq2 = 0.0\n\
         [[keyframes]]\nt = 1.0\ny = {y_out}\n"
    );
    let sc = scenario(&config, &text);
    let sim = Simulation::new(config, sc, 0).unwrap();
    let inside = sim.truth(0.0);
    assert!(
        (inside.tunnel.distance + 0.12).abs() < 1e-6,
        "{}",
        inside.tunnel.distance
    );
    assert_eq!(inside.tunnel.part, "left_wall");
    assert!((inside.classes.walls.distance + 0.12).abs() < 1e-6);
    assert!(inside.classes.floor.distance > 0.1 && inside.classes.roof.distance > 0.1);
    let outside = sim.truth(1.0);
    assert!(
        (outside.tunnel.distance - 0.07).abs() < 1e-6,
        "{}",
        outside.tunnel.distance
    );
}

#[test]
fn the_truck_truth_names_the_part_and_goes_negative_inside_it() {
    let config = default_config();
    let tp = config.scene.truck_pose;
    // Behind the truck as when loading, the level bucket over the bed's rear end, rolled a little
    // (left side up) so the right wall is nearest; then lowered into the walls.
    let text = format!(
        "name = \"t\"\n[[keyframes]]\nt = 0.0\nx = {}\ny = {}\nroll = 0.02\nq1 = 0.5\nq2 = -0.5\n\
         [[keyframes]]\nt = 1.0\nq1 = 0.3\nq2 = -0.3\n",
        tp.x + 0.5 - 3.2 * 0.5f64.cos(),
        tp.y
    );
    let sc = scenario(&config, &text);
    let sim = Simulation::new(config, sc, 0).unwrap();
    let above = sim.truth(0.0);
    assert!(
        above.truck_clearance.distance > 0.05,
        "{:?}",
        above.truck_clearance
    );
    assert_eq!(above.truck_clearance.part, "right_wall");
    let inside = sim.truth(1.0);
    assert!(
        inside.truck_clearance.distance < -0.05,
        "{:?}",
        inside.truck_clearance
    );
}

// ---------------------------------------------------------------------------------------------
// Determinism.

#[test]
fn same_seed_same_frames_bit_for_bit_independent_of_history() {
    let mut config = default_config();
    config.lidar.azimuth_resolution_deg = 0.5;
    config.lidar.elevation_resolution_deg = 0.5;
    config.lidar.dust_density = 0.01;
    let a = Simulation::new(config.clone(), shipped(&config, "wall_left"), 11).unwrap();
    let b = Simulation::new(config.clone(), shipped(&config, "wall_left"), 11).unwrap();
    let c = Simulation::new(config.clone(), shipped(&config, "wall_left"), 12).unwrap();
    // `a` generates other frames first; `b` goes straight to t = 3.
    for t in [0.0, 0.1, 0.2] {
        let _ = a.lidar_frame(t);
    }
    let fa = a.lidar_frame(3.0);
    let fb = b.lidar_frame(3.0);
    assert_eq!(fa, fb);
    let bits = |f: &lhd_sim::Frame| {
        f.points
            .iter()
            .flat_map(|p| p.map(f32::to_bits))
            .collect::<Vec<_>>()
    };
    assert_eq!(bits(&fa), bits(&fb));
    assert_ne!(fa, c.lidar_frame(3.0), "another seed must give other noise");
    assert_eq!(a.inclinations(3.0), b.inclinations(3.0));
    assert_ne!(a.inclinations(3.0), c.inclinations(3.0));
    assert_eq!(
        a.truth(3.0),
        c.truth(3.0),
        "the truth does not depend on the sensor seed"
    );
}

#[test]
fn frames_do_not_depend_on_the_thread_count() {
    let mut config = default_config();
    config.lidar.dust_density = 0.01;
    let sim = Simulation::new(config.clone(), shipped(&config, "truck_loading"), 4).unwrap();
    let on = |threads: usize, t: f64| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| sim.lidar_frame(t))
    };
    for t in [3.0, 14.0] {
        let one = on(1, t);
        assert!(one.points.len() > one.rays / 2);
        assert_eq!(one, on(3, t), "t = {t}");
        assert_eq!(one, on(8, t), "t = {t}");
    }
}

#[test]
fn noise_dropout_and_dust_have_their_configured_size() {
    let mut config = default_config();
    config.lidar.azimuth_resolution_deg = 0.5;
    config.lidar.elevation_resolution_deg = 0.5;
    config.lidar.dropout = 0.1;
    config.lidar.dust_density = 0.02;
    config.lidar.dust_max_range = 5.0;
    let sim = Simulation::new(config.clone(), shipped(&config, "wall_centre"), 5).unwrap();
    let f = sim.lidar_frame(2.0);
    let n = f.rays as f64;
    let dust: Vec<_> = f
        .points
        .iter()
        .zip(&f.hits)
        .filter(|(_, h)| **h == Hit::Dust)
        .map(|(p, _)| (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt())
        .collect();
    // Every ray in the drift reaches past 5 m or hits something nearer; at most 1 - e^(-0.1) of
    // them see dust, at least the share of rays whose surface is beyond 5 m.
    let frac = dust.len() as f64 / n;
    assert!(
        frac > 0.03 && frac < 1.0 - (-0.1f64).exp() + 0.01,
        "dust fraction {frac}"
    );
    assert!(
        dust.iter()
            .all(|r| *r <= 5.0 + 0.05 && *r >= config.lidar.min_range as f32)
    );
    let returned = f.points.len() as f64 / n;
    assert!((returned - 0.9).abs() < 0.03, "returned {returned}");
}

// ---------------------------------------------------------------------------------------------
// The shipped scenarios do what their files say.

fn truth_series(sim: &Simulation, step: f64) -> Vec<lhd_sim::Truth> {
    let n = (sim.duration() / step).round() as usize;
    (0..=n).map(|k| sim.truth(k as f64 * step)).collect()
}

fn min_tunnel(series: &[lhd_sim::Truth]) -> &lhd_sim::Truth {
    series
        .iter()
        .min_by(|a, b| a.tunnel.distance.total_cmp(&b.tunnel.distance))
        .unwrap()
}

#[test]
fn shipped_wall_scenarios_stay_clear_and_come_close() {
    let config = default_config();
    for (name, lo, hi, part) in [
        ("wall_left", 0.03, 0.15, "roof"),
        ("wall_centre", 0.05, 0.3, ""),
        ("wall_right", 0.03, 0.15, "roof"),
    ] {
        let sim = Simulation::new(config.clone(), shipped(&config, name), 0).unwrap();
        let series = truth_series(&sim, 0.5);
        let m = min_tunnel(&series);
        assert!(
            m.tunnel.distance > lo && m.tunnel.distance < hi,
            "{name}: min clearance {} at t = {}",
            m.tunnel.distance,
            m.t
        );
        if !part.is_empty() {
            // The closest approach is the bucket's top corner at the roof's haunch on that side.
            assert_eq!(m.tunnel.part, part, "{name}");
            let side = if name == "wall_left" { 1.0 } else { -1.0 };
            assert!(
                m.tunnel.other_point.y * side > 1.5,
                "{name}: {:?}",
                m.tunnel.other_point
            );
        }
        // The boom goes through its range.
        let q1s: Vec<f64> = series.iter().map(|t| t.machine.q1).collect();
        let span = q1s.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
            - q1s.iter().cloned().fold(f64::INFINITY, f64::min);
        assert!(span > 0.6, "{name}: boom span {span}");
    }
}

#[test]
fn shipped_contact_scenarios_pass_within_centimetres_and_strike() {
    let config = default_config();
    let near = Simulation::new(config.clone(), shipped(&config, "near_contact"), 0).unwrap();
    let m = min_tunnel(&truth_series(&near, 0.1)).clone();
    assert!(
        m.tunnel.distance > 0.0 && m.tunnel.distance < 0.06,
        "near_contact min {}",
        m.tunnel.distance
    );
    assert_eq!(m.tunnel.part, "left_wall");
    let strike = Simulation::new(config.clone(), shipped(&config, "wall_strike"), 0).unwrap();
    let m = min_tunnel(&truth_series(&strike, 0.1)).clone();
    assert!(
        m.tunnel.distance < -0.02,
        "wall_strike min {}",
        m.tunnel.distance
    );
    assert_eq!(m.tunnel.part, "left_wall");
}

#[test]
fn shipped_truck_loading_dumps_over_the_bed_without_touching() {
    let config = default_config();
    let sim = Simulation::new(config.clone(), shipped(&config, "truck_loading"), 0).unwrap();
    let series = truth_series(&sim, 0.5);
    for t in &series {
        assert!(t.tunnel.distance > 0.05, "tunnel contact at t = {}", t.t);
        assert!(
            t.truck_clearance.distance > 0.1,
            "truck contact at t = {}: {:?}",
            t.t,
            t.truck_clearance
        );
    }
    // While tipped the teeth are over the bed, between the tail and the front wall.
    let dump = sim.truth(19.5);
    let tip_t = sim.truck_in_world(19.5).inverse() * dump.tooth_tip_world;
    assert!(
        tip_t.x > 0.2 && tip_t.x < 5.5 && tip_t.y.abs() < 1.4 && tip_t.z > 2.9,
        "{tip_t}"
    );
    assert!(dump.machine.q2 < -0.9);
}

#[test]
fn the_lidar_sees_the_bucket_where_the_truth_puts_it() {
    let mut config = default_config();
    coarse_clean(&mut config);
    for name in [
        "wall_left",
        "wall_centre",
        "wall_right",
        "near_contact",
        "truck_loading",
    ] {
        let sim = Simulation::new(config.clone(), shipped(&config, name), 0).unwrap();
        let mut t = 0.0;
        while t <= sim.duration() {
            let f = sim.lidar_frame(t);
            let truth = sim.truth(t);
            let lb = sim.lidar().mount();
            let bk = truth.bucket_in_base;
            let on_bucket: Vec<f64> = f
                .points
                .iter()
                .zip(&f.hits)
                .filter(|(_, h)| **h == Hit::Bucket)
                .map(|(p, _)| {
                    let k =
                        bk.inverse() * (lb * Point3::new(p[0] as f64, p[1] as f64, p[2] as f64));
                    sim.lhd().bucket.distance_to_local_point(&k, false)
                })
                .collect();
            assert!(
                on_bucket.len() >= 20,
                "{name} t = {t}: only {} bucket points",
                on_bucket.len()
            );
            assert!(on_bucket.iter().all(|d| *d < 1e-4));
            t += 2.5;
        }
    }
}
