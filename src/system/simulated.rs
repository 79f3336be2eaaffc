//! A simulated campaign straight from a simulator [`Scenario`]: the POS as the simulator
//! writes it (errors included), the image measurements from the true projections plus
//! Gaussian noise, and the surveyed points with survey noise. For tests, the Monte-Carlo
//! benchmark and `boresight demo`; the full chain through rendered images and files is what
//! `boresight demo` and `boresight calibrate` do.

use nalgebra::Vector3;

use super::{ImagePoint, PointRole, PosObservation, SurveyedPoint, SystemCamera, SystemImage};
use crate::cage::Role;
use crate::camera::{Camera, LensModel};
use crate::geom::{BoresightAngles, Geodetic, LocalTangentFrame};
use crate::georef::PoseSigma;
use crate::sim::dataset::{dataset_truth, pos_records};
use crate::sim::hazards::scenario_prints;
use crate::sim::rng::Rng;
use crate::sim::Scenario;

/// Options of [`simulated_campaign`].
#[derive(Debug, Clone)]
pub struct CampaignOptions {
    /// σ of the simulated image measurements, px.
    pub pixel_sigma_px: f64,
    /// Smallest projected dot radius measured, px.
    pub min_radius_px: f64,
    /// Largest viewing angle measured, degrees.
    pub max_viewing_angle_deg: f64,
    /// Add Gaussian noise of `pixel_sigma_px` to the measurements (false: exact projections,
    /// still weighted with `pixel_sigma_px`).
    pub pixel_noise: bool,
    /// Seed of the measurement and survey noise.
    pub seed: u64,
    /// Add survey noise (the cage's σ) to the surveyed coordinates.
    pub survey_noise: bool,
    /// Labels used as control (the others checkpoints); `None`: the cage's roles (targets
    /// without a role are control).
    pub control: Option<Vec<u64>>,
}

impl Default for CampaignOptions {
    fn default() -> Self {
        Self {
            pixel_sigma_px: 0.05,
            min_radius_px: 3.0,
            max_viewing_angle_deg: 70.0,
            pixel_noise: true,
            seed: 1,
            survey_noise: true,
            control: None,
        }
    }
}

/// A campaign ready for [`super::integrated`] / [`super::two_step`], with its truth.
#[derive(Debug, Clone)]
pub struct Campaign {
    /// The mapping frame (ENU at the simulator's origin).
    pub frame: LocalTangentFrame,
    /// One camera with the nominal initial values: the true lens (replace it to start
    /// elsewhere), Θ = 0, the true lever arm rounded to 5 cm, everything free.
    pub camera: SystemCamera,
    /// Images with POS and measurements.
    pub images: Vec<SystemImage>,
    /// Surveyed points (survey noise added when asked).
    pub points: Vec<SurveyedPoint>,
    /// True boresight angles, rad.
    pub true_boresight_rad: [f64; 3],
    /// True lever arm, m.
    pub true_lever_arm_m: Vector3<f64>,
    /// True camera.
    pub true_camera: Camera,
    /// The POS correlation time of the simulator, s.
    pub pos_correlation_time_s: f64,
    /// True positions of the surveyed points, map frame, m.
    pub true_points: Vec<(u64, Vector3<f64>)>,
}

/// Builds a [`Campaign`] from a scenario (no rendering).
#[must_use]
pub fn simulated_campaign<L>(s: &Scenario<L>, o: &CampaignOptions) -> Campaign
where
    L: LensModel + Clone + serde::Serialize + Into<crate::camera::AnyLens>,
{
    let c = &s.config;
    let frame = LocalTangentFrame::new(Geodetic::new(
        s.tangent.lat_rad,
        s.tangent.lon_rad,
        s.tangent.h_m,
    ));
    let (sbet, smr) = pos_records(s);
    let prints = scenario_prints(s);
    let truth = dataset_truth(s, &prints);
    let mut rng = Rng::new(o.seed, 0x5157_e3a1);
    let sigma_at = |t: f64| {
        let k = smr
            .partition_point(|r| r.time_s <= t + 1e-9)
            .saturating_sub(1);
        smr[k.min(smr.len() - 1)].sigma
    };
    let mut images = Vec::with_capacity(s.exposures.len());
    for (i, e) in s.exposures.iter().enumerate() {
        let r = &sbet[e.sample];
        let rate = |k: usize| -> Vector3<f64> {
            let a = &sbet[k.saturating_sub(1)];
            let b = &sbet[(k + 1).min(sbet.len() - 1)];
            let dt = b.time_s - a.time_s;
            if dt <= 0.0 {
                return Vector3::zeros();
            }
            Vector3::new(
                crate::geom::wrap_pi(b.roll_rad - a.roll_rad) / dt,
                (b.pitch_rad - a.pitch_rad) / dt,
                crate::geom::wrap_pi(b.true_heading_rad() - a.true_heading_rad()) / dt,
            )
        };
        let sg = sigma_at(e.time_s);
        let pos = PosObservation {
            time_s: e.time_s,
            geodetic: Geodetic::new(r.lat_rad, r.lon_rad, r.height_m),
            roll_rad: r.roll_rad,
            pitch_rad: r.pitch_rad,
            heading_rad: r.true_heading_rad(),
            sigma: PoseSigma {
                north_m: sg.north_m,
                east_m: sg.east_m,
                down_m: sg.down_m,
                roll_rad: sg.roll_rad,
                pitch_rad: sg.pitch_rad,
                heading_rad: sg.heading_rad,
            },
            velocity_enu_m_s: r.velocity_enu_m_s(),
            attitude_rate_rad_s: rate(e.sample),
            strip: Some(e.group.clone()),
        };
        let mut points = Vec::new();
        let pose = s.camera_pose(i);
        // Only targets really in view: in front of the camera and inside the lens's valid
        // (monotonic) region — a strongly distorting model folds far points back into the
        // image, and the simulator's truth lists such phantoms.
        let in_view = |label: u32| -> bool {
            let (Some(pose), Some(t)) = (pose, c.cage.target(label)) else {
                return false;
            };
            let p = pose.to_cam(&s.world_from_cage(&t.xyz_m));
            if p.z <= 0.0 {
                return false;
            }
            // A folded projection does not unproject back onto its own ray.
            let Ok(q) = c.lens.project(&p) else {
                return false;
            };
            c.lens.unproject(&q).is_ok_and(|n| {
                (n.x - p.x / p.z).abs() + (n.y - p.y / p.z).abs() < 1e-6 * (1.0 + p.x.abs() / p.z)
            })
        };
        if let Some(t) = truth.images.get(i) {
            for tt in &t.targets {
                let Some(id) = tt.id else { continue };
                if !in_view(id) {
                    continue;
                }
                if tt.cut_by_border
                    || tt.occluded
                    || tt.radius_px < o.min_radius_px
                    || tt.viewing_angle_deg > o.max_viewing_angle_deg
                {
                    continue;
                }
                let (nx, ny) = if o.pixel_noise {
                    (rng.normal(), rng.normal())
                } else {
                    (0.0, 0.0)
                };
                points.push(ImagePoint {
                    label: u64::from(id),
                    x_px: tt.x + o.pixel_sigma_px * nx,
                    y_px: tt.y + o.pixel_sigma_px * ny,
                    sigma_px: o.pixel_sigma_px,
                });
            }
        }
        images.push(SystemImage {
            name: e.name.clone(),
            camera: 0,
            pos,
            points,
        });
    }
    let mut points = Vec::new();
    let mut true_points = Vec::new();
    for t in &c.cage.targets {
        let x = s.world_from_cage(&t.xyz_m);
        // Survey σ are given in the cage frame; rotate their variances to the map frame
        // approximately by taking the largest (the cages are axis-aligned or horizontal).
        let sig = t.sigma_m.max();
        let noisy = if o.survey_noise {
            x + Vector3::new(rng.normal(), rng.normal(), rng.normal()) * sig
        } else {
            x
        };
        let label = u64::from(t.label);
        let control = match &o.control {
            Some(list) => list.contains(&label),
            None => t.role != Some(Role::Check),
        };
        points.push(SurveyedPoint {
            label,
            position_map_m: noisy,
            role: if control {
                PointRole::Control { sigma_m: [sig; 3] }
            } else {
                PointRole::Check
            },
        });
        true_points.push((label, x));
    }
    let m = &c.mount;
    let lever0 = m.lever_arm_body_m.map(|v| (v / 0.05).round() * 0.05);
    let true_camera = Camera {
        lens: c.lens.clone().into(),
        width_px: c.width_px,
        height_px: c.height_px,
    };
    Campaign {
        frame,
        camera: SystemCamera {
            id: "cam0".into(),
            initial: true_camera.clone(),
            fixed_params: Vec::new(),
            mount: m.nominal_mount,
            boresight: BoresightAngles::ZERO,
            lever_arm_body_m: lever0,
            free_boresight: [true; 3],
            free_lever_arm: [true; 3],
            boresight_prior_sigma_rad: None,
            lever_arm_prior_sigma_m: None,
        },
        images,
        points,
        true_boresight_rad: m.boresight_rad,
        true_lever_arm_m: m.lever_arm_body_m,
        true_camera,
        pos_correlation_time_s: c.noise.correlation_time_s,
        true_points,
    }
}
