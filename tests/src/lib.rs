//! Helpers for the system tests in `tests/tests/`: locate the workspace's built binaries.
#![warn(missing_docs)]

use std::path::PathBuf;

/// The directory holding the workspace's binaries for the profile the tests were built with
/// (`target/debug` or `target/release`). The test scripts build every binary before running tests.
pub fn bin_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("current_exe");
    // target/<profile>/deps/<test-binary>
    let deps = exe.parent().expect("deps dir");
    deps.parent().expect("profile dir").to_path_buf()
}

/// Path of the workspace binary `name`; panics with the command to run when it was not built.
pub fn bin(name: &str) -> PathBuf {
    let p = bin_dir().join(name);
    assert!(
        p.exists(),
        "{} not built: run `cargo build --workspace --bins` first (scripts/test.sh does)",
        p.display()
    );
    p
}
