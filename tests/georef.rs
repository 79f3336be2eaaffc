//! georef: the calibration result type, the POS → camera pose chain, multi-ray intersection
//! and direct georeferencing runs, against simulated truth and written-out compositions.

use boresight::calib::result::{
    CalibResultError, CalibrationMethod, RigCalibration, SystemCalibration,
};
use boresight::camera::{AnyLens, Camera, LensModel, OpenCv, Pinhole};
use boresight::geom::{BoresightAngles, Geodetic, LocalTangentFrame};
use boresight::georef::{
    camera_pose_from_imu, direct_georeference, intersect, CameraPose, Checkpoint, GeorefError,
    GeorefOptions, ImageObs, ImuPose, IntersectOptions, ModelKind, PairSelection, PointObs,
    PoseSigma, Ray, ALL_IMAGES_MODEL,
};
use nalgebra::{Matrix3, Matrix6, Point2, Vector3};

// ---------------------------------------------------------------------------------------
// Helpers

/// SplitMix64 with Box–Muller normals: deterministic, seedable.
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.uniform()
    }
    fn normal(&mut self) -> f64 {
        let u1 = self.uniform().max(1e-300);
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }
}

/// `map_from_cam` of a camera at `c` looking at `target` (cam z forward, x right, y down),
/// world up = +z (ENU), then turned by `roll` about its optical axis.
fn look_at(c: &Vector3<f64>, target: &Vector3<f64>, roll: f64) -> Matrix3<f64> {
    let z = (target - c).normalize();
    let x = z.cross(&Vector3::z()).normalize();
    let y = z.cross(&x);
    let (s, co) = roll.sin_cos();
    let x2 = co * x + s * y;
    let y2 = z.cross(&x2);
    Matrix3::from_columns(&[x2, y2, z])
}

fn pinhole(f: f64, w: u32, h: u32) -> Camera {
    Camera {
        lens: AnyLens::Pinhole(Pinhole {
            fx: f,
            fy: f * 1.001,
            cx: 0.5 * (w as f64 - 1.0) + 3.2,
            cy: 0.5 * (h as f64 - 1.0) - 2.1,
        }),
        width_px: w,
        height_px: h,
    }
}

fn opencv5() -> Camera {
    Camera {
        lens: AnyLens::OpenCv(OpenCv {
            fx: 1200.0,
            fy: 1198.0,
            cx: 641.3,
            cy: 479.8,
            dist: vec![-0.12, 0.05, 4e-4, -2e-4, -0.01],
        }),
        width_px: 1280,
        height_px: 960,
    }
}

/// A nadir camera whose image top points to the nose: cam x = body y (right), cam y = body
/// −x (aft), cam z = body z (down).
fn nadir_mount() -> Matrix3<f64> {
    Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0)
}

/// RMS of a list (a tiny check helper; the real statistics are `report`'s).
fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
}

fn frame() -> LocalTangentFrame {
    LocalTangentFrame::new(Geodetic::from_deg(47.3769, 8.5417, 408.0))
}

// ---------------------------------------------------------------------------------------
// SystemCalibration

fn sample_calibration() -> SystemCalibration {
    let mut c = SystemCalibration::new(
        opencv5(),
        nadir_mount(),
        BoresightAngles::from_deg(0.1, -0.2, 0.3),
        Vector3::new(0.2, -0.05, 0.5),
        CalibrationMethod::Integrated,
    );
    c.camera_id = Some("nadir".into());
    // A covariance with correlations: A·Aᵀ with A in (rad, m).
    let a =
        Matrix6::from_fn(|i, j| 1e-4 * ((i * 7 + j * 3) % 5) as f64 + 1e-5 * (i == j) as u8 as f64);
    c.covariance = Some(a * a.transpose());
    c
}

#[test]
fn result_json_has_degrees_and_round_trips() {
    let c = sample_calibration();
    let json = c.to_json_string().unwrap();
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert!((v["theta_x_deg"].as_f64().unwrap() - 0.1).abs() < 1e-12);
    assert!((v["theta_y_deg"].as_f64().unwrap() + 0.2).abs() < 1e-12);
    assert!((v["theta_z_deg"].as_f64().unwrap() - 0.3).abs() < 1e-12);
    assert_eq!(v["method"], "integrated");
    assert_eq!(v["camera_id"], "nadir");
    assert_eq!(v["lever_arm_m"][2].as_f64().unwrap(), 0.5);
    // Row-major body_from_cam, equal to the written-out Eq. (1) times M.
    let (tx, ty, tz) = (
        0.1f64.to_radians(),
        (-0.2f64).to_radians(),
        0.3f64.to_radians(),
    );
    let (sx, cx, sy, cy, sz, cz) = (tx.sin(), tx.cos(), ty.sin(), ty.cos(), tz.sin(), tz.cos());
    let rcb = Matrix3::new(
        cy * cz,
        cy * sz,
        -sy,
        sx * sy * cz - cx * sz,
        sx * sy * sz + cx * cz,
        sx * cy,
        cx * sy * cz + sx * sz,
        cx * sy * sz - sx * cz,
        cx * cy,
    );
    let b = rcb * nadir_mount();
    for r in 0..3 {
        for k in 0..3 {
            let got = v["body_from_cam"][r][k].as_f64().unwrap();
            assert!((got - b[(r, k)]).abs() < 1e-15, "body_from_cam[{r}][{k}]");
        }
    }
    // σ in degrees = sqrt of the covariance diagonal (rad²) converted.
    let cov = c.covariance.unwrap();
    let s0 = v["sigma_theta_x_deg"].as_f64().unwrap();
    assert!((s0 - cov[(0, 0)].sqrt().to_degrees()).abs() < 1e-15);
    let cdm = v["covariance_deg_m"][0][3].as_f64().unwrap();
    assert!((cdm - cov[(0, 3)].to_degrees()).abs() < 1e-18);
    let s5 = v["sigma_lever_arm_m"][2].as_f64().unwrap();
    assert!((s5 - cov[(5, 5)].sqrt()).abs() < 1e-15);

    let back = SystemCalibration::from_json_str(&json).unwrap();
    assert_eq!(back.camera, c.camera);
    assert_eq!(back.camera_id, c.camera_id);
    assert!((back.body_from_cam - c.body_from_cam).abs().max() < 1e-15);
    assert!((back.angles.theta_z_rad - c.angles.theta_z_rad).abs() < 1e-17);
    let dcov = (back.covariance.unwrap() - cov).abs().max();
    assert!(dcov < 1e-20, "covariance round trip {dcov}");
}

fn edit_json(c: &SystemCalibration, f: impl FnOnce(&mut serde_json::Value)) -> String {
    let mut v: serde_json::Value = serde_json::from_str(&c.to_json_string().unwrap()).unwrap();
    f(&mut v);
    v.to_string()
}

#[test]
fn result_json_validation_errors() {
    let c = sample_calibration();
    // body_from_cam off by 1e-8: rejected, the message names the check.
    let bad = edit_json(&c, |v| {
        let x = v["body_from_cam"][1][2].as_f64().unwrap();
        v["body_from_cam"][1][2] = (x + 1e-8).into();
    });
    let e = SystemCalibration::from_json_str(&bad).unwrap_err();
    assert!(e.to_string().contains("body_from_cam differs"), "{e}");
    // Off by 1e-10: accepted (tolerance 1e-9).
    let ok = edit_json(&c, |v| {
        let x = v["body_from_cam"][1][2].as_f64().unwrap();
        v["body_from_cam"][1][2] = (x + 1e-10).into();
    });
    assert!(SystemCalibration::from_json_str(&ok).is_ok());
    // Angles changed without the matrix: rejected.
    let bad = edit_json(&c, |v| v["theta_z_deg"] = 0.31.into());
    assert!(SystemCalibration::from_json_str(&bad).is_err());
    // A mount that is not a rotation.
    let bad = edit_json(&c, |v| v["mount"][0][1] = (-1.1).into());
    let e = SystemCalibration::from_json_str(&bad).unwrap_err();
    assert!(e.to_string().contains("mount is not a rotation"), "{e}");
    // σ disagreeing with the covariance.
    let bad = edit_json(&c, |v| v["sigma_theta_y_deg"] = 1.0.into());
    let e = SystemCalibration::from_json_str(&bad).unwrap_err();
    assert!(e.to_string().contains("sigma_theta_y_deg"), "{e}");
    // Asymmetric covariance.
    let bad = edit_json(&c, |v| {
        let x = v["covariance_deg_m"][0][1].as_f64().unwrap();
        v["covariance_deg_m"][0][1] = (x * 2.0 + 1e-3).into();
    });
    let e = SystemCalibration::from_json_str(&bad).unwrap_err();
    assert!(e.to_string().contains("not symmetric"), "{e}");
    // Unknown fields are refused (typos must not pass silently).
    let bad = edit_json(&c, |v| v["lever_arm"] = serde_json::json!([0, 0, 0]));
    assert!(SystemCalibration::from_json_str(&bad).is_err());
    // Partial σ.
    let bad = edit_json(&c, |v| {
        v["covariance_deg_m"] = serde_json::Value::Null;
        v["sigma_theta_x_deg"] = serde_json::Value::Null;
    });
    let e = SystemCalibration::from_json_str(&bad).unwrap_err();
    assert!(e.to_string().contains("sigma_theta_x_deg"), "{e}");
    // Bad lens parameters (zero focal length).
    let mut z = c.clone();
    if let AnyLens::OpenCv(m) = &mut z.camera.lens {
        m.fx = 0.0;
    }
    assert!(matches!(
        z.validate(),
        Err(CalibResultError::BadCamera { .. })
    ));
}

#[test]
fn result_json_sigma_only_is_diagonal_and_rig_forms() {
    let c = sample_calibration();
    let sig_only = edit_json(&c, |v| {
        v["covariance_deg_m"] = serde_json::Value::Null;
        v["sigma_theta_x_deg"] = 0.01.into();
        v["sigma_theta_y_deg"] = 0.02.into();
        v["sigma_theta_z_deg"] = 0.03.into();
        v["sigma_lever_arm_m"] = serde_json::json!([0.001, 0.002, 0.003]);
    });
    let back = SystemCalibration::from_json_str(&sig_only).unwrap();
    let cov = back.covariance.unwrap();
    assert!((cov[(1, 1)].sqrt() - 0.02f64.to_radians()).abs() < 1e-18);
    assert!((cov[(4, 4)].sqrt() - 0.002).abs() < 1e-18);
    assert_eq!(cov[(0, 1)], 0.0);
    let s = back.sigma().unwrap();
    assert!((s[2] - 0.03f64.to_radians()).abs() < 1e-18);
    // No uncertainty at all.
    let none = edit_json(&c, |v| {
        v["covariance_deg_m"] = serde_json::Value::Null;
        for k in [
            "sigma_theta_x_deg",
            "sigma_theta_y_deg",
            "sigma_theta_z_deg",
            "sigma_lever_arm_m",
        ] {
            v[k] = serde_json::Value::Null;
        }
    });
    assert!(SystemCalibration::from_json_str(&none)
        .unwrap()
        .covariance
        .is_none());

    // A rig: a list, or a single camera object.
    let mut oblique = c.clone();
    oblique.camera_id = Some("left".into());
    oblique.mount = Matrix3::new(
        0.0,
        -1.0,
        0.0,
        0.5f64.sqrt(),
        0.0,
        0.5f64.sqrt(),
        -(0.5f64.sqrt()),
        0.0,
        0.5f64.sqrt(),
    );
    oblique.refresh_body_from_cam();
    let rig = RigCalibration {
        cameras: vec![c.clone(), oblique.clone()],
    };
    let text = rig.to_json_string().unwrap();
    let back = RigCalibration::from_json_str(&text).unwrap();
    assert_eq!(back.cameras.len(), 2);
    assert!(
        (back.camera("left").unwrap().body_from_cam - oblique.body_from_cam)
            .abs()
            .max()
            < 1e-15
    );
    let single = RigCalibration::from_json_str(&c.to_json_string().unwrap()).unwrap();
    assert_eq!(single.cameras.len(), 1);
    let dup = RigCalibration {
        cameras: vec![c.clone(), c.clone()],
    };
    let e = RigCalibration::from_json_str(&dup.to_json_string().unwrap()).unwrap_err();
    assert!(
        matches!(e, CalibResultError::DuplicateCameraId { .. }),
        "{e}"
    );
}

// ---------------------------------------------------------------------------------------
// POS → camera pose

#[test]
fn pose_chain_level_nadir_heading_north_and_east() {
    let f = frame();
    let calib = SystemCalibration::new(
        pinhole(1000.0, 640, 480),
        nadir_mount(),
        BoresightAngles::ZERO,
        Vector3::new(1.0, 0.0, 0.0),
        CalibrationMethod::Nominal,
    );
    // Above the origin (same latitude and longitude: NED → ENU is the plain axis swap).
    let imu = ImuPose {
        geodetic: Geodetic::new(
            f.origin().lat_rad,
            f.origin().lon_rad,
            f.origin().h_m + 150.0,
        ),
        roll_rad: 0.0,
        pitch_rad: 0.0,
        heading_rad: 0.0,
        sigma: None,
    };
    let p_imu = f.enu_from_geodetic(&imu.geodetic);
    assert!((p_imu - Vector3::new(0.0, 0.0, 150.0)).norm() < 1e-8);
    let pose = camera_pose_from_imu(&f, &imu, &calib).unwrap();
    let m = pose.map_from_cam();
    // Optical axis down, image top (−y) north, image right (+x) east.
    assert!((m * Vector3::z() - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-12);
    assert!((m * -Vector3::y() - Vector3::new(0.0, 1.0, 0.0)).norm() < 1e-12);
    assert!((m * Vector3::x() - Vector3::new(1.0, 0.0, 0.0)).norm() < 1e-12);
    // Lever arm 1 m forward → camera 1 m north of the IMU.
    assert!((pose.centre_map_m - p_imu - Vector3::new(0.0, 1.0, 0.0)).norm() < 1e-12);
    // cam_from_world maps the centre to the camera origin.
    assert!((pose.cam_from_world * pose.centre_map_m + pose.cam_from_world_t_m).norm() < 1e-9);
    // A ground point 150 m straight below: on the optical axis.
    let below = pose.point_in_cam(&(pose.centre_map_m - Vector3::new(0.0, 0.0, 150.0)));
    assert!((below - Vector3::new(0.0, 0.0, 150.0)).norm() < 1e-9);

    // Heading east: lever arm → 1 m east; image top → east; image right → south.
    let imu_e = ImuPose {
        heading_rad: 90f64.to_radians(),
        ..imu
    };
    let pose = camera_pose_from_imu(&f, &imu_e, &calib).unwrap();
    let m = pose.map_from_cam();
    assert!((pose.centre_map_m - p_imu - Vector3::new(1.0, 0.0, 0.0)).norm() < 1e-12);
    assert!((m * -Vector3::y() - Vector3::new(1.0, 0.0, 0.0)).norm() < 1e-12);
    assert!((m * Vector3::x() - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-12);
    // Pitch up 10° (nose up), heading north: the belly, and with it the optical axis, turns
    // forward (north); the lever arm rises.
    let imu_p = ImuPose {
        pitch_rad: 10f64.to_radians(),
        ..imu
    };
    let pose = camera_pose_from_imu(&f, &imu_p, &calib).unwrap();
    let axis = pose.map_from_cam() * Vector3::z();
    let (s, c) = 10f64.to_radians().sin_cos();
    assert!((axis - Vector3::new(0.0, s, -c)).norm() < 1e-12);
    assert!((pose.centre_map_m - p_imu - Vector3::new(0.0, c, s)).norm() < 1e-12);
    // Roll right 10° (right wing down): the optical axis swings to the left (west).
    let imu_r = ImuPose {
        roll_rad: 10f64.to_radians(),
        ..imu
    };
    let pose = camera_pose_from_imu(&f, &imu_r, &calib).unwrap();
    let axis = pose.map_from_cam() * Vector3::z();
    assert!((axis - Vector3::new(-s, 0.0, -c)).norm() < 1e-12);
}

#[test]
fn pose_chain_matches_written_out_composition() {
    let f = frame();
    let mut rng = Rng(11);
    for _ in 0..20 {
        let angles = BoresightAngles::new(
            rng.range(-0.1, 0.1),
            rng.range(-0.1, 0.1),
            rng.range(-3.0, 3.0),
        );
        let lever = Vector3::new(
            rng.range(-2.0, 2.0),
            rng.range(-2.0, 2.0),
            rng.range(-2.0, 2.0),
        );
        let calib = SystemCalibration::new(
            pinhole(1000.0, 640, 480),
            nadir_mount(),
            angles,
            lever,
            CalibrationMethod::Nominal,
        );
        // The vehicle 5–20 km from the origin: the meridian convergence matters.
        let veh = Geodetic::from_deg(
            47.3769 + rng.range(-0.1, 0.1),
            8.5417 + rng.range(-0.2, 0.2),
            rng.range(400.0, 3000.0),
        );
        let (roll, pitch, heading) = (
            rng.range(-0.3, 0.3),
            rng.range(-0.3, 0.3),
            rng.range(0.0, std::f64::consts::TAU),
        );
        let imu = ImuPose {
            geodetic: veh,
            roll_rad: roll,
            pitch_rad: pitch,
            heading_rad: heading,
            sigma: None,
        };
        let pose = camera_pose_from_imu(&f, &imu, &calib).unwrap();

        // Independent composition, every matrix written out.
        let (lat0, lon0) = (f.origin().lat_rad, f.origin().lon_rad);
        let (lat, lon) = (veh.lat_rad, veh.lon_rad);
        // Rows of enu_from_ecef at the origin: east, north, up.
        let e0 = Vector3::new(-lon0.sin(), lon0.cos(), 0.0);
        let n0 = Vector3::new(
            -lat0.sin() * lon0.cos(),
            -lat0.sin() * lon0.sin(),
            lat0.cos(),
        );
        let u0 = Vector3::new(lat0.cos() * lon0.cos(), lat0.cos() * lon0.sin(), lat0.sin());
        // Columns of ecef_from_ned at the vehicle: north, east, down.
        let n = Vector3::new(-lat.sin() * lon.cos(), -lat.sin() * lon.sin(), lat.cos());
        let e = Vector3::new(-lon.sin(), lon.cos(), 0.0);
        let d = -Vector3::new(lat.cos() * lon.cos(), lat.cos() * lon.sin(), lat.sin());
        let enu_from_ecef = Matrix3::from_rows(&[e0.transpose(), n0.transpose(), u0.transpose()]);
        let ecef_from_ned = Matrix3::from_columns(&[n, e, d]);
        let (sr, cr) = roll.sin_cos();
        let (sp, cp) = pitch.sin_cos();
        let (sh, ch) = heading.sin_cos();
        let rz = Matrix3::new(ch, -sh, 0.0, sh, ch, 0.0, 0.0, 0.0, 1.0);
        let ry = Matrix3::new(cp, 0.0, sp, 0.0, 1.0, 0.0, -sp, 0.0, cp);
        let rx = Matrix3::new(1.0, 0.0, 0.0, 0.0, cr, -sr, 0.0, sr, cr);
        let map_from_body = enu_from_ecef * ecef_from_ned * rz * ry * rx;
        let (tx, ty, tz) = (angles.theta_x_rad, angles.theta_y_rad, angles.theta_z_rad);
        let r1 = Matrix3::new(
            1.0,
            0.0,
            0.0,
            0.0,
            tx.cos(),
            tx.sin(),
            0.0,
            -tx.sin(),
            tx.cos(),
        );
        let r2 = Matrix3::new(
            ty.cos(),
            0.0,
            -ty.sin(),
            0.0,
            1.0,
            0.0,
            ty.sin(),
            0.0,
            ty.cos(),
        );
        let r3 = Matrix3::new(
            tz.cos(),
            tz.sin(),
            0.0,
            -tz.sin(),
            tz.cos(),
            0.0,
            0.0,
            0.0,
            1.0,
        );
        let map_from_cam = map_from_body * r1 * r2 * r3 * nadir_mount();
        let centre = f.enu_from_geodetic(&veh) + map_from_body * lever;
        assert!((pose.map_from_cam() - map_from_cam).abs().max() < 1e-12);
        assert!((pose.centre_map_m - centre).norm() < 1e-8);
    }
}

// ---------------------------------------------------------------------------------------
// Intersection

/// Cameras on a sphere of radius `r` around `centre`, looking at it.
fn ring_of_cameras(rng: &mut Rng, n: usize, centre: &Vector3<f64>, r: f64) -> Vec<CameraPose> {
    (0..n)
        .map(|_| {
            let az = rng.range(0.0, std::f64::consts::TAU);
            let el = rng.range(0.1, 1.2);
            let c = centre + r * Vector3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
            CameraPose::from_map_from_cam(&look_at(&c, centre, rng.range(-3.0, 3.0)), &c)
        })
        .collect()
}

#[test]
fn intersection_recovers_exact_points() {
    let mut rng = Rng(7);
    let offset = Vector3::new(5321.7, -3120.4, 412.9); // large map coordinates
    for camera in [pinhole(1500.0, 2000, 1500), opencv5()] {
        let poses = ring_of_cameras(&mut rng, 8, &offset, 20.0);
        let mut worst: f64 = 0.0;
        for _ in 0..40 {
            let truth = offset
                + Vector3::new(
                    rng.range(-3.0, 3.0),
                    rng.range(-3.0, 3.0),
                    rng.range(-3.0, 3.0),
                );
            let rays: Vec<Ray> = poses
                .iter()
                .map(|p| Ray {
                    lens: &camera.lens,
                    pose: p,
                    pixel_px: camera.lens.project(&p.point_in_cam(&truth)).unwrap(),
                    sigma_px: 0.3,
                    calibration: None,
                })
                .collect();
            let x = intersect(&rays, &IntersectOptions::default()).unwrap();
            worst = worst.max((x.point_map_m - truth).norm());
            assert!(x.rms_reprojection_px < 1e-8);
            assert!(x.covariance_pose_m2.is_none());
            // Two rays as well.
            let x2 = intersect(&rays[..2], &IntersectOptions::default()).unwrap();
            worst = worst.max((x2.point_map_m - truth).norm());
            assert!(x2.sigma0.is_some());
        }
        assert!(
            worst < 1e-9,
            "{}: worst error {worst:e} m",
            camera.lens.model_name()
        );
    }
}

#[test]
fn intersection_pixel_covariance_matches_monte_carlo() {
    let camera = opencv5();
    let mut rng = Rng(3);
    let truth = Vector3::new(100.0, 200.0, 10.0);
    let poses = ring_of_cameras(&mut rng, 3, &truth, 15.0);
    let sigma = 0.7;
    let exact: Vec<Point2<f64>> = poses
        .iter()
        .map(|p| camera.lens.project(&p.point_in_cam(&truth)).unwrap())
        .collect();
    let trials = 2000;
    let mut chi2_sum = 0.0;
    let mut err_sum = Matrix3::zeros();
    let mut predicted = Matrix3::zeros();
    for _ in 0..trials {
        let rays: Vec<Ray> = poses
            .iter()
            .zip(&exact)
            .map(|(p, q)| Ray {
                lens: &camera.lens,
                pose: p,
                pixel_px: Point2::new(q.x + sigma * rng.normal(), q.y + sigma * rng.normal()),
                sigma_px: sigma,
                calibration: None,
            })
            .collect();
        let x = intersect(&rays, &IntersectOptions::default()).unwrap();
        let e = x.point_map_m - truth;
        chi2_sum += (e.transpose() * x.covariance_m2.try_inverse().unwrap() * e)[(0, 0)];
        err_sum += e * e.transpose();
        predicted = x.covariance_m2;
    }
    let chi2_mean = chi2_sum / trials as f64;
    // E[χ²₃] = 3, σ of the mean = sqrt(6/2000) ≈ 0.055.
    assert!((chi2_mean - 3.0).abs() < 0.25, "mean chi2 {chi2_mean}");
    let emp = err_sum / trials as f64;
    for k in 0..3 {
        let ratio = emp[(k, k)] / predicted[(k, k)];
        assert!(
            (0.85..1.15).contains(&ratio),
            "axis {k}: empirical/predicted variance {ratio}"
        );
    }
    // The a-priori covariance scales with σ²: half the σ, a quarter of the covariance.
    let at_exact = |sigma_px: f64| {
        let rays: Vec<Ray> = poses
            .iter()
            .zip(&exact)
            .map(|(p, q)| Ray {
                lens: &camera.lens,
                pose: p,
                pixel_px: *q,
                sigma_px,
                calibration: None,
            })
            .collect();
        intersect(&rays, &IntersectOptions::default())
            .unwrap()
            .covariance_m2
    };
    let (full, half) = (at_exact(sigma), at_exact(sigma / 2.0));
    assert!((half * 4.0 - full).abs().max() < 1e-12 * full.abs().max());
    // And the noisy solutions' covariance is close to the one at the truth.
    assert!((predicted - full).abs().max() < 0.05 * full.abs().max());
}

/// A level stereo pair at `h` m, heading north, nadir, base `b` m, with POS σ.
fn airborne_pair(f: &LocalTangentFrame, h: f64, b: f64, sigma: Option<PoseSigma>) -> Vec<ImuPose> {
    [-0.5 * b, 0.5 * b]
        .iter()
        .map(|y| {
            let mut p =
                ImuPose::from_map_position(f, &Vector3::new(10.0, *y, h), 0.01, -0.02, 0.05);
            p.sigma = sigma;
            p
        })
        .collect()
}

#[test]
fn intersection_pose_covariance_matches_monte_carlo() {
    let f = frame();
    let calib = SystemCalibration::new(
        pinhole(2000.0, 2000, 1500),
        nadir_mount(),
        BoresightAngles::from_deg(0.2, -0.1, 0.4),
        Vector3::new(0.3, 0.1, -0.5),
        CalibrationMethod::Nominal,
    );
    let sig = PoseSigma {
        north_m: 0.05,
        east_m: 0.04,
        down_m: 0.08,
        roll_rad: 0.005f64.to_radians(),
        pitch_rad: 0.004f64.to_radians(),
        heading_rad: 0.02f64.to_radians(),
    };
    let imus = airborne_pair(&f, 400.0, 150.0, Some(sig));
    let truth = Vector3::new(30.0, 20.0, 5.0);
    let true_poses: Vec<CameraPose> = imus
        .iter()
        .map(|i| camera_pose_from_imu(&f, i, &calib).unwrap())
        .collect();
    let exact: Vec<Point2<f64>> = true_poses
        .iter()
        .map(|p| calib.camera.lens.project(&p.point_in_cam(&truth)).unwrap())
        .collect();
    let sigma_px = 0.2;
    let mut rng = Rng(99);
    let trials = 1500;
    let mut chi2_sum = 0.0;
    let mut err_sum = Matrix3::zeros();
    let mut predicted = Matrix3::zeros();
    let mut pose_share = 0.0;
    for _ in 0..trials {
        // Perturb every IMU pose by its σ (independently), and the pixels by σ_px.
        let noisy: Vec<CameraPose> = imus
            .iter()
            .map(|i| {
                let mut p = *i;
                let dn = Vector3::new(
                    rng.normal() * sig.east_m,
                    rng.normal() * sig.north_m,
                    -rng.normal() * sig.down_m,
                );
                p.geodetic = f.geodetic_from_enu(&(f.enu_from_geodetic(&i.geodetic) + dn));
                p.roll_rad += rng.normal() * sig.roll_rad;
                p.pitch_rad += rng.normal() * sig.pitch_rad;
                p.heading_rad += rng.normal() * sig.heading_rad;
                camera_pose_from_imu(&f, &p, &calib).unwrap()
            })
            .collect();
        let rays: Vec<Ray> = noisy
            .iter()
            .zip(&exact)
            .map(|(p, q)| Ray {
                lens: &calib.camera.lens,
                pose: p,
                pixel_px: Point2::new(q.x + sigma_px * rng.normal(), q.y + sigma_px * rng.normal()),
                calibration: None,
                sigma_px,
            })
            .collect();
        let x = intersect(&rays, &IntersectOptions::default()).unwrap();
        let e = x.point_map_m - truth;
        chi2_sum += (e.transpose() * x.covariance_m2.try_inverse().unwrap() * e)[(0, 0)];
        err_sum += e * e.transpose();
        predicted = x.covariance_m2;
        pose_share = x.covariance_pose_m2.unwrap().trace() / x.covariance_m2.trace();
    }
    // The POS part dominates here: the test checks its propagation.
    assert!(pose_share > 0.5, "pose share {pose_share}");
    let chi2_mean = chi2_sum / trials as f64;
    assert!((chi2_mean - 3.0).abs() < 0.3, "mean chi2 {chi2_mean}");
    let emp = err_sum / trials as f64;
    for k in 0..3 {
        let ratio = emp[(k, k)] / predicted[(k, k)];
        assert!(
            (0.8..1.2).contains(&ratio),
            "axis {k}: empirical/predicted variance {ratio}"
        );
    }
    // Without POS σ the predicted covariance is the pixel part only (smaller).
    let rays: Vec<Ray> = true_poses
        .iter()
        .zip(&exact)
        .map(|(p, q)| Ray {
            lens: &calib.camera.lens,
            pose: p,
            pixel_px: *q,
            sigma_px,
            calibration: None,
        })
        .collect();
    let no_pose = IntersectOptions {
        include_pose_covariance: false,
        ..IntersectOptions::default()
    };
    let x = intersect(&rays, &no_pose).unwrap();
    assert!(x.covariance_pose_m2.is_none());
    assert!(x.covariance_m2.trace() < 0.5 * predicted.trace());
}

#[test]
fn intersection_error_cases() {
    let camera = pinhole(1000.0, 640, 480);
    let down = Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
    let a = CameraPose::from_map_from_cam(&down, &Vector3::new(0.0, 0.0, 100.0));
    let b = CameraPose::from_map_from_cam(&down, &Vector3::new(20.0, 0.0, 100.0));
    let truth = Vector3::new(10.0, 5.0, 0.0);
    fn ray<'a>(camera: &'a Camera, p: &'a CameraPose, q: Point2<f64>) -> Ray<'a> {
        Ray {
            lens: &camera.lens,
            pose: p,
            pixel_px: q,
            sigma_px: 0.5,
            calibration: None,
        }
    }
    let ray = |p, q| ray(&camera, p, q);
    let qa = camera.lens.project(&a.point_in_cam(&truth)).unwrap();
    let qb = camera.lens.project(&b.point_in_cam(&truth)).unwrap();
    let o = IntersectOptions::default();
    assert!(matches!(
        intersect(&[], &o),
        Err(GeorefError::TooFewRays { n_rays: 0 })
    ));
    assert!(matches!(
        intersect(&[ray(&a, qa)], &o),
        Err(GeorefError::TooFewRays { n_rays: 1 })
    ));
    assert!(intersect(&[ray(&a, qa), ray(&b, qb)], &o).is_ok());
    // The same camera twice: parallel rays.
    let e = intersect(&[ray(&a, qa), ray(&a, qa)], &o).unwrap_err();
    assert!(matches!(e, GeorefError::NearParallel { .. }), "{e}");
    // A far point: 0.2° between rays with a 0.5° minimum.
    let far = Vector3::new(10.0, 5.0, 100.0 - 20.0 / 0.2f64.to_radians());
    let e = intersect(
        &[
            ray(&a, camera.lens.project(&a.point_in_cam(&far)).unwrap()),
            ray(&b, camera.lens.project(&b.point_in_cam(&far)).unwrap()),
        ],
        &o,
    )
    .unwrap_err();
    match e {
        GeorefError::NearParallel { max_angle_deg, .. } => {
            assert!((max_angle_deg - 0.2).abs() < 0.01)
        }
        other => panic!("{other}"),
    }
    // Diverging rays (left camera looks left, right camera looks right): the closest point
    // lies above the cameras.
    let left = camera.lens.project(&Vector3::new(-1.0, 0.0, 10.0)).unwrap();
    let right = camera.lens.project(&Vector3::new(1.0, 0.0, 10.0)).unwrap();
    let e = intersect(&[ray(&a, left), ray(&b, right)], &o).unwrap_err();
    assert!(matches!(e, GeorefError::BehindCamera { .. }), "{e}");
    // Bad σ and pixels.
    let mut r0 = ray(&a, qa);
    r0.sigma_px = 0.0;
    let e = intersect(&[r0, ray(&b, qb)], &o).unwrap_err();
    assert!(
        matches!(
            e,
            GeorefError::BadRay {
                field: "sigma_px",
                ray: 0,
                ..
            }
        ),
        "{e}"
    );
    let e = intersect(&[ray(&a, qa), ray(&b, Point2::new(f64::NAN, 1.0))], &o).unwrap_err();
    assert!(
        matches!(
            e,
            GeorefError::BadRay {
                field: "pixel_px",
                ray: 1,
                ..
            }
        ),
        "{e}"
    );
}

// ---------------------------------------------------------------------------------------
// Direct georeferencing runs

struct Campaign {
    frame: LocalTangentFrame,
    calib: SystemCalibration,
    images: Vec<ImageObs>,
    checkpoints: Vec<Checkpoint>,
}

/// A strip of `n` images flying north at 500 m with a nadir camera, roll 2°, pitch −1.5°,
/// a boresight and lever arm; checkpoints on the ground. Pixels from the true chain, plus
/// noise of `sigma_px` (0 for exact).
fn campaign(n: usize, sigma_px: f64, seed: u64) -> Campaign {
    let frame = frame();
    let mut calib = SystemCalibration::new(
        pinhole(2000.0, 2000, 1500),
        nadir_mount(),
        BoresightAngles::from_deg(0.3, -0.2, 0.5),
        Vector3::new(0.4, -0.1, -0.8),
        CalibrationMethod::Integrated,
    );
    calib.camera_id = Some("nadir".into());
    let mut rng = Rng(seed);
    let checkpoints: Vec<Checkpoint> = (0..40)
        .map(|k| Checkpoint {
            label: format!("CP{k:02}"),
            position_map_m: Vector3::new(
                rng.range(-150.0, 150.0),
                rng.range(-100.0, 120.0 * n as f64),
                rng.range(0.0, 20.0),
            ),
            sigma_m: Vector3::new(0.01, 0.01, 0.02),
        })
        .collect();
    let images = (0..n)
        .map(|i| {
            let pose = ImuPose::from_map_position(
                &frame,
                &Vector3::new(
                    rng.range(-3.0, 3.0),
                    120.0 * i as f64,
                    500.0 + rng.range(-5.0, 5.0),
                ),
                2f64.to_radians() + rng.range(-0.002, 0.002),
                (-1.5f64).to_radians() + rng.range(-0.002, 0.002),
                3f64.to_radians() + rng.range(-0.002, 0.002),
            );
            let cam = camera_pose_from_imu(&frame, &pose, &calib).unwrap();
            let observations = checkpoints
                .iter()
                .filter_map(|cp| {
                    let q = calib
                        .camera
                        .lens
                        .project(&cam.point_in_cam(&cp.position_map_m))
                        .ok()?;
                    let inside = q.x >= 0.0 && q.y >= 0.0 && q.x <= 1999.0 && q.y <= 1499.0;
                    inside.then(|| PointObs {
                        label: cp.label.clone(),
                        x_px: q.x + sigma_px * rng.normal(),
                        y_px: q.y + sigma_px * rng.normal(),
                        sigma_px: sigma_px.max(0.1),
                    })
                })
                .collect();
            ImageObs {
                image: format!("{}", 6 + i),
                camera: 0,
                pose,
                observations,
            }
        })
        .collect();
    Campaign {
        frame,
        calib,
        images,
        checkpoints,
    }
}

#[test]
fn georef_run_exact_models_and_rows() {
    let c = campaign(4, 0.0, 5);
    let run = direct_georeference(
        &c.frame,
        std::slice::from_ref(&c.calib),
        &c.images,
        &c.checkpoints,
        &GeorefOptions::default(),
    )
    .unwrap();
    assert!(run.failures.is_empty(), "{:?}", run.failures);
    assert_eq!(run.poses.len(), 4);
    let models: std::collections::BTreeSet<&str> =
        run.residuals.iter().map(|r| r.model.as_str()).collect();
    for m in ["6-7", "7-8", "8-9", ALL_IMAGES_MODEL] {
        assert!(models.contains(m), "model {m} missing: {models:?}");
    }
    assert!(!models.contains("6-8"));
    // Every checkpoint seen by ≥ 2 images of a model has a row, and only those.
    for (model, imgs) in [
        ("6-7", vec![0usize, 1]),
        ("7-8", vec![1, 2]),
        ("8-9", vec![2, 3]),
        (ALL_IMAGES_MODEL, vec![0, 1, 2, 3]),
    ] {
        let expected = c
            .checkpoints
            .iter()
            .filter(|cp| {
                imgs.iter()
                    .filter(|&&i| c.images[i].observations.iter().any(|o| o.label == cp.label))
                    .count()
                    >= 2
            })
            .count();
        let got = run.residuals.iter().filter(|r| r.model == model).count();
        assert_eq!(got, expected, "model {model}");
        assert!(got >= 5, "model {model} has only {got} checkpoints");
    }
    for r in &run.residuals {
        assert!(
            r.dx_m.abs().max(r.dy_m.abs()).max(r.dz_m.abs()) < 1e-6,
            "{r:?}"
        );
        assert!(
            r.sigma_pred_z_m > r.sigma_pred_x_m,
            "height is the weak axis: {r:?}"
        );
        assert!(r.sigma_resid_z_m >= r.sigma_pred_z_m);
        if r.kind == ModelKind::AllImages {
            assert!(r.n_rays >= 2);
        } else {
            assert_eq!(r.n_rays, 2);
        }
    }
    // All overlapping pairs include 6-8 (68 % overlap: images two apart still share points).
    let opts = GeorefOptions {
        pairs: PairSelection::AllOverlapping,
        all_images: false,
        ..GeorefOptions::default()
    };
    let run = direct_georeference(
        &c.frame,
        std::slice::from_ref(&c.calib),
        &c.images,
        &c.checkpoints,
        &opts,
    )
    .unwrap();
    assert!(run.residuals.iter().any(|r| r.model == "6-8"));
    assert!(run.residuals.iter().all(|r| r.kind == ModelKind::Pair));
}

#[test]
fn georef_run_noise_matches_predicted_sigma() {
    let mut z2 = Vec::new();
    for seed in 0..6 {
        let c = campaign(4, 0.5, 100 + seed);
        let run = direct_georeference(
            &c.frame,
            std::slice::from_ref(&c.calib),
            &c.images,
            &c.checkpoints,
            &GeorefOptions::default(),
        )
        .unwrap();
        for r in &run.residuals {
            z2.push(r.dx_m / r.sigma_pred_x_m);
            z2.push(r.dy_m / r.sigma_pred_y_m);
            z2.push(r.dz_m / r.sigma_pred_z_m);
        }
    }
    // Normalised residuals have unit RMS (loose: rows of one seed share images).
    let q = rms(&z2);
    assert!(
        (0.8..1.25).contains(&q),
        "RMS of normalised residuals {q} over {} values",
        z2.len()
    );
}

#[test]
fn georef_wrong_lever_arm_sign_or_swapped_roll_pitch_grow_residuals() {
    let c = campaign(4, 0.0, 9);
    let good = direct_georeference(
        &c.frame,
        std::slice::from_ref(&c.calib),
        &c.images,
        &c.checkpoints,
        &GeorefOptions::default(),
    )
    .unwrap();
    let rms_of = |run: &boresight::georef::GeorefRun| {
        let d: Vec<f64> = run
            .residuals
            .iter()
            .flat_map(|r| [r.dx_m, r.dy_m, r.dz_m])
            .collect();
        rms(&d)
    };
    assert!(rms_of(&good) < 1e-6);

    // Lever arm with the wrong sign: every camera moves by −2·map_from_body·a, so (nearly
    // parallel attitudes) every point moves by the same vector.
    let mut flipped = c.calib.clone();
    flipped.lever_arm_body_m = -flipped.lever_arm_body_m;
    let run = direct_georeference(
        &c.frame,
        &[flipped],
        &c.images,
        &c.checkpoints,
        &GeorefOptions::default(),
    )
    .unwrap();
    let p = &c.images[0].pose;
    let map_from_body = c
        .frame
        .map_from_body(&p.geodetic, p.roll_rad, p.pitch_rad, p.heading_rad);
    let expected = -2.0 * map_from_body * c.calib.lever_arm_body_m;
    for r in &run.residuals {
        let d = Vector3::new(r.dx_m, r.dy_m, r.dz_m);
        // Not exact: the attitudes differ by ~0.1° between images, so the cameras move by
        // slightly different vectors (mm), amplified ~H/B = 4 in the intersection.
        assert!(
            (d - expected).norm() < 0.05,
            "{} {}: {d:?} vs {expected:?}",
            r.model,
            r.label
        );
    }
    assert!(rms_of(&run) > 0.5);

    // Roll and pitch swapped in the POS input: residuals of tens of metres at 500 m.
    let swapped: Vec<ImageObs> = c
        .images
        .iter()
        .map(|img| {
            let mut i = img.clone();
            std::mem::swap(&mut i.pose.roll_rad, &mut i.pose.pitch_rad);
            i
        })
        .collect();
    let run = direct_georeference(
        &c.frame,
        std::slice::from_ref(&c.calib),
        &swapped,
        &c.checkpoints,
        &GeorefOptions::default(),
    )
    .unwrap();
    // 3.5° of roll and pitch difference at 500 m: ≈ 30 m horizontally.
    let horiz: Vec<f64> = run.residuals.iter().map(|r| r.dx_m.hypot(r.dy_m)).collect();
    let h = rms(&horiz);
    assert!((15.0..60.0).contains(&h), "horizontal RMS {h}");
}

#[test]
fn georef_run_input_errors_and_failures() {
    let c = campaign(3, 0.0, 21);
    let o = GeorefOptions::default();
    let calibs = [c.calib.clone()];
    // Unknown camera index.
    let mut imgs = c.images.clone();
    imgs[1].camera = 2;
    let e = direct_georeference(&c.frame, &calibs, &imgs, &c.checkpoints, &o).unwrap_err();
    assert!(
        matches!(&e, GeorefError::UnknownCamera { image, camera: 2, n_cameras: 1 } if image == "7"),
        "{e}"
    );
    // Duplicate label in one image.
    let mut imgs = c.images.clone();
    let dup = imgs[0].observations[0].clone();
    imgs[0].observations.push(dup);
    let e = direct_georeference(&c.frame, &calibs, &imgs, &c.checkpoints, &o).unwrap_err();
    assert!(matches!(e, GeorefError::DuplicateLabel { .. }), "{e}");
    // Bad σ.
    let mut imgs = c.images.clone();
    imgs[2].observations[0].sigma_px = -1.0;
    let e = direct_georeference(&c.frame, &calibs, &imgs, &c.checkpoints, &o).unwrap_err();
    assert!(e.to_string().contains("sigma_px"), "{e}");
    // Bad pose.
    let mut imgs = c.images.clone();
    imgs[0].pose.heading_rad = f64::NAN;
    let e = direct_georeference(&c.frame, &calibs, &imgs, &c.checkpoints, &o).unwrap_err();
    assert!(e.to_string().contains("image 6"), "{e}");
    // Inconsistent calibration.
    let mut bad = c.calib.clone();
    bad.angles.theta_x_rad += 1e-3;
    let e = direct_georeference(&c.frame, &[bad], &c.images, &c.checkpoints, &o).unwrap_err();
    assert!(matches!(e, GeorefError::Calibration { .. }), "{e}");
    // A point whose two rays are spoiled so that they diverge: a failure row, the run goes on.
    let mut imgs = c.images.clone();
    let label = imgs[0]
        .observations
        .iter()
        .find(|o| imgs[1].observations.iter().any(|p| p.label == o.label))
        .unwrap()
        .label
        .clone();
    for (i, dy) in [(0usize, 700.0), (1, -700.0)] {
        let o = imgs[i]
            .observations
            .iter_mut()
            .find(|o| o.label == label)
            .unwrap();
        o.y_px += dy;
    }
    let opts = GeorefOptions {
        all_images: false,
        ..o
    };
    let run = direct_georeference(&c.frame, &calibs, &imgs, &c.checkpoints, &opts).unwrap();
    assert!(
        run.failures
            .iter()
            .any(|f| f.label == label && f.model == "6-7"),
        "{:?}",
        run.failures
    );
    assert!(run.residuals.iter().any(|r| r.model == "6-7"));
    let json = serde_json::to_string(&run.failures).unwrap();
    assert!(
        json.contains("behind camera") || json.contains("parallel"),
        "{json}"
    );
}

#[test]
fn georef_calibration_covariance_matches_monte_carlo() {
    let c = campaign(2, 0.0, 31);
    // Boresight σ 0.01°, 0.01°, 0.03° and lever arm σ 2-5 cm, with correlations.
    let mut l = Matrix6::zeros();
    let s = [
        0.01f64.to_radians(),
        0.01f64.to_radians(),
        0.03f64.to_radians(),
        0.02,
        0.03,
        0.05,
    ];
    for i in 0..6 {
        l[(i, i)] = s[i];
        if i > 0 {
            l[(i, i - 1)] = 0.4 * s[i];
        }
    }
    let cov = l * l.transpose();
    let mut calib = c.calib.clone();
    calib.covariance = Some(cov);
    let opts = GeorefOptions {
        all_images: false,
        ..GeorefOptions::default()
    };
    let truth: std::collections::BTreeMap<&str, Vector3<f64>> = c
        .checkpoints
        .iter()
        .map(|cp| (cp.label.as_str(), cp.position_map_m))
        .collect();
    let mut rng = Rng(77);
    let (mut chi2_sum, mut n, mut share) = (0.0, 0usize, 0.0);
    let trials = 400;
    for _ in 0..trials {
        // The true system is the calibration perturbed by its covariance; the pixels come
        // from the truth (plus noise of their σ), the intersection uses the nominal
        // calibration.
        let noise = l * nalgebra::Vector6::from_fn(|_, _| rng.normal());
        let mut true_calib = calib.clone();
        true_calib.angles.theta_x_rad += noise[0];
        true_calib.angles.theta_y_rad += noise[1];
        true_calib.angles.theta_z_rad += noise[2];
        true_calib.lever_arm_body_m += Vector3::new(noise[3], noise[4], noise[5]);
        true_calib.refresh_body_from_cam();
        let mut images = c.images.clone();
        for img in &mut images {
            let pose = camera_pose_from_imu(&c.frame, &img.pose, &true_calib).unwrap();
            for o in &mut img.observations {
                let q = true_calib
                    .camera
                    .lens
                    .project(&pose.point_in_cam(&truth[o.label.as_str()]))
                    .unwrap();
                o.x_px = q.x + 0.05 * rng.normal();
                o.y_px = q.y + 0.05 * rng.normal();
                o.sigma_px = 0.05;
            }
        }
        let run = direct_georeference(
            &c.frame,
            std::slice::from_ref(&calib),
            &images,
            &c.checkpoints,
            &opts,
        )
        .unwrap();
        for p in &run.points {
            let e = p.intersection.point_map_m - truth[p.label.as_str()];
            let cinv = p.intersection.covariance_m2.try_inverse().unwrap();
            chi2_sum += (e.transpose() * cinv * e)[(0, 0)];
            n += 1;
            share = p.intersection.covariance_calibration_m2.unwrap().trace()
                / p.intersection.covariance_m2.trace();
        }
    }
    assert!(share > 0.8, "calibration share {share}");
    let chi2_mean = chi2_sum / n as f64;
    // Points of one trial share the perturbation: the mean is less certain than n suggests.
    assert!(
        (chi2_mean - 3.0).abs() < 0.4,
        "mean chi2 {chi2_mean} over {n}"
    );
    // Off: the covariance is the pixel part only and far too small for these errors.
    let off = GeorefOptions {
        use_calibration_covariance: false,
        ..opts
    };
    let run = direct_georeference(
        &c.frame,
        std::slice::from_ref(&calib),
        &c.images,
        &c.checkpoints,
        &off,
    )
    .unwrap();
    assert!(run
        .points
        .iter()
        .all(|p| p.intersection.covariance_calibration_m2.is_none()));
}

/// `vee` of the skew part of `a·bᵀ − I`: the small rotation from `b` to `a`.
fn small_rot(a: &Matrix3<f64>, b: &Matrix3<f64>) -> Vector3<f64> {
    let d = a * b.transpose();
    0.5 * Vector3::new(
        d[(2, 1)] - d[(1, 2)],
        d[(0, 2)] - d[(2, 0)],
        d[(1, 0)] - d[(0, 1)],
    )
}

#[test]
fn pose_jacobians_match_finite_differences() {
    use boresight::georef::{camera_pose_calibration_jacobian, camera_pose_jacobian};
    let f = frame();
    let mut calib = sample_calibration();
    calib.angles = BoresightAngles::from_deg(1.5, -2.0, 30.0);
    calib.refresh_body_from_cam();
    let imu = ImuPose {
        geodetic: Geodetic::from_deg(47.45, 8.60, 1200.0),
        roll_rad: 0.05,
        pitch_rad: -0.03,
        heading_rad: 2.0,
        sigma: None,
    };
    let base = camera_pose_from_imu(&f, &imu, &calib).unwrap();
    // Calibration parameters (Θx, Θy, Θz, lever).
    let jc = camera_pose_calibration_jacobian(&f, &imu, &calib);
    let h = 1e-6;
    for k in 0..6 {
        let mut p = calib.clone();
        let mut m = calib.clone();
        match k {
            0 => {
                (p.angles.theta_x_rad, m.angles.theta_x_rad) =
                    (p.angles.theta_x_rad + h, m.angles.theta_x_rad - h)
            }
            1 => {
                (p.angles.theta_y_rad, m.angles.theta_y_rad) =
                    (p.angles.theta_y_rad + h, m.angles.theta_y_rad - h)
            }
            2 => {
                (p.angles.theta_z_rad, m.angles.theta_z_rad) =
                    (p.angles.theta_z_rad + h, m.angles.theta_z_rad - h)
            }
            _ => {
                p.lever_arm_body_m[k - 3] += h;
                m.lever_arm_body_m[k - 3] -= h;
            }
        }
        p.refresh_body_from_cam();
        m.refresh_body_from_cam();
        let pp = camera_pose_from_imu(&f, &imu, &p).unwrap();
        let pm = camera_pose_from_imu(&f, &imu, &m).unwrap();
        let dc = (pp.centre_map_m - pm.centre_map_m) / (2.0 * h);
        let dt = small_rot(&pp.map_from_cam(), &pm.map_from_cam()) / (2.0 * h);
        for r in 0..3 {
            assert!((jc[(r, k)] - dc[r]).abs() < 1e-6, "dc/dpsi[{r},{k}]");
            assert!(
                (jc[(3 + r, k)] - dt[r]).abs() < 1e-7,
                "dtheta/dpsi[{r},{k}]"
            );
        }
    }
    // POS parameters: a position shift through ECEF (independent of the NED shortcut).
    let jp = camera_pose_jacobian(&f, &imu, &calib);
    let ecef = boresight::geom::ecef_from_geodetic(&imu.geodetic);
    let ned = boresight::geom::ecef_from_ned_rotation(imu.geodetic.lat_rad, imu.geodetic.lon_rad);
    for k in 0..3 {
        let shifted = boresight::geom::geodetic_from_ecef(&(ecef + ned.column(k) * 0.01));
        let moved = camera_pose_from_imu(
            &f,
            &ImuPose {
                geodetic: shifted,
                ..imu
            },
            &calib,
        )
        .unwrap();
        let dc = (moved.centre_map_m - base.centre_map_m) / 0.01;
        assert!(
            (jp.fixed_view::<3, 1>(0, k) - dc).norm() < 1e-6,
            "dc/dned[{k}]"
        );
    }
    // Attitude: heading turns the camera about the local vertical (≈ map z near the origin).
    let dh = jp.fixed_view::<3, 1>(3, 5).into_owned();
    assert!((dh - Vector3::new(0.0, 0.0, -1.0)).norm() < 0.01, "{dh:?}");
}

#[test]
fn georef_rig_of_two_cameras_uses_each_calibration() {
    let c = campaign(3, 0.0, 41);
    // A second camera, forward-oblique by 20°, other lens and lever arm.
    let tilt = 20f64.to_radians();
    let (s, co) = tilt.sin_cos();
    // cam z = (sin t, 0, cos t) in body (down and forward), cam x = body y, cam y = z × x.
    let z = Vector3::new(s, 0.0, co);
    let x = Vector3::y();
    let mount = Matrix3::from_columns(&[x, z.cross(&x), z]);
    let mut oblique = SystemCalibration::new(
        opencv5(),
        mount,
        BoresightAngles::from_deg(-0.4, 0.1, 0.2),
        Vector3::new(0.6, 0.2, -0.7),
        CalibrationMethod::Integrated,
    );
    oblique.camera_id = Some("oblique".into());
    let mut images = c.images.clone();
    for img in &c.images {
        let pose = camera_pose_from_imu(&c.frame, &img.pose, &oblique).unwrap();
        let observations = c
            .checkpoints
            .iter()
            .filter_map(|cp| {
                let pc = pose.point_in_cam(&cp.position_map_m);
                let q = oblique.camera.lens.project(&pc).ok()?;
                (q.x >= 0.0 && q.y >= 0.0 && q.x <= 1279.0 && q.y <= 959.0).then(|| PointObs {
                    label: cp.label.clone(),
                    x_px: q.x,
                    y_px: q.y,
                    sigma_px: 0.2,
                })
            })
            .collect();
        images.push(ImageObs {
            image: format!("o{}", img.image),
            camera: 1,
            pose: img.pose,
            observations,
        });
    }
    let calibs = [c.calib.clone(), oblique.clone()];
    let opts = GeorefOptions {
        pairs: PairSelection::AllOverlapping,
        ..GeorefOptions::default()
    };
    let run = direct_georeference(&c.frame, &calibs, &images, &c.checkpoints, &opts).unwrap();
    // Two cameras of one exposure are ~1 m apart: their rays are refused as near-parallel,
    // and only those.
    assert!(!run.failures.is_empty());
    for f in &run.failures {
        let (a, b) = f.model.split_once('-').unwrap();
        assert_eq!(format!("o{a}"), b, "{f:?}");
        assert!(matches!(f.error, GeorefError::NearParallel { .. }), "{f:?}");
    }
    // Nadir–oblique pairs exist and close to the truth.
    assert!(
        run.residuals.iter().any(|r| r.model == "6-o7"),
        "no mixed model"
    );
    for r in &run.residuals {
        assert!(
            r.dx_m.abs().max(r.dy_m.abs()).max(r.dz_m.abs()) < 1e-6,
            "{r:?}"
        );
    }
    // With the two calibrations' lever arms and boresights exchanged, they do not.
    let mut swapped = [c.calib.clone(), oblique.clone()];
    swapped[1].angles = c.calib.angles;
    swapped[1].lever_arm_body_m = c.calib.lever_arm_body_m;
    swapped[1].refresh_body_from_cam();
    let run = direct_georeference(&c.frame, &swapped, &images, &c.checkpoints, &opts).unwrap();
    let worst = run
        .residuals
        .iter()
        .filter(|r| r.model.contains('o'))
        .map(|r| r.dx_m.hypot(r.dy_m).hypot(r.dz_m))
        .fold(0.0, f64::max);
    assert!(worst > 1.0, "worst {worst}");
}

#[test]
fn georef_rows_feed_the_report_tables() {
    let c = campaign(3, 0.3, 55);
    let run = direct_georeference(
        &c.frame,
        std::slice::from_ref(&c.calib),
        &c.images,
        &c.checkpoints,
        &GeorefOptions::default(),
    )
    .unwrap();
    let rows: Vec<_> = run.residuals.iter().map(|r| r.to_report()).collect();
    for (a, b) in run.residuals.iter().zip(&rows) {
        let cp = c.checkpoints.iter().find(|p| p.label == a.label).unwrap();
        assert_eq!(b.x_m, cp.position_map_m.x);
        assert_eq!(b.dz_m, a.dz_m);
        assert_eq!(b.model.as_deref(), Some(a.model.as_str()));
    }
    let tables = boresight::report::stats::checkpoint_tables(&rows);
    // Overall, then one per model: 6-7, 7-8, all.
    assert_eq!(
        tables.len(),
        4,
        "{:?}",
        tables.iter().map(|t| &t.key).collect::<Vec<_>>()
    );
    assert!(tables.iter().any(|t| t.model.as_deref() == Some("6-7")));
}
