//! `boresight detect --plain-dot-correction` end to end against simulator truth, and (feature
//! `opencv`) the live centre-accuracy cross-check against the OpenCV peer of
//! `benches/opencv_detect/opencv_detect.py` (issue 4, deliverable 7).
//!
//! Pixel convention everywhere: OpenCV's (centre of the top-left pixel at (0, 0)): the
//! simulator's projections, the detector's output and cv2's contour coordinates.

use crate::cli_util::{path_str, read_json, run_detect};
use crate::pmdots::{render_dot_sheet, sheet_lens, SHEET_SIZE_PX};
use boresight::camera::io::{write_camera, CameraFormat, WriteOptions};
use boresight::camera::Camera;
use boresight::sim::frames::{rot_x, rot_y};
use nalgebra::{Matrix3, Point2};
use std::path::Path;

/// The camera of the dot-sheet scenes (`pmdots`: OpenCV model with distortion, 1600 × 1200 px).
fn sheet_camera() -> Camera {
    Camera {
        lens: sheet_lens(),
        width_px: SHEET_SIZE_PX.0,
        height_px: SHEET_SIZE_PX.1,
    }
}

/// Renders the `pmdots` sheet of 9 × 7 black dots turned by `tilt` (camera frame) with noise
/// `seed`, 8 bit, into `path` (PNG); returns the true projections of the dot centres (px).
fn render_sheet(camera: &Camera, tilt: Matrix3<f64>, seed: u64, path: &Path) -> Vec<Point2<f64>> {
    let (img, truth) = render_dot_sheet(&camera.lens, tilt, seed, 0);
    let px: Vec<u8> = img.data.iter().map(|&v| v.min(255) as u8).collect();
    image::GrayImage::from_raw(img.width, img.height, px)
        .expect("image buffer")
        .save(path)
        .expect("write png");
    truth
}

/// The uncoded detections `(x, y)` of the first image of a detection output file.
fn uncoded_xy(out: &Path) -> Vec<(f64, f64)> {
    crate::misc6::uncoded_xy(&read_json(out)["images"][0])
}

/// Distance from each truth point to the nearest detection (within 2 px), `None` if missed.
fn errors(truth: &[Point2<f64>], dets: &[(f64, f64)]) -> Vec<Option<f64>> {
    truth
        .iter()
        .map(|t| {
            dets.iter()
                .map(|&(x, y)| (x - t.x).hypot(y - t.y))
                .min_by(f64::total_cmp)
                .filter(|&e| e < 2.0)
        })
        .collect()
}

/// Two tilted sheets of uncoded dots rendered by the simulator: `boresight detect
/// --plain-dot-correction --camera camera.yml` (the true camera in OpenCV YAML) reports
/// centres closer to the true projections of the dot centres than plain `boresight detect`,
/// whose ellipse centres carry the perspective bias (a few hundredths to 0.1 px towards the
/// near side). With `--sensor-size-mm` and no EXIF focal length (PNG from the simulator) the
/// run succeeds, warns, and leaves the centres uncorrected.
#[test]
fn cli_plain_dot_correction_approaches_simulator_truth() {
    let dir = tempfile::tempdir().expect("tmp");
    let camera = sheet_camera();
    let cam_path = dir.path().join("camera.yml");
    let cam_text = write_camera(&camera, CameraFormat::OpenCvYaml, &WriteOptions::default())
        .expect("camera yaml")
        .text;
    std::fs::write(&cam_path, cam_text).expect("write camera");
    for (k, tilt) in [
        rot_x(45f64.to_radians()),
        rot_y(25f64.to_radians()) * rot_x(35f64.to_radians()),
    ]
    .into_iter()
    .enumerate()
    {
        let img = dir.path().join(format!("sheet{k}.png"));
        let truth = render_sheet(&camera, tilt, 7 + k as u64, &img);
        let plain_out = dir.path().join(format!("plain{k}.json"));
        let corr_out = dir.path().join(format!("corr{k}.json"));
        let exif_out = dir.path().join(format!("exif{k}.json"));
        let o = run_detect(&[path_str(&img), "--out", path_str(&plain_out)]);
        assert!(o.status.success(), "plain detect failed");
        let o = run_detect(&[
            path_str(&img),
            "--plain-dot-correction",
            "--camera",
            path_str(&cam_path),
            "--out",
            path_str(&corr_out),
            "-v",
        ]);
        assert!(o.status.success(), "corrected detect failed");
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(
            stderr.contains("corrected"),
            "no correction report: {stderr}"
        );
        let o = run_detect(&[
            path_str(&img),
            "--plain-dot-correction",
            "--sensor-size-mm",
            "23.5x15.6",
            "--out",
            path_str(&exif_out),
        ]);
        assert!(o.status.success(), "EXIF-camera detect failed");
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(
            stderr.contains("plain dots not corrected"),
            "no warning for a missing EXIF focal length: {stderr}"
        );
        assert_eq!(uncoded_xy(&exif_out), uncoded_xy(&plain_out));
        // The output records the correction: how many dots got it, absent when not applied.
        let corrected_count = |p: &Path| {
            read_json(p)["images"][0]
                .get("plain_dot_corrected")
                .and_then(|n| n.as_u64())
        };
        assert_eq!(corrected_count(&plain_out), None);
        assert_eq!(corrected_count(&exif_out), None);
        let moved = uncoded_xy(&corr_out)
            .iter()
            .zip(uncoded_xy(&plain_out).iter())
            .filter(|(a, b)| a != b)
            .count() as u64;
        assert!(moved > 0);
        assert_eq!(corrected_count(&corr_out), Some(moved));

        let e_plain = errors(&truth, &uncoded_xy(&plain_out));
        let e_corr = errors(&truth, &uncoded_xy(&corr_out));
        let pairs: Vec<(f64, f64)> = e_plain
            .iter()
            .zip(&e_corr)
            .filter_map(|(a, b)| Some(((*a)?, (*b)?)))
            .collect();
        assert!(
            pairs.len() >= 55,
            "tilt {k}: {} of {} dots matched",
            pairs.len(),
            truth.len()
        );
        let n = pairs.len() as f64;
        let rms_plain = (pairs.iter().map(|p| p.0 * p.0).sum::<f64>() / n).sqrt();
        let rms_corr = (pairs.iter().map(|p| p.1 * p.1).sum::<f64>() / n).sqrt();
        eprintln!(
            "tilt {k}: {} dots, centre error RMS plain {rms_plain:.4} px, corrected {rms_corr:.4} px",
            pairs.len()
        );
        assert!(
            rms_plain > 0.04,
            "tilt {k}: the plain centres should carry the perspective bias: {rms_plain:.4} px"
        );
        assert!(
            rms_corr < 0.6 * rms_plain,
            "tilt {k}: corrected {rms_corr:.4} px vs plain {rms_plain:.4} px"
        );
    }
}

/// `--plain-dot-correction` without a camera is a usage error naming the missing options.
#[test]
fn cli_plain_dot_correction_needs_a_camera() {
    let dir = tempfile::tempdir().expect("tmp");
    let img = dir.path().join("blank.png");
    image::GrayImage::from_pixel(64, 48, image::Luma([200u8]))
        .save(&img)
        .expect("png");
    let out = dir.path().join("d.json");
    let o = run_detect(&[
        path_str(&img),
        "--plain-dot-correction",
        "--out",
        path_str(&out),
    ]);
    assert!(!o.status.success());
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("--plain-dot-correction needs an approximate camera")
            && stderr.contains("--camera"),
        "{stderr}"
    );
    assert!(!out.exists());
}

// The scenes and their truth, shared with `tests/detacc.rs` (a private module there, so it is
// loaded again here).
#[cfg(feature = "opencv")]
#[allow(clippy::duplicate_mod)]
#[path = "../benches/detect_accuracy/scenes.rs"]
mod scenes;

/// Live centre-accuracy cross-check against the OpenCV peer (feature `opencv`: it needs
/// Debian's `/usr/bin/python3` with cv2, as the other live cross-checks do).
#[cfg(feature = "opencv")]
mod live {
    use super::scenes::{pattern_reach, render_scene, scenes_for_seed, semi_major, SceneKind};
    use boresight::detect::batch::load_gray;
    use boresight::detect::{
        detect_coded_targets, CodeBook, DetectOptions, DetectionKind, GrayImageAny,
    };
    use boresight::sim::truth::TargetTruth;
    use boresight::targets::Family;
    use std::path::Path;
    use std::process::Command;

    /// The semi-major axis of a print's image (as `scenes.rs` scores it).
    /// The coded part of the population of `benches/opencv_detect/accuracy.py`: coded cage
    /// targets of dot radius 5–10 px at ≤ 60°, fully visible, away from the border and other
    /// prints. (Uncoded cage dots are left out: when this test was written our detector
    /// rejected the simulator's dots on small carriers; they are detected since commit
    /// `3b036ca`, checked by `projlabel::dots_on_small_carriers_are_uncoded_targets`.)
    fn population<'a>(
        targets: &'a [TargetTruth],
        distractors: &[TargetTruth],
        w: f64,
        h: f64,
    ) -> Vec<&'a TargetTruth> {
        targets
            .iter()
            .enumerate()
            .filter(|(_, t)| t.kind == "coded")
            .filter(|(_, t)| (5.0..=10.0).contains(&t.radius_px) && t.viewing_angle_deg <= 60.0)
            .filter(|(_, t)| !t.cut_by_border && !t.occluded)
            .filter(|(_, t)| {
                let m = 4.5 * semi_major(t) + 2.0;
                t.x >= m && t.y >= m && t.x <= w - 1.0 - m && t.y <= h - 1.0 - m
            })
            .filter(|&(i, t)| {
                let a = semi_major(t);
                !targets
                    .iter()
                    .enumerate()
                    .filter(|&(j, _)| j != i)
                    .map(|(_, q)| q)
                    .chain(distractors)
                    .any(|q| (q.x - t.x).hypot(q.y - t.y) < 4.0 * a + pattern_reach(q) + 1.0)
            })
            .map(|(_, t)| t)
            .collect()
    }

    /// The errors |detection − truth| of the nearest detection within max(0.8 r, 2) px.
    fn errors(pop: &[&TargetTruth], xy: &[(f64, f64)]) -> Vec<f64> {
        pop.iter()
            .filter_map(|t| {
                xy.iter()
                    .map(|&(x, y)| (x - t.x).hypot(y - t.y))
                    .min_by(f64::total_cmp)
                    .filter(|&e| e <= (0.8 * t.radius_px).max(2.0))
            })
            .collect()
    }

    fn rms(e: &[f64]) -> f64 {
        (e.iter().map(|v| v * v).sum::<f64>() / e.len() as f64).sqrt()
    }

    /// The OpenCV peer's accurate pipeline (`opencv_detect.accurate`, imported from the
    /// script) on `png`: its centres, px.
    fn peer_accurate(png: &Path) -> Vec<(f64, f64)> {
        let dir = format!("{}/benches/opencv_detect", env!("CARGO_MANIFEST_DIR"));
        let code = "import sys, json, cv2\nsys.path.insert(0, sys.argv[1])\nimport opencv_detect\n\
                    g = cv2.imread(sys.argv[2], cv2.IMREAD_GRAYSCALE)\n\
                    print(json.dumps(opencv_detect.accurate(g)))\n";
        let out = Command::new("/usr/bin/python3")
            .args(["-c", code, &dir])
            .arg(png)
            .output()
            .expect("run /usr/bin/python3");
        assert!(
            out.status.success(),
            "opencv_detect.py: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let v: Vec<(f64, f64)> = serde_json::from_slice(&out.stdout).expect("peer json");
        v
    }

    /// A centre-accuracy scene of the simulator (cage with every hazard, dot radius ≈ 5–10
    /// px, PSF σ 0.8 px, noise 2 DN; five 1200 × 800 exposures of seed 13) written as 8-bit
    /// PNG: our centres (the CLI's default options, decoded by the CLI's loader) and the
    /// OpenCV peer's accurate pipeline (adaptive threshold + contours + fitEllipse +
    /// grey-value centroid) are both compared with the true projected centres of the coded
    /// targets' centre dots. Ours must match ≥ 90 % of the population within 0.03 px RMS, and be no worse than the peer's
    /// RMS; the peer must match ≥ 80 % (so the comparison is on the same dots).
    #[test]
    fn centre_rms_not_worse_than_opencv_accurate_peer() {
        let spec = scenes_for_seed(13, 1200, 800, 5, true)
            .into_iter()
            .find(|s| s.kind == SceneKind::CentreLarge)
            .expect("centre scene");
        let dir = tempfile::tempdir().expect("tmp");
        let opts = DetectOptions {
            codebook: Some(CodeBook::from_family(Family::Metashape12)),
            ..DetectOptions::default()
        };
        let (mut e_ours, mut e_peer, mut n_pop) = (Vec::new(), Vec::new(), 0usize);
        for (k, f) in render_scene(&spec).iter().enumerate() {
            let (w, h) = (f.image.width() as u32, f.image.height() as u32);
            let px: Vec<u8> = f
                .image
                .data()
                .iter()
                .map(|&v| v.round().clamp(0.0, 255.0) as u8)
                .collect();
            let png = dir.path().join(format!("scene{k}.png"));
            image::GrayImage::from_raw(w, h, px)
                .expect("buffer")
                .save(&png)
                .expect("png");
            let pop = population(&f.targets, &f.distractors, f64::from(w), f64::from(h));
            n_pop += pop.len();
            let res = match load_gray(&png).expect("load").gray {
                GrayImageAny::U8(g) => detect_coded_targets(&g, &opts),
                GrayImageAny::U16(g) => detect_coded_targets(&g, &opts),
                GrayImageAny::F32(g) => detect_coded_targets(&g, &opts),
            }
            .expect("detect");
            let ours: Vec<(f64, f64)> = res
                .targets
                .iter()
                .filter(|d| matches!(d.kind, DetectionKind::Coded | DetectionKind::Uncoded))
                .map(|d| (d.x, d.y))
                .collect();
            e_ours.extend(errors(&pop, &ours));
            e_peer.extend(errors(&pop, &peer_accurate(&png)));
        }
        let (r_ours, r_peer) = (rms(&e_ours), rms(&e_peer));
        eprintln!(
            "population {n_pop}: ours {} matched, RMS {r_ours:.4} px; OpenCV accurate {} matched, RMS {r_peer:.4} px",
            e_ours.len(),
            e_peer.len()
        );
        assert!(n_pop >= 15, "population too small: {n_pop}");
        assert!(
            e_ours.len() * 10 >= n_pop * 9,
            "ours matched {} of {n_pop}",
            e_ours.len()
        );
        assert!(
            e_peer.len() * 10 >= n_pop * 8,
            "peer matched {} of {n_pop}",
            e_peer.len()
        );
        assert!(r_ours <= 0.03, "our centre RMS {r_ours:.4} px");
        assert!(
            r_ours <= r_peer,
            "our centre RMS {r_ours:.4} px > OpenCV accurate {r_peer:.4} px"
        );
    }
}
