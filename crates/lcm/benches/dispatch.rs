//! Cost of one publish + dispatch round trip through liblcm and the safe wrapper.

use std::cell::Cell;
use std::hint::black_box;
use std::rc::Rc;
use std::time::Duration;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use lcm::{Lcm, udpm};

fn round_trip(c: &mut Criterion, name: &str, url: &str, sizes: &[usize]) {
    let lcm = Lcm::new(Some(url)).unwrap();
    let seen = Rc::new(Cell::new(0_usize));
    let s = seen.clone();
    let _sub = lcm
        .subscribe("BENCH", move |m| s.set(s.get() + black_box(m.data).len()))
        .unwrap();
    let mut group = c.benchmark_group(name);
    for &size in sizes {
        let data = vec![7_u8; size];
        group.throughput(Throughput::Bytes(size as u64));
        group.bench_with_input(BenchmarkId::from_parameter(size), &data, |b, data| {
            b.iter(|| {
                let before = seen.get();
                lcm.publish("BENCH", data).unwrap();
                while seen.get() == before {
                    assert!(lcm.handle_timeout(Duration::from_secs(5)).unwrap(), "lost");
                }
            })
        });
    }
    group.finish();
}

fn benches(c: &mut Criterion) {
    round_trip(c, "memq_round_trip", "memq://", &[64, 65_536, 1_400_000]);
    round_trip(
        c,
        "udpm_loopback_round_trip",
        &udpm::test_url(),
        &[64, 65_536, 1_400_000],
    );
}

criterion_group!(lcm_benches, benches);
criterion_main!(lcm_benches);
