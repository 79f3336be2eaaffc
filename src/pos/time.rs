//! Civil date-time arithmetic and GPS time.
//!
//! - [`days_from_civil`] / [`civil_from_days`]: proleptic Gregorian calendar ↔ days since
//!   1970-01-01 (H. Hinnant's algorithms), no time-zone database.
//! - GPS time counts SI seconds from the GPS epoch 1980-01-06T00:00:00 UTC without leap seconds;
//!   `GPS = UTC + (GPS − UTC)`, where GPS − UTC is 18 s since 2017-01-01 ([`GPS_MINUS_UTC_S`];
//!   [`gps_minus_utc_s`] has the table back to 1980). Weeks start on Sunday 00:00:00 GPS time;
//!   a time is given as week number (not wrapped at 1024) and seconds of week.
//! - EXIF `DateTimeOriginal` (`"YYYY:MM:DD HH:MM:SS"`), `SubSecTimeOriginal` (the decimal
//!   digits of the fraction of a second) and `OffsetTimeOriginal` (`"+HH:MM"`, camera local
//!   time minus UTC) are converted with [`gps_time_from_exif`] through a [`CameraClock`].

use super::PosError;

/// Seconds per day.
pub const SECONDS_PER_DAY: f64 = 86_400.0;
/// Seconds per GPS week.
pub const SECONDS_PER_WEEK: f64 = 604_800.0;
/// GPS − UTC in seconds since 2017-01-01 (the default leap-second count).
pub const GPS_MINUS_UTC_S: i32 = 18;
/// Days from 1970-01-01 to the GPS epoch 1980-01-06.
pub const GPS_EPOCH_DAYS_FROM_UNIX: i64 = 3657;

/// A calendar date and time of day (proleptic Gregorian, no time zone attached: the caller
/// knows whether it is UTC, camera time or GPS time).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CivilDateTime {
    /// Year (e.g. 2026).
    pub year: i32,
    /// Month, 1–12.
    pub month: u32,
    /// Day of the month, 1–31.
    pub day: u32,
    /// Hour, 0–23.
    pub hour: u32,
    /// Minute, 0–59.
    pub minute: u32,
    /// Second including its fraction, [0, 61) (60.x only during a leap second).
    pub second: f64,
}

/// Days since 1970-01-01 of the proleptic Gregorian date `year-month-day` (negative before).
/// Inverse of [`civil_from_days`]. The month and day are not range-checked here (see
/// [`CivilDateTime::validate`]).
#[must_use]
pub fn days_from_civil(year: i32, month: u32, day: u32) -> i64 {
    let y = i64::from(year) - i64::from(month <= 2);
    let era = y.div_euclid(400);
    let yoe = y - era * 400; // [0, 399]
    let m = i64::from(month);
    let mp = (m + 9) % 12; // March = 0
    let doy = (153 * mp + 2) / 5 + i64::from(day) - 1; // [0, 365]
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy; // [0, 146096]
    era * 146_097 + doe - 719_468
}

/// The date `(year, month, day)` of `days` since 1970-01-01; inverse of [`days_from_civil`].
#[must_use]
pub fn civil_from_days(days: i64) -> (i32, u32, u32) {
    let z = days.clamp(i64::MIN / 2, i64::MAX / 2) + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    (
        y.clamp(i64::from(i32::MIN), i64::from(i32::MAX)) as i32,
        m as u32,
        d as u32,
    )
}

/// Whether `year` is a Gregorian leap year.
#[must_use]
pub fn is_leap_year(year: i32) -> bool {
    (year % 4 == 0 && year % 100 != 0) || year % 400 == 0
}

/// Number of days of `month` in `year`.
#[must_use]
pub fn days_in_month(year: i32, month: u32) -> u32 {
    match month {
        1 | 3 | 5 | 7 | 8 | 10 | 12 => 31,
        4 | 6 | 9 | 11 => 30,
        2 if is_leap_year(year) => 29,
        2 => 28,
        _ => 0,
    }
}

impl CivilDateTime {
    /// A date-time at whole seconds.
    #[must_use]
    pub fn new(year: i32, month: u32, day: u32, hour: u32, minute: u32, second: f64) -> Self {
        Self {
            year,
            month,
            day,
            hour,
            minute,
            second,
        }
    }

    /// Checks the ranges of all fields.
    ///
    /// # Errors
    /// [`PosError::TimeParse`] naming the field out of range (`field` is `"date-time"`).
    pub fn validate(&self) -> Result<(), PosError> {
        let bad = |m: String| PosError::TimeParse {
            field: "date-time",
            text: format!("{self:?}"),
            message: m,
        };
        if !(1..=12).contains(&self.month) {
            return Err(bad(format!("month {} not in 1..=12", self.month)));
        }
        let dim = days_in_month(self.year, self.month);
        if !(1..=dim).contains(&self.day) {
            return Err(bad(format!("day {} not in 1..={dim}", self.day)));
        }
        if self.hour > 23 {
            return Err(bad(format!("hour {} not in 0..=23", self.hour)));
        }
        if self.minute > 59 {
            return Err(bad(format!("minute {} not in 0..=59", self.minute)));
        }
        if !(self.second >= 0.0 && self.second < 61.0) {
            return Err(bad(format!("second {} not in [0, 61)", self.second)));
        }
        Ok(())
    }

    /// Days since 1970-01-01 and seconds of the day.
    #[must_use]
    pub fn to_days_and_seconds(&self) -> (i64, f64) {
        (
            days_from_civil(self.year, self.month, self.day),
            f64::from(self.hour) * 3600.0 + f64::from(self.minute) * 60.0 + self.second,
        )
    }

    /// The date-time of `days` since 1970-01-01 plus `seconds` (any value; normalised into
    /// the day). Inverse of [`CivilDateTime::to_days_and_seconds`].
    #[must_use]
    pub fn from_days_and_seconds(days: i64, seconds: f64) -> Self {
        let (days, sod) = normalise(days, seconds);
        let (year, month, day) = civil_from_days(days);
        let hour = (sod / 3600.0).floor().clamp(0.0, 23.0);
        let rest = sod - hour * 3600.0;
        let minute = (rest / 60.0).floor().clamp(0.0, 59.0);
        Self {
            year,
            month,
            day,
            hour: hour as u32,
            minute: minute as u32,
            second: rest - minute * 60.0,
        }
    }

    /// This date-time shifted by `seconds` (calendar arithmetic, no leap seconds).
    #[must_use]
    pub fn plus_seconds(&self, seconds: f64) -> Self {
        let (d, s) = self.to_days_and_seconds();
        Self::from_days_and_seconds(d, s + seconds)
    }

    /// Parses `"YYYY-MM-DDTHH:MM:SS[.fff][Z|±HH:MM]"` (ISO 8601) or the EXIF form
    /// `"YYYY:MM:DD HH:MM:SS"`; `-`, `:` or `/` separate the date, `T` or a space separates
    /// the time. Returns the date-time and the UTC offset in seconds (local − UTC) if one is
    /// written (`Z` = 0). Trailing NUL bytes and spaces (EXIF padding) are ignored. `field`
    /// names the value in errors.
    ///
    /// # Errors
    /// [`PosError::TimeParse`] for a malformed or out-of-range value.
    pub fn parse(text: &str, field: &'static str) -> Result<(Self, Option<i32>), PosError> {
        let t = text.trim_matches(|c: char| c == '\0' || c.is_whitespace());
        let bad = |m: &str| PosError::TimeParse {
            field,
            text: text.to_string(),
            message: m.to_string(),
        };
        let b = t.as_bytes();
        if b.len() < 19 || !b[..19].is_ascii() {
            return Err(bad(
                "expected YYYY-MM-DDTHH:MM:SS or YYYY:MM:DD HH:MM:SS (19 characters at least)",
            ));
        }
        let num = |s: &str, what: &str| -> Result<u32, PosError> {
            if s.bytes().all(|c| c.is_ascii_digit()) {
                s.parse::<u32>()
                    .map_err(|_| bad(&format!("{what} {s:?} is not a number")))
            } else {
                Err(bad(&format!("{what} {s:?} is not a number")))
            }
        };
        let sep_ok = |i: usize, allowed: &[u8]| allowed.contains(&b[i]);
        let seps_ok = sep_ok(4, b"-:/")
            && sep_ok(7, b"-:/")
            && sep_ok(10, b"T t")
            && sep_ok(13, b":")
            && sep_ok(16, b":");
        if !seps_ok {
            return Err(bad("unexpected separator"));
        }
        let year = num(&t[0..4], "year")? as i32;
        let month = num(&t[5..7], "month")?;
        let day = num(&t[8..10], "day")?;
        let hour = num(&t[11..13], "hour")?;
        let minute = num(&t[14..16], "minute")?;
        let whole = num(&t[17..19], "second")?;
        let mut rest = &t[19..];
        let mut frac = 0.0;
        if let Some(r) = rest.strip_prefix('.').or_else(|| rest.strip_prefix(',')) {
            let n = r.bytes().take_while(u8::is_ascii_digit).count();
            if n == 0 {
                return Err(bad("no digits after the decimal point"));
            }
            frac = subsec_fraction(&r[..n], field)?;
            rest = &r[n..];
        }
        let offset = if rest.is_empty() {
            None
        } else {
            Some(parse_utc_offset(rest, field)?)
        };
        let dt = Self::new(year, month, day, hour, minute, f64::from(whole) + frac);
        dt.validate().map_err(|e| match e {
            PosError::TimeParse { message, .. } => bad(&message),
            other => other,
        })?;
        Ok((dt, offset))
    }
}

fn normalise(days: i64, seconds: f64) -> (i64, f64) {
    let extra = (seconds / SECONDS_PER_DAY).floor();
    // `as` saturates for huge or NaN values; saturating adds keep absurd inputs panic-free
    // (they then fail validation).
    let mut d = days.saturating_add(extra as i64);
    let mut s = seconds - extra * SECONDS_PER_DAY;
    if s >= SECONDS_PER_DAY {
        d = d.saturating_add(1);
        s -= SECONDS_PER_DAY;
    }
    if s < 0.0 {
        s = 0.0;
    }
    (d, s)
}

/// The fraction of a second written as decimal digits (EXIF `SubSecTimeOriginal`): `"125"` →
/// 0.125, `"5"` → 0.5, `"050"` → 0.05. Surrounding spaces and NUL bytes are ignored; an
/// empty string is 0.
///
/// # Errors
/// [`PosError::TimeParse`] when other characters than digits are present.
pub fn subsec_fraction(digits: &str, field: &'static str) -> Result<f64, PosError> {
    let d = digits.trim_matches(|c: char| c == '\0' || c.is_whitespace());
    if !d.bytes().all(|c| c.is_ascii_digit()) {
        return Err(PosError::TimeParse {
            field,
            text: digits.to_string(),
            message: "expected decimal digits only".into(),
        });
    }
    // Up to 15 digits: one correctly rounded division; beyond, further digits are below the
    // resolution of an f64 second and are ignored.
    let kept = &d[..d.len().min(15)];
    let v = if kept.is_empty() {
        0.0
    } else {
        let n: u64 = kept.parse().unwrap_or(0);
        n as f64 / 10f64.powi(kept.len() as i32)
    };
    Ok(v)
}

/// A UTC offset `"Z"`, `"±HH:MM"`, `"±HHMM"` or `"±HH"` in seconds (local − UTC, so
/// `"+02:00"` → 7200). Surrounding spaces and NUL bytes are ignored.
///
/// # Errors
/// [`PosError::TimeParse`] for any other form or an offset beyond ±18 h.
pub fn parse_utc_offset(text: &str, field: &'static str) -> Result<i32, PosError> {
    let t = text.trim_matches(|c: char| c == '\0' || c.is_whitespace());
    let bad = |m: &str| PosError::TimeParse {
        field,
        text: text.to_string(),
        message: m.to_string(),
    };
    if t == "Z" || t == "z" {
        return Ok(0);
    }
    let (sign, rest) = match t.as_bytes().first() {
        Some(b'+') => (1, &t[1..]),
        Some(b'-') => (-1, &t[1..]),
        _ => return Err(bad("expected Z, +HH:MM or -HH:MM")),
    };
    let rb = rest.as_bytes();
    let digits: String = match rb.len() {
        2 | 4 => rest.to_string(),
        5 if rb[2] == b':' => rest.chars().filter(|c| *c != ':').collect(),
        _ => return Err(bad("expected Z, +HH:MM, +HHMM or +HH")),
    };
    if !digits.bytes().all(|c| c.is_ascii_digit()) {
        return Err(bad("expected Z, +HH:MM, +HHMM or +HH"));
    }
    let hh: i32 = digits[0..2].parse().map_err(|_| bad("bad hours"))?;
    let mm: i32 = if digits.len() == 4 {
        digits[2..4].parse().map_err(|_| bad("bad minutes"))?
    } else {
        0
    };
    if hh > 18 || mm > 59 {
        return Err(bad("offset out of range"));
    }
    Ok(sign * (hh * 3600 + mm * 60))
}

/// GPS − UTC in seconds at the UTC instant `utc`, from the table of leap seconds announced by
/// the IERS (1 s on 1981-07-01 … 18 s since 2017-01-01). Times before 1981-07-01 give 0;
/// later leap seconds, if any are ever announced, are not in the table (pass the count
/// explicitly then).
#[must_use]
pub fn gps_minus_utc_s(utc: &CivilDateTime) -> i32 {
    // Dates (UTC) from which GPS − UTC takes the value after them.
    const TABLE: [(i32, u32, i32); 18] = [
        (1981, 7, 1),
        (1982, 7, 2),
        (1983, 7, 3),
        (1985, 7, 4),
        (1988, 1, 5),
        (1990, 1, 6),
        (1991, 1, 7),
        (1992, 7, 8),
        (1993, 7, 9),
        (1994, 7, 10),
        (1996, 1, 11),
        (1997, 7, 12),
        (1999, 1, 13),
        (2006, 1, 14),
        (2009, 1, 15),
        (2012, 7, 16),
        (2015, 7, 17),
        (2017, 1, 18),
    ];
    let d = days_from_civil(utc.year, utc.month, utc.day);
    TABLE
        .iter()
        .rev()
        .find(|(y, m, _)| d >= days_from_civil(*y, *m, 1))
        .map_or(0, |(_, _, n)| *n)
}

/// A GPS time: week number since 1980-01-06 (not wrapped at 1024) and seconds of the week.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GpsTime {
    /// GPS week number (week 0 began 1980-01-06T00:00:00 UTC).
    pub week: i64,
    /// Seconds since the start of the week (Sunday 00:00:00 GPS time), [0, 604 800).
    pub seconds_of_week: f64,
}

impl GpsTime {
    /// Seconds since the GPS epoch.
    #[must_use]
    pub fn seconds_since_epoch(&self) -> f64 {
        self.week as f64 * SECONDS_PER_WEEK + self.seconds_of_week
    }

    /// Seconds counted from the start of `base_week` (equals `seconds_of_week` when `week ==
    /// base_week`, exceeds 604 800 s for a later week): the continuous time base for
    /// trajectories that cross the end of a week.
    #[must_use]
    pub fn seconds_from_week(&self, base_week: i64) -> f64 {
        (self.week - base_week) as f64 * SECONDS_PER_WEEK + self.seconds_of_week
    }

    /// The UTC date-time of this GPS time, given GPS − UTC `leap_s`; inverse of
    /// [`gps_seconds_of_week_from_utc`].
    #[must_use]
    pub fn to_utc(&self, leap_s: i32) -> CivilDateTime {
        let days = self
            .week
            .saturating_mul(7)
            .saturating_add(GPS_EPOCH_DAYS_FROM_UNIX);
        CivilDateTime::from_days_and_seconds(days, self.seconds_of_week - f64::from(leap_s))
    }
}

/// GPS week and seconds of week of the UTC date-time `utc`, with GPS − UTC = `leap_s` seconds
/// (18 since 2017-01-01: [`GPS_MINUS_UTC_S`]; [`gps_minus_utc_s`] for earlier dates).
/// Inverse of [`GpsTime::to_utc`].
///
/// # Errors
/// [`PosError::TimeParse`] for an invalid date-time; [`PosError::BeforeGpsEpoch`] for a time
/// before 1980-01-06T00:00:00 GPS.
pub fn gps_seconds_of_week_from_utc(utc: &CivilDateTime, leap_s: i32) -> Result<GpsTime, PosError> {
    utc.validate()?;
    let (days, sod) = utc.to_days_and_seconds();
    let (days, sod) = normalise(
        days.saturating_sub(GPS_EPOCH_DAYS_FROM_UNIX),
        sod + f64::from(leap_s),
    );
    if days < 0 {
        return Err(PosError::BeforeGpsEpoch {
            what: format!("UTC {utc:?}"),
        });
    }
    Ok(GpsTime {
        week: days.div_euclid(7),
        seconds_of_week: days.rem_euclid(7) as f64 * SECONDS_PER_DAY + sod,
    })
}

/// Largest accepted |clock correction − UTC offset| of a [`CameraClock`], s (about 31 years).
pub const MAX_CLOCK_SHIFT_S: f64 = 1e9;

/// How the camera's clock relates to UTC.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CameraClock {
    /// Camera local time − UTC, s, used when the image has no `OffsetTimeOriginal`
    /// (0: the camera clock is set to UTC). Ignored when `OffsetTimeOriginal` is present and
    /// `use_exif_offset` is true.
    pub utc_offset_s: f64,
    /// Whether an `OffsetTimeOriginal` in the image overrides `utc_offset_s`.
    pub use_exif_offset: bool,
    /// Clock error correction added after the offset: `UTC = camera − offset + correction`,
    /// s (e.g. measured by photographing a GPS clock; includes any constant exposure delay).
    pub correction_s: f64,
    /// GPS − UTC, s; `None` looks it up in the leap-second table ([`gps_minus_utc_s`]).
    pub leap_s: Option<i32>,
}

impl Default for CameraClock {
    /// Camera set to UTC, EXIF offset honoured, no correction, GPS − UTC = 18 s.
    fn default() -> Self {
        Self {
            utc_offset_s: 0.0,
            use_exif_offset: true,
            correction_s: 0.0,
            leap_s: Some(GPS_MINUS_UTC_S),
        }
    }
}

impl CameraClock {
    /// GPS time of a camera date-time `camera` whose own UTC offset (from EXIF, local − UTC)
    /// is `exif_offset_s` if known.
    ///
    /// # Errors
    /// [`PosError::Config`] when the total shift is not finite or exceeds
    /// [`MAX_CLOCK_SHIFT_S`]; as [`gps_seconds_of_week_from_utc`].
    pub fn gps_time(
        &self,
        camera: &CivilDateTime,
        exif_offset_s: Option<i32>,
    ) -> Result<GpsTime, PosError> {
        camera.validate()?;
        let offset = match (self.use_exif_offset, exif_offset_s) {
            (true, Some(o)) => f64::from(o),
            _ => self.utc_offset_s,
        };
        let shift_s = self.correction_s - offset;
        if !shift_s.is_finite() || shift_s.abs() > MAX_CLOCK_SHIFT_S {
            return Err(PosError::Config {
                field: "camera clock (correction_s − UTC offset)".into(),
                message: format!("{shift_s} s is not a plausible clock shift"),
            });
        }
        let utc = camera.plus_seconds(shift_s);
        let leap = self.leap_s.unwrap_or_else(|| gps_minus_utc_s(&utc));
        gps_seconds_of_week_from_utc(&utc, leap)
    }
}

/// GPS time of an exposure from the EXIF strings `DateTimeOriginal` (`"YYYY:MM:DD HH:MM:SS"`),
/// `SubSecTimeOriginal` (fraction digits) and `OffsetTimeOriginal` (`"+HH:MM"`), through the
/// camera clock model `clock`. A fraction written in `DateTimeOriginal` itself is kept, and
/// `SubSecTimeOriginal` then ignored.
///
/// # Errors
/// [`PosError::TimeParse`] naming the EXIF field that cannot be parsed;
/// [`PosError::BeforeGpsEpoch`] for dates before 1980-01-06.
pub fn gps_time_from_exif(
    date_time_original: &str,
    sub_sec_time_original: Option<&str>,
    offset_time_original: Option<&str>,
    clock: &CameraClock,
) -> Result<GpsTime, PosError> {
    let (mut dt, inline_offset) = CivilDateTime::parse(date_time_original, "DateTimeOriginal")?;
    if dt.second.fract() == 0.0 {
        if let Some(s) = sub_sec_time_original {
            dt.second += subsec_fraction(s, "SubSecTimeOriginal")?;
        }
    }
    let offset = match offset_time_original {
        Some(o)
            if !o
                .trim_matches(|c: char| c == '\0' || c.is_whitespace())
                .is_empty() =>
        {
            Some(parse_utc_offset(o, "OffsetTimeOriginal")?)
        }
        _ => inline_offset,
    };
    clock.gps_time(&dt, offset)
}
