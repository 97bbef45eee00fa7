//! Generates the Rust types of `../../lcmtypes/*.lcm` into `OUT_DIR/lhd_msgs.rs` with `lcm-gen`.
//! Every build sees the current definitions: there is no generated code to forget to refresh.

use std::path::PathBuf;

fn main() {
    let dir = PathBuf::from(
        std::env::var_os("CARGO_MANIFEST_DIR").expect("cargo sets CARGO_MANIFEST_DIR"),
    )
    .join("../../lcmtypes");
    println!("cargo:rerun-if-changed={}", dir.display());
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("cannot list {}: {e}", dir.display()))
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "lcm"))
        .collect();
    files.sort();
    for f in &files {
        println!("cargo:rerun-if-changed={}", f.display());
    }
    let schema = lcm_gen::Schema::from_files(&files).unwrap_or_else(|e| panic!("lcmtypes: {e}"));
    let code = lcm_gen::emit::generate(&schema, &lcm_gen::emit::Options::default())
        .unwrap_or_else(|e| panic!("lcmtypes: {e}"));
    let out =
        PathBuf::from(std::env::var_os("OUT_DIR").expect("cargo sets OUT_DIR")).join("lhd_msgs.rs");
    std::fs::write(&out, code).unwrap_or_else(|e| panic!("cannot write {}: {e}", out.display()));
}
