//! The cameras of a calibration result file, for `boresight export`: a camera calibration's
//! `calibration.json` ([`super::workflow::CalibrationSummary`], written by
//! `boresight calibrate-camera`) or a system calibration result (one [`SystemCalibration`],
//! or a rig `{"cameras": [...]}`, [`RigCalibration`]). The kind is told from the content.
//!
//! The cameras are in the crate's conventions (OpenCV pixel origin, camera x right, y down,
//! z forward); writing them in another format goes through [`crate::camera::io`].
//!
//! ```
//! use boresight::calib::export::{result_cameras, ResultKind};
//! let text = r#"{"model": "pinhole", "width_px": 640, "height_px": 480,
//!   "intrinsics": [{"name": "fx", "value": 500.0}, {"name": "fy", "value": 501.0},
//!                  {"name": "cx", "value": 320.0}, {"name": "cy", "value": 240.0}]}"#;
//! let r = result_cameras(text, "calibration.json").unwrap();
//! assert_eq!(r.kind, ResultKind::CameraCalibration);
//! assert_eq!(r.cameras[0].camera.width_px, 640);
//! ```

use super::{CalibResultError, RigCalibration, SystemCalibration};
use crate::camera::{AnyLens, Camera};
use serde_json::Value;

/// Which kind of result a file holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ResultKind {
    /// `calibration.json` of `boresight calibrate-camera`.
    CameraCalibration,
    /// A system calibration (camera, mount, boresight, lever arm): one camera.
    System,
    /// A rig of system calibrations.
    Rig,
}

/// One camera of a result.
#[derive(Debug, Clone, PartialEq)]
pub struct ResultCamera {
    /// The camera id (system results; `None` when absent).
    pub camera_id: Option<String>,
    /// The camera.
    pub camera: Camera,
}

/// The cameras of a result file.
#[derive(Debug, Clone, PartialEq)]
pub struct ResultCameras {
    /// What the file is.
    pub kind: ResultKind,
    /// Its cameras (one, except for rigs).
    pub cameras: Vec<ResultCamera>,
}

/// Errors reading a result file's cameras.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ResultFileError {
    /// Not JSON, or not one of the known result kinds.
    #[error("{file}: expected a calibration result (calibration.json of calibrate-camera, or a system calibration result JSON): {reason}")]
    Unknown {
        /// The file.
        file: String,
        /// Why.
        reason: String,
    },
    /// A `calibration.json` whose camera cannot be rebuilt.
    #[error("{file}: key `{key}`: {reason}")]
    BadCalibration {
        /// The file.
        file: String,
        /// The key at fault.
        key: String,
        /// Why.
        reason: String,
    },
    /// A system calibration result that fails its checks.
    #[error("{file}: {source}")]
    System {
        /// The file.
        file: String,
        /// The check that failed.
        source: CalibResultError,
    },
}

/// The cameras of a result file's text; `file` names it in errors.
///
/// A `calibration.json` gives its `camera` object (boresight's camera JSON); files written
/// before that key existed are rebuilt from `model`, `width_px`, `height_px` and the
/// `intrinsics` values (every model but `brown_fraser`, whose pixel pitch they lack). A
/// system result is read and validated by [`RigCalibration::from_json_str`] (which also
/// takes a single [`SystemCalibration`]).
///
/// # Errors
/// [`ResultFileError`] naming the file and the key or check at fault.
pub fn result_cameras(text: &str, file: &str) -> Result<ResultCameras, ResultFileError> {
    let v: Value = serde_json::from_str(text).map_err(|e| ResultFileError::Unknown {
        file: file.to_string(),
        reason: e.to_string(),
    })?;
    let Some(obj) = v.as_object() else {
        return Err(ResultFileError::Unknown {
            file: file.to_string(),
            reason: "the top level is not an object".into(),
        });
    };
    if obj.contains_key("intrinsics") {
        let camera = calibration_camera(&v, file)?;
        return Ok(ResultCameras {
            kind: ResultKind::CameraCalibration,
            cameras: vec![ResultCamera {
                camera_id: None,
                camera,
            }],
        });
    }
    if obj.contains_key("cameras") || obj.contains_key("mount") {
        let kind = if obj.contains_key("cameras") {
            ResultKind::Rig
        } else {
            ResultKind::System
        };
        let rig =
            RigCalibration::from_json_str(text).map_err(|source| ResultFileError::System {
                file: file.to_string(),
                source,
            })?;
        return Ok(ResultCameras {
            kind,
            cameras: rig
                .cameras
                .into_iter()
                .map(|c: SystemCalibration| ResultCamera {
                    camera_id: c.camera_id,
                    camera: c.camera,
                })
                .collect(),
        });
    }
    Err(ResultFileError::Unknown {
        file: file.to_string(),
        reason:
            "no `intrinsics` (calibration.json), `mount` (system result) or `cameras` (rig) key"
                .into(),
    })
}

fn calibration_camera(v: &Value, file: &str) -> Result<Camera, ResultFileError> {
    let bad = |key: &str, reason: String| ResultFileError::BadCalibration {
        file: file.to_string(),
        key: key.to_string(),
        reason,
    };
    if let Some(c) = v.get("camera") {
        return serde_json::from_value::<Camera>(c.clone())
            .map_err(|e| bad("camera", format!("expected a boresight camera: {e}")));
    }
    let model = v
        .get("model")
        .and_then(Value::as_str)
        .ok_or_else(|| bad("model", "expected a model name".into()))?;
    if model == "brown_fraser" {
        return Err(bad(
            "camera",
            "a brown_fraser calibration needs the `camera` object (the pixel pitch is not in the intrinsics); rerun calibrate-camera or use camera.json".into(),
        ));
    }
    let size = |key: &str| {
        v.get(key)
            .and_then(Value::as_u64)
            .and_then(|n| u32::try_from(n).ok())
            .filter(|n| *n > 0)
            .ok_or_else(|| bad(key, "expected a positive image size, px".into()))
    };
    let (width_px, height_px) = (size("width_px")?, size("height_px")?);
    let params = v
        .get("intrinsics")
        .and_then(Value::as_array)
        .ok_or_else(|| bad("intrinsics", "expected a list".into()))?
        .iter()
        .enumerate()
        .map(|(i, p)| {
            p.get("value").and_then(Value::as_f64).ok_or_else(|| {
                bad(
                    &format!("intrinsics[{i}].value"),
                    "expected a number".into(),
                )
            })
        })
        .collect::<Result<Vec<f64>, _>>()?;
    let lens = AnyLens::from_name_and_params(model, &params)
        .map_err(|e| bad("intrinsics", e.to_string()))?;
    Ok(Camera {
        lens,
        width_px,
        height_px,
    })
}
