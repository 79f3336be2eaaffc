//! Exterior orientation of a camera at exposure from an IMU pose and a [`SystemCalibration`].
//!
//! The chain (all rotations map vectors of the right-hand frame to the left-hand one):
//!
//! ```text
//! ned_from_body  = Rz(heading)·Ry(pitch)·Rx(roll)              NED at the vehicle
//! map_from_body  = enu_from_ned_at(vehicle) · ned_from_body     exact, through ECEF
//! map_from_cam   = map_from_body · body_from_cam                body_from_cam = R_c^b(Θ)·M
//! centre_map_m   = p_imu_map_m + map_from_body · lever_arm_body_m
//! cam_from_world = map_from_camᵀ,   t = −cam_from_world · centre_map_m
//! p_cam          = cam_from_world · p_map + t
//! ```
//!
//! The map ("world") frame is the project's [`LocalTangentFrame`] (ENU at its origin).

use super::GeorefError;
use crate::calib::result::SystemCalibration;
use crate::geom::{
    boresight_rcb_jacobian, camera_position, ecef_from_ned_rotation, Geodetic, LocalTangentFrame,
};
use nalgebra::{Matrix3, Matrix6, SMatrix, Vector3};
use serde::{Deserialize, Serialize};

/// One-σ uncertainty of an IMU pose, as the SMRMSG file gives it: position in the local
/// NED frame at the vehicle (m), attitude angles (rad). Taken as uncorrelated.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PoseSigma {
    /// σ of the north position, m.
    pub north_m: f64,
    /// σ of the east position, m.
    pub east_m: f64,
    /// σ of the down position, m.
    pub down_m: f64,
    /// σ of roll, rad.
    pub roll_rad: f64,
    /// σ of pitch, rad.
    pub pitch_rad: f64,
    /// σ of (true) heading, rad.
    pub heading_rad: f64,
}

/// The IMU pose at an exposure: WGS84 position of the IMU reference point and the attitude of
/// the body frame (x forward, y right, z down) in the NED frame at that position,
/// `ned_from_body = Rz(heading)·Ry(pitch)·Rx(roll)` (active rotations), true heading.
///
/// For a POS sample (`pos::PosSample`) the fields are its `geodetic`, `roll_rad`, `pitch_rad`,
/// `heading_rad` and its σ.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ImuPose {
    /// Position of the IMU reference point.
    pub geodetic: Geodetic,
    /// Roll, rad.
    pub roll_rad: f64,
    /// Pitch, rad.
    pub pitch_rad: f64,
    /// True heading, rad.
    pub heading_rad: f64,
    /// Its uncertainty, when known (used to propagate the pose covariance).
    #[serde(default)]
    pub sigma: Option<PoseSigma>,
}

impl ImuPose {
    /// A pose from an IMU position given in map coordinates (ENU at `frame`'s origin, m);
    /// the geodetic position is computed exactly (`frame.geodetic_from_enu`).
    #[must_use]
    pub fn from_map_position(
        frame: &LocalTangentFrame,
        p_imu_map_m: &Vector3<f64>,
        roll_rad: f64,
        pitch_rad: f64,
        heading_rad: f64,
    ) -> Self {
        Self {
            geodetic: frame.geodetic_from_enu(p_imu_map_m),
            roll_rad,
            pitch_rad,
            heading_rad,
            sigma: None,
        }
    }

    /// Checks the numbers (finite, latitude within ±90°, non-negative finite σ).
    ///
    /// # Errors
    /// [`GeorefError::BadPose`] naming the field.
    pub fn check(&self) -> Result<(), GeorefError> {
        self.geodetic
            .check()
            .map_err(|source| GeorefError::BadPose {
                field: "geodetic",
                reason: source.to_string(),
            })?;
        for (field, v) in [
            ("roll_rad", self.roll_rad),
            ("pitch_rad", self.pitch_rad),
            ("heading_rad", self.heading_rad),
        ] {
            if !v.is_finite() {
                return Err(GeorefError::BadPose {
                    field,
                    reason: format!("{v} is not finite"),
                });
            }
        }
        if let Some(s) = &self.sigma {
            for (field, v) in [
                ("sigma.north_m", s.north_m),
                ("sigma.east_m", s.east_m),
                ("sigma.down_m", s.down_m),
                ("sigma.roll_rad", s.roll_rad),
                ("sigma.pitch_rad", s.pitch_rad),
                ("sigma.heading_rad", s.heading_rad),
            ] {
                if !(v.is_finite() && v >= 0.0) {
                    return Err(GeorefError::BadPose {
                        field,
                        reason: format!("{v} is not a finite non-negative σ"),
                    });
                }
            }
        }
        Ok(())
    }
}

/// A camera's exterior orientation in the map frame (ENU at the project origin, m).
///
/// `p_cam = cam_from_world · p_map + cam_from_world_t_m` (camera frame x right, y down,
/// z forward); `centre_map_m` is the perspective centre, `= −cam_from_worldᵀ · t`.
///
/// `covariance`, when known, is the 6×6 covariance of the perturbation
/// (δc (m, map axes), δθ (rad, map axes)) with `centre' = centre + δc` and
/// `map_from_cam' = exp([δθ]×) · map_from_cam`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraPose {
    /// Rotation from the map frame to the camera frame.
    pub cam_from_world: Matrix3<f64>,
    /// Translation of `cam_from_world`, m.
    pub cam_from_world_t_m: Vector3<f64>,
    /// The perspective centre in the map frame, m.
    pub centre_map_m: Vector3<f64>,
    /// Covariance of (δc, δθ), see above; `None` when unknown.
    pub covariance: Option<Matrix6<f64>>,
}

impl CameraPose {
    /// From `map_from_cam` and the perspective centre (map frame, m), no covariance.
    #[must_use]
    pub fn from_map_from_cam(map_from_cam: &Matrix3<f64>, centre_map_m: &Vector3<f64>) -> Self {
        let cam_from_world = map_from_cam.transpose();
        Self {
            cam_from_world,
            cam_from_world_t_m: -(cam_from_world * centre_map_m),
            centre_map_m: *centre_map_m,
            covariance: None,
        }
    }

    /// `map_from_cam = cam_from_worldᵀ`.
    #[must_use]
    pub fn map_from_cam(&self) -> Matrix3<f64> {
        self.cam_from_world.transpose()
    }

    /// A map point in the camera frame, `cam_from_world · (p − centre)`.
    #[must_use]
    pub fn point_in_cam(&self, p_map_m: &Vector3<f64>) -> Vector3<f64> {
        self.cam_from_world * (p_map_m - self.centre_map_m)
    }
}

/// `map_from_body` and the perspective centre for one IMU pose (the chain of the module
/// documentation).
fn compose(
    frame: &LocalTangentFrame,
    imu: &ImuPose,
    calib: &SystemCalibration,
) -> (Matrix3<f64>, Vector3<f64>) {
    let map_from_body =
        frame.map_from_body(&imu.geodetic, imu.roll_rad, imu.pitch_rad, imu.heading_rad);
    let p_imu = frame.enu_from_geodetic(&imu.geodetic);
    let centre = camera_position(&p_imu, &map_from_body, &calib.lever_arm_body_m);
    (map_from_body * calib.body_from_cam, centre)
}

/// The small rotation vector δθ with `a ≈ exp([δθ]×) · b` (both rotations, close).
fn small_rotation(a: &Matrix3<f64>, b: &Matrix3<f64>) -> Vector3<f64> {
    let d = a * b.transpose();
    Vector3::new(
        0.5 * (d[(2, 1)] - d[(1, 2)]),
        0.5 * (d[(0, 2)] - d[(2, 0)]),
        0.5 * (d[(1, 0)] - d[(0, 1)]),
    )
}

/// The Jacobian of the camera pose perturbation (δc, δθ) (see [`CameraPose`]) with respect
/// to the IMU pose parameters (δnorth, δeast, δdown (m, NED at the vehicle), δroll, δpitch,
/// δheading (rad)): position columns analytic (`enu_from_ned_at`), attitude columns by central
/// differences (step 1e-5 rad, truncation error ~1e-10 relative).
#[must_use]
pub fn camera_pose_jacobian(
    frame: &LocalTangentFrame,
    imu: &ImuPose,
    calib: &SystemCalibration,
) -> SMatrix<f64, 6, 6> {
    let mut j = SMatrix::<f64, 6, 6>::zeros();
    // Position: a shift of the IMU by δ (NED at the vehicle) shifts the centre by
    // enu_from_ned_at · δ (the change of the NED frame over millimetres is negligible).
    let map_from_ned = frame.ecef_from_map().transpose()
        * ecef_from_ned_rotation(imu.geodetic.lat_rad, imu.geodetic.lon_rad);
    j.fixed_view_mut::<3, 3>(0, 0).copy_from(&map_from_ned);
    const H: f64 = 1e-5;
    for k in 0..3 {
        let mut plus = *imu;
        let mut minus = *imu;
        match k {
            0 => {
                plus.roll_rad += H;
                minus.roll_rad -= H;
            }
            1 => {
                plus.pitch_rad += H;
                minus.pitch_rad -= H;
            }
            _ => {
                plus.heading_rad += H;
                minus.heading_rad -= H;
            }
        }
        let (r_p, c_p) = compose(frame, &plus, calib);
        let (r_m, c_m) = compose(frame, &minus, calib);
        let dc = (c_p - c_m) / (2.0 * H);
        let dtheta = small_rotation(&r_p, &r_m) / (2.0 * H);
        j.fixed_view_mut::<3, 1>(0, 3 + k).copy_from(&dc);
        j.fixed_view_mut::<3, 1>(3, 3 + k).copy_from(&dtheta);
    }
    j
}

/// The Jacobian of the camera pose perturbation (δc, δθ) (see [`CameraPose`]) with respect
/// to the calibration parameters in [`SystemCalibration::covariance`] order (Θx, Θy, Θz (rad),
/// lever x, y, z (m, body axes)), analytic: `δc = map_from_body · δa`,
/// `[δθ]× = map_from_body · ∂R_c^b/∂Θ · M · map_from_camᵀ`.
#[must_use]
pub fn camera_pose_calibration_jacobian(
    frame: &LocalTangentFrame,
    imu: &ImuPose,
    calib: &SystemCalibration,
) -> SMatrix<f64, 6, 6> {
    let map_from_body =
        frame.map_from_body(&imu.geodetic, imu.roll_rad, imu.pitch_rad, imu.heading_rad);
    let map_from_cam = map_from_body * calib.body_from_cam;
    let mut j = SMatrix::<f64, 6, 6>::zeros();
    for (k, d) in boresight_rcb_jacobian(&calib.angles).iter().enumerate() {
        let w = map_from_body * d * calib.mount * map_from_cam.transpose();
        let dtheta = Vector3::new(
            0.5 * (w[(2, 1)] - w[(1, 2)]),
            0.5 * (w[(0, 2)] - w[(2, 0)]),
            0.5 * (w[(1, 0)] - w[(0, 1)]),
        );
        j.fixed_view_mut::<3, 1>(3, k).copy_from(&dtheta);
    }
    j.fixed_view_mut::<3, 3>(0, 3).copy_from(&map_from_body);
    j
}

/// The camera's exterior orientation at exposure from an IMU pose and the system calibration:
/// `map_from_cam = map_from_body · body_from_cam`,
/// `centre = p_imu + map_from_body · lever_arm_body_m` (see the module documentation for the
/// whole chain). When `imu.sigma` is given, the pose covariance is propagated from it
/// ([`camera_pose_jacobian`]; POS errors uncorrelated, calibration taken as exact).
///
/// # Errors
/// [`GeorefError::BadPose`] for non-finite or out-of-range pose numbers.
///
/// # Example
/// ```
/// use boresight::calib::result::{CalibrationMethod, SystemCalibration};
/// use boresight::camera::{AnyLens, Camera, Pinhole};
/// use boresight::geom::{BoresightAngles, Geodetic, LocalTangentFrame};
/// use boresight::georef::{camera_pose_from_imu, ImuPose};
/// use nalgebra::{Matrix3, Vector3};
/// let frame = LocalTangentFrame::new(Geodetic::from_deg(45.0, 7.0, 0.0));
/// let camera = Camera {
///     lens: AnyLens::Pinhole(Pinhole { fx: 1000.0, fy: 1000.0, cx: 320.0, cy: 240.0 }),
///     width_px: 640,
///     height_px: 480,
/// };
/// // Nadir camera, image top towards the nose; lever arm 1 m forward.
/// let mount = Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
/// let calib = SystemCalibration::new(camera, mount, BoresightAngles::ZERO,
///     Vector3::new(1.0, 0.0, 0.0), CalibrationMethod::Nominal);
/// // Level, heading north, at the origin, 100 m up.
/// let imu = ImuPose::from_map_position(&frame, &Vector3::new(0.0, 0.0, 100.0), 0.0, 0.0, 0.0);
/// let pose = camera_pose_from_imu(&frame, &imu, &calib).unwrap();
/// assert!((pose.centre_map_m - Vector3::new(0.0, 1.0, 100.0)).norm() < 1e-6);
/// assert!((pose.map_from_cam() * Vector3::z() - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-9);
/// ```
pub fn camera_pose_from_imu(
    frame: &LocalTangentFrame,
    imu: &ImuPose,
    calib: &SystemCalibration,
) -> Result<CameraPose, GeorefError> {
    imu.check()?;
    let (map_from_cam, centre) = compose(frame, imu, calib);
    let mut pose = CameraPose::from_map_from_cam(&map_from_cam, &centre);
    if let Some(s) = &imu.sigma {
        let j = camera_pose_jacobian(frame, imu, calib);
        let var = Matrix6::from_diagonal(&nalgebra::Vector6::new(
            s.north_m * s.north_m,
            s.east_m * s.east_m,
            s.down_m * s.down_m,
            s.roll_rad * s.roll_rad,
            s.pitch_rad * s.pitch_rad,
            s.heading_rad * s.heading_rad,
        ));
        pose.covariance = Some(j * var * j.transpose());
    }
    Ok(pose)
}
