//! Scenarios: the true camera, mount, trajectory and exposures of a simulated calibration.

use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use serde::Serialize;

use super::frames::{boresight_rcb, ned_from_body_rph, Tangent};
use super::hazards::Hazards;
use super::render::RenderOptions;
use super::SimError;
use crate::cage::{Cage, CageFrame};
use crate::camera::LensModel;

/// Trajectory sample interval of the simulated POS, seconds (200 Hz).
pub const POS_DT_S: f64 = 0.005;

/// Which experiment of the seed paper is simulated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ScenarioKind {
    /// The van test with the calibration cage (seed §4).
    Terrestrial,
    /// The calibration flight over a control field (seed §3.1).
    Airborne,
}

/// The camera-to-IMU mount: true boresight angles, nominal mount matrix `M` and lever arm.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Mount {
    /// Boresight angles Θx, Θy, Θz of seed Eq. (1), radians.
    pub boresight_rad: [f64; 3],
    /// The nominal mount `M` (`v_c = M · v_cam`), a rotation.
    pub nominal_mount: Matrix3<f64>,
    /// Lever arm: the camera's perspective centre in the body frame, metres.
    pub lever_arm_body_m: Vector3<f64>,
}

impl Mount {
    /// `body_from_cam = R_c^b · M`.
    #[must_use]
    pub fn body_from_cam(&self) -> Matrix3<f64> {
        let [x, y, z] = self.boresight_rad;
        boresight_rcb(x, y, z) * self.nominal_mount
    }

    /// Forward-looking camera (terrestrial): camera z along body x, camera x along body y,
    /// camera y along body z.
    #[must_use]
    pub fn forward_looking_mount() -> Matrix3<f64> {
        Matrix3::new(0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0)
    }

    /// Nadir-looking camera (airborne): camera z along body z (down), camera x along body y
    /// (right), camera y along −body x (image top towards the nose).
    #[must_use]
    pub fn nadir_mount() -> Matrix3<f64> {
        Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0)
    }
}

/// POS errors added to the written trajectory (the truth stays exact).
///
/// Each error component is a first-order Gauss–Markov process with the correlation time
/// `correlation_time_s` and the standard deviation σ(t) of that moment; the heading σ is
/// `heading_sigma_rad · f(t)` where the factor f grows towards `heading_max_factor` on straight
/// lines (time constant 300 s) and falls towards 1 with every radian of heading change (the
/// in-motion alignment of seed Figure 7). The σ actually used go to the SMRMSG file.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PosNoise {
    /// Add noise at all (false: the written POS is the truth).
    pub enabled: bool,
    /// Position σ per axis, metres.
    pub position_sigma_m: f64,
    /// Roll and pitch σ, radians.
    pub roll_pitch_sigma_rad: f64,
    /// Best heading σ (after manoeuvres), radians.
    pub heading_sigma_rad: f64,
    /// Heading σ factor at the start and after long straight lines.
    pub heading_max_factor: f64,
    /// Correlation time of the Gauss–Markov processes, seconds.
    pub correlation_time_s: f64,
    /// Velocity σ per axis written to SMRMSG, m/s.
    pub velocity_sigma_mps: f64,
}

impl PosNoise {
    /// Defaults of the terrestrial (van) test: 2 cm, 0.005°, 0.02°.
    #[must_use]
    pub fn terrestrial() -> PosNoise {
        PosNoise {
            enabled: true,
            position_sigma_m: 0.02,
            roll_pitch_sigma_rad: 0.005f64.to_radians(),
            heading_sigma_rad: 0.02f64.to_radians(),
            heading_max_factor: 4.0,
            correlation_time_s: 60.0,
            velocity_sigma_mps: 0.01,
        }
    }

    /// Defaults of the airborne test: 5 cm, 0.005°, 0.008°.
    #[must_use]
    pub fn airborne() -> PosNoise {
        PosNoise {
            enabled: true,
            position_sigma_m: 0.05,
            roll_pitch_sigma_rad: 0.005f64.to_radians(),
            heading_sigma_rad: 0.008f64.to_radians(),
            heading_max_factor: 4.0,
            correlation_time_s: 60.0,
            velocity_sigma_mps: 0.02,
        }
    }
}

/// One sample of the true trajectory of the IMU body.
#[derive(Debug, Clone, PartialEq)]
pub struct TrajectorySample {
    /// GPS seconds of the week (continuous base).
    pub time_s: f64,
    /// IMU position in the mapping frame (ENU at the origin), metres.
    pub p_imu_world_m: Vector3<f64>,
    /// Rotation body → mapping frame.
    pub world_from_body: Matrix3<f64>,
    /// Velocity in the mapping frame, m/s.
    pub vel_world_mps: Vector3<f64>,
}

/// One exposure.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Exposure {
    /// Image file name (`img_0001.png`).
    pub name: String,
    /// Exposure time, GPS seconds of the week; always the time of a trajectory sample.
    pub time_s: f64,
    /// Index of that sample in [`Scenario::trajectory`].
    pub sample: usize,
    /// Group: station number (terrestrial) or `day/strip` (airborne).
    pub group: String,
    /// Rotation of the camera about its optical axis relative to the station's nominal
    /// orientation, degrees (terrestrial: 0, 90, 180, 270).
    pub roll_about_axis_deg: f64,
}

/// Everything that defines a dataset, before the trajectory is generated.
#[derive(Debug, Clone)]
pub struct ScenarioConfig<L> {
    /// The experiment.
    pub kind: ScenarioKind,
    /// The true lens.
    pub lens: L,
    /// Image width, px.
    pub width_px: u32,
    /// Image height, px.
    pub height_px: u32,
    /// The true mount.
    pub mount: Mount,
    /// POS errors.
    pub noise: PosNoise,
    /// Random seed (POS noise, image noise, hazards).
    pub seed: u64,
    /// Keep at most this many exposures (evenly spread over all of them).
    pub max_images: Option<usize>,
    /// The cage or control field (terrestrial: local frame; airborne: ENU).
    pub cage: Cage,
    /// Rendering.
    pub render: RenderOptions,
    /// Hazards for the detection benchmark.
    pub hazards: Hazards,
}

impl<L> ScenarioConfig<L> {
    /// The seed's van test with the given true camera: true boresight (0.25°, −0.40°, 0.60°),
    /// lever arm (0.12, −0.05, −0.20) m, forward-looking mount, the shipped terrestrial cage.
    pub fn terrestrial(lens: L, width_px: u32, height_px: u32) -> ScenarioConfig<L> {
        ScenarioConfig {
            kind: ScenarioKind::Terrestrial,
            lens,
            width_px,
            height_px,
            mount: Mount {
                boresight_rad: [
                    0.25f64.to_radians(),
                    (-0.4f64).to_radians(),
                    0.6f64.to_radians(),
                ],
                nominal_mount: Mount::forward_looking_mount(),
                lever_arm_body_m: Vector3::new(0.12, -0.05, -0.20),
            },
            noise: PosNoise::terrestrial(),
            seed: 1,
            max_images: None,
            cage: crate::cage::terrestrial_cage(),
            render: RenderOptions::default(),
            hazards: Hazards::default(),
        }
    }

    /// The seed's calibration flight with the given true camera: true boresight (−0.15°,
    /// 0.30°, −0.50°), lever arm (0.35, 0.10, −0.45) m, nadir mount, the shipped airborne
    /// control field.
    pub fn airborne(lens: L, width_px: u32, height_px: u32) -> ScenarioConfig<L> {
        ScenarioConfig {
            kind: ScenarioKind::Airborne,
            lens,
            width_px,
            height_px,
            mount: Mount {
                boresight_rad: [
                    (-0.15f64).to_radians(),
                    0.3f64.to_radians(),
                    (-0.5f64).to_radians(),
                ],
                nominal_mount: Mount::nadir_mount(),
                lever_arm_body_m: Vector3::new(0.35, 0.10, -0.45),
            },
            noise: PosNoise::airborne(),
            seed: 1,
            max_images: None,
            cage: crate::cage::airborne_field(),
            render: RenderOptions {
                background: 0.3,
                psf_sigma_px: 0.8,
                ..RenderOptions::default()
            },
            hazards: Hazards::default(),
        }
    }
}

/// A generated scenario: configuration, frames, true trajectory and exposures.
#[derive(Debug, Clone)]
pub struct Scenario<L> {
    /// The configuration it was built from.
    pub config: ScenarioConfig<L>,
    /// The mapping ("world") frame: ENU at this origin.
    pub tangent: Tangent,
    /// Rotation cage frame → world.
    pub world_from_cage_rotation: Matrix3<f64>,
    /// Cage origin in the world frame, metres.
    pub world_from_cage_translation_m: Vector3<f64>,
    /// True trajectory at 200 Hz.
    pub trajectory: Vec<TrajectorySample>,
    /// Exposures.
    pub exposures: Vec<Exposure>,
    /// GPS week of the times.
    pub gps_week: u32,
}

/// A camera pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CamPose {
    /// Rotation world → camera.
    pub cam_from_world: Matrix3<f64>,
    /// Camera centre in the world frame, metres.
    pub centre_world_m: Vector3<f64>,
}

impl CamPose {
    /// World point → camera frame.
    #[must_use]
    pub fn to_cam(&self, p_world: &Vector3<f64>) -> Vector3<f64> {
        self.cam_from_world * (p_world - self.centre_world_m)
    }
    /// The translation `t` of `p_cam = R·p_world + t`.
    #[must_use]
    pub fn translation(&self) -> Vector3<f64> {
        -(self.cam_from_world * self.centre_world_m)
    }
}

impl<L> Scenario<L> {
    /// Cage coordinates → world.
    #[must_use]
    pub fn world_from_cage(&self, p_cage: &Vector3<f64>) -> Vector3<f64> {
        self.world_from_cage_rotation * p_cage + self.world_from_cage_translation_m
    }

    /// The true camera pose of exposure `i` (from the trajectory sample, the mount and the
    /// lever arm). `None` when `i` is out of range.
    #[must_use]
    pub fn camera_pose(&self, i: usize) -> Option<CamPose> {
        let e = self.exposures.get(i)?;
        let s = self.trajectory.get(e.sample)?;
        Some(camera_pose_from_body(
            &s.p_imu_world_m,
            &s.world_from_body,
            &self.config.mount,
        ))
    }
}

/// The camera pose from an IMU pose: `world_from_cam = world_from_body · body_from_cam`,
/// centre = `p_imu + world_from_body · lever_arm`.
#[must_use]
pub fn camera_pose_from_body(
    p_imu_world_m: &Vector3<f64>,
    world_from_body: &Matrix3<f64>,
    mount: &Mount,
) -> CamPose {
    let world_from_cam = world_from_body * mount.body_from_cam();
    CamPose {
        cam_from_world: world_from_cam.transpose(),
        centre_world_m: p_imu_world_m + world_from_body * mount.lever_arm_body_m,
    }
}

/// Days since 1970-01-01 of a civil date (proleptic Gregorian).
#[must_use]
pub fn days_from_civil(y: i64, m: u32, d: u32) -> i64 {
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let mp = (i64::from(m) + 9) % 12;
    let doy = (153 * mp + 2) / 5 + i64::from(d) - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// Civil date (y, m, d) of days since 1970-01-01.
#[must_use]
pub fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    (
        if m <= 2 {
            yoe + era * 400 + 1
        } else {
            yoe + era * 400
        },
        m,
        d,
    )
}

/// GPS − UTC in 2026, seconds.
pub const GPS_MINUS_UTC_S: f64 = 18.0;
const GPS_EPOCH_DAYS: i64 = 3657; // 1980-01-06

/// UTC civil time of a GPS time: (`YYYY:MM:DD HH:MM:SS`, milliseconds). The exposure times of
/// the simulator lie on a 5 ms grid, so milliseconds are exact.
#[must_use]
pub fn utc_of_gps(week: u32, sow_s: f64) -> (String, u32) {
    let total_ms = ((sow_s - GPS_MINUS_UTC_S) * 1000.0).round() as i64;
    let day_ms = 86_400_000;
    let days = GPS_EPOCH_DAYS + i64::from(week) * 7 + total_ms.div_euclid(day_ms);
    let ms_of_day = total_ms.rem_euclid(day_ms);
    let (y, mo, d) = civil_from_days(days);
    let s = ms_of_day / 1000;
    (
        format!(
            "{y:04}:{mo:02}:{d:02} {:02}:{:02}:{:02}",
            s / 3600,
            s / 60 % 60,
            s % 60
        ),
        (ms_of_day % 1000) as u32,
    )
}

/// GPS week and seconds of week of a UTC civil time.
#[must_use]
pub fn gps_of_utc(y: i64, mo: u32, d: u32, h: u32, mi: u32, s: u32) -> (u32, f64) {
    let days = days_from_civil(y, mo, d) - GPS_EPOCH_DAYS;
    let week = days.div_euclid(7);
    let sow =
        (days.rem_euclid(7) * 86_400) as f64 + f64::from(h * 3600 + mi * 60 + s) + GPS_MINUS_UTC_S;
    (week as u32, sow)
}

/// Accumulates trajectory samples on the 200 Hz grid.
struct Builder {
    tangent: Tangent,
    t0: f64,
    k: u64,
    samples: Vec<TrajectorySample>,
}

impl Builder {
    fn time(&self) -> f64 {
        self.t0 + self.k as f64 * POS_DT_S
    }

    fn push(&mut self, p: Vector3<f64>, r: Matrix3<f64>) {
        let time_s = self.time();
        self.samples.push(TrajectorySample {
            time_s,
            p_imu_world_m: p,
            world_from_body: r,
            vel_world_mps: Vector3::zeros(),
        });
        self.k += 1;
    }

    fn last(&self) -> (Vector3<f64>, Matrix3<f64>) {
        self.samples.last().map_or_else(
            || (Vector3::zeros(), Matrix3::identity()),
            |s| (s.p_imu_world_m, s.world_from_body),
        )
    }

    fn steps(duration_s: f64) -> u64 {
        (duration_s / POS_DT_S).round().max(1.0) as u64
    }

    /// Stays at the last pose.
    fn dwell(&mut self, duration_s: f64) {
        let (p, r) = self.last();
        for _ in 0..Self::steps(duration_s) {
            self.push(p, r);
        }
    }

    /// Moves smoothly (smoothstep position, slerped attitude) from the last pose to (p, r).
    fn transit(&mut self, p: Vector3<f64>, r: Matrix3<f64>, duration_s: f64) {
        let (p0, r0) = self.last();
        let q0 = UnitQuaternion::from_matrix(&r0);
        let q1 = UnitQuaternion::from_matrix(&r);
        let n = Self::steps(duration_s);
        for j in 1..=n {
            let u = j as f64 / n as f64;
            let s = u * u * (3.0 - 2.0 * u);
            let q = q0.try_slerp(&q1, s, 1e-9).unwrap_or(q1);
            self.push(p0 + (p - p0) * s, q.to_rotation_matrix().into_inner());
        }
    }

    /// Follows the curve `f(τ)`, τ ∈ [0, duration], with the heading along the velocity, the
    /// given pitch, and roll `roll_gain · atan(v·ω/g)`.
    fn curve(
        &mut self,
        f: &dyn Fn(f64) -> Vector3<f64>,
        duration_s: f64,
        pitch_rad: f64,
        roll_gain: f64,
    ) {
        let n = Self::steps(duration_s);
        let h = 0.01;
        let heading = |tau: f64| {
            let v = (f(tau + h) - f(tau - h)) / (2.0 * h);
            (v.x.atan2(v.y), v)
        };
        for j in 0..n {
            let tau = j as f64 * POS_DT_S;
            let p = f(tau);
            let (psi, v) = heading(tau);
            let (psi2, _) = heading(tau + 0.05);
            let (psi1, _) = heading(tau - 0.05);
            let omega = super::frames::wrap_pi(psi2 - psi1) / 0.1;
            let roll = roll_gain * (v.norm() * omega / 9.80665).atan();
            let (lat, lon, _) = self.tangent.geodetic_from_enu(&p);
            let r =
                self.tangent.world_from_ned_at(lat, lon) * ned_from_body_rph(roll, pitch_rad, psi);
            self.push(p, r);
        }
    }

    fn finish(mut self) -> Vec<TrajectorySample> {
        let n = self.samples.len();
        for i in 0..n {
            let a = i.saturating_sub(1);
            let b = (i + 1).min(n - 1);
            if b > a {
                let dt = self.samples[b].time_s - self.samples[a].time_s;
                if dt > 0.0 && dt < 1.0 {
                    self.samples[i].vel_world_mps =
                        (self.samples[b].p_imu_world_m - self.samples[a].p_imu_world_m) / dt;
                }
            }
        }
        self.samples
    }
}

/// A camera orientation looking from `c` at `target`, rolled by `roll_rad` about the optical
/// axis: returns `world_from_cam` (camera x right, y down, z forward; "up" is world +Z, or +Y
/// when looking nearly vertically).
#[must_use]
pub fn look_at(c: &Vector3<f64>, target: &Vector3<f64>, roll_rad: f64) -> Matrix3<f64> {
    let z = (target - c).normalize();
    let up = if z.z.abs() > 0.99 {
        Vector3::y()
    } else {
        Vector3::z()
    };
    let x = z.cross(&up).normalize();
    let y = z.cross(&x);
    Matrix3::from_columns(&[x, y, z]) * super::frames::rot_z(roll_rad)
}

fn thin<T: Clone>(v: Vec<T>, max: Option<usize>) -> Vec<T> {
    match max {
        Some(m) if m < v.len() => {
            if m == 0 {
                return Vec::new();
            }
            (0..m).map(|k| v[k * v.len() / m].clone()).collect()
        }
        _ => v,
    }
}

/// Builds the scenario: trajectory, exposures and frames.
///
/// # Errors
/// [`SimError::Config`] when the cage does not fit the scenario (an ENU field without origin,
/// an empty cage) or the image size is zero.
pub fn build_scenario<L: LensModel>(config: ScenarioConfig<L>) -> Result<Scenario<L>, SimError> {
    if config.width_px == 0 || config.height_px == 0 {
        return Err(SimError::Config {
            field: "size".into(),
            message: "the image size must be positive".into(),
        });
    }
    if config.cage.targets.is_empty() {
        return Err(SimError::Config {
            field: "cage".into(),
            message: format!("cage {:?} has no targets", config.cage.name),
        });
    }
    match config.kind {
        ScenarioKind::Terrestrial => build_terrestrial(config),
        ScenarioKind::Airborne => build_airborne(config),
    }
}

fn cage_centre(cage: &Cage) -> Vector3<f64> {
    let mut lo = cage.targets[0].xyz_m;
    let mut hi = lo;
    for t in &cage.targets {
        lo = lo.inf(&t.xyz_m);
        hi = hi.sup(&t.xyz_m);
    }
    (lo + hi) / 2.0
}

fn build_terrestrial<L: LensModel>(config: ScenarioConfig<L>) -> Result<Scenario<L>, SimError> {
    // The cage stands at a parking lot near Richmond Hill; its local frame is turned 25° about
    // Z and shifted in the world (ENU) frame.
    let tangent = Tangent::new(43.8563f64.to_radians(), (-79.4220f64).to_radians(), 200.0);
    let (rot, trans) = match config.cage.frame {
        CageFrame::Local => (
            super::frames::rot_z(25f64.to_radians()),
            Vector3::new(40.0, 20.0, 0.0),
        ),
        CageFrame::Enu => (Matrix3::identity(), Vector3::zeros()),
    };
    let (week, t0) = gps_of_utc(2026, 2, 3, 10, 0, 0);
    let mut b = Builder {
        tangent,
        t0,
        k: 0,
        samples: Vec::new(),
    };
    // Static alignment, then three figure-of-eight loops, then to the cage.
    let loop_c = Vector3::new(0.0, 0.0, 0.0);
    let start = loop_c;
    let fig8 = move |tau: f64| {
        let w = std::f64::consts::TAU / 40.0;
        loop_c + Vector3::new(25.0 * (w * tau).sin(), 12.0 * (2.0 * w * tau).sin(), 0.0)
    };
    // First pose of the loops.
    {
        let v = fig8(0.01) - fig8(-0.01);
        let psi = v.x.atan2(v.y);
        let (lat, lon, _) = tangent.geodetic_from_enu(&start);
        let r = tangent.world_from_ned_at(lat, lon) * ned_from_body_rph(0.0, 0.0, psi);
        b.push(start, r);
    }
    b.dwell(60.0);
    b.curve(&fig8, 120.0, 0.0, -0.05);
    let centre_cage = cage_centre(&config.cage);
    let centre = rot * centre_cage + trans;
    let body_from_cam = config.mount.body_from_cam();
    let lever = config.mount.lever_arm_body_m;
    // Stations: 11 around the front of the cage at ~4 m, three exposures each with the
    // assembly turned about the optical axis.
    let mut exposures = Vec::new();
    let rolls = [0.0, 90.0, 180.0, 270.0];
    let n_stations = 11;
    let mut first = true;
    for st in 0..n_stations {
        let az = (-55.0 + 110.0 * st as f64 / (n_stations - 1) as f64).to_radians();
        let dist = 4.0 + 0.3 * ((st * 7 % 5) as f64 - 2.0) / 2.0;
        let height = [0.5, 1.2, 1.9][st % 3];
        let dir_cage = Vector3::new(az.sin(), -az.cos(), 0.0);
        let c_cage = Vector3::new(centre_cage.x, centre_cage.y, 0.0)
            + dir_cage * dist
            + Vector3::new(0.0, 0.0, height);
        let c = rot * c_cage + trans;
        for k in 0..3 {
            let roll = rolls[(3 * st + k) % 4];
            let mut aim = centre
                + rot * Vector3::new(0.15 * (k as f64 - 1.0), 0.0, 0.1 * ((st % 2) as f64 - 0.5));
            if config.hazards.border_cuts && (3 * st + k) % 2 == 1 {
                let side = if (3 * st + k) % 4 == 1 { 1.6 } else { -1.6 };
                aim += rot * Vector3::new(side, 0.0, 0.0);
            }
            let world_from_cam = look_at(&c, &aim, f64::to_radians(roll));
            let world_from_body = world_from_cam * body_from_cam.transpose();
            let p_imu = c - world_from_body * lever;
            b.transit(p_imu, world_from_body, if first { 20.0 } else { 6.0 });
            first = false;
            b.dwell(1.5);
            let sample = b.samples.len() - 1;
            b.dwell(1.5);
            exposures.push(Exposure {
                name: String::new(),
                time_s: b.samples[sample].time_s,
                sample,
                group: format!("station {}", st + 1),
                roll_about_axis_deg: roll,
            });
        }
    }
    b.dwell(10.0);
    let trajectory = b.finish();
    let mut exposures = thin(exposures, config.max_images);
    for (i, e) in exposures.iter_mut().enumerate() {
        e.name = format!("img_{:04}.png", i + 1);
        e.time_s = trajectory[e.sample].time_s;
    }
    Ok(Scenario {
        config,
        tangent,
        world_from_cage_rotation: rot,
        world_from_cage_translation_m: trans,
        trajectory,
        exposures,
        gps_week: week,
    })
}

fn build_airborne<L: LensModel>(config: ScenarioConfig<L>) -> Result<Scenario<L>, SimError> {
    let origin = match (config.cage.frame, config.cage.origin) {
        (CageFrame::Enu, Some(o)) => o,
        _ => {
            return Err(SimError::Config {
                field: "cage".into(),
                message:
                    "the airborne scenario needs a control field in an ENU frame with an origin"
                        .into(),
            })
        }
    };
    let tangent = Tangent::new(
        origin.lat_deg.to_radians(),
        origin.lon_deg.to_radians(),
        origin.h_m,
    );
    let (mut lo, mut hi) = (config.cage.targets[0].xyz_m, config.cage.targets[0].xyz_m);
    for t in &config.cage.targets {
        lo = lo.inf(&t.xyz_m);
        hi = hi.sup(&t.xyz_m);
    }
    let ground = (lo.z + hi.z) / 2.0;
    // Footprint and base: 60 % forward overlap.
    let fx = config
        .lens
        .project(&Vector3::new(1.0, 0.0, 1.0))
        .map(|q| q.x)
        .unwrap_or(0.0)
        - config
            .lens
            .project(&Vector3::new(0.0, 0.0, 1.0))
            .map(|q| q.x)
            .unwrap_or(0.0);
    let fx = if fx.is_finite() && fx > 1.0 {
        fx
    } else {
        f64::from(config.width_px)
    };
    let speed = 60.0;
    let mut exposures = Vec::new();
    let (week, t_day1) = gps_of_utc(2026, 2, 3, 15, 0, 0);
    let mut samples_all: Vec<TrajectorySample> = Vec::new();
    for (day, agl) in [(1u32, 500.0), (2u32, 800.0)] {
        let t0 = t_day1 + f64::from(day - 1) * 86_400.0;
        let mut b = Builder {
            tangent,
            t0,
            k: 0,
            samples: Vec::new(),
        };
        let z = ground + agl;
        // Along-track footprint: the image height (camera y points backwards).
        let base = 0.4 * agl * f64::from(config.height_px) / fx;
        let margin = 300.0;
        let cn = (lo.y + hi.y) / 2.0;
        let ce = (lo.x + hi.x) / 2.0;
        let half_n = (hi.y - lo.y) / 2.0;
        let half_e = (hi.x - lo.x) / 2.0;
        // Three east-west strips (alternating directions), then two north-south crossings.
        let strips: Vec<(Vector3<f64>, Vector3<f64>)> = vec![
            (
                Vector3::new(lo.x - margin, cn - 0.6 * half_n, z),
                Vector3::new(hi.x + margin, cn - 0.6 * half_n, z),
            ),
            (
                Vector3::new(hi.x + margin, cn, z),
                Vector3::new(lo.x - margin, cn, z),
            ),
            (
                Vector3::new(lo.x - margin, cn + 0.6 * half_n, z),
                Vector3::new(hi.x + margin, cn + 0.6 * half_n, z),
            ),
            (
                Vector3::new(ce + 0.5 * half_e, hi.y + margin, z),
                Vector3::new(ce + 0.5 * half_e, lo.y - margin, z),
            ),
            (
                Vector3::new(ce - 0.5 * half_e, lo.y - margin, z),
                Vector3::new(ce - 0.5 * half_e, hi.y + margin, z),
            ),
        ];
        for (si, (a, e)) in strips.iter().enumerate() {
            let d = (e - a).normalize();
            if si == 0 {
                // Approach: 60 s straight in.
                let a0 = a - d * speed * 60.0;
                let f = move |tau: f64| a0 + d * speed * tau;
                b.curve(&f, 60.0, 2f64.to_radians(), 1.0);
            } else {
                let (p0, _) = b.last();
                let s0 = b.samples.len();
                let d0 = {
                    let n = b.samples.len();
                    (b.samples[n - 1].p_imu_world_m - b.samples[n - 2].p_imu_world_m).normalize()
                };
                let (a, d) = (*a, d);
                let scale = (a - p0).norm().max(800.0) * 1.6;
                let herm = move |u: f64| {
                    let (u2, u3) = (u * u, u * u * u);
                    p0 * (2.0 * u3 - 3.0 * u2 + 1.0)
                        + d0 * scale * (u3 - 2.0 * u2 + u)
                        + a * (-2.0 * u3 + 3.0 * u2)
                        + d * scale * (u3 - u2)
                };
                let mut len = 0.0;
                for j in 0..400 {
                    len += (herm(f64::from(j + 1) / 400.0) - herm(f64::from(j) / 400.0)).norm();
                }
                let dur = len / speed;
                let f = move |tau: f64| herm((tau / dur).clamp(-0.01, 1.01));
                b.curve(&f, dur, 2f64.to_radians(), 1.0);
                let _ = s0;
            }
            let len = (e - a).norm();
            let dur = len / speed;
            let a = *a;
            let s_start = b.samples.len();
            let f = move |tau: f64| a + d * speed * tau;
            b.curve(&f, dur, 2f64.to_radians(), 1.0);
            // Exposures over the field (inside the margins), every `base` metres.
            let n_exp = ((len - 2.0 * margin + 0.5 * agl) / base).floor().max(1.0) as usize + 1;
            let first_dist = (len - (n_exp - 1) as f64 * base) / 2.0;
            for k in 0..n_exp {
                let dist = first_dist + k as f64 * base;
                let sample = s_start + (dist / speed / POS_DT_S).round() as usize;
                if sample < b.samples.len() {
                    exposures.push(Exposure {
                        name: String::new(),
                        time_s: 0.0,
                        sample: samples_all.len() + sample,
                        group: format!("day {day} strip {}", si + 1),
                        roll_about_axis_deg: 0.0,
                    });
                }
            }
        }
        // Leave the area.
        let n = b.samples.len();
        let d0 = (b.samples[n - 1].p_imu_world_m - b.samples[n - 2].p_imu_world_m).normalize();
        let (p0, _) = b.last();
        let f = move |tau: f64| p0 + d0 * speed * (tau + POS_DT_S);
        b.curve(&f, 30.0, 2f64.to_radians(), 1.0);
        samples_all.extend(b.finish());
    }
    let mut exposures = thin(exposures, config.max_images);
    for (i, e) in exposures.iter_mut().enumerate() {
        e.name = format!("img_{:04}.png", i + 1);
        e.time_s = samples_all[e.sample].time_s;
    }
    Ok(Scenario {
        config,
        tangent,
        world_from_cage_rotation: Matrix3::identity(),
        world_from_cage_translation_m: Vector3::zeros(),
        trajectory: samples_all,
        exposures,
        gps_week: week,
    })
}
