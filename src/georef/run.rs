//! Direct georeferencing of a campaign and the checkpoint residuals (the seed's Tables 2–6).
//!
//! Every image has an IMU pose and pixel measurements of labelled points. For each *model*
//! (a stereo pair of images, "model # 6-7" in the seed, or all images together) every label
//! seen by ≥ 2 of the model's images is intersected ([`intersect`]) with no ground control;
//! labels that are surveyed checkpoints give a residual row `estimated − surveyed` in the map
//! frame (ENU: dX = east, dY = north, dZ = up). The rows are a plain list; `report` turns them
//! into the statistics tables. Models are intersected in parallel (rayon); the output order is
//! deterministic (model order, then label order).

use super::intersect::{
    intersect_correlated, IntersectOptions, Intersection, Ray, RayCalibration, RayPos,
};
use super::pose::{
    camera_pose_calibration_jacobian, camera_pose_from_imu, camera_pose_jacobian, CameraPose,
    ImuPose,
};
use super::GeorefError;
use crate::calib::result::SystemCalibration;
use crate::geom::LocalTangentFrame;
use nalgebra::{Point2, Vector3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};

/// One pixel measurement of a labelled point (OpenCV pixel convention: the centre of the
/// top-left pixel is (0, 0)).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PointObs {
    /// The point's label (target id, mark name), matched across images and checkpoints.
    pub label: String,
    /// Column coordinate, px.
    pub x_px: f64,
    /// Row coordinate, px.
    pub y_px: f64,
    /// σ of each coordinate, px.
    pub sigma_px: f64,
}

/// One image of a campaign: its name, the camera that took it, the IMU pose at exposure and
/// its measurements.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ImageObs {
    /// Image name (used in model names, e.g. `"6-7"`).
    pub image: String,
    /// Index of the camera in the calibration list (0 for a single camera).
    #[serde(default)]
    pub camera: usize,
    /// The IMU pose at exposure (with its σ if the POS gives one).
    pub pose: ImuPose,
    /// The measurements; a label at most once per image.
    pub observations: Vec<PointObs>,
}

/// A surveyed checkpoint in the map frame (ENU at the project origin).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Checkpoint {
    /// Label, as in the image measurements.
    pub label: String,
    /// Surveyed position, map frame, m.
    pub position_map_m: Vector3<f64>,
    /// σ of the survey per axis (east, north, up), m.
    pub sigma_m: Vector3<f64>,
}

/// Which stereo pairs form models.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PairSelection {
    /// No pair models.
    None,
    /// Images `i` and `i + 1` in the campaign's order (the seed's "model # 6-7").
    Consecutive,
    /// Every pair `i < j` of images with at least one common label.
    AllOverlapping,
}

/// Options of [`direct_georeference`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GeorefOptions {
    /// Pair models. Default [`PairSelection::Consecutive`].
    pub pairs: PairSelection,
    /// Also one model of all images (each point from every image that sees it). Default true.
    pub all_images: bool,
    /// Propagate the POS σ of the images into the point covariance. Default true.
    pub use_pos_sigma: bool,
    /// Propagate the calibration covariance (boresight angles and lever arm, when the
    /// calibration has one) into the point covariance, correlated over all images of a
    /// camera. Default true.
    pub use_calibration_covariance: bool,
    /// Intersection options.
    pub intersect: IntersectOptions,
    /// Correlation time τ of the POS errors, s: with exposure times
    /// ([`direct_georeference_correlated`]) the POS errors of two images are correlated by
    /// `exp(−|Δt|/τ)` (first-order Gauss–Markov, as the POS weighting of
    /// [`crate::system::SystemOptions::pos_correlation_time_s`]). Default 0: independent.
    #[serde(default)]
    pub pos_correlation_time_s: f64,
}

impl Default for GeorefOptions {
    fn default() -> Self {
        Self {
            pairs: PairSelection::Consecutive,
            all_images: true,
            use_pos_sigma: true,
            use_calibration_covariance: true,
            intersect: IntersectOptions::default(),
            pos_correlation_time_s: 0.0,
        }
    }
}

/// What a model is made of.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ModelKind {
    /// A stereo pair of images.
    Pair,
    /// All images of the campaign.
    AllImages,
}

/// Name of the all-images model.
pub const ALL_IMAGES_MODEL: &str = "all";

/// One intersected point of one model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PointEstimate {
    /// The point's label.
    pub label: String,
    /// Model name: `"<image i>-<image j>"` for a pair, [`ALL_IMAGES_MODEL`] otherwise.
    pub model: String,
    /// Model kind.
    pub kind: ModelKind,
    /// The images whose rays were used.
    pub images: Vec<String>,
    /// The intersection (point, covariance, residuals, diagnostics).
    pub intersection: Intersection,
}

/// A checkpoint residual row: estimated minus surveyed, map frame (ENU) metres.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CheckpointResidual {
    /// Checkpoint label.
    pub label: String,
    /// Model name (see [`PointEstimate::model`]).
    pub model: String,
    /// Model kind.
    pub kind: ModelKind,
    /// Rays used.
    pub n_rays: usize,
    /// Surveyed easting, m.
    pub x_m: f64,
    /// Surveyed northing, m.
    pub y_m: f64,
    /// Surveyed height, m.
    pub z_m: f64,
    /// Easting residual, m.
    pub dx_m: f64,
    /// Northing residual, m.
    pub dy_m: f64,
    /// Height residual, m.
    pub dz_m: f64,
    /// Predicted σ of the estimate per axis from its covariance (pixel σ, plus POS σ and the
    /// calibration covariance when given and enabled), m.
    pub sigma_pred_x_m: f64,
    /// See `sigma_pred_x_m`.
    pub sigma_pred_y_m: f64,
    /// See `sigma_pred_x_m`.
    pub sigma_pred_z_m: f64,
    /// σ of the residual per axis, `sqrt(σ_pred² + σ_survey²)`, m.
    pub sigma_resid_x_m: f64,
    /// See `sigma_resid_x_m`.
    pub sigma_resid_y_m: f64,
    /// See `sigma_resid_x_m`.
    pub sigma_resid_z_m: f64,
    /// The largest intersection angle, degrees.
    pub max_intersection_angle_deg: f64,
}

impl CheckpointResidual {
    /// The row as `report` takes it (role checkpoint, the model name as its group), for
    /// [`crate::report::stats::checkpoint_tables`] (the seed's Tables 2–6).
    #[must_use]
    pub fn to_report(&self) -> crate::report::data::CheckpointResidual {
        crate::report::data::CheckpointResidual {
            label: self.label.clone(),
            role: crate::report::data::PointRole::Check,
            model: Some(self.model.clone()),
            x_m: self.x_m,
            y_m: self.y_m,
            z_m: self.z_m,
            dx_m: self.dx_m,
            dy_m: self.dy_m,
            dz_m: self.dz_m,
        }
    }
}

/// An intersection that failed in one model (the run goes on).
#[derive(Debug, Serialize)]
pub struct ModelFailure {
    /// Label.
    pub label: String,
    /// Model name.
    pub model: String,
    /// Why.
    #[serde(serialize_with = "serialize_display")]
    pub error: GeorefError,
}

fn serialize_display<S: serde::Serializer>(e: &GeorefError, s: S) -> Result<S::Ok, S::Error> {
    s.collect_str(e)
}

/// The result of [`direct_georeference`].
#[derive(Debug, Serialize)]
pub struct GeorefRun {
    /// The camera poses, one per image in input order.
    pub poses: Vec<CameraPose>,
    /// Every intersected point, per model.
    pub points: Vec<PointEstimate>,
    /// Checkpoint residual rows, per model, in model order then label order.
    pub residuals: Vec<CheckpointResidual>,
    /// Intersections that failed (near-parallel rays, point behind a camera, …).
    pub failures: Vec<ModelFailure>,
}

/// What [`direct_georeference_correlated`] knows about the POS error of one image besides
/// its σ.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ImageStochastics {
    /// Exposure time, s (continuous base, e.g. GPS seconds of week), for the time
    /// correlation of the POS errors.
    pub time_s: f64,
    /// `Cov(ψ̂_g − ψ_g, δ)` of calibration `g` (index into the calibration list; ψ = Θx, Θy,
    /// Θz (rad), lever x, y, z (m)) with this image's POS error δ (north, east, down (m),
    /// roll, pitch, heading (rad)): non-empty when that calibration was estimated from this
    /// very POS observation (a calibration checked on its own images; e.g.
    /// [`crate::system::EpochResult::mount_pos_cross_covariance`]). Empty: independent.
    pub calibration_cross_covariance: Vec<(usize, nalgebra::Matrix6<f64>)>,
}

/// Directly georeferences a campaign: camera poses from the IMU poses and the calibration,
/// intersection of every label per model (pairs and/or all images, [`GeorefOptions`]), and
/// the residuals at the checkpoints.
///
/// `calibs[image.camera]` is the calibration of an image's camera; `frame` is the mapping
/// frame of the checkpoints. Failed intersections are collected in
/// [`GeorefRun::failures`]; bad input stops the run.
///
/// # Errors
/// [`GeorefError::UnknownCamera`], [`GeorefError::DuplicateLabel`],
/// [`GeorefError::BadObservation`], [`GeorefError::DuplicateCheckpoint`],
/// [`GeorefError::BadCheckpoint`], [`GeorefError::Calibration`] (a calibration that does not
/// validate), [`GeorefError::BadPose`] naming the image.
pub fn direct_georeference(
    frame: &LocalTangentFrame,
    calibs: &[SystemCalibration],
    images: &[ImageObs],
    checkpoints: &[Checkpoint],
    opts: &GeorefOptions,
) -> Result<GeorefRun, GeorefError> {
    direct_georeference_correlated(frame, calibs, images, checkpoints, opts, None)
}

/// [`direct_georeference`] with the POS errors propagated as time-correlated (first-order
/// Gauss–Markov with [`GeorefOptions::pos_correlation_time_s`], by the exposure times of
/// `stochastics`, one per image) and, where given, correlated with the calibration
/// ([`ImageStochastics::calibration_cross_covariance`]); see
/// [`intersect_correlated`](super::intersect_correlated). `None`: as [`direct_georeference`]
/// (POS errors of different images independent, calibration independent of them).
///
/// # Errors
/// As [`direct_georeference`]; [`GeorefError::BadPose`] when `stochastics` does not have one
/// entry per image or a time is not finite.
pub fn direct_georeference_correlated(
    frame: &LocalTangentFrame,
    calibs: &[SystemCalibration],
    images: &[ImageObs],
    checkpoints: &[Checkpoint],
    opts: &GeorefOptions,
    stochastics: Option<&[ImageStochastics]>,
) -> Result<GeorefRun, GeorefError> {
    if let Some(st) = stochastics {
        if st.len() != images.len() {
            return Err(GeorefError::BadPose {
                field: "time_s",
                reason: format!("{} exposure times for {} images", st.len(), images.len()),
            });
        }
        if let Some((i, _)) = st.iter().enumerate().find(|(_, s)| !s.time_s.is_finite()) {
            return Err(GeorefError::BadPose {
                field: "time_s",
                reason: format!("image {}: exposure time not finite", images[i].image),
            });
        }
    }
    if !(opts.pos_correlation_time_s.is_finite() && opts.pos_correlation_time_s >= 0.0) {
        return Err(GeorefError::BadPose {
            field: "pos_correlation_time_s",
            reason: format!("{} is not a finite τ ≥ 0", opts.pos_correlation_time_s),
        });
    }
    for c in calibs {
        c.validate()
            .map_err(|source| GeorefError::Calibration { source })?;
    }
    let mut cps: BTreeMap<&str, &Checkpoint> = BTreeMap::new();
    for c in checkpoints {
        if !(c.position_map_m.iter().all(|v| v.is_finite())
            && c.sigma_m.iter().all(|v| v.is_finite() && *v >= 0.0))
        {
            return Err(GeorefError::BadCheckpoint {
                label: c.label.clone(),
            });
        }
        if cps.insert(c.label.as_str(), c).is_some() {
            return Err(GeorefError::DuplicateCheckpoint {
                label: c.label.clone(),
            });
        }
    }
    // Poses and per-image label maps.
    let mut poses = Vec::with_capacity(images.len());
    let mut calib_jac = Vec::with_capacity(images.len());
    let mut ray_pos: Vec<Option<RayPos>> = Vec::with_capacity(images.len());
    let mut obs_maps: Vec<BTreeMap<&str, &PointObs>> = Vec::with_capacity(images.len());
    for img in images {
        let calib = calibs.get(img.camera).ok_or(GeorefError::UnknownCamera {
            image: img.image.clone(),
            camera: img.camera,
            n_cameras: calibs.len(),
        })?;
        let mut imu = img.pose;
        if !opts.use_pos_sigma {
            imu.sigma = None;
        }
        let pose = camera_pose_from_imu(frame, &imu, calib).map_err(|e| match e {
            GeorefError::BadPose { field, reason } => GeorefError::BadPose {
                field,
                reason: format!("image {}: {reason}", img.image),
            },
            other => other,
        })?;
        ray_pos.push(match (stochastics, &imu.sigma) {
            (Some(st), Some(sg)) => Some(RayPos {
                time_s: st[poses.len()].time_s,
                pose_from_pos: camera_pose_jacobian(frame, &imu, calib),
                sigma: nalgebra::Vector6::new(
                    sg.north_m,
                    sg.east_m,
                    sg.down_m,
                    sg.roll_rad,
                    sg.pitch_rad,
                    sg.heading_rad,
                ),
                calibration_cross_covariance: st[poses.len()].calibration_cross_covariance.clone(),
            }),
            _ => None,
        });
        poses.push(pose);
        calib_jac.push(
            (opts.use_calibration_covariance && calib.covariance.is_some())
                .then(|| camera_pose_calibration_jacobian(frame, &imu, calib)),
        );
        let mut m = BTreeMap::new();
        for o in &img.observations {
            for (field, v) in [("x_px", o.x_px), ("y_px", o.y_px), ("sigma_px", o.sigma_px)] {
                if !v.is_finite() || (field == "sigma_px" && v <= 0.0) {
                    return Err(GeorefError::BadObservation {
                        image: img.image.clone(),
                        label: o.label.clone(),
                        field,
                        value: v,
                    });
                }
            }
            if m.insert(o.label.as_str(), o).is_some() {
                return Err(GeorefError::DuplicateLabel {
                    image: img.image.clone(),
                    label: o.label.clone(),
                });
            }
        }
        obs_maps.push(m);
    }

    // Models: (name, kind, image indices).
    let mut models: Vec<(String, ModelKind, Vec<usize>)> = Vec::new();
    let pair = |i: usize, j: usize| {
        (
            format!("{}-{}", images[i].image, images[j].image),
            ModelKind::Pair,
            vec![i, j],
        )
    };
    match opts.pairs {
        PairSelection::None => {}
        PairSelection::Consecutive => {
            for i in 1..images.len() {
                models.push(pair(i - 1, i));
            }
        }
        PairSelection::AllOverlapping => {
            for i in 0..images.len() {
                for j in (i + 1)..images.len() {
                    if obs_maps[i].keys().any(|k| obs_maps[j].contains_key(k)) {
                        models.push(pair(i, j));
                    }
                }
            }
        }
    }
    if opts.all_images && images.len() >= 2 {
        models.push((
            ALL_IMAGES_MODEL.to_string(),
            ModelKind::AllImages,
            (0..images.len()).collect(),
        ));
    }

    // One model per task; the results are concatenated in model order.
    let one_model = |(name, kind, members): &(String, ModelKind, Vec<usize>)| {
        let mut run = GeorefRun {
            poses: Vec::new(),
            points: Vec::new(),
            residuals: Vec::new(),
            failures: Vec::new(),
        };
        let labels: BTreeSet<&str> = members
            .iter()
            .flat_map(|&i| obs_maps[i].keys().copied())
            .collect();
        for label in labels {
            let seen: Vec<usize> = members
                .iter()
                .copied()
                .filter(|&i| obs_maps[i].contains_key(label))
                .collect();
            if seen.len() < 2 {
                continue;
            }
            let rays: Vec<Ray<'_>> = seen
                .iter()
                .filter_map(|&i| {
                    let o = obs_maps[i].get(label)?;
                    let cal = &calibs[images[i].camera];
                    let calibration = match (calib_jac[i], &cal.covariance) {
                        (Some(j), Some(covariance)) => Some(RayCalibration {
                            group: images[i].camera,
                            pose_from_params: j,
                            covariance,
                        }),
                        _ => None,
                    };
                    Some(Ray {
                        lens: &cal.camera.lens,
                        pose: &poses[i],
                        pixel_px: Point2::new(o.x_px, o.y_px),
                        sigma_px: o.sigma_px,
                        calibration,
                    })
                })
                .collect();
            let pos: Vec<Option<RayPos>> = if stochastics.is_some() {
                seen.iter()
                    .filter(|&&i| obs_maps[i].contains_key(label))
                    .map(|&i| ray_pos[i].clone())
                    .collect()
            } else {
                Vec::new()
            };
            match intersect_correlated(&rays, &pos, opts.pos_correlation_time_s, &opts.intersect) {
                Ok(x) => {
                    if let Some(cp) = cps.get(label) {
                        let d = x.point_map_m - cp.position_map_m;
                        let sp = |k: usize| x.covariance_m2[(k, k)].max(0.0).sqrt();
                        let sr = |k: usize| sp(k).hypot(cp.sigma_m[k]);
                        run.residuals.push(CheckpointResidual {
                            label: label.to_string(),
                            model: name.clone(),
                            kind: *kind,
                            n_rays: rays.len(),
                            x_m: cp.position_map_m.x,
                            y_m: cp.position_map_m.y,
                            z_m: cp.position_map_m.z,
                            dx_m: d.x,
                            dy_m: d.y,
                            dz_m: d.z,
                            sigma_pred_x_m: sp(0),
                            sigma_pred_y_m: sp(1),
                            sigma_pred_z_m: sp(2),
                            sigma_resid_x_m: sr(0),
                            sigma_resid_y_m: sr(1),
                            sigma_resid_z_m: sr(2),
                            max_intersection_angle_deg: x.max_intersection_angle_rad.to_degrees(),
                        });
                    }
                    run.points.push(PointEstimate {
                        label: label.to_string(),
                        model: name.clone(),
                        kind: *kind,
                        images: seen.iter().map(|&i| images[i].image.clone()).collect(),
                        intersection: x,
                    });
                }
                Err(error) => run.failures.push(ModelFailure {
                    label: label.to_string(),
                    model: name.clone(),
                    error,
                }),
            }
        }
        run
    };
    let parts: Vec<GeorefRun> = models.par_iter().map(one_model).collect();
    let mut run = GeorefRun {
        poses,
        points: Vec::new(),
        residuals: Vec::new(),
        failures: Vec::new(),
    };
    for part in parts {
        run.points.extend(part.points);
        run.residuals.extend(part.residuals);
        run.failures.extend(part.failures);
    }
    Ok(run)
}
