//! Ring-coded targets and uncoded dots: dot ellipse, code reading, eccentricity correction.
//! See the module documentation of [`crate::detect`] for the pipeline and the conventions.

use super::candidates::{find_blobs, Blob};
use super::ellipse::{
    accumulate_lower, concentric_centre, conic_to_ellipse, fit_dual_conic, fit_ellipse_weighted,
    sampson_distance, symmetric_from_lower, Ellipse,
};
use super::image::{GrayImage, Pixel};
use super::profile;
use super::refine::{
    eccentricity_bound_px, eccentricity_worth_applying, refine_dot_intensity, IntensityFit,
    RefineWindow,
};
use super::sigma;

use super::ring_check::{self, Neighbour, UNCODED_CARRIER_RADII};
use super::ring_parts;
use super::{
    DetectError, DetectOptions, Detection, DetectionKind, DetectionResult, Polarity, RejectReason,
    Rejected,
};
use rayon::prelude::*;
use std::f64::consts::TAU;

/// Samples per code sector when reading the ring.
const SAMPLES_PER_SECTOR: usize = 12;
/// Samples at each end of a sector that are not used for the vote (blur, phase).
const SECTOR_MARGIN: usize = 3;
/// Phases per sector width tried by `grid_decidedness`.
const SECTOR_COUNT_PHASES: usize = 24;
/// How much better (in mean |sector mean − ½|, at most ½) another family's sector count must
/// decide the ring than the family's own for the reading to be rejected as a foreign target.
const SECTOR_COUNT_MARGIN: f64 = 0.04;
/// The fixed part (px, RMS along the ring) of [`transition_tolerance_px`].
const TRANSITION_TOL_PX: f64 = 0.45;
/// The part of [`transition_tolerance_px`] per unit of (axis ratio − 1), px.
const TRANSITION_TOL_TILT_PX: f64 = 0.6;
/// A ring whose transitions lie this many times closer (RMS) to another family's sector grid
/// than to its own is another family's ring ([`RejectReason::SectorCountMismatch`]) ...
const OTHER_GRID_FACTOR: f64 = 3.0;
/// ... provided its own grid's RMS is at least this (px along the ring): below, both are noise.
const OTHER_GRID_FLOOR_PX: f64 = 0.2;
/// The blurred-profile comparison of the sector counts (`profile::compare_grids`) runs for
/// readings with at most this many code transitions ...
const PROFILE_MAX_TRANSITIONS: usize = 4;
/// ... or a dot ellipse's semi-minor axis below this (px: the ring band is then ~1.25 times
/// it, a few px, and the blur a large part of it) ...
const PROFILE_SMALL_MINOR_PX: f64 = 3.5;
/// ... or another sector count's pinned transition residual below this multiple of the own's.
const PROFILE_CLOSE_SECOND: f64 = 2.0;
/// On dots of a mean radius of at least [`PROFILE_SMALL_RADIUS_PX`] the profile comparison
/// runs only for rings with at most [`PROFILE_MAX_TRANSITIONS`] transitions (one or two
/// filled runs: the rings whose gaps another grid can place nearly as well; every other-family
/// reading of `tests/wrongid8.rs` on these dots had 4) and, of those, only where the
/// transition checks are weak: another grid close behind ([`PROFILE_CLOSE_SECOND`]), a
/// semi-minor axis below [`PROFILE_SMALL_MINOR_PX`], or a blur σ of at least this share of
/// the ring band's narrowest width across (semi-minor axis × band width in dot radii): then
/// the outer sampling circle, a quarter of the band inside its edge, lies within 1σ of the
/// edge, the band's blurred share there drops below ~0.85 and the half-level crossings the
/// transition checks use move. Dots of a well-focused frame stay below it (the dense 24-MP
/// frame: ≤ 0.17 at blur ≈ 0.85 px); the heavy-blur other-family rings of `wrongid8` that
/// need the model are at ≥ 0.31.
const PROFILE_BLUR_BAND_SHARE: f64 = 0.25;
/// Only dots of a smaller mean radius (px) get the profile comparison, and must have their
/// own sector count explain the ring profile clearly better ([`profile::CLEAR_RATIO`]) than
/// every other: there a ring's narrowest runs are ~2–4 px wide, comparable to the blur. Kept
/// below issue 4's recall population (r ≥ 4 px): applied to larger dots with "not worse" as
/// the rule (wrongid4's first versions), it rejected own-family rings with one or two gaps at
/// 65° (`wrongid::own_family_targets_are_read_oblique_blurred_and_small`).
const PROFILE_SMALL_RADIUS_PX: f64 = 3.75;
/// The lowest bright level of the profile model (normalised, 1 = the gap's median): an empty
/// sector is white between the white gap and quiet zone, so at least as bright as the gap,
/// less noise.
const PROFILE_BRIGHT_MIN: f64 = 0.97;
/// Dots up to this mean radius (px) get the intensity-model refinement (`refine`): their ~20–40
/// edge pixels are too few for the edge and gradient fits (centre RMS 0.08 px at r ≈ 3 px on
/// the simulator, 0.02 px with the refinement). Larger dots keep the gradient fit, which is
/// already at the noise level there and closer to PhotoModeler's marks on real prints (median
/// 0.107 px against 0.141 px with the refinement applied to every dot).
const SMALL_DOT_RADIUS_PX: f64 = 6.0;
/// Most rays of the coarse (bilinear) edge pass, whose fit only seeds the measured pass.
const COARSE_RAYS: usize = 64;

/// A candidate whose coarse ray fit has a robust edge RMS above this multiple of the final
/// edge-RMS tolerance is dropped before the measured ray pass (see `process_candidate`).
const COARSE_RMS_FACTOR: f64 = 4.0;

/// Moment-ellipse semi-minor axis (px) from which the coarse ray pass samples its profiles
/// every 1 px instead of every 0.5 px: its long rays (1.15 semi-axes) are then the costliest
/// part of the coarse pass, and its points only seed the measured pass (~0.1 px is enough).
const COARSE_STEP_1PX_FROM: f64 = 12.0;
/// An uncoded dot's ellipse is on its edge where the normalised image (0 dot, 1 background)
/// along it is within this of 0.5 ...
const EDGE_LEVEL_BAND: f64 = 0.3;
/// ... at this fraction of the points along it at least.
const EDGE_LEVEL_FRACTION: f64 = 0.85;

/// Detects ring-coded targets of `options.codebook` and uncoded dots in `img`.
///
/// Every detection's (x, y) is in the OpenCV pixel convention (centre of the top-left pixel at
/// (0, 0)). Coded targets are reported only when every sector of the ring is read unambiguously
/// and the code is in the family; a target cut by the image border, partly occluded or with an
/// unreadable ring goes to [`DetectionResult::rejected`] with the reason, never to `targets`.
/// Candidates are processed in parallel (rayon), the parts of a read target's print that
/// are candidates of their own not at all ([`process_candidates`]).
///
/// # Errors
/// [`DetectError::BadOption`] if the options are invalid ([`DetectOptions::validate`]).
pub fn detect_coded_targets<P: Pixel>(
    img: &GrayImage<P>,
    options: &DetectOptions,
) -> Result<DetectionResult, DetectError> {
    detect_coded_targets_counted(img, options, true).map(|(res, _)| res)
}

/// How many candidates [`process_candidates`] deferred, how many coded targets it read in
/// its first round, how many candidates it never measured, and its rounds.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(crate) struct CandidateRounds {
    /// Candidates of the frame (of the wanted polarity).
    pub candidates: usize,
    /// Candidates not processed in the first round.
    pub deferred: usize,
    /// Coded targets read (and kept by the merge's duplicate rule) after the first round.
    pub read_first: usize,
    /// Candidates never measured (parts of read targets).
    pub skipped: usize,
    /// Of those, the light ones (white-on-black candidates).
    pub skipped_light: usize,
    /// Rounds run.
    pub rounds: usize,
}

/// [`detect_coded_targets`], with the skipping of the parts of read targets switched by
/// `skip_parts` (off: every candidate is processed, as before the rounds; the results are
/// the same, which `tests` checks), and the rounds' counts.
pub(crate) fn detect_coded_targets_counted<P: Pixel>(
    img: &GrayImage<P>,
    options: &DetectOptions,
    skip_parts: bool,
) -> Result<(DetectionResult, CandidateRounds), DetectError> {
    options.validate()?;
    let rmin = options.min_dot_radius_px;
    let rmax = options.max_dot_radius_px;
    let tile = 8;
    let k = 2;
    let min_area = (0.9 * rmin * rmin).max(4.0) as u32;
    let min_extent = ((0.6 * rmin).floor() as u32).max(2);
    let max_extent = (2.0 * rmax * 1.3 + 6.0) as u32;
    let blobs = find_blobs(
        img,
        tile,
        k,
        options.min_contrast,
        min_area,
        min_extent,
        max_extent,
    );
    let blobs: Vec<&Blob> = blobs
        .iter()
        .filter(|b| match options.polarity {
            Some(Polarity::BlackOnWhite) => b.dark,
            Some(Polarity::WhiteOnBlack) => !b.dark,
            None => true,
        })
        .collect();
    let (outcomes, rounds) = process_candidates(img, &blobs, options, skip_parts);
    // Rings under a neighbour's possible carrier are tested while the plain dots are still
    // in the list (they can be the neighbour), then dropped if not wanted.
    let (merged, rejected_dots) = merge(outcomes);
    let merged =
        ring_check::reject_rings_under_neighbour_carriers(img, merged, &rejected_dots, options);
    let mut result = reject_overlapping_rings(merged, options);
    if !options.report_uncoded {
        result.targets.retain(|d| d.kind != DetectionKind::Uncoded);
    }
    if let Some(lens) = &options.plain_dot_lens {
        let _ = super::plain_ecc::correct_plain_dot_eccentricity(
            &mut result.targets,
            lens,
            &super::plain_ecc::PlainEccentricityOptions::default(),
        );
    }
    Ok((result, rounds))
}

/// Processes the candidates (rayon) and returns their outcomes in the candidates' order,
/// without measuring the parts of a coded target's print once the target is read.
///
/// A target's ring sectors and the surround of its carrier are connected components of
/// their own; on the simulated 24-MP frames they took ~35–45 % of the per-candidate time
/// (the sectors ending at the edge-RMS, gap or quiet-zone test, the surrounds after two long
/// ray passes), and the merge gives whatever they yield to the target. So the candidates are
/// processed in rounds: first those that [`ring_parts::deferred`] does not hold back (the
/// best-ranked candidate of each cluster is among them, so every target's dot normally is);
/// then all the held-back ones that [`ring_parts::skippable`] does not place inside a target
/// read so far and kept by the merge's duplicate rule (`kept_coded`). The deferral is decided
/// once: each round ends in a barrier whose straggler runs alone on a core, and on the 24-MP
/// frames nearly every coded target is read in round 1 (dense: 146 of 148), so deferring
/// again in later rounds skipped little (detspeed13 ran up to 6 rounds). The rounds end when
/// every candidate left is skippable against the targets kept after the last round (a target
/// read later can displace an earlier one in the merge, so the test is repeated against the
/// final set). The outcomes of the candidates left would all be dropped by [`merge`] and none
/// is a neighbour `ring_check` would use (the argument is at [`ring_parts::skippable`]), so
/// the merged result is the one of processing every candidate (`skip_parts` false).
fn process_candidates<P: Pixel>(
    img: &GrayImage<P>,
    blobs: &[&Blob],
    options: &DetectOptions,
    skip_parts: bool,
) -> (Vec<Outcome>, CandidateRounds) {
    let mut counts = CandidateRounds {
        candidates: blobs.len(),
        ..CandidateRounds::default()
    };
    let radii = options.codebook.as_ref().map(|cb| cb.ring_radii());
    let (Some((ri, ro)), true) = (radii, skip_parts) else {
        counts.rounds = 1;
        let outcomes = blobs
            .par_iter()
            .filter_map(|b| process_candidate(img, b, options))
            .collect();
        return (outcomes, counts);
    };
    let max_r = options.max_dot_radius_px;
    let deferred = ring_parts::deferred(blobs, ri, ro, max_r);
    counts.deferred = deferred.iter().filter(|&&d| d).count();
    let mut slots: Vec<Option<Option<Outcome>>> = (0..blobs.len()).map(|_| None).collect();
    let mut todo: Vec<usize> = (0..blobs.len()).filter(|&i| !deferred[i]).collect();
    let mut waiting: Vec<usize> = (0..blobs.len()).filter(|&i| deferred[i]).collect();
    loop {
        // Largest first (box width + height, a proxy of the ray and band work): a costly
        // candidate started last runs alone on a core before the barrier. The outcomes go to
        // their candidates' slots, so the order changes no result.
        todo.sort_by_key(|&i| {
            let b = blobs[i];
            (std::cmp::Reverse((b.x1 - b.x0) + (b.y1 - b.y0)), i)
        });
        let done: Vec<(usize, Option<Outcome>)> = todo
            .par_iter()
            .map(|&i| (i, process_candidate(img, blobs[i], options)))
            .collect();
        for (i, o) in done {
            slots[i] = Some(o);
        }
        counts.rounds += 1;
        let rings = kept_coded(&slots, ro, max_r);
        if counts.rounds == 1 {
            counts.read_first = rings.len();
        }
        // The skipped ones are tested again after every round (a target read later can
        // displace an earlier one in the merge).
        let (skip, rest): (Vec<usize>, Vec<usize>) = waiting
            .par_iter()
            .partition(|&&i| ring_parts::skippable(blobs[i], &rings));
        if rest.is_empty() {
            counts.skipped = skip.len();
            counts.skipped_light = skip.iter().filter(|&&i| !blobs[i].dark).count();
            break;
        }
        todo = rest;
        waiting = skip;
    }
    let outcomes = slots.into_iter().flatten().flatten().collect();
    (outcomes, counts)
}

/// The coded targets among the outcomes so far (`None`: not processed) that the merge's
/// duplicate rule keeps ([`keep_unclashed`]; coded detections precede every uncoded one
/// there, so these are kept whatever uncoded detections come), as [`ring_parts::ReadRing`]s.
fn kept_coded(
    slots: &[Option<Option<Outcome>>],
    ro: f64,
    max_dot_radius_px: f64,
) -> ring_parts::ReadRings {
    let coded: Vec<(Detection, f64)> = slots
        .iter()
        .flatten()
        .flatten()
        .filter_map(|o| match o {
            Outcome::Accept(d, r) if d.kind == DetectionKind::Coded => Some((d.clone(), *r)),
            _ => None,
        })
        .collect();
    let rings = keep_unclashed(coded)
        .into_iter()
        .filter_map(|(d, reach)| {
            Some(ring_parts::ReadRing {
                x: d.x,
                y: d.y,
                reach,
                dark: d.polarity? == Polarity::BlackOnWhite,
                ellipse: d.ellipse?,
            })
        })
        .collect();
    ring_parts::ReadRings::new(rings, ro, max_dot_radius_px)
}

enum Outcome {
    Accept(Detection, f64),
    /// A rejection, its reach, and the candidate's dot (every rejection made after the dot
    /// fit) as a neighbour that may hide part of another ring ([`Neighbour`]).
    Reject(Rejected, f64, Option<Neighbour>),
}

/// Suppresses duplicates: a coded target owns everything within its outer ring radius.
/// Plain dots are kept (the caller drops them unless `report_uncoded`). Also returns the dots
/// of the rejected candidates that had one (neighbours for [`ring_check`]).
fn merge(outcomes: Vec<Outcome>) -> (DetectionResult, Vec<Neighbour>) {
    let mut neighbours: Vec<Neighbour> = Vec::new();
    let mut acc: Vec<(Detection, f64)> = Vec::new();
    let mut rej: Vec<(Rejected, f64)> = Vec::new();
    for o in outcomes {
        match o {
            Outcome::Accept(d, r) => acc.push((d, r)),
            Outcome::Reject(r, rad, n) => {
                neighbours.extend(n);
                rej.push((r, rad));
            }
        }
    }
    let kept = keep_unclashed(acc);
    let mut rejected: Vec<Rejected> = Vec::new();
    for (r, reach) in rej {
        let owned = kept.iter().any(|(k, kreach)| {
            let dist = ((k.x - r.x).powi(2) + (k.y - r.y).powi(2)).sqrt();
            dist < kreach.max(reach)
        });
        let dup = rejected
            .iter()
            .any(|q| ((q.x - r.x).powi(2) + (q.y - r.y).powi(2)).sqrt() < 2.0);
        if !owned && !dup {
            rejected.push(r);
        }
    }
    let mut targets: Vec<Detection> = kept.into_iter().map(|(d, _)| d).collect();
    targets.sort_by(|a, b| a.y.total_cmp(&b.y).then(a.x.total_cmp(&b.x)));
    rejected.sort_by(|a, b| a.y.total_cmp(&b.y).then(a.x.total_cmp(&b.x)));
    (DetectionResult { targets, rejected }, neighbours)
}

/// The merge's duplicate rule: the detections sorted coded first, then by confidence (then
/// x, y), each kept unless it lies within the reach of one kept before (or of its own, or
/// within half their mean radius).
fn keep_unclashed(mut acc: Vec<(Detection, f64)>) -> Vec<(Detection, f64)> {
    // Coded first, then by confidence.
    acc.sort_by(|a, b| {
        let ka = a.0.kind != DetectionKind::Coded;
        let kb = b.0.kind != DetectionKind::Coded;
        ka.cmp(&kb)
            .then(b.0.confidence.total_cmp(&a.0.confidence))
            .then(a.0.x.total_cmp(&b.0.x))
            .then(a.0.y.total_cmp(&b.0.y))
    });
    let mut kept: Vec<(Detection, f64)> = Vec::new();
    for (d, reach) in acc {
        let clash = kept.iter().any(|(k, kreach)| {
            let dist = ((k.x - d.x).powi(2) + (k.y - d.y).powi(2)).sqrt();
            dist < kreach.max(reach) || dist < 0.5 * (k.radius_px + d.radius_px)
        });
        if !clash {
            kept.push((d, reach));
        }
    }
    kept
}

/// Rejects both of two coded targets whose code rings overlap: `ρ < ro·(1 + r_B/r_A)` with
/// ρ the distance of B's centre from A's in A's dot radii (A's ellipse-normalised frame, so
/// that a foreshortened sheet of targets keeps its print spacing), `ro` the ring's outer
/// radius, r_A, r_B the mean dot radii, tested both ways. Printed rings cannot overlap, so one
/// print is in front of the other and hides part of its ring: white on white (a nearer print's
/// carrier over the farther ring) the hidden sectors look empty and no edge shows, so the
/// farther target can read as another valid code with every sector clean. Which one is in
/// front is not known, so both go to [`DetectionResult::rejected`] with
/// [`RejectReason::PartialOcclusion`].
fn reject_overlapping_rings(res: DetectionResult, options: &DetectOptions) -> DetectionResult {
    let Some(cb) = &options.codebook else {
        return res;
    };
    let ro = cb.ring_radii().1;
    let coded: Vec<usize> = (0..res.targets.len())
        .filter(|&i| res.targets[i].kind == DetectionKind::Coded)
        .collect();
    let mut hit = vec![false; res.targets.len()];
    // Distance of `b`'s centre from `a`'s in `a`'s dot radii.
    let rho = |a: &Detection, b: &Detection| -> f64 {
        let (dx, dy) = (b.x - a.x, b.y - a.y);
        match a.ellipse.map(|e| e.affine()) {
            Some(m) => {
                let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
                let ux = (m[1][1] * dx - m[0][1] * dy) / det;
                let uy = (-m[1][0] * dx + m[0][0] * dy) / det;
                ux.hypot(uy)
            }
            None => dx.hypot(dy) / a.radius_px,
        }
    };
    for (k, &i) in coded.iter().enumerate() {
        for &j in &coded[k + 1..] {
            let (a, b) = (&res.targets[i], &res.targets[j]);
            let reach = ro * (a.radius_px + b.radius_px) * 2.0;
            if (a.x - b.x).abs() > reach || (a.y - b.y).abs() > reach {
                continue;
            }
            let ab = rho(a, b) < ro * (1.0 + b.radius_px / a.radius_px);
            let ba = rho(b, a) < ro * (1.0 + a.radius_px / b.radius_px);
            if ab || ba {
                hit[i] = true;
                hit[j] = true;
            }
        }
    }
    reject_as_occluded(res, &hit)
}

/// Moves the targets flagged in `hit` (one flag per target, in order) to
/// [`DetectionResult::rejected`] as [`RejectReason::PartialOcclusion`], keeping `rejected`
/// sorted by (y, x). Used by the overlap test above and by `ring_check`.
pub(super) fn reject_as_occluded(mut res: DetectionResult, hit: &[bool]) -> DetectionResult {
    if !hit.contains(&true) {
        return res;
    }
    let mut kept = Vec::with_capacity(res.targets.len());
    for (d, &h) in res.targets.into_iter().zip(hit) {
        if h {
            res.rejected.push(Rejected {
                x: d.x,
                y: d.y,
                reason: RejectReason::PartialOcclusion,
            });
        } else {
            kept.push(d);
        }
    }
    res.targets = kept;
    res.rejected
        .sort_by(|a, b| a.y.total_cmp(&b.y).then(a.x.total_cmp(&b.x)));
    res
}

/// Result of the edge-point ellipse fit.
struct DotFit {
    ellipse: Ellipse,
    conic: [f64; 6],
    rms: f64,
    n: usize,
}

/// How the ray edge search interpolates the image.
#[derive(Clone, Copy, PartialEq, Eq)]
enum RaySampling {
    /// Bilinear (4 taps): the coarse first pass, whose edge points only seed the fit.
    Bilinear,
    /// Bicubic (16 taps, smooth derivative) around the peak: the pass whose edge points are
    /// measured. The ray is scanned bilinearly, and only the 5 samples around the bilinear
    /// peak of the derivative are taken bicubically (7 when the bicubic peak is next to it,
    /// the whole ray when it is further away).
    Bicubic,
}

/// The sample with the largest signed central derivative `sign·(v[j+1] − v[j−1])/(2h)` among
/// `1..v.len()−1`: (index, derivative).
#[inline]
fn derivative_peak(v: &[f64], sign: f64, h: f64) -> (usize, f64) {
    let mut best = (0usize, f64::NEG_INFINITY);
    for j in 1..v.len().saturating_sub(1) {
        let g = sign * (v[j + 1] - v[j - 1]) / (2.0 * h);
        if g > best.1 {
            best = (j, g);
        }
    }
    best
}

/// Subpixel offset (samples, within ±½) of the derivative peak at sample `j` of `v` (a
/// parabola through the central derivatives at `j − 1`, `j`, `j + 1`); `j ≥ 2`,
/// `j + 2 < v.len()`.
#[inline]
fn peak_offset(v: &[f64], j: usize, g: f64, sign: f64, h: f64) -> f64 {
    let gm = sign * (v[j] - v[j - 2]) / (2.0 * h);
    let gp = sign * (v[j + 2] - v[j]) / (2.0 * h);
    let den = gm - 2.0 * g + gp;
    if den < 0.0 {
        (0.5 * (gm - gp) / den).clamp(-0.5, 0.5)
    } else {
        0.0
    }
}

/// The bilinear profile of `n` samples from `p0` in steps of `d` (stepped incrementally),
/// reduced on the fly to [`derivative_peak`] of it: (index j, derivative, samples j−2 ..= j+2,
/// those outside the profile 0). The same numbers as sampling into a buffer first, without
/// the buffer; `None` if a sample is outside the image. A ray whose two ends lie inside the
/// image ([`GrayImage::segment_inside`]) is sampled without the per-sample border tests.
#[inline]
fn bilinear_peak<P: Pixel>(
    img: &GrayImage<P>,
    p0: (f64, f64),
    d: (f64, f64),
    n: usize,
    sign: f64,
    h: f64,
) -> Option<(usize, f64, [f64; 5])> {
    // The derivative sign·(v[j+1] − v[j−1])/(2h) is compared without the division when 2h is a
    // power of two (the detector's steps 0.5 and 1 px): the division is then an exact scaling,
    // so the numerators have the same first strict maximum, and the peak's derivative is the
    // same division of the same numerator.
    let exact_scale = {
        let c = 2.0 * h;
        c.is_normal() && c > 0.0 && c.to_bits() & ((1u64 << 52) - 1) == 0
    };
    match (img.segment_inside(p0, d, n), exact_scale) {
        (true, true) => {
            peak_of::<_, false>(|x, y| Some(img.sample_inside(x, y)), p0, d, n, sign, h)
        }
        (true, false) => {
            peak_of::<_, true>(|x, y| Some(img.sample_inside(x, y)), p0, d, n, sign, h)
        }
        (false, true) => peak_of::<_, false>(|x, y| img.sample(x, y), p0, d, n, sign, h),
        (false, false) => peak_of::<_, true>(|x, y| img.sample(x, y), p0, d, n, sign, h),
    }
}

/// [`bilinear_peak`] with the sampler `sample`; `DIVIDE`: the derivative of every sample is
/// divided by 2h before the comparison (else only the peak's, see there).
#[inline(always)]
fn peak_of<S: Fn(f64, f64) -> Option<f32>, const DIVIDE: bool>(
    sample: S,
    p0: (f64, f64),
    d: (f64, f64),
    n: usize,
    sign: f64,
    h: f64,
) -> Option<(usize, f64, [f64; 5])> {
    let (mut x, mut y) = p0;
    let (mut best_j, mut best_g) = (0usize, f64::NEG_INFINITY);
    let mut win = [0f64; 5];
    let mut pending = false;
    // The last three samples: v[k−3], v[k−2], v[k−1].
    let (mut p3, mut p2, mut p1) = (0f64, 0f64, 0f64);
    for k in 0..n {
        let v = f64::from(sample(x, y)?);
        x += d.0;
        y += d.1;
        if pending {
            win[4] = v;
            pending = false;
        }
        if k >= 2 {
            // Derivative at j = k − 1 (its numerator unless `DIVIDE`).
            let g = if DIVIDE {
                sign * (v - p2) / (2.0 * h)
            } else {
                sign * (v - p2)
            };
            if g > best_g {
                best_j = k - 1;
                best_g = g;
                win = [p3, p2, p1, v, 0.0];
                pending = true;
            }
        }
        p3 = p2;
        p2 = p1;
        p1 = v;
    }
    if !DIVIDE {
        best_g /= 2.0 * h;
    }
    Some((best_j, best_g, win))
}

/// Finds the subpixel edge along the ray `c + t·u`, t in [t0, t1], where the intensity
/// changes in the direction `sign` (+1: increasing outward). Returns t. The samples are
/// `h` px apart, stepped incrementally along the ray.
#[allow(clippy::too_many_arguments)]
fn edge_along_ray<P: Pixel>(
    img: &GrayImage<P>,
    c: (f64, f64),
    u: (f64, f64),
    t0: f64,
    t1: f64,
    sign: f64,
    min_grad: f64,
    sampling: RaySampling,
    h: f64,
    buf: &mut Vec<f64>,
) -> Option<f64> {
    let n = ceil_usize((t1 - t0) / h) + 3;
    if n < 5 {
        return None;
    }
    let (dx, dy) = (h * u.0, h * u.1);
    let (x0, y0) = (c.0 + (t0 - h) * u.0, c.1 + (t0 - h) * u.1);
    let scan = |buf: &mut Vec<f64>, cubic: bool| -> Option<()> {
        buf.clear();
        let (mut x, mut y) = (x0, y0);
        for _ in 0..n {
            let v = if cubic {
                img.sample_cubic(x, y)?
            } else {
                img.sample(x, y)?
            };
            buf.push(f64::from(v));
            x += dx;
            y += dy;
        }
        Some(())
    };
    let at = |j: usize, g: f64, off: f64| -> Option<f64> {
        (g >= min_grad).then_some(t0 - h + (j as f64 + off) * h)
    };
    let cubic_full = sampling == RaySampling::Bicubic;
    let (j, g, win) = bilinear_peak(img, (x0, y0), (dx, dy), n, sign, h)?;
    if sampling == RaySampling::Bicubic && j >= 3 && j + 3 < n {
        // Bicubic samples j−2 ..= j+2 first (v[1..=5]): derivatives at j−1 ..= j+1. When the
        // bicubic peak is at j (the bilinear one), its subpixel offset needs only these.
        let mut v = [0f64; 7];
        let cubic = |k: usize| -> Option<f64> {
            let s = (j + k - 3) as f64;
            Some(f64::from(img.sample_cubic(x0 + s * dx, y0 + s * dy)?))
        };
        for (k, vk) in v.iter_mut().enumerate().take(6).skip(1) {
            *vk = cubic(k)?;
        }
        let d = |k: usize| sign * (v[k + 1] - v[k - 1]) / (2.0 * h);
        let g3 = d(3);
        if g3 > d(2) && g3 >= d(4) {
            return at(j, g3, peak_offset(&v, 3, g3, sign, h));
        }
        // Otherwise samples j−3 and j+3 too: derivatives at j−2 ..= j+2, peak among
        // j−1 ..= j+1.
        v[0] = cubic(0)?;
        v[6] = cubic(6)?;
        let (k, gk) = derivative_peak(&v, sign, h);
        if (2..=4).contains(&k) {
            return at(j + k - 3, gk, peak_offset(&v, k, gk, sign, h));
        }
    } else if !cubic_full {
        if j < 2 || j + 2 >= n {
            return None;
        }
        return at(j, g, peak_offset(&win, 2, g, sign, h));
    }
    // The bicubic peak is not next to the bilinear one (or too close to an end): the whole
    // ray bicubically.
    scan(buf, true)?;
    let (j, g) = derivative_peak(buf, sign, h);
    if j < 2 || j + 2 >= n {
        return None;
    }
    at(j, g, peak_offset(buf, j, g, sign, h))
}

/// Edge points of an ellipse-shaped boundary: rays from `c` in the directions `A·(cos φ, sin φ)`
/// for `n` evenly spaced parameters φ = 2π·i/n (directions by an exact-enough rotation
/// recurrence instead of `n` sine/cosine calls), searching t·|A(cos φ, sin φ)| with t in
/// [lo, hi], with profile samples `h` px apart. `None` as soon as fewer than `min_frac · n`
/// rays can still succeed (the caller would reject the candidate anyway), which ends the
/// search early on non-dots.
#[allow(clippy::too_many_arguments)]
fn ray_edges<P: Pixel>(
    img: &GrayImage<P>,
    c: (f64, f64),
    a: &[[f64; 2]; 2],
    n: usize,
    lo: f64,
    hi: f64,
    sign: f64,
    min_grad: f64,
    sampling: RaySampling,
    h: f64,
    min_frac: f64,
) -> Option<Vec<(f64, f64)>> {
    let mut buf = Vec::with_capacity(64);
    let mut pts = Vec::with_capacity(n);
    let (ds, dc) = (TAU / n as f64).sin_cos();
    let (mut s, mut co) = (0.0f64, 1.0f64);
    let need = min_frac * n as f64;
    let mut failed = 0usize;
    for i in 0..n {
        if i > 0 {
            // Rotate by 2π/n; renormalise every 16 steps against drift.
            let (ns, nc) = (s * dc + co * ds, co * dc - s * ds);
            s = ns;
            co = nc;
            if i % 16 == 0 {
                let r = (s * s + co * co).sqrt();
                s /= r;
                co /= r;
            }
        }
        let dx = a[0][0] * co + a[0][1] * s;
        let dy = a[1][0] * co + a[1][1] * s;
        let len = (dx * dx + dy * dy).sqrt();
        let found = if len > 0.0 {
            let u = (dx / len, dy / len);
            edge_along_ray(
                img,
                c,
                u,
                lo * len,
                hi * len,
                sign,
                min_grad,
                sampling,
                h,
                &mut buf,
            )
            .map(|t| (c.0 + t * u.0, c.1 + t * u.1))
        } else {
            None
        };
        match found {
            Some(p) => pts.push(p),
            None => {
                failed += 1;
                if ((n - failed) as f64) < need {
                    return None;
                }
            }
        }
    }
    Some(pts)
}

/// Robust ellipse fit: direct fit, then gradient-weighted refits with rejection of points by
/// their Sampson distance (> 3 robust σ, at least 0.15 px).
fn robust_fit(pts: &[(f64, f64)]) -> Option<DotFit> {
    if pts.len() < 8 {
        return None;
    }
    let mut inl: Vec<(f64, f64)> = pts.to_vec();
    let mut w = vec![1.0; inl.len()];
    let mut conic = fit_ellipse_weighted(&inl, &w)?;
    // Buffers reused over the iterations: |Sampson distance| of every point, and their bit
    // patterns for the median (selection, not a sort). The distances have their sign bit
    // clear (`abs`), and for such values `f64::total_cmp` is the order of the bits as
    // integers, so the selected value is the same as selecting with `total_cmp`, bit for bit.
    let mut d: Vec<f64> = Vec::with_capacity(pts.len());
    let mut ad: Vec<u64> = Vec::with_capacity(pts.len());
    for _ in 0..4 {
        d.clear();
        d.extend(pts.iter().map(|p| sampson_distance(&conic, p.0, p.1).abs()));
        ad.clear();
        ad.extend(d.iter().map(|v| v.to_bits()));
        let mid = ad.len() / 2;
        let med = f64::from_bits(*ad.select_nth_unstable(mid).1);
        let thr = (3.0 * 1.4826 * med).max(0.15);
        inl.clear();
        inl.extend(
            pts.iter()
                .zip(&d)
                .filter(|(_, di)| **di <= thr)
                .map(|(p, _)| *p),
        );
        if inl.len() < 8 {
            return None;
        }
        let [a, b, c, dd, e, _] = conic;
        w.clear();
        w.extend(inl.iter().map(|p| {
            let gx = 2.0 * a * p.0 + b * p.1 + dd;
            let gy = b * p.0 + 2.0 * c * p.1 + e;
            1.0 / (gx * gx + gy * gy).max(1e-300)
        }));
        let sw: f64 = w.iter().sum();
        w.iter_mut().for_each(|v| *v *= inl.len() as f64 / sw);
        conic = fit_ellipse_weighted(&inl, &w)?;
    }
    let ellipse = conic_to_ellipse(&conic)?;
    let n = inl.len();
    let rms = (inl
        .iter()
        .map(|p| sampson_distance(&conic, p.0, p.1).powi(2))
        .sum::<f64>()
        / n as f64)
        .sqrt();
    Some(DotFit {
        ellipse,
        conic,
        rms,
        n,
    })
}

/// Scales a conic so that it is negative inside (at `centre`) and positive outside.
fn orient(q: [f64; 6], centre: (f64, f64)) -> [f64; 6] {
    let (x, y) = centre;
    let v = q[0] * x * x + q[1] * x * y + q[2] * y * y + q[3] * x + q[4] * y + q[5];
    if v > 0.0 {
        q.map(|c| -c)
    } else {
        q
    }
}

/// The `keep` decisions and Sobel gradients of the pixels that a first [`gradient_band`] pass
/// visited, for the second pass of [`fit_support_scaled_shifted`] over nearly the same band
/// (its conic moved by a fraction of a pixel): both are pure functions
/// of the pixel (`keep` is a pure predicate of the position, the same closure in both
/// passes), so the second pass reuses them instead of computing them again, with the same
/// values. Covers the first pass's box grown by [`BAND_CACHE_MARGIN_PX`]; pixels outside it
/// are computed as without the cache.
struct BandCache {
    x0: usize,
    y0: usize,
    w: usize,
    h: usize,
    /// Per pixel of the box: 0 not yet visited, 1 `keep` false, k ≥ 2 gradient `grad[k − 2]`.
    slot: Vec<u32>,
    grad: Vec<(f64, f64)>,
}

/// Margin (px) of [`BandCache`]'s box around the first pass's box, for the second pass's
/// conic, which moves by a shift and a scale of the first's (a larger move only makes the
/// pixels beyond the box uncached: they are computed directly, with the same values).
const BAND_CACHE_MARGIN_PX: usize = 2;

impl BandCache {
    /// The cache for the passes of [`gradient_band`] around `e` with half-width `band` (px),
    /// in an image of `w` × `h` pixels.
    fn new(e: &Ellipse, band: f64, w: usize, h: usize) -> Self {
        let (x0, y0, x1, y1) = band_box(e, band, w, h);
        let m = BAND_CACHE_MARGIN_PX;
        let (x0, y0) = (x0.saturating_sub(m).max(1), y0.saturating_sub(m).max(1));
        let (x1, y1) = (
            (x1 + m).min(w.saturating_sub(2)),
            (y1 + m).min(h.saturating_sub(2)),
        );
        let (bw, bh) = (x1.saturating_sub(x0) + 1, y1.saturating_sub(y0) + 1);
        // A box that cannot be cached (empty or absurdly large) is a zero-size one: every
        // pixel is then outside it and computed directly.
        let (bw, bh) = if x1 < x0 || y1 < y0 || bw.saturating_mul(bh) > 1 << 22 {
            (0, 0)
        } else {
            (bw, bh)
        };
        Self {
            x0,
            y0,
            w: bw,
            h: bh,
            slot: vec![0; bw * bh],
            grad: Vec::new(),
        }
    }

    /// The index of pixel (x, y) in the box, `None` outside it.
    #[inline]
    fn cell(&self, x: usize, y: usize) -> Option<usize> {
        let (dx, dy) = (x.wrapping_sub(self.x0), y.wrapping_sub(self.y0));
        (dx < self.w && dy < self.h).then(|| dy * self.w + dx)
    }
}

/// The pixel box `gradient_band` scans around `e` with half-width `band`: (x0, y0, x1, y1),
/// inclusive, kept off the image's outermost rows and columns (the Sobel support).
fn band_box(e: &Ellipse, band: f64, w: usize, h: usize) -> (usize, usize, usize, usize) {
    let reach = e.semi_major_px + band + 1.0;
    let x0 = ((e.cx - reach).floor().max(1.0)) as usize;
    let y0 = ((e.cy - reach).floor().max(1.0)) as usize;
    let x1 = ((e.cx + reach).ceil() as usize).min(w.saturating_sub(2));
    let y1 = ((e.cy + reach).ceil() as usize).min(h.saturating_sub(2));
    (x0, y0, x1, y1)
}

/// The Sobel gradient (gx, gy) at pixel (x, y) (not on the image's outermost rows and
/// columns), grey levels per px.
#[inline(always)]
fn sobel<P: Pixel>(img: &GrayImage<P>, x: usize, y: usize) -> (f64, f64) {
    let w = img.width();
    let i = y * w + x;
    let d = |j: usize| img.at(j);
    let gx = f64::from(
        (d(i - w + 1) + 2.0 * d(i + 1) + d(i + w + 1))
            - (d(i - w - 1) + 2.0 * d(i - 1) + d(i + w - 1)),
    ) / 8.0;
    let gy = f64::from(
        (d(i + w - 1) + 2.0 * d(i + w) + d(i + w + 1))
            - (d(i - w - 1) + 2.0 * d(i - w) + d(i - w + 1)),
    ) / 8.0;
    (gx, gy)
}

/// Pixels within `band` px (Sampson distance) of the conic `guess` whose Sobel gradient points
/// along the outward normal (`sign` = +1: intensity increasing outward) within ~35°, and that
/// pass `keep(x, y)`: (x, y, gx, gy) for [`fit_dual_conic`]. `keep` is a pure predicate of the
/// position, tested before the Sobel gradient (the same pixels as after it; the ring support's
/// sector test drops most of its band there, see [`FilledSectors`]). `cache`, if any, holds
/// the `keep` decisions and gradients of earlier passes with the same `keep` ([`BandCache`]).
fn gradient_band<P: Pixel>(
    img: &GrayImage<P>,
    guess: &[f64; 6],
    e: &Ellipse,
    band: f64,
    sign: f64,
    keep: &impl Fn(f64, f64) -> bool,
    mut cache: Option<&mut BandCache>,
) -> Vec<(f64, f64, f64, f64)> {
    let w = img.width();
    let (x0, y0, x1, y1) = band_box(e, band, w, img.height());
    let mut out = Vec::new();
    let [a, b, c, dd, ee, ff] = *guess;
    let band2 = band * band;
    let mut spans = [(0usize, 0usize); 2];
    for y in y0..=y1 {
        let yf = y as f64;
        let nspans = band_row_spans(guess, yf, band, x0, x1, &mut spans);
        for x in spans[..nspans].iter().flat_map(|&(s, e)| s..=e) {
            let xf = x as f64;
            // |Sampson distance| = |v| / |∇v| ≤ band, without the root and the division.
            let v = a * xf * xf + b * xf * yf + c * yf * yf + dd * xf + ee * yf + ff;
            let vx = 2.0 * a * xf + b * yf + dd;
            let vy = b * xf + 2.0 * c * yf + ee;
            if !(v * v <= band2 * (vx * vx + vy * vy)) {
                continue;
            }
            let cell = cache
                .as_deref_mut()
                .and_then(|c| c.cell(x, y).map(|k| (c, k)));
            let (gx, gy) = match cell {
                Some((c, k)) => match c.slot[k] {
                    0 => {
                        if !keep(xf, yf) {
                            c.slot[k] = 1;
                            continue;
                        }
                        let g = sobel(img, x, y);
                        c.grad.push(g);
                        c.slot[k] = u32::try_from(c.grad.len() + 1).unwrap_or(0);
                        g
                    }
                    1 => continue,
                    s => c.grad[s as usize - 2],
                },
                None => {
                    if !keep(xf, yf) {
                        continue;
                    }
                    sobel(img, x, y)
                }
            };
            let (nx, ny) = (vx, vy);
            let gn = (gx * gx + gy * gy).sqrt();
            let nn = (nx * nx + ny * ny).sqrt();
            if gn == 0.0 || nn == 0.0 {
                continue;
            }
            let cosang = sign * (gx * nx + gy * ny) / (gn * nn);
            if cosang < 0.8 {
                continue;
            }
            out.push((xf, yf, gx, gy));
        }
    }
    out
}

/// The columns of row `y` in `x0..=x1` that can pass `gradient_band`'s band test
/// |v| ≤ band·|∇v| of the conic `q`: at most two inclusive spans written to `spans`, their
/// number returned. A superset (the caller applies the exact test): along the row |∇v| is at
/// most its larger value at the two ends (|∇v| is convex in x), so the test implies
/// |v| ≤ T = band · that bound, and v is a quadratic in x whose level sets ±T are solved for,
/// with a one-pixel margin against rounding; the whole row when the quadratic is degenerate.
fn band_row_spans(
    q: &[f64; 6],
    y: f64,
    band: f64,
    x0: usize,
    x1: usize,
    spans: &mut [(usize, usize); 2],
) -> usize {
    let [a, b, c, d, e, f] = *q;
    let grad = |x: f64| {
        let vx = 2.0 * a * x + b * y + d;
        let vy = b * x + 2.0 * c * y + e;
        (vx * vx + vy * vy).sqrt()
    };
    let t = band * grad(x0 as f64).max(grad(x1 as f64));
    // v(x) = a x² + bb x + cc along the row, oriented so that its x² coefficient is positive.
    let s = if a < 0.0 { -1.0 } else { 1.0 };
    let (qa, qb, qc) = (s * a, s * (b * y + d), s * (c * y * y + e * y + f));
    let whole = |spans: &mut [(usize, usize); 2]| {
        spans[0] = (x0, x1);
        1
    };
    // Roots good to ≪ 1 px need qa not tiny against qb (|qb / qa| ≲ 2 · the conic's centre
    // coordinate for an ellipse in pixel coordinates).
    if !(qa > 1e-6 * qb.abs() && t.is_finite() && qc.is_finite()) {
        return whole(spans);
    }
    // Roots of qa x² + qb x + (qc − level); a discriminant within rounding of 0 counts as 0
    // (the tangent row keeps its vertex ± the margin).
    let roots = |level: f64| -> Option<(f64, f64)> {
        let disc = qb * qb - 4.0 * qa * (qc - level);
        (disc >= -1e-12 * qb * qb).then(|| {
            let r = disc.max(0.0).sqrt();
            ((-qb - r) / (2.0 * qa), (-qb + r) / (2.0 * qa))
        })
    };
    // {v ≤ T} = [r1, r2]; {v ≥ −T} = outside (q1, q2).
    let Some((r1, r2)) = roots(t) else {
        return 0;
    };
    let (lo, hi) = (x0 as f64, x1 as f64);
    let mut n = 0;
    let mut push = |from: f64, to: f64| {
        let (from, to) = ((from - 1.0).max(lo), (to + 1.0).min(hi));
        if from <= to {
            let mut start = from.floor() as usize;
            if n > 0 {
                start = start.max(spans[n - 1].1 + 1);
            }
            let end = to.ceil() as usize;
            if start <= end {
                spans[n] = (start, end);
                n += 1;
            }
        }
    };
    match roots(-t) {
        Some((q1, q2)) if q2 - q1 > 2.0 => {
            push(r1, q1);
            push(q2, r2);
        }
        _ => push(r1, r2),
    }
    n
}

#[cfg(test)]
mod speed_tests {
    //! The shortcuts of the ray search and the gradient band (detspeed10) against the plain
    //! computations they replace.
    use super::{
        band_row_spans, bilinear_peak, circular_sum, derivative_peak, fast_atan2, gradient_band,
        grid_score, orient, BandCache, FilledSectors, FAST_ATAN2_MAX_ERR_RAD,
    };
    use crate::detect::ellipse::Ellipse;
    use crate::detect::image::GrayImage;
    use crate::detect::test_rng::Lcg;

    /// A `gradient_band` pass with a [`BandCache`], first and second (reusing the first
    /// pass's `keep` decisions and Sobel gradients), returns exactly what it returns without
    /// one (computing everything): 200 random dots (1.5–40 px, both polarities, near the border
    /// too) on a noisy rendered image, a sector-like `keep`, the second conic moved by up to
    /// 3 px and scaled by 0.8–1.25 (beyond the cache's box, too).
    #[test]
    fn gradient_band_with_the_first_pass_cache_equals_a_fresh_pass() {
        let mut rng = Lcg(13);
        let (w, h) = (260usize, 200usize);
        let mut reused = 0usize;
        for k in 0..200 {
            let r = 1.5 + 38.5 * rng.next();
            let e = Ellipse {
                cx: -10.0 + (w as f64 + 20.0) * rng.next(),
                cy: -10.0 + (h as f64 + 20.0) * rng.next(),
                semi_major_px: r,
                semi_minor_px: r * (0.3 + 0.7 * rng.next()),
                angle_rad: std::f64::consts::PI * rng.next(),
            };
            let dark = k % 2 == 0;
            let q = e.conic();
            let data: Vec<u8> = (0..w * h)
                .map(|i| {
                    let (x, y) = ((i % w) as f64, (i / w) as f64);
                    let v = q[0] * x * x + q[1] * x * y + q[2] * y * y + q[3] * x + q[4] * y + q[5];
                    let inside = 1.0 / (1.0 + (v / (r * 0.3)).exp());
                    let (fg, bg) = if dark { (40.0, 200.0) } else { (210.0, 50.0) };
                    (bg + (fg - bg) * inside + 12.0 * rng.next()) as u8
                })
                .collect();
            let img = GrayImage::new(w, h, data).unwrap();
            let sign = if dark { 1.0 } else { -1.0 };
            let (cx, cy) = (e.cx, e.cy);
            let keep = |x: f64, y: f64| ((y - cy).atan2(x - cx) * 3.0).sin() > -0.3;
            let band = (0.5 + 3.0 * rng.next()).min(0.8 * e.semi_minor_px);
            let mut cache = BandCache::new(&e, band, w, h);
            let first = gradient_band(
                &img,
                &orient(q, (cx, cy)),
                &e,
                band,
                sign,
                &keep,
                Some(&mut cache),
            );
            let first_fresh =
                gradient_band(&img, &orient(q, (cx, cy)), &e, band, sign, &keep, None);
            assert_eq!(bits(&first), bits(&first_fresh), "case {k}: first pass");
            let s = 0.8 + 0.45 * rng.next();
            let e2 = Ellipse {
                cx: cx + 6.0 * (rng.next() - 0.5),
                cy: cy + 6.0 * (rng.next() - 0.5),
                semi_major_px: e.semi_major_px * s,
                semi_minor_px: e.semi_minor_px * s,
                ..e
            };
            let q2 = orient(e2.conic(), (e2.cx, e2.cy));
            let cached = cache.grad.len();
            let second = gradient_band(&img, &q2, &e2, band, sign, &keep, Some(&mut cache));
            let second_fresh = gradient_band(&img, &q2, &e2, band, sign, &keep, None);
            assert_eq!(bits(&second), bits(&second_fresh), "case {k}: second pass");
            if cached > 0 && !second.is_empty() {
                reused += 1;
            }
        }
        assert!(reused > 100, "only {reused} cases reused a cache");
    }

    fn bits(v: &[(f64, f64, f64, f64)]) -> Vec<[u64; 4]> {
        v.iter()
            .map(|p| [p.0.to_bits(), p.1.to_bits(), p.2.to_bits(), p.3.to_bits()])
            .collect()
    }

    /// The median selection of `robust_fit` on the distances' bit patterns picks the same
    /// value as selecting with `f64::total_cmp` (non-negative values, ties, zeros, ∞ and NaN
    /// of cleared sign, as `abs` leaves them).
    #[test]
    fn selection_on_bits_equals_total_cmp_selection_for_cleared_signs() {
        let mut rng = Lcg(17);
        for k in 0..3000 {
            let n = 1 + k % 90;
            let v: Vec<f64> = (0..n)
                .map(|i| {
                    let x = match (k + i) % 9 {
                        0 => (rng.next() * 3.0).floor(),
                        1 => -0.0,
                        2 if k % 40 == 0 => f64::NAN,
                        3 if k % 30 == 0 => f64::INFINITY,
                        4 => 1e-300 * rng.next(),
                        _ => 5.0 * rng.next() - 2.0,
                    };
                    x.abs()
                })
                .collect();
            let mid = n / 2;
            let mut a = v.clone();
            let want = *a.select_nth_unstable_by(mid, f64::total_cmp).1;
            let mut b: Vec<u64> = v.iter().map(|x| x.to_bits()).collect();
            let got = f64::from_bits(*b.select_nth_unstable(mid).1);
            assert_eq!(got.to_bits(), want.to_bits(), "case {k}");
        }
    }

    #[test]
    fn band_row_spans_cover_every_pixel_of_the_band_once() {
        let mut rng = Lcg(7);
        let (w, h) = (4000usize, 3000usize);
        for case in 0..300 {
            let r = 1.5 + 90.0 * rng.next() * rng.next();
            let e = Ellipse {
                cx: 100.0 + (w as f64 - 200.0) * rng.next(),
                cy: 100.0 + (h as f64 - 200.0) * rng.next(),
                semi_major_px: r,
                semi_minor_px: r * (0.25 + 0.75 * rng.next()),
                angle_rad: 6.3 * rng.next(),
            };
            // Both orientations and an arbitrary scale of the conic.
            let scale = if case % 2 == 0 { 1.0 } else { -3.7e-4 };
            let q = e.conic().map(|c| c * scale);
            let band = 0.5 + 6.0 * rng.next();
            let [a, b, c, dd, ee, ff] = q;
            let reach = e.semi_major_px + band + 1.0;
            let x0 = ((e.cx - reach).floor().max(1.0)) as usize;
            let x1 = ((e.cx + reach).ceil() as usize).min(w - 2);
            let y0 = ((e.cy - reach).floor().max(1.0)) as usize;
            let y1 = ((e.cy + reach).ceil() as usize).min(h - 2);
            let mut spans = [(0usize, 0usize); 2];
            for y in y0..=y1 {
                let yf = y as f64;
                let n = band_row_spans(&q, yf, band, x0, x1, &mut spans);
                let listed: Vec<usize> = spans[..n].iter().flat_map(|&(s, e)| s..=e).collect();
                assert!(
                    listed.windows(2).all(|p| p[0] < p[1]),
                    "case {case}: spans overlap"
                );
                assert!(listed.iter().all(|&x| (x0..=x1).contains(&x)));
                for x in x0..=x1 {
                    let xf = x as f64;
                    let v = a * xf * xf + b * xf * yf + c * yf * yf + dd * xf + ee * yf + ff;
                    let vx = 2.0 * a * xf + b * yf + dd;
                    let vy = b * xf + 2.0 * c * yf + ee;
                    if v * v <= band * band * (vx * vx + vy * vy) {
                        assert!(
                            listed.binary_search(&x).is_ok(),
                            "case {case}: pixel ({x}, {y}) of the band not in the spans"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn fast_atan2_is_within_its_bound() {
        let mut worst = 0f64;
        let n = 400_000;
        for k in 0..=n {
            let t = -std::f64::consts::PI + std::f64::consts::TAU * k as f64 / n as f64;
            for r in [1e-3, 1.0, 37.5] {
                let (y, x) = (r * t.sin(), r * t.cos());
                let mut d = (fast_atan2(y, x) - y.atan2(x)).abs();
                // ±π are the same direction.
                d = d.min((d - std::f64::consts::TAU).abs());
                worst = worst.max(d);
            }
        }
        assert!(worst <= FAST_ATAN2_MAX_ERR_RAD, "worst error {worst:e} rad");
        assert_eq!(fast_atan2(0.0, 0.0), 0.0);
    }

    #[test]
    fn filled_sector_test_equals_the_exact_atan2_test() {
        let mut rng = Lcg(5);
        let mut kept = 0usize;
        let mut total = 0usize;
        for case in 0..200 {
            let nbits = [12usize, 14, 16, 20][case % 4];
            let code = (rng.next() * f64::from(1u32 << nbits)) as u32;
            let r = 3.0 + 60.0 * rng.next();
            let e = Ellipse {
                cx: 500.0 * rng.next(),
                cy: 400.0 * rng.next(),
                semi_major_px: r,
                semi_minor_px: r * (0.25 + 0.75 * rng.next()),
                angle_rad: 6.3 * rng.next(),
            };
            let a = e.affine();
            let phase = 7.0 * rng.next() - 0.5;
            let fs = FilledSectors::new((e.cx, e.cy), &a, code, nbits, phase);
            // Random points about the ring, and points right at the decision angles.
            for k in 0..4000 {
                let (x, y) = if k % 2 == 0 {
                    let rho = 3.5 * r * rng.next();
                    let t = 6.3 * rng.next();
                    (e.cx + rho * t.cos(), e.cy + rho * t.sin())
                } else {
                    let s = (rng.next() * nbits as f64) as usize;
                    let f = [0.2, 0.8, 0.0, 1.0][k / 2 % 4] + 2e-3 * (rng.next() - 0.5);
                    let phi = phase + (s as f64 + f) * std::f64::consts::TAU / nbits as f64;
                    let rho = 0.5 + 3.0 * rng.next();
                    let (ux, uy) = (rho * phi.cos(), -rho * phi.sin());
                    (
                        e.cx + a[0][0] * ux + a[0][1] * uy,
                        e.cy + a[1][0] * ux + a[1][1] * uy,
                    )
                };
                let want = fs.keep_exact(x, y);
                assert_eq!(fs.keep(x, y), want, "case {case} point ({x}, {y})");
                kept += usize::from(want);
                total += 1;
            }
        }
        // Both outcomes occur.
        assert!(
            kept > total / 10 && kept < total * 9 / 10,
            "{kept} of {total}"
        );
    }

    #[test]
    fn grid_score_equals_the_per_index_modulo_sum() {
        // The sum before detspeed12: every index reduced modulo the profile length.
        fn reference(qm: &[f64], n: usize, phase: f64) -> f64 {
            let m = qm.len() as i64;
            let width = qm.len() as f64 / n as f64;
            (0..n)
                .map(|s| {
                    let lo = (phase + s as f64 * width - 0.5).ceil() as i64;
                    let hi = (phase + (s + 1) as f64 * width - 0.5).ceil() as i64;
                    let sum: f64 = (lo..hi).map(|j| qm[j.rem_euclid(m) as usize]).sum();
                    (sum / (hi - lo).max(1) as f64 - 0.5).abs()
                })
                .sum()
        }
        let mut rng = Lcg(3);
        for case in 0..400 {
            let bits = [12usize, 14, 16, 20][case % 4];
            let qm: Vec<f64> = (0..bits * 12)
                .map(|_| {
                    if rng.next() < 0.02 {
                        -0.0
                    } else {
                        1.4 * rng.next() - 0.2
                    }
                })
                .collect();
            for n in [12usize, 14, 16, 20, 7] {
                let width = qm.len() as f64 / n as f64;
                for phase in [
                    0.0,
                    width * rng.next(),
                    12.0 * rng.next(),
                    width - 1e-9,
                    11.0,
                ] {
                    assert_eq!(
                        grid_score(&qm, n, phase).to_bits(),
                        reference(&qm, n, phase).to_bits(),
                        "case {case} n {n} phase {phase}"
                    );
                }
            }
        }
        // Ranges before, across and after the wrap, longer than a turn, empty.
        let v: Vec<f64> = (0..10).map(|_| rng.next()).collect();
        for (lo, hi) in [
            (-3i64, 4i64),
            (7, 13),
            (0, 10),
            (-12, 5),
            (4, 4),
            (5, 2),
            (9, 31),
        ] {
            let want: f64 = (lo..hi).map(|j| v[j.rem_euclid(10) as usize]).sum();
            assert_eq!(
                circular_sum(&v, lo, hi).to_bits(),
                want.to_bits(),
                "{lo}..{hi}"
            );
        }
    }

    #[test]
    fn rounding_helpers_equal_the_std_functions() {
        let mut rng = Lcg(9);
        let mut xs: Vec<f64> = vec![
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.0,
            -1.0,
            12.0,
            -12.0,
            24.0,
            -24.0,
            11.999999999999998,
            -24.000000000000004,
            4_503_599_627_370_496.0,
            -4_503_599_627_370_496.0,
            9.3e18,
            -9.3e18,
            1e300,
            -1e300,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            f64::MIN_POSITIVE,
            -f64::MIN_POSITIVE,
        ];
        for n in [14.0f64, 16.0, 20.0] {
            xs.extend([n, -n, 2.0 * n, -2.0 * n, 3.0 * n, -3.0 * n]);
        }
        for k in 0..200_000 {
            let scale = [1.0, 12.0, 40.0, 1e6, 1e17][k % 5];
            let x = (2.0 * rng.next() - 1.0) * scale;
            xs.push(x);
            xs.push(x.round());
            xs.push(x.round() + 0.5);
        }
        for &x in &xs {
            assert_eq!(super::ceil_i64(x), x.ceil() as i64, "ceil_i64({x})");
            assert_eq!(super::ceil_usize(x), x.ceil() as usize, "ceil_usize({x})");
            assert_eq!(
                super::floor_exact(x).to_bits(),
                x.floor().to_bits(),
                "floor({x})"
            );
            for n in [12.0, 14.0, 16.0, 20.0, 1.0] {
                assert_eq!(
                    super::rem_euclid_near(x, n).to_bits(),
                    x.rem_euclid(n).to_bits(),
                    "rem_euclid({x}, {n})"
                );
            }
        }
    }

    #[test]
    fn median_by_selection_equals_the_sorted_median() {
        let mut rng = Lcg(5);
        for k in 0..3000 {
            let n = k % 70;
            let v: Vec<f64> = (0..n)
                .map(|i| match (k + i) % 7 {
                    // Ties, signed zeros and a NaN now and then.
                    0 => (rng.next() * 4.0).floor(),
                    1 => -0.0,
                    2 if k % 50 == 0 => f64::NAN,
                    _ => 255.0 * rng.next() - 20.0,
                })
                .collect();
            let mut sorted = v.clone();
            sorted.sort_by(f64::total_cmp);
            let want = if n == 0 {
                f64::NAN
            } else if n % 2 == 1 {
                sorted[n / 2]
            } else {
                0.5 * (sorted[n / 2 - 1] + sorted[n / 2])
            };
            let got = super::median(&mut v.clone());
            assert_eq!(got.to_bits(), want.to_bits(), "case {k}: {v:?}");
        }
    }

    #[test]
    fn bilinear_peak_equals_the_buffered_profile() {
        let (w, h) = (64usize, 48usize);
        let mut rng = Lcg(11);
        let data: Vec<u8> = (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as f64, (i / w) as f64);
                let r = ((x - 30.0).powi(2) + (y - 22.0).powi(2)).sqrt();
                (if r < 12.0 { 40.0 } else { 200.0 } + 20.0 * rng.next()) as u8
            })
            .collect();
        let img = GrayImage::new(w, h, data).unwrap();
        for k in 0..600 {
            let phi = 0.1 + k as f64 * 0.37;
            let (ux, uy) = (phi.cos(), phi.sin());
            let p0 = (
                30.0 + 2.0 * rng.next() + 3.0 * ux,
                22.0 + 2.0 * rng.next() + 3.0 * uy,
            );
            // Steps of 0.5 and 1 px (the detector's: the comparison without the division)
            // and 0.3 px (with it).
            let step = [0.5, 1.0, 0.3][k % 3];
            let d = (step * ux, step * uy);
            let n = 5 + (k % 40);
            let sign = if k % 2 == 0 { -1.0 } else { 1.0 };
            // The reference: the whole profile into a buffer, then its derivative peak.
            let mut buf = Vec::new();
            let (mut x, mut y) = p0;
            let mut inside = true;
            for _ in 0..n {
                match img.sample(x, y) {
                    Some(v) => buf.push(f64::from(v)),
                    None => inside = false,
                }
                x += d.0;
                y += d.1;
            }
            let got = bilinear_peak(&img, p0, d, n, sign, step);
            if !inside {
                assert!(got.is_none(), "ray {k} leaves the image");
                continue;
            }
            let (j, g, win) = got.unwrap();
            let (jr, gr) = derivative_peak(&buf, sign, step);
            assert_eq!((j, g.to_bits()), (jr, gr.to_bits()), "ray {k}");
            for (i, wv) in win.iter().enumerate() {
                let idx = j as isize + i as isize - 2;
                if idx >= 0 && (idx as usize) < n {
                    assert_eq!(
                        wv.to_bits(),
                        buf[idx as usize].to_bits(),
                        "ray {k} sample {idx}"
                    );
                }
            }
        }
    }
}

/// Refines an ellipse with the gradient dual-conic fit (two passes); `None` if the fit fails or
/// moves implausibly far from `e`.
fn refine_dual<P: Pixel>(
    img: &GrayImage<P>,
    e: &Ellipse,
    band: f64,
    sign: f64,
    keep: &impl Fn(f64, f64) -> bool,
) -> Option<([f64; 6], Ellipse, usize)> {
    let mut cur = *e;
    let mut q = cur.conic();
    let mut n = 0;
    // No `BandCache` here: the band of a dot is narrow and its gradients cheap, and the
    // cache's bookkeeping cost more than it saved (BENCHMARKS.md "Per-candidate cost").
    for _ in 0..2 {
        let samples = gradient_band(img, &q, &cur, band, sign, keep, None);
        n = samples.len();
        if n < 12 {
            return None;
        }
        let fitted = fit_dual_conic(&samples, (cur.cx, cur.cy), cur.semi_major_px)?;
        let ne = conic_to_ellipse(&fitted)?;
        let moved = ((ne.cx - e.cx).powi(2) + (ne.cy - e.cy).powi(2)).sqrt();
        if moved > 0.1 * e.semi_major_px + 0.5
            || (ne.semi_major_px / e.semi_major_px - 1.0).abs() > 0.15
            || (ne.semi_minor_px / e.semi_minor_px - 1.0).abs() > 0.15
        {
            return None;
        }
        q = orient(fitted, (ne.cx, ne.cy));
        cur = ne;
    }
    Some((q, cur, n))
}

/// Fits the outer ring boundary as the dot ellipse `e` scaled by `k·s` about a shifted centre
/// `c + t`, from image gradients: each band pixel `p` with outward unit gradient `n` gives the
/// tangent line `n·x = n·p`, and for an ellipse with shape `S = A Aᵀ` the tangent with normal
/// `n` satisfies `n·x = n·(c + t) + s·√(nᵀ S n)` (support function). The residual is linear in
/// (t, s): weighted least squares with weights |g|², two passes re-selecting the band.
/// To first order in the perspective, the image of a concentric circle has the dot ellipse's
/// shape and only its centre moves, so this constrained fit stays well-posed on the partial
/// arcs of the filled sectors. Returns the fitted ellipse, the pixel count, and the standard
/// error of the shift (px), the residual σ floored at 0.05 px so that poorly spread arcs (e.g.
/// two opposite sectors) show as poorly determined.
fn fit_support_scaled_shifted<P: Pixel>(
    img: &GrayImage<P>,
    e: &Ellipse,
    k: f64,
    band_units: f64,
    sign: f64,
    keep: &impl Fn(f64, f64) -> bool,
) -> Option<(Ellipse, usize, f64, f64)> {
    let mut cur = Ellipse {
        semi_major_px: e.semi_major_px * k,
        semi_minor_px: e.semi_minor_px * k,
        ..*e
    };
    let band = band_units * e.semi_minor_px;
    let mut result = None;
    let mut cache = BandCache::new(&cur, band, img.width(), img.height());
    for _ in 0..2 {
        let q = orient(cur.conic(), (cur.cx, cur.cy));
        let px = gradient_band(img, &q, &cur, band, sign, keep, Some(&mut cache));
        if px.len() < 12 {
            return None;
        }
        let am = cur.affine();
        // The normal equations' lower triangle only (the Cholesky factorisation reads no
        // other entry): each entry the same sum of the same products `(g²·jᵢ)·jₖ` as the
        // full outer product's, so the solution is the same, bit for bit.
        let mut tri = [0.0f64; 6];
        let mut atb = [0.0f64; 3];
        let mut rows = Vec::with_capacity(px.len());
        for &(x, y, gx, gy) in &px {
            let g2 = gx * gx + gy * gy;
            let gn = g2.sqrt();
            let (nx, ny) = (sign * gx / gn, sign * gy / gn);
            // √(nᵀ A Aᵀ n) = |Aᵀ n|.
            let hx = am[0][0] * nx + am[1][0] * ny;
            let hy = am[0][1] * nx + am[1][1] * ny;
            let h0 = (hx * hx + hy * hy).sqrt();
            // n·p − n·c = n·t + s·h0
            let rhs = nx * (x - cur.cx) + ny * (y - cur.cy);
            accumulate_lower(&mut tri, &mut atb, &[nx, ny, h0], g2, rhs);
            rows.push((nalgebra::Vector3::new(nx, ny, h0), rhs, g2));
        }
        let chol = symmetric_from_lower::<3, 6>(&tri).cholesky()?;
        let sol = chol.solve(&nalgebra::Vector3::from_column_slice(&atb));
        let sw: f64 = rows.iter().map(|r| r.2).sum();
        let rss: f64 = rows
            .iter()
            .map(|(j, rhs, w)| w * (rhs - j.dot(&sol)).powi(2))
            .sum();
        let s2 = (rss / sw).max(0.02 * 0.02);
        let cov = chol.inverse() * (sw / rows.len() as f64);
        // Conditioning of the shift: eigenvalue ratio of its 2 × 2 covariance block.
        let (cxx, cxy, cyy) = (cov[(0, 0)], cov[(0, 1)], cov[(1, 1)]);
        let disc = ((cxx - cyy).powi(2) + 4.0 * cxy * cxy).sqrt();
        let cond = (0.5 * (cxx + cyy - disc)) / (0.5 * (cxx + cyy + disc));
        let sigma_t = (s2 * (cxx + cyy)).sqrt();
        if !(sol[2] > 0.7 && sol[2] < 1.4) {
            return None;
        }
        cur = Ellipse {
            cx: cur.cx + sol[0],
            cy: cur.cy + sol[1],
            semi_major_px: cur.semi_major_px * sol[2],
            semi_minor_px: cur.semi_minor_px * sol[2],
            angle_rad: cur.angle_rad,
        };
        result = Some((cur, px.len(), sigma_t, cond));
    }
    result
}

/// [`refine_dot_intensity`] on a window that stays inside the gap between the dot and its code
/// ring (`gap_units` = gap width in dot radii).
fn refine_dot_in_gap<P: Pixel>(
    img: &GrayImage<P>,
    e: &Ellipse,
    bg: f64,
    fg: f64,
    gap_units: f64,
) -> Option<IntensityFit> {
    let pixel = |col: i64, row: i64| -> Option<f64> {
        let (c, r) = (usize::try_from(col).ok()?, usize::try_from(row).ok()?);
        img.get(c, r).map(f64::from)
    };
    let win = RefineWindow {
        q_max: 1.0 + 0.45 * gap_units,
        inner_band_px: 4.5,
        outer_band_px: 5.0,
    };
    refine_dot_intensity(&pixel, e, bg, fg, win)
}

/// How far (px) a filled sector's radial midpoint may stray from the others': a fixed part
/// for sampling, blur and noise plus a part proportional to the dot radius (measured on the
/// simulator scenes of seeds 1 and 11, BENCHMARKS.md "Detection accuracy": correctly read,
/// fully visible targets stray by ≤ 0.87 of `0.7 + 0.115 r` up to 70°, seed 11's two partly
/// hidden targets that read as another id by 1.13 and 1.49 times it), or, when larger, the
/// perspective: the image of a circle of radius k·r is centred (k² − 1) times the dot's
/// eccentricity away from the dot ellipse's centre, so at close range the ring's edges move
/// by up to the mean of (k² − 1) over the ring's two circles times the dot's eccentricity
/// bound `ecc_bound_px` ([`eccentricity_bound_px`]) on opposite sides of the target.
fn ring_mid_tolerance_px(radius_px: f64, ecc_bound_px: f64, ri: f64, ro: f64) -> f64 {
    let perspective = 0.5 * ((ri * ri - 1.0) + (ro * ro - 1.0)) * ecc_bound_px;
    (0.7 + 0.115 * radius_px).max(0.7 + 0.06 * radius_px + perspective)
}

/// Checks that the dark parts of the ring are the printed sectors of `code`, by the radial
/// profile of every filled sector: a printed sector is dark exactly from the ring's inner
/// circle (`ri` dot radii) to its outer circle (`ro`), the same on every sector. An occluding
/// edge (a nearer print's white carrier hiding most of a filled sector, white on white) or a
/// foreign dark shape in the ring (a sector of a neighbouring print's ring seen through the
/// hidden part, a plate's corner) makes a sector that starts or ends elsewhere: a ring that
/// reads as another valid code through an occlusion shows up here (issue 4: reject partial
/// occlusion, never guess).
///
/// Rays from the dot centre `c` (dot ellipse `a`, print angles counter-clockwise) through the
/// filled sectors at 0.3, 0.5 and 0.7 of their width (sectors start at sample position
/// `phase` of `m` samples around the circle) are sampled every 0.5 px from the middle of the
/// gap to `rho_out` (the quiet-zone circle); `norm` maps an image value to 0 = dot colour,
/// 1 = background. The first dark span of each ray (dark: below 0.35, bright again: above
/// 0.65, each edge placed at its 0.5 crossing; a span still dark at `rho_out` ends there)
/// gives the sector's radial midpoint. Returns the largest distance (px, along the ray) of a
/// midpoint from the median midpoint, in units of [`ring_mid_tolerance_px`] (infinite when a
/// ray starts dark or has no dark span, or when the median midpoint is more than 0.2 dot
/// radii from the ring's); `None` if a ray leaves the image.
#[allow(clippy::too_many_arguments)]
fn ring_sector_mismatch<P: Pixel>(
    img: &GrayImage<P>,
    c: (f64, f64),
    a: &[[f64; 2]; 2],
    radius_px: f64,
    ecc_bound_px: f64,
    code: u32,
    nbits: usize,
    m: usize,
    phase: f64,
    ri: f64,
    ro: f64,
    rho_out: f64,
    norm: &dyn Fn(f64) -> f64,
) -> Option<f64> {
    let per = m as f64 / nbits as f64;
    let rho_in = 0.5 * (1.0 + ri);
    let mut vals = Vec::with_capacity(64);
    // (midpoint in dot radii, px per dot radius along the ray)
    let mut mids: Vec<(f64, f64)> = Vec::new();
    for s in (0..nbits).filter(|&s| code & (1 << s) != 0) {
        for f in [0.3, 0.5, 0.7] {
            let phi = TAU * (phase + (s as f64 + f) * per) / m as f64;
            let (sn, cs) = phi.sin_cos();
            let dx = a[0][0] * cs - a[0][1] * sn;
            let dy = a[1][0] * cs - a[1][1] * sn;
            let len = dx.hypot(dy);
            if !(len > 0.0) {
                return None;
            }
            let step = 0.5 / len;
            let n = ((rho_out - rho_in) / step).ceil() as usize + 1;
            let rho_at = |k: usize| (rho_in + k as f64 * step).min(rho_out);
            vals.clear();
            for k in 0..n {
                let rho = rho_at(k);
                let v = img.sample(c.0 + rho * dx, c.1 + rho * dy)?;
                vals.push(norm(f64::from(v)));
            }
            if vals[0] < 0.5 {
                return Some(f64::INFINITY);
            }
            // The edge of a state change at sample k: the last 0.5 crossing before it.
            let crossing = |k: usize, dark_before: bool| -> f64 {
                let mut j = k - 1;
                while j > 0 && (vals[j] < 0.5) != dark_before {
                    j -= 1;
                }
                let (v0, v1) = (vals[j], vals[j + 1]);
                let t = if v1 == v0 {
                    0.5
                } else {
                    ((0.5 - v0) / (v1 - v0)).clamp(0.0, 1.0)
                };
                rho_at(j) + t * (rho_at(j + 1) - rho_at(j))
            };
            let Some(k_up) = (1..n).find(|&k| vals[k] < 0.35) else {
                return Some(f64::INFINITY);
            };
            let inner = crossing(k_up, false);
            let outer = (k_up + 1..n)
                .find(|&k| vals[k] > 0.65)
                .map_or(rho_out, |k| crossing(k, true));
            mids.push((0.5 * (inner + outer), len));
        }
    }
    let mut ms: Vec<f64> = mids.iter().map(|v| v.0).collect();
    let med = median(&mut ms);
    if !((med - 0.5 * (ri + ro)).abs() <= 0.2) {
        return Some(f64::INFINITY);
    }
    let tol = ring_mid_tolerance_px(radius_px, ecc_bound_px, ri, ro);
    Some(
        mids.iter()
            .map(|&(mid, len)| (mid - med).abs() * len / tol)
            .fold(0.0, f64::max),
    )
}

/// Σ over the `n` equal sectors of |sector mean − ½| of the ring profile `qm` (normalised,
/// 0 = dot colour, 1 = background; sample `i` at angle position `i + ½` of `qm.len()` per turn)
/// with the grid starting at sample position `phase`; whole sectors (a transition inside a
/// sector pulls its mean towards ½). The sector alignment of the vote (`n` = the family's bits,
/// whole-sample phases) and the sector-count check ([`grid_decidedness`]) both use it.
fn grid_score(qm: &[f64], n: usize, phase: f64) -> f64 {
    let width = qm.len() as f64 / n as f64;
    (0..n)
        .map(|s| {
            // Samples i with (i + ½ − phase) / width in [s, s + 1).
            let lo = ceil_i64(phase + s as f64 * width - 0.5);
            let hi = ceil_i64(phase + (s + 1) as f64 * width - 0.5);
            (circular_sum(qm, lo, hi) / (hi - lo).max(1) as f64 - 0.5).abs()
        })
        .sum()
}

/// Σ `v[j mod v.len()]` over j in `lo..hi`, added in that order (the same number as the
/// per-index modulo sum), as at most two contiguous slices when the range is shorter than a
/// turn (a sector always is).
#[inline]
fn circular_sum(v: &[f64], lo: i64, hi: i64) -> f64 {
    let m = v.len() as i64;
    if hi <= lo {
        return std::iter::empty::<f64>().sum();
    }
    let len = hi - lo;
    if m == 0 || len > m {
        return (lo..hi).map(|j| v[j.rem_euclid(m) as usize]).sum();
    }
    let start = lo.rem_euclid(m) as usize;
    let end = start + len as usize;
    if end <= v.len() {
        v[start..end].iter().sum()
    } else {
        v[start..].iter().chain(&v[..end - v.len()]).sum()
    }
}

/// How decided the ring profile `qm` is on a grid of `n` equal sectors: the mean over sectors
/// of |sector mean − ½| ([`grid_score`]) at the best of `SECTOR_COUNT_PHASES` phases per
/// sector. A ring printed with `n` sectors scores about ½ on its own grid; on a grid of another
/// sector count its sectors straddle the boundaries and the score drops, unless its transitions
/// happen to fall on boundaries common to both grids (then the scores tie).
fn grid_decidedness(qm: &[f64], n: usize) -> f64 {
    if n == 0 || qm.len() < 2 * n {
        return 0.0;
    }
    let width = qm.len() as f64 / n as f64;
    (0..SECTOR_COUNT_PHASES)
        .map(|t| grid_score(qm, n, width * t as f64 / SECTOR_COUNT_PHASES as f64) / n as f64)
        .fold(0.0, f64::max)
}

/// Whether the ring profile `qm`, read on `nbits` sectors, is decided clearly better on the
/// sector count of another target family (`Family::ALL`): the ring of a target of another
/// family with the same ring radii (e.g. a 14-sector print among 12-sector targets) can read
/// as a valid code on the wrong grid, since its sectors straddle the grid's boundaries by less
/// than the vote's margins.
fn other_sector_count_fits_better(qm: &[f64], nbits: usize) -> bool {
    let own = grid_decidedness(qm, nbits);
    other_sector_counts(nbits).any(|n| grid_decidedness(qm, n) > own + SECTOR_COUNT_MARGIN)
}

/// The sector counts of `Family::ALL` other than `nbits`, each once, in their first order
/// (several families share a count, e.g. 12 and 14: the checks over them are the same for
/// a repeated count, so it is not evaluated twice).
fn other_sector_counts(nbits: usize) -> impl Iterator<Item = usize> {
    let all = crate::targets::Family::ALL.map(|f| f.bits() as usize);
    (0..all.len())
        .filter(move |&i| all[i] != nbits && !all[..i].contains(&all[i]))
        .map(move |i| all[i])
}

/// The code transitions of the ring profile `qm` (normalised, 0 = dot colour, 1 = background;
/// sample `i` at angle position `i + ½` of `qm.len()` per turn, counter-clockwise on the
/// print): for every crossing of ½ (the circle closed on itself), its angle position in turns
/// (in [0, 1), linearly interpolated between the two samples around it) and its direction,
/// +1 where a filled run starts and −1 where it ends.
fn ring_transitions(qm: &[f64]) -> Vec<(f64, f64)> {
    ring_transitions_at(qm, 0.5)
}

/// The code transitions of the ring profile `qm` at the threshold `level` instead of ½ (as
/// [`ring_transitions`], which is this at ½).
fn ring_transitions_at(qm: &[f64], level: f64) -> Vec<(f64, f64)> {
    let m = qm.len();
    let mut ts = Vec::new();
    for i in 0..m {
        let (v0, v1) = (qm[i], qm[(i + 1) % m]);
        if (v0 < level) != (v1 < level) {
            let t = (level - v0) / (v1 - v0);
            let dir = if v1 < level { 1.0 } else { -1.0 };
            ts.push((((i as f64 + 0.5 + t) / m as f64).rem_euclid(1.0), dir));
        }
    }
    ts
}

/// The ring's own dark and bright levels in the normalised profile `qm` (0 = dot colour,
/// 1 = the gap's background), from its transitions at ½ `ts` ([`ring_transitions`]): the
/// mean of the central third of the widest filled run (the ring band is narrower than the dot,
/// so under blur its filled sectors can stay lighter than the dot's centre, and the radial
/// blur at the sampled radii lightens them too), and the larger of 1 and the mean of the
/// central third of the widest empty run (an empty sector lies between the white gap and the
/// white quiet zone, so it is at least as bright as the gap, which blur can darken on small
/// dots). Halfway between them every straight transition edge is crossed where it is printed,
/// whatever the blur: a run is then no wider or narrower than printed (no erosion), except runs
/// narrower than about twice the blur, which never reach the levels. `None` for fewer than two
/// transitions.
fn ring_levels(qm: &[f64], ts: &[(f64, f64)]) -> Option<(f64, f64)> {
    if ts.len() < 2 {
        return None;
    }
    let m = qm.len() as f64;
    // Runs between consecutive transitions (turns, sorted): (start, width, filled).
    let mut order: Vec<(f64, f64)> = ts.to_vec();
    order.sort_by(|a, b| a.0.total_cmp(&b.0));
    let k = order.len();
    let (mut dark, mut bright) = ((0.0, f64::NAN), (0.0, f64::NAN));
    for i in 0..k {
        let (t0, dir) = order[i];
        let t1 = order[(i + 1) % k].0;
        let width = (t1 - t0).rem_euclid(1.0);
        let width = if width == 0.0 { 1.0 } else { width };
        // The central third of the run, as sample indices (sample j at (j + ½)/m turns).
        let lo = ((t0 + width / 3.0) * m - 0.5).ceil() as i64;
        let hi = ((t0 + 2.0 * width / 3.0) * m - 0.5).floor() as i64;
        if hi < lo {
            continue;
        }
        let n = qm.len() as i64;
        let mean =
            (lo..=hi).map(|j| qm[j.rem_euclid(n) as usize]).sum::<f64>() / (hi - lo + 1) as f64;
        let slot = if dir > 0.0 { &mut dark } else { &mut bright };
        if width > slot.0 {
            *slot = (width, mean);
        }
    }
    if !(dark.1.is_finite() && bright.1.is_finite()) {
        return None;
    }
    Some((dark.1, bright.1.max(1.0)))
}

/// The circular mean of the transitions `ts` (turns) in units of a sector of an `nf`-sector
/// grid: the start of the phase in [`pinned_grid_residual_rms`] and [`grid_residual_rms`].
fn circular_mean_phase(ts: &[(f64, f64)], nf: f64) -> f64 {
    let (sx, sy) = ts.iter().fold((0.0, 0.0), |(sx, sy), &(t, _)| {
        let (s, c) = (TAU * nf * t).sin_cos();
        (sx + c, sy + s)
    });
    sy.atan2(sx) / TAU
}

/// How far (turns, RMS) the transitions `ts` lie from a grid of `n` equal sectors with the
/// phase free and **no erosion** (every run as wide as printed): for transitions taken halfway
/// between the ring's own levels ([`ring_levels`], [`ring_transitions_at`]), whose runs keep
/// their printed widths. With the erosion free ([`grid_residual_rms`]) two transitions fit
/// every grid exactly, and four nearly: a ring of another family with one or two narrow gaps
/// (a 12-sector ring's 30° gap read as a 14-sector's 25.7°) fits its own grid and the wrong one
/// alike; with the erosion pinned the run widths in turns must be whole sectors of `n`. Each
/// transition is assigned to its nearest boundary (phase started at the circular mean, four
/// rounds); the sum of squares over `ts.len() − 1` degrees of freedom. 0 for fewer than two
/// transitions.
fn pinned_grid_residual_rms(ts: &[(f64, f64)], n: usize) -> f64 {
    if ts.len() < 2 || n == 0 {
        return 0.0;
    }
    let nf = n as f64;
    let k = ts.len() as f64;
    let wrapped = |x: f64| (x + 0.5).rem_euclid(1.0) - 0.5;
    let mut phase = circular_mean_phase(ts, nf);
    for _ in 0..4 {
        phase += ts
            .iter()
            .map(|&(t, _)| wrapped(nf * t - phase))
            .sum::<f64>()
            / k;
    }
    let ss: f64 = ts
        .iter()
        .map(|&(t, _)| wrapped(nf * t - phase).powi(2))
        .sum();
    (ss / (k - 1.0)).sqrt() / nf
}

/// How far (turns, RMS) the transitions `ts` ([`ring_transitions`]) lie from a grid of `n`
/// equal sectors: least squares over a free phase and a free erosion δ (every filled run
/// narrower by 2δ, starts moved by +δ and ends by −δ: blur across the ring's edges and the
/// threshold make printed runs look narrower or wider by the same amount on every run), each
/// transition assigned to its nearest boundary (started at the circular mean of the
/// transitions in sector units, four rounds); the sum of squares over `ts.len() − 2` degrees
/// of freedom. The transitions of a ring printed with `n` sectors lie on that grid up to
/// noise and the ellipse's error; those of a ring printed with another sector count, or of a
/// filled run cut by an occluding edge, do not. 0 for fewer than three transitions (one filled
/// run: phase and erosion fit any two).
fn grid_residual_rms(ts: &[(f64, f64)], n: usize) -> f64 {
    if ts.len() < 3 || n == 0 {
        return 0.0;
    }
    let nf = n as f64;
    let k = ts.len() as f64;
    let wrapped = |x: f64| (x + 0.5).rem_euclid(1.0) - 0.5;
    let mut phase = circular_mean_phase(ts, nf);
    let mut erosion = 0.0;
    let residual =
        |phase: f64, erosion: f64, (t, dir): (f64, f64)| wrapped(nf * t - phase - erosion * dir);
    for _ in 0..4 {
        let (mut sum, mut sum_dir) = (0.0, 0.0);
        for &p in ts {
            let r = residual(phase, erosion, p);
            sum += r;
            sum_dir += r * p.1;
        }
        phase += sum / k;
        erosion += sum_dir / k;
    }
    let ss: f64 = ts
        .iter()
        .map(|&p| residual(phase, erosion, p).powi(2))
        .sum();
    (ss / (k - 2.0)).sqrt() / nf
}

/// How far (px, RMS along the ring) the code transitions of a genuine ring may lie from its
/// sector grid ([`grid_residual_rms`] times the ring's mid circle): a fixed part for noise,
/// sampling and blur, a part growing with the axis ratio `major / minor` of the dot ellipse
/// (the ring is read in the frame the dot ellipse normalises, and a small error of a narrow
/// ellipse's shape or orientation warps the angles), and 0.7 of the perspective shift of the
/// ring's centre against the dot's (as in [`ring_mid_tolerance_px`]; a shift s moves the
/// transitions along the ring by s·|sin| of their angle, RMS s/√2). Measured on the simulator
/// scenes of seeds 5, 6 and 7 (BENCHMARKS.md, "Wrong ids (wrongid2)"): correctly read targets
/// up to 0.97 of it (most below 0.65), the partly hidden seed-5 target that read as another id
/// 1.2 times it, other-family rings 1.3–2.7 times it.
fn transition_tolerance_px(axis_ratio: f64, ecc_bound_px: f64, ri: f64, ro: f64) -> f64 {
    let perspective = 0.5 * ((ri * ri - 1.0) + (ro * ro - 1.0)) * ecc_bound_px;
    TRANSITION_TOL_PX + TRANSITION_TOL_TILT_PX * (axis_ratio - 1.0).max(0.0) + 0.7 * perspective
}

/// The longest run of consecutive samples (the circle closed on itself) that pass `pred`.
fn longest_circular_run(v: &[f64], pred: impl Fn(f64) -> bool) -> usize {
    let n = v.len();
    if v.iter().all(|&x| pred(x)) {
        return n;
    }
    let (mut best, mut cur) = (0usize, 0usize);
    // Two turns cover a run through the start; no run exceeds n − 1 here.
    for i in 0..2 * n {
        if pred(v[i % n]) {
            cur += 1;
            best = best.max(cur);
        } else {
            cur = 0;
        }
    }
    best.min(n)
}

/// The median of `v` (sorted in place); NaN for an empty slice.
pub(super) fn median(v: &mut [f64]) -> f64 {
    // By selection in the total order (the same order statistics as a sort, bit for bit;
    // `v` is left partly reordered).
    let n = v.len();
    if n == 0 {
        return f64::NAN;
    }
    let (lower, &mut mid, _) = v.select_nth_unstable_by(n / 2, f64::total_cmp);
    if n % 2 == 1 {
        mid
    } else {
        // The (n/2 − 1)-th value is the largest of those before the n/2-th.
        let below = lower.iter().copied().max_by(f64::total_cmp).unwrap_or(mid);
        0.5 * (below + mid)
    }
}

/// Samples the ellipse-normalised circle of radius `rho` at print angles `phis` (counter-
/// clockwise on the print): image point `c + rho·A·(cos φ, −sin φ)`. `None` if any sample
/// falls outside the image.
fn sample_circle<P: Pixel>(
    img: &GrayImage<P>,
    c: (f64, f64),
    a: &[[f64; 2]; 2],
    rho: f64,
    phis: &[f64],
    out: &mut Vec<f64>,
) -> Option<()> {
    out.clear();
    // Evenly spaced angles (the usual case) by a rotation recurrence (renormalised every 16
    // steps), other lists by one sine and cosine per angle.
    let step = match phis {
        [p0, p1, ..] => p1 - p0,
        _ => 0.0,
    };
    let even = phis.len() > 2
        && phis
            .iter()
            .enumerate()
            .all(|(i, &p)| (p - (phis[0] + i as f64 * step)).abs() <= 1e-12);
    let (ds, dc) = step.sin_cos();
    let (mut s, mut co) = phis.first().map_or((0.0, 1.0), |p| p.sin_cos());
    for (i, &phi) in phis.iter().enumerate() {
        if !even {
            (s, co) = phi.sin_cos();
        } else if i > 0 {
            (s, co) = (s * dc + co * ds, co * dc - s * ds);
            if i % 16 == 0 {
                let r = (s * s + co * co).sqrt();
                s /= r;
                co /= r;
            }
        }
        // Print (cos φ, sin φ) with y up -> image y down: (cos φ, −sin φ).
        let (ux, uy) = (co, -s);
        let x = c.0 + rho * (a[0][0] * ux + a[0][1] * uy);
        let y = c.1 + rho * (a[1][0] * ux + a[1][1] * uy);
        out.push(f64::from(img.sample(x, y)?));
    }
    Some(())
}

/// The fixed inputs of a ring read ([`read_ring`]): the family's sector count, the sample
/// angles (rad, `SAMPLES_PER_SECTOR` per sector), the band fractions of the sampling circles,
/// the band (inner, outer radius) and the quiet-zone circle, in dot radii.
struct RingParams<'a> {
    nbits: usize,
    phis: &'a [f64],
    fracs: &'a [f64; 3],
    ri: f64,
    ro: f64,
    quiet_rho: f64,
}

/// A ring read by the sector vote: the normalised profile (mean of the circles), the sector
/// grid's phase (whole samples and the fraction), the code, the least sector margin, and
/// whether the quiet zone is clean and every sector decided.
struct RingVote {
    qm: Vec<f64>,
    off: usize,
    frac_off: f64,
    code: u32,
    min_margin: f64,
    quiet_ok: bool,
    ambiguous: bool,
}

/// The first read of a ring that only a second read decided: its profile and the sampling
/// ellipse (`c`, `a`) it was read on, for the profile model's cross-check.
struct FirstRead {
    qm: Vec<f64>,
    c: (f64, f64),
    a: [[f64; 2]; 2],
}

/// The outcome of [`read_ring`].
enum RingRead {
    Read(RingVote),
    /// A sampling circle leaves the image.
    BorderCut,
    /// No code ring (nothing filled, no angular structure, or a carrier edge): an uncoded dot.
    Uncoded,
}

/// Reads the code ring on the sampling ellipse (`c`, `a`: image point `c + ρ·a·(cos φ, −sin φ)`
/// at ρ dot radii) with the intensities normalised by `norm` (0 dot, 1 background).
fn read_ring<P: Pixel>(
    img: &GrayImage<P>,
    c: (f64, f64),
    a: &[[f64; 2]; 2],
    rp: &RingParams,
    norm: &dyn Fn(f64) -> f64,
) -> RingRead {
    let (nbits, phis, fracs, ri, ro) = (rp.nbits, rp.phis, rp.fracs, rp.ri, rp.ro);
    let m = phis.len();
    let mut buf = Vec::with_capacity(m);
    let mut q = vec![[0f64; 3]; m];
    for (j, f) in fracs.iter().enumerate() {
        let rho = ri + (ro - ri) * f;
        if sample_circle(img, c, a, rho, phis, &mut buf).is_none() {
            return RingRead::BorderCut;
        }
        for (i, v) in buf.iter().enumerate() {
            q[i][j] = norm(*v);
        }
    }
    let qm: Vec<f64> = q.iter().map(|r| (r[0] + r[1] + r[2]) / 3.0).collect();
    let filled_any = q.iter().flatten().filter(|&&v| v < 0.5).count();
    if filled_any == 0 {
        return RingRead::Uncoded;
    }
    // A ring zone without angular structure is no code ring. A plain dot on a small carrier
    // (a white label of ~3 dot radii on a darker surface) has the carrier's edge inside the
    // ring radii, so the zone reads as one uniformly "filled" annulus at the outer radii.
    // When every sampled radius is uniform (≤ 5 % or ≥ 95 % of its samples filled) there is
    // no sector pattern to read: the candidate is an uncoded dot (its own edge checks apply),
    // never a code.
    let ring_uniform = (0..fracs.len()).all(|j| {
        let filled = q.iter().filter(|r| r[j] < 0.5).count();
        filled * 20 <= m || filled * 20 >= 19 * m
    });
    if ring_uniform {
        return RingRead::Uncoded;
    }
    // Quiet zone outside the ring.
    if sample_circle(img, c, a, rp.quiet_rho, phis, &mut buf).is_none() {
        return RingRead::BorderCut;
    }
    // Clean: ≥ 90 % of the circle is background, and no dark run is longer than a third of a
    // sector. An object reaching into the ring from outside (an occluding edge, a neighbour's
    // print) crosses this circle on a wider arc than the one it covers on the ring, so a run
    // of that length is the sign of an intrusion that could fill an empty sector.
    let quiet_ok = buf.iter().filter(|&&v| norm(v) > 0.5).count() as f64 >= 0.9 * buf.len() as f64
        && longest_circular_run(&buf, |v| norm(v) <= 0.5) <= SAMPLES_PER_SECTOR / 3;
    // The same dot on a carrier whose edge lies between the ring radii (seen tilted, the edge
    // crosses the outer sampling circles): nothing reaches the innermost ring radius (a
    // printed sector spans the ring radially and covers ≥ 1/20 of the circle; ≤ 1/40 of the
    // samples may be dark there) while the circle beyond the ring is dark all round (≥ 90 %).
    // No code can be read from that: an uncoded dot.
    let inner_filled = q.iter().filter(|r| r[0] < 0.5).count();
    let quiet_dark = buf.iter().filter(|&&v| norm(v) <= 0.5).count();
    if inner_filled * 40 <= m && quiet_dark * 10 >= 9 * buf.len() {
        return RingRead::Uncoded;
    }
    // Sector alignment: the phase whose whole-sector means are most decided (a misaligned
    // grid mixes neighbouring sectors at every transition), refined to a fraction of a sample.
    let scores: Vec<f64> = (0..SAMPLES_PER_SECTOR)
        .map(|off| grid_score(&qm, nbits, off as f64))
        .collect();
    let mut best = (0usize, f64::NEG_INFINITY);
    for (off, &sc) in scores.iter().enumerate() {
        if sc > best.1 {
            best = (off, sc);
        }
    }
    let frac_off = {
        let k = SAMPLES_PER_SECTOR;
        let (sm, s0, sp) = (
            scores[(best.0 + k - 1) % k],
            scores[best.0],
            scores[(best.0 + 1) % k],
        );
        let den = sm - 2.0 * s0 + sp;
        if den < 0.0 {
            (0.5 * (sm - sp) / den).clamp(-0.5, 0.5)
        } else {
            0.0
        }
    };
    let off = best.0;
    let mut code = 0u32;
    let mut min_margin = f64::INFINITY;
    let mut ambiguous = false;
    for s in 0..nbits {
        let idx: Vec<usize> = (SECTOR_MARGIN..SAMPLES_PER_SECTOR - SECTOR_MARGIN)
            .map(|i| (off + s * SAMPLES_PER_SECTOR + i) % m)
            .collect();
        let mu = idx.iter().map(|&i| qm[i]).sum::<f64>() / idx.len() as f64;
        let filled = mu < 0.5;
        let disagree = idx
            .iter()
            .flat_map(|&i| q[i].iter())
            .filter(|&&v| (v < 0.5) != filled)
            .count();
        let margin = 2.0 * (mu - 0.5).abs();
        min_margin = min_margin.min(margin);
        if margin < 0.3 || disagree * 10 > 3 * idx.len() {
            ambiguous = true;
        }
        if filled {
            code |= 1 << s;
        }
    }
    RingRead::Read(RingVote {
        qm,
        off,
        frac_off,
        code,
        min_margin,
        quiet_ok,
        ambiguous,
    })
}

/// The eccentricity correction's support on the ring's outer edge: a position is kept when it
/// lies in a filled sector of `code`, in the middle 60 % of the sector's angle (away from the
/// sector's radial edges, whose gradients do not belong to the outer circle). Angles are print
/// angles about the dot centre `c`, through the inverse of the dot's affine map `A`
/// (`c + A·(cos φ, −sin φ)` is the unit circle), sector `s` spanning
/// `[phase + s·w, phase + (s+1)·w)`, w = 2π / `nbits`.
struct FilledSectors {
    c: (f64, f64),
    ainv: [[f64; 2]; 2],
    code: u32,
    nbits: usize,
    phase: f64,
    sector: f64,
    inv_sector: f64,
}

/// Bound of the error of [`fast_atan2`], rad (Abramowitz & Stegun 4.4.49: ≈ 1e-5; measured
/// 1.15e-5 over 1.2 million directions by the unit test `fast_atan2_is_within_its_bound`).
const FAST_ATAN2_MAX_ERR_RAD: f64 = 1.5e-5;

/// Margin (in sectors) around the sector test's decision points 0.2 and 0.8 within which
/// [`FilledSectors::keep`] uses the exact `atan2`: 30 times the error of [`fast_atan2`] over
/// the narrowest sector (20 bits: 2π/20 rad), so that outside it both angles decide the same;
/// ≈ 0.6 % of the band pixels fall inside (≈ 1.4e-3).
const SECTOR_EXACT_MARGIN: f64 = 30.0 * FAST_ATAN2_MAX_ERR_RAD / (TAU / 20.0);

/// `x.ceil() as i64` without the libm call (baseline x86-64 has no rounding instruction):
/// the truncation, plus one where it is below `x`; the same value for every `x` (NaN → 0,
/// saturating at the ends).
#[inline]
pub(super) fn ceil_i64(x: f64) -> i64 {
    let t = x as i64;
    if (t as f64) < x {
        t.saturating_add(1)
    } else {
        t
    }
}

/// `x.ceil() as usize` as [`ceil_i64`] (the same value for every `x`; libm beyond 2^52).
#[inline]
fn ceil_usize(x: f64) -> usize {
    if x < 4_503_599_627_370_496.0 {
        ceil_i64(x).max(0) as usize
    } else {
        x.ceil() as usize
    }
}

/// `x.floor()` without the libm call for 0 < |x| < 2^52 (the truncation, exact there, less
/// one below an integer when negative), libm otherwise (a zero keeps its sign): the same
/// value for every `x`.
#[inline]
pub(super) fn floor_exact(x: f64) -> f64 {
    if x != 0.0 && x.abs() < 4_503_599_627_370_496.0 {
        let t = (x as i64) as f64;
        if t > x {
            t - 1.0
        } else {
            t
        }
    } else {
        x.floor()
    }
}

/// `x.rem_euclid(n)` for a finite `n > 0` without the `fmod` call when |x| < 2n: `x % n` is
/// `x` below n, and `x ∓ n` (exact, Sterbenz; a zero with the sign of `x`, as `%` gives it)
/// from n to 2n; the same value for every `x`.
#[inline]
pub(super) fn rem_euclid_near(x: f64, n: f64) -> f64 {
    let ax = x.abs();
    let r = if ax < n {
        x
    } else if ax < 2.0 * n {
        (x - n.copysign(x)).copysign(x)
    } else {
        x % n
    };
    if r < 0.0 {
        r + n
    } else {
        r
    }
}

/// `atan2(y, x)` to within [`FAST_ATAN2_MAX_ERR_RAD`] (in (−π, π]; 0 at the origin): octant
/// reduction and the polynomial of Abramowitz & Stegun 4.4.49 on [0, 1].
#[inline]
fn fast_atan2(y: f64, x: f64) -> f64 {
    let (ax, ay) = (x.abs(), y.abs());
    let (mn, mx) = if ay > ax { (ax, ay) } else { (ay, ax) };
    if !(mx > 0.0) {
        return 0.0;
    }
    let z = mn / mx;
    let z2 = z * z;
    let mut t = z
        * (0.999_866_0
            + z2 * (-0.330_299_5 + z2 * (0.180_141_0 + z2 * (-0.085_133_0 + z2 * 0.020_835_1))));
    if ay > ax {
        t = std::f64::consts::FRAC_PI_2 - t;
    }
    if x < 0.0 {
        t = std::f64::consts::PI - t;
    }
    if y < 0.0 {
        -t
    } else {
        t
    }
}

impl FilledSectors {
    fn new(c: (f64, f64), a: &[[f64; 2]; 2], code: u32, nbits: usize, phase: f64) -> Self {
        let det = a[0][0] * a[1][1] - a[0][1] * a[1][0];
        let sector = TAU / nbits as f64;
        Self {
            c,
            ainv: [
                [a[1][1] / det, -a[0][1] / det],
                [-a[1][0] / det, a[0][0] / det],
            ],
            code,
            nbits,
            phase,
            sector,
            inv_sector: 1.0 / sector,
        }
    }

    /// The print-frame direction (ux, uy) of the image position (x, y).
    #[inline]
    fn unit(&self, x: f64, y: f64) -> (f64, f64) {
        let (dx, dy) = (x - self.c.0, y - self.c.1);
        (
            self.ainv[0][0] * dx + self.ainv[0][1] * dy,
            self.ainv[1][0] * dx + self.ainv[1][1] * dy,
        )
    }

    /// The test with the exact `atan2` (the reference).
    fn keep_exact(&self, x: f64, y: f64) -> bool {
        let (ux, uy) = self.unit(x, y);
        let print_angle = (-uy).atan2(ux);
        let pos = ((print_angle - self.phase) / self.sector).rem_euclid(self.nbits as f64);
        let s = (pos.floor() as usize).min(self.nbits - 1);
        let frac = pos - pos.floor();
        self.code & (1 << s) != 0 && frac > 0.2 && frac < 0.8
    }

    /// The same decision as [`Self::keep_exact`] from [`fast_atan2`]: its angle is within
    /// [`FAST_ATAN2_MAX_ERR_RAD`] of the exact one, so when its position within the sector is
    /// more than [`SECTOR_EXACT_MARGIN`] from 0.2 and 0.8 the exact position is on the same
    /// side of both and in the same sector (a position near a sector's ends, where the two
    /// may name neighbouring sectors, is rejected by either); within the margin the exact test.
    #[inline]
    fn keep(&self, x: f64, y: f64) -> bool {
        let (ux, uy) = self.unit(x, y);
        let n = self.nbits as f64;
        let pos = rem_euclid_near((fast_atan2(-uy, ux) - self.phase) * self.inv_sector, n);
        let fl = floor_exact(pos);
        let frac = pos - fl;
        if (frac - 0.2).abs() <= SECTOR_EXACT_MARGIN || (frac - 0.8).abs() <= SECTOR_EXACT_MARGIN {
            return self.keep_exact(x, y);
        }
        frac > 0.2 && frac < 0.8 && self.code & (1 << (fl as usize).min(self.nbits - 1)) != 0
    }
}

fn process_candidate<P: Pixel>(
    img: &GrayImage<P>,
    b: &Blob,
    opts: &DetectOptions,
) -> Option<Outcome> {
    // Initial ellipse from the blob moments (2σ semi-axes; an annulus component gives up to
    // √2 times the true radius, covered by the search range), after the moment-only tests
    // (axis ratio, fill of a small component, size; [`ring_parts::moment_ellipse`], shared
    // with the deferral of the parts of a print so that both agree on what can be a dot).
    let e0 = ring_parts::moment_ellipse(b, opts.max_dot_radius_px)?;
    let sign = if b.dark { 1.0 } else { -1.0 };
    // Cheap contrast check before any edge work: the centre against 8 points just outside the
    // moment ellipse must differ by the minimum contrast, with the blob's polarity, at ≥ 6.
    {
        // The 8 directions (1.7·cos t, 1.7·sin t), t = 2πk/8, computed once per process (the
        // same values as per candidate; ~40,000 candidates of a 24-MP photo end here).
        static DIRS: std::sync::OnceLock<[(f64, f64); 8]> = std::sync::OnceLock::new();
        let dirs = DIRS.get_or_init(|| {
            std::array::from_fn(|k| {
                let t = TAU * k as f64 / 8.0;
                (1.7 * t.cos(), 1.7 * t.sin())
            })
        });
        let a0 = e0.affine();
        let centre = f64::from(img.sample(e0.cx, e0.cy)?);
        let mut ok = 0;
        for &(c, s) in dirs {
            let x = e0.cx + a0[0][0] * c + a0[0][1] * s;
            let y = e0.cy + a0[1][0] * c + a0[1][1] * s;
            if let Some(v) = img.sample(x, y) {
                if sign * (f64::from(v) - centre) >= f64::from(opts.min_contrast) {
                    ok += 1;
                }
            }
        }
        if ok < 6 {
            return None;
        }
    }
    let min_grad = f64::from(opts.min_contrast) * 0.15;
    let n_rays = |e: &Ellipse| -> usize {
        let perim = TAU * (0.5 * (e.semi_major_px.powi(2) + e.semi_minor_px.powi(2))).sqrt();
        (perim * 1.5).clamp(32.0, 360.0) as usize
    };
    // Pass 1: generous range around the moment ellipse, bilinear sampling (its points only
    // seed the fit; the measured pass below is bicubic), at most `COARSE_RAYS` rays (a seed
    // for the narrow pass needs no more: its centre is good to ~0.1 px).
    let n0 = n_rays(&e0).min(COARSE_RAYS);
    let pts = ray_edges(
        img,
        (e0.cx, e0.cy),
        &e0.affine(),
        n0,
        0.3,
        1.45,
        sign,
        min_grad,
        RaySampling::Bilinear,
        if e0.semi_minor_px >= COARSE_STEP_1PX_FROM {
            1.0
        } else {
            0.5
        },
        0.6,
    )?;
    let fit1 = robust_fit(&pts)?;
    // The measured pass below narrows the search around this fit and repeats it at most once,
    // so it cannot turn a coarse outline that is far off an ellipse into a dot's: a coarse
    // robust RMS of more than `COARSE_RMS_FACTOR` times the final fit's tolerance is a
    // carrier with its code sectors, an occluder, a distractor or clutter (on the simulated
    // and real 24-MP frames and the tuning scenes the accepted candidates stay below ~2×),
    // dropped before the costliest ray pass (the same `None` the edge-RMS test would give).
    let coarse_tol = (opts.max_relative_edge_rms * fit1.ellipse.semi_minor_px).max(0.12);
    if fit1.rms > COARSE_RMS_FACTOR * coarse_tol {
        return None;
    }
    // Pass 2: rays from the fitted centre, narrow range, bicubic; repeated once (from the new
    // centre) only when the centre or an axis moved by more than a fifth of the search
    // half-width, i.e. when some edges may have been near the end of their search range.
    let mut fit = fit1;
    for _ in 0..2 {
        let e = fit.ellipse;
        let n = n_rays(&e);
        let span = (2.0 / e.semi_minor_px).clamp(0.15, 0.5);
        let pts = ray_edges(
            img,
            (e.cx, e.cy),
            &e.affine(),
            n,
            1.0 - span,
            1.0 + span,
            sign,
            min_grad,
            RaySampling::Bicubic,
            0.5,
            0.75,
        )?;
        fit = robust_fit(&pts)?;
        if (fit.n as f64) < 0.7 * n as f64 {
            return None;
        }
        let ne = &fit.ellipse;
        let moved = ((ne.cx - e.cx).powi(2) + (ne.cy - e.cy).powi(2)).sqrt()
            + (ne.semi_major_px - e.semi_major_px).abs()
            + (ne.semi_minor_px - e.semi_minor_px).abs();
        if moved <= 0.2 * span * e.semi_minor_px {
            break;
        }
    }
    let e = fit.ellipse;
    if e.semi_major_px < opts.min_dot_radius_px * 0.9
        || e.semi_major_px > opts.max_dot_radius_px * 1.1
        || e.semi_minor_px < 1.0
        || e.semi_minor_px / e.semi_major_px < 0.25
    {
        return None;
    }
    if fit.rms > (opts.max_relative_edge_rms * e.semi_minor_px).max(0.12) {
        return None;
    }
    // Gradient (dual-conic) refinement of the dot ellipse; the band stays inside the gap.
    let gap_units = opts
        .codebook
        .as_ref()
        .map_or(1.0, |cb| cb.ring_radii().0 - 1.0);
    let band = (2.5 + 0.05 * e.semi_major_px)
        .min(0.8 * e.semi_minor_px)
        .min(0.45 * gap_units * e.semi_minor_px);
    let (dot_conic, e) = match refine_dual(img, &e, band, sign, &|_, _| true) {
        Some((q, ne, _)) => (q, ne),
        None => (orient(fit.conic, (e.cx, e.cy)), e),
    };
    let radius = (e.semi_major_px * e.semi_minor_px).sqrt();
    let c = (e.cx, e.cy);
    let a = e.affine();
    let polarity = if b.dark {
        Polarity::BlackOnWhite
    } else {
        Polarity::WhiteOnBlack
    };
    // σ of the ray-edge centre (`sigma`; a small dot gets here only if its refinement fails).
    let sigma_dot =
        sigma::edge_centre_sigma_px(fit.rms, fit.n, &fit.ellipse, radius <= SMALL_DOT_RADIUS_PX);
    let max_dim = img.width().max(img.height()) as f64;
    let fit_quality =
        (1.0 - fit.rms / (opts.max_relative_edge_rms * e.semi_minor_px).max(0.12)).clamp(0.0, 1.0);
    let reject = |reason: RejectReason, reach: f64| {
        Some(Outcome::Reject(
            Rejected {
                x: e.cx,
                y: e.cy,
                reason,
            },
            reach,
            Some(Neighbour {
                ellipse: e,
                polarity: Some(polarity),
                carrier_radii: UNCODED_CARRIER_RADII,
            }),
        ))
    };
    // Dot and background intensities.
    let mut buf = Vec::new();
    let mut fg_s = Vec::new();
    for rho in [0.0, 0.25, 0.5] {
        let n = if rho == 0.0 { 1 } else { 16 };
        let ph: Vec<f64> = (0..n).map(|i| TAU * i as f64 / n as f64).collect();
        sample_circle(img, c, &a, rho, &ph, &mut buf)?;
        fg_s.extend_from_slice(&buf);
    }
    let fg = median(&mut fg_s);
    let (gap_rho, ring) = match &opts.codebook {
        Some(cb) => {
            let (ri, ro) = cb.ring_radii();
            (0.5 * (1.0 + ri), Some((cb, ri, ro)))
        }
        None => (1.6, None),
    };
    let n_gap = (SAMPLES_PER_SECTOR * 16).max(64);
    let gap_phis: Vec<f64> = (0..n_gap)
        .map(|i| TAU * (i as f64 + 0.5) / n_gap as f64)
        .collect();
    if sample_circle(img, c, &a, gap_rho, &gap_phis, &mut buf).is_none() {
        if ring.is_some() {
            return reject(RejectReason::BorderCut, radius * gap_rho);
        }
        // A plain dot close to the border (its edge fit is already complete): the background
        // from the part of the circle inside the image, if that is most of it.
        buf.clear();
        for &phi in &gap_phis {
            let (s, co) = phi.sin_cos();
            let x = c.0 + gap_rho * (a[0][0] * co - a[0][1] * s);
            let y = c.1 + gap_rho * (a[1][0] * co - a[1][1] * s);
            if let Some(v) = img.sample(x, y) {
                buf.push(f64::from(v));
            }
        }
        if buf.len() * 3 < gap_phis.len() * 2 {
            return None;
        }
    }
    let mut gap_vals = buf.clone();
    let bg = median(&mut gap_vals);
    let contrast = (bg - fg) * sign;
    if contrast < f64::from(opts.min_contrast) {
        return None;
    }
    let norm = |v: f64| (v - fg) / (bg - fg); // 0 = dot colour, 1 = background
    let gap_ok = buf.iter().filter(|&&v| norm(v) > 0.5).count() as f64 >= 0.97 * buf.len() as f64;
    // Small dots: intensity-model (template) least-squares refinement (`refine`), the gradient
    // fit stays when it fails. The ring is read with the ellipse above (`c`, `a`), so the
    // refinement runs only once the candidate is an uncoded dot, or a coded one whose ring has
    // been read cleanly (the costliest step of a small dot is not spent on rejected rings).
    // Also returns the refinement's blur σ, px (None when it did not run or failed), which
    // the blurred-profile check of the ring reuses.
    let refine_small = || -> (Ellipse, [f64; 6], f64, Option<f64>) {
        let refined = (radius <= SMALL_DOT_RADIUS_PX)
            .then(|| refine_dot_in_gap(img, &e, bg, fg, gap_units))
            .flatten();
        match refined {
            Some(f) => (
                f.ellipse,
                orient(f.ellipse.conic(), (f.ellipse.cx, f.ellipse.cy)),
                sigma::intensity_centre_sigma_px(f.sigma_centre_px),
                Some(f.blur_px),
            ),
            None => (e, dot_conic, sigma_dot, None),
        }
    };

    // An uncoded dot has nothing but its outline, so its final ellipse must lie on the dot's
    // edge all around: the image along it is between dot and background (normalised 0.5 at
    // the edge; `EDGE_LEVEL_BAND` either side) at ≥ `EDGE_LEVEL_FRACTION` of 64 points. A
    // gradient refinement pulled by a bright or dark speck next to the dot fails this (a
    // real case: 5.6 px off on the PhotoModeler sheet), and then the ray-edge fit is used if
    // it passes; a dot with neither is dropped rather than measured wrong.
    let on_edge = |el: &Ellipse| -> bool {
        // The 64 directions (sin, cos) of t = 2πk/64, computed once per process (the same
        // values as per call).
        static EDGE_DIRS: std::sync::OnceLock<[(f64, f64); 64]> = std::sync::OnceLock::new();
        let dirs =
            EDGE_DIRS.get_or_init(|| std::array::from_fn(|k| (TAU * k as f64 / 64.0).sin_cos()));
        let ea = el.affine();
        let mut inside = 0usize;
        for &(s, co) in dirs {
            let x = el.cx + ea[0][0] * co + ea[0][1] * s;
            let y = el.cy + ea[1][0] * co + ea[1][1] * s;
            let Some(v) = img.sample(x, y) else {
                return false;
            };
            if (norm(f64::from(v)) - 0.5).abs() <= EDGE_LEVEL_BAND {
                inside += 1;
            }
        }
        inside as f64 >= EDGE_LEVEL_FRACTION * 64.0
    };
    let uncoded = |conf: f64| {
        let (e, _, sigma_dot, _) = refine_small();
        let (e, radius) = if on_edge(&e) {
            (e, radius)
        } else {
            // Refit from the ray-edge ellipse without the gradients of anything brighter than
            // the background or darker than the dot (the 3 × 3 Sobel support of a band pixel
            // must stay within [−0.25, 1.25] normalised).
            let clean = |x: f64, y: f64| -> bool {
                let (ix, iy) = (x as usize, y as usize);
                (iy - 1..=iy + 1).all(|yy| {
                    (ix - 1..=ix + 1).all(|xx| {
                        let v = norm(f64::from(img.at(yy * img.width() + xx)));
                        (-0.25..=1.25).contains(&v)
                    })
                })
            };
            match refine_dual(img, &fit.ellipse, band, sign, &clean) {
                Some((_, f, _)) if on_edge(&f) => (f, (f.semi_major_px * f.semi_minor_px).sqrt()),
                _ if on_edge(&fit.ellipse) => {
                    let f = fit.ellipse;
                    (f, (f.semi_major_px * f.semi_minor_px).sqrt())
                }
                _ => return None,
            }
        };
        Some(Outcome::Accept(
            Detection {
                id: None,
                family: None,
                kind: DetectionKind::Uncoded,
                x: e.cx,
                y: e.cy,
                // No eccentricity correction on an uncoded dot: its bias is in the σ.
                sigma_px: sigma::with_perspective_bias(sigma_dot, &e, max_dim),
                radius_px: radius,
                confidence: conf,
                polarity: Some(polarity),
                ellipse: Some(e),
                code: None,
            },
            radius * 1.2,
        ))
    };
    let Some((cb, ri, ro)) = ring else {
        return uncoded(fit_quality);
    };
    if !gap_ok {
        // Not a clean dot: a blob in clutter or a ring segment.
        return None;
    }
    // Read the ring (`read_ring`) on the sampling ellipse: the dot's gradient fit (`c`, `a`).
    let nbits = cb.bits() as usize;
    let m = nbits * SAMPLES_PER_SECTOR;
    let phis: Vec<f64> = (0..m).map(|i| TAU * (i as f64 + 0.5) / m as f64).collect();
    let fracs = [0.25, 0.5, 0.75];
    let quiet_rho = ro + 0.35 * (ro - ri);
    let rp = RingParams {
        nbits,
        phis: &phis,
        fracs: &fracs,
        ri,
        ro,
        quiet_rho,
    };
    let mut rr = match read_ring(img, c, &a, &rp, &norm) {
        RingRead::Read(r) => r,
        RingRead::BorderCut => return reject(RejectReason::BorderCut, radius * ro),
        RingRead::Uncoded => return uncoded(fit_quality),
    };
    if !rr.quiet_ok {
        return reject(RejectReason::QuietZoneNotClean, radius * ro);
    }
    // The sampling ellipse is the dot's gradient fit, whose minor axis the blur widens on a
    // small oblique dot (a dot of semi-minor ~2.5 px under a blur of ~1 px: by ~0.3 px, which
    // the ring's radii multiply by 2–3.5), so the outer circles of the read can land on the
    // band's outer edge along the minor axis, and a filled sector there reads half empty
    // there (BENCHMARKS "Recall at 60–70° (recall8)"). An undecided ring of a small dot is
    // read once more on the blur-aware intensity fit (`refine_small`, which a decided ring
    // runs next anyway); every check below then uses that ellipse. The first read's profile
    // and sampling ellipse are kept for the profile model's cross-check (`first_read`).
    let mut first_read: Option<FirstRead> = None;
    let (c, a, refined) = if rr.ambiguous {
        if radius > SMALL_DOT_RADIUS_PX {
            return reject(RejectReason::AmbiguousSector, radius * ro);
        }
        let rs = refine_small();
        if rs.3.is_none() {
            // The refinement did not run or failed: nothing better to read with.
            return reject(RejectReason::AmbiguousSector, radius * ro);
        }
        let (rc, ra) = ((rs.0.cx, rs.0.cy), rs.0.affine());
        match read_ring(img, rc, &ra, &rp, &norm) {
            RingRead::Read(r) if r.quiet_ok && !r.ambiguous => {
                let first = std::mem::replace(&mut rr, r);
                first_read = Some(FirstRead { qm: first.qm, c, a });
                (rc, ra, Some(rs))
            }
            _ => return reject(RejectReason::AmbiguousSector, radius * ro),
        }
    } else {
        (c, a, None)
    };
    let RingVote {
        qm,
        off,
        frac_off,
        code,
        min_margin,
        ..
    } = rr;
    let (e, dot_conic, sigma_dot, dot_blur) = refined.unwrap_or_else(refine_small);
    // Every filled sector must be a printed one (radial extent), else the ring is partly
    // hidden or overlaid and could read as another valid code.
    let mismatch = ring_sector_mismatch(
        img,
        c,
        &a,
        radius,
        eccentricity_bound_px(&e, img.width().max(img.height()) as f64),
        code,
        nbits,
        m,
        off as f64 + frac_off,
        ri,
        ro,
        quiet_rho,
        &norm,
    );
    match mismatch {
        None => return reject(RejectReason::BorderCut, radius * ro),
        Some(v) if v > 1.0 => return reject(RejectReason::PartialOcclusion, radius * ro),
        Some(_) => {}
    }
    if other_sector_count_fits_better(&qm, nbits) {
        return reject(RejectReason::SectorCountMismatch, radius * ro);
    }
    let Some(id) = cb.id_of(code) else {
        return reject(RejectReason::UnknownCode, radius * ro);
    };
    // The code transitions must lie on one grid of the family's sectors (phase and erosion
    // free), and not clearly better on another family's: a filled sector cut by an occluding
    // edge or a white carrier, or another family's ring read on this grid, can pass the
    // sector means above but not this.
    let transitions = ring_transitions(&qm);
    let own_rms = grid_residual_rms(&transitions, nbits);
    let px_per_turn = TAU * 0.5 * (ri + ro) * radius;
    let tilt = e.semi_major_px / e.semi_minor_px;
    let ecc_bound = eccentricity_bound_px(&e, img.width().max(img.height()) as f64);
    if own_rms * px_per_turn > OTHER_GRID_FLOOR_PX {
        let other_fits = other_sector_counts(nbits)
            .any(|n| OTHER_GRID_FACTOR * grid_residual_rms(&transitions, n) < own_rms);
        if other_fits {
            return reject(RejectReason::SectorCountMismatch, radius * ro);
        }
    }
    // The same with the erosion pinned (transitions halfway between the ring's own levels, run
    // widths as printed): with it free, a ring of another family with one or two narrow gaps
    // fits this grid as well as its own.
    let mut close_second = false;
    if let Some((lo, hi)) = ring_levels(&qm, &transitions) {
        let mid = ring_transitions_at(&qm, 0.5 * (lo + hi));
        let own_pinned = pinned_grid_residual_rms(&mid, nbits);
        let best_other = other_sector_counts(nbits)
            .map(|n| pinned_grid_residual_rms(&mid, n))
            .fold(f64::INFINITY, f64::min);
        if own_pinned * px_per_turn > OTHER_GRID_FLOOR_PX
            && OTHER_GRID_FACTOR * best_other < own_pinned
        {
            return reject(RejectReason::SectorCountMismatch, radius * ro);
        }
        close_second = best_other < PROFILE_CLOSE_SECOND * own_pinned;
    }
    if own_rms * px_per_turn > transition_tolerance_px(tilt, ecc_bound, ri, ro) {
        return reject(RejectReason::OffGridTransition, radius * ro);
    }
    // Every code transition must be radial (the same print angle on the band's inner, middle
    // and outer circles): an edge of something in front of the ring (a nearer print's dot or
    // carrier outline, a plate) that stands in for a sector boundary is not (`ring_check`).
    let skew = ring_check::transition_skew_px(
        img,
        c,
        &a,
        code,
        nbits,
        m,
        off as f64 + frac_off,
        ri,
        ro,
        &norm,
    );
    match skew {
        None => return reject(RejectReason::BorderCut, radius * ro),
        Some(s) if s > ring_check::skew_tolerance_px(tilt) => {
            return reject(RejectReason::PartialOcclusion, radius * ro)
        }
        Some(_) => {}
    }
    // The blurred-profile model (`profile`), for the readings where the transition checks
    // above are weakest: few transitions, a ring band of few px, or another grid close behind.
    // The own grid must explain the ring's profile clearly better than every other family's
    // sector count, else the ring could be another family's and is not read.
    let small = radius < PROFILE_SMALL_RADIUS_PX;
    let few_transitions = transitions.len() <= PROFILE_MAX_TRANSITIONS;
    let narrow_minor = e.semi_minor_px < PROFILE_SMALL_MINOR_PX;
    // The ring band's narrowest width across (px) against the dot's blur.
    let blurred_band =
        dot_blur.is_some_and(|b| b >= PROFILE_BLUR_BAND_SHARE * e.semi_minor_px * (ro - ri));
    let run_model = if small {
        few_transitions || narrow_minor || close_second
    } else {
        few_transitions && (close_second || narrow_minor || blurred_band)
    };
    if run_model {
        // The samples mapped through the dot's own (blur-aware, where refined) ellipse.
        let dot_a = e.affine();
        let circle_rhos = fracs.map(|f| ri + (ro - ri) * f);
        let geom =
            profile::RingSamples::new(c, &a, &circle_rhos, &phis, (e.cx, e.cy), &dot_a, (ri, ro));
        let frame = profile::RingFrame {
            a: dot_a,
            rho: 0.5 * (ri + ro),
        };
        let limits = profile::ModelLimits::with_dot_blur(dot_blur, PROFILE_BRIGHT_MIN);
        let others: Vec<usize> = crate::targets::Family::ALL
            .iter()
            .map(|f| f.bits() as usize)
            .collect();
        let verdict = profile::compare_grids(
            &qm,
            nbits,
            &others,
            frame,
            geom.as_ref(),
            limits,
            profile::NOISE_FLOOR,
        );
        let need = if small {
            profile::CLEAR_RATIO
        } else {
            profile::NOT_WORSE_RATIO
        };
        // A dot of a few px: its ring's profile may fit several sector counts about equally
        // (the blur a large part of its runs), so the own grid must be clearly better; on a
        // larger dot, not worse. On a dot of a few px the own fit's paper level must also be
        // a plausible one (`GridFit::bright_plausible`): a one-sector run's blurred dip
        // gives its width only through its area, width times contrast, so another family's
        // gap can be fitted by this grid's narrower gap on a brighter paper, or by its wider
        // gap on the darkest paper the model allows (wrongid9: every other-family reading of
        // `tests/recall8.rs` that passed the ratio did one of the two).
        match verdict {
            Some(v)
                if v.ratio >= need
                    && (!small
                        || v.own.bright_plausible(
                            limits.bright_min,
                            profile::SMALL_DOT_BRIGHT_MAX,
                        )) => {}
            _ => return reject(RejectReason::AmbiguousSectorCount, radius * ro),
        }
        // A ring read only on the second ellipse (the intensity fit, a few tenths of a px from
        // the gradient fit along the minor axis): the verdict must hold on the first read's
        // samples too, not worse for the own grid there. On the profile of a genuine ring
        // both ellipses give the own grid; another family's ring that the second read made
        // decidable fitted the own grid on one ellipse only (wrongid9: on `tests/recall8.rs`'s
        // renders, and on a wider grid of r 4–5.5 px at 62–70°, every such reading had a
        // ratio ≤ 0.34 on the first read's samples; 3 of 73 and 9 of 179 own-family second
        // reads fell below 1).
        if let Some(first) = &first_read {
            let geom1 = profile::RingSamples::new(
                first.c,
                &first.a,
                &circle_rhos,
                &phis,
                (e.cx, e.cy),
                &dot_a,
                (ri, ro),
            );
            let verdict1 = profile::compare_grids(
                &first.qm,
                nbits,
                &others,
                frame,
                geom1.as_ref(),
                limits,
                profile::NOISE_FLOOR,
            );
            if !verdict1.is_some_and(|v| v.ratio >= profile::NOT_WORSE_RATIO) {
                return reject(RejectReason::AmbiguousSectorCount, radius * ro);
            }
        }
    }
    // Eccentricity correction from the ring boundaries on the filled sectors.
    let mut x = e.cx;
    let mut y = e.cy;
    let mut sigma = sigma_dot;
    let mut ecc_evaluated = false;
    if opts.eccentricity_correction {
        let sectors =
            FilledSectors::new(c, &a, code, nbits, TAU * (off as f64 + frac_off) / m as f64);
        let keep = |x: f64, y: f64| sectors.keep(x, y);
        let outer_fit = fit_support_scaled_shifted(img, &e, ro, 0.45 * (ro - ri), sign, &keep);
        if let Some((oe, n_out, sigma_t, cond)) = outer_fit {
            let k2 = ro * ro;
            let sigma_corr = sigma_t / (k2 - 1.0);
            if n_out >= 12 {
                if let Some((ux, uy)) = concentric_centre(&dot_conic, &oe.conic(), 1.0 / ro) {
                    ecc_evaluated = true;
                    let shift = ((ux - e.cx).powi(2) + (uy - e.cy).powi(2)).sqrt();
                    // Apply when the correction is plausibly small and significant against its
                    // formal σ (which is pessimistic): > 5σ, or > 1.5σ when the arcs
                    // determine the shift in every direction.
                    let significant = sigma_corr <= 0.01
                        || shift > 5.0 * sigma_corr
                        || (cond >= 0.15 && shift > 1.5 * sigma_corr);
                    let bound = eccentricity_bound_px(&e, img.width().max(img.height()) as f64);
                    if shift < 0.05 * radius + 0.2
                        && significant
                        && eccentricity_worth_applying(shift, sigma_corr, bound)
                    {
                        x = ux;
                        y = uy;
                        sigma = sigma::corrected_centre_sigma_px(sigma_dot, k2, sigma_corr);
                    }
                }
            }
        }
    }
    if !ecc_evaluated {
        // The perspective bias was not measured (correction off, no usable ring fit).
        sigma = sigma::with_perspective_bias(sigma, &e, max_dim);
    }
    let confidence = (min_margin.clamp(0.0, 1.0) * (0.5 + 0.5 * fit_quality)).clamp(0.0, 1.0);
    Some(Outcome::Accept(
        Detection {
            id: Some(id),
            family: Some(cb.name().to_string()),
            kind: DetectionKind::Coded,
            x,
            y,
            sigma_px: sigma,
            radius_px: radius,
            confidence,
            polarity: Some(polarity),
            ellipse: Some(e),
            code: Some(super::canonical_code(code, cb.bits())),
        },
        radius * ro,
    ))
}

#[cfg(test)]
mod tests {
    use super::{
        grid_decidedness, grid_residual_rms, other_sector_count_fits_better,
        pinned_grid_residual_rms, ring_levels, ring_transitions, ring_transitions_at,
        OTHER_GRID_FACTOR, OTHER_GRID_FLOOR_PX, SAMPLES_PER_SECTOR,
    };
    use crate::targets::Family;

    /// The ideal ring profile of `code` (bit s = sector s filled; 0 filled, 1 empty) printed
    /// with `n` sectors, sampled at `m` points per turn from `phase` (turns), with the angle
    /// warped by `warp`·sin(2θ + φ) turns (an imperfect affine normalisation, as under strong
    /// perspective), blurred by a circular 3-tap box (a blur of about a sample).
    fn profile(code: u32, n: u32, m: usize, phase: f64, warp: f64) -> Vec<f64> {
        let raw: Vec<f64> = (0..m)
            .map(|i| {
                let t = (i as f64 + 0.5) / m as f64;
                let t = t + warp * (std::f64::consts::TAU * (2.0 * t + phase)).sin();
                let s = ((t + phase) * f64::from(n)).floor() as i64;
                let s = s.rem_euclid(i64::from(n)) as u32;
                if code & (1 << s) != 0 {
                    0.0
                } else {
                    1.0
                }
            })
            .collect();
        (0..m)
            .map(|i| (raw[(i + m - 1) % m] + raw[i] + raw[(i + 1) % m]) / 3.0)
            .collect()
    }

    /// The vote of `process_candidate` on `nbits` sectors (best whole-sample alignment,
    /// central samples of each sector): the raw code if every sector is decided (margin ≥ 0.3).
    fn vote(qm: &[f64], nbits: usize) -> Option<u32> {
        let k = SAMPLES_PER_SECTOR;
        let m = qm.len();
        let mean = |off: usize, s: usize, lo: usize, hi: usize| -> f64 {
            (lo..hi).map(|i| qm[(off + s * k + i) % m]).sum::<f64>() / (hi - lo) as f64
        };
        let off = (0..k)
            .max_by(|&a, &b| {
                let sa: f64 = (0..nbits).map(|s| (mean(a, s, 0, k) - 0.5).abs()).sum();
                let sb: f64 = (0..nbits).map(|s| (mean(b, s, 0, k) - 0.5).abs()).sum();
                sa.total_cmp(&sb)
            })
            .unwrap_or(0);
        let mut code = 0;
        for s in 0..nbits {
            let mu = mean(off, s, super::SECTOR_MARGIN, k - super::SECTOR_MARGIN);
            if 2.0 * (mu - 0.5).abs() < 0.3 {
                return None;
            }
            if mu < 0.5 {
                code |= 1 << s;
            }
        }
        Some(code)
    }

    /// Genuine rings of every family, at several phases and with the angle warped by up to
    /// 0.012 turn (4.3°), are never taken for another family's sector count.
    #[test]
    fn other_sector_counts_are_every_other_count_once() {
        for f in Family::ALL {
            let own = f.bits() as usize;
            let got: Vec<usize> = super::other_sector_counts(own).collect();
            let mut want: Vec<usize> = Vec::new();
            for g in Family::ALL {
                let n = g.bits() as usize;
                if n != own && !want.contains(&n) {
                    want.push(n);
                }
            }
            assert_eq!(got, want, "{}", f.name());
            assert!(!got.is_empty());
        }
    }

    #[test]
    fn own_sector_count_is_never_beaten_on_a_genuine_ring() {
        for family in Family::ALL {
            let n = family.bits();
            let m = n as usize * SAMPLES_PER_SECTOR;
            for &code in family.codes().iter().step_by(7) {
                for phase in [0.0, 0.013, 0.031, 0.047] {
                    for warp in [0.0, 0.006, 0.012] {
                        let qm = profile(code, n, m, phase, warp);
                        assert!(
                            grid_decidedness(&qm, n as usize) > 0.3,
                            "{family:?} code {code:b}"
                        );
                        assert!(
                            !other_sector_count_fits_better(&qm, n as usize),
                            "{family:?} code {code:b} phase {phase} warp {warp}"
                        );
                    }
                }
            }
        }
    }

    /// A 14-sector (metashape14) ring read on the 12-sector grid (angle warped by 0.006 turn):
    /// of the readings the vote would decode as a valid metashape12 code (the simulator
    /// benchmark's "other family" distractor produced such ids), at least 85 % are rejected by
    /// the sector-count check. Not all: a foreign ring whose transitions fall near the 12-grid's
    /// boundaries is as decided on it as a genuine one (measured: 1438 of 1588 rejected; with no
    /// warp 1545 of 1663; with 0.012 turn 1095 of 1596).
    #[test]
    fn foreign_sector_count_readings_that_decode_are_mostly_rejected() {
        let m = 12 * SAMPLES_PER_SECTOR;
        let (mut decoded, mut rejected) = (0, 0);
        for &code in Family::Metashape14.codes() {
            for phase in [0.0, 0.011, 0.023, 0.037, 0.052, 0.061] {
                let qm = profile(code, 14, m, phase, 0.006);
                let Some(raw) = vote(&qm, 12) else { continue };
                if Family::Metashape12.decode(raw).is_none() {
                    continue;
                }
                decoded += 1;
                if other_sector_count_fits_better(&qm, 12) {
                    rejected += 1;
                }
            }
        }
        assert!(decoded > 1000, "only {decoded} foreign readings decoded");
        assert!(
            rejected * 100 >= 85 * decoded,
            "{rejected} of {decoded} foreign readings rejected"
        );
    }

    /// The transitions of genuine rings of every family (several phases, an angle warp of up
    /// to 0.006 turn) lie on their own sector grid to a small fraction of a sector; metashape12
    /// rings never lie three times closer to another family's grid (see the known limit inside).
    #[test]
    fn transitions_of_a_genuine_ring_lie_on_its_own_grid() {
        let mut beaten = Vec::new();
        for family in Family::ALL {
            let n = family.bits() as usize;
            let m = n * SAMPLES_PER_SECTOR;
            for &code in family.codes().iter().step_by(11) {
                for phase in [0.0, 0.013, 0.031, 0.047] {
                    for warp in [0.0, 0.003, 0.006] {
                        let qm = profile(code, n as u32, m, phase, warp);
                        let ts = ring_transitions(&qm);
                        assert_eq!(ts.len() % 2, 0);
                        let own = grid_residual_rms(&ts, n);
                        // 0.006 turn of warp moves a transition by up to 0.12 of a 20-sector.
                        // (measured RMS above 0.15 of a sector with metashape20)
                        assert!(own * n as f64 <= 0.2, "{family:?} {code:b}: {own}");
                        for g in Family::ALL {
                            let k = g.bits() as usize;
                            if k != n && OTHER_GRID_FACTOR * grid_residual_rms(&ts, k) < own {
                                beaten.push((family, code, phase, warp, k));
                            }
                        }
                    }
                }
            }
        }
        // Known limit (measured): for rings with few transitions of the other families
        // (metashape14/20, aicon12/14), another grid can fit three times better even without
        // warp (e.g. metashape14 code 1935 on 16 and 20 sectors); in the detector the check
        // then also needs the own residual ≥ 0.2 px (`OTHER_GRID_FLOOR_PX`), which an ideal
        // ring stays below, but blurred or noisy rings of those families are not guarded yet.
        // Only metashape12 (the benchmark's family) is asserted.
        assert!(
            beaten.iter().all(|b| b.0 != Family::Metashape12),
            "metashape12 rings beaten by another grid: {beaten:?}"
        );
    }

    /// 14-sector rings read on the 12-sector grid whose sector means the vote decodes as a
    /// valid metashape12 code and the sector-mean check (`other_sector_count_fits_better`) lets
    /// through: for at least 45 % of them the transitions lie three times closer to the
    /// 14-sector grid than to the 12-sector one (ideal profiles, warp 0.006 turn).
    #[test]
    fn foreign_readings_that_pass_the_sector_means_are_caught_by_their_transitions() {
        let m = 12 * SAMPLES_PER_SECTOR;
        let (mut passed, mut caught) = (0, 0);
        for &code in Family::Metashape14.codes() {
            for phase in [0.0, 0.011, 0.023, 0.037, 0.052, 0.061] {
                let qm = profile(code, 14, m, phase, 0.006);
                let Some(raw) = vote(&qm, 12) else { continue };
                if Family::Metashape12.decode(raw).is_none()
                    || other_sector_count_fits_better(&qm, 12)
                {
                    continue;
                }
                passed += 1;
                let ts = ring_transitions(&qm);
                let own = grid_residual_rms(&ts, 12);
                if OTHER_GRID_FACTOR * grid_residual_rms(&ts, 14) < own {
                    caught += 1;
                }
            }
        }
        // Measured: 72 of 150 (ideal profiles; the benchmark's rendered rings were all caught
        // but one, BENCHMARKS.md "Wrong ids (wrongid2)").
        assert!(passed >= 50, "only {passed} foreign readings passed");
        assert!(caught * 100 >= 45 * passed, "{caught} of {passed} caught");
    }

    /// Rings with few transitions (≤ 4, one or two filled runs) of every family, read on the
    /// grid of every other family with the same ring radii (sampled as the detector does, at
    /// 12 samples per sector of the reading family), lighter than the dot (dark level 0.2, so
    /// that at the threshold ½ every filled run looks narrower: an erosion) and blurred: with
    /// the erosion free ([`grid_residual_rms`]) the printed grid never fits three times better
    /// than the wrong one on some of them (the old check could not reject them); with the
    /// erosion pinned (transitions halfway between the ring's own levels) the printed grid
    /// fits three times better on every one whose transitions do not also lie on the reading
    /// grid (then no detector can tell), and its own residual stays below 0.05 sector.
    #[test]
    fn pinned_erosion_tells_few_transition_rings_of_another_sector_count() {
        let floor_turns = OTHER_GRID_FLOOR_PX / (std::f64::consts::TAU * 2.875 * 6.0);
        let (mut cases, mut free_missed, mut pinned_missed) = (0, 0, Vec::new());
        for print in Family::ALL {
            let np = print.bits();
            for read in Family::ALL {
                let nr = read.bits() as usize;
                if read == print || read.ring_radii() != print.ring_radii() {
                    continue;
                }
                let m = nr * SAMPLES_PER_SECTOR;
                for &code in print.codes() {
                    // Transition positions (sector boundaries of the print where the bit flips).
                    let flips: Vec<u32> = (0..np)
                        .filter(|&s| (code >> s & 1) != (code >> ((s + np - 1) % np) & 1))
                        .collect();
                    if flips.len() > 4 {
                        continue;
                    }
                    // On the reading grid too when every distance between transitions is a
                    // whole number of its sectors.
                    let on_both = flips.iter().all(|&a| {
                        let x = f64::from(a - flips[0]) * nr as f64 / f64::from(np);
                        (x - x.round()).abs() < 1e-9
                    });
                    if on_both {
                        continue;
                    }
                    for phase in [0.013, 0.031] {
                        cases += 1;
                        // Each sample the mean over its width (16 subsamples: the pixel
                        // area of a render), then the 3-tap blur of `profile`.
                        let fine = profile(code, np, 16 * m, phase, 0.0);
                        let raw: Vec<f64> = (0..m)
                            .map(|i| {
                                (0..16).map(|j| fine[(16 * i + j) % (16 * m)]).sum::<f64>() / 16.0
                            })
                            .collect();
                        let qm: Vec<f64> = (0..m)
                            .map(|i| (raw[(i + m - 1) % m] + raw[i] + raw[(i + 1) % m]) / 3.0)
                            .map(|v| 0.2 + 0.8 * v)
                            .collect();
                        let ts = ring_transitions(&qm);
                        if 3.0 * grid_residual_rms(&ts, np as usize) >= grid_residual_rms(&ts, nr) {
                            free_missed += 1;
                        }
                        let (lo, hi) = ring_levels(&qm, &ts).expect("levels");
                        let mid = ring_transitions_at(&qm, 0.5 * (lo + hi));
                        let own = pinned_grid_residual_rms(&mid, np as usize);
                        let wrong = pinned_grid_residual_rms(&mid, nr);
                        assert!(own * f64::from(np) <= 0.05, "{print:?} {code:b}: {own}");
                        if !(OTHER_GRID_FACTOR * own < wrong && wrong > floor_turns) {
                            pinned_missed.push((print, code, read, own, wrong));
                        }
                    }
                }
            }
        }
        eprintln!(
            "{cases} cases, free erosion missed {free_missed}, pinned missed {pinned_missed:?}"
        );
        assert!(cases >= 100, "only {cases} cases");
        // Measured: 2458 cases, the free erosion missed 229, the pinned none.
        assert!(free_missed >= 100, "free erosion missed only {free_missed}");
        assert!(
            pinned_missed.is_empty(),
            "pinned erosion missed {pinned_missed:?}"
        );
    }
}
