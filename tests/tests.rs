//! One integration-test binary; modules group the tests by theme.

mod adjust;
mod adjust2;
mod cage;
mod calib;
mod calibrate_cli;
mod camera_io;
mod camera_models;
mod capi;
mod cli_conventions;
mod cli_util;
mod clilean;
mod compare;
mod detacc;
mod detect;
mod detect_cli;
mod detspeed;
mod figueroa;
mod geom;
mod georef;
mod honest;
mod label;
mod left_set;
mod misc6;
mod montecarlo;
#[cfg(feature = "opencv")]
mod opencv_live;
mod patch_render;
mod peeracc;
mod pm3;
mod pmdots;
mod pos;
mod proj2;
mod project;
mod projlabel;
mod recall8;
mod report;
mod robustness;
mod sigma1;
mod sigma2;
mod sim;
mod system;
mod system4;
mod system_cli;
mod targets;
mod wrongid;
mod wrongid5;
mod wrongid7;
mod wrongid8;
mod xcheck_calib;
mod xcheck_data;
mod xcheck_e2e;
mod xcheck_export;
#[cfg(feature = "mrcal")]
mod xcheck_mrcal;
#[cfg(feature = "opencv")]
mod xcheck_opencv;
