//! Our parser and fingerprints against upstream `lcm-gen` (installed on the machine, the
//! oracle): random schemas get the base hashes `lcm-gen -c` writes, and definitions upstream
//! rejects we reject too, with the file and line in the message.

use std::path::Path;
use std::process::Command;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn upstream_accepts(dir: &Path, src: &str) -> bool {
    let file = dir.join("t.lcm");
    std::fs::write(&file, src).expect("write");
    let out = Command::new("lcm-gen")
        .arg("-c")
        .arg("--c-cpath")
        .arg(dir)
        .arg("--c-hpath")
        .arg(dir)
        .arg(&file)
        .output()
        .expect("run lcm-gen (apt-get install liblcm-bin)");
    out.status.success()
}

fn ours(src: &str) -> Result<lcm_gen::Schema, lcm_gen::Error> {
    lcm_gen::Schema::from_sources(&[("t.lcm".into(), src.to_owned())])
}

#[test]
fn we_reject_what_upstream_rejects() {
    let tmp = tempfile::tempdir().expect("tempdir");
    // (definition, line our error names)
    let cases = [
        ("struct a_t {\n int32_t x;\n int32_t x;\n}", 3),
        ("struct a_t {\n float v[n];\n int32_t n;\n}", 2),
        ("struct a_t {\n double n;\n float v[n];\n}", 3),
        ("struct a_t {\n int32_t n[2];\n float v[n];\n}", 3),
        ("struct a_t {\n const int8_t A = 200;\n}", 2),
        ("struct a_t {\n const int16_t A = 40000;\n}", 2),
        ("struct a_t {\n const float F = 1e39;\n}", 2),
        ("struct a_t {\n const int32_t X = 1.5;\n}", 2),
        ("struct a_t {\n const string S = 1;\n}", 2),
        ("struct a_t {\n const boolean B = 1;\n}", 2),
        ("struct a_t {\n int32_t x\n}", 3),
        ("struct a_t {\n int32_t x;\n};", 3),
        ("struct a_t {\n int32_t x;", 2),
        ("struct a_t {\n int32_t 9x;\n}", 2),
        ("struct a_t {\n int32_t n;\n float v[n][0];\n}", 3),
        ("struct a_t {\n int8_t v[0];\n}", 2),
        (
            "package p;\nstruct a_t { int32_t x; }\nstruct a_t { int32_t y; }",
            3,
        ),
        ("int32_t x;", 1),
    ];
    for (src, line) in cases {
        assert!(
            !upstream_accepts(tmp.path(), src),
            "upstream accepts {src:?}"
        );
        let err = ours(src).expect_err(src).to_string();
        assert!(
            err.starts_with(&format!("t.lcm:{line}: ")),
            "{src:?}: {err}"
        );
    }
}

#[test]
fn where_we_are_stricter_than_upstream() {
    // Upstream lcm-gen 1.3.1 accepts these and produces code that does not compile or
    // silently means something else; we reject them with a reason.
    let tmp = tempfile::tempdir().expect("tempdir");
    let cases = [
        (
            "struct a_t { int8_t v[3abc]; }",
            "invalid constant size `3abc`",
        ),
        ("struct a_t { b_t b; }", "unknown type b_t"),
        ("struct a_t { a_t a; }", "contains itself by value"),
        (
            "struct a_t { int32_t n; b_t b[2]; }\nstruct b_t { a_t a; }",
            "contains itself by value",
        ),
        (
            "struct a_t { const int64_t X = 0xffffffffffffffff; }",
            "expected an integer value",
        ),
        ("struct a_t { int x; }", "unknown type `int`"),
        ("struct a_t { uint8_t x; }", "unknown type `uint8_t`"),
        ("struct a_t { int32_t x-y; }", "invalid member name `x-y`"),
    ];
    for (src, want) in cases {
        assert!(
            upstream_accepts(tmp.path(), src),
            "upstream rejects {src:?} (update this list)"
        );
        let err = ours(src).expect_err(src).to_string();
        assert!(err.contains(want), "{src:?}: {err}");
    }
    // And both accept what is merely unusual.
    for src in [
        "struct a_t { const double D = nan; }",
        "struct a_t { int8_t v[0x10], w[010]; }",
        "package a.b.c; struct x_t { int64_t t; }",
        "struct a_t { int32_t n; a_t kids[n]; }",
        "/* only */ // comments\nstruct a_t { int8_t x; } // done\n",
    ] {
        assert!(
            upstream_accepts(tmp.path(), src),
            "upstream rejects {src:?}"
        );
        ours(src).unwrap_or_else(|e| panic!("{src:?}: {e}"));
    }
}

const PRIMS: [&str; 9] = [
    "int8_t", "int16_t", "int32_t", "int64_t", "float", "double", "string", "boolean", "byte",
];
const INTS: [&str; 4] = ["int8_t", "int16_t", "int32_t", "int64_t"];

/// A random package of `n` structs; later structs may use earlier ones.
fn random_schema(rng: &mut ChaCha8Rng, index: usize) -> String {
    let mut src = format!("package rnd{index};\n");
    let n_structs = rng.random_range(1..=4);
    for s in 0..n_structs {
        let _ = s;
        src.push_str(&format!("struct s{s}_t {{\n"));
        let mut ints: Vec<String> = Vec::new();
        let n_members = rng.random_range(0..=12);
        for m in 0..n_members {
            let name = match rng.random_range(0..20) {
                // Upstream lcm-gen 1.3.1 aborts ("buffer overflow detected") on identifiers
                // of about 110 characters or more, so the long ones stay below that.
                0 => format!("m{m}_{}", "x".repeat(rng.random_range(40..90))),
                _ => format!("m{m}"),
            };
            let ty = if s > 0 && rng.random_bool(0.2) {
                format!("s{}_t", rng.random_range(0..s))
            } else if rng.random_bool(0.3) {
                INTS[rng.random_range(0..4)].to_owned()
            } else {
                PRIMS[rng.random_range(0..PRIMS.len())].to_owned()
            };
            let mut dims = String::new();
            for _ in 0..rng
                .random_range(0..=3usize)
                .saturating_sub(usize::from(rng.random_bool(0.5)))
            {
                if !ints.is_empty() && rng.random_bool(0.5) {
                    dims.push_str(&format!("[{}]", ints[rng.random_range(0..ints.len())]));
                } else {
                    let size: u32 = rng.random_range(1..300);
                    dims.push_str(&match rng.random_range(0..3) {
                        0 => format!("[{size:#x}]"),
                        1 => format!("[0{size:o}]"),
                        _ => format!("[{size}]"),
                    });
                }
            }
            if dims.is_empty() && INTS.contains(&ty.as_str()) {
                ints.push(name.clone());
            }
            src.push_str(&format!("    {ty} {name}{dims};\n"));
        }
        if rng.random_bool(0.3) {
            src.push_str("    const int32_t K = 7;\n");
        }
        src.push_str("}\n");
    }
    src
}

#[test]
fn random_schemas_have_lcm_gen_base_hashes() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let mut rng = ChaCha8Rng::seed_from_u64(0x1c6);
    let mut files = Vec::new();
    let mut sources = Vec::new();
    for i in 0..150 {
        let src = random_schema(&mut rng, i);
        let path = tmp.path().join(format!("rnd{i}.lcm"));
        std::fs::write(&path, &src).expect("write");
        sources.push((path.clone(), src));
        files.push(path);
    }
    let out_dir = tmp.path().join("c");
    std::fs::create_dir_all(&out_dir).expect("mkdir");
    let out = Command::new("lcm-gen")
        .arg("-c")
        .arg("--c-cpath")
        .arg(&out_dir)
        .arg("--c-hpath")
        .arg(&out_dir)
        .args(&files)
        .output()
        .expect("run lcm-gen");
    assert!(
        out.status.success(),
        "lcm-gen: {}",
        String::from_utf8_lossy(&out.stdout)
    );
    let schema =
        lcm_gen::Schema::from_sources(&sources).expect("our parser accepts the random schemas");
    let mut compared = 0;
    for s in schema.structs() {
        let c =
            std::fs::read_to_string(out_dir.join(format!("{}_{}.c", s.name.package, s.name.name)))
                .expect(".c file");
        let marker = "uint64_t hash = (uint64_t)0x";
        let at = c.find(marker).expect("hash line") + marker.len();
        let hex: String = c[at..]
            .chars()
            .take_while(char::is_ascii_hexdigit)
            .collect();
        assert_eq!(
            lcm_gen::fingerprint::base_hash(s),
            u64::from_str_radix(&hex, 16).expect("hex"),
            "base hash of {}",
            s.name.full()
        );
        compared += 1;
    }
    assert!(compared > 300, "compared {compared} structs");
}
