//! `calib`: calibration workflows built on [`crate::adjust`], and their result type
//! [`SystemCalibration`] ([`result`]), a plain value that `georef` and `report` take as data.
//!
//! # Camera self-calibration
//! [`calibrate`] estimates a lens model (any [`crate::camera::LensModel`] family, see
//! [`ModelFamily`]), the pose `cam_from_world` of every image and, optionally, adjustable
//! object points, from pixel observations of a planar board or a 3-D cage/control field.
//!
//! Pipeline:
//! 1. **Initial intrinsics** (unless [`CalibrationOptions::initial_lens`] is given): for
//!    coplanar known points, Zhang's method ([`init::homography`] per image →
//!    [`init::zhang_intrinsics`], zero skew, ≥ 2 views); for non-coplanar known points, the
//!    normalised DLT ([`init::dlt`], ≥ 6 points) → [`init::decompose_projection`], median over
//!    images. Distortion starts at 0.
//! 2. **Resection** of every image: homography (planar) or DLT (non-planar) in normalised
//!    coordinates, then Levenberg–Marquardt on the pose alone.
//! 3. **Forward intersection** of the unknown points ([`init::triangulate`]).
//! 4. **Bundle**: intrinsics (with parameters fixed by name from the model's
//!    [`crate::camera::ParamSpec`] table), poses (angle-axis + translation), weighted points
//!    (priors) and unknown points (no prior), the [`residual::Reprojection`] residual whitened
//!    by each observation's σ, an optional robust loss.
//! 5. **Statistics**: σ0, σ of every intrinsic (a-posteriori, σ0-scaled), correlations above a
//!    threshold, OpenCV's RMS `sqrt(Σ|e|²/N_points)` and per-image RMS, and the covariance of
//!    intrinsics and poses ([`IntrinsicsPoseCovariance`]) from which [`uncertainty`] gives
//!    mrcal-style projection uncertainty over the imager.
//!
//! # Honest failure
//! Invalid input is refused with a typed [`CalibError`] naming the image, point or field
//! (NaN, σ ≤ 0, unknown or duplicate labels, an image with too few known points — also one
//! seen by no point —, an unknown point seen once, fewer than 4 known points). Geometry that
//! cannot determine the free parameters (singular or numerically singular normal equations,
//! e.g. coplanar control seen fronto-parallel at one distance) gives
//! [`CalibError::Undetermined`] naming the parameters of the undetermined direction. A solve
//! that stops at the iteration limit is not an error: the output holds the last state and its
//! [`CalibrationOutput::summary`] says it did not converge.
//!
//! # Resection
//! [`resect`] estimates the pose of one image with a fixed lens (space resection, OpenCV's
//! `solvePnP(SOLVEPNP_ITERATIVE)`), by the same homography/DLT start and LM as step 2.
//!
//! # Conventions
//! Pixels: OpenCV (centre of the top-left pixel at (0, 0)). Camera frame x right, y down,
//! z forward. Poses: p_cam = R(r)·p_world + t (`cam_from_world`), r angle-axis in radians,
//! t in object units. The world frame, and its unit, is that of the object points.
//!
//! # Example
//! A pinhole camera from three synthetic views of a 5 × 4 planar board (Zhang initialisation):
//! ```
//! use boresight::calib::{calibrate, CalibrationInput, CalibrationOptions, ImageObservations,
//!     ModelFamily, ObjectPoint, Observation, PointStatus};
//! use boresight::camera::{LensModel, Pinhole};
//! use boresight::geom::rotation_from_angle_axis;
//! use nalgebra::Vector3;
//!
//! let truth = Pinhole::new(800.0, 790.0, 330.0, 245.0).unwrap();
//! let board: Vec<ObjectPoint> = (0..20u64)
//!     .map(|k| ObjectPoint {
//!         label: k,
//!         xyz: [(k % 5) as f64 * 0.1, (k / 5) as f64 * 0.1, 0.0],
//!         status: PointStatus::Fixed,
//!     })
//!     .collect();
//! let images = [[0.3, 0.0, 0.0], [0.0, 0.3, 0.1], [-0.2, -0.2, 0.3]]
//!     .iter()
//!     .enumerate()
//!     .map(|(i, r)| {
//!         let rot = rotation_from_angle_axis(&Vector3::from(*r));
//!         let t = Vector3::new(-0.2, -0.15, 1.0);
//!         let observations = board
//!             .iter()
//!             .map(|p| {
//!                 let q = truth.project(&(rot * Vector3::from(p.xyz) + t)).unwrap();
//!                 Observation { label: p.label, x_px: q.x, y_px: q.y, sigma_px: 0.5 }
//!             })
//!             .collect();
//!         ImageObservations { name: format!("view {i}"), observations }
//!     })
//!     .collect();
//! let input = CalibrationInput {
//!     model: ModelFamily::Pinhole,
//!     width_px: 640,
//!     height_px: 480,
//!     images,
//!     object_points: board,
//!     options: CalibrationOptions::default(),
//! };
//! let out = calibrate(&input).unwrap();
//! assert!((out.intrinsics[0].value - 800.0).abs() < 1e-6); // fx
//! assert!(out.rms_reprojection_px < 1e-6);
//! ```
//!
//! # Datum
//! The known points define the datum: fixed points, or weighted points whose priors are strong
//! enough. Four fixed coplanar points already fix it (DBAT's camcal demo).

pub mod board;
pub mod error;
pub mod export;
pub mod init;
pub mod residual;
pub mod result;
mod selfcal;
pub mod uncertainty;
pub mod workflow;

pub use error::CalibError;
pub use result::{CalibResultError, CalibrationMethod, RigCalibration, SystemCalibration};
pub use selfcal::{
    calibrate, lens_from_pinhole, resect, BoardWarpEstimate, CalibrationInput, CalibrationOptions,
    CalibrationOutput, ImageObservations, ImagePose, IntrinsicsPoseCovariance, ModelFamily,
    NamedCorrelation, ObjectPoint, Observation, ParamEstimate, PointResidual, PointStatus,
    RejectedObservation, Resection, ResidualSpace,
};
