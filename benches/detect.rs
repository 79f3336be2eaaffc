//! Detection speed: `detect_coded_targets` on a 24-megapixel frame (the real photo
//! `tests/data/coded_targets_real/test_data_example.jpg`, 3000×2000, tiled 2×2 into a
//! 6000×4000 JPEG written to `target/bench-data/` at run time, never committed).
//!
//! A plain timing main (`harness = false`):
//! - `cargo bench --bench detect`: writes the tiled frame if missing, then times
//!   `REPS` (default 5) repetitions of decode + detection and prints the median of each stage
//!   and of the total.
//! - Decoding is the library's file loader `boresight::detect::batch::load_gray` (JPEG straight
//!   to its 8-bit luma channel, as OpenCV's `IMREAD_GRAYSCALE`), detection runs on that `u8`
//!   image (no `f32` copy).
//! - `<bench binary> --once <image>`: one decode + detection, prints one line with the wall
//!   and CPU (user + system, `/proc/self/stat`) times of decoding and after decoding, the
//!   peak RSS (`VmHWM`) and the number of coded targets; used by
//!   `benches/opencv_detect/compare.sh` under `/usr/bin/time -v` for whole-process wall time
//!   and peak RSS, back to back with the OpenCV peer `benches/opencv_detect/opencv_detect.py`.
//! - `<bench binary> --make <image>`: only writes the tiled frame.

use boresight::detect::batch::load_gray;
use boresight::detect::{CodeBook, DetectOptions, DetectionKind};
use boresight::targets::Family;
use std::path::{Path, PathBuf};
use std::time::Instant;

mod common;
use common::{cpu_s, detect_any, peak_rss_mb};

fn options() -> DetectOptions {
    // The options tests/detect.rs uses on this photo.
    DetectOptions {
        codebook: Some(CodeBook::from_family(Family::Aicon14)),
        min_dot_radius_px: 2.5,
        min_contrast: 8.0,
        ..DetectOptions::default()
    }
}

fn tiled_path() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("target/bench-data/coded_real_tiled_6000x4000.jpg")
}

fn make_tiled(out: &Path) -> anyhow::Result<()> {
    let src = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/coded_targets_real/test_data_example.jpg");
    let img = image::open(&src)?.to_rgb8();
    let (w, h) = img.dimensions();
    let mut big = image::RgbImage::new(2 * w, 2 * h);
    for ty in 0..2 {
        for tx in 0..2 {
            image::imageops::replace(&mut big, &img, i64::from(tx * w), i64::from(ty * h));
        }
    }
    if let Some(dir) = out.parent() {
        std::fs::create_dir_all(dir)?;
    }
    let f = std::io::BufWriter::new(std::fs::File::create(out)?);
    image::codecs::jpeg::JpegEncoder::new_with_quality(f, 95).encode_image(&big)?;
    Ok(())
}

struct Run {
    decode_s: f64,
    detect_s: f64,
    decode_cpu_s: f64,
    detect_cpu_s: f64,
    decode_peak_mb: f64,
    coded: usize,
    uncoded: usize,
}

fn run_once(path: &Path, opts: &DetectOptions) -> anyhow::Result<Run> {
    let c0 = cpu_s();
    let t0 = Instant::now();
    // Decoding as the library's file loader does it (JPEG straight to 8-bit luma).
    let g = load_gray(path)?.gray;
    let t1 = Instant::now();
    let c1 = cpu_s();
    let decode_peak_mb = peak_rss_mb();
    let r = detect_any(&g, opts)?;
    let t2 = Instant::now();
    let c2 = cpu_s();
    let coded = r
        .targets
        .iter()
        .filter(|d| d.kind == DetectionKind::Coded)
        .count();
    Ok(Run {
        decode_s: (t1 - t0).as_secs_f64(),
        detect_s: (t2 - t1).as_secs_f64(),
        decode_cpu_s: c1 - c0,
        detect_cpu_s: c2 - c1,
        decode_peak_mb,
        coded,
        uncoded: r.targets.len() - coded,
    })
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let opts = options();
    if let Some(i) = args.iter().position(|a| a == "--make") {
        let out = args.get(i + 1).map_or_else(tiled_path, PathBuf::from);
        make_tiled(&out)?;
        println!("{}", out.display());
        return Ok(());
    }
    if let Some(i) = args.iter().position(|a| a == "--once") {
        let path = args.get(i + 1).map_or_else(tiled_path, PathBuf::from);
        let r = run_once(&path, &opts)?;
        println!(
            "boresight decode_s={:.4} after_decode_s={:.4} total_s={:.4} decode_cpu_s={:.2} \
             after_decode_cpu_s={:.2} decode_peak_rss_mb={:.1} peak_rss_mb={:.1} coded={} \
             uncoded={}",
            r.decode_s,
            r.detect_s,
            r.decode_s + r.detect_s,
            r.decode_cpu_s,
            r.detect_cpu_s,
            r.decode_peak_mb,
            peak_rss_mb(),
            r.coded,
            r.uncoded
        );
        return Ok(());
    }
    // `cargo bench` passes `--bench`; a filter argument is ignored.
    let path = tiled_path();
    if !path.exists() {
        make_tiled(&path)?;
    }
    let reps: usize = std::env::var("REPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(5);
    let mut dec = Vec::new();
    let mut det = Vec::new();
    let mut tot = Vec::new();
    let mut last = None;
    for _ in 0..reps.max(1) {
        let r = run_once(&path, &opts)?;
        dec.push(r.decode_s);
        det.push(r.detect_s);
        tot.push(r.decode_s + r.detect_s);
        last = Some((r.coded, r.uncoded));
    }
    let (coded, uncoded) = last.unwrap_or((0, 0));
    println!(
        "detect_coded_targets 6000x4000 ({} reps, {} rayon threads): median decode+grey {:.3} s, \
         detect {:.3} s, total {:.3} s; coded {coded}, uncoded {uncoded}",
        reps.max(1),
        rayon::current_num_threads(),
        median(dec),
        median(det),
        median(tot)
    );
    Ok(())
}
