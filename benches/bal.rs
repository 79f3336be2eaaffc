//! BAL benchmark of the `adjust` engine (simple timing harness, `harness = false`): wall time
//! of `solve` (file reading and problem construction excluded) on the three BAL problems of
//! tests/data/bal, with 1 and 2 threads and the default linear solver (auto → dense Schur for
//! these sizes). Prints, per configuration, the best and median of `BAL_REPEATS` runs
//! (default 5), the best process CPU time (user + system, which a loaded machine disturbs
//! less than wall time), the final cost and the iterations. The best-of-N time is the figure compared
//! with benches/ceres_bal (which prints the same) in BENCHMARKS.md, because the machine is
//! shared and the minimum is the least disturbed run.
//!
//! `cargo bench --bench bal` (optionally `BAL_REPEATS=N`, `BAL_FILTER=16-22106`, `BAL_THREADS=1`).

use boresight::adjust::bal::BalProblem;
use boresight::adjust::{solve, SolverOptions};
use std::path::PathBuf;

/// CPU time (user + system) of this process in seconds, from /proc/self/stat (Linux; 0 when
/// unavailable). Less sensitive than wall time to other processes on a shared machine.
fn cpu_time_s() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else {
        return 0.0;
    };
    // Fields after the parenthesised command name; utime and stime are fields 14 and 15.
    let Some(rest) = stat.rsplit(')').next() else {
        return 0.0;
    };
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| f.get(i).and_then(|x| x.parse::<f64>().ok()).unwrap_or(0.0);
    (ticks(11) + ticks(12)) / 100.0
}

fn main() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/bal");
    let repeats: usize = std::env::var("BAL_REPEATS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(5)
        .max(1);
    let filter = std::env::var("BAL_FILTER").unwrap_or_default();
    // Thread counts to run (BAL_THREADS=1 or 2 for one of them, e.g. under a profiler).
    let thread_counts: Vec<usize> = match std::env::var("BAL_THREADS")
        .ok()
        .and_then(|s| s.parse().ok())
    {
        Some(t) => vec![t],
        None => vec![1, 2],
    };
    for name in [
        "problem-16-22106-pre.txt.bz2",
        "problem-21-11315-pre.txt.bz2",
        "problem-49-7776-pre.txt.bz2",
    ] {
        if !name.contains(&filter) {
            continue;
        }
        let bal = match BalProblem::read(&dir.join(name)) {
            Ok(b) => b,
            Err(e) => {
                eprintln!("{e}; skipped");
                continue;
            }
        };
        for &threads in &thread_counts {
            let options = SolverOptions {
                num_threads: Some(threads),
                ..SolverOptions::default()
            };
            let mut times = vec![];
            let mut cpu = vec![];
            let mut last = None;
            for _ in 0..repeats {
                let Ok((mut p, _, _)) = bal.to_problem() else {
                    continue;
                };
                let c0 = cpu_time_s();
                let t0 = std::time::Instant::now();
                let sol = solve(&mut p, &options);
                times.push(t0.elapsed().as_secs_f64());
                cpu.push(cpu_time_s() - c0);
                last = sol.ok();
            }
            times.sort_by(f64::total_cmp);
            cpu.sort_by(f64::total_cmp);
            if let (Some(s), Some(best)) = (last, times.first()) {
                let s = s.summary;
                println!(
                    "adjust {name} {:?} threads {threads} initial {:.6e} final {:.6e} iterations {} best_s {best:.4} median_s {:.4} best_cpu_s {:.2} {:?} final_exact {:e} eval_s {:.3} linear_s {:.3}",
                    s.linear_solver_used,
                    s.initial_cost,
                    s.final_cost,
                    s.iterations,
                    times[times.len() / 2],
                    cpu.first().copied().unwrap_or(0.0),
                    s.termination,
                    s.final_cost,
                    s.evaluation_time_s,
                    s.linear_solver_time_s
                );
            }
        }
    }
}
