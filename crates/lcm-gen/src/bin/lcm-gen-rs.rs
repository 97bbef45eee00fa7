//! `lcm-gen-rs [-o OUT.rs] [--codec PATH] [--no-reexport] FILE.lcm...`: writes the Rust code
//! for LCM type definitions (the same code `lhd-msgs` generates at build time).

use std::path::PathBuf;
use std::process::ExitCode;

fn usage() -> &'static str {
    "usage: lcm-gen-rs [-o OUT.rs] [--codec CRATE_PATH] [--no-reexport] FILE.lcm...\n\
     Writes Rust types for the LCM definitions (default output: lcmtypes.rs)."
}

fn run() -> Result<(), String> {
    let mut out = PathBuf::from("lcmtypes.rs");
    let mut options = lcm_gen::emit::Options::default();
    let mut files = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "-o" | "--out" => out = args.next().ok_or("-o needs a file name")?.into(),
            "--codec" => options.codec_path = args.next().ok_or("--codec needs a path")?,
            "--no-reexport" => options.reexport = false,
            "-h" | "--help" => {
                println!("{}", usage());
                return Ok(());
            }
            f if f.starts_with('-') => return Err(format!("unknown option {f}\n{}", usage())),
            f => files.push(PathBuf::from(f)),
        }
    }
    if files.is_empty() {
        return Err(usage().to_owned());
    }
    let schema = lcm_gen::Schema::from_files(&files).map_err(|e| e.to_string())?;
    let code = lcm_gen::emit::generate(&schema, &options).map_err(|e| e.to_string())?;
    std::fs::write(&out, code).map_err(|e| format!("cannot write {}: {e}", out.display()))?;
    eprintln!(
        "lcm-gen-rs: {} types -> {}",
        schema.structs().len(),
        out.display()
    );
    Ok(())
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("lcm-gen-rs: {e}");
            ExitCode::FAILURE
        }
    }
}
