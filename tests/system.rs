//! Tests: the system calibration (`boresight::system`), both methods, against the
//! simulator's truth (its frames and POS are computed independently in `sim::frames`).

use boresight::camera::{AnyLens, LensModel, OpenCv};
use boresight::sim::{build_scenario, ScenarioConfig};
use boresight::system::simulated::{simulated_campaign, Campaign, CampaignOptions};
use boresight::system::{integrated, two_step, SystemOptions};

/// The simulator's 3000 × 2000 OpenCV-5 camera.
fn lens() -> AnyLens {
    AnyLens::OpenCv(
        OpenCv::new(
            2333.3,
            2333.3,
            1499.5 + 3.2,
            999.5 - 2.1,
            vec![-0.08, 0.05, 1e-4, -5e-5, -0.01],
        )
        .unwrap(),
    )
}

fn terrestrial(noise: bool, seed: u64) -> Campaign {
    let mut c = ScenarioConfig::terrestrial(lens(), 3000, 2000);
    c.noise.enabled = noise;
    c.seed = seed;
    let s = build_scenario(c).unwrap();
    simulated_campaign(
        &s,
        &CampaignOptions {
            pixel_sigma_px: 0.05,
            pixel_noise: noise,
            survey_noise: noise,
            seed,
            ..CampaignOptions::default()
        },
    )
}

/// Start the lens away from the truth: focal 1 % long, principal point 5 px off, no
/// distortion.
fn perturbed(c: &mut Campaign) {
    if let AnyLens::OpenCv(m) = &mut c.camera.initial.lens {
        m.fx *= 1.01;
        m.fy *= 1.01;
        m.cx += 5.0;
        m.cy -= 5.0;
        m.dist.iter_mut().for_each(|d| *d = 0.0);
    }
}

fn mount_errors(c: &Campaign, cal: &boresight::calib::SystemCalibration) -> [f64; 6] {
    let a = cal.angles;
    [
        a.theta_x_rad - c.true_boresight_rad[0],
        a.theta_y_rad - c.true_boresight_rad[1],
        a.theta_z_rad - c.true_boresight_rad[2],
        cal.lever_arm_body_m.x - c.true_lever_arm_m.x,
        cal.lever_arm_body_m.y - c.true_lever_arm_m.y,
        cal.lever_arm_body_m.z - c.true_lever_arm_m.z,
    ]
}

#[test]
fn integrated_recovers_the_truth_from_exact_data_without_control() {
    let mut c = terrestrial(false, 1);
    perturbed(&mut c);
    // No control at all: every surveyed point is a checkpoint (the datum comes from the POS).
    for p in &mut c.points {
        p.role = boresight::system::PointRole::Check;
    }
    // Without control two things are (nearly) inseparable: the principal point from the
    // boresight (both turn the image in the camera frame, for every image alike), and the
    // vertical lever arm of a level vehicle from the height of the free points. Hold the
    // principal point at its (lab) value and the vertical lever arm at its measured value.
    c.camera.free_lever_arm = [true, true, false];
    c.camera.lever_arm_body_m.z = c.true_lever_arm_m.z;
    if let (AnyLens::OpenCv(m), AnyLens::OpenCv(t)) =
        (&mut c.camera.initial.lens, &c.true_camera.lens)
    {
        m.cx = t.cx;
        m.cy = t.cy;
    }
    c.camera.fixed_params = vec!["cx".into(), "cy".into()];
    let r = integrated(
        &c.frame,
        std::slice::from_ref(&c.camera),
        &c.images,
        &c.points,
        &SystemOptions::default(),
    )
    .unwrap();
    let e = mount_errors(&c, &r.calibrations[0]);
    for (k, v) in e.iter().enumerate() {
        let tol = if k < 3 { 1e-7 } else { 1e-5 };
        assert!(v.abs() < tol, "component {k}: error {v}");
    }
    // The lens comes back too.
    assert!(
        r.warnings.is_empty() || r.warnings.iter().all(|w| !w.contains("principal")),
        "{:?}",
        r.warnings
    );
    let got = r.calibrations[0].camera.lens.params();
    let want = c.true_camera.lens.params();
    for (g, w) in got.iter().zip(&want) {
        assert!(
            (g - w).abs() < 1e-5 * (1.0 + w.abs()),
            "{got:?} vs {want:?}"
        );
    }
    // Body_from_cam is R_c^b · M, the full matrix.
    let want_bfc = boresight::geom::body_from_cam(
        &boresight::geom::BoresightAngles::new(
            c.true_boresight_rad[0],
            c.true_boresight_rad[1],
            c.true_boresight_rad[2],
        ),
        &c.camera.mount,
    );
    assert!((r.calibrations[0].body_from_cam - want_bfc).abs().max() < 1e-7);
    // Checkpoints land on the truth.
    for p in &r.points {
        let t = c.true_points.iter().find(|(l, _)| *l == p.label).unwrap().1;
        let d = nalgebra::Vector3::from(p.position_map_m) - t;
        assert!(d.norm() < 1e-4, "point {}: {d}", p.label);
    }
    assert!(r.rms_reprojection_px < 1e-5, "{}", r.rms_reprojection_px);
}

#[test]
fn integrated_errors_are_within_their_sigma_with_noisy_pos_and_pixels() {
    let mut worst: f64 = 0.0;
    for seed in [3, 4] {
        let mut c = terrestrial(true, seed);
        perturbed(&mut c);
        let opts = SystemOptions {
            pos_correlation_time_s: c.pos_correlation_time_s,
            ..SystemOptions::default()
        };
        let r = integrated(
            &c.frame,
            std::slice::from_ref(&c.camera),
            &c.images,
            &c.points,
            &opts,
        )
        .unwrap();
        let cal = &r.calibrations[0];
        let sig = cal.sigma().unwrap();
        let e = mount_errors(&c, cal);
        for k in 0..6 {
            assert!(sig[k] > 0.0 && sig[k].is_finite(), "{sig:?}");
            worst = worst.max((e[k] / sig[k]).abs());
        }
        assert!(r.sigma0 > 0.7 && r.sigma0 < 1.3, "σ0 {}", r.sigma0);
        // Boresight to a few thousandths of a degree, lever arm to a few mm.
        assert!(sig[..3].iter().all(|s| s.to_degrees() < 0.01), "{sig:?}");
        assert!(sig[3..].iter().all(|s| *s < 0.02), "{sig:?}");
        assert_eq!(r.predicted_sigma.len(), 1);
    }
    assert!(worst < 4.5, "largest normalised error {worst}");
}

#[test]
fn two_step_recovers_the_truth_from_exact_data_and_is_honest_with_noise() {
    let mut c = terrestrial(false, 1);
    perturbed(&mut c);
    let r = two_step(
        &c.frame,
        std::slice::from_ref(&c.camera),
        &c.images,
        &c.points,
        &SystemOptions::default(),
    )
    .unwrap();
    let e = mount_errors(&c, &r[0].calibration);
    for (k, v) in e.iter().enumerate() {
        let tol = if k < 3 { 1e-7 } else { 1e-5 };
        assert!(v.abs() < tol, "component {k}: error {v}");
    }
    assert_eq!(r[0].images.len(), c.images.len());
    let mut c = terrestrial(true, 5);
    perturbed(&mut c);
    let opts = SystemOptions {
        pos_correlation_time_s: c.pos_correlation_time_s,
        ..SystemOptions::default()
    };
    let r = two_step(
        &c.frame,
        std::slice::from_ref(&c.camera),
        &c.images,
        &c.points,
        &opts,
    )
    .unwrap();
    let cal = &r[0].calibration;
    let sig = cal.sigma().unwrap();
    let e = mount_errors(&c, cal);
    for k in 0..6 {
        assert!(
            (e[k] / sig[k]).abs() < 4.5,
            "component {k}: {} vs σ {}",
            e[k],
            sig[k]
        );
    }
    assert!(r[0].effective_images <= c.images.len() as f64);
}

/// Method 2 with `data_snooping`: image points given gross errors (2–3 px against σ 0.05 px)
/// are rejected first and listed with image and label, the POS observations are not
/// tested, and the mount stays within its σ of the truth; without snooping the blunders
/// pull σ0 well above 1 (1.7 here).
#[test]
fn integrated_data_snooping_rejects_injected_blunders() {
    let mut c = terrestrial(true, 5);
    perturbed(&mut c);
    let mut blunders = Vec::new();
    for (i, (dx, dy)) in [(2usize, (2.0, 0.0)), (9, (0.0, -3.0)), (17, (2.0, 2.0))] {
        let img = &mut c.images[i];
        let q = &mut img.points[5];
        q.x_px += dx;
        q.y_px += dy;
        blunders.push((img.name.clone(), q.label));
    }
    blunders.sort();
    let opts = |snoop: Option<f64>| SystemOptions {
        pos_correlation_time_s: c.pos_correlation_time_s,
        data_snooping: snoop,
        ..SystemOptions::default()
    };
    let run = |o: &SystemOptions| {
        integrated(
            &c.frame,
            std::slice::from_ref(&c.camera),
            &c.images,
            &c.points,
            o,
        )
        .unwrap()
    };
    let plain = run(&opts(None));
    assert!(plain.rejected.is_empty());
    assert!(plain.sigma0 > 1.4, "σ0 with blunders {}", plain.sigma0);
    let r = run(&opts(Some(3.29)));
    assert!(r.rejected.len() >= 3, "{:?}", r.rejected);
    let mut first: Vec<(String, u64)> = r.rejected[..3]
        .iter()
        .map(|x| (x.image.clone().unwrap(), x.label))
        .collect();
    first.sort();
    assert_eq!(first, blunders, "{:?}", r.rejected);
    // Baarda's test at α0 = 0.001 per component also rejects about 0.1 % of the good
    // observations, all from the noise tail (|w| < 4.5: probability 1 − 7e-6 each).
    for x in &r.rejected[3..] {
        assert!(
            x.w.abs() < 4.5,
            "a good observation rejected with w = {}",
            x.w
        );
    }
    let components: usize = 2 * r
        .images
        .iter()
        .map(|im| im.residuals_px.len())
        .sum::<usize>();
    let expected = 0.001 * components as f64;
    assert!(
        ((r.rejected.len() - 3) as f64) < 3.0 * expected + 3.0,
        "{} false alarms, {expected:.1} expected",
        r.rejected.len() - 3
    );
    for x in &r.rejected[..3] {
        let e = x.residual_px.expect("final residual");
        assert!(e[0].hypot(e[1]) > 1.5, "{x:?}");
    }
    // The rejected observations are out of the residual lists.
    for (name, label) in &blunders {
        let img = r.images.iter().find(|im| &im.name == name).unwrap();
        assert!(img.residuals_px.iter().all(|(l, _)| l != label));
    }
    assert!(r.sigma0 > 0.7 && r.sigma0 < 1.3, "σ0 {}", r.sigma0);
    let cal = &r.calibrations[0];
    let sig = cal.sigma().unwrap();
    let e = mount_errors(&c, cal);
    for k in 0..6 {
        assert!(
            (e[k] / sig[k]).abs() < 4.5,
            "component {k}: {} σ",
            e[k] / sig[k]
        );
    }
}
