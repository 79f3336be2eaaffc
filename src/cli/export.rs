//! `boresight export RESULT --to opencv|mrcal|metashape|colmap [--out FILE] [--force]`: the
//! camera of a calibration result (`calibration.json` of `calibrate-camera`, or a system
//! calibration result JSON; told apart by content, library:
//! `boresight::calib::export::result_cameras`) written in another tool's format through
//! `boresight::camera::io`.
//!
//! The default output is the name `calibrate-camera` uses for the format (`camera.yml`,
//! `camera.xml`, `camera.cameramodel`, `camera_metashape.xml`, `cameras.txt`,
//! `camera.json`) in the current directory. A conversion that would drop non-zero parameters
//! is refused unless `--allow-lossy` (as `camera convert`); an existing output is never
//! replaced without `--force`. Exit codes: 0 written, 2 errors.
use anyhow::Context;
use boresight::calib::export::result_cameras;
use boresight::camera::io::{write_camera_file, CameraFile, CameraFormat, WriteOptions};
use boresight::io_util::write_text_atomic;
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `boresight export`.
#[derive(clap::Args, Debug)]
#[command(after_help = "Examples:
  boresight export out/calibration.json --to mrcal                  # camera.cameramodel
  boresight export out/result.json --to metashape --out cam.xml
  boresight export rig/result.json --to colmap --camera-id left --allow-lossy --json")]
pub struct ExportArgs {
    /// The calibration result: calibration.json (calibrate-camera) or a system calibration
    /// result JSON (one camera or a rig).
    pub result: PathBuf,
    /// Output format: opencv (YAML), opencv-xml, mrcal, metashape, colmap, json.
    #[arg(long, value_name = "FORMAT")]
    pub to: CameraFormat,
    /// Output file (default: camera.yml, camera.cameramodel, camera_metashape.xml,
    /// cameras.txt, … by format, in the current directory).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// For a rig: the camera id to export.
    #[arg(long)]
    pub camera_id: Option<String>,
    /// Write even when the format cannot hold every non-zero parameter (the dropped terms
    /// are named on stderr).
    #[arg(long)]
    pub allow_lossy: bool,
    /// Overwrite the output if it exists.
    #[arg(long)]
    pub force: bool,
    /// Print what was written as JSON (`result`, `kind`, `camera_id`, `output`, `format`,
    /// `lost`).
    #[arg(long)]
    pub json: bool,
}

/// Runs `boresight export`.
pub fn run(a: ExportArgs, quiet: bool) -> anyhow::Result<ExitCode> {
    let text = std::fs::read_to_string(&a.result)
        .with_context(|| format!("cannot read {}", a.result.display()))?;
    let file = a.result.display().to_string();
    let result = result_cameras(&text, &file)?;
    let ids = || {
        result
            .cameras
            .iter()
            .map(|c| c.camera_id.clone().unwrap_or_else(|| "(none)".into()))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let chosen = match &a.camera_id {
        Some(id) => result
            .cameras
            .iter()
            .find(|c| c.camera_id.as_deref() == Some(id.as_str()))
            .with_context(|| format!("{file}: no camera with id {id:?}; ids: {}", ids()))?,
        None if result.cameras.len() == 1 => &result.cameras[0],
        None => anyhow::bail!(
            "{file}: the rig has {} cameras; choose one with --camera-id ({})",
            result.cameras.len(),
            ids()
        ),
    };
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(super::calibrate::camera_file_name(a.to)));
    let written = write_camera_file(
        &CameraFile::new(chosen.camera.clone()),
        a.to,
        &WriteOptions {
            allow_lossy: a.allow_lossy,
        },
    )
    .with_context(|| format!("cannot export {file} as {}", a.to))?;
    for l in &written.lost {
        eprintln!("boresight: warning: {}: dropped {l}", out.display());
    }
    write_text_atomic(&out, &written.text, a.force)?;
    if a.json {
        let v = serde_json::json!({
            "result": file,
            "kind": format!("{:?}", result.kind),
            "camera_id": chosen.camera_id,
            "output": out.display().to_string(),
            "format": a.to.to_string(),
            "lost": written.lost,
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else if !quiet {
        println!(
            "{} ({:?}) -> {} ({})",
            file,
            result.kind,
            out.display(),
            a.to
        );
    }
    Ok(ExitCode::SUCCESS)
}
