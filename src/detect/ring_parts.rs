//! Which candidates are the parts of a coded target's print that need not be measured
//! (issue 4, speed): the ring sectors of a target (each a connected component of its own
//! between `ri` and `ro` dot radii) and the surround of its carrier (a component centred on
//! the dot), once the target itself has been read.
//!
//! [`super::coded`] processes the candidates in rounds. [`deferred`] picks, from the blobs'
//! moments, boxes and neighbourhoods only, the candidates that may be a part of another
//! candidate's print: those wait. After each round [`skippable`] tells which of the waiting
//! candidates lie so far inside a coded target already read (and kept by the merge's
//! duplicate rule) that whatever they would give is owned by that target in the merge, and
//! cannot be a neighbour that matters to `ring_check`: those are never measured. The others
//! are processed in the next round. A wrong guess of [`deferred`] costs time, never a result.
//!
//! Pixel convention: OpenCV's (centre of the top-left pixel at (0, 0)).

use rayon::prelude::*;

use super::candidates::Blob;
use super::ellipse::Ellipse;
use super::ring_check::{REJECTED_MIN_AXIS_RATIO, REJECTED_RADIUS_RANGE, UNCODED_CARRIER_RADII};

/// A candidate's possible print reaches this multiple of the outer ring radius `ro` of its
/// moment ellipse (2σ semi-axes): the moment ellipse of a dot is its outline to blur and
/// thresholding (a few %), and a ring sector's centroid lies within `ro`.
const PRINT_REACH: f64 = 1.1;
/// The ring annulus whose same-polarity neighbours count for the centrality score starts at
/// this multiple of the inner ring radius `ri` (a sector's centroid lies at ≥ `ri`, less
/// blur and the moment ellipse's error; the surround's centroid is on the dot, not counted).
const ANNULUS_INNER: f64 = 0.7;
/// Fill (area over the moment ellipse's) of a candidate that can hold others back: a filled
/// dot's is 1 to pixelisation and blur (±0.05 for r ≥ 3 px); a carrier's surround or a long
/// ring arc has less, a dot labelled as an annulus too (its parts are then measured: time,
/// not results).
const DOT_FILL: (f64, f64) = (0.8, 1.2);
/// Cell of the spatial hash, px.
const CELL_PX: f64 = 64.0;

/// The moment ellipse of a candidate (2σ semi-axes) if it passes the moment-only tests of
/// `process_candidate` (axis ratio ≥ 0.2; fill 0.6–1.3 of the moment ellipse for components
/// up to 32 px across: a filled ellipse has area 4π·√(λ1 λ2), and components up to the
/// threshold window size are filled, so ragged or hollow small blobs (texture, text, noise)
/// are dropped before any edge work; semi-major axis ≤ 1.6 × the largest dot radius + 3 px),
/// else `None`: a candidate that fails them is dropped at once and cannot be a read target.
/// `process_candidate` starts from this ellipse.
pub(super) fn moment_ellipse(b: &Blob, max_dot_radius_px: f64) -> Option<Ellipse> {
    let tr = b.sxx + b.syy;
    let disc = ((b.sxx - b.syy).powi(2) + 4.0 * b.sxy * b.sxy).sqrt();
    let l1 = 0.5 * (tr + disc);
    let l2 = 0.5 * (tr - disc);
    if !(l2 > 0.0) || l2 / l1 < 0.04 {
        return None;
    }
    let extent = (b.x1 - b.x0).max(b.y1 - b.y0) + 1;
    let fill = f64::from(b.area) / (4.0 * std::f64::consts::PI * (l1 * l2).sqrt());
    if extent <= 32 && !(0.6..=1.3).contains(&fill) {
        return None;
    }
    let e = Ellipse {
        cx: b.cx,
        cy: b.cy,
        semi_major_px: (2.0 * l1.sqrt()).max(1.0),
        semi_minor_px: (2.0 * l2.sqrt()).max(1.0),
        angle_rad: 0.5 * (2.0 * b.sxy).atan2(b.sxx - b.syy),
    };
    (e.semi_major_px <= 1.6 * max_dot_radius_px + 3.0).then_some(e)
}

/// The point's offset from the ellipse's centre in its normalised frame (semi-axes 1).
fn normalised(e: &Ellipse, x: f64, y: f64) -> (f64, f64) {
    let (s, c) = e.angle_rad.sin_cos();
    let (dx, dy) = (x - e.cx, y - e.cy);
    (
        (dx * c + dy * s) / e.semi_major_px,
        (-dx * s + dy * c) / e.semi_minor_px,
    )
}

/// Half-widths (px) of the axis-aligned box of the ellipse scaled by `k`.
fn box_half_widths(e: &Ellipse, k: f64) -> (f64, f64) {
    let (s, c) = e.angle_rad.sin_cos();
    (
        k * (e.semi_major_px * c).hypot(e.semi_minor_px * s),
        k * (e.semi_major_px * s).hypot(e.semi_minor_px * c),
    )
}

/// Spatial hash of the candidates' centroids.
struct Grid {
    cells: std::collections::HashMap<(i64, i64), Vec<usize>>,
}

impl Grid {
    fn new(blobs: &[&Blob]) -> Self {
        let mut cells: std::collections::HashMap<(i64, i64), Vec<usize>> =
            std::collections::HashMap::new();
        for (i, b) in blobs.iter().enumerate() {
            cells
                .entry((
                    (b.cx / CELL_PX).floor() as i64,
                    (b.cy / CELL_PX).floor() as i64,
                ))
                .or_default()
                .push(i);
        }
        Self { cells }
    }

    /// The candidates whose centroid lies in the box (x0, y0)–(x1, y1) (px).
    fn within(&self, blobs: &[&Blob], x0: f64, y0: f64, x1: f64, y1: f64, out: &mut Vec<usize>) {
        out.clear();
        for gy in (y0 / CELL_PX).floor() as i64..=(y1 / CELL_PX).floor() as i64 {
            for gx in (x0 / CELL_PX).floor() as i64..=(x1 / CELL_PX).floor() as i64 {
                if let Some(v) = self.cells.get(&(gx, gy)) {
                    out.extend(v.iter().copied().filter(|&j| {
                        let b = blobs[j];
                        b.cx >= x0 && b.cx <= x1 && b.cy >= y0 && b.cy <= y1
                    }));
                }
            }
        }
    }
}

/// Which candidates wait for a later round: those that may be a part of the print of a
/// better candidate of the same polarity.
///
/// B may be a part of A's print when A passes the moment-only tests (`moment_ellipse`), B's
/// centroid lies within `PRINT_REACH`·`ro` of A's moment ellipse (normalised distance ρ) and
/// B's box within the box of that scaled ellipse (+1 px), unless A is a pattern around B
/// (B's centroid on A's moment ellipse, ρ ≤ 1, and A the larger): the dark surround of B's
/// white carrier never defers B. B then waits if B is a pattern around A (the larger, A's
/// centroid on B's moment ellipse: the carrier surround, a ring arc of more than half a turn)
/// or A ranks before B.
///
/// The rank is by the centrality of a candidate's possible ring: the area-weighted resultant
/// of the (normalised) directions to the same-polarity candidates whose centroid lies in its
/// annulus (`ANNULUS_INNER`·`ri` to `PRINT_REACH`·`ro`), divided by their total area; 0 with
/// none. A dot with its ring sectors around it scores near 0 (less for more runs), a sector
/// near 1 (the dot and the rest of its ring lie on one side), so the dot ranks first; ties
/// by index (the order is strict, so the best-ranked candidate of a cluster never waits).
///
/// Across polarities: a candidate B of the other polarity that is a pattern around a
/// dot-like A (A's centroid on B's moment ellipse, B the larger: the white carrier around a
/// black-on-white print, the dark surround of a white-on-black one) waits too; [`skippable`]
/// owns it once A is read (on a cage frame most carriers are then never measured).
pub(super) fn deferred(blobs: &[&Blob], ri: f64, ro: f64, max_dot_radius_px: f64) -> Vec<bool> {
    let n = blobs.len();
    let geo: Vec<Option<Ellipse>> = blobs
        .par_iter()
        .map(|b| moment_ellipse(b, max_dot_radius_px))
        .collect();
    let fill = |i: usize| -> f64 {
        geo[i].map_or(0.0, |e| {
            f64::from(blobs[i].area) / (std::f64::consts::PI * e.semi_major_px * e.semi_minor_px)
        })
    };
    let grid = Grid::new(blobs);
    // For each A (in parallel: each A's entries depend on A alone): its rank score, whether
    // it is a pattern around another candidate, and the candidates B that may be part of its
    // print.
    let per_a: Vec<PerA> = (0..n)
        .into_par_iter()
        .map_init(Vec::new, |near, i| {
            let a = blobs[i];
            let Some(ea) = geo[i] else {
                return PerA {
                    score: f64::INFINITY,
                    around_other: false,
                    parts: Vec::new(),
                    carriers: Vec::new(),
                };
            };
            let (hx, hy) = box_half_widths(&ea, PRINT_REACH * ro);
            grid.within(blobs, a.cx - hx, a.cy - hy, a.cx + hx, a.cy + hy, near);
            let (mut sx, mut sy, mut sw) = (0.0, 0.0, 0.0);
            let mut around_other = false;
            let mut parts = Vec::new();
            let mut carriers = Vec::new();
            for &j in near.iter() {
                let b = blobs[j];
                if j == i {
                    continue;
                }
                if b.dark != a.dark {
                    // B of the other polarity around A (A's centroid on B's moment ellipse,
                    // B the larger): the carrier of A's print (a light carrier around a dark
                    // dot, or the dark surround of a light one).
                    if geo[j].is_some_and(|eb| around(&eb, a, &ea)) {
                        carriers.push(j);
                    }
                    continue;
                }
                let (u, v) = normalised(&ea, b.cx, b.cy);
                let rho = u.hypot(v);
                if rho > PRINT_REACH * ro {
                    continue;
                }
                if rho >= ANNULUS_INNER * ri {
                    let w = f64::from(b.area);
                    sx += w * u / rho;
                    sy += w * v / rho;
                    sw += w;
                }
                let around_b =
                    rho <= 1.0 && geo[j].is_some_and(|eb| ea.semi_major_px > eb.semi_major_px);
                around_other |= around_b;
                let boxed = f64::from(b.x0) - 0.5 >= a.cx - hx - 1.0
                    && f64::from(b.x1) + 0.5 <= a.cx + hx + 1.0
                    && f64::from(b.y0) - 0.5 >= a.cy - hy - 1.0
                    && f64::from(b.y1) + 0.5 <= a.cy + hy + 1.0;
                // B around A (the surround of A's carrier): on A's dot and larger.
                let around_a =
                    rho <= 1.0 && geo[j].is_none_or(|eb| eb.semi_major_px > ea.semi_major_px);
                if (boxed && !around_b) || around_a {
                    parts.push(j);
                }
            }
            parts.sort_unstable();
            let centrality = if sw > 0.0 { sx.hypot(sy) / sw } else { 0.0 };
            PerA {
                score: centrality + (1.0 - fill(i)).abs(),
                around_other,
                parts,
                carriers,
            }
        })
        .collect();
    let before = |a: usize, b: usize| -> bool {
        let (sa, sb) = (per_a[a].score, per_a[b].score);
        sa < sb || (sa == sb && a < b)
    };
    let mut out = vec![false; n];
    for (i, pa) in per_a.iter().enumerate() {
        let Some(ea) = geo[i] else { continue };
        // Only a candidate that looks like a filled dot, not around another one, holds back.
        if pa.around_other || !(DOT_FILL.0..=DOT_FILL.1).contains(&fill(i)) {
            continue;
        }
        for &j in &pa.parts {
            if out[j] {
                continue;
            }
            let around_a = geo[j].is_none_or(|eb| around(&eb, blobs[i], &ea));
            if around_a || per_a[j].parts.binary_search(&i).is_err() || before(i, j) {
                out[j] = true;
            }
        }
        // A carrier of the other polarity around a dot-like A waits for A (it is owned by
        // A's print if A is read: `skippable` owns across polarities, as the merge does).
        for &j in &pa.carriers {
            out[j] = true;
        }
    }
    out
}

/// What [`deferred`] finds around one candidate A: its rank score, whether it is a pattern
/// around another candidate, the candidates of its polarity that may be part of its print
/// (sorted), and the candidates of the other polarity around it (its carrier).
struct PerA {
    score: f64,
    around_other: bool,
    parts: Vec<usize>,
    carriers: Vec<usize>,
}

/// Whether a candidate of moment ellipse `eb` is a pattern around candidate `a` (moment
/// ellipse `ea`): `a`'s centroid on `eb` and `eb` the larger.
fn around(eb: &Ellipse, a: &Blob, ea: &Ellipse) -> bool {
    let (u, v) = normalised(eb, a.cx, a.cy);
    u.hypot(v) <= 1.0 && eb.semi_major_px > ea.semi_major_px
}

/// A coded target read and kept by the merge's duplicate rule: its detection's position
/// (px), reach (the merge's: mean dot radius × `ro`), polarity and dot ellipse.
#[derive(Debug, Clone, Copy)]
pub(super) struct ReadRing {
    pub x: f64,
    pub y: f64,
    pub reach: f64,
    pub dark: bool,
    pub ellipse: Ellipse,
}

/// How far (px) the position of a candidate's outcome (its fitted dot's centre; only
/// outcomes past the dot fit and its edge-RMS test have a position) may lie from its
/// centroid: `OUTCOME_SHIFT` semi-major axes of its moment ellipse `e`, + 1 px.
fn outcome_shift_px(e: &Ellipse) -> f64 {
    OUTCOME_SHIFT * e.semi_major_px + 1.0
}

/// See [`outcome_shift_px`]. Not a proof: the fit seeds from edges found within 1.45 moment
/// semi-axes of the centroid (the coarse ray pass) and must then pass the edge-RMS, fill
/// of rays and gap tests, so a dot fitted to a compact component is centred near its
/// centroid. Measured on every skipped candidate that gives an outcome (processed anyway,
/// 2026-12-14) on the dense and sim 24-MP frames and the real tiled frame: at most 0.074
/// semi-major axes + 1 px; this is three times it. `tests` checks the detections with and
/// without the skipping on a simulated frame.
const OUTCOME_SHIFT: f64 = 0.25;
/// Bound of the semi-major axis of a candidate's fitted dot, in semi-major axes of its
/// moment ellipse (same measurement: at most 1.01; the moment ellipse of a filled
/// component is its outline).
const FITTED_MAJOR: f64 = 1.5;

/// The read targets with a spatial hash of their dot centres, for [`skippable`].
pub(super) struct ReadRings {
    rings: Vec<ReadRing>,
    /// Per ring, the farthest (px) from its dot centre a candidate's centroid may lie and
    /// still matter to it (owned by it, or a neighbour `ring_check` could use), less the
    /// candidate's [`outcome_shift_px`].
    reach: Vec<f64>,
    cell: f64,
    grid: std::collections::HashMap<(i64, i64), Vec<usize>>,
    ro: f64,
    max_dot_radius_px: f64,
}

impl ReadRings {
    /// `ro`: the outer ring radius in dot radii; `max_dot_radius_px`: the option.
    pub(super) fn new(rings: Vec<ReadRing>, ro: f64, max_dot_radius_px: f64) -> Self {
        let reach: Vec<f64> = rings
            .iter()
            .map(|r| {
                let e = &r.ellipse;
                // The detection's position is the eccentricity-corrected centre, within a
                // dot radius of the dot's; the neighbour bound as in `skippable`.
                ro * e.semi_major_px
                    + e.semi_major_px
                    + UNCODED_CARRIER_RADII * neighbour_major_max(e, max_dot_radius_px)
            })
            .collect();
        let cell = reach.iter().copied().fold(CELL_PX, f64::max);
        let mut grid: std::collections::HashMap<(i64, i64), Vec<usize>> =
            std::collections::HashMap::new();
        for (k, r) in rings.iter().enumerate() {
            let key = (
                (r.ellipse.cx / cell).floor() as i64,
                (r.ellipse.cy / cell).floor() as i64,
            );
            grid.entry(key).or_default().push(k);
        }
        Self {
            rings,
            reach,
            cell,
            grid,
            ro,
            max_dot_radius_px,
        }
    }

    /// The number of read targets.
    pub(super) fn len(&self) -> usize {
        self.rings.len()
    }

    /// The read targets of polarity `dark` (`None`: either) whose dot centre lies within
    /// their `reach` + `shift` of (x, y).
    fn near(
        &self,
        x: f64,
        y: f64,
        dark: Option<bool>,
        shift: f64,
    ) -> impl Iterator<Item = &ReadRing> {
        let r = self.cell + shift;
        let (gx0, gx1) = (
            ((x - r) / self.cell).floor() as i64,
            ((x + r) / self.cell).floor() as i64,
        );
        let (gy0, gy1) = (
            ((y - r) / self.cell).floor() as i64,
            ((y + r) / self.cell).floor() as i64,
        );
        (gy0..=gy1)
            .flat_map(move |gy| (gx0..=gx1).map(move |gx| (gx, gy)))
            .filter_map(|key| self.grid.get(&key))
            .flatten()
            .filter(move |&&k| {
                let ring = &self.rings[k];
                dark.is_none_or(|d| ring.dark == d)
                    && (ring.ellipse.cx - x).hypot(ring.ellipse.cy - y) <= self.reach[k] + shift
            })
            .map(|&k| &self.rings[k])
    }
}

/// The largest semi-major axis (px) a rejected candidate's dot may have and still be used by
/// `ring_check` as a neighbour of the read target of dot ellipse `e`: a mean radius of at
/// most `REJECTED_RADIUS_RANGE.1` times the target's and an axis ratio of at least
/// `REJECTED_MIN_AXIS_RATIO` times its, so at most `2.5 r / √(0.6 · ratio)`; and at most the
/// size test's 1.1 `max_dot_radius_px`.
fn neighbour_major_max(e: &Ellipse, max_dot_radius_px: f64) -> f64 {
    let radius = (e.semi_major_px * e.semi_minor_px).sqrt();
    let ratio = e.semi_minor_px / e.semi_major_px.max(1e-9);
    (REJECTED_RADIUS_RANGE.1 * radius / (REJECTED_MIN_AXIS_RATIO * ratio).sqrt())
        .min(1.1 * max_dot_radius_px)
}

/// Whether the waiting candidate `b` need not be measured, given the coded targets read so
/// far and kept by the merge's duplicate rule.
///
/// Only an outcome past the dot fit matters (a `None` changes nothing), and its position is
/// within [`outcome_shift_px`] of `b`'s centroid, its dot's semi-major axis within
/// `FITTED_MAJOR` of `b`'s moment ellipse's. Two conditions, so that skipping changes no
/// result:
/// 1. *Owned*: `b`'s centroid lies within the reach of a read target (of either polarity: the
///    merge's duplicate and ownership tests do not look at polarity) by more than that shift.
///    Whatever `b` would give is then dropped by the merge: an uncoded
///    detection or a coded one of lower rank clashes with the target (the merge keeps coded
///    targets first, by confidence, and a dropped detection affects no other), a rejection
///    is owned by the target (and an owned rejection takes no part in the merge's duplicate
///    test of the rejections). A coded reading of `b` that would outrank the target is
///    excluded by the target's own reading: `b` lies within its ring's reach, where the
///    target read every sector cleanly filled or empty with its transitions on the grid and
///    radial, a clean gap and quiet zone, which a second print centred there would spoil (a
///    candidate of the other polarity there is the target's carrier or surround, whose centre
///    is the target's dot, of the wrong tone for a dot of its polarity).
/// 2. *No neighbour that matters*: a rejection made after the dot fit is a possible occluder
///    (`ring_check::Neighbour`, with `UNCODED_CARRIER_RADII`) of every coded target A of its
///    polarity, owned or not. `ring_check` uses it for A only if its centre is not within
///    A's ring (`ro + ½` of A's dot radii), it is plausible ([`neighbour_major_max`], and a
///    mean radius of at least `REJECTED_RADIUS_RANGE.0` times A's), and its carrier
///    (within `UNCODED_CARRIER_RADII` of its semi-major axes of its centre) reaches A's ring
///    (within `ro` semi-major axes of A's centre). `b` is skipped only when, for every read
///    target, one of these fails for every position and size its dot may have.
///
/// Uncoded detections are neighbours too, but only those the merge keeps: not `b`'s.
pub(super) fn skippable(b: &Blob, rings: &ReadRings) -> bool {
    let Some(e0) = moment_ellipse(b, rings.max_dot_radius_px) else {
        // Dropped by `process_candidate`'s first tests: nothing to skip.
        return false;
    };
    let shift = outcome_shift_px(&e0);
    let ro = rings.ro;
    // The merge owns across polarities (a coded target owns every outcome within its reach).
    let owned = rings
        .near(b.cx, b.cy, None, shift)
        .any(|r| (b.cx - r.x).hypot(b.cy - r.y) + shift < r.reach);
    if !owned {
        return false;
    }
    // Read targets farther than `near`'s bound fail the carrier's reach below.
    rings.near(b.cx, b.cy, Some(b.dark), shift).all(|r| {
        let e = &r.ellipse;
        // Within A's ring: |A⁻¹ d| ≤ ρ(centroid) + shift / semi-minor.
        let (u, v) = normalised(e, b.cx, b.cy);
        if u.hypot(v) + shift / e.semi_minor_px < ro + 0.5 {
            return true;
        }
        let radius = (e.semi_major_px * e.semi_minor_px).sqrt();
        let major_max =
            neighbour_major_max(e, rings.max_dot_radius_px).min(FITTED_MAJOR * e0.semi_major_px);
        // Too small to be A's neighbour (its mean radius is at most its semi-major axis).
        if major_max < REJECTED_RADIUS_RANGE.0 * radius {
            return true;
        }
        let reach = ro * e.semi_major_px + UNCODED_CARRIER_RADII * major_max + shift;
        (b.cx - e.cx).hypot(b.cy - e.cy) > reach
    })
}

#[cfg(test)]
mod tests {
    use crate::detect::coded::{detect_coded_targets_counted, CandidateRounds};
    use crate::detect::{CodeBook, DetectOptions, DetectionKind, GrayImage};
    use crate::targets::{Family, Polarity, TargetPattern};

    /// A frame of metashape12 targets (ids 1–24, dot radii 4–9 px, seen frontal to 60°
    /// tilted at several azimuths, some pairs close enough that a ring's sectors lie near
    /// the neighbour's ring) and plain dots, black on white, 4 × 4 supersampled, with a
    /// deterministic ±3 grey-level dither. With `carriers`, each print lies on a white
    /// carrier disc (its quiet zone, 4.5 dot radii, as the simulator prints cage targets) on
    /// a grey background, the plain dots moved off it: the carrier is then a light candidate
    /// around the dark dot.
    fn frame(carriers: bool) -> GrayImage<u8> {
        let (w, h) = (1200usize, 900usize);
        // (cx, cy, dot radius, tilt deg, azimuth deg, id; 0 = plain dot)
        let mut prints: Vec<(f64, f64, f64, f64, f64, u32)> = Vec::new();
        let mut id = 1;
        for row in 0..4 {
            for col in 0..6 {
                let r = 4.0 + f64::from((row * 6 + col) % 6);
                let tilt = [0.0, 25.0, 45.0, 60.0][row as usize];
                let az = 30.0 * f64::from(col);
                let x = 110.0 + 190.0 * f64::from(col) + if row % 2 == 1 { 40.0 } else { 0.0 };
                let y = 110.0 + 215.0 * f64::from(row);
                prints.push((x, y, r, tilt, az, id));
                id += 1;
                // A plain dot beside every other target, just outside its quiet zone (and
                // off its carrier).
                if col % 2 == 0 {
                    let off = if carriers { 6.5 } else { 5.2 };
                    prints.push((x + off * r, y + 1.0 * r, 0.8 * r, tilt, az, 0));
                }
            }
        }
        let pats: Vec<TargetPattern> = prints
            .iter()
            .map(|&(_, _, r, _, _, id)| {
                if id == 0 {
                    TargetPattern {
                        family: None,
                        code: 0,
                        polarity: Polarity::BlackOnWhite,
                        dot_radius: r,
                    }
                } else {
                    TargetPattern::coded(Family::Metashape12, id, Polarity::BlackOnWhite, r)
                        .unwrap()
                }
            })
            .collect();
        let mut data = vec![0u8; w * h];
        for yy in 0..h {
            for xx in 0..w {
                let (mut dark, mut paper) = (0u32, 0u32);
                for sy in 0..4 {
                    for sx in 0..4 {
                        let px = xx as f64 + (f64::from(sx) + 0.5) / 4.0 - 0.5;
                        let py = yy as f64 + (f64::from(sy) + 0.5) / 4.0 - 0.5;
                        // Print-plane offsets of the sample from each print near it.
                        let mut near =
                            prints
                                .iter()
                                .zip(&pats)
                                .filter_map(|(&(cx, cy, r, t, az, _), p)| {
                                    let (dx, dy) = (px - cx, py - cy);
                                    if dx.abs() > 5.0 * r || dy.abs() > 5.0 * r {
                                        return None;
                                    }
                                    // Image offset → print plane: undo the azimuth rotation,
                                    // then the foreshortening along the azimuth direction.
                                    let (s, c) = az.to_radians().sin_cos();
                                    let u = (dx * c + dy * s) / t.to_radians().cos();
                                    let v = -dx * s + dy * c;
                                    Some((u, v, p))
                                });
                        let (mut ink, mut on_carrier) = (false, !carriers);
                        for (u, v, p) in near.by_ref() {
                            ink |= p.is_dark_at(u, -v);
                            on_carrier |= p.family.is_some() && u.hypot(v) <= p.quiet_zone_radius();
                        }
                        dark += u32::from(ink);
                        paper += u32::from(!ink && on_carrier);
                    }
                }
                let grey = 16 - dark - paper;
                let level =
                    (40.0 * f64::from(dark) + 210.0 * f64::from(paper) + 120.0 * f64::from(grey))
                        / 16.0;
                let dither = f64::from(((xx * 7 + yy * 13) % 7) as u8) - 3.0;
                data[yy * w + xx] = (level + dither).round().clamp(0.0, 255.0) as u8;
            }
        }
        GrayImage::new(w, h, data).unwrap()
    }

    /// The skipping of the parts of read targets changes nothing (targets, rejections, every
    /// field), and does skip: most targets are read in the first round and many of their
    /// sectors never measured; on carriers, the light candidates never measured are at least
    /// ¾ of the coded targets (the carriers around the dark dots; 1 of 24 without the
    /// carriers' deferral, 24 with it, 2026-12-14).
    #[test]
    fn skipping_read_targets_parts_changes_no_result() {
        skipping_changes_no_result_on(&frame(false));
        let (on_carriers, coded) = skipping_changes_no_result_on(&frame(true));
        assert!(
            on_carriers.skipped_light * 4 >= coded * 3,
            "{on_carriers:?}, {coded} coded"
        );
    }

    /// The rounds' counts and the number of coded targets.
    fn skipping_changes_no_result_on(img: &GrayImage<u8>) -> (CandidateRounds, usize) {
        let opts = DetectOptions {
            codebook: Some(CodeBook::from_family(Family::Metashape12)),
            ..DetectOptions::default()
        };
        let (with, rounds) = detect_coded_targets_counted(img, &opts, true).unwrap();
        let (without, all) = detect_coded_targets_counted(img, &opts, false).unwrap();
        assert_eq!(with, without);
        let coded = with
            .targets
            .iter()
            .filter(|d| d.kind == DetectionKind::Coded)
            .count();
        assert!(coded >= 16, "{coded} coded targets read: {with:?}");
        assert_eq!(all.skipped, 0);
        assert!(
            rounds.read_first * 10 >= coded * 9,
            "{rounds:?}, {coded} coded"
        );
        assert!(rounds.skipped >= 2 * coded, "{rounds:?}, {coded} coded");
        (rounds, coded)
    }
}
