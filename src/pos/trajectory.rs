//! The in-memory trajectory of the IMU body and its interpolation at exposure times.
//!
//! - **Position**: cubic Hermite interpolation of the ECEF position between the two bracketing
//!   samples, with their velocities as end tangents (velocities are rotated from ENU at each
//!   sample into ECEF first). A cubic is preserved by the rigid ECEF frame, so a trajectory
//!   that is cubic in time in any Cartesian frame is reproduced exactly; for smooth motion the
//!   error is at most `max|p⁗|·Δt⁴/384`. Nothing is interpolated on raw latitude/longitude.
//! - **Velocity**: the derivative of the same Hermite cubic, rotated to ENU at the
//!   interpolated position.
//! - **Attitude**: `C_ecef_from_body = C_ecef_from_ned(sample) · C_ned_from_body(roll, pitch,
//!   heading)` at both samples, spherical linear interpolation of its quaternion (shortest
//!   arc, so headings on both sides of north (0 / 2π) interpolate through north), and back to
//!   roll, pitch, heading in the NED frame at the interpolated position. The change of the
//!   local level frame between the samples is thus taken into account exactly.
//! - **σ**: linear interpolation of the [`SigmaTrack`] if one is attached.
//!
//! Samples without velocity get one from the derivative of the quadratic through the sample
//! and its neighbours (second-order accurate on any time spacing).

use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};
use std::path::Path;

use super::events::ExposureEvent;
use super::sbet::SbetRecord;
use super::smrmsg::{PosSigma, SigmaTrack};
use super::PosError;
use crate::geom::{
    ecef_from_enu_rotation, ecef_from_geodetic, ecef_from_ned_rotation, enu_from_ned_same_point,
    geodetic_from_ecef, ned_from_body_rph, quaternion_from_rotation, rotation_from_quaternion,
    rph_from_ned_from_body, wrap_two_pi, Geodetic, LocalTangentFrame,
};

/// One trajectory sample of the IMU body.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TrajectorySample {
    /// Time, s (GPS seconds of week, or the trajectory's continuous base).
    pub time_s: f64,
    /// WGS84 position of the IMU reference point.
    pub geodetic: Geodetic,
    /// Velocity east, north, up at the vehicle, m/s; `None` to estimate it from the positions.
    pub velocity_enu_m_s: Option<Vector3<f64>>,
    /// Roll, rad.
    pub roll_rad: f64,
    /// Pitch, rad.
    pub pitch_rad: f64,
    /// True heading, rad.
    pub heading_rad: f64,
}

/// The interpolated position, velocity, attitude and σ of the IMU body at one time.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PosSample {
    /// The time asked for, s.
    pub time_s: f64,
    /// WGS84 position of the IMU reference point.
    pub geodetic: Geodetic,
    /// Velocity east, north, up in the local level frame at `geodetic`, m/s.
    pub velocity_enu_m_s: Vector3<f64>,
    /// Roll, rad, in (−π, π].
    pub roll_rad: f64,
    /// Pitch, rad, in [−π/2, π/2].
    pub pitch_rad: f64,
    /// True heading, rad, in [0, 2π).
    pub heading_rad: f64,
    /// σ at that time, when the trajectory has a [`SigmaTrack`].
    pub sigma: Option<PosSigma>,
}

impl PosSample {
    /// `C_ned_from_body = Rz(heading)·Ry(pitch)·Rx(roll)`, NED at `geodetic`.
    #[must_use]
    pub fn ned_from_body(&self) -> Matrix3<f64> {
        ned_from_body_rph(self.roll_rad, self.pitch_rad, self.heading_rad)
    }

    /// `map_from_body` in the project frame `frame` (ENU at its origin), exactly:
    /// `frame.enu_from_ned_at(geodetic) · ned_from_body` ([`LocalTangentFrame::map_from_body`]).
    #[must_use]
    pub fn map_from_body(&self, frame: &LocalTangentFrame) -> Matrix3<f64> {
        frame.map_from_body(
            &self.geodetic,
            self.roll_rad,
            self.pitch_rad,
            self.heading_rad,
        )
    }

    /// Position of the IMU reference point in the project frame `frame` (ENU at its
    /// origin), m.
    #[must_use]
    pub fn position_map_m(&self, frame: &LocalTangentFrame) -> Vector3<f64> {
        frame.enu_from_geodetic(&self.geodetic)
    }

    /// Velocity in the project frame `frame` (rotated exactly from the ENU frame at the
    /// vehicle), m/s.
    #[must_use]
    pub fn velocity_map_m_s(&self, frame: &LocalTangentFrame) -> Vector3<f64> {
        frame.enu_from_ned_at(&self.geodetic) * enu_from_ned_same_point() * self.velocity_enu_m_s
    }
}

/// A time-ordered trajectory ready for interpolation. Built only through [`Trajectory::new`]
/// (or [`Trajectory::from_sbet`]), which checks the invariants (≥ 2 samples, strictly
/// increasing finite times, finite values).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Trajectory {
    source_name: String,
    samples: Vec<TrajectorySample>,
    velocities_enu_m_s: Vec<Vector3<f64>>,
    sigma: Option<SigmaTrack>,
}

fn finite_check(s: &TrajectorySample, i: usize, name: &str) -> Result<(), PosError> {
    let mut vals = vec![
        ("time_s", s.time_s),
        ("lat_rad", s.geodetic.lat_rad),
        ("lon_rad", s.geodetic.lon_rad),
        ("h_m", s.geodetic.h_m),
        ("roll_rad", s.roll_rad),
        ("pitch_rad", s.pitch_rad),
        ("heading_rad", s.heading_rad),
    ];
    if let Some(v) = s.velocity_enu_m_s {
        vals.extend([
            ("vel_east_m_s", v.x),
            ("vel_north_m_s", v.y),
            ("vel_up_m_s", v.z),
        ]);
    }
    if s.geodetic.lat_rad.abs() > std::f64::consts::FRAC_PI_2 + 1e-12 {
        return Err(PosError::BadValue {
            source_name: name.to_string(),
            record: i,
            field: "lat_rad",
            value: s.geodetic.lat_rad,
            expected: "[-π/2, π/2]",
        });
    }
    for (field, value) in vals {
        if !value.is_finite() {
            return Err(PosError::NonFinite {
                path: Path::new(name).to_path_buf(),
                format: "trajectory",
                record: i as u64,
                byte_offset: 0,
                field,
                value,
            });
        }
    }
    Ok(())
}

/// Derivative at `t` of the quadratic through `(ts[k], ps[k])`; positions relative to any
/// common point.
fn quadratic_derivative(ts: [f64; 3], ps: [Vector3<f64>; 3], t: f64) -> Vector3<f64> {
    let [t0, t1, t2] = ts;
    let l0 = ((t - t1) + (t - t2)) / ((t0 - t1) * (t0 - t2));
    let l1 = ((t - t0) + (t - t2)) / ((t1 - t0) * (t1 - t2));
    let l2 = ((t - t0) + (t - t1)) / ((t2 - t0) * (t2 - t1));
    ps[0] * l0 + ps[1] * l1 + ps[2] * l2
}

impl Trajectory {
    /// A trajectory from samples with strictly increasing times; `source_name` (usually the
    /// file) names it in errors. Missing velocities are estimated from the positions.
    ///
    /// # Errors
    /// [`PosError::TooFewSamples`] for fewer than two samples; [`PosError::NotIncreasing`] when
    /// a time is not after the previous one; [`PosError::NonFinite`] for a NaN or infinite
    /// value (naming the sample and field); [`PosError::BadValue`] for a latitude beyond ±π/2.
    pub fn new(samples: Vec<TrajectorySample>, source_name: &str) -> Result<Self, PosError> {
        if samples.len() < 2 {
            return Err(PosError::TooFewSamples {
                source_name: source_name.to_string(),
                count: samples.len(),
            });
        }
        for (i, s) in samples.iter().enumerate() {
            finite_check(s, i, source_name)?;
            if i > 0 && s.time_s <= samples[i - 1].time_s {
                return Err(PosError::NotIncreasing {
                    source_name: source_name.to_string(),
                    record: i,
                    time_s: s.time_s,
                    previous_s: samples[i - 1].time_s,
                });
            }
        }
        let n = samples.len();
        let mut velocities = Vec::with_capacity(n);
        for (i, s) in samples.iter().enumerate() {
            if let Some(v) = s.velocity_enu_m_s {
                velocities.push(v);
                continue;
            }
            let p_i = ecef_from_geodetic(&s.geodetic);
            let v_ecef = if n == 2 {
                let (a, b) = (&samples[0], &samples[1]);
                (ecef_from_geodetic(&b.geodetic) - ecef_from_geodetic(&a.geodetic))
                    / (b.time_s - a.time_s)
            } else {
                let k = i.clamp(1, n - 2) - 1;
                let idx = [k, k + 1, k + 2];
                let ts = idx.map(|j| samples[j].time_s);
                let ps = idx.map(|j| ecef_from_geodetic(&samples[j].geodetic) - p_i);
                quadratic_derivative(ts, ps, s.time_s)
            };
            let enu_from_ecef =
                ecef_from_enu_rotation(s.geodetic.lat_rad, s.geodetic.lon_rad).transpose();
            velocities.push(enu_from_ecef * v_ecef);
        }
        Ok(Self {
            source_name: source_name.to_string(),
            samples,
            velocities_enu_m_s: velocities,
            sigma: None,
        })
    }

    /// A trajectory from SBET records, with the true heading `platform_heading − wander_angle`
    /// and the SBET velocities.
    ///
    /// # Errors
    /// As [`Trajectory::new`].
    pub fn from_sbet(records: &[SbetRecord], source_name: &str) -> Result<Self, PosError> {
        let samples = records
            .iter()
            .map(|r| TrajectorySample {
                time_s: r.time_s,
                geodetic: Geodetic::new(r.lat_rad, r.lon_rad, r.height_m),
                velocity_enu_m_s: Some(r.velocity_enu_m_s()),
                roll_rad: r.roll_rad,
                pitch_rad: r.pitch_rad,
                heading_rad: r.true_heading_rad(),
            })
            .collect();
        Self::new(samples, source_name)
    }

    /// This trajectory with σ taken from `sigma` at each interpolation.
    #[must_use]
    pub fn with_sigma(mut self, sigma: SigmaTrack) -> Self {
        self.sigma = Some(sigma);
        self
    }

    /// The samples as given.
    #[must_use]
    pub fn samples(&self) -> &[TrajectorySample] {
        &self.samples
    }

    /// The velocity of each sample (given or estimated), ENU, m/s.
    #[must_use]
    pub fn velocities_enu_m_s(&self) -> &[Vector3<f64>] {
        &self.velocities_enu_m_s
    }

    /// The attached σ track, if any.
    #[must_use]
    pub fn sigma(&self) -> Option<&SigmaTrack> {
        self.sigma.as_ref()
    }

    /// First and last sample time, s.
    #[must_use]
    pub fn time_span_s(&self) -> (f64, f64) {
        // `new` guarantees at least two samples.
        let first = self.samples.first().map_or(f64::NAN, |s| s.time_s);
        let last = self.samples.last().map_or(f64::NAN, |s| s.time_s);
        (first, last)
    }

    /// Position, velocity, attitude and σ at `time_s`, interpolated as described in the module
    /// documentation. `image` names the request in errors.
    ///
    /// # Errors
    /// [`PosError::OutOfRange`] naming `image` when `time_s` lies outside the trajectory (or,
    /// with a σ track, too far outside it: see [`SigmaTrack::sigma_at`]);
    /// [`PosError::AmbiguousAttitude`] when the bracketing attitudes differ by ≈180°.
    pub fn sample_at(&self, time_s: f64, image: &str) -> Result<PosSample, PosError> {
        let (start_s, end_s) = self.time_span_s();
        if !(time_s >= start_s && time_s <= end_s) {
            return Err(PosError::OutOfRange {
                image: image.to_string(),
                what: "trajectory",
                time_s,
                start_s,
                end_s,
            });
        }
        let n = self.samples.len();
        let k = self
            .samples
            .partition_point(|s| s.time_s <= time_s)
            .clamp(1, n - 1)
            - 1;
        let (a, b) = (&self.samples[k], &self.samples[k + 1]);
        let h = b.time_s - a.time_s;
        let s = (time_s - a.time_s) / h;

        // Position and velocity: Hermite cubic in ECEF, relative to sample a.
        let pa = ecef_from_geodetic(&a.geodetic);
        let dp = ecef_from_geodetic(&b.geodetic) - pa;
        let va = ecef_from_enu_rotation(a.geodetic.lat_rad, a.geodetic.lon_rad)
            * self.velocities_enu_m_s[k];
        let vb = ecef_from_enu_rotation(b.geodetic.lat_rad, b.geodetic.lon_rad)
            * self.velocities_enu_m_s[k + 1];
        let (s2, s3) = (s * s, s * s * s);
        let h10 = s3 - 2.0 * s2 + s;
        let h01 = -2.0 * s3 + 3.0 * s2;
        let h11 = s3 - s2;
        let p = pa + (va * (h10 * h) + dp * h01 + vb * (h11 * h));
        let d10 = 3.0 * s2 - 4.0 * s + 1.0;
        let d01 = 6.0 * s - 6.0 * s2;
        let d11 = 3.0 * s2 - 2.0 * s;
        let v_ecef = va * d10 + dp * (d01 / h) + vb * d11;
        let geodetic = geodetic_from_ecef(&p);
        let velocity_enu_m_s =
            ecef_from_enu_rotation(geodetic.lat_rad, geodetic.lon_rad).transpose() * v_ecef;

        // Attitude: slerp of ecef_from_body.
        let qa = quaternion_from_rotation(
            &(ecef_from_ned_rotation(a.geodetic.lat_rad, a.geodetic.lon_rad)
                * ned_from_body_rph(a.roll_rad, a.pitch_rad, a.heading_rad)),
        );
        let qb = quaternion_from_rotation(
            &(ecef_from_ned_rotation(b.geodetic.lat_rad, b.geodetic.lon_rad)
                * ned_from_body_rph(b.roll_rad, b.pitch_rad, b.heading_rad)),
        );
        let q = slerp(&qa, &qb, s).ok_or_else(|| PosError::AmbiguousAttitude {
            image: image.to_string(),
            t0_s: a.time_s,
            t1_s: b.time_s,
        })?;
        let ned_from_body = ecef_from_ned_rotation(geodetic.lat_rad, geodetic.lon_rad).transpose()
            * rotation_from_quaternion(&q);
        let (roll_rad, pitch_rad, heading_rad) = rph_from_ned_from_body(&ned_from_body);

        let sigma = match &self.sigma {
            Some(track) => Some(track.sigma_at(time_s, image)?),
            None => None,
        };
        Ok(PosSample {
            time_s,
            geodetic,
            velocity_enu_m_s,
            roll_rad,
            pitch_rad,
            heading_rad: wrap_two_pi(heading_rad),
            sigma,
        })
    }

    /// [`Trajectory::sample_at`] for each event, in order.
    ///
    /// # Errors
    /// The first error of [`Trajectory::sample_at`], naming that event's image.
    pub fn sample_events(&self, events: &[ExposureEvent]) -> Result<Vec<PosSample>, PosError> {
        events
            .iter()
            .map(|e| self.sample_at(e.time_s, &e.image))
            .collect()
    }

    /// The name of the data source used in errors.
    #[must_use]
    pub fn source_name(&self) -> &str {
        &self.source_name
    }
}

/// Spherical linear interpolation from `a` (w = 0) to `b` (w = 1) along the shorter arc
/// (the sign of `b` is chosen so that `a·b ≥ 0`). Nearly equal rotations are interpolated
/// linearly and renormalised. `None` when the rotations differ by ≈180° (the arc is then
/// undefined).
#[must_use]
pub fn slerp(
    a: &UnitQuaternion<f64>,
    b: &UnitQuaternion<f64>,
    w: f64,
) -> Option<UnitQuaternion<f64>> {
    let qa = a.coords;
    let mut qb = b.coords;
    let mut dot = qa.dot(&qb);
    if dot < 0.0 {
        qb = -qb;
        dot = -dot;
    }
    if dot < 1e-9 {
        return None;
    }
    let c = if dot > 1.0 - 1e-12 {
        qa + (qb - qa) * w
    } else {
        let theta = dot.min(1.0).acos();
        let st = theta.sin();
        qa * (((1.0 - w) * theta).sin() / st) + qb * ((w * theta).sin() / st)
    };
    Some(UnitQuaternion::from_quaternion(Quaternion::from(c)))
}
