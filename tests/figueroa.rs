//! mrcal's figueroa calibration (issue 5 deliverable 6, issue 7 deliverable 5): 18,600 weighted
//! corners of a 10×10 board (0.077 m) seen by a 6016×4016 wide lens, LENSMODEL_OPENCV8, with
//! mrcal's 2-parameter board warp. Data in `tests/data/mrcal_figueroa/` (see its README).

use std::io::Read;

use boresight::calib::board::{mrcal_board_points, read_mrcal_observations, warp_factors};
use boresight::calib::{
    calibrate, CalibrationInput, CalibrationOptions, CalibrationOutput, ModelFamily,
};
use boresight::camera::compare::{compare, CompareOptions, Comparison};
use boresight::camera::{AnyLens, Camera, LensModel, OpenCv};
use boresight::geom::rotation_from_angle_axis;
use nalgebra::Vector3;

const W: u32 = 6016;
const H: u32 = 4016;
const SPACING_M: f64 = 0.077;

fn data(rel: &str) -> String {
    format!(
        "{}/tests/data/mrcal_figueroa/{rel}",
        env!("CARGO_MANIFEST_DIR")
    )
}

fn read_bz2(rel: &str) -> String {
    let bytes = std::fs::read(data(rel)).expect("data file");
    let mut s = String::new();
    bzip2::read::MultiBzDecoder::new(bytes.as_slice())
        .read_to_string(&mut s)
        .expect("bzip2");
    s
}

fn scalars() -> serde_json::Value {
    serde_json::from_str(
        &std::fs::read_to_string(data("optimization_inputs_scalars.json")).expect("json"),
    )
    .expect("json")
}

fn f64s(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

/// mrcal's stored camera (full-precision intrinsics from `optimization_inputs`).
fn mrcal_camera() -> Camera {
    let k = f64s(&scalars()["intrinsics"]);
    Camera {
        lens: AnyLens::OpenCv(OpenCv::new(k[0], k[1], k[2], k[3], k[4..].to_vec()).expect("lens")),
        width_px: W,
        height_px: H,
    }
}

/// mrcal's `valid_intrinsics_region` polygon, px.
fn valid_region() -> Vec<[f64; 2]> {
    std::fs::read_to_string(data("valid_intrinsics_region.vnl"))
        .expect("region")
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .map(|l| {
            let v: Vec<f64> = l
                .split_whitespace()
                .map(|t| t.parse().expect("number"))
                .collect();
            [v[0], v[1]]
        })
        .collect()
}

/// Even-odd point-in-polygon test.
fn inside(poly: &[[f64; 2]], q: [f64; 2]) -> bool {
    let mut c = false;
    let n = poly.len();
    for i in 0..n {
        let (a, b) = (poly[i], poly[(i + n - 1) % n]);
        if (a[1] > q[1]) != (b[1] > q[1])
            && q[0] < (b[0] - a[0]) * (q[1] - a[1]) / (b[1] - a[1]) + a[0]
        {
            c = !c;
        }
    }
    c
}

/// Max and mean projection difference over the grid points inside the valid region.
fn region_stats(c: &Comparison, poly: &[[f64; 2]]) -> (f64, f64, usize) {
    let d: Vec<f64> = c
        .points
        .iter()
        .filter(|p| inside(poly, p.q))
        .filter_map(|p| p.diff_len())
        .collect();
    let max = d.iter().copied().fold(0.0, f64::max);
    (max, d.iter().sum::<f64>() / d.len() as f64, d.len())
}

fn input(board_warp: bool) -> (CalibrationInput, usize, usize) {
    let obs = read_mrcal_observations(
        &read_bz2("observations_board.vnl.bz2"),
        "observations_board.vnl",
        10,
        10,
        1.0,
    )
    .expect("observations");
    let input = CalibrationInput {
        model: ModelFamily::OpenCv(8),
        width_px: W,
        height_px: H,
        images: obs.images,
        object_points: mrcal_board_points(10, 10, SPACING_M),
        options: CalibrationOptions {
            board_warp,
            eliminate_poses: true,
            ..CalibrationOptions::default()
        },
    };
    (input, obs.corners, obs.outliers)
}

fn solve(board_warp: bool) -> CalibrationOutput {
    let (input, _, _) = input(board_warp);
    let t = std::time::Instant::now();
    let out = calibrate(&input).expect("calibration");
    eprintln!(
        "figueroa (warp {board_warp}): {:.2} s, {} iterations, {}, rms {:.4} px, warp {:?}",
        t.elapsed().as_secs_f64(),
        out.summary.iterations,
        out.summary.message,
        out.rms_reprojection_px,
        out.board_warp
    );
    out
}

/// The data, the warp formula, the weights and our OPENCV8 projection agree with mrcal's stored
/// solve: reprojecting every inlier corner with mrcal's intrinsics, board poses and warp gives
/// the weighted RMS sqrt(Σw²|e|²/2N) = 0.5513 px computed independently in the source README
/// (0.988 px without the warp).
#[test]
fn stored_solution_reprojects_with_the_warp() {
    let (input, corners, outliers) = input(true);
    assert_eq!((input.images.len(), corners, outliers), (186, 18600, 3));
    let cam = mrcal_camera();
    let warp = f64s(&scalars()["calobject_warp"]);
    let frames: Vec<Vec<f64>> = read_bz2("frames_rt_toref.vnl.bz2")
        .lines()
        .filter(|l| !l.starts_with('#'))
        .map(|l| {
            l.split_whitespace()
                .skip(1)
                .map(|t| t.parse().expect("number"))
                .collect()
        })
        .collect();
    assert_eq!(frames.len(), 186);
    let board = mrcal_board_points(10, 10, SPACING_M);
    let range = [0.0, 9.0 * SPACING_M];
    let rms = |w: [f64; 2]| {
        let (mut ss, mut n) = (0.0, 0usize);
        for (im, f) in input.images.iter().zip(&frames) {
            let rot = rotation_from_angle_axis(&Vector3::new(f[0], f[1], f[2]));
            let t = Vector3::new(f[3], f[4], f[5]);
            for o in &im.observations {
                let p = board[o.label as usize].xyz;
                let k = warp_factors(p[0], p[1], range, range);
                let x = Vector3::new(p[0], p[1], w[0] * k[0] + w[1] * k[1]);
                let q = cam.lens.project(&(rot * x + t)).expect("projects");
                let wt = 1.0 / o.sigma_px;
                ss += wt * wt * ((q.x - o.x_px).powi(2) + (q.y - o.y_px).powi(2));
                n += 1;
            }
        }
        assert_eq!(n, 18597);
        (ss / (2.0 * n as f64)).sqrt()
    };
    let with = rms([warp[0], warp[1]]);
    let flat = rms([0.0, 0.0]);
    eprintln!("stored solution: weighted rms {with:.5} px (flat board {flat:.4} px)");
    assert!((with - 0.5513).abs() < 5e-5, "{with}");
    assert!((flat - 0.988).abs() < 1e-3, "{flat}");
}

/// From no initial guess (Zhang's method, distortion 0) to mrcal's solution: with the board
/// warp and the weights, the projection difference to mrcal's stored intrinsics is ≤ 0.1 px
/// over mrcal's valid-intrinsics region, and the warp matches mrcal's.
#[test]
fn calibration_from_scratch_reproduces_mrcal() {
    let out = solve(true);
    let cmp = compare(&mrcal_camera(), &out.camera, &CompareOptions::default()).expect("compare");
    let poly = valid_region();
    let (max, mean, n) = region_stats(&cmp, &poly);
    eprintln!(
        "vs mrcal: valid region max {max:.4} mean {mean:.4} px over {n} grid points; whole imager max {:.4} mean {:.4}",
        cmp.max_px, cmp.mean_px
    );
    eprintln!("intrinsics: {:?}", out.camera.lens.params());
    assert!(n > 1500, "{n}");
    assert!(max <= 0.1, "{max}");
    // mrcal's own solve of the same problem without its regularisation (mrcal_resolved.json,
    // frozen by gen_unregularized.py): the same minimum as ours, over the whole imager; the
    // stored solution differs from it by mrcal's light regularisation (docs/figueroa.md).
    let resolved: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(data("mrcal_resolved.json")).expect("json"))
            .expect("json");
    let unreg = &resolved["solves"]["unregularized"];
    let k = f64s(&unreg["intrinsics"]);
    let unreg_cam = Camera {
        lens: AnyLens::OpenCv(OpenCv::new(k[0], k[1], k[2], k[3], k[4..].to_vec()).expect("lens")),
        width_px: W,
        height_px: H,
    };
    let c2 = compare(&unreg_cam, &out.camera, &CompareOptions::default()).expect("compare");
    eprintln!(
        "vs mrcal without regularisation: whole imager max {:.5} mean {:.5} px",
        c2.max_px, c2.mean_px
    );
    assert!(c2.max_px <= 0.005, "{}", c2.max_px);
    let w = out.board_warp.expect("warp").value;
    let mw = f64s(&scalars()["calobject_warp"]);
    eprintln!("warp {w:?} vs mrcal {mw:?}");
    for k in 0..2 {
        assert!((w[k] - mw[k]).abs() < 0.02 * mw[k].abs(), "{w:?}");
    }
}

/// The warped-board residual's analytic Jacobians (intrinsics, pose, warp) against central
/// finite differences, at mrcal's solution for one corner of one view.
#[test]
fn warped_board_residual_jacobians_match_finite_differences() {
    use boresight::adjust::{Jacobians, Residual};
    use boresight::calib::residual::WarpedBoardReprojection;
    let cam = mrcal_camera();
    let intr = cam.lens.params();
    let pose = vec![0.568, 1.352, 0.241, 0.325, -0.648, 0.636];
    let warp = vec![-0.00104, 0.000525];
    let x0 = Vector3::new(3.0 * SPACING_M, 7.0 * SPACING_M, 0.0);
    let f = warp_factors(x0.x, x0.y, [0.0, 9.0 * SPACING_M], [0.0, 9.0 * SPACING_M]);
    let res = WarpedBoardReprojection::new(cam.lens.clone(), [1000.0, 2000.0], x0, f);
    let sizes = res.block_sizes();
    assert_eq!(sizes, vec![12, 6, 2]);
    let mut buf = vec![0.0; 2 * 20];
    let mut r = [0.0; 2];
    {
        let mut jac = Jacobians::new(&mut buf, &sizes, 2).expect("jac");
        assert!(res.evaluate(&[&intr, &pose, &warp], &mut r, Some(&mut jac)));
    }
    let blocks = [intr.clone(), pose.clone(), warp.clone()];
    let mut off = 0;
    for (b, n) in sizes.iter().enumerate() {
        for c in 0..*n {
            let h = 1e-6 * blocks[b][c].abs().max(1e-3);
            let eval = |d: f64| {
                let mut p = blocks.clone();
                p[b][c] += d;
                let mut out = [0.0; 2];
                assert!(res.evaluate(&[&p[0], &p[1], &p[2]], &mut out, None));
                out
            };
            let (a, z) = (eval(h), eval(-h));
            for row in 0..2 {
                let fd = (a[row] - z[row]) / (2.0 * h);
                let an = buf[off + row * n + c];
                assert!(
                    (fd - an).abs() <= 1e-5 * an.abs().max(1.0),
                    "block {b} param {c} row {row}: fd {fd} analytic {an}"
                );
            }
        }
        off += 2 * n;
    }
}

/// `eliminate_poses` (poses in the Schur complement) changes only the linear algebra: on
/// OpenCV's left chessboard set (702 corners, OPENCV5) the intrinsics, their σ and the pose σ
/// equal those of the default solve, and correlations are listed among the intrinsics only.
#[test]
fn eliminating_poses_gives_the_same_solution_and_sigmas() {
    let left = super::left_set::left_set_input(0.2);
    let run = |eliminate_poses: bool| {
        calibrate(&CalibrationInput {
            options: CalibrationOptions {
                eliminate_poses,
                correlation_threshold: 0.5,
                ..CalibrationOptions::default()
            },
            ..left.clone()
        })
        .expect("calibration")
    };
    let (a, b) = (run(false), run(true));
    assert_eq!(b.summary.reduced_system_size, 9);
    assert_eq!(a.summary.reduced_system_size, 9 + 13 * 6);
    for (p, q) in a.intrinsics.iter().zip(&b.intrinsics) {
        assert!(
            (p.value - q.value).abs() <= 1e-7 * p.value.abs().max(1.0),
            "{p:?} {q:?}"
        );
        let (sp, sq) = (p.sigma.expect("σ"), q.sigma.expect("σ"));
        assert!((sp - sq).abs() <= 1e-6 * sp, "{p:?} {q:?}");
    }
    for (p, q) in a.poses.iter().zip(&b.poses) {
        for k in 0..6 {
            assert!(p.sigma[k] > 0.0);
            assert!(
                (p.sigma[k] - q.sigma[k]).abs() <= 1e-6 * p.sigma[k],
                "{} {k}: {} {}",
                p.name,
                p.sigma[k],
                q.sigma[k]
            );
        }
    }
    assert!((a.sigma0 - b.sigma0).abs() < 1e-9);
    assert!(a
        .high_correlations
        .iter()
        .any(|c| c.a.starts_with("image") || c.b.starts_with("image")));
    assert!(!b
        .high_correlations
        .iter()
        .any(|c| c.a.starts_with("image") || c.b.starts_with("image")));
}
