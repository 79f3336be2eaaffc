//! Tests: adjust.
