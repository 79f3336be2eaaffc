//! Tests: camera_models.
