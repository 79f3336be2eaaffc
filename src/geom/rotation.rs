//! Elementary rotations, roll-pitch-heading, ω-φ-κ, the vision ↔ photogrammetric camera flip,
//! angle helpers.
//!
//! Two families of elementary rotations exist and both are needed:
//! - **active** [`rot_x`], [`rot_y`], [`rot_z`]: the matrix turns a *vector* by `+t` about the
//!   axis (right-hand rule), e.g. `rot_z(90°) · (1,0,0) = (0,1,0)`;
//! - **passive** [`r1`], [`r2`], [`r3`] (the seed's notation): the matrix re-expresses a fixed
//!   vector in axes turned by `+t`; `r1(t) = rot_x(t)ᵀ = rot_x(−t)`, and so on.
//!
//! Gimbal-lock convention used by every angle extraction in this module and by
//! [`crate::geom::boresight_angles_from_rcb`]: when the cosine of the middle angle is below
//! [`GIMBAL_LOCK_COS`] (1e-15, which catches ±90° given exactly, where the double
//! `cos(π/2)` is 6e-17), the angle of the **right-most factor** (the one applied first to a
//! vector) is set to 0 and the whole remaining rotation goes to the left-most angle. Away from
//! the lock the right-most angle is extracted first and the left-most one from the compensated
//! matrix, so the matrix rebuilt from the returned angles equals the input to within 2e-15
//! everywhere, also just next to the lock, where the individual angles are ill-conditioned
//! (their error grows like 1e-16 / cos of the middle angle).

use nalgebra::{ArrayStorage, Matrix3};
use std::f64::consts::{PI, TAU};

/// Below this value of the cosine of the middle angle, an Euler-type decomposition is treated
/// as gimbal-locked: the right-most angle is set to 0 (see the module documentation).
pub const GIMBAL_LOCK_COS: f64 = 1e-15;

/// Degrees from radians.
#[must_use]
pub fn deg(x_rad: f64) -> f64 {
    x_rad.to_degrees()
}

/// Radians from degrees.
#[must_use]
pub fn rad(x_deg: f64) -> f64 {
    x_deg.to_radians()
}

/// Wraps an angle to (−π, π].
#[must_use]
pub fn wrap_pi(x_rad: f64) -> f64 {
    let y = x_rad.rem_euclid(TAU); // [0, 2π)
    if y > PI {
        y - TAU
    } else {
        y
    }
}

/// Wraps an angle to [0, 2π).
#[must_use]
pub fn wrap_two_pi(x_rad: f64) -> f64 {
    let y = x_rad.rem_euclid(TAU);
    // rem_euclid can return exactly TAU for tiny negative inputs (rounding).
    if y >= TAU {
        0.0
    } else {
        y
    }
}

/// Active rotation about x by `t` (rad): `[[1,0,0],[0,cos t,−sin t],[0,sin t,cos t]]`.
/// Inverse: `rot_x(−t)` (= the transpose).
#[must_use]
pub fn rot_x(t: f64) -> Matrix3<f64> {
    let (s, c) = t.sin_cos();
    Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
}

/// Active rotation about y by `t` (rad): `[[cos t,0,sin t],[0,1,0],[−sin t,0,cos t]]`.
/// Inverse: `rot_y(−t)`.
#[must_use]
pub fn rot_y(t: f64) -> Matrix3<f64> {
    let (s, c) = t.sin_cos();
    Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
}

/// Active rotation about z by `t` (rad): `[[cos t,−sin t,0],[sin t,cos t,0],[0,0,1]]`.
/// Inverse: `rot_z(−t)`.
#[must_use]
pub fn rot_z(t: f64) -> Matrix3<f64> {
    let (s, c) = t.sin_cos();
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

/// The seed's passive elementary rotation about the first axis (DEVELOPERS.md, seed Eq. (1)):
/// `R1(t) = [[1,0,0],[0,cos t,sin t],[0,−sin t,cos t]]` = `rot_x(t)ᵀ`.
#[must_use]
pub fn r1(t: f64) -> Matrix3<f64> {
    let (s, c) = t.sin_cos();
    Matrix3::new(1.0, 0.0, 0.0, 0.0, c, s, 0.0, -s, c)
}

/// The seed's passive elementary rotation about the second axis:
/// `R2(t) = [[cos t,0,−sin t],[0,1,0],[sin t,0,cos t]]` = `rot_y(t)ᵀ`.
#[must_use]
pub fn r2(t: f64) -> Matrix3<f64> {
    let (s, c) = t.sin_cos();
    Matrix3::new(c, 0.0, -s, 0.0, 1.0, 0.0, s, 0.0, c)
}

/// The seed's passive elementary rotation about the third axis:
/// `R3(t) = [[cos t,sin t,0],[−sin t,cos t,0],[0,0,1]]` = `rot_z(t)ᵀ`.
#[must_use]
pub fn r3(t: f64) -> Matrix3<f64> {
    let (s, c) = t.sin_cos();
    Matrix3::new(c, s, 0.0, -s, c, 0.0, 0.0, 0.0, 1.0)
}

/// IMU attitude: `ned_from_body = Rz(heading)·Ry(pitch)·Rx(roll)` (active rotations).
///
/// Body frame: x forward, y right, z down. NED frame: the local north-east-down frame *at the
/// vehicle*. A vector in body axes maps to NED with `v_ned = ned_from_body · v_body`.
/// Angles in radians; heading is measured from north towards east.
/// Inverse: [`rph_from_ned_from_body`].
///
/// ```
/// use boresight::geom::{ned_from_body_rph, rad};
/// use nalgebra::Vector3;
/// // Heading 90°: the nose (body x) points east (NED y).
/// let c = ned_from_body_rph(0.0, 0.0, rad(90.0));
/// assert!((c * Vector3::x() - Vector3::y()).norm() < 1e-15);
/// ```
#[must_use]
pub fn ned_from_body_rph(roll_rad: f64, pitch_rad: f64, heading_rad: f64) -> Matrix3<f64> {
    rot_z(heading_rad) * rot_y(pitch_rad) * rot_x(roll_rad)
}

/// Roll, pitch and heading (rad) from `ned_from_body` (inverse of [`ned_from_body_rph`]).
///
/// Ranges: roll in (−π, π], pitch in [−π/2, π/2], heading in [0, 2π). At gimbal lock
/// (pitch = ±90°, see [`GIMBAL_LOCK_COS`]) roll is set to 0 and the rotation about the vertical
/// goes to the heading. Uses only `atan2` (no `asin`/`acos`), so it is accurate in all
/// quadrants. `r` is assumed to be a rotation matrix.
#[must_use]
pub fn rph_from_ned_from_body(r: &Matrix3<f64>) -> (f64, f64, f64) {
    // r = [[ch cp, ch sp sr − sh cr, ch sp cr + sh sr],
    //      [sh cp, sh sp sr + ch cr, sh sp cr − ch sr],
    //      [−sp,   cp sr,            cp cr]]
    let cp = r[(2, 1)].hypot(r[(2, 2)]);
    let pitch = (-r[(2, 0)]).atan2(cp);
    let roll = if cp < GIMBAL_LOCK_COS {
        0.0
    } else {
        r[(2, 1)].atan2(r[(2, 2)])
    };
    // r · Rx(roll)ᵀ = Rz(h)·Ry(p), whose second column is (−sh, ch, 0).
    let (sr, cr) = roll.sin_cos();
    let sh = cr * r[(0, 1)] - sr * r[(0, 2)];
    let ch = cr * r[(1, 1)] - sr * r[(1, 2)];
    let heading = wrap_two_pi((-sh).atan2(ch));
    (wrap_pi(roll), pitch, heading)
}

/// Photogrammetric exterior orientation: `map_from_cam_photo = Rx(ω)·Ry(φ)·Rz(κ)` (active,
/// PATB / Pix4D / Orthority order).
///
/// `cam_photo` is the photogrammetric camera frame (x right, y up, z backward, looking along
/// −z); convert from the in-code vision camera frame with [`cam_photo_from_cam`]. `map` is the
/// ENU-like mapping frame. Inverse: [`opk_from_map_from_cam_photo`].
///
/// ```
/// use boresight::geom::{cam_photo_from_cam, map_from_cam_photo_opk, opk_from_map_from_cam_photo};
/// use nalgebra::Vector3;
/// // ω = φ = κ = 0: a nadir photo; the vision optical axis +z_cam points down (−Up).
/// let map_from_cam = map_from_cam_photo_opk(0.0, 0.0, 0.0) * cam_photo_from_cam();
/// assert_eq!(map_from_cam * Vector3::z(), -Vector3::z());
/// let (o, p, k) = opk_from_map_from_cam_photo(&map_from_cam_photo_opk(0.1, -0.2, 3.0));
/// assert!((o - 0.1).abs() < 1e-15 && (p + 0.2).abs() < 1e-15 && (k - 3.0).abs() < 1e-15);
/// ```
#[must_use]
pub fn map_from_cam_photo_opk(omega_rad: f64, phi_rad: f64, kappa_rad: f64) -> Matrix3<f64> {
    rot_x(omega_rad) * rot_y(phi_rad) * rot_z(kappa_rad)
}

/// ω, φ, κ (rad) from `map_from_cam_photo` (inverse of [`map_from_cam_photo_opk`]).
///
/// `atan2` based: ω = atan2(−R23, R33), φ = atan2(R13, √(R11²+R12²)), κ from the remaining
/// rotation. Ranges: ω, κ in (−π, π], φ in [−π/2, π/2]. At gimbal lock (φ = ±90°) κ is set to 0
/// and the rotation goes to ω. `r` is assumed to be a rotation matrix.
#[must_use]
pub fn opk_from_map_from_cam_photo(r: &Matrix3<f64>) -> (f64, f64, f64) {
    // r = [[cf ck,             −cf sk,             sf],
    //      [cw sk + sw sf ck,  cw ck − sw sf sk,  −sw cf],
    //      [sw sk − cw sf ck,  sw ck + cw sf sk,   cw cf]]
    let cf = r[(0, 0)].hypot(r[(0, 1)]);
    let phi = r[(0, 2)].atan2(cf);
    let kappa = if cf < GIMBAL_LOCK_COS {
        0.0
    } else {
        (-r[(0, 1)]).atan2(r[(0, 0)])
    };
    // r · Rz(κ)ᵀ = Rx(ω)·Ry(φ), whose second column is (0, cw, sw).
    let (sk, ck) = kappa.sin_cos();
    let cw = sk * r[(1, 0)] + ck * r[(1, 1)];
    let sw = sk * r[(2, 0)] + ck * r[(2, 1)];
    let omega = sw.atan2(cw);
    (wrap_pi(omega), phi, wrap_pi(kappa))
}

/// The vision → photogrammetric camera flip `diag(1, −1, −1)` as a constant (see
/// [`cam_photo_from_cam`]).
pub const CAM_PHOTO_FROM_CAM: Matrix3<f64> = Matrix3::from_array_storage(ArrayStorage([
    [1.0, 0.0, 0.0],
    [0.0, -1.0, 0.0],
    [0.0, 0.0, -1.0],
]));

/// `cam_photo_from_cam = diag(1, −1, −1)`: maps a vector from the in-code vision camera frame
/// (x right, y down, z forward) to the photogrammetric camera frame (x right, y up, z backward).
/// It is its own inverse, so it also serves as `cam_from_cam_photo`; e.g.
/// `map_from_cam = map_from_cam_photo · cam_photo_from_cam()`.
#[must_use]
pub fn cam_photo_from_cam() -> Matrix3<f64> {
    CAM_PHOTO_FROM_CAM
}
