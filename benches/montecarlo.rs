//! Monte-Carlo benchmark of the boresight calibration (issue #6 deliverable 8): terrestrial
//! and airborne simulated campaigns, 30 seeds each (`MC_SEEDS` overrides), both methods.
//! Prints per scenario: (a) the std dev of error/σ pooled over the six mount components,
//! (b) the RMS error per component of Method 2 vs Method 1, (c) the predicted σ vs the
//! Monte-Carlo spread, (d) the checkpoint RMS of direct georeferencing vs its
//! covariance-predicted RMS. Run: `cargo bench --bench montecarlo`.

#[path = "montecarlo/mc.rs"]
mod mc;

use boresight::sim::ScenarioKind;

fn main() {
    let n: u64 = std::env::var("MC_SEEDS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(30);
    let only = std::env::var("MC_ONLY").unwrap_or_default();
    let seeds: Vec<u64> = (1..=n).collect();
    for (name, kind) in [
        ("terrestrial", ScenarioKind::Terrestrial),
        (
            "airborne (calibrate on both heights, check on an independent flight)",
            ScenarioKind::Airborne,
        ),
    ] {
        if !only.is_empty() && !name.starts_with(&only) {
            continue;
        }
        let setup = mc::Setup {
            kind,
            max_images: None,
            pixel_sigma_px: 0.05,
            fix_intrinsics: std::env::var("MC_FIX_INTRINSICS").is_ok(),
        };
        let t = std::time::Instant::now();
        let rs = mc::run_seeds(&setup, &seeds);
        let mut ok = Vec::new();
        for r in rs {
            match r {
                Ok(r) => ok.push(r),
                Err(e) => eprintln!("{name}: {e}"),
            }
        }
        let s = mc::summarise(&ok);
        println!("{}", mc::report(name, &s));
        println!(
            "({} of {} seeds succeeded, {:.1} s)\n",
            ok.len(),
            seeds.len(),
            t.elapsed().as_secs_f64()
        );
        if std::env::var("MC_VERBOSE").is_ok() {
            for r in &ok {
                println!(
                    "seed {}: σ0 {:.3} M2 z {:?} M1 z {:?} warnings {:?}",
                    r.seed,
                    r.m2_sigma0,
                    (0..6)
                        .map(|k| format!("{:.2}", r.m2_error[k] / r.m2_sigma[k]))
                        .collect::<Vec<_>>(),
                    (0..6)
                        .map(|k| format!("{:.2}", r.m1_error[k] / r.m1_sigma[k]))
                        .collect::<Vec<_>>(),
                    r.m2_warnings
                );
                if let Some(f) = &r.m1_failure {
                    println!("  Method 1 failed: {f}");
                }
            }
        }
    }
}
