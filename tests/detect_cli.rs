//! `boresight detect`, run as the built binary: the JSON/CSV contract, chessboards and coded
//! targets on real images, bit depths and colour, per-file errors, shards and merging, EXIF,
//! overwrite protection.

use super::cli_util::{path_str as s, read_json, run_detect as run};
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A path inside the checkout (shared with `clilean`).
pub(crate) fn repo(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

/// Runs `boresight detect INPUTS… ARGS… --out OUT -q`, checks its exit code is `code`, and
/// returns the output JSON and stderr (shared with `clilean`).
pub(crate) fn detect_json(
    inputs: &[impl AsRef<Path>],
    args: &[&str],
    out: &Path,
    code: i32,
) -> (Value, String) {
    let mut all: Vec<&str> = inputs.iter().map(|p| s(p.as_ref())).collect();
    all.extend_from_slice(args);
    all.extend(["--out", s(out), "-q"]);
    let o = run(&all);
    assert_eq!(o.status.code(), Some(code), "{all:?}");
    (
        read_json(out),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// The per-file error contract of a run over `n` images of which only `good` is readable:
/// every other image has an `"error"` naming its path and echoed on `stderr`, no `width` and
/// no targets; `good` has no error. Returns `good`'s entry and the errors by path (shared
/// with `clilean`).
pub(crate) fn check_per_file_errors<'a>(
    v: &'a Value,
    stderr: &str,
    good: &Path,
    n: usize,
) -> (&'a Value, BTreeMap<String, String>) {
    let images = v["images"].as_array().expect("images");
    assert_eq!(images.len(), n);
    let mut good_entry = None;
    let mut errors = BTreeMap::new();
    for img in images {
        let path = img["path"].as_str().expect("path");
        if path == s(good) {
            assert!(img.get("error").is_none(), "{img}");
            good_entry = Some(img);
        } else {
            let e = img["error"]
                .as_str()
                .unwrap_or_else(|| panic!("{path}: no error"));
            assert!(e.contains(path), "{e}");
            assert!(stderr.contains(e), "stderr lacks {e}");
            assert!(img.get("width").is_none(), "{img}");
            assert_eq!(img["targets"].as_array().map(Vec::len), Some(0), "{img}");
            errors.insert(path.to_string(), e.to_string());
        }
    }
    (good_entry.expect("the good image is listed"), errors)
}

fn left_images() -> Vec<PathBuf> {
    let dir = repo("tests/data/opencv_calib/stereo_chessboard_9x6");
    let mut v: Vec<PathBuf> = std::fs::read_dir(&dir)
        .expect("dir")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "jpg"))
        .collect();
    v.sort();
    v
}

fn coded(img: &Value) -> Vec<(u64, f64, f64)> {
    let mut v: Vec<(u64, f64, f64)> = img["targets"]
        .as_array()
        .expect("targets")
        .iter()
        .filter(|t| t["kind"] == "coded")
        .map(|t| {
            (
                t["id"].as_u64().expect("id"),
                t["x"].as_f64().expect("x"),
                t["y"].as_f64().expect("y"),
            )
        })
        .collect();
    v.sort_by_key(|t| t.0);
    v
}

/// The 12 coded targets of tests/data/coded_targets_real/expected.md ("Coded detections"
/// table), parsed from the file: (id, x, y).
fn expected_real_targets() -> Vec<(u64, f64, f64)> {
    let text =
        std::fs::read_to_string(repo("tests/data/coded_targets_real/expected.md")).expect("md");
    let section = text
        .split("## Coded detections")
        .nth(1)
        .expect("section")
        .split("\n## ")
        .next()
        .expect("body");
    let v: Vec<(u64, f64, f64)> = section
        .lines()
        .filter_map(|l| {
            let cells: Vec<&str> = l.split('|').map(str::trim).collect();
            if cells.len() < 4 {
                return None;
            }
            Some((
                cells[1].parse().ok()?,
                cells[2].parse().ok()?,
                cells[3].parse().ok()?,
            ))
        })
        .collect();
    assert_eq!(v.len(), 12, "{v:?}");
    v
}

#[test]
fn chessboards_give_54_corners_matching_the_library() {
    let dir = tempfile::tempdir().expect("tmp");
    let out = dir.path().join("c.json");
    let imgs = left_images();
    assert_eq!(imgs.len(), 13);
    let mut args: Vec<&str> = imgs.iter().map(|p| s(p)).collect();
    args.extend(["--chessboard", "9x6", "--out", s(&out), "-q"]);
    let o = run(&args);
    assert_eq!(o.status.code(), Some(0));
    let v = read_json(&out);
    let images = v["images"].as_array().expect("images");
    assert_eq!(images.len(), 13);
    for (img, path) in images.iter().zip(&imgs) {
        assert_eq!(img["path"].as_str(), Some(s(path)));
        assert_eq!(
            (img["width"].as_u64(), img["height"].as_u64()),
            (Some(640), Some(480))
        );
        assert!(img.get("error").is_none());
        let t = img["targets"].as_array().expect("targets");
        assert_eq!(t.len(), 54, "{}", s(path));
        // The library, called independently on the same file.
        let g = boresight::detect::GrayImageF32::from_dynamic(&image::open(path).expect("img"));
        let lib = boresight::detect::detect_chessboard(
            &g,
            &boresight::detect::ChessboardOptions::new(9, 6),
        )
        .expect("options")
        .expect("board");
        for (k, (d, c)) in t.iter().zip(&lib).enumerate() {
            assert_eq!(d["id"].as_u64(), Some(k as u64));
            assert_eq!(d["kind"], "chessboard");
            let (x, y) = (d["x"].as_f64().expect("x"), d["y"].as_f64().expect("y"));
            assert!((x - c.0).abs() < 1e-9 && (y - c.1).abs() < 1e-9, "{k}");
        }
    }
}

#[test]
fn real_aicon14_targets_have_the_expected_ids_and_overlay() {
    let dir = tempfile::tempdir().expect("tmp");
    let out = dir.path().join("a.json");
    let ov = dir.path().join("ov");
    let img = repo("tests/data/coded_targets_real/in.jpg");
    let (v, _) = detect_json(
        &[&img],
        &["--family", "aicon14", "--overlay", s(&ov)],
        &out,
        0,
    );
    let found = coded(&v["images"][0]);
    let expected = expected_real_targets();
    for d in &found {
        let e = expected
            .iter()
            .find(|e| (e.1 - d.1).hypot(e.2 - d.2) < 3.0)
            .unwrap_or_else(|| panic!("detection {d:?} away from every expected target"));
        assert_eq!(e.0, d.0, "wrong id at ({}, {})", d.1, d.2);
        assert!((e.1 - d.1).hypot(e.2 - d.2) < 1.5, "{d:?} vs {e:?}");
    }
    assert!(found.len() >= 10, "found {found:?}");
    for t in v["images"][0]["targets"].as_array().expect("targets") {
        if t["kind"] == "coded" {
            assert_eq!(t["family"], "aicon14");
            for k in ["sigma_px", "radius_px", "confidence"] {
                assert!(t[k].as_f64().is_some_and(f64::is_finite), "{k}");
            }
        }
    }
    // The overlay: an enlarged colour PNG with green detection pixels.
    let o = image::open(ov.join("in.overlay.png"))
        .expect("overlay")
        .to_rgb8();
    assert_eq!((o.width(), o.height()), (976, 538));
    let green = o.pixels().filter(|p| p.0 == [40, 230, 40]).count();
    assert!(green > 500, "{green} green pixels");
}

/// The grey 8-bit version of in.jpg and variants: 16-bit grey PNG (with sub-8-bit detail),
/// 16-bit colour TIFF and a colour JPEG must give the same detections.
#[test]
fn bit_depths_and_colour_give_the_same_detections() {
    let dir = tempfile::tempdir().expect("tmp");
    let grey = image::open(repo("tests/data/coded_targets_real/in.jpg"))
        .expect("in.jpg")
        .to_luma8();
    let (w, h) = grey.dimensions();
    let p8 = dir.path().join("grey8.png");
    grey.save(&p8).expect("png8");
    // 16 bit: the 8-bit value × 257 plus a pattern below half an 8-bit level.
    let g16 = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_fn(w, h, |x, y| {
        image::Luma([(u16::from(grey.get_pixel(x, y).0[0]) * 257)
            .saturating_add(((x * 7 + y * 13) % 100) as u16)])
    });
    let p16 = dir.path().join("grey16.png");
    g16.save(&p16).expect("png16");
    let rgb16 = image::ImageBuffer::<image::Rgb<u16>, Vec<u16>>::from_fn(w, h, |x, y| {
        let v = g16.get_pixel(x, y).0[0];
        image::Rgb([v, v, v])
    });
    let ptif = dir.path().join("rgb16.tif");
    rgb16.save(&ptif).expect("tiff16");
    let rgb8 = image::DynamicImage::ImageLuma8(grey.clone()).to_rgb8();
    let pjpg = dir.path().join("colour.jpg");
    let mut f = std::fs::File::create(&pjpg).expect("jpg");
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut f, 100)
        .encode_image(&rgb8)
        .expect("encode");
    drop(f);
    // The 16-bit files really are 16 bit, the JPEG really is colour.
    assert!(matches!(
        image::open(&p16).expect("16"),
        image::DynamicImage::ImageLuma16(_)
    ));
    assert!(matches!(
        image::open(&ptif).expect("tif"),
        image::DynamicImage::ImageRgb16(_)
    ));
    assert!(matches!(
        image::open(&pjpg).expect("jpg"),
        image::DynamicImage::ImageRgb8(_)
    ));

    let out = dir.path().join("d.json");
    let (v, _) = detect_json(
        &[&p8, &p16, &ptif, &pjpg],
        &["--family", "aicon14"],
        &out,
        0,
    );
    let by_name = |n: &str| -> Vec<(u64, f64, f64)> {
        let img = v["images"]
            .as_array()
            .expect("images")
            .iter()
            .find(|i| i["path"].as_str().is_some_and(|p| p.ends_with(n)))
            .expect("image");
        coded(img)
    };
    let base = by_name("grey8.png");
    assert!(base.len() >= 10, "{base:?}");
    for (name, tol) in [
        ("grey16.png", 0.05),
        ("rgb16.tif", 0.05),
        ("colour.jpg", 0.15),
    ] {
        let other = by_name(name);
        assert_eq!(
            base.iter().map(|t| t.0).collect::<Vec<_>>(),
            other.iter().map(|t| t.0).collect::<Vec<_>>(),
            "{name}"
        );
        for (a, b) in base.iter().zip(&other) {
            let d = (a.1 - b.1).hypot(a.2 - b.2);
            assert!(d < tol, "{name} id {}: moved {d} px", a.0);
        }
    }
    // 16-bit grey and 16-bit colour (R = G = B) are the same luminance (up to f32 rounding).
    for (a, b) in by_name("grey16.png").iter().zip(&by_name("rgb16.tif")) {
        assert!(
            a.0 == b.0 && (a.1 - b.1).hypot(a.2 - b.2) < 1e-3,
            "{a:?} {b:?}"
        );
    }
}

#[test]
fn broken_files_give_per_file_errors_and_the_rest_is_processed() {
    let dir = tempfile::tempdir().expect("tmp");
    let good = repo("tests/data/opencv_calib/stereo_chessboard_9x6/left01.jpg");
    let bytes = std::fs::read(&good).expect("jpg");
    let trunc = dir.path().join("truncated.jpg");
    std::fs::write(&trunc, &bytes[..bytes.len() / 2]).expect("write");
    let empty = dir.path().join("empty.png");
    std::fs::write(&empty, b"").expect("write");
    let junk = dir.path().join("junk.tif");
    std::fs::write(&junk, b"II*\0garbage that is not a TIFF").expect("write");
    let missing = dir.path().join("missing.jpg");
    let out = dir.path().join("d.json");
    let (v, stderr) = detect_json(
        &[&good, &trunc, &empty, &junk, &missing],
        &["--chessboard", "9x6"],
        &out,
        1,
    );
    let (good_entry, errors) = check_per_file_errors(&v, &stderr, &good, 5);
    assert_eq!(good_entry["targets"].as_array().map(Vec::len), Some(54));
    let err_of = |p: &Path| errors.get(s(p)).cloned().unwrap_or_default();
    assert!(err_of(&trunc).contains("truncated"), "{}", err_of(&trunc));
    assert!(err_of(&empty).contains("empty file"), "{}", err_of(&empty));
}

#[test]
fn shards_merge_to_the_single_run() {
    let dir = tempfile::tempdir().expect("tmp");
    let imgs = left_images();
    let mut paths: Vec<&str> = imgs[..5].iter().map(|p| s(p)).collect();
    // Given in another order than sorted: shards and the single run sort.
    paths.reverse();
    let all = dir.path().join("all.json");
    let mut args = paths.clone();
    args.extend([
        "--chessboard",
        "9x6",
        "--out",
        s(&all),
        "-q",
        "--threads",
        "2",
    ]);
    assert_eq!(run(&args).status.code(), Some(0));
    let mut shard_files = Vec::new();
    let mut counts = Vec::new();
    for i in 0..3 {
        let f = dir.path().join(format!("s{i}.json"));
        let shard = format!("{i}/3");
        let mut args = paths.clone();
        args.extend([
            "--chessboard",
            "9x6",
            "--shard",
            &shard,
            "--out",
            s(&f),
            "-q",
        ]);
        assert_eq!(run(&args).status.code(), Some(0));
        let v = read_json(&f);
        let names: Vec<String> = v["images"]
            .as_array()
            .expect("images")
            .iter()
            .map(|i| i["path"].as_str().expect("path").to_string())
            .collect();
        // Shard i holds the sorted images i, i+3.
        let want: Vec<String> = imgs[..5]
            .iter()
            .skip(i)
            .step_by(3)
            .map(|p| s(p).to_string())
            .collect();
        assert_eq!(names, want);
        counts.push(names.len());
        shard_files.push(f);
    }
    assert_eq!(counts, vec![2, 2, 1]);
    let merged = dir.path().join("merged.json");
    let mut args = vec!["--merge"];
    // Merge order does not matter.
    args.extend(shard_files.iter().rev().map(|p| s(p)));
    args.extend(["--out", s(&merged), "-q"]);
    assert_eq!(run(&args).status.code(), Some(0));
    assert_eq!(read_json(&merged), read_json(&all));
    assert_eq!(read_json(&all)["images"].as_array().map(Vec::len), Some(5));
    // The library's batch call gives the same output.
    let opts = boresight::detect::batch::BatchOptions {
        coded: None,
        chessboard: Some(boresight::detect::ChessboardOptions::new(9, 6)),
        ..Default::default()
    };
    let done = std::sync::atomic::AtomicUsize::new(0);
    let lib = boresight::detect::batch::detect_files(
        &paths.iter().map(PathBuf::from).collect::<Vec<_>>(),
        &opts,
        &|_| {
            done.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        },
    );
    assert_eq!(done.into_inner(), 5);
    let lib: Value = serde_json::from_str(&lib.to_json().expect("json")).expect("json");
    assert_eq!(lib, read_json(&all));
    // The same shard twice is a duplicate.
    let dup = dir.path().join("dup.json");
    let o = run(&[
        "--merge",
        s(&shard_files[0]),
        s(&shard_files[0]),
        "--out",
        s(&dup),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("appears in both"));
    assert!(!dup.exists());
    // Usage errors.
    for bad in ["3/3", "1", "a/b"] {
        let o = run(&[paths[0], "--shard", bad, "--out", s(&dup)]);
        assert_eq!(o.status.code(), Some(2), "{bad}");
    }
}

#[test]
fn csv_output_has_one_row_per_target() {
    let dir = tempfile::tempdir().expect("tmp");
    let imgs = left_images();
    let out = dir.path().join("d.csv");
    let json = dir.path().join("j.json");
    let o = run(&[
        s(&imgs[0]),
        s(&imgs[1]),
        "--chessboard",
        "9x6",
        "--out",
        s(&out),
        "-q",
    ]);
    assert_eq!(o.status.code(), Some(0));
    // A JSON with --csv writes the same CSV beside it.
    let o = run(&[
        s(&imgs[0]),
        s(&imgs[1]),
        "--chessboard",
        "9x6",
        "--out",
        s(&json),
        "--csv",
        "-q",
    ]);
    assert_eq!(o.status.code(), Some(0));
    let text = std::fs::read_to_string(&out).expect("csv");
    assert_eq!(
        text,
        std::fs::read_to_string(json.with_extension("csv")).expect("csv")
    );
    let v = read_json(&json);
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    assert_eq!(
        header,
        [
            "path",
            "width",
            "height",
            "time",
            "id",
            "family",
            "kind",
            "x",
            "y",
            "sigma_px",
            "radius_px",
            "confidence"
        ]
    );
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 108);
    for (k, r) in rows.iter().enumerate() {
        assert_eq!(r.len(), header.len());
        let (img, idx) = (k / 54, k % 54);
        let t = &v["images"][img]["targets"][idx];
        assert_eq!(r[0], s(&imgs[img]));
        assert_eq!((r[1], r[2]), ("640", "480"));
        assert_eq!(r[4].parse::<u64>().ok(), t["id"].as_u64());
        assert_eq!(r[6], "chessboard");
        assert_eq!(r[7].parse::<f64>().ok(), t["x"].as_f64());
        assert_eq!(r[8].parse::<f64>().ok(), t["y"].as_f64());
    }
}

/// A TIFF image file directory (TIFF 6.0) to be placed at file offset `at` (shared with
/// `clilean`): the entry count, the entries (tag, type, count, value: its bytes already in the
/// file's byte order, padded to 4 bytes in the entry when they fit), the next-directory
/// offset 0, then the values longer than 4 bytes, each padded to an even length, in entry
/// order. `big_endian` is the byte order of the directory's own numbers (`MM` files).
pub(crate) fn tiff_ifd(entries: &[(u16, u16, u32, Vec<u8>)], at: u32, big_endian: bool) -> Vec<u8> {
    let u16b = |v: u16| {
        if big_endian {
            v.to_be_bytes()
        } else {
            v.to_le_bytes()
        }
    };
    let u32b = |v: u32| {
        if big_endian {
            v.to_be_bytes()
        } else {
            v.to_le_bytes()
        }
    };
    let mut data_at = at + 2 + 12 * entries.len() as u32 + 4;
    let mut head = u16b(entries.len() as u16).to_vec();
    let mut data = Vec::new();
    for (tag, ty, count, bytes) in entries {
        head.extend_from_slice(&u16b(*tag));
        head.extend_from_slice(&u16b(*ty));
        head.extend_from_slice(&u32b(*count));
        if bytes.len() <= 4 {
            let mut v = bytes.clone();
            v.resize(4, 0);
            head.extend_from_slice(&v);
        } else {
            head.extend_from_slice(&u32b(data_at));
            let mut v = bytes.clone();
            if v.len() % 2 == 1 {
                v.push(0);
            }
            data_at += v.len() as u32;
            data.extend_from_slice(&v);
        }
    }
    head.extend_from_slice(&u32b(0));
    head.extend_from_slice(&data);
    head
}

/// A TIFF/EXIF block (little endian): IFD0 with Make, Model and the Exif IFD pointer; the Exif
/// IFD with DateTimeOriginal, OffsetTimeOriginal, SubSecTimeOriginal, FocalLength and
/// BodySerialNumber (TIFF 6.0 / EXIF 2.31 layout: entries sorted by tag, values over 4 bytes
/// in a data area after the IFD).
fn exif_block() -> Vec<u8> {
    type Entry = (u16, u16, u32, Vec<u8>);
    fn ascii(tag: u16, s: &str) -> Entry {
        let mut b = s.as_bytes().to_vec();
        b.push(0);
        (tag, 2, b.len() as u32, b)
    }
    let ifd = |entries: &[Entry], at: u32| tiff_ifd(entries, at, false);
    let exif_entries = vec![
        ascii(0x9003, "2026:02:01 11:00:00"),
        ascii(0x9011, "+01:00"),
        ascii(0x9291, "125"),
        (
            0x920A,
            5,
            1,
            [35u32.to_le_bytes(), 1u32.to_le_bytes()].concat(),
        ),
        ascii(0xA431, "SN-4711"),
    ];
    let mk = |exif_at: u32| {
        vec![
            ascii(0x010F, "Canon"),
            ascii(0x0110, "Canon EOS 5D Mark IV"),
            (0x8769, 4, 1, exif_at.to_le_bytes().to_vec()),
        ]
    };
    let ifd0_len = ifd(&mk(0), 8).len() as u32;
    let mut t = b"II*\0".to_vec();
    t.extend_from_slice(&8u32.to_le_bytes());
    t.extend(ifd(&mk(8 + ifd0_len), 8));
    t.extend(ifd(&exif_entries, 8 + ifd0_len));
    t
}

#[test]
fn exif_fields_are_written() {
    let dir = tempfile::tempdir().expect("tmp");
    // A real JPEG (the chessboard) with an APP1 EXIF segment inserted after SOI.
    let jpg = std::fs::read(repo(
        "tests/data/opencv_calib/stereo_chessboard_9x6/left01.jpg",
    ))
    .expect("jpg");
    let mut app1 = b"Exif\0\0".to_vec();
    app1.extend(exif_block());
    let mut with = vec![0xFF, 0xD8, 0xFF, 0xE1];
    with.extend_from_slice(&(app1.len() as u16 + 2).to_be_bytes());
    with.extend(app1);
    with.extend_from_slice(&jpg[2..]);
    let p = dir.path().join("IMG_0001.JPG");
    std::fs::write(&p, &with).expect("write");
    // The pos module reads the same time strings.
    let strings = boresight::pos::events::read_exif_time_strings(&p).expect("exif");
    assert_eq!(
        strings.date_time_original.as_deref(),
        Some("2026:02:01 11:00:00")
    );
    let bare = repo("tests/data/opencv_calib/stereo_chessboard_9x6/left02.jpg");
    let out = dir.path().join("d.json");
    let (v, _) = detect_json(&[&p, &bare], &["--chessboard", "9x6"], &out, 0);
    // Images are listed sorted by path, so where the one with EXIF lands depends on
    // where the checkout and the temporary directory are: look both up by path.
    let by_path = |q: &std::path::Path| {
        v["images"]
            .as_array()
            .expect("images")
            .iter()
            .find(|i| i["path"].as_str() == Some(s(q)))
            .unwrap_or_else(|| panic!("{} not in the output", q.display()))
    };
    let with_exif = by_path(&p);
    let without = by_path(&bare);
    let e = &with_exif["exif"];
    assert_eq!(e["time"], "2026-02-01T11:00:00.125+01:00");
    assert_eq!(e["focal_length_mm"].as_f64(), Some(35.0));
    assert_eq!(e["make"], "Canon");
    assert_eq!(e["model"], "Canon EOS 5D Mark IV");
    assert_eq!(e["camera"], "Canon EOS 5D Mark IV");
    assert_eq!(e["serial"], "SN-4711");
    // Detection is unaffected by the metadata.
    assert_eq!(with_exif["targets"].as_array().map(Vec::len), Some(54));
    // An image without EXIF: every field present and null.
    let e = &without["exif"];
    for k in [
        "time",
        "focal_length_mm",
        "camera",
        "make",
        "model",
        "serial",
    ] {
        assert!(e.get(k).is_some_and(Value::is_null), "{k}");
    }
}

#[test]
fn existing_output_is_not_overwritten_without_force() {
    let dir = tempfile::tempdir().expect("tmp");
    let img = repo("tests/data/opencv_calib/stereo_chessboard_9x6/left01.jpg");
    let out = dir.path().join("d.json");
    std::fs::write(&out, "precious").expect("write");
    let o = run(&[s(&img), "--chessboard", "9x6", "--out", s(&out)]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--force"));
    assert_eq!(std::fs::read_to_string(&out).expect("read"), "precious");
    let o = run(&[
        s(&img),
        "--chessboard",
        "9x6",
        "--out",
        s(&out),
        "--force",
        "-q",
    ]);
    assert_eq!(o.status.code(), Some(0));
    assert_eq!(
        read_json(&out)["images"][0]["targets"]
            .as_array()
            .map(Vec::len),
        Some(54)
    );
    // No stray temporary files.
    assert_eq!(std::fs::read_dir(dir.path()).expect("dir").count(), 1);
}

/// The overlay library call draws a rejected candidate in red with its label near its
/// position, and a chessboard corner in magenta, and nothing else on a blank image.
#[test]
fn overlay_marks_rejected_candidates_and_corners() {
    use boresight::detect::{
        chessboard_detections, DetectionResult, GrayImageF32, RejectReason, Rejected,
    };
    let img = GrayImageF32::new(1200, 800, vec![200.0; 1200 * 800]).expect("img");
    let res = DetectionResult {
        targets: chessboard_detections(&[(900.0, 600.0)]),
        rejected: vec![Rejected {
            x: 300.0,
            y: 200.0,
            reason: RejectReason::BorderCut,
        }],
    };
    let o = boresight::detect::overlay::render_overlay(&img, &res);
    assert_eq!((o.width(), o.height()), (1200, 800));
    let count = |colour: [u8; 3], x0: u32, x1: u32, y0: u32, y1: u32| {
        (y0..y1)
            .flat_map(|y| (x0..x1).map(move |x| (x, y)))
            .filter(|&(x, y)| o.get_pixel(x, y).0 == colour)
            .count()
    };
    let red = [255, 40, 40];
    let magenta = [255, 60, 255];
    // Cross at (300, 200) and the label "border" (6 glyphs) to its lower right.
    assert!(count(red, 290, 311, 190, 211) >= 10);
    assert!(count(red, 300, 345, 200, 215) >= 30);
    assert!(count(magenta, 890, 911, 590, 611) >= 8);
    assert_eq!(count(red, 0, 1200, 0, 800), count(red, 280, 360, 180, 220));
    assert_eq!(
        count(magenta, 0, 1200, 0, 800),
        count(magenta, 880, 920, 560, 610)
    );
}
