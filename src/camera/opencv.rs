//! OpenCV's radial-tangential model with the rational, thin-prism and tilt terms, exactly as
//! `cv::projectPoints` computes it.
//!
//! For a point `p = (x, y, z)` of the camera frame (x right, y down, z forward, z > 0), with
//! `x' = x/z`, `y' = y/z`, `r² = x'² + y'²`:
//!
//! ```text
//! R   = (1 + k1 r² + k2 r⁴ + k3 r⁶) / (1 + k4 r² + k5 r⁴ + k6 r⁶)
//! x'' = x' R + 2 p1 x' y' + p2 (r² + 2 x'²) + s1 r² + s2 r⁴
//! y'' = y' R + p1 (r² + 2 y'²) + 2 p2 x' y' + s3 r² + s4 r⁴
//! (X, Y, Z)ᵀ = T(τx, τy) · (x'', y'', 1)ᵀ,   x''' = X/Z,  y''' = Y/Z
//! u = fx x''' + cx,   v = fy y''' + cy
//! ```
//!
//! The tilt matrix is OpenCV's `computeTiltProjectionMatrix`:
//! `Rxy = Ry(τy)·Rx(τx)` with `Rx(t) = [[1,0,0],[0,cos t,sin t],[0,−sin t,cos t]]`,
//! `Ry(t) = [[cos t,0,−sin t],[0,1,0],[sin t,0,cos t]]`, and
//! `T = [[Rxy₂₂,0,−Rxy₀₂],[0,Rxy₂₂,−Rxy₁₂],[0,0,1]] · Rxy`.
//!
//! Coefficients are stored in OpenCV's order k1, k2, p1, p2, k3, k4, k5, k6, s1, s2, s3, s4,
//! τx, τy; a model with 4, 5, 8 or 12 coefficients has the missing ones equal to zero.
//! Pixels follow the OpenCV convention (centre of the top-left pixel at (0, 0)).
//!
//! Unprojection solves the projection for `(x', y')` by Newton's method (not OpenCV's
//! fixed-point iteration, which diverges on wide lenses) to 1e-12 in normalised coordinates.

use nalgebra::{DMatrix, Matrix2, Matrix2x3, Matrix3, Point2, Vector2, Vector3};

use super::pinhole::{check_intrinsics, INTRINSIC_SPECS};
use super::{
    check_param, check_point, dnormalised_dpoint, first_nonpositive, newton_2d, not_positive,
    LensModel, ModelError, OpenCv, ParamGroup, ParamSpec, ParamUnit, ProjectError,
    ProjectionJacobians, UnprojectError, UNPROJECT_TOL,
};

/// The accepted numbers of OpenCV distortion coefficients.
pub const OPENCV_DIST_COUNTS: [usize; 5] = [4, 5, 8, 12, 14];

const fn coef(
    name: &'static str,
    unit: ParamUnit,
    group: ParamGroup,
    description: &'static str,
) -> ParamSpec {
    ParamSpec {
        name,
        unit,
        group,
        default: 0.0,
        description,
    }
}

const U: ParamUnit = ParamUnit::Unitless;

/// fx, fy, cx, cy and all 14 coefficients; each model uses the first 4 + n entries.
static OPENCV_SPECS: [ParamSpec; 18] = [
    INTRINSIC_SPECS[0],
    INTRINSIC_SPECS[1],
    INTRINSIC_SPECS[2],
    INTRINSIC_SPECS[3],
    coef("k1", U, ParamGroup::Radial, "radial, numerator r² term"),
    coef("k2", U, ParamGroup::Radial, "radial, numerator r⁴ term"),
    coef(
        "p1",
        U,
        ParamGroup::Tangential,
        "tangential (decentring) p1",
    ),
    coef(
        "p2",
        U,
        ParamGroup::Tangential,
        "tangential (decentring) p2",
    ),
    coef("k3", U, ParamGroup::Radial, "radial, numerator r⁶ term"),
    coef(
        "k4",
        U,
        ParamGroup::Radial,
        "rational radial, denominator r² term",
    ),
    coef(
        "k5",
        U,
        ParamGroup::Radial,
        "rational radial, denominator r⁴ term",
    ),
    coef(
        "k6",
        U,
        ParamGroup::Radial,
        "rational radial, denominator r⁶ term",
    ),
    coef("s1", U, ParamGroup::ThinPrism, "thin prism, x r² term"),
    coef("s2", U, ParamGroup::ThinPrism, "thin prism, x r⁴ term"),
    coef("s3", U, ParamGroup::ThinPrism, "thin prism, y r² term"),
    coef("s4", U, ParamGroup::ThinPrism, "thin prism, y r⁴ term"),
    coef(
        "tau_x",
        ParamUnit::Radian,
        ParamGroup::Tilt,
        "sensor tilt about x, rad",
    ),
    coef(
        "tau_y",
        ParamUnit::Radian,
        ParamGroup::Tilt,
        "sensor tilt about y, rad",
    ),
];

/// The tilt matrix T(τx, τy) and its derivatives with respect to τx and τy.
fn tilt_matrix(tau_x: f64, tau_y: f64) -> (Matrix3<f64>, Matrix3<f64>, Matrix3<f64>) {
    let (sx, cx) = tau_x.sin_cos();
    let (sy, cy) = tau_y.sin_cos();
    let rot_x = Matrix3::new(1.0, 0.0, 0.0, 0.0, cx, sx, 0.0, -sx, cx);
    let drot_x = Matrix3::new(0.0, 0.0, 0.0, 0.0, -sx, cx, 0.0, -cx, -sx);
    let rot_y = Matrix3::new(cy, 0.0, -sy, 0.0, 1.0, 0.0, sy, 0.0, cy);
    let drot_y = Matrix3::new(-sy, 0.0, -cy, 0.0, 0.0, 0.0, cy, 0.0, -sy);
    let proj_z = |r: &Matrix3<f64>| {
        Matrix3::new(
            r[(2, 2)],
            0.0,
            -r[(0, 2)],
            0.0,
            r[(2, 2)],
            -r[(1, 2)],
            0.0,
            0.0,
            0.0,
        )
    };
    let rxy = rot_y * rot_x;
    let mut pz = proj_z(&rxy);
    pz[(2, 2)] = 1.0;
    let t = pz * rxy;
    let d_rxy_x = rot_y * drot_x;
    let d_rxy_y = drot_y * rot_x;
    let dt_x = proj_z(&d_rxy_x) * rxy + pz * d_rxy_x;
    let dt_y = proj_z(&d_rxy_y) * rxy + pz * d_rxy_y;
    (t, dt_x, dt_y)
}

/// The projection of normalised coordinates with its derivatives.
struct Distorted {
    q: Vector2<f64>,
    /// d q / d (x', y').
    dq_dn: Matrix2<f64>,
    /// d q / d params (4 + n columns).
    dq_dparams: Option<DMatrix<f64>>,
}

impl OpenCv {
    /// An OpenCV camera with 4, 5, 8, 12 or 14 distortion coefficients in OpenCV's order.
    ///
    /// # Errors
    /// [`ModelError::ParamCount`] for another coefficient count, [`ModelError::BadParam`] for a
    /// non-finite value or a focal length that is not positive.
    pub fn new(fx: f64, fy: f64, cx: f64, cy: f64, dist: Vec<f64>) -> Result<Self, ModelError> {
        check_intrinsics("opencv", fx, fy, cx, cy)?;
        if !OPENCV_DIST_COUNTS.contains(&dist.len()) {
            return Err(ModelError::ParamCount {
                model: "opencv",
                expected: "4, 5, 8, 12 or 14 distortion coefficients".into(),
                got: dist.len(),
            });
        }
        for (v, spec) in dist.iter().zip(&OPENCV_SPECS[4..]) {
            check_param("opencv", spec.name, *v, false)?;
        }
        Ok(Self {
            fx,
            fy,
            cx,
            cy,
            dist,
        })
    }

    /// All 14 coefficients, zero-padded.
    fn coefs(&self) -> [f64; 14] {
        let mut d = [0.0; 14];
        for (o, v) in d.iter_mut().zip(&self.dist) {
            *o = *v;
        }
        d
    }

    /// Projects normalised coordinates `(x', y')`; with `want_params`, also d q / d params.
    fn distort(&self, n: &Vector2<f64>, want_params: bool) -> Distorted {
        let d = self.coefs();
        let [k1, k2, p1, p2, k3, k4, k5, k6, s1, s2, s3, s4, tau_x, tau_y] = d;
        let (a, b) = (n.x, n.y);
        let r2 = a * a + b * b;
        let r4 = r2 * r2;
        let r6 = r4 * r2;
        let num = 1.0 + k1 * r2 + k2 * r4 + k3 * r6;
        let den = 1.0 + k4 * r2 + k5 * r4 + k6 * r6;
        let rr = num / den;
        let dnum = k1 + 2.0 * k2 * r2 + 3.0 * k3 * r4;
        let dden = k4 + 2.0 * k5 * r2 + 3.0 * k6 * r4;
        let drr = (dnum * den - num * dden) / (den * den); // dR/d(r²)
        let xd = a * rr + 2.0 * p1 * a * b + p2 * (r2 + 2.0 * a * a) + s1 * r2 + s2 * r4;
        let yd = b * rr + p1 * (r2 + 2.0 * b * b) + 2.0 * p2 * a * b + s3 * r2 + s4 * r4;
        let sx = s1 + 2.0 * s2 * r2;
        let sy = s3 + 2.0 * s4 * r2;
        let dd_dn = Matrix2::new(
            rr + 2.0 * a * a * drr + 2.0 * p1 * b + 6.0 * p2 * a + 2.0 * a * sx,
            2.0 * a * b * drr + 2.0 * p1 * a + 2.0 * p2 * b + 2.0 * b * sx,
            2.0 * a * b * drr + 2.0 * p1 * a + 2.0 * p2 * b + 2.0 * a * sy,
            rr + 2.0 * b * b * drr + 6.0 * p1 * b + 2.0 * p2 * a + 2.0 * b * sy,
        );
        // Tilt.
        let has_tilt = self.dist.len() == 14;
        let (x3, y3, dt_dd, dt_dtau) = if has_tilt {
            let (t, dt_x, dt_y) = tilt_matrix(tau_x, tau_y);
            let v = t * Vector3::new(xd, yd, 1.0);
            let (x3, y3) = (v.x / v.z, v.y / v.z);
            let iz = 1.0 / v.z;
            let dt_dd = Matrix2::new(
                (t[(0, 0)] - x3 * t[(2, 0)]) * iz,
                (t[(0, 1)] - x3 * t[(2, 1)]) * iz,
                (t[(1, 0)] - y3 * t[(2, 0)]) * iz,
                (t[(1, 1)] - y3 * t[(2, 1)]) * iz,
            );
            let dtau = |dt: &Matrix3<f64>| {
                let dv = dt * Vector3::new(xd, yd, 1.0);
                Vector2::new((dv.x - x3 * dv.z) * iz, (dv.y - y3 * dv.z) * iz)
            };
            (x3, y3, dt_dd, Some((dtau(&dt_x), dtau(&dt_y))))
        } else {
            (xd, yd, Matrix2::identity(), None)
        };
        let f = Matrix2::new(self.fx, 0.0, 0.0, self.fy);
        let q = Vector2::new(self.fx * x3 + self.cx, self.fy * y3 + self.cy);
        let fdt = f * dt_dd;
        let dq_dn = fdt * dd_dn;
        let dq_dparams = want_params.then(|| {
            let nd = self.dist.len();
            let mut m = DMatrix::zeros(2, 4 + nd);
            m[(0, 0)] = x3;
            m[(1, 1)] = y3;
            m[(0, 2)] = 1.0;
            m[(1, 3)] = 1.0;
            // d (x'', y'') / d coefficient, for the first 12 coefficients.
            let dd: [Vector2<f64>; 12] = [
                Vector2::new(a * r2 / den, b * r2 / den),
                Vector2::new(a * r4 / den, b * r4 / den),
                Vector2::new(2.0 * a * b, r2 + 2.0 * b * b),
                Vector2::new(r2 + 2.0 * a * a, 2.0 * a * b),
                Vector2::new(a * r6 / den, b * r6 / den),
                Vector2::new(-a * rr * r2 / den, -b * rr * r2 / den),
                Vector2::new(-a * rr * r4 / den, -b * rr * r4 / den),
                Vector2::new(-a * rr * r6 / den, -b * rr * r6 / den),
                Vector2::new(r2, 0.0),
                Vector2::new(r4, 0.0),
                Vector2::new(0.0, r2),
                Vector2::new(0.0, r4),
            ];
            for (i, v) in dd.iter().enumerate().take(nd.min(12)) {
                let c = fdt * v;
                m[(0, 4 + i)] = c.x;
                m[(1, 4 + i)] = c.y;
            }
            if let Some((dx, dy)) = dt_dtau {
                let cx = f * dx;
                let cy = f * dy;
                m[(0, 16)] = cx.x;
                m[(1, 16)] = cx.y;
                m[(0, 17)] = cy.x;
                m[(1, 17)] = cy.y;
            }
            m
        });
        Distorted {
            q,
            dq_dn,
            dq_dparams,
        }
    }

    /// Starting point of the Newton unprojection: the tilt inverted exactly, then the radial
    /// part inverted along the ray by bracketing and bisection on its monotonic branch
    /// (tangential and thin-prism terms are left to Newton).
    fn initial_guess(&self, q: &Vector2<f64>) -> Result<Vector2<f64>, UnprojectError> {
        let d = self.coefs();
        let x3 = Vector2::new((q.x - self.cx) / self.fx, (q.y - self.cy) / self.fy);
        let xd = if self.dist.len() == 14 {
            let (t, _, _) = tilt_matrix(d[12], d[13]);
            let v = t
                .try_inverse()
                .map(|ti| ti * Vector3::new(x3.x, x3.y, 1.0))
                .ok_or(UnprojectError::NotConverged {
                    iterations: 0,
                    residual: f64::INFINITY,
                })?;
            Vector2::new(v.x / v.z, v.y / v.z)
        } else {
            x3
        };
        let rd = xd.norm();
        if rd == 0.0 {
            return Ok(xd);
        }
        let [k1, k2, _, _, k3, k4, k5, k6, ..] = d;
        let g = |r: f64| {
            let r2 = r * r;
            r * (1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))) / (1.0 + r2 * (k4 + r2 * (k5 + r2 * k6)))
        };
        let dr = rd.min(PINHOLE_RADIUS_BOUND) / 64.0;
        let mut lo = 0.0;
        let mut hi = None;
        let mut r = 0.0;
        while r < PINHOLE_RADIUS_BOUND {
            r += dr;
            if self.radial_slope(r) <= 0.0 {
                break;
            }
            if g(r) >= rd {
                hi = Some(r);
                break;
            }
            lo = r;
        }
        let Some(mut hi) = hi else {
            return Err(UnprojectError::OutsideValidRegion { radius: lo });
        };
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if mid <= lo || mid >= hi {
                break;
            }
            if g(mid) < rd {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        Ok(xd * (0.5 * (lo + hi) / rd))
    }

    /// Whether the radial part is increasing on (0, r], checked on 256 points and at r.
    fn monotonic_up_to(&self, r: f64) -> bool {
        (1..=256).all(|i| self.radial_slope(r * f64::from(i) / 256.0) > 0.0)
    }

    /// d r_d / d r along a ray for the radial part: `r R(r²)` differentiated in r.
    fn radial_slope(&self, r: f64) -> f64 {
        let d = self.coefs();
        let [k1, k2, _, _, k3, k4, k5, k6, ..] = d;
        let r2 = r * r;
        let num = 1.0 + k1 * r2 + k2 * r2 * r2 + k3 * r2 * r2 * r2;
        let den = 1.0 + k4 * r2 + k5 * r2 * r2 + k6 * r2 * r2 * r2;
        if not_positive(den) {
            return 0.0;
        }
        let dnum = k1 + 2.0 * k2 * r2 + 3.0 * k3 * r2 * r2;
        let dden = k4 + 2.0 * k5 * r2 + 3.0 * k6 * r2 * r2;
        num / den + 2.0 * r2 * (dnum * den - num * dden) / (den * den)
    }
}

/// Largest normalised radius searched by `monotonic_radius` (tan 87°).
const PINHOLE_RADIUS_BOUND: f64 = 20.0;

impl LensModel for OpenCv {
    fn model_name(&self) -> &'static str {
        match self.dist.len() {
            4 => "opencv4",
            5 => "opencv5",
            8 => "opencv8",
            12 => "opencv12",
            _ => "opencv14",
        }
    }

    fn param_specs(&self) -> &'static [ParamSpec] {
        &OPENCV_SPECS[..4 + self.dist.len()]
    }

    fn params(&self) -> Vec<f64> {
        let mut p = vec![self.fx, self.fy, self.cx, self.cy];
        p.extend_from_slice(&self.dist);
        p
    }

    fn set_params(&mut self, params: &[f64]) -> Result<(), ModelError> {
        if params.len() != 4 + self.dist.len() {
            return Err(ModelError::ParamCount {
                model: "opencv",
                expected: format!("{}", 4 + self.dist.len()),
                got: params.len(),
            });
        }
        *self = Self::new(
            params[0],
            params[1],
            params[2],
            params[3],
            params[4..].to_vec(),
        )?;
        Ok(())
    }

    fn project(&self, p_cam: &Vector3<f64>) -> Result<Point2<f64>, ProjectError> {
        check_point(p_cam)?;
        let n = Vector2::new(p_cam.x / p_cam.z, p_cam.y / p_cam.z);
        let q = self.distort(&n, false).q;
        Ok(Point2::new(q.x, q.y))
    }

    fn project_jacobians(&self, p_cam: &Vector3<f64>) -> Result<ProjectionJacobians, ProjectError> {
        check_point(p_cam)?;
        let n = Vector2::new(p_cam.x / p_cam.z, p_cam.y / p_cam.z);
        let d = self.distort(&n, true);
        let dq_dp: Matrix2x3<f64> = d.dq_dn * dnormalised_dpoint(p_cam);
        Ok(ProjectionJacobians {
            q_px: Point2::new(d.q.x, d.q.y),
            dq_dp,
            dq_dparams: d.dq_dparams.unwrap_or_else(|| DMatrix::zeros(2, 0)),
        })
    }

    fn unproject(&self, q_px: &Point2<f64>) -> Result<Point2<f64>, UnprojectError> {
        if !(q_px.x.is_finite() && q_px.y.is_finite()) {
            return Err(UnprojectError::NonFinite);
        }
        let target = Vector2::new(q_px.x, q_px.y);
        let x0 = self.initial_guess(&target)?;
        let f = |n: &Vector2<f64>| {
            let d = self.distort(n, false);
            let r = d.q - target;
            (r.x.is_finite() && r.y.is_finite()).then_some((r, d.dq_dn))
        };
        let (n, j) = newton_2d(f, x0, UNPROJECT_TOL).map_err(|e| UnprojectError::NotConverged {
            iterations: e.iterations,
            residual: e.residual,
        })?;
        let radius = n.norm();
        if not_positive(j.determinant()) || !self.monotonic_up_to(radius) {
            return Err(UnprojectError::OutsideValidRegion { radius });
        }
        Ok(Point2::new(n.x, n.y))
    }

    fn monotonic_radius(&self) -> Option<f64> {
        first_nonpositive(|r| self.radial_slope(r), PINHOLE_RADIUS_BOUND)
    }
}
