//! Live cross-check against mrcal (feature `mrcal`; Debian's `mrcal` run with
//! `/usr/bin/python3`): our chessboard observations written as mrcal's `corners.vnl`,
//! calibrated by `mrcal-calibrate-cameras` with the matching `LENSMODEL_OPENCV*`, its
//! `.cameramodel` read back with our reader, and compared with our calibration of the same
//! observations by projection difference ([`boresight::camera::compare`], mrcal's
//! `projection_diff` method), on a synthetic board and on the OpenCV left set.
//!
//! How mrcal is run, and why:
//! - `OPENBLAS_NUM_THREADS=1` and `--skip-outlier-rejection`: mrcal 2.2 seeds some distortion
//!   terms from unseeded random numbers, so its solve is not repeatable unless the outlier
//!   rejection (whose rounds make the result depend on those seeds) is off and the BLAS runs
//!   on one thread (a deterministic reduction order); then it reproduces the same model run
//!   after run.
//! - `--skip-regularization` and `--skip-calobject-warp-solve`: by default mrcal adds a
//!   regularisation term (a small bias towards zero distortion) and estimates the board's
//!   warp. Both change the problem; without them mrcal minimises exactly our cost (every
//!   corner weight 1, a flat board), so the two solutions must coincide.
//!
//! mrcal's RMS is per coordinate, `sqrt(Σ|e|²/(2N))`: our `rms_reprojection_px / √2`.

use super::xcheck_data::{board_points, opencv_left_input, views, Scene};
use boresight::calib::{calibrate, CalibrationInput, CalibrationOutput};
use boresight::camera::compare::{compare, CompareOptions};
use boresight::camera::io::{read_camera, ReadOptions};
use boresight::camera::{AnyLens, LensModel, OpenCv};
use std::fmt::Write as _;
use std::path::Path;
use std::process::Command;

/// `corners.vnl` (mrcal's `# filename x y level` vnlog; level 0 = weight 1) of a board input
/// whose images see every corner, in corner order.
fn corners_vnl(input: &CalibrationInput) -> String {
    let mut s = String::from("# filename x y level\n");
    for im in &input.images {
        let mut obs = im.observations.clone();
        obs.sort_by_key(|o| o.label);
        assert_eq!(
            obs.len(),
            input.object_points.len(),
            "mrcal needs full boards here"
        );
        for (k, o) in obs.iter().enumerate() {
            assert_eq!(o.label, k as u64);
            writeln!(s, "{} {:.17e} {:.17e} 0", im.name, o.x_px, o.y_px).expect("write");
        }
    }
    s
}

/// Runs `mrcal-calibrate-cameras` on `input` (a `cols × rows` board, spacing `spacing`) in
/// `dir`; returns the camera model path and mrcal's final per-coordinate RMS.
fn run_mrcal(
    input: &CalibrationInput,
    dir: &Path,
    lensmodel: &str,
    focal: f64,
    (cols, rows, spacing): (u64, u64, f64),
    glob: &str,
) -> (std::path::PathBuf, f64) {
    let vnl = dir.join("corners.vnl");
    std::fs::write(&vnl, corners_vnl(input)).expect("write corners.vnl");
    let out = Command::new("/usr/bin/python3")
        .arg("/usr/bin/mrcal-calibrate-cameras")
        .env("OPENBLAS_NUM_THREADS", "1")
        .args(["--corners-cache", vnl.to_str().expect("utf-8")])
        .args(["--lensmodel", lensmodel])
        .args(["--focal", &focal.to_string()])
        .args([
            "--imagersize",
            &input.width_px.to_string(),
            &input.height_px.to_string(),
        ])
        .args(["--object-spacing", &spacing.to_string()])
        .args(["--object-width-n", &cols.to_string()])
        .args(["--object-height-n", &rows.to_string()])
        .args([
            "--skip-outlier-rejection",
            "--skip-regularization",
            "--skip-calobject-warp-solve",
        ])
        .args(["--outdir", dir.to_str().expect("utf-8")])
        .arg(glob)
        .output()
        .expect("run /usr/bin/python3 /usr/bin/mrcal-calibrate-cameras");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        out.status.success(),
        "mrcal-calibrate-cameras failed:\n{text}"
    );
    let rms = text
        .lines()
        .filter_map(|l| l.strip_prefix("## RMS error: "))
        .next_back()
        .and_then(|v| v.trim().parse::<f64>().ok())
        .unwrap_or_else(|| panic!("no RMS in mrcal's output:\n{text}"));
    (dir.join("camera-0.cameramodel"), rms)
}

/// Compares our calibration with mrcal's model: projection difference (mean, max) below
/// `max_px`, the RMS equal (1e-6 px, mrcal prints it in full), every intrinsic within 0.01 σ
/// (mrcal writes 10 significant digits).
fn assert_agree(case: &str, ours: &CalibrationOutput, model: &Path, mrcal_rms: f64, max_px: f64) {
    let theirs = read_camera(model, &ReadOptions::default()).expect("read mrcal's model");
    assert_eq!(
        theirs.camera.lens.model_name(),
        ours.camera.lens.model_name()
    );
    let c = compare(&theirs.camera, &ours.camera, &CompareOptions::default()).expect("compare");
    println!(
        "{case}: projection difference mean {:.3e} px, rms {:.3e} px, max {:.3e} px; RMS ours/√2 {:.9} px, mrcal {:.9} px",
        c.mean_px,
        c.rms_px,
        c.max_px,
        ours.rms_reprojection_px / 2f64.sqrt(),
        mrcal_rms
    );
    assert!(
        10 * c.valid_count >= 9 * c.points.len(),
        "{case}: {} valid grid points",
        c.valid_count
    );
    assert!(
        c.max_px < max_px,
        "{case}: max projection difference {} px",
        c.max_px
    );
    assert!(
        (ours.rms_reprojection_px / 2f64.sqrt() - mrcal_rms).abs() < 1e-6,
        "{case}: RMS"
    );
    let values = theirs.camera.lens.params();
    for (p, v) in ours.intrinsics.iter().zip(&values) {
        let s = p.sigma.expect("free");
        println!(
            "  {:>3} ours {:+.9e} mrcal {:+.9e}: {:+.1e} σ",
            p.name,
            p.value,
            v,
            (p.value - v) / s
        );
        assert!(((p.value - v) / s).abs() < 0.01, "{case}: {}", p.name);
    }
}

/// A synthetic 10 × 7 board (squares of 2⁻⁵ m = 3.125 cm, exact in `f32` and in mrcal's
/// `--object-spacing`, so that both sides see the same board) seen 14 times through an OpenCV 5 lens, 0.3 px
/// noise: `LENSMODEL_OPENCV5`. (With an OpenCV 8 lens and `LENSMODEL_OPENCV8` mrcal stopped
/// at a higher cost than ours, in another minimum of the weakly determined rational terms:
/// see docs/cross-checks.md.)
#[test]
fn mrcal_calibrate_cameras_agrees_on_a_synthetic_board() {
    let truth = AnyLens::OpenCv(
        OpenCv::new(
            1210.0,
            1205.0,
            958.0,
            603.0,
            vec![-0.25, 0.09, 3e-4, -5e-4, -0.01],
        )
        .expect("lens"),
    );
    let scene = Scene {
        truth,
        width_px: 1920,
        height_px: 1200,
        sigma_px: 0.3,
        margin_px: 5.0,
    };
    let input = views(
        &scene,
        &board_points(10, 7, 0.03125),
        14,
        (0.3, 0.7),
        0.2,
        0.6,
        41,
    );
    let ours = calibrate(&input).expect("calibrate");
    assert!(ours.summary.converged());
    let dir = tempfile::tempdir().expect("tempdir");
    let (model, rms) = run_mrcal(
        &input,
        dir.path(),
        "LENSMODEL_OPENCV5",
        1200.0,
        (10, 7, 0.03125),
        "frame*.png",
    );
    assert_agree("synthetic board opencv5", &ours, &model, rms, 1e-3);
}

/// The OpenCV left chessboard set (OpenCV's frozen corners): `LENSMODEL_OPENCV5`, i.e.
/// OpenCV's `flags = 0` model.
#[test]
fn mrcal_calibrate_cameras_agrees_on_the_left_set() {
    let input = opencv_left_input();
    let ours = calibrate(&input).expect("calibrate");
    let dir = tempfile::tempdir().expect("tempdir");
    let (model, rms) = run_mrcal(
        &input,
        dir.path(),
        "LENSMODEL_OPENCV5",
        500.0,
        (9, 6, 1.0),
        "left*.jpg",
    );
    assert_agree("left set opencv5", &ours, &model, rms, 1e-3);
}
