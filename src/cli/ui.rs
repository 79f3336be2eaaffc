//! Terminal conventions shared by the subcommands: verbosity (`-q` / `-v`) and the short
//! coloured summary line at the end of long commands.
//!
//! Colour only when the stream written to is a terminal and `NO_COLOR` is unset or empty
//! (<https://no-color.org>); `--json` output is never coloured.

use boresight::adjust::{IterationLog, IterationObserver};
use std::io::IsTerminal;

/// How a summary line is coloured.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Tone {
    /// Everything worked (green).
    Good,
    /// The job ran, with a warning (yellow): some inputs failed, a check was missed.
    Warn,
    /// The result failed (red): not converged.
    Bad,
}

/// Whether to colour text written to a stream that is (`is_terminal`) or is not a terminal.
#[must_use]
pub fn colour_enabled(is_terminal: bool) -> bool {
    is_terminal && std::env::var_os("NO_COLOR").is_none_or(|v| v.is_empty())
}

/// `text` wrapped in the ANSI colour of `tone` (bold) when `colour` is true.
#[must_use]
pub fn paint(text: &str, tone: Tone, colour: bool) -> String {
    if !colour {
        return text.to_string();
    }
    let code = match tone {
        Tone::Good => "32",
        Tone::Warn => "33",
        Tone::Bad => "31",
    };
    format!("\x1b[1;{code}m{text}\x1b[0m")
}

/// Prints the closing summary of a command to stdout: a coloured status word (`ok`,
/// `warning`, `failed`) then `text`.
pub fn summary(tone: Tone, text: &str) {
    let colour = colour_enabled(std::io::stdout().is_terminal());
    println!("{} {text}", paint(status_word(tone), tone, colour));
}

/// As [`summary`], on stderr (for commands whose stdout carries data).
pub fn summary_stderr(tone: Tone, text: &str) {
    let colour = colour_enabled(std::io::stderr().is_terminal());
    eprintln!("{} {text}", paint(status_word(tone), tone, colour));
}

fn status_word(tone: Tone) -> &'static str {
    match tone {
        Tone::Good => "ok:",
        Tone::Warn => "warning:",
        Tone::Bad => "failed:",
    }
}

/// The global `-q` / `-v` flags.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Verbosity {
    /// `-q`: errors only (and `--json` output).
    pub quiet: bool,
    /// `-v` count: more detail (per-image lines, files written).
    pub verbose: u8,
}

/// A spinner on stderr that follows a running adjustment: iteration, cost, step and λ of the
/// Levenberg–Marquardt log, fed through an [`IterationObserver`]. Hidden with `-q`, when stderr
/// is not a terminal, and for `--json` runs.
pub struct AdjustmentProgress {
    bar: indicatif::ProgressBar,
}

impl AdjustmentProgress {
    /// A spinner titled `what` (e.g. "Method 2 bundle"), hidden when `hidden` is true or stderr
    /// is not a terminal.
    pub fn new(what: &str, hidden: bool) -> Self {
        let bar = if hidden || !std::io::stderr().is_terminal() {
            indicatif::ProgressBar::hidden()
        } else {
            let b = indicatif::ProgressBar::new_spinner();
            b.set_style(
                indicatif::ProgressStyle::with_template(&format!(
                    "{{spinner}} {what}: {{msg}} ({{elapsed}})"
                ))
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_spinner()),
            );
            b.enable_steady_tick(std::time::Duration::from_millis(200));
            b
        };
        Self { bar }
    }

    /// The observer to put in `SolverOptions::observer`.
    pub fn observer(&self) -> IterationObserver {
        let bar = self.bar.clone();
        IterationObserver::new(move |it| bar.set_message(iteration_message(it)))
    }

    /// Removes the spinner.
    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

impl Drop for AdjustmentProgress {
    fn drop(&mut self) {
        self.bar.finish_and_clear();
    }
}

/// One line of an adjustment's progress, e.g. `iteration 3, cost 1.2340e3, decrease 5.6e1, λ 1.0e-4`.
pub fn iteration_message(it: &IterationLog) -> String {
    if it.iteration == 0 {
        return format!("initial cost {:.4e}", it.cost);
    }
    format!(
        "iteration {}, cost {:.4e}, {}, λ {:.1e}",
        it.iteration,
        it.cost,
        if it.step_accepted {
            format!("decrease {:.1e}", it.cost_change)
        } else {
            "step rejected".to_string()
        },
        it.lambda,
    )
}
