//! Tests: targets (families, numbering, geometry, sheets).

use boresight::targets::{canonical_code, mirror_code, parse_id_list, Family, TargetPattern};
use boresight::targets::{Polarity, TargetError};

/// The first entries of `code2metashape12` and `code2metashape14`, copied from
/// `matthiashar/marker_detection` `include/codes.h` (commit 092e902f, MIT licence), which
/// lists the Metashape target codes in target-number order (id = index + 1). These are data
/// from an independent implementation, not produced by our rule.
const MATTHIASHAR_METASHAPE12_HEAD: [u32; 24] = [
    71, 75, 77, 83, 85, 89, 95, 99, 101, 105, 111, 113, 119, 123, 125, 135, 139, 141, 147, 149,
    153, 159, 163, 165,
];
/// The last 16 entries of `code2metashape12` in the same file.
const MATTHIASHAR_METASHAPE12_TAIL: [u32; 16] = [
    1365, 1375, 1391, 1399, 1403, 1455, 1463, 1467, 1495, 1499, 1535, 1755, 1791, 1919, 1983, 2015,
];
/// Entries 38..=45 of `code2metashape12` (ids 38-45; around the first gap of the rule).
const MATTHIASHAR_METASHAPE12_38_45: [u32; 8] = [221, 231, 235, 237, 243, 245, 249, 255];
/// The first 16 entries of `code2metashape14` in the same file.
const MATTHIASHAR_METASHAPE14_HEAD: [u32; 16] = [
    135, 139, 141, 147, 149, 153, 159, 163, 165, 169, 175, 177, 183, 187, 189, 195,
];
/// The last 10 entries of `code2metashape14` in the same file.
const MATTHIASHAR_METASHAPE14_TAIL: [u32; 10] =
    [6107, 6143, 7023, 7031, 7095, 7167, 7679, 7935, 8063, 8127];

#[test]
fn family_counts_match_published_sizes() {
    let expected = [
        (Family::Metashape12, 161),
        (Family::Metashape14, 561),
        (Family::Metashape16, 2001),
        (Family::Metashape20, 26013),
        (Family::Aicon12, 147),
        (Family::Aicon14, 516),
    ];
    for (f, n) in expected {
        assert_eq!(f.codes().len(), n, "{f}");
        assert_eq!(f.count() as usize, n, "{f}");
    }
}

#[test]
fn pinned_codes() {
    let m12 = Family::Metashape12;
    assert_eq!(m12.code_of(1), Some(71));
    assert_eq!(m12.code_of(2), Some(75));
    assert_eq!(m12.code_of(3), Some(77));
    assert_eq!(m12.code_of(161), Some(2015));
    assert_eq!(m12.code_of(162), None);
    assert_eq!(m12.code_of(0), None);
    let m14 = Family::Metashape14;
    assert_eq!(m14.code_of(1), Some(135));
    assert_eq!(m14.code_of(561), Some(8127));
    assert_eq!(Family::Aicon14.code_of(1), Some(129));
}

#[test]
fn metashape_tables_match_matthiashar_codes_h() {
    let m12 = Family::Metashape12.codes();
    assert_eq!(&m12[..24], &MATTHIASHAR_METASHAPE12_HEAD);
    assert_eq!(&m12[145..161], &MATTHIASHAR_METASHAPE12_TAIL);
    assert_eq!(&m12[37..45], &MATTHIASHAR_METASHAPE12_38_45);
    // codes.h's table has 161 entries ending in 2015.
    assert_eq!(m12.last(), Some(&2015));
    let m14 = Family::Metashape14.codes();
    assert_eq!(&m14[..16], &MATTHIASHAR_METASHAPE14_HEAD);
    // codes.h's 14-bit table has 561 entries.
    assert_eq!(&m14[551..561], &MATTHIASHAR_METASHAPE14_TAIL);
}

#[test]
fn id_of_inverts_code_of_and_codes_are_canonical() {
    for f in Family::ALL {
        let n = f.bits();
        for (i, &c) in f.codes().iter().enumerate() {
            let id = i as u32 + 1;
            assert_eq!(canonical_code(c, n), c, "{f} #{id}");
            assert_eq!(f.id_of(c), Some(id), "{f} #{id}");
            assert_eq!(f.code_of(id), Some(c));
            // Any rotation of a valid code names the same target.
            let rotated = ((c << 5) | (c >> (n - 5))) & ((1 << n) - 1);
            assert_eq!(f.id_of(canonical_code(rotated, n)), Some(id));
        }
        // Mirror images of valid codes are valid codes (the families are closed under
        // reflection) and mirroring twice is the identity.
        for &c in f.codes() {
            let m = mirror_code(c, n);
            assert!(f.id_of(m).is_some(), "{f} mirror of {c}");
            assert_eq!(mirror_code(m, n), c);
        }
    }
}

#[test]
fn rules_checked_by_brute_force() {
    // Independent statement of the rules over all 2^12 patterns, counting orbits.
    let n = 12u32;
    let mut meta = std::collections::BTreeSet::new();
    let mut aicon = std::collections::BTreeSet::new();
    for c in 0u32..(1 << n) {
        let bits: Vec<bool> = (0..n).map(|s| c >> s & 1 == 1).collect();
        let pop = bits.iter().filter(|b| **b).count();
        if pop == 0 || pop == n as usize || pop % 2 == 1 {
            continue;
        }
        let k = (0..n)
            .map(|r| ((c << r) | (c >> (n - r))) & 0xfff)
            .min()
            .unwrap();
        // Longest run of empty sectors walking around the ring twice.
        let mut run = 0;
        let mut longest = 0;
        for i in 0..2 * n as usize {
            if bits[i % n as usize] {
                run = 0;
            } else {
                run += 1;
                longest = longest.max(run);
            }
        }
        if pop >= 4 && longest <= 5 {
            meta.insert(k);
        }
        if (0..6).any(|s| bits[s] && bits[s + 6]) {
            aicon.insert(k);
        }
    }
    assert_eq!(
        Family::Metashape12.codes(),
        meta.into_iter().collect::<Vec<_>>()
    );
    assert_eq!(
        Family::Aicon12.codes(),
        aicon.into_iter().collect::<Vec<_>>()
    );
}

#[test]
fn mirror_pairs_12_bit() {
    let f = Family::Metashape12;
    for (a, b) in [(1, 12), (2, 10), (3, 6), (7, 15)] {
        let ca = f.code_of(a).unwrap();
        let cb = f.code_of(b).unwrap();
        assert_eq!(f.id_of(mirror_code(ca, 12)), Some(b), "#{a}");
        assert_eq!(f.id_of(mirror_code(cb, 12)), Some(a), "#{b}");
    }
    // 110 of the 161 codes are not mirror symmetric (REFERENCE.md).
    let asym = f
        .codes()
        .iter()
        .filter(|&&c| mirror_code(c, 12) != c)
        .count();
    assert_eq!(asym, 110);
}

#[test]
fn rotationally_symmetric_12_bit_ids() {
    let f = Family::Metashape12;
    let sym: Vec<u32> = (1..=f.count())
        .filter(|&id| f.is_rotationally_symmetric(id))
        .collect();
    assert_eq!(
        sym,
        [31, 57, 81, 94, 114, 123, 126, 138, 146, 154, 157, 161]
    );
    // RealityCapture skips exactly the 180°-symmetric #31, #57, #81 = 195, 325, 455.
    assert_eq!(f.code_of(31), Some(195));
    assert_eq!(f.code_of(57), Some(325));
    assert_eq!(f.code_of(81), Some(455));
    assert!(!f.is_rotationally_symmetric(0));
    assert!(!f.is_rotationally_symmetric(1000));
}

#[test]
fn aicon14_number_one_matches_real_target() {
    // coded_targets_real/expected.md (matthiashar/marker_detection in.jpg, AICON 14-bit
    // numbering): target 1 shows "two opposite single-bit segments".
    let c = Family::Aicon14.code_of(1).unwrap();
    assert_eq!(c.count_ones(), 2);
    assert_eq!(c, 1 | 1 << 7);
    // 515 of the 516 AICON 14-bit codes are also Metashape 14-bit codes (REFERENCE.md).
    let both = Family::Aicon14
        .codes()
        .iter()
        .filter(|&&c| Family::Metashape14.id_of(c).is_some())
        .count();
    assert_eq!(both, 515);
}

#[test]
fn family_names_round_trip() {
    for f in Family::ALL {
        assert_eq!(Family::from_name(f.name()), Ok(f));
        let json = serde_json::to_string(&f).unwrap();
        assert_eq!(json, format!("\"{}\"", f.name()));
        assert_eq!(serde_json::from_str::<Family>(&json).unwrap(), f);
    }
    match Family::from_name("metashape13") {
        Err(TargetError::UnknownFamily { valid, .. }) => {
            assert!(valid.contains("metashape12") && valid.contains("aicon14"))
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(Family::Metashape12.ring_radii(), (2.25, 3.5));
    assert_eq!(Family::Aicon14.ring_radii(), (2.0, 3.0));
}

#[test]
fn pattern_is_dark_at_follows_the_sector_convention() {
    let r = 4.0;
    let p = TargetPattern::coded(Family::Metashape12, 1, Polarity::BlackOnWhite, r).unwrap();
    assert_eq!(p.code, 71); // 0000 0100 0111: sectors 0, 1, 2 and 6 filled
    assert!(p.is_dark_at(0.0, 0.0));
    assert!(p.is_dark_at(r, 0.0));
    assert!(!p.is_dark_at(1.5 * r, 0.0));
    let mid = 2.8 * r;
    for s in 0..12 {
        // Centre of sector s, counter-clockwise from 3 o'clock with y up.
        let a = (s as f64 + 0.5) * std::f64::consts::TAU / 12.0;
        let dark = p.is_dark_at(mid * a.cos(), mid * a.sin());
        assert_eq!(dark, 71 >> s & 1 == 1, "sector {s}");
        // Outside the ring and inside the quiet zone: background.
        assert!(!p.is_dark_at(3.6 * r * a.cos(), 3.6 * r * a.sin()));
        assert!(!p.is_dark_at(2.2 * r * a.cos(), 2.2 * r * a.sin()));
    }
    assert_eq!(p.quiet_zone_radius(), 4.5 * r);
    let q = TargetPattern {
        polarity: Polarity::WhiteOnBlack,
        ..p
    };
    assert!(!q.is_dark_at(0.0, 0.0));
    assert!(q.is_dark_at(1.5 * r, 0.0));
    assert!(q.is_dark_at(100.0 * r, 0.0));
    let u = TargetPattern::uncoded(Polarity::BlackOnWhite, 2.0);
    assert!(u.is_dark_at(1.9, 0.0) && !u.is_dark_at(2.1, 0.0) && !u.is_dark_at(5.0, 0.0));
    assert_eq!(u.id(), None);
    assert_eq!(p.id(), Some(1));
    assert!(matches!(
        TargetPattern::coded(Family::Metashape12, 162, Polarity::BlackOnWhite, 1.0),
        Err(TargetError::UnknownId {
            id: 162,
            count: 161,
            ..
        })
    ));
    assert!(TargetPattern::coded(Family::Metashape12, 1, Polarity::BlackOnWhite, -1.0).is_err());
}

#[test]
fn id_lists() {
    assert_eq!(parse_id_list("1-5").unwrap(), [1, 2, 3, 4, 5]);
    assert_eq!(parse_id_list("1,5, 9-12").unwrap(), [1, 5, 9, 10, 11, 12]);
    assert_eq!(parse_id_list("7").unwrap(), [7]);
    for bad in [
        "",
        "1,,2",
        "0-3",
        "5-2",
        "a",
        "1-2-3",
        "1,1",
        "1-4000000000",
    ] {
        assert!(parse_id_list(bad).is_err(), "{bad}");
    }
}
