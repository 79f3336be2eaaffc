//! Map projections and height references, for control points and trajectories given in
//! projected coordinates (UTM and other transverse Mercator grids, any PROJ CRS with the
//! `proj` feature) and orthometric heights.
//!
//! **Exact path into the mapping frame.** Projected coordinates are never used as map
//! coordinates: easting/northing go through the *inverse* projection to geodetic (φ, λ),
//! the height is made ellipsoidal (`h = H + N`, N the geoid undulation), and the point then
//! goes geodetic → ECEF → local ENU ([`super::LocalTangentFrame`]). So neither the projection's
//! scale (0.9996 … 1.0010 in a UTM zone, i.e. up to 40 cm per km) nor the meridian
//! convergence (the rotation between grid north and true north, up to a few degrees) enters
//! the adjustment.
//!
//! **Transverse Mercator** ([`TransverseMercator`]): Krüger's series to sixth order in the
//! third flattening n, as given by Karney, *Transverse Mercator with an accuracy of a few
//! nanometers*, J. Geodesy 85 (2011) 475–485, eqs. (7)–(11), (25)–(28), (35), (36) (the series
//! of GeographicLib's `TransverseMercator`, the one PROJ's `+proj=tmerc` also uses). Karney
//! states an error below 5 nm within 3 900 km of the central meridian; the test
//! `proj2::tm_matches_karney_tmcoords` checks 1 µm against his published test set. Forward and
//! inverse, with the meridian convergence γ and the point scale k.
//!
//! **Conventions.** Easting x, northing y, metres. γ is the bearing of grid north measured
//! clockwise from true north (GeographicLib's convention; positive east of the central
//! meridian in the northern hemisphere), so a heading measured from grid north becomes a true
//! heading by `true = grid + γ`.
//!
//! **UTM**: zone 1–60, central meridian `6·zone − 183`°, k0 = 0.9996, false easting 500 km,
//! false northing 0 (N) or 10 000 km (S), on WGS84. A zone is written `"33N"` / `"33S"`, where
//! the letter is the **hemisphere** (not an MGRS latitude band).

use super::geodesy::{WGS84_A_M, WGS84_F};
use super::{Geodetic, GeomError};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// A reference ellipsoid: semi-major axis and flattening.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Ellipsoid {
    /// Semi-major axis a, m.
    pub a_m: f64,
    /// Flattening f.
    pub f: f64,
}

impl Ellipsoid {
    /// WGS84 (a = 6 378 137 m, 1/f = 298.257 223 563).
    pub const WGS84: Ellipsoid = Ellipsoid {
        a_m: WGS84_A_M,
        f: WGS84_F,
    };
    /// GRS80 (a = 6 378 137 m, 1/f = 298.257 222 101), the ellipsoid of ETRS89 and NAD83.
    pub const GRS80: Ellipsoid = Ellipsoid {
        a_m: 6_378_137.0,
        f: 1.0 / 298.257_222_101,
    };

    /// First eccentricity squared e² = f (2 − f).
    #[must_use]
    pub fn e2(&self) -> f64 {
        self.f * (2.0 - self.f)
    }
}

/// A transverse Mercator projection (origin latitude 0), e.g. a UTM zone.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TransverseMercator {
    /// Longitude of the central meridian, rad.
    pub central_meridian_rad: f64,
    /// Scale on the central meridian k0 (0.9996 for UTM).
    pub scale: f64,
    /// False easting, m (500 000 for UTM).
    pub false_easting_m: f64,
    /// False northing, m (0 north, 10 000 000 south for UTM).
    pub false_northing_m: f64,
    /// The ellipsoid (WGS84 for UTM).
    pub ellipsoid: Ellipsoid,
}

/// The sixth-order series of Karney (2011), eqs. (35)–(36), for one ellipsoid.
struct Series {
    /// Rectifying radius A = a/(1+n) (1 + n²/4 + n⁴/64 + n⁶/256).
    a_rect: f64,
    /// α1 … α6 (forward).
    alpha: [f64; 6],
    /// β1 … β6 (inverse).
    beta: [f64; 6],
    /// First eccentricity e.
    e: f64,
    /// e².
    e2: f64,
}

fn series(el: &Ellipsoid) -> Series {
    let n = el.f / (2.0 - el.f);
    let n2 = n * n;
    let n3 = n2 * n;
    let n4 = n3 * n;
    let n5 = n4 * n;
    let n6 = n5 * n;
    Series {
        a_rect: el.a_m / (1.0 + n) * (1.0 + n2 / 4.0 + n4 / 64.0 + n6 / 256.0),
        alpha: [
            n / 2.0 - 2.0 / 3.0 * n2 + 5.0 / 16.0 * n3 + 41.0 / 180.0 * n4 - 127.0 / 288.0 * n5
                + 7891.0 / 37800.0 * n6,
            13.0 / 48.0 * n2 - 3.0 / 5.0 * n3 + 557.0 / 1440.0 * n4 + 281.0 / 630.0 * n5
                - 1_983_433.0 / 1_935_360.0 * n6,
            61.0 / 240.0 * n3 - 103.0 / 140.0 * n4
                + 15061.0 / 26880.0 * n5
                + 167_603.0 / 181_440.0 * n6,
            49561.0 / 161_280.0 * n4 - 179.0 / 168.0 * n5 + 6_601_661.0 / 7_257_600.0 * n6,
            34729.0 / 80640.0 * n5 - 3_418_889.0 / 1_995_840.0 * n6,
            212_378_941.0 / 319_334_400.0 * n6,
        ],
        beta: [
            n / 2.0 - 2.0 / 3.0 * n2 + 37.0 / 96.0 * n3 - 1.0 / 360.0 * n4 - 81.0 / 512.0 * n5
                + 96199.0 / 604_800.0 * n6,
            n2 / 48.0 + n3 / 15.0 - 437.0 / 1440.0 * n4 + 46.0 / 105.0 * n5
                - 1_118_711.0 / 3_870_720.0 * n6,
            17.0 / 480.0 * n3 - 37.0 / 840.0 * n4 - 209.0 / 4480.0 * n5 + 5569.0 / 90720.0 * n6,
            4397.0 / 161_280.0 * n4 - 11.0 / 504.0 * n5 - 830_251.0 / 7_257_600.0 * n6,
            4583.0 / 161_280.0 * n5 - 108_847.0 / 3_991_680.0 * n6,
            20_648_693.0 / 638_668_800.0 * n6,
        ],
        e: el.e2().sqrt(),
        e2: el.e2(),
    }
}

/// tan of the conformal latitude τ' from tan of the geodetic latitude τ (Karney eq. 7–9).
fn taupf(tau: f64, e: f64) -> f64 {
    let tau1 = tau.hypot(1.0);
    let sig = (e * (e * tau / tau1).atanh()).sinh();
    tau * sig.hypot(1.0) - sig * tau1
}

/// τ from τ' by Newton's method (Karney eq. 19–21), to full double precision.
fn tauf(taup: f64, e: f64, e2: f64) -> f64 {
    let e2m = 1.0 - e2;
    let mut tau = taup / e2m;
    for _ in 0..10 {
        let taupa = taupf(tau, e);
        let dtau =
            (taup - taupa) * (1.0 + e2m * tau * tau) / (e2m * tau.hypot(1.0) * taupa.hypot(1.0));
        tau += dtau;
        if dtau.abs() <= 1e-15 * tau.abs().max(1.0) {
            break;
        }
    }
    tau
}

/// A transverse Mercator result: grid coordinates with the convergence and scale there.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridPoint {
    /// Easting, m.
    pub easting_m: f64,
    /// Northing, m.
    pub northing_m: f64,
    /// Meridian convergence γ, rad: bearing of grid north clockwise from true north.
    pub convergence_rad: f64,
    /// Point scale k (grid distance / ellipsoid distance).
    pub scale: f64,
}

impl TransverseMercator {
    /// UTM zone `zone` (1–60, central meridian `6·zone − 183`°) on WGS84, northern or
    /// southern hemisphere.
    ///
    /// # Errors
    /// [`GeomError::BadUtmZone`] for a zone outside 1–60.
    pub fn utm(zone: u32, north: bool) -> Result<Self, GeomError> {
        if !(1..=60).contains(&zone) {
            return Err(GeomError::BadUtmZone {
                zone: zone.to_string(),
                reason: "the zone number must be 1 … 60",
            });
        }
        Ok(Self {
            central_meridian_rad: (6.0 * f64::from(zone) - 183.0).to_radians(),
            scale: 0.9996,
            false_easting_m: 500_000.0,
            false_northing_m: if north { 0.0 } else { 10_000_000.0 },
            ellipsoid: Ellipsoid::WGS84,
        })
    }

    /// The UTM zone written as `"33N"`, `"33 s"`, `"UTM 33N"` (the letter is the hemisphere,
    /// N or S; an MGRS latitude band is refused because `"33S"` would be ambiguous).
    ///
    /// # Errors
    /// [`GeomError::BadUtmZone`] naming what is wrong.
    pub fn utm_from_str(zone: &str) -> Result<Self, GeomError> {
        let bad = |reason: &'static str| GeomError::BadUtmZone {
            zone: zone.to_string(),
            reason,
        };
        let t = zone.trim();
        let t = t
            .strip_prefix("UTM")
            .or_else(|| t.strip_prefix("utm"))
            .unwrap_or(t)
            .trim();
        let (num, hemi) = t.split_at(t.find(|c: char| !c.is_ascii_digit()).unwrap_or(t.len()));
        let north = match hemi.trim() {
            "N" | "n" => true,
            "S" | "s" => false,
            "" => {
                return Err(bad(
                    "expected a zone number and a hemisphere, e.g. \"33N\" or \"56S\"",
                ))
            }
            _ => {
                return Err(bad(
                    "the letter after the zone number must be N or S (the hemisphere)",
                ))
            }
        };
        let z: u32 = num
            .parse()
            .map_err(|_| bad("expected a zone number 1 … 60 before N or S, e.g. \"33N\""))?;
        Self::utm(z, north)
    }

    /// The UTM zone of a WGS84 / UTM EPSG code (32601–32660 north, 32701–32760 south), if it
    /// is one.
    #[must_use]
    pub fn utm_from_epsg(code: u32) -> Option<Self> {
        match code {
            32601..=32660 => Self::utm(code - 32600, true).ok(),
            32701..=32760 => Self::utm(code - 32700, false).ok(),
            _ => None,
        }
    }

    /// Easting and northing (m) of a geodetic position on [`Self::ellipsoid`] (height
    /// ignored). Inverse: [`TransverseMercator::inverse`].
    #[must_use]
    pub fn forward(&self, g: &Geodetic) -> (f64, f64) {
        let p = self.forward_full(g);
        (p.easting_m, p.northing_m)
    }

    /// [`TransverseMercator::forward`] with the meridian convergence and the point scale
    /// (Karney 2011, eqs. 25–28).
    #[must_use]
    pub fn forward_full(&self, g: &Geodetic) -> GridPoint {
        let s = series(&self.ellipsoid);
        let lam = super::wrap_pi(g.lon_rad - self.central_meridian_rad);
        let (slam, clam) = lam.sin_cos();
        let (sphi, cphi) = g.lat_rad.sin_cos();
        let tau = sphi / cphi;
        let taup = taupf(tau, s.e);
        let xip = taup.atan2(clam);
        let etap = (slam / taup.hypot(clam)).asinh();
        // Gauss–Schreiber convergence and scale.
        let gamma0 = (slam * taup).atan2(clam * taup.hypot(1.0));
        let k0 = (1.0 - s.e2 * sphi * sphi).sqrt() * tau.hypot(1.0) / taup.hypot(clam);
        let (mut xi, mut eta) = (xip, etap);
        let (mut pp, mut qp) = (1.0, 0.0);
        for (j, a) in s.alpha.iter().enumerate() {
            let m = 2.0 * (j as f64 + 1.0);
            let (sx, cx) = (m * xip).sin_cos();
            let (sh, ch) = ((m * etap).sinh(), (m * etap).cosh());
            xi += a * sx * ch;
            eta += a * cx * sh;
            pp += m * a * cx * ch;
            qp += m * a * sx * sh;
        }
        let ka = self.scale * s.a_rect;
        GridPoint {
            easting_m: self.false_easting_m + ka * eta,
            northing_m: self.false_northing_m + ka * xi,
            convergence_rad: gamma0 + qp.atan2(pp),
            scale: self.scale * s.a_rect / self.ellipsoid.a_m * k0 * pp.hypot(qp),
        }
    }

    /// Geodetic position of easting, northing (m), with the height `h_m` passed through.
    /// Inverse: [`TransverseMercator::forward`].
    #[must_use]
    pub fn inverse(&self, easting_m: f64, northing_m: f64, h_m: f64) -> Geodetic {
        let s = series(&self.ellipsoid);
        let ka = self.scale * s.a_rect;
        let xi = (northing_m - self.false_northing_m) / ka;
        let eta = (easting_m - self.false_easting_m) / ka;
        let (mut xip, mut etap) = (xi, eta);
        for (j, b) in s.beta.iter().enumerate() {
            let m = 2.0 * (j as f64 + 1.0);
            xip -= b * (m * xi).sin() * (m * eta).cosh();
            etap -= b * (m * xi).cos() * (m * eta).sinh();
        }
        let taup = xip.sin() / etap.sinh().hypot(xip.cos());
        let lam = etap.sinh().atan2(xip.cos());
        Geodetic::new(
            tauf(taup, s.e, s.e2).atan(),
            super::wrap_pi(self.central_meridian_rad + lam),
            h_m,
        )
    }

    /// Meridian convergence γ at `g`, rad: the bearing of grid north measured clockwise from
    /// true north, so that `true_heading = grid_heading + γ` (≈ Δλ·sin φ).
    #[must_use]
    pub fn meridian_convergence_rad(&self, g: &Geodetic) -> f64 {
        self.forward_full(g).convergence_rad
    }
}

/// The horizontal coordinate system of projected coordinates.
#[derive(Debug, Clone, PartialEq)]
pub enum ProjectedCrs {
    /// A transverse Mercator grid computed in pure Rust (UTM zones, `EPSG:326zz`/`327zz`).
    TransverseMercator(TransverseMercator),
    /// Any CRS PROJ understands (`"EPSG:25833"`, a PROJ string, WKT), through the `proj`
    /// feature; converted to WGS84 geodetic (`EPSG:4326`) by PROJ.
    Proj(String),
}

impl ProjectedCrs {
    /// Parses a `crs` value: `"EPSG:326zz"` / `"EPSG:327zz"` (WGS84 / UTM) and `"UTM 33N"`
    /// are handled natively; anything else is kept for PROJ.
    #[must_use]
    pub fn from_crs_str(crs: &str) -> ProjectedCrs {
        let t = crs.trim();
        if let Some(code) = t
            .strip_prefix("EPSG:")
            .or_else(|| t.strip_prefix("epsg:"))
            .and_then(|c| c.trim().parse::<u32>().ok())
        {
            if let Some(tm) = TransverseMercator::utm_from_epsg(code) {
                return ProjectedCrs::TransverseMercator(tm);
            }
        }
        if let Ok(tm) = TransverseMercator::utm_from_str(t) {
            if t.to_ascii_lowercase().starts_with("utm") {
                return ProjectedCrs::TransverseMercator(tm);
            }
        }
        ProjectedCrs::Proj(t.to_string())
    }
}

/// How heights are given.
#[derive(Debug, Clone, PartialEq)]
pub enum HeightReference {
    /// Ellipsoidal heights h above WGS84 (used as given).
    Ellipsoidal,
    /// Orthometric heights H with one geoid undulation N for the whole project: h = H + N.
    ConstantUndulation {
        /// N, m (geoid above the ellipsoid positive).
        undulation_m: f64,
    },
    /// Orthometric heights H with N interpolated by PROJ in a geoid grid (GTX, GeoTIFF),
    /// `h = H + N(φ, λ)` (PROJ's `vgridshift`; needs the `proj` feature).
    GeoidGrid {
        /// The grid file (absolute, or a name PROJ finds in its search path).
        path: PathBuf,
    },
}

/// Errors converting coordinates.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ProjectionError {
    /// A CRS or geoid grid that needs PROJ, in a build without the `proj` feature.
    #[error("{what} needs PROJ: build boresight with `--features proj` (and Debian's libproj-dev), or use a UTM zone (`utm_zone = \"33N\"`) and a constant `geoid_undulation_m`")]
    NeedsProj {
        /// What needs it (`crs "EPSG:25833"`, `geoid grid egm96_15.gtx`).
        what: String,
    },
    /// PROJ refused a CRS or grid definition.
    #[error("PROJ cannot use {what}: {message}")]
    ProjCreate {
        /// The definition.
        what: String,
        /// PROJ's message.
        message: String,
    },
    /// PROJ failed on one point (outside the CRS's domain or the grid).
    #[error("PROJ failed to convert ({x}, {y}) with {what}: {message}")]
    ProjConvert {
        /// The definition.
        what: String,
        /// The input x (easting, or longitude in degrees).
        x: f64,
        /// The input y (northing, or latitude in degrees).
        y: f64,
        /// PROJ's message.
        message: String,
    },
}

/// Converts projected or geodetic coordinates with a height reference into WGS84 geodetic
/// positions with ellipsoidal heights (then use [`super::LocalTangentFrame`] for the map
/// frame). Build once per file ([`CoordinateConverter::new`] opens PROJ objects).
pub struct CoordinateConverter {
    crs: Option<ProjectedCrs>,
    heights: HeightReference,
    #[cfg(feature = "proj")]
    proj: Option<super::proj_crs::ProjCrs>,
    #[cfg(feature = "proj")]
    geoid: Option<super::proj_crs::GeoidGrid>,
}

impl std::fmt::Debug for CoordinateConverter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CoordinateConverter")
            .field("crs", &self.crs)
            .field("heights", &self.heights)
            .finish_non_exhaustive()
    }
}

impl CoordinateConverter {
    /// A converter for positions in `crs` (`None`: geodetic latitude/longitude) with heights
    /// in `heights`.
    ///
    /// # Errors
    /// [`ProjectionError::NeedsProj`] for a PROJ CRS or a geoid grid without the `proj`
    /// feature; [`ProjectionError::ProjCreate`] when PROJ refuses the definition or grid.
    pub fn new(
        crs: Option<&ProjectedCrs>,
        heights: &HeightReference,
    ) -> Result<Self, ProjectionError> {
        #[cfg(not(feature = "proj"))]
        {
            if let Some(ProjectedCrs::Proj(s)) = crs {
                return Err(ProjectionError::NeedsProj {
                    what: format!("crs \"{s}\""),
                });
            }
            if let HeightReference::GeoidGrid { path } = heights {
                return Err(ProjectionError::NeedsProj {
                    what: format!("geoid grid {}", path.display()),
                });
            }
            Ok(Self {
                crs: crs.cloned(),
                heights: heights.clone(),
            })
        }
        #[cfg(feature = "proj")]
        {
            let proj = match crs {
                Some(ProjectedCrs::Proj(s)) => Some(super::proj_crs::ProjCrs::new(s)?),
                _ => None,
            };
            let geoid = match heights {
                HeightReference::GeoidGrid { path } => {
                    Some(super::proj_crs::GeoidGrid::open(path)?)
                }
                _ => None,
            };
            Ok(Self {
                crs: crs.cloned(),
                heights: heights.clone(),
                proj,
                geoid,
            })
        }
    }

    /// The geodetic position (ellipsoidal height) of `(x, y, height)`: easting, northing (m)
    /// in the projected CRS, or latitude, longitude in **degrees** without a CRS; `height` in
    /// the height reference.
    ///
    /// # Errors
    /// [`ProjectionError::ProjConvert`] when PROJ fails on the point.
    pub fn geodetic(&self, x: f64, y: f64, height_m: f64) -> Result<Geodetic, ProjectionError> {
        let g = match &self.crs {
            None => Geodetic::from_deg(x, y, height_m),
            Some(ProjectedCrs::TransverseMercator(tm)) => tm.inverse(x, y, height_m),
            Some(ProjectedCrs::Proj(_)) => self.proj_inverse(x, y, height_m)?,
        };
        let n = self.undulation_m(&g)?;
        Ok(Geodetic::new(g.lat_rad, g.lon_rad, g.h_m + n))
    }

    /// The geoid undulation N (m) at `g` (0 for ellipsoidal heights).
    ///
    /// # Errors
    /// [`ProjectionError::ProjConvert`] when the point is outside the geoid grid.
    pub fn undulation_m(&self, g: &Geodetic) -> Result<f64, ProjectionError> {
        match &self.heights {
            HeightReference::Ellipsoidal => Ok(0.0),
            HeightReference::ConstantUndulation { undulation_m } => Ok(*undulation_m),
            HeightReference::GeoidGrid { .. } => self.grid_undulation(g),
        }
    }

    /// The meridian convergence γ (rad, grid north clockwise from true north) of the CRS at
    /// `g`; 0 without a CRS. For a PROJ CRS it is measured from the inverse projection of a
    /// 1 m grid-north step.
    ///
    /// # Errors
    /// [`ProjectionError::ProjConvert`] when PROJ fails.
    pub fn convergence_rad(&self, g: &Geodetic) -> Result<f64, ProjectionError> {
        match &self.crs {
            None => Ok(0.0),
            Some(ProjectedCrs::TransverseMercator(tm)) => Ok(tm.meridian_convergence_rad(g)),
            Some(ProjectedCrs::Proj(_)) => self.proj_convergence(g),
        }
    }

    #[cfg(feature = "proj")]
    fn proj_inverse(&self, x: f64, y: f64, h: f64) -> Result<Geodetic, ProjectionError> {
        match &self.proj {
            Some(p) => p.geodetic(x, y, h),
            None => Err(ProjectionError::NeedsProj {
                what: "a PROJ CRS".into(),
            }),
        }
    }
    #[cfg(not(feature = "proj"))]
    fn proj_inverse(&self, _x: f64, _y: f64, _h: f64) -> Result<Geodetic, ProjectionError> {
        Err(ProjectionError::NeedsProj {
            what: "a PROJ CRS".into(),
        })
    }

    #[cfg(feature = "proj")]
    fn proj_convergence(&self, g: &Geodetic) -> Result<f64, ProjectionError> {
        match &self.proj {
            Some(p) => p.convergence_rad(g),
            None => Err(ProjectionError::NeedsProj {
                what: "a PROJ CRS".into(),
            }),
        }
    }
    #[cfg(not(feature = "proj"))]
    fn proj_convergence(&self, _g: &Geodetic) -> Result<f64, ProjectionError> {
        Err(ProjectionError::NeedsProj {
            what: "a PROJ CRS".into(),
        })
    }

    #[cfg(feature = "proj")]
    fn grid_undulation(&self, g: &Geodetic) -> Result<f64, ProjectionError> {
        match &self.geoid {
            Some(grid) => grid.undulation_m(g),
            None => Err(ProjectionError::NeedsProj {
                what: "a geoid grid".into(),
            }),
        }
    }
    #[cfg(not(feature = "proj"))]
    fn grid_undulation(&self, _g: &Geodetic) -> Result<f64, ProjectionError> {
        Err(ProjectionError::NeedsProj {
            what: "a geoid grid".into(),
        })
    }
}

/// The bearing (rad, clockwise from true north) at `g0` of the short step from `g0` to `g1`
/// on the ellipsoid `el`, from the radii of curvature (used for a PROJ CRS's convergence).
#[must_use]
pub fn bearing_of_step_rad(g0: &Geodetic, g1: &Geodetic, el: &Ellipsoid) -> f64 {
    let e2 = el.e2();
    let s = g0.lat_rad.sin();
    let w = (1.0 - e2 * s * s).sqrt();
    let m_radius = el.a_m * (1.0 - e2) / (w * w * w);
    let n_radius = el.a_m / w;
    let de = super::wrap_pi(g1.lon_rad - g0.lon_rad) * n_radius * g0.lat_rad.cos();
    let dn = (g1.lat_rad - g0.lat_rad) * m_radius;
    de.atan2(dn)
}
