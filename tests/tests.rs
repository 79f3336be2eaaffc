//! One integration-test binary; modules group the tests by theme.

mod adjust;
mod camera_io;
mod camera_models;
mod compare;
mod detect;
mod geom;
#[cfg(feature = "opencv")]
mod opencv_live;
mod pos;
mod report;
mod targets;
