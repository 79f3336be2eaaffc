//! The grey-value image the detectors work on, and borrowed views that convert into it.
//!
//! Intensities are stored as `f32` on the 8-bit scale (0 = black, 255 = white): `u8` data is
//! taken as is, `u16` data is divided by 257, `f32` data is taken as already on that scale.
//! Pixel convention: OpenCV's, the centre of the top-left pixel is (0, 0); pixel (col, row)
//! covers [col − ½, col + ½) × [row − ½, row + ½).

use super::DetectError;

/// An owned single-channel image with `f32` intensities on the 8-bit scale (0–255), row-major,
/// no padding.
#[derive(Debug, Clone, PartialEq)]
pub struct GrayImageF32 {
    width: usize,
    height: usize,
    data: Vec<f32>,
}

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

impl ImageView<'_> {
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

impl GrayImageF32 {
    /// Wraps row-major `data` (`width · height` values on the 8-bit scale).
    ///
    /// # Errors
    /// [`DetectError::BadImageBuffer`] if a dimension is zero or `data.len() != width · height`.
    pub fn new(width: usize, height: usize, data: Vec<f32>) -> Result<Self, DetectError> {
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

    /// The row-major pixel data.
    #[must_use]
    pub fn data(&self) -> &[f32] {
        &self.data
    }

    /// The value of pixel (col, row); `None` outside the image.
    #[must_use]
    pub fn get(&self, col: usize, row: usize) -> Option<f32> {
        if col < self.width && row < self.height {
            Some(self.data[row * self.width + col])
        } else {
            None
        }
    }

    /// Bilinear interpolation at (x, y) in the OpenCV pixel convention (pixel centres at
    /// integers). `None` unless the 2 × 2 neighbourhood lies inside the image (so the last row
    /// and column are only reached by neighbouring samples).
    #[inline]
    #[must_use]
    pub fn sample(&self, x: f64, y: f64) -> Option<f32> {
        if !(x >= 0.0 && y >= 0.0) {
            return None;
        }
        let x0 = x.floor();
        let y0 = y.floor();
        let (ix, iy) = (x0 as usize, y0 as usize);
        if ix + 1 >= self.width || iy + 1 >= self.height {
            return None;
        }
        let fx = (x - x0) as f32;
        let fy = (y - y0) as f32;
        let i = iy * self.width + ix;
        let a = self.data[i];
        let b = self.data[i + 1];
        let c = self.data[i + self.width];
        let d = self.data[i + self.width + 1];
        let top = a + (b - a) * fx;
        let bot = c + (d - c) * fx;
        Some(top + (bot - top) * fy)
    }

    /// Bicubic (Catmull-Rom / Keys a = −½) interpolation at (x, y); `None` unless the 4 × 4
    /// neighbourhood lies inside the image. Smoother than [`Self::sample`] for derivatives.
    #[inline]
    #[must_use]
    pub fn sample_cubic(&self, x: f64, y: f64) -> Option<f32> {
        let x0 = x.floor();
        let y0 = y.floor();
        if !(x0 >= 1.0 && y0 >= 1.0) {
            return None;
        }
        let (ix, iy) = (x0 as usize, y0 as usize);
        if ix + 2 >= self.width || iy + 2 >= self.height {
            return None;
        }
        let wx = keys((x - x0) as f32);
        let wy = keys((y - y0) as f32);
        let mut acc = 0.0f32;
        for (j, wyj) in wy.iter().enumerate() {
            let row = &self.data[(iy + j - 1) * self.width + ix - 1..];
            let r = row[0] * wx[0] + row[1] * wx[1] + row[2] * wx[2] + row[3] * wx[3];
            acc += r * wyj;
        }
        Some(acc)
    }
}

#[inline]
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
