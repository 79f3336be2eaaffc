//! Overlay images for a person to check detections: the image in grey, each detection with its
//! fitted ellipse (or a cross for chessboard corners), centre and id, and each rejected
//! candidate with a red cross and its reason, in a small built-in 5 × 7 bitmap font.
//!
//! Colours: green = coded target (label: id), cyan = uncoded dot (no label), magenta =
//! chessboard corner (label: corner index), red = rejected candidate, labelled with its
//! [`RejectReason`]: `edge` (bad edge fit), `border` (border cut), `contrast` (low
//! contrast), `gap` (gap not clean), `quiet` (quiet zone not clean), `sector` (ambiguous
//! sector), `unknown` (unknown code), `occluded` (partial occlusion of the ring), `nocodebook`. Images smaller than 1000 px are
//! enlarged by an integer factor (nearest neighbour) so that labels stay legible; overlay
//! coordinates are `(x + ½)·k − ½` for image coordinates `x` (OpenCV convention).
//!
//! Memory: the overlay is drawn as one byte per output pixel, an index into a 210-colour
//! palette (the dimmed grey levels 0–204 and the five drawing colours), and written as an
//! indexed-colour PNG ([`write_overlay`]): about the size of an 8-bit image plus the
//! compressed PNG, instead of 3 bytes per pixel for an RGB buffer. [`render_overlay`] expands
//! the same drawing to RGB (identical pixels).

use super::{Detection, DetectionKind, DetectionResult, GrayImage, Pixel, RejectReason};
use image::{Luma, Rgb, RgbImage};
use imageproc::drawing::{draw_filled_rect_mut, draw_line_segment_mut};
use imageproc::rect::Rect;
use std::path::Path;

/// The drawing canvas: palette indices ([`PALETTE`]).
type IndexImage = image::ImageBuffer<Luma<u8>, Vec<u8>>;

/// Palette index of the brightest dimmed grey level (255 · 0.8).
const GREY_MAX: u8 = 204;
const GREEN: Luma<u8> = Luma([GREY_MAX + 1]);
const CYAN: Luma<u8> = Luma([GREY_MAX + 2]);
const MAGENTA: Luma<u8> = Luma([GREY_MAX + 3]);
const RED: Luma<u8> = Luma([GREY_MAX + 4]);
const BLACK: Luma<u8> = Luma([GREY_MAX + 5]);
/// The RGB colours of the drawing indices `GREY_MAX + 1 ..`.
const COLOURS: [[u8; 3]; 5] = [
    [40, 230, 40],
    [40, 220, 255],
    [255, 60, 255],
    [255, 40, 40],
    [0, 0, 0],
];

/// The RGB colour of palette index `i`: grey `i` for `i ≤ 204`, then the drawing colours.
fn palette_rgb(i: u8) -> [u8; 3] {
    if i <= GREY_MAX {
        [i, i, i]
    } else {
        COLOURS[usize::from(i - GREY_MAX - 1).min(COLOURS.len() - 1)]
    }
}

/// 5 × 7 glyph rows of `c` ([`crate::font::glyph_5x7`]); a question mark for characters
/// without a glyph.
fn glyph(c: char) -> [u8; 7] {
    crate::font::glyph_5x7(c).unwrap_or([0x0E, 0x11, 0x01, 0x02, 0x04, 0, 0x04])
}

/// Draws `text` with its top-left corner at (x, y), glyph pixels `s` × `s`, on a black box.
fn draw_text(img: &mut IndexImage, x: i32, y: i32, s: i32, text: &str, colour: Luma<u8>) {
    let n = text.chars().count() as i32;
    if n == 0 {
        return;
    }
    let (w, h) = ((6 * n + 1) * s, 9 * s);
    draw_filled_rect_mut(
        img,
        Rect::at(x - s, y - s).of_size(w as u32, h as u32),
        BLACK,
    );
    for (k, c) in text.chars().enumerate() {
        let g = glyph(c);
        for (row, bits) in g.iter().enumerate() {
            for col in 0..5 {
                if bits & (0x10 >> col) != 0 {
                    let px = x + (6 * k as i32 + col) * s;
                    let py = y + row as i32 * s;
                    draw_filled_rect_mut(img, Rect::at(px, py).of_size(s as u32, s as u32), colour);
                }
            }
        }
    }
}

fn line(img: &mut IndexImage, a: (f32, f32), b: (f32, f32), t: i32, colour: Luma<u8>) {
    for o in 0..t {
        let d = (o - t / 2) as f32;
        draw_line_segment_mut(img, (a.0 + d, a.1), (b.0 + d, b.1), colour);
        if o != t / 2 {
            draw_line_segment_mut(img, (a.0, a.1 + d), (b.0, b.1 + d), colour);
        }
    }
}

fn cross(img: &mut IndexImage, c: (f32, f32), r: f32, t: i32, colour: Luma<u8>) {
    line(img, (c.0 - r, c.1 - r), (c.0 + r, c.1 + r), t, colour);
    line(img, (c.0 - r, c.1 + r), (c.0 + r, c.1 - r), t, colour);
}

/// The short label of a reason drawn in overlays.
fn short_reason(r: RejectReason) -> &'static str {
    match r {
        RejectReason::BadEdgeFit => "edge",
        RejectReason::BorderCut => "border",
        RejectReason::LowContrast => "contrast",
        RejectReason::GapNotClean => "gap",
        RejectReason::QuietZoneNotClean => "quiet",
        RejectReason::AmbiguousSector => "sector",
        RejectReason::UnknownCode => "unknown",
        RejectReason::PartialOcclusion => "occluded",
        RejectReason::SectorCountMismatch => "other family",
        RejectReason::OffGridTransition => "off grid",
        RejectReason::AmbiguousSectorCount => "sector count?",
        RejectReason::NoCodeBook => "nocodebook",
    }
}

/// Renders the overlay of `result` on `img` as RGB (see the module documentation for the
/// legend); the same pixels as the PNG of [`write_overlay`].
#[must_use]
pub fn render_overlay<P: Pixel>(img: &GrayImage<P>, result: &DetectionResult) -> RgbImage {
    let index = render_index(img, result);
    let mut out = RgbImage::new(index.width(), index.height());
    for (o, i) in out.pixels_mut().zip(index.as_raw()) {
        *o = Rgb(palette_rgb(*i));
    }
    out
}

/// The overlay as palette indices, one byte per output pixel.
fn render_index<P: Pixel>(img: &GrayImage<P>, result: &DetectionResult) -> IndexImage {
    let (w, h) = (img.width(), img.height());
    let k = (1000 / w.max(h).max(1)).clamp(1, 4);
    let mut out = IndexImage::new((w * k) as u32, (h * k) as u32);
    let data = img.data();
    for (y, row) in out.chunks_exact_mut(w * k).enumerate() {
        let src = &data[(y / k) * w..(y / k + 1) * w];
        for (x, p) in row.iter_mut().enumerate() {
            // Dimmed a little so that the drawing stands out on white paper.
            *p = (src[x / k].to_f32().clamp(0.0, 255.0) * 0.8) as u8;
        }
    }
    let big = w.max(h) * k;
    let s = (big / 1500).max(1) as i32;
    let t = (s / 2).max(1);
    let kf = k as f64;
    let map = |x: f64, y: f64| (((x + 0.5) * kf - 0.5) as f32, ((y + 0.5) * kf - 0.5) as f32);
    for r in &result.rejected {
        let c = map(r.x, r.y);
        cross(&mut out, c, 3.0 * s as f32, t, RED);
        draw_text(
            &mut out,
            c.0 as i32 + 3 * s,
            c.1 as i32 + 2 * s,
            s,
            short_reason(r.reason),
            RED,
        );
    }
    for d in &result.targets {
        draw_detection(&mut out, d, &map, s, t);
    }
    out
}

fn draw_detection(
    out: &mut IndexImage,
    d: &Detection,
    map: &dyn Fn(f64, f64) -> (f32, f32),
    s: i32,
    t: i32,
) {
    let colour = match d.kind {
        DetectionKind::Coded => GREEN,
        DetectionKind::Uncoded => CYAN,
        DetectionKind::Chessboard | DetectionKind::Groundmark => MAGENTA,
    };
    let c = map(d.x, d.y);
    let label = match (d.kind, d.id) {
        (DetectionKind::Uncoded, None) => String::new(),
        (_, Some(id)) => id.to_string(),
        (_, None) => "?".to_string(),
    };
    if let Some(e) = &d.ellipse {
        let n = 64;
        let pts: Vec<(f32, f32)> = (0..=n)
            .map(|i| {
                let (x, y) = e.point(std::f64::consts::TAU * f64::from(i) / f64::from(n));
                map(x, y)
            })
            .collect();
        for p in pts.windows(2) {
            line(out, p[0], p[1], t, colour);
        }
    }
    cross(out, c, 2.0 * s as f32, 1, colour);
    let top = map(d.x, d.y - d.ellipse.map_or(0.0, |e| e.semi_major_px)).1;
    let top = top.min(c.1 - 3.0 * s as f32) as i32;
    draw_text(out, c.0 as i32 + 2 * s, top - 9 * s, s, &label, colour);
}

/// Renders and writes the overlay as an indexed-colour PNG (8-bit palette, see the module
/// documentation) to `path` atomically ([`crate::io_util::write_atomic`]).
///
/// # Errors
/// A message naming `path` when encoding or writing fails or `path` exists and `force` is
/// false.
pub fn write_overlay<P: Pixel>(
    path: &Path,
    img: &GrayImage<P>,
    result: &DetectionResult,
    force: bool,
) -> Result<(), String> {
    let index = render_index(img, result);
    let fail = |e: png::EncodingError| format!("overlay {}: {e}", path.display());
    let mut bytes = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut bytes, index.width(), index.height());
        enc.set_color(png::ColorType::Indexed);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_palette(
            (0..=GREY_MAX + COLOURS.len() as u8)
                .flat_map(palette_rgb)
                .collect::<Vec<u8>>(),
        );
        let mut wr = enc.write_header().map_err(fail)?;
        wr.write_image_data(index.as_raw()).map_err(fail)?;
        wr.finish().map_err(fail)?;
    }
    drop(index);
    crate::io_util::write_atomic(path, &bytes, force).map_err(|e| format!("overlay: {e}"))
}
