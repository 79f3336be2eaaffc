//! `boresight detect IMAGES... --out OUT.json`: coded targets and chessboard corners in image
//! files, written in the detection output contract (library: `boresight::detect::batch`);
//! with `--cage` the uncoded dots are labelled from the cage (`boresight::detect::label`),
//! with `--marks --poses` ground marks are measured (`boresight::detect::ground`).
//!
//! Exit codes: 0 when every image was processed, 1 when some image failed (its entry carries
//! an `"error"`, and stderr names the file), 2 on usage errors and when the output cannot be
//! written. An image that cannot be labelled (too few coded targets, a camera that does not
//! fit) or has no pose is not a failure: its `labelling.error` / `ground_marks.error` says
//! why, and stderr warns.
use super::ui::{self, Tone, Verbosity};
use anyhow::Context;
use boresight::cage::{read_cage, Cage};
use boresight::camera::io::{read_camera, ReadOptions};
use boresight::camera::Camera;
use boresight::detect::batch::{
    detect_image_file_any, merge_outputs, sorted_paths, BatchOptions, Channel, DetectionOutput,
    ImageDetections, Shard, UncodedCentre,
};
use boresight::detect::ground::{
    locate_ground_marks, marks_from_cage, read_poses, GroundMark, GroundMarkOptions,
    GroundMarkReport, MarkPose,
};
use boresight::detect::label::{label_uncoded, pinhole_from_exif, LabelOptions, LabelReport};
use boresight::detect::overlay::write_overlay;
use boresight::detect::plain_ecc::{correct_plain_dot_eccentricity, PlainEccentricityOptions};
use boresight::detect::{ChessboardOptions, CodeBook, DetectOptions, DetectionKind};
use boresight::detect::{DetectionResult, GrayImage, GrayImageAny, Pixel};
use boresight::io_util::write_text_atomic;
use boresight::targets::Family;
use rayon::prelude::*;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Evaluates `$body` with `$g` bound to the [`GrayImage`] inside a [`GrayImageAny`] (the
/// generic detection functions are monomorphised per sample type).
macro_rules! with_gray {
    ($gray:expr, $g:ident => $body:expr) => {
        match $gray {
            GrayImageAny::U8($g) => $body,
            GrayImageAny::U16($g) => $body,
            GrayImageAny::F32($g) => $body,
        }
    };
}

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
    /// What to measure in colour images: luma (JPEG: the file's Y; PNG/TIFF: Rec. 709), red,
    /// green, blue, or mean (R+G+B)/3. Grey files are measured as they are. Green is
    /// PhotoModeler's default and avoids mixing the channels' chromatic aberration.
    #[arg(long, default_value = "luma", value_parser = parse_channel)]
    pub channel: Channel,
    /// Centre of the uncoded dots: edge (default), the centre of the ellipse fitted to the
    /// dot's edge; or centroid, the background-subtracted grey-value centroid inside that
    /// ellipse grown by 2 px (background: the median of a ring 6-10 px beyond it), as
    /// PhotoModeler marks circular targets. Centroid is for reproducing PhotoModeler-like
    /// marks; it is the less accurate one (noisier, pulled by an uneven background; sigma_px
    /// stays the edge fit's) and excludes --plain-dot-correction. Dots near the image border
    /// keep the edge centre. Coded targets are not affected. Recorded per image as
    /// "uncoded_centre" (and "uncoded_centroids": how many dots got the centroid).
    #[arg(long, default_value = "edge", value_parser = parse_uncoded_centre)]
    pub uncoded_centre: UncodedCentre,
    /// Labelling and ground-mark options.
    #[command(flatten)]
    pub extra: Box<LabelMarkArgs>,
}

/// `boresight detect` options for labelling (`--cage`) and ground marks (`--marks`).
#[derive(clap::Args, Debug)]
pub struct LabelMarkArgs {
    /// Label the uncoded dots from this cage file (calib-cages/*.toml format): each image is
    /// resected from its coded targets and the cage's uncoded targets are projected. Needs
    /// --camera or --sensor-size-mm.
    #[arg(long, value_name = "FILE")]
    pub cage: Option<PathBuf>,
    /// Approximate camera (any format `boresight camera show` reads), for --cage, --marks and
    /// --plain-dot-correction.
    #[arg(long, value_name = "FILE")]
    pub camera: Option<PathBuf>,
    /// Sensor size WxH in mm: with --cage or --plain-dot-correction and no --camera, a pinhole
    /// camera from each image's EXIF focal length.
    #[arg(long, value_name = "WxH", value_parser = parse_sensor)]
    pub sensor_size_mm: Option<(f64, f64)>,
    /// Matching tolerance for labelling, px (default: the predicted dot radius, at least 5x
    /// the resection RMS and 1 px).
    #[arg(long)]
    pub label_tolerance_px: Option<f64>,
    /// Hold the camera's focal length in the resection (default: refine a focal scale).
    #[arg(long)]
    pub fixed_focal: bool,
    /// Measure the ground marks of this control file (cage format, map frame) in aerial
    /// images. Needs --poses and --camera. Coded targets are then only detected with
    /// --family.
    #[arg(long, value_name = "FILE")]
    pub marks: Option<PathBuf>,
    /// Approximate exterior orientations for --marks: JSON
    /// {"images": [{"name", "cam_from_world": {"rotation", "translation"}, "sigma_position_m"?,
    /// "sigma_angle_deg"?}]} (a simulator truth.json works), matched by image file name.
    #[arg(long, value_name = "FILE")]
    pub poses: Option<PathBuf>,
    /// Shape of the ground marks: circle (radius = the file's dot_radius_m) or cross (half
    /// length = dot_radius_m).
    #[arg(long, default_value = "circle", value_parser = ["circle", "cross"])]
    pub mark_shape: String,
    /// Cross bar half width over half length.
    #[arg(long, default_value_t = 0.25)]
    pub cross_width_ratio: f64,
    /// Search radius around each predicted mark, px (default: 5 sigma of the pose).
    #[arg(long)]
    pub search_radius_px: Option<f64>,
    /// Correct the perspective (eccentricity) bias of the uncoded dots' centres from their
    /// ellipses and their neighbours (coded targets are always corrected from their ring).
    /// Needs an approximate camera: --camera FILE, or --sensor-size-mm WxH with each image's
    /// EXIF focal length.
    #[arg(long)]
    pub plain_dot_correction: bool,
}

/// Plain-dot eccentricity correction of a run (`--plain-dot-correction`): the approximate
/// camera of each image, from `--camera` or from the EXIF focal length and `--sensor-size-mm`.
struct PlainDotCorrection {
    camera: Option<Camera>,
    sensor_mm: Option<(f64, f64)>,
}

impl PlainDotCorrection {
    /// Corrects the uncoded dots of one image (OpenCV pixel convention, as the detections);
    /// `Err` says why the image was left uncorrected (no or mismatched camera).
    fn apply(
        &self,
        out: &ImageDetections,
        res: &mut DetectionResult,
    ) -> Result<boresight::detect::plain_ecc::PlainEccentricityReport, String> {
        let (Some(w), Some(h)) = (out.width, out.height) else {
            return Err("image size unknown".into());
        };
        let lens = match (&self.camera, self.sensor_mm) {
            (Some(c), _) if (c.width_px, c.height_px) != (w, h) => {
                return Err(format!(
                    "camera is {}x{} px but the image is {w}x{h} px",
                    c.width_px, c.height_px
                ))
            }
            (Some(c), _) => c.lens.clone(),
            (None, Some(s)) => {
                pinhole_from_exif(out.exif.focal_length_mm, s, w, h).map_err(|e| e.to_string())?
            }
            (None, None) => return Err("no camera".into()),
        };
        Ok(correct_plain_dot_eccentricity(
            &mut res.targets,
            &lens,
            &PlainEccentricityOptions::default(),
        ))
    }
}

fn parse_sensor(s: &str) -> Result<(f64, f64), String> {
    let bad = || format!("{s:?}: expected WxH in mm, e.g. 36x24");
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(bad)?;
    let w: f64 = w.trim().parse().map_err(|_| bad())?;
    let h: f64 = h.trim().parse().map_err(|_| bad())?;
    if !(w > 0.0 && h > 0.0 && w.is_finite() && h.is_finite()) {
        return Err(bad());
    }
    Ok((w, h))
}

/// Labelling set-up of a run (`--cage`).
struct Labelling {
    cage: Cage,
    camera: Option<Camera>,
    sensor_mm: Option<(f64, f64)>,
    options: LabelOptions,
}

impl Labelling {
    fn apply(&self, out: &mut ImageDetections, res: &mut DetectionResult) {
        let (Some(w), Some(h)) = (out.width, out.height) else {
            return;
        };
        let lens = match (&self.camera, self.sensor_mm) {
            (Some(c), _) if (c.width_px, c.height_px) != (w, h) => Err(format!(
                "camera is {}x{} px but the image is {w}x{h} px",
                c.width_px, c.height_px
            )),
            (Some(c), _) => Ok(c.lens.clone()),
            (None, Some(s)) => {
                pinhole_from_exif(out.exif.focal_length_mm, s, w, h).map_err(|e| e.to_string())
            }
            (None, None) => Err("no camera".into()),
        };
        let report = lens.and_then(|lens| {
            label_uncoded(&mut res.targets, &self.cage, &lens, w, h, &self.options)
                .map_err(|e| e.to_string())
        });
        out.labelling = Some(report.unwrap_or_else(|e| LabelReport {
            cage: self.cage.name.clone(),
            error: Some(e),
            ..LabelReport::default()
        }));
    }
}

/// Ground-mark set-up of a run (`--marks`).
struct Marks {
    marks: Vec<GroundMark>,
    poses: Vec<(String, MarkPose)>,
    camera: Camera,
    options: GroundMarkOptions,
}

impl Marks {
    fn apply<P: Pixel>(
        &self,
        path: &Path,
        gray: &GrayImage<P>,
        out: &mut ImageDetections,
        res: &mut DetectionResult,
    ) {
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let fail = |e: String| GroundMarkReport {
            error: Some(e),
            ..GroundMarkReport::default()
        };
        let (w, h) = (gray.width() as u32, gray.height() as u32);
        let report = if (self.camera.width_px, self.camera.height_px) != (w, h) {
            fail(format!(
                "camera is {}x{} px but the image is {w}x{h} px",
                self.camera.width_px, self.camera.height_px
            ))
        } else {
            let pose = self
                .poses
                .iter()
                .find(|(n, _)| *n == out.path)
                .or_else(|| self.poses.iter().find(|(n, _)| *n == name));
            match pose {
                None => fail(format!("no pose for {name} in the pose file")),
                Some((_, pose)) => {
                    match locate_ground_marks(
                        gray,
                        &self.camera.lens,
                        pose,
                        &self.marks,
                        &self.options,
                    ) {
                        Ok(m) => {
                            let (found, report) = GroundMarkReport::from_measurements(m);
                            res.targets.extend(found);
                            report
                        }
                        Err(e) => fail(e.to_string()),
                    }
                }
            }
        };
        out.ground_marks = Some(report);
    }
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

fn parse_channel(s: &str) -> Result<Channel, String> {
    s.parse()
        .map_err(|e: boresight::detect::batch::BatchError| e.to_string())
}

fn parse_uncoded_centre(s: &str) -> Result<UncodedCentre, String> {
    s.parse()
        .map_err(|e: boresight::detect::batch::BatchError| e.to_string())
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
    let x = &*a.extra;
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

    let family = match (&a.family, a.chessboard, &x.marks) {
        (Some(f), _, _) => Some(Family::from_name(f)?),
        (None, Some(_), _) | (None, None, Some(_)) => None,
        (None, None, None) => Some(Family::from_name("metashape12")?),
    };
    let camera = match &x.camera {
        Some(p) => Some(read_camera(p, &ReadOptions::default())?.camera),
        None => None,
    };
    let labelling = match &x.cage {
        None => None,
        Some(p) => {
            if family.is_none() {
                anyhow::bail!("--cage needs coded targets: give --family");
            }
            if camera.is_none() && x.sensor_size_mm.is_none() {
                anyhow::bail!("--cage needs --camera FILE or --sensor-size-mm WxH");
            }
            let options = LabelOptions {
                tolerance_px: x.label_tolerance_px,
                refine_focal: !x.fixed_focal,
                ..LabelOptions::default()
            };
            options.validate()?;
            Some(Labelling {
                cage: read_cage(p)?,
                camera: camera.clone(),
                sensor_mm: x.sensor_size_mm,
                options,
            })
        }
    };
    let marks = match &x.marks {
        None => None,
        Some(p) => {
            let (Some(poses), Some(camera)) = (&x.poses, &camera) else {
                anyhow::bail!("--marks needs --poses FILE and --camera FILE");
            };
            let cross = (x.mark_shape == "cross").then_some(x.cross_width_ratio);
            if !(x.cross_width_ratio > 0.0 && x.cross_width_ratio < 1.0) {
                anyhow::bail!("--cross-width-ratio must be between 0 and 1");
            }
            let options = GroundMarkOptions {
                search_radius_px: x.search_radius_px,
                ..GroundMarkOptions::default()
            };
            options.validate()?;
            Some(Marks {
                marks: marks_from_cage(&read_cage(p)?, cross),
                poses: read_poses(poses)?,
                camera: camera.clone(),
                options,
            })
        }
    };
    let plain_dots = if x.plain_dot_correction {
        if family.is_none() {
            anyhow::bail!("--plain-dot-correction needs dot detection: give --family");
        }
        if camera.is_none() && x.sensor_size_mm.is_none() {
            anyhow::bail!(
                "--plain-dot-correction needs an approximate camera: --camera FILE or \
                 --sensor-size-mm WxH (with the images' EXIF focal length)"
            );
        }
        Some(PlainDotCorrection {
            camera: camera.clone(),
            sensor_mm: x.sensor_size_mm,
        })
    } else {
        None
    };
    if a.uncoded_centre == UncodedCentre::Centroid {
        if family.is_none() {
            anyhow::bail!("--uncoded-centre centroid needs dot detection: give --family");
        }
        if x.plain_dot_correction {
            anyhow::bail!(
                "--uncoded-centre centroid and --plain-dot-correction exclude each other: the \
                 centroid replaces the corrected centre"
            );
        }
    }
    if x.poses.is_some() && x.marks.is_none() {
        anyhow::bail!("--poses is only used with --marks");
    }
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
        channel: a.channel,
        uncoded_centre: a.uncoded_centre,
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
                // The callbacks see the image in its decoded sample type (no `f32` copy).
                let post =
                    |gray: &GrayImageAny, out: &mut ImageDetections, res: &mut DetectionResult| {
                        if let Some(c) = &plain_dots {
                            match c.apply(out, res) {
                                Ok(r) => {
                                    out.plain_dot_corrected = Some(r.corrected);
                                    if ui.verbose > 0 {
                                        bar.suspend(|| {
                                            eprintln!(
                                                "  {}: plain-dot correction: {} corrected, {} unchanged",
                                                out.path, r.corrected, r.unchanged
                                            )
                                        });
                                    }
                                }
                                Err(e) => bar.suspend(|| {
                                    eprintln!(
                                        "boresight: warning: {}: plain dots not corrected: {e}",
                                        out.path
                                    )
                                }),
                            }
                        }
                        if let Some(l) = &labelling {
                            l.apply(out, res);
                        }
                        if let Some(m) = &marks {
                            with_gray!(gray, g => m.apply(p, g, out, res));
                        }
                    };
                let r = detect_image_file_any(p, &options, post, |gray, res| match &a.overlay {
                    Some(dir) => with_gray!(gray, g => {
                        write_overlay(&overlay_path(dir, p, k), g, res, a.force)
                    }),
                    None => Ok(()),
                });
                if let Some(e) = &r.error {
                    bar.suspend(|| eprintln!("boresight: error: {e}"));
                }
                if let Some(e) = r.labelling.as_ref().and_then(|l| l.error.as_ref()) {
                    bar.suspend(|| eprintln!("boresight: warning: {}: not labelled: {e}", r.path));
                }
                if let Some(e) = r.ground_marks.as_ref().and_then(|l| l.error.as_ref()) {
                    bar.suspend(|| {
                        eprintln!("boresight: warning: {}: no ground marks: {e}", r.path)
                    });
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
