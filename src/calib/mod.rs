//! `calib`: calibration workflows (to come, see the open issues) and their result type
//! [`SystemCalibration`] ([`result`]), a plain value that `georef` and `report` take as data.

pub mod result;

pub use result::{CalibResultError, CalibrationMethod, RigCalibration, SystemCalibration};
