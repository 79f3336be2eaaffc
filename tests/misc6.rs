//! Loose ends of issue #4 (helper misc6): `boresight detect --uncoded-centre edge|centroid`
//! end to end against the library's `detect::centroid::centroid_dot_centres`, and the C API's
//! documented way to measure one colour channel (the caller extracts it into the 8-bit
//! buffer) against the file-based `--channel` path.
//!
//! References: the library functions called directly on the same pixels (the CLI must add
//! nothing and lose nothing), the simulator's dot sheet (`pmdots::render_dot_sheet`).

use super::capi::{cdylib, compile_c, have_cc, pad_rows};
use super::cli_util::{path_str as s, run_boresight, run_detect};
use super::detect_cli::detect_json;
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
pub(crate) fn uncoded_xy(img: &serde_json::Value) -> Vec<(f64, f64)> {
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
    let (edge_json, _) = detect_json(&[&png], &[], &edge_out, 0);
    let (cent_json, _) = detect_json(&[&png], &["--uncoded-centre", "centroid"], &cent_out, 0);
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

/// The C program of [`c_api_green_channel_recipe_equals_cli_channel_green`]: reads an
/// interleaved 8-bit RGB frame with a padded row stride, takes its green channel exactly as
/// the `bs_detect_u8` documentation (include/boresight.h) shows, detects, prints one line per
/// detection.
const GREEN_RECIPE_C: &str = r#"#include <stdio.h>
#include <stdlib.h>
#include "boresight.h"

int main(int argc, char **argv) {
    if (argc != 6) return 2;
    size_t width = strtoul(argv[2], NULL, 10), height = strtoul(argv[3], NULL, 10);
    size_t rgb_stride = strtoul(argv[4], NULL, 10);
    unsigned char *rgb = malloc(rgb_stride * height), *grey = malloc(width * height);
    FILE *f = fopen(argv[1], "rb");
    if (!rgb || !grey || !f || fread(rgb, 1, rgb_stride * height, f) != rgb_stride * height)
        return 3;
    fclose(f);
    bs_detect_options options;
    bs_detect_options_init(&options);
    options.family = argv[5];
    bs_detection *detections = NULL;
    size_t count = 0;
    /* The documented recipe. */
    for (size_t r = 0; r < height; r++)
        for (size_t c = 0; c < width; c++)
            grey[r * width + c] = rgb[r * rgb_stride + 3 * c + 1]; /* red: + 0, blue: + 2 */
    int rc = bs_detect_u8(grey, width, height, width, &options, &detections, &count);
    if (rc != BS_OK) {
        fprintf(stderr, "bs_detect_u8: %d %s\n", rc, bs_last_error_message());
        return 1;
    }
    for (size_t i = 0; i < count; i++)
        printf("DET %lld %d %.17g %.17g\n", (long long)detections[i].id, detections[i].kind,
               detections[i].x, detections[i].y);
    bs_detections_free(detections, count);
    free(rgb);
    free(grey);
    printf("OK\n");
    return 0;
}
"#;

/// (id or −1, kind code of the C API, x, y) of every target of an output image, in order.
fn json_dets(img: &serde_json::Value) -> Vec<(i64, i64, f64, f64)> {
    img["targets"]
        .as_array()
        .expect("targets")
        .iter()
        .map(|t| {
            let kind = match t["kind"].as_str().expect("kind") {
                "coded" => 0,
                "uncoded" => 1,
                "chessboard" => 2,
                _ => 3,
            };
            (
                t["id"].as_i64().unwrap_or(-1),
                kind,
                t["x"].as_f64().expect("x"),
                t["y"].as_f64().expect("y"),
            )
        })
        .collect()
}

/// The C API has no channel option because it takes the caller's 8-bit grey buffer; the
/// documented recipe (the caller copies the green bytes of its RGB frame) gives exactly the
/// detections of `boresight detect --channel green` on a PNG of the same pixels, and differs
/// from `--channel luma` (the frame's red channel is shifted by 2 px, so a channel mix would
/// move the centres): the recipe really selects the channel.
#[test]
fn c_api_green_channel_recipe_equals_cli_channel_green() {
    use std::process::Command;
    if !have_cc() {
        eprintln!("SKIPPED: no C compiler `cc` on PATH; the C ABI test needs one");
        return;
    }
    let lib = cdylib().expect("libboresight beside the test executable");
    let dir = tempfile::tempdir().expect("tmp");
    let d = dir.path();
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let src = image::open(repo.join("tests/data/coded_targets_real/in.jpg"))
        .expect("in.jpg")
        .to_rgb8();
    let (w, h) = src.dimensions();
    let rgb = image::RgbImage::from_fn(w, h, |x, y| {
        let p = src.get_pixel(x, y).0;
        let shifted = src.get_pixel(x.saturating_sub(2), y).0;
        image::Rgb([shifted[1], p[1], p[2]])
    });
    let png = d.join("colour.png");
    rgb.save(&png).expect("png");
    let wu = w as usize;
    let rgb_stride = 3 * wu + 5;
    let raw = pad_rows(rgb.as_raw(), 3 * wu, rgb_stride, 0);
    std::fs::write(d.join("frame.rgb"), &raw).expect("raw");
    std::fs::write(d.join("green.c"), GREEN_RECIPE_C).expect("c");
    let prog = d.join("green");
    compile_c(&d.join("green.c"), &prog, &lib);
    let run = Command::new(&prog)
        .arg(d.join("frame.rgb"))
        .args([w.to_string(), h.to_string(), rgb_stride.to_string()])
        .arg("aicon14")
        .output()
        .expect("run the C program");
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success() && stdout.lines().last() == Some("OK"),
        "the C program failed ({:?}):\n{stdout}\n{}",
        run.status,
        String::from_utf8_lossy(&run.stderr)
    );
    let c: Vec<(i64, i64, f64, f64)> = stdout
        .lines()
        .filter_map(|l| l.strip_prefix("DET "))
        .map(|l| {
            let v: Vec<&str> = l.split_whitespace().collect();
            (
                v[0].parse().expect("id"),
                v[1].parse().expect("kind"),
                v[2].parse().expect("x"),
                v[3].parse().expect("y"),
            )
        })
        .collect();
    let cli = |channel: &str| {
        let out = d.join(format!("{channel}.json"));
        let (v, _) = detect_json(
            &[&png],
            &["--family", "aicon14", "--channel", channel],
            &out,
            0,
        );
        assert_eq!(v["images"][0]["channel"], channel);
        json_dets(&v["images"][0])
    };
    let green = cli("green");
    let coded = green.iter().filter(|t| t.1 == 0).count();
    assert!(coded >= 10, "{coded} coded targets on green");
    assert_eq!(c, green, "the C recipe vs --channel green");
    let luma = cli("luma");
    assert_ne!(
        c, luma,
        "luma mixes the shifted red channel in: it must differ"
    );
}
