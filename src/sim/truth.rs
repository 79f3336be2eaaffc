//! Ground truth of a dataset (`truth.json`): per image the true pose and per visible target
//! and hazard its image, size, viewing angle, border cut and occlusion.

use nalgebra::{Matrix3, Point2, Vector3};
use serde::Serialize;

use super::frames::rph_from_ned_from_body;
use super::hazards::PrintRole;
use super::render::{Carrier, Print, PrintPattern};
use super::scenario::{utc_of_gps, CamPose, Scenario};
use crate::camera::LensModel;

/// A rigid transform `p_to = rotation · p_from + translation`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RigidTruth {
    /// Rotation, rows.
    pub rotation: [[f64; 3]; 3],
    /// Translation, metres.
    pub translation: [f64; 3],
}

impl RigidTruth {
    /// From a rotation and a translation.
    #[must_use]
    pub fn new(r: &Matrix3<f64>, t: &Vector3<f64>) -> RigidTruth {
        RigidTruth {
            rotation: [
                [r[(0, 0)], r[(0, 1)], r[(0, 2)]],
                [r[(1, 0)], r[(1, 1)], r[(1, 2)]],
                [r[(2, 0)], r[(2, 1)], r[(2, 2)]],
            ],
            translation: [t.x, t.y, t.z],
        }
    }
}

/// The true IMU body pose at an exposure.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BodyTruth {
    /// IMU position, world (ENU) frame, metres.
    pub p_imu_world_m: [f64; 3],
    /// Rotation body → world, rows.
    pub world_from_body: [[f64; 3]; 3],
    /// IMU latitude, degrees.
    pub lat_deg: f64,
    /// IMU longitude, degrees.
    pub lon_deg: f64,
    /// IMU ellipsoidal height, metres.
    pub h_m: f64,
    /// Roll, pitch, true heading in the NED frame at the vehicle, degrees.
    pub rph_deg: [f64; 3],
}

/// One visible target (or hazard print) in one image.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TargetTruth {
    /// Label (cage targets; `null` for hazards).
    pub id: Option<u32>,
    /// `coded`, `uncoded`, or the hazard kind.
    pub kind: String,
    /// Family name for coded rings.
    pub family: Option<String>,
    /// Projection of the 3D centre through the full lens model, px (OpenCV convention).
    pub x: f64,
    /// See `x`.
    pub y: f64,
    /// Projected centre-dot radius, px (mean over the dot's outline).
    pub radius_px: f64,
    /// Angle between the print's normal and the direction to the camera, degrees.
    pub viewing_angle_deg: f64,
    /// The pattern (ring or dot) is partly outside the image.
    pub cut_by_border: bool,
    /// Part of the pattern is hidden by a nearer print or occluder.
    pub occluded: bool,
    /// Fraction of 49 sample points of the pattern that are hidden.
    pub occluded_fraction: f64,
}

/// Image-level hazards.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ImageHazards {
    /// Low contrast rendering.
    pub low_contrast: bool,
    /// Motion blur length, px.
    pub motion_blur_px: f64,
}

/// Truth of one image.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ImageTruth {
    /// File name.
    pub name: String,
    /// Exposure time, GPS seconds of the week.
    pub time_s: f64,
    /// GPS week.
    pub gps_week: u32,
    /// UTC of the exposure as written to EXIF (`YYYY:MM:DD HH:MM:SS.mmm`).
    pub utc: String,
    /// Station (terrestrial) or day/strip (airborne).
    pub group: String,
    /// Rotation of the assembly about the optical axis, degrees.
    pub roll_about_axis_deg: f64,
    /// `p_cam = R · p_world + t`.
    pub cam_from_world: RigidTruth,
    /// Camera centre, world frame, metres.
    pub camera_centre_world_m: [f64; 3],
    /// The IMU pose.
    pub body: BodyTruth,
    /// Image-level hazards.
    pub hazards: ImageHazards,
    /// Cage targets in view.
    pub targets: Vec<TargetTruth>,
    /// Hazard prints in view (distractors, occluders).
    pub distractors: Vec<TargetTruth>,
}

/// The pattern radius (outer ring or dot) of a print, metres.
fn pattern_radius(p: &Print) -> f64 {
    match (p.pattern, p.carrier) {
        (PrintPattern::Target(t) | PrintPattern::RingNoDot(t), _) => {
            t.ring_radii().map_or(t.dot_radius, |(_, o)| o)
        }
        (_, Carrier::Disc(r)) => r,
        (_, Carrier::Rect(a, b)) => a.min(b),
    }
}

/// Whether the segment camera → `q` meets another print (not `skip`) before `q`.
fn hidden(q: &Vector3<f64>, c: &Vector3<f64>, prints: &[(Print, PrintRole)], skip: usize) -> bool {
    let d = q - c;
    prints.iter().enumerate().any(|(j, (p, _))| {
        if j == skip {
            return false;
        }
        let den = p.normal.dot(&d);
        if den.abs() < 1e-15 {
            return false;
        }
        let t = p.normal.dot(&(p.centre - c)) / den;
        if !(t > 1e-9 && t < 1.0 - 1e-9) {
            return false;
        }
        let rel = c + d * t - p.centre;
        let (u, v) = (p.x_axis.dot(&rel), p.y_axis.dot(&rel));
        match p.carrier {
            Carrier::Disc(r) => u * u + v * v <= r * r,
            Carrier::Rect(a, b) => u.abs() <= a && v.abs() <= b,
        }
    })
}

/// The truth of print `k` in the image with pose `pose`, or `None` when it is not in view.
fn print_truth<L: LensModel>(
    lens: &L,
    w: u32,
    h: u32,
    pose: &CamPose,
    prints: &[(Print, PrintRole)],
    k: usize,
) -> Option<TargetTruth> {
    let (p, role) = &prints[k];
    let to_cam = |q: &Vector3<f64>| pose.to_cam(q);
    let pc = to_cam(&p.centre);
    if pc.z <= 0.0 {
        return None;
    }
    let to_camera = (pose.centre_world_m - p.centre).normalize();
    let cosv = p.normal.dot(&to_camera);
    if cosv <= 0.0 {
        return None;
    }
    let q = lens.project(&pc).ok()?;
    let rp = pattern_radius(p);
    let outline = |r: f64, n: usize| -> Option<Vec<Point2<f64>>> {
        (0..n)
            .map(|i| {
                let a = std::f64::consts::TAU * i as f64 / n as f64;
                let x = p.centre + (p.x_axis * a.cos() + p.y_axis * a.sin()) * r;
                let xc = to_cam(&x);
                if xc.z <= 0.0 {
                    return None;
                }
                lens.project(&xc).ok()
            })
            .collect()
    };
    let ring = outline(rp, 32)?;
    let inside = |v: &Point2<f64>| {
        v.x >= -0.5 && v.y >= -0.5 && v.x <= f64::from(w) - 0.5 && v.y <= f64::from(h) - 0.5
    };
    let any_in = ring.iter().any(inside) || inside(&q);
    if !any_in {
        return None;
    }
    let cut = !ring.iter().all(inside);
    let dot_r = match p.pattern {
        PrintPattern::Target(t) | PrintPattern::RingNoDot(t) => t.dot_radius,
        _ => rp,
    };
    let dot = outline(dot_r, 16)?;
    let radius_px = dot.iter().map(|d| (d - q).norm()).sum::<f64>() / dot.len() as f64;
    // Occlusion: 49 points of the pattern disc.
    let mut n_hidden = 0;
    let mut n_all = 0;
    let mut samples = vec![p.centre];
    for ring_f in [0.35, 0.7, 1.0] {
        for i in 0..16 {
            let a = std::f64::consts::TAU * (f64::from(i) + 0.5 * ring_f) / 16.0;
            samples.push(p.centre + (p.x_axis * a.cos() + p.y_axis * a.sin()) * (rp * ring_f));
        }
    }
    for s in &samples {
        n_all += 1;
        if hidden(s, &pose.centre_world_m, prints, k) {
            n_hidden += 1;
        }
    }
    let occluded_fraction = f64::from(n_hidden) / f64::from(n_all);
    let (id, kind, family) = match (role, p.pattern) {
        (PrintRole::Target(l), PrintPattern::Target(t)) => match t.family {
            Some(f) => (Some(*l), "coded".to_string(), Some(f.name().to_string())),
            None => (Some(*l), "uncoded".to_string(), None),
        },
        (r, pat) => {
            let fam = match pat {
                PrintPattern::Target(t) | PrintPattern::RingNoDot(t) => {
                    t.family.map(|f| f.name().to_string())
                }
                _ => None,
            };
            let kind = serde_json::to_value(r)
                .ok()
                .and_then(|v| v.as_str().map(str::to_string))
                .unwrap_or_else(|| "distractor".into());
            (None, kind, fam)
        }
    };
    Some(TargetTruth {
        id,
        kind,
        family,
        x: q.x,
        y: q.y,
        radius_px,
        viewing_angle_deg: cosv.clamp(-1.0, 1.0).acos().to_degrees(),
        cut_by_border: cut,
        occluded: n_hidden > 0,
        occluded_fraction,
    })
}

/// The truth of exposure `i`; `None` when `i` is out of range.
#[must_use]
pub fn image_truth<L: LensModel>(
    s: &Scenario<L>,
    prints: &[(Print, PrintRole)],
    i: usize,
) -> Option<ImageTruth> {
    let e = s.exposures.get(i)?;
    let pose = s.camera_pose(i)?;
    let smp = s.trajectory.get(e.sample)?;
    let (lat, lon, h) = s.tangent.geodetic_from_enu(&smp.p_imu_world_m);
    let ned_from_body = s.tangent.world_from_ned_at(lat, lon).transpose() * smp.world_from_body;
    let (r, p, hd) = rph_from_ned_from_body(&ned_from_body);
    let (utc, ms) = utc_of_gps(s.gps_week, e.time_s);
    let c = &s.config;
    let mut targets = Vec::new();
    let mut distractors = Vec::new();
    for k in 0..prints.len() {
        if let Some(t) = print_truth(&c.lens, c.width_px, c.height_px, &pose, prints, k) {
            if t.id.is_some() {
                targets.push(t);
            } else {
                distractors.push(t);
            }
        }
    }
    let wb = RigidTruth::new(&smp.world_from_body, &smp.p_imu_world_m);
    Some(ImageTruth {
        name: e.name.clone(),
        time_s: e.time_s,
        gps_week: s.gps_week,
        utc: format!("{utc}.{ms:03}"),
        group: e.group.clone(),
        roll_about_axis_deg: e.roll_about_axis_deg,
        cam_from_world: RigidTruth::new(&pose.cam_from_world, &pose.translation()),
        camera_centre_world_m: [
            pose.centre_world_m.x,
            pose.centre_world_m.y,
            pose.centre_world_m.z,
        ],
        body: BodyTruth {
            p_imu_world_m: wb.translation,
            world_from_body: wb.rotation,
            lat_deg: lat.to_degrees(),
            lon_deg: lon.to_degrees(),
            h_m: h,
            rph_deg: [
                r.to_degrees(),
                p.to_degrees(),
                super::frames::wrap_pi(hd).to_degrees(),
            ],
        },
        hazards: ImageHazards {
            low_contrast: c.hazards.low_contrast,
            motion_blur_px: c.hazards.motion_blur_px,
        },
        targets,
        distractors,
    })
}
