//! Method 2: the integrated system bundle (see the [module documentation](super)).

use std::collections::{BTreeMap, BTreeSet, HashMap};

use nalgebra::{Matrix3, Matrix6, Point2, Vector3};
use serde::Serialize;

use super::residuals::{EpochObs, PosChain, PosSlots, SystemReprojection};
use super::{
    Correlation, ImagePoint, PointRole, SurveyedPoint, SystemCamera, SystemError, SystemImage,
    SystemOptions,
};
use crate::adjust::{
    data_snooping, solve, statistics, AdjustError, BlockId, Problem, Sigma, SnoopingOptions,
    Statistics, StatisticsOptions, Summary,
};
use crate::calib::result::{CalibrationMethod, SystemCalibration};
use crate::calib::ParamEstimate;
use crate::calib::RejectedObservation;
use crate::camera::{Camera, LensModel, ParamGroup};
use crate::geom::{body_from_cam, ned_from_body_rph, BoresightAngles, LocalTangentFrame};
use crate::georef::{intersect, CameraPose, IntersectOptions, Ray};

/// The adjusted IMU pose of one exposure epoch and its POS residuals.
#[derive(Debug, Clone, Serialize)]
pub struct EpochResult {
    /// Exposure time, s.
    pub time_s: f64,
    /// Adjusted roll, pitch, heading, rad.
    pub rph_rad: [f64; 3],
    /// Adjusted IMU position, map frame, m.
    pub position_map_m: [f64; 3],
    /// Estimated − observed roll, pitch, heading (rad) and north, east, down (m), before the
    /// latency and strip offsets are applied to the observation.
    pub pos_residual: [f64; 6],
    /// The POS residual divided by the POS σ.
    pub pos_residual_normalised: [f64; 6],
    /// Per camera, `Cov(ψ̂ − ψ, δ)`: the a-posteriori cross-covariance of the camera's mount
    /// estimate ψ = (Θx, Θy, Θz (rad), lever x, y, z (m)) with this epoch's POS error
    /// δ = observed − true (north, east, down (m, NED at the vehicle), roll, pitch, heading
    /// (rad)); for a least-squares estimate it is `σ0²·Q_ψθ·Aᵀ` with `A = ∂(POS model)/∂θ`
    /// (whatever the POS time correlation, when the weights are its inverse covariance).
    /// Direct georeferencing on the calibration's own images needs it
    /// ([`crate::georef::ImageStochastics`]). Not serialised.
    #[serde(skip)]
    pub mount_pos_cross_covariance: Vec<Matrix6<f64>>,
}

/// The outcome for one image.
#[derive(Debug, Clone, Serialize)]
pub struct ImageResult {
    /// Image name.
    pub name: String,
    /// Camera index.
    pub camera: usize,
    /// Epoch index into [`IntegratedResult::epochs`].
    pub epoch: usize,
    /// Adjusted exterior orientation (map frame), with the 6×6 covariance of (δc, δθ) when
    /// known.
    pub pose: CameraPose,
    /// Image residuals, projected − observed, px, per measured label.
    pub residuals_px: Vec<(u64, [f64; 2])>,
    /// sqrt(Σ|e|²/n), px.
    pub rms_px: f64,
}

/// One adjusted object point.
#[derive(Debug, Clone, Serialize)]
pub struct PointResult {
    /// Label.
    pub label: u64,
    /// Adjusted position, map frame, m.
    pub position_map_m: [f64; 3],
    /// σ east, north, up, m (a-posteriori; 0 for fixed control).
    pub sigma_m: [f64; 3],
    /// `control`, `check` or `tie`.
    pub role: &'static str,
    /// The survey, when the point is surveyed.
    pub surveyed_map_m: Option<[f64; 3]>,
    /// Images it was measured in.
    pub rays: usize,
}

/// Result of [`integrated`].
#[derive(Debug, Clone, Serialize)]
pub struct IntegratedResult {
    /// One calibration per camera (method `integrated`), with the 6×6 covariance of
    /// (Θx, Θy, Θz, lever x, y, z).
    pub calibrations: Vec<SystemCalibration>,
    /// Intrinsics with σ, per camera.
    pub intrinsics: Vec<Vec<ParamEstimate>>,
    /// σ predicted from the design before the adjustment (a-priori σ, initial geometry) of
    /// Θx, Θy, Θz (rad) and the lever arm (m), per camera; `None` if singular then.
    pub predicted_sigma: Vec<Option<[f64; 6]>>,
    /// Correlations of each camera's mount parameters (Θ, lever) with its intrinsics and
    /// with each other: `(a, b, ρ)` for every pair, for the report.
    pub mount_correlations: Vec<Correlation>,
    /// Every correlation above the threshold among the non-point parameters.
    pub high_correlations: Vec<Correlation>,
    /// Warnings in words (weak geometry, high correlations).
    pub warnings: Vec<String>,
    /// Per-strip GNSS offsets (strip, E/N/U offset m, σ m).
    pub strip_offsets: Vec<(String, [f64; 3], [f64; 3])>,
    /// Estimated latency and σ, s, when estimated.
    pub latency_s: Option<(f64, f64)>,
    /// When the POS position residuals were systematic and the latency was not estimated:
    /// the adjustment repeated with the latency free (see [`integrated`]); `None` otherwise.
    pub time_offset_check: Option<TimeOffsetCheck>,
    /// Epochs in time order.
    pub epochs: Vec<EpochResult>,
    /// Images, in input order.
    pub images: Vec<ImageResult>,
    /// Object points by label.
    pub points: Vec<PointResult>,
    /// Labels dropped: not control and seen in fewer than two images, from centres less
    /// than 1° apart (as seen from the point), or not intersectable.
    pub dropped_points: Vec<u64>,
    /// `rms_reprojection_px` = sqrt(Σ|e|²/N_points), px.
    pub rms_reprojection_px: f64,
    /// A-posteriori σ0 (unitless).
    pub sigma0: f64,
    /// Whether σ0 passes the two-sided χ² test at 5 %.
    pub chi2_passed: bool,
    /// Redundancy.
    pub redundancy: usize,
    /// Image observations rejected by data snooping ([`SystemOptions::data_snooping`]), in
    /// rejection order; left out of `images[].residuals_px` and the RMS.
    pub rejected: Vec<RejectedObservation>,
    /// Solver summary.
    pub summary: Summary,
}

fn input_err(what: impl Into<String>, reason: impl Into<String>) -> SystemError {
    SystemError::Input {
        what: what.into(),
        reason: reason.into(),
    }
}

pub(crate) fn check_inputs(
    cameras: &[SystemCamera],
    images: &[SystemImage],
    points: &[SurveyedPoint],
) -> Result<(), SystemError> {
    if cameras.is_empty() {
        return Err(input_err("cameras", "no camera"));
    }
    if images.is_empty() {
        return Err(input_err("images", "no image"));
    }
    for img in images {
        let what = || format!("image {}", img.name);
        if img.camera >= cameras.len() {
            return Err(input_err(
                what(),
                format!("camera {} of {}", img.camera, cameras.len()),
            ));
        }
        let p = &img.pos;
        let s = &p.sigma;
        let nums = [
            p.time_s,
            p.geodetic.lat_rad,
            p.geodetic.lon_rad,
            p.geodetic.h_m,
            p.roll_rad,
            p.pitch_rad,
            p.heading_rad,
            p.velocity_enu_m_s.x,
            p.velocity_enu_m_s.y,
            p.velocity_enu_m_s.z,
            p.attitude_rate_rad_s.x,
            p.attitude_rate_rad_s.y,
            p.attitude_rate_rad_s.z,
        ];
        if nums.iter().any(|v| !v.is_finite()) {
            return Err(input_err(what(), "a POS value is not finite"));
        }
        let sig = [
            s.north_m,
            s.east_m,
            s.down_m,
            s.roll_rad,
            s.pitch_rad,
            s.heading_rad,
        ];
        if sig.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
            return Err(input_err(
                what(),
                format!("POS σ must be finite and positive, got {sig:?}"),
            ));
        }
        let mut seen = BTreeSet::new();
        for q in &img.points {
            if !(q.x_px.is_finite() && q.y_px.is_finite()) {
                return Err(input_err(
                    what(),
                    format!("point {}: pixel not finite", q.label),
                ));
            }
            if !(q.sigma_px.is_finite() && q.sigma_px > 0.0) {
                return Err(input_err(
                    what(),
                    format!("point {}: sigma_px {} not positive", q.label, q.sigma_px),
                ));
            }
            if !seen.insert(q.label) {
                return Err(input_err(
                    what(),
                    format!("point {} measured twice", q.label),
                ));
            }
        }
    }
    let mut seen = BTreeSet::new();
    for p in points {
        if p.position_map_m.iter().any(|v| !v.is_finite()) {
            return Err(input_err(
                format!("point {}", p.label),
                "position not finite",
            ));
        }
        if let PointRole::Control { sigma_m } = p.role {
            if sigma_m.iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
                return Err(input_err(
                    format!("point {}", p.label),
                    "control σ must be finite and ≥ 0",
                ));
            }
        }
        if !seen.insert(p.label) {
            return Err(input_err(format!("point {}", p.label), "listed twice"));
        }
    }
    for c in cameras {
        let specs = c.initial.lens.param_specs();
        for n in &c.fixed_params {
            if !specs.iter().any(|s| s.name == n) {
                return Err(input_err(
                    format!("camera {}", c.id),
                    format!(
                        "unknown parameter {n:?} for {} (known: {})",
                        c.initial.lens.model_name(),
                        specs.iter().map(|s| s.name).collect::<Vec<_>>().join(", ")
                    ),
                ));
            }
        }
    }
    Ok(())
}

/// The exposure epochs: images with the same time and POS share one.
fn epochs_of(images: &[SystemImage]) -> (Vec<usize>, Vec<usize>) {
    // Returns (epoch index per image, representative image per epoch, epochs time-sorted).
    let mut order: Vec<usize> = (0..images.len()).collect();
    order.sort_by(|&a, &b| images[a].pos.time_s.total_cmp(&images[b].pos.time_s));
    let mut epoch_of = vec![0; images.len()];
    let mut reps: Vec<usize> = Vec::new();
    for &i in &order {
        let p = &images[i].pos;
        let same = reps.last().is_some_and(|&r| {
            let q = &images[r].pos;
            (q.time_s - p.time_s).abs() < 1e-6
                && q.geodetic == p.geodetic
                && q.roll_rad == p.roll_rad
                && q.pitch_rad == p.pitch_rad
                && q.heading_rad == p.heading_rad
        });
        if !same {
            reps.push(i);
        }
        epoch_of[i] = reps.len() - 1;
    }
    (epoch_of, reps)
}

fn map_from_body_of(frame: &LocalTangentFrame, p: &super::PosObservation) -> Matrix3<f64> {
    frame.map_from_body(&p.geodetic, p.roll_rad, p.pitch_rad, p.heading_rad)
}

/// The camera pose of an image from an IMU pose block and mount values.
fn camera_pose(
    a: &Matrix3<f64>,
    imu: &[f64],
    body_from_cam: &Matrix3<f64>,
    lever: &Vector3<f64>,
) -> CameraPose {
    let map_from_body = a * ned_from_body_rph(imu[0], imu[1], imu[2]);
    let centre = Vector3::new(imu[3], imu[4], imu[5]) + map_from_body * lever;
    CameraPose::from_map_from_cam(&(map_from_body * body_from_cam), &centre)
}

/// Smallest angle at a free point between the directions to two of its camera centres.
const MIN_BASELINE_ANGLE_RAD: f64 = 0.017_453_292_519_943_295; // 1°

/// The largest angle at `x` between the directions to two of the `centres`.
fn max_baseline_angle<'a>(
    x: &Vector3<f64>,
    centres: impl Iterator<Item = &'a Vector3<f64>>,
) -> f64 {
    let d: Vec<Vector3<f64>> = centres
        .filter_map(|c| (c - x).try_normalize(1e-12))
        .collect();
    let mut best: f64 = 0.0;
    for i in 0..d.len() {
        for j in i + 1..d.len() {
            best = best.max(d[i].dot(&d[j]).clamp(-1.0, 1.0).acos());
        }
    }
    best
}

const MOUNT_NAMES: [&str; 6] = [
    "theta_x", "theta_y", "theta_z", "lever_x", "lever_y", "lever_z",
];

/// Method 2: the integrated system bundle adjustment. See the [module
/// documentation](super) for the unknowns, frames and conventions.
///
/// `frame` is the mapping frame (the project's ENU tangent plane) in which `points` are
/// given. Points measured in the images but not in `points` are tie points (unknown);
/// a label seen in fewer than two images that is not control is dropped and listed.
///
/// # Errors
/// [`SystemError::Input`] naming the image, point or camera for bad input;
/// [`SystemError::Degenerate`] when the geometry cannot determine the free parameters (e.g.
/// strip offsets without control, a latency with a vehicle at rest);
/// [`SystemError::Adjust`] for solver failures.
///
/// # The exposure-time offset check
/// When the latency is not estimated and either the POS position residuals are systematic
/// (see [`IntegratedResult::warnings`]) or a free lever arm comes out implausibly long
/// (over 5 m, and over 1 m from its initial value: at constant speed an exposure-time offset
/// `dt` shifts every camera by `v·dt` along the body x axis, which a free lever arm takes up
/// exactly, leaving clean residuals), the adjustment is repeated once with the latency free
/// (and such a lever arm held at its initial value), and its estimate, σ and σ0 are reported
/// in [`IntegratedResult::time_offset_check`] and in a warning. The residuals themselves understate an offset: the epochs of images that the
/// control does not hold follow the shifted POS (the more so with a time-correlated POS
/// weighting, where a shift that is constant along a strip is cheap), so a regression of the
/// residuals on the velocity sees only part of it (−0.7 s for a true −1 s on the airborne
/// test flight); the latency, one unknown common to all epochs, does not have that bias.
pub fn integrated(
    frame: &LocalTangentFrame,
    cameras: &[SystemCamera],
    images: &[SystemImage],
    points: &[SurveyedPoint],
    options: &SystemOptions,
) -> Result<IntegratedResult, SystemError> {
    let mut r = integrated_once(frame, cameras, images, points, options)?;
    if options.latency_free {
        return Ok(r);
    }
    let position_fault = r
        .warnings
        .iter()
        .position(|w| w.starts_with(POSITION_FAULT_PREFIX));
    // A free lever arm absorbs an exposure-time offset at constant speed exactly (the shift
    // v·dt is constant in body axes: along x for a vehicle moving forward): the residuals
    // then look clean, but the lever arm comes out implausibly long.
    let long_levers: Vec<usize> = cameras
        .iter()
        .zip(&r.calibrations)
        .enumerate()
        .filter(|(_, (c, cal))| {
            c.free_lever_arm.iter().any(|&f| f)
                && cal.lever_arm_body_m.norm() > LEVER_ARM_IMPLAUSIBLE_M
                && (cal.lever_arm_body_m - c.lever_arm_body_m).norm() > LEVER_ARM_MOVE_M
        })
        .map(|(k, _)| k)
        .collect();
    for &k in &long_levers {
        let (cam, cal) = (&cameras[k], &r.calibrations[k]);
        let a = cal.lever_arm_body_m;
        let d = a - cam.lever_arm_body_m;
        r.warnings.push(format!(
            "camera {}: the estimated lever arm ({:.3}, {:.3}, {:.3}) m is {:.3} m from its initial value and implausibly long: an exposure-time offset at constant speed shifts the camera by speed × offset along the track, which a free lever arm takes up (along body x for a vehicle moving forward); the adjustment with this lever arm held at its initial value and the latency free is reported below",
            cam.id, a.x, a.y, a.z, d.norm()
        ));
    }
    if position_fault.is_some() || !long_levers.is_empty() {
        let mut held = cameras.to_vec();
        for &k in &long_levers {
            held[k].free_lever_arm = [false; 3];
        }
        let o = SystemOptions {
            latency_free: true,
            ..options.clone()
        };
        // A latency that cannot be estimated (a vehicle at rest) leaves the warning as it is.
        if let Ok(with) = integrated_once(frame, &held, images, points, &o) {
            if let Some((dt, sigma)) = with.latency_s {
                let check = TimeOffsetCheck {
                    latency_s: dt,
                    sigma_s: sigma,
                    sigma0_without: r.sigma0,
                    sigma0_with: with.sigma0,
                    explains: dt.abs() > 3.0 * sigma
                        && (with.sigma0 < 0.5 * r.sigma0 || !long_levers.is_empty()),
                };
                let text = if check.explains {
                    format!(
                        "; estimating an exposure-time latency explains it (σ0 {:.3} without, {:.3} with it): an exposure-time offset of about {dt:+.3} s ± {sigma:.3} s (true exposure = stamp {dt:+.3} s); estimate it (`time_latency_free = true` in the project's `[adjustment]`) or correct the event times",
                        check.sigma0_without, check.sigma0_with
                    )
                } else {
                    format!(
                        "; an exposure-time latency does not explain it (estimated {dt:+.3} ± {sigma:.3} s, σ0 {:.3} without, {:.3} with it)",
                        check.sigma0_without, check.sigma0_with
                    )
                };
                match position_fault {
                    Some(k) => {
                        let w = &mut r.warnings[k];
                        if let Some(cut) = w.find(REGRESSION_MARK) {
                            w.truncate(cut);
                        }
                        w.push_str(&text);
                    }
                    None => r.warnings.push(format!(
                        "with the lever arm held at its initial value{}",
                        text.replacen(';', ":", 1)
                    )),
                }
                r.time_offset_check = Some(check);
            }
        }
    }
    Ok(r)
}

/// A lever arm longer than this (m) is implausible for a camera on the IMU's platform.
const LEVER_ARM_IMPLAUSIBLE_M: f64 = 5.0;
/// … when it also moved more than this (m) from its initial (measured) value.
const LEVER_ARM_MOVE_M: f64 = 1.0;

/// The start of the warning on systematic POS position residuals.
const POSITION_FAULT_PREFIX: &str = "the POS position residuals are systematic";
/// Where that warning's residual-regression estimate of a time offset starts.
const REGRESSION_MARK: &str = "; they follow the velocity";

/// The exposure-time offset check of [`integrated`]: the adjustment repeated with the
/// latency free after systematic POS position residuals.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TimeOffsetCheck {
    /// The estimated latency, s (the true exposures are at `time_s + latency_s`).
    pub latency_s: f64,
    /// Its a-posteriori σ, s.
    pub sigma_s: f64,
    /// σ0 of the adjustment without the latency (the reported one).
    pub sigma0_without: f64,
    /// σ0 with the latency estimated.
    pub sigma0_with: f64,
    /// Whether the latency explains the fault: it is significant (above 3 σ) and σ0 drops
    /// below half, or it was estimated with an implausibly long lever arm held.
    pub explains: bool,
}

/// One adjustment of [`integrated`] (without the exposure-time offset check).
fn integrated_once(
    frame: &LocalTangentFrame,
    cameras: &[SystemCamera],
    images: &[SystemImage],
    points: &[SurveyedPoint],
    options: &SystemOptions,
) -> Result<IntegratedResult, SystemError> {
    check_inputs(cameras, images, points)?;
    let (epoch_of, reps) = epochs_of(images);
    let surveyed: BTreeMap<u64, &SurveyedPoint> = points.iter().map(|p| (p.label, p)).collect();
    let is_control = |l: u64| {
        surveyed
            .get(&l)
            .is_some_and(|p| matches!(p.role, PointRole::Control { .. }))
    };
    // Initial camera poses from the POS and the initial mount.
    let init_pose: Vec<CameraPose> = images
        .iter()
        .map(|img| {
            let c = &cameras[img.camera];
            let mfb = map_from_body_of(frame, &img.pos);
            let centre = frame.enu_from_geodetic(&img.pos.geodetic) + mfb * c.lever_arm_body_m;
            CameraPose::from_map_from_cam(&(mfb * body_from_cam(&c.boresight, &c.mount)), &centre)
        })
        .collect();
    // Object points: control from the survey, the others by intersection.
    let mut rays_of: BTreeMap<u64, Vec<(usize, ImagePoint)>> = BTreeMap::new();
    for (i, img) in images.iter().enumerate() {
        for q in &img.points {
            rays_of.entry(q.label).or_default().push((i, *q));
        }
    }
    let mut xyz: BTreeMap<u64, Vector3<f64>> = BTreeMap::new();
    let mut dropped = Vec::new();
    let iopts = IntersectOptions {
        min_intersection_angle_rad: 0.05f64.to_radians(),
        include_pose_covariance: false,
        include_calibration_covariance: false,
        ..IntersectOptions::default()
    };
    for (&label, rays) in &rays_of {
        if is_control(label) {
            xyz.insert(label, surveyed[&label].position_map_m);
            continue;
        }
        if rays.len() < 2 {
            dropped.push(label);
            continue;
        }
        let rr: Vec<Ray<'_>> = rays
            .iter()
            .map(|(i, q)| Ray {
                lens: &cameras[images[*i].camera].initial.lens,
                pose: &init_pose[*i],
                pixel_px: Point2::new(q.x_px, q.y_px),
                sigma_px: q.sigma_px,
                calibration: None,
            })
            .collect();
        match intersect(&rr, &iopts) {
            // The rays must come from different places: several exposures from one station
            // give no depth however different their directions.
            Ok(x)
                if max_baseline_angle(
                    &x.point_map_m,
                    rays.iter().map(|(i, _)| &init_pose[*i].centre_map_m),
                ) >= MIN_BASELINE_ANGLE_RAD =>
            {
                xyz.insert(label, x.point_map_m);
            }
            _ => dropped.push(label),
        }
    }
    // The problem.
    let mut pr = Problem::new();
    let mut intr = Vec::with_capacity(cameras.len());
    let mut bore = Vec::with_capacity(cameras.len());
    let mut lever = Vec::with_capacity(cameras.len());
    for c in cameras {
        let lens = &c.initial.lens;
        let b = pr.add_block(lens.params());
        let specs = lens.param_specs();
        let idx: Vec<usize> = c
            .fixed_params
            .iter()
            .filter_map(|n| specs.iter().position(|s| s.name == n))
            .collect();
        if idx.len() == specs.len() {
            pr.set_constant(b, true)?;
        } else if !idx.is_empty() {
            pr.fix_parameters(b, &idx)?;
        }
        intr.push(b);
        let th = c.boresight;
        let bb = pr.add_block(vec![th.theta_x_rad, th.theta_y_rad, th.theta_z_rad]);
        let lb = pr.add_block(c.lever_arm_body_m.as_slice().to_vec());
        for (blk, free) in [(bb, c.free_boresight), (lb, c.free_lever_arm)] {
            let fixed: Vec<usize> = (0..3).filter(|&k| !free[k]).collect();
            if fixed.len() == 3 {
                pr.set_constant(blk, true)?;
            } else if !fixed.is_empty() {
                pr.fix_parameters(blk, &fixed)?;
            }
        }
        if let Some(s) = c.boresight_prior_sigma_rad {
            let v = [th.theta_x_rad, th.theta_y_rad, th.theta_z_rad];
            pr.add_prior(bb, &[0, 1, 2], &v, s.as_slice())?;
        }
        if let Some(s) = c.lever_arm_prior_sigma_m {
            pr.add_prior(lb, &[0, 1, 2], c.lever_arm_body_m.as_slice(), s.as_slice())?;
        }
        bore.push(bb);
        lever.push(lb);
    }
    let a_of: Vec<Matrix3<f64>> = reps
        .iter()
        .map(|&r| frame.enu_from_ned_at(&images[r].pos.geodetic))
        .collect();
    let epoch_blocks: Vec<BlockId> = reps
        .iter()
        .map(|&r| {
            let p = &images[r].pos;
            let e = frame.enu_from_geodetic(&p.geodetic);
            pr.add_block(vec![p.roll_rad, p.pitch_rad, p.heading_rad, e.x, e.y, e.z])
        })
        .collect();
    // Strips and latency.
    let mut strip_blocks: BTreeMap<String, BlockId> = BTreeMap::new();
    if options.strip_offsets {
        for &r in &reps {
            let s = images[r].pos.strip.clone().ok_or_else(|| {
                input_err(
                    format!("image {}", images[r].name),
                    "strip offsets need a strip for every image",
                )
            })?;
            if let std::collections::btree_map::Entry::Vacant(v) = strip_blocks.entry(s) {
                v.insert(pr.add_block(vec![0.0; 3]));
            }
        }
    }
    let latency_block = if options.latency_free || options.latency_s != 0.0 {
        let b = pr.add_block(vec![options.latency_s]);
        if !options.latency_free {
            pr.set_constant(b, true)?;
        }
        Some(b)
    } else {
        None
    };
    // Point blocks.
    let mut point_blocks: BTreeMap<u64, BlockId> = BTreeMap::new();
    let mut fixed_points: BTreeMap<u64, Vector3<f64>> = BTreeMap::new();
    for (&label, x) in &xyz {
        match surveyed.get(&label).map(|p| p.role) {
            Some(PointRole::Control { sigma_m }) if sigma_m.iter().all(|&s| s == 0.0) => {
                fixed_points.insert(label, *x);
            }
            Some(PointRole::Control { sigma_m }) => {
                let b = pr.add_point_block(x.as_slice().to_vec());
                // A zero σ on one axis: a very tight prior instead.
                let s: Vec<f64> = sigma_m.iter().map(|&s| s.max(1e-6)).collect();
                pr.add_prior(b, &[0, 1, 2], x.as_slice(), &s)?;
                point_blocks.insert(label, b);
            }
            _ => {
                point_blocks.insert(label, pr.add_point_block(x.as_slice().to_vec()));
            }
        }
    }
    // Image residuals.
    let mut n_obs = 0usize;
    let mut residuals_of: BTreeMap<u64, Vec<(usize, crate::adjust::ResidualId)>> = BTreeMap::new();
    for (i, img) in images.iter().enumerate() {
        let c = &cameras[img.camera];
        let e = epoch_of[i];
        for q in &img.points {
            let pb = point_blocks.get(&q.label).copied();
            let fixed = fixed_points.get(&q.label).copied();
            if pb.is_none() && fixed.is_none() {
                continue;
            }
            let func = SystemReprojection {
                lens: c.initial.lens.clone(),
                observed_px: [q.x_px, q.y_px],
                enu_from_ned: a_of[e],
                mount: c.mount,
                fixed_point: fixed,
            };
            let mut blocks = vec![
                intr[img.camera],
                epoch_blocks[e],
                bore[img.camera],
                lever[img.camera],
            ];
            if let Some(b) = pb {
                blocks.push(b);
            }
            let rid = pr.add_residual(func, &blocks, Sigma::Uniform(q.sigma_px), options.loss)?;
            residuals_of.entry(q.label).or_default().push((i, rid));
            n_obs += 1;
        }
    }
    if n_obs == 0 {
        return Err(SystemError::Degenerate {
            reason: "no image measurement of a usable point".into(),
        });
    }
    // POS residuals, chained in time order.
    let epoch_obs: Vec<EpochObs> = reps
        .iter()
        .zip(&a_of)
        .map(|(&r, a)| {
            let p = &images[r].pos;
            let e = frame.enu_from_geodetic(&p.geodetic);
            let v = p.velocity_enu_m_s;
            EpochObs {
                obs: [p.roll_rad, p.pitch_rad, p.heading_rad, e.x, e.y, e.z],
                enu_from_ned: *a,
                vel_ned: Vector3::new(v.y, v.x, -v.z),
                att_rate: p.attitude_rate_rad_s,
            }
        })
        .collect();
    let sigma_of = |r: usize| {
        let s = &images[r].pos.sigma;
        [
            s.roll_rad,
            s.pitch_rad,
            s.heading_rad,
            s.north_m,
            s.east_m,
            s.down_m,
        ]
    };
    let tau = options.pos_correlation_time_s;
    for (k, &r) in reps.iter().enumerate() {
        let phi = if tau > 0.0 && k > 0 {
            (-(images[r].pos.time_s - images[reps[k - 1]].pos.time_s) / tau).exp()
        } else {
            0.0
        };
        let mut blocks = vec![epoch_blocks[k]];
        let mut slots = PosSlots::default();
        let strip_block = |rr: usize| {
            images[rr]
                .pos
                .strip
                .as_ref()
                .and_then(|s| strip_blocks.get(s).copied())
        };
        let slot_of = |b: BlockId, blocks: &mut Vec<BlockId>| {
            if let Some(p) = blocks.iter().position(|&x| x == b) {
                p
            } else {
                blocks.push(b);
                blocks.len() - 1
            }
        };
        let prev = if phi > 1e-12 {
            slots.prev_pose = Some(slot_of(epoch_blocks[k - 1], &mut blocks));
            Some((epoch_obs[k - 1].clone(), phi))
        } else {
            None
        };
        if options.strip_offsets {
            slots.cur_offset = strip_block(r).map(|b| slot_of(b, &mut blocks));
            if prev.is_some() {
                slots.prev_offset = strip_block(reps[k - 1]).map(|b| slot_of(b, &mut blocks));
            }
        }
        if let Some(lb) = latency_block {
            slots.latency = Some(slot_of(lb, &mut blocks));
        }
        let q = (1.0 - phi * phi).max(1e-12).sqrt();
        let mut sig: Vec<f64> = sigma_of(r).iter().map(|s| s * q).collect();
        // Unused parts get a huge σ (no information).
        if !options.use_attitude {
            sig[..3].iter_mut().for_each(|s| *s = 1e6);
        }
        if !options.use_position {
            sig[3..].iter_mut().for_each(|s| *s = 1e9);
        }
        let func = PosChain {
            cur: epoch_obs[k].clone(),
            prev,
            slots,
            n_blocks: blocks.len(),
        };
        pr.add_residual(func, &blocks, Sigma::PerComponent(sig), None)?;
    }
    // Predicted σ before the adjustment (a-priori, initial geometry).
    let stat_opts = StatisticsOptions {
        correlation_threshold: options.correlation_threshold,
        point_sigmas: false,
        redundancy_numbers: false,
        ..StatisticsOptions::default()
    };
    let before = statistics(&pr, &stat_opts).ok();
    let mut block_names: HashMap<BlockId, String> = HashMap::new();
    for (ci, c) in cameras.iter().enumerate() {
        block_names.insert(intr[ci], format!("{} intrinsics", c.id));
        block_names.insert(bore[ci], format!("{} boresight", c.id));
        block_names.insert(lever[ci], format!("{} lever arm", c.id));
    }
    for (s, &b) in &strip_blocks {
        block_names.insert(b, format!("strip {s} offset"));
    }
    if let Some(b) = latency_block {
        block_names.insert(b, "latency".into());
    }
    let mut sol = solve(&mut pr, &options.solver).map_err(|e| match e {
        // Points behind the camera at the POS-derived start: a gross model error.
        AdjustError::InitialEvaluation { residual } => SystemError::Degenerate {
            reason: format!(
                "residual {residual}: a measured point is behind the camera or outside the lens's domain at the poses from the POS and the initial mount: the POS attitude, the nominal mount and the lever arm do not point the camera at its measurements; check the order and signs of roll, pitch and heading (swapped roll and pitch?), the mount matrix and the exposure times"
            ),
        },
        e => SystemError::Adjust(e),
    })?;
    // Free points whose adjusted camera centres turned out (nearly) coincident — several
    // exposures from one station — have no depth: drop them and solve again.
    let mut again = false;
    for (&label, &pb) in &point_blocks {
        let x = Vector3::from_column_slice(pr.values(pb)?);
        let mut centres = Vec::new();
        for &(i, _) in residuals_of.get(&label).map_or(&[][..], Vec::as_slice) {
            let c = &cameras[images[i].camera];
            let e = epoch_of[i];
            let bv = pr.values(bore[images[i].camera])?;
            let th = BoresightAngles::new(bv[0], bv[1], bv[2]);
            let lv = Vector3::from_column_slice(pr.values(lever[images[i].camera])?);
            let pose = camera_pose(
                &a_of[e],
                pr.values(epoch_blocks[e])?,
                &body_from_cam(&th, &c.mount),
                &lv,
            );
            centres.push(pose.centre_map_m);
        }
        if !is_control(label) && max_baseline_angle(&x, centres.iter()) < MIN_BASELINE_ANGLE_RAD {
            for &(_, rid) in &residuals_of[&label] {
                pr.set_residual_active(rid, false)?;
            }
            pr.set_constant(pb, true)?;
            dropped.push(label);
            again = true;
        }
    }
    if again {
        sol = solve(&mut pr, &options.solver)?;
    }
    // Baarda data snooping of the image observations of the points kept.
    let mut rejected: Vec<RejectedObservation> = Vec::new();
    let mut rejected_at: BTreeMap<(usize, u64), usize> = BTreeMap::new();
    if let Some(critical_value) = options.data_snooping {
        let image_obs: BTreeMap<crate::adjust::ResidualId, (usize, u64)> = residuals_of
            .iter()
            .filter(|(l, _)| !dropped.contains(l))
            .flat_map(|(&l, v)| v.iter().map(move |&(i, rid)| (rid, (i, l))))
            .collect();
        let report = data_snooping(
            &mut pr,
            &SnoopingOptions {
                critical_value,
                solver: options.solver.clone(),
                only: Some(image_obs.keys().copied().collect()),
                ..SnoopingOptions::default()
            },
        )?;
        sol = report.solution;
        for r in &report.rejected {
            if let Some(&(i, label)) = image_obs.get(&r.residual) {
                rejected_at.insert((i, label), rejected.len());
                rejected.push(RejectedObservation {
                    kind: "image point",
                    image: Some(images[i].name.clone()),
                    label,
                    w: r.w,
                    redundancy_number: r.redundancy_number,
                    residual_px: None,
                });
            }
        }
    }
    let dropped_set: BTreeSet<u64> = dropped.iter().copied().collect();
    point_blocks.retain(|l, _| !dropped_set.contains(l));
    xyz.retain(|l, _| !dropped_set.contains(l));
    let stats = statistics(
        &pr,
        &StatisticsOptions {
            redundancy_numbers: false,
            ..stat_opts
        },
    )
    .map_err(|e| match e {
        AdjustError::Singular { reason, parameters } => SystemError::Degenerate {
            reason: format!(
                "the normal equations are singular ({reason}){}: the measurements cannot determine every free parameter (e.g. the principal point together with the boresight without control, strip offsets without control in that strip, a latency while the vehicle stands still, the vertical lever arm of a level vehicle without control); fix parameters, add control or add manoeuvres{}",
                if parameters.is_empty() {
                    String::new()
                } else {
                    format!(
                        "; undetermined: {}",
                        parameters
                            .iter()
                            .take(8)
                            .map(|p| block_names.get(&p.block).map_or_else(
                                || format!("block {}[{}]", p.block.index(), p.index),
                                |n| format!("{n}[{}]", p.index)
                            ))
                            .collect::<Vec<_>>()
                            .join(", ")
                    )
                },
                before.as_ref().map_or(String::new(), |b| coupled(b, &block_names))
            ),
        },
        e => SystemError::Adjust(e),
    })?;
    let s0 = stats.sigma0;
    let index: HashMap<(BlockId, usize), usize> = stats
        .parameters
        .iter()
        .enumerate()
        .map(|(k, p)| ((p.block, p.index), k))
        .collect();
    let np = stats.parameters.len();
    let cov = |a: (BlockId, usize), b: (BlockId, usize)| -> f64 {
        match (index.get(&a), index.get(&b)) {
            (Some(&i), Some(&j)) => stats.cofactor[i * np + j] * s0 * s0,
            _ => 0.0,
        }
    };
    // Names.
    let mut names: HashMap<BlockId, (String, Vec<String>)> = HashMap::new();
    for (ci, c) in cameras.iter().enumerate() {
        let specs = c.initial.lens.param_specs();
        names.insert(
            intr[ci],
            (
                c.id.clone(),
                specs.iter().map(|s| s.name.to_string()).collect(),
            ),
        );
        names.insert(
            bore[ci],
            (
                c.id.clone(),
                MOUNT_NAMES[..3].iter().map(|s| s.to_string()).collect(),
            ),
        );
        names.insert(
            lever[ci],
            (
                c.id.clone(),
                MOUNT_NAMES[3..].iter().map(|s| s.to_string()).collect(),
            ),
        );
    }
    for (k, &b) in epoch_blocks.iter().enumerate() {
        names.insert(
            b,
            (
                format!("epoch {k} ({})", images[reps[k]].name),
                ["roll", "pitch", "heading", "E", "N", "U"]
                    .iter()
                    .map(|s| s.to_string())
                    .collect(),
            ),
        );
    }
    for (s, &b) in &strip_blocks {
        names.insert(
            b,
            (
                format!("strip {s}"),
                ["offset_E", "offset_N", "offset_U"]
                    .iter()
                    .map(|s| s.to_string())
                    .collect(),
            ),
        );
    }
    if let Some(b) = latency_block {
        names.insert(b, ("system".into(), vec!["latency_s".into()]));
    }
    let name = |b: BlockId, k: usize| -> String {
        names.get(&b).map_or_else(
            || format!("block {} #{k}", b.index()),
            |(o, n)| format!("{o} {}", n.get(k).map_or("?", String::as_str)),
        )
    };
    let high_correlations: Vec<Correlation> = stats
        .high_correlations
        .iter()
        .map(|c| Correlation {
            a: name(c.a.block, c.a.index),
            b: name(c.b.block, c.b.index),
            rho: c.rho,
        })
        .collect();
    // Per camera: calibration, intrinsics, mount covariance and correlations.
    let mut calibrations = Vec::new();
    let mut intrinsics = Vec::new();
    let mut predicted_sigma = Vec::new();
    let mut mount_correlations = Vec::new();
    let mut warnings = Vec::new();
    for (ci, c) in cameras.iter().enumerate() {
        let mut lens = c.initial.lens.clone();
        lens.set_params(pr.values(intr[ci])?)?;
        let bv = pr.values(bore[ci])?;
        let angles = BoresightAngles::new(bv[0], bv[1], bv[2]);
        let lv = pr.values(lever[ci])?;
        let lever_v = Vector3::new(lv[0], lv[1], lv[2]);
        let mut sc = SystemCalibration::new(
            Camera {
                lens: lens.clone(),
                ..c.initial.clone()
            },
            c.mount,
            angles,
            lever_v,
            CalibrationMethod::Integrated,
        );
        sc.camera_id = Some(c.id.clone());
        let mref: Vec<(BlockId, usize)> = (0..3)
            .map(|k| (bore[ci], k))
            .chain((0..3).map(|k| (lever[ci], k)))
            .collect();
        let mut m6 = Matrix6::zeros();
        for i in 0..6 {
            for j in 0..6 {
                m6[(i, j)] = cov(mref[i], mref[j]);
            }
        }
        sc.covariance = Some(m6);
        let specs = lens.param_specs();
        let vals = lens.params();
        intrinsics.push(
            specs
                .iter()
                .enumerate()
                .map(|(k, s)| ParamEstimate {
                    name: s.name,
                    value: vals[k],
                    sigma: index
                        .get(&(intr[ci], k))
                        .map(|&i| (stats.cofactor[i * np + i] * s0 * s0).max(0.0).sqrt()),
                })
                .collect(),
        );
        predicted_sigma.push(before.as_ref().and_then(|b| predicted(b, &mref)));
        // Correlations of the mount with the intrinsics and among themselves.
        let sd = |a: (BlockId, usize)| cov(a, a).max(0.0).sqrt();
        let iref: Vec<(BlockId, usize)> = (0..specs.len()).map(|k| (intr[ci], k)).collect();
        for (mi, &m) in mref.iter().enumerate() {
            if sd(m) == 0.0 {
                continue;
            }
            for &o in mref[mi + 1..].iter().chain(&iref) {
                if sd(o) == 0.0 {
                    continue;
                }
                let rho = cov(m, o) / (sd(m) * sd(o));
                mount_correlations.push(Correlation {
                    a: name(m.0, m.1),
                    b: name(o.0, o.1),
                    rho,
                });
                // The seed's warnings: boresight ~ principal point, lever arm ~ principal
                // distance.
                let on = &specs[if o.0 == intr[ci] { o.1 } else { 0 }];
                let is_pp = o.0 == intr[ci] && on.group == ParamGroup::PrincipalPoint;
                let is_pd = o.0 == intr[ci] && on.group == ParamGroup::Focal;
                if rho.abs() > 0.9 && ((mi < 3 && is_pp) || (mi >= 3 && is_pd)) {
                    warnings.push(format!(
                        "camera {}: {} and {} are correlated by ρ = {rho:.3}: the {} is not separable from the {} with this geometry (vary the distance to the targets, add convergent or rolled images)",
                        c.id,
                        MOUNT_NAMES[mi],
                        on.name,
                        if mi < 3 { "boresight" } else { "lever arm" },
                        if mi < 3 { "principal point" } else { "principal distance" },
                    ));
                }
            }
        }
        // Weakly determined boresight angles (Θx ≈ roll, Θy ≈ pitch, Θz ≈ heading axis
        // of the body, since c = body at Θ = 0).
        let sig: Vec<f64> = (0..3).map(|k| sd(mref[k])).collect();
        let best = sig
            .iter()
            .copied()
            .filter(|&s| s > 0.0)
            .fold(f64::INFINITY, f64::min);
        for (k, axis) in ["roll (body x)", "pitch (body y)", "heading (body z)"]
            .iter()
            .enumerate()
        {
            if sig[k] > 0.0 && best.is_finite() && sig[k] > 3.0 * best {
                warnings.push(format!(
                    "camera {}: the boresight about the {axis} axis, {}, is poorly determined: σ = {:.4}° vs {:.4}° for the best angle; {}",
                    c.id,
                    MOUNT_NAMES[k],
                    sig[k].to_degrees(),
                    best.to_degrees(),
                    if k == 2 {
                        "the run has little heading change or dynamics (the seed's van finding): the POS heading error enters the boresight almost undamped; add turns or fix Θz"
                    } else {
                        "add images with different attitudes"
                    }
                ));
            }
        }
        calibrations.push(sc);
    }
    for w in &high_correlations {
        if w.a.contains("latency") || w.b.contains("latency") || w.a.contains("strip") {
            warnings.push(format!(
                "{} and {} are correlated by ρ = {:.3}",
                w.a, w.b, w.rho
            ));
        }
    }
    // Epochs.
    let mut epochs = Vec::with_capacity(reps.len());
    for (k, &r) in reps.iter().enumerate() {
        let v = pr.values(epoch_blocks[k])?;
        let o = &epoch_obs[k];
        let a_t = o.enu_from_ned.transpose();
        let dp = a_t * Vector3::new(v[3] - o.obs[3], v[4] - o.obs[4], v[5] - o.obs[5]);
        let res = [
            v[0] - o.obs[0],
            v[1] - o.obs[1],
            crate::geom::wrap_pi(v[2] - o.obs[2]),
            dp.x,
            dp.y,
            dp.z,
        ];
        let s = sigma_of(r);
        // Cov(ψ̂, δ) = Σ_p cov(ψ, p)·A[δ, p] over the parameters p of the POS model of this
        // epoch: the pose (attitude 1, position ned_from_enu), the strip offset
        // (−ned_from_enu) and the latency (−rates, −velocity).
        let strip_b = images[r]
            .pos
            .strip
            .as_ref()
            .and_then(|st| strip_blocks.get(st).copied());
        let cross: Vec<Matrix6<f64>> = (0..cameras.len())
            .map(|ci| {
                let mref: Vec<(BlockId, usize)> = (0..3)
                    .map(|q| (bore[ci], q))
                    .chain((0..3).map(|q| (lever[ci], q)))
                    .collect();
                let mut x = Matrix6::zeros();
                for (row, &m) in mref.iter().enumerate() {
                    for c in 0..3 {
                        // Position δ (NED) columns 0..3.
                        let mut v = 0.0;
                        for q in 0..3 {
                            v += cov(m, (epoch_blocks[k], 3 + q)) * a_t[(c, q)];
                            if let Some(sb) = strip_b {
                                v -= cov(m, (sb, q)) * a_t[(c, q)];
                            }
                        }
                        if let Some(lb) = latency_block {
                            v -= cov(m, (lb, 0)) * o.vel_ned[c];
                        }
                        x[(row, c)] = v;
                        // Attitude δ columns 3..6.
                        let mut w = cov(m, (epoch_blocks[k], c));
                        if let Some(lb) = latency_block {
                            w -= cov(m, (lb, 0)) * o.att_rate[c];
                        }
                        x[(row, 3 + c)] = w;
                    }
                }
                x
            })
            .collect();
        epochs.push(EpochResult {
            time_s: images[r].pos.time_s,
            rph_rad: [v[0], v[1], crate::geom::wrap_two_pi(v[2])],
            position_map_m: [v[3], v[4], v[5]],
            pos_residual: res,
            pos_residual_normalised: std::array::from_fn(|i| res[i] / s[i]),
            mount_pos_cross_covariance: cross,
        });
    }
    // Residual checks: a model error (a wrong lever-arm sign, swapped or mis-signed
    // attitude angles, an exposure-time offset) shows as a σ0 that fails the χ² test and as
    // POS residuals far beyond their σ.
    fault_warnings(
        s0,
        stats.chi2_passed,
        stats.redundancy,
        &epochs,
        &epoch_obs,
        &mut warnings,
    );
    // Images.
    let point_value = |l: u64| -> Option<Vector3<f64>> {
        point_blocks
            .get(&l)
            .and_then(|&b| pr.values(b).ok())
            .map(|v| Vector3::new(v[0], v[1], v[2]))
            .or_else(|| fixed_points.get(&l).copied())
    };
    let mut out_images = Vec::with_capacity(images.len());
    let mut total = 0.0;
    let mut n_tot = 0usize;
    for (i, img) in images.iter().enumerate() {
        let cal = &calibrations[img.camera];
        let e = epoch_of[i];
        let pose = camera_pose(
            &a_of[e],
            pr.values(epoch_blocks[e])?,
            &cal.body_from_cam,
            &cal.lever_arm_body_m,
        );
        let mut res = Vec::new();
        let mut ss = 0.0;
        for q in &img.points {
            let Some(x) = point_value(q.label) else {
                continue;
            };
            let p_cam = pose.point_in_cam(&x);
            if let Ok(pp) = cal.camera.lens.project(&p_cam) {
                let d = [pp.x - q.x_px, pp.y - q.y_px];
                if let Some(&k) = rejected_at.get(&(i, q.label)) {
                    rejected[k].residual_px = Some(d);
                    continue;
                }
                ss += d[0] * d[0] + d[1] * d[1];
                res.push((q.label, d));
            }
        }
        total += ss;
        n_tot += res.len();
        let rms_px = if res.is_empty() {
            0.0
        } else {
            (ss / res.len() as f64).sqrt()
        };
        out_images.push(ImageResult {
            name: img.name.clone(),
            camera: img.camera,
            epoch: e,
            pose,
            residuals_px: res,
            rms_px,
        });
    }
    // Points.
    let sig_of: HashMap<BlockId, Vec<f64>> = stats.point_sigmas.iter().cloned().collect();
    let mut out_points = Vec::new();
    for &label in xyz.keys() {
        let Some(x) = point_value(label) else {
            continue;
        };
        let sg = point_blocks
            .get(&label)
            .and_then(|b| sig_of.get(b))
            .map_or([0.0; 3], |s| [s[0] * s0, s[1] * s0, s[2] * s0]);
        let sv = surveyed.get(&label);
        out_points.push(PointResult {
            label,
            position_map_m: [x.x, x.y, x.z],
            sigma_m: sg,
            role: match sv.map(|p| p.role) {
                Some(PointRole::Control { .. }) => "control",
                Some(PointRole::Check) => "check",
                None => "tie",
            },
            surveyed_map_m: sv
                .map(|p| [p.position_map_m.x, p.position_map_m.y, p.position_map_m.z]),
            rays: rays_of.get(&label).map_or(0, Vec::len),
        });
    }
    let strip_offsets = strip_blocks
        .iter()
        .map(|(s, &b)| {
            let v = pr.values(b).map(<[f64]>::to_vec).unwrap_or_default();
            (
                s.clone(),
                [v[0], v[1], v[2]],
                std::array::from_fn(|k| cov((b, k), (b, k)).max(0.0).sqrt()),
            )
        })
        .collect();
    let latency_s = match latency_block {
        Some(b) if options.latency_free => {
            Some((pr.values(b)?[0], cov((b, 0), (b, 0)).max(0.0).sqrt()))
        }
        _ => None,
    };
    Ok(IntegratedResult {
        calibrations,
        intrinsics,
        predicted_sigma,
        mount_correlations,
        high_correlations,
        warnings,
        strip_offsets,
        latency_s,
        time_offset_check: None,
        epochs,
        images: out_images,
        points: out_points,
        dropped_points: dropped,
        rejected,
        rms_reprojection_px: (total / n_tot.max(1) as f64).sqrt(),
        sigma0: s0,
        chi2_passed: stats.chi2_passed,
        redundancy: stats.redundancy,
        summary: sol.summary,
    })
}

/// The near-dependencies among the named (non-epoch) blocks that the initial design shows:
/// correlations above 0.99, for the diagnosis of a singular system.
fn coupled(st: &Statistics, names: &HashMap<BlockId, String>) -> String {
    let mut v: Vec<String> = st
        .high_correlations
        .iter()
        .filter(|c| c.rho.abs() > 0.99)
        .filter_map(|c| {
            let a = names.get(&c.a.block)?;
            let b = names.get(&c.b.block)?;
            Some(format!(
                "{a}[{}] ~ {b}[{}] (ρ = {:.4})",
                c.a.index, c.b.index, c.rho
            ))
        })
        .collect();
    v.truncate(8);
    if v.is_empty() {
        String::new()
    } else {
        format!("; nearly dependent before the adjustment: {}", v.join(", "))
    }
}

/// A-priori σ (σ0 = 1) of the mount parameters from a statistics run; fixed ones 0.
fn predicted(st: &Statistics, mref: &[(BlockId, usize)]) -> Option<[f64; 6]> {
    let np = st.parameters.len();
    let mut out = [0.0; 6];
    for (k, m) in mref.iter().enumerate() {
        if let Some(i) = st
            .parameters
            .iter()
            .position(|p| p.block == m.0 && p.index == m.1)
        {
            let v = st.cofactor[i * np + i];
            if !v.is_finite() {
                return None;
            }
            out[k] = v.max(0.0).sqrt();
        }
    }
    Some(out)
}

/// RMS of the normalised POS residuals above which a component is called systematic.
pub(crate) const POS_RESIDUAL_RMS_LIMIT: f64 = 3.0;

/// Warnings in words when the residuals show a model error: σ0 above the χ² bound, and POS
/// components whose normalised residuals (estimated − observed over the POS σ) have an RMS
/// above [`POS_RESIDUAL_RMS_LIMIT`], with the likely causes; when the position residuals
/// follow the velocity, the exposure-time offset they imply.
fn fault_warnings(
    sigma0: f64,
    chi2_passed: bool,
    redundancy: usize,
    epochs: &[EpochResult],
    obs: &[EpochObs],
    warnings: &mut Vec<String>,
) {
    if !chi2_passed && sigma0 > 1.0 {
        warnings.push(format!(
            "σ0 = {sigma0:.3} fails the χ² test (redundancy {redundancy}): the measurements do not fit the model or their σ are too small; check the lever-arm signs and axes, the order and signs of roll, pitch and heading, the exposure times (latency), the nominal mount and the pixel σ"
        ));
    }
    if epochs.is_empty() {
        return;
    }
    let names = ["roll", "pitch", "heading", "north", "east", "down"];
    let n = epochs.len() as f64;
    let rms: Vec<f64> = (0..6)
        .map(|k| {
            (epochs
                .iter()
                .map(|e| e.pos_residual_normalised[k].powi(2))
                .sum::<f64>()
                / n)
                .sqrt()
        })
        .collect();
    let bad_att: Vec<String> = (0..3)
        .filter(|&k| rms[k] > POS_RESIDUAL_RMS_LIMIT)
        .map(|k| format!("{} {:.1}", names[k], rms[k]))
        .collect();
    if !bad_att.is_empty() {
        warnings.push(format!(
            "the POS attitude residuals are systematic (RMS of residual/σ: {}; limit {POS_RESIDUAL_RMS_LIMIT}): likely swapped or mis-signed roll/pitch/heading, a wrong nominal mount, or an exposure-time offset during turns",
            bad_att.join(", ")
        ));
    }
    let bad_pos: Vec<String> = (3..6)
        .filter(|&k| rms[k] > POS_RESIDUAL_RMS_LIMIT)
        .map(|k| format!("{} {:.1}", names[k], rms[k]))
        .collect();
    if !bad_pos.is_empty() {
        // Least-squares time offset from the position residuals and the velocity:
        // r ≈ v·dt (r = estimated − observed, the true exposure later by dt).
        let (mut num, mut den, mut rr) = (0.0, 0.0, 0.0);
        for (e, o) in epochs.iter().zip(obs) {
            let r = Vector3::new(e.pos_residual[3], e.pos_residual[4], e.pos_residual[5]);
            num += o.vel_ned.dot(&r);
            den += o.vel_ned.norm_squared();
            rr += r.norm_squared();
        }
        let timing = if den > 1e-6 && rr > 0.0 {
            let dt = num / den;
            let explained = dt * dt * den / rr;
            (explained > 0.5).then(|| {
                format!(
                    "; they follow the velocity ({:.0} % explained): an exposure-time offset of at least about {dt:+.3} s",
                    100.0 * explained
                )
            })
        } else {
            None
        };
        warnings.push(format!(
            "the POS position residuals are systematic (RMS of residual/σ: {}; limit {POS_RESIDUAL_RMS_LIMIT}): likely a wrong lever arm (sign or axis), a GNSS antenna offset, or an exposure-time offset{}",
            bad_pos.join(", "),
            timing.unwrap_or_default()
        ));
    }
}
