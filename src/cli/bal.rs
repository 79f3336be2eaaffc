//! `boresight bal` (being written).
use std::process::ExitCode;

/// Arguments of `boresight bal`.
#[derive(clap::Args, Debug)]
pub struct BalArgs {
    /// The BAL problem file (plain text or .bz2).
    pub file: std::path::PathBuf,
}

pub fn run(_a: BalArgs) -> anyhow::Result<ExitCode> {
    anyhow::bail!("boresight bal is not implemented yet")
}
