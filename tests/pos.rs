//! Tests: pos.
