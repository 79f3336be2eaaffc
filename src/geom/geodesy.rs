//! WGS84 geodesy: geodetic ↔ ECEF, the ENU and NED frames, the local tangent-plane mapping
//! frame, and the lever-arm composition.
//!
//! - **Geodetic**: latitude φ, longitude λ (rad, east positive), ellipsoidal height h (m) on
//!   the WGS84 ellipsoid (a = 6 378 137 m, 1/f = 298.257 223 563).
//! - **ECEF**: Earth-centred Earth-fixed, metres; x towards (φ, λ) = (0, 0), z towards the
//!   north pole.
//! - **ENU** at (φ, λ): x east, y north, z up (along the ellipsoid normal).
//! - **NED** at (φ, λ): x north, y east, z down; at the *same* point it is an axis swap of ENU,
//!   `ecef_from_ned = ecef_from_enu · [[0,1,0],[1,0,0],[0,0,−1]]`.
//! - **Mapping frame**: [`LocalTangentFrame`], the ENU frame at a fixed project origin,
//!   extended to a Cartesian frame (the tangent plane, *not* a map projection). Points far from
//!   the origin keep their exact 3-D position; the local vertical at a vehicle is then no longer
//!   the map z axis, and [`LocalTangentFrame::enu_from_ned_at`] contains that exactly (meridian
//!   convergence and the tilt between the two ellipsoid normals), composed through ECEF.
//!
//! Heights are ellipsoidal throughout; orthometric heights (geoid undulations) and map
//! projections are turned into ellipsoidal WGS84 positions by [`super::projection`].

use super::rotation::ned_from_body_rph;
use super::GeomError;
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// WGS84 semi-major axis a (m).
pub const WGS84_A_M: f64 = 6_378_137.0;
/// WGS84 flattening f.
pub const WGS84_F: f64 = 1.0 / 298.257_223_563;
/// WGS84 semi-minor axis b = a·(1 − f) (m).
pub const WGS84_B_M: f64 = WGS84_A_M * (1.0 - WGS84_F);
/// WGS84 first eccentricity squared e² = f·(2 − f).
pub const WGS84_E2: f64 = WGS84_F * (2.0 - WGS84_F);

/// `NED ↔ ENU` axis swap at one point: `enu_from_ned = [[0,1,0],[1,0,0],[0,0,−1]]`, its own
/// inverse. Valid only when both frames are at the same point; between a vehicle's NED and a
/// distant origin's ENU use [`LocalTangentFrame::enu_from_ned_at`].
#[must_use]
pub fn enu_from_ned_same_point() -> Matrix3<f64> {
    Matrix3::new(0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, -1.0)
}

/// A WGS84 geodetic position.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Geodetic {
    /// Geodetic latitude φ (rad), north positive, in [−π/2, π/2].
    pub lat_rad: f64,
    /// Longitude λ (rad), east positive.
    pub lon_rad: f64,
    /// Ellipsoidal height h (m) above the WGS84 ellipsoid (not orthometric).
    pub h_m: f64,
}

impl Geodetic {
    /// From latitude and longitude in radians and height in metres.
    #[must_use]
    pub fn new(lat_rad: f64, lon_rad: f64, h_m: f64) -> Self {
        Self {
            lat_rad,
            lon_rad,
            h_m,
        }
    }

    /// From latitude and longitude in degrees and height in metres.
    #[must_use]
    pub fn from_deg(lat_deg: f64, lon_deg: f64, h_m: f64) -> Self {
        Self::new(lat_deg.to_radians(), lon_deg.to_radians(), h_m)
    }

    /// Checks a position read from user input: all fields finite and |φ| ≤ π/2 (+1e-12 rad
    /// for rounding of a pole written in degrees). Any longitude is accepted (it is periodic).
    ///
    /// # Errors
    /// [`GeomError::BadGeodetic`] naming the offending field and value.
    pub fn check(&self) -> Result<(), GeomError> {
        let bad = |field: &'static str, value: f64| Err(GeomError::BadGeodetic { field, value });
        if !self.lat_rad.is_finite() || self.lat_rad.abs() > std::f64::consts::FRAC_PI_2 + 1e-12 {
            return bad("lat_rad", self.lat_rad);
        }
        if !self.lon_rad.is_finite() {
            return bad("lon_rad", self.lon_rad);
        }
        if !self.h_m.is_finite() {
            return bad("h_m", self.h_m);
        }
        Ok(())
    }
}

/// The prime-vertical radius of curvature N(φ) = a / √(1 − e² sin²φ) (m).
#[must_use]
pub fn prime_vertical_radius_m(lat_rad: f64) -> f64 {
    let s = lat_rad.sin();
    WGS84_A_M / (1.0 - WGS84_E2 * s * s).sqrt()
}

/// ECEF position (m) of a geodetic position. Inverse: [`geodetic_from_ecef`].
#[must_use]
pub fn ecef_from_geodetic(g: &Geodetic) -> Vector3<f64> {
    let (sp, cp) = g.lat_rad.sin_cos();
    let (sl, cl) = g.lon_rad.sin_cos();
    let n = WGS84_A_M / (1.0 - WGS84_E2 * sp * sp).sqrt();
    Vector3::new(
        (n + g.h_m) * cp * cl,
        (n + g.h_m) * cp * sl,
        (n * (1.0 - WGS84_E2) + g.h_m) * sp,
    )
}

/// Geodetic position of an ECEF point (m). Inverse of [`ecef_from_geodetic`].
///
/// Bowring's parametric-latitude iteration (started from Bowring's 1976 estimate, repeated to
/// convergence, at most 10 steps; two suffice at terrestrial heights), then the height as the
/// distance from the foot point on the meridian ellipse along the normal, which has no
/// division by cos φ and so is exact at the poles. Round trip error ≪ 1e-9 m from −500 m to beyond 20 000 km, at every latitude
/// including the poles (tests: `geom::geodesy_*`). On the polar axis the longitude is 0; at the
/// Earth's centre the result is (φ = π/2, λ = 0, h = −b). Longitude in (−π, π].
///
/// ```
/// use boresight::geom::{ecef_from_geodetic, geodetic_from_ecef, Geodetic};
/// let g = Geodetic::from_deg(-33.9, 18.4, 1500.0);
/// let back = geodetic_from_ecef(&ecef_from_geodetic(&g));
/// assert!((back.lat_rad - g.lat_rad).abs() < 1e-15 && (back.h_m - g.h_m).abs() < 1e-8);
/// ```
#[must_use]
pub fn geodetic_from_ecef(pt: &Vector3<f64>) -> Geodetic {
    let (x, y, z) = (pt.x, pt.y, pt.z);
    let p = x.hypot(y);
    let lon = if p == 0.0 { 0.0 } else { y.atan2(x) };
    if p == 0.0 {
        let lat = if z < 0.0 {
            -std::f64::consts::FRAC_PI_2
        } else {
            std::f64::consts::FRAC_PI_2
        };
        return Geodetic::new(lat, lon, z.abs() - WGS84_B_M);
    }
    let a = WGS84_A_M;
    let b = WGS84_B_M;
    let e2 = WGS84_E2;
    let ep2 = e2 / (1.0 - e2); // second eccentricity squared
                               // Parametric (reduced) latitude β: tan β = (1 − f)·tan φ.
    let mut beta = z.atan2((1.0 - WGS84_F) * p);
    let mut lat = 0.0;
    for _ in 0..10 {
        let (sb, cb) = beta.sin_cos();
        lat = (z + ep2 * b * sb * sb * sb).atan2(p - e2 * a * cb * cb * cb);
        let (sl, cl) = lat.sin_cos();
        let beta_new = ((1.0 - WGS84_F) * sl).atan2(cl);
        let done = (beta_new - beta).abs() < 1e-15;
        beta = beta_new;
        if done {
            break;
        }
    }
    // Height along the normal from the foot point F = (a cos β, b sin β) of the meridian
    // ellipse, β the reduced latitude of the final φ: h = (P − F)·(cos φ, sin φ). The two
    // differences are small near the surface, so rounding stays at the level of |P|·ε; no
    // division by cos φ, so it is exact at the poles too.
    let (sl, cl) = lat.sin_cos();
    let (sb, cb) = ((1.0 - WGS84_F) * sl).atan2(cl).sin_cos();
    let h = (p - a * cb) * cl + (z - b * sb) * sl;
    Geodetic::new(lat, lon, h)
}

/// `ecef_from_enu` at (φ, λ): its columns are the east, north and up unit vectors in ECEF,
/// `e = (−sin λ, cos λ, 0)`, `n = (−sin φ cos λ, −sin φ sin λ, cos φ)`,
/// `u = (cos φ cos λ, cos φ sin λ, sin φ)`. The transpose is `enu_from_ecef`.
#[must_use]
pub fn ecef_from_enu_rotation(lat_rad: f64, lon_rad: f64) -> Matrix3<f64> {
    let (sp, cp) = lat_rad.sin_cos();
    let (sl, cl) = lon_rad.sin_cos();
    Matrix3::new(-sl, -sp * cl, cp * cl, cl, -sp * sl, cp * sl, 0.0, cp, sp)
}

/// `ecef_from_ned` at (φ, λ): columns north, east, down in ECEF,
/// `= ecef_from_enu · [[0,1,0],[1,0,0],[0,0,−1]]`. The transpose is `ned_from_ecef`.
#[must_use]
pub fn ecef_from_ned_rotation(lat_rad: f64, lon_rad: f64) -> Matrix3<f64> {
    ecef_from_enu_rotation(lat_rad, lon_rad) * enu_from_ned_same_point()
}

/// The mapping frame: the ENU tangent frame at a fixed project origin (a Cartesian frame, x
/// east, y north, z up at the origin, metres, origin at the origin point's ellipsoidal
/// position).
///
/// `p_enu = enu_from_ecef · (p_ecef − origin_ecef)`. Serialised as its origin [`Geodetic`].
///
/// ```
/// use boresight::geom::{Geodetic, LocalTangentFrame, camera_position, rad};
/// use nalgebra::Vector3;
/// let frame = LocalTangentFrame::new(Geodetic::from_deg(47.3769, 8.5417, 408.0));
/// let vehicle = Geodetic::from_deg(47.38, 8.55, 900.0);
/// let p_imu = frame.enu_from_geodetic(&vehicle); // metres east, north, up of the origin
/// let map_from_body = frame.map_from_body(&vehicle, rad(1.0), rad(-2.0), rad(45.0));
/// let p_cam = camera_position(&p_imu, &map_from_body, &Vector3::new(0.2, 0.0, 0.5));
/// assert!(((p_cam - p_imu).norm() - 0.2f64.hypot(0.5)).abs() < 1e-12);
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(from = "Geodetic", into = "Geodetic")]
pub struct LocalTangentFrame {
    origin: Geodetic,
    origin_ecef_m: Vector3<f64>,
    ecef_from_enu: Matrix3<f64>,
}

impl From<Geodetic> for LocalTangentFrame {
    fn from(g: Geodetic) -> Self {
        Self::new(g)
    }
}

impl From<LocalTangentFrame> for Geodetic {
    fn from(f: LocalTangentFrame) -> Self {
        f.origin
    }
}

impl LocalTangentFrame {
    /// The ENU tangent frame at `origin`.
    #[must_use]
    pub fn new(origin: Geodetic) -> Self {
        Self {
            origin,
            origin_ecef_m: ecef_from_geodetic(&origin),
            ecef_from_enu: ecef_from_enu_rotation(origin.lat_rad, origin.lon_rad),
        }
    }

    /// The origin.
    #[must_use]
    pub fn origin(&self) -> &Geodetic {
        &self.origin
    }

    /// The origin in ECEF (m).
    #[must_use]
    pub fn origin_ecef_m(&self) -> &Vector3<f64> {
        &self.origin_ecef_m
    }

    /// The rotation `ecef_from_map` (= `ecef_from_enu` at the origin).
    #[must_use]
    pub fn ecef_from_map(&self) -> &Matrix3<f64> {
        &self.ecef_from_enu
    }

    /// Map (ENU at the origin) coordinates (m) of an ECEF point. Inverse: [`Self::ecef_from_enu`].
    #[must_use]
    pub fn enu_from_ecef(&self, p_ecef_m: &Vector3<f64>) -> Vector3<f64> {
        self.ecef_from_enu.transpose() * (p_ecef_m - self.origin_ecef_m)
    }

    /// ECEF point (m) of map coordinates. Inverse: [`Self::enu_from_ecef`].
    #[must_use]
    pub fn ecef_from_enu(&self, p_enu_m: &Vector3<f64>) -> Vector3<f64> {
        self.origin_ecef_m + self.ecef_from_enu * p_enu_m
    }

    /// Map coordinates (m) of a geodetic position. Inverse: [`Self::geodetic_from_enu`].
    #[must_use]
    pub fn enu_from_geodetic(&self, g: &Geodetic) -> Vector3<f64> {
        self.enu_from_ecef(&ecef_from_geodetic(g))
    }

    /// Geodetic position of map coordinates (m). Inverse: [`Self::enu_from_geodetic`].
    #[must_use]
    pub fn geodetic_from_enu(&self, p_enu_m: &Vector3<f64>) -> Geodetic {
        geodetic_from_ecef(&self.ecef_from_enu(p_enu_m))
    }

    /// The exact rotation from the NED frame at `vehicle` to the map frame (ENU at the origin):
    /// `enu_from_ecef(origin) · ecef_from_ned(vehicle)`. Only the vehicle's latitude and
    /// longitude matter. At the origin itself it is `[[0,1,0],[1,0,0],[0,0,−1]]`; elsewhere it
    /// differs by the meridian convergence (≈ Δλ·sin φ about the vertical) and the tilt of the
    /// vehicle's vertical (≈ distance / Earth radius).
    #[must_use]
    pub fn enu_from_ned_at(&self, vehicle: &Geodetic) -> Matrix3<f64> {
        self.ecef_from_enu.transpose() * ecef_from_ned_rotation(vehicle.lat_rad, vehicle.lon_rad)
    }

    /// `map_from_body` for an IMU at `vehicle` with attitude roll, pitch, heading (rad) in its
    /// local NED frame: `enu_from_ned_at(vehicle) · ned_from_body_rph(roll, pitch, heading)`.
    #[must_use]
    pub fn map_from_body(
        &self,
        vehicle: &Geodetic,
        roll_rad: f64,
        pitch_rad: f64,
        heading_rad: f64,
    ) -> Matrix3<f64> {
        self.enu_from_ned_at(vehicle) * ned_from_body_rph(roll_rad, pitch_rad, heading_rad)
    }
}

/// The camera's perspective centre in the map frame from the IMU position and the lever arm:
/// `p_cam = p_imu + map_from_body · a_body`, where `lever_arm_body_m` is the vector from the
/// IMU reference point to the camera's perspective centre in body axes (x forward, y right,
/// z down), metres.
#[must_use]
pub fn camera_position(
    p_imu_map_m: &Vector3<f64>,
    map_from_body: &Matrix3<f64>,
    lever_arm_body_m: &Vector3<f64>,
) -> Vector3<f64> {
    p_imu_map_m + map_from_body * lever_arm_body_m
}
