//! Small coded targets seen at 64°–70° (issue 4, recall at 60–70°; recall8).
//!
//! On a dot of radius 4–5.5 px at 64–70° the image ellipse's semi-minor axis is 1.4–2.4 px,
//! and under a blur σ of 0.8–1 px the dot's gradient fit widens it by a few tenths of a px.
//! The ring radii multiply that, so the read's outer sampling circle can fall on the band's
//! outer edge along the minor axis and a filled sector reads half empty there
//! (`AmbiguousSector`: 12 of the 18 misses at 60–70° of the accuracy benchmark's tuning
//! seeds; BENCHMARKS "Recall at 60–70° (recall8)"). The detector reads such a ring again on
//! the dot's blur-aware intensity fit. This test renders every family's rings (3 ids each,
//! black on white) at those sizes and tilts and asserts that most are read, every read
//! with its own id, and that no other family's code book reads them (wrongid9: the
//! blurred-profile model's paper-level and first-read cross-checks).
//!
//! Renders: [`TargetPattern::is_dark_at`], 4 × 4 subsamples per pixel, Gaussian PSF, ±2 DN
//! noise (`patch_render`), white carrier of 4.5 dot radii over grey, in a 1200 × 136 image
//! (as `wrongid8`: the detector's focal-length prior scales with the larger side).
//! Pixel convention: OpenCV's (centre of the top-left pixel at (0, 0)).

use super::patch_render;
use super::patch_render::spread_ids;
use super::patch_render::strip::{OX, OY};
use super::patch_render::View;
use boresight::detect::{detect_coded_targets, CodeBook, DetectOptions, Polarity};
use boresight::targets::{Family, TargetPattern};
use rayon::prelude::*;

/// Dot radii (px, the print's, i.e. the image ellipse's semi-major axis), tilts (deg),
/// blurs (σ, px) and in-image turns (rad) of the grid.
const RADII_PX: [f64; 3] = [4.5, 5.0, 5.5];
const TILTS_DEG: [f64; 3] = [64.0, 67.0, 70.0];
const BLURS_PX: [f64; 2] = [0.8, 1.0];
const TURNS_RAD: [f64; 3] = [0.2, 1.0, 2.3];

/// One cell of the grid.
type Setup = patch_render::StripCase;

fn setups() -> Vec<Setup> {
    let mut out = Vec::new();
    for &r in &RADII_PX {
        for &tilt in &TILTS_DEG {
            for &blur in &BLURS_PX {
                for (k, &turn) in TURNS_RAD.iter().enumerate() {
                    // An off-centre (sub-pixel) centre.
                    let (half, size) = patch_render::strip_window(r, blur);
                    out.push(Setup {
                        view: View {
                            cx: half as f64 + 0.3 - 0.2 * k as f64,
                            cy: half as f64 - 0.4 + 0.15 * k as f64,
                            r_px: r,
                            tilt_rad: f64::to_radians(tilt),
                            turn_rad: turn,
                        },
                        blur_px: blur,
                        size,
                    });
                }
            }
        }
    }
    out
}

fn render(pattern: &TargetPattern, seed: u64, s: Setup) -> boresight::detect::GrayImageF32 {
    patch_render::render_print(
        pattern,
        s.view,
        s.size,
        s.blur_px,
        0x2545_F491_4F6C_DD1Du64 ^ seed,
    )
}

/// Each print read with its own code book and with every other family's of the same ring
/// radii: (print family, id, reader family, ids found at the centre).
fn readings() -> Vec<(Family, u32, Family, Vec<u32>)> {
    let mut jobs = Vec::new();
    for print in Family::ALL {
        for id in spread_ids(print, 3) {
            for (k, setup) in setups().into_iter().enumerate() {
                jobs.push((print, id, k as u64, setup));
            }
        }
    }
    jobs.par_iter()
        .flat_map_iter(|&(print, id, k, setup)| {
            let pattern =
                TargetPattern::coded(print, id, Polarity::BlackOnWhite, 1.0).expect("pattern");
            let img = render(&pattern, u64::from(id) * 1000 + k, setup);
            let centre = (setup.view.cx + OX as f64, setup.view.cy + OY as f64);
            Family::ALL
                .into_iter()
                .filter(|&f| {
                    f == print
                        || (f.ring_radii() == print.ring_radii()
                            && !super::wrongid8::is_a_ring_of(&pattern, f))
                })
                .map(|read| {
                    let opts = DetectOptions {
                        codebook: Some(CodeBook::from_family(read)),
                        min_dot_radius_px: 2.5,
                        ..DetectOptions::default()
                    };
                    let res = detect_coded_targets(&img, &opts).expect("detect");
                    let (ids, _) = patch_render::coded_near(&res, centre);
                    (print, id, read, ids)
                })
                .collect::<Vec<_>>()
        })
        .collect()
}

/// Own-family rings at 64–70°, r 4.5–5.5 px, blur 0.8–1 px, 6 families × 3 ids × 54 views:
/// never read with another id, and at least 450 of the 972 read (main before recall8: 406,
/// recall8: 482, wrongid9: 478; the rest mostly AICON rings and r 4.5 px at 70°, mean radius
/// 2.6 px, where the vote and the small-dot profile model reject them).
#[test]
fn small_rings_at_64_to_70_deg_are_read_with_their_ids() {
    let all = readings();
    let own: Vec<_> = all.iter().filter(|r| r.0 == r.2).collect();
    assert_eq!(own.len(), Family::ALL.len() * 3 * setups().len());
    let read = own.iter().filter(|r| r.3 == vec![r.1]).count();
    let wrong: Vec<_> = own
        .iter()
        .filter(|r| r.3.iter().any(|&i| i != r.1))
        .collect();
    for f in Family::ALL {
        let n = own.iter().filter(|r| r.0 == f).count();
        let k = own.iter().filter(|r| r.0 == f && r.3 == vec![r.1]).count();
        eprintln!("{f:?}: {k}/{n} read");
    }
    eprintln!(
        "own family {read}/{} read, {} wrong",
        own.len(),
        wrong.len()
    );
    assert!(wrong.is_empty(), "wrong ids: {wrong:?}");
    assert!(read >= 450, "only {read}/{} read", own.len());
}

/// The same renders read with every other family's code book of the same ring radii (a print
/// that is exactly a ring of the other family skipped, `wrongid8::is_a_ring_of`): never an
/// id. These dots (mean radius 2.6–3.4 px) are below `wrongid8`'s asserted set; recall8 read
/// 4 of the 2,160 readings (main before it: 1), all rings of two opposite one-sector gaps
/// whose gap width the profile model fitted with a wrong paper level or on one of the two
/// ellipses only (BENCHMARKS "Other-family rings on small oblique dots (wrongid9)").
#[test]
fn small_rings_at_64_to_70_deg_are_not_read_by_other_families() {
    let all = readings();
    let foreign: Vec<_> = all
        .iter()
        .filter(|r| r.0 != r.2 && !r.3.is_empty())
        .collect();
    eprintln!(
        "other families: {} of {} read as ids",
        foreign.len(),
        all.iter().filter(|r| r.0 != r.2).count()
    );
    assert!(foreign.is_empty(), "other-family ids: {foreign:?}");
}
