//! The EXIF fields of an image that go into the detection output: exposure time, focal length,
//! camera make, model and body serial number.
//!
//! The time strings are those of [`crate::pos::events::ExifTimeStrings`] and are checked with
//! the parsers of [`crate::pos::time`] (the same rules as the exposure events of `pos`).

use crate::pos::events::ExifTimeStrings;
use crate::pos::time::{parse_utc_offset, subsec_fraction, CivilDateTime};
use serde::{Deserialize, Serialize};

/// EXIF metadata of one image, as written into the detection output (`"exif"`). Every field
/// is `null` when the tag is absent or unreadable.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ImageExif {
    /// Exposure time as ISO 8601 camera time, `YYYY-MM-DDTHH:MM:SS[.fff][±HH:MM]`:
    /// `DateTimeOriginal`, the digits of `SubSecTimeOriginal` as written, and
    /// `OffsetTimeOriginal` (local − UTC) when present. Without an offset the time is the
    /// camera's clock, zone unknown.
    pub time: Option<String>,
    /// `FocalLength`, mm (the lens's, not the 35 mm equivalent).
    pub focal_length_mm: Option<f64>,
    /// A readable camera name: `Make` and `Model` joined (the make is not repeated when the
    /// model already starts with it).
    pub camera: Option<String>,
    /// `Make`.
    pub make: Option<String>,
    /// `Model`.
    pub model: Option<String>,
    /// `BodySerialNumber`.
    pub serial: Option<String>,
}

impl ImageExif {
    /// True when no field is known.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        *self == Self::default()
    }
}

/// Reads the EXIF fields from the bytes of an image file (JPEG, TIFF, PNG, WebP, HEIF
/// containers). A file without EXIF, or with an unreadable EXIF block, gives an empty
/// [`ImageExif`]: metadata never makes an image fail.
#[must_use]
pub fn read_exif_from_bytes(bytes: &[u8]) -> ImageExif {
    let mut cursor = std::io::Cursor::new(bytes);
    let Ok(exif) = exif::Reader::new().read_from_container(&mut cursor) else {
        return ImageExif::default();
    };
    let text = |tag: exif::Tag| -> Option<String> {
        let field = exif.get_field(tag, exif::In::PRIMARY)?;
        match &field.value {
            exif::Value::Ascii(parts) => parts.first().and_then(|p| {
                let s = String::from_utf8_lossy(p)
                    .trim_matches(|c: char| c == '\0' || c.is_whitespace())
                    .to_string();
                (!s.is_empty()).then_some(s)
            }),
            _ => None,
        }
    };
    let strings = ExifTimeStrings {
        date_time_original: text(exif::Tag::DateTimeOriginal),
        sub_sec_time_original: text(exif::Tag::SubSecTimeOriginal),
        offset_time_original: text(exif::Tag::OffsetTimeOriginal),
    };
    let focal_length_mm = exif
        .get_field(exif::Tag::FocalLength, exif::In::PRIMARY)
        .and_then(|f| match &f.value {
            exif::Value::Rational(v) => v.first().map(exif::Rational::to_f64),
            _ => None,
        })
        .filter(|f| f.is_finite() && *f > 0.0);
    let make = text(exif::Tag::Make);
    let model = text(exif::Tag::Model);
    let camera = match (&make, &model) {
        (Some(ma), Some(mo)) if mo.to_lowercase().starts_with(&ma.to_lowercase()) => {
            Some(mo.clone())
        }
        (Some(ma), Some(mo)) => Some(format!("{ma} {mo}")),
        (Some(x), None) | (None, Some(x)) => Some(x.clone()),
        (None, None) => None,
    };
    ImageExif {
        time: iso_time(&strings),
        focal_length_mm,
        camera,
        make,
        model,
        serial: text(exif::Tag::BodySerialNumber),
    }
}

/// The ISO 8601 form of EXIF time strings, `None` when `DateTimeOriginal` is absent or any of
/// the three strings is malformed (checked with [`CivilDateTime::parse`], [`subsec_fraction`]
/// and [`parse_utc_offset`]).
#[must_use]
pub fn iso_time(strings: &ExifTimeStrings) -> Option<String> {
    let dt = strings.date_time_original.as_deref()?;
    let (civil, _) = CivilDateTime::parse(dt, "DateTimeOriginal").ok()?;
    let mut out = format!(
        "{:04}-{:02}-{:02}T{:02}:{:02}:{:02}",
        civil.year,
        civil.month,
        civil.day,
        civil.hour,
        civil.minute,
        civil.second.floor() as u32
    );
    if let Some(sub) = strings.sub_sec_time_original.as_deref() {
        subsec_fraction(sub, "SubSecTimeOriginal").ok()?;
        let digits = sub.trim_matches(|c: char| c == '\0' || c.is_whitespace());
        if !digits.is_empty() {
            out.push('.');
            out.push_str(digits);
        }
    }
    if let Some(off) = strings.offset_time_original.as_deref() {
        let s = parse_utc_offset(off, "OffsetTimeOriginal").ok()?;
        let sign = if s < 0 { '-' } else { '+' };
        let a = s.unsigned_abs();
        out.push_str(&format!("{sign}{:02}:{:02}", a / 3600, (a % 3600) / 60));
    }
    Some(out)
}
