//! `system`: boresight and lever-arm calibration of cameras on a GNSS-aided INS, by the seed's
//! two methods.
//!
//! - [`integrated`] — **Method 2**: one self-calibrating bundle adjustment whose unknowns are
//!   the intrinsics of every camera, one IMU pose per exposure epoch, the object points, the
//!   boresight angles Θ and the lever arm of every camera, optionally one GNSS offset per
//!   strip and an exposure-time latency; the POS positions and attitudes enter as weighted
//!   observations (optionally with a first-order Gauss–Markov time correlation), control
//!   points as weighted or fixed points. It works without any ground control: then the datum
//!   comes from the POS alone, and the surveyed points serve only as checkpoints.
//! - [`two_step`] — **Method 1**: a self-calibrating bundle adjustment on ground control
//!   gives each image's exterior orientation; per image `R_c^b = (R_b^m)ᵀ·R_c^m` and the lever
//!   arm `a = (R_b^m)ᵀ·(C − P_imu)`; the boresight is the robust average of those rotations and
//!   the lever arm the robust mean, each with its σ and the spread over the images.
//!
//! # Frames and conventions
//! - Map frame: the local ENU tangent plane at the project origin ([`LocalTangentFrame`]), m.
//! - IMU attitude: roll, pitch, true heading of the body (x forward, y right, z down) in the
//!   NED frame at the vehicle, `ned_from_body = Rz(h)·Ry(p)·Rx(r)`; `map_from_body =
//!   enu_from_ned_at(vehicle) · ned_from_body`, exact.
//! - Boresight (seed Eq. (1)): `body_from_cam = R_c^b(Θ) · M` with `R_c^b = R1(Θx)·R2(Θy)·
//!   R3(Θz)` and `M` the fixed nominal mount (`v_c = M · v_cam`).
//! - Lever arm: the camera's perspective centre minus the IMU reference point, body axes, m.
//! - Pixels: OpenCV convention (centre of the top-left pixel at (0, 0)); image residuals are
//!   projected − observed; POS residuals estimated − observed.
//! - σ: all reported σ and covariances are a-posteriori (the a-priori cofactor scaled by
//!   σ0²), as the calibration module does.
//!
//! [`LocalTangentFrame`]: crate::geom::LocalTangentFrame

mod integrated;
pub mod output;
pub mod project;
pub(crate) mod residuals;
pub mod run;
pub mod simulated;
mod twostep;

pub use integrated::{
    integrated, EpochResult, ImageResult, IntegratedResult, PointResult, TimeOffsetCheck,
};
pub use twostep::{two_step, TwoStepImage, TwoStepResult};

use nalgebra::{Matrix3, Vector3};
use serde::Serialize;

use crate::adjust::{Loss, SolverOptions};
use crate::camera::Camera;
use crate::geom::{BoresightAngles, Geodetic};

/// Errors of the system calibration.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SystemError {
    /// An input value is not acceptable.
    #[error("{what}: {reason}")]
    Input {
        /// Which input (image, point, camera, option).
        what: String,
        /// Why.
        reason: String,
    },
    /// The geometry cannot determine the unknowns.
    #[error("degenerate geometry: {reason}")]
    Degenerate {
        /// Diagnosis.
        reason: String,
    },
    /// The adjustment engine failed.
    #[error(transparent)]
    Adjust(#[from] crate::adjust::AdjustError),
    /// The camera self-calibration (two-step, step 1) failed.
    #[error(transparent)]
    Calib(#[from] crate::calib::CalibError),
    /// A lens could not be set up.
    #[error(transparent)]
    Model(#[from] crate::camera::ModelError),
}

/// The POS (GNSS/INS) observation of the IMU at one exposure.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PosObservation {
    /// Exposure time, GPS seconds of week (continuous base).
    pub time_s: f64,
    /// Position of the IMU reference point.
    pub geodetic: Geodetic,
    /// Roll, rad.
    pub roll_rad: f64,
    /// Pitch, rad.
    pub pitch_rad: f64,
    /// True heading, rad.
    pub heading_rad: f64,
    /// σ of the position (north, east, down, m) and attitude (roll, pitch, heading, rad).
    pub sigma: crate::georef::PoseSigma,
    /// Velocity east, north, up at the vehicle, m/s (for the latency).
    pub velocity_enu_m_s: Vector3<f64>,
    /// d(roll, pitch, heading)/dt, rad/s (for the latency).
    pub attitude_rate_rad_s: Vector3<f64>,
    /// Strip (flight line or run) the exposure belongs to, for per-strip GNSS offsets.
    pub strip: Option<String>,
}

/// One measured point in an image (OpenCV pixel convention).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ImagePoint {
    /// The object point's label (cage/control label).
    pub label: u64,
    /// Column, px.
    pub x_px: f64,
    /// Row, px.
    pub y_px: f64,
    /// σ of each coordinate, px (> 0).
    pub sigma_px: f64,
}

/// One image: its camera, the POS at its exposure, its measurements.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SystemImage {
    /// Image name.
    pub name: String,
    /// Index into the camera list.
    pub camera: usize,
    /// The POS at exposure. Images of several cameras exposed at the same time (same
    /// `time_s` and pose) share one IMU pose unknown.
    pub pos: PosObservation,
    /// Measurements (a label at most once).
    pub points: Vec<ImagePoint>,
}

/// How a surveyed point enters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PointRole {
    /// Control: a weighted point with the survey σ (east, north, up, m); σ 0 on all axes
    /// fixes it.
    Control {
        /// σ east, north, up, m.
        sigma_m: [f64; 3],
    },
    /// Checkpoint: adjusted as an unknown (tie) point, compared with the survey afterwards.
    Check,
}

/// A surveyed point in the map frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SurveyedPoint {
    /// Label.
    pub label: u64,
    /// Position, map frame (ENU at the project origin), m.
    pub position_map_m: Vector3<f64>,
    /// Control or checkpoint.
    pub role: PointRole,
}

/// One camera of the system: its initial calibration and what to estimate.
#[derive(Debug, Clone, PartialEq)]
pub struct SystemCamera {
    /// Identifier (for names in the output).
    pub id: String,
    /// Initial camera (lens model family and starting values; image size).
    pub initial: Camera,
    /// Names of intrinsics held fixed ([`crate::camera::ParamSpec`] names).
    pub fixed_params: Vec<String>,
    /// Nominal mount `M` (`v_c = M · v_cam`).
    pub mount: Matrix3<f64>,
    /// Initial boresight angles.
    pub boresight: BoresightAngles,
    /// Initial lever arm, body axes, m.
    pub lever_arm_body_m: Vector3<f64>,
    /// Which of Θx, Θy, Θz are estimated (the others stay at their initial value).
    pub free_boresight: [bool; 3],
    /// Which lever-arm components are estimated.
    pub free_lever_arm: [bool; 3],
    /// A-priori σ of the initial boresight angles, rad, as a weighted observation (`None`:
    /// no prior).
    pub boresight_prior_sigma_rad: Option<Vector3<f64>>,
    /// A-priori σ of the initial lever arm, m (`None`: no prior; a measured lever arm is
    /// usually given here).
    pub lever_arm_prior_sigma_m: Option<Vector3<f64>>,
}

/// Options of the system calibration.
#[derive(Debug, Clone)]
pub struct SystemOptions {
    /// Robust loss on the image residuals (whitened), `None`: least squares.
    pub loss: Option<Loss>,
    /// Solver options.
    pub solver: SolverOptions,
    /// Estimate one GNSS position offset per strip ([`PosObservation::strip`]).
    pub strip_offsets: bool,
    /// Initial exposure-time latency, s (the true exposure is at `time_s + latency`).
    pub latency_s: f64,
    /// Estimate the latency.
    pub latency_free: bool,
    /// Correlation time τ of the POS errors, s: consecutive epochs are correlated by
    /// `exp(−Δt/τ)` (first-order Gauss–Markov); 0 treats them as independent.
    pub pos_correlation_time_s: f64,
    /// Use the POS attitude as observations (Method 2 as the seed describes it: true).
    pub use_attitude: bool,
    /// Use the POS position as observations (true).
    pub use_position: bool,
    /// Correlations above this are listed (default 0.9).
    pub correlation_threshold: f64,
    /// Baarda data snooping of the image observations (Method 2; the POS observations are not
    /// tested): reject the one with the largest standardised residual |w| above this critical
    /// value (3.29 = α0 0.001, two-sided), re-solve, repeat. The rejected observations are
    /// listed in [`integrated::IntegratedResult::rejected`] and left out of the residual
    /// statistics. `None` (default): no snooping.
    pub data_snooping: Option<f64>,
}

impl Default for SystemOptions {
    fn default() -> Self {
        Self {
            loss: None,
            solver: SolverOptions {
                max_iterations: 100,
                function_tolerance: 1e-12,
                gradient_tolerance: 1e-14,
                parameter_tolerance: 1e-12,
                ..SolverOptions::default()
            },
            strip_offsets: false,
            latency_s: 0.0,
            latency_free: false,
            pos_correlation_time_s: 0.0,
            use_attitude: true,
            use_position: true,
            correlation_threshold: 0.9,
            data_snooping: None,
        }
    }
}

/// A named correlation between two estimated parameters.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Correlation {
    /// First parameter (`cam0 theta_x`, `cam0 fx`, …).
    pub a: String,
    /// Second parameter.
    pub b: String,
    /// ρ.
    pub rho: f64,
}
