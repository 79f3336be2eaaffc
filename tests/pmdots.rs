//! Plain-dot centres: the perspective (eccentricity) correction of uncoded dots
//! (`detect::plain_ecc`) against simulator truth, and on DBAT's real images of the
//! PhotoModeler sheet through a self-calibrating bundle (issue 4, deliverable 6).

use boresight::calib::{
    calibrate, CalibrationInput, CalibrationOptions, ImageObservations, ModelFamily, ObjectPoint,
    Observation, PointStatus, ResidualSpace,
};
use boresight::camera::{AnyLens, BrownFraser, LensModel, OpenCv};
use boresight::detect::{
    detect_coded_targets, DetectOptions, Detection, DetectionKind, GrayImageF32, GrayImageU16,
    Polarity,
};
use boresight::sim::frames::{rot_x, rot_y};
use boresight::sim::render::{
    render_image, Carrier, Print, PrintPattern, RenderOptions, RenderPose, RenderedImage,
};
use boresight::targets::TargetPattern;
use nalgebra::{Matrix3, Point2, Vector3};

fn data(rel: &str) -> String {
    format!("{}/tests/data/{rel}", env!("CARGO_MANIFEST_DIR"))
}

/// The lens of the simulated dot-sheet scenes (OpenCV model with distortion), for a
/// [`SHEET_SIZE_PX`] image.
pub(crate) fn sheet_lens() -> AnyLens {
    AnyLens::OpenCv(
        OpenCv::new(
            1800.0,
            1800.0,
            803.2,
            597.1,
            vec![-0.08, 0.05, 1e-4, -5e-5, -0.01],
        )
        .expect("lens"),
    )
}

/// Image size of the dot-sheet scenes, px.
pub(crate) const SHEET_SIZE_PX: (u32, u32) = (1600, 1200);

/// Dot radius of the dot-sheet scenes, m.
pub(crate) const SHEET_DOT_RADIUS_M: f64 = 0.008;

/// Renders a 9 × 7 sheet of black dots (radius [`SHEET_DOT_RADIUS_M`], 45 mm apart, on
/// carriers of 2.5 radii, 0.75 m in front of the camera) turned by `tilt` (camera frame),
/// PSF σ 0.7 px, background 0.9, shot and read noise (`seed`, `image_index`); returns the
/// rendered 8-bit image and the true projections of the dot centres (px).
pub(crate) fn render_dot_sheet(
    lens: &AnyLens,
    tilt: Matrix3<f64>,
    seed: u64,
    image_index: u64,
) -> (RenderedImage, Vec<Point2<f64>>) {
    let r = SHEET_DOT_RADIUS_M;
    // Sheet frame: x right, y up on the print; the sheet faces the camera (normal −z in the
    // camera frame before tilting), centred 0.75 m in front of it.
    let x_axis: Vector3<f64> = tilt * Vector3::x();
    let y_axis: Vector3<f64> = tilt * -Vector3::y();
    let normal: Vector3<f64> = tilt * Vector3::new(0.0, 0.0, -1.0);
    let origin = Vector3::new(0.0, 0.0, 0.75);
    let mut prints = Vec::new();
    let mut truth = Vec::new();
    for i in -4..=4 {
        for j in -3..=3 {
            let c = origin + x_axis * (0.045 * f64::from(i)) + y_axis * (0.045 * f64::from(j));
            prints.push(Print {
                centre: c,
                normal,
                x_axis,
                y_axis,
                pattern: PrintPattern::Target(TargetPattern::uncoded(Polarity::BlackOnWhite, r)),
                carrier: Carrier::Disc(2.5 * r),
            });
            truth.push(lens.project(&c).expect("project"));
        }
    }
    let o = RenderOptions {
        psf_sigma_px: 0.7,
        background: 0.9,
        ..RenderOptions::default()
    };
    let pose = RenderPose {
        cam_from_world: Matrix3::identity(),
        centre_world_m: Vector3::zeros(),
    };
    let (w, h) = SHEET_SIZE_PX;
    let img = render_image(
        lens,
        w,
        h,
        &pose,
        &prints,
        &o,
        [0.0, 0.0],
        seed,
        image_index,
    );
    (img, truth)
}

/// A tilted sheet of plain dots rendered by the simulator (OpenCV lens with distortion, PSF
/// σ 0.7 px, noise, 8 bit): with the true camera as `plain_dot_lens`, the detected centres
/// are closer to the true projections of the dot centres than the plain ellipse centres,
/// whose bias is the perspective one (towards the near side, a few hundredths to 0.1 px).
#[test]
fn plain_dot_eccentricity_correction_approaches_simulator_truth() {
    let (w, h) = SHEET_SIZE_PX;
    let lens = sheet_lens();
    let mut worse = Vec::new();
    let mut sums = [0.0f64; 2];
    let mut n_all = 0usize;
    // Two tilts of the sheet: 45° about the camera's x axis, and 35° about x plus 25° about y.
    for (k, tilt) in [
        rot_x(45f64.to_radians()),
        rot_y(25f64.to_radians()) * rot_x(35f64.to_radians()),
    ]
    .into_iter()
    .enumerate()
    {
        let (img, truth) = render_dot_sheet(&lens, tilt, 5, k as u64);
        let grey = GrayImageU16::new(
            w as usize,
            h as usize,
            img.data.iter().map(|&v| v * 257).collect(),
        )
        .expect("grey");
        let base = DetectOptions {
            codebook: None,
            polarity: Some(Polarity::BlackOnWhite),
            min_dot_radius_px: 5.0,
            ..DetectOptions::default()
        };
        let plain = detect_coded_targets(&grey, &base).expect("detect").targets;
        let corrected = detect_coded_targets(
            &grey,
            &DetectOptions {
                plain_dot_lens: Some(lens.clone()),
                ..base.clone()
            },
        )
        .expect("detect")
        .targets;
        let nearest = |dets: &[Detection], t: &nalgebra::Point2<f64>| -> Option<f64> {
            dets.iter()
                .filter(|d| d.kind == DetectionKind::Uncoded)
                .map(|d| (d.x - t.x).hypot(d.y - t.y))
                .min_by(f64::total_cmp)
                .filter(|&e| e < 2.0)
        };
        let mut s = [0.0f64; 2];
        let mut n = 0;
        for t in &truth {
            let (Some(a), Some(b)) = (nearest(&plain, t), nearest(&corrected, t)) else {
                continue;
            };
            s[0] += a * a;
            s[1] += b * b;
            n += 1;
            if b > a + 0.02 {
                worse.push((k, *t, a, b));
            }
        }
        assert!(n >= 55, "tilt {k}: {n} of {} dots matched", truth.len());
        let rms = [(s[0] / n as f64).sqrt(), (s[1] / n as f64).sqrt()];
        eprintln!(
            "tilt {k}: {n} dots, centre error RMS plain {:.4} px, corrected {:.4} px",
            rms[0], rms[1]
        );
        assert!(
            rms[0] > 0.04,
            "tilt {k}: the plain centres should carry the bias: {rms:?}"
        );
        assert!(rms[1] < 0.5 * rms[0], "tilt {k}: {rms:?}");
        sums[0] += s[0];
        sums[1] += s[1];
        n_all += n;
    }
    let rms1 = (sums[1] / n_all as f64).sqrt();
    assert!(rms1 < 0.03, "corrected centre RMS {rms1} px");
    assert!(worse.len() * 20 <= n_all, "made worse: {worse:?}");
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

/// PhotoModeler's marks: (image 1-based, point, x, y) in PhotoModeler's pixel convention
/// (centre of the top-left pixel at (0.5, 0.5)).
fn pm_marks() -> Vec<(usize, u64, f64, f64)> {
    dbat_rows("camcal_script/measurements/markpts.txt")
        .iter()
        .map(|r| {
            (
                r[0].parse().expect("img"),
                r[1].parse().expect("pt"),
                num(&r[2]),
                num(&r[3]),
            )
        })
        .collect()
}

/// DBAT's camcal self-calibration (as `tests/calib.rs`: Brown–Fraser with c, xp, yp, K1..K3,
/// P1, P2, B1 free, four fixed control points, DBAT's initial camera) of `marks` (image,
/// point, x, y in PhotoModeler's convention), σ 0.1 px. Returns the a-posteriori σ0 in px.
fn dbat_bundle_sigma0_px(marks: &[(usize, u64, f64, f64)]) -> f64 {
    let pitch = 5.43764 / 1704.0;
    let (w, h) = (2272u32, 1704u32);
    let initial = BrownFraser::new(
        [
            7.5,
            pitch * 1136.0,
            pitch * 852.0,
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
    let mut images: Vec<ImageObservations> = (1..=21)
        .map(|i| ImageObservations {
            name: format!("image {i}"),
            observations: Vec::new(),
        })
        .collect();
    for &(im, pt, x, y) in marks {
        images[im - 1].observations.push(Observation {
            label: pt,
            x_px: x,
            y_px: y,
            sigma_px: 0.1,
        });
        if !object_points.iter().any(|p| p.label == pt) {
            object_points.push(ObjectPoint {
                label: pt,
                xyz: [0.0; 3],
                status: PointStatus::Unknown,
            });
        }
    }
    let input = CalibrationInput {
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
    };
    let out = calibrate(&input).expect("calibrate");
    assert!(out.summary.converged(), "{}", out.summary.message);
    out.sigma0 * 0.1
}

/// DBAT's calibrated C4040Z (`camcal_script/result/c4040z.xml`, aspect as B1) in the OpenCV
/// pixel convention: DBAT's pixel coordinates have the top-left pixel centre at (0.5, 0.5), so
/// the principal point moves by half a pixel.
fn dbat_lens_opencv_convention() -> AnyLens {
    let px = 7.253_011_322_554_823 / 2272.0;
    let py = 5.43764 / 1704.0;
    AnyLens::BrownFraser(
        BrownFraser::new(
            [
                7.456_995_322_739_337,
                3.615_462_399_708_89 - 0.5 * px,
                2.613_292_798_482_681 - 0.5 * py,
                0.004_588_606_627_558_112,
                -4.513_509_971_870_187e-5,
                -2.052_533_707_607_611e-6,
                -6.128_030_650_994_925e-5,
                -4.411_705_616_850_593e-5,
                0.0,
                0.0,
            ],
            px,
            py,
            2272,
            1704,
        )
        .expect("lens"),
    )
}

/// Our centres of the sheet's dots, labelled with PhotoModeler's point ids by the nearest
/// detection within half a dot radius of each mark (a labelling only; the marks' coordinates
/// are not used), in PhotoModeler's pixel convention (+0.5), with or without the plain-dot
/// eccentricity correction. With `PMDOTS_DUMP=FILE` also writes them as CSV.
fn our_marks(lens: Option<AnyLens>) -> Vec<(usize, u64, f64, f64)> {
    let marks = pm_marks();
    let opts = DetectOptions {
        codebook: None,
        polarity: Some(Polarity::BlackOnWhite),
        min_dot_radius_px: 5.0,
        plain_dot_lens: lens,
        ..DetectOptions::default()
    };
    let mut out = Vec::new();
    for im in 1..=21usize {
        let path = data(&format!("dbat_camcal/images/P82500{}.JPG", 20 + im));
        let img = GrayImageF32::from_dynamic(&image::open(&path).expect("image"));
        let dots: Vec<Detection> = detect_coded_targets(&img, &opts)
            .expect("detect")
            .targets
            .into_iter()
            .filter(|d| d.kind == DetectionKind::Uncoded)
            .collect();
        for &(_, pt, xm, ym) in marks.iter().filter(|m| m.0 == im) {
            let (x, y) = (xm - 0.5, ym - 0.5);
            if let Some(d) = dots
                .iter()
                .filter(|d| (d.x - x).hypot(d.y - y) < 0.5 * d.radius_px)
                .min_by(|a, b| {
                    (a.x - x)
                        .hypot(a.y - y)
                        .total_cmp(&(b.x - x).hypot(b.y - y))
                })
            {
                out.push((im, pt, d.x + 0.5, d.y + 0.5));
            }
        }
    }
    if let Ok(path) = std::env::var("PMDOTS_DUMP") {
        let mut s = String::from("image,point,x,y\n");
        for (im, pt, x, y) in &out {
            s += &format!("{im},{pt},{x:.5},{y:.5}\n");
        }
        std::fs::write(path, s).expect("dump");
    }
    out
}

/// Median distance of `ours` from PhotoModeler's marks (same convention).
fn median_to_pm(ours: &[(usize, u64, f64, f64)]) -> f64 {
    let pm = pm_marks();
    let mut d: Vec<f64> = ours
        .iter()
        .filter_map(|o| {
            pm.iter()
                .find(|m| m.0 == o.0 && m.1 == o.1)
                .map(|m| (o.2 - m.2).hypot(o.3 - m.3))
        })
        .collect();
    d.sort_by(f64::total_cmp);
    d[d.len() / 2]
}

/// Real data, DBAT's 21 images of the PhotoModeler sheet: (1) a peer-independent measure of
/// our centres: DBAT's self-calibrating bundle run on PhotoModeler's 2074 marks and on our
/// centres (every interior and exterior orientation and object point free, so a constant
/// offset or scale between two sets of measurements is absorbed and only their inconsistency
/// remains in σ0): ours must fit at least as well as PhotoModeler's; (2) whether
/// PhotoModeler's marks include the perspective (eccentricity) correction of plain dots:
/// regressing (our plain centre − mark) on our correction (corrected − plain, DBAT's camera
/// as the approximate camera) gives slope −1 if they do, 0 if they are plain ellipse centres
/// like ours.
#[test]
fn dbat_sheet_bundle_and_eccentricity_evidence() {
    let pm = pm_marks();
    assert_eq!(pm.len(), 2074);
    let plain = our_marks(None);
    let corrected = our_marks(Some(dbat_lens_opencv_convention()));
    assert!(plain.len() >= 2073, "{} marks detected", plain.len());
    assert_eq!(corrected.len(), plain.len());
    let s_pm = dbat_bundle_sigma0_px(&pm);
    let s_plain = dbat_bundle_sigma0_px(&plain);
    let s_corr = dbat_bundle_sigma0_px(&corrected);
    // Slope of (plain − PM) on (corrected − plain), both axes pooled, with an intercept per
    // axis (the constant offset between the two measurements).
    let (mut sxx, mut sxy, mut n) = (0.0, 0.0, 0.0);
    let mut rows = Vec::new();
    for (p, c) in plain.iter().zip(&corrected) {
        assert_eq!((p.0, p.1), (c.0, c.1));
        let m = pm.iter().find(|m| m.0 == p.0 && m.1 == p.1).expect("mark");
        rows.push(([c.2 - p.2, c.3 - p.3], [p.2 - m.2, p.3 - m.3]));
    }
    for axis in 0..2 {
        let k = rows.len() as f64;
        let mx = rows.iter().map(|r| r.0[axis]).sum::<f64>() / k;
        let my = rows.iter().map(|r| r.1[axis]).sum::<f64>() / k;
        for r in &rows {
            sxx += (r.0[axis] - mx).powi(2);
            sxy += (r.0[axis] - mx) * (r.1[axis] - my);
        }
        n += k;
    }
    let slope = sxy / sxx;
    let rms_corr = (sxx / n).sqrt();
    eprintln!(
        "bundle σ0: PhotoModeler's marks {s_pm:.5} px, our plain centres {s_plain:.5} px, corrected {s_corr:.5} px; median to PhotoModeler: plain {:.4} px, corrected {:.4} px; (plain − PM) = {slope:.3} · correction (correction RMS per axis {rms_corr:.4} px)",
        median_to_pm(&plain),
        median_to_pm(&corrected)
    );
    assert!(
        (s_pm - 0.16148).abs() < 5e-4,
        "DBAT's σ0 0.16148 px, got {s_pm}"
    );
    assert!(s_plain <= s_pm, "our σ0 {s_plain} vs PhotoModeler's {s_pm}");
    assert!(
        rms_corr > 0.02,
        "the correction should matter here: {rms_corr}"
    );
    assert!(
        slope > -0.5,
        "PhotoModeler's marks look eccentricity-corrected: slope {slope}"
    );
}

/// Development aid: with `PMDOTS_MARKS=FILE[:FILE...]` (CSV `image,point,x,y`, PhotoModeler's
/// pixel convention, a header line), prints the σ0 of DBAT's self-calibrating bundle of those
/// marks; without it, does nothing.
#[test]
fn bundle_sigma0_of_marks_file() {
    let Ok(path) = std::env::var("PMDOTS_MARKS") else {
        return;
    };
    for file in path.split(':') {
        let marks: Vec<(usize, u64, f64, f64)> = std::fs::read_to_string(file)
            .expect("marks")
            .lines()
            .skip(1)
            .map(|l| {
                let f: Vec<&str> = l.split(',').collect();
                (
                    f[0].parse().expect("img"),
                    f[1].parse().expect("pt"),
                    num(f[2]),
                    num(f[3]),
                )
            })
            .filter(|m| m.2.is_finite() && m.3.is_finite())
            .collect();
        eprintln!(
            "{file}: {} marks, σ0 {:.5} px",
            marks.len(),
            dbat_bundle_sigma0_px(&marks)
        );
    }
}
