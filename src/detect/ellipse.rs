//! Ellipses and conics: the direct least-squares ellipse fit (Fitzgibbon, Pilu & Fisher 1999,
//! in the numerically stable form of Halíř & Flusser 1998) with gradient weights (an
//! approximation of the geometric fit), geometric (Sampson) residuals, and the image of the
//! common centre of two concentric circles from their two image conics.
//!
//! A conic is `A x² + B x y + C y² + D x + E y + F = 0` in pixel coordinates (OpenCV
//! convention), stored as `[A, B, C, D, E, F]`.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// An ellipse in pixel coordinates (OpenCV convention: centre of the top-left pixel at (0, 0),
/// x right, y down).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Ellipse {
    /// Centre x, px.
    pub cx: f64,
    /// Centre y, px.
    pub cy: f64,
    /// Semi-major axis, px.
    pub semi_major_px: f64,
    /// Semi-minor axis, px.
    pub semi_minor_px: f64,
    /// Angle of the major axis from the image +x axis towards +y (clockwise on screen), rad.
    pub angle_rad: f64,
}

impl Ellipse {
    /// The point of the ellipse at parameter `t`: `c + R(angle)·(a cos t, b sin t)`.
    #[must_use]
    pub fn point(&self, t: f64) -> (f64, f64) {
        let (s, c) = self.angle_rad.sin_cos();
        let (x, y) = (self.semi_major_px * t.cos(), self.semi_minor_px * t.sin());
        (self.cx + c * x - s * y, self.cy + s * x + c * y)
    }

    /// The affine map `u ↦ A u` taking the unit circle onto this ellipse (centre excluded),
    /// as `[[a00, a01], [a10, a11]]`, with a positive determinant.
    #[must_use]
    pub fn affine(&self) -> [[f64; 2]; 2] {
        let (s, c) = self.angle_rad.sin_cos();
        [
            [c * self.semi_major_px, -s * self.semi_minor_px],
            [s * self.semi_major_px, c * self.semi_minor_px],
        ]
    }

    /// The conic `[A, B, C, D, E, F]` of this ellipse, scaled so that `F` is the value at the
    /// centre = −1.
    #[must_use]
    pub fn conic(&self) -> [f64; 6] {
        let (s, c) = self.angle_rad.sin_cos();
        let ia = 1.0 / (self.semi_major_px * self.semi_major_px);
        let ib = 1.0 / (self.semi_minor_px * self.semi_minor_px);
        let a = c * c * ia + s * s * ib;
        let b = 2.0 * c * s * (ia - ib);
        let cc = s * s * ia + c * c * ib;
        let d = -2.0 * a * self.cx - b * self.cy;
        let e = -b * self.cx - 2.0 * cc * self.cy;
        let f = a * self.cx * self.cx + b * self.cx * self.cy + cc * self.cy * self.cy - 1.0;
        [a, b, cc, d, e, f]
    }
}

/// Converts a conic to an ellipse; `None` if it is not a real ellipse.
#[must_use]
pub fn conic_to_ellipse(q: &[f64; 6]) -> Option<Ellipse> {
    // The overall scale (and sign) of a conic is arbitrary: make the quadratic form positive
    // definite so that the smaller eigenvalue belongs to the major axis.
    let s = if q[0] + q[2] < 0.0 { -1.0 } else { 1.0 };
    let [a, b, c, d, e, f] = q.map(|v| v * s);
    let det = 4.0 * a * c - b * b;
    if det <= 0.0 || !det.is_finite() {
        return None;
    }
    let cx = (b * e - 2.0 * c * d) / det;
    let cy = (b * d - 2.0 * a * e) / det;
    let fc = a * cx * cx + b * cx * cy + c * cy * cy + d * cx + e * cy + f;
    // Eigen-decomposition of [[a, b/2], [b/2, c]].
    let tr = a + c;
    let disc = ((a - c) * (a - c) + b * b).sqrt();
    let l1 = 0.5 * (tr - disc); // smaller eigenvalue -> major axis
    let l2 = 0.5 * (tr + disc);
    if fc == 0.0 || -fc / l1 <= 0.0 || -fc / l2 <= 0.0 {
        return None;
    }
    let semi_major = (-fc / l1).sqrt();
    let semi_minor = (-fc / l2).sqrt();
    // Eigenvector of l1: (b/2, l1 - a) or (l1 - c, b/2).
    let (vx, vy) = if (l1 - a).abs() + b.abs() > (l1 - c).abs() + b.abs() {
        (0.5 * b, l1 - a)
    } else {
        (l1 - c, 0.5 * b)
    };
    let angle = if vx == 0.0 && vy == 0.0 {
        0.0
    } else {
        vy.atan2(vx)
    };
    let mut angle = angle.rem_euclid(std::f64::consts::PI);
    if angle >= std::f64::consts::PI {
        angle = 0.0;
    }
    if !(semi_major.is_finite() && semi_minor.is_finite() && cx.is_finite() && cy.is_finite()) {
        return None;
    }
    Some(Ellipse {
        cx,
        cy,
        semi_major_px: semi_major,
        semi_minor_px: semi_minor,
        angle_rad: angle,
    })
}

/// Sampson (first-order geometric) distance of a point to a conic, px.
#[inline]
#[must_use]
pub fn sampson_distance(q: &[f64; 6], x: f64, y: f64) -> f64 {
    let [a, b, c, d, e, f] = *q;
    let v = a * x * x + b * x * y + c * y * y + d * x + e * y + f;
    let gx = 2.0 * a * x + b * y + d;
    let gy = b * x + 2.0 * c * y + e;
    let g = (gx * gx + gy * gy).sqrt();
    if g > 0.0 {
        v / g
    } else {
        f64::INFINITY
    }
}

/// Direct least-squares ellipse fit (Halíř–Flusser) with per-point weights; `None` for fewer
/// than 6 points or a degenerate configuration.
#[must_use]
pub fn fit_ellipse_weighted(pts: &[(f64, f64)], w: &[f64]) -> Option<[f64; 6]> {
    if pts.len() < 6 || w.len() != pts.len() {
        return None;
    }
    // Normalise.
    let sw: f64 = w.iter().sum();
    if sw <= 0.0 {
        return None;
    }
    let mx = pts.iter().zip(w).map(|(p, wi)| p.0 * wi).sum::<f64>() / sw;
    let my = pts.iter().zip(w).map(|(p, wi)| p.1 * wi).sum::<f64>() / sw;
    let s = (pts
        .iter()
        .zip(w)
        .map(|(p, wi)| wi * ((p.0 - mx).powi(2) + (p.1 - my).powi(2)))
        .sum::<f64>()
        / sw)
        .sqrt();
    if s <= 0.0 || !s.is_finite() {
        return None;
    }
    // The scatter matrices S1 = Σ w d1 d1ᵀ, S2 = Σ w d1 d2ᵀ, S3 = Σ w d2 d2ᵀ (d1 = (x², xy, y²),
    // d2 = (x, y, 1)) from the 15 distinct weighted moments Σ w xⁱ yʲ, i + j ≤ 4.
    let inv_s = 1.0 / s;
    let mut m = [0.0f64; 15];
    for (p, &wi) in pts.iter().zip(w) {
        let x = (p.0 - mx) * inv_s;
        let y = (p.1 - my) * inv_s;
        let (wx, wy) = (wi * x, wi * y);
        let (wxx, wxy, wyy) = (wx * x, wx * y, wy * y);
        let (wxxx, wxxy, wxyy, wyyy) = (wxx * x, wxx * y, wxy * y, wyy * y);
        m[0] += wi;
        m[1] += wx;
        m[2] += wy;
        m[3] += wxx;
        m[4] += wxy;
        m[5] += wyy;
        m[6] += wxxx;
        m[7] += wxxy;
        m[8] += wxyy;
        m[9] += wyyy;
        m[10] += wxxx * x;
        m[11] += wxxx * y;
        m[12] += wxxy * y;
        m[13] += wxyy * y;
        m[14] += wyyy * y;
    }
    let [w0, wx, wy, wxx, wxy, wyy, wxxx, wxxy, wxyy, wyyy, x4, x3y, x2y2, xy3, y4] = m;
    let s1 = Matrix3::new(x4, x3y, x2y2, x3y, x2y2, xy3, x2y2, xy3, y4);
    let s2 = Matrix3::new(wxxx, wxxy, wxx, wxxy, wxyy, wxy, wxyy, wyyy, wyy);
    let s3 = Matrix3::new(wxx, wxy, wx, wxy, wyy, wy, wx, wy, w0);
    let s3i = s3.try_inverse()?;
    let t = -s3i * s2.transpose();
    let m = s1 + s2 * t;
    // C1^-1 * M, with C1 = [[0,0,2],[0,-1,0],[2,0,0]].
    let m = Matrix3::new(
        m[(2, 0)] / 2.0,
        m[(2, 1)] / 2.0,
        m[(2, 2)] / 2.0,
        -m[(1, 0)],
        -m[(1, 1)],
        -m[(1, 2)],
        m[(0, 0)] / 2.0,
        m[(0, 1)] / 2.0,
        m[(0, 2)] / 2.0,
    );
    let mut best: Option<Vector3<f64>> = None;
    for lambda in real_eigenvalues(&m) {
        let Some(v) = null_vector(&(m - Matrix3::identity() * lambda)) else {
            continue;
        };
        let cond = 4.0 * v[0] * v[2] - v[1] * v[1];
        if cond > 0.0 {
            best = Some(v);
            break;
        }
    }
    let a1 = best?;
    let a2 = t * a1;
    // Denormalise: x' = (x - mx)/s.
    let (a, b, c, d, e, f) = (a1[0], a1[1], a1[2], a2[0], a2[1], a2[2]);
    let s2i = 1.0 / (s * s);
    let (aa, bb, cc) = (a * s2i, b * s2i, c * s2i);
    let (dd, ee) = (d / s, e / s);
    let q = [
        aa,
        bb,
        cc,
        -2.0 * aa * mx - bb * my + dd,
        -2.0 * cc * my - bb * mx + ee,
        aa * mx * mx + bb * mx * my + cc * my * my - dd * mx - ee * my + f,
    ];
    if q.iter().all(|v| v.is_finite()) {
        Some(q)
    } else {
        None
    }
}

/// Real eigenvalues of a general 3 × 3 matrix (roots of the characteristic cubic), as
/// [`solve_cubic`] gives them.
fn real_eigenvalues(m: &Matrix3<f64>) -> Roots {
    let tr = m.trace();
    let minors = m[(0, 0)] * m[(1, 1)] - m[(0, 1)] * m[(1, 0)] + m[(0, 0)] * m[(2, 2)]
        - m[(0, 2)] * m[(2, 0)]
        + m[(1, 1)] * m[(2, 2)]
        - m[(1, 2)] * m[(2, 1)];
    let det = m.determinant();
    // λ³ - tr λ² + minors λ - det = 0
    solve_cubic(-tr, minors, -det)
}

/// Up to three real roots, in a fixed array (no allocation per fit); iterates over them.
struct Roots {
    v: [f64; 3],
    n: usize,
}

impl IntoIterator for Roots {
    type Item = f64;
    type IntoIter = std::iter::Take<std::array::IntoIter<f64, 3>>;
    fn into_iter(self) -> Self::IntoIter {
        self.v.into_iter().take(self.n)
    }
}

/// Real roots of x³ + a x² + b x + c.
fn solve_cubic(a: f64, b: f64, c: f64) -> Roots {
    let q = (a * a - 3.0 * b) / 9.0;
    let r = (2.0 * a * a * a - 9.0 * a * b + 27.0 * c) / 54.0;
    let q3 = q * q * q;
    if r * r < q3 {
        let th = (r / q3.sqrt()).clamp(-1.0, 1.0).acos();
        let sq = -2.0 * q.sqrt();
        let tau = 2.0 * std::f64::consts::PI;
        Roots {
            v: [
                sq * (th / 3.0).cos() - a / 3.0,
                sq * ((th + tau) / 3.0).cos() - a / 3.0,
                sq * ((th - tau) / 3.0).cos() - a / 3.0,
            ],
            n: 3,
        }
    } else {
        let aa = -r.signum() * (r.abs() + (r * r - q3).sqrt()).cbrt();
        let bb = if aa != 0.0 { q / aa } else { 0.0 };
        Roots {
            v: [aa + bb - a / 3.0, 0.0, 0.0],
            n: 1,
        }
    }
}

/// A unit null vector of a (near-)singular 3 × 3 matrix: the largest cross product of two rows.
fn null_vector(m: &Matrix3<f64>) -> Option<Vector3<f64>> {
    let r0 = m.row(0).transpose();
    let r1 = m.row(1).transpose();
    let r2 = m.row(2).transpose();
    let cands = [r0.cross(&r1), r0.cross(&r2), r1.cross(&r2)];
    let best = cands
        .iter()
        .max_by(|a, b| a.norm_squared().total_cmp(&b.norm_squared()))?;
    let n = best.norm();
    if n > 0.0 && n.is_finite() {
        Some(best / n)
    } else {
        None
    }
}

fn conic_matrix(q: &[f64; 6]) -> Matrix3<f64> {
    Matrix3::new(
        q[0],
        q[1] / 2.0,
        q[3] / 2.0,
        q[1] / 2.0,
        q[2],
        q[4] / 2.0,
        q[3] / 2.0,
        q[4] / 2.0,
        q[5],
    )
}

/// The image of the common centre of two concentric circles, from the images `inner` and
/// `outer` of the circles (radius ratio `inner/outer = ratio` < 1 on the object).
///
/// For concentric circles `C_i = diag(1, 1, −r_i²)` the pencil `C_in − λ C_out` degenerates at
/// `λ = r_in²/r_out²` into `x² + y² = 0`, two lines through the centre, whose singular point is
/// the centre; at the double root λ = 1 it is the line at infinity. The pencil is invariant
/// under a homography (up to a common scale of λ), so the centre's image is the eigenvector of
/// `C_out⁻¹ C_in` for the *simple* eigenvalue. The known `ratio` picks that eigenvalue when
/// noise splits the double one. `None` if the configuration is degenerate.
#[must_use]
pub fn concentric_centre(inner: &[f64; 6], outer: &[f64; 6], ratio: f64) -> Option<(f64, f64)> {
    let ci = conic_matrix(inner);
    let co = conic_matrix(outer);
    let m = co.try_inverse()? * ci;
    let tr = m.trace();
    let expect = ratio * ratio;
    // For each real root λ the other two average (tr − λ)/2; the simple root is the one whose
    // ratio to that average is the known ratio² (the double root gives ≈ (1 + ratio²)/2).
    let mut best: Option<(f64, f64)> = None;
    for lambda in real_eigenvalues(&m) {
        let double = 0.5 * (tr - lambda);
        if double == 0.0 {
            continue;
        }
        let r2 = lambda / double;
        if !(r2 > 0.0) {
            continue;
        }
        let err = (r2 / expect).ln().abs();
        if best.is_none_or(|(_, e)| err < e) {
            best = Some((lambda, err));
        }
    }
    let (simple, err) = best?;
    if err > 0.7 {
        return None;
    }
    let v = null_vector(&(m - Matrix3::identity() * simple))?;
    if v[2].abs() < 1e-12 {
        return None;
    }
    Some((v[0] / v[2], v[1] / v[2]))
}

/// Ellipse fit from image gradients without edge points (Ouellet & Hébert, "Precise ellipse
/// estimation without contour point extraction", MVA 2009): every pixel `p` with gradient `g`
/// in the edge band defines the line through `p` normal to `g`, which is (nearly) tangent to
/// the ellipse; the dual conic `C*` with `lᵀ C* l = 0` is fitted by weighted linear least
/// squares (weights `|g|²`). The pixels are integrated over the whole blurred edge, so there is
/// neither an edge-localisation nor an interpolation step (no pixel-locking).
///
/// `samples` holds (x, y, gx, gy) per pixel; `(c0, s)` is a normalisation (centre guess and
/// scale, px). Returns the point conic `[A..F]` in pixel coordinates.
#[must_use]
pub fn fit_dual_conic(
    samples: &[(f64, f64, f64, f64)],
    c0: (f64, f64),
    s: f64,
) -> Option<[f64; 6]> {
    if samples.len() < 6 || !(s > 0.0) {
        return None;
    }
    // The normal equations' lower triangle only: the Cholesky factorisation reads no other
    // entry, and each entry is the same sum of the same products `(g²·rowᵢ)·rowⱼ` as the full
    // outer product's (so the solution is the same, bit for bit).
    let mut tri = [0.0f64; 15];
    let mut atb = [0.0f64; 5];
    for &(x, y, gx, gy) in samples {
        let g2 = gx * gx + gy * gy;
        if g2 <= 0.0 {
            continue;
        }
        let gn = g2.sqrt();
        let (a, b) = (gx / gn, gy / gn);
        let (xn, yn) = ((x - c0.0) / s, (y - c0.1) / s);
        let c = -(a * xn + b * yn);
        accumulate_lower(
            &mut tri,
            &mut atb,
            &[a * a, a * b, b * b, a * c, b * c],
            g2,
            -c * c,
        );
    }
    let sol = symmetric_from_lower::<5, 15>(&tri)
        .cholesky()?
        .solve(&nalgebra::Vector5::from_column_slice(&atb));
    conic_from_dual_solution(&sol, c0, s)
}

/// Adds the weighted outer product `g·row·rowᵀ` to the packed lower triangle `tri` (entries
/// (0,0), (1,0), (1,1), (2,0), … row by row, `T` = N(N+1)/2) and `g·row·rhs` to `atb`. Each
/// entry gets the product `(g·rowᵢ)·rowⱼ`, the same as the full outer product's, so normal
/// equations accumulated this way and mirrored ([`symmetric_from_lower`]) are the full form's
/// bit for bit (a Cholesky factorisation reads the lower triangle only).
#[inline(always)]
pub(super) fn accumulate_lower<const N: usize, const T: usize>(
    tri: &mut [f64; T],
    atb: &mut [f64; N],
    row: &[f64; N],
    g: f64,
    rhs: f64,
) {
    let mut k = 0;
    for i in 0..N {
        let gi = g * row[i];
        for &rj in &row[..=i] {
            tri[k] += gi * rj;
            k += 1;
        }
        atb[i] += gi * rhs;
    }
}

/// The symmetric N × N matrix of the packed lower triangle `tri` ([`accumulate_lower`]).
pub(super) fn symmetric_from_lower<const N: usize, const T: usize>(
    tri: &[f64; T],
) -> nalgebra::SMatrix<f64, N, N> {
    let mut m = nalgebra::SMatrix::<f64, N, N>::zeros();
    let mut k = 0;
    for i in 0..N {
        for j in 0..=i {
            m[(i, j)] = tri[k];
            m[(j, i)] = tri[k];
            k += 1;
        }
    }
    m
}

/// The point conic (pixels) of the dual conic solution `sol` of [`fit_dual_conic`] in the
/// coordinates normalised by `(c0, s)`.
fn conic_from_dual_solution(
    sol: &nalgebra::Vector5<f64>,
    c0: (f64, f64),
    s: f64,
) -> Option<[f64; 6]> {
    let dual = Matrix3::new(
        sol[0],
        sol[1] / 2.0,
        sol[3] / 2.0,
        sol[1] / 2.0,
        sol[2],
        sol[4] / 2.0,
        sol[3] / 2.0,
        sol[4] / 2.0,
        1.0,
    );
    let cn = dual.try_inverse()?;
    // Back to pixels: x_n = T x_px with T = [[1/s, 0, −c0x/s], [0, 1/s, −c0y/s], [0, 0, 1]].
    let t = Matrix3::new(
        1.0 / s,
        0.0,
        -c0.0 / s,
        0.0,
        1.0 / s,
        -c0.1 / s,
        0.0,
        0.0,
        1.0,
    );
    let cp = t.transpose() * cn * t;
    let q = [
        cp[(0, 0)],
        2.0 * cp[(0, 1)],
        cp[(1, 1)],
        2.0 * cp[(0, 2)],
        2.0 * cp[(1, 2)],
        cp[(2, 2)],
    ];
    if q.iter().all(|v| v.is_finite()) {
        Some(q)
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::{conic_from_dual_solution, fit_dual_conic};
    use crate::detect::test_rng::Lcg;

    /// `fit_dual_conic`'s normal equations as the full outer products (the form before the
    /// lower-triangle accumulation), solved the same way: the reference of the test below.
    fn fit_dual_conic_solution_reference(
        samples: &[(f64, f64, f64, f64)],
        c0: (f64, f64),
        s: f64,
    ) -> Option<nalgebra::Vector5<f64>> {
        let mut ata = nalgebra::Matrix5::<f64>::zeros();
        let mut atb = nalgebra::Vector5::<f64>::zeros();
        for &(x, y, gx, gy) in samples {
            let g2 = gx * gx + gy * gy;
            if g2 <= 0.0 {
                continue;
            }
            let gn = g2.sqrt();
            let (a, b) = (gx / gn, gy / gn);
            let (xn, yn) = ((x - c0.0) / s, (y - c0.1) / s);
            let c = -(a * xn + b * yn);
            let row = nalgebra::Vector5::new(a * a, a * b, b * b, a * c, b * c);
            ata += g2 * row * row.transpose();
            atb += g2 * row * (-c * c);
        }
        Some(ata.cholesky()?.solve(&atb))
    }

    /// The conic of `fit_dual_conic` from the lower-triangle normal equations equals the one
    /// from the reference's full outer products bit for bit (200 noisy gradient bands of
    /// random ellipses, 6–400 samples, zero gradients among them).
    #[test]
    fn fit_dual_conic_lower_triangle_equals_the_full_outer_products() {
        let mut rng = Lcg(23);
        let mut rnd = move || rng.next();
        let mut fitted = 0;
        for k in 0..200 {
            let (cx, cy) = (50.0 + 900.0 * rnd(), 50.0 + 900.0 * rnd());
            let (ra, rb, th) = (2.0 + 40.0 * rnd(), 1.0 + 30.0 * rnd(), 3.2 * rnd());
            let n = 6 + (k * 7) % 395;
            let samples: Vec<(f64, f64, f64, f64)> = (0..n)
                .map(|i| {
                    let t = std::f64::consts::TAU * (i as f64 + rnd()) / n as f64;
                    let (ex, ey) = (ra * t.cos(), rb * t.sin());
                    let (c, s) = (th.cos(), th.sin());
                    let x = cx + c * ex - s * ey + 0.5 * (rnd() - 0.5);
                    let y = cy + s * ex + c * ey + 0.5 * (rnd() - 0.5);
                    let (nx, ny) = (rb * t.cos(), ra * t.sin());
                    let g = if i % 17 == 0 { 0.0 } else { 5.0 + 50.0 * rnd() };
                    let gx = g * (c * nx - s * ny) + rnd() - 0.5;
                    let gy = g * (s * nx + c * ny) + rnd() - 0.5;
                    if i % 17 == 0 {
                        (x.round(), y.round(), 0.0, 0.0)
                    } else {
                        (x.round(), y.round(), gx, gy)
                    }
                })
                .collect();
            let (c0, s) = ((cx + 0.3, cy - 0.2), ra.max(rb));
            let got = fit_dual_conic(&samples, c0, s);
            let want = fit_dual_conic_solution_reference(&samples, c0, s);
            match (
                got,
                want.and_then(|sol| conic_from_dual_solution(&sol, c0, s)),
            ) {
                (Some(q), Some(qr)) => {
                    for (a, b) in q.iter().zip(qr.iter()) {
                        assert_eq!(a.to_bits(), b.to_bits(), "case {k}");
                    }
                    fitted += 1;
                }
                (None, None) => {}
                (g, w) => panic!("case {k}: {g:?} vs {w:?}"),
            }
        }
        assert!(fitted > 150, "only {fitted} fits");
    }
}
