//! The decoders never trust their input: property tests over random and mutated bytes for
//! every type of `lcmtypes/` and of the conformance corpus, plus targeted hostile messages.

use lcm_codec::{DecodeError, Message};
use proptest::prelude::*;

use crate::conformance::{Entry, SplitMix, corpus_entries, lhd_entries};

fn all_entries() -> Vec<Entry> {
    let mut e = lhd_entries();
    e.extend(corpus_entries());
    e
}

/// Types without `boolean` members re-encode any accepted input to exactly the same bytes.
fn has_no_booleans(type_name: &str) -> bool {
    type_name.starts_with("lhd.")
}

/// A mutation of a valid message.
#[derive(Debug, Clone)]
enum Mutation {
    Flip {
        at: usize,
        mask: u8,
    },
    Truncate {
        at: usize,
    },
    Insert {
        at: usize,
        byte: u8,
    },
    Remove {
        at: usize,
    },
    /// Overwrites four bytes with an int32 (hits length fields).
    Length {
        at: usize,
        value: i32,
    },
}

fn mutation() -> impl Strategy<Value = Mutation> {
    let value = prop_oneof![
        Just(i32::MAX),
        Just(i32::MIN),
        Just(-1),
        Just(0),
        Just(1),
        0..64i32,
        any::<i32>()
    ];
    prop_oneof![
        (any::<usize>(), 1..=255u8).prop_map(|(at, mask)| Mutation::Flip { at, mask }),
        any::<usize>().prop_map(|at| Mutation::Truncate { at }),
        (any::<usize>(), any::<u8>()).prop_map(|(at, byte)| Mutation::Insert { at, byte }),
        any::<usize>().prop_map(|at| Mutation::Remove { at }),
        (any::<usize>(), value).prop_map(|(at, value)| Mutation::Length { at, value }),
    ]
}

fn apply(bytes: &mut Vec<u8>, m: &Mutation) {
    if bytes.is_empty() {
        return;
    }
    let n = bytes.len();
    match *m {
        Mutation::Flip { at, mask } => bytes[at % n] ^= mask,
        Mutation::Truncate { at } => bytes.truncate(at % n),
        Mutation::Insert { at, byte } => bytes.insert(at % (n + 1), byte),
        Mutation::Remove { at } => {
            bytes.remove(at % n);
        }
        Mutation::Length { at, value } => {
            let at = at % n;
            for (i, b) in value.to_be_bytes().iter().enumerate() {
                if let Some(slot) = bytes.get_mut(at + i) {
                    *slot = *b;
                }
            }
        }
    }
}

/// Decodes with every type; whatever is accepted must re-encode, stably.
fn check_all(entries: &[Entry], bytes: &[u8]) -> Result<(), TestCaseError> {
    for e in entries {
        if let Some(re) = (e.reencode)(bytes) {
            let re = re.map_err(|err| {
                TestCaseError::fail(format!(
                    "{}: accepted input does not re-encode: {err}",
                    e.type_name
                ))
            })?;
            let again = (e.reencode)(&re).ok_or_else(|| {
                TestCaseError::fail(format!("{}: own encoding rejected", e.type_name))
            })?;
            prop_assert_eq!(
                again.as_ref().ok(),
                Some(&re),
                "{}: re-encoding not stable",
                e.type_name
            );
            if has_no_booleans(e.type_name) {
                prop_assert_eq!(
                    &re[..],
                    bytes,
                    "{}: accepted input re-encodes differently",
                    e.type_name
                );
            }
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 20_000, failure_persistence: None, ..ProptestConfig::default() })]

    /// Random bytes, half of them behind a valid fingerprint.
    #[test]
    fn random_bytes_never_panic(which in 0usize..17, prefix in any::<bool>(), tail in proptest::collection::vec(any::<u8>(), 0..600)) {
        let entries = all_entries();
        let mut bytes = Vec::new();
        if prefix {
            bytes.extend_from_slice(&entries[which % entries.len()].fingerprint.to_be_bytes());
        }
        bytes.extend_from_slice(&tail);
        check_all(&entries, &bytes)?;
    }

    /// Valid messages of every type with one to four mutations.
    #[test]
    fn mutated_messages_never_panic(seed in any::<u64>(), which in 0usize..17, muts in proptest::collection::vec(mutation(), 1..5)) {
        let entries = all_entries();
        let e = &entries[which % entries.len()];
        let mut bytes = (e.random_bytes)(&mut SplitMix(seed));
        for m in &muts {
            apply(&mut bytes, m);
        }
        check_all(&entries, &bytes)?;
    }
}

#[test]
fn every_truncation_of_every_type_is_an_error() {
    let mut rng = SplitMix(7);
    for e in all_entries() {
        for _ in 0..20 {
            let bytes = (e.random_bytes)(&mut rng);
            assert!(
                (e.reencode)(&bytes).is_some(),
                "{}: valid message rejected",
                e.type_name
            );
            for cut in 0..bytes.len() {
                assert!(
                    (e.reencode)(&bytes[..cut]).is_none(),
                    "{}: truncated to {cut} accepted",
                    e.type_name
                );
            }
            let mut longer = bytes.clone();
            longer.push(0);
            assert!(
                (e.reencode)(&longer).is_none(),
                "{}: trailing byte accepted",
                e.type_name
            );
        }
    }
}

fn cloud_header(num_points: i32) -> Vec<u8> {
    let mut b = crate::PointCloud::FINGERPRINT.to_be_bytes().to_vec();
    b.extend_from_slice(&1i64.to_be_bytes()); // utime
    b.extend_from_slice(&2i64.to_be_bytes()); // seq
    b.extend_from_slice(&6i32.to_be_bytes());
    b.extend_from_slice(b"lidar\0");
    b.extend_from_slice(&num_points.to_be_bytes());
    b
}

#[test]
fn hostile_point_clouds_are_rejected_with_typed_errors() {
    use crate::PointCloud;
    // Claims 2^31-1 points in a 40-byte message: rejected before allocating.
    let err = PointCloud::decode(&cloud_header(i32::MAX)).unwrap_err();
    assert_eq!(
        err,
        DecodeError::InvalidLength {
            field: "x",
            length: i64::from(i32::MAX)
        }
    );
    let err = PointCloud::decode(&cloud_header(-1)).unwrap_err();
    assert_eq!(
        err,
        DecodeError::InvalidLength {
            field: "x",
            length: -1
        }
    );

    let mut wrong = cloud_header(0);
    wrong[0] ^= 1;
    assert!(matches!(
        PointCloud::decode(&wrong),
        Err(DecodeError::WrongFingerprint {
            type_name: "lhd.point_cloud_t",
            ..
        })
    ));

    let mut no_nul = cloud_header(0);
    no_nul[8 + 16 + 4 + 5] = b'!';
    assert_eq!(
        PointCloud::decode(&no_nul).unwrap_err(),
        DecodeError::InvalidString {
            field: "frame",
            reason: "not NUL-terminated"
        }
    );

    let mut huge_string = cloud_header(0);
    huge_string[24..28].copy_from_slice(&i32::MAX.to_be_bytes());
    assert_eq!(
        PointCloud::decode(&huge_string).unwrap_err(),
        DecodeError::InvalidLength {
            field: "frame",
            length: i64::from(i32::MAX)
        }
    );

    // A complete empty cloud decodes.
    let mut ok = cloud_header(0);
    for _ in 0..3 {
        ok.extend_from_slice(&0i32.to_be_bytes());
    }
    assert_eq!(PointCloud::decode(&ok).unwrap().frame, "lidar");
}

#[test]
fn length_members_that_disagree_cannot_be_encoded() {
    use crate::{Heartbeat, PointCloud};
    use lcm_codec::EncodeError;
    let cloud = PointCloud {
        num_points: 2,
        x: vec![1.0, 2.0],
        y: vec![1.0, 2.0],
        z: vec![1.0],
        ..PointCloud::default()
    };
    assert_eq!(
        cloud.encode(),
        Err(EncodeError::LengthMismatch {
            field: "z",
            length_field: "num_points",
            declared: 2,
            actual: 1
        })
    );
    let hb = Heartbeat {
        num_counters: -1,
        ..Heartbeat::default()
    };
    assert!(matches!(
        hb.encode(),
        Err(EncodeError::LengthMismatch { declared: -1, .. })
    ));
    let hb = Heartbeat {
        program: "a\0b".into(),
        ..Heartbeat::default()
    };
    assert!(matches!(
        hb.encode(),
        Err(EncodeError::Invalid {
            field: "program",
            ..
        })
    ));
}

#[test]
fn empty_rows_are_bounded() {
    use crate::corpus::corpus::Grid;
    // rows = 2, cols = 0: rows of nothing are legal ...
    let mut g = Grid {
        rows: 2,
        cols: 0,
        ..Grid::default()
    };
    g.v = vec![vec![], vec![]];
    g.w = vec![[0; 4]; 2];
    g.blob = [vec![], vec![]];
    g.names = vec![Default::default(), Default::default()];
    g.pts = vec![Default::default(), Default::default()];
    g.cube = vec![vec![], vec![]];
    let bytes = g.encode().unwrap();
    assert_eq!(Grid::decode(&bytes).unwrap(), g);

    // ... but a few bytes claiming more empty rows than MAX_EMPTY_ELEMENTS are refused before
    // anything is allocated (each row would cost a Vec header).
    use crate::corpus::corpus::Sparse;
    let max = lcm_codec::wire::MAX_EMPTY_ELEMENTS;
    let ok = Sparse {
        rows: i32::try_from(max).unwrap(),
        cols: 0,
        v: vec![vec![]; max],
    };
    let bytes = ok.encode().unwrap();
    assert_eq!(bytes.len(), 16);
    assert_eq!(Sparse::decode(&bytes).unwrap(), ok);
    let too_many = Sparse {
        rows: ok.rows + 1,
        cols: 0,
        v: vec![vec![]; max + 1],
    };
    assert_eq!(
        Sparse::decode(&too_many.encode().unwrap()).unwrap_err(),
        DecodeError::InvalidLength {
            field: "v",
            length: i64::from(ok.rows + 1)
        }
    );
}
