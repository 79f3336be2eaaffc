//! Running a system calibration end to end and writing its results: shared by
//! `boresight calibrate PROJECT.toml`, `boresight georef` and `boresight demo`.

use std::path::{Path, PathBuf};

use serde::Serialize;

use super::{IntegratedResult, PointRole, SurveyedPoint, SystemImage, TwoStepResult};
use crate::calib::result::{RigCalibration, SystemCalibration};
use crate::geom::LocalTangentFrame;
use crate::georef::{
    direct_georeference_correlated, Checkpoint, GeorefError, GeorefOptions, GeorefRun, ImageObs,
    ImageStochastics, ImuPose, PointObs,
};
use crate::io_util::{write_atomic, OutputError};
use crate::report::data::{CheckpointResidual, PointRole as ReportRole};
use crate::report::stats::{checkpoint_tables, StatsTable};
use crate::report::table::{tables_to_csv, tables_to_json, tables_to_markdown, tables_to_text};

/// The images as direct georeferencing takes them (labels as decimal strings).
#[must_use]
pub fn georef_images(images: &[SystemImage]) -> Vec<ImageObs> {
    images
        .iter()
        .map(|i| ImageObs {
            image: i.name.clone(),
            camera: i.camera,
            pose: ImuPose {
                geodetic: i.pos.geodetic,
                roll_rad: i.pos.roll_rad,
                pitch_rad: i.pos.pitch_rad,
                heading_rad: i.pos.heading_rad,
                sigma: Some(i.pos.sigma),
            },
            observations: i
                .points
                .iter()
                .map(|q| PointObs {
                    label: q.label.to_string(),
                    x_px: q.x_px,
                    y_px: q.y_px,
                    sigma_px: q.sigma_px,
                })
                .collect(),
        })
        .collect()
}

/// The exposure times of `images` for the time-correlated POS propagation of direct
/// georeferencing and, when `calibration` (Method 2) was estimated from some of these very
/// images (same name and exposure time), the cross-covariance of its mount estimates with
/// their POS errors ([`super::EpochResult::mount_pos_cross_covariance`]).
#[must_use]
pub fn georef_stochastics(
    images: &[SystemImage],
    calibration: Option<&IntegratedResult>,
) -> Vec<ImageStochastics> {
    images
        .iter()
        .map(|i| {
            let cross = calibration
                .and_then(|r| {
                    let ir = r.images.iter().find(|x| x.name == i.name)?;
                    let e = r.epochs.get(ir.epoch)?;
                    ((e.time_s - i.pos.time_s).abs() < 1e-6).then(|| {
                        e.mount_pos_cross_covariance
                            .iter()
                            .copied()
                            .enumerate()
                            .collect()
                    })
                })
                .unwrap_or_default();
            ImageStochastics {
                time_s: i.pos.time_s,
                calibration_cross_covariance: cross,
            }
        })
        .collect()
}

/// Every surveyed point as a checkpoint of direct georeferencing (no point is used as
/// control there: the poses come from the POS and the calibration alone).
#[must_use]
pub fn georef_checkpoints(points: &[SurveyedPoint]) -> Vec<Checkpoint> {
    points
        .iter()
        .map(|p| Checkpoint {
            label: p.label.to_string(),
            position_map_m: p.position_map_m,
            sigma_m: match p.role {
                PointRole::Control { sigma_m } => nalgebra::Vector3::from(sigma_m),
                PointRole::Check => nalgebra::Vector3::zeros(),
            },
        })
        .collect()
}

/// Direct georeferencing with `calibs` (one per camera, in camera order) and the seed's
/// tables: per stereo model and overall (Mean, Min, Max, Std Dev, RMS of dX, dY, dZ). The
/// POS errors are propagated with the images' exposure times, correlated by
/// [`GeorefOptions::pos_correlation_time_s`] (0: independent), and taken as independent of
/// the calibration (see [`georeference_with`] for a calibration checked on its own images).
///
/// # Errors
/// As [`crate::georef::direct_georeference`].
pub fn georeference(
    frame: &LocalTangentFrame,
    calibs: &[SystemCalibration],
    images: &[SystemImage],
    points: &[SurveyedPoint],
    opts: &GeorefOptions,
) -> Result<(GeorefRun, Vec<StatsTable>), GeorefError> {
    georeference_with(frame, calibs, images, points, opts, None)
}

/// [`georeference`] with the cross-covariance of a Method-2 calibration with the POS errors
/// of the images it shares with `images` ([`georef_stochastics`]): the rigorous predicted σ
/// when checking a calibration on its own images.
///
/// # Errors
/// As [`crate::georef::direct_georeference`].
pub fn georeference_with(
    frame: &LocalTangentFrame,
    calibs: &[SystemCalibration],
    images: &[SystemImage],
    points: &[SurveyedPoint],
    opts: &GeorefOptions,
    calibration: Option<&IntegratedResult>,
) -> Result<(GeorefRun, Vec<StatsTable>), GeorefError> {
    let st = georef_stochastics(images, calibration);
    let run = direct_georeference_correlated(
        frame,
        calibs,
        &georef_images(images),
        &georef_checkpoints(points),
        opts,
        Some(&st),
    )?;
    let rows: Vec<CheckpointResidual> = run.residuals.iter().map(|r| r.to_report()).collect();
    let tables = checkpoint_tables(&rows);
    Ok((run, tables))
}

/// The bundle's own checkpoint and control residuals (adjusted − surveyed) as the seed's
/// tables.
#[must_use]
pub fn bundle_point_tables(r: &IntegratedResult) -> Vec<StatsTable> {
    let rows: Vec<CheckpointResidual> = r
        .points
        .iter()
        .filter_map(|p| {
            let s = p.surveyed_map_m?;
            Some(CheckpointResidual {
                label: p.label.to_string(),
                role: if p.role == "control" {
                    ReportRole::Control
                } else {
                    ReportRole::Check
                },
                model: None,
                x_m: s[0],
                y_m: s[1],
                z_m: s[2],
                dx_m: p.position_map_m[0] - s[0],
                dy_m: p.position_map_m[1] - s[1],
                dz_m: p.position_map_m[2] - s[2],
            })
        })
        .collect();
    checkpoint_tables(&rows)
}

/// The result file: one camera as a [`SystemCalibration`] JSON object, several as a
/// [`RigCalibration`].
///
/// # Errors
/// Serialisation errors.
pub fn result_json(calibs: &[SystemCalibration]) -> Result<String, crate::calib::CalibResultError> {
    if calibs.len() == 1 {
        calibs[0].to_json_string()
    } else {
        RigCalibration {
            cameras: calibs.to_vec(),
        }
        .to_json_string()
    }
}

/// What one method produced, for writing.
#[derive(Debug, Clone, Serialize)]
#[serde(tag = "method", content = "result", rename_all = "snake_case")]
pub enum MethodResult {
    /// Method 2.
    Integrated(Box<IntegratedResult>),
    /// Method 1, one result per camera.
    TwoStep(Vec<TwoStepResult>),
}

impl MethodResult {
    /// The calibrations, one per camera.
    #[must_use]
    pub fn calibrations(&self) -> Vec<SystemCalibration> {
        match self {
            Self::Integrated(r) => r.calibrations.clone(),
            Self::TwoStep(v) => v.iter().map(|r| r.calibration.clone()).collect(),
        }
    }

    /// The method's name.
    #[must_use]
    pub fn name(&self) -> &'static str {
        match self {
            Self::Integrated(_) => "integrated",
            Self::TwoStep(_) => "two_step",
        }
    }
}

/// Writes the results of a method into `dir` (atomically; existing files only with
/// `force`): `result.json` (the calibration contract), `details.json` (everything the method
/// returned), `eo.csv` (ω-φ-κ exterior orientations, Integrated only: the adjusted poses),
/// `mount_arcmin.txt` (Applanix form), `tables.{txt,md,csv,json}` of the given tables.
/// Returns the files written.
///
/// # Errors
/// [`OutputError`] naming the file.
pub fn write_method_outputs(
    dir: &Path,
    result: &MethodResult,
    tables: &[StatsTable],
    force: bool,
) -> Result<Vec<PathBuf>, OutputError> {
    let mut written = Vec::new();
    let mut put = |name: &str, text: &str| -> Result<(), OutputError> {
        let p = dir.join(name);
        write_atomic(&p, text.as_bytes(), force)?;
        written.push(p);
        Ok(())
    };
    let calibs = result.calibrations();
    let json = result_json(&calibs).map_err(|e| OutputError::Io {
        path: dir.join("result.json"),
        source: std::io::Error::other(e.to_string()),
    })?;
    put("result.json", &json)?;
    let details = serde_json::to_string_pretty(result).map_err(|e| OutputError::Io {
        path: dir.join("details.json"),
        source: std::io::Error::other(e.to_string()),
    })?;
    put("details.json", &details)?;
    if let MethodResult::Integrated(r) = result {
        let csv = super::output::opk_csv(r.images.iter().map(|i| (i.name.as_str(), &i.pose)));
        put("eo.csv", &csv)?;
    }
    let mut mount = String::new();
    for c in &calibs {
        mount.push_str(&super::output::mount_arcmin_text(c));
    }
    put("mount_arcmin.txt", &mount)?;
    if !tables.is_empty() {
        put("tables.txt", &tables_to_text(tables, 4))?;
        put("tables.md", &tables_to_markdown(tables, 4))?;
        put("tables.csv", &tables_to_csv(tables))?;
        put("tables.json", &tables_to_json(tables))?;
    }
    Ok(written)
}

/// The report of a system calibration ([`crate::report::write_report`]): summary (σ0, RMS,
/// convergence, the boresight and lever arm with σ, warnings), the parameters per camera, the
/// direct-georeferencing residuals of `georef_rows` (the seed's Figures 5 and 6 and its
/// tables), the image residuals of Method 2 over the sensor, and the exposure stations with
/// the IMU positions as the trajectory (the seed's Figures 3 and 10).
#[must_use]
pub fn report_data(
    title: &str,
    images: &[SystemImage],
    result: &MethodResult,
    georef_rows: &[CheckpointResidual],
) -> crate::report::data::ReportData {
    use crate::camera::LensModel;
    use crate::report::data::{
        ExposureStation, ImageResidual, ParameterEstimate, ReportData, SensorSize, Summary,
        SummaryItem, TrajectoryPoint,
    };
    let calibs = result.calibrations();
    let mut summary = Summary::default();
    let mut parameters = Vec::new();
    let mut image_residuals = Vec::new();
    let mut exposures = Vec::new();
    let mut trajectory = Vec::new();
    for c in &calibs {
        let id = c.camera_id.clone().unwrap_or_else(|| "camera".into());
        let sg = c.sigma();
        let th = [
            c.angles.theta_x_rad,
            c.angles.theta_y_rad,
            c.angles.theta_z_rad,
        ];
        for (k, n) in ["Θx", "Θy", "Θz"].iter().enumerate() {
            parameters.push(ParameterEstimate {
                group: Some(format!("boresight {id}")),
                name: (*n).into(),
                value: th[k].to_degrees(),
                sigma: sg.map(|s| s[k].to_degrees()),
                unit: "deg".into(),
                fixed: false,
            });
            summary.items.push(SummaryItem {
                name: format!("{id} boresight {n}"),
                value: match sg {
                    Some(s) => format!("{:.5}° ± {:.5}°", th[k].to_degrees(), s[k].to_degrees()),
                    None => format!("{:.5}°", th[k].to_degrees()),
                },
            });
        }
        for (k, n) in ["x", "y", "z"].iter().enumerate() {
            parameters.push(ParameterEstimate {
                group: Some(format!("lever arm {id}")),
                name: (*n).into(),
                value: c.lever_arm_body_m[k],
                sigma: sg.map(|s| s[3 + k]),
                unit: "m".into(),
                fixed: false,
            });
        }
    }
    let intrinsics: Vec<Vec<crate::calib::ParamEstimate>> = match result {
        MethodResult::Integrated(r) => r.intrinsics.clone(),
        MethodResult::TwoStep(v) => v.iter().map(|r| r.bundle.intrinsics.clone()).collect(),
    };
    for (c, ps) in calibs.iter().zip(&intrinsics) {
        let id = c.camera_id.clone().unwrap_or_else(|| "camera".into());
        let specs = c.camera.lens.param_specs();
        for (p, s) in ps.iter().zip(specs) {
            parameters.push(ParameterEstimate {
                group: Some(format!("camera {id}")),
                name: p.name.into(),
                value: p.value,
                sigma: p.sigma,
                unit: crate::calib::workflow::unit_label(s.unit),
                fixed: p.sigma.is_none(),
            });
        }
    }
    if let MethodResult::Integrated(r) = result {
        summary.sigma0 = Some(r.sigma0);
        summary.rms_reprojection_px = Some(r.rms_reprojection_px);
        summary.converged =
            Some(r.summary.termination == crate::adjust::TerminationType::Convergence);
        summary.iterations = u32::try_from(r.summary.iterations).ok();
        summary.termination = Some(r.summary.message.clone());
        for w in &r.warnings {
            summary.items.push(SummaryItem {
                name: "warning".into(),
                value: w.clone(),
            });
        }
        for (img, res) in images.iter().zip(&r.images) {
            for (label, e) in &res.residuals_px {
                if let Some(q) = img.points.iter().find(|q| q.label == *label) {
                    image_residuals.push(ImageResidual {
                        image: img.name.clone(),
                        x_px: q.x_px,
                        y_px: q.y_px,
                        ex_px: e[0],
                        ey_px: e[1],
                    });
                }
            }
            let c = res.pose.centre_map_m;
            exposures.push(ExposureStation {
                image: img.name.clone(),
                x_m: c.x,
                y_m: c.y,
                z_m: c.z,
                heading_rad: Some(img.pos.heading_rad),
            });
        }
        for e in &r.epochs {
            trajectory.push(TrajectoryPoint {
                t_s: Some(e.time_s),
                x_m: e.position_map_m[0],
                y_m: e.position_map_m[1],
                z_m: e.position_map_m[2],
            });
        }
        summary.n_observations = Some(image_residuals.len() as u64);
    }
    ReportData {
        title: title.into(),
        summary,
        parameters,
        checkpoints: georef_rows.to_vec(),
        sensor: calibs.first().map(|c| SensorSize {
            width_px: c.camera.width_px,
            height_px: c.camera.height_px,
        }),
        image_residuals,
        distortion: Vec::new(),
        correlation: None,
        trajectory,
        exposures,
        rejected: match result {
            MethodResult::Integrated(r) => r
                .rejected
                .iter()
                .map(|x| crate::report::data::RejectedObservation {
                    kind: x.kind.to_string(),
                    image: x.image.clone(),
                    label: Some(x.label.to_string()),
                    w: x.w,
                    redundancy_number: x.redundancy_number,
                    residual_px: x.residual_px,
                })
                .collect(),
            MethodResult::TwoStep(_) => Vec::new(),
        },
    }
}
