//! Closed-form initialisation: homographies, Zhang's intrinsics, DLT, pose from a homography,
//! linear triangulation.
//!
//! All linear systems are Hartley-normalised (centroid at the origin, mean distance √2) and
//! solved as the eigenvector of the smallest eigenvalue of AᵀA.

use nalgebra::{DMatrix, Matrix3, Matrix3x4, Point2, SymmetricEigen, Vector3};

use super::error::CalibError;
use crate::geom::nearest_rotation;

/// The eigenvector of the smallest eigenvalue of AᵀA (A given by rows of length `n`).
fn null_vector(rows: &[Vec<f64>], n: usize) -> Result<Vec<f64>, CalibError> {
    let mut ata = DMatrix::<f64>::zeros(n, n);
    for r in rows {
        for i in 0..n {
            for j in 0..n {
                ata[(i, j)] += r[i] * r[j];
            }
        }
    }
    if !ata.iter().all(|v| v.is_finite()) {
        return Err(CalibError::Initialisation {
            reason: "non-finite linear system".into(),
        });
    }
    let eig = SymmetricEigen::new(ata);
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let e1 = eig.eigenvalues[order[1]];
    if e1.is_nan() || e1 <= 1e-14 * eig.eigenvalues[order[n - 1]].abs() {
        return Err(CalibError::Degenerate {
            reason: "rank-deficient linear system (degenerate point configuration)".into(),
        });
    }
    Ok(eig.eigenvectors.column(order[0]).iter().copied().collect())
}

/// 2-D Hartley normalisation `T` (so that `T·(x, y, 1)` is centred with mean distance √2).
fn normalisation_2d(p: &[Point2<f64>]) -> Matrix3<f64> {
    let n = p.len() as f64;
    let (mx, my) = p
        .iter()
        .fold((0.0, 0.0), |a, q| (a.0 + q.x / n, a.1 + q.y / n));
    let d = p
        .iter()
        .map(|q| ((q.x - mx).powi(2) + (q.y - my).powi(2)).sqrt())
        .sum::<f64>()
        / n;
    let s = if d > 0.0 { 2f64.sqrt() / d } else { 1.0 };
    Matrix3::new(s, 0.0, -s * mx, 0.0, s, -s * my, 0.0, 0.0, 1.0)
}

fn apply(h: &Matrix3<f64>, p: &Point2<f64>) -> Point2<f64> {
    let v = h * Vector3::new(p.x, p.y, 1.0);
    Point2::new(v.x / v.z, v.y / v.z)
}

/// The homography `H` with `dst ~ H·src` (homogeneous), by the normalised DLT; at least 4
/// correspondences. `H` is scaled so that its Frobenius norm is 1.
///
/// # Errors
/// [`CalibError::Initialisation`] with fewer than 4 points or mismatched lengths;
/// [`CalibError::Degenerate`] for collinear points.
pub fn homography(src: &[Point2<f64>], dst: &[Point2<f64>]) -> Result<Matrix3<f64>, CalibError> {
    if src.len() != dst.len() || src.len() < 4 {
        return Err(CalibError::Initialisation {
            reason: format!("homography needs ≥ 4 correspondences, got {}", src.len()),
        });
    }
    let (ts, td) = (normalisation_2d(src), normalisation_2d(dst));
    let mut rows = Vec::with_capacity(2 * src.len());
    for (a, b) in src.iter().zip(dst) {
        let (a, b) = (apply(&ts, a), apply(&td, b));
        rows.push(vec![
            a.x,
            a.y,
            1.0,
            0.0,
            0.0,
            0.0,
            -b.x * a.x,
            -b.x * a.y,
            -b.x,
        ]);
        rows.push(vec![
            0.0,
            0.0,
            0.0,
            a.x,
            a.y,
            1.0,
            -b.y * a.x,
            -b.y * a.y,
            -b.y,
        ]);
    }
    let h = null_vector(&rows, 9)?;
    let hn = Matrix3::from_row_slice(&h);
    let td_inv = td.try_inverse().ok_or_else(|| CalibError::Degenerate {
        reason: "singular normalisation".into(),
    })?;
    let hh = td_inv * hn * ts;
    let norm = hh.norm();
    if !(norm > 0.0 && norm.is_finite()) {
        return Err(CalibError::Degenerate {
            reason: "null homography".into(),
        });
    }
    Ok(hh / norm)
}

/// Zhang's closed-form intrinsics `[fx, fy, cx, cy]` (px) with zero skew from homographies
/// `pixel ~ H·(a, b, 1)` of a plane, at least 2 of them in different orientations.
///
/// `width`, `height` (px) only condition the system (pixels are scaled to ~1 first).
///
/// # Errors
/// [`CalibError::Degenerate`] with fewer than 2 homographies, or when the image of the
/// absolute conic is not positive definite (parallel planes, pure translation).
pub fn zhang_intrinsics(
    homographies: &[Matrix3<f64>],
    width: f64,
    height: f64,
) -> Result<[f64; 4], CalibError> {
    if homographies.len() < 2 {
        return Err(CalibError::Degenerate {
            reason: format!(
                "Zhang's method needs ≥ 2 views of a planar target, got {}",
                homographies.len()
            ),
        });
    }
    let s = 2.0 / (width + height);
    let t = Matrix3::new(
        s,
        0.0,
        -s * width / 2.0,
        0.0,
        s,
        -s * height / 2.0,
        0.0,
        0.0,
        1.0,
    );
    let v = |h: &Matrix3<f64>, i: usize, j: usize| {
        let (a, b) = (h.column(i), h.column(j));
        vec![
            a[0] * b[0],
            a[1] * b[1],
            a[0] * b[2] + a[2] * b[0],
            a[1] * b[2] + a[2] * b[1],
            a[2] * b[2],
        ]
    };
    let mut rows = Vec::new();
    for h in homographies {
        let h = t * h;
        let h = h / h.norm();
        rows.push(v(&h, 0, 1));
        let (v11, v22) = (v(&h, 0, 0), v(&h, 1, 1));
        rows.push(v11.iter().zip(&v22).map(|(a, b)| a - b).collect());
    }
    let mut b = null_vector(&rows, 5)?;
    if b[0] < 0.0 {
        b.iter_mut().for_each(|x| *x = -*x);
    }
    let (b11, b22, b13, b23, b33) = (b[0], b[1], b[2], b[3], b[4]);
    let bad = || CalibError::Degenerate {
        reason: "Zhang: image of the absolute conic not positive definite (views too similar)"
            .into(),
    };
    if !(b11 > 0.0 && b22 > 0.0) {
        return Err(bad());
    }
    let cx = -b13 / b11;
    let cy = -b23 / b22;
    let lambda = b33 + b13 * cx + b23 * cy;
    if !(lambda / b11 > 0.0 && lambda / b22 > 0.0) {
        return Err(bad());
    }
    let (fx, fy) = ((lambda / b11).sqrt(), (lambda / b22).sqrt());
    // Undo the conditioning: K = T⁻¹·K'.
    let k = [
        fx / s,
        fy / s,
        (cx + s * width / 2.0) / s,
        (cy + s * height / 2.0) / s,
    ];
    if k.iter().all(|x| x.is_finite()) {
        Ok(k)
    } else {
        Err(bad())
    }
}

/// The pose `(R, t)` of a plane, p_cam = R·(a, b, 0) + t, from the homography
/// `n ~ H·(a, b, 1)` to *normalised* image coordinates (x/z, y/z). The sign is chosen so that
/// the plane is in front of the camera (t_z > 0).
///
/// # Errors
/// [`CalibError::Degenerate`] for a rank-deficient homography.
pub fn pose_from_homography(h: &Matrix3<f64>) -> Result<(Matrix3<f64>, Vector3<f64>), CalibError> {
    let (h1, h2, h3) = (h.column(0), h.column(1), h.column(2));
    let scale = 2.0 / (h1.norm() + h2.norm());
    let sign = if h3[2] * scale < 0.0 { -scale } else { scale };
    let r1 = h1 * sign;
    let r2 = h2 * sign;
    let r3 = r1.cross(&r2);
    let m = Matrix3::from_columns(&[r1, r2, r3]);
    let r = nearest_rotation(&m).map_err(|e| CalibError::Degenerate {
        reason: format!("pose from homography: {e}"),
    })?;
    Ok((r, h3 * sign))
}

/// The projection matrix `P` (3×4, ‖P‖ = 1) with `q ~ P·(X, 1)`, by the normalised DLT from at
/// least 6 non-coplanar points.
///
/// # Errors
/// [`CalibError::Initialisation`] with fewer than 6 points; [`CalibError::Degenerate`] for
/// coplanar or otherwise degenerate points.
pub fn dlt(world: &[Vector3<f64>], image: &[Point2<f64>]) -> Result<Matrix3x4<f64>, CalibError> {
    if world.len() != image.len() || world.len() < 6 {
        return Err(CalibError::Initialisation {
            reason: format!("DLT needs ≥ 6 correspondences, got {}", world.len()),
        });
    }
    let n = world.len() as f64;
    let c = world.iter().fold(Vector3::zeros(), |a, p| a + p / n);
    let d = world.iter().map(|p| (p - c).norm()).sum::<f64>() / n;
    let s3 = if d > 0.0 { 3f64.sqrt() / d } else { 1.0 };
    let tw = nalgebra::Matrix4::new(
        s3,
        0.0,
        0.0,
        -s3 * c.x,
        0.0,
        s3,
        0.0,
        -s3 * c.y,
        0.0,
        0.0,
        s3,
        -s3 * c.z,
        0.0,
        0.0,
        0.0,
        1.0,
    );
    let ti = normalisation_2d(image);
    let mut rows = Vec::with_capacity(2 * world.len());
    for (x, q) in world.iter().zip(image) {
        let x = (x - c) * s3;
        let q = apply(&ti, q);
        let xh = [x.x, x.y, x.z, 1.0];
        let mut r1 = vec![0.0; 12];
        let mut r2 = vec![0.0; 12];
        for k in 0..4 {
            r1[k] = xh[k];
            r1[8 + k] = -q.x * xh[k];
            r2[4 + k] = xh[k];
            r2[8 + k] = -q.y * xh[k];
        }
        rows.push(r1);
        rows.push(r2);
    }
    let p = null_vector(&rows, 12)?;
    let pn = Matrix3x4::from_row_slice(&p);
    let ti_inv = ti.try_inverse().ok_or_else(|| CalibError::Degenerate {
        reason: "singular normalisation".into(),
    })?;
    let pp = ti_inv * pn * tw;
    Ok(pp / pp.norm())
}

/// `(K, R, t)`: calibration matrix, rotation `cam_from_world` and translation.
pub type KRt = (Matrix3<f64>, Matrix3<f64>, Vector3<f64>);

/// One view of a point for [`triangulate`]: `(R, t, n)`, the pose `cam_from_world` and the
/// normalised image coordinates `(x/z, y/z)`.
pub type View = (Matrix3<f64>, Vector3<f64>, Point2<f64>);

/// Decomposes a projection matrix `P ~ K·[R | t]` (RQ decomposition) into `K` (upper
/// triangular, positive diagonal, `K₂₂ = 1`), `R` (rotation) and `t`.
///
/// # Errors
/// [`CalibError::Degenerate`] when the left 3×3 block is singular.
pub fn decompose_projection(p: &Matrix3x4<f64>) -> Result<KRt, CalibError> {
    let mut m: Matrix3<f64> = p.fixed_view::<3, 3>(0, 0).into_owned();
    let mut p4: Vector3<f64> = p.column(3).into_owned();
    let det = m.determinant();
    if !(det.abs() > 0.0 && det.is_finite()) {
        return Err(CalibError::Degenerate {
            reason: "singular projection matrix".into(),
        });
    }
    if det < 0.0 {
        m = -m;
        p4 = -p4;
    }
    // RQ via QR of the flipped transpose.
    let flip = Matrix3::new(0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0);
    let qr = (flip * m).transpose().qr();
    let (q, r) = (qr.q(), qr.r());
    let mut k = flip * r.transpose() * flip;
    let mut rot = flip * q.transpose();
    for i in 0..3 {
        if k[(i, i)] < 0.0 {
            let mut d = Matrix3::identity();
            d[(i, i)] = -1.0;
            k *= d;
            rot = d * rot;
        }
    }
    let scale = k[(2, 2)];
    let t = k.try_inverse().ok_or_else(|| CalibError::Degenerate {
        reason: "singular calibration matrix".into(),
    })? * p4;
    let k = k / scale;
    if rot.determinant() < 0.0 {
        return Err(CalibError::Degenerate {
            reason: "DLT gave a reflection".into(),
        });
    }
    Ok((k, rot, t))
}

/// Linear triangulation of one point from views `(R, t, n)`: pose cam_from_world and the
/// normalised image coordinates `n = (x/z, y/z)` of the point. Needs ≥ 2 views.
///
/// Returns `None` for fewer than 2 views or a (near-)singular intersection (parallel rays).
#[must_use]
pub fn triangulate(views: &[View]) -> Option<Vector3<f64>> {
    if views.len() < 2 {
        return None;
    }
    let mut a = Matrix3::zeros();
    let mut b = Vector3::zeros();
    for (r, t, n) in views {
        for (coef, row) in [(n.x, 0), (n.y, 1)] {
            let g: Vector3<f64> = (r.row(2) * coef - r.row(row)).transpose();
            let rhs = t[row] - coef * t[2];
            a += g * g.transpose();
            b += g * rhs;
        }
    }
    let eig = a.symmetric_eigen();
    let (mn, mx) = eig
        .eigenvalues
        .iter()
        .fold((f64::INFINITY, 0.0f64), |acc, &e| {
            (acc.0.min(e), acc.1.max(e))
        });
    if mn.is_nan() || mn <= 1e-10 * mx {
        return None;
    }
    let x = a.try_inverse()? * b;
    x.iter().all(|v| v.is_finite()).then_some(x)
}
