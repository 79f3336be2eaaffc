//! The simulator's frame arithmetic: elementary rotations, seed Eq. (1), roll-pitch-heading,
//! and WGS84 ↔ ECEF ↔ local ENU, written out so that the simulator's truth does not depend on
//! the code it is used to test. Conventions as in the crate documentation.

use nalgebra::{Matrix3, Vector3};

/// WGS84 semi-major axis, metres.
pub const WGS84_A_M: f64 = 6_378_137.0;
/// WGS84 flattening.
pub const WGS84_F: f64 = 1.0 / 298.257_223_563;

/// Active rotation about x by `t` radians.
#[must_use]
pub fn rot_x(t: f64) -> Matrix3<f64> {
    let (s, c) = t.sin_cos();
    Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
}

/// Active rotation about y by `t` radians.
#[must_use]
pub fn rot_y(t: f64) -> Matrix3<f64> {
    let (s, c) = t.sin_cos();
    Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
}

/// Active rotation about z by `t` radians.
#[must_use]
pub fn rot_z(t: f64) -> Matrix3<f64> {
    let (s, c) = t.sin_cos();
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

/// Seed Eq. (1): `R_c^b = R1(Θx)·R2(Θy)·R3(Θz)` with the passive elementary rotations
/// (`R1(t) = rot_x(−t)` etc.). Maps vectors of the frame c to the body frame.
#[must_use]
pub fn boresight_rcb(theta_x_rad: f64, theta_y_rad: f64, theta_z_rad: f64) -> Matrix3<f64> {
    rot_x(-theta_x_rad) * rot_y(-theta_y_rad) * rot_z(-theta_z_rad)
}

/// `C_ned_from_body = Rz(heading)·Ry(pitch)·Rx(roll)` (active), radians.
#[must_use]
pub fn ned_from_body_rph(roll_rad: f64, pitch_rad: f64, heading_rad: f64) -> Matrix3<f64> {
    rot_z(heading_rad) * rot_y(pitch_rad) * rot_x(roll_rad)
}

/// Inverse of [`ned_from_body_rph`]: (roll, pitch, heading) in radians, heading in (−π, π].
#[must_use]
pub fn rph_from_ned_from_body(r: &Matrix3<f64>) -> (f64, f64, f64) {
    let pitch = (-r[(2, 0)]).clamp(-1.0, 1.0).asin();
    let roll = r[(2, 1)].atan2(r[(2, 2)]);
    let heading = r[(1, 0)].atan2(r[(0, 0)]);
    (roll, pitch, heading)
}

/// ECEF position (metres) of a WGS84 geodetic position (radians, ellipsoidal height m).
#[must_use]
pub fn ecef_from_geodetic(lat_rad: f64, lon_rad: f64, h_m: f64) -> Vector3<f64> {
    let e2 = WGS84_F * (2.0 - WGS84_F);
    let (sl, cl) = lat_rad.sin_cos();
    let n = WGS84_A_M / (1.0 - e2 * sl * sl).sqrt();
    let (so, co) = lon_rad.sin_cos();
    Vector3::new(
        (n + h_m) * cl * co,
        (n + h_m) * cl * so,
        (n * (1.0 - e2) + h_m) * sl,
    )
}

/// Inverse of [`ecef_from_geodetic`] (iterated to machine precision): (lat, lon, h).
#[must_use]
pub fn geodetic_from_ecef(p: &Vector3<f64>) -> (f64, f64, f64) {
    let e2 = WGS84_F * (2.0 - WGS84_F);
    let lon = p.y.atan2(p.x);
    let rho = p.x.hypot(p.y);
    let mut lat = p.z.atan2(rho * (1.0 - e2));
    let mut h = 0.0;
    for _ in 0..10 {
        let sl = lat.sin();
        let n = WGS84_A_M / (1.0 - e2 * sl * sl).sqrt();
        h = if lat.cos().abs() > 1e-3 {
            rho / lat.cos() - n
        } else {
            p.z / sl - n * (1.0 - e2)
        };
        lat = p.z.atan2(rho * (1.0 - e2 * n / (n + h)));
    }
    (lat, lon, h)
}

/// Rotation from ECEF to the local ENU frame at (lat, lon).
#[must_use]
pub fn enu_from_ecef(lat_rad: f64, lon_rad: f64) -> Matrix3<f64> {
    let (sl, cl) = lat_rad.sin_cos();
    let (so, co) = lon_rad.sin_cos();
    Matrix3::new(-so, co, 0.0, -sl * co, -sl * so, cl, cl * co, cl * so, sl)
}

/// ENU (at the vehicle) from NED (at the vehicle).
#[must_use]
pub fn enu_from_ned() -> Matrix3<f64> {
    Matrix3::new(0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, -1.0)
}

/// A local ENU tangent frame at a WGS84 origin: the mapping frame of the simulator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tangent {
    /// Origin latitude, radians.
    pub lat_rad: f64,
    /// Origin longitude, radians.
    pub lon_rad: f64,
    /// Origin ellipsoidal height, metres.
    pub h_m: f64,
    origin_ecef: Vector3<f64>,
    enu_from_ecef: Matrix3<f64>,
}

impl Tangent {
    /// The tangent frame at (lat, lon, h) (radians, metres).
    #[must_use]
    pub fn new(lat_rad: f64, lon_rad: f64, h_m: f64) -> Tangent {
        Tangent {
            lat_rad,
            lon_rad,
            h_m,
            origin_ecef: ecef_from_geodetic(lat_rad, lon_rad, h_m),
            enu_from_ecef: enu_from_ecef(lat_rad, lon_rad),
        }
    }

    /// ENU coordinates (metres) of a geodetic position.
    #[must_use]
    pub fn enu_from_geodetic(&self, lat_rad: f64, lon_rad: f64, h_m: f64) -> Vector3<f64> {
        self.enu_from_ecef * (ecef_from_geodetic(lat_rad, lon_rad, h_m) - self.origin_ecef)
    }

    /// Geodetic (lat, lon, h) of ENU coordinates (metres); inverse of
    /// [`Tangent::enu_from_geodetic`].
    #[must_use]
    pub fn geodetic_from_enu(&self, p: &Vector3<f64>) -> (f64, f64, f64) {
        geodetic_from_ecef(&(self.origin_ecef + self.enu_from_ecef.transpose() * p))
    }

    /// Exact rotation from the NED frame at the geodetic position (lat, lon) to this frame (the
    /// world frame of the simulator).
    #[must_use]
    pub fn world_from_ned_at(&self, lat_rad: f64, lon_rad: f64) -> Matrix3<f64> {
        self.enu_from_ecef * enu_from_ecef(lat_rad, lon_rad).transpose() * enu_from_ned()
    }
}

/// `x` wrapped to (−π, π].
#[must_use]
pub fn wrap_pi(x: f64) -> f64 {
    let y = x.rem_euclid(std::f64::consts::TAU);
    if y > std::f64::consts::PI {
        y - std::f64::consts::TAU
    } else {
        y
    }
}
