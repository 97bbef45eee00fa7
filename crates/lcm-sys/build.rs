//! Finds liblcm with pkg-config (>= 1.3) and generates the raw bindings with bindgen into
//! `OUT_DIR`. Fails with the Debian packages to install when liblcm or libclang is missing.

use std::env;
use std::path::PathBuf;

const MIN_VERSION: &str = "1.3";

fn main() {
    println!("cargo:rerun-if-changed=wrapper.h");
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-env-changed=PKG_CONFIG_PATH");

    let lib = match pkg_config::Config::new()
        .atleast_version(MIN_VERSION)
        .probe("lcm")
    {
        Ok(lib) => lib,
        Err(e) => panic!(
            "\n\nlcm-sys: could not find liblcm >= {MIN_VERSION} with pkg-config: {e}\n\
             On Debian/Ubuntu install it (lcm.pc needs glib's .pc files too):\n\
             \n    sudo apt-get install liblcm-dev libglib2.0-dev pkg-config\n\n"
        ),
    };

    let mut builder = bindgen::Builder::default()
        .header("wrapper.h")
        .allowlist_function("lcm_.*")
        .allowlist_type("lcm_.*")
        .allowlist_var("LCM_.*")
        .layout_tests(false)
        .parse_callbacks(Box::new(bindgen::CargoCallbacks::new()));
    for dir in &lib.include_paths {
        builder = builder.clang_arg(format!("-I{}", dir.display()));
    }

    // bindgen panics (rather than erroring) when it cannot load libclang: catch that and explain.
    let generated =
        std::panic::catch_unwind(std::panic::AssertUnwindSafe(move || builder.generate()));
    let bindings = match generated {
        Ok(Ok(b)) => b,
        Ok(Err(e)) => panic!(
            "\n\nlcm-sys: bindgen failed on wrapper.h ({e}).\n\
             It needs libclang and the liblcm headers:\n\
             \n    sudo apt-get install libclang-dev liblcm-dev libglib2.0-dev pkg-config\n\n"
        ),
        Err(_) => panic!(
            "\n\nlcm-sys: bindgen could not load libclang.\n\
             Install it (or point LIBCLANG_PATH at it):\n\
             \n    sudo apt-get install libclang-dev\n\n"
        ),
    };

    let out = PathBuf::from(env::var("OUT_DIR").expect("cargo sets OUT_DIR"));
    bindings
        .write_to_file(out.join("bindings.rs"))
        .expect("lcm-sys: could not write bindings.rs to OUT_DIR");
}
