//! σ honesty of chessboard corners and of dots of every size (issue 4, deliverables 2 and 5;
//! sigma2). The bundle adjustment weights every image observation by `Detection::sigma_px`, so
//! it must be the standard error of each coordinate of the reported centre: z = error / σ per
//! axis, z RMS ≈ 1, accepted in [0.7, 1.4] per group (as `tests/sigma1.rs`).
//!
//! Chessboards: rendered by the simulator's renderer (`sim::render`, area integration on 16 ×
//! 16 subsamples through an OpenCV lens with distortion, Gaussian PSF σ 0.5–1.5 px, vignetting
//! and illumination gradient, shot + read noise of 1–4 DN at the light squares, 8-bit
//! quantisation), boards of 8 × 8 squares seen at 0–60° from random directions; truth = the
//! projection of the printed inner corners through the true lens. Seeds 65, 66 were not used to
//! choose the model (that used seeds 1–3; 63, 64 were run once with an earlier floor). The calibration's σ0 on OpenCV's real `left*.jpg`
//! set is reported (its residual contains the lens-model error and JPEG-correlated noise, so
//! σ0 ≥ 1 is expected of an honest σ, not asserted tightly).

use boresight::camera::{AnyLens, LensModel, OpenCv};
use boresight::detect::chessboard::{
    chessboard_corner_detections, detect_chessboard_corners, ChessboardCorner,
};
use boresight::detect::{ChessboardOptions, GrayImageF32};
use boresight::sim::render::{
    render_image, Carrier, Print, PrintPattern, RenderOptions, RenderPose,
};
use boresight::sim::rng::Rng;
use nalgebra::{Matrix3, Point2, Vector3};

/// Squares per side of the rendered board (7 × 7 inner corners).
const SQUARES: u32 = 8;
/// Square side, m.
const SQUARE_M: f64 = 0.03;

/// One corner matched to its truth.
#[derive(Debug, Clone, Copy)]
struct CornerRecord {
    blur_px: f64,
    noise_dn: f64,
    angle_deg: f64,
    err: (f64, f64),
    sigma_px: f64,
}

fn z_rms(recs: &[&CornerRecord], sigma: impl Fn(&CornerRecord) -> f64) -> f64 {
    let s: f64 = recs
        .iter()
        .map(|r| (r.err.0.powi(2) + r.err.1.powi(2)) / (2.0 * sigma(r).powi(2)))
        .sum();
    (s / recs.len().max(1) as f64).sqrt()
}

fn rms_err(recs: &[&CornerRecord]) -> f64 {
    let s: f64 = recs
        .iter()
        .map(|r| 0.5 * (r.err.0.powi(2) + r.err.1.powi(2)))
        .sum();
    (s / recs.len().max(1) as f64).sqrt()
}

fn lens(w: u32, h: u32) -> AnyLens {
    AnyLens::OpenCv(
        OpenCv::new(
            700.0,
            700.0,
            (f64::from(w) - 1.0) / 2.0 + 4.1,
            (f64::from(h) - 1.0) / 2.0 - 2.7,
            vec![-0.12, 0.06, 2e-4, -1e-4, -0.01],
        )
        .expect("lens"),
    )
}

/// Renders `images` boards of seed `seed` and returns the matched corner records and the
/// number of corners whose refinement failed. `noise`: shot + read noise on (else 16 bits,
/// noise-free, to measure the model floor).
fn board_records(seed: u64, images: usize, noise: bool) -> (Vec<CornerRecord>, usize) {
    let (w, h) = (800u32, 600u32);
    let lens = lens(w, h);
    let half = f64::from(SQUARES) * SQUARE_M / 2.0;
    let board = Print {
        centre: Vector3::zeros(),
        normal: Vector3::z(),
        x_axis: Vector3::x(),
        y_axis: Vector3::y(),
        pattern: PrintPattern::Checkerboard {
            square_m: SQUARE_M,
            n: SQUARES,
        },
        carrier: Carrier::Rect(half, half),
    };
    let mut rng = Rng::new(seed, 77);
    let mut out = Vec::new();
    let mut unrefined = 0usize;
    for k in 0..images {
        let angle_deg = 60.0 * rng.uniform();
        let (theta, phi) = (
            angle_deg.to_radians(),
            std::f64::consts::TAU * rng.uniform(),
        );
        let psi = std::f64::consts::TAU * rng.uniform();
        let dist_m = 0.5 + 0.3 * rng.uniform();
        let aim = Vector3::new(
            0.04 * (rng.uniform() - 0.5),
            0.04 * (rng.uniform() - 0.5),
            0.0,
        );
        let dir = Vector3::new(
            theta.sin() * phi.cos(),
            theta.sin() * phi.sin(),
            theta.cos(),
        );
        let centre = aim + dist_m * dir;
        let z = -dir;
        let x0 = Vector3::x().cross(&z).normalize();
        let y0 = z.cross(&x0);
        let (s, c) = psi.sin_cos();
        let xc = c * x0 + s * y0;
        let yc = z.cross(&xc);
        let cam_from_world = Matrix3::from_rows(&[xc.transpose(), yc.transpose(), z.transpose()]);
        let blur_px = 0.5 + rng.uniform();
        let noise_dn = 1.0 + 3.0 * rng.uniform();
        let mut o = RenderOptions {
            psf_sigma_px: blur_px,
            ..RenderOptions::default()
        };
        if noise {
            // Shot noise σ (DN, 8 bits) at the light squares' level L = 255·light·exposure:
            // √(L·255/full_well) = noise_dn; read noise 5 e.
            let level = 255.0 * o.light * o.exposure;
            o.full_well_e = level * 255.0 / (noise_dn * noise_dn);
            o.read_noise_e = 5.0;
        } else {
            o.noise = false;
            o.bit_depth = 16;
        }
        let pose = RenderPose {
            cam_from_world,
            centre_world_m: centre,
        };
        let img = render_image(&lens, w, h, &pose, &[board], &o, [0.0, 0.0], seed, k as u64);
        let scale = if img.bit_depth >= 16 { 257.0 } else { 1.0 };
        let g = GrayImageF32::new(
            w as usize,
            h as usize,
            img.data.iter().map(|&v| f32::from(v) / scale).collect(),
        )
        .expect("image");
        let n_in = (SQUARES - 1) as usize;
        let Some(corners) =
            detect_chessboard_corners(&g, &ChessboardOptions::new(n_in, n_in)).expect("options")
        else {
            eprintln!("seed {seed} image {k}: board not found (angle {angle_deg:.0}°)");
            continue;
        };
        let truth: Vec<Point2<f64>> = (1..SQUARES)
            .flat_map(|j| (1..SQUARES).map(move |i| (i, j)))
            .filter_map(|(i, j)| {
                let p = Vector3::new(
                    -half + f64::from(i) * SQUARE_M,
                    -half + f64::from(j) * SQUARE_M,
                    0.0,
                );
                lens.project(&(cam_from_world * (p - centre))).ok()
            })
            .collect();
        for c in &corners {
            if !c.refined {
                unrefined += 1;
                continue;
            }
            let Some(t) = truth
                .iter()
                .min_by(|a, b| d2(c, a).total_cmp(&d2(c, b)))
                .filter(|t| d2(c, t) < 4.0)
            else {
                continue;
            };
            out.push(CornerRecord {
                blur_px,
                noise_dn,
                angle_deg,
                err: (c.x - t.x, c.y - t.y),
                sigma_px: c.sigma_px,
            });
        }
    }
    (out, unrefined)
}

fn d2(c: &ChessboardCorner, t: &Point2<f64>) -> f64 {
    (c.x - t.x).powi(2) + (c.y - t.y).powi(2)
}

/// The seeds of the chessboard tests (`SIGMA2_BOARD_SEEDS=1,2,3` while choosing the model).
fn board_seeds() -> Vec<u64> {
    std::env::var("SIGMA2_BOARD_SEEDS")
        .ok()
        .map(|s| s.split(',').filter_map(|v| v.trim().parse().ok()).collect())
        .unwrap_or_else(|| vec![65, 66])
}

/// Chessboard corners' σ is honest against the renderer's truth, per blur, noise and viewing
/// angle group (z RMS in [0.7, 1.4] in every group of ≥ 30 corners), where the σ = 1 px that
/// the calibration substituted for the detector's former σ = 0 is far off (z RMS ≪ 0.7).
#[test]
fn chessboard_corner_sigma_is_honest_on_rendered_boards() {
    let mut recs = Vec::new();
    let mut unrefined = 0;
    for seed in board_seeds() {
        let (r, u) = board_records(seed, 12, true);
        recs.extend(r);
        unrefined += u;
    }
    assert!(recs.len() >= 600, "only {} corners matched", recs.len());
    assert!(
        unrefined * 100 <= recs.len(),
        "{unrefined} corners not refined"
    );
    type Sel = Box<dyn Fn(&CornerRecord) -> bool>;
    let groups: Vec<(&str, Sel)> = vec![
        ("all", Box::new(|_| true)),
        ("blur 0.5–0.9 px", Box::new(|r| r.blur_px < 0.9)),
        (
            "blur 0.9–1.2 px",
            Box::new(|r| (0.9..1.2).contains(&r.blur_px)),
        ),
        ("blur 1.2–1.5 px", Box::new(|r| r.blur_px >= 1.2)),
        ("noise 1–2 DN", Box::new(|r| r.noise_dn < 2.0)),
        ("noise 2–4 DN", Box::new(|r| r.noise_dn >= 2.0)),
        ("angle 0–30°", Box::new(|r| r.angle_deg < 30.0)),
        (
            "angle 30–45°",
            Box::new(|r| (30.0..45.0).contains(&r.angle_deg)),
        ),
        ("angle 45–60°", Box::new(|r| r.angle_deg >= 45.0)),
    ];
    let mut bad = Vec::new();
    let mut checked = 0;
    for (name, sel) in &groups {
        let g: Vec<&CornerRecord> = recs.iter().filter(|r| sel(r)).collect();
        if g.is_empty() {
            continue;
        }
        let mut s: Vec<f64> = g.iter().map(|r| r.sigma_px).collect();
        s.sort_by(f64::total_cmp);
        let z = z_rms(&g, |r| r.sigma_px);
        eprintln!(
            "chessboard {name}: n {} z RMS {z:.3}, median σ {:.4} px, RMS error {:.4} px",
            g.len(),
            s[s.len() / 2],
            rms_err(&g)
        );
        if g.len() >= 30 {
            checked += 1;
            if !(0.7..=1.4).contains(&z) {
                bad.push(format!("{name}: z RMS {z:.3} (n {})", g.len()));
            }
        }
    }
    assert!(bad.is_empty(), "dishonest corner σ: {bad:?}");
    assert!(checked >= 7, "only {checked} groups of ≥ 30 corners");
    // The old substitution (σ 0 → 1 px in the calibration) fails the same bound.
    let all: Vec<&CornerRecord> = recs.iter().collect();
    let z_old = z_rms(&all, |_| 1.0);
    eprintln!("chessboard all, σ = 1 px (old substitution): z RMS {z_old:.4}");
    assert!(z_old < 0.7, "{z_old}");
}

/// Noise-free renderings (16 bits): the corner error is the model's bias alone, which the σ
/// covers through its floor (z RMS in [0.5, 1.4]), and that bias is small (RMS ≤ 0.03 px per
/// axis; 0.0205 px on seeds 1–3, from which the floor was set).
#[test]
fn chessboard_corner_bias_is_within_the_floor() {
    let mut recs = Vec::new();
    for seed in board_seeds() {
        recs.extend(board_records(seed, 4, false).0);
    }
    assert!(recs.len() >= 150, "only {} corners matched", recs.len());
    let all: Vec<&CornerRecord> = recs.iter().collect();
    let z = z_rms(&all, |r| r.sigma_px);
    let e = rms_err(&all);
    eprintln!(
        "chessboard noise-free: n {} RMS error {e:.4} px per axis, z RMS {z:.3}",
        recs.len()
    );
    assert!(e <= 0.03, "noise-free corner RMS error {e}");
    assert!((0.5..=1.4).contains(&z), "noise-free z RMS {z}");
}

/// OpenCV's real `left*.jpg` set (13 images, 9 × 6 corners, 640 × 480 JPEG): every corner
/// gets a positive σ (the detection output no longer carries σ = 0), and the σ-weighted
/// calibration (opencv5 model) has σ0 ≥ 0.9 (an honest or conservative σ cannot give much
/// below 1; the residual includes the lens-model error and the JPEG's correlated noise, so
/// σ0 above 1 is reported, bounded only loosely at 6).
#[test]
fn left_set_corner_sigma_and_weighted_calibration() {
    use boresight::calib::workflow::{input_from_chessboard_detections, Chessboard};
    use boresight::calib::{CalibrationOptions, ModelFamily};
    use boresight::detect::batch::{DetectionOutput, ImageDetections};
    let dir = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/opencv_calib/stereo_chessboard_9x6"
    );
    let mut images = Vec::new();
    let mut sigmas = Vec::new();
    for i in (1..=14).filter(|&i| i != 10) {
        let path = format!("{dir}/left{i:02}.jpg");
        let img = GrayImageF32::from_dynamic(&image::open(&path).expect("left image"));
        let corners = detect_chessboard_corners(&img, &ChessboardOptions::new(9, 6))
            .expect("options")
            .unwrap_or_else(|| panic!("{path}: board not found"));
        assert!(corners.iter().all(|c| c.refined && c.sigma_px > 0.0));
        sigmas.extend(corners.iter().map(|c| c.sigma_px));
        images.push(ImageDetections {
            path: format!("left{i:02}.jpg"),
            width: Some(640),
            height: Some(480),
            targets: chessboard_corner_detections(&corners),
            ..ImageDetections::default()
        });
    }
    sigmas.sort_by(f64::total_cmp);
    let det = DetectionOutput { images };
    let board = Chessboard {
        cols: 9,
        rows: 6,
        square: 1.0,
    };
    let (input, _) = input_from_chessboard_detections(
        &det,
        std::path::Path::new("left.json"),
        board,
        ModelFamily::OpenCv(5),
        CalibrationOptions::default(),
    )
    .expect("input");
    let out = boresight::calib::calibrate(&input).expect("calibration");
    eprintln!(
        "left set: {} corners, σ median {:.4} px (min {:.4}, max {:.4}); σ-weighted calibration: σ0 {:.3}, rms_reprojection_px {:.4}",
        sigmas.len(),
        sigmas[sigmas.len() / 2],
        sigmas[0],
        sigmas[sigmas.len() - 1],
        out.sigma0,
        out.rms_reprojection_px
    );
    assert!(
        (0.9..6.0).contains(&out.sigma0),
        "σ0 {} of the σ-weighted left-set calibration",
        out.sigma0
    );
}
