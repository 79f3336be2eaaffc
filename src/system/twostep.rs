//! Method 1: the two-step boresight calibration (see the [module documentation](super)).

use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};
use serde::Serialize;

use super::{PointRole, SurveyedPoint, SystemCamera, SystemError, SystemImage, SystemOptions};
use crate::calib::result::{CalibrationMethod, SystemCalibration};
use crate::calib::{
    calibrate, resect, CalibrationInput, CalibrationOptions, CalibrationOutput, ImageObservations,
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
    /// The effective number of independent images of the POS part of the σ,
    /// `(Σw)² / Σᵢⱼ wᵢ wⱼ ρᵢⱼ` (a diagnostic: the σ do not divide the spread by it).
    pub effective_images: f64,
    /// The part of the σ of the means due to step 1 (the resected poses, with their full
    /// covariance), Θx, Θy, Θz (rad), lever x, y, z (m).
    pub sigma_resection: [f64; 6],
    /// The part of the σ of the means due to the POS errors (time-correlated by
    /// `exp(−|Δt|/τ)`), same order and units.
    pub sigma_pos: [f64; 6],
    /// Images left out of step 1 because their space resection from the control with the
    /// initial lens failed or was far worse than the others' (name, reason).
    pub excluded_images: Vec<(String, String)>,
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
/// The covariance of the means (in [`SystemCalibration::covariance`]) is propagated from the
/// two independent error sources of the per-image values `x_i = (Θ_i, a_i)`, with the robust
/// weights `w_i` held fixed: the step-1 bundle's full a-posteriori covariance of all poses
/// (`Σᵢⱼ wᵢwⱼ Hᵢ Cᵢⱼ Hⱼᵀ / (Σw)²`, `Hᵢ = ∂xᵢ/∂poseᵢ`; the poses are correlated through the
/// common intrinsics and object points, which a spread over the images cannot show), plus
/// the POS errors (`Σᵢⱼ wᵢwⱼ Kᵢ Cᵢⱼ Kⱼᵀ / (Σw)²`, `Kᵢ = ∂xᵢ/∂POSᵢ`, `Cᵢⱼ` the covariance of
/// the first-order Gauss–Markov chain that Method 2 weights the POS with: per component
/// `Var(δ_earlier)·exp(−|tᵢ − tⱼ|/τ)`, `Var(δ_k) = φ² Var(δ_{k−1}) + (1 − φ²) σ_k²`, which is
/// `σᵢσⱼρᵢⱼ` for a constant σ; `τ = options.pos_correlation_time_s`, 0: independent).
/// The spread over the images (the seed's figure) is reported separately in
/// [`TwoStepResult::spread`]; it is not used for the σ.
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
        // Each image must be resectable from the control alone with the initial lens: an
        // image whose closed-form resection does not project its control points (a nearly
        // planar control field seen by one image, a DLT that fails) or whose resection RMS
        // is far above the others' would stop the step-1 bundle at its start; it is left
        // out and listed.
        let control_points: Vec<ObjectPoint> = points
            .iter()
            .filter_map(|p| match p.role {
                PointRole::Control { .. } => Some(ObjectPoint {
                    label: p.label,
                    xyz: [p.position_map_m.x, p.position_map_m.y, p.position_map_m.z],
                    status: PointStatus::Fixed,
                }),
                PointRole::Check => None,
            })
            .collect();
        let resected: Vec<Result<f64, String>> = imgs
            .iter()
            .map(|i| {
                let obs: Vec<Observation> = i
                    .points
                    .iter()
                    .filter(|q| surveyed.contains(&q.label))
                    .map(|q| Observation {
                        label: q.label,
                        x_px: q.x_px,
                        y_px: q.y_px,
                        sigma_px: q.sigma_px,
                    })
                    .collect();
                resect(&cam.initial.lens, &control_points, &obs)
                    .map(|r| r.rms_reprojection_px)
                    .map_err(|e| e.to_string())
            })
            .collect();
        let mut rms_ok: Vec<f64> = resected.iter().filter_map(|r| r.clone().ok()).collect();
        rms_ok.sort_by(f64::total_cmp);
        let median_rms = rms_ok.get(rms_ok.len() / 2).copied().unwrap_or(0.0);
        let rms_limit = (20.0 * median_rms).max(1.0);
        let mut excluded = Vec::new();
        let imgs: Vec<&SystemImage> = imgs
            .into_iter()
            .zip(&resected)
            .filter_map(|(i, r)| match r {
                Ok(rms) if *rms <= rms_limit => Some(i),
                Ok(rms) => {
                    excluded.push((
                        i.name.clone(),
                        format!("resection RMS {rms:.3} px > {rms_limit:.3} px (20 × the median)"),
                    ));
                    None
                }
                Err(e) => {
                    excluded.push((i.name.clone(), format!("resection failed: {e}")));
                    None
                }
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
        // The variance of the weighted means (weights held fixed), from the two independent
        // error sources of the per-image values x_i = h(pose_i, POS_i):
        // (1) step 1: the full a-posteriori covariance of all resected poses (correlated
        //     between images through the common intrinsics and object points),
        //     Σ_ij w_i w_j H_i C_ij H_jᵀ / (Σw)², H_i = ∂x_i/∂(r_i, t_i);
        // (2) the POS: Σ_ij w_i w_j K_i S_i ρ_ij S_j K_jᵀ / (Σw)², K_i = ∂x_i/∂POS_i,
        //     S_i = diag(POS σ), ρ_ij = exp(−|Δt|/τ) (first-order Gauss–Markov; τ = 0:
        //     independent images).
        let tau = options.pos_correlation_time_s;
        let rho = |a: usize, b: usize| -> f64 {
            if a == b {
                1.0
            } else if tau > 0.0 {
                (-(imgs[a].pos.time_s - imgs[b].pos.time_s).abs() / tau).exp()
            } else {
                0.0
            }
        };
        let jac: Vec<(Matrix6<f64>, Matrix6<f64>)> = imgs
            .iter()
            .zip(&bundle.poses)
            .map(|(img, pose)| per_image_jacobians(frame, &cam.mount, img, pose))
            .collect();
        let c1 = &bundle.covariance;
        let block = |i: usize, j: usize| -> Matrix6<f64> {
            let mut m = Matrix6::zeros();
            let (Some(pi), Some(pj)) = (c1.poses.get(i), c1.poses.get(j)) else {
                return m;
            };
            for (a, ia) in pi.iter().enumerate() {
                for (b, jb) in pj.iter().enumerate() {
                    if let (Some(x), Some(y)) = (ia, jb) {
                        m[(a, b)] = c1.matrix.get(x * c1.size + y).copied().unwrap_or(0.0);
                    }
                }
            }
            m
        };
        // The POS error covariance of Method 2's weighting model (the Gauss–Markov chain
        // `δ_k = φ_k δ_{k−1} + sqrt(1 − φ_k²) σ_k n_k` over the exposures in time order, the
        // first of a chain with σ): Var(δ_k) = φ_k² Var(δ_{k−1}) + (1 − φ_k²) σ_k², and
        // Cov(δ_a, δ_b) = Var(δ_earlier) · exp(−|t_a − t_b|/τ). With a constant σ this is the
        // stationary `σ² ρ_ab`; when σ changes along the trajectory (heading σ after turns),
        // the error keeps the variance of earlier epochs as the chain says.
        let sd6 = |i: usize| -> [f64; 6] {
            let s = &imgs[i].pos.sigma;
            [
                s.north_m,
                s.east_m,
                s.down_m,
                s.roll_rad,
                s.pitch_rad,
                s.heading_rad,
            ]
        };
        let mut order: Vec<usize> = (0..imgs.len()).collect();
        order.sort_by(|&a, &b| imgs[a].pos.time_s.total_cmp(&imgs[b].pos.time_s));
        let mut var = vec![[0.0f64; 6]; imgs.len()];
        let mut prev: Option<usize> = None;
        for &i in &order {
            let s = sd6(i);
            let phi = match prev {
                Some(p) if tau > 0.0 => (-(imgs[i].pos.time_s - imgs[p].pos.time_s) / tau).exp(),
                _ => 0.0,
            };
            let phi = if phi > 1e-12 { phi } else { 0.0 };
            for c in 0..6 {
                var[i][c] = match prev {
                    Some(p) if phi > 0.0 => phi * phi * var[p][c] + (1.0 - phi * phi) * s[c] * s[c],
                    _ => s[c] * s[c],
                };
            }
            prev = Some(i);
        }
        let mut resection = Matrix6::zeros();
        let mut pos_part = Matrix6::zeros();
        let mut rho_sum = 0.0;
        for a in 0..imgs.len() {
            let ha = jac[a].0 * w[a];
            let ka = jac[a].1 * w[a];
            for b in 0..imgs.len() {
                let hb = jac[b].0 * w[b];
                resection += ha * block(a, b) * hb.transpose();
                let r = rho(a, b);
                rho_sum += w[a] * w[b] * r;
                if r > 0.0 {
                    let earlier = if imgs[a].pos.time_s <= imgs[b].pos.time_s {
                        a
                    } else {
                        b
                    };
                    let c_ab = Matrix6::from_diagonal(&Vector6::from_iterator(
                        var[earlier].iter().map(|v| v * r),
                    ));
                    let kb = jac[b].1 * w[b];
                    pos_part += ka * c_ab * kb.transpose();
                }
            }
        }
        let s2 = (sw * sw).max(1e-300);
        let resection_cov = resection / s2;
        let pos_cov = pos_part / s2;
        let cov = 0.5 * ((resection_cov + pos_cov) + (resection_cov + pos_cov).transpose());
        // Effective number of independent images of the POS part (a diagnostic).
        let effective = (sw * sw / rho_sum.max(1e-300)).min(n);
        let mut sc = SystemCalibration::new(
            bundle.camera.clone(),
            cam.mount,
            th,
            mean_a,
            CalibrationMethod::TwoStep,
        );
        sc.camera_id = Some(cam.id.clone());
        sc.covariance = Some(cov);
        out.push(TwoStepResult {
            calibration: sc,
            images: per,
            spread,
            effective_images: effective,
            sigma_resection: std::array::from_fn(|i| resection_cov[(i, i)].max(0.0).sqrt()),
            sigma_pos: std::array::from_fn(|i| pos_cov[(i, i)].max(0.0).sqrt()),
            excluded_images: excluded,
            bundle,
        });
    }
    Ok(out)
}

/// The Jacobians of one image's `(Θx, Θy, Θz, a_x, a_y, a_z)` with respect to its step-1 pose
/// `(r, t)` (angle-axis of `cam_from_world`, rad, and its translation, m) and to its POS
/// `(north, east, down (m, NED at the vehicle), roll, pitch, heading (rad))`: central
/// differences (step 1e-6 rad / 1e-4 m) except the POS position columns (analytic,
/// `−map_from_bodyᵀ · enu_from_ned_at`).
fn per_image_jacobians(
    frame: &LocalTangentFrame,
    mount: &Matrix3<f64>,
    img: &SystemImage,
    pose: &crate::calib::ImagePose,
) -> (Matrix6<f64>, Matrix6<f64>) {
    let p = &img.pos;
    let p_imu = frame.enu_from_geodetic(&p.geodetic);
    let value = |pose6: &[f64; 6], att: &[f64; 3]| -> Vector6<f64> {
        let r = rotation_from_angle_axis(&Vector3::new(pose6[0], pose6[1], pose6[2]));
        let t = Vector3::new(pose6[3], pose6[4], pose6[5]);
        let map_from_cam = r.transpose();
        let centre = -(r.transpose() * t);
        let mfb = frame.map_from_body(&p.geodetic, att[0], att[1], att[2]);
        let th = boresight_angles_from_rcb(&(mfb.transpose() * map_from_cam * mount.transpose()));
        let a = mfb.transpose() * (centre - p_imu);
        Vector6::new(
            th.theta_x_rad,
            th.theta_y_rad,
            th.theta_z_rad,
            a.x,
            a.y,
            a.z,
        )
    };
    let pose6 = [
        pose.rvec_rad[0],
        pose.rvec_rad[1],
        pose.rvec_rad[2],
        pose.t[0],
        pose.t[1],
        pose.t[2],
    ];
    let att = [p.roll_rad, p.pitch_rad, p.heading_rad];
    let mut h = Matrix6::zeros();
    for k in 0..6 {
        let step = if k < 3 { 1e-6 } else { 1e-4 };
        let (mut a, mut b) = (pose6, pose6);
        a[k] += step;
        b[k] -= step;
        h.set_column(k, &((value(&a, &att) - value(&b, &att)) / (2.0 * step)));
    }
    let mut kmat = Matrix6::zeros();
    let mfb = frame.map_from_body(&p.geodetic, att[0], att[1], att[2]);
    let da_dp = -(mfb.transpose() * frame.enu_from_ned_at(&p.geodetic));
    kmat.fixed_view_mut::<3, 3>(3, 0).copy_from(&da_dp);
    for k in 0..3 {
        let (mut a, mut b) = (att, att);
        a[k] += 1e-6;
        b[k] -= 1e-6;
        kmat.set_column(3 + k, &((value(&pose6, &a) - value(&pose6, &b)) / 2e-6));
    }
    (h, kmat)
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
