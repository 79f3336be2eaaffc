//! `boresight simulate terrestrial|airborne --out DIR`: a simulated calibration dataset
//! (images, POS, cage, true camera, truth.json), see [`boresight::sim`].

use std::path::PathBuf;
use std::process::ExitCode;

use super::ui::{self, Tone, Verbosity};
use anyhow::Context;
use boresight::camera::{AnyLens, Camera, OpenCv};
use boresight::sim::dataset::camera_files;
use boresight::sim::{
    build_scenario, write_dataset, Hazards, ImageFormat, ScenarioConfig, WriteOptions,
};

/// Which experiment.
#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum Kind {
    /// The van test with the calibration cage (33 convergent images at ~4 m).
    Terrestrial,
    /// The calibration flight: two days, two heights, crossing strips over 60 ground marks.
    Airborne,
}

/// Arguments of `boresight simulate`.
#[derive(clap::Args, Debug)]
#[command(after_help = "Examples:
  boresight simulate terrestrial --out sim
  boresight simulate terrestrial --images 6 --size 1500x1000 --occlusions 3 --distractors --out sim
  boresight simulate airborne --no-render --out flight
  boresight simulate terrestrial --camera my_camera.yml --bits 16 --tiff --out sim16

Writes images/ (PNG with EXIF time, or TIFF), pos/ (SBET, SMRMSG, CSV, events), cage.toml,
the true camera (camera.yml, camera.cameramodel, camera.json) and truth.json (every target's
true image position, pose and hazard). --json prints {\"kind\", \"out\", \"exposures\",
\"images\", \"files\"} to stdout.")]
pub struct SimulateArgs {
    /// The experiment to simulate.
    pub kind: Kind,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Random seed (POS errors, image noise, hazards).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Overwrite existing files.
    #[arg(long)]
    pub force: bool,
    /// Keep at most N exposures (spread evenly).
    #[arg(long, value_name = "N")]
    pub images: Option<usize>,
    /// Image size WxH (the true lens is scaled from the 3000x2000 camera).
    #[arg(long, default_value = "3000x2000", value_parser = parse_size)]
    pub size: (u32, u32),
    /// The true camera (any file `boresight camera show` reads); default: an OpenCV-5 lens
    /// with fx = 2333 px at 3000x2000 and realistic distortion. Must match --size.
    #[arg(long)]
    pub camera: Option<PathBuf>,
    /// Do not render images (POS, cage, camera and truth only).
    #[arg(long)]
    pub no_render: bool,
    /// Bits per sample: 8 or 16.
    #[arg(long, default_value_t = 8, value_parser = clap::value_parser!(u8).range(8..=16))]
    pub bits: u8,
    /// Write TIFF instead of PNG (TIFF carries no EXIF; the times are in pos/events.csv).
    #[arg(long)]
    pub tiff: bool,
    /// Write the true trajectory as POS (no POS errors).
    #[arg(long)]
    pub no_pos_noise: bool,
    /// No image noise, PSF, vignetting or illumination gradient.
    #[arg(long)]
    pub ideal: bool,
    /// Hazard: N occluding plates in front of random targets.
    #[arg(long, default_value_t = 0, value_name = "N")]
    pub occlusions: usize,
    /// Hazard: distractors (plain circles, invalid codes, another family, no centre dot,
    /// a misprinted sector, checkerboards, printed text).
    #[arg(long)]
    pub distractors: bool,
    /// Hazard: aim every other terrestrial exposure off the cage so targets are cut by the
    /// image border.
    #[arg(long)]
    pub border_cuts: bool,
    /// Hazard: low contrast.
    #[arg(long)]
    pub low_contrast: bool,
    /// Hazard: motion blur of this length, px.
    #[arg(long, default_value_t = 0.0, value_name = "PX")]
    pub motion_blur: f64,
    /// Print a JSON summary (exposures, images, files written) to stdout.
    #[arg(long)]
    pub json: bool,
}

fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("expected WxH, e.g. 3000x2000, got {s:?}"))?;
    let p = |v: &str| v.trim().parse::<u32>().ok().filter(|&n| n > 0);
    match (p(w), p(h)) {
        (Some(w), Some(h)) => Ok((w, h)),
        _ => Err(format!("expected WxH with positive integers, got {s:?}")),
    }
}

/// The default true camera at `w × h`.
pub(crate) fn default_camera(w: u32, h: u32) -> anyhow::Result<Camera> {
    let s = f64::from(w) / 3000.0;
    let lens = OpenCv::new(
        2333.3 * s,
        2333.3 * s,
        (f64::from(w) - 1.0) / 2.0 + 3.2 * s,
        (f64::from(h) - 1.0) / 2.0 - 2.1 * s,
        vec![-0.08, 0.05, 1e-4, -5e-5, -0.01],
    )?;
    Ok(Camera {
        lens: AnyLens::OpenCv(lens),
        width_px: w,
        height_px: h,
    })
}

/// Runs `boresight simulate`.
pub fn run(a: SimulateArgs, ui: Verbosity) -> anyhow::Result<ExitCode> {
    let quiet = ui.quiet || a.json;
    let (w, h) = a.size;
    let camera = match &a.camera {
        Some(p) => {
            let c = boresight::camera::io::read_camera(p, &Default::default())?.camera;
            if (c.width_px, c.height_px) != (w, h) && a.size != (3000, 2000) {
                anyhow::bail!(
                    "{} is {}x{} but --size is {w}x{h}",
                    p.display(),
                    c.width_px,
                    c.height_px
                );
            }
            c
        }
        None => default_camera(w, h)?,
    };
    let (w, h) = (camera.width_px, camera.height_px);
    let lens = camera.lens.clone();
    let mut cfg = match a.kind {
        Kind::Terrestrial => ScenarioConfig::terrestrial(lens, w, h),
        Kind::Airborne => ScenarioConfig::airborne(lens, w, h),
    };
    cfg.seed = a.seed;
    cfg.max_images = a.images;
    cfg.noise.enabled = !a.no_pos_noise;
    if a.ideal {
        cfg.render = boresight::sim::RenderOptions {
            background: cfg.render.background,
            ..boresight::sim::RenderOptions::ideal()
        };
    }
    if a.bits != 8 && a.bits != 16 {
        anyhow::bail!("--bits must be 8 or 16, got {}", a.bits);
    }
    cfg.render.bit_depth = a.bits;
    cfg.hazards = Hazards {
        occlusions: a.occlusions,
        distractors: a.distractors,
        border_cuts: a.border_cuts,
        low_contrast: a.low_contrast,
        motion_blur_px: a.motion_blur,
        motion_direction_rad: 0.3,
    };
    let scenario = build_scenario(cfg)?;
    let opts = WriteOptions {
        render: !a.no_render,
        force: a.force,
        format: if a.tiff {
            ImageFormat::Tiff
        } else {
            ImageFormat::Png
        },
        extra_files: camera_files(&camera),
    };
    let bar = if quiet || a.no_render {
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::new(scenario.exposures.len() as u64)
    };
    let summary = write_dataset(&scenario, &a.out, &opts, |i, _| bar.set_position(i as u64))
        .with_context(|| format!("writing the dataset to {}", a.out.display()))?;
    bar.finish_and_clear();
    let kind = match a.kind {
        Kind::Terrestrial => "terrestrial",
        Kind::Airborne => "airborne",
    };
    if a.json {
        let v = serde_json::json!({
            "kind": kind,
            "out": a.out.display().to_string(),
            "exposures": scenario.exposures.len(),
            "images": summary.images,
            "files": summary.files.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else if !quiet {
        if ui.verbose > 0 {
            for f in &summary.files {
                println!("  {}", f.display());
            }
        }
        ui::summary(
            Tone::Good,
            &format!(
                "{kind}: {} exposures, {} images, {} files in {}",
                scenario.exposures.len(),
                summary.images,
                summary.files.len(),
                a.out.display()
            ),
        );
    }
    Ok(ExitCode::SUCCESS)
}
