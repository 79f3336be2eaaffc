//! Tests: a reduced Monte-Carlo run of the boresight calibration (issue #6 deliverable 8)
//! and a fault case flagged by the adjustment's χ² test. The experiment is the benchmark's
//! (`benches/montecarlo/mc.rs`); truth from the simulator.

#[path = "../benches/montecarlo/mc.rs"]
pub(crate) mod mc;

use boresight::sim::ScenarioKind;
use boresight::system::integrated;

fn terrestrial(max_images: Option<usize>) -> mc::Setup {
    mc::Setup {
        kind: ScenarioKind::Terrestrial,
        max_images,
        pixel_sigma_px: 0.05,
        fix_intrinsics: false,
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

/// The residual-check warnings of a result (σ0 χ² failure, systematic POS residuals).
fn fault_warnings(r: &boresight::system::IntegratedResult) -> Vec<&String> {
    r.warnings
        .iter()
        .filter(|w| w.contains("χ² test") || w.contains("systematic"))
        .collect()
}

/// A lever arm with the wrong sign of y, held fixed, fails the χ² test and leaves
/// systematic POS position residuals, said in words; the correct one passes unflagged.
#[test]
fn wrong_lever_arm_sign_is_flagged_by_the_residuals() {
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
    assert!(fault_warnings(&good).is_empty(), "{:?}", good.warnings);
    assert!(
        !bad.chi2_passed && bad.sigma0 > 1.5,
        "wrong sign: σ0 {}",
        bad.sigma0
    );
    let w = fault_warnings(&bad);
    assert!(w.iter().any(|w| w.contains("χ² test")), "{w:?}");
    assert!(
        w.iter()
            .any(|w| w.contains("position residuals are systematic") && w.contains("lever arm")),
        "{w:?}"
    );
}

/// Roll and pitch swapped in the POS (terrestrial: the stations turn the vehicle in roll and
/// pitch) are flagged: σ0 fails the χ² test and the attitude residuals are systematic.
#[test]
fn swapped_roll_and_pitch_are_flagged_by_the_residuals() {
    let setup = terrestrial(None);
    let sc = mc::seed_campaign(&setup, 8);
    let c = &sc.campaign;
    let opts = mc::options(c);
    let good = integrated(
        &c.frame,
        std::slice::from_ref(&c.camera),
        &c.images,
        &c.points,
        &opts,
    )
    .unwrap();
    assert!(fault_warnings(&good).is_empty(), "{:?}", good.warnings);
    let mut images = c.images.clone();
    for i in &mut images {
        std::mem::swap(&mut i.pos.roll_rad, &mut i.pos.pitch_rad);
    }
    match integrated(
        &c.frame,
        std::slice::from_ref(&c.camera),
        &images,
        &c.points,
        &opts,
    ) {
        Ok(bad) => {
            assert!(!bad.chi2_passed, "σ0 {}", bad.sigma0);
            let w = fault_warnings(&bad);
            assert!(w.iter().any(|w| w.contains("χ² test")), "{w:?}");
            assert!(
                w.iter()
                    .any(|w| w.contains("attitude residuals are systematic")),
                "{w:?}"
            );
        }
        // Wildly wrong attitudes put measured points behind the camera at the start: the
        // adjustment refuses with the likely cause in words, which flags the fault too.
        Err(e) => {
            let m = e.to_string();
            assert!(
                matches!(e, boresight::system::SystemError::Degenerate { .. })
                    && m.contains("swapped roll and pitch"),
                "{m}"
            );
        }
    }
}
