//! Subcommands. Each lives in its own file with its `Args` struct and a `run` function.
//!
//! Exit codes: 0 success, 1 the job ran but its result failed a check (e.g. not converged),
//! 2 error (bad input, I/O), as [`EXIT_ERROR`]; usage errors (clap) also exit 2. The list is
//! in [`CONVENTIONS`], shown by `boresight --help`.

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
mod ui;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// Exit code for errors (bad input, I/O).
pub const EXIT_ERROR: u8 = 2;

/// The conventions every subcommand follows, shown after `boresight --help`.
pub const CONVENTIONS: &str = "\
Exit codes:
  0  success
  1  the command ran but its result failed a check: the solve did not converge
     (calibrate-camera, bal), some images could not be read (detect)
  2  error: bad usage (unknown option, missing argument), bad input (missing, unreadable or
     malformed file, invalid value; the message names the file, line or field), or an output
     that cannot be written or exists already without --force

Conventions:
  --json     machine-readable output on stdout (detect, calibrate-camera, compare, camera
             show, bal, simulate, targets list, init, report); errors still go to stderr
  -q, -v     print less (errors only) / more
  --force    overwrite existing outputs; without it nothing is ever overwritten, and every
             output is written atomically (a temporary file renamed into place)
  NO_COLOR   set it to disable colour (colour is used only on a terminal)
  Pixels are in the OpenCV convention: the centre of the top-left pixel is (0, 0).

Examples:
  boresight simulate terrestrial --images 6 --out sim
  boresight detect sim/images/*.png --out sim/detections.json
  boresight calibrate-camera --observations sim/detections.json --cage sim/cage.toml --out sim/cal
  boresight camera show sim/cal/camera.yml
  boresight <command> --help";

/// Photogrammetric camera and boresight calibration.
#[derive(Parser, Debug)]
#[command(name = "boresight", version, about, long_about = None, after_help = CONVENTIONS)]
pub struct Cli {
    /// Print less: errors only (and --json output).
    #[arg(short, long, global = true, conflicts_with = "verbose")]
    pub quiet: bool,
    /// Print more: per-image lines, files written (repeat for more detail).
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
    let verbosity = ui::Verbosity {
        quiet: cli.quiet,
        verbose: cli.verbose,
    };
    match cli.command {
        Command::Camera(c) => camera::run(c),
        Command::Targets(c) => targets::run(c),
        Command::Bal(a) => bal::run(a),
        Command::Report(a) => report::run(a, verbosity),
        Command::Init(a) => init::run(a, verbosity),
        Command::Simulate(a) => simulate::run(a, verbosity),
        Command::Detect(a) => detect::run(a, verbosity),
        Command::Compare(a) => compare::run(a, cli.quiet),
        Command::CalibrateCamera(a) => calibrate::run(a, cli.quiet),
        Command::Demo(a) => demo::run(a, cli.quiet),
        Command::Calibrate(a) => system::run_calibrate(&a, cli.quiet),
        Command::Georef(a) => system::run_georef(&a, cli.quiet),
        Command::Export(a) => export::run(a, cli.quiet),
    }
}
