//! Statistics after a solve: a-posteriori σ0 and its χ² test, covariance of the non-point
//! parameters, point σ, correlations, redundancy numbers; Baarda's data snooping.
//!
//! Assumptions (stated once): the model is linearised at the current parameters; residuals
//! are whitened by their a-priori σ so that, with a correct stochastic model, σ0 ≈ 1; for
//! residuals with a robust loss the loss-corrected (IRLS-weighted) Jacobian is used; priors
//! count as observations, so redundancy = observations − unknowns (+ the datum defect with
//! inner constraints; fixed and constant parameters are not unknowns). The datum must be
//! defined (fixing, priors or inner constraints, see [`super::datum`]): a singular normal
//! matrix is reported as [`AdjustError::Singular`] naming the parameters of the undetermined
//! direction.

use super::datum::{DatumPlan, Loc, NullSpace};
use super::error::AdjustError;
use super::problem::{BlockId, Problem, ResidualId};
use super::schur::{inv_spd, Role, Structure, System};
use super::solver::{evaluate, new_evals, solve, Solution, SolverOptions};
use super::summary::LinearSolverType;
use faer::{Mat, Side};
use rayon::prelude::*;

/// Options of [`statistics`].
#[derive(Clone, Debug)]
pub struct StatisticsOptions {
    /// Significance level of the two-sided χ² test of σ0. Default 0.05.
    pub alpha: f64,
    /// Correlations with |ρ| above this are listed. Default 0.9.
    pub correlation_threshold: f64,
    /// Compute per-point σ (Schur complement). Default true.
    pub point_sigmas: bool,
    /// Compute redundancy numbers of every residual component. Default true.
    pub redundancy_numbers: bool,
    /// Refuse a dense covariance larger than this many non-point parameters. Default 5000.
    pub max_dense_parameters: usize,
    /// A parameter whose variance inflation S_ii·(S⁻¹)_ii (1 for a parameter uncorrelated
    /// with all others, 1/(1 − R²) in general; independent of units) exceeds this makes the
    /// reduced system numerically singular ([`AdjustError::Singular`]). Default 1e10
    /// (|ρ| ≈ 1 − 5e-11 with the best combination of the others).
    pub max_variance_inflation: f64,
}

impl Default for StatisticsOptions {
    fn default() -> Self {
        StatisticsOptions {
            alpha: 0.05,
            correlation_threshold: 0.9,
            point_sigmas: true,
            redundancy_numbers: true,
            max_dense_parameters: 5000,
            max_variance_inflation: 1e10,
        }
    }
}

/// A scalar parameter: block and index inside the block.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub struct ParamRef {
    /// The block.
    pub block: BlockId,
    /// Index inside the block.
    pub index: usize,
}

/// A correlation |ρ| above the threshold.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct Correlation {
    /// First parameter.
    pub a: ParamRef,
    /// Second parameter.
    pub b: ParamRef,
    /// Correlation coefficient.
    pub rho: f64,
}

/// Result of [`statistics`].
#[derive(Clone, Debug, serde::Serialize)]
pub struct Statistics {
    /// Number of active residual components (observations, priors included).
    pub observations: usize,
    /// Free unknowns.
    pub unknowns: usize,
    /// Datum defect d fixed by inner constraints (0 without them).
    pub datum_defect: usize,
    /// Redundancy = observations − unknowns + datum defect.
    pub redundancy: usize,
    /// Σ‖r/σ‖² (weighted sum of squares, without loss).
    pub weighted_sum_of_squares: f64,
    /// A-posteriori σ0 = sqrt(Σ‖r/σ‖² / redundancy) (unitless; ≈ 1 for correct σ).
    pub sigma0: f64,
    /// Lower and upper bounds of the two-sided χ² acceptance region for Σ‖r/σ‖².
    pub chi2_bounds: [f64; 2],
    /// Whether Σ‖r/σ‖² lies inside the acceptance region (σ0 compatible with 1).
    pub chi2_passed: bool,
    /// The free non-point parameters, in the order of `covariance`.
    pub parameters: Vec<ParamRef>,
    /// A-priori cofactor matrix Q = (JᵀJ)⁻¹ of `parameters` (row-major), in parameter units².
    /// Multiply by σ0² for the a-posteriori covariance.
    pub cofactor: Vec<f64>,
    /// A-priori σ of `parameters` (sqrt of the diagonal of Q).
    pub sigmas: Vec<f64>,
    /// A-priori σ of each coordinate of each point block (empty if not requested).
    pub point_sigmas: Vec<(BlockId, Vec<f64>)>,
    /// Correlations of `parameters` with |ρ| > threshold.
    pub high_correlations: Vec<Correlation>,
    /// Redundancy numbers rᵢ = 1 − (J Q Jᵀ)ᵢᵢ per active residual block and component.
    pub redundancy_numbers: Vec<(ResidualId, Vec<f64>)>,
}

/// ln Γ(x) (Lanczos).
fn ln_gamma(x: f64) -> f64 {
    const G: [f64; 6] = [
        76.180_091_729_471_46,
        -86.505_320_329_416_77,
        24.014_098_240_830_91,
        -1.231_739_572_450_155,
        0.001_208_650_973_866_179,
        -0.000_005_395_239_384_953,
    ];
    let mut y = x;
    let tmp = x + 5.5;
    let tmp = tmp - (x + 0.5) * tmp.ln();
    let mut ser = 1.000_000_000_190_015;
    for g in G {
        y += 1.0;
        ser += g / y;
    }
    -tmp + (2.506_628_274_631_000_5 * ser / x).ln()
}

/// Regularised lower incomplete gamma P(a, x).
fn gamma_p(a: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if x < a + 1.0 {
        let (mut sum, mut del, mut ap) = (1.0 / a, 1.0 / a, a);
        for _ in 0..10_000 {
            ap += 1.0;
            del *= x / ap;
            sum += del;
            if del.abs() < sum.abs() * 1e-15 {
                break;
            }
        }
        (sum.ln() - x + a * x.ln() - ln_gamma(a)).exp()
    } else {
        let tiny = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / tiny;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..10_000 {
            let an = -(i as f64) * (i as f64 - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < tiny {
                d = tiny;
            }
            c = b + an / c;
            if c.abs() < tiny {
                c = tiny;
            }
            d = 1.0 / d;
            let del = d * c;
            h *= del;
            if (del - 1.0).abs() < 1e-15 {
                break;
            }
        }
        1.0 - (-x + a * x.ln() - ln_gamma(a)).exp() * h
    }
}

/// CDF of the χ² distribution with `k` degrees of freedom.
#[must_use]
pub fn chi2_cdf(x: f64, k: usize) -> f64 {
    gamma_p(k as f64 / 2.0, x / 2.0)
}

/// Quantile of the χ² distribution with `k` degrees of freedom (bisection on the CDF).
#[must_use]
pub fn chi2_quantile(p: f64, k: usize) -> f64 {
    let kf = k as f64;
    let (mut lo, mut hi) = (0.0, kf + 100.0 * (2.0 * kf).sqrt() + 100.0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if chi2_cdf(mid, k) < p {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// Computes σ0, the χ² test, the cofactor matrix of the non-point parameters, point σ,
/// high correlations and redundancy numbers at the problem's current parameters (normally
/// right after [`solve`]).
///
/// # Errors
/// [`AdjustError::InitialEvaluation`] if a residual cannot be evaluated,
/// [`AdjustError::NoRedundancy`], [`AdjustError::Singular`] for a datum defect or unobserved
/// parameters, [`AdjustError::InvalidOption`] if the dense covariance would be too large.
pub fn statistics(problem: &Problem, o: &StatisticsOptions) -> Result<Statistics, AdjustError> {
    let mut st = Structure::new(problem);
    let plan = match &problem.datum {
        Some(ic) => {
            let plan = DatumPlan::new(problem, &st, ic)?;
            plan.hold(&mut st);
            Some(plan)
        }
        None => None,
    };
    if st.nc > o.max_dense_parameters {
        return Err(AdjustError::InvalidOption {
            field: "max_dense_parameters",
            reason: format!("{} non-point parameters exceed the limit", st.nc),
        });
    }
    let mut ev = new_evals(problem, &st);
    let vals: Vec<&[f64]> = problem.blocks.iter().map(|b| b.values.as_slice()).collect();
    evaluate(problem, &st, &vals, Some(&mut ev))
        .map_err(|residual| AdjustError::InitialEvaluation { residual })?;
    // Whitened residuals without loss for σ0.
    let mut wss = 0.0;
    for &r in &st.active {
        let w = problem
            .whitened_residual(ResidualId(r))
            .ok_or(AdjustError::InitialEvaluation { residual: r })?;
        wss += w.iter().map(|x| x * x).sum::<f64>();
    }
    let observations = st.num_residual_components;
    let defect = plan.as_ref().map_or(0, |p| p.d);
    let unknowns = st
        .cam_fixed
        .iter()
        .chain(&st.pt_fixed)
        .filter(|&&f| !f)
        .count();
    if observations + defect <= unknowns {
        return Err(AdjustError::NoRedundancy {
            observations,
            unknowns: unknowns - defect,
        });
    }
    let redundancy = observations + defect - unknowns;
    let sigma0 = (wss / redundancy as f64).sqrt();
    let chi2_bounds = [
        chi2_quantile(o.alpha / 2.0, redundancy),
        chi2_quantile(1.0 - o.alpha / 2.0, redundancy),
    ];
    let chi2_passed = wss >= chi2_bounds[0] && wss <= chi2_bounds[1];

    let mut sys = System::new(&st, LinearSolverType::DenseSchur, usize::MAX, 1)?;
    sys.assemble(&st, &ev, false, 0.0, f64::INFINITY);
    let null_space = match &plan {
        Some(plan) => Some(plan.null_space(problem, &st, &mut sys)?),
        None => None,
    };
    // Points only: the reduced system is factorised below, Jacobi-scaled.
    if !sys.reduce(&st, 0.0) {
        return Err(AdjustError::Singular {
            reason: "a point block is not positive definite".into(),
            parameters: diagnose_points(&st, &sys),
        });
    }
    let nc = st.nc;
    let mut q = Mat::<f64>::zeros(nc, nc);
    if nc > 0 {
        // Jacobi-scaled inverse: S = D·S_s·D with D = sqrt(diag S), so that parameters of
        // very different units (px, m, rad) do not spoil the factorisation.
        let s_raw = sys.dense_s(&st);
        let mut s = s_raw.clone();
        let d: Vec<f64> = (0..nc)
            .map(|c| {
                let v = s[(c, c)];
                if v.is_finite() && v > 0.0 {
                    v.sqrt()
                } else {
                    1.0
                }
            })
            .collect();
        for c in 0..nc {
            for r in 0..nc {
                s[(r, c)] /= d[r] * d[c];
            }
        }
        let llt = s.llt(Side::Lower).map_err(|e| AdjustError::Singular {
            reason: format!("the reduced system is not positive definite: {e:?}"),
            parameters: diagnose_reduced(&st, &s_raw),
        })?;
        use faer::linalg::solvers::DenseSolveCore;
        q = llt.inverse();
        // Near-singular: the variance inflation S_ii·Q_ii (scale-free) of some parameter.
        let (worst, vif) = (0..nc)
            .filter(|&c| !st.cam_held[c])
            .map(|c| (c, s[(c, c)] * q[(c, c)]))
            .fold((usize::MAX, 0.0f64), |a, b| {
                if b.1 > a.1 || b.1.is_nan() {
                    b
                } else {
                    a
                }
            });
        if worst != usize::MAX && (vif.is_nan() || vif > o.max_variance_inflation) {
            return Err(AdjustError::Singular {
                reason: format!(
                    "the reduced system is numerically singular (variance inflation {vif:.1e} > {:.1e})",
                    o.max_variance_inflation
                ),
                parameters: diagnose_reduced(&st, &s_raw),
            });
        }
        for c in 0..nc {
            for r in 0..nc {
                q[(r, c)] /= d[r] * d[c];
            }
        }
        for c in 0..nc {
            if st.cam_held[c] {
                for k in 0..nc {
                    q[(c, k)] = 0.0;
                    q[(k, c)] = 0.0;
                }
            }
        }
    }
    // Point inverses V⁻¹ with held coordinates zeroed (they do not move).
    let vhat: Vec<Vec<f64>> = (0..st.pt_block.len())
        .map(|p| {
            let n = st.pt_size[p];
            let mut v = sys.vinv(&st, p).to_vec();
            for a in 0..n {
                if st.pt_held[st.pt_off[p] + a] {
                    for b in 0..n {
                        v[a * n + b] = 0.0;
                        v[b * n + a] = 0.0;
                    }
                }
            }
            v
        })
        .collect();
    // The inner-constraint datum: S-transformation of the minimal-constraint cofactors.
    let transform = null_space
        .as_ref()
        .map(|ns| DatumTransform::new(&st, &sys, &q, &vhat, ns));
    let q_out = match &transform {
        Some(t) => t.transform_cc(&q),
        None => q.clone(),
    };
    let mut parameters = vec![];
    let mut cols = vec![];
    for (k, &b) in st.cam_block.iter().enumerate() {
        for a in 0..st.cam_size[k] {
            if !st.cam_fixed[st.cam_off[k] + a] {
                parameters.push(ParamRef {
                    block: BlockId(b),
                    index: a,
                });
                cols.push(st.cam_off[k] + a);
            }
        }
    }
    let n = cols.len();
    let mut cofactor = vec![0.0; n * n];
    for (i, &ci) in cols.iter().enumerate() {
        for (j, &cj) in cols.iter().enumerate() {
            cofactor[i * n + j] = q_out[(ci, cj)];
        }
    }
    let sigmas: Vec<f64> = (0..n)
        .map(|i| cofactor[i * n + i].max(0.0).sqrt())
        .collect();
    let mut high_correlations = vec![];
    for i in 0..n {
        for j in i + 1..n {
            let rho = cofactor[i * n + j] / (sigmas[i] * sigmas[j]);
            if rho.abs() > o.correlation_threshold {
                high_correlations.push(Correlation {
                    a: parameters[i],
                    b: parameters[j],
                    rho,
                });
            }
        }
    }
    // Per point: Q_pp = V⁻¹ + Σ E_q Q_cc' E_q'ᵀ, Q_cp = −Σ Q_cc' E_q'ᵀ (minimal-constraint
    // cofactors; redundancy numbers are datum-invariant, the σ are transformed).
    let qref = &q;
    let sysr = &sys;
    let stref = &st;
    let vhat_ref = &vhat;
    let transform_ref = transform.as_ref();
    let qcc = |a: usize, b: usize| qref[(a, b)];
    let per_point: Vec<PointResult> = (0..st.pt_block.len())
        .into_par_iter()
        .map(|p| {
            let np = stref.pt_size[p];
            let vinv = &vhat_ref[p];
            let (q0, q1) = (stref.pt_pair_start[p], stref.pt_pair_start[p + 1]);
            // Q_cp for each pair (n_c × n_p).
            let mut qcp: Vec<Vec<f64>> = Vec::with_capacity(q1 - q0);
            for qa in q0..q1 {
                let ca = stref.pair_cam[qa];
                let (na, oa) = (stref.cam_size[ca], stref.cam_off[ca]);
                let mut m = vec![0.0; na * np];
                for qb in q0..q1 {
                    let cb = stref.pair_cam[qb];
                    let (nb, ob) = (stref.cam_size[cb], stref.cam_off[cb]);
                    let eb = sysr.e_of(stref, qb, np, nb);
                    for i in 0..na {
                        for k in 0..np {
                            let mut acc = 0.0;
                            for l in 0..nb {
                                acc += qcc(oa + i, ob + l) * eb[k * nb + l];
                            }
                            m[i * np + k] -= acc;
                        }
                    }
                }
                qcp.push(m);
            }
            // Q_pp = V⁻¹ − Σ_q E_q Q_cp(q).
            let mut qpp = vinv.clone();
            for (k, qa) in (q0..q1).enumerate() {
                let na = stref.cam_size[stref.pair_cam[qa]];
                let ea = sysr.e_of(stref, qa, np, na);
                for i in 0..np {
                    for j in 0..np {
                        let mut acc = 0.0;
                        for l in 0..na {
                            acc += ea[i * na + l] * qcp[k][l * np + j];
                        }
                        qpp[i * np + j] -= acc;
                    }
                }
            }
            let mut red = vec![];
            if o.redundancy_numbers {
                for &(r, sp) in &stref.pt_res[stref.pt_res_start[p]..stref.pt_res_start[p + 1]] {
                    red.push((
                        ResidualId(r),
                        residual_redundancy(stref, &ev.j[r], r, Some((sp, &qpp, &qcp, q0)), qref),
                    ));
                }
            }
            let qpp_out = match transform_ref {
                Some(t) => t.transform_pp(stref, sysr, p, &qpp, vinv),
                None => qpp,
            };
            let sig = (0..np)
                .map(|i| {
                    if stref.pt_fixed[stref.pt_off[p] + i] {
                        0.0
                    } else {
                        qpp_out[i * np + i].max(0.0).sqrt()
                    }
                })
                .collect();
            (sig, red)
        })
        .collect();
    let mut redundancy_numbers = vec![];
    let mut point_sigmas = vec![];
    for (p, (sig, red)) in per_point.into_iter().enumerate() {
        if o.point_sigmas {
            point_sigmas.push((BlockId(st.pt_block[p]), sig));
        }
        redundancy_numbers.extend(red);
    }
    if o.redundancy_numbers {
        for &r in &st.active {
            if st.slots[r]
                .iter()
                .all(|s| !matches!(s.role, Role::Point(_)))
            {
                redundancy_numbers.push((
                    ResidualId(r),
                    residual_redundancy(&st, &ev.j[r], r, None, &q),
                ));
            }
        }
        redundancy_numbers.sort_by_key(|(r, _)| *r);
    }
    Ok(Statistics {
        observations,
        unknowns,
        datum_defect: defect,
        redundancy,
        weighted_sum_of_squares: wss,
        sigma0,
        chi2_bounds,
        chi2_passed,
        parameters,
        cofactor,
        sigmas,
        point_sigmas,
        high_correlations,
        redundancy_numbers,
    })
}

/// The parameters of an undetermined direction after a failed [`System::solve`]: a point
/// block that is not positive definite, else the near-null direction of the reduced system.
pub(crate) fn diagnose(st: &Structure, sys: &System) -> Vec<ParamRef> {
    let p = diagnose_points(st, sys);
    if p.is_empty() {
        diagnose_reduced(st, &sys.dense_s(st))
    } else {
        p
    }
}

/// The first point block whose normal block is not positive definite, as its coordinate with
/// the smallest diagonal.
pub(crate) fn diagnose_points(st: &Structure, sys: &System) -> Vec<ParamRef> {
    for p in 0..st.pt_block.len() {
        let n = st.pt_size[p];
        let o = st.pt_off[p];
        let mut a = sys.v[st.v_off[p]..st.v_off[p] + n * n].to_vec();
        for i in 0..n {
            if st.pt_held[o + i] {
                for j in 0..n {
                    a[i * n + j] = 0.0;
                    a[j * n + i] = 0.0;
                }
                a[i * n + i] = 1.0;
            }
        }
        let diag: Vec<f64> = (0..n).map(|i| a[i * n + i]).collect();
        let mut out = vec![0.0; n * n];
        if !inv_spd(&mut a, n, &mut out) {
            let index = (0..n)
                .min_by(|&x, &y| diag[x].total_cmp(&diag[y]))
                .unwrap_or(0);
            return vec![ParamRef {
                block: BlockId(st.pt_block[p]),
                index,
            }];
        }
    }
    Vec::new()
}

/// The parameters of the (near-)null direction of the reduced system: the eigenvector of the
/// smallest eigenvalue of D^-½ S D^-½ (D = diag S), components ≥ 30 % of the largest, at most
/// 8, largest first. A parameter with a zero diagonal (unobserved) is reported alone.
pub(crate) fn diagnose_reduced(st: &Structure, s: &Mat<f64>) -> Vec<ParamRef> {
    let nc = st.nc;
    let param = |c: usize| -> ParamRef {
        let k = st.cam_off.partition_point(|&o| o <= c) - 1;
        ParamRef {
            block: BlockId(st.cam_block[k]),
            index: c - st.cam_off[k],
        }
    };
    if nc == 0 || nc > 2000 {
        return Vec::new();
    }
    let d: Vec<f64> = (0..nc).map(|i| s[(i, i)]).collect();
    if let Some(c) = (0..nc)
        .find(|&c| d[c].partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) && !st.cam_held[c])
    {
        return vec![param(c)];
    }
    let m = nalgebra::DMatrix::from_fn(nc, nc, |i, j| s[(i, j)] / (d[i] * d[j]).sqrt());
    let eig = m.symmetric_eigen();
    let Some(k) = (0..nc).min_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b])) else {
        return Vec::new();
    };
    let v = eig.eigenvectors.column(k);
    let vmax = v.iter().fold(0.0f64, |a, x| a.max(x.abs()));
    let mut idx: Vec<usize> = (0..nc)
        .filter(|&i| !st.cam_held[i] && v[i].abs() >= 0.3 * vmax)
        .collect();
    idx.sort_by(|&a, &b| v[b].abs().total_cmp(&v[a].abs()));
    idx.truncate(8);
    idx.into_iter().map(param).collect()
}

/// Baarda's S-transformation Q' = P Q Pᵀ, P = I − G A Eᵀ (A = (EᵀG)⁻¹), of the
/// minimal-constraint cofactors into the inner-constraint datum, evaluated through the Schur
/// complement (F_p = V_p⁻¹W_pᵀ, Q_cp = −Q_cc F_pᵀ, Q_pp' = δ V_p⁻¹ + F_p Q_cc F_p'ᵀ):
/// with H = Σ_p F_pᵀE_p and K = E_c − H, T = Q E has T_c = Q_cc K and
/// T_p = V_p⁻¹E_p − F_p T_c, and M = EᵀQE = KᵀQ_ccK + Σ_p E_pᵀV_p⁻¹E_p; then
/// Q' = Q − B Tᵀ − T Bᵀ + B M Bᵀ with B = G A.
struct DatumTransform {
    d: usize,
    /// B_c (nc × d, row-major), T_c (nc × d), M (d × d).
    bc: Vec<f64>,
    tc: Vec<f64>,
    m: Vec<f64>,
    /// B_p (np × d) and E_p (np × d), row-major.
    bp: Vec<f64>,
    ep: Vec<f64>,
}

impl DatumTransform {
    #[allow(clippy::needless_range_loop)]
    fn new(st: &Structure, sys: &System, q: &Mat<f64>, vhat: &[Vec<f64>], ns: &NullSpace) -> Self {
        let (nc, np, d) = (st.nc, st.np, ns.d);
        let mut ec = vec![0.0; nc * d];
        let mut ep = vec![0.0; np * d];
        for &(l, r) in &ns.e_rows {
            match l {
                Loc::Cam(i) => ec[i * d..(i + 1) * d].copy_from_slice(&r[..d]),
                Loc::Pt(i) => ep[i * d..(i + 1) * d].copy_from_slice(&r[..d]),
            }
        }
        // B = G A (the statistics system is unscaled).
        let mut bc = vec![0.0; nc * d];
        let mut bp = vec![0.0; np * d];
        for j in 0..d {
            for k in 0..d {
                let a = ns.a[k * d + j];
                for i in 0..nc {
                    bc[i * d + j] += ns.gc[k * nc + i] * a;
                }
                for i in 0..np {
                    bp[i * d + j] += ns.gp[k * np + i] * a;
                }
            }
        }
        // H = Σ_p F_pᵀ E_p, K = E_c − H.
        let mut kk = ec;
        let mut m = vec![0.0; d * d];
        for p in 0..st.pt_block.len() {
            let n = st.pt_size[p];
            let o = st.pt_off[p];
            for qi in st.pt_pair_start[p]..st.pt_pair_start[p + 1] {
                let c = st.pair_cam[qi];
                let (ncs, co) = (st.cam_size[c], st.cam_off[c]);
                let eq = sys.e_of(st, qi, n, ncs);
                for b in 0..ncs {
                    for k in 0..d {
                        let mut acc = 0.0;
                        for a in 0..n {
                            acc += eq[a * ncs + b] * ep[(o + a) * d + k];
                        }
                        kk[(co + b) * d + k] -= acc;
                    }
                }
            }
            // Σ_p E_pᵀ V_p⁻¹ E_p.
            let v = &vhat[p];
            for j in 0..d {
                for k in 0..d {
                    let mut acc = 0.0;
                    for a in 0..n {
                        for b in 0..n {
                            acc += ep[(o + a) * d + j] * v[a * n + b] * ep[(o + b) * d + k];
                        }
                    }
                    m[j * d + k] += acc;
                }
            }
        }
        let mut tc = vec![0.0; nc * d];
        for i in 0..nc {
            for l in 0..nc {
                let qil = q[(i, l)];
                if qil == 0.0 {
                    continue;
                }
                for k in 0..d {
                    tc[i * d + k] += qil * kk[l * d + k];
                }
            }
        }
        for j in 0..d {
            for k in 0..d {
                m[j * d + k] += (0..nc).map(|i| kk[i * d + j] * tc[i * d + k]).sum::<f64>();
            }
        }
        DatumTransform {
            d,
            bc,
            tc,
            m,
            bp,
            ep,
        }
    }

    /// Q'_cc = Q_cc − B_c T_cᵀ − T_c B_cᵀ + B_c M B_cᵀ.
    fn transform_cc(&self, q: &Mat<f64>) -> Mat<f64> {
        let d = self.d;
        let nc = q.nrows();
        let mut bm = vec![0.0; nc * d];
        for i in 0..nc {
            for k in 0..d {
                bm[i * d + k] = (0..d).map(|j| self.bc[i * d + j] * self.m[j * d + k]).sum();
            }
        }
        let mut out = q.clone();
        for i in 0..nc {
            for j in 0..nc {
                let mut acc = 0.0;
                for k in 0..d {
                    acc += -self.bc[i * d + k] * self.tc[j * d + k]
                        - self.tc[i * d + k] * self.bc[j * d + k]
                        + bm[i * d + k] * self.bc[j * d + k];
                }
                out[(i, j)] += acc;
            }
        }
        out
    }

    /// Q'_pp of point p from its minimal-constraint Q_pp.
    fn transform_pp(
        &self,
        st: &Structure,
        sys: &System,
        p: usize,
        qpp: &[f64],
        vhat: &[f64],
    ) -> Vec<f64> {
        let d = self.d;
        let n = st.pt_size[p];
        let o = st.pt_off[p];
        // T_p = V⁻¹ E_p − F_p T_c (n × d).
        let mut tp = vec![0.0; n * d];
        for a in 0..n {
            for k in 0..d {
                tp[a * d + k] = (0..n)
                    .map(|b| vhat[a * n + b] * self.ep[(o + b) * d + k])
                    .sum();
            }
        }
        for qi in st.pt_pair_start[p]..st.pt_pair_start[p + 1] {
            let c = st.pair_cam[qi];
            let (ncs, co) = (st.cam_size[c], st.cam_off[c]);
            let eq = sys.e_of(st, qi, n, ncs);
            for a in 0..n {
                for k in 0..d {
                    tp[a * d + k] -= (0..ncs)
                        .map(|b| eq[a * ncs + b] * self.tc[(co + b) * d + k])
                        .sum::<f64>();
                }
            }
        }
        let bp = &self.bp[o * d..(o + n) * d];
        let mut out = qpp.to_vec();
        for i in 0..n {
            for j in 0..n {
                let mut acc = 0.0;
                for k in 0..d {
                    acc -= bp[i * d + k] * tp[j * d + k] + tp[i * d + k] * bp[j * d + k];
                    for l in 0..d {
                        acc += bp[i * d + k] * self.m[k * d + l] * bp[j * d + l];
                    }
                }
                out[i * n + j] += acc;
            }
        }
        out
    }
}

type PointResult = (Vec<f64>, Vec<(ResidualId, Vec<f64>)>);
type PointQ<'a> = (usize, &'a [f64], &'a [Vec<f64>], usize);

/// rᵢ = 1 − (J Q Jᵀ)ᵢᵢ for each component of residual `r` (whitened Jacobian `jac`).
fn residual_redundancy(
    st: &Structure,
    jac: &[f64],
    r: usize,
    point: Option<PointQ<'_>>,
    q: &Mat<f64>,
) -> Vec<f64> {
    let m = st.m[r];
    let slots = &st.slots[r];
    let mut out = vec![1.0; m];
    for (l, o) in out.iter_mut().enumerate() {
        let mut h = 0.0;
        for sa in slots {
            let Role::Cam(ca) = sa.role else { continue };
            let ja = &jac[sa.joff + l * sa.n..sa.joff + (l + 1) * sa.n];
            let oa = st.cam_off[ca];
            for sb in slots {
                let Role::Cam(cb) = sb.role else { continue };
                let jb = &jac[sb.joff + l * sb.n..sb.joff + (l + 1) * sb.n];
                let ob = st.cam_off[cb];
                for (i, x) in ja.iter().enumerate() {
                    for (k, y) in jb.iter().enumerate() {
                        h += x * q[(oa + i, ob + k)] * y;
                    }
                }
            }
        }
        if let Some((sp, qpp, qcp, q0)) = point {
            let s = slots[sp];
            let np = s.n;
            let jp = &jac[s.joff + l * np..s.joff + (l + 1) * np];
            for i in 0..np {
                for k in 0..np {
                    h += jp[i] * qpp[i * np + k] * jp[k];
                }
            }
            for sa in slots {
                let Role::Cam(_) = sa.role else { continue };
                let ja = &jac[sa.joff + l * sa.n..sa.joff + (l + 1) * sa.n];
                let m = &qcp[sa.pair - q0];
                for (i, x) in ja.iter().enumerate() {
                    for k in 0..np {
                        h += 2.0 * x * m[i * np + k] * jp[k];
                    }
                }
            }
        }
        *o = 1.0 - h;
    }
    out
}

/// Options of [`data_snooping`].
#[derive(Clone, Debug)]
pub struct SnoopingOptions {
    /// Critical value of |w| (Baarda: 3.29 for α0 = 0.001 two-sided). Default 3.29.
    pub critical_value: f64,
    /// Use the a-posteriori σ0 in w = v/(σ0·σ·√r) (Pope's τ-like variant) instead of σ0 = 1
    /// (Baarda's w-test with the a-priori variance factor). Default false.
    pub use_a_posteriori_sigma0: bool,
    /// Stop after this many rejections. Default 100.
    pub max_rejections: usize,
    /// Components with rᵢ below this are not tested (uncontrolled observations). Default 1e-3.
    pub min_redundancy: f64,
    /// Solver options for each re-solve.
    pub solver: SolverOptions,
    /// Test only these residual blocks (e.g. the image observations, not the POS chain);
    /// `None` (default): every residual block.
    pub only: Option<std::collections::BTreeSet<ResidualId>>,
}

impl Default for SnoopingOptions {
    fn default() -> Self {
        SnoopingOptions {
            critical_value: 3.29,
            use_a_posteriori_sigma0: false,
            max_rejections: 100,
            min_redundancy: 1e-3,
            solver: SolverOptions::default(),
            only: None,
        }
    }
}

/// A rejected observation.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Rejection {
    /// The residual block deactivated.
    pub residual: ResidualId,
    /// Component with the largest |w|.
    pub component: usize,
    /// Its standardised residual w.
    pub w: f64,
    /// Its redundancy number.
    pub redundancy_number: f64,
}

/// Result of [`data_snooping`].
#[derive(Clone, Debug, serde::Serialize)]
pub struct SnoopingReport {
    /// Rejected observations, in rejection order.
    pub rejected: Vec<Rejection>,
    /// Largest |w| remaining at the end.
    pub max_w: f64,
    /// The last solve.
    pub solution: Solution,
    /// Statistics of the last solve.
    pub statistics: Statistics,
}

/// Baarda's data snooping: solve, compute standardised residuals
/// wᵢ = vᵢ/(σ0·σᵢ·√rᵢ) of every component (v/σ is the whitened residual, rᵢ the redundancy
/// number), deactivate the residual block holding the largest |w| if it exceeds the critical
/// value, and repeat. Rejected blocks stay deactivated in `problem`.
///
/// # Errors
/// As [`solve`] and [`statistics`].
pub fn data_snooping(
    problem: &mut Problem,
    o: &SnoopingOptions,
) -> Result<SnoopingReport, AdjustError> {
    let so = StatisticsOptions {
        point_sigmas: false,
        ..StatisticsOptions::default()
    };
    let mut rejected = vec![];
    loop {
        let solution = solve(problem, &o.solver)?;
        let statistics = statistics(problem, &so)?;
        let s0 = if o.use_a_posteriori_sigma0 {
            statistics.sigma0
        } else {
            1.0
        };
        let mut best: Option<Rejection> = None;
        for (rid, reds) in &statistics.redundancy_numbers {
            if o.only.as_ref().is_some_and(|set| !set.contains(rid)) {
                continue;
            }
            let Some(v) = problem.whitened_residual(*rid) else {
                continue;
            };
            for (k, (&vk, &rk)) in v.iter().zip(reds).enumerate() {
                if rk < o.min_redundancy {
                    continue;
                }
                let w = vk / (s0 * rk.sqrt());
                if best.as_ref().is_none_or(|b| w.abs() > b.w.abs()) {
                    best = Some(Rejection {
                        residual: *rid,
                        component: k,
                        w,
                        redundancy_number: rk,
                    });
                }
            }
        }
        let max_w = best.as_ref().map_or(0.0, |b| b.w.abs());
        match best {
            Some(b) if max_w > o.critical_value && rejected.len() < o.max_rejections => {
                problem.set_residual_active(b.residual, false)?;
                rejected.push(b);
            }
            _ => {
                return Ok(SnoopingReport {
                    rejected,
                    max_w,
                    solution,
                    statistics,
                })
            }
        }
    }
}
