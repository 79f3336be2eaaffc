//! `georef`: direct georeferencing — camera poses from the POS and the system calibration,
//! multi-ray intersection with covariance, and checkpoint residuals per model (the seed's
//! Tables 2–6; the statistics tables themselves are `report`'s).
//!
//! # Conventions
//! - **Map frame** ("world"): the project's [`LocalTangentFrame`](crate::geom::LocalTangentFrame),
//!   ENU at its origin, metres. Checkpoint residuals are `estimated − surveyed`, dX = east,
//!   dY = north, dZ = up.
//! - **Camera frame**: x right, y down, z forward; `p_cam = cam_from_world · p_map + t`.
//!   Points must be in front (z > 0).
//! - **Pixels**: OpenCV convention, the centre of the top-left pixel is (0, 0); x = column,
//!   y = row; σ in pixels, the same in x and y.
//! - **IMU**: body x forward, y right, z down; `ned_from_body = Rz(heading)·Ry(pitch)·Rx(roll)`
//!   in the NED frame at the vehicle; the NED → map rotation is exact (through ECEF).
//! - **Calibration** ([`SystemCalibration`](crate::calib::result::SystemCalibration)):
//!   `body_from_cam = R_c^b(Θ)·M` (seed Eq. (1)), lever arm in body axes from the IMU to the
//!   perspective centre.
//!
//! The pose chain is in [`pose`]'s documentation, the intersection method in [`intersect`](mod@intersect)'s,
//! the campaign run in [`run`]'s.
//!
//! # Example
//! ```
//! use boresight::camera::{AnyLens, Camera, LensModel, Pinhole};
//! use boresight::georef::{intersect, CameraPose, IntersectOptions, Ray};
//! use nalgebra::{Matrix3, Vector3};
//! let lens = AnyLens::Pinhole(Pinhole { fx: 1000.0, fy: 1000.0, cx: 320.0, cy: 240.0 });
//! // Two nadir cameras (cam z = map −z, cam x = east, cam y = south) 10 m apart, 100 m up.
//! let map_from_cam = Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
//! let a = CameraPose::from_map_from_cam(&map_from_cam, &Vector3::new(0.0, 0.0, 100.0));
//! let b = CameraPose::from_map_from_cam(&map_from_cam, &Vector3::new(10.0, 0.0, 100.0));
//! let truth = Vector3::new(3.0, 4.0, 1.0);
//! let rays: Vec<Ray> = [&a, &b]
//!     .iter()
//!     .map(|pose| Ray {
//!         lens: &lens,
//!         pose,
//!         pixel_px: lens.project(&pose.point_in_cam(&truth)).unwrap(),
//!         sigma_px: 0.5,
//!         calibration: None,
//!     })
//!     .collect();
//! let x = intersect(&rays, &IntersectOptions::default()).unwrap();
//! assert!((x.point_map_m - truth).norm() < 1e-9);
//! // Height is the weak axis of a 10 m base at 99 m.
//! assert!(x.covariance_m2[(2, 2)] > 10.0 * x.covariance_m2[(0, 0)]);
//! ```

pub mod intersect;
pub mod pose;
pub mod run;

pub use intersect::{
    intersect, intersect_correlated, IntersectOptions, Intersection, Ray, RayCalibration, RayPos,
};
pub use pose::{
    camera_pose_calibration_jacobian, camera_pose_from_imu, camera_pose_jacobian, CameraPose,
    ImuPose, PoseSigma,
};
pub use run::{
    direct_georeference, direct_georeference_correlated, Checkpoint, CheckpointResidual,
    GeorefOptions, GeorefRun, ImageObs, ImageStochastics, ModelFailure, ModelKind, PairSelection,
    PointEstimate, PointObs, ALL_IMAGES_MODEL,
};

use crate::calib::result::CalibResultError;
use crate::camera::{ProjectError, UnprojectError};

/// Errors of direct georeferencing.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum GeorefError {
    /// Fewer than two rays.
    #[error("intersection needs at least 2 rays, got {n_rays}")]
    TooFewRays {
        /// Rays given.
        n_rays: usize,
    },
    /// The rays are (nearly) parallel: no two make the minimum angle, or the normal
    /// equations are singular.
    #[error(
        "rays are nearly parallel: largest intersection angle {max_angle_deg:.4}° < \
         {min_angle_deg:.4}° (or singular normal equations)"
    )]
    NearParallel {
        /// The largest angle between two rays, degrees.
        max_angle_deg: f64,
        /// The minimum asked for, degrees.
        min_angle_deg: f64,
    },
    /// The point is not in front of a camera.
    #[error("the intersected point is behind camera of ray {ray} (z = {z_m} m)")]
    BehindCamera {
        /// Index of the ray.
        ray: usize,
        /// The point's z in that camera frame, m.
        z_m: f64,
    },
    /// A ray's pixel or σ is unusable.
    #[error("ray {ray}: {field} = {value} is invalid")]
    BadRay {
        /// Index of the ray.
        ray: usize,
        /// `pixel_px` or `sigma_px`.
        field: &'static str,
        /// The value.
        value: f64,
    },
    /// A lens could not unproject a pixel.
    #[error("ray {ray}: {source}")]
    Unproject {
        /// Index of the ray.
        ray: usize,
        /// The lens's error.
        source: UnprojectError,
    },
    /// A lens could not project the current point.
    #[error("ray {ray}: {source}")]
    Project {
        /// Index of the ray.
        ray: usize,
        /// The lens's error.
        source: ProjectError,
    },
    /// Gauss–Newton did not converge.
    #[error(
        "intersection did not converge in {iterations} iterations (last step {last_step_m} m)"
    )]
    NotConverged {
        /// Iterations used.
        iterations: usize,
        /// The last step, m.
        last_step_m: f64,
    },
    /// An IMU pose is unusable.
    #[error("IMU pose: {field}: {reason}")]
    BadPose {
        /// The field.
        field: &'static str,
        /// Why (with the image name in a campaign run).
        reason: String,
    },
    /// An image names a camera that the calibration list does not have.
    #[error("image {image}: camera index {camera} but only {n_cameras} calibrations")]
    UnknownCamera {
        /// Image name.
        image: String,
        /// Its camera index.
        camera: usize,
        /// Number of calibrations given.
        n_cameras: usize,
    },
    /// A label measured twice in one image.
    #[error("image {image}: label {label:?} is measured twice")]
    DuplicateLabel {
        /// Image name.
        image: String,
        /// Label.
        label: String,
    },
    /// A measurement with a non-finite coordinate or a σ that is not positive.
    #[error("image {image}, label {label:?}: {field} = {value} is invalid")]
    BadObservation {
        /// Image name.
        image: String,
        /// Label.
        label: String,
        /// `x_px`, `y_px` or `sigma_px`.
        field: &'static str,
        /// Its value.
        value: f64,
    },
    /// A checkpoint label given twice.
    #[error("checkpoint {label:?} is given twice")]
    DuplicateCheckpoint {
        /// Label.
        label: String,
    },
    /// A checkpoint with a non-finite coordinate or a negative σ.
    #[error("checkpoint {label:?} has a non-finite coordinate or an invalid sigma")]
    BadCheckpoint {
        /// Label.
        label: String,
    },
    /// A calibration that does not validate.
    #[error("calibration: {source}")]
    Calibration {
        /// Its error.
        source: CalibResultError,
    },
}
