//! The project file: one TOML file that says which cameras, images, trajectory, control
//! points and mount to calibrate, and how.
//!
//! [`Project::load`] parses the file ([`raw::ProjectFile`], which rejects unknown keys), then
//! validates every value into the typed [`Project`]: each error names the file, the line and
//! the field (`project.toml:14: [mount] boresight_deg: expected 3 numbers, got 2`). Relative
//! paths are resolved against the **project file's folder**, never the current directory;
//! every referenced input file must exist (the initial camera files are read, so that `fix`
//! can be checked against the model's parameter names).
//!
//! [`template`] is the fully commented file that `boresight init` writes. The format is
//! documented key by key in `docs/project-file.md`.
//!
//! Frames and units: the mapping frame is the local ENU tangent plane at
//! [`Project::origin`]; angles are degrees in the file and radians in [`Project`]; the mount
//! follows the crate convention `body_from_cam = R_c^b(Θ) · M` with `v_c = M · v_cam`.

pub mod raw;
mod template;

pub use template::{template, write_template};

use crate::camera::io::{read_camera_as, CameraFileError, CameraFormat, ReadOptions};
use crate::camera::{Camera, LensModel, ParamGroup};
use crate::geom::projection::{
    CoordinateConverter, HeightReference, ProjectedCrs, ProjectionError, TransverseMercator,
};
use crate::geom::Geodetic;
use crate::pos::{AngleUnit, CsvColumn, CsvColumns, CsvFormat, CsvPositionColumns, Delimiter};
use crate::targets::Family;
use nalgebra::{Matrix3, Vector3};
use std::fmt;
use std::ops::RangeInclusive;
use std::path::{Path, PathBuf};

/// Where in the project file a value sits: a table (`mount`, `pos.trajectory`), the index of
/// an array-of-tables entry (`[[camera]]`), and a key.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FieldPath {
    /// Dotted table name (`mount`, `pos.exposure`, `camera`).
    pub table: String,
    /// 0-based entry of an array of tables (`[[camera]]`), if any.
    pub index: Option<usize>,
    /// The key (may be dotted for nested inline tables, e.g. `images.glob`); empty for the
    /// table itself.
    pub key: String,
}

impl FieldPath {
    fn new(table: &str, key: &str) -> Self {
        Self {
            table: table.into(),
            index: None,
            key: key.into(),
        }
    }
    fn camera(index: usize, key: &str) -> Self {
        Self {
            table: "camera".into(),
            index: Some(index),
            key: key.into(),
        }
    }
}

impl fmt::Display for FieldPath {
    /// `[mount] boresight_deg`, `[[camera]] #2 fix` (1-based entry).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.index {
            Some(i) => write!(f, "[[{}]] #{}", self.table, i + 1)?,
            None if self.table.is_empty() => f.write_str("(top level)")?,
            None => write!(f, "[{}]", self.table)?,
        }
        if !self.key.is_empty() {
            write!(f, " {}", self.key)?;
        }
        Ok(())
    }
}

/// Where an error is: the project file, the 1-based line (when it could be located) and the
/// field. Displays as `path:line: field`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ErrorAt {
    /// The project file.
    pub path: PathBuf,
    /// 1-based line, when known.
    pub line: Option<usize>,
    /// The table and key at fault.
    pub field: FieldPath,
}

impl fmt::Display for ErrorAt {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.path.display())?;
        if let Some(l) = self.line {
            write!(f, ":{l}")?;
        }
        write!(f, ": {}", self.field)
    }
}

/// Errors of [`Project::load`]. Every variant but `Io` carries an [`ErrorAt`] naming the
/// file, line and field.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ProjectError {
    /// The project file could not be read.
    #[error("cannot read project file {path}")]
    Io {
        /// The project file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// TOML syntax error, wrong value type, missing or unknown key (from the TOML parser).
    #[error("{at}: {message}")]
    Parse {
        /// Where (the field as far as it could be located from the parser's position).
        at: Box<ErrorAt>,
        /// The parser's message.
        message: String,
    },
    /// A value that parsed but is not acceptable.
    #[error("{at}: {message}")]
    Invalid {
        /// Where.
        at: Box<ErrorAt>,
        /// What is wrong and what was expected.
        message: String,
    },
    /// A referenced input file or folder does not exist.
    #[error("{at}: file not found: {}", file.display())]
    FileNotFound {
        /// Where.
        at: Box<ErrorAt>,
        /// The missing file, resolved against the project file's folder.
        file: PathBuf,
    },
    /// An initial camera file could not be read.
    #[error("{at}: bad camera file")]
    Camera {
        /// Where.
        at: Box<ErrorAt>,
        /// The camera reader's error (names the camera file and its line).
        source: Box<CameraFileError>,
    },
}

impl ProjectError {
    /// Where the error is, unless it is about reading the project file itself.
    #[must_use]
    pub fn at(&self) -> Option<&ErrorAt> {
        match self {
            ProjectError::Io { .. } => None,
            ProjectError::Parse { at, .. }
            | ProjectError::Invalid { at, .. }
            | ProjectError::FileNotFound { at, .. }
            | ProjectError::Camera { at, .. } => Some(at),
        }
    }

    /// The field at fault, if the error concerns one.
    #[must_use]
    pub fn field(&self) -> Option<&FieldPath> {
        self.at().map(|a| &a.field)
    }

    /// The 1-based line in the project file, if known.
    #[must_use]
    pub fn line(&self) -> Option<usize> {
        self.at().and_then(|a| a.line)
    }
}

/// Where the images of a camera come from.
#[derive(Debug, Clone, PartialEq)]
pub enum ImageSource {
    /// Image files (a folder's glob matches, sorted by name, or the explicit list).
    Images(Vec<PathBuf>),
    /// A detection output file (the JSON contract of DESIGN.md).
    Observations(PathBuf),
}

/// One validated `[[camera]]`.
#[derive(Debug, Clone, PartialEq)]
pub struct ProjectCamera {
    /// Unique camera id.
    pub id: String,
    /// The initial camera file (resolved path).
    pub initial_path: PathBuf,
    /// Its format, if given (else it was detected).
    pub format: Option<CameraFormat>,
    /// The initial camera as read from `initial_path`.
    pub initial: Camera,
    /// Images or observations.
    pub source: ImageSource,
    /// Coded-target family.
    pub family: Family,
    /// Names of the intrinsics held fixed, in the model's parameter order; the others are free.
    pub fixed: Vec<String>,
    /// This camera's mount: `[mount]` with the keys of its own `[camera.mount]` (if any)
    /// applied over it. Every camera has its own boresight and lever arm in the adjustment.
    pub mount: ProjectMount,
}

/// The trajectory source.
#[derive(Debug, Clone, PartialEq)]
pub enum TrajectorySource {
    /// Applanix SBET, with an optional SMRMSG accuracy file.
    Sbet {
        /// The SBET file.
        sbet: PathBuf,
        /// The SMRMSG file, if any.
        smrmsg: Option<PathBuf>,
    },
    /// A text trajectory.
    Csv {
        /// The file.
        path: PathBuf,
        /// Line splitting.
        format: CsvFormat,
        /// Column mapping (for [`crate::pos::csv::read_csv_trajectory`]).
        columns: Box<CsvColumns>,
    },
}

/// Where the exposure times come from.
#[derive(Debug, Clone, PartialEq)]
pub enum ExposureSource {
    /// An event CSV: image name and GPS time per line.
    Events {
        /// The file.
        path: PathBuf,
        /// Columns (for [`crate::pos::events::read_event_csv`]).
        columns: crate::pos::events::EventColumns,
        /// Added to every time, s.
        clock_offset_s: f64,
    },
    /// The images' EXIF time stamps.
    Exif {
        /// How the camera clock relates to UTC (`correction_s` is the project's
        /// `clock_offset_s`; `leap_s` `None` uses the leap-second table).
        clock: crate::pos::time::CameraClock,
    },
}

/// Validated `[pos]`.
#[derive(Debug, Clone, PartialEq)]
pub struct ProjectPos {
    /// GPS week, if given.
    pub gps_week: Option<i64>,
    /// Trajectory.
    pub trajectory: TrajectorySource,
    /// Exposure times.
    pub exposure: ExposureSource,
    /// CRS (for `easting`/`northing` columns) and height reference of a CSV trajectory
    /// (ellipsoidal for SBET).
    pub reference: PositionReference,
    /// Whether a CSV trajectory's heading is a grid heading (corrected by the meridian
    /// convergence γ of `reference.crs`: `true = grid + γ`); false: true heading.
    pub grid_heading: bool,
}

/// The horizontal CRS and the height reference of positions in an input file.
#[derive(Debug, Clone, PartialEq)]
pub struct PositionReference {
    /// The projected CRS of easting/northing, `None` for geodetic (or local/ECEF) positions.
    pub crs: Option<ProjectedCrs>,
    /// How heights are given.
    pub heights: HeightReference,
}

impl Default for PositionReference {
    /// No projection, ellipsoidal heights.
    fn default() -> Self {
        Self {
            crs: None,
            heights: HeightReference::Ellipsoidal,
        }
    }
}

impl PositionReference {
    /// The converter to WGS84 geodetic positions with ellipsoidal heights.
    ///
    /// # Errors
    /// As [`CoordinateConverter::new`] (a PROJ CRS or geoid grid without the `proj`
    /// feature, or one PROJ refuses).
    pub fn converter(&self) -> Result<CoordinateConverter, ProjectionError> {
        CoordinateConverter::new(self.crs.as_ref(), &self.heights)
    }
}

/// The coordinate type of the control file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ControlCoordinates {
    /// Local ENU coordinates in the project frame, m.
    Local,
    /// WGS84 latitude, longitude (degrees), ellipsoidal height (m).
    Geodetic,
    /// WGS84 ECEF, m.
    Ecef,
    /// Easting, northing (m) in a projected CRS (`utm_zone` or `crs`) and a height;
    /// converted exactly (inverse projection → geodetic → ECEF → ENU).
    Projected,
}

/// A set of point labels.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LabelSet {
    /// Every point of the control file.
    All,
    /// Every point not in the other set.
    AllOthers,
    /// The labels in these inclusive ranges.
    Ranges(Vec<RangeInclusive<u64>>),
}

impl LabelSet {
    /// Whether the set is explicitly empty.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        matches!(self, LabelSet::Ranges(r) if r.is_empty())
    }

    /// Whether `label` is in an explicit set (`All` contains everything, `AllOthers` is
    /// resolved by the caller against the other set, and answers false here).
    #[must_use]
    pub fn contains(&self, label: u64) -> bool {
        match self {
            LabelSet::All => true,
            LabelSet::AllOthers => false,
            LabelSet::Ranges(r) => r.iter().any(|x| x.contains(&label)),
        }
    }
}

/// Validated `[control]`.
#[derive(Debug, Clone, PartialEq)]
pub struct ProjectControl {
    /// The cage / control file (format: `src/cage`).
    pub file: PathBuf,
    /// Its coordinate type.
    pub coordinates: ControlCoordinates,
    /// CRS (for `projected`) and height reference (for `geodetic` and `projected`).
    pub reference: PositionReference,
    /// Control points (used in the adjustment).
    pub control: LabelSet,
    /// Checkpoints (held out, for verification).
    pub checkpoints: LabelSet,
}

/// Mount parameters that may be estimated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct MountFree {
    /// Θx, Θy, Θz free.
    pub boresight: [bool; 3],
    /// Lever arm x, y, z free.
    pub lever_arm: [bool; 3],
}

impl MountFree {
    /// Whether anything is free.
    #[must_use]
    pub fn any(&self) -> bool {
        self.boresight.iter().chain(&self.lever_arm).any(|&b| b)
    }
}

/// Validated `[mount]`.
#[derive(Debug, Clone, PartialEq)]
pub struct ProjectMount {
    /// Nominal mount M, `v_c = M · v_cam` (a rotation).
    pub c_from_cam: Matrix3<f64>,
    /// The preset name, when M came from one.
    pub preset: Option<String>,
    /// Initial boresight angles Θx, Θy, Θz, rad.
    pub boresight_rad: Vector3<f64>,
    /// A-priori σ of the angles, rad (> 0).
    pub boresight_sigma_rad: Vector3<f64>,
    /// Initial lever arm, body frame, m.
    pub lever_arm_m: Vector3<f64>,
    /// A-priori σ of the lever arm, m (> 0).
    pub lever_arm_sigma_m: Vector3<f64>,
    /// Which are estimated.
    pub free: MountFree,
}

impl ProjectMount {
    /// The initial boresight angles as [`crate::geom::BoresightAngles`].
    #[must_use]
    pub fn boresight(&self) -> crate::geom::BoresightAngles {
        crate::geom::BoresightAngles::new(
            self.boresight_rad.x,
            self.boresight_rad.y,
            self.boresight_rad.z,
        )
    }

    /// The initial `body_from_cam = R_c^b(Θ) · M` ([`crate::geom::body_from_cam`]).
    #[must_use]
    pub fn body_from_cam(&self) -> Matrix3<f64> {
        crate::geom::body_from_cam(&self.boresight(), &self.c_from_cam)
    }
}

/// The adjustment method.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// One bundle adjustment with the boresight and lever arm as unknowns.
    Integrated,
    /// Bundle adjustment on control first, then boresight from the differences with the INS.
    TwoStep,
}

/// Robust loss on image residuals.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RobustLoss {
    /// Plain least squares.
    None,
    /// Huber, with the scale in σ units.
    Huber {
        /// Scale, σ units.
        scale: f64,
    },
    /// Cauchy, with the scale in σ units.
    Cauchy {
        /// Scale, σ units.
        scale: f64,
    },
}

/// Validated `[adjustment]`.
#[derive(Debug, Clone, PartialEq)]
pub struct ProjectAdjustment {
    /// Method.
    pub method: Method,
    /// Robust loss.
    pub robust_loss: RobustLoss,
    /// Baarda data snooping.
    pub data_snooping: bool,
    /// Per-strip GNSS offsets.
    pub gnss_strip_offsets: bool,
    /// Initial time latency, s.
    pub time_latency_s: f64,
    /// Whether the latency is estimated.
    pub time_latency_free: bool,
    /// Iteration limit (1 … 10 000).
    pub max_iterations: u32,
    /// Correlation time τ of the POS errors, s (≥ 0; 0: independent epochs): consecutive
    /// exposures are weighted as a first-order Gauss–Markov process, `exp(−Δt/τ)`.
    pub pos_correlation_time_s: f64,
}

/// Validated `[outputs]`.
#[derive(Debug, Clone, PartialEq)]
pub struct ProjectOutputs {
    /// Camera formats to write (no repeats).
    pub formats: Vec<CameraFormat>,
    /// Whether to write the HTML report.
    pub report: bool,
}

/// A validated project.
#[derive(Debug, Clone, PartialEq)]
pub struct Project {
    /// The project file.
    pub path: PathBuf,
    /// The folder relative paths were resolved against (the project file's folder).
    pub base_dir: PathBuf,
    /// Project name.
    pub name: String,
    /// Origin of the local ENU mapping frame.
    pub origin: Geodetic,
    /// Results folder (resolved).
    pub output_dir: PathBuf,
    /// Cameras (at least one).
    pub cameras: Vec<ProjectCamera>,
    /// POS data, if any.
    pub pos: Option<ProjectPos>,
    /// Control, if any.
    pub control: Option<ProjectControl>,
    /// Mount.
    pub mount: ProjectMount,
    /// Adjustment options.
    pub adjustment: ProjectAdjustment,
    /// Outputs.
    pub outputs: ProjectOutputs,
}

/// The named nominal mounts: name, and M (`v_c = M · v_cam`, body x forward, y right, z down;
/// camera x right, y down, z along the view).
pub const MOUNT_PRESETS: [(&str, [[f64; 3]; 3]); 5] = [
    // looking down, image top towards the body's forward axis
    (
        "nadir-top-forward",
        [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
    ),
    (
        "nadir-top-backward",
        [[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
    ),
    (
        "nadir-top-right",
        [[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]],
    ),
    (
        "nadir-top-left",
        [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
    ),
    // looking forward, image top up
    (
        "forward-looking",
        [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
    ),
];

/// The nominal mount M of a preset name (case-insensitive).
#[must_use]
pub fn mount_preset(name: &str) -> Option<Matrix3<f64>> {
    MOUNT_PRESETS
        .iter()
        .find(|(n, _)| n.eq_ignore_ascii_case(name.trim()))
        .map(|(_, m)| Matrix3::from_fn(|r, c| m[r][c]))
}

/// The group names accepted in `fix`, with their group.
pub const PARAM_GROUP_NAMES: [(&str, ParamGroup); 7] = [
    ("focal", ParamGroup::Focal),
    ("principal_point", ParamGroup::PrincipalPoint),
    ("radial", ParamGroup::Radial),
    ("tangential", ParamGroup::Tangential),
    ("thin_prism", ParamGroup::ThinPrism),
    ("tilt", ParamGroup::Tilt),
    ("affinity", ParamGroup::Affinity),
];

/// Whether `name` matches the shell-style `pattern` (`*` any run, `?` one character).
#[must_use]
pub fn glob_match(pattern: &str, name: &str) -> bool {
    let p: Vec<char> = pattern.chars().collect();
    let n: Vec<char> = name.chars().collect();
    let (mut pi, mut ni) = (0usize, 0usize);
    let mut star: Option<(usize, usize)> = None;
    while ni < n.len() {
        if pi < p.len() && (p[pi] == '?' || p[pi] == n[ni]) {
            pi += 1;
            ni += 1;
        } else if pi < p.len() && p[pi] == '*' {
            star = Some((pi, ni));
            pi += 1;
        } else if let Some((sp, sn)) = star {
            pi = sp + 1;
            ni = sn + 1;
            star = Some((sp, sn + 1));
        } else {
            return false;
        }
    }
    p[pi..].iter().all(|&c| c == '*')
}

/// Finds lines of tables and keys in the project text (best effort: `[table]` headers and
/// `key =` lines; keys inside inline tables fall back on the table's line).
struct Locator<'a> {
    lines: Vec<&'a str>,
}

impl<'a> Locator<'a> {
    fn new(text: &'a str) -> Self {
        Self {
            lines: text.lines().collect(),
        }
    }

    /// The header of a line (`[a.b]` → `a.b`, `[[camera]]` → `camera` with array flag).
    fn header(line: &str) -> Option<(String, bool)> {
        let t = line.split('#').next().unwrap_or("").trim();
        if let Some(inner) = t.strip_prefix("[[").and_then(|s| s.strip_suffix("]]")) {
            return Some((inner.trim().to_string(), true));
        }
        let inner = t.strip_prefix('[')?.strip_suffix(']')?;
        Some((inner.trim().to_string(), false))
    }

    /// The key of a `key = value` line.
    fn key(line: &str) -> Option<&str> {
        let t = line.trim_start();
        if t.starts_with('#') || t.starts_with('[') {
            return None;
        }
        let (k, _) = t.split_once('=')?;
        Some(k.trim().trim_matches('"'))
    }

    /// 1-based line of `field`: its key line inside its table, else the table header.
    fn find(&self, field: &FieldPath) -> Option<usize> {
        let mut array_count: Option<usize> = None;
        let mut header_line = None;
        let first_key = field.key.split('.').next().unwrap_or("");
        // `mount.preset` of a `[[camera]]` may sit in a `[camera.mount]` sub-table after it.
        let sub_key = field.key.split_once('.').map(|(_, k)| k);
        let sub_table = format!("{}.{first_key}", field.table);
        let mut in_sub = false;
        for (i, line) in self.lines.iter().enumerate() {
            if let Some((table, is_array)) = Self::header(line) {
                if is_array && table == field.table {
                    array_count = Some(array_count.map_or(0, |c| c + 1));
                }
                let here = table == field.table
                    && match field.index {
                        Some(idx) => is_array && array_count == Some(idx),
                        None => !is_array,
                    };
                if here {
                    header_line = Some(i + 1);
                } else if header_line.is_some()
                    && !in_sub
                    && !is_array
                    && sub_key.is_some()
                    && table == sub_table
                {
                    in_sub = true;
                } else if header_line.is_some() {
                    break;
                }
                continue;
            }
            if in_sub {
                if Self::key(line) == sub_key {
                    return Some(i + 1);
                }
            } else if header_line.is_some()
                && !first_key.is_empty()
                && Self::key(line) == Some(first_key)
            {
                return Some(i + 1);
            }
        }
        if header_line.is_none() {
            // A table written inline in its parent (`columns = { … }`): the parent's key line.
            if let Some((parent, last)) = field.table.rsplit_once('.') {
                return self.find(&FieldPath {
                    table: parent.to_string(),
                    index: field.index,
                    key: last.to_string(),
                });
            }
        }
        header_line
    }

    /// The table (and array index) and key at a 1-based line.
    fn field_at(&self, line_no: usize) -> FieldPath {
        let mut table = String::new();
        let mut index = None;
        let mut counts: Vec<(String, usize)> = Vec::new();
        for line in self.lines.iter().take(line_no) {
            if let Some((h, is_array)) = Self::header(line) {
                if is_array {
                    let c = match counts.iter_mut().find(|(n, _)| *n == h) {
                        Some((_, c)) => {
                            *c += 1;
                            *c
                        }
                        None => {
                            counts.push((h.clone(), 0));
                            0
                        }
                    };
                    index = Some(c);
                } else {
                    index = None;
                }
                table = h;
            }
        }
        let key = self
            .lines
            .get(line_no.saturating_sub(1))
            .and_then(|l| Self::key(l))
            .unwrap_or("")
            .to_string();
        FieldPath { table, index, key }
    }
}

/// The CRS and height keys of a table, as written.
struct RawReference<'a> {
    utm_zone: Option<&'a str>,
    crs: Option<&'a str>,
    heights: Option<&'a str>,
    geoid_undulation_m: Option<f64>,
    geoid_grid: Option<&'a str>,
}

/// Validation context: the project file, its text locator and folder.
struct Ctx<'a> {
    path: &'a Path,
    base: &'a Path,
    loc: Locator<'a>,
}

impl Ctx<'_> {
    fn at(&self, field: FieldPath) -> Box<ErrorAt> {
        Box::new(ErrorAt {
            path: self.path.to_path_buf(),
            line: self.loc.find(&field),
            field,
        })
    }

    fn invalid(&self, field: FieldPath, message: impl Into<String>) -> ProjectError {
        ProjectError::Invalid {
            at: self.at(field),
            message: message.into(),
        }
    }

    /// Resolves a path against the project folder and checks it exists.
    fn existing(&self, field: FieldPath, p: &str) -> Result<PathBuf, ProjectError> {
        if p.trim().is_empty() {
            return Err(self.invalid(field, "expected a file name, got an empty string"));
        }
        let full = self.base.join(p);
        if full.exists() {
            Ok(full)
        } else {
            Err(ProjectError::FileNotFound {
                at: self.at(field),
                file: full,
            })
        }
    }

    fn finite(&self, field: FieldPath, v: f64) -> Result<f64, ProjectError> {
        if v.is_finite() {
            Ok(v)
        } else {
            Err(self.invalid(field, format!("expected a finite number, got {v}")))
        }
    }

    /// A 3-vector, finite, optionally with every component > 0.
    fn vec3(
        &self,
        field: FieldPath,
        v: Option<&Vec<f64>>,
        default: [f64; 3],
        positive: bool,
    ) -> Result<Vector3<f64>, ProjectError> {
        let Some(v) = v else {
            return Ok(Vector3::from(default));
        };
        if v.len() != 3 {
            return Err(self.invalid(field, format!("expected 3 numbers, got {}", v.len())));
        }
        for &x in v {
            if !x.is_finite() {
                return Err(self.invalid(field, format!("expected finite numbers, got {x}")));
            }
            if positive && x <= 0.0 {
                return Err(self.invalid(field, format!("σ must be > 0, got {x}")));
            }
        }
        Ok(Vector3::new(v[0], v[1], v[2]))
    }

    fn choice<T: Copy>(
        &self,
        field: FieldPath,
        value: Option<&str>,
        default: T,
        options: &[(&str, T)],
    ) -> Result<T, ProjectError> {
        let Some(v) = value else { return Ok(default) };
        options
            .iter()
            .find(|(n, _)| n.eq_ignore_ascii_case(v.trim()))
            .map(|(_, t)| *t)
            .ok_or_else(|| {
                let names: Vec<&str> = options.iter().map(|(n, _)| *n).collect();
                self.invalid(
                    field,
                    format!(
                        "unknown value \"{v}\", expected one of {}",
                        names.join(", ")
                    ),
                )
            })
    }
}

impl Project {
    /// Reads and validates a project file; relative paths are resolved against its folder.
    ///
    /// # Errors
    /// [`ProjectError::Io`] when the file cannot be read; otherwise as [`Project::parse`].
    pub fn load(path: &Path) -> Result<Project, ProjectError> {
        let text = std::fs::read_to_string(path).map_err(|source| ProjectError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Project::parse(&text, path)
    }

    /// Validates project text as if read from `path` (which names the file in errors and
    /// whose folder relative paths are resolved against; the file itself is not read).
    ///
    /// # Errors
    /// [`ProjectError::Parse`] (TOML syntax, wrong type, missing or unknown key),
    /// [`ProjectError::Invalid`] (bad value or inconsistent settings),
    /// [`ProjectError::FileNotFound`], [`ProjectError::Camera`]; each names the field and,
    /// when it can be located, the line.
    pub fn parse(text: &str, path: &Path) -> Result<Project, ProjectError> {
        let base = match path.parent() {
            Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
            _ => PathBuf::from("."),
        };
        let ctx = Ctx {
            path,
            base: &base,
            loc: Locator::new(text),
        };
        let file: raw::ProjectFile = toml::from_str(text).map_err(|e| {
            let line = e.span().map(|s| {
                1 + text.as_bytes()[..s.start.min(text.len())]
                    .iter()
                    .filter(|&&b| b == b'\n')
                    .count()
            });
            let field = match line {
                Some(l) => ctx.loc.field_at(l),
                None => FieldPath::new("", ""),
            };
            ProjectError::Parse {
                at: Box::new(ErrorAt {
                    path: path.to_path_buf(),
                    line,
                    field,
                }),
                message: e.message().trim().to_string(),
            }
        })?;
        ctx.validate(file)
    }
}

impl Ctx<'_> {
    fn validate(&self, f: raw::ProjectFile) -> Result<Project, ProjectError> {
        let p = &f.project;
        if p.name.trim().is_empty() {
            return Err(self.invalid(FieldPath::new("project", "name"), "must not be empty"));
        }
        let of = |k: &str| FieldPath::new("project", &format!("origin.{k}"));
        let lat = self.finite(of("lat_deg"), p.origin.lat_deg)?;
        if lat.abs() > 90.0 {
            return Err(self.invalid(
                of("lat_deg"),
                format!("expected −90 … 90 degrees, got {lat}"),
            ));
        }
        let lon = self.finite(of("lon_deg"), p.origin.lon_deg)?;
        if lon.abs() > 360.0 {
            return Err(self.invalid(
                of("lon_deg"),
                format!("expected −360 … 360 degrees, got {lon}"),
            ));
        }
        let h = self.finite(of("h_m"), p.origin.h_m)?;
        if h.abs() > 1e5 {
            return Err(self.invalid(of("h_m"), format!("expected |h| ≤ 100 km, got {h} m")));
        }
        let origin = Geodetic::from_deg(lat, lon, h);
        let out = p.output_dir.as_deref().unwrap_or("out");
        if out.trim().is_empty() {
            return Err(self.invalid(FieldPath::new("project", "output_dir"), "must not be empty"));
        }
        let output_dir = self.base.join(out);

        if f.camera.is_empty() {
            return Err(self.invalid(
                FieldPath::new("camera", ""),
                "at least one [[camera]] is required",
            ));
        }
        let mount = self.mount(&f.mount, None, &|k| FieldPath::new("mount", k))?;
        let mut cameras: Vec<ProjectCamera> = Vec::with_capacity(f.camera.len());
        for (i, c) in f.camera.iter().enumerate() {
            let cam = self.camera(i, c, &mount)?;
            if cameras.iter().any(|o| o.id == cam.id) {
                return Err(self.invalid(
                    FieldPath::camera(i, "id"),
                    format!("camera id \"{}\" is used twice", cam.id),
                ));
            }
            cameras.push(cam);
        }
        let pos = f.pos.as_ref().map(|p| self.pos(p)).transpose()?;
        let control = f.control.as_ref().map(|c| self.control(c)).transpose()?;
        let adjustment = self.adjustment(&f.adjustment)?;
        let outputs = self.outputs(&f.outputs)?;

        // Consistency across sections.
        if adjustment.method == Method::TwoStep
            && control.as_ref().is_none_or(|c| c.control.is_empty())
        {
            return Err(self.invalid(
                FieldPath::new("adjustment", "method"),
                "method \"two-step\" needs control points: add a [control] section with a non-empty `control`",
            ));
        }
        let any_free = mount.free.any() || cameras.iter().any(|c| c.mount.free.any());
        if pos.is_none() && (any_free || adjustment.time_latency_free) {
            return Err(self.invalid(
                FieldPath::new("mount", "free"),
                "estimating the boresight, lever arm or time latency needs POS data: add a [pos] section or set free = []",
            ));
        }
        Ok(Project {
            path: self.path.to_path_buf(),
            base_dir: self.base.to_path_buf(),
            name: p.name.clone(),
            origin,
            output_dir,
            cameras,
            pos,
            control,
            mount,
            adjustment,
            outputs,
        })
    }

    fn camera(
        &self,
        i: usize,
        c: &raw::CameraSection,
        base_mount: &ProjectMount,
    ) -> Result<ProjectCamera, ProjectError> {
        let fp = |k: &str| FieldPath::camera(i, k);
        if c.id.trim().is_empty() {
            return Err(self.invalid(fp("id"), "must not be empty"));
        }
        let format = match &c.format {
            None => None,
            Some(s) => Some(CameraFormat::from_name(s).ok_or_else(|| {
                self.invalid(
                    fp("format"),
                    format!(
                        "unknown camera format \"{s}\", expected one of {}",
                        CameraFormat::ALL.map(CameraFormat::name).join(", ")
                    ),
                )
            })?),
        };
        let family =
            Family::from_name(&c.family).map_err(|e| self.invalid(fp("family"), e.to_string()))?;
        let initial_path = self.existing(fp("initial"), &c.initial)?;
        let initial = read_camera_as(&initial_path, format, &ReadOptions::default())
            .map_err(|source| ProjectError::Camera {
                at: self.at(fp("initial")),
                source: Box::new(source),
            })?
            .camera;
        let source = match (&c.images, &c.observations) {
            (Some(_), Some(_)) => {
                return Err(self.invalid(
                    fp("observations"),
                    "give either `images` or `observations`, not both",
                ))
            }
            (None, None) => {
                return Err(self.invalid(fp("images"), "give `images` or `observations`"))
            }
            (None, Some(o)) => ImageSource::Observations(self.existing(fp("observations"), o)?),
            (Some(im), None) => ImageSource::Images(self.images(i, im)?),
        };
        let specs = initial.lens.param_specs();
        let mut fixed_mask = vec![false; specs.len()];
        for name in &c.fix {
            let t = name.trim();
            if t.eq_ignore_ascii_case("all") {
                fixed_mask.iter_mut().for_each(|m| *m = true);
            } else if let Some((_, g)) = PARAM_GROUP_NAMES
                .iter()
                .find(|(n, _)| n.eq_ignore_ascii_case(t))
            {
                for (m, s) in fixed_mask.iter_mut().zip(specs) {
                    *m |= s.group == *g;
                }
            } else if let Some(k) = specs
                .iter()
                .position(|s| s.name == t)
                .or_else(|| specs.iter().position(|s| s.name.eq_ignore_ascii_case(t)))
            {
                fixed_mask[k] = true;
            } else {
                let names: Vec<&str> = specs.iter().map(|s| s.name).collect();
                return Err(self.invalid(
                    fp("fix"),
                    format!(
                        "\"{t}\" is not a parameter of the {} model ({}) nor a group ({}) nor \"all\"",
                        initial.lens.model_name(),
                        names.join(", "),
                        PARAM_GROUP_NAMES.map(|(n, _)| n).join(", ")
                    ),
                ));
            }
        }
        let fixed = specs
            .iter()
            .zip(&fixed_mask)
            .filter(|(_, &m)| m)
            .map(|(s, _)| s.name.to_string())
            .collect();
        let mount = match &c.mount {
            None => base_mount.clone(),
            Some(m) => self.mount(m, Some(base_mount), &|k| {
                FieldPath::camera(i, &format!("mount.{k}"))
            })?,
        };
        Ok(ProjectCamera {
            mount,
            id: c.id.clone(),
            initial_path,
            format,
            initial,
            source,
            family,
            fixed,
        })
    }

    fn images(&self, i: usize, im: &raw::ImagesSection) -> Result<Vec<PathBuf>, ProjectError> {
        let fp = |k: &str| FieldPath::camera(i, k);
        match (&im.folder, &im.list) {
            (Some(_), Some(_)) => Err(self.invalid(
                fp("images.list"),
                "give either `folder` (with `glob`) or `list`, not both",
            )),
            (None, None) => {
                Err(self.invalid(fp("images"), "give `folder` (with `glob`) or `list`"))
            }
            (None, Some(list)) => {
                if im.glob.is_some() {
                    return Err(self.invalid(fp("images.glob"), "`glob` needs `folder`"));
                }
                if list.is_empty() {
                    return Err(self.invalid(fp("images.list"), "the list is empty"));
                }
                list.iter()
                    .map(|p| self.existing(fp("images.list"), p))
                    .collect()
            }
            (Some(folder), None) => {
                let dir = self.existing(fp("images.folder"), folder)?;
                if !dir.is_dir() {
                    return Err(self.invalid(
                        fp("images.folder"),
                        format!("{} is not a folder", dir.display()),
                    ));
                }
                let pattern = im.glob.as_deref().unwrap_or("*");
                if pattern.contains('/') || pattern.contains('\\') {
                    return Err(self.invalid(
                        fp("images.glob"),
                        "the pattern applies to file names in `folder`: no path separators",
                    ));
                }
                let entries = std::fs::read_dir(&dir).map_err(|e| {
                    self.invalid(
                        fp("images.folder"),
                        format!("cannot list {}: {e}", dir.display()),
                    )
                })?;
                let mut files: Vec<PathBuf> = entries
                    .filter_map(Result::ok)
                    .filter(|e| e.path().is_file())
                    .filter(|e| {
                        e.file_name()
                            .to_str()
                            .is_some_and(|n| glob_match(pattern, n))
                    })
                    .map(|e| e.path())
                    .collect();
                files.sort();
                if files.is_empty() {
                    return Err(self.invalid(
                        fp("images.glob"),
                        format!("no file in {} matches \"{pattern}\"", dir.display()),
                    ));
                }
                Ok(files)
            }
        }
    }

    fn column(&self, field: FieldPath, c: &CsvColumn) -> Result<CsvColumn, ProjectError> {
        match c {
            CsvColumn::Name(n) if n.trim().is_empty() => {
                Err(self.invalid(field, "expected a column index or name, got an empty name"))
            }
            _ => Ok(c.clone()),
        }
    }

    fn pos(&self, p: &raw::PosSection) -> Result<ProjectPos, ProjectError> {
        if let Some(w) = p.gps_week {
            if !(0..=10_000).contains(&w) {
                return Err(self.invalid(
                    FieldPath::new("pos", "gps_week"),
                    format!("expected a GPS week 0 … 10000 (weeks since 1980-01-06), got {w}"),
                ));
            }
        }
        let t = &p.trajectory;
        let tf = |k: &str| FieldPath::new("pos.trajectory", k);
        let trajectory = match (&t.sbet, &t.csv) {
            (Some(_), Some(_)) => {
                return Err(self.invalid(tf("csv"), "give either `sbet` or `csv`, not both"))
            }
            (None, None) => return Err(self.invalid(tf(""), "give `sbet` or `csv`")),
            (Some(sbet), None) => {
                if t.columns.is_some() {
                    return Err(self.invalid(tf("columns"), "`columns` is for `csv` trajectories"));
                }
                TrajectorySource::Sbet {
                    sbet: self.existing(tf("sbet"), sbet)?,
                    smrmsg: t
                        .smrmsg
                        .as_ref()
                        .map(|s| self.existing(tf("smrmsg"), s))
                        .transpose()?,
                }
            }
            (None, Some(csv)) => {
                if t.smrmsg.is_some() {
                    return Err(self.invalid(tf("smrmsg"), "`smrmsg` goes with `sbet`"));
                }
                let path = self.existing(tf("csv"), csv)?;
                let cols = t.columns.as_ref().ok_or_else(|| {
                    self.invalid(tf("columns"), "a csv trajectory needs `columns`")
                })?;
                let (format, columns) = self.csv_columns(cols)?;
                TrajectorySource::Csv {
                    path,
                    format,
                    columns: Box::new(columns),
                }
            }
        };
        let e = &p.exposure;
        let ef = |k: &str| FieldPath::new("pos.exposure", k);
        let clock_offset_s = self.finite(ef("clock_offset_s"), e.clock_offset_s.unwrap_or(0.0))?;
        if clock_offset_s.abs() > 1e6 {
            return Err(self.invalid(
                ef("clock_offset_s"),
                format!("expected |offset| ≤ 1e6 s, got {clock_offset_s}"),
            ));
        }
        let source = self.choice(
            ef("source"),
            Some(&e.source),
            false,
            &[("events", false), ("exif", true)],
        )?;
        let (projected, heights_allowed, kind_key) = match &trajectory {
            TrajectorySource::Csv { columns, .. } => match columns.position {
                CsvPositionColumns::Projected { .. } => (true, true, "columns"),
                CsvPositionColumns::Geodetic { .. } => (false, true, "columns"),
                CsvPositionColumns::Local { .. } => (false, false, "columns"),
            },
            TrajectorySource::Sbet { .. } => (false, false, "sbet"),
        };
        let reference = self.reference(
            "pos.trajectory",
            &RawReference {
                utm_zone: t.utm_zone.as_deref(),
                crs: t.crs.as_deref(),
                heights: t.heights.as_deref(),
                geoid_undulation_m: t.geoid_undulation_m,
                geoid_grid: t.geoid_grid.as_deref(),
            },
            projected,
            heights_allowed,
            kind_key,
            // Kept loadable for files written before `utm_zone`/`crs` existed: a projected
            // CSV without them fails in `prepare_project`, naming `[pos.trajectory] utm_zone`.
            true,
        )?;
        let grid_heading = self.choice(
            tf("heading_reference"),
            t.heading_reference.as_deref(),
            false,
            &[("true", false), ("grid", true)],
        )?;
        if grid_heading && !projected {
            return Err(self.invalid(
                tf("heading_reference"),
                "a grid heading needs projected positions (easting/northing columns with `utm_zone` or `crs`)",
            ));
        }
        let exposure = if source {
            for (k, set) in [
                ("csv", e.csv.is_some()),
                ("image_column", e.image_column.is_some()),
                ("time_column", e.time_column.is_some()),
            ] {
                if set {
                    return Err(self.invalid(ef(k), format!("`{k}` is for source \"events\"")));
                }
            }
            let utc = self.finite(ef("utc_offset_s"), e.utc_offset_s.unwrap_or(0.0))?;
            if utc.abs() > 86_400.0 {
                return Err(self.invalid(
                    ef("utc_offset_s"),
                    format!("expected |offset| ≤ 86400 s, got {utc}"),
                ));
            }
            let leap_s = match e.leap_s {
                None => None,
                Some(l) if (0..=100).contains(&l) => i32::try_from(l).ok(),
                Some(l) => {
                    return Err(self.invalid(
                        ef("leap_s"),
                        format!("expected GPS − UTC of 0 … 100 s, got {l}"),
                    ))
                }
            };
            ExposureSource::Exif {
                clock: crate::pos::time::CameraClock {
                    utc_offset_s: utc,
                    use_exif_offset: e.utc_offset_s.is_none(),
                    correction_s: clock_offset_s,
                    leap_s,
                },
            }
        } else {
            for (k, set) in [
                ("utc_offset_s", e.utc_offset_s.is_some()),
                ("leap_s", e.leap_s.is_some()),
            ] {
                if set {
                    return Err(self.invalid(ef(k), format!("`{k}` is for source \"exif\"")));
                }
            }
            let csv = e
                .csv
                .as_ref()
                .ok_or_else(|| self.invalid(ef("csv"), "source \"events\" needs `csv`"))?;
            let d = crate::pos::events::EventColumns::default();
            ExposureSource::Events {
                path: self.existing(ef("csv"), csv)?,
                columns: crate::pos::events::EventColumns {
                    image: match &e.image_column {
                        Some(c) => self.column(ef("image_column"), c)?,
                        None => d.image,
                    },
                    time: match &e.time_column {
                        Some(c) => self.column(ef("time_column"), c)?,
                        None => d.time,
                    },
                },
                clock_offset_s,
            }
        };
        Ok(ProjectPos {
            gps_week: p.gps_week,
            trajectory,
            exposure,
            reference,
            grid_heading,
        })
    }

    fn csv_columns(
        &self,
        c: &raw::TrajectoryColumnsSection,
    ) -> Result<(CsvFormat, CsvColumns), ProjectError> {
        let cf = |k: &str| FieldPath::new("pos.trajectory.columns", k);
        let unit = self.choice(
            cf("angle_unit"),
            c.angle_unit.as_deref(),
            AngleUnit::Degrees,
            &[
                ("degrees", AngleUnit::Degrees),
                ("radians", AngleUnit::Radians),
            ],
        )?;
        let delimiter = self.choice(
            cf("delimiter"),
            c.delimiter.as_deref(),
            Delimiter::Comma,
            &[
                ("comma", Delimiter::Comma),
                ("semicolon", Delimiter::Semicolon),
                ("tab", Delimiter::Tab),
                ("whitespace", Delimiter::Whitespace),
            ],
        )?;
        let col = |k: &str, v: &CsvColumn| self.column(cf(k), v);
        let pair = |a: &Option<CsvColumn>, b: &Option<CsvColumn>| a.is_some() || b.is_some();
        let kinds = [
            pair(&c.lat, &c.lon),
            pair(&c.easting, &c.northing),
            pair(&c.x, &c.y),
        ];
        if kinds.iter().filter(|&&k| k).count() != 1 {
            return Err(self.invalid(
                cf("lat"),
                "give exactly one of: lat + lon, easting + northing, x + y",
            ));
        }
        let both = |ka: &str, a: &Option<CsvColumn>, kb: &str, b: &Option<CsvColumn>| match (a, b) {
            (Some(a), Some(b)) => Ok((col(ka, a)?, col(kb, b)?)),
            (Some(_), None) => Err(self.invalid(cf(kb), format!("`{ka}` needs `{kb}`"))),
            _ => Err(self.invalid(cf(ka), format!("`{kb}` needs `{ka}`"))),
        };
        let position = if kinds[0] {
            let (lat, lon) = both("lat", &c.lat, "lon", &c.lon)?;
            CsvPositionColumns::Geodetic { lat, lon, unit }
        } else if kinds[1] {
            let (easting, northing) = both("easting", &c.easting, "northing", &c.northing)?;
            CsvPositionColumns::Projected { easting, northing }
        } else {
            let (x, y) = both("x", &c.x, "y", &c.y)?;
            CsvPositionColumns::Local { x, y }
        };
        let columns = CsvColumns {
            time: col("time", &c.time)?,
            position,
            height: col("height", &c.height)?,
            roll: col("roll", &c.roll)?,
            pitch: col("pitch", &c.pitch)?,
            heading: col("heading", &c.heading)?,
            angle_unit: unit,
            velocity_enu: None,
            sigma_position_enu: None,
            sigma_attitude: None,
            sigma_angle_unit: unit,
        };
        let format = CsvFormat {
            delimiter,
            skip_lines: c.skip_lines.unwrap_or(0),
            header: c.header.unwrap_or(true),
            ..CsvFormat::default()
        };
        Ok((format, columns))
    }

    fn labels(
        &self,
        field: FieldPath,
        raw: Option<&raw::RawLabels>,
        default: LabelSet,
        keywords: &[(&str, LabelSet)],
    ) -> Result<LabelSet, ProjectError> {
        let Some(raw) = raw else { return Ok(default) };
        match raw {
            raw::RawLabels::Keyword(k) => keywords
                .iter()
                .find(|(n, _)| n.eq_ignore_ascii_case(k.trim()))
                .map(|(_, s)| s.clone())
                .ok_or_else(|| {
                    let names: Vec<String> =
                        keywords.iter().map(|(n, _)| format!("\"{n}\"")).collect();
                    self.invalid(
                        field.clone(),
                        format!(
                            "unknown value \"{k}\", expected {} or a list of labels and \"a-b\" ranges",
                            names.join(" or ")
                        ),
                    )
                }),
            raw::RawLabels::List(items) => {
                let mut ranges = Vec::with_capacity(items.len());
                for item in items {
                    let bad = |what: String| {
                        self.invalid(
                            field.clone(),
                            format!("{what}: expected a label ≥ 0 or an \"a-b\" range with a ≤ b"),
                        )
                    };
                    let r = match item {
                        raw::RawLabel::Number(n) => {
                            let n = u64::try_from(*n).map_err(|_| bad(format!("label {n}")))?;
                            n..=n
                        }
                        raw::RawLabel::Text(t) => {
                            let parse = |s: &str| s.trim().parse::<u64>().ok();
                            match t.split_once('-') {
                                Some((a, b)) => match (parse(a), parse(b)) {
                                    (Some(a), Some(b)) if a <= b => a..=b,
                                    _ => return Err(bad(format!("\"{t}\""))),
                                },
                                None => match parse(t) {
                                    Some(n) => n..=n,
                                    None => return Err(bad(format!("\"{t}\""))),
                                },
                            }
                        }
                    };
                    ranges.push(r);
                }
                Ok(LabelSet::Ranges(ranges))
            }
        }
    }

    /// Validates the CRS and height keys of `table`: a projection (exactly one of
    /// `utm_zone`, `crs`; none allowed with `crs_optional`) iff `projected`; height keys only if `heights_allowed`; checks
    /// that the converter can be built (PROJ present and accepting the CRS and grid).
    fn reference(
        &self,
        table: &str,
        r: &RawReference<'_>,
        projected: bool,
        heights_allowed: bool,
        kind_key: &str,
        crs_optional: bool,
    ) -> Result<PositionReference, ProjectError> {
        let f = |k: &str| FieldPath::new(table, k);
        let crs = match (r.utm_zone, r.crs, projected) {
            (Some(_), Some(_), _) => {
                return Err(self.invalid(f("crs"), "give either `utm_zone` or `crs`, not both"))
            }
            (None, None, true) if !crs_optional => {
                return Err(self.invalid(
                    f("utm_zone"),
                    "projected coordinates need `utm_zone` (e.g. \"33N\") or `crs` (e.g. \"EPSG:25833\", with the `proj` feature)",
                ))
            }
            (Some(_), None, false) | (None, Some(_), false) => {
                let k = if r.utm_zone.is_some() { "utm_zone" } else { "crs" };
                return Err(self.invalid(
                    f(k),
                    format!("`{k}` is only for projected coordinates (easting/northing), see `{kind_key}`"),
                ));
            }
            (None, None, _) => None,
            (Some(z), None, true) => Some(ProjectedCrs::TransverseMercator(
                TransverseMercator::utm_from_str(z)
                    .map_err(|e| self.invalid(f("utm_zone"), e.to_string()))?,
            )),
            (None, Some(c), true) => {
                if c.trim().is_empty() {
                    return Err(self.invalid(f("crs"), "expected a CRS, got an empty string"));
                }
                Some(ProjectedCrs::from_crs_str(c))
            }
        };
        let orthometric = self.choice(
            f("heights"),
            r.heights,
            false,
            &[("ellipsoidal", false), ("orthometric", true)],
        )?;
        if !heights_allowed {
            for (k, set) in [
                ("heights", r.heights.is_some()),
                ("geoid_undulation_m", r.geoid_undulation_m.is_some()),
                ("geoid_grid", r.geoid_grid.is_some()),
            ] {
                if set {
                    return Err(self.invalid(
                        f(k),
                        format!(
                            "`{k}` is only for geodetic or projected coordinates, see `{kind_key}`"
                        ),
                    ));
                }
            }
        }
        let heights = match (orthometric, r.geoid_undulation_m, r.geoid_grid) {
            (false, None, None) => HeightReference::Ellipsoidal,
            (false, Some(_), _) | (false, _, Some(_)) => {
                let k = if r.geoid_undulation_m.is_some() {
                    "geoid_undulation_m"
                } else {
                    "geoid_grid"
                };
                return Err(self.invalid(
                    f(k),
                    format!("`{k}` is for orthometric heights: add heights = \"orthometric\""),
                ));
            }
            (true, Some(_), Some(_)) => {
                return Err(self.invalid(
                    f("geoid_grid"),
                    "give either `geoid_undulation_m` or `geoid_grid`, not both",
                ))
            }
            (true, None, None) => {
                return Err(self.invalid(
                    f("heights"),
                    "orthometric heights need `geoid_undulation_m` (a constant N, h = H + N) or `geoid_grid` (a PROJ geoid grid, `proj` feature)",
                ))
            }
            (true, Some(n), None) => {
                let n = self.finite(f("geoid_undulation_m"), n)?;
                if n.abs() > 150.0 {
                    return Err(self.invalid(
                        f("geoid_undulation_m"),
                        format!("expected |N| ≤ 150 m (the geoid is within about ±110 m of WGS84), got {n}"),
                    ));
                }
                HeightReference::ConstantUndulation { undulation_m: n }
            }
            (true, None, Some(g)) => HeightReference::GeoidGrid {
                path: self.existing(f("geoid_grid"), g)?,
            },
        };
        let reference = PositionReference { crs, heights };
        if let Err(e) = reference.converter() {
            let k = match &e {
                ProjectionError::NeedsProj { what } | ProjectionError::ProjCreate { what, .. }
                    if what.starts_with("geoid") =>
                {
                    "geoid_grid"
                }
                _ => "crs",
            };
            return Err(self.invalid(f(k), e.to_string()));
        }
        Ok(reference)
    }

    fn control(&self, c: &raw::ControlSection) -> Result<ProjectControl, ProjectError> {
        let cf = |k: &str| FieldPath::new("control", k);
        let file = self.existing(cf("file"), &c.file)?;
        let coordinates = self.choice(
            cf("coordinates"),
            c.coordinates.as_deref(),
            ControlCoordinates::Local,
            &[
                ("local", ControlCoordinates::Local),
                ("geodetic", ControlCoordinates::Geodetic),
                ("ecef", ControlCoordinates::Ecef),
                ("projected", ControlCoordinates::Projected),
            ],
        )?;
        let reference = self.reference(
            "control",
            &RawReference {
                utm_zone: c.utm_zone.as_deref(),
                crs: c.crs.as_deref(),
                heights: c.heights.as_deref(),
                geoid_undulation_m: c.geoid_undulation_m,
                geoid_grid: c.geoid_grid.as_deref(),
            },
            coordinates == ControlCoordinates::Projected,
            matches!(
                coordinates,
                ControlCoordinates::Geodetic | ControlCoordinates::Projected
            ),
            "coordinates",
            false,
        )?;
        let control = self.labels(
            cf("control"),
            c.control.as_ref(),
            LabelSet::All,
            &[("all", LabelSet::All), ("all-others", LabelSet::AllOthers)],
        )?;
        let checkpoints = self.labels(
            cf("checkpoints"),
            c.checkpoints.as_ref(),
            LabelSet::Ranges(Vec::new()),
            &[("all-others", LabelSet::AllOthers)],
        )?;
        match (&control, &checkpoints) {
            (LabelSet::AllOthers, LabelSet::AllOthers) => {
                return Err(self.invalid(
                    cf("checkpoints"),
                    "control and checkpoints cannot both be \"all-others\"",
                ))
            }
            (LabelSet::All, cp) if !cp.is_empty() => {
                return Err(self.invalid(
                    cf("checkpoints"),
                    "control = \"all\" leaves no point for checkpoints: list the control labels or use control = \"all-others\"",
                ))
            }
            (LabelSet::Ranges(a), LabelSet::Ranges(b)) => {
                for x in a {
                    if let Some(y) = b
                        .iter()
                        .find(|y| x.start() <= y.end() && y.start() <= x.end())
                    {
                        let l = (*x.start()).max(*y.start());
                        return Err(self.invalid(
                            cf("checkpoints"),
                            format!("label {l} is listed both as control and as checkpoint"),
                        ));
                    }
                }
            }
            _ => {}
        }
        Ok(ProjectControl {
            file,
            coordinates,
            reference,
            control,
            checkpoints,
        })
    }

    /// Validates `[mount]` (`base` None) or a camera's `[camera.mount]` over `base` (keys not
    /// given are taken from `base`; `preset`/`matrix` as a pair).
    fn mount(
        &self,
        m: &raw::MountSection,
        base: Option<&ProjectMount>,
        mf: &dyn Fn(&str) -> FieldPath,
    ) -> Result<ProjectMount, ProjectError> {
        let (c_from_cam, preset) = match (&m.preset, &m.matrix) {
            (Some(_), Some(_)) => {
                return Err(self.invalid(mf("matrix"), "give either `preset` or `matrix`, not both"))
            }
            (None, None) => match base {
                Some(b) => (b.c_from_cam, b.preset.clone()),
                None => return Err(self.invalid(mf("preset"), "give `preset` or `matrix`")),
            },
            (Some(p), None) => {
                let mat = mount_preset(p).ok_or_else(|| {
                    self.invalid(
                        mf("preset"),
                        format!(
                            "unknown mount preset \"{p}\", expected one of {}",
                            MOUNT_PRESETS.map(|(n, _)| n).join(", ")
                        ),
                    )
                })?;
                (mat, Some(p.trim().to_ascii_lowercase()))
            }
            (None, Some(rows)) => {
                if rows.len() != 3 || rows.iter().any(|r| r.len() != 3) {
                    let shape: Vec<String> = rows.iter().map(|r| r.len().to_string()).collect();
                    return Err(self.invalid(
                        mf("matrix"),
                        format!(
                            "expected 3 rows of 3 numbers, got {} rows of [{}] numbers",
                            rows.len(),
                            shape.join(", ")
                        ),
                    ));
                }
                let mat = Matrix3::from_fn(|r, c| rows[r][c]);
                if mat.iter().any(|x| !x.is_finite()) {
                    return Err(self.invalid(mf("matrix"), "expected finite numbers"));
                }
                let ortho = (mat.transpose() * mat - Matrix3::identity()).abs().max();
                let det = mat.determinant();
                if ortho > 1e-6 || (det - 1.0).abs() > 1e-6 {
                    return Err(self.invalid(
                        mf("matrix"),
                        format!(
                            "not a rotation to 1e-6: max |MᵀM − I| = {ortho:.3e}, det M = {det:.9}"
                        ),
                    ));
                }
                (mat, None)
            }
        };
        let dflt = |f: fn(&ProjectMount) -> Vector3<f64>, d: [f64; 3]| {
            base.map_or(d, |b| {
                let v = f(b);
                [v.x, v.y, v.z]
            })
        };
        let boresight_deg = self.vec3(
            mf("boresight_deg"),
            m.boresight_deg.as_ref(),
            dflt(|b| b.boresight_rad.map(f64::to_degrees), [0.0; 3]),
            false,
        )?;
        if boresight_deg.iter().any(|x| x.abs() > 360.0) {
            return Err(self.invalid(mf("boresight_deg"), "expected angles within ±360 degrees"));
        }
        let sigma_deg = self.vec3(
            mf("boresight_sigma_deg"),
            m.boresight_sigma_deg.as_ref(),
            dflt(|b| b.boresight_sigma_rad.map(f64::to_degrees), [1.0; 3]),
            true,
        )?;
        let lever_arm_m = self.vec3(
            mf("lever_arm_m"),
            m.lever_arm_m.as_ref(),
            dflt(|b| b.lever_arm_m, [0.0; 3]),
            false,
        )?;
        if lever_arm_m.iter().any(|x| x.abs() > 1000.0) {
            return Err(self.invalid(mf("lever_arm_m"), "expected components within ±1000 m"));
        }
        let lever_arm_sigma_m = self.vec3(
            mf("lever_arm_sigma_m"),
            m.lever_arm_sigma_m.as_ref(),
            dflt(|b| b.lever_arm_sigma_m, [0.1; 3]),
            true,
        )?;
        let mut free = MountFree::default();
        let default_free = vec!["boresight".to_string()];
        let names = match (&m.free, base) {
            (Some(f), _) => f.as_slice(),
            (None, Some(b)) => {
                free = b.free;
                &[]
            }
            (None, None) => default_free.as_slice(),
        };
        for name in names {
            let t = name.trim().to_ascii_lowercase();
            let (target, which): (&mut [bool; 3], &str) = if let Some(rest) =
                t.strip_prefix("boresight")
            {
                (&mut free.boresight, rest)
            } else if let Some(rest) = t.strip_prefix("lever_arm") {
                (&mut free.lever_arm, rest)
            } else {
                return Err(self.invalid(
                        mf("free"),
                        format!("unknown parameter \"{name}\", expected boresight, boresight_x, boresight_y, boresight_z, lever_arm, lever_arm_x, lever_arm_y, lever_arm_z"),
                    ));
            };
            match which {
                "" => *target = [true; 3],
                "_x" => target[0] = true,
                "_y" => target[1] = true,
                "_z" => target[2] = true,
                _ => {
                    return Err(self.invalid(
                        mf("free"),
                        format!("unknown parameter \"{name}\", expected boresight, boresight_x, boresight_y, boresight_z, lever_arm, lever_arm_x, lever_arm_y, lever_arm_z"),
                    ))
                }
            }
        }
        let keep = |new: Vector3<f64>, old: Option<Vector3<f64>>, given: bool| match old {
            // Inherited values are kept bit for bit (no degree round trip).
            Some(o) if !given => o,
            _ => new.map(f64::to_radians),
        };
        Ok(ProjectMount {
            c_from_cam,
            preset,
            boresight_rad: keep(
                boresight_deg,
                base.map(|b| b.boresight_rad),
                m.boresight_deg.is_some(),
            ),
            boresight_sigma_rad: keep(
                sigma_deg,
                base.map(|b| b.boresight_sigma_rad),
                m.boresight_sigma_deg.is_some(),
            ),
            lever_arm_m,
            lever_arm_sigma_m,
            free,
        })
    }

    fn adjustment(&self, a: &raw::AdjustmentSection) -> Result<ProjectAdjustment, ProjectError> {
        let af = |k: &str| FieldPath::new("adjustment", k);
        let method = self.choice(
            af("method"),
            a.method.as_deref(),
            Method::Integrated,
            &[
                ("integrated", Method::Integrated),
                ("two-step", Method::TwoStep),
            ],
        )?;
        let scale = self.finite(af("robust_scale"), a.robust_scale.unwrap_or(3.0))?;
        if scale <= 0.0 {
            return Err(self.invalid(af("robust_scale"), format!("must be > 0, got {scale}")));
        }
        let robust_loss = self.choice(
            af("robust_loss"),
            a.robust_loss.as_deref(),
            RobustLoss::None,
            &[
                ("none", RobustLoss::None),
                ("huber", RobustLoss::Huber { scale }),
                ("cauchy", RobustLoss::Cauchy { scale }),
            ],
        )?;
        if robust_loss == RobustLoss::None && a.robust_scale.is_some() {
            return Err(self.invalid(
                af("robust_scale"),
                "`robust_scale` needs a robust_loss other than \"none\"",
            ));
        }
        let time_latency_s = self.finite(af("time_latency_s"), a.time_latency_s.unwrap_or(0.0))?;
        if time_latency_s.abs() > 10.0 {
            return Err(self.invalid(
                af("time_latency_s"),
                format!("expected |latency| ≤ 10 s, got {time_latency_s}"),
            ));
        }
        let max_iterations = match a.max_iterations {
            None => 50,
            Some(n) if (1..=10_000).contains(&n) => u32::try_from(n).unwrap_or(50),
            Some(n) => {
                return Err(
                    self.invalid(af("max_iterations"), format!("expected 1 … 10000, got {n}"))
                )
            }
        };
        let pos_correlation_time_s = self.finite(
            af("pos_correlation_time_s"),
            a.pos_correlation_time_s.unwrap_or(0.0),
        )?;
        if pos_correlation_time_s < 0.0 {
            return Err(self.invalid(
                af("pos_correlation_time_s"),
                format!("must be ≥ 0, got {pos_correlation_time_s}"),
            ));
        }
        Ok(ProjectAdjustment {
            method,
            robust_loss,
            data_snooping: a.data_snooping.unwrap_or(false),
            gnss_strip_offsets: a.gnss_strip_offsets.unwrap_or(false),
            time_latency_s,
            time_latency_free: a.time_latency_free.unwrap_or(false),
            max_iterations,
            pos_correlation_time_s,
        })
    }

    fn outputs(&self, o: &raw::OutputsSection) -> Result<ProjectOutputs, ProjectError> {
        let of = |k: &str| FieldPath::new("outputs", k);
        let mut formats = Vec::new();
        match &o.formats {
            None => formats.push(CameraFormat::OpenCvYaml),
            Some(list) => {
                for s in list {
                    let f = CameraFormat::from_name(s).ok_or_else(|| {
                        self.invalid(
                            of("formats"),
                            format!(
                                "unknown format \"{s}\", expected one of opencv, {}",
                                CameraFormat::ALL.map(CameraFormat::name).join(", ")
                            ),
                        )
                    })?;
                    if formats.contains(&f) {
                        return Err(self.invalid(of("formats"), format!("\"{s}\" is listed twice")));
                    }
                    formats.push(f);
                }
            }
        }
        Ok(ProjectOutputs {
            formats,
            report: o.report.unwrap_or(true),
        })
    }
}
