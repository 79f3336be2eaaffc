//! Camera self-calibration (`boresight::calib`) against peers: OpenCV's `calibrateCamera` on its
//! own chessboard samples, DBAT's camcal self-calibration, and a simulation with known truth.

use std::collections::HashMap;

use boresight::adjust::Loss;
use boresight::calib::{
    calibrate, CalibError, CalibrationInput, CalibrationOptions, CalibrationOutput,
    ImageObservations, ModelFamily, ObjectPoint, Observation, PointStatus,
};
use boresight::camera::{AnyLens, BrownFraser, LensModel, OpenCv};
use boresight::geom::rotation_from_angle_axis;
use nalgebra::Vector3;

fn data(rel: &str) -> String {
    format!("{}/tests/data/{rel}", env!("CARGO_MANIFEST_DIR"))
}

fn param(out: &CalibrationOutput, name: &str) -> (f64, Option<f64>) {
    let p = out
        .intrinsics
        .iter()
        .find(|p| p.name == name)
        .unwrap_or_else(|| panic!("no parameter {name}"));
    (p.value, p.sigma)
}

/// The chessboard input from the frozen OpenCV corners (`gen_left_corners.py`).
fn opencv_left_input() -> (CalibrationInput, serde_json::Value) {
    let corners: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(data("opencv_calib/left_corners.json")).expect("corners"),
    )
    .expect("json");
    let reference: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(data("opencv_calib/left_calibrate.json")).expect("calib"),
    )
    .expect("json");
    let mut object_points = Vec::new();
    for j in 0..6u64 {
        for i in 0..9u64 {
            object_points.push(ObjectPoint {
                label: j * 9 + i,
                xyz: [i as f64, j as f64, 0.0],
                status: PointStatus::Fixed,
            });
        }
    }
    let images = corners["images"]
        .as_array()
        .expect("images")
        .iter()
        .map(|im| ImageObservations {
            name: im["name"].as_str().expect("name").to_string(),
            observations: im["corners"]
                .as_array()
                .expect("corners")
                .iter()
                .enumerate()
                .map(|(k, c)| Observation {
                    label: k as u64,
                    x_px: c[0].as_f64().expect("x"),
                    y_px: c[1].as_f64().expect("y"),
                    sigma_px: 1.0,
                })
                .collect(),
        })
        .collect();
    let input = CalibrationInput {
        model: ModelFamily::OpenCv(5),
        width_px: corners["meta"]["width"].as_u64().expect("w") as u32,
        height_px: corners["meta"]["height"].as_u64().expect("h") as u32,
        images,
        object_points,
        options: CalibrationOptions::default(),
    };
    (input, reference)
}

/// OpenCV 4.6 `calibrateCamera(flags = 0)` on its own 702 corners of left01..14.jpg: RMS
/// 0.19643 px, fx, fy, cx, cy = 532.795, 532.919, 342.459, 233.901 (frozen in
/// `left_calibrate.json` by `gen_left_corners.py`). Zhang initialisation, no initial guess.
#[test]
fn opencv_chessboard_left_matches_calibrate_camera() {
    let (input, reference) = opencv_left_input();
    let n: usize = input.images.iter().map(|i| i.observations.len()).sum();
    assert_eq!((input.images.len(), n), (13, 702));
    let out = calibrate(&input).expect("calibrate");
    let rms_cv = reference["rms"].as_f64().expect("rms");
    assert!((rms_cv - 0.19643).abs() < 1e-5, "frozen OpenCV RMS {rms_cv}");
    println!("rms {} vs OpenCV {rms_cv}", out.rms_reprojection_px);
    let k = &reference["camera_matrix"];
    let cv = [
        k[0][0].as_f64().expect("fx"),
        k[1][1].as_f64().expect("fy"),
        k[0][2].as_f64().expect("cx"),
        k[1][2].as_f64().expect("cy"),
    ];
    for (name, want) in ["fx", "fy", "cx", "cy"].iter().zip(cv) {
        let (v, s) = param(&out, name);
        println!("{name} {v} ± {s:?} vs OpenCV {want}");
        assert!((v - want).abs() < 0.02, "{name}: {v} vs OpenCV {want}");
    }
    for (name, want) in [("fx", 532.795), ("fy", 532.919), ("cx", 342.459), ("cy", 233.901)] {
        assert!((param(&out, name).0 - want).abs() < 0.02, "{name}");
    }
    let d = reference["dist_coeffs"].as_array().expect("dist");
    for (k, name) in ["k1", "k2", "p1", "p2", "k3"].iter().enumerate() {
        let want = d[k].as_f64().expect("d");
        let (v, _) = param(&out, name);
        println!("{name} {v} vs OpenCV {want}");
        assert!((v - want).abs() < 2e-3 * (1.0 + want.abs()), "{name}: {v} vs {want}");
    }
    assert!(
        (out.rms_reprojection_px - rms_cv).abs() < 1e-4,
        "RMS {} vs OpenCV {rms_cv}",
        out.rms_reprojection_px
    );
    // OpenCV's RMS definition, recomputed from our own residuals.
    let ss: f64 = out
        .residuals
        .iter()
        .flatten()
        .map(|r| r.ex_px * r.ex_px + r.ey_px * r.ey_px)
        .sum();
    assert!(((ss / 702.0).sqrt() - out.rms_reprojection_px).abs() < 1e-12);
    // Poses agree with OpenCV's rvecs/tvecs.
    for (i, p) in out.poses.iter().enumerate() {
        let rv = &reference["rvecs"][i];
        let tv = &reference["tvecs"][i];
        for c in 0..3 {
            assert!((p.rvec_rad[c] - rv[c].as_f64().expect("r")).abs() < 1e-3, "image {i}");
            assert!((p.t[c] - tv[c].as_f64().expect("t")).abs() < 1e-2, "image {i}");
        }
    }
    assert!(out.summary.converged(), "{}", out.summary.message);
}
