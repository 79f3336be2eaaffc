//! Scenes for the OpenCV peer's centre accuracy (`benches/opencv_detect/accuracy.py`, task
//! peeracc, issue 4 deliverable 7), and our detector's time on one of them.
//!
//! `harness = false`; build once with `cargo bench --bench peeracc_scenes --no-run`, then run
//! the binary (`target/release/deps/peeracc_scenes-<hash>`):
//! - `--write DIR [SEEDS]`: renders the centre-accuracy scenes ("centre-r5" of
//!   `detect_accuracy/scenes.rs`: the terrestrial cage with every hazard, dot radius
//!   ≈ 5–10 px, Gaussian PSF σ 0.8 px, noise 2 DN, 8 bit) of each seed (comma-separated,
//!   default `21,22`): two 2400 × 1600 exposures per seed, and one 6000 × 4000 (24 MP) exposure
//!   of the first seed (`big24mp_s<seed>_i0`), and one 6000 × 4000 frame of a denser target
//!   field with ≈ 150 coded targets in view (`dense24mp_s<seed>_i0`, the issue's "24-megapixel
//!   frame with ~150 coded targets": [`dense_cage`] seen from the scenario's station with the
//!   most coded targets in view). Writes `DIR/<name>.png` and `DIR/<name>.truth.json` =
//!   `{"width", "height", "seed", "psf_sigma_px", "noise_dn", "targets": [...],
//!   "distractors": [...]}` with the simulator's `TargetTruth` records (projected centres in
//!   the OpenCV pixel convention, centre of the top-left pixel at (0, 0)).
//! - `--time IMAGE [REPS]`: decodes IMAGE as `boresight detect` does
//!   (`detect::batch::load_gray`), then runs `detect_coded_targets` with the CLI's default
//!   options (metashape12, dots 3–80 px, contrast 12) REPS times (default 5); prints the
//!   decode time and the median wall and CPU (user + system of all threads) after decoding.
//!
//! Any other arguments (`cargo bench` passes `--bench`) print this usage.

#[path = "detect_accuracy/scenes.rs"]
mod scenes;

use boresight::cage::{Cage, CageTarget, TargetKind};
use boresight::detect::batch::load_gray;
use boresight::detect::GrayImageF32;
use boresight::detect::{CodeBook, DetectOptions};
use boresight::sim::build_scenario;
use boresight::sim::dataset::render_exposure;
use boresight::sim::hazards::scenario_prints;
use boresight::sim::truth::image_truth;
use boresight::targets::Family;
use scenes::{render_scene, scene_cage, scenes_for_seed, Frame, SceneKind, SceneSpec, FAMILY};
use std::path::Path;
use std::time::Instant;

mod common;
use common::{cpu_s, detect_any};

fn write_scene(dir: &Path, name: &str, spec: &SceneSpec) -> anyhow::Result<usize> {
    write_frames(dir, name, spec, &render_scene(spec))
}

fn write_frames(
    dir: &Path,
    name: &str,
    spec: &SceneSpec,
    frames: &[Frame],
) -> anyhow::Result<usize> {
    for (k, f) in frames.iter().enumerate() {
        let stem = format!("{name}_i{k}");
        let (w, h) = (f.image.width() as u32, f.image.height() as u32);
        let px: Vec<u8> = f
            .image
            .data()
            .iter()
            .map(|&v| v.round().clamp(0.0, 255.0) as u8)
            .collect();
        image::GrayImage::from_raw(w, h, px)
            .ok_or_else(|| anyhow::anyhow!("image buffer"))?
            .save(dir.join(format!("{stem}.png")))?;
        let truth = serde_json::json!({
            "width": w,
            "height": h,
            "seed": spec.seed,
            "psf_sigma_px": spec.psf_sigma_px,
            "noise_dn": spec.noise_dn,
            "dot_scale": spec.dot_scale,
            "targets": f.targets,
            "distractors": f.distractors,
        });
        std::fs::write(
            dir.join(format!("{stem}.truth.json")),
            serde_json::to_string(&truth)?,
        )?;
        let coded = f.targets.iter().filter(|t| t.kind == "coded").count();
        println!(
            "wrote {stem}.png ({w}x{h}, {} targets, {coded} coded)",
            f.targets.len()
        );
    }
    Ok(frames.len())
}

fn write(dir: &Path, seeds: &[u64]) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir)?;
    for &seed in seeds {
        for spec in scenes_for_seed(seed, 2400, 1600, 2, true) {
            if spec.kind == SceneKind::CentreLarge {
                write_scene(dir, &format!("centre_s{seed}"), &spec)?;
            }
        }
    }
    if let Some(&seed) = seeds.first() {
        for spec in scenes_for_seed(seed, 6000, 4000, 1, true) {
            if spec.kind == SceneKind::CentreLarge {
                write_scene(dir, &format!("big24mp_s{seed}"), &spec)?;
                let frame = render_dense(&spec)?;
                write_frames(dir, &format!("dense24mp_s{seed}"), &spec, &[frame])?;
            }
        }
    }
    Ok(())
}

/// The scene's cage (`scene_cage`: turned, dots scaled, two thirds coded) with a second copy of
/// every target shifted by 0.175 m along its print's x axis (half the back wall's grid step;
/// the copies of the rods, posts and floor targets stand beside the originals), the copies
/// coded (`metashape12` numbers after the cage's own, as long as the family has codes) or else
/// uncoded (labels 2001…): 248 targets, 161 of them coded.
fn dense_cage(spec: &SceneSpec) -> Cage {
    let mut cage = scene_cage(spec);
    let mut next = cage
        .targets
        .iter()
        .filter(|t| t.kind != TargetKind::Uncoded)
        .map(|t| t.label)
        .max()
        .unwrap_or(0)
        + 1;
    let mut plain = 2000;
    let copies: Vec<CageTarget> = cage
        .targets
        .iter()
        .map(|t| {
            let (x, _) = t.print_axes();
            let (label, kind) = if next <= FAMILY.count() {
                next += 1;
                (next - 1, TargetKind::Coded(FAMILY))
            } else {
                plain += 1;
                (plain, TargetKind::Uncoded)
            };
            CageTarget {
                label,
                kind,
                xyz_m: t.xyz_m + x * 0.175,
                ..t.clone()
            }
        })
        .collect();
    cage.targets.extend(copies);
    cage
}

/// One exposure of [`dense_cage`] with the hazards and render options of `scenes.rs`'s
/// scenario for `spec` (`scene_config`: a centre-accuracy scene, 16 × 16 edge subsamples, the
/// given noise), taken from the one of the scenario's 33 stations that sees the most coded targets.
fn render_dense(spec: &SceneSpec) -> anyhow::Result<Frame> {
    let mut c = scenes::scene_config(spec);
    c.cage = dense_cage(spec);
    c.max_images = None;
    let s = build_scenario(c)?;
    let prints = scenario_prints(&s);
    let (i, truth) = (0..s.exposures.len())
        .filter_map(|i| Some((i, image_truth(&s, &prints, i)?)))
        .max_by_key(|(i, t)| {
            let coded = t.targets.iter().filter(|t| t.kind == "coded").count();
            (coded, std::cmp::Reverse(*i))
        })
        .ok_or_else(|| anyhow::anyhow!("no exposure"))?;
    let img = render_exposure(&s, &prints, i).ok_or_else(|| anyhow::anyhow!("exposure {i}"))?;
    let data: Vec<f32> = img.data.iter().map(|&v| f32::from(v)).collect();
    Ok(Frame {
        image: GrayImageF32::new(img.width as usize, img.height as usize, data)?,
        targets: truth.targets,
        distractors: truth.distractors,
    })
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

fn time(path: &Path, reps: usize) -> anyhow::Result<()> {
    // The options `boresight detect` uses by default.
    let opts = DetectOptions {
        codebook: Some(CodeBook::from_family(Family::Metashape12)),
        ..DetectOptions::default()
    };
    let t0 = Instant::now();
    let g = load_gray(path)?.gray;
    let decode_s = t0.elapsed().as_secs_f64();
    let (mut wall, mut cpu) = (Vec::new(), Vec::new());
    let mut n = 0;
    for _ in 0..reps.max(1) {
        let c0 = cpu_s();
        let t = Instant::now();
        n = detect_any(&g, &opts)?.targets.len();
        wall.push(t.elapsed().as_secs_f64());
        cpu.push(cpu_s() - c0);
    }
    println!(
        "boresight decode_s={decode_s:.4} after_decode_s={:.4} after_decode_cpu_s={:.2} targets={n} threads={}",
        median(wall),
        median(cpu),
        rayon::current_num_threads()
    );
    Ok(())
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.first().map(String::as_str) {
        Some("--write") if args.len() >= 2 => {
            let seeds: Vec<u64> = args
                .get(2)
                .map_or("21,22", String::as_str)
                .split(',')
                .filter_map(|s| s.trim().parse().ok())
                .collect();
            write(Path::new(&args[1]), &seeds)
        }
        Some("--time") if args.len() >= 2 => {
            let reps = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(5);
            time(Path::new(&args[1]), reps)
        }
        _ => {
            println!(
                "usage: peeracc_scenes --write DIR [SEEDS] | --time IMAGE [REPS] (see the file's doc)"
            );
            Ok(())
        }
    }
}
