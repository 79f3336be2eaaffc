//! The result of a system calibration as a plain value: camera, mount (boresight + lever arm),
//! their covariance. `georef` and `report` take it as data, without depending on the
//! calibration workflows.
//!
//! # Conventions
//! - Camera frame `cam`: x right, y down, z forward; pixels in the OpenCV convention (the
//!   centre of the top-left pixel is (0, 0)), as everywhere in the crate.
//! - Body frame: the IMU's, x forward, y right, z down.
//! - Boresight after the seed's Eq. (1): `v_body = R_c^b · v_c`, `R_c^b = R1(Θx)·R2(Θy)·R3(Θz)`
//!   (passive elementary rotations), `v_c = M · v_cam` with the fixed nominal mount `M`, hence
//!   `body_from_cam = R_c^b · M` ([`crate::geom::body_from_cam`]).
//! - Lever arm `lever_arm_body_m`: the camera's perspective centre minus the IMU reference
//!   point, in body axes, metres.
//! - Covariance order (Θx, Θy, Θz, lever x, lever y, lever z); in memory radians and metres
//!   (rad², rad·m, m²), in JSON degrees and metres (deg², deg·m, m²).
//!
//! # The JSON form (`result.json`)
//! One camera is one object; a rig (several cameras on one IMU) is `{"cameras": [...]}`
//! ([`RigCalibration`]). Field names are part of the contract:
//!
//! ```json
//! {
//!   "camera_id": "nadir", "camera_name": "Phase One iXM", "method": "integrated",
//!   "camera": {"lens": {"model": "pinhole", "fx": 1000.0, "fy": 1000.0, "cx": 320.0, "cy": 240.0},
//!              "width_px": 640, "height_px": 480},
//!   "mount": [[0, -1, 0], [1, 0, 0], [0, 0, 1]],
//!   "theta_x_deg": 0.1, "theta_y_deg": -0.2, "theta_z_deg": 0.3,
//!   "body_from_cam": [[...], [...], [...]],
//!   "lever_arm_m": [0.2, 0.0, 0.5],
//!   "sigma_theta_x_deg": 0.001, "sigma_theta_y_deg": 0.001, "sigma_theta_z_deg": 0.003,
//!   "sigma_lever_arm_m": [0.002, 0.002, 0.004],
//!   "covariance_deg_m": [[...6 values...], ...6 rows...]
//! }
//! ```
//! Matrices are row-major (a list of rows). `lever_arm_m` is in body axes. Reading checks
//! that `mount` is a rotation and that `body_from_cam` equals `R_c^b(Θ) · mount` to
//! [`BODY_FROM_CAM_TOL`] (max element difference), that the covariance is symmetric with a
//! non-negative diagonal, and that given σ agree with its diagonal. A file with σ but no
//! covariance is read as a diagonal covariance (uncorrelated), and written back with it.
//!
//! # Example
//! ```
//! use boresight::calib::result::{CalibrationMethod, SystemCalibration};
//! use boresight::camera::{AnyLens, Camera, Pinhole};
//! use boresight::geom::BoresightAngles;
//! use nalgebra::{Matrix3, Vector3};
//! let camera = Camera {
//!     lens: AnyLens::Pinhole(Pinhole { fx: 1000.0, fy: 1000.0, cx: 320.0, cy: 240.0 }),
//!     width_px: 640,
//!     height_px: 480,
//! };
//! let mount = Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
//! let calib = SystemCalibration::new(
//!     camera,
//!     mount,
//!     BoresightAngles::from_deg(0.1, -0.2, 0.3),
//!     Vector3::new(0.2, 0.0, 0.5),
//!     CalibrationMethod::Integrated,
//! );
//! let json = calib.to_json_string().unwrap();
//! let value: serde_json::Value = serde_json::from_str(&json).unwrap();
//! assert!((value["theta_x_deg"].as_f64().unwrap() - 0.1).abs() < 1e-12);
//! let back = SystemCalibration::from_json_str(&json).unwrap();
//! assert!((back.body_from_cam - calib.body_from_cam).abs().max() < 1e-15);
//! ```

use crate::camera::{Camera, LensModel, ModelError};
use crate::geom::{body_from_cam, is_rotation, BoresightAngles};
use nalgebra::{Matrix3, Matrix6, Vector3};
use serde::{Deserialize, Serialize};

/// Tolerance (max element difference) of the check `body_from_cam = R_c^b(Θ) · M`, and of
/// the orthonormality of `M`.
pub const BODY_FROM_CAM_TOL: f64 = 1e-9;

/// Relative tolerance between a σ given in a file and the square root of the covariance
/// diagonal (the file's numbers may be rounded when written by other tools).
pub const SIGMA_REL_TOL: f64 = 1e-6;

/// Errors reading or checking a calibration result.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CalibResultError {
    /// The JSON text does not parse or does not have the expected shape (this includes the
    /// validation errors below when they happen inside `serde`; their message is kept).
    #[error("calibration result JSON: {source}")]
    Json {
        /// The parser's error, with line and column.
        #[from]
        source: serde_json::Error,
    },
    /// A number is NaN or infinite.
    #[error("calibration result: {field} is not finite")]
    NonFinite {
        /// The field.
        field: &'static str,
    },
    /// The mount matrix is not a rotation.
    #[error("calibration result: mount is not a rotation (‖MᵀM − I‖ or det) beyond {tol}")]
    MountNotRotation {
        /// The tolerance used.
        tol: f64,
    },
    /// `body_from_cam` disagrees with the angles and the mount.
    #[error(
        "calibration result: body_from_cam differs from R_c^b(theta) · mount by {max_abs_diff:e} \
         (tolerance {tol:e})"
    )]
    InconsistentBodyFromCam {
        /// Largest element difference.
        max_abs_diff: f64,
        /// The tolerance.
        tol: f64,
    },
    /// The covariance is not symmetric or has a negative diagonal element.
    #[error("calibration result: covariance is invalid: {reason}")]
    BadCovariance {
        /// Why.
        reason: &'static str,
    },
    /// A σ in the file disagrees with the covariance diagonal.
    #[error("calibration result: {field} = {given} but the covariance gives {from_covariance}")]
    SigmaMismatch {
        /// The σ field.
        field: &'static str,
        /// The value in the file.
        given: f64,
        /// `sqrt` of the covariance diagonal, same unit.
        from_covariance: f64,
    },
    /// A σ is given for some parameters but not all.
    #[error("calibration result: {field} is missing while other sigma fields are given")]
    IncompleteSigma {
        /// The missing field.
        field: &'static str,
    },
    /// The lens parameters are not acceptable to the model.
    #[error("calibration result: camera: {source}")]
    BadCamera {
        /// The model's complaint.
        #[from]
        source: ModelError,
    },
    /// Two cameras of a rig share an id.
    #[error("calibration result: camera_id {id:?} appears twice")]
    DuplicateCameraId {
        /// The id.
        id: String,
    },
    /// A rig without cameras.
    #[error("calibration result: the rig has no cameras")]
    EmptyRig,
}

/// How a calibration was obtained (the method tag of a result).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum CalibrationMethod {
    /// Boresight, lever arm and camera estimated together in one bundle adjustment (the seed's
    /// second method, POS as weighted observations).
    Integrated,
    /// The two-step method: photogrammetric attitudes first, boresight by comparison with the
    /// IMU attitudes, averaged (the seed's first method).
    TwoStep,
    /// Nominal values (design drawings, no calibration).
    Nominal,
    /// Imported from another tool.
    External,
}

/// The calibration of one camera on an IMU: camera model, nominal mount `M`, boresight angles
/// Θ (seed Eq. (1)), the full `body_from_cam`, the lever arm, and their covariance.
///
/// In memory radians and metres. The serde form is the JSON contract described in the
/// [module documentation](self) (degrees, `theta_x_deg`, …); deserialising validates.
/// Build with [`SystemCalibration::new`] so that `body_from_cam` is consistent; after editing
/// fields, call [`SystemCalibration::refresh_body_from_cam`] or [`SystemCalibration::validate`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "SystemCalibrationJson", into = "SystemCalibrationJson")]
pub struct SystemCalibration {
    /// Identifier of the camera in a rig (matches the project's camera id), if any.
    pub camera_id: Option<String>,
    /// A human-readable camera name, if any.
    pub camera_name: Option<String>,
    /// How the values were obtained.
    pub method: CalibrationMethod,
    /// The camera (lens model and image size; OpenCV pixel convention).
    pub camera: Camera,
    /// The nominal mount `M`: `v_c = M · v_cam`; its columns are the camera axes (x right,
    /// y down, z forward) in body axes when Θ = 0.
    pub mount: Matrix3<f64>,
    /// The boresight angles Θx, Θy, Θz (rad), seed Eq. (1).
    pub angles: BoresightAngles,
    /// `body_from_cam = R_c^b(Θ) · M`: maps vectors from the camera frame to the body frame.
    pub body_from_cam: Matrix3<f64>,
    /// Camera perspective centre minus IMU reference point, body axes (x forward, y right,
    /// z down), metres.
    pub lever_arm_body_m: Vector3<f64>,
    /// Covariance of (Θx, Θy, Θz, lever x, lever y, lever z), units rad², rad·m, m²; `None`
    /// when unknown.
    pub covariance: Option<Matrix6<f64>>,
}

impl SystemCalibration {
    /// A calibration with `body_from_cam` computed from `angles` and `mount`, no covariance,
    /// no id or name.
    #[must_use]
    pub fn new(
        camera: Camera,
        mount: Matrix3<f64>,
        angles: BoresightAngles,
        lever_arm_body_m: Vector3<f64>,
        method: CalibrationMethod,
    ) -> Self {
        Self {
            camera_id: None,
            camera_name: None,
            method,
            camera,
            mount,
            angles,
            body_from_cam: body_from_cam(&angles, &mount),
            lever_arm_body_m,
            covariance: None,
        }
    }

    /// Recomputes `body_from_cam` from `angles` and `mount` (after editing them).
    pub fn refresh_body_from_cam(&mut self) {
        self.body_from_cam = body_from_cam(&self.angles, &self.mount);
    }

    /// σ of (Θx, Θy, Θz) in rad and of the lever arm (x, y, z) in m: the square roots of the
    /// covariance diagonal; `None` without covariance.
    #[must_use]
    pub fn sigma(&self) -> Option<[f64; 6]> {
        self.covariance
            .map(|c| std::array::from_fn(|i| c[(i, i)].max(0.0).sqrt()))
    }

    /// Checks the value: finite numbers, `mount` a rotation, `body_from_cam` equal to
    /// `R_c^b(Θ) · mount` to [`BODY_FROM_CAM_TOL`], a symmetric covariance with a non-negative
    /// diagonal, lens parameters acceptable to the model.
    ///
    /// # Errors
    /// The first failed check as a [`CalibResultError`].
    pub fn validate(&self) -> Result<(), CalibResultError> {
        let finite = |field, ok: bool| {
            if ok {
                Ok(())
            } else {
                Err(CalibResultError::NonFinite { field })
            }
        };
        finite("mount", self.mount.iter().all(|v| v.is_finite()))?;
        finite("theta_x_deg", self.angles.theta_x_rad.is_finite())?;
        finite("theta_y_deg", self.angles.theta_y_rad.is_finite())?;
        finite("theta_z_deg", self.angles.theta_z_rad.is_finite())?;
        finite(
            "body_from_cam",
            self.body_from_cam.iter().all(|v| v.is_finite()),
        )?;
        finite(
            "lever_arm_m",
            self.lever_arm_body_m.iter().all(|v| v.is_finite()),
        )?;
        if !is_rotation(&self.mount, BODY_FROM_CAM_TOL) {
            return Err(CalibResultError::MountNotRotation {
                tol: BODY_FROM_CAM_TOL,
            });
        }
        let expected = body_from_cam(&self.angles, &self.mount);
        let max_abs_diff = (expected - self.body_from_cam).abs().max();
        if max_abs_diff > BODY_FROM_CAM_TOL {
            return Err(CalibResultError::InconsistentBodyFromCam {
                max_abs_diff,
                tol: BODY_FROM_CAM_TOL,
            });
        }
        if let Some(c) = &self.covariance {
            finite("covariance_deg_m", c.iter().all(|v| v.is_finite()))?;
            check_covariance(c)?;
        }
        // The models validate in set_params; give them their own values back.
        let mut lens = self.camera.lens.clone();
        lens.set_params(&self.camera.lens.params())?;
        Ok(())
    }

    /// The JSON form (pretty-printed), see the [module documentation](self).
    ///
    /// # Errors
    /// [`CalibResultError::Json`] if serialisation fails (non-finite numbers become `null`,
    /// which reading rejects).
    pub fn to_json_string(&self) -> Result<String, CalibResultError> {
        Ok(serde_json::to_string_pretty(self)?)
    }

    /// Reads and validates the JSON form.
    ///
    /// # Errors
    /// [`CalibResultError::Json`] for syntax or shape errors and for every failed check (the
    /// message names the check, with line and column).
    pub fn from_json_str(text: &str) -> Result<Self, CalibResultError> {
        Ok(serde_json::from_str(text)?)
    }
}

fn check_covariance(c: &Matrix6<f64>) -> Result<(), CalibResultError> {
    let scale = c.abs().max().max(f64::MIN_POSITIVE);
    if (c - c.transpose()).abs().max() > 1e-9 * scale {
        return Err(CalibResultError::BadCovariance {
            reason: "not symmetric",
        });
    }
    if (0..6).any(|i| c[(i, i)] < 0.0) {
        return Err(CalibResultError::BadCovariance {
            reason: "negative diagonal element",
        });
    }
    Ok(())
}

/// Several cameras on one IMU (oblique rigs, stereo heads): one [`SystemCalibration`] each.
///
/// JSON: `{"cameras": [ {one camera}, ... ]}`; [`RigCalibration::from_json_str`] also accepts a
/// single camera object. Camera ids, when given, must be unique.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RigCalibration {
    /// The cameras, in the project's order (an image's camera index points into this list).
    pub cameras: Vec<SystemCalibration>,
}

impl RigCalibration {
    /// Checks every camera ([`SystemCalibration::validate`]) and the uniqueness of the ids.
    ///
    /// # Errors
    /// [`CalibResultError::EmptyRig`], [`CalibResultError::DuplicateCameraId`], or a camera's
    /// error.
    pub fn validate(&self) -> Result<(), CalibResultError> {
        if self.cameras.is_empty() {
            return Err(CalibResultError::EmptyRig);
        }
        let mut seen = std::collections::BTreeSet::new();
        for c in &self.cameras {
            c.validate()?;
            if let Some(id) = &c.camera_id {
                if !seen.insert(id.clone()) {
                    return Err(CalibResultError::DuplicateCameraId { id: id.clone() });
                }
            }
        }
        Ok(())
    }

    /// The camera with id `id`, if any.
    #[must_use]
    pub fn camera(&self, id: &str) -> Option<&SystemCalibration> {
        self.cameras
            .iter()
            .find(|c| c.camera_id.as_deref() == Some(id))
    }

    /// The JSON form `{"cameras": [...]}`.
    ///
    /// # Errors
    /// As [`SystemCalibration::to_json_string`].
    pub fn to_json_string(&self) -> Result<String, CalibResultError> {
        Ok(serde_json::to_string_pretty(self)?)
    }

    /// Reads `{"cameras": [...]}` or a single camera object, and validates.
    ///
    /// # Errors
    /// As [`SystemCalibration::from_json_str`], plus [`RigCalibration::validate`].
    pub fn from_json_str(text: &str) -> Result<Self, CalibResultError> {
        let value: serde_json::Value = serde_json::from_str(text)?;
        let rig = if value.get("cameras").is_some() {
            RigCalibration::deserialize(value)?
        } else {
            RigCalibration {
                cameras: vec![SystemCalibration::deserialize(value)?],
            }
        };
        rig.validate()?;
        Ok(rig)
    }
}

type Rows3 = [[f64; 3]; 3];
type Rows6 = [[f64; 6]; 6];

fn rows3(m: &Matrix3<f64>) -> Rows3 {
    std::array::from_fn(|r| std::array::from_fn(|c| m[(r, c)]))
}

fn from_rows3(r: &Rows3) -> Matrix3<f64> {
    Matrix3::from_fn(|i, j| r[i][j])
}

/// Scale from the in-memory units (rad, m) to the JSON units (deg, m) per parameter.
fn json_scale() -> [f64; 6] {
    let d = 1f64.to_degrees();
    [d, d, d, 1.0, 1.0, 1.0]
}

/// The serialised form (degrees), see the module documentation.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SystemCalibrationJson {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    camera_id: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    camera_name: Option<String>,
    method: CalibrationMethod,
    camera: Camera,
    mount: Rows3,
    theta_x_deg: f64,
    theta_y_deg: f64,
    theta_z_deg: f64,
    body_from_cam: Rows3,
    lever_arm_m: [f64; 3],
    #[serde(default)]
    sigma_theta_x_deg: Option<f64>,
    #[serde(default)]
    sigma_theta_y_deg: Option<f64>,
    #[serde(default)]
    sigma_theta_z_deg: Option<f64>,
    #[serde(default)]
    sigma_lever_arm_m: Option<[f64; 3]>,
    #[serde(default)]
    covariance_deg_m: Option<Rows6>,
}

impl From<SystemCalibration> for SystemCalibrationJson {
    fn from(c: SystemCalibration) -> Self {
        let s = json_scale();
        let sigma = c.sigma();
        let [tx, ty, tz] = c.angles.to_deg();
        Self {
            camera_id: c.camera_id,
            camera_name: c.camera_name,
            method: c.method,
            camera: c.camera,
            mount: rows3(&c.mount),
            theta_x_deg: tx,
            theta_y_deg: ty,
            theta_z_deg: tz,
            body_from_cam: rows3(&c.body_from_cam),
            lever_arm_m: c.lever_arm_body_m.into(),
            sigma_theta_x_deg: sigma.map(|v| v[0] * s[0]),
            sigma_theta_y_deg: sigma.map(|v| v[1] * s[1]),
            sigma_theta_z_deg: sigma.map(|v| v[2] * s[2]),
            sigma_lever_arm_m: sigma.map(|v| [v[3], v[4], v[5]]),
            covariance_deg_m: c
                .covariance
                .map(|m| std::array::from_fn(|r| std::array::from_fn(|k| m[(r, k)] * s[r] * s[k]))),
        }
    }
}

impl TryFrom<SystemCalibrationJson> for SystemCalibration {
    type Error = CalibResultError;

    fn try_from(j: SystemCalibrationJson) -> Result<Self, Self::Error> {
        let s = json_scale();
        let sigma_json: [Option<f64>; 6] = [
            j.sigma_theta_x_deg,
            j.sigma_theta_y_deg,
            j.sigma_theta_z_deg,
            j.sigma_lever_arm_m.map(|v| v[0]),
            j.sigma_lever_arm_m.map(|v| v[1]),
            j.sigma_lever_arm_m.map(|v| v[2]),
        ];
        const SIGMA_FIELDS: [&str; 6] = [
            "sigma_theta_x_deg",
            "sigma_theta_y_deg",
            "sigma_theta_z_deg",
            "sigma_lever_arm_m",
            "sigma_lever_arm_m",
            "sigma_lever_arm_m",
        ];
        let any_sigma = sigma_json.iter().any(Option::is_some);
        if any_sigma {
            if let Some(i) = sigma_json.iter().position(Option::is_none) {
                return Err(CalibResultError::IncompleteSigma {
                    field: SIGMA_FIELDS[i],
                });
            }
        }
        for (i, v) in sigma_json.iter().enumerate() {
            if let Some(v) = v {
                if !v.is_finite() || *v < 0.0 {
                    return Err(CalibResultError::NonFinite {
                        field: SIGMA_FIELDS[i],
                    });
                }
            }
        }
        let covariance = match (&j.covariance_deg_m, any_sigma) {
            (Some(rows), _) => {
                let m = Matrix6::from_fn(|r, k| rows[r][k] / (s[r] * s[k]));
                if !m.iter().all(|v| v.is_finite()) {
                    return Err(CalibResultError::NonFinite {
                        field: "covariance_deg_m",
                    });
                }
                check_covariance(&m)?;
                for (i, given) in sigma_json.iter().enumerate() {
                    if let Some(given) = given {
                        let from_cov = rows[i][i].max(0.0).sqrt();
                        if (given - from_cov).abs() > SIGMA_REL_TOL * from_cov.max(*given) {
                            return Err(CalibResultError::SigmaMismatch {
                                field: SIGMA_FIELDS[i],
                                given: *given,
                                from_covariance: from_cov,
                            });
                        }
                    }
                }
                Some(m)
            }
            (None, true) => Some(Matrix6::from_fn(|r, k| {
                if r == k {
                    let v = sigma_json[r].unwrap_or(0.0) / s[r];
                    v * v
                } else {
                    0.0
                }
            })),
            (None, false) => None,
        };
        let c = SystemCalibration {
            camera_id: j.camera_id,
            camera_name: j.camera_name,
            method: j.method,
            camera: j.camera,
            mount: from_rows3(&j.mount),
            angles: BoresightAngles::from_deg(j.theta_x_deg, j.theta_y_deg, j.theta_z_deg),
            body_from_cam: from_rows3(&j.body_from_cam),
            lever_arm_body_m: Vector3::from(j.lever_arm_m),
            covariance,
        };
        c.validate()?;
        Ok(c)
    }
}
