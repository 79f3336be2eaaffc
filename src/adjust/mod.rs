//! `adjust`: a generic sparse nonlinear least-squares engine (it knows nothing about
//! cameras).
//!
//! # Objective
//! A [`Problem`] holds parameter blocks x_b (`Vec<f64>` each, addressed by typed
//! [`BlockId`] handles) and residual blocks r_i(x_{b_1}, …, x_{b_k}) implementing
//! [`Residual`] (analytic, row-major Jacobian blocks). Each residual block carries the
//! standard deviations σ_i of its components (whitening) and an optional robust [`Loss`] ρ_i.
//! [`solve`] minimises
//! ```text
//! F(x) = ½ Σ_i ρ_i(‖r_i(x) / σ_i‖²)        (ρ(s) = s without a loss: Ceres's cost)
//! ```
//! over the free parameters by Levenberg–Marquardt (Ceres's trust-region strategy: λ = 1/radius,
//! radius updated from the gain ratio, D = diag(JᵀJ) clamped to [1e-6, 1e32], Jacobi column
//! scaling). Linear systems are reduced by the Schur complement on *point* blocks
//! ([`Problem::add_point_block`], eliminated block-wise, each point block inverted by a small
//! Cholesky) and the reduced system over the other blocks is factorised densely or with faer's
//! sparse Cholesky ([`LinearSolverType`]).
//!
//! # Conventions
//! - Jacobians returned by a residual are ∂r/∂x of the **unwhitened** residual, row-major,
//!   one block per parameter block; the engine divides rows by σ itself.
//! - Robust losses act on the squared whitened norm s = ‖r/σ‖² (Ceres convention: ρ(0) = 0,
//!   ρ'(0) = 1); the Triggs corrector is applied, which for Huber and Cauchy is the IRLS weight
//!   √ρ'(s) (see [`loss`]).
//! - Updates are additive (x ← x + δ); rotations should be parameterised so that this is
//!   valid near the solution (e.g. angle-axis). Manifolds (local parameterisations) are not
//!   implemented yet.
//! - Fixing: whole blocks ([`Problem::set_constant`]) or single parameters
//!   ([`Problem::fix_parameters`]). Fixed parameters have no Jacobian column and no step.
//!
//! # Datum
//! Three ways (see [`datum`]): by control points (priors, [`Problem::add_prior`], or fixed
//! coordinates), by minimal constraints (fix exactly the defect's number of coordinates,
//! [`Problem::fix_parameters`]), or by inner constraints on chosen network points
//! ([`Problem::set_inner_constraints`]: the free-network, minimum-trace solution). Without
//! any of them a free network makes the normal matrix singular, which the solver survives
//! thanks to the LM damping but the covariance step reports as [`AdjustError::Singular`].
//!
//! # Statistics
//! [`statistics`] computes the a-posteriori σ0 with its χ² test, the covariance of the
//! non-point parameters (dense inverse of the reduced system), point σ, correlations above a
//! threshold and the redundancy numbers; [`data_snooping`] applies Baarda's test and re-solves.
//! All of them assume the residuals are whitened by correct a-priori σ (then σ0 ≈ 1).
//!
//! ```
//! use boresight::adjust::{solve, Problem, Sigma, SolverOptions};
//! // Fit x to the observations 1 and 3 (σ = 1): x = 2, cost ½(1 + 1) = 1.
//! let mut p = Problem::new();
//! let x = p.add_block(vec![0.0]);
//! p.add_prior(x, &[0], &[1.0], &[1.0]).unwrap();
//! p.add_prior(x, &[0], &[3.0], &[1.0]).unwrap();
//! let sol = solve(&mut p, &SolverOptions::default()).unwrap();
//! assert!((p.values(x).unwrap()[0] - 2.0).abs() < 1e-6); // function tolerance 1e-6
//! assert!((sol.summary.final_cost - 1.0).abs() < 1e-9);
//! ```

pub mod bal;
pub mod covariance;
pub mod datum;
pub mod error;
pub mod loss;
pub mod problem;
pub mod residual;
pub(crate) mod schur;
pub mod solver;
pub mod summary;

pub use covariance::{
    data_snooping, statistics, Correlation, ParamRef, Rejection, SnoopingOptions, SnoopingReport,
    Statistics, StatisticsOptions,
};

pub use datum::{DatumDefect, InnerConstraints};
pub use error::AdjustError;
pub use loss::Loss;
pub use problem::{BlockId, BlockKind, Problem, ResidualId, Sigma};
pub use residual::{Distance, Jacobians, Prior, Residual};
pub use solver::{solve, IterationObserver, Solution, SolverOptions};
pub use summary::{IterationLog, LinearSolverType, Summary, TerminationType};
