//! `boresight init [PATH] [--force]`: writes a commented template project file.
use anyhow::Context;
use boresight::io_util::OutputError;
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `boresight init`.
#[derive(clap::Args, Debug)]
pub struct InitArgs {
    /// The project file to write.
    #[arg(default_value = "project.toml")]
    pub path: PathBuf,
    /// Overwrite an existing file.
    #[arg(long)]
    pub force: bool,
}

/// Writes the template (atomically; never over an existing file without `--force`).
pub fn run(a: InitArgs) -> anyhow::Result<ExitCode> {
    match boresight::project::write_template(&a.path, a.force) {
        Ok(()) => {}
        Err(e @ OutputError::Exists { .. }) => return Err(e.into()),
        Err(e) => return Err(e).context("boresight init"),
    }
    println!(
        "wrote {}: fill in the paths, then check it with `boresight calibrate`",
        a.path.display()
    );
    Ok(ExitCode::SUCCESS)
}
