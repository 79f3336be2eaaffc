//! What the solver reports: [`Summary`], [`TerminationType`], the per-iteration log.

use serde::Serialize;

/// How a solve ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TerminationType {
    /// A convergence criterion (function, gradient or parameter tolerance, or minimum trust
    /// region radius) was met.
    Convergence,
    /// The iteration or time limit was hit before convergence; the parameters are the last
    /// accepted state.
    NoConvergence,
    /// Too many consecutive invalid steps (linear solver failure or residuals that cannot be
    /// evaluated); the parameters are the last accepted state.
    Failure,
}

/// One line of the iteration log (iteration 0 is the initial state).
#[derive(Clone, Debug, Serialize)]
pub struct IterationLog {
    /// Iteration number (unsuccessful iterations count, as in Ceres).
    pub iteration: usize,
    /// Cost ½Σρ after this iteration (the accepted state).
    pub cost: f64,
    /// Cost decrease achieved by the step tried (0 for iteration 0).
    pub cost_change: f64,
    /// ‖g‖∞ of the gradient at the accepted state.
    pub gradient_max_norm: f64,
    /// ‖δ‖₂ of the step tried (unscaled parameters).
    pub step_norm: f64,
    /// Ratio of actual to predicted cost decrease.
    pub relative_decrease: f64,
    /// LM damping λ = 1/radius used for the step.
    pub lambda: f64,
    /// Whether the step was accepted.
    pub step_accepted: bool,
    /// Wall time of this iteration, s.
    pub iteration_time_s: f64,
    /// Wall time since the start of the solve, s.
    pub total_time_s: f64,
}

/// Linear solver used for the reduced (Schur complement) system.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LinearSolverType {
    /// Choose from the size of the reduced system (dense up to
    /// [`super::SolverOptions::dense_schur_max_size`]).
    Auto,
    /// Dense Cholesky (faer) of the reduced camera system.
    DenseSchur,
    /// Sparse Cholesky (faer, AMD ordering, symbolic analysis once) of the reduced system.
    SparseSchur,
}

/// Report of a solve. `*_used` fields say what actually ran.
#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    /// How the solve ended.
    pub termination: TerminationType,
    /// Human-readable reason.
    pub message: String,
    /// Cost ½Σρ(‖r/σ‖²) at the initial parameters.
    pub initial_cost: f64,
    /// Cost at the returned parameters.
    pub final_cost: f64,
    /// Iterations performed (successful and unsuccessful).
    pub iterations: usize,
    /// Accepted steps.
    pub successful_steps: usize,
    /// Per-iteration log, starting with iteration 0.
    pub log: Vec<IterationLog>,
    /// Linear solver actually used.
    pub linear_solver_used: LinearSolverType,
    /// Worker threads actually used.
    pub threads_used: usize,
    /// Parameter blocks (all).
    pub num_parameter_blocks: usize,
    /// Free scalar unknowns (not constant, not fixed).
    pub num_free_parameters: usize,
    /// Active residual blocks.
    pub num_residual_blocks: usize,
    /// Active residual components (observations).
    pub num_residuals: usize,
    /// Point blocks eliminated by the Schur complement.
    pub num_eliminated_points: usize,
    /// Size of the reduced system.
    pub reduced_system_size: usize,
    /// Total wall time, s.
    pub total_time_s: f64,
    /// Time spent evaluating residuals and Jacobians, s.
    pub evaluation_time_s: f64,
    /// Time spent building and solving the linear systems, s.
    pub linear_solver_time_s: f64,
}

impl Summary {
    /// Whether the solve converged.
    #[must_use]
    pub fn converged(&self) -> bool {
        self.termination == TerminationType::Convergence
    }
}
