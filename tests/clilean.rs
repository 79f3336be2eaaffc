//! The lean memory path of `boresight detect` (issue 4, deliverables 1 and 7): PNG decoded row
//! by row and TIFF strip by strip or tile by tile straight to grey, equal to the `image`
//! crate's full decode converted the old way; the CLI's whole chain (labelling, ground marks,
//! chessboards, overlays) on the narrow image, equal to the `f32` API; per-file errors for
//! truncated files.
//!
//! References: the `image` crate's own decoders (`image::open`, which assembles TIFF chunks
//! itself and expands PNG rows in its own code), the project's old conversions
//! (`gray_any_from_dynamic`, `gray_from_dynamic`), the `f32` library functions, and big-endian
//! and tiled TIFF files written here by an independent minimal TIFF writer.

use super::cli_util::path_str as s;
use super::detect_cli::{check_per_file_errors, detect_json, repo, tiff_ifd};
use boresight::detect::batch::{
    detect_image_file_any, detect_image_file_post, gray_any_from_dynamic, gray_from_dynamic,
    load_gray, load_gray_bytes, BatchOptions,
};
use boresight::detect::ground::symmetry_centre;
use boresight::detect::overlay::{render_overlay, write_overlay};
use boresight::detect::{
    detect_chessboard, detect_coded_targets, ChessboardOptions, CodeBook, DetectOptions,
    DetectionResult, GrayImage, GrayImageAny, GrayImageF32,
};
use boresight::targets::Family;
use std::path::Path;

/// A colour test pattern with every 8-bit level, distinct channels and sharp edges.
fn rgb16_pattern(w: u32, h: u32) -> image::ImageBuffer<image::Rgb<u16>, Vec<u16>> {
    image::ImageBuffer::from_fn(w, h, |x, y| {
        let r = ((x * 977 + y * 131) % 65536) as u16;
        let g = ((x * 13 + y * 7919 + (x * y) % 4001) % 65536) as u16;
        let b = if (x / 9 + y / 7) % 2 == 0 {
            65535
        } else {
            (x * 3) as u16
        };
        image::Rgb([r, g, b])
    })
}

fn rgba16_pattern(w: u32, h: u32) -> image::ImageBuffer<image::Rgba<u16>, Vec<u16>> {
    let rgb = rgb16_pattern(w, h);
    image::ImageBuffer::from_fn(w, h, |x, y| {
        let p = rgb.get_pixel(x, y).0;
        image::Rgba([p[0], p[1], p[2], ((x * 101) % 65536) as u16])
    })
}

/// The decoded variants of the pattern for all the `image` colour types we write.
fn dynamic_variants(w: u32, h: u32) -> Vec<(&'static str, image::DynamicImage)> {
    use image::DynamicImage as D;
    let rgb16 = D::ImageRgb16(rgb16_pattern(w, h));
    let rgba16 = D::ImageRgba16(rgba16_pattern(w, h));
    vec![
        ("l8", D::ImageLuma8(rgb16.to_luma8())),
        ("la8", D::ImageLumaA8(rgba16.to_luma_alpha8())),
        ("rgb8", D::ImageRgb8(rgb16.to_rgb8())),
        ("rgba8", D::ImageRgba8(rgba16.to_rgba8())),
        ("l16", D::ImageLuma16(rgb16.to_luma16())),
        ("la16", D::ImageLumaA16(rgba16.to_luma_alpha16())),
        ("rgb16", rgb16),
        ("rgba16", rgba16),
    ]
}

/// Checks the streaming decode of `path` (from the file and from its bytes) against the
/// `image` crate's full decode: exactly `gray_any_from_dynamic` (same integer luma, rounded),
/// and within half an 8-bit level of the old `f32` conversion `gray_from_dynamic`.
fn check_against_image_crate(path: &Path, sixteen: bool) {
    let name = path.display().to_string();
    let streamed = load_gray(path)
        .unwrap_or_else(|e| panic!("{name}: {e}"))
        .gray;
    let bytes = std::fs::read(path).expect("read");
    let from_bytes = load_gray_bytes(&bytes, path).expect("bytes").gray;
    let full = image::open(path).unwrap_or_else(|e| panic!("{name}: {e}"));
    let f32_old = gray_from_dynamic(&full).expect("f32");
    let reference = gray_any_from_dynamic(full).expect("any");
    match (&streamed, sixteen) {
        (GrayImageAny::U16(_), true) | (GrayImageAny::U8(_), false) => {}
        (other, _) => panic!("{name}: decoded to the wrong sample type {:?}", kind(other)),
    }
    assert!(
        streamed == reference,
        "{name}: differs from the image crate"
    );
    assert!(from_bytes == reference, "{name}: bytes path differs");
    let narrow = streamed.clone().into_f32();
    assert_eq!(narrow.width(), f32_old.width());
    let worst = narrow
        .data()
        .iter()
        .zip(f32_old.data())
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    assert!(
        worst <= 0.5 + 1e-3,
        "{name}: {worst} DN from the f32 decode"
    );
}

fn kind(g: &GrayImageAny) -> &'static str {
    match g {
        GrayImageAny::U8(_) => "u8",
        GrayImageAny::U16(_) => "u16",
        GrayImageAny::F32(_) => "f32",
    }
}

/// PNG: grey, grey + alpha, RGB, RGBA at 8 and 16 bit (written by the `image` crate), and
/// palette, 4-bit and 1-bit grey (written with the `png` crate).
#[test]
fn png_rows_equal_the_image_crate_decode() {
    let dir = tempfile::tempdir().expect("tmp");
    let (w, h) = (203, 77);
    for (name, img) in dynamic_variants(w, h) {
        let p = dir.path().join(format!("{name}.png"));
        img.save(&p).expect("save");
        check_against_image_crate(&p, name.ends_with("16"));
    }
    // Palette (with a tRNS chunk, expanded to RGBA), 4-bit and 1-bit grey.
    let write = |name: &str, colour, depth, palette: Option<(Vec<u8>, Vec<u8>)>, data: &[u8]| {
        let p = dir.path().join(name);
        let f = std::io::BufWriter::new(std::fs::File::create(&p).expect("create"));
        let mut e = png::Encoder::new(f, w, h);
        e.set_color(colour);
        e.set_depth(depth);
        if let Some((plte, trns)) = palette {
            e.set_palette(plte);
            e.set_trns(trns);
        }
        let mut wr = e.write_header().expect("header");
        wr.write_image_data(data).expect("data");
        wr.finish().expect("finish");
        p
    };
    let plte: Vec<u8> = (0..=255u32)
        .flat_map(|i| [(i * 7 % 256) as u8, i as u8, (255 - i) as u8])
        .collect();
    let idx: Vec<u8> = (0..w * h).map(|i| (i * 31 % 256) as u8).collect();
    let p = write(
        "palette.png",
        png::ColorType::Indexed,
        png::BitDepth::Eight,
        Some((plte, vec![200, 100, 0])),
        &idx,
    );
    check_against_image_crate(&p, false);
    let row4 = w.div_ceil(2) as usize;
    let g4: Vec<u8> = (0..row4 * h as usize)
        .map(|i| (i * 37 % 256) as u8)
        .collect();
    let p = write(
        "grey4.png",
        png::ColorType::Grayscale,
        png::BitDepth::Four,
        None,
        &g4,
    );
    check_against_image_crate(&p, false);
    let row1 = w.div_ceil(8) as usize;
    let g1: Vec<u8> = (0..row1 * h as usize)
        .map(|i| (i * 73 % 256) as u8)
        .collect();
    let p = write(
        "grey1.png",
        png::ColorType::Grayscale,
        png::BitDepth::One,
        None,
        &g1,
    );
    check_against_image_crate(&p, false);
}

/// A minimal big-endian TIFF writer (uncompressed, chunky), independent of the `tiff` crate's
/// encoder: strips of `rows_per_strip` rows, or tiles of `tile` px (edge tiles padded). The
/// directory is written right after the header, before the image data, so a truncated file
/// keeps its directory and fails in the image data. `samples` are row-major interleaved,
/// `spp` 1 (grey) or 3 (RGB), 8 or 16 bit.
fn tiff_be(
    w: usize,
    h: usize,
    spp: usize,
    sixteen: bool,
    samples: &[u16],
    rows_per_strip: usize,
    tile: Option<usize>,
) -> Vec<u8> {
    let bps = if sixteen { 2 } else { 1 };
    let put = |out: &mut Vec<u8>, v: u16| {
        if sixteen {
            out.extend_from_slice(&v.to_be_bytes());
        } else {
            out.push(v as u8);
        }
    };
    // The chunks' bytes.
    let mut chunks: Vec<Vec<u8>> = Vec::new();
    match tile {
        None => {
            for y0 in (0..h).step_by(rows_per_strip) {
                let mut c = Vec::new();
                for y in y0..(y0 + rows_per_strip).min(h) {
                    for &v in &samples[y * w * spp..(y + 1) * w * spp] {
                        put(&mut c, v);
                    }
                }
                chunks.push(c);
            }
        }
        Some(t) => {
            for ty in (0..h).step_by(t) {
                for tx in (0..w).step_by(t) {
                    let mut c = Vec::new();
                    for y in ty..ty + t {
                        for x in tx..tx + t {
                            for k in 0..spp {
                                let v = if x < w && y < h {
                                    samples[(y * w + x) * spp + k]
                                } else {
                                    0
                                };
                                put(&mut c, v);
                            }
                        }
                    }
                    chunks.push(c);
                }
            }
        }
    }
    let n = chunks.len();
    // Entries: (tag, type, count, value or offset placeholder); 3 = SHORT, 4 = LONG.
    let mut entries: Vec<(u16, u16, u32, Vec<u8>)> = vec![
        (256, 4, 1, (w as u32).to_be_bytes().to_vec()),
        (257, 4, 1, (h as u32).to_be_bytes().to_vec()),
        (
            258,
            3,
            spp as u32,
            (0..spp)
                .flat_map(|_| (8 * bps as u16).to_be_bytes())
                .collect(),
        ),
        (259, 3, 1, 1u16.to_be_bytes().to_vec()),
        (
            262,
            3,
            1,
            (if spp == 1 { 1u16 } else { 2 }).to_be_bytes().to_vec(),
        ),
        (277, 3, 1, (spp as u16).to_be_bytes().to_vec()),
        (284, 3, 1, 1u16.to_be_bytes().to_vec()),
    ];
    let sizes: Vec<u8> = chunks
        .iter()
        .flat_map(|c| (c.len() as u32).to_be_bytes())
        .collect();
    let (offsets_tag, counts_tag) = match tile {
        None => {
            entries.push((278, 4, 1, (rows_per_strip as u32).to_be_bytes().to_vec()));
            (273, 279)
        }
        Some(t) => {
            entries.push((322, 4, 1, (t as u32).to_be_bytes().to_vec()));
            entries.push((323, 4, 1, (t as u32).to_be_bytes().to_vec()));
            (324, 325)
        }
    };
    entries.push((offsets_tag, 4, n as u32, vec![0; 4 * n])); // filled below
    entries.push((counts_tag, 4, n as u32, sizes));
    entries.sort_by_key(|e| e.0);
    let ifd_len = 2 + 12 * entries.len() + 4;
    // Values over 4 bytes follow the directory, padded to even lengths (as `tiff_ifd` writes).
    let extra_len: usize = entries
        .iter()
        .map(|e| {
            if e.3.len() > 4 {
                e.3.len().next_multiple_of(2)
            } else {
                0
            }
        })
        .sum();
    let data_at = 8 + ifd_len + extra_len;
    let mut off = data_at;
    let offsets: Vec<u8> = chunks
        .iter()
        .flat_map(|c| {
            let o = off as u32;
            off += c.len();
            o.to_be_bytes()
        })
        .collect();
    for e in &mut entries {
        if e.0 == offsets_tag {
            e.3 = offsets.clone();
        }
    }
    let mut out = b"MM\0*".to_vec();
    out.extend_from_slice(&8u32.to_be_bytes());
    out.extend(tiff_ifd(&entries, 8, true));
    assert_eq!(out.len(), data_at);
    for c in &chunks {
        out.extend_from_slice(c);
    }
    out
}

/// TIFF: grey, grey + alpha, RGB, RGBA at 8 and 16 bit in several strips (the `image`
/// crate's encoder, little-endian), LZW-compressed with the horizontal predictor (the `tiff`
/// crate's encoder), and big-endian strips and tiles with cut edge tiles (written here).
#[test]
fn tiff_strips_and_tiles_equal_the_image_crate_decode() {
    let dir = tempfile::tempdir().expect("tmp");
    let (w, h) = (611u32, 517u32);
    for (name, img) in dynamic_variants(w, h) {
        if name.starts_with("la") {
            // The image crate's TIFF encoder writes no grey + alpha.
            continue;
        }
        let p = dir.path().join(format!("{name}.tif"));
        img.save(&p).expect("save");
        check_against_image_crate(&p, name.ends_with("16"));
    }
    // LZW with the horizontal predictor, 16-bit RGB.
    let rgb = rgb16_pattern(w, h);
    let p = dir.path().join("lzw16.tif");
    {
        use tiff::encoder::{colortype, Compression, Predictor, TiffEncoder};
        let f = std::fs::File::create(&p).expect("create");
        let mut enc = TiffEncoder::new(f)
            .expect("enc")
            .with_predictor(Predictor::Horizontal)
            .with_compression(Compression::Lzw);
        enc.write_image::<colortype::RGB16>(w, h, rgb.as_raw())
            .expect("write");
    }
    check_against_image_crate(&p, true);
    // Big-endian, strips and tiles, 8 and 16 bit, grey and RGB.
    let (w, h) = (w as usize, h as usize);
    let rgb_samples: Vec<u16> = rgb.as_raw().clone();
    let grey_samples: Vec<u16> = rgb_samples.chunks(3).map(|p| p[1]).collect();
    for (name, spp, sixteen, rps, tile) in [
        ("be_grey16_strips", 1, true, 37, None),
        ("be_rgb8_strips", 3, false, 100, None),
        ("be_rgb16_tiles", 3, true, 0, Some(64)),
        ("be_grey8_tiles", 1, false, 0, Some(48)),
    ] {
        let src = if spp == 1 {
            &grey_samples
        } else {
            &rgb_samples
        };
        let samples: Vec<u16> = if sixteen {
            src.clone()
        } else {
            src.iter().map(|v| v >> 8).collect()
        };
        let p = dir.path().join(format!("{name}.tif"));
        std::fs::write(&p, tiff_be(w, h, spp, sixteen, &samples, rps, tile)).expect("write");
        check_against_image_crate(&p, sixteen);
        // And against the samples themselves: grey as written, RGB as the integer luma.
        let g = load_gray(&p).expect("load").gray;
        let expect = |i: usize| -> u32 {
            if spp == 1 {
                u32::from(samples[i])
            } else {
                let q = &samples[3 * i..3 * i + 3];
                (2126 * u32::from(q[0]) + 7152 * u32::from(q[1]) + 722 * u32::from(q[2]) + 5000)
                    / 10000
            }
        };
        let got: Vec<u32> = match &g {
            GrayImageAny::U8(g) => g.data().iter().map(|&v| u32::from(v)).collect(),
            GrayImageAny::U16(g) => g.data().iter().map(|&v| u32::from(v)).collect(),
            GrayImageAny::F32(_) => panic!("f32"),
        };
        for (i, v) in got.iter().enumerate() {
            assert_eq!(*v, expect(i), "{name} pixel {i}");
        }
    }
}

/// The central crop of the real photo (AICON 14-bit targets) as 8-bit grey.
fn real_grey() -> image::GrayImage {
    let img = image::open(repo("tests/data/coded_targets_real/test_data_example.jpg"))
        .expect("jpg")
        .to_luma8();
    image::imageops::crop_imm(&img, 700, 500, 1600, 1000).to_image()
}

fn targets(img: &serde_json::Value) -> &Vec<serde_json::Value> {
    img["targets"].as_array().expect("targets")
}

/// The same pixels as 8-bit grey PNG and TIFF, 16-bit RGB PNG and big-endian tiled 16-bit RGB
/// TIFF (R = G = B = 257 v, so the luma is exactly 257 v) give identical detections through
/// the CLI, equal to the `f32` library API on the same pixels.
#[test]
fn cli_png_and_tiff_copies_give_identical_detections() {
    let dir = tempfile::tempdir().expect("tmp");
    let grey = real_grey();
    let (w, h) = grey.dimensions();
    let p8 = dir.path().join("a_grey8.png");
    grey.save(&p8).expect("png");
    let t8 = dir.path().join("b_grey8.tif");
    grey.save(&t8).expect("tif");
    let rgb16 = image::ImageBuffer::<image::Rgb<u16>, Vec<u16>>::from_fn(w, h, |x, y| {
        let v = u16::from(grey.get_pixel(x, y).0[0]) * 257;
        image::Rgb([v, v, v])
    });
    let p16 = dir.path().join("c_rgb16.png");
    rgb16.save(&p16).expect("png16");
    let t16 = dir.path().join("d_rgb16_tiled_be.tif");
    std::fs::write(
        &t16,
        tiff_be(
            w as usize,
            h as usize,
            3,
            true,
            rgb16.as_raw(),
            0,
            Some(256),
        ),
    )
    .expect("tif16");
    let out = dir.path().join("d.json");
    let (v, _) = detect_json(&[&p8, &t8, &p16, &t16], &["--family", "aicon14"], &out, 0);
    let images = v["images"].as_array().expect("images");
    assert_eq!(images.len(), 4);
    let base = targets(&images[0]);
    let coded = base.iter().filter(|t| t["kind"] == "coded").count();
    assert!(coded >= 10, "only {coded} coded targets");
    for img in &images[1..] {
        assert_eq!(targets(img), base, "{}", img["path"]);
        assert_eq!(img["width"], images[0]["width"]);
    }
    // The f32 library API on the same pixels.
    let g = GrayImageF32::new(
        w as usize,
        h as usize,
        grey.as_raw().iter().map(|&v| f32::from(v)).collect(),
    )
    .expect("img");
    let o = DetectOptions {
        codebook: Some(CodeBook::from_family(Family::Aicon14)),
        ..DetectOptions::default()
    };
    let lib = detect_coded_targets(&g, &o).expect("detect");
    let lib_json = serde_json::to_value(&lib.targets).expect("json");
    assert_eq!(&lib_json, &serde_json::Value::Array(base.clone()));
}

/// The narrow (`u8`) callback path and the old `f32` callback path give the same labelled
/// detections (cage labelling from the EXIF-less PNG with a camera), the same overlay pixels
/// and, for the image-reading steps, the same ground-mark centres and chessboard corners.
#[test]
fn narrow_and_f32_callback_paths_agree() {
    use boresight::cage::terrestrial_cage;
    use boresight::camera::{AnyLens, OpenCv};
    use boresight::detect::label::{label_uncoded, LabelOptions};
    use boresight::sim::dataset::{effective_render_options, encode_png};
    use boresight::sim::hazards::scenario_prints;
    use boresight::sim::render::{render_image, Print, RenderPose};
    use boresight::sim::{build_scenario, ScenarioConfig};
    let (w, h) = (1200u32, 800u32);
    let lens = AnyLens::OpenCv(
        OpenCv::new(
            1000.0,
            1000.0,
            602.7,
            397.4,
            vec![-0.08, 0.05, 1e-4, -5e-5, -0.01],
        )
        .expect("lens"),
    );
    let mut c = ScenarioConfig::terrestrial(lens.clone(), w, h);
    let mut cage = terrestrial_cage();
    cage.dot_radius_m = 0.02;
    for t in &mut cage.targets {
        t.dot_radius_m = 0.02;
    }
    c.cage = cage;
    c.seed = 5;
    c.max_images = Some(4);
    c.render.background = c.render.light;
    let sc = build_scenario(c).expect("scenario");
    let prints: Vec<Print> = scenario_prints(&sc).iter().map(|(p, _)| *p).collect();
    let pose = sc.camera_pose(2).expect("pose");
    let img = render_image(
        &sc.config.lens,
        w,
        h,
        &RenderPose {
            cam_from_world: pose.cam_from_world,
            centre_world_m: pose.centre_world_m,
        },
        &prints,
        &effective_render_options(&sc),
        [0.0, 0.0],
        sc.config.seed,
        3,
    );
    let dir = tempfile::tempdir().expect("tmp");
    let png_path = dir.path().join("scene.png");
    std::fs::write(&png_path, encode_png(&img, Vec::new()).expect("png")).expect("write");
    let options = BatchOptions {
        coded: Some(DetectOptions {
            codebook: Some(CodeBook::from_family(Family::Metashape12)),
            ..DetectOptions::default()
        }),
        chessboard: None,
        ..BatchOptions::default()
    };
    let cage = &sc.config.cage;
    let label = |res: &mut DetectionResult| {
        label_uncoded(
            &mut res.targets,
            cage,
            &lens,
            w,
            h,
            &LabelOptions::default(),
        )
        .expect("label")
    };
    let mut overlay_f32 = None;
    let mut report_f32 = None;
    let old = detect_image_file_post(
        &png_path,
        &options,
        |_, _, res| report_f32 = Some(label(res)),
        |g: &GrayImageF32, res| {
            overlay_f32 = Some(render_overlay(g, res));
            Ok(())
        },
    );
    let mut overlay_u8 = None;
    let overlay_file = dir.path().join("scene.overlay.png");
    let mut report_u8 = None;
    let mut kind_seen = "";
    let new = detect_image_file_any(
        &png_path,
        &options,
        |_, _, res| report_u8 = Some(label(res)),
        |g, res| {
            kind_seen = kind(g);
            overlay_u8 = Some(match g {
                GrayImageAny::U8(g) => render_overlay(g, res),
                GrayImageAny::U16(g) => render_overlay(g, res),
                GrayImageAny::F32(g) => render_overlay(g, res),
            });
            match g {
                GrayImageAny::U8(g) => write_overlay(&overlay_file, g, res, false),
                _ => Err("not u8".into()),
            }
        },
    );
    assert_eq!(kind_seen, "u8");
    assert!(old.error.is_none() && new.error.is_none());
    let report = report_u8.expect("report");
    assert!(report.error.is_none(), "{:?}", report.error);
    assert!(report.labelled >= 20, "labelled {}", report.labelled);
    assert_eq!(Some(&report), report_f32.as_ref());
    assert_eq!(old.targets, new.targets);
    let (a, b) = (overlay_f32.expect("overlay"), overlay_u8.expect("overlay"));
    assert!(a == b, "overlays differ");
    // The indexed PNG written by the CLI's overlay call holds the same pixels.
    let written = image::open(&overlay_file).expect("overlay png").to_rgb8();
    assert!(written == a, "written overlay differs");

    // Image-reading steps on u8 and f32 copies of the same pixels.
    let GrayImageAny::U8(g8) = load_gray(&png_path).expect("load").gray else {
        panic!("not u8")
    };
    let g32 = g8.to_f32();
    let coded: Vec<_> = new
        .targets
        .iter()
        .filter(|t| t.kind == boresight::detect::DetectionKind::Coded)
        .take(5)
        .collect();
    assert!(!coded.is_empty());
    for t in coded {
        let start = nalgebra::Point2::new(t.x + 0.7, t.y - 0.4);
        let a = symmetry_centre(&g8, start, t.radius_px + 3.0);
        let b = symmetry_centre(&g32, start, t.radius_px + 3.0);
        assert_eq!(a, b);
        let (c, _) = a.expect("centre");
        assert!(
            (c.x - t.x).hypot(c.y - t.y) < 0.5,
            "{c} vs {}, {}",
            t.x,
            t.y
        );
    }
    let board = image::open(repo(
        "tests/data/opencv_calib/stereo_chessboard_9x6/left01.jpg",
    ))
    .expect("jpg")
    .to_luma8();
    let (bw, bh) = (board.width() as usize, board.height() as usize);
    let b8 = GrayImage::new(bw, bh, board.into_raw()).expect("img");
    let b32 = b8.to_f32();
    let o = ChessboardOptions::new(9, 6);
    let c8 = detect_chessboard(&b8, &o).expect("ok").expect("board");
    let c32 = detect_chessboard(&b32, &o).expect("ok").expect("board");
    assert_eq!(c8.len(), 54);
    assert_eq!(c8, c32);
}

/// Truncated PNG (cut inside the image data) and TIFF files (cut inside the strips with the
/// directory intact, and cut before the directory) give per-file errors naming the file, and
/// the other images are still processed.
#[test]
fn truncated_png_and_tiff_give_per_file_errors() {
    let dir = tempfile::tempdir().expect("tmp");
    let grey = real_grey();
    let good = dir.path().join("good.png");
    grey.save(&good).expect("png");
    let bytes = std::fs::read(&good).expect("read");
    let trunc_png = dir.path().join("cut.png");
    std::fs::write(&trunc_png, &bytes[..bytes.len() * 2 / 3]).expect("write");
    let (w, h) = (grey.width() as usize, grey.height() as usize);
    let samples: Vec<u16> = grey.as_raw().iter().map(|&v| u16::from(v)).collect();
    let tif = tiff_be(w, h, 1, false, &samples, 64, None);
    let trunc_strips = dir.path().join("cut_strips.tif");
    std::fs::write(&trunc_strips, &tif[..tif.len() * 2 / 3]).expect("write");
    let good_tif = dir.path().join("good.tif");
    grey.save(&good_tif).expect("tif");
    let le = std::fs::read(&good_tif).expect("read");
    let trunc_dir = dir.path().join("cut_dir.tif");
    // The image crate's encoder writes the directory after the image data.
    std::fs::write(&trunc_dir, &le[..le.len() / 2]).expect("write");
    // The library path names the file too.
    for (p, what) in [
        (&trunc_png, "PNG row"),
        (&trunc_strips, "TIFF strip or tile"),
        (&trunc_dir, "TIFF header or directory"),
    ] {
        let e = load_gray(p).expect_err("must fail").to_string();
        assert!(e.contains(s(p)) && e.contains(what), "{e}");
        assert!(e.contains("truncated"), "{e}");
    }
    let out = dir.path().join("d.json");
    let (v, stderr) = detect_json(
        &[&good, &trunc_png, &trunc_strips, &trunc_dir],
        &["--family", "aicon14"],
        &out,
        1,
    );
    let (good_entry, errors) = check_per_file_errors(&v, &stderr, &good, 4);
    assert!(targets(good_entry).len() >= 10);
    assert_eq!(errors.len(), 3);
    for e in errors.values() {
        assert!(e.contains("decode"), "{e}");
    }
}

/// TIFF EXIF (Make, Model in the image directory; time, sub-seconds, offset, focal length and
/// serial in the EXIF sub-directory) read by the streaming path equals kamadak-exif's reading
/// of the whole file; PNG EXIF (an `eXIf` chunk) too.
#[test]
fn tiff_and_png_exif_match_the_whole_file_reading() {
    use boresight::detect::exif::read_exif_from_bytes;
    use tiff::encoder::{colortype, Rational, TiffEncoder};
    use tiff::tags::Tag;
    let (w, h) = (64u32, 40u32);
    let data: Vec<u8> = (0..w * h).map(|i| (i % 251) as u8).collect();
    let mut buf = std::io::Cursor::new(Vec::new());
    {
        let mut enc = TiffEncoder::new(&mut buf).expect("enc");
        let exif_at = {
            let mut d = enc.extra_directory().expect("dir");
            d.write_tag(Tag::Unknown(36867), "2026:02:03 10:00:00")
                .expect("tag");
            d.write_tag(Tag::Unknown(36881), "+01:00").expect("tag");
            d.write_tag(Tag::Unknown(37386), Rational { n: 71, d: 2 })
                .expect("tag");
            d.write_tag(Tag::Unknown(37521), "125").expect("tag");
            d.write_tag(Tag::Unknown(42033), "SN-42").expect("tag");
            d.finish_with_offsets().expect("finish").offset
        };
        let mut im = enc.new_image::<colortype::Gray8>(w, h).expect("image");
        im.encoder().write_tag(Tag::Make, "Canon").expect("tag");
        im.encoder()
            .write_tag(Tag::Model, "Canon EOS R6")
            .expect("tag");
        im.encoder()
            .write_tag(Tag::ExifDirectory, exif_at)
            .expect("tag");
        im.write_data(&data).expect("data");
    }
    let bytes = buf.into_inner();
    let dir = tempfile::tempdir().expect("tmp");
    let p = dir.path().join("exif.tif");
    std::fs::write(&p, &bytes).expect("write");
    let reference = read_exif_from_bytes(&bytes);
    assert_eq!(
        reference.time.as_deref(),
        Some("2026-02-03T10:00:00.125+01:00")
    );
    assert_eq!(reference.focal_length_mm, Some(35.5));
    assert_eq!(reference.serial.as_deref(), Some("SN-42"));
    assert_eq!(reference.camera.as_deref(), Some("Canon EOS R6"));
    let streamed = load_gray(&p).expect("load");
    assert_eq!(streamed.exif, reference);
    // PNG with an eXIf chunk: the TIFF block of the file above.
    let tiff_block = {
        // kamadak-exif's Writer re-encodes only the EXIF fields.
        let e = exif::Reader::new()
            .read_from_container(&mut std::io::Cursor::new(&bytes))
            .expect("exif");
        let mut wr = exif::experimental::Writer::new();
        for f in e.fields() {
            wr.push_field(f);
        }
        let mut out = std::io::Cursor::new(Vec::new());
        wr.write(&mut out, false).expect("write");
        out.into_inner()
    };
    let png_path = dir.path().join("exif.png");
    {
        let f = std::io::BufWriter::new(std::fs::File::create(&png_path).expect("create"));
        let mut e = png::Encoder::new(f, w, h);
        e.set_color(png::ColorType::Grayscale);
        e.set_depth(png::BitDepth::Eight);
        let mut wr = e.write_header().expect("header");
        wr.write_chunk(png::chunk::eXIf, &tiff_block).expect("exif");
        wr.write_image_data(&data).expect("data");
        wr.finish().expect("finish");
    }
    let png_bytes = std::fs::read(&png_path).expect("read");
    assert_eq!(read_exif_from_bytes(&png_bytes), reference);
    assert_eq!(load_gray(&png_path).expect("load").exif, reference);
}

/// PNG and TIFF (8- and 16-bit RGB, and the big-endian tiled TIFF) cut at any length through
/// the streaming decoders: an error naming the file, or (a cut that lost no pixel, e.g. in
/// the PNG trailer) exactly the full image; never silently filled pixels, never a panic.
#[test]
fn streamed_decoders_never_fill_in_cut_files() {
    let (w, h) = (37u32, 23u32);
    let rgb16 = rgb16_pattern(w, h);
    let mut files: Vec<(&str, Vec<u8>)> = Vec::new();
    for (name, img, format) in [
        (
            "rgb8.png",
            image::DynamicImage::ImageRgb8(
                image::DynamicImage::ImageRgb16(rgb16.clone()).to_rgb8(),
            ),
            image::ImageFormat::Png,
        ),
        (
            "rgb16.png",
            image::DynamicImage::ImageRgb16(rgb16.clone()),
            image::ImageFormat::Png,
        ),
        (
            "rgb16.tif",
            image::DynamicImage::ImageRgb16(rgb16.clone()),
            image::ImageFormat::Tiff,
        ),
    ] {
        let mut c = std::io::Cursor::new(Vec::new());
        img.write_to(&mut c, format).expect("encode");
        files.push((name, c.into_inner()));
    }
    files.push((
        "be_tiles.tif",
        tiff_be(w as usize, h as usize, 3, true, rgb16.as_raw(), 0, Some(16)),
    ));
    for (name, bytes) in &files {
        let path = Path::new(name);
        let full = load_gray_bytes(bytes, path).expect("complete").gray;
        for n in (0..bytes.len())
            .step_by(7)
            .chain(bytes.len() - 3..bytes.len())
        {
            match load_gray_bytes(&bytes[..n], path) {
                Ok(img) => assert!(
                    img.gray == full,
                    "{name} cut at {n} decoded to other pixels"
                ),
                Err(e) => assert!(e.to_string().contains(name), "{e}"),
            }
        }
    }
}
