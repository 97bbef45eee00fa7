//! The frame assembler on packets built by hand from the manual's layouts (the profiles no
//! fixture has), and on random bytes.

use lhd_ouster::{
    AssemblerConfig, FrameAssembler, IntensityField, PacketLayout, Profile, SensorInfo,
};
use proptest::prelude::*;

/// A 4-column, 2-beam sensor with level beams and no offsets: the pixel of column m at range r
/// is at (r cos θ, r sin θ, 0), θ = 2π (1 - m/4), in metres (identity lidar-to-sensor).
fn sensor(profile: Profile, columns_per_packet: usize) -> SensorInfo {
    let json = format!(
        r#"{{"lidar_mode": "4x10", "initialization_id": 66051,
            "lidar_data_format": {{"columns_per_frame": 4, "columns_per_packet": {columns_per_packet},
                "pixels_per_column": 2, "udp_profile_lidar": "{}"}},
            "beam_intrinsics": {{"beam_altitude_angles": [0, 0], "beam_azimuth_angles": [0, 0],
                "beam_to_lidar_transform": [1,0,0,0, 0,1,0,0, 0,0,1,0, 0,0,0,1]}},
            "lidar_intrinsics": {{"lidar_to_sensor_transform": [1,0,0,0, 0,1,0,0, 0,0,1,0, 0,0,0,1]}},
            "config_params": {{"lidar_mode": "4x10", "udp_port_lidar": 7777}},
            "sensor_info": {{"prod_line": "OS-TEST", "initialization_id": 66051}}}}"#,
        profile.name()
    );
    SensorInfo::from_json(&json).unwrap()
}

/// A non-legacy packet: `columns` of (measurement id, [(range field, reflectivity); 2]).
fn packet(profile: Profile, frame: u16, columns: &[(u16, [(u32, u8); 2])]) -> Vec<u8> {
    let mut b = vec![0u8; 32];
    b[0..2].copy_from_slice(&1u16.to_le_bytes());
    b[2..4].copy_from_slice(&frame.to_le_bytes());
    b[4..7].copy_from_slice(&[0x03, 0x02, 0x01]); // init id 0x010203 = 66051
    for (m, px) in columns {
        b.extend(5_000u64.to_le_bytes());
        b.extend(m.to_le_bytes());
        b.extend(1u16.to_le_bytes()); // valid
        for &(r, refl) in px {
            let mut p = vec![0u8; profile.pixel_size()];
            match profile {
                Profile::Rng19Rfl8Sig16Nir16 => {
                    p[..4].copy_from_slice(&r.to_le_bytes());
                    p[4] = refl;
                    p[6..8].copy_from_slice(&500u16.to_le_bytes());
                }
                Profile::Rng15Rfl8Nir8 => {
                    p[..2].copy_from_slice(&(r as u16).to_le_bytes());
                    p[2] = refl;
                    p[3] = 2;
                }
                _ => unreachable!("only the profiles without a fixture"),
            }
            b.extend(p);
        }
    }
    b.extend([0u8; 32]);
    b
}

#[test]
fn single_return_profile_points_and_intensity() {
    let info = sensor(Profile::Rng19Rfl8Sig16Nir16, 2);
    assert_eq!(info.udp_port_lidar, Some(7777));
    assert_eq!(info.prod_line, "OS-TEST");
    let mut asm = FrameAssembler::new(&info, AssemblerConfig::default()).unwrap();
    // Columns out of order across the two packets; one pixel without a return.
    let a = packet(
        Profile::Rng19Rfl8Sig16Nir16,
        9,
        &[(3, [(1000, 10), (0, 0)]), (0, [(2000, 20), (3000, 30)])],
    );
    let b = packet(
        Profile::Rng19Rfl8Sig16Nir16,
        9,
        &[(2, [(4000, 40), (5000, 50)]), (1, [(6000, 60), (7000, 70)])],
    );
    assert!(asm.push_packet(&a, 1).is_empty());
    let frames = asm.push_packet(&b, 2);
    assert_eq!(frames.len(), 1);
    let f = &frames[0];
    // Column order 0, 1, 2, 3; θ = 2π, 3π/2, π, π/2.
    let want = [
        [2.0, 0.0, 0.0],
        [3.0, 0.0, 0.0],
        [0.0, -6.0, 0.0],
        [0.0, -7.0, 0.0],
        [-4.0, 0.0, 0.0],
        [-5.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
    ];
    assert_eq!(f.points.len(), want.len());
    for (p, w) in f.points.iter().zip(want) {
        for k in 0..3 {
            assert!((f64::from(p[k]) - w[k]).abs() < 1e-6, "{p:?} vs {w:?}");
        }
    }
    assert_eq!(f.intensity, vec![20.0, 30.0, 60.0, 70.0, 40.0, 50.0, 10.0]);
    assert_eq!(f.host_utime, 1);
    assert_eq!(asm.stats().zero_range, 1);
    // Signal as intensity.
    let cfg = AssemblerConfig {
        intensity: IntensityField::Signal,
        ..AssemblerConfig::default()
    };
    let mut asm = FrameAssembler::new(&info, cfg).unwrap();
    asm.push_packet(&a, 1);
    let f = asm.push_packet(&b, 2).remove(0);
    assert!(f.intensity.iter().all(|&i| i == 500.0));
    // Another sensor's packet (init id): counted, not used.
    let mut other = a.clone();
    other[4] = 0x99;
    let mut asm = FrameAssembler::new(&info, AssemblerConfig::default()).unwrap();
    assert!(asm.push_packet(&other, 0).is_empty());
    assert_eq!(asm.stats().wrong_header, 1);
    let cfg = AssemblerConfig {
        check_init_id: false,
        ..AssemblerConfig::default()
    };
    let mut asm = FrameAssembler::new(&info, cfg).unwrap();
    asm.push_packet(&other, 0);
    assert_eq!(asm.push_packet(&b, 0).len(), 1);
}

#[test]
fn low_bandwidth_ranges_are_in_8_mm_units() {
    let info = sensor(Profile::Rng15Rfl8Nir8, 4);
    let mut asm = FrameAssembler::new(&info, AssemblerConfig::default()).unwrap();
    let p = packet(
        Profile::Rng15Rfl8Nir8,
        1,
        &[
            (0, [(125, 1), (250, 2)]),
            (1, [(0, 0), (0, 0)]),
            (2, [(0, 0), (0, 0)]),
            (3, [(0, 0), (0, 0)]),
        ],
    );
    assert_eq!(
        p.len(),
        PacketLayout::new(Profile::Rng15Rfl8Nir8, 4, 2).packet_size()
    );
    let f = asm.push_packet(&p, 0).remove(0);
    assert_eq!(f.points.len(), 2);
    assert!((f.points[0][0] - 1.0).abs() < 1e-6 && (f.points[1][0] - 2.0).abs() < 1e-6);
}

#[test]
fn a_bad_fraction_is_refused() {
    let info = sensor(Profile::Rng19Rfl8Sig16Nir16, 2);
    for bad in [0.0, -1.0, 1.01, f64::NAN] {
        let cfg = AssemblerConfig {
            min_column_fraction: bad,
            ..AssemblerConfig::default()
        };
        assert!(FrameAssembler::new(&info, cfg).is_err(), "{bad}");
    }
}

proptest! {
    /// Random bytes of any length, some of them exactly a packet's size, never panic the
    /// assembler; every payload of the wrong size is counted as such.
    #[test]
    fn random_bytes_never_panic(
        legacy in any::<bool>(),
        payloads in proptest::collection::vec(
            prop_oneof![
                proptest::collection::vec(any::<u8>(), 0..200),
                proptest::collection::vec(any::<u8>(), 88..=88),
                proptest::collection::vec(any::<u8>(), 136..=136),
            ],
            0..40,
        ),
    ) {
        let json = format!(
            r#"{{"lidar_mode": "4x10", "data_format": {{"columns_per_frame": 4, "columns_per_packet": 2,
                "pixels_per_column": 2 {}}}, "beam_altitude_angles": [1, -1], "beam_azimuth_angles": [0, 0],
                "lidar_origin_to_beam_origin_mm": 10, "lidar_to_sensor_transform": [-1,0,0,0, 0,-1,0,0, 0,0,1,30, 0,0,0,1]}}"#,
            if legacy { "" } else { r#", "udp_profile_lidar": "RNG19_RFL8_SIG16_NIR16""# }
        );
        let info = SensorInfo::from_json(&json).unwrap();
        let size = PacketLayout::new(info.profile, 2, 2).packet_size();
        let mut asm = FrameAssembler::new(&info, AssemblerConfig { min_column_fraction: 0.25, ..AssemblerConfig::default() }).unwrap();
        let mut wrong = 0;
        for p in &payloads {
            if p.len() != size {
                wrong += 1;
            }
            for f in asm.push_packet(p, 7) {
                prop_assert!(f.points.len() <= 2 * 4 * 2);
                prop_assert!(f.points.iter().flatten().all(|v| v.is_finite()));
                prop_assert!(f.columns_received <= 4);
            }
        }
        asm.flush();
        let s = asm.stats();
        prop_assert_eq!(s.packets, payloads.len() as u64);
        prop_assert_eq!(s.wrong_size, wrong);
        prop_assert!(s.frames + s.incomplete_frames <= payloads.len() as u64 * 2);
    }
}
