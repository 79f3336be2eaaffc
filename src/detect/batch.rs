//! File-level detection: load image files (JPEG, PNG, TIFF; 8 or 16 bit; grey or colour),
//! detect coded targets and/or chessboard corners, read their EXIF, and write the detection
//! output of the project's contract (`/work/shared/DESIGN.md`, "Contract: detection output"):
//!
//! ```json
//! {"images": [{"path": "img_0001.png", "width": 6000, "height": 4000,
//!   "exif": {"time": "2026-02-01T10:00:00.125", "focal_length_mm": 35.0, "camera": "...",
//!            "make": "...", "model": "...", "serial": "..."},
//!   "targets": [{"id": 17, "family": "metashape12", "kind": "coded", "x": 1234.567,
//!                "y": 890.123, "sigma_px": 0.01, "radius_px": 7.9, "confidence": 0.98}]}]}
//! ```
//!
//! Pixel coordinates use OpenCV's convention (centre of the top-left pixel at (0, 0)).
//!
//! **Channel**: colour images are measured on one grey image formed from their colour samples
//! ([`BatchOptions::channel`], [`Channel`]): luma by default, or the red, green or blue channel
//! alone, or the mean of the three. Each image's output records what was measured in a
//! `"channel"` field (an extension the contract allows: "field names may grow"): the
//! channel's name, or `"grey"` for a file with a single grey channel, which is measured as it
//! is whatever channel was asked for.
//!
//! **Centre of uncoded dots**: the centre of the ellipse fitted to the dot's edge by default,
//! or the PhotoModeler-compatible grey-value centroid ([`BatchOptions::uncoded_centre`],
//! [`UncodedCentre`]); each image whose dots were detected records which in an
//! `"uncoded_centre"` field (`"edge"` or `"centroid"`), with `"uncoded_centroids"` (how many
//! dots got the centroid) for the centroid.
//!
//! An image
//! that cannot be read (missing, empty, truncated, corrupt) gets an `"error"` string instead
//! of `width`/`height` and no targets; the other images are processed as usual.
//!
//! **Order, shards and merging**: images are listed sorted by `path` (byte order of the
//! string, duplicates removed). [`Shard`] `i/n` takes the images at positions `i, i+n, i+2n, …`
//! (0-based) of that sorted list, so `n` shards given the same list cover it exactly once;
//! [`merge_outputs`] recombines their outputs into the output of one run.

use super::centroid::{centroid_dot_centres, CentroidOptions};
use super::exif::{read_exif_from_bytes, ImageExif};
use super::{
    chessboard_detections, detect_chessboard, detect_coded_targets, ChessboardOptions,
    DetectOptions, Detection, DetectionResult, GrayImage, GrayImageAny, GrayImageF32, ImageView,
    Pixel,
};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

mod decode;

/// Largest number of bytes the decoder may allocate for one image (1 GiB: a 100-megapixel
/// RGBA image at 16 bit per channel needs 800 MB).
pub const MAX_DECODE_BYTES: u64 = 1 << 30;

/// Errors of the batch API.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BatchError {
    /// An image file cannot be read.
    #[error("{path}: cannot read: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// An image file is empty.
    #[error("{path}: empty file")]
    Empty {
        /// The file.
        path: PathBuf,
    },
    /// An image file cannot be decoded (unknown format, corrupt or truncated data).
    #[error("{path}: cannot decode image: {message}")]
    Decode {
        /// The file.
        path: PathBuf,
        /// The decoder's message.
        message: String,
    },
    /// A detector failed (invalid options or image buffer).
    #[error("{path}: detection failed: {message}")]
    Detect {
        /// The file.
        path: PathBuf,
        /// What failed.
        message: String,
    },
    /// A detection output file cannot be parsed.
    #[error("{path}: not a detection output: {message}")]
    BadOutputFile {
        /// The file.
        path: PathBuf,
        /// The parser's message.
        message: String,
    },
    /// The same image appears in two outputs being merged.
    #[error("image {image} appears in both {first} and {second}")]
    DuplicateImage {
        /// The image path.
        image: String,
        /// The first output holding it.
        first: String,
        /// The second output holding it.
        second: String,
    },
    /// A colour channel name is not one of [`Channel::NAMES`].
    #[error("channel {text:?}: expected one of luma, red, green, blue, mean")]
    BadChannel {
        /// The text given.
        text: String,
    },
    /// An uncoded-centre method name is not one of [`UncodedCentre::NAMES`].
    #[error("uncoded centre {text:?}: expected edge or centroid")]
    BadUncodedCentre {
        /// The text given.
        text: String,
    },
    /// A shard specification is invalid.
    #[error("shard {text:?}: expected i/n with 0 <= i < n (0-based), e.g. 0/4")]
    BadShard {
        /// The text given.
        text: String,
    },
}

/// Which grey image is measured in a colour image: the detectors work on one channel of
/// intensities (8- or 16-bit scale of the file).
///
/// Grey files (one channel, with or without alpha) are measured as they are, whatever the
/// channel: `Green` on a grey file measures its grey.
///
/// Why a single channel: lateral chromatic aberration images the red, green and blue parts of
/// a target at slightly different scales about the principal point, so a centre measured on a
/// channel mix depends on the mix. Measuring one channel keeps a single, well-defined
/// geometry; green is the usual choice on Bayer sensors (twice the red or blue samples) and is
/// PhotoModeler's default for sub-pixel marking ("all sub-pixel marking is done on the green
/// channel for color images", <https://photomodeler.com/downloads/OnlineHelp/pages/lsm-vs-centroid-methods.html>).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Channel {
    /// Luma (default). JPEG: the file's own luma channel Y (BT.601 weights
    /// `0.299 R + 0.587 G + 0.114 B` of the encoder, decoded without the chroma channels);
    /// PNG, TIFF: Rec. 709 luma `(2126 R + 7152 G + 722 B + 5000) / 10000` in integer
    /// arithmetic, rounded (the `image` crate's grey conversion).
    #[default]
    Luma,
    /// The red samples alone.
    Red,
    /// The green samples alone.
    Green,
    /// The blue samples alone.
    Blue,
    /// The mean `(R + G + B + 1) / 3` in integer arithmetic (rounded to nearest).
    Mean,
}

impl Channel {
    /// The names accepted by [`std::str::FromStr`] and written into the output, in the order
    /// of the variants.
    pub const NAMES: [&'static str; 5] = ["luma", "red", "green", "blue", "mean"];

    /// The channel's name (`"luma"`, `"red"`, `"green"`, `"blue"`, `"mean"`); the inverse of
    /// [`std::str::FromStr`].
    #[must_use]
    pub fn name(self) -> &'static str {
        Self::NAMES[self as usize]
    }
}

impl std::fmt::Display for Channel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Channel {
    type Err = BatchError;

    /// Parses a channel name (case-insensitive, surrounding white space ignored).
    ///
    /// # Errors
    /// [`BatchError::BadChannel`] for a name not in [`Channel::NAMES`].
    fn from_str(text: &str) -> Result<Self, Self::Err> {
        const ALL: [Channel; 5] = [
            Channel::Luma,
            Channel::Red,
            Channel::Green,
            Channel::Blue,
            Channel::Mean,
        ];
        let t = text.trim().to_ascii_lowercase();
        ALL.into_iter()
            .find(|c| c.name() == t)
            .ok_or_else(|| BatchError::BadChannel {
                text: text.to_string(),
            })
    }
}

/// How the centre (`x`, `y`) of an uncoded dot is measured ([`BatchOptions::uncoded_centre`]);
/// coded targets, chessboard corners and ground marks are not affected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum UncodedCentre {
    /// The centre of the ellipse fitted to the dot's edge (default): the more accurate and the
    /// more consistent measurement (see `BENCHMARKS.md`, "Real data").
    #[default]
    Edge,
    /// The PhotoModeler-compatible background-subtracted grey-value centroid
    /// ([`super::centroid::centroid_dot_centres`] with [`CentroidOptions::default`]), applied
    /// after detection. For reproducing PhotoModeler-like marks, not for accuracy: its noise
    /// is larger and an uneven background pulls it; the dots' `sigma_px` stays that of the
    /// edge fit, so it understates the centroid's error. Dots whose background ring leaves the
    /// image keep their edge centre ([`ImageDetections::uncoded_centroids`] counts the
    /// others). It replaces whatever centre the dot had, so it cannot be combined with the
    /// plain-dot eccentricity correction (`DetectOptions::plain_dot_lens`).
    Centroid,
}

impl UncodedCentre {
    /// The names accepted by [`std::str::FromStr`] and written into the output, in the order
    /// of the variants.
    pub const NAMES: [&'static str; 2] = ["edge", "centroid"];

    /// The method's name (`"edge"`, `"centroid"`); the inverse of [`std::str::FromStr`].
    #[must_use]
    pub fn name(self) -> &'static str {
        Self::NAMES[self as usize]
    }
}

impl std::fmt::Display for UncodedCentre {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for UncodedCentre {
    type Err = BatchError;

    /// Parses a method name (case-insensitive, surrounding white space ignored).
    ///
    /// # Errors
    /// [`BatchError::BadUncodedCentre`] for a name not in [`UncodedCentre::NAMES`].
    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let t = text.trim().to_ascii_lowercase();
        [Self::Edge, Self::Centroid]
            .into_iter()
            .find(|c| c.name() == t)
            .ok_or_else(|| BatchError::BadUncodedCentre {
                text: text.to_string(),
            })
    }
}

/// What to detect in each image, on which channel, and how uncoded dots are centred.
#[derive(Debug, Clone, Default)]
pub struct BatchOptions {
    /// Coded targets and dots ([`detect_coded_targets`]); `None` skips them.
    pub coded: Option<DetectOptions>,
    /// A chessboard ([`detect_chessboard`]); `None` skips it.
    pub chessboard: Option<ChessboardOptions>,
    /// The grey image measured in colour files (default [`Channel::Luma`]).
    pub channel: Channel,
    /// The centre of uncoded dots (default [`UncodedCentre::Edge`]); only used with `coded`.
    pub uncoded_centre: UncodedCentre,
}

/// The detections of one image file, as written into the output (`images[k]`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ImageDetections {
    /// The image path as given.
    pub path: String,
    /// Width, px (absent when the image could not be read).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub width: Option<u32>,
    /// Height, px (absent when the image could not be read).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub height: Option<u32>,
    /// What was measured: a [`Channel`] name for a colour file (`"luma"`, `"red"`, `"green"`,
    /// `"blue"`, `"mean"`), `"grey"` for a file with a single grey channel; absent when the
    /// image could not be read (and in outputs written before the field existed).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub channel: Option<String>,
    /// How the uncoded dots were centred: an [`UncodedCentre`] name (`"edge"`, `"centroid"`);
    /// absent when no dots were detected (no `coded` options, the image could not be read or
    /// detection failed) and in outputs written before the field existed.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub uncoded_centre: Option<String>,
    /// With `"uncoded_centre": "centroid"`: how many uncoded dots got the centroid; the
    /// others (background ring outside the image, no weight) kept their edge centre. Absent
    /// otherwise.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub uncoded_centroids: Option<usize>,
    /// With the plain-dot eccentricity correction (`boresight detect --plain-dot-correction`,
    /// [`crate::detect::plain_ecc::correct_plain_dot_eccentricity`]) applied to this image:
    /// how many uncoded dots it corrected (the others kept their edge centre). Absent when the
    /// correction was not asked for, or could not be applied (no camera for this image; a
    /// warning says why).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub plain_dot_corrected: Option<usize>,
    /// EXIF metadata (fields `null` when absent).
    #[serde(default)]
    pub exif: ImageExif,
    /// Accepted detections (coded targets and dots first, then chessboard corners).
    #[serde(default)]
    pub targets: Vec<Detection>,
    /// Why the image could not be processed; absent on success.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub error: Option<String>,
    /// The labelling of the uncoded dots from a cage ([`super::label::label_uncoded`]):
    /// resection, unlabelled dots, unseen and ambiguous cage targets; absent when no cage
    /// was given.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub labelling: Option<super::label::LabelReport>,
    /// The ground marks predicted in the image ([`super::ground::locate_ground_marks`]): how
    /// many, and those not found with the reason (the found ones are in `targets`, kind
    /// `groundmark`); absent when no marks were given.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub ground_marks: Option<super::ground::GroundMarkReport>,
}

/// A whole detection output file: `{"images": [...]}`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct DetectionOutput {
    /// One entry per image, sorted by path.
    pub images: Vec<ImageDetections>,
}

/// A decoded image: the grey image the detectors work on and its EXIF.
#[derive(Debug, Clone)]
pub struct LoadedImage {
    /// Grey luminance on the 8-bit scale (`f32`, 16-bit precision kept).
    pub gray: GrayImageF32,
    /// EXIF metadata.
    pub exif: ImageExif,
}

/// A decoded image without widening: 8-bit files stay one byte per pixel (see
/// [`load_gray_bytes`]), and its EXIF.
#[derive(Debug, Clone)]
pub struct LoadedGray {
    /// Grey luminance (or the requested [`Channel`]): `u8` for 8-bit files (JPEG: its luma
    /// channel), `u16` for 16-bit ones, `f32` (0–255) for floating-point ones.
    pub gray: GrayImageAny,
    /// EXIF metadata.
    pub exif: ImageExif,
    /// The channel measured: `Some` for a colour file, `None` for a grey file (measured as it
    /// is, whatever channel was asked for).
    pub channel: Option<Channel>,
}

impl LoadedGray {
    /// The name of what was measured, as written into the output: the channel's name, or
    /// `"grey"` for a grey file.
    #[must_use]
    pub fn channel_name(&self) -> &'static str {
        self.channel.map_or("grey", Channel::name)
    }
}

/// Rec. 709 luma weights (those of the `image` crate's grey conversion).
const LUMA: [f32; 3] = [0.2126, 0.7152, 0.0722];

fn luma_rows<T: Copy>(
    data: &[T],
    channels: usize,
    scale: f32,
    to_f32: impl Fn(T) -> f32,
) -> Vec<f32> {
    data.chunks_exact(channels)
        .map(|p| (LUMA[0] * to_f32(p[0]) + LUMA[1] * to_f32(p[1]) + LUMA[2] * to_f32(p[2])) * scale)
        .collect()
}

/// Converts a decoded image to the detectors' grey image in one pass, without intermediate
/// copies: grey images through [`ImageView`] (`u16` divided by 257), colour images as Rec. 709
/// luma `0.2126 R + 0.7152 G + 0.0722 B` computed in `f32` from the 8- or 16-bit samples
/// (alpha ignored), scaled to 0–255.
///
/// # Errors
/// [`super::DetectError::BadImageBuffer`] for an image with a zero dimension.
pub fn gray_from_dynamic(img: &image::DynamicImage) -> Result<GrayImageF32, super::DetectError> {
    use image::DynamicImage as D;
    let (w, h) = (img.width() as usize, img.height() as usize);
    let data = match img {
        D::ImageLuma8(g) => {
            return ImageView::U8 {
                data: g.as_raw(),
                width: w,
                height: h,
                stride: w,
            }
            .to_gray_f32()
        }
        D::ImageLuma16(g) => {
            return ImageView::U16 {
                data: g.as_raw(),
                width: w,
                height: h,
                stride: w,
            }
            .to_gray_f32()
        }
        D::ImageLumaA8(g) => g
            .as_raw()
            .chunks_exact(2)
            .map(|p| f32::from(p[0]))
            .collect(),
        D::ImageLumaA16(g) => g
            .as_raw()
            .chunks_exact(2)
            .map(|p| f32::from(p[0]) / 257.0)
            .collect(),
        D::ImageRgb8(c) => luma_rows(c.as_raw(), 3, 1.0, f32::from),
        D::ImageRgba8(c) => luma_rows(c.as_raw(), 4, 1.0, f32::from),
        D::ImageRgb16(c) => luma_rows(c.as_raw(), 3, 1.0 / 257.0, f32::from),
        D::ImageRgba16(c) => luma_rows(c.as_raw(), 4, 1.0 / 257.0, f32::from),
        D::ImageRgb32F(c) => luma_rows(c.as_raw(), 3, 255.0, |v| v),
        D::ImageRgba32F(c) => luma_rows(c.as_raw(), 4, 255.0, |v| v),
        other => return Ok(GrayImageF32::from_dynamic(other)),
    };
    GrayImageF32::new(w, h, data)
}

/// Rec. 709 luma of 8- or 16-bit colour samples in integer arithmetic, rounded: the value
/// type stays that of the samples.
fn luma_int<T: Copy + Into<u32>>(p: &[T]) -> u32 {
    let (r, g, b) = (p[0].into(), p[1].into(), p[2].into());
    (2126 * r + 7152 * g + 722 * b + 5000) / 10000
}

/// The grey value of `channel` from 8- or 16-bit colour samples `p` (R, G, B first) in integer
/// arithmetic, rounded: Rec. 709 luma ([`luma_int`]), one sample, or `(R + G + B + 1) / 3`.
fn channel_int<T: Copy + Into<u32>>(p: &[T], channel: Channel) -> u32 {
    match channel {
        Channel::Luma => luma_int(p),
        Channel::Red => p[0].into(),
        Channel::Green => p[1].into(),
        Channel::Blue => p[2].into(),
        Channel::Mean => (p[0].into() + p[1].into() + p[2].into() + 1) / 3,
    }
}

/// Converts a decoded image to grey without widening the sample type, consuming it so that
/// grey images are moved, not copied: `Luma8` → `u8`, `Luma16` → `u16`, colour → Rec. 709
/// luma `0.2126 R + 0.7152 G + 0.0722 B` rounded to the sample type (alpha ignored),
/// floating-point → `f32` on the 0–255 scale.
///
/// # Errors
/// [`super::DetectError::BadImageBuffer`] for an image with a zero dimension.
pub fn gray_any_from_dynamic(img: image::DynamicImage) -> Result<GrayImageAny, super::DetectError> {
    gray_any_from_dynamic_channel(img, Channel::Luma)
}

/// [`gray_any_from_dynamic`] measuring `channel` of colour images: 8- and 16-bit colour
/// images become the channel's integer value ([`Channel`]) in their sample type; grey images
/// are moved as they are, whatever the channel; floating-point colour images become `f32` on
/// the 0–255 scale (Rec. 709 luma in `f32` for [`Channel::Luma`], as [`gray_from_dynamic`]).
///
/// # Errors
/// [`super::DetectError::BadImageBuffer`] for an image with a zero dimension.
pub fn gray_any_from_dynamic_channel(
    img: image::DynamicImage,
    channel: Channel,
) -> Result<GrayImageAny, super::DetectError> {
    use image::DynamicImage as D;
    let (w, h) = (img.width() as usize, img.height() as usize);
    let u8_img = |v: Vec<u8>| GrayImage::new(w, h, v).map(GrayImageAny::U8);
    let u16_img = |v: Vec<u16>| GrayImage::new(w, h, v).map(GrayImageAny::U16);
    match img {
        D::ImageLuma8(g) => u8_img(g.into_raw()),
        D::ImageLuma16(g) => u16_img(g.into_raw()),
        D::ImageLumaA8(g) => u8_img(g.as_raw().chunks_exact(2).map(|p| p[0]).collect()),
        D::ImageLumaA16(g) => u16_img(g.as_raw().chunks_exact(2).map(|p| p[0]).collect()),
        D::ImageRgb8(c) => u8_img(
            c.as_raw()
                .chunks_exact(3)
                .map(|p| channel_int(p, channel) as u8)
                .collect(),
        ),
        D::ImageRgba8(c) => u8_img(
            c.as_raw()
                .chunks_exact(4)
                .map(|p| channel_int(p, channel) as u8)
                .collect(),
        ),
        D::ImageRgb16(c) => u16_img(
            c.as_raw()
                .chunks_exact(3)
                .map(|p| channel_int(p, channel) as u16)
                .collect(),
        ),
        D::ImageRgba16(c) => u16_img(
            c.as_raw()
                .chunks_exact(4)
                .map(|p| channel_int(p, channel) as u16)
                .collect(),
        ),
        other => float_channel(&other, channel),
    }
}

/// A floating-point (or other unusual) decoded image as `f32` grey on the 0–255 scale:
/// [`gray_from_dynamic`] for luma and grey images, else the channel of its RGB(A) `f32`
/// samples (the `image` crate's conversion to `Rgb32F`).
fn float_channel(
    img: &image::DynamicImage,
    channel: Channel,
) -> Result<GrayImageAny, super::DetectError> {
    let colour = img.color().has_color();
    if channel == Channel::Luma || !colour {
        return gray_from_dynamic(img).map(GrayImageAny::F32);
    }
    let rgb = img.to_rgb32f();
    let (w, h) = (rgb.width() as usize, rgb.height() as usize);
    let data = rgb
        .as_raw()
        .chunks_exact(3)
        .map(|p| {
            255.0
                * match channel {
                    Channel::Red => p[0],
                    Channel::Green => p[1],
                    Channel::Blue => p[2],
                    Channel::Luma | Channel::Mean => (p[0] + p[1] + p[2]) / 3.0,
                }
        })
        .collect();
    GrayImageF32::new(w, h, data).map(GrayImageAny::F32)
}

/// Decodes JPEG data straight to its 8-bit luma channel (zune-jpeg; the chroma channels are
/// neither upsampled nor converted, and no colour buffer is allocated), as OpenCV's
/// `IMREAD_GRAYSCALE` does; with whether the file is in colour (more than one component).
/// `None` when the decoder cannot produce luma (then the caller falls back to the general
/// path, which reports the error).
fn decode_jpeg_luma(bytes: &[u8]) -> Option<(GrayImageAny, bool)> {
    use zune_core::bytestream::ZCursor;
    use zune_core::colorspace::ColorSpace;
    let options = zune_core::options::DecoderOptions::default()
        .set_strict_mode(false)
        .set_max_width(usize::MAX)
        .set_max_height(usize::MAX)
        .jpeg_set_out_colorspace(ColorSpace::Luma);
    let mut dec = zune_jpeg::JpegDecoder::new_with_options(ZCursor::new(bytes), options);
    dec.decode_headers().ok()?;
    let info = dec.info()?;
    let (w, h) = (usize::from(info.width), usize::from(info.height));
    if dec.output_colorspace()? != ColorSpace::Luma {
        return None;
    }
    let colour = dec.input_colorspace()? != ColorSpace::Luma;
    let size = dec.output_buffer_size()?;
    if size != w.checked_mul(h)? || size as u64 > MAX_DECODE_BYTES {
        return None;
    }
    let mut out = vec![0u8; size];
    dec.decode_into(&mut out).ok()?;
    let gray = GrayImage::new(w, h, out).ok().map(GrayImageAny::U8)?;
    Some((gray, colour))
}

/// Decodes colour JPEG data (YCbCr or RGB) to one colour channel or the mean (`channel` not
/// [`Channel::Luma`]): zune-jpeg decodes to interleaved 8-bit RGB (chroma upsampled, the
/// decoder's YCbCr → RGB conversion), then the channel is extracted in place in the same
/// buffer, which is shrunk to one byte per pixel. zune-jpeg has no row-by-row output, so the
/// peak memory is the RGB buffer, 3 bytes per pixel (72 MB for a 24-megapixel frame; the luma
/// path needs 1). `None` when the file is not a colour JPEG the decoder can convert to RGB
/// (grey, CMYK: the caller then takes the luma path or the `image` crate's).
fn decode_jpeg_channel(bytes: &[u8], channel: Channel) -> Option<GrayImageAny> {
    use zune_core::bytestream::ZCursor;
    use zune_core::colorspace::ColorSpace;
    let options = zune_core::options::DecoderOptions::default()
        .set_strict_mode(false)
        .set_max_width(usize::MAX)
        .set_max_height(usize::MAX)
        .jpeg_set_out_colorspace(ColorSpace::RGB);
    let mut dec = zune_jpeg::JpegDecoder::new_with_options(ZCursor::new(bytes), options);
    dec.decode_headers().ok()?;
    if !matches!(dec.input_colorspace()?, ColorSpace::YCbCr | ColorSpace::RGB)
        || dec.output_colorspace()? != ColorSpace::RGB
    {
        return None;
    }
    let info = dec.info()?;
    let (w, h) = (usize::from(info.width), usize::from(info.height));
    let size = dec.output_buffer_size()?;
    if size != w.checked_mul(h)?.checked_mul(3)? || size as u64 > MAX_DECODE_BYTES {
        return None;
    }
    let mut buf = vec![0u8; size];
    dec.decode_into(&mut buf).ok()?;
    // In place: pixel i is read at 3i..3i+3 before byte i (≤ 3i) is written.
    for i in 0..w * h {
        let p = &buf[3 * i..3 * i + 3];
        buf[i] = channel_int(p, channel) as u8;
    }
    buf.truncate(w * h);
    buf.shrink_to_fit();
    GrayImage::new(w, h, buf).ok().map(GrayImageAny::U8)
}

/// For JPEG data: true when the entropy-coded data of the last scan ends with an
/// end-of-image marker. Inside entropy-coded data `0xFF` is always followed by `0x00` or a
/// restart marker, so an `FF D9` after the last `FF DA` (start of scan) can only be the real
/// end; a file cut inside the last scan has none (decoders silently fill the missing part).
fn jpeg_is_complete(bytes: &[u8]) -> bool {
    let pairs = |b0: u8, b1: u8| bytes.windows(2).rposition(|w| w[0] == b0 && w[1] == b1);
    match pairs(0xFF, 0xDA) {
        Some(sos) => bytes[sos..].windows(2).any(|w| w == [0xFF, 0xD9]),
        None => false,
    }
}

/// Decodes the bytes of an image file (format from the content) and reads its EXIF. `path`
/// only names the file in errors.
///
/// # Errors
/// [`BatchError::Empty`] for no bytes; [`BatchError::Decode`] for an unknown format, corrupt
/// data or a truncated JPEG (no end-of-image marker after the last scan).
pub fn load_image_bytes(bytes: &[u8], path: &Path) -> Result<LoadedImage, BatchError> {
    if bytes.is_empty() {
        return Err(BatchError::Empty {
            path: path.to_path_buf(),
        });
    }
    let decode = |message: String| BatchError::Decode {
        path: path.to_path_buf(),
        message,
    };
    let mut reader = image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| decode(e.to_string()))?;
    let format = reader.format();
    if format.is_none() {
        return Err(decode("unknown image format".into()));
    }
    if format == Some(image::ImageFormat::Jpeg) && !jpeg_is_complete(bytes) {
        return Err(decode(
            "truncated JPEG: no end-of-image marker after the last scan".into(),
        ));
    }
    let mut limits = image::Limits::default();
    limits.max_alloc = Some(MAX_DECODE_BYTES);
    reader.limits(limits);
    let img = reader.decode().map_err(|e| decode(e.to_string()))?;
    let gray = gray_from_dynamic(&img).map_err(|e| decode(e.to_string()))?;
    drop(img);
    Ok(LoadedImage {
        gray,
        exif: read_exif_from_bytes(bytes),
    })
}

/// Reads and decodes an image file ([`load_image_bytes`]).
///
/// # Errors
/// [`BatchError::Io`] when the file cannot be read; as [`load_image_bytes`].
pub fn load_image(path: &Path) -> Result<LoadedImage, BatchError> {
    let bytes = std::fs::read(path).map_err(|source| BatchError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    load_image_bytes(&bytes, path)
}

/// Decodes the bytes of an image file to grey without widening and reads its EXIF: the
/// memory-lean counterpart of [`load_image_bytes`]. JPEG files decode straight to their
/// 8-bit luma channel (no colour buffer; the luma of the file, BT.601, as OpenCV's grey
/// decoding). PNG files decode row by row and TIFF files strip by strip (or tile by tile)
/// straight to grey of the file's bit depth (`u8`, or `u16` for 16-bit data), no full-size
/// colour buffer; the result equals [`gray_any_from_dynamic`] of the `image` crate's full
/// decode (integer Rec. 709 luma, rounded). Interlaced PNG and unusual TIFF layouts (floating
/// point, planar, palette, CMYK, YCbCr) go through the `image` crate and
/// [`gray_any_from_dynamic`]. PNG EXIF is read from an `eXIf` chunk before the image data,
/// TIFF EXIF from the first directory and its EXIF sub-directory. `path` only names the file
/// in errors.
///
/// # Errors
/// As [`load_image_bytes`].
pub fn load_gray_bytes(bytes: &[u8], path: &Path) -> Result<LoadedGray, BatchError> {
    load_gray_bytes_channel(bytes, path, Channel::Luma)
}

/// [`load_gray_bytes`] measuring `channel` of colour files ([`Channel`]; grey files are
/// returned as they are). PNG and TIFF pick the channel while streaming (no colour buffer);
/// colour JPEGs decode to RGB and keep the channel (peak 3 bytes per pixel instead of 1;
/// measured in `BENCHMARKS.md`, "Colour channel for measurement"); [`Channel::Luma`] is exactly
/// [`load_gray_bytes`]. [`LoadedGray::channel`] says what was measured.
///
/// # Errors
/// As [`load_image_bytes`].
pub fn load_gray_bytes_channel(
    bytes: &[u8],
    path: &Path,
    channel: Channel,
) -> Result<LoadedGray, BatchError> {
    if bytes.is_empty() {
        return Err(BatchError::Empty {
            path: path.to_path_buf(),
        });
    }
    let decode = |message: String| BatchError::Decode {
        path: path.to_path_buf(),
        message,
    };
    let streamed = match decode::sniff(bytes) {
        decode::Container::Png => decode::decode_png(std::io::Cursor::new(bytes), channel),
        decode::Container::Tiff => decode::decode_tiff(std::io::Cursor::new(bytes), channel),
        decode::Container::Other => Ok(None),
    };
    if let Some((gray, exif, colour)) = streamed.map_err(decode)? {
        return Ok(LoadedGray {
            gray,
            exif,
            channel: colour.then_some(channel),
        });
    }
    let reader = image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| decode(e.to_string()))?;
    let format = reader.format();
    if format.is_none() {
        return Err(decode("unknown image format".into()));
    }
    if format == Some(image::ImageFormat::Jpeg) {
        if !jpeg_is_complete(bytes) {
            return Err(decode(
                "truncated JPEG: no end-of-image marker after the last scan".into(),
            ));
        }
        if channel != Channel::Luma {
            if let Some(gray) = decode_jpeg_channel(bytes, channel) {
                return Ok(LoadedGray {
                    gray,
                    exif: read_exif_from_bytes(bytes),
                    channel: Some(channel),
                });
            }
        }
        // A grey JPEG asked for a colour channel comes here too: its luma is its grey.
        if let Some((gray, colour)) = decode_jpeg_luma(bytes) {
            if channel == Channel::Luma || !colour {
                return Ok(LoadedGray {
                    gray,
                    exif: read_exif_from_bytes(bytes),
                    channel: colour.then_some(Channel::Luma),
                });
            }
        }
    }
    let mut reader = reader;
    let mut limits = image::Limits::default();
    limits.max_alloc = Some(MAX_DECODE_BYTES);
    reader.limits(limits);
    let img = reader.decode().map_err(|e| decode(e.to_string()))?;
    let colour = img.color().has_color();
    let gray = gray_any_from_dynamic_channel(img, channel).map_err(|e| decode(e.to_string()))?;
    Ok(LoadedGray {
        gray,
        exif: read_exif_from_bytes(bytes),
        channel: colour.then_some(channel),
    })
}

/// Reads and decodes an image file to grey without widening ([`load_gray_bytes`]). PNG and
/// TIFF files are streamed from the file (never held whole in memory); other files are read
/// whole and their bytes freed before returning.
///
/// # Errors
/// [`BatchError::Io`] when the file cannot be read; as [`load_gray_bytes`].
pub fn load_gray(path: &Path) -> Result<LoadedGray, BatchError> {
    load_gray_channel(path, Channel::Luma)
}

/// [`load_gray`] measuring `channel` of colour files ([`load_gray_bytes_channel`]; grey files
/// are returned as they are).
///
/// # Errors
/// As [`load_gray`].
pub fn load_gray_channel(path: &Path, channel: Channel) -> Result<LoadedGray, BatchError> {
    use std::io::{Read, Seek};
    let io = |source| BatchError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut file = std::io::BufReader::new(std::fs::File::open(path).map_err(io)?);
    let mut head = Vec::with_capacity(8);
    (&mut file).take(8).read_to_end(&mut head).map_err(io)?;
    file.rewind().map_err(io)?;
    let streamed = match decode::sniff(&head) {
        decode::Container::Png => decode::decode_png(file, channel),
        decode::Container::Tiff => decode::decode_tiff(file, channel),
        decode::Container::Other => Ok(None),
    };
    match streamed {
        Ok(Some((gray, exif, colour))) => {
            return Ok(LoadedGray {
                gray,
                exif,
                channel: colour.then_some(channel),
            })
        }
        Ok(None) => {}
        Err(message) => {
            return Err(BatchError::Decode {
                path: path.to_path_buf(),
                message,
            })
        }
    }
    let bytes = std::fs::read(path).map_err(io)?;
    load_gray_bytes_channel(&bytes, path, channel)
}

/// [`detect_in_image`] on a grey image of any sample type.
///
/// # Errors
/// As [`detect_in_image`].
pub fn detect_in_gray(
    gray: &GrayImageAny,
    options: &BatchOptions,
    path: &Path,
) -> Result<DetectionResult, BatchError> {
    detect_in_gray_counted(gray, options, path).map(|(r, _)| r)
}

/// [`detect_in_gray`] with the number of dots centred by the centroid (`None` unless
/// [`UncodedCentre::Centroid`] with `coded` options).
fn detect_in_gray_counted(
    gray: &GrayImageAny,
    options: &BatchOptions,
    path: &Path,
) -> Result<(DetectionResult, Option<usize>), BatchError> {
    match gray {
        GrayImageAny::U8(g) => detect_counted(g, options, path),
        GrayImageAny::U16(g) => detect_counted(g, options, path),
        GrayImageAny::F32(g) => detect_counted(g, options, path),
    }
}

/// Runs the detectors of `options` on a grey image: coded targets and dots (with their
/// rejected candidates), the dots re-centred by the centroid with
/// [`UncodedCentre::Centroid`], then the chessboard corners (none when no complete board is
/// found).
///
/// # Errors
/// [`BatchError::Detect`] (naming `path`) for invalid options, including
/// [`UncodedCentre::Centroid`] together with `DetectOptions::plain_dot_lens` (the centroid
/// would discard the correction).
pub fn detect_in_image<P: Pixel>(
    gray: &GrayImage<P>,
    options: &BatchOptions,
    path: &Path,
) -> Result<DetectionResult, BatchError> {
    detect_counted(gray, options, path).map(|(r, _)| r)
}

/// [`detect_in_image`] with the number of dots centred by the centroid.
fn detect_counted<P: Pixel>(
    gray: &GrayImage<P>,
    options: &BatchOptions,
    path: &Path,
) -> Result<(DetectionResult, Option<usize>), BatchError> {
    let fail = |message: String| BatchError::Detect {
        path: path.to_path_buf(),
        message,
    };
    let centroid = options.uncoded_centre == UncodedCentre::Centroid;
    if centroid
        && options
            .coded
            .as_ref()
            .is_some_and(|o| o.plain_dot_lens.is_some())
    {
        return Err(fail(
            "the centroid centre of uncoded dots would discard the plain-dot eccentricity \
             correction (plain_dot_lens): choose one"
                .into(),
        ));
    }
    let mut result = match &options.coded {
        Some(o) => detect_coded_targets(gray, o).map_err(|e| fail(e.to_string()))?,
        None => DetectionResult::default(),
    };
    let centroids = if centroid && options.coded.is_some() {
        Some(
            centroid_dot_centres(gray, &mut result.targets, &CentroidOptions::default())
                .map_err(|e| fail(e.to_string()))?,
        )
    } else {
        None
    };
    if let Some(c) = &options.chessboard {
        if let Some(corners) = detect_chessboard(gray, c).map_err(|e| fail(e.to_string()))? {
            result.targets.extend(chessboard_detections(&corners));
        }
    }
    Ok((result, centroids))
}

/// Records in `out` how the uncoded dots were centred (nothing without `coded` options).
fn record_uncoded_centre(out: &mut ImageDetections, options: &BatchOptions, n: Option<usize>) {
    if options.coded.is_some() {
        out.uncoded_centre = Some(options.uncoded_centre.name().to_string());
        out.uncoded_centroids = n;
    }
}

/// Loads one image file and detects in it; `then` is called with the grey image and the full
/// result (including rejected candidates) before it is dropped, e.g. to draw an overlay, and
/// may fail with a message that becomes the image's error.
///
/// Never fails: an error is recorded in [`ImageDetections::error`] (with the file name).
pub fn detect_image_file_with(
    path: &Path,
    options: &BatchOptions,
    then: impl FnOnce(&GrayImageF32, &DetectionResult) -> Result<(), String>,
) -> ImageDetections {
    detect_image_file_post(path, options, |_, _, _| {}, then)
}

/// [`detect_image_file_with`] with a step between detection and `then`: `post` gets the grey
/// image, the output entry (path, size and EXIF filled) and the full result, and may change
/// the detections (label dots, add ground marks) and fill image-level fields such as
/// [`ImageDetections::labelling`]; `then` (e.g. the overlay) sees the changed result.
///
/// The callbacks take the `f32` image, converted once after detection (4 bytes per pixel:
/// 4× an 8-bit image); [`detect_image_file_any`] passes the image in its own sample type
/// instead and makes no copy.
///
/// Never fails: an error is recorded in [`ImageDetections::error`] (with the file name).
pub fn detect_image_file_post(
    path: &Path,
    options: &BatchOptions,
    post: impl FnOnce(&GrayImageF32, &mut ImageDetections, &mut DetectionResult),
    then: impl FnOnce(&GrayImageF32, &DetectionResult) -> Result<(), String>,
) -> ImageDetections {
    detect_image_file_then(path, options, |gray, out, res| {
        // The narrow image is freed by the conversion.
        let gray = gray.into_f32();
        post(&gray, out, res);
        then(&gray, res)
    })
}

/// [`detect_image_file_post`] with callbacks on the grey image in the sample type it was
/// decoded to (`u8` for 8-bit files, `u16` for 16-bit ones; see [`load_gray`]): no copy of
/// the image is made, so the peak memory of detection and callbacks is that of the narrow
/// image plus what the callbacks allocate. The generic library functions
/// ([`super::ground::locate_ground_marks`], [`super::overlay::write_overlay`],
/// [`detect_chessboard`]) take any [`GrayImage<P>`]; dispatch on the variant, e.g. with
/// [`GrayImageAny::U8`] / [`GrayImageAny::U16`] / [`GrayImageAny::F32`] arms.
///
/// Never fails: an error is recorded in [`ImageDetections::error`] (with the file name).
pub fn detect_image_file_any(
    path: &Path,
    options: &BatchOptions,
    post: impl FnOnce(&GrayImageAny, &mut ImageDetections, &mut DetectionResult),
    then: impl FnOnce(&GrayImageAny, &DetectionResult) -> Result<(), String>,
) -> ImageDetections {
    detect_image_file_then(path, options, |gray, out, res| {
        post(&gray, out, res);
        then(&gray, res)
    })
}

/// Loads, detects, then runs `f` on the owned narrow image, the output entry and the full
/// result; an error of `f` becomes the image's error (prefixed with the file name).
fn detect_image_file_then(
    path: &Path,
    options: &BatchOptions,
    f: impl FnOnce(GrayImageAny, &mut ImageDetections, &mut DetectionResult) -> Result<(), String>,
) -> ImageDetections {
    let (mut out, gray) = load_for_detection(path, options.channel);
    let Some(gray) = gray else {
        return out;
    };
    match detect_in_gray_counted(&gray, options, path) {
        Ok((mut res, n)) => {
            record_uncoded_centre(&mut out, options, n);
            if let Err(m) = f(gray, &mut out, &mut res) {
                out.error = Some(format!("{}: {m}", path.display()));
            }
            out.targets = res.targets;
        }
        Err(e) => out.error = Some(e.to_string()),
    }
    out
}

/// Loads `path` for detection: its output record (path, EXIF, size) and the narrow grey image;
/// without an image when loading failed (the record then carries the error).
fn load_for_detection(path: &Path, channel: Channel) -> (ImageDetections, Option<GrayImageAny>) {
    let mut out = ImageDetections {
        path: path.to_string_lossy().into_owned(),
        ..ImageDetections::default()
    };
    match load_gray_channel(path, channel) {
        Ok(loaded) => {
            out.channel = Some(loaded.channel_name().to_string());
            out.exif = loaded.exif;
            out.width = Some(loaded.gray.width() as u32);
            out.height = Some(loaded.gray.height() as u32);
            (out, Some(loaded.gray))
        }
        Err(e) => {
            out.error = Some(e.to_string());
            (out, None)
        }
    }
}

/// Loads one image file and detects in it without callbacks, on the narrow grey image (no
/// `f32` copy at any point: peak memory about the 8-bit image plus the file's bytes).
fn detect_image_file_lean(path: &Path, options: &BatchOptions) -> ImageDetections {
    let (mut out, gray) = load_for_detection(path, options.channel);
    let Some(gray) = gray else {
        return out;
    };
    match detect_in_gray_counted(&gray, options, path) {
        Ok((res, n)) => {
            record_uncoded_centre(&mut out, options, n);
            out.targets = res.targets;
        }
        Err(e) => out.error = Some(e.to_string()),
    }
    out
}

/// [`detect_image_file_with`] without a callback.
#[must_use]
pub fn detect_image_file(path: &Path, options: &BatchOptions) -> ImageDetections {
    detect_image_file_lean(path, options)
}

/// The image paths sorted by their string form with duplicates removed: the order of the
/// output and of [`Shard`] selection.
#[must_use]
pub fn sorted_paths(paths: &[PathBuf]) -> Vec<PathBuf> {
    let mut v = paths.to_vec();
    v.sort_by(|a, b| a.to_string_lossy().cmp(&b.to_string_lossy()));
    v.dedup();
    v
}

/// A part of a batch: `index/count` takes the images at sorted positions `index`,
/// `index + count`, … (0-based, see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// This shard, `0..count`.
    pub index: usize,
    /// Number of shards, ≥ 1.
    pub count: usize,
}

impl Shard {
    /// Parses `"i/n"`.
    ///
    /// # Errors
    /// [`BatchError::BadShard`] unless `0 ≤ i < n`.
    pub fn parse(text: &str) -> Result<Self, BatchError> {
        let bad = || BatchError::BadShard {
            text: text.to_string(),
        };
        let (i, n) = text.split_once('/').ok_or_else(bad)?;
        let index: usize = i.trim().parse().map_err(|_| bad())?;
        let count: usize = n.trim().parse().map_err(|_| bad())?;
        if index >= count {
            return Err(bad());
        }
        Ok(Self { index, count })
    }

    /// The images of this shard from all images (sorted with [`sorted_paths`] first).
    #[must_use]
    pub fn select(&self, paths: &[PathBuf]) -> Vec<PathBuf> {
        sorted_paths(paths)
            .into_iter()
            .skip(self.index)
            .step_by(self.count.max(1))
            .collect()
    }
}

/// Detects in every image in parallel (rayon, in the current thread pool), calling
/// `on_done` from the worker threads after each image; the result is sorted by path
/// ([`sorted_paths`]).
pub fn detect_files(
    paths: &[PathBuf],
    options: &BatchOptions,
    on_done: &(dyn Fn(&ImageDetections) + Sync),
) -> DetectionOutput {
    let paths = sorted_paths(paths);
    let images = paths
        .par_iter()
        .map(|p| {
            let r = detect_image_file(p, options);
            on_done(&r);
            r
        })
        .collect();
    DetectionOutput { images }
}

impl DetectionOutput {
    /// Number of images with an error.
    #[must_use]
    pub fn failed(&self) -> usize {
        self.images.iter().filter(|i| i.error.is_some()).count()
    }

    /// The JSON of the contract (pretty-printed, newline-terminated).
    ///
    /// # Errors
    /// Only if serialisation fails (non-finite numbers are written as `null`, so in practice
    /// never).
    pub fn to_json(&self) -> Result<String, serde_json::Error> {
        let mut s = serde_json::to_string_pretty(self)?;
        s.push('\n');
        Ok(s)
    }

    /// Parses a detection output; `path` names it in errors.
    ///
    /// # Errors
    /// [`BatchError::BadOutputFile`] when the text is not a detection output.
    pub fn from_json(text: &str, path: &Path) -> Result<Self, BatchError> {
        serde_json::from_str(text).map_err(|e| BatchError::BadOutputFile {
            path: path.to_path_buf(),
            message: e.to_string(),
        })
    }

    /// Reads a detection output file.
    ///
    /// # Errors
    /// [`BatchError::Io`]; as [`Self::from_json`].
    pub fn read(path: &Path) -> Result<Self, BatchError> {
        let text = std::fs::read_to_string(path).map_err(|source| BatchError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_json(&text, path)
    }

    /// CSV, one row per target, header
    /// `path,width,height,time,id,family,kind,x,y,sigma_px,radius_px,confidence`; empty cells
    /// for absent values. Images without targets (and failed images) have no rows.
    #[must_use]
    pub fn to_csv(&self) -> String {
        let mut s = String::from(
            "path,width,height,time,id,family,kind,x,y,sigma_px,radius_px,confidence\n",
        );
        let opt = |v: Option<String>| v.unwrap_or_default();
        for img in &self.images {
            for t in &img.targets {
                let kind = match t.kind {
                    super::DetectionKind::Coded => "coded",
                    super::DetectionKind::Uncoded => "uncoded",
                    super::DetectionKind::Chessboard => "chessboard",
                    super::DetectionKind::Groundmark => "groundmark",
                };
                s.push_str(&format!(
                    "{},{},{},{},{},{},{},{},{},{},{},{}\n",
                    csv_field(&img.path),
                    opt(img.width.map(|v| v.to_string())),
                    opt(img.height.map(|v| v.to_string())),
                    csv_field(img.exif.time.as_deref().unwrap_or("")),
                    opt(t.id.map(|v| v.to_string())),
                    csv_field(t.family.as_deref().unwrap_or("")),
                    kind,
                    t.x,
                    t.y,
                    t.sigma_px,
                    t.radius_px,
                    t.confidence
                ));
            }
        }
        s
    }
}

/// Quotes a CSV field when it holds a comma, quote or line break (RFC 4180).
fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// Merges detection outputs (e.g. of shards) into one, sorted by image path. `names` name the
/// outputs in errors (same length as `outputs`; missing names are replaced by the index).
///
/// # Errors
/// [`BatchError::DuplicateImage`] when an image path appears in two outputs.
pub fn merge_outputs(
    outputs: Vec<DetectionOutput>,
    names: &[String],
) -> Result<DetectionOutput, BatchError> {
    let mut seen: std::collections::HashMap<String, usize> = std::collections::HashMap::new();
    let name = |k: usize| names.get(k).cloned().unwrap_or_else(|| format!("#{k}"));
    let mut images = Vec::new();
    for (k, out) in outputs.into_iter().enumerate() {
        for img in out.images {
            if let Some(&first) = seen.get(&img.path) {
                return Err(BatchError::DuplicateImage {
                    image: img.path,
                    first: name(first),
                    second: name(k),
                });
            }
            seen.insert(img.path.clone(), k);
            images.push(img);
        }
    }
    images.sort_by(|a, b| a.path.cmp(&b.path));
    Ok(DetectionOutput { images })
}
