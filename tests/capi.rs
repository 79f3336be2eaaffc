//! The C ABI (`boresight::capi`, `include/boresight.h`): the committed header is what cbindgen
//! generates from `src/capi.rs`; the C program `tests/c/test_capi.c`, compiled with the system
//! `cc` and linked against the cdylib that cargo builds for this test run, detects the coded
//! targets of a simulator-rendered image (checked against the simulator's truth, and against
//! the Rust library's own detections of the same buffer), the corners of a real chessboard
//! (OpenCV's `left01.jpg`, checked against OpenCV's corners frozen in `tests/data/opencv_calib`)
//! and projects / unprojects with camera files (checked against the Rust library's values).
//!
//! Finding the cdylib: `[lib] crate-type = ["rlib", "cdylib"]` makes cargo build
//! `libboresight.so` whenever it builds the library for the tests, into `target/<profile>/deps/`
//! beside this test executable (and a copy in `target/<profile>/`).

use boresight::camera::io::{read_camera, ReadOptions};
use boresight::camera::LensModel;
use boresight::detect::batch::{detect_in_image, BatchOptions};
use boresight::detect::{CodeBook, DetectOptions, DetectionKind, GrayImageF32};
use boresight::targets::Family;
use nalgebra::{Point2, Vector3};
use serde_json::Value;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

fn repo(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

fn generated_header() -> String {
    let config = cbindgen::Config::from_file(repo("cbindgen.toml")).expect("cbindgen.toml");
    let mut out = Vec::new();
    cbindgen::Builder::new()
        .with_config(config)
        .with_src(repo("src/capi.rs"))
        .generate()
        .expect("cbindgen generates the header")
        .write(&mut out);
    String::from_utf8(out).expect("utf-8 header")
}

#[test]
fn header_is_up_to_date() {
    let generated = generated_header();
    let path = repo("include/boresight.h");
    if std::env::var_os("BORESIGHT_REGENERATE_HEADER").is_some() {
        std::fs::write(&path, &generated).expect("write header");
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        committed == generated,
        "include/boresight.h is not what cbindgen generates from src/capi.rs; regenerate it with \
         BORESIGHT_REGENERATE_HEADER=1 cargo test --test tests capi::header_is_up_to_date"
    );
    // The header declares the whole API.
    for f in [
        "bs_version",
        "bs_last_error_message",
        "bs_detect_options_init",
        "bs_detect_u8",
        "bs_detections_free",
        "bs_camera_load",
        "bs_camera_free",
        "bs_camera_model",
        "bs_camera_image_size",
        "bs_camera_project",
        "bs_camera_unproject",
    ] {
        assert!(committed.contains(&format!("{f}(")), "{f} missing");
    }
}

/// The cdylib cargo built for this test run (also used by `misc6`).
pub(crate) fn cdylib() -> Option<PathBuf> {
    let exe = std::env::current_exe().ok()?;
    let deps = exe.parent()?;
    let name = format!(
        "{}boresight{}",
        std::env::consts::DLL_PREFIX,
        std::env::consts::DLL_SUFFIX
    );
    [deps.join(&name), deps.parent()?.join(&name)]
        .into_iter()
        .find(|p| p.is_file())
}

pub(crate) fn have_cc() -> bool {
    Command::new("cc")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success())
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// One detection line of the C program: id, kind, x, y, sigma, radius, confidence.
fn parse_det(line: &str) -> Vec<f64> {
    line.split_whitespace()
        .skip(1)
        .map(|v| v.parse().expect("number"))
        .collect()
}

/// Compiles the C program `src` to `exe` against `include/boresight.h` and the cdylib `lib`
/// (strict C99, warnings are errors, `-rpath` to the library's folder); panics with cc's
/// output when it fails.
pub(crate) fn compile_c(src: &Path, exe: &Path, lib: &Path) {
    let libdir = lib.parent().expect("lib dir");
    let cc = Command::new("cc")
        .args(["-std=c99", "-Wall", "-Wextra", "-Werror", "-O1", "-I"])
        .arg(repo("include"))
        .arg(src)
        .arg("-o")
        .arg(exe)
        .arg(format!("-L{}", s(libdir)))
        .arg("-lboresight")
        .arg(format!("-Wl,-rpath,{}", s(libdir)))
        .arg("-lm")
        .output()
        .expect("run cc");
    assert!(
        cc.status.success(),
        "cc failed:\n{}",
        String::from_utf8_lossy(&cc.stderr)
    );
}

/// `rows` rows of `row_len` bytes from `src` copied into a buffer of row pitch `stride`
/// (≥ `row_len`), the padding filled with `fill`: a frame as acquisition software hands it over.
pub(crate) fn pad_rows(src: &[u8], row_len: usize, stride: usize, fill: u8) -> Vec<u8> {
    let rows = src.len() / row_len;
    let mut raw = vec![fill; stride * rows];
    for (r, row) in src.chunks_exact(row_len).enumerate() {
        raw[r * stride..r * stride + row_len].copy_from_slice(row);
    }
    raw
}

#[test]
fn c_program_detects_projects_and_unprojects() {
    if !have_cc() {
        eprintln!("SKIPPED: no C compiler `cc` on PATH; the C ABI test needs one");
        return;
    }
    let lib = cdylib().expect("libboresight.so beside the test executable");
    let dir = tempfile::tempdir().expect("tmp");
    let d = dir.path();

    // A simulated terrestrial exposure (default 3000x2000 camera, coded targets decodable).
    let out = Command::new(env!("CARGO_BIN_EXE_boresight"))
        .args(["simulate", "terrestrial", "--images", "1", "-q", "--out"])
        .arg(d)
        .output()
        .expect("run boresight simulate");
    assert!(
        out.status.success(),
        "simulate: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let truth: Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("truth.json")).expect("truth"))
            .expect("truth json");
    let im = &truth["images"][0];
    let png = d.join("images").join(im["name"].as_str().expect("name"));
    let gray8 = image::open(&png).expect("png").to_luma8();
    let (w, h) = (gray8.width() as usize, gray8.height() as usize);
    // A padded stride, as acquisition buffers often have.
    let stride = w + 13;
    let raw = pad_rows(gray8.as_raw(), w, stride, 7);
    std::fs::write(d.join("image.raw"), &raw).expect("raw");
    let mut family = None;
    let mut truth_txt = String::new();
    for t in im["targets"].as_array().expect("targets") {
        if t["kind"] == "coded" && t["occluded"] == false && t["cut_by_border"] == false {
            family = t["family"].as_str().map(str::to_string);
            let (x, y) = (t["x"].as_f64().expect("x"), t["y"].as_f64().expect("y"));
            writeln!(truth_txt, "{} {x:.17e} {y:.17e}", t["id"]).expect("fmt");
        }
    }
    let family = family.expect("coded targets in view");
    std::fs::write(d.join("truth.txt"), &truth_txt).expect("truth.txt");

    // Expected projections and unprojections from the Rust library.
    let cam = read_camera(&d.join("camera.yml"), &ReadOptions::default())
        .expect("camera.yml")
        .camera;
    let mut expected = String::new();
    for i in 0..5 {
        for j in 0..4 {
            let q = Point2::new(
                f64::from(cam.width_px) * (0.05 + 0.225 * f64::from(i)),
                f64::from(cam.height_px) * (0.05 + 0.3 * f64::from(j)),
            );
            let r = cam.lens.unproject(&q).expect("unproject");
            writeln!(
                expected,
                "U {:.17e} {:.17e} {:.17e} {:.17e}",
                q.x, q.y, r.x, r.y
            )
            .expect("fmt");
            let z = 1.5 + 0.7 * f64::from(i + j);
            let p = Vector3::new(r.x * z, r.y * z, z);
            let q2 = cam.lens.project(&p).expect("project");
            writeln!(
                expected,
                "P {:.17e} {:.17e} {:.17e} {:.17e} {:.17e}",
                p.x, p.y, p.z, q2.x, q2.y
            )
            .expect("fmt");
        }
    }
    std::fs::write(d.join("expected.txt"), &expected).expect("expected.txt");

    // A chessboard (OpenCV's left01.jpg, 9x6 inner corners) and OpenCV's corners for it.
    let chess = image::open(repo(
        "tests/data/opencv_calib/stereo_chessboard_9x6/left01.jpg",
    ))
    .expect("left01.jpg")
    .to_luma8();
    let (cw, ch) = (chess.width() as usize, chess.height() as usize);
    let cstride = cw + 3;
    let craw = pad_rows(chess.as_raw(), cw, cstride, 255);
    std::fs::write(d.join("chess.raw"), &craw).expect("chess.raw");
    let reference: Value = serde_json::from_str(
        &std::fs::read_to_string(repo("tests/data/opencv_calib/opencv_left_corners.json"))
            .expect("opencv corners"),
    )
    .expect("json");
    let mut corners = String::new();
    for p in reference["images"]["left01.jpg"]
        .as_array()
        .expect("left01")
    {
        writeln!(
            corners,
            "{:.17e} {:.17e}",
            p[0].as_f64().expect("x"),
            p[1].as_f64().expect("y")
        )
        .expect("fmt");
    }
    std::fs::write(d.join("corners.txt"), &corners).expect("corners.txt");

    // Compile and run the C program.
    let exe = d.join("test_capi");
    compile_c(&repo("tests/c/test_capi.c"), &exe, &lib);
    let run = Command::new(&exe)
        .arg(d.join("image.raw"))
        .args([w.to_string(), h.to_string(), stride.to_string()])
        .arg(&family)
        .arg(d.join("truth.txt"))
        .arg(d.join("camera.yml"))
        .arg(d.join("camera.cameramodel"))
        .arg(d.join("expected.txt"))
        .arg(d.join("chess.raw"))
        .args([
            cw.to_string(),
            ch.to_string(),
            cstride.to_string(),
            "9".into(),
            "6".into(),
        ])
        .arg(d.join("corners.txt"))
        .output()
        .expect("run the C test");
    let stdout = String::from_utf8_lossy(&run.stdout);
    eprintln!(
        "{}",
        stdout
            .lines()
            .filter(|l| !l.starts_with("DET"))
            .collect::<Vec<_>>()
            .join("\n")
    );
    assert!(
        run.status.success() && stdout.lines().last() == Some("OK"),
        "the C test failed ({:?}):\n{stdout}\n{}",
        run.status,
        String::from_utf8_lossy(&run.stderr)
    );

    // The C program saw exactly what the Rust library finds in the same image.
    let gray = GrayImageF32::new(w, h, gray8.as_raw().iter().map(|&v| f32::from(v)).collect())
        .expect("gray");
    let opts = BatchOptions {
        coded: Some(DetectOptions {
            codebook: Some(CodeBook::from_family(
                Family::from_name(&family).expect("family"),
            )),
            ..DetectOptions::default()
        }),
        chessboard: None,
        ..BatchOptions::default()
    };
    let rust = detect_in_image(&gray, &opts, &png).expect("detect").targets;
    let c: Vec<Vec<f64>> = stdout
        .lines()
        .filter(|l| l.starts_with("DET "))
        .map(parse_det)
        .collect();
    assert_eq!(c.len(), rust.len());
    let coded = rust.iter().filter(|t| t.id.is_some()).count();
    assert!(coded >= 10, "{coded} coded targets");
    for (cv, r) in c.iter().zip(&rust) {
        let want = [
            r.id.map_or(-1.0, f64::from),
            match r.kind {
                DetectionKind::Coded => 0.0,
                DetectionKind::Uncoded => 1.0,
                DetectionKind::Chessboard => 2.0,
                DetectionKind::Groundmark => 3.0,
            },
            r.x,
            r.y,
            r.sigma_px,
            r.radius_px,
            r.confidence,
        ];
        for (a, b) in cv.iter().zip(want) {
            assert!((a - b).abs() <= 1e-12 * b.abs().max(1.0), "{cv:?} vs {r:?}");
        }
    }
}

#[test]
fn camera_handles_may_be_shared_between_threads() {
    fn send_sync<T: Send + Sync>() {}
    send_sync::<boresight::capi::bs_camera>();
    send_sync::<boresight::capi::bs_detection>();
}
