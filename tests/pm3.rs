//! The colour channel measured in colour images (`boresight::detect::batch::Channel`,
//! `load_gray_channel`, `BatchOptions::channel`, `boresight detect --channel`): issue 4,
//! deliverable 6 (PhotoModeler marks on the green channel by default).
//!
//! References: the `image` crate's full RGB decode of the same PNG, TIFF and JPEG files,
//! pixel by pixel, with the channel formed here from its samples (`image` decodes PNG and TIFF
//! with its own row and chunk assembly; its JPEG decoder is also zune-jpeg, so for JPEG the
//! check is of the library's RGB request and in-place extraction, allowed one level of the
//! decoder's rounding); and detections of the same pixels stored as a grey file.

use super::cli_util::{path_str as s, read_json, run_detect};
use boresight::detect::batch::{
    load_gray, load_gray_bytes_channel, load_gray_channel, BatchError, Channel,
};
use boresight::detect::GrayImageAny;
use std::path::{Path, PathBuf};

const CHANNELS: [Channel; 5] = [
    Channel::Luma,
    Channel::Red,
    Channel::Green,
    Channel::Blue,
    Channel::Mean,
];

fn repo(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

/// The channel of 8- or 16-bit samples as documented for `Channel` (PNG/TIFF luma: integer
/// Rec. 709, rounded), written out independently of the library.
fn expected(p: [u32; 3], c: Channel) -> u32 {
    match c {
        Channel::Luma => (2126 * p[0] + 7152 * p[1] + 722 * p[2] + 5000) / 10000,
        Channel::Red => p[0],
        Channel::Green => p[1],
        Channel::Blue => p[2],
        Channel::Mean => ((f64::from(p[0] + p[1] + p[2])) / 3.0).round() as u32,
    }
}

/// A colour pattern with distinct channels, smooth areas and sharp edges (so that JPEG
/// chroma subsampling and upsampling matter).
fn rgb16_pattern(w: u32, h: u32) -> image::ImageBuffer<image::Rgb<u16>, Vec<u16>> {
    image::ImageBuffer::from_fn(w, h, |x, y| {
        let r = ((x * 977 + y * 131) % 65536) as u16;
        let g = ((x * 13 + y * 7919 + (x * y) % 4001) % 65536) as u16;
        let b = if (x / 9 + y / 7) % 2 == 0 {
            65535
        } else {
            (x * 300) as u16
        };
        image::Rgb([r, g, b])
    })
}

/// The samples of the grey output as `u32`, with its sample size in bits.
fn samples(g: &GrayImageAny) -> (Vec<u32>, u32) {
    match g {
        GrayImageAny::U8(g) => (g.data().iter().map(|&v| u32::from(v)).collect(), 8),
        GrayImageAny::U16(g) => (g.data().iter().map(|&v| u32::from(v)).collect(), 16),
        GrayImageAny::F32(_) => panic!("8- and 16-bit files must not widen to f32"),
    }
}

/// Loads `path` with every channel, from the file and from its bytes, and compares each with
/// the channel formed from the `image` crate's RGB decode: the largest difference must be at
/// most `tol` levels; `skip_luma` for JPEG, whose luma is the file's own Y channel.
fn check_file(path: &Path, tol: u32, skip_luma: bool) {
    let name = path.display().to_string();
    let full = image::open(path).unwrap_or_else(|e| panic!("{name}: {e}"));
    let sixteen = matches!(
        full.color(),
        image::ColorType::Rgb16 | image::ColorType::Rgba16
    );
    let rgb: Vec<[u32; 3]> = if sixteen {
        full.to_rgb16()
            .pixels()
            .map(|p| p.0.map(u32::from))
            .collect()
    } else {
        full.to_rgb8()
            .pixels()
            .map(|p| p.0.map(u32::from))
            .collect()
    };
    let bytes = std::fs::read(path).expect("read");
    for c in CHANNELS {
        if skip_luma && c == Channel::Luma {
            continue;
        }
        let loaded = load_gray_channel(path, c).unwrap_or_else(|e| panic!("{name} {c}: {e}"));
        assert_eq!(loaded.channel, Some(c), "{name}: a colour file");
        assert_eq!(loaded.channel_name(), c.name());
        let from_bytes = load_gray_bytes_channel(&bytes, path, c).expect("bytes");
        assert!(
            from_bytes.gray == loaded.gray,
            "{name} {c}: file and bytes differ"
        );
        let (got, bits) = samples(&loaded.gray);
        assert_eq!(bits, if sixteen { 16 } else { 8 }, "{name}: sample type");
        assert_eq!(got.len(), rgb.len());
        let mut worst = 0;
        let mut differ = 0usize;
        for (g, p) in got.iter().zip(&rgb) {
            let d = g.abs_diff(expected(*p, c));
            worst = worst.max(d);
            differ += usize::from(d > 0);
        }
        eprintln!(
            "{name} {c}: largest difference {worst}, {differ} of {} pixels differ",
            got.len()
        );
        assert!(
            worst <= tol,
            "{name} {c}: {worst} levels from the reference"
        );
    }
    // Luma through the channel API is the default loader's result.
    let luma = load_gray_channel(path, Channel::Luma).expect("luma");
    assert!(luma.gray == load_gray(path).expect("default").gray);
}

/// PNG and TIFF (8 and 16 bit, RGB and RGBA, written by the `image` crate) and JPEG (4:2:0
/// colour, written by the `image` crate's encoder): every channel equals the one formed from
/// the `image` crate's RGB decode, exactly for PNG and TIFF, within one level for JPEG.
#[test]
fn channels_equal_the_image_crate_rgb_decode() {
    let dir = tempfile::tempdir().expect("tmp");
    let (w, h) = (203, 77);
    let rgb16 = image::DynamicImage::ImageRgb16(rgb16_pattern(w, h));
    let variants = [
        ("rgb8", image::DynamicImage::ImageRgb8(rgb16.to_rgb8())),
        ("rgba8", image::DynamicImage::ImageRgba8(rgb16.to_rgba8())),
        ("rgb16", rgb16.clone()),
        (
            "rgba16",
            image::DynamicImage::ImageRgba16(rgb16.to_rgba16()),
        ),
    ];
    for (name, img) in &variants {
        for ext in ["png", "tif"] {
            let p = dir.path().join(format!("{name}.{ext}"));
            img.save(&p).expect("save");
            check_file(&p, 0, false);
        }
    }
    let p = dir.path().join("rgb8.jpg");
    rgb16.to_rgb8().save(&p).expect("jpg");
    check_file(&p, 1, true);
    // The real camera JPEG of the PhotoModeler sheet (2272 × 1704, 4:2:0).
    check_file(&repo("tests/data/dbat_camcal/images/P8250021.JPG"), 1, true);
}

/// A grey file is measured as it is, whatever the channel: `channel` is `None` ("grey") and
/// the pixels equal the default loader's, for PNG, TIFF and JPEG.
#[test]
fn grey_files_ignore_the_channel() {
    let dir = tempfile::tempdir().expect("tmp");
    let grey = rgb16_pattern(150, 90);
    let grey = image::DynamicImage::ImageRgb16(grey).to_luma8();
    for ext in ["png", "tif", "jpg"] {
        let p = dir.path().join(format!("g.{ext}"));
        grey.save(&p).expect("save");
        let base = load_gray(&p).expect("load");
        assert_eq!(base.channel, None, "{ext}");
        assert_eq!(base.channel_name(), "grey");
        for c in CHANNELS {
            let l = load_gray_channel(&p, c).expect("load");
            assert_eq!(l.channel, None, "{ext} {c}");
            assert!(l.gray == base.gray, "{ext} {c}: pixels differ");
        }
    }
}

/// Channel names: the five documented ones round-trip (case-insensitive), anything else is a
/// typed error naming the text.
#[test]
fn channel_names_parse_and_bad_ones_fail() {
    assert_eq!(Channel::default(), Channel::Luma);
    for (c, n) in CHANNELS.iter().zip(Channel::NAMES) {
        assert_eq!(c.name(), n);
        assert_eq!(n.parse::<Channel>().expect("parse"), *c);
        assert_eq!(n.to_uppercase().parse::<Channel>().expect("upper"), *c);
        assert_eq!(serde_json::to_string(c).expect("json"), format!("\"{n}\""));
    }
    for bad in ["purple", "", "g", "rgb", "grey"] {
        match bad.parse::<Channel>() {
            Err(BatchError::BadChannel { text }) => assert_eq!(text, bad),
            other => panic!("{bad:?}: {other:?}"),
        }
    }
}

/// The central crop of the real photo of AICON 14-bit targets as 8-bit grey.
fn real_grey() -> image::GrayImage {
    let img = image::open(repo("tests/data/coded_targets_real/test_data_example.jpg"))
        .expect("jpg")
        .to_luma8();
    image::imageops::crop_imm(&img, 700, 500, 1600, 1000).to_image()
}

fn targets(img: &serde_json::Value) -> &Vec<serde_json::Value> {
    img["targets"].as_array().expect("targets")
}

/// `boresight detect --channel`: the photo's grey stored as the green channel of colour PNG
/// and TIFF files whose red and blue channels are flat. With `--channel green` the detections
/// equal those of the grey file exactly, and the output says `"channel": "green"` (the grey
/// file: `"grey"`); with `--channel red` (flat) nothing is found; the default measures luma
/// and says so. A bad value is a usage error (exit 2) naming it and the valid ones.
#[test]
fn cli_channel_flag_end_to_end() {
    let dir = tempfile::tempdir().expect("tmp");
    let grey = real_grey();
    let (w, h) = grey.dimensions();
    let g_png = dir.path().join("a_grey.png");
    grey.save(&g_png).expect("png");
    let colour = image::RgbImage::from_fn(w, h, |x, y| {
        image::Rgb([90, grey.get_pixel(x, y).0[0], 200])
    });
    let c_png = dir.path().join("b_green.png");
    colour.save(&c_png).expect("png");
    let c_tif = dir.path().join("c_green.tif");
    colour.save(&c_tif).expect("tif");
    let files = [s(&g_png), s(&c_png), s(&c_tif)];
    let run = |extra: &[&str], out: &Path| {
        let mut args = files.to_vec();
        args.extend_from_slice(&["--family", "aicon14", "--out", s(out), "-q"]);
        args.extend_from_slice(extra);
        let o = run_detect(&args);
        assert_eq!(o.status.code(), Some(0), "{extra:?}");
        read_json(out)
    };
    let green = run(&["--channel", "green"], &dir.path().join("green.json"));
    let images = green["images"].as_array().expect("images");
    assert_eq!(images.len(), 3);
    assert_eq!(images[0]["channel"], "grey");
    assert_eq!(images[1]["channel"], "green");
    assert_eq!(images[2]["channel"], "green");
    let base = targets(&images[0]);
    let coded = base.iter().filter(|t| t["kind"] == "coded").count();
    assert!(coded >= 10, "only {coded} coded targets in the grey file");
    assert_eq!(targets(&images[1]), base, "green PNG vs grey");
    assert_eq!(targets(&images[2]), base, "green TIFF vs grey");

    let red = run(&["--channel", "Red"], &dir.path().join("red.json"));
    let images = red["images"].as_array().expect("images");
    assert_eq!(images[1]["channel"], "red");
    assert!(targets(&images[1]).is_empty(), "flat red channel");
    assert!(targets(&images[2]).is_empty(), "flat red channel");
    assert_eq!(targets(&images[0]), base, "grey file ignores the channel");

    let luma = run(&[], &dir.path().join("luma.json"));
    assert_eq!(luma["images"][1]["channel"], "luma");
    assert_eq!(luma["images"][0]["channel"], "grey");

    let bad = run_detect(&[
        files[1],
        "--out",
        s(&dir.path().join("bad.json")),
        "--channel",
        "purple",
    ]);
    assert_eq!(bad.status.code(), Some(2));
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(
        err.contains("purple") && err.contains("green"),
        "stderr: {err}"
    );
    assert!(!dir.path().join("bad.json").exists());
}

/// The PhotoModeler-compatible centroid (`detect::centroid`, off by default) against
/// simulator truth (the true projections of the dot centres; OpenCV lens with distortion,
/// PSF σ 0.7 px, photon and read noise, 8 bit), beside the default edge-ellipse centre, on a
/// sheet of dots of radius 19 px tilted 10° and 45°: at 10° both are within 0.05 px RMS of the truth
/// (measured: edge 0.036, centroid 0.038 px; what remains is the small perspective bias and
/// noise), the centroid no more than 0.02 px worse; at 45° both carry the perspective bias
/// (neither is eccentricity-corrected) and agree with each other dot by dot. Invalid options
/// are a typed error naming the field.
#[test]
fn centroid_option_against_simulator_truth() {
    use super::pmdots::{render_dot_sheet, sheet_lens, SHEET_SIZE_PX};
    use boresight::detect::centroid::{centroid_dot_centres, CentroidOptions};
    use boresight::detect::{
        detect_coded_targets, DetectOptions, Detection, DetectionKind, GrayImageU16, Polarity,
    };
    use boresight::sim::frames::rot_x;
    let (w, h) = SHEET_SIZE_PX;
    let lens = sheet_lens();
    for (k, tilt_deg) in [10.0f64, 45.0].into_iter().enumerate() {
        let (img, truth) = render_dot_sheet(&lens, rot_x(tilt_deg.to_radians()), 7, k as u64);
        let grey = GrayImageU16::new(
            w as usize,
            h as usize,
            img.data.iter().map(|&v| v * 257).collect(),
        )
        .expect("grey");
        let opts = DetectOptions {
            codebook: None,
            polarity: Some(Polarity::BlackOnWhite),
            min_dot_radius_px: 5.0,
            ..DetectOptions::default()
        };
        let edge: Vec<Detection> = detect_coded_targets(&grey, &opts)
            .expect("detect")
            .targets
            .into_iter()
            .filter(|d| d.kind == DetectionKind::Uncoded)
            .collect();
        let mut cent = edge.clone();
        let moved =
            centroid_dot_centres(&grey, &mut cent, &CentroidOptions::default()).expect("centroid");
        assert_eq!(
            moved,
            cent.len(),
            "tilt {tilt_deg}: every dot lies well inside"
        );
        let (mut se, mut sc, mut n) = (0.0, 0.0, 0usize);
        let mut between = Vec::new();
        for t in &truth {
            let Some((i, e)) = edge
                .iter()
                .enumerate()
                .map(|(i, d)| (i, (d.x - t.x).hypot(d.y - t.y)))
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .filter(|p| p.1 < 2.0)
            else {
                continue;
            };
            let c = (cent[i].x - t.x).hypot(cent[i].y - t.y);
            se += e * e;
            sc += c * c;
            between.push((cent[i].x - edge[i].x).hypot(cent[i].y - edge[i].y));
            n += 1;
        }
        assert!(n >= 55, "tilt {tilt_deg}: {n} dots matched");
        let (rms_e, rms_c) = ((se / n as f64).sqrt(), (sc / n as f64).sqrt());
        between.sort_by(f64::total_cmp);
        let med_between = between[n / 2];
        let line = format!(
            "tilt {tilt_deg}°: {n} dots, centre error RMS vs truth: edge ellipse {rms_e:.4} px, centroid {rms_c:.4} px; median centroid − edge {med_between:.4} px"
        );
        eprintln!("{line}");
        if tilt_deg < 20.0 {
            // Measured 2026-12-13: edge 0.0356 px, centroid 0.0382 px (the small perspective
            // bias of the 10° tilt and noise).
            assert!(rms_e < 0.05 && rms_c < 0.05, "{line}");
            assert!(rms_c < rms_e + 0.02, "{line}");
        } else {
            // Neither is eccentricity-corrected: both show the perspective bias.
            assert!(rms_e > 0.04 && rms_c > 0.04, "{line}");
        }
        assert!(med_between < 0.05, "{line}");
    }
    let bad = CentroidOptions {
        margin_px: -1.0,
        ..CentroidOptions::default()
    };
    let mut none: Vec<Detection> = Vec::new();
    let grey = GrayImageU16::new(4, 4, vec![0; 16]).expect("grey");
    let e = centroid_dot_centres(&grey, &mut none, &bad).expect_err("bad margin");
    assert_eq!(e.field, "margin_px");
    let bad = CentroidOptions {
        background_outer_px: 5.0,
        ..CentroidOptions::default()
    };
    assert_eq!(
        bad.validate().expect_err("ring").field,
        "background_outer_px"
    );
}
