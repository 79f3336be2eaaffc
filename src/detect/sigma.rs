//! The standard error of a detected dot centre, [`Detection::sigma_px`](super::Detection)
//! (issue 4, deliverable 2; sigma1).
//!
//! The bundle adjustment weights every image observation by this σ, so it must be the standard
//! error of each coordinate of the reported centre, px, including the biases the detector cannot
//! remove. It is the quadrature sum of
//! 1. the **statistical** error of the fit that gave the centre:
//!    - the intensity-model refinement of small dots (`refine`): its covariance scaled by the
//!      weighted residual variance (pixels are independent samples there), and
//!    - the edge fits otherwise: RMS Sampson residual of the ray edge points × √(2/n) (the
//!      standard error of a circle centre from n evenly spread edge points), where n counts
//!      *independent* edge measurements: on a dot that had to fall back to its rays
//!      (refinement failed, radius ≤ 6 px), rays closer than a pixel apart share pixels and
//!      interpolation correlates neighbours, so n is at most the number of edge pixels (the
//!      ellipse's perimeter in px); on larger dots the centre is the gradient (dual-conic)
//!      refinement, which uses every pixel of a band about the edge: n = 3 per pixel of
//!      perimeter (measured, sigma2; [`GRADIENT_SAMPLES_PER_PERIMETER_PX`]);
//! 2. a **model floor** for the intensity refinement, [`INTENSITY_MODEL_FLOOR_PX`]: the model
//!    (Gaussian blur of an ideal ellipse, first-order distance) is not the rendered or imaged
//!    dot exactly (box integration of the pixel, the subpixel phase of the pixel grid), which
//!    leaves a bias of a few thousandths of a pixel per dot that the fit's covariance, built
//!    from pixel noise alone, cannot show; the edge-point residual of the ray fit is measured
//!    and already contains this scatter;
//! 3. the **uncorrected perspective bias** of an ellipse centre when the eccentricity
//!    correction was not evaluated (uncoded dots, coded targets with the correction off or
//!    without a usable ring fit): a circle of image radius r tilted by θ has its ellipse centre
//!    ≈ r²·sin θ·cos θ / f px from the image of its centre, in an unknown direction, so
//!    (that bias)/√2 per coordinate, with θ from the axis ratio and f taken as the larger
//!    image dimension (a normal lens; the detector does not know the camera).
//!
//! When the eccentricity correction was applied, the corrected centre is (k²·c_dot − c_ring) /
//! (k²−1) (ring radius k dot radii): terms 1 and 2 are scaled by k²/(k²−1) and the ring fit's
//! own shift σ over (k²−1) is added in quadrature ([`corrected_centre_sigma_px`]).
//!
//! Measured against simulator truth in `benches/detect_accuracy.rs` (σ-honesty table) and
//! guarded by `tests/sigma1.rs`; BENCHMARKS.md, "σ honesty of detections (sigma1)".

use super::ellipse::Ellipse;

/// Bias floor of the intensity-model refinement's centre, px per coordinate: the excess of the
/// centre error over the fit's formal σ on the simulator's sharp and low-noise scenes at small
/// viewing angles (0.005–0.007 px over every dot size 2–6 px; BENCHMARKS.md, sigma1).
pub(crate) const INTENSITY_MODEL_FLOOR_PX: f64 = 0.005;

/// Standard error (px per coordinate) of the centre of the intensity-model refinement, from
/// the fit's formal σ `formal_px` (covariance × residual variance) and the model floor.
#[must_use]
pub(crate) fn intensity_centre_sigma_px(formal_px: f64) -> f64 {
    formal_px.hypot(INTENSITY_MODEL_FLOOR_PX)
}

/// Independent gradient samples per pixel of perimeter in the gradient (dual-conic) refinement
/// of a dot larger than the small-dot limit: its band (±2.5 px and more about the edge) holds
/// about this many pixels of significant gradient across the edge under blur σ 0.5–1.5 px, each
/// an independent measurement of the edge, where the ray fit has about one per pixel of
/// perimeter. Measured (sigma2): on the tuning seeds 1, 3, 5, 7 the centre error of dots of
/// 6–20 px at 0–30° (where the perspective term is small) was 1/1.45 of the ray fit's
/// rms·√(2/n) with n = 1.5 rays per pixel of perimeter, i.e. n_eff ≈ 3.1 per pixel.
pub(crate) const GRADIENT_SAMPLES_PER_PERIMETER_PX: f64 = 3.0;

/// Standard error (px per coordinate) of a dot centre from the ray edge-point fit's residual:
/// `rms_px` the RMS Sampson residual of its `n` edge points on `e`.
/// - `small` (a small dot whose intensity refinement failed, so the ray fit is the centre): at
///   most one independent point per pixel of the perimeter, rms·√(2/min(n, perimeter)).
/// - otherwise the reported centre is the gradient (dual-conic) refinement of that ellipse,
///   which measures the edge with every band pixel: rms·√(2/n_eff), n_eff =
///   [`GRADIENT_SAMPLES_PER_PERIMETER_PX`] × perimeter (the ray count does not enter: rays
///   closer than a pixel share pixels). Before sigma2 this was the ray fit's rms·√(2/n), which
///   was pessimistic by ≈ 1.45 on large dots seen frontally (z RMS 0.69–0.73).
#[must_use]
pub(crate) fn edge_centre_sigma_px(rms_px: f64, n: usize, e: &Ellipse, small: bool) -> f64 {
    let perimeter_px =
        std::f64::consts::TAU * (0.5 * (e.semi_major_px.powi(2) + e.semi_minor_px.powi(2))).sqrt();
    let n = n as f64;
    let n_eff = if small {
        n.min(perimeter_px)
    } else {
        GRADIENT_SAMPLES_PER_PERIMETER_PX * perimeter_px
    };
    rms_px * (2.0 / n_eff.max(1.0)).sqrt()
}

/// Standard error (px per coordinate) of the eccentricity-corrected centre
/// (k²·c_dot − c_ring)/(k²−1): `dot_sigma_px` the dot centre's σ, `k2` = k² (ring radius k dot
/// radii), `ring_term_px` the ring fit's shift σ already divided by k²−1.
#[must_use]
pub(crate) fn corrected_centre_sigma_px(dot_sigma_px: f64, k2: f64, ring_term_px: f64) -> f64 {
    (k2 / (k2 - 1.0) * dot_sigma_px).hypot(ring_term_px)
}

/// Standard error of a centre (px per coordinate) `sigma_px` with the perspective bias of the
/// plain ellipse centre of `e` added (item 3 of the module doc): for centres the eccentricity
/// correction was not evaluated on. `image_max_dim_px` = the larger image dimension.
#[must_use]
pub(crate) fn with_perspective_bias(sigma_px: f64, e: &Ellipse, image_max_dim_px: f64) -> f64 {
    sigma_px.hypot(perspective_bias_px(e, image_max_dim_px) / std::f64::consts::SQRT_2)
}

/// The expected perspective (eccentricity) bias of the plain ellipse centre of `e`, px (its
/// length): r²·sin θ·cos θ / f with r the semi-major axis, cos θ the axis ratio and f the
/// larger image dimension.
#[must_use]
fn perspective_bias_px(e: &Ellipse, image_max_dim_px: f64) -> f64 {
    let cos_t = (e.semi_minor_px / e.semi_major_px).clamp(0.0, 1.0);
    let sin_t = (1.0 - cos_t * cos_t).sqrt();
    e.semi_major_px.powi(2) * sin_t * cos_t / image_max_dim_px.max(1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ellipse(a: f64, b: f64) -> Ellipse {
        Ellipse {
            cx: 10.0,
            cy: 20.0,
            semi_major_px: a,
            semi_minor_px: b,
            angle_rad: 0.3,
        }
    }

    #[test]
    fn edge_sigma_counts_edge_pixels_on_small_dots() {
        let e = ellipse(3.0, 3.0);
        // 40 rays on a perimeter of 6π ≈ 18.85 px: 18.85 independent points when small.
        let s = edge_centre_sigma_px(0.05, 40, &e, true);
        let p = std::f64::consts::TAU * 3.0;
        assert!((s - 0.05 * (2.0 / p).sqrt()).abs() < 1e-12, "{s}");
        // Not small: the gradient refinement's n_eff = 3 per pixel of perimeter, whatever n.
        let s = edge_centre_sigma_px(0.05, 40, &e, false);
        assert!((s - 0.05 * (2.0 / (3.0 * p)).sqrt()).abs() < 1e-12, "{s}");
        // Fewer rays than edge pixels: the rays count.
        let s = edge_centre_sigma_px(0.05, 10, &e, true);
        assert!((s - 0.05 * (2.0f64 / 10.0).sqrt()).abs() < 1e-12, "{s}");
    }

    #[test]
    fn perspective_bias_of_a_tilted_circle() {
        // Frontal: none.
        assert_eq!(
            with_perspective_bias(0.01, &ellipse(8.0, 8.0), 3000.0),
            0.01
        );
        // 60° tilt: cos θ = 0.5, r = 10 px, f = 2000 px: 100·0.866·0.5/2000 = 0.02165 px.
        let b = perspective_bias_px(&ellipse(10.0, 5.0), 2000.0);
        assert!(
            (b - 100.0 * 0.75f64.sqrt() * 0.5 / 2000.0).abs() < 1e-12,
            "{b}"
        );
        let s = with_perspective_bias(0.01, &ellipse(10.0, 5.0), 2000.0);
        assert!((s * s - (1e-4 + b * b / 2.0)).abs() < 1e-15, "{s}");
    }

    #[test]
    fn corrected_centre_sigma_adds_both_fits() {
        // k = 2: c = (4 c_dot − c_ring)/3.
        let s = corrected_centre_sigma_px(0.03, 4.0, 0.03);
        assert!((s - 0.05).abs() < 1e-12, "{s}");
    }

    #[test]
    fn intensity_sigma_has_the_floor() {
        assert_eq!(intensity_centre_sigma_px(0.0), INTENSITY_MODEL_FLOOR_PX);
        let s = intensity_centre_sigma_px(0.012);
        assert!((s - 0.013).abs() < 1e-12, "{s}");
    }
}
