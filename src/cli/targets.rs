//! `boresight targets …` (being written).
use std::process::ExitCode;

/// Target subcommands.
#[derive(clap::Subcommand, Debug)]
pub enum TargetsCommand {}

pub fn run(c: TargetsCommand) -> anyhow::Result<ExitCode> {
    match c {}
}
