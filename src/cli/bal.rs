//! `boresight bal`: solve a Bundle Adjustment in the Large problem with the `adjust` engine.
use super::ui::{self, Tone};
use boresight::adjust::bal::BalProblem;
use boresight::adjust::{solve, LinearSolverType, SolverOptions};
use std::process::ExitCode;

/// Arguments of `boresight bal`.
#[derive(clap::Args, Debug)]
#[command(after_help = "Examples:
  boresight bal problem-49-7776-pre.txt.bz2
  boresight bal problem-49-7776-pre.txt.bz2 --linear-solver sparse --threads 2 --json

Exit code 1 when the solve did not converge.")]
pub struct BalArgs {
    /// The BAL problem file (plain text or .bz2).
    pub file: std::path::PathBuf,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Print a JSON object (initial_cost, final_cost, iterations, time_s, …) instead of text.
    #[arg(long)]
    pub json: bool,
    /// Linear solver for the reduced camera system.
    #[arg(long, value_enum, default_value = "auto")]
    pub linear_solver: LinearSolverArg,
    /// Maximum number of LM iterations.
    #[arg(long, default_value_t = 50)]
    pub max_iterations: usize,
}

/// Linear solver choice on the command line.
#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum LinearSolverArg {
    /// Dense up to 1000 reduced parameters, sparse beyond.
    Auto,
    /// Dense Cholesky of the reduced camera system.
    Dense,
    /// Sparse Cholesky of the reduced camera system.
    Sparse,
}

/// Runs `boresight bal`: exit 0 when the solve converged, 1 when it did not.
pub fn run(a: BalArgs) -> anyhow::Result<ExitCode> {
    let t0 = std::time::Instant::now();
    let bal = BalProblem::read(&a.file)?;
    let read_s = t0.elapsed().as_secs_f64();
    let (mut problem, _, _) = bal.to_problem()?;
    let options = SolverOptions {
        num_threads: a.threads,
        max_iterations: a.max_iterations,
        linear_solver: match a.linear_solver {
            LinearSolverArg::Auto => LinearSolverType::Auto,
            LinearSolverArg::Dense => LinearSolverType::DenseSchur,
            LinearSolverArg::Sparse => LinearSolverType::SparseSchur,
        },
        ..SolverOptions::default()
    };
    let progress = super::ui::AdjustmentProgress::new("bundle adjustment", a.json);
    let options = SolverOptions {
        observer: progress.observer(),
        ..options
    };
    let sol = solve(&mut problem, &options)?;
    progress.finish();
    let s = &sol.summary;
    if a.json {
        let v = serde_json::json!({
            "file": a.file.display().to_string(),
            "cameras": bal.cameras.len(),
            "points": bal.points.len(),
            "observations": bal.observations.len(),
            "initial_cost": s.initial_cost,
            "final_cost": s.final_cost,
            "iterations": s.iterations,
            "successful_steps": s.successful_steps,
            "time_s": s.total_time_s,
            "read_time_s": read_s,
            "evaluation_time_s": s.evaluation_time_s,
            "linear_solver_time_s": s.linear_solver_time_s,
            "log": s.log,
            "termination": s.termination,
            "message": s.message,
            "linear_solver_used": s.linear_solver_used,
            "threads_used": s.threads_used,
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        println!(
            "{}: {} cameras, {} points, {} observations (read in {:.3} s)",
            a.file.display(),
            bal.cameras.len(),
            bal.points.len(),
            bal.observations.len(),
            read_s
        );
        println!(
            "{:>4} {:>14} {:>12} {:>10} {:>10} {:>8}",
            "iter", "cost", "cost_change", "|step|", "lambda", "time_s"
        );
        for l in &s.log {
            println!(
                "{:>4} {:>14.6e} {:>12.3e} {:>10.3e} {:>10.3e} {:>8.3}{}",
                l.iteration,
                l.cost,
                l.cost_change,
                l.step_norm,
                l.lambda,
                l.total_time_s,
                if l.step_accepted { "" } else { " (rejected)" }
            );
        }
        ui::summary(
            if s.converged() { Tone::Good } else { Tone::Bad },
            &format!(
            "initial cost {:.6e}, final cost {:.6e}, {} iterations, {:.3} s, {:?} ({}), {:?} on {} threads",
            s.initial_cost,
            s.final_cost,
            s.iterations,
            s.total_time_s,
            s.termination,
            s.message,
            s.linear_solver_used,
            s.threads_used
            ),
        );
    }
    Ok(if s.converged() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}
