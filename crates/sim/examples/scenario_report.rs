//! Prints the ground truth of a scenario over time, by class, and each frame's timing: a tool
//! for tuning scenario files. The scenario's `[sim]` overrides are applied over
//! `config/sim.toml`.
//! `cargo run -p lhd-sim --release --example scenario_report -- FILE [STEP] [--frames]`
use std::time::Instant;

use lhd_sim::scene::Class;
use lhd_sim::{Scenario, ScenarioFile, SimConfig, Simulation};

/// Sets the dotted key `key` of `table` to `value` (creating tables on the way).
fn set(table: &mut toml::Table, key: &str, value: toml::Value) {
    let parts: Vec<&str> = key.split('.').collect();
    let (last, parents) = parts.split_last().expect("a key");
    let mut cur = table;
    for p in parents {
        cur = cur
            .entry(p.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()))
            .as_table_mut()
            .expect("a table");
    }
    cur.insert(last.to_string(), value);
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let path = args
        .get(1)
        .expect("usage: scenario_report FILE [STEP] [--frames]");
    let step: f64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(0.5);
    let frames = args.iter().any(|a| a == "--frames");
    let mut table: toml::Table =
        toml::from_str(&std::fs::read_to_string("config/sim.toml").expect("config/sim.toml"))
            .expect("config");
    let mut file: ScenarioFile =
        toml::from_str(&std::fs::read_to_string(path).expect("scenario")).expect("scenario");
    for (k, v) in std::mem::take(&mut file.sim) {
        set(&mut table, &k, v);
    }
    let config: SimConfig = toml::Value::Table(table).try_into().expect("config");
    let t0 = Instant::now();
    let sim = Simulation::new(
        config.clone(),
        Scenario::new(file, config.scene.truck_pose).expect("scenario"),
        1,
    )
    .expect("sim");
    println!("build {:?}, {:?}", t0.elapsed(), sim.scene());
    let mut t = 0.0;
    let mut mins = [f64::INFINITY; 6];
    while t <= sim.duration() + 1e-9 {
        let tr = sim.truth(t);
        let m = tr.machine;
        let mut line = format!(
            "t {t:5.1} x {:6.2} y {:5.2} z {:5.2} yaw {:5.2} pitch {:5.3} art {:5.2} q1 {:5.2} q2 {:5.2} |",
            m.x, m.y, m.z, m.yaw, m.pitch, m.articulation, m.q1, m.q2
        );
        for (i, c) in Class::ALL.iter().enumerate() {
            let d = tr.classes.get(*c);
            mins[i] = mins[i].min(d.distance);
            line += &format!(" {} {:6.3} {:10}", c.name(), d.distance, d.part);
        }
        if frames {
            let f0 = Instant::now();
            let fs = sim.lidar_frames(t);
            line += &format!(
                " | {} pts {:?}",
                fs.iter().map(|f| f.points.len()).sum::<usize>(),
                f0.elapsed()
            );
        }
        println!("{line}");
        t += step;
    }
    let names: Vec<String> = Class::ALL
        .iter()
        .zip(mins)
        .map(|(c, d)| format!("{} {d:.3}", c.name()))
        .collect();
    println!("min: {}", names.join(", "));
}
