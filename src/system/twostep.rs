//! Method 1: the two-step boresight calibration (see the [module documentation](super)).

use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};
use serde::Serialize;

use super::{PointRole, SurveyedPoint, SystemCamera, SystemError, SystemImage, SystemOptions};
use crate::calib::result::{CalibrationMethod, SystemCalibration};
use crate::calib::{
    calibrate, CalibrationInput, CalibrationOptions, CalibrationOutput, ImageObservations,
    ModelFamily, ObjectPoint, Observation, PointStatus,
};
use crate::camera::AnyLens;
use crate::geom::{
    angle_axis_from_rotation, boresight_angles_from_rcb, nearest_rotation,
    rotation_from_angle_axis, LocalTangentFrame,
};

/// One image's own boresight and lever arm (step 2 of Method 1).
#[derive(Debug, Clone, Serialize)]
pub struct TwoStepImage {
    /// Image name.
    pub name: String,
    /// Θx, Θy, Θz of this image alone, rad.
    pub theta_rad: [f64; 3],
    /// Lever arm of this image alone, body axes, m.
    pub lever_arm_m: [f64; 3],
    /// Robust weight in the average (1: full, < 1: down-weighted).
    pub weight: f64,
}

/// Result of [`two_step`] for one camera.
#[derive(Debug, Clone, Serialize)]
pub struct TwoStepResult {
    /// The calibration (method `two_step`): the step-1 camera, the averaged boresight and
    /// lever arm, and their covariance (σ of the means, time correlation of the POS
    /// included when its correlation time is given).
    pub calibration: SystemCalibration,
    /// Per-image values.
    pub images: Vec<TwoStepImage>,
    /// Robust standard deviation over the images of Θx, Θy, Θz (rad) and of the lever arm
    /// (m): the spread the seed reports.
    pub spread: [f64; 6],
    /// The effective number of independent images behind the σ of the means.
    pub effective_images: f64,
    /// Step 1: the self-calibrating bundle adjustment on the control.
    pub bundle: CalibrationOutput,
}

fn family_of(lens: &AnyLens) -> ModelFamily {
    match lens {
        AnyLens::Pinhole(_) => ModelFamily::Pinhole,
        AnyLens::OpenCv(m) => ModelFamily::OpenCv(m.dist.len()),
        AnyLens::KannalaBrandt(_) => ModelFamily::KannalaBrandt,
        AnyLens::BrownFraser(b) => ModelFamily::BrownFraser {
            pixel_pitch_x_mm: b.pixel_pitch_x_mm,
            pixel_pitch_y_mm: b.pixel_pitch_y_mm,
        },
    }
}

/// Fewest control points an image must see to take part in Method 1 (a DLT resection of a
/// non-planar point set needs 6).
const MIN_SURVEYED_PER_IMAGE: usize = 6;

/// Huber weights of residual norms with a robust scale (1.4826·MAD, floored).
fn huber_weights(norms: &[f64], floor: f64) -> Vec<f64> {
    let mut v = norms.to_vec();
    v.sort_by(f64::total_cmp);
    let med = v.get(v.len() / 2).copied().unwrap_or(0.0);
    let scale = (1.4826 * med).max(floor);
    let k = 2.0 * scale;
    norms
        .iter()
        .map(|&n| if n <= k { 1.0 } else { k / n })
        .collect()
}

/// Method 1 for each camera: a self-calibrating bundle adjustment on the control points of
/// the images of that camera (step 1, [`calibrate`], starting from the camera's initial
/// lens), then per image `body_from_cam_i = map_from_body_iᵀ · map_from_cam_i` and
/// `a_i = map_from_body_iᵀ · (C_i − P_imu,i)` (step 2), averaged robustly (Huber weights on
/// the rotation angle and the lever-arm residual; the rotation average is iterated on the
/// tangent space of SO(3) from the chordal mean). Θ are read from the average `R_c^b =
/// body_from_cam · Mᵀ`.
///
/// The σ of the means use the spread over the images and the number of independent images:
/// with `options.pos_correlation_time_s = τ > 0`, the variance of a mean of errors correlated
/// by `exp(−|Δt|/τ)` is `σ²·Σᵢⱼρᵢⱼ/n²` instead of `σ²/n`.
///
/// Only the camera's intrinsics, `fixed_params` and `mount` are used from each
/// [`SystemCamera`]; the initial boresight and lever arm play no role.
///
/// # Errors
/// [`SystemError::Input`] for bad input or a camera with fewer than 2 images;
/// [`SystemError::Calib`] when the step-1 bundle fails (too few control points in an image,
/// degenerate geometry).
pub fn two_step(
    frame: &LocalTangentFrame,
    cameras: &[SystemCamera],
    images: &[SystemImage],
    points: &[SurveyedPoint],
    options: &SystemOptions,
) -> Result<Vec<TwoStepResult>, SystemError> {
    super::integrated::check_inputs(cameras, images, points)?;
    let mut out = Vec::with_capacity(cameras.len());
    for (ci, cam) in cameras.iter().enumerate() {
        // Step 1 resects every image from the surveyed points: images that see fewer than
        // 6 control points (airborne images beyond the control field) cannot take part.
        let surveyed: std::collections::BTreeSet<u64> = points
            .iter()
            .filter(|p| matches!(p.role, PointRole::Control { .. }))
            .map(|p| p.label)
            .collect();
        let imgs: Vec<&SystemImage> = images
            .iter()
            .filter(|i| i.camera == ci)
            .filter(|i| {
                i.points
                    .iter()
                    .filter(|q| surveyed.contains(&q.label))
                    .count()
                    >= MIN_SURVEYED_PER_IMAGE
            })
            .collect();
        if imgs.len() < 2 {
            return Err(SystemError::Input {
                what: format!("camera {}", cam.id),
                reason: format!(
                    "{} image(s) seeing at least {MIN_SURVEYED_PER_IMAGE} control points: the two-step method needs at least 2",
                    imgs.len()
                ),
            });
        }
        // Checkpoints are unknowns of step 1: those seen in fewer than 2 of the images
        // cannot be intersected and are left out.
        let mut seen_in: std::collections::BTreeMap<u64, usize> = std::collections::BTreeMap::new();
        for i in &imgs {
            for q in &i.points {
                *seen_in.entry(q.label).or_default() += 1;
            }
        }
        let object_points: Vec<ObjectPoint> = points
            .iter()
            .filter(|p| {
                matches!(p.role, PointRole::Control { .. })
                    || seen_in.get(&p.label).copied().unwrap_or(0) >= 2
            })
            .map(|p| ObjectPoint {
                label: p.label,
                xyz: [p.position_map_m.x, p.position_map_m.y, p.position_map_m.z],
                status: match p.role {
                    PointRole::Control { sigma_m } if sigma_m.iter().all(|&s| s == 0.0) => {
                        PointStatus::Fixed
                    }
                    PointRole::Control { sigma_m } => PointStatus::Weighted {
                        sigma: sigma_m.map(|s| s.max(1e-6)),
                    },
                    PointRole::Check => PointStatus::Unknown,
                },
            })
            .collect();
        let known: std::collections::BTreeSet<u64> =
            object_points.iter().map(|p| p.label).collect();
        let input = CalibrationInput {
            model: family_of(&cam.initial.lens),
            width_px: cam.initial.width_px,
            height_px: cam.initial.height_px,
            images: imgs
                .iter()
                .map(|i| ImageObservations {
                    name: i.name.clone(),
                    observations: i
                        .points
                        .iter()
                        .filter(|q| known.contains(&q.label))
                        .map(|q| Observation {
                            label: q.label,
                            x_px: q.x_px,
                            y_px: q.y_px,
                            sigma_px: q.sigma_px,
                        })
                        .collect(),
                })
                .collect(),
            object_points,
            options: CalibrationOptions {
                fixed_params: cam.fixed_params.clone(),
                initial_lens: Some(cam.initial.lens.clone()),
                loss: options.loss,
                correlation_threshold: options.correlation_threshold,
                ..CalibrationOptions::default()
            },
        };
        let bundle = calibrate(&input)?;
        // Step 2.
        let mut rbc = Vec::with_capacity(imgs.len());
        let mut arm = Vec::with_capacity(imgs.len());
        for (img, pose) in imgs.iter().zip(&bundle.poses) {
            let r = rotation_from_angle_axis(&Vector3::from(pose.rvec_rad));
            let t = Vector3::from(pose.t);
            let map_from_cam = r.transpose();
            let centre = -(r.transpose() * t);
            let p = &img.pos;
            let mfb = frame.map_from_body(&p.geodetic, p.roll_rad, p.pitch_rad, p.heading_rad);
            let p_imu = frame.enu_from_geodetic(&p.geodetic);
            rbc.push(mfb.transpose() * map_from_cam);
            arm.push(mfb.transpose() * (centre - p_imu));
        }
        let (mean_r, w_r) = robust_rotation_mean(&rbc)?;
        let (mean_a, w_a) = robust_vector_mean(&arm);
        let theta_of = |r: &Matrix3<f64>| boresight_angles_from_rcb(&(r * cam.mount.transpose()));
        let th = theta_of(&mean_r);
        let th_v = Vector3::new(th.theta_x_rad, th.theta_y_rad, th.theta_z_rad);
        // Per-image 6-vectors relative to the means (angles via the tangent of the mean so
        // that wrapping cannot enter).
        let mut devs = Vec::with_capacity(imgs.len());
        let mut per = Vec::with_capacity(imgs.len());
        for (k, img) in imgs.iter().enumerate() {
            let ti = theta_of(&rbc[k]);
            let tv = Vector3::new(ti.theta_x_rad, ti.theta_y_rad, ti.theta_z_rad);
            let d_th = tv - th_v;
            let d_a = arm[k] - mean_a;
            devs.push(Vector6::new(d_th.x, d_th.y, d_th.z, d_a.x, d_a.y, d_a.z));
            per.push(TwoStepImage {
                name: img.name.clone(),
                theta_rad: [tv.x, tv.y, tv.z],
                lever_arm_m: [arm[k].x, arm[k].y, arm[k].z],
                weight: w_r[k].min(w_a[k]),
            });
        }
        let w: Vec<f64> = per.iter().map(|p| p.weight).collect();
        let sw: f64 = w.iter().sum();
        let mut sample = Matrix6::zeros();
        for (d, wk) in devs.iter().zip(&w) {
            sample += d * d.transpose() * *wk;
        }
        let n = imgs.len() as f64;
        // Unbiased weighted sample covariance (weights as frequencies).
        sample /= (sw - 1.0).max(1.0);
        let spread = std::array::from_fn(|i| sample[(i, i)].max(0.0).sqrt());
        // Effective number of independent images.
        let tau = options.pos_correlation_time_s;
        let mut rho_sum = 0.0;
        for (a, ia) in imgs.iter().enumerate() {
            for (b, ib) in imgs.iter().enumerate() {
                let rho = if a == b {
                    1.0
                } else if tau > 0.0 {
                    (-(ia.pos.time_s - ib.pos.time_s).abs() / tau).exp()
                } else {
                    0.0
                };
                rho_sum += w[a] * w[b] * rho;
            }
        }
        let effective = (sw * sw / rho_sum.max(1e-300)).min(n);
        let mut sc = SystemCalibration::new(
            bundle.camera.clone(),
            cam.mount,
            th,
            mean_a,
            CalibrationMethod::TwoStep,
        );
        sc.camera_id = Some(cam.id.clone());
        sc.covariance = Some(sample / effective.max(1.0));
        out.push(TwoStepResult {
            calibration: sc,
            images: per,
            spread,
            effective_images: effective,
            bundle,
        });
    }
    Ok(out)
}

/// Robust mean of rotations: the chordal mean, then Huber-weighted steps on the tangent
/// space. Returns the mean and the weights.
fn robust_rotation_mean(rs: &[Matrix3<f64>]) -> Result<(Matrix3<f64>, Vec<f64>), SystemError> {
    let sum: Matrix3<f64> = rs.iter().sum();
    let mut mean = nearest_rotation(&sum).map_err(|e| SystemError::Degenerate {
        reason: format!("the per-image boresight rotations have no mean: {e}"),
    })?;
    let mut w = vec![1.0; rs.len()];
    for _ in 0..50 {
        let d: Vec<Vector3<f64>> = rs
            .iter()
            .map(|r| angle_axis_from_rotation(&(mean.transpose() * r)))
            .collect();
        let norms: Vec<f64> = d.iter().map(Vector3::norm).collect();
        w = huber_weights(&norms, 1e-9);
        let sw: f64 = w.iter().sum();
        let step: Vector3<f64> = d
            .iter()
            .zip(&w)
            .map(|(v, wk)| v * *wk)
            .sum::<Vector3<f64>>()
            / sw;
        mean *= rotation_from_angle_axis(&step);
        if step.norm() < 1e-14 {
            break;
        }
    }
    Ok((mean, w))
}

/// Huber-weighted mean of vectors (iterated from the plain mean).
fn robust_vector_mean(v: &[Vector3<f64>]) -> (Vector3<f64>, Vec<f64>) {
    let n = v.len().max(1) as f64;
    let mut mean: Vector3<f64> = v.iter().sum::<Vector3<f64>>() / n;
    let mut w = vec![1.0; v.len()];
    for _ in 0..50 {
        let norms: Vec<f64> = v.iter().map(|x| (x - mean).norm()).collect();
        w = huber_weights(&norms, 1e-9);
        let sw: f64 = w.iter().sum();
        let m: Vector3<f64> = v
            .iter()
            .zip(&w)
            .map(|(x, wk)| x * *wk)
            .sum::<Vector3<f64>>()
            / sw;
        let done = (m - mean).norm() < 1e-14;
        mean = m;
        if done {
            break;
        }
    }
    (mean, w)
}
