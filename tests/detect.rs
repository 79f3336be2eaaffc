//! Tests: detect.
