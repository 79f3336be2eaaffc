//! Exposure times: from an event file (image name, GPS time) or from the EXIF time of the
//! images.
//!
//! Event times are GPS seconds of week (the base of SBET files), shifted by a constant
//! `time_shift_s` (e.g. POSPac's "event time shift" or a measured shutter delay). EXIF times
//! go through a [`CameraClock`].

use std::path::Path;

use super::csv::{lines, number, resolve, split_fields, CsvColumn, CsvFormat};
use super::time::{gps_time_from_exif, CameraClock, GpsTime};
use super::PosError;

/// The exposure of one image.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ExposureEvent {
    /// Image name as written in the event file (or the image's file name).
    pub image: String,
    /// Exposure time in the trajectory's time base, s (GPS seconds of week).
    pub time_s: f64,
}

/// Which columns of an event file hold the image name and the time.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EventColumns {
    /// Image name column.
    pub image: CsvColumn,
    /// GPS time column, s.
    pub time: CsvColumn,
}

impl Default for EventColumns {
    /// Image name in column 0, time in column 1.
    fn default() -> Self {
        Self {
            image: 0.into(),
            time: 1.into(),
        }
    }
}

/// Parses an event file held in memory; `path` names it in errors. Each event's time is
/// `time column + time_shift_s`.
///
/// # Errors
/// [`PosError::Text`] naming the line and column of a missing image name or time, or a
/// non-numeric time; [`PosError::UnknownColumn`] / [`PosError::Config`] for bad column names.
pub fn parse_event_csv(
    bytes: &[u8],
    path: &Path,
    format: &CsvFormat,
    columns: &EventColumns,
    time_shift_s: f64,
) -> Result<Vec<ExposureEvent>, PosError> {
    let ls = lines(bytes, format, path)?;
    let h = ls.header.as_ref();
    let ci = resolve(&columns.image, h, path)?;
    let ct = resolve(&columns.time, h, path)?;
    let mut out = Vec::with_capacity(ls.data.len());
    for (line, text) in ls.data {
        let f = split_fields(text, format.delimiter);
        let image = match f.get(ci) {
            Some(s) if !s.is_empty() => (*s).to_string(),
            _ => {
                return Err(PosError::Text {
                    path: path.to_path_buf(),
                    line,
                    column: ci + 1,
                    field: "image".into(),
                    message: "missing image name".into(),
                })
            }
        };
        let t = number(&f, ct, "time", line, path, format.decimal_comma)?;
        out.push(ExposureEvent {
            image,
            time_s: t + time_shift_s,
        });
    }
    Ok(out)
}

/// Reads an event file.
///
/// # Errors
/// [`PosError::Io`] when it cannot be read; otherwise as [`parse_event_csv`].
pub fn read_event_csv(
    path: &Path,
    format: &CsvFormat,
    columns: &EventColumns,
    time_shift_s: f64,
) -> Result<Vec<ExposureEvent>, PosError> {
    let bytes = std::fs::read(path).map_err(|source| PosError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_event_csv(&bytes, path, format, columns, time_shift_s)
}

/// The EXIF time strings of an image (`DateTimeOriginal`, `SubSecTimeOriginal`,
/// `OffsetTimeOriginal`), as written.
#[derive(Debug, Clone, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub struct ExifTimeStrings {
    /// `DateTimeOriginal`, `"YYYY:MM:DD HH:MM:SS"`.
    pub date_time_original: Option<String>,
    /// `SubSecTimeOriginal`, fraction digits.
    pub sub_sec_time_original: Option<String>,
    /// `OffsetTimeOriginal`, `"±HH:MM"`.
    pub offset_time_original: Option<String>,
}

impl ExifTimeStrings {
    /// GPS time of these strings through `clock` ([`gps_time_from_exif`]); `image` names the
    /// image in errors.
    ///
    /// # Errors
    /// [`PosError::Exif`] when `DateTimeOriginal` is missing; as [`gps_time_from_exif`].
    pub fn gps_time(&self, image: &Path, clock: &CameraClock) -> Result<GpsTime, PosError> {
        let dt = self
            .date_time_original
            .as_deref()
            .ok_or_else(|| PosError::Exif {
                path: image.to_path_buf(),
                message: "no DateTimeOriginal tag".into(),
            })?;
        gps_time_from_exif(
            dt,
            self.sub_sec_time_original.as_deref(),
            self.offset_time_original.as_deref(),
            clock,
        )
    }
}

/// Reads the EXIF time strings of an image file (JPEG, TIFF, HEIF, PNG, WebP containers).
///
/// # Errors
/// [`PosError::Io`] when the file cannot be opened; [`PosError::Exif`] when it has no
/// readable EXIF block.
pub fn read_exif_time_strings(image: &Path) -> Result<ExifTimeStrings, PosError> {
    let file = std::fs::File::open(image).map_err(|source| PosError::Io {
        path: image.to_path_buf(),
        source,
    })?;
    let mut reader = std::io::BufReader::new(file);
    let exif = exif::Reader::new()
        .read_from_container(&mut reader)
        .map_err(|e| PosError::Exif {
            path: image.to_path_buf(),
            message: e.to_string(),
        })?;
    let get = |tag: exif::Tag| -> Option<String> {
        let field = exif.get_field(tag, exif::In::PRIMARY)?;
        match &field.value {
            exif::Value::Ascii(parts) => parts.first().map(|p| {
                String::from_utf8_lossy(p)
                    .trim_end_matches('\0')
                    .to_string()
            }),
            _ => None,
        }
    };
    Ok(ExifTimeStrings {
        date_time_original: get(exif::Tag::DateTimeOriginal),
        sub_sec_time_original: get(exif::Tag::SubSecTimeOriginal),
        offset_time_original: get(exif::Tag::OffsetTimeOriginal),
    })
}

/// The exposure event of an image from its EXIF time: the image's file name and the GPS
/// seconds of week of its `DateTimeOriginal` (+ sub-seconds, + offset) through `clock`, plus
/// `time_shift_s`. Returns the GPS week too.
///
/// # Errors
/// As [`read_exif_time_strings`] and [`ExifTimeStrings::gps_time`].
pub fn event_from_exif(
    image: &Path,
    clock: &CameraClock,
    time_shift_s: f64,
) -> Result<(ExposureEvent, GpsTime), PosError> {
    let gps = read_exif_time_strings(image)?.gps_time(image, clock)?;
    let name = image.file_name().map_or_else(
        || image.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    Ok((
        ExposureEvent {
            image: name,
            time_s: gps.seconds_of_week + time_shift_s,
        },
        gps,
    ))
}

/// [`event_from_exif`] with the exposure time counted from the start of GPS week `base_week`
/// (the week of the trajectory): `time_s = (week − base_week)·604 800 + seconds of week +
/// time_shift_s`, so images taken after the end of the trajectory's first week get times
/// above 604 800 s instead of wrapping to 0 ([`GpsTime::seconds_from_week`]).
///
/// # Errors
/// As [`event_from_exif`].
pub fn event_from_exif_in_week(
    image: &Path,
    clock: &CameraClock,
    time_shift_s: f64,
    base_week: i64,
) -> Result<ExposureEvent, PosError> {
    let (mut ev, gps) = event_from_exif(image, clock, time_shift_s)?;
    ev.time_s = gps.seconds_from_week(base_week) + time_shift_s;
    Ok(ev)
}
