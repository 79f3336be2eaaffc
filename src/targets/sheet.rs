//! Printable target sheets: SVG at exact physical scale (and PDF, see [`render_pdf`]).
//!
//! # Sheet frame
//! Page coordinates are millimetres from the **top-left corner of the page, x right, y down**
//! (SVG's frame). The SVG has `width="…mm" height="…mm"` and a `viewBox` of the same numbers,
//! so one user unit is exactly one millimetre on paper when printed at 100 % ("actual size",
//! no "fit to page"). Each target's pattern is drawn as [`TargetPattern::is_dark_at`] defines
//! it, with the print's y up turned into the page's y down: a point at angle θ
//! counter-clockwise from 3 o'clock and distance ρ from the centre `(cx, cy)` is drawn at
//! `(cx + ρ cos θ, cy − ρ sin θ)`. Runs of adjacent filled sectors are one exact SVG arc path
//! (an annular sector), so no hairline seams appear between neighbouring sectors.
//!
//! # Layout
//! Targets fill a grid of square cells of side `2 × quiet zone radius`, each with the target's
//! number printed under it, inside the page margins, between a header line (family, sizes,
//! polarity, page number) and a footer with a 100 mm scale bar (shorter on pages narrower
//! than 100 mm plus margins). Crop marks stand at the corners of the target area and cut
//! marks at the cell corners. Targets that do not fit one page continue on further pages
//! ([`SheetLayout::pages`]); a page too small for even one target is an error.
//!
//! ```
//! use boresight::targets::sheet::{layout, render_svg, PageSize, SheetSpec};
//! use boresight::targets::{parse_id_list, Family, Polarity};
//! let spec = SheetSpec {
//!     family: Some(Family::Metashape12),
//!     ids: parse_id_list("1-60").unwrap(),
//!     dot_radius_mm: 4.0,
//!     polarity: Polarity::BlackOnWhite,
//!     page: PageSize::A4,
//!     margin_mm: SheetSpec::DEFAULT_MARGIN_MM,
//! };
//! let sheet = layout(&spec).unwrap();
//! assert_eq!(sheet.pages.len(), 2); // 5 x 6 targets of 4 mm per A4 page
//! let svg = render_svg(&sheet, 0);
//! assert!(svg.contains(r#"width="210mm" height="297mm" viewBox="0 0 210 297""#));
//! ```

use super::{Family, Polarity, TargetError, TargetPattern};
use std::fmt::Write as _;

/// Errors of sheet layout.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SheetError {
    /// A bad target request (unknown id, bad dot radius).
    #[error(transparent)]
    Target(#[from] TargetError),
    /// A page size that cannot be parsed or is not positive.
    #[error(
        "invalid page size `{text}`: {reason} (use A4, A3, A2, Letter or WxH in mm, e.g. 300x200)"
    )]
    InvalidPage {
        /// The text given.
        text: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A margin that is negative, not finite, or leaves no room.
    #[error("invalid margin {margin_mm} mm for a {width_mm} x {height_mm} mm page")]
    InvalidMargin {
        /// The margin given.
        margin_mm: f64,
        /// Page width.
        width_mm: f64,
        /// Page height.
        height_mm: f64,
    },
    /// Not even one target fits on the page.
    #[error(
        "a target with dot radius {dot_radius_mm} mm needs a {cell_width_mm} x {cell_height_mm} mm cell, \
         but the {page} page leaves only {free_width_mm} x {free_height_mm} mm inside the margins: \
         use a smaller dot radius or a larger page"
    )]
    DoesNotFit {
        /// The page (e.g. `A4`, `300x200`).
        page: String,
        /// The dot radius asked for.
        dot_radius_mm: f64,
        /// Width one target needs.
        cell_width_mm: f64,
        /// Height one target needs (with its label).
        cell_height_mm: f64,
        /// Free width on the page.
        free_width_mm: f64,
        /// Free height on the page.
        free_height_mm: f64,
    },
    /// No targets were asked for.
    #[error("no targets to print")]
    Empty,
}

/// A paper size.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PageSize {
    /// ISO A4, 210 × 297 mm.
    A4,
    /// ISO A3, 297 × 420 mm.
    A3,
    /// ISO A2, 420 × 594 mm.
    A2,
    /// US Letter, 215.9 × 279.4 mm.
    Letter,
    /// Any size, in millimetres.
    Custom {
        /// Width in mm.
        width_mm: f64,
        /// Height in mm.
        height_mm: f64,
    },
}

impl PageSize {
    /// Parses `A4`, `A3`, `A2`, `Letter` (case-insensitive) or `WxH` in millimetres
    /// (`300x200`, `300 x 200.5`, optional `mm` suffix), portrait or landscape as given.
    ///
    /// # Errors
    /// [`SheetError::InvalidPage`].
    pub fn parse(text: &str) -> Result<PageSize, SheetError> {
        let t = text.trim().to_ascii_lowercase();
        let bad = |reason: &str| SheetError::InvalidPage {
            text: text.to_string(),
            reason: reason.to_string(),
        };
        match t.as_str() {
            "a4" => return Ok(PageSize::A4),
            "a3" => return Ok(PageSize::A3),
            "a2" => return Ok(PageSize::A2),
            "letter" => return Ok(PageSize::Letter),
            _ => {}
        }
        let t = t.strip_suffix("mm").unwrap_or(&t);
        let (w, h) = t
            .split_once(['x', '×'])
            .ok_or_else(|| bad("unknown page name"))?;
        let num = |s: &str| {
            s.trim()
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite() && *v > 0.0 && *v <= 100_000.0)
                .ok_or_else(|| bad("width and height must be positive numbers of mm"))
        };
        Ok(PageSize::Custom {
            width_mm: num(w)?,
            height_mm: num(h)?,
        })
    }

    /// (width, height) in millimetres.
    #[must_use]
    pub fn size_mm(&self) -> (f64, f64) {
        match *self {
            PageSize::A4 => (210.0, 297.0),
            PageSize::A3 => (297.0, 420.0),
            PageSize::A2 => (420.0, 594.0),
            PageSize::Letter => (215.9, 279.4),
            PageSize::Custom {
                width_mm,
                height_mm,
            } => (width_mm, height_mm),
        }
    }

    /// The name as printed: `A4`, …, or `WxH mm`.
    #[must_use]
    pub fn label(&self) -> String {
        match *self {
            PageSize::A4 => "A4".into(),
            PageSize::A3 => "A3".into(),
            PageSize::A2 => "A2".into(),
            PageSize::Letter => "Letter".into(),
            PageSize::Custom {
                width_mm,
                height_mm,
            } => format!("{}x{} mm", num(width_mm), num(height_mm)),
        }
    }
}

impl std::str::FromStr for PageSize {
    type Err = SheetError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        PageSize::parse(s)
    }
}

/// What to print.
#[derive(Debug, Clone, PartialEq)]
pub struct SheetSpec {
    /// The family, `None` for uncoded dots (then `ids` are only labels).
    pub family: Option<Family>,
    /// Target numbers in print order (row by row, left to right).
    pub ids: Vec<u32>,
    /// Centre-dot radius in mm.
    pub dot_radius_mm: f64,
    /// Colours.
    pub polarity: Polarity,
    /// Paper size.
    pub page: PageSize,
    /// Blank margin on every side, in mm (printers cannot print to the edge).
    pub margin_mm: f64,
}

impl SheetSpec {
    /// Default page margin, mm.
    pub const DEFAULT_MARGIN_MM: f64 = 10.0;
}

/// One target placed on a page.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlacedTarget {
    /// The number printed under it.
    pub id: u32,
    /// Its pattern (lengths in mm).
    pub pattern: TargetPattern,
    /// Centre x in mm from the page's left edge.
    pub x_mm: f64,
    /// Centre y in mm from the page's top edge (y down).
    pub y_mm: f64,
}

/// A laid-out sheet: the pages and where every target goes.
#[derive(Debug, Clone, PartialEq)]
pub struct SheetLayout {
    /// The request.
    pub spec: SheetSpec,
    /// Page width, mm.
    pub width_mm: f64,
    /// Page height, mm.
    pub height_mm: f64,
    /// Side of a target's square cell, mm (twice the quiet-zone radius).
    pub cell_mm: f64,
    /// Height of the label band under each cell, mm.
    pub label_band_mm: f64,
    /// Font size of the target numbers, mm.
    pub label_font_mm: f64,
    /// Columns and rows of the grid.
    pub grid: (usize, usize),
    /// The targets of each page.
    pub pages: Vec<Vec<PlacedTarget>>,
    /// Length of the scale bar, mm (100 unless the page is too narrow).
    pub scale_bar_mm: f64,
}

const HEADER_MM: f64 = 8.0;
const FOOTER_MM: f64 = 16.0;
const HEADER_FONT_MM: f64 = 3.0;
const LINE_MM: f64 = 0.15;

/// Lays the targets of `spec` out on as many pages as needed.
///
/// # Errors
/// [`SheetError::Target`] for an id the family does not have (the first one, naming the
/// valid range) or a bad dot radius; [`SheetError::Empty`]; [`SheetError::InvalidMargin`];
/// [`SheetError::DoesNotFit`] when not even one target fits on a page.
pub fn layout(spec: &SheetSpec) -> Result<SheetLayout, SheetError> {
    if spec.ids.is_empty() {
        return Err(SheetError::Empty);
    }
    let r = spec.dot_radius_mm;
    if !(r.is_finite() && r > 0.0) {
        return Err(TargetError::InvalidDotRadius { value: r }.into());
    }
    let patterns = spec
        .ids
        .iter()
        .map(|&id| match spec.family {
            Some(f) => TargetPattern::coded(f, id, spec.polarity, r).map(|p| (id, p)),
            None => Ok((id, TargetPattern::uncoded(spec.polarity, r))),
        })
        .collect::<Result<Vec<_>, _>>()?;
    let (w, h) = spec.page.size_mm();
    let m = spec.margin_mm;
    if !(m.is_finite() && m >= 0.0) || 2.0 * m >= w || 2.0 * m + HEADER_MM + FOOTER_MM >= h {
        return Err(SheetError::InvalidMargin {
            margin_mm: m,
            width_mm: w,
            height_mm: h,
        });
    }
    let qz = patterns[0].1.quiet_zone_radius();
    let cell = 2.0 * qz;
    let label_font = (0.75 * r).clamp(2.5, 8.0);
    let label_band = 1.6 * label_font;
    let free_w = w - 2.0 * m;
    let free_h = h - 2.0 * m - HEADER_MM - FOOTER_MM;
    // Truncation is the floor here (non-negative finite values).
    let cols = (free_w / cell + 1e-9).floor() as usize;
    let rows = (free_h / (cell + label_band) + 1e-9).floor() as usize;
    if cols == 0 || rows == 0 {
        return Err(SheetError::DoesNotFit {
            page: spec.page.label(),
            dot_radius_mm: r,
            cell_width_mm: cell,
            cell_height_mm: cell + label_band,
            free_width_mm: free_w,
            free_height_mm: free_h,
        });
    }
    // Centre the grid of the fullest page in the free area; cells touch (the quiet zones keep
    // neighbours apart).
    let per_page = cols * rows;
    let used_cols = cols.min(patterns.len());
    let used_rows = rows.min(patterns.len().div_ceil(cols));
    let x0 = m + 0.5 * (free_w - used_cols as f64 * cell);
    let y0 = m + HEADER_MM + 0.5 * (free_h - used_rows as f64 * (cell + label_band));
    let pages = patterns
        .chunks(per_page)
        .map(|chunk| {
            chunk
                .iter()
                .enumerate()
                .map(|(i, &(id, pattern))| PlacedTarget {
                    id,
                    pattern,
                    x_mm: x0 + ((i % cols) as f64 + 0.5) * cell,
                    y_mm: y0 + (i / cols) as f64 * (cell + label_band) + 0.5 * cell,
                })
                .collect()
        })
        .collect();
    let scale_bar_mm = [100.0, 50.0, 20.0, 10.0]
        .into_iter()
        .find(|&b| b <= free_w - 10.0)
        .unwrap_or(0.0);
    Ok(SheetLayout {
        spec: spec.clone(),
        width_mm: w,
        height_mm: h,
        cell_mm: cell,
        label_band_mm: label_band,
        label_font_mm: label_font,
        grid: (cols, rows),
        pages,
        scale_bar_mm,
    })
}

/// Formats a length in mm for SVG: up to 6 decimals (1 nm), trailing zeros dropped.
fn num(v: f64) -> String {
    let v = if v.abs() < 5e-7 { 0.0 } else { v };
    let s = format!("{v:.6}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    s.to_string()
}

/// One filled run of adjacent sectors: first sector and number of sectors.
fn sector_runs(code: u32, bits: u32) -> Vec<(u32, u32)> {
    let set = |s: u32| code >> (s % bits) & 1 == 1;
    if (0..bits).all(set) {
        return vec![(0, bits)];
    }
    let mut runs = Vec::new();
    for s in 0..bits {
        // A run starts at a set sector whose predecessor (circularly) is empty.
        if set(s) && !set(s + bits - 1) {
            let mut len = 1;
            while len < bits && set(s + len) {
                len += 1;
            }
            runs.push((s, len));
        }
    }
    runs
}

/// The point at print angle `theta` (counter-clockwise from 3 o'clock, y up on the print) and
/// distance `rho` from the centre, in page coordinates (y down).
fn page_point(cx: f64, cy: f64, rho: f64, theta: f64) -> (f64, f64) {
    (cx + rho * theta.cos(), cy - rho * theta.sin())
}

/// Text description of the sheet for the margin and the file metadata (`page` 0-based;
/// `None` for the whole document).
fn caption(layout: &SheetLayout, page: Option<usize>) -> String {
    let s = &layout.spec;
    let r = s.dot_radius_mm;
    let fam = match s.family {
        Some(f) => {
            let (a, b) = f.ring_radii();
            format!(
                "{} ({} bit) - dot radius {} mm (diameter {} mm), code ring {}-{} mm",
                f.name(),
                f.bits(),
                num(r),
                num(2.0 * r),
                num(a * r),
                num(b * r)
            )
        }
        None => format!(
            "uncoded dots - dot radius {} mm (diameter {} mm)",
            num(r),
            num(2.0 * r)
        ),
    };
    let pol = match s.polarity {
        Polarity::BlackOnWhite => "black on white",
        Polarity::WhiteOnBlack => "white on black",
    };
    match page {
        Some(p) => format!(
            "{fam} - {pol} - {} - page {}/{}",
            s.page.label(),
            p + 1,
            layout.pages.len()
        ),
        None => format!(
            "{fam} - {pol} - {} - {} page(s)",
            s.page.label(),
            layout.pages.len()
        ),
    }
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// Renders page `page` (0-based) of `layout` as an SVG document at exact scale (see the
/// module docs for the frame). Pages past the end render as an empty sheet with margins.
#[must_use]
pub fn render_svg(layout: &SheetLayout, page: usize) -> String {
    let (w, h) = (layout.width_mm, layout.height_mm);
    let mut o = String::new();
    let cap = caption(layout, Some(page));
    let _ = writeln!(o, r#"<?xml version="1.0" encoding="UTF-8"?>"#);
    let _ = writeln!(
        o,
        r#"<svg xmlns="http://www.w3.org/2000/svg" version="1.1" width="{w}mm" height="{h}mm" viewBox="0 0 {w} {h}">"#,
        w = num(w),
        h = num(h)
    );
    let _ = writeln!(o, "<title>{}</title>", escape(&cap));
    let _ = writeln!(
        o,
        "<desc>Generated by boresight {}. One user unit is 1 mm: print at 100 % (actual size), \
         check the 100 mm scale bar. Sectors counter-clockwise from 3 o'clock as seen on the print.</desc>",
        env!("CARGO_PKG_VERSION")
    );
    let _ = writeln!(
        o,
        r#"<rect id="page" x="0" y="0" width="{}" height="{}" fill="white"/>"#,
        num(w),
        num(h)
    );
    let m = layout.spec.margin_mm;
    // Header.
    let _ = writeln!(
        o,
        r#"<text id="caption" x="{}" y="{}" font-family="Helvetica, Arial, sans-serif" font-size="{}" fill="black">{}</text>"#,
        num(m),
        num(m + HEADER_FONT_MM),
        num(HEADER_FONT_MM),
        escape(&cap)
    );
    marks_svg(&mut o, layout, page);
    if let Some(targets) = layout.pages.get(page) {
        for t in targets {
            target_svg(&mut o, layout, t);
        }
    }
    scale_bar_svg(&mut o, layout);
    o.push_str("</svg>\n");
    o
}

fn target_svg(o: &mut String, layout: &SheetLayout, t: &PlacedTarget) {
    let p = &t.pattern;
    let (cx, cy) = (t.x_mm, t.y_mm);
    let ink = match p.polarity {
        Polarity::BlackOnWhite => "black",
        Polarity::WhiteOnBlack => "white",
    };
    let fam = p.family.map_or("uncoded", Family::name);
    let _ = writeln!(
        o,
        r#"<g id="target-{id}" class="target" data-family="{fam}" data-id="{id}" data-code="{code}">"#,
        id = t.id,
        code = p.code
    );
    let qz = p.quiet_zone_radius();
    if p.polarity == Polarity::WhiteOnBlack {
        let _ = writeln!(
            o,
            r#"<rect class="carrier" x="{}" y="{}" width="{}" height="{}" fill="black"/>"#,
            num(cx - qz),
            num(cy - qz),
            num(2.0 * qz),
            num(2.0 * qz)
        );
    }
    let _ = writeln!(
        o,
        r#"<circle class="dot" cx="{}" cy="{}" r="{}" fill="{ink}"/>"#,
        num(cx),
        num(cy),
        num(p.dot_radius)
    );
    if let (Some(f), Some((ri, ro))) = (p.family, p.ring_radii()) {
        let n = f.bits();
        let step = std::f64::consts::TAU / f64::from(n);
        for (s, len) in sector_runs(p.code, n) {
            let (t0, t1) = (f64::from(s) * step, f64::from(s + len) * step);
            let large = u8::from(2 * len > n);
            let (ax, ay) = page_point(cx, cy, ro, t0);
            let (bx, by) = page_point(cx, cy, ro, t1);
            let (c_x, c_y) = page_point(cx, cy, ri, t1);
            let (dx, dy) = page_point(cx, cy, ri, t0);
            // Counter-clockwise on the print is sweep-flag 0 in the y-down page frame.
            let _ = writeln!(
                o,
                r#"<path class="sector" data-first="{s}" data-count="{len}" d="M {} {} A {} {} 0 {large} 0 {} {} L {} {} A {} {} 0 {large} 1 {} {} Z" fill="{ink}"/>"#,
                num(ax),
                num(ay),
                num(ro),
                num(ro),
                num(bx),
                num(by),
                num(c_x),
                num(c_y),
                num(ri),
                num(ri),
                num(dx),
                num(dy)
            );
        }
    }
    let _ = writeln!(
        o,
        r#"<text class="label" x="{}" y="{}" font-family="Helvetica, Arial, sans-serif" font-size="{}" text-anchor="middle" fill="black">{}</text>"#,
        num(cx),
        num(cy + qz + 0.5 * layout.label_band_mm + 0.35 * layout.label_font_mm),
        num(layout.label_font_mm),
        t.id
    );
    o.push_str("</g>\n");
}

/// Line segments (x1, y1, x2, y2) of crop marks (corners of the target area) and cut marks
/// (crosses at the cell corners) of one page.
fn mark_lines(layout: &SheetLayout, page: usize) -> Vec<(f64, f64, f64, f64)> {
    let mut lines = Vec::new();
    let Some(targets) = layout.pages.get(page) else {
        return lines;
    };
    let half = 0.5 * layout.cell_mm;
    let band = layout.label_band_mm;
    let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    let arm = (0.1 * layout.cell_mm).min(1.5);
    let mut corners: Vec<(i64, i64)> = Vec::new();
    for t in targets {
        let (l, r) = (t.x_mm - half, t.x_mm + half);
        let (top, bottom) = (t.y_mm - half, t.y_mm + half + band);
        x0 = x0.min(l);
        x1 = x1.max(r);
        y0 = y0.min(top);
        y1 = y1.max(bottom);
        for (x, y) in [(l, top), (r, top), (l, bottom), (r, bottom)] {
            // Deduplicate shared corners on a 1 µm grid.
            let key = ((x * 1000.0).round() as i64, (y * 1000.0).round() as i64);
            if !corners.contains(&key) {
                corners.push(key);
                lines.push((x - arm, y, x + arm, y));
                lines.push((x, y - arm, x, y + arm));
            }
        }
    }
    // Crop marks: L shapes 5 mm long, 2 mm outside the target area's corners.
    let (gap, len) = (2.0, 5.0);
    for (x, y, sx, sy) in [
        (x0, y0, -1.0, -1.0),
        (x1, y0, 1.0, -1.0),
        (x0, y1, -1.0, 1.0),
        (x1, y1, 1.0, 1.0),
    ] {
        lines.push((x + sx * gap, y, x + sx * (gap + len), y));
        lines.push((x, y + sy * gap, x, y + sy * (gap + len)));
    }
    lines
}

fn marks_svg(o: &mut String, layout: &SheetLayout, page: usize) {
    let _ = writeln!(
        o,
        r#"<g id="marks" stroke="black" stroke-width="{}" fill="none">"#,
        num(LINE_MM)
    );
    for (a, b, c, d) in mark_lines(layout, page) {
        let _ = writeln!(
            o,
            r#"<line x1="{}" y1="{}" x2="{}" y2="{}"/>"#,
            num(a),
            num(b),
            num(c),
            num(d)
        );
    }
    o.push_str("</g>\n");
}

/// The scale bar: its left end and baseline, tick positions.
fn scale_bar_geometry(layout: &SheetLayout) -> (f64, f64) {
    let m = layout.spec.margin_mm;
    (m, layout.height_mm - m - 9.0)
}

fn scale_bar_svg(o: &mut String, layout: &SheetLayout) {
    let len = layout.scale_bar_mm;
    if len <= 0.0 {
        return;
    }
    let (x, y) = scale_bar_geometry(layout);
    let _ = writeln!(o, r#"<g id="scale-bar" data-length-mm="{}">"#, num(len));
    let _ = writeln!(
        o,
        r#"<rect id="scale-bar-length" x="{}" y="{}" width="{}" height="1.5" fill="black"/>"#,
        num(x),
        num(y),
        num(len)
    );
    let ticks = (len / 10.0).round() as u32;
    for i in 0..=ticks {
        let tx = x + f64::from(i) * len / f64::from(ticks);
        let tall = if i == 0 || i == ticks || 2 * i == ticks {
            3.0
        } else {
            2.0
        };
        let _ = writeln!(
            o,
            r#"<rect class="tick" x="{}" y="{}" width="{}" height="{}" fill="black"/>"#,
            num(tx - 0.5 * LINE_MM),
            num(y + 1.5),
            num(LINE_MM),
            num(tall)
        );
    }
    let _ = writeln!(
        o,
        r#"<text x="{}" y="{}" font-family="Helvetica, Arial, sans-serif" font-size="{}" fill="black">{} mm: measure it to check the print scale (print at 100 %, actual size)</text>"#,
        num(x),
        num(y + 8.0),
        num(HEADER_FONT_MM),
        num(len)
    );
    o.push_str("</g>\n");
}

/// Millimetres to PDF points (1 pt = 1/72 inch).
const PT_PER_MM: f64 = 72.0 / 25.4;

/// Appends the cubic Bézier pieces of a circular arc at centre (cx, cy) (page frame, y
/// down), radius `rho`, from print angle `t0` to `t1` (counter-clockwise on the print when
/// `t1 > t0`). Pieces span at most 15°, so the radial error is below 1e-9 of the radius.
fn pdf_arc(c: &mut pdf_writer::Content, cx: f64, cy: f64, rho: f64, t0: f64, t1: f64) {
    let pieces = ((t1 - t0).abs() / 15f64.to_radians()).ceil().max(1.0);
    let step = (t1 - t0) / pieces;
    let k = 4.0 / 3.0 * (step / 4.0).tan();
    // Truncation of a small positive integer-valued float.
    for i in 0..pieces as u32 {
        let a = t0 + f64::from(i) * step;
        let b = a + step;
        // Tangent of the print-frame arc at angle t is (−sin t, cos t); in the page frame
        // (y down) that is (−sin t, −cos t).
        let (p0x, p0y) = page_point(cx, cy, rho, a);
        let (p3x, p3y) = page_point(cx, cy, rho, b);
        let c1 = (p0x - k * rho * a.sin(), p0y - k * rho * a.cos());
        let c2 = (p3x + k * rho * b.sin(), p3y + k * rho * b.cos());
        c.cubic_to(
            c1.0 as f32,
            c1.1 as f32,
            c2.0 as f32,
            c2.1 as f32,
            p3x as f32,
            p3y as f32,
        );
    }
}

/// Draws ASCII text with Helvetica (a PDF base font, not embedded) at page position (x, y)
/// mm, y down, `size` mm; `centred` centres digit strings horizontally (Helvetica's digits
/// are 0.556 em wide).
fn pdf_text(c: &mut pdf_writer::Content, x: f64, y: f64, size: f64, text: &str, centred: bool) {
    let ascii: String = text
        .chars()
        .map(|ch| if ch.is_ascii() { ch } else { '?' })
        .collect();
    let x = if centred {
        x - 0.5 * 0.556 * size * ascii.len() as f64
    } else {
        x
    };
    c.begin_text();
    c.set_font(pdf_writer::Name(b"F1"), 1.0);
    // The page frame is y down; the text matrix flips y back so glyphs stand upright.
    c.set_text_matrix([size as f32, 0.0, 0.0, -size as f32, x as f32, y as f32]);
    c.show(pdf_writer::Str(ascii.as_bytes()));
    c.end_text();
}

fn pdf_page_content(layout: &SheetLayout, page: usize) -> Vec<u8> {
    use pdf_writer::Content;
    let mut c = Content::new();
    let s = PT_PER_MM as f32;
    // Page frame: millimetres from the top-left corner, y down.
    c.transform([s, 0.0, 0.0, -s, 0.0, (layout.height_mm * PT_PER_MM) as f32]);
    let m = layout.spec.margin_mm;
    c.set_fill_gray(0.0);
    pdf_text(
        &mut c,
        m,
        m + HEADER_FONT_MM,
        HEADER_FONT_MM,
        &caption(layout, Some(page)),
        false,
    );
    // Marks.
    c.set_stroke_gray(0.0);
    c.set_line_width(LINE_MM as f32);
    for (a, b, x, y) in mark_lines(layout, page) {
        c.move_to(a as f32, b as f32);
        c.line_to(x as f32, y as f32);
    }
    c.stroke();
    for t in layout.pages.get(page).map(Vec::as_slice).unwrap_or(&[]) {
        let p = &t.pattern;
        let (cx, cy) = (t.x_mm, t.y_mm);
        let qz = p.quiet_zone_radius();
        let ink = match p.polarity {
            Polarity::BlackOnWhite => 0.0,
            Polarity::WhiteOnBlack => {
                c.set_fill_gray(0.0);
                c.rect(
                    (cx - qz) as f32,
                    (cy - qz) as f32,
                    (2.0 * qz) as f32,
                    (2.0 * qz) as f32,
                );
                c.fill_nonzero();
                1.0
            }
        };
        c.set_fill_gray(ink);
        let r = p.dot_radius;
        let (x0, y0) = page_point(cx, cy, r, 0.0);
        c.move_to(x0 as f32, y0 as f32);
        pdf_arc(&mut c, cx, cy, r, 0.0, std::f64::consts::TAU);
        c.close_path();
        c.fill_nonzero();
        if let (Some(f), Some((ri, ro))) = (p.family, p.ring_radii()) {
            let n = f.bits();
            let step = std::f64::consts::TAU / f64::from(n);
            for (s0, len) in sector_runs(p.code, n) {
                let (t0, t1) = (f64::from(s0) * step, f64::from(s0 + len) * step);
                let (ax, ay) = page_point(cx, cy, ro, t0);
                c.move_to(ax as f32, ay as f32);
                pdf_arc(&mut c, cx, cy, ro, t0, t1);
                let (bx, by) = page_point(cx, cy, ri, t1);
                c.line_to(bx as f32, by as f32);
                pdf_arc(&mut c, cx, cy, ri, t1, t0);
                c.close_path();
                c.fill_nonzero();
            }
        }
        c.set_fill_gray(0.0);
        pdf_text(
            &mut c,
            cx,
            cy + qz + 0.5 * layout.label_band_mm + 0.35 * layout.label_font_mm,
            layout.label_font_mm,
            &t.id.to_string(),
            true,
        );
    }
    let len = layout.scale_bar_mm;
    if len > 0.0 {
        let (x, y) = scale_bar_geometry(layout);
        c.set_fill_gray(0.0);
        c.rect(x as f32, y as f32, len as f32, 1.5);
        let ticks = (len / 10.0).round() as u32;
        for i in 0..=ticks {
            let tx = x + f64::from(i) * len / f64::from(ticks);
            let tall = if i == 0 || i == ticks || 2 * i == ticks {
                3.0
            } else {
                2.0
            };
            c.rect(
                (tx - 0.5 * LINE_MM) as f32,
                (y + 1.5) as f32,
                LINE_MM as f32,
                tall as f32,
            );
        }
        c.fill_nonzero();
        pdf_text(
            &mut c,
            x,
            y + 8.0,
            HEADER_FONT_MM,
            &format!(
                "{} mm: measure it to check the print scale (print at 100 %, actual size)",
                num(len)
            ),
            false,
        );
    }
    c.finish().to_vec()
}

/// Renders all pages of `layout` as one PDF document. Each page's MediaBox is the paper size
/// in points (1 mm = 72/25.4 pt), drawn with the same geometry as [`render_svg`]; arcs are
/// cubic Béziers of at most 15° (radial error below 1e-9 of the radius), text is Helvetica
/// (a PDF base font, not embedded). Page streams are Flate-compressed.
#[must_use]
pub fn render_pdf(layout: &SheetLayout) -> Vec<u8> {
    use pdf_writer::{Finish, Name, Pdf, Rect, Ref, TextStr};
    let mut pdf = Pdf::new();
    let catalog = Ref::new(1);
    let tree = Ref::new(2);
    let font = Ref::new(3);
    let info = Ref::new(4);
    let n = layout.pages.len().max(1);
    // Object numbers: 5 + 2i (page), 6 + 2i (content).
    let page_ref = |i: usize| Ref::new(i32::try_from(5 + 2 * i).unwrap_or(i32::MAX));
    let content_ref = |i: usize| Ref::new(i32::try_from(6 + 2 * i).unwrap_or(i32::MAX));
    pdf.catalog(catalog).pages(tree);
    pdf.pages(tree)
        .kids((0..n).map(page_ref))
        .count(i32::try_from(n).unwrap_or(i32::MAX));
    pdf.type1_font(font).base_font(Name(b"Helvetica"));
    let title = caption(layout, None);
    pdf.document_info(info)
        .title(TextStr(&title))
        .creator(TextStr(concat!("boresight ", env!("CARGO_PKG_VERSION"))));
    let (w, h) = (
        (layout.width_mm * PT_PER_MM) as f32,
        (layout.height_mm * PT_PER_MM) as f32,
    );
    for i in 0..n {
        let mut page = pdf.page(page_ref(i));
        page.media_box(Rect::new(0.0, 0.0, w, h));
        page.parent(tree);
        page.contents(content_ref(i));
        page.resources().fonts().pair(Name(b"F1"), font);
        page.finish();
        let content = pdf_page_content(layout, i);
        let packed = miniz_oxide::deflate::compress_to_vec_zlib(&content, 9);
        pdf.stream(content_ref(i), &packed)
            .filter(pdf_writer::Filter::FlateDecode);
    }
    pdf.finish()
}
