//! Conformance against upstream `lcm-gen` (the oracle): for every type of `lcmtypes/` and of
//! the corpus in `crates/lcm-gen/tests/corpus/`,
//! - our base hash equals the one `lcm-gen -c` writes into its `.c` file, and our fingerprint
//!   equals what the C code computes at run time;
//! - random messages encoded by our code, decoded by the C code and encoded again by the C code
//!   come back byte for byte, and our decoder turns the C bytes back into equal values.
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
        crate::SimTruth,
        crate::CollisionStatus,
        crate::Heartbeat,
    ]
}

pub(crate) fn corpus_entries() -> Vec<Entry> {
    use corpus::corpus::*;
    use corpus::corpus_two::*;
    entries![
        AllPrims, Lengths, Point, Segment, Polyline, Node, Grid, Consts, Ref, Local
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
    let (inp, outp) = (dir.join("in.bin"), dir.join("out.bin"));
    std::fs::write(&inp, &input).expect("write input");
    run(Command::new(&harness).arg(&inp).arg(&outp));
    let output = std::fs::read(&outp).expect("harness output");
    let mut pos = 0;
    for (k, (i, ours)) in sent.iter().enumerate() {
        let e = &entries[*i];
        let r = be32(&output[pos..]).cast_signed();
        pos += 4;
        assert!(
            r > 0,
            "message {k} of {}: C harness failed with {r} on our bytes",
            e.type_name
        );
        let theirs = &output[pos..pos + r.cast_unsigned() as usize];
        pos += theirs.len();
        assert_eq!(
            theirs,
            &ours[..],
            "message {k} of {}: C re-encoding differs",
            e.type_name
        );
        assert!(
            (e.same_value)(ours, theirs).expect("decodes"),
            "message {k} of {}",
            e.type_name
        );
    }
    assert_eq!(pos, output.len());
    assert_eq!(sent.len(), entries.len() * PER_TYPE);
}
