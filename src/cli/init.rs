//! `boresight init [PATH] [--force]`: writes a commented template project file;
//! `boresight init --check PATH` validates an existing one.
use super::ui::Verbosity;
use anyhow::Context;
use boresight::io_util::OutputError;
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `boresight init`.
#[derive(clap::Args, Debug)]
#[command(after_help = "Examples:
  boresight init                       # writes project.toml in the current folder
  boresight init survey/project.toml --force
  boresight init --check survey/project.toml
  boresight init --check survey/project.toml --json

--json prints {\"path\", \"valid\": true, \"cameras\", \"base_dir\"} for --check and
{\"path\", \"written\": true} otherwise; an invalid project file exits 2 with the field named
on stderr.")]
pub struct InitArgs {
    /// The project file to write.
    #[arg(default_value = "project.toml")]
    pub path: PathBuf,
    /// Overwrite an existing file.
    #[arg(long)]
    pub force: bool,
    /// Do not write: load and validate the project file at PATH (every field, the files it
    /// names, paths resolved against its folder) and report the first problem.
    #[arg(long, conflicts_with = "force")]
    pub check: bool,
    /// Print the result as JSON to stdout.
    #[arg(long)]
    pub json: bool,
}

/// Writes the template (atomically; never over an existing file without `--force`).
pub fn run(a: InitArgs, ui: Verbosity) -> anyhow::Result<ExitCode> {
    if a.check {
        let project = boresight::project::Project::load(&a.path)?;
        if a.json {
            let v = serde_json::json!({
                "path": a.path.display().to_string(),
                "valid": true,
                "cameras": project.cameras.len(),
                "base_dir": project.base_dir.display().to_string(),
            });
            println!("{}", serde_json::to_string_pretty(&v)?);
        } else if !ui.quiet {
            println!(
                "{}: valid ({} camera(s), paths resolved against {})",
                a.path.display(),
                project.cameras.len(),
                project.base_dir.display()
            );
        }
        return Ok(ExitCode::SUCCESS);
    }
    match boresight::project::write_template(&a.path, a.force) {
        Ok(()) => {}
        Err(e @ OutputError::Exists { .. }) => return Err(e.into()),
        Err(e) => return Err(e).context("boresight init"),
    }
    if a.json {
        let v = serde_json::json!({"path": a.path.display().to_string(), "written": true});
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else if !ui.quiet {
        println!(
            "wrote {}: fill in the paths, then check it with `boresight init --check {}`",
            a.path.display(),
            a.path.display()
        );
    }
    Ok(ExitCode::SUCCESS)
}
