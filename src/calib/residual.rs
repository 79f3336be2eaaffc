//! The reprojection residual: an observed pixel against `project(R(r)·X + t)`.

use nalgebra::{Matrix3, Vector3};

use crate::adjust::{Jacobians, Residual};
use crate::camera::{AnyLens, LensModel};
use crate::geom::{rotation_from_angle_axis, rotation_from_angle_axis_jacobian};

/// Reprojection residual `e = project(R(r)·X + t) − q_obs`, in pixels (OpenCV convention,
/// centre of the top-left pixel at (0, 0)).
///
/// Parameter blocks, in order:
/// 1. the intrinsics of the lens, in [`LensModel::param_specs`] order;
/// 2. the pose `cam_from_world` as `[r_x, r_y, r_z, t_x, t_y, t_z]` (angle-axis in radians,
///    translation in object units, p_cam = R(r)·p_world + t, camera frame x right, y down,
///    z forward);
/// 3. the object point `X` (3 coordinates, world frame) — unless the point is fixed, then it is
///    stored in the residual and there are only two blocks.
///
/// Jacobians are analytic: the lens's `dq/dp` and `dq/dparams`, and the angle-axis derivative of
/// [`rotation_from_angle_axis_jacobian`].
#[derive(Debug, Clone)]
pub struct Reprojection {
    lens: AnyLens,
    observed_px: [f64; 2],
    fixed_point: Option<Vector3<f64>>,
}

impl Reprojection {
    /// A residual of an observed pixel `observed_px`, with `lens` as the model template (its
    /// parameter values are replaced by the intrinsics block at each evaluation) and an
    /// optional fixed object point (then the point is not a parameter block).
    #[must_use]
    pub fn new(lens: AnyLens, observed_px: [f64; 2], fixed_point: Option<Vector3<f64>>) -> Self {
        Self {
            lens,
            observed_px,
            fixed_point,
        }
    }
}

impl Residual for Reprojection {
    fn num_residuals(&self) -> usize {
        2
    }

    fn block_sizes(&self) -> Vec<usize> {
        let n = self.lens.param_specs().len();
        if self.fixed_point.is_some() {
            vec![n, 6]
        } else {
            vec![n, 6, 3]
        }
    }

    fn evaluate(
        &self,
        params: &[&[f64]],
        residuals: &mut [f64],
        jacobians: Option<&mut Jacobians<'_>>,
    ) -> bool {
        let mut lens = self.lens.clone();
        if lens.set_params(params[0]).is_err() {
            return false;
        }
        let pose = params[1];
        let r = Vector3::new(pose[0], pose[1], pose[2]);
        let t = Vector3::new(pose[3], pose[4], pose[5]);
        let x = match self.fixed_point {
            Some(p) => p,
            None => match params.get(2) {
                Some(p) if p.len() == 3 => Vector3::new(p[0], p[1], p[2]),
                _ => return false,
            },
        };
        let rot: Matrix3<f64> = rotation_from_angle_axis(&r);
        let p_cam = rot * x + t;
        let Some(jac) = jacobians else {
            let Ok(q) = lens.project(&p_cam) else {
                return false;
            };
            residuals[0] = q.x - self.observed_px[0];
            residuals[1] = q.y - self.observed_px[1];
            return true;
        };
        let Ok(pj) = lens.project_jacobians(&p_cam) else {
            return false;
        };
        residuals[0] = pj.q_px.x - self.observed_px[0];
        residuals[1] = pj.q_px.y - self.observed_px[1];
        let n = pj.dq_dparams.ncols();
        if let Some(b) = jac.block_mut(0) {
            for row in 0..2 {
                for c in 0..n {
                    b[row * n + c] = pj.dq_dparams[(row, c)];
                }
            }
        }
        if let Some(b) = jac.block_mut(1) {
            let dr = rotation_from_angle_axis_jacobian(&r);
            for (i, d) in dr.iter().enumerate() {
                // ∂(R X)/∂r_i, R flattened row-major.
                let v = Vector3::new(
                    d[0] * x[0] + d[1] * x[1] + d[2] * x[2],
                    d[3] * x[0] + d[4] * x[1] + d[5] * x[2],
                    d[6] * x[0] + d[7] * x[1] + d[8] * x[2],
                );
                let dq = pj.dq_dp * v;
                b[i] = dq[0];
                b[6 + i] = dq[1];
            }
            for i in 0..3 {
                b[3 + i] = pj.dq_dp[(0, i)];
                b[9 + i] = pj.dq_dp[(1, i)];
            }
        }
        if self.fixed_point.is_none() {
            if let Some(b) = jac.block_mut(2) {
                let d = pj.dq_dp * rot;
                for row in 0..2 {
                    for c in 0..3 {
                        b[row * 3 + c] = d[(row, c)];
                    }
                }
            }
        }
        true
    }
}
