//! The project file as written: serde structs mirroring the TOML tables one to one.
//!
//! Every struct rejects unknown keys (`deny_unknown_fields`), so a misspelt key is an error
//! naming it. Values are kept loose here (strings for choices, `Vec<f64>` for fixed-size
//! vectors) so that [`super::Project`] validation can give errors that name the field and say
//! what was expected (`expected 3 numbers, got 2`); see `docs/project-file.md` for the full
//! description of every key, its unit and its default.

use crate::pos::CsvColumn;
use serde::Deserialize;

/// The whole file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProjectFile {
    /// `[project]`: name, mapping-frame origin, output folder.
    pub project: ProjectSection,
    /// `[[camera]]`: one entry per camera (at least one).
    #[serde(default)]
    pub camera: Vec<CameraSection>,
    /// `[pos]`: trajectory and exposure times (needed when the boresight or lever arm is free).
    pub pos: Option<PosSection>,
    /// `[control]`: the cage / control-point file and which points are control or checkpoints.
    pub control: Option<ControlSection>,
    /// `[mount]`: nominal mount, boresight angles, lever arm.
    pub mount: MountSection,
    /// `[adjustment]`: solver options (all have defaults).
    #[serde(default)]
    pub adjustment: AdjustmentSection,
    /// `[outputs]`: result formats (all have defaults).
    #[serde(default)]
    pub outputs: OutputsSection,
}

/// `[project]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProjectSection {
    /// Free-form project name (non-empty).
    pub name: String,
    /// Origin of the local ENU mapping frame (WGS84).
    pub origin: OriginSection,
    /// Folder for results, relative to the project file's folder. Default `out`.
    pub output_dir: Option<String>,
}

/// `[project] origin = { lat_deg, lon_deg, h_m }`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OriginSection {
    /// WGS84 geodetic latitude, degrees, north positive, in [−90, 90].
    pub lat_deg: f64,
    /// WGS84 longitude, degrees, east positive.
    pub lon_deg: f64,
    /// Ellipsoidal height, m.
    pub h_m: f64,
}

/// One `[[camera]]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSection {
    /// Camera id, unique in the project (referenced by results and reports).
    pub id: String,
    /// Initial camera file (calibration to start from).
    pub initial: String,
    /// Format of `initial`: `opencv-yaml`, `opencv-xml`, `mrcal`, `metashape`, `colmap`,
    /// `json`. Default: detected from the content and extension.
    pub format: Option<String>,
    /// Images: `{ folder, glob }` or `{ list = [...] }`. Exclusive with `observations`.
    pub images: Option<ImagesSection>,
    /// Detection output JSON (the contract of DESIGN.md). Exclusive with `images`.
    pub observations: Option<String>,
    /// Coded-target family: `metashape12`, `metashape14`, `metashape16`, `metashape20`,
    /// `aicon12`, `aicon14`.
    pub family: String,
    /// Intrinsics held fixed: parameter names of the camera's model (`fx`, `k3`, `K1`, …),
    /// group names (`focal`, `principal_point`, `radial`, `tangential`, `thin_prism`, `tilt`,
    /// `affinity`) or `all`. Default: none fixed.
    #[serde(default)]
    pub fix: Vec<String>,
    /// This camera's own mount (`[camera.mount]` after its `[[camera]]`, or an inline
    /// table): any key of `[mount]`; keys not given are taken from `[mount]` (`preset` and
    /// `matrix` as a pair). For several cameras on one IMU (oblique rigs).
    pub mount: Option<MountSection>,
}

/// `images = { folder = "...", glob = "*.jpg" }` or `images = { list = ["a.jpg"] }`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImagesSection {
    /// Image folder (with `glob`).
    pub folder: Option<String>,
    /// File-name pattern in `folder`: `*` any run of characters, `?` one character.
    /// Default `*`.
    pub glob: Option<String>,
    /// Explicit list of image files (exclusive with `folder`).
    pub list: Option<Vec<String>>,
}

/// `[pos]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PosSection {
    /// GPS week of the flight (0 = January 1980), for sources that give seconds of week.
    pub gps_week: Option<i64>,
    /// `[pos.trajectory]`.
    pub trajectory: TrajectorySection,
    /// `[pos.exposure]`.
    pub exposure: ExposureSection,
}

/// `[pos.trajectory]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrajectorySection {
    /// Applanix SBET file (exclusive with `csv`).
    pub sbet: Option<String>,
    /// Applanix SMRMSG accuracy file for the SBET (optional).
    pub smrmsg: Option<String>,
    /// Text trajectory (exclusive with `sbet`), read with `columns`.
    pub csv: Option<String>,
    /// Column mapping of `csv`.
    pub columns: Option<TrajectoryColumnsSection>,
    /// UTM zone of `easting`/`northing` columns, `"33N"` / `"56S"` (hemisphere letter).
    pub utm_zone: Option<String>,
    /// CRS of `easting`/`northing` columns for PROJ (`"EPSG:25833"`); needs the `proj`
    /// feature unless it is a WGS84 UTM code (`EPSG:326zz`/`327zz`).
    pub crs: Option<String>,
    /// Whether the heading column is a `true` heading (default) or a `grid` heading (from
    /// grid north of `utm_zone`/`crs`, corrected by the meridian convergence).
    pub heading_reference: Option<String>,
    /// `ellipsoidal` (default) or `orthometric` heights (with `geoid_undulation_m` or
    /// `geoid_grid`).
    pub heights: Option<String>,
    /// Constant geoid undulation N, m (h = H + N).
    pub geoid_undulation_m: Option<f64>,
    /// Geoid grid file for PROJ (GTX, GeoTIFF), relative to the project file (`proj` feature).
    pub geoid_grid: Option<String>,
}

/// `[pos.trajectory.columns]`: columns by 0-based index or header name.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrajectoryColumnsSection {
    /// GPS seconds of week.
    pub time: CsvColumn,
    /// Latitude (with `lon`).
    pub lat: Option<CsvColumn>,
    /// Longitude (with `lat`).
    pub lon: Option<CsvColumn>,
    /// Projected easting, m (with `northing`).
    pub easting: Option<CsvColumn>,
    /// Projected northing, m (with `easting`).
    pub northing: Option<CsvColumn>,
    /// Local ENU x (east), m (with `y`).
    pub x: Option<CsvColumn>,
    /// Local ENU y (north), m (with `x`).
    pub y: Option<CsvColumn>,
    /// Ellipsoidal height or local z (up), m.
    pub height: CsvColumn,
    /// Roll.
    pub roll: CsvColumn,
    /// Pitch.
    pub pitch: CsvColumn,
    /// True heading.
    pub heading: CsvColumn,
    /// `degrees` (default) or `radians`, for lat/lon and the attitude.
    pub angle_unit: Option<String>,
    /// `comma` (default), `semicolon`, `tab`, `whitespace`.
    pub delimiter: Option<String>,
    /// Whether the first line holds column names. Default true.
    pub header: Option<bool>,
    /// Lines skipped at the top. Default 0.
    pub skip_lines: Option<usize>,
}

/// `[pos.exposure]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExposureSection {
    /// `events` (an event CSV) or `exif` (image time stamps).
    pub source: String,
    /// Event CSV (source `events`).
    pub csv: Option<String>,
    /// Image-name column of the event CSV. Default 0.
    pub image_column: Option<CsvColumn>,
    /// Time column of the event CSV. Default 1.
    pub time_column: Option<CsvColumn>,
    /// Clock offset added to every exposure time, s. Default 0.
    pub clock_offset_s: Option<f64>,
    /// EXIF: camera local time − UTC, s, when the image has no `OffsetTimeOriginal`.
    /// Default 0.
    pub utc_offset_s: Option<f64>,
    /// EXIF: GPS − UTC leap seconds. Default: from the leap-second table.
    pub leap_s: Option<i64>,
}

/// `[control]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControlSection {
    /// Cage / control-point file (TOML, see `src/cage`).
    pub file: String,
    /// `local` (default), `geodetic`, `ecef` or `projected`.
    pub coordinates: Option<String>,
    /// UTM zone of `projected` coordinates, `"33N"` / `"56S"` (hemisphere letter).
    pub utm_zone: Option<String>,
    /// CRS of `projected` coordinates for PROJ (`"EPSG:25833"`); needs the `proj` feature
    /// unless it is a WGS84 UTM code (`EPSG:326zz`/`327zz`).
    pub crs: Option<String>,
    /// `ellipsoidal` (default) or `orthometric` heights of `geodetic`/`projected` points.
    pub heights: Option<String>,
    /// Constant geoid undulation N, m (h = H + N).
    pub geoid_undulation_m: Option<f64>,
    /// Geoid grid file for PROJ (GTX, GeoTIFF), relative to the project file (`proj` feature).
    pub geoid_grid: Option<String>,
    /// Control labels: `"all"`, or a list of integers and `"a-b"` ranges. Default `"all"`.
    pub control: Option<RawLabels>,
    /// Checkpoint labels: a list, or `"all-others"`. Default none.
    pub checkpoints: Option<RawLabels>,
}

/// A label selection as written.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum RawLabels {
    /// `"all"` or `"all-others"`.
    Keyword(String),
    /// A list of labels and ranges.
    List(Vec<RawLabel>),
}

/// One list item: a label or a `"a-b"` range.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum RawLabel {
    /// A label.
    Number(i64),
    /// `"a-b"` (inclusive) or a single label as a string.
    Text(String),
}

/// `[mount]` (and a camera's own `[camera.mount]`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MountSection {
    /// Named nominal mount (exclusive with `matrix`).
    pub preset: Option<String>,
    /// Nominal mount M, 3 rows of 3 (row-major), `v_c = M · v_cam` (exclusive with `preset`).
    pub matrix: Option<Vec<Vec<f64>>>,
    /// Initial boresight angles Θx, Θy, Θz, degrees. Default 0, 0, 0.
    pub boresight_deg: Option<Vec<f64>>,
    /// A-priori σ of the boresight angles, degrees. Default 1, 1, 1.
    pub boresight_sigma_deg: Option<Vec<f64>>,
    /// Initial lever arm in the body frame, m. Default 0, 0, 0.
    pub lever_arm_m: Option<Vec<f64>>,
    /// A-priori σ of the lever arm, m. Default 0.1, 0.1, 0.1.
    pub lever_arm_sigma_m: Option<Vec<f64>>,
    /// Free mount parameters. Default `["boresight"]`.
    pub free: Option<Vec<String>>,
}

/// `[adjustment]`.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AdjustmentSection {
    /// `integrated` (default) or `two-step`.
    pub method: Option<String>,
    /// `none` (default), `huber`, `cauchy`.
    pub robust_loss: Option<String>,
    /// Scale of the robust loss in units of the observation σ. Default 3.
    pub robust_scale: Option<f64>,
    /// Baarda data snooping of the image observations. Default false.
    pub data_snooping: Option<bool>,
    /// One GNSS position offset per strip. Default false.
    pub gnss_strip_offsets: Option<bool>,
    /// Initial camera time latency, s. Default 0.
    pub time_latency_s: Option<f64>,
    /// Whether the time latency is estimated. Default false.
    pub time_latency_free: Option<bool>,
    /// Iteration limit. Default 50.
    pub max_iterations: Option<i64>,
    /// Correlation time of the POS errors, s (0: independent). Default 0.
    pub pos_correlation_time_s: Option<f64>,
}

/// `[outputs]`.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputsSection {
    /// Camera formats written: `opencv`, `opencv-xml`, `mrcal`, `metashape`, `colmap`,
    /// `json`. Default `["opencv"]`.
    pub formats: Option<Vec<String>>,
    /// Whether the HTML report is written. Default true.
    pub report: Option<bool>,
}
