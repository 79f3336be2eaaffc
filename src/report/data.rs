//! The plain data values the report renders, with their serde form (the `report.json` schema).
//!
//! Every field is a plain number, string or list, so any stage (the calibration workflows,
//! `georef`, an external tool) can produce a [`ReportData`] without this module depending on
//! it. Sections whose data are empty are left out of the report.
//!
//! ## Frames and units
//! - **Mapping frame**: the project's local ENU tangent plane, metres: `x_m` east, `y_m` north,
//!   `z_m` up. Checkpoint residuals are `computed − reference` (the coordinate from the
//!   adjustment or from direct georeferencing minus the surveyed one), per axis, in metres.
//! - **Pixels**: OpenCV convention, the centre of the top-left pixel is (0, 0), x right, y down.
//!   Image residuals are `projected − observed`, in pixels.
//!
//! ## `report.json` schema
//! ```json
//! {
//!   "title": "Terrestrial calibration, van test",
//!   "summary": {"sigma0": 1.02, "rms_reprojection_px": 0.31, "converged": true,
//!               "iterations": 7, "termination": "relative cost change < 1e-10",
//!               "n_observations": 5124, "items": [{"name": "Camera", "value": "3k x 2k"}]},
//!   "parameters": [{"group": "boresight", "name": "Θx", "value": 0.0123, "sigma": 0.0004,
//!                   "unit": "deg", "fixed": false}],
//!   "checkpoints": [{"label": "T17", "role": "check", "model": "6-7",
//!                    "x_m": 10.2, "y_m": 4.1, "z_m": 1.5,
//!                    "dx_m": 0.002, "dy_m": -0.001, "dz_m": 0.0005}],
//!   "sensor": {"width_px": 3072, "height_px": 2048},
//!   "image_residuals": [{"image": "img_0001.png", "x_px": 1034.2, "y_px": 220.8,
//!                        "ex_px": 0.12, "ey_px": -0.3}],
//!   "distortion": [{"label": "radial", "valid_radius_px": 1700.0,
//!                   "samples": [{"radius_px": 0.0, "radial_px": 0.0}]}],
//!   "correlation": {"names": ["f", "cx"], "values": [[1.0, 0.1], [0.1, 1.0]]},
//!   "trajectory": [{"t_s": 0.0, "x_m": 0.0, "y_m": 0.0, "z_m": 0.0}],
//!   "exposures": [{"image": "img_0001.png", "x_m": 1.0, "y_m": 2.0, "z_m": 1.5,
//!                  "heading_rad": 0.3}]
//! }
//! ```
//! Only `title` is required; every other key may be left out (empty list, `null`). `role` is
//! `"check"` (default) or `"control"`; `model` (the stereo model or group name) is optional.
//! Unknown keys are rejected, so a misspelt key is reported rather than silently ignored.

use serde::{Deserialize, Serialize};

/// Everything a report shows. See the [module documentation](self) for the JSON schema.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReportData {
    /// The report title (first heading of the HTML page).
    pub title: String,
    /// The summary block at the top: σ0, RMS, convergence.
    #[serde(default)]
    pub summary: Summary,
    /// Estimated parameters with their standard deviations (camera, boresight, lever arm).
    #[serde(default)]
    pub parameters: Vec<ParameterEstimate>,
    /// Control and checkpoint residuals in the mapping frame.
    #[serde(default)]
    pub checkpoints: Vec<CheckpointResidual>,
    /// The image frame size, for the image-residual and coverage figures. When absent the
    /// frame is the bounding box of the observations.
    #[serde(default)]
    pub sensor: Option<SensorSize>,
    /// Image residuals of every observation.
    #[serde(default)]
    pub image_residuals: Vec<ImageResidual>,
    /// Distortion curves (one or more, e.g. radial and its parts, or several calibrations).
    #[serde(default)]
    pub distortion: Vec<DistortionCurve>,
    /// The correlation matrix of the estimated parameters.
    #[serde(default)]
    pub correlation: Option<CorrelationMatrix>,
    /// The vehicle trajectory (plan view).
    #[serde(default)]
    pub trajectory: Vec<TrajectoryPoint>,
    /// Camera exposure stations.
    #[serde(default)]
    pub exposures: Vec<ExposureStation>,
    /// Observations rejected by data snooping (Baarda's w-test), in rejection order.
    #[serde(default)]
    pub rejected: Vec<RejectedObservation>,
}

/// One observation rejected by data snooping.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RejectedObservation {
    /// What it was: `image point`, `control point`, `POS position`, …
    pub kind: String,
    /// The image, for an image observation.
    #[serde(default)]
    pub image: Option<String>,
    /// The point label, where there is one.
    #[serde(default)]
    pub label: Option<String>,
    /// Standardised residual w when it was rejected.
    pub w: f64,
    /// Redundancy number of its worst component (0 … 1).
    pub redundancy_number: f64,
    /// Its residual in the final solution (projected − measured, px), for an image point.
    #[serde(default)]
    pub residual_px: Option<[f64; 2]>,
}

/// The summary of the adjustment shown at the top of the report. Every item is optional.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Summary {
    /// A-posteriori standard deviation of unit weight σ0 (dimensionless).
    #[serde(default)]
    pub sigma0: Option<f64>,
    /// `rms_reprojection_px` = sqrt(Σ|e|²/N_points), OpenCV's definition, pixels.
    #[serde(default)]
    pub rms_reprojection_px: Option<f64>,
    /// Whether the solver converged.
    #[serde(default)]
    pub converged: Option<bool>,
    /// Number of solver iterations.
    #[serde(default)]
    pub iterations: Option<u32>,
    /// The solver's termination message.
    #[serde(default)]
    pub termination: Option<String>,
    /// Number of observations (image points).
    #[serde(default)]
    pub n_observations: Option<u64>,
    /// Further name/value lines shown in the summary block, in order.
    #[serde(default)]
    pub items: Vec<SummaryItem>,
}

/// A free name/value line of the summary block.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SummaryItem {
    /// What the value is, e.g. `"Boresight Θz"`.
    pub name: String,
    /// The value as it should be shown, with its unit, e.g. `"0.0123° ± 0.0004°"`.
    pub value: String,
}

/// One estimated parameter with its a-posteriori standard deviation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParameterEstimate {
    /// The parameter group, e.g. `"camera"`, `"boresight"`, `"lever arm"`; one table per
    /// group, in order of first appearance.
    #[serde(default)]
    pub group: Option<String>,
    /// The parameter name, e.g. `"f"`, `"Θx"`.
    pub name: String,
    /// The estimate, in `unit`.
    pub value: f64,
    /// Its standard deviation, in `unit`; `None` when fixed or not computed.
    #[serde(default)]
    pub sigma: Option<f64>,
    /// The unit as shown, e.g. `"px"`, `"deg"`, `"m"`, or empty.
    #[serde(default)]
    pub unit: String,
    /// Whether the parameter was held fixed.
    #[serde(default)]
    pub fixed: bool,
}

/// Whether a ground point was used in the adjustment or only to check it.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PointRole {
    /// A ground control point (used in the adjustment; seed Figure 5).
    Control,
    /// An independent checkpoint (not used in the adjustment; seed Figure 6 and Tables 1-6).
    #[default]
    Check,
}

/// The residual of one control or checkpoint, in the local ENU mapping frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CheckpointResidual {
    /// The point's label, e.g. `"T17"`.
    pub label: String,
    /// Control or checkpoint (default: checkpoint).
    #[serde(default)]
    pub role: PointRole,
    /// The group the residual belongs to, e.g. the stereo model `"6-7"` (seed Table 2), or
    /// `None`. Statistics are given per group and overall.
    #[serde(default)]
    pub model: Option<String>,
    /// Reference (surveyed) easting, metres.
    pub x_m: f64,
    /// Reference (surveyed) northing, metres.
    pub y_m: f64,
    /// Reference (surveyed) height, metres.
    pub z_m: f64,
    /// Residual in easting, `computed − reference`, metres.
    pub dx_m: f64,
    /// Residual in northing, `computed − reference`, metres.
    pub dy_m: f64,
    /// Residual in height, `computed − reference`, metres.
    pub dz_m: f64,
}

/// The image frame size in pixels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorSize {
    /// Width in pixels (x from 0 at the centre of the left column).
    pub width_px: u32,
    /// Height in pixels.
    pub height_px: u32,
}

/// The residual of one image observation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImageResidual {
    /// The image name (as in the detection output).
    pub image: String,
    /// Observed x, pixels, OpenCV convention (centre of the top-left pixel is (0, 0)).
    pub x_px: f64,
    /// Observed y, pixels, y down.
    pub y_px: f64,
    /// Residual in x, `projected − observed`, pixels.
    pub ex_px: f64,
    /// Residual in y, `projected − observed`, pixels.
    pub ey_px: f64,
}

/// One sample of a distortion curve.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DistortionSample {
    /// Distance from the principal point of the undistorted image point, pixels.
    pub radius_px: f64,
    /// Radial displacement (distorted − undistorted radius), pixels.
    pub radial_px: f64,
}

/// A distortion curve: radial displacement against radius.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DistortionCurve {
    /// The legend label, e.g. `"Brown–Fraser K1–K3"`.
    pub label: String,
    /// The largest radius covered by observations (or the model's valid region); the region
    /// beyond it is shaded as extrapolated. `None` when unknown.
    #[serde(default)]
    pub valid_radius_px: Option<f64>,
    /// Samples in increasing radius.
    pub samples: Vec<DistortionSample>,
}

/// A correlation matrix with its parameter names.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CorrelationMatrix {
    /// Parameter names, in matrix order (e.g. from the lens model's `params()` table).
    pub names: Vec<String>,
    /// Row-major square matrix, `values[i][j]` = correlation of parameters i and j, in [−1, 1].
    pub values: Vec<Vec<f64>>,
}

/// One point of the vehicle trajectory, in the mapping frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrajectoryPoint {
    /// Time, seconds (any epoch), or `None`.
    #[serde(default)]
    pub t_s: Option<f64>,
    /// Easting, metres.
    pub x_m: f64,
    /// Northing, metres.
    pub y_m: f64,
    /// Height, metres.
    #[serde(default)]
    pub z_m: f64,
}

/// A camera exposure station (the projection centre at exposure time), in the mapping frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExposureStation {
    /// The image taken there.
    pub image: String,
    /// Easting, metres.
    pub x_m: f64,
    /// Northing, metres.
    pub y_m: f64,
    /// Height, metres.
    #[serde(default)]
    pub z_m: f64,
    /// Heading of the vehicle body x axis, radians clockwise from north, or `None`.
    #[serde(default)]
    pub heading_rad: Option<f64>,
}

impl ReportData {
    /// Parses a `report.json` text.
    ///
    /// # Errors
    /// [`super::ReportError::Json`] naming `source_name` with the line and column of the error.
    pub fn from_json(text: &str, source_name: &str) -> Result<Self, super::ReportError> {
        let data: Self = serde_json::from_str(text).map_err(|e| super::ReportError::Json {
            path: source_name.to_string(),
            line: e.line(),
            column: e.column(),
            // serde_json appends " at line L column C", which the error already carries.
            message: {
                let m = e.to_string();
                match m.rfind(" at line ") {
                    Some(i) => m[..i].to_string(),
                    None => m,
                }
            },
        })?;
        data.validate()?;
        Ok(data)
    }

    /// Checks values a figure or table could not render: non-finite numbers, a correlation
    /// matrix that is not square or not named.
    ///
    /// # Errors
    /// [`super::ReportError::Invalid`] naming the field.
    pub fn validate(&self) -> Result<(), super::ReportError> {
        let bad = |field: String, reason: &str| super::ReportError::Invalid {
            field,
            reason: reason.to_string(),
        };
        for (i, p) in self.parameters.iter().enumerate() {
            if !p.value.is_finite() || p.sigma.is_some_and(|s| !s.is_finite() || s < 0.0) {
                return Err(bad(
                    format!("parameters[{i}] ({})", p.name),
                    "value and sigma must be finite, sigma not negative",
                ));
            }
        }
        for (i, c) in self.checkpoints.iter().enumerate() {
            for (k, v) in [
                ("x_m", c.x_m),
                ("y_m", c.y_m),
                ("z_m", c.z_m),
                ("dx_m", c.dx_m),
                ("dy_m", c.dy_m),
                ("dz_m", c.dz_m),
            ] {
                if !v.is_finite() {
                    return Err(bad(format!("checkpoints[{i}].{k}"), "not a finite number"));
                }
            }
        }
        for (i, r) in self.image_residuals.iter().enumerate() {
            for (k, v) in [
                ("x_px", r.x_px),
                ("y_px", r.y_px),
                ("ex_px", r.ex_px),
                ("ey_px", r.ey_px),
            ] {
                if !v.is_finite() {
                    return Err(bad(
                        format!("image_residuals[{i}].{k}"),
                        "not a finite number",
                    ));
                }
            }
        }
        for (i, c) in self.distortion.iter().enumerate() {
            if c.samples
                .iter()
                .any(|s| !s.radius_px.is_finite() || !s.radial_px.is_finite())
            {
                return Err(bad(
                    format!("distortion[{i}].samples"),
                    "not a finite number",
                ));
            }
        }
        if let Some(m) = &self.correlation {
            let n = m.names.len();
            if m.values.len() != n {
                return Err(bad(
                    "correlation.values".into(),
                    "must have one row per name",
                ));
            }
            for (i, row) in m.values.iter().enumerate() {
                if row.len() != n {
                    return Err(bad(
                        format!("correlation.values[{i}]"),
                        "must have one column per name",
                    ));
                }
                if row.iter().any(|v| !v.is_finite() || v.abs() > 1.0 + 1e-9) {
                    return Err(bad(
                        format!("correlation.values[{i}]"),
                        "correlations must be finite and within [-1, 1]",
                    ));
                }
            }
        }
        for (i, p) in self.trajectory.iter().enumerate() {
            if !p.x_m.is_finite() || !p.y_m.is_finite() || !p.z_m.is_finite() {
                return Err(bad(format!("trajectory[{i}]"), "not a finite number"));
            }
        }
        for (i, p) in self.exposures.iter().enumerate() {
            if !p.x_m.is_finite() || !p.y_m.is_finite() || !p.z_m.is_finite() {
                return Err(bad(format!("exposures[{i}]"), "not a finite number"));
            }
        }
        Ok(())
    }
}
