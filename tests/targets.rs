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

// ---------------------------------------------------------------------------------------
// Sheets: decode the geometry back out of the SVG that was written.

use boresight::targets::sheet::{self, PageSize, SheetError, SheetSpec};
use std::f64::consts::TAU;

/// One target as recovered from the SVG drawing alone (no `data-*` attributes).
#[derive(Debug)]
struct DecodedTarget {
    x_mm: f64,
    y_mm: f64,
    dot_radius_mm: f64,
    /// (inner, outer) ring radius in mm, `None` without sectors.
    ring_mm: Option<(f64, f64)>,
    /// Bit s set iff the centre of sector s (counter-clockwise from 3 o'clock, y up on the
    /// print) lies inside a drawn sector path.
    code: u32,
    label: String,
    ink: String,
}

fn attr(n: roxmltree::Node, name: &str) -> f64 {
    n.attribute(name)
        .unwrap_or_else(|| panic!("missing {name}"))
        .parse()
        .unwrap()
}

/// Corners a, b, c, d; (outer, inner) radius; (large-arc, sweep) flags of both arcs.
type SectorPath = ([(f64, f64); 4], (f64, f64), (u8, u8), (u8, u8));

/// Parses `M ax ay A R R 0 L S bx by L cx cy A r r 0 L S' dx dy Z` (what an annular sector
/// must look like) and returns the four corners, radii and flags.
fn parse_sector(d: &str) -> SectorPath {
    let t: Vec<&str> = d.split_whitespace().collect();
    assert_eq!(t.len(), 23, "{d}");
    assert_eq!((t[0], t[3], t[11], t[14], t[22]), ("M", "A", "L", "A", "Z"));
    let f = |i: usize| t[i].parse::<f64>().unwrap();
    let u = |i: usize| t[i].parse::<u8>().unwrap();
    assert_eq!(f(4), f(5), "circular arcs");
    assert_eq!(f(15), f(16));
    (
        [(f(1), f(2)), (f(9), f(10)), (f(12), f(13)), (f(20), f(21))],
        (f(4), f(15)),
        (u(7), u(8)),
        (u(18), u(19)),
    )
}

/// Print angle (counter-clockwise from +x, y up) of page point p around centre c (y down).
fn print_angle(c: (f64, f64), p: (f64, f64)) -> f64 {
    (-(p.1 - c.1)).atan2(p.0 - c.0).rem_euclid(TAU)
}

fn decode_svg(svg: &str, bits: u32) -> (roxmltree::Document<'_>, Vec<DecodedTarget>) {
    let doc = roxmltree::Document::parse(svg).unwrap();
    let mut out = Vec::new();
    for g in doc
        .descendants()
        .filter(|n| n.has_tag_name("g") && n.attribute("class") == Some("target"))
    {
        let dot = g.children().find(|n| n.has_tag_name("circle")).unwrap();
        let (cx, cy, r) = (attr(dot, "cx"), attr(dot, "cy"), attr(dot, "r"));
        let ink = dot.attribute("fill").unwrap().to_string();
        let mut code = 0u32;
        let mut ring: Option<(f64, f64)> = None;
        for p in g.children().filter(|n| n.has_tag_name("path")) {
            assert_eq!(p.attribute("fill"), Some(ink.as_str()));
            let (pts, (ro, ri), (large_o, sweep_o), (large_i, sweep_i)) =
                parse_sector(p.attribute("d").unwrap());
            // Corners lie on the circles the arcs claim.
            let dist = |q: (f64, f64)| (q.0 - cx).hypot(q.1 - cy);
            for (q, rad) in pts.iter().zip([ro, ro, ri, ri]) {
                assert!((dist(*q) - rad).abs() < 1e-5, "{q:?} {rad}");
            }
            match ring {
                None => ring = Some((ri, ro)),
                Some(rr) => assert_eq!(rr, (ri, ro)),
            }
            // Outer arc counter-clockwise on the print = sweep 0 in the y-down page frame;
            // inner arc back the other way.
            assert_eq!((sweep_o, sweep_i), (0, 1));
            let a0 = print_angle((cx, cy), pts[0]);
            let a1 = print_angle((cx, cy), pts[1]);
            assert!((print_angle((cx, cy), pts[2]) - a1).abs() < 1e-6);
            assert!((print_angle((cx, cy), pts[3]) - a0).abs() < 1e-6);
            let mut span = (a1 - a0).rem_euclid(TAU);
            if span < 1e-9 {
                span = TAU;
            }
            assert_eq!(large_o, u8::from(span > std::f64::consts::PI));
            assert_eq!(large_i, large_o);
            // Edges fall on sector boundaries.
            let step = TAU / f64::from(bits);
            for a in [a0, a1] {
                let k = a / step;
                assert!((k - k.round()).abs() < 1e-6, "edge at {a} rad");
            }
            for s in 0..bits {
                let mid = (f64::from(s) + 0.5) * step;
                if (mid - a0).rem_euclid(TAU) < span {
                    assert_eq!(code >> s & 1, 0, "sector {s} drawn twice");
                    code |= 1 << s;
                }
            }
        }
        let label = g
            .children()
            .find(|n| n.has_tag_name("text"))
            .and_then(|n| n.text())
            .unwrap()
            .to_string();
        out.push(DecodedTarget {
            x_mm: cx,
            y_mm: cy,
            dot_radius_mm: r,
            ring_mm: ring,
            code,
            label,
            ink,
        });
    }
    (doc, out)
}

fn check_page_scale(doc: &roxmltree::Document, w: f64, h: f64) {
    let root = doc.root_element();
    assert_eq!(root.attribute("width"), Some(format!("{w}mm").as_str()));
    assert_eq!(root.attribute("height"), Some(format!("{h}mm").as_str()));
    assert_eq!(
        root.attribute("viewBox"),
        Some(format!("0 0 {w} {h}").as_str())
    );
    let bar = doc
        .descendants()
        .find(|n| n.attribute("id") == Some("scale-bar-length"))
        .unwrap();
    assert_eq!(attr(bar, "width"), 100.0);
    let x = attr(bar, "x");
    assert!(x >= 0.0 && x + 100.0 <= w);
    // The bar's end ticks are exactly 100 user units (= mm) apart.
    let ticks: Vec<f64> = doc
        .descendants()
        .filter(|n| n.attribute("class") == Some("tick"))
        .map(|n| attr(n, "x") + 0.5 * attr(n, "width"))
        .collect();
    assert_eq!(ticks.len(), 11);
    assert!((ticks[10] - ticks[0] - 100.0).abs() < 1e-9);
}

#[test]
fn svg_sheet_decodes_to_the_requested_targets() {
    for (family, ids, r, polarity) in [
        (Family::Metashape12, "1-60", 4.0, Polarity::BlackOnWhite),
        (
            Family::Metashape12,
            "150-161,31,57",
            2.0,
            Polarity::WhiteOnBlack,
        ),
        (
            Family::Metashape14,
            "1,5,9-12,561",
            3.0,
            Polarity::BlackOnWhite,
        ),
        (
            Family::Metashape20,
            "26013,1,777",
            2.5,
            Polarity::BlackOnWhite,
        ),
        (Family::Aicon14, "1-9,516", 3.0, Polarity::BlackOnWhite),
        (Family::Aicon12, "147", 6.0, Polarity::WhiteOnBlack),
    ] {
        let spec = SheetSpec {
            family: Some(family),
            ids: parse_id_list(ids).unwrap(),
            dot_radius_mm: r,
            polarity,
            page: PageSize::A4,
            margin_mm: SheetSpec::DEFAULT_MARGIN_MM,
        };
        let layout = sheet::layout(&spec).unwrap();
        let mut seen = Vec::new();
        for page in 0..layout.pages.len() {
            let svg = sheet::render_svg(&layout, page);
            let (doc, targets) = decode_svg(&svg, family.bits());
            check_page_scale(&doc, 210.0, 297.0);
            let (inner, outer) = family.ring_radii();
            for t in &targets {
                assert!((t.dot_radius_mm - r).abs() < 1e-9);
                let (ri, ro) = t.ring_mm.unwrap();
                assert!((ri / t.dot_radius_mm - inner).abs() < 1e-9, "{family}");
                assert!((ro / t.dot_radius_mm - outer).abs() < 1e-9, "{family}");
                let id = family.id_of(canonical_code(t.code, family.bits())).unwrap();
                // Printed in canonical orientation: the drawn bits are the canonical code.
                assert_eq!(t.code, family.code_of(id).unwrap());
                assert_eq!(t.label, id.to_string());
                let expected_ink = match polarity {
                    Polarity::BlackOnWhite => "black",
                    Polarity::WhiteOnBlack => "white",
                };
                assert_eq!(t.ink, expected_ink);
                // On the page, with the whole quiet zone inside the margins.
                let qz = (outer + 1.0) * r;
                assert!(t.x_mm - qz >= 10.0 - 1e-9 && t.x_mm + qz <= 200.0 + 1e-9);
                assert!(t.y_mm - qz >= 10.0 - 1e-9 && t.y_mm + qz <= 287.0 + 1e-9);
                seen.push(id);
            }
            // Quiet zones do not overlap.
            for (i, a) in targets.iter().enumerate() {
                for b in &targets[i + 1..] {
                    let d = (a.x_mm - b.x_mm).hypot(a.y_mm - b.y_mm);
                    assert!(d >= 2.0 * (outer + 1.0) * r - 1e-9, "{d}");
                }
            }
        }
        assert_eq!(seen, spec.ids, "{family} {ids}");
    }
}

#[test]
fn svg_geometry_agrees_with_is_dark_at() {
    // Sample the drawn sector paths (as decoded) and TargetPattern::is_dark_at on a polar grid.
    let spec = SheetSpec {
        family: Some(Family::Metashape16),
        ids: vec![1, 2, 1000, 2001],
        dot_radius_mm: 3.0,
        polarity: Polarity::BlackOnWhite,
        page: PageSize::A4,
        margin_mm: 10.0,
    };
    let layout = sheet::layout(&spec).unwrap();
    let (_, targets) = decode_svg(&sheet::render_svg(&layout, 0), 16);
    for (t, placed) in targets.iter().zip(&layout.pages[0]) {
        let (ri, ro) = t.ring_mm.unwrap();
        for k in 0..720 {
            let a = (f64::from(k) + 0.25) * TAU / 720.0;
            let rho = 0.5 * (ri + ro);
            let s = (a / (TAU / 16.0)).floor() as u32;
            assert_eq!(
                placed.pattern.is_dark_at(rho * a.cos(), rho * a.sin()),
                t.code >> s & 1 == 1
            );
        }
    }
}

#[test]
fn uncoded_sheet_and_page_sizes() {
    let spec = SheetSpec {
        family: None,
        ids: (1..=20).collect(),
        dot_radius_mm: 5.0,
        polarity: Polarity::BlackOnWhite,
        page: PageSize::parse("300x200").unwrap(),
        margin_mm: 10.0,
    };
    let layout = sheet::layout(&spec).unwrap();
    let svg = sheet::render_svg(&layout, 0);
    let (doc, targets) = decode_svg(&svg, 12);
    check_page_scale(&doc, 300.0, 200.0);
    assert_eq!(targets.len(), 20);
    assert!(targets.iter().all(|t| t.ring_mm.is_none() && t.code == 0));
    assert_eq!(PageSize::parse("a3").unwrap().size_mm(), (297.0, 420.0));
    assert_eq!(PageSize::parse("A2").unwrap().size_mm(), (420.0, 594.0));
    assert_eq!(PageSize::parse("Letter").unwrap().size_mm(), (215.9, 279.4));
    for bad in ["A5", "0x100", "axb", "-3x4"] {
        assert!(matches!(
            PageSize::parse(bad),
            Err(SheetError::InvalidPage { .. })
        ));
    }
}

#[test]
fn sheet_errors() {
    let mut spec = SheetSpec {
        family: Some(Family::Metashape12),
        ids: vec![1, 162],
        dot_radius_mm: 4.0,
        polarity: Polarity::BlackOnWhite,
        page: PageSize::A4,
        margin_mm: 10.0,
    };
    let e = sheet::layout(&spec).unwrap_err();
    assert!(
        e.to_string().contains("#162") && e.to_string().contains("1 to 161"),
        "{e}"
    );
    spec.ids = vec![1];
    spec.dot_radius_mm = 30.0; // needs a 270 mm cell
    assert!(matches!(
        sheet::layout(&spec),
        Err(SheetError::DoesNotFit { .. })
    ));
    spec.dot_radius_mm = 4.0;
    spec.ids = (1..=161).collect();
    let layout = sheet::layout(&spec).unwrap();
    let per_page = layout.grid.0 * layout.grid.1;
    assert_eq!(layout.pages.len(), 161usize.div_ceil(per_page));
    assert!(layout.pages.iter().all(|p| p.len() <= per_page));
}

// ---------------------------------------------------------------------------------------
// Command line.

fn boresight(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_boresight"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn cli_list() {
    let out = boresight(&["targets", "list", "--family", "metashape12"]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 161);
    assert_eq!(lines[0], "1 71");
    assert_eq!(lines[160], "161 2015");
    let out = boresight(&["targets", "list", "--family", "aicon14", "--json"]);
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["family"], "aicon14");
    assert_eq!(v["targets"].as_array().unwrap().len(), 516);
    assert_eq!(v["targets"][0]["code"], 129);
    let out = boresight(&["targets", "list", "--family", "metashape13"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("metashape12"));
}

#[test]
fn cli_print_svg_pdf_and_refusals() {
    let dir = tempfile::tempdir().unwrap();
    let svg = dir.path().join("sheet.svg");
    let s = svg.to_str().unwrap();
    let args = [
        "targets",
        "print",
        "--family",
        "metashape12",
        "--ids",
        "1-60",
        "--dot-radius-mm",
        "4",
        "--page",
        "A4",
        "-o",
        s,
    ];
    let out = boresight(&args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // 60 targets of 4 mm do not fit one A4 page: NAME-1.svg, NAME-2.svg.
    let p1 = dir.path().join("sheet-1.svg");
    let p2 = dir.path().join("sheet-2.svg");
    let mut ids = Vec::new();
    for p in [&p1, &p2] {
        let text = std::fs::read_to_string(p).unwrap();
        let (_, targets) = decode_svg(&text, 12);
        ids.extend(targets.iter().map(|t| {
            Family::Metashape12
                .id_of(canonical_code(t.code, 12))
                .unwrap()
        }));
    }
    assert_eq!(ids, (1..=60).collect::<Vec<_>>());
    // A second run refuses to overwrite, and names the file.
    let out = boresight(&args);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--force"));
    let mut forced = args.to_vec();
    forced.push("--force");
    assert!(boresight(&forced).status.success());
    // Ids that do not exist.
    let out = boresight(&[
        "targets",
        "print",
        "--family",
        "metashape12",
        "--ids",
        "160-170",
        "--dot-radius-mm",
        "2",
        "-o",
        s,
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no target #162"));
    assert!(!svg.exists());
    // Too large for the page.
    let out = boresight(&[
        "targets",
        "print",
        "--family",
        "metashape12",
        "--ids",
        "1",
        "--dot-radius-mm",
        "40",
        "-o",
        s,
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("larger page"));
    // PDF: one document with all pages at the paper size in points.
    let pdf = dir.path().join("sheet.pdf");
    let out = boresight(&[
        "targets",
        "print",
        "--family",
        "metashape12",
        "--ids",
        "1-60",
        "--dot-radius-mm",
        "4",
        "--polarity",
        "white-on-black",
        "-o",
        pdf.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let bytes = std::fs::read(&pdf).unwrap();
    let text = String::from_utf8_lossy(&bytes);
    assert!(text.starts_with("%PDF-"));
    assert!(text.contains("/Count 2"));
    let boxes: Vec<&str> = text
        .match_indices("/MediaBox [")
        .map(|(i, _)| &text[i..])
        .collect();
    assert_eq!(boxes.len(), 2);
    for b in boxes {
        let inner = &b["/MediaBox [".len()..b.find(']').unwrap()];
        let v: Vec<f64> = inner
            .split_whitespace()
            .map(|x| x.parse().unwrap())
            .collect();
        assert!((v[2] - 210.0 / 25.4 * 72.0).abs() < 1e-3, "{v:?}");
        assert!((v[3] - 297.0 / 25.4 * 72.0).abs() < 1e-3, "{v:?}");
    }
    // Uncoded dots fill one page by default.
    let dots = dir.path().join("dots.svg");
    let out = boresight(&[
        "targets",
        "print",
        "--family",
        "uncoded",
        "--dot-radius-mm",
        "3",
        "-o",
        dots.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (_, targets) = decode_svg(&std::fs::read_to_string(&dots).unwrap(), 12);
    assert!(targets.len() > 20 && targets.iter().all(|t| t.ring_mm.is_none()));
}

/// A filled path of a PDF page: its segments as (kind, points), kind 'm', 'l' or 'c'.
type PdfPath = Vec<(char, Vec<(f64, f64)>)>;

/// Parses the filled paths, the `cm` matrix and the shown strings of an uncompressed PDF
/// content stream as pdf-writer writes it (one operator per line).
fn parse_pdf_content(content: &str) -> (Vec<f64>, Vec<PdfPath>, Vec<String>) {
    let mut cm = Vec::new();
    let mut paths = Vec::new();
    let mut texts = Vec::new();
    let mut current: PdfPath = Vec::new();
    for line in content.lines() {
        if let Some(t) = line.strip_suffix(" Tj") {
            texts.push(t.trim_start_matches('(').trim_end_matches(')').to_string());
            continue;
        }
        let tok: Vec<&str> = line.split_whitespace().collect();
        let Some((&op, args)) = tok.split_last() else {
            continue;
        };
        let v: Vec<f64> = args.iter().filter_map(|a| a.parse().ok()).collect();
        let pts = |v: &[f64]| v.chunks(2).map(|p| (p[0], p[1])).collect::<Vec<_>>();
        match op {
            "cm" => cm = v,
            "m" if current.iter().any(|(k, _)| *k == 'm') && !current.is_empty() => {
                // A stroke-only sequence of moves and lines (marks): drop it.
                current = vec![('m', pts(&v))];
            }
            "m" => current.push(('m', pts(&v))),
            "l" => current.push(('l', pts(&v))),
            "c" => current.push(('c', pts(&v))),
            "f" if !current.is_empty() => paths.push(std::mem::take(&mut current)),
            "S" | "re" => current.clear(),
            _ => {}
        }
    }
    (cm, paths, texts)
}

#[test]
fn pdf_sheet_decodes_to_the_requested_targets() {
    let family = Family::Metashape14;
    let r = 3.0;
    let spec = SheetSpec {
        family: Some(family),
        ids: parse_id_list("1-3,300,561").unwrap(),
        dot_radius_mm: r,
        polarity: Polarity::BlackOnWhite,
        page: PageSize::A3,
        margin_mm: 10.0,
    };
    let layout = sheet::layout(&spec).unwrap();
    let pdf = sheet::render_pdf(&layout);
    let find = |from: usize, pat: &[u8]| {
        pdf[from..]
            .windows(pat.len())
            .position(|w| w == pat)
            .unwrap()
            + from
    };
    let start = find(0, b"stream\n") + "stream\n".len();
    let end = find(start, b"endstream");
    let raw =
        miniz_oxide::inflate::decompress_to_vec_zlib(pdf[start..end].trim_ascii_end()).unwrap();
    let (cm, paths, texts) = parse_pdf_content(std::str::from_utf8(&raw).unwrap());
    // One page unit = 1 mm, y down from the top of the A3 page.
    let s = 72.0 / 25.4;
    let expected_cm = [s, 0.0, 0.0, -s, 0.0, 420.0 * s];
    for (a, b) in cm.iter().zip(expected_cm) {
        assert!((a - b).abs() < 1e-4, "{cm:?}");
    }
    // Dots: closed Bézier loops; their centre is the mean of the 24 equally spaced knots.
    let bez_mid = |p0: (f64, f64), c: &[(f64, f64)]| {
        (
            (p0.0 + 3.0 * c[0].0 + 3.0 * c[1].0 + c[2].0) / 8.0,
            (p0.1 + 3.0 * c[0].1 + 3.0 * c[1].1 + c[2].1) / 8.0,
        )
    };
    let mut dots = Vec::new();
    let mut sectors = Vec::new();
    for p in &paths {
        if p.iter().any(|(k, _)| *k == 'l') {
            sectors.push(p);
        } else {
            let knots: Vec<(f64, f64)> = p.iter().map(|(_, v)| *v.last().unwrap()).collect();
            let n = (knots.len() - 1) as f64; // first knot = last knot
            let cx = knots[1..].iter().map(|q| q.0).sum::<f64>() / n;
            let cy = knots[1..].iter().map(|q| q.1).sum::<f64>() / n;
            dots.push((cx, cy));
        }
    }
    assert_eq!(dots.len(), spec.ids.len());
    let mut codes = vec![0u32; dots.len()];
    let (inner, outer) = family.ring_radii();
    for p in sectors {
        // Nearest dot.
        let start = p[0].1[0];
        let (ti, &(cx, cy)) = dots
            .iter()
            .enumerate()
            .min_by(|a, b| {
                let da = (a.1 .0 - start.0).hypot(a.1 .1 - start.1);
                let db = (b.1 .0 - start.0).hypot(b.1 .1 - start.1);
                da.total_cmp(&db)
            })
            .unwrap();
        // Every knot and every Bézier midpoint on the ring's circles (f32 precision).
        let mut prev = start;
        let mut line_end = None;
        for (k, v) in p {
            let q = *v.last().unwrap();
            let mut check = vec![q];
            if *k == 'c' {
                check.push(bez_mid(prev, v));
            }
            if *k == 'l' {
                line_end = Some(q);
            }
            for z in check {
                let d = (z.0 - cx).hypot(z.1 - cy) / r;
                assert!(
                    (d - inner).abs() < 1e-4 || (d - outer).abs() < 1e-4,
                    "{d} at {z:?}"
                );
            }
            prev = q;
        }
        let a0 = print_angle((cx, cy), start);
        let a1 = print_angle((cx, cy), line_end.unwrap());
        let span = (a1 - a0).rem_euclid(TAU);
        let step = TAU / 14.0;
        for sct in 0..14 {
            if ((f64::from(sct) + 0.5) * step - a0).rem_euclid(TAU) < span {
                codes[ti] |= 1 << sct;
            }
        }
    }
    for (i, &id) in spec.ids.iter().enumerate() {
        assert_eq!(family.code_of(id), Some(codes[i]), "target #{id}");
    }
    // Labels in order after the caption; the scale bar text last.
    let labels: Vec<String> = spec.ids.iter().map(u32::to_string).collect();
    assert_eq!(texts[1..texts.len() - 1], labels[..]);
    assert!(texts[0].contains("metashape14"));
}

#[test]
fn committed_ready_sheets_decode_as_named() {
    // Every SVG under targets/ is named FAMILY_rRmm_IDS_A4[-PAGE].svg (or uncoded_rRmm_A4.svg)
    // by targets/make_sheets.sh; decode each and check it holds what its name says.
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("targets");
    let mut by_sheet: std::collections::BTreeMap<String, Vec<u32>> = Default::default();
    let mut checked = 0;
    for dir in std::fs::read_dir(&root).unwrap() {
        let dir = dir.unwrap().path();
        if !dir.is_dir() {
            continue;
        }
        for file in std::fs::read_dir(&dir).unwrap() {
            let path = file.unwrap().path();
            if path.extension().and_then(|e| e.to_str()) != Some("svg") {
                continue;
            }
            let name = path.file_stem().unwrap().to_str().unwrap().to_string();
            let parts: Vec<&str> = name.split('_').collect();
            let family = parts[0];
            assert_eq!(dir.file_name().unwrap().to_str(), Some(family), "{name}");
            let r: f64 = parts[1]
                .strip_prefix('r')
                .and_then(|s| s.strip_suffix("mm"))
                .unwrap()
                .parse()
                .unwrap();
            let svg = std::fs::read_to_string(&path).unwrap();
            let bits = Family::from_name(family).map_or(12, |f| f.bits());
            let (doc, targets) = decode_svg(&svg, bits);
            check_page_scale(&doc, 210.0, 297.0);
            assert!(!targets.is_empty(), "{name}");
            for t in &targets {
                assert!((t.dot_radius_mm - r).abs() < 1e-9, "{name}");
            }
            if family == "uncoded" {
                assert!(targets.iter().all(|t| t.ring_mm.is_none()), "{name}");
                checked += 1;
                continue;
            }
            let f = Family::from_name(family).unwrap();
            let ids: Vec<u32> = targets
                .iter()
                .map(|t| {
                    let id = f.id_of(canonical_code(t.code, bits)).unwrap();
                    assert_eq!(t.code, f.code_of(id).unwrap());
                    assert_eq!(t.label, id.to_string(), "{name}");
                    id
                })
                .collect();
            let sheet = format!("{}_{}_{}", parts[0], parts[1], parts[2]);
            by_sheet.entry(sheet).or_default().extend(ids);
            checked += 1;
        }
    }
    assert!(checked >= 10, "only {checked} sheets found");
    for (sheet, mut ids) in by_sheet {
        ids.sort_unstable();
        let range = sheet.rsplit('_').next().unwrap();
        assert_eq!(ids, parse_id_list(range).unwrap(), "{sheet}");
    }
}

// ---------------------------------------------------------------------------------------
// Real targets: the AICON 14-bit numbering and the reading direction against another
// detector's ids on a real image (tests/data/coded_targets_real: matthiashar/marker_detection
// in.jpg, MIT; ids and centres from expected.md, read off that detector's annotated output).

/// (id, centre x, centre y, mean full ellipse axis) in px, from expected.md: the ten targets
/// that are not strongly tilted (43 and 44 are left out; this is a code check, not a detector).
const REAL_AICON14: [(u32, f64, f64, f64); 10] = [
    (1, 82.1, 82.8, 24.9),
    (106, 149.1, 53.2, 11.5),
    (107, 202.9, 52.9, 12.95),
    (3, 77.1, 155.8, 7.05),
    (24, 77.3, 189.5, 7.3),
    (91, 154.1, 216.2, 12.85),
    (49, 324.0, 68.0, 11.45),
    (50, 385.3, 68.3, 13.25),
    (70, 322.9, 193.0, 12.65),
    (71, 384.6, 193.4, 12.6),
];

#[test]
fn aicon14_ids_of_real_targets_read_counter_clockwise_with_y_up() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/coded_targets_real/in.jpg");
    let img = image::open(&path).unwrap().to_luma8();
    let (w, h) = img.dimensions();
    // Bilinear sample, OpenCV pixel convention (centre of the top-left pixel at (0, 0)).
    let at = |x: f64, y: f64| -> f64 {
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let (i, j) = (x0 as u32, y0 as u32);
        assert!(i + 1 < w && j + 1 < h);
        let p = |a: u32, b: u32| f64::from(img.get_pixel(a, b).0[0]);
        p(i, j) * (1.0 - fx) * (1.0 - fy)
            + p(i + 1, j) * fx * (1.0 - fy)
            + p(i, j + 1) * (1.0 - fx) * fy
            + p(i + 1, j + 1) * fx * fy
    };
    let f = Family::Aicon14;
    let (inner, outer) = f.ring_radii();
    let mut mirrored_differs = 0;
    for (id, cx, cy, axis) in REAL_AICON14 {
        let r = 0.5 * axis;
        let centre: f64 = (-1..=1)
            .flat_map(|dx| (-1..=1).map(move |dy| (f64::from(dx), f64::from(dy))))
            .map(|(dx, dy)| at(cx + dx, cy + dy))
            .sum::<f64>()
            / 9.0;
        // The gap between dot and ring (at 1.5 r) has the background colour.
        let gap: f64 = (0..48)
            .map(|k| {
                let a = f64::from(k) * TAU / 48.0;
                at(cx + 1.5 * r * a.cos(), cy + 1.5 * r * a.sin())
            })
            .sum::<f64>()
            / 48.0;
        let threshold = 0.5 * (centre + gap);
        let rho = 0.5 * (inner + outer) * r;
        let step = TAU / 14.0;
        // Sector means at print angle a (counter-clockwise from 3 o'clock, y UP): image point
        // (cx + ρ cos a, cy − ρ sin a). The unknown ring rotation is found as the phase that
        // gives the strongest sector contrast.
        let sectors = |phase: f64| -> Vec<f64> {
            (0..14)
                .map(|s| {
                    (0..6)
                        .map(|k| {
                            let a =
                                phase + (f64::from(s) + 0.12 + 0.76 * f64::from(k) / 5.0) * step;
                            at(cx + rho * a.cos(), cy - rho * a.sin())
                        })
                        .sum::<f64>()
                        / 6.0
                })
                .collect()
        };
        let best = (0..52)
            .map(|k| sectors(f64::from(k) * step / 52.0))
            .max_by(|a, b| {
                let score = |v: &Vec<f64>| v.iter().map(|x| (x - threshold).abs()).sum::<f64>();
                score(a).total_cmp(&score(b))
            })
            .unwrap();
        let dark_dot = centre < gap;
        let code = (0..14)
            .filter(|&s| (best[s] < threshold) == dark_dot)
            .fold(0u32, |c, s| c | 1 << s);
        assert_eq!(
            f.id_of(canonical_code(code, 14)),
            Some(id),
            "target {id}: code {code:014b}"
        );
        // Reading the same ring clockwise (y down taken as y up) gives another id.
        if f.id_of(mirror_code(code, 14)) != Some(id) {
            mirrored_differs += 1;
        }
    }
    assert_eq!(mirrored_differs, 8); // ids 1 and 49 are mirror symmetric
}

#[test]
fn decode_accepts_any_rotation_and_names_the_mirror_otherwise() {
    let f = Family::Metashape12;
    for id in 1..=f.count() {
        let c = f.code_of(id).unwrap();
        for k in 0..12 {
            let raw = ((c << k) | (c >> (12 - k))) & 0xfff;
            assert_eq!(f.decode(raw), Some(id));
        }
        let reversed = c.reverse_bits() >> 20;
        assert_eq!(f.decode(reversed), f.id_of(mirror_code(c, 12)));
    }
    assert_eq!(f.decode(0b1), None); // popcount 1
}

#[test]
fn narrow_pages_get_a_shorter_scale_bar_and_large_pages_more_targets() {
    let mut spec = SheetSpec {
        family: Some(Family::Aicon12),
        ids: vec![1, 2],
        dot_radius_mm: 2.0,
        polarity: Polarity::BlackOnWhite,
        page: PageSize::parse("80 x 120 mm").unwrap(),
        margin_mm: 5.0,
    };
    let layout = sheet::layout(&spec).unwrap();
    assert_eq!(layout.scale_bar_mm, 50.0);
    let svg = sheet::render_svg(&layout, 0);
    let doc = roxmltree::Document::parse(&svg).unwrap();
    let bar = doc
        .descendants()
        .find(|n| n.attribute("id") == Some("scale-bar-length"))
        .unwrap();
    assert_eq!(attr(bar, "width"), 50.0);
    assert!(attr(bar, "x") + 50.0 <= 80.0);
    let mut per_page = Vec::new();
    for page in ["Letter", "A4", "A3", "A2"] {
        spec.page = PageSize::parse(page).unwrap();
        spec.margin_mm = 10.0;
        let l = sheet::layout(&spec).unwrap();
        let (w, h) = spec.page.size_mm();
        let svg = sheet::render_svg(&l, 0);
        let (doc, targets) = decode_svg(&svg, 12);
        check_page_scale(&doc, w, h);
        assert_eq!(targets.len(), 2);
        per_page.push(l.grid.0 * l.grid.1);
    }
    assert!(
        per_page[1] < per_page[2] && per_page[2] < per_page[3],
        "{per_page:?}"
    );
}
