//! Angle-axis (Rodrigues) vectors and unit quaternions.
//!
//! - **Angle-axis** `r = θ·n` (rad, |n| = 1), OpenCV's `rvec` and mrcal's `r`: the matrix
//!   [`rotation_from_angle_axis`] turns vectors by θ about n (active, right-hand rule),
//!   `R = I + sin θ·[n]× + (1 − cos θ)·[n]×²`. Angles are returned in [0, π].
//! - **Quaternions**: Hamilton convention (i² = j² = k² = ijk = −1), `q = (w, x, y, z)` with
//!   `w = cos(θ/2)`, `(x,y,z) = sin(θ/2)·n`, acting as `v' = q v q*` (nalgebra's
//!   [`UnitQuaternion`], which is the same convention). **Every serialised form is w first**:
//!   use [`quaternion_to_wxyz`] / [`quaternion_from_wxyz`], never nalgebra's own serde form,
//!   which writes `[x, y, z, w]`.
//!
//! Accuracy: [`rotation_from_angle_axis`] uses a Taylor series below θ = 1e-4 rad and the
//! half-angle form `1 − cos θ = 2 sin²(θ/2)` elsewhere, so it is accurate to rounding for all
//! θ. [`angle_axis_from_rotation`] goes through a quaternion computed with Shepperd's method
//! (the pivot is the largest of w², x², y², z², so near π it works from the symmetric part of
//! `R`, never from `acos` of the trace) and `θ = 2·atan2(|v|, w)`, accurate to rounding near 0
//! and near π.

use super::GeomError;
use nalgebra::{Matrix3, Quaternion, Rotation3, UnitQuaternion, Vector3};

/// The skew-symmetric cross-product matrix: `skew(a) · b = a × b`.
#[must_use]
pub fn skew(a: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0)
}

/// Rodrigues: the rotation matrix turning vectors by `|r|` (rad) about `r/|r|` (active), as
/// OpenCV's `cv::Rodrigues(rvec)`. `r = 0` gives the identity.
/// Inverse: [`angle_axis_from_rotation`].
///
/// ```
/// use boresight::geom::{angle_axis_from_rotation, rotation_from_angle_axis};
/// use nalgebra::Vector3;
/// let r = Vector3::new(0.0, 0.0, std::f64::consts::FRAC_PI_2); // 90° about z
/// let m = rotation_from_angle_axis(&r);
/// assert!((m * Vector3::x() - Vector3::y()).norm() < 1e-15);
/// assert!((angle_axis_from_rotation(&m) - r).norm() < 1e-15);
/// ```
#[must_use]
pub fn rotation_from_angle_axis(r: &Vector3<f64>) -> Matrix3<f64> {
    let theta2 = r.norm_squared();
    let theta = theta2.sqrt();
    if theta < 1e-4 {
        // R = I + a·K + b·K², K = skew(r), a = sin θ/θ, b = (1 − cos θ)/θ² by their series
        // (truncation error below θ⁶/5040 < 2e-28).
        let a = 1.0 - theta2 / 6.0 + theta2 * theta2 / 120.0;
        let b = 0.5 - theta2 / 24.0 + theta2 * theta2 / 720.0;
        let k = skew(r);
        return Matrix3::identity() + k * a + k * k * b;
    }
    // R = cos θ·I + (1 − cos θ)·n·nᵀ + sin θ·[n]×, with 1 − cos θ = 2 sin²(θ/2).
    let n = r / theta;
    let (s, c) = theta.sin_cos();
    let h = (0.5 * theta).sin();
    let one_minus_c = 2.0 * h * h;
    Matrix3::identity() * c + n * n.transpose() * one_minus_c + skew(&n) * s
}

/// The derivatives of [`rotation_from_angle_axis`]: element `[i][j]` is `∂R_flat[j]/∂r_i`,
/// with `R` flattened row-major (OpenCV's 3×9 Jacobian layout of `cv::Rodrigues(rvec)`).
///
/// Differentiates `R = I + a(θ)·K + b(θ)·K²` (K = `skew(r)`): Taylor series of `a'(θ)/θ` and
/// `b'(θ)/θ` below θ = 0.1 (to θ⁸), closed forms above, so it is accurate to rounding at
/// every angle including r = 0, where it is `∂R/∂r_i = skew(e_i)`.
#[must_use]
pub fn rotation_from_angle_axis_jacobian(r: &Vector3<f64>) -> [[f64; 9]; 3] {
    let t2 = r.norm_squared();
    let t = t2.sqrt();
    let (a, b, da, db) = if t < 0.1 {
        let t4 = t2 * t2;
        let t6 = t4 * t2;
        let t8 = t4 * t4;
        (
            1.0 - t2 / 6.0 + t4 / 120.0 - t6 / 5040.0 + t8 / 362_880.0,
            0.5 - t2 / 24.0 + t4 / 720.0 - t6 / 40_320.0 + t8 / 3_628_800.0,
            // a'(θ)/θ and b'(θ)/θ
            -1.0 / 3.0 + t2 / 30.0 - t4 / 840.0 + t6 / 45_360.0 - t8 / 3_991_680.0,
            -1.0 / 12.0 + t2 / 180.0 - t4 / 6720.0 + t6 / 453_600.0 - t8 / 47_900_160.0,
        )
    } else {
        let (s, c) = t.sin_cos();
        let half = (0.5 * t).sin() / t;
        let a = s / t;
        let b = 2.0 * half * half;
        (a, b, (c - a) / t2, (a - 2.0 * b) / t2)
    };
    let k = skew(r);
    let k2 = k * k;
    let mut out = [[0.0; 9]; 3];
    for (i, row) in out.iter_mut().enumerate() {
        let mut e = Vector3::zeros();
        e[i] = 1.0;
        let ei = skew(&e);
        let d = ei * a + (ei * k + k * ei) * b + k * (da * r[i]) + k2 * (db * r[i]);
        for rr in 0..3 {
            for cc in 0..3 {
                row[3 * rr + cc] = d[(rr, cc)];
            }
        }
    }
    out
}

/// The angle-axis vector `r = θ·n`, θ in [0, π], of a rotation matrix (inverse of
/// [`rotation_from_angle_axis`], as OpenCV's `cv::Rodrigues(R)` for an orthonormal `R`).
///
/// `m` is assumed orthonormal with determinant +1; for a noisy matrix call
/// [`nearest_rotation`] first (OpenCV does that implicitly with an SVD). At exactly θ = π,
/// `r` and `−r` are the same rotation; which one is returned follows the sign of the rounding
/// noise in the antisymmetric part of `m` (largest component positive when it is exactly 0).
#[must_use]
pub fn angle_axis_from_rotation(m: &Matrix3<f64>) -> Vector3<f64> {
    let [w, x, y, z] = quaternion_wxyz_from_matrix(m);
    angle_axis_from_wxyz(w, x, y, z)
}

/// `r = θ·n` from a quaternion (any sign, any norm > 0), θ in [0, π].
fn angle_axis_from_wxyz(w: f64, x: f64, y: f64, z: f64) -> Vector3<f64> {
    // q and −q are the same rotation; take w ≥ 0 so that θ ≤ π.
    let (w, v) = if w < 0.0 {
        (-w, Vector3::new(-x, -y, -z))
    } else {
        (w, Vector3::new(x, y, z))
    };
    let s = v.norm();
    if s == 0.0 {
        return Vector3::zeros();
    }
    // θ = 2·atan2(|v|, w); no cancellation anywhere (atan2 of positive numbers).
    v * (2.0 * s.atan2(w) / s)
}

/// Shepperd's method: a quaternion `[w, x, y, z]` (unit for a rotation matrix, sign arbitrary).
fn quaternion_wxyz_from_matrix(m: &Matrix3<f64>) -> [f64; 4] {
    let (m00, m11, m22) = (m[(0, 0)], m[(1, 1)], m[(2, 2)]);
    let trace = m00 + m11 + m22;
    // 4w² = 1 + tr, 4x² = 1 + m00 − m11 − m22, …; pivot on the largest.
    let cand = [trace, m00, m11, m22];
    let mut k = 0;
    for i in 1..4 {
        if cand[i] > cand[k] {
            k = i;
        }
    }
    let (a, b, c) = (
        m[(2, 1)] - m[(1, 2)], // 4wx
        m[(0, 2)] - m[(2, 0)], // 4wy
        m[(1, 0)] - m[(0, 1)], // 4wz
    );
    let (d, e, f) = (
        m[(1, 0)] + m[(0, 1)], // 4xy
        m[(0, 2)] + m[(2, 0)], // 4xz
        m[(2, 1)] + m[(1, 2)], // 4yz
    );
    match k {
        0 => {
            let t = 2.0 * (1.0 + trace).sqrt(); // 4w
            [0.25 * t, a / t, b / t, c / t]
        }
        1 => {
            let t = 2.0 * (1.0 + m00 - m11 - m22).max(0.0).sqrt(); // 4x
            [a / t, 0.25 * t, d / t, e / t]
        }
        2 => {
            let t = 2.0 * (1.0 - m00 + m11 - m22).max(0.0).sqrt(); // 4y
            [b / t, d / t, 0.25 * t, f / t]
        }
        _ => {
            let t = 2.0 * (1.0 - m00 - m11 + m22).max(0.0).sqrt(); // 4z
            [c / t, e / t, f / t, 0.25 * t]
        }
    }
}

/// The unit quaternion (Hamilton) of a rotation matrix, with `w ≥ 0`.
/// `m` is assumed orthonormal with determinant +1 (see [`nearest_rotation`]).
/// Inverse: [`rotation_from_quaternion`].
#[must_use]
pub fn quaternion_from_rotation(m: &Matrix3<f64>) -> UnitQuaternion<f64> {
    let [w, x, y, z] = quaternion_wxyz_from_matrix(m);
    let s = if w < 0.0 { -1.0 } else { 1.0 };
    UnitQuaternion::from_quaternion(Quaternion::new(s * w, s * x, s * y, s * z))
}

/// The rotation matrix of a unit quaternion: `R · v = q v q*`.
/// Inverse: [`quaternion_from_rotation`].
#[must_use]
pub fn rotation_from_quaternion(q: &UnitQuaternion<f64>) -> Matrix3<f64> {
    q.to_rotation_matrix().into_inner()
}

/// The serialised form of a quaternion: `[w, x, y, z]` (Hamilton, w first).
/// Inverse: [`quaternion_from_wxyz`].
///
/// ```
/// use boresight::geom::{quaternion_from_rotation, quaternion_to_wxyz, rot_z};
/// let q = quaternion_from_rotation(&rot_z(std::f64::consts::PI / 3.0)); // 60° about z
/// let [w, x, y, z] = quaternion_to_wxyz(&q);
/// assert!((w - 30f64.to_radians().cos()).abs() < 1e-15 && x == 0.0 && y == 0.0);
/// assert!((z - 0.5).abs() < 1e-15);
/// ```
#[must_use]
pub fn quaternion_to_wxyz(q: &UnitQuaternion<f64>) -> [f64; 4] {
    [q.w, q.i, q.j, q.k]
}

/// A unit quaternion from its serialised form `[w, x, y, z]` (Hamilton, w first), normalised.
///
/// # Errors
/// [`GeomError::BadQuaternion`] if a component is not finite or the norm is below 1e-12
/// (nothing sensible to normalise).
pub fn quaternion_from_wxyz(wxyz: [f64; 4]) -> Result<UnitQuaternion<f64>, GeomError> {
    let [w, x, y, z] = wxyz;
    let q = Quaternion::new(w, x, y, z);
    let n = q.norm();
    if !n.is_finite() || n < 1e-12 {
        return Err(GeomError::BadQuaternion { wxyz, norm: n });
    }
    Ok(UnitQuaternion::from_quaternion(q))
}

/// The rotation nearest to `m` in the Frobenius norm (`U·diag(1,1,det(UVᵀ))·Vᵀ` from the SVD
/// `m = U·Σ·Vᵀ`), what OpenCV's `cv::Rodrigues(R)` does to its input before extracting the
/// vector.
///
/// # Errors
/// [`GeomError::NotARotation`] if `m` has a non-finite entry or is rank deficient (smallest
/// singular value below 1e-9 times the largest).
pub fn nearest_rotation(m: &Matrix3<f64>) -> Result<Matrix3<f64>, GeomError> {
    if m.iter().any(|v| !v.is_finite()) {
        return Err(GeomError::NotARotation {
            reason: "non-finite entry",
        });
    }
    let svd = m.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Err(GeomError::NotARotation {
            reason: "SVD failed",
        });
    };
    let smax = svd.singular_values.max();
    let smin = svd.singular_values.min();
    if smax <= 0.0 || smin < 1e-9 * smax {
        return Err(GeomError::NotARotation {
            reason: "rank deficient",
        });
    }
    let mut r = u * v_t;
    if r.determinant() < 0.0 {
        // Flip the direction of the smallest singular value.
        let mut imin = 0;
        for i in 1..3 {
            if svd.singular_values[i] < svd.singular_values[imin] {
                imin = i;
            }
        }
        let mut d = Matrix3::identity();
        d[(imin, imin)] = -1.0;
        r = u * d * v_t;
    }
    Ok(r)
}

/// Whether `m` is a rotation matrix to within `tol`: `‖mᵀm − I‖_max ≤ tol` and `det m > 0`.
#[must_use]
pub fn is_rotation(m: &Matrix3<f64>, tol: f64) -> bool {
    let e = m.transpose() * m - Matrix3::identity();
    e.amax() <= tol && m.determinant() > 0.0
}

/// nalgebra's [`Rotation3`] from a matrix assumed to be a rotation (no check, no
/// re-orthonormalisation), for callers that want nalgebra's typed rotations.
#[must_use]
pub fn rotation3(m: &Matrix3<f64>) -> Rotation3<f64> {
    Rotation3::from_matrix_unchecked(*m)
}
