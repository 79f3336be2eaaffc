//! The boresight rotation after the seed's Eq. (1) (Mostafa, *Boresight Calibration of
//! Integrated Inertial/Camera Systems*).
//!
//! `v_body = R_c^b · v_c` with `R_c^b = R1(Θx)·R2(Θy)·R3(Θz)` and the **passive** elementary
//! rotations [`r1`], [`r2`], [`r3`]. Written out (the seed's Eq. (1)), with `cx = cos Θx`, …:
//!
//! ```text
//! R_c^b = [ cy·cz                 cy·sz                 −sy   ]
//!         [ sx·sy·cz − cx·sz      sx·sy·sz + cx·cz      sx·cy ]
//!         [ cx·sy·cz + sx·sz      cx·sy·sz − sx·cz      cx·cy ]
//! ```
//!
//! The frame `c` is the vision camera frame (x right, y down, z forward) turned by the user's
//! fixed nominal mount `M`, so that `c` = body when all Θ = 0: `v_c = M · v_cam`, hence
//! `body_from_cam = R_c^b · M` ([`body_from_cam`]). `M` is a signed permutation for the usual
//! mounts, e.g. a nadir-looking camera whose image top points forward has
//! `M = [[0,−1,0],[1,0,0],[0,0,1]]`: the columns of `M` are the camera axes in body axes
//! (cam x = body y, cam y = body −x, cam z = body z = down); see `docs/conventions.md`.
//!
//! Since `R1(t) = Rx(−t)` etc., `R_c^b = Rx(−Θx)·Ry(−Θy)·Rz(−Θz)`; the inverse
//! [`boresight_angles_from_rcb`] therefore shares the ω-φ-κ extraction and its gimbal-lock
//! convention: at Θy = ±90° (`cos Θy` below [`GIMBAL_LOCK_COS`]) **Θz is set to 0** and the
//! remaining rotation goes to Θx.

use super::rotation::{opk_from_map_from_cam_photo, r1, r2, r3, wrap_pi};
use nalgebra::Matrix3;
use serde::{Deserialize, Serialize};

#[cfg(doc)]
use super::rotation::GIMBAL_LOCK_COS;

/// The three boresight angles Θx, Θy, Θz of the seed's Eq. (1), in radians.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct BoresightAngles {
    /// Θx (rad), the angle of the passive rotation R1 about the first axis.
    pub theta_x_rad: f64,
    /// Θy (rad), the angle of the passive rotation R2 about the second axis.
    pub theta_y_rad: f64,
    /// Θz (rad), the angle of the passive rotation R3 about the third axis.
    pub theta_z_rad: f64,
}

impl BoresightAngles {
    /// All angles zero (`R_c^b` = identity).
    pub const ZERO: BoresightAngles = BoresightAngles {
        theta_x_rad: 0.0,
        theta_y_rad: 0.0,
        theta_z_rad: 0.0,
    };

    /// From three angles in radians.
    #[must_use]
    pub fn new(theta_x_rad: f64, theta_y_rad: f64, theta_z_rad: f64) -> Self {
        Self {
            theta_x_rad,
            theta_y_rad,
            theta_z_rad,
        }
    }

    /// From three angles in degrees.
    #[must_use]
    pub fn from_deg(theta_x_deg: f64, theta_y_deg: f64, theta_z_deg: f64) -> Self {
        Self::new(
            theta_x_deg.to_radians(),
            theta_y_deg.to_radians(),
            theta_z_deg.to_radians(),
        )
    }

    /// The angles in degrees, (Θx, Θy, Θz).
    #[must_use]
    pub fn to_deg(&self) -> [f64; 3] {
        [
            self.theta_x_rad.to_degrees(),
            self.theta_y_rad.to_degrees(),
            self.theta_z_rad.to_degrees(),
        ]
    }
}

/// `R_c^b = R1(Θx)·R2(Θy)·R3(Θz)` (seed Eq. (1)): maps vectors from the mount-turned camera
/// frame `c` to the IMU body frame, `v_body = R_c^b · v_c`.
/// Inverse: [`boresight_angles_from_rcb`].
///
/// ```
/// use boresight::geom::{boresight_rcb, BoresightAngles};
/// let a = BoresightAngles::from_deg(10.0, -20.0, 30.0);
/// let r = boresight_rcb(&a);
/// // Eq. (1): first row (cos Θy cos Θz, cos Θy sin Θz, −sin Θy).
/// let (y, z) = (a.theta_y_rad, a.theta_z_rad);
/// assert!((r[(0, 0)] - y.cos() * z.cos()).abs() < 1e-15);
/// assert!((r[(0, 1)] - y.cos() * z.sin()).abs() < 1e-15);
/// assert!((r[(0, 2)] + y.sin()).abs() < 1e-15);
/// ```
#[must_use]
pub fn boresight_rcb(a: &BoresightAngles) -> Matrix3<f64> {
    r1(a.theta_x_rad) * r2(a.theta_y_rad) * r3(a.theta_z_rad)
}

/// The boresight angles from `R_c^b` (inverse of [`boresight_rcb`]).
///
/// Valid in all quadrants (`atan2` only). Ranges: Θx, Θz in (−π, π], Θy in [−π/2, π/2]. At
/// gimbal lock (Θy = ±90°) Θz = 0 and Θx carries the remaining rotation; the matrix rebuilt
/// from the result equals `r` to rounding everywhere, including near the lock. `r` is
/// assumed to be a rotation matrix.
#[must_use]
pub fn boresight_angles_from_rcb(r: &Matrix3<f64>) -> BoresightAngles {
    // R_c^b = Rx(−Θx)·Ry(−Θy)·Rz(−Θz), i.e. ω-φ-κ = (−Θx, −Θy, −Θz).
    let (omega, phi, kappa) = opk_from_map_from_cam_photo(r);
    BoresightAngles {
        theta_x_rad: wrap_pi(-omega),
        theta_y_rad: -phi,
        theta_z_rad: if kappa == 0.0 { 0.0 } else { wrap_pi(-kappa) },
    }
}

/// The partial derivatives of [`boresight_rcb`]: `[∂R/∂Θx, ∂R/∂Θy, ∂R/∂Θz]` (per radian),
/// e.g. `∂R/∂Θx = R1'(Θx)·R2(Θy)·R3(Θz)` with `R1'(t) = [[0,0,0],[0,−sin t,cos t],[0,−cos t,−sin t]]`.
/// For the boresight calibration's normal equations; the derivative of `body_from_cam` is
/// `∂R/∂Θ · M`.
#[must_use]
pub fn boresight_rcb_jacobian(a: &BoresightAngles) -> [Matrix3<f64>; 3] {
    let (sx, cx) = a.theta_x_rad.sin_cos();
    let (sy, cy) = a.theta_y_rad.sin_cos();
    let (sz, cz) = a.theta_z_rad.sin_cos();
    let d1 = Matrix3::new(0.0, 0.0, 0.0, 0.0, -sx, cx, 0.0, -cx, -sx);
    let d2 = Matrix3::new(-sy, 0.0, -cy, 0.0, 0.0, 0.0, cy, 0.0, -sy);
    let d3 = Matrix3::new(-sz, cz, 0.0, -cz, -sz, 0.0, 0.0, 0.0, 0.0);
    let (m1, m2, m3) = (r1(a.theta_x_rad), r2(a.theta_y_rad), r3(a.theta_z_rad));
    [d1 * m2 * m3, m1 * d2 * m3, m1 * m2 * d3]
}

/// `body_from_cam = R_c^b · M`: maps vectors from the vision camera frame (x right, y down,
/// z forward) to the IMU body frame (x forward, y right, z down), given the boresight angles
/// and the fixed nominal mount `mount = M` (`v_c = M · v_cam`). The columns of `M` are the
/// camera axes expressed in body axes when Θ = 0.
///
/// ```
/// use boresight::geom::{body_from_cam, BoresightAngles};
/// use nalgebra::{Matrix3, Vector3};
/// // Forward-looking camera, image top up: cam x = body y, cam y = body z, cam z = body x.
/// let mount = Matrix3::new(0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0);
/// let b = body_from_cam(&BoresightAngles::default(), &mount);
/// assert_eq!(b * Vector3::z(), Vector3::x()); // optical axis = forward
/// assert_eq!(b * Vector3::y(), Vector3::z()); // image down = body down
/// ```
#[must_use]
pub fn body_from_cam(a: &BoresightAngles, mount: &Matrix3<f64>) -> Matrix3<f64> {
    boresight_rcb(a) * mount
}
