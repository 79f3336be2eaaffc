//! Issue 5, remaining parts: the inner-constraint (free-network) datum of `adjust`,
//! mrcal-style projection uncertainty, honest σ, honest failure.

use boresight::adjust::{
    solve, statistics, AdjustError, BlockId, DatumDefect, Problem, ResidualId, Sigma,
    SolverOptions, StatisticsOptions,
};
use boresight::calib::residual::Reprojection;
use boresight::camera::{AnyLens, LensModel, Pinhole};
use boresight::geom::{angle_axis_from_rotation, rotation_from_angle_axis};
use boresight::sim::rng::Rng;
use nalgebra::{Matrix3, Vector3};

// ---------------------------------------------------------------------------------------
// Free network

/// cam_from_world looking from `c` at the origin (world z up).
fn look_at_origin(c: Vector3<f64>) -> (Matrix3<f64>, Vector3<f64>) {
    let z = (-c).normalize();
    let x = z.cross(&Vector3::z()).normalize();
    let y = z.cross(&x);
    let r = Matrix3::from_rows(&[x.transpose(), y.transpose(), z.transpose()]);
    (r, -(r * c))
}

/// A simulated network: 30 points in a 2 m cube seen by 8 cameras on a ring (pinhole,
/// f = 1000 px), observations with σ = 0.5 px.
struct Scene {
    points: Vec<Vector3<f64>>,
    poses: Vec<(Matrix3<f64>, Vector3<f64>)>,
    lens: AnyLens,
    /// Observations (camera, point, pixel).
    obs: Vec<(usize, usize, [f64; 2])>,
    sigma_px: f64,
}

fn scene(seed: u64) -> Scene {
    scene_with_noise(seed, seed)
}

/// [`scene`] with the geometry of `seed` and the observation noise of `noise_seed`.
fn scene_with_noise(seed: u64, noise_seed: u64) -> Scene {
    let mut rng = Rng::new(seed, 1);
    let points: Vec<Vector3<f64>> = (0..30)
        .map(|_| {
            Vector3::new(
                2.0 * rng.uniform() - 1.0,
                2.0 * rng.uniform() - 1.0,
                2.0 * rng.uniform() - 1.0,
            )
        })
        .collect();
    let poses: Vec<_> = (0..8)
        .map(|k| {
            let a = f64::from(k) * std::f64::consts::TAU / 8.0;
            look_at_origin(Vector3::new(
                6.0 * a.cos(),
                6.0 * a.sin(),
                2.0 + f64::from(k % 3),
            ))
        })
        .collect();
    let lens = AnyLens::Pinhole(Pinhole::new(1000.0, 1000.0, 500.0, 500.0).expect("lens"));
    let sigma_px = 0.5;
    let mut noise = if noise_seed == seed {
        rng.clone()
    } else {
        Rng::new(noise_seed, 4)
    };
    let mut obs = Vec::new();
    for (c, (r, t)) in poses.iter().enumerate() {
        for (p, x) in points.iter().enumerate() {
            let q = lens.project(&(r * x + t)).expect("visible");
            obs.push((
                c,
                p,
                [
                    q.x + sigma_px * noise.normal(),
                    q.y + sigma_px * noise.normal(),
                ],
            ));
        }
    }
    Scene {
        points,
        poses,
        lens,
        obs,
        sigma_px,
    }
}

struct Net {
    problem: Problem,
    points: Vec<BlockId>,
    residuals: Vec<ResidualId>,
}

/// The bundle of a scene from perturbed initial values (intrinsics constant), optionally
/// with a scale bar between points 0 and 1 (true length, σ = 0.1 mm).
fn network(s: &Scene, scale_bar: bool) -> Net {
    let mut rng = Rng::new(99, 2);
    let mut problem = Problem::new();
    let ib = problem.add_block(s.lens.params());
    problem.set_constant(ib, true).expect("constant");
    let pbs: Vec<BlockId> = s
        .poses
        .iter()
        .map(|(r, t)| {
            let rv = angle_axis_from_rotation(r);
            problem.add_block(vec![
                rv.x + 0.01 * rng.normal(),
                rv.y + 0.01 * rng.normal(),
                rv.z + 0.01 * rng.normal(),
                t.x + 0.05 * rng.normal(),
                t.y + 0.05 * rng.normal(),
                t.z + 0.05 * rng.normal(),
            ])
        })
        .collect();
    let points: Vec<BlockId> = s
        .points
        .iter()
        .map(|x| {
            problem.add_point_block(vec![
                x.x + 0.05 * rng.normal(),
                x.y + 0.05 * rng.normal(),
                x.z + 0.05 * rng.normal(),
            ])
        })
        .collect();
    let mut residuals = Vec::new();
    for &(c, p, q) in &s.obs {
        residuals.push(
            problem
                .add_residual(
                    Reprojection::new(s.lens.clone(), q, None),
                    &[ib, pbs[c], points[p]],
                    Sigma::Uniform(s.sigma_px),
                    None,
                )
                .expect("residual"),
        );
    }
    if scale_bar {
        let d = (s.points[0] - s.points[1]).norm();
        residuals.push(
            problem
                .add_distance(points[0], points[1], d, 1e-4)
                .expect("bar"),
        );
    }
    Net {
        problem,
        points,
        residuals,
    }
}

fn tight() -> SolverOptions {
    SolverOptions {
        max_iterations: 200,
        function_tolerance: 1e-14,
        gradient_tolerance: 1e-14,
        parameter_tolerance: 1e-14,
        ..SolverOptions::default()
    }
}

fn coords(n: &Net) -> Vec<Vector3<f64>> {
    n.points
        .iter()
        .map(|&b| {
            let v = n.problem.values(b).expect("values");
            Vector3::new(v[0], v[1], v[2])
        })
        .collect()
}

/// Minimal constraints: X, Y, Z of point a, of point b, and the coordinate of point c that
/// the rotation about the line ab moves most (scale included: 7 coordinates).
fn fix_minimal(n: &mut Net, a: usize, b: usize, c: usize, with_scale: bool) {
    let x = coords(n);
    let u = x[b] - x[a];
    let m = u.cross(&(x[c] - x[a]));
    let k = (0..3)
        .max_by(|&i, &j| m[i].abs().total_cmp(&m[j].abs()))
        .expect("3");
    n.problem
        .fix_parameters(n.points[a], &[0, 1, 2])
        .expect("fix");
    if with_scale {
        n.problem
            .fix_parameters(n.points[b], &[0, 1, 2])
            .expect("fix");
    } else {
        // Rigid: fix b only across the line (the two coordinates least along u).
        let mut idx = [0usize, 1, 2];
        idx.sort_by(|&i, &j| u[i].abs().total_cmp(&u[j].abs()));
        n.problem
            .fix_parameters(n.points[b], &idx[..2])
            .expect("fix");
    }
    n.problem.fix_parameters(n.points[c], &[k]).expect("fix");
}

fn point_trace(st: &boresight::adjust::Statistics) -> f64 {
    st.point_sigmas
        .iter()
        .flat_map(|(_, s)| s.iter().map(|x| x * x))
        .sum()
}

fn centroid(x: &[Vector3<f64>]) -> Vector3<f64> {
    x.iter().sum::<Vector3<f64>>() / x.len() as f64
}

/// The free network by inner constraints: it converges, keeps the centroid of the
/// approximate coordinates, has the shape, σ0 and residuals of every minimal-constraint
/// solution, and the smallest trace of the point covariance of them all.
#[test]
fn free_network_inner_constraints_minimum_trace() {
    let s = scene(5);
    let mut inner = network(&s, false);
    let start = coords(&inner);
    inner
        .problem
        .set_inner_constraints(&inner.points, DatumDefect::Similarity)
        .expect("datum");
    let sol = solve(&mut inner.problem, &tight()).expect("solve");
    assert!(sol.summary.converged(), "{}", sol.summary.message);
    let si = statistics(&inner.problem, &StatisticsOptions::default()).expect("stats");
    assert_eq!(si.datum_defect, 7);
    // 8·30·2 observations − (8·6 + 30·3) unknowns + 7.
    assert_eq!(si.redundancy, 480 - 138 + 7);
    assert!((si.sigma0 - 1.0).abs() < 0.15, "σ0 {}", si.sigma0);
    let xi = coords(&inner);
    // The translation constraint is linear: the centroid is kept exactly.
    assert!((centroid(&xi) - centroid(&start)).norm() < 1e-9);
    let trace_inner = point_trace(&si);
    // The sparse reduced solver gives the same inner-constraint solution.
    let mut sparse = network(&s, false);
    sparse
        .problem
        .set_inner_constraints(&sparse.points, DatumDefect::Similarity)
        .expect("datum");
    let opts = SolverOptions {
        linear_solver: boresight::adjust::LinearSolverType::SparseSchur,
        ..tight()
    };
    let sol = solve(&mut sparse.problem, &opts).expect("sparse solve");
    assert_eq!(
        sol.summary.linear_solver_used,
        boresight::adjust::LinearSolverType::SparseSchur
    );
    for (a, b) in coords(&sparse).iter().zip(&xi) {
        assert!((a - b).norm() < 1e-8, "sparse {a} vs dense {b}");
    }

    for (a, b, c) in [(0, 1, 2), (3, 17, 25), (10, 11, 29)] {
        let mut min = network(&s, false);
        fix_minimal(&mut min, a, b, c, true);
        let sol = solve(&mut min.problem, &tight()).expect("solve");
        assert!(sol.summary.converged(), "{}", sol.summary.message);
        let sm = statistics(&min.problem, &StatisticsOptions::default()).expect("stats");
        assert_eq!(sm.datum_defect, 0);
        assert_eq!(sm.redundancy, si.redundancy);
        assert!(
            (sm.sigma0 / si.sigma0 - 1.0).abs() < 1e-7,
            "σ0 {} vs {}",
            sm.sigma0,
            si.sigma0
        );
        for (&ri, &rm) in inner.residuals.iter().zip(&min.residuals) {
            let (a, b) = (
                inner.problem.whitened_residual(ri).expect("r"),
                min.problem.whitened_residual(rm).expect("r"),
            );
            for (x, y) in a.iter().zip(&b) {
                assert!((x - y).abs() < 1e-6, "residual {x} vs {y}");
            }
        }
        // Shape: distance ratios agree (the scale is part of the datum).
        let xm = coords(&min);
        let (d0i, d0m) = ((xi[0] - xi[1]).norm(), (xm[0] - xm[1]).norm());
        for i in 0..30 {
            for j in (i + 1)..30 {
                let ri = (xi[i] - xi[j]).norm() / d0i;
                let rm = (xm[i] - xm[j]).norm() / d0m;
                assert!((ri - rm).abs() < 1e-7, "ratio {i}-{j}: {ri} vs {rm}");
            }
        }
        // Redundancy numbers are datum-invariant.
        for ((_, a), (_, b)) in si.redundancy_numbers.iter().zip(&sm.redundancy_numbers) {
            for (x, y) in a.iter().zip(b) {
                assert!((x - y).abs() < 1e-6, "redundancy {x} vs {y}");
            }
        }
        let trace_min = point_trace(&sm);
        println!("trace inner {trace_inner:.6e}, minimal ({a},{b},{c}) {trace_min:.6e}");
        assert!(
            trace_inner < trace_min,
            "inner trace {trace_inner} ≥ minimal-constraint trace {trace_min}"
        );
    }
}

/// The inner-constraint point σ against a Monte Carlo: the same network (geometry and
/// approximate coordinates, which define the datum) with 40 noise draws; the spread of the
/// adjusted coordinates matches the predicted σ (pooled over all 90 coordinates within 12 %,
/// and coordinate by coordinate within 45 %).
#[test]
fn free_network_point_sigmas_match_monte_carlo() {
    let runs = 40;
    let mut xs: Vec<Vec<Vector3<f64>>> = Vec::new();
    let mut pred = vec![0.0; 90];
    for k in 0..runs {
        let s = scene_with_noise(6, 300 + k);
        let mut n = network(&s, false);
        n.problem
            .set_inner_constraints(&n.points, DatumDefect::Similarity)
            .expect("datum");
        let sol = solve(&mut n.problem, &tight()).expect("solve");
        assert!(sol.summary.converged(), "{}", sol.summary.message);
        let st = statistics(&n.problem, &StatisticsOptions::default()).expect("stats");
        for (i, (_, sg)) in st.point_sigmas.iter().enumerate() {
            for c in 0..3 {
                // A-priori σ (σ0 = 1 by construction of the noise).
                pred[3 * i + c] += sg[c] * sg[c] / runs as f64;
            }
        }
        xs.push(coords(&n));
    }
    let mut emp = vec![0.0; 90];
    for i in 0..30 {
        let mean: Vector3<f64> = xs.iter().map(|x| x[i]).sum::<Vector3<f64>>() / runs as f64;
        for x in &xs {
            for c in 0..3 {
                emp[3 * i + c] += (x[i][c] - mean[c]).powi(2) / (runs - 1) as f64;
            }
        }
    }
    let ratio = (emp.iter().sum::<f64>() / pred.iter().sum::<f64>()).sqrt();
    println!("inner-constraint point σ: Monte Carlo / predicted (pooled) = {ratio:.3}");
    assert!((ratio - 1.0).abs() < 0.12, "pooled ratio {ratio}");
    for (k, (e, p)) in emp.iter().zip(&pred).enumerate() {
        let r = (e / p).sqrt();
        assert!((r - 1.0).abs() < 0.45, "coordinate {k}: ratio {r}");
    }
}

/// With a scale bar the defect is 6: the distances of the inner solution equal those of the
/// solution whose datum is given by minimal constraints (and a 7-parameter declaration is
/// refused naming the scale).
#[test]
fn free_network_with_scale_bar_has_the_distances_of_the_controlled_solution() {
    let s = scene(8);
    let mut inner = network(&s, true);
    inner
        .problem
        .set_inner_constraints(&inner.points, DatumDefect::Rigid)
        .expect("datum");
    let sol = solve(&mut inner.problem, &tight()).expect("solve");
    assert!(sol.summary.converged(), "{}", sol.summary.message);
    let si = statistics(&inner.problem, &StatisticsOptions::default()).expect("stats");
    assert_eq!(si.datum_defect, 6);
    let mut ctrl = network(&s, true);
    fix_minimal(&mut ctrl, 4, 20, 9, false);
    let sol = solve(&mut ctrl.problem, &tight()).expect("solve");
    assert!(sol.summary.converged(), "{}", sol.summary.message);
    let sc = statistics(&ctrl.problem, &StatisticsOptions::default()).expect("stats");
    assert_eq!(sc.redundancy, si.redundancy);
    assert!((sc.sigma0 / si.sigma0 - 1.0).abs() < 1e-7);
    let (xi, xc) = (coords(&inner), coords(&ctrl));
    for i in 0..30 {
        for j in (i + 1)..30 {
            let (a, b) = ((xi[i] - xi[j]).norm(), (xc[i] - xc[j]).norm());
            assert!((a - b).abs() < 1e-8, "distance {i}-{j}: {a} vs {b}");
        }
    }
    assert!(point_trace(&si) < point_trace(&sc));

    // The scale is defined by the bar: declaring it free is diagnosed.
    let mut wrong = network(&s, true);
    wrong
        .problem
        .set_inner_constraints(&wrong.points, DatumDefect::Similarity)
        .expect("datum");
    match solve(&mut wrong.problem, &tight()) {
        Err(AdjustError::NoDatumDefect { direction, .. }) => assert_eq!(direction, "scale"),
        other => panic!("expected NoDatumDefect, got {other:?}"),
    }
}

/// Without any datum the covariance step names the undetermined parameters; bad network
/// declarations are refused.
#[test]
fn free_network_without_datum_is_diagnosed() {
    let s = scene(3);
    let mut free = network(&s, false);
    let _ = solve(&mut free.problem, &tight()).expect("solve");
    match statistics(&free.problem, &StatisticsOptions::default()) {
        Err(e @ AdjustError::Singular { .. }) => {
            println!("{e}");
            let AdjustError::Singular { parameters, .. } = &e else {
                unreachable!()
            };
            assert!(!parameters.is_empty(), "no parameter named: {e}");
        }
        other => panic!("expected Singular, got {other:?}"),
    }
    // Two points only, a block of the wrong size, a point with a fixed coordinate.
    let mut n = network(&s, false);
    assert!(matches!(
        n.problem
            .set_inner_constraints(&n.points[..2], DatumDefect::Similarity),
        Err(AdjustError::InvalidDatum { .. })
    ));
    n.problem.fix_parameters(n.points[3], &[1]).expect("fix");
    n.problem
        .set_inner_constraints(&n.points, DatumDefect::Similarity)
        .expect("accepted, checked by the solver");
    assert!(matches!(
        solve(&mut n.problem, &tight()),
        Err(AdjustError::InvalidDatum { .. })
    ));
}

#[test]
fn rotation_helpers_are_consistent() {
    // The test scenes rely on angle-axis round trips.
    let (r, _) = look_at_origin(Vector3::new(3.0, 4.0, 2.0));
    let back = rotation_from_angle_axis(&angle_axis_from_rotation(&r));
    assert!((back - r).norm() < 1e-12);
}

// ---------------------------------------------------------------------------------------
// Simulated terrestrial calibrations (the simulator's cage, trajectory and true camera)

use boresight::calib::uncertainty::{
    projection_uncertainty, projection_uncertainty_grid, reprojected_through,
};
use boresight::calib::{
    calibrate, CalibrationInput, CalibrationOptions, CalibrationOutput, ImageObservations,
    ImagePose, ModelFamily, ObjectPoint, Observation, PointStatus,
};
use boresight::camera::{Camera, OpenCv};
use boresight::sim::{build_scenario, ScenarioConfig};

/// The simulator's terrestrial scenario at `w × h` with its default lens scaled from
/// 3000 × 2000 (as `boresight simulate`), `n_images` exposures spread over all, every
/// `stride`-th cage target; the exact projections of the visible targets.
struct SimScene {
    truth: Camera,
    true_poses: Vec<ImagePose>,
    points: Vec<ObjectPoint>,
    /// Per image: (label, exact pixel).
    exact: Vec<Vec<(u64, [f64; 2])>>,
}

fn sim_scene(w: u32, h: u32, n_images: usize, stride: usize) -> SimScene {
    let s = f64::from(w) / 3000.0;
    let lens = OpenCv::new(
        2333.3 * s,
        2333.3 * s,
        (f64::from(w) - 1.0) / 2.0 + 3.2 * s,
        (f64::from(h) - 1.0) / 2.0 - 2.1 * s,
        vec![-0.08, 0.05, 1e-4, -5e-5, -0.01],
    )
    .expect("lens");
    let mut cfg = ScenarioConfig::terrestrial(AnyLens::OpenCv(lens.clone()), w, h);
    cfg.max_images = Some(n_images);
    let sc = build_scenario(cfg).expect("scenario");
    let cage = &sc.config.cage;
    let targets: Vec<_> = cage.targets.iter().step_by(stride).collect();
    let points = targets
        .iter()
        .map(|t| ObjectPoint {
            label: u64::from(t.label),
            xyz: [t.xyz_m.x, t.xyz_m.y, t.xyz_m.z],
            status: PointStatus::Fixed,
        })
        .collect();
    let mut true_poses = Vec::new();
    let mut exact = Vec::new();
    for i in 0..sc.exposures.len() {
        let pose = sc.camera_pose(i).expect("pose");
        // cam_from_cage = cam_from_world · world_from_cage.
        let r = pose.cam_from_world * sc.world_from_cage_rotation;
        let t = pose.cam_from_world * (sc.world_from_cage_translation_m - pose.centre_world_m);
        let centre = r.transpose() * (-t);
        let mut obs = Vec::new();
        for tg in &targets {
            let p_cam = r * tg.xyz_m + t;
            if p_cam.z <= 0.1 || tg.normal.dot(&(centre - tg.xyz_m)) <= 0.0 {
                continue;
            }
            let Ok(q) = lens.project(&p_cam) else {
                continue;
            };
            if q.x < 0.0 || q.y < 0.0 || q.x > f64::from(w) - 1.0 || q.y > f64::from(h) - 1.0 {
                continue;
            }
            obs.push((u64::from(tg.label), [q.x, q.y]));
        }
        let rv = angle_axis_from_rotation(&r);
        true_poses.push(ImagePose {
            name: sc.exposures[i].name.clone(),
            rvec_rad: [rv.x, rv.y, rv.z],
            t: [t.x, t.y, t.z],
            rotation: [[0.0; 3]; 3],
            sigma: [0.0; 6],
        });
        exact.push(obs);
    }
    SimScene {
        truth: Camera {
            lens: AnyLens::OpenCv(lens),
            width_px: w,
            height_px: h,
        },
        true_poses,
        points,
        exact,
    }
}

/// One noisy calibration of a scene (opencv5, Gaussian noise σ per coordinate).
fn noisy_calibration(sc: &SimScene, sigma_px: f64, seed: u64) -> CalibrationOutput {
    let mut rng = Rng::new(seed, 7);
    let images = sc
        .exact
        .iter()
        .enumerate()
        .map(|(i, obs)| ImageObservations {
            name: format!("img {i}"),
            observations: obs
                .iter()
                .map(|&(label, q)| Observation {
                    label,
                    x_px: q[0] + sigma_px * rng.normal(),
                    y_px: q[1] + sigma_px * rng.normal(),
                    sigma_px,
                })
                .collect(),
        })
        .collect();
    let input = CalibrationInput {
        model: ModelFamily::OpenCv(5),
        width_px: sc.truth.width_px,
        height_px: sc.truth.height_px,
        images,
        object_points: sc.points.clone(),
        options: CalibrationOptions::default(),
    };
    let out = calibrate(&input).expect("calibrate");
    assert!(out.summary.converged(), "{}", out.summary.message);
    out
}

/// mrcal-style projection uncertainty against a Monte Carlo over noisy calibrations of the
/// same simulated scene: the spread of the pixel a fixed world ray lands on (through each
/// solution's lens and poses) matches the predicted σ within 20 %, at infinity and at 3 m,
/// at the centre and towards a corner.
#[test]
#[allow(clippy::needless_range_loop)]
fn projection_uncertainty_matches_monte_carlo() {
    let sc = sim_scene(1200, 800, 8, 2);
    let sigma_px = 0.3;
    let runs = 60;
    let outs: Vec<CalibrationOutput> = (0..runs)
        .map(|k| noisy_calibration(&sc, sigma_px, 1000 + k))
        .collect();
    for (q0, distance) in [
        ([600.0, 400.0], None),
        ([1100.0, 80.0], None),
        ([600.0, 400.0], Some(3.0)),
        ([150.0, 700.0], Some(3.0)),
    ] {
        // Predicted: mean over the runs of the 2 × 2 covariance at each run's estimate.
        let mut c_pred = [[0.0; 2]; 2];
        for o in &outs {
            let u = projection_uncertainty(&o.camera, &o.poses, &o.covariance, q0, distance)
                .expect("uncertainty");
            for i in 0..2 {
                for j in 0..2 {
                    c_pred[i][j] += u.covariance_px2[i][j] / runs as f64;
                }
            }
        }
        let qs: Vec<[f64; 2]> = outs
            .iter()
            .map(|o| {
                reprojected_through(
                    (&sc.truth, &sc.true_poses),
                    (&o.camera, &o.poses),
                    q0,
                    distance,
                )
                .expect("reprojection")
            })
            .collect();
        let mean = [
            qs.iter().map(|q| q[0]).sum::<f64>() / runs as f64,
            qs.iter().map(|q| q[1]).sum::<f64>() / runs as f64,
        ];
        let mut c_emp = [[0.0; 2]; 2];
        for q in &qs {
            for i in 0..2 {
                for j in 0..2 {
                    c_emp[i][j] += (q[i] - mean[i]) * (q[j] - mean[j]) / (runs - 1) as f64;
                }
            }
        }
        // Compare along the predicted worst direction and in total.
        let m = nalgebra::Matrix2::new(c_pred[0][0], c_pred[0][1], c_pred[1][0], c_pred[1][1]);
        let eig = m.symmetric_eigen();
        let k = if eig.eigenvalues[0] > eig.eigenvalues[1] {
            0
        } else {
            1
        };
        let u = eig.eigenvectors.column(k);
        let pred = eig.eigenvalues[k].sqrt();
        let emp = (u[0] * u[0] * c_emp[0][0]
            + 2.0 * u[0] * u[1] * c_emp[0][1]
            + u[1] * u[1] * c_emp[1][1])
            .sqrt();
        let tr_pred = (c_pred[0][0] + c_pred[1][1]).sqrt();
        let tr_emp = (c_emp[0][0] + c_emp[1][1]).sqrt();
        println!(
            "q0 {q0:?} distance {distance:?}: worst σ predicted {pred:.4} px, Monte Carlo {emp:.4} px; total {tr_pred:.4} vs {tr_emp:.4}; bias ({:.4}, {:.4})",
            mean[0] - q0[0],
            mean[1] - q0[1]
        );
        assert!(
            (emp / pred - 1.0).abs() < 0.2,
            "worst direction: MC {emp} vs predicted {pred}"
        );
        assert!(
            (tr_emp / tr_pred - 1.0).abs() < 0.2,
            "total: MC {tr_emp} vs predicted {tr_pred}"
        );
    }
    // The grid covers the imager and is largest away from the centre of the data.
    let o = &outs[0];
    let g =
        projection_uncertainty_grid(&o.camera, &o.poses, &o.covariance, 12, 8, None).expect("grid");
    assert_eq!((g.x_px.len(), g.y_px.len()), (12, 8));
    assert!((g.x_px[0] - 49.5).abs() < 1e-9 && (g.y_px[7] - 749.5).abs() < 1e-9);
    let centre = projection_uncertainty(&o.camera, &o.poses, &o.covariance, [600.0, 400.0], None)
        .expect("centre")
        .sigma_px;
    let max = g.max_sigma_px().expect("max");
    assert!(max > centre, "max {max} vs centre {centre}");
}

/// σ honesty: the intrinsics' normalised errors (estimate − truth)/σ, pooled over all nine
/// OpenCV-5 parameters and 30 noisy calibrations of a small simulated scene, have a standard
/// deviation within 1 ± 0.15.
#[test]
fn intrinsics_normalised_errors_have_unit_spread() {
    let sc = sim_scene(1200, 800, 6, 2);
    let truth = sc.truth.lens.params();
    let z: Vec<f64> = (0..30u64)
        .flat_map(|k| {
            let o = noisy_calibration(&sc, 0.3, 500 + k);
            o.intrinsics
                .iter()
                .zip(&truth)
                .map(|(p, t)| (p.value - t) / p.sigma.expect("free"))
                .collect::<Vec<_>>()
        })
        .collect();
    assert_eq!(z.len(), 270);
    let n = z.len() as f64;
    let mean = z.iter().sum::<f64>() / n;
    let sd = (z.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    println!("normalised errors: mean {mean:.3}, standard deviation {sd:.3} over {n}");
    assert!((sd - 1.0).abs() < 0.15, "standard deviation {sd}");
    assert!(mean.abs() < 0.3, "mean {mean}");
}

// ---------------------------------------------------------------------------------------
// Honest failure

use boresight::calib::CalibError;

/// A block that no residual touches (a camera seen by no point) is named by the covariance
/// step; so is a point seen by one camera only.
#[test]
fn unobserved_parameters_are_named() {
    let s = scene(4);
    let mut n = network(&s, false);
    n.problem
        .set_inner_constraints(&n.points, DatumDefect::Similarity)
        .expect("datum");
    let lonely = n.problem.add_block(vec![0.1, 0.2, 0.3, 0.0, 0.0, 5.0]);
    // The inner-constraint solve already needs every other parameter determined.
    match solve(&mut n.problem, &tight()) {
        Err(AdjustError::Singular { parameters, .. }) => {
            assert_eq!(parameters.len(), 1, "{parameters:?}");
            assert_eq!(parameters[0].block, lonely);
        }
        other => panic!("expected Singular, got {other:?}"),
    }
    // Without a datum the solve runs (damped) and the covariance step names the block.
    n.problem.clear_inner_constraints();
    let _ = solve(&mut n.problem, &tight()).expect("solve");
    n.problem
        .fix_parameters(n.points[0], &[0, 1, 2])
        .expect("fix");
    n.problem
        .fix_parameters(n.points[1], &[0, 1, 2])
        .expect("fix");
    n.problem.fix_parameters(n.points[2], &[0]).expect("fix");
    match statistics(&n.problem, &StatisticsOptions::default()) {
        Err(AdjustError::Singular { parameters, .. }) => {
            assert_eq!(parameters.len(), 1, "{parameters:?}");
            assert_eq!(parameters[0].block, lonely);
        }
        other => panic!("expected Singular, got {other:?}"),
    }
    // A point seen by one camera: its block is not positive definite.
    let mut n = network(&s, false);
    let ib = n.problem.add_block(s.lens.params());
    n.problem.set_constant(ib, true).expect("constant");
    let (r, t) = &s.poses[0];
    let rv = angle_axis_from_rotation(r);
    let pose = n.problem.add_block(vec![rv.x, rv.y, rv.z, t.x, t.y, t.z]);
    n.problem.set_constant(pose, true).expect("constant");
    let x = Vector3::new(0.3, 0.2, 0.1);
    let q = s.lens.project(&(r * x + t)).expect("visible");
    let single = n.problem.add_point_block(vec![x.x, x.y, x.z]);
    n.problem
        .add_residual(
            Reprojection::new(s.lens.clone(), [q.x, q.y], None),
            &[ib, pose, single],
            Sigma::Uniform(0.5),
            None,
        )
        .expect("residual");
    n.problem
        .set_inner_constraints(&n.points, DatumDefect::Similarity)
        .expect("datum");
    let err = match solve(&mut n.problem, &tight()) {
        Err(e) => e,
        Ok(_) => statistics(&n.problem, &StatisticsOptions::default()).expect_err("singular"),
    };
    match err {
        AdjustError::Singular { parameters, .. } => {
            assert_eq!(parameters.first().map(|p| p.block), Some(single));
        }
        other => panic!("expected Singular, got {other:?}"),
    }
}

/// Degenerate calibrations: coplanar control seen only fronto-parallel at one distance
/// cannot separate the focal length, the distortion and the distance (exactly: f·s, k1·s²,
/// … with Z·s give the same image), and the error names those parameters; an image without
/// observations, too few known points and NaN are named too.
#[test]
fn degenerate_calibrations_name_the_cause() {
    let truth =
        OpenCv::new(800.0, 800.0, 320.0, 240.0, vec![-0.1, 0.02, 0.0, 0.0, 0.0]).expect("lens");
    let board: Vec<ObjectPoint> = (0..48u64)
        .map(|k| ObjectPoint {
            label: k,
            xyz: [(k % 8) as f64 * 0.05, (k / 8) as f64 * 0.05, 0.0],
            status: PointStatus::Fixed,
        })
        .collect();
    let mut rng = Rng::new(3, 3);
    let images: Vec<ImageObservations> = [[-0.2, -0.1], [-0.15, -0.15], [-0.25, -0.05]]
        .iter()
        .enumerate()
        .map(|(i, shift)| ImageObservations {
            name: format!("fronto {i}"),
            observations: board
                .iter()
                .map(|p| {
                    let pc = Vector3::new(p.xyz[0] + shift[0], p.xyz[1] + shift[1], 1.0);
                    let q = truth.project(&pc).expect("visible");
                    // Noise-free: the solution stays on the degenerate family.
                    Observation {
                        label: p.label,
                        x_px: q.x + 0.0 * rng.normal(),
                        y_px: q.y + 0.0 * rng.normal(),
                        sigma_px: 0.2,
                    }
                })
                .collect(),
        })
        .collect();
    let input = CalibrationInput {
        model: ModelFamily::OpenCv(5),
        width_px: 640,
        height_px: 480,
        images,
        object_points: board,
        options: CalibrationOptions {
            initial_lens: Some(AnyLens::OpenCv(
                OpenCv::new(780.0, 780.0, 318.0, 242.0, vec![0.0; 5]).expect("lens"),
            )),
            ..CalibrationOptions::default()
        },
    };
    match calibrate(&input) {
        Err(e @ CalibError::Undetermined { .. }) => {
            println!("{e}");
            let CalibError::Undetermined { parameters, .. } = &e else {
                unreachable!()
            };
            assert!(
                parameters
                    .iter()
                    .any(|p| ["fx", "fy", "k1", "k2"].contains(&p.as_str()) || p.ends_with("t_z")),
                "{parameters:?}"
            );
        }
        Err(e) => panic!("expected Undetermined, got {e}"),
        Ok(o) => panic!("expected an error, got σ0 {}, {:?}", o.sigma0, o.intrinsics),
    }
    // An image without observations.
    let mut bad = input.clone();
    bad.images[1].observations.clear();
    match calibrate(&bad) {
        Err(CalibError::ImageTooFewPoints {
            image, name, found, ..
        }) => assert_eq!((image, name.as_str(), found), (1, "fronto 1", 0)),
        other => panic!("expected ImageTooFewPoints, got {other:?}"),
    }
    // Too few known points.
    let mut bad = input.clone();
    bad.object_points.truncate(3);
    for im in &mut bad.images {
        im.observations.truncate(3);
    }
    assert!(matches!(
        calibrate(&bad),
        Err(CalibError::Degenerate { .. })
    ));
    // NaN.
    let mut bad = input;
    bad.images[2].observations[4].x_px = f64::NAN;
    match calibrate(&bad) {
        Err(CalibError::NonFinite { field, .. }) => {
            assert!(
                field.contains("image 2") && field.contains("point 4"),
                "{field}"
            )
        }
        other => panic!("expected NonFinite, got {other:?}"),
    }
}

// ---------------------------------------------------------------------------------------
// `boresight calibrate-camera` on simulator datasets

use super::cli_util::{path_str as ps, read_json, run_boresight as run_bin};
use serde_json::json;
use std::path::{Path, PathBuf};

/// `boresight simulate terrestrial --no-render` into `dir`, then obs.json: the true
/// projections plus N(0, σ²) noise; `empty_image` clears one image's targets.
fn simulated_obs(dir: &Path, images: usize, sigma_px: f64, empty_image: Option<usize>) -> PathBuf {
    let out = run_bin(&[
        "simulate",
        "terrestrial",
        "--no-render",
        "--size",
        "1200x800",
        "--images",
        &images.to_string(),
        "--out",
        ps(dir),
    ]);
    assert!(out.status.success(), "simulate failed");
    let truth = read_json(&dir.join("truth.json"));
    let (w, h) = (
        truth["width_px"].as_f64().expect("w"),
        truth["height_px"].as_f64().expect("h"),
    );
    let mut rng = Rng::new(11, 5);
    let mut imgs = Vec::new();
    for (i, im) in truth["images"]
        .as_array()
        .expect("images")
        .iter()
        .enumerate()
    {
        let mut targets = Vec::new();
        for t in im["targets"].as_array().expect("targets") {
            let (x, y) = (t["x"].as_f64().expect("x"), t["y"].as_f64().expect("y"));
            if !(0.0..w).contains(&x) || !(0.0..h).contains(&y) || empty_image == Some(i) {
                continue;
            }
            targets.push(json!({
                "id": t["id"], "family": t["family"], "kind": "coded",
                "x": x + sigma_px * rng.normal(), "y": y + sigma_px * rng.normal(),
                "sigma_px": sigma_px, "radius_px": t["radius_px"], "confidence": 1.0
            }));
        }
        imgs.push(
            json!({"path": im["name"], "width": w as u64, "height": h as u64, "targets": targets}),
        );
    }
    let obs = dir.join("obs.json");
    std::fs::write(&obs, json!({ "images": imgs }).to_string()).expect("write obs");
    obs
}

/// calibrate-camera writes the projection uncertainty into calibration.json and the report
/// summary; a solve stopped by the iteration limit says so (exit 1) and still writes its last
/// state; an image seen by no target is skipped and named; NaN in the cage is an error that
/// names the file.
#[test]
fn calibrate_camera_uncertainty_non_convergence_and_bad_input() {
    let dir = tempfile::tempdir().expect("tmp");
    let d = dir.path();
    let obs = simulated_obs(d, 6, 0.2, Some(2));
    let cage = d.join("cage.toml");
    let out = d.join("cal");
    let r = run_bin(&[
        "calibrate-camera",
        "--observations",
        ps(&obs),
        "--cage",
        ps(&cage),
        "--out",
        ps(&out),
    ]);
    assert!(r.status.success());
    let stdout = String::from_utf8_lossy(&r.stdout);
    assert!(stdout.contains("projection sigma at infinity"), "{stdout}");
    let cal = read_json(&out.join("calibration.json"));
    let skipped = cal["input"]["skipped"].as_array().expect("skipped");
    assert_eq!(skipped.len(), 1, "{skipped:?}");
    assert!(skipped[0]["reason"]
        .as_str()
        .expect("reason")
        .contains("0 cage targets"));
    let pu = cal["projection_uncertainty"]
        .as_array()
        .expect("uncertainty");
    assert_eq!(pu.len(), 2);
    assert!(pu[0]["distance_m"].is_null());
    let wd = pu[1]["distance_m"].as_f64().expect("working distance");
    assert!(wd > 1.0 && wd < 10.0, "working distance {wd}");
    for u in pu {
        let c = u["centre_sigma_px"].as_f64().expect("centre");
        let m = u["max_sigma_px"].as_f64().expect("max");
        assert!(c > 0.0 && c < m, "centre {c}, max {m}");
        let grid = &u["grid"]["sigma_px"];
        assert_eq!(grid.as_array().expect("rows").len(), 11);
        assert_eq!(grid[0].as_array().expect("cols").len(), 16);
    }
    let rep = read_json(&out.join("report.json"));
    let items = rep["summary"]["items"].as_array().expect("items");
    assert!(
        items.iter().any(|i| i["name"]
            .as_str()
            .is_some_and(|n| n.contains("Projection sigma"))),
        "{items:?}"
    );

    // Non-convergence: exit 1, the last state written and flagged.
    let out1 = d.join("cal1");
    let r = run_bin(&[
        "calibrate-camera",
        "--observations",
        ps(&obs),
        "--cage",
        ps(&cage),
        "--out",
        ps(&out1),
        "--max-iterations",
        "1",
    ]);
    assert_eq!(r.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&r.stdout).contains("NOT converged"));
    let cal1 = read_json(&out1.join("calibration.json"));
    assert_eq!(cal1["solver"]["converged"], false);
    assert!(cal1["solver"]["message"]
        .as_str()
        .expect("message")
        .contains("maximum number of iterations"));
    assert_eq!(cal1["solver"]["iterations"], 1);
    assert!(out1.join("camera.yml").exists() && out1.join("report.html").exists());
    assert_eq!(
        read_json(&out1.join("report.json"))["summary"]["converged"],
        false
    );

    // NaN in the cage.
    let text = std::fs::read_to_string(&cage).expect("cage");
    let bad_cage = d.join("bad_cage.toml");
    let mut replaced = false;
    let bad: String = text
        .lines()
        .map(|l| {
            if !replaced && l.trim_start().starts_with("xyz_m") {
                replaced = true;
                "xyz_m = [nan, 0.0, 0.0]".to_string()
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    assert!(replaced, "no xyz_m line in the cage file");
    std::fs::write(&bad_cage, bad).expect("write");
    let r = run_bin(&[
        "calibrate-camera",
        "--observations",
        ps(&obs),
        "--cage",
        ps(&bad_cage),
        "--out",
        ps(&d.join("cal2")),
    ]);
    assert_eq!(r.status.code(), Some(2));
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        err.contains("bad_cage.toml") && err.contains("xyz_m"),
        "{err}"
    );
    assert!(!d.join("cal2").join("calibration.json").exists());
}
