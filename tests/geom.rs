//! Tests: geom.
