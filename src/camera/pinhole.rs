//! The pinhole model.
//!
//! A point `p = (x, y, z)` of the camera frame (x right, y down, z forward, z > 0) maps to the
//! pixel (OpenCV convention, centre of the top-left pixel at (0, 0))
//!
//! ```text
//! u = fx · x/z + cx
//! v = fy · y/z + cy
//! ```
//!
//! The inverse is closed-form: `(x/z, y/z) = ((u − cx)/fx, (v − cy)/fy)`.

use nalgebra::{DMatrix, Matrix2x3, Point2, Vector3};

use super::{
    check_param, check_point, dnormalised_dpoint, LensModel, ModelError, ParamGroup, ParamSpec,
    ParamUnit, Pinhole, ProjectError, ProjectionJacobians, UnprojectError,
};

/// Focal lengths and principal point, shared by every pixel-based model (OpenCV, fisheye).
pub(crate) const INTRINSIC_SPECS: [ParamSpec; 4] = [
    ParamSpec {
        name: "fx",
        unit: ParamUnit::Pixel,
        group: ParamGroup::Focal,
        default: 1000.0,
        description: "focal length in x, px",
    },
    ParamSpec {
        name: "fy",
        unit: ParamUnit::Pixel,
        group: ParamGroup::Focal,
        default: 1000.0,
        description: "focal length in y, px",
    },
    ParamSpec {
        name: "cx",
        unit: ParamUnit::Pixel,
        group: ParamGroup::PrincipalPoint,
        default: 0.0,
        description: "principal point x, px (OpenCV convention: top-left pixel centre at 0)",
    },
    ParamSpec {
        name: "cy",
        unit: ParamUnit::Pixel,
        group: ParamGroup::PrincipalPoint,
        default: 0.0,
        description: "principal point y, px (OpenCV convention: top-left pixel centre at 0)",
    },
];

static PINHOLE_SPECS: [ParamSpec; 4] = INTRINSIC_SPECS;

/// Validates fx, fy (finite, positive) and cx, cy (finite).
pub(crate) fn check_intrinsics(
    model: &'static str,
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
) -> Result<(), ModelError> {
    check_param(model, "fx", fx, true)?;
    check_param(model, "fy", fy, true)?;
    check_param(model, "cx", cx, false)?;
    check_param(model, "cy", cy, false)?;
    Ok(())
}

impl Pinhole {
    /// A pinhole camera.
    ///
    /// # Errors
    /// [`ModelError::BadParam`] if a value is not finite or a focal length is not positive.
    pub fn new(fx: f64, fy: f64, cx: f64, cy: f64) -> Result<Self, ModelError> {
        check_intrinsics("pinhole", fx, fy, cx, cy)?;
        Ok(Self { fx, fy, cx, cy })
    }
}

impl LensModel for Pinhole {
    fn model_name(&self) -> &'static str {
        "pinhole"
    }

    fn param_specs(&self) -> &'static [ParamSpec] {
        &PINHOLE_SPECS
    }

    fn params(&self) -> Vec<f64> {
        vec![self.fx, self.fy, self.cx, self.cy]
    }

    fn set_params(&mut self, params: &[f64]) -> Result<(), ModelError> {
        let &[fx, fy, cx, cy] = params else {
            return Err(ModelError::ParamCount {
                model: "pinhole",
                expected: "4".into(),
                got: params.len(),
            });
        };
        *self = Self::new(fx, fy, cx, cy)?;
        Ok(())
    }

    fn project(&self, p_cam: &Vector3<f64>) -> Result<Point2<f64>, ProjectError> {
        check_point(p_cam)?;
        Ok(Point2::new(
            self.fx * p_cam.x / p_cam.z + self.cx,
            self.fy * p_cam.y / p_cam.z + self.cy,
        ))
    }

    fn project_jacobians(&self, p_cam: &Vector3<f64>) -> Result<ProjectionJacobians, ProjectError> {
        let q_px = self.project(p_cam)?;
        let (a, b) = (p_cam.x / p_cam.z, p_cam.y / p_cam.z);
        let dn = dnormalised_dpoint(p_cam);
        let dq_dp = Matrix2x3::from_rows(&[dn.row(0) * self.fx, dn.row(1) * self.fy]);
        let mut dq_dparams = DMatrix::zeros(2, 4);
        dq_dparams[(0, 0)] = a;
        dq_dparams[(1, 1)] = b;
        dq_dparams[(0, 2)] = 1.0;
        dq_dparams[(1, 3)] = 1.0;
        Ok(ProjectionJacobians {
            q_px,
            dq_dp,
            dq_dparams,
        })
    }

    fn unproject(&self, q_px: &Point2<f64>) -> Result<Point2<f64>, UnprojectError> {
        if !(q_px.x.is_finite() && q_px.y.is_finite()) {
            return Err(UnprojectError::NonFinite);
        }
        Ok(Point2::new(
            (q_px.x - self.cx) / self.fx,
            (q_px.y - self.cy) / self.fy,
        ))
    }

    fn monotonic_radius(&self) -> Option<f64> {
        None
    }
}
