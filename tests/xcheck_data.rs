//! Synthetic observations shared by the cross-checks (`xcheck_opencv`, `xcheck_mrcal`,
//! `xcheck_export`): a known lens sees a planar chessboard or a non-planar cage from random
//! poses, with Gaussian pixel noise. Every coordinate (object and pixel) is rounded to `f32`,
//! because OpenCV's `calibrateCamera` converts its input to `float`: our solver and the peers
//! then see exactly the same numbers. Also the OpenCV left chessboard set (frozen OpenCV
//! corners, `tests/data/opencv_calib/left_corners.json`).
#![allow(dead_code)] // each feature combination uses a different subset

use boresight::calib::{
    CalibrationInput, CalibrationOptions, ImageObservations, ModelFamily, ObjectPoint, Observation,
    PointStatus,
};
use boresight::camera::{AnyLens, LensModel};
use boresight::geom::rotation_from_angle_axis;
use nalgebra::{Matrix3, Vector3};

/// A small deterministic generator (SplitMix64) with Gaussian samples (Box–Muller).
pub struct Rng(pub u64);
impl Rng {
    pub fn uniform(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }
    pub fn gauss(&mut self) -> f64 {
        let u = self.uniform().max(1e-300);
        let v = self.uniform();
        (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
    }
}

/// Rounds to the nearest `f32` (what OpenCV's `calibrateCamera` works with).
pub fn f32r(v: f64) -> f64 {
    f64::from(v as f32)
}

/// What a synthetic view generator needs.
pub struct Scene {
    /// The true lens.
    pub truth: AnyLens,
    /// Image size, px.
    pub width_px: u32,
    /// Image size, px.
    pub height_px: u32,
    /// Pixel noise σ (each coordinate), px.
    pub sigma_px: f64,
    /// Margin kept free at the image border, px.
    pub margin_px: f64,
}

/// The chessboard of `cols × rows` inner corners, spacing `spacing`: corner `k` is the point
/// `(k % cols, k / cols, 0)·spacing` (OpenCV's and mrcal's order, x fastest).
pub fn board_points(cols: u64, rows: u64, spacing: f64) -> Vec<ObjectPoint> {
    (0..cols * rows)
        .map(|k| ObjectPoint {
            label: k,
            xyz: [
                f32r((k % cols) as f64 * spacing),
                f32r((k / cols) as f64 * spacing),
                0.0,
            ],
            status: PointStatus::Fixed,
        })
        .collect()
}

/// A cage of `4 × 4 × 3` points on a 0.4-unit grid (non-planar), labels 0…47.
pub fn cage_points() -> Vec<ObjectPoint> {
    let mut out = Vec::new();
    for i in 0..4u64 {
        for j in 0..4u64 {
            for k in 0..3u64 {
                out.push(ObjectPoint {
                    label: out.len() as u64,
                    xyz: [
                        f32r(-0.6 + 0.4 * i as f64),
                        f32r(-0.6 + 0.4 * j as f64),
                        f32r(0.4 * k as f64),
                    ],
                    status: PointStatus::Fixed,
                });
            }
        }
    }
    out
}

fn centroid(points: &[ObjectPoint]) -> Vector3<f64> {
    points
        .iter()
        .fold(Vector3::zeros(), |a, p| a + Vector3::from(p.xyz))
        / points.len() as f64
}

/// `n_views` views of `points`: the object's centroid at distance `distance` (object units)
/// in front of the camera, off the axis by up to `offset` of the distance, tilted by up to
/// `tilt_rad` about the camera's x and y axes and rolled at random. Views with a point outside
/// the image (minus the margin) are drawn again, so every view sees every point.
///
/// # Panics
/// When no valid view is found in 1000 draws (a scene that does not fit the image).
pub fn views(
    scene: &Scene,
    points: &[ObjectPoint],
    n_views: usize,
    distance: (f64, f64),
    offset: f64,
    tilt_rad: f64,
    seed: u64,
) -> CalibrationInput {
    let mut rng = Rng(seed);
    let c = centroid(points);
    let (w, h) = (f64::from(scene.width_px), f64::from(scene.height_px));
    let m = scene.margin_px;
    let mut images = Vec::with_capacity(n_views);
    let mut draws = 0;
    while images.len() < n_views {
        draws += 1;
        assert!(draws < 1000 * n_views, "no valid view");
        let rot: Matrix3<f64> =
            rotation_from_angle_axis(&Vector3::new(0.0, 0.0, rng.range(-3.1, 3.1)))
                * rotation_from_angle_axis(&Vector3::new(
                    rng.range(-tilt_rad, tilt_rad),
                    rng.range(-tilt_rad, tilt_rad),
                    0.0,
                ));
        let d = rng.range(distance.0, distance.1);
        let centre = Vector3::new(
            rng.range(-offset, offset) * d,
            rng.range(-offset, offset) * d,
            d,
        );
        let t = centre - rot * c;
        let mut observations = Vec::with_capacity(points.len());
        let mut ok = true;
        for p in points {
            let pc = rot * Vector3::from(p.xyz) + t;
            let Ok(q) = scene.truth.project(&pc) else {
                ok = false;
                break;
            };
            if pc.z <= 0.0 || q.x < m || q.y < m || q.x > w - 1.0 - m || q.y > h - 1.0 - m {
                ok = false;
                break;
            }
            observations.push(Observation {
                label: p.label,
                x_px: f32r(q.x + scene.sigma_px * rng.gauss()),
                y_px: f32r(q.y + scene.sigma_px * rng.gauss()),
                sigma_px: scene.sigma_px,
            });
        }
        if ok {
            images.push(ImageObservations {
                name: format!("frame{:03}.png", images.len()),
                observations,
            });
        }
    }
    CalibrationInput {
        model: family_of(&scene.truth),
        width_px: scene.width_px,
        height_px: scene.height_px,
        images,
        object_points: points.to_vec(),
        options: CalibrationOptions::default(),
    }
}

/// The model family of a lens.
pub fn family_of(lens: &AnyLens) -> ModelFamily {
    match lens {
        AnyLens::Pinhole(_) => ModelFamily::Pinhole,
        AnyLens::OpenCv(l) => ModelFamily::OpenCv(l.dist.len()),
        AnyLens::KannalaBrandt(_) => ModelFamily::KannalaBrandt,
        AnyLens::BrownFraser(b) => ModelFamily::BrownFraser {
            pixel_pitch_x_mm: b.pixel_pitch_x_mm,
            pixel_pitch_y_mm: b.pixel_pitch_y_mm,
        },
    }
}

/// A path under `tests/data`.
pub fn data(rel: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(rel)
}

/// The OpenCV left chessboard set (13 images, 9 × 6 corners, square 1): OpenCV 4.6's frozen
/// `findChessboardCorners` + `cornerSubPix` corners, σ 1 px, model OpenCV 5 (`flags = 0`).
pub fn opencv_left_input() -> CalibrationInput {
    let mut input = super::left_set::left_set_input(1.0);
    input.object_points = board_points(9, 6, 1.0);
    input
}

/// Every point of an input, in image order: (object xyz, pixel) per image.
pub fn correspondences(input: &CalibrationInput) -> Vec<Vec<([f64; 3], [f64; 2])>> {
    input
        .images
        .iter()
        .map(|im| {
            im.observations
                .iter()
                .map(|o| {
                    let p = input
                        .object_points
                        .iter()
                        .find(|p| p.label == o.label)
                        .expect("label");
                    (p.xyz, [o.x_px, o.y_px])
                })
                .collect()
        })
        .collect()
}
