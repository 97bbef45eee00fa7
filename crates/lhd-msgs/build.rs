//! Generates the Rust types of `../../lcmtypes/*.lcm` into `OUT_DIR/lhd_msgs.rs` with `lcm-gen`.
//! Every build sees the current definitions: there is no generated code to forget to refresh.
//!
//! It also generates the conformance corpus of `../lcm-gen/tests/corpus/*.lcm` into
//! `OUT_DIR/corpus.rs`, which only this crate's unit tests include.

use std::path::{Path, PathBuf};

fn lcm_files(dir: &Path) -> Vec<PathBuf> {
    println!("cargo:rerun-if-changed={}", dir.display());
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("cannot list {}: {e}", dir.display()))
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "lcm"))
        .collect();
    files.sort();
    for f in &files {
        println!("cargo:rerun-if-changed={}", f.display());
    }
    files
}

fn generate(files: &[PathBuf], options: &lcm_gen::emit::Options, out: &Path) {
    let schema = lcm_gen::Schema::from_files(files).unwrap_or_else(|e| panic!("{e}"));
    let code = lcm_gen::emit::generate(&schema, options).unwrap_or_else(|e| panic!("{e}"));
    std::fs::write(out, code).unwrap_or_else(|e| panic!("cannot write {}: {e}", out.display()));
}

fn main() {
    let manifest = PathBuf::from(
        std::env::var_os("CARGO_MANIFEST_DIR").expect("cargo sets CARGO_MANIFEST_DIR"),
    );
    let out_dir = PathBuf::from(std::env::var_os("OUT_DIR").expect("cargo sets OUT_DIR"));
    let test_random = Some("#[cfg(test)]".to_owned());

    let types = lcm_files(&manifest.join("../../lcmtypes"));
    let options = lcm_gen::emit::Options {
        random: test_random.clone(),
        ..Default::default()
    };
    generate(&types, &options, &out_dir.join("lhd_msgs.rs"));

    let corpus = lcm_files(&manifest.join("../lcm-gen/tests/corpus"));
    let options = lcm_gen::emit::Options {
        reexport: false,
        random: test_random,
        ..Default::default()
    };
    generate(&corpus, &options, &out_dir.join("corpus.rs"));
}
