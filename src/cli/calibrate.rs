//! `boresight calibrate-camera --observations OBS.json --cage CAGE.toml --model M --out DIR`:
//! camera self-calibration from detections of a cage (library:
//! `boresight::calib::workflow` and `boresight::calib::calibrate`).
//!
//! Writes into DIR: the camera in every format that holds the model without loss
//! (`camera.yml`, `camera.xml`, `camera.cameramodel`, `camera_metashape.xml`, `cameras.txt`,
//! `camera.json`; formats that cannot hold it are skipped and named on stderr),
//! `calibration.json` (intrinsics with σ, high correlations, RMS, σ0, per-image RMS, solver
//! summary), `report.json` and the rendered report (`report.html`, `figures/`, `tables/`).
//! Existing files are never replaced without `--force` (all are checked before any is
//! written).
//!
//! Exit codes: 0 converged, 1 outputs written but the solver did not converge, 2 errors.
use super::ui::{self, Tone};
use anyhow::Context;
use boresight::cage::read_cage;
use boresight::calib::workflow::{
    calibration_summary, input_from_detections, parse_model, report_data,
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
    #[arg(long)]
    pub cage: PathBuf,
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
    let cage = read_cage(&a.cage)?;
    let options = CalibrationOptions {
        fixed_params: a.fix.iter().map(|s| s.trim().to_string()).collect(),
        correlation_threshold: a.correlation_threshold,
        ..CalibrationOptions::default()
    };
    let (mut input, stats) =
        input_from_detections(&detections, &a.observations, &cage, model, options)?;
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
    let output = calibrate(&input).with_context(|| {
        format!(
            "calibrating from {} with {}",
            a.observations.display(),
            a.cage.display()
        )
    })?;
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
    for (name, format) in CAMERA_FILES {
        match write_camera(&output.camera, format, &WriteOptions::default()) {
            Ok(w) => files.push((a.out.join(name), w.text.into_bytes())),
            Err(e) => skipped_formats.push(format!("{name} ({format}): {e}")),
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
