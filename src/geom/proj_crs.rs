//! PROJ-backed CRS conversion and geoid grids (feature `proj`, the `proj` crate on the
//! system's libproj found by pkg-config).
//!
//! - [`ProjCrs`]: any CRS PROJ knows (`"EPSG:25833"`, a PROJ string, WKT) → WGS84 geodetic
//!   (`EPSG:4326`, axis order normalised to longitude, latitude). PROJ picks the
//!   transformation between the CRS's datum and WGS84 (for ETRS89 and NAD83 its default is
//!   the null transformation, good to about a metre); heights pass through unchanged.
//! - [`GeoidGrid`]: the undulation N of a geoid grid (GTX, GeoTIFF, anything `vgridshift`
//!   reads), interpolated by PROJ: the pipeline `unitconvert (deg → rad) | vgridshift
//!   +multiplier=1 | axisswap 1,3,2` maps (λ, φ, 0) to (λ, N, φ), so the 2-D interface of
//!   the `proj` crate returns N.

use super::projection::{bearing_of_step_rad, Ellipsoid, ProjectionError};
use super::Geodetic;
use proj::Proj;
use std::path::Path;

/// A PROJ transformation from a CRS to WGS84 longitude/latitude in degrees.
pub struct ProjCrs {
    definition: String,
    to_wgs84: Proj,
    from_wgs84: Proj,
}

impl ProjCrs {
    /// Opens the transformations from `crs` to `EPSG:4326` and back.
    ///
    /// # Errors
    /// [`ProjectionError::ProjCreate`] with PROJ's message.
    pub fn new(crs: &str) -> Result<Self, ProjectionError> {
        let create = |from: &str, to: &str| {
            Proj::new_known_crs(from, to, None).map_err(|e| ProjectionError::ProjCreate {
                what: format!("crs \"{crs}\""),
                message: e.to_string(),
            })
        };
        Ok(Self {
            definition: crs.to_string(),
            to_wgs84: create(crs, "EPSG:4326")?,
            from_wgs84: create("EPSG:4326", crs)?,
        })
    }

    /// WGS84 geodetic position of `(x, y)` in the CRS (easting, northing in the CRS's
    /// units); `h_m` passes through.
    ///
    /// # Errors
    /// [`ProjectionError::ProjConvert`] with PROJ's message.
    pub fn geodetic(&self, x: f64, y: f64, h_m: f64) -> Result<Geodetic, ProjectionError> {
        let (lon, lat) =
            self.to_wgs84
                .convert((x, y))
                .map_err(|e| ProjectionError::ProjConvert {
                    what: format!("crs \"{}\"", self.definition),
                    x,
                    y,
                    message: e.to_string(),
                })?;
        if !lon.is_finite() || !lat.is_finite() {
            return Err(ProjectionError::ProjConvert {
                what: format!("crs \"{}\"", self.definition),
                x,
                y,
                message: "result is not finite".into(),
            });
        }
        Ok(Geodetic::from_deg(lat, lon, h_m))
    }

    /// Meridian convergence at `g` (rad, grid north clockwise from true north): the
    /// geodetic bearing of a 1 m grid-north step (forward projection of `g`, then two
    /// inverse projections).
    ///
    /// # Errors
    /// [`ProjectionError::ProjConvert`] from PROJ.
    pub fn convergence_rad(&self, g: &Geodetic) -> Result<f64, ProjectionError> {
        let (lon, lat) = (g.lon_rad.to_degrees(), g.lat_rad.to_degrees());
        let (x, y) =
            self.from_wgs84
                .convert((lon, lat))
                .map_err(|e| ProjectionError::ProjConvert {
                    what: format!("crs \"{}\"", self.definition),
                    x: lon,
                    y: lat,
                    message: e.to_string(),
                })?;
        let g0 = self.geodetic(x, y, 0.0)?;
        let g1 = self.geodetic(x, y + 1.0, 0.0)?;
        Ok(bearing_of_step_rad(&g0, &g1, &Ellipsoid::WGS84))
    }
}

/// A geoid grid read by PROJ's `vgridshift`.
pub struct GeoidGrid {
    path: String,
    pipeline: Proj,
}

impl GeoidGrid {
    /// Opens `path` (absolute, or a name in PROJ's search path, e.g. `egm96_15.gtx`).
    ///
    /// # Errors
    /// [`ProjectionError::ProjCreate`] when PROJ cannot open the grid (or the path contains
    /// white space, which a PROJ string cannot hold).
    pub fn open(path: &Path) -> Result<Self, ProjectionError> {
        let p = path.display().to_string();
        if p.chars().any(char::is_whitespace) {
            return Err(ProjectionError::ProjCreate {
                what: format!("geoid grid {p}"),
                message: "the path contains white space; PROJ strings cannot hold it".into(),
            });
        }
        let def = format!(
            "+proj=pipeline +step +proj=unitconvert +xy_in=deg +xy_out=rad \
             +step +proj=vgridshift +grids={p} +multiplier=1 +step +proj=axisswap +order=1,3,2"
        );
        let pipeline = Proj::new(&def).map_err(|e| ProjectionError::ProjCreate {
            what: format!("geoid grid {p}"),
            message: e.to_string(),
        })?;
        Ok(Self { path: p, pipeline })
    }

    /// The undulation N (m, geoid above ellipsoid positive) at `g`.
    ///
    /// # Errors
    /// [`ProjectionError::ProjConvert`] when `g` is outside the grid.
    pub fn undulation_m(&self, g: &Geodetic) -> Result<f64, ProjectionError> {
        let (lon, lat) = (g.lon_rad.to_degrees(), g.lat_rad.to_degrees());
        let fail = |message: String| ProjectionError::ProjConvert {
            what: format!("geoid grid {}", self.path),
            x: lon,
            y: lat,
            message,
        };
        let (_, n) = self
            .pipeline
            .convert((lon, lat))
            .map_err(|e| fail(e.to_string()))?;
        if n.is_finite() && n.abs() < 1000.0 {
            Ok(n)
        } else {
            Err(fail(format!("no undulation there (got {n})")))
        }
    }
}
