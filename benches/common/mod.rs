//! Helpers shared by the bench binaries (`mod common;` in each): process CPU time and peak
//! memory from `/proc`, and detection on an image of any sample type.
#![allow(dead_code)] // each bench uses a subset

use boresight::detect::{detect_coded_targets, DetectOptions, DetectionResult, GrayImageAny};

/// CPU time (user + system, all threads) of this process so far, s, from `/proc/self/stat`
/// (clock ticks of 10 ms); NaN where unavailable.
pub fn cpu_s() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else {
        return f64::NAN;
    };
    // Fields after the parenthesised command name: state is field 3, utime 14, stime 15.
    let Some(rest) = stat.rsplit_once(')').map(|(_, r)| r) else {
        return f64::NAN;
    };
    let f: Vec<&str> = rest.split_whitespace().collect();
    let tick = |i: usize| {
        f.get(i)
            .and_then(|v| v.parse::<f64>().ok())
            .unwrap_or(f64::NAN)
    };
    (tick(11) + tick(12)) / 100.0
}

/// Peak resident set size of this process so far, MB (`VmHWM`); NaN where unavailable.
pub fn peak_rss_mb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|v| v.parse::<f64>().ok())
        })
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

/// [`detect_coded_targets`] on an image in its decoded sample type.
///
/// # Errors
/// As [`detect_coded_targets`].
pub fn detect_any(g: &GrayImageAny, opts: &DetectOptions) -> anyhow::Result<DetectionResult> {
    Ok(match g {
        GrayImageAny::U8(g) => detect_coded_targets(g, opts)?,
        GrayImageAny::U16(g) => detect_coded_targets(g, opts)?,
        GrayImageAny::F32(g) => detect_coded_targets(g, opts)?,
    })
}
