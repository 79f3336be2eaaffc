//! σ honesty of detections (issue 4, deliverable 2; sigma1): the `sigma_px` that
//! `detect_coded_targets` reports must be the standard error of each centre coordinate, so that
//! the bundle adjustment's a-posteriori σ0 is ≈ 1 on detected images. Against the simulator's
//! truth: z = error / `sigma_px` per axis, z RMS within [0.7, 1.4] for coded targets and
//! uncoded dots, small (r < 6 px, the intensity-model refinement) and large, in every group of
//! at least 30 detections. Seeds 61, 62 (accuracy-benchmark scenes) and 3 (the demo scene) were
//! not used to choose the σ model (that used seeds 1–7, 11 and the demo's seed 1).

// The scenes and their truth, shared with `tests/detacc.rs` (a private module there, so it is
// loaded again here).
#[allow(clippy::duplicate_mod)]
#[path = "../benches/detect_accuracy/scenes.rs"]
mod scenes;

use scenes::{demo_sigma_records, run_scene, scenes_for_seed, sigma_stats, SigmaRecord};

/// Checks z RMS of coded / uncoded × small / large; returns the number of groups checked.
fn check_groups(what: &str, recs: &[SigmaRecord]) -> usize {
    let mut checked = 0;
    let mut bad = Vec::new();
    for coded in [true, false] {
        for (name, lo, hi) in [
            ("all", 0.0, f64::INFINITY),
            ("r < 6 px", 0.0, 6.0),
            ("r ≥ 6 px", 6.0, f64::INFINITY),
        ] {
            let Some(s) = sigma_stats(recs, |r| {
                r.coded == coded && r.radius_px >= lo && r.radius_px < hi
            }) else {
                continue;
            };
            let kind = if coded { "coded" } else { "uncoded" };
            eprintln!(
                "{what}: {kind} {name}: n {} z RMS {:.3}, median σ {:.4} px, RMS error {:.4} px",
                s.n, s.z_rms, s.median_sigma_px, s.rms_error_px
            );
            if s.n >= 30 {
                checked += 1;
                if !(0.7..=1.4).contains(&s.z_rms) {
                    bad.push(format!("{kind} {name}: z RMS {:.3} (n {})", s.z_rms, s.n));
                }
            }
        }
    }
    assert!(bad.is_empty(), "{what}: dishonest σ: {bad:?}");
    checked
}

/// The accuracy benchmark's seven scenes (every hazard, blur σ 0.5–1.5 px, motion blur, low
/// contrast, 2–12 px dots, viewing angles to 80°) of seeds 61 and 62, two 1200 × 800 exposures
/// each: the σ of coded targets and uncoded dots is honest, small and large.
#[test]
fn detection_sigma_is_honest_on_the_benchmark_scenes() {
    let mut recs = Vec::new();
    for seed in [61, 62] {
        for spec in scenes_for_seed(seed, 1200, 800, 2, true) {
            let (scores, _) = run_scene(&spec);
            recs.extend(scores.into_iter().flat_map(|s| s.sigma));
        }
    }
    let checked = check_groups("benchmark scenes, seeds 61, 62", &recs);
    assert!(checked >= 5, "only {checked} groups of ≥ 30 detections");
}

/// The `boresight demo` scene (the shipped cage, 3000 × 2000, renderer defaults: dots of
/// 2–6 px), seed 3, three exposures: coded and uncoded σ honest. The demo's Method 2 σ0 was
/// 1.30 with the earlier σ (BENCHMARKS.md, sigma1).
#[test]
fn detection_sigma_is_honest_on_the_demo_scene() {
    let recs = demo_sigma_records(3, 3000, 2000, 3);
    let checked = check_groups("demo scene, seed 3", &recs);
    assert!(checked >= 3, "only {checked} groups of ≥ 30 detections");
}
