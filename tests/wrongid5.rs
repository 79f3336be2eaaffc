//! Rings partly hidden under a nearer print's white carrier (issue 4, deliverable 6: "zero wrong
//! ids and zero ids on distractors"; deliverable 2: "reject partial occlusion, never guess").
//!
//! The class, from the simulator benchmark (seed 71 target 56 read as 46; seeds 73 and 75
//! `misprinted_sector` prints read as valid ids): a nearer target of the cage, seen
//! overlapping, hides whole filled sectors of a farther ring under its white carrier, and the
//! carrier's edge runs only through empty sectors, the gap and the quiet zone, white on white:
//! the farther ring reads cleanly as another code. A valid code with a hidden pair of filled
//! sectors reads as another valid id; a misprint (a valid code with one extra filled sector,
//! odd parity) with that sector hidden reads as the valid code. The white-plate test of
//! `tests/wrongid.rs` does not cover this: its plates' edges cross filled sectors or the quiet
//! zone's circle, which the sector and quiet-zone checks see; here nothing of the ring shows
//! the cover, only the nearer print's dot beside it does.
//!
//! Each case is rendered analytically (4 × 4 subsamples per pixel, Gaussian PSF, ±2 DN noise):
//! target A (dot radius `r` px, its carrier 4.5 or 4 dot radii) and in front of it a plain
//! dot B (radius 1.3 or 1.6 r) on its white carrier of 3 of its radii, placed along the hidden
//! sectors' middle so that its carrier covers them and their empty neighbours and its dot
//! stays outside A's carrier; both on one plane, tilted and turned, over a grey background.
//! The control renders B's carrier without B's dot (a white occluder with no dot): the ring
//! then reads as the other code, which is what the detector without the neighbour check
//! reported, so the case is one where an id would be read. The truth is the construction.
//!
//! Pixel convention: OpenCV's (centre of the top-left pixel at (0, 0)).

use super::patch_render;
use super::patch_render::window::{at_target, options_for};
use super::patch_render::window::{IMAGE_H, IMAGE_W, OX, OY, PLAIN_CARRIER, W};
use super::patch_render::View;
use super::patch_render::{DARK, GREY, WHITE};
use boresight::detect::{detect_coded_targets, CodeBook, GrayImageF32, Polarity, RejectReason};
use boresight::targets::{Family, TargetPattern};

/// The nearer plain print B: centre (A's dot radii, print frame), dot radius (A's dot radii),
/// and whether its dot is drawn (the control draws only its carrier).
#[derive(Debug, Clone, Copy)]
struct Nearer {
    u: f64,
    v: f64,
    r: f64,
    dot: bool,
}

/// Reflectance at print point (u, v): B over A over the grey background.
fn scene_value(a: &TargetPattern, b: Option<Nearer>, u: f64, v: f64) -> f64 {
    let tone = |dark: bool| if dark { DARK } else { WHITE };
    if let Some(b) = b {
        let rho = (u - b.u).hypot(v - b.v);
        if rho <= PLAIN_CARRIER * b.r {
            let mark = b.dot && rho <= b.r;
            return tone(match a.polarity {
                Polarity::BlackOnWhite => mark,
                Polarity::WhiteOnBlack => !mark,
            });
        }
    }
    if u.hypot(v) <= a.quiet_zone_radius() {
        tone(a.is_dark_at(u, v))
    } else {
        GREY
    }
}

fn render(
    a: &TargetPattern,
    b: Option<Nearer>,
    view: View,
    blur_px: f64,
    seed: u64,
) -> GrayImageF32 {
    let layout = patch_render::Layout {
        size: (W, W),
        image: (IMAGE_W, IMAGE_H),
        origin: (OX, OY),
        grey: GREY,
    };
    patch_render::render(layout, blur_px, 0x9E37_79B9_7F4A_7C15u64 ^ seed, |x, y| {
        let (u, v) = view.to_print(x, y);
        scene_value(a, b, u, v)
    })
}

/// One construction: the code printed on A, the run of sectors hidden (first, count), and the
/// valid code the ring then reads as.
#[derive(Debug, Clone, Copy)]
struct Case {
    family: Family,
    printed: u32,
    first: u32,
    count: u32,
    reads_as: u32,
}

/// The bit of sector `s` (mod `n`).
fn bit(s: i64, n: u32) -> u32 {
    1 << s.rem_euclid(i64::from(n))
}

/// Constructions of `family` (up to `max` of each kind, spread over the ids): misprints (a
/// valid code plus one filled sector whose neighbours are empty, that sector hidden) when
/// `misprint`, else valid codes with a pair of adjacent filled sectors hidden (their outer
/// neighbours empty) whose remaining sectors are another valid code.
fn cases(family: Family, misprint: bool, max: usize) -> Vec<Case> {
    let n = family.bits();
    let cb = CodeBook::from_family(family);
    let mut out = Vec::new();
    let count = family.count();
    let step = (count / 97).max(1);
    let mut id = 1;
    while id <= count && out.len() < max {
        let code = family.code_of(id).expect("code");
        for s in 0..i64::from(n) {
            let c = if misprint {
                let hidden = bit(s, n);
                let empty = |k: i64| code & bit(k, n) == 0;
                if !(empty(s) && empty(s - 1) && empty(s + 1)) {
                    continue;
                }
                Case {
                    family,
                    printed: code | hidden,
                    first: s as u32,
                    count: 1,
                    reads_as: code,
                }
            } else {
                let hidden = bit(s, n) | bit(s + 1, n);
                let filled = |k: i64| code & bit(k, n) != 0;
                let run_of_two = filled(s) && filled(s + 1) && !filled(s - 1) && !filled(s + 2);
                if !run_of_two {
                    continue;
                }
                if cb.id_of(code & !hidden).is_none() {
                    continue;
                }
                Case {
                    family,
                    printed: code,
                    first: s as u32,
                    count: 2,
                    reads_as: code & !hidden,
                }
            };
            out.push(c);
            break;
        }
        id += step;
    }
    out
}

/// The nearer plain print over the hidden run of `case`: along the run's middle angle, its
/// carrier covering the run (and its empty neighbours) from the ring's inner to its outer
/// circle, its dot just outside A's carrier.
fn nearer_over(case: &Case, dot: bool) -> Nearer {
    let n = f64::from(case.family.bits());
    let mid = std::f64::consts::TAU * (f64::from(case.first) + 0.5 * f64::from(case.count)) / n;
    let (r, d) = match (case.count, case.family.is_metashape()) {
        (1, true) => (1.3, 5.9),
        (1, false) => (1.3, 5.5),
        (_, true) => (1.6, 6.4),
        (_, false) => (1.6, 6.0),
    };
    Nearer {
        u: d * mid.cos(),
        v: d * mid.sin(),
        r,
        dot,
    }
}

/// (dot radius px, tilt °, blur σ px) of the rendered views.
const SETUPS: [(f64, f64, f64); 6] = [
    (4.0, 0.0, 0.5),
    (6.0, 30.0, 1.0),
    (7.0, 0.0, 1.5),
    (8.0, 50.0, 0.8),
    (10.0, 60.0, 1.0),
    (12.0, 20.0, 1.2),
];

/// Renders every case of `family_cases` in both polarities in every setup, with B's dot
/// (the test) and without (the control). Returns (cases, controls read as the other code,
/// failures: ids read with B's dot drawn, with the case and view).
#[allow(clippy::type_complexity)]
fn run(
    family_cases: &[Case],
) -> (
    usize,
    usize,
    Vec<(Case, Polarity, f64, f64, Vec<u32>, Vec<RejectReason>)>,
) {
    let mut total = 0;
    let mut controls = 0;
    let mut failures = Vec::new();
    for (k, case) in family_cases.iter().enumerate() {
        for polarity in [Polarity::BlackOnWhite, Polarity::WhiteOnBlack] {
            // One setup per case and polarity, cycling, so that every setup is used.
            let (r_px, tilt, blur) =
                SETUPS[(2 * k + usize::from(polarity == Polarity::WhiteOnBlack)) % SETUPS.len()];
            let view = View::new(r_px, tilt);
            let pattern = TargetPattern {
                code: case.printed,
                ..TargetPattern::coded(case.family, 1, polarity, 1.0).expect("pattern")
            };
            let opts = options_for(case.family);
            let seed = u64::from(case.printed) * 31 + k as u64;
            let img = render(&pattern, Some(nearer_over(case, false)), view, blur, seed);
            let (ids, _) = at_target(&detect_coded_targets(&img, &opts).expect("detect"), view);
            let cb = CodeBook::from_family(case.family);
            if ids == vec![cb.id_of(case.reads_as).expect("valid")] {
                controls += 1;
            }
            total += 1;
            let img = render(&pattern, Some(nearer_over(case, true)), view, blur, seed);
            let (ids, reasons) =
                at_target(&detect_coded_targets(&img, &opts).expect("detect"), view);
            if !ids.is_empty() {
                failures.push((*case, polarity, r_px, tilt, ids, reasons));
            }
        }
    }
    (total, controls, failures)
}

const FAMILIES: [Family; 3] = [Family::Metashape12, Family::Metashape14, Family::Aicon12];

/// Misprinted rings (a valid code plus one filled sector) whose extra sector lies under a
/// nearer plain print's white carrier: never read (the ring alone reads as the valid code,
/// as the controls show: at least half of them are read so, i.e. an id would be reported on
/// a misprint without the neighbour check). Dot radius 4–12 px, 0–60°, blur 0.5–1.5 px, both
/// polarities, metashape12, metashape14, aicon12.
#[test]
fn misprints_with_the_extra_sector_under_a_nearer_carrier_are_never_read() {
    let all: Vec<Case> = FAMILIES.iter().flat_map(|&f| cases(f, true, 4)).collect();
    let (total, controls, failures) = run(&all);
    eprintln!("{total} cases, {controls} controls read as the valid code; read: {failures:?}");
    assert!(total >= 20, "only {total} cases");
    assert!(
        2 * controls >= total,
        "only {controls} of {total} controls read as the valid code"
    );
    assert!(failures.is_empty(), "read: {failures:?}");
}

/// Valid codes with a pair of filled sectors under a nearer plain print's white carrier, so
/// that the rest of the ring is another valid code: never read (the controls, B's carrier
/// without its dot, read as that other code in at least half of the cases: a wrong id without
/// the neighbour check). Same setups and families as the misprints.
#[test]
fn rings_with_filled_sectors_under_a_nearer_carrier_are_never_read_as_another_id() {
    let all: Vec<Case> = FAMILIES.iter().flat_map(|&f| cases(f, false, 4)).collect();
    let (total, controls, failures) = run(&all);
    eprintln!("{total} cases, {controls} controls read as the other id; read: {failures:?}");
    assert!(total >= 16, "only {total} cases");
    assert!(
        2 * controls >= total,
        "only {controls} of {total} controls read as the other id"
    );
    assert!(failures.is_empty(), "read: {failures:?}");
}

/// Recall guard: valid targets with a plain print beside them whose carrier ends short of the
/// ring (0.7 of A's dot radii beyond its outer circle, its dot outside A's carrier) are read
/// with their ids: the neighbour check fires only where a carrier can reach the ring.
#[test]
fn targets_beside_a_plain_print_are_read() {
    let mut failures = Vec::new();
    let mut total = 0;
    for (k, family) in FAMILIES.into_iter().enumerate() {
        let (_, ro) = family.ring_radii();
        for (j, id) in [1, family.count() / 2, family.count()]
            .into_iter()
            .enumerate()
        {
            for polarity in [Polarity::BlackOnWhite, Polarity::WhiteOnBlack] {
                let (r_px, tilt, blur) = SETUPS
                    [(k + j + usize::from(polarity == Polarity::WhiteOnBlack)) % SETUPS.len()];
                if r_px < 5.0 {
                    continue;
                }
                let view = View::new(r_px, tilt);
                let pattern = TargetPattern::coded(family, id, polarity, 1.0).expect("pattern");
                let r = 1.3;
                let d = ro + 0.7 + PLAIN_CARRIER * r;
                let a = 0.7 + j as f64;
                let b = Nearer {
                    u: d * a.cos(),
                    v: d * a.sin(),
                    r,
                    dot: true,
                };
                total += 1;
                let img = render(&pattern, Some(b), view, blur, u64::from(id));
                let (ids, reasons) = at_target(
                    &detect_coded_targets(&img, &options_for(family)).expect("detect"),
                    view,
                );
                if ids != vec![id] {
                    failures.push((family, id, polarity, r_px, tilt, ids, reasons));
                }
            }
        }
    }
    assert!(total >= 12, "only {total} cases");
    assert!(failures.is_empty(), "not read: {failures:?}");
}
