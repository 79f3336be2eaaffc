//! End-to-end camera calibration glue (`boresight calibrate-camera`): a detection output
//! (the detection contract of [`crate::detect::batch`]) and a cage ([`crate::cage`]) become a
//! [`CalibrationInput`]; a [`CalibrationOutput`] becomes the `calibration.json` summary
//! ([`CalibrationSummary`]) and the report data ([`ReportData`]).
//!
//! # Matching
//! A detection with an `id` of kind `coded` observes the cage target whose label equals the
//! id (a coded target's number). Uncoded dots, chessboard corners and ids absent from the
//! cage are not used and are counted in [`InputStats`]. With a chessboard instead of a cage
//! ([`input_from_chessboard_detections`]), the detections of kind `chessboard` are used
//! the same way, their id being the corner index. Images with an `error`, or with fewer
//! than [`MIN_POINTS_PER_IMAGE`] matched targets, are skipped (listed in
//! [`InputStats::skipped`]).
//!
//! # Object points
//! A cage target with a positive survey σ on all three axes enters as a weighted point
//! ([`PointStatus::Weighted`]), otherwise as a fixed one. The world frame is the cage frame,
//! metres.
//!
//! # Projection uncertainty
//! `calibration.json` carries the mrcal-style projection uncertainty
//! ([`super::uncertainty`]) over a grid of [`UNCERTAINTY_GRID_COLUMNS`] columns, at infinity
//! and at the median working distance ([`working_distance`]); the report summary lists its
//! centre, mean and maximum.
//!
//! # Conventions
//! Pixels in the OpenCV convention (centre of the top-left pixel at (0, 0)); residuals are
//! `projected − observed`, px; `rms_reprojection_px` = sqrt(Σ|e|²/N_points).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use nalgebra::{Point2, Vector3};
use serde::Serialize;

use super::uncertainty::{projection_uncertainty, projection_uncertainty_grid, UncertaintyGrid};
use super::{
    CalibError, CalibrationInput, CalibrationOptions, CalibrationOutput, ImageObservations,
    ModelFamily, NamedCorrelation, ObjectPoint, Observation, PointStatus,
};
use crate::cage::Cage;
use crate::camera::{Camera, LensModel, ParamUnit};
use crate::detect::batch::DetectionOutput;
use crate::detect::DetectionKind;
use crate::report::data::{
    CorrelationMatrix, DistortionCurve, DistortionSample, ImageResidual, ParameterEstimate,
    ReportData, SensorSize, Summary as ReportSummary, SummaryItem,
};

/// Fewest matched cage targets for an image to be used (a DLT resection needs 6).
pub const MIN_POINTS_PER_IMAGE: usize = 6;

/// Errors of the calibration workflow.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum WorkflowError {
    /// A model name that is not known.
    #[error("unknown model {name:?}: expected one of pinhole, opencv4, opencv5, opencv8, opencv12, opencv14, brown_fraser, kannala_brandt")]
    UnknownModel {
        /// The name given.
        name: String,
    },
    /// Brown–Fraser needs the pixel pitch.
    #[error("model brown_fraser needs the pixel pitch (--pixel-pitch-mm), got {given}")]
    PixelPitch {
        /// What was given.
        given: String,
    },
    /// An image of the observations has no size.
    #[error("{path}: image {image} has no width/height")]
    NoSize {
        /// The observations file.
        path: PathBuf,
        /// The image.
        image: String,
    },
    /// The images do not all have the same size.
    #[error("{path}: image {image} is {found}, the first image is {expected}: one camera per calibration")]
    MixedSizes {
        /// The observations file.
        path: PathBuf,
        /// The image.
        image: String,
        /// The size of the first image.
        expected: String,
        /// This image's size.
        found: String,
    },
    /// A detection's σ is not a positive finite number.
    #[error("{path}: image {image}, target {id}: sigma_px {sigma} must be positive and finite")]
    BadSigma {
        /// The observations file.
        path: PathBuf,
        /// The image.
        image: String,
        /// The target id.
        id: u32,
        /// The value.
        sigma: f64,
    },
    /// Too few usable images.
    #[error("{path}: {usable} usable images (at least {needed} with {MIN_POINTS_PER_IMAGE} or more matched targets are needed)")]
    TooFewImages {
        /// The observations file.
        path: PathBuf,
        /// Usable images.
        usable: usize,
        /// Needed.
        needed: usize,
    },
    /// A chessboard description that cannot be a board.
    #[error("chessboard {board}: expected at least 2x2 inner corners and a positive square size")]
    BadBoard {
        /// The board as given.
        board: String,
    },
    /// The calibration failed.
    #[error(transparent)]
    Calib(#[from] CalibError),
}

/// What was used of the observations.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct InputStats {
    /// Images used.
    pub images_used: usize,
    /// Skipped images with the reason.
    pub skipped: Vec<SkippedImage>,
    /// Observations used.
    pub observations_used: usize,
    /// Detections without an id or of another kind (dots, chessboard corners for a cage;
    /// coded targets for a board): not used.
    pub unlabelled_detections: usize,
    /// Detections whose id is not a cage label (not a board corner): not used.
    pub unknown_ids: usize,
}

/// An image that was not used.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SkippedImage {
    /// The image path.
    pub image: String,
    /// Why.
    pub reason: String,
}

/// The model family of a command-line name: `pinhole`, `opencv4|5|8|12|14`, `brown_fraser`
/// (needs `pixel_pitch_mm`, square pixels), `kannala_brandt` (also `-` for `_`).
///
/// # Errors
/// [`WorkflowError::UnknownModel`], [`WorkflowError::PixelPitch`].
pub fn parse_model(name: &str, pixel_pitch_mm: Option<f64>) -> Result<ModelFamily, WorkflowError> {
    let n = name.to_ascii_lowercase().replace('-', "_");
    Ok(match n.as_str() {
        "pinhole" => ModelFamily::Pinhole,
        "opencv" | "opencv5" => ModelFamily::OpenCv(5),
        "opencv4" => ModelFamily::OpenCv(4),
        "opencv8" => ModelFamily::OpenCv(8),
        "opencv12" => ModelFamily::OpenCv(12),
        "opencv14" => ModelFamily::OpenCv(14),
        "kannala_brandt" | "fisheye" => ModelFamily::KannalaBrandt,
        "brown_fraser" | "brown" => match pixel_pitch_mm {
            Some(p) if p.is_finite() && p > 0.0 => ModelFamily::BrownFraser {
                pixel_pitch_x_mm: p,
                pixel_pitch_y_mm: p,
            },
            other => {
                return Err(WorkflowError::PixelPitch {
                    given: other.map_or_else(|| "none".to_string(), |p| p.to_string()),
                })
            }
        },
        _ => {
            return Err(WorkflowError::UnknownModel {
                name: name.to_string(),
            })
        }
    })
}

/// Builds the calibration input from a detection output and a cage (see the
/// [module documentation](self) for the matching rules). `path` names the observations in
/// errors.
///
/// # Errors
/// [`WorkflowError`] for images without size, mixed sizes, invalid σ, fewer than 2 usable
/// images.
pub fn input_from_detections(
    detections: &DetectionOutput,
    path: &Path,
    cage: &Cage,
    model: ModelFamily,
    options: CalibrationOptions,
) -> Result<(CalibrationInput, InputStats), WorkflowError> {
    let object_points = cage
        .targets
        .iter()
        .map(|t| {
            let s = t.sigma_m;
            let status = if s.iter().all(|v| v.is_finite() && *v > 0.0) {
                PointStatus::Weighted {
                    sigma: [s.x, s.y, s.z],
                }
            } else {
                PointStatus::Fixed
            };
            ObjectPoint {
                label: u64::from(t.label),
                xyz: [t.xyz_m.x, t.xyz_m.y, t.xyz_m.z],
                status,
            }
        })
        .collect();
    match_detections(
        detections,
        path,
        DetectionKind::Coded,
        object_points,
        model,
        options,
    )
}

/// A planar chessboard as a calibration target: `cols × rows` inner corners (OpenCV's
/// `patternSize`, e.g. 9 × 6), square side `square` in the unit the poses are to be in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Chessboard {
    /// Inner corners per row.
    pub cols: u32,
    /// Inner corners per column.
    pub rows: u32,
    /// Square side (object units, e.g. metres).
    pub square: f64,
}

impl Chessboard {
    /// The board's corners: corner `k` (the detection id, row-major as OpenCV orders them) is
    /// the fixed point `(k % cols, k / cols, 0)·square`, the board frame of OpenCV and mrcal.
    #[must_use]
    pub fn object_points(&self) -> Vec<ObjectPoint> {
        let n = u64::from(self.cols) * u64::from(self.rows);
        let cols = u64::from(self.cols.max(1));
        (0..n)
            .map(|k| ObjectPoint {
                label: k,
                xyz: [
                    (k % cols) as f64 * self.square,
                    (k / cols) as f64 * self.square,
                    0.0,
                ],
                status: PointStatus::Fixed,
            })
            .collect()
    }
}

/// Builds the calibration input from the chessboard corners of a detection output
/// (`boresight detect --chessboard`): a detection of kind `chessboard` with id `k` observes
/// corner `k` of `board` ([`Chessboard::object_points`]). Coded and uncoded detections and
/// ids beyond the board are counted in [`InputStats`] and not used. Each corner is weighted by
/// its `sigma_px` (the standard error of the saddle-point refinement,
/// [`crate::detect::chessboard::corner_subpix_with_sigma`]); a corner with `sigma_px = 0`
/// ("no estimate": detection files written before sigma2, or positions from
/// [`crate::detect::chessboard_detections`]) gets σ = 1 px, so that such a board is an
/// unweighted least-squares problem, as OpenCV's `calibrateCamera`.
///
/// # Errors
/// As [`input_from_detections`].
pub fn input_from_chessboard_detections(
    detections: &DetectionOutput,
    path: &Path,
    board: Chessboard,
    model: ModelFamily,
    options: CalibrationOptions,
) -> Result<(CalibrationInput, InputStats), WorkflowError> {
    if !(board.square.is_finite() && board.square > 0.0) || board.cols < 2 || board.rows < 2 {
        return Err(WorkflowError::BadBoard {
            board: format!("{}x{} square {}", board.cols, board.rows, board.square),
        });
    }
    match_detections(
        detections,
        path,
        DetectionKind::Chessboard,
        board.object_points(),
        model,
        options,
    )
}

/// The matching shared by cages and boards: detections of `kind` whose id is the label of
/// one of `object_points`.
fn match_detections(
    detections: &DetectionOutput,
    path: &Path,
    kind: DetectionKind,
    object_points: Vec<ObjectPoint>,
    model: ModelFamily,
    options: CalibrationOptions,
) -> Result<(CalibrationInput, InputStats), WorkflowError> {
    let labels: std::collections::BTreeSet<u64> = object_points.iter().map(|p| p.label).collect();
    let mut stats = InputStats::default();
    let mut size: Option<(u32, u32)> = None;
    let mut images = Vec::new();
    for im in &detections.images {
        if let Some(e) = &im.error {
            stats.skipped.push(SkippedImage {
                image: im.path.clone(),
                reason: format!("detection error: {e}"),
            });
            continue;
        }
        let (Some(w), Some(h)) = (im.width, im.height) else {
            return Err(WorkflowError::NoSize {
                path: path.to_path_buf(),
                image: im.path.clone(),
            });
        };
        match size {
            None => size = Some((w, h)),
            Some((w0, h0)) if (w0, h0) != (w, h) => {
                return Err(WorkflowError::MixedSizes {
                    path: path.to_path_buf(),
                    image: im.path.clone(),
                    expected: format!("{w0}x{h0}"),
                    found: format!("{w}x{h}"),
                })
            }
            Some(_) => {}
        }
        let mut obs: BTreeMap<u32, Observation> = BTreeMap::new();
        let mut duplicates = 0usize;
        for d in &im.targets {
            let Some(id) = d.id.filter(|_| d.kind == kind) else {
                stats.unlabelled_detections += 1;
                continue;
            };
            if !labels.contains(&u64::from(id)) {
                stats.unknown_ids += 1;
                continue;
            }
            // A chessboard corner without a σ estimate (0: older files, positions only): 1 px,
            // equal weights.
            let sigma_px = if kind == DetectionKind::Chessboard && d.sigma_px == 0.0 {
                1.0
            } else {
                d.sigma_px
            };
            if !(sigma_px.is_finite() && sigma_px > 0.0) {
                return Err(WorkflowError::BadSigma {
                    path: path.to_path_buf(),
                    image: im.path.clone(),
                    id,
                    sigma: d.sigma_px,
                });
            }
            let o = Observation {
                label: u64::from(id),
                x_px: d.x,
                y_px: d.y,
                sigma_px,
            };
            if obs.insert(id, o).is_some() {
                duplicates += 1;
            }
        }
        if duplicates > 0 {
            // The same code read twice: ambiguous, drop that id from this image.
            let mut seen: BTreeMap<u32, usize> = BTreeMap::new();
            for d in &im.targets {
                if let Some(id) = d.id.filter(|_| d.kind == kind) {
                    *seen.entry(id).or_default() += 1;
                }
            }
            obs.retain(|id, _| seen.get(id).copied().unwrap_or(0) == 1);
        }
        if obs.len() < MIN_POINTS_PER_IMAGE {
            stats.skipped.push(SkippedImage {
                image: im.path.clone(),
                reason: format!(
                    "{} {} (at least {MIN_POINTS_PER_IMAGE} needed)",
                    obs.len(),
                    if kind == DetectionKind::Chessboard {
                        "board corners"
                    } else {
                        "cage targets"
                    }
                ),
            });
            continue;
        }
        stats.observations_used += obs.len();
        images.push(ImageObservations {
            name: im.path.clone(),
            observations: obs.into_values().collect(),
        });
    }
    stats.images_used = images.len();
    let Some((width_px, height_px)) = size.filter(|_| images.len() >= 2) else {
        return Err(WorkflowError::TooFewImages {
            path: path.to_path_buf(),
            usable: images.len(),
            needed: 2,
        });
    };
    Ok((
        CalibrationInput {
            model,
            width_px,
            height_px,
            images,
            object_points,
            options,
        },
        stats,
    ))
}

/// One intrinsic with its σ, as written to `calibration.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct IntrinsicJson {
    /// Parameter name (the model's parameter table).
    pub name: String,
    /// Value, in `unit`.
    pub value: f64,
    /// A-posteriori σ (σ0-scaled), `None` when fixed.
    pub sigma: Option<f64>,
    /// Unit (`px`, `mm`, empty for unitless, `mm^-2`, `rad`).
    pub unit: String,
    /// Held fixed.
    pub fixed: bool,
}

/// Per-image result in `calibration.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ImageJson {
    /// Image path.
    pub image: String,
    /// Observations used.
    pub n_points: usize,
    /// RMS sqrt(Σ|e|²/n), px.
    pub rms_px: f64,
    /// `cam_from_world` angle-axis, rad (world = cage frame).
    pub rvec_rad: [f64; 3],
    /// `cam_from_world` translation, metres.
    pub t_m: [f64; 3],
}

/// Solver summary in `calibration.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SolverJson {
    /// Converged.
    pub converged: bool,
    /// Termination message.
    pub message: String,
    /// Iterations.
    pub iterations: usize,
    /// Initial cost ½Σr².
    pub initial_cost: f64,
    /// Final cost.
    pub final_cost: f64,
    /// Free parameters.
    pub num_free_parameters: usize,
    /// Residual components.
    pub num_residuals: usize,
    /// Wall time, s.
    pub total_time_s: f64,
}

/// The `calibration.json` file.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CalibrationSummary {
    /// Model name (`opencv5`, …).
    pub model: String,
    /// Image width, px.
    pub width_px: u32,
    /// Image height, px.
    pub height_px: u32,
    /// The calibrated camera in boresight's camera JSON (the serde form of [`Camera`], as
    /// `camera.json`): what `boresight export` reads.
    pub camera: Camera,
    /// Every lens parameter.
    pub intrinsics: Vec<IntrinsicJson>,
    /// Correlations with |ρ| above `correlation_threshold` that involve at least one
    /// intrinsic (intrinsic–intrinsic and intrinsic–pose; pose–pose pairs are left out).
    pub high_correlations: Vec<NamedCorrelation>,
    /// The threshold.
    pub correlation_threshold: f64,
    /// OpenCV RMS sqrt(Σ|e|²/N_points), px.
    pub rms_reprojection_px: f64,
    /// A-posteriori σ0 (1 when the detection σ are right).
    pub sigma0: f64,
    /// Redundancy.
    pub redundancy: usize,
    /// Observations used.
    pub n_observations: usize,
    /// Per image.
    pub images: Vec<ImageJson>,
    /// What was used of the observations.
    pub input: InputStats,
    /// Solver summary.
    pub solver: SolverJson,
    /// Observations rejected by data snooping (`--data-snooping`), in rejection order.
    pub rejected: Vec<super::RejectedObservation>,
    /// mrcal-style projection uncertainty over the imager ([`super::uncertainty`]): at
    /// infinity and at the median working distance. Empty when it cannot be computed.
    pub projection_uncertainty: Vec<ProjectionUncertaintyJson>,
    /// Pixel convention.
    pub conventions: &'static str,
}

/// The projection uncertainty at one distance, as written to `calibration.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ProjectionUncertaintyJson {
    /// `infinity` or `median working distance`.
    pub at: &'static str,
    /// Distance along the ray, metres (cage units); `None` at infinity.
    pub distance_m: Option<f64>,
    /// Worst-direction σ at the image centre, px.
    pub centre_sigma_px: Option<f64>,
    /// Mean of the grid, px.
    pub mean_sigma_px: Option<f64>,
    /// Largest σ of the grid, px.
    pub max_sigma_px: Option<f64>,
    /// The grid: cell centres and σ per cell (rows = y).
    pub grid: UncertaintyGrid,
    /// How it is computed.
    pub method: &'static str,
}

/// Columns of the projection-uncertainty grid (rows follow the aspect ratio).
pub const UNCERTAINTY_GRID_COLUMNS: usize = 16;

/// The median distance from the camera to the observed object points, object units.
#[must_use]
pub fn working_distance(input: &CalibrationInput, output: &CalibrationOutput) -> Option<f64> {
    let mut d = Vec::new();
    for (im, pose) in input.images.iter().zip(&output.poses) {
        let r = crate::geom::rotation_from_angle_axis(&Vector3::from(pose.rvec_rad));
        let t = Vector3::from(pose.t);
        for o in &im.observations {
            if let Some(x) = output.object_points.get(&o.label) {
                d.push((r * Vector3::from(*x) + t).norm());
            }
        }
    }
    d.retain(|v| v.is_finite());
    if d.is_empty() {
        return None;
    }
    d.sort_by(f64::total_cmp);
    Some(d[d.len() / 2])
}

/// The mrcal-style projection uncertainty of a calibration at infinity and at the median
/// working distance, over a grid of [`UNCERTAINTY_GRID_COLUMNS`] columns.
#[must_use]
pub fn projection_uncertainty_summary(
    input: &CalibrationInput,
    output: &CalibrationOutput,
) -> Vec<ProjectionUncertaintyJson> {
    let cam = &output.camera;
    let nx = UNCERTAINTY_GRID_COLUMNS;
    let ny = ((nx as f64 * f64::from(cam.height_px) / f64::from(cam.width_px.max(1))).round()
        as usize)
        .max(2);
    let centre = [
        (f64::from(cam.width_px) - 1.0) / 2.0,
        (f64::from(cam.height_px) - 1.0) / 2.0,
    ];
    let mut out = Vec::new();
    for (at, distance) in [
        ("infinity", None),
        ("median working distance", working_distance(input, output)),
    ] {
        if at != "infinity" && distance.is_none() {
            continue;
        }
        let Ok(grid) =
            projection_uncertainty_grid(cam, &output.poses, &output.covariance, nx, ny, distance)
        else {
            continue;
        };
        let centre_sigma_px =
            projection_uncertainty(cam, &output.poses, &output.covariance, centre, distance)
                .ok()
                .map(|u| u.sigma_px);
        out.push(ProjectionUncertaintyJson {
            at,
            distance_m: distance,
            centre_sigma_px,
            mean_sigma_px: grid.mean_sigma_px(),
            max_sigma_px: grid.max_sigma_px(),
            grid,
            method: "mrcal-style: sqrt of the largest eigenvalue of the 2x2 covariance of projecting the world point seen at this pixel (mean over the calibration poses), from the a-posteriori covariance of intrinsics and poses with their cross-covariances",
        });
    }
    out
}

/// The unit label of a parameter.
#[must_use]
pub fn unit_label(u: ParamUnit) -> String {
    match u {
        ParamUnit::Pixel => "px".into(),
        ParamUnit::Millimetre => "mm".into(),
        ParamUnit::Unitless => String::new(),
        // An inverse power: K1 in mm^-2.
        ParamUnit::PerMillimetrePower(n) => format!("mm^{}", -i32::from(n)),
        ParamUnit::Radian => "rad".into(),
    }
}

fn is_intrinsic(output: &CalibrationOutput, name: &str) -> bool {
    output.intrinsics.iter().any(|p| p.name == name)
}

/// The `calibration.json` content; `threshold` filters `output.high_correlations` (only
/// pairs involving an intrinsic are kept).
#[must_use]
pub fn calibration_summary(
    input: &CalibrationInput,
    output: &CalibrationOutput,
    stats: &InputStats,
    threshold: f64,
) -> CalibrationSummary {
    let specs = output.camera.lens.param_specs();
    let intrinsics = output
        .intrinsics
        .iter()
        .enumerate()
        .map(|(k, p)| IntrinsicJson {
            name: p.name.to_string(),
            value: p.value,
            sigma: p.sigma,
            unit: specs
                .get(k)
                .map_or_else(String::new, |s| unit_label(s.unit)),
            fixed: p.sigma.is_none(),
        })
        .collect();
    let images = output
        .poses
        .iter()
        .enumerate()
        .map(|(i, p)| ImageJson {
            image: p.name.clone(),
            n_points: input.images.get(i).map_or(0, |im| im.observations.len()),
            rms_px: output.per_image_rms_px.get(i).copied().unwrap_or(f64::NAN),
            rvec_rad: p.rvec_rad,
            t_m: p.t,
        })
        .collect();
    let s = &output.summary;
    CalibrationSummary {
        model: output.camera.lens.model_name().to_string(),
        width_px: output.camera.width_px,
        height_px: output.camera.height_px,
        camera: output.camera.clone(),
        intrinsics,
        high_correlations: output
            .high_correlations
            .iter()
            .filter(|c| {
                c.rho.abs() > threshold
                    && (is_intrinsic(output, &c.a) || is_intrinsic(output, &c.b))
            })
            .cloned()
            .collect(),
        correlation_threshold: threshold,
        rms_reprojection_px: output.rms_reprojection_px,
        sigma0: output.sigma0,
        redundancy: output.redundancy,
        n_observations: input.images.iter().map(|i| i.observations.len()).sum(),
        images,
        input: stats.clone(),
        solver: SolverJson {
            converged: s.converged(),
            message: s.message.clone(),
            iterations: s.iterations,
            initial_cost: s.initial_cost,
            final_cost: s.final_cost,
            num_free_parameters: s.num_free_parameters,
            num_residuals: s.num_residuals,
            total_time_s: s.total_time_s,
        },
        rejected: output.rejected.clone(),
        projection_uncertainty: projection_uncertainty_summary(input, output),
        conventions: "pixels: OpenCV (centre of the top-left pixel is (0,0)); residuals projected - observed; poses cam_from_world, p_cam = R(rvec) p_cage + t, camera x right, y down, z forward; sigma a-posteriori (sigma0-scaled)",
    }
}

/// Principal point and mean focal length (px) of a lens, from its projection: the image of
/// the optical axis, and the finite-difference derivative there.
fn pinhole_equivalent(camera: &Camera) -> Option<(Point2<f64>, f64)> {
    let l = &camera.lens;
    let c = l.project(&Vector3::new(0.0, 0.0, 1.0)).ok()?;
    let h = 1e-6;
    let qx = l.project(&Vector3::new(h, 0.0, 1.0)).ok()?;
    let qy = l.project(&Vector3::new(0.0, h, 1.0)).ok()?;
    let f = 0.5 * ((qx - c).norm() + (qy - c).norm()) / h;
    (f.is_finite() && f > 0.0).then_some((c, f))
}

/// The radial distortion curve of the calibrated lens: for undistorted radii r (px, ideal
/// pinhole image of focal length f about the principal point, along +x), the displacement
/// |q − c| − r of the projected point. The valid radius is the largest undistorted radius of
/// any observation, capped by the model's monotonic radius.
#[must_use]
pub fn distortion_curve(input: &CalibrationInput, camera: &Camera) -> Option<DistortionCurve> {
    let (c, f) = pinhole_equivalent(camera)?;
    let l = &camera.lens;
    let mut valid = 0.0f64;
    for im in &input.images {
        for o in &im.observations {
            if let Ok(n) = l.unproject(&Point2::new(o.x_px, o.y_px)) {
                valid = valid.max(f * n.coords.norm());
            }
        }
    }
    if let Some(m) = l.monotonic_radius() {
        valid = valid.min(f * m);
    }
    let w = f64::from(camera.width_px);
    let h = f64::from(camera.height_px);
    let r_max = (0.5 * (w * w + h * h).sqrt()).max(valid);
    let n = 60;
    let samples: Vec<DistortionSample> = (0..=n)
        .filter_map(|k| {
            let r = r_max * f64::from(k) / f64::from(n);
            let q = l.project(&Vector3::new(r / f, 0.0, 1.0)).ok()?;
            let d = (q - c).norm() - r;
            d.is_finite().then_some(DistortionSample {
                radius_px: r,
                radial_px: d,
            })
        })
        .collect();
    (samples.len() >= 2).then(|| DistortionCurve {
        label: format!("{} radial", l.model_name()),
        valid_radius_px: (valid > 0.0).then_some(valid),
        samples,
    })
}

/// The correlation matrix of the free intrinsics from the listed correlations (calibrate with
/// `correlation_threshold < 0` to list them all; pairs not listed are 0).
#[must_use]
pub fn intrinsic_correlations(output: &CalibrationOutput) -> Option<CorrelationMatrix> {
    let names: Vec<String> = output
        .intrinsics
        .iter()
        .filter(|p| p.sigma.is_some())
        .map(|p| p.name.to_string())
        .collect();
    if names.len() < 2 {
        return None;
    }
    let n = names.len();
    let mut values = vec![vec![0.0; n]; n];
    for (i, row) in values.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    let idx = |s: &str| names.iter().position(|x| x == s);
    for c in &output.high_correlations {
        if let (Some(i), Some(j)) = (idx(&c.a), idx(&c.b)) {
            let r = c.rho.clamp(-1.0, 1.0);
            values[i][j] = r;
            values[j][i] = r;
        }
    }
    Some(CorrelationMatrix { names, values })
}

/// The report data of a calibration: summary, parameter table with σ, image residuals of
/// every observation (per image and over the sensor), the distortion curve with its valid
/// region, and the correlation matrix of the intrinsics.
#[must_use]
pub fn report_data(
    title: &str,
    input: &CalibrationInput,
    output: &CalibrationOutput,
    stats: &InputStats,
) -> ReportData {
    let specs = output.camera.lens.param_specs();
    let parameters = output
        .intrinsics
        .iter()
        .enumerate()
        .map(|(k, p)| ParameterEstimate {
            group: Some("camera".into()),
            name: p.name.to_string(),
            value: p.value,
            sigma: p.sigma,
            unit: specs
                .get(k)
                .map_or_else(String::new, |s| unit_label(s.unit)),
            fixed: p.sigma.is_none(),
        })
        .collect();
    let mut image_residuals = Vec::new();
    for (im, res) in input.images.iter().zip(&output.residuals) {
        let by_label: BTreeMap<u64, &Observation> =
            im.observations.iter().map(|o| (o.label, o)).collect();
        for r in res {
            if let Some(o) = by_label.get(&r.label) {
                image_residuals.push(ImageResidual {
                    image: im.name.clone(),
                    x_px: o.x_px,
                    y_px: o.y_px,
                    ex_px: r.ex_px,
                    ey_px: r.ey_px,
                });
            }
        }
    }
    let s = &output.summary;
    ReportData {
        title: title.to_string(),
        summary: ReportSummary {
            sigma0: Some(output.sigma0),
            rms_reprojection_px: Some(output.rms_reprojection_px),
            converged: Some(s.converged()),
            iterations: u32::try_from(s.iterations).ok(),
            termination: Some(s.message.clone()),
            n_observations: Some(stats.observations_used as u64),
            items: vec![
                SummaryItem {
                    name: "Model".into(),
                    value: output.camera.lens.model_name().into(),
                },
                SummaryItem {
                    name: "Image size".into(),
                    value: format!("{} x {} px", input.width_px, input.height_px),
                },
                SummaryItem {
                    name: "Images used".into(),
                    value: format!("{} ({} skipped)", stats.images_used, stats.skipped.len()),
                },
                SummaryItem {
                    name: "Redundancy".into(),
                    value: output.redundancy.to_string(),
                },
            ]
            .into_iter()
            .chain(
                projection_uncertainty_summary(input, output)
                    .into_iter()
                    .map(uncertainty_item),
            )
            .collect(),
        },
        parameters,
        sensor: Some(SensorSize {
            width_px: input.width_px,
            height_px: input.height_px,
        }),
        image_residuals,
        distortion: distortion_curve(input, &output.camera)
            .into_iter()
            .collect(),
        correlation: intrinsic_correlations(output),
        rejected: output
            .rejected
            .iter()
            .map(|r| crate::report::RejectedObservation {
                kind: r.kind.to_string(),
                image: r.image.clone(),
                label: Some(r.label.to_string()),
                w: r.w,
                redundancy_number: r.redundancy_number,
                residual_px: r.residual_px,
            })
            .collect(),
        ..ReportData::default()
    }
}

fn uncertainty_item(u: ProjectionUncertaintyJson) -> SummaryItem {
    let f = |v: Option<f64>| v.map_or_else(|| "n/a".to_string(), |x| format!("{x:.3}"));
    SummaryItem {
        name: match u.distance_m {
            None => "Projection sigma at infinity (mrcal-style)".into(),
            Some(d) => format!("Projection sigma at {d:.2} m (mrcal-style)"),
        },
        value: format!(
            "centre {} px, mean {} px, max {} px over a {}x{} grid of the imager",
            f(u.centre_sigma_px),
            f(u.mean_sigma_px),
            f(u.max_sigma_px),
            u.grid.x_px.len(),
            u.grid.y_px.len()
        ),
    }
}
