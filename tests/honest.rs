//! Honest uncertainties of the boresight calibration (issue #6 deliverables 3, 5, 8 and its
//! "Done when"): the two-step σ model, the time-correlated direct-georeferencing prediction
//! with the cross-covariance of a calibration checked on its own images, the airborne
//! calibration flight at two heights, and a 1-second exposure-time offset flagged by the
//! residuals. References: the simulator's truth and explicit Monte-Carlo draws; the campaign
//! experiment is the benchmark's (`benches/montecarlo/mc.rs`).

use crate::montecarlo::mc;

use boresight::calib::result::{CalibrationMethod, SystemCalibration};
use boresight::camera::{AnyLens, Camera, LensModel, Pinhole};
use boresight::geom::{BoresightAngles, Geodetic, LocalTangentFrame};
use boresight::georef::{
    camera_pose_from_imu, direct_georeference_correlated, Checkpoint, GeorefOptions, ImageObs,
    ImageStochastics, ImuPose, PairSelection, PointObs, PoseSigma,
};
use boresight::sim::rng::Rng;
use boresight::sim::{build_scenario, ScenarioConfig, ScenarioKind};
use boresight::system::integrated;
use nalgebra::{Matrix3, Matrix6, Vector3};

fn setup(kind: ScenarioKind) -> mc::Setup {
    mc::Setup {
        kind,
        max_images: None,
        pixel_sigma_px: 0.05,
        fix_intrinsics: false,
    }
}

fn pooled_sd(z: &[f64]) -> f64 {
    (z.iter().map(|v| v * v).sum::<f64>() / z.len() as f64).sqrt()
}

/// Terrestrial, 6 seeds: Method 1's σ (step-1 covariance ⊕ time-correlated POS) are honest —
/// error/σ pooled over the six components has a standard deviation near 1 and no component
/// is far below (the old model, the sample covariance over an effective image count, gave
/// 0.14–0.19 on Θy, Θz, lever y and z); and the checkpoint RMS of direct georeferencing on
/// the calibration's own images matches its prediction (time-correlated POS plus the
/// cross-covariance with the calibration), which the old independent-POS prediction did not.
#[test]
fn two_step_sigma_and_checkpoint_prediction_are_honest_over_seeds() {
    let seeds: Vec<u64> = (201..207).collect();
    let rs: Vec<mc::SeedResult> = mc::run_seeds(&setup(ScenarioKind::Terrestrial), &seeds)
        .into_iter()
        .collect::<Result<_, _>>()
        .unwrap();
    assert!(rs.iter().all(|r| r.m1_failure.is_none()));
    let z: Vec<f64> = rs
        .iter()
        .flat_map(|r| (0..6).map(move |k| r.m1_error[k] / r.m1_sigma[k]))
        .collect();
    // 36 values: the sample sd of unit normals is within ±0.35 of 1 at ~3σ.
    let sd = pooled_sd(&z);
    assert!(sd > 0.65 && sd < 1.45, "Method 1 pooled sd of error/σ {sd}");
    for k in 0..6 {
        let zk: Vec<f64> = rs.iter().map(|r| r.m1_error[k] / r.m1_sigma[k]).collect();
        // 6 values: sd > 0.3 except with probability < 0.2 %.
        assert!(pooled_sd(&zk) > 0.3, "component {k}: sd {}", pooled_sd(&zk));
    }
    let s = mc::summarise(&rs);
    let q: Vec<f64> = (0..3)
        .map(|k| s.checkpoint_rms[k] / s.checkpoint_predicted_rms[k])
        .collect();
    let q_old: Vec<f64> = (0..3)
        .map(|k| s.checkpoint_rms[k] / s.checkpoint_predicted_rms_independent[k])
        .collect();
    for k in 0..3 {
        // The residuals of one seed share its calibration and POS errors: 6 seeds are about
        // 6 independent samples per axis, so the RMS ratio of a right model is within
        // [0.5, 1.7] at ~99 % (the 30-seed benchmark pins it down).
        assert!(
            q[k] > 0.5 && q[k] < 1.7,
            "RMS / predicted {q:?} (old model {q_old:?})"
        );
        // The time correlation raises the prediction well above the independent model's.
        assert!(
            q_old[k] > 1.25 * q[k],
            "RMS / predicted {q:?}, old model {q_old:?}"
        );
    }
}

/// Airborne, flown as a calibration flight (two heights with cross strips, checked on an
/// independent flight), 3 seeds: the second height separates the lever arm's z from the
/// principal distance (σ of lever z below 0.3 m; one height gives ρ = −1 and metres), and
/// both methods' σ are honest (Method 1 had error/σ up to 45 before its σ took the step-1
/// covariance, common to all images through the principal distance).
#[test]
fn airborne_calibration_flight_separates_the_lever_arm_and_sigma_are_honest() {
    let seeds = [301u64, 302, 303];
    let rs: Vec<mc::SeedResult> = mc::run_seeds(&setup(ScenarioKind::Airborne), &seeds)
        .into_iter()
        .collect::<Result<_, _>>()
        .unwrap();
    for r in &rs {
        assert!(r.m1_failure.is_none(), "{:?}", r.m1_failure);
        assert!(r.m2_sigma[5] < 0.3, "lever z σ {}", r.m2_sigma[5]);
    }
    for (name, z) in [
        (
            "Method 2",
            rs.iter()
                .flat_map(|r| (0..6).map(move |k| r.m2_error[k] / r.m2_sigma[k]))
                .collect::<Vec<_>>(),
        ),
        (
            "Method 1",
            rs.iter()
                .flat_map(|r| (0..6).map(move |k| r.m1_error[k] / r.m1_sigma[k]))
                .collect(),
        ),
    ] {
        // 18 values: within [0.5, 1.6] at ~3σ.
        let sd = pooled_sd(&z);
        assert!(sd > 0.5 && sd < 1.6, "{name}: pooled sd of error/σ {sd}");
    }
}

/// Direct georeferencing's predicted covariance against explicit Monte-Carlo draws of
/// Gauss–Markov POS errors (5 exposures 1 s apart, τ = 5 s, nadir camera 100 m up): the
/// time-correlated prediction matches the sample covariance, the independent one is far too
/// small; and with a calibration whose lever arm absorbed the mean POS position error (as a
/// calibration on the same images does), the cross-covariance term makes the prediction
/// match, while leaving it out is far too pessimistic.
#[test]
fn time_correlated_and_cross_covariance_prediction_match_explicit_draws() {
    let frame = LocalTangentFrame::new(Geodetic::from_deg(47.0, 8.0, 400.0));
    let lens = AnyLens::Pinhole(Pinhole {
        fx: 1000.0,
        fy: 1000.0,
        cx: 320.0,
        cy: 240.0,
    });
    let camera = Camera {
        lens: lens.clone(),
        width_px: 640,
        height_px: 480,
    };
    let mount = Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
    let true_lever = Vector3::new(0.3, 0.1, -0.4);
    let cal_true = SystemCalibration::new(
        camera,
        mount,
        BoresightAngles::ZERO,
        true_lever,
        CalibrationMethod::Nominal,
    );
    let n = 5;
    let tau = 5.0;
    let sig = PoseSigma {
        north_m: 0.05,
        east_m: 0.04,
        down_m: 0.06,
        roll_rad: 0.01f64.to_radians(),
        pitch_rad: 0.01f64.to_radians(),
        heading_rad: 0.02f64.to_radians(),
    };
    let sv = [
        sig.north_m,
        sig.east_m,
        sig.down_m,
        sig.roll_rad,
        sig.pitch_rad,
        sig.heading_rad,
    ];
    let imu_true: Vec<ImuPose> = (0..n)
        .map(|k| {
            let mut p = ImuPose::from_map_position(
                &frame,
                &Vector3::new(0.0, 8.0 * k as f64, 100.0),
                0.0,
                0.0,
                0.0,
            );
            p.sigma = Some(sig);
            p
        })
        .collect();
    let times: Vec<f64> = (0..n).map(|k| k as f64).collect();
    let x_true = Vector3::new(3.0, 16.0, 0.0);
    let pixels: Vec<_> = imu_true
        .iter()
        .map(|imu| {
            let pose = camera_pose_from_imu(&frame, imu, &cal_true).unwrap();
            lens.project(&pose.point_in_cam(&x_true)).unwrap()
        })
        .collect();
    let cps = [Checkpoint {
        label: "1".into(),
        position_map_m: x_true,
        sigma_m: Vector3::zeros(),
    }];
    let images_of = |imus: &[ImuPose]| -> Vec<ImageObs> {
        imus.iter()
            .zip(&pixels)
            .enumerate()
            .map(|(k, (imu, q))| ImageObs {
                image: format!("i{k}"),
                camera: 0,
                pose: *imu,
                observations: vec![PointObs {
                    label: "1".into(),
                    x_px: q.x,
                    y_px: q.y,
                    sigma_px: 0.01,
                }],
            })
            .collect()
    };
    let opts = GeorefOptions {
        pairs: PairSelection::None,
        all_images: true,
        pos_correlation_time_s: tau,
        ..GeorefOptions::default()
    };
    let rho = |a: usize, b: usize| (-(times[a] - times[b]).abs() / tau).exp();
    let predict = |cal: &SystemCalibration, cross: bool, correlated: bool| -> [f64; 3] {
        let st: Vec<ImageStochastics> = (0..n)
            .map(|i| {
                // Cov(ψ̂ − ψ, δ_i) of a lever arm estimated as ψ̂ = ψ − mean_j δ_j (body
                // axes = NED here: level, heading north): −(1/n) Σ_j ρ_ij σ².
                let mut x = Matrix6::zeros();
                for c in 0..3 {
                    x[(3 + c, c)] =
                        -(0..n).map(|j| rho(i, j)).sum::<f64>() / n as f64 * sv[c] * sv[c];
                }
                ImageStochastics {
                    time_s: times[i],
                    calibration_cross_covariance: if cross { vec![(0, x)] } else { vec![] },
                }
            })
            .collect();
        let o = GeorefOptions {
            pos_correlation_time_s: if correlated { tau } else { 0.0 },
            ..opts
        };
        let run = direct_georeference_correlated(
            &frame,
            std::slice::from_ref(cal),
            &images_of(&imu_true),
            &cps,
            &o,
            Some(&st),
        )
        .unwrap();
        let r = &run.residuals[0];
        [r.sigma_pred_x_m, r.sigma_pred_y_m, r.sigma_pred_z_m]
    };
    // The calibration that absorbed the mean POS position error: its covariance.
    let mut cal_abs = cal_true.clone();
    let mut c6 = Matrix6::zeros();
    for c in 0..3 {
        c6[(3 + c, 3 + c)] = (0..n)
            .flat_map(|i| (0..n).map(move |j| (i, j)))
            .map(|(i, j)| rho(i, j))
            .sum::<f64>()
            / (n * n) as f64
            * sv[c]
            * sv[c];
    }
    cal_abs.covariance = Some(c6);
    let p_corr = predict(&cal_true, false, true);
    let p_indep = predict(&cal_true, false, false);
    let p_cross = predict(&cal_abs, true, true);
    let p_no_cross = predict(&cal_abs, false, true);
    // Explicit draws.
    let draws = 3000;
    let mut rng = Rng::new(17, 3);
    let phi = (-1.0 / tau).exp();
    let (mut ss_fixed, mut ss_abs) = ([0.0; 3], [0.0; 3]);
    for _ in 0..draws {
        let mut d = vec![[0.0; 6]; n];
        for k in 0..n {
            for c in 0..6 {
                d[k][c] = if k == 0 {
                    sv[c] * rng.normal()
                } else {
                    phi * d[k - 1][c] + (1.0 - phi * phi).sqrt() * sv[c] * rng.normal()
                };
            }
        }
        let imus: Vec<ImuPose> = imu_true
            .iter()
            .zip(&d)
            .map(|(t, e)| {
                let p = frame.enu_from_geodetic(&t.geodetic)
                    + frame.enu_from_ned_at(&t.geodetic) * Vector3::new(e[0], e[1], e[2]);
                let mut q = ImuPose::from_map_position(
                    &frame,
                    &p,
                    t.roll_rad + e[3],
                    t.pitch_rad + e[4],
                    t.heading_rad + e[5],
                );
                q.sigma = None;
                q
            })
            .collect();
        let mean_ned: Vector3<f64> = d
            .iter()
            .map(|e| Vector3::new(e[0], e[1], e[2]))
            .sum::<Vector3<f64>>()
            / n as f64;
        let mut cal_d = cal_true.clone();
        cal_d.lever_arm_body_m = true_lever - mean_ned;
        for (cal, ss) in [(&cal_true, &mut ss_fixed), (&cal_d, &mut ss_abs)] {
            let run = direct_georeference_correlated(
                &frame,
                std::slice::from_ref(cal),
                &images_of(&imus),
                &cps,
                &opts,
                None,
            )
            .unwrap();
            let r = &run.residuals[0];
            for (k, v) in [r.dx_m, r.dy_m, r.dz_m].iter().enumerate() {
                ss[k] += v * v;
            }
        }
    }
    let sd = |ss: [f64; 3]| ss.map(|v| (v / draws as f64).sqrt());
    let (s_fixed, s_abs) = (sd(ss_fixed), sd(ss_abs));
    for k in 0..3 {
        // 3000 draws: the sample sd is within ~1.3 % (1σ) of the truth.
        let q = s_fixed[k] / p_corr[k];
        assert!(
            (q - 1.0).abs() < 0.07,
            "axis {k}: sample / correlated prediction {q}"
        );
        let q = s_abs[k] / p_cross[k];
        assert!(
            (q - 1.0).abs() < 0.07,
            "axis {k}: sample / cross prediction {q}"
        );
    }
    // Horizontal axes, where the POS position error dominates: the independent model is far
    // too small, the model without the cross term far too large.
    for k in 0..2 {
        assert!(
            s_fixed[k] / p_indep[k] > 1.4,
            "axis {k}: {} {}",
            s_fixed[k],
            p_indep[k]
        );
        assert!(
            s_abs[k] / p_no_cross[k] < 0.7,
            "axis {k}: {} {}",
            s_abs[k],
            p_no_cross[k]
        );
    }
}

/// An airborne project, where the vehicle moves at 60 m/s, adjusted with its calibrated mount
/// and lens held: exposure times 1 s late (the POS read 1 s after each true exposure) fail
/// the χ² test and leave systematic POS position residuals that follow the velocity; the
/// warning gives the offset that re-adjusting with a free latency finds (negative: the true
/// exposures are before the stamps), −1 s within 0.01 s, and estimating the latency
/// recovers −1 s. The correct
/// times pass unflagged. (With the boresight free and one flying height, a tilt of
/// Θy absorbs most of a 60 m along-track shift: the fault is then still flagged by σ0 and the
/// residuals, but the offset cannot be read from them.)
#[test]
fn one_second_exposure_time_offset_is_flagged_by_the_residuals() {
    let seed = 11;
    let stp = setup(ScenarioKind::Airborne);
    let c = mc::campaign_of(&stp, seed);
    let day1 = mc::split(c.clone(), ScenarioKind::Airborne).calib_images;
    let mut cfg = ScenarioConfig::airborne(mc::lens(), 3000, 2000);
    cfg.seed = seed;
    let s = build_scenario(cfg).unwrap();
    let (sbet, _) = boresight::sim::dataset::pos_records(&s);
    let mut cam = c.camera.clone();
    cam.lever_arm_body_m = c.true_lever_arm_m;
    cam.free_lever_arm = [false; 3];
    let b = c.true_boresight_rad;
    cam.boresight = BoresightAngles::new(b[0], b[1], b[2]);
    cam.free_boresight = [false; 3];
    cam.fixed_params = cam
        .initial
        .lens
        .param_specs()
        .iter()
        .map(|p| p.name.to_string())
        .collect();
    let opts = mc::options(&c);
    let good = integrated(
        &c.frame,
        std::slice::from_ref(&cam),
        &day1,
        &c.points,
        &opts,
    )
    .unwrap();
    let faults = |r: &boresight::system::IntegratedResult| -> Vec<String> {
        r.warnings
            .iter()
            .filter(|w| w.contains("χ² test") || w.contains("systematic"))
            .cloned()
            .collect()
    };
    assert!(good.chi2_passed, "σ0 {}", good.sigma0);
    assert!(faults(&good).is_empty(), "{:?}", good.warnings);
    // The POS as read at the stamped time, 1 s after the true exposure.
    let mut late = day1.clone();
    for img in &mut late {
        let k = sbet.partition_point(|r| r.time_s < img.pos.time_s + 1.0 - 1e-6);
        let r = &sbet[k];
        assert!((r.time_s - img.pos.time_s - 1.0).abs() < 1e-6);
        img.pos.geodetic = Geodetic::new(r.lat_rad, r.lon_rad, r.height_m);
        img.pos.roll_rad = r.roll_rad;
        img.pos.pitch_rad = r.pitch_rad;
        img.pos.heading_rad = r.true_heading_rad();
        img.pos.velocity_enu_m_s = r.velocity_enu_m_s();
    }
    let bad = integrated(
        &c.frame,
        std::slice::from_ref(&cam),
        &late,
        &c.points,
        &opts,
    )
    .unwrap();
    assert!(!bad.chi2_passed && bad.sigma0 > 3.0, "σ0 {}", bad.sigma0);
    let w = faults(&bad);
    let pos = w
        .iter()
        .find(|w| w.contains("position residuals are systematic"))
        .unwrap_or_else(|| panic!("{w:?}"));
    let dt: f64 = pos
        .split("exposure-time offset of about ")
        .nth(1)
        .and_then(|t| t.split(' ').next())
        .and_then(|t| t.parse().ok())
        .unwrap_or_else(|| panic!("no implied offset in {pos}"));
    // The warning's offset is the latency estimated by repeating the adjustment with it
    // free (a regression of the residuals on the velocity gave −0.7 s: the epochs the
    // control does not hold follow the shifted POS). Simulator truth: −1 s.
    assert!((dt + 1.0).abs() < 0.01, "implied offset {dt} s: {pos}");
    assert!(pos.contains("latency explains it"), "{pos}");
    let check = bad.time_offset_check.unwrap();
    assert!(
        check.explains && (check.latency_s - dt).abs() < 5e-4,
        "{check:?}"
    );
    assert!(good.time_offset_check.is_none());
    // Estimating the latency, as the warning's diagnosis suggests, recovers the offset.
    let lat_opts = boresight::system::SystemOptions {
        latency_free: true,
        ..mc::options(&c)
    };
    let fixed = integrated(
        &c.frame,
        std::slice::from_ref(&cam),
        &late,
        &c.points,
        &lat_opts,
    )
    .unwrap();
    let (lat, lat_sigma) = fixed.latency_s.unwrap();
    assert!(
        (lat + 1.0).abs() < 0.01 && (lat + 1.0).abs() < 4.0 * lat_sigma.max(1e-4),
        "latency {lat} ± {lat_sigma} s"
    );
    // σ0 drops sharply but not to 1 (2.8 on this seed; the cause of the rest is not
    // investigated: the latency model extrapolates the POS linearly over the offset).
    assert!(
        fixed.sigma0 < 0.1 * bad.sigma0,
        "σ0 {} with the latency, {} without",
        fixed.sigma0,
        bad.sigma0
    );
}

/// `EpochResult::mount_pos_cross_covariance` against the least-squares identity it rests on:
/// with independent POS errors (τ = 0), `Cov(ψ̂ − ψ, δᵢ) = σ0²·Q·Aᵢᵀ` and
/// `∂ψ̂/∂lᵢ = Q·Aᵢᵀ·Wᵢ`, so moving one POS observation by ε (north position, roll) moves the
/// mount estimate by `X[:, c]·ε/(σ0²·σ_c²)`: checked by re-adjusting with the moved
/// observation (terrestrial campaign, simulator data).
#[test]
fn mount_pos_cross_covariance_matches_finite_differences() {
    let c = mc::campaign_of(&setup(ScenarioKind::Terrestrial), 5);
    let opts = boresight::system::SystemOptions::default();
    let cams = std::slice::from_ref(&c.camera);
    let base = integrated(&c.frame, cams, &c.images, &c.points, &opts).unwrap();
    let psi = |r: &boresight::system::IntegratedResult| -> [f64; 6] {
        mc::mount_errors(&c, &r.calibrations[0])
    };
    let p0 = psi(&base);
    let i = 7;
    let e = base.images[i].epoch;
    let x = base.epochs[e].mount_pos_cross_covariance[0];
    let s0 = base.sigma0;
    let g = c.images[i].pos.geodetic;
    for (col, eps) in [(0usize, 0.002), (3, 1e-5)] {
        let mut imgs = c.images.clone();
        let p = &mut imgs[i].pos;
        let sigma_c = if col == 0 {
            let moved = c.frame.enu_from_geodetic(&g)
                + c.frame.enu_from_ned_at(&g) * Vector3::new(eps, 0.0, 0.0);
            p.geodetic = c.frame.geodetic_from_enu(&moved);
            p.sigma.north_m
        } else {
            p.roll_rad += eps;
            p.sigma.roll_rad
        };
        let r = integrated(&c.frame, cams, &imgs, &c.points, &opts).unwrap();
        let p1 = psi(&r);
        let want: Vec<f64> = (0..6)
            .map(|k| x[(k, col)] * eps / (s0 * s0 * sigma_c * sigma_c))
            .collect();
        let got: Vec<f64> = (0..6).map(|k| p1[k] - p0[k]).collect();
        let scale = want.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(scale > 0.0, "column {col}: zero cross-covariance");
        for k in 0..6 {
            assert!(
                (got[k] - want[k]).abs() < 0.03 * scale,
                "column {col}, component {k}: moved {} vs predicted {} ({want:?} / {got:?})",
                got[k],
                want[k]
            );
        }
    }
}
