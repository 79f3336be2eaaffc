//! From a validated [`Project`] to the inputs of the system calibration: the trajectory
//! (SBET + SMRMSG or CSV), the exposure times (event CSV or EXIF), the image measurements
//! (detected on the fly, or read from a detection output file in the contract of
//! `docs/detection-output.md`), the control and checkpoints, the cameras and the options.
//!
//! Matching: an image's exposure event is found by its file name (the event file's image
//! column compared with the image's file name, then with its name without extension). A coded
//! detection observes the control-file target whose label is its id; an uncoded dot observes
//! one when it carries a label. Images detected here have their uncoded dots labelled from the
//! control file when it is a local cage with uncoded targets ([`crate::detect::label`]:
//! resection from the coded targets through the camera's initial model); a detection file
//! brings its own labels (`boresight detect --cage`).
//!
//! Strips (for per-strip GNSS offsets) are found from the exposure sequence of each camera:
//! a new strip starts after a gap of more than [`STRIP_GAP_S`] or a heading change of more
//! than [`STRIP_TURN_DEG`] between consecutive exposures.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use nalgebra::Vector3;

use super::{
    ImagePoint, PointRole, PosObservation, SurveyedPoint, SystemCamera, SystemError, SystemImage,
    SystemOptions,
};
use crate::adjust::Loss;
use crate::cage::read_cage;
use crate::detect::batch::{detect_files, BatchOptions, DetectionOutput, ImageDetections};
use crate::detect::{CodeBook, DetectOptions, DetectionKind};
use crate::geom::projection::CoordinateConverter;
use crate::geom::{Geodetic, LocalTangentFrame};
use crate::georef::PoseSigma;
use crate::pos::csv::{read_csv_trajectory, CsvPosition};
use crate::pos::events::{event_from_exif_in_week, read_event_csv, ExposureEvent};
use crate::pos::sbet::read_sbet;
use crate::pos::smrmsg::{read_smrmsg, SigmaTrack};
use crate::pos::{CsvFormat, Trajectory};
use crate::project::{
    ControlCoordinates, ExposureSource, ImageSource, LabelSet, Project, RobustLoss,
    TrajectorySource,
};

/// A gap between exposures that starts a new strip, s.
pub const STRIP_GAP_S: f64 = 10.0;
/// A heading change between exposures that starts a new strip, degrees.
pub const STRIP_TURN_DEG: f64 = 20.0;

/// POS σ used when the trajectory has none (no SMRMSG file, no σ columns): 5 cm, 0.005°,
/// 0.02°; a warning says so.
pub const DEFAULT_POS_SIGMA: PoseSigma = PoseSigma {
    north_m: 0.05,
    east_m: 0.05,
    down_m: 0.05,
    roll_rad: 8.726_646_259_971_648e-5,
    pitch_rad: 8.726_646_259_971_648e-5,
    heading_rad: 3.490_658_503_988_659e-4,
};

/// Everything [`super::integrated`] and [`super::two_step`] need, read from a project.
#[derive(Debug, Clone)]
pub struct PreparedProject {
    /// The mapping frame (ENU at the project origin).
    pub frame: LocalTangentFrame,
    /// The cameras.
    pub cameras: Vec<SystemCamera>,
    /// The images with POS and measurements.
    pub images: Vec<SystemImage>,
    /// Control and checkpoints in the map frame.
    pub points: Vec<SurveyedPoint>,
    /// Adjustment options.
    pub options: SystemOptions,
    /// The detection output of each camera (images detected now, or the file read).
    pub detections: Vec<DetectionOutput>,
    /// Images not used, with the reason.
    pub skipped: Vec<(String, String)>,
    /// Warnings in words.
    pub warnings: Vec<String>,
    /// Uncoded dots labelled from the control cage in the detected images, per camera (in
    /// [`PreparedProject::cameras`] order; 0 where the control is not a local cage with
    /// uncoded targets or the measurements were read from a file).
    pub uncoded_labelled: Vec<usize>,
}

fn err(what: impl Into<String>, reason: impl Into<String>) -> SystemError {
    SystemError::Input {
        what: what.into(),
        reason: reason.into(),
    }
}

fn file_name(p: &str) -> String {
    Path::new(p)
        .file_name()
        .map_or_else(|| p.to_string(), |n| n.to_string_lossy().into_owned())
}

fn stem(p: &str) -> String {
    Path::new(p)
        .file_stem()
        .map_or_else(|| p.to_string(), |n| n.to_string_lossy().into_owned())
}

/// Reads the trajectory of the project.
fn trajectory(p: &Project, frame: &LocalTangentFrame) -> Result<Trajectory, SystemError> {
    let pos = p.pos.as_ref().ok_or_else(|| {
        err(
            p.path.display().to_string(),
            "[pos] is needed for a boresight calibration",
        )
    })?;
    let pe = |e: crate::pos::PosError| err("trajectory", e.to_string());
    Ok(match &pos.trajectory {
        TrajectorySource::Sbet { sbet, smrmsg } => {
            let name = sbet.display().to_string();
            let t = Trajectory::from_sbet(&read_sbet(sbet).map_err(pe)?, &name).map_err(pe)?;
            match smrmsg {
                Some(s) => {
                    let sn = s.display().to_string();
                    t.with_sigma(SigmaTrack::new(read_smrmsg(s).map_err(pe)?, &sn).map_err(pe)?)
                }
                None => t,
            }
        }
        TrajectorySource::Csv {
            path,
            format,
            columns,
        } => {
            let csv = read_csv_trajectory(path, format, columns).map_err(pe)?;
            let conv = pos
                .reference
                .converter()
                .map_err(|e| err("[pos.trajectory]", e.to_string()))?;
            let grid = pos.grid_heading;
            let has_crs = pos.reference.crs.is_some();
            if !has_crs
                && matches!(
                    columns.position,
                    crate::pos::CsvPositionColumns::Projected { .. }
                )
            {
                return Err(err(
                    "[pos.trajectory] utm_zone",
                    "easting/northing columns need the map projection: `utm_zone` (e.g. \"33N\") or `crs`",
                ));
            }
            csv.to_trajectory_converted(|p| match p {
                CsvPosition::Geodetic(g) => {
                    // Latitude/longitude as read; the height through the height reference.
                    let n = conv.undulation_m(g).map_err(|e| e.to_string())?;
                    Ok((Geodetic::new(g.lat_rad, g.lon_rad, g.h_m + n), 0.0))
                }
                CsvPosition::Projected {
                    easting_m,
                    northing_m,
                    height_m,
                } => {
                    let g = conv
                        .geodetic(*easting_m, *northing_m, *height_m)
                        .map_err(|e| e.to_string())?;
                    let gamma = if grid {
                        conv.convergence_rad(&g).map_err(|e| e.to_string())?
                    } else {
                        0.0
                    };
                    Ok((g, gamma))
                }
                CsvPosition::Local { enu_m } => {
                    Ok((frame.geodetic_from_enu(&Vector3::from(*enu_m)), 0.0))
                }
            })
            .map_err(pe)?
        }
    })
}

/// The exposure events (image name → time) of the project for the given image paths.
fn events(p: &Project, images: &[PathBuf]) -> Result<Vec<ExposureEvent>, SystemError> {
    let Some(pos) = p.pos.as_ref() else {
        return Ok(Vec::new());
    };
    let pe = |e: crate::pos::PosError| err("exposure times", e.to_string());
    match &pos.exposure {
        ExposureSource::Events {
            path,
            columns,
            clock_offset_s,
        } => read_event_csv(path, &CsvFormat::default(), columns, *clock_offset_s).map_err(pe),
        ExposureSource::Exif { clock } => {
            let week = pos.gps_week.ok_or_else(|| {
                err(
                    "[pos] gps_week",
                    "EXIF exposure times need the GPS week of the trajectory",
                )
            })?;
            images
                .iter()
                .map(|i| event_from_exif_in_week(i, clock, 0.0, week).map_err(pe))
                .collect()
        }
    }
}

/// d(roll, pitch, heading)/dt at `t` by central differences over ±20 ms (inside the span).
fn attitude_rate(tr: &Trajectory, t: f64, name: &str) -> Vector3<f64> {
    let (a, b) = tr.time_span_s();
    let h = 0.02;
    let (t0, t1) = ((t - h).max(a), (t + h).min(b));
    match (tr.sample_at(t0, name), tr.sample_at(t1, name)) {
        (Ok(s0), Ok(s1)) if t1 > t0 => {
            Vector3::new(
                crate::geom::wrap_pi(s1.roll_rad - s0.roll_rad),
                s1.pitch_rad - s0.pitch_rad,
                crate::geom::wrap_pi(s1.heading_rad - s0.heading_rad),
            ) / (t1 - t0)
        }
        _ => Vector3::zeros(),
    }
}

/// A control point of a file with coordinates `kind` in the mapping frame: local as is;
/// geodetic (latitude, longitude in degrees, height) and projected (easting, northing,
/// height) through `conv` (inverse projection, h = H + N) then geodetic → ECEF → ENU; ECEF
/// through ENU.
///
/// # Errors
/// [`crate::geom::projection::ProjectionError`] from PROJ.
pub fn control_in_map(
    frame: &LocalTangentFrame,
    kind: ControlCoordinates,
    conv: &CoordinateConverter,
    x: &Vector3<f64>,
) -> Result<Vector3<f64>, crate::geom::projection::ProjectionError> {
    Ok(match kind {
        ControlCoordinates::Local => *x,
        ControlCoordinates::Ecef => frame.enu_from_ecef(x),
        ControlCoordinates::Geodetic | ControlCoordinates::Projected => {
            frame.enu_from_geodetic(&conv.geodetic(x.x, x.y, x.z)?)
        }
    })
}

/// Labels the uncoded dots of every detected image from the cage (`detect::label`:
/// resection from the image's coded targets through the camera's initial model, prediction
/// of the uncoded targets, a label only where exactly one dot and one target match). An
/// image that cannot be labelled keeps its coded targets only; a warning says which and why.
/// Returns the number of dots labelled.
fn label_detected_uncoded(
    det: &mut DetectionOutput,
    cage: &crate::cage::Cage,
    camera: &crate::camera::Camera,
    camera_id: &str,
    warnings: &mut Vec<String>,
) -> usize {
    use rayon::prelude::*;
    let opts = crate::detect::label::LabelOptions::default();
    let results: Vec<Result<usize, String>> = det
        .images
        .par_iter_mut()
        .filter(|im| im.error.is_none())
        .map(|im| {
            let w = im.width.unwrap_or(camera.width_px);
            let h = im.height.unwrap_or(camera.height_px);
            match crate::detect::label::label_uncoded(
                &mut im.targets,
                cage,
                &camera.lens,
                w,
                h,
                &opts,
            ) {
                Ok(rep) => {
                    let n = rep.labelled;
                    im.labelling = Some(rep);
                    Ok(n)
                }
                Err(e) => Err(format!("{}: uncoded dots not labelled: {e}", im.path)),
            }
        })
        .collect();
    let mut total = 0;
    for r in results {
        match r {
            Ok(n) => total += n,
            Err(e) => warnings.push(format!("camera {camera_id}: {e}")),
        }
    }
    total
}

fn loss_of(l: RobustLoss) -> Option<Loss> {
    match l {
        RobustLoss::None => None,
        RobustLoss::Huber { scale } => Some(Loss::Huber { a: scale }),
        RobustLoss::Cauchy { scale } => Some(Loss::Cauchy { a: scale }),
    }
}

/// Reads everything a project names and builds the system calibration's inputs. Images are
/// detected in parallel (`progress(done, total)` after each); a failed image is skipped and
/// listed, not fatal.
///
/// # Errors
/// [`SystemError::Input`] naming the file or field: no `[pos]`, unreadable trajectory,
/// events or control file, an image without exposure event or outside the trajectory, no
/// usable image.
pub fn prepare_project(
    p: &Project,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<PreparedProject, SystemError> {
    let frame = LocalTangentFrame::new(p.origin);
    let tr = trajectory(p, &frame)?;
    let mut warnings = Vec::new();
    if tr.sigma().is_none() {
        warnings.push(format!(
            "the trajectory has no σ (no SMRMSG file or σ columns): using {} m position and {:.4}°/{:.4}° roll-pitch/heading σ",
            DEFAULT_POS_SIGMA.north_m,
            DEFAULT_POS_SIGMA.roll_rad.to_degrees(),
            DEFAULT_POS_SIGMA.heading_rad.to_degrees()
        ));
    }
    // Control.
    let mut points = Vec::new();
    // The cage that labels the uncoded dots of detected images: the control file, when its
    // coordinates are local (a calibration cage or test field) and it has uncoded targets.
    let mut label_cage = None;
    if let Some(c) = &p.control {
        let cage = read_cage(&c.file).map_err(|e| err("control", e.to_string()))?;
        if c.coordinates == ControlCoordinates::Local
            && cage
                .targets
                .iter()
                .any(|t| t.kind == crate::cage::TargetKind::Uncoded)
        {
            label_cage = Some(cage.clone());
        }
        let conv = c
            .reference
            .converter()
            .map_err(|e| err("[control]", e.to_string()))?;
        for t in &cage.targets {
            let label = u64::from(t.label);
            let map = control_in_map(&frame, c.coordinates, &conv, &t.xyz_m).map_err(|e| {
                err(
                    format!("control file {} target {label}", c.file.display()),
                    e.to_string(),
                )
            })?;
            let is_control = c.control.contains(label)
                && !(matches!(c.checkpoints, LabelSet::Ranges(_)) && c.checkpoints.contains(label));
            let is_check = match &c.checkpoints {
                LabelSet::AllOthers => !is_control,
                s => s.contains(label),
            };
            let role = if is_control {
                PointRole::Control {
                    sigma_m: [t.sigma_m.x, t.sigma_m.y, t.sigma_m.z],
                }
            } else if is_check {
                PointRole::Check
            } else {
                continue;
            };
            points.push(SurveyedPoint {
                label,
                position_map_m: map,
                role,
            });
        }
    }
    // Cameras and measurements.
    let mut cameras = Vec::new();
    let mut images = Vec::new();
    let mut detections = Vec::new();
    let mut skipped = Vec::new();
    let mut uncoded_labelled = Vec::new();
    for (ci, cam) in p.cameras.iter().enumerate() {
        // Each camera's own mount (`[mount]` with its `[camera.mount]` over it).
        let m = &cam.mount;
        cameras.push(SystemCamera {
            id: cam.id.clone(),
            initial: cam.initial.clone(),
            fixed_params: cam.fixed.clone(),
            mount: m.c_from_cam,
            boresight: m.boresight(),
            lever_arm_body_m: m.lever_arm_m,
            free_boresight: m.free.boresight,
            free_lever_arm: m.free.lever_arm,
            boresight_prior_sigma_rad: m
                .free
                .boresight
                .iter()
                .any(|&f| f)
                .then_some(m.boresight_sigma_rad),
            lever_arm_prior_sigma_m: m
                .free
                .lever_arm
                .iter()
                .any(|&f| f)
                .then_some(m.lever_arm_sigma_m),
        });
        let (mut det, paths): (DetectionOutput, Vec<PathBuf>) = match &cam.source {
            ImageSource::Images(list) => {
                let coded = DetectOptions {
                    codebook: Some(CodeBook::from_family(cam.family)),
                    ..DetectOptions::default()
                };
                let opts = BatchOptions {
                    coded: Some(coded),
                    chessboard: None,
                    ..BatchOptions::default()
                };
                let done = std::sync::atomic::AtomicUsize::new(0);
                let n = list.len();
                let out = detect_files(list, &opts, &|_: &ImageDetections| {
                    let k = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
                    progress(k, n);
                });
                (out, list.clone())
            }
            ImageSource::Observations(path) => {
                let out =
                    DetectionOutput::read(path).map_err(|e| err("observations", e.to_string()))?;
                let paths = out.images.iter().map(|i| PathBuf::from(&i.path)).collect();
                (out, paths)
            }
        };
        uncoded_labelled.push(match (&cam.source, &label_cage) {
            (ImageSource::Images(_), Some(cage)) => {
                label_detected_uncoded(&mut det, cage, &cam.initial, &cam.id, &mut warnings)
            }
            _ => 0,
        });
        let evs = events(p, &paths)?;
        let by_name: BTreeMap<String, f64> = evs
            .iter()
            .map(|e| (file_name(&e.image), e.time_s))
            .collect();
        let by_stem: BTreeMap<String, f64> =
            evs.iter().map(|e| (stem(&e.image), e.time_s)).collect();
        let mut cam_images = Vec::new();
        for im in &det.images {
            if let Some(e) = &im.error {
                skipped.push((im.path.clone(), format!("detection failed: {e}")));
                continue;
            }
            let Some(&t) = by_name
                .get(&file_name(&im.path))
                .or_else(|| by_stem.get(&stem(&im.path)))
            else {
                return Err(err(
                    format!("image {}", im.path),
                    "no exposure time (not in the event file)",
                ));
            };
            let name = file_name(&im.path);
            let s = tr
                .sample_at(t, &name)
                .map_err(|e| err(format!("image {}", im.path), e.to_string()))?;
            let sg = s.sigma.map_or(DEFAULT_POS_SIGMA, |q| PoseSigma {
                north_m: q.north_m,
                east_m: q.east_m,
                down_m: q.down_m,
                roll_rad: q.roll_rad,
                pitch_rad: q.pitch_rad,
                heading_rad: q.heading_rad,
            });
            let mut seen: BTreeMap<u32, usize> = BTreeMap::new();
            for d in &im.targets {
                if let (Some(id), DetectionKind::Coded) = (d.id, d.kind) {
                    *seen.entry(id).or_default() += 1;
                }
            }
            let pts: Vec<ImagePoint> = im
                .targets
                .iter()
                .filter_map(|d| {
                    // A coded target observes the control target whose label is its id; an
                    // uncoded dot observes one only when it was labelled from the cage
                    // (`detect::label`, here or by `boresight detect --cage`).
                    let id = d.id?;
                    // A coded id read twice in one image is ambiguous: drop it.
                    let unique = match d.kind {
                        DetectionKind::Coded => seen.get(&id) == Some(&1),
                        DetectionKind::Uncoded => !seen.contains_key(&id),
                        _ => false,
                    };
                    (unique && d.sigma_px.is_finite() && d.sigma_px > 0.0).then_some(ImagePoint {
                        label: u64::from(id),
                        x_px: d.x,
                        y_px: d.y,
                        sigma_px: d.sigma_px,
                    })
                })
                .collect();
            if pts.is_empty() {
                skipped.push((im.path.clone(), "no coded target".into()));
                continue;
            }
            cam_images.push(SystemImage {
                name,
                camera: ci,
                pos: PosObservation {
                    time_s: t,
                    geodetic: s.geodetic,
                    roll_rad: s.roll_rad,
                    pitch_rad: s.pitch_rad,
                    heading_rad: s.heading_rad,
                    sigma: sg,
                    velocity_enu_m_s: s.velocity_enu_m_s,
                    attitude_rate_rad_s: attitude_rate(&tr, t, &im.path),
                    strip: None,
                },
                points: pts,
            });
        }
        // Strips from the exposure sequence.
        cam_images.sort_by(|a, b| a.pos.time_s.total_cmp(&b.pos.time_s));
        let mut strip = 0usize;
        for k in 0..cam_images.len() {
            if k > 0 {
                let (a, b) = (&cam_images[k - 1].pos, &cam_images[k].pos);
                let turn = crate::geom::wrap_pi(b.heading_rad - a.heading_rad).abs();
                if b.time_s - a.time_s > STRIP_GAP_S || turn > STRIP_TURN_DEG.to_radians() {
                    strip += 1;
                }
            }
            cam_images[k].pos.strip = Some(format!("{} strip {}", cam.id, strip + 1));
        }
        images.extend(cam_images);
        detections.push(det);
    }
    if images.is_empty() {
        return Err(err(p.path.display().to_string(), "no usable image"));
    }
    let a = &p.adjustment;
    let options = SystemOptions {
        loss: loss_of(a.robust_loss),
        strip_offsets: a.gnss_strip_offsets,
        latency_s: a.time_latency_s,
        latency_free: a.time_latency_free,
        pos_correlation_time_s: a.pos_correlation_time_s,
        data_snooping: a.data_snooping.then_some(3.29),
        solver: crate::adjust::SolverOptions {
            max_iterations: a.max_iterations as usize,
            ..SystemOptions::default().solver
        },
        ..SystemOptions::default()
    };
    Ok(PreparedProject {
        frame,
        cameras,
        images,
        points,
        options,
        detections,
        skipped,
        warnings,
        uncoded_labelled,
    })
}
