//! Throughput of the log reader and writer on point-cloud-sized events (1.4 MB) and on small
//! ones (60 B), in memory.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use lcm_log::{LogReader, LogWriter};

fn log_of(count: usize, size: usize) -> Vec<u8> {
    let mut w = LogWriter::from_writer(Vec::new());
    let data: Vec<u8> = (0..size).map(|i| (i * 7 + 3) as u8).collect();
    for i in 0..count {
        w.write(i as i64 * 100_000, "LIDAR_POINTS", &data).unwrap();
    }
    w.into_inner().unwrap()
}

fn bench(c: &mut Criterion) {
    for (name, count, size) in [("clouds_1.4MB", 20, 1_400_000), ("angles_60B", 20_000, 60)] {
        let bytes = log_of(count, size);
        let mut g = c.benchmark_group(name);
        g.throughput(Throughput::Bytes(bytes.len() as u64));
        g.sample_size(20);
        g.bench_function("read", |b| {
            b.iter(|| {
                let n = LogReader::new(&bytes[..])
                    .with_total_len(bytes.len() as u64)
                    .map(|e| e.unwrap().data.len())
                    .sum::<usize>();
                assert_eq!(n, count * size);
            })
        });
        let data = vec![0x5a; size];
        g.bench_function("write", |b| {
            b.iter(|| {
                let mut w = LogWriter::from_writer(Vec::with_capacity(bytes.len()));
                for i in 0..count {
                    w.write(i as i64, "LIDAR_POINTS", &data).unwrap();
                }
                w.into_inner().unwrap().len()
            })
        });
        g.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
