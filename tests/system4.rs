//! The weak points of the boresight calibration (issue #6), fixed by helper system4:
//! Method 1's step 1 on the airborne seed that failed to start, the exposure-time offset
//! read from the residuals, and variance-component estimation in Method 2. References: the
//! simulator's truth; the campaign experiment is the Monte-Carlo benchmark's
//! (`benches/montecarlo/mc.rs`).

use crate::montecarlo::mc;
use boresight::calib::{resect, ObjectPoint, Observation, PointStatus};
use boresight::sim::ScenarioKind;
use boresight::system::{two_step, PointRole};
use nalgebra::{Matrix3, Vector3};

fn airborne() -> mc::Setup {
    mc::Setup {
        kind: ScenarioKind::Airborne,
        max_images: None,
        pixel_sigma_px: 0.05,
        fix_intrinsics: false,
    }
}

/// Regression (issue #6, weak point 1): on airborne Monte-Carlo seed 28, Method 1's step 1
/// stopped with "residual 103 cannot be evaluated at the initial parameters". The cause: the
/// 800 m image `img_0058.png` sees only 6 control points, nearly coplanar on the ground; their
/// DLT pose was far off (camera centre 11 km below the ground) and the 100-iteration pose LM
/// of the bundle's start stopped before reaching the right pose (the stand-alone resection
/// needed 184 iterations); checkpoint 32, intersected with that pose, landed 1.1 km above the
/// ground, behind every camera. The resection now also starts from the homography in the
/// points' best-fit plane and keeps the best refined start. Checked: that image's resection
/// converges in a few iterations to the camera centre given by the POS and the true lever
/// arm (within 5 m: six nearly coplanar points seen from 800 m trade tilt for position by a
/// few metres; the failed start was 18 km off), Method 1 runs with every image and nothing deferred, and its mount
/// errors are within 4.5 σ of the simulator's truth.
#[test]
fn method_1_starts_on_airborne_seed_28() {
    let sc = mc::seed_campaign(&airborne(), 28);
    let c = &sc.campaign;
    let control: Vec<ObjectPoint> = c
        .points
        .iter()
        .filter_map(|p| match p.role {
            PointRole::Control { .. } => Some(ObjectPoint {
                label: p.label,
                xyz: p.position_map_m.into(),
                status: PointStatus::Fixed,
            }),
            PointRole::Check => None,
        })
        .collect();
    let img = sc
        .calib_images
        .iter()
        .find(|i| i.name == "img_0058.png")
        .unwrap();
    let obs: Vec<Observation> = img
        .points
        .iter()
        .filter(|q| control.iter().any(|p| p.label == q.label))
        .map(|q| Observation {
            label: q.label,
            x_px: q.x_px,
            y_px: q.y_px,
            sigma_px: q.sigma_px,
        })
        .collect();
    assert_eq!(obs.len(), 6);
    let r = resect(&c.camera.initial.lens, &control, &obs).unwrap();
    let rot = Matrix3::from_row_slice(&r.rotation.concat());
    let centre = -(rot.transpose() * Vector3::from(r.t));
    let p = &img.pos;
    let map_from_body = c
        .frame
        .map_from_body(&p.geodetic, p.roll_rad, p.pitch_rad, p.heading_rad);
    let pos_centre = c.frame.enu_from_geodetic(&p.geodetic) + map_from_body * c.true_lever_arm_m;
    assert!(
        (centre - pos_centre).norm() < 5.0,
        "resected centre {centre:?}, from the POS and the true lever arm {pos_centre:?}"
    );
    assert!(
        r.summary.iterations < 30,
        "{} iterations",
        r.summary.iterations
    );
    assert!(r.rms_reprojection_px < 0.2, "{} px", r.rms_reprojection_px);

    let opts = mc::options(c);
    let res = two_step(
        &c.frame,
        std::slice::from_ref(&c.camera),
        &sc.calib_images,
        &c.points,
        &opts,
    )
    .unwrap();
    let m1 = &res[0];
    assert!(m1.excluded_images.is_empty(), "{:?}", m1.excluded_images);
    assert!(
        m1.bundle.deferred_observations.is_empty(),
        "{:?}",
        m1.bundle.deferred_observations
    );
    let err = mc::mount_errors(c, &m1.calibration);
    let sigma = m1.calibration.sigma().unwrap();
    for k in 0..6 {
        assert!(
            err[k].abs() < 4.5 * sigma[k],
            "component {k}: error {} σ {}",
            err[k],
            sigma[k]
        );
    }
}

/// Issue #6, weak point 2: the whole airborne calibration (both flying heights, boresight,
/// lever arm and lens free, as in the Monte-Carlo benchmark) with exposure stamps 1 s late
/// (the POS read 1 s after each true exposure). At the flight's constant 60 m/s the shift is
/// 60 m along body x in every image, which the free lever arm takes up exactly: σ0 passes
/// and the residuals look clean, but lever x comes out 60 m long. That is flagged, and the
/// adjustment repeated with the lever arm held at its initial value and a free latency finds
/// the simulator's −1 s within 0.02 s.
#[test]
fn one_second_offset_is_estimated_with_the_mount_free() {
    use boresight::geom::Geodetic;
    use boresight::sim::{build_scenario, ScenarioConfig};
    use boresight::system::integrated;
    let seed = 11;
    let sc = mc::seed_campaign(&airborne(), seed);
    let c = &sc.campaign;
    let mut cfg = ScenarioConfig::airborne(mc::lens(), 3000, 2000);
    cfg.seed = seed;
    let s = build_scenario(cfg).unwrap();
    let (sbet, _) = boresight::sim::dataset::pos_records(&s);
    let mut late = sc.calib_images.clone();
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
    let opts = mc::options(c);
    let bad = integrated(
        &c.frame,
        std::slice::from_ref(&c.camera),
        &late,
        &c.points,
        &opts,
    )
    .unwrap();
    // The free lever arm takes the offset up: x = true − speed × 1 s, and σ0 passes.
    let speed: f64 = late
        .iter()
        .map(|i| i.pos.velocity_enu_m_s.norm())
        .sum::<f64>()
        / late.len() as f64;
    let err = mc::mount_errors(c, &bad.calibrations[0]);
    assert!(bad.sigma0 < 1.5, "σ0 {}", bad.sigma0);
    assert!(
        (err[3] + speed).abs() < 0.02 * speed,
        "lever x error {}",
        err[3]
    );
    assert!(
        bad.warnings.iter().any(|w| w.contains("implausibly long")),
        "{:?}",
        bad.warnings
    );
    let check = bad.time_offset_check.unwrap();
    assert!(
        check.explains && (check.latency_s + 1.0).abs() < 0.02,
        "{check:?}"
    );
    let w = bad
        .warnings
        .iter()
        .find(|w| w.starts_with("with the lever arm held"))
        .unwrap();
    let dt: f64 = w
        .split("offset of about ")
        .nth(1)
        .and_then(|t| t.split(' ').next())
        .and_then(|t| t.parse().ok())
        .unwrap_or_else(|| panic!("no offset in {w}"));
    assert!((dt + 1.0).abs() < 0.02, "{w}");
}
