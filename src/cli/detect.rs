//! `boresight detect IMAGES... --out OUT.json`: coded targets and chessboard corners in image
//! files, written in the detection output contract (library: `boresight::detect::batch`).
//!
//! Exit codes: 0 when every image was processed, 1 when some image failed (its entry carries
//! an `"error"`, and stderr names the file), 2 on usage errors and when the output cannot be
//! written.
use super::ui::{self, Tone, Verbosity};
use anyhow::Context;
use boresight::detect::batch::{
    detect_image_file_with, merge_outputs, sorted_paths, BatchOptions, DetectionOutput,
    ImageDetections, Shard,
};
use boresight::detect::overlay::write_overlay;
use boresight::detect::{ChessboardOptions, CodeBook, DetectOptions, DetectionKind};
use boresight::io_util::write_text_atomic;
use boresight::targets::Family;
use rayon::prelude::*;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Arguments of `boresight detect`.
#[derive(clap::Args, Debug)]
#[command(
    after_help = "Images are processed and listed sorted by path. --shard i/n \
    (0-based) takes the images at sorted positions i, i+n, i+2n, ...; run n shards on the \
    same list and recombine with `boresight detect --merge S0.json S1.json ... --out ALL.json`.

Examples:
  boresight detect images/*.png --out detections.json
  boresight detect images/*.jpg --family aicon14 --out detections.csv
  boresight detect left*.jpg --chessboard 9x6 --overlay overlays --out corners.json
  boresight detect images/*.png --shard 0/2 --out s0.json
  boresight detect --merge s0.json s1.json --out detections.json
  boresight detect images/*.png --out detections.json --json | jq .targets

--json prints a summary to stdout: {\"out\", \"images\", \"targets\", \"failed\", \"per_image\": \
[{\"path\", \"targets\", \"coded\", \"error\"}]}. Exit code 1 when some image failed."
)]
pub struct DetectArgs {
    /// Image files (JPEG, PNG, TIFF; 8/16 bit; grey or colour), or with --merge the
    /// detection outputs (JSON) to merge.
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
    /// Output file: JSON, or CSV (one row per target) when the name ends in `.csv`.
    #[arg(long)]
    pub out: PathBuf,
    /// Coded target family (metashape12, metashape14, metashape16, metashape20, aicon12,
    /// aicon14). Default: metashape12, unless --chessboard is given (then no coded targets
    /// unless --family is given too).
    #[arg(long)]
    pub family: Option<String>,
    /// Detect a chessboard with WxH inner corners (OpenCV's patternSize), e.g. 9x6.
    #[arg(long, value_parser = parse_pattern)]
    pub chessboard: Option<(usize, usize)>,
    /// Also write a CSV beside a JSON output (same name, extension .csv).
    #[arg(long)]
    pub csv: bool,
    /// Write one overlay PNG per image into DIR (`<image file stem>.overlay.png`).
    #[arg(long, value_name = "DIR")]
    pub overlay: Option<PathBuf>,
    /// Process only shard i of n (0-based): sorted images i, i+n, i+2n, ...
    #[arg(long, value_parser = parse_shard)]
    pub shard: Option<Shard>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Overwrite existing outputs.
    #[arg(long)]
    pub force: bool,
    /// Merge detection outputs (the inputs) into --out instead of detecting.
    #[arg(long)]
    pub merge: bool,
    /// Print a JSON summary (counts per image) to stdout instead of the text summary.
    #[arg(long)]
    pub json: bool,
    /// Smallest dot radius to detect, px.
    #[arg(long, default_value_t = 3.0)]
    pub min_radius_px: f64,
    /// Largest dot radius to detect, px.
    #[arg(long, default_value_t = 80.0)]
    pub max_radius_px: f64,
    /// Minimum contrast between dot and background, 8-bit intensity units.
    #[arg(long, default_value_t = 12.0)]
    pub min_contrast: f32,
}

fn parse_pattern(s: &str) -> Result<(usize, usize), String> {
    let bad = || format!("{s:?}: expected WxH inner corners, e.g. 9x6");
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(bad)?;
    let w: usize = w.trim().parse().map_err(|_| bad())?;
    let h: usize = h.trim().parse().map_err(|_| bad())?;
    if w < 2 || h < 2 {
        return Err(bad());
    }
    Ok((w, h))
}

fn parse_shard(s: &str) -> Result<Shard, String> {
    Shard::parse(s).map_err(|e| e.to_string())
}

fn csv_beside(out: &Path) -> PathBuf {
    out.with_extension("csv")
}

fn is_csv(p: &Path) -> bool {
    p.extension()
        .is_some_and(|e| e.to_string_lossy().eq_ignore_ascii_case("csv"))
}

/// Writes the output(s) of `result` (JSON or CSV by the name, plus a CSV with `--csv`).
fn write_outputs(a: &DetectArgs, result: &DetectionOutput) -> anyhow::Result<()> {
    if is_csv(&a.out) {
        write_text_atomic(&a.out, &result.to_csv(), a.force)?;
    } else {
        write_text_atomic(&a.out, &result.to_json()?, a.force)?;
        if a.csv {
            write_text_atomic(&csv_beside(&a.out), &result.to_csv(), a.force)?;
        }
    }
    Ok(())
}

fn check_outputs_free(a: &DetectArgs) -> anyhow::Result<()> {
    if a.force {
        return Ok(());
    }
    let mut outs = vec![a.out.clone()];
    if a.csv && !is_csv(&a.out) {
        outs.push(csv_beside(&a.out));
    }
    for o in outs {
        if o.exists() {
            anyhow::bail!("{} exists; pass --force to overwrite it", o.display());
        }
    }
    Ok(())
}

fn overlay_path(dir: &Path, image: &Path, used_index: usize) -> PathBuf {
    let stem = image.file_stem().map_or_else(
        || format!("image{used_index}"),
        |s| s.to_string_lossy().into_owned(),
    );
    dir.join(format!("{stem}.overlay.png"))
}

/// The `--json` summary of a run (the detections themselves are in `--out`).
fn json_summary(out: &Path, result: &DetectionOutput) -> serde_json::Value {
    let per_image: Vec<serde_json::Value> = result
        .images
        .iter()
        .map(|i| {
            serde_json::json!({
                "path": i.path,
                "targets": i.targets.len(),
                "coded": i.targets.iter().filter(|t| t.kind == DetectionKind::Coded).count(),
                "error": i.error,
            })
        })
        .collect();
    serde_json::json!({
        "out": out.display().to_string(),
        "images": result.images.len(),
        "targets": result.images.iter().map(|i| i.targets.len()).sum::<usize>(),
        "failed": result.failed(),
        "per_image": per_image,
    })
}

/// Prints the closing summary: JSON (`--json`), or the coloured text line unless quiet.
fn report_run(
    a: &DetectArgs,
    result: &DetectionOutput,
    what: &str,
    ui: Verbosity,
) -> anyhow::Result<()> {
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&json_summary(&a.out, result))?
        );
        return Ok(());
    }
    if ui.verbose > 0 {
        for i in &result.images {
            match &i.error {
                Some(e) => eprintln!("  {}: error: {e}", i.path),
                None => eprintln!("  {}: {} targets", i.path, i.targets.len()),
            }
        }
    }
    if !ui.quiet {
        let failed = result.failed();
        let targets: usize = result.images.iter().map(|i| i.targets.len()).sum();
        ui::summary_stderr(
            if failed > 0 { Tone::Warn } else { Tone::Good },
            &format!(
                "{what}{} images, {targets} targets, {failed} failed -> {}",
                result.images.len(),
                a.out.display()
            ),
        );
    }
    Ok(())
}

/// Runs `boresight detect`.
pub fn run(a: DetectArgs, ui: Verbosity) -> anyhow::Result<ExitCode> {
    let quiet = ui.quiet || a.json;
    if a.threads == Some(0) {
        anyhow::bail!("--threads must be at least 1");
    }
    check_outputs_free(&a)?;
    if a.merge {
        let mut outputs = Vec::new();
        let mut names = Vec::new();
        for p in &a.inputs {
            outputs.push(DetectionOutput::read(p)?);
            names.push(p.display().to_string());
        }
        let merged = merge_outputs(outputs, &names)?;
        write_outputs(&a, &merged)?;
        report_run(
            &a,
            &merged,
            &format!("merged {} outputs: ", names.len()),
            ui,
        )?;
        return Ok(if merged.failed() > 0 {
            ExitCode::from(1)
        } else {
            ExitCode::SUCCESS
        });
    }

    let family = match (&a.family, a.chessboard) {
        (Some(f), _) => Some(Family::from_name(f)?),
        (None, Some(_)) => None,
        (None, None) => Some(Family::from_name("metashape12")?),
    };
    let coded = family.map(|f| DetectOptions {
        codebook: Some(CodeBook::from_family(f)),
        min_dot_radius_px: a.min_radius_px,
        max_dot_radius_px: a.max_radius_px,
        min_contrast: a.min_contrast,
        ..DetectOptions::default()
    });
    if let Some(o) = &coded {
        o.validate()?;
    }
    let options = BatchOptions {
        coded,
        chessboard: a.chessboard.map(|(w, h)| ChessboardOptions::new(w, h)),
    };
    let paths = match a.shard {
        Some(s) => s.select(&a.inputs),
        None => sorted_paths(&a.inputs),
    };
    if let Some(dir) = &a.overlay {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot create overlay folder {}", dir.display()))?;
    }

    let bar = if quiet || !std::io::stderr().is_terminal() {
        indicatif::ProgressBar::hidden()
    } else {
        let b = indicatif::ProgressBar::new(paths.len() as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{bar:40} {pos}/{len} images, {elapsed} elapsed, eta {eta}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        b
    };
    let work = || -> Vec<ImageDetections> {
        paths
            .par_iter()
            .enumerate()
            .map(|(k, p)| {
                let r = detect_image_file_with(p, &options, |gray, res| match &a.overlay {
                    Some(dir) => write_overlay(&overlay_path(dir, p, k), gray, res, a.force),
                    None => Ok(()),
                });
                if let Some(e) = &r.error {
                    bar.suspend(|| eprintln!("boresight: error: {e}"));
                }
                bar.inc(1);
                r
            })
            .collect()
    };
    let images = match a.threads {
        Some(n) => rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .context("cannot start the worker threads")?
            .install(work),
        None => work(),
    };
    bar.finish_and_clear();
    let result = DetectionOutput { images };
    write_outputs(&a, &result)?;
    let failed = result.failed();
    report_run(&a, &result, "", ui)?;
    Ok(if failed > 0 {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}
