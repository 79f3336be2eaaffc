//! The photogrammetric Brown–Fraser model, as DBAT (Börlin & Grussenmeyer) and PhotoModeler
//! define it: a *correction* of measured image coordinates, in millimetres.
//!
//! # Image coordinate frame
//! - A pixel `(u, v)` (OpenCV convention, centre of the top-left pixel at (0, 0)) is at
//!   `x_m = u·pitch_x`, `y_m = v·pitch_y` millimetres, x to the right and y_m **down**: DBAT
//!   scales mark coordinates by the pixel pitch as they are (`multiscalepts.m`), so the mm
//!   origin is pixel coordinate (0, 0). Marks from a tool with the (0.5, 0.5) convention must be
//!   converted at the boundary, like every other pixel in the crate.
//! - The principal point `(xp, yp)` is given in that frame, as DBAT and PhotoModeler print it
//!   (for the Olympus C4040Z of the DBAT camcal data, xp ≈ 3.615 mm, yp ≈ 2.613 mm on a
//!   7.25 × 5.44 mm sensor).
//! - The distortion acts on coordinates relative to the principal point with y **up**
//!   (DBAT flips y internally): `x̄ = x_m − xp`, `ȳ = yp − y_m`.
//!
//! # The correction (DBAT "backward / photogrammetric" model, signs as DBAT reports print)
//! ```text
//! (a_x, a_y) = ((1 + B1) x̄ + B2 ȳ,  ȳ)                      affinity / shear (DBAT affine2)
//! r² = a_x² + a_y²
//! x_c = a_x + a_x (K1 r² + K2 r⁴ + K3 r⁶) + P1 (r² + 2 a_x²) + 2 P2 a_x a_y
//! y_c = a_y + a_y (K1 r² + K2 r⁴ + K3 r⁶) + 2 P1 a_x a_y + P2 (r² + 2 a_y²)
//! ```
//! and the collinearity condition, with the camera frame of the crate (x right, y down,
//! z forward): `x_c = c · x/z`, `y_c = −c · y/z`.
//!
//! DBAT stores −K and −P internally and subtracts its "lens distortion" from the measured
//! coordinates (`code/bundle/cammodel/browndist.m`, `brown_euler_cam4.m`,
//! `prob2dbatstruct.m`); the formula above is the same correction written with the values its
//! reports print. K1, K2, K3 are in mm⁻², mm⁻⁴, mm⁻⁶ (the reports label them mm⁻³, mm⁻⁵,
//! mm⁻⁷, the unit of the coefficient times r³), P1, P2 in mm⁻¹, B1, B2 unitless.
//!
//! DBAT's "model 3" aspect parameter `a` (`<aspect>` in its camera XML, "off-unit aspect"
//! `1 − a` in its reports) scales x after the principal point is subtracted, with the pixel
//! height as the pitch in both directions: it is this model with `pitch_x = pitch_y` = the pixel
//! height and `B1 ≈ 1/a − 1` (checked against DBAT's own residuals of the camcal control
//! points in `tests/camera_models.rs`). Open point: the self-calibration that reproduces DBAT's
//! camcal run (`tests/calib.rs`) fits B1 = 0.00038960, equal to DBAT's printed `1 − a`
//! (0.000389598) rather than `1/a − 1` (0.00038975); the two differ at second order (0.007σ
//! here), which the residual check above cannot separate.
//!
//! # Directions
//! Unprojection (pixel → normalised ray) is the closed-form correction. Projection solves
//! the correction for the pixel by Newton's method; its Jacobians follow from the implicit
//! function theorem: with `G(q, θ) = n` the correction written as a function of the pixel q
//! and the parameters θ, `dq/dp = (∂G/∂q)⁻¹ ∂n/∂p` and `dq/dθ = −(∂G/∂q)⁻¹ ∂G/∂θ`.

use nalgebra::{DMatrix, Matrix2, Matrix2x3, Point2, Vector2, Vector3};

use super::{
    check_param, check_point, dnormalised_dpoint, first_nonpositive, newton_2d, not_positive,
    BrownFraser, LensModel, ModelError, ParamGroup, ParamSpec, ParamUnit, ProjectError,
    ProjectionJacobians, UnprojectError,
};

static BROWN_SPECS: [ParamSpec; 10] = [
    ParamSpec {
        name: "c",
        unit: ParamUnit::Millimetre,
        group: ParamGroup::Focal,
        default: 10.0,
        description: "principal distance (camera constant), mm",
    },
    ParamSpec {
        name: "xp",
        unit: ParamUnit::Millimetre,
        group: ParamGroup::PrincipalPoint,
        default: 0.0,
        description: "principal point x, mm from pixel (0, 0), x right",
    },
    ParamSpec {
        name: "yp",
        unit: ParamUnit::Millimetre,
        group: ParamGroup::PrincipalPoint,
        default: 0.0,
        description: "principal point y, mm from pixel (0, 0), y down",
    },
    ParamSpec {
        name: "K1",
        unit: ParamUnit::PerMillimetrePower(2),
        group: ParamGroup::Radial,
        default: 0.0,
        description: "radial K1 (correction K1 r³), mm⁻²",
    },
    ParamSpec {
        name: "K2",
        unit: ParamUnit::PerMillimetrePower(4),
        group: ParamGroup::Radial,
        default: 0.0,
        description: "radial K2 (correction K2 r⁵), mm⁻⁴",
    },
    ParamSpec {
        name: "K3",
        unit: ParamUnit::PerMillimetrePower(6),
        group: ParamGroup::Radial,
        default: 0.0,
        description: "radial K3 (correction K3 r⁷), mm⁻⁶",
    },
    ParamSpec {
        name: "P1",
        unit: ParamUnit::PerMillimetrePower(1),
        group: ParamGroup::Tangential,
        default: 0.0,
        description: "decentring P1, mm⁻¹",
    },
    ParamSpec {
        name: "P2",
        unit: ParamUnit::PerMillimetrePower(1),
        group: ParamGroup::Tangential,
        default: 0.0,
        description: "decentring P2, mm⁻¹",
    },
    ParamSpec {
        name: "B1",
        unit: ParamUnit::Unitless,
        group: ParamGroup::Affinity,
        default: 0.0,
        description: "affinity (x scale 1 + B1)",
    },
    ParamSpec {
        name: "B2",
        unit: ParamUnit::Unitless,
        group: ParamGroup::Affinity,
        default: 0.0,
        description: "shear (x += B2 ȳ)",
    },
];

const MODEL: &str = "brown_fraser";

/// The correction of one pixel with its derivatives.
struct Corrected {
    /// Normalised coordinates (x/z, y/z).
    n: Vector2<f64>,
    /// ∂n/∂q (q = pixel).
    dn_dq: Matrix2<f64>,
    /// ∂n/∂θ, 10 columns.
    dn_dparams: Option<DMatrix<f64>>,
}

impl BrownFraser {
    /// A Brown–Fraser camera from `[c, xp, yp, K1, K2, K3, P1, P2, B1, B2]` (see the module
    /// docs for units and frame), the pixel pitch in mm and the image size in pixels.
    ///
    /// # Errors
    /// [`ModelError::BadParam`] when a value is not finite, c or a pixel pitch is not positive,
    /// or `1 + B1` is not positive.
    pub fn new(
        params: [f64; 10],
        pixel_pitch_x_mm: f64,
        pixel_pitch_y_mm: f64,
        width_px: u32,
        height_px: u32,
    ) -> Result<Self, ModelError> {
        check_param(MODEL, "pixel_pitch_x_mm", pixel_pitch_x_mm, true)?;
        check_param(MODEL, "pixel_pitch_y_mm", pixel_pitch_y_mm, true)?;
        let mut m = Self {
            c_mm: 1.0,
            xp_mm: 0.0,
            yp_mm: 0.0,
            k1: 0.0,
            k2: 0.0,
            k3: 0.0,
            p1: 0.0,
            p2: 0.0,
            b1: 0.0,
            b2: 0.0,
            pixel_pitch_x_mm,
            pixel_pitch_y_mm,
            width_px,
            height_px,
        };
        m.set_params(&params)?;
        Ok(m)
    }

    /// The correction: pixel → normalised coordinates, with derivatives.
    fn correct(&self, q: &Vector2<f64>, want_params: bool) -> Corrected {
        let (px, py) = (self.pixel_pitch_x_mm, self.pixel_pitch_y_mm);
        let xb = q.x * px - self.xp_mm;
        let yb = self.yp_mm - q.y * py;
        let ax = (1.0 + self.b1) * xb + self.b2 * yb;
        let ay = yb;
        let r2 = ax * ax + ay * ay;
        let r4 = r2 * r2;
        let r6 = r4 * r2;
        let kr = self.k1 * r2 + self.k2 * r4 + self.k3 * r6;
        let dkr = self.k1 + 2.0 * self.k2 * r2 + 3.0 * self.k3 * r4; // d kr / d r²
        let (p1, p2) = (self.p1, self.p2);
        let xc = ax + ax * kr + p1 * (r2 + 2.0 * ax * ax) + 2.0 * p2 * ax * ay;
        let yc = ay + ay * kr + 2.0 * p1 * ax * ay + p2 * (r2 + 2.0 * ay * ay);
        let dd_da = Matrix2::new(
            1.0 + kr + 2.0 * dkr * ax * ax + 6.0 * p1 * ax + 2.0 * p2 * ay,
            2.0 * dkr * ax * ay + 2.0 * p1 * ay + 2.0 * p2 * ax,
            2.0 * dkr * ax * ay + 2.0 * p1 * ay + 2.0 * p2 * ax,
            1.0 + kr + 2.0 * dkr * ay * ay + 2.0 * p1 * ax + 6.0 * p2 * ay,
        );
        let a_mat = Matrix2::new(1.0 + self.b1, self.b2, 0.0, 1.0);
        let c = self.c_mm;
        let s = Matrix2::new(1.0 / c, 0.0, 0.0, -1.0 / c);
        let n = Vector2::new(xc / c, -yc / c);
        let sd = s * dd_da;
        let sda = sd * a_mat;
        let dn_dq = sda * Matrix2::new(px, 0.0, 0.0, -py);
        let dn_dparams = want_params.then(|| {
            let cols: [Vector2<f64>; 10] = [
                -n / c,
                sda * Vector2::new(-1.0, 0.0),
                sda * Vector2::new(0.0, 1.0),
                s * Vector2::new(ax * r2, ay * r2),
                s * Vector2::new(ax * r4, ay * r4),
                s * Vector2::new(ax * r6, ay * r6),
                s * Vector2::new(r2 + 2.0 * ax * ax, 2.0 * ax * ay),
                s * Vector2::new(2.0 * ax * ay, r2 + 2.0 * ay * ay),
                sd * Vector2::new(xb, 0.0),
                sd * Vector2::new(yb, 0.0),
            ];
            let mut m = DMatrix::zeros(2, 10);
            for (i, v) in cols.iter().enumerate() {
                m[(0, i)] = v.x;
                m[(1, i)] = v.y;
            }
            m
        });
        Corrected {
            n,
            dn_dq,
            dn_dparams,
        }
    }

    /// d/dr of the radial correction `r (1 + K1 r² + K2 r⁴ + K3 r⁶)`, r in mm.
    fn radial_slope(&self, r: f64) -> f64 {
        let r2 = r * r;
        1.0 + r2 * (3.0 * self.k1 + r2 * (5.0 * self.k2 + r2 * 7.0 * self.k3))
    }

    /// Solves the correction for the pixel of normalised coordinates `n`.
    fn solve_pixel(&self, n: &Vector2<f64>) -> Result<(Vector2<f64>, Matrix2<f64>), ProjectError> {
        let c = self.c_mm;
        // Start from the undistorted pixel.
        let ay = -c * n.y;
        let xb = (c * n.x - self.b2 * ay) / (1.0 + self.b1);
        let q0 = Vector2::new(
            (xb + self.xp_mm) / self.pixel_pitch_x_mm,
            (self.yp_mm - ay) / self.pixel_pitch_y_mm,
        );
        let f = |q: &Vector2<f64>| {
            let k = self.correct(q, false);
            let r = k.n - n;
            (r.x.is_finite() && r.y.is_finite()).then_some((r, k.dn_dq))
        };
        let (q, j) = newton_2d(f, q0, 1e-10).map_err(|e| ProjectError::NotConverged {
            iterations: e.iterations,
            residual: e.residual,
        })?;
        // The measured radius must lie on the increasing branch of the radial correction.
        let xb = q.x * self.pixel_pitch_x_mm - self.xp_mm;
        let yb = self.yp_mm - q.y * self.pixel_pitch_y_mm;
        let r = ((1.0 + self.b1) * xb + self.b2 * yb).hypot(yb);
        let folded = (1..=256).any(|i| not_positive(self.radial_slope(r * f64::from(i) / 256.0)));
        if not_positive(j.determinant()) || folded {
            return Err(ProjectError::OutsideValidRegion { radius: n.norm() });
        }
        Ok((q, j))
    }
}

impl LensModel for BrownFraser {
    fn model_name(&self) -> &'static str {
        MODEL
    }

    fn param_specs(&self) -> &'static [ParamSpec] {
        &BROWN_SPECS
    }

    fn params(&self) -> Vec<f64> {
        vec![
            self.c_mm, self.xp_mm, self.yp_mm, self.k1, self.k2, self.k3, self.p1, self.p2,
            self.b1, self.b2,
        ]
    }

    fn set_params(&mut self, params: &[f64]) -> Result<(), ModelError> {
        let &[c, xp, yp, k1, k2, k3, p1, p2, b1, b2] = params else {
            return Err(ModelError::ParamCount {
                model: MODEL,
                expected: "10".into(),
                got: params.len(),
            });
        };
        for (v, spec) in params.iter().zip(&BROWN_SPECS) {
            check_param(MODEL, spec.name, *v, spec.name == "c")?;
        }
        if not_positive(1.0 + b1) {
            return Err(ModelError::BadParam {
                model: MODEL,
                name: "B1",
                value: b1,
                why: "1 + B1 must be positive",
            });
        }
        self.c_mm = c;
        self.xp_mm = xp;
        self.yp_mm = yp;
        self.k1 = k1;
        self.k2 = k2;
        self.k3 = k3;
        self.p1 = p1;
        self.p2 = p2;
        self.b1 = b1;
        self.b2 = b2;
        Ok(())
    }

    fn project(&self, p_cam: &Vector3<f64>) -> Result<Point2<f64>, ProjectError> {
        check_point(p_cam)?;
        let n = Vector2::new(p_cam.x / p_cam.z, p_cam.y / p_cam.z);
        let (q, _) = self.solve_pixel(&n)?;
        Ok(Point2::new(q.x, q.y))
    }

    fn project_jacobians(&self, p_cam: &Vector3<f64>) -> Result<ProjectionJacobians, ProjectError> {
        check_point(p_cam)?;
        let n = Vector2::new(p_cam.x / p_cam.z, p_cam.y / p_cam.z);
        let (q, _) = self.solve_pixel(&n)?;
        let k = self.correct(&q, true);
        let inv = k
            .dn_dq
            .try_inverse()
            .ok_or(ProjectError::OutsideValidRegion { radius: n.norm() })?;
        let dq_dp: Matrix2x3<f64> = inv * dnormalised_dpoint(p_cam);
        let dq_dparams = -(DMatrix::from_column_slice(2, 2, inv.as_slice())
            * k.dn_dparams.unwrap_or_else(|| DMatrix::zeros(2, 10)));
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
        let n = self.correct(&Vector2::new(q_px.x, q_px.y), false).n;
        Ok(Point2::new(n.x, n.y))
    }

    /// The normalised ideal radius `r_c / c` at the first measured radius `r` (mm, searched to
    /// 20·c) where the radial correction `r (1 + K1 r² + K2 r⁴ + K3 r⁶)` stops increasing.
    fn monotonic_radius(&self) -> Option<f64> {
        first_nonpositive(|r| self.radial_slope(r), 20.0 * self.c_mm).map(|r| {
            let r2 = r * r;
            r * (1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3))) / self.c_mm
        })
    }
}
