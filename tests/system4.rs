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
