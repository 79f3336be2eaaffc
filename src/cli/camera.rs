//! `boresight camera …`: show, convert, project and unproject with camera files.
//!
//! A thin layer over [`boresight::camera::io`] and [`boresight::camera::LensModel`]. Pixels
//! are in the OpenCV convention (centre of the top-left pixel at (0, 0)) on stdin and stdout,
//! whatever the file's own convention; points are in the camera frame (x right, y down,
//! z forward).

use anyhow::{bail, Context};
use boresight::camera::io::{
    read_camera_as, write_camera_file, CameraFile, CameraFormat, ReadOptions, WriteOptions,
};
use boresight::camera::{AnyLens, LensModel, ParamUnit};
use boresight::io_util::write_text_atomic;
use nalgebra::{Point2, Vector3};
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

const FORMATS: &str = "opencv-yaml, opencv-xml, mrcal, metashape, colmap, json";

/// Camera subcommands.
#[derive(clap::Subcommand, Debug)]
pub enum CameraCommand {
    /// Show a camera file: model, parameters, image size, field of view, valid region.
    #[command(after_help = "Examples:
  boresight camera show cam.yml
  boresight camera show cameras.txt --id 2 --json
  boresight camera show calib.xml --allow-lossy      # Metashape file with B2 skew")]
    Show(ShowArgs),
    /// Convert a camera file to another format (written atomically; never overwrites
    /// without --force; refuses to drop non-zero parameters without --allow-lossy).
    #[command(after_help = "Examples:
  boresight camera convert opencv8-0.cameramodel cam.yml
  boresight camera convert cam.yml cameras.txt                # COLMAP (pixel origin shifted by 0.5)
  boresight camera convert cam.yml calib.xml --to metashape
  boresight camera convert cam.yml cam.txt --to colmap --allow-lossy --force
  boresight camera convert cam.yml cam.cameramodel --json    # report what was written

Formats: opencv-yaml (.yml/.yaml, also ROS camera_info), opencv-xml (.xml), mrcal
(.cameramodel), metashape (XML), colmap (cameras.txt), json (.json, boresight's own,
lossless for every model).")]
    Convert(ConvertArgs),
    /// Project camera-frame points read from stdin (`x y z` per line) to pixels (`u v`).
    #[command(after_help = "Examples:
  echo '0.1 -0.2 1.5' | boresight camera project cam.yml
  boresight camera project cameras.txt --id 1 < points.txt > pixels.txt

One output line per input line; blank and `#` lines are copied through. Pixels in the
OpenCV convention (centre of the top-left pixel at (0, 0)), printed as the shortest text
that reads back to the same double (or with --exp as {:.17e}).")]
    Project(ProjectArgs),
    /// Unproject pixels read from stdin (`u v` per line) to normalised rays (`x y 1`).
    #[command(after_help = "Examples:
  echo '320 240' | boresight camera unproject cam.yml
  boresight camera unproject opencv8-0.cameramodel < pixels.txt

One output line per input line: the ray (x/z, y/z, 1) in the camera frame (x right,
y down, z forward), converged to 1e-12 in normalised coordinates.")]
    Unproject(ProjectArgs),
}

/// Which camera to read.
#[derive(clap::Args, Debug)]
pub struct InputArgs {
    /// The camera file.
    pub file: PathBuf,
    /// Format of the file (default: detected from content, then extension).
    #[arg(long, value_name = "FORMAT")]
    pub from: Option<CameraFormat>,
    /// Camera id, for files with several cameras (COLMAP).
    #[arg(long)]
    pub id: Option<u32>,
    /// Accept a file whose model boresight cannot hold exactly (e.g. Metashape B2 skew);
    /// the dropped terms are reported on stderr.
    #[arg(long)]
    pub allow_lossy: bool,
}

/// `camera show`.
#[derive(clap::Args, Debug)]
pub struct ShowArgs {
    #[command(flatten)]
    input: InputArgs,
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
}

/// `camera convert`.
#[derive(clap::Args, Debug)]
pub struct ConvertArgs {
    #[command(flatten)]
    input: InputArgs,
    /// The file to write.
    output: PathBuf,
    /// Output format (default: from the output's extension).
    #[arg(long, value_name = "FORMAT")]
    to: Option<CameraFormat>,
    /// Overwrite the output if it exists.
    #[arg(long)]
    force: bool,
    /// Print what was written as JSON (`input`, `output`, `format`, `model`, `lost`).
    #[arg(long)]
    json: bool,
}

/// `camera project` / `camera unproject`.
#[derive(clap::Args, Debug)]
pub struct ProjectArgs {
    #[command(flatten)]
    input: InputArgs,
    /// Print numbers as {:.17e} instead of the shortest round-trip text.
    #[arg(long)]
    exp: bool,
}

/// Runs a camera subcommand.
pub fn run(c: CameraCommand) -> anyhow::Result<ExitCode> {
    match c {
        CameraCommand::Show(a) => show(&a),
        CameraCommand::Convert(a) => convert(&a),
        CameraCommand::Project(a) => stream(&a, true),
        CameraCommand::Unproject(a) => stream(&a, false),
    }
}

fn load(input: &InputArgs) -> anyhow::Result<CameraFile> {
    let opts = ReadOptions {
        allow_lossy: input.allow_lossy,
        camera_id: input.id,
    };
    let file = read_camera_as(&input.file, input.from, &opts)?;
    for l in &file.lost {
        eprintln!("boresight: warning: {}: dropped {l}", input.file.display());
    }
    Ok(file)
}

fn unit_label(u: ParamUnit) -> String {
    match u {
        ParamUnit::Pixel => "px".into(),
        ParamUnit::Millimetre => "mm".into(),
        ParamUnit::Unitless => String::new(),
        ParamUnit::PerMillimetrePower(p) => format!("mm^-{p}"),
        ParamUnit::Radian => "rad".into(),
    }
}

/// Angle in degrees between the rays of two pixels, if both unproject.
fn angle_deg(lens: &AnyLens, a: (f64, f64), b: (f64, f64)) -> Option<f64> {
    let ra = lens.unproject(&Point2::new(a.0, a.1)).ok()?;
    let rb = lens.unproject(&Point2::new(b.0, b.1)).ok()?;
    let va = Vector3::new(ra.x, ra.y, 1.0);
    let vb = Vector3::new(rb.x, rb.y, 1.0);
    Some(va.angle(&vb).to_degrees())
}

fn principal_point(lens: &AnyLens) -> Option<(f64, f64)> {
    match lens {
        AnyLens::Pinhole(p) => Some((p.cx, p.cy)),
        AnyLens::OpenCv(o) => Some((o.cx, o.cy)),
        AnyLens::KannalaBrandt(k) => Some((k.cx, k.cy)),
        AnyLens::BrownFraser(_) => lens
            .project(&Vector3::new(0.0, 0.0, 1.0))
            .ok()
            .map(|q| (q.x, q.y)),
    }
}

#[derive(serde::Serialize)]
struct ParamOut {
    name: &'static str,
    value: f64,
    unit: String,
    description: &'static str,
}

#[derive(serde::Serialize)]
struct Fov {
    horizontal: Option<f64>,
    vertical: Option<f64>,
    diagonal: Option<f64>,
}

#[derive(serde::Serialize)]
struct ShowOut {
    file: String,
    model: &'static str,
    width_px: u32,
    height_px: u32,
    parameters: Vec<ParamOut>,
    /// Field of view between the outer edges of the image, degrees.
    fov_deg: Fov,
    /// `LensModel::monotonic_radius`: normalised radius (tan θ; θ for fisheye) up to which the
    /// distortion is monotonic; `None` = everywhere.
    monotonic_radius: Option<f64>,
    /// The same as an off-axis angle, degrees.
    valid_off_axis_deg: Option<f64>,
    /// The largest off-axis angle of the image corners, degrees.
    corner_off_axis_deg: Option<f64>,
    cam_from_ref_rt: Option<[f64; 6]>,
    id: Option<u32>,
    lost: Vec<String>,
}

fn show(a: &ShowArgs) -> anyhow::Result<ExitCode> {
    let file = load(&a.input)?;
    let cam = &file.camera;
    let lens = &cam.lens;
    let (w, h) = (f64::from(cam.width_px), f64::from(cam.height_px));
    // Outer edges of the image in the OpenCV pixel convention: −0.5 … w − 0.5.
    let (l, r, t, b) = (-0.5, w - 0.5, -0.5, h - 0.5);
    let (cx, cy) = principal_point(lens).unwrap_or((w / 2.0 - 0.5, h / 2.0 - 0.5));
    let fov = Fov {
        horizontal: angle_deg(lens, (l, cy), (r, cy)),
        vertical: angle_deg(lens, (cx, t), (cx, b)),
        diagonal: angle_deg(lens, (l, t), (r, b)),
    };
    let fisheye = matches!(lens, AnyLens::KannalaBrandt(_));
    let mono = lens.monotonic_radius();
    let to_deg = |r: f64| {
        if fisheye {
            r.to_degrees()
        } else {
            r.atan().to_degrees()
        }
    };
    let corner_off_axis_deg = [(l, t), (r, t), (l, b), (r, b)]
        .iter()
        .filter_map(|&(u, v)| lens.unproject(&Point2::new(u, v)).ok())
        .map(|q| q.coords.norm().atan().to_degrees())
        .reduce(f64::max);
    let parameters: Vec<ParamOut> = lens
        .param_specs()
        .iter()
        .zip(lens.params())
        .map(|(s, value)| ParamOut {
            name: s.name,
            value,
            unit: unit_label(s.unit),
            description: s.description,
        })
        .collect();
    let out = ShowOut {
        file: a.input.file.display().to_string(),
        model: lens.model_name(),
        width_px: cam.width_px,
        height_px: cam.height_px,
        parameters,
        fov_deg: fov,
        monotonic_radius: mono,
        valid_off_axis_deg: mono.map(to_deg),
        corner_off_axis_deg,
        cam_from_ref_rt: file.cam_from_ref_rt,
        id: file.id,
        lost: file.lost.clone(),
    };
    let stdout = std::io::stdout();
    let mut o = stdout.lock();
    if a.json {
        let text = serde_json::to_string_pretty(&out)?;
        writeln!(o, "{text}")?;
        return Ok(ExitCode::SUCCESS);
    }
    writeln!(o, "file:   {}", out.file)?;
    if let Some(id) = out.id {
        writeln!(o, "id:     {id}")?;
    }
    writeln!(o, "model:  {}", out.model)?;
    writeln!(o, "image:  {} x {} px", out.width_px, out.height_px)?;
    writeln!(
        o,
        "parameters (pixels: centre of the top-left pixel at (0, 0)):"
    )?;
    for p in &out.parameters {
        writeln!(
            o,
            "  {:<6} {:>24} {:<6} {}",
            p.name,
            format!("{}", p.value),
            p.unit,
            p.description
        )?;
    }
    let d = |x: Option<f64>| {
        x.map_or(
            "n/a (no ray: the edge is 90° or more off axis, or unprojection failed)".into(),
            |v| format!("{v:.3}°"),
        )
    };
    writeln!(
        o,
        "field of view: horizontal {}, vertical {}, diagonal {}",
        d(out.fov_deg.horizontal),
        d(out.fov_deg.vertical),
        d(out.fov_deg.diagonal)
    )?;
    match (out.monotonic_radius, out.valid_off_axis_deg) {
        (Some(r), Some(deg)) => {
            let what = if fisheye { "θ" } else { "r = tan θ" };
            write!(
                o,
                "valid region: distortion monotonic up to {what} = {r:.6} ({deg:.3}° off axis)"
            )?;
            match out.corner_off_axis_deg {
                Some(c) if c > deg => writeln!(o, "; the image corners ({c:.3}°) are OUTSIDE it")?,
                Some(c) => writeln!(o, "; the image corners ({c:.3}°) are inside it")?,
                None => writeln!(o)?,
            }
        }
        _ => writeln!(o, "valid region: distortion monotonic everywhere")?,
    }
    if let Some(rt) = out.cam_from_ref_rt {
        writeln!(o, "rt_cam_ref (Rodrigues rad, then t): {rt:?}")?;
    }
    for l in &out.lost {
        writeln!(o, "dropped on reading: {l}")?;
    }
    Ok(ExitCode::SUCCESS)
}

fn convert(a: &ConvertArgs) -> anyhow::Result<ExitCode> {
    let file = load(&a.input)?;
    let format = match a.to.or_else(|| CameraFormat::from_extension(&a.output)) {
        Some(f) => f,
        None => bail!(
            "cannot tell the output format from {}; choose one with --to ({FORMATS})",
            a.output.display()
        ),
    };
    let written = write_camera_file(
        &file,
        format,
        &WriteOptions {
            allow_lossy: a.input.allow_lossy,
        },
    )
    .with_context(|| format!("cannot write {}", a.output.display()))?;
    for l in &written.lost {
        eprintln!("boresight: warning: {}: dropped {l}", a.output.display());
    }
    write_text_atomic(&a.output, &written.text, a.force)?;
    if a.json {
        let v = serde_json::json!({
            "input": a.input.file.display().to_string(),
            "output": a.output.display().to_string(),
            "format": format.to_string(),
            "model": file.camera.lens.model_name(),
            "lost": written.lost,
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
    }
    Ok(ExitCode::SUCCESS)
}

fn parse_numbers<const N: usize>(
    line: &str,
    source: &Path,
    line_no: usize,
    what: &str,
) -> anyhow::Result<[f64; N]> {
    let tokens: Vec<&str> = line
        .split([' ', '\t', ','])
        .filter(|t| !t.is_empty())
        .collect();
    if tokens.len() != N {
        bail!(
            "{}:{line_no}: expected {what} ({N} numbers), found {} fields: `{}`",
            source.display(),
            tokens.len(),
            line.trim()
        );
    }
    let mut out = [0.0; N];
    for (k, t) in tokens.iter().enumerate() {
        out[k] = t.parse::<f64>().map_err(|_| {
            anyhow::anyhow!(
                "{}:{line_no}: expected {what}, found `{t}` (not a number)",
                source.display()
            )
        })?;
    }
    Ok(out)
}

fn num(x: f64, exp: bool) -> String {
    if exp {
        format!("{x:.17e}")
    } else {
        format!("{x}")
    }
}

fn stream(a: &ProjectArgs, project: bool) -> anyhow::Result<ExitCode> {
    let file = load(&a.input)?;
    let lens = &file.camera.lens;
    let stdin = std::io::stdin();
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    let src = Path::new("<stdin>");
    for (i, line) in stdin.lock().lines().enumerate() {
        let line_no = i + 1;
        let line = line.with_context(|| format!("<stdin>:{line_no}: cannot read"))?;
        let t = line.trim();
        if t.is_empty() || t.starts_with('#') {
            writeln!(out, "{line}")?;
            continue;
        }
        if project {
            let [x, y, z] = parse_numbers::<3>(t, src, line_no, "a point `x y z`")?;
            let q = lens.project(&Vector3::new(x, y, z)).map_err(|e| {
                anyhow::anyhow!("<stdin>:{line_no}: cannot project ({x}, {y}, {z}): {e}")
            })?;
            writeln!(out, "{} {}", num(q.x, a.exp), num(q.y, a.exp))?;
        } else {
            let [u, v] = parse_numbers::<2>(t, src, line_no, "a pixel `u v`")?;
            let r = lens.unproject(&Point2::new(u, v)).map_err(|e| {
                anyhow::anyhow!("<stdin>:{line_no}: cannot unproject ({u}, {v}): {e}")
            })?;
            writeln!(
                out,
                "{} {} {}",
                num(r.x, a.exp),
                num(r.y, a.exp),
                num(1.0, a.exp)
            )?;
        }
    }
    out.flush()?;
    Ok(ExitCode::SUCCESS)
}
