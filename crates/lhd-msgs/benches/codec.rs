//! Encoding and decoding a 115,200-point `point_cloud_t` (480 x 240 rays; x, y, z and
//! intensity: 1.84 MB), ours against the C code `lcm-gen -c` generates, on the same message.
//!
//! `cargo bench -p lhd-msgs --bench codec`. Needs `lcm-gen` and `gcc`.
//!
//! The C side is a small program compiled here (gcc -O2) that times its own loop, driven by
//! criterion's `iter_custom` (no process start-up in the numbers). Both sides do what a
//! publisher and a subscriber do per message: encode = size, allocate, encode, free;
//! decode = decode (allocating the arrays), free.

use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use lcm_codec::Message;
use lhd_msgs::PointCloud;

const POINTS: i32 = 115_200;

fn cloud() -> PointCloud {
    let n = POINTS;
    PointCloud {
        utime: 1_700_000_000_000_000,
        seq: 7,
        frame: "lidar".into(),
        num_points: n,
        x: (0..n).map(|i| 0.3 + (i % 480) as f32 * 0.061).collect(),
        y: (0..n).map(|i| -14.0 + (i / 480) as f32 * 0.117).collect(),
        z: (0..n).map(|i| ((i as f32) * 0.001).sin() * 3.0).collect(),
        num_intensity: n,
        intensity: (0..n).map(|i| (i % 256) as f32).collect(),
        ..PointCloud::default()
    }
}

const C_BENCH: &str = r#"
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include "lhd_point_cloud_t.h"

int main(int argc, char **argv) {
    if (argc != 4) return 2;
    FILE *f = fopen(argv[1], "rb");
    if (!f) return 2;
    fseek(f, 0, SEEK_END); long len = ftell(f); fseek(f, 0, SEEK_SET);
    unsigned char *buf = malloc(len);
    if (fread(buf, 1, len, f) != (size_t)len) return 2;
    fclose(f);
    long iters = atol(argv[3]);
    int encode = !strcmp(argv[2], "encode");
    lhd_point_cloud_t m;
    if (lhd_point_cloud_t_decode(buf, 0, (int)len, &m) != len) return 3;
    volatile int sink = 0;
    struct timespec t0, t1;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    for (long i = 0; i < iters; i++) {
        if (encode) {
            int sz = lhd_point_cloud_t_encoded_size(&m);
            unsigned char *out = malloc(sz);
            if (lhd_point_cloud_t_encode(out, 0, sz, &m) != sz) return 4;
            sink ^= out[sz - 1];
            free(out);
        } else {
            lhd_point_cloud_t d;
            if (lhd_point_cloud_t_decode(buf, 0, (int)len, &d) != len) return 5;
            sink ^= d.num_points;
            lhd_point_cloud_t_decode_cleanup(&d);
        }
    }
    clock_gettime(CLOCK_MONOTONIC, &t1);
    printf("%lld\n", (long long)(t1.tv_sec - t0.tv_sec) * 1000000000LL + (t1.tv_nsec - t0.tv_nsec));
    lhd_point_cloud_t_decode_cleanup(&m);
    return 0;
}
"#;

fn run(cmd: &mut Command) -> String {
    let out = cmd
        .output()
        .unwrap_or_else(|e| panic!("cannot run {cmd:?}: {e}"));
    assert!(
        out.status.success(),
        "{cmd:?}: {}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Compiles the C benchmark program against `lcm-gen -c` output; returns its path.
fn build_c(dir: &Path) -> PathBuf {
    let lcm = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../lcmtypes/point_cloud_t.lcm");
    run(Command::new("lcm-gen")
        .args(["-c", "--c-no-pubsub", "--c-cpath"])
        .arg(dir)
        .arg("--c-hpath")
        .arg(dir)
        .arg(&lcm));
    std::fs::write(dir.join("bench.c"), C_BENCH).expect("write bench.c");
    let exe = dir.join("bench");
    run(Command::new("gcc")
        .args(["-O2", "-std=gnu99", "-o"])
        .arg(&exe)
        .arg("-I")
        .arg(dir)
        .arg(dir.join("bench.c"))
        .arg(dir.join("lhd_point_cloud_t.c")));
    exe
}

fn c_time(exe: &Path, data: &Path, mode: &str, iters: u64) -> Duration {
    let ns: u64 = run(Command::new(exe).arg(data).arg(mode).arg(iters.to_string()))
        .trim()
        .parse()
        .expect("ns");
    Duration::from_nanos(ns)
}

/// A load-robust cross-check printed before criterion runs: Rust and C measured alternately,
/// 40 rounds of 20 iterations, best round of each (on a shared, busy machine criterion's
/// means of runs taken minutes apart differ by more than the effect being measured).
fn interleaved(exe: &Path, data: &Path, msg: &PointCloud, bytes: &[u8]) {
    let (mut re, mut ce, mut rd, mut cd) =
        (Duration::MAX, Duration::MAX, Duration::MAX, Duration::MAX);
    for _ in 0..40 {
        let t = std::time::Instant::now();
        for _ in 0..20 {
            black_box(black_box(msg).encode().expect("encode"));
        }
        re = re.min(t.elapsed() / 20);
        ce = ce.min(c_time(exe, data, "encode", 20) / 20);
        let t = std::time::Instant::now();
        for _ in 0..20 {
            black_box(PointCloud::decode(black_box(bytes)).expect("decode"));
        }
        rd = rd.min(t.elapsed() / 20);
        cd = cd.min(c_time(exe, data, "decode", 20) / 20);
    }
    eprintln!(
        "interleaved best of 40 rounds: encode rust {re:?} c {ce:?}; decode rust {rd:?} c {cd:?}"
    );
}

fn bench(c: &mut Criterion) {
    let tmp = tempfile::tempdir().expect("tempdir");
    let exe = build_c(tmp.path());
    let msg = cloud();
    let bytes = msg.encode().expect("encode");
    let data = tmp.path().join("cloud.bin");
    std::fs::write(&data, &bytes).expect("write message");
    eprintln!("point_cloud_t with {POINTS} points: {} bytes", bytes.len());
    interleaved(&exe, &data, &msg, &bytes);

    let mut g = c.benchmark_group("point_cloud_115200");
    g.throughput(Throughput::Bytes(bytes.len() as u64));
    g.bench_function("encode/rust", |b| {
        b.iter(|| black_box(black_box(&msg).encode().expect("encode")))
    });
    g.bench_function("encode/lcm-gen-c", |b| {
        b.iter_custom(|iters| c_time(&exe, &data, "encode", iters))
    });
    g.bench_function("decode/rust", |b| {
        b.iter(|| black_box(PointCloud::decode(black_box(&bytes)).expect("decode")))
    });
    g.bench_function("decode/lcm-gen-c", |b| {
        b.iter_custom(|iters| c_time(&exe, &data, "decode", iters))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
