//! Transverse Mercator / UTM for trajectories given in projected easting/northing
//! ([`super::csv::CsvPositionColumns::Projected`]): a re-export of
//! [`crate::geom::projection`], where the projection is documented (Krüger's series to sixth
//! order after Karney 2011, sub-micrometre within a UTM zone, forward and inverse, meridian
//! convergence γ with `true_heading = grid_heading + γ`).

pub use crate::geom::projection::{
    CoordinateConverter, Ellipsoid, GridPoint, HeightReference, ProjectedCrs, ProjectionError,
    TransverseMercator,
};
