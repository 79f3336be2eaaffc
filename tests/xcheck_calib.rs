//! Library pieces the peer cross-checks rely on, tested without the peers (plain `cargo
//! test`): the Kannala–Brandt start for wide-angle images (found by the live
//! `fisheye::calibrate` check), [`boresight::calib::resect`] against simulator truth, and the
//! chessboard input of `calibrate-camera` ([`input_from_chessboard_detections`]).

use super::xcheck_data::{board_points, cage_points, views, Scene};
use boresight::calib::workflow::{input_from_chessboard_detections, Chessboard, WorkflowError};
use boresight::calib::{
    calibrate, resect, CalibrationOptions, ModelFamily, ObjectPoint, Observation,
};
use boresight::camera::{AnyLens, KannalaBrandt, LensModel, OpenCv};
use boresight::detect::batch::DetectionOutput;
use boresight::geom::rotation_from_angle_axis;
use nalgebra::Vector3;
use std::path::Path;

/// A wide-angle Kannala–Brandt set where Zhang's pinhole start cannot unproject the outer
/// corners: the calibration still converges (OpenCV's fisheye start) and recovers the truth
/// within 4 σ.
#[test]
fn kannala_brandt_wide_angle_recovers_truth() {
    let truth = KannalaBrandt::new(310.0, 312.0, 642.0, 481.0, [0.021, -0.012, 0.004, -0.0009])
        .expect("lens");
    let scene = Scene {
        truth: AnyLens::KannalaBrandt(truth.clone()),
        width_px: 1280,
        height_px: 960,
        sigma_px: 0.2,
        margin_px: 5.0,
    };
    let input = views(
        &scene,
        &board_points(10, 7, 0.04),
        14,
        (0.15, 0.3),
        0.9,
        0.7,
        31,
    );
    let out = calibrate(&input).expect("calibrate");
    assert!(out.summary.converged(), "{}", out.summary.message);
    let t = truth.params();
    for (k, p) in out.intrinsics.iter().enumerate() {
        let s = p.sigma.expect("free");
        assert!(
            (p.value - t[k]).abs() < 4.0 * s,
            "{}: {} ± {s} vs {}",
            p.name,
            p.value,
            t[k]
        );
    }
}

/// Noise-free observations: the resection returns the true pose (planar and non-planar), and
/// its RMS is that of its own residuals.
#[test]
fn resection_recovers_the_true_pose() {
    let lens = AnyLens::OpenCv(
        OpenCv::new(
            820.0,
            815.0,
            652.0,
            478.0,
            vec![-0.21, 0.08, 4e-4, -6e-4, -0.015],
        )
        .expect("lens"),
    );
    for points in [board_points(8, 6, 0.05), cage_points()] {
        let r = rotation_from_angle_axis(&Vector3::new(0.2, -0.3, 0.1));
        let c: Vector3<f64> = points
            .iter()
            .fold(Vector3::zeros(), |a, p| a + Vector3::from(p.xyz))
            / points.len() as f64;
        let t = Vector3::new(0.05, -0.03, 2.5) - r * c;
        let obs: Vec<Observation> = points
            .iter()
            .map(|p| {
                let q = lens
                    .project(&(r * Vector3::from(p.xyz) + t))
                    .expect("project");
                Observation {
                    label: p.label,
                    x_px: q.x,
                    y_px: q.y,
                    sigma_px: 0.5,
                }
            })
            .collect();
        let pts: Vec<ObjectPoint> = points.clone();
        let out = resect(&lens, &pts, &obs).expect("resect");
        let dr = rotation_from_angle_axis(&Vector3::from(out.rvec_rad)).transpose() * r;
        let angle = ((dr.trace() - 1.0) / 2.0).clamp(-1.0, 1.0).acos();
        assert!(angle < 1e-9, "rotation off by {angle} rad");
        assert!((Vector3::from(out.t) - t).norm() < 1e-9 * t.norm());
        assert!(out.rms_reprojection_px < 1e-8);
        let ss: f64 = out
            .residuals
            .iter()
            .map(|e| e.ex_px * e.ex_px + e.ey_px * e.ey_px)
            .sum();
        assert!(((ss / obs.len() as f64).sqrt() - out.rms_reprojection_px).abs() < 1e-15);
        // Too few points for the closed form: a typed error.
        assert!(resect(&lens, &pts, &obs[..3]).is_err());
    }
}

/// Chessboard detections: corner ids map to board points (square size applied), σ 0 becomes
/// 1 px, coded detections are not used, and a bad board is refused.
#[test]
fn chessboard_detections_become_board_observations() {
    let text = r#"{"images": [
      {"path": "a.png", "width": 640, "height": 480, "targets": [
        {"id": 0, "family": null, "kind": "chessboard", "x": 10.0, "y": 20.0, "sigma_px": 0.0, "radius_px": 0.0, "confidence": 1.0},
        {"id": 1, "family": null, "kind": "chessboard", "x": 30.0, "y": 20.0, "sigma_px": 0.0, "radius_px": 0.0, "confidence": 1.0},
        {"id": 2, "family": null, "kind": "chessboard", "x": 50.0, "y": 20.0, "sigma_px": 0.3, "radius_px": 0.0, "confidence": 1.0},
        {"id": 3, "family": null, "kind": "chessboard", "x": 10.0, "y": 40.0, "sigma_px": 0.0, "radius_px": 0.0, "confidence": 1.0},
        {"id": 4, "family": null, "kind": "chessboard", "x": 30.0, "y": 40.0, "sigma_px": 0.0, "radius_px": 0.0, "confidence": 1.0},
        {"id": 5, "family": null, "kind": "chessboard", "x": 50.0, "y": 40.0, "sigma_px": 0.0, "radius_px": 0.0, "confidence": 1.0},
        {"id": 99, "family": null, "kind": "chessboard", "x": 5.0, "y": 5.0, "sigma_px": 0.0, "radius_px": 0.0, "confidence": 1.0},
        {"id": 3, "family": "metashape12", "kind": "coded", "x": 70.0, "y": 70.0, "sigma_px": 0.1, "radius_px": 4.0, "confidence": 1.0}]},
      {"path": "b.png", "width": 640, "height": 480, "targets": [
        {"id": 0, "family": null, "kind": "chessboard", "x": 11.0, "y": 21.0, "sigma_px": 0.0, "radius_px": 0.0, "confidence": 1.0},
        {"id": 1, "family": null, "kind": "chessboard", "x": 31.0, "y": 21.0, "sigma_px": 0.0, "radius_px": 0.0, "confidence": 1.0},
        {"id": 2, "family": null, "kind": "chessboard", "x": 51.0, "y": 21.0, "sigma_px": 0.0, "radius_px": 0.0, "confidence": 1.0},
        {"id": 3, "family": null, "kind": "chessboard", "x": 11.0, "y": 41.0, "sigma_px": 0.0, "radius_px": 0.0, "confidence": 1.0},
        {"id": 4, "family": null, "kind": "chessboard", "x": 31.0, "y": 41.0, "sigma_px": 0.0, "radius_px": 0.0, "confidence": 1.0},
        {"id": 5, "family": null, "kind": "chessboard", "x": 51.0, "y": 41.0, "sigma_px": 0.0, "radius_px": 0.0, "confidence": 1.0}]}
    ]}"#;
    let det: DetectionOutput = serde_json::from_str(text).expect("detections");
    let board = Chessboard {
        cols: 3,
        rows: 2,
        square: 0.025,
    };
    let (input, stats) = input_from_chessboard_detections(
        &det,
        Path::new("det.json"),
        board,
        ModelFamily::Pinhole,
        CalibrationOptions::default(),
    )
    .expect("input");
    assert_eq!((input.width_px, input.height_px), (640, 480));
    assert_eq!(input.images.len(), 2);
    assert_eq!(stats.observations_used, 12);
    assert_eq!((stats.unknown_ids, stats.unlabelled_detections), (1, 1));
    let p4 = input
        .object_points
        .iter()
        .find(|p| p.label == 4)
        .expect("corner 4");
    assert_eq!(p4.xyz, [0.025, 0.025, 0.0]);
    let o = &input.images[0].observations;
    assert_eq!(
        o.iter().find(|o| o.label == 0).map(|o| o.sigma_px),
        Some(1.0)
    );
    assert_eq!(
        o.iter().find(|o| o.label == 2).map(|o| o.sigma_px),
        Some(0.3)
    );
    let bad = Chessboard {
        cols: 3,
        rows: 2,
        square: 0.0,
    };
    let e = input_from_chessboard_detections(
        &det,
        Path::new("det.json"),
        bad,
        ModelFamily::Pinhole,
        CalibrationOptions::default(),
    )
    .expect_err("square 0");
    assert!(matches!(e, WorkflowError::BadBoard { .. }), "{e}");
}
