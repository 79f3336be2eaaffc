//! Figures, drawn with plotters into SVG and PNG.
//!
//! Each figure is drawn once by generic code into any plotters backend and rendered by
//! [`render`] into both an SVG text and a PNG file. The figures:
//! - [`ResidualMap`]: control or checkpoint residuals on a plan map (seed Figures 5 and 6):
//!   horizontal residuals as exaggerated arrows with a scale arrow in the legend, the height
//!   residual as the arrow colour (diverging scale with a colour bar).
//! - [`ImageResidualPanels`]: per image, the observations over the image frame (its target
//!   coverage) with their residual vectors.
//! - [`SensorResidualGrid`]: residuals of all images accumulated over the sensor, as the mean
//!   vector per grid cell, which reveals unmodelled distortion as a systematic pattern.
//! - [`CoverageHeatmap`]: the number of observations per sensor grid cell, all images.
//! - [`DistortionPlot`]: radial distortion (px) against radius (px), the region beyond the
//!   observed radius shaded.
//! - [`CorrelationHeatmap`]: the correlation matrix with parameter labels.
//! - [`TrajectoryPlot`]: the trajectory in plan view with exposure stations (seed Figures 3
//!   and 10) and the ground points.
//!
//! Map figures use equal scales on both axes (metres east and north); image figures show the
//! frame in the OpenCV pixel convention with y down.
//!
//! ## Text and fonts
//! Text is drawn with the system's sans-serif font (plotters' `ttf` feature, via fontconfig).
//! On a machine without fonts, [`text_available`] is false and the figures are drawn without
//! any text (no titles, tick labels or legend words); the HTML report carries the captions
//! and units in its own text, so it stays readable.

use super::data::{
    CheckpointResidual, CorrelationMatrix, DistortionCurve, ExposureStation, ImageResidual,
    PointRole, SensorSize, TrajectoryPoint,
};
use super::ReportError;
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// Result type of drawing into a backend.
pub type DrawResult<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

/// A figure that can be drawn into any plotters backend.
pub trait Plot {
    /// Size of the figure in pixels (SVG user units), width and height.
    fn size(&self) -> (u32, u32);
    /// Draws the figure into `root` (which covers the whole backend). When `text` is false no
    /// text is drawn at all.
    ///
    /// # Errors
    /// A plotters drawing error (backend or font).
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>, text: bool)
        -> DrawResult<DB>;
}

/// One rendered figure.
#[derive(Debug, Clone)]
pub struct Figure {
    /// A file-name-safe key, e.g. `checkpoint_residuals`; files are `KEY.svg` and `KEY.png`.
    pub key: String,
    /// The figure title.
    pub title: String,
    /// A caption explaining what is shown, units and conventions.
    pub caption: String,
    /// The SVG document.
    pub svg: String,
    /// The PNG file.
    pub png: Vec<u8>,
}

/// Whether plotters can load a font on this machine (checked once per call; cheap after the
/// first time since plotters caches the font).
#[must_use]
pub fn text_available() -> bool {
    FontDesc::new(FontFamily::SansSerif, 12.0, FontStyle::Normal)
        .box_size("Ag")
        .is_ok()
}

/// Renders `plot` into an SVG text and a PNG file (RGB, 8 bit).
///
/// # Errors
/// [`ReportError::Plot`] naming `key` when drawing or PNG encoding fails.
pub fn render<P: Plot>(plot: &P, key: &str, text: bool) -> Result<(String, Vec<u8>), ReportError> {
    let err = |message: String| ReportError::Plot {
        figure: key.to_string(),
        message,
    };
    let (w, h) = plot.size();
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area();
        plot.draw(&root, text).map_err(|e| err(e.to_string()))?;
        root.present().map_err(|e| err(e.to_string()))?;
    }
    let mut buf = vec![0_u8; w as usize * h as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        plot.draw(&root, text).map_err(|e| err(e.to_string()))?;
        root.present().map_err(|e| err(e.to_string()))?;
    }
    let mut png = Vec::new();
    {
        use image::ImageEncoder;
        image::codecs::png::PngEncoder::new(&mut png)
            .write_image(&buf, w, h, image::ExtendedColorType::Rgb8)
            .map_err(|e| err(e.to_string()))?;
    }
    Ok((svg, png))
}

// ---------------------------------------------------------------------------------------------
// Shared drawing helpers
// ---------------------------------------------------------------------------------------------

const FONT: &str = "sans-serif";
const INK: RGBColor = RGBColor(40, 40, 40);
const GRID: RGBColor = RGBColor(225, 225, 225);
/// Colours for several series (Okabe–Ito, colour-blind safe).
const PALETTE: [RGBColor; 7] = [
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(230, 159, 0),
    RGBColor(86, 180, 233),
    RGBColor(0, 0, 0),
];

fn lerp(a: RGBColor, b: RGBColor, t: f64) -> RGBColor {
    let t = t.clamp(0.0, 1.0);
    let c = |x: u8, y: u8| (f64::from(x) + (f64::from(y) - f64::from(x)) * t).round() as u8;
    RGBColor(c(a.0, b.0), c(a.1, b.1), c(a.2, b.2))
}

/// Diverging colour map on [−1, 1]: blue, light grey, red (ColorBrewer RdBu end points).
#[must_use]
pub fn diverging(t: f64) -> RGBColor {
    let blue = RGBColor(33, 102, 172);
    let mid = RGBColor(235, 235, 235);
    let red = RGBColor(178, 24, 43);
    if t < 0.0 {
        lerp(mid, blue, -t)
    } else {
        lerp(mid, red, t)
    }
}

/// Diverging colour map on [−1, 1] with a mid grey dark enough for thin arrows on white.
#[must_use]
pub fn diverging_dark(t: f64) -> RGBColor {
    let mid = RGBColor(130, 130, 130);
    if t < 0.0 {
        lerp(mid, RGBColor(33, 102, 172), -t)
    } else {
        lerp(mid, RGBColor(190, 20, 40), t)
    }
}

/// Sequential colour map on [0, 1] (a viridis approximation by five stops).
#[must_use]
pub fn sequential(t: f64) -> RGBColor {
    const STOPS: [RGBColor; 5] = [
        RGBColor(68, 1, 84),
        RGBColor(59, 82, 139),
        RGBColor(33, 145, 140),
        RGBColor(94, 201, 98),
        RGBColor(253, 231, 37),
    ];
    let t = t.clamp(0.0, 1.0) * 4.0;
    let i = (t.floor() as usize).min(3);
    lerp(STOPS[i], STOPS[i + 1], t - i as f64)
}

/// The "nice" number (1, 2 or 5 times a power of ten) nearest below-or-at `v` (v > 0).
#[must_use]
pub fn nice_floor(v: f64) -> f64 {
    if !(v.is_finite() && v > 0.0) {
        return 1.0;
    }
    let p = 10_f64.powf(v.log10().floor());
    let m = v / p;
    let n = if m >= 5.0 {
        5.0
    } else if m >= 2.0 {
        2.0
    } else {
        1.0
    };
    n * p
}

/// A length in metres written with a convenient unit (mm below 1 cm... m above).
#[must_use]
pub fn format_length_m(v: f64) -> String {
    let a = v.abs();
    if a > 0.0 && a < 0.01 {
        trim_num(v * 1000.0, "mm")
    } else if a > 0.0 && a < 1.0 {
        trim_num(v * 100.0, "cm")
    } else {
        trim_num(v, "m")
    }
}

/// `v` with at most three decimals, trailing zeros removed (`0.5`, `12`).
#[must_use]
pub fn format_number(v: f64) -> String {
    let s = format!("{v:.3}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

fn trim_num(v: f64, unit: &str) -> String {
    let s = format!("{v:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    format!("{s} {unit}")
}

fn font(size: f64) -> TextStyle<'static> {
    (FONT, size).into_font().color(&INK)
}

fn draw_text<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    text: bool,
    s: &str,
    at: (i32, i32),
    style: TextStyle<'_>,
) -> DrawResult<DB> {
    if text && !s.is_empty() {
        root.draw(&Text::new(s.to_string(), at, style))?;
    }
    Ok(())
}

/// Draws an arrow from `from` to `to` in backend pixels.
fn arrow<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    from: (f64, f64),
    to: (f64, f64),
    color: RGBColor,
    width: u32,
) -> DrawResult<DB> {
    let (dx, dy) = (to.0 - from.0, to.1 - from.1);
    let len = dx.hypot(dy);
    if len < 0.5 {
        return Ok(());
    }
    let head = (0.35 * len).clamp(3.0, 9.0);
    let (ux, uy) = (dx / len, dy / len);
    let back = (to.0 - ux * head, to.1 - uy * head);
    let half = head * 0.45;
    let p = |x: f64, y: f64| (x.round() as i32, y.round() as i32);
    root.draw(&PathElement::new(
        vec![p(from.0, from.1), p(back.0, back.1)],
        color.stroke_width(width),
    ))?;
    root.draw(&Polygon::new(
        vec![
            p(to.0, to.1),
            p(back.0 - uy * half, back.1 + ux * half),
            p(back.0 + uy * half, back.1 - ux * half),
        ],
        color.filled(),
    ))?;
    Ok(())
}

/// Fixed layout of a single-panel chart, so that the plotting area (and hence an equal
/// aspect ratio) is known before the chart is built.
#[derive(Debug, Clone, Copy)]
struct Layout {
    width: u32,
    height: u32,
    margin: u32,
    caption: u32,
    left: u32,
    bottom: u32,
    right: u32,
}

impl Layout {
    fn plot_size(&self) -> (f64, f64) {
        let w = self
            .width
            .saturating_sub(2 * self.margin + self.left + self.right);
        let h = self
            .height
            .saturating_sub(2 * self.margin + self.caption + self.bottom);
        (f64::from(w.max(1)), f64::from(h.max(1)))
    }
}

/// Ranges `(x0..x1, y0..y1)` around the points with equal metres per pixel on both axes for a
/// plotting area of `plot_px` pixels, padded by `pad` (fraction of the extent).
fn equal_aspect_ranges(
    pts: impl Iterator<Item = (f64, f64)>,
    plot_px: (f64, f64),
    pad: f64,
) -> ((f64, f64), (f64, f64)) {
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for (x, y) in pts {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if x0 > x1 {
        (x0, x1, y0, y1) = (-1.0, 1.0, -1.0, 1.0);
    }
    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    let span = ((x1 - x0).max(y1 - y0) * (1.0 + 2.0 * pad)).max(1e-9);
    let (mut rx, mut ry) = ((x1 - x0) * (1.0 + 2.0 * pad), (y1 - y0) * (1.0 + 2.0 * pad));
    rx = rx.max(span * 0.05);
    ry = ry.max(span * 0.05);
    let m_per_px = (rx / plot_px.0).max(ry / plot_px.1);
    let (hx, hy) = (m_per_px * plot_px.0 / 2.0, m_per_px * plot_px.1 / 2.0);
    ((cx - hx, cx + hx), (cy - hy, cy + hy))
}

/// A vertical colour bar at pixel rectangle `(x, y, w, h)`, from `lo` (bottom) to `hi` (top).
#[allow(clippy::too_many_arguments)]
fn colour_bar<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    text: bool,
    (x, y, w, h): (i32, i32, i32, i32),
    map: impl Fn(f64) -> RGBColor,
    lo: f64,
    hi: f64,
    title: &str,
    fmt: impl Fn(f64) -> String,
) -> DrawResult<DB> {
    let steps = h.max(1);
    for k in 0..steps {
        let t = 1.0 - f64::from(k) / f64::from(steps - 1).max(1.0);
        root.draw(&Rectangle::new(
            [(x, y + k), (x + w, y + k + 1)],
            map(lo + (hi - lo) * t).filled(),
        ))?;
    }
    root.draw(&Rectangle::new(
        [(x, y), (x + w, y + h)],
        INK.stroke_width(1),
    ))?;
    let left = Pos::new(HPos::Left, VPos::Center);
    for (v, yy) in [(hi, y), ((lo + hi) / 2.0, y + h / 2), (lo, y + h)] {
        root.draw(&PathElement::new(vec![(x + w, yy), (x + w + 4, yy)], INK))?;
        draw_text(root, text, &fmt(v), (x + w + 6, yy), font(12.0).pos(left))?;
    }
    draw_text(
        root,
        text,
        title,
        (x + w / 2, y - 10),
        font(13.0).pos(Pos::new(HPos::Center, VPos::Bottom)),
    )
}

/// The chart type of every x–y figure.
type XyChart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// An x–y chart on `body` with light grid, axes and (when `text`) the axis descriptions
/// `desc` = (x, y); label area sizes `label_px` = (bottom, left).
fn xy_chart<'a, DB: DrawingBackend>(
    body: &DrawingArea<DB, Shift>,
    label_px: (u32, u32),
    x: std::ops::Range<f64>,
    y: std::ops::Range<f64>,
    desc: (&str, &str),
    text: bool,
) -> Result<XyChart<'a, DB>, DrawingAreaErrorKind<DB::ErrorType>> {
    let mut chart = ChartBuilder::on(body)
        .x_label_area_size(label_px.0)
        .y_label_area_size(label_px.1)
        .build_cartesian_2d(x, y)?;
    let mut mesh = chart.configure_mesh();
    mesh.light_line_style(TRANSPARENT)
        .bold_line_style(GRID)
        .axis_style(INK);
    if text {
        mesh.x_desc(desc.0)
            .y_desc(desc.1)
            .label_style(font(15.0))
            .axis_desc_style(font(16.0));
    } else {
        mesh.x_labels(0).y_labels(0);
    }
    mesh.draw()?;
    Ok(chart)
}

fn caption_text<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    text: bool,
    title: &str,
    width: u32,
) -> DrawResult<DB> {
    draw_text(
        root,
        text,
        title,
        ((width / 2) as i32, 8),
        font(20.0).pos(Pos::new(HPos::Center, VPos::Top)),
    )
}

// ---------------------------------------------------------------------------------------------
// Residual map (seed Figures 5 and 6)
// ---------------------------------------------------------------------------------------------

/// Control or checkpoint residuals on a plan map: arrows = horizontal residuals (dX, dY)
/// exaggerated by [`ResidualMap::scale`], colour = dZ on a symmetric diverging scale.
#[derive(Debug, Clone)]
pub struct ResidualMap<'a> {
    /// The points (all of them are drawn; filter by role before).
    pub points: Vec<&'a CheckpointResidual>,
    /// The figure title.
    pub title: String,
    /// Draw point labels (when there are few points).
    pub labels: bool,
}

impl<'a> ResidualMap<'a> {
    /// The map of the points of `role`.
    #[must_use]
    pub fn new(points: &'a [CheckpointResidual], role: PointRole) -> Self {
        let points: Vec<&CheckpointResidual> = points.iter().filter(|p| p.role == role).collect();
        let title = match role {
            PointRole::Control => "Ground control point residuals",
            PointRole::Check => "Checkpoint residuals",
        };
        Self {
            labels: points.len() <= 40,
            points,
            title: title.to_string(),
        }
    }

    const LAYOUT: Layout = Layout {
        width: 900,
        height: 720,
        margin: 12,
        caption: 34,
        left: 80,
        bottom: 50,
        right: 110,
    };

    fn ranges(&self) -> ((f64, f64), (f64, f64)) {
        equal_aspect_ranges(
            self.points.iter().map(|p| (p.x_m, p.y_m)),
            Self::LAYOUT.plot_size(),
            0.08,
        )
    }

    /// The exaggeration: map metres per residual metre, chosen so that the largest horizontal
    /// residual is drawn at about 8 % of the map width. Returns (scale, scale-arrow length in
    /// residual metres, largest |dZ|).
    #[must_use]
    pub fn scale(&self) -> (f64, f64, f64) {
        let ((x0, x1), _) = self.ranges();
        let hmax = self
            .points
            .iter()
            .map(|p| p.dx_m.hypot(p.dy_m))
            .fold(0.0, f64::max);
        let zmax = self.points.iter().map(|p| p.dz_m.abs()).fold(0.0, f64::max);
        if hmax <= 0.0 {
            return (1.0, 0.0, zmax);
        }
        let scale = 0.08 * (x1 - x0) / hmax;
        (scale, nice_floor(hmax), zmax)
    }
}

impl Plot for ResidualMap<'_> {
    fn size(&self) -> (u32, u32) {
        (Self::LAYOUT.width, Self::LAYOUT.height)
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        text: bool,
    ) -> DrawResult<DB> {
        let l = Self::LAYOUT;
        root.fill(&WHITE)?;
        caption_text(root, text, &self.title, l.width)?;
        let ((x0, x1), (y0, y1)) = self.ranges();
        let (scale, scale_len, zmax) = self.scale();
        let body = root.margin(l.margin + l.caption, l.margin, l.margin, l.margin + l.right);
        let chart = xy_chart(
            &body,
            (l.bottom, l.left),
            x0..x1,
            y0..y1,
            ("Easting (m)", "Northing (m)"),
            text,
        )?;
        let zr = if zmax > 0.0 { zmax } else { 1.0 };
        for p in &self.points {
            let c = diverging_dark(p.dz_m / zr);
            let a = chart.backend_coord(&(p.x_m, p.y_m));
            let b = chart.backend_coord(&(p.x_m + scale * p.dx_m, p.y_m + scale * p.dy_m));
            let af = (f64::from(a.0), f64::from(a.1));
            arrow(root, af, (f64::from(b.0), f64::from(b.1)), c, 2)?;
            root.draw(&Circle::new(a, 4, c.filled()))?;
            root.draw(&Circle::new(a, 4, INK.stroke_width(1)))?;
            if self.labels {
                draw_text(
                    root,
                    text,
                    &p.label,
                    (a.0 + 6, a.1 + 4),
                    font(11.0).color(&RGBColor(90, 90, 90)),
                )?;
            }
        }
        // Legend: scale arrow, upper left of the plotting area.
        let (px0, px1) = chart.plotting_area().get_pixel_range();
        let (lx, ly) = (px0.start + 10, px1.start + 10);
        let arrow_px = {
            let a = chart.backend_coord(&(x0, y0));
            let b = chart.backend_coord(&(x0 + scale * scale_len, y0));
            f64::from(b.0 - a.0)
        };
        let box_w = (arrow_px as i32).max(60) + 24;
        root.draw(&Rectangle::new(
            [(lx, ly), (lx + box_w, ly + 44)],
            WHITE.mix(0.92).filled(),
        ))?;
        root.draw(&Rectangle::new(
            [(lx, ly), (lx + box_w, ly + 44)],
            INK.mix(0.6),
        ))?;
        if scale_len > 0.0 {
            arrow(
                root,
                (f64::from(lx + 12), f64::from(ly + 30)),
                (f64::from(lx + 12) + arrow_px, f64::from(ly + 30)),
                INK,
                2,
            )?;
            draw_text(
                root,
                text,
                &format_length_m(scale_len),
                (lx + 12, ly + 6),
                font(13.0).pos(Pos::new(HPos::Left, VPos::Top)),
            )?;
        }
        // Colour bar for dZ.
        let bar_x = (l.width - l.margin - l.right + 30) as i32;
        let bar_y = px1.start + 30;
        let bar_h = (px1.end - px1.start - 60).max(40);
        colour_bar(
            root,
            text,
            (bar_x, bar_y, 18, bar_h),
            |t| diverging_dark(t / zr),
            -zr,
            zr,
            "dZ",
            format_length_m,
        )
    }
}

// ---------------------------------------------------------------------------------------------
// Image residuals
// ---------------------------------------------------------------------------------------------

/// The image frame: from the sensor size, or the bounding box of the observations.
fn frame(sensor: Option<SensorSize>, obs: &[ImageResidual]) -> (f64, f64) {
    if let Some(s) = sensor {
        return (f64::from(s.width_px.max(1)), f64::from(s.height_px.max(1)));
    }
    let w = obs.iter().map(|o| o.x_px).fold(1.0, f64::max);
    let h = obs.iter().map(|o| o.y_px).fold(1.0, f64::max);
    (w.ceil() + 1.0, h.ceil() + 1.0)
}

/// Image names in order of first appearance.
#[must_use]
pub fn image_names(obs: &[ImageResidual]) -> Vec<&str> {
    let mut names: Vec<&str> = Vec::new();
    let mut seen = std::collections::HashSet::new();
    for o in obs {
        if seen.insert(o.image.as_str()) {
            names.push(&o.image);
        }
    }
    names
}

/// Per image: the frame, the observations (dots: the image's target coverage) and their
/// residual vectors, all images at one common exaggeration. At most
/// [`ImageResidualPanels::MAX_PANELS`] images are drawn (the first ones).
#[derive(Debug, Clone)]
pub struct ImageResidualPanels<'a> {
    /// The observations.
    pub obs: &'a [ImageResidual],
    /// The frame size.
    pub sensor: Option<SensorSize>,
}

impl ImageResidualPanels<'_> {
    /// The largest number of panels drawn.
    pub const MAX_PANELS: usize = 30;
    const WIDTH: u32 = 1000;

    fn grid(&self) -> (usize, usize, u32, u32) {
        let n = image_names(self.obs).len().clamp(1, Self::MAX_PANELS);
        let cols = (n as f64).sqrt().ceil().clamp(1.0, 6.0) as usize;
        let rows = n.div_ceil(cols);
        let (fw, fh) = frame(self.sensor, self.obs);
        let cell_w = Self::WIDTH / cols as u32;
        let cell_h = ((f64::from(cell_w) - 16.0) * fh / fw + 34.0).round() as u32;
        (cols, rows, cell_w, cell_h)
    }

    /// Exaggeration (frame pixels per residual pixel) and scale-arrow length (px): the 95th
    /// percentile of |e| is drawn at 10 % of the frame width.
    #[must_use]
    pub fn scale(&self) -> (f64, f64) {
        residual_scale(
            self.obs.iter().map(|o| o.ex_px.hypot(o.ey_px)),
            frame(self.sensor, self.obs).0,
            0.10,
        )
    }
}

fn residual_scale(mags: impl Iterator<Item = f64>, extent: f64, frac: f64) -> (f64, f64) {
    let mut m: Vec<f64> = mags.filter(|v| v.is_finite()).collect();
    m.sort_by(f64::total_cmp);
    let Some(&last) = m.last() else {
        return (1.0, 0.0);
    };
    let p95 = m[((m.len() as f64 * 0.95) as usize).min(m.len() - 1)];
    let r = if p95 > 0.0 { p95 } else { last };
    if r <= 0.0 {
        return (1.0, 0.0);
    }
    // The legend arrow: a 1-2-5 length up to 2.5 × the reference magnitude, so that it is
    // long enough to read in small panels.
    (frac * extent / r, nice_floor(2.5 * r))
}

const TOP_STRIP: u32 = 70;

/// Draws the scale arrow "length px" at (x, y).
fn px_scale_legend<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    text: bool,
    (x, y): (i32, i32),
    arrow_px: f64,
    len_px: f64,
) -> DrawResult<DB> {
    if len_px <= 0.0 {
        return Ok(());
    }
    arrow(
        root,
        (f64::from(x), f64::from(y)),
        (f64::from(x) + arrow_px, f64::from(y)),
        INK,
        2,
    )?;
    draw_text(
        root,
        text,
        &format!("{} px", format_number(len_px)),
        (x + arrow_px as i32 + 8, y),
        font(13.0).pos(Pos::new(HPos::Left, VPos::Center)),
    )
}

impl Plot for ImageResidualPanels<'_> {
    fn size(&self) -> (u32, u32) {
        let (_, rows, _, cell_h) = self.grid();
        (Self::WIDTH, TOP_STRIP + rows as u32 * cell_h)
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        text: bool,
    ) -> DrawResult<DB> {
        root.fill(&WHITE)?;
        caption_text(root, text, "Image residuals per image", Self::WIDTH)?;
        let (cols, _, cell_w, cell_h) = self.grid();
        let (fw, fh) = frame(self.sensor, self.obs);
        let (scale, len) = self.scale();
        let panel_px = f64::from(cell_w) - 16.0;
        px_scale_legend(root, text, (20, 50), len * scale * panel_px / fw, len)?;
        let names = image_names(self.obs);
        for (k, name) in names.iter().take(Self::MAX_PANELS).enumerate() {
            let (c, r) = ((k % cols) as u32, (k / cols) as u32);
            let (ox, oy) = (c * cell_w + 8, TOP_STRIP + r * cell_h);
            let to_px = |x: f64, y: f64| {
                (
                    f64::from(ox) + x / fw * panel_px,
                    f64::from(oy + 26) + y / fh * (f64::from(cell_h) - 34.0),
                )
            };
            let (a, b) = (to_px(0.0, 0.0), to_px(fw, fh));
            root.draw(&Rectangle::new(
                [(a.0 as i32, a.1 as i32), (b.0 as i32, b.1 as i32)],
                RGBColor(248, 248, 248).filled(),
            ))?;
            root.draw(&Rectangle::new(
                [(a.0 as i32, a.1 as i32), (b.0 as i32, b.1 as i32)],
                INK.mix(0.5),
            ))?;
            let mut n = 0;
            for o in self.obs.iter().filter(|o| o.image == *name) {
                n += 1;
                let p = to_px(o.x_px, o.y_px);
                let q = to_px(o.x_px + scale * o.ex_px, o.y_px + scale * o.ey_px);
                root.draw(&Circle::new(
                    (p.0 as i32, p.1 as i32),
                    2,
                    PALETTE[0].filled(),
                ))?;
                arrow(root, p, q, PALETTE[1], 1)?;
            }
            draw_text(
                root,
                text,
                &format!("{name} ({n})"),
                (ox as i32, (oy + 20) as i32),
                font(12.0).pos(Pos::new(HPos::Left, VPos::Bottom)),
            )?;
        }
        Ok(())
    }
}

/// Grid of cells over the sensor: `(cols, rows)` with square-ish cells.
fn sensor_grid(fw: f64, fh: f64, target_cols: usize) -> (usize, usize) {
    let cols = target_cols.max(1);
    let rows = ((cols as f64) * fh / fw).round().max(1.0) as usize;
    (cols, rows)
}

/// Per grid cell over the sensor: number of observations and mean residual.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CellMean {
    /// Observations in the cell.
    pub count: usize,
    /// Mean x residual, pixels (0 when empty).
    pub ex_px: f64,
    /// Mean y residual, pixels.
    pub ey_px: f64,
}

/// Bins the observations of all images into a `cols × rows` grid over the frame
/// `(0..fw, 0..fh)` (pixels, OpenCV convention; points outside go to the nearest edge cell).
/// Row-major, row 0 at the top (y = 0).
#[must_use]
pub fn bin_residuals(
    obs: &[ImageResidual],
    fw: f64,
    fh: f64,
    cols: usize,
    rows: usize,
) -> Vec<CellMean> {
    let mut cells = vec![
        CellMean {
            count: 0,
            ex_px: 0.0,
            ey_px: 0.0
        };
        cols * rows
    ];
    if cols == 0 || rows == 0 {
        return cells;
    }
    for o in obs {
        let c = ((o.x_px / fw * cols as f64).floor().max(0.0) as usize).min(cols - 1);
        let r = ((o.y_px / fh * rows as f64).floor().max(0.0) as usize).min(rows - 1);
        let cell = &mut cells[r * cols + c];
        cell.count += 1;
        cell.ex_px += o.ex_px;
        cell.ey_px += o.ey_px;
    }
    for cell in &mut cells {
        if cell.count > 0 {
            cell.ex_px /= cell.count as f64;
            cell.ey_px /= cell.count as f64;
        }
    }
    cells
}

/// Residuals of all images accumulated over the sensor: the mean residual vector of each grid
/// cell, drawn from the cell centre, coloured by its length. A systematic pattern (radial,
/// tangential) points to unmodelled distortion.
#[derive(Debug, Clone)]
pub struct SensorResidualGrid<'a> {
    /// The observations.
    pub obs: &'a [ImageResidual],
    /// The frame size.
    pub sensor: Option<SensorSize>,
    /// Number of grid columns (rows follow the aspect ratio).
    pub cols: usize,
}

const SENSOR_W: u32 = 900;

fn sensor_layout(fw: f64, fh: f64) -> (f64, f64, f64, f64, u32) {
    // Returns (x0, y0, width, height) of the frame in pixels and the figure height.
    let frame_w = f64::from(SENSOR_W) - 60.0 - 150.0;
    let frame_h = frame_w * fh / fw;
    (
        60.0,
        f64::from(TOP_STRIP),
        frame_w,
        frame_h,
        TOP_STRIP + frame_h as u32 + 50,
    )
}

impl Plot for SensorResidualGrid<'_> {
    fn size(&self) -> (u32, u32) {
        let (fw, fh) = frame(self.sensor, self.obs);
        (SENSOR_W, sensor_layout(fw, fh).4)
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        text: bool,
    ) -> DrawResult<DB> {
        root.fill(&WHITE)?;
        caption_text(
            root,
            text,
            "Mean image residual over the sensor (all images)",
            SENSOR_W,
        )?;
        let (fw, fh) = frame(self.sensor, self.obs);
        let (x0, y0, w, h, _) = sensor_layout(fw, fh);
        let (cols, rows) = sensor_grid(fw, fh, self.cols);
        let cells = bin_residuals(self.obs, fw, fh, cols, rows);
        let (cw, ch) = (w / cols as f64, h / rows as f64);
        let emax = cells
            .iter()
            .map(|c| c.ex_px.hypot(c.ey_px))
            .fold(0.0, f64::max);
        // The longest mean vector spans 90 % of a cell.
        let scale_px = if emax > 0.0 {
            0.9 * cw.min(ch) / emax
        } else {
            0.0
        };
        let len = if emax > 0.0 { nice_floor(emax) } else { 0.0 };
        px_scale_legend(root, text, (20, 50), len * scale_px, len)?;
        let p = |x: f64, y: f64| (x.round() as i32, y.round() as i32);
        root.draw(&Rectangle::new(
            [p(x0, y0), p(x0 + w, y0 + h)],
            RGBColor(250, 250, 250).filled(),
        ))?;
        for r in 0..=rows {
            let y = y0 + r as f64 * ch;
            root.draw(&PathElement::new(vec![p(x0, y), p(x0 + w, y)], GRID))?;
        }
        for c in 0..=cols {
            let x = x0 + c as f64 * cw;
            root.draw(&PathElement::new(vec![p(x, y0), p(x, y0 + h)], GRID))?;
        }
        root.draw(&Rectangle::new([p(x0, y0), p(x0 + w, y0 + h)], INK))?;
        for (i, cell) in cells.iter().enumerate() {
            if cell.count == 0 {
                continue;
            }
            let (c, r) = (i % cols, i / cols);
            let centre = (x0 + (c as f64 + 0.5) * cw, y0 + (r as f64 + 0.5) * ch);
            let m = cell.ex_px.hypot(cell.ey_px);
            let colour = sequential(if emax > 0.0 { m / emax } else { 0.0 } * 0.85);
            root.draw(&Circle::new(p(centre.0, centre.1), 2, colour.filled()))?;
            arrow(
                root,
                centre,
                (
                    centre.0 + scale_px * cell.ex_px,
                    centre.1 + scale_px * cell.ey_px,
                ),
                colour,
                2,
            )?;
        }
        // Axis ticks: frame corners in pixels.
        frame_axes(root, text, (x0, y0, w, h), fw, fh)?;
        colour_bar(
            root,
            text,
            (
                (x0 + w + 40.0) as i32,
                (y0 + 20.0) as i32,
                18,
                (h - 40.0).max(40.0) as i32,
            ),
            |t| sequential(if emax > 0.0 { t / emax * 0.85 } else { 0.0 }),
            0.0,
            emax,
            "|mean e| (px)",
            |v| format!("{v:.2}"),
        )
    }
}

/// The number of observations per sensor grid cell, all images: where the calibration has
/// data. Cell counts are written in the cells.
#[derive(Debug, Clone)]
pub struct CoverageHeatmap<'a> {
    /// The observations.
    pub obs: &'a [ImageResidual],
    /// The frame size.
    pub sensor: Option<SensorSize>,
    /// Number of grid columns.
    pub cols: usize,
}

impl Plot for CoverageHeatmap<'_> {
    fn size(&self) -> (u32, u32) {
        let (fw, fh) = frame(self.sensor, self.obs);
        (SENSOR_W, sensor_layout(fw, fh).4)
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        text: bool,
    ) -> DrawResult<DB> {
        root.fill(&WHITE)?;
        let n_img = image_names(self.obs).len();
        caption_text(
            root,
            text,
            &format!(
                "Target coverage: observations per cell ({} images, {} points)",
                n_img,
                self.obs.len()
            ),
            SENSOR_W,
        )?;
        let (fw, fh) = frame(self.sensor, self.obs);
        let (x0, y0, w, h, _) = sensor_layout(fw, fh);
        let (cols, rows) = sensor_grid(fw, fh, self.cols);
        let cells = bin_residuals(self.obs, fw, fh, cols, rows);
        let (cw, ch) = (w / cols as f64, h / rows as f64);
        let cmax = cells.iter().map(|c| c.count).max().unwrap_or(0).max(1) as f64;
        let p = |x: f64, y: f64| (x.round() as i32, y.round() as i32);
        for (i, cell) in cells.iter().enumerate() {
            let (c, r) = (i % cols, i / cols);
            let a = (x0 + c as f64 * cw, y0 + r as f64 * ch);
            let colour = if cell.count == 0 {
                RGBColor(245, 245, 245)
            } else {
                sequential(cell.count as f64 / cmax)
            };
            root.draw(&Rectangle::new(
                [p(a.0, a.1), p(a.0 + cw, a.1 + ch)],
                colour.filled(),
            ))?;
            if cell.count > 0 && cw >= 24.0 {
                let ink = if (cell.count as f64 / cmax) > 0.6 {
                    BLACK
                } else {
                    WHITE
                };
                draw_text(
                    root,
                    text,
                    &cell.count.to_string(),
                    p(a.0 + cw / 2.0, a.1 + ch / 2.0),
                    font(11.0)
                        .color(&ink)
                        .pos(Pos::new(HPos::Center, VPos::Center)),
                )?;
            }
        }
        root.draw(&Rectangle::new([p(x0, y0), p(x0 + w, y0 + h)], INK))?;
        frame_axes(root, text, (x0, y0, w, h), fw, fh)?;
        colour_bar(
            root,
            text,
            (
                (x0 + w + 40.0) as i32,
                (y0 + 20.0) as i32,
                18,
                (h - 40.0).max(40.0) as i32,
            ),
            |t| sequential(t / cmax),
            0.0,
            cmax,
            "count",
            |v| format!("{v:.0}"),
        )
    }
}

/// Frame corner labels and axis names around the sensor frame at `(x0, y0, w, h)` pixels.
#[allow(clippy::too_many_arguments)]
fn frame_axes<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    text: bool,
    (x0, y0, w, h): (f64, f64, f64, f64),
    fw: f64,
    fh: f64,
) -> DrawResult<DB> {
    let p = |x: f64, y: f64| (x.round() as i32, y.round() as i32);
    let top = Pos::new(HPos::Center, VPos::Top);
    let right = Pos::new(HPos::Right, VPos::Center);
    draw_text(root, text, "0", p(x0, y0 + h + 6.0), font(12.0).pos(top))?;
    draw_text(
        root,
        text,
        &format!("{fw:.0}"),
        p(x0 + w, y0 + h + 6.0),
        font(12.0).pos(top),
    )?;
    draw_text(root, text, "0", p(x0 - 6.0, y0), font(12.0).pos(right))?;
    draw_text(
        root,
        text,
        &format!("{fh:.0}"),
        p(x0 - 6.0, y0 + h),
        font(12.0).pos(right),
    )?;
    draw_text(
        root,
        text,
        "x (px)",
        p(x0 + w / 2.0, y0 + h + 8.0),
        font(13.0).pos(top),
    )?;
    draw_text(
        root,
        text,
        "y (px, down)",
        p(x0 - 6.0, y0 + h / 2.0),
        font(12.0).pos(right),
    )
}

// ---------------------------------------------------------------------------------------------
// Distortion curves
// ---------------------------------------------------------------------------------------------

/// Radial distortion (px) against radius (px); the region beyond the smallest
/// `valid_radius_px` of the curves is shaded and marked "extrapolated".
#[derive(Debug, Clone)]
pub struct DistortionPlot<'a> {
    /// The curves.
    pub curves: &'a [DistortionCurve],
}

impl Plot for DistortionPlot<'_> {
    fn size(&self) -> (u32, u32) {
        (900, 560)
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        text: bool,
    ) -> DrawResult<DB> {
        root.fill(&WHITE)?;
        caption_text(root, text, "Radial distortion", 900)?;
        let samples = || self.curves.iter().flat_map(|c| c.samples.iter());
        let rmax = samples().map(|s| s.radius_px).fold(0.0, f64::max).max(1.0);
        let (mut lo, mut hi) = samples().fold((0.0_f64, 0.0_f64), |(a, b), s| {
            (a.min(s.radial_px), b.max(s.radial_px))
        });
        if hi - lo <= 0.0 {
            (lo, hi) = (-1.0, 1.0);
        }
        let pad = 0.06 * (hi - lo);
        let body = root.margin(46, 12, 12, 24);
        let mut chart = xy_chart(
            &body,
            (50, 80),
            0.0..rmax * 1.02,
            (lo - pad)..(hi + pad),
            ("Radius (px)", "Radial distortion (px)"),
            text,
        )?;
        let valid = self
            .curves
            .iter()
            .filter_map(|c| c.valid_radius_px)
            .fold(f64::INFINITY, f64::min);
        if valid.is_finite() && valid < rmax * 1.02 {
            chart.draw_series(std::iter::once(Rectangle::new(
                [(valid, lo - pad), (rmax * 1.02, hi + pad)],
                RGBColor(150, 150, 150).mix(0.18).filled(),
            )))?;
            chart.draw_series(DashedLineSeries::new(
                vec![(valid, lo - pad), (valid, hi + pad)],
                6,
                4,
                INK.stroke_width(1),
            ))?;
            let at = chart.backend_coord(&(valid, hi + pad));
            draw_text(
                root,
                text,
                "extrapolated →",
                (at.0 + 6, at.1 + 6),
                font(12.0).pos(Pos::new(HPos::Left, VPos::Top)),
            )?;
        }
        chart.draw_series(LineSeries::new(
            vec![(0.0, 0.0), (rmax * 1.02, 0.0)],
            INK.mix(0.4),
        ))?;
        for (i, c) in self.curves.iter().enumerate() {
            let colour = PALETTE[i % PALETTE.len()];
            let s = chart.draw_series(LineSeries::new(
                c.samples.iter().map(|s| (s.radius_px, s.radial_px)),
                colour.stroke_width(2),
            ))?;
            if text {
                s.label(c.label.clone()).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
                });
            }
        }
        if text && !self.curves.is_empty() {
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::LowerLeft)
                .background_style(WHITE.mix(0.9))
                .border_style(INK.mix(0.5))
                .label_font(font(15.0))
                .draw()?;
        }
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------------
// Correlation heatmap
// ---------------------------------------------------------------------------------------------

/// The correlation matrix as a heatmap (blue −1, grey 0, red +1) with the parameter names on
/// both axes and the values in the cells (when there are at most 20 parameters).
#[derive(Debug, Clone)]
pub struct CorrelationHeatmap<'a> {
    /// The matrix.
    pub matrix: &'a CorrelationMatrix,
}

impl CorrelationHeatmap<'_> {
    fn geometry(&self) -> (f64, f64, f64, u32, u32) {
        let n = self.matrix.names.len().max(1);
        let longest = self
            .matrix
            .names
            .iter()
            .map(|s| s.chars().count())
            .max()
            .unwrap_or(1);
        let label = (longest as f64 * 7.5 + 16.0).clamp(40.0, 200.0);
        let cell = (640.0 / n as f64).clamp(8.0, 56.0);
        let side = cell * n as f64;
        let w = (label + side + 130.0).max(420.0) as u32;
        let h = (48.0 + side + label + 20.0) as u32;
        (label, cell, side, w, h)
    }
}

impl Plot for CorrelationHeatmap<'_> {
    fn size(&self) -> (u32, u32) {
        let g = self.geometry();
        (g.3, g.4)
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        text: bool,
    ) -> DrawResult<DB> {
        root.fill(&WHITE)?;
        let (label, cell, side, w, _) = self.geometry();
        caption_text(root, text, "Parameter correlations", w)?;
        let (x0, y0) = (label, 48.0);
        let n = self.matrix.names.len();
        let p = |x: f64, y: f64| (x.round() as i32, y.round() as i32);
        for (i, row) in self.matrix.values.iter().enumerate() {
            for (j, &v) in row.iter().enumerate() {
                let a = (x0 + j as f64 * cell, y0 + i as f64 * cell);
                root.draw(&Rectangle::new(
                    [p(a.0, a.1), p(a.0 + cell, a.1 + cell)],
                    diverging(v).filled(),
                ))?;
                if n <= 20 && cell >= 26.0 {
                    let ink = if v.abs() > 0.6 { WHITE } else { BLACK };
                    draw_text(
                        root,
                        text,
                        &format!("{:.2}", if v.abs() < 0.005 { 0.0 } else { v }),
                        p(a.0 + cell / 2.0, a.1 + cell / 2.0),
                        font((cell / 3.6).min(13.0))
                            .color(&ink)
                            .pos(Pos::new(HPos::Center, VPos::Center)),
                    )?;
                }
            }
        }
        root.draw(&Rectangle::new([p(x0, y0), p(x0 + side, y0 + side)], INK))?;
        let fs = (cell * 0.55).clamp(8.0, 13.0);
        for (i, name) in self.matrix.names.iter().enumerate() {
            let c = i as f64 * cell + cell / 2.0;
            draw_text(
                root,
                text,
                name,
                p(x0 - 6.0, y0 + c),
                font(fs).pos(Pos::new(HPos::Right, VPos::Center)),
            )?;
            draw_text(
                root,
                text,
                name,
                p(x0 + c, y0 + side + 6.0),
                font(fs)
                    .transform(FontTransform::Rotate90)
                    .pos(Pos::new(HPos::Left, VPos::Center)),
            )?;
        }
        colour_bar(
            root,
            text,
            (
                (x0 + side + 30.0) as i32,
                (y0 + 20.0) as i32,
                18,
                (side - 40.0).max(40.0) as i32,
            ),
            diverging,
            -1.0,
            1.0,
            "r",
            |v| format!("{v:+.1}"),
        )
    }
}

// ---------------------------------------------------------------------------------------------
// Trajectory
// ---------------------------------------------------------------------------------------------

/// The trajectory in plan view with the exposure stations (seed Figures 3 and 10) and, when
/// given, the control and checkpoints.
#[derive(Debug, Clone)]
pub struct TrajectoryPlot<'a> {
    /// The trajectory.
    pub trajectory: &'a [TrajectoryPoint],
    /// The exposure stations.
    pub exposures: &'a [ExposureStation],
    /// Ground points (drawn as triangles for control, crosses for checkpoints).
    pub ground: &'a [CheckpointResidual],
}

impl TrajectoryPlot<'_> {
    const LAYOUT: Layout = Layout {
        width: 900,
        height: 720,
        margin: 12,
        caption: 34,
        left: 90,
        bottom: 50,
        right: 12,
    };
}

impl Plot for TrajectoryPlot<'_> {
    fn size(&self) -> (u32, u32) {
        (Self::LAYOUT.width, Self::LAYOUT.height)
    }

    fn draw<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        text: bool,
    ) -> DrawResult<DB> {
        let l = Self::LAYOUT;
        root.fill(&WHITE)?;
        caption_text(
            root,
            text,
            "Trajectory and exposure stations (plan view)",
            l.width,
        )?;
        let pts = self
            .trajectory
            .iter()
            .map(|p| (p.x_m, p.y_m))
            .chain(self.exposures.iter().map(|e| (e.x_m, e.y_m)))
            .chain(self.ground.iter().map(|g| (g.x_m, g.y_m)));
        let ((x0, x1), (y0, y1)) = equal_aspect_ranges(pts, l.plot_size(), 0.05);
        let body = root.margin(l.margin + l.caption, l.margin, l.margin, l.margin + l.right);
        let mut chart = xy_chart(
            &body,
            (l.bottom, l.left),
            x0..x1,
            y0..y1,
            ("Easting (m)", "Northing (m)"),
            text,
        )?;
        let traj_c = RGBColor(120, 120, 120);
        if !self.trajectory.is_empty() {
            let s = chart.draw_series(LineSeries::new(
                self.trajectory.iter().map(|p| (p.x_m, p.y_m)),
                traj_c.stroke_width(2),
            ))?;
            if text {
                s.label("trajectory").legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], traj_c.stroke_width(2))
                });
            }
            let start = self.trajectory[0];
            chart.draw_series(std::iter::once(Circle::new(
                (start.x_m, start.y_m),
                5,
                PALETTE[2].filled(),
            )))?;
        }
        let ec = PALETTE[1];
        // Heading ticks: 18 px along the heading (clockwise from north).
        for e in self.exposures {
            if let Some(hd) = e.heading_rad {
                let a = chart.backend_coord(&(e.x_m, e.y_m));
                let b = (
                    f64::from(a.0) + 18.0 * hd.sin(),
                    f64::from(a.1) - 18.0 * hd.cos(),
                );
                root.draw(&PathElement::new(
                    vec![a, (b.0 as i32, b.1 as i32)],
                    ec.stroke_width(2),
                ))?;
            }
        }
        let s = chart.draw_series(
            self.exposures
                .iter()
                .map(|e| Circle::new((e.x_m, e.y_m), 4, ec.filled())),
        )?;
        if text && !self.exposures.is_empty() {
            s.label("exposure station")
                .legend(move |(x, y)| Circle::new((x + 10, y), 4, ec.filled()));
        }
        let gc = PALETTE[0];
        let control: Vec<_> = self
            .ground
            .iter()
            .filter(|g| g.role == PointRole::Control)
            .collect();
        let check: Vec<_> = self
            .ground
            .iter()
            .filter(|g| g.role == PointRole::Check)
            .collect();
        let s = chart.draw_series(
            control
                .iter()
                .map(|g| TriangleMarker::new((g.x_m, g.y_m), 6, gc.filled())),
        )?;
        if text && !control.is_empty() {
            s.label("control point")
                .legend(move |(x, y)| TriangleMarker::new((x + 10, y), 6, gc.filled()));
        }
        let kc = PALETTE[3];
        let s = chart.draw_series(
            check
                .iter()
                .map(|g| Cross::new((g.x_m, g.y_m), 5, kc.stroke_width(2))),
        )?;
        if text && !check.is_empty() {
            s.label("checkpoint")
                .legend(move |(x, y)| Cross::new((x + 10, y), 5, kc.stroke_width(2)));
        }
        if text {
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperRight)
                .background_style(WHITE.mix(0.9))
                .border_style(INK.mix(0.5))
                .label_font(font(15.0))
                .draw()?;
        }
        Ok(())
    }
}
