//! Kannala–Brandt, as OpenCV's `cv::fisheye` module computes it (without the skew `alpha`).
//!
//! For a point `p = (x, y, z)` of the camera frame (x right, y down, z forward, z > 0), with
//! `a = x/z`, `b = y/z`, `r = √(a² + b²)` and the off-axis angle `θ = atan r`:
//!
//! ```text
//! θ_d = θ (1 + k1 θ² + k2 θ⁴ + k3 θ⁶ + k4 θ⁸)
//! x' = (θ_d / r) a,   y' = (θ_d / r) b        (θ_d / r → 1 on the axis)
//! u = fx x' + cx,     v = fy y' + cy
//! ```
//!
//! Pixels follow the OpenCV convention (centre of the top-left pixel at (0, 0)). Unprojection
//! solves `θ_d(θ) = |(x', y')|` for θ by Newton's method; the result is the normalised ray
//! `(a, b) = (x', y') · tan θ / θ_d`. Points at or behind z = 0 are rejected (θ ≥ 90° cannot be
//! written as normalised coordinates).

use nalgebra::{DMatrix, Matrix2, Matrix2x3, Point2, Vector2, Vector3};

use super::pinhole::{check_intrinsics, INTRINSIC_SPECS};
use super::{
    check_param, check_point, dnormalised_dpoint, first_nonpositive, not_positive, KannalaBrandt,
    LensModel, ModelError, ParamGroup, ParamSpec, ParamUnit, ProjectError, ProjectionJacobians,
    UnprojectError, MAX_NEWTON_ITERATIONS, UNPROJECT_TOL,
};

static KB_SPECS: [ParamSpec; 8] = [
    INTRINSIC_SPECS[0],
    INTRINSIC_SPECS[1],
    INTRINSIC_SPECS[2],
    INTRINSIC_SPECS[3],
    ParamSpec {
        name: "k1",
        unit: ParamUnit::Unitless,
        group: ParamGroup::Radial,
        default: 0.0,
        description: "fisheye θ³ term",
    },
    ParamSpec {
        name: "k2",
        unit: ParamUnit::Unitless,
        group: ParamGroup::Radial,
        default: 0.0,
        description: "fisheye θ⁵ term",
    },
    ParamSpec {
        name: "k3",
        unit: ParamUnit::Unitless,
        group: ParamGroup::Radial,
        default: 0.0,
        description: "fisheye θ⁷ term",
    },
    ParamSpec {
        name: "k4",
        unit: ParamUnit::Unitless,
        group: ParamGroup::Radial,
        default: 0.0,
        description: "fisheye θ⁹ term",
    },
];

/// Below this normalised radius the ratio θ_d/r uses its series expansion.
const SMALL_R: f64 = 1e-7;

impl KannalaBrandt {
    /// A Kannala–Brandt (OpenCV fisheye) camera.
    ///
    /// # Errors
    /// [`ModelError::BadParam`] for a non-finite value or a focal length that is not positive.
    pub fn new(fx: f64, fy: f64, cx: f64, cy: f64, k: [f64; 4]) -> Result<Self, ModelError> {
        check_intrinsics("kannala_brandt", fx, fy, cx, cy)?;
        for (v, spec) in k.iter().zip(&KB_SPECS[4..]) {
            check_param("kannala_brandt", spec.name, *v, false)?;
        }
        Ok(Self { fx, fy, cx, cy, k })
    }

    /// θ_d(θ) and dθ_d/dθ.
    fn theta_d(&self, theta: f64) -> (f64, f64) {
        let [k1, k2, k3, k4] = self.k;
        let t2 = theta * theta;
        let poly = 1.0 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4)));
        let dpoly = 1.0 + t2 * (3.0 * k1 + t2 * (5.0 * k2 + t2 * (7.0 * k3 + t2 * 9.0 * k4)));
        (theta * poly, dpoly)
    }

    /// Projects normalised coordinates; returns q, dq/d(a,b), dq/dparams.
    fn distort(&self, n: &Vector2<f64>) -> (Vector2<f64>, Matrix2<f64>, DMatrix<f64>) {
        let k1 = self.k[0];
        let (a, b) = (n.x, n.y);
        let r2 = a * a + b * b;
        let r = r2.sqrt();
        // s = θ_d / r and g = (ds/dr) / r.
        let (s, g, theta) = if r < SMALL_R {
            // θ = r − r³/3 + …, θ_d = θ + k1 θ³ + … ⇒ s = 1 + (k1 − 1/3) r² + O(r⁴).
            (1.0 + (k1 - 1.0 / 3.0) * r2, 2.0 * (k1 - 1.0 / 3.0), r)
        } else {
            let theta = r.atan();
            let (td, dtd) = self.theta_d(theta);
            let dtheta_dr = 1.0 / (1.0 + r2);
            let s = td / r;
            let ds_dr = (dtd * dtheta_dr - s) / r;
            (s, ds_dr / r, theta)
        };
        let q = Vector2::new(self.fx * s * a + self.cx, self.fy * s * b + self.cy);
        let dxy_dn = Matrix2::new(s + g * a * a, g * a * b, g * a * b, s + g * b * b);
        let dq_dn = Matrix2::new(self.fx, 0.0, 0.0, self.fy) * dxy_dn;
        let mut m = DMatrix::zeros(2, 8);
        m[(0, 0)] = s * a;
        m[(1, 1)] = s * b;
        m[(0, 2)] = 1.0;
        m[(1, 3)] = 1.0;
        // dθ_d/dk_i = θ^(2i+3); d s / dk_i = θ^(2i+3) / r (→ r^(2i+2) on the axis).
        let t2 = theta * theta;
        let base = if r < SMALL_R { r2 } else { theta * t2 / r };
        let mut pw = base;
        for i in 0..4 {
            m[(0, 4 + i)] = self.fx * a * pw;
            m[(1, 4 + i)] = self.fy * b * pw;
            pw *= t2;
        }
        (q, dq_dn, m)
    }
}

impl LensModel for KannalaBrandt {
    fn model_name(&self) -> &'static str {
        "kannala_brandt"
    }

    fn param_specs(&self) -> &'static [ParamSpec] {
        &KB_SPECS
    }

    fn params(&self) -> Vec<f64> {
        let mut p = vec![self.fx, self.fy, self.cx, self.cy];
        p.extend_from_slice(&self.k);
        p
    }

    fn set_params(&mut self, params: &[f64]) -> Result<(), ModelError> {
        let &[fx, fy, cx, cy, k1, k2, k3, k4] = params else {
            return Err(ModelError::ParamCount {
                model: "kannala_brandt",
                expected: "8".into(),
                got: params.len(),
            });
        };
        *self = Self::new(fx, fy, cx, cy, [k1, k2, k3, k4])?;
        Ok(())
    }

    fn project(&self, p_cam: &Vector3<f64>) -> Result<Point2<f64>, ProjectError> {
        check_point(p_cam)?;
        let (q, _, _) = self.distort(&Vector2::new(p_cam.x / p_cam.z, p_cam.y / p_cam.z));
        Ok(Point2::new(q.x, q.y))
    }

    fn project_jacobians(&self, p_cam: &Vector3<f64>) -> Result<ProjectionJacobians, ProjectError> {
        check_point(p_cam)?;
        let (q, dq_dn, dq_dparams) =
            self.distort(&Vector2::new(p_cam.x / p_cam.z, p_cam.y / p_cam.z));
        let dq_dp: Matrix2x3<f64> = dq_dn * dnormalised_dpoint(p_cam);
        Ok(ProjectionJacobians {
            q_px: Point2::new(q.x, q.y),
            dq_dp,
            dq_dparams,
        })
    }

    fn unproject(&self, q_px: &Point2<f64>) -> Result<Point2<f64>, UnprojectError> {
        if !(q_px.x.is_finite() && q_px.y.is_finite()) {
            return Err(UnprojectError::NonFinite);
        }
        let xp = Vector2::new((q_px.x - self.cx) / self.fx, (q_px.y - self.cy) / self.fy);
        let td_target = xp.norm();
        if td_target == 0.0 {
            return Ok(Point2::new(0.0, 0.0));
        }
        // Newton on θ_d(θ) = td_target, θ in [0, π/2).
        let half_pi = std::f64::consts::FRAC_PI_2;
        let mut theta = td_target.min(1.5);
        for it in 0..MAX_NEWTON_ITERATIONS {
            let (td, dtd) = self.theta_d(theta);
            if not_positive(dtd) {
                return Err(UnprojectError::OutsideValidRegion {
                    radius: theta.tan(),
                });
            }
            let step = (td - td_target) / dtd;
            let mut next = theta - step;
            if next <= 0.0 {
                next = 0.5 * theta;
            }
            if next >= half_pi {
                next = 0.5 * (theta + half_pi);
            }
            // Error in normalised radius: d tan θ = (1 + tan²θ) dθ.
            let r_next = next.tan();
            let err = step.abs() * (1.0 + r_next * r_next);
            theta = next;
            if err <= UNPROJECT_TOL {
                let (_, dtd) = self.theta_d(theta);
                if not_positive(dtd) {
                    return Err(UnprojectError::OutsideValidRegion { radius: r_next });
                }
                let scale = r_next / td_target;
                return Ok(Point2::new(xp.x * scale, xp.y * scale));
            }
            if it + 1 == MAX_NEWTON_ITERATIONS {
                return Err(UnprojectError::NotConverged {
                    iterations: MAX_NEWTON_ITERATIONS,
                    residual: err,
                });
            }
        }
        Err(UnprojectError::NotConverged {
            iterations: MAX_NEWTON_ITERATIONS,
            residual: f64::NAN,
        })
    }

    /// The angle θ (rad, not tan θ) up to which θ_d(θ) increases, searched to π.
    fn monotonic_radius(&self) -> Option<f64> {
        first_nonpositive(|t| self.theta_d(t).1, std::f64::consts::PI)
    }
}
