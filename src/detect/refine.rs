//! Least-squares intensity-model refinement of a dot ellipse (template LSQ).
//!
//! The edge-point and gradient fits of [`super::coded`] use only the ~20 edge pixels of a small
//! dot, and each through a local derivative (noisy, biased by blur on a curved edge). This
//! module fits a model of the *grey values* of every pixel of a window around the dot instead,
//! the way close-range photogrammetry packages (PhotoModeler, Australis) refine their target
//! centres by least-squares template matching:
//!
//! `I(p) = (1 + g₁·ũ + g₂·ṽ) · (α + β · F(p))`, with `F(p) = Φ(−(d(p) + σ²κ/2) / σ)`,
//!
//! where `d(p)` is the signed distance of the pixel centre `p` to the ellipse (positive
//! outside; first-order: `(q − 1)·q / |M u|` with `q = √(uᵀ M u)`, `u = p − c`, exact for
//! circles), `Φ` the standard normal distribution function (an ellipse indicator blurred by a
//! Gaussian PSF of σ px, which also absorbs the pixel's box integration), `κ = 1/√(a b)` the
//! mean curvature of the edge (a blurred convex disc's half-level contour lies σ²κ/2 inside the
//! edge, so the axes are not shrunk by the blur), `α` the background, `β` the dot's contrast
//! (negative for dark dots) and `(g₁, g₂)` a linear illumination gradient across the window
//! (`ũ, ṽ` = pixel offset from the start centre over the start radius; multiplicative, as
//! illumination acts on reflectance). Ten parameters: centre `c`, shape `M` (symmetric 2 × 2,
//! `uᵀ M u = 1` on the ellipse), σ, α, β, g₁, g₂; Levenberg–Marquardt with Marquardt's
//! diagonal scaling, and Huber weights (k = 2.5 robust σ) so a small intrusion into the window
//! does not drag the centre.
//!
//! Pixel convention: OpenCV's, the centre of pixel (col, row) is at (col, row); the image is
//! read through a `pixel(col, row)` closure, so any image type can be used.

use super::ellipse::{conic_to_ellipse, Ellipse};
use nalgebra::{SMatrix, SVector};

/// Number of model parameters.
const NP: usize = 10;

/// Result of [`refine_dot_intensity`].
#[derive(Debug, Clone, Copy)]
pub(crate) struct IntensityFit {
    /// The refined dot ellipse (OpenCV pixel convention).
    pub ellipse: Ellipse,
    /// Standard error of each centre coordinate, px (from the fit's covariance scaled by the
    /// residual variance).
    pub sigma_centre_px: f64,
    /// Fitted blur σ, px (Gaussian PSF and pixel integration together).
    #[cfg_attr(not(test), allow(dead_code))]
    pub blur_px: f64,
}

/// Window and limits of the fit.
#[derive(Debug, Clone, Copy)]
pub(crate) struct RefineWindow {
    /// Outer limit of the window in units of the dot ellipse (`q ≤ q_max`): must stay inside
    /// the clean background around the dot (e.g. the gap before a code ring).
    pub q_max: f64,
    /// Pixels deeper inside the dot than this (px) are left out (they only inform the dot
    /// intensity; saves time on large dots).
    pub inner_band_px: f64,
    /// Pixels farther outside the dot than this (px) are left out (they only inform the
    /// background).
    pub outer_band_px: f64,
}

/// Refines the ellipse `e` of a dot (dark or bright, any size) by a least-squares fit of the
/// blurred-ellipse intensity model (see the module documentation) to the pixels of the window,
/// starting from the background `bg` and dot intensity `fg` (0–255 scale).
///
/// `pixel(col, row)` returns the grey value of a pixel or `None` outside the image; pixels
/// outside are skipped, and the fit is refused if more than 10 % of the window is outside.
/// Returns `None` when the fit does not converge to a plausible dot (centre moved by more than
/// 0.15·r + 0.3 px, axes changed by more than 25 %, blur outside (0.05, 0.6 r + 2) px, or the
/// contrast lost more than half of its start value or changed sign): the caller then keeps `e`.
/// Unless the first fit's centre is within [`RECENTRE_MIN_PX`] of the start, the fit is run a
/// second time on the window re-centred on the first result (warm-started from all of its
/// parameters and its Huber weights), so that the window's own asymmetry about the start
/// ellipse does not bias the centre.
#[must_use]
pub(crate) fn refine_dot_intensity(
    pixel: &dyn Fn(i64, i64) -> Option<f64>,
    e: &Ellipse,
    bg: f64,
    fg: f64,
    win: RefineWindow,
) -> Option<IntensityFit> {
    let (f1, p1, k1) = fit_once(pixel, e, bg, fg, win, None)?;
    let moved1 = ((f1.ellipse.cx - e.cx).powi(2) + (f1.ellipse.cy - e.cy).powi(2)).sqrt();
    let f2 = if moved1 < RECENTRE_MIN_PX {
        f1
    } else {
        fit_once(pixel, &f1.ellipse, bg, fg, win, Some((&p1, k1)))?.0
    };
    let (bg1, fg1) = (p1.alpha, p1.alpha + p1.beta);
    let r0 = (e.semi_major_px * e.semi_minor_px).sqrt();
    let moved = ((f2.ellipse.cx - e.cx).powi(2) + (f2.ellipse.cy - e.cy).powi(2)).sqrt();
    let plausible = moved <= 0.15 * r0 + 0.3
        && (f2.ellipse.semi_major_px / e.semi_major_px - 1.0).abs() <= 0.25
        && (f2.ellipse.semi_minor_px / e.semi_minor_px - 1.0).abs() <= 0.25
        && (fg1 - bg1) * (fg - bg) > 0.0
        && (fg1 - bg1).abs() >= 0.5 * (fg - bg).abs();
    plausible.then_some(f2)
}

/// A first fit's centre closer than this (px) to its start is not re-fitted on a re-centred
/// window: the window's asymmetry about the truth is then at most this, and its effect on the
/// centre (through the model error only) a small fraction of it.
const RECENTRE_MIN_PX: f64 = 0.02;

/// Convergence: the accepted step's squared length in units of the parameters' standard
/// errors (`δᵀ JᵀWJ δ / s²`) below this, i.e. a step of ≲ 0.03 σ.
const STEP_CHI2_TOL: f64 = 1e-3;

/// Huber reweightings of a cold fit (each after the fit converged with the previous weights).
const REWEIGHTS: usize = 2;

/// The parameters of a converged fit, for warm-starting the re-centred fit.
#[derive(Debug, Clone, Copy)]
struct FitParams {
    /// The parameter vector (`[cx, cy, m11, m12, m22, σ, α, β, g1, g2]`).
    p: [f64; NP],
    /// Reference point and radius of the illumination gradient's coordinates.
    cx0: f64,
    cy0: f64,
    r0: f64,
    /// Background α and contrast β.
    alpha: f64,
    beta: f64,
}

/// Fixed quantities of one fit: the gradient's reference point and scale, the fallback
/// curvature.
#[derive(Debug, Clone, Copy)]
struct FitRef {
    cx0: f64,
    cy0: f64,
    inv_r0: f64,
    kappa: f64,
}

/// Per-pixel buffers of one evaluation: residuals and Jacobian rows.
#[derive(Default)]
struct EvalBuf {
    res: Vec<f64>,
    jac: Vec<[f64; NP]>,
}

/// Huber weights (k = 2.5 robust σ, by the MAD) from residuals; returns k.
fn huber_weights(res: &[f64], weights: &mut [f64], scratch: &mut Vec<f64>) -> f64 {
    scratch.clear();
    scratch.extend(res.iter().map(|r| r.abs()));
    let mid = scratch.len() / 2;
    let (_, &mut med, _) = scratch.select_nth_unstable_by(mid, f64::total_cmp);
    let k = 2.5 * (1.4826 * med).max(1e-3);
    apply_huber(res, weights, k);
    k
}

fn apply_huber(res: &[f64], weights: &mut [f64], k: f64) {
    for (w, r) in weights.iter_mut().zip(res) {
        *w = if r.abs() <= k { 1.0 } else { k / r.abs() };
    }
}

/// Weighted cost `Σ wᵢ rᵢ²` (summed in the order of [`normal_from`], so the two agree exactly).
fn weighted_cost(res: &[f64], w: &[f64]) -> f64 {
    let mut cost = 0.0;
    for (&r, &wi) in res.iter().zip(w) {
        cost += wi * r * r;
    }
    cost
}

/// Weighted cost and normal equations from stored residuals and Jacobian rows.
///
/// `JᵀWJ` is accumulated column by column of its lower triangle, the pixel loop inside: the
/// (at most 10) accumulators of a column stay in registers (vectorised in pairs) instead of
/// being loaded and stored for every pixel. Every entry is the same sum of the same products
/// `(wᵢ·j[a])·j[b]` in the same (pixel) order as the row-wise form `normal_from_reference`
/// (the unit test `normal_from_equals_the_reference_bit_for_bit`), so the result is the
/// same, bit for bit; the upper triangle is mirrored from it.
fn normal_from(buf: &EvalBuf, w: &[f64]) -> (f64, Normal) {
    let mut cost = 0.0;
    for (&r, &wi) in buf.res.iter().zip(w) {
        cost += wi * r * r;
    }
    // The columns below are written out for the ten parameters.
    const _: () = assert!(NP == 10);
    // `tri[a·NP + b]` (b ≥ a) is entry (b, a) of the column-major matrix.
    let mut tri = [0.0f64; NP * NP];
    let mut jtr = [0.0f64; NP];
    macro_rules! column {
        ($a:literal) => {{
            let mut acc = [0.0f64; NP - $a];
            let mut acc_r = 0.0f64;
            for ((&r, j), &wi) in buf.res.iter().zip(&buf.jac).zip(w) {
                let wa = wi * j[$a];
                for (t, &jb) in acc.iter_mut().zip(&j[$a..]) {
                    *t += wa * jb;
                }
                acc_r += wa * r;
            }
            tri[$a * NP + $a..($a + 1) * NP].copy_from_slice(&acc);
            jtr[$a] = acc_r;
        }};
    }
    column!(0);
    column!(1);
    column!(2);
    column!(3);
    column!(4);
    column!(5);
    column!(6);
    column!(7);
    column!(8);
    column!(9);
    let mut jtj = SMatrix::<f64, NP, NP>::from_column_slice(&tri);
    for a in 0..NP {
        for b in a + 1..NP {
            jtj[(a, b)] = jtj[(b, a)];
        }
    }
    (cost, (jtj, SVector::<f64, NP>::from_column_slice(&jtr)))
}

/// The row-wise form of [`normal_from`] (upper triangle, mirrored): the reference of its test.
#[cfg(test)]
fn normal_from_reference(buf: &EvalBuf, w: &[f64]) -> (f64, Normal) {
    let mut cost = 0.0;
    let mut jtj = SMatrix::<f64, NP, NP>::zeros();
    let mut jtr = SVector::<f64, NP>::zeros();
    for ((&r, j), &wi) in buf.res.iter().zip(&buf.jac).zip(w) {
        cost += wi * r * r;
        for a in 0..NP {
            let wa = wi * j[a];
            for b in a..NP {
                jtj[(a, b)] += wa * j[b];
            }
            jtr[a] += wa * r;
        }
    }
    for a in 0..NP {
        for b in 0..a {
            jtj[(a, b)] = jtj[(b, a)];
        }
    }
    (cost, (jtj, jtr))
}

/// One Levenberg–Marquardt fit on the window around `e`, cold (from `bg`, `fg`, blur 0.9 px,
/// no gradient; unit weights, reweighted by Huber after each convergence, [`REWEIGHTS`] times)
/// or warm (from a previous fit's parameters, Huber weights from its threshold `k` at once).
/// Stops when the step is below [`STEP_CHI2_TOL`] in units of the parameters' standard errors
/// after the last reweighting: an accepted step, or the first, nearly undamped (λ ≤ 1e-2) step
/// proposed in an iteration, which is then not evaluated (the fit has converged; leaving out a
/// step of ≲ 0.03 σ). Rejected trial steps cost one model evaluation and the weighted sum of
/// squares, no normal equations. Also returns the parameters and the Huber threshold.
fn fit_once(
    pixel: &dyn Fn(i64, i64) -> Option<f64>,
    e: &Ellipse,
    bg: f64,
    fg: f64,
    win: RefineWindow,
    warm: Option<(&FitParams, f64)>,
) -> Option<(IntensityFit, FitParams, f64)> {
    let r0 = (e.semi_major_px * e.semi_minor_px).sqrt();
    if !(r0 > 0.5) || !(win.q_max > 1.0) {
        return None;
    }
    let q0 = e.conic();
    let m0 = [q0[0], 0.5 * q0[1], q0[2]];
    let (cx0, cy0) = (e.cx, e.cy);
    let rf = FitRef {
        cx0,
        cy0,
        inv_r0: 1.0 / r0,
        kappa: 1.0 / r0,
    };
    // Window: pixel centres with q ≤ q_max and d ≥ −inner_band_px (first-order distance).
    let reach = e.semi_major_px * win.q_max + 1.0;
    let (xa, xb) = ((cx0 - reach).floor() as i64, (cx0 + reach).ceil() as i64);
    let (ya, yb) = ((cy0 - reach).floor() as i64, (cy0 + reach).ceil() as i64);
    let mut pix: Vec<(f64, f64, f64)> = Vec::new();
    let mut outside = 0usize;
    let qmax2 = win.q_max * win.q_max;
    for row in ya..=yb {
        for col in xa..=xb {
            let (x, y) = (col as f64, row as f64);
            let (ux, uy) = (x - cx0, y - cy0);
            let qq2 = m0[0] * ux * ux + 2.0 * m0[1] * ux * uy + m0[2] * uy * uy;
            if !(qq2 <= qmax2) {
                continue;
            }
            let d = signed_distance(&[cx0, cy0, m0[0], m0[1], m0[2]], x, y);
            if d < -win.inner_band_px || d > win.outer_band_px {
                continue;
            }
            match pixel(col, row) {
                Some(v) => pix.push((x, y, v)),
                None => outside += 1,
            }
        }
    }
    let n = pix.len();
    if n < 3 * NP || outside * 10 > n + outside {
        return None;
    }
    let beta0 = fg - bg;
    // p = [cx, cy, m11, m12, m22, σ, α, β, g1, g2]
    let mut p = match warm {
        None => [cx0, cy0, m0[0], m0[1], m0[2], 0.9, bg, beta0, 0.0, 0.0],
        Some((w, _)) => {
            // Same model, gradient re-expressed about the new reference point and radius:
            // 1 + g·(x − c)/r = s·(1 + g'·(x − c')/r'), s = 1 + g·(c' − c)/r, g' = g·r'/(r s).
            let s = 1.0 + w.p[8] * (cx0 - w.cx0) / w.r0 + w.p[9] * (cy0 - w.cy0) / w.r0;
            if !(s > 0.5) {
                return None;
            }
            let gs = r0 / (w.r0 * s);
            let mut p = w.p;
            p[6] *= s;
            p[7] *= s;
            p[8] *= gs;
            p[9] *= gs;
            p
        }
    };
    let mut weights = vec![1.0; n];
    let mut scratch = Vec::new();
    let mut cur = EvalBuf::default();
    let mut trial = EvalBuf::default();
    evaluate(&pix, &p, &rf, &mut cur);
    let mut k_huber = f64::INFINITY;
    let mut reweights = 0;
    if let Some((_, k)) = warm {
        k_huber = k;
        apply_huber(&cur.res, &mut weights, k);
        reweights = REWEIGHTS;
    }
    let (mut cost, mut normal) = normal_from(&cur, &weights);
    let mut lambda = 1e-3;
    for _ in 0..40 {
        let (jtj, jtr) = normal;
        let s2 = cost / ((n as f64) - NP as f64).max(1.0);
        let mut improved = false;
        let mut step_chi2 = f64::INFINITY;
        let mut first_trial = true;
        let mut converged_here = false;
        for _ in 0..8 {
            let mut a = jtj;
            for i in 0..NP {
                a[(i, i)] += lambda * jtj[(i, i)].max(1e-12);
            }
            let Some(ch) = a.cholesky() else {
                lambda *= 10.0;
                continue;
            };
            let dp = ch.solve(&jtr);
            let mut pn = p;
            for i in 0..NP {
                pn[i] += dp[i];
            }
            if !(pn[5] > 0.02) || !shape_ok(&pn) {
                lambda *= 10.0;
                continue;
            }
            let chi2 = (dp.transpose() * jtj * dp)[(0, 0)] / s2.max(1e-12);
            if first_trial && lambda <= 1e-2 && chi2 < STEP_CHI2_TOL {
                // The nearly undamped step is already below the convergence tolerance: the fit
                // has converged, without evaluating the model once more for a step ≲ 0.03 σ.
                converged_here = true;
                break;
            }
            first_trial = false;
            evaluate(&pix, &pn, &rf, &mut trial);
            // The cost first (same summation order as `normal_from`), the normal equations
            // only for an accepted step.
            let cn = weighted_cost(&trial.res, &weights);
            if cn < cost {
                step_chi2 = chi2;
                p = pn;
                let (cn2, nn) = normal_from(&trial, &weights);
                cost = cn2;
                normal = nn;
                std::mem::swap(&mut cur, &mut trial);
                lambda = (lambda * 0.3).max(1e-9);
                improved = true;
                break;
            }
            lambda *= 10.0;
        }
        let converged = converged_here || !improved || step_chi2 < STEP_CHI2_TOL;
        if !converged {
            continue;
        }
        if reweights >= REWEIGHTS {
            break;
        }
        // Huber weights from the current residuals, then continue with them.
        k_huber = huber_weights(&cur.res, &mut weights, &mut scratch);
        reweights += 1;
        (cost, normal) = normal_from(&cur, &weights);
        lambda = lambda.max(1e-3);
    }
    // Covariance at the solution.
    let jtj = normal.0;
    let sw: f64 = weights.iter().sum();
    let s2 = cost / (sw - NP as f64).max(1.0);
    let cov = jtj.cholesky()?.inverse();
    let sigma_centre_px = (0.5 * s2 * (cov[(0, 0)] + cov[(1, 1)])).sqrt();
    let [cx, cy, m11, m12, m22, sigma, alpha, beta, _, _] = p;
    let conic = [
        m11,
        2.0 * m12,
        m22,
        -2.0 * (m11 * cx + m12 * cy),
        -2.0 * (m12 * cx + m22 * cy),
        m11 * cx * cx + 2.0 * m12 * cx * cy + m22 * cy * cy - 1.0,
    ];
    let ne = conic_to_ellipse(&conic)?;
    let moved = ((cx - cx0).powi(2) + (cy - cy0).powi(2)).sqrt();
    let plausible = moved <= 0.15 * r0 + 0.3
        && (ne.semi_major_px / e.semi_major_px - 1.0).abs() <= 0.25
        && (ne.semi_minor_px / e.semi_minor_px - 1.0).abs() <= 0.25
        && sigma > 0.05
        && sigma < 0.6 * r0 + 2.0
        && beta * beta0 > 0.0
        && beta.abs() >= 0.5 * beta0.abs()
        && sigma_centre_px.is_finite();
    if !plausible {
        return None;
    }
    Some((
        IntensityFit {
            ellipse: ne,
            sigma_centre_px,
            blur_px: sigma,
        },
        FitParams {
            p,
            cx0,
            cy0,
            r0,
            alpha,
            beta,
        },
        k_huber,
    ))
}

/// Upper bound (px) of the perspective (eccentricity) bias of a circle's ellipse centre: a
/// circle of image radius `r` px seen with its plane tilted by θ from the image plane has its
/// ellipse centre ≈ r²·sin θ·cos θ / f px away from the image of its centre. θ comes from the
/// ellipse's axis ratio (cos θ ≈ minor/major), and f is bounded below by a quarter of the
/// larger image dimension (a field of view up to ~127°), as the detector does not know the
/// camera.
#[must_use]
pub(crate) fn eccentricity_bound_px(e: &Ellipse, image_max_dim_px: f64) -> f64 {
    let cos_t = (e.semi_minor_px / e.semi_major_px).clamp(0.0, 1.0);
    let sin_t = (1.0 - cos_t * cos_t).sqrt();
    let f_min = (0.25 * image_max_dim_px).max(1.0);
    e.semi_major_px * e.semi_major_px * sin_t * cos_t / f_min
}

/// Whether a ring-based eccentricity correction of size `shift_px` with standard error
/// `sigma_px` should be applied to a dot whose bias is at most `bound_px`
/// ([`eccentricity_bound_px`]): only when the bias it can remove is at least as large as the
/// noise it adds, and the correction is not larger than the bias could be (3σ allowance).
#[must_use]
pub(crate) fn eccentricity_worth_applying(shift_px: f64, sigma_px: f64, bound_px: f64) -> bool {
    bound_px >= sigma_px && shift_px <= bound_px + 3.0 * sigma_px
}

/// Whether the shape matrix is positive definite.
fn shape_ok(p: &[f64; NP]) -> bool {
    p[2] > 0.0 && p[4] > 0.0 && p[2] * p[4] - p[3] * p[3] > 0.0
}

/// First-order signed distance (px, positive outside) of (x, y) to the ellipse
/// `g = [cx, cy, m11, m12, m22]`: `(q − 1)·q/|M u|`, exact for circles. (One more projection
/// step at the estimated foot point did not reduce the centre error on rendered ellipses.)
#[inline]
fn signed_distance(g: &[f64; 5], x: f64, y: f64) -> f64 {
    let (ux, uy) = (x - g[0], y - g[1]);
    let mx = g[2] * ux + g[3] * uy;
    let my = g[3] * ux + g[4] * uy;
    let q2 = ux * mx + uy * my;
    let q = q2.max(0.0).sqrt();
    let gm = (mx * mx + my * my).sqrt();
    if gm < 1e-12 {
        // At the centre: the distance to the edge along the minor axis (largest eigenvalue).
        let tr = g[2] + g[4];
        let disc = ((g[2] - g[4]).powi(2) + 4.0 * g[3] * g[3]).sqrt();
        return -1.0 / (0.5 * (tr + disc)).sqrt();
    }
    (q - 1.0) * q / gm
}

/// The derivatives of [`signed_distance`] with respect to `g = [cx, cy, m11, m12, m22]`:
/// with `u = p − c`, `m = M u`, `q² = uᵀ M u`, `d = (q² − q)/|m|`,
/// `∂d = ((2q − 1)·∂q − d·∂|m|)/|m|`. `None` at the centre (`M u ≈ 0`), where the caller
/// differentiates numerically. (`model_grad` computes the same fused with the model; this
/// separate form is the tests' reference.)
#[cfg(test)]
fn signed_distance_grad(g: &[f64; 5], x: f64, y: f64) -> Option<[f64; 5]> {
    let (ux, uy) = (x - g[0], y - g[1]);
    let mx = g[2] * ux + g[3] * uy;
    let my = g[3] * ux + g[4] * uy;
    let q2 = ux * mx + uy * my;
    let gm = (mx * mx + my * my).sqrt();
    if gm < 1e-12 || !(q2 > 0.0) {
        return None;
    }
    let q = q2.sqrt();
    let d = (q - 1.0) * q / gm;
    let dq2 = [-2.0 * mx, -2.0 * my, ux * ux, 2.0 * ux * uy, uy * uy];
    let dmx = [-g[2], -g[3], ux, uy, 0.0];
    let dmy = [-g[3], -g[4], 0.0, ux, uy];
    let mut out = [0.0; 5];
    for k in 0..5 {
        let dq = dq2[k] / (2.0 * q);
        let dgm = (mx * dmx[k] + my * dmy[k]) / gm;
        out[k] = ((2.0 * q - 1.0) * dq - d * dgm) / gm;
    }
    Some(out)
}

/// Curvature (1/px) of the ellipse `g` near (x, y): the curvature of the level set
/// `uᵀ M u = q²` through the point, times q (the level sets are scaled copies).
#[inline]
fn local_curvature(g: &[f64; 5], x: f64, y: f64) -> Option<f64> {
    let (ux, uy) = (x - g[0], y - g[1]);
    let mx = g[2] * ux + g[3] * uy;
    let my = g[3] * ux + g[4] * uy;
    let q = (ux * mx + uy * my).max(0.0).sqrt();
    let n2 = mx * mx + my * my;
    if n2 < 1e-18 || q < 0.2 {
        return None;
    }
    // Level-set curvature (|∇f|² tr H − ∇fᵀ H ∇f)/|∇f|³ with ∇f = 2 M u, H = 2 M.
    let tr = g[2] + g[4];
    let hq = g[2] * mx * mx + 2.0 * g[3] * mx * my + g[4] * my * my;
    Some((n2 * tr - hq) / (n2 * n2.sqrt()) * q)
}

/// Signed distance of (x, y) to the ellipse `g`, its local curvature (`kappa0` where it is not
/// defined) and the distance's derivatives with respect to `g` (`None` at the centre): what
/// [`signed_distance`], [`local_curvature`] and `signed_distance_grad` compute, fused (one
/// square root for q, one for |M u|).
#[inline]
fn geometry(g: &[f64; 5], x: f64, y: f64, kappa0: f64) -> (f64, f64, Option<[f64; 5]>) {
    let (ux, uy) = (x - g[0], y - g[1]);
    let mx = g[2] * ux + g[3] * uy;
    let my = g[3] * ux + g[4] * uy;
    let q2 = ux * mx + uy * my;
    let gm2 = mx * mx + my * my;
    let gm = gm2.sqrt();
    if gm < 1e-12 || !(q2 > 0.0) {
        (
            signed_distance(g, x, y),
            local_curvature(g, x, y).unwrap_or(kappa0),
            None,
        )
    } else {
        let q = q2.sqrt();
        let inv_gm = 1.0 / gm;
        let d = (q - 1.0) * q * inv_gm;
        let kappa = if q < 0.2 {
            kappa0
        } else {
            let tr = g[2] + g[4];
            let hq = g[2] * mx * mx + 2.0 * g[3] * mx * my + g[4] * my * my;
            (gm2 * tr - hq) * inv_gm * inv_gm * inv_gm * q
        };
        let a = (2.0 * q - 1.0) / (2.0 * q) * inv_gm;
        let b = d * inv_gm * inv_gm;
        // ∂d = a·∂q² − b·(mx ∂mx + my ∂my).
        let dd = [
            a * (-2.0 * mx) - b * (mx * -g[2] + my * -g[3]),
            a * (-2.0 * my) - b * (mx * -g[3] + my * -g[4]),
            a * (ux * ux) - b * (mx * ux),
            a * (2.0 * ux * uy) - b * (mx * uy + my * ux),
            a * (uy * uy) - b * (my * uy),
        ];
        (d, kappa, Some(dd))
    }
}

/// Model value at (x, y); the partial derivatives of the value with respect to the parameters
/// are written to `jac` (leaving out the curvature term's dependence on the geometry, as a
/// Gauss–Newton approximation). One `exp` per pixel (shared by Φ and its density).
#[inline]
fn model_grad(p: &[f64; NP], x: f64, y: f64, rf: &FitRef, jac: &mut [f64; NP]) -> f64 {
    let g = [p[0], p[1], p[2], p[3], p[4]];
    let (d, kappa, dd) = geometry(&g, x, y, rf.kappa);
    let s = p[5];
    let inv_s = 1.0 / s;
    let z = d * inv_s + 0.5 * s * kappa;
    let (f, phi) = phi_tail(z); // Φ(−z) and the normal density at z
    let (ut, vt) = ((x - rf.cx0) * rf.inv_r0, (y - rf.cy0) * rf.inv_r0);
    let gl = 1.0 + p[8] * ut + p[9] * vt;
    let pv = p[6] + p[7] * f;
    let val = gl * pv;
    let di_dz = -gl * p[7] * phi;
    if let Some(dd) = dd {
        for k in 0..5 {
            jac[k] = di_dz * dd[k] * inv_s;
        }
    } else {
        // At the centre itself: numerical derivatives of d.
        let scale = [1.0, 1.0, p[2].abs(), p[2].abs(), p[4].abs()];
        for k in 0..5 {
            let h = 1e-6 * scale[k].max(1e-12);
            let mut gp = g;
            let mut gn = g;
            gp[k] += h;
            gn[k] -= h;
            let ddk = (signed_distance(&gp, x, y) - signed_distance(&gn, x, y)) / (2.0 * h);
            jac[k] = di_dz * ddk * inv_s;
        }
    }
    jac[5] = di_dz * (-d * inv_s * inv_s + 0.5 * kappa);
    jac[6] = gl;
    jac[7] = gl * f;
    jac[8] = ut * pv;
    jac[9] = vt * pv;
    val
}

type Normal = (SMatrix<f64, NP, NP>, SVector<f64, NP>);

/// Residuals and Jacobian rows of the model with parameters `p` at every window pixel.
fn evaluate(pix: &[(f64, f64, f64)], p: &[f64; NP], rf: &FitRef, out: &mut EvalBuf) {
    out.res.clear();
    out.jac.clear();
    out.res.reserve(pix.len());
    out.jac.reserve(pix.len());
    for &(x, y, v) in pix {
        let mut j = [0.0; NP];
        let m = model_grad(p, x, y, rf, &mut j);
        out.res.push(v - m);
        out.jac.push(j);
    }
}

/// `(Φ(−z), φ(z))`: the upper tail of the standard normal distribution and its density, with
/// one `exp` (Abramowitz & Stegun 7.1.26 for erfc, |absolute error| < 1.5e-7, i.e. < 4e-5
/// grey levels at full 8-bit contrast). Beyond |z| = 8.5 the tail is below 1e-17 and is
/// returned as 0 or 1 (density 0) without `exp`.
#[inline]
fn phi_tail(z: f64) -> (f64, f64) {
    let az = z.abs();
    if az > 8.5 {
        return (if z > 0.0 { 0.0 } else { 1.0 }, 0.0);
    }
    let e = (-0.5 * z * z).exp();
    let t = 1.0 / (1.0 + 0.327_591_1 * az * std::f64::consts::FRAC_1_SQRT_2);
    let poly = t
        * (0.254_829_592
            + t * (-0.284_496_736
                + t * (1.421_413_741 + t * (-1.453_152_027 + t * 1.061_405_429))));
    let upper = 0.5 * poly * e; // Φ(−|z|)
    let f = if z >= 0.0 { upper } else { 1.0 - upper };
    (
        f,
        e * (0.5 * std::f64::consts::FRAC_2_SQRT_PI * std::f64::consts::FRAC_1_SQRT_2),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detect::test_rng::Lcg;

    /// Renders a blurred ellipse by supersampling (16 × 16 per pixel) and a separable
    /// Gaussian, independently of the model's erf form.
    fn render(w: usize, h: usize, e: &Ellipse, sigma: f64, bg: f64, fg: f64) -> Vec<f64> {
        let n = 16;
        let q = e.conic();
        let mut img = vec![0.0; w * h];
        for row in 0..h {
            for col in 0..w {
                let mut inside = 0;
                for i in 0..n {
                    for j in 0..n {
                        let x = col as f64 - 0.5 + (i as f64 + 0.5) / n as f64;
                        let y = row as f64 - 0.5 + (j as f64 + 0.5) / n as f64;
                        let v =
                            q[0] * x * x + q[1] * x * y + q[2] * y * y + q[3] * x + q[4] * y + q[5];
                        if v < 0.0 {
                            inside += 1;
                        }
                    }
                }
                let f = f64::from(inside) / (n * n) as f64;
                img[row * w + col] = bg + (fg - bg) * f;
            }
        }
        let rad = (4.0 * sigma).ceil() as i64;
        let k: Vec<f64> = (-rad..=rad)
            .map(|i| (-(i as f64).powi(2) / (2.0 * sigma * sigma)).exp())
            .collect();
        let ks: f64 = k.iter().sum();
        let blur = |src: &[f64], dx: i64, dy: i64| -> Vec<f64> {
            let mut out = vec![0.0; w * h];
            for row in 0..h as i64 {
                for col in 0..w as i64 {
                    let mut acc = 0.0;
                    for (t, kv) in (-rad..=rad).zip(&k) {
                        let c = (col + t * dx).clamp(0, w as i64 - 1);
                        let r = (row + t * dy).clamp(0, h as i64 - 1);
                        acc += kv * src[(r as usize) * w + c as usize];
                    }
                    out[(row as usize) * w + col as usize] = acc / ks;
                }
            }
            out
        };
        let tmp = blur(&img, 1, 0);
        blur(&tmp, 0, 1)
    }

    #[test]
    fn recovers_small_blurred_ellipse_centre() {
        let (w, h) = (24usize, 24usize);
        for (k, (cx, cy, a, b, ang)) in [
            (11.3, 12.7, 3.2, 2.4, 0.4),
            (12.05, 11.55, 3.0, 3.0, 0.0),
            (11.8, 12.2, 4.5, 2.0, 2.0),
        ]
        .into_iter()
        .enumerate()
        {
            let truth = Ellipse {
                cx,
                cy,
                semi_major_px: a,
                semi_minor_px: b,
                angle_rad: ang,
            };
            let img = render(w, h, &truth, 0.8, 200.0, 30.0);
            let pixel = |c: i64, r: i64| -> Option<f64> {
                (c >= 0 && r >= 0 && (c as usize) < w && (r as usize) < h)
                    .then(|| img[r as usize * w + c as usize])
            };
            // Noise-free: what remains is model error (first-order distance, erf edge on a
            // curved boundary) and the reference renderer's own integration error.
            // Start off by a few tenths of a pixel and 10 % in size.
            let start = Ellipse {
                cx: cx + 0.2,
                cy: cy - 0.15,
                semi_major_px: a * 1.1,
                semi_minor_px: b * 0.95,
                angle_rad: ang + 0.1,
            };
            let fit = refine_dot_intensity(
                &pixel,
                &start,
                190.0,
                40.0,
                RefineWindow {
                    q_max: 1.8,
                    inner_band_px: 100.0,
                    outer_band_px: 100.0,
                },
            )
            .unwrap_or_else(|| panic!("case {k}: no fit"));
            let err = ((fit.ellipse.cx - cx).powi(2) + (fit.ellipse.cy - cy).powi(2)).sqrt();
            assert!(err < 0.012, "case {k}: centre error {err} px");
            assert!(
                (fit.ellipse.semi_major_px - a).abs() < 0.06
                    && (fit.ellipse.semi_minor_px - b).abs() < 0.06,
                "case {k}: axes {:?} vs {a}, {b}",
                fit.ellipse
            );
            assert!(
                fit.blur_px > 0.6 && fit.blur_px < 1.1,
                "blur {}",
                fit.blur_px
            );
        }
    }

    #[test]
    fn signed_distance_gradient_matches_finite_differences() {
        let g = [10.3, 7.9, 0.09, -0.02, 0.05];
        for (x, y) in [
            (14.0, 8.0),
            (10.0, 3.0),
            (6.5, 12.0),
            (11.0, 8.5),
            (20.0, 1.0),
        ] {
            let an = signed_distance_grad(&g, x, y).expect("not at the centre");
            for k in 0..5 {
                let h = 1e-5 * if k < 2 { 1.0 } else { g[k].abs() };
                let (mut gp, mut gm) = (g, g);
                gp[k] += h;
                gm[k] -= h;
                let num = (signed_distance(&gp, x, y) - signed_distance(&gm, x, y)) / (2.0 * h);
                assert!(
                    (an[k] - num).abs() <= 1e-6 * (1.0 + num.abs()),
                    "({x}, {y}) parameter {k}: analytic {} vs numerical {num}",
                    an[k]
                );
            }
        }
        assert!(signed_distance_grad(&g, g[0], g[1]).is_none());
    }

    #[test]
    fn phi_tail_matches_known_values() {
        // Φ(−z) = erfc(z/√2)/2 from Abramowitz & Stegun's erfc table; density φ(z) exactly.
        for (x, v) in [
            (0.0, 1.0),
            (0.5, 0.479_500_122),
            (1.0, 0.157_299_207),
            (2.0, 0.004_677_735),
            (-1.0, 1.842_700_793),
        ] {
            let z = x * std::f64::consts::SQRT_2;
            let (f, phi) = phi_tail(z);
            assert!((2.0 * f - v).abs() < 3e-7, "erfc({x})");
            let dens = (-0.5 * z * z).exp() / (2.0 * std::f64::consts::PI).sqrt();
            assert!((phi - dens).abs() < 1e-15, "density at {z}");
        }
        assert_eq!(phi_tail(9.0), (0.0, 0.0));
        assert_eq!(phi_tail(-9.0), (1.0, 0.0));
    }

    #[test]
    fn model_jacobian_matches_finite_differences() {
        let p = [
            10.3, 7.9, 0.09, -0.02, 0.05, 0.85, 190.0, -150.0, 0.03, -0.02,
        ];
        let rf = FitRef {
            cx0: 10.0,
            cy0: 8.0,
            inv_r0: 0.25,
            kappa: 0.25,
        };
        let mut jac = [0.0; NP];
        let mut scratch = [0.0; NP];
        for (x, y) in [
            (14.0, 8.0),
            (10.0, 3.0),
            (6.5, 12.0),
            (11.0, 8.5),
            (13.0, 10.0),
        ] {
            model_grad(&p, x, y, &rf, &mut jac);
            // Photometric parameters and blur (exact derivatives; the geometric ones are
            // checked through `geometry` below).
            for k in 5..NP {
                let h = 1e-6 * p[k].abs().max(1e-3);
                let (mut pp, mut pm) = (p, p);
                pp[k] += h;
                pm[k] -= h;
                let num = (model_grad(&pp, x, y, &rf, &mut scratch)
                    - model_grad(&pm, x, y, &rf, &mut scratch))
                    / (2.0 * h);
                // The tail approximation's derivative differs from the exact density by ~1e-5.
                assert!(
                    (jac[k] - num).abs() <= 1e-4 * (1.0 + num.abs()),
                    "({x}, {y}) parameter {k}: analytic {} vs numerical {num}",
                    jac[k]
                );
            }
        }
    }

    #[test]
    fn fused_geometry_matches_separate_functions() {
        let g = [10.3, 7.9, 0.09, -0.02, 0.05];
        for (x, y) in [
            (14.0, 8.0),
            (10.0, 3.0),
            (6.5, 12.0),
            (11.0, 8.5),
            (20.0, 1.0),
        ] {
            let (d, kappa, dd) = geometry(&g, x, y, 0.25);
            assert!((d - signed_distance(&g, x, y)).abs() < 1e-12);
            let kr = local_curvature(&g, x, y).unwrap_or(0.25);
            assert!((kappa - kr).abs() < 1e-12, "curvature {kappa} vs {kr}");
            let (dd, dr) = (
                dd.expect("not at the centre"),
                signed_distance_grad(&g, x, y),
            );
            let dr = dr.expect("not at the centre");
            for k in 0..5 {
                assert!((dd[k] - dr[k]).abs() <= 1e-12 * (1.0 + dr[k].abs()), "{k}");
            }
        }
        let (d, _, dd) = geometry(&g, g[0], g[1], 0.25);
        assert!(dd.is_none() && (d - signed_distance(&g, g[0], g[1])).abs() < 1e-12);
    }

    /// The column-wise lower-triangle accumulation of `normal_from` gives the row-wise
    /// reference's cost, `JᵀWJ` and `JᵀWr` bit for bit (random residuals, Jacobian rows of
    /// mixed magnitudes and signs, Huber-like weights; 0 to 400 pixels).
    #[test]
    fn normal_from_equals_the_reference_bit_for_bit() {
        let mut rng = Lcg(11);
        let mut rnd = move || rng.next() - 0.5;
        for n in [0usize, 1, 2, 7, 31, 150, 400] {
            let mut buf = EvalBuf::default();
            let mut w = Vec::new();
            for _ in 0..n {
                buf.res.push(40.0 * rnd());
                let mut j = [0.0; NP];
                for (k, v) in j.iter_mut().enumerate() {
                    *v = rnd() * 10f64.powi(k as i32 % 5 - 2);
                }
                buf.jac.push(j);
                w.push(if rnd() > 0.3 { 1.0 } else { 0.5 + rnd() });
            }
            let (c, (m, v)) = normal_from(&buf, &w);
            let (cr, (mr, vr)) = normal_from_reference(&buf, &w);
            assert_eq!(c.to_bits(), cr.to_bits(), "cost, n = {n}");
            for (a, b) in m.iter().zip(mr.iter()) {
                assert_eq!(a.to_bits(), b.to_bits(), "JtWJ, n = {n}");
            }
            for (a, b) in v.iter().zip(vr.iter()) {
                assert_eq!(a.to_bits(), b.to_bits(), "JtWr, n = {n}");
            }
        }
    }
}
