//! Per-target ray-cast cost, single thread: a profiling aid for the LiDAR model.
use std::time::Instant;

use lhd_sim::lidar::Target;
use lhd_sim::{Hit, Scenario, ScenarioFile, SimConfig, Simulation};
use nalgebra::Isometry3;

fn main() {
    let config: SimConfig =
        toml::from_str(&std::fs::read_to_string("config/sim.toml").expect("config"))
            .expect("config");
    let file: ScenarioFile =
        toml::from_str(&std::fs::read_to_string("config/scenarios/truck_loading.toml").expect("s"))
            .expect("s");
    let sim = Simulation::new(
        config.clone(),
        Scenario::new(file, config.scene.truck_pose).unwrap(),
        1,
    )
    .unwrap();
    let t = 14.0;
    let p = sim.lhd_poses(t);
    let id = Isometry3::identity();
    let all = [
        (
            "tunnel",
            Target {
                mesh: &sim.scene().tunnel,
                pose: id,
                hit: Hit::Tunnel,
            },
        ),
        (
            "pile",
            Target {
                mesh: &sim.scene().pile,
                pose: id,
                hit: Hit::Pile,
            },
        ),
        (
            "truck",
            Target {
                mesh: &sim.truck().mesh,
                pose: sim.truck_in_world(t),
                hit: Hit::Truck,
            },
        ),
        (
            "chassis",
            Target {
                mesh: &sim.lhd().chassis,
                pose: p.base,
                hit: Hit::Chassis,
            },
        ),
        (
            "boom",
            Target {
                mesh: &sim.lhd().boom,
                pose: p.boom,
                hit: Hit::Boom,
            },
        ),
        (
            "bucket",
            Target {
                mesh: &sim.lhd().bucket,
                pose: p.bucket,
                hit: Hit::Bucket,
            },
        ),
    ];
    let wl = sim.lidar_in_world(t);
    {
        use parry3d_f64::query::{Ray, RayCast};
        let mesh = &sim.scene().tunnel;
        let o = nalgebra::Point3::from(wl.translation.vector);
        let dirs: Vec<_> = sim
            .lidar()
            .directions()
            .iter()
            .map(|d| wl.rotation * d)
            .collect();
        let (mut tp, mut tm) = (std::time::Duration::MAX, std::time::Duration::MAX);
        let mut maxdiff = 0.0f64;
        for _ in 0..5 {
            let t0 = Instant::now();
            let a: Vec<_> = dirs
                .iter()
                .map(|d| mesh.cast_local_ray(&Ray::new(o, *d), 30.0, true))
                .collect();
            tp = tp.min(t0.elapsed());
            let t0 = Instant::now();
            let b: Vec<_> = dirs
                .iter()
                .map(|d| lhd_sim::lidar::cast_ray_mesh(mesh, &o, d, 30.0))
                .collect();
            tm = tm.min(t0.elapsed());
            for (x, y) in a.iter().zip(&b) {
                maxdiff = maxdiff.max((x.unwrap_or(-1.0) - y.unwrap_or(-1.0)).abs());
            }
        }
        println!("parry {tp:?} mine {tm:?} max diff {maxdiff:e}");
    }
    for (name, tg) in &all {
        let tg = [*tg];
        let prep = lhd_sim::lidar::Lidar::prepare(&tg);
        let mut best = std::time::Duration::MAX;
        let mut hits = 0;
        for _ in 0..5 {
            let t0 = Instant::now();
            hits = 0;
            for d in sim.lidar().directions().iter() {
                if sim.lidar().cast_exact(&wl, d, &prep).is_some() {
                    hits += 1;
                }
            }
            best = best.min(t0.elapsed());
        }
        println!("{name:8} {:?} hits {hits}", best);
    }
}
