//! Perspective (eccentricity) correction of plain (uncoded) dots from their ellipse shape.
//!
//! The centre of the imaged ellipse of a circle is not the image of the circle's centre: under
//! perspective the near half of the dot is imaged larger than the far half, so the ellipse
//! centre lies towards the near side, by about `ρ²·sin θ·cos θ / f` px (ρ the dot's image
//! radius, θ the angle between the dot's plane and the image plane, f the focal length in px):
//! 0.13 px for a 25 px dot at 40° with f = 2300 px. A coded target's ring gives the correction
//! without a camera (see [`super::detect_coded_targets`]); a plain dot has only its own
//! outline, which determines the correction once the camera is known approximately:
//!
//! 1. The dot's ellipse (OpenCV pixel convention) is sampled at 48 points, each is unprojected
//!    through the lens (so lens distortion is handled) to normalised coordinates, and a conic
//!    is fitted there: the cone `Q` of rays through the dot's outline (camera frame).
//! 2. A circle's cone has eigenvalues `λ1 ≥ λ2 > 0 > λ3` (eigenvectors `e1, e2, e3`); the
//!    planes that cut it in a circle have the normals
//!    `n = √((λ1−λ2)/(λ1−λ3))·e1 ± √((λ2−λ3)/(λ1−λ3))·e3` (two solutions; Safaee-Rad et al.,
//!    "Three-dimensional location estimation of circular features", IEEE TRA 8(5), 1992).
//! 3. The image of the circle's centre is the pole of the plane's vanishing line `n` with
//!    respect to the cone, the ray `Q⁻¹·n`, projected back through the lens.
//! 4. The two-fold ambiguity is resolved by the neighbouring dots, which lie on the same
//!    surface: the candidate normal closer to the neighbours' candidates wins (sum over the
//!    `neighbours` nearest dots of the smaller angle to either of their candidates). A dot
//!    whose two candidates give nearly the same centre (a frontal view) gets their mean; a
//!    dot without neighbours, or whose vote is not clear, is left as it was.
//!
//! The correction needs the focal length to ~10 % (the correction scales with it) and the lens
//! distortion where it is strong (the local shape change of a distorted image looks like a
//! tilt). It assumes that the dots are printed circles.

use super::ellipse::{fit_ellipse_weighted, Ellipse};
use super::{Detection, DetectionKind};
use crate::camera::LensModel;
use nalgebra::{Matrix3, Point2, SymmetricEigen, Vector3};

/// Options of [`correct_plain_dot_eccentricity`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlainEccentricityOptions {
    /// Neighbouring dots that vote on the plane orientation of each dot.
    pub neighbours: usize,
    /// Neighbours farther than this many dot radii do not vote.
    pub max_neighbour_distance_radii: f64,
    /// The winning candidate's vote must be smaller than this fraction of the other's.
    pub vote_ratio: f64,
    /// Candidates whose centres differ by less than this (px) are averaged without a vote.
    pub frontal_tolerance_px: f64,
    /// Corrections larger than this fraction of the dot radius are not applied (not a circle).
    pub max_shift_relative: f64,
}

impl Default for PlainEccentricityOptions {
    fn default() -> Self {
        Self {
            neighbours: 6,
            max_neighbour_distance_radii: 20.0,
            vote_ratio: 0.7,
            frontal_tolerance_px: 0.01,
            max_shift_relative: 0.05,
        }
    }
}

/// What [`correct_plain_dot_eccentricity`] did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PlainEccentricityReport {
    /// Dots whose centre was corrected.
    pub corrected: usize,
    /// Dots left unchanged: no neighbour, an unclear vote, a failed fit or an implausible shift.
    pub unchanged: usize,
}

/// The two candidate (unit plane normal in the camera frame, image of the centre in px) pairs
/// of one dot.
type Candidates = [(Vector3<f64>, Point2<f64>); 2];

/// The two candidate (normal, centre) pairs of one dot's ellipse; `None` if the outline cannot
/// be unprojected or is not the image of a circle.
fn candidates<L: LensModel>(e: &Ellipse, lens: &L) -> Option<Candidates> {
    const N: usize = 48;
    let a = e.affine();
    let mut pts = Vec::with_capacity(N);
    for k in 0..N {
        let t = std::f64::consts::TAU * k as f64 / N as f64;
        let (s, c) = t.sin_cos();
        let q = Point2::new(
            e.cx + a[0][0] * c + a[0][1] * s,
            e.cy + a[1][0] * c + a[1][1] * s,
        );
        let n = lens.unproject(&q).ok()?;
        pts.push((n.x, n.y));
    }
    // Fit in a centred, scaled frame for conditioning: x' = s·(x − x0).
    let (x0, y0) = pts
        .iter()
        .fold((0.0, 0.0), |acc, p| (acc.0 + p.0, acc.1 + p.1));
    let (x0, y0) = (x0 / N as f64, y0 / N as f64);
    let spread = pts
        .iter()
        .map(|p| (p.0 - x0).abs().max((p.1 - y0).abs()))
        .fold(0.0f64, f64::max);
    if !(spread > 0.0) {
        return None;
    }
    let sc = 1.0 / spread;
    let local: Vec<(f64, f64)> = pts
        .iter()
        .map(|p| (sc * (p.0 - x0), sc * (p.1 - y0)))
        .collect();
    let [ca, cb, cc, cd, ce, cf] = fit_ellipse_weighted(&local, &[1.0; N])?;
    let cl = Matrix3::new(
        ca,
        0.5 * cb,
        0.5 * cd,
        0.5 * cb,
        cc,
        0.5 * ce,
        0.5 * cd,
        0.5 * ce,
        cf,
    );
    let t = Matrix3::new(sc, 0.0, -sc * x0, 0.0, sc, -sc * y0, 0.0, 0.0, 1.0);
    let mut q = t.transpose() * cl * t;
    // Two positive eigenvalues and one negative.
    if q.determinant() > 0.0 {
        q = -q;
    }
    let eig = SymmetricEigen::new(q);
    let mut idx = [0usize, 1, 2];
    idx.sort_by(|&i, &j| eig.eigenvalues[j].total_cmp(&eig.eigenvalues[i]));
    let (l1, l2, l3) = (
        eig.eigenvalues[idx[0]],
        eig.eigenvalues[idx[1]],
        eig.eigenvalues[idx[2]],
    );
    if !(l2 > 0.0 && l3 < 0.0) {
        return None;
    }
    let e1: Vector3<f64> = eig.eigenvectors.column(idx[0]).into();
    let e3: Vector3<f64> = eig.eigenvectors.column(idx[2]).into();
    let g1 = ((l1 - l2) / (l1 - l3)).max(0.0).sqrt();
    let g3 = ((l2 - l3) / (l1 - l3)).max(0.0).sqrt();
    let qinv = q.try_inverse()?;
    let mut out = [(Vector3::zeros(), Point2::origin()); 2];
    for (slot, s) in out.iter_mut().zip([1.0, -1.0]) {
        let mut n = g1 * e1 + s * g3 * e3;
        // The plane faces the camera (its normal points back towards it).
        if n.z > 0.0 {
            n = -n;
        }
        let d = qinv * n;
        if !(d.z.abs() > 0.0) {
            return None;
        }
        let ray = Vector3::new(d.x / d.z, d.y / d.z, 1.0);
        let px = lens.project(&ray).ok()?;
        *slot = (n.normalize(), px);
    }
    Some(out)
}

/// Corrects the perspective (eccentricity) bias of every [`DetectionKind::Uncoded`] detection
/// in `targets` that has an ellipse: its `x`, `y` become the image of the dot's centre (see
/// the module documentation for the method); [`Detection::ellipse`] keeps the plain ellipse and
/// `sigma_px` is unchanged. Other detections are untouched and do not vote.
///
/// `lens` is the approximate camera in the OpenCV pixel convention (centre of the top-left
/// pixel at (0, 0)), the same convention as the detections; its focal length sets the size of
/// the correction, its distortion the local shape of the image.
#[must_use = "the report says how many dots were corrected"]
pub fn correct_plain_dot_eccentricity<L: LensModel>(
    targets: &mut [Detection],
    lens: &L,
    options: &PlainEccentricityOptions,
) -> PlainEccentricityReport {
    let dots: Vec<usize> = (0..targets.len())
        .filter(|&i| targets[i].kind == DetectionKind::Uncoded && targets[i].ellipse.is_some())
        .collect();
    let cands: Vec<Option<Candidates>> = dots
        .iter()
        .map(|&i| {
            targets[i]
                .ellipse
                .as_ref()
                .and_then(|e| candidates(e, lens))
        })
        .collect();
    let angle = |a: &Vector3<f64>, b: &Vector3<f64>| a.dot(b).clamp(-1.0, 1.0).acos();
    let mut report = PlainEccentricityReport::default();
    let mut new_xy: Vec<Option<(f64, f64)>> = vec![None; dots.len()];
    for (k, &i) in dots.iter().enumerate() {
        let Some(cand) = &cands[k] else {
            continue;
        };
        let d = &targets[i];
        let gap = (cand[0].1 - cand[1].1).norm();
        let chosen = if gap < options.frontal_tolerance_px {
            Some(Point2::from((cand[0].1.coords + cand[1].1.coords) * 0.5))
        } else {
            // Nearest neighbours with candidates.
            let reach = options.max_neighbour_distance_radii * d.radius_px;
            let mut nb: Vec<(f64, usize)> = dots
                .iter()
                .enumerate()
                .filter(|&(m, _)| m != k && cands[m].is_some())
                .map(|(m, &j)| ((targets[j].x - d.x).hypot(targets[j].y - d.y), m))
                .filter(|&(dist, _)| dist <= reach)
                .collect();
            nb.sort_by(|a, b| a.0.total_cmp(&b.0));
            nb.truncate(options.neighbours);
            if nb.is_empty() {
                None
            } else {
                let cost = |n: &Vector3<f64>| -> f64 {
                    nb.iter()
                        .filter_map(|&(_, m)| cands[m].as_ref())
                        .map(|c| angle(n, &c[0].0).min(angle(n, &c[1].0)))
                        .sum()
                };
                let (c0, c1) = (cost(&cand[0].0), cost(&cand[1].0));
                if c0 < options.vote_ratio * c1 {
                    Some(cand[0].1)
                } else if c1 < options.vote_ratio * c0 {
                    Some(cand[1].1)
                } else {
                    None
                }
            }
        };
        if let Some(p) = chosen {
            let shift = (p.x - d.x).hypot(p.y - d.y);
            if shift <= options.max_shift_relative * d.radius_px {
                new_xy[k] = Some((p.x, p.y));
            }
        }
    }
    for (k, &i) in dots.iter().enumerate() {
        match new_xy[k] {
            Some((x, y)) => {
                targets[i].x = x;
                targets[i].y = y;
                report.corrected += 1;
            }
            None => report.unchanged += 1,
        }
    }
    report
}
