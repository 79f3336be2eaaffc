//! One integration-test binary; modules group the tests by theme.

mod adjust;
mod cage;
mod calib;
mod calibrate_cli;
mod camera_io;
mod camera_models;
mod compare;
mod detacc;
mod detect;
mod detect_cli;
mod geom;
mod georef;
#[cfg(feature = "opencv")]
mod opencv_live;
mod pos;
mod project;
mod report;
mod sim;
mod targets;
