//! `sim`: the simulator of the seed's two calibration experiments — the terrestrial van test
//! with a surveyed cage and the calibration flight over a control field — with a physically
//! faithful image renderer, POS with realistic errors, and complete ground truth.
//!
//! | submodule | what |
//! | --- | --- |
//! | [`scenario`] | configurations, the true mount, trajectories at 200 Hz, exposures |
//! | [`render`] | area-integrating renderer through the full lens model, PSF, noise |
//! | [`hazards`] | distractors, occluders, low contrast, motion blur; the scene's prints |
//! | [`truth`] | per image the true pose and per visible target its image and flags |
//! | [`dataset`] | POS with errors (SBET, SMRMSG, CSV) and writing a dataset folder |
//! | [`exif`] | the minimal EXIF block with DateTimeOriginal and SubSecTimeOriginal |
//! | [`frames`] | the simulator's own frame arithmetic (independent of `geom`) |
//! | [`rng`] | the deterministic random number generator |
//!
//! Frames: the *world* frame is a local ENU tangent plane at a WGS84 origin; the cage's
//! local frame is placed in it by `world_from_cage`. The IMU body frame is x forward, y
//! right, z down; `body_from_cam = R_c^b · M` (seed Eq. (1)); the camera centre is
//! `p_imu + world_from_body · lever_arm_body_m`. Pixels: OpenCV convention.
//!
//! Determinism: everything random draws from [`rng::Rng`] streams derived from the seed, per
//! image and per row, so a dataset is bit-identical for a seed whatever the thread count.
//!
//! Exposure times lie on the 200 Hz POS grid (so that the written POS at an exposure is
//! exactly the truth when POS noise is off); the terrestrial exposures are taken while the
//! assembly stands still at a station.

pub mod dataset;
pub mod exif;
pub mod frames;
pub mod hazards;
pub mod render;
pub mod rng;
pub mod scenario;
pub mod truth;

pub use dataset::{write_dataset, DatasetSummary, ImageFormat, WriteOptions};
pub use hazards::Hazards;
pub use render::RenderOptions;
pub use scenario::{build_scenario, Mount, PosNoise, Scenario, ScenarioConfig, ScenarioKind};

/// Errors of the simulator.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SimError {
    /// A configuration value is not acceptable.
    #[error("simulator configuration: {field}: {message}")]
    Config {
        /// The field.
        field: String,
        /// What is wrong.
        message: String,
    },
    /// An output file could not be written.
    #[error(transparent)]
    Output(#[from] crate::io_util::OutputError),
    /// An image or JSON could not be encoded.
    #[error("cannot encode output: {message}")]
    Encode {
        /// The encoder's message.
        message: String,
    },
}
