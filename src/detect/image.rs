//! The grey-value images the detectors work on, and borrowed views that convert into them.
//!
//! [`GrayImage<P>`] stores one sample type `P` ([`Pixel`]: `u8`, `u16` or `f32`); every read
//! ([`GrayImage::get`], [`GrayImage::sample`], [`GrayImage::sample_cubic`]) returns `f32` on the
//! 8-bit scale (0 = black, 255 = white): `u8` data is taken as is, `u16` data is divided by 257,
//! `f32` data is taken as already on that scale. [`GrayImageF32`] (the detectors' historical
//! input type) is `GrayImage<f32>`; [`GrayImageU8`] is the memory-lean input (one byte per
//! pixel, a quarter of the `f32` image) that JPEG files decode into directly
//! ([`crate::detect::batch::load_gray_bytes`]).
//! Pixel convention: OpenCV's, the centre of the top-left pixel is (0, 0); pixel (col, row)
//! covers [col − ½, col + ½) × [row − ½, row + ½).

use super::DetectError;

/// How far inside the sampled region both ends of a ray must lie for
/// [`GrayImage::segment_inside`] to vouch for all its points, px.
const SEGMENT_MARGIN_PX: f64 = 1e-3;

/// A pixel sample type of [`GrayImage`]: `u8` (0–255), `u16` (0–65535) or `f32` (already on
/// the 8-bit scale).
pub trait Pixel: Copy + Send + Sync + std::fmt::Debug + PartialEq + 'static {
    /// The value on the 8-bit intensity scale (0–255): `u16` is divided by 257.
    fn to_f32(self) -> f32;

    /// The minimum and maximum of `values` on the 8-bit scale, (+∞, −∞) for none. Integer
    /// types compare in their own type (vectorised), then convert.
    #[inline]
    fn min_max(values: &[Self]) -> (f32, f32) {
        values
            .iter()
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &v| {
                let v = v.to_f32();
                (a.min(v), b.max(v))
            })
    }
}

/// `Pixel` for an unsigned integer sample: `to_f32` scales by `$scale` onto the 8-bit range;
/// `min_max` compares the integers and converts once.
macro_rules! integer_pixel {
    ($t:ty, $scale:expr) => {
        impl Pixel for $t {
            #[inline]
            fn to_f32(self) -> f32 {
                f32::from(self) * $scale
            }

            #[inline]
            fn min_max(values: &[Self]) -> (f32, f32) {
                if values.is_empty() {
                    return (f32::INFINITY, f32::NEG_INFINITY);
                }
                let (a, b) = values
                    .iter()
                    .fold((<$t>::MAX, <$t>::MIN), |(a, b), &v| (a.min(v), b.max(v)));
                (a.to_f32(), b.to_f32())
            }
        }
    };
}

integer_pixel!(u8, 1.0);
integer_pixel!(u16, 1.0 / 257.0);

impl Pixel for f32 {
    #[inline]
    fn to_f32(self) -> f32 {
        self
    }
}

/// An owned single-channel image of samples `P`, row-major, no padding; reads return `f32` on
/// the 8-bit scale (see the module documentation).
#[derive(Debug, Clone, PartialEq)]
pub struct GrayImage<P: Pixel> {
    width: usize,
    height: usize,
    data: Vec<P>,
}

/// The grey image with `f32` intensities on the 8-bit scale (0–255).
pub type GrayImageF32 = GrayImage<f32>;
/// The grey image with 8-bit samples (one byte per pixel).
pub type GrayImageU8 = GrayImage<u8>;
/// The grey image with 16-bit samples (read as value / 257 on the 8-bit scale).
pub type GrayImageU16 = GrayImage<u16>;

/// A borrowed single-channel image buffer (row-major, `stride` elements between rows), to be
/// converted with [`ImageView::to_gray_f32`].
#[derive(Debug, Clone, Copy)]
pub enum ImageView<'a> {
    /// 8-bit data, 0–255.
    U8 {
        /// Pixel values, at least `stride · (height − 1) + width` elements.
        data: &'a [u8],
        /// Width in pixels.
        width: usize,
        /// Height in pixels.
        height: usize,
        /// Elements between the starts of two rows (≥ `width`).
        stride: usize,
    },
    /// 16-bit data, 0–65535 (scaled by 1/257 to the 8-bit scale).
    U16 {
        /// Pixel values, at least `stride · (height − 1) + width` elements.
        data: &'a [u16],
        /// Width in pixels.
        width: usize,
        /// Height in pixels.
        height: usize,
        /// Elements between the starts of two rows (≥ `width`).
        stride: usize,
    },
    /// Floating-point data already on the 8-bit scale (0–255).
    F32 {
        /// Pixel values, at least `stride · (height − 1) + width` elements.
        data: &'a [f32],
        /// Width in pixels.
        width: usize,
        /// Height in pixels.
        height: usize,
        /// Elements between the starts of two rows (≥ `width`).
        stride: usize,
    },
}

fn check_len(len: usize, width: usize, height: usize, stride: usize) -> Result<(), DetectError> {
    let needed = if height == 0 {
        0
    } else {
        stride
            .checked_mul(height - 1)
            .and_then(|v| v.checked_add(width))
            .unwrap_or(usize::MAX)
    };
    if width == 0 || height == 0 || stride < width || len < needed {
        return Err(DetectError::BadImageBuffer {
            width,
            height,
            stride,
            len,
        });
    }
    Ok(())
}

/// Copies rows `data[r·stride .. r·stride + width]` into a packed buffer.
fn pack<T: Copy>(data: &[T], width: usize, height: usize, stride: usize) -> Vec<T> {
    let mut out = Vec::with_capacity(width * height);
    for r in 0..height {
        out.extend_from_slice(&data[r * stride..r * stride + width]);
    }
    out
}

impl ImageView<'_> {
    /// Copies the view into an owned image of the same sample type (8-bit data stays one
    /// byte per pixel, a quarter of [`Self::to_gray_f32`]).
    ///
    /// # Errors
    /// [`DetectError::BadImageBuffer`] if the width or height is zero, the stride is smaller
    /// than the width, or the buffer is too short.
    pub fn to_gray_any(&self) -> Result<GrayImageAny, DetectError> {
        match *self {
            ImageView::U8 {
                data,
                width,
                height,
                stride,
            } => {
                check_len(data.len(), width, height, stride)?;
                GrayImage::new(width, height, pack(data, width, height, stride))
                    .map(GrayImageAny::U8)
            }
            ImageView::U16 {
                data,
                width,
                height,
                stride,
            } => {
                check_len(data.len(), width, height, stride)?;
                GrayImage::new(width, height, pack(data, width, height, stride))
                    .map(GrayImageAny::U16)
            }
            ImageView::F32 {
                data,
                width,
                height,
                stride,
            } => {
                check_len(data.len(), width, height, stride)?;
                GrayImage::new(width, height, pack(data, width, height, stride))
                    .map(GrayImageAny::F32)
            }
        }
    }

    /// Converts the view into an owned [`GrayImageF32`] on the 8-bit intensity scale.
    ///
    /// # Errors
    /// [`DetectError::BadImageBuffer`] if the width or height is zero, the stride is smaller
    /// than the width, or the buffer is too short.
    pub fn to_gray_f32(&self) -> Result<GrayImageF32, DetectError> {
        match *self {
            ImageView::U8 {
                data,
                width,
                height,
                stride,
            } => {
                check_len(data.len(), width, height, stride)?;
                let mut out = Vec::with_capacity(width * height);
                for r in 0..height {
                    out.extend(
                        data[r * stride..r * stride + width]
                            .iter()
                            .map(|&v| f32::from(v)),
                    );
                }
                GrayImageF32::new(width, height, out)
            }
            ImageView::U16 {
                data,
                width,
                height,
                stride,
            } => {
                check_len(data.len(), width, height, stride)?;
                let mut out = Vec::with_capacity(width * height);
                for r in 0..height {
                    out.extend(
                        data[r * stride..r * stride + width]
                            .iter()
                            .map(|&v| f32::from(v) / 257.0),
                    );
                }
                GrayImageF32::new(width, height, out)
            }
            ImageView::F32 {
                data,
                width,
                height,
                stride,
            } => {
                check_len(data.len(), width, height, stride)?;
                let mut out = Vec::with_capacity(width * height);
                for r in 0..height {
                    out.extend_from_slice(&data[r * stride..r * stride + width]);
                }
                GrayImageF32::new(width, height, out)
            }
        }
    }
}

/// A grey image of any of the three sample types, as decoded from a file or copied from a
/// buffer without widening (8-bit data stays one byte per pixel).
#[derive(Debug, Clone, PartialEq)]
pub enum GrayImageAny {
    /// 8-bit samples.
    U8(GrayImageU8),
    /// 16-bit samples.
    U16(GrayImageU16),
    /// `f32` samples on the 8-bit scale.
    F32(GrayImageF32),
}

impl GrayImageAny {
    /// Width in pixels.
    #[must_use]
    pub fn width(&self) -> usize {
        match self {
            Self::U8(g) => g.width(),
            Self::U16(g) => g.width(),
            Self::F32(g) => g.width(),
        }
    }

    /// Height in pixels.
    #[must_use]
    pub fn height(&self) -> usize {
        match self {
            Self::U8(g) => g.height(),
            Self::U16(g) => g.height(),
            Self::F32(g) => g.height(),
        }
    }

    /// The image as `f32` on the 8-bit scale: moved for `F32`, converted (a new buffer of 4
    /// bytes per pixel) otherwise.
    #[must_use]
    pub fn into_f32(self) -> GrayImageF32 {
        match self {
            Self::U8(g) => g.to_f32(),
            Self::U16(g) => g.to_f32(),
            Self::F32(g) => g,
        }
    }
}

impl<P: Pixel> GrayImage<P> {
    /// Wraps row-major `data` (`width · height` samples).
    ///
    /// # Errors
    /// [`DetectError::BadImageBuffer`] if a dimension is zero or `data.len() != width · height`.
    pub fn new(width: usize, height: usize, data: Vec<P>) -> Result<Self, DetectError> {
        if width == 0 || height == 0 || data.len() != width.saturating_mul(height) {
            return Err(DetectError::BadImageBuffer {
                width,
                height,
                stride: width,
                len: data.len(),
            });
        }
        Ok(Self {
            width,
            height,
            data,
        })
    }

    /// Width in pixels.
    #[must_use]
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height in pixels.
    #[must_use]
    pub fn height(&self) -> usize {
        self.height
    }

    /// The row-major samples.
    #[must_use]
    pub fn data(&self) -> &[P] {
        &self.data
    }

    /// The samples of row `row` (`width` values); empty outside the image.
    #[must_use]
    pub fn row(&self, row: usize) -> &[P] {
        if row < self.height {
            &self.data[row * self.width..(row + 1) * self.width]
        } else {
            &[]
        }
    }

    /// A copy with `f32` intensities on the 8-bit scale (4 bytes per pixel).
    #[must_use]
    pub fn to_f32(&self) -> GrayImageF32 {
        GrayImage {
            width: self.width,
            height: self.height,
            data: self.data.iter().map(|v| v.to_f32()).collect(),
        }
    }

    /// The value of pixel (col, row) on the 8-bit scale; `None` outside the image.
    #[inline]
    #[must_use]
    pub fn get(&self, col: usize, row: usize) -> Option<f32> {
        if col < self.width && row < self.height {
            Some(self.data[row * self.width + col].to_f32())
        } else {
            None
        }
    }

    /// The value at linear index `i` (= row · width + col) on the 8-bit scale; no check of
    /// the column (callers keep `i` inside the image; the slice index check still applies).
    #[inline]
    pub(crate) fn at(&self, i: usize) -> f32 {
        self.data[i].to_f32()
    }

    /// Bilinear interpolation at (x, y) in the OpenCV pixel convention (pixel centres at
    /// integers), on the 8-bit scale. `None` unless the 2 × 2 neighbourhood lies inside the
    /// image (so the last row and column are only reached by neighbouring samples).
    #[inline(always)]
    #[must_use]
    pub fn sample(&self, x: f64, y: f64) -> Option<f32> {
        if !(x >= 0.0 && y >= 0.0) {
            return None;
        }
        // Truncation is the floor for x, y ≥ 0 (and avoids a libm call). Through `i64`: one
        // instruction each way on x86-64 (the saturating `f64 → usize` and `usize → f64`
        // conversions take several); huge x saturates and fails the bounds test.
        let (jx, jy) = (x as i64, y as i64);
        if jx.saturating_add(1) >= self.width as i64 || jy.saturating_add(1) >= self.height as i64 {
            return None;
        }
        Some(self.bilinear_at(x, y, jx, jy))
    }

    /// [`Self::sample`] at a point that [`Self::segment_inside`] has vouched for: the same
    /// value, without the border tests (the slice index checks still apply).
    #[inline(always)]
    pub(crate) fn sample_inside(&self, x: f64, y: f64) -> f32 {
        self.bilinear_at(x, y, x as i64, y as i64)
    }

    /// Whether [`Self::sample`] is defined at every point of the ray `p0 + k·d`, k in `0..n`,
    /// with the points stepped incrementally from `p0` (`x += d.0`, as the ray callers do).
    /// Decided from the segment's two ends: the region where `sample` is defined,
    /// [0, width − 1) × [0, height − 1), is convex, and both ends must lie inside it by
    /// [`SEGMENT_MARGIN_PX`], far more than the incremental points can drift from the exact
    /// segment (≤ n · ulp(2^20) ≈ 1.5e-5 px at the limits below, where it answers at all).
    /// `false` when it cannot vouch (the caller then tests every sample).
    #[must_use]
    pub(crate) fn segment_inside(&self, p0: (f64, f64), d: (f64, f64), n: usize) -> bool {
        if n == 0 || n > 1 << 16 {
            return false;
        }
        let k = (n - 1) as f64;
        let (x1, y1) = (p0.0 + k * d.0, p0.1 + k * d.1);
        let m = SEGMENT_MARGIN_PX;
        let (wx, wy) = (self.width as f64 - 1.0 - m, self.height as f64 - 1.0 - m);
        let within = |x: f64, y: f64| x >= m && y >= m && x < wx && y < wy;
        // Coordinates below 2^20 keep the drift bound (the comparisons fail on NaN).
        within(p0.0, p0.1) && within(x1, y1) && wx < (1u64 << 20) as f64 && wy < (1u64 << 20) as f64
    }

    /// The bilinear interpolation of [`Self::sample`] at (x, y) with `jx`, `jy` its floors,
    /// which the caller has checked (the 2 × 2 neighbourhood inside the image).
    #[inline(always)]
    fn bilinear_at(&self, x: f64, y: f64, jx: i64, jy: i64) -> f32 {
        let fx = (x - jx as f64) as f32;
        let fy = (y - jy as f64) as f32;
        let (ix, iy) = (jx as usize, jy as usize);
        let i = iy * self.width + ix;
        let a = self.data[i].to_f32();
        let b = self.data[i + 1].to_f32();
        let c = self.data[i + self.width].to_f32();
        let d = self.data[i + self.width + 1].to_f32();
        let top = a + (b - a) * fx;
        let bot = c + (d - c) * fx;
        top + (bot - top) * fy
    }

    /// Bicubic (Catmull-Rom / Keys a = −½) interpolation at (x, y), on the 8-bit scale; `None`
    /// unless the 4 × 4 neighbourhood lies inside the image. Smoother than [`Self::sample`]
    /// for derivatives.
    #[inline(always)]
    #[must_use]
    pub fn sample_cubic(&self, x: f64, y: f64) -> Option<f32> {
        // floor(x) ≥ 1 ⇔ x ≥ 1; truncation is then the floor (and avoids a libm call).
        if !(x >= 1.0 && y >= 1.0) {
            return None;
        }
        // Through `i64` as in `sample`.
        let (jx, jy) = (x as i64, y as i64);
        if jx.saturating_add(2) >= self.width as i64 || jy.saturating_add(2) >= self.height as i64 {
            return None;
        }
        let wx = keys((x - jx as f64) as f32);
        let wy = keys((y - jy as f64) as f32);
        let (ix, iy) = (jx as usize, jy as usize);
        // Vertical pass first (four lanes, one per column: vectorises), then horizontal.
        let mut col = [0.0f32; 4];
        let s0 = (iy - 1) * self.width + ix - 1;
        for (j, &wyj) in wy.iter().enumerate() {
            let s = s0 + j * self.width;
            let row = &self.data[s..s + 4];
            for (c, &v) in col.iter_mut().zip(row) {
                *c += v.to_f32() * wyj;
            }
        }
        Some((col[0] * wx[0] + col[1] * wx[1]) + (col[2] * wx[2] + col[3] * wx[3]))
    }
}

impl GrayImageF32 {
    /// Converts a decoded image (any colour type) to grey: luma for colour images, 16-bit
    /// images scaled to the 8-bit scale.
    #[must_use]
    pub fn from_dynamic(img: &image::DynamicImage) -> Self {
        let width = img.width() as usize;
        let height = img.height() as usize;
        let data: Vec<f32> = match img {
            image::DynamicImage::ImageLuma8(g) => {
                g.as_raw().iter().map(|&v| f32::from(v)).collect()
            }
            image::DynamicImage::ImageLuma16(g) => {
                g.as_raw().iter().map(|&v| f32::from(v) / 257.0).collect()
            }
            // Direct path for the usual decoded JPEG: the same integer Rec. 709 luma as the
            // `image` crate's `Rgb<u8>` → `Luma` conversion, without its intermediate f32 image.
            image::DynamicImage::ImageRgb8(g) => g
                .as_raw()
                .chunks_exact(3)
                .map(|p| {
                    let l =
                        (2126 * u32::from(p[0]) + 7152 * u32::from(p[1]) + 722 * u32::from(p[2]))
                            / 10000;
                    l as f32
                })
                .collect(),
            other => other
                .to_luma32f()
                .as_raw()
                .iter()
                .map(|&v| v * 255.0)
                .collect(),
        };
        Self {
            width,
            height,
            data,
        }
    }
}

#[inline(always)]
fn keys(t: f32) -> [f32; 4] {
    // Catmull-Rom weights for samples at -1, 0, 1, 2.
    let t2 = t * t;
    let t3 = t2 * t;
    [
        -0.5 * t3 + t2 - 0.5 * t,
        1.5 * t3 - 2.5 * t2 + 1.0,
        -1.5 * t3 + 2.0 * t2 + 0.5 * t,
        0.5 * t3 - 0.5 * t2,
    ]
}

#[cfg(test)]
mod segment_tests {
    use super::GrayImage;
    use crate::detect::test_rng::Lcg;

    /// Where `segment_inside` vouches for a ray, every incrementally stepped point samples,
    /// and `sample_inside` gives `sample`'s value bit for bit; rays ending just outside the
    /// image (by 0.01–0.5 px) are never vouched for.
    #[test]
    fn segment_inside_vouches_only_for_rays_that_sample_everywhere() {
        let (w, h) = (97usize, 61usize);
        let mut rng = Lcg(7);
        let mut rnd = move || rng.next();
        let data: Vec<u8> = (0..w * h)
            .map(|i| ((i * 37 + i / w * 11) % 251) as u8)
            .collect();
        let img = GrayImage::new(w, h, data).unwrap();
        let (mut vouched, mut edge_cases) = (0, 0);
        for k in 0..20_000 {
            let p0 = (
                -2.0 + (w as f64 + 4.0) * rnd(),
                -2.0 + (h as f64 + 4.0) * rnd(),
            );
            let phi = std::f64::consts::TAU * rnd();
            let step = [0.5, 1.0, 0.3][k % 3];
            let d = (step * phi.cos(), step * phi.sin());
            let mut n = 1 + (rnd() * 120.0) as usize;
            if k % 4 == 0 {
                // End the ray just beyond the sampled region's right or bottom edge.
                let beyond = 0.01 + 0.49 * rnd();
                let (dx, dy) = (d.0.abs().max(1e-9), d.1.abs().max(1e-9));
                let to_x = (w as f64 - 1.0 + beyond - p0.0) / dx;
                let to_y = (h as f64 - 1.0 + beyond - p0.1) / dy;
                let t = if d.0 > 0.0 { to_x } else { to_y };
                if t > 0.0 && t < 200.0 && (d.0 > 0.0 || d.1 > 0.0) {
                    n = t.floor() as usize + 1;
                    edge_cases += 1;
                }
            }
            if !img.segment_inside(p0, d, n) {
                continue;
            }
            vouched += 1;
            let (mut x, mut y) = p0;
            for i in 0..n {
                let v = img.sample(x, y);
                assert!(v.is_some(), "ray {k} point {i} at ({x}, {y}) is outside");
                assert_eq!(v.unwrap().to_bits(), img.sample_inside(x, y).to_bits());
                x += d.0;
                y += d.1;
            }
        }
        assert!(vouched > 4000, "vouched for {vouched} rays only");
        assert!(edge_cases > 1000, "{edge_cases} rays near the edge");
    }
}
