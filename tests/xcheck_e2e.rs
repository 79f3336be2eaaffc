//! End to end on real data: OpenCV's left chessboard set (13 images, 9 × 6 inner corners,
//! `tests/data/opencv_calib/stereo_chessboard_9x6`) through our own detection
//! (`boresight detect --chessboard 9x6`) and our own calibration (`boresight calibrate-camera
//! --chessboard 9x6 --model opencv5`, OpenCV's `flags = 0` model), compared in the same test
//! with OpenCV's own pipeline: live (`findChessboardCorners` + `cornerSubPix(5×5, −1,
//! EPS+COUNT 30 0.1)` + `calibrateCamera(flags = 0)`) with the `opencv` feature, otherwise
//! OpenCV 4.6's frozen result (tests/data/opencv_calib README: RMS 0.19643 px, fx fy cx cy =
//! 532.795, 532.919, 342.459, 233.901).
//!
//! The two pipelines differ only in the corners: ours agree with OpenCV's `cornerSubPix` to
//! about 0.01 px RMS (tests/detect.rs), so the intrinsics must agree to a small fraction of
//! their σ and the RMS to a few thousandths of a pixel. The differences are printed (and
//! recorded in docs/cross-checks.md).

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

fn left_images() -> Vec<PathBuf> {
    let dir = super::xcheck_data::data("opencv_calib/stereo_chessboard_9x6");
    let mut v: Vec<PathBuf> = std::fs::read_dir(&dir)
        .expect("images")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("left") && n.ends_with(".jpg"))
        })
        .collect();
    v.sort();
    assert_eq!(v.len(), 13);
    v
}

/// OpenCV's result on the same images: (RMS, [fx, fy, cx, cy]).
#[cfg(feature = "opencv")]
fn opencv_pipeline(images: &[PathBuf]) -> (f64, [f64; 4]) {
    use opencv::calib3d;
    use opencv::core::{self, Mat, Point2f, Point3f, Size, TermCriteria, Vector};
    use opencv::prelude::*;
    use opencv::{imgcodecs, imgproc};
    let board: Vector<Point3f> = (0..54)
        .map(|k| Point3f::new((k % 9) as f32, (k / 9) as f32, 0.0))
        .collect();
    let mut obj = Vector::<Vector<Point3f>>::new();
    let mut img = Vector::<Vector<Point2f>>::new();
    for p in images {
        let gray = imgcodecs::imread(s(p), imgcodecs::IMREAD_GRAYSCALE).expect("imread");
        let mut corners = Vector::<Point2f>::new();
        let found = calib3d::find_chessboard_corners(
            &gray,
            Size::new(9, 6),
            &mut corners,
            calib3d::CALIB_CB_ADAPTIVE_THRESH + calib3d::CALIB_CB_NORMALIZE_IMAGE,
        )
        .expect("findChessboardCorners");
        assert!(found, "{}", p.display());
        imgproc::corner_sub_pix(
            &gray,
            &mut corners,
            Size::new(5, 5),
            Size::new(-1, -1),
            TermCriteria::new(core::TermCriteria_EPS + core::TermCriteria_COUNT, 30, 0.1)
                .expect("criteria"),
        )
        .expect("cornerSubPix");
        obj.push(board.clone());
        img.push(corners);
    }
    let mut k = Mat::default();
    let mut dist = Mat::default();
    let mut rvecs = Vector::<Mat>::new();
    let mut tvecs = Vector::<Mat>::new();
    let rms = calib3d::calibrate_camera_def(
        &obj,
        &img,
        Size::new(640, 480),
        &mut k,
        &mut dist,
        &mut rvecs,
        &mut tvecs,
    )
    .expect("calibrateCamera");
    let at = |r, c| *k.at_2d::<f64>(r, c).expect("K");
    (rms, [at(0, 0), at(1, 1), at(0, 2), at(1, 2)])
}

/// OpenCV 4.6's frozen result (tests/data/opencv_calib/README.md and left_calibrate.json).
#[cfg(not(feature = "opencv"))]
fn opencv_pipeline(_images: &[PathBuf]) -> (f64, [f64; 4]) {
    (0.19643, [532.795, 532.919, 342.459, 233.901])
}

#[test]
fn left_set_our_detection_and_calibration_match_opencvs_pipeline() {
    let images = left_images();
    let dir = tempfile::tempdir().expect("tempdir");
    let det = dir.path().join("detections.json");
    let mut args: Vec<String> = vec!["detect".into()];
    args.extend(images.iter().map(|p| s(p).to_string()));
    args.extend(["--chessboard", "9x6", "--out", s(&det), "-q"].map(String::from));
    let o = Command::new(env!("CARGO_BIN_EXE_boresight"))
        .args(&args)
        .output()
        .expect("run detect");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let cal = dir.path().join("cal");
    let o = Command::new(env!("CARGO_BIN_EXE_boresight"))
        .args([
            "calibrate-camera",
            "--observations",
            s(&det),
            "--chessboard",
            "9x6",
            "--model",
            "opencv5",
            "--out",
            s(&cal),
            "--json",
        ])
        .output()
        .expect("run calibrate-camera");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: Value = serde_json::from_slice(&o.stdout).expect("calibration JSON");
    assert_eq!(summary["input"]["images_used"].as_u64(), Some(13));
    assert_eq!(summary["n_observations"].as_u64(), Some(702));
    let ours_rms = summary["rms_reprojection_px"].as_f64().expect("rms");
    let (cv_rms, cv_k) = opencv_pipeline(&images);
    println!(
        "RMS: ours {ours_rms:.5} px, OpenCV {cv_rms:.5} px, difference {:+.5} px",
        ours_rms - cv_rms
    );
    assert!(
        (ours_rms - cv_rms).abs() < 0.01,
        "RMS {ours_rms} vs {cv_rms}"
    );
    let intr = summary["intrinsics"].as_array().expect("intrinsics");
    for (k, name) in ["fx", "fy", "cx", "cy"].iter().enumerate() {
        let p = &intr[k];
        assert_eq!(p["name"].as_str(), Some(*name));
        let (v, sg) = (
            p["value"].as_f64().expect("value"),
            p["sigma"].as_f64().expect("sigma"),
        );
        let z = (v - cv_k[k]) / sg;
        println!(
            "{name}: ours {v:.3} ± {sg:.3} px, OpenCV {:.3} px, difference {:+.3} px = {z:+.3} σ",
            cv_k[k],
            v - cv_k[k]
        );
        assert!(z.abs() < 0.25, "{name}: {v} vs OpenCV {} ({z} σ)", cv_k[k]);
    }
}
