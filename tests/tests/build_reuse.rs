//! `scripts/test.sh` after `scripts/demo.sh` must not compile the programs again: the demo's
//! `cargo build --workspace --bins` and the tests' build must resolve every shared crate with
//! the same features (feature resolver 1), and build scripts must use the dependencies' build
//! settings (a crate used by both, such as itertools for bindgen and criterion, is then one
//! build). Measured before (resolver 3): the test build after the demo's compiled 68 crates again,
//! 15.6 min on the 2-core test machine; after: only test-only crates and the tests, 4.6 min.

use std::collections::{BTreeMap, BTreeSet};
use std::process::Command;

const ROOT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/..");

/// `package version` -> the feature sets it is built with, as `cargo tree` resolves them for
/// the given kinds of dependencies.
fn features(edges: &str) -> BTreeMap<String, BTreeSet<String>> {
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let out = Command::new(cargo)
        .current_dir(ROOT)
        .args([
            "tree",
            "--workspace",
            "--prefix",
            "none",
            "-f",
            "{p}|{f}",
            "-e",
            edges,
        ])
        .output()
        .expect("cargo tree");
    assert!(
        out.status.success(),
        "cargo tree: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut m: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for line in String::from_utf8_lossy(&out.stdout).lines() {
        let line = line.trim_end_matches(" (*)");
        let Some((pkg, f)) = line.split_once('|') else {
            continue;
        };
        // `name vX.Y.Z (path)` -> `name vX.Y.Z`
        let pkg: String = pkg.split(" (").next().unwrap_or(pkg).trim().to_owned();
        m.entry(pkg).or_default().insert(f.trim().to_owned());
    }
    m
}

#[test]
fn programs_and_tests_resolve_the_same_features() {
    let programs = features("normal,build");
    let tests = features("normal,build,dev");
    assert!(programs.len() > 100, "{} packages", programs.len());
    let differ: Vec<String> = programs
        .iter()
        .filter_map(|(pkg, f)| {
            let t = tests.get(pkg)?;
            (t != f).then(|| format!("{pkg}: programs {f:?}, tests {t:?}"))
        })
        .collect();
    assert!(
        differ.is_empty(),
        "crates the test build would compile again after the demo's:\n{}",
        differ.join("\n")
    );
}

#[test]
fn build_scripts_are_built_like_the_dependencies() {
    let text = std::fs::read_to_string(format!("{ROOT}/Cargo.toml")).expect("Cargo.toml");
    let manifest: toml::Table = toml::from_str(&text).expect("TOML");
    assert_eq!(
        manifest["workspace"]["resolver"].as_str(),
        Some("1"),
        "feature resolver 1: dev-dependencies' features for every build"
    );
    let dev = &manifest["profile"]["dev"];
    let deps = &dev["package"]["*"];
    let build = &dev["build-override"];
    for key in ["opt-level", "debug"] {
        let of_deps = deps.get(key).or_else(|| dev.get(key));
        assert_eq!(
            build.get(key),
            of_deps,
            "[profile.dev.build-override] {key} must be the dependencies' ({of_deps:?})"
        );
    }
}
