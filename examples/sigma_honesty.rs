//! σ honesty of the camera self-calibration, full size (issue 5): the simulator's terrestrial
//! scenario with its default OpenCV-5 camera at 3000 × 2000, every exposure and every cage
//! target, exact projections plus Gaussian noise; 30 noisy calibrations. Prints the mean and
//! standard deviation of the intrinsics' normalised errors (estimate − truth)/σ pooled over
//! all nine parameters and the 30 runs (the issue asks for 1 ± 0.15), and the per-parameter
//! RMS.
//!
//! Run: `cargo run --release --example sigma_honesty [RUNS] [SIGMA_PX]`.

use boresight::calib::{
    calibrate, CalibrationInput, CalibrationOptions, ImageObservations, ModelFamily, ObjectPoint,
    Observation, PointStatus,
};
use boresight::camera::{AnyLens, LensModel, OpenCv};
use boresight::sim::rng::Rng;
use boresight::sim::{build_scenario, ScenarioConfig};
use rayon::prelude::*;
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let runs: u64 = args.get(1).map_or(Ok(30), |s| s.parse())?;
    let sigma_px: f64 = args.get(2).map_or(Ok(0.3), |s| s.parse())?;
    let (w, h) = (3000u32, 2000u32);
    let lens = OpenCv::new(
        2333.3,
        2333.3,
        (f64::from(w) - 1.0) / 2.0 + 3.2,
        (f64::from(h) - 1.0) / 2.0 - 2.1,
        vec![-0.08, 0.05, 1e-4, -5e-5, -0.01],
    )?;
    let sc = build_scenario(ScenarioConfig::terrestrial(
        AnyLens::OpenCv(lens.clone()),
        w,
        h,
    ))?;
    let cage = &sc.config.cage;
    let points: Vec<ObjectPoint> = cage
        .targets
        .iter()
        .map(|t| ObjectPoint {
            label: u64::from(t.label),
            xyz: [t.xyz_m.x, t.xyz_m.y, t.xyz_m.z],
            status: PointStatus::Fixed,
        })
        .collect();
    let mut exact: Vec<Vec<(u64, [f64; 2])>> = Vec::new();
    for i in 0..sc.exposures.len() {
        let Some(pose) = sc.camera_pose(i) else {
            continue;
        };
        let r = pose.cam_from_world * sc.world_from_cage_rotation;
        let t = pose.cam_from_world * (sc.world_from_cage_translation_m - pose.centre_world_m);
        let centre = r.transpose() * (-t);
        let mut obs = Vec::new();
        for tg in &cage.targets {
            let p = r * tg.xyz_m + t;
            if p.z <= 0.1 || tg.normal.dot(&(centre - tg.xyz_m)) <= 0.0 {
                continue;
            }
            let Ok(q) = lens.project(&p) else { continue };
            if q.x >= 0.0 && q.y >= 0.0 && q.x <= f64::from(w) - 1.0 && q.y <= f64::from(h) - 1.0 {
                obs.push((u64::from(tg.label), [q.x, q.y]));
            }
        }
        if obs.len() >= 6 {
            exact.push(obs);
        }
    }
    let n_obs: usize = exact.iter().map(Vec::len).sum();
    println!(
        "{} images, {} targets, {n_obs} observations, σ = {sigma_px} px, {runs} runs",
        exact.len(),
        points.len()
    );
    let truth = lens.params();
    let t0 = Instant::now();
    let per_run: Vec<Result<Vec<f64>, String>> = (0..runs)
        .into_par_iter()
        .map(|k| {
            let mut rng = Rng::new(20_000 + k, 7);
            let images = exact
                .iter()
                .enumerate()
                .map(|(i, obs)| ImageObservations {
                    name: format!("img {i}"),
                    observations: obs
                        .iter()
                        .map(|&(label, q)| Observation {
                            label,
                            x_px: q[0] + sigma_px * rng.normal(),
                            y_px: q[1] + sigma_px * rng.normal(),
                            sigma_px,
                        })
                        .collect(),
                })
                .collect();
            let input = CalibrationInput {
                model: ModelFamily::OpenCv(5),
                width_px: w,
                height_px: h,
                images,
                object_points: points.clone(),
                options: CalibrationOptions::default(),
            };
            let out = calibrate(&input).map_err(|e| e.to_string())?;
            if !out.summary.converged() {
                return Err(out.summary.message);
            }
            out.intrinsics
                .iter()
                .zip(&truth)
                .map(|(p, t)| {
                    p.sigma
                        .map(|s| (p.value - t) / s)
                        .ok_or_else(|| format!("{} has no σ", p.name))
                })
                .collect()
        })
        .collect();
    let mut z: Vec<Vec<f64>> = Vec::new();
    for r in per_run {
        z.push(r?);
    }
    let all: Vec<f64> = z.iter().flatten().copied().collect();
    let n = all.len() as f64;
    let mean = all.iter().sum::<f64>() / n;
    let sd = (all.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    println!(
        "normalised errors over {} values: mean {mean:.3}, standard deviation {sd:.3} ({:.1} s)",
        all.len(),
        t0.elapsed().as_secs_f64()
    );
    for (k, spec) in lens.param_specs().iter().enumerate() {
        let rms = (z.iter().map(|r| r[k] * r[k]).sum::<f64>() / z.len() as f64).sqrt();
        println!("  {:>3}: RMS of normalised error {rms:.3}", spec.name);
    }
    Ok(())
}
