//! Position and orientation (POS) data of the IMU body: reading and writing trajectories,
//! exposure times, and interpolation at the exposure time.
//!
//! | submodule | what |
//! | --- | --- |
//! | [`sbet`] | Applanix SBET (smoothed best estimate of trajectory), 17 little-endian `f64` per record |
//! | [`smrmsg`] | Applanix SMRMSG accuracy file, 10 little-endian `f64` per record (attitude σ in arc-minutes on disk) |
//! | [`csv`] | delimited text trajectories with a configurable column mapping |
//! | [`projection`] | transverse Mercator / UTM (inverse for projected trajectories, meridian convergence) |
//! | [`time`] | civil date-time arithmetic, UTC ↔ GPS time (weeks, seconds of week, leap seconds), EXIF time strings |
//! | [`events`] | exposure times from an event CSV or from EXIF |
//! | [`trajectory`] | the in-memory trajectory and its interpolation at an exposure time ([`PosSample`]) |
//!
//! ## Conventions
//! - **Time** of trajectory records, σ records and exposure events: GPS seconds of the GPS week
//!   (`time_s`), as in SBET files. All times of one trajectory share one base; a trajectory
//!   that crosses the end of a GPS week must be given in a continuous base (seconds past the
//!   start of the first week, i.e. values above 604 800 s), see [`time::GpsTime`].
//! - **Position**: WGS84 geodetic latitude/longitude in radians and ellipsoidal height in metres
//!   ([`crate::geom::Geodetic`]).
//! - **Velocity**: east, north, up in the local level frame at the vehicle, m/s.
//! - **Attitude**: roll, pitch, *true* heading of the body frame (x forward, y right, z down)
//!   in the local NED frame at the vehicle, radians:
//!   `C_ned_from_body = Rz(heading)·Ry(pitch)·Rx(roll)` ([`crate::geom::ned_from_body_rph`]).
//!   SBET files store the *platform* heading of a wander-azimuth frame; the true heading is
//!   `platform_heading − wander_angle` ([`sbet::SbetRecord::true_heading_rad`]).
//! - **σ**: one standard deviation; position σ in metres along north/east/down, attitude σ in
//!   radians inside the crate (SMRMSG stores arc-minutes, converted at the boundary).
//!
//! ## Example
//! ```
//! use boresight::pos::sbet::{encode_sbet, parse_sbet};
//! use boresight::pos::{SbetRecord, Trajectory};
//! use std::path::Path;
//!
//! // Two SBET records 1 s apart, flying east at 60 m/s, wander angle 30°.
//! let mut a = [0.0; 17];
//! a[0] = 226_926.0; // GPS seconds of week
//! a[1] = 44.19_f64.to_radians();
//! a[2] = (-79.85_f64).to_radians();
//! a[3] = 855.0;
//! a[4] = 60.0; // east velocity, m/s
//! a[9] = 120_f64.to_radians(); // platform heading
//! a[10] = 30_f64.to_radians(); // wander angle: true heading = 120° − 30° = 90°
//! let mut b = a;
//! b[0] += 1.0;
//! b[2] += 60.0 / (6_388_000.0 * 44.19_f64.to_radians().cos());
//! let bytes = encode_sbet(&[SbetRecord::from_array(&a), SbetRecord::from_array(&b)]);
//! let records = parse_sbet(&bytes, Path::new("sbet_demo.out"))?;
//! let trajectory = Trajectory::from_sbet(&records, "sbet_demo.out")?;
//! let s = trajectory.sample_at(226_926.5, "IMG_0001.JPG")?;
//! assert!((s.heading_rad.to_degrees() - 90.0).abs() < 1e-6);
//! assert!((s.velocity_enu_m_s.x - 60.0).abs() < 0.05); // about 60 m/s east
//! // Outside the trajectory: an error naming the image.
//! let err = trajectory.sample_at(226_930.0, "IMG_0002.JPG").unwrap_err();
//! assert!(err.to_string().contains("IMG_0002.JPG"));
//! # Ok::<(), boresight::pos::PosError>(())
//! ```
//!
//! Every reader names the file and the record (binary files: 0-based record index and byte
//! offset) or the 1-based line and column (text files) of bad input; every writer writes
//! atomically through [`crate::io_util::write_atomic`].

use std::path::PathBuf;

mod binary;
pub mod csv;
pub mod events;
pub mod projection;
pub mod sbet;
pub mod smrmsg;
pub mod time;
pub mod trajectory;

pub use csv::{AngleUnit, CsvColumn, CsvColumns, CsvFormat, CsvPositionColumns, Delimiter};
pub use events::ExposureEvent;
pub use sbet::SbetRecord;
pub use smrmsg::{PosSigma, SmrmsgRecord};
pub use time::{CivilDateTime, GpsTime};
pub use trajectory::{PosSample, Trajectory, TrajectorySample};

/// Errors of the `pos` module. Every variant names the file (when there is one) and the
/// record, line, column or field that is at fault.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PosError {
    /// The file could not be opened or read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file being read.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A binary file ends inside a record (its size is not a multiple of the record size).
    #[error(
        "{path}: truncated {format} record {record} at byte offset {byte_offset}: \
         {found} of {record_len} bytes"
    )]
    Truncated {
        /// The file being read.
        path: PathBuf,
        /// The format (`"SBET"`, `"SMRMSG"`).
        format: &'static str,
        /// 0-based index of the truncated record.
        record: u64,
        /// Byte offset of the start of the truncated record.
        byte_offset: u64,
        /// Bytes per record.
        record_len: usize,
        /// Bytes present.
        found: usize,
    },
    /// A field holds NaN or ±infinity.
    #[error("{path}: {format} record {record} (byte offset {byte_offset}): field {field} is not finite ({value})")]
    NonFinite {
        /// The file being read (or `<memory>`).
        path: PathBuf,
        /// The format (`"SBET"`, `"SMRMSG"`, `"trajectory"`).
        format: &'static str,
        /// 0-based index of the record.
        record: u64,
        /// Byte offset of the start of the record (0 for in-memory data).
        byte_offset: u64,
        /// The field name.
        field: &'static str,
        /// The value found.
        value: f64,
    },
    /// A finite value outside its domain (e.g. a latitude beyond ±90°).
    #[error("{source_name}: record {record}: {field} = {value} is outside {expected}")]
    BadValue {
        /// The file or data set.
        source_name: String,
        /// 0-based index of the record.
        record: usize,
        /// The field name.
        field: &'static str,
        /// The value found.
        value: f64,
        /// The accepted range.
        expected: &'static str,
    },
    /// A text file has a bad value.
    #[error("{path}:{line}: column {column} ({field}): {message}")]
    Text {
        /// The file being read (or `<memory>`).
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// 1-based column number (0 when the error concerns the whole line).
        column: usize,
        /// The name of the field expected in that column.
        field: String,
        /// What is wrong.
        message: String,
    },
    /// A column named in the mapping does not exist in the header line.
    #[error("{path}: header line {line}: no column named {name:?} (columns: {available})")]
    UnknownColumn {
        /// The file being read.
        path: PathBuf,
        /// 1-based line number of the header line.
        line: usize,
        /// The column name asked for.
        name: String,
        /// The column names present, comma-separated.
        available: String,
    },
    /// The column mapping or a format option is inconsistent.
    #[error("invalid configuration: {field}: {message}")]
    Config {
        /// The option at fault.
        field: String,
        /// What is wrong.
        message: String,
    },
    /// A date-time or time-offset string could not be parsed.
    #[error("cannot parse {field} {text:?}: {message}")]
    TimeParse {
        /// The field (`"DateTimeOriginal"`, `"SubSecTimeOriginal"`, `"OffsetTimeOriginal"`, ...).
        field: &'static str,
        /// The text found.
        text: String,
        /// What is wrong.
        message: String,
    },
    /// A date-time precedes the GPS epoch 1980-01-06T00:00:00 UTC.
    #[error("{what} lies before the GPS epoch 1980-01-06")]
    BeforeGpsEpoch {
        /// A description of the date-time.
        what: String,
    },
    /// An image could not be read for its EXIF time.
    #[error("{path}: cannot read EXIF: {message}")]
    Exif {
        /// The image file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// Trajectory times are not strictly increasing.
    #[error("{source_name}: record {record}: time {time_s} s is not after the previous time {previous_s} s")]
    NotIncreasing {
        /// The file or data set the records came from.
        source_name: String,
        /// 0-based index of the offending record.
        record: usize,
        /// Its time, s.
        time_s: f64,
        /// The previous record's time, s.
        previous_s: f64,
    },
    /// A trajectory needs at least two samples to interpolate.
    #[error("{source_name}: {count} trajectory samples; at least 2 are needed")]
    TooFewSamples {
        /// The file or data set.
        source_name: String,
        /// The number of samples present.
        count: usize,
    },
    /// An exposure time lies outside the time span of the trajectory (or of the σ records).
    #[error(
        "image {image}: exposure time {time_s} s is outside the {what} time span [{start_s} s, {end_s} s]"
    )]
    OutOfRange {
        /// The image whose exposure time was asked for.
        image: String,
        /// `"trajectory"` or `"SMRMSG"`.
        what: &'static str,
        /// The exposure time, s.
        time_s: f64,
        /// First time of the data, s.
        start_s: f64,
        /// Last time of the data, s.
        end_s: f64,
    },
    /// Consecutive attitudes differ by (nearly) 180°, so the interpolation is undefined.
    #[error("image {image}: attitudes at {t0_s} s and {t1_s} s differ by about 180°; cannot interpolate")]
    AmbiguousAttitude {
        /// The image whose exposure time was asked for.
        image: String,
        /// Time of the first bracketing sample, s.
        t0_s: f64,
        /// Time of the second bracketing sample, s.
        t1_s: f64,
    },
    /// Writing an output file failed.
    #[error(transparent)]
    Write(#[from] crate::io_util::OutputError),
}
