//! Tests: adjust (generic least squares, statistics, BAL).
#![allow(clippy::needless_range_loop)]

use boresight::adjust::bal::{BalError, BalProblem, SnavelyResidual};
use boresight::adjust::{
    data_snooping, solve, statistics, BlockId, Jacobians, LinearSolverType, Loss, Problem,
    Residual, Sigma, SnoopingOptions, SolverOptions, StatisticsOptions, TerminationType,
};
use std::path::PathBuf;

fn bal_path(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/bal")
        .join(name)
}

/// Deterministic pseudo-random numbers (xorshift64*), with Gaussian samples (Box–Muller).
struct Rng(u64);
impl Rng {
    fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        ((self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    fn gauss(&mut self) -> f64 {
        let (u, v) = (self.uniform(), self.uniform());
        (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
    }
}

// ---------------------------------------------------------------- BAL

fn relative(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

#[test]
fn bal_initial_costs_match_published() {
    // Published by Ceres (16-22106) and third parties (21-11315); 49-7776 computed by an
    // independent Python evaluation (tests/data/bal/README.md).
    for (name, expected) in [
        ("problem-16-22106-pre.txt.bz2", 4.185660e6),
        ("problem-21-11315-pre.txt.bz2", 4.413239e6),
        ("problem-49-7776-pre.txt.bz2", 8.509125e5),
    ] {
        let bal = BalProblem::read(&bal_path(name)).unwrap();
        let (p, _, _) = bal.to_problem().unwrap();
        let c = p.cost().unwrap();
        assert!(
            relative(c, expected) < 1e-6,
            "{name}: {c:e} vs {expected:e}"
        );
    }
}

fn solve_bal(name: &str, ceres_final: f64) {
    let bal = BalProblem::read(&bal_path(name)).unwrap();
    let (mut p, _, _) = bal.to_problem().unwrap();
    let sol = solve(&mut p, &SolverOptions::default()).unwrap();
    let s = &sol.summary;
    eprintln!(
        "{name}: {:e} -> {:e} in {} iterations, {:.2} s ({:?})",
        s.initial_cost, s.final_cost, s.iterations, s.total_time_s, s.message
    );
    assert!(s.converged(), "{}", s.message);
    assert!(
        relative(s.final_cost, ceres_final) < 1e-3,
        "{name}: final {:e} vs Ceres {:e}",
        s.final_cost,
        ceres_final
    );
    // The returned state is the one whose cost is reported.
    assert!(relative(p.cost().unwrap(), s.final_cost) < 1e-12);
}

#[test]
fn bal_16_22106_reaches_ceres_cost() {
    solve_bal("problem-16-22106-pre.txt.bz2", 1.803390e4);
}

#[test]
fn bal_21_11315_reaches_ceres_cost() {
    solve_bal("problem-21-11315-pre.txt.bz2", 3.037865e4);
}

#[test]
fn bal_49_7776_reaches_ceres_cost() {
    solve_bal("problem-49-7776-pre.txt.bz2", 1.334432e4);
}

#[test]
fn bal_reader_errors_name_the_line() {
    let path = PathBuf::from("bad.txt");
    let text = "1 1 1\n0 0 1.0 2.0\n1\n2\n3\n4\n5\n6\n7\nx\n9\n1\n2\n3\n";
    match BalProblem::parse(text, &path) {
        Err(BalError::Parse { line, .. }) => assert_eq!(line, 10),
        other => panic!("expected a parse error, got {other:?}"),
    }
    let text = "1 1 1\n0 3 1.0 2.0\n";
    match BalProblem::parse(text, &path) {
        Err(BalError::Index { line, what, .. }) => {
            assert_eq!(line, 2);
            assert_eq!(what, "point");
        }
        other => panic!("expected an index error, got {other:?}"),
    }
    let text = "1 1 1\n0 0 1.0 2.0\n1\n2\n";
    assert!(matches!(
        BalProblem::parse(text, &path),
        Err(BalError::Parse { line: 4, .. })
    ));
    assert!(matches!(
        BalProblem::read(&bal_path("does-not-exist.txt")),
        Err(BalError::Io { .. })
    ));
}

/// Central finite differences of a residual's Jacobian blocks.
fn check_jacobian(res: &dyn Residual, params: &[Vec<f64>], tol: f64) {
    let sizes = res.block_sizes();
    let m = res.num_residuals();
    let refs: Vec<&[f64]> = params.iter().map(|v| v.as_slice()).collect();
    let mut r0 = vec![0.0; m];
    let mut jbuf = vec![0.0; m * sizes.iter().sum::<usize>()];
    {
        let mut j = Jacobians::new(&mut jbuf, &sizes, m).unwrap();
        assert!(res.evaluate(&refs, &mut r0, Some(&mut j)));
    }
    let mut off = 0;
    for (k, &n) in sizes.iter().enumerate() {
        for c in 0..n {
            let h = 1e-6 * (1.0 + params[k][c].abs());
            let mut plus = params.to_vec();
            plus[k][c] += h;
            let mut minus = params.to_vec();
            minus[k][c] -= h;
            let (mut rp, mut rm) = (vec![0.0; m], vec![0.0; m]);
            let pr: Vec<&[f64]> = plus.iter().map(|v| v.as_slice()).collect();
            let mr: Vec<&[f64]> = minus.iter().map(|v| v.as_slice()).collect();
            assert!(res.evaluate(&pr, &mut rp, None));
            assert!(res.evaluate(&mr, &mut rm, None));
            for i in 0..m {
                let fd = (rp[i] - rm[i]) / (2.0 * h);
                let an = jbuf[off + i * n + c];
                assert!(
                    (fd - an).abs() <= tol * (1.0 + fd.abs()),
                    "block {k} row {i} col {c}: analytic {an} vs fd {fd}"
                );
            }
        }
        off += m * n;
    }
}

#[test]
fn snavely_jacobian_matches_finite_differences() {
    let mut rng = Rng(7);
    for trial in 0..50 {
        // Include tiny rotations (first-order branch) in some trials.
        let rs = if trial % 10 == 0 { 1e-9 } else { 0.5 };
        let cam = vec![
            rs * rng.gauss(),
            rs * rng.gauss(),
            rs * rng.gauss(),
            rng.gauss(),
            rng.gauss(),
            -10.0 + rng.gauss(),
            500.0 + 100.0 * rng.uniform(),
            -0.1 * rng.uniform(),
            0.01 * rng.uniform(),
        ];
        let pt = vec![rng.gauss(), rng.gauss(), rng.gauss()];
        let res = SnavelyResidual {
            observed: [1.0, -2.0],
        };
        check_jacobian(&res, &[cam, pt], 1e-5);
    }
}

#[test]
fn distance_and_prior_jacobians_match_finite_differences() {
    let d = boresight::adjust::Distance { distance: 2.0 };
    check_jacobian(&d, &[vec![1.0, 2.0, 3.0], vec![-1.0, 0.5, 2.0]], 1e-6);
    let p = boresight::adjust::Prior {
        block_size: 4,
        indices: vec![3, 1],
        values: vec![1.0, 2.0],
    };
    check_jacobian(&p, &[vec![0.1, 0.2, 0.3, 0.4]], 1e-8);
}

// ---------------------------------------------------------------- synthetic problems

/// Trilateration network: beacons (non-point blocks with priors = control) and unknown points
/// (point blocks) observed by distances. Generic: no camera involved.
struct Network {
    beacons_true: Vec<[f64; 3]>,
    points_true: Vec<[f64; 3]>,
    sigma_d: f64,
    sigma_b: f64,
}

fn network() -> Network {
    let mut beacons_true = vec![];
    // Five beacons: no two are diametrically opposite (which would make the distances to a
    // central point indistinguishable for data snooping).
    for i in 0..5 {
        let a = i as f64 * 2.0 * std::f64::consts::PI / 5.0;
        beacons_true.push([
            10.0 * a.cos(),
            10.0 * a.sin(),
            if i % 2 == 0 { 0.0 } else { 4.0 },
        ]);
    }
    let mut points_true = vec![];
    for i in 0..20 {
        let t = i as f64;
        points_true.push([3.0 * (0.7 * t).cos(), 3.0 * (0.9 * t).sin(), 1.0 + 0.1 * t]);
    }
    Network {
        beacons_true,
        points_true,
        sigma_d: 0.01,
        sigma_b: 0.005,
    }
}

fn dist(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

type NetworkProblem = (
    Problem,
    Vec<BlockId>,
    Vec<BlockId>,
    Vec<((usize, usize), boresight::adjust::ResidualId)>,
);

/// Builds the noisy network problem; returns the problem, beacon and point handles and the
/// distance residual ids. `blunder` adds a gross error to one distance.
fn build_network(
    n: &Network,
    rng: &mut Rng,
    blunder: Option<(usize, usize, f64)>,
) -> NetworkProblem {
    let mut p = Problem::new();
    let mut beacons = vec![];
    for b in &n.beacons_true {
        let obs: Vec<f64> = b.iter().map(|x| x + n.sigma_b * rng.gauss()).collect();
        let id = p.add_block(vec![obs[0] + 0.01, obs[1] - 0.02, obs[2] + 0.03]);
        p.add_prior(id, &[0, 1, 2], &obs, &[n.sigma_b; 3]).unwrap();
        beacons.push(id);
    }
    let points: Vec<BlockId> = n
        .points_true
        .iter()
        .map(|x| p.add_point_block(vec![x[0] + 0.3, x[1] - 0.2, x[2] + 0.25]))
        .collect();
    let mut ids = vec![];
    for (i, b) in n.beacons_true.iter().enumerate() {
        for (j, x) in n.points_true.iter().enumerate() {
            let mut d = dist(b, x) + n.sigma_d * rng.gauss();
            if let Some((bi, bj, e)) = blunder {
                if (bi, bj) == (i, j) {
                    d += e;
                }
            }
            let id = p.add_distance(beacons[i], points[j], d, n.sigma_d).unwrap();
            ids.push(((i, j), id));
        }
    }
    (p, beacons, points, ids)
}

#[test]
fn network_recovers_truth_with_sigma0_near_one() {
    let n = network();
    let mut rng = Rng(42);
    let (mut p, beacons, points, _) = build_network(&n, &mut rng, None);
    let sol = solve(&mut p, &SolverOptions::default()).unwrap();
    assert!(sol.summary.converged(), "{}", sol.summary.message);
    assert_eq!(sol.summary.num_eliminated_points, 20);
    let stats = statistics(&p, &StatisticsOptions::default()).unwrap();
    // 100 distances + 15 prior components − (15 + 60) unknowns.
    assert_eq!(stats.redundancy, 100 + 15 - 75);
    assert!((stats.sigma0 - 1.0).abs() < 0.25, "σ0 = {}", stats.sigma0);
    assert!(stats.chi2_passed);
    // Redundancy numbers add up to the redundancy.
    let total: f64 = stats.redundancy_numbers.iter().flat_map(|(_, r)| r).sum();
    assert!(
        (total - stats.redundancy as f64).abs() < 1e-6,
        "Σr = {total}"
    );
    for (k, b) in beacons.iter().enumerate() {
        let v = p.values(*b).unwrap();
        for c in 0..3 {
            assert!((v[c] - n.beacons_true[k][c]).abs() < 5.0 * n.sigma_b);
        }
    }
    for ((k, pt), (bid, sig)) in points.iter().enumerate().zip(&stats.point_sigmas) {
        assert_eq!(pt, bid);
        let v = p.values(*pt).unwrap();
        for c in 0..3 {
            assert!(
                (v[c] - n.points_true[k][c]).abs() < 5.0 * sig[c],
                "point {k} coord {c}"
            );
        }
    }
}

#[test]
fn network_covariance_matches_monte_carlo() {
    let n = network();
    let runs = 40;
    let mut errs_point = vec![];
    let mut errs_beacon = vec![];
    let mut predicted = None;
    for run in 0..runs {
        let mut rng = Rng(1000 + run);
        let (mut p, beacons, points, _) = build_network(&n, &mut rng, None);
        let sol = solve(&mut p, &SolverOptions::default()).unwrap();
        assert!(sol.summary.converged());
        errs_point.push(p.values(points[5]).unwrap()[2] - n.points_true[5][2]);
        errs_beacon.push(p.values(beacons[1]).unwrap()[0] - n.beacons_true[1][0]);
        if predicted.is_none() {
            let s = statistics(&p, &StatisticsOptions::default()).unwrap();
            let kb = s
                .parameters
                .iter()
                .position(|q| q.block == beacons[1] && q.index == 0)
                .unwrap();
            predicted = Some((s.point_sigmas[5].1[2], s.sigmas[kb]));
        }
    }
    let rms = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
    let (sp, sb) = predicted.unwrap();
    let (ep, eb) = (rms(&errs_point), rms(&errs_beacon));
    // 40 runs: the RMS of a Gaussian sample is within ±35 % with overwhelming probability.
    assert!(
        (ep / sp - 1.0).abs() < 0.35,
        "point: MC {ep} vs predicted {sp}"
    );
    assert!(
        (eb / sb - 1.0).abs() < 0.35,
        "beacon: MC {eb} vs predicted {sb}"
    );
}

/// A straight line y = a + b·t observed with σ, as one residual per observation over a
/// 2-parameter block: a linear problem whose covariance (AᵀA)⁻¹ is exact.
struct LinePoint {
    t: f64,
    y: f64,
}
impl Residual for LinePoint {
    fn num_residuals(&self) -> usize {
        1
    }
    fn block_sizes(&self) -> Vec<usize> {
        vec![2]
    }
    fn evaluate(&self, p: &[&[f64]], r: &mut [f64], j: Option<&mut Jacobians<'_>>) -> bool {
        r[0] = p[0][0] + p[0][1] * self.t - self.y;
        if let Some(j) = j {
            let b = j.block_mut(0).unwrap();
            b[0] = 1.0;
            b[1] = self.t;
        }
        true
    }
}

#[test]
fn linear_problem_covariance_is_exact() {
    let ts: Vec<f64> = (0..10).map(|i| i as f64 * 0.5).collect();
    let sigma = 0.2;
    let mut p = Problem::new();
    let line = p.add_block(vec![0.0, 0.0]);
    let mut rng = Rng(3);
    for &t in &ts {
        let y = 1.0 + 2.0 * t + sigma * rng.gauss();
        p.add_residual(LinePoint { t, y }, &[line], Sigma::Uniform(sigma), None)
            .unwrap();
    }
    solve(&mut p, &SolverOptions::default()).unwrap();
    let s = statistics(&p, &StatisticsOptions::default()).unwrap();
    // (AᵀWA)⁻¹ by hand.
    let w = 1.0 / (sigma * sigma);
    let (s0, s1, s2) = (
        w * ts.len() as f64,
        w * ts.iter().sum::<f64>(),
        w * ts.iter().map(|t| t * t).sum::<f64>(),
    );
    let det = s0 * s2 - s1 * s1;
    let expected = [s2 / det, -s1 / det, -s1 / det, s0 / det];
    for k in 0..4 {
        assert!((s.cofactor[k] - expected[k]).abs() < 1e-10 * expected[0].abs());
    }
    // a and b are strongly (negatively) correlated here: ρ = −s1/√(s0 s2).
    let rho = -s1 / (s0 * s2).sqrt();
    assert!(rho < -0.8);
    let listed = s
        .high_correlations
        .iter()
        .any(|c| (c.rho - rho).abs() < 1e-9);
    assert_eq!(listed, rho.abs() > 0.9);
    assert_eq!(s.redundancy, 8);
}

#[test]
fn robust_losses_reject_gross_outliers() {
    let ts: Vec<f64> = (0..40).map(|i| i as f64 * 0.25).collect();
    let mut rng = Rng(11);
    let obs: Vec<(f64, f64)> = ts
        .iter()
        .enumerate()
        .map(|(i, &t)| {
            let mut y = 1.0 + 2.0 * t + 0.1 * rng.gauss();
            if i % 8 == 3 {
                y += 30.0; // 5 gross outliers of 300 σ
            }
            (t, y)
        })
        .collect();
    let fit = |loss: Option<Loss>| {
        let mut p = Problem::new();
        let line = p.add_block(vec![0.0, 0.0]);
        for &(t, y) in &obs {
            p.add_residual(LinePoint { t, y }, &[line], Sigma::Uniform(0.1), loss)
                .unwrap();
        }
        let sol = solve(&mut p, &SolverOptions::default()).unwrap();
        assert!(sol.summary.converged(), "{}", sol.summary.message);
        let v = p.values(line).unwrap().to_vec();
        ((v[0] - 1.0).abs()).max((v[1] - 2.0).abs())
    };
    let l2 = fit(None);
    let huber = fit(Some(Loss::Huber { a: 2.0 }));
    let cauchy = fit(Some(Loss::Cauchy { a: 2.0 }));
    assert!(l2 > 1.0, "L2 error {l2}");
    assert!(huber < 0.3, "Huber error {huber}");
    assert!(cauchy < 0.1, "Cauchy error {cauchy}");
}

#[test]
fn data_snooping_finds_injected_blunder() {
    let n = network();
    let mut rng = Rng(5);
    let (mut p, _, _, ids) = build_network(&n, &mut rng, Some((2, 7, 0.2))); // 20 σ
    let report = data_snooping(&mut p, &SnoopingOptions::default()).unwrap();
    let target = ids.iter().find(|(k, _)| *k == (2, 7)).unwrap().1;
    assert!(!report.rejected.is_empty());
    assert_eq!(report.rejected[0].residual, target);
    assert!(report.rejected.len() <= 3, "{:?}", report.rejected);
    assert!(!p.is_residual_active(target));
    assert!(report.max_w <= 3.29);
    assert!((report.statistics.sigma0 - 1.0).abs() < 0.3);
}

#[test]
fn sparse_and_dense_reduced_solvers_agree() {
    let n = network();
    let mut results = vec![];
    for ls in [LinearSolverType::DenseSchur, LinearSolverType::SparseSchur] {
        let mut rng = Rng(9);
        let (mut p, beacons, points, _) = build_network(&n, &mut rng, None);
        let sol = solve(
            &mut p,
            &SolverOptions {
                linear_solver: ls,
                ..SolverOptions::default()
            },
        )
        .unwrap();
        assert_eq!(sol.summary.linear_solver_used, ls);
        assert!(sol.summary.converged());
        let mut v: Vec<f64> = vec![];
        for b in beacons.iter().chain(&points) {
            v.extend(p.values(*b).unwrap());
        }
        results.push((sol.summary.final_cost, v));
    }
    assert!(relative(results[0].0, results[1].0) < 1e-10);
    for (a, b) in results[0].1.iter().zip(&results[1].1) {
        assert!((a - b).abs() < 1e-9);
    }
}

#[test]
fn fixed_parameters_and_constant_blocks_do_not_move() {
    let n = network();
    let mut rng = Rng(21);
    let (mut p, beacons, points, _) = build_network(&n, &mut rng, None);
    let b0 = p.values(beacons[0]).unwrap().to_vec();
    let pt = p.values(points[3]).unwrap().to_vec();
    p.set_constant(beacons[0], true).unwrap();
    p.fix_parameters(points[3], &[1]).unwrap();
    assert!(p.fix_parameters(points[3], &[3]).is_err());
    let sol = solve(&mut p, &SolverOptions::default()).unwrap();
    assert!(sol.summary.converged());
    assert_eq!(p.values(beacons[0]).unwrap(), b0.as_slice());
    let after = p.values(points[3]).unwrap();
    assert_eq!(after[1], pt[1]);
    assert!(
        (after[0] - pt[0]).abs() > 1e-3,
        "free coordinates still move"
    );
    let s = statistics(&p, &StatisticsOptions::default()).unwrap();
    assert_eq!(s.unknowns, 12 + 60 - 1);
    let sig = &s.point_sigmas[3].1;
    assert_eq!(sig[1], 0.0);
}

#[test]
fn non_converged_solve_returns_last_state() {
    let bal = BalProblem::read(&bal_path("problem-49-7776-pre.txt.bz2")).unwrap();
    let (mut p, _, _) = bal.to_problem().unwrap();
    let sol = solve(
        &mut p,
        &SolverOptions {
            max_iterations: 2,
            ..SolverOptions::default()
        },
    )
    .unwrap();
    let s = &sol.summary;
    assert_eq!(s.termination, TerminationType::NoConvergence);
    assert!(s.message.contains("maximum number of iterations"));
    assert_eq!(s.iterations, 2);
    assert_eq!(s.log.len(), 3);
    assert!(s.final_cost < s.initial_cost);
    assert!(relative(p.cost().unwrap(), s.final_cost) < 1e-12);
}

#[test]
fn solver_options_validate_themselves() {
    assert!(SolverOptions::default().validate().is_ok());
    let bad = [
        SolverOptions {
            function_tolerance: -1.0,
            ..SolverOptions::default()
        },
        SolverOptions {
            num_threads: Some(0),
            ..SolverOptions::default()
        },
        SolverOptions {
            min_relative_decrease: 1.5,
            ..SolverOptions::default()
        },
        SolverOptions {
            initial_trust_region_radius: f64::NAN,
            ..SolverOptions::default()
        },
    ];
    let mut p = Problem::new();
    let x = p.add_block(vec![0.0]);
    p.add_prior(x, &[0], &[1.0], &[1.0]).unwrap();
    for o in bad {
        assert!(o.validate().is_err());
        assert!(solve(&mut p, &o).is_err());
    }
    assert!(p
        .add_residual(LinePoint { t: 0.0, y: 0.0 }, &[x], Sigma::Unit, None)
        .is_err()); // block size 1 ≠ 2
    assert!(p.add_prior(x, &[0], &[1.0], &[0.0]).is_err()); // σ = 0
    assert!(Loss::Huber { a: -1.0 }.validate().is_err());
}

#[test]
fn scale_bar_between_points_keeps_them_in_the_reduced_system() {
    let n = network();
    let mut rng = Rng(31);
    let (mut p, _, points, _) = build_network(&n, &mut rng, None);
    let d = dist(&n.points_true[0], &n.points_true[1]);
    p.add_distance(points[0], points[1], d, 1e-4).unwrap();
    let sol = solve(&mut p, &SolverOptions::default()).unwrap();
    assert!(sol.summary.converged());
    // The two points of the scale bar are no longer eliminated.
    assert_eq!(sol.summary.num_eliminated_points, 18);
    assert_eq!(sol.summary.reduced_system_size, 15 + 6);
    let a: Vec<f64> = p.values(points[0]).unwrap().to_vec();
    let b: Vec<f64> = p.values(points[1]).unwrap().to_vec();
    let got = dist(&[a[0], a[1], a[2]], &[b[0], b[1], b[2]]);
    assert!((got - d).abs() < 5e-4, "scale bar {got} vs {d}");
    // Same solution as the sparse path.
    let s = statistics(&p, &StatisticsOptions::default()).unwrap();
    assert_eq!(s.redundancy, 100 + 15 + 1 - 75);
}

#[test]
fn two_priors_on_one_parameter_give_their_mean() {
    // No point block at all: the reduced system is the whole problem.
    let mut p = Problem::new();
    let x = p.add_block(vec![0.0]);
    p.add_prior(x, &[0], &[1.0], &[1.0]).unwrap();
    p.add_prior(x, &[0], &[3.0], &[1.0]).unwrap();
    let sol = solve(&mut p, &SolverOptions::default()).unwrap();
    let v = p.values(x).unwrap()[0];
    // Converges by the function tolerance (1e-6 relative), so x is within ~1e-8 of 2.
    assert!((v - 2.0).abs() < 1e-6, "x = {v}, {:#?}", sol.summary);
    assert!(sol.summary.converged());
    assert!((sol.summary.final_cost - 1.0).abs() < 1e-9);
}

#[test]
fn bal_command_prints_json_and_exit_codes() {
    let exe = env!("CARGO_BIN_EXE_boresight");
    let out = std::process::Command::new(exe)
        .args(["bal", "--json", "--threads", "1", "--max-iterations", "2"])
        .arg(bal_path("problem-49-7776-pre.txt.bz2"))
        .output()
        .unwrap();
    // Not converged in 2 iterations: exit code 1, JSON still printed.
    assert_eq!(out.status.code(), Some(1));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(relative(v["initial_cost"].as_f64().unwrap(), 8.509125e5) < 1e-6);
    assert!(v["final_cost"].as_f64().unwrap() < 8.509125e5);
    assert_eq!(v["iterations"].as_u64(), Some(2));
    assert!(v["time_s"].as_f64().unwrap() > 0.0);
    assert_eq!(v["termination"], "no_convergence");
    // A bad file: exit code 2 and the line number in the message.
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.txt");
    std::fs::write(&bad, "1 1 1\n0 0 1.0 2.0\n1\n2\nfoo\n").unwrap();
    let out = std::process::Command::new(exe)
        .args(["bal"])
        .arg(&bad)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.txt:5"), "{err}");
}

#[test]
fn loss_derivatives_match_finite_differences() {
    for loss in [Loss::Huber { a: 1.5 }, Loss::Cauchy { a: 0.7 }] {
        for &s in &[0.01, 0.5, 1.0, 2.0, 2.3, 10.0, 100.0] {
            let [rho, d1, d2] = loss.evaluate(s);
            let h = 1e-6 * s;
            let [rp, d1p, _] = loss.evaluate(s + h);
            let [rm, d1m, _] = loss.evaluate(s - h);
            assert!(
                ((rp - rm) / (2.0 * h) - d1).abs() < 1e-6,
                "{loss:?} ρ' at {s}"
            );
            assert!(
                ((d1p - d1m) / (2.0 * h) - d2).abs() < 1e-5,
                "{loss:?} ρ'' at {s}"
            );
            assert!(rho <= s + 1e-12, "robust losses never exceed the quadratic");
        }
        assert_eq!(loss.evaluate(0.0)[0], 0.0);
        assert_eq!(loss.evaluate(0.0)[1], 1.0);
    }
}

#[test]
fn iteration_observer_sees_every_log_line_as_it_happens() {
    use boresight::adjust::IterationObserver;
    use std::sync::{Arc, Mutex};
    let n = network();
    let mut rng = Rng(7);
    let (mut p, _, _, _) = build_network(&n, &mut rng, None);
    let seen: Arc<Mutex<Vec<(usize, f64, bool)>>> = Arc::default();
    let sink = Arc::clone(&seen);
    let options = SolverOptions {
        observer: IterationObserver::new(move |it| {
            sink.lock()
                .unwrap()
                .push((it.iteration, it.cost, it.step_accepted));
        }),
        ..SolverOptions::default()
    };
    let sol = solve(&mut p, &options).unwrap();
    assert!(sol.summary.converged(), "{}", sol.summary.message);
    let seen = seen.lock().unwrap().clone();
    let log: Vec<(usize, f64, bool)> = sol
        .summary
        .log
        .iter()
        .map(|l| (l.iteration, l.cost, l.step_accepted))
        .collect();
    assert!(log.len() >= 3, "{log:?}");
    assert_eq!(seen, log);
    // The first line is the initial state, the costs never increase.
    assert_eq!(seen[0].0, 0);
    assert!(seen.windows(2).all(|w| w[1].1 <= w[0].1));
    // Without an observer the options still serialise (the callback is skipped).
    assert!(serde_json::to_string(&options)
        .unwrap()
        .contains("max_iterations"));
}
