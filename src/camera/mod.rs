//! Cameras: the [`LensModel`] trait, the lens models, and camera files ([`io`]).
//!
//! Pixel convention: OpenCV's, the centre of the top-left pixel is (0, 0). Camera frame: x
//! right, y down, z forward. Every model describes its parameters once, in a static
//! [`ParamSpec`] table whose order is the storage order; file I/O, `camera show`, fixing
//! parameters by name and report labels are all driven from that table.
//!
//! Models:
//! - [`Pinhole`]: fx, fy, cx, cy.
//! - [`OpenCv`]: fx, fy, cx, cy and 4, 5, 8, 12 or 14 distortion coefficients in OpenCV's order
//!   k1, k2, p1, p2, k3, k4, k5, k6, s1, s2, s3, s4, τx, τy.
//! - [`BrownFraser`]: the photogrammetric model (c, xp, yp, K1..K3, P1, P2, B1, B2) in
//!   millimetres with an explicit pixel pitch; the correction applies to *measured* image
//!   coordinates, so projection is the iterative direction.
//! - [`KannalaBrandt`]: OpenCV's fisheye model, fx, fy, cx, cy, k1..k4.

pub mod compare;
pub mod io;

mod brown;
mod kannala_brandt;
mod opencv;
mod pinhole;

pub use opencv::OPENCV_DIST_COUNTS;

use nalgebra::{DMatrix, Matrix2, Matrix2x3, Point2, Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// Unit of a lens parameter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ParamUnit {
    /// Pixels.
    Pixel,
    /// Millimetres.
    Millimetre,
    /// Dimensionless (distortion of normalised coordinates).
    Unitless,
    /// Inverse powers of millimetres (photogrammetric distortion terms, e.g. K1 in mm⁻²).
    PerMillimetrePower(i8),
    /// Radians (e.g. the tilt angles τx, τy).
    Radian,
}

/// Which group a parameter belongs to, so that a whole group can be fixed or freed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ParamGroup {
    /// Focal length / principal distance.
    Focal,
    /// Principal point.
    PrincipalPoint,
    /// Radial distortion.
    Radial,
    /// Decentring (tangential) distortion.
    Tangential,
    /// Thin-prism distortion.
    ThinPrism,
    /// Sensor tilt.
    Tilt,
    /// Affinity and shear (B1, B2).
    Affinity,
}

/// The description of one lens parameter: the single source of names, order, units and defaults.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ParamSpec {
    /// The name as written in files and on the command line (`fx`, `k1`, `P2`, …).
    pub name: &'static str,
    /// Unit.
    pub unit: ParamUnit,
    /// Group.
    pub group: ParamGroup,
    /// Default value (0 for distortion terms).
    pub default: f64,
    /// One line for people.
    pub description: &'static str,
}

/// Why a point could not be projected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ProjectError {
    /// The point is at or behind the camera's z = 0 plane (for models that cannot see there).
    #[error("point is behind the camera (z = {z})")]
    BehindCamera {
        /// The point's z in the camera frame.
        z: f64,
    },
    /// A coordinate is NaN or infinite.
    #[error("point has a non-finite coordinate")]
    NonFinite,
    /// The iterative projection (Brown–Fraser) converged to a point where the distortion folds
    /// over: the point lies outside the model's valid region.
    #[error(
        "point projects outside the valid (monotonic) region of the lens model (radius {radius})"
    )]
    OutsideValidRegion {
        /// The normalised radius of the point.
        radius: f64,
    },
    /// An iterative projection (Brown–Fraser) did not converge.
    #[error("projection did not converge after {iterations} iterations (residual {residual})")]
    NotConverged {
        /// Iterations used.
        iterations: usize,
        /// Last residual.
        residual: f64,
    },
}

/// Why a pixel could not be unprojected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum UnprojectError {
    /// A coordinate is NaN or infinite.
    #[error("pixel has a non-finite coordinate")]
    NonFinite,
    /// The iteration did not reach 1e-12 in normalised coordinates.
    #[error("unprojection did not converge after {iterations} iterations (residual {residual})")]
    NotConverged {
        /// Iterations used.
        iterations: usize,
        /// Last residual in normalised coordinates.
        residual: f64,
    },
    /// The iteration converged to a point where the distortion folds over (the Jacobian
    /// determinant of the projection is not positive): the pixel lies outside the model's
    /// valid region, where preimages are not unique.
    #[error("pixel maps outside the valid (monotonic) region of the lens model (radius {radius})")]
    OutsideValidRegion {
        /// The radius of the solution found, in normalised coordinates.
        radius: f64,
    },
}

/// Errors in building or changing a model.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ModelError {
    /// Wrong number of parameters.
    #[error("{model} takes {expected} parameters, got {got}")]
    ParamCount {
        /// Model name.
        model: &'static str,
        /// Expected counts, in words.
        expected: String,
        /// What was given.
        got: usize,
    },
    /// The model name is not known (or needs more than its parameters, like `brown_fraser`).
    #[error("unknown lens model {name:?}")]
    UnknownModel {
        /// The name given.
        name: String,
    },
    /// A parameter value is not acceptable (non-finite, zero focal length, …).
    #[error("{model}: parameter {name} = {value} is invalid: {why}")]
    BadParam {
        /// Model name.
        model: &'static str,
        /// Parameter name.
        name: &'static str,
        /// Value.
        value: f64,
        /// Why.
        why: &'static str,
    },
}

/// Projection with its analytic Jacobians.
#[derive(Debug, Clone, PartialEq)]
pub struct ProjectionJacobians {
    /// The pixel (OpenCV convention).
    pub q_px: Point2<f64>,
    /// d pixel / d point (camera frame), 2×3.
    pub dq_dp: Matrix2x3<f64>,
    /// d pixel / d parameters, 2×N in [`LensModel::param_specs`] order.
    pub dq_dparams: DMatrix<f64>,
}

/// A lens model: projection from the camera frame to pixels and back.
///
/// Camera frame x right, y down, z forward; pixels in the OpenCV convention.
pub trait LensModel {
    /// Model name as in files (`pinhole`, `opencv8`, `brown_fraser`, `kannala_brandt`).
    fn model_name(&self) -> &'static str;
    /// Parameter table, in storage order.
    fn param_specs(&self) -> &'static [ParamSpec];
    /// Current parameter values, in [`LensModel::param_specs`] order.
    fn params(&self) -> Vec<f64>;
    /// Replaces all parameter values.
    ///
    /// # Errors
    /// [`ModelError`] on a wrong count or invalid value.
    fn set_params(&mut self, params: &[f64]) -> Result<(), ModelError>;
    /// Projects a point of the camera frame to a pixel.
    ///
    /// # Errors
    /// [`ProjectError`] when the point cannot be seen by the model.
    fn project(&self, p_cam: &Vector3<f64>) -> Result<Point2<f64>, ProjectError>;
    /// Projects with analytic Jacobians with respect to the point and the parameters.
    ///
    /// # Errors
    /// As [`LensModel::project`].
    fn project_jacobians(&self, p_cam: &Vector3<f64>) -> Result<ProjectionJacobians, ProjectError>;
    /// Unprojects a pixel to normalised coordinates (x/z, y/z) — the ray (x, y, 1) — converged to
    /// 1e-12 in normalised coordinates.
    ///
    /// # Errors
    /// [`UnprojectError::NotConverged`] when the iteration does not converge.
    fn unproject(&self, q_px: &Point2<f64>) -> Result<Point2<f64>, UnprojectError>;
    /// The radius in normalised coordinates (tan of the off-axis angle for pinhole-like models,
    /// the angle θ for fisheye) up to which radial distortion is monotonic: the model's valid
    /// region. `None` when it is monotonic everywhere.
    fn monotonic_radius(&self) -> Option<f64>;
}

/// The pinhole model: `u = fx·x/z + cx`, `v = fy·y/z + cy`.
///
/// Camera frame x right, y down, z forward (z > 0); pixels in the OpenCV convention (centre of
/// the top-left pixel at (0, 0)). The inverse is `((u − cx)/fx, (v − cy)/fy)`.
///
/// ```
/// use boresight::camera::{LensModel, Pinhole};
/// use nalgebra::{Point2, Vector3};
/// let cam = Pinhole::new(800.0, 800.0, 320.0, 240.0).unwrap();
/// let q = cam.project(&Vector3::new(0.1, -0.2, 2.0)).unwrap();
/// assert_eq!(q, Point2::new(360.0, 160.0));
/// assert_eq!(cam.unproject(&q).unwrap(), Point2::new(0.05, -0.1));
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Pinhole {
    /// Focal length in x, px.
    pub fx: f64,
    /// Focal length in y, px.
    pub fy: f64,
    /// Principal point x, px.
    pub cx: f64,
    /// Principal point y, px.
    pub cy: f64,
}

/// OpenCV's radial-tangential model (with rational, thin-prism and tilt terms), exactly as
/// `cv::projectPoints` computes it.
///
/// With `x' = x/z`, `y' = y/z`, `r² = x'² + y'²` (camera frame x right, y down, z forward):
/// ```text
/// R   = (1 + k1 r² + k2 r⁴ + k3 r⁶) / (1 + k4 r² + k5 r⁴ + k6 r⁶)
/// x'' = x' R + 2 p1 x' y' + p2 (r² + 2 x'²) + s1 r² + s2 r⁴
/// y'' = y' R + p1 (r² + 2 y'²) + 2 p2 x' y' + s3 r² + s4 r⁴
/// (X, Y, Z)ᵀ = T(τx, τy)·(x'', y'', 1)ᵀ,  u = fx X/Z + cx,  v = fy Y/Z + cy
/// ```
/// `T` is OpenCV's `computeTiltProjectionMatrix`: `Rxy = Ry(τy)·Rx(τx)` and
/// `T = [[Rxy₂₂, 0, −Rxy₀₂], [0, Rxy₂₂, −Rxy₁₂], [0, 0, 1]]·Rxy`, identity without tilt.
/// Missing coefficients (4, 5, 8, 12 given) are zero. Pixels in the OpenCV convention.
///
/// [`LensModel::unproject`] solves this by Newton's method to 1e-12 in normalised coordinates
/// and refuses pixels whose only preimages lie beyond the fold of the radial distortion
/// ([`UnprojectError::OutsideValidRegion`]); [`LensModel::monotonic_radius`] is that fold,
/// searched out to r = 20 (87°).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OpenCv {
    /// Focal length in x, px.
    pub fx: f64,
    /// Focal length in y, px.
    pub fy: f64,
    /// Principal point x, px.
    pub cx: f64,
    /// Principal point y, px.
    pub cy: f64,
    /// 4, 5, 8, 12 or 14 coefficients in OpenCV's order k1, k2, p1, p2, k3, k4, k5, k6, s1, s2,
    /// s3, s4, τx, τy.
    pub dist: Vec<f64>,
}

/// The photogrammetric Brown–Fraser model as DBAT defines it: a correction of *measured*
/// image coordinates in millimetres, so unprojection is closed-form and projection iterates.
///
/// Frame: a pixel `(u, v)` (OpenCV convention) is at `x_m = u·pitch_x`, `y_m = v·pitch_y` mm
/// (origin at pixel (0, 0), y down, as DBAT scales its marks); `(xp, yp)` is in that frame.
/// With `x̄ = x_m − xp`, `ȳ = yp − y_m` (y up):
/// ```text
/// (a_x, a_y) = ((1 + B1) x̄ + B2 ȳ, ȳ),   r² = a_x² + a_y²
/// x_c = a_x (1 + K1 r² + K2 r⁴ + K3 r⁶) + P1 (r² + 2 a_x²) + 2 P2 a_x a_y
/// y_c = a_y (1 + K1 r² + K2 r⁴ + K3 r⁶) + 2 P1 a_x a_y + P2 (r² + 2 a_y²)
/// x/z = x_c / c,   y/z = −y_c / c          (camera frame x right, y down, z forward)
/// ```
/// Signs are those printed by DBAT and PhotoModeler reports. DBAT's model-3 aspect `a` is
/// `B1 = 1/a − 1` with both pitches equal to the pixel height. Projection solves the
/// correction by Newton's method; its Jacobians follow from the implicit function theorem.
/// [`LensModel::monotonic_radius`] is `r_c/c` at the first measured radius (searched to 20·c)
/// where `r (1 + K1 r² + K2 r⁴ + K3 r⁶)` stops increasing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BrownFraser {
    /// Principal distance, mm.
    pub c_mm: f64,
    /// Principal point x, mm.
    pub xp_mm: f64,
    /// Principal point y, mm.
    pub yp_mm: f64,
    /// Radial K1, mm⁻².
    pub k1: f64,
    /// Radial K2, mm⁻⁴.
    pub k2: f64,
    /// Radial K3, mm⁻⁶.
    pub k3: f64,
    /// Decentring P1, mm⁻¹.
    pub p1: f64,
    /// Decentring P2, mm⁻¹.
    pub p2: f64,
    /// Affinity B1.
    pub b1: f64,
    /// Shear B2.
    pub b2: f64,
    /// Pixel pitch in x, mm (fixed, not estimated).
    pub pixel_pitch_x_mm: f64,
    /// Pixel pitch in y, mm (fixed, not estimated).
    pub pixel_pitch_y_mm: f64,
    /// Image width, px (informational: the mm frame origin is pixel (0, 0), see `brown.rs`).
    pub width_px: u32,
    /// Image height, px.
    pub height_px: u32,
}

/// Kannala–Brandt, as OpenCV's `fisheye` module: θ_d = θ(1 + k1θ² + k2θ⁴ + k3θ⁶ + k4θ⁸).
///
/// With `a = x/z`, `b = y/z`, `r = √(a² + b²)`, `θ = atan r` (z > 0):
/// `u = fx·(θ_d/r)·a + cx`, `v = fy·(θ_d/r)·b + cy` (θ_d/r → 1 on the axis). No skew term
/// (OpenCV's `alpha` = 0). [`LensModel::monotonic_radius`] returns the *angle* θ (rad, searched
/// to π) where dθ_d/dθ stops being positive. Pixels in the OpenCV convention.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KannalaBrandt {
    /// Focal length in x, px.
    pub fx: f64,
    /// Focal length in y, px.
    pub fy: f64,
    /// Principal point x, px.
    pub cx: f64,
    /// Principal point y, px.
    pub cy: f64,
    /// k1..k4.
    pub k: [f64; 4],
}

/// Any lens model: the enum that dispatches [`LensModel`] with a `match`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "model", rename_all = "snake_case")]
pub enum AnyLens {
    /// Pinhole.
    Pinhole(Pinhole),
    /// OpenCV radial-tangential.
    OpenCv(OpenCv),
    /// Photogrammetric Brown–Fraser.
    BrownFraser(BrownFraser),
    /// Kannala–Brandt fisheye.
    KannalaBrandt(KannalaBrandt),
}

/// A camera: a lens model and the image size.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Camera {
    /// The lens model.
    pub lens: AnyLens,
    /// Image width, px.
    pub width_px: u32,
    /// Image height, px.
    pub height_px: u32,
}

impl AnyLens {
    /// Builds a model from its name ([`LensModel::model_name`]: `pinhole`, `opencv4`, `opencv5`,
    /// `opencv8`, `opencv12`, `opencv14`, `kannala_brandt`) and its parameters in
    /// [`LensModel::param_specs`] order. `brown_fraser` also needs the pixel pitch and image
    /// size: use [`BrownFraser::new`].
    ///
    /// # Errors
    /// [`ModelError::UnknownModel`], [`ModelError::ParamCount`] or [`ModelError::BadParam`].
    pub fn from_name_and_params(name: &str, params: &[f64]) -> Result<Self, ModelError> {
        let count = |expected: usize| {
            if params.len() == expected {
                Ok(())
            } else {
                Err(ModelError::ParamCount {
                    model: "lens",
                    expected: format!("{expected} for {name}"),
                    got: params.len(),
                })
            }
        };
        let dist_count = match name {
            "pinhole" => {
                count(4)?;
                return Ok(Self::Pinhole(Pinhole::new(
                    params[0], params[1], params[2], params[3],
                )?));
            }
            "kannala_brandt" => {
                count(8)?;
                let k = [params[4], params[5], params[6], params[7]];
                return Ok(Self::KannalaBrandt(KannalaBrandt::new(
                    params[0], params[1], params[2], params[3], k,
                )?));
            }
            "opencv4" => 4,
            "opencv5" => 5,
            "opencv8" => 8,
            "opencv12" => 12,
            "opencv14" => 14,
            _ => {
                return Err(ModelError::UnknownModel {
                    name: name.to_string(),
                })
            }
        };
        count(4 + dist_count)?;
        Ok(Self::OpenCv(OpenCv::new(
            params[0],
            params[1],
            params[2],
            params[3],
            params[4..].to_vec(),
        )?))
    }

    /// The model as a trait object.
    #[must_use]
    pub fn as_lens(&self) -> &dyn LensModel {
        match self {
            Self::Pinhole(m) => m,
            Self::OpenCv(m) => m,
            Self::BrownFraser(m) => m,
            Self::KannalaBrandt(m) => m,
        }
    }
}

impl LensModel for AnyLens {
    fn model_name(&self) -> &'static str {
        self.as_lens().model_name()
    }
    fn param_specs(&self) -> &'static [ParamSpec] {
        self.as_lens().param_specs()
    }
    fn params(&self) -> Vec<f64> {
        self.as_lens().params()
    }
    fn set_params(&mut self, params: &[f64]) -> Result<(), ModelError> {
        match self {
            Self::Pinhole(m) => m.set_params(params),
            Self::OpenCv(m) => m.set_params(params),
            Self::BrownFraser(m) => m.set_params(params),
            Self::KannalaBrandt(m) => m.set_params(params),
        }
    }
    fn project(&self, p_cam: &Vector3<f64>) -> Result<Point2<f64>, ProjectError> {
        self.as_lens().project(p_cam)
    }
    fn project_jacobians(&self, p_cam: &Vector3<f64>) -> Result<ProjectionJacobians, ProjectError> {
        self.as_lens().project_jacobians(p_cam)
    }
    fn unproject(&self, q_px: &Point2<f64>) -> Result<Point2<f64>, UnprojectError> {
        self.as_lens().unproject(q_px)
    }
    fn monotonic_radius(&self) -> Option<f64> {
        self.as_lens().monotonic_radius()
    }
}

/// Tolerance of every unprojection: the Newton step in normalised coordinates.
pub(crate) const UNPROJECT_TOL: f64 = 1e-12;

/// Iteration limit of the Newton solvers.
pub(crate) const MAX_NEWTON_ITERATIONS: usize = 100;

/// Outcome of a failed [`newton_2d`] solve.
#[derive(Debug, Clone, Copy)]
pub(crate) struct NewtonFailure {
    pub iterations: usize,
    pub residual: f64,
}

/// Solves `f(x) = 0` for x in R² by Newton's method with step halving on |f|.
///
/// `f` returns the residual and its 2×2 Jacobian. Converged when the full Newton step
/// `|J⁻¹ f|` (max-norm, in the units of x) is at most `tol`. Returns the solution and the
/// Jacobian there.
pub(crate) fn newton_2d<F>(
    f: F,
    x0: Vector2<f64>,
    tol: f64,
) -> Result<(Vector2<f64>, Matrix2<f64>), NewtonFailure>
where
    F: Fn(&Vector2<f64>) -> Option<(Vector2<f64>, Matrix2<f64>)>,
{
    let fail = |iterations: usize, residual: f64| NewtonFailure {
        iterations,
        residual,
    };
    let mut x = x0;
    let Some((mut r, mut j)) = f(&x) else {
        return Err(fail(0, f64::INFINITY));
    };
    for it in 0..MAX_NEWTON_ITERATIONS {
        let Some(step) = j.lu().solve(&r) else {
            return Err(fail(it, f64::INFINITY));
        };
        let step_size = step.amax();
        if !step_size.is_finite() {
            return Err(fail(it, f64::INFINITY));
        }
        if step_size <= tol {
            // One more full step polishes the last bits; keep it only if it does not hurt.
            let x_new = x - step;
            if let Some((r_new, j_new)) = f(&x_new) {
                if r_new.amax() <= r.amax() {
                    return Ok((x_new, j_new));
                }
            }
            return Ok((x, j));
        }
        // Step halving: accept the first step that reduces |f|.
        let norm0 = r.norm();
        let mut t = 1.0;
        let mut accepted = None;
        for _ in 0..30 {
            let x_try = x - step * t;
            if let Some((r_try, j_try)) = f(&x_try) {
                if r_try.norm() < norm0 || (t == 1.0 && r_try.norm() <= norm0) {
                    accepted = Some((x_try, r_try, j_try));
                    break;
                }
            }
            t *= 0.5;
        }
        match accepted {
            Some((xn, rn, jn)) => {
                x = xn;
                r = rn;
                j = jn;
            }
            None => return Err(fail(it + 1, step_size)),
        }
        if r.amax() == 0.0 {
            return Ok((x, j));
        }
    }
    let residual = j
        .lu()
        .solve(&r)
        .map_or(f64::INFINITY, |s: Vector2<f64>| s.amax());
    Err(fail(MAX_NEWTON_ITERATIONS, residual))
}

/// The first radius in `(0, r_max]` where the derivative `d(r)` of a radial mapping is not
/// positive, located by a fine scan and bisection; `None` if it stays positive.
pub(crate) fn first_nonpositive(d: impl Fn(f64) -> f64, r_max: f64) -> Option<f64> {
    const STEPS: usize = 20_000;
    let mut prev = 0.0;
    for i in 1..=STEPS {
        let r = r_max * (i as f64) / (STEPS as f64);
        let v = d(r);
        if not_positive(v) {
            // bisection on (prev, r]
            let (mut lo, mut hi) = (prev, r);
            for _ in 0..80 {
                let mid = 0.5 * (lo + hi);
                if d(mid) > 0.0 {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            return Some(hi);
        }
        prev = r;
    }
    None
}

/// Checks a point of the camera frame: finite coordinates and z > 0.
pub(crate) fn check_point(p: &Vector3<f64>) -> Result<(), ProjectError> {
    if !p.iter().all(|v| v.is_finite()) {
        return Err(ProjectError::NonFinite);
    }
    if p.z <= 0.0 {
        return Err(ProjectError::BehindCamera { z: p.z });
    }
    Ok(())
}

/// d(x/z, y/z)/d(x, y, z).
pub(crate) fn dnormalised_dpoint(p: &Vector3<f64>) -> Matrix2x3<f64> {
    let iz = 1.0 / p.z;
    Matrix2x3::new(iz, 0.0, -p.x * iz * iz, 0.0, iz, -p.y * iz * iz)
}

/// Validates a parameter: finite, and positive when `positive` is set.
pub(crate) fn check_param(
    model: &'static str,
    name: &'static str,
    value: f64,
    positive: bool,
) -> Result<(), ModelError> {
    if !value.is_finite() {
        return Err(ModelError::BadParam {
            model,
            name,
            value,
            why: "not finite",
        });
    }
    if positive && not_positive(value) {
        return Err(ModelError::BadParam {
            model,
            name,
            value,
            why: "must be positive",
        });
    }
    Ok(())
}

/// True when `v` is NaN or not greater than zero.
pub(crate) fn not_positive(v: f64) -> bool {
    v.is_nan() || v <= 0.0
}
