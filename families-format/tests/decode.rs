//! Decoder guarantees: round trip, every corruption rejected with a typed error, never a panic.

use pgmorl_format::synthetic::{SplitMix64, Synthetic};
use pgmorl_format::*;
use proptest::prelude::*;

fn small(m: usize, families: usize, anchors: usize) -> Synthetic {
    Synthetic {
        env: "test",
        num_objectives: m,
        architecture: Architecture::tanh_mlp(3, &[5], 2).unwrap(),
        families,
        anchors_per_family: anchors,
        seed: 11,
    }
}

fn parse(bytes: &[u8]) -> Result<(), FormatError> {
    let aligned = AlignedBytes::new(bytes);
    FamilyFile::parse(aligned.as_bytes()).map(|_| ())
}

fn set_u32(bytes: &mut [u8], at: usize, v: u32) {
    bytes[at..at + 4].copy_from_slice(&v.to_le_bytes());
}

#[test]
fn every_single_bit_flip_is_rejected() {
    let bytes = small(2, 2, 3).encode().unwrap();
    let mut buf = AlignedBytes::new(&bytes);
    for byte in 0..bytes.len() {
        for bit in 0..8 {
            buf.as_bytes_mut()[byte] ^= 1 << bit;
            assert!(FamilyFile::parse(buf.as_bytes()).is_err(), "flip of bit {bit} in byte {byte} accepted");
            buf.as_bytes_mut()[byte] ^= 1 << bit;
        }
    }
    assert!(FamilyFile::parse(buf.as_bytes()).is_ok());
}

#[test]
fn every_truncation_is_rejected() {
    let bytes = small(3, 2, 3).encode().unwrap();
    for len in 0..bytes.len() {
        let err = parse(&bytes[..len]).unwrap_err();
        assert!(matches!(err, FormatError::Truncated { .. }), "len {len}: {err:?}");
    }
}

#[test]
fn random_and_mutated_inputs_never_panic() {
    // 100k inputs: pure noise, noise behind a valid header, and valid files with random byte edits
    // resealed so they get past the checksum and exercise every later check.
    let valid = small(2, 2, 3).encode().unwrap();
    let mut rng = SplitMix64::new(5);
    let mut accepted = 0;
    for i in 0..100_000u32 {
        let mut bytes = match i % 3 {
            0 => (0..rng.next_u64() % 300).map(|_| rng.next_u64() as u8).collect::<Vec<u8>>(),
            1 => {
                let mut b = valid[..32].to_vec();
                b.extend((0..rng.next_u64() % 400).map(|_| rng.next_u64() as u8));
                b
            }
            _ => valid.clone(),
        };
        if i % 3 != 0 && !bytes.is_empty() {
            for _ in 0..1 + rng.next_u64() % 4 {
                let at = (rng.next_u64() as usize) % bytes.len();
                bytes[at] = rng.next_u64() as u8;
            }
            if i % 2 == 0 {
                seal(&mut bytes);
            }
        }
        if parse(&bytes).is_ok() {
            accepted += 1;
        }
    }
    // Resealed edits of float payload bytes stay valid files; noise never is.
    assert!(accepted < 100_000 / 3, "{accepted} accepted");
}

#[test]
fn header_errors_are_typed() {
    let bytes = small(2, 1, 2).encode().unwrap();
    let mut b = bytes.clone();
    b[0] = b'X';
    assert_eq!(parse(&b), Err(FormatError::BadMagic));

    let mut b = bytes.clone();
    b[4] = 2;
    seal(&mut b);
    assert_eq!(parse(&b), Err(FormatError::UnsupportedVersion { major: 2, minor: 0 }));

    let mut b = bytes.clone();
    b[40] ^= 0x10;
    assert!(matches!(parse(&b), Err(FormatError::ChecksumMismatch { .. })));

    let mut b = bytes.clone();
    let blob_len = u32::from_le_bytes(b[24..28].try_into().unwrap());
    set_u32(&mut b, 24, blob_len + 4);
    seal(&mut b);
    assert_eq!(parse(&b), Err(FormatError::BadLength));

    assert_eq!(parse(&[]), Err(FormatError::Truncated { needed: 32, got: 0 }));
}

#[test]
fn misaligned_input_is_an_error_not_a_panic() {
    let bytes = small(2, 1, 2).encode().unwrap();
    let mut shifted = vec![0u8; bytes.len() + 1];
    shifted[1..].copy_from_slice(&bytes);
    let aligned = AlignedBytes::new(&shifted);
    assert_eq!(FamilyFile::parse(&aligned.as_bytes()[1..]).map(|_| ()), Err(FormatError::Misaligned));
}

#[test]
fn trailing_input_after_the_file_is_ignored() {
    let mut bytes = small(2, 1, 2).encode().unwrap();
    let len = bytes.len();
    bytes.extend_from_slice(&[0xFF; 64]);
    let aligned = AlignedBytes::new(&bytes);
    assert_eq!(FamilyFile::parse(aligned.as_bytes()).unwrap().len(), len);
}

/// Offset of the metadata record and its length.
fn meta_range(b: &[u8]) -> (usize, usize) {
    (32, u32::from_le_bytes(b[16..20].try_into().unwrap()) as usize)
}

#[test]
fn newer_minor_versions_may_append_metadata_same_minor_may_not() {
    let bytes = small(2, 1, 2).encode().unwrap();
    let (start, len) = meta_range(&bytes);
    // Append one metadata byte (the padding absorbs it when it fits: rebuild the tail to be sure).
    let blob_start = (start + len).div_ceil(16) * 16;
    let blob = &bytes[blob_start..];
    let mut b = bytes[..start + len].to_vec();
    b.push(0x7F);
    b.resize((start + len + 1).div_ceil(16) * 16, 0);
    b.extend_from_slice(blob);
    set_u32(&mut b, 16, len as u32 + 1);
    let total = b.len() as u32;
    set_u32(&mut b, 12, total);
    seal(&mut b);
    assert_eq!(parse(&b), Err(FormatError::TrailingMetadata));
    b[6] = (VERSION_MINOR + 1) as u8;
    seal(&mut b);
    assert_eq!(parse(&b), Ok(()));
}

#[test]
fn encoder_refuses_what_the_decoder_would_refuse() {
    let s = small(2, 1, 2);
    let mut fams = s.families();
    fams[0].anchors[0].params[3] = f32::NAN;
    assert!(matches!(encode(&s.spec(), &fams), Err(EncodeError::Invalid(FormatError::NonFinite { .. }))));

    let mut fams = s.families();
    fams[0].simplices = vec![vec![0, 0]];
    assert!(matches!(
        encode(&s.spec(), &fams),
        Err(EncodeError::Invalid(FormatError::BadSimplex { family: 0, simplex: 0 }))
    ));

    let mut fams = s.families();
    fams[0].simplices = vec![vec![0, 2]];
    assert!(matches!(encode(&s.spec(), &fams), Err(EncodeError::Invalid(FormatError::BadSimplex { .. }))));

    let mut fams = s.families();
    fams.push(FamilyData::default());
    assert!(matches!(encode(&s.spec(), &fams), Err(EncodeError::Invalid(FormatError::EmptyFamily { family: 1 }))));

    let mut fams = s.families();
    fams[0].anchors[1].params.pop();
    assert!(matches!(encode(&s.spec(), &fams), Err(EncodeError::Shape(_))));

    let mut spec = s.spec();
    spec.reference_point = Some(vec![1000.0, 0.0]);
    assert!(matches!(
        encode(&spec, &s.families()),
        Err(EncodeError::Invalid(FormatError::BadValue { field: Field::AnchorObjectives, .. }))
    ));

    let mut spec = s.spec();
    spec.objective_scale = Some(vec![1.0, 0.0]);
    assert!(matches!(
        encode(&spec, &s.families()),
        Err(EncodeError::Invalid(FormatError::BadValue { field: Field::ObjectiveScale, .. }))
    ));
}

#[test]
fn a_single_anchor_family_is_valid() {
    let s = small(2, 3, 1);
    let bytes = AlignedBytes::new(&s.encode().unwrap());
    let file = FamilyFile::parse(bytes.as_bytes()).unwrap();
    assert_eq!(file.num_families(), 3);
    assert!(file.families().all(|f| f.num_anchors() == 1 && f.num_simplices() == 0));
}

const GOLDEN_CRC: u32 = 0x6116_1CAD;

/// The committed golden file pins the exact bytes: an accidental encoding change fails here.
/// Regenerate with `PGMORL_BLESS=1 cargo test -p pgmorl-format --features std golden`.
#[test]
fn golden_file_bytes_are_stable() {
    // Exact binary fractions only (no transcendental functions), so every platform writes these bytes.
    let arch = Architecture::tanh_mlp(2, &[2], 1).unwrap();
    let anchor = |k: f32| AnchorData {
        objectives: vec![1.0 + k, 2.0 - k],
        weight: vec![0.5 + 0.25 * k, 0.5 - 0.25 * k],
        obs_mean: vec![0.0, 0.5],
        obs_inv_std: vec![1.0, 2.0],
        params: (0..arch.param_count()).map(|i| (i as f32 - 4.0) * 0.125 * (1.0 + k)).collect(),
    };
    let family = FamilyData { anchors: vec![anchor(0.0), anchor(1.0)], simplices: vec![vec![0, 1]] };
    let spec = FileSpec::new("golden", &["speed", "energy"], arch);
    let bytes = encode(&spec, &[family]).unwrap();
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/golden.pgmf");
    if std::env::var_os("PGMORL_BLESS").is_some() {
        std::fs::write(path, &bytes).unwrap();
    }
    let golden = std::fs::read(path).expect("golden file missing; run with PGMORL_BLESS=1");
    assert_eq!(bytes, golden, "encoding changed: update FORMAT.md §11 and bump the version if intended");
    // Pinned separately from the file so a careless re-bless is visible in review.
    assert_eq!(crc32(&golden), GOLDEN_CRC, "golden digest changed");
}

fn arb_synthetic() -> impl Strategy<Value = Synthetic> {
    (
        2usize..=3,
        1usize..=6,
        1usize..=3,
        proptest::collection::vec(1u16..=9, 0..=2),
        1usize..=3,
        1usize..=4,
        any::<u64>(),
    )
        .prop_map(|(m, obs, act, hidden, families, anchors, seed)| Synthetic {
            env: "prop",
            num_objectives: m,
            architecture: Architecture::tanh_mlp(obs as u16, &hidden, act as u16).unwrap(),
            families,
            anchors_per_family: anchors,
            seed,
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn round_trip(s in arb_synthetic()) {
        let spec = s.spec();
        let fams = s.families();
        let bytes = AlignedBytes::new(&encode(&spec, &fams).unwrap());
        let file = FamilyFile::parse(bytes.as_bytes()).unwrap();
        prop_assert_eq!(file.env(), "prop");
        prop_assert_eq!(file.num_objectives(), s.num_objectives);
        prop_assert_eq!(*file.architecture(), s.architecture);
        prop_assert_eq!(file.num_families(), fams.len());
        prop_assert_eq!(file.objective_names().count(), s.num_objectives);
        prop_assert_eq!(file.action_low(), &spec.action_low[..]);
        let mut global = 0;
        for (f, fam) in file.families().zip(&fams) {
            prop_assert_eq!(f.num_anchors(), fam.anchors.len());
            prop_assert_eq!(f.first_anchor(), global);
            for (k, a) in fam.anchors.iter().enumerate() {
                let got = f.anchor(k).unwrap();
                prop_assert_eq!(got.objectives, &a.objectives[..]);
                prop_assert_eq!(got.weight, &a.weight[..]);
                prop_assert_eq!(got.obs_mean, &a.obs_mean[..]);
                prop_assert_eq!(got.obs_inv_std, &a.obs_inv_std[..]);
                prop_assert_eq!(got.params, &a.params[..]);
                prop_assert_eq!(file.anchor(global + k).unwrap().params, &a.params[..]);
            }
            prop_assert_eq!(f.num_simplices(), fam.simplices.len());
            for (j, sx) in fam.simplices.iter().enumerate() {
                let simplex = f.simplex(j).unwrap();
                prop_assert_eq!(simplex.vertices(), &sx[..]);
            }
            global += fam.anchors.len();
        }
        prop_assert_eq!(file.num_anchors(), global);
        prop_assert!(file.anchor(global).is_none());
    }

    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..512)) {
        let _ = parse(&bytes);
    }
}

/// FORMAT.md's worked example must show the golden file's actual bytes.
#[test]
fn format_md_worked_example_matches_the_golden_file() {
    let doc = include_str!("../FORMAT.md");
    let start = doc.find("<!-- golden-hex-begin -->").expect("begin marker");
    let end = doc.find("<!-- golden-hex-end -->").expect("end marker");
    let mut listed = Vec::new();
    for line in doc[start..end].lines().filter(|l| l.len() > 6 && l.as_bytes()[4] == b':') {
        for pair in line[5..].split_whitespace() {
            listed.push(u8::from_str_radix(pair, 16).expect("hex byte"));
        }
    }
    let golden = std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/golden.pgmf")).unwrap();
    assert_eq!(listed, golden);
}
