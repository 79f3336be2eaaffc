//! Streaming decoders of PNG and TIFF files straight to grey of the file's bit depth, without
//! a full-size colour buffer: PNG row by row (the `png` crate's [`png::Reader::next_row`]),
//! TIFF strip by strip or tile by tile (the `tiff` crate's [`tiff::decoder::Decoder::read_chunk`]).
//!
//! Each decoded row is converted at once: grey (and grey + alpha) files keep their first
//! channel, colour files (RGB, RGBA; PNG palettes expanded to RGB(A) by the `png` crate) become
//! the requested [`Channel`] in the sample type of the file (`u8` for 8-bit and lower bit
//! depths, `u16` for 16-bit data, alpha ignored): Rec. 709 luma
//! `(2126 R + 7152 G + 722 B + 5000) / 10000` in integer arithmetic, rounded, by default, or one
//! colour sample, or the rounded mean `(R + G + B + 1) / 3`: exactly
//! [`super::gray_any_from_dynamic_channel`] of the `image` crate's full decode.
//! 16-bit PNG samples are big-endian in the file; TIFF byte order (`II`/`MM`) is handled by the
//! `tiff` crate. Peak memory: the grey output plus one row (PNG) or one strip/tile (TIFF) of
//! decoded samples and the decoders' own buffers; a TIFF written as a single strip therefore
//! still decodes that strip whole.
//!
//! Files these decoders do not handle (interlaced PNG, floating-point, planar, palette, CMYK or
//! YCbCr TIFF) return `Ok(None)`, and the caller decodes them through the `image` crate.

use super::super::exif::{read_exif_from_bytes, ImageExif};
use super::super::{GrayImage, GrayImageAny};
use super::{channel_int, Channel, MAX_DECODE_BYTES};
use std::io::{BufRead, Read, Seek};

/// The container of an image file from its first bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Container {
    /// PNG signature.
    Png,
    /// TIFF or BigTIFF header, either byte order.
    Tiff,
    /// Anything else (JPEG, unknown).
    Other,
}

/// Classifies a file by its first (up to 8) bytes.
pub(super) fn sniff(head: &[u8]) -> Container {
    if head.starts_with(b"\x89PNG\r\n\x1a\n") {
        Container::Png
    } else if head.starts_with(b"II*\0")
        || head.starts_with(b"MM\0*")
        || head.starts_with(b"II+\0")
        || head.starts_with(b"MM\0+")
    {
        Container::Tiff
    } else {
        Container::Other
    }
}

/// An integer sample type of the grey output.
trait Sample: Copy + Default + Into<u32> {
    /// From a value known to fit (a luma of samples of this type).
    fn from_u32(v: u32) -> Self;
}

impl Sample for u8 {
    fn from_u32(v: u32) -> Self {
        v.min(255) as u8
    }
}

impl Sample for u16 {
    fn from_u32(v: u32) -> Self {
        v.min(65535) as u16
    }
}

/// Converts one row of `channels`-interleaved samples to grey (colour files: `channel`) into
/// `out` (see the module documentation): as many pixels as both hold (a row is never shorter
/// than `out` here). Grey rows are copied; the others are walked pixel by pixel.
fn gray_row<T: Sample>(samples: &[T], channels: usize, channel: Channel, out: &mut [T]) {
    match channels {
        0 => {}
        1 => {
            let n = out.len().min(samples.len());
            out[..n].copy_from_slice(&samples[..n]);
        }
        2 => {
            for (o, px) in out.iter_mut().zip(samples.chunks_exact(2)) {
                *o = px[0];
            }
        }
        _ => {
            for (o, px) in out.iter_mut().zip(samples.chunks_exact(channels)) {
                *o = T::from_u32(channel_int(&px[..3], channel));
            }
        }
    }
}

/// A message for a `tiff` error while reading `what`; an early end of the file says so.
fn tiff_msg(what: &str, e: tiff::TiffError) -> String {
    match e {
        tiff::TiffError::IoError(io) if io.kind() == std::io::ErrorKind::UnexpectedEof => {
            format!("TIFF {what}: the file ends early (truncated)")
        }
        e => format!("TIFF {what}: {e}"),
    }
}

/// A message for a `png` error while reading `what`; an early end of the file says so.
fn png_msg(what: &str, e: png::DecodingError) -> String {
    match e {
        png::DecodingError::IoError(io) if io.kind() == std::io::ErrorKind::UnexpectedEof => {
            format!("PNG {what}: the file ends early (truncated)")
        }
        e => format!("PNG {what}: {e}"),
    }
}

/// Checks that a `w × h` grey image of `bytes_per_sample` fits the decode limit.
fn check_size(w: usize, h: usize, bytes_per_sample: usize) -> Result<(), String> {
    let n = w
        .checked_mul(h)
        .and_then(|n| n.checked_mul(bytes_per_sample))
        .ok_or("image too large")?;
    if w == 0 || h == 0 {
        return Err(format!("image of {w}x{h} px"));
    }
    if n as u64 > MAX_DECODE_BYTES {
        return Err(format!(
            "{w}x{h} px image needs {n} bytes, above the limit of {MAX_DECODE_BYTES}"
        ));
    }
    Ok(())
}

/// Decodes a PNG stream to grey row by row (see the module documentation); `Ok(None)` for
/// an interlaced PNG. The flag is true for a colour file (`channel` applied).
///
/// # Errors
/// The decoder's message for corrupt or truncated data, or a size above
/// [`MAX_DECODE_BYTES`].
pub(super) fn decode_png<R: BufRead + Seek>(
    r: R,
    channel: Channel,
) -> Result<Option<(GrayImageAny, ImageExif, bool)>, String> {
    let mut dec = png::Decoder::new_with_limits(
        r,
        png::Limits {
            bytes: MAX_DECODE_BYTES as usize,
        },
    );
    dec.set_transformations(png::Transformations::EXPAND);
    let mut reader = dec.read_info().map_err(|e| png_msg("header", e))?;
    let info = reader.info();
    if info.interlaced {
        return Ok(None);
    }
    let (w, h) = (info.width as usize, info.height as usize);
    let exif = info
        .exif_metadata
        .as_deref()
        .map(read_exif_from_bytes)
        .unwrap_or_default();
    let (colour, depth) = reader.output_color_type();
    let channels = colour.samples();
    let gray = match depth {
        png::BitDepth::Sixteen => {
            check_size(w, h, 2)?;
            let mut out = vec![0u16; w * h];
            // One row of native-endian samples, reused.
            let mut samples: Vec<u16> = Vec::new();
            for (y, row_out) in out.chunks_exact_mut(w).enumerate() {
                let row = match reader.next_row() {
                    Ok(Some(row)) => row,
                    Ok(None) => return Err(format!("PNG image data ends after row {y} of {h}")),
                    Err(e) => return Err(png_msg(&format!("row {y} of {h}"), e)),
                };
                samples.clear();
                samples.extend(
                    row.data()
                        .chunks_exact(2)
                        .map(|b| u16::from_be_bytes([b[0], b[1]])),
                );
                gray_row(&samples, channels, channel, row_out);
            }
            GrayImage::new(w, h, out).map(GrayImageAny::U16)
        }
        _ => {
            // EXPAND turns 1-, 2- and 4-bit data into 8-bit samples.
            check_size(w, h, 1)?;
            let mut out = vec![0u8; w * h];
            for (y, row_out) in out.chunks_exact_mut(w).enumerate() {
                let row = match reader.next_row() {
                    Ok(Some(row)) => row,
                    Ok(None) => return Err(format!("PNG image data ends after row {y} of {h}")),
                    Err(e) => return Err(png_msg(&format!("row {y} of {h}"), e)),
                };
                gray_row(row.data(), channels, channel, row_out);
            }
            GrayImage::new(w, h, out).map(GrayImageAny::U8)
        }
    }
    .map_err(|e| e.to_string())?;
    Ok(Some((gray, exif, channels >= 3)))
}

/// The EXIF fields of the current TIFF directory and its EXIF sub-directory, re-encoded as a
/// small TIFF block and read with [`read_exif_from_bytes`] (the file itself is never read
/// whole). Unreadable tags are left out: metadata never makes an image fail.
fn tiff_exif<R: Read + Seek>(dec: &mut tiff::decoder::Decoder<R>) -> ImageExif {
    use exif::{Context, Field, In, Rational, Tag, Value};
    use tiff::decoder::ifd::Value as TV;
    use tiff::tags::Tag as TT;
    fn to_exif(v: TV) -> Option<Value> {
        match v {
            TV::Ascii(s) => Some(Value::Ascii(vec![s.into_bytes()])),
            TV::Rational(n, d) => Some(Value::Rational(vec![Rational { num: n, denom: d }])),
            TV::List(l) => match l.into_iter().next()? {
                TV::Rational(n, d) => Some(Value::Rational(vec![Rational { num: n, denom: d }])),
                TV::Ascii(s) => Some(Value::Ascii(vec![s.into_bytes()])),
                _ => None,
            },
            _ => None,
        }
    }
    let mut fields = Vec::new();
    for tag in [Tag::Make, Tag::Model] {
        if let Ok(Some(v)) = dec.find_tag(TT::Unknown(tag.number())) {
            if let Some(value) = to_exif(v) {
                fields.push(Field {
                    tag,
                    ifd_num: In::PRIMARY,
                    value,
                });
            }
        }
    }
    let sub = dec
        .find_tag(TT::ExifDirectory)
        .ok()
        .flatten()
        .and_then(|v| v.into_ifd_pointer().ok())
        .and_then(|p| dec.read_directory(p).ok());
    if let Some(dir) = sub {
        let mut tags = dec.read_directory_tags(&dir);
        for tag in [
            Tag::DateTimeOriginal,
            Tag::SubSecTimeOriginal,
            Tag::OffsetTimeOriginal,
            Tag::FocalLength,
            Tag::BodySerialNumber,
        ] {
            debug_assert_eq!(tag.context(), Context::Exif);
            if let Ok(Some(v)) = tags.find_tag(TT::Unknown(tag.number())) {
                if let Some(value) = to_exif(v) {
                    fields.push(Field {
                        tag,
                        ifd_num: In::PRIMARY,
                        value,
                    });
                }
            }
        }
    }
    if fields.is_empty() {
        return ImageExif::default();
    }
    let mut writer = exif::experimental::Writer::new();
    for f in &fields {
        writer.push_field(f);
    }
    let mut buf = std::io::Cursor::new(Vec::new());
    match writer.write(&mut buf, true) {
        Ok(()) => read_exif_from_bytes(buf.get_ref()),
        Err(_) => ImageExif::default(),
    }
}

/// Decodes a TIFF stream (its first image) to grey strip by strip or tile by tile (see the
/// module documentation); `Ok(None)` for layouts left to the `image` crate. The flag is true
/// for a colour file (`channel` applied).
///
/// # Errors
/// The decoder's message for corrupt or truncated data, or a size above
/// [`MAX_DECODE_BYTES`].
pub(super) fn decode_tiff<R: Read + Seek>(
    r: R,
    channel: Channel,
) -> Result<Option<(GrayImageAny, ImageExif, bool)>, String> {
    use tiff::decoder::{ChunkType, DecodingResult};
    use tiff::tags::Tag as TT;
    use tiff::ColorType as C;
    let mut limits = tiff::decoder::Limits::default();
    limits.decoding_buffer_size = MAX_DECODE_BYTES as usize;
    let mut dec = tiff::decoder::Decoder::new(r)
        .map_err(|e| tiff_msg("header or directory", e))?
        .with_limits(limits);
    let (w, h) = dec.dimensions().map_err(|e| tiff_msg("size", e))?;
    let (w, h) = (w as usize, h as usize);
    let (channels, bits) = match dec.colortype().map_err(|e| tiff_msg("colour type", e))? {
        C::Gray(b) => (1, b),
        C::GrayA(b) => (2, b),
        C::RGB(b) => (3, b),
        C::RGBA(b) => (4, b),
        _ => return Ok(None),
    };
    let planar = dec
        .find_tag_unsigned::<u16>(TT::PlanarConfiguration)
        .map_err(|e| tiff_msg("planar configuration", e))?
        .unwrap_or(1);
    let float = dec
        .find_tag_unsigned_vec::<u16>(TT::SampleFormat)
        .ok()
        .flatten()
        .is_some_and(|v| v.iter().any(|&f| f != 1));
    if planar != 1 || float || !(bits == 8 || bits == 16) {
        return Ok(None);
    }
    check_size(w, h, usize::from(bits / 8))?;
    let exif = tiff_exif(&mut dec);
    let chunks = match dec.get_chunk_type() {
        ChunkType::Strip => dec.strip_count(),
        ChunkType::Tile => dec.tile_count(),
    }
    .map_err(|e| tiff_msg("strip or tile count", e))?;
    let (cw, ch) = dec.chunk_dimensions();
    let (cw, ch) = (cw as usize, ch as usize);
    if cw == 0 || ch == 0 {
        return Err("TIFF strip or tile of zero size".into());
    }
    let across = w.div_ceil(cw);
    let mut out8 = if bits == 8 {
        vec![0u8; w * h]
    } else {
        Vec::new()
    };
    let mut out16 = if bits == 16 {
        vec![0u16; w * h]
    } else {
        Vec::new()
    };
    for index in 0..chunks {
        let (dw, dh) = dec.chunk_data_dimensions(index);
        let (dw, dh) = (dw as usize, dh as usize);
        let (x0, y0) = (
            (index as usize % across) * cw,
            (index as usize / across) * ch,
        );
        if x0 + dw > w || y0 + dh > h || dw == 0 {
            return Err(format!("TIFF strip or tile {index} lies outside the image"));
        }
        let data = dec
            .read_chunk(index)
            .map_err(|e| tiff_msg(&format!("strip or tile {index} of {chunks}"), e))?;
        let row_len = dw * channels;
        match data {
            DecodingResult::U8(v) if bits == 8 => {
                for (r, src) in v.chunks_exact(row_len).take(dh).enumerate() {
                    let o = (y0 + r) * w + x0;
                    gray_row(src, channels, channel, &mut out8[o..o + dw]);
                }
            }
            DecodingResult::U16(v) if bits == 16 => {
                for (r, src) in v.chunks_exact(row_len).take(dh).enumerate() {
                    let o = (y0 + r) * w + x0;
                    gray_row(src, channels, channel, &mut out16[o..o + dw]);
                }
            }
            _ => {
                return Err(format!(
                    "TIFF strip or tile {index}: unexpected sample type"
                ))
            }
        }
    }
    let gray = if bits == 8 {
        GrayImage::new(w, h, out8).map(GrayImageAny::U8)
    } else {
        GrayImage::new(w, h, out16).map(GrayImageAny::U16)
    }
    .map_err(|e| e.to_string())?;
    Ok(Some((gray, exif, channels >= 3)))
}
