//! The three real captures of `tests/data/ouster/` through the capture reader and the frame
//! assembler: frame and point counts, ranges, points checked against numbers computed by hand
//! from the manual's formula, and damaged, reordered, lost, late and fragmented packets.

use std::path::{Path, PathBuf};

use lhd_ouster::{AssemblerConfig, Frame, FrameAssembler, LidarPacket, PacketLayout, SensorInfo};
use proptest::prelude::*;

use crate::pcap::PcapSource;

/// One fixture and what an independent reading of it gives.
struct Fixture {
    name: &'static str,
    /// Pixels with a return (range > 0) in its one frame.
    returns: usize,
    /// Smallest and largest range, mm.
    range_mm: (u32, u32),
    /// (measurement id, beam, range mm, x, y, z in m, sensor frame).
    points: [(usize, usize, u32, f64, f64, f64); 6],
}

// The expected values were computed from the raw bytes of the captures by a separate Python
// script that applies the user manual's formula (x = (r - n) cos(θe + θa) cos φ + n cos θe, ...,
// then lidar_to_sensor_transform), with none of this code; Ouster's own SDK (ouster-sdk 1.0.1,
// XYZLut) gives the same numbers to the 6 decimals printed and the same return counts.
const FIXTURES: [Fixture; 3] = [
    Fixture {
        name: "OS-1-32-G_v2.1.1_1024x10",
        returns: 27310,
        range_mm: (2440, 204_288),
        points: [
            (0, 0, 12958, -12.604653, -0.928885, 2.892489),
            (100, 5, 19111, -15.330730, 11.383553, 0.819154),
            (256, 16, 17136, 1.268293, 17.082756, -0.423922),
            (511, 31, 6624, 6.374508, -0.432107, -1.709769),
            (777, 10, 6813, -0.208919, -6.809418, 0.107359),
            (1023, 24, 24866, -24.683028, 1.685195, -2.457828),
        ],
    },
    Fixture {
        name: "OS-2-32-U0_v2.0.0_1024x10",
        returns: 28541,
        range_mm: (4733, 193_412),
        points: [
            (0, 2, 66888, -65.916232, -2.381982, 11.180793),
            (100, 5, 12795, -10.627905, 6.925204, 1.747006),
            (256, 17, 11418, -0.415861, 11.409218, -0.090903),
            (511, 31, 9310, 9.146558, 0.391096, -1.616618),
            (777, 10, 14332, -0.273464, -14.293443, 1.088043),
            (1023, 23, 27775, -27.643202, -1.183010, -2.354909),
        ],
    },
    Fixture {
        name: "OS-0-32-U1_v2.2.0_1024x10",
        returns: 21631,
        range_mm: (1808, 62_348),
        points: [
            (0, 0, 5979, -4.311854, -0.217027, 4.161346),
            (100, 5, 5671, -4.179582, 2.662806, 2.785893),
            (256, 17, 4230, -0.208182, 4.209463, -0.322770),
            (511, 31, 1921, 1.352353, 0.112141, -1.311920),
            (777, 10, 25804, -0.225109, -24.946634, 6.624984),
            (1023, 31, 2005, -1.411124, -0.117109, -1.371730),
        ],
    },
];

fn dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/data/ouster")
}

fn info(name: &str) -> SensorInfo {
    let text = std::fs::read_to_string(dir().join(format!("{name}.json"))).unwrap();
    SensorInfo::from_json(&text).unwrap()
}

/// The lidar packets (port 7502) of a capture, with their capture times.
fn packets(name: &str) -> Vec<(Vec<u8>, i64)> {
    let mut src = PcapSource::open(&dir().join(format!("{name}.pcap"))).unwrap();
    let mut v = Vec::new();
    while let Some(d) = src.next_datagram() {
        if d.dst_port == 7502 {
            v.push((d.payload, d.utime));
        }
    }
    v
}

fn assemble(
    info: &SensorInfo,
    cfg: AssemblerConfig,
    packets: &[(Vec<u8>, i64)],
) -> (Vec<Frame>, FrameAssembler) {
    let mut asm = FrameAssembler::new(info, cfg).unwrap();
    let mut frames = Vec::new();
    for (p, t) in packets {
        frames.extend(asm.push_packet(p, *t));
    }
    frames.extend(asm.flush());
    (frames, asm)
}

/// The packet with its frame id set to `frame_id` (both layouts).
fn with_frame_id(info: &SensorInfo, packet: &[u8], frame_id: u16) -> Vec<u8> {
    let mut p = packet.to_vec();
    let l = PacketLayout::new(
        info.profile,
        info.columns_per_packet,
        info.pixels_per_column,
    );
    if l.packet_header == 0 {
        for c in 0..l.columns_per_packet {
            let o = c * l.column_size() + 10;
            p[o..o + 2].copy_from_slice(&frame_id.to_le_bytes());
        }
    } else {
        p[2..4].copy_from_slice(&frame_id.to_le_bytes());
    }
    p
}

#[test]
fn each_capture_is_one_whole_frame_of_the_expected_points() {
    for fx in &FIXTURES {
        let info = info(fx.name);
        assert_eq!(info.columns_per_frame, 1024);
        assert_eq!(info.pixels_per_column, 32);
        let pk = packets(fx.name);
        let (frames, asm) = assemble(&info, AssemblerConfig::default(), &pk);
        assert_eq!(frames.len(), 1, "{}", fx.name);
        let f = &frames[0];
        assert_eq!(f.points.len(), fx.returns, "{}", fx.name);
        assert_eq!(f.intensity.len(), fx.returns);
        assert_eq!((f.columns_received, f.columns_expected), (1024, 1024));
        let s = asm.stats();
        assert_eq!(s.packets, 64);
        assert_eq!(s.bad_packets + s.dropped_columns + s.late_packets, 0);
        assert_eq!(s.zero_range as usize, 1024 * 32 - fx.returns);
        // The sensor clock counts from power-on: "auto" stamps with the capture time.
        assert!(f.first_timestamp_ns.unwrap() < 10_000_000_000_000);
        assert_eq!(f.utime(lhd_ouster::TimeSource::Auto, 0), (pk[0].1, false));
        assert_eq!(
            f.utime(lhd_ouster::TimeSource::Sensor, 0),
            ((f.first_timestamp_ns.unwrap() / 1000) as i64, true)
        );
    }
}

#[test]
fn ranges_are_those_decoded_independently_and_within_the_sensor_limits() {
    for fx in &FIXTURES {
        let info = info(fx.name);
        let layout = PacketLayout::new(
            info.profile,
            info.columns_per_packet,
            info.pixels_per_column,
        );
        let mut ranges = Vec::new();
        for (p, _) in packets(fx.name) {
            let pkt = LidarPacket::parse(layout, &p, info.initialization_id).unwrap();
            for c in pkt.columns() {
                assert!(c.valid);
                ranges.extend(c.pixels().map(|p| p.range_mm).filter(|&r| r > 0));
            }
        }
        assert_eq!(ranges.len(), fx.returns);
        let lo = *ranges.iter().min().unwrap();
        let hi = *ranges.iter().max().unwrap();
        assert_eq!((lo, hi), fx.range_mm, "{}", fx.name);
        // Within what the range field can say (20 bits legacy, 19 otherwise) and beyond the
        // housing; every point is its range away from the sensor's origin, to within the beam
        // and lidar origins' offsets (a few cm).
        let field_max = if info.profile == lhd_ouster::Profile::Legacy {
            (1 << 20) - 1
        } else {
            (1 << 19) - 1
        };
        assert!(lo >= 300 && hi <= field_max);
        let (frames, _) = assemble(&info, AssemblerConfig::default(), &packets(fx.name));
        let norms: Vec<f64> = frames[0]
            .points
            .iter()
            .map(|p| p.iter().map(|&v| f64::from(v).powi(2)).sum::<f64>().sqrt())
            .collect();
        let (nmin, nmax) = norms
            .iter()
            .fold((f64::MAX, 0.0f64), |(a, b), &n| (a.min(n), b.max(n)));
        let slack = 0.12;
        assert!(nmin > lo as f64 / 1e3 - slack && nmax < hi as f64 / 1e3 + slack);
    }
}

#[test]
fn points_match_the_manuals_formula_computed_by_hand() {
    for fx in &FIXTURES {
        let info = info(fx.name);
        let layout = PacketLayout::new(
            info.profile,
            info.columns_per_packet,
            info.pixels_per_column,
        );
        let lut = lhd_ouster::XyzLut::new(&info);
        let pk = packets(fx.name);
        let (frames, _) = assemble(&info, AssemblerConfig::default(), &pk);
        for &(m, row, range, x, y, z) in &fx.points {
            // The decoded range of that pixel.
            let got = pk
                .iter()
                .flat_map(|(p, _)| {
                    let pkt = LidarPacket::parse(layout, p, None).unwrap();
                    pkt.columns()
                        .filter(|c| usize::from(c.measurement_id) == m)
                        .map(|c| c.pixels().nth(row).unwrap().range_mm)
                        .collect::<Vec<_>>()
                })
                .next()
                .unwrap();
            assert_eq!(got, range, "{} m={m} row={row}", fx.name);
            let p = lut.point(m, row, range).unwrap();
            for (a, b) in p.iter().zip([x, y, z]) {
                assert!((a - b).abs() < 2e-6, "{} m={m} row={row}: {p:?}", fx.name);
            }
            // And the published frame holds it (f32).
            assert!(
                frames[0].points.iter().any(|q| {
                    q.iter()
                        .zip([x, y, z])
                        .all(|(a, b)| (f64::from(*a) - b).abs() < 1e-5)
                }),
                "{} m={m} row={row} not in the frame",
                fx.name
            );
        }
    }
}

#[test]
fn out_of_order_packets_give_the_same_frame() {
    for fx in &FIXTURES {
        let info = info(fx.name);
        let pk = packets(fx.name);
        let (want, _) = assemble(&info, AssemblerConfig::default(), &pk);
        // A fixed permutation: every 7th packet, wrapping.
        let shuffled: Vec<_> = (0..pk.len())
            .map(|i| pk[(i * 7) % pk.len()].clone())
            .collect();
        let (got, asm) = assemble(&info, AssemblerConfig::default(), &shuffled);
        assert_eq!(got.len(), 1);
        assert_eq!(got[0].points, want[0].points, "{}", fx.name);
        assert_eq!(asm.stats().late_packets, 0);
    }
}

#[test]
fn lost_late_and_duplicated_packets_are_counted() {
    let fx = &FIXTURES[0];
    let info = info(fx.name);
    let pk = packets(fx.name);
    // One packet lost: no whole frame; 16 columns dropped.
    let lost: Vec<_> = pk
        .iter()
        .enumerate()
        .filter(|(i, _)| *i != 20)
        .map(|(_, p)| p.clone())
        .collect();
    let (frames, asm) = assemble(&info, AssemblerConfig::default(), &lost);
    assert!(frames.is_empty());
    assert_eq!(asm.stats().incomplete_frames, 1);
    assert_eq!(asm.stats().dropped_columns, 16);
    // Accepting 90 % of the columns: the frame passes, without those 16 columns.
    let cfg = AssemblerConfig {
        min_column_fraction: 0.9,
        ..AssemblerConfig::default()
    };
    let (frames, _) = assemble(&info, cfg, &lost);
    assert_eq!(frames.len(), 1);
    assert_eq!(frames[0].columns_received, 1008);
    assert!(frames[0].points.len() < fx.returns);
    // The next frame starts before the last packet of this one came: the frame closes at the
    // boundary (incomplete), and its straggler is late.
    let next: Vec<_> = pk
        .iter()
        .map(|(p, t)| (with_frame_id(&info, p, 639), t + 100_000))
        .collect();
    let mut stream: Vec<_> = pk[..63].to_vec();
    stream.extend(next.iter().cloned());
    stream.push(pk[63].clone());
    let (frames, asm) = assemble(&info, AssemblerConfig::default(), &stream);
    assert_eq!(frames.len(), 1, "only the second frame is whole");
    assert_eq!(frames[0].frame_id, 639);
    assert_eq!(frames[0].points.len(), fx.returns);
    let s = asm.stats();
    assert_eq!(
        (s.incomplete_frames, s.late_packets, s.dropped_columns),
        (1, 1, 16)
    );
    // Two whole frames in a row, then a duplicate of the first's packet.
    let mut stream: Vec<_> = pk.clone();
    stream.extend(next.iter().cloned());
    stream.push(pk[5].clone());
    let (frames, asm) = assemble(&info, AssemblerConfig::default(), &stream);
    assert_eq!(frames.len(), 2);
    assert_eq!(asm.stats().late_packets, 1);
    assert_eq!(frames[1].host_utime - frames[0].host_utime, 100_000);
}

#[test]
fn a_sensor_restart_is_followed_after_a_frame_of_late_packets() {
    let fx = &FIXTURES[2];
    let info = info(fx.name);
    let pk = packets(fx.name);
    // Frame 1453, then the sensor restarts at frame 3: 64 packets look late, then it follows.
    let mut stream = pk.clone();
    for round in 0..2u16 {
        stream.extend(
            pk.iter()
                .map(|(p, t)| (with_frame_id(&info, p, 3 + round), *t)),
        );
    }
    let (frames, asm) = assemble(&info, AssemblerConfig::default(), &stream);
    assert_eq!(asm.stats().resyncs, 1);
    assert_eq!(frames.first().map(|f| f.frame_id), Some(1453));
    assert_eq!(frames.last().map(|f| f.frame_id), Some(4));
}

#[test]
fn fragmented_capture_reads_as_the_original() {
    for fx in &FIXTURES {
        let info = info(fx.name);
        let pk = packets(fx.name);
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("frag.pcap");
        let data: Vec<(Vec<u8>, u16)> = pk.iter().map(|(p, _)| (p.clone(), 7502)).collect();
        crate::pcap::tests::write_capture(&path, &data, Some(1480));
        let mut src = PcapSource::open(&path).unwrap();
        let mut re = Vec::new();
        while let Some(d) = src.next_datagram() {
            re.push((d.payload, d.utime));
        }
        assert_eq!(src.stats().reassembled, 64);
        let (a, _) = assemble(&info, AssemblerConfig::default(), &pk);
        let (b, _) = assemble(&info, AssemblerConfig::default(), &re);
        assert_eq!(a[0].points, b[0].points, "{}", fx.name);
    }
}

#[test]
fn truncated_packets_are_counted_and_the_rest_still_assemble() {
    for fx in &FIXTURES {
        let info = info(fx.name);
        let pk = packets(fx.name);
        let mut asm = FrameAssembler::new(&info, AssemblerConfig::default()).unwrap();
        let mut frames = Vec::new();
        for (k, (p, t)) in pk.iter().enumerate() {
            // A truncated copy of every packet before the packet itself.
            let cut = (k * 131) % p.len();
            frames.extend(asm.push_packet(&p[..cut], *t));
            frames.extend(asm.push_packet(p, *t));
        }
        assert_eq!(frames.len(), 1);
        assert_eq!(frames[0].points.len(), fx.returns);
        assert_eq!(asm.stats().bad_packets, 64);
        assert_eq!(asm.stats().wrong_size, 64);
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// Damaged real packets (random bytes overwritten, random lengths) never panic the
    /// assembler, and every one that is not a lidar packet is counted.
    #[test]
    fn damaged_packets_never_panic(
        which in 0usize..3,
        edits in proptest::collection::vec((0usize..8448, any::<u8>()), 0..64),
        cut in proptest::option::of(0usize..8448),
        order in proptest::collection::vec(0usize..64, 1..80),
    ) {
        let fx = &FIXTURES[which];
        let info = info(fx.name);
        let pk = packets(fx.name);
        let mut asm = FrameAssembler::new(&info, AssemblerConfig::default()).unwrap();
        let want = PacketLayout::new(info.profile, info.columns_per_packet, info.pixels_per_column).packet_size();
        let mut wrong = 0;
        for &i in &order {
            let mut p = pk[i].0.clone();
            for &(at, v) in &edits {
                if at < p.len() {
                    p[at] = v;
                }
            }
            if let Some(c) = cut {
                p.truncate(c);
            }
            if p.len() != want {
                wrong += 1;
            }
            for f in asm.push_packet(&p, 0) {
                prop_assert!(f.points.len() <= 1024 * 32);
                prop_assert!(f.points.iter().all(|q| q.iter().all(|v| v.is_finite())));
            }
        }
        asm.flush();
        prop_assert_eq!(asm.stats().packets, order.len() as u64);
        prop_assert_eq!(asm.stats().wrong_size, wrong);
    }
}
