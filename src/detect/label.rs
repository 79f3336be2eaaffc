//! Labelling of uncoded cage targets: resect the image from its coded targets, project the
//! cage's uncoded targets, and give each detected dot (kind `uncoded`) the label of the one
//! cage target predicted within tolerance.
//!
//! ## Method ([`label_uncoded`])
//! 1. **Correspondences**: every coded detection whose family and id match a coded cage target
//!    (a coded target's cage label is its number).
//! 2. **Resection** ([`resect`]): the pixels are unprojected through the (approximate) lens to
//!    normalised rays; RANSAC over minimal sets of 6 (a 6-point DLT of `[R | t]` in normalised
//!    coordinates, or a 4..6-point plane homography when the sample is planar), scored by the
//!    reprojection error through the full lens model; then Levenberg–Marquardt on the inliers
//!    over the pose (and, by default, a focal scale `s`: `q = c + s·(π(p) − c)` with `c` the
//!    image of the optical axis, which absorbs a wrong focal length exactly for the OpenCV and
//!    pinhole models), re-selecting the inliers at `max(5·rms, 1 px)`. Too few inliers, or more
//!    than [`LabelOptions::max_outlier_fraction`] of the coded targets rejected (the sign of a
//!    wrong camera), is an error: no labels are better than wrong labels.
//! 3. **Prediction**: every cage target facing the camera and in front of it is projected, with
//!    its projected dot radius `r` (mean over its outline).
//! 4. **Matching**: the tolerance of a target is `tolerance_px` if given, else
//!    `max(1 px, radius_factor·r, residual_factor·rms)`, and never more than 0.4 × the distance
//!    to the nearest other predicted cage target (coded or not). A dot is labelled only when it
//!    is the single dot within tolerance of exactly one uncoded target and that target is the
//!    only one within tolerance of the dot; every other case is `ambiguous` (never a guess).
//!
//! Pixels: OpenCV convention (centre of the top-left pixel at (0, 0)). Camera frame x right,
//! y down, z forward; `p_cam = cam_from_cage · p_cage + t` with `p_cage` in the cage file's
//! frame, metres.

use nalgebra::{DMatrix, Matrix3, Point2, SymmetricEigen, Vector3};
use serde::{Deserialize, Serialize};

use super::{Detection, DetectionKind};
use crate::cage::{Cage, TargetKind};
use crate::camera::{AnyLens, LensModel, Pinhole};

/// Errors of the labelling.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum LabelError {
    /// Not enough coded cage targets were detected to resect the image.
    #[error("only {found} coded targets of the cage were detected, at least {needed} are needed to resect the image")]
    TooFewCoded {
        /// Coded cage targets found in the image.
        found: usize,
        /// Minimum needed.
        needed: usize,
    },
    /// The resection found no consistent pose.
    #[error("resection failed: {reason}")]
    ResectionFailed {
        /// Why.
        reason: String,
    },
    /// The resection rejected too many coded targets (usually a wrong camera model).
    #[error("resection rejected {outliers} of {total} coded targets (more than {max_fraction} allowed, rms {rms_px:.2} px of the rest): the camera model is probably wrong")]
    TooManyOutliers {
        /// Rejected coded targets.
        outliers: usize,
        /// Coded targets used.
        total: usize,
        /// The limit ([`LabelOptions::max_outlier_fraction`]).
        max_fraction: f64,
        /// RMS reprojection error of the inliers, px.
        rms_px: f64,
    },
    /// An option is out of range.
    #[error("label option {key} = {value} is invalid: expected {expected}")]
    BadOption {
        /// Option name.
        key: &'static str,
        /// Value given.
        value: f64,
        /// What was expected.
        expected: &'static str,
    },
    /// The camera's image size differs from the image's.
    #[error("camera is {camera_width}x{camera_height} px but the image is {image_width}x{image_height} px")]
    ImageSize {
        /// Camera width, px.
        camera_width: u32,
        /// Camera height, px.
        camera_height: u32,
        /// Image width, px.
        image_width: u32,
        /// Image height, px.
        image_height: u32,
    },
    /// No approximate camera could be built (EXIF focal length or sensor size missing or
    /// invalid).
    #[error("cannot build an approximate camera: {reason}")]
    NoCamera {
        /// Why.
        reason: String,
    },
}

/// Options of [`label_uncoded`] and [`resect`].
#[derive(Debug, Clone, PartialEq)]
pub struct LabelOptions {
    /// Fixed matching tolerance, px; `None`: `max(1 px, radius_factor·r, residual_factor·rms)`.
    pub tolerance_px: Option<f64>,
    /// Tolerance in units of the predicted dot radius (default 1.0).
    pub radius_factor: f64,
    /// Tolerance in units of the resection's RMS reprojection error (default 5).
    pub residual_factor: f64,
    /// RANSAC inlier threshold, px; `None`: `max(4 px, 1 % of the image diagonal)`.
    pub ransac_threshold_px: Option<f64>,
    /// RANSAC iterations (upper bound; it stops early once the consensus is clear).
    pub ransac_iterations: usize,
    /// Fewest coded inliers for a resection (≥ 4).
    pub min_inliers: usize,
    /// Largest fraction of coded targets the resection may reject.
    pub max_outlier_fraction: f64,
    /// Refine a focal scale together with the pose (for approximate cameras).
    pub refine_focal: bool,
    /// Seed of the RANSAC sampling (results are deterministic for a seed).
    pub seed: u64,
}

impl Default for LabelOptions {
    fn default() -> Self {
        Self {
            tolerance_px: None,
            radius_factor: 1.0,
            residual_factor: 5.0,
            ransac_threshold_px: None,
            ransac_iterations: 500,
            min_inliers: 6,
            max_outlier_fraction: 0.25,
            refine_focal: true,
            seed: 1,
        }
    }
}

impl LabelOptions {
    /// Checks the options.
    ///
    /// # Errors
    /// [`LabelError::BadOption`] naming the first invalid option.
    pub fn validate(&self) -> Result<(), LabelError> {
        let bad = |key, value: f64, expected| {
            Err(LabelError::BadOption {
                key,
                value,
                expected,
            })
        };
        if let Some(t) = self.tolerance_px {
            if !(t.is_finite() && t > 0.0) {
                return bad("tolerance_px", t, "> 0");
            }
        }
        if let Some(t) = self.ransac_threshold_px {
            if !(t.is_finite() && t > 0.0) {
                return bad("ransac_threshold_px", t, "> 0");
            }
        }
        if !(self.radius_factor.is_finite() && self.radius_factor > 0.0) {
            return bad("radius_factor", self.radius_factor, "> 0");
        }
        if !(self.residual_factor.is_finite() && self.residual_factor >= 0.0) {
            return bad("residual_factor", self.residual_factor, ">= 0");
        }
        if self.ransac_iterations == 0 {
            return bad("ransac_iterations", 0.0, ">= 1");
        }
        if self.min_inliers < 4 {
            return bad("min_inliers", self.min_inliers as f64, ">= 4");
        }
        if !(0.0..1.0).contains(&self.max_outlier_fraction) {
            return bad(
                "max_outlier_fraction",
                self.max_outlier_fraction,
                "0 <= f < 1",
            );
        }
        Ok(())
    }
}

/// One 3-D ↔ 2-D correspondence for [`resect`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Correspondence {
    /// Label of the point (the coded target number).
    pub label: u32,
    /// The point, object (cage) frame, metres.
    pub xyz_m: Vector3<f64>,
    /// Its measured image, px, OpenCV convention.
    pub q_px: Point2<f64>,
}

/// A resected camera pose.
#[derive(Debug, Clone, PartialEq)]
pub struct Resection {
    /// Rotation object (cage) frame → camera.
    pub cam_from_cage: Matrix3<f64>,
    /// Translation: `p_cam = cam_from_cage · p_cage + t`, metres.
    pub t_m: Vector3<f64>,
    /// Focal scale applied to the lens (1 unless refined).
    pub focal_scale: f64,
    /// Image of the optical axis, px (the centre of the focal scaling).
    pub axis_px: Point2<f64>,
    /// Labels of the inlier correspondences.
    pub inliers: Vec<u32>,
    /// Labels of the rejected correspondences.
    pub outliers: Vec<u32>,
    /// RMS reprojection error of the inliers, px (`sqrt(Σ|e|²/N)`).
    pub rms_px: f64,
}

impl Resection {
    /// Projects an object point through the resected camera (pose, focal scale, lens);
    /// `None` behind the camera, beyond the lens's monotonic radius or outside the model.
    #[must_use]
    pub fn project(&self, lens: &dyn LensModel, p_cage: &Vector3<f64>) -> Option<Point2<f64>> {
        let pc = self.cam_from_cage * p_cage + self.t_m;
        if !(pc.z > 0.0) {
            return None;
        }
        // Beyond the monotonic radius the distortion folds back: not seen there.
        if let Some(rmax) = lens.monotonic_radius() {
            if (pc.x / pc.z).hypot(pc.y / pc.z) > rmax {
                return None;
            }
        }
        let q = lens.project(&pc).ok()?;
        Some(self.axis_px + (q - self.axis_px) * self.focal_scale)
    }

    /// The camera centre in the object frame, metres (`−Rᵀ·t`).
    #[must_use]
    pub fn centre_m(&self) -> Vector3<f64> {
        -(self.cam_from_cage.transpose() * self.t_m)
    }
}

/// A rotation (rows) and translation, as written into the output.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RigidTransform {
    /// Rotation, rows.
    pub rotation: [[f64; 3]; 3],
    /// Translation, metres.
    pub translation: [f64; 3],
}

/// A predicted cage target that was not labelled.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PredictedTarget {
    /// Cage label.
    pub label: u32,
    /// Predicted image of the centre, px, OpenCV convention.
    pub x: f64,
    /// See `x`.
    pub y: f64,
}

/// A dot that did not get a label.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct UnlabelledDot {
    /// Index of the dot in the image's `targets`.
    pub index: usize,
    /// Its centre, px.
    pub x: f64,
    /// See `x`.
    pub y: f64,
}

/// The labelling of one image (`"labelling"` in the detection output).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LabelReport {
    /// The cage's name.
    pub cage: String,
    /// Coded cage targets detected in the image.
    pub coded_found: usize,
    /// Coded targets the resection kept.
    pub coded_inliers: usize,
    /// Labels of coded targets the resection rejected.
    #[serde(default)]
    pub coded_outliers: Vec<u32>,
    /// RMS reprojection error of the resection, px.
    pub rms_px: f64,
    /// Focal scale found (1 when not refined).
    pub focal_scale: f64,
    /// `p_cam = rotation · p_cage + translation`.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub cam_from_cage: Option<RigidTransform>,
    /// Number of dots labelled.
    pub labelled: usize,
    /// Dots without a label (distractors, targets not in the cage, ambiguous matches).
    #[serde(default)]
    pub unlabelled: Vec<UnlabelledDot>,
    /// Uncoded cage targets predicted inside the image (the whole dot) and facing the
    /// camera, with no dot within tolerance.
    #[serde(default)]
    pub unseen: Vec<PredictedTarget>,
    /// Uncoded cage targets with more than one dot within tolerance, or whose dot is also
    /// within tolerance of another target: left unlabelled.
    #[serde(default)]
    pub ambiguous: Vec<PredictedTarget>,
    /// Why the image could not be labelled (then no dot has a label); absent on success.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub error: Option<String>,
}

/// A pinhole camera from an EXIF focal length and the sensor size: `fx = f·W/w_sensor`,
/// `fy = f·H/h_sensor`, principal point at the image centre `((W − 1)/2, (H − 1)/2)`.
///
/// # Errors
/// [`LabelError::NoCamera`] for a missing or non-positive focal length or sensor size.
pub fn pinhole_from_exif(
    focal_length_mm: Option<f64>,
    sensor_mm: (f64, f64),
    width_px: u32,
    height_px: u32,
) -> Result<AnyLens, LabelError> {
    let f = focal_length_mm.ok_or_else(|| LabelError::NoCamera {
        reason: "the image has no EXIF focal length (give --camera)".into(),
    })?;
    let (sw, sh) = sensor_mm;
    if !(f.is_finite() && f > 0.0 && sw.is_finite() && sw > 0.0 && sh.is_finite() && sh > 0.0) {
        return Err(LabelError::NoCamera {
            reason: format!("focal length {f} mm and sensor {sw}x{sh} mm must be positive"),
        });
    }
    let (w, h) = (f64::from(width_px), f64::from(height_px));
    Pinhole::new(f * w / sw, f * h / sh, (w - 1.0) / 2.0, (h - 1.0) / 2.0)
        .map(AnyLens::Pinhole)
        .map_err(|e| LabelError::NoCamera {
            reason: e.to_string(),
        })
}

/// A small deterministic generator (SplitMix64).
struct SplitMix(u64);

impl SplitMix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
}

/// Eigen-decomposition of the centred scatter of points: (centroid, eigenvalues ascending,
/// eigenvectors as columns in the same order).
fn scatter(p: &[Vector3<f64>]) -> (Vector3<f64>, [f64; 3], Matrix3<f64>) {
    let n = p.len().max(1) as f64;
    let m = p.iter().fold(Vector3::zeros(), |a, q| a + q) / n;
    let mut c = Matrix3::zeros();
    for q in p {
        let d = q - m;
        c += d * d.transpose();
    }
    let e = SymmetricEigen::new(c / n);
    let mut idx = [0usize, 1, 2];
    idx.sort_by(|&a, &b| e.eigenvalues[a].total_cmp(&e.eigenvalues[b]));
    let vals = idx.map(|i| e.eigenvalues[i]);
    let vecs = Matrix3::from_columns(&idx.map(|i| e.eigenvectors.column(i).into_owned()));
    (m, vals, vecs)
}

/// The unit null vector of the rows (smallest eigenvector of AᵀA), `None` when the smallest
/// two eigenvalues are not separated (degenerate configuration).
fn null_vector(rows: &[Vec<f64>], n: usize) -> Option<Vec<f64>> {
    let mut ata = DMatrix::<f64>::zeros(n, n);
    for r in rows {
        for i in 0..n {
            for j in i..n {
                ata[(i, j)] += r[i] * r[j];
            }
        }
    }
    for i in 0..n {
        for j in 0..i {
            ata[(i, j)] = ata[(j, i)];
        }
    }
    if !ata.iter().all(|v| v.is_finite()) {
        return None;
    }
    let e = SymmetricEigen::new(ata);
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| e.eigenvalues[a].total_cmp(&e.eigenvalues[b]));
    let top = e.eigenvalues[order[n - 1]].abs();
    if !(e.eigenvalues[order[1]] > 1e-12 * top) {
        return None;
    }
    Some(e.eigenvectors.column(order[0]).iter().copied().collect())
}

/// Pose from ≥ 6 non-coplanar points and their normalised image coordinates (DLT of
/// `[R | t]`, world points centred and scaled first).
fn pose_dlt(world: &[Vector3<f64>], norm: &[Point2<f64>]) -> Option<(Matrix3<f64>, Vector3<f64>)> {
    let (m, vals, _) = scatter(world);
    let s = vals[2].max(1e-300).sqrt();
    let mut rows = Vec::with_capacity(2 * world.len());
    for (p, q) in world.iter().zip(norm) {
        let w = (p - m) / s;
        let (x, y, z) = (w.x, w.y, w.z);
        rows.push(vec![
            x,
            y,
            z,
            1.0,
            0.0,
            0.0,
            0.0,
            0.0,
            -q.x * x,
            -q.x * y,
            -q.x * z,
            -q.x,
        ]);
        rows.push(vec![
            0.0,
            0.0,
            0.0,
            0.0,
            x,
            y,
            z,
            1.0,
            -q.y * x,
            -q.y * y,
            -q.y * z,
            -q.y,
        ]);
    }
    let v = null_vector(&rows, 12)?;
    let mm = Matrix3::new(v[0], v[1], v[2], v[4], v[5], v[6], v[8], v[9], v[10]);
    let p4 = Vector3::new(v[3], v[7], v[11]);
    let det = mm.determinant();
    if !(det.abs() > 0.0) {
        return None;
    }
    let lambda = det.cbrt();
    // The DLT was on w = (p − m)/s: p_cam = s·R·w + (R·m + t), so M = λ·s·R with
    // cbrt(det M) = λ·s (det > 0 picks the sign with the points in front), p4 = λ·(R·m + t).
    let r = crate::geom::nearest_rotation(&(mm / lambda)).ok()?;
    let t = p4 * (s / lambda) - r * m;
    Some((r, t))
}

/// Pose from ≥ 4 coplanar points (plane homography in normalised image coordinates).
fn pose_planar(
    world: &[Vector3<f64>],
    norm: &[Point2<f64>],
) -> Option<(Matrix3<f64>, Vector3<f64>)> {
    let (m, vals, vecs) = scatter(world);
    let e1 = vecs.column(2).into_owned();
    let e2 = vecs.column(1).into_owned();
    let e3 = e1.cross(&e2);
    let s = vals[2].max(1e-300).sqrt();
    let mut rows = Vec::with_capacity(2 * world.len());
    for (p, q) in world.iter().zip(norm) {
        let (a, b) = ((p - m).dot(&e1) / s, (p - m).dot(&e2) / s);
        rows.push(vec![a, b, 1.0, 0.0, 0.0, 0.0, -q.x * a, -q.x * b, -q.x]);
        rows.push(vec![0.0, 0.0, 0.0, a, b, 1.0, -q.y * a, -q.y * b, -q.y]);
    }
    let h = null_vector(&rows, 9)?;
    let h1 = Vector3::new(h[0], h[3], h[6]);
    let h2 = Vector3::new(h[1], h[4], h[7]);
    let h3 = Vector3::new(h[2], h[5], h[8]);
    // h1 = λ·R·e1·s, h2 = λ·R·e2·s (plane coordinates were divided by s), h3 = λ·(R·m + t).
    let mut lambda = (h1.norm() + h2.norm()) / (2.0 * s);
    if !(lambda > 0.0) {
        return None;
    }
    if h3.z < 0.0 {
        lambda = -lambda;
    }
    let r1 = h1 / (lambda * s);
    let r2 = h2 / (lambda * s);
    let q = Matrix3::from_columns(&[r1, r2, r1.cross(&r2)]);
    let basis = Matrix3::from_columns(&[e1, e2, e3]);
    let r = crate::geom::nearest_rotation(&q).ok()? * basis.transpose();
    let t = h3 / lambda - r * m;
    Some((r, t))
}

/// A pose from a sample: planar homography when the sample is (nearly) coplanar, DLT
/// otherwise.
fn pose_from_sample(
    world: &[Vector3<f64>],
    norm: &[Point2<f64>],
) -> Option<(Matrix3<f64>, Vector3<f64>)> {
    let (_, vals, _) = scatter(world);
    let planar = vals[0] <= 1e-4 * vals[2];
    if planar || world.len() < 6 {
        if vals[1] <= 1e-6 * vals[2] {
            return None;
        }
        pose_planar(world, norm)
    } else {
        pose_dlt(world, norm)
    }
}

/// The reprojection error (px) of a correspondence; `None` behind the camera.
fn reproj(
    lens: &dyn LensModel,
    r: &Matrix3<f64>,
    t: &Vector3<f64>,
    s: f64,
    axis: &Point2<f64>,
    c: &Correspondence,
) -> Option<f64> {
    let pc = r * c.xyz_m + t;
    if !(pc.z > 0.0) {
        return None;
    }
    let q = lens.project(&pc).ok()?;
    Some((axis + (q - axis) * s - c.q_px).norm())
}

/// Levenberg–Marquardt over (δθ, δt[, δs]) on the given correspondences; returns the refined
/// pose, focal scale and RMS error.
#[allow(clippy::too_many_arguments, clippy::needless_range_loop)]
fn refine(
    lens: &dyn LensModel,
    pts: &[&Correspondence],
    mut r: Matrix3<f64>,
    mut t: Vector3<f64>,
    mut s: f64,
    axis: &Point2<f64>,
    free_focal: bool,
) -> (Matrix3<f64>, Vector3<f64>, f64, f64) {
    let np = if free_focal { 7 } else { 6 };
    let cost = |r: &Matrix3<f64>, t: &Vector3<f64>, s: f64| -> f64 {
        pts.iter()
            .map(|c| reproj(lens, r, t, s, axis, c).map_or(1e12, |e| e * e))
            .sum()
    };
    let mut c0 = cost(&r, &t, s);
    let mut mu = 1e-3;
    for _ in 0..50 {
        let mut jtj = DMatrix::<f64>::zeros(np, np);
        let mut jte = nalgebra::DVector::<f64>::zeros(np);
        for c in pts {
            let rx = r * c.xyz_m;
            let pc = rx + t;
            let Ok(pj) = lens.project_jacobians(&pc) else {
                continue;
            };
            let e = axis + (pj.q_px - axis) * s - c.q_px;
            let dq = pj.dq_dp * s;
            // d p / d δθ = −[R X]×, d p / d δt = I.
            let skew = Matrix3::new(0.0, -rx.z, rx.y, rx.z, 0.0, -rx.x, -rx.y, rx.x, 0.0);
            let dth = dq * (-skew);
            let mut row = [[0.0f64; 7]; 2];
            for k in 0..2 {
                for j in 0..3 {
                    row[k][j] = dth[(k, j)];
                    row[k][3 + j] = dq[(k, j)];
                }
                row[k][6] = if k == 0 {
                    pj.q_px.x - axis.x
                } else {
                    pj.q_px.y - axis.y
                };
            }
            for k in 0..2 {
                let ek = if k == 0 { e.x } else { e.y };
                for i in 0..np {
                    jte[i] += row[k][i] * ek;
                    for j in 0..np {
                        jtj[(i, j)] += row[k][i] * row[k][j];
                    }
                }
            }
        }
        let mut improved = false;
        for _ in 0..10 {
            let mut a = jtj.clone();
            for i in 0..np {
                a[(i, i)] += mu * jtj[(i, i)].max(1e-12);
            }
            let Some(d) = a.cholesky().map(|ch| ch.solve(&(-&jte))) else {
                mu *= 10.0;
                continue;
            };
            let dr = nalgebra::Rotation3::new(Vector3::new(d[0], d[1], d[2])).into_inner();
            let r1 = dr * r;
            let t1 = t + Vector3::new(d[3], d[4], d[5]);
            let s1 = if free_focal { s + d[6] } else { s };
            let c1 = cost(&r1, &t1, s1);
            if c1 < c0 && s1 > 0.0 {
                let rel = (c0 - c1) / c0.max(1e-300);
                r = r1;
                t = t1;
                s = s1;
                c0 = c1;
                mu = (mu / 3.0).max(1e-12);
                improved = rel > 1e-12;
                break;
            }
            mu *= 10.0;
        }
        if !improved {
            break;
        }
    }
    let rms = (c0 / pts.len().max(1) as f64).sqrt();
    (r, t, s, rms)
}

/// Resects a camera with a known (approximate) lens from 3-D ↔ 2-D correspondences: RANSAC
/// over minimal sets, then Levenberg–Marquardt (see the module documentation).
/// `diagonal_px` (the image diagonal) scales the default RANSAC threshold.
///
/// # Errors
/// [`LabelError::TooFewCoded`] with fewer than `min_inliers` correspondences;
/// [`LabelError::ResectionFailed`] when no pose has `min_inliers` inliers;
/// [`LabelError::TooManyOutliers`] when more than `max_outlier_fraction` are rejected;
/// [`LabelError::BadOption`] for invalid options.
pub fn resect(
    lens: &dyn LensModel,
    corr: &[Correspondence],
    diagonal_px: f64,
    o: &LabelOptions,
) -> Result<Resection, LabelError> {
    o.validate()?;
    if corr.len() < o.min_inliers {
        return Err(LabelError::TooFewCoded {
            found: corr.len(),
            needed: o.min_inliers,
        });
    }
    let axis =
        lens.project(&Vector3::new(0.0, 0.0, 1.0))
            .map_err(|e| LabelError::ResectionFailed {
                reason: format!("the lens cannot project its optical axis: {e}"),
            })?;
    // Normalised rays of the measurements.
    let mut usable: Vec<(usize, Point2<f64>)> = Vec::with_capacity(corr.len());
    for (k, c) in corr.iter().enumerate() {
        if let Ok(n) = lens.unproject(&c.q_px) {
            if n.x.is_finite() && n.y.is_finite() {
                usable.push((k, n));
            }
        }
    }
    if usable.len() < o.min_inliers {
        return Err(LabelError::TooFewCoded {
            found: usable.len(),
            needed: o.min_inliers,
        });
    }
    let thr = o
        .ransac_threshold_px
        .unwrap_or_else(|| (0.01 * diagonal_px).max(4.0));
    let sample_size = 6.min(usable.len());
    let mut rng = SplitMix(o.seed ^ 0x1abe_1abe);
    let mut best: Option<(usize, f64, Matrix3<f64>, Vector3<f64>)> = None;
    let n = usable.len();
    let mut needed_iters = o.ransac_iterations;
    let mut it = 0;
    while it < needed_iters.min(o.ransac_iterations) {
        it += 1;
        let mut idx: Vec<usize> = Vec::with_capacity(sample_size);
        while idx.len() < sample_size {
            let k = rng.below(n);
            if !idx.contains(&k) {
                idx.push(k);
            }
        }
        let world: Vec<Vector3<f64>> = idx.iter().map(|&k| corr[usable[k].0].xyz_m).collect();
        let norm: Vec<Point2<f64>> = idx.iter().map(|&k| usable[k].1).collect();
        let Some((r, t)) = pose_from_sample(&world, &norm) else {
            continue;
        };
        let (mut count, mut sum) = (0usize, 0.0);
        for &(k, _) in &usable {
            if let Some(e) = reproj(lens, &r, &t, 1.0, &axis, &corr[k]) {
                if e < thr {
                    count += 1;
                    sum += e;
                }
            }
        }
        if best
            .as_ref()
            .is_none_or(|b| count > b.0 || (count == b.0 && sum < b.1))
        {
            best = Some((count, sum, r, t));
            // Adaptive stop: enough iterations for 99.9 % confidence at this inlier ratio.
            let w = count as f64 / n as f64;
            let p_good = w.powi(sample_size as i32);
            if p_good >= 1.0 - 1e-12 {
                needed_iters = it;
            } else if p_good > 0.0 {
                let k = ((1e-3f64).ln() / (1.0 - p_good).ln()).ceil();
                needed_iters = (k as usize).clamp(20, o.ransac_iterations);
            }
        }
    }
    let Some((count, _, mut r, mut t)) = best else {
        return Err(LabelError::ResectionFailed {
            reason: format!("no pose from {n} coded targets (degenerate configuration)"),
        });
    };
    if count < o.min_inliers.min(n) {
        return Err(LabelError::ResectionFailed {
            reason: format!(
                "the best pose explains only {count} of {n} coded targets within {thr:.1} px"
            ),
        });
    }
    // Refinement with re-selection of the inliers.
    let mut s = 1.0;
    let mut gate = thr;
    let mut rms = f64::INFINITY;
    let mut inl: Vec<usize> = Vec::new();
    for round in 0..6 {
        let new: Vec<usize> = usable
            .iter()
            .map(|&(k, _)| k)
            .filter(|&k| reproj(lens, &r, &t, s, &axis, &corr[k]).is_some_and(|e| e < gate))
            .collect();
        if new.len() < o.min_inliers.min(n) {
            break;
        }
        let same = new == inl;
        inl = new;
        if same && round > 0 {
            break;
        }
        let pts: Vec<&Correspondence> = inl.iter().map(|&k| &corr[k]).collect();
        let free = o.refine_focal && pts.len() >= 7;
        let (r1, t1, s1, rms1) = refine(lens, &pts, r, t, s, &axis, free);
        r = r1;
        t = t1;
        s = s1;
        rms = rms1;
        gate = if round == 0 {
            thr
        } else {
            (5.0 * rms).max(1.0)
        };
    }
    if inl.len() < o.min_inliers || !rms.is_finite() {
        return Err(LabelError::ResectionFailed {
            reason: format!(
                "only {} of {n} coded targets are consistent with one pose",
                inl.len()
            ),
        });
    }
    let inliers: Vec<u32> = inl.iter().map(|&k| corr[k].label).collect();
    let outliers: Vec<u32> = corr
        .iter()
        .enumerate()
        .filter(|(k, _)| !inl.contains(k))
        .map(|(_, c)| c.label)
        .collect();
    let total = corr.len();
    if outliers.len() as f64 > o.max_outlier_fraction * total as f64 && outliers.len() > 1 {
        return Err(LabelError::TooManyOutliers {
            outliers: outliers.len(),
            total,
            max_fraction: o.max_outlier_fraction,
            rms_px: rms,
        });
    }
    Ok(Resection {
        cam_from_cage: r,
        t_m: t,
        focal_scale: s,
        axis_px: axis,
        inliers,
        outliers,
        rms_px: rms,
    })
}

/// A cage target projected into the image.
struct Pred {
    label: u32,
    uncoded: bool,
    q: Point2<f64>,
    radius_px: f64,
    inside: bool,
}

/// Labels the uncoded dots of one image from a cage: sets `id` of the `uncoded` detections in
/// `targets` that match an uncoded cage target (see the module documentation) and returns
/// the report. Detections of other kinds are only read. Dots that already have an id keep it
/// but take part in the matching.
///
/// `lens` is the (approximate) camera of the image, `width`, `height` the image size, px.
///
/// # Errors
/// As [`resect`]; then no dot gets a label.
pub fn label_uncoded(
    targets: &mut [Detection],
    cage: &Cage,
    lens: &dyn LensModel,
    width: u32,
    height: u32,
    o: &LabelOptions,
) -> Result<LabelReport, LabelError> {
    o.validate()?;
    // Coded correspondences.
    let mut corr = Vec::new();
    let mut twice: Vec<u32> = Vec::new();
    for d in targets.iter() {
        if d.kind != DetectionKind::Coded {
            continue;
        }
        let Some(id) = d.id else { continue };
        let Some(t) = cage.target(id) else { continue };
        let TargetKind::Coded(f) = t.kind else {
            continue;
        };
        if d.family.as_deref() != Some(f.name()) {
            continue;
        }
        if twice.contains(&id) || corr.iter().any(|c: &Correspondence| c.label == id) {
            // The same id twice in one image: keep none of them (never guess).
            corr.retain(|c| c.label != id);
            twice.push(id);
            continue;
        }
        corr.push(Correspondence {
            label: id,
            xyz_m: t.xyz_m,
            q_px: Point2::new(d.x, d.y),
        });
    }
    let diag = f64::from(width).hypot(f64::from(height));
    let res = resect(lens, &corr, diag, o)?;
    let centre = res.centre_m();
    let (w, h) = (f64::from(width), f64::from(height));
    // Predictions of every cage target facing the camera.
    let mut preds: Vec<Pred> = Vec::new();
    for t in &cage.targets {
        if t.normal.dot(&(centre - t.xyz_m)) <= 0.0 {
            continue;
        }
        let Some(q) = res.project(lens, &t.xyz_m) else {
            continue;
        };
        let (ax, ay) = t.print_axes();
        let mut rsum = 0.0;
        let mut ok = true;
        let mut inside = true;
        for k in 0..8 {
            let a = std::f64::consts::TAU * f64::from(k) / 8.0;
            let p = t.xyz_m + (ax * a.cos() + ay * a.sin()) * t.dot_radius_m;
            match res.project(lens, &p) {
                Some(qq) => {
                    rsum += (qq - q).norm();
                    inside &= qq.x >= 0.0 && qq.y >= 0.0 && qq.x <= w - 1.0 && qq.y <= h - 1.0;
                }
                None => ok = false,
            }
        }
        if !ok {
            continue;
        }
        preds.push(Pred {
            label: t.label,
            uncoded: matches!(t.kind, TargetKind::Uncoded),
            q,
            radius_px: rsum / 8.0,
            inside,
        });
    }
    // Tolerances.
    let tol: Vec<f64> = preds
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let base = o.tolerance_px.unwrap_or_else(|| {
                (o.radius_factor * p.radius_px)
                    .max(o.residual_factor * res.rms_px)
                    .max(1.0)
            });
            let nearest = preds
                .iter()
                .enumerate()
                .filter(|(j, _)| *j != i)
                .map(|(_, q)| (q.q - p.q).norm())
                .fold(f64::INFINITY, f64::min);
            base.min(0.4 * nearest)
        })
        .collect();
    // Candidate pairs (prediction, dot).
    let dots: Vec<usize> = (0..targets.len())
        .filter(|&k| targets[k].kind == DetectionKind::Uncoded)
        .collect();
    let mut by_pred: Vec<Vec<usize>> = vec![Vec::new(); preds.len()];
    let mut by_dot: Vec<Vec<usize>> = vec![Vec::new(); targets.len()];
    for &k in &dots {
        let q = Point2::new(targets[k].x, targets[k].y);
        for (i, p) in preds.iter().enumerate() {
            if (q - p.q).norm() <= tol[i] {
                by_pred[i].push(k);
                by_dot[k].push(i);
            }
        }
    }
    let mut report = LabelReport {
        cage: cage.name.clone(),
        coded_found: corr.len(),
        coded_inliers: res.inliers.len(),
        coded_outliers: res.outliers.clone(),
        rms_px: res.rms_px,
        focal_scale: res.focal_scale,
        cam_from_cage: Some(RigidTransform {
            rotation: [0, 1, 2].map(|i| [0, 1, 2].map(|j| res.cam_from_cage[(i, j)])),
            translation: [res.t_m.x, res.t_m.y, res.t_m.z],
        }),
        ..LabelReport::default()
    };
    let mut labelled = vec![false; targets.len()];
    for (i, p) in preds.iter().enumerate() {
        if !p.uncoded {
            continue;
        }
        let here = PredictedTarget {
            label: p.label,
            x: p.q.x,
            y: p.q.y,
        };
        match by_pred[i].as_slice() {
            [] => {
                if p.inside {
                    report.unseen.push(here);
                }
            }
            [k] if by_dot[*k].len() == 1 => {
                targets[*k].id = Some(p.label);
                labelled[*k] = true;
                report.labelled += 1;
            }
            _ => report.ambiguous.push(here),
        }
    }
    for &k in &dots {
        if !labelled[k] {
            report.unlabelled.push(UnlabelledDot {
                index: k,
                x: targets[k].x,
                y: targets[k].y,
            });
        }
    }
    Ok(report)
}
