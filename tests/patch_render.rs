//! Rendering of a small print patch into a grey test image, shared by the ring-reading tests
//! (`wrongid`, `wrongid5`, `wrongid7`, `wrongid8`, `recall8`): 4 × 4 supersampling of a scene function over the patch, a separable
//! Gaussian blur (edges clamped), the patch placed in a uniform grey frame, and ±2 DN
//! integer noise from an xorshift generator. Pixel convention: OpenCV's (centre of the
//! top-left pixel at (0, 0)); the scene function is evaluated at patch coordinates (px).

use boresight::detect::{DetectionKind, DetectionResult, GrayImageF32, RejectReason};

/// A patch of `size` (w, h) px placed at `origin` (column, row) in an image of `image`
/// (w, h) px whose other pixels are `grey`.
#[derive(Debug, Clone, Copy)]
pub struct Layout {
    pub size: (usize, usize),
    pub image: (usize, usize),
    pub origin: (usize, usize),
    pub grey: f64,
}

/// Renders `value(x, y)` (grey value at patch position x, y in px) supersampled, blurred by
/// `blur_px`, placed by `layout`, with noise from the generator state `noise_state`.
pub fn render(
    layout: Layout,
    blur_px: f64,
    noise_state: u64,
    value: impl Fn(f64, f64) -> f64,
) -> GrayImageF32 {
    let (w, h) = layout.size;
    let n = 4;
    let mut img = vec![0.0f64; w * h];
    for row in 0..h {
        for col in 0..w {
            let mut acc = 0.0;
            for j in 0..n {
                for i in 0..n {
                    let x = col as f64 - 0.5 + (i as f64 + 0.5) / n as f64;
                    let y = row as f64 - 0.5 + (j as f64 + 0.5) / n as f64;
                    acc += value(x, y);
                }
            }
            img[row * w + col] = acc / (n * n) as f64;
        }
    }
    let blurred = gaussian_blur(&img, w, h, blur_px);
    let (iw, ih) = layout.image;
    let (ox, oy) = layout.origin;
    let mut state = noise_state;
    let mut data = Vec::with_capacity(iw * ih);
    for row in 0..ih {
        for col in 0..iw {
            let inside = (ox..ox + w).contains(&col) && (oy..oy + h).contains(&row);
            let v = if inside {
                blurred[(row - oy) * w + (col - ox)]
            } else {
                layout.grey
            };
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let noise = (state % 5) as f64 - 2.0;
            data.push((v + noise).clamp(0.0, 255.0) as f32);
        }
    }
    GrayImageF32::new(iw, ih, data).expect("image")
}

/// Separable Gaussian blur of a `w` × `h` row-major image (kernel radius 3σ, edges clamped).
pub fn gaussian_blur(img: &[f64], w: usize, h: usize, sigma: f64) -> Vec<f64> {
    let rad = (3.0 * sigma).ceil() as i64;
    let k: Vec<f64> = (-rad..=rad)
        .map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp())
        .collect();
    let sum: f64 = k.iter().sum();
    let k: Vec<f64> = k.iter().map(|v| v / sum).collect();
    let (wi, hi) = (w as i64, h as i64);
    let pass = |src: &[f64], horizontal: bool| -> Vec<f64> {
        let mut out = vec![0.0; w * h];
        for row in 0..hi {
            for col in 0..wi {
                let mut acc = 0.0;
                for (t, &kv) in k.iter().enumerate() {
                    let o = t as i64 - rad;
                    let (c, r) = if horizontal {
                        ((col + o).clamp(0, wi - 1), row)
                    } else {
                        (col, (row + o).clamp(0, hi - 1))
                    };
                    acc += kv * src[(r * wi + c) as usize];
                }
                out[(row * wi + col) as usize] = acc;
            }
        }
        out
    };
    pass(&pass(img, true), false)
}

/// The ids of the coded detections and the reasons of the rejections within 2 px of `centre`
/// (image px).
pub fn coded_near(res: &DetectionResult, centre: (f64, f64)) -> (Vec<u32>, Vec<RejectReason>) {
    let (cx, cy) = centre;
    let near = |x: f64, y: f64| (x - cx).hypot(y - cy) < 2.0;
    let ids = res
        .targets
        .iter()
        .filter(|d| d.kind == DetectionKind::Coded && near(d.x, d.y))
        .map(|d| d.id.unwrap_or(0))
        .collect();
    let reasons = res
        .rejected
        .iter()
        .filter(|r| near(r.x, r.y))
        .map(|r| r.reason)
        .collect();
    (ids, reasons)
}

/// The view of a print plane (`wrongid`, `wrongid5`, `wrongid7`, `wrongid8`): the target centre in the window (px),
/// dot radius (px), tilt (the print's y axis foreshortened by cos(tilt)), then turned by
/// `turn_rad` in the image.
#[derive(Debug, Clone, Copy)]
pub struct View {
    pub cx: f64,
    pub cy: f64,
    pub r_px: f64,
    pub tilt_rad: f64,
    pub turn_rad: f64,
}

impl View {
    pub fn new(r_px: f64, tilt_deg: f64) -> View {
        View {
            cx: 150.3,
            cy: 149.6,
            r_px,
            tilt_rad: tilt_deg.to_radians(),
            turn_rad: if tilt_deg > 0.0 { 0.4 } else { 0.1 },
        }
    }

    /// Window point (px) → print point (A's dot radii, y up).
    pub fn to_print(self, x: f64, y: f64) -> (f64, f64) {
        let (dx, dy) = (x - self.cx, y - self.cy);
        let (s, c) = self.turn_rad.sin_cos();
        let (rx, ry) = (c * dx + s * dy, -s * dx + c * dy);
        (rx / self.r_px, -ry / (self.tilt_rad.cos() * self.r_px))
    }

    /// Mean radius of the dot's image ellipse, px.
    pub fn mean_radius_px(self) -> f64 {
        self.r_px * self.tilt_rad.cos().sqrt()
    }

    /// Print point (A's dot radii, y up) → window point (px).
    pub fn to_window(self, u: f64, v: f64) -> (f64, f64) {
        let (rx, ry) = (u * self.r_px, -v * self.tilt_rad.cos() * self.r_px);
        let (s, c) = self.turn_rad.sin_cos();
        (self.cx + c * rx - s * ry, self.cy + s * rx + c * ry)
    }
}

/// The one-print strip of the rendered other-family and oblique-ring cases (`wrongid8`,
/// `recall8`): a patch in a 1200 × 136 px image at (500, 4), grey values of ink, white and
/// background, and the carrier's radius in dot radii. The image is as wide as `wrongid`'s
/// (the detector's focal-length prior, and so its allowance for perspective, is a quarter of
/// the larger side), and only as high as the largest window needs (the detection's cost
/// grows with the pixel count).
pub mod strip {
    pub const IMAGE_W: usize = 1200;
    pub const IMAGE_H: usize = 136;
    pub const OX: usize = 500;
    pub const OY: usize = 4;
    pub use super::{DARK, GREY, WHITE};
    /// The white carrier's radius, dot radii (beyond the quiet zone of every family).
    pub const CARRIER: f64 = 4.5;
}

/// The 300 × 300 px window of the occlusion tests (`wrongid5`, `wrongid7`): a window of `W`
/// px at (`OX`, `OY`) in a 1200 × 800 px image, and a plain print's carrier.
pub mod window {
    pub const IMAGE_W: usize = 1200;
    pub const IMAGE_H: usize = 800;
    pub const W: usize = 300;
    pub const OX: usize = 450;
    pub const OY: usize = 250;
    /// A plain dot's carrier, in its dot radii (the simulator's).
    pub const PLAIN_CARRIER: f64 = 3.0;

    use super::View;
    use boresight::detect::{CodeBook, DetectOptions, DetectionResult, RejectReason};
    use boresight::targets::Family;

    /// Detection options of the occlusion tests: `family`'s code book, dots from 2.5 px.
    pub fn options_for(family: Family) -> DetectOptions {
        DetectOptions {
            codebook: Some(CodeBook::from_family(family)),
            min_dot_radius_px: 2.5,
            ..DetectOptions::default()
        }
    }

    /// The coded ids and the rejections within 2 px of A's centre (`view`, in the window).
    pub fn at_target(res: &DetectionResult, view: View) -> (Vec<u32>, Vec<RejectReason>) {
        super::coded_near(res, (view.cx + OX as f64, view.cy + OY as f64))
    }
}

/// Grey values of the rendered prints: ink, paper (the carrier) and the background.
pub const DARK: f64 = 20.0;
pub const WHITE: f64 = 200.0;
pub const GREY: f64 = 110.0;

/// `count` (≥ 2) ids spread evenly over `family`'s numbers, the first and the last included.
pub fn spread_ids(family: boresight::targets::Family, count: u32) -> Vec<u32> {
    let n = family.count();
    (0..count).map(|k| 1 + k * (n - 1) / (count - 1)).collect()
}

/// The families whose rings have the same radii as `f`'s (a print of one fits the other's ring
/// exactly; only the sector count differs), `f` excluded.
pub fn same_ring_families(f: boresight::targets::Family) -> Vec<boresight::targets::Family> {
    boresight::targets::Family::ALL
        .into_iter()
        .filter(|&g| g != f && g.ring_radii() == f.ring_radii())
        .collect()
}

/// `pattern` (dark on a white carrier of [`strip::CARRIER`] dot radii, grey around) seen
/// through `view`, on a square patch of `size` px placed in the [`strip`] image, blurred by
/// `blur_px`, with noise from the generator state `noise_state`.
pub fn render_print(
    pattern: &boresight::targets::TargetPattern,
    view: View,
    size: usize,
    blur_px: f64,
    noise_state: u64,
) -> GrayImageF32 {
    use strip::*;
    let layout = Layout {
        size: (size, size),
        image: (IMAGE_W, IMAGE_H),
        origin: (OX, OY),
        grey: GREY,
    };
    render(layout, blur_px, noise_state, |x, y| {
        let (u, v) = view.to_print(x, y);
        print_value(pattern, u, v)
    })
}

/// The grey value of a print at print point (u, v) (dot radii): [`strip::DARK`] ink and
/// [`strip::WHITE`] paper within the carrier of [`strip::CARRIER`] dot radii, [`strip::GREY`]
/// beyond.
pub fn print_value(pattern: &boresight::targets::TargetPattern, u: f64, v: f64) -> f64 {
    use strip::*;
    if u.hypot(v) > CARRIER {
        GREY
    } else if pattern.is_dark_at(u, v) {
        DARK
    } else {
        WHITE
    }
}

/// One rendered case on the [`strip`]: view and blur, and the window size (px, square).
#[derive(Debug, Clone, Copy)]
pub struct StripCase {
    pub view: View,
    pub blur_px: f64,
    pub size: usize,
}

/// Half-width and size (px) of the square window of a print of dot radius `r_px` blurred
/// by `blur_px` on the [`strip`]: the carrier, the blur's reach and a margin.
pub fn strip_window(r_px: f64, blur_px: f64) -> (usize, usize) {
    use strip::*;
    let half = (CARRIER * r_px + 3.0 * blur_px + 4.0).ceil() as usize;
    let size = 2 * half;
    assert!(
        OY + size <= IMAGE_H && OX + size <= IMAGE_W,
        "window {size} px"
    );
    (half, size)
}
