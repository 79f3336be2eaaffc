//! The reprojection residual: an observed pixel against `project(R(r)·X + t)`.

use nalgebra::{Matrix3, Vector3};

use crate::adjust::{Jacobians, Residual};
use nalgebra::Matrix2x3;

use crate::camera::{AnyLens, BrownFraser, LensModel};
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
            return project_residual(&lens, &p_cam, self.observed_px, residuals);
        };
        let Some(dq_dp) =
            project_residual_intrinsics(&lens, &p_cam, self.observed_px, residuals, jac)
        else {
            return false;
        };
        chain_pose_point(jac, &dq_dp, &r, &rot, &x, self.fixed_point.is_none());
        true
    }
}

/// Reprojection of a fixed corner of a warped planar board ([`crate::calib::board`]):
/// `e = project(R(r)·(X₀ + (w_x f_x + w_y f_y)·ẑ) + t) − q_obs`, pixels (OpenCV convention),
/// with `X₀` the flat board point (world frame, board plane z = const), `(f_x, f_y)` its warp
/// factors ([`crate::calib::board::warp_factors`]) and ẑ the world z axis.
///
/// Parameter blocks, in order: the lens intrinsics ([`LensModel::param_specs`] order), the pose
/// `cam_from_world` `[r_x, r_y, r_z, t_x, t_y, t_z]` (as [`Reprojection`]), and the warp
/// `[w_x, w_y]` (object units). Jacobians analytic.
#[derive(Debug, Clone)]
pub struct WarpedBoardReprojection {
    lens: AnyLens,
    observed_px: [f64; 2],
    point: Vector3<f64>,
    factors: [f64; 2],
}

impl WarpedBoardReprojection {
    /// The residual of pixel `observed_px` of the flat board point `point` with warp factors
    /// `factors`; `lens` is the model template (its values are replaced by the intrinsics
    /// block).
    #[must_use]
    pub fn new(
        lens: AnyLens,
        observed_px: [f64; 2],
        point: Vector3<f64>,
        factors: [f64; 2],
    ) -> Self {
        Self {
            lens,
            observed_px,
            point,
            factors,
        }
    }
}

impl Residual for WarpedBoardReprojection {
    fn num_residuals(&self) -> usize {
        2
    }

    fn block_sizes(&self) -> Vec<usize> {
        vec![self.lens.param_specs().len(), 6, 2]
    }

    fn evaluate(
        &self,
        params: &[&[f64]],
        residuals: &mut [f64],
        jacobians: Option<&mut Jacobians<'_>>,
    ) -> bool {
        let mut lens = self.lens.clone();
        if params.len() != 3 || params[2].len() != 2 || lens.set_params(params[0]).is_err() {
            return false;
        }
        let pose = params[1];
        let w = params[2];
        let r = Vector3::new(pose[0], pose[1], pose[2]);
        let t = Vector3::new(pose[3], pose[4], pose[5]);
        let mut x = self.point;
        x.z += w[0] * self.factors[0] + w[1] * self.factors[1];
        let rot: Matrix3<f64> = rotation_from_angle_axis(&r);
        let p_cam = rot * x + t;
        let Some(jac) = jacobians else {
            return project_residual(&lens, &p_cam, self.observed_px, residuals);
        };
        let Some(dq_dp) =
            project_residual_intrinsics(&lens, &p_cam, self.observed_px, residuals, jac)
        else {
            return false;
        };
        chain_pose_point(jac, &dq_dp, &r, &rot, &x, false);
        if let Some(b) = jac.block_mut(2) {
            // ∂p_cam/∂w_k = R·ẑ·f_k.
            let dz = dq_dp * rot.column(2);
            for row in 0..2 {
                b[row * 2] = dz[row] * self.factors[0];
                b[row * 2 + 1] = dz[row] * self.factors[1];
            }
        }
        true
    }
}

/// `residuals = project(p_cam) − observed` (px); `false` when the point cannot be projected.
pub(crate) fn project_residual(
    lens: &AnyLens,
    p_cam: &Vector3<f64>,
    observed_px: [f64; 2],
    residuals: &mut [f64],
) -> bool {
    let Ok(q) = lens.project(p_cam) else {
        return false;
    };
    residuals[0] = q.x - observed_px[0];
    residuals[1] = q.y - observed_px[1];
    true
}

/// [`project_residual`] with the Jacobian: writes the intrinsics block (slot 0, the lens's
/// parameters) and returns d pixel / d p_cam for the caller's chain rule; `None` when the
/// point cannot be projected.
pub(crate) fn project_residual_intrinsics(
    lens: &AnyLens,
    p_cam: &Vector3<f64>,
    observed_px: [f64; 2],
    residuals: &mut [f64],
    jac: &mut Jacobians<'_>,
) -> Option<Matrix2x3<f64>> {
    let pj = lens.project_jacobians(p_cam).ok()?;
    residuals[0] = pj.q_px.x - observed_px[0];
    residuals[1] = pj.q_px.y - observed_px[1];
    let n = pj.dq_dparams.ncols();
    if let Some(b) = jac.block_mut(0) {
        for row in 0..2 {
            for c in 0..n {
                b[row * n + c] = pj.dq_dparams[(row, c)];
            }
        }
    }
    Some(pj.dq_dp)
}

/// Writes the pose block (slot 1) and, if `with_point`, the point block (slot 2) of a residual
/// whose derivative with respect to the camera-frame point is `de_dp`.
fn chain_pose_point(
    jac: &mut Jacobians<'_>,
    de_dp: &Matrix2x3<f64>,
    r: &Vector3<f64>,
    rot: &Matrix3<f64>,
    x: &Vector3<f64>,
    with_point: bool,
) {
    if let Some(b) = jac.block_mut(1) {
        let dr = rotation_from_angle_axis_jacobian(r);
        for (i, d) in dr.iter().enumerate() {
            // ∂(R X)/∂r_i, R flattened row-major.
            let v = Vector3::new(
                d[0] * x[0] + d[1] * x[1] + d[2] * x[2],
                d[3] * x[0] + d[4] * x[1] + d[5] * x[2],
                d[6] * x[0] + d[7] * x[1] + d[8] * x[2],
            );
            let dq = de_dp * v;
            b[i] = dq[0];
            b[6 + i] = dq[1];
        }
        for i in 0..3 {
            b[3 + i] = de_dp[(0, i)];
            b[9 + i] = de_dp[(1, i)];
        }
    }
    if with_point {
        if let Some(b) = jac.block_mut(2) {
            let d = de_dp * rot;
            for row in 0..2 {
                for c in 0..3 {
                    b[row * 3 + c] = d[(row, c)];
                }
            }
        }
    }
}

/// DBAT's residual of the photogrammetric ("backward") model: the *corrected* measured image
/// point minus the collinearity projection, in the image plane, expressed in pixels
/// (mm divided by the pixel pitch):
/// ```text
/// e_x = (x_c(q_obs) − c·X/Z) / pitch_x,   e_y = (y_c(q_obs) + c·Y/Z) / pitch_y
/// ```
/// with `x_c`, `y_c` the Brown–Fraser correction of [`BrownFraser`] (y up) and (X, Y, Z) the
/// point in the camera frame (x right, y down, z forward). This is what DBAT and PhotoModeler
/// minimise; it differs from the pixel-space residual of [`Reprojection`] by the local
/// Jacobian of the distortion, so σ0 and the solution differ slightly (within σ).
///
/// Blocks as [`Reprojection`]: the 10 Brown–Fraser parameters `[c, xp, yp, K1, K2, K3, P1, P2,
/// B1, B2]`, the pose `[r, t]`, and the point unless it is fixed.
#[derive(Debug, Clone)]
pub struct CorrectedReprojection {
    pitch_x_mm: f64,
    pitch_y_mm: f64,
    observed_px: [f64; 2],
    fixed_point: Option<Vector3<f64>>,
}

impl CorrectedReprojection {
    /// The residual of pixel `observed_px` (OpenCV convention) for a lens with the pixel pitch
    /// of `lens`, and an optional fixed object point.
    #[must_use]
    pub fn new(
        lens: &BrownFraser,
        observed_px: [f64; 2],
        fixed_point: Option<Vector3<f64>>,
    ) -> Self {
        Self {
            pitch_x_mm: lens.pixel_pitch_x_mm,
            pitch_y_mm: lens.pixel_pitch_y_mm,
            observed_px,
            fixed_point,
        }
    }
}

impl Residual for CorrectedReprojection {
    fn num_residuals(&self) -> usize {
        2
    }

    fn block_sizes(&self) -> Vec<usize> {
        if self.fixed_point.is_some() {
            vec![10, 6]
        } else {
            vec![10, 6, 3]
        }
    }

    fn evaluate(
        &self,
        params: &[&[f64]],
        residuals: &mut [f64],
        jacobians: Option<&mut Jacobians<'_>>,
    ) -> bool {
        let th = params[0];
        if th.len() != 10 {
            return false;
        }
        let (c, xp, yp, k1, k2, k3, p1, p2, b1, b2) = (
            th[0], th[1], th[2], th[3], th[4], th[5], th[6], th[7], th[8], th[9],
        );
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
        let rot = rotation_from_angle_axis(&r);
        let pc = rot * x + t;
        if pc.z.is_nan() || c.is_nan() || pc.z <= 0.0 || c <= 0.0 {
            return false;
        }
        let xb = self.observed_px[0] * self.pitch_x_mm - xp;
        let yb = yp - self.observed_px[1] * self.pitch_y_mm;
        let ax = (1.0 + b1) * xb + b2 * yb;
        let ay = yb;
        let r2 = ax * ax + ay * ay;
        let rad = k1 * r2 + k2 * r2 * r2 + k3 * r2 * r2 * r2;
        let xc = ax * (1.0 + rad) + p1 * (r2 + 2.0 * ax * ax) + 2.0 * p2 * ax * ay;
        let yc = ay * (1.0 + rad) + 2.0 * p1 * ax * ay + p2 * (r2 + 2.0 * ay * ay);
        let (sx, sy) = (1.0 / self.pitch_x_mm, 1.0 / self.pitch_y_mm);
        let (xz, yz) = (pc.x / pc.z, pc.y / pc.z);
        residuals[0] = (xc - c * xz) * sx;
        residuals[1] = (yc + c * yz) * sy;
        let Some(jac) = jacobians else {
            return true;
        };
        // ∂(x_c, y_c)/∂(a_x, a_y).
        let rp = k1 + 2.0 * k2 * r2 + 3.0 * k3 * r2 * r2;
        let dxa = 1.0 + rad + 2.0 * rp * ax * ax + 6.0 * p1 * ax + 2.0 * p2 * ay;
        let dxb = 2.0 * rp * ax * ay + 2.0 * p1 * ay + 2.0 * p2 * ax;
        let dya = 2.0 * rp * ax * ay + 2.0 * p1 * ay + 2.0 * p2 * ax;
        let dyb = 1.0 + rad + 2.0 * rp * ay * ay + 2.0 * p1 * ax + 6.0 * p2 * ay;
        // ∂(a_x, a_y)/∂(xp, yp, B1, B2).
        let da = [[-(1.0 + b1), b2, xb, yb], [0.0, 1.0, 0.0, 0.0]];
        let (r4, r6) = (r2 * r2, r2 * r2 * r2);
        if let Some(b) = jac.block_mut(0) {
            let mut gx = [0.0; 10];
            let mut gy = [0.0; 10];
            gx[0] = -xz;
            gy[0] = yz;
            for (k, slot) in [1usize, 2, 8, 9].iter().enumerate() {
                gx[*slot] = dxa * da[0][k] + dxb * da[1][k];
                gy[*slot] = dya * da[0][k] + dyb * da[1][k];
            }
            gx[3] = ax * r2;
            gx[4] = ax * r4;
            gx[5] = ax * r6;
            gy[3] = ay * r2;
            gy[4] = ay * r4;
            gy[5] = ay * r6;
            gx[6] = r2 + 2.0 * ax * ax;
            gx[7] = 2.0 * ax * ay;
            gy[6] = 2.0 * ax * ay;
            gy[7] = r2 + 2.0 * ay * ay;
            for k in 0..10 {
                b[k] = gx[k] * sx;
                b[10 + k] = gy[k] * sy;
            }
        }
        let iz = 1.0 / pc.z;
        let de_dp = Matrix2x3::new(
            -c * iz * sx,
            0.0,
            c * xz * iz * sx,
            0.0,
            c * iz * sy,
            -c * yz * iz * sy,
        );
        chain_pose_point(jac, &de_dp, &r, &rot, &x, self.fixed_point.is_none());
        true
    }
}
