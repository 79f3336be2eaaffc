//! # boresight
//!
//! Photogrammetric camera and boresight calibration: coded-target detection, a sparse
//! self-calibrating bundle adjustment, GNSS/INS boresight and lever-arm calibration, and
//! direct georeferencing, after Mostafa, *Boresight Calibration of Integrated Inertial/Camera
//! Systems*.
//!
//! ## Conventions (used everywhere inside the crate)
//! - **Pixels**: OpenCV convention, the centre of the top-left pixel is (0, 0). Formats that
//!   put it at (0.5, 0.5) (COLMAP, Metashape, AprilTag) are converted at the boundary.
//! - **Camera frame**: x right, y down, z forward (the "vision" frame). The photogrammetric
//!   frame (x right, y up, z backward) only appears at input/output, converted explicitly with
//!   [`geom::CAM_PHOTO_FROM_CAM`].
//! - **Transforms** are named by what they map: a point `p_cam = cam_from_world * p_world`.
//!   Units are part of names (`_px`, `_m`, `_rad`, `_deg`, `_s`); radians inside.
//! - **Boresight** (seed Eq. (1)): `v_body = R_c^b · v_c`, `R_c^b = R1(Θx)·R2(Θy)·R3(Θz)` with the
//!   passive elementary rotations R1, R2, R3; `v_c = M · v_cam` for the nominal mount `M`, hence
//!   `body_from_cam = R_c^b · M`. See [`geom::boresight_rcb`].
//! - **IMU attitude**: `C_ned_from_body = Rz(heading)·Ry(pitch)·Rx(roll)` (active rotations),
//!   body x forward, y right, z down.
//! - **ω-φ-κ**: `map_from_cam_photo = Rx(ω)·Ry(φ)·Rz(κ)` (active).
//! - **Mapping frame**: a local ENU tangent plane at a project origin, from WGS84 via ECEF.
//! - **`rms_reprojection_px`** = sqrt(Σ|e|²/N_points), OpenCV's definition.
//!
//! `docs/conventions.md` has worked examples of each.

pub mod adjust;
pub mod cage;
pub mod calib;
pub mod camera;
pub mod capi;
pub mod detect;
pub mod font;
pub mod geom;
pub mod georef;
pub mod io_util;
pub mod pos;
pub mod project;
pub mod report;
pub mod sim;
pub mod system;
pub mod targets;
