//! Errors of the calibration workflows.

use crate::adjust::AdjustError;

/// Why a calibration could not be run or gave no trustworthy result.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CalibError {
    /// The input has no image.
    #[error("no image in the calibration input")]
    NoImages,
    /// A number in the input is NaN or infinite.
    #[error("non-finite value in {field}: {value}")]
    NonFinite {
        /// Which field (e.g. `image 3 (left04.jpg) observation of point 17: x`).
        field: String,
        /// The value.
        value: f64,
    },
    /// A value is out of its domain (σ ≤ 0, zero image size, …).
    #[error("bad value in {field}: {value} ({expected})")]
    BadValue {
        /// Which field.
        field: String,
        /// The value.
        value: f64,
        /// What was expected.
        expected: &'static str,
    },
    /// An observation refers to an object point that is not in the geometry.
    #[error("image {image} ({name}) observes unknown object point {label}")]
    UnknownLabel {
        /// 0-based image index.
        image: usize,
        /// Image name.
        name: String,
        /// The label.
        label: u64,
    },
    /// An object point label appears twice in the geometry, or twice in one image.
    #[error("object point {label} is given twice {context}")]
    DuplicateLabel {
        /// The label.
        label: u64,
        /// Where (`in the geometry`, `in image 3`).
        context: String,
    },
    /// An image sees too few known (fixed or weighted) points for its resection.
    #[error(
        "image {image} ({name}) sees {found} known object points, at least {needed} needed ({why})"
    )]
    ImageTooFewPoints {
        /// 0-based image index.
        image: usize,
        /// Image name.
        name: String,
        /// Known points seen.
        found: usize,
        /// Needed.
        needed: usize,
        /// Which method needs them.
        why: &'static str,
    },
    /// An adjustable object point without prior is seen in fewer than two images.
    #[error("object point {label} is seen in {rays} image(s): an unknown point needs at least 2")]
    PointTooFewRays {
        /// The label.
        label: u64,
        /// Images that see it.
        rays: usize,
    },
    /// A lens parameter name given to fix is not a parameter of the model.
    #[error("model {model} has no parameter {name:?} (parameters: {known})")]
    UnknownParameter {
        /// Model name.
        model: &'static str,
        /// The name given.
        name: String,
        /// The model's parameter names.
        known: String,
    },
    /// The geometry cannot determine the requested parameters (coplanar control with one
    /// image, rank-deficient normal equations, no redundancy, …).
    #[error("degenerate calibration: {reason}")]
    Degenerate {
        /// What is degenerate.
        reason: String,
    },
    /// The normal equations are singular and these parameters make up the undetermined
    /// direction (largest share first): the data cannot separate them.
    #[error("the calibration cannot determine {}: {hint}", parameters.join(", "))]
    Undetermined {
        /// The parameters, by name (`k3`, `image 2 (left03.jpg) t_z`, `object point 17 Z`).
        parameters: Vec<String>,
        /// What to do about it.
        hint: String,
    },
    /// The closed-form initialisation failed.
    #[error("initialisation failed: {reason}")]
    Initialisation {
        /// Why.
        reason: String,
    },
    /// A combination of options that is not supported.
    #[error("unsupported: {what}")]
    Unsupported {
        /// What.
        what: String,
    },
    /// The least-squares engine refused the problem.
    #[error("adjustment: {0}")]
    Adjust(#[from] AdjustError),
    /// A camera model error (bad parameter value).
    #[error("camera model: {0}")]
    Model(#[from] crate::camera::ModelError),
}
