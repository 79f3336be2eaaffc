//! `boresight calibrate-camera --observations OBS.json (--cage CAGE.toml | --chessboard 9x6)
//! --model M --out DIR`: camera self-calibration from detections of a cage or of a
//! chessboard (library: `boresight::calib::workflow` and `boresight::calib::calibrate`).
//!
//! Writes into DIR: the camera in every format that holds the model without loss
//! (`camera.yml`, `camera.xml`, `camera.cameramodel`, `camera_metashape.xml`, `cameras.txt`,
//! `camera.json`; formats that cannot hold it are skipped and named on stderr) — or, with
//! `--export FORMAT` (repeatable), in exactly those formats, where a format that cannot hold
//! the model is an error (lossy ones only with `--allow-lossy`),
//! `calibration.json` (intrinsics with σ, high correlations, RMS, σ0, per-image RMS, solver
//! summary, mrcal-style projection uncertainty over the imager), `report.json` and the rendered report (`report.html`, `figures/`, `tables/`).
//! Existing files are never replaced without `--force` (all are checked before any is
//! written).
//!
//! Exit codes: 0 converged, 1 outputs written but the solver did not converge, 2 errors.
use super::ui::{self, Tone};
use anyhow::Context;
use boresight::cage::read_cage;
use boresight::calib::workflow::{
    calibration_summary, input_from_chessboard_detections, input_from_detections, parse_model,
    report_data, Chessboard,
};
use boresight::calib::{calibrate, CalibrationOptions};
use boresight::camera::io::{write_camera, CameraFormat, WriteOptions};
use boresight::detect::batch::DetectionOutput;
use boresight::io_util::{write_atomic, OutputError};
use boresight::report::data::SummaryItem;
use boresight::report::{write_report, ReportOptions};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Arguments of `boresight calibrate-camera`.
#[derive(clap::Args, Debug)]
#[command(after_help = "Examples:
  boresight calibrate-camera --observations detections.json --cage cage.toml --out cal
  boresight calibrate-camera --observations detections.json --cage cage.toml --model opencv8 \\
      --fix k3,p1,p2 --out cal --force
  boresight calibrate-camera --observations det.json --cage cage.toml --model brown_fraser \\
      --pixel-pitch-mm 0.0039 --out cal --json

Exit code 1 when the adjustment did not converge (outputs are still written).
--json prints calibration.json to stdout (keys: model, intrinsics [{name, value, sigma}],
rms_reprojection_px, sigma0, n_observations, converged, ...).")]
pub struct CalibrateArgs {
    /// Detection output (JSON of `boresight detect`); coded target ids are cage labels.
    #[arg(long)]
    pub observations: PathBuf,
    /// Cage or control field file (TOML).
    #[arg(
        long,
        required_unless_present = "chessboard",
        conflicts_with = "chessboard"
    )]
    pub cage: Option<PathBuf>,
    /// Calibrate from chessboard corners (`detect --chessboard`) of a board with WxH inner
    /// corners (OpenCV's patternSize), e.g. 9x6, instead of a cage.
    #[arg(long, value_parser = parse_pattern, value_name = "WxH")]
    pub chessboard: Option<(u32, u32)>,
    /// Chessboard square size, in the unit the poses are to be in (e.g. metres).
    #[arg(long, default_value_t = 1.0, requires = "chessboard")]
    pub square_size: f64,
    /// Lens model: pinhole, opencv4, opencv5, opencv8, opencv12, opencv14, brown_fraser,
    /// kannala_brandt.
    #[arg(long, default_value = "opencv5")]
    pub model: String,
    /// Parameters held fixed (names of the model's table), comma-separated, e.g. `k3,p1,p2`.
    #[arg(long, value_delimiter = ',')]
    pub fix: Vec<String>,
    /// Pixel pitch, mm (square pixels); required for brown_fraser.
    #[arg(long)]
    pub pixel_pitch_mm: Option<f64>,
    /// Output folder.
    #[arg(long, default_value = "calibration")]
    pub out: PathBuf,
    /// Overwrite existing outputs.
    #[arg(long)]
    pub force: bool,
    /// Print calibration.json to stdout instead of the text summary.
    #[arg(long)]
    pub json: bool,
    /// Correlations with |ρ| above this are listed in calibration.json.
    #[arg(long, default_value_t = 0.9)]
    pub correlation_threshold: f64,
    /// Baarda data snooping: reject the observation with the largest standardised residual
    /// |w| above this critical value (3.29 = α0 0.001, two-sided) and re-solve, until none is
    /// left; the rejected ones are listed in calibration.json and the report. Give the flag
    /// alone for 3.29.
    #[arg(long, value_name = "W", num_args = 0..=1, default_missing_value = "3.29")]
    pub data_snooping: Option<f64>,
    /// Iteration limit of the bundle (a solve that hits it is reported as not converged,
    /// exit code 1, and its last state is written).
    #[arg(long, default_value_t = 200)]
    pub max_iterations: usize,
    /// Write the camera in this format only (repeatable: opencv, opencv-xml, mrcal,
    /// metashape, colmap, json); a format that cannot hold the model is then an error.
    /// Default: every format that holds it without loss.
    #[arg(long = "export", value_name = "FORMAT")]
    pub export: Vec<CameraFormat>,
    /// With --export: write formats that drop non-zero parameters (named on stderr).
    #[arg(long, requires = "export")]
    pub allow_lossy: bool,
}

fn parse_pattern(s: &str) -> Result<(u32, u32), String> {
    let bad = || format!("{s:?}: expected WxH inner corners, e.g. 9x6");
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(bad)?;
    let w: u32 = w.trim().parse().map_err(|_| bad())?;
    let h: u32 = h.trim().parse().map_err(|_| bad())?;
    if w < 2 || h < 2 {
        return Err(bad());
    }
    Ok((w, h))
}

/// Up to this many images every correlation is computed for the report's heatmap; beyond,
/// only those above `--correlation-threshold`.
const FULL_CORRELATION_MAX_IMAGES: usize = 100;

/// The camera files and the formats they are written in.
const CAMERA_FILES: [(&str, CameraFormat); 6] = [
    ("camera.yml", CameraFormat::OpenCvYaml),
    ("camera.xml", CameraFormat::OpenCvXml),
    ("camera.cameramodel", CameraFormat::Mrcal),
    ("camera_metashape.xml", CameraFormat::Metashape),
    ("cameras.txt", CameraFormat::Colmap),
    ("camera.json", CameraFormat::Json),
];

/// The file name of a camera format in an output folder (`camera.yml`, …), as
/// `calibrate-camera` writes it and `export` names it by default.
pub(crate) fn camera_file_name(format: CameraFormat) -> &'static str {
    CAMERA_FILES
        .iter()
        .find(|(_, f)| *f == format)
        .map_or("camera.json", |(n, _)| n)
}

fn refuse_existing(files: &[(PathBuf, Vec<u8>)], extra: &[PathBuf]) -> anyhow::Result<()> {
    for p in files.iter().map(|(p, _)| p).chain(extra) {
        if p.exists() {
            return Err(OutputError::Exists { path: p.clone() }.into());
        }
    }
    Ok(())
}

fn read_observations(path: &Path) -> anyhow::Result<DetectionOutput> {
    Ok(DetectionOutput::read(path)?)
}

/// Runs `boresight calibrate-camera`.
pub fn run(a: CalibrateArgs, quiet: bool) -> anyhow::Result<ExitCode> {
    let model = parse_model(&a.model, a.pixel_pitch_mm)?;
    let detections = read_observations(&a.observations)?;
    let mut options = CalibrationOptions {
        fixed_params: a.fix.iter().map(|s| s.trim().to_string()).collect(),
        correlation_threshold: a.correlation_threshold,
        data_snooping: a.data_snooping,
        ..CalibrationOptions::default()
    };
    options.solver.max_iterations = a.max_iterations;
    let (target, (mut input, stats)) = match (&a.cage, a.chessboard) {
        (Some(cage_path), _) => {
            let cage = read_cage(cage_path)?;
            (
                cage_path.display().to_string(),
                input_from_detections(&detections, &a.observations, &cage, model, options)?,
            )
        }
        (None, Some((cols, rows))) => {
            let board = Chessboard {
                cols,
                rows,
                square: a.square_size,
            };
            (
                format!("a {cols}x{rows} chessboard"),
                input_from_chessboard_detections(
                    &detections,
                    &a.observations,
                    board,
                    model,
                    options,
                )?,
            )
        }
        (None, None) => anyhow::bail!("give --cage FILE or --chessboard WxH"),
    };
    // List every correlation when the problem is small enough (the pairs grow with the square
    // of the pose count): the report's heatmap then shows the full intrinsic matrix;
    // calibration.json keeps those above --correlation-threshold either way.
    let full_correlations = input.images.len() <= FULL_CORRELATION_MAX_IMAGES;
    if full_correlations {
        input.options.correlation_threshold = -1.0;
    }
    for s in &stats.skipped {
        eprintln!("boresight: skipping image {}: {}", s.image, s.reason);
    }
    let progress = super::ui::AdjustmentProgress::new("camera calibration bundle", quiet || a.json);
    input.options.solver.observer = progress.observer();
    let output = calibrate(&input).with_context(|| {
        format!(
            "calibrating from {} with {target}",
            a.observations.display()
        )
    })?;
    progress.finish();
    let summary = calibration_summary(&input, &output, &stats, a.correlation_threshold);
    let title = format!(
        "Camera calibration ({}), {}",
        summary.model,
        a.observations.display()
    );
    let mut report = report_data(&title, &input, &output, &stats);
    if !full_correlations {
        report.summary.items.push(SummaryItem {
            name: "Correlation heatmap".into(),
            value: format!(
                "only |rho| > {} shown (more than {FULL_CORRELATION_MAX_IMAGES} images)",
                a.correlation_threshold
            ),
        });
    }

    let mut files: Vec<(PathBuf, Vec<u8>)> = Vec::new();
    let mut skipped_formats = Vec::new();
    if a.export.is_empty() {
        for (name, format) in CAMERA_FILES {
            match write_camera(&output.camera, format, &WriteOptions::default()) {
                Ok(w) => files.push((a.out.join(name), w.text.into_bytes())),
                Err(e) => skipped_formats.push(format!("{name} ({format}): {e}")),
            }
        }
    } else {
        let opts = WriteOptions {
            allow_lossy: a.allow_lossy,
        };
        let mut seen = Vec::new();
        for &format in &a.export {
            if seen.contains(&format) {
                continue;
            }
            seen.push(format);
            let name = camera_file_name(format);
            let w = write_camera(&output.camera, format, &opts)
                .with_context(|| format!("--export {format}: cannot write {name}"))?;
            for l in &w.lost {
                eprintln!("boresight: warning: {name}: dropped {l}");
            }
            files.push((a.out.join(name), w.text.into_bytes()));
        }
    }
    let mut cal = serde_json::to_string_pretty(&summary)?;
    cal.push('\n');
    files.push((a.out.join("calibration.json"), cal.into_bytes()));
    let mut rep = serde_json::to_string_pretty(&report)?;
    rep.push('\n');
    files.push((a.out.join("report.json"), rep.into_bytes()));
    if !a.force {
        refuse_existing(&files, &[a.out.join("report.html")])?;
    }
    let report_files = write_report(&a.out, &report, &ReportOptions::default(), a.force)
        .with_context(|| format!("writing the report into {}", a.out.display()))?;
    for (p, bytes) in &files {
        write_atomic(p, bytes, a.force)?;
    }
    for s in &skipped_formats {
        eprintln!("boresight: camera format skipped: {s}");
    }
    let converged = output.summary.converged();
    if a.json {
        print!("{}", serde_json::to_string_pretty(&summary)? + "\n");
    } else if !quiet {
        println!(
            "{}: {} images, {} observations, rms_reprojection_px {:.4}, sigma0 {:.3}, {}",
            summary.model,
            stats.images_used,
            stats.observations_used,
            summary.rms_reprojection_px,
            summary.sigma0,
            if converged {
                "converged"
            } else {
                "NOT converged"
            }
        );
        for p in &summary.intrinsics {
            match p.sigma {
                Some(s) => println!("  {:>6} = {:.6} ± {:.6} {}", p.name, p.value, s, p.unit),
                None => println!("  {:>6} = {:.6} (fixed) {}", p.name, p.value, p.unit),
            }
        }
        for u in &summary.projection_uncertainty {
            let f = |v: Option<f64>| v.map_or_else(|| "n/a".to_string(), |x| format!("{x:.3}"));
            println!(
                "  projection sigma at {}: centre {} px, max {} px",
                u.distance_m
                    .map_or_else(|| "infinity".to_string(), |d| format!("{d:.2} m")),
                f(u.centre_sigma_px),
                f(u.max_sigma_px)
            );
        }
        if !converged {
            println!("  NOT converged: {}", summary.solver.message);
        }
        let intrinsic = |n: &str| summary.intrinsics.iter().any(|p| p.name == n);
        for c in summary
            .high_correlations
            .iter()
            .filter(|c| intrinsic(&c.a) && intrinsic(&c.b))
        {
            println!("  correlation {} / {}: {:.3}", c.a, c.b, c.rho);
        }
        let n_pose = summary.high_correlations.len()
            - summary
                .high_correlations
                .iter()
                .filter(|c| intrinsic(&c.a) && intrinsic(&c.b))
                .count();
        if n_pose > 0 {
            println!(
                "  {n_pose} intrinsic/pose correlations above the threshold: see calibration.json"
            );
        }
        ui::summary(
            if converged { Tone::Good } else { Tone::Bad },
            &format!(
                "{}, rms_reprojection_px {:.4}, sigma0 {:.3}; {} files in {}",
                if converged {
                    "converged"
                } else {
                    "NOT converged"
                },
                summary.rms_reprojection_px,
                summary.sigma0,
                files.len() + report_files.len(),
                a.out.display()
            ),
        );
    }
    Ok(if converged {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}
