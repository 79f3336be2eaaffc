//! Levenberg–Marquardt with the Schur complement: [`SolverOptions`], [`solve`], [`Solution`].

use super::datum::DatumPlan;
use super::error::AdjustError;
use super::loss::Corrector;
use super::problem::{Problem, MAX_BLOCKS_PER_RESIDUAL};
use super::residual::Jacobians;
use super::schur::{Evals, Role, Structure, System};
use super::summary::{IterationLog, LinearSolverType, Summary, TerminationType};
use rayon::prelude::*;
use std::sync::Arc;
use std::time::Instant;

/// A callback told of every line of the iteration log as the solve runs (iteration 0 is the
/// initial state), e.g. to drive a progress bar. It is called on the solving thread and must
/// not block for long. No observer by default; it is not serialised.
///
/// ```
/// use boresight::adjust::{IterationObserver, SolverOptions};
/// let options = SolverOptions {
///     observer: IterationObserver::new(|it| eprintln!("{} {:e}", it.iteration, it.cost)),
///     ..SolverOptions::default()
/// };
/// assert!(options.observer.is_some());
/// ```
#[derive(Clone, Default)]
pub struct IterationObserver(Option<ObserverFn>);

/// The callback type of an [`IterationObserver`].
type ObserverFn = Arc<dyn Fn(&IterationLog) + Send + Sync>;

impl IterationObserver {
    /// An observer calling `f` with each iteration's log line.
    pub fn new(f: impl Fn(&IterationLog) + Send + Sync + 'static) -> Self {
        Self(Some(Arc::new(f)))
    }

    /// Whether a callback is set.
    #[must_use]
    pub fn is_some(&self) -> bool {
        self.0.is_some()
    }

    fn notify(&self, line: &IterationLog) {
        if let Some(f) = &self.0 {
            f(line);
        }
    }
}

impl std::fmt::Debug for IterationObserver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(if self.0.is_some() {
            "IterationObserver(set)"
        } else {
            "IterationObserver(none)"
        })
    }
}

/// Options of the Levenberg–Marquardt solver. Defaults are those of Ceres 2.x.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct SolverOptions {
    /// Maximum number of iterations (successful and unsuccessful). Ceres: 50.
    pub max_iterations: usize,
    /// Converged when |Δcost| ≤ `function_tolerance`·cost. Ceres: 1e-6.
    pub function_tolerance: f64,
    /// Converged when ‖g‖∞ ≤ `gradient_tolerance` (unscaled gradient). Ceres: 1e-10.
    pub gradient_tolerance: f64,
    /// Converged when ‖δ‖ ≤ `parameter_tolerance`·(‖x‖ + `parameter_tolerance`). Ceres: 1e-8.
    pub parameter_tolerance: f64,
    /// Initial trust region radius (λ = 1/radius). Ceres: 1e4.
    pub initial_trust_region_radius: f64,
    /// Maximum trust region radius. Ceres: 1e16.
    pub max_trust_region_radius: f64,
    /// Converged when the radius drops below this. Ceres: 1e-32.
    pub min_trust_region_radius: f64,
    /// A step is accepted when actual/predicted decrease exceeds this. Ceres: 1e-3.
    pub min_relative_decrease: f64,
    /// Lower clamp of the LM diagonal D = diag(JᵀJ). Ceres: 1e-6.
    pub min_lm_diagonal: f64,
    /// Upper clamp of the LM diagonal. Ceres: 1e32.
    pub max_lm_diagonal: f64,
    /// Give up after this many consecutive invalid steps. Ceres: 5.
    pub max_consecutive_invalid_steps: usize,
    /// Scale columns by 1/(1 + ‖J_j‖) (Ceres's `jacobi_scaling`). Default true.
    pub jacobi_scaling: bool,
    /// Linear solver for the reduced system.
    pub linear_solver: LinearSolverType,
    /// With [`LinearSolverType::Auto`], use the dense solver up to this reduced size.
    pub dense_schur_max_size: usize,
    /// Worker threads; `None` = rayon's default (all cores).
    pub num_threads: Option<usize>,
    /// Wall-time limit, s.
    pub max_time_s: f64,
    /// Called with every iteration's log line while solving (progress display). Not serialised.
    #[serde(skip)]
    pub observer: IterationObserver,
}

impl Default for SolverOptions {
    fn default() -> Self {
        SolverOptions {
            max_iterations: 50,
            function_tolerance: 1e-6,
            gradient_tolerance: 1e-10,
            parameter_tolerance: 1e-8,
            initial_trust_region_radius: 1e4,
            max_trust_region_radius: 1e16,
            min_trust_region_radius: 1e-32,
            min_relative_decrease: 1e-3,
            min_lm_diagonal: 1e-6,
            max_lm_diagonal: 1e32,
            max_consecutive_invalid_steps: 5,
            jacobi_scaling: true,
            linear_solver: LinearSolverType::Auto,
            dense_schur_max_size: 1000,
            num_threads: None,
            max_time_s: 1e9,
            observer: IterationObserver::default(),
        }
    }
}

impl SolverOptions {
    /// Checks every option.
    ///
    /// # Errors
    /// [`AdjustError::InvalidOption`] naming the first bad field.
    pub fn validate(&self) -> Result<(), AdjustError> {
        let bad = |field: &'static str, reason: &str| {
            Err(AdjustError::InvalidOption {
                field,
                reason: reason.to_string(),
            })
        };
        let nonneg = |x: f64| x.is_finite() && x >= 0.0;
        let pos = |x: f64| x.is_finite() && x > 0.0;
        if !nonneg(self.function_tolerance) {
            return bad("function_tolerance", "must be finite and ≥ 0");
        }
        if !nonneg(self.gradient_tolerance) {
            return bad("gradient_tolerance", "must be finite and ≥ 0");
        }
        if !nonneg(self.parameter_tolerance) {
            return bad("parameter_tolerance", "must be finite and ≥ 0");
        }
        if !pos(self.initial_trust_region_radius) {
            return bad("initial_trust_region_radius", "must be finite and > 0");
        }
        if !pos(self.max_trust_region_radius)
            || self.max_trust_region_radius < self.initial_trust_region_radius
        {
            return bad(
                "max_trust_region_radius",
                "must be finite and ≥ initial_trust_region_radius",
            );
        }
        if !nonneg(self.min_trust_region_radius)
            || self.min_trust_region_radius > self.initial_trust_region_radius
        {
            return bad(
                "min_trust_region_radius",
                "must be ≥ 0 and ≤ initial_trust_region_radius",
            );
        }
        if !(self.min_relative_decrease.is_finite()
            && (0.0..1.0).contains(&self.min_relative_decrease))
        {
            return bad("min_relative_decrease", "must be in [0, 1)");
        }
        if !pos(self.min_lm_diagonal) || !pos(self.max_lm_diagonal) {
            return bad(
                "min_lm_diagonal",
                "LM diagonal clamps must be finite and > 0",
            );
        }
        if self.min_lm_diagonal > self.max_lm_diagonal {
            return bad("max_lm_diagonal", "must be ≥ min_lm_diagonal");
        }
        if self.max_consecutive_invalid_steps == 0 {
            return bad("max_consecutive_invalid_steps", "must be ≥ 1");
        }
        if self.num_threads == Some(0) {
            return bad("num_threads", "must be ≥ 1");
        }
        if self.max_time_s.is_nan() || self.max_time_s <= 0.0 {
            return bad("max_time_s", "must be > 0");
        }
        Ok(())
    }
}

/// The result of [`solve`]: the problem's parameters hold the returned state (the last
/// accepted one, also when the solve did not converge); the summary says how it ended.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Solution {
    /// Report of the solve.
    pub summary: Summary,
}

/// Evaluates all active residuals at `vals` (one slice per block); with `evals`, also stores
/// whitened, loss-corrected residuals and Jacobians (fixed columns zeroed). Returns the cost
/// or the index of the first residual that cannot be evaluated.
pub(crate) fn evaluate(
    problem: &Problem,
    st: &Structure,
    vals: &[&[f64]],
    evals: Option<&mut Evals>,
) -> Result<f64, usize> {
    let eval_one = |r: usize, res: &mut [f64], jac: Option<&mut [f64]>| -> Option<f64> {
        let rb = &problem.residuals[r];
        let mut ps: [&[f64]; MAX_BLOCKS_PER_RESIDUAL] = [&[]; MAX_BLOCKS_PER_RESIDUAL];
        for (k, b) in rb.blocks.iter().enumerate() {
            ps[k] = vals[b.0];
        }
        let ps = &ps[..rb.blocks.len()];
        let m = res.len();
        let ok = match jac {
            None => rb.func.evaluate(ps, res, None),
            Some(j) => {
                let ok = {
                    let mut jw = Jacobians::new(j, &rb.sizes, m)?;
                    rb.func.evaluate(ps, res, Some(&mut jw))
                };
                if ok {
                    for (l, &is) in rb.inv_sigma.iter().enumerate() {
                        if is == 1.0 {
                            continue;
                        }
                        for s in &st.slots[r] {
                            j[s.joff + l * s.n..s.joff + (l + 1) * s.n]
                                .iter_mut()
                                .for_each(|x| *x *= is);
                        }
                    }
                    // Zero fixed columns.
                    for (s, b) in st.slots[r].iter().zip(&rb.blocks) {
                        let fixed = &problem.blocks[b.0].fixed;
                        if matches!(s.role, Role::Const) || !fixed.iter().any(|&f| f) {
                            continue;
                        }
                        for (c, &f) in fixed.iter().enumerate() {
                            if f {
                                for l in 0..m {
                                    j[s.joff + l * s.n + c] = 0.0;
                                }
                            }
                        }
                    }
                    if !j.iter().all(|x| x.is_finite()) {
                        return None;
                    }
                }
                ok
            }
        };
        if !ok {
            return None;
        }
        res.iter_mut().zip(&rb.inv_sigma).for_each(|(x, s)| *x *= s);
        let sq: f64 = res.iter().map(|x| x * x).sum();
        if !sq.is_finite() {
            return None;
        }
        Some(match rb.loss {
            None => 0.5 * sq,
            Some(loss) => {
                let rho = loss.evaluate(sq);
                0.5 * rho[0]
            }
        })
    };
    match evals {
        Some(ev) => {
            let loss_fix = |r: usize, res: &mut [f64], jac: &mut [f64]| {
                let rb = &problem.residuals[r];
                if let Some(loss) = rb.loss {
                    let sq: f64 = res.iter().map(|x| x * x).sum();
                    let corr = Corrector::new(sq, loss.evaluate(sq));
                    for s in &st.slots[r] {
                        let jb = &mut jac[s.joff..s.joff + res.len() * s.n];
                        corr.correct_jacobian(res, jb, s.n);
                    }
                    res.iter_mut().for_each(|x| *x *= corr.residual_scaling);
                }
            };
            (0..problem.residuals.len())
                .into_par_iter()
                .zip(ev.r.par_iter_mut().zip(ev.j.par_iter_mut()))
                .filter(|(r, _)| problem.residuals[*r].active)
                .map(|(r, (res, jac))| match eval_one(r, res, Some(jac)) {
                    Some(c) => {
                        loss_fix(r, res, jac);
                        Ok(c)
                    }
                    None => Err(r),
                })
                .try_reduce(|| 0.0, |a, b| Ok(a + b))
        }
        None => st
            .active
            .par_iter()
            .map_init(
                || vec![0.0; 16],
                |buf, &r| {
                    let m = st.m[r];
                    if buf.len() < m {
                        buf.resize(m, 0.0);
                    }
                    eval_one(r, &mut buf[..m], None).ok_or(r)
                },
            )
            .try_reduce(|| 0.0, |a, b| Ok(a + b)),
    }
}

pub(crate) fn new_evals(problem: &Problem, st: &Structure) -> Evals {
    let mut r = Vec::with_capacity(problem.residuals.len());
    let mut j = Vec::with_capacity(problem.residuals.len());
    for (i, rb) in problem.residuals.iter().enumerate() {
        let m = st.m[i];
        let n: usize = if rb.active { rb.sizes.iter().sum() } else { 0 };
        r.push(vec![0.0; m]);
        j.push(vec![0.0; m * n]);
    }
    Evals { r, j }
}

/// Minimises ½Σρ(‖r/σ‖²) by Levenberg–Marquardt with the Schur complement on point blocks,
/// starting from the problem's current parameters and leaving the final state in them.
///
/// Returns a [`Solution`] also when the solve did not converge (see
/// [`Summary::termination`]).
///
/// # Errors
/// Invalid options, a thread pool that cannot be built, a residual that cannot be evaluated at
/// the initial parameters, or a failed symbolic factorisation.
pub fn solve(problem: &mut Problem, options: &SolverOptions) -> Result<Solution, AdjustError> {
    options.validate()?;
    let mut builder = rayon::ThreadPoolBuilder::new();
    if let Some(n) = options.num_threads {
        builder = builder.num_threads(n);
    }
    let pool = builder.build().map_err(|e| AdjustError::ThreadPool {
        reason: e.to_string(),
    })?;
    pool.install(|| solve_in_pool(problem, options, pool.current_num_threads()))
}

fn solve_in_pool(
    problem: &mut Problem,
    o: &SolverOptions,
    threads: usize,
) -> Result<Solution, AdjustError> {
    let t0 = Instant::now();
    let mut st = Structure::new(problem);
    let plan = match &problem.datum {
        Some(ic) => {
            let plan = DatumPlan::new(problem, &st, ic)?;
            plan.hold(&mut st);
            Some(plan)
        }
        None => None,
    };
    let mut evals = new_evals(problem, &st);
    let mut sys = System::new(&st, o.linear_solver, o.dense_schur_max_size, threads)?;
    let mut cand: Vec<Vec<f64>> = problem.blocks.iter().map(|b| b.values.clone()).collect();
    let mut eval_time = 0.0;
    let mut lin_time = 0.0;

    let te = Instant::now();
    let mut cost = {
        let vals: Vec<&[f64]> = problem.blocks.iter().map(|b| b.values.as_slice()).collect();
        evaluate(problem, &st, &vals, Some(&mut evals))
            .map_err(|residual| AdjustError::InitialEvaluation { residual })?
    };
    eval_time += te.elapsed().as_secs_f64();
    let initial_cost = cost;
    let tl = Instant::now();
    sys.assemble(
        &st,
        &evals,
        o.jacobi_scaling,
        o.min_lm_diagonal,
        o.max_lm_diagonal,
    );
    let mut null_space = match &plan {
        Some(plan) => Some(plan.null_space(problem, &st, &mut sys)?),
        None => None,
    };
    lin_time += tl.elapsed().as_secs_f64();

    let log0 = IterationLog {
        iteration: 0,
        cost,
        cost_change: 0.0,
        gradient_max_norm: sys.gradient_max_norm,
        step_norm: 0.0,
        relative_decrease: 0.0,
        lambda: 0.0,
        step_accepted: true,
        iteration_time_s: t0.elapsed().as_secs_f64(),
        total_time_s: t0.elapsed().as_secs_f64(),
    };
    o.observer.notify(&log0);
    let mut log = vec![log0];
    let mut radius = o.initial_trust_region_radius;
    let mut decrease_factor = 2.0;
    let mut iterations = 0;
    let mut successful = 0;
    let mut invalid = 0;
    let num_free = st
        .cam_fixed
        .iter()
        .chain(&st.pt_fixed)
        .filter(|&&f| !f)
        .count();

    let (termination, message) = 'outer: {
        if sys.gradient_max_norm <= o.gradient_tolerance {
            break 'outer (
                TerminationType::Convergence,
                format!(
                    "gradient tolerance reached: ‖g‖∞ = {:e} ≤ {:e}",
                    sys.gradient_max_norm, o.gradient_tolerance
                ),
            );
        }
        loop {
            if iterations >= o.max_iterations {
                break 'outer (
                    TerminationType::NoConvergence,
                    format!(
                        "maximum number of iterations ({}) reached",
                        o.max_iterations
                    ),
                );
            }
            if t0.elapsed().as_secs_f64() > o.max_time_s {
                break 'outer (
                    TerminationType::NoConvergence,
                    format!("time limit ({} s) reached", o.max_time_s),
                );
            }
            let ti = Instant::now();
            iterations += 1;
            let mu = 1.0 / radius;
            let tl = Instant::now();
            let solved = sys.solve(&st, mu);
            lin_time += tl.elapsed().as_secs_f64();
            let mut entry = IterationLog {
                iteration: iterations,
                cost,
                cost_change: 0.0,
                gradient_max_norm: sys.gradient_max_norm,
                step_norm: 0.0,
                relative_decrease: 0.0,
                lambda: mu,
                step_accepted: false,
                iteration_time_s: 0.0,
                total_time_s: 0.0,
            };
            // Candidate x + δ (δ unscaled) and predicted decrease.
            let mut valid = solved;
            let mut model_change = 0.0;
            let mut step_sq = 0.0;
            let mut x_sq = 0.0;
            if solved {
                // Predicted decrease of the damped step (before the datum projection, which
                // moves along the null space and leaves the model unchanged).
                let (mut gd, mut dd) = (0.0, 0.0);
                for (k, x) in sys.xc.iter().enumerate() {
                    gd += sys.gc[k] * x;
                    if !st.cam_fixed[k] {
                        dd += sys.dc[k] * x * x;
                    }
                }
                for (k, x) in sys.xp.iter().enumerate() {
                    gd += sys.gp[k] * x;
                    if !st.pt_fixed[k] {
                        dd += sys.dp[k] * x * x;
                    }
                }
                model_change = -0.5 * gd + 0.5 * mu * dd;
                valid = model_change.is_finite() && model_change > 0.0;
                if let Some(ns) = &null_space {
                    ns.project_step(&st, &mut sys);
                }
                for (b, role) in st.roles.iter().enumerate() {
                    let (xs, scale, off, n) = match *role {
                        Role::Cam(k) => (&sys.xc, &sys.sc, st.cam_off[k], st.cam_size[k]),
                        Role::Point(p) => (&sys.xp, &sys.sp, st.pt_off[p], st.pt_size[p]),
                        Role::Const => continue,
                    };
                    let x = &problem.blocks[b].values;
                    let c = &mut cand[b];
                    for a in 0..n {
                        let d = xs[off + a] * scale[off + a];
                        c[a] = x[a] + d;
                        step_sq += d * d;
                        x_sq += x[a] * x[a];
                    }
                }
            }
            entry.step_norm = step_sq.sqrt();
            if valid
                && step_sq.sqrt() <= o.parameter_tolerance * (x_sq.sqrt() + o.parameter_tolerance)
            {
                entry.iteration_time_s = ti.elapsed().as_secs_f64();
                entry.total_time_s = t0.elapsed().as_secs_f64();
                o.observer.notify(&entry);
                log.push(entry);
                break 'outer (
                    TerminationType::Convergence,
                    format!(
                        "parameter tolerance reached: ‖δ‖ = {:e} ≤ {:e}·(‖x‖ + {:e})",
                        step_sq.sqrt(),
                        o.parameter_tolerance,
                        o.parameter_tolerance
                    ),
                );
            }
            let mut new_cost = f64::INFINITY;
            if valid {
                let te = Instant::now();
                let vals: Vec<&[f64]> = cand.iter().map(|v| v.as_slice()).collect();
                match evaluate(problem, &st, &vals, None) {
                    Ok(c) => new_cost = c,
                    Err(_) => valid = false,
                }
                eval_time += te.elapsed().as_secs_f64();
            }
            if !valid {
                invalid += 1;
                radius /= decrease_factor;
                decrease_factor *= 2.0;
                entry.iteration_time_s = ti.elapsed().as_secs_f64();
                entry.total_time_s = t0.elapsed().as_secs_f64();
                o.observer.notify(&entry);
                log.push(entry);
                if invalid >= o.max_consecutive_invalid_steps {
                    break 'outer (
                        TerminationType::Failure,
                        format!("{invalid} consecutive invalid steps (linear solver failure or residuals not evaluable)"),
                    );
                }
                if radius < o.min_trust_region_radius {
                    break 'outer (
                        TerminationType::Convergence,
                        "minimum trust region radius reached".to_string(),
                    );
                }
                continue;
            }
            invalid = 0;
            let cost_change = cost - new_cost;
            entry.cost_change = cost_change;
            let rel = cost_change / model_change;
            entry.relative_decrease = rel;
            let ftol_reached = cost_change.abs() <= o.function_tolerance * cost;
            if rel > o.min_relative_decrease {
                // Accept.
                for (b, role) in st.roles.iter().enumerate() {
                    if !matches!(role, Role::Const) {
                        std::mem::swap(&mut problem.blocks[b].values, &mut cand[b]);
                    }
                }
                cost = new_cost;
                successful += 1;
                entry.step_accepted = true;
                entry.cost = cost;
                radius = (radius / (1.0f64 / 3.0).max(1.0 - (2.0 * rel - 1.0).powi(3)))
                    .min(o.max_trust_region_radius);
                decrease_factor = 2.0;
                // Keep cand equal to the accepted state for blocks not updated next time.
                for (b, role) in st.roles.iter().enumerate() {
                    if !matches!(role, Role::Const) {
                        cand[b].copy_from_slice(&problem.blocks[b].values);
                    }
                }
                if !ftol_reached {
                    let te = Instant::now();
                    let vals: Vec<&[f64]> =
                        problem.blocks.iter().map(|b| b.values.as_slice()).collect();
                    let jac_ok = evaluate(problem, &st, &vals, Some(&mut evals));
                    eval_time += te.elapsed().as_secs_f64();
                    if jac_ok.is_err() {
                        entry.iteration_time_s = ti.elapsed().as_secs_f64();
                        entry.total_time_s = t0.elapsed().as_secs_f64();
                        o.observer.notify(&entry);
                        log.push(entry);
                        break 'outer (
                            TerminationType::Failure,
                            "Jacobian cannot be evaluated at the accepted state".to_string(),
                        );
                    }
                    let tl = Instant::now();
                    sys.assemble(
                        &st,
                        &evals,
                        o.jacobi_scaling,
                        o.min_lm_diagonal,
                        o.max_lm_diagonal,
                    );
                    if let Some(plan) = &plan {
                        match plan.null_space(problem, &st, &mut sys) {
                            Ok(ns) => null_space = Some(ns),
                            Err(e) => {
                                entry.iteration_time_s = ti.elapsed().as_secs_f64();
                                entry.total_time_s = t0.elapsed().as_secs_f64();
                                o.observer.notify(&entry);
                                log.push(entry);
                                break 'outer (
                                    TerminationType::Failure,
                                    format!("inner-constraint datum at the accepted state: {e}"),
                                );
                            }
                        }
                    }
                    lin_time += tl.elapsed().as_secs_f64();
                    entry.gradient_max_norm = sys.gradient_max_norm;
                }
            } else {
                radius /= decrease_factor;
                decrease_factor *= 2.0;
            }
            entry.iteration_time_s = ti.elapsed().as_secs_f64();
            entry.total_time_s = t0.elapsed().as_secs_f64();
            let gnorm = entry.gradient_max_norm;
            let accepted = entry.step_accepted;
            o.observer.notify(&entry);
            log.push(entry);
            if ftol_reached {
                break 'outer (
                    TerminationType::Convergence,
                    format!(
                        "function tolerance reached: |Δcost|/cost = {:e} ≤ {:e}",
                        cost_change.abs() / cost.max(f64::MIN_POSITIVE),
                        o.function_tolerance
                    ),
                );
            }
            if accepted && gnorm <= o.gradient_tolerance {
                break 'outer (
                    TerminationType::Convergence,
                    format!(
                        "gradient tolerance reached: ‖g‖∞ = {gnorm:e} ≤ {:e}",
                        o.gradient_tolerance
                    ),
                );
            }
            if radius < o.min_trust_region_radius {
                break 'outer (
                    TerminationType::Convergence,
                    "minimum trust region radius reached".to_string(),
                );
            }
        }
    };
    let summary = Summary {
        termination,
        message,
        initial_cost,
        final_cost: cost,
        iterations,
        successful_steps: successful,
        log,
        linear_solver_used: sys.used,
        threads_used: threads,
        num_parameter_blocks: problem.blocks.len(),
        num_free_parameters: num_free,
        num_residual_blocks: st.active.len(),
        num_residuals: st.num_residual_components,
        num_eliminated_points: st.pt_block.len(),
        reduced_system_size: st.nc,
        total_time_s: t0.elapsed().as_secs_f64(),
        evaluation_time_s: eval_time,
        linear_solver_time_s: lin_time,
    };
    Ok(Solution { summary })
}
