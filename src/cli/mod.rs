//! Subcommands. Each lives in its own file with its `Args` struct and a `run` function.
//!
//! Exit codes: 0 success, 1 the job ran but its result failed a check (e.g. not converged),
//! 2 error (bad input, I/O), as [`EXIT_ERROR`].

mod bal;
mod calibrate;
mod camera;
mod compare;
mod demo;
mod detect;
mod export;
mod init;
mod report;
mod simulate;
mod system;
mod targets;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// Exit code for errors (bad input, I/O).
pub const EXIT_ERROR: u8 = 2;

/// Photogrammetric camera and boresight calibration.
#[derive(Parser, Debug)]
#[command(name = "boresight", version, about, long_about = None)]
pub struct Cli {
    /// Print less.
    #[arg(short, long, global = true)]
    pub quiet: bool,
    /// Print more (repeat for more detail).
    #[arg(short, long, global = true, action = clap::ArgAction::Count)]
    pub verbose: u8,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// The seed's experiments on simulated data, no input needed (start here).
    Demo(demo::DemoArgs),
    /// Simulate a calibration dataset: images, POS, cage, true camera, truth.json.
    Simulate(simulate::SimulateArgs),
    /// Detect coded targets and chessboard corners in images; write JSON or CSV.
    Detect(detect::DetectArgs),
    /// Calibrate a camera from detections of a cage: camera files, calibration.json, report.
    CalibrateCamera(calibrate::CalibrateArgs),
    /// Calibrate boresight, lever arm and camera from a project file (the seed's methods).
    Calibrate(system::CalibrateArgs),
    /// Direct georeferencing with a calibration: the seed's checkpoint tables.
    Georef(system::GeorefArgs),
    /// Projection difference of two camera files (mrcal's projection_diff), with figures.
    Compare(compare::CompareArgs),
    /// Write the camera of a calibration result in another tool's format.
    Export(export::ExportArgs),
    /// Camera files: show, convert, project, unproject.
    #[command(subcommand)]
    Camera(camera::CameraCommand),
    /// Coded target families: list codes, print sheets.
    #[command(subcommand)]
    Targets(targets::TargetsCommand),
    /// Solve a Bundle Adjustment in the Large (BAL) problem.
    Bal(bal::BalArgs),
    /// Render DIR/report.json into an HTML report, figures and tables.
    Report(report::ReportArgs),
    /// Write a commented template project file.
    Init(init::InitArgs),
}

/// Parses the command line and runs the subcommand.
pub fn run() -> anyhow::Result<ExitCode> {
    let cli = Cli::parse();
    match cli.command {
        Command::Camera(c) => camera::run(c),
        Command::Targets(c) => targets::run(c),
        Command::Bal(a) => bal::run(a),
        Command::Report(a) => report::run(a, cli.quiet),
        Command::Init(a) => init::run(a),
        Command::Simulate(a) => simulate::run(a, cli.quiet),
        Command::Detect(a) => detect::run(a, cli.quiet),
        Command::Compare(a) => compare::run(a, cli.quiet),
        Command::CalibrateCamera(a) => calibrate::run(a, cli.quiet),
        Command::Demo(a) => demo::run(a, cli.quiet),
        Command::Calibrate(a) => system::run_calibrate(&a, cli.quiet),
        Command::Georef(a) => system::run_georef(&a, cli.quiet),
        Command::Export(a) => export::run(a, cli.quiet),
    }
}
