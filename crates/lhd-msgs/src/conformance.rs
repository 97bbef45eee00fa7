//! Conformance against upstream `lcm-gen` (the oracle): for every type of `lcmtypes/` and of
//! the corpus in `crates/lcm-gen/tests/corpus/`,
//! - our base hash equals the one `lcm-gen -c` writes into its `.c` file, and our fingerprint
//!   equals what the C code computes at run time;
//! - random messages encoded by our code, decoded by the C code and encoded again by the C code
//!   come back byte for byte, and our decoder turns the C bytes back into equal values;
//! - the same holds for the Python code `lcm-gen -p` generates.
//!
//! The C side is a harness generated here, compiled with gcc against the `lcm-gen -c` output
//! and `pkg-config --cflags --libs lcm`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

use lcm_codec::Message;

use crate::corpus;

/// SplitMix64: a tiny deterministic generator.
pub(crate) struct SplitMix(pub(crate) u64);

impl SplitMix {
    pub(crate) fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
}

/// `None` when the input is rejected, else the result of encoding what was decoded.
pub(crate) type Reencoded = Option<Result<Vec<u8>, lcm_codec::EncodeError>>;

/// What the tests need to know about one generated type.
pub(crate) struct Entry {
    pub(crate) type_name: &'static str,
    pub(crate) fingerprint: u64,
    /// Encodes a random value drawn from the generator.
    pub(crate) random_bytes: fn(&mut SplitMix) -> Vec<u8>,
    /// Decodes `ours` and `theirs` and says whether they are equal values (or the error).
    pub(crate) same_value: fn(&[u8], &[u8]) -> Result<bool, lcm_codec::DecodeError>,
    /// Decodes and re-encodes (for the fuzz tests).
    pub(crate) reencode: fn(&[u8]) -> Reencoded,
}

macro_rules! entries {
    ($($t:ty),* $(,)?) => {
        vec![$(Entry {
            type_name: <$t as Message>::TYPE_NAME,
            fingerprint: <$t as Message>::FINGERPRINT,
            random_bytes: |rng| {
                let mut g = || rng.next_u64();
                <$t>::lcm_random(&mut g, 0).encode().expect("random values have consistent lengths")
            },
            same_value: |ours, theirs| Ok(<$t as Message>::decode(ours)? == <$t as Message>::decode(theirs)?),
            reencode: |bytes| <$t as Message>::decode(bytes).ok().map(|m| m.encode()),
        }),*]
    };
}

pub(crate) fn lhd_entries() -> Vec<Entry> {
    entries![
        crate::PointCloud,
        crate::Inclination,
        crate::TruckPose,
        crate::LhdPose,
        crate::SimTruth,
        crate::CollisionStatus,
        crate::Heartbeat,
    ]
}

pub(crate) fn corpus_entries() -> Vec<Entry> {
    use corpus::corpus::*;
    use corpus::corpus_two::*;
    entries![
        AllPrims, Lengths, Point, Segment, Polyline, Node, Grid, Sparse, Consts, Ref, Local
    ]
}

fn manifest_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn lcm_files() -> Vec<PathBuf> {
    let mut files = Vec::new();
    for dir in ["../../lcmtypes", "../lcm-gen/tests/corpus"] {
        let mut fs: Vec<PathBuf> = std::fs::read_dir(manifest_dir().join(dir))
            .expect("definition folder")
            .map(|e| e.expect("dir entry").path())
            .filter(|p| p.extension().is_some_and(|x| x == "lcm"))
            .collect();
        fs.sort();
        files.extend(fs);
    }
    files
}

fn c_name(type_name: &str) -> String {
    type_name.replace('.', "_")
}

fn run(cmd: &mut Command) -> String {
    let out = cmd
        .output()
        .unwrap_or_else(|e| panic!("cannot run {cmd:?}: {e} (is it installed?)"));
    assert!(
        out.status.success(),
        "{cmd:?} failed: {}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Runs `lcm-gen -c` over all definitions into `dir`.
fn lcm_gen_c(dir: &Path) {
    run(Command::new("lcm-gen")
        .arg("-c")
        .arg("--c-cpath")
        .arg(dir)
        .arg("--c-hpath")
        .arg(dir)
        .args(lcm_files()));
}

/// Writes and compiles the C harness; returns its path.
fn build_harness(dir: &Path, entries: &[Entry]) -> PathBuf {
    let mut c = String::from(
        "#include <stdio.h>\n#include <stdlib.h>\n#include <stdint.h>\n#include <string.h>\n",
    );
    for e in entries {
        let _ = writeln!(c, "#include \"{}.h\"", c_name(e.type_name));
    }
    c.push_str(
        "static int roundtrip(uint32_t type, const uint8_t *in, int len, uint8_t **out) {\n  switch (type) {\n",
    );
    for (i, e) in entries.iter().enumerate() {
        let n = c_name(e.type_name);
        let _ = writeln!(
            c,
            "  case {i}: {{ {n} m; memset(&m, 0, sizeof m);\n    int got = {n}_decode(in, 0, len, &m);\n    if (got != len) return -1;\n    int sz = {n}_encoded_size(&m);\n    if (sz != len) {{ {n}_decode_cleanup(&m); return -2; }}\n    *out = malloc(sz);\n    int w = {n}_encode(*out, 0, sz, &m);\n    {n}_decode_cleanup(&m);\n    return w == sz ? sz : -3; }}"
        );
    }
    c.push_str("  }\n  return -4;\n}\n");
    c.push_str(
        r#"static uint32_t be32(const uint8_t *p) { return ((uint32_t)p[0] << 24) | ((uint32_t)p[1] << 16) | ((uint32_t)p[2] << 8) | p[3]; }
static void put32(FILE *f, int32_t v) { uint8_t b[4] = { (uint8_t)((uint32_t)v >> 24), (uint8_t)((uint32_t)v >> 16), (uint8_t)((uint32_t)v >> 8), (uint8_t)v }; fwrite(b, 1, 4, f); }
int main(int argc, char **argv) {
  if (argc == 2 && !strcmp(argv[1], "hashes")) {
"#,
    );
    for e in entries {
        let n = c_name(e.type_name);
        let _ = writeln!(
            c,
            "    printf(\"%s %016llx\\n\", \"{}\", (unsigned long long)__{n}_get_hash());",
            e.type_name
        );
    }
    c.push_str(
        r#"    return 0;
  }
  if (argc != 3) { fprintf(stderr, "usage: harness hashes | harness IN OUT\n"); return 2; }
  FILE *in = fopen(argv[1], "rb"), *out = fopen(argv[2], "wb");
  if (!in || !out) { perror("open"); return 2; }
  uint8_t head[8];
  while (fread(head, 1, 8, in) == 8) {
    uint32_t type = be32(head), len = be32(head + 4);
    uint8_t *buf = malloc(len ? len : 1);
    if (fread(buf, 1, len, in) != len) { fprintf(stderr, "short input\n"); return 2; }
    uint8_t *enc = NULL;
    int r = roundtrip(type, buf, (int)len, &enc);
    put32(out, r);
    if (r > 0) fwrite(enc, 1, (size_t)r, out);
    free(enc);
    free(buf);
  }
  fclose(out);
  return 0;
}
"#,
    );
    let src = dir.join("harness.c");
    std::fs::write(&src, c).expect("write harness");
    let flags = run(Command::new("pkg-config").args(["--cflags", "--libs", "lcm"]));
    let mut sources: Vec<PathBuf> = std::fs::read_dir(dir)
        .expect("c dir")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|x| x == "c"))
        .collect();
    sources.sort();
    let exe = dir.join("harness");
    run(Command::new("gcc")
        .args(["-O1", "-std=gnu99", "-Wall", "-Wno-unused-function", "-o"])
        .arg(&exe)
        .arg("-I")
        .arg(dir)
        .args(&sources)
        .args(flags.split_whitespace()));
    exe
}

/// Corpus types not checked against Python (they are against C), because of bugs in lcm-gen
/// 1.3.1's Python back end: hexadecimal and octal array sizes (`struct.pack('>0x4h', ...)`,
/// `buf.read(0)`: `lengths_t`), and boolean arrays decoded to a `map` object that cannot be
/// encoded again under Python 3 (`all_prims_t`, `grid_t`, and `ref_t`, which holds both).
const PY_SKIP: &[&str] = &[
    "corpus.lengths_t",
    "corpus.all_prims_t",
    "corpus.grid_t",
    "corpus.two.ref_t",
];

/// Decodes each record with the class `lcm-gen -p` made for it and encodes it again.
const PY_HARNESS: &str = r#"
import importlib, os, struct, sys
sys.path.insert(0, sys.argv[1])
classes = []
for name in sys.argv[4:]:
    pkg, short = name.rsplit(".", 1)
    classes.append(getattr(importlib.import_module(pkg), short))
data = open(sys.argv[2], "rb").read()
out = open(sys.argv[3], "wb")
pos = 0
skip = set(os.environ.get("PY_SKIP", "").split(","))
while pos < len(data):
    t, n = struct.unpack(">II", data[pos:pos + 8])
    msg = data[pos + 8:pos + 8 + n]
    pos += 8 + n
    if sys.argv[4 + t] in skip:
        out.write(struct.pack(">i", -2))
        continue
    try:
        enc = classes[t].decode(msg).encode()
        out.write(struct.pack(">i", len(enc)) + enc)
    except Exception as e:
        sys.stderr.write("%s: %r\n" % (sys.argv[4 + t], e))
        out.write(struct.pack(">i", -1))
out.close()
"#;

/// lcm-gen 1.3.1's Python back end copies octal numbers as written (`OCT = 017`,
/// `range(010)`), which Python 3 rejects; rewrite them as `0o17` so the corpus (which has octal
/// constants and sizes) imports.
fn patch_python_octal(dir: &Path) {
    fn fix(text: &str) -> String {
        let chars: Vec<char> = text.chars().collect();
        let mut out = String::with_capacity(text.len());
        let mut i = 0;
        while i < chars.len() {
            let c = chars[i];
            let starts_token = i == 0
                || !(chars[i - 1].is_alphanumeric() || chars[i - 1] == '_' || chars[i - 1] == '.');
            if c == '0' && starts_token {
                let mut j = i + 1;
                while j < chars.len() && chars[j].is_ascii_digit() {
                    j += 1;
                }
                let ends_token = j == chars.len()
                    || !(chars[j].is_alphanumeric() || chars[j] == '_' || chars[j] == '.');
                if j > i + 1 && ends_token && chars[i + 1..j].iter().all(|d| d.is_digit(8)) {
                    out.push_str("0o");
                    out.extend(&chars[i + 1..j]);
                    i = j;
                    continue;
                }
            }
            out.push(c);
            i += 1;
        }
        out
    }
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).expect("python dir") {
            let path = entry.expect("entry").path();
            if path.is_dir() {
                stack.push(path);
            } else if path.extension().is_some_and(|x| x == "py") {
                let text = std::fs::read_to_string(&path).expect("read .py");
                let fixed = fix(&text);
                if fixed != text {
                    std::fs::write(&path, fixed).expect("write .py");
                }
            }
        }
    }
}

/// Checks an oracle's output: for every message we sent, its re-encoding is our bytes, and we
/// decode its bytes to the value we encoded.
/// Types in `skipped` must be reported as skipped (-2).
fn check_round_trips(
    oracle: &str,
    output: &[u8],
    sent: &[(usize, Vec<u8>)],
    entries: &[Entry],
    skipped: &[&str],
) {
    let mut pos = 0;
    for (k, (i, ours)) in sent.iter().enumerate() {
        let e = &entries[*i];
        let r = be32(&output[pos..]).cast_signed();
        pos += 4;
        if skipped.contains(&e.type_name) {
            assert_eq!(r, -2, "{oracle} was to skip {}", e.type_name);
            continue;
        }
        assert!(
            r > 0,
            "message {k} of {}: {oracle} failed with {r} on our bytes",
            e.type_name
        );
        let theirs = &output[pos..pos + r.cast_unsigned() as usize];
        pos += theirs.len();
        assert_eq!(
            theirs,
            &ours[..],
            "message {k} of {}: {oracle} re-encoding differs",
            e.type_name
        );
        assert!(
            (e.same_value)(ours, theirs).expect("decodes"),
            "message {k} of {}",
            e.type_name
        );
    }
    assert_eq!(pos, output.len(), "{oracle} wrote more than expected");
}

fn be32(b: &[u8]) -> u32 {
    u32::from_be_bytes([b[0], b[1], b[2], b[3]])
}

#[test]
fn fingerprints_and_encodings_match_lcm_gen_c() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dir = tmp.path();
    lcm_gen_c(dir);
    let mut entries = lhd_entries();
    entries.extend(corpus_entries());

    // 1. Every type of every file is in the registry, with lcm-gen's base hash.
    let schema = lcm_gen::Schema::from_files(&lcm_files()).expect("definitions parse");
    assert_eq!(
        schema.structs().len(),
        entries.len(),
        "registry misses a type"
    );
    for s in schema.structs() {
        let name = s.name.full();
        let c_file = dir.join(format!("{}.c", c_name(&name)));
        let text = std::fs::read_to_string(&c_file).expect("lcm-gen wrote the .c file");
        let marker = "uint64_t hash = (uint64_t)0x";
        let at = text.find(marker).expect("base hash in the .c file") + marker.len();
        let hex: String = text[at..]
            .chars()
            .take_while(char::is_ascii_hexdigit)
            .collect();
        let theirs = u64::from_str_radix(&hex, 16).expect("hex");
        assert_eq!(
            lcm_gen::fingerprint::base_hash(s),
            theirs,
            "base hash of {name}"
        );
        let e = entries
            .iter()
            .find(|e| e.type_name == name)
            .expect("type in registry");
        assert_eq!(
            e.fingerprint,
            schema.fingerprint(&s.name),
            "fingerprint of {name}"
        );
    }

    // 2. The C code computes the same fingerprints at run time.
    let harness = build_harness(dir, &entries);
    let hashes = run(Command::new(&harness).arg("hashes"));
    let mut checked = 0;
    for line in hashes.lines() {
        let (name, hex) = line.split_once(' ').expect("name hash");
        let e = entries
            .iter()
            .find(|e| e.type_name == name)
            .expect("known type");
        assert_eq!(
            u64::from_str_radix(hex, 16).expect("hex"),
            e.fingerprint,
            "C fingerprint of {name}"
        );
        checked += 1;
    }
    assert_eq!(checked, entries.len());

    // 3. Random messages: ours -> C decode -> C encode == ours; our decode of C's bytes == value.
    const PER_TYPE: usize = 300;
    let mut input = Vec::new();
    let mut sent = Vec::new();
    let mut rng = SplitMix(0x1d4_6a7d);
    for (i, e) in entries.iter().enumerate() {
        for _ in 0..PER_TYPE {
            let bytes = (e.random_bytes)(&mut rng);
            input.extend_from_slice(&u32::try_from(i).expect("few types").to_be_bytes());
            input.extend_from_slice(&u32::try_from(bytes.len()).expect("small").to_be_bytes());
            input.extend_from_slice(&bytes);
            sent.push((i, bytes));
        }
    }
    let inp = dir.join("in.bin");
    std::fs::write(&inp, &input).expect("write input");
    let c_out = dir.join("c_out.bin");
    run(Command::new(&harness).arg(&inp).arg(&c_out));
    check_round_trips(
        "C",
        &std::fs::read(&c_out).expect("C output"),
        &sent,
        &entries,
        &[],
    );

    // 4. The same messages through the Python code `lcm-gen -p` generates (except the types in
    //    PY_SKIP, which that back end gets wrong).
    let py_dir = dir.join("py");
    run(Command::new("lcm-gen")
        .arg("-p")
        .arg("--ppath")
        .arg(&py_dir)
        .args(lcm_files()));
    patch_python_octal(&py_dir);
    let names: Vec<&str> = entries.iter().map(|e| e.type_name).collect();
    let py_out = dir.join("py_out.bin");
    let py = Command::new("python3")
        .arg("-c")
        .env("PY_SKIP", PY_SKIP.join(","))
        .arg(PY_HARNESS)
        .arg(&py_dir)
        .arg(&inp)
        .arg(&py_out)
        .args(&names)
        .output()
        .expect("run python3");
    let py_err = String::from_utf8_lossy(&py.stderr);
    assert!(
        py.status.success() && py_err.is_empty(),
        "Python harness: {}\n{py_err}",
        py.status
    );
    check_round_trips(
        "Python",
        &std::fs::read(&py_out).expect("Python output"),
        &sent,
        &entries,
        PY_SKIP,
    );
    assert_eq!(sent.len(), entries.len() * PER_TYPE);
}
