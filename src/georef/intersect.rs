//! Multi-ray intersection: a point from its images in ≥ 2 oriented cameras.
//!
//! 1. Each pixel (OpenCV convention, centre of the top-left pixel = (0, 0)) is unprojected
//!    through its lens to the normalised ray (x, y, 1) in the camera frame (x right, y down,
//!    z forward), normalised and turned into the map frame: `d = map_from_cam · ray`.
//! 2. Linear start: the point closest to all rays in the least-squares sense ("midpoint"),
//!    `Σ (I − d dᵀ) X = Σ (I − d dᵀ) c`.
//! 3. Gauss–Newton on the reprojection errors `e = q_obs − project(cam_from_world · X + t)`,
//!    each weighted by `1/σ_px²`, with the lens's analytic Jacobian; step halving if the cost
//!    rises.
//!
//! The covariance of the point from the pixel noise is `N⁻¹`, `N = Σ Aᵀ A / σ²`
//! (`A = ∂q/∂X`), with the σ_px taken as known (not scaled by the a-posteriori σ0, which is
//! reported separately). The pose part, when the poses carry a covariance, is propagated by
//! the implicit-function theorem, `dX = Gᵢ dposeᵢ`, `Gᵢ = N⁻¹ Aᵢᵀ (∂eᵢ/∂poseᵢ) / σᵢ²`, with the
//! poses of different rays taken as independent ([`intersect`]). POS errors are in fact
//! correlated in time; [`intersect_correlated`] takes each ray's POS error model
//! ([`RayPos`]: exposure time, `∂pose/∂POS`, POS σ) and propagates first-order Gauss–Markov
//! errors, `Cov(δᵢ, δⱼ) = Sᵢ ρᵢⱼ Sⱼ`, `ρᵢⱼ = exp(−|tᵢ − tⱼ|/τ)`:
//! `Σ_pose = Σᵢⱼ Gᵢ Jᵢ Sᵢ ρᵢⱼ Sⱼ Jⱼᵀ Gⱼᵀ` (the same POS error seen by several rays does not
//! average out).
//!
//! The calibration part (boresight angles and lever arm, [`RayCalibration`]) is common to all
//! rays of one camera, hence fully correlated between them: `dX = Σ_g (Σ_{i∈g} Gᵢ Jᵢ) dψ_g`
//! with `Gᵢ` as above, `Jᵢ = ∂poseᵢ/∂ψ` and `ψ_g` the calibration parameters of camera `g`.
//!
//! When the calibration was estimated from the same POS errors that the rays carry (a
//! calibration checked on its own images), `ψ̂_g` and the POS errors `δᵢ` are correlated;
//! [`RayPos::calibration_cross_covariance`] gives `Cov(ψ̂_g − ψ_g, δᵢ)` and the cross terms
//! `Σᵢ Gᵢ Jᵢ Cov(δᵢ, ψ̂_g) B_gᵀ + transpose` (`B_g = Σ_{i∈g} Gᵢ Jᵢ^ψ`) are added to the pose
//! part.

use super::pose::CameraPose;
use super::GeorefError;
use crate::camera::{AnyLens, LensModel};
use crate::geom::skew;
use nalgebra::{Matrix3, Matrix3x6, Point2, Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// One ray: a pixel measured in an oriented camera.
#[derive(Debug, Clone, Copy)]
pub struct Ray<'a> {
    /// The camera's lens (OpenCV pixel convention).
    pub lens: &'a AnyLens,
    /// The camera's pose in the map frame (its covariance, if any, is propagated).
    pub pose: &'a CameraPose,
    /// The measured pixel, OpenCV convention.
    pub pixel_px: Point2<f64>,
    /// Its σ, pixels, the same in x and y.
    pub sigma_px: f64,
    /// The calibration uncertainty to propagate, if any.
    pub calibration: Option<RayCalibration<'a>>,
}

/// The link of a ray's pose to uncertain calibration parameters ψ (boresight angles and
/// lever arm of its camera), shared by all rays of the same `group`.
#[derive(Debug, Clone, Copy)]
pub struct RayCalibration<'a> {
    /// Which calibration (camera) the ray's pose depends on; rays with the same group share
    /// the parameters (their errors are fully correlated).
    pub group: usize,
    /// `∂(δc, δθ)/∂ψ` (6×6) of this ray's pose
    /// ([`camera_pose_calibration_jacobian`](super::camera_pose_calibration_jacobian)).
    pub pose_from_params: nalgebra::Matrix6<f64>,
    /// The covariance of ψ (the same for every ray of the group), units rad², rad·m, m².
    pub covariance: &'a nalgebra::Matrix6<f64>,
}

/// The POS error model of one ray's pose, for [`intersect_correlated`].
#[derive(Debug, Clone)]
pub struct RayPos {
    /// Exposure time, s (any continuous time base common to the rays).
    pub time_s: f64,
    /// `∂(δc, δθ)/∂POS` of the ray's pose (6×6,
    /// [`camera_pose_jacobian`](super::camera_pose_jacobian)); POS order north, east, down
    /// (m, NED at the vehicle), roll, pitch, heading (rad).
    pub pose_from_pos: nalgebra::Matrix6<f64>,
    /// σ of the POS error, same order and units.
    pub sigma: nalgebra::Vector6<f64>,
    /// `Cov(ψ̂_g − ψ_g, δ)` (ψ rows in [`RayCalibration`] order, POS columns as above) for
    /// each calibration group `g` estimated from this POS error; empty: independent.
    pub calibration_cross_covariance: Vec<(usize, nalgebra::Matrix6<f64>)>,
}

/// Options of [`intersect`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct IntersectOptions {
    /// The largest angle between any two rays must reach this (rad), else
    /// [`GeorefError::NearParallel`]. Default 0.5° (a 1:115 base-to-distance ratio).
    pub min_intersection_angle_rad: f64,
    /// Gauss–Newton iterations at most. Default 50.
    pub max_iterations: usize,
    /// Add the pose covariance of the rays (when they have one) to the point covariance.
    /// Default true.
    pub include_pose_covariance: bool,
    /// Add the calibration covariance of the rays (when they have one). Default true.
    pub include_calibration_covariance: bool,
}

impl Default for IntersectOptions {
    fn default() -> Self {
        Self {
            min_intersection_angle_rad: 0.5f64.to_radians(),
            max_iterations: 50,
            include_pose_covariance: true,
            include_calibration_covariance: true,
        }
    }
}

/// A triangulated point and its diagnostics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Intersection {
    /// The point in the map frame, m.
    pub point_map_m: Vector3<f64>,
    /// Its covariance (m²): `covariance_pixel_m2` plus `covariance_pose_m2` and
    /// `covariance_calibration_m2` when present.
    pub covariance_m2: Matrix3<f64>,
    /// The part due to the pixel σ, m².
    pub covariance_pixel_m2: Matrix3<f64>,
    /// The part due to the pose covariance of the rays, m² (`None` when no ray had one or
    /// the option is off); with [`intersect_correlated`] it includes the time correlation of
    /// the POS errors and their cross-covariance with the calibration.
    pub covariance_pose_m2: Option<Matrix3<f64>>,
    /// The part due to the calibration covariance (boresight, lever arm), m² (`None` when no
    /// ray had one or the option is off).
    pub covariance_calibration_m2: Option<Matrix3<f64>>,
    /// Reprojection residuals `observed − projected`, px, one per ray in input order.
    pub residuals_px: Vec<Vector2<f64>>,
    /// `sqrt(Σ|e|² / n_rays)`, px.
    pub rms_reprojection_px: f64,
    /// A-posteriori σ0 = `sqrt(Σ (|e|/σ)² / (2 n − 3))` (dimensionless); `None` for 2 n = 3.
    pub sigma0: Option<f64>,
    /// The largest angle between two rays, rad.
    pub max_intersection_angle_rad: f64,
    /// Gauss–Newton iterations used.
    pub iterations: usize,
}

/// Intersects ≥ 2 rays (see the module documentation for the method).
///
/// # Errors
/// - [`GeorefError::TooFewRays`] for fewer than 2 rays;
/// - [`GeorefError::BadRay`] for a non-finite pixel or a σ that is not finite and positive;
/// - [`GeorefError::Unproject`] when a lens cannot unproject a pixel;
/// - [`GeorefError::NearParallel`] when no two rays make at least
///   [`IntersectOptions::min_intersection_angle_rad`], or the normal matrix is singular;
/// - [`GeorefError::BehindCamera`] when the start or the solution is behind a camera;
/// - [`GeorefError::Project`] when a lens cannot project during the iteration;
/// - [`GeorefError::NotConverged`] when the last step is still large.
pub fn intersect(rays: &[Ray<'_>], opts: &IntersectOptions) -> Result<Intersection, GeorefError> {
    intersect_correlated(rays, &[], 0.0, opts)
}

/// [`intersect`] with time-correlated POS errors (see the module documentation): `pos[i]`,
/// when given, replaces ray `i`'s pose covariance by its POS error model; POS errors of
/// different rays are correlated by `exp(−|tᵢ − tⱼ|/τ)` with `τ = correlation_time_s`
/// (0: independent; rays of the same exposure time share one error). `pos` may be shorter
/// than `rays` (missing entries: no model). The cross-covariance with the calibration is
/// added when both the calibration covariance and
/// [`RayPos::calibration_cross_covariance`] are present.
///
/// # Errors
/// As [`intersect`].
pub fn intersect_correlated(
    rays: &[Ray<'_>],
    pos: &[Option<RayPos>],
    correlation_time_s: f64,
    opts: &IntersectOptions,
) -> Result<Intersection, GeorefError> {
    if rays.len() < 2 {
        return Err(GeorefError::TooFewRays { n_rays: rays.len() });
    }
    // Directions in the map frame.
    let mut dirs = Vec::with_capacity(rays.len());
    for (i, r) in rays.iter().enumerate() {
        if !(r.pixel_px.x.is_finite() && r.pixel_px.y.is_finite()) {
            return Err(GeorefError::BadRay {
                ray: i,
                field: "pixel_px",
                value: if r.pixel_px.x.is_finite() {
                    r.pixel_px.y
                } else {
                    r.pixel_px.x
                },
            });
        }
        if !(r.sigma_px.is_finite() && r.sigma_px > 0.0) {
            return Err(GeorefError::BadRay {
                ray: i,
                field: "sigma_px",
                value: r.sigma_px,
            });
        }
        let n = r
            .lens
            .unproject(&r.pixel_px)
            .map_err(|source| GeorefError::Unproject { ray: i, source })?;
        let d_cam = Vector3::new(n.x, n.y, 1.0).normalize();
        dirs.push(r.pose.map_from_cam() * d_cam);
    }
    let mut max_angle: f64 = 0.0;
    for i in 0..dirs.len() {
        for j in (i + 1)..dirs.len() {
            let a = dirs[i].cross(&dirs[j]).norm().atan2(dirs[i].dot(&dirs[j]));
            max_angle = max_angle.max(a);
        }
    }
    if max_angle < opts.min_intersection_angle_rad {
        return Err(GeorefError::NearParallel {
            max_angle_deg: max_angle.to_degrees(),
            min_angle_deg: opts.min_intersection_angle_rad.to_degrees(),
        });
    }
    // Work relative to the mean centre for rounding.
    let origin = rays
        .iter()
        .map(|r| r.pose.centre_map_m)
        .sum::<Vector3<f64>>()
        / rays.len() as f64;
    let mut a = Matrix3::zeros();
    let mut b = Vector3::zeros();
    for (r, d) in rays.iter().zip(&dirs) {
        let p = Matrix3::identity() - d * d.transpose();
        a += p;
        b += p * (r.pose.centre_map_m - origin);
    }
    let x0 = a.try_inverse().ok_or(GeorefError::NearParallel {
        max_angle_deg: max_angle.to_degrees(),
        min_angle_deg: opts.min_intersection_angle_rad.to_degrees(),
    })? * b;
    let mut x = x0 + origin;
    check_in_front(rays, &x)?;

    let eval = |x: &Vector3<f64>| -> Result<(f64, Matrix3<f64>, Vector3<f64>), GeorefError> {
        let mut cost = 0.0;
        let mut n = Matrix3::zeros();
        let mut g = Vector3::zeros();
        for (i, r) in rays.iter().enumerate() {
            let p = r.pose.point_in_cam(x);
            let pj = r
                .lens
                .project_jacobians(&p)
                .map_err(|source| GeorefError::Project { ray: i, source })?;
            let e = r.pixel_px - pj.q_px;
            let w = 1.0 / (r.sigma_px * r.sigma_px);
            let aj = pj.dq_dp * r.pose.cam_from_world;
            cost += w * e.norm_squared();
            n += w * aj.transpose() * aj;
            g += w * aj.transpose() * e;
        }
        Ok((cost, n, g))
    };

    let (mut cost, mut n, mut g) = eval(&x)?;
    let mut iterations = 0;
    let mut last_step = f64::INFINITY;
    while iterations < opts.max_iterations {
        iterations += 1;
        let step = n.try_inverse().ok_or(GeorefError::NearParallel {
            max_angle_deg: max_angle.to_degrees(),
            min_angle_deg: opts.min_intersection_angle_rad.to_degrees(),
        })? * g;
        let mut scale = 1.0;
        let mut accepted = false;
        for _ in 0..20 {
            let x_new = x + scale * step;
            if let Ok(v) = eval(&x_new) {
                if v.0 <= cost || (v.0 - cost).abs() <= 1e-15 * cost.max(1e-300) {
                    x = x_new;
                    (cost, n, g) = v;
                    accepted = true;
                    break;
                }
            }
            scale *= 0.5;
        }
        last_step = if accepted { scale * step.norm() } else { 0.0 };
        if last_step <= 1e-13 * (1.0 + (x - origin).norm()) {
            break;
        }
    }
    let tol = 1e-7 * (1.0 + (x - origin).norm());
    if last_step > tol {
        return Err(GeorefError::NotConverged {
            iterations,
            last_step_m: last_step,
        });
    }
    check_in_front(rays, &x)?;
    let n_inv = n.try_inverse().ok_or(GeorefError::NearParallel {
        max_angle_deg: max_angle.to_degrees(),
        min_angle_deg: opts.min_intersection_angle_rad.to_degrees(),
    })?;
    let cov_pix = 0.5 * (n_inv + n_inv.transpose());

    let mut residuals = Vec::with_capacity(rays.len());
    let mut cov_pose = Matrix3::zeros();
    let mut any_pose = false;
    // Per calibration group: Σ Gᵢ Jᵢ (3×6) and the covariance.
    let mut groups: Vec<(usize, Matrix3x6<f64>, &nalgebra::Matrix6<f64>)> = Vec::new();
    // Rays with a POS error model: (time, Gᵢ·Jᵢ (3×6, per unit POS error), σ, cross cov).
    let mut correlated: Vec<(f64, Matrix3x6<f64>, nalgebra::Vector6<f64>, &RayPos)> = Vec::new();
    for (i, r) in rays.iter().enumerate() {
        let p = r.pose.point_in_cam(&x);
        let pj = r
            .lens
            .project_jacobians(&p)
            .map_err(|source| GeorefError::Project { ray: i, source })?;
        residuals.push(r.pixel_px - pj.q_px);
        let ray_pos = pos.get(i).and_then(Option::as_ref);
        let want_pose =
            opts.include_pose_covariance && (ray_pos.is_some() || r.pose.covariance.is_some());
        let want_calib = opts.include_calibration_covariance && r.calibration.is_some();
        if want_pose || want_calib {
            let w = 1.0 / (r.sigma_px * r.sigma_px);
            let aj = pj.dq_dp * r.pose.cam_from_world;
            // dp/d(δc, δθ) = [−R, R·[X − c]×]; de = −(∂q/∂p)·dp.
            let mut dp = Matrix3x6::zeros();
            dp.fixed_view_mut::<3, 3>(0, 0)
                .copy_from(&(-r.pose.cam_from_world));
            dp.fixed_view_mut::<3, 3>(0, 3)
                .copy_from(&(r.pose.cam_from_world * skew(&(x - r.pose.centre_map_m))));
            let de = -(pj.dq_dp * dp);
            let gmat = n_inv * aj.transpose() * de * w;
            if want_pose {
                any_pose = true;
                match (ray_pos, &r.pose.covariance) {
                    (Some(rp), _) => {
                        correlated.push((rp.time_s, gmat * rp.pose_from_pos, rp.sigma, rp));
                    }
                    (None, Some(sigma_pose)) => cov_pose += gmat * sigma_pose * gmat.transpose(),
                    (None, None) => {}
                }
            }
            if let (true, Some(c)) = (want_calib, &r.calibration) {
                let gj = gmat * c.pose_from_params;
                match groups.iter_mut().find(|g| g.0 == c.group) {
                    Some(g) => g.1 += gj,
                    None => groups.push((c.group, gj, c.covariance)),
                }
            }
        }
    }
    // Time-correlated POS part: Σᵢⱼ Pᵢ Sᵢ ρᵢⱼ Sⱼ Pⱼᵀ.
    for (a, (ta, pa, sa, _)) in correlated.iter().enumerate() {
        let pa_s = pa * nalgebra::Matrix6::from_diagonal(sa);
        for (tb, pb, sb, _) in &correlated[a..] {
            let dt = (ta - tb).abs();
            let rho = if dt < 1e-9 {
                1.0
            } else if correlation_time_s > 0.0 {
                (-dt / correlation_time_s).exp()
            } else {
                0.0
            };
            if rho == 0.0 {
                continue;
            }
            let term = pa_s * rho * (pb * nalgebra::Matrix6::from_diagonal(sb)).transpose();
            cov_pose += term;
            if !std::ptr::eq(pa, pb) {
                cov_pose += term.transpose();
            }
        }
    }
    // Cross-covariance of the calibration with the POS errors it was estimated from:
    // Σᵢ Pᵢ Cov(δᵢ, ψ̂_g) B_gᵀ + transpose.
    let mut cov_cross = Matrix3::zeros();
    if opts.include_calibration_covariance {
        for (_, pa, _, rp) in &correlated {
            for (g, xc) in &rp.calibration_cross_covariance {
                if let Some((_, b, _)) = groups.iter().find(|q| q.0 == *g) {
                    let t = pa * xc.transpose() * b.transpose();
                    cov_cross += t + t.transpose();
                }
            }
        }
    }
    let cov_pose = any_pose.then(|| {
        let c = cov_pose + cov_cross;
        0.5 * (c + c.transpose())
    });
    let cov_calib = (!groups.is_empty()).then(|| {
        let c: Matrix3<f64> = groups.iter().map(|(_, g, s)| g * *s * g.transpose()).sum();
        0.5 * (c + c.transpose())
    });
    let ss: f64 = residuals.iter().map(Vector2::norm_squared).sum();
    let dof = 2 * rays.len() - 3;
    Ok(Intersection {
        point_map_m: x,
        covariance_m2: cov_pix
            + cov_pose.unwrap_or_else(Matrix3::zeros)
            + cov_calib.unwrap_or_else(Matrix3::zeros),
        covariance_pixel_m2: cov_pix,
        covariance_pose_m2: cov_pose,
        covariance_calibration_m2: cov_calib,
        rms_reprojection_px: (ss / rays.len() as f64).sqrt(),
        residuals_px: residuals,
        sigma0: (dof > 0).then(|| (cost / dof as f64).sqrt()),
        max_intersection_angle_rad: max_angle,
        iterations,
    })
}

fn check_in_front(rays: &[Ray<'_>], x: &Vector3<f64>) -> Result<(), GeorefError> {
    for (i, r) in rays.iter().enumerate() {
        let z = r.pose.point_in_cam(x).z;
        if z.is_nan() || z <= 0.0 {
            return Err(GeorefError::BehindCamera { ray: i, z_m: z });
        }
    }
    Ok(())
}
