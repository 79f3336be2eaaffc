//! One integration-test binary; modules group the tests by theme.

mod adjust;
mod cage;
mod calib;
mod calibrate_cli;
mod camera_io;
mod camera_models;
mod compare;
mod detect;
mod detect_cli;
mod geom;
mod georef;
mod montecarlo;
#[cfg(feature = "opencv")]
mod opencv_live;
mod pos;
mod project;
mod report;
mod sim;
mod system;
mod targets;
