//! Loose ends of issue #4 (helper misc6): `boresight detect --uncoded-centre edge|centroid`
//! end to end against the library's `detect::centroid::centroid_dot_centres`, and the C API's
//! documented way to measure one colour channel (the caller extracts it into the 8-bit
//! buffer) against the file-based `--channel` path.
//!
//! References: the library functions called directly on the same pixels (the CLI must add
//! nothing and lose nothing), the simulator's dot sheet (`pmdots::render_dot_sheet`).

use super::cli_util::{path_str as s, read_json, run_boresight, run_detect};
use super::pmdots::{render_dot_sheet, sheet_lens};
use boresight::detect::batch::{
    detect_image_file, load_gray, BatchOptions, ImageDetections, UncodedCentre,
};
use boresight::detect::centroid::{centroid_dot_centres, CentroidOptions};
use boresight::detect::{
    detect_coded_targets, CodeBook, DetectOptions, Detection, DetectionKind, GrayImageAny,
};
use boresight::sim::dataset::encode_png;
use boresight::sim::frames::rot_x;
use boresight::targets::Family;
use std::path::Path;

/// The options `boresight detect` builds from its defaults (family metashape12, dot radius
/// 3–80 px, contrast 12).
fn cli_default_detect_options() -> DetectOptions {
    DetectOptions {
        codebook: Some(CodeBook::from_family(Family::Metashape12)),
        min_dot_radius_px: 3.0,
        max_dot_radius_px: 80.0,
        min_contrast: 12.0,
        ..DetectOptions::default()
    }
}

/// The uncoded dots of one output image: (x, y) in output order.
fn uncoded_xy(img: &serde_json::Value) -> Vec<(f64, f64)> {
    img["targets"]
        .as_array()
        .expect("targets")
        .iter()
        .filter(|t| t["kind"] == "uncoded")
        .map(|t| (t["x"].as_f64().expect("x"), t["y"].as_f64().expect("y")))
        .collect()
}

fn lib_uncoded_xy(d: &[Detection]) -> Vec<(f64, f64)> {
    d.iter()
        .filter(|t| t.kind == DetectionKind::Uncoded)
        .map(|t| (t.x, t.y))
        .collect()
}

/// A rendered 9 × 7 sheet of 19-px dots tilted 10° (the simulator, noise, 8 bit), as a PNG.
fn write_dot_sheet(dir: &Path) -> std::path::PathBuf {
    let (img, _truth) = render_dot_sheet(&sheet_lens(), rot_x(10f64.to_radians()), 61, 0);
    let p = dir.join("sheet.png");
    std::fs::write(&p, encode_png(&img, Vec::new()).expect("png")).expect("write");
    p
}

/// `--uncoded-centre centroid` gives exactly the library's `centroid_dot_centres` (default
/// options) applied to the library's detections of the same file, and records it; the default
/// (`edge`) gives exactly the library's detections, unchanged. The two differ (the option is
/// not ignored) by less than 0.05 px median (the same dots, two estimators).
#[test]
fn cli_uncoded_centre_centroid_equals_library_centroid() {
    let dir = tempfile::tempdir().expect("tmp");
    let png = write_dot_sheet(dir.path());
    let edge_out = dir.path().join("edge.json");
    let cent_out = dir.path().join("centroid.json");
    let o = run_detect(&[s(&png), "--out", s(&edge_out), "-q"]);
    assert_eq!(o.status.code(), Some(0));
    let o = run_detect(&[
        s(&png),
        "--uncoded-centre",
        "centroid",
        "--out",
        s(&cent_out),
        "-q",
    ]);
    assert_eq!(o.status.code(), Some(0));
    let edge_json = read_json(&edge_out);
    let cent_json = read_json(&cent_out);
    let (ei, ci) = (&edge_json["images"][0], &cent_json["images"][0]);
    assert_eq!(ei["uncoded_centre"], "edge");
    assert!(ei.get("uncoded_centroids").is_none(), "{ei}");
    assert_eq!(ci["uncoded_centre"], "centroid");

    // The library on the same file: load, detect, then the centroid.
    let gray = load_gray(&png).expect("load").gray;
    let GrayImageAny::U8(g) = &gray else {
        panic!("an 8-bit PNG decodes to u8");
    };
    let lib_edge = detect_coded_targets(g, &cli_default_detect_options())
        .expect("detect")
        .targets;
    let mut lib_cent = lib_edge.clone();
    let moved =
        centroid_dot_centres(g, &mut lib_cent, &CentroidOptions::default()).expect("centroid");
    let n_dots = lib_uncoded_xy(&lib_edge).len();
    assert!(n_dots >= 55, "{n_dots} dots of 63 detected");
    assert!(moved >= 55, "{moved} dots centred by the centroid");
    assert_eq!(ci["uncoded_centroids"].as_u64(), Some(moved as u64));

    // Default: the library's detections, every field (not only the centres).
    assert_eq!(
        ei["targets"],
        serde_json::to_value(&lib_edge).expect("json"),
        "the default output is the plain detection"
    );
    // Centroid: the library's centroid centres, the rest unchanged.
    assert_eq!(
        ci["targets"],
        serde_json::to_value(&lib_cent).expect("json")
    );
    let (e, c) = (uncoded_xy(ei), uncoded_xy(ci));
    assert_eq!(e.len(), c.len());
    let mut d: Vec<f64> = e
        .iter()
        .zip(&c)
        .map(|(a, b)| (a.0 - b.0).hypot(a.1 - b.1))
        .collect();
    d.sort_by(f64::total_cmp);
    let changed = d.iter().filter(|&&v| v > 1e-6).count();
    assert!(changed >= moved * 9 / 10, "only {changed} centres changed");
    assert!(
        d[d.len() / 2] < 0.05,
        "median centroid − edge {}",
        d[d.len() / 2]
    );

    // The library's batch call with the option writes the same image entry.
    let lib_batch = detect_image_file(
        &png,
        &BatchOptions {
            coded: Some(cli_default_detect_options()),
            uncoded_centre: UncodedCentre::Centroid,
            ..BatchOptions::default()
        },
    );
    let cli_entry: ImageDetections = serde_json::from_value(ci.clone()).expect("entry");
    assert_eq!(lib_batch, cli_entry);
}

/// Usage errors: an unknown method, the centroid with the plain-dot correction (it would
/// discard the correction) or without dot detection; the library refuses the same
/// combination per image. `--help` says what the centroid is for and that it is the less
/// accurate one.
#[test]
fn cli_uncoded_centre_usage_errors_and_help() {
    let dir = tempfile::tempdir().expect("tmp");
    let png = write_dot_sheet(dir.path());
    let out = dir.path().join("o.json");
    let cases: [(&[&str], &str); 3] = [
        (&["--uncoded-centre", "mean"], "expected edge or centroid"),
        (
            &[
                "--uncoded-centre",
                "centroid",
                "--plain-dot-correction",
                "--sensor-size-mm",
                "36x24",
            ],
            "exclude each other",
        ),
        (
            &["--uncoded-centre", "centroid", "--chessboard", "9x6"],
            "needs dot detection",
        ),
    ];
    for (extra, msg) in cases {
        let mut args = vec![s(&png), "--out", s(&out), "-q"];
        args.extend_from_slice(extra);
        let o = run_detect(&args);
        assert_eq!(o.status.code(), Some(2), "{extra:?}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(msg), "{extra:?}: {err}");
        assert!(!out.exists(), "{extra:?}: no output on a usage error");
    }
    let lib = detect_image_file(
        &png,
        &BatchOptions {
            coded: Some(DetectOptions {
                plain_dot_lens: Some(sheet_lens()),
                ..cli_default_detect_options()
            }),
            uncoded_centre: UncodedCentre::Centroid,
            ..BatchOptions::default()
        },
    );
    let e = lib.error.expect("an error");
    assert!(
        e.contains("plain_dot_lens") && e.contains("sheet.png"),
        "{e}"
    );
    assert!(lib.targets.is_empty());
    let h = run_boresight(&["detect", "--help"]);
    let help = String::from_utf8_lossy(&h.stdout).replace(['\n', ' '], "");
    for needle in [
        "--uncoded-centre",
        "PhotoModeler",
        "lessaccurate",
        "[default:edge]",
    ] {
        assert!(help.contains(needle), "--help lacks {needle}");
    }
}
