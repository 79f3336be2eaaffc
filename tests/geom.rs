//! Tests: geom (rotations, boresight Eq. (1), ω-φ-κ, roll-pitch-heading, Rodrigues,
//! quaternions, WGS84 / ECEF / ENU / NED, lever arm).

use boresight::geom::*;
use nalgebra::{Matrix3, Vector3};

fn max_abs_diff(a: &Matrix3<f64>, b: &Matrix3<f64>) -> f64 {
    (a - b).amax()
}

/// R_c^b for Θ = (10°, −20°, 30°) against the seed's Eq. (1) written out by hand.
#[test]
fn boresight_rcb_matches_written_out_eq1() {
    let (x, y, z) = (
        10f64.to_radians(),
        (-20f64).to_radians(),
        30f64.to_radians(),
    );
    let (sx, cx, sy, cy, sz, cz) = (x.sin(), x.cos(), y.sin(), y.cos(), z.sin(), z.cos());
    let expected = Matrix3::new(
        cy * cz,
        cy * sz,
        -sy,
        sx * sy * cz - cx * sz,
        sx * sy * sz + cx * cz,
        sx * cy,
        cx * sy * cz + sx * sz,
        cx * sy * sz - sx * cz,
        cx * cy,
    );
    let got = boresight_rcb(&BoresightAngles::new(x, y, z));
    assert!(max_abs_diff(&got, &expected) < 1e-15, "{got} vs {expected}");
}

#[test]
fn geodesy_known_points() {
    let p = ecef_from_geodetic(&Geodetic::new(0.0, 0.0, 0.0));
    assert!((p - Vector3::new(WGS84_A_M, 0.0, 0.0)).norm() < 1e-9);
    let p = ecef_from_geodetic(&Geodetic::from_deg(90.0, 0.0, 0.0));
    assert!((p - Vector3::new(0.0, 0.0, WGS84_B_M)).norm() < 1e-9);
}
