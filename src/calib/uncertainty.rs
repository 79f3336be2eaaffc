//! mrcal-style projection uncertainty: how well the calibration knows where a point of the
//! world lands on the imager.
//!
//! # The quantity
//! Take a pixel q₀ (OpenCV convention: centre of the top-left pixel at (0, 0)), unproject it
//! with the estimated lens to the ray v (camera frame x right, y down, z forward) and place a
//! point on it at `distance` (along the unit ray, object units) or at infinity. That point is
//! tied to the *world* through the calibration poses: in image i it is the world point
//! p_w,i = R_iᵀ(p − t_i) (pose `cam_from_world`, p_cam = R_i·p_w + t_i). A different solution
//! of the same calibration (other noise) has other intrinsics θ' and poses (R_i', t_i'); its
//! camera sees those world points at p' = mean_i (R_i'·p_w,i + t_i') and projects them to
//! q' = project(θ', p'). At infinity only directions matter: p' = mean_i R_i'·R_iᵀ·v.
//!
//! This is mrcal's definition (`mrcal.projection_uncertainty`, `doc/uncertainty.org`), with
//! the roles of camera and board swapped: mrcal calibrates a fixed camera with a moving board
//! and averages over the board poses; here a moving camera looks at a fixed cage, so the
//! average is over the camera poses. It matters because intrinsics and poses are correlated:
//! a shifted principal point is largely compensated by rotated poses, so σ from the
//! intrinsics alone would overstate the uncertainty of projecting world points.
//!
//! Linearised at the estimate, dq = J_θ·dθ + J_p·(1/N)·Σ_i (∂p_i/∂pose_i)·dpose_i, and the
//! 2 × 2 covariance of q is A·Σ·Aᵀ with Σ the a-posteriori covariance of the free
//! intrinsics and poses ([`IntrinsicsPoseCovariance`], σ0²-scaled, **including** the
//! intrinsics–pose and pose–pose cross-covariances). Simplifications, stated: object points
//! are the datum (fixed control; the covariance with adjusted object points is not
//! propagated), and the estimate stands in for the truth in the Jacobians.
//!
//! The reported scalar is mrcal's: the standard deviation in the worst direction,
//! √λ_max of the 2 × 2 covariance, in pixels.

use nalgebra::{Matrix2, Matrix3, Point2, Vector3};
use serde::Serialize;

use super::selfcal::{ImagePose, IntrinsicsPoseCovariance};
use crate::camera::{Camera, LensModel};
use crate::geom::{rotation_from_angle_axis, rotation_from_angle_axis_jacobian};

/// Why a projection uncertainty cannot be computed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum UncertaintyError {
    /// The covariance does not match the camera or the poses.
    #[error("covariance does not match the calibration: {what}")]
    Mismatch {
        /// What differs.
        what: String,
    },
    /// The pixel cannot be unprojected, or the point cannot be projected.
    #[error("pixel ({x_px}, {y_px}): {reason}")]
    Pixel {
        /// Pixel x.
        x_px: f64,
        /// Pixel y.
        y_px: f64,
        /// Why.
        reason: String,
    },
    /// The distance is not finite and positive.
    #[error("distance {distance} must be finite and > 0 (None for infinity)")]
    Distance {
        /// The value.
        distance: f64,
    },
}

/// The projection uncertainty at one pixel.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ProjectionUncertainty {
    /// The pixel, OpenCV convention.
    pub q_px: [f64; 2],
    /// Distance along the unit ray (object units), `None` at infinity.
    pub distance: Option<f64>,
    /// Covariance of the projected pixel, px², row-major 2 × 2.
    pub covariance_px2: [[f64; 2]; 2],
    /// Standard deviation in the worst direction, √λ_max, px (mrcal's scalar).
    pub sigma_px: f64,
}

/// The projection uncertainty over a grid of the imager.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct UncertaintyGrid {
    /// Distance along the unit ray (object units), `None` at infinity.
    pub distance: Option<f64>,
    /// Column centres, px.
    pub x_px: Vec<f64>,
    /// Row centres, px.
    pub y_px: Vec<f64>,
    /// `sigma_px[row][col]`: worst-direction σ, px; `None` where the pixel cannot be
    /// unprojected.
    pub sigma_px: Vec<Vec<Option<f64>>>,
}

impl UncertaintyGrid {
    /// Largest σ of the grid, px.
    #[must_use]
    pub fn max_sigma_px(&self) -> Option<f64> {
        self.values().reduce(f64::max)
    }

    /// Mean σ of the grid, px.
    #[must_use]
    pub fn mean_sigma_px(&self) -> Option<f64> {
        let (s, n) = self
            .values()
            .fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
        (n > 0).then(|| s / n as f64)
    }

    fn values(&self) -> impl Iterator<Item = f64> + '_ {
        self.sigma_px.iter().flatten().filter_map(|v| *v)
    }
}

/// The mrcal-style projection uncertainty of pixel `q_px` at `distance` (object units along
/// the unit ray; `None`: at infinity), from the calibrated `camera`, its `poses`
/// (`cam_from_world`, in the order of the covariance) and the covariance of the free
/// intrinsics and poses. See the [module docs](self) for the definition.
///
/// # Errors
/// [`UncertaintyError::Mismatch`] when the covariance does not fit the camera or the poses,
/// [`UncertaintyError::Pixel`] when the pixel cannot be unprojected or re-projected,
/// [`UncertaintyError::Distance`] for a distance ≤ 0.
pub fn projection_uncertainty(
    camera: &Camera,
    poses: &[ImagePose],
    cov: &IntrinsicsPoseCovariance,
    q_px: [f64; 2],
    distance: Option<f64>,
) -> Result<ProjectionUncertainty, UncertaintyError> {
    let a = projection_jacobian(camera, poses, cov, q_px, distance)?;
    let n = cov.size;
    // C = A Σ Aᵀ.
    let mut c = Matrix2::<f64>::zeros();
    for r in 0..2 {
        let mut sa = vec![0.0; n];
        for (i, s) in sa.iter_mut().enumerate() {
            *s = (0..n).map(|j| cov.matrix[i * n + j] * a[r][j]).sum();
        }
        for (r2, row2) in a.iter().enumerate() {
            c[(r2, r)] = row2.iter().zip(&sa).map(|(x, y)| x * y).sum();
        }
    }
    let c = 0.5 * (c + c.transpose());
    let tr = c[(0, 0)] + c[(1, 1)];
    let det = c[(0, 0)] * c[(1, 1)] - c[(0, 1)] * c[(1, 0)];
    let lmax = 0.5 * tr + (0.25 * tr * tr - det).max(0.0).sqrt();
    Ok(ProjectionUncertainty {
        q_px,
        distance,
        covariance_px2: [[c[(0, 0)], c[(0, 1)]], [c[(1, 0)], c[(1, 1)]]],
        sigma_px: lmax.max(0.0).sqrt(),
    })
}

/// The 2 × n Jacobian of the mrcal-style projected pixel with respect to the covariance's
/// parameters (see the [module docs](self)).
///
/// # Errors
/// As [`projection_uncertainty`].
pub fn projection_jacobian(
    camera: &Camera,
    poses: &[ImagePose],
    cov: &IntrinsicsPoseCovariance,
    q_px: [f64; 2],
    distance: Option<f64>,
) -> Result<[Vec<f64>; 2], UncertaintyError> {
    let lens = &camera.lens;
    let n = cov.size;
    if cov.intrinsics.len() != lens.param_specs().len() || cov.poses.len() != poses.len() {
        return Err(UncertaintyError::Mismatch {
            what: format!(
                "{} intrinsics and {} poses in the covariance, {} and {} in the calibration",
                cov.intrinsics.len(),
                cov.poses.len(),
                lens.param_specs().len(),
                poses.len()
            ),
        });
    }
    if cov.matrix.len() != n * n
        || cov
            .intrinsics
            .iter()
            .chain(cov.poses.iter().flatten())
            .flatten()
            .any(|&i| i >= n)
    {
        return Err(UncertaintyError::Mismatch {
            what: format!("matrix of {} values for size {n}", cov.matrix.len()),
        });
    }
    if poses.is_empty() {
        return Err(UncertaintyError::Mismatch {
            what: "no pose".into(),
        });
    }
    if let Some(d) = distance {
        if !(d.is_finite() && d > 0.0) {
            return Err(UncertaintyError::Distance { distance: d });
        }
    }
    let pixel_err = |reason: String| UncertaintyError::Pixel {
        x_px: q_px[0],
        y_px: q_px[1],
        reason,
    };
    let m = lens
        .unproject(&Point2::new(q_px[0], q_px[1]))
        .map_err(|e| pixel_err(format!("cannot unproject: {e}")))?;
    let v = Vector3::new(m.x, m.y, 1.0).normalize();
    let p = v * distance.unwrap_or(1.0);
    let pj = lens
        .project_jacobians(&p)
        .map_err(|e| pixel_err(format!("cannot project: {e}")))?;
    let mut a = [vec![0.0; n], vec![0.0; n]];
    for (k, idx) in cov.intrinsics.iter().enumerate() {
        if let Some(i) = *idx {
            a[0][i] = pj.dq_dparams[(0, k)];
            a[1][i] = pj.dq_dparams[(1, k)];
        }
    }
    let w = 1.0 / poses.len() as f64;
    for (pose, idx) in poses.iter().zip(&cov.poses) {
        let r = Vector3::from(pose.rvec_rad);
        let rot: Matrix3<f64> = rotation_from_angle_axis(&r);
        let t = Vector3::from(pose.t);
        // The world point (or direction) of this image.
        let pw = match distance {
            Some(_) => rot.transpose() * (p - t),
            None => rot.transpose() * p,
        };
        let dr = rotation_from_angle_axis_jacobian(&r);
        for (k, d) in dr.iter().enumerate() {
            let Some(i) = idx[k] else { continue };
            let dp = Vector3::new(
                d[0] * pw[0] + d[1] * pw[1] + d[2] * pw[2],
                d[3] * pw[0] + d[4] * pw[1] + d[5] * pw[2],
                d[6] * pw[0] + d[7] * pw[1] + d[8] * pw[2],
            );
            let dq = pj.dq_dp * dp * w;
            a[0][i] += dq[0];
            a[1][i] += dq[1];
        }
        if distance.is_some() {
            for k in 0..3 {
                let Some(i) = idx[3 + k] else { continue };
                a[0][i] += pj.dq_dp[(0, k)] * w;
                a[1][i] += pj.dq_dp[(1, k)] * w;
            }
        }
    }
    Ok(a)
}

/// [`projection_uncertainty`] over an `nx × ny` grid of cell centres covering the imager
/// (x from −0.5 to width − 0.5 px, OpenCV convention), at `distance` or infinity.
///
/// # Errors
/// [`UncertaintyError::Mismatch`] and [`UncertaintyError::Distance`] as
/// [`projection_uncertainty`]; pixels that cannot be unprojected are `None` in the grid.
pub fn projection_uncertainty_grid(
    camera: &Camera,
    poses: &[ImagePose],
    cov: &IntrinsicsPoseCovariance,
    nx: usize,
    ny: usize,
    distance: Option<f64>,
) -> Result<UncertaintyGrid, UncertaintyError> {
    let (w, h) = (f64::from(camera.width_px), f64::from(camera.height_px));
    let x_px: Vec<f64> = (0..nx)
        .map(|k| (k as f64 + 0.5) * w / nx as f64 - 0.5)
        .collect();
    let y_px: Vec<f64> = (0..ny)
        .map(|k| (k as f64 + 0.5) * h / ny as f64 - 0.5)
        .collect();
    let mut sigma_px = Vec::with_capacity(ny);
    for &y in &y_px {
        let mut row = Vec::with_capacity(nx);
        for &x in &x_px {
            match projection_uncertainty(camera, poses, cov, [x, y], distance) {
                Ok(u) => row.push(Some(u.sigma_px)),
                Err(UncertaintyError::Pixel { .. }) => row.push(None),
                Err(e) => return Err(e),
            }
        }
        sigma_px.push(row);
    }
    Ok(UncertaintyGrid {
        distance,
        x_px,
        y_px,
        sigma_px,
    })
}

/// The pixel that the mrcal-style construction gives for one solution: the ray of `q_px`
/// under `reference` (lens and poses, e.g. the truth) is tied to the world through the
/// reference poses, then seen through the `solution`'s poses (mean over images) and
/// projected with its lens. The empirical spread of this pixel over repeated calibrations is
/// what [`projection_uncertainty`] predicts.
///
/// # Errors
/// [`UncertaintyError::Mismatch`] for different image counts, [`UncertaintyError::Pixel`].
pub fn reprojected_through(
    reference: (&Camera, &[ImagePose]),
    solution: (&Camera, &[ImagePose]),
    q_px: [f64; 2],
    distance: Option<f64>,
) -> Result<[f64; 2], UncertaintyError> {
    let (cam0, poses0) = reference;
    let (cam1, poses1) = solution;
    if poses0.len() != poses1.len() || poses0.is_empty() {
        return Err(UncertaintyError::Mismatch {
            what: format!("{} and {} poses", poses0.len(), poses1.len()),
        });
    }
    let pixel_err = |reason: String| UncertaintyError::Pixel {
        x_px: q_px[0],
        y_px: q_px[1],
        reason,
    };
    let m = cam0
        .lens
        .unproject(&Point2::new(q_px[0], q_px[1]))
        .map_err(|e| pixel_err(e.to_string()))?;
    let v = Vector3::new(m.x, m.y, 1.0).normalize();
    let p = v * distance.unwrap_or(1.0);
    let mut mean = Vector3::zeros();
    for (a, b) in poses0.iter().zip(poses1) {
        let ra = rotation_from_angle_axis(&Vector3::from(a.rvec_rad));
        let rb = rotation_from_angle_axis(&Vector3::from(b.rvec_rad));
        mean += match distance {
            Some(_) => rb * (ra.transpose() * (p - Vector3::from(a.t))) + Vector3::from(b.t),
            None => rb * (ra.transpose() * p),
        };
    }
    mean /= poses0.len() as f64;
    let q = cam1
        .lens
        .project(&mean)
        .map_err(|e| pixel_err(e.to_string()))?;
    Ok([q.x, q.y])
}
