//! Running the built `boresight` binary from the tests: one helper for every CLI test.

use std::path::Path;
use std::process::{Command, Output};

/// Runs `boresight ARGS…` (with `NO_COLOR` removed from the environment, so colour decisions
/// depend on the terminal only) and echoes the command, its status and stderr to the test log.
pub fn run_boresight(args: &[&str]) -> Output {
    let out = Command::new(env!("CARGO_BIN_EXE_boresight"))
        .args(args)
        .env_remove("NO_COLOR")
        .output()
        .expect("run boresight");
    eprintln!(
        "boresight {}: {:?}\n{}",
        args.join(" "),
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// `boresight detect ARGS…`.
pub fn run_detect(args: &[&str]) -> Output {
    let mut all = vec!["detect"];
    all.extend_from_slice(args);
    run_boresight(&all)
}

/// A path as `&str` for an argument list.
pub fn path_str(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// A JSON file, parsed.
pub fn read_json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).expect("file")).expect("json")
}
