//! `report`: tables, figures and a self-contained HTML report of a calibration or a
//! georeferencing check.
//!
//! This module only renders. It takes plain data values ([`ReportData`], serde form in
//! `report.json`, schema in [`data`]) and never depends on the calibration workflows, so
//! any stage (or another tool) can feed it.
//!
//! - [`stats`]: per-axis Mean, Minimum, Maximum, sample Std Dev (n − 1) and RMS of control
//!   and checkpoint residuals, overall and per stereo model (the seed's Tables 1-6).
//! - [`table`]: those statistics as aligned text (the seed's layout), Markdown, CSV, JSON.
//! - [`figures`]: residual maps (seed Figures 5, 6), image residuals per image and over the
//!   sensor, target coverage, distortion curves, the correlation heatmap, the trajectory with
//!   exposure stations (seed Figures 3, 10); SVG and PNG.
//! - [`html`]: one HTML file with everything embedded.
//! - [`write_report`]: writes `report.html`, `figures/*.svg|png`, `tables/*.csv|md|txt|json`
//!   atomically.
//!
//! ```
//! use boresight::report::{CheckpointResidual, PointRole, stats::checkpoint_tables, table};
//! let p = |dx: f64| CheckpointResidual {
//!     label: "T1".into(), role: PointRole::Check, model: None,
//!     x_m: 0.0, y_m: 0.0, z_m: 0.0, dx_m: dx, dy_m: 0.0, dz_m: 0.0,
//! };
//! let tables = checkpoint_tables(&[p(-0.01), p(0.01)]);
//! assert_eq!(tables[0].stats.axes[0].rms, 0.01);
//! assert!(table::to_text(&tables[0], 4).contains("RMS (m)"));
//! ```

#![deny(missing_docs)]

pub mod data;
pub mod figures;
pub mod html;
pub mod stats;
pub mod table;

pub use data::{
    CheckpointResidual, CorrelationMatrix, DistortionCurve, DistortionSample, ExposureStation,
    ImageResidual, ParameterEstimate, PointRole, RejectedObservation, ReportData, SensorSize,
    Summary, SummaryItem, TrajectoryPoint,
};

use crate::io_util::{write_atomic, OutputError};
use figures::{
    render, CorrelationHeatmap, CoverageHeatmap, DistortionPlot, Figure, ImageResidualPanels, Plot,
    ResidualMap, SensorResidualGrid, TrajectoryPlot,
};
use std::path::{Path, PathBuf};

/// Errors of the report module.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ReportError {
    /// `report.json` is not valid JSON or does not match the schema.
    #[error("{path}:{line}:{column}: {message}")]
    Json {
        /// The file (or source name) being parsed.
        path: String,
        /// 1-based line of the error.
        line: usize,
        /// 1-based column of the error.
        column: usize,
        /// What is wrong.
        message: String,
    },
    /// A value the report cannot render.
    #[error("{field}: {reason}")]
    Invalid {
        /// The offending field, e.g. `correlation.values[3]`.
        field: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A figure could not be drawn or encoded.
    #[error("figure {figure}: {message}")]
    Plot {
        /// The figure key.
        figure: String,
        /// The plotting backend's message.
        message: String,
    },
    /// An input file could not be read.
    #[error("cannot read {path}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// An output file could not be written (or exists without `force`).
    #[error(transparent)]
    Output(#[from] OutputError),
}

/// How figures are embedded in the HTML file.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Embed {
    /// Inline `<svg>` elements (sharp at any zoom, text searchable). Default.
    #[default]
    Svg,
    /// `<img>` elements with base64 PNG data URIs.
    Png,
}

/// Options of the report.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReportOptions {
    /// Decimals of the statistics tables (text, Markdown, HTML). CSV and JSON carry full
    /// precision.
    pub decimals: usize,
    /// Draw text in the figures: `None` = when a font can be loaded ([`figures::text_available`]).
    pub figure_text: Option<bool>,
    /// How figures go into the HTML file.
    pub embed: Embed,
    /// Grid columns of the sensor figures.
    pub sensor_grid_cols: usize,
}

impl Default for ReportOptions {
    fn default() -> Self {
        Self {
            decimals: 4,
            figure_text: None,
            embed: Embed::Svg,
            sensor_grid_cols: 12,
        }
    }
}

fn one<P: Plot>(
    plot: &P,
    key: &str,
    title: &str,
    caption: String,
    text: bool,
) -> Result<Figure, ReportError> {
    let (svg, png) = render(plot, key, text)?;
    Ok(Figure {
        key: key.to_string(),
        title: title.to_string(),
        caption,
        svg,
        png,
    })
}

/// Builds every figure the data allow, each as a `Result`, in report order.
fn figure_results(data: &ReportData, options: &ReportOptions) -> Vec<Result<Figure, ReportError>> {
    let text = options.figure_text.unwrap_or_else(figures::text_available);
    let mut out = Vec::new();
    for (role, key, title) in [
        (
            PointRole::Check,
            "checkpoint_residuals",
            "Checkpoint residuals",
        ),
        (
            PointRole::Control,
            "control_residuals",
            "Ground control point residuals",
        ),
    ] {
        let map = ResidualMap::new(&data.checkpoints, role);
        if map.points.is_empty() {
            continue;
        }
        let (scale, len, zmax) = map.scale();
        let caption = format!(
            "Plan view, easting and northing in metres. Arrows: horizontal residuals (computed − \
             reference) exaggerated ×{scale:.0}; the legend arrow is {}. Colour: height residual \
             dZ, blue negative, red positive, ±{}.",
            figures::format_length_m(len),
            figures::format_length_m(zmax)
        );
        out.push(one(&map, key, title, caption, text));
    }
    if !data.image_residuals.is_empty() {
        let obs = &data.image_residuals;
        let panels = ImageResidualPanels {
            obs,
            sensor: data.sensor,
        };
        let (scale, len) = panels.scale();
        let n_img = figures::image_names(obs).len();
        let shown = if n_img > ImageResidualPanels::MAX_PANELS {
            format!(
                " The first {} of {n_img} images are shown.",
                ImageResidualPanels::MAX_PANELS
            )
        } else {
            String::new()
        };
        out.push(one(
            &panels,
            "image_residuals",
            "Image residuals per image",
            format!(
                "Each panel is one image frame (pixels, y down, origin at the centre of the \
                 top-left pixel) with its observations (dots, the image's target coverage; \
                 count in brackets) and residuals projected − observed, exaggerated ×{scale:.0} \
                 (legend arrow {} px).{shown}",
                figures::format_number(len)
            ),
            text,
        ));
        let grid = SensorResidualGrid {
            obs,
            sensor: data.sensor,
            cols: options.sensor_grid_cols,
        };
        out.push(one(
            &grid,
            "sensor_residuals",
            "Mean image residual over the sensor",
            "Residuals of all images binned over the sensor: the mean residual vector of each \
             cell, drawn from the cell centre and coloured by its length. A systematic \
             pattern (radial or tangential) points to unmodelled distortion; random \
             directions mean the model fits."
                .to_string(),
            text,
        ));
        let cov = CoverageHeatmap {
            obs,
            sensor: data.sensor,
            cols: options.sensor_grid_cols,
        };
        out.push(one(
            &cov,
            "coverage",
            "Target coverage over the sensor",
            "Number of observations per sensor cell, all images. Empty (light) cells are not \
             constrained by the data; distortion there is extrapolated."
                .to_string(),
            text,
        ));
    }
    if !data.distortion.is_empty() {
        out.push(one(
            &DistortionPlot {
                curves: &data.distortion,
            },
            "distortion",
            "Radial distortion",
            "Radial displacement (distorted − undistorted radius, px) against the radius from \
             the principal point (px). The shaded region beyond the dashed line is outside the \
             observed radius: the curve there is extrapolated."
                .to_string(),
            text,
        ));
    }
    if let Some(m) = &data.correlation {
        if !m.names.is_empty() {
            out.push(one(
                &CorrelationHeatmap { matrix: m },
                "correlation",
                "Parameter correlations",
                "Correlation coefficients of the estimated parameters (from the covariance \
                 matrix): blue −1, grey 0, red +1. |r| close to 1 means the data cannot \
                 separate the two parameters."
                    .to_string(),
                text,
            ));
        }
    }
    if !data.trajectory.is_empty() || !data.exposures.is_empty() {
        out.push(one(
            &TrajectoryPlot {
                trajectory: &data.trajectory,
                exposures: &data.exposures,
                ground: &data.checkpoints,
            },
            "trajectory",
            "Trajectory and exposure stations",
            "Plan view in the local ENU mapping frame (metres). Grey line: trajectory (green \
             dot: start); orange dots: camera exposure stations with a tick along the heading; \
             blue triangles: control points; pink crosses: checkpoints."
                .to_string(),
            text,
        ));
    }
    out
}

/// Builds every figure the data allow, in report order.
///
/// # Errors
/// The first [`ReportError::Plot`] of a figure that cannot be drawn.
pub fn build_figures(
    data: &ReportData,
    options: &ReportOptions,
) -> Result<Vec<Figure>, ReportError> {
    figure_results(data, options).into_iter().collect()
}

/// As [`build_figures`], but a figure that fails is left out and its error pushed to `notes`.
pub(crate) fn build_figures_lenient(
    data: &ReportData,
    options: &ReportOptions,
    notes: &mut Vec<String>,
) -> Vec<Figure> {
    figure_results(data, options)
        .into_iter()
        .filter_map(|r| r.map_err(|e| notes.push(e.to_string())).ok())
        .collect()
}

/// A fully rendered report, in memory.
#[derive(Debug, Clone)]
pub struct RenderedReport {
    /// The HTML page.
    pub html: String,
    /// The figures.
    pub figures: Vec<Figure>,
    /// The statistics tables.
    pub tables: Vec<stats::StatsTable>,
}

/// Renders tables, figures and the HTML page.
///
/// # Errors
/// [`ReportError::Invalid`] for data that fail [`ReportData::validate`]; [`ReportError::Plot`]
/// when a figure cannot be drawn.
pub fn render_report(
    data: &ReportData,
    options: &ReportOptions,
) -> Result<RenderedReport, ReportError> {
    data.validate()?;
    let tables = stats::checkpoint_tables(&data.checkpoints);
    let figures = build_figures(data, options)?;
    let html = html::render_with(data, &figures, &tables, options, &[]);
    Ok(RenderedReport {
        html,
        figures,
        tables,
    })
}

/// Renders the report and writes, below `dir`: `report.html`; `figures/KEY.svg` and
/// `figures/KEY.png` per figure; `tables/checkpoint_stats.{csv,md,txt,json}` (all statistics
/// tables in one file each), `tables/parameters.{csv,md,txt}` and `tables/image_rms.csv`. Every file is written atomically;
/// existing files are replaced only with `force`. Returns the written paths.
///
/// # Errors
/// As [`render_report`]; [`ReportError::Output`] when a file exists without `force` (checked
/// for all files before anything is written) or cannot be written.
pub fn write_report(
    dir: &Path,
    data: &ReportData,
    options: &ReportOptions,
    force: bool,
) -> Result<Vec<PathBuf>, ReportError> {
    let r = render_report(data, options)?;
    let mut files: Vec<(PathBuf, Vec<u8>)> = vec![(dir.join("report.html"), r.html.into_bytes())];
    for f in &r.figures {
        files.push((
            dir.join("figures").join(format!("{}.svg", f.key)),
            f.svg.clone().into_bytes(),
        ));
        files.push((
            dir.join("figures").join(format!("{}.png", f.key)),
            f.png.clone(),
        ));
    }
    if !r.tables.is_empty() {
        let t = dir.join("tables");
        let d = options.decimals;
        files.push((
            t.join("checkpoint_stats.csv"),
            table::tables_to_csv(&r.tables).into_bytes(),
        ));
        files.push((
            t.join("checkpoint_stats.md"),
            table::tables_to_markdown(&r.tables, d).into_bytes(),
        ));
        files.push((
            t.join("checkpoint_stats.txt"),
            table::tables_to_text(&r.tables, d).into_bytes(),
        ));
        files.push((
            t.join("checkpoint_stats.json"),
            table::tables_to_json(&r.tables).into_bytes(),
        ));
    }
    if !data.parameters.is_empty() {
        let t = dir.join("tables");
        let ps = &data.parameters;
        files.push((
            t.join("parameters.csv"),
            table::parameters_to_csv(ps).into_bytes(),
        ));
        files.push((
            t.join("parameters.md"),
            table::parameters_to_markdown(ps).into_bytes(),
        ));
        files.push((
            t.join("parameters.txt"),
            table::parameters_to_text(ps).into_bytes(),
        ));
    }
    if !data.image_residuals.is_empty() {
        let mut csv = String::from("image,n,rms_px\n");
        for (name, n, rms) in html::image_rms(data) {
            let name = if name.contains([',', '"', '\n']) {
                format!("\"{}\"", name.replace('"', "\"\""))
            } else {
                name
            };
            csv.push_str(&format!("{name},{n},{rms}\n"));
        }
        files.push((dir.join("tables").join("image_rms.csv"), csv.into_bytes()));
    }
    if !data.rejected.is_empty() {
        let q = |x: &str| {
            if x.contains([',', '"', '\n']) {
                format!("\"{}\"", x.replace('"', "\"\""))
            } else {
                x.to_string()
            }
        };
        let mut csv = String::from("order,kind,image,label,w,redundancy_number,ex_px,ey_px\n");
        for (k, r) in data.rejected.iter().enumerate() {
            let (ex, ey) = r.residual_px.map_or((String::new(), String::new()), |e| {
                (e[0].to_string(), e[1].to_string())
            });
            csv.push_str(&format!(
                "{},{},{},{},{},{},{ex},{ey}\n",
                k + 1,
                q(&r.kind),
                q(r.image.as_deref().unwrap_or("")),
                q(r.label.as_deref().unwrap_or("")),
                r.w,
                r.redundancy_number
            ));
        }
        files.push((dir.join("tables").join("rejected.csv"), csv.into_bytes()));
    }
    if !force {
        if let Some((p, _)) = files.iter().find(|(p, _)| p.exists()) {
            return Err(OutputError::Exists { path: p.clone() }.into());
        }
    }
    for (p, bytes) in &files {
        write_atomic(p, bytes, force)?;
    }
    Ok(files.into_iter().map(|(p, _)| p).collect())
}

/// Reads `DIR/report.json` and writes the report into `DIR` (see [`write_report`]).
///
/// # Errors
/// [`ReportError::Read`] when `report.json` cannot be read, [`ReportError::Json`] when it does
/// not parse, and the errors of [`write_report`].
pub fn report_dir(
    dir: &Path,
    options: &ReportOptions,
    force: bool,
) -> Result<Vec<PathBuf>, ReportError> {
    let path = dir.join("report.json");
    let text = std::fs::read_to_string(&path).map_err(|source| ReportError::Read {
        path: path.clone(),
        source,
    })?;
    let data = ReportData::from_json(&text, &path.display().to_string())?;
    write_report(dir, &data, options, force)
}
