//! Detection accuracy (issue 4, deliverable 6): a fast subset of the simulator benchmark
//! `benches/detect_accuracy.rs` (same scenes and scoring, fewer and smaller images), and the
//! real-data checks: OpenCV's chessboard images calibrated from our own corners, and our centres
//! of the PhotoModeler sheet's dots against PhotoModeler's marks (DBAT's camcal data).

#[path = "../benches/detect_accuracy/scenes.rs"]
mod scenes;

use boresight::calib::{
    calibrate, CalibrationInput, CalibrationOptions, ImageObservations, ModelFamily, ObjectPoint,
    Observation, PointStatus,
};
use boresight::detect::{
    detect_chessboard, detect_coded_targets, ChessboardOptions, DetectOptions, DetectionKind,
    GrayImageF32, Polarity,
};
use scenes::{centre_rms, recall, run_scene, scenes_for_seed, SceneKind, TargetRecord};

fn data(rel: &str) -> String {
    format!("{}/tests/data/{rel}", env!("CARGO_MANIFEST_DIR"))
}

fn load_gray(path: &str) -> GrayImageF32 {
    GrayImageF32::from_dynamic(&image::open(path).unwrap_or_else(|e| panic!("{path}: {e}")))
}

/// Four simulator scenes (recall, blurred with 2 DN noise, low contrast, motion blur) of seed
/// 11, three 1200 × 800 exposures each, with every hazard: recall of the fully visible coded
/// targets (r ≥ 4 px, ≤ 60°) ≥ 98 %, **no wrong id and no id on a distractor** (occluded
/// targets included), centre RMS of the r ≥ 5 px targets ≤ 0.03 px. Seed 11 read the partly
/// hidden target 52 as 20 in two scenes before the partial-occlusion checks of
/// `detect::coded` (a nearer print's white carrier over a filled sector, white on white, and
/// that print's own sector in an empty one); measured at the commit of those checks: 144/144,
/// 0 bad ids (BENCHMARKS.md, "Detection accuracy"). Seed 11 was used to tune them, so this
/// test guards the fix; the benchmark's unseen seeds hold the goals. The thresholds leave room
/// for the small sample.
#[test]
fn simulator_subset_recall_ids_and_centres() {
    let mut records: Vec<TargetRecord> = Vec::new();
    let mut bad = Vec::new();
    for spec in scenes_for_seed(11, 1200, 800, 3, false) {
        let (scores, _) = run_scene(&spec);
        assert_eq!(scores.len(), 3, "{}", spec.kind.name());
        for s in scores {
            records.extend(s.targets);
            bad.extend(s.wrong);
            bad.extend(s.on_distractors);
        }
    }
    let r = recall(&records, scenes::goal_recall_60);
    let r70 = recall(&records, scenes::goal_recall_70);
    let (rms, n) = centre_rms(&records, |t| {
        t.radius_px >= 5.0 && t.angle_deg <= 60.0 && t.kind != SceneKind::Motion
    });
    eprintln!(
        "recall ≤60°: {}/{} ({:.2} %), 60–70°: {}/{}; centre RMS r ≥ 5 px: {rms:.4} px (n = {n}); bad ids: {bad:?}",
        r.found,
        r.total,
        r.percent(),
        r70.found,
        r70.total
    );
    for t in records
        .iter()
        .filter(|t| t.excluded.is_none() && t.error_px.is_none() && scenes::goal_recall_60(t))
    {
        eprintln!(
            "miss {} image {} target {} r {:.2} angle {:.1}: {:?}",
            t.kind.name(),
            t.image,
            t.label,
            t.radius_px,
            t.angle_deg,
            t.note
        );
    }
    assert!(r.total >= 120, "population {}", r.total);
    assert!(r.percent() >= 98.0, "recall {:.2} %", r.percent());
    assert!(bad.is_empty(), "bad ids: {bad:?}");
    assert!(n >= 50 && rms <= 0.03, "centre RMS {rms} over {n}");
}

/// OpenCV's left chessboard set (13 images, 9 × 6 inner corners): our own corners — every
/// image, all 702 corners — calibrated with OpenCV's model and flags 0 (fx, fy, cx, cy, k1, k2,
/// p1, p2, k3 free; `ModelFamily::OpenCv(5)`) give a reprojection RMS no worse than OpenCV's own
/// `calibrateCamera` on its `cornerSubPix` corners (0.19643 px, frozen in
/// `opencv_calib/left_calibrate.json`).
#[test]
fn own_chessboard_corners_calibrate_no_worse_than_opencv() {
    let reference: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(data("opencv_calib/left_calibrate.json")).expect("reference"),
    )
    .expect("json");
    let rms_cv = reference["rms"].as_f64().expect("rms");
    assert!(
        (rms_cv - 0.19643).abs() < 1e-5,
        "frozen OpenCV RMS {rms_cv}"
    );
    let dir = data("opencv_calib/stereo_chessboard_9x6");
    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .expect("dir")
        .filter_map(|e| {
            let n = e.ok()?.file_name().to_string_lossy().to_string();
            (n.starts_with("left") && n.ends_with(".jpg")).then_some(n)
        })
        .collect();
    names.sort();
    assert_eq!(names.len(), 13);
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
    let mut images = Vec::new();
    let (mut w, mut h) = (0, 0);
    for name in &names {
        let img = load_gray(&format!("{dir}/{name}"));
        (w, h) = (img.width() as u32, img.height() as u32);
        let corners = detect_chessboard(&img, &ChessboardOptions::new(9, 6))
            .expect("options")
            .unwrap_or_else(|| panic!("{name}: board not found"));
        assert_eq!(corners.len(), 54, "{name}");
        images.push(ImageObservations {
            name: name.clone(),
            observations: corners
                .iter()
                .enumerate()
                .map(|(k, c)| Observation {
                    label: k as u64,
                    x_px: c.0,
                    y_px: c.1,
                    sigma_px: 1.0,
                })
                .collect(),
        });
    }
    let input = CalibrationInput {
        model: ModelFamily::OpenCv(5),
        width_px: w,
        height_px: h,
        images,
        object_points,
        options: CalibrationOptions::default(),
    };
    let out = calibrate(&input).expect("calibrate");
    let used: usize = out.residuals.iter().map(Vec::len).sum();
    assert_eq!(used, 702, "observations in the solution");
    eprintln!(
        "our corners: RMS {:.5} px vs OpenCV {rms_cv:.5} px",
        out.rms_reprojection_px
    );
    assert!(out.summary.converged(), "{}", out.summary.message);
    assert!(
        out.rms_reprojection_px <= rms_cv,
        "RMS {} worse than OpenCV's {rms_cv}",
        out.rms_reprojection_px
    );
}

/// The comparison of our uncoded-dot centres with PhotoModeler's marks on one grey version
/// of DBAT's images: matched distances (sorted, after the pixel-convention conversion), the
/// unmatched marks and the raw median offset ours − PM (before the conversion).
struct PmComparison {
    dist: Vec<f64>,
    unmatched: Vec<(usize, u32)>,
    raw_median: (f64, f64),
}

impl PmComparison {
    fn median(&self) -> f64 {
        self.dist[self.dist.len() / 2]
    }
    fn summary(&self, what: &str) -> String {
        let n = self.dist.len();
        format!(
            "{what}: {n} of 2074 marks matched, unmatched {:?}; raw median offset ours − PM ({:.3}, {:.3}) px; after conversion: median {:.4} px, 90 % {:.4} px, max {:.4} px",
            self.unmatched,
            self.raw_median.0,
            self.raw_median.1,
            self.median(),
            self.dist[(n * 9) / 10],
            self.dist[n - 1]
        )
    }
}

/// With `centroid`, the dots' centres are replaced by the PhotoModeler-compatible centroid
/// (`detect::centroid`, default options) before the comparison. Development aid: with
/// `DETACC_PM_DUMP=PREFIX` the matched centres are written to `PREFIX<n>.csv` (`image,point,
/// x,y` in PhotoModeler's convention, n counting the calls) for
/// `pmdots::bundle_sigma0_of_marks_file`.
fn compare_with_pm_marks(load: impl Fn(&str) -> GrayImageF32, centroid: bool) -> PmComparison {
    static CALLS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let call = CALLS.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
    let mut rows = String::from("image,point,x,y\n");
    let marks: Vec<(usize, u32, f64, f64)> =
        std::fs::read_to_string(data("dbat_camcal/camcal_script/measurements/markpts.txt"))
            .expect("marks")
            .lines()
            .filter(|l| !l.trim().is_empty() && !l.trim_start().starts_with('#'))
            .map(|l| {
                let f: Vec<&str> = l.split(',').map(str::trim).collect();
                (
                    f[0].parse().expect("image"),
                    f[1].parse().expect("point"),
                    f[2].parse().expect("x"),
                    f[3].parse().expect("y"),
                )
            })
            .collect();
    assert_eq!(marks.len(), 2074);
    let paths: Vec<(usize, String)> =
        std::fs::read_to_string(data("dbat_camcal/camcal_script/images/images.txt"))
            .expect("images")
            .lines()
            .filter(|l| !l.trim().is_empty() && !l.trim_start().starts_with('#'))
            .map(|l| {
                let (id, p) = l.split_once(',').expect("id, path");
                let file = p.trim().rsplit('/').next().expect("file").to_string();
                (id.trim().parse().expect("id"), file)
            })
            .collect();
    assert_eq!(paths.len(), 21);
    let opts = DetectOptions {
        codebook: None,
        polarity: Some(Polarity::BlackOnWhite),
        min_dot_radius_px: 5.0,
        ..DetectOptions::default()
    };
    let mut raw_dx = Vec::new();
    let mut raw_dy = Vec::new();
    let mut dist = Vec::new();
    let mut unmatched = Vec::new();
    for (id, file) in &paths {
        let img = load(&data(&format!("dbat_camcal/images/{file}")));
        let mut dets = detect_coded_targets(&img, &opts).expect("detect").targets;
        if centroid {
            boresight::detect::centroid::centroid_dot_centres(
                &img,
                &mut dets,
                &boresight::detect::centroid::CentroidOptions::default(),
            )
            .expect("centroid");
        }
        let dots: Vec<_> = dets
            .iter()
            .filter(|d| d.kind == DetectionKind::Uncoded)
            .collect();
        for &(_, point, xm, ym) in marks.iter().filter(|m| m.0 == *id) {
            // Nearest detection to the mark (in either convention: 1 px is far below the dot
            // radius of ~20 px).
            let best = dots
                .iter()
                .map(|d| (d, (d.x - xm).hypot(d.y - ym)))
                .min_by(|a, b| a.1.total_cmp(&b.1));
            match best {
                Some((d, r)) if r < 0.5 * d.radius_px => {
                    rows += &format!("{id},{point},{:.5},{:.5}\n", d.x + 0.5, d.y + 0.5);
                    raw_dx.push(d.x - xm);
                    raw_dy.push(d.y - ym);
                    // PhotoModeler (0.5, 0.5) convention -> ours.
                    let (x, y) = (xm - 0.5, ym - 0.5);
                    dist.push((d.x - x).hypot(d.y - y));
                }
                _ => unmatched.push((*id, point)),
            }
        }
    }
    let med = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    if let Ok(prefix) = std::env::var("DETACC_PM_DUMP") {
        std::fs::write(format!("{prefix}{call}.csv"), rows).expect("dump");
    }
    let raw_median = (med(&mut raw_dx), med(&mut raw_dy));
    dist.sort_by(f64::total_cmp);
    PmComparison {
        dist,
        unmatched,
        raw_median,
    }
}

/// DBAT's camcal images of the PhotoModeler calibration sheet (21 images, 2272 × 1704, Olympus
/// C4040Z) and PhotoModeler's 2074 sub-pixel marks of its dots (`markpts.txt`, 96 plain dots
/// and the 4 control marks, whose centre dot is measured), measured as PhotoModeler measures
/// them: on the **green channel** (`Channel::Green`). PhotoModeler's documentation: "all
/// sub-pixel marking is done on the green channel for color images" by default (ini
/// `SubPixelMarkingColourChannel=1`,
/// <https://photomodeler.com/downloads/OnlineHelp/pages/lsm-vs-centroid-methods.html>). Our
/// centres agree with the marks to a median ≤ 0.105 px; at most one mark lacks a detection
/// (image 7, point 96: a speck beside the dot pulls both of our ellipse fits 5.6 px off, so
/// the dot is rejected rather than measured wrong). The luma figure (Rec. 709 of the decoded
/// RGB, our default for PNG-like input; previously the tested one, 0.1074 px) is printed too.
///
/// The issue's goal is a median ≤ 0.1 px; see BENCHMARKS.md ("Detection accuracy", "Real
/// data") for the figures and the evidence on what separates our centres from the marks: a
/// constant (+0.035, −0.045) px fixed to the sensor, a remaining scale, and +0.38 × the
/// perspective bias (PhotoModeler's marks are *not* eccentricity-corrected:
/// `tests/pmdots.rs`); DBAT's self-calibrating bundle, which absorbs offset and scale, fits
/// our centres better (σ0 0.1548 px) than PhotoModeler's marks (0.1615 px). The threshold
/// guards the current level against regressions.
///
/// Pixel convention: PhotoModeler (and DBAT, which takes the marks as they are) put the origin
/// at the top-left *corner* of the image, so the centre of the top-left pixel is (0.5, 0.5);
/// ours is OpenCV's (0, 0). The marks are converted at the boundary, `x_ours = x_pm − 0.5`.
/// The test also checks that this is the convention of the data: the median offset of our
/// centres from the raw marks is (−0.5, −0.5) within 0.1 px per axis, and not (0, 0) or (−1, −1).
#[test]
fn photomodeler_sheet_dots_match_photomodeler_marks() {
    let load_green = |p: &str| {
        boresight::detect::batch::load_gray_channel(
            std::path::Path::new(p),
            boresight::detect::batch::Channel::Green,
        )
        .unwrap_or_else(|e| panic!("{p}: {e}"))
        .gray
        .into_f32()
    };
    let green = compare_with_pm_marks(load_green, false);
    let luma = compare_with_pm_marks(load_gray, false);
    let green_centroid = compare_with_pm_marks(load_green, true);
    eprintln!("{}", green.summary("green channel"));
    eprintln!("{}", luma.summary("Rec. 709 luma"));
    eprintln!(
        "{}",
        green_centroid.summary("green channel, PhotoModeler-compatible centroid (research)")
    );
    let (mdx, mdy) = green.raw_median;
    assert!(
        green.unmatched.len() <= 1,
        "unmatched marks {:?}",
        green.unmatched
    );
    assert!(
        (mdx + 0.5).abs() < 0.1 && (mdy + 0.5).abs() < 0.1,
        "offset ({mdx}, {mdy}) is not the (0.5, 0.5) convention"
    );
    let median = green.median();
    assert!(median <= 0.105, "median {median} px");
    assert!(luma.median() <= 0.11, "luma median {} px", luma.median());
    // The PhotoModeler-compatible centroid on green (`detect::centroid`, research option, off
    // by default; measured 0.0892 px): closer to the marks, but DBAT's bundle fits it worse
    // (σ0 0.1804 px against 0.1549 px for our default centres), so it is not the default.
    assert!(
        green_centroid.median() <= 0.095,
        "centroid median {} px",
        green_centroid.median()
    );
}
