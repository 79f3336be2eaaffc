//! Tests: a reduced Monte-Carlo run of the boresight calibration (issue #6 deliverable 8)
//! and a fault case flagged by the adjustment's χ² test. The experiment is the benchmark's
//! (`benches/montecarlo/mc.rs`); truth from the simulator.

#[path = "../benches/montecarlo/mc.rs"]
mod mc;

use boresight::sim::ScenarioKind;
use boresight::system::integrated;

fn terrestrial(max_images: Option<usize>) -> mc::Setup {
    mc::Setup {
        kind: ScenarioKind::Terrestrial,
        max_images,
        pixel_sigma_px: 0.05,
    }
}

/// 6 seeds of the terrestrial campaign: Method 2's σ are honest (error/σ pooled over the six
/// mount components has a standard deviation near 1; a σ scaled wrongly by a factor 2 fails)
/// and its predicted σ match the reported ones.
#[test]
fn integrated_sigma_are_honest_over_seeds() {
    let setup = terrestrial(None);
    let seeds: Vec<u64> = (101..107).collect();
    let rs: Vec<mc::SeedResult> = mc::run_seeds(&setup, &seeds)
        .into_iter()
        .collect::<Result<_, _>>()
        .unwrap();
    let s = mc::summarise(&rs);
    // 36 pooled values: the sample sd of a unit normal is within ±0.35 at ~3σ.
    assert!(
        s.m2_normalised_sd > 0.6 && s.m2_normalised_sd < 1.5,
        "pooled sd of error/σ {}",
        s.m2_normalised_sd
    );
    assert!(
        s.mean_sigma0 > 0.85 && s.mean_sigma0 < 1.15,
        "σ0 {}",
        s.mean_sigma0
    );
    for k in 0..6 {
        let q = s.m2_predicted[k] / s.m2_reported[k];
        assert!(q > 0.8 && q < 1.25, "component {k}: predicted/reported {q}");
    }
}

/// A lever arm with the wrong sign of y, held fixed, fails the χ² test; the correct one
/// passes.
#[test]
fn wrong_lever_arm_sign_fails_the_chi2_test() {
    let setup = terrestrial(None);
    let sc = mc::seed_campaign(&setup, 7);
    let c = &sc.campaign;
    let opts = mc::options(c);
    let mut cam = c.camera.clone();
    cam.free_lever_arm = [false; 3];
    cam.lever_arm_body_m = c.true_lever_arm_m;
    let good = integrated(
        &c.frame,
        std::slice::from_ref(&cam),
        &c.images,
        &c.points,
        &opts,
    )
    .unwrap();
    cam.lever_arm_body_m.y = -cam.lever_arm_body_m.y;
    let bad = integrated(
        &c.frame,
        std::slice::from_ref(&cam),
        &c.images,
        &c.points,
        &opts,
    )
    .unwrap();
    assert!(good.chi2_passed, "correct campaign: σ0 {}", good.sigma0);
    assert!(
        !bad.chi2_passed && bad.sigma0 > 1.5,
        "wrong sign: σ0 {}",
        bad.sigma0
    );
}
