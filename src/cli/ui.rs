//! Terminal conventions shared by the subcommands: verbosity (`-q` / `-v`) and the short
//! coloured summary line at the end of long commands.
//!
//! Colour only when the stream written to is a terminal and `NO_COLOR` is unset or empty
//! (<https://no-color.org>); `--json` output is never coloured.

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
