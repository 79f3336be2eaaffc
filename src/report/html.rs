//! The self-contained HTML report: one file, no external resources (figures inline as SVG or
//! as base64 PNG data URIs, CSS inline), a summary block at the top and one section per topic.
//!
//! A small inline script sets `document.body.dataset.figuresLoaded` to the number of figures
//! that rendered (images with `naturalWidth > 0`, inline SVGs with a non-empty bounding box)
//! and `figuresTotal` to the number of figures, so a headless browser can check the page.

use super::data::{PointRole, ReportData};
use super::figures::{image_names, Figure};
use super::stats::StatsTable;
use super::{table, Embed, ReportOptions};
use std::fmt::Write as _;

/// Escapes `s` for HTML text and attribute values.
#[must_use]
pub fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// Standard base64 (RFC 4648, with padding).
#[must_use]
pub fn base64(bytes: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for chunk in bytes.chunks(3) {
        let b = [
            chunk[0],
            *chunk.get(1).unwrap_or(&0),
            *chunk.get(2).unwrap_or(&0),
        ];
        let n = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        out.push(A[(n >> 18) as usize & 63] as char);
        out.push(A[(n >> 12) as usize & 63] as char);
        out.push(if chunk.len() > 1 {
            A[(n >> 6) as usize & 63] as char
        } else {
            '='
        });
        out.push(if chunk.len() > 2 {
            A[n as usize & 63] as char
        } else {
            '='
        });
    }
    out
}

/// Renders the report with default options. Figures that cannot be drawn are replaced by a
/// visible error note (use [`super::render_report`] to get the error instead).
#[must_use]
pub fn render(data: &ReportData) -> String {
    let options = ReportOptions::default();
    let tables = super::stats::checkpoint_tables(&data.checkpoints);
    let mut notes = Vec::new();
    let figures = super::build_figures_lenient(data, &options, &mut notes);
    render_with(data, &figures, &tables, &options, &notes)
}

const CSS: &str = r#"
:root { --ink:#222; --muted:#5f6368; --line:#d9dce1; --bg:#f6f7f9; --accent:#0b5cad; }
* { box-sizing: border-box; }
body { margin:0; font: 15px/1.5 -apple-system, "Segoe UI", "DejaVu Sans", "Liberation Sans", Arial, sans-serif; color:var(--ink); background:var(--bg); }
header { background:#1d2b3a; color:#fff; padding:22px 40px; }
header h1 { margin:0 0 4px 0; font-size:26px; font-weight:600; }
header p { margin:0; color:#c9d3dd; font-size:13px; }
main { max-width:1100px; margin:0 auto; padding:24px 40px 60px; }
nav { font-size:14px; margin:0 0 18px; }
nav a { color:var(--accent); text-decoration:none; margin-right:16px; }
section { background:#fff; border:1px solid var(--line); border-radius:6px; padding:18px 24px; margin:0 0 22px; }
h2 { font-size:20px; margin:0 0 12px; border-bottom:2px solid var(--accent); padding-bottom:4px; }
h3 { font-size:16px; margin:18px 0 8px; }
.summary { display:grid; grid-template-columns:repeat(auto-fill,minmax(190px,1fr)); gap:12px; }
.card { border:1px solid var(--line); border-radius:5px; padding:10px 14px; background:#fbfcfd; }
.card .k { font-size:12px; color:var(--muted); letter-spacing:.02em; }
.card .v { font-size:19px; font-weight:600; font-variant-numeric:tabular-nums; }
.ok { color:#1b7f3b; } .bad { color:#b3261e; }
.tables { display:flex; flex-wrap:wrap; gap:6px 28px; align-items:flex-start; }
table { border-collapse:collapse; margin:6px 0 14px; font-variant-numeric:tabular-nums; font-size:14px; }
caption { text-align:left; font-weight:600; padding:4px 0; max-width:420px; }
th, td { border-bottom:1px solid var(--line); padding:4px 12px; }
th { background:#eef1f5; text-align:right; } th:first-child, td:first-child { text-align:left; }
td { text-align:right; } td.unit { text-align:left; }
figure { margin:14px 0 22px; }
figure svg, figure img { display:block; max-width:100%; height:auto; border:1px solid var(--line); border-radius:4px; background:#fff; }
figcaption { color:var(--muted); font-size:13px; margin-top:6px; max-width:900px; }
.note { color:var(--muted); font-size:13px; }
.error { color:#b3261e; border:1px solid #e8b4b0; background:#fdf1f0; padding:8px 12px; border-radius:4px; }
code { font-family:"DejaVu Sans Mono", monospace; font-size:13px; }
"#;

const SCRIPT: &str = r#"
window.addEventListener('load', function () {
  var n = 0, figs = document.querySelectorAll('figure.fig');
  figs.forEach(function (f) {
    var img = f.querySelector('img'), svg = f.querySelector('svg');
    if (img && img.complete && img.naturalWidth > 0) { n++; }
    else if (svg) { var b = svg.getBBox(); if (b.width > 0 && b.height > 0) { n++; } }
  });
  document.body.dataset.figuresLoaded = n;
  document.body.dataset.figuresTotal = figs.length;
});
"#;

fn stats_table_html(t: &StatsTable, decimals: usize) -> String {
    let mut s = format!(
        "<table class=\"stats\" data-key=\"{}\"><caption>{}</caption><thead><tr>",
        escape(&t.key),
        escape(&table::caption(t))
    );
    for h in table::HEADER {
        let _ = write!(s, "<th>{}</th>", escape(h));
    }
    s.push_str("</tr></thead><tbody>");
    // Reuse the text renderer's cells so all formats agree.
    let text = table::to_text(t, decimals);
    for (line, label) in text.lines().skip(2).zip(table::ROW_LABELS) {
        let cells: Vec<&str> = line[label.len()..].split_whitespace().collect();
        let _ = write!(s, "<tr><td>{}</td>", escape(label));
        for c in cells {
            let _ = write!(s, "<td>{}</td>", escape(c));
        }
        s.push_str("</tr>");
    }
    s.push_str("</tbody></table>\n");
    s
}

fn figure_html(f: &Figure, embed: Embed) -> String {
    let body = match embed {
        Embed::Svg => {
            // Drop an XML declaration if any; the SVG element itself is valid inline HTML.
            let svg = f.svg.trim_start();
            let svg = match svg.find("<svg") {
                Some(i) => &svg[i..],
                None => svg,
            };
            svg.replacen(
                "<svg",
                &format!("<svg role=\"img\" aria-label=\"{}\"", escape(&f.title)),
                1,
            )
        }
        Embed::Png => format!(
            "<img alt=\"{}\" src=\"data:image/png;base64,{}\">",
            escape(&f.title),
            base64(&f.png)
        ),
    };
    format!(
        "<figure class=\"fig\" id=\"fig-{}\" data-key=\"{}\">{}<figcaption><b>{}.</b> {}</figcaption></figure>\n",
        escape(&f.key),
        escape(&f.key),
        body,
        escape(&f.title),
        escape(&f.caption)
    )
}

fn fmt_opt(v: Option<f64>, decimals: usize) -> String {
    v.map_or_else(|| "–".to_string(), |v| format!("{v:.decimals$}"))
}

fn summary_html(data: &ReportData, tables: &[StatsTable], decimals: usize) -> String {
    let s = &data.summary;
    let mut cards: Vec<(String, String, &str)> = Vec::new();
    cards.push(("σ0 (a posteriori)".into(), fmt_opt(s.sigma0, 3), ""));
    cards.push((
        "RMS reprojection".into(),
        s.rms_reprojection_px
            .map_or_else(|| "–".into(), |v| format!("{v:.3} px")),
        "",
    ));
    let (conv, class) = match s.converged {
        Some(true) => ("converged", "ok"),
        Some(false) => ("NOT converged", "bad"),
        None => ("–", ""),
    };
    cards.push(("Convergence".into(), conv.into(), class));
    if let Some(it) = s.iterations {
        cards.push(("Iterations".into(), it.to_string(), ""));
    }
    if let Some(n) = s.n_observations {
        cards.push(("Observations".into(), n.to_string(), ""));
    }
    if let Some(t) = tables.iter().find(|t| t.key == "check_overall") {
        let [x, y, z] = t.stats.axes;
        cards.push(("Checkpoints".into(), t.stats.n.to_string(), ""));
        cards.push((
            "Checkpoint RMS E / N / H".into(),
            format!(
                "{:.p$} / {:.p$} / {:.p$} m",
                x.rms,
                y.rms,
                z.rms,
                p = decimals.min(4)
            ),
            "",
        ));
    }
    let mut out = String::from("<section id=\"summary\"><h2>Summary</h2><div class=\"summary\">");
    for (k, v, class) in &cards {
        let _ = write!(
            out,
            "<div class=\"card\"><div class=\"k\">{}</div><div class=\"v {class}\">{}</div></div>",
            escape(k),
            escape(v)
        );
    }
    for item in &s.items {
        let _ = write!(
            out,
            "<div class=\"card\"><div class=\"k\">{}</div><div class=\"v\">{}</div></div>",
            escape(&item.name),
            escape(&item.value)
        );
    }
    out.push_str("</div>");
    if let Some(t) = &s.termination {
        let _ = write!(out, "<p class=\"note\">Termination: {}</p>", escape(t));
    }
    out.push_str("</section>\n");
    out
}

/// Per-image residual statistics: `(image, n, rms_px)` with rms = sqrt(Σ|e|²/n) (OpenCV's
/// definition), in order of first appearance.
#[must_use]
pub fn image_rms(data: &ReportData) -> Vec<(String, usize, f64)> {
    image_names(&data.image_residuals)
        .into_iter()
        .map(|name| {
            let (n, ss) = data
                .image_residuals
                .iter()
                .filter(|o| o.image == name)
                .fold((0_usize, 0.0), |(n, s), o| {
                    (n + 1, s + o.ex_px * o.ex_px + o.ey_px * o.ey_px)
                });
            (name.to_string(), n, (ss / n.max(1) as f64).sqrt())
        })
        .collect()
}

/// Renders the report from already built figures and tables. `notes` are shown as error
/// notes (e.g. figures that could not be drawn).
#[must_use]
pub fn render_with(
    data: &ReportData,
    figures: &[Figure],
    tables: &[StatsTable],
    options: &ReportOptions,
    notes: &[String],
) -> String {
    let d = options.decimals;
    let fig = |key: &str| figures.iter().find(|f| f.key == key);
    let mut sections: Vec<(&str, &str, String)> = Vec::new();

    if !data.parameters.is_empty() {
        let mut s = String::from("<div class=\"tables\">");
        for (group, ps) in table::parameter_groups(&data.parameters) {
            let _ = write!(
                s,
                "<table class=\"params\"><caption>{}</caption><thead><tr>",
                escape(&group)
            );
            for h in table::PARAMETER_HEADER {
                let _ = write!(s, "<th>{}</th>", escape(h));
            }
            s.push_str("</tr></thead><tbody>");
            for p in ps {
                let (v, sg) = table::format_value_sigma(p);
                let _ = write!(
                    s,
                    "<tr><td>{}</td><td>{}</td><td>{}</td><td class=\"unit\">{}</td></tr>",
                    escape(&p.name),
                    escape(&v),
                    escape(&sg),
                    escape(&p.unit)
                );
            }
            s.push_str("</tbody></table>\n");
        }
        s.push_str("</div>\n<p class=\"note\">Std Dev: a-posteriori standard deviation from the covariance of the adjustment.</p>\n");
        sections.push(("parameters", "Parameters", s));
    }

    for (role, id, name) in [
        (PointRole::Check, "checkpoints", "Checkpoints"),
        (PointRole::Control, "control", "Control points"),
    ] {
        let role_tables: Vec<&StatsTable> = tables.iter().filter(|t| t.role == role).collect();
        if role_tables.is_empty() {
            continue;
        }
        let mut s = String::from(
            "<p class=\"note\">Residuals are computed − reference in the local ENU mapping frame \
             (dX east, dY north, dZ up), metres. Std Dev is the sample standard deviation \
             (divisor n − 1); RMS is √(Σd²/n).</p>\n",
        );
        s.push_str("<div class=\"tables\">");
        for t in role_tables {
            s.push_str(&stats_table_html(t, d));
        }
        s.push_str("</div>\n");
        let key = match role {
            PointRole::Check => "checkpoint_residuals",
            PointRole::Control => "control_residuals",
        };
        if let Some(f) = fig(key) {
            s.push_str(&figure_html(f, options.embed));
        }
        sections.push((id, name, s));
    }

    if !data.image_residuals.is_empty() {
        let mut s = String::from("<table class=\"images\"><caption>Residuals per image (RMS = √(Σ|e|²/n), px)</caption><thead><tr><th>Image</th><th>Points</th><th>RMS (px)</th></tr></thead><tbody>");
        for (name, n, rms) in image_rms(data) {
            let _ = write!(
                s,
                "<tr><td>{}</td><td>{n}</td><td>{rms:.3}</td></tr>",
                escape(&name)
            );
        }
        s.push_str("</tbody></table>\n");
        for key in ["image_residuals", "sensor_residuals", "coverage"] {
            if let Some(f) = fig(key) {
                s.push_str(&figure_html(f, options.embed));
            }
        }
        sections.push(("images", "Image residuals and coverage", s));
    }
    if !data.rejected.is_empty() {
        let mut s = String::from("<table class=\"images\"><caption>Rejected by data snooping (Baarda's w-test), in rejection order; left out of the solution and the statistics</caption><thead><tr><th>#</th><th>Kind</th><th>Image</th><th>Label</th><th>w</th><th>r</th><th>Residual (px)</th></tr></thead><tbody>");
        for (k, r) in data.rejected.iter().enumerate() {
            let res = r
                .residual_px
                .map_or_else(String::new, |e| format!("({:.3}, {:.3})", e[0], e[1]));
            let _ = write!(
                s,
                "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{:.2}</td><td>{:.3}</td><td>{res}</td></tr>",
                k + 1,
                escape(&r.kind),
                escape(r.image.as_deref().unwrap_or("")),
                escape(r.label.as_deref().unwrap_or("")),
                r.w,
                r.redundancy_number
            );
        }
        s.push_str("</tbody></table>\n");
        sections.push(("rejected", "Rejected observations", s));
    }
    if let Some(f) = fig("distortion") {
        sections.push(("distortion", "Distortion", figure_html(f, options.embed)));
    }
    if let Some(f) = fig("correlation") {
        sections.push(("correlation", "Correlations", figure_html(f, options.embed)));
    }
    if let Some(f) = fig("trajectory") {
        sections.push(("trajectory", "Trajectory", figure_html(f, options.embed)));
    }

    let mut out = String::from("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n");
    let _ = writeln!(out, "<title>{}</title>", escape(&data.title));
    let _ = writeln!(out, "<style>{CSS}</style>\n</head>\n<body>");
    let _ = writeln!(
        out,
        "<header><h1>{}</h1><p>boresight {} calibration report</p></header>\n<main>",
        escape(&data.title),
        env!("CARGO_PKG_VERSION")
    );
    out.push_str("<nav><a href=\"#summary\">Summary</a>");
    for (id, name, _) in &sections {
        let _ = write!(out, "<a href=\"#{id}\">{}</a>", escape(name));
    }
    out.push_str("</nav>\n");
    for n in notes {
        let _ = writeln!(out, "<p class=\"error\">{}</p>", escape(n));
    }
    out.push_str(&summary_html(data, tables, d));
    for (id, name, body) in &sections {
        let _ = writeln!(
            out,
            "<section id=\"{id}\"><h2>{}</h2>\n{body}</section>",
            escape(name)
        );
    }
    let _ = write!(
        out,
        "</main>\n<script>{SCRIPT}</script>\n</body>\n</html>\n"
    );
    out
}
