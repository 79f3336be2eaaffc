//! The memory-lean detection path (issue 4, deliverable 7): JPEG decoded straight to 8-bit
//! luma, grey images kept at their bit depth, and the detector on `u8` / `u16` / `f32` images.
//!
//! References: the `image` crate's own RGB decoding (an independent JPEG path) with the luma
//! formula written out here; the detector's `f32` path (the historical input type) for the
//! narrow types; analytic dot positions for the band boundaries of the candidate stage.

use boresight::detect::batch::{load_gray_bytes, load_image_bytes};
use boresight::detect::{
    detect_coded_targets, CodeBook, DetectOptions, Detection, DetectionKind, GrayImage,
    GrayImageAny, ImageView,
};
use boresight::targets::Family;
use std::path::Path;

fn photo_bytes() -> Vec<u8> {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/coded_targets_real/in.jpg"
    );
    std::fs::read(path).expect("in.jpg")
}

fn aicon_opts() -> DetectOptions {
    DetectOptions {
        codebook: Some(CodeBook::from_family(Family::Aicon14)),
        min_dot_radius_px: 2.5,
        min_contrast: 8.0,
        ..DetectOptions::default()
    }
}

fn coded(d: &[Detection]) -> Vec<&Detection> {
    d.iter()
        .filter(|t| t.kind == DetectionKind::Coded)
        .collect()
}

/// JPEG files decode to their 8-bit luma channel: the same size as the `image` crate's RGB
/// decoding and, against BT.601 luma of that RGB (0.299 R + 0.587 G + 0.114 B), within the
/// round trip's rounding and chroma-upsampling differences.
#[test]
fn jpeg_decodes_straight_to_8bit_luma() {
    let bytes = photo_bytes();
    let g = load_gray_bytes(&bytes, Path::new("in.jpg")).expect("decode");
    let GrayImageAny::U8(g) = g.gray else {
        panic!("a JPEG must decode to u8");
    };
    let rgb = image::load_from_memory(&bytes).expect("image").to_rgb8();
    assert_eq!(
        (g.width(), g.height()),
        (rgb.width() as usize, rgb.height() as usize)
    );
    let mut sum = 0.0;
    let mut worst = 0.0f64;
    for (p, &y) in rgb.pixels().zip(g.data()) {
        let l = 0.299 * f64::from(p[0]) + 0.587 * f64::from(p[1]) + 0.114 * f64::from(p[2]);
        let d = (l - f64::from(y)).abs();
        sum += d;
        worst = worst.max(d);
    }
    let mean = sum / g.data().len() as f64;
    eprintln!("JPEG luma vs BT.601 of RGB: mean |d| {mean:.3} DN, worst {worst:.2} DN");
    assert!(mean < 1.0, "mean difference {mean} DN");
    assert!(worst < 12.0, "worst difference {worst} DN");
}

/// PNG grey images keep their depth (8 → `u8` with the same bytes, 16 → `u16` with the same
/// values); colour PNGs become Rec. 709 luma rounded to the sample type.
#[test]
fn png_keeps_its_bit_depth() {
    let (w, h) = (37u32, 23u32);
    let encode = |img: image::DynamicImage| {
        let mut buf = std::io::Cursor::new(Vec::new());
        img.write_to(&mut buf, image::ImageFormat::Png)
            .expect("png");
        buf.into_inner()
    };
    let v16 = |x: u32, y: u32| ((x * 1777 + y * 911) % 65536) as u16;
    let g16 = image::ImageBuffer::from_fn(w, h, |x, y| image::Luma([v16(x, y)]));
    let loaded = load_gray_bytes(
        &encode(image::DynamicImage::ImageLuma16(g16)),
        Path::new("a"),
    )
    .expect("decode");
    let GrayImageAny::U16(g) = &loaded.gray else {
        panic!("16-bit grey must stay u16");
    };
    assert_eq!(g.get(5, 7), Some(f32::from(v16(5, 7)) / 257.0));
    assert_eq!(g.data()[7 * w as usize + 5], v16(5, 7));

    let g8 = image::ImageBuffer::from_fn(w, h, |x, y| image::Luma([((x * 7 + y * 3) % 256) as u8]));
    let loaded = load_gray_bytes(
        &encode(image::DynamicImage::ImageLuma8(g8.clone())),
        Path::new("b"),
    )
    .expect("decode");
    let GrayImageAny::U8(g) = &loaded.gray else {
        panic!("8-bit grey must stay u8");
    };
    assert_eq!(g.data(), g8.as_raw().as_slice());

    let c = |x: u32, y: u32| {
        [
            (x * 5 % 256) as u8,
            (y * 11 % 256) as u8,
            ((x + y) * 3 % 256) as u8,
        ]
    };
    let rgb = image::ImageBuffer::from_fn(w, h, |x, y| image::Rgb(c(x, y)));
    let loaded = load_gray_bytes(&encode(image::DynamicImage::ImageRgb8(rgb)), Path::new("c"))
        .expect("decode");
    let GrayImageAny::U8(g) = &loaded.gray else {
        panic!("8-bit colour must become u8");
    };
    for (x, y) in [(0, 0), (3, 4), (36, 22), (17, 9)] {
        let p = c(x, y);
        let l = 0.2126 * f64::from(p[0]) + 0.7152 * f64::from(p[1]) + 0.0722 * f64::from(p[2]);
        let got = f64::from(g.data()[(y * w + x) as usize]);
        assert!((got - l).abs() <= 0.5 + 1e-9, "({x}, {y}): {got} vs {l}");
    }
}

/// Truncated, empty and corrupt files still give a clear error on the lean path.
#[test]
fn lean_loader_reports_bad_files() {
    let bytes = photo_bytes();
    let cut = &bytes[..bytes.len() / 2];
    let e = load_gray_bytes(cut, Path::new("cut.jpg")).expect_err("truncated");
    assert!(e.to_string().contains("cut.jpg"), "{e}");
    assert!(load_gray_bytes(&[], Path::new("e.jpg")).is_err());
    assert!(load_gray_bytes(b"not an image at all", Path::new("x.png")).is_err());
}

/// The detector gives bit-identical results on a `u8` image and on its exact `f32` copy, and
/// the same (to float rounding) on the `u16` image of the same values × 257.
#[test]
fn u8_u16_and_f32_inputs_give_the_same_detections() {
    let bytes = photo_bytes();
    let GrayImageAny::U8(g8) = load_gray_bytes(&bytes, Path::new("in.jpg"))
        .expect("decode")
        .gray
    else {
        panic!("u8");
    };
    let o = aicon_opts();
    let r8 = detect_coded_targets(&g8, &o).expect("u8");
    let r32 = detect_coded_targets(&g8.to_f32(), &o).expect("f32");
    assert_eq!(r8, r32, "u8 and f32 paths differ");
    assert!(
        coded(&r8.targets).len() >= 10,
        "too few coded targets on the photo"
    );
    let v16: Vec<u16> = g8.data().iter().map(|&v| u16::from(v) * 257).collect();
    let g16 = GrayImage::new(g8.width(), g8.height(), v16).expect("u16");
    let r16 = detect_coded_targets(&g16, &o).expect("u16");
    let (a, b) = (coded(&r8.targets), coded(&r16.targets));
    assert_eq!(a.len(), b.len());
    for (p, q) in a.iter().zip(&b) {
        assert_eq!(p.id, q.id);
        assert!(
            (p.x - q.x).abs() < 1e-3 && (p.y - q.y).abs() < 1e-3,
            "{p:?} vs {q:?}"
        );
    }
    // A borrowed u8 buffer with padding copies into the same image.
    let (w, h) = (g8.width(), g8.height());
    let stride = w + 5;
    let mut padded = vec![0u8; stride * h];
    for y in 0..h {
        padded[y * stride..y * stride + w].copy_from_slice(g8.row(y));
    }
    let view = ImageView::U8 {
        data: &padded,
        width: w,
        height: h,
        stride,
    };
    assert_eq!(
        view.to_gray_any().expect("view"),
        GrayImageAny::U8(g8.clone())
    );
}

/// The 8-bit luma path finds the same coded targets as the historical RGB → `f32` path on the
/// real photo, with centres within a few hundredths of a pixel (the grey conversions differ:
/// the file's BT.601 luma against Rec. 709 luma of the decoded RGB).
#[test]
fn luma_path_agrees_with_the_rgb_path_on_the_photo() {
    let bytes = photo_bytes();
    let lean = load_gray_bytes(&bytes, Path::new("in.jpg")).expect("lean");
    let full = load_image_bytes(&bytes, Path::new("in.jpg")).expect("full");
    let o = aicon_opts();
    let GrayImageAny::U8(g8) = &lean.gray else {
        panic!("u8");
    };
    let a = detect_coded_targets(g8, &o).expect("u8");
    let b = detect_coded_targets(&full.gray, &o).expect("f32");
    let (a, b) = (coded(&a.targets), coded(&b.targets));
    eprintln!("coded: luma path {}, RGB path {}", a.len(), b.len());
    assert!(a.len() >= 10 && b.len() >= 10);
    let mut matched = 0;
    for p in &a {
        if let Some(q) = b.iter().find(|q| (q.x - p.x).hypot(q.y - p.y) < 1.0) {
            assert_eq!(p.id, q.id, "different ids at ({}, {})", p.x, p.y);
            let d = (q.x - p.x).hypot(q.y - p.y);
            eprintln!("id {:?}: {d:.4} px", p.id);
            assert!(d < 0.06, "id {:?}: centres {d} px apart", p.id);
            matched += 1;
        }
    }
    assert!(
        matched + 1 >= a.len().max(b.len()),
        "only {matched} matched"
    );
}

/// Renders anti-aliased dark discs (16 × 16 subsamples per edge pixel) on a grey background.
fn discs(w: usize, h: usize, dots: &[(f64, f64, f64)]) -> GrayImage<u8> {
    let mut data = vec![210u8; w * h];
    for &(cx, cy, r) in dots {
        let (x0, x1) = ((cx - r - 1.0) as usize, (cx + r + 2.0) as usize);
        let (y0, y1) = ((cy - r - 1.0) as usize, (cy + r + 2.0) as usize);
        for y in y0..y1.min(h) {
            for x in x0..x1.min(w) {
                let mut inside = 0;
                for sy in 0..16 {
                    for sx in 0..16 {
                        let px = x as f64 - 0.5 + (f64::from(sx) + 0.5) / 16.0;
                        let py = y as f64 - 0.5 + (f64::from(sy) + 0.5) / 16.0;
                        if (px - cx).powi(2) + (py - cy).powi(2) <= r * r {
                            inside += 1;
                        }
                    }
                }
                let f = f64::from(inside) / 256.0;
                data[y * w + x] = (210.0 - f * 170.0).round() as u8;
            }
        }
    }
    GrayImage::new(w, h, data).expect("sizes")
}

/// Dots straddling the candidate stage's band boundaries (every 512 rows) are found once each,
/// at their true centres.
#[test]
fn dots_across_band_boundaries_are_found_once() {
    let (w, h) = (260usize, 1700usize);
    let mut truth = Vec::new();
    for (k, yb) in [512.0f64, 1024.0, 1536.0].iter().enumerate() {
        for (j, dy) in [-6.3, -0.5, 0.0, 0.37, 5.9].iter().enumerate() {
            let r = 5.0 + 1.7 * j as f64 + k as f64;
            truth.push((
                30.0 + 45.0 * j as f64 + 0.29 * k as f64,
                yb + dy * (1.0 + j as f64 * 0.2),
                r,
            ));
        }
    }
    let img = discs(w, h, &truth);
    let o = DetectOptions::default();
    let res = detect_coded_targets(&img, &o).expect("detect");
    assert_eq!(res.targets.len(), truth.len(), "{:?}", res.targets);
    for &(x, y, r) in &truth {
        let near: Vec<_> = res
            .targets
            .iter()
            .filter(|d| (d.x - x).hypot(d.y - y) < 2.0)
            .collect();
        assert_eq!(
            near.len(),
            1,
            "dot at ({x}, {y}) found {} times",
            near.len()
        );
        let d = (near[0].x - x).hypot(near[0].y - y);
        assert!(d < 0.03, "dot at ({x}, {y}) r {r}: {d} px off");
    }
}
