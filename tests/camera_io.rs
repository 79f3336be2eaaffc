//! Tests: camera_io.
//! Camera files: OpenCV FileStorage YAML/XML, mrcal `.cameramodel`, Metashape XML, COLMAP
//! `cameras.txt`.
//!
//! References: `tests/data/format_references/` (hand-made files with values computed from the
//! format owners' published formulas, see its README), `tests/data/mrcal/` (files written by
//! mrcal 2.2 and mrcal's own reading of them in `mrcal_reference.json`), and OpenCV's tutorial
//! output `opencv_tutorial_out_camera_data.yml`.

use boresight::camera::io::{
    read_camera, read_camera_str, read_cameras, read_cameras_bytes, read_cameras_str, write_camera,
    write_camera_file, CameraFile, CameraFileError, CameraFormat, ReadOptions, WriteOptions,
};
use boresight::camera::{AnyLens, BrownFraser, Camera, KannalaBrandt, OpenCv, Pinhole};
use proptest::prelude::*;
use std::path::{Path, PathBuf};

fn data(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(rel)
}

fn json(rel: &str) -> serde_json::Value {
    let text = std::fs::read_to_string(data(rel)).expect("reference file");
    serde_json::from_str(&text).expect("reference json")
}

fn f(v: &serde_json::Value) -> f64 {
    v.as_f64().expect("number")
}

fn lossy() -> ReadOptions {
    ReadOptions {
        allow_lossy: true,
        camera_id: None,
    }
}

/// (fx, fy, cx, cy, OpenCV coefficients padded to 14) of an OpenCV-family lens.
fn opencv_parts(lens: &AnyLens) -> (f64, f64, f64, f64, Vec<f64>) {
    match lens {
        AnyLens::Pinhole(p) => (p.fx, p.fy, p.cx, p.cy, vec![0.0; 14]),
        AnyLens::OpenCv(o) => {
            let mut d = o.dist.clone();
            d.resize(14, 0.0);
            (o.fx, o.fy, o.cx, o.cy, d)
        }
        other => panic!("not an OpenCV-family lens: {other:?}"),
    }
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs()))
}

/// Same camera up to zero coefficients a format adds or drops (OpenCV 4 ↔ 5 ↔ 8) and the
/// rounding of a format's arithmetic conversion (relative `tol`).
fn equivalent(a: &Camera, b: &Camera, tol: f64) -> bool {
    if a.width_px != b.width_px || a.height_px != b.height_px {
        return false;
    }
    match (&a.lens, &b.lens) {
        (AnyLens::KannalaBrandt(x), AnyLens::KannalaBrandt(y)) => [x.fx, x.fy, x.cx, x.cy]
            .iter()
            .chain(&x.k)
            .zip([y.fx, y.fy, y.cx, y.cy].iter().chain(&y.k))
            .all(|(p, q)| close(*p, *q, tol)),
        (AnyLens::BrownFraser(x), AnyLens::BrownFraser(y)) => x == y,
        (AnyLens::Pinhole(_) | AnyLens::OpenCv(_), AnyLens::Pinhole(_) | AnyLens::OpenCv(_)) => {
            let (p, q) = (opencv_parts(&a.lens), opencv_parts(&b.lens));
            [p.0, p.1, p.2, p.3]
                .iter()
                .chain(&p.4)
                .zip([q.0, q.1, q.2, q.3].iter().chain(&q.4))
                .all(|(u, v)| close(*u, *v, tol))
        }
        _ => false,
    }
}

// ------------------------------------------------------------------------------------------
// Pinned conventions: hand-made reference files.

#[test]
fn metashape_reference_gives_the_expected_opencv_parameters() {
    let exp = json("format_references/metashape_expected.json");
    let e = &exp["opencv_equivalent"];
    let path = data("format_references/metashape_calibration.xml");
    // The file has B2 (skew) ≠ 0, which the OpenCV model cannot hold: refused by default…
    let err = read_camera(&path, &ReadOptions::default()).unwrap_err();
    let msg = err.to_string();
    assert!(matches!(err, CameraFileError::Lossy { .. }), "{msg}");
    assert!(msg.contains("B2 (skew) = -4.25145544487403"), "{msg}");
    // …and read with the skew dropped and reported when allowed.
    let file = read_camera(&path, &lossy()).unwrap();
    assert_eq!(file.lost, vec!["B2 (skew) = -4.25145544487403".to_string()]);
    assert_eq!((file.camera.width_px, file.camera.height_px), (1920, 1080));
    let AnyLens::OpenCv(o) = &file.camera.lens else {
        panic!("expected OpenCV, got {:?}", file.camera.lens)
    };
    for (got, key) in [(o.fx, "fx"), (o.fy, "fy"), (o.cx, "cx"), (o.cy, "cy")] {
        assert!(
            (got - f(&e[key])).abs() < 1e-9,
            "{key}: {got} vs {}",
            e[key]
        );
    }
    assert_eq!(o.dist.len(), 5);
    for (i, key) in ["k1", "k2", "p1", "p2", "k3"].iter().enumerate() {
        assert!((o.dist[i] - f(&e[*key])).abs() < 1e-15, "{key}");
    }
}

#[test]
fn colmap_reference_gives_the_expected_opencv_parameters() {
    let cams = read_cameras(
        &data("format_references/colmap_cameras.txt"),
        &ReadOptions::default(),
    )
    .unwrap();
    assert_eq!(
        cams.iter().map(|c| c.id).collect::<Vec<_>>(),
        vec![Some(1), Some(2), Some(3), Some(4)]
    );
    // The first point of the reference is on the optical axis: its pixel is the principal
    // point in OpenCV's convention, computed by gen.py as COLMAP's cx − 0.5.
    let exp = json("format_references/colmap_expected.json");
    for c in &cams {
        let id = c.id.unwrap().to_string();
        let pp = &exp["pixels_opencv_convention"][id.as_str()][0];
        let (_, _, cx, cy, _) = opencv_parts(&c.camera.lens);
        assert!(
            (cx - f(&pp[0])).abs() < 1e-9 && (cy - f(&pp[1])).abs() < 1e-9,
            "camera {id}"
        );
    }
    assert!(
        matches!(cams[0].camera.lens, AnyLens::Pinhole(Pinhole { fx, fy, .. }) if fx == 2559.81 && fy == 2559.81)
    );
    let AnyLens::OpenCv(o) = &cams[2].camera.lens else {
        panic!()
    };
    assert_eq!(o.dist, vec![-0.0218531, 0.0, 0.0, 0.0]);
    let AnyLens::OpenCv(o) = &cams[3].camera.lens else {
        panic!()
    };
    assert_eq!(o.dist, vec![-0.1, 0.02, 0.001, -0.0005]);
    // Several cameras: read_camera needs an id.
    let path = data("format_references/colmap_cameras.txt");
    let err = read_camera(&path, &ReadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("choose one with --id") && err.contains("1, 2, 3, 4"),
        "{err}"
    );
    let one = read_camera(
        &path,
        &ReadOptions {
            allow_lossy: false,
            camera_id: Some(2),
        },
    )
    .unwrap();
    assert_eq!(one.id, Some(2));
    let err = read_camera(
        &path,
        &ReadOptions {
            allow_lossy: false,
            camera_id: Some(9),
        },
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("no camera with id 9"), "{err}");
}

#[test]
#[allow(clippy::excessive_precision)] // the 17 digits exactly as written in the file
fn opencv_tutorial_yaml_is_read() {
    // OpenCV's own calibration-tutorial output (keys `Camera_Matrix`, `image_Width`, a 5x1
    // distortion matrix, many other keys and matrices to skip).
    let file = read_camera(
        &data("format_references/opencv_tutorial_out_camera_data.yml"),
        &ReadOptions::default(),
    )
    .unwrap();
    assert_eq!((file.camera.width_px, file.camera.height_px), (640, 480));
    let AnyLens::OpenCv(o) = &file.camera.lens else {
        panic!()
    };
    assert_eq!(
        (o.fx, o.fy, o.cx, o.cy),
        (657.46697810243404, 657.46697810243404, 319.5, 239.5)
    );
    assert_eq!(
        o.dist,
        vec![
            -4.1802327018241026e-01,
            5.0715243805833121e-01,
            0.0,
            0.0,
            -5.7843596847939704e-01
        ]
    );
}

#[test]
fn mrcal_files_read_as_mrcal_reads_them() {
    let reference = json("mrcal/mrcal_reference.json");
    let fig = &reference["figueroa_opencv8"];
    let check = |rel: &str, m: &serde_json::Value, rt_key: &str| {
        let file = read_camera(&data(rel), &ReadOptions::default())
            .unwrap_or_else(|e| panic!("{rel}: {e}"));
        let intr: Vec<f64> = m["intrinsics"].as_array().unwrap().iter().map(f).collect();
        let (fx, fy, cx, cy, d) = opencv_parts(&file.camera.lens);
        let mut got = vec![fx, fy, cx, cy];
        got.extend(&d[..intr.len() - 4]);
        assert_eq!(got, intr, "{rel}");
        if intr.len() == 4 {
            assert!(matches!(file.camera.lens, AnyLens::Pinhole(_)), "{rel}");
        } else {
            let AnyLens::OpenCv(o) = &file.camera.lens else {
                panic!()
            };
            assert_eq!(o.dist.len(), intr.len() - 4, "{rel}");
        }
        let size = &m["imagersize"];
        assert_eq!(
            (file.camera.width_px, file.camera.height_px),
            (
                size[0].as_u64().unwrap() as u32,
                size[1].as_u64().unwrap() as u32
            )
        );
        let rt: Vec<f64> = m[rt_key].as_array().unwrap().iter().map(f).collect();
        assert_eq!(file.cam_from_ref_rt.unwrap().to_vec(), rt, "{rel}");
    };
    check("mrcal/opencv8-0.cameramodel", fig, "extrinsics_rt_fromref");
    check(
        "mrcal/figueroa-opencv8-0.mrcal22.cameramodel",
        fig,
        "extrinsics_rt_fromref",
    );
    check(
        "mrcal/figueroa-opencv8-0.full.mrcal22.cameramodel",
        fig,
        "extrinsics_rt_fromref",
    );
    for b in reference["built_models"].as_array().unwrap() {
        let name = b["written_file"].as_str().unwrap();
        check(&format!("mrcal/{name}"), b, "written_extrinsics_rt_fromref");
    }
}

// ------------------------------------------------------------------------------------------
// Lossy conversions are refused, naming what would be lost.

fn opencv(dist: Vec<f64>) -> Camera {
    Camera {
        lens: AnyLens::OpenCv(OpenCv {
            fx: 1000.0,
            fy: 1001.0,
            cx: 640.25,
            cy: 479.75,
            dist,
        }),
        width_px: 1280,
        height_px: 960,
    }
}

fn brown() -> Camera {
    Camera {
        lens: AnyLens::BrownFraser(BrownFraser {
            c_mm: 7.5,
            xp_mm: 0.01,
            yp_mm: -0.02,
            k1: 1e-3,
            k2: -1e-5,
            k3: 0.0,
            p1: 1e-5,
            p2: 0.0,
            b1: 1e-4,
            b2: 0.0,
            pixel_pitch_x_mm: 0.0034,
            pixel_pitch_y_mm: 0.0034,
            width_px: 2272,
            height_px: 1704,
        }),
        width_px: 2272,
        height_px: 1704,
    }
}

#[test]
fn lossy_writes_are_refused_unless_allowed() {
    let rational = opencv(vec![0.1, -0.02, 1e-4, 2e-4, 0.003, 0.5, 0.0, 0.0]);
    let allow = WriteOptions { allow_lossy: true };
    // Metashape has k1..k4 radial with K4 an r⁸ term, no rational denominator.
    let err = write_camera(&rational, CameraFormat::Metashape, &WriteOptions::default())
        .unwrap_err()
        .to_string();
    assert!(err.contains("would lose k4 = 0.5"), "{err}");
    let w = write_camera(&rational, CameraFormat::Metashape, &allow).unwrap();
    assert_eq!(w.lost, vec!["k4 = 0.5".to_string()]);
    // COLMAP FULL_OPENCV holds 8 coefficients but no thin prism.
    let prism = opencv(vec![
        0.1, -0.02, 1e-4, 2e-4, 0.003, 0.5, 0.0, 0.0, 1e-3, 0.0, 0.0, -2e-3,
    ]);
    let err = write_camera(&prism, CameraFormat::Colmap, &WriteOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("COLMAP FULL_OPENCV") && err.contains("s1 = 0.001, s4 = -0.002"),
        "{err}"
    );
    // mrcal has no tilt model.
    let mut tilt = vec![0.0; 14];
    tilt[12] = 0.01;
    let err = write_camera(&opencv(tilt), CameraFormat::Mrcal, &WriteOptions::default())
        .unwrap_err()
        .to_string();
    assert!(err.contains("tau_x = 0.01"), "{err}");
    // Zero terms are not lost: OpenCV 8 with k3..k6 = 0 fits COLMAP OPENCV's slot count.
    let w = write_camera(
        &opencv(vec![0.1, -0.02, 1e-4, 2e-4, 0.0]),
        CameraFormat::Colmap,
        &WriteOptions::default(),
    )
    .unwrap();
    assert!(w.text.contains(" OPENCV 1280 960 "), "{}", w.text);
    // Brown–Fraser has no home but JSON.
    for format in [
        CameraFormat::Colmap,
        CameraFormat::Metashape,
        CameraFormat::Mrcal,
        CameraFormat::OpenCvYaml,
        CameraFormat::OpenCvXml,
    ] {
        let err = write_camera(&brown(), format, &allow).unwrap_err();
        assert!(
            matches!(err, CameraFileError::Unrepresentable { .. }),
            "{format}: {err}"
        );
    }
}

// ------------------------------------------------------------------------------------------
// Errors name the file, line, column or key.

#[test]
fn errors_name_file_line_and_key() {
    let yaml = std::fs::read_to_string(data(
        "format_references/opencv_tutorial_out_camera_data.yml",
    ))
    .unwrap();
    // Truncated inside the first matrix's data list.
    let cut = &yaml[..yaml.find("6.5746697810243404e+002, 0.").unwrap() + 10];
    let e = read_camera_str(cut, CameraFormat::OpenCvYaml, &ReadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("<string>:16:"), "{e}");
    assert!(e.contains("expected `,` or `]`, found end of file"), "{e}");
    // A wrong count of numbers names the key and the line.
    let bad = yaml.replacen("cols: 3", "cols: 4", 1);
    let e = read_camera_str(&bad, CameraFormat::OpenCvYaml, &ReadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains(
            ":16: key `Camera_Matrix.data`: expected rows × cols = 3 × 4 numbers, found 9 numbers"
        ),
        "{e}"
    );
    // A camera matrix with skew is refused unless lossy reading is allowed.
    let skewed = yaml.replacen(
        "6.5746697810243404e+002, 0., 3.1950000000000000e+002",
        "6.5746697810243404e+002, 2.5, 3.1950000000000000e+002",
        1,
    );
    let e = read_camera_str(&skewed, CameraFormat::OpenCvYaml, &ReadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("would lose skew K[0][1] = 2.5"), "{e}");
    assert_eq!(
        read_camera_str(&skewed, CameraFormat::OpenCvYaml, &lossy())
            .unwrap()
            .lost,
        vec!["skew K[0][1] = 2.5".to_string()]
    );
    // Missing key.
    let e = read_camera_str(
        "%YAML:1.0\nimage_width: 4\n",
        CameraFormat::OpenCvYaml,
        &ReadOptions::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("missing key `camera_matrix`"), "{e}");
    // mrcal: an unterminated list, with the line of the end of file.
    let m = std::fs::read_to_string(data("mrcal/built-opencv4.mrcal22.cameramodel")).unwrap();
    let cut = &m[..m.find("-0.2893").unwrap()];
    let e = read_camera_str(cut, CameraFormat::Mrcal, &ReadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("<string>:6:"), "{e}");
    let e = read_camera_str(
        &m.replace("'LENSMODEL_OPENCV4'", "'LENSMODEL_CAHVOR'"),
        CameraFormat::Mrcal,
        &ReadOptions::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("unsupported lens model `LENSMODEL_CAHVOR`"),
        "{e}"
    );
    // COLMAP: the column of the bad token.
    let e = read_camera_str(
        "1 PINHOLE 640 480 500 x 320 240\n",
        CameraFormat::Colmap,
        &ReadOptions::default(),
    )
    .unwrap_err()
    .to_string();
    assert_eq!(e, "<string>:1:23: expected a finite number, found `x`");
    let e = read_camera_str(
        "# c\n1 PINHOLE 640 480 500 500 320\n",
        CameraFormat::Colmap,
        &ReadOptions::default(),
    )
    .unwrap_err()
    .to_string();
    assert_eq!(
        e,
        "<string>:2:30: expected 4 parameters for PINHOLE, found end of line"
    );
    // Metashape: a non-number names the element and line.
    let x = std::fs::read_to_string(data("format_references/metashape_calibration.xml")).unwrap();
    let e = read_camera_str(
        &x.replace("<k2>0.29", "<k2>x0.29"),
        CameraFormat::Metashape,
        &lossy(),
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains(":12: key `<k2>`: expected a finite number"),
        "{e}"
    );
    let e = read_camera_str(&x[..200], CameraFormat::Metashape, &lossy()).unwrap_err();
    assert!(matches!(e, CameraFileError::Syntax { .. }), "{e}");
    // A file path is named.
    let e = read_camera(
        &data("format_references/README.md"),
        &ReadOptions::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("README.md"), "{e}");
}

#[test]
fn format_detection() {
    for (rel, want) in [
        (
            "format_references/opencv_tutorial_out_camera_data.yml",
            CameraFormat::OpenCvYaml,
        ),
        (
            "format_references/metashape_calibration.xml",
            CameraFormat::Metashape,
        ),
        ("format_references/colmap_cameras.txt", CameraFormat::Colmap),
        ("mrcal/opencv8-0.cameramodel", CameraFormat::Mrcal),
    ] {
        let text = std::fs::read_to_string(data(rel)).unwrap();
        assert_eq!(CameraFormat::detect(None, &text), Some(want), "{rel}");
    }
    let xml = write_camera(
        &opencv(vec![0.0; 5]),
        CameraFormat::OpenCvXml,
        &WriteOptions::default(),
    )
    .unwrap();
    assert_eq!(
        CameraFormat::detect(None, &xml.text),
        Some(CameraFormat::OpenCvXml)
    );
    let j = write_camera(&brown(), CameraFormat::Json, &WriteOptions::default()).unwrap();
    assert_eq!(
        CameraFormat::detect(None, &j.text),
        Some(CameraFormat::Json)
    );
}

#[test]
fn ros_camera_info_yaml() {
    let text = "image_width: 752\nimage_height: 480\ncamera_name: cam0\ncamera_matrix:\n  rows: 3\n  cols: 3\n  data: [461.6, 0, 363.0, 0, 460.3, 248.1, 0, 0, 1]\ndistortion_model: equidistant\ndistortion_coefficients:\n  rows: 1\n  cols: 4\n  data: [-0.01, 0.02, -0.003, 0.0004]\nrectification_matrix:\n  rows: 3\n  cols: 3\n  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]\n";
    let c = read_camera_str(text, CameraFormat::OpenCvYaml, &ReadOptions::default()).unwrap();
    assert_eq!(
        c.camera.lens,
        AnyLens::KannalaBrandt(KannalaBrandt {
            fx: 461.6,
            fy: 460.3,
            cx: 363.0,
            cy: 248.1,
            k: [-0.01, 0.02, -0.003, 0.0004]
        })
    );
    let plumb = text.replace("equidistant", "plumb_bob").replace(
        "cols: 4\n  data: [-0.01, 0.02, -0.003, 0.0004]",
        "cols: 5\n  data: [-0.01, 0.02, -0.003, 0.0004, 0.0]",
    );
    let c = read_camera_str(&plumb, CameraFormat::OpenCvYaml, &ReadOptions::default()).unwrap();
    assert!(matches!(&c.camera.lens, AnyLens::OpenCv(o) if o.dist.len() == 5));
    let e = read_camera_str(
        &text.replace("equidistant", "double_sphere"),
        CameraFormat::OpenCvYaml,
        &ReadOptions::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("unsupported lens model `double_sphere`"), "{e}");
}

// ------------------------------------------------------------------------------------------
// Round trips: write → read gives the same camera, for every format and model it holds.

fn arb_focal() -> impl Strategy<Value = (f64, f64)> {
    (50.0..20000.0f64, 0.8..1.25f64).prop_map(|(f, r)| (f, f * r))
}

fn arb_camera() -> impl Strategy<Value = Camera> {
    let size = (1u32..20000, 1u32..20000);
    let pinhole = (arb_focal(), -100.0..5000.0f64, -100.0..5000.0f64)
        .prop_map(|((fx, fy), cx, cy)| AnyLens::Pinhole(Pinhole { fx, fy, cx, cy }));
    let ocv = (
        arb_focal(),
        -100.0..5000.0f64,
        -100.0..5000.0f64,
        prop::sample::select(vec![4usize, 5, 8, 12, 14]),
        prop::collection::vec(-1.0..1.0f64, 14),
    )
        .prop_map(|((fx, fy), cx, cy, n, d)| {
            AnyLens::OpenCv(OpenCv {
                fx,
                fy,
                cx,
                cy,
                dist: d[..n].to_vec(),
            })
        });
    let kb = (
        arb_focal(),
        -100.0..5000.0f64,
        -100.0..5000.0f64,
        prop::array::uniform4(-0.5..0.5f64),
    )
        .prop_map(|((fx, fy), cx, cy, k)| {
            AnyLens::KannalaBrandt(KannalaBrandt { fx, fy, cx, cy, k })
        });
    (prop_oneof![pinhole, ocv, kb], size).prop_map(|(lens, (w, h))| Camera {
        lens,
        width_px: w,
        height_px: h,
    })
}

/// Whether a format holds a camera without loss, and with which tolerance it comes back
/// (formats that shift the pixel origin or split fx into f + B1 round in the last bit).
fn holds(format: CameraFormat, cam: &Camera) -> Option<f64> {
    let dist = match &cam.lens {
        AnyLens::Pinhole(_) => &[][..],
        AnyLens::OpenCv(o) => &o.dist[..],
        AnyLens::KannalaBrandt(_) => {
            return match format {
                CameraFormat::OpenCvYaml | CameraFormat::OpenCvXml | CameraFormat::Json => {
                    Some(0.0)
                }
                CameraFormat::Colmap | CameraFormat::Metashape => Some(1e-10),
                _ => None,
            }
        }
        AnyLens::BrownFraser(_) => return (format == CameraFormat::Json).then_some(0.0),
    };
    let max = match format {
        CameraFormat::Mrcal => 12,
        CameraFormat::Metashape => 5,
        CameraFormat::Colmap => 8,
        _ => 14,
    };
    if dist.iter().skip(max).any(|v| *v != 0.0) {
        return None;
    }
    Some(match format {
        CameraFormat::Metashape | CameraFormat::Colmap => 1e-10,
        _ => 0.0,
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn round_trip_every_format(cam in arb_camera(), rt in prop::array::uniform6(-3.0..3.0f64), id in 1u32..1000) {
        for format in CameraFormat::ALL {
            let file = CameraFile { camera: cam.clone(), cam_from_ref_rt: Some(rt), id: Some(id), lost: vec![] };
            let written = write_camera_file(&file, format, &WriteOptions::default());
            match holds(format, &cam) {
                None => prop_assert!(written.is_err(), "{format} should refuse {cam:?}"),
                Some(tol) => {
                    let written = written.map_err(|e| TestCaseError::fail(format!("{format}: {e}")))?;
                    prop_assert!(written.lost.is_empty());
                    let back = read_camera_str(&written.text, format, &ReadOptions::default())
                        .map_err(|e| TestCaseError::fail(format!("{format}: {e}\n{}", written.text)))?;
                    prop_assert_eq!(CameraFormat::detect(None, &written.text), Some(format));
                    if tol == 0.0 && !matches!(format, CameraFormat::Metashape | CameraFormat::Colmap) {
                        // Exact formats keep the model and coefficient count too (mrcal
                        // turns OpenCV 14 with zero tilt into OPENCV12).
                        if !(format == CameraFormat::Mrcal && matches!(&cam.lens, AnyLens::OpenCv(o) if o.dist.len() == 14)) {
                            prop_assert_eq!(&back.camera, &cam, "{}", format);
                        }
                    }
                    prop_assert!(equivalent(&back.camera, &cam, tol), "{format}: {:?} vs {:?}", back.camera, cam);
                    if format == CameraFormat::Mrcal {
                        prop_assert_eq!(back.cam_from_ref_rt, Some(rt));
                    }
                    if format == CameraFormat::Colmap {
                        prop_assert_eq!(back.id, Some(id));
                    }
                }
            }
        }
    }

    #[test]
    fn colmap_many_cameras_round_trip(cams in prop::collection::vec(arb_camera(), 1..6)) {
        let files: Vec<CameraFile> = cams.iter().enumerate().filter(|(_, c)| holds(CameraFormat::Colmap, c).is_some())
            .map(|(i, c)| CameraFile { camera: c.clone(), cam_from_ref_rt: None, id: Some(i as u32 * 7 + 1), lost: vec![] })
            .collect();
        prop_assume!(!files.is_empty());
        let w = boresight::camera::io::write_colmap_cameras(&files, &WriteOptions::default()).unwrap();
        let back = read_cameras_str(&w.text, CameraFormat::Colmap, &ReadOptions::default()).unwrap();
        prop_assert_eq!(back.len(), files.len());
        for (a, b) in back.iter().zip(&files) {
            prop_assert_eq!(a.id, b.id);
            prop_assert!(equivalent(&a.camera, &b.camera, 1e-10));
        }
    }
}

// ------------------------------------------------------------------------------------------
// No panic on any input: random bytes and mutated valid files, for every reader.

fn valid_files() -> Vec<(CameraFormat, String)> {
    let read = |rel: &str| std::fs::read_to_string(data(rel)).unwrap();
    let kb = Camera {
        lens: AnyLens::KannalaBrandt(KannalaBrandt {
            fx: 300.0,
            fy: 301.0,
            cx: 320.0,
            cy: 240.0,
            k: [0.1, -0.01, 0.001, 0.0],
        }),
        width_px: 640,
        height_px: 480,
    };
    let w = |cam: &Camera, format| {
        write_camera(cam, format, &WriteOptions::default())
            .unwrap()
            .text
    };
    let ocv = opencv(vec![0.1, -0.02, 1e-4, 2e-4, 0.003, 0.5, 0.0, 0.0]);
    vec![
        (CameraFormat::OpenCvYaml, read("format_references/opencv_tutorial_out_camera_data.yml")),
        (CameraFormat::OpenCvYaml, w(&kb, CameraFormat::OpenCvYaml)),
        // A ROS camera_info file with block sequences and flow mappings.
        (CameraFormat::OpenCvYaml, "image_width: 752\nimage_height: 480\nlist:\n- a: 1\n  b: [1, {c: 2}]\n- 'x'\ncamera_matrix: {rows: 3, cols: 3, data: [461.6, 0, 363.0, 0, 460.3, 248.1, 0, 0, 1]}\ndistortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [-0.01, 0.02, -0.003, 0.0004, 0]\n".into()),
        (CameraFormat::OpenCvXml, w(&kb, CameraFormat::OpenCvXml)),
        (CameraFormat::OpenCvXml, w(&ocv, CameraFormat::OpenCvXml)),
        // As cv2.FileStorage 4.6 writes it.
        (CameraFormat::OpenCvXml, "<?xml version=\"1.0\"?>\n<opencv_storage>\n<image_width>640</image_width>\n<image_height>480</image_height>\n<camera_matrix type_id=\"opencv-matrix\">\n  <rows>3</rows>\n  <cols>3</cols>\n  <dt>d</dt>\n  <data>\n    500. 0. 320. 0. 501. 240. 0. 0. 1.</data></camera_matrix>\n</opencv_storage>\n".into()),
        (CameraFormat::Mrcal, read("mrcal/figueroa-opencv8-0.mrcal22.cameramodel")),
        (CameraFormat::Mrcal, read("mrcal/built-opencv4.mrcal22.cameramodel")),
        (CameraFormat::Mrcal, read("mrcal/figueroa-opencv8-0.full.mrcal22.cameramodel")),
        (CameraFormat::Metashape, read("format_references/metashape_calibration.xml")),
        (CameraFormat::Metashape, w(&kb, CameraFormat::Metashape)),
        (CameraFormat::Colmap, read("format_references/colmap_cameras.txt")),
        (CameraFormat::Colmap, w(&kb, CameraFormat::Colmap)),
        (CameraFormat::Json, w(&brown(), CameraFormat::Json)),
        (CameraFormat::Json, w(&ocv, CameraFormat::Json)),
    ]
}

fn any_reader(bytes: &[u8]) {
    for format in CameraFormat::ALL {
        let opts = ReadOptions {
            allow_lossy: true,
            camera_id: None,
        };
        let _ = read_cameras_bytes(bytes, Some(format), &opts);
    }
    let _ = read_cameras_bytes(bytes, None, &ReadOptions::default());
}

#[test]
fn valid_fuzz_seeds_parse() {
    for (format, text) in valid_files() {
        read_cameras_str(&text, format, &lossy()).unwrap_or_else(|e| panic!("{format}: {e}"));
    }
}

/// Truncates, flips bytes of, and deletes a line from a valid file of `format`, and reads
/// each result with the format's reader and with detection. Only "no panic" is checked
/// (and that the result of an untouched file is unchanged, in `valid_fuzz_seeds_parse`).
fn mutate_and_read(
    format: CameraFormat,
    which: usize,
    cut: prop::sample::Index,
    flips: &[(prop::sample::Index, u8)],
    del: prop::sample::Index,
) {
    let files: Vec<String> = valid_files()
        .into_iter()
        .filter(|(f, _)| *f == format)
        .map(|(_, t)| t)
        .collect();
    let text = &files[which % files.len()];
    let bytes = text.as_bytes();
    let _ = read_cameras_bytes(&bytes[..cut.index(bytes.len() + 1)], Some(format), &lossy());
    let mut b = bytes.to_vec();
    for (i, v) in flips {
        let k = i.index(b.len());
        b[k] = *v;
    }
    let _ = read_cameras_bytes(&b, Some(format), &lossy());
    let _ = read_cameras_bytes(&b, None, &lossy());
    let lines: Vec<&str> = text.split_inclusive('\n').collect();
    let k = del.index(lines.len());
    let d: String = lines
        .iter()
        .enumerate()
        .filter(|(i, _)| *i != k)
        .map(|(_, l)| *l)
        .collect();
    let _ = read_cameras_bytes(d.as_bytes(), Some(format), &lossy());
}

macro_rules! fuzz_mutated {
    ($($name:ident => $format:expr),* $(,)?) => {
        proptest! {
            #![proptest_config(ProptestConfig::with_cases(200))]
            $(
                #[test]
                fn $name(which in 0usize..8, cut in any::<prop::sample::Index>(),
                         flips in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..4),
                         del in any::<prop::sample::Index>()) {
                    mutate_and_read($format, which, cut, &flips, del);
                }
            )*
        }
    };
}

fuzz_mutated! {
    fuzz_mutated_opencv_yaml => CameraFormat::OpenCvYaml,
    fuzz_mutated_opencv_xml => CameraFormat::OpenCvXml,
    fuzz_mutated_mrcal => CameraFormat::Mrcal,
    fuzz_mutated_metashape => CameraFormat::Metashape,
    fuzz_mutated_colmap => CameraFormat::Colmap,
    fuzz_mutated_json => CameraFormat::Json,
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn fuzz_random_bytes(bytes in prop::collection::vec(any::<u8>(), 0..400)) {
        any_reader(&bytes);
    }

    #[test]
    fn fuzz_random_text_from_format_alphabet(s in "[-0-9a-z_ :,.\\[\\]{}<>/!#'\"\n ]{0,300}") {
        any_reader(s.as_bytes());
    }
}

#[test]
fn deep_nesting_is_an_error_not_a_crash() {
    let deep = "[".repeat(100_000);
    for format in [CameraFormat::Mrcal, CameraFormat::OpenCvYaml] {
        let text = if format == CameraFormat::Mrcal {
            deep.clone()
        } else {
            format!("a: {deep}")
        };
        let e = read_cameras_str(&text, format, &ReadOptions::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("levels of nesting"), "{e}");
    }
    let indented: String = (0..10_000)
        .map(|i| format!("{}k{i}:\n", " ".repeat(i)))
        .collect();
    let e = read_cameras_str(&indented, CameraFormat::OpenCvYaml, &ReadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("levels of nesting"), "{e}");
}

// ------------------------------------------------------------------------------------------
// Pixels of the reference points: reader conventions + the lens models (camera-models).

fn project(cam: &Camera, p: &serde_json::Value) -> (f64, f64) {
    use boresight::camera::LensModel;
    let v = nalgebra::Vector3::new(f(&p[0]), f(&p[1]), f(&p[2]));
    let q = cam.lens.project(&v).expect("projectable");
    (q.x, q.y)
}

#[test]
fn metashape_reference_pixels() {
    let exp = json("format_references/metashape_expected.json");
    let file = read_camera(
        &data("format_references/metashape_calibration.xml"),
        &lossy(),
    )
    .unwrap();
    let AnyLens::OpenCv(o) = &file.camera.lens else {
        panic!()
    };
    // The expected pixels include B2 (OpenCV's K[0][1] skew), which boresight's OpenCV model
    // drops on reading: add skew · y_distorted, y_distorted = (v − cy) / fy, back here.
    let skew = f(&exp["opencv_equivalent"]["skew"]);
    let mut worst: f64 = 0.0;
    let mut skew_effect: f64 = 0.0;
    for (p, q) in exp["points_cam"]
        .as_array()
        .unwrap()
        .iter()
        .zip(exp["pixels_opencv_convention"].as_array().unwrap())
    {
        let (u, v) = project(&file.camera, p);
        let u = u + skew * (v - o.cy) / o.fy;
        worst = worst.max((u - f(&q[0])).abs()).max((v - f(&q[1])).abs());
        skew_effect = skew_effect.max((skew * (v - o.cy) / o.fy).abs());
    }
    assert!(worst <= 1e-9, "worst pixel error {worst}");
    assert!(skew_effect > 0.1, "the reference exercises the skew term");
}

#[test]
fn colmap_reference_pixels() {
    let exp = json("format_references/colmap_expected.json");
    let cams = read_cameras(
        &data("format_references/colmap_cameras.txt"),
        &ReadOptions::default(),
    )
    .unwrap();
    for c in &cams {
        let id = c.id.unwrap().to_string();
        for (p, q) in exp["points_cam"].as_array().unwrap().iter().zip(
            exp["pixels_opencv_convention"][id.as_str()]
                .as_array()
                .unwrap(),
        ) {
            let (u, v) = project(&c.camera, p);
            assert!(
                (u - f(&q[0])).abs() <= 1e-9 && (v - f(&q[1])).abs() <= 1e-9,
                "camera {id}: ({u}, {v}) vs {q}"
            );
        }
    }
}

#[test]
fn mrcal_models_project_as_mrcal() {
    let reference = json("mrcal/mrcal_reference.json");
    let mut cases = vec![(
        "mrcal/figueroa-opencv8-0.full.mrcal22.cameramodel".to_string(),
        &reference["figueroa_opencv8"],
    )];
    for b in reference["built_models"].as_array().unwrap() {
        cases.push((format!("mrcal/{}", b["written_file"].as_str().unwrap()), b));
    }
    for (rel, m) in cases {
        let cam = read_camera(&data(&rel), &ReadOptions::default())
            .unwrap()
            .camera;
        let pr = &m["project"];
        let mut worst: f64 = 0.0;
        for (p, q) in pr["points"]
            .as_array()
            .unwrap()
            .iter()
            .zip(pr["q"].as_array().unwrap())
        {
            let (u, v) = project(&cam, p);
            worst = worst.max((u - f(&q[0])).abs()).max((v - f(&q[1])).abs());
        }
        assert!(
            worst <= 1e-9,
            "{rel}: worst {worst} px against mrcal.project"
        );
    }
}

// ------------------------------------------------------------------------------------------
// The command line, end to end.

fn bin() -> std::process::Command {
    std::process::Command::new(env!("CARGO_BIN_EXE_boresight"))
}

fn run_with_stdin(args: &[&str], stdin: &str) -> std::process::Output {
    use std::io::Write;
    let mut child = bin()
        .args(args)
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("run boresight");
    child
        .stdin
        .take()
        .unwrap()
        .write_all(stdin.as_bytes())
        .unwrap();
    child.wait_with_output().unwrap()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn cli_show_text_and_json() {
    let path = data("mrcal/built-pinhole.mrcal22.cameramodel");
    let out = bin().args(["camera", "show", s(&path)]).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        text.contains("model:  pinhole") && text.contains("image:  1280 x 720 px"),
        "{text}"
    );
    assert!(text.contains("field of view: horizontal"), "{text}");
    let out = bin()
        .args(["camera", "show", s(&path), "--json"])
        .output()
        .unwrap();
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(j["width_px"], 1280);
    let names: Vec<&str> = j["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["fx", "fy", "cx", "cy"]);
    assert_eq!(j["parameters"][0]["unit"], "px");
    // Pinhole with cx = 639.5 in a 1280-wide image: the outer edges −0.5 and 1279.5 are
    // 640 px either side, so the horizontal field of view is 2·atan(640 / fx).
    let h = 2.0 * (640.0f64 / 1200.5).atan().to_degrees();
    let v = 2.0 * (360.0f64 / 1210.25).atan().to_degrees();
    assert!(
        (f(&j["fov_deg"]["horizontal"]) - h).abs() < 1e-9,
        "{}",
        j["fov_deg"]
    );
    assert!(
        (f(&j["fov_deg"]["vertical"]) - v).abs() < 1e-9,
        "{}",
        j["fov_deg"]
    );
    assert!(j["monotonic_radius"].is_null());
    // A Metashape file with skew needs --allow-lossy, and says what it dropped.
    let ms = data("format_references/metashape_calibration.xml");
    let out = bin().args(["camera", "show", s(&ms)]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("B2 (skew)") && err.contains("--allow-lossy"),
        "{err}"
    );
    let out = bin()
        .args(["camera", "show", s(&ms), "--allow-lossy"])
        .output()
        .unwrap();
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("dropped B2 (skew)"));
    // COLMAP with several cameras needs --id.
    let colmap = data("format_references/colmap_cameras.txt");
    let out = bin().args(["camera", "show", s(&colmap)]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--id"));
    let out = bin()
        .args(["camera", "show", s(&colmap), "--id", "3", "--json"])
        .output()
        .unwrap();
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(j["model"], "opencv4");
    assert_eq!(j["id"], 3);
}

#[test]
fn cli_convert_round_trip_force_and_lossy() {
    let dir = tempfile::tempdir().unwrap();
    let src = data("mrcal/opencv8-0.cameramodel");
    let yml = dir.path().join("cam.yml");
    let out = bin()
        .args(["camera", "convert", s(&src), s(&yml)])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let a = read_camera(&src, &ReadOptions::default()).unwrap().camera;
    let b = read_camera(&yml, &ReadOptions::default()).unwrap().camera;
    assert_eq!(a, b);
    // No overwrite without --force; the file is untouched.
    let before = std::fs::read(&yml).unwrap();
    let pin = data("mrcal/built-pinhole.mrcal22.cameramodel");
    let out = bin()
        .args(["camera", "convert", s(&pin), s(&yml)])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--force"));
    assert_eq!(std::fs::read(&yml).unwrap(), before);
    let out = bin()
        .args(["camera", "convert", s(&pin), s(&yml), "--force"])
        .output()
        .unwrap();
    assert!(out.status.success());
    assert!(matches!(
        read_camera(&yml, &ReadOptions::default())
            .unwrap()
            .camera
            .lens,
        AnyLens::Pinhole(_)
    ));
    // OpenCV 8 → Metashape drops the rational terms: refused, then allowed.
    let xml = dir.path().join("calib.xml");
    let out = bin()
        .args(["camera", "convert", s(&src), s(&xml), "--to", "metashape"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("k4 = 0.7666912469") && err.contains("k6 = 0.001407513313"),
        "{err}"
    );
    assert!(!xml.exists());
    let out = bin()
        .args([
            "camera",
            "convert",
            s(&src),
            s(&xml),
            "--to",
            "metashape",
            "--allow-lossy",
        ])
        .output()
        .unwrap();
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("dropped k4"));
    assert_eq!(
        CameraFormat::detect(Some(&xml), &std::fs::read_to_string(&xml).unwrap()),
        Some(CameraFormat::Metashape)
    );
    // COLMAP output keeps every coefficient (FULL_OPENCV) and shifts the pixel origin.
    let txt = dir.path().join("cameras.txt");
    let out = bin()
        .args(["camera", "convert", s(&src), s(&txt)])
        .output()
        .unwrap();
    assert!(out.status.success());
    let text = std::fs::read_to_string(&txt).unwrap();
    assert!(
        text.contains("1 FULL_OPENCV 6016 4016 2073.872915 2077.452267 3005.186823 1997.877253 "),
        "{text}"
    );
    // Unknown output extension.
    let out = bin()
        .args(["camera", "convert", s(&src), s(&dir.path().join("x.bin"))])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--to"));
}

#[test]
fn cli_project_and_unproject() {
    let exp = json("format_references/colmap_expected.json");
    let colmap = data("format_references/colmap_cameras.txt");
    let mut input = String::from("# points\n");
    for p in exp["points_cam"].as_array().unwrap() {
        input.push_str(&format!("{} {} {}\n", p[0], p[1], p[2]));
    }
    input.push('\n');
    let out = run_with_stdin(&["camera", "project", s(&colmap), "--id", "4"], &input);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(
        lines.len(),
        input.lines().count(),
        "one output line per input line"
    );
    assert_eq!(lines[0], "# points");
    assert_eq!(lines[6], "");
    let pix = exp["pixels_opencv_convention"]["4"].as_array().unwrap();
    for (line, q) in lines[1..6].iter().zip(pix) {
        let uv: Vec<f64> = line
            .split_whitespace()
            .map(|t| t.parse().unwrap())
            .collect();
        assert!(
            (uv[0] - f(&q[0])).abs() <= 1e-9 && (uv[1] - f(&q[1])).abs() <= 1e-9,
            "{line} vs {q}"
        );
    }
    // Unproject the printed pixels: the rays are the points divided by z.
    let out = run_with_stdin(
        &["camera", "unproject", s(&colmap), "--id", "4", "--exp"],
        &lines[1..6].join("\n"),
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    for (line, p) in text.lines().zip(exp["points_cam"].as_array().unwrap()) {
        let r: Vec<f64> = line
            .split_whitespace()
            .map(|t| t.parse().unwrap())
            .collect();
        assert_eq!(r[2], 1.0);
        assert!(
            (r[0] - f(&p[0]) / f(&p[2])).abs() < 1e-9 && (r[1] - f(&p[1]) / f(&p[2])).abs() < 1e-9,
            "{line}"
        );
        assert!(line.contains('e'), "--exp prints {{:.17e}}: {line}");
    }
    // A bad line names its number.
    let out = run_with_stdin(
        &["camera", "project", s(&colmap), "--id", "4"],
        "0 0 1\n1 2\n",
    );
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("<stdin>:2: expected a point `x y z` (3 numbers), found 2 fields"),
        "{err}"
    );
    let out = run_with_stdin(&["camera", "unproject", s(&colmap), "--id", "4"], "1 x\n");
    assert!(String::from_utf8_lossy(&out.stderr)
        .contains("<stdin>:1: expected a pixel `u v`, found `x`"));
    // Help has examples.
    for sub in ["show", "convert", "project", "unproject"] {
        let out = bin().args(["camera", sub, "--help"]).output().unwrap();
        assert!(
            String::from_utf8_lossy(&out.stdout).contains("Examples:"),
            "{sub}"
        );
    }
}

/// Metashape's formulas (manual, Appendix C), written out independently of the reader: frame
/// and fisheye, pixel origin at the top-left corner, returned in OpenCV's convention.
#[allow(clippy::too_many_arguments)]
fn metashape_pixel(
    p: [f64; 3],
    w: f64,
    h: f64,
    f_: f64,
    cx: f64,
    cy: f64,
    b1: f64,
    k: [f64; 4],
    p1: f64,
    p2: f64,
    fisheye: bool,
) -> (f64, f64) {
    let (mut x, mut y) = (p[0] / p[2], p[1] / p[2]);
    if fisheye {
        let r0 = (x * x + y * y).sqrt();
        if r0 > 0.0 {
            x *= r0.atan() / r0;
            y *= r0.atan() / r0;
        }
    }
    let r2 = x * x + y * y;
    let rad = 1.0 + k[0] * r2 + k[1] * r2 * r2 + k[2] * r2.powi(3) + k[3] * r2.powi(4);
    let xd = x * rad + p1 * (r2 + 2.0 * x * x) + 2.0 * p2 * x * y;
    let yd = y * rad + p2 * (r2 + 2.0 * y * y) + 2.0 * p1 * x * y;
    (
        w * 0.5 + cx + xd * (f_ + b1) - 0.5,
        h * 0.5 + cy + yd * f_ - 0.5,
    )
}

#[test]
fn metashape_fisheye_and_old_photoscan() {
    use boresight::camera::LensModel;
    let pts = [
        [0.0, 0.0, 1.0],
        [0.31, -0.22, 1.0],
        [-0.9, 0.7, 0.6],
        [1.5, 0.4, 0.5],
        [-0.12, -0.41, 2.0],
    ];
    let fish = "<?xml version=\"1.0\"?>\n<calibration>\n <projection>fisheye</projection>\n <width>2048</width>\n <height>1536</height>\n <f>700.25</f>\n <cx>3.5</cx>\n <cy>-2.25</cy>\n <b1>0.75</b1>\n <k1>0.05</k1>\n <k2>-0.01</k2>\n <k3>0.002</k3>\n <k4>-0.0003</k4>\n</calibration>\n";
    let cam = read_camera_str(fish, CameraFormat::Metashape, &ReadOptions::default())
        .unwrap()
        .camera;
    assert!(matches!(cam.lens, AnyLens::KannalaBrandt(_)), "{cam:?}");
    for p in pts {
        let q = cam
            .lens
            .project(&nalgebra::Vector3::new(p[0], p[1], p[2]))
            .unwrap();
        let e = metashape_pixel(
            p,
            2048.0,
            1536.0,
            700.25,
            3.5,
            -2.25,
            0.75,
            [0.05, -0.01, 0.002, -0.0003],
            0.0,
            0.0,
            true,
        );
        assert!(
            (q.x - e.0).abs() < 1e-9 && (q.y - e.1).abs() < 1e-9,
            "{p:?}: {q} vs {e:?}"
        );
    }
    // Tangential terms have no place in Kannala–Brandt.
    let e = read_camera_str(
        &fish.replace("<k4>", "<p1>0.001</p1>\n <k4>"),
        CameraFormat::Metashape,
        &ReadOptions::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("P1 = 0.001"), "{e}");
    // Old PhotoScan / Agisoft Lens: absolute fx, fy, cx, cy; P1, P2 in OpenCV's order.
    let old = "<?xml version=\"1.0\"?>\n<calibration>\n <projection>frame</projection>\n <width>1920</width>\n <height>1080</height>\n <fx>1431.4</fx>\n <fy>1430.15</fy>\n <cx>935.87</cx>\n <cy>557.55</cy>\n <skew>0</skew>\n <k1>-0.11</k1>\n <k2>0.29</k2>\n <k3>-0.015</k3>\n <p1>0.00033</p1>\n <p2>0.0018</p2>\n</calibration>\n";
    let cam = read_camera_str(old, CameraFormat::Metashape, &ReadOptions::default())
        .unwrap()
        .camera;
    for p in pts {
        let q = cam
            .lens
            .project(&nalgebra::Vector3::new(p[0], p[1], p[2]))
            .unwrap();
        // Agisoft Lens: x' = x·radial + P2(r² + 2x²) + 2·P1·x·y, u = cx + x'·fx (corner origin),
        // i.e. the Metashape formula with P1 and P2 exchanged.
        let e = metashape_pixel(
            p,
            0.0,
            0.0,
            1430.15,
            935.87,
            557.55,
            1431.4 - 1430.15,
            [-0.11, 0.29, -0.015, 0.0],
            0.0018,
            0.00033,
            false,
        );
        assert!(
            (q.x - e.0).abs() < 1e-9 && (q.y - e.1).abs() < 1e-9,
            "{p:?}: {q} vs {e:?}"
        );
    }
}

/// Live cross-checks with the peers' own readers and writers: OpenCV's `cv::FileStorage`
/// (cv2 4.6) and mrcal 2.2, run with Debian's /usr/bin/python3. Feature `mrcal`.
#[cfg(feature = "mrcal")]
mod live {
    use super::*;

    const PY: &str = r#"
import sys, json
kind, path = sys.argv[1], sys.argv[2]
if kind == 'read-cv':
    import cv2
    fs = cv2.FileStorage(path, cv2.FILE_STORAGE_READ)
    d = fs.getNode('distortion_coefficients')
    m = fs.getNode('distortion_model')
    print(json.dumps({'K': fs.getNode('camera_matrix').mat().ravel().tolist(),
                      'D': [] if d.empty() else d.mat().ravel().tolist(),
                      'w': int(fs.getNode('image_width').real()), 'h': int(fs.getNode('image_height').real()),
                      'model': None if m.empty() else m.string()}))
elif kind == 'write-cv':
    import cv2, numpy as np
    v = json.loads(sys.argv[3])
    fs = cv2.FileStorage(path, cv2.FILE_STORAGE_WRITE)
    fs.write('image_width', v['w']); fs.write('image_height', v['h'])
    fs.write('camera_matrix', np.array(v['K'], dtype=np.float64).reshape(3, 3))
    fs.write('distortion_coefficients', np.array(v['D'], dtype=np.float64).reshape(len(v['D']), 1))
    fs.release()
elif kind == 'read-mrcal':
    import mrcal
    c = mrcal.cameramodel(path)
    lm, intr = c.intrinsics()
    print(json.dumps({'lensmodel': lm, 'intrinsics': intr.tolist(), 'imagersize': [int(x) for x in c.imagersize()],
                      'rt': c.extrinsics_rt_fromref().tolist()}))
"#;

    fn py(args: &[&str]) -> String {
        let out = std::process::Command::new("/usr/bin/python3")
            .arg("-c")
            .arg(PY)
            .args(args)
            .output()
            .expect("run /usr/bin/python3");
        assert!(
            out.status.success(),
            "python: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8(out.stdout).unwrap()
    }

    fn nums(v: &serde_json::Value) -> Vec<f64> {
        v.as_array().unwrap().iter().map(f).collect()
    }

    #[test]
    fn opencv_filestorage_reads_what_we_write() {
        let dir = tempfile::tempdir().unwrap();
        let ocv8 = opencv(vec![
            0.41, 0.027, 4.4e-5, -1.2e-5, 9e-5, 0.77, 0.096, 0.0014,
        ]);
        let kb = Camera {
            lens: AnyLens::KannalaBrandt(KannalaBrandt {
                fx: 300.5,
                fy: 301.25,
                cx: 319.75,
                cy: 240.125,
                k: [0.1, -0.01, 1e-3, -1e-4],
            }),
            width_px: 640,
            height_px: 480,
        };
        for cam in [ocv8, kb] {
            for (format, ext) in [
                (CameraFormat::OpenCvYaml, "yml"),
                (CameraFormat::OpenCvXml, "xml"),
            ] {
                let path = dir.path().join(format!("c.{ext}"));
                std::fs::write(
                    &path,
                    write_camera(&cam, format, &WriteOptions::default())
                        .unwrap()
                        .text,
                )
                .unwrap();
                let j: serde_json::Value =
                    serde_json::from_str(&py(&["read-cv", s(&path)])).unwrap();
                let (fx, fy, cx, cy, d, model) = match &cam.lens {
                    AnyLens::OpenCv(o) => (o.fx, o.fy, o.cx, o.cy, o.dist.clone(), None),
                    AnyLens::KannalaBrandt(k) => {
                        (k.fx, k.fy, k.cx, k.cy, k.k.to_vec(), Some("equidistant"))
                    }
                    _ => unreachable!(),
                };
                assert_eq!(
                    nums(&j["K"]),
                    vec![fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
                    "{format}"
                );
                assert_eq!(nums(&j["D"]), d, "{format}");
                assert_eq!(
                    (j["w"].as_u64(), j["h"].as_u64()),
                    (
                        Some(u64::from(cam.width_px)),
                        Some(u64::from(cam.height_px))
                    )
                );
                assert_eq!(j["model"].as_str(), model, "{format}");
            }
        }
    }

    #[test]
    fn we_read_what_opencv_filestorage_writes() {
        let dir = tempfile::tempdir().unwrap();
        let k = [
            1450.3000000000002,
            0.0,
            962.4,
            0.0,
            1448.7,
            541.9,
            0.0,
            0.0,
            1.0,
        ];
        for d in [
            vec![-0.2893, 0.1071, 0.00061, -0.00042],
            vec![
                0.1, -0.2, 1e-3, 2e-3, 0.03, 0.5, 1e-17, -3.25, 1e-3, 2e-3, 3e-3, 4e-3, 0.01, -0.02,
            ],
        ] {
            for ext in ["yml", "xml", "yaml"] {
                let path = dir.path().join(format!("cv.{ext}"));
                let v = serde_json::json!({"w": 1920, "h": 1080, "K": k, "D": d});
                py(&["write-cv", s(&path), &v.to_string()]);
                let cam = read_camera(&path, &ReadOptions::default())
                    .unwrap_or_else(|e| panic!("{e}"))
                    .camera;
                assert_eq!(
                    cam.lens,
                    AnyLens::OpenCv(OpenCv {
                        fx: k[0],
                        fy: k[4],
                        cx: k[2],
                        cy: k[5],
                        dist: d.clone()
                    }),
                    "{ext}"
                );
                assert_eq!((cam.width_px, cam.height_px), (1920, 1080));
            }
        }
    }

    #[test]
    fn mrcal_reads_what_we_write() {
        let dir = tempfile::tempdir().unwrap();
        let rt = [0.01, -0.02, 0.03, 0.1, 0.2, -0.3];
        let cams = [
            opencv(vec![
                0.41, 0.027, 4.4e-5, -1.2e-5, 9e-5, 0.77, 0.096, 0.0014,
            ]),
            opencv(vec![-0.2893, 0.1071, 0.00061, -0.00042]),
            opencv(vec![-0.2893, 0.1071, 0.00061, -0.00042, 0.012]),
            opencv(vec![
                0.1, -0.2, 1e-3, 2e-3, 0.03, 0.5, 0.0, -3.25, 1e-3, 2e-3, 3e-3, 4e-3,
            ]),
            Camera {
                lens: AnyLens::Pinhole(Pinhole {
                    fx: 1200.5,
                    fy: 1210.25,
                    cx: 639.5,
                    cy: 359.5,
                }),
                width_px: 1280,
                height_px: 720,
            },
        ];
        for cam in cams {
            let path = dir.path().join("m.cameramodel");
            let file = CameraFile {
                camera: cam.clone(),
                cam_from_ref_rt: Some(rt),
                id: None,
                lost: vec![],
            };
            std::fs::write(
                &path,
                write_camera_file(&file, CameraFormat::Mrcal, &WriteOptions::default())
                    .unwrap()
                    .text,
            )
            .unwrap();
            let j: serde_json::Value =
                serde_json::from_str(&py(&["read-mrcal", s(&path)])).unwrap();
            let (fx, fy, cx, cy, d) = opencv_parts(&cam.lens);
            let n = match &cam.lens {
                AnyLens::OpenCv(o) => o.dist.len(),
                _ => 0,
            };
            let mut want = vec![fx, fy, cx, cy];
            want.extend(&d[..n]);
            assert_eq!(nums(&j["intrinsics"]), want);
            let model = if n == 0 {
                "LENSMODEL_PINHOLE".to_string()
            } else {
                format!("LENSMODEL_OPENCV{n}")
            };
            assert_eq!(j["lensmodel"].as_str(), Some(model.as_str()));
            assert_eq!(nums(&j["rt"]), rt.to_vec());
            assert_eq!(
                j["imagersize"],
                serde_json::json!([cam.width_px, cam.height_px])
            );
        }
    }
}

#[test]
fn metashape_project_doc_xml_sensor() {
    use boresight::camera::LensModel;
    let doc = r#"<?xml version="1.0" encoding="UTF-8"?>
<document version="1.5.0">
  <chunk label="Chunk 1" enabled="true">
    <sensors next_id="1">
      <sensor id="0" label="unknown" type="frame">
        <resolution width="6000" height="4000"/>
        <property name="pixel_width" value="0.0039"/>
        <calibration type="frame" class="initial">
          <resolution width="6000" height="4000"/>
          <f>5000</f>
        </calibration>
        <calibration type="frame" class="adjusted">
          <resolution width="6000" height="4000"/>
          <f>5120.5</f>
          <cx>12.25</cx>
          <cy>-8.5</cy>
          <b1>1.5</b1>
          <k1>-0.05</k1>
          <k2>0.1</k2>
          <p1>0.0002</p1>
          <p2>-0.0003</p2>
        </calibration>
        <covariance><params>f cx cy k1 k2 p1 p2</params><coeffs>1 0 0 0 0 0 0</coeffs></covariance>
      </sensor>
    </sensors>
  </chunk>
</document>
"#;
    assert_eq!(
        CameraFormat::detect(None, doc),
        Some(CameraFormat::Metashape)
    );
    let cam = read_camera_str(doc, CameraFormat::Metashape, &ReadOptions::default())
        .unwrap()
        .camera;
    assert_eq!((cam.width_px, cam.height_px), (6000, 4000));
    for p in [[0.0, 0.0, 1.0], [0.31, -0.22, 1.0], [-0.45, 0.27, 1.3]] {
        let q = cam
            .lens
            .project(&nalgebra::Vector3::new(p[0], p[1], p[2]))
            .unwrap();
        let e = metashape_pixel(
            p,
            6000.0,
            4000.0,
            5120.5,
            12.25,
            -8.5,
            1.5,
            [-0.05, 0.1, 0.0, 0.0],
            0.0002,
            -0.0003,
            false,
        );
        assert!(
            (q.x - e.0).abs() < 1e-9 && (q.y - e.1).abs() < 1e-9,
            "{p:?}: {q} vs {e:?}"
        );
    }
}
