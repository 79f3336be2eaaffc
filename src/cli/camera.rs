//! `boresight camera …` (being written).
use std::process::ExitCode;

/// Camera subcommands.
#[derive(clap::Subcommand, Debug)]
pub enum CameraCommand {}

pub fn run(c: CameraCommand) -> anyhow::Result<ExitCode> {
    match c {}
}
