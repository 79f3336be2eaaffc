//! `boresight report DIR`: renders `DIR/report.json` into `DIR/report.html`,
//! `DIR/figures/*.svg|png` and `DIR/tables/*.csv|md|txt|json`.
use super::ui::{self, Tone, Verbosity};
use boresight::report::{report_dir, Embed, ReportOptions};
use std::path::PathBuf;
use std::process::ExitCode;

/// How figures are embedded in report.html.
#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum EmbedArg {
    /// Inline SVG.
    Svg,
    /// Base64 PNG data URIs.
    Png,
}

/// Arguments of `boresight report`.
#[derive(clap::Args, Debug)]
#[command(after_help = "Examples:
  boresight report calibration              # after boresight calibrate-camera --out calibration
  boresight report calibration --force --embed png
  boresight report calibration --force --json

Writes DIR/report.html (self-contained), DIR/figures/*.svg and *.png, DIR/tables/*.csv, *.md.
--json prints {\"dir\", \"written\": [paths]} to stdout.")]
pub struct ReportArgs {
    /// The folder holding report.json (schema: `boresight::report::data`); outputs go there.
    pub dir: PathBuf,
    /// Overwrite existing outputs.
    #[arg(long)]
    pub force: bool,
    /// Decimals of the statistics tables in text, Markdown and HTML.
    #[arg(long, default_value_t = 4)]
    pub decimals: usize,
    /// How figures are embedded in report.html.
    #[arg(long, value_enum, default_value = "svg")]
    pub embed: EmbedArg,
    /// Draw figures without any text (for machines without fonts).
    #[arg(long)]
    pub no_figure_text: bool,
    /// Print the files written as JSON to stdout.
    #[arg(long)]
    pub json: bool,
}

/// Runs `boresight report`.
pub fn run(a: ReportArgs, ui: Verbosity) -> anyhow::Result<ExitCode> {
    let options = ReportOptions {
        decimals: a.decimals,
        figure_text: a.no_figure_text.then_some(false),
        embed: match a.embed {
            EmbedArg::Svg => Embed::Svg,
            EmbedArg::Png => Embed::Png,
        },
        ..ReportOptions::default()
    };
    let written = report_dir(&a.dir, &options, a.force)?;
    if a.json {
        let v = serde_json::json!({
            "dir": a.dir.display().to_string(),
            "written": written.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else if !ui.quiet {
        if ui.verbose > 0 {
            for p in &written {
                println!("  {}", p.display());
            }
        }
        ui::summary(
            Tone::Good,
            &format!(
                "{} files written; open {}",
                written.len(),
                a.dir.join("report.html").display()
            ),
        );
    }
    Ok(ExitCode::SUCCESS)
}
