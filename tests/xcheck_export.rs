//! `boresight export RESULT --to FORMAT` and `calibrate-camera --export FORMAT`, run as the
//! built binary. The results come from `calibrate-camera --chessboard` on synthetic chessboard
//! detections (`xcheck_data`, known OpenCV 5 lens) and from system calibration results built
//! with the library. Checked: every format reads back equal to the result's camera; a lossy
//! conversion is refused with a message naming what would be lost and `--allow-lossy`; an
//! existing output is kept without `--force`; a rig needs `--camera-id`; an old
//! `calibration.json` without its `camera` key is rebuilt from the intrinsics.

use super::cli_util::{path_str as s, run_boresight as run};
use super::xcheck_data::{board_points, views, Scene};
use boresight::calib::result::{CalibrationMethod, RigCalibration, SystemCalibration};
use boresight::camera::io::{read_camera, read_camera_as, CameraFormat, ReadOptions};
use boresight::camera::{AnyLens, Camera, LensModel, OpenCv};
use boresight::geom::BoresightAngles;
use nalgebra::{Matrix3, Vector3};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn truth() -> AnyLens {
    AnyLens::OpenCv(
        OpenCv::new(
            820.0,
            815.0,
            652.0,
            478.0,
            vec![-0.21, 0.08, 4e-4, -6e-4, -0.015],
        )
        .expect("lens"),
    )
}

/// Synthetic chessboard detections (10 × 7 corners, 4 cm) in the detection contract, with
/// `sigma_px = 0` as `detect --chessboard` writes.
fn chessboard_detections(dir: &Path) -> PathBuf {
    let scene = Scene {
        truth: truth(),
        width_px: 1280,
        height_px: 960,
        sigma_px: 0.2,
        margin_px: 5.0,
    };
    let input = views(
        &scene,
        &board_points(10, 7, 0.04),
        10,
        (0.35, 0.7),
        0.12,
        0.6,
        5,
    );
    let images: Vec<Value> = input
        .images
        .iter()
        .map(|im| {
            let targets: Vec<Value> = im
                .observations
                .iter()
                .map(|o| {
                    json!({"id": o.label, "family": null, "kind": "chessboard", "x": o.x_px,
                           "y": o.y_px, "sigma_px": 0.0, "radius_px": 0.0, "confidence": 1.0})
                })
                .collect();
            json!({"path": im.name, "width": 1280, "height": 960, "targets": targets})
        })
        .collect();
    let p = dir.join("detections.json");
    std::fs::write(&p, json!({ "images": images }).to_string()).expect("write");
    p
}

/// `calibrate-camera --chessboard 10x7 --square-size 0.04 --model MODEL` into `dir/cal`.
fn calibrated(dir: &Path, model: &str, extra: &[&str]) -> (PathBuf, Output) {
    let obs = chessboard_detections(dir);
    let out_dir = dir.join("cal");
    let mut args = vec![
        "calibrate-camera",
        "--observations",
        s(&obs),
        "--chessboard",
        "10x7",
        "--square-size",
        "0.04",
        "--model",
        model,
        "--out",
        s(&out_dir),
    ];
    args.extend_from_slice(extra);
    let out = run(&args);
    (out_dir, out)
}

/// The same camera: the same parameters, where an OpenCV model with more coefficients (COLMAP
/// `FULL_OPENCV` holds OpenCV 5 as OpenCV 8) has only zeros beyond the other's.
fn assert_same_camera(a: &Camera, b: &Camera, what: &str) {
    assert_eq!(
        (a.width_px, a.height_px),
        (b.width_px, b.height_px),
        "{what}"
    );
    let (pa, pb) = match (&a.lens, &b.lens) {
        (AnyLens::OpenCv(x), AnyLens::OpenCv(y)) => {
            let n = x.dist.len().max(y.dist.len());
            let pad = |o: &OpenCv| {
                let mut v = vec![o.fx, o.fy, o.cx, o.cy];
                v.extend((0..n).map(|i| o.dist.get(i).copied().unwrap_or(0.0)));
                v
            };
            (pad(x), pad(y))
        }
        _ => {
            assert_eq!(a.lens.model_name(), b.lens.model_name(), "{what}");
            (a.lens.params(), b.lens.params())
        }
    };
    for (x, y) in pa.iter().zip(&pb) {
        assert!(
            (x - y).abs() <= 1e-12 * x.abs().max(1.0),
            "{what}: {x} vs {y}"
        );
    }
}

const EXPORTS: [(&str, &str, CameraFormat); 6] = [
    ("opencv", "x.yml", CameraFormat::OpenCvYaml),
    ("opencv-xml", "x.xml", CameraFormat::OpenCvXml),
    ("mrcal", "x.cameramodel", CameraFormat::Mrcal),
    ("metashape", "x_metashape.xml", CameraFormat::Metashape),
    ("colmap", "x.txt", CameraFormat::Colmap),
    ("json", "x.json", CameraFormat::Json),
];

/// Exports every format from `result` into `dir` and checks the read-back against `want`.
fn export_all(result: &Path, dir: &Path, want: &Camera, extra: &[&str]) {
    std::fs::create_dir_all(dir).expect("mkdir");
    for (name, file, format) in EXPORTS {
        let out = dir.join(file);
        let mut args = vec!["export", s(result), "--to", name, "--out", s(&out)];
        args.extend_from_slice(extra);
        let o = run(&args);
        assert!(o.status.success(), "export --to {name}");
        let back = read_camera_as(&out, Some(format), &ReadOptions::default()).expect("read");
        assert_same_camera(&back.camera, want, name);
    }
}

/// calibrate-camera on a chessboard recovers the lens (a sanity check of the chessboard
/// input), and `export` round-trips its calibration.json in every format, also an old
/// calibration.json without the `camera` key.
#[test]
fn export_calibration_json_round_trips_every_format() {
    let dir = tempfile::tempdir().expect("tempdir");
    let (cal, out) = calibrated(dir.path(), "opencv5", &[]);
    assert!(out.status.success());
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(cal.join("calibration.json")).expect("cal"))
            .expect("json");
    assert_eq!(summary["input"]["observations_used"].as_u64(), Some(700));
    let camera: Camera = serde_json::from_value(summary["camera"].clone()).expect("camera");
    // The camera files calibrate-camera wrote hold the same camera.
    let written = read_camera(&cal.join("camera.json"), &ReadOptions::default()).expect("json");
    assert_same_camera(&written.camera, &camera, "camera.json");
    // Within 5 σ of the truth (a chessboard input that is wired right).
    let t = truth().params();
    for (k, p) in summary["intrinsics"]
        .as_array()
        .expect("intrinsics")
        .iter()
        .enumerate()
    {
        let (v, sg) = (
            p["value"].as_f64().expect("v"),
            p["sigma"].as_f64().expect("σ"),
        );
        assert!(
            (v - t[k]).abs() < 5.0 * sg,
            "{}: {v} ± {sg} vs {}",
            p["name"],
            t[k]
        );
    }
    export_all(
        &cal.join("calibration.json"),
        &dir.path().join("e"),
        &camera,
        &[],
    );
    // Written before the `camera` key: rebuilt from model, size and intrinsics.
    let mut old = summary.clone();
    old.as_object_mut().expect("object").remove("camera");
    let old_path = dir.path().join("old_calibration.json");
    std::fs::write(&old_path, old.to_string()).expect("write");
    export_all(&old_path, &dir.path().join("old"), &camera, &[]);
    // Default output name: calibrate-camera's, in the current directory.
    let o = Command::new(env!("CARGO_BIN_EXE_boresight"))
        .current_dir(dir.path())
        .args(["export", s(&cal.join("calibration.json")), "--to", "mrcal"])
        .output()
        .expect("run");
    assert!(o.status.success());
    let back = read_camera(
        &dir.path().join("camera.cameramodel"),
        &ReadOptions::default(),
    )
    .expect("default name");
    assert_same_camera(&back.camera, &camera, "default name");
}

fn system(camera: Camera, id: Option<&str>) -> SystemCalibration {
    let mut c = SystemCalibration::new(
        camera,
        Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0),
        BoresightAngles::from_deg(0.1, -0.2, 0.3),
        Vector3::new(0.2, 0.0, 0.5),
        CalibrationMethod::Integrated,
    );
    c.camera_id = id.map(str::to_string);
    c
}

fn opencv8_camera() -> Camera {
    Camera {
        lens: AnyLens::OpenCv(
            OpenCv::new(
                1210.0,
                1205.0,
                958.3,
                603.1,
                vec![-0.25, 0.09, 3e-4, -5e-4, -0.01, 0.02, -0.01, 0.004],
            )
            .expect("lens"),
        ),
        width_px: 1920,
        height_px: 1200,
    }
}

/// A system calibration result (one camera, and a rig) exports its camera; a rig needs
/// `--camera-id`; OpenCV 8 to Metashape is refused unless `--allow-lossy`; existing outputs
/// are kept without `--force`.
#[test]
fn export_system_result_lossy_and_overwrite() {
    let dir = tempfile::tempdir().expect("tempdir");
    let d = dir.path();
    let cam = opencv8_camera();
    let one = d.join("result.json");
    std::fs::write(
        &one,
        system(cam.clone(), Some("nadir"))
            .to_json_string()
            .expect("ser"),
    )
    .expect("write");
    // Metashape cannot hold OpenCV 8 (rational k4..k6): refused.
    let ms = d.join("ms.xml");
    let o = run(&["export", s(&one), "--to", "metashape", "--out", s(&ms)]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("would lose") && err.contains("--allow-lossy"),
        "{err}"
    );
    assert!(err.contains("k4"), "names what would be lost: {err}");
    assert!(!ms.exists(), "nothing written on a refused conversion");
    // With --allow-lossy: written, the dropped terms named.
    let o = run(&[
        "export",
        s(&one),
        "--to",
        "metashape",
        "--out",
        s(&ms),
        "--allow-lossy",
    ]);
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("dropped"));
    // Lossless formats read back equal.
    let e = d.join("e");
    std::fs::create_dir_all(&e).expect("mkdir");
    for (name, file, format) in [
        ("opencv", "x.yml", CameraFormat::OpenCvYaml),
        ("mrcal", "x.cameramodel", CameraFormat::Mrcal),
        ("colmap", "x.txt", CameraFormat::Colmap),
    ] {
        let out = e.join(file);
        assert!(run(&["export", s(&one), "--to", name, "--out", s(&out)])
            .status
            .success());
        let back = read_camera_as(&out, Some(format), &ReadOptions::default()).expect("read");
        assert_same_camera(&back.camera, &cam, name);
    }
    // An existing output is not replaced without --force.
    let yml = e.join("x.yml");
    std::fs::write(&yml, "keep me\n").expect("write");
    let o = run(&["export", s(&one), "--to", "opencv", "--out", s(&yml)]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("exists"));
    assert_eq!(std::fs::read_to_string(&yml).expect("read"), "keep me\n");
    assert!(run(&[
        "export",
        s(&one),
        "--to",
        "opencv",
        "--out",
        s(&yml),
        "--force"
    ])
    .status
    .success());
    let back = read_camera(&yml, &ReadOptions::default()).expect("read");
    assert_same_camera(&back.camera, &cam, "forced");
    // A rig: --camera-id picks the camera.
    let other = Camera {
        lens: AnyLens::OpenCv(OpenCv::new(900.0, 900.0, 640.0, 480.0, vec![0.0; 4]).expect("lens")),
        width_px: 1280,
        height_px: 960,
    };
    let rig = RigCalibration {
        cameras: vec![
            system(cam.clone(), Some("nadir")),
            system(other.clone(), Some("oblique")),
        ],
    };
    let rig_path = d.join("rig.json");
    std::fs::write(&rig_path, rig.to_json_string().expect("ser")).expect("write");
    let out = e.join("rig.txt");
    let o = run(&["export", s(&rig_path), "--to", "colmap", "--out", s(&out)]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("nadir, oblique"));
    let o = run(&[
        "export",
        s(&rig_path),
        "--to",
        "colmap",
        "--out",
        s(&out),
        "--camera-id",
        "oblique",
    ]);
    assert!(o.status.success());
    let back = read_camera(&out, &ReadOptions::default()).expect("read");
    assert_same_camera(&back.camera, &other, "rig oblique");
    // Not a result at all: a clear error naming the file.
    let o = run(&[
        "export",
        s(&e.join("x.yml")),
        "--to",
        "mrcal",
        "--out",
        s(&e.join("n")),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("x.yml"));
}

/// `calibrate-camera --export mrcal --export colmap` writes exactly those camera files; a
/// requested format that cannot hold the model is an error, nothing written.
#[test]
fn calibrate_camera_export_option_writes_the_requested_formats() {
    let dir = tempfile::tempdir().expect("tempdir");
    let (cal, out) = calibrated(
        dir.path(),
        "opencv5",
        &["--export", "mrcal", "--export", "colmap"],
    );
    assert!(out.status.success());
    assert!(cal.join("camera.cameramodel").exists() && cal.join("cameras.txt").exists());
    assert!(!cal.join("camera.yml").exists() && !cal.join("camera_metashape.xml").exists());
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(cal.join("calibration.json")).expect("cal"))
            .expect("json");
    let camera: Camera = serde_json::from_value(summary["camera"].clone()).expect("camera");
    for f in ["camera.cameramodel", "cameras.txt"] {
        let back = read_camera(&cal.join(f), &ReadOptions::default()).expect("read");
        assert_same_camera(&back.camera, &camera, f);
    }
    // Brown–Fraser cannot be written as COLMAP: an error.
    let dir2 = tempfile::tempdir().expect("tempdir");
    let (cal2, out) = calibrated(
        dir2.path(),
        "brown_fraser",
        &["--export", "colmap", "--pixel-pitch-mm", "0.005"],
    );
    assert_eq!(
        out.status.code(),
        Some(2),
        "brown_fraser as COLMAP must be refused"
    );
    assert!(String::from_utf8_lossy(&out.stderr).contains("colmap"));
    assert!(!cal2.join("calibration.json").exists(), "nothing written");
}
