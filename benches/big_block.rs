//! A big synthetic aerial block (issue 5, deliverable 7): 2,000 images and 200,000 ground
//! points, self-calibrating bundle adjustment with the `adjust` engine; records wall time and
//! peak memory (`VmHWM` of `/proc/self/status`).
//!
//! The block (a purpose-built generator, deterministic): 40 strips × 50 nadir images at 400 m
//! over terrain with ±30 m relief; camera 6000 × 4000 px, fx = fy = 4000 px, OPENCV4
//! (k1 = −0.05, k2 = 0.01, small p1, p2); 150 m base along the strips, 250 m between strips
//! (≈ 75 % / 37 % overlap); 200,000 points uniformly over the block, each observed in every image
//! whose frame it falls in (points seen fewer than twice are dropped: 199,155 remain); pixel noise σ = 0.5 px;
//! 1 point in 400 is a ground control point with a 2 cm prior (the datum). Start: poses off by
//! ~1 m / 0.1°, points by ~1 m, fx by +1 %, principal point by 5 px, distortion 0. Residual:
//! [`boresight::calib::residual::Reprojection`] over [intrinsics, pose, point]; points are
//! eliminated by the Schur complement, the 12,008-parameter reduced system is factorised by faer's
//! sparse Cholesky.
//!
//! Run: `cargo bench --bench big_block` (once: ~50 s of CPU and ~2 GB peak; see BENCHMARKS.md).

use std::time::Instant;

use boresight::adjust::{solve, Problem, Sigma, SolverOptions};
use boresight::calib::residual::Reprojection;
use boresight::camera::{AnyLens, LensModel, OpenCv};
use boresight::geom::{angle_axis_from_rotation, rotation_from_angle_axis};
use nalgebra::{Matrix3, Vector3};

/// SplitMix64 with Box–Muller normals.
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
    fn gauss(&mut self) -> f64 {
        let u = self.uniform().max(1e-300);
        let v = self.uniform();
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
}

fn status_kib(key: &str) -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .unwrap_or_default()
        .lines()
        .find(|l| l.starts_with(key))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(0)
}

fn terrain(x: f64, y: f64) -> f64 {
    30.0 * (x / 900.0).sin() * (y / 1300.0).cos() + 10.0 * (x / 310.0 + y / 270.0).sin()
}

fn main() {
    let t0 = Instant::now();
    let (strips, per_strip) = (40usize, 50usize);
    let (base_m, strip_m, height_m) = (150.0, 250.0, 400.0);
    let (w, h) = (6000.0, 4000.0);
    let n_points = 200_000usize;
    let sigma_px = 0.5;
    let truth = OpenCv::new(
        4000.0,
        4000.0,
        2999.5,
        1999.5,
        vec![-0.05, 0.01, 1e-4, -1e-4],
    )
    .expect("lens");
    let mut rng = Rng(20261213);
    // Nadir poses: camera x = world x, camera y = −world y, camera z = −world z (down).
    let nadir = Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
    let mut poses_true = Vec::new(); // (R, C)
    for s in 0..strips {
        for i in 0..per_strip {
            let c = Vector3::new(
                i as f64 * base_m + rng.gauss() * 2.0,
                s as f64 * strip_m + rng.gauss() * 2.0,
                height_m + rng.gauss() * 3.0,
            );
            let d = Vector3::new(rng.gauss(), rng.gauss(), rng.gauss()) * 0.02;
            let r = rotation_from_angle_axis(&d) * nadir;
            poses_true.push((r, c));
        }
    }
    let (x_max, y_max) = (
        (per_strip - 1) as f64 * base_m,
        (strips - 1) as f64 * strip_m,
    );
    // Points and observations.
    let mut points_true = Vec::with_capacity(n_points);
    let mut obs: Vec<Vec<(usize, [f64; 2])>> = Vec::with_capacity(n_points);
    for _ in 0..n_points {
        let x = -200.0 + rng.uniform() * (x_max + 400.0);
        let y = -150.0 + rng.uniform() * (y_max + 300.0);
        let p = Vector3::new(x, y, terrain(x, y));
        let mut seen = Vec::new();
        let i0 = (x / base_m).round() as i64;
        let s0 = (y / strip_m).round() as i64;
        for s in (s0 - 2).max(0)..=(s0 + 2).min(strips as i64 - 1) {
            for i in (i0 - 4).max(0)..=(i0 + 4).min(per_strip as i64 - 1) {
                let k = s as usize * per_strip + i as usize;
                let (r, c) = &poses_true[k];
                let Ok(q) = truth.project(&(r * (p - c))) else {
                    continue;
                };
                if q.x >= 0.0 && q.y >= 0.0 && q.x <= w - 1.0 && q.y <= h - 1.0 {
                    seen.push((
                        k,
                        [q.x + rng.gauss() * sigma_px, q.y + rng.gauss() * sigma_px],
                    ));
                }
            }
        }
        if seen.len() >= 2 {
            points_true.push(p);
            obs.push(seen);
        }
    }
    let n_obs: usize = obs.iter().map(Vec::len).sum();
    println!(
        "block: {} images, {} points (seen ≥ 2×), {} observations ({:.1} per point), generated in {:.1} s",
        poses_true.len(),
        points_true.len(),
        n_obs,
        n_obs as f64 / points_true.len() as f64,
        t0.elapsed().as_secs_f64()
    );
    // The problem.
    let t1 = Instant::now();
    let start = OpenCv::new(4040.0, 4040.0, 3004.5, 1994.5, vec![0.0; 4]).expect("lens");
    let template = AnyLens::OpenCv(start.clone());
    let mut pr = Problem::new();
    let ib = pr.add_block(start.params());
    let mut pbs = Vec::with_capacity(poses_true.len());
    for (r, c) in &poses_true {
        let d = Vector3::new(rng.gauss(), rng.gauss(), rng.gauss()) * 0.1_f64.to_radians();
        let r0 = rotation_from_angle_axis(&d) * r;
        let c0 = c + Vector3::new(rng.gauss(), rng.gauss(), rng.gauss());
        let rv = angle_axis_from_rotation(&r0);
        let t = -(r0 * c0);
        pbs.push(pr.add_block(vec![rv.x, rv.y, rv.z, t.x, t.y, t.z]));
    }
    let mut n_gcp = 0;
    let mut point_blocks = Vec::with_capacity(points_true.len());
    for (j, (p, seen)) in points_true.iter().zip(&obs).enumerate() {
        let p0 = p + Vector3::new(rng.gauss(), rng.gauss(), rng.gauss());
        let b = pr.add_point_block(vec![p0.x, p0.y, p0.z]);
        if j % 400 == 0 {
            let g = [
                p.x + rng.gauss() * 0.02,
                p.y + rng.gauss() * 0.02,
                p.z + rng.gauss() * 0.02,
            ];
            pr.add_prior(b, &[0, 1, 2], &g, &[0.02; 3]).expect("prior");
            n_gcp += 1;
        }
        for (k, q) in seen {
            pr.add_residual(
                Reprojection::new(template.clone(), *q, None),
                &[ib, pbs[*k], b],
                Sigma::Uniform(sigma_px),
                None,
            )
            .expect("residual");
        }
        point_blocks.push(b);
    }
    let hwm_built = status_kib("VmHWM:");
    println!(
        "problem built in {:.1} s ({n_gcp} control points); VmHWM so far {:.0} MiB",
        t1.elapsed().as_secs_f64(),
        hwm_built as f64 / 1024.0
    );
    let opts = SolverOptions {
        max_iterations: 100,
        ..SolverOptions::default()
    };
    let t2 = Instant::now();
    let sol = solve(&mut pr, &opts).expect("solve");
    let solve_s = t2.elapsed().as_secs_f64();
    let s = &sol.summary;
    for l in &s.log {
        println!(
            "  it {:>3} cost {:.6e} |g| {:.2e} step {:.2e} λ {:.1e} {} {:.2} s",
            l.iteration,
            l.cost,
            l.gradient_max_norm,
            l.step_norm,
            l.lambda,
            if l.step_accepted { "ok " } else { "rej" },
            l.total_time_s
        );
    }
    // Errors against the truth.
    let k = pr.values(ib).expect("lens").to_vec();
    let mut c_err = 0.0;
    for (b, (_, c)) in pbs.iter().zip(&poses_true) {
        let v = pr.values(*b).expect("pose");
        let r = rotation_from_angle_axis(&Vector3::new(v[0], v[1], v[2]));
        let cc = -(r.transpose() * Vector3::new(v[3], v[4], v[5]));
        c_err += (cc - c).norm_squared();
    }
    let mut p_err = 0.0;
    for (b, p) in point_blocks.iter().zip(&points_true) {
        let v = pr.values(*b).expect("point");
        p_err += (Vector3::new(v[0], v[1], v[2]) - p).norm_squared();
    }
    let redundancy = s.num_residuals as f64 - s.num_free_parameters as f64;
    println!(
        "solve: {} after {} iterations ({} successful), {:.1} s (evaluation {:.1} s, linear {:.1} s, {} threads, {:?}, reduced system {}), cost {:.6e} → {:.6e}, σ0 = {:.4}",
        s.message,
        s.iterations,
        s.successful_steps,
        solve_s,
        s.evaluation_time_s,
        s.linear_solver_time_s,
        s.threads_used,
        s.linear_solver_used,
        s.reduced_system_size,
        s.initial_cost,
        s.final_cost,
        (2.0 * s.final_cost / redundancy).sqrt()
    );
    println!(
        "truth: fx {:.3} (4000), cx {:.3} (2999.5), k1 {:.5} (−0.05); RMS camera-centre error {:.4} m, RMS point error {:.4} m",
        k[0],
        k[2],
        k[4],
        (c_err / pbs.len() as f64).sqrt(),
        (p_err / point_blocks.len() as f64).sqrt()
    );
    println!(
        "memory: VmHWM {:.0} MiB (peak), VmRSS {:.0} MiB at the end; total wall {:.1} s; load average {}",
        status_kib("VmHWM:") as f64 / 1024.0,
        status_kib("VmRSS:") as f64 / 1024.0,
        t0.elapsed().as_secs_f64(),
        std::fs::read_to_string("/proc/loadavg").unwrap_or_default().trim()
    );
}
