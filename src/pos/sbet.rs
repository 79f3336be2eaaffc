//! Applanix SBET ("smoothed best estimate of trajectory") files.
//!
//! Layout (Applanix POSPac; also PDAL `readers.sbet`): no header, little-endian records of 17
//! `f64` (136 bytes), typically at 200 Hz:
//!
//! | # | field | unit |
//! | --- | --- | --- |
//! | 1 | GPS time | s of the GPS week |
//! | 2, 3 | latitude, longitude (WGS84) | rad |
//! | 4 | ellipsoidal height | m |
//! | 5, 6, 7 | velocity east, north, up | m/s |
//! | 8, 9 | roll, pitch | rad |
//! | 10 | platform heading (wander-azimuth frame) | rad |
//! | 11 | wander angle | rad |
//! | 12–14 | body acceleration x, y, z | m/s² |
//! | 15–17 | body angular rate x, y, z | rad/s |
//!
//! The true heading is `platform_heading − wander_angle`
//! ([`SbetRecord::true_heading_rad`]). The sign is pinned by the test file
//! `tests/data/format_references/sbet_excerpt.out` (wander angle ≈ 33°): the true heading it
//! gives agrees with the ground track from successive positions within the crab angle, the
//! other sign is 66° off. The velocity order east/north/up is pinned the same way, against
//! the position differences.

use std::io::Read;
use std::path::{Path, PathBuf};

use nalgebra::Vector3;

use super::binary::{check_finite, decode_all, encode, read_file, RecordStream};
use super::PosError;
use crate::geom::wrap_two_pi;

/// Bytes per SBET record (17 × 8).
pub const SBET_RECORD_LEN: usize = 136;

/// Field names of an SBET record in file order (used in error messages).
pub const SBET_FIELDS: [&str; 17] = [
    "time_s",
    "lat_rad",
    "lon_rad",
    "height_m",
    "vel_east_m_s",
    "vel_north_m_s",
    "vel_up_m_s",
    "roll_rad",
    "pitch_rad",
    "platform_heading_rad",
    "wander_rad",
    "acc_x_m_s2",
    "acc_y_m_s2",
    "acc_z_m_s2",
    "rate_x_rad_s",
    "rate_y_rad_s",
    "rate_z_rad_s",
];

/// One SBET record, fields exactly as stored (no unit conversion is needed: SBET is SI and
/// radians throughout).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SbetRecord {
    /// GPS seconds of the week, s.
    pub time_s: f64,
    /// WGS84 geodetic latitude, rad.
    pub lat_rad: f64,
    /// WGS84 longitude, rad (east positive).
    pub lon_rad: f64,
    /// Height above the WGS84 ellipsoid, m.
    pub height_m: f64,
    /// Velocity towards east, m/s.
    pub vel_east_m_s: f64,
    /// Velocity towards north, m/s.
    pub vel_north_m_s: f64,
    /// Velocity upwards, m/s.
    pub vel_up_m_s: f64,
    /// Roll of the body frame, rad.
    pub roll_rad: f64,
    /// Pitch of the body frame, rad.
    pub pitch_rad: f64,
    /// Heading in the wander-azimuth frame, rad; see [`SbetRecord::true_heading_rad`].
    pub platform_heading_rad: f64,
    /// Wander angle of the wander-azimuth frame, rad.
    pub wander_rad: f64,
    /// Body-frame acceleration x, y, z, m/s².
    pub acc_body_m_s2: Vector3<f64>,
    /// Body-frame angular rate x, y, z, rad/s.
    pub rate_body_rad_s: Vector3<f64>,
}

impl SbetRecord {
    /// The record from its 17 values in file order.
    #[must_use]
    pub fn from_array(v: &[f64; 17]) -> Self {
        Self {
            time_s: v[0],
            lat_rad: v[1],
            lon_rad: v[2],
            height_m: v[3],
            vel_east_m_s: v[4],
            vel_north_m_s: v[5],
            vel_up_m_s: v[6],
            roll_rad: v[7],
            pitch_rad: v[8],
            platform_heading_rad: v[9],
            wander_rad: v[10],
            acc_body_m_s2: Vector3::new(v[11], v[12], v[13]),
            rate_body_rad_s: Vector3::new(v[14], v[15], v[16]),
        }
    }

    /// The 17 values in file order; inverse of [`SbetRecord::from_array`].
    #[must_use]
    pub fn to_array(&self) -> [f64; 17] {
        [
            self.time_s,
            self.lat_rad,
            self.lon_rad,
            self.height_m,
            self.vel_east_m_s,
            self.vel_north_m_s,
            self.vel_up_m_s,
            self.roll_rad,
            self.pitch_rad,
            self.platform_heading_rad,
            self.wander_rad,
            self.acc_body_m_s2.x,
            self.acc_body_m_s2.y,
            self.acc_body_m_s2.z,
            self.rate_body_rad_s.x,
            self.rate_body_rad_s.y,
            self.rate_body_rad_s.z,
        ]
    }

    /// True heading (clockwise from true north), `platform_heading − wander_angle`, wrapped to
    /// [0, 2π) rad.
    #[must_use]
    pub fn true_heading_rad(&self) -> f64 {
        wrap_two_pi(self.platform_heading_rad - self.wander_rad)
    }

    /// Velocity east, north, up, m/s.
    #[must_use]
    pub fn velocity_enu_m_s(&self) -> Vector3<f64> {
        Vector3::new(self.vel_east_m_s, self.vel_north_m_s, self.vel_up_m_s)
    }
}

fn checked(
    values: &[f64; 17],
    path: &Path,
    record: u64,
    byte_offset: u64,
) -> Result<SbetRecord, PosError> {
    check_finite(values, &SBET_FIELDS, path, "SBET", record, byte_offset)?;
    Ok(SbetRecord::from_array(values))
}

/// Streaming SBET reader: an iterator over the records of any [`Read`] (wrap files in a
/// [`std::io::BufReader`]).
///
/// Each item is a record or an error. A record with a non-finite field yields
/// [`PosError::NonFinite`] and the iteration may continue with the next record; a partial
/// record at the end yields [`PosError::Truncated`] (with its byte offset) and ends the
/// iteration, as does an I/O error.
pub struct SbetReader<R> {
    stream: RecordStream<R, 17>,
}

impl<R: Read> SbetReader<R> {
    /// A reader over `inner`; `path` is only used to name the source in errors.
    pub fn new(inner: R, path: impl Into<PathBuf>) -> Self {
        Self {
            stream: RecordStream {
                inner,
                path: path.into(),
                format: "SBET",
                record: 0,
                done: false,
            },
        }
    }
}

impl SbetReader<std::io::BufReader<std::fs::File>> {
    /// Opens `path` for streaming.
    ///
    /// # Errors
    /// [`PosError::Io`] when the file cannot be opened.
    pub fn open(path: &Path) -> Result<Self, PosError> {
        let f = std::fs::File::open(path).map_err(|source| PosError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Ok(Self::new(std::io::BufReader::new(f), path))
    }
}

impl<R: Read> Iterator for SbetReader<R> {
    type Item = Result<SbetRecord, PosError>;

    fn next(&mut self) -> Option<Self::Item> {
        let raw = self.stream.next_raw()?;
        Some(raw.and_then(|(rec, off, v)| checked(&v, &self.stream.path, rec, off)))
    }
}

/// Decodes a whole SBET file held in memory; `path` names it in errors.
///
/// # Errors
/// [`PosError::Truncated`] when `bytes.len()` is not a multiple of 136 (naming the byte offset
/// of the partial record); [`PosError::NonFinite`] for the first record with a NaN or infinite
/// field.
pub fn parse_sbet(bytes: &[u8], path: &Path) -> Result<Vec<SbetRecord>, PosError> {
    decode_all::<17>(bytes, path, "SBET")?
        .iter()
        .enumerate()
        .map(|(i, v)| checked(v, path, i as u64, (i * SBET_RECORD_LEN) as u64))
        .collect()
}

/// Reads a whole SBET file.
///
/// # Errors
/// [`PosError::Io`] when it cannot be read; otherwise as [`parse_sbet`].
pub fn read_sbet(path: &Path) -> Result<Vec<SbetRecord>, PosError> {
    parse_sbet(&read_file(path)?, path)
}

/// Streams an SBET file and keeps only the records with `start_s ≤ time ≤ end_s` (plus the
/// one just before and the one just after, so that interpolation over the whole window is
/// possible): the way to read a flight-long 200 Hz file for a few minutes of images without
/// holding it all in memory. Records with non-finite fields before the first kept record are
/// skipped; later ones are an error.
///
/// # Errors
/// [`PosError::Io`] when the file cannot be read; [`PosError::Truncated`] for a partial
/// record; [`PosError::NonFinite`] for a non-finite field of a kept record.
pub fn read_sbet_window(
    path: &Path,
    start_s: f64,
    end_s: f64,
) -> Result<Vec<SbetRecord>, PosError> {
    let mut out: Vec<SbetRecord> = Vec::new();
    let mut before: Option<SbetRecord> = None;
    for item in SbetReader::open(path)? {
        let rec = match item {
            Ok(r) => r,
            Err(PosError::NonFinite { .. }) if out.is_empty() => continue,
            Err(e) => return Err(e),
        };
        if rec.time_s < start_s {
            before = Some(rec);
            continue;
        }
        if let Some(b) = before.take() {
            out.push(b);
        }
        out.push(rec);
        if rec.time_s > end_s {
            break;
        }
    }
    if out.is_empty() {
        out.extend(before);
    }
    Ok(out)
}

/// Encodes records as SBET bytes (inverse of [`parse_sbet`]; values are written bit-exactly).
#[must_use]
pub fn encode_sbet(records: &[SbetRecord]) -> Vec<u8> {
    let mut out = Vec::with_capacity(records.len() * SBET_RECORD_LEN);
    for r in records {
        encode(&r.to_array(), &mut out);
    }
    out
}

/// Writes records as an SBET file, atomically.
///
/// # Errors
/// [`PosError::Write`] when `path` exists and `force` is false, or on an I/O failure.
pub fn write_sbet(path: &Path, records: &[SbetRecord], force: bool) -> Result<(), PosError> {
    crate::io_util::write_atomic(path, &encode_sbet(records), force)?;
    Ok(())
}
