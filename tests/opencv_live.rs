//! Live cross-checks against the OpenCV library (feature `opencv`).
