//! Rendering of [`StatsTable`]s as aligned plain text (the seed's layout), Markdown, CSV and
//! JSON.
//!
//! The layout follows the seed's Tables 2-4: a caption line, a header
//! `Coordinate Component | dX (m) | dY (m) | dZ (m)`, then one row per statistic:
//! Minimum, Maximum, Mean, Std Dev (n-1), RMS (m). "Std Dev (n-1)" is the sample standard
//! deviation (divisor n − 1); RMS is sqrt(Σ d²/n). An empty cell (`-`) means "not defined"
//! (the standard deviation of a single point).

use super::stats::{AxisStats, StatsTable};

/// The row labels, in order, as printed.
pub const ROW_LABELS: [&str; 5] = ["Minimum", "Maximum", "Mean", "Std Dev (n-1)", "RMS (m)"];
/// The header cells, as printed.
pub const HEADER: [&str; 4] = ["Coordinate Component", "dX (m)", "dY (m)", "dZ (m)"];

/// The value of row `row` (index into [`ROW_LABELS`]) for one axis.
fn cell(a: &AxisStats, row: usize) -> Option<f64> {
    match row {
        0 => Some(a.min),
        1 => Some(a.max),
        2 => Some(a.mean),
        3 => a.std_dev,
        _ => Some(a.rms),
    }
}

fn fmt_cell(v: Option<f64>, decimals: usize) -> String {
    match v {
        // Avoid "-0.0000" for tiny negatives that round to zero.
        Some(v) => {
            let s = format!("{v:.decimals$}");
            if s.trim_start_matches('-')
                .chars()
                .all(|c| c == '0' || c == '.')
            {
                s.trim_start_matches('-').to_string()
            } else {
                s
            }
        }
        None => "-".to_string(),
    }
}

/// The caption line of a table, with the number of points.
#[must_use]
pub fn caption(t: &StatsTable) -> String {
    format!("{} (n = {})", t.title, t.stats.n)
}

/// The table as aligned plain text: caption, header, five rows, numbers right-aligned with
/// `decimals` decimals. Ends with a newline.
#[must_use]
pub fn to_text(t: &StatsTable, decimals: usize) -> String {
    let rows: Vec<[String; 4]> = (0..ROW_LABELS.len())
        .map(|r| {
            let [x, y, z] = &t.stats.axes;
            [
                ROW_LABELS[r].to_string(),
                fmt_cell(cell(x, r), decimals),
                fmt_cell(cell(y, r), decimals),
                fmt_cell(cell(z, r), decimals),
            ]
        })
        .collect();
    let mut width = HEADER.map(|h| h.chars().count());
    for row in &rows {
        for (w, c) in width.iter_mut().zip(row) {
            *w = (*w).max(c.chars().count());
        }
    }
    let line = |cells: [&str; 4]| {
        let mut s = format!("{:<w$}", cells[0], w = width[0]);
        for (c, w) in cells[1..].iter().zip(&width[1..]) {
            s.push_str(&format!("  {c:>w$}"));
        }
        s.push('\n');
        s
    };
    let mut out = caption(t);
    out.push('\n');
    out.push_str(&line(HEADER));
    for row in &rows {
        out.push_str(&line([&row[0], &row[1], &row[2], &row[3]]));
    }
    out
}

/// Several tables as plain text, separated by blank lines.
#[must_use]
pub fn tables_to_text(tables: &[StatsTable], decimals: usize) -> String {
    tables
        .iter()
        .map(|t| to_text(t, decimals))
        .collect::<Vec<_>>()
        .join("\n")
}

/// The table as a GitHub-flavoured Markdown table preceded by its caption in bold.
#[must_use]
pub fn to_markdown(t: &StatsTable, decimals: usize) -> String {
    let mut out = format!("**{}**\n\n", caption(t).replace('|', "\\|"));
    out.push_str(&format!("| {} |\n", HEADER.join(" | ")));
    out.push_str("| :--- | ---: | ---: | ---: |\n");
    for (r, label) in ROW_LABELS.iter().enumerate() {
        let [x, y, z] = &t.stats.axes;
        out.push_str(&format!(
            "| {label} | {} | {} | {} |\n",
            fmt_cell(cell(x, r), decimals),
            fmt_cell(cell(y, r), decimals),
            fmt_cell(cell(z, r), decimals)
        ));
    }
    out
}

/// Several tables as Markdown, separated by blank lines.
#[must_use]
pub fn tables_to_markdown(tables: &[StatsTable], decimals: usize) -> String {
    tables
        .iter()
        .map(|t| to_markdown(t, decimals))
        .collect::<Vec<_>>()
        .join("\n")
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// The tables in one CSV file (RFC 4180, `\n` line ends), one row per table and statistic:
/// `table,role,model,n,statistic,dx_m,dy_m,dz_m`. Numbers are written in full precision
/// (Rust's shortest round-trip form); an undefined value is an empty field; `model` is empty
/// for overall tables. `statistic` is one of `min`, `max`, `mean`, `std_dev`, `rms`.
#[must_use]
pub fn tables_to_csv(tables: &[StatsTable]) -> String {
    const STAT_KEYS: [&str; 5] = ["min", "max", "mean", "std_dev", "rms"];
    let mut out = String::from("table,role,model,n,statistic,dx_m,dy_m,dz_m\n");
    for t in tables {
        let role = match t.role {
            super::data::PointRole::Check => "check",
            super::data::PointRole::Control => "control",
        };
        for (r, key) in STAT_KEYS.iter().enumerate() {
            let v = |a: &AxisStats| cell(a, r).map(|v| v.to_string()).unwrap_or_default();
            let [x, y, z] = &t.stats.axes;
            out.push_str(&format!(
                "{},{role},{},{},{key},{},{},{}\n",
                csv_field(&t.key),
                csv_field(t.model.as_deref().unwrap_or("")),
                t.stats.n,
                v(x),
                v(y),
                v(z)
            ));
        }
    }
    out
}

/// The tables as pretty-printed JSON (a list of [`StatsTable`]; `std_dev` is `null` when not
/// defined).
#[must_use]
pub fn tables_to_json(tables: &[StatsTable]) -> String {
    // Serialising plain structs of numbers and strings cannot fail; fall back to an empty
    // list rather than panic.
    serde_json::to_string_pretty(tables).unwrap_or_else(|_| "[]".to_string())
}
