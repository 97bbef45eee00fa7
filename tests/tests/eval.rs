//! `lhd-eval` end to end: short in-process runs of a wall strike and of a clear pass, their JSON
//! checked against the truth they must reflect.

use std::path::Path;
use std::process::Command;

use serde_json::Value;

/// A 2 s piece of the wall strike: the bucket's front-left corner swings into the rough left wall.
const STRIKE: &str = r#"
name = "short_strike"
interpolation = "smoothstep"
[[keyframes]]
t = 0.0
x = -1.0
y = 0.55
yaw = 0.07
[[keyframes]]
t = 1.0
x = 0.0
yaw = 0.12
[[keyframes]]
t = 2.0
x = 1.0
yaw = 0.07
"#;

/// 1 s on the centre line with the boom level: about a metre from every wall.
const CLEAR: &str = r#"
name = "short_clear"
[[keyframes]]
t = 0.0
x = 0.0
y = 0.0
q1 = 0.0
q2 = 0.0
[[keyframes]]
t = 1.0
x = 0.5
"#;

fn eval(dir: &Path, args: &[&str]) -> Value {
    let out = Command::new(lhd_system_tests::bin("lhd-eval"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("run lhd-eval");
    assert!(
        out.status.success(),
        "lhd-eval {args:?} failed: {}\n{}",
        String::from_utf8_lossy(&out.stderr),
        String::from_utf8_lossy(&out.stdout)
    );
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "lhd-eval --json printed no JSON ({e}): {}",
            String::from_utf8_lossy(&out.stdout)
        )
    })
}

/// The element of the array `v[list]` whose `key` is `value`.
fn find<'a>(v: &'a Value, list: &str, key: &str, value: &str) -> &'a Value {
    v[list]
        .as_array()
        .unwrap_or_else(|| panic!("no array {list} in {v}"))
        .iter()
        .find(|r| r[key] == value)
        .unwrap_or_else(|| panic!("no {key} = {value} in {list} of {v}"))
}

fn run<'a>(rep: &'a Value, name: &str) -> &'a Value {
    find(rep, "runs", "name", name)
}

fn det<'a>(run: &'a Value, variant: &str, detector: &str) -> &'a Value {
    run["detectors"]
        .as_array()
        .expect("detectors array")
        .iter()
        .find(|d| d["variant"] == variant && d["detector"] == detector)
        .unwrap_or_else(|| panic!("no {variant}/{detector} in {run}"))
}

fn n(v: &Value, key: &str) -> u64 {
    v[key]
        .as_u64()
        .unwrap_or_else(|| panic!("{key} is not a count in {v}"))
}

#[test]
fn strike_is_caught_and_clear_pass_raises_nothing() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("strike.toml"), STRIKE).unwrap();
    std::fs::write(dir.path().join("clear.toml"), CLEAR).unwrap();
    // The shipped world, dust included.
    let rep = eval(
        dir.path(),
        &[
            "--json",
            "--out",
            "report.json",
            "strike.toml",
            "clear.toml",
        ],
    );
    // --out wrote the same report.
    let saved: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("report.json")).unwrap())
            .unwrap();
    assert_eq!(saved["runs"], rep["runs"]);

    // The documented fields, for every detector row.
    for r in rep["runs"].as_array().unwrap() {
        for key in [
            "name",
            "group",
            "seed",
            "duration_s",
            "tooth_tip",
            "detectors",
        ] {
            assert!(!r[key].is_null(), "run lacks {key}: {r}");
        }
        for d in r["detectors"].as_array().unwrap() {
            for key in [
                "frames",
                "truth_alarm_frames",
                "flagged",
                "missed",
                "fault_in_alarm",
                "false_alarms",
                "warnings",
                "faults",
                "alarm_episodes",
                "caught_episodes",
            ] {
                n(d, key);
            }
            assert!(d["false_alarm_rate"].is_f64(), "{d}");
            for key in ["mean", "p95_abs", "max_abs", "n"] {
                assert!(
                    d["clearance_error"].get(key).is_some(),
                    "clearance_error lacks {key}: {d}"
                );
            }
            assert!(d.get("latency_max").is_some());
            // The counts are consistent with their definitions.
            assert_eq!(
                n(d, "truth_alarm_frames"),
                n(d, "flagged") + n(d, "missed") + n(d, "fault_in_alarm"),
                "{d}"
            );
        }
    }
    assert!(
        rep["groups"]
            .as_array()
            .unwrap()
            .iter()
            .any(|g| g["group"] == "all")
    );

    // The strike: the truth says collision, and the default tunnel detector raises COLLISION
    // during it. The rock beside the bucket's lower front corner is hidden from the LiDAR by the
    // bucket's own side plate; the detector continues the visible rock into that shadow (see the
    // README's results, and `sweep_reports_each_value` for what happens without it). Any missed
    // frames must be listed with their true clearances.
    let strike = run(&rep, "short_strike");
    let tunnel = det(strike, "default", "tunnel");
    assert_eq!(n(tunnel, "frames"), 21, "2 s at 10 Hz, both ends: {tunnel}");
    assert!(
        n(tunnel, "truth_alarm_frames") >= 5,
        "the strike must put the truth below the threshold: {tunnel}"
    );
    assert!(n(tunnel, "flagged") >= 1, "{tunnel}");
    assert!(n(tunnel, "alarm_episodes") >= 1);
    assert_eq!(
        n(tunnel, "caught_episodes"),
        n(tunnel, "alarm_episodes"),
        "an alarm episode went unnoticed: {tunnel}"
    );
    assert!(tunnel["latency_max"].as_f64().unwrap() <= 1.0, "{tunnel}");
    assert!(
        tunnel["min_truth"].as_f64().unwrap() < 0.0,
        "a strike penetrates: {tunnel}"
    );
    assert_eq!(n(tunnel, "false_alarms"), 0, "{tunnel}");
    // Missed frames are listed with their truth.
    let examples = tunnel["missed_examples"].as_array().unwrap();
    assert_eq!(examples.len() as u64, n(tunnel, "missed").min(10));
    // The tooth tip from the kinematics is close to the truth (the shipped sensors: 0.05 deg).
    let tip = &strike["tooth_tip"]["all"];
    assert!(n(tip, "n") > 90, "{tip}");
    assert!(
        tip["max"].as_f64().unwrap() < 0.05,
        "tooth-tip error above 5 cm: {tip}"
    );

    // The clear pass: no truth alarm, no false alarm, no fault from the default configuration.
    let clear = run(&rep, "short_clear");
    for d in ["tunnel", "truck"] {
        let s = det(clear, "default", d);
        assert!(n(s, "frames") > 0, "{s}");
        assert_eq!(n(s, "truth_alarm_frames"), 0, "{s}");
        assert_eq!(n(s, "false_alarms"), 0, "{s}");
        assert_eq!(n(s, "faults"), 0, "{s}");
    }
    // The truck detector judged every 50 Hz sample.
    assert_eq!(n(det(clear, "default", "truck"), "frames"), 51);
}

#[test]
fn bad_scenario_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("bad.toml"),
        "name = \"bad\"\nkeyframes = []\n",
    )
    .unwrap();
    let out = Command::new(lhd_system_tests::bin("lhd-eval"))
        .args(["--json", "bad.toml"])
        .current_dir(dir.path())
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("no keyframes"), "{err}");
}

/// A sweep of the hidden-rock continuation over the strike: without it the rock beside the
/// bucket's front corner, hidden behind the bucket, is missed at the start of the strike; with it
/// (the default) nothing is missed.
#[test]
fn sweep_reports_each_value() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("strike.toml"), STRIKE).unwrap();
    let rep = eval(
        dir.path(),
        &[
            "sweep",
            "--param",
            "tunnel:tunnel.shadow.enabled",
            "--values",
            "true,false",
            "--json",
            "--sim-set",
            "lidar.dust_density=0.0",
            "strike.toml",
        ],
    );
    assert_eq!(rep["param"], "tunnel:tunnel.shadow.enabled");
    let points = rep["points"].as_array().unwrap();
    assert_eq!(points.len(), 2);
    let missed = |i: usize| {
        let d = &points[i]["detectors"][0];
        assert_eq!(d["detector"], "tunnel");
        assert!(n(d, "truth_alarm_frames") >= 5, "{d}");
        n(d, "missed")
    };
    assert_eq!(missed(0), 0, "the continuation catches the whole strike");
    assert!(missed(1) > 0, "without it the strike's start is missed");
}

/// 4 s of `config/scenarios/realistic/pile_dig.toml`: the level bucket lowered onto the floor
/// and driven into a cone-shaped ore pile, the walls about 1 m away.
const DIG: &str = r#"
name = "short_dig"
interpolation = "smoothstep"
[[keyframes]]
t = 0.0
x = -18.0
y = 0.0
yaw = 3.14159
q1 = -0.45
q2 = 0.42
[[keyframes]]
t = 4.0
x = -21.0
q1 = -0.49
q2 = 0.47
[sim]
"scene.pile.shape" = "cone"
"scene.pile.height" = 2.4
"#;

fn class<'a>(det: &'a Value, name: &str) -> &'a Value {
    find(det, "classes", "class", name)
}

/// Digging into the pile with the cutting edge on the floor is loading, not a collision: by
/// default the floor and the pile are working surfaces, reported per class and never scored as
/// missed alarms; listed as hazards, the same frames are truth alarms.
#[test]
fn working_surfaces_are_reported_per_class_not_scored() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("dig.toml"), DIG).unwrap();
    let rep = eval(dir.path(), &["--json", "dig.toml"]);
    let tunnel = det(run(&rep, "short_dig"), "default", "tunnel");
    let pile = class(tunnel, "pile");
    assert_eq!(pile["hazard"], false, "{pile}");
    let contacts = n(pile, "contact_frames");
    assert!(contacts >= 5, "the bucket is in the pile: {pile}");
    assert_eq!(class(tunnel, "walls")["hazard"], true);
    assert_eq!(
        n(tunnel, "truth_alarm_frames"),
        0,
        "the walls and roof stay clear: {tunnel}"
    );

    let all = eval(
        dir.path(),
        &[
            "--set",
            r#"scoring.hazards=["walls", "roof", "floor", "pile", "truck"]"#,
            "--json",
            "dig.toml",
        ],
    );
    let tunnel = det(run(&all, "short_dig"), "default", "tunnel");
    assert_eq!(class(tunnel, "pile")["hazard"], true);
    assert!(
        n(tunnel, "truth_alarm_frames") >= contacts,
        "every pile contact is a truth alarm now: {tunnel}"
    );
}

/// A two-factor sensitivity file: each level of each factor reported, in the file's order; a
/// LiDAR tipped 0.3 rad down loses the bucket (FAULT) where the level one does not.
#[test]
fn sensitivity_reports_each_factor_and_level() {
    const SWEEPS: &str = r#"
name = "sens"
runs = 1
seed = 5
duration = 1.0
[vars]
x0 = { uniform = [-1.0, 1.0] }
[[keyframes]]
t = 0.0
x = "x0"
y = 0.0
q1 = 0.0
q2 = 0.0
[[keyframes]]
t = 1.0
x = "x0 + 0.5"
[[sweep]]
factor = "mount_pitch"
key = "lidar.rpy"
levels = [[0.0, 0.0, 0.0], [0.0, 0.3, 0.0]]
[[sweep]]
factor = "dust"
key = "lidar.dust_density"
levels = [0.0, 0.02]
"#;
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("sens.toml"), SWEEPS).unwrap();
    let rep = eval(
        dir.path(),
        &["sensitivity", "--json", "--plots", "plots", "sens.toml"],
    );
    let factors = rep["factors"].as_array().expect("factors");
    let names: Vec<&str> = factors
        .iter()
        .map(|f| f["factor"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["mount_pitch", "dust"]);
    let levels = |f: &Value| -> Vec<String> {
        f["levels"]
            .as_array()
            .unwrap()
            .iter()
            .map(|l| l["value"].as_str().unwrap().to_string())
            .collect()
    };
    assert_eq!(levels(&factors[1]), ["0.0", "0.02"]);
    let tunnel_faults = |level: usize| {
        let d = find(
            &factors[0]["levels"][level],
            "detectors",
            "detector",
            "tunnel",
        );
        (n(d, "faults"), n(d, "frames"))
    };
    let (level, tipped) = (tunnel_faults(0), tunnel_faults(1));
    assert_eq!(level.0, 0, "the level LiDAR sees the bucket: {level:?}");
    assert!(
        tipped.0 * 2 > tipped.1,
        "tipped down it does not: {tipped:?}"
    );
    let png = dir.path().join("plots/sensitivity.png");
    let bytes = std::fs::read(&png).expect("sensitivity.png written");
    assert!(bytes.starts_with(b"\x89PNG"), "{} is a PNG", png.display());
}
