//! Camera self-calibration: [`calibrate`] from a [`CalibrationInput`] to a
//! [`CalibrationOutput`].

use std::collections::{BTreeMap, HashMap};

use nalgebra::{Matrix3, Point2, Vector3};
use serde::Serialize;

use super::board::warp_factors;
use super::error::CalibError;
use super::init::{
    decompose_projection, dlt, homography, pose_from_homography, triangulate, zhang_intrinsics,
    View,
};
use super::residual::{CorrectedReprojection, Reprojection, WarpedBoardReprojection};
use crate::adjust::Residual;
use crate::adjust::{
    data_snooping, solve, statistics, AdjustError, BlockId, Loss, Problem, ResidualId, Sigma,
    SnoopingOptions, SolverOptions, StatisticsOptions, Summary,
};
use crate::camera::{AnyLens, BrownFraser, Camera, KannalaBrandt, LensModel, OpenCv, Pinhole};
use crate::geom::{angle_axis_from_rotation, rotation_from_angle_axis};

/// The lens model family to calibrate.
#[derive(Debug, Clone, PartialEq)]
pub enum ModelFamily {
    /// [`Pinhole`]: fx, fy, cx, cy.
    Pinhole,
    /// [`OpenCv`] with this many distortion coefficients (4, 5, 8, 12 or 14); `OpenCv(5)` is
    /// OpenCV's default model of `calibrateCamera` (k1, k2, p1, p2, k3).
    OpenCv(usize),
    /// [`KannalaBrandt`] fisheye (k1..k4).
    KannalaBrandt,
    /// [`BrownFraser`] with the given pixel pitch (mm, not estimated).
    BrownFraser {
        /// Pixel pitch in x, mm.
        pixel_pitch_x_mm: f64,
        /// Pixel pitch in y, mm.
        pixel_pitch_y_mm: f64,
    },
}

/// One observed target in one image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    /// Label of the object point (chessboard corner index, target id, cage label).
    pub label: u64,
    /// Pixel x (OpenCV convention: centre of the top-left pixel at (0, 0)).
    pub x_px: f64,
    /// Pixel y, same convention.
    pub y_px: f64,
    /// Standard deviation of each pixel coordinate, px (> 0).
    pub sigma_px: f64,
}

/// The observations of one image.
#[derive(Debug, Clone, PartialEq)]
pub struct ImageObservations {
    /// Image name (for messages and the output).
    pub name: String,
    /// The observed targets (each label at most once).
    pub observations: Vec<Observation>,
}

/// How an object point enters the adjustment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PointStatus {
    /// Known exactly: not adjusted (chessboard corners, fixed control).
    Fixed,
    /// Known with these standard deviations (object units): adjusted with a prior.
    Weighted {
        /// σ of X, Y, Z.
        sigma: [f64; 3],
    },
    /// Unknown: adjusted without prior, initialised by forward intersection (the given
    /// coordinates are ignored).
    Unknown,
}

/// One object point of the board, cage or control field (world frame, object units, e.g. m or
/// board squares).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectPoint {
    /// Label, as in [`Observation::label`].
    pub label: u64,
    /// Coordinates in the world frame.
    pub xyz: [f64; 3],
    /// Fixed, weighted or unknown.
    pub status: PointStatus,
}

/// In which space the bundle measures the misfit of an observation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ResidualSpace {
    /// Pixels: projected minus observed pixel ([`Reprojection`]), as OpenCV and mrcal.
    #[default]
    Image,
    /// The corrected (distortion-free) image plane of the photogrammetric model, in pixels of
    /// the pitch ([`CorrectedReprojection`]): what DBAT and PhotoModeler minimise. Only for
    /// [`ModelFamily::BrownFraser`].
    Corrected,
}

/// Options of [`calibrate`].
#[derive(Debug, Clone)]
pub struct CalibrationOptions {
    /// Names of lens parameters held fixed at their initial value (as in the model's
    /// [`crate::camera::ParamSpec`] table: `k3`, `cx`, `B2`, …).
    pub fixed_params: Vec<String>,
    /// Initial lens (must be of the requested family); `None`: Zhang's method for planar known
    /// points, DLT for non-planar ones, distortion 0.
    pub initial_lens: Option<AnyLens>,
    /// Robust loss on the reprojection residuals (whitened by σ), or `None` for least squares.
    pub loss: Option<Loss>,
    /// Solver options of the bundle.
    pub solver: SolverOptions,
    /// Correlations with |ρ| above this are listed (default 0.9).
    pub correlation_threshold: f64,
    /// Residual space of the bundle (default [`ResidualSpace::Image`]). σ0, the σ and the
    /// correlations refer to it; `rms_reprojection_px` is always the pixel-space RMS.
    pub residual_space: ResidualSpace,
    /// Estimate mrcal's 2-parameter board warp ([`crate::calib::board`]): the board points
    /// must all be [`PointStatus::Fixed`] and lie in one plane z = const of the world frame
    /// (x, y spanning the board); each moves along z by `w_x·4x_r(1−x_r) + w_y·4y_r(1−y_r)`,
    /// `x_r`, `y_r` ∈ [0, 1] over the extent of the points. Default false (a flat board).
    /// Only with [`ResidualSpace::Image`].
    pub board_warp: bool,
    /// Eliminate the image poses by the Schur complement, as object points are, so that the
    /// reduced system holds only the intrinsics (and the board warp): much faster for board
    /// calibrations with many images. Pose σ are still reported; correlations are then listed
    /// only among the intrinsics and the warp (not with pose parameters). Ignored when
    /// adjustable (weighted or unknown) object points are observed. Default false.
    pub eliminate_poses: bool,
    /// Baarda data snooping: after the solve, the observation (image point or control-point
    /// prior) with the largest standardised residual |w| = |v|/(σ·√r) above this critical
    /// value is rejected and the bundle re-solved, until none is left
    /// ([`crate::adjust::data_snooping`], a-priori σ0 = 1; 3.29 is α0 = 0.001 two-sided).
    /// The rejected observations are listed in [`CalibrationOutput::rejected`] and left out
    /// of the RMS and residuals. `None` (default): no snooping.
    pub data_snooping: Option<f64>,
}

impl Default for CalibrationOptions {
    fn default() -> Self {
        let solver = SolverOptions {
            max_iterations: 200,
            function_tolerance: 1e-12,
            gradient_tolerance: 1e-14,
            parameter_tolerance: 1e-12,
            ..SolverOptions::default()
        };
        Self {
            fixed_params: Vec::new(),
            initial_lens: None,
            loss: None,
            solver,
            correlation_threshold: 0.9,
            residual_space: ResidualSpace::Image,
            board_warp: false,
            eliminate_poses: false,
            data_snooping: None,
        }
    }
}

/// Everything a self-calibration needs.
#[derive(Debug, Clone)]
pub struct CalibrationInput {
    /// The lens model family.
    pub model: ModelFamily,
    /// Image width, px.
    pub width_px: u32,
    /// Image height, px.
    pub height_px: u32,
    /// Observations per image.
    pub images: Vec<ImageObservations>,
    /// Board, cage or control points (labels unique).
    pub object_points: Vec<ObjectPoint>,
    /// Options.
    pub options: CalibrationOptions,
}

/// One estimated lens parameter.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ParamEstimate {
    /// Name from the model's parameter table.
    pub name: &'static str,
    /// Estimated value (model units).
    pub value: f64,
    /// A-posteriori σ (σ0-scaled), `None` for a fixed parameter.
    pub sigma: Option<f64>,
}

/// A correlation between two estimated parameters, by name (`fx`, `image 3 t_z`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct NamedCorrelation {
    /// First parameter.
    pub a: String,
    /// Second parameter.
    pub b: String,
    /// Correlation coefficient.
    pub rho: f64,
}

/// The estimated pose of one image.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ImagePose {
    /// Image name.
    pub name: String,
    /// `cam_from_world` rotation as angle-axis (rad); p_cam = R·p_world + t.
    pub rvec_rad: [f64; 3],
    /// `cam_from_world` translation (object units).
    pub t: [f64; 3],
    /// The rotation matrix R (row-major rows).
    pub rotation: [[f64; 3]; 3],
    /// A-posteriori σ of `[r_x, r_y, r_z, t_x, t_y, t_z]`.
    pub sigma: [f64; 6],
}

/// One reprojection residual (predicted − observed), px.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PointResidual {
    /// Object point label.
    pub label: u64,
    /// Residual in x, px: projected − measured.
    pub ex_px: f64,
    /// Residual in y, px: projected − measured.
    pub ey_px: f64,
}

/// The a-posteriori covariance (σ0²·Q, Q from the bundle's normal equations) of the free
/// intrinsics and the free pose parameters, in one matrix: the input of
/// [`super::uncertainty::projection_uncertainty`]. Object points are not included (fixed
/// points are the datum; the cross-covariance with adjusted points is not kept).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct IntrinsicsPoseCovariance {
    /// Matrix index of each lens parameter ([`LensModel::param_specs`] order), `None` when
    /// fixed.
    pub intrinsics: Vec<Option<usize>>,
    /// Per image (input order), the matrix index of `[r_x, r_y, r_z, t_x, t_y, t_z]`
    /// (angle-axis rad, translation in object units), `None` when fixed.
    pub poses: Vec<[Option<usize>; 6]>,
    /// Matrix size n.
    pub size: usize,
    /// The covariance, n × n row-major, in parameter units².
    pub matrix: Vec<f64>,
}

/// The estimated board warp of [`CalibrationOptions::board_warp`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct BoardWarpEstimate {
    /// `[w_x, w_y]`: the deflection of the board centre line along z caused by the bow along
    /// x and along y (object units; mrcal's `calobject_warp`).
    pub value: [f64; 2],
    /// A-posteriori σ (σ0-scaled) of `value`.
    pub sigma: [f64; 2],
}

/// Result of [`calibrate`].
#[derive(Debug, Clone, Serialize)]
pub struct CalibrationOutput {
    /// The calibrated camera.
    pub camera: Camera,
    /// Every lens parameter with its σ (fixed ones without).
    pub intrinsics: Vec<ParamEstimate>,
    /// Per-image poses `cam_from_world`, in input order.
    pub poses: Vec<ImagePose>,
    /// Adjusted object points (label → world coordinates), fixed ones included (with the
    /// board warp applied when it is estimated).
    pub object_points: BTreeMap<u64, [f64; 3]>,
    /// The board warp, when [`CalibrationOptions::board_warp`] is set.
    pub board_warp: Option<BoardWarpEstimate>,
    /// A-posteriori σ (σ0-scaled, object units) of the adjusted (weighted or unknown) object
    /// points; fixed points are absent.
    pub object_point_sigmas: BTreeMap<u64, [f64; 3]>,
    /// Correlations of the non-point parameters with |ρ| above the threshold.
    pub high_correlations: Vec<NamedCorrelation>,
    /// OpenCV's RMS: sqrt(Σ|e|² / N_points), px.
    pub rms_reprojection_px: f64,
    /// A-posteriori σ0 (unitless: 1 when the a-priori σ are right; multiply by the
    /// observation σ for pixels).
    pub sigma0: f64,
    /// Redundancy (observations − unknowns, priors included).
    pub redundancy: usize,
    /// Per-image RMS sqrt(Σ|e|²/n_i), px.
    pub per_image_rms_px: Vec<f64>,
    /// Per-image residuals.
    pub residuals: Vec<Vec<PointResidual>>,
    /// Observations rejected by data snooping ([`CalibrationOptions::data_snooping`]), in
    /// rejection order; empty without snooping.
    pub rejected: Vec<RejectedObservation>,
    /// Observations that could not be evaluated at the initial parameters (image name, point
    /// label): a point behind the camera or outside the lens model's domain with the initial
    /// pose, or an unknown point first intersected on the wrong side of its cameras. They were
    /// left out of a first adjustment, their unknown points re-intersected from its poses, and
    /// then admitted to the adjustment proper like every other observation; empty when every
    /// observation could be evaluated at the start.
    pub deferred_observations: Vec<(String, u64)>,
    /// The bundle's solver summary.
    pub summary: Summary,
    /// Covariance of the intrinsics and poses (not serialised: its size grows with the
    /// square of the image count).
    #[serde(skip)]
    pub covariance: IntrinsicsPoseCovariance,
}

/// An observation rejected by Baarda's data snooping.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RejectedObservation {
    /// What was rejected: `"image point"` or `"control point"` (an object-point prior).
    pub kind: &'static str,
    /// The image (its name), for an image point.
    pub image: Option<String>,
    /// The point label.
    pub label: u64,
    /// The standardised residual w of its worst component when it was rejected.
    pub w: f64,
    /// That component's redundancy number r (0 … 1).
    pub redundancy_number: f64,
    /// Its residual in the final solution (projected − measured, px, as
    /// [`PointResidual`]), for an image point.
    pub residual_px: Option<[f64; 2]>,
}

fn finite(field: impl Fn() -> String, v: f64) -> Result<(), CalibError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(CalibError::NonFinite {
            field: field(),
            value: v,
        })
    }
}

/// A lens of `family` with the pinhole intrinsics `k = [fx, fy, cx, cy]` and no distortion.
///
/// # Errors
/// [`CalibError::Model`] for invalid values (e.g. an unsupported OpenCV coefficient count).
pub fn lens_from_pinhole(
    family: &ModelFamily,
    k: [f64; 4],
    width_px: u32,
    height_px: u32,
) -> Result<AnyLens, CalibError> {
    let [fx, fy, cx, cy] = k;
    Ok(match family {
        ModelFamily::Pinhole => AnyLens::Pinhole(Pinhole::new(fx, fy, cx, cy)?),
        ModelFamily::OpenCv(n) => AnyLens::OpenCv(OpenCv::new(fx, fy, cx, cy, vec![0.0; *n])?),
        ModelFamily::KannalaBrandt => {
            AnyLens::KannalaBrandt(KannalaBrandt::new(fx, fy, cx, cy, [0.0; 4])?)
        }
        ModelFamily::BrownFraser {
            pixel_pitch_x_mm: px,
            pixel_pitch_y_mm: py,
        } => {
            let c = fy * py;
            let b1 = c / (fx * px) - 1.0;
            AnyLens::BrownFraser(BrownFraser::new(
                [c, cx * px, cy * py, 0.0, 0.0, 0.0, 0.0, 0.0, b1, 0.0],
                *px,
                *py,
                width_px,
                height_px,
            )?)
        }
    })
}

fn same_family(lens: &AnyLens, family: &ModelFamily) -> bool {
    match (lens, family) {
        (AnyLens::Pinhole(_), ModelFamily::Pinhole)
        | (AnyLens::KannalaBrandt(_), ModelFamily::KannalaBrandt)
        | (AnyLens::BrownFraser(_), ModelFamily::BrownFraser { .. }) => true,
        (AnyLens::OpenCv(m), ModelFamily::OpenCv(n)) => m.dist.len() == *n,
        _ => false,
    }
}

/// The least-squares plane of points: `(origin, E, thickness)` with the centroid as origin,
/// columns e1, e2 of `E` in the plane (e1 along the largest extent) and e3 its normal, and the
/// relative thickness `sqrt(λ_min / λ_max)` of the scatter matrix (0 for coplanar points);
/// `None` for fewer than 3 points or collinear ones.
fn best_fit_plane(points: &[Vector3<f64>]) -> Option<(Vector3<f64>, Matrix3<f64>, f64)> {
    if points.len() < 3 {
        return None;
    }
    let n = points.len() as f64;
    let c = points.iter().fold(Vector3::zeros(), |a, p| a + p / n);
    let mut s = Matrix3::zeros();
    for p in points {
        let d = p - c;
        s += d * d.transpose();
    }
    let eig = s.symmetric_eigen();
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let l: [f64; 3] = std::array::from_fn(|k| eig.eigenvalues[order[k]].max(0.0).sqrt());
    if l[0].is_nan() || l[0] <= 0.0 || l[1] <= 1e-9 * l[0] {
        return None;
    }
    let e1: Vector3<f64> = eig.eigenvectors.column(order[0]).into_owned();
    let e2: Vector3<f64> = eig.eigenvectors.column(order[1]).into_owned();
    let e3 = e1.cross(&e2);
    Some((c, Matrix3::from_columns(&[e1, e2, e3]), l[2] / l[0]))
}

/// The plane frame of coplanar points: `(origin, E)` with columns e1, e2 in the plane and e3
/// its normal, or `None` when the points are not coplanar (relative thickness > 1e-6).
fn plane_frame(points: &[Vector3<f64>]) -> Option<(Vector3<f64>, Matrix3<f64>)> {
    best_fit_plane(points)
        .filter(|(_, _, thick)| *thick <= 1e-6)
        .map(|(c, e, _)| (c, e))
}

struct Prepared {
    points: HashMap<u64, ObjectPoint>,
    /// For each image: (label, pixel, σ).
    obs: Vec<Vec<Observation>>,
}

fn validate(input: &CalibrationInput) -> Result<Prepared, CalibError> {
    if input.images.is_empty() {
        return Err(CalibError::NoImages);
    }
    for (name, v) in [("width_px", input.width_px), ("height_px", input.height_px)] {
        if v == 0 {
            return Err(CalibError::BadValue {
                field: name.into(),
                value: 0.0,
                expected: "a positive image size",
            });
        }
    }
    let mut points = HashMap::new();
    for p in &input.object_points {
        for (k, v) in p.xyz.iter().enumerate() {
            if p.status != PointStatus::Unknown {
                finite(|| format!("object point {} coordinate {k}", p.label), *v)?;
            }
        }
        if let PointStatus::Weighted { sigma } = p.status {
            for (k, s) in sigma.iter().enumerate() {
                if !(s.is_finite() && *s > 0.0) {
                    return Err(CalibError::BadValue {
                        field: format!("object point {} σ {k}", p.label),
                        value: *s,
                        expected: "a finite σ > 0",
                    });
                }
            }
        }
        if points.insert(p.label, *p).is_some() {
            return Err(CalibError::DuplicateLabel {
                label: p.label,
                context: "in the geometry".into(),
            });
        }
    }
    let mut obs = Vec::with_capacity(input.images.len());
    for (i, im) in input.images.iter().enumerate() {
        let mut seen = std::collections::HashSet::new();
        for o in &im.observations {
            let f = |c: &str| {
                format!(
                    "image {i} ({}) observation of point {}: {c}",
                    im.name, o.label
                )
            };
            finite(|| f("x"), o.x_px)?;
            finite(|| f("y"), o.y_px)?;
            if !(o.sigma_px.is_finite() && o.sigma_px > 0.0) {
                return Err(CalibError::BadValue {
                    field: f("sigma_px"),
                    value: o.sigma_px,
                    expected: "a finite σ > 0",
                });
            }
            if !points.contains_key(&o.label) {
                return Err(CalibError::UnknownLabel {
                    image: i,
                    name: im.name.clone(),
                    label: o.label,
                });
            }
            if !seen.insert(o.label) {
                return Err(CalibError::DuplicateLabel {
                    label: o.label,
                    context: format!("in image {i} ({})", im.name),
                });
            }
        }
        obs.push(im.observations.clone());
    }
    Ok(Prepared { points, obs })
}

fn is_known(p: &ObjectPoint) -> bool {
    p.status != PointStatus::Unknown
}

fn v3(a: [f64; 3]) -> Vector3<f64> {
    Vector3::new(a[0], a[1], a[2])
}

/// Initial intrinsics `[fx, fy, cx, cy]` from the known points.
fn initial_pinhole(
    input: &CalibrationInput,
    prep: &Prepared,
    plane: Option<&(Vector3<f64>, Matrix3<f64>)>,
) -> Result<[f64; 4], CalibError> {
    let (w, h) = (f64::from(input.width_px), f64::from(input.height_px));
    let mut homs = Vec::new();
    let mut ks: Vec<[f64; 4]> = Vec::new();
    for obs in &prep.obs {
        let known: Vec<(Vector3<f64>, Point2<f64>)> = obs
            .iter()
            .filter_map(|o| {
                let p = prep.points.get(&o.label)?;
                is_known(p).then(|| (v3(p.xyz), Point2::new(o.x_px, o.y_px)))
            })
            .collect();
        match plane {
            Some((c, e)) if known.len() >= 4 => {
                let src: Vec<Point2<f64>> = known
                    .iter()
                    .map(|(x, _)| {
                        let a = e.transpose() * (x - c);
                        Point2::new(a.x, a.y)
                    })
                    .collect();
                let dst: Vec<Point2<f64>> = known.iter().map(|(_, q)| *q).collect();
                if let Ok(hm) = homography(&src, &dst) {
                    homs.push(hm);
                }
            }
            None if known.len() >= 6 => {
                let (wp, q): (Vec<_>, Vec<_>) = known.into_iter().unzip();
                if let Ok((k, _, _)) = dlt(&wp, &q).and_then(|p| decompose_projection(&p)) {
                    ks.push([k[(0, 0)], k[(1, 1)], k[(0, 2)], k[(1, 2)]]);
                }
            }
            _ => {}
        }
    }
    if plane.is_some() {
        return zhang_intrinsics(&homs, w, h);
    }
    if ks.is_empty() {
        return Err(CalibError::Initialisation {
            reason: "no image sees ≥ 6 non-coplanar known points for the DLT".into(),
        });
    }
    let mut out = [0.0; 4];
    for (i, o) in out.iter_mut().enumerate() {
        let mut v: Vec<f64> = ks.iter().map(|k| k[i]).collect();
        v.sort_by(f64::total_cmp);
        *o = v[v.len() / 2];
    }
    Ok(out)
}

/// The initial Kannala–Brandt lens: the pinhole start `k` (Zhang or DLT) when it succeeded
/// and unprojects every observation, otherwise OpenCV's `fisheye::calibrate` start,
/// f = max(W, H)/π (an equidistant lens whose image diagonal sees about ±90°… for a 4:3
/// imager) with the principal point at the image centre: a pinhole fitted to a strongly
/// distorted image can put the outer points beyond 90° from the axis, where the undistorted
/// model cannot unproject them.
fn fisheye_start(
    input: &CalibrationInput,
    prep: &Prepared,
    k: Result<[f64; 4], CalibError>,
) -> Result<AnyLens, CalibError> {
    let (w, h) = (input.width_px, input.height_px);
    if let Ok(k) = k {
        let lens = lens_from_pinhole(&input.model, k, w, h)?;
        let all = prep
            .obs
            .iter()
            .flatten()
            .all(|o| lens.unproject(&Point2::new(o.x_px, o.y_px)).is_ok());
        if all {
            return Ok(lens);
        }
    }
    let (wf, hf) = (f64::from(w), f64::from(h));
    let f = wf.max(hf) / std::f64::consts::PI;
    lens_from_pinhole(
        &input.model,
        [f, f, (wf - 1.0) / 2.0, (hf - 1.0) / 2.0],
        w,
        h,
    )
}

/// The extent of a flat board in world x and y, for the warp factors.
struct WarpGeometry {
    x_range: [f64; 2],
    y_range: [f64; 2],
}

impl WarpGeometry {
    fn factors(&self, x: &Vector3<f64>) -> [f64; 2] {
        warp_factors(x.x, x.y, self.x_range, self.y_range)
    }
}

/// Checks that the observed object points form a flat board in a plane z = const (all fixed)
/// and returns its extent.
fn warp_geometry(
    input: &CalibrationInput,
    xyz: &HashMap<u64, Vector3<f64>>,
) -> Result<WarpGeometry, CalibError> {
    let mut pts = Vec::new();
    for p in &input.object_points {
        if !xyz.contains_key(&p.label) {
            continue;
        }
        if p.status != PointStatus::Fixed {
            return Err(CalibError::Unsupported {
                what: format!(
                    "the board warp needs every board point fixed; point {} is not",
                    p.label
                ),
            });
        }
        pts.push(v3(p.xyz));
    }
    let (mut lo, mut hi) = (
        Vector3::repeat(f64::INFINITY),
        Vector3::repeat(f64::NEG_INFINITY),
    );
    for p in &pts {
        lo = lo.inf(p);
        hi = hi.sup(p);
    }
    let extent = (hi.x - lo.x).max(hi.y - lo.y);
    if pts.is_empty() || extent.is_nan() || extent <= 0.0 || hi.z - lo.z > 1e-9 * extent {
        return Err(CalibError::Unsupported {
            what: format!(
                "the board warp needs a flat board in a plane z = const of the world frame (z spans {:e}, x and y span {:e})",
                hi.z - lo.z,
                extent
            ),
        });
    }
    Ok(WarpGeometry {
        x_range: [lo.x, hi.x],
        y_range: [lo.y, hi.y],
    })
}

/// Initial pose of one image from its known points, then refined by LM with the lens fixed.
fn initial_pose(
    lens: &AnyLens,
    image: usize,
    name: &str,
    obs: &[Observation],
    prep: &Prepared,
    plane: Option<&(Vector3<f64>, Matrix3<f64>)>,
) -> Result<[f64; 6], CalibError> {
    let known: Vec<(Vector3<f64>, Observation)> = obs
        .iter()
        .filter_map(|o| {
            let p = prep.points.get(&o.label)?;
            is_known(p).then(|| (v3(p.xyz), *o))
        })
        .collect();
    let opts = SolverOptions {
        max_iterations: 100,
        ..SolverOptions::default()
    };
    Ok(resect_known(lens, image, name, &known, plane, &opts)?.0)
}

/// Closed-form pose (homography in the plane frame `plane`, or DLT) from known points in
/// normalised coordinates, then LM on the pose alone with the lens fixed. Returns the pose
/// `[r, t]` and the LM summary (`None` when the LM could not start: the closed form is kept).
fn resect_known(
    lens: &AnyLens,
    image: usize,
    name: &str,
    known: &[(Vector3<f64>, Observation)],
    plane: Option<&(Vector3<f64>, Matrix3<f64>)>,
    opts: &SolverOptions,
) -> Result<([f64; 6], Option<Summary>), CalibError> {
    let (needed, why) = if plane.is_some() {
        (4, "planar resection by homography")
    } else {
        (6, "non-planar resection by DLT")
    };
    if known.len() < needed {
        return Err(CalibError::ImageTooFewPoints {
            image,
            name: name.to_string(),
            found: known.len(),
            needed,
            why,
        });
    }
    let mut norm = Vec::with_capacity(known.len());
    for (_, o) in known {
        let n = lens.unproject(&Point2::new(o.x_px, o.y_px)).map_err(|e| {
            CalibError::Initialisation {
                reason: format!(
                    "image {image} ({name}): cannot unproject point {}: {e}",
                    o.label
                ),
            }
        })?;
        norm.push(n);
    }
    // Closed-form starts: the homography in the points' plane when they are coplanar;
    // otherwise the DLT and, when the points are close to a plane (a ground control field, a
    // flat cage face), the homography in their best-fit plane as well. The DLT of few,
    // nearly coplanar points is ill-conditioned: its pose can be far off (even behind the
    // camera) and the LM may need hundreds of iterations from it or stop in a wrong
    // minimum; the planar approximation is then a good start. Each start is refined by LM
    // on the pose and the one with the lowest cost is kept.
    let plane_start = |c: &Vector3<f64>, e: &Matrix3<f64>| -> Result<_, CalibError> {
        let src: Vec<Point2<f64>> = known
            .iter()
            .map(|(x, _)| {
                let a = e.transpose() * (x - c);
                Point2::new(a.x, a.y)
            })
            .collect();
        let hm = homography(&src, &norm)?;
        let (rp, tp) = pose_from_homography(&hm)?;
        let r = rp * e.transpose();
        Ok((r, tp - r * c))
    };
    let mut starts: Vec<Result<RotTrans, CalibError>> = Vec::new();
    if let Some((c, e)) = plane {
        starts.push(plane_start(c, e));
    } else {
        let wp: Vec<Vector3<f64>> = known.iter().map(|(x, _)| *x).collect();
        starts.push(
            dlt(&wp, &norm)
                .and_then(|p| decompose_projection(&p))
                .map(|(_, r, t)| (r, t)),
        );
        if let Some((c, e, thick)) = best_fit_plane(&wp) {
            if thick < NEAR_PLANAR_THICKNESS {
                starts.push(plane_start(&c, &e));
            }
        }
    }
    let mut best: Option<([f64; 6], Option<Summary>, f64)> = None;
    let mut first_error = None;
    for start in starts {
        let (r, t) = match start {
            Ok(rt) => rt,
            Err(e) => {
                first_error.get_or_insert(e);
                continue;
            }
        };
        let rv = angle_axis_from_rotation(&r);
        let pose0 = [rv.x, rv.y, rv.z, t.x, t.y, t.z];
        let (pose, summary) = match refine_pose(lens, known, pose0, opts) {
            Ok(v) => v,
            Err(e) => {
                first_error.get_or_insert(e);
                continue;
            }
        };
        // A start whose points cannot be projected ranks last (but is still a usable start
        // when nothing better exists).
        let cost = summary.as_ref().map_or(f64::INFINITY, |s| s.final_cost);
        if best.as_ref().is_none_or(|b| cost < b.2) {
            best = Some((pose, summary, cost));
        }
    }
    match (best, first_error) {
        (Some((pose, summary, _)), _) => Ok((pose, summary)),
        (None, Some(e)) => Err(e),
        (None, None) => Err(CalibError::Initialisation {
            reason: format!("image {image} ({name}): no closed-form pose"),
        }),
    }
}

/// A rotation `cam_from_world` and its translation.
type RotTrans = (Matrix3<f64>, Vector3<f64>);

/// Relative thickness (√(λ_min/λ_max) of the points' scatter) below which a non-planar
/// resection also starts from the homography in the points' best-fit plane.
const NEAR_PLANAR_THICKNESS: f64 = 0.1;

/// LM on the pose alone (the lens fixed) from `pose`: the refined pose and the summary, or
/// the start and `None` when a point cannot be projected at the start.
fn refine_pose(
    lens: &AnyLens,
    known: &[(Vector3<f64>, Observation)],
    mut pose: [f64; 6],
    opts: &SolverOptions,
) -> Result<([f64; 6], Option<Summary>), CalibError> {
    let mut pr = Problem::new();
    let ib = pr.add_block(lens.params());
    pr.set_constant(ib, true)?;
    let pb = pr.add_block(pose.to_vec());
    for (x, o) in known {
        pr.add_residual(
            Reprojection::new(lens.clone(), [o.x_px, o.y_px], Some(*x)),
            &[ib, pb],
            Sigma::Uniform(o.sigma_px),
            None,
        )?;
    }
    match solve(&mut pr, opts) {
        Ok(sol) => {
            let v = pr.values(pb)?;
            if v.iter().all(|x| x.is_finite()) {
                pose.copy_from_slice(v);
            }
            Ok((pose, Some(sol.summary)))
        }
        // A pose whose points project badly with the initial lens is still a usable start.
        Err(AdjustError::InitialEvaluation { .. }) => Ok((pose, None)),
        Err(e) => Err(e.into()),
    }
}

/// What [`admit_deferred`] needs of the bundle being built.
struct DeferContext<'a> {
    input: &'a CalibrationInput,
    /// Residual → (image index, or `None` for a control-point prior; point label).
    observation_of: &'a HashMap<ResidualId, (Option<usize>, u64)>,
    /// Adjustable (weighted or unknown) object points → their blocks.
    point_blocks: &'a BTreeMap<u64, BlockId>,
    pose_blocks: &'a [BlockId],
    lens_block: BlockId,
    lens: &'a AnyLens,
    solver: &'a SolverOptions,
}

/// Makes every observation of the bundle evaluable before the adjustment proper starts.
///
/// Observations whose residual cannot be evaluated at the initial parameters (the point
/// behind the camera or outside the lens model's domain: a poor closed-form pose, an unknown
/// point intersected on the wrong side of its cameras from one such pose) are deferred: a
/// first adjustment runs without them, and without every observation of the adjustable
/// points they touch (those points, and poses left with fewer than 3 observations, are held).
/// Then the unknown points among them are intersected anew from the adjusted poses and lens,
/// the held blocks are released and all observations are active again, so the adjustment
/// proper (and its statistics) uses every observation. Returns the deferred observations
/// (image name, label), in image order; empty (and nothing done) when all can be evaluated.
///
/// # Errors
/// [`CalibError::Initialisation`] when an observation still cannot be evaluated after the
/// first adjustment (named by image and point), or the first adjustment fails.
fn admit_deferred(
    pr: &mut Problem,
    cx: DeferContext<'_>,
) -> Result<Vec<(String, u64)>, CalibError> {
    let mut bad: Vec<(ResidualId, usize, u64)> = cx
        .observation_of
        .iter()
        .filter_map(|(&r, &(img, label))| Some((r, img?, label)))
        .filter(|(r, _, _)| pr.whitened_residual(*r).is_none())
        .collect();
    if bad.is_empty() {
        return Ok(Vec::new());
    }
    bad.sort_by_key(|(r, _, _)| r.index());
    let held_points: BTreeMap<u64, BlockId> = bad
        .iter()
        .filter_map(|(_, _, l)| cx.point_blocks.get(l).map(|b| (*l, *b)))
        .collect();
    // The residuals left out of the first adjustment.
    let mut out_first: Vec<ResidualId> = bad.iter().map(|(r, _, _)| *r).collect();
    for (&r, &(img, label)) in cx.observation_of {
        if img.is_some() && held_points.contains_key(&label) && !out_first.contains(&r) {
            out_first.push(r);
        }
    }
    out_first.sort_by_key(|r| r.index());
    for &r in &out_first {
        pr.set_residual_active(r, false)?;
    }
    let mut active_per_image = vec![0usize; cx.pose_blocks.len()];
    for (&r, &(img, _)) in cx.observation_of {
        if let Some(i) = img {
            if pr.is_residual_active(r) {
                active_per_image[i] += 1;
            }
        }
    }
    let mut held: Vec<BlockId> = held_points.values().copied().collect();
    for (i, &n) in active_per_image.iter().enumerate() {
        if n < 3 {
            held.push(cx.pose_blocks[i]);
        }
    }
    let was_constant: Vec<bool> = held
        .iter()
        .map(|&b| pr.is_constant(b))
        .collect::<Result<_, _>>()?;
    for &b in &held {
        pr.set_constant(b, true)?;
    }
    solve(pr, cx.solver).map_err(|e| CalibError::Initialisation {
        reason: format!(
            "the adjustment without the {} observation(s) that cannot be evaluated at the start failed: {e}",
            bad.len()
        ),
    })?;
    // Intersect the held unknown points anew with the adjusted poses and lens.
    let mut lens = cx.lens.clone();
    lens.set_params(pr.values(cx.lens_block)?)?;
    for (&label, &b) in &held_points {
        let unknown = cx
            .input
            .object_points
            .iter()
            .any(|p| p.label == label && p.status == PointStatus::Unknown);
        if !unknown {
            continue;
        }
        let mut views: Vec<View> = Vec::new();
        for (i, im) in cx.input.images.iter().enumerate() {
            let Some(o) = im.observations.iter().find(|o| o.label == label) else {
                continue;
            };
            let Ok(n) = lens.unproject(&Point2::new(o.x_px, o.y_px)) else {
                continue;
            };
            let v = pr.values(cx.pose_blocks[i])?;
            views.push((
                rotation_from_angle_axis(&Vector3::new(v[0], v[1], v[2])),
                Vector3::new(v[3], v[4], v[5]),
                n,
            ));
        }
        if let Some(x) = triangulate(&views) {
            pr.set_values(b, &[x.x, x.y, x.z])?;
        }
    }
    for (&b, &c) in held.iter().zip(&was_constant) {
        pr.set_constant(b, c)?;
    }
    for &r in &out_first {
        pr.set_residual_active(r, true)?;
    }
    let mut all: Vec<(ResidualId, usize, u64)> = cx
        .observation_of
        .iter()
        .filter_map(|(&r, &(img, label))| Some((r, img?, label)))
        .collect();
    all.sort_by_key(|(r, _, _)| r.index());
    for (r, i, label) in all {
        {
            if pr.whitened_residual(r).is_none() {
                return Err(CalibError::Initialisation {
                    reason: format!(
                        "image {i} ({}): point {label} cannot be projected even after a first adjustment without the observations that could not be evaluated at the start (a point behind the camera or outside the lens model's domain)",
                        cx.input.images[i].name
                    ),
                });
            }
        }
    }
    Ok(bad
        .iter()
        .map(|&(_, i, l)| (cx.input.images[i].name.clone(), l))
        .collect())
}

/// The result of [`resect`]: the pose of one image.
#[derive(Debug, Clone, Serialize)]
pub struct Resection {
    /// `cam_from_world` rotation as angle-axis (rad); p_cam = R·p_world + t (camera x right,
    /// y down, z forward).
    pub rvec_rad: [f64; 3],
    /// `cam_from_world` translation (object units).
    pub t: [f64; 3],
    /// The rotation matrix R (row-major rows).
    pub rotation: [[f64; 3]; 3],
    /// RMS sqrt(Σ|e|²/n) of the reprojection residuals, px.
    pub rms_reprojection_px: f64,
    /// Residuals (projected − observed), px, in the order of the observations.
    pub residuals: Vec<PointResidual>,
    /// The LM summary of the pose refinement.
    pub summary: Summary,
}

/// Single-image space resection (perspective-n-point) with a fixed lens: the pose
/// `cam_from_world` that minimises the reprojection error of the observed object points, as
/// OpenCV's `solvePnP(SOLVEPNP_ITERATIVE)`.
///
/// Initialisation: for coplanar points (relative thickness ≤ 1e-6) a homography in the
/// points' plane, otherwise the normalised DLT, both on the lens's unprojected (normalised)
/// pixels; then Levenberg–Marquardt on the six pose parameters, residuals whitened by each
/// observation's σ. Observations are matched to `object_points` by label; points with
/// [`PointStatus::Unknown`] are not used. Pixels in the OpenCV convention, world frame and
/// unit those of the object points.
///
/// # Errors
/// [`CalibError`] for non-finite values, σ ≤ 0, unknown or duplicate labels, fewer than 4
/// coplanar (6 non-coplanar) known points, a pixel the lens cannot unproject, a degenerate
/// closed form, or a solver failure.
///
/// ```
/// use boresight::calib::{resect, ObjectPoint, Observation, PointStatus};
/// use boresight::camera::{AnyLens, LensModel, Pinhole};
/// use nalgebra::Vector3;
/// let lens = AnyLens::Pinhole(Pinhole::new(800.0, 800.0, 320.0, 240.0).unwrap());
/// let pts: Vec<ObjectPoint> = (0..12u64)
///     .map(|k| ObjectPoint { label: k, xyz: [(k % 4) as f64, (k / 4) as f64, 0.0],
///                            status: PointStatus::Fixed })
///     .collect();
/// let t = Vector3::new(-1.5, -1.0, 8.0);
/// let obs: Vec<Observation> = pts
///     .iter()
///     .map(|p| {
///         let q = lens.project(&(Vector3::from(p.xyz) + t)).unwrap();
///         Observation { label: p.label, x_px: q.x, y_px: q.y, sigma_px: 1.0 }
///     })
///     .collect();
/// let r = resect(&lens, &pts, &obs).unwrap();
/// assert!((r.t[2] - 8.0).abs() < 1e-9 && r.rvec_rad[0].abs() < 1e-9);
/// ```
pub fn resect(
    lens: &AnyLens,
    object_points: &[ObjectPoint],
    observations: &[Observation],
) -> Result<Resection, CalibError> {
    let mut points: HashMap<u64, ObjectPoint> = HashMap::new();
    for p in object_points {
        if points.insert(p.label, *p).is_some() {
            return Err(CalibError::DuplicateLabel {
                label: p.label,
                context: "in the object points".into(),
            });
        }
    }
    let mut seen = std::collections::HashSet::new();
    let mut known: Vec<(Vector3<f64>, Observation)> = Vec::with_capacity(observations.len());
    for o in observations {
        let f = |c: &str| format!("observation of point {}: {c}", o.label);
        finite(|| f("x"), o.x_px)?;
        finite(|| f("y"), o.y_px)?;
        if !(o.sigma_px.is_finite() && o.sigma_px > 0.0) {
            return Err(CalibError::BadValue {
                field: f("sigma_px"),
                value: o.sigma_px,
                expected: "a finite σ > 0",
            });
        }
        if !seen.insert(o.label) {
            return Err(CalibError::DuplicateLabel {
                label: o.label,
                context: "in the observations".into(),
            });
        }
        let Some(p) = points.get(&o.label) else {
            return Err(CalibError::UnknownLabel {
                image: 0,
                name: "resection".into(),
                label: o.label,
            });
        };
        if is_known(p) {
            for (k, v) in p.xyz.iter().enumerate() {
                finite(|| format!("object point {} coordinate {k}", p.label), *v)?;
            }
            known.push((v3(p.xyz), *o));
        }
    }
    let xyz: Vec<Vector3<f64>> = known.iter().map(|(x, _)| *x).collect();
    let plane = if xyz.len() >= 3 {
        plane_frame(&xyz)
    } else {
        None
    };
    let opts = CalibrationOptions::default().solver;
    let (pose, summary) = resect_known(lens, 0, "resection", &known, plane.as_ref(), &opts)?;
    let Some(summary) = summary else {
        return Err(CalibError::Initialisation {
            reason: "the closed-form pose does not project the points".into(),
        });
    };
    let r = rotation_from_angle_axis(&Vector3::new(pose[0], pose[1], pose[2]));
    let t = Vector3::new(pose[3], pose[4], pose[5]);
    let mut residuals = Vec::with_capacity(known.len());
    let mut ss = 0.0;
    for (x, o) in &known {
        let q = lens
            .project(&(r * x + t))
            .map_err(|e| CalibError::Degenerate {
                reason: format!(
                    "point {} does not project after the resection: {e}",
                    o.label
                ),
            })?;
        let (ex, ey) = (q.x - o.x_px, q.y - o.y_px);
        ss += ex * ex + ey * ey;
        residuals.push(PointResidual {
            label: o.label,
            ex_px: ex,
            ey_px: ey,
        });
    }
    Ok(Resection {
        rvec_rad: [pose[0], pose[1], pose[2]],
        t: [pose[3], pose[4], pose[5]],
        rotation: [
            [r[(0, 0)], r[(0, 1)], r[(0, 2)]],
            [r[(1, 0)], r[(1, 1)], r[(1, 2)]],
            [r[(2, 0)], r[(2, 1)], r[(2, 2)]],
        ],
        rms_reprojection_px: (ss / known.len().max(1) as f64).sqrt(),
        residuals,
        summary,
    })
}

/// Self-calibrates a camera: closed-form initialisation (Zhang for planar known points, DLT for
/// non-planar ones, unless an initial lens is given), resection of every image (homography or
/// DLT, then LM on the pose), forward intersection of unknown points, then the bundle over
/// intrinsics, poses and adjustable points, and its statistics.
///
/// Frames and units: world = the object points' frame; poses are `cam_from_world` (camera x
/// right, y down, z forward); pixels in the OpenCV convention.
///
/// # Errors
/// [`CalibError`] for invalid input (NaN, σ ≤ 0, unknown labels, duplicates), images with too few
/// known points, unknown points seen once, unknown parameter names, degenerate geometry (e.g. a
/// single view of a plane, or parameters the data cannot separate: singular normal equations),
/// and solver failures.
pub fn calibrate(input: &CalibrationInput) -> Result<CalibrationOutput, CalibError> {
    let prep = validate(input)?;
    let opts = &input.options;
    let known_xyz: Vec<Vector3<f64>> = input
        .object_points
        .iter()
        .filter(|p| is_known(p))
        .map(|p| v3(p.xyz))
        .collect();
    if known_xyz.len() < 4 {
        return Err(CalibError::Degenerate {
            reason: format!(
                "{} known (fixed or weighted) object points: at least 4 are needed",
                known_xyz.len()
            ),
        });
    }
    let plane = plane_frame(&known_xyz);
    let lens = match &opts.initial_lens {
        Some(l) => {
            if !same_family(l, &input.model) {
                return Err(CalibError::Initialisation {
                    reason: format!(
                        "initial lens {} is not of the requested family",
                        l.model_name()
                    ),
                });
            }
            l.clone()
        }
        None => {
            let k = initial_pinhole(input, &prep, plane.as_ref());
            if input.model == ModelFamily::KannalaBrandt {
                fisheye_start(input, &prep, k)?
            } else {
                lens_from_pinhole(&input.model, k?, input.width_px, input.height_px)?
            }
        }
    };
    let specs = lens.param_specs();
    let mut fixed_idx = Vec::new();
    for name in &opts.fixed_params {
        match specs.iter().position(|s| s.name == name) {
            Some(i) => fixed_idx.push(i),
            None => {
                return Err(CalibError::UnknownParameter {
                    model: lens.model_name(),
                    name: name.clone(),
                    known: specs.iter().map(|s| s.name).collect::<Vec<_>>().join(", "),
                })
            }
        }
    }
    // Resection of every image.
    let mut poses = Vec::with_capacity(prep.obs.len());
    for (i, obs) in prep.obs.iter().enumerate() {
        poses.push(initial_pose(
            &lens,
            i,
            &input.images[i].name,
            obs,
            &prep,
            plane.as_ref(),
        )?);
    }
    // Forward intersection of unknown points.
    let mut xyz: HashMap<u64, Vector3<f64>> = HashMap::new();
    let mut rays: HashMap<u64, Vec<View>> = HashMap::new();
    for (obs, pose) in prep.obs.iter().zip(&poses) {
        let r = rotation_from_angle_axis(&Vector3::new(pose[0], pose[1], pose[2]));
        let t = Vector3::new(pose[3], pose[4], pose[5]);
        for o in obs {
            if prep.points.get(&o.label).is_some_and(|p| !is_known(p)) {
                if let Ok(n) = lens.unproject(&Point2::new(o.x_px, o.y_px)) {
                    rays.entry(o.label).or_default().push((r, t, n));
                }
            }
        }
    }
    let mut seen_in: HashMap<u64, usize> = HashMap::new();
    for obs in &prep.obs {
        for o in obs {
            *seen_in.entry(o.label).or_default() += 1;
        }
    }
    for p in &input.object_points {
        if is_known(p) {
            xyz.insert(p.label, v3(p.xyz));
            continue;
        }
        let v = rays.get(&p.label).map(Vec::as_slice).unwrap_or(&[]);
        let nrays = seen_in.get(&p.label).copied().unwrap_or(0);
        if nrays == 0 {
            continue; // never observed: not part of the problem
        }
        let x = triangulate(v).ok_or(CalibError::PointTooFewRays {
            label: p.label,
            rays: nrays,
        })?;
        xyz.insert(p.label, x);
    }
    // The bundle.
    let mut pr = Problem::new();
    let ib = pr.add_block(lens.params());
    if !fixed_idx.is_empty() {
        pr.fix_parameters(ib, &fixed_idx)?;
    }
    // Poses are eliminated by the Schur complement (as points are) when asked and when no
    // adjustable object point shares their residuals.
    let eliminate_poses = opts.eliminate_poses
        && !input
            .object_points
            .iter()
            .any(|p| p.status != PointStatus::Fixed && xyz.contains_key(&p.label));
    let pbs: Vec<BlockId> = poses
        .iter()
        .map(|p| {
            if eliminate_poses {
                pr.add_point_block(p.to_vec())
            } else {
                pr.add_block(p.to_vec())
            }
        })
        .collect();
    let mut point_blocks: BTreeMap<u64, BlockId> = BTreeMap::new();
    // Which observation each residual block is: (image index or None for a control-point
    // prior, point label); for the data-snooping report.
    let mut observation_of: HashMap<ResidualId, (Option<usize>, u64)> = HashMap::new();
    for p in &input.object_points {
        let Some(x) = xyz.get(&p.label) else { continue };
        match p.status {
            PointStatus::Fixed => {}
            PointStatus::Weighted { sigma } => {
                let b = pr.add_point_block(vec![x.x, x.y, x.z]);
                let rid = pr.add_prior(b, &[0, 1, 2], &p.xyz, &sigma)?;
                observation_of.insert(rid, (None, p.label));
                point_blocks.insert(p.label, b);
            }
            PointStatus::Unknown => {
                point_blocks.insert(p.label, pr.add_point_block(vec![x.x, x.y, x.z]));
            }
        }
    }
    let brown = match (&lens, opts.residual_space) {
        (_, ResidualSpace::Image) => None,
        (AnyLens::BrownFraser(b), ResidualSpace::Corrected) => Some(b.clone()),
        (l, ResidualSpace::Corrected) => {
            return Err(CalibError::Unsupported {
                what: format!(
                    "the corrected residual space needs the brown_fraser model, not {}",
                    l.model_name()
                ),
            })
        }
    };
    let warp = if opts.board_warp {
        if brown.is_some() {
            return Err(CalibError::Unsupported {
                what: "the board warp needs the image residual space".into(),
            });
        }
        let info = warp_geometry(input, &xyz)?;
        Some((pr.add_block(vec![0.0, 0.0]), info))
    } else {
        None
    };
    let mut n_points = 0usize;
    for (i, (obs, &pb)) in prep.obs.iter().zip(&pbs).enumerate() {
        for o in obs {
            n_points += 1;
            let q = [o.x_px, o.y_px];
            let adjustable = point_blocks.get(&o.label).copied();
            let fixed = if adjustable.is_some() {
                None
            } else {
                xyz.get(&o.label).copied()
            };
            let (func, blocks): (Box<dyn Residual>, Vec<BlockId>) = match (&brown, &warp, fixed) {
                (_, Some((wb, info)), Some(x)) => (
                    Box::new(WarpedBoardReprojection::new(
                        lens.clone(),
                        q,
                        x,
                        info.factors(&x),
                    )),
                    vec![ib, pb, *wb],
                ),
                (Some(b), _, _) => (Box::new(CorrectedReprojection::new(b, q, fixed)), vec![]),
                (None, _, _) => (Box::new(Reprojection::new(lens.clone(), q, fixed)), vec![]),
            };
            let blocks = match (blocks.is_empty(), adjustable) {
                (false, _) => blocks,
                (true, Some(b)) => vec![ib, pb, b],
                (true, None) => vec![ib, pb],
            };
            let rid =
                pr.add_boxed_residual(func, &blocks, Sigma::Uniform(o.sigma_px), opts.loss)?;
            observation_of.insert(rid, (Some(i), o.label));
        }
    }
    let deferred_observations = admit_deferred(
        &mut pr,
        DeferContext {
            input,
            observation_of: &observation_of,
            point_blocks: &point_blocks,
            pose_blocks: &pbs,
            lens_block: ib,
            lens: &lens,
            solver: &opts.solver,
        },
    )?;
    let (sol, rejections) = match opts.data_snooping {
        None => (solve(&mut pr, &opts.solver)?, Vec::new()),
        Some(critical_value) => {
            let report = data_snooping(
                &mut pr,
                &SnoopingOptions {
                    critical_value,
                    solver: opts.solver.clone(),
                    ..SnoopingOptions::default()
                },
            )?;
            (report.solution, report.rejected)
        }
    };
    let rejected_ids: HashMap<(Option<usize>, u64), &crate::adjust::Rejection> = rejections
        .iter()
        .filter_map(|r| observation_of.get(&r.residual).map(|&k| (k, r)))
        .collect();
    // Names of the non-point parameters (and of point coordinates, for diagnoses).
    let pose_names = ["r_x", "r_y", "r_z", "t_x", "t_y", "t_z"];
    let label_of: HashMap<BlockId, u64> = point_blocks.iter().map(|(l, b)| (*b, *l)).collect();
    let warp_block = warp.as_ref().map(|(b, _)| *b);
    let name_of = |b: BlockId, k: usize| -> String {
        if Some(b) == warp_block {
            format!("board warp {}", if k == 0 { "w_x" } else { "w_y" })
        } else if b == ib {
            specs
                .get(k)
                .map_or_else(|| format!("lens {k}"), |s| s.name.to_string())
        } else if let Some(label) = label_of.get(&b) {
            format!(
                "object point {label} {}",
                ["X", "Y", "Z"].get(k).unwrap_or(&"?")
            )
        } else {
            let i = pbs.iter().position(|&x| x == b).unwrap_or(usize::MAX);
            let nm = input.images.get(i).map_or("?", |im| im.name.as_str());
            format!("image {i} ({nm}) {}", pose_names.get(k).unwrap_or(&"?"))
        }
    };
    let stats = statistics(
        &pr,
        &StatisticsOptions {
            correlation_threshold: opts.correlation_threshold,
            ..StatisticsOptions::default()
        },
    )
    .map_err(|e| match e {
        AdjustError::Singular { parameters, .. } if !parameters.is_empty() => {
            CalibError::Undetermined {
                parameters: parameters.iter().map(|p| name_of(p.block, p.index)).collect(),
                hint: "the images cannot separate these parameters (e.g. coplanar control with a full distortion model, or too few or too similar views); fix some of them (--fix) or add views at other distances and angles".into(),
            }
        }
        AdjustError::Singular { reason, .. } => CalibError::Degenerate {
            reason: format!(
                "the normal equations are singular ({reason}): the images cannot determine all free parameters (e.g. coplanar control seen from too few or too similar views with a full distortion model); fix parameters or add views"
            ),
        },
        AdjustError::NoRedundancy { .. } => CalibError::Degenerate {
            reason: format!("no redundancy: {e}"),
        },
        e => CalibError::Adjust(e),
    })?;
    let mut cam_lens = lens.clone();
    cam_lens.set_params(pr.values(ib)?)?;
    let s0 = stats.sigma0;
    let mut sig: HashMap<(BlockId, usize), f64> = HashMap::new();
    for (p, s) in stats.parameters.iter().zip(&stats.sigmas) {
        sig.insert((p.block, p.index), s * s0);
    }
    let covariance = {
        let index: HashMap<(BlockId, usize), usize> = stats
            .parameters
            .iter()
            .enumerate()
            .map(|(k, p)| ((p.block, p.index), k))
            .collect();
        IntrinsicsPoseCovariance {
            intrinsics: (0..specs.len())
                .map(|k| index.get(&(ib, k)).copied())
                .collect(),
            poses: pbs
                .iter()
                .map(|&pb| std::array::from_fn(|k| index.get(&(pb, k)).copied()))
                .collect(),
            size: stats.parameters.len(),
            matrix: stats.cofactor.iter().map(|q| q * s0 * s0).collect(),
        }
    };
    if eliminate_poses {
        for (b, sg) in &stats.point_sigmas {
            if pbs.contains(b) {
                for (k, s) in sg.iter().enumerate() {
                    sig.insert((*b, k), s * s0);
                }
            }
        }
    }
    let values = cam_lens.params();
    let intrinsics = specs
        .iter()
        .enumerate()
        .map(|(k, s)| ParamEstimate {
            name: s.name,
            value: values[k],
            sigma: sig.get(&(ib, k)).copied(),
        })
        .collect();
    let high_correlations = stats
        .high_correlations
        .iter()
        .map(|c| NamedCorrelation {
            a: name_of(c.a.block, c.a.index),
            b: name_of(c.b.block, c.b.index),
            rho: c.rho,
        })
        .collect();
    let mut out_poses = Vec::with_capacity(pbs.len());
    for (i, &pb) in pbs.iter().enumerate() {
        let v = pr.values(pb)?;
        let r = rotation_from_angle_axis(&Vector3::new(v[0], v[1], v[2]));
        let mut sigma = [0.0; 6];
        for (k, s) in sigma.iter_mut().enumerate() {
            *s = sig.get(&(pb, k)).copied().unwrap_or(0.0);
        }
        out_poses.push(ImagePose {
            name: input.images[i].name.clone(),
            rvec_rad: [v[0], v[1], v[2]],
            t: [v[3], v[4], v[5]],
            rotation: [
                [r[(0, 0)], r[(0, 1)], r[(0, 2)]],
                [r[(1, 0)], r[(1, 1)], r[(1, 2)]],
                [r[(2, 0)], r[(2, 1)], r[(2, 2)]],
            ],
            sigma,
        });
    }
    let board_warp = match &warp {
        Some((wb, _)) => {
            let v = pr.values(*wb)?;
            Some(BoardWarpEstimate {
                value: [v[0], v[1]],
                sigma: [
                    sig.get(&(*wb, 0)).copied().unwrap_or(0.0),
                    sig.get(&(*wb, 1)).copied().unwrap_or(0.0),
                ],
            })
        }
        None => None,
    };
    let mut object_points = BTreeMap::new();
    for (label, x) in &xyz {
        let x = match (point_blocks.get(label), &warp, &board_warp) {
            (Some(&b), _, _) => {
                let v = pr.values(b)?;
                [v[0], v[1], v[2]]
            }
            (None, Some((_, info)), Some(w)) => {
                let f = info.factors(x);
                [x.x, x.y, x.z + w.value[0] * f[0] + w.value[1] * f[1]]
            }
            _ => [x.x, x.y, x.z],
        };
        object_points.insert(*label, x);
    }
    let mut object_point_sigmas = BTreeMap::new();
    for (b, sg) in &stats.point_sigmas {
        if let Some(label) = label_of.get(b) {
            if sg.len() == 3 {
                object_point_sigmas.insert(*label, [sg[0] * s0, sg[1] * s0, sg[2] * s0]);
            }
        }
    }
    // Residuals, px.
    let mut residuals = Vec::with_capacity(pbs.len());
    let mut per_image_rms_px = Vec::with_capacity(pbs.len());
    let mut total = 0.0;
    let mut n_used = 0usize;
    let mut rejected_residual_px: HashMap<(Option<usize>, u64), [f64; 2]> = HashMap::new();
    for (i, obs) in prep.obs.iter().enumerate() {
        let v = &out_poses[i];
        let r = rotation_from_angle_axis(&v3(v.rvec_rad));
        let t = v3(v.t);
        let mut res = Vec::with_capacity(obs.len());
        let mut ss = 0.0;
        let mut n_image = 0usize;
        for o in obs {
            let x = object_points
                .get(&o.label)
                .copied()
                .map(v3)
                .unwrap_or_default();
            let q = cam_lens
                .project(&(r * x + t))
                .map_err(|e| CalibError::Degenerate {
                    reason: format!(
                        "image {i}: point {} does not project after the bundle: {e}",
                        o.label
                    ),
                })?;
            let (ex, ey) = (q.x - o.x_px, q.y - o.y_px);
            if rejected_ids.contains_key(&(Some(i), o.label)) {
                rejected_residual_px.insert((Some(i), o.label), [ex, ey]);
                continue;
            }
            n_image += 1;
            ss += ex * ex + ey * ey;
            res.push(PointResidual {
                label: o.label,
                ex_px: ex,
                ey_px: ey,
            });
        }
        total += ss;
        n_used += n_image;
        per_image_rms_px.push(if n_image == 0 {
            0.0
        } else {
            (ss / n_image as f64).sqrt()
        });
        residuals.push(res);
    }
    debug_assert!(n_used + rejected_residual_px.len() == n_points);
    let rms_reprojection_px = (total / n_used.max(1) as f64).sqrt();
    let rejected = rejections
        .iter()
        .filter_map(|r| {
            let &(image, label) = observation_of.get(&r.residual)?;
            Some(RejectedObservation {
                kind: if image.is_some() {
                    "image point"
                } else {
                    "control point"
                },
                image: image.and_then(|i| input.images.get(i).map(|im| im.name.clone())),
                label,
                w: r.w,
                redundancy_number: r.redundancy_number,
                residual_px: rejected_residual_px.get(&(image, label)).copied(),
            })
        })
        .collect();
    finite(|| "rms_reprojection_px".into(), rms_reprojection_px)?;
    Ok(CalibrationOutput {
        camera: Camera {
            lens: cam_lens,
            width_px: input.width_px,
            height_px: input.height_px,
        },
        intrinsics,
        poses: out_poses,
        object_points,
        board_warp,
        object_point_sigmas,
        high_correlations,
        rms_reprojection_px,
        sigma0: s0,
        redundancy: stats.redundancy,
        per_image_rms_px,
        residuals,
        rejected,
        deferred_observations,
        summary: sol.summary,
        covariance,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A start pose turned 50° from the truth puts two columns of the control points behind
    /// the camera: `admit_deferred` adjusts without them, after which every observation can
    /// be evaluated and is active again, and the adjustment proper reaches the true pose
    /// (reference: the noise-free synthetic truth, the identity pose).
    #[test]
    fn observations_behind_the_start_pose_are_deferred_then_admitted() {
        let lens = AnyLens::Pinhole(Pinhole::new(1000.0, 1000.0, 640.0, 480.0).unwrap());
        let pts: Vec<Vector3<f64>> = (0..30)
            .map(|k| {
                let (i, j) = (k % 6, k / 6);
                Vector3::new(
                    -10.0 + 4.0 * i as f64,
                    -4.0 + 2.0 * j as f64,
                    9.0 + (k % 3) as f64,
                )
            })
            .collect();
        let object_points: Vec<ObjectPoint> = pts
            .iter()
            .enumerate()
            .map(|(k, p)| ObjectPoint {
                label: k as u64,
                xyz: [p.x, p.y, p.z],
                status: PointStatus::Fixed,
            })
            .collect();
        let observations: Vec<Observation> = pts
            .iter()
            .enumerate()
            .map(|(k, p)| {
                let q = lens.project(p).unwrap();
                Observation {
                    label: k as u64,
                    x_px: q.x,
                    y_px: q.y,
                    sigma_px: 0.1,
                }
            })
            .collect();
        let input = CalibrationInput {
            model: ModelFamily::Pinhole,
            width_px: 1280,
            height_px: 960,
            images: vec![ImageObservations {
                name: "tilted".into(),
                observations: observations.clone(),
            }],
            object_points,
            options: CalibrationOptions::default(),
        };
        let mut pr = Problem::new();
        let ib = pr.add_block(lens.params());
        pr.set_constant(ib, true).unwrap();
        let rv = angle_axis_from_rotation(&crate::geom::rot_y(50f64.to_radians()));
        let pb = pr.add_block(vec![rv.x, rv.y, rv.z, 0.0, 0.0, 0.0]);
        let mut observation_of = HashMap::new();
        for (o, p) in observations.iter().zip(&pts) {
            let r = pr
                .add_residual(
                    Reprojection::new(lens.clone(), [o.x_px, o.y_px], Some(*p)),
                    &[ib, pb],
                    Sigma::Uniform(o.sigma_px),
                    None,
                )
                .unwrap();
            observation_of.insert(r, (Some(0usize), o.label));
        }
        let behind = observation_of
            .keys()
            .filter(|r| pr.whitened_residual(**r).is_none())
            .count();
        assert!(behind >= 5, "{behind} observations behind the start pose");
        let point_blocks = BTreeMap::new();
        let solver = SolverOptions::default();
        let pose_blocks = [pb];
        let context = || DeferContext {
            input: &input,
            observation_of: &observation_of,
            point_blocks: &point_blocks,
            pose_blocks: &pose_blocks,
            lens_block: ib,
            lens: &lens,
            solver: &solver,
        };
        let deferred = admit_deferred(&mut pr, context()).unwrap();
        assert_eq!(deferred.len(), behind);
        assert!(deferred.iter().all(|(n, _)| n == "tilted"));
        assert!(observation_of
            .keys()
            .all(|r| pr.is_residual_active(*r) && pr.whitened_residual(*r).is_some()));
        solve(&mut pr, &SolverOptions::default()).unwrap();
        let v = pr.values(pb).unwrap();
        assert!(v.iter().all(|x| x.abs() < 1e-7), "pose {v:?}");
        // Nothing to defer: nothing done.
        let again = admit_deferred(&mut pr, context()).unwrap();
        assert!(again.is_empty());
    }
}
