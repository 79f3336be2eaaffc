//! Tests: camera_models — the lens models against frozen OpenCV 4.6 / mrcal 2.2 outputs
//! (`tests/data/reference_projections/`, see its README), finite differences, and round trips.

use boresight::camera::{
    AnyLens, BrownFraser, KannalaBrandt, LensModel, OpenCv, Pinhole, ProjectError, UnprojectError,
};
use nalgebra::{Point2, Rotation3, Vector3};
use proptest::prelude::*;
use serde_json::Value;

fn load(name: &str) -> Value {
    let path = format!(
        "{}/tests/data/reference_projections/{name}",
        env!("CARGO_MANIFEST_DIR")
    );
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{path}: {e}"))
}

fn vecf(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

fn matf(v: &Value) -> Vec<Vec<f64>> {
    v.as_array().expect("array").iter().map(vecf).collect()
}

fn v3(v: &[f64]) -> Vector3<f64> {
    Vector3::new(v[0], v[1], v[2])
}

/// fx, fy, cx, cy from a row-major K.
fn intrinsics(k: &[Vec<f64>]) -> [f64; 4] {
    [k[0][0], k[1][1], k[0][2], k[1][2]]
}

/// A small deterministic generator (64-bit LCG), so random cases are reproducible.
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

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

// ---------------------------------------------------------------- OpenCV projectPoints

#[test]
fn opencv_project_points_match_frozen_cv2_outputs_with_jacobians() {
    let data = load("opencv_project.json");
    let cases = data["projectPoints"].as_array().expect("cases");
    assert_eq!(cases.len(), 12);
    let mut n_checked = 0;
    for case in cases {
        let name = case["name"].as_str().expect("name");
        let [fx, fy, cx, cy] = intrinsics(&matf(&case["K"]));
        let dist = vecf(&case["dist"]);
        // dist0: OpenCV with distCoeffs None behaves as five zero coefficients (15 columns).
        let lens: AnyLens = if dist.is_empty() {
            AnyLens::OpenCv(OpenCv::new(fx, fy, cx, cy, vec![0.0; 5]).expect("lens"))
        } else {
            AnyLens::OpenCv(OpenCv::new(fx, fy, cx, cy, dist.clone()).expect("lens"))
        };
        let pinhole = Pinhole::new(fx, fy, cx, cy).expect("pinhole");
        let rot = Rotation3::from_scaled_axis(v3(&vecf(&case["rvec"])));
        let t = v3(&vecf(&case["tvec"]));
        let pts = matf(&case["object_points"]);
        let img = matf(&case["image_points"]);
        let jac = matf(&case["jacobian"]);
        let cols: Vec<String> = case["jacobian_columns"]
            .as_array()
            .expect("cols")
            .iter()
            .map(|c| c.as_str().expect("str").to_string())
            .collect();
        let n_jac = case["jacobian_first_points"].as_u64().expect("n") as usize;
        for (i, (p, q)) in pts.iter().zip(&img).enumerate() {
            let p_cam = rot * v3(p) + t;
            let ours = lens.project(&p_cam).expect("project");
            assert!(
                close(ours.x, q[0], 1e-8) && close(ours.y, q[1], 1e-8),
                "{name} point {i}: ours {ours:?} vs cv2 {q:?}"
            );
            if dist.is_empty() {
                let ph = pinhole.project(&p_cam).expect("pinhole");
                assert!(
                    close(ph.x, q[0], 1e-8) && close(ph.y, q[1], 1e-8),
                    "{name} pinhole {i}"
                );
            }
            if i < n_jac {
                let j = lens.project_jacobians(&p_cam).expect("jacobians");
                assert!(
                    (j.q_px - ours).norm() == 0.0,
                    "{name}: project_jacobians pixel differs"
                );
                for row in 0..2 {
                    let cv_row = &jac[2 * i + row];
                    for (c, col) in cols.iter().enumerate() {
                        let cv = cv_row[c];
                        let mine = match col.as_str() {
                            // d q / d t = d q / d p_cam.
                            "t1" => j.dq_dp[(row, 0)],
                            "t2" => j.dq_dp[(row, 1)],
                            "t3" => j.dq_dp[(row, 2)],
                            "r1" | "r2" | "r3" => continue,
                            other => {
                                let k = lens
                                    .param_specs()
                                    .iter()
                                    .position(|s| {
                                        s.name == other
                                            || (other == "tauX" && s.name == "tau_x")
                                            || (other == "tauY" && s.name == "tau_y")
                                    })
                                    .unwrap_or_else(|| panic!("{name}: no column {other}"));
                                j.dq_dparams[(row, k)]
                            }
                        };
                        let tol = 1e-7 * cv.abs().max(1.0);
                        assert!(
                            close(mine, cv, tol),
                            "{name} point {i} row {row} d/d{col}: ours {mine} vs cv2 {cv}"
                        );
                        n_checked += 1;
                    }
                }
            }
        }
    }
    assert!(
        n_checked > 2000,
        "only {n_checked} Jacobian entries compared"
    );
}

#[test]
fn fisheye_project_points_match_frozen_cv2_outputs_with_jacobians() {
    let data = load("opencv_project.json");
    let mut n_cases = 0;
    for case in data["fisheye_projectPoints"].as_array().expect("cases") {
        // Our Kannala–Brandt has no skew term: the `alpha != 0` case does not apply.
        if case["alpha_skew"].as_f64() != Some(0.0) {
            continue;
        }
        n_cases += 1;
        let name = case["name"].as_str().expect("name");
        let [fx, fy, cx, cy] = intrinsics(&matf(&case["K"]));
        let d = vecf(&case["D"]);
        let lens = KannalaBrandt::new(fx, fy, cx, cy, [d[0], d[1], d[2], d[3]]).expect("lens");
        let rot = Rotation3::from_scaled_axis(v3(&vecf(&case["rvec"])));
        let t = v3(&vecf(&case["tvec"]));
        let jac = matf(&case["jacobian"]);
        let n_jac = case["jacobian_first_points"].as_u64().expect("n") as usize;
        let cols = ["fx", "fy", "cx", "cy", "k1", "k2", "k3", "k4"];
        let pts = matf(&case["object_points"]);
        let img = matf(&case["image_points"]);
        for (i, (p, q)) in pts.iter().zip(&img).enumerate() {
            let p_cam = rot * v3(p) + t;
            let ours = lens.project(&p_cam).expect("project");
            assert!(
                close(ours.x, q[0], 1e-8) && close(ours.y, q[1], 1e-8),
                "{name} point {i}: ours {ours:?} vs cv2 {q:?}"
            );
            if i < n_jac {
                let j = lens.project_jacobians(&p_cam).expect("jac");
                for row in 0..2 {
                    let cv_row = &jac[2 * i + row];
                    for (c, _) in cols.iter().enumerate() {
                        let cv = cv_row[c];
                        let mine = j.dq_dparams[(row, c)];
                        assert!(
                            close(mine, cv, 1e-7 * cv.abs().max(1.0)),
                            "{name} {i} col {c}"
                        );
                    }
                    for k in 0..3 {
                        let cv = cv_row[11 + k];
                        let mine = j.dq_dp[(row, k)];
                        assert!(close(mine, cv, 1e-7 * cv.abs().max(1.0)), "{name} {i} t{k}");
                    }
                }
            }
        }
    }
    assert_eq!(n_cases, 2);
}

// ---------------------------------------------------------------- OpenCV undistortPoints

#[test]
fn opencv_unproject_matches_converged_undistort_points_iter() {
    let data = load("opencv_undistort.json");
    let mut n_ref = 0;
    let mut n_reproj = 0;
    let mut n_refused = 0;
    for case in data["cases"].as_array().expect("cases") {
        let name = case["name"].as_str().expect("name");
        let [fx, fy, cx, cy] = intrinsics(&matf(&case["K"]));
        let lens = OpenCv::new(fx, fy, cx, cy, vecf(&case["dist"])).expect("lens");
        let pixels = matf(&case["pixels"]);
        let iter = matf(&case["normalized_iter"]);
        let default = matf(&case["normalized_default"]);
        let err_iter = vecf(&case["reproj_err_px_iter"]);
        let r_valid = lens.monotonic_radius().unwrap_or(f64::INFINITY);
        for (i, q) in pixels.iter().enumerate() {
            let q = Point2::new(q[0], q[1]);
            let ours = lens.unproject(&q);
            let r_ref = iter[i][0].hypot(iter[i][1]);
            if err_iter[i] < 1e-9 && r_ref > r_valid {
                // OpenCV "converged" onto the branch beyond the fold of the wide lens: that ray
                // is not the lens's image of this pixel, so we must refuse rather than agree.
                assert!(
                    matches!(ours, Err(UnprojectError::OutsideValidRegion { .. })),
                    "{name} pixel {i}: reference radius {r_ref} beyond the fold {r_valid}: {ours:?}"
                );
                n_refused += 1;
            } else if err_iter[i] < 1e-9 {
                // OpenCV converged: the reference is an exact inverse.
                let n = ours
                    .clone()
                    .unwrap_or_else(|e| panic!("{name} pixel {i}: {e}"));
                assert!(
                    close(n.x, iter[i][0], 1e-10) && close(n.y, iter[i][1], 1e-10),
                    "{name} pixel {i}: ours {n:?} vs undistortPointsIter {:?}",
                    iter[i]
                );
                n_ref += 1;
            }
            // Wherever we answer, the answer must reproject onto the pixel.
            if let Ok(n) = ours {
                let back = lens
                    .project(&Vector3::new(n.x, n.y, 1.0))
                    .expect("reproject");
                assert!(
                    (back - q).norm() < 1e-8,
                    "{name} pixel {i}: reprojects to {back:?}"
                );
                n_reproj += 1;
                // OpenCV's 5-iteration default is not an exact inverse; ours is closer.
                let d_default = (n.x - default[i][0]).hypot(n.y - default[i][1]);
                let d_iter = (n.x - iter[i][0]).hypot(n.y - iter[i][1]);
                assert!(
                    d_iter <= d_default + 1e-12 || err_iter[i] > 1e-9,
                    "{name} {i}"
                );
            }
        }
    }
    assert!(n_ref >= 110, "only {n_ref} converged references compared");
    // dist8_wide folds at r ≈ 1.934 (r_d ≤ 0.937); 13 of OpenCV's converged answers lie beyond.
    assert!(n_refused >= 10, "only {n_refused} fold cases");
    assert!(n_reproj >= n_ref);
}

// ---------------------------------------------------------------- mrcal

fn mrcal_lens(m: &Value) -> AnyLens {
    let intr = vecf(&m["intrinsics"]);
    match m["lensmodel"].as_str().expect("lensmodel") {
        "LENSMODEL_PINHOLE" => {
            AnyLens::Pinhole(Pinhole::new(intr[0], intr[1], intr[2], intr[3]).expect("lens"))
        }
        "LENSMODEL_OPENCV4" | "LENSMODEL_OPENCV5" | "LENSMODEL_OPENCV8" => AnyLens::OpenCv(
            OpenCv::new(intr[0], intr[1], intr[2], intr[3], intr[4..].to_vec()).expect("lens"),
        ),
        other => panic!("unexpected {other}"),
    }
}

fn check_mrcal_model(m: &Value) -> (usize, usize) {
    let lens = mrcal_lens(m);
    let name = m["lensmodel"].as_str().expect("name");
    let proj = &m["project"];
    let pts = matf(&proj["points"]);
    let qs = matf(&proj["q"]);
    let n_grad = proj["gradients_first_points"].as_u64().expect("n") as usize;
    let dq_dp = proj["dq_dp"].as_array().expect("dq_dp");
    let dq_di = proj["dq_dintrinsics"].as_array().expect("dq_di");
    for (i, (p, q)) in pts.iter().zip(&qs).enumerate() {
        let j = lens.project_jacobians(&v3(p)).expect("project");
        assert!(
            close(j.q_px.x, q[0], 1e-8) && close(j.q_px.y, q[1], 1e-8),
            "{name} point {i}: ours {:?} vs mrcal {q:?}",
            j.q_px
        );
        if i < n_grad {
            let gp = matf(&dq_dp[i]);
            let gi = matf(&dq_di[i]);
            for r in 0..2 {
                for (c, g) in gp[r].iter().enumerate() {
                    let tol = 1e-7 * g.abs().max(1.0);
                    assert!(close(j.dq_dp[(r, c)], *g, tol), "{name} {i} dq_dp");
                }
                for (c, g) in gi[r].iter().enumerate() {
                    let tol = 1e-7 * g.abs().max(1.0);
                    assert!(close(j.dq_dparams[(r, c)], *g, tol), "{name} {i} dq_di {c}");
                }
            }
        }
    }
    // Unprojection: mrcal's own solve is accurate to ~1e-8 px after reprojection.
    let un = &m["unproject"];
    let qs = matf(&un["q"]);
    let vz1 = matf(&un["v_z1"]);
    let mut n_un = 0;
    for (i, (q, v)) in qs.iter().zip(&vz1).enumerate() {
        let q = Point2::new(q[0], q[1]);
        let ours = lens
            .unproject(&q)
            .unwrap_or_else(|e| panic!("{name} pixel {i}: {e}"));
        let back = lens
            .project(&Vector3::new(ours.x, ours.y, 1.0))
            .expect("reproject");
        assert!(
            (back - q).norm() < 1e-9,
            "{name} pixel {i}: reprojection {}",
            (back - q).norm()
        );
        let theirs = lens
            .project(&Vector3::new(v[0], v[1], 1.0))
            .expect("reproject");
        assert!((theirs - back).norm() < 3e-8, "{name} pixel {i}: vs mrcal");
        let rel = (ours.x - v[0]).hypot(ours.y - v[1]) / (1.0 + v[0].hypot(v[1]));
        assert!(rel < 1e-8, "{name} pixel {i}: normalised difference {rel}");
        n_un += 1;
    }
    (pts.len(), n_un)
}

#[test]
fn mrcal_figueroa_opencv8_project_gradients_and_unproject() {
    let data = load("mrcal_reference.json");
    let (np, nu) = check_mrcal_model(&data["figueroa_opencv8"]);
    assert_eq!((np, nu), (200, 200));
}

#[test]
fn mrcal_built_opencv4_and_pinhole_project_and_unproject() {
    let data = load("mrcal_reference.json");
    let models = data["built_models"].as_array().expect("models");
    assert_eq!(models.len(), 2);
    for m in models {
        let (np, nu) = check_mrcal_model(m);
        assert_eq!((np, nu), (60, 20));
    }
}

// ---------------------------------------------------------------- finite differences

/// A random point in front of the camera with |x/z|, |y/z| below `fov`.
fn random_point(rng: &mut Lcg, fov: f64) -> Vector3<f64> {
    let z = rng.range(0.5, 20.0);
    Vector3::new(rng.range(-fov, fov) * z, rng.range(-fov, fov) * z, z)
}

/// Checks project_jacobians against central differences of project().
fn check_fd(lens: &AnyLens, p: &Vector3<f64>, label: &str) -> bool {
    let Ok(j) = lens.project_jacobians(p) else {
        return false;
    };
    // Point: steps that move the pixel by about 1e-3 px.
    for k in 0..3 {
        let scale = j.dq_dp.column(k).norm().max(1e-9);
        let h = 1e-3 / scale;
        let mut pp = *p;
        let mut pm = *p;
        pp[k] += h;
        pm[k] -= h;
        let (Ok(qp), Ok(qm)) = (lens.project(&pp), lens.project(&pm)) else {
            continue;
        };
        let fd = (qp - qm) / (2.0 * h);
        for r in 0..2 {
            let a = j.dq_dp[(r, k)];
            assert!(
                (fd[r] - a).abs() <= 1e-5 * scale + 8.0 * f64::EPSILON * qp.coords.amax() / h,
                "{label}: d q{r} / d p{k}: analytic {a} vs fd {}",
                fd[r]
            );
        }
    }
    let params = lens.params();
    for k in 0..params.len() {
        let scale = j.dq_dparams.column(k).norm();
        if scale == 0.0 {
            continue;
        }
        let h = (1e-3 / scale).min(1e-3 * params[k].abs().max(1e-3));
        let mut lp = lens.clone();
        let mut lm = lens.clone();
        let mut vp = params.clone();
        let mut vm = params.clone();
        vp[k] += h;
        vm[k] -= h;
        lp.set_params(&vp).expect("set");
        lm.set_params(&vm).expect("set");
        let (Ok(qp), Ok(qm)) = (lp.project(p), lm.project(p)) else {
            continue;
        };
        let fd = (qp - qm) / (2.0 * h);
        for r in 0..2 {
            let a = j.dq_dparams[(r, k)];
            assert!(
                (fd[r] - a).abs() <= 1e-5 * scale + 8.0 * f64::EPSILON * qp.coords.amax() / h,
                "{label}: d q{r} / d {}: analytic {a} vs fd {}",
                lens.param_specs()[k].name,
                fd[r]
            );
        }
    }
    true
}

fn random_opencv(rng: &mut Lcg, n: usize) -> OpenCv {
    let mut d = vec![
        rng.range(-0.3, 0.3),
        rng.range(-0.1, 0.1),
        rng.range(-1e-3, 1e-3),
        rng.range(-1e-3, 1e-3),
        rng.range(-0.05, 0.05),
        rng.range(-0.1, 0.1),
        rng.range(-0.05, 0.05),
        rng.range(-0.02, 0.02),
        rng.range(-1e-3, 1e-3),
        rng.range(-1e-4, 1e-4),
        rng.range(-1e-3, 1e-3),
        rng.range(-1e-4, 1e-4),
        rng.range(-0.02, 0.02),
        rng.range(-0.02, 0.02),
    ];
    d.truncate(n);
    OpenCv::new(
        rng.range(800.0, 2000.0),
        rng.range(800.0, 2000.0),
        960.0,
        540.0,
        d,
    )
    .expect("lens")
}

fn random_brown(rng: &mut Lcg) -> BrownFraser {
    BrownFraser::new(
        [
            rng.range(7.0, 8.0),
            rng.range(3.5, 3.7),
            rng.range(2.5, 2.7),
            rng.range(-5e-3, 5e-3),
            rng.range(-5e-5, 5e-5),
            rng.range(-2e-6, 2e-6),
            rng.range(-1e-4, 1e-4),
            rng.range(-1e-4, 1e-4),
            rng.range(-1e-3, 1e-3),
            rng.range(-1e-3, 1e-3),
        ],
        0.00319235,
        0.00319111,
        2272,
        1704,
    )
    .expect("lens")
}

fn random_kb(rng: &mut Lcg) -> KannalaBrandt {
    KannalaBrandt::new(
        rng.range(300.0, 500.0),
        rng.range(300.0, 500.0),
        640.0,
        512.0,
        [
            rng.range(-0.05, 0.05),
            rng.range(-0.02, 0.02),
            rng.range(-5e-3, 5e-3),
            rng.range(-1e-3, 1e-3),
        ],
    )
    .expect("lens")
}

#[test]
fn analytic_jacobians_match_central_differences_for_every_model() {
    let mut rng = Lcg(20261213);
    let mut checked = 0;
    for case in 0..20 {
        let ph = AnyLens::Pinhole(
            Pinhole::new(
                rng.range(500.0, 900.0),
                rng.range(500.0, 900.0),
                320.0,
                240.0,
            )
            .expect("lens"),
        );
        let p = random_point(&mut rng, 0.8);
        checked += usize::from(check_fd(&ph, &p, &format!("pinhole case {case}")));
        for n in [4, 5, 8, 12, 14] {
            let lens = AnyLens::OpenCv(random_opencv(&mut rng, n));
            let p = random_point(&mut rng, 0.7);
            checked += usize::from(check_fd(&lens, &p, &format!("opencv{n} case {case}")));
        }
        let kb = AnyLens::KannalaBrandt(random_kb(&mut rng));
        checked += usize::from(check_fd(
            &kb,
            &random_point(&mut rng, 2.5),
            &format!("kb {case}"),
        ));
        // Also right on the axis and very close to it (series branch).
        checked += usize::from(check_fd(
            &kb,
            &Vector3::new(1e-9, -2e-9, 1.0),
            "kb near axis",
        ));
        let br = AnyLens::BrownFraser(random_brown(&mut rng));
        checked += usize::from(check_fd(
            &br,
            &random_point(&mut rng, 0.4),
            &format!("brown {case}"),
        ));
    }
    assert_eq!(checked, 20 * 9, "some random cases could not be projected");
}

// ---------------------------------------------------------------- valid region

#[test]
fn monotonic_radius_matches_closed_form_cases() {
    // r (1 + k1 r²) with k1 < 0: slope 1 + 3 k1 r² vanishes at r = √(−1/(3 k1)).
    let cv = OpenCv::new(1000.0, 1000.0, 500.0, 500.0, vec![-0.5, 0.0, 0.0, 0.0]).expect("lens");
    let r = cv.monotonic_radius().expect("folds");
    assert!(close(r, (2.0f64 / 3.0).sqrt(), 1e-9), "opencv {r}");
    // θ (1 + k1 θ²): slope 1 + 3 k1 θ².
    let kb = KannalaBrandt::new(400.0, 400.0, 640.0, 512.0, [-0.1, 0.0, 0.0, 0.0]).expect("lens");
    let t = kb.monotonic_radius().expect("folds");
    assert!(close(t, (1.0f64 / 0.3).sqrt(), 1e-9), "kb {t}");
    // Brown: measured radius r* = √(−1/(3 K1)) mm; reported as r*(1 + K1 r*²)/c.
    let br = BrownFraser::new(
        [10.0, 3.6, 2.6, -1e-3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        0.003,
        0.003,
        2272,
        1704,
    )
    .expect("lens");
    let rs = (1.0f64 / 3e-3).sqrt();
    let expect = rs * (1.0 - 1e-3 * rs * rs) / 10.0;
    let b = br.monotonic_radius().expect("folds");
    assert!(close(b, expect, 1e-9), "brown {b} vs {expect}");
    // The frozen OpenCV lenses were checked monotonic by gen.py over their field (checks.txt).
    let data = load("opencv_project.json");
    for (case, r_checked) in [(2, 0.885), (4, 1.262), (6, 1.824), (8, 0.904), (10, 1.227)] {
        let c = &data["projectPoints"][case];
        let [fx, fy, cx, cy] = intrinsics(&matf(&c["K"]));
        let lens = OpenCv::new(fx, fy, cx, cy, vecf(&c["dist"])).expect("lens");
        if let Some(r) = lens.monotonic_radius() {
            assert!(r > r_checked, "{}: {r} <= {r_checked}", c["name"]);
        }
    }
    assert_eq!(
        Pinhole::new(1.0, 1.0, 0.0, 0.0)
            .expect("lens")
            .monotonic_radius(),
        None
    );
}

#[test]
fn unproject_refuses_pixels_without_a_valid_preimage() {
    // r_d = r (1 − 0.5 r²) peaks at r_d = 0.544 (r = 0.816): beyond it no ray maps there.
    let cv = OpenCv::new(1000.0, 1000.0, 500.0, 500.0, vec![-0.5, 0.0, 0.0, 0.0]).expect("lens");
    for r_d in [0.6, 0.8, 2.0] {
        let q = Point2::new(500.0 + 1000.0 * r_d, 500.0);
        match cv.unproject(&q) {
            Err(
                UnprojectError::NotConverged { .. } | UnprojectError::OutsideValidRegion { .. },
            ) => {}
            other => panic!("r_d {r_d}: expected an error, got {other:?}"),
        }
    }
    // Inside the valid region the answer is the monotonic branch.
    let n = cv
        .unproject(&Point2::new(500.0 + 1000.0 * 0.5, 500.0))
        .expect("valid");
    assert!(n.x < (2.0f64 / 3.0).sqrt());
    assert!(close(n.x * (1.0 - 0.5 * n.x * n.x), 0.5, 1e-12));
    let kb = KannalaBrandt::new(400.0, 400.0, 640.0, 512.0, [-0.1, 0.0, 0.0, 0.0]).expect("lens");
    // θ_d max over θ < π/2 is below 1.2: a pixel at θ_d = 1.5 has no preimage in front.
    assert!(kb
        .unproject(&Point2::new(640.0 + 400.0 * 1.5, 512.0))
        .is_err());
    assert!(matches!(
        kb.project(&Vector3::new(1.0, 0.0, -1.0)),
        Err(ProjectError::BehindCamera { .. })
    ));
    assert!(matches!(
        cv.unproject(&Point2::new(f64::NAN, 0.0)),
        Err(UnprojectError::NonFinite)
    ));
}

// ---------------------------------------------------------------- Brown–Fraser vs DBAT

/// DBAT's own path, written independently from `browndist.m` / `brown_euler_cam4.m`
/// (distModel 1): measured mm with y flipped, internal coefficients −K, −P, principal point
/// (xp, −yp), and `corrected = m − lensdist(m)`; then the ideal image point relative to the
/// principal point, divided by c, with the y flip undone for our y-down camera frame.
fn dbat_unproject(p: &[f64; 10], pitch: (f64, f64), q: Point2<f64>) -> Point2<f64> {
    let [c, xp, yp, k1, k2, k3, p1, p2, _, _] = *p;
    let m = (q.x * pitch.0, -q.y * pitch.1);
    let pp = (xp, -yp);
    let (ki, pi) = ([-k1, -k2, -k3], [-p1, -p2]);
    let (x, y) = (m.0 - pp.0, m.1 - pp.1);
    let r2 = x * x + y * y;
    let kr = ki[0] * r2 + ki[1] * r2 * r2 + ki[2] * r2 * r2 * r2;
    let ld = (
        x * kr + pi[0] * (r2 + 2.0 * x * x) + 2.0 * pi[1] * x * y,
        y * kr + 2.0 * pi[0] * x * y + pi[1] * (r2 + 2.0 * y * y),
    );
    let corr = (m.0 - ld.0 - pp.0, m.1 - ld.1 - pp.1);
    Point2::new(corr.0 / c, -corr.1 / c)
}

#[test]
fn brown_fraser_matches_dbat_sign_conventions_on_the_c4040z_calibration() {
    // DBAT 0.9.2.0 camcal result (dbat_camcal/camcal_script/result/c4040z.xml), model 1-like
    // parameters without affinity.
    let p = [
        7.456_995_322_739_337,
        3.615_462_399_708_89,
        2.613_292_798_482_681,
        0.004_588_606_627_558_112,
        -4.513_509_971_870_187e-5,
        -2.052_533_707_607_611e-6,
        -6.128_030_650_994_925e-5,
        -4.411_705_616_850_593e-5,
        0.0,
        0.0,
    ];
    let pitch = (7.253_011_322_554_823 / 2272.0, 5.43764 / 1704.0);
    let lens = BrownFraser::new(p, pitch.0, pitch.1, 2272, 1704).expect("lens");
    let mut rng = Lcg(7);
    for _ in 0..50 {
        let q = Point2::new(rng.range(0.0, 2271.0), rng.range(0.0, 1703.0));
        let ours = lens.unproject(&q).expect("unproject");
        let dbat = dbat_unproject(&p, pitch, q);
        assert!((ours - dbat).norm() < 1e-14, "{q:?}: {ours:?} vs {dbat:?}");
        // And projection inverts it.
        let back = lens
            .project(&Vector3::new(ours.x, ours.y, 1.0))
            .expect("project");
        assert!((back - q).norm() < 1e-9);
    }
    // Barrel/pincushion sanity: K1 > 0 corrects outward, so a corner pixel's ray is farther
    // out than the undistorted pinhole reading of the same pixel.
    let corner = Point2::new(0.0, 0.0);
    let n = lens.unproject(&corner).expect("unproject");
    let pin = (
        (0.5 * pitch.0 - p[1]) / p[0],
        ((0.5 * pitch.1) - p[2]) / p[0],
    );
    assert!(n.x.hypot(n.y) > pin.0.hypot(pin.1));
    assert!(
        n.x < 0.0 && n.y < 0.0,
        "top-left pixel looks up-left: {n:?}"
    );
}

// ---------------------------------------------------------------- property tests

fn round_trip(lens: &AnyLens, n: Point2<f64>) -> Result<(), TestCaseError> {
    let p = Vector3::new(n.x, n.y, 1.0);
    let Ok(q) = lens.project(&p) else {
        return Ok(());
    };
    let back = lens
        .unproject(&q)
        .map_err(|e| TestCaseError::fail(format!("{e}")))?;
    prop_assert!(
        (back - n).norm() <= 1e-10 * (1.0 + n.coords.norm()),
        "{n:?} -> {q:?} -> {back:?}"
    );
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, .. ProptestConfig::default() })]

    #[test]
    fn round_trip_pinhole(x in -1.5f64..1.5, y in -1.5f64..1.5) {
        let lens = AnyLens::Pinhole(Pinhole::new(800.0, 790.0, 320.0, 240.0).expect("lens"));
        round_trip(&lens, Point2::new(x, y))?;
    }

    #[test]
    fn round_trip_opencv(seed in 0u64..1_000_000, n_idx in 0usize..5, x in -0.6f64..0.6, y in -0.6f64..0.6) {
        let mut rng = Lcg(seed);
        let lens = AnyLens::OpenCv(random_opencv(&mut rng, [4, 5, 8, 12, 14][n_idx]));
        round_trip(&lens, Point2::new(x, y))?;
    }

    #[test]
    fn round_trip_kannala_brandt(seed in 0u64..1_000_000, x in -3.0f64..3.0, y in -3.0f64..3.0) {
        let mut rng = Lcg(seed);
        let lens = AnyLens::KannalaBrandt(random_kb(&mut rng));
        round_trip(&lens, Point2::new(x, y))?;
    }

    #[test]
    fn round_trip_brown_fraser(seed in 0u64..1_000_000, x in -0.45f64..0.45, y in -0.35f64..0.35) {
        let mut rng = Lcg(seed);
        let lens = AnyLens::BrownFraser(random_brown(&mut rng));
        round_trip(&lens, Point2::new(x, y))?;
    }
}

// ---------------------------------------------------------------- Brown–Fraser vs DBAT residuals

fn dbat_rows(rel: &str) -> Vec<Vec<String>> {
    let path = format!(
        "{}/tests/data/dbat_camcal/{rel}",
        env!("CARGO_MANIFEST_DIR")
    );
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    text.lines()
        .filter(|l| !l.trim().is_empty() && !l.starts_with('#'))
        .map(|l| l.split(',').map(|f| f.trim().to_string()).collect())
        .collect()
}

fn num(s: &str) -> f64 {
    s.parse().unwrap_or_else(|e| panic!("{s}: {e}"))
}

/// DBAT 0.9.2.0's residuals of the fixed control points (top-50 list of its camcal result)
/// recomputed from its camera, exterior orientations and marks with our Brown–Fraser model:
/// this pins down the mm frame (origin, y direction), the signs of K and P, the aspect
/// parameter and DBAT's ω-φ-κ rotation (world to camera `(Rx(ω)·Ry(φ)·Rz(κ))ᵀ`, camera frame
/// x right, y up, z backward).
#[test]
fn brown_fraser_reproduces_dbat_control_point_residuals() {
    let xml_path = format!(
        "{}/tests/data/dbat_camcal/camcal_script/result/c4040z.xml",
        env!("CARGO_MANIFEST_DIR")
    );
    let xml = std::fs::read_to_string(&xml_path).expect("xml");
    let doc = roxmltree::Document::parse(&xml).expect("xml");
    let field = |tag: &str| -> Vec<f64> {
        let node = doc.descendants().find(|n| n.has_tag_name(tag)).expect(tag);
        node.text().expect(tag).split(',').map(num).collect()
    };
    let (c, pp, k, p) = (field("cc")[0], field("pp"), field("K"), field("P"));
    let (sensor, image, aspect) = (field("sensor"), field("image"), field("aspect")[0]);
    let pitch = sensor[1] / image[1]; // DBAT's pixel size is the pixel height
    let lens = BrownFraser::new(
        [
            c,
            pp[0],
            pp[1],
            k[0],
            k[1],
            k[2],
            p[0],
            p[1],
            1.0 / aspect - 1.0,
            0.0,
        ],
        pitch,
        pitch,
        image[0] as u32,
        image[1] as u32,
    )
    .expect("lens");

    let mut eo = std::collections::HashMap::new();
    for r in dbat_rows("camcal_script/result/camera_stations.txt") {
        let v: Vec<f64> = r[2..8].iter().map(|s| num(s)).collect();
        eo.insert(r[1].parse::<u32>().expect("id"), v);
    }
    let mut marks = std::collections::HashMap::new();
    for r in dbat_rows("camcal_script/measurements/markpts.txt") {
        let key = (
            r[0].parse::<u32>().expect("img"),
            r[1].parse::<u32>().expect("pt"),
        );
        marks.insert(key, Point2::new(num(&r[2]), num(&r[3])));
    }
    let mut ctrl = std::collections::HashMap::new();
    for r in dbat_rows("camcal_script/reference/camcal-fixed.txt") {
        ctrl.insert(
            r[0].parse::<u32>().expect("id"),
            Vector3::new(num(&r[2]), num(&r[3]), num(&r[4])),
        );
    }
    let mut n = 0;
    let mut worst: f64 = 0.0;
    for r in dbat_rows("camcal_script/result/top_residuals.txt") {
        let (op, im) = (
            r[0].parse::<u32>().expect("op"),
            r[1].parse::<u32>().expect("img"),
        );
        let Some(x_world) = ctrl.get(&op) else {
            continue;
        };
        let e = &eo[&im];
        let map_from_cam_photo = Rotation3::from_axis_angle(&Vector3::x_axis(), e[3])
            * Rotation3::from_axis_angle(&Vector3::y_axis(), e[4])
            * Rotation3::from_axis_angle(&Vector3::z_axis(), e[5]);
        let p_photo = map_from_cam_photo.inverse() * (x_world - Vector3::new(e[0], e[1], e[2]));
        // Photogrammetric camera frame (y up, z back) to ours (y down, z forward).
        let p_cam = Vector3::new(p_photo.x, -p_photo.y, -p_photo.z);
        let n_proj = Point2::new(p_cam.x / p_cam.z, p_cam.y / p_cam.z);
        let n_meas = lens.unproject(&marks[&(im, op)]).expect("unproject");
        // DBAT's residual: projected minus corrected, in the y-up ideal plane, in pixel heights.
        let res = (
            c * (n_proj.x - n_meas.x) / pitch,
            -c * (n_proj.y - n_meas.y) / pitch,
        );
        let (rx, ry) = (num(&r[4]), num(&r[5]));
        worst = worst.max((res.0 - rx).abs()).max((res.1 - ry).abs());
        n += 1;
    }
    assert!(n >= 30, "only {n} control-point residuals");
    // Marks are printed with 4 decimals, DBAT's residuals with 6 significant digits.
    assert!(
        worst < 3e-4,
        "largest difference from DBAT's residuals: {worst} px"
    );
}

// ---------------------------------------------------------------- parameter tables

#[test]
fn parameter_tables_names_order_and_construction_by_name() {
    let names = |l: &AnyLens| l.param_specs().iter().map(|s| s.name).collect::<Vec<_>>();
    let d14: Vec<f64> = (0..14).map(|i| 1e-3 * f64::from(i)).collect();
    let mut all = vec![1000.0, 1001.0, 500.0, 400.0];
    all.extend_from_slice(&d14);
    let expected = [
        "fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6", "s1", "s2", "s3",
        "s4", "tau_x", "tau_y",
    ];
    for n in [4usize, 5, 8, 12, 14] {
        let name = format!("opencv{n}");
        let lens = AnyLens::from_name_and_params(&name, &all[..4 + n]).expect("lens");
        assert_eq!(lens.model_name(), name);
        assert_eq!(names(&lens), expected[..4 + n].to_vec());
        assert_eq!(lens.params(), all[..4 + n].to_vec());
        let again = AnyLens::from_name_and_params(lens.model_name(), &lens.params()).expect("lens");
        assert_eq!(again, lens);
    }
    let kb = AnyLens::from_name_and_params("kannala_brandt", &all[..8]).expect("kb");
    assert_eq!(names(&kb), ["fx", "fy", "cx", "cy", "k1", "k2", "k3", "k4"]);
    let ph = AnyLens::from_name_and_params("pinhole", &all[..4]).expect("pinhole");
    assert_eq!(names(&ph), ["fx", "fy", "cx", "cy"]);
    let br = random_brown(&mut Lcg(3));
    assert_eq!(
        br.param_specs().iter().map(|s| s.name).collect::<Vec<_>>(),
        ["c", "xp", "yp", "K1", "K2", "K3", "P1", "P2", "B1", "B2"]
    );
    // Errors name what is wrong.
    assert!(matches!(
        AnyLens::from_name_and_params("opencv6", &all[..10]),
        Err(boresight::camera::ModelError::UnknownModel { .. })
    ));
    assert!(matches!(
        AnyLens::from_name_and_params("opencv8", &all[..9]),
        Err(boresight::camera::ModelError::ParamCount { got: 9, .. })
    ));
    assert!(matches!(
        OpenCv::new(-1.0, 1.0, 0.0, 0.0, vec![0.0; 4]),
        Err(boresight::camera::ModelError::BadParam { name: "fx", .. })
    ));
    assert!(OpenCv::new(1.0, 1.0, 0.0, 0.0, vec![0.0; 6]).is_err());
    let mut l = AnyLens::from_name_and_params("opencv5", &all[..9]).expect("lens");
    assert!(l.set_params(&all[..8]).is_err());
    let mut bad = all[..9].to_vec();
    bad[5] = f64::NAN;
    assert!(l.set_params(&bad).is_err());
}
