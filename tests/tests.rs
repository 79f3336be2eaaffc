//! One integration-test binary; modules group the tests by theme.

mod adjust;
mod camera_io;
mod camera_models;
mod geom;
mod pos;
mod targets;
