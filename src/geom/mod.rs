//! `geom`: rotations, camera axis conventions, WGS84 ↔ ECEF ↔ local ENU, lever arms.
//!
//! Everything is `f64`, nalgebra [`Matrix3`](nalgebra::Matrix3) /
//! [`Vector3`](nalgebra::Vector3), radians and metres. The worked
//! numeric example of every convention is in `docs/conventions.md`; the test
//! `geom::conventions_doc_numbers` recomputes each of its numbers.
//!
//! # Conventions
//!
//! **Naming.** A transform is named by what it maps: `p_cam = cam_from_world · p_world`;
//! `a_from_b · b_from_c = a_from_c`. Units are part of names (`_m`, `_rad`, `_deg`, `_px`).
//!
//! **Pixels.** OpenCV's convention: the centre of the top-left pixel is (0, 0).
//!
//! **Camera frames.** Inside the code the camera frame is the vision frame `cam`: x right,
//! y down, z forward (along the optical axis). The photogrammetric frame `cam_photo` (x right,
//! y up, z backward, looking along −z; PATB, Pix4D, ω-φ-κ files) appears only at input/output:
//! `v_cam_photo = cam_photo_from_cam() · v_cam` with [`CAM_PHOTO_FROM_CAM`] = diag(1, −1, −1),
//! its own inverse.
//!
//! **Elementary rotations.** Active [`rot_x`], [`rot_y`], [`rot_z`] (turn a vector by +t);
//! the seed's passive [`r1`], [`r2`], [`r3`] (`r1(t) = rot_x(t)ᵀ`), exactly as in the seed:
//! `R1(t) = [[1,0,0],[0,cos t,sin t],[0,−sin t,cos t]]`,
//! `R2(t) = [[cos t,0,−sin t],[0,1,0],[sin t,0,cos t]]`,
//! `R3(t) = [[cos t,sin t,0],[−sin t,cos t,0],[0,0,1]]`.
//!
//! **Boresight** (seed Eq. (1), [`boresight_rcb`]): `v_body = R_c^b · v_c`,
//! `R_c^b = R1(Θx)·R2(Θy)·R3(Θz)`; the frame `c` is the vision camera frame turned by the
//! fixed nominal mount `M` (`v_c = M · v_cam`), so `body_from_cam = R_c^b · M`
//! ([`body_from_cam`]). Results carry the full matrix besides the angles.
//!
//! **IMU attitude.** Body frame x forward, y right, z down;
//! `ned_from_body = Rz(heading)·Ry(pitch)·Rx(roll)` (active) in the NED frame *at the vehicle*
//! ([`ned_from_body_rph`], inverse [`rph_from_ned_from_body`], heading in [0, 2π)).
//!
//! **ω-φ-κ.** `map_from_cam_photo = Rx(ω)·Ry(φ)·Rz(κ)` (active; PATB order)
//! ([`map_from_cam_photo_opk`], inverse [`opk_from_map_from_cam_photo`], `atan2` based).
//!
//! **Gimbal lock.** Every angle extraction (boresight, roll-pitch-heading, ω-φ-κ) sets the
//! angle of the right-most factor to 0 when the middle angle is ±90° (its cosine below
//! [`GIMBAL_LOCK_COS`]): Θz = 0, roll = 0, κ = 0 respectively. The matrix rebuilt from the
//! angles equals the input to within 4e-15, also just next to the lock.
//!
//! **Geodesy.** WGS84; [`Geodetic`] is (φ, λ, ellipsoidal h); ECEF metres; ENU
//! at a point = (east, north, up along the ellipsoid normal); NED = (north, east, down). The
//! **mapping frame** is [`LocalTangentFrame`], the ENU frame at a project origin extended as a
//! Cartesian frame; the rotation from the NED frame at a vehicle to it,
//! [`LocalTangentFrame::enu_from_ned_at`], is composed exactly through ECEF (it contains the
//! meridian convergence), never approximated by the axis swap
//! [`enu_from_ned_same_point`].
//!
//! **Lever arm.** `a_body` = camera perspective centre minus IMU reference point, in body axes;
//! `p_cam = p_imu + map_from_body · a_body` ([`camera_position`]), with
//! `map_from_body = enu_from_ned_at(vehicle) · ned_from_body`
//! ([`LocalTangentFrame::map_from_body`]) and
//! `map_from_cam = map_from_body · body_from_cam`.
//!
//! **Angle-axis and quaternions.** `r = θ·n` as OpenCV's `rvec`
//! ([`rotation_from_angle_axis`], [`angle_axis_from_rotation`]), θ in [0, π]; quaternions are
//! Hamilton, `w = cos(θ/2)`, and **w first** in every serialised form
//! ([`quaternion_to_wxyz`]).
//!
//! **Derivatives** for the adjustment: [`rotation_from_angle_axis_jacobian`] (OpenCV's 3×9
//! layout) and [`boresight_rcb_jacobian`] (∂R_c^b/∂Θ).
//!
//! **Accuracy** (measured in tests/geom.rs, stated in `docs/conventions.md`): geodetic ↔ ECEF
//! round trip ≤ 3e-9 m (a few ulps of ECEF coordinates) at every latitude from −500 m to
//! 20 km; Rodrigues both ways to rounding at every angle, including near 0 and π where
//! OpenCV's `cv::Rodrigues` loses up to |r| (near 0) or ε/sin θ (near π).
//!
//! # Example
//! ```
//! use boresight::geom::*;
//! use nalgebra::{Matrix3, Vector3};
//! // A nadir camera, image top towards the vehicle's nose: cam x = body y, cam y = body −x.
//! let mount = Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
//! let angles = BoresightAngles::from_deg(0.1, -0.2, 0.3);
//! let body_from_cam = body_from_cam(&angles, &mount);
//! // The optical axis points (almost) down in body axes.
//! let axis_body = body_from_cam * Vector3::new(0.0, 0.0, 1.0);
//! assert!(axis_body.z > 0.9999);
//! // Round trip of the angles.
//! let back = boresight_angles_from_rcb(&boresight_rcb(&angles));
//! assert!((back.theta_y_rad - angles.theta_y_rad).abs() < 1e-15);
//! ```

mod angle_axis;
mod boresight;
mod geodesy;
#[cfg(feature = "proj")]
pub mod proj_crs;
pub mod projection;
mod rotation;

pub use angle_axis::{
    angle_axis_from_rotation, is_rotation, nearest_rotation, quaternion_from_rotation,
    quaternion_from_wxyz, quaternion_to_wxyz, rotation3, rotation_from_angle_axis,
    rotation_from_angle_axis_jacobian, rotation_from_quaternion, skew,
};
pub use boresight::{
    body_from_cam, boresight_angles_from_rcb, boresight_rcb, boresight_rcb_jacobian,
    BoresightAngles,
};
pub use geodesy::{
    camera_position, ecef_from_enu_rotation, ecef_from_geodetic, ecef_from_ned_rotation,
    enu_from_ned_same_point, geodetic_from_ecef, prime_vertical_radius_m, Geodetic,
    LocalTangentFrame, WGS84_A_M, WGS84_B_M, WGS84_E2, WGS84_F,
};
pub use rotation::{
    cam_photo_from_cam, deg, map_from_cam_photo_opk, ned_from_body_rph,
    opk_from_map_from_cam_photo, r1, r2, r3, rad, rot_x, rot_y, rot_z, rph_from_ned_from_body,
    wrap_pi, wrap_two_pi, CAM_PHOTO_FROM_CAM, GIMBAL_LOCK_COS,
};

/// Errors of the `geom` functions that take unchecked numeric input.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum GeomError {
    /// A quaternion `[w, x, y, z]` that cannot be normalised.
    #[error("quaternion [w, x, y, z] = {wxyz:?} cannot be normalised (norm {norm})")]
    BadQuaternion {
        /// The input, w first.
        wxyz: [f64; 4],
        /// Its norm.
        norm: f64,
    },
    /// A geodetic position with a non-finite field or a latitude beyond ±90°.
    #[error("invalid geodetic position: {field} = {value}")]
    BadGeodetic {
        /// The field (`lat_rad`, `lon_rad` or `h_m`).
        field: &'static str,
        /// Its value.
        value: f64,
    },
    /// A UTM zone that is not one (`"33N"`: zone 1–60 and the hemisphere N or S).
    #[error("invalid UTM zone \"{zone}\": {reason}")]
    BadUtmZone {
        /// The zone as written.
        zone: String,
        /// What is wrong.
        reason: &'static str,
    },
    /// A matrix that cannot be turned into a rotation.
    #[error("matrix is not usable as a rotation: {reason}")]
    NotARotation {
        /// Why.
        reason: &'static str,
    },
}
