//! Applanix SMRMSG accuracy files (RMS errors of the smoothed trajectory).
//!
//! Layout (Applanix POSPac, pfmABE `FileRMSOutput.h`; PDAL `readers.smrmsg`): no header,
//! little-endian records of 10 `f64` (80 bytes), typically at 1 Hz:
//! GPS seconds of week; north, east, down position RMS (m); north, east, down velocity RMS
//! (m/s); roll, pitch, heading RMS in **arc-minutes**. (The pfmABE header comment labels the
//! second position field "south"; it is the east component.)
//!
//! Inside the crate the attitude σ are radians ([`PosSigma`]); the conversion happens only in
//! [`SmrmsgRecord::from_array`] / [`SmrmsgRecord::to_array`].

use std::io::Read;
use std::path::{Path, PathBuf};

use super::binary::{check_finite, decode_all, encode, read_file, RecordStream};
use super::PosError;

/// Bytes per SMRMSG record (10 × 8).
pub const SMRMSG_RECORD_LEN: usize = 80;

/// Field names of an SMRMSG record in file order, with their on-disk units.
pub const SMRMSG_FIELDS: [&str; 10] = [
    "time_s",
    "north_rms_m",
    "east_rms_m",
    "down_rms_m",
    "vel_north_rms_m_s",
    "vel_east_rms_m_s",
    "vel_down_rms_m_s",
    "roll_rms_arcmin",
    "pitch_rms_arcmin",
    "heading_rms_arcmin",
];

/// Radians per arc-minute (π / 10 800).
pub const RAD_PER_ARCMIN: f64 = std::f64::consts::PI / 10_800.0;

/// One-σ uncertainties of a trajectory sample. Position and velocity σ along north, east,
/// down; attitude σ in radians.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PosSigma {
    /// Position σ north, m.
    pub north_m: f64,
    /// Position σ east, m.
    pub east_m: f64,
    /// Position σ down, m.
    pub down_m: f64,
    /// Velocity σ north, m/s.
    pub vel_north_m_s: f64,
    /// Velocity σ east, m/s.
    pub vel_east_m_s: f64,
    /// Velocity σ down, m/s.
    pub vel_down_m_s: f64,
    /// Roll σ, rad.
    pub roll_rad: f64,
    /// Pitch σ, rad.
    pub pitch_rad: f64,
    /// Heading σ, rad.
    pub heading_rad: f64,
}

impl PosSigma {
    /// Component-wise linear interpolation `(1 − w)·a + w·b`.
    #[must_use]
    pub fn lerp(a: &Self, b: &Self, w: f64) -> Self {
        let l = |x: f64, y: f64| x + (y - x) * w;
        Self {
            north_m: l(a.north_m, b.north_m),
            east_m: l(a.east_m, b.east_m),
            down_m: l(a.down_m, b.down_m),
            vel_north_m_s: l(a.vel_north_m_s, b.vel_north_m_s),
            vel_east_m_s: l(a.vel_east_m_s, b.vel_east_m_s),
            vel_down_m_s: l(a.vel_down_m_s, b.vel_down_m_s),
            roll_rad: l(a.roll_rad, b.roll_rad),
            pitch_rad: l(a.pitch_rad, b.pitch_rad),
            heading_rad: l(a.heading_rad, b.heading_rad),
        }
    }
}

/// One SMRMSG record: a time and the σ valid at that time (attitude σ in radians).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SmrmsgRecord {
    /// GPS seconds of the week, s.
    pub time_s: f64,
    /// The uncertainties.
    pub sigma: PosSigma,
}

impl SmrmsgRecord {
    /// The record from its 10 on-disk values (attitude RMS in arc-minutes, converted to rad).
    #[must_use]
    pub fn from_array(v: &[f64; 10]) -> Self {
        Self {
            time_s: v[0],
            sigma: PosSigma {
                north_m: v[1],
                east_m: v[2],
                down_m: v[3],
                vel_north_m_s: v[4],
                vel_east_m_s: v[5],
                vel_down_m_s: v[6],
                roll_rad: v[7] * RAD_PER_ARCMIN,
                pitch_rad: v[8] * RAD_PER_ARCMIN,
                heading_rad: v[9] * RAD_PER_ARCMIN,
            },
        }
    }

    /// The 10 on-disk values (attitude in arc-minutes); inverse of [`SmrmsgRecord::from_array`]
    /// up to the rounding of the arc-minute conversion.
    #[must_use]
    pub fn to_array(&self) -> [f64; 10] {
        let s = &self.sigma;
        [
            self.time_s,
            s.north_m,
            s.east_m,
            s.down_m,
            s.vel_north_m_s,
            s.vel_east_m_s,
            s.vel_down_m_s,
            s.roll_rad / RAD_PER_ARCMIN,
            s.pitch_rad / RAD_PER_ARCMIN,
            s.heading_rad / RAD_PER_ARCMIN,
        ]
    }
}

fn checked(
    v: &[f64; 10],
    path: &Path,
    record: u64,
    byte_offset: u64,
) -> Result<SmrmsgRecord, PosError> {
    check_finite(v, &SMRMSG_FIELDS, path, "SMRMSG", record, byte_offset)?;
    Ok(SmrmsgRecord::from_array(v))
}

/// Streaming SMRMSG reader over any [`Read`]; items behave as those of
/// [`super::sbet::SbetReader`] (non-finite records yield an error and iteration may go on; a
/// partial last record or an I/O error ends it).
pub struct SmrmsgReader<R> {
    stream: RecordStream<R, 10>,
}

impl<R: Read> SmrmsgReader<R> {
    /// A reader over `inner`; `path` is only used to name the source in errors.
    pub fn new(inner: R, path: impl Into<PathBuf>) -> Self {
        Self {
            stream: RecordStream {
                inner,
                path: path.into(),
                format: "SMRMSG",
                record: 0,
                done: false,
            },
        }
    }
}

impl SmrmsgReader<std::io::BufReader<std::fs::File>> {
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

impl<R: Read> Iterator for SmrmsgReader<R> {
    type Item = Result<SmrmsgRecord, PosError>;

    fn next(&mut self) -> Option<Self::Item> {
        let raw = self.stream.next_raw()?;
        Some(raw.and_then(|(rec, off, v)| checked(&v, &self.stream.path, rec, off)))
    }
}

/// Decodes a whole SMRMSG file held in memory; `path` names it in errors.
///
/// # Errors
/// [`PosError::Truncated`] when the size is not a multiple of 80 bytes;
/// [`PosError::NonFinite`] for the first record with a NaN or infinite field.
pub fn parse_smrmsg(bytes: &[u8], path: &Path) -> Result<Vec<SmrmsgRecord>, PosError> {
    decode_all::<10>(bytes, path, "SMRMSG")?
        .iter()
        .enumerate()
        .map(|(i, v)| checked(v, path, i as u64, (i * SMRMSG_RECORD_LEN) as u64))
        .collect()
}

/// Reads a whole SMRMSG file.
///
/// # Errors
/// [`PosError::Io`] when it cannot be read; otherwise as [`parse_smrmsg`].
pub fn read_smrmsg(path: &Path) -> Result<Vec<SmrmsgRecord>, PosError> {
    parse_smrmsg(&read_file(path)?, path)
}

/// Encodes records as SMRMSG bytes (attitude σ converted back to arc-minutes).
#[must_use]
pub fn encode_smrmsg(records: &[SmrmsgRecord]) -> Vec<u8> {
    let mut out = Vec::with_capacity(records.len() * SMRMSG_RECORD_LEN);
    for r in records {
        encode(&r.to_array(), &mut out);
    }
    out
}

/// Writes records as an SMRMSG file, atomically.
///
/// # Errors
/// [`PosError::Write`] when `path` exists and `force` is false, or on an I/O failure.
pub fn write_smrmsg(path: &Path, records: &[SmrmsgRecord], force: bool) -> Result<(), PosError> {
    crate::io_util::write_atomic(path, &encode_smrmsg(records), force)?;
    Ok(())
}

/// A time series of σ (SMRMSG records), for looking up the σ at an exposure time. Built only
/// through [`SigmaTrack::new`], which checks the invariants.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SigmaTrack {
    records: Vec<SmrmsgRecord>,
}

impl SigmaTrack {
    /// A track from records with strictly increasing times; `source_name` names them in errors.
    /// A NaN σ means "not given" (e.g. velocity σ of a CSV trajectory) and stays NaN.
    ///
    /// # Errors
    /// [`PosError::TooFewSamples`] for no record; [`PosError::NotIncreasing`] when a time is not
    /// after the previous one; [`PosError::NonFinite`] for a non-finite time.
    pub fn new(records: Vec<SmrmsgRecord>, source_name: &str) -> Result<Self, PosError> {
        if records.is_empty() {
            return Err(PosError::TooFewSamples {
                source_name: source_name.to_string(),
                count: 0,
            });
        }
        for (i, r) in records.iter().enumerate() {
            check_finite(
                &[r.time_s],
                &SMRMSG_FIELDS[..1],
                Path::new(source_name),
                "SMRMSG",
                i as u64,
                0,
            )?;
            if i > 0 && r.time_s <= records[i - 1].time_s {
                return Err(PosError::NotIncreasing {
                    source_name: source_name.to_string(),
                    record: i,
                    time_s: r.time_s,
                    previous_s: records[i - 1].time_s,
                });
            }
        }
        Ok(Self { records })
    }

    /// The records.
    #[must_use]
    pub fn records(&self) -> &[SmrmsgRecord] {
        &self.records
    }

    /// σ at `time_s`, linearly interpolated between the bracketing records. A time up to one
    /// record spacing (of the first or last interval) before the first or after the last record
    /// takes the end record's σ, since SMRMSG files (≈1 Hz) often stop short of the SBET
    /// (≈200 Hz). `image` names the request in the error.
    ///
    /// # Errors
    /// [`PosError::OutOfRange`] for a time further outside, or a non-finite time.
    pub fn sigma_at(&self, time_s: f64, image: &str) -> Result<PosSigma, PosError> {
        let r = &self.records;
        let (Some(&first), Some(&last)) = (r.first(), r.last()) else {
            return Err(PosError::TooFewSamples {
                source_name: image.to_string(),
                count: 0,
            });
        };
        let (lead, trail) = if r.len() >= 2 {
            (
                r[1].time_s - first.time_s,
                last.time_s - r[r.len() - 2].time_s,
            )
        } else {
            (0.0, 0.0)
        };
        let out = || PosError::OutOfRange {
            image: image.to_string(),
            what: "SMRMSG",
            time_s,
            start_s: first.time_s,
            end_s: last.time_s,
        };
        if !time_s.is_finite() {
            return Err(out());
        }
        if time_s <= first.time_s {
            return if first.time_s - time_s <= lead {
                Ok(first.sigma)
            } else {
                Err(out())
            };
        }
        if time_s >= last.time_s {
            return if time_s - last.time_s <= trail {
                Ok(last.sigma)
            } else {
                Err(out())
            };
        }
        // first.time_s < time_s < last.time_s, so 1 <= i <= len - 1.
        let i = r.partition_point(|x| x.time_s <= time_s);
        let (a, b) = (&r[i - 1], &r[i]);
        let w = (time_s - a.time_s) / (b.time_s - a.time_s);
        Ok(PosSigma::lerp(&a.sigma, &b.sigma, w))
    }
}
