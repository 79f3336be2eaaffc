//! Other-family rings on dots of every size (issue 4, "zero wrong ids"; wrongid8).
//!
//! A ring of another family with the same ring radii (Metashape 12/14/16/20 among themselves,
//! AICON 12/14: 14 ordered pairs) printed in the scene must never be read as an id by a
//! family's code book, at any dot size the detector reads; and the same renders read with
//! their own family's code book are the recall guard of the checks that reject them.
//!
//! Each print is rendered analytically ([`TargetPattern::is_dark_at`], 4 × 4 subsamples per
//! pixel, Gaussian PSF, ±2 DN noise; `patch_render`) on its white carrier (4.5 dot radii)
//! over grey, in a window just large enough for the carrier and the blur, placed in a
//! 1200 × 136 image (as wide as `wrongid`'s 1200 × 800: the detector's focal-length prior
//! scales with the larger side). Grid: 3 ids per family (the first, a middle one and the last: the last ones are the
//! nearly all-filled rings with one or two narrow gaps), both polarities, dot radius 4, 5, 8,
//! 12 px, tilt 0°, 45°, 60°, blur σ 0.5, 1.0, 1.5 px. Each render is read with its own and with
//! every other same-ring family's code book (a print that is exactly a ring of the other
//! family, [`is_a_ring_of`], is skipped for that family). The cases run in parallel (rayon),
//! so that the 5000 detections stay within seconds in the test profile.
//!
//! Pixel convention: OpenCV's (centre of the top-left pixel at (0, 0)).

use super::patch_render;
use super::patch_render::strip::{OX, OY};
use super::patch_render::View;
use super::patch_render::{same_ring_families, spread_ids};
use boresight::detect::{
    detect_coded_targets, CodeBook, DetectOptions, GrayImageF32, Polarity, RejectReason,
};
use boresight::targets::{Family, TargetPattern};
use rayon::prelude::*;
use std::collections::BTreeMap;

/// Dot radii (px), tilts (deg) and blurs (σ, px) of the grid.
const RADII_PX: [f64; 4] = [4.0, 5.0, 8.0, 12.0];
const TILTS_DEG: [f64; 3] = [0.0, 45.0, 60.0];
const BLURS_PX: [f64; 3] = [0.5, 1.0, 1.5];
/// The asserted part of the grid: mean dot radius (px, √(a·b) of the image ellipse) at least
/// this (issue 4's recall population starts at r 4 px; the detector's small-dot profile model
/// works below 3.75 px with its own, stricter rule) ...
const ASSERT_MEAN_RADIUS_PX: f64 = 3.75;
/// ... and blur σ at most this (px; issue 4's goals are for blur ≤ 1 px).
const ASSERT_BLUR_PX: f64 = 1.0;

/// One cell of the grid.
type Setup = patch_render::StripCase;

fn setups() -> Vec<Setup> {
    let mut out = Vec::new();
    for &r in &RADII_PX {
        for &tilt in &TILTS_DEG {
            for &blur in &BLURS_PX {
                // An off-centre (sub-pixel) centre.
                let (half, size) = patch_render::strip_window(r, blur);
                out.push(Setup {
                    view: View {
                        cx: half as f64 + 0.3,
                        cy: half as f64 - 0.4,
                        r_px: r,
                        tilt_rad: tilt.to_radians(),
                        turn_rad: if tilt > 0.0 { 0.4 } else { 0.0 },
                    },
                    blur_px: blur,
                    size,
                });
            }
        }
    }
    out
}

/// Whether the ring of `pattern` is, at some rotation, a ring of whole sectors of `family`
/// (then no profile can tell them apart: not a case).
pub(super) fn is_a_ring_of(pattern: &TargetPattern, family: Family) -> bool {
    let (ri, ro) = family.ring_radii();
    let rho = 0.5 * (ri + ro);
    let n = f64::from(family.bits());
    let dark = |a: f64| pattern.is_dark_at(rho * a.cos(), rho * a.sin());
    (0..720).any(|k| {
        let phase = std::f64::consts::TAU * f64::from(k) / 720.0;
        (0..family.bits()).all(|s| {
            let at = |f: f64| phase + std::f64::consts::TAU * (f64::from(s) + f) / n;
            let first = dark(at(0.05));
            (1..20).all(|j| dark(at(0.05 + 0.9 * f64::from(j) / 19.0)) == first)
        })
    })
}

fn render(pattern: &TargetPattern, seed: u64, s: Setup) -> GrayImageF32 {
    patch_render::render_print(
        pattern,
        s.view,
        s.size,
        s.blur_px,
        0x5851_F42D_4C95_7F2Du64 ^ seed,
    )
}

/// One reading: the print, the code book's family, the cell, and what was found at the
/// target (coded ids, rejection reasons).
#[derive(Debug, Clone)]
struct Reading {
    print: Family,
    id: u32,
    polarity: Polarity,
    read: Family,
    setup: Setup,
    ids: Vec<u32>,
    reasons: Vec<RejectReason>,
}

impl Reading {
    fn asserted(&self) -> bool {
        self.setup.view.mean_radius_px() >= ASSERT_MEAN_RADIUS_PX
            && self.setup.blur_px <= ASSERT_BLUR_PX
    }

    fn cell(&self) -> String {
        format!(
            "r {} px, {:.0}°, blur {}",
            self.setup.view.r_px,
            self.setup.view.tilt_rad.to_degrees(),
            self.setup.blur_px
        )
    }
}

/// Every print of the grid read with its own and the other same-ring families' code books.
fn read_grid() -> Vec<Reading> {
    let mut jobs = Vec::new();
    for print in Family::ALL {
        for id in spread_ids(print, 3) {
            for polarity in [Polarity::BlackOnWhite, Polarity::WhiteOnBlack] {
                for setup in setups() {
                    jobs.push((print, id, polarity, setup));
                }
            }
        }
    }
    jobs.par_iter()
        .flat_map_iter(|&(print, id, polarity, setup)| {
            let pattern = TargetPattern::coded(print, id, polarity, 1.0).expect("pattern");
            let img = render(&pattern, u64::from(id), setup);
            let centre = (setup.view.cx + OX as f64, setup.view.cy + OY as f64);
            let mut out = Vec::new();
            let mut readers = vec![print];
            readers.extend(
                same_ring_families(print)
                    .into_iter()
                    .filter(|&f| !is_a_ring_of(&pattern, f)),
            );
            for read in readers {
                let opts = DetectOptions {
                    codebook: Some(CodeBook::from_family(read)),
                    min_dot_radius_px: 2.5,
                    ..DetectOptions::default()
                };
                let res = detect_coded_targets(&img, &opts).expect("detect");
                let (ids, reasons) = patch_render::coded_near(&res, centre);
                out.push(Reading {
                    print,
                    id,
                    polarity,
                    read,
                    setup,
                    ids,
                    reasons,
                });
            }
            out
        })
        .collect()
}

/// Counts by rejection reason (a reading without an id and without a reason: "none").
fn reasons_of<'a>(rs: impl Iterator<Item = &'a Reading>) -> BTreeMap<String, usize> {
    let mut m = BTreeMap::new();
    for r in rs {
        let key = r
            .reasons
            .first()
            .map_or_else(|| "none".to_string(), |x| format!("{x:?}"));
        *m.entry(key).or_insert(0) += 1;
    }
    m
}

/// Other-family rings on dots of radius 4–12 px, frontal to 60°, blur σ 0.5–1.5 px: never an
/// id where the mean dot radius is ≥ 3.75 px and the blur ≤ 1 px (every reading outside that
/// is printed); own-family rings of the same grid: none rejected by the sector-count checks
/// (`AmbiguousSectorCount`, `SectorCountMismatch`, `OffGridTransition`) in the asserted set,
/// and every frontal or 45° one of the asserted set read (the 60°, heavy-blur and smaller
/// losses are printed by cell with their reasons: mostly the vote's own limits).
#[test]
fn other_family_rings_on_dots_of_every_size_are_never_read() {
    let all = read_grid();
    let (own, other): (Vec<&Reading>, Vec<&Reading>) = all.iter().partition(|r| r.read == r.print);
    assert!(
        other.len() >= 2500,
        "only {} other-family cases",
        other.len()
    );
    assert!(own.len() >= 1200, "only {} own-family cases", own.len());
    let wrong: Vec<&&Reading> = other.iter().filter(|r| !r.ids.is_empty()).collect();
    let wrong_asserted: Vec<_> = wrong.iter().filter(|r| r.asserted()).collect();
    for r in &wrong {
        eprintln!(
            "read: {:?} {} {:?} as {:?} {:?} at {}{}",
            r.print,
            r.id,
            r.polarity,
            r.read,
            r.ids,
            r.cell(),
            if r.asserted() { " (asserted)" } else { "" }
        );
    }
    eprintln!(
        "other family: {} cases, {} read ({} in the asserted set); rejections {:?}",
        other.len(),
        wrong.len(),
        wrong_asserted.len(),
        reasons_of(other.iter().copied())
    );
    let by_checks = |r: &Reading| {
        r.reasons.iter().any(|x| {
            matches!(
                x,
                RejectReason::AmbiguousSectorCount
                    | RejectReason::SectorCountMismatch
                    | RejectReason::OffGridTransition
            )
        })
    };
    let mut own_lost = BTreeMap::new();
    let mut checks_asserted = Vec::new();
    let mut not_read = Vec::new();
    for r in &own {
        if r.ids == vec![r.id] {
            continue;
        }
        *own_lost
            .entry(r.cell())
            .or_insert_with(BTreeMap::new)
            .entry(
                r.reasons
                    .first()
                    .map_or_else(|| "none".to_string(), |x| format!("{x:?}")),
            )
            .or_insert(0usize) += 1;
        if r.asserted() && by_checks(r) {
            checks_asserted.push(format!(
                "{:?} {} {:?} at {}",
                r.print,
                r.id,
                r.polarity,
                r.cell()
            ));
        }
        if r.asserted() && r.setup.view.tilt_rad < 50f64.to_radians() {
            not_read.push(format!(
                "{:?} {} {:?} at {}: {:?} {:?}",
                r.print,
                r.id,
                r.polarity,
                r.cell(),
                r.ids,
                r.reasons
            ));
        }
    }
    let read = own.iter().filter(|r| r.ids == vec![r.id]).count();
    eprintln!(
        "own family: {} cases, {} read; not read by cell: {own_lost:?}",
        own.len(),
        read
    );
    assert!(
        wrong_asserted.is_empty(),
        "other-family rings read as ids in the asserted set: {wrong_asserted:?}"
    );
    assert!(
        checks_asserted.is_empty(),
        "own-family rings rejected by the sector-count checks: {checks_asserted:?}"
    );
    assert!(
        not_read.is_empty(),
        "own-family rings not read: {not_read:?}"
    );
}
