//! The Monte Carlo generator: the shipped sets drawn exactly as before the generator moved into
//! this crate (digests computed on main 65deeab with lhd-eval's own generator), determinism,
//! every kind of value, sweeps, and errors that name their key.

use lhd_sim::montecarlo::{generate, is_generator};
use lhd_sim::{RunSpec, Scenario, ScenarioFile, SimConfig};

fn load(path: &str) -> toml::Table {
    let p = format!(
        "{}/../../config/scenarios/{path}",
        env!("CARGO_MANIFEST_DIR")
    );
    toml::from_str(&std::fs::read_to_string(p).expect("file")).expect("toml")
}

fn d(h: &mut u64, b: &[u8]) {
    for &x in b {
        *h ^= x as u64;
        *h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
}

/// The digest lhd-eval's generator was measured with on 65deeab (the fields that existed then).
fn digest(specs: &[RunSpec]) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for s in specs {
        d(&mut h, s.name.as_bytes());
        d(&mut h, s.group.as_bytes());
        d(&mut h, &s.seed.to_le_bytes());
        for x in &s.sim_set {
            d(&mut h, x.as_bytes());
        }
        let sc = &s.scenario;
        d(&mut h, sc.name.as_bytes());
        d(&mut h, sc.description.as_bytes());
        d(&mut h, format!("{:?}", sc.interpolation).as_bytes());
        d(&mut h, &sc.duration.unwrap_or(-1.0).to_bits().to_le_bytes());
        for k in &sc.keyframes {
            d(&mut h, &k.t.to_bits().to_le_bytes());
            for v in [
                k.x,
                k.y,
                k.yaw,
                k.pitch,
                k.roll,
                k.q1,
                k.q2,
                k.truck_x,
                k.truck_y,
                k.truck_yaw,
            ] {
                match v {
                    Some(v) => d(&mut h, &v.to_bits().to_le_bytes()),
                    None => d(&mut h, b"none"),
                }
            }
        }
    }
    h
}

#[test]
fn the_shipped_sets_are_drawn_exactly_as_before() {
    for (file, want) in [
        ("monte_carlo.toml", 0x431b_ee99_7fc7_7f5bu64),
        ("monte_carlo_holdout.toml", 0xf70b_eb4e_bff6_57ab),
    ] {
        let t = load(file);
        assert!(is_generator(&t));
        let specs = generate(&t).unwrap();
        assert_eq!(specs.len(), 200);
        assert_eq!(digest(&specs), want, "{file}");
        assert!(specs.iter().all(|s| s.sweep.is_none()));
        assert!(specs.iter().all(|s| {
            s.scenario
                .keyframes
                .iter()
                .all(|k| k.articulation.is_none())
        }));
    }
}

const GEN: &str = r#"
name = "g"
runs = 40
seed = 9
pose_frame = "rear"
duration = 2.0

[vars]
a = { uniform = [1.0, 2.0] }
n = { normal = [0.0, 0.1] }
k = { integer = [3, 5] }
c = { choice = [-1.0, 1.0] }
b = "a * c + 1"

[[keyframes]]
t = 0.0
x = "b"
articulation = { uniform = [-0.3, 0.3] }
truck_z = { uniform = [0.0, 0.2] }

[[keyframes]]
t = 2.0
x = "b + 2"
truck_pitch = "n"

[sim]
"scene.seed" = { integer = [1, 1000] }
"lidar.pattern" = { choice = ["grid", "multibeam"] }
"lidar.position" = [{ uniform = [-2.1, -1.9] }, 0.0, "a + 0.6"]
"scene.blocky" = { step_height = { uniform = [0.05, 0.3] }, block_size = 0.6 }
"lidars" = { literal = [{ id = "left", position = [1.0, 1.4, 2.2] }] }
"#;

#[test]
fn every_kind_of_value_is_drawn_deterministically() {
    let t: toml::Table = toml::from_str(GEN).unwrap();
    let a = generate(&t).unwrap();
    let b = generate(&t).unwrap();
    assert_eq!(a, b);
    assert_eq!(a.len(), 40);
    let mut seen_multibeam = false;
    let mut seen_grid = false;
    for s in &a {
        let k0 = &s.scenario.keyframes[0];
        let art = k0.articulation.unwrap();
        assert!((-0.3..0.3).contains(&art));
        assert!((0.0..0.2).contains(&k0.truck_z.unwrap()));
        assert_eq!(s.scenario.pose_frame, lhd_sim::scenario::PoseFrame::Rear);
        let set = &s.sim_set;
        let find = |k: &str| {
            set.iter()
                .find(|e| e.starts_with(&format!("{k}=")))
                .unwrap()
        };
        let pos: toml::Table =
            toml::from_str(&find("lidar.position").replacen("lidar.position", "v", 1)).unwrap();
        let p = pos["v"].as_array().unwrap();
        assert_eq!(p.len(), 3);
        assert!((-2.1..-1.9).contains(&p[0].as_float().unwrap()));
        let blocky: toml::Table =
            toml::from_str(&find("scene.blocky").replacen("scene.blocky", "v", 1)).unwrap();
        let h = blocky["v"]["step_height"].as_float().unwrap();
        assert!((0.05..0.3).contains(&h));
        assert_eq!(blocky["v"]["block_size"].as_float(), Some(0.6));
        let seed = find("scene.seed");
        assert!(seed["scene.seed=".len()..].parse::<i64>().is_ok(), "{seed}");
        seen_multibeam |= find("lidar.pattern") == "lidar.pattern=\"multibeam\"";
        seen_grid |= find("lidar.pattern") == "lidar.pattern=\"grid\"";
        assert!(find("lidars").contains("id = \"left\""));
    }
    assert!(seen_grid && seen_multibeam);
    // Runs differ from each other.
    assert_ne!(a[0].scenario, a[1].scenario);
    assert_ne!(a[0].seed, a[1].seed);
}

#[test]
fn a_sweep_repeats_the_same_draws_at_each_level() {
    let mut t: toml::Table = toml::from_str(GEN).unwrap();
    t.insert("runs".into(), toml::Value::Integer(3));
    let sweep: toml::Table = toml::from_str(
        "[[sweep]]\nfactor = \"blocky\"\nkey = \"scene.blocky.step_height\"\nlevels = [0.0, 0.1, 0.2]\n\
         [[sweep]]\nfactor = \"pattern\"\nkey = \"lidar.pattern\"\nlevels = [\"grid\", \"rosette\"]\n",
    )
    .unwrap();
    t.insert("sweep".into(), sweep["sweep"].clone());
    let runs = generate(&t).unwrap();
    assert_eq!(runs.len(), 3 * 3 + 2 * 3);
    let level = |r: &RunSpec| r.sweep.clone().unwrap();
    assert_eq!(level(&runs[0]).factor, "blocky");
    assert_eq!(level(&runs[3]).level, "0.1");
    assert_eq!(runs[3].name, "g/blocky=0.1/000");
    assert_eq!(runs[3].group, "g/blocky");
    // Same draws at every level: the keyframes and seeds of run i agree across levels.
    for i in 0..3 {
        assert_eq!(runs[i].scenario.keyframes, runs[3 + i].scenario.keyframes);
        assert_eq!(runs[i].seed, runs[6 + i].seed);
    }
    // The level is the last override, and replaces a drawn value of the same key.
    assert_eq!(runs[9].sim_set.last().unwrap(), "lidar.pattern=\"grid\"");
    assert_eq!(
        runs[9]
            .sim_set
            .iter()
            .filter(|e| e.starts_with("lidar.pattern="))
            .count(),
        1
    );
}

#[test]
fn malformed_generators_name_the_key() {
    let cases = [
        ("[vars]\na = { uniform = [2.0, 1.0] }", "vars.a.uniform"),
        (
            "[vars]\na = { uniform = [1.0, 2.0], normal = [0.0, 1.0] }",
            "vars.a",
        ),
        ("[vars]\na = \"b * 2\"", "vars.a"),
        ("[[keyframes]]\nt = 1.0\nwarp = 3.0", "keyframes[1].warp"),
        (
            "[sim]\n\"scene.seed\" = { integer = [5, 1] }",
            "sim.\"scene.seed\".integer",
        ),
        ("runs = 0", "runs"),
    ];
    for (extra, key) in cases {
        let text = format!("name = \"m\"\nseed = 1\n[[keyframes]]\nt = 0.0\n{extra}\n");
        let text = if extra.starts_with("runs") {
            format!("{extra}\n{text}")
        } else {
            format!("runs = 1\n{text}")
        };
        let t: toml::Table = toml::from_str(&text).unwrap_or_else(|e| panic!("{text}: {e}"));
        let e = generate(&t).unwrap_err();
        assert_eq!(e.key().map(|k| k.to_string()).as_deref(), Some(key), "{e}");
        let line = lhd_sim::key::line_of(&text, e.key().unwrap()).unwrap();
        assert!(line >= 4 || key == "runs", "{key}: line {line}");
    }
    let t: toml::Table =
        toml::from_str("bogus = 1\nname = \"m\"\nruns = 1\nseed = 1\n[[keyframes]]\nt = 0.0")
            .unwrap();
    assert_eq!(
        generate(&t).unwrap_err().key().unwrap().to_string(),
        "bogus"
    );
}

#[test]
fn generated_runs_build_scenarios() {
    let config: SimConfig = toml::from_str(include_str!("../../../config/sim.toml")).unwrap();
    let t = load("monte_carlo.toml");
    for s in generate(&t).unwrap().iter().take(20) {
        Scenario::new(s.scenario.clone(), config.scene.truck_pose).unwrap();
    }
}

/// The simulator overrides and keyframe fields that switch the factors of issue 16 on.
const FACTORS: [&str; 24] = [
    "scene.blocky",
    "scene.shotcrete",
    "scene.grade",
    "scene.cross_fall",
    "scene.narrowing",
    "scene.bend",
    "scene.pillars",
    "scene.pile.shape",
    "lidar.pattern",
    "lidar.multibeam",
    "lidar.rosette",
    "lidar.azimuth_resolution_deg",
    "lidar.scan_time_s",
    "lidar.beam_divergence_mrad",
    "lidar.dropout_range_50",
    "lidar.return_mode",
    "lidar.dust_density",
    "lidar.position",
    "lidar.clock_offset_s",
    "lidars",
    "truck.variation",
    "truck.payload",
    "truck_pose_source",
    "scene.roughness",
];
const KEYFRAME_FACTORS: [&str; 4] = ["articulation", "truck_z", "truck_pitch", "truck_roll"];

fn keys_of(set: &[String]) -> Vec<String> {
    set.iter()
        .map(|s| s.split_once('=').unwrap().0.to_string())
        .collect()
}

#[test]
fn the_realistic_generators_draw_every_factor_and_vary_it() {
    let mut keys = std::collections::BTreeMap::<String, std::collections::BTreeSet<String>>::new();
    let mut fields = std::collections::BTreeSet::new();
    for file in [
        "realistic/monte_carlo.toml",
        "realistic/monte_carlo_truck.toml",
    ] {
        let runs = generate(&load(file)).unwrap();
        for r in &runs {
            for s in &r.sim_set {
                let (k, v) = s.split_once('=').unwrap();
                keys.entry(k.to_string()).or_default().insert(v.to_string());
            }
            for k in &r.scenario.keyframes {
                for f in KEYFRAME_FACTORS {
                    if let Some(v) = k.clone().field_mut(f).and_then(|v| *v)
                        && v != 0.0
                    {
                        fields.insert(f);
                    }
                }
            }
        }
    }
    for f in FACTORS {
        let values = keys.get(f).unwrap_or_else(|| panic!("{f} is not drawn"));
        assert!(values.len() >= 2, "{f} takes one value only: {values:?}");
    }
    for f in KEYFRAME_FACTORS {
        assert!(fields.contains(f), "keyframe field {f} is not drawn");
    }
    // The held-out sets are the same generators with another seed.
    for (a, b) in [
        (
            "realistic/monte_carlo.toml",
            "realistic/monte_carlo_holdout.toml",
        ),
        (
            "realistic/monte_carlo_truck.toml",
            "realistic/monte_carlo_truck_holdout.toml",
        ),
    ] {
        let (mut ta, tb) = (load(a), load(b));
        assert_ne!(ta["seed"], tb["seed"]);
        ta.insert("seed".into(), tb["seed"].clone());
        ta.insert("name".into(), tb["name"].clone());
        assert_eq!(ta, tb, "{b} is {a} with another seed and name");
        let (ra, rb) = (generate(&load(a)).unwrap(), generate(&tb).unwrap());
        assert_ne!(ra[0].sim_set, rb[0].sim_set);
    }
}

#[test]
fn the_realistic_named_scenarios_use_every_factor() {
    let dir = format!(
        "{}/../../config/scenarios/realistic",
        env!("CARGO_MANIFEST_DIR")
    );
    let suite: toml::Table =
        toml::from_str(&std::fs::read_to_string(format!("{dir}/suite.toml")).unwrap()).unwrap();
    let mut keys = std::collections::BTreeSet::new();
    let mut fields = std::collections::BTreeSet::new();
    let mut rear = false;
    for f in suite["scenarios"].as_array().unwrap() {
        let text = std::fs::read_to_string(format!("{dir}/{}", f.as_str().unwrap())).unwrap();
        let file: ScenarioFile = toml::from_str(&text).unwrap();
        keys.extend(keys_of(&file.sim_set()));
        rear |= file.pose_frame == lhd_sim::scenario::PoseFrame::Rear;
        for k in &file.keyframes {
            for f in KEYFRAME_FACTORS {
                if k.clone()
                    .field_mut(f)
                    .and_then(|v| *v)
                    .is_some_and(|v| v != 0.0)
                {
                    fields.insert(f);
                }
            }
        }
    }
    // The named suite leaves these to the generators: resolution, mount, clock, roughness.
    for f in FACTORS.iter().filter(|f| {
        !matches!(
            **f,
            "lidar.azimuth_resolution_deg"
                | "lidar.position"
                | "lidar.clock_offset_s"
                | "scene.roughness"
                | "lidar.rosette"
        )
    }) {
        assert!(keys.contains(*f), "no named scenario sets {f}");
    }
    assert!(rear, "no scenario places the rear frame");
    assert!(fields.contains("articulation") && fields.contains("truck_pitch"));
}
