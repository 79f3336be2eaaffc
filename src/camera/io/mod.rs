//! Camera files: read and write OpenCV FileStorage YAML/XML (and ROS `camera_info` YAML),
//! mrcal `.cameramodel`, Agisoft Metashape / PhotoScan calibration XML, COLMAP `cameras.txt`,
//! and boresight's own JSON.
//!
//! Every reader returns a [`Camera`] in the crate's conventions: pixels in the OpenCV
//! convention (the centre of the top-left pixel is (0, 0)), camera frame x right, y down,
//! z forward. Formats with another pixel origin are converted here, at the boundary:
//!
//! | format | pixel origin in the file | conversion on read |
//! | --- | --- | --- |
//! | OpenCV YAML/XML, ROS | centre of the top-left pixel at (0, 0) | none |
//! | mrcal | centre of the top-left pixel at (0, 0) | none |
//! | Metashape | corner of the top-left pixel at (0, 0); `cx`, `cy` offsets from the image centre | `cx = w/2 + cx_ms − 0.5`, `cy = h/2 + cy_ms − 0.5`, `fx = f + B1`, `fy = f`, OpenCV `p1` = Metashape `P2`, `p2` = `P1` |
//! | COLMAP | centre of the top-left pixel at (0.5, 0.5) | `cx = cx_colmap − 0.5`, `cy = cy_colmap − 0.5` |
//!
//! A conversion that would drop a non-zero parameter (OpenCV 8 → COLMAP `OPENCV`, Metashape
//! with `B2` skew → OpenCV, Brown–Fraser → anything but JSON, …) is refused with
//! [`CameraFileError::Lossy`] naming what would be lost, unless `allow_lossy` is set in
//! [`ReadOptions`] / [`WriteOptions`]; the dropped terms are then listed in
//! [`CameraFile::lost`] / [`WrittenCamera::lost`].
//!
//! ```
//! use boresight::camera::io::{read_camera_str, write_camera, CameraFormat, ReadOptions, WriteOptions};
//! let text = "1 PINHOLE 640 480 500 501 320.5 240.5\n";
//! let file = read_camera_str(text, CameraFormat::Colmap, &ReadOptions::default()).unwrap();
//! // COLMAP's principal point (320.5, 240.5) is (320, 240) in the OpenCV convention.
//! let yaml = write_camera(&file.camera, CameraFormat::OpenCvYaml, &WriteOptions::default()).unwrap();
//! let back = read_camera_str(&yaml.text, CameraFormat::OpenCvYaml, &ReadOptions::default()).unwrap();
//! assert_eq!(back.camera, file.camera);
//! ```

mod colmap;
mod metashape;
mod mrcal;
mod opencv;
mod pylit;
mod tree;
mod yaml;

use super::{AnyLens, Camera, KannalaBrandt, OpenCv, Pinhole};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// A camera file format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum CameraFormat {
    /// OpenCV `cv::FileStorage` YAML (`%YAML:1.0`, `!!opencv-matrix`); also reads ROS
    /// `camera_info` YAML. Extension `.yml` / `.yaml`.
    OpenCvYaml,
    /// OpenCV `cv::FileStorage` XML (`<opencv_storage>`, `type_id="opencv-matrix"`).
    OpenCvXml,
    /// mrcal `.cameramodel` (a Python dict literal).
    Mrcal,
    /// Agisoft Metashape / PhotoScan calibration XML (`<calibration>`).
    Metashape,
    /// COLMAP `cameras.txt` (one or more cameras).
    Colmap,
    /// boresight's own JSON: the serde form of [`Camera`] (lossless for every model).
    Json,
}

impl CameraFormat {
    /// Every format, in a fixed order.
    pub const ALL: [CameraFormat; 6] = [
        CameraFormat::OpenCvYaml,
        CameraFormat::OpenCvXml,
        CameraFormat::Mrcal,
        CameraFormat::Metashape,
        CameraFormat::Colmap,
        CameraFormat::Json,
    ];

    /// The name used on the command line (`--to`): `opencv-yaml`, `opencv-xml`, `mrcal`,
    /// `metashape`, `colmap`, `json`.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            CameraFormat::OpenCvYaml => "opencv-yaml",
            CameraFormat::OpenCvXml => "opencv-xml",
            CameraFormat::Mrcal => "mrcal",
            CameraFormat::Metashape => "metashape",
            CameraFormat::Colmap => "colmap",
            CameraFormat::Json => "json",
        }
    }

    /// The format of a name as [`CameraFormat::name`] gives it (also `yaml`, `yml`, `xml`,
    /// `ros`, `cameramodel`, `txt`), case-insensitive.
    #[must_use]
    pub fn from_name(name: &str) -> Option<CameraFormat> {
        match name.to_ascii_lowercase().as_str() {
            "opencv-yaml" | "opencv_yaml" | "yaml" | "yml" | "ros" | "opencv" => {
                Some(CameraFormat::OpenCvYaml)
            }
            "opencv-xml" | "opencv_xml" | "xml" => Some(CameraFormat::OpenCvXml),
            "mrcal" | "cameramodel" => Some(CameraFormat::Mrcal),
            "metashape" | "photoscan" | "agisoft" => Some(CameraFormat::Metashape),
            "colmap" | "txt" => Some(CameraFormat::Colmap),
            "json" => Some(CameraFormat::Json),
            _ => None,
        }
    }

    /// The format suggested by a file name's extension: `.yml`/`.yaml` OpenCV YAML, `.xml`
    /// OpenCV XML (Metashape XML is told apart by content when reading, or chosen with
    /// `--to metashape` when writing), `.cameramodel` mrcal, `.txt` COLMAP, `.json` JSON.
    #[must_use]
    pub fn from_extension(path: &Path) -> Option<CameraFormat> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "yml" | "yaml" => Some(CameraFormat::OpenCvYaml),
            "xml" => Some(CameraFormat::OpenCvXml),
            "cameramodel" => Some(CameraFormat::Mrcal),
            "txt" => Some(CameraFormat::Colmap),
            "json" => Some(CameraFormat::Json),
            _ => None,
        }
    }

    /// The format of a file's content, falling back on the extension of `path` when the
    /// content does not tell.
    #[must_use]
    pub fn detect(path: Option<&Path>, text: &str) -> Option<CameraFormat> {
        detect_content(text).or_else(|| path.and_then(CameraFormat::from_extension))
    }
}

impl std::fmt::Display for CameraFormat {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for CameraFormat {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        CameraFormat::from_name(s).ok_or_else(|| {
            format!(
                "unknown camera format `{s}`; expected one of {}",
                CameraFormat::ALL.map(CameraFormat::name).join(", ")
            )
        })
    }
}

fn detect_content(text: &str) -> Option<CameraFormat> {
    let t = text.trim_start_matches('\u{feff}').trim_start();
    if t.starts_with('<') {
        if t.contains("<opencv_storage") {
            return Some(CameraFormat::OpenCvXml);
        }
        if t.contains("<calibration") {
            return Some(CameraFormat::Metashape);
        }
        return None;
    }
    if t.starts_with("%YAML") {
        return Some(CameraFormat::OpenCvYaml);
    }
    // First line that is neither blank nor a comment.
    let first = t
        .lines()
        .map(str::trim)
        .find(|l| !l.is_empty() && !l.starts_with('#'))?;
    if first.starts_with('{') {
        // JSON keys use double quotes; mrcal's writer uses single quotes, but a hand-written
        // model may use either, so look for mrcal's mandatory key.
        if t.contains("lensmodel") || t.contains("distortion_model") || t.contains("lens_model") {
            return Some(CameraFormat::Mrcal);
        }
        return Some(CameraFormat::Json);
    }
    let mut tokens = first.split_whitespace();
    if let (Some(id), Some(model)) = (tokens.next(), tokens.next()) {
        if id.parse::<u64>().is_ok() && model.chars().all(|c| c.is_ascii_uppercase() || c == '_') {
            return Some(CameraFormat::Colmap);
        }
    }
    if t.lines().any(|l| {
        let l = l.trim_start().to_ascii_lowercase();
        l.starts_with("camera_matrix:") || l.starts_with("cameramatrix:")
    }) {
        return Some(CameraFormat::OpenCvYaml);
    }
    None
}

/// Options for reading.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ReadOptions {
    /// Accept a file whose model cannot be represented exactly (e.g. Metashape with `B2` skew
    /// or `K4`); the dropped terms are listed in [`CameraFile::lost`].
    pub allow_lossy: bool,
    /// For files with several cameras (COLMAP): the camera id to pick.
    pub camera_id: Option<u32>,
}

/// Options for writing.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct WriteOptions {
    /// Write even when the target format cannot hold every non-zero parameter; the dropped
    /// terms are listed in [`WrittenCamera::lost`].
    pub allow_lossy: bool,
}

/// A camera as read from a file, with the file's extra data.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraFile {
    /// The camera, in the crate's conventions (OpenCV pixel origin).
    pub camera: Camera,
    /// mrcal `rt_cam_ref` (or `extrinsics`, the same thing in mrcal < 2.5): Rodrigues vector
    /// r (rad) then translation t, mapping the reference frame to the camera,
    /// `p_cam = R(r)·p_ref + t`. `None` when the file has no extrinsics.
    pub cam_from_ref_rt: Option<[f64; 6]>,
    /// The camera id (COLMAP `CAMERA_ID`), when the format has one.
    pub id: Option<u32>,
    /// Parameters dropped on a lossy read (empty unless [`ReadOptions::allow_lossy`]).
    pub lost: Vec<String>,
}

impl CameraFile {
    /// A camera with no extra data.
    #[must_use]
    pub fn new(camera: Camera) -> CameraFile {
        CameraFile {
            camera,
            cam_from_ref_rt: None,
            id: None,
            lost: Vec::new(),
        }
    }
}

/// The text of a written camera file.
#[derive(Debug, Clone, PartialEq)]
pub struct WrittenCamera {
    /// The file's content.
    pub text: String,
    /// Parameters dropped because the format cannot hold them (empty unless
    /// [`WriteOptions::allow_lossy`]).
    pub lost: Vec<String>,
}

/// Errors of camera-file reading and writing. `file` is the path, or `<string>` when reading
/// from memory.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CameraFileError {
    /// The file cannot be read. (The I/O error is part of the message, not a `source()`, so
    /// that `{:#}` chains do not print it twice.)
    #[error("cannot read {}: {error}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        error: std::io::Error,
    },
    /// The file is not UTF-8 text.
    #[error("{file}:{line}:{column}: expected UTF-8 text, found an invalid byte")]
    NotUtf8 {
        /// The file.
        file: String,
        /// 1-based line of the first invalid byte.
        line: usize,
        /// 1-based column (in bytes) of the first invalid byte.
        column: usize,
    },
    /// The format could not be told from the content or the extension.
    #[error("{file}: cannot tell the camera file format; expected one of {expected} (choose with --from/--to)")]
    UnknownFormat {
        /// The file.
        file: String,
        /// The formats known.
        expected: String,
    },
    /// A syntax error at a position.
    #[error("{file}:{line}:{column}: expected {expected}, found {found}")]
    Syntax {
        /// The file.
        file: String,
        /// 1-based line.
        line: usize,
        /// 1-based column (characters).
        column: usize,
        /// What was expected.
        expected: String,
        /// What was found.
        found: String,
    },
    /// A required key (or XML element) is missing.
    #[error("{file}: missing key `{key}` ({expected})")]
    MissingKey {
        /// The file.
        file: String,
        /// The key.
        key: String,
        /// What the key should hold.
        expected: String,
    },
    /// A key holds a value of the wrong kind, count or range.
    #[error("{file}{}: key `{key}`: expected {expected}, found {found}", fmt_line(*.line))]
    BadValue {
        /// The file.
        file: String,
        /// 1-based line of the value, when known.
        line: Option<usize>,
        /// The key.
        key: String,
        /// What was expected.
        expected: String,
        /// What was found.
        found: String,
    },
    /// The file's lens model is not one boresight can represent.
    #[error("{file}: unsupported lens model `{model}`; supported: {supported}")]
    UnsupportedModel {
        /// The file.
        file: String,
        /// The model as named in the file.
        model: String,
        /// The models supported by this format's reader.
        supported: String,
    },
    /// A camera model cannot be written in a format at all.
    #[error("the {model} model cannot be written as {format}: {why}")]
    Unrepresentable {
        /// The model name.
        model: String,
        /// The target format.
        format: CameraFormat,
        /// Why, and what to use instead.
        why: String,
    },
    /// A conversion would drop non-zero parameters and lossy conversion was not allowed.
    #[error("converting {from} to {to} would lose {}; set allow_lossy (--allow-lossy) to drop them", .lost.join(", "))]
    Lossy {
        /// The source, e.g. `OpenCV 8-coefficient model`.
        from: String,
        /// The target, e.g. `COLMAP OPENCV`.
        to: String,
        /// What would be lost, e.g. `k4 = 0.7667`.
        lost: Vec<String>,
    },
    /// A file with several cameras and no (or a wrong) camera id.
    #[error("{file}: {}; available ids: {}", match .id { Some(id) => format!("no camera with id {id}"), None => "the file holds several cameras, choose one with --id".to_string() }, fmt_ids(.available))]
    CameraId {
        /// The file.
        file: String,
        /// The id asked for.
        id: Option<u32>,
        /// The ids in the file.
        available: Vec<u32>,
    },
    /// The file holds no camera.
    #[error("{file}: expected at least one camera, found none")]
    NoCamera {
        /// The file.
        file: String,
    },
}

fn fmt_line(line: Option<usize>) -> String {
    line.map(|l| format!(":{l}")).unwrap_or_default()
}

fn fmt_ids(ids: &[u32]) -> String {
    ids.iter()
        .map(u32::to_string)
        .collect::<Vec<_>>()
        .join(", ")
}

const STRING_NAME: &str = "<string>";

/// Reads the one camera of a file, detecting the format from its content or extension.
///
/// For files with several cameras (COLMAP) [`ReadOptions::camera_id`] picks one; without it
/// the file must hold exactly one camera.
///
/// # Errors
/// [`CameraFileError`] naming the file and the line, column or key at fault.
pub fn read_camera(path: &Path, opts: &ReadOptions) -> Result<CameraFile, CameraFileError> {
    read_camera_as(path, None, opts)
}

/// Reads the one camera of a file in a given format (`None`: detect).
///
/// # Errors
/// As [`read_camera`].
pub fn read_camera_as(
    path: &Path,
    format: Option<CameraFormat>,
    opts: &ReadOptions,
) -> Result<CameraFile, CameraFileError> {
    let cams = read_cameras_as(path, format, opts)?;
    pick_camera(&path.display().to_string(), cams, opts.camera_id)
}

/// Reads every camera of a file (COLMAP files may hold several; the others hold one).
///
/// # Errors
/// As [`read_camera`].
pub fn read_cameras(path: &Path, opts: &ReadOptions) -> Result<Vec<CameraFile>, CameraFileError> {
    read_cameras_as(path, None, opts)
}

fn read_cameras_as(
    path: &Path,
    format: Option<CameraFormat>,
    opts: &ReadOptions,
) -> Result<Vec<CameraFile>, CameraFileError> {
    let bytes = std::fs::read(path).map_err(|error| CameraFileError::Io {
        path: path.to_path_buf(),
        error,
    })?;
    let name = path.display().to_string();
    let text = utf8(&name, &bytes)?;
    let format = match format.or_else(|| CameraFormat::detect(Some(path), text)) {
        Some(f) => f,
        None => return Err(unknown_format(&name)),
    };
    parse(text, format, &name, opts)
}

fn unknown_format(file: &str) -> CameraFileError {
    CameraFileError::UnknownFormat {
        file: file.to_string(),
        expected: CameraFormat::ALL.map(CameraFormat::name).join(", "),
    }
}

fn utf8<'a>(file: &str, bytes: &'a [u8]) -> Result<&'a str, CameraFileError> {
    std::str::from_utf8(bytes).map_err(|e| {
        let good = &bytes[..e.valid_up_to()];
        let line = good.iter().filter(|&&b| b == b'\n').count() + 1;
        let column = good.iter().rev().take_while(|&&b| b != b'\n').count() + 1;
        CameraFileError::NotUtf8 {
            file: file.to_string(),
            line,
            column,
        }
    })
}

/// Reads the one camera held in `text`, in the given format. Errors name the file `<string>`.
///
/// # Errors
/// As [`read_camera`].
pub fn read_camera_str(
    text: &str,
    format: CameraFormat,
    opts: &ReadOptions,
) -> Result<CameraFile, CameraFileError> {
    let cams = parse(text, format, STRING_NAME, opts)?;
    pick_camera(STRING_NAME, cams, opts.camera_id)
}

/// Reads every camera held in `text`, in the given format.
///
/// # Errors
/// As [`read_camera`].
pub fn read_cameras_str(
    text: &str,
    format: CameraFormat,
    opts: &ReadOptions,
) -> Result<Vec<CameraFile>, CameraFileError> {
    parse(text, format, STRING_NAME, opts)
}

/// Reads the cameras held in raw bytes (which must be UTF-8), detecting the format from the
/// content when `format` is `None`.
///
/// # Errors
/// As [`read_camera`].
pub fn read_cameras_bytes(
    bytes: &[u8],
    format: Option<CameraFormat>,
    opts: &ReadOptions,
) -> Result<Vec<CameraFile>, CameraFileError> {
    let text = utf8(STRING_NAME, bytes)?;
    let format = match format.or_else(|| CameraFormat::detect(None, text)) {
        Some(f) => f,
        None => return Err(unknown_format(STRING_NAME)),
    };
    parse(text, format, STRING_NAME, opts)
}

fn pick_camera(
    file: &str,
    mut cams: Vec<CameraFile>,
    id: Option<u32>,
) -> Result<CameraFile, CameraFileError> {
    let available = || cams.iter().filter_map(|c| c.id).collect::<Vec<_>>();
    match id {
        Some(want) => match cams.iter().position(|c| c.id == Some(want)) {
            Some(i) => Ok(cams.swap_remove(i)),
            None => Err(CameraFileError::CameraId {
                file: file.to_string(),
                id: Some(want),
                available: available(),
            }),
        },
        None => match cams.len() {
            0 => Err(CameraFileError::NoCamera {
                file: file.to_string(),
            }),
            1 => Ok(cams.swap_remove(0)),
            _ => Err(CameraFileError::CameraId {
                file: file.to_string(),
                id: None,
                available: available(),
            }),
        },
    }
}

fn parse(
    text: &str,
    format: CameraFormat,
    file: &str,
    opts: &ReadOptions,
) -> Result<Vec<CameraFile>, CameraFileError> {
    let cams = match format {
        CameraFormat::OpenCvYaml => vec![opencv::read_yaml(text, file, opts)?],
        CameraFormat::OpenCvXml => vec![opencv::read_xml(text, file, opts)?],
        CameraFormat::Mrcal => vec![mrcal::read(text, file)?],
        CameraFormat::Metashape => vec![metashape::read(text, file, opts)?],
        CameraFormat::Colmap => colmap::read(text, file)?,
        CameraFormat::Json => vec![read_json(text, file)?],
    };
    for c in &cams {
        validate(file, &c.camera)?;
    }
    Ok(cams)
}

fn read_json(text: &str, file: &str) -> Result<CameraFile, CameraFileError> {
    let camera: Camera = serde_json::from_str(text).map_err(|e| CameraFileError::Syntax {
        file: file.to_string(),
        line: e.line(),
        column: e.column(),
        expected:
            "a boresight camera in JSON ({\"lens\": {\"model\": …}, \"width_px\", \"height_px\"})"
                .into(),
        found: e.to_string(),
    })?;
    Ok(CameraFile::new(camera))
}

/// Writes a camera in a format.
///
/// # Errors
/// [`CameraFileError::Unrepresentable`] when the format has no model for the lens,
/// [`CameraFileError::Lossy`] when it would drop non-zero parameters and
/// [`WriteOptions::allow_lossy`] is not set.
pub fn write_camera(
    camera: &Camera,
    format: CameraFormat,
    opts: &WriteOptions,
) -> Result<WrittenCamera, CameraFileError> {
    write_camera_file(&CameraFile::new(camera.clone()), format, opts)
}

/// Writes a camera with its extra data (mrcal extrinsics, COLMAP id) in a format.
///
/// # Errors
/// As [`write_camera`].
pub fn write_camera_file(
    file: &CameraFile,
    format: CameraFormat,
    opts: &WriteOptions,
) -> Result<WrittenCamera, CameraFileError> {
    match format {
        CameraFormat::OpenCvYaml => opencv::write_yaml(&file.camera, opts),
        CameraFormat::OpenCvXml => opencv::write_xml(&file.camera, opts),
        CameraFormat::Mrcal => mrcal::write(file, opts),
        CameraFormat::Metashape => metashape::write(&file.camera, opts),
        CameraFormat::Colmap => colmap::write(std::slice::from_ref(file), opts),
        CameraFormat::Json => {
            let mut text = serde_json::to_string_pretty(&file.camera).map_err(|e| {
                CameraFileError::Unrepresentable {
                    model: model_label(&file.camera.lens),
                    format,
                    why: e.to_string(),
                }
            })?;
            text.push('\n');
            Ok(WrittenCamera {
                text,
                lost: Vec::new(),
            })
        }
    }
}

/// Writes several cameras into one COLMAP `cameras.txt` (ids from [`CameraFile::id`], or
/// 1, 2, … when absent).
///
/// # Errors
/// As [`write_camera`].
pub fn write_colmap_cameras(
    cameras: &[CameraFile],
    opts: &WriteOptions,
) -> Result<WrittenCamera, CameraFileError> {
    colmap::write(cameras, opts)
}

// ---------------------------------------------------------------------------------------
// Shared helpers.

/// OpenCV's names of the distortion coefficients, in storage order.
pub(crate) const OPENCV_DIST_NAMES: [&str; 14] = [
    "k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6", "s1", "s2", "s3", "s4", "tau_x", "tau_y",
];

/// A label for error messages.
/// Parses an XML camera file; a syntax error names the file, line and column.
pub(crate) fn parse_xml<'a>(
    text: &'a str,
    file: &str,
) -> Result<roxmltree::Document<'a>, CameraFileError> {
    roxmltree::Document::parse(text).map_err(|e| {
        let pos = e.pos();
        CameraFileError::Syntax {
            file: file.to_string(),
            line: pos.row as usize,
            column: pos.col as usize,
            expected: "well-formed XML".into(),
            found: e.to_string(),
        }
    })
}

pub(crate) fn model_label(lens: &AnyLens) -> String {
    match lens {
        AnyLens::Pinhole(_) => "pinhole".into(),
        AnyLens::OpenCv(o) => format!("OpenCV {}-coefficient", o.dist.len()),
        AnyLens::BrownFraser(_) => "Brown–Fraser".into(),
        AnyLens::KannalaBrandt(_) => "Kannala–Brandt".into(),
    }
}

/// The non-zero OpenCV coefficients at index `keep` and beyond, as `name = value`.
pub(crate) fn dropped_dist(dist: &[f64], keep: usize) -> Vec<String> {
    dist.iter()
        .enumerate()
        .skip(keep)
        .filter(|(_, v)| **v != 0.0)
        .map(|(i, v)| format!("{} = {v}", OPENCV_DIST_NAMES.get(i).unwrap_or(&"?")))
        .collect()
}

/// Refuses a lossy conversion unless allowed; returns what is lost.
pub(crate) fn check_lossy(
    from: &str,
    to: &str,
    lost: Vec<String>,
    allow: bool,
) -> Result<Vec<String>, CameraFileError> {
    if lost.is_empty() || allow {
        Ok(lost)
    } else {
        Err(CameraFileError::Lossy {
            from: from.to_string(),
            to: to.to_string(),
            lost,
        })
    }
}

/// Formats a double so that it reads back bit for bit, always with a decimal point or an
/// exponent (OpenCV's FileStorage parses `2` as an integer).
pub(crate) fn fmt_f64(x: f64) -> String {
    if !x.is_finite() {
        return format!("{x}");
    }
    let a = x.abs();
    let mut s = if a != 0.0 && !(1e-5..1e16).contains(&a) {
        format!("{x:e}")
    } else {
        format!("{x}")
    };
    if !s.contains(['.', 'e', 'E']) {
        s.push('.');
    }
    s
}

/// Builds an OpenCV-family lens from (fx, fy, cx, cy) and coefficients (none: pinhole).
pub(crate) fn opencv_lens(fx: f64, fy: f64, cx: f64, cy: f64, dist: Vec<f64>) -> AnyLens {
    if dist.is_empty() {
        AnyLens::Pinhole(Pinhole { fx, fy, cx, cy })
    } else {
        AnyLens::OpenCv(OpenCv {
            fx,
            fy,
            cx,
            cy,
            dist,
        })
    }
}

/// Builds a Kannala–Brandt lens.
pub(crate) fn kb_lens(fx: f64, fy: f64, cx: f64, cy: f64, k: [f64; 4]) -> AnyLens {
    AnyLens::KannalaBrandt(KannalaBrandt { fx, fy, cx, cy, k })
}

/// Checks a read camera: finite parameters, positive focal lengths, a non-empty image.
fn validate(file: &str, cam: &Camera) -> Result<(), CameraFileError> {
    let bad = |key: &str, expected: &str, found: String| CameraFileError::BadValue {
        file: file.to_string(),
        line: None,
        key: key.to_string(),
        expected: expected.to_string(),
        found,
    };
    if cam.width_px == 0 || cam.height_px == 0 {
        return Err(bad(
            "image size",
            "a positive width and height",
            format!("{}x{}", cam.width_px, cam.height_px),
        ));
    }
    type Named = Vec<(String, f64)>;
    let (focal, rest): (Vec<(&str, f64)>, Named) = match &cam.lens {
        AnyLens::Pinhole(p) => (
            vec![("fx", p.fx), ("fy", p.fy)],
            vec![("cx".into(), p.cx), ("cy".into(), p.cy)],
        ),
        AnyLens::OpenCv(o) => (
            vec![("fx", o.fx), ("fy", o.fy)],
            [("cx".to_string(), o.cx), ("cy".to_string(), o.cy)]
                .into_iter()
                .chain(
                    o.dist
                        .iter()
                        .enumerate()
                        .map(|(i, v)| (OPENCV_DIST_NAMES.get(i).unwrap_or(&"?").to_string(), *v)),
                )
                .collect(),
        ),
        AnyLens::KannalaBrandt(k) => (
            vec![("fx", k.fx), ("fy", k.fy)],
            [("cx".to_string(), k.cx), ("cy".to_string(), k.cy)]
                .into_iter()
                .chain(
                    k.k.iter()
                        .enumerate()
                        .map(|(i, v)| (format!("k{}", i + 1), *v)),
                )
                .collect(),
        ),
        AnyLens::BrownFraser(b) => (
            vec![
                ("c_mm", b.c_mm),
                ("pixel_pitch_x_mm", b.pixel_pitch_x_mm),
                ("pixel_pitch_y_mm", b.pixel_pitch_y_mm),
            ],
            [
                ("xp_mm", b.xp_mm),
                ("yp_mm", b.yp_mm),
                ("k1", b.k1),
                ("k2", b.k2),
                ("k3", b.k3),
                ("p1", b.p1),
                ("p2", b.p2),
                ("b1", b.b1),
                ("b2", b.b2),
            ]
            .into_iter()
            .map(|(n, v)| (n.to_string(), v))
            .collect(),
        ),
    };
    for (name, v) in focal {
        if !(v.is_finite() && v > 0.0) {
            return Err(bad(name, "a finite positive value", fmt_f64(v)));
        }
    }
    for (name, v) in rest {
        if !v.is_finite() {
            return Err(bad(&name, "a finite value", fmt_f64(v)));
        }
    }
    if let AnyLens::OpenCv(o) = &cam.lens {
        if ![4, 5, 8, 12, 14].contains(&o.dist.len()) {
            return Err(bad(
                "distortion_coefficients",
                "4, 5, 8, 12 or 14 OpenCV coefficients",
                format!("{} coefficients", o.dist.len()),
            ));
        }
    }
    Ok(())
}

/// Joins numbers formatted with [`fmt_f64`] (exact read-back) with `sep`; used by writers.
pub(crate) fn join_f64(values: &[f64], sep: &str) -> String {
    let mut s = String::new();
    for (i, v) in values.iter().enumerate() {
        if i > 0 {
            s.push_str(sep);
        }
        let _ = write!(s, "{}", fmt_f64(*v));
    }
    s
}
