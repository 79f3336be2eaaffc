//! Checks of a read code ring against the neighbouring detections that could hide part of it
//! (issue 4: "reject (never guess) on partial occlusion").
//!
//! A print in front of a coded target (a nearer target of the cage on another plane, seen
//! overlapping) hides part of the farther ring under its white carrier. White on white no
//! edge shows: a hidden filled sector reads as a clean empty one. When the carrier hides only
//! filled sectors and the empty sectors around them, every sector of the farther ring reads
//! cleanly, with its transitions on the grid and every visible filled sector of the right
//! radial extent, and the ring reads as another code: a valid code with two sectors hidden as
//! another valid id, a misprint (a valid code with one sector added) as the valid id. The
//! reading itself cannot tell (the image of such a ring is that of the other code's print), so
//! the check uses the neighbour: the nearer print's dot is detected, and its carrier's extent
//! follows from its dot (`UNCODED_CARRIER_RADII` for a plain dot, the quiet-zone radius
//! `ro + 1` for a coded target, in its dot radii). Where that extent covers part of the ring,
//! the ring may be hidden there; an empty-looking sample of the ring there is then no
//! evidence of an empty sector. Which print is in front is not known from the image (both
//! carriers are white), so a genuine ring in front of a neighbour whose carrier extent reaches
//! over its empty sectors is rejected too: the price of never guessing.
//!
//! Pixel convention: OpenCV's (centre of the top-left pixel at (0, 0)); ellipses are the dot
//! ellipses of the detections (not eccentricity-corrected), print angles counter-clockwise.

use super::ellipse::Ellipse;
use super::image::{GrayImage, Pixel};
use super::{DetectOptions, DetectionKind, DetectionResult, Polarity};
use rayon::prelude::*;
use std::f64::consts::TAU;

/// The white surround of a plain (uncoded) dot, in its dot radii: the simulator's and
/// [`crate::targets::TargetPattern::quiet_zone_radius`]'s 3 r.
pub(super) const UNCODED_CARRIER_RADII: f64 = 3.0;

/// Angular samples per sector of the ring in the test (as the ring reading's).
const SAMPLES_PER_SECTOR: usize = 12;

/// Fractions of the ring band (from the inner to the outer circle) sampled.
const BAND_FRACTIONS: [f64; 3] = [0.25, 0.5, 0.75];

/// The fewest empty-looking ring samples under a neighbour's carrier that reject the ring
/// (a fraction of a sector's samples at one radius: fewer cannot turn a sector's vote, and a
/// sliver of overlap at the carrier's blurred rim is not counted).
const MIN_SUSPECT_SAMPLES: usize = 8;

/// A's ink (ring samples reading darker than ½) this far (px) inside a neighbour's carrier
/// extent shows that A is in front of that neighbour there (its white carrier would hide it):
/// the neighbour then hides nothing of A. Beyond blur and the ellipses' errors.
const INK_DEPTH_PX: f64 = 1.5;

/// A rejected candidate's dot is used as a neighbour only with A's polarity, a mean radius
/// within these factors of A's, and an axis ratio (minor / major) of at least
/// `REJECTED_MIN_AXIS_RATIO` times A's: a fitted dot of the same print size seen on a plane of
/// a similar tilt, not a carrier disc fitted as a dot of the other polarity or a ring sector.
pub(super) const REJECTED_RADIUS_RANGE: (f64, f64) = (0.5, 2.5);
pub(super) const REJECTED_MIN_AXIS_RATIO: f64 = 0.6;

/// Margin (px) by which a neighbour's carrier extent is shrunk before testing a ring sample
/// (its edge is blurred over about a pixel; a sample within it is not clearly under it).
const CARRIER_EDGE_MARGIN_PX: f64 = 0.5;

/// A dot that may carry a print in front of a ring: a detection, or a rejected candidate
/// whose dot was fitted (a nearer target whose own ring or quiet zone failed a check, e.g.
/// because the farther target's carrier lies behind part of it).
#[derive(Debug, Clone, Copy)]
pub(super) struct Neighbour {
    /// The dot ellipse (px, OpenCV convention).
    pub ellipse: Ellipse,
    /// The dot's polarity, if known.
    pub polarity: Option<Polarity>,
    /// The radius (in its dot radii) of the white surround its print is assumed to have.
    pub carrier_radii: f64,
}

/// Inverse of a 2 × 2 matrix (`None` if singular).
fn inverse(m: &[[f64; 2]; 2]) -> Option<[[f64; 2]; 2]> {
    let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
    if !(det.abs() > 1e-12) {
        return None;
    }
    Some([
        [m[1][1] / det, -m[0][1] / det],
        [-m[1][0] / det, m[0][0] / det],
    ])
}

/// A neighbour's possible carrier: its dot centre (px), the inverse of its dot ellipse's
/// affine map (image offset → print units of dot radii), the carrier's radius in dot radii
/// shrunk by the edge margin, the dot's radius likewise grown, and whether its polarity
/// differs from the tested ring's.
struct Cover {
    c: (f64, f64),
    inv: [[f64; 2]; 2],
    carrier: f64,
    ink: f64,
    dot: f64,
    opposite: bool,
}

impl Cover {
    /// The point's distance from the neighbour's centre in its dot radii.
    fn rho(&self, x: f64, y: f64) -> f64 {
        let (dx, dy) = (x - self.c.0, y - self.c.1);
        let u = self.inv[0][0] * dx + self.inv[0][1] * dy;
        let v = self.inv[1][0] * dx + self.inv[1][1] * dy;
        u.hypot(v)
    }
}

/// Rejects coded targets whose code ring lies partly under the possible carrier of another
/// detection (coded or plain) or of a rejected candidate's dot (`rejected_dots`, assumed to
/// carry [`UNCODED_CARRIER_RADII`]) and looks empty there ([`RejectReason::PartialOcclusion`](super::RejectReason::PartialOcclusion)).
/// Neighbours whose centre lies within A's ring (`ro + ½` of A's dot radii) are parts of A and
/// not used.
///
/// For every coded detection A with a dot ellipse, the neighbours B whose carrier extent
/// (B's dot ellipse scaled by `ro + 1` for a coded B, by [`UNCODED_CARRIER_RADII`] for a plain
/// one, less [`CARRIER_EDGE_MARGIN_PX`]) can reach A's ring: A's ring is sampled at
/// `bits · 12` print angles on three circles of its band (A's dot ellipse scaled), and a sample
/// under B's carrier counts as suspect when it reads like A's background (normalised by A's
/// dot and gap levels, above ½), or lies on B's dot, or when B's polarity is A's opposite
/// (its carrier then looks like A's ink). [`MIN_SUSPECT_SAMPLES`] or more reject A, unless
/// A's ink shows [`INK_DEPTH_PX`] or more inside B's extent (A is then in front of B).
/// Rejected candidates count only as plausible dots ([`REJECTED_RADIUS_RANGE`],
/// [`REJECTED_MIN_AXIS_RATIO`], A's polarity). Run on
/// the merged detections before plain dots are dropped (so that plain neighbours count); only
/// coded detections are tested. Detections without an ellipse are neither tested nor used.
pub(super) fn reject_rings_under_neighbour_carriers<P: Pixel>(
    img: &GrayImage<P>,
    res: DetectionResult,
    rejected_dots: &[Neighbour],
    options: &DetectOptions,
) -> DetectionResult {
    let Some(cb) = &options.codebook else {
        return res;
    };
    let (ri, ro) = cb.ring_radii();
    let bits = cb.bits() as usize;
    let m = bits * SAMPLES_PER_SECTOR;
    let dets = &res.targets;
    // Each coded detection is tested on its own (in parallel).
    let hit: Vec<bool> = dets
        .par_iter()
        .enumerate()
        .map(|(i, a)| {
            if a.kind != DetectionKind::Coded {
                return false;
            }
            let Some(ea) = a.ellipse else {
                return false;
            };
            let reach_a = ro * ea.semi_major_px;
            let Some(inv_a) = inverse(&ea.affine()) else {
                return false;
            };
            let own = Cover {
                c: (ea.cx, ea.cy),
                inv: inv_a,
                carrier: 0.0,
                ink: 0.0,
                dot: 0.0,
                opposite: false,
            };
            let detected = dets
                .iter()
                .enumerate()
                .filter(|&(j, _)| j != i)
                .filter_map(|(_, b)| {
                    Some(Neighbour {
                        ellipse: b.ellipse?,
                        polarity: b.polarity,
                        carrier_radii: match b.kind {
                            DetectionKind::Coded => ro + 1.0,
                            _ => UNCODED_CARRIER_RADII,
                        },
                    })
                });
            let ratio = |e: &Ellipse| e.semi_minor_px / e.semi_major_px.max(1e-9);
            let radius = |e: &Ellipse| (e.semi_minor_px * e.semi_major_px).sqrt();
            let plausible = |b: &&Neighbour| {
                let q = radius(&b.ellipse) / radius(&ea);
                b.polarity == a.polarity
                    && (REJECTED_RADIUS_RANGE.0..=REJECTED_RADIUS_RANGE.1).contains(&q)
                    && ratio(&b.ellipse) >= REJECTED_MIN_AXIS_RATIO * ratio(&ea)
            };
            let covers: Vec<Cover> = detected
                .chain(rejected_dots.iter().filter(plausible).copied())
                .filter_map(|b| {
                    let eb = b.ellipse;
                    let k = b.carrier_radii;
                    let reach = reach_a + k * eb.semi_major_px;
                    if (eb.cx - ea.cx).abs() > reach || (eb.cy - ea.cy).abs() > reach {
                        return None;
                    }
                    if own.rho(eb.cx, eb.cy) < ro + 0.5 {
                        return None;
                    }
                    let margin = CARRIER_EDGE_MARGIN_PX / eb.semi_minor_px.max(1e-9);
                    Some(Cover {
                        c: (eb.cx, eb.cy),
                        inv: inverse(&eb.affine())?,
                        carrier: k - margin,
                        ink: k - INK_DEPTH_PX / eb.semi_minor_px.max(1e-9),
                        dot: 1.0 + margin,
                        opposite: b.polarity.is_some() && b.polarity != a.polarity,
                    })
                })
                .collect();
            if covers.is_empty() {
                return false;
            }
            ring_under_covers(img, &ea, ri, ro, m, &covers)
        })
        .collect();
    super::coded::reject_as_occluded(res, &hit)
}

/// Whether A's ring (dot ellipse `e`, ring radii `ri`, `ro` in dot radii, `m` angles per
/// circle) has [`MIN_SUSPECT_SAMPLES`] suspect samples under one of `covers`.
fn ring_under_covers<P: Pixel>(
    img: &GrayImage<P>,
    e: &super::ellipse::Ellipse,
    ri: f64,
    ro: f64,
    m: usize,
    covers: &[Cover],
) -> bool {
    let a = e.affine();
    let at = |rho: f64, phi: f64| -> (f64, f64) {
        // Print (cos φ, sin φ) with y up → image y down.
        let (s, c) = phi.sin_cos();
        (
            e.cx + rho * (a[0][0] * c - a[0][1] * s),
            e.cy + rho * (a[1][0] * c - a[1][1] * s),
        )
    };
    // A's levels: the dot's centre and the gap circle (medians), as the reading's.
    let mut fg: Vec<f64> = Vec::with_capacity(33);
    for (rho, n) in [(0.0, 1), (0.25, 16), (0.5, 16)] {
        for k in 0..n {
            let (x, y) = at(rho, TAU * k as f64 / n as f64);
            if let Some(v) = img.sample(x, y) {
                fg.push(f64::from(v));
            }
        }
    }
    let gap_rho = 0.5 * (1.0 + ri);
    let mut bg: Vec<f64> = (0..64)
        .filter_map(|k| {
            let (x, y) = at(gap_rho, TAU * (k as f64 + 0.5) / 64.0);
            img.sample(x, y).map(f64::from)
        })
        .collect();
    if fg.is_empty() || bg.is_empty() {
        return false;
    }
    let (fg, bg) = (super::coded::median(&mut fg), super::coded::median(&mut bg));
    if !((bg - fg).abs() > 0.0) {
        return false;
    }
    let norm = |v: f64| (v - fg) / (bg - fg);
    for cover in covers {
        let mut suspect = 0usize;
        let mut ink = 0usize;
        for f in BAND_FRACTIONS {
            let rho = ri + (ro - ri) * f;
            for k in 0..m {
                let (x, y) = at(rho, TAU * (k as f64 + 0.5) / m as f64);
                let r = cover.rho(x, y);
                if r >= cover.carrier {
                    continue;
                }
                let under_dot = r < cover.dot;
                let Some(v) = img.sample(x, y).map(|v| norm(f64::from(v))) else {
                    continue;
                };
                if cover.opposite || under_dot || v > 0.5 {
                    suspect += 1;
                } else if r < cover.ink {
                    ink += 1;
                }
            }
        }
        // A's ink deep under the neighbour's extent: A is the nearer print there.
        let in_front = !cover.opposite && ink >= 2;
        if !in_front && suspect >= MIN_SUSPECT_SAMPLES {
            return true;
        }
    }
    false
}

/// Band fractions (inner → outer) of the circles on which every code transition of a read
/// ring is located by [`transition_skew_px`]: the reading's inner, middle and outer circles.
const SKEW_BAND_FRACTIONS: [f64; 3] = [0.25, 0.5, 0.75];

/// Sample step (px of arc) along each circle around a transition.
const SKEW_STEP_PX: f64 = 0.25;

/// Least contrast (normalised: 0 dot colour, 1 background) between the two sides of a code
/// transition on one circle for its crossing to count as seen there.
const SKEW_MIN_CONTRAST: f64 = 0.35;

/// The fixed part (px) of [`skew_tolerance_px`] ...
const SKEW_TOL_PX: f64 = 1.0;
/// ... and its part per unit of (axis ratio − 1), px.
const SKEW_TOL_TILT_PX: f64 = 0.3;

/// The largest [`transition_skew_px`] of a genuine ring whose dot ellipse has this axis ratio
/// (major / minor), px: 1 px plus 0.3 px per unit of (ratio − 1). Measured on every coded
/// reading of the tuning seeds 1–7 and 11 (BENCHMARKS.md, "Occluders that are not dots
/// (wrongid7)"): below 1 px for almost all readings up to a ratio of 2 (60°), up to 1.5 px at
/// ratios 2.5–3.8 (66–75°, where the band is 2–3 px across along the minor axis and the blur
/// spans it); the seed-85 reading of a plain print's dot on the ring as a sector 2.7 px at
/// ratio 1.7, straight edges across a filled sector of the rendered tests (`wrongid7`) 1.5 px
/// and more.
pub(super) fn skew_tolerance_px(axis_ratio: f64) -> f64 {
    SKEW_TOL_PX + SKEW_TOL_TILT_PX * (axis_ratio - 1.0).max(0.0)
}

/// How far (px along the ring's middle circle) a read ring's code transitions lie off the
/// radial lines of the print, the largest over its transitions; [`f64::INFINITY`] when a
/// transition is seen on one of the circles and not on another; `None` when a sample falls
/// outside the image.
///
/// A printed sector boundary is radial: on every circle of the band its dark/light crossing
/// lies at the same print angle (blur and the ellipse's errors move it by the same angle on
/// every circle, to first order). An edge that is not the print's (a nearer object's outline
/// across the ring: a white carrier that hides part of a filled sector, a dark plate over part
/// of an empty one) is straight on the print plane or nearly so, and a straight line crosses
/// the circles of the band at different angles unless it runs through the ring's centre
/// (which would hide the dot): a line at distance t (dot radii) from the centre crosses the
/// circle of radius ρ at angle acos(t/ρ) from its normal. So when such an edge stands in for a
/// code transition (the ring then reads as another code with every sector clean), the
/// crossing moves with the circle's radius.
///
/// For each transition of `code` (`nbits` sectors, sector s starting at sample position
/// `phase + s·m/nbits` of `m` samples per turn, sample i at print angle 2π(i + ½)/m, print
/// angles counter-clockwise), on each of the [`SKEW_BAND_FRACTIONS`] circles of the band
/// (`ri`..`ro` dot radii; image point `c + ρ·a·(cos φ, −sin φ)`): samples every
/// [`SKEW_STEP_PX`] over ±½ sector around the grid angle, the crossing of the level halfway
/// between the filled side's darkest and the empty side's brightest sample (so that the blur's
/// erosion of a narrow run does not move it) nearest the grid angle, linearly interpolated.
/// The spread of a transition's crossings over the circles, in px along the middle circle at
/// its angle, is its skew. `norm` maps an image value to 0 = dot colour, 1 = background.
#[allow(clippy::too_many_arguments)]
pub(super) fn transition_skew_px<P: Pixel>(
    img: &GrayImage<P>,
    c: (f64, f64),
    a: &[[f64; 2]; 2],
    code: u32,
    nbits: usize,
    m: usize,
    phase: f64,
    ri: f64,
    ro: f64,
    norm: &dyn Fn(f64) -> f64,
) -> Option<f64> {
    let sector = TAU / nbits as f64;
    let half = 0.5 * sector;
    let filled = |s: usize| code & (1 << (s % nbits)) != 0;
    let mut worst = 0.0f64;
    let mut vals: Vec<f64> = Vec::with_capacity(128);
    for s in 0..nbits {
        let before = filled(s + nbits - 1);
        let after = filled(s);
        if before == after {
            continue;
        }
        let phi0 = TAU * (phase + s as f64 * m as f64 / nbits as f64) / m as f64;
        // Tangent of the print circle at phi0 in the image, px per dot radius per radian.
        let (sn, cs) = phi0.sin_cos();
        let tx = -a[0][0] * sn - a[0][1] * cs;
        let ty = -a[1][0] * sn - a[1][1] * cs;
        let tangent = tx.hypot(ty);
        let mut lo_angle = f64::INFINITY;
        let mut hi_angle = f64::NEG_INFINITY;
        let mut seen = 0usize;
        for f in SKEW_BAND_FRACTIONS {
            let rho = ri + (ro - ri) * f;
            let n = ((2.0 * half * rho * tangent / SKEW_STEP_PX).ceil() as usize).max(8) + 1;
            let dphi = 2.0 * half / (n - 1) as f64;
            vals.clear();
            for k in 0..n {
                let phi = phi0 - half + k as f64 * dphi;
                let (s, co) = phi.sin_cos();
                let x = c.0 + rho * (a[0][0] * co - a[0][1] * s);
                let y = c.1 + rho * (a[1][0] * co - a[1][1] * s);
                vals.push(norm(f64::from(img.sample(x, y)?)));
            }
            let mid = n / 2;
            let (first, second) = vals.split_at(mid);
            let side_min = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min);
            let side_max = |v: &[f64]| v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            // `after` filled: light before the boundary, dark after it.
            let (dark, light) = if after {
                (side_min(second), side_max(first))
            } else {
                (side_min(first), side_max(second))
            };
            if !(light - dark >= SKEW_MIN_CONTRAST) {
                continue;
            }
            let level = 0.5 * (dark + light);
            // The crossing of `level` in the expected direction nearest the grid angle.
            let mut best: Option<f64> = None;
            for k in 0..n - 1 {
                let (v0, v1) = (vals[k], vals[k + 1]);
                let crosses = if after {
                    v0 > level && v1 <= level
                } else {
                    v0 <= level && v1 > level
                };
                if !crosses {
                    continue;
                }
                let t = if v1 == v0 {
                    0.5
                } else {
                    (level - v0) / (v1 - v0)
                };
                let pos = (k as f64 + t) * dphi - half;
                if best.is_none_or(|b| pos.abs() < b.abs()) {
                    best = Some(pos);
                }
            }
            let Some(pos) = best else {
                continue;
            };
            seen += 1;
            lo_angle = lo_angle.min(pos);
            hi_angle = hi_angle.max(pos);
        }
        if seen == 0 {
            continue;
        }
        if seen < SKEW_BAND_FRACTIONS.len() {
            return Some(f64::INFINITY);
        }
        let rho_mid = 0.5 * (ri + ro);
        worst = worst.max((hi_angle - lo_angle) * rho_mid * tangent);
    }
    Some(worst)
}
