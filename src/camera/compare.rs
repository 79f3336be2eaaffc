//! Projection difference of two cameras, in the manner of mrcal's `projection_diff`.
//!
//! Method (mrcal 2.2, `mrcal.projection_diff` with its defaults, observations at infinity and
//! no uncertainty weighting):
//! 1. A grid of `gridn_width × gridn_height` pixels `q0` spans camera A's imager exactly as
//!    `mrcal.sample_imager`: `linspace(0, W−1, gridn_width)` × `linspace(0, H−1, gridn_height)`,
//!    with `gridn_height = round(H/W · gridn_width)` (ties to even, as Python's `round`) when not
//!    given. Pixels in the OpenCV convention (centre of the top-left pixel at (0, 0)).
//! 2. Every `q0` is unprojected with A to a unit ray `v0` (camera frame of A: x right, y down,
//!    z forward); the same pixel is unprojected with B to `v1`.
//! 3. A rotation `R10` (A's camera frame → B's) is fitted to the rays whose pixel lies strictly
//!    within `focus_radius` of `focus_center` (default the imager centre `((W−1)/2, (H−1)/2)`
//!    and `min(W, H)/6`), minimising mrcal's cost: the residual of each ray is
//!    `2(1 − (R10·v0)·v1)` (≈ θ², θ the angle between the rays), under scipy's Huber loss with
//!    `f_scale = (5°)²` in rad². `focus_radius = 0` skips the fit: `R10` is the identity
//!    (mrcal would compose the files' extrinsics; we compare intrinsics only there).
//! 4. `q1 = project_B(R10·v0)`; the difference of each grid point is `q1 − q0` in pixels.
//!
//! Grid points that A cannot unproject or B cannot project have no difference and are left out
//! of the fit and of the statistics.

use crate::camera::{Camera, LensModel};
use nalgebra::{Matrix3, Point2, Rotation3, Vector3};
use serde::Serialize;

/// Options of [`compare`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CompareOptions {
    /// Grid points across the imager (mrcal's default 60). At least 2.
    pub gridn_width: usize,
    /// Grid points down the imager; `None`: `round(H/W · gridn_width)` as mrcal. At least 2.
    pub gridn_height: Option<usize>,
    /// Radius in pixels (of A's imager) of the region whose rays fit the rotation; `None`:
    /// mrcal's `min(W, H)/6`; `Some(0.0)`: no fit, identity rotation.
    pub focus_radius: Option<f64>,
    /// Centre of the focus region, px; `None`: `((W−1)/2, (H−1)/2)`.
    pub focus_center: Option<[f64; 2]>,
    /// A given rotation A-camera → B-camera (Rodrigues vector, rad) instead of the fit, as
    /// mrcal's `implied_Rt10`; `None`: fit (or identity for `focus_radius = 0`).
    pub rotation: Option<[f64; 3]>,
}

impl Default for CompareOptions {
    fn default() -> Self {
        CompareOptions {
            gridn_width: 60,
            gridn_height: None,
            focus_radius: None,
            focus_center: None,
            rotation: None,
        }
    }
}

/// Errors of [`compare`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum CompareError {
    /// The two imagers differ in size.
    #[error("the imagers differ: A is {a_width}×{a_height} px, B is {b_width}×{b_height} px")]
    ImagerMismatch {
        /// Width of A, px.
        a_width: u32,
        /// Height of A, px.
        a_height: u32,
        /// Width of B, px.
        b_width: u32,
        /// Height of B, px.
        b_height: u32,
    },
    /// The grid is too small or the image is empty.
    #[error(
        "the grid needs at least 2×2 points and a non-empty image (got {width}×{height} points)"
    )]
    BadGrid {
        /// Grid points across.
        width: usize,
        /// Grid points down.
        height: usize,
    },
    /// The focus radius is negative or not finite.
    #[error("the focus radius must be ≥ 0 px (got {radius})")]
    BadFocusRadius {
        /// The given radius, px.
        radius: f64,
    },
    /// Fewer than 3 usable rays lie in the focus region (mrcal refuses too).
    #[error(
        "the focus region (radius {radius} px) holds {count} usable grid points; 3 are needed"
    )]
    FocusTooFewPoints {
        /// Usable points in the region.
        count: usize,
        /// The radius, px.
        radius: f64,
    },
}

/// One grid point of a [`Comparison`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct GridPoint {
    /// The pixel of A's imager, px (OpenCV convention).
    pub q: [f64; 2],
    /// `q1 − q0`, px: where B sees A's ray at `q`, minus `q`. `None` when A cannot unproject
    /// or B cannot project.
    pub diff: Option<[f64; 2]>,
}

impl GridPoint {
    /// The length of the difference, px.
    #[must_use]
    pub fn diff_len(&self) -> Option<f64> {
        self.diff.map(|d| d[0].hypot(d[1]))
    }
}

/// The result of [`compare`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Comparison {
    /// Image width, px.
    pub width_px: u32,
    /// Image height, px.
    pub height_px: u32,
    /// Grid points across.
    pub gridn_width: usize,
    /// Grid points down.
    pub gridn_height: usize,
    /// Centre of the focus region, px.
    pub focus_center: [f64; 2],
    /// Radius of the focus region, px (0: no fit).
    pub focus_radius: f64,
    /// Grid points used in the fit.
    pub fit_count: usize,
    /// The fitted rotation A-camera → B-camera as a Rodrigues vector, rad.
    pub r10: [f64; 3],
    /// Grid points row by row (`gridn_height` rows of `gridn_width`), top row first.
    pub points: Vec<GridPoint>,
    /// Grid points with a difference.
    pub valid_count: usize,
    /// Mean length of the differences, px.
    pub mean_px: f64,
    /// Root mean square of the lengths, px.
    pub rms_px: f64,
    /// Largest length, px.
    pub max_px: f64,
}

/// The grid of `mrcal.sample_imager`: `gridn_height` rows of `gridn_width` pixels, row-major.
///
/// `gridn_height = None` takes `round(height/width · gridn_width)` (ties to even). Pixels in
/// the OpenCV convention, from (0, 0) to (W−1, H−1) inclusive.
///
/// # Errors
/// [`CompareError::BadGrid`] for fewer than 2 points either way or an empty image.
pub fn sample_imager(
    gridn_width: usize,
    gridn_height: Option<usize>,
    width: u32,
    height: u32,
) -> Result<(usize, usize, Vec<[f64; 2]>), CompareError> {
    let gh = gridn_height.unwrap_or_else(|| {
        let g = (f64::from(height) / f64::from(width) * gridn_width as f64).round_ties_even();
        if g.is_finite() && g >= 0.0 {
            g as usize
        } else {
            0
        }
    });
    if gridn_width < 2 || gh < 2 || width == 0 || height == 0 {
        return Err(CompareError::BadGrid {
            width: gridn_width,
            height: gh,
        });
    }
    let xs = linspace(f64::from(width) - 1.0, gridn_width);
    let ys = linspace(f64::from(height) - 1.0, gh);
    let mut out = Vec::with_capacity(gridn_width * gh);
    for &y in &ys {
        for &x in &xs {
            out.push([x, y]);
        }
    }
    Ok((gridn_width, gh, out))
}

/// numpy's `linspace(0, stop, n)` for n ≥ 2: `i·step`, the last value exactly `stop`.
fn linspace(stop: f64, n: usize) -> Vec<f64> {
    let step = stop / (n - 1) as f64;
    let mut v: Vec<f64> = (0..n).map(|i| i as f64 * step).collect();
    v[n - 1] = stop;
    v
}

/// The unit ray of a pixel, or `None` when the model cannot unproject it.
fn unit_ray<L: LensModel>(lens: &L, q: [f64; 2]) -> Option<Vector3<f64>> {
    let n = lens.unproject(&Point2::new(q[0], q[1])).ok()?;
    let v = Vector3::new(n.x, n.y, 1.0);
    let v = v / v.norm();
    v.iter().all(|c| c.is_finite()).then_some(v)
}

/// Compares two cameras: how far B projects the rays that A sees at a grid of pixels, after
/// the best rotation between the two camera frames (see the [module documentation](self)).
///
/// ```
/// use boresight::camera::compare::{compare, CompareOptions};
/// use boresight::camera::{AnyLens, Camera, Pinhole};
/// let a = Camera { lens: AnyLens::Pinhole(Pinhole::new(800.0, 800.0, 319.5, 239.5).unwrap()),
///                  width_px: 640, height_px: 480 };
/// let c = compare(&a, &a, &CompareOptions::default()).unwrap();
/// assert_eq!((c.gridn_width, c.gridn_height), (60, 45));
/// assert!(c.max_px < 1e-9);
/// ```
///
/// # Errors
/// [`CompareError::ImagerMismatch`] when the imagers differ, [`CompareError::BadGrid`],
/// [`CompareError::BadFocusRadius`], [`CompareError::FocusTooFewPoints`].
pub fn compare(a: &Camera, b: &Camera, opts: &CompareOptions) -> Result<Comparison, CompareError> {
    if (a.width_px, a.height_px) != (b.width_px, b.height_px) {
        return Err(CompareError::ImagerMismatch {
            a_width: a.width_px,
            a_height: a.height_px,
            b_width: b.width_px,
            b_height: b.height_px,
        });
    }
    let (w, h) = (a.width_px, a.height_px);
    let (gw, gh, grid) = sample_imager(opts.gridn_width, opts.gridn_height, w, h)?;
    let center = opts
        .focus_center
        .unwrap_or([(f64::from(w) - 1.0) / 2.0, (f64::from(h) - 1.0) / 2.0]);
    let radius = opts.focus_radius.unwrap_or(f64::from(w.min(h)) / 6.0);
    if !(radius.is_finite() && radius >= 0.0) {
        return Err(CompareError::BadFocusRadius { radius });
    }
    let v0: Vec<Option<Vector3<f64>>> = grid.iter().map(|&q| unit_ray(&a.lens, q)).collect();

    let mut fit_count = 0;
    let rot = if let Some(r) = opts.rotation {
        Rotation3::from_scaled_axis(Vector3::from(r))
    } else if radius == 0.0 {
        Rotation3::identity()
    } else {
        let pairs = focus_pairs(b, &grid, &v0, center, radius);
        fit_count = pairs.len();
        if pairs.len() < 3 {
            return Err(CompareError::FocusTooFewPoints {
                count: pairs.len(),
                radius,
            });
        }
        fit_rotation(&pairs)
    };

    let points: Vec<GridPoint> = grid
        .iter()
        .zip(&v0)
        .map(|(&q, v)| {
            let diff = v.and_then(|v| {
                let q1 = b.lens.project(&(rot * v)).ok()?;
                let d = [q1.x - q[0], q1.y - q[1]];
                (d[0].is_finite() && d[1].is_finite()).then_some(d)
            });
            GridPoint { q, diff }
        })
        .collect();
    let lens: Vec<f64> = points.iter().filter_map(GridPoint::diff_len).collect();
    let n = lens.len();
    let (mean, rms, max) = if n == 0 {
        (f64::NAN, f64::NAN, f64::NAN)
    } else {
        (
            lens.iter().sum::<f64>() / n as f64,
            (lens.iter().map(|l| l * l).sum::<f64>() / n as f64).sqrt(),
            lens.iter().copied().fold(0.0, f64::max),
        )
    };
    let r = rot.scaled_axis();
    Ok(Comparison {
        width_px: w,
        height_px: h,
        gridn_width: gw,
        gridn_height: gh,
        focus_center: center,
        focus_radius: radius,
        fit_count,
        r10: [r.x, r.y, r.z],
        points,
        valid_count: n,
        mean_px: mean,
        rms_px: rms,
        max_px: max,
    })
}

/// The rays (A's `v0`, B's `v1`) of the grid points strictly inside the focus circle.
fn focus_pairs(
    b: &Camera,
    grid: &[[f64; 2]],
    v0: &[Option<Vector3<f64>>],
    center: [f64; 2],
    radius: f64,
) -> Vec<(Vector3<f64>, Vector3<f64>)> {
    grid.iter()
        .zip(v0)
        .filter(|(q, _)| {
            let (dx, dy) = (q[0] - center[0], q[1] - center[1]);
            dx * dx + dy * dy < radius * radius
        })
        .filter_map(|(&q, p)| Some(((*p)?, unit_ray(&b.lens, q)?)))
        .collect()
}

/// mrcal's fitting cost of a rotation `r10` (Rodrigues vector, rad) over the focus region of
/// `opts` (grid, centre and radius as in [`compare`]; `opts.rotation` is ignored):
/// `½ f_s² Σ ρ((f_i/f_s)²)`, `f_i = 2(1 − (R v0)·v1)`, Huber ρ, `f_s = (5°)²`, in rad⁴. The
/// rotation [`compare`] fits minimises it; tests use it to rank two rotations.
///
/// # Errors
/// As [`compare`].
pub fn rotation_cost(
    a: &Camera,
    b: &Camera,
    opts: &CompareOptions,
    r10: [f64; 3],
) -> Result<f64, CompareError> {
    let (w, h) = (a.width_px, a.height_px);
    let (_, _, grid) = sample_imager(opts.gridn_width, opts.gridn_height, w, h)?;
    let center = opts
        .focus_center
        .unwrap_or([(f64::from(w) - 1.0) / 2.0, (f64::from(h) - 1.0) / 2.0]);
    let radius = opts.focus_radius.unwrap_or(f64::from(w.min(h)) / 6.0);
    let v0: Vec<Option<Vector3<f64>>> = grid.iter().map(|&q| unit_ray(&a.lens, q)).collect();
    let pairs = focus_pairs(b, &grid, &v0, center, radius);
    Ok(cost(
        &Rotation3::from_scaled_axis(Vector3::from(r10)),
        &pairs,
    ))
}

/// scipy's Huber scale of mrcal's fit, `(5°)²` in rad².
fn huber_scale() -> f64 {
    (5.0_f64.to_radians()).powi(2)
}

/// mrcal's rotation cost `½ f_s² Σ ρ((f_i/f_s)²)` with `f_i = 2(1 − (R v0)·v1)` and scipy's
/// Huber `ρ(z) = z` (z ≤ 1), `2√z − 1` beyond.
fn cost(rot: &Rotation3<f64>, pairs: &[(Vector3<f64>, Vector3<f64>)]) -> f64 {
    let fs = huber_scale();
    pairs
        .iter()
        .map(|(p, v)| {
            let f = 2.0 * (1.0 - (rot * p).dot(v));
            let z = (f / fs).powi(2);
            let rho = if z <= 1.0 { z } else { 2.0 * z.sqrt() - 1.0 };
            0.5 * fs * fs * rho
        })
        .sum()
}

/// Minimises [`cost`] by iteratively reweighted Gauss–Newton with a left-multiplied update
/// `R ← exp(δ)·R` (Levenberg damping when a step does not lower the cost). The residual's
/// gradient is `∂f/∂δ = −2 (R v0 × v1)ᵀ`.
fn fit_rotation(pairs: &[(Vector3<f64>, Vector3<f64>)]) -> Rotation3<f64> {
    let fs = huber_scale();
    let mut rot = Rotation3::identity();
    let mut c = cost(&rot, pairs);
    let mut lambda = 0.0;
    for _ in 0..500 {
        let mut jtj = Matrix3::zeros();
        let mut jtf = Vector3::zeros();
        for (p, v) in pairs {
            let rp = rot * p;
            let f = 2.0 * (1.0 - rp.dot(v));
            let z = (f / fs).powi(2);
            let wgt = if z <= 1.0 { 1.0 } else { 1.0 / z.sqrt() };
            let j = -2.0 * rp.cross(v);
            jtj += wgt * j * j.transpose();
            jtf += wgt * j * f;
        }
        let damped = jtj + Matrix3::from_diagonal_element(lambda * jtj.trace().max(1e-300));
        let Some(inv) = damped.try_inverse() else {
            break;
        };
        let delta = -(inv * jtf);
        let cand = Rotation3::from_scaled_axis(delta) * rot;
        let cc = cost(&cand, pairs);
        if cc <= c {
            rot = cand;
            let small = delta.norm() < 1e-15 || c - cc <= 1e-30 * c.max(1e-300);
            c = cc;
            lambda *= 0.1;
            if lambda < 1e-12 {
                lambda = 0.0;
            }
            if small {
                break;
            }
        } else {
            lambda = if lambda == 0.0 { 1e-6 } else { lambda * 10.0 };
            if lambda > 1e6 {
                break;
            }
        }
    }
    rot
}

#[cfg(test)]
mod unit {
    use super::*;

    #[test]
    fn grid_matches_mrcal_shape() {
        let (gw, gh, g) = sample_imager(60, None, 4000, 3000).unwrap();
        assert_eq!((gw, gh, g.len()), (60, 45, 2700));
        assert_eq!(g[59], [3999.0, 0.0]);
        assert_eq!(g[2699], [3999.0, 2999.0]);
    }
}
