//! Transverse Mercator / UTM on the WGS84 ellipsoid, for trajectories given in projected
//! easting/northing ([`super::csv::CsvPositionColumns::Projected`]).
//!
//! Krüger's series to fourth order in the third flattening `n` (Karney, *Transverse Mercator
//! with an accuracy of a few nanometers*, J. Geodesy 85 (2011), eqs. (7)–(11), (35)–(36)); the
//! conformal latitude is inverted with Newton's method (Karney's `tauf`). Within the UTM
//! domain (a few degrees from the central meridian) the error is well below a millimetre.
//! The meridian convergence γ (bearing of grid north, clockwise from true north) converts a
//! grid heading into a true heading: `true = grid + γ`.

use super::PosError;
use crate::geom::{Geodetic, WGS84_A_M, WGS84_E2, WGS84_F};

/// A transverse Mercator projection of WGS84 with origin latitude 0.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TransverseMercator {
    /// Longitude of the central meridian, rad.
    pub central_meridian_rad: f64,
    /// Scale on the central meridian (0.9996 for UTM).
    pub scale: f64,
    /// False easting, m (500 000 for UTM).
    pub false_easting_m: f64,
    /// False northing, m (0 north, 10 000 000 south for UTM).
    pub false_northing_m: f64,
}

struct Series {
    a_rect: f64,
    alpha: [f64; 4],
    beta: [f64; 4],
}

fn series() -> Series {
    let n = WGS84_F / (2.0 - WGS84_F);
    let (n2, n3, n4) = (n * n, n * n * n, n * n * n * n);
    Series {
        a_rect: WGS84_A_M / (1.0 + n) * (1.0 + n2 / 4.0 + n4 / 64.0),
        alpha: [
            n / 2.0 - 2.0 * n2 / 3.0 + 5.0 * n3 / 16.0 + 41.0 * n4 / 180.0,
            13.0 * n2 / 48.0 - 3.0 * n3 / 5.0 + 557.0 * n4 / 1440.0,
            61.0 * n3 / 240.0 - 103.0 * n4 / 140.0,
            49_561.0 * n4 / 161_280.0,
        ],
        beta: [
            n / 2.0 - 2.0 * n2 / 3.0 + 37.0 * n3 / 96.0 - n4 / 360.0,
            n2 / 48.0 + n3 / 15.0 - 437.0 * n4 / 1440.0,
            17.0 * n3 / 480.0 - 37.0 * n4 / 840.0,
            4397.0 * n4 / 161_280.0,
        ],
    }
}

/// tan of the conformal latitude from tan of the geodetic latitude.
fn taupf(tau: f64) -> f64 {
    let e = WGS84_E2.sqrt();
    let sig = (e * (e * tau / tau.hypot(1.0)).atanh()).sinh();
    tau * sig.hypot(1.0) - sig * tau.hypot(1.0)
}

/// tan of the geodetic latitude from tan of the conformal latitude (Newton).
fn tauf(taup: f64) -> f64 {
    let e2m = 1.0 - WGS84_E2;
    let mut tau = taup / e2m;
    for _ in 0..8 {
        let taupa = taupf(tau);
        let dtau =
            (taup - taupa) * (1.0 + e2m * tau * tau) / (e2m * tau.hypot(1.0) * taupa.hypot(1.0));
        tau += dtau;
        if dtau.abs() <= 1e-15 * tau.abs().max(1.0) {
            break;
        }
    }
    tau
}

impl TransverseMercator {
    /// UTM zone `zone` (1–60, central meridian `6·zone − 183`°), northern or southern
    /// hemisphere.
    ///
    /// # Errors
    /// [`PosError::Config`] for a zone outside 1–60.
    pub fn utm(zone: u32, north: bool) -> Result<Self, PosError> {
        if !(1..=60).contains(&zone) {
            return Err(PosError::Config {
                field: "utm zone".into(),
                message: format!("{zone} is not in 1..=60"),
            });
        }
        Ok(Self {
            central_meridian_rad: (6.0 * f64::from(zone) - 183.0).to_radians(),
            scale: 0.9996,
            false_easting_m: 500_000.0,
            false_northing_m: if north { 0.0 } else { 10_000_000.0 },
        })
    }

    /// Easting and northing (m) of a geodetic position (height ignored). Inverse:
    /// [`TransverseMercator::inverse`].
    #[must_use]
    pub fn forward(&self, g: &Geodetic) -> (f64, f64) {
        let s = series();
        let lam = g.lon_rad - self.central_meridian_rad;
        let taup = taupf(g.lat_rad.tan());
        let xip = taup.atan2(lam.cos());
        let etap = (lam.sin() / taup.hypot(lam.cos())).asinh();
        let mut xi = xip;
        let mut eta = etap;
        for (j, a) in s.alpha.iter().enumerate() {
            let k = 2.0 * (j as f64 + 1.0);
            xi += a * (k * xip).sin() * (k * etap).cosh();
            eta += a * (k * xip).cos() * (k * etap).sinh();
        }
        let ka = self.scale * s.a_rect;
        (
            self.false_easting_m + ka * eta,
            self.false_northing_m + ka * xi,
        )
    }

    /// Geodetic position of easting, northing (m) with height `h_m`. Inverse:
    /// [`TransverseMercator::forward`].
    #[must_use]
    pub fn inverse(&self, easting_m: f64, northing_m: f64, h_m: f64) -> Geodetic {
        let s = series();
        let ka = self.scale * s.a_rect;
        let xi = (northing_m - self.false_northing_m) / ka;
        let eta = (easting_m - self.false_easting_m) / ka;
        let mut xip = xi;
        let mut etap = eta;
        for (j, b) in s.beta.iter().enumerate() {
            let k = 2.0 * (j as f64 + 1.0);
            xip -= b * (k * xi).sin() * (k * eta).cosh();
            etap -= b * (k * xi).cos() * (k * eta).sinh();
        }
        let taup = xip.sin() / etap.sinh().hypot(xip.cos());
        let lam = etap.sinh().atan2(xip.cos());
        Geodetic::new(tauf(taup).atan(), self.central_meridian_rad + lam, h_m)
    }

    /// Meridian convergence γ at `g`, rad: the bearing of grid north measured clockwise from
    /// true north, so that `true_heading = grid_heading + γ` (positive east of the central
    /// meridian in the northern hemisphere, ≈ Δλ·sin φ). Computed from the direction of the
    /// projected meridian (central difference over ±1e-7 rad of latitude).
    #[must_use]
    pub fn meridian_convergence_rad(&self, g: &Geodetic) -> f64 {
        let d = 1e-7;
        let (e1, n1) = self.forward(&Geodetic::new(g.lat_rad + d, g.lon_rad, 0.0));
        let (e0, n0) = self.forward(&Geodetic::new(g.lat_rad - d, g.lon_rad, 0.0));
        // Bearing of true north in the grid, clockwise from grid north; γ is its opposite.
        -(e1 - e0).atan2(n1 - n0)
    }
}
