//! Delimited-text trajectories of the IMU body with a configurable column mapping.
//!
//! A [`CsvFormat`] says how the file is split (delimiter, header line, comments, lines to skip,
//! decimal comma); a [`CsvColumns`] says which column holds what and in which unit. Columns are
//! chosen by 0-based index or by their name in the header line ([`CsvColumn`]). Errors name the
//! 1-based line and column.
//!
//! Positions may be geodetic (latitude/longitude in degrees or radians, ellipsoidal height),
//! projected (easting/northing, height) or local (x east, y north, z up in a project
//! [`LocalTangentFrame`]); [`CsvTrajectory::to_trajectory_in`] and
//! [`CsvTrajectory::to_trajectory_projected`] (transverse Mercator / UTM) turn them into WGS84
//! geodetic positions, [`CsvTrajectory::to_trajectory`] takes any caller-supplied conversion
//! (another map projection). Angles are roll, pitch and **true** heading of the body frame
//! (x forward, y right, z down) in the local NED frame at the vehicle; a grid heading from a
//! projected trajectory is corrected by the meridian convergence with
//! [`CsvTrajectory::to_trajectory_projected`].

use std::path::{Path, PathBuf};

use nalgebra::Vector3;

use super::projection::TransverseMercator;
use super::smrmsg::{PosSigma, SigmaTrack, SmrmsgRecord};
use super::trajectory::{Trajectory, TrajectorySample};
use super::PosError;
use crate::geom::{Geodetic, LocalTangentFrame};

/// How fields are separated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Delimiter {
    /// `,`
    Comma,
    /// `;`
    Semicolon,
    /// `\t`
    Tab,
    /// Any run of spaces and tabs (leading and trailing ones ignored).
    Whitespace,
}

/// Unit of angles in a file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AngleUnit {
    /// Degrees.
    Degrees,
    /// Radians.
    Radians,
}

impl AngleUnit {
    /// `value` in this unit, converted to radians.
    #[must_use]
    pub fn to_rad(self, value: f64) -> f64 {
        match self {
            AngleUnit::Degrees => value.to_radians(),
            AngleUnit::Radians => value,
        }
    }
}

/// Splitting of a delimited text file.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CsvFormat {
    /// Field separator.
    pub delimiter: Delimiter,
    /// Lines skipped at the top of the file before anything else (e.g. a free-form preamble).
    pub skip_lines: usize,
    /// Whether the first line after the skipped ones (and after comments) holds column names.
    pub header: bool,
    /// Lines starting with this string (after leading spaces) are comments and skipped.
    pub comment: Option<String>,
    /// Whether numbers use a decimal comma (`12,5`); only sensible with `;`, tab or whitespace
    /// delimiters.
    pub decimal_comma: bool,
}

impl Default for CsvFormat {
    /// Comma-separated, one header line, `#` comments, decimal point.
    fn default() -> Self {
        Self {
            delimiter: Delimiter::Comma,
            skip_lines: 0,
            header: true,
            comment: Some("#".into()),
            decimal_comma: false,
        }
    }
}

/// A column, by 0-based index or by name in the header line (exact match after trimming
/// spaces and quotes).
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(untagged)]
pub enum CsvColumn {
    /// 0-based column index.
    Index(usize),
    /// Column name in the header line.
    Name(String),
}

impl From<usize> for CsvColumn {
    fn from(i: usize) -> Self {
        CsvColumn::Index(i)
    }
}

impl From<&str> for CsvColumn {
    fn from(s: &str) -> Self {
        CsvColumn::Name(s.to_string())
    }
}

/// Which columns hold the horizontal position, and how.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum CsvPositionColumns {
    /// WGS84 geodetic latitude and longitude (east positive).
    Geodetic {
        /// Latitude column.
        lat: CsvColumn,
        /// Longitude column.
        lon: CsvColumn,
        /// Unit of both.
        unit: AngleUnit,
    },
    /// Map-projected easting and northing, metres.
    Projected {
        /// Easting column.
        easting: CsvColumn,
        /// Northing column.
        northing: CsvColumn,
    },
    /// Local ENU coordinates x (east) and y (north) in a project tangent frame, metres; the
    /// height column then holds z (up).
    Local {
        /// x (east) column.
        x: CsvColumn,
        /// y (north) column.
        y: CsvColumn,
    },
}

/// The column mapping of a trajectory file.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CsvColumns {
    /// Time column, GPS seconds of week (or any continuous seconds shared with the exposure
    /// times).
    pub time: CsvColumn,
    /// Horizontal position columns.
    pub position: CsvPositionColumns,
    /// Ellipsoidal height (geodetic or projected positions) or local z (up), metres.
    pub height: CsvColumn,
    /// Roll column.
    pub roll: CsvColumn,
    /// Pitch column.
    pub pitch: CsvColumn,
    /// True heading column.
    pub heading: CsvColumn,
    /// Unit of roll, pitch and heading.
    pub angle_unit: AngleUnit,
    /// Optional velocity east, north, up columns, m/s (estimated from positions when absent).
    pub velocity_enu: Option<[CsvColumn; 3]>,
    /// Optional position σ columns east, north, up, m.
    pub sigma_position_enu: Option<[CsvColumn; 3]>,
    /// Optional attitude σ columns roll, pitch, heading, in `sigma_angle_unit`.
    pub sigma_attitude: Option<[CsvColumn; 3]>,
    /// Unit of the attitude σ columns.
    pub sigma_angle_unit: AngleUnit,
}

impl CsvColumns {
    /// Columns in the order time, lat, lon, height, roll, pitch, heading (0–6), angles in
    /// `unit`, no velocity and no σ.
    #[must_use]
    pub fn geodetic_default(unit: AngleUnit) -> Self {
        Self {
            time: 0.into(),
            position: CsvPositionColumns::Geodetic {
                lat: 1.into(),
                lon: 2.into(),
                unit,
            },
            height: 3.into(),
            roll: 4.into(),
            pitch: 5.into(),
            heading: 6.into(),
            angle_unit: unit,
            velocity_enu: None,
            sigma_position_enu: None,
            sigma_attitude: None,
            sigma_angle_unit: unit,
        }
    }
}

/// A position as written in the file.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum CsvPosition {
    /// WGS84 geodetic position (angles already in radians).
    Geodetic(Geodetic),
    /// Projected easting, northing and height, m.
    Projected {
        /// Easting, m.
        easting_m: f64,
        /// Northing, m.
        northing_m: f64,
        /// Height, m.
        height_m: f64,
    },
    /// Local ENU coordinates, m.
    Local {
        /// x (east), y (north), z (up), m.
        enu_m: [f64; 3],
    },
}

/// One trajectory line, angles in radians.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CsvRecord {
    /// 1-based line number in the file.
    pub line: usize,
    /// Time, s.
    pub time_s: f64,
    /// Position as written.
    pub position: CsvPosition,
    /// Roll, rad.
    pub roll_rad: f64,
    /// Pitch, rad.
    pub pitch_rad: f64,
    /// True heading, rad (as written, not wrapped).
    pub heading_rad: f64,
    /// Velocity east, north, up, m/s, if mapped.
    pub velocity_enu_m_s: Option<Vector3<f64>>,
    /// σ if mapped (velocity σ are NaN = not given; a missing group is NaN as well).
    pub sigma: Option<PosSigma>,
}

/// A parsed trajectory file.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CsvTrajectory {
    /// The file it came from (`<memory>` for text).
    pub path: PathBuf,
    /// The records in file order.
    pub records: Vec<CsvRecord>,
}

/// Splits one line into trimmed fields (quotes around a field are removed).
pub(crate) fn split_fields(line: &str, delimiter: Delimiter) -> Vec<&str> {
    fn clean(f: &str) -> &str {
        let t = f.trim();
        t.strip_prefix('"')
            .and_then(|x| x.strip_suffix('"'))
            .unwrap_or(t)
            .trim()
    }
    match delimiter {
        Delimiter::Comma => line.split(',').map(clean).collect(),
        Delimiter::Semicolon => line.split(';').map(clean).collect(),
        Delimiter::Tab => line.split('\t').map(clean).collect(),
        Delimiter::Whitespace => line.split_whitespace().map(clean).collect(),
    }
}

/// The data lines of a file: `(1-based line number, text)`, plus the header fields if the
/// format has a header.
pub(crate) struct Lines<'a> {
    pub(crate) header: Option<(usize, Vec<&'a str>)>,
    pub(crate) data: Vec<(usize, &'a str)>,
}

/// Splits `bytes` into lines, decoding each as UTF-8, dropping skipped, empty and comment lines.
pub(crate) fn lines<'a>(
    bytes: &'a [u8],
    format: &CsvFormat,
    path: &Path,
) -> Result<Lines<'a>, PosError> {
    let mut header = None;
    let mut data = Vec::new();
    let mut want_header = format.header;
    for (i, raw) in bytes.split(|b| *b == b'\n').enumerate() {
        let line_no = i + 1;
        if i < format.skip_lines {
            continue;
        }
        let raw = raw.strip_suffix(b"\r").unwrap_or(raw);
        let text = std::str::from_utf8(raw).map_err(|e| PosError::Text {
            path: path.to_path_buf(),
            line: line_no,
            column: 0,
            field: "line".into(),
            message: format!("not valid UTF-8 ({e})"),
        })?;
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let trimmed = text.trim();
        if trimmed.is_empty() {
            continue;
        }
        if let Some(c) = &format.comment {
            if !c.is_empty() && trimmed.starts_with(c.as_str()) {
                continue;
            }
        }
        if want_header {
            want_header = false;
            header = Some((line_no, split_fields(text, format.delimiter)));
            continue;
        }
        data.push((line_no, text));
    }
    Ok(Lines { header, data })
}

/// Resolves a column to its 0-based index.
pub(crate) fn resolve(
    col: &CsvColumn,
    header: Option<&(usize, Vec<&str>)>,
    path: &Path,
) -> Result<usize, PosError> {
    match col {
        CsvColumn::Index(i) => Ok(*i),
        CsvColumn::Name(name) => {
            let Some((line, names)) = header else {
                return Err(PosError::Config {
                    field: format!("column {name:?}"),
                    message: "columns chosen by name need a header line (CsvFormat::header)".into(),
                });
            };
            names
                .iter()
                .position(|n| n == name)
                .ok_or_else(|| PosError::UnknownColumn {
                    path: path.to_path_buf(),
                    line: *line,
                    name: name.clone(),
                    available: names.join(", "),
                })
        }
    }
}

/// Reads field `index` of `fields` as a finite number.
pub(crate) fn number(
    fields: &[&str],
    index: usize,
    field: &str,
    line: usize,
    path: &Path,
    decimal_comma: bool,
) -> Result<f64, PosError> {
    let err = |m: String| PosError::Text {
        path: path.to_path_buf(),
        line,
        column: index + 1,
        field: field.to_string(),
        message: m,
    };
    let Some(text) = fields.get(index) else {
        return Err(err(format!(
            "missing: the line has {} columns",
            fields.len()
        )));
    };
    let owned;
    let t = if decimal_comma {
        owned = text.replace(',', ".");
        owned.as_str()
    } else {
        text
    };
    let v: f64 = t
        .parse()
        .map_err(|_| err(format!("{text:?} is not a number")))?;
    if !v.is_finite() {
        return Err(err(format!("{text:?} is not finite")));
    }
    Ok(v)
}

struct Resolved {
    time: usize,
    p0: usize,
    p1: usize,
    height: usize,
    roll: usize,
    pitch: usize,
    heading: usize,
    vel: Option<[usize; 3]>,
    sig_pos: Option<[usize; 3]>,
    sig_att: Option<[usize; 3]>,
}

fn resolve3(
    c: &Option<[CsvColumn; 3]>,
    header: Option<&(usize, Vec<&str>)>,
    path: &Path,
) -> Result<Option<[usize; 3]>, PosError> {
    match c {
        None => Ok(None),
        Some([a, b, d]) => Ok(Some([
            resolve(a, header, path)?,
            resolve(b, header, path)?,
            resolve(d, header, path)?,
        ])),
    }
}

/// Parses a trajectory held in memory; `path` names it in errors.
///
/// # Errors
/// [`PosError::Text`] naming the line, column and field of a missing or non-numeric
/// (or non-finite) value, or of invalid UTF-8; [`PosError::UnknownColumn`] for a column name
/// absent from the header; [`PosError::Config`] for names without a header line.
pub fn parse_csv_trajectory(
    bytes: &[u8],
    path: &Path,
    format: &CsvFormat,
    columns: &CsvColumns,
) -> Result<CsvTrajectory, PosError> {
    let ls = lines(bytes, format, path)?;
    let h = ls.header.as_ref();
    let (p0, p1, pos_names) = match &columns.position {
        CsvPositionColumns::Geodetic { lat, lon, .. } => (
            resolve(lat, h, path)?,
            resolve(lon, h, path)?,
            ["lat", "lon"],
        ),
        CsvPositionColumns::Projected { easting, northing } => (
            resolve(easting, h, path)?,
            resolve(northing, h, path)?,
            ["easting", "northing"],
        ),
        CsvPositionColumns::Local { x, y } => {
            (resolve(x, h, path)?, resolve(y, h, path)?, ["x", "y"])
        }
    };
    let r = Resolved {
        time: resolve(&columns.time, h, path)?,
        p0,
        p1,
        height: resolve(&columns.height, h, path)?,
        roll: resolve(&columns.roll, h, path)?,
        pitch: resolve(&columns.pitch, h, path)?,
        heading: resolve(&columns.heading, h, path)?,
        vel: resolve3(&columns.velocity_enu, h, path)?,
        sig_pos: resolve3(&columns.sigma_position_enu, h, path)?,
        sig_att: resolve3(&columns.sigma_attitude, h, path)?,
    };
    let dc = format.decimal_comma;
    let mut records = Vec::with_capacity(ls.data.len());
    for (line, text) in ls.data {
        let f = split_fields(text, format.delimiter);
        let num = |i: usize, name: &str| number(&f, i, name, line, path, dc);
        let time_s = num(r.time, "time")?;
        let a = num(r.p0, pos_names[0])?;
        let b = num(r.p1, pos_names[1])?;
        let z = num(r.height, "height")?;
        let position = match &columns.position {
            CsvPositionColumns::Geodetic { unit, .. } => {
                let lat_rad = unit.to_rad(a);
                if lat_rad.abs() > std::f64::consts::FRAC_PI_2 {
                    return Err(PosError::Text {
                        path: path.to_path_buf(),
                        line,
                        column: r.p0 + 1,
                        field: "lat".into(),
                        message: format!("latitude {a} beyond ±90° (unit {unit:?})"),
                    });
                }
                CsvPosition::Geodetic(Geodetic::new(lat_rad, unit.to_rad(b), z))
            }
            CsvPositionColumns::Projected { .. } => CsvPosition::Projected {
                easting_m: a,
                northing_m: b,
                height_m: z,
            },
            CsvPositionColumns::Local { .. } => CsvPosition::Local { enu_m: [a, b, z] },
        };
        let u = columns.angle_unit;
        let roll_rad = u.to_rad(num(r.roll, "roll")?);
        let pitch_rad = u.to_rad(num(r.pitch, "pitch")?);
        let heading_rad = u.to_rad(num(r.heading, "heading")?);
        let velocity_enu_m_s = match r.vel {
            None => None,
            Some([e, n, up]) => Some(Vector3::new(
                num(e, "vel_east")?,
                num(n, "vel_north")?,
                num(up, "vel_up")?,
            )),
        };
        let sig_pos = match r.sig_pos {
            None => None,
            Some([e, n, up]) => Some([
                num(e, "sigma_east")?,
                num(n, "sigma_north")?,
                num(up, "sigma_up")?,
            ]),
        };
        let su = columns.sigma_angle_unit;
        let sig_att = match r.sig_att {
            None => None,
            Some([a1, a2, a3]) => Some([
                su.to_rad(num(a1, "sigma_roll")?),
                su.to_rad(num(a2, "sigma_pitch")?),
                su.to_rad(num(a3, "sigma_heading")?),
            ]),
        };
        let sigma = if sig_pos.is_none() && sig_att.is_none() {
            None
        } else {
            let [e, n, up] = sig_pos.unwrap_or([f64::NAN; 3]);
            let [sr, sp, sh] = sig_att.unwrap_or([f64::NAN; 3]);
            Some(PosSigma {
                north_m: n,
                east_m: e,
                down_m: up,
                vel_north_m_s: f64::NAN,
                vel_east_m_s: f64::NAN,
                vel_down_m_s: f64::NAN,
                roll_rad: sr,
                pitch_rad: sp,
                heading_rad: sh,
            })
        };
        records.push(CsvRecord {
            line,
            time_s,
            position,
            roll_rad,
            pitch_rad,
            heading_rad,
            velocity_enu_m_s,
            sigma,
        });
    }
    Ok(CsvTrajectory {
        path: path.to_path_buf(),
        records,
    })
}

/// Reads a trajectory file.
///
/// # Errors
/// [`PosError::Io`] when it cannot be read; otherwise as [`parse_csv_trajectory`].
pub fn read_csv_trajectory(
    path: &Path,
    format: &CsvFormat,
    columns: &CsvColumns,
) -> Result<CsvTrajectory, PosError> {
    let bytes = std::fs::read(path).map_err(|source| PosError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_csv_trajectory(&bytes, path, format, columns)
}

impl CsvTrajectory {
    /// The trajectory, converting each position with `to_geodetic` (an `Err(message)` becomes
    /// a [`PosError::Text`] naming the record's line). σ, when mapped, are attached as a
    /// [`SigmaTrack`].
    ///
    /// # Errors
    /// [`PosError::Text`] for a failed conversion; as [`Trajectory::new`] and
    /// [`SigmaTrack::new`] (times not increasing, fewer than two records).
    pub fn to_trajectory(
        &self,
        to_geodetic: impl Fn(&CsvPosition) -> Result<Geodetic, String>,
    ) -> Result<Trajectory, PosError> {
        self.build(|p| to_geodetic(p).map(|g| (g, 0.0)))
    }

    /// The trajectory of projected positions through the transverse Mercator projection
    /// `projection` (e.g. [`TransverseMercator::utm`]). With `grid_heading`, the heading column
    /// is a grid heading (from grid north) and is turned into the true heading by adding the
    /// meridian convergence; otherwise it is taken as true heading.
    ///
    /// # Errors
    /// [`PosError::Text`] for non-projected positions; otherwise as
    /// [`CsvTrajectory::to_trajectory`].
    pub fn to_trajectory_projected(
        &self,
        projection: &TransverseMercator,
        grid_heading: bool,
    ) -> Result<Trajectory, PosError> {
        self.build(|p| match p {
            CsvPosition::Projected {
                easting_m,
                northing_m,
                height_m,
            } => {
                let g = projection.inverse(*easting_m, *northing_m, *height_m);
                let gamma = if grid_heading {
                    projection.meridian_convergence_rad(&g)
                } else {
                    0.0
                };
                Ok((g, gamma))
            }
            _ => Err("expected projected easting/northing".into()),
        })
    }

    /// The trajectory, converting each position with `convert`, which returns the geodetic
    /// position (ellipsoidal height) and a correction added to the heading, rad (the
    /// meridian convergence γ for a grid heading, `true = grid + γ`; else 0). An
    /// `Err(message)` becomes a [`PosError::Text`] naming the record's line.
    ///
    /// # Errors
    /// As [`CsvTrajectory::to_trajectory`].
    pub fn to_trajectory_converted(
        &self,
        convert: impl Fn(&CsvPosition) -> Result<(Geodetic, f64), String>,
    ) -> Result<Trajectory, PosError> {
        self.build(convert)
    }

    fn build(
        &self,
        convert: impl Fn(&CsvPosition) -> Result<(Geodetic, f64), String>,
    ) -> Result<Trajectory, PosError> {
        let name = self.path.display().to_string();
        let mut samples = Vec::with_capacity(self.records.len());
        let mut sigmas = Vec::new();
        for r in &self.records {
            let (geodetic, heading_correction) =
                convert(&r.position).map_err(|message| PosError::Text {
                    path: self.path.clone(),
                    line: r.line,
                    column: 0,
                    field: "position".into(),
                    message,
                })?;
            samples.push(TrajectorySample {
                time_s: r.time_s,
                geodetic,
                velocity_enu_m_s: r.velocity_enu_m_s,
                roll_rad: r.roll_rad,
                pitch_rad: r.pitch_rad,
                heading_rad: r.heading_rad + heading_correction,
            });
            if let Some(sigma) = r.sigma {
                sigmas.push(SmrmsgRecord {
                    time_s: r.time_s,
                    sigma,
                });
            }
        }
        let traj = Trajectory::new(samples, &name)?;
        if sigmas.is_empty() {
            Ok(traj)
        } else {
            Ok(traj.with_sigma(SigmaTrack::new(sigmas, &name)?))
        }
    }

    /// [`CsvTrajectory::to_trajectory`] for geodetic positions, or local ones in `frame`.
    ///
    /// # Errors
    /// [`PosError::Text`] for projected positions (they need a projection: use
    /// [`CsvTrajectory::to_trajectory_projected`]) or local ones without `frame`; otherwise as
    /// [`CsvTrajectory::to_trajectory`].
    pub fn to_trajectory_in(
        &self,
        frame: Option<&LocalTangentFrame>,
    ) -> Result<Trajectory, PosError> {
        self.to_trajectory(|p| match (p, frame) {
            (CsvPosition::Geodetic(g), _) => Ok(*g),
            (CsvPosition::Local { enu_m }, Some(f)) => {
                Ok(f.geodetic_from_enu(&Vector3::from(*enu_m)))
            }
            (CsvPosition::Local { .. }, None) => {
                Err("local coordinates need the project's tangent frame".into())
            }
            (CsvPosition::Projected { .. }, _) => Err(
                "projected coordinates need a map projection (CsvTrajectory::to_trajectory_projected)"
                    .into(),
            ),
        })
    }
}
