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

// ---------------------------------------------------------------------------------------------
// Parameter tables
// ---------------------------------------------------------------------------------------------

use super::data::ParameterEstimate;

/// Header of the parameter tables.
pub const PARAMETER_HEADER: [&str; 4] = ["Parameter", "Value", "Std Dev", "Unit"];

/// Value and σ as shown: σ with two significant digits and the value to the same decimal
/// place; without σ, the value with six significant digits. A fixed parameter shows `fixed`.
#[must_use]
pub fn format_value_sigma(p: &ParameterEstimate) -> (String, String) {
    match p.sigma {
        Some(s) if s > 0.0 && s.is_finite() && !p.fixed => {
            let decimals = (1 - s.log10().floor() as i64).clamp(0, 12) as usize;
            (format!("{:.decimals$}", p.value), format!("{s:.decimals$}"))
        }
        _ => {
            let mag = if p.value == 0.0 {
                0
            } else {
                p.value.abs().log10().floor() as i64
            };
            let decimals = (5 - mag).clamp(0, 12) as usize;
            let sigma = if p.fixed { "fixed" } else { "-" };
            (format!("{:.decimals$}", p.value), sigma.to_string())
        }
    }
}

/// The parameters grouped by [`ParameterEstimate::group`] in order of first appearance
/// (`None` is the group "Parameters").
#[must_use]
pub fn parameter_groups(params: &[ParameterEstimate]) -> Vec<(String, Vec<&ParameterEstimate>)> {
    let mut groups: Vec<(String, Vec<&ParameterEstimate>)> = Vec::new();
    for p in params {
        let g = p.group.clone().unwrap_or_else(|| "Parameters".to_string());
        match groups.iter_mut().find(|(name, _)| *name == g) {
            Some((_, v)) => v.push(p),
            None => groups.push((g, vec![p])),
        }
    }
    groups
}

/// The parameter tables as aligned text, one block per group (a caption line, a header, one
/// row per parameter, numbers right-aligned).
#[must_use]
pub fn parameters_to_text(params: &[ParameterEstimate]) -> String {
    let mut out = Vec::new();
    for (group, ps) in parameter_groups(params) {
        let rows: Vec<[String; 4]> = ps
            .iter()
            .map(|p| {
                let (v, s) = format_value_sigma(p);
                [p.name.clone(), v, s, p.unit.clone()]
            })
            .collect();
        let mut w = PARAMETER_HEADER.map(|h| h.chars().count());
        for r in &rows {
            for (wi, c) in w.iter_mut().zip(r) {
                *wi = (*wi).max(c.chars().count());
            }
        }
        let line = |c: [&str; 4]| {
            format!(
                "{:<w0$}  {:>w1$}  {:>w2$}  {:<w3$}",
                c[0],
                c[1],
                c[2],
                c[3],
                w0 = w[0],
                w1 = w[1],
                w2 = w[2],
                w3 = w[3]
            )
            .trim_end()
            .to_string()
                + "\n"
        };
        let mut s = format!("{group}\n");
        s.push_str(&line(PARAMETER_HEADER));
        for r in &rows {
            s.push_str(&line([&r[0], &r[1], &r[2], &r[3]]));
        }
        out.push(s);
    }
    out.join("\n")
}

/// The parameter tables as Markdown, one table per group under a bold caption.
#[must_use]
pub fn parameters_to_markdown(params: &[ParameterEstimate]) -> String {
    let mut out = Vec::new();
    for (group, ps) in parameter_groups(params) {
        let mut s = format!(
            "**{}**\n\n| {} |\n| :--- | ---: | ---: | :--- |\n",
            group.replace('|', "\\|"),
            PARAMETER_HEADER.join(" | ")
        );
        for p in ps {
            let (v, sg) = format_value_sigma(p);
            s.push_str(&format!(
                "| {} | {v} | {sg} | {} |\n",
                p.name.replace('|', "\\|"),
                p.unit.replace('|', "\\|")
            ));
        }
        out.push(s);
    }
    out.join("\n")
}

/// The parameters as CSV: `group,name,value,sigma,unit,fixed`, full precision, empty `sigma`
/// when not given.
#[must_use]
pub fn parameters_to_csv(params: &[ParameterEstimate]) -> String {
    let mut out = String::from("group,name,value,sigma,unit,fixed\n");
    for p in params {
        out.push_str(&format!(
            "{},{},{},{},{},{}\n",
            csv_field(p.group.as_deref().unwrap_or("")),
            csv_field(&p.name),
            p.value,
            p.sigma.map(|s| s.to_string()).unwrap_or_default(),
            csv_field(&p.unit),
            p.fixed
        ));
    }
    out
}
