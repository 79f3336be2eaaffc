//! `geom`: being written.
