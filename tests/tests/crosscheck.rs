//! The cross-check, in CI, for every named scenario: the real programs over a private bus
//! against the in-process path (`lhd-eval crosscheck`): every frame and every angle sample of
//! the scenario judged by both, the same state, clearances within 1 mm. Each test runs alone
//! (`.config/nextest.toml`): the live programs need the machine's two cores at their rates.

use std::path::Path;
use std::process::Command;

fn crosscheck(scenario: &str) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let dir = tempfile::tempdir().unwrap();
    let out_json = dir.path().join("check.json");
    let out = Command::new(lhd_system_tests::bin("lhd-eval"))
        .arg("--config")
        .arg(root.join("config/eval.toml"))
        .arg("crosscheck")
        .arg("--out")
        .arg(&out_json)
        .arg(
            root.join("config/scenarios")
                .join(format!("{scenario}.toml")),
        )
        .output()
        .expect("run lhd-eval crosscheck");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    eprintln!("{stdout}");
    assert!(
        out.status.success(),
        "{scenario}: the programs and the in-process path disagree:\n{stdout}\n{stderr}"
    );
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out_json).unwrap()).unwrap();
    let checks = report.as_array().unwrap();
    assert_eq!(checks.len(), 1);
    for d in checks[0]["detectors"].as_array().unwrap() {
        let n = |k: &str| d[k].as_u64().unwrap();
        // Every sample of the scenario, both ends: 10 Hz frames, 50 Hz angle samples.
        assert!(n("matched") > 0, "{d}");
        assert_eq!(n("matched"), n("in_process"), "{d}");
        assert_eq!(n("state_differs") + n("clearance_differs"), 0, "{d}");
        assert!(d["max_clearance_diff"].as_f64().unwrap() <= 0.001, "{d}");
    }
}

macro_rules! crosscheck_tests {
    ($($name:ident),* $(,)?) => {
        $(
            #[test]
            fn $name() {
                crosscheck(stringify!($name));
            }
        )*
    };
}

mod crosscheck {
    use super::crosscheck;
    crosscheck_tests!(
        wall_left,
        wall_centre,
        wall_right,
        truck_loading,
        near_contact,
        wall_strike,
        truck_lower_onto_walls,
    );
}
