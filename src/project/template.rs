//! The commented project template written by `boresight init`.

use crate::io_util::{write_text_atomic, OutputError};
use std::path::Path;

const TEMPLATE: &str = r#"# boresight project file (TOML). Edit the paths, then check it with `boresight init --check FILE`.
# Relative paths are relative to the folder of THIS file, not the current directory.
# Full description of every key: docs/project-file.md. Unknown keys are an error.

[project]
# Free-form project name (required, non-empty).
name = "boresight calibration"
# Origin of the local ENU mapping frame (east, north, up), WGS84 (required):
# lat_deg: geodetic latitude, degrees, north positive, -90 … 90;
# lon_deg: longitude, degrees, east positive; h_m: ellipsoidal height, metres.
origin = { lat_deg = 47.0, lon_deg = 8.0, h_m = 500.0 }
# Folder for results (created when needed). Default "out".
output_dir = "out"

# One [[camera]] table per camera (at least one).
[[camera]]
# Camera id, unique in the project (required).
id = "nadir"
# Initial calibration to start from (required, must exist).
initial = "camera.yml"
# Format of `initial`: opencv-yaml, opencv-xml, mrcal, metashape, colmap, json.
# Default: detected from the content and the extension.
format = "opencv-yaml"
# Images: a folder and a file-name pattern (`*` any run of characters, `?` one character;
# default "*"), sorted by name; or an explicit list: images = { list = ["a.jpg", "b.jpg"] }.
images = { folder = "images", glob = "*.jpg" }
# Instead of `images`: a detection output file from `boresight detect` (JSON).
# observations = "observations.json"
# Coded-target family (required): metashape12, metashape14, metashape16, metashape20,
# aicon12, aicon14.
family = "metashape12"
# Intrinsics held fixed (the others are estimated): parameter names of the camera's model
# (fx, fy, cx, cy, k1, k2, p1, p2, k3, …; Brown: c, xp, yp, K1, …), groups (focal,
# principal_point, radial, tangential, thin_prism, tilt, affinity) or "all". Default [].
fix = ["k3"]
# This camera's own mount, for several cameras on one IMU (oblique rigs): any key of the
# project's mount table below; keys not given are taken from it (`preset`/`matrix` as a
# pair). Write it right after this camera's table, e.g.:
# [camera.mount]
# matrix = [[0, 0, 1], [1, 0, 0], [0, 1, 0]]
# boresight_deg = [0.5, -0.2, 1.0]
# lever_arm_m = [0.05, 0.3, -0.2]
# free = ["boresight", "lever_arm"]

[pos]
# GPS week of the flight (weeks since 1980-01-06), for seconds-of-week time stamps.
# Optional.
gps_week = 2400

[pos.trajectory]
# Applanix SBET file (GPS seconds of week, radians). Give `sbet` or `csv`.
sbet = "sbet.out"
# Applanix SMRMSG accuracy file for the SBET. Optional.
smrmsg = "smrmsg.out"
# Or a text trajectory with its column mapping (0-based index or header name):
# csv = "trajectory.csv"
# columns = { time = "time", lat = "lat", lon = "lon", height = "h", roll = "roll",
#             pitch = "pitch", heading = "heading", angle_unit = "degrees",
#             delimiter = "comma", header = true, skip_lines = 0 }
# (positions may also be easting + northing, m, or local x + y, m, instead of lat + lon)
# For easting + northing: the map projection, a UTM zone ("33N", "56S": the letter is the
# hemisphere) or a CRS (WGS84 UTM "EPSG:326zz"/"EPSG:327zz" built in; any other CRS, e.g.
# "EPSG:25833", needs boresight built with `--features proj`). Positions are converted
# exactly (inverse projection → WGS84 → ECEF → local ENU): no grid scale or convergence.
# utm_zone = "33N"
# crs = "EPSG:25833"
# The heading column: "true" (from true north, default) or "grid" (from grid north of the
# projection; corrected by the meridian convergence γ: true = grid + γ).
# heading_reference = "true"
# Heights of lat/lon or easting/northing positions: "ellipsoidal" (WGS84, default) or
# "orthometric" with a constant geoid undulation N (h = H + N, m) or a geoid grid for PROJ
# (GTX/GeoTIFF, relative to this file; `--features proj`).
# heights = "orthometric"
# geoid_undulation_m = 47.3
# geoid_grid = "/usr/share/proj/egm96_15.gtx"

[pos.exposure]
# Where exposure times come from: "events" (an event CSV: image name, GPS seconds of week)
# or "exif" (the images' DateTimeOriginal/SubSecTimeOriginal).
source = "events"
# Event CSV (source "events").
csv = "events.csv"
# Columns of the event CSV: 0-based index or header name. Defaults 0 and 1.
image_column = 0
time_column = 1
# Added to every exposure time, seconds (camera clock error / trigger delay). Default 0.
clock_offset_s = 0.0
# Source "exif" only: camera local time − UTC in seconds when the image has no
# OffsetTimeOriginal (default 0), and GPS − UTC leap seconds (default: from the table).
# utc_offset_s = 0.0
# leap_s = 18

[control]
# Cage / control-point file (TOML, format of src/cage). Optional section.
file = "cage.toml"
# Coordinates in that file: "local" (ENU at the project origin, m), "geodetic"
# (lat, lon degrees, h m), "ecef" (m) or "projected" (easting, northing, height m in
# `utm_zone` or `crs`). Default "local". Geodetic and projected points are converted
# exactly (inverse projection → WGS84 → ECEF → local ENU).
coordinates = "local"
# For "projected": a UTM zone ("33N", "56S": the letter is the hemisphere), or a CRS
# (WGS84 UTM "EPSG:326zz"/"EPSG:327zz" built in; others need `--features proj`).
# utm_zone = "33N"
# crs = "EPSG:25833"
# Heights of geodetic/projected points: "ellipsoidal" (default) or "orthometric" with a
# constant geoid undulation N (h = H + N, m) or a PROJ geoid grid (`--features proj`).
# heights = "orthometric"
# geoid_undulation_m = 47.3
# geoid_grid = "/usr/share/proj/egm96_15.gtx"
# Control point labels: "all", or a list of labels and "a-b" ranges. Default "all".
control = ["1-20"]
# Checkpoint labels (held out for verification): a list, or "all-others". Default [].
# A label may not be both control and checkpoint.
checkpoints = "all-others"

[mount]
# The mount of every camera (a camera's own [camera.mount] overrides keys of it).
# Nominal mount M, v_c = M · v_cam (body x forward, y right, z down; camera x right,
# y down, z along the view): a preset (nadir-top-forward, nadir-top-backward,
# nadir-top-right, nadir-top-left, forward-looking) or a rotation matrix by rows:
# matrix = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
preset = "nadir-top-forward"
# Initial boresight angles Θx, Θy, Θz, degrees (R_c^b = R1(Θx)·R2(Θy)·R3(Θz)). Default 0.
boresight_deg = [0.0, 0.0, 0.0]
# A-priori σ of the boresight angles, degrees (> 0). Default 1.
boresight_sigma_deg = [1.0, 1.0, 1.0]
# Initial lever arm, camera centre in the body frame, metres. Default 0.
lever_arm_m = [0.0, 0.0, 0.0]
# A-priori σ of the lever arm, metres (> 0). Default 0.1.
lever_arm_sigma_m = [0.1, 0.1, 0.1]
# Estimated mount parameters: boresight, boresight_x/_y/_z, lever_arm, lever_arm_x/_y/_z.
# Default ["boresight"].
free = ["boresight"]

[adjustment]
# "integrated" (one bundle adjustment with boresight and lever arm) or "two-step"
# (needs control points). Default "integrated".
method = "integrated"
# Robust loss on image residuals: "none", "huber", "cauchy". Default "none".
robust_loss = "huber"
# Scale of the robust loss, in units of the observation σ (> 0). Default 3.
robust_scale = 3.0
# Baarda data snooping of image observations (true/false). Default false.
data_snooping = false
# One GNSS position offset per flight strip (true/false). Default false.
gnss_strip_offsets = false
# Initial camera time latency, seconds, and whether it is estimated. Defaults 0, false.
time_latency_s = 0.0
time_latency_free = false
# Iteration limit, 1 … 10000. Default 50.
max_iterations = 50
# Correlation time of the POS errors, seconds (first-order Gauss–Markov weighting of
# consecutive exposures; 0 treats them as independent). Default 0.
pos_correlation_time_s = 0.0

[outputs]
# Calibrated camera formats: opencv, opencv-xml, mrcal, metashape, colmap, json.
# Default ["opencv"].
formats = ["opencv", "mrcal", "metashape", "colmap"]
# Write the HTML report (true/false). Default true.
report = true
"#;

/// The fully commented template project: every key with what it is, its unit and default.
/// It parses as written; [`crate::project::Project::load`] then reports the first input file
/// that does not exist (`camera.yml`, `images/*.jpg`, `sbet.out`, `smrmsg.out`,
/// `events.csv`, `cage.toml`, relative to the project file's folder).
#[must_use]
pub fn template() -> &'static str {
    TEMPLATE
}

/// Writes [`template`] to `path` atomically.
///
/// # Errors
/// [`OutputError::Exists`] when `path` exists and `force` is false; [`OutputError::Io`].
pub fn write_template(path: &Path, force: bool) -> Result<(), OutputError> {
    write_text_atomic(path, TEMPLATE, force)
}
