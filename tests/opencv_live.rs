//! Live cross-checks against the OpenCV library (feature `opencv`): fresh random lenses and
//! points (seeded), compared with `projectPoints`, `fisheye::projectPoints`,
//! `undistortPointsIter` / `fisheye::undistortPoints` run to full convergence, and `Rodrigues`.

use boresight::camera::{KannalaBrandt, LensModel, OpenCv, UnprojectError};
use nalgebra::{Point2, Rotation3, Vector3};
use opencv::calib3d;
use opencv::core::{self, Mat, Point2d, Point3d, TermCriteria, Vector};
use opencv::prelude::*;

/// A small deterministic generator (64-bit LCG).
struct Lcg(u64);
impl Lcg {
    fn uniform(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }
}

fn k_mat(fx: f64, fy: f64, cx: f64, cy: f64) -> Mat {
    Mat::from_slice_2d(&[[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]]).expect("K")
}

fn full_convergence() -> TermCriteria {
    TermCriteria::new(
        core::TermCriteria_COUNT + core::TermCriteria_EPS,
        200,
        1e-15,
    )
    .expect("criteria")
}

fn random_lens(rng: &mut Lcg, n: usize) -> OpenCv {
    let mut d = vec![
        rng.range(-0.3, 0.1),
        rng.range(-0.05, 0.1),
        rng.range(-1e-3, 1e-3),
        rng.range(-1e-3, 1e-3),
        rng.range(-0.02, 0.02),
        rng.range(-0.05, 0.05),
        rng.range(-0.02, 0.02),
        rng.range(-0.01, 0.01),
        rng.range(-1e-3, 1e-3),
        rng.range(-1e-4, 1e-4),
        rng.range(-1e-3, 1e-3),
        rng.range(-1e-4, 1e-4),
        rng.range(-0.02, 0.02),
        rng.range(-0.02, 0.02),
    ];
    d.truncate(n);
    let (w, h) = (rng.range(1000.0, 4000.0), rng.range(800.0, 3000.0));
    OpenCv::new(
        rng.range(0.8, 1.5) * w,
        rng.range(0.8, 1.5) * w,
        w / 2.0 + rng.range(-20.0, 20.0),
        h / 2.0 + rng.range(-20.0, 20.0),
        d,
    )
    .expect("lens")
}

#[test]
fn project_points_all_coefficient_counts_match_live_opencv() {
    let mut rng = Lcg(0x5eed_0001);
    let mut n_jac = 0;
    for round in 0..10 {
        for n in [4, 5, 8, 12, 14] {
            let lens = random_lens(&mut rng, n);
            let pts: Vec<Vector3<f64>> = (0..30)
                .map(|_| {
                    let z = rng.range(0.5, 30.0);
                    Vector3::new(rng.range(-0.6, 0.6) * z, rng.range(-0.5, 0.5) * z, z)
                })
                .collect();
            let obj: Vector<Point3d> = pts.iter().map(|p| Point3d::new(p.x, p.y, p.z)).collect();
            let zero = Vector::<f64>::from_slice(&[0.0, 0.0, 0.0]);
            let dist = Vector::<f64>::from_slice(&lens.dist);
            let mut img = Vector::<Point2d>::new();
            let mut jac = Mat::default();
            calib3d::project_points(
                &obj,
                &zero,
                &zero,
                &k_mat(lens.fx, lens.fy, lens.cx, lens.cy),
                &dist,
                &mut img,
                &mut jac,
                0.0,
            )
            .expect("cv::projectPoints");
            for (i, p) in pts.iter().enumerate() {
                let j = lens.project_jacobians(p).expect("project");
                let cv = img.get(i).expect("point");
                let d = (j.q_px.x - cv.x).hypot(j.q_px.y - cv.y);
                assert!(d <= 1e-8, "round {round} n {n} point {i}: {d} px");
                for r in 0..2 {
                    let row = (2 * i + r) as i32;
                    // Columns: r1 r2 r3 t1 t2 t3 fx fy cx cy dist...; d q/d t = d q/d p here.
                    for k in 0..3 {
                        let c = *jac.at_2d::<f64>(row, 3 + k as i32).expect("jac");
                        let ours = j.dq_dp[(r, k)];
                        assert!((ours - c).abs() <= 1e-7 * c.abs().max(1.0), "dq/dp {k}");
                    }
                    for k in 0..4 + n {
                        let c = *jac.at_2d::<f64>(row, 6 + k as i32).expect("jac");
                        let ours = j.dq_dparams[(r, k)];
                        assert!(
                            (ours - c).abs() <= 1e-7 * c.abs().max(1.0),
                            "n {n} point {i} row {r} param {}: ours {ours} vs cv {c}",
                            lens.param_specs()[k].name
                        );
                        n_jac += 1;
                    }
                }
            }
        }
    }
    assert!(n_jac > 10_000);
}

#[test]
fn undistort_points_iter_matches_our_unprojection() {
    let mut rng = Lcg(0x5eed_0002);
    let mut n_cmp = 0;
    let mut n_refused = 0;
    for _ in 0..10 {
        for n in [4, 5, 8, 12, 14] {
            let lens = random_lens(&mut rng, n);
            let pix: Vec<Point2<f64>> = (0..40)
                .map(|_| {
                    Point2::new(
                        lens.cx + rng.range(-0.55, 0.55) * lens.fx,
                        lens.cy + rng.range(-0.45, 0.45) * lens.fy,
                    )
                })
                .collect();
            let src: Vector<Point2d> = pix.iter().map(|q| Point2d::new(q.x, q.y)).collect();
            let mut dst = Vector::<Point2d>::new();
            calib3d::undistort_points_iter(
                &src,
                &mut dst,
                &k_mat(lens.fx, lens.fy, lens.cx, lens.cy),
                &Vector::<f64>::from_slice(&lens.dist),
                &core::no_array(),
                &core::no_array(),
                full_convergence(),
            )
            .expect("cv::undistortPointsIter");
            for (i, q) in pix.iter().enumerate() {
                let cv = dst.get(i).expect("point");
                let ours = match lens.unproject(q) {
                    Ok(n) => n,
                    Err(UnprojectError::OutsideValidRegion { .. }) => {
                        // Then OpenCV's answer must not be a valid preimage either.
                        let cv_back = lens.project(&Vector3::new(cv.x, cv.y, 1.0));
                        let monotonic = lens.monotonic_radius().unwrap_or(f64::INFINITY);
                        if let Ok(b) = cv_back {
                            assert!(
                                (b - q).norm() > 1e-6 || cv.x.hypot(cv.y) > monotonic,
                                "n {n} pixel {i}: refused, but OpenCV found a valid ray"
                            );
                        }
                        n_refused += 1;
                        continue;
                    }
                    Err(e) => panic!("n {n} pixel {i}: {e}"),
                };
                let back = lens
                    .project(&Vector3::new(ours.x, ours.y, 1.0))
                    .expect("project");
                assert!(
                    (back - q).norm() < 1e-8,
                    "ours does not reproject: {}",
                    (back - q).norm()
                );
                // Use OpenCV's answer as reference only where it converged.
                let cv_back = lens
                    .project(&Vector3::new(cv.x, cv.y, 1.0))
                    .expect("project");
                if (cv_back - q).norm() < 1e-9 {
                    let d = (ours.x - cv.x).hypot(ours.y - cv.y);
                    assert!(d <= 1e-10, "n {n} pixel {i}: {d}");
                    n_cmp += 1;
                }
            }
        }
    }
    assert!(n_cmp > 1500, "only {n_cmp} converged OpenCV references");
    assert!(n_refused < 100, "{n_refused} pixels refused");
}

#[test]
fn fisheye_project_and_undistort_match_live_opencv() {
    let mut rng = Lcg(0x5eed_0003);
    let mut n_un = 0;
    for _ in 0..20 {
        let k = [
            rng.range(-0.05, 0.05),
            rng.range(-0.02, 0.02),
            rng.range(-5e-3, 5e-3),
            rng.range(-1e-3, 1e-3),
        ];
        let lens = KannalaBrandt::new(
            rng.range(300.0, 600.0),
            rng.range(300.0, 600.0),
            rng.range(600.0, 700.0),
            rng.range(480.0, 540.0),
            k,
        )
        .expect("lens");
        let pts: Vec<Vector3<f64>> = (0..30)
            .map(|_| {
                let theta = rng.range(0.0, 1.45);
                let phi = rng.range(0.0, std::f64::consts::TAU);
                let d = rng.range(0.5, 20.0);
                Vector3::new(
                    d * theta.sin() * phi.cos(),
                    d * theta.sin() * phi.sin(),
                    d * theta.cos(),
                )
            })
            .collect();
        let obj: Vector<Point3d> = pts.iter().map(|p| Point3d::new(p.x, p.y, p.z)).collect();
        let zero = Vector::<f64>::from_slice(&[0.0, 0.0, 0.0]);
        let kk = k_mat(lens.fx, lens.fy, lens.cx, lens.cy);
        let d = Vector::<f64>::from_slice(&lens.k);
        let mut img = Vector::<Point2d>::new();
        let mut jac = Mat::default();
        calib3d::fisheye_project_points_vec(&obj, &mut img, &zero, &zero, &kk, &d, 0.0, &mut jac)
            .expect("cv::fisheye::projectPoints");
        for (i, p) in pts.iter().enumerate() {
            let j = lens.project_jacobians(p).expect("project");
            let cv = img.get(i).expect("point");
            assert!(
                (j.q_px.x - cv.x).hypot(j.q_px.y - cv.y) <= 1e-8,
                "point {i}"
            );
            for r in 0..2 {
                let row = (2 * i + r) as i32;
                // Columns: fx fy cx cy k1..k4 r1 r2 r3 t1 t2 t3 alpha.
                for c in 0..8 {
                    let v = *jac.at_2d::<f64>(row, c as i32).expect("jac");
                    assert!((j.dq_dparams[(r, c)] - v).abs() <= 1e-7 * v.abs().max(1.0));
                }
                for c in 0..3 {
                    let v = *jac.at_2d::<f64>(row, 11 + c as i32).expect("jac");
                    assert!((j.dq_dp[(r, c)] - v).abs() <= 1e-7 * v.abs().max(1.0));
                }
            }
        }
        // Undistortion of the projected pixels, OpenCV run to full convergence.
        let mut und = Vector::<Point2d>::new();
        calib3d::fisheye_undistort_points(
            &img,
            &mut und,
            &kk,
            &d,
            &core::no_array(),
            &core::no_array(),
            full_convergence(),
        )
        .expect("cv::fisheye::undistortPoints");
        for (i, p) in pts.iter().enumerate() {
            let q = img.get(i).expect("pixel");
            let ours = lens.unproject(&Point2::new(q.x, q.y)).expect("unproject");
            let truth = Point2::new(p.x / p.z, p.y / p.z);
            let scale = 1.0 + truth.coords.norm_squared();
            assert!(
                (ours - truth).norm() <= 1e-10 * scale,
                "point {i}: vs truth"
            );
            let cv = und.get(i).expect("point");
            let cvp = Point2::new(cv.x, cv.y);
            if (cvp - truth).norm() <= 1e-10 * scale {
                assert!((ours - cvp).norm() <= 2e-10 * scale, "point {i}: vs OpenCV");
                n_un += 1;
            }
        }
    }
    assert!(
        n_un > 300,
        "only {n_un} converged OpenCV fisheye references"
    );
}

/// `cv::Rodrigues` against nalgebra's `Rotation3::from_scaled_axis` (the crate's own
/// `geom::rotation_from_angle_axis` is written on another branch; switch when merged).
#[test]
fn rodrigues_matches_live_opencv() {
    let mut rng = Lcg(0x5eed_0004);
    for i in 0..200 {
        let axis = Vector3::new(
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
        );
        let angle = match i {
            0 => 0.0,
            1 => 1e-9,
            2 => std::f64::consts::PI - 1e-7,
            _ => rng.range(0.0, std::f64::consts::PI),
        };
        let r = if axis.norm() > 0.0 {
            axis.normalize() * angle
        } else {
            axis
        };
        let mut m = Mat::default();
        let mut jac = Mat::default();
        calib3d::rodrigues(
            &Vector::<f64>::from_slice(&[r.x, r.y, r.z]),
            &mut m,
            &mut jac,
        )
        .expect("cv::Rodrigues");
        let ours = Rotation3::from_scaled_axis(r);
        for a in 0..3 {
            for b in 0..3 {
                let cv = *m.at_2d::<f64>(a as i32, b as i32).expect("R");
                assert!((ours[(a, b)] - cv).abs() <= 1e-14, "case {i} R[{a}][{b}]");
            }
        }
    }
}
