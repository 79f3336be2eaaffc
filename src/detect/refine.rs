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
/// The fit is run twice, the second time on the window re-centred on the first result, so
/// that the window's own asymmetry about the start ellipse does not bias the centre.
#[must_use]
pub(crate) fn refine_dot_intensity(
    pixel: &dyn Fn(i64, i64) -> Option<f64>,
    e: &Ellipse,
    bg: f64,
    fg: f64,
    win: RefineWindow,
) -> Option<IntensityFit> {
    let (f1, bg1, fg1) = fit_once(pixel, e, bg, fg, win)?;
    let (f2, _, _) = fit_once(pixel, &f1.ellipse, bg1, fg1, win)?;
    let r0 = (e.semi_major_px * e.semi_minor_px).sqrt();
    let moved = ((f2.ellipse.cx - e.cx).powi(2) + (f2.ellipse.cy - e.cy).powi(2)).sqrt();
    let plausible = moved <= 0.15 * r0 + 0.3
        && (f2.ellipse.semi_major_px / e.semi_major_px - 1.0).abs() <= 0.25
        && (f2.ellipse.semi_minor_px / e.semi_minor_px - 1.0).abs() <= 0.25
        && (fg1 - bg1) * (fg - bg) > 0.0
        && (fg1 - bg1).abs() >= 0.5 * (fg - bg).abs();
    plausible.then_some(f2)
}

/// One Levenberg–Marquardt fit on the window around `e`; also returns the fitted background
/// and dot intensities (α and α + β).
fn fit_once(
    pixel: &dyn Fn(i64, i64) -> Option<f64>,
    e: &Ellipse,
    bg: f64,
    fg: f64,
    win: RefineWindow,
) -> Option<(IntensityFit, f64, f64)> {
    let r0 = (e.semi_major_px * e.semi_minor_px).sqrt();
    if !(r0 > 0.5) || !(win.q_max > 1.0) {
        return None;
    }
    let q0 = e.conic();
    let m0 = [q0[0], 0.5 * q0[1], q0[2]];
    let (cx0, cy0) = (e.cx, e.cy);
    let kappa = 1.0 / r0;
    // Window: pixel centres with q ≤ q_max and d ≥ −inner_band_px (first-order distance).
    let reach = e.semi_major_px * win.q_max + 1.0;
    let (xa, xb) = ((cx0 - reach).floor() as i64, (cx0 + reach).ceil() as i64);
    let (ya, yb) = ((cy0 - reach).floor() as i64, (cy0 + reach).ceil() as i64);
    let mut pix: Vec<(f64, f64, f64)> = Vec::new();
    let mut outside = 0usize;
    for row in ya..=yb {
        for col in xa..=xb {
            let (x, y) = (col as f64, row as f64);
            let (ux, uy) = (x - cx0, y - cy0);
            let qq = (m0[0] * ux * ux + 2.0 * m0[1] * ux * uy + m0[2] * uy * uy).sqrt();
            if qq > win.q_max {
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
    // p = [cx, cy, m11, m12, m22, σ, α, β, g1, g2]
    let mut p = [cx0, cy0, m0[0], m0[1], m0[2], 0.9, bg, fg - bg, 0.0, 0.0];
    let beta0 = fg - bg;
    let mut weights = vec![1.0; n];
    let mut lambda = 1e-3;
    let (mut cost, _) = evaluate(&pix, &p, &weights, cx0, cy0, r0, kappa, false);
    // The normal equations at `p` with the current weights, when already known: an accepted
    // step's trial evaluation computes them, so the next iteration need not (same numbers).
    let mut normal: Option<Normal> = None;
    for it in 0..30 {
        if it == 3 || it == 8 {
            // Huber weights from the current residuals (robust σ by the MAD).
            let res: Vec<f64> = pix
                .iter()
                .map(|&(x, y, v)| v - model_grad(&p, x, y, cx0, cy0, r0, kappa, false).0)
                .collect();
            let mut ar: Vec<f64> = res.iter().map(|r| r.abs()).collect();
            let mid = ar.len() / 2;
            let (_, &mut med, _) = ar.select_nth_unstable_by(mid, f64::total_cmp);
            let s = (1.4826 * med).max(1e-3);
            let k = 2.5 * s;
            for (w, r) in weights.iter_mut().zip(&res) {
                *w = if r.abs() <= k { 1.0 } else { k / r.abs() };
            }
            // The cost with the new weights, summed as `evaluate` does.
            cost = 0.0;
            for (w, r) in weights.iter().zip(&res) {
                cost += w * r * r;
            }
            normal = None;
        }
        let (jtj, jtr) = match normal.take() {
            Some(n) => n,
            None => {
                let (_, Some(n)) = evaluate(&pix, &p, &weights, cx0, cy0, r0, kappa, true) else {
                    return None;
                };
                n
            }
        };
        let mut improved = false;
        let mut step_c = 0.0;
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
            let (cn, nn) = evaluate(&pix, &pn, &weights, cx0, cy0, r0, kappa, true);
            if cn < cost {
                step_c = (dp[0] * dp[0] + dp[1] * dp[1]).sqrt();
                p = pn;
                cost = cn;
                normal = nn;
                lambda = (lambda * 0.3).max(1e-9);
                improved = true;
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
        if it > 8 && step_c < 1e-5 {
            break;
        }
    }
    // Covariance at the solution.
    let jtj = match normal {
        Some((jtj, _)) => jtj,
        None => {
            let (_, Some((jtj, _))) = evaluate(&pix, &p, &weights, cx0, cy0, r0, kappa, true)
            else {
                return None;
            };
            jtj
        }
    };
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
        alpha,
        alpha + beta,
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
/// differentiates numerically.
#[inline]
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

/// Model value at (x, y) and the partial derivatives of the value with respect to the
/// parameters (when `grad`).
#[inline]
#[allow(clippy::too_many_arguments)]
fn model_grad(
    p: &[f64; NP],
    x: f64,
    y: f64,
    cx0: f64,
    cy0: f64,
    r0: f64,
    kappa: f64,
    grad: bool,
) -> (f64, [f64; NP]) {
    let g = [p[0], p[1], p[2], p[3], p[4]];
    let d = signed_distance(&g, x, y);
    let kappa = local_curvature(&g, x, y).unwrap_or(kappa);
    let s = p[5];
    let z = d / s + 0.5 * s * kappa;
    let f = 0.5 * erfc(z / std::f64::consts::SQRT_2); // Φ(−z)
    let (ut, vt) = ((x - cx0) / r0, (y - cy0) / r0);
    let gl = 1.0 + p[8] * ut + p[9] * vt;
    let pv = p[6] + p[7] * f;
    let val = gl * pv;
    let mut jac = [0.0; NP];
    if grad {
        let phi = (-0.5 * z * z).exp() / (2.0 * std::f64::consts::PI).sqrt();
        let di_dz = -gl * p[7] * phi;
        // Geometry: the analytic derivatives of d; numerical ones at the centre itself.
        if let Some(dd) = signed_distance_grad(&g, x, y) {
            for k in 0..5 {
                jac[k] = di_dz * dd[k] / s;
            }
        } else {
            let scale = [1.0, 1.0, p[2].abs(), p[2].abs(), p[4].abs()];
            for k in 0..5 {
                let h = 1e-6 * scale[k].max(1e-12);
                let mut gp = g;
                let mut gm = g;
                gp[k] += h;
                gm[k] -= h;
                let dd = (signed_distance(&gp, x, y) - signed_distance(&gm, x, y)) / (2.0 * h);
                jac[k] = di_dz * dd / s;
            }
        }
        jac[5] = di_dz * (-d / (s * s) + 0.5 * kappa);
        jac[6] = gl;
        jac[7] = gl * f;
        jac[8] = ut * pv;
        jac[9] = vt * pv;
    }
    (val, jac)
}

type Normal = (SMatrix<f64, NP, NP>, SVector<f64, NP>);

/// Weighted cost Σ w r² and, when `grad`, the normal equations (JᵀWJ, JᵀWr).
#[allow(clippy::too_many_arguments)]
fn evaluate(
    pix: &[(f64, f64, f64)],
    p: &[f64; NP],
    w: &[f64],
    cx0: f64,
    cy0: f64,
    r0: f64,
    kappa: f64,
    grad: bool,
) -> (f64, Option<Normal>) {
    let mut cost = 0.0;
    let mut jtj = SMatrix::<f64, NP, NP>::zeros();
    let mut jtr = SVector::<f64, NP>::zeros();
    for (&(x, y, v), &wi) in pix.iter().zip(w) {
        let (m, j) = model_grad(p, x, y, cx0, cy0, r0, kappa, grad);
        let r = v - m;
        cost += wi * r * r;
        if grad {
            // Upper triangle only (mirrored below): half the work of the full outer product.
            for a in 0..NP {
                let wa = wi * j[a];
                for b in a..NP {
                    jtj[(a, b)] += wa * j[b];
                }
                jtr[a] += wi * r * j[a];
            }
        }
    }
    if grad {
        for a in 0..NP {
            for b in 0..a {
                jtj[(a, b)] = jtj[(b, a)];
            }
        }
        (cost, Some((jtj, jtr)))
    } else {
        (cost, None)
    }
}

/// Complementary error function (Numerical Recipes' Chebyshev fit, |relative error| < 1.2e-7).
#[inline]
fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let r = t
        * (-z * z - 1.265_512_23
            + t * (1.000_023_68
                + t * (0.374_091_96
                    + t * (0.096_784_18
                        + t * (-0.186_288_06
                            + t * (0.278_868_07
                                + t * (-1.135_203_98
                                    + t * (1.488_515_87
                                        + t * (-0.822_152_23 + t * 0.170_872_77)))))))))
            .exp();
    if x >= 0.0 {
        r
    } else {
        2.0 - r
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
    fn erfc_matches_known_values() {
        // Abramowitz & Stegun table values.
        for (x, v) in [
            (0.0, 1.0),
            (0.5, 0.479_500_122),
            (1.0, 0.157_299_207),
            (2.0, 0.004_677_735),
            (-1.0, 1.842_700_793),
        ] {
            assert!((erfc(x) - v).abs() < 1e-7, "erfc({x})");
        }
    }
}
