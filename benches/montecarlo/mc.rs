//! The Monte-Carlo experiment over simulated campaigns (issue #6 deliverable 8), shared by the
//! benchmark `benches/montecarlo.rs` (30 seeds) and the fast test `tests/montecarlo.rs`
//! (a few seeds): each seed draws new POS noise (first-order Gauss–Markov, the simulator's
//! correlation time), pixel noise and survey noise; both methods calibrate; the errors
//! against the simulator's truth are compared with the σ each method reports, with the
//! predicted (a-priori design) σ, and direct georeferencing with the estimated calibration
//! is compared at the checkpoints with its covariance-predicted RMS.

#![allow(dead_code)]

use boresight::calib::SystemCalibration;
use boresight::camera::{AnyLens, LensModel, OpenCv};
use boresight::georef::{direct_georeference_correlated, Checkpoint, GeorefOptions, PairSelection};
use boresight::sim::{build_scenario, ScenarioConfig, ScenarioKind};
use boresight::system::simulated::{simulated_campaign, Campaign, CampaignOptions};
use boresight::system::{
    integrated, two_step, IntegratedResult, PointRole, SystemImage, SystemOptions,
};
use nalgebra::Vector3;
use rayon::prelude::*;

/// The simulator's 3000 × 2000 OpenCV-5 camera (as in `tests/system.rs`).
pub fn lens() -> AnyLens {
    AnyLens::OpenCv(OpenCv {
        fx: 2333.3,
        fy: 2333.3,
        cx: 1499.5 + 3.2,
        cy: 999.5 - 2.1,
        dist: vec![-0.08, 0.05, 1e-4, -5e-5, -0.01],
    })
}

/// One scenario of the experiment.
#[derive(Debug, Clone, Copy)]
pub struct Setup {
    /// Terrestrial (van and cage) or airborne (see [`seed_campaign`]).
    pub kind: ScenarioKind,
    /// Keep at most this many exposures (`None`: the whole scenario).
    pub max_images: Option<usize>,
    /// σ of the image measurements, px.
    pub pixel_sigma_px: f64,
    /// Hold the intrinsics at their initial (true, "lab-calibrated") values.
    pub fix_intrinsics: bool,
}

/// A campaign of one seed, split into the calibration images and the georeferencing images
/// (see [`seed_campaign`]).
pub struct SeedCampaign {
    pub campaign: Campaign,
    pub calib_images: Vec<SystemImage>,
    pub check_images: Vec<SystemImage>,
    /// The campaign the check images come from when it is not `campaign` (its surveyed
    /// points are the checkpoints).
    pub check_campaign: Option<Campaign>,
}

/// Seed offset of the independent check flight of the airborne experiment.
pub const CHECK_FLIGHT_SEED_OFFSET: u64 = 1_000_000;

/// The simulated campaign of a scenario seed (POS noise) and a measurement seed (pixel and
/// survey noise).
pub fn campaign_of(setup: &Setup, seed: u64) -> Campaign {
    let mut c = match setup.kind {
        ScenarioKind::Terrestrial => ScenarioConfig::terrestrial(lens(), 3000, 2000),
        ScenarioKind::Airborne => ScenarioConfig::airborne(lens(), 3000, 2000),
    };
    c.seed = seed;
    c.max_images = setup.max_images;
    let s = build_scenario(c).expect("scenario");
    simulated_campaign(
        &s,
        &CampaignOptions {
            pixel_sigma_px: setup.pixel_sigma_px,
            seed,
            // Airborne ground marks are a few pixels across at 500–800 m: measure them all.
            min_radius_px: match setup.kind {
                ScenarioKind::Terrestrial => 3.0,
                ScenarioKind::Airborne => 0.0,
            },
            ..CampaignOptions::default()
        },
    )
}

/// Builds the campaign of one seed. Terrestrial: calibrate and check on the same images (the
/// seed's van test). Airborne, flown as a calibration flight is: calibrate on both flying
/// heights (day 1 at 500 m, day 2 at 800 m, each with cross strips: the heights separate
/// the lever arm's z from the principal distance), check on day 2 of an independent flight
/// (scenario seed + [`CHECK_FLIGHT_SEED_OFFSET`]: new POS, pixel and survey noise) — its
/// checkpoints are then independent of the calibration.
pub fn seed_campaign(setup: &Setup, seed: u64) -> SeedCampaign {
    let campaign = campaign_of(setup, seed);
    match setup.kind {
        ScenarioKind::Terrestrial => split(campaign, ScenarioKind::Terrestrial),
        ScenarioKind::Airborne => {
            let check = campaign_of(setup, seed + CHECK_FLIGHT_SEED_OFFSET);
            let check_split = split(check.clone(), ScenarioKind::Airborne);
            SeedCampaign {
                calib_images: campaign.images.clone(),
                check_images: check_split.check_images,
                check_campaign: Some(check),
                campaign,
            }
        }
    }
}

/// Splits a campaign into calibration and check images (terrestrial: the same images;
/// airborne: day 1 and day 2, the seed's stability test).
pub fn split(campaign: Campaign, kind: ScenarioKind) -> SeedCampaign {
    let (calib_images, check_images) = match kind {
        ScenarioKind::Terrestrial => (campaign.images.clone(), campaign.images.clone()),
        ScenarioKind::Airborne => {
            let day = |i: &SystemImage, d: &str| {
                i.pos
                    .strip
                    .as_deref()
                    .is_some_and(|s| s.starts_with(&format!("day {d} ")))
            };
            (
                campaign
                    .images
                    .iter()
                    .filter(|i| day(i, "1"))
                    .cloned()
                    .collect(),
                campaign
                    .images
                    .iter()
                    .filter(|i| day(i, "2"))
                    .cloned()
                    .collect(),
            )
        }
    };
    SeedCampaign {
        campaign,
        calib_images,
        check_images,
        check_campaign: None,
    }
}

/// The options of both methods for a campaign: the simulator's POS correlation time.
pub fn options(c: &Campaign) -> SystemOptions {
    SystemOptions {
        pos_correlation_time_s: c.pos_correlation_time_s,
        ..SystemOptions::default()
    }
}

/// Estimated − true (Θx, Θy, Θz rad, lever x, y, z m).
pub fn mount_errors(c: &Campaign, cal: &SystemCalibration) -> [f64; 6] {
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

/// Direct georeferencing of `images` with `cal`: every surveyed point is a checkpoint, one
/// model of all images, the POS errors propagated with the campaign's correlation time and,
/// when `r2` (the Method-2 result behind `cal`) was estimated from these very images, with
/// their cross-covariance with the calibration. Returns per checkpoint (residual, predicted σ
/// of the residual) per axis.
pub fn georef_residuals(
    c: &Campaign,
    cal: &SystemCalibration,
    images: &[SystemImage],
    r2: Option<&IntegratedResult>,
) -> Vec<([f64; 3], [f64; 3])> {
    georef_residuals_with(c, cal, images, r2, true)
}

/// [`georef_residuals`]; `correlated = false`: the POS errors of the images taken as
/// independent (the model before the time correlation was propagated), for comparison.
pub fn georef_residuals_with(
    c: &Campaign,
    cal: &SystemCalibration,
    images: &[SystemImage],
    r2: Option<&IntegratedResult>,
    correlated: bool,
) -> Vec<([f64; 3], [f64; 3])> {
    let obs = boresight::system::run::georef_images(images);
    let st = boresight::system::run::georef_stochastics(images, r2);
    let cps: Vec<Checkpoint> = c
        .points
        .iter()
        .map(|p| {
            let s = match p.role {
                PointRole::Control { sigma_m } => sigma_m,
                PointRole::Check => {
                    // The campaign's checkpoints carry the same survey σ as its control.
                    c.points
                        .iter()
                        .find_map(|q| match q.role {
                            PointRole::Control { sigma_m } => Some(sigma_m),
                            PointRole::Check => None,
                        })
                        .unwrap_or([0.0; 3])
                }
            };
            Checkpoint {
                label: p.label.to_string(),
                position_map_m: p.position_map_m,
                sigma_m: Vector3::from(s),
            }
        })
        .collect();
    let run = direct_georeference_correlated(
        &c.frame,
        std::slice::from_ref(cal),
        &obs,
        &cps,
        &GeorefOptions {
            pairs: PairSelection::None,
            all_images: true,
            pos_correlation_time_s: if correlated {
                c.pos_correlation_time_s
            } else {
                0.0
            },
            ..GeorefOptions::default()
        },
        Some(st.as_slice()).filter(|_| correlated),
    )
    .expect("georef");
    run.residuals
        .iter()
        .map(|r| {
            (
                [r.dx_m, r.dy_m, r.dz_m],
                [r.sigma_resid_x_m, r.sigma_resid_y_m, r.sigma_resid_z_m],
            )
        })
        .collect()
}

/// The outcome of one seed.
#[derive(Debug, Clone)]
pub struct SeedResult {
    pub seed: u64,
    /// Method 2 (integrated): error, reported σ, predicted σ.
    pub m2_error: [f64; 6],
    pub m2_sigma: [f64; 6],
    pub m2_predicted: [f64; 6],
    pub m2_sigma0: f64,
    pub m2_warnings: Vec<String>,
    /// Method 1 (two-step): error, reported σ.
    pub m1_error: [f64; 6],
    pub m1_sigma: [f64; 6],
    /// Why Method 1 failed (then its error and σ are NaN).
    pub m1_failure: Option<String>,
    /// Method 1's σ parts: step 1 (resection) and POS.
    pub m1_sigma_resection: [f64; 6],
    pub m1_sigma_pos: [f64; 6],
    /// Checkpoint residuals with the Method-2 calibration, with their predicted σ.
    pub georef: Vec<([f64; 3], [f64; 3])>,
    /// The predicted σ of the same residuals with the POS errors taken as independent
    /// (images and calibration), and time-correlated but without the cross-covariance.
    pub georef_sigma_independent: Vec<[f64; 3]>,
    pub georef_sigma_no_cross: Vec<[f64; 3]>,
}

/// Runs both methods and the georeferencing on one seed.
pub fn run_seed(setup: &Setup, seed: u64) -> Result<SeedResult, String> {
    let sc = seed_campaign(setup, seed);
    let c = &sc.campaign;
    let opts = options(c);
    let mut cam = c.camera.clone();
    if setup.fix_intrinsics {
        cam.fixed_params = cam
            .initial
            .lens
            .param_specs()
            .iter()
            .map(|s| s.name.to_string())
            .collect();
    }
    let cams = std::slice::from_ref(&cam);
    let r2 = integrated(&c.frame, cams, &sc.calib_images, &c.points, &opts)
        .map_err(|e| format!("seed {seed}: integrated: {e}"))?;
    let r1 = two_step(&c.frame, cams, &sc.calib_images, &c.points, &opts);
    let cal2 = &r2.calibrations[0];
    let (m1_error, m1_sigma, m1_failure) = match &r1 {
        Ok(r) => (
            mount_errors(c, &r[0].calibration),
            r[0].calibration.sigma().ok_or("no two-step σ")?,
            None,
        ),
        Err(e) => ([f64::NAN; 6], [f64::NAN; 6], Some(e.to_string())),
    };
    let (m1_sigma_resection, m1_sigma_pos) = match &r1 {
        Ok(r) => (r[0].sigma_resection, r[0].sigma_pos),
        Err(_) => ([f64::NAN; 6], [f64::NAN; 6]),
    };
    let (gc, gr2) = match &sc.check_campaign {
        Some(cc) => (cc, None),
        None => (c, Some(&r2)),
    };
    let georef = georef_residuals(gc, cal2, &sc.check_images, gr2);
    let sig = |v: Vec<([f64; 3], [f64; 3])>| v.into_iter().map(|x| x.1).collect::<Vec<_>>();
    let georef_sigma_independent = sig(georef_residuals_with(
        gc,
        cal2,
        &sc.check_images,
        None,
        false,
    ));
    let georef_sigma_no_cross = sig(georef_residuals_with(
        gc,
        cal2,
        &sc.check_images,
        None,
        true,
    ));
    Ok(SeedResult {
        seed,
        m2_error: mount_errors(c, cal2),
        m2_sigma: cal2.sigma().ok_or("no integrated σ")?,
        m2_predicted: r2.predicted_sigma[0].ok_or("no predicted σ")?,
        m2_sigma0: r2.sigma0,
        m2_warnings: r2.warnings.clone(),
        m1_error,
        m1_sigma,
        m1_failure,
        m1_sigma_resection,
        m1_sigma_pos,
        georef,
        georef_sigma_independent,
        georef_sigma_no_cross,
    })
}

/// Runs the seeds in parallel (rayon).
pub fn run_seeds(setup: &Setup, seeds: &[u64]) -> Vec<Result<SeedResult, String>> {
    seeds.par_iter().map(|&s| run_seed(setup, s)).collect()
}

/// The summary statistics of a set of seeds.
#[derive(Debug, Clone)]
pub struct Summary {
    pub n_seeds: usize,
    /// Seeds where Method 1 failed (left out of its statistics).
    pub m1_failures: usize,
    /// Std dev (about zero) of error/σ pooled over the six components and the seeds.
    pub m2_normalised_sd: f64,
    pub m1_normalised_sd: f64,
    /// Per component std dev (about zero) of error/σ.
    pub m2_normalised_sd_per: [f64; 6],
    pub m1_normalised_sd_per: [f64; 6],
    /// RMS error per component over the seeds.
    pub m2_rms: [f64; 6],
    pub m1_rms: [f64; 6],
    /// Mean predicted σ (Method 2, a-priori design) and the Monte-Carlo spread (sample std
    /// dev of the estimates about their mean) per component.
    pub m2_predicted: [f64; 6],
    pub m2_spread: [f64; 6],
    /// Mean reported (a-posteriori) σ of Method 2.
    pub m2_reported: [f64; 6],
    /// Checkpoint RMS per axis (E, N, U) and the covariance-predicted RMS
    /// (sqrt of the mean predicted variance of the residuals).
    pub checkpoint_rms: [f64; 3],
    pub checkpoint_predicted_rms: [f64; 3],
    /// The covariance-predicted RMS with the POS errors independent (the old model), and
    /// time-correlated without the cross-covariance with the calibration.
    pub checkpoint_predicted_rms_independent: [f64; 3],
    pub checkpoint_predicted_rms_no_cross: [f64; 3],
    /// Mean reported σ of Method 1 and its parts (resection, POS).
    pub m1_reported: [f64; 6],
    pub m1_resection: [f64; 6],
    pub m1_pos: [f64; 6],
    pub n_checkpoints: usize,
    pub mean_sigma0: f64,
}

fn rms(v: impl Iterator<Item = f64>) -> f64 {
    let (mut s, mut n) = (0.0, 0usize);
    for x in v.filter(|x| x.is_finite()) {
        s += x * x;
        n += 1;
    }
    (s / n.max(1) as f64).sqrt()
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let (mut s, mut n) = (0.0, 0usize);
    for x in v.filter(|x| x.is_finite()) {
        s += x;
        n += 1;
    }
    s / n.max(1) as f64
}

/// Summarises the seed results.
pub fn summarise(rs: &[SeedResult]) -> Summary {
    let n = rs.len();
    let z2: Vec<[f64; 6]> = rs
        .iter()
        .map(|r| std::array::from_fn(|k| r.m2_error[k] / r.m2_sigma[k]))
        .collect();
    let z1: Vec<[f64; 6]> = rs
        .iter()
        .map(|r| std::array::from_fn(|k| r.m1_error[k] / r.m1_sigma[k]))
        .collect();
    let spread = |k: usize| {
        let m = rs.iter().map(|r| r.m2_error[k]).sum::<f64>() / n as f64;
        (rs.iter().map(|r| (r.m2_error[k] - m).powi(2)).sum::<f64>() / (n as f64 - 1.0).max(1.0))
            .sqrt()
    };
    let m1_failures = rs.iter().filter(|r| r.m1_failure.is_some()).count();
    let cps: Vec<&([f64; 3], [f64; 3])> = rs.iter().flat_map(|r| &r.georef).collect();
    Summary {
        n_seeds: n,
        m1_failures,
        m2_normalised_sd: rms(z2.iter().flatten().copied()),
        m1_normalised_sd: rms(z1.iter().flatten().copied()),
        m2_normalised_sd_per: std::array::from_fn(|k| rms(z2.iter().map(|z| z[k]))),
        m1_normalised_sd_per: std::array::from_fn(|k| rms(z1.iter().map(|z| z[k]))),
        m2_rms: std::array::from_fn(|k| rms(rs.iter().map(|r| r.m2_error[k]))),
        m1_rms: std::array::from_fn(|k| rms(rs.iter().map(|r| r.m1_error[k]))),
        m2_predicted: std::array::from_fn(|k| {
            rs.iter().map(|r| r.m2_predicted[k]).sum::<f64>() / n as f64
        }),
        m2_spread: std::array::from_fn(spread),
        m2_reported: std::array::from_fn(|k| {
            rs.iter().map(|r| r.m2_sigma[k]).sum::<f64>() / n as f64
        }),
        checkpoint_rms: std::array::from_fn(|k| rms(cps.iter().map(|c| c.0[k]))),
        checkpoint_predicted_rms: std::array::from_fn(|k| rms(cps.iter().map(|c| c.1[k]))),
        checkpoint_predicted_rms_independent: std::array::from_fn(|k| {
            rms(rs
                .iter()
                .flat_map(|r| &r.georef_sigma_independent)
                .map(|c| c[k]))
        }),
        checkpoint_predicted_rms_no_cross: std::array::from_fn(|k| {
            rms(rs
                .iter()
                .flat_map(|r| &r.georef_sigma_no_cross)
                .map(|c| c[k]))
        }),
        m1_reported: std::array::from_fn(|k| mean(rs.iter().map(|r| r.m1_sigma[k]))),
        m1_resection: std::array::from_fn(|k| mean(rs.iter().map(|r| r.m1_sigma_resection[k]))),
        m1_pos: std::array::from_fn(|k| mean(rs.iter().map(|r| r.m1_sigma_pos[k]))),
        n_checkpoints: cps.len(),
        mean_sigma0: rs.iter().map(|r| r.m2_sigma0).sum::<f64>() / n as f64,
    }
}

const NAMES: [&str; 6] = ["Θx", "Θy", "Θz", "lever x", "lever y", "lever z"];

/// Angles in millidegrees, lever in mm.
fn unit(k: usize, v: f64) -> f64 {
    if k < 3 {
        v.to_degrees() * 1000.0
    } else {
        v * 1000.0
    }
}

/// A Markdown report of a summary.
pub fn report(title: &str, s: &Summary) -> String {
    let mut o = String::new();
    o += &format!(
        "### {title} ({} seeds, mean σ0 of Method 2 = {:.3})\n\n",
        s.n_seeds, s.mean_sigma0
    );
    o += &format!(
        "(a) error/σ pooled over 6 components × seeds, std dev about 0 (goal 1 ± 0.15): Method 2 **{:.3}**, Method 1 **{:.3}**\n\n",
        s.m2_normalised_sd, s.m1_normalised_sd
    );
    if s.m1_failures > 0 {
        o += &format!(
            "Method 1 failed on {} of {} seeds (left out of its columns).\n\n",
            s.m1_failures, s.n_seeds
        );
    }
    o += "| component | M2 err/σ sd | M1 err/σ sd | M2 RMS err | M1 RMS err | M2 better | M2 predicted σ | MC spread | predicted/spread | M2 reported σ (mean) | M1 reported σ (mean) = resection ⊕ POS |\n";
    o += "|---|---|---|---|---|---|---|---|---|---|---|\n";
    for (k, name) in NAMES.iter().enumerate() {
        let u = if k < 3 { "mdeg" } else { "mm" };
        o += &format!(
            "| {} | {:.2} | {:.2} | {:.3} {u} | {:.3} {u} | {} | {:.3} {u} | {:.3} {u} | {:.2} | {:.3} {u} | {:.3} = {:.3} ⊕ {:.3} {u} |\n",
            name,
            s.m2_normalised_sd_per[k],
            s.m1_normalised_sd_per[k],
            unit(k, s.m2_rms[k]),
            unit(k, s.m1_rms[k]),
            if s.m2_rms[k] < s.m1_rms[k] { "yes" } else { "**no**" },
            unit(k, s.m2_predicted[k]),
            unit(k, s.m2_spread[k]),
            s.m2_predicted[k] / s.m2_spread[k],
            unit(k, s.m2_reported[k]),
            unit(k, s.m1_reported[k]),
            unit(k, s.m1_resection[k]),
            unit(k, s.m1_pos[k]),
        );
    }
    o += &format!(
        "\n(d) checkpoints ({} residuals): RMS E/N/U = {:.1} / {:.1} / {:.1} mm, covariance-predicted {:.1} / {:.1} / {:.1} mm, ratio {:.2} / {:.2} / {:.2}\n",
        s.n_checkpoints,
        s.checkpoint_rms[0] * 1e3,
        s.checkpoint_rms[1] * 1e3,
        s.checkpoint_rms[2] * 1e3,
        s.checkpoint_predicted_rms[0] * 1e3,
        s.checkpoint_predicted_rms[1] * 1e3,
        s.checkpoint_predicted_rms[2] * 1e3,
        s.checkpoint_rms[0] / s.checkpoint_predicted_rms[0],
        s.checkpoint_rms[1] / s.checkpoint_predicted_rms[1],
        s.checkpoint_rms[2] / s.checkpoint_predicted_rms[2],
    );
    o += &format!(
        "\n(d′) the same with the old prediction (POS errors of the images independent, calibration independent of them): predicted {:.1} / {:.1} / {:.1} mm, ratio {:.2} / {:.2} / {:.2}; time-correlated POS without the cross-covariance: predicted {:.1} / {:.1} / {:.1} mm, ratio {:.2} / {:.2} / {:.2}\n",
        s.checkpoint_predicted_rms_independent[0] * 1e3,
        s.checkpoint_predicted_rms_independent[1] * 1e3,
        s.checkpoint_predicted_rms_independent[2] * 1e3,
        s.checkpoint_rms[0] / s.checkpoint_predicted_rms_independent[0],
        s.checkpoint_rms[1] / s.checkpoint_predicted_rms_independent[1],
        s.checkpoint_rms[2] / s.checkpoint_predicted_rms_independent[2],
        s.checkpoint_predicted_rms_no_cross[0] * 1e3,
        s.checkpoint_predicted_rms_no_cross[1] * 1e3,
        s.checkpoint_predicted_rms_no_cross[2] * 1e3,
        s.checkpoint_rms[0] / s.checkpoint_predicted_rms_no_cross[0],
        s.checkpoint_rms[1] / s.checkpoint_predicted_rms_no_cross[1],
        s.checkpoint_rms[2] / s.checkpoint_predicted_rms_no_cross[2],
    );
    o
}
