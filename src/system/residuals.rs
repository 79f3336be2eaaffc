//! Residuals of the integrated system bundle: the reprojection of a point through the IMU
//! pose, the boresight and the lever arm, and the POS observation of the IMU pose with its
//! time-correlated error model.
//!
//! # The IMU pose block
//! One block of 6 per exposure epoch: `[roll, pitch, heading]` (rad; body x forward, y right,
//! z down, in the NED frame at the vehicle, `ned_from_body = Rz(h)·Ry(p)·Rx(r)`) and the IMU
//! position `[E, N, U]` in the map frame (ENU at the project origin, m).
//!
//! # The chain
//! ```text
//! map_from_body = A · Rz(h)·Ry(p)·Rx(r)        A = enu_from_ned_at(vehicle), exact, constant
//! body_from_cam = R_c^b(Θ) · M                  seed Eq. (1), M the nominal mount
//! map_from_cam  = map_from_body · body_from_cam
//! C             = P_imu + map_from_body · a     a = lever arm, body axes
//! p_cam         = map_from_camᵀ · (X − C)       camera frame x right, y down, z forward
//! ```
//! `A` is evaluated once, at the POS-observed vehicle position: the adjustment moves the IMU
//! by centimetres, which turns the vehicle's NED frame by less than 1e-8 rad.

use nalgebra::{Matrix3, Vector3};

use crate::adjust::{Jacobians, Residual};
use crate::calib::residual::{project_residual, project_residual_intrinsics};
use crate::camera::{AnyLens, LensModel};
use crate::geom::BoresightAngles;
use crate::geom::{boresight_rcb, boresight_rcb_jacobian, rot_x, rot_y, rot_z, skew, wrap_pi};

/// `map_from_body` and its derivatives with respect to roll, pitch, heading.
fn attitude(a: &Matrix3<f64>, rph: [f64; 3]) -> (Matrix3<f64>, [Matrix3<f64>; 3]) {
    let (rx, ry, rz) = (rot_x(rph[0]), rot_y(rph[1]), rot_z(rph[2]));
    // d/dt rot_u(t) = rot_u(t) · [e_u]×.
    let ex = skew(&Vector3::x());
    let ey = skew(&Vector3::y());
    let ez = skew(&Vector3::z());
    let r = a * rz * ry * rx;
    let d = [
        a * rz * ry * rx * ex,
        a * rz * ry * ey * rx,
        a * rz * ez * ry * rx,
    ];
    (r, d)
}

/// Reprojection through the IMU pose: `e = project(p_cam) − q_obs`, px (OpenCV pixel
/// convention). Blocks: intrinsics (the lens's parameters), IMU pose (6), boresight angles Θ
/// (3, rad), lever arm (3, m, body axes), and the object point (3, map frame) unless fixed.
#[derive(Debug, Clone)]
pub struct SystemReprojection {
    pub(crate) lens: AnyLens,
    pub(crate) observed_px: [f64; 2],
    pub(crate) enu_from_ned: Matrix3<f64>,
    pub(crate) mount: Matrix3<f64>,
    pub(crate) fixed_point: Option<Vector3<f64>>,
}

impl SystemReprojection {
    /// The camera-frame point and the parts of the chain.
    fn chain(&self, params: &[&[f64]]) -> Option<Chain> {
        let imu = params[1];
        let b = params[2];
        let l = params[3];
        let x = match self.fixed_point {
            Some(p) => p,
            None => {
                let p = params.get(4)?;
                Vector3::new(p[0], p[1], p[2])
            }
        };
        let (r_mb, d_mb) = attitude(&self.enu_from_ned, [imu[0], imu[1], imu[2]]);
        let theta = BoresightAngles::new(b[0], b[1], b[2]);
        let r_bc = boresight_rcb(&theta) * self.mount;
        let r_mc = r_mb * r_bc;
        let lever = Vector3::new(l[0], l[1], l[2]);
        let c = Vector3::new(imu[3], imu[4], imu[5]) + r_mb * lever;
        let d = x - c;
        Some(Chain {
            r_mb,
            d_mb,
            theta,
            r_bc,
            r_mc,
            lever,
            d,
            p_cam: r_mc.transpose() * d,
        })
    }
}

struct Chain {
    r_mb: Matrix3<f64>,
    d_mb: [Matrix3<f64>; 3],
    theta: BoresightAngles,
    r_bc: Matrix3<f64>,
    r_mc: Matrix3<f64>,
    lever: Vector3<f64>,
    d: Vector3<f64>,
    p_cam: Vector3<f64>,
}

fn put_cols(b: &mut [f64], n: usize, col: usize, v: &nalgebra::Vector2<f64>) {
    b[col] = v[0];
    b[n + col] = v[1];
}

impl Residual for SystemReprojection {
    fn num_residuals(&self) -> usize {
        2
    }

    fn block_sizes(&self) -> Vec<usize> {
        let n = self.lens.param_specs().len();
        if self.fixed_point.is_some() {
            vec![n, 6, 3, 3]
        } else {
            vec![n, 6, 3, 3, 3]
        }
    }

    fn evaluate(
        &self,
        params: &[&[f64]],
        residuals: &mut [f64],
        jacobians: Option<&mut Jacobians<'_>>,
    ) -> bool {
        let mut lens = self.lens.clone();
        if lens.set_params(params[0]).is_err() {
            return false;
        }
        let Some(ch) = self.chain(params) else {
            return false;
        };
        let Some(jac) = jacobians else {
            return project_residual(&lens, &ch.p_cam, self.observed_px, residuals);
        };
        let Some(g) =
            project_residual_intrinsics(&lens, &ch.p_cam, self.observed_px, residuals, jac)
        else {
            return false;
        };
        let r_cm = ch.r_mc.transpose();
        if let Some(b) = jac.block_mut(1) {
            for k in 0..3 {
                let d_mc = ch.d_mb[k] * ch.r_bc;
                let dp = d_mc.transpose() * ch.d - r_cm * (ch.d_mb[k] * ch.lever);
                put_cols(b, 6, k, &(g * dp));
            }
            let dpos = -(g * r_cm);
            for k in 0..3 {
                put_cols(b, 6, 3 + k, &dpos.column(k).into_owned());
            }
        }
        if let Some(b) = jac.block_mut(2) {
            for (k, d) in boresight_rcb_jacobian(&ch.theta).iter().enumerate() {
                let d_mc = ch.r_mb * d * self.mount;
                put_cols(b, 3, k, &(g * (d_mc.transpose() * ch.d)));
            }
        }
        if let Some(b) = jac.block_mut(3) {
            let dl = -(g * ch.r_bc.transpose());
            for k in 0..3 {
                put_cols(b, 3, k, &dl.column(k).into_owned());
            }
        }
        if self.fixed_point.is_none() {
            if let Some(b) = jac.block_mut(4) {
                let dx = g * r_cm;
                for k in 0..3 {
                    put_cols(b, 3, k, &dx.column(k).into_owned());
                }
            }
        }
        true
    }
}

/// The POS observation of one epoch, as the residual needs it.
#[derive(Debug, Clone)]
pub(crate) struct EpochObs {
    /// Observed roll, pitch, heading (rad) and IMU position E, N, U (map, m).
    pub obs: [f64; 6],
    /// `enu_from_ned_at(vehicle)`.
    pub enu_from_ned: Matrix3<f64>,
    /// Velocity in the NED frame at the vehicle, m/s.
    pub vel_ned: Vector3<f64>,
    /// d(roll, pitch, heading)/dt, rad/s.
    pub att_rate: Vector3<f64>,
}

impl EpochObs {
    /// The POS error `e = x − obs(t + dt) − offset` in (roll, pitch, heading, N, E, D) and its
    /// derivatives with respect to the pose (6×6, row-major), the offset (6×3, map ENU) and
    /// the latency (6).
    fn error(&self, x: &[f64], offset: Option<&[f64]>, dt: f64) -> ([f64; 6], Matrix3<f64>) {
        let a_t = self.enu_from_ned.transpose();
        let mut p = Vector3::new(x[3] - self.obs[3], x[4] - self.obs[4], x[5] - self.obs[5]);
        if let Some(o) = offset {
            p -= Vector3::new(o[0], o[1], o[2]);
        }
        let p_ned = a_t * p - self.vel_ned * dt;
        let e = [
            x[0] - self.obs[0] - self.att_rate[0] * dt,
            x[1] - self.obs[1] - self.att_rate[1] * dt,
            wrap_pi(x[2] - self.obs[2] - self.att_rate[2] * dt),
            p_ned[0],
            p_ned[1],
            p_ned[2],
        ];
        (e, a_t)
    }

    fn latency_derivative(&self) -> [f64; 6] {
        [
            -self.att_rate[0],
            -self.att_rate[1],
            -self.att_rate[2],
            -self.vel_ned[0],
            -self.vel_ned[1],
            -self.vel_ned[2],
        ]
    }
}

/// Where the parameter blocks of a [`PosChain`] are in its block list.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct PosSlots {
    /// Pose of the epoch: always slot 0.
    pub prev_pose: Option<usize>,
    pub cur_offset: Option<usize>,
    pub prev_offset: Option<usize>,
    pub latency: Option<usize>,
}

/// The POS observation of an epoch with a first-order Gauss–Markov error:
/// `r = e_i − φ·e_{i−1}` with `φ = exp(−Δt/τ)`, whitened by `σ_i·sqrt(1 − φ²)` (the first
/// epoch of a chain, or τ = 0: `r = e_i`, σ_i). `e = x − (obs + rate·latency) − offset`.
/// Components: roll, pitch, heading (rad), north, east, down (m, NED at the vehicle).
#[derive(Debug, Clone)]
pub(crate) struct PosChain {
    pub cur: EpochObs,
    pub prev: Option<(EpochObs, f64)>,
    pub slots: PosSlots,
    pub n_blocks: usize,
}

impl Residual for PosChain {
    fn num_residuals(&self) -> usize {
        6
    }

    fn block_sizes(&self) -> Vec<usize> {
        let mut s = vec![0; self.n_blocks];
        s[0] = 6;
        if let Some(k) = self.slots.prev_pose {
            s[k] = 6;
        }
        for k in [self.slots.cur_offset, self.slots.prev_offset]
            .into_iter()
            .flatten()
        {
            s[k] = 3;
        }
        if let Some(k) = self.slots.latency {
            s[k] = 1;
        }
        s
    }

    fn evaluate(
        &self,
        params: &[&[f64]],
        residuals: &mut [f64],
        jacobians: Option<&mut Jacobians<'_>>,
    ) -> bool {
        let dt = self.slots.latency.map_or(0.0, |k| params[k][0]);
        let off = |k: Option<usize>| k.map(|k| params[k]);
        let (e, a_t) = self.cur.error(params[0], off(self.slots.cur_offset), dt);
        residuals.copy_from_slice(&e);
        let mut prev_part = None;
        if let (Some((prev, phi)), Some(kp)) = (&self.prev, self.slots.prev_pose) {
            let (ep, ap_t) = prev.error(params[kp], off(self.slots.prev_offset), dt);
            for i in 0..6 {
                residuals[i] -= phi * ep[i];
            }
            // The heading difference stays wrapped.
            residuals[2] = wrap_pi(residuals[2]);
            prev_part = Some((prev, *phi, ap_t, kp));
        }
        let Some(jac) = jacobians else {
            return true;
        };
        // Zero every block first (offset blocks may be shared).
        for k in 0..self.n_blocks {
            if let Some(b) = jac.block_mut(k) {
                b.fill(0.0);
            }
        }
        let pose_block = |b: &mut [f64], scale: f64, a_t: &Matrix3<f64>| {
            for i in 0..3 {
                b[i * 6 + i] += scale;
                for c in 0..3 {
                    b[(3 + i) * 6 + 3 + c] += scale * a_t[(i, c)];
                }
            }
        };
        if let Some(b) = jac.block_mut(0) {
            pose_block(b, 1.0, &a_t);
        }
        if let Some(k) = self.slots.cur_offset {
            if let Some(b) = jac.block_mut(k) {
                for i in 0..3 {
                    for c in 0..3 {
                        b[(3 + i) * 3 + c] -= a_t[(i, c)];
                    }
                }
            }
        }
        if let Some(k) = self.slots.latency {
            if let Some(b) = jac.block_mut(k) {
                let d = self.cur.latency_derivative();
                for i in 0..6 {
                    b[i] += d[i];
                }
            }
        }
        if let Some((prev, phi, ap_t, kp)) = prev_part {
            if let Some(b) = jac.block_mut(kp) {
                pose_block(b, -phi, &ap_t);
            }
            if let Some(k) = self.slots.prev_offset {
                if let Some(b) = jac.block_mut(k) {
                    for i in 0..3 {
                        for c in 0..3 {
                            b[(3 + i) * 3 + c] += phi * ap_t[(i, c)];
                        }
                    }
                }
            }
            if let Some(k) = self.slots.latency {
                if let Some(b) = jac.block_mut(k) {
                    let d = prev.latency_derivative();
                    for i in 0..6 {
                        b[i] -= phi * d[i];
                    }
                }
            }
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::OpenCv;

    /// Central differences of a residual against its analytic Jacobian.
    fn check(func: &dyn Residual, params: &[Vec<f64>], tol: f64) {
        let sizes = func.block_sizes();
        let m = func.num_residuals();
        let refs: Vec<&[f64]> = params.iter().map(Vec::as_slice).collect();
        let mut r0 = vec![0.0; m];
        let mut buf = vec![0.0; m * sizes.iter().sum::<usize>()];
        {
            let mut jac = Jacobians::new(&mut buf, &sizes, m).unwrap();
            assert!(func.evaluate(&refs, &mut r0, Some(&mut jac)));
        }
        let mut off = 0;
        for (b, &n) in sizes.iter().enumerate() {
            for c in 0..n {
                let h = 1e-6 * (1.0 + params[b][c].abs());
                let mut p = params.to_vec();
                p[b][c] += h;
                let mut rp = vec![0.0; m];
                func.evaluate(
                    &p.iter().map(Vec::as_slice).collect::<Vec<_>>(),
                    &mut rp,
                    None,
                );
                p[b][c] -= 2.0 * h;
                let mut rm = vec![0.0; m];
                func.evaluate(
                    &p.iter().map(Vec::as_slice).collect::<Vec<_>>(),
                    &mut rm,
                    None,
                );
                for i in 0..m {
                    let fd = (rp[i] - rm[i]) / (2.0 * h);
                    let an = buf[off + i * n + c];
                    assert!(
                        (fd - an).abs() <= tol * (1.0 + fd.abs()),
                        "block {b} param {c} row {i}: fd {fd} analytic {an}"
                    );
                }
            }
            off += m * n;
        }
    }

    fn a_matrix() -> Matrix3<f64> {
        let f =
            crate::geom::LocalTangentFrame::new(crate::geom::Geodetic::from_deg(45.0, 7.0, 300.0));
        f.enu_from_ned_at(&crate::geom::Geodetic::from_deg(45.01, 7.02, 500.0))
    }

    #[test]
    fn reprojection_jacobians_match_central_differences() {
        let lens = AnyLens::OpenCv(
            OpenCv::new(
                1500.0,
                1490.0,
                960.0,
                540.0,
                vec![-0.1, 0.03, 1e-3, -5e-4, 0.01],
            )
            .unwrap(),
        );
        let mount = Matrix3::new(0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0);
        for fixed in [None, Some(Vector3::new(12.0, 8.0, 1.5))] {
            let f = SystemReprojection {
                lens: lens.clone(),
                observed_px: [900.0, 500.0],
                enu_from_ned: a_matrix(),
                mount,
                fixed_point: fixed,
            };
            // Heading ~ north-east so that the forward camera sees the point.
            let mut p = vec![
                lens.params(),
                vec![0.02, -0.03, 0.9, 2.0, 1.0, 1.2],
                vec![0.004, -0.007, 0.01],
                vec![0.12, -0.05, -0.2],
            ];
            if fixed.is_none() {
                p.push(vec![12.0, 8.0, 1.5]);
            }
            check(&f, &p, 1e-5);
        }
    }

    #[test]
    fn pos_chain_jacobians_match_central_differences() {
        let obs = |k: f64| EpochObs {
            obs: [0.01, -0.02, 6.2 + k, 100.0 + k, 50.0, 20.0],
            enu_from_ned: a_matrix(),
            vel_ned: Vector3::new(3.0, -1.0, 0.2),
            att_rate: Vector3::new(0.01, -0.02, 0.05),
        };
        // Current and previous epochs, shared strip offset, latency.
        let f = PosChain {
            cur: obs(0.0),
            prev: Some((obs(0.05), 0.8)),
            slots: PosSlots {
                prev_pose: Some(1),
                cur_offset: Some(2),
                prev_offset: Some(2),
                latency: Some(3),
            },
            n_blocks: 4,
        };
        let p = vec![
            vec![0.012, -0.018, 6.21, 100.1, 50.05, 19.9],
            vec![0.009, -0.021, 6.26, 100.0, 50.1, 20.1],
            vec![0.03, -0.02, 0.05],
            vec![0.002],
        ];
        check(&f, &p, 1e-6);
        // Different strips.
        let f2 = PosChain {
            slots: PosSlots {
                prev_pose: Some(1),
                cur_offset: Some(2),
                prev_offset: Some(3),
                latency: None,
            },
            n_blocks: 4,
            ..f
        };
        let mut p2 = p.clone();
        p2[3] = vec![0.01, 0.0, -0.02];
        check(&f2, &p2, 1e-6);
    }
}
