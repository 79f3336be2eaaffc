//! Live cross-checks of our calibration against the OpenCV library (feature `opencv`), on the
//! same observations: `calibrateCamera` (planar board with `flags = 0`; a non-planar cage
//! with `CALIB_USE_INTRINSIC_GUESS`, which OpenCV requires for non-planar rigs),
//! `fisheye::calibrate`, and `solvePnP(SOLVEPNP_ITERATIVE)` against our single-image
//! resection [`boresight::calib::resect`].
//!
//! Criteria (issue 7): the RMS `sqrt(Σ|e|²/N_points)` equal to 1e-4 px, every intrinsic
//! within 0.1 σ (our a-posteriori σ). Both sides minimise the same cost on the same
//! (`f32`-rounded, see `xcheck_data`) numbers, so a larger gap means one of the two stopped
//! early or found another minimum. What we found is written up in `docs/cross-checks.md`.

use super::xcheck_data::{
    board_points, cage_points, correspondences, opencv_left_input, views, Rng, Scene,
};
use boresight::calib::{
    calibrate, resect, CalibrationInput, CalibrationOutput, ModelFamily, ObjectPoint, Observation,
    PointStatus,
};
use boresight::camera::{AnyLens, KannalaBrandt, LensModel, OpenCv};
use boresight::geom::rotation_from_angle_axis;
use nalgebra::Vector3;
use opencv::calib3d;
use opencv::core::{
    self, Mat, Point2d, Point2f, Point3d, Point3f, Size, TermCriteria, Vec3d, Vector,
};
use opencv::prelude::*;

/// What an OpenCV calibration returns.
struct CvCalibration {
    rms: f64,
    /// fx, fy, cx, cy, then the distortion coefficients (OpenCV's order).
    params: Vec<f64>,
    rvecs: Vec<[f64; 3]>,
    tvecs: Vec<[f64; 3]>,
}

fn criteria(max_count: i32) -> TermCriteria {
    TermCriteria::new(
        core::TermCriteria_COUNT + core::TermCriteria_EPS,
        max_count,
        f64::EPSILON,
    )
    .expect("criteria")
}

fn k_mat(k: [f64; 4]) -> Mat {
    Mat::from_slice_2d(&[[k[0], 0.0, k[2]], [0.0, k[1], k[3]], [0.0, 0.0, 1.0]]).expect("K")
}

fn k_of(m: &Mat) -> [f64; 4] {
    let at = |r, c| *m.at_2d::<f64>(r, c).expect("K element");
    assert!(at(0, 1).abs() < 1e-12, "skew {}", at(0, 1));
    [at(0, 0), at(1, 1), at(0, 2), at(1, 2)]
}

fn vec3s(v: &Vector<Vec3d>) -> Vec<[f64; 3]> {
    v.iter().map(|x| [x[0], x[1], x[2]]).collect()
}

/// `cv::calibrateCamera` on the observations of `input` (`Point3f`/`Point2f`, as OpenCV
/// converts anyway), 5 distortion coefficients.
fn cv_calibrate_camera(input: &CalibrationInput, flags: i32, k0: [f64; 4]) -> CvCalibration {
    let corr = correspondences(input);
    let obj: Vector<Vector<Point3f>> = corr
        .iter()
        .map(|im| {
            im.iter()
                .map(|(x, _)| Point3f::new(x[0] as f32, x[1] as f32, x[2] as f32))
                .collect()
        })
        .collect();
    let img: Vector<Vector<Point2f>> = corr
        .iter()
        .map(|im| {
            im.iter()
                .map(|(_, q)| Point2f::new(q[0] as f32, q[1] as f32))
                .collect()
        })
        .collect();
    let mut k = k_mat(k0);
    let mut dist = Mat::from_slice(&[0.0f64; 5])
        .expect("dist")
        .try_clone()
        .expect("dist");
    let mut rvecs = Vector::<Vec3d>::new();
    let mut tvecs = Vector::<Vec3d>::new();
    let rms = calib3d::calibrate_camera(
        &obj,
        &img,
        Size::new(input.width_px as i32, input.height_px as i32),
        &mut k,
        &mut dist,
        &mut rvecs,
        &mut tvecs,
        flags,
        criteria(200),
    )
    .expect("cv::calibrateCamera");
    let mut params = k_of(&k).to_vec();
    for i in 0..5 {
        params.push(*dist.at::<f64>(i).expect("dist"));
    }
    CvCalibration {
        rms,
        params,
        rvecs: vec3s(&rvecs),
        tvecs: vec3s(&tvecs),
    }
}

/// `cv::fisheye::calibrate` (`CALIB_RECOMPUTE_EXTRINSIC | CALIB_FIX_SKEW`: our Kannala–Brandt
/// model has no skew) on the observations of `input`.
fn cv_fisheye_calibrate(input: &CalibrationInput) -> CvCalibration {
    let corr = correspondences(input);
    // OpenCV has no vector<vector<Point2d>> binding here: one 1×N two-channel Mat per view.
    let obj: Vector<Mat> = corr
        .iter()
        .map(|im| {
            let v: Vec<Point3d> = im
                .iter()
                .map(|(x, _)| Point3d::new(x[0], x[1], x[2]))
                .collect();
            Mat::from_slice(&v).expect("obj").try_clone().expect("obj")
        })
        .collect();
    let img: Vector<Mat> = corr
        .iter()
        .map(|im| {
            let v: Vec<Point2d> = im.iter().map(|(_, q)| Point2d::new(q[0], q[1])).collect();
            Mat::from_slice(&v).expect("img").try_clone().expect("img")
        })
        .collect();
    let mut k = Mat::default();
    let mut d = Mat::default();
    let mut rvecs = Vector::<Vec3d>::new();
    let mut tvecs = Vector::<Vec3d>::new();
    let rms = calib3d::calibrate(
        &obj,
        &img,
        Size::new(input.width_px as i32, input.height_px as i32),
        &mut k,
        &mut d,
        &mut rvecs,
        &mut tvecs,
        calib3d::Fisheye_CALIB_RECOMPUTE_EXTRINSIC | calib3d::Fisheye_CALIB_FIX_SKEW,
        criteria(500),
    )
    .expect("cv::fisheye::calibrate");
    let mut params = k_of(&k).to_vec();
    for i in 0..4 {
        params.push(*d.at::<f64>(i).expect("D"));
    }
    CvCalibration {
        rms,
        params,
        rvecs: vec3s(&rvecs),
        tvecs: vec3s(&tvecs),
    }
}

/// Asserts equal RMS (1e-4 px) and every intrinsic within 0.1 σ of ours; prints the table.
/// Returns the largest |Δ|/σ.
fn assert_agree(case: &str, ours: &CalibrationOutput, cv: &CvCalibration) -> f64 {
    println!(
        "{case}: RMS ours {:.9} px, OpenCV {:.9} px ({} iterations, {})",
        ours.rms_reprojection_px, cv.rms, ours.summary.iterations, ours.summary.message
    );
    assert!(ours.summary.converged(), "{case}: {}", ours.summary.message);
    assert_eq!(ours.intrinsics.len(), cv.params.len(), "{case}");
    let mut worst = 0.0f64;
    for (p, c) in ours.intrinsics.iter().zip(&cv.params) {
        let s = p.sigma.expect("free parameter");
        let z = (p.value - c) / s;
        println!(
            "  {:>3} ours {:>+.9e} ± {:.3e}, OpenCV {:>+.9e}: {:+.2e} σ",
            p.name, p.value, s, c, z
        );
        worst = worst.max(z.abs());
    }
    assert!(
        (ours.rms_reprojection_px - cv.rms).abs() < 1e-4,
        "{case}: RMS ours {} vs OpenCV {}",
        ours.rms_reprojection_px,
        cv.rms
    );
    assert!(worst < 0.1, "{case}: an intrinsic differs by {worst} σ");
    // Poses: the same minimum, so the same poses (loosely: 1e-3 rad, 1e-3 of the distance).
    for (i, (p, (r, t))) in ours
        .poses
        .iter()
        .zip(cv.rvecs.iter().zip(&cv.tvecs))
        .enumerate()
    {
        let dr = rotation_from_angle_axis(&Vector3::from(p.rvec_rad)).transpose()
            * rotation_from_angle_axis(&Vector3::from(*r));
        let angle = ((dr.trace() - 1.0) / 2.0).clamp(-1.0, 1.0).acos();
        let dt = (Vector3::from(p.t) - Vector3::from(*t)).norm();
        assert!(
            angle < 1e-3,
            "{case}: image {i} rotation differs by {angle} rad"
        );
        assert!(
            dt < 1e-3 * Vector3::from(*t).norm(),
            "{case}: image {i} t differs by {dt}"
        );
    }
    worst
}

fn opencv5_truth() -> AnyLens {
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

/// Planar board, OpenCV 5 model, `flags = 0` on both sides (Zhang initialisation each).
#[test]
fn calibrate_camera_planar_board_agrees() {
    let scene = Scene {
        truth: opencv5_truth(),
        width_px: 1280,
        height_px: 960,
        sigma_px: 0.25,
        margin_px: 5.0,
    };
    for seed in [11u64, 12] {
        let input = views(
            &scene,
            &board_points(10, 7, 0.04),
            12,
            (0.35, 0.7),
            0.12,
            0.6,
            seed,
        );
        let ours = calibrate(&input).expect("calibrate");
        let cv = cv_calibrate_camera(&input, 0, [0.0; 4]);
        assert_agree(&format!("board seed {seed}"), &ours, &cv);
    }
}

/// Non-planar cage: OpenCV needs `CALIB_USE_INTRINSIC_GUESS`; it starts from a guess 3 %
/// off, we from our own DLT.
#[test]
fn calibrate_camera_nonplanar_cage_with_intrinsic_guess_agrees() {
    let scene = Scene {
        truth: opencv5_truth(),
        width_px: 1280,
        height_px: 960,
        sigma_px: 0.3,
        margin_px: 5.0,
    };
    let input = views(&scene, &cage_points(), 10, (2.0, 3.0), 0.08, 0.5, 21);
    let ours = calibrate(&input).expect("calibrate");
    let guess = [820.0 * 1.03, 815.0 * 0.97, 640.0, 480.0];
    let cv = cv_calibrate_camera(&input, calib3d::CALIB_USE_INTRINSIC_GUESS, guess);
    assert_agree("cage", &ours, &cv);
}

/// Kannala–Brandt fisheye, fields of view up to ~70° off axis.
#[test]
fn fisheye_calibrate_agrees() {
    let scene = Scene {
        truth: AnyLens::KannalaBrandt(
            KannalaBrandt::new(310.0, 312.0, 642.0, 481.0, [0.021, -0.012, 0.004, -0.0009])
                .expect("lens"),
        ),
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
    let ours = calibrate(&input).expect("calibrate");
    let cv = cv_fisheye_calibrate(&input);
    assert_agree("fisheye", &ours, &cv);
}

/// The OpenCV left chessboard set (real images, OpenCV's frozen corners): live
/// `calibrateCamera(flags = 0)` and `fisheye::calibrate`, against ours.
#[test]
fn calibrate_camera_and_fisheye_on_the_left_set_agree() {
    let input = opencv_left_input();
    let ours = calibrate(&input).expect("calibrate");
    let cv = cv_calibrate_camera(&input, 0, [0.0; 4]);
    assert_agree("left set opencv5", &ours, &cv);
    let mut fish = input.clone();
    fish.model = ModelFamily::KannalaBrandt;
    let ours = calibrate(&fish).expect("calibrate fisheye");
    let cv = cv_fisheye_calibrate(&fish);
    assert_agree("left set fisheye", &ours, &cv);
}

/// `solvePnP(SOLVEPNP_ITERATIVE)` against [`resect`] with the true lens fixed, on random
/// planar (homography start) and non-planar (DLT start) cases with 0.3 px noise: the same
/// pose (1e-6 rad, 1e-6 of the distance) and the same RMS (1e-6 px, ours never worse).
#[test]
fn solve_pnp_agrees_with_resection() {
    let lens = opencv5_truth();
    let AnyLens::OpenCv(cvl) = &lens else {
        unreachable!()
    };
    let k = k_mat([cvl.fx, cvl.fy, cvl.cx, cvl.cy]);
    let dist = Vector::<f64>::from_slice(&cvl.dist);
    let scene = Scene {
        truth: lens.clone(),
        width_px: 1280,
        height_px: 960,
        sigma_px: 0.3,
        margin_px: 5.0,
    };
    let mut rng = Rng(77);
    let mut n = 0;
    let (mut max_angle, mut max_dt, mut max_drms) = (0.0f64, 0.0f64, 0.0f64);
    for (kind, points, dist_range) in [
        ("planar", board_points(8, 6, 0.05), (0.4, 1.2)),
        ("non-planar", cage_points(), (3.0, 6.0)),
    ] {
        let input = views(&scene, &points, 20, dist_range, 0.15, 0.8, 1000 + n);
        for im in &input.images {
            // A random subset of at least 8 points.
            let obs: Vec<Observation> = im
                .observations
                .iter()
                .filter(|_| rng.uniform() < 0.7)
                .copied()
                .collect();
            if obs.len() < 8 {
                continue;
            }
            let pts: Vec<ObjectPoint> = obs
                .iter()
                .map(|o| *points.iter().find(|p| p.label == o.label).expect("label"))
                .collect();
            let ours = resect(&lens, &pts, &obs).expect("resect");
            let obj: Vector<Point3d> = pts
                .iter()
                .map(|p| Point3d::new(p.xyz[0], p.xyz[1], p.xyz[2]))
                .collect();
            let img: Vector<Point2d> = obs.iter().map(|o| Point2d::new(o.x_px, o.y_px)).collect();
            let mut rv = Mat::default();
            let mut tv = Mat::default();
            let ok = calib3d::solve_pnp(
                &obj,
                &img,
                &k,
                &dist,
                &mut rv,
                &mut tv,
                false,
                calib3d::SOLVEPNP_ITERATIVE,
            )
            .expect("cv::solvePnP");
            assert!(ok);
            let g = |m: &Mat, i| *m.at::<f64>(i).expect("vec");
            let r_cv = Vector3::new(g(&rv, 0), g(&rv, 1), g(&rv, 2));
            let t_cv = Vector3::new(g(&tv, 0), g(&tv, 1), g(&tv, 2));
            // OpenCV's RMS, through our model (equal to projectPoints to 1e-8 px, opencv_live).
            let rot = rotation_from_angle_axis(&r_cv);
            let ss: f64 = pts
                .iter()
                .zip(&obs)
                .map(|(p, o)| {
                    let q = lens
                        .project(&(rot * Vector3::from(p.xyz) + t_cv))
                        .expect("project");
                    (q.x - o.x_px).powi(2) + (q.y - o.y_px).powi(2)
                })
                .sum();
            let rms_cv = (ss / obs.len() as f64).sqrt();
            let dr =
                (rotation_from_angle_axis(&Vector3::from(ours.rvec_rad)).transpose() * rot).trace();
            let angle = ((dr - 1.0) / 2.0).clamp(-1.0, 1.0).acos();
            let dt = (Vector3::from(ours.t) - t_cv).norm() / t_cv.norm();
            assert!(
                ours.rms_reprojection_px <= rms_cv + 1e-9
                    && rms_cv - ours.rms_reprojection_px < 1e-6,
                "{kind} {}: RMS ours {} OpenCV {rms_cv}",
                im.name,
                ours.rms_reprojection_px
            );
            assert!(
                angle < 1e-6 && dt < 1e-6,
                "{kind} {}: Δangle {angle} rad, Δt {dt}",
                im.name
            );
            assert!(ours.summary.converged(), "{}", ours.summary.message);
            max_angle = max_angle.max(angle);
            max_dt = max_dt.max(dt);
            max_drms = max_drms.max(rms_cv - ours.rms_reprojection_px);
            n += 1;
        }
    }
    assert!(n >= 30, "only {n} cases");
    println!(
        "solvePnP vs resect, {n} cases: max rotation difference {max_angle:.2e} rad, max relative t difference {max_dt:.2e}, max RMS(OpenCV) - RMS(ours) {max_drms:.2e} px"
    );
    // Labels that are not object points are an error, not a silent skip.
    let pts = board_points(4, 3, 1.0);
    let obs: Vec<Observation> = (0..12u64)
        .map(|l| Observation {
            label: l + 100,
            x_px: 1.0,
            y_px: 1.0,
            sigma_px: 1.0,
        })
        .collect();
    assert!(resect(&lens, &pts, &obs).is_err());
    let unknown: Vec<ObjectPoint> = pts
        .iter()
        .map(|p| ObjectPoint {
            status: PointStatus::Unknown,
            ..*p
        })
        .collect();
    let obs: Vec<Observation> = pts
        .iter()
        .map(|p| Observation {
            label: p.label,
            x_px: 1.0,
            y_px: 1.0,
            sigma_px: 1.0,
        })
        .collect();
    assert!(
        resect(&lens, &unknown, &obs).is_err(),
        "unknown points cannot resect"
    );
}
