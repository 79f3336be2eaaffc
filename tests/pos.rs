//! Tests of `boresight::pos`: SBET/SMRMSG decoding against the independent reference excerpt,
//! round trips, CSV mapping and errors, GPS time, interpolation accuracy, and fuzzing.

use std::f64::consts::PI;
use std::path::{Path, PathBuf};

use boresight::geom::{enu_from_ned_same_point, Geodetic, LocalTangentFrame};
use boresight::pos::csv::{parse_csv_trajectory, CsvPosition};
use boresight::pos::events::{
    event_from_exif, event_from_exif_in_week, parse_event_csv, read_exif_time_strings, EventColumns,
};
use boresight::pos::projection::TransverseMercator;
use boresight::pos::sbet::{
    encode_sbet, parse_sbet, read_sbet, read_sbet_window, write_sbet, SbetReader,
};
use boresight::pos::smrmsg::{
    encode_smrmsg, parse_smrmsg, read_smrmsg, write_smrmsg, SigmaTrack, SmrmsgReader,
    RAD_PER_ARCMIN,
};
use boresight::pos::time::{
    civil_from_days, days_from_civil, gps_minus_utc_s, gps_seconds_of_week_from_utc,
    gps_time_from_exif, parse_utc_offset, subsec_fraction, CameraClock,
};
use boresight::pos::{
    AngleUnit, CivilDateTime, CsvColumn, CsvColumns, CsvFormat, CsvPositionColumns, Delimiter,
    PosError, SbetRecord, SmrmsgRecord, Trajectory, TrajectorySample,
};
use nalgebra::{Matrix3, Vector3};
use proptest::prelude::*;

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/format_references")
        .join(name)
}

fn expected() -> serde_json::Value {
    let text = std::fs::read_to_string(data("sbet_expected.json")).expect("reference JSON");
    serde_json::from_str(&text).expect("valid JSON")
}

/// The reference value of `name` in record `rec`, parsed from the JSON text with Rust's
/// correctly rounded `f64` parser (serde_json's default float parsing may be off by one ulp,
/// which would spoil an exact comparison).
fn field(rec: usize, name: &str) -> f64 {
    let text = std::fs::read_to_string(data("sbet_expected.json")).expect("reference JSON");
    let key = format!("\"{name}\": ");
    let start = text
        .match_indices(&key)
        .nth(rec)
        .unwrap_or_else(|| panic!("record {rec} field {name} missing"))
        .0
        + key.len();
    let end = text[start..].find([',', '\n', '}']).expect("number ends") + start;
    text[start..end].trim().parse().expect("a number")
}

/// Angular difference wrapped to (−π, π].
fn ang_diff(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(2.0 * PI);
    if d > PI {
        d - 2.0 * PI
    } else {
        d
    }
}

// ---------------------------------------------------------------- SBET

#[test]
fn sbet_excerpt_decodes_field_by_field() {
    let recs = read_sbet(&data("sbet_excerpt.out")).expect("excerpt reads");
    let exp = expected();
    let names: Vec<&str> = exp["fields"]
        .as_array()
        .expect("fields")
        .iter()
        .map(|v| v.as_str().expect("name"))
        .collect();
    let rows = exp["records"].as_array().expect("records");
    assert_eq!(recs.len(), rows.len());
    assert_eq!(recs.len(), 20);
    for (i, r) in recs.iter().enumerate() {
        let got = r.to_array();
        for (k, name) in names.iter().enumerate() {
            assert_eq!(got[k], field(i, name), "field {name}");
        }
        // Named fields, checked one by one (guards the field order of SbetRecord).
        assert_eq!(r.time_s, field(i, "time_s"));
        assert_eq!(r.lat_rad, field(i, "lat_rad"));
        assert_eq!(r.lon_rad, field(i, "lon_rad"));
        assert_eq!(r.height_m, field(i, "height_m"));
        assert_eq!(r.vel_east_m_s, field(i, "vel_x"));
        assert_eq!(r.vel_north_m_s, field(i, "vel_y"));
        assert_eq!(r.vel_up_m_s, field(i, "vel_z"));
        assert_eq!(r.roll_rad, field(i, "roll_rad"));
        assert_eq!(r.pitch_rad, field(i, "pitch_rad"));
        assert_eq!(r.platform_heading_rad, field(i, "platform_heading_rad"));
        assert_eq!(r.wander_rad, field(i, "wander_rad"));
        assert_eq!(r.acc_body_m_s2.x, field(i, "acc_x"));
        assert_eq!(r.acc_body_m_s2.y, field(i, "acc_y"));
        assert_eq!(r.acc_body_m_s2.z, field(i, "acc_z"));
        assert_eq!(r.rate_body_rad_s.x, field(i, "rate_x"));
        assert_eq!(r.rate_body_rad_s.y, field(i, "rate_y"));
        assert_eq!(r.rate_body_rad_s.z, field(i, "rate_z"));
        assert!((r.lat_rad.to_degrees() - field(i, "lat_deg")).abs() < 1e-9);
        assert!((r.lon_rad.to_degrees() - field(i, "lon_deg")).abs() < 1e-9);
        assert!((r.true_heading_rad().to_degrees() - field(i, "true_heading_deg")).abs() < 1e-9);
    }
    // The streaming reader agrees with the whole-file reader.
    let streamed: Vec<SbetRecord> = SbetReader::open(&data("sbet_excerpt.out"))
        .expect("opens")
        .collect::<Result<_, _>>()
        .expect("streams");
    assert_eq!(streamed, recs);
}

/// Independent confirmation of two conventions on the excerpt (wander angle ≈ 33°): the
/// velocities are east/north/up (they match the position differences), and the true heading is
/// platform − wander (it lies within a plausible crab angle of the ground track; platform +
/// wander is ~66° off).
#[test]
fn sbet_excerpt_heading_sign_and_velocity_order_match_the_motion() {
    let recs = read_sbet(&data("sbet_excerpt.out")).expect("excerpt reads");
    assert!(recs[0].wander_rad.to_degrees() > 30.0);
    for w in recs.windows(3) {
        let (a, b, c) = (&w[0], &w[1], &w[2]);
        let frame = LocalTangentFrame::new(Geodetic::new(b.lat_rad, b.lon_rad, b.height_m));
        let pa = frame.enu_from_geodetic(&Geodetic::new(a.lat_rad, a.lon_rad, a.height_m));
        let pc = frame.enu_from_geodetic(&Geodetic::new(c.lat_rad, c.lon_rad, c.height_m));
        let v = (pc - pa) / (c.time_s - a.time_s);
        assert!(
            (v.x - b.vel_east_m_s).abs() < 0.05,
            "east {} vs {}",
            v.x,
            b.vel_east_m_s
        );
        assert!(
            (v.y - b.vel_north_m_s).abs() < 0.05,
            "north {} vs {}",
            v.y,
            b.vel_north_m_s
        );
        assert!(
            (v.z - b.vel_up_m_s).abs() < 0.05,
            "up {} vs {}",
            v.z,
            b.vel_up_m_s
        );
        let track = v.x.atan2(v.y);
        let crab = ang_diff(b.true_heading_rad(), track).abs().to_degrees();
        let other = ang_diff(b.platform_heading_rad + b.wander_rad, track)
            .abs()
            .to_degrees();
        assert!(crab < 15.0, "crab angle {crab}°");
        assert!(other > 45.0, "the other sign is {other}° off");
    }
}

#[test]
fn sbet_truncated_file_names_the_byte_offset() {
    let mut bytes = std::fs::read(data("sbet_excerpt.out")).expect("excerpt");
    bytes.extend_from_slice(&[0u8; 50]);
    let err = parse_sbet(&bytes, Path::new("x.out")).expect_err("truncated");
    match &err {
        PosError::Truncated {
            record,
            byte_offset,
            found,
            record_len,
            ..
        } => {
            assert_eq!(*record, 20);
            assert_eq!(*byte_offset, 20 * 136);
            assert_eq!(*found, 50);
            assert_eq!(*record_len, 136);
        }
        other => panic!("unexpected {other:?}"),
    }
    assert!(err.to_string().contains("byte offset 2720"), "{err}");
    assert!(err.to_string().contains("x.out"), "{err}");
    // Streaming: 20 records, then the truncation error, then the end.
    let mut it = SbetReader::new(&bytes[..], "x.out");
    for _ in 0..20 {
        assert!(it.next().expect("item").is_ok());
    }
    assert!(matches!(
        it.next(),
        Some(Err(PosError::Truncated {
            byte_offset: 2720,
            ..
        }))
    ));
    assert!(it.next().is_none());
}

#[test]
fn sbet_non_finite_values_are_flagged_with_record_and_field() {
    let mut recs = read_sbet(&data("sbet_excerpt.out")).expect("excerpt");
    recs[3].vel_north_m_s = f64::NAN;
    recs[7].rate_body_rad_s.z = f64::INFINITY;
    let bytes = encode_sbet(&recs);
    let err = parse_sbet(&bytes, Path::new("bad.out")).expect_err("NaN");
    assert!(
        matches!(
            err,
            PosError::NonFinite {
                record: 3,
                byte_offset: 408,
                field: "vel_north_m_s",
                ..
            }
        ),
        "{err:?}"
    );
    // The stream flags both records and goes on.
    let items: Vec<_> = SbetReader::new(&bytes[..], "bad.out").collect();
    assert_eq!(items.len(), 20);
    let bad: Vec<usize> = items
        .iter()
        .enumerate()
        .filter(|(_, r)| r.is_err())
        .map(|(i, _)| i)
        .collect();
    assert_eq!(bad, vec![3, 7]);
    assert!(matches!(
        items[7],
        Err(PosError::NonFinite {
            field: "rate_z_rad_s",
            ..
        })
    ));
}

#[test]
fn sbet_writer_is_atomic_and_refuses_to_overwrite() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("sbet_out.out");
    let recs = read_sbet(&data("sbet_excerpt.out")).expect("excerpt");
    write_sbet(&path, &recs, false).expect("writes");
    assert_eq!(
        std::fs::read(&path).expect("written"),
        std::fs::read(data("sbet_excerpt.out")).expect("excerpt")
    );
    let err = write_sbet(&path, &recs[..2], false).expect_err("exists");
    assert!(matches!(err, PosError::Write(_)), "{err:?}");
    write_sbet(&path, &recs[..2], true).expect("forced");
    assert_eq!(read_sbet(&path).expect("reads").len(), 2);
}

fn finite() -> impl Strategy<Value = f64> {
    prop_oneof![-1e7..1e7f64, -10.0..10.0f64, Just(0.0), Just(-0.0)]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    #[test]
    fn sbet_write_read_round_trip(vals in prop::collection::vec(prop::array::uniform17(finite()), 0..12)) {
        let recs: Vec<SbetRecord> = vals.iter().map(SbetRecord::from_array).collect();
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("rt.out");
        write_sbet(&path, &recs, false).expect("writes");
        let back = read_sbet(&path).expect("reads");
        prop_assert_eq!(back.len(), recs.len());
        for (a, b) in back.iter().zip(&recs) {
            // Bit-exact (also keeps the sign of −0.0).
            let (x, y) = (a.to_array(), b.to_array());
            for k in 0..17 {
                prop_assert_eq!(x[k].to_bits(), y[k].to_bits());
            }
        }
    }

    #[test]
    fn smrmsg_write_read_round_trip(vals in prop::collection::vec(prop::array::uniform10(0.0..1e3f64), 0..12)) {
        let recs: Vec<SmrmsgRecord> = vals.iter().map(SmrmsgRecord::from_array).collect();
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("rt_smrmsg.out");
        write_smrmsg(&path, &recs, false).expect("writes");
        let back = read_smrmsg(&path).expect("reads");
        prop_assert_eq!(back.len(), recs.len());
        for (a, v) in back.iter().zip(&vals) {
            let arr = a.to_array();
            for k in 0..10 {
                prop_assert!((arr[k] - v[k]).abs() <= 1e-12 * (1.0 + v[k].abs()));
            }
        }
    }

    // Fuzz: arbitrary bytes never make the readers panic.
    #[test]
    fn fuzz_binary_readers_do_not_panic(bytes in prop::collection::vec(any::<u8>(), 0..700)) {
        let _ = parse_sbet(&bytes, Path::new("fuzz.out"));
        let _ = parse_smrmsg(&bytes, Path::new("fuzz.out"));
        let n = SbetReader::new(&bytes[..], "fuzz").count();
        prop_assert!(n <= bytes.len() / 136 + 1);
        let _ = SmrmsgReader::new(&bytes[..], "fuzz").count();
    }

    #[test]
    fn fuzz_text_readers_do_not_panic(bytes in prop::collection::vec(any::<u8>(), 0..400)) {
        let cols = CsvColumns::geodetic_default(AngleUnit::Degrees);
        for d in [Delimiter::Comma, Delimiter::Semicolon, Delimiter::Tab, Delimiter::Whitespace] {
            let fmt = CsvFormat { delimiter: d, header: false, ..CsvFormat::default() };
            let _ = parse_csv_trajectory(&bytes, Path::new("f.csv"), &fmt, &cols);
            let _ = parse_event_csv(&bytes, Path::new("f.csv"), &fmt, &EventColumns::default(), 0.0);
        }
        let text = String::from_utf8_lossy(&bytes);
        let _ = CivilDateTime::parse(&text, "fuzz");
        let _ = parse_utc_offset(&text, "fuzz");
        let _ = gps_time_from_exif(&text, Some(&text), Some(&text), &CameraClock::default());
    }

    // Fuzz by mutation of a valid trajectory file: no panics, and a clean error or a result.
    #[test]
    fn fuzz_csv_mutations_do_not_panic(pos in 0usize..400, byte in any::<u8>(), del in any::<bool>()) {
        let mut bytes = sample_csv().into_bytes();
        let p = pos % bytes.len();
        if del { bytes.remove(p); } else { bytes[p] = byte; }
        let (fmt, cols) = sample_csv_mapping();
        if let Ok(t) = parse_csv_trajectory(&bytes, Path::new("m.csv"), &fmt, &cols) {
            let _ = t.to_trajectory_in(None);
        }
        let mut date = b"2026:02:01 10:00:00".to_vec();
        let n = date.len();
        date[p % n] = byte;
        let _ = gps_time_from_exif(&String::from_utf8_lossy(&date), Some("125"), Some("+01:00"), &CameraClock::default());
    }

    // days_from_civil against counting days year by year and month by month.
    #[test]
    fn days_from_civil_matches_counting(y in 1970i32..2200, m in 1u32..=12, d in 1u32..=28) {
        prop_assert_eq!(days_from_civil(y, m, d), count_days(y, m, d));
        prop_assert_eq!(civil_from_days(days_from_civil(y, m, d)), (y, m, d));
    }
}

// ---------------------------------------------------------------- SMRMSG

#[test]
fn smrmsg_attitude_rms_is_read_in_arc_minutes() {
    // One record built by hand: 60′ = 1°, 30′ = 0.5°, 6′ = 0.1°.
    let vals: [f64; 10] = [
        226926.0, 0.05, 0.06, 0.09, 0.01, 0.011, 0.02, 60.0, 30.0, 6.0,
    ];
    let mut bytes = Vec::new();
    for v in vals {
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    let recs = parse_smrmsg(&bytes, Path::new("smrmsg.out")).expect("reads");
    assert_eq!(recs.len(), 1);
    let s = &recs[0].sigma;
    assert_eq!(recs[0].time_s, 226926.0);
    assert_eq!((s.north_m, s.east_m, s.down_m), (0.05, 0.06, 0.09));
    assert_eq!(
        (s.vel_north_m_s, s.vel_east_m_s, s.vel_down_m_s),
        (0.01, 0.011, 0.02)
    );
    assert!((s.roll_rad - 1f64.to_radians()).abs() < 1e-15);
    assert!((s.pitch_rad - 0.5f64.to_radians()).abs() < 1e-15);
    assert!((s.heading_rad - 0.1f64.to_radians()).abs() < 1e-15);
    assert!((RAD_PER_ARCMIN * 60.0 * 180.0 - PI).abs() < 1e-15);
    // Writing converts back to arc-minutes on disk.
    let out = encode_smrmsg(&recs);
    let heading = f64::from_le_bytes(out[72..80].try_into().expect("8 bytes"));
    assert!((heading - 6.0).abs() < 1e-12);
    // A partial record is named.
    let err = parse_smrmsg(&bytes[..79], Path::new("smrmsg.out")).expect_err("short");
    assert!(matches!(
        err,
        PosError::Truncated {
            byte_offset: 0,
            found: 79,
            record_len: 80,
            ..
        }
    ));
}

#[test]
fn smrmsg_sigma_is_interpolated_linearly() {
    let mk = |t: f64, v: f64| {
        SmrmsgRecord::from_array(&[t, v, 2.0 * v, 3.0 * v, v, v, v, 10.0 * v, v, v])
    };
    let track =
        SigmaTrack::new(vec![mk(100.0, 1.0), mk(101.0, 3.0), mk(102.0, 2.0)], "s").expect("track");
    let s = track.sigma_at(100.25, "img").expect("inside");
    assert!((s.north_m - 1.5).abs() < 1e-12);
    assert!((s.east_m - 3.0).abs() < 1e-12);
    assert!((s.roll_rad - 15.0 * RAD_PER_ARCMIN).abs() < 1e-15);
    let s = track.sigma_at(101.5, "img").expect("inside");
    assert!((s.down_m - 7.5).abs() < 1e-12);
    // Up to one spacing beyond the ends: the end value; further: an error naming the image.
    assert_eq!(track.sigma_at(102.5, "img").expect("near end").north_m, 2.0);
    let err = track.sigma_at(104.0, "IMG_7.JPG").expect_err("outside");
    assert!(err.to_string().contains("IMG_7.JPG"), "{err}");
    assert!(SigmaTrack::new(vec![mk(1.0, 1.0), mk(1.0, 1.0)], "s").is_err());
}

// ---------------------------------------------------------------- time

/// Days since 1970-01-01 by counting (independent of the library's algorithm).
fn count_days(y: i32, m: u32, d: u32) -> i64 {
    let leap = |y: i32| (y % 4 == 0 && y % 100 != 0) || y % 400 == 0;
    let mut days = 0i64;
    for yy in 1970..y {
        days += if leap(yy) { 366 } else { 365 };
    }
    let ml = [31, 28, 31, 30, 31, 30, 31, 31, 30, 31, 30, 31];
    for mm in 1..m {
        days += ml[(mm - 1) as usize] + i64::from(mm == 2 && leap(y));
    }
    days + i64::from(d) - 1
}

#[test]
fn gps_week_and_seconds_of_a_known_date() {
    // 2026-02-01T10:00:00.125 UTC; by definition GPS = UTC + 18 s, epoch 1980-01-06 (a Sunday).
    let days = count_days(2026, 2, 1) - count_days(1980, 1, 6);
    let week = days / 7;
    let sow = (days % 7) as f64 * 86400.0 + 10.0 * 3600.0 + 0.125 + 18.0;
    assert_eq!(days % 7, 0); // 2026-02-01 is a Sunday, the first day of a GPS week
    let utc = CivilDateTime::new(2026, 2, 1, 10, 0, 0.125);
    let g = gps_seconds_of_week_from_utc(&utc, 18).expect("valid");
    assert_eq!(g.week, week);
    assert!(
        (g.seconds_of_week - sow).abs() < 1e-9,
        "{} vs {sow}",
        g.seconds_of_week
    );
    // Inverse.
    let back = g.to_utc(18);
    assert_eq!(
        (back.year, back.month, back.day, back.hour, back.minute),
        (2026, 2, 1, 10, 0)
    );
    assert!((back.second - 0.125).abs() < 1e-9);

    // The same instant from EXIF strings, camera at UTC+01:00 with a 0.5 s slow clock.
    let clock = CameraClock {
        correction_s: 0.5,
        ..CameraClock::default()
    };
    let g2 = gps_time_from_exif("2026:02:01 10:59:59", Some("625"), Some("+01:00"), &clock)
        .expect("valid EXIF");
    assert_eq!(g2.week, week);
    assert!((g2.seconds_of_week - sow).abs() < 1e-9);
    // Without OffsetTimeOriginal the clock's own offset applies.
    let clock = CameraClock {
        utc_offset_s: -5.0 * 3600.0,
        use_exif_offset: false,
        ..CameraClock::default()
    };
    let g3 = gps_time_from_exif("2026:02:01 05:00:00", Some("125"), Some("+09:00"), &clock)
        .expect("valid");
    assert!((g3.seconds_of_week - sow).abs() < 1e-9);
    // Leap-second table, and week roll-over on Saturday night.
    assert_eq!(
        gps_minus_utc_s(&CivilDateTime::new(2016, 12, 31, 23, 59, 59.0)),
        17
    );
    assert_eq!(
        gps_minus_utc_s(&CivilDateTime::new(2017, 1, 1, 0, 0, 0.0)),
        18
    );
    assert_eq!(
        gps_minus_utc_s(&CivilDateTime::new(1980, 1, 6, 0, 0, 0.0)),
        0
    );
    let sat = gps_seconds_of_week_from_utc(&CivilDateTime::new(2026, 1, 31, 23, 59, 50.0), 18)
        .expect("ok");
    assert_eq!(sat.week, week);
    assert!((sat.seconds_of_week - 8.0).abs() < 1e-9);
    assert!(gps_seconds_of_week_from_utc(&CivilDateTime::new(1980, 1, 5, 0, 0, 0.0), 0).is_err());
}

#[test]
fn bad_exif_strings_name_the_field() {
    // Absurd clock corrections give errors, not panics or overflow.
    for correction_s in [1e300, -1e300, f64::NAN, f64::INFINITY] {
        let c = CameraClock {
            correction_s,
            ..CameraClock::default()
        };
        assert!(
            gps_time_from_exif("2026:02:01 10:00:00", None, None, &c).is_err(),
            "{correction_s}"
        );
    }
    assert_eq!(subsec_fraction("050", "s").expect("digits"), 0.05);
    assert_eq!(subsec_fraction(" 5\0", "s").expect("digits"), 0.5);
    assert_eq!(subsec_fraction("", "s").expect("empty"), 0.0);
    let c = CameraClock::default();
    let e = gps_time_from_exif("2026:13:01 10:00:00", None, None, &c).expect_err("month 13");
    assert!(
        matches!(
            e,
            PosError::TimeParse {
                field: "DateTimeOriginal",
                ..
            }
        ),
        "{e:?}"
    );
    let e = gps_time_from_exif("2026:02:01 10:00:00", Some("12a"), None, &c).expect_err("subsec");
    assert!(
        matches!(
            e,
            PosError::TimeParse {
                field: "SubSecTimeOriginal",
                ..
            }
        ),
        "{e:?}"
    );
    let e = gps_time_from_exif("2026:02:01 10:00:00", None, Some("+1:0"), &c).expect_err("offset");
    assert!(
        matches!(
            e,
            PosError::TimeParse {
                field: "OffsetTimeOriginal",
                ..
            }
        ),
        "{e:?}"
    );
    // ISO form with inline fraction and offset is accepted.
    let (dt, off) = CivilDateTime::parse("2026-02-01T10:00:00.125+02:30", "t").expect("iso");
    assert_eq!(off, Some(9000));
    assert!((dt.second - 0.125).abs() < 1e-12);
}

// ---------------------------------------------------------------- interpolation

fn origin() -> Geodetic {
    Geodetic::new(45.3f64.to_radians(), 7.1f64.to_radians(), 512.0)
}

/// A sample at local-frame position `p` with local-frame velocity `v` (converted to the
/// vehicle's ENU exactly).
fn sample_local(
    frame: &LocalTangentFrame,
    t: f64,
    p: Vector3<f64>,
    v: Option<Vector3<f64>>,
    rph: (f64, f64, f64),
) -> TrajectorySample {
    let g = frame.geodetic_from_enu(&p);
    let vehicle_enu_from_map: Matrix3<f64> =
        enu_from_ned_same_point() * frame.enu_from_ned_at(&g).transpose();
    TrajectorySample {
        time_s: t,
        geodetic: g,
        velocity_enu_m_s: v.map(|v| vehicle_enu_from_map * v),
        roll_rad: rph.0,
        pitch_rad: rph.1,
        heading_rad: rph.2,
    }
}

#[test]
fn hermite_is_exact_for_a_cubic_trajectory() {
    let frame = LocalTangentFrame::new(origin());
    let (a, b, c, d) = (
        Vector3::new(300.0, -200.0, 1000.0),
        Vector3::new(55.0, 12.0, -1.5),
        Vector3::new(0.8, -0.3, 0.05),
        Vector3::new(-0.02, 0.015, 0.001),
    );
    let p = |t: f64| a + b * t + c * (t * t) + d * (t * t * t);
    let v = |t: f64| b + c * (2.0 * t) + d * (3.0 * t * t);
    let knots = [0.0, 0.7, 1.9, 2.5, 4.0];
    let samples = knots
        .iter()
        .map(|&t| sample_local(&frame, t, p(t), Some(v(t)), (0.01, -0.02, 1.0)))
        .collect();
    let traj = Trajectory::new(samples, "cubic").expect("trajectory");
    for i in 0..=80 {
        let t = 4.0 * f64::from(i) / 80.0;
        let s = traj.sample_at(t, "img").expect("inside");
        let got = frame.enu_from_geodetic(&s.geodetic);
        assert!((got - p(t)).norm() < 1e-6, "t {t}: {}", (got - p(t)).norm());
        let v_map =
            frame.enu_from_ned_at(&s.geodetic) * enu_from_ned_same_point() * s.velocity_enu_m_s;
        assert!(
            (v_map - v(t)).norm() < 1e-7,
            "t {t}: {}",
            (v_map - v(t)).norm()
        );
        assert!((s.velocity_map_m_s(&frame) - v_map).norm() < 1e-12);
        assert!((s.position_map_m(&frame) - got).norm() < 1e-12);
    }
}

#[test]
fn hermite_error_on_circular_motion_is_within_the_bound() {
    let frame = LocalTangentFrame::new(origin());
    let (r, w, h) = (100.0, 0.5, 0.2);
    let p = |t: f64| Vector3::new(r * (w * t).cos(), r * (w * t).sin(), 50.0);
    let v = |t: f64| Vector3::new(-r * w * (w * t).sin(), r * w * (w * t).cos(), 0.0);
    let samples = (0..=50)
        .map(|k| {
            let t = f64::from(k) * h;
            sample_local(&frame, t, p(t), Some(v(t)), (0.0, 0.0, 0.0))
        })
        .collect();
    let traj = Trajectory::new(samples, "circle").expect("trajectory");
    // Per component |e| ≤ max|p⁗| h⁴ / 384 = r ω⁴ h⁴ / 384; two components.
    let bound = 2f64.sqrt() * r * w.powi(4) * h.powi(4) / 384.0;
    let mut worst: f64 = 0.0;
    for i in 0..=997 {
        let t = 10.0 * f64::from(i) / 997.0;
        let s = traj.sample_at(t, "img").expect("inside");
        let e = (frame.enu_from_geodetic(&s.geodetic) - p(t)).norm();
        worst = worst.max(e);
    }
    assert!(worst <= bound + 1e-7, "worst {worst} m, bound {bound} m");
    // The bound is tight enough to mean something: linear interpolation would break it.
    let chord_sag = r * (1.0 - (w * h / 2.0).cos());
    assert!(chord_sag > 100.0 * bound);
}

#[test]
fn velocities_are_estimated_exactly_for_quadratic_motion() {
    let frame = LocalTangentFrame::new(origin());
    let p = |t: f64| {
        Vector3::new(
            10.0 + 30.0 * t + 0.5 * t * t,
            -5.0 * t - 0.2 * t * t,
            100.0 + 0.1 * t * t,
        )
    };
    let v = |t: f64| Vector3::new(30.0 + t, -5.0 - 0.4 * t, 0.2 * t);
    let knots = [0.0, 0.5, 1.1, 1.5, 2.6];
    let samples = knots
        .iter()
        .map(|&t| sample_local(&frame, t, p(t), None, (0.0, 0.0, 0.3)))
        .collect();
    let traj = Trajectory::new(samples, "quadratic").expect("trajectory");
    for (s, vel) in traj.samples().iter().zip(traj.velocities_enu_m_s()) {
        let v_map = frame.enu_from_ned_at(&s.geodetic) * enu_from_ned_same_point() * vel;
        assert!(
            (v_map - v(s.time_s)).norm() < 1e-6,
            "t {}: {}",
            s.time_s,
            (v_map - v(s.time_s)).norm()
        );
    }
}

#[test]
fn attitude_slerp_crosses_north_the_short_way() {
    let g = origin();
    let mk = |t: f64, heading_deg: f64| TrajectorySample {
        time_s: t,
        geodetic: g,
        velocity_enu_m_s: Some(Vector3::zeros()),
        roll_rad: 5f64.to_radians(),
        pitch_rad: -3f64.to_radians(),
        heading_rad: heading_deg.to_radians(),
    };
    let traj = Trajectory::new(vec![mk(10.0, 359.0), mk(11.0, 1.0), mk(12.0, 3.0)], "wrap")
        .expect("trajectory");
    for (t, expect_deg) in [
        (10.5, 0.0),
        (10.25, 359.5),
        (10.75, 0.5),
        (11.5, 2.0),
        (12.0, 3.0),
    ] {
        let s = traj.sample_at(t, "img").expect("inside");
        assert!(
            ang_diff(s.heading_rad, f64::to_radians(expect_deg)).abs() < 1e-9,
            "t {t}: {}",
            s.heading_rad.to_degrees()
        );
        assert!((0.0..2.0 * PI).contains(&s.heading_rad));
        // A pure heading change keeps roll and pitch.
        assert!((s.roll_rad - 5f64.to_radians()).abs() < 1e-9);
        assert!((s.pitch_rad + 3f64.to_radians()).abs() < 1e-9);
    }
}

#[test]
fn out_of_range_time_names_the_image() {
    let recs = read_sbet(&data("sbet_excerpt.out")).expect("excerpt");
    let traj = Trajectory::from_sbet(&recs, "sbet_excerpt.out").expect("trajectory");
    let (t0, t1) = traj.time_span_s();
    let err = traj
        .sample_at(t1 + 0.01, "IMG_0042.JPG")
        .expect_err("after the end");
    assert!(matches!(err, PosError::OutOfRange { .. }));
    assert!(err.to_string().contains("IMG_0042.JPG"), "{err}");
    assert!(traj.sample_at(t0 - 1.0, "IMG_0001.JPG").is_err());
    assert!(traj.sample_at(f64::NAN, "IMG_NAN.JPG").is_err());
    // At a record time the interpolation returns the record (with the true heading).
    let s = traj
        .sample_at(recs[5].time_s, "IMG_0005.JPG")
        .expect("inside");
    assert!((s.geodetic.lat_rad - recs[5].lat_rad).abs() < 1e-13);
    assert!((s.geodetic.lon_rad - recs[5].lon_rad).abs() < 1e-13);
    assert!((s.geodetic.h_m - recs[5].height_m).abs() < 1e-6);
    assert!(ang_diff(s.heading_rad, recs[5].true_heading_rad()).abs() < 1e-9);
    assert!((s.roll_rad - recs[5].roll_rad).abs() < 1e-9);
    assert!((s.velocity_enu_m_s - recs[5].velocity_enu_m_s()).norm() < 1e-6);
    // Between records: close to the neighbours, σ attached from a track.
    let track = SigmaTrack::new(
        vec![
            SmrmsgRecord::from_array(&[t0, 0.1, 0.1, 0.2, 0.01, 0.01, 0.02, 1.0, 1.0, 3.0]),
            SmrmsgRecord::from_array(&[t1, 0.3, 0.3, 0.4, 0.01, 0.01, 0.02, 1.0, 1.0, 5.0]),
        ],
        "smrmsg",
    )
    .expect("track");
    let traj = traj.with_sigma(track);
    let tm = 0.5 * (t0 + t1);
    let s = traj.sample_at(tm, "IMG_MID.JPG").expect("inside");
    let sig = s.sigma.expect("σ");
    assert!((sig.north_m - 0.2).abs() < 1e-12);
    assert!((sig.heading_rad - 4.0 * RAD_PER_ARCMIN).abs() < 1e-15);
}

// ---------------------------------------------------------------- CSV

fn sample_csv() -> String {
    "# exported trajectory\n\
     time;lat_deg;lon_deg;h;roll;pitch;heading;sd_e;sd_n;sd_u\n\
     1000,0;45,3;7,1;512,0;1,0;2,0;359,0;0,02;0,03;0,05\n\
     1000,5;45,3001;7,1001;513,0;1,5;2,5;1,0;0,02;0,03;0,05\n\
     \n\
     1001,0;45,3002;7,1002;514,0;2,0;3,0;3,0;0,04;0,05;0,07\n"
        .to_string()
}

fn sample_csv_mapping() -> (CsvFormat, CsvColumns) {
    let fmt = CsvFormat {
        delimiter: Delimiter::Semicolon,
        decimal_comma: true,
        ..CsvFormat::default()
    };
    let cols = CsvColumns {
        time: "time".into(),
        position: CsvPositionColumns::Geodetic {
            lat: "lat_deg".into(),
            lon: "lon_deg".into(),
            unit: AngleUnit::Degrees,
        },
        height: "h".into(),
        roll: 4.into(),
        pitch: 5.into(),
        heading: "heading".into(),
        angle_unit: AngleUnit::Degrees,
        velocity_enu: None,
        sigma_position_enu: Some(["sd_e".into(), "sd_n".into(), "sd_u".into()]),
        sigma_attitude: None,
        sigma_angle_unit: AngleUnit::Degrees,
    };
    (fmt, cols)
}

#[test]
fn csv_trajectory_with_named_columns_and_decimal_comma() {
    let (fmt, cols) = sample_csv_mapping();
    let t = parse_csv_trajectory(sample_csv().as_bytes(), Path::new("t.csv"), &fmt, &cols)
        .expect("parses");
    assert_eq!(t.records.len(), 3);
    assert_eq!(t.records[2].line, 6);
    let r = &t.records[1];
    assert_eq!(r.time_s, 1000.5);
    match r.position {
        CsvPosition::Geodetic(g) => {
            assert!((g.lat_rad - 45.3001f64.to_radians()).abs() < 1e-15);
            assert!((g.lon_rad - 7.1001f64.to_radians()).abs() < 1e-15);
            assert_eq!(g.h_m, 513.0);
        }
        other => panic!("{other:?}"),
    }
    assert!((r.heading_rad - 1f64.to_radians()).abs() < 1e-15);
    assert!((r.roll_rad - 1.5f64.to_radians()).abs() < 1e-15);
    let sig = r.sigma.expect("σ");
    assert_eq!((sig.east_m, sig.north_m, sig.down_m), (0.02, 0.03, 0.05));
    let traj = t.to_trajectory_in(None).expect("trajectory");
    let s = traj.sample_at(1000.25, "img").expect("inside");
    // Heading between 359° and 1°: near 0°, not 180°.
    assert!(ang_diff(s.heading_rad, 0.0).abs() < 0.5f64.to_radians());
    assert!((s.sigma.expect("σ").down_m - 0.05).abs() < 1e-12);
}

#[test]
fn csv_local_and_whitespace_and_radians() {
    let frame = LocalTangentFrame::new(origin());
    let text = "0.0 10 20 30 0 0 0.1\n1.0 11 21 30 0 0 0.2\n";
    let cols = CsvColumns {
        position: CsvPositionColumns::Local {
            x: 1.into(),
            y: 2.into(),
        },
        ..CsvColumns::geodetic_default(AngleUnit::Radians)
    };
    let fmt = CsvFormat {
        delimiter: Delimiter::Whitespace,
        header: false,
        ..CsvFormat::default()
    };
    let t = parse_csv_trajectory(text.as_bytes(), Path::new("l.txt"), &fmt, &cols).expect("parses");
    assert!(t.to_trajectory_in(None).is_err());
    let traj = t.to_trajectory_in(Some(&frame)).expect("trajectory");
    let p = frame.enu_from_geodetic(&traj.samples()[1].geodetic);
    assert!((p - Vector3::new(11.0, 21.0, 30.0)).norm() < 1e-6);
    assert_eq!(traj.samples()[1].heading_rad, 0.2);
}

#[test]
fn csv_errors_name_line_and_column() {
    let (fmt, cols) = sample_csv_mapping();
    let bad = sample_csv().replace("1000,5;45,3001;7,1001;513,0", "1000,5;45,3001;x7;513,0");
    let err = parse_csv_trajectory(bad.as_bytes(), Path::new("t.csv"), &fmt, &cols)
        .expect_err("bad number");
    match &err {
        PosError::Text {
            line,
            column,
            field,
            ..
        } => {
            assert_eq!((*line, *column, field.as_str()), (4, 3, "lon"));
        }
        other => panic!("{other:?}"),
    }
    assert!(err.to_string().contains("t.csv:4: column 3"), "{err}");
    // Missing column.
    let short = sample_csv().replace(";0,04;0,05;0,07", ";0,04");
    let err = parse_csv_trajectory(short.as_bytes(), Path::new("t.csv"), &fmt, &cols)
        .expect_err("short line");
    assert!(
        matches!(
            err,
            PosError::Text {
                line: 6,
                column: 9,
                ..
            }
        ),
        "{err:?}"
    );
    // Unknown column name.
    let mut cols2 = cols.clone();
    cols2.heading = CsvColumn::Name("yaw".into());
    let err = parse_csv_trajectory(sample_csv().as_bytes(), Path::new("t.csv"), &fmt, &cols2)
        .expect_err("no yaw");
    assert!(
        matches!(err, PosError::UnknownColumn { line: 2, .. }),
        "{err:?}"
    );
    // Latitude out of range and non-finite values.
    let nan = sample_csv().replace("514,0", "NaN");
    let err =
        parse_csv_trajectory(nan.as_bytes(), Path::new("t.csv"), &fmt, &cols).expect_err("nan");
    assert!(
        matches!(
            err,
            PosError::Text {
                line: 6,
                column: 4,
                ..
            }
        ),
        "{err:?}"
    );
    let lat = sample_csv().replace("45,3002", "95");
    assert!(parse_csv_trajectory(lat.as_bytes(), Path::new("t.csv"), &fmt, &cols).is_err());
    // Times not increasing name the record.
    let dup = sample_csv().replace("1001,0;", "1000,5;");
    let t = parse_csv_trajectory(dup.as_bytes(), Path::new("t.csv"), &fmt, &cols).expect("parses");
    assert!(matches!(
        t.to_trajectory_in(None),
        Err(PosError::NotIncreasing { record: 2, .. })
    ));
}

#[test]
fn event_csv_reads_names_and_times() {
    let text = "image,gps_time\nIMG_0001.JPG,226926.05\n\"IMG_0002.JPG\", 226926.55\n";
    let fmt = CsvFormat::default();
    let cols = EventColumns {
        image: "image".into(),
        time: "gps_time".into(),
    };
    let ev =
        parse_event_csv(text.as_bytes(), Path::new("ev.csv"), &fmt, &cols, -0.05).expect("parses");
    assert_eq!(ev.len(), 2);
    assert_eq!(ev[1].image, "IMG_0002.JPG");
    assert!((ev[1].time_s - 226926.5).abs() < 1e-9);
    let bad = "image,gps_time\nIMG_0001.JPG,abc\n";
    let err =
        parse_event_csv(bad.as_bytes(), Path::new("ev.csv"), &fmt, &cols, 0.0).expect_err("bad");
    assert!(
        matches!(
            err,
            PosError::Text {
                line: 2,
                column: 2,
                ..
            }
        ),
        "{err:?}"
    );
    // Events inside the SBET excerpt interpolate; one outside names its image.
    let recs = read_sbet(&data("sbet_excerpt.out")).expect("excerpt");
    let traj = Trajectory::from_sbet(&recs, "sbet").expect("trajectory");
    assert_eq!(traj.sample_events(&ev).expect("inside").len(), 2);
    let late = parse_event_csv(
        b"IMG_9.JPG,226999\n",
        Path::new("e"),
        &CsvFormat {
            header: false,
            ..fmt
        },
        &EventColumns::default(),
        0.0,
    )
    .expect("parses");
    let err = traj.sample_events(&late).expect_err("outside");
    assert!(err.to_string().contains("IMG_9.JPG"));
}

#[test]
fn sbet_window_keeps_the_bracketing_records() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("w.out");
    let recs = read_sbet(&data("sbet_excerpt.out")).expect("excerpt");
    write_sbet(&path, &recs, false).expect("writes");
    // Records are 0.2 s apart from 226926.0; the window [226926.5, 226927.1] needs 226926.4
    // .. 226927.2.
    let w = read_sbet_window(&path, 226926.5, 226927.1).expect("reads");
    assert_eq!(w.first().map(|r| r.time_s), Some(recs[2].time_s));
    assert_eq!(w.last().map(|r| r.time_s), Some(recs[6].time_s));
    assert_eq!(w, recs[2..=6].to_vec());
    let traj = Trajectory::from_sbet(&w, "w").expect("trajectory");
    assert!(traj.sample_at(226926.5, "a").is_ok() && traj.sample_at(226927.1, "b").is_ok());
}

/// A minimal JPEG (SOI, APP1 with a hand-built little-endian TIFF/EXIF block, EOI) holding
/// DateTimeOriginal, OffsetTimeOriginal and SubSecTimeOriginal, laid out after the TIFF 6.0 /
/// EXIF 2.31 specifications.
fn jpeg_with_exif_time(dt: &str, offset: &str, subsec: &str) -> Vec<u8> {
    assert_eq!(dt.len(), 19);
    assert_eq!(offset.len(), 6);
    assert!(subsec.len() <= 3);
    let mut t = Vec::new();
    let u16le = |t: &mut Vec<u8>, v: u16| t.extend_from_slice(&v.to_le_bytes());
    let u32le = |t: &mut Vec<u8>, v: u32| t.extend_from_slice(&v.to_le_bytes());
    t.extend_from_slice(b"II*\0");
    u32le(&mut t, 8); // IFD0 at 8
    u16le(&mut t, 1); // one entry: the Exif IFD pointer
    u16le(&mut t, 0x8769);
    u16le(&mut t, 4); // LONG
    u32le(&mut t, 1);
    u32le(&mut t, 26); // Exif IFD at 8 + 2 + 12 + 4
    u32le(&mut t, 0); // no next IFD
    u16le(&mut t, 3); // Exif IFD: 3 entries, sorted by tag
    u16le(&mut t, 0x9003); // DateTimeOriginal, ASCII 20, at 68
    u16le(&mut t, 2);
    u32le(&mut t, 20);
    u32le(&mut t, 68);
    u16le(&mut t, 0x9011); // OffsetTimeOriginal, ASCII 7, at 88
    u16le(&mut t, 2);
    u32le(&mut t, 7);
    u32le(&mut t, 88);
    u16le(&mut t, 0x9291); // SubSecTimeOriginal, ASCII ≤ 4, inline
    u16le(&mut t, 2);
    u32le(&mut t, subsec.len() as u32 + 1);
    let mut inline = subsec.as_bytes().to_vec();
    inline.resize(4, 0);
    t.extend_from_slice(&inline);
    u32le(&mut t, 0);
    assert_eq!(t.len(), 68);
    t.extend_from_slice(dt.as_bytes());
    t.push(0);
    t.extend_from_slice(offset.as_bytes());
    t.push(0);
    let mut app1 = b"Exif\0\0".to_vec();
    app1.extend_from_slice(&t);
    let mut jpeg = vec![0xFF, 0xD8, 0xFF, 0xE1];
    jpeg.extend_from_slice(&(app1.len() as u16 + 2).to_be_bytes());
    jpeg.extend_from_slice(&app1);
    jpeg.extend_from_slice(&[0xFF, 0xD9]);
    jpeg
}

#[test]
fn exposure_event_from_exif_of_an_image_file() {
    let dir = tempfile::tempdir().expect("tempdir");
    let img = dir.path().join("IMG_0100.JPG");
    std::fs::write(
        &img,
        jpeg_with_exif_time("2026:02:01 11:00:00", "+01:00", "125"),
    )
    .expect("write");
    let strings = read_exif_time_strings(&img).expect("EXIF");
    assert_eq!(
        strings.date_time_original.as_deref(),
        Some("2026:02:01 11:00:00")
    );
    assert_eq!(strings.offset_time_original.as_deref(), Some("+01:00"));
    assert_eq!(strings.sub_sec_time_original.as_deref(), Some("125"));
    let (ev, gps) = event_from_exif(&img, &CameraClock::default(), 0.0).expect("event");
    // 2026-02-01T10:00:00.125 UTC, a Sunday: seconds of week = 10 h + 0.125 s + 18 s.
    let days = count_days(2026, 2, 1) - count_days(1980, 1, 6);
    assert_eq!(gps.week, days / 7);
    assert_eq!(ev.image, "IMG_0100.JPG");
    assert!((ev.time_s - (36000.125 + 18.0)).abs() < 1e-9);
    // Counted from the previous week (a trajectory that began before Sunday 00:00 GPS).
    let ev_prev =
        event_from_exif_in_week(&img, &CameraClock::default(), 0.0, gps.week - 1).expect("event");
    assert!((ev_prev.time_s - (604_800.0 + 36000.125 + 18.0)).abs() < 1e-9);
    // An image without EXIF is a named error.
    let bare = dir.path().join("bare.jpg");
    std::fs::write(&bare, [0xFF, 0xD8, 0xFF, 0xD9]).expect("write");
    let err = event_from_exif(&bare, &CameraClock::default(), 0.0).expect_err("no EXIF");
    assert!(err.to_string().contains("bare.jpg"), "{err}");
}

// ---------------------------------------------------------------- projection

/// Meridian arc length from the equator, by composite Simpson quadrature of the meridian
/// radius of curvature a(1 − e²)/(1 − e² sin²φ)^{3/2} (independent of the Krüger series).
fn meridian_arc_m(lat_rad: f64) -> f64 {
    use boresight::geom::{WGS84_A_M, WGS84_E2};
    let m = |p: f64| WGS84_A_M * (1.0 - WGS84_E2) / (1.0 - WGS84_E2 * p.sin().powi(2)).powf(1.5);
    let n = 20_000;
    let h = lat_rad / f64::from(n);
    let mut sum = m(0.0) + m(lat_rad);
    for i in 1..n {
        sum += if i % 2 == 1 { 4.0 } else { 2.0 } * m(h * f64::from(i));
    }
    sum * h / 3.0
}

#[test]
fn utm_on_the_central_meridian_is_the_scaled_meridian_arc() {
    let tm = TransverseMercator::utm(32, true).expect("zone");
    for lat in [0.0, 10.0, 33.3, 45.3, 60.0, 80.0] {
        let (e, n) = tm.forward(&Geodetic::new(f64::to_radians(lat), 9f64.to_radians(), 0.0));
        assert!((e - 500_000.0).abs() < 1e-6, "lat {lat}: e {e}");
        let expect = 0.9996 * meridian_arc_m(f64::to_radians(lat));
        assert!((n - expect).abs() < 1e-4, "lat {lat}: {n} vs {expect}");
    }
    let south = TransverseMercator::utm(32, false).expect("zone");
    let (_, n) = south.forward(&Geodetic::new(-30f64.to_radians(), 9f64.to_radians(), 0.0));
    assert!((n - (10_000_000.0 - 0.9996 * meridian_arc_m(30f64.to_radians()))).abs() < 1e-4);
    assert!(TransverseMercator::utm(61, true).is_err());
}

#[test]
fn utm_is_conformal_and_its_convergence_matches_the_grid() {
    // Conformal: the image of a small north step and a small east step (equal ground length)
    // are equal in length and perpendicular.
    let tm = TransverseMercator::utm(33, true).expect("zone");
    let g = Geodetic::new(52.0f64.to_radians(), 17.5f64.to_radians(), 0.0);
    let (e0, n0) = tm.forward(&g);
    let d = 1e-6;
    let (en, nn) = tm.forward(&Geodetic::new(g.lat_rad + d, g.lon_rad, 0.0));
    let (ee, ne) = tm.forward(&Geodetic::new(g.lat_rad, g.lon_rad + d, 0.0));
    use boresight::geom::{WGS84_A_M, WGS84_E2};
    let w = (1.0 - WGS84_E2 * g.lat_rad.sin().powi(2)).sqrt();
    let m_radius = WGS84_A_M * (1.0 - WGS84_E2) / w.powi(3);
    let n_radius = WGS84_A_M / w;
    let north = Vector3::new(en - e0, nn - n0, 0.0) / (m_radius * d);
    let east = Vector3::new(ee - e0, ne - n0, 0.0) / (n_radius * g.lat_rad.cos() * d);
    assert!(
        (north.norm() - east.norm()).abs() < 1e-6,
        "{} {}",
        north.norm(),
        east.norm()
    );
    assert!(north.dot(&east).abs() < 1e-6);
    // Convergence: the east step makes the angle γ with grid east, the north step with grid
    // north; and γ ≈ Δλ sin φ.
    let gamma = tm.meridian_convergence_rad(&g);
    assert!((gamma - (-north.x).atan2(north.y)).abs() < 1e-6);
    assert!((gamma - (2.5f64.to_radians() * g.lat_rad.sin())).abs() < 1e-3);
    assert!(gamma > 0.0);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]
    #[test]
    fn utm_inverse_undoes_forward(lat in -80.0..84.0f64, dlon in -4.0..4.0f64, zone in 1u32..=60) {
        let tm = TransverseMercator::utm(zone, lat >= 0.0).expect("zone");
        let g = Geodetic::new(lat.to_radians(), tm.central_meridian_rad + dlon.to_radians(), 12.5);
        let (e, n) = tm.forward(&g);
        let back = tm.inverse(e, n, 12.5);
        prop_assert!((back.lat_rad - g.lat_rad).abs() < 1e-11);
        prop_assert!(ang_diff(back.lon_rad, g.lon_rad).abs() < 1e-11);
        prop_assert_eq!(back.h_m, 12.5);
    }
}

/// Live cross-check against PROJ's `cs2cs` (installed on the development machine; the test
/// says so and checks nothing more when it is missing).
#[test]
fn utm_agrees_with_proj_cs2cs_when_available() {
    let pts = [
        (7.5, 45.3),
        (11.9, 47.1),
        (6.1, 36.0),
        (9.0, 70.0),
        (10.3, 0.5),
    ];
    let input: String = pts
        .iter()
        .map(|(lon, lat)| format!("{lon} {lat}\n"))
        .collect();
    let child = std::process::Command::new("cs2cs")
        .args([
            "-f",
            "%.6f",
            "+proj=longlat",
            "+datum=WGS84",
            "+to",
            "+proj=utm",
            "+zone=32",
            "+datum=WGS84",
        ])
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn();
    let Ok(mut child) = child else {
        eprintln!("cs2cs not found: PROJ cross-check skipped");
        return;
    };
    {
        use std::io::Write;
        let mut stdin = child.stdin.take().expect("stdin");
        stdin.write_all(input.as_bytes()).expect("write");
    }
    let out = child.wait_with_output().expect("cs2cs runs");
    let text = String::from_utf8(out.stdout).expect("utf8");
    let tm = TransverseMercator::utm(32, true).expect("zone");
    let mut n_lines = 0;
    for (line, (lon, lat)) in text.lines().zip(pts) {
        let v: Vec<f64> = line
            .split_whitespace()
            .map(|x| x.parse().expect("number"))
            .collect();
        let (e, n) = tm.forward(&Geodetic::new(
            f64::to_radians(lat),
            f64::to_radians(lon),
            0.0,
        ));
        assert!(
            (e - v[0]).abs() < 1e-5 && (n - v[1]).abs() < 1e-5,
            "{lon} {lat}: ours {e} {n}, PROJ {} {}",
            v[0],
            v[1]
        );
        n_lines += 1;
    }
    assert_eq!(n_lines, pts.len());
}

#[test]
fn csv_projected_trajectory_with_grid_heading() {
    let tm = TransverseMercator::utm(32, true).expect("zone");
    let g0 = Geodetic::new(45.3f64.to_radians(), 11.0f64.to_radians(), 300.0);
    let g1 = Geodetic::new(45.3005f64.to_radians(), 11.0f64.to_radians(), 301.0);
    let (e0, n0) = tm.forward(&g0);
    let (e1, n1) = tm.forward(&g1);
    let text =
        format!("t,e,n,h,r,p,y\n0,{e0:.4},{n0:.4},300,0,0,10\n1,{e1:.4},{n1:.4},301,0,0,10\n");
    let cols = CsvColumns {
        position: CsvPositionColumns::Projected {
            easting: "e".into(),
            northing: "n".into(),
        },
        ..CsvColumns::geodetic_default(AngleUnit::Degrees)
    };
    let t = parse_csv_trajectory(
        text.as_bytes(),
        Path::new("p.csv"),
        &CsvFormat::default(),
        &cols,
    )
    .expect("parses");
    assert!(t.to_trajectory_in(None).is_err());
    let traj = t.to_trajectory_projected(&tm, true).expect("trajectory");
    let s = &traj.samples()[0];
    assert!((s.geodetic.lat_rad - g0.lat_rad).abs() < 1e-10);
    assert!((s.geodetic.lon_rad - g0.lon_rad).abs() < 1e-10);
    let gamma = tm.meridian_convergence_rad(&g0);
    assert!(
        gamma.to_degrees() > 1.0,
        "2° east of the central meridian at 45°: γ ≈ 1.4°"
    );
    assert!((s.heading_rad - (10f64.to_radians() + gamma)).abs() < 1e-9);
    let plain = t.to_trajectory_projected(&tm, false).expect("trajectory");
    assert_eq!(plain.samples()[0].heading_rad, 10f64.to_radians());
}

#[test]
fn trajectory_rejects_bad_samples_by_record() {
    let mut recs = read_sbet(&data("sbet_excerpt.out")).expect("excerpt");
    recs[4].lat_rad = 2.0;
    let err = Trajectory::from_sbet(&recs, "sbet_excerpt.out").expect_err("latitude");
    assert!(
        matches!(
            err,
            PosError::BadValue {
                record: 4,
                field: "lat_rad",
                ..
            }
        ),
        "{err:?}"
    );
    recs[4].lat_rad = recs[3].lat_rad;
    recs[9].time_s = recs[8].time_s;
    let err = Trajectory::from_sbet(&recs, "sbet_excerpt.out").expect_err("time");
    assert!(
        matches!(err, PosError::NotIncreasing { record: 9, .. }),
        "{err:?}"
    );
    assert!(matches!(
        Trajectory::from_sbet(&recs[..1], "one"),
        Err(PosError::TooFewSamples { count: 1, .. })
    ));
}
