//! Tests: camera_io.
