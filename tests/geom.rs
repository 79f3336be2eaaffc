//! Tests: geom (rotations, boresight Eq. (1), ω-φ-κ, roll-pitch-heading, Rodrigues,
//! quaternions, WGS84 / ECEF / ENU / NED, lever arm, the numbers of docs/conventions.md).
//!
//! References: matrices written out by hand from the formulas (never via `r1`/`rot_x`);
//! OpenCV 4.6 `cv::Rodrigues` outputs (tests/data/reference_projections/opencv_geometry.json);
//! PROJ 9.1.1 `cct` outputs (tests/data/proj_wgs84/proj_wgs84.json); finite differences;
//! physical checks (which way a vector points).

use ::boresight::geom::*;
use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use proptest::prelude::*;
use std::f64::consts::{FRAC_PI_2, PI, TAU};
use std::path::PathBuf;

fn data(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(rel)
}

fn read_json(rel: &str) -> serde_json::Value {
    let path = data(rel);
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("bad JSON {}: {e}", path.display()))
}

fn f(v: &serde_json::Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

fn vec3(v: &serde_json::Value) -> Vector3<f64> {
    Vector3::new(f(&v[0]), f(&v[1]), f(&v[2]))
}

fn mat3(v: &serde_json::Value) -> Matrix3<f64> {
    Matrix3::from_fn(|r, c| f(&v[r][c]))
}

fn max_abs_diff(a: &Matrix3<f64>, b: &Matrix3<f64>) -> f64 {
    (a - b).amax()
}

fn assert_mat_close(got: &Matrix3<f64>, want: &Matrix3<f64>, tol: f64, what: &str) {
    let d = max_abs_diff(got, want);
    assert!(
        d <= tol,
        "{what}: max |Δ| = {d:e} > {tol:e}\ngot {got}want {want}"
    );
}

/// Angle of the rotation `a·bᵀ` (rad), a metric between rotations.
fn rot_dist(a: &Matrix3<f64>, b: &Matrix3<f64>) -> f64 {
    angle_axis_from_rotation(&(a * b.transpose())).norm()
}

// ---------------------------------------------------------------- elementary rotations

#[test]
fn elementary_rotations_match_written_out_matrices() {
    let t = 0.7_f64;
    let (s, c) = (t.sin(), t.cos());
    assert_mat_close(
        &rot_x(t),
        &Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c),
        0.0,
        "rot_x",
    );
    assert_mat_close(
        &rot_y(t),
        &Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c),
        0.0,
        "rot_y",
    );
    assert_mat_close(
        &rot_z(t),
        &Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0),
        0.0,
        "rot_z",
    );
    // The seed's passive R1, R2, R3 (DEVELOPERS.md).
    assert_mat_close(
        &r1(t),
        &Matrix3::new(1.0, 0.0, 0.0, 0.0, c, s, 0.0, -s, c),
        0.0,
        "R1",
    );
    assert_mat_close(
        &r2(t),
        &Matrix3::new(c, 0.0, -s, 0.0, 1.0, 0.0, s, 0.0, c),
        0.0,
        "R2",
    );
    assert_mat_close(
        &r3(t),
        &Matrix3::new(c, s, 0.0, -s, c, 0.0, 0.0, 0.0, 1.0),
        0.0,
        "R3",
    );
}

#[test]
fn active_rotations_turn_vectors_by_the_right_hand_rule() {
    let q = FRAC_PI_2;
    let ex = Vector3::x();
    let ey = Vector3::y();
    let ez = Vector3::z();
    assert!((rot_z(q) * ex - ey).norm() < 1e-15);
    assert!((rot_x(q) * ey - ez).norm() < 1e-15);
    assert!((rot_y(q) * ez - ex).norm() < 1e-15);
    // Passive: re-express a fixed vector in turned axes, the inverse.
    assert!((r3(q) * ey - ex).norm() < 1e-15);
    assert!((r1(q) * ez - ey).norm() < 1e-15);
    assert!((r2(q) * ex - ez).norm() < 1e-15);
}

#[test]
fn angle_helpers_wrap_into_their_ranges() {
    assert_eq!(deg(PI), 180.0);
    assert_eq!(rad(180.0), PI);
    for &(x, w) in &[
        (0.0, 0.0),
        (PI, PI),
        (-PI, PI),
        (3.0 * PI, PI),
        (-0.5, -0.5),
        (TAU + 0.25, 0.25),
    ] {
        assert!(
            (wrap_pi(x) - w).abs() < 1e-15,
            "wrap_pi({x}) = {}",
            wrap_pi(x)
        );
    }
    for &(x, w) in &[(0.0, 0.0), (-0.5, TAU - 0.5), (TAU, 0.0), (-1e-300, 0.0)] {
        let y = wrap_two_pi(x);
        assert!((0.0..TAU).contains(&y), "wrap_two_pi({x}) = {y}");
        assert!((y - w).abs() < 1e-15, "wrap_two_pi({x}) = {y}");
    }
}

// ---------------------------------------------------------------- boresight, seed Eq. (1)

/// The seed's Eq. (1), written out element by element.
fn eq1_written_out(x: f64, y: f64, z: f64) -> Matrix3<f64> {
    let (sx, cx, sy, cy, sz, cz) = (x.sin(), x.cos(), y.sin(), y.cos(), z.sin(), z.cos());
    Matrix3::new(
        cy * cz,
        cy * sz,
        -sy,
        sx * sy * cz - cx * sz,
        sx * sy * sz + cx * cz,
        sx * cy,
        cx * sy * cz + sx * sz,
        cx * sy * sz - sx * cz,
        cx * cy,
    )
}

/// R_c^b for Θ = (10°, −20°, 30°) and other angle sets against Eq. (1) written out by hand.
#[test]
fn boresight_rcb_matches_written_out_eq1() {
    for &(x, y, z) in &[
        (10.0, -20.0, 30.0),
        (-170.0, 75.0, 135.0),
        (0.01, 0.02, -0.03),
        (95.0, -89.0, -179.0),
    ] {
        let a = BoresightAngles::from_deg(x, y, z);
        let want = eq1_written_out(rad(x), rad(y), rad(z));
        assert_mat_close(&boresight_rcb(&a), &want, 2e-16, "R_c^b");
    }
    // The numbers, for Θ = (10°, −20°, 30°): R11 = cos 20°·cos 30°, R13 = sin 20° (by hand).
    let r = boresight_rcb(&BoresightAngles::from_deg(10.0, -20.0, 30.0));
    assert!((r[(0, 0)] - 0.813_797_681_349_373_7).abs() < 1e-15);
    assert!((r[(0, 2)] - 0.342_020_143_325_668_7).abs() < 1e-15);
}

#[test]
fn boresight_angles_serde_and_degrees() {
    let a = BoresightAngles::from_deg(1.5, -2.0, 3.25);
    let s = serde_json::to_string(&a).expect("serialise");
    assert!(
        s.contains("theta_x_rad") && s.contains("theta_z_rad"),
        "{s}"
    );
    let b: BoresightAngles = serde_json::from_str(&s).expect("deserialise");
    assert_eq!(a, b);
    let d = a.to_deg();
    assert!(
        (d[0] - 1.5).abs() < 1e-13 && (d[1] + 2.0).abs() < 1e-13 && (d[2] - 3.25).abs() < 1e-13
    );
    assert_eq!(boresight_rcb(&BoresightAngles::ZERO), Matrix3::identity());
}

/// A nadir camera whose image top points to the nose: `M` = [[0,−1,0],[1,0,0],[0,0,1]].
/// With Θ = 0 the optical axis is body down and the image "up" direction (−y_cam) is forward.
#[test]
fn body_from_cam_applies_the_mount_then_the_boresight() {
    let mount = Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
    let b = body_from_cam(&BoresightAngles::ZERO, &mount);
    assert!(
        (b * Vector3::z() - Vector3::z()).norm() < 1e-15,
        "optical axis = down"
    );
    assert!(
        (b * -Vector3::y() - Vector3::x()).norm() < 1e-15,
        "image top = forward"
    );
    assert!(
        (b * Vector3::x() - Vector3::y()).norm() < 1e-15,
        "image right = right"
    );
    // With angles: exactly R_c^b · M, R_c^b written out.
    let a = BoresightAngles::from_deg(0.5, -1.0, 2.0);
    let want = eq1_written_out(rad(0.5), rad(-1.0), rad(2.0)) * mount;
    assert_mat_close(&body_from_cam(&a, &mount), &want, 2e-16, "body_from_cam");
}

/// ∂R_c^b/∂Θ against central differences of the written-out Eq. (1).
#[test]
fn boresight_jacobian_vs_finite_differences() {
    for &(x, y, z) in &[
        (0.1, -0.2, 0.3),
        (2.5, 1.4, -3.0),
        (0.0, 0.0, 0.0),
        (-1.0, -1.5, 0.7),
    ] {
        let jac = boresight_rcb_jacobian(&BoresightAngles::new(x, y, z));
        let h = 1e-6;
        let fd = [
            (eq1_written_out(x + h, y, z) - eq1_written_out(x - h, y, z)) / (2.0 * h),
            (eq1_written_out(x, y + h, z) - eq1_written_out(x, y - h, z)) / (2.0 * h),
            (eq1_written_out(x, y, z + h) - eq1_written_out(x, y, z - h)) / (2.0 * h),
        ];
        for k in 0..3 {
            assert_mat_close(&jac[k], &fd[k], 1e-9, "dR/dTheta");
        }
    }
}

fn angle_close(a: f64, b: f64, tol: f64) -> bool {
    wrap_pi(a - b).abs() <= tol
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, failure_persistence: None, ..ProptestConfig::default() })]

    /// All quadrants: Θx, Θz in (−π, π], Θy in (−π/2, π/2).
    #[test]
    fn boresight_angles_round_trip_all_quadrants(
        x in -PI..PI, y in -(FRAC_PI_2 - 1e-3)..(FRAC_PI_2 - 1e-3), z in -PI..PI,
    ) {
        let a = BoresightAngles::new(x, y, z);
        let r = boresight_rcb(&a);
        let b = boresight_angles_from_rcb(&r);
        // Conditioning of the angles: ~eps / cos Θy ≤ 2e-13 here.
        prop_assert!(angle_close(b.theta_x_rad, x, 1e-11), "{a:?} -> {b:?}");
        prop_assert!((b.theta_y_rad - y).abs() <= 1e-11, "{a:?} -> {b:?}");
        prop_assert!(angle_close(b.theta_z_rad, z, 1e-11), "{a:?} -> {b:?}");
        prop_assert!(b.theta_x_rad > -PI && b.theta_x_rad <= PI);
        prop_assert!(b.theta_z_rad > -PI && b.theta_z_rad <= PI);
        prop_assert!(max_abs_diff(&boresight_rcb(&b), &r) < 3e-15);
    }

    /// Near and at gimbal lock (Θy within 1e-3 rad of ±90°, down to exactly ±90°) the
    /// individual angles are ill-conditioned but the rebuilt matrix must equal the input.
    #[test]
    fn boresight_angles_stable_near_gimbal_lock(
        x in -PI..PI, z in -PI..PI, dy_exp in -16.0f64..-3.0, sign in prop::bool::ANY, exact in prop::bool::ANY,
    ) {
        let s = if sign { 1.0 } else { -1.0 };
        let y = if exact { s * FRAC_PI_2 } else { s * (FRAC_PI_2 - 10f64.powf(dy_exp)) };
        let r = boresight_rcb(&BoresightAngles::new(x, y, z));
        let b = boresight_angles_from_rcb(&r);
        prop_assert!(max_abs_diff(&boresight_rcb(&b), &r) < 4e-15, "{b:?}");
        prop_assert!((b.theta_y_rad - y).abs() < 1e-7);
        if exact {
            // The documented convention: Θz = 0 at the lock, Θx carries the rotation.
            prop_assert_eq!(b.theta_z_rad, 0.0);
        }
    }

    #[test]
    fn rph_round_trip_all_quadrants(
        roll in -PI..PI, pitch in -(FRAC_PI_2 - 1e-3)..(FRAC_PI_2 - 1e-3), heading in 0.0..TAU,
    ) {
        let c = ned_from_body_rph(roll, pitch, heading);
        let (r, p, h) = rph_from_ned_from_body(&c);
        prop_assert!(angle_close(r, roll, 1e-11));
        prop_assert!((p - pitch).abs() < 1e-11);
        prop_assert!(angle_close(h, heading, 1e-11));
        prop_assert!((0.0..TAU).contains(&h));
        prop_assert!(max_abs_diff(&ned_from_body_rph(r, p, h), &c) < 3e-15);
    }

    #[test]
    fn rph_stable_near_gimbal_lock(
        roll in -PI..PI, heading in 0.0..TAU, dp_exp in -16.0f64..-3.0, sign in prop::bool::ANY, exact in prop::bool::ANY,
    ) {
        let s = if sign { 1.0 } else { -1.0 };
        let pitch = if exact { s * FRAC_PI_2 } else { s * (FRAC_PI_2 - 10f64.powf(dp_exp)) };
        let c = ned_from_body_rph(roll, pitch, heading);
        let (r, p, h) = rph_from_ned_from_body(&c);
        prop_assert!(max_abs_diff(&ned_from_body_rph(r, p, h), &c) < 4e-15);
        prop_assert!((0.0..TAU).contains(&h));
        if exact {
            prop_assert_eq!(r, 0.0);
        }
    }

    #[test]
    fn opk_round_trip_all_quadrants(
        om in -PI..PI, ph in -(FRAC_PI_2 - 1e-3)..(FRAC_PI_2 - 1e-3), ka in -PI..PI,
    ) {
        let m = map_from_cam_photo_opk(om, ph, ka);
        let (o, p, k) = opk_from_map_from_cam_photo(&m);
        prop_assert!(angle_close(o, om, 1e-11));
        prop_assert!((p - ph).abs() < 1e-11);
        prop_assert!(angle_close(k, ka, 1e-11));
        prop_assert!(max_abs_diff(&map_from_cam_photo_opk(o, p, k), &m) < 3e-15);
    }

    #[test]
    fn opk_stable_near_gimbal_lock(
        om in -PI..PI, ka in -PI..PI, dp_exp in -16.0f64..-3.0, sign in prop::bool::ANY, exact in prop::bool::ANY,
    ) {
        let s = if sign { 1.0 } else { -1.0 };
        let ph = if exact { s * FRAC_PI_2 } else { s * (FRAC_PI_2 - 10f64.powf(dp_exp)) };
        let m = map_from_cam_photo_opk(om, ph, ka);
        let (o, p, k) = opk_from_map_from_cam_photo(&m);
        prop_assert!(max_abs_diff(&map_from_cam_photo_opk(o, p, k), &m) < 4e-15);
        if exact {
            prop_assert_eq!(k, 0.0);
        }
    }
}

/// The OPK formulas of REFERENCE.md §3.1 (Orthority): ω = atan2(−R23, R33), φ = asin(R13),
/// κ = atan2(−R12, R11), away from the lock.
#[test]
fn opk_matches_the_orthority_closed_form() {
    for &(o, p, k) in &[(0.1, -0.2, 0.3), (3.0, 1.2, -2.9), (-2.0, -1.5, 1.0)] {
        let m = map_from_cam_photo_opk(o, p, k);
        let (ow, pw, kw) = (
            (-m[(1, 2)]).atan2(m[(2, 2)]),
            m[(0, 2)].asin(),
            (-m[(0, 1)]).atan2(m[(0, 0)]),
        );
        let (og, pg, kg) = opk_from_map_from_cam_photo(&m);
        assert!(
            angle_close(og, ow, 1e-14) && (pg - pw).abs() < 1e-14 && angle_close(kg, kw, 1e-14)
        );
    }
}

#[test]
fn ned_from_body_matches_written_out_matrix() {
    let (r, p, h) = (rad(5.0), rad(-10.0), rad(200.0));
    let (sr, cr, sp, cp, sh, ch) = (r.sin(), r.cos(), p.sin(), p.cos(), h.sin(), h.cos());
    let want = Matrix3::new(
        ch * cp,
        ch * sp * sr - sh * cr,
        ch * sp * cr + sh * sr,
        sh * cp,
        sh * sp * sr + ch * cr,
        sh * sp * cr - ch * sr,
        -sp,
        cp * sr,
        cp * cr,
    );
    assert_mat_close(&ned_from_body_rph(r, p, h), &want, 2e-16, "ned_from_body");
    // Physical: heading 90° → nose points east; pitch +10° → nose up (negative down).
    let c = ned_from_body_rph(0.0, 0.0, rad(90.0));
    assert!((c * Vector3::x() - Vector3::y()).norm() < 1e-15);
    let c = ned_from_body_rph(0.0, rad(10.0), 0.0);
    assert!((c * Vector3::x()).z < -0.17);
    // Roll +10° → right wing down (body y gains a positive down component).
    let c = ned_from_body_rph(rad(10.0), 0.0, 0.0);
    assert!((c * Vector3::y()).z > 0.17);
    let (_, _, hh) = rph_from_ned_from_body(&ned_from_body_rph(0.1, 0.2, rad(-30.0)));
    assert!((hh - rad(330.0)).abs() < 1e-13, "heading in [0, 2π): {hh}");
}

#[test]
fn opk_matches_written_out_matrix() {
    let (o, p, k) = (rad(2.0), rad(-3.0), rad(120.0));
    let (sw, cw, sf, cf, sk, ck) = (o.sin(), o.cos(), p.sin(), p.cos(), k.sin(), k.cos());
    let want = Matrix3::new(
        cf * ck,
        -cf * sk,
        sf,
        cw * sk + sw * sf * ck,
        cw * ck - sw * sf * sk,
        -sw * cf,
        sw * sk - cw * sf * ck,
        sw * ck + cw * sf * sk,
        cw * cf,
    );
    assert_mat_close(&map_from_cam_photo_opk(o, p, k), &want, 2e-16, "opk");
}

#[test]
fn camera_flip_is_diag_1_m1_m1_and_its_own_inverse() {
    let f = cam_photo_from_cam();
    assert_eq!(f, Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, -1.0)));
    assert_eq!(f, CAM_PHOTO_FROM_CAM);
    assert_eq!(f * f, Matrix3::identity());
    // A point in front of a vision camera (z > 0) is behind in photogrammetric axes (z < 0),
    // and a point low in the image (y_cam > 0) has y_photo < 0.
    let p = f * Vector3::new(0.1, 0.2, 5.0);
    assert_eq!(p, Vector3::new(0.1, -0.2, -5.0));
    // A nadir photo with ω = φ = κ = 0 looks down: map_from_cam (vision) sends +z_cam to −Up.
    let map_from_cam = map_from_cam_photo_opk(0.0, 0.0, 0.0) * f;
    assert_eq!(map_from_cam * Vector3::z(), -Vector3::z());
}

// ---------------------------------------------------------------- Rodrigues vs OpenCV

/// Both directions against `cv2.Rodrigues` (OpenCV 4.6.0).
///
/// Measured (and asserted) accuracy:
/// - vec → mat: all 10 cases, including 1e-9-scale, exactly π and π − 1e-7, to ≤ 1e-12
///   (measured max 4.4e-16); the 3×9 Jacobian to ≤ 1e-12 (measured 3.9e-16) except at
///   |r| = 2.3e-9, where OpenCV's own Jacobian is off by 9.0e-10 (it divides by θ) and ours
///   equals the exact first-order expression;
/// - mat → vec, ordinary angles: ours = OpenCV to ≤ 1e-12 (at exactly π up to the free sign
///   of the axis);
/// - mat → vec near 0 and π (sin θ < 1e-5) OpenCV loses accuracy: below sin θ = 1e-5 with
///   cos θ > 0 it returns exactly 0 (error = |r|: 2.3e-9 rad on the stored case), and near π
///   it takes θ = acos((tr R − 1)/2), whose error is ε / sin θ (1.1e-9 rad at π − 1e-7).
///   There we assert that ours recovers the true vector (the input of the vec → mat call
///   that made the matrix) to ≤ 1e-15·|r| + 6e-16 (measured 5.1e-16 at π − 1e-7, 0 at
///   2.3e-9), and differs from OpenCV by no more than OpenCV's own error (+1e-15).
#[test]
fn rodrigues_matches_opencv_both_directions() {
    let j = read_json("reference_projections/opencv_geometry.json");
    let fwd = j["rodrigues_vec_to_mat"].as_array().expect("array");
    assert_eq!(fwd.len(), 10);
    let mut worst_fwd = 0.0_f64;
    let mut worst_jac = 0.0_f64;
    for case in fwd {
        let r = vec3(&case["rvec"]);
        let want = mat3(&case["R"]);
        let got = rotation_from_angle_axis(&r);
        worst_fwd = worst_fwd.max(max_abs_diff(&got, &want));
        // OpenCV's 3×9 Jacobian dR_flat[j]/dr_i.
        let jac = rotation_from_angle_axis_jacobian(&r);
        let mut d_jac = 0.0_f64;
        for (i, row) in jac.iter().enumerate() {
            for (k, v) in row.iter().enumerate() {
                d_jac = d_jac.max((v - f(&case["jacobian_3x9"][i][k])).abs());
            }
        }
        let theta = r.norm();
        if theta == 0.0 || theta > 1e-5 {
            worst_jac = worst_jac.max(d_jac);
        } else {
            // OpenCV divides by θ: at θ = 2.3e-9 its Jacobian is off by 9.0e-10 (measured).
            // Ours there is the exact first-order one, skew(e_i) + ½(skew(e_i)·K + K·skew(e_i)).
            println!("rodrigues jacobian at |r| = {theta:e}: OpenCV differs by {d_jac:.2e}");
            assert!(d_jac < 1e-9, "{d_jac:e}");
            let k = skew(&r);
            for (i, row) in jac.iter().enumerate() {
                let ei = skew(&Vector3::ith(i, 1.0));
                let first = ei + (ei * k + k * ei) * 0.5;
                for (j, v) in row.iter().enumerate() {
                    assert!((v - first[(j / 3, j % 3)]).abs() < 1e-17);
                }
            }
        }
    }
    assert!(worst_fwd <= 1e-12, "vec→mat worst {worst_fwd:e}");
    assert!(worst_jac <= 1e-12, "jacobian worst {worst_jac:e}");
    println!("rodrigues vec→mat: max |ΔR| = {worst_fwd:e}, max |ΔJ| = {worst_jac:e}");

    let inv = j["rodrigues_mat_to_vec"].as_array().expect("array");
    assert_eq!(inv.len(), 14);
    let (mut n_ordinary, mut n_edge) = (0, 0);
    let mut worst_cv_edge = 0.0_f64;
    let mut worst_ours_edge = 0.0_f64;
    for (idx, case) in inv.iter().enumerate() {
        let m = mat3(&case["R"]);
        let cv = vec3(&case["rvec"]);
        // OpenCV orthonormalises its input with an SVD; we do it explicitly.
        let m_rot = if is_rotation(&m, 1e-12) {
            m
        } else {
            nearest_rotation(&m).expect("rotation")
        };
        let ours = angle_axis_from_rotation(&m_rot);
        assert!(rot_dist(&rotation_from_angle_axis(&ours), &m_rot) < 1e-15);
        // The truth, when this matrix came from a vec→mat case.
        let truth = fwd
            .iter()
            .find(|c| max_abs_diff(&mat3(&c["R"]), &m) == 0.0)
            .map(|c| vec3(&c["rvec"]));
        let edge = truth.is_some_and(|t| t.norm() > 0.0 && t.norm().sin() < 1e-5);
        if edge {
            n_edge += 1;
            let t = truth.expect("edge cases have a truth");
            let cv_err = (cv - t).norm();
            let our_err = (ours - t).norm();
            println!(
                "rodrigues mat→vec case {idx}: |r| = {:.17}: OpenCV error {cv_err:.3e}, ours {our_err:.3e}",
                t.norm()
            );
            assert!(
                our_err <= 1e-15 * t.norm() + 6e-16,
                "case {idx}: {our_err:e}"
            );
            assert!((ours - cv).norm() <= cv_err + 1e-15);
            worst_cv_edge = worst_cv_edge.max(cv_err);
            worst_ours_edge = worst_ours_edge.max(our_err);
        } else {
            n_ordinary += 1;
            // At π the sign of the axis is free: r and −r are the same rotation.
            let at_pi = (PI - cv.norm()).abs() < 1e-12;
            let d = if at_pi {
                (ours - cv).norm().min((ours + cv).norm())
            } else {
                (ours - cv).norm()
            };
            assert!(
                d <= 1e-12,
                "case {idx}: ours {ours:?} vs OpenCV {cv:?}: {d:e}"
            );
            if let Some(t) = truth {
                assert!(
                    (ours - t).norm() <= 2e-15,
                    "case {idx}: {ours:?} vs truth {t:?}"
                );
            }
        }
    }
    assert_eq!((n_ordinary, n_edge), (11, 3));
    // The stored edge cases do show OpenCV's loss of accuracy.
    assert!(worst_cv_edge > 1e-9, "{worst_cv_edge:e}");
    assert!(worst_ours_edge < 1e-15, "{worst_ours_edge:e}");
}

/// The non-orthogonal input (3 + 1e-6 noise): OpenCV's SVD orthonormalisation is reproduced
/// by `nearest_rotation`.
#[test]
fn nearest_rotation_reproduces_opencv_orthonormalisation() {
    let j = read_json("reference_projections/opencv_geometry.json");
    let inv = j["rodrigues_mat_to_vec"].as_array().expect("array");
    let noisy: Vec<_> = inv
        .iter()
        .filter(|c| !is_rotation(&mat3(&c["R"]), 1e-12))
        .collect();
    assert_eq!(noisy.len(), 1);
    let m = mat3(&noisy[0]["R"]);
    let r = nearest_rotation(&m).expect("rotation");
    assert!(is_rotation(&r, 1e-15));
    let ours = angle_axis_from_rotation(&r);
    let cv = vec3(&noisy[0]["rvec"]);
    assert!((ours - cv).norm() < 1e-12, "{ours:?} vs {cv:?}");
    // Garbage in, typed error out.
    assert!(nearest_rotation(&Matrix3::zeros()).is_err());
    assert!(nearest_rotation(&Matrix3::from_element(f64::NAN)).is_err());
    // A reflection is turned into the nearest proper rotation.
    let refl = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, -1.0));
    let fixed = nearest_rotation(&refl).expect("rotation");
    assert!(fixed.determinant() > 0.0);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, failure_persistence: None, ..ProptestConfig::default() })]

    /// Round trip over directions and angles from 1e-12 to π (log-spaced near both ends).
    #[test]
    fn angle_axis_round_trip(
        ax in -1.0f64..1.0, ay in -1.0f64..1.0, az in -1.0f64..1.0,
        e in -12.0f64..0.0, near_pi in prop::bool::ANY,
    ) {
        let n = Vector3::new(ax, ay, az);
        prop_assume!(n.norm() > 1e-3);
        let n = n.normalize();
        let theta = if near_pi { PI - 10f64.powf(e) * PI } else { 10f64.powf(e) * PI };
        let r = n * theta;
        let m = rotation_from_angle_axis(&r);
        prop_assert!(is_rotation(&m, 2e-15));
        let back = angle_axis_from_rotation(&m);
        // Absolute accuracy ~eps at all angles; relative accuracy for tiny angles.
        prop_assert!((back - r).norm() <= 2e-15 * theta.max(1.0), "{r:?} -> {back:?}");
        if theta < 1e-3 {
            prop_assert!((back - r).norm() <= 1e-15 * theta, "{r:?} -> {back:?}");
        }
    }

    /// The analytic Jacobian against central differences.
    #[test]
    fn angle_axis_jacobian_vs_finite_differences(
        rx in -2.0f64..2.0, ry in -2.0f64..2.0, rz in -2.0f64..2.0, scale_exp in -8.0f64..0.2,
    ) {
        let r = Vector3::new(rx, ry, rz) * 10f64.powf(scale_exp);
        let jac = rotation_from_angle_axis_jacobian(&r);
        let h = 1e-6;
        for i in 0..3 {
            let mut dp = r; dp[i] += h;
            let mut dm = r; dm[i] -= h;
            let d = (rotation_from_angle_axis(&dp) - rotation_from_angle_axis(&dm)) / (2.0 * h);
            for rr in 0..3 { for cc in 0..3 {
                prop_assert!((jac[i][3 * rr + cc] - d[(rr, cc)]).abs() < 1e-8);
            }}
        }
    }

    #[test]
    fn quaternion_round_trip_and_agreement_with_nalgebra(
        ax in -1.0f64..1.0, ay in -1.0f64..1.0, az in -1.0f64..1.0, theta in 0.0..PI,
    ) {
        let n = Vector3::new(ax, ay, az);
        prop_assume!(n.norm() > 1e-3);
        let r = n.normalize() * theta;
        let m = rotation_from_angle_axis(&r);
        let q = quaternion_from_rotation(&m);
        prop_assert!(q.w >= 0.0);
        prop_assert!(max_abs_diff(&rotation_from_quaternion(&q), &m) < 2e-15);
        // Independent: nalgebra's own conversion (Hamilton), up to the sign of q.
        let qn = UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(m));
        let d = (q.coords - qn.coords).norm().min((q.coords + qn.coords).norm());
        prop_assert!(d < 1e-14);
        // w = cos(θ/2).
        prop_assert!((q.w - (0.5 * theta).cos()).abs() < 2e-15);
    }
}

#[test]
fn quaternion_is_hamilton_and_serialised_w_first() {
    // 90° about z: q = (cos 45°, 0, 0, sin 45°), turns x into y.
    let m = rot_z(FRAC_PI_2);
    let q = quaternion_from_rotation(&m);
    let wxyz = quaternion_to_wxyz(&q);
    let h = 0.5_f64.sqrt();
    for (a, b) in wxyz.iter().zip([h, 0.0, 0.0, h]) {
        assert!((a - b).abs() < 1e-15, "{wxyz:?}");
    }
    assert!((q * Vector3::x() - Vector3::y()).norm() < 1e-15);
    // Hamilton product: composing q(90° z) twice = 180° about z.
    let q2 = q * q;
    assert!((rotation_from_quaternion(&q2) - rot_z(PI)).amax() < 1e-15);
    let back = quaternion_from_wxyz(wxyz).expect("unit");
    assert!((back.coords - q.coords).norm() < 1e-16);
    // Not normalised on input: normalised on output.
    let q3 = quaternion_from_wxyz([2.0, 0.0, 0.0, 0.0]).expect("normalise");
    assert_eq!(quaternion_to_wxyz(&q3), [1.0, 0.0, 0.0, 0.0]);
    assert!(matches!(
        quaternion_from_wxyz([0.0; 4]),
        Err(GeomError::BadQuaternion { .. })
    ));
    assert!(quaternion_from_wxyz([f64::NAN, 0.0, 0.0, 1.0]).is_err());
}

// ---------------------------------------------------------------- geodesy

#[test]
fn geodesy_known_points() {
    let cases = [
        (
            Geodetic::new(0.0, 0.0, 0.0),
            Vector3::new(WGS84_A_M, 0.0, 0.0),
        ),
        (
            Geodetic::from_deg(0.0, 90.0, 0.0),
            Vector3::new(0.0, WGS84_A_M, 0.0),
        ),
        (
            Geodetic::from_deg(0.0, 180.0, 10.0),
            Vector3::new(-WGS84_A_M - 10.0, 0.0, 0.0),
        ),
        (
            Geodetic::from_deg(90.0, 0.0, 0.0),
            Vector3::new(0.0, 0.0, WGS84_B_M),
        ),
        (
            Geodetic::from_deg(-90.0, 0.0, 100.0),
            Vector3::new(0.0, 0.0, -WGS84_B_M - 100.0),
        ),
    ];
    for (g, want) in &cases {
        let p = ecef_from_geodetic(g);
        assert!((p - want).norm() < 1e-9, "{g:?}: {p:?} vs {want:?}");
    }
    // b = 6 356 752.314 245 m (WGS84 published value).
    assert!((WGS84_B_M - 6_356_752.314_245).abs() < 1e-6);
    // Inverse at the poles and on the equator, exact.
    let g = geodetic_from_ecef(&Vector3::new(0.0, 0.0, WGS84_B_M + 500.0));
    assert_eq!(g.lat_rad, FRAC_PI_2);
    assert!((g.h_m - 500.0).abs() < 1e-9);
    let g = geodetic_from_ecef(&Vector3::new(0.0, 0.0, -WGS84_B_M + 500.0));
    assert_eq!(g.lat_rad, -FRAC_PI_2);
    assert!((g.h_m + 500.0).abs() < 1e-9);
    let g = geodetic_from_ecef(&Vector3::new(WGS84_A_M - 20.0, 0.0, 0.0));
    assert_eq!(g.lat_rad, 0.0);
    assert!((g.h_m + 20.0).abs() < 1e-9);
    // The centre: documented degenerate answer, no NaN.
    let g = geodetic_from_ecef(&Vector3::zeros());
    assert!(g.lat_rad.is_finite() && (g.h_m + WGS84_B_M).abs() < 1e-9);
}

#[test]
fn geodetic_check_rejects_bad_input() {
    assert!(Geodetic::from_deg(90.0, 540.0, -400.0).check().is_ok());
    assert!(Geodetic::from_deg(-90.0, 0.0, 0.0).check().is_ok());
    let e = Geodetic::from_deg(90.5, 0.0, 0.0).check().unwrap_err();
    assert!(
        matches!(
            e,
            GeomError::BadGeodetic {
                field: "lat_rad",
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("lat_rad"));
    assert!(Geodetic::new(0.0, f64::NAN, 0.0).check().is_err());
    assert!(Geodetic::new(0.0, 0.0, f64::INFINITY).check().is_err());
}

/// Distance (m) between two geodetic positions, via ECEF.
fn geo_dist_m(a: &Geodetic, b: &Geodetic) -> f64 {
    (ecef_from_geodetic(a) - ecef_from_geodetic(b)).norm()
}

/// The round-trip error in geodetic terms (lat and lon converted to metres on the surface,
/// h directly), so that it does not hide behind ECEF rounding.
fn geodetic_error_m(a: &Geodetic, b: &Geodetic) -> f64 {
    let r = WGS84_A_M + a.h_m.max(0.0);
    let dlat = (a.lat_rad - b.lat_rad).abs() * r;
    let dlon = wrap_pi(a.lon_rad - b.lon_rad).abs() * r * a.lat_rad.cos();
    dlat.max(dlon).max((a.h_m - b.h_m).abs())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, failure_persistence: None, ..ProptestConfig::default() })]

    /// Anywhere on Earth, h from −500 m to 20 km: geodetic → ECEF → geodetic to < 3e-9 m
/// (the brief asks for 1e-6 m; see `geodesy_round_trip_grid` for the rounding floor).
    #[test]
    fn geodesy_round_trip_terrestrial(
        lat in -FRAC_PI_2..=FRAC_PI_2, lon in -PI..PI, h in -500.0f64..20_000.0,
    ) {
        let g = Geodetic::new(lat, lon, h);
        let back = geodetic_from_ecef(&ecef_from_geodetic(&g));
        let e = geodetic_error_m(&g, &back);
        prop_assert!(e < 4e-9, "{g:?} -> {back:?}: {e:e} m");
    }

    /// Near the poles (within 1e-6 rad … 1e-2 rad), where p → 0.
    #[test]
    fn geodesy_round_trip_near_poles(
        dlat_exp in -12.0f64..-2.0, north in prop::bool::ANY, lon in -PI..PI, h in -500.0f64..20_000.0,
    ) {
        let lat = (FRAC_PI_2 - 10f64.powf(dlat_exp)) * if north { 1.0 } else { -1.0 };
        let g = Geodetic::new(lat, lon, h);
        let back = geodetic_from_ecef(&ecef_from_geodetic(&g));
        prop_assert!((back.h_m - h).abs() < 4e-9);
        prop_assert!(geo_dist_m(&g, &back) < 4e-9);
        prop_assert!((back.lat_rad - lat).abs() * WGS84_A_M < 4e-9);
    }

    /// And beyond: −10 km to 40 000 km (above geostationary orbit).
    #[test]
    fn geodesy_round_trip_extreme_heights(
        lat in -FRAC_PI_2..=FRAC_PI_2, lon in -PI..PI, h_exp in 4.3f64..7.6, below in prop::bool::ANY,
    ) {
        let h = if below { -10_000.0 } else { 10f64.powf(h_exp) };
        let g = Geodetic::new(lat, lon, h);
        let back = geodetic_from_ecef(&ecef_from_geodetic(&g));
        let e = geodetic_error_m(&g, &back);
        // ECEF spacing of doubles is |p|·1.1e-16…2.2e-16 (1e-8 m at 40 000 km).
        let tol = 4e-9_f64.max((WGS84_A_M + h) * 5e-16);
        prop_assert!(e < tol, "{g:?} -> {back:?}: {e:e} m");
    }
}

/// A deterministic sweep: every 0.25° of latitude plus 1e-3 … 1e-12 rad from each pole,
/// 7 longitudes, heights −500 m … 20 km. Measured worst round trip: printed; asserted
/// < 3e-9 m (a few units in the last place of ECEF coordinates, whose spacing is 9.3e-10 m
/// at the Earth's radius: the iteration itself converges far below that).
#[test]
fn geodesy_round_trip_grid() {
    let mut lats: Vec<f64> = (0..=720)
        .map(|i| rad(-90.0 + 0.25 * f64::from(i)))
        .collect();
    for e in 3..=12 {
        let d = 10f64.powi(-e);
        lats.extend([FRAC_PI_2 - d, -FRAC_PI_2 + d]);
    }
    let mut worst = (0.0_f64, Geodetic::new(0.0, 0.0, 0.0));
    for &lat in &lats {
        for lon_deg in [-180.0, -135.0, -60.0, 0.0, 10.0, 90.0, 179.0] {
            for h in [-500.0, 0.0, 408.0, 3000.0, 9000.0, 20_000.0] {
                let g = Geodetic::new(lat, rad(lon_deg), h);
                let back = geodetic_from_ecef(&ecef_from_geodetic(&g));
                let e = geodetic_error_m(&g, &back);
                if e > worst.0 {
                    worst = (e, g);
                }
            }
        }
    }
    println!(
        "geodesy round trip, grid: worst {:e} m at {:?}",
        worst.0, worst.1
    );
    assert!(worst.0 < 3e-9, "{worst:?}");
}

fn geo_from_lonlat_deg(v: &serde_json::Value) -> Geodetic {
    Geodetic::from_deg(f(&v[1]), f(&v[0]), f(&v[2]))
}

/// ECEF against PROJ's `+proj=cart` (forward: closed form in both, so to rounding).
#[test]
fn geodesy_matches_proj_cart_forward() {
    let j = read_json("proj_wgs84/proj_wgs84.json");
    let ins = j["geodetic_to_ecef"]["input_lon_lat_deg_h_m"]
        .as_array()
        .expect("array");
    let outs = j["geodetic_to_ecef"]["ecef_m"].as_array().expect("array");
    assert_eq!(ins.len(), 52);
    let mut worst = 0.0_f64;
    for (i, o) in ins.iter().zip(outs) {
        let p = ecef_from_geodetic(&geo_from_lonlat_deg(i));
        let d = (p - vec3(o)).norm();
        worst = worst.max(d / (1.0 + p.norm() / WGS84_A_M));
    }
    println!("ECEF vs PROJ cart: worst {worst:e} m (per Earth radius)");
    assert!(worst < 5e-9, "{worst:e}");
}

/// geodetic_from_ecef against PROJ's inverse `cart`, which is *not* exact (it misses its own
/// input by up to 4e-6 m at 20 km and 5e-3 m at 1000 km): ours must be within PROJ's own
/// round-trip error of PROJ, and must itself recover the original input to < 1e-8 m.
#[test]
fn geodesy_matches_proj_cart_inverse_within_proj_accuracy() {
    let j = read_json("proj_wgs84/proj_wgs84.json");
    let orig = j["geodetic_to_ecef"]["input_lon_lat_deg_h_m"]
        .as_array()
        .expect("array");
    let ecef = j["ecef_to_geodetic"]["input_ecef_m"]
        .as_array()
        .expect("array");
    let proj = j["ecef_to_geodetic"]["lon_lat_deg_h_m"]
        .as_array()
        .expect("array");
    let mut worst_ours = 0.0_f64;
    for ((o, e), p) in orig.iter().zip(ecef).zip(proj) {
        let g0 = geo_from_lonlat_deg(o);
        let gp = geo_from_lonlat_deg(p);
        let ours = geodetic_from_ecef(&vec3(e));
        let proj_err = geodetic_error_m(&g0, &gp);
        let our_err = geodetic_error_m(&g0, &ours);
        worst_ours = worst_ours.max(our_err);
        // The stored ECEF is PROJ's output printed with 15 decimals: ≤ 1e-9 m off.
        assert!(our_err < 1e-8, "{g0:?}: ours {ours:?} ({our_err:e} m)");
        assert!(
            geodetic_error_m(&gp, &ours) <= proj_err + 1e-8,
            "{g0:?}: PROJ {proj_err:e} m, ours vs PROJ {:e}",
            geodetic_error_m(&gp, &ours)
        );
    }
    println!("geodetic_from_ecef on PROJ's ECEF: worst {worst_ours:e} m");
}

/// Topocentric ENU against PROJ's `+proj=topocentric` (independent implementation).
#[test]
fn enu_matches_proj_topocentric() {
    let j = read_json("proj_wgs84/proj_wgs84.json");
    let t = &j["topocentric"];
    let frame = LocalTangentFrame::new(geo_from_lonlat_deg(&t["origin_lon_lat_deg_h_m"]));
    let ins = t["input_lon_lat_deg_h_m"].as_array().expect("array");
    let outs = t["enu_m"].as_array().expect("array");
    assert_eq!(ins.len(), 17);
    let mut worst = 0.0_f64;
    for (i, o) in ins.iter().zip(outs) {
        let g = geo_from_lonlat_deg(i);
        let enu = frame.enu_from_geodetic(&g);
        worst = worst.max((enu - vec3(o)).norm());
        // And back.
        let back = frame.geodetic_from_enu(&enu);
        assert!(geodetic_error_m(&g, &back) < 1e-8);
    }
    println!("ENU vs PROJ topocentric: worst {worst:e} m");
    assert!(worst < 1e-8, "{worst:e}");
}

/// The ENU frame at the origin: up along the normal, north along the meridian, east along
/// the parallel, checked with finite differences of the geodetic → ECEF map.
#[test]
fn enu_axes_are_the_geodetic_directions() {
    let o = Geodetic::from_deg(-33.9, 18.4, 35.0);
    let frame = LocalTangentFrame::new(o);
    let up = frame.enu_from_geodetic(&Geodetic::new(o.lat_rad, o.lon_rad, o.h_m + 100.0));
    assert!((up - Vector3::new(0.0, 0.0, 100.0)).norm() < 1e-8, "{up:?}");
    let d = 1e-7;
    let n = frame.enu_from_geodetic(&Geodetic::new(o.lat_rad + d, o.lon_rad, o.h_m))
        - frame.enu_from_geodetic(&Geodetic::new(o.lat_rad - d, o.lon_rad, o.h_m));
    let e = frame.enu_from_geodetic(&Geodetic::new(o.lat_rad, o.lon_rad + d, o.h_m))
        - frame.enu_from_geodetic(&Geodetic::new(o.lat_rad, o.lon_rad - d, o.h_m));
    assert!((n.normalize() - Vector3::y()).norm() < 1e-8, "{n:?}");
    assert!((e.normalize() - Vector3::x()).norm() < 1e-8, "{e:?}");
    assert!(frame.enu_from_geodetic(&o).norm() < 1e-9);
    // ECEF-level consistency of the two rotations.
    let enu = ecef_from_enu_rotation(o.lat_rad, o.lon_rad);
    let ned = ecef_from_ned_rotation(o.lat_rad, o.lon_rad);
    assert!(is_rotation(&enu, 1e-15) && is_rotation(&ned, 1e-15));
    assert_mat_close(
        &(enu.transpose() * ned),
        &enu_from_ned_same_point(),
        3e-16,
        "ENU/NED",
    );
    // Serialised as its origin.
    let s = serde_json::to_string(&frame).expect("serialise");
    let back: LocalTangentFrame = serde_json::from_str(&s).expect("deserialise");
    assert_eq!(back, frame);
    assert_eq!(back.origin(), &o);
}

/// The exact NED → ENU rotation for a vehicle 50 km east-north-east of the origin: built by
/// finite differences of the vehicle's own north/east/down directions mapped into the
/// origin's ENU frame (independent of `ecef_from_ned_rotation`), and compared with the naive
/// axis swap: they differ by the meridian convergence γ ≈ Δλ·sin φ about the vertical and a
/// tilt ≈ distance / radius.
#[test]
fn enu_from_ned_at_distant_vehicle_is_exact() {
    let o = Geodetic::from_deg(47.3769, 8.5417, 408.0);
    let frame = LocalTangentFrame::new(o);
    let v = Geodetic::from_deg(47.55, 9.15, 1500.0);
    let exact = frame.enu_from_ned_at(&v);
    assert!(is_rotation(&exact, 1e-15));
    // Independent: directions at the vehicle by central differences, mapped to map ENU.
    let d = 1e-7;
    let at = |dl: f64, dn: f64, dh: f64| {
        frame.enu_from_geodetic(&Geodetic::new(v.lat_rad + dl, v.lon_rad + dn, v.h_m + dh))
    };
    let north = (at(d, 0.0, 0.0) - at(-d, 0.0, 0.0)).normalize();
    let east = (at(0.0, d, 0.0) - at(0.0, -d, 0.0)).normalize();
    let down = (at(0.0, 0.0, -1.0) - at(0.0, 0.0, 1.0)).normalize();
    let fd = Matrix3::from_columns(&[north, east, down]);
    assert_mat_close(&exact, &fd, 1e-8, "enu_from_ned_at vs finite differences");
    // Composed through ECEF by hand.
    let via_ecef = ecef_from_enu_rotation(o.lat_rad, o.lon_rad).transpose()
        * ecef_from_ned_rotation(v.lat_rad, v.lon_rad);
    assert_mat_close(&exact, &via_ecef, 1e-15, "via ECEF");
    // At the origin it is the axis swap.
    assert_mat_close(
        &frame.enu_from_ned_at(&o),
        &enu_from_ned_same_point(),
        3e-16,
        "origin",
    );
    // Versus the naive swap: the meridian convergence.
    let naive = enu_from_ned_same_point();
    let dist = frame.enu_from_geodetic(&v).xy().norm();
    assert!(dist > 45_000.0 && dist < 55_000.0, "{dist}");
    let gamma_expected = (v.lon_rad - o.lon_rad) * (0.5 * (v.lat_rad + o.lat_rad)).sin();
    // The vehicle's north in map axes leans west by γ (meridians converge to the pole).
    let gamma = -north.x.atan2(north.y);
    assert!(
        (gamma - gamma_expected).abs() < 0.01 * gamma_expected,
        "γ = {gamma} vs Δλ·sin φ = {gamma_expected}"
    );
    let diff = rot_dist(&exact, &naive);
    let tilt = dist / 6.37e6;
    let expected = (gamma_expected.powi(2) + tilt.powi(2)).sqrt();
    assert!(
        (diff - expected).abs() < 0.02 * expected,
        "|exact vs naive| = {diff} rad, expected ≈ {expected} rad"
    );
    println!(
        "vehicle {dist:.0} m away: convergence {:.6}°, tilt {:.6}°, total {:.6}°",
        deg(gamma),
        deg(tilt),
        deg(diff)
    );
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, failure_persistence: None, ..ProptestConfig::default() })]

    /// Any origin, any point within ~300 km: map ↔ geodetic ↔ ECEF round trips, the NED → ENU
    /// rotation is a proper rotation equal to the ECEF composition, and map_from_body maps the
    /// body's down axis to the vehicle's own down direction.
    #[test]
    fn tangent_frame_round_trips_anywhere(
        lat0 in -1.5f64..1.5, lon0 in -PI..PI, h0 in -500.0f64..5000.0,
        dlat in -0.03f64..0.03, dlon in -0.03f64..0.03, h in -500.0f64..20_000.0,
        roll in -PI..PI, pitch in -1.5f64..1.5, heading in 0.0..TAU,
    ) {
        let frame = LocalTangentFrame::new(Geodetic::new(lat0, lon0, h0));
        let lat = (lat0 + dlat).clamp(-FRAC_PI_2, FRAC_PI_2);
        let v = Geodetic::new(lat, lon0 + dlon, h);
        let p = frame.enu_from_geodetic(&v);
        let back = frame.geodetic_from_enu(&p);
        prop_assert!(geodetic_error_m(&v, &back) < 1e-8);
        let e = ecef_from_geodetic(&v);
        prop_assert!((frame.ecef_from_enu(&frame.enu_from_ecef(&e)) - e).norm() < 1e-8);
        let r = frame.enu_from_ned_at(&v);
        prop_assert!(is_rotation(&r, 2e-15));
        let via = ecef_from_enu_rotation(lat0, lon0).transpose() * ecef_from_ned_rotation(v.lat_rad, v.lon_rad);
        prop_assert!(max_abs_diff(&r, &via) < 1e-15);
        // Down at the vehicle, in map axes, by finite difference of the height.
        let down = (frame.enu_from_geodetic(&Geodetic::new(v.lat_rad, v.lon_rad, h - 1.0))
            - frame.enu_from_geodetic(&Geodetic::new(v.lat_rad, v.lon_rad, h + 1.0))) / 2.0;
        let m = frame.map_from_body(&v, roll, pitch, heading);
        let body_down_in_map = m * ned_from_body_rph(roll, pitch, heading).transpose() * Vector3::z();
        prop_assert!((body_down_in_map - down).norm() < 1e-8);
    }
}

/// map_from_body and the lever arm: a vehicle at the origin heading east, level: a lever arm
/// 2 m forward, 0.5 m right, 1 m down puts the camera 2 m east, 0.5 m south, 1 m down.
#[test]
fn lever_arm_and_map_from_body() {
    let o = Geodetic::from_deg(52.0, 5.0, 0.0);
    let frame = LocalTangentFrame::new(o);
    let r = frame.map_from_body(&o, 0.0, 0.0, rad(90.0));
    let p_imu = Vector3::new(100.0, 200.0, 30.0);
    let p = camera_position(&p_imu, &r, &Vector3::new(2.0, 0.5, 1.0));
    assert!(
        (p - Vector3::new(102.0, 199.5, 29.0)).norm() < 1e-12,
        "{p:?}"
    );
    // General attitude: exactly enu_from_ned_at · ned_from_body, written out.
    let v = Geodetic::from_deg(52.3, 5.4, 800.0);
    let (ro, pi, he) = (rad(3.0), rad(-2.0), rad(250.0));
    let m = frame.map_from_body(&v, ro, pi, he);
    let want = frame.enu_from_ned_at(&v) * rot_z(he) * rot_y(pi) * rot_x(ro);
    assert_mat_close(&m, &want, 1e-15, "map_from_body");
    let a = Vector3::new(0.3, -0.1, 0.2);
    assert!((camera_position(&p_imu, &m, &a) - (p_imu + want * a)).norm() < 1e-13);
}

// ---------------------------------------------------------------- docs/conventions.md

/// The numbers of each `<!-- geom-check: NAME -->` block in docs/conventions.md.
fn doc_blocks() -> Vec<(String, Vec<(f64, f64)>)> {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("docs/conventions.md");
    let text = std::fs::read_to_string(&path).expect("docs/conventions.md");
    let mut out = Vec::new();
    let mut lines = text.lines();
    while let Some(line) = lines.next() {
        let Some(rest) = line.trim().strip_prefix("<!-- geom-check:") else {
            continue;
        };
        let name = rest.trim_end_matches("-->").trim().to_string();
        assert_eq!(
            lines.next().map(str::trim),
            Some("```text"),
            "{name}: fence"
        );
        // (value, half a unit of its last printed digit)
        let mut nums = Vec::new();
        for l in lines.by_ref() {
            if l.trim() == "```" {
                break;
            }
            // Numbers: the tokens made of digits, '.', '-', 'e' right of the first '=' of a
            // line (or anywhere on a line without '=', for continued matrices).
            let body = l.split_once('=').map_or(l, |(_, b)| b);
            for tok in
                body.split(|c: char| !(c.is_ascii_digit() || c == '.' || c == '-' || c == 'e'))
            {
                let Ok(v) = tok.parse::<f64>() else {
                    continue;
                };
                let (mant, exp) = tok.split_once('e').unwrap_or((tok, "0"));
                let d = mant.split_once('.').map_or(0, |(_, frac)| frac.len());
                let exp: i32 = exp.parse().expect("exponent");
                nums.push((v, 0.51 * 10f64.powi(exp - d as i32)));
            }
        }
        out.push((name, nums));
    }
    out
}

fn fmt_nums(v: &[f64], d: usize) -> String {
    v.iter()
        .map(|x| format!("{x:.d$}"))
        .collect::<Vec<_>>()
        .join(", ")
}

fn mat_nums(m: &Matrix3<f64>) -> Vec<f64> {
    (0..3)
        .flat_map(|r| (0..3).map(move |c| m[(r, c)]))
        .collect()
}

/// The worked examples of docs/conventions.md, computed here. Each entry is the list of
/// numbers of the doc block of that name, in reading order.
fn doc_examples() -> Vec<(&'static str, Vec<f64>)> {
    let mut v = Vec::new();
    // Pixels: principal point of a 4000×3000 image in OpenCV and COLMAP conventions.
    let (w, h) = (4000.0_f64, 3000.0_f64);
    v.push((
        "pixels",
        vec![w, h, (w - 1.0) / 2.0, (h - 1.0) / 2.0, w / 2.0, h / 2.0],
    ));
    // Flip.
    let p = cam_photo_from_cam() * Vector3::new(0.1, 0.2, 5.0);
    v.push(("flip", vec![0.1, 0.2, 5.0, p.x, p.y, p.z]));
    // Boresight.
    let a = BoresightAngles::from_deg(10.0, -20.0, 30.0);
    let rcb = boresight_rcb(&a);
    v.push((
        "boresight_rcb",
        [vec![10.0, -20.0, 30.0], mat_nums(&rcb)].concat(),
    ));
    let mount = Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
    let small = BoresightAngles::from_deg(0.5, -0.25, 1.0);
    let bfc = body_from_cam(&small, &mount);
    let axis = bfc * Vector3::z();
    v.push((
        "body_from_cam",
        [
            mat_nums(&mount),
            vec![0.5, -0.25, 1.0],
            mat_nums(&bfc),
            vec![axis.x, axis.y, axis.z],
        ]
        .concat(),
    ));
    let back =
        boresight_angles_from_rcb(&boresight_rcb(&BoresightAngles::from_deg(40.0, 90.0, 25.0)));
    v.push((
        "gimbal_lock",
        [vec![40.0, 90.0, 25.0], back.to_deg().to_vec()].concat(),
    ));
    // Roll-pitch-heading.
    let c = ned_from_body_rph(rad(2.0), rad(-3.0), rad(120.0));
    let nose = c * Vector3::x();
    let rph = rph_from_ned_from_body(&c);
    v.push((
        "rph",
        [
            vec![2.0, -3.0, 120.0],
            mat_nums(&c),
            vec![nose.x, nose.y, nose.z],
            vec![deg(rph.0), deg(rph.1), deg(rph.2)],
        ]
        .concat(),
    ));
    // ω-φ-κ.
    let m = map_from_cam_photo_opk(rad(1.0), rad(-2.0), rad(95.0));
    let mc = m * cam_photo_from_cam();
    let look = mc * Vector3::z();
    v.push((
        "opk",
        [
            vec![1.0, -2.0, 95.0],
            mat_nums(&m),
            mat_nums(&mc),
            vec![look.x, look.y, look.z],
        ]
        .concat(),
    ));
    // Geodesy.
    let o = Geodetic::from_deg(47.3769, 8.5417, 408.0);
    let e = ecef_from_geodetic(&o);
    v.push(("ecef", vec![47.3769, 8.5417, 408.0, e.x, e.y, e.z]));
    let frame = LocalTangentFrame::new(o);
    let veh = Geodetic::from_deg(47.55, 9.15, 1500.0);
    let enu = frame.enu_from_geodetic(&veh);
    v.push(("enu", vec![47.55, 9.15, 1500.0, enu.x, enu.y, enu.z]));
    let exact = frame.enu_from_ned_at(&veh);
    let north = exact * Vector3::x();
    let gamma = -north.x.atan2(north.y);
    v.push((
        "enu_from_ned",
        [
            mat_nums(&exact),
            vec![
                deg(gamma),
                deg(rot_dist(&exact, &enu_from_ned_same_point())),
            ],
        ]
        .concat(),
    ));
    // Lever arm.
    let mfb = frame.map_from_body(&veh, rad(2.0), rad(-3.0), rad(120.0));
    let lever = Vector3::new(0.25, -0.10, 0.60);
    let p_imu = enu;
    let pc = camera_position(&p_imu, &mfb, &lever);
    v.push((
        "lever_arm",
        [
            vec![0.25, -0.10, 0.60],
            mat_nums(&mfb),
            vec![pc.x, pc.y, pc.z],
            vec![pc.x - p_imu.x, pc.y - p_imu.y, pc.z - p_imu.z],
        ]
        .concat(),
    ));
    // The whole chain: map_from_cam, its ω-φ-κ, where the optical axis hits.
    let map_from_cam = mfb * bfc;
    let (om, ph, ka) = opk_from_map_from_cam_photo(&(map_from_cam * cam_photo_from_cam()));
    v.push((
        "chain",
        [mat_nums(&map_from_cam), vec![deg(om), deg(ph), deg(ka)]].concat(),
    ));
    // Angle-axis and quaternion.
    let r = Vector3::new(0.1, -0.2, 0.3);
    let rm = rotation_from_angle_axis(&r);
    let q = quaternion_to_wxyz(&quaternion_from_rotation(&rm));
    v.push((
        "angle_axis",
        [vec![0.1, -0.2, 0.3, r.norm()], mat_nums(&rm), q.to_vec()].concat(),
    ));
    v
}

/// Every number in docs/conventions.md's check blocks equals what the code computes, to the
/// printed precision; every example has its block and every block its example. Run with
/// `--nocapture` to see the numbers in the doc's format.
#[test]
fn conventions_doc_numbers() {
    let blocks = doc_blocks();
    let examples = doc_examples();
    for (name, nums) in &examples {
        println!("{name}: {}", fmt_nums(nums, 9));
    }
    let names_doc: Vec<_> = blocks.iter().map(|b| b.0.as_str()).collect();
    let names_code: Vec<_> = examples.iter().map(|e| e.0).collect();
    assert_eq!(names_doc, names_code, "doc blocks vs examples");
    for ((name, doc_nums), (_, code_nums)) in blocks.iter().zip(&examples) {
        assert_eq!(
            doc_nums.len(),
            code_nums.len(),
            "{name}: doc has {doc_nums:?}, code {code_nums:?}"
        );
        for (k, ((d, tol), c)) in doc_nums.iter().zip(code_nums).enumerate() {
            assert!(
                (d - c).abs() <= tol + 1e-12,
                "{name}[{k}]: doc {d} vs code {c} (tolerance {tol:e})"
            );
        }
    }
}
