//! Camera self-calibration (`boresight::calib`) against peers: OpenCV's `calibrateCamera` on its
//! own chessboard samples, DBAT's camcal self-calibration, and a simulation with known truth.

use boresight::adjust::Loss;
use boresight::adjust::{Jacobians, Residual};
use boresight::calib::residual::{CorrectedReprojection, Reprojection};
use boresight::calib::{
    calibrate, CalibError, CalibrationInput, CalibrationOptions, CalibrationOutput,
    ImageObservations, ModelFamily, ObjectPoint, Observation, PointStatus, ResidualSpace,
};
use boresight::camera::{AnyLens, BrownFraser, LensModel, OpenCv, Pinhole};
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
    (
        super::left_set::left_set_input(1.0),
        super::left_set::left_json("left_calibrate.json"),
    )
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
    assert!(
        (rms_cv - 0.19643).abs() < 1e-5,
        "frozen OpenCV RMS {rms_cv}"
    );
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
    for (name, want) in [
        ("fx", 532.795),
        ("fy", 532.919),
        ("cx", 342.459),
        ("cy", 233.901),
    ] {
        assert!((param(&out, name).0 - want).abs() < 0.02, "{name}");
    }
    let d = reference["dist_coeffs"].as_array().expect("dist");
    for (k, name) in ["k1", "k2", "p1", "p2", "k3"].iter().enumerate() {
        let want = d[k].as_f64().expect("d");
        let (v, _) = param(&out, name);
        println!("{name} {v} vs OpenCV {want}");
        assert!(
            (v - want).abs() < 2e-3 * (1.0 + want.abs()),
            "{name}: {v} vs {want}"
        );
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
            assert!(
                (p.rvec_rad[c] - rv[c].as_f64().expect("r")).abs() < 1e-3,
                "image {i}"
            );
            assert!(
                (p.t[c] - tv[c].as_f64().expect("t")).abs() < 1e-2,
                "image {i}"
            );
        }
    }
    assert!(out.summary.converged(), "{}", out.summary.message);
}

/// Rows of a DBAT CSV file (comments `#` skipped), fields trimmed.
fn dbat_rows(rel: &str) -> Vec<Vec<String>> {
    std::fs::read_to_string(data(&format!("dbat_camcal/{rel}")))
        .expect("dbat file")
        .lines()
        .filter(|l| !l.trim().is_empty() && !l.trim_start().starts_with('#'))
        .map(|l| l.split(',').map(|s| s.trim().to_string()).collect())
        .collect()
}

fn num(s: &str) -> f64 {
    s.trim().parse().unwrap_or_else(|_| panic!("number {s:?}"))
}

/// A field of a DBAT camera XML (`<tag>a,b,c</tag>`).
fn xml_field(rel: &str, tag: &str) -> Vec<f64> {
    let xml = std::fs::read_to_string(data(&format!("dbat_camcal/{rel}"))).expect("xml");
    let doc = roxmltree::Document::parse(&xml).expect("xml");
    let node = doc.descendants().find(|n| n.has_tag_name(tag)).expect(tag);
    node.text()
        .expect(tag)
        .split(',')
        .filter_map(|s| s.trim().parse().ok())
        .collect()
}

/// The `Deviation:` printed after the line containing `key` in DBAT's report.
fn report_deviation(report: &str, key: &str) -> f64 {
    let lines: Vec<&str> = report.lines().collect();
    let i = lines
        .iter()
        .position(|l| l.contains(key))
        .unwrap_or_else(|| panic!("{key} not in report"));
    let dev = lines[i + 1..]
        .iter()
        .find(|l| l.contains("Deviation:"))
        .expect("deviation");
    num(dev.split_whitespace().nth(1).expect("value"))
}

/// DBAT 0.9.2.0's camcal demo: 21 images of the PhotoModeler sheet, 2074 marks (σ 0.1 px), four
/// fixed control points (the datum), 96 unknown points, Brown–Fraser "model 3" with c, xp, yp,
/// K1..K3, P1, P2 and the aspect (our B1) free, skew (B2) fixed, initial camera from DBAT's
/// script (7.5 mm, principal point at the sensor centre, no distortion). DBAT: σ0 0.16148 px,
/// redundancy 3725, c 7.45700 mm, pp (3.61546, 2.61329) mm, and only K2/K3 correlated over 95 %.
fn dbat_input() -> CalibrationInput {
    let init = "camcal_script/c4040z-initial.xml";
    let (focal, sensor, image) = (
        xml_field(init, "focal")[0],
        xml_field(init, "sensor"),
        xml_field(init, "image"),
    );
    let pitch = sensor[0] / image[1]; // `auto,5.43764`: only the height parses; DBAT's pixel = height / rows
    let (w, h) = (image[0] as u32, image[1] as u32);
    let initial = BrownFraser::new(
        [
            focal,
            pitch * f64::from(w) / 2.0,
            pitch * f64::from(h) / 2.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
        ],
        pitch,
        pitch,
        w,
        h,
    )
    .expect("lens");
    let mut object_points: Vec<ObjectPoint> = dbat_rows("camcal_script/reference/camcal-fixed.txt")
        .iter()
        .map(|r| ObjectPoint {
            label: r[0].parse().expect("id"),
            xyz: [num(&r[2]), num(&r[3]), num(&r[4])],
            status: PointStatus::Fixed,
        })
        .collect();
    let mut images: Vec<ImageObservations> = Vec::new();
    for r in dbat_rows("camcal_script/measurements/markpts.txt") {
        let (im, pt): (usize, u64) = (r[0].parse().expect("img"), r[1].parse().expect("pt"));
        while images.len() < im {
            images.push(ImageObservations {
                name: format!("image {}", images.len() + 1),
                observations: Vec::new(),
            });
        }
        images[im - 1].observations.push(Observation {
            label: pt,
            x_px: num(&r[2]),
            y_px: num(&r[3]),
            sigma_px: num(&r[4]),
        });
        if !object_points.iter().any(|p| p.label == pt) {
            object_points.push(ObjectPoint {
                label: pt,
                xyz: [0.0; 3],
                status: PointStatus::Unknown,
            });
        }
    }
    assert_eq!(images.len(), 21);
    assert_eq!(
        images.iter().map(|i| i.observations.len()).sum::<usize>(),
        2074
    );
    CalibrationInput {
        model: ModelFamily::BrownFraser {
            pixel_pitch_x_mm: pitch,
            pixel_pitch_y_mm: pitch,
        },
        width_px: w,
        height_px: h,
        images,
        object_points,
        options: CalibrationOptions {
            fixed_params: vec!["B2".into()],
            initial_lens: Some(AnyLens::BrownFraser(initial)),
            correlation_threshold: 0.95,
            residual_space: ResidualSpace::Corrected,
            ..CalibrationOptions::default()
        },
    }
}

/// The DBAT camcal self-calibration with DBAT's residual space: σ0, IO values, their σ and the
/// correlations over 95 % as in DBAT's report.
#[test]
fn dbat_camcal_self_calibration() {
    let input = dbat_input();
    let out = calibrate(&input).expect("calibrate");
    let report = std::fs::read_to_string(data("dbat_camcal/camcal_script/result/report.txt"))
        .expect("report");
    let sigma0_px: f64 = report
        .lines()
        .find(|l| l.contains("Sigma0 (pixels):"))
        .and_then(|l| l.split(':').nth(1))
        .map(num)
        .expect("sigma0");
    let s0_px = out.sigma0 * 0.1;
    println!(
        "σ0 {s0_px} px vs DBAT {sigma0_px}; redundancy {}; rms {}",
        out.redundancy, out.rms_reprojection_px
    );
    assert_eq!(out.redundancy, 3725, "DBAT's redundancy");
    assert!(
        (s0_px - sigma0_px).abs() < 5e-4,
        "σ0 {s0_px} vs DBAT {sigma0_px}"
    );
    let res = "camcal_script/result/c4040z.xml";
    let (pp, k, p) = (
        xml_field(res, "pp"),
        xml_field(res, "K"),
        xml_field(res, "P"),
    );
    let b1 = 1.0 / xml_field(res, "aspect")[0] - 1.0;
    let checks = [
        ("c", xml_field(res, "cc")[0], "Camera Constant:"),
        ("xp", pp[0], "px - principal point x:"),
        ("yp", pp[1], "py - principal point y:"),
        ("K1", k[0], "K1 - radial distortion 1:"),
        ("K2", k[1], "K2 - radial distortion 2:"),
        ("K3", k[2], "K3 - radial distortion 3:"),
        ("P1", p[0], "P1 - decentering distortion 1:"),
        ("P2", p[1], "P2 - decentering distortion 2:"),
        ("B1", b1, "as - off-unit aspect parameter:"),
    ];
    for (name, want, key) in checks {
        let dev = report_deviation(&report, key);
        let (v, s) = param(&out, name);
        let s = s.expect("σ");
        println!("{name} {v} ± {s} vs DBAT {want} ± {dev}");
        assert!((v - want).abs() < dev, "{name} {v} vs DBAT {want} ± {dev}");
        assert!((s / dev - 1.0).abs() < 0.1, "{name} σ {s} vs DBAT {dev}");
    }
    assert!(param(&out, "B2").1.is_none(), "B2 fixed");
    let io: Vec<_> = out
        .high_correlations
        .iter()
        .filter(|c| !c.a.starts_with("image") && !c.b.starts_with("image"))
        .collect();
    println!("{io:?}");
    assert_eq!(io.len(), 1, "DBAT: only K2/K3 over 95 %: {io:?}");
    let c = io[0];
    assert!(
        (c.a == "K2" && c.b == "K3") || (c.a == "K3" && c.b == "K2"),
        "{c:?}"
    );
    assert!(
        (c.rho + 0.979).abs() < 0.005,
        "ρ(K2, K3) = {} vs DBAT −0.979",
        c.rho
    );
}

/// A small deterministic generator (SplitMix64) with Gaussian samples (Box–Muller).
struct Rng(u64);
impl Rng {
    fn next_f64(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn gauss(&mut self) -> f64 {
        let u = self.next_f64().max(1e-300);
        let v = self.next_f64();
        (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
    }
}

/// cam_from_world looking from `c` at `target` (world z up), rolled by `roll` about the axis.
fn look_at(
    c: Vector3<f64>,
    target: Vector3<f64>,
    roll: f64,
) -> (nalgebra::Matrix3<f64>, Vector3<f64>) {
    let z = (target - c).normalize();
    let x = z.cross(&Vector3::z()).normalize();
    let y = z.cross(&x);
    let r0 = nalgebra::Matrix3::from_rows(&[x.transpose(), y.transpose(), z.transpose()]);
    let rz = rotation_from_angle_axis(&Vector3::new(0.0, 0.0, roll));
    let r = rz * r0;
    (r, -(r * c))
}

/// A cage of 48 non-coplanar fixed points seen by 7 cameras through a known OpenCV5 lens, with
/// Gaussian pixel noise σ = 0.3 px: DLT initialisation, no initial guess.
fn synthetic_cage(seed: u64, truth: &OpenCv) -> (CalibrationInput, f64) {
    let mut rng = Rng(seed);
    let sigma_px = 0.3;
    let mut object_points = Vec::new();
    let mut label = 0;
    for i in 0..4 {
        for j in 0..4 {
            for k in 0..3 {
                object_points.push(ObjectPoint {
                    label,
                    xyz: [
                        -0.6 + 0.4 * f64::from(i),
                        -0.6 + 0.4 * f64::from(j),
                        0.4 * f64::from(k),
                    ],
                    status: PointStatus::Fixed,
                });
                label += 1;
            }
        }
    }
    let mut images = Vec::new();
    for v in 0..7 {
        let az = 0.9 * f64::from(v) + 0.3 * rng.next_f64();
        let c = Vector3::new(3.2 * az.cos(), 3.2 * az.sin(), 1.5 + 0.6 * rng.next_f64());
        let (r, t) = look_at(c, Vector3::new(0.0, 0.0, 0.4), 0.5 * f64::from(v) - 1.5);
        let mut observations = Vec::new();
        for p in &object_points {
            let q = truth
                .project(&(r * Vector3::from(p.xyz) + t))
                .expect("visible");
            assert!(
                q.x > 0.0 && q.x < 640.0 && q.y > 0.0 && q.y < 480.0,
                "{q:?}"
            );
            observations.push(Observation {
                label: p.label,
                x_px: q.x + sigma_px * rng.gauss(),
                y_px: q.y + sigma_px * rng.gauss(),
                sigma_px,
            });
        }
        images.push(ImageObservations {
            name: format!("view {v}"),
            observations,
        });
    }
    (
        CalibrationInput {
            model: ModelFamily::OpenCv(5),
            width_px: 640,
            height_px: 480,
            images,
            object_points,
            options: CalibrationOptions {
                fixed_params: vec!["k3".into()],
                ..CalibrationOptions::default()
            },
        },
        sigma_px,
    )
}

/// Known truth: the parameters are recovered, σ0 ≈ 1, and the reported σ are honest — the
/// normalised errors (estimate − truth)/σ over 6 seeds × 8 free intrinsics have an RMS near 1.
#[test]
fn synthetic_cage_recovers_truth_with_honest_sigma() {
    let truth = OpenCv::new(
        800.0,
        805.0,
        322.0,
        238.0,
        vec![-0.2, 0.05, 1e-3, -5e-4, 0.0],
    )
    .expect("lens");
    let tp = truth.params();
    let mut z2 = Vec::new();
    for seed in 1..=6 {
        let (input, _) = synthetic_cage(seed, &truth);
        let out = calibrate(&input).expect("calibrate");
        assert!(out.summary.converged(), "{}", out.summary.message);
        assert!((out.sigma0 - 1.0).abs() < 0.15, "σ0 {}", out.sigma0);
        for (k, p) in out.intrinsics.iter().enumerate() {
            match p.sigma {
                Some(s) => {
                    let z = (p.value - tp[k]) / s;
                    assert!(z.abs() < 5.0, "seed {seed} {}: z = {z}", p.name);
                    z2.push(z * z);
                }
                None => assert_eq!(p.name, "k3"),
            }
        }
        assert!((param(&out, "fx").0 - 800.0).abs() < 2.0);
        assert!((param(&out, "cy").0 - 238.0).abs() < 2.0);
    }
    let rms = (z2.iter().sum::<f64>() / z2.len() as f64).sqrt();
    println!("normalised error RMS {rms} over {}", z2.len());
    assert!(rms > 0.5 && rms < 1.6, "normalised error RMS {rms}");
}

/// Robust loss: one gross outlier (50 px) in a cage view barely moves the Huber solution.
#[test]
fn synthetic_cage_huber_resists_an_outlier() {
    let truth = OpenCv::new(
        800.0,
        805.0,
        322.0,
        238.0,
        vec![-0.2, 0.05, 1e-3, -5e-4, 0.0],
    )
    .expect("lens");
    let (mut input, _) = synthetic_cage(11, &truth);
    input.images[2].observations[5].x_px += 50.0;
    let plain = calibrate(&input).expect("plain");
    input.options.loss = Some(Loss::Huber { a: 3.0 });
    let robust = calibrate(&input).expect("huber");
    let e =
        |o: &CalibrationOutput| (param(o, "cx").0 - 322.0).abs() + (param(o, "fx").0 - 800.0).abs();
    println!("plain {} robust {}", e(&plain), e(&robust));
    assert!(e(&robust) < e(&plain));
    assert!(
        robust.residuals[2][5].ex_px.abs() > 40.0,
        "outlier stays visible"
    );
}

fn expect_err(input: &CalibrationInput) -> CalibError {
    match calibrate(input) {
        Ok(o) => panic!("expected an error, got rms {}", o.rms_reprojection_px),
        Err(e) => e,
    }
}

/// Degenerate or invalid input gives typed errors, not results.
#[test]
fn degenerate_inputs_give_typed_errors() {
    let (input, _) = opencv_left_input();
    // NaN pixel.
    let mut bad = input.clone();
    bad.images[3].observations[7].y_px = f64::NAN;
    assert!(matches!(expect_err(&bad), CalibError::NonFinite { .. }));
    // An image with too few points.
    let mut bad = input.clone();
    bad.images[4].observations.truncate(3);
    match expect_err(&bad) {
        CalibError::ImageTooFewPoints {
            image,
            found,
            needed,
            ..
        } => {
            assert_eq!((image, found, needed), (4, 3, 4));
        }
        e => panic!("{e}"),
    }
    // Unknown label and duplicate observation.
    let mut bad = input.clone();
    bad.images[0].observations[0].label = 999;
    assert!(matches!(
        expect_err(&bad),
        CalibError::UnknownLabel { label: 999, .. }
    ));
    let mut bad = input.clone();
    bad.images[0].observations[1].label = 0;
    assert!(matches!(
        expect_err(&bad),
        CalibError::DuplicateLabel { label: 0, .. }
    ));
    // One view of the plane: Zhang cannot start.
    let mut bad = input.clone();
    bad.images.truncate(1);
    assert!(matches!(expect_err(&bad), CalibError::Degenerate { .. }));
    // A single fronto-parallel view with a pinhole: f and the distance, c and the shift are
    // not separable, the normal equations are singular.
    let board: Vec<ObjectPoint> = input.object_points.clone();
    let observations = board
        .iter()
        .map(|p| Observation {
            label: p.label,
            x_px: 500.0 * (p.xyz[0] - 4.0) / 10.0 + 320.0,
            y_px: 500.0 * (p.xyz[1] - 2.5) / 10.0 + 240.0,
            sigma_px: 0.5,
        })
        .collect();
    let single = CalibrationInput {
        model: ModelFamily::Pinhole,
        width_px: 640,
        height_px: 480,
        images: vec![ImageObservations {
            name: "fronto".into(),
            observations,
        }],
        object_points: board,
        options: CalibrationOptions {
            initial_lens: Some(AnyLens::Pinhole(
                Pinhole::new(480.0, 480.0, 330.0, 230.0).expect("lens"),
            )),
            ..CalibrationOptions::default()
        },
    };
    let e = expect_err(&single);
    assert!(
        matches!(
            e,
            CalibError::Degenerate { .. } | CalibError::Undetermined { .. }
        ),
        "{e}"
    );
    // Corrected residuals need the photogrammetric model.
    let mut bad = input.clone();
    bad.options.residual_space = ResidualSpace::Corrected;
    assert!(matches!(expect_err(&bad), CalibError::Unsupported { .. }));
    // Unknown parameter name.
    let mut bad = input.clone();
    bad.options.fixed_params = vec!["k9".into()];
    assert!(matches!(
        expect_err(&bad),
        CalibError::UnknownParameter { .. }
    ));
    // σ ≤ 0.
    let mut bad = input;
    bad.images[0].observations[0].sigma_px = 0.0;
    assert!(matches!(expect_err(&bad), CalibError::BadValue { .. }));
    // An unknown point seen once.
    let truth = OpenCv::new(800.0, 805.0, 322.0, 238.0, vec![0.0; 5]).expect("lens");
    let (mut cage, _) = synthetic_cage(3, &truth);
    cage.object_points[0].status = PointStatus::Unknown;
    for im in &mut cage.images[1..] {
        im.observations.retain(|o| o.label != 0);
    }
    assert!(matches!(
        expect_err(&cage),
        CalibError::PointTooFewRays { label: 0, rays: 1 }
    ));
}

/// Both residuals' analytic Jacobians against central differences (intrinsics, pose, point).
#[test]
fn residual_jacobians_match_finite_differences() {
    let brown = BrownFraser::new(
        [
            7.46, 3.6, 2.6, 4.6e-3, -4.5e-5, -2e-6, -6e-5, -4e-5, 3.9e-4, 1e-4,
        ],
        0.0032,
        0.0032,
        2272,
        1704,
    )
    .expect("lens");
    let cv = OpenCv::new(
        800.0,
        805.0,
        322.0,
        238.0,
        vec![-0.2, 0.05, 1e-3, -5e-4, 0.01],
    )
    .expect("lens");
    let pose = [0.1, -0.2, 0.05, 0.1, -0.05, 2.0];
    let point = [0.2, -0.1, 0.3];
    let cases: Vec<(Box<dyn Residual>, Vec<f64>)> = vec![
        (
            Box::new(Reprojection::new(
                AnyLens::OpenCv(cv.clone()),
                [400.0, 200.0],
                None,
            )),
            cv.params(),
        ),
        (
            Box::new(CorrectedReprojection::new(&brown, [1500.0, 400.0], None)),
            brown.params(),
        ),
    ];
    for (res, intr) in cases {
        let blocks = [intr.clone(), pose.to_vec(), point.to_vec()];
        let sizes = res.block_sizes();
        let total: usize = sizes.iter().sum();
        let mut jd = vec![0.0; 2 * total];
        let mut r0 = [0.0; 2];
        {
            let p: Vec<&[f64]> = blocks.iter().map(Vec::as_slice).collect();
            let mut j = Jacobians::new(&mut jd, &sizes, 2).expect("jac");
            assert!(res.evaluate(&p, &mut r0, Some(&mut j)));
        }
        let mut offset = 0;
        for (bk, &n) in sizes.iter().enumerate() {
            for c in 0..n {
                let h = 1e-6 * blocks[bk][c].abs().max(1e-3);
                let eval = |d: f64| {
                    let mut b = blocks.clone();
                    b[bk][c] += d;
                    let p: Vec<&[f64]> = b.iter().map(Vec::as_slice).collect();
                    let mut r = [0.0; 2];
                    assert!(res.evaluate(&p, &mut r, None));
                    r
                };
                let (rp, rm) = (eval(h), eval(-h));
                for row in 0..2 {
                    let fd = (rp[row] - rm[row]) / (2.0 * h);
                    let an = jd[2 * offset + row * n + c];
                    assert!(
                        (fd - an).abs() < 1e-5 * (1.0 + an.abs()),
                        "block {bk} col {c} row {row}: analytic {an} vs FD {fd}"
                    );
                }
            }
            offset += n;
        }
    }
}

/// The camcal data with pixel-space residuals (OpenCV's objective) and no initial camera
/// (Zhang's method from the four control points of each image): the IO still agrees with DBAT
/// within DBAT's σ, and σ0 is below DBAT's (the pixel objective differs by the distortion
/// Jacobian).
#[test]
fn dbat_camcal_pixel_space_from_zhang_agrees_within_sigma() {
    let mut input = dbat_input();
    input.options.residual_space = ResidualSpace::Image;
    input.options.initial_lens = None;
    let out = calibrate(&input).expect("calibrate");
    let report = std::fs::read_to_string(data("dbat_camcal/camcal_script/result/report.txt"))
        .expect("report");
    let res = "camcal_script/result/c4040z.xml";
    let pp = xml_field(res, "pp");
    for (name, want, key) in [
        ("c", xml_field(res, "cc")[0], "Camera Constant:"),
        ("xp", pp[0], "px - principal point x:"),
        ("yp", pp[1], "py - principal point y:"),
        ("K1", xml_field(res, "K")[0], "K1 - radial distortion 1:"),
    ] {
        let dev = report_deviation(&report, key);
        let (v, _) = param(&out, name);
        println!("{name} {v} vs DBAT {want} ± {dev}");
        assert!((v - want).abs() < dev, "{name} {v} vs DBAT {want} ± {dev}");
    }
    let s0_px = out.sigma0 * 0.1;
    println!("pixel-space σ0 {s0_px} px, rms {}", out.rms_reprojection_px);
    assert!(s0_px > 0.14 && s0_px < 0.16148, "σ0 {s0_px}");
    assert_eq!(out.redundancy, 3725);
}

/// A synthetic planar board (Zhang initialisation) whose 40 points are only known to ±2 mm
/// (weighted) and are perturbed by that much: the priors keep the datum, the truth of the lens
/// is recovered within 4σ and the adjusted points move towards the truth.
#[test]
fn synthetic_board_with_weighted_points() {
    let truth =
        OpenCv::new(900.0, 900.0, 640.0, 360.0, vec![-0.1, 0.02, 0.0, 0.0, 0.0]).expect("lens");
    let mut rng = Rng(42);
    let sigma_pt = 0.002;
    let true_pts: Vec<[f64; 3]> = (0..40)
        .map(|k| [0.05 * f64::from(k % 8), 0.05 * f64::from(k / 8), 0.0])
        .collect();
    let object_points: Vec<ObjectPoint> = true_pts
        .iter()
        .enumerate()
        .map(|(k, p)| ObjectPoint {
            label: k as u64,
            xyz: [
                p[0] + sigma_pt * rng.gauss(),
                p[1] + sigma_pt * rng.gauss(),
                sigma_pt * rng.gauss(),
            ],
            status: PointStatus::Weighted {
                sigma: [sigma_pt; 3],
            },
        })
        .collect();
    let mut images = Vec::new();
    for v in 0..10 {
        let a = 0.6 * f64::from(v);
        let c = Vector3::new(0.175 + 0.35 * a.cos(), 0.1 + 0.35 * a.sin(), -0.8);
        let (r, t) = {
            let z = (Vector3::new(0.175, 0.1, 0.0) - c).normalize();
            let x = z.cross(&Vector3::y()).normalize();
            let y = z.cross(&x);
            let r0 = nalgebra::Matrix3::from_rows(&[x.transpose(), y.transpose(), z.transpose()]);
            let r = rotation_from_angle_axis(&Vector3::new(0.0, 0.0, 0.3 * f64::from(v))) * r0;
            (r, -(r * c))
        };
        let observations = true_pts
            .iter()
            .enumerate()
            .map(|(k, p)| {
                let q = truth
                    .project(&(r * Vector3::from(*p) + t))
                    .expect("visible");
                assert!(
                    q.x > 0.0 && q.x < 1280.0 && q.y > 0.0 && q.y < 720.0,
                    "{q:?}"
                );
                Observation {
                    label: k as u64,
                    x_px: q.x + 0.2 * rng.gauss(),
                    y_px: q.y + 0.2 * rng.gauss(),
                    sigma_px: 0.2,
                }
            })
            .collect();
        images.push(ImageObservations {
            name: format!("board {v}"),
            observations,
        });
    }
    let input = CalibrationInput {
        model: ModelFamily::OpenCv(5),
        width_px: 1280,
        height_px: 720,
        images,
        object_points: object_points.clone(),
        options: CalibrationOptions {
            fixed_params: vec!["k3".into(), "p1".into(), "p2".into()],
            ..CalibrationOptions::default()
        },
    };
    let out = calibrate(&input).expect("calibrate");
    assert!(out.summary.converged(), "{}", out.summary.message);
    println!("σ0 {} rms {}", out.sigma0, out.rms_reprojection_px);
    assert!((out.sigma0 - 1.0).abs() < 0.2, "σ0 {}", out.sigma0);
    for (k, p) in out.intrinsics.iter().enumerate() {
        if let Some(s) = p.sigma {
            let z = (p.value - truth.params()[k]) / s;
            println!("{} {} ± {s} (z = {z})", p.name, p.value);
            assert!(z.abs() < 4.0, "{}: z = {z}", p.name);
        }
    }
    // The adjusted board is closer to the truth than the prior (up to a rigid motion shared
    // with the poses, which the priors pin: compare directly).
    let err = |pts: &dyn Fn(usize) -> [f64; 3]| -> f64 {
        (0..40)
            .map(|k| {
                let p = pts(k);
                (0..3).map(|c| (p[c] - true_pts[k][c]).powi(2)).sum::<f64>()
            })
            .sum::<f64>()
    };
    let before = err(&|k| object_points[k].xyz);
    let after = err(&|k| out.object_points[&(k as u64)]);
    println!("point error² before {before} after {after}");
    assert_eq!(out.object_point_sigmas.len(), 40);
    for s in out.object_point_sigmas.values() {
        assert!(s.iter().all(|v| *v > 0.0 && *v < sigma_pt), "{s:?}");
    }
    assert!(after < 0.5 * before, "{after} vs {before}");
}
