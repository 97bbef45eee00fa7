//! The `lcm-gen-rs` binary writes what the library generates, and fails with the file and line
//! of a bad definition.

use std::process::Command;

#[test]
fn writes_the_same_code_as_the_library() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let lcmtypes = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../lcmtypes");
    let mut files: Vec<_> = std::fs::read_dir(&lcmtypes)
        .expect("lcmtypes")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|x| x == "lcm"))
        .collect();
    files.sort();
    let out = tmp.path().join("types.rs");
    let status = Command::new(env!("CARGO_BIN_EXE_lcm-gen-rs"))
        .arg("-o")
        .arg(&out)
        .args(&files)
        .status()
        .expect("run");
    assert!(status.success());
    let written = std::fs::read_to_string(&out).expect("output");
    let schema = lcm_gen::Schema::from_files(&files).expect("schema");
    let expected =
        lcm_gen::emit::generate(&schema, &lcm_gen::emit::Options::default()).expect("generate");
    assert_eq!(written, expected);
    assert!(written.contains("pub struct PointCloud {"));
    assert!(written.contains("pub const FAULT: i8 = 3;"));
}

#[test]
fn reports_bad_definitions_with_file_and_line() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let bad = tmp.path().join("bad.lcm");
    std::fs::write(&bad, "package p;\nstruct a_t {\n    float v[n];\n}\n").expect("write");
    let out = Command::new(env!("CARGO_BIN_EXE_lcm-gen-rs"))
        .arg("-o")
        .arg(tmp.path().join("x.rs"))
        .arg(&bad)
        .output()
        .expect("run");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains(&format!(
            "{}:3: array `v`: unknown length member `n`",
            bad.display()
        )),
        "{err}"
    );
    assert!(!tmp.path().join("x.rs").exists());
}
