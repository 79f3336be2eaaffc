//! The image renderer: area integration of printed patterns through the full lens model, PSF,
//! vignetting, illumination gradient, shot and read noise.
//!
//! Pixel convention: OpenCV's; pixel (i, j) covers [i − 0.5, i + 0.5] × [j − 0.5, j + 0.5].
//!
//! Method, per image:
//! 1. Every print (target, distractor, occluder) gets a pixel bounding box from projecting its
//!    carrier outline (the quiet-zone circle or the plate rectangle) through the lens. Pixels
//!    outside every box are background (flat reflectance); only boxed pixels are integrated.
//! 2. For a boxed pixel the four pixel corners are unprojected through the full lens model
//!    ([`LensModel::unproject`]) to rays (x/z, y/z, 1), and the centre ray is intersected with
//!    each candidate print plane. If no pattern boundary (a circle, a sector line, a square
//!    edge, the carrier edge) passes within 1.5 pixel footprints of the centre, the pixel is
//!    uniform and takes that one value. Otherwise it is integrated on an n × n grid of
//!    subsamples (`edge_subsamples`, default 16; the n² points of the R2 low-discrepancy
//!    sequence, whose errors do not line up along straight edges as a regular grid's do): each subsample ray is either unprojected
//!    exactly (`exact_rays = true`) or interpolated bilinearly from the four exactly
//!    unprojected corner rays (default; the interpolation error of the normalised ray inside
//!    one pixel is of the order of the second derivative of the distortion, far below
//!    10⁻⁵ px for real lenses); each subsample ray is intersected with every candidate print
//!    plane and the nearest print whose carrier contains the hit decides the reflectance
//!    (this also renders occlusion by nearer prints exactly).
//! 3. Reflectance is blurred with a Gaussian PSF (σ in px) only where it is not flat, then
//!    multiplied by illumination (`1 + gradient · ramp`) and vignetting
//!    (`1 − vignetting · r²`, r = distance from the image centre over the half diagonal),
//!    converted to electrons (`full_well_e · exposure`), given Poisson shot noise (Gaussian
//!    approximation) and Gaussian read noise, and quantised to 8 or 16 bits.
//!
//! Motion blur (a hazard) integrates over the exposure: subsample k of n² is displaced by
//! `(k/n² − ½) · motion` pixels (its ray extrapolated from the pixel's corner rays unless
//! `exact_rays`), and every boxed pixel is supersampled.

use nalgebra::{Point2, Vector3};
use rayon::prelude::*;
use serde::Serialize;

use super::rng::Rng;
use crate::camera::LensModel;
use crate::targets::TargetPattern;

/// Rendering options.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RenderOptions {
    /// Subsamples per axis for pixels on a pattern boundary (≥ 1): n² points per pixel.
    pub edge_subsamples: u32,
    /// Unproject every subsample through the lens (slower) instead of interpolating the
    /// exactly unprojected corner rays.
    pub exact_rays: bool,
    /// Gaussian PSF σ, px (0: none).
    pub psf_sigma_px: f64,
    /// Vignetting: relative light loss at the image corners.
    pub vignetting: f64,
    /// Illumination gradient: relative change across the image.
    pub illumination_gradient: f64,
    /// Direction of the illumination gradient in the image, radians from +x.
    pub illumination_direction_rad: f64,
    /// Reflectance of the light print.
    pub light: f64,
    /// Reflectance of the dark print.
    pub dark: f64,
    /// Reflectance of the background (everything that is not a print).
    pub background: f64,
    /// Electrons at reflectance 1, full illumination.
    pub full_well_e: f64,
    /// Exposure: fraction of the full well reached by reflectance 1.
    pub exposure: f64,
    /// Read noise, electrons.
    pub read_noise_e: f64,
    /// Add shot and read noise.
    pub noise: bool,
    /// Bits per sample of the output (8 or 16).
    pub bit_depth: u8,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            edge_subsamples: 16,
            exact_rays: false,
            psf_sigma_px: 0.7,
            vignetting: 0.25,
            illumination_gradient: 0.15,
            illumination_direction_rad: 0.6,
            light: 0.9,
            dark: 0.06,
            background: 0.45,
            full_well_e: 20_000.0,
            exposure: 0.9,
            read_noise_e: 10.0,
            noise: true,
            bit_depth: 8,
        }
    }
}

impl RenderOptions {
    /// No PSF, no vignetting or gradient, no noise, 16 bits: for measuring geometry.
    #[must_use]
    pub fn ideal() -> RenderOptions {
        RenderOptions {
            psf_sigma_px: 0.0,
            vignetting: 0.0,
            illumination_gradient: 0.0,
            noise: false,
            bit_depth: 16,
            ..RenderOptions::default()
        }
    }
}

/// What is printed on a print.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PrintPattern {
    /// A target pattern (coded or uncoded; any `code`, also codes outside the family).
    Target(TargetPattern),
    /// A target pattern without its centre dot.
    RingNoDot(TargetPattern),
    /// A checkerboard of `n × n` squares of side `square_m`, centred.
    Checkerboard {
        /// Square side, metres.
        square_m: f64,
        /// Squares per side.
        n: u32,
    },
    /// Printed text in a 5 × 7 dot-matrix font (digits, capital letters, space, `-`; other
    /// characters print blank), centred on the print: each set font pixel is a filled dark
    /// square of side `cell_m`, glyphs advance by 6 cells (one blank column between them),
    /// the text reads along the print's +x axis with the glyph tops towards +y.
    Text {
        /// The text.
        text: &'static str,
        /// Side of one font pixel, metres.
        cell_m: f64,
    },
    /// A filled dark cross (a "+" of two bars along the print's x and y axes, centred), e.g.
    /// a painted ground mark.
    Cross {
        /// Half the length of a bar (centre to tip), metres.
        half_length_m: f64,
        /// Half the width of a bar, metres.
        half_width_m: f64,
    },
    /// A uniform plate (an occluder).
    Plate {
        /// Reflectance.
        reflectance: f64,
    },
}

/// The outline of a print's carrier (the area it covers).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Carrier {
    /// A disc of this radius, metres.
    Disc(f64),
    /// A rectangle of these half sizes (along the print's x, y), metres.
    Rect(f64, f64),
}

/// A planar print in the world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Print {
    /// Centre, world frame, metres.
    pub centre: Vector3<f64>,
    /// Unit outward normal.
    pub normal: Vector3<f64>,
    /// In-plane x axis ("right" on the print).
    pub x_axis: Vector3<f64>,
    /// In-plane y axis ("up" on the print).
    pub y_axis: Vector3<f64>,
    /// The pattern.
    pub pattern: PrintPattern,
    /// The carrier outline.
    pub carrier: Carrier,
}

impl Print {
    fn inside(&self, u: f64, v: f64) -> bool {
        match self.carrier {
            Carrier::Disc(r) => u * u + v * v <= r * r,
            Carrier::Rect(a, b) => u.abs() <= a && v.abs() <= b,
        }
    }

    /// Reflectance at (u, v) of the print plane (x right, y up), inside the carrier.
    fn reflectance(&self, u: f64, v: f64, o: &RenderOptions) -> f64 {
        let dark = match self.pattern {
            PrintPattern::Target(t) => t.is_dark_at(u, v),
            PrintPattern::RingNoDot(t) => {
                if u.hypot(v) <= t.dot_radius {
                    matches!(t.polarity, crate::targets::Polarity::WhiteOnBlack)
                } else {
                    t.is_dark_at(u, v)
                }
            }
            PrintPattern::Checkerboard { square_m, n } => {
                let h = f64::from(n) * square_m / 2.0;
                let i = ((u + h) / square_m).floor() as i64;
                let j = ((v + h) / square_m).floor() as i64;
                (i + j).rem_euclid(2) == 0
            }
            PrintPattern::Text { text, cell_m } => text_is_dark_at(text, cell_m, u, v),
            PrintPattern::Cross {
                half_length_m: l,
                half_width_m: w,
            } => (u.abs() <= w && v.abs() <= l) || (v.abs() <= w && u.abs() <= l),
            PrintPattern::Plate { reflectance } => return reflectance,
        };
        if dark {
            o.dark
        } else {
            o.light
        }
    }

    /// Distance (print units) from (u, v) to the nearest place where the reflectance may
    /// change: pattern boundaries and the carrier edge.
    fn boundary_distance(&self, u: f64, v: f64) -> f64 {
        let r = u.hypot(v);
        let carrier = match self.carrier {
            Carrier::Disc(rc) => (r - rc).abs(),
            Carrier::Rect(a, b) => {
                if u.abs() <= a && v.abs() <= b {
                    (a - u.abs()).min(b - v.abs())
                } else {
                    let dx = (u.abs() - a).max(0.0);
                    let dy = (v.abs() - b).max(0.0);
                    dx.hypot(dy)
                }
            }
        };
        let pat = match self.pattern {
            PrintPattern::Target(t) | PrintPattern::RingNoDot(t) => {
                let mut d = (r - t.dot_radius).abs();
                if let Some((ri, ro)) = t.ring_radii() {
                    d = d.min((r - ri).abs()).min((r - ro).abs());
                    if r >= ri - d && r <= ro + d {
                        let n = t.family.map_or(1, crate::targets::Family::bits);
                        let w = std::f64::consts::TAU / f64::from(n);
                        let a = v.atan2(u).rem_euclid(w);
                        let da = a.min(w - a);
                        d = d.min(r * da.sin().abs().min(1.0));
                    }
                }
                d
            }
            PrintPattern::Checkerboard { square_m, n } => {
                let h = f64::from(n) * square_m / 2.0;
                let fu = ((u + h) / square_m).fract().abs();
                let fv = ((v + h) / square_m).fract().abs();
                (fu.min(1.0 - fu) * square_m).min(fv.min(1.0 - fv) * square_m)
            }
            PrintPattern::Text { text, cell_m } => {
                let (hw, hh) = text_half_size(text, cell_m);
                let fu = ((u + hw) / cell_m).fract().abs();
                let fv = ((v + hh) / cell_m).fract().abs();
                (fu.min(1.0 - fu) * cell_m).min(fv.min(1.0 - fv) * cell_m)
            }
            PrintPattern::Cross {
                half_length_m: l,
                half_width_m: w,
            } => {
                // The boundary of the union lies on the two bars' boundaries: the smaller
                // distance to those is a lower bound (safe: it only adds subsampling).
                rect_boundary_distance(u, v, w, l).min(rect_boundary_distance(u, v, l, w))
            }
            PrintPattern::Plate { .. } => f64::INFINITY,
        };
        carrier.min(pat)
    }

    /// Points of the carrier outline (world frame), for bounding boxes.
    #[must_use]
    pub fn outline(&self, n: usize) -> Vec<Vector3<f64>> {
        match self.carrier {
            Carrier::Disc(r) => (0..n)
                .map(|k| {
                    let a = std::f64::consts::TAU * k as f64 / n as f64;
                    self.centre + (self.x_axis * a.cos() + self.y_axis * a.sin()) * r
                })
                .collect(),
            Carrier::Rect(a, b) => {
                let m = n.max(4) / 4;
                let mut out = Vec::new();
                for k in 0..=m {
                    let s = -1.0 + 2.0 * k as f64 / m as f64;
                    for (p, q) in [(s, -1.0), (s, 1.0), (-1.0, s), (1.0, s)] {
                        out.push(self.centre + self.x_axis * (a * p) + self.y_axis * (b * q));
                    }
                }
                out
            }
        }
    }
}

/// Distance from (u, v) to the boundary of the centred rectangle of half sizes (a, b).
fn rect_boundary_distance(u: f64, v: f64, a: f64, b: f64) -> f64 {
    if u.abs() <= a && v.abs() <= b {
        (a - u.abs()).min(b - v.abs())
    } else {
        (u.abs() - a).max(0.0).hypot((v.abs() - b).max(0.0))
    }
}

/// Rows (top first) of the 5 × 7 dot-matrix glyph of `c` ([`crate::font::glyph_5x7`]);
/// characters without a glyph print blank.
fn glyph_5x7(c: char) -> [u8; 7] {
    crate::font::glyph_5x7(c).unwrap_or([0; 7])
}

/// Half width and half height (metres) of `text` printed with font pixels of side `cell_m`
/// (6 cells per character less the trailing blank column, 7 cells high).
#[must_use]
pub fn text_half_size(text: &str, cell_m: f64) -> (f64, f64) {
    let n = text.chars().count().max(1);
    let cols = (6 * n - 1) as f64;
    (cols * cell_m / 2.0, 3.5 * cell_m)
}

/// Whether (u, v) (print plane, metres, x right, y up, origin at the text centre) is on a set
/// font pixel of `text`.
fn text_is_dark_at(text: &str, cell_m: f64, u: f64, v: f64) -> bool {
    let (hw, hh) = text_half_size(text, cell_m);
    if u < -hw || u >= hw || v <= -hh || v > hh || cell_m <= 0.0 {
        return false;
    }
    let i = ((u + hw) / cell_m).floor() as usize;
    let row = ((hh - v) / cell_m).floor() as usize;
    let (ch, col) = (i / 6, i % 6);
    if col == 5 || row > 6 {
        return false;
    }
    text.chars()
        .nth(ch)
        .is_some_and(|c| glyph_5x7(c)[row] & (0x10 >> col) != 0)
}

/// A print in the camera frame of one image, with its pixel box.
#[derive(Debug, Clone, Copy)]
struct CamPrint {
    print: Print,
    c: Vector3<f64>,
    n: Vector3<f64>,
    x: Vector3<f64>,
    y: Vector3<f64>,
    x0: i64,
    x1: i64,
    y0: i64,
    y1: i64,
}

impl CamPrint {
    /// Intersection of the ray (dx, dy, 1) with the plane: (depth t, u, v).
    #[inline]
    fn hit(&self, d: &Vector3<f64>) -> Option<(f64, f64, f64)> {
        let den = self.n.dot(d);
        if den.abs() < 1e-15 {
            return None;
        }
        let t = self.n.dot(&self.c) / den;
        if t <= 0.0 {
            return None;
        }
        let rel = d * t - self.c;
        Some((t, self.x.dot(&rel), self.y.dot(&rel)))
    }
}

/// The camera pose used for rendering: `p_cam = cam_from_world · (p − centre)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderPose {
    /// Rotation world → camera.
    pub cam_from_world: nalgebra::Matrix3<f64>,
    /// Camera centre, world frame.
    pub centre_world_m: Vector3<f64>,
}

/// A rendered image: one value per pixel (row-major, `bit_depth` bits in a `u16`).
#[derive(Debug, Clone, PartialEq)]
pub struct RenderedImage {
    /// Width, px.
    pub width: u32,
    /// Height, px.
    pub height: u32,
    /// Bits per sample (8 or 16).
    pub bit_depth: u8,
    /// Samples, row-major.
    pub data: Vec<u16>,
}

/// The pixel box of a print (clipped to the image), or `None` if it is not in view.
fn print_box<L: LensModel>(
    lens: &L,
    pose: &RenderPose,
    p: &Print,
    w: u32,
    h: u32,
    margin: f64,
) -> Option<(i64, i64, i64, i64)> {
    let (mut lo, mut hi) = (
        Point2::new(f64::MAX, f64::MAX),
        Point2::new(f64::MIN, f64::MIN),
    );
    for q in p.outline(32) {
        let pc = pose.cam_from_world * (q - pose.centre_world_m);
        if pc.z <= 1e-6 {
            return None;
        }
        let px = lens.project(&pc).ok()?;
        lo = Point2::new(lo.x.min(px.x), lo.y.min(px.y));
        hi = Point2::new(hi.x.max(px.x), hi.y.max(px.y));
    }
    // A little slack for the curvature of the outline between the 32 points.
    let slack = 0.01 * (hi.x - lo.x).max(hi.y - lo.y) + margin + 1.0;
    let x0 = ((lo.x - slack).floor() as i64).max(0);
    let y0 = ((lo.y - slack).floor() as i64).max(0);
    let x1 = ((hi.x + slack).ceil() as i64).min(i64::from(w) - 1);
    let y1 = ((hi.y + slack).ceil() as i64).min(i64::from(h) - 1);
    (x0 <= x1 && y0 <= y1).then_some((x0, y0, x1, y1))
}

fn ray<L: LensModel>(lens: &L, x: f64, y: f64) -> Option<Vector3<f64>> {
    lens.unproject(&Point2::new(x, y))
        .ok()
        .filter(|n| n.x.is_finite() && n.y.is_finite())
        .map(|n| Vector3::new(n.x, n.y, 1.0))
}

/// The reflectance seen along ray `d`: the nearest candidate print whose carrier contains the
/// hit, or the background.
#[inline]
fn shade(d: &Vector3<f64>, cands: &[&CamPrint], o: &RenderOptions, bg: f64) -> f64 {
    let mut best = f64::INFINITY;
    let mut val = bg;
    for c in cands {
        if let Some((t, u, v)) = c.hit(d) {
            if t < best && c.print.inside(u, v) {
                best = t;
                val = c.print.reflectance(u, v, o);
            }
        }
    }
    val
}

/// Renders the reflectance map (before PSF and noise) of `prints` seen from `pose`.
///
/// Returns row-major reflectance, `width × height`.
#[must_use]
pub fn render_reflectance<L: LensModel + Sync>(
    lens: &L,
    width: u32,
    height: u32,
    pose: &RenderPose,
    prints: &[Print],
    o: &RenderOptions,
    motion_px: [f64; 2],
) -> Vec<f32> {
    let (w, h) = (width as usize, height as usize);
    let bg = o.background;
    let motion = motion_px[0].hypot(motion_px[1]);
    let cams: Vec<CamPrint> = prints
        .iter()
        .filter_map(|p| {
            let (x0, y0, x1, y1) = print_box(lens, pose, p, width, height, motion)?;
            let r = pose.cam_from_world;
            Some(CamPrint {
                print: *p,
                c: r * (p.centre - pose.centre_world_m),
                n: r * p.normal,
                x: r * p.x_axis,
                y: r * p.y_axis,
                x0,
                x1,
                y0,
                y1,
            })
        })
        .collect();
    let mut out = vec![bg as f32; w * h];
    if w == 0 || h == 0 {
        return out;
    }
    let n = o.edge_subsamples.max(1) as usize;
    // Rows are rendered in bands of `BAND` rows (one rayon task each, many more tasks than
    // threads, so uneven bands balance out). Inside a band the corner rays of a row's lower
    // edge are kept as the next row's upper edge, so every pixel corner is unprojected once
    // per band instead of twice per row; the rays are the same whichever band computes them,
    // so the image does not depend on the number of threads.
    const BAND: usize = 16;
    out.par_chunks_mut(w * BAND)
        .enumerate()
        .for_each(|(band, lines)| {
            let mut top = CornerRow::new(w);
            let mut bot = CornerRow::new(w);
            let mut pix: Vec<&CamPrint> = Vec::new();
            for (r, line) in lines.chunks_mut(w).enumerate() {
                let row = band * BAND + r;
                let yi = row as i64;
                let cands: Vec<&CamPrint> =
                    cams.iter().filter(|c| c.y0 <= yi && yi <= c.y1).collect();
                if cands.is_empty() {
                    continue;
                }
                // Merge the x intervals of the candidates.
                let mut iv: Vec<(i64, i64)> = cands.iter().map(|c| (c.x0, c.x1)).collect();
                iv.sort_unstable();
                let mut merged: Vec<(i64, i64)> = Vec::new();
                for (a, b) in iv {
                    match merged.last_mut() {
                        Some(m) if a <= m.1 + 1 => m.1 = m.1.max(b),
                        _ => merged.push((a, b)),
                    }
                }
                let y = row as f64;
                if top.row != Some(row) {
                    if bot.row == Some(row) {
                        std::mem::swap(&mut top, &mut bot);
                    } else {
                        top.reset(row);
                    }
                }
                if bot.row != Some(row + 1) {
                    bot.reset(row + 1);
                }
                for &(a, b) in &merged {
                    top.fill(lens, a as usize, b as usize + 1, y - 0.5);
                    bot.fill(lens, a as usize, b as usize + 1, y + 0.5);
                }
                for (a, b) in merged {
                    for xi in a..=b {
                        let i = xi as usize;
                        let (Some(c00), Some(c10), Some(c01), Some(c11)) =
                            (top.get(i), top.get(i + 1), bot.get(i), bot.get(i + 1))
                        else {
                            continue;
                        };
                        pix.clear();
                        pix.extend(cands.iter().copied().filter(|c| c.x0 <= xi && xi <= c.x1));
                        if pix.is_empty() {
                            continue;
                        }
                        let x = xi as f64;
                        let centre = if o.exact_rays {
                            ray(lens, x, y).unwrap_or((c00 + c10 + c01 + c11) / 4.0)
                        } else {
                            (c00 + c10 + c01 + c11) / 4.0
                        };
                        // Is a boundary near? Compare with the footprint of the pixel on each plane.
                        let mut edge = motion > 0.0;
                        if !edge {
                            for c in &pix {
                                if let (
                                    Some((_, u, v)),
                                    Some((_, u0, v0)),
                                    Some((_, u1, v1)),
                                    Some((_, u2, v2)),
                                ) = (c.hit(&centre), c.hit(&c00), c.hit(&c11), c.hit(&c10))
                                {
                                    let foot =
                                        (u1 - u0).hypot(v1 - v0).max((u2 - u0).hypot(v2 - v0));
                                    if c.print.boundary_distance(u, v) < 1.5 * foot.max(1e-12) {
                                        edge = true;
                                        break;
                                    }
                                } else {
                                    edge = true;
                                    break;
                                }
                            }
                        }
                        let val = if !edge {
                            shade(&centre, &pix, o, bg)
                        } else {
                            let mut sum = 0.0;
                            let nn = (n * n) as f64;
                            let (hx, hy) = pixel_shift(xi, yi);
                            for kk in 0..n * n {
                                {
                                    let (fx, fy) = r2_point(kk);
                                    let (fx, fy) = ((fx + hx).fract(), (fy + hy).fract());
                                    let k = kk as f64;
                                    let (mx, my) = if motion > 0.0 {
                                        let s = (k + 0.5) / nn - 0.5;
                                        (motion_px[0] * s, motion_px[1] * s)
                                    } else {
                                        (0.0, 0.0)
                                    };
                                    let d = if o.exact_rays {
                                        ray(lens, x - 0.5 + fx - mx, y - 0.5 + fy - my)
                                    } else {
                                        // Bilinear in the corner rays (extrapolated by the motion
                                        // offset, a few pixels at most).
                                        let (gx, gy) = (fx - mx, fy - my);
                                        Some(
                                            (c00 * (1.0 - gx) + c10 * gx) * (1.0 - gy)
                                                + (c01 * (1.0 - gx) + c11 * gx) * gy,
                                        )
                                    };
                                    sum += d.map_or(bg, |d| shade(&d, &pix, o, bg));
                                }
                            }
                            sum / nn
                        };
                        line[xi as usize] = val as f32;
                    }
                }
            }
        });
    out
}

/// The corner rays of one row of pixel corners (corner column `i` at x = i − ½, corner row
/// `row` at y = row − ½), unprojected lazily: `None` not computed yet, `Some(None)` no ray.
struct CornerRow {
    row: Option<usize>,
    rays: Vec<Option<Option<Vector3<f64>>>>,
    touched: Vec<(usize, usize)>,
}

impl CornerRow {
    fn new(w: usize) -> CornerRow {
        CornerRow {
            row: None,
            rays: vec![None; w + 1],
            touched: Vec::new(),
        }
    }

    /// Forgets the rays and makes this the buffer of corner row `row`.
    fn reset(&mut self, row: usize) {
        for &(a, b) in &self.touched {
            self.rays[a..=b].fill(None);
        }
        self.touched.clear();
        self.row = Some(row);
    }

    /// Unprojects the corners `a..=b` (at height `y`, px) not computed yet.
    fn fill<L: LensModel>(&mut self, lens: &L, a: usize, b: usize, y: f64) {
        let b = b.min(self.rays.len() - 1);
        if a > b {
            return;
        }
        for (i, slot) in self.rays[a..=b].iter_mut().enumerate() {
            if slot.is_none() {
                *slot = Some(ray(lens, (a + i) as f64 - 0.5, y));
            }
        }
        self.touched.push((a, b));
    }

    #[inline]
    fn get(&self, i: usize) -> Option<Vector3<f64>> {
        self.rays.get(i).copied().flatten().flatten()
    }
}

/// Point `k` of the R2 low-discrepancy sequence in the unit square (Roberts 2018): a
/// subsample pattern whose integration error decorrelates between pixels, unlike a regular
/// grid whose error is systematic along straight edges.
#[inline]
fn r2_point(k: usize) -> (f64, f64) {
    const G: f64 = 1.324_717_957_244_746;
    let k = k as f64;
    ((0.5 + k / G).fract(), (0.5 + k / (G * G)).fract())
}

/// A per-pixel shift in [0, 1)² (a hash of the pixel): the Cranley–Patterson rotation of
/// the subsample pattern, so that integration errors of neighbouring pixels are independent
/// and average out instead of biasing a centroid.
#[inline]
fn pixel_shift(x: i64, y: i64) -> (f64, f64) {
    let mut h = (x as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (y as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
    h ^= h >> 29;
    h = h.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    h ^= h >> 32;
    (
        (h >> 40) as f64 / (1u64 << 24) as f64,
        ((h >> 16) & 0xFF_FFFF) as f64 / (1u64 << 24) as f64,
    )
}

/// Marks 32 × 32 tiles that are not flat background (any print box, grown by `grow` px).
fn tile_mask(
    prints_boxes: &[(i64, i64, i64, i64)],
    w: usize,
    h: usize,
    grow: i64,
) -> (Vec<bool>, usize) {
    let ts = 32usize;
    let tw = w.div_ceil(ts);
    let th = h.div_ceil(ts);
    let mut m = vec![false; tw * th];
    for &(x0, y0, x1, y1) in prints_boxes {
        let tx0 = ((x0 - grow).max(0) as usize) / ts;
        let ty0 = ((y0 - grow).max(0) as usize) / ts;
        let tx1 = (((x1 + grow).max(0) as usize) / ts).min(tw - 1);
        let ty1 = (((y1 + grow).max(0) as usize) / ts).min(th - 1);
        for ty in ty0..=ty1 {
            for tx in tx0..=tx1 {
                m[ty * tw + tx] = true;
            }
        }
    }
    (m, tw)
}

/// Gaussian blur of `img` restricted to the tiles where it is not flat (boxes of non-flat
/// content given as pixel boxes).
#[allow(clippy::needless_range_loop)]
fn blur_regions(img: &mut [f32], w: usize, h: usize, sigma: f64, boxes: &[(i64, i64, i64, i64)]) {
    if sigma <= 0.0 || img.is_empty() {
        return;
    }
    let rad = (3.5 * sigma).ceil() as i64;
    let kernel: Vec<f32> = {
        let k: Vec<f64> = (-rad..=rad)
            .map(|i| (-(i as f64).powi(2) / (2.0 * sigma * sigma)).exp())
            .collect();
        let s: f64 = k.iter().sum();
        k.iter().map(|v| (v / s) as f32).collect()
    };
    let (mask, tw) = tile_mask(boxes, w, h, 2 * rad + 2);
    let ts = 32usize;
    // Horizontal pass into `tmp` (a copy, so that pixels outside the marked tiles keep their
    // value), vertical pass from `tmp` back into `img`.
    let mut tmp = img.to_vec();
    let src: &[f32] = img;
    tmp.par_chunks_mut(w).enumerate().for_each(|(y, line)| {
        let ty = y / ts;
        for tx in 0..tw {
            if !mask[ty * tw + tx] {
                continue;
            }
            for x in tx * ts..((tx + 1) * ts).min(w) {
                let mut s = 0.0f32;
                for (k, kv) in kernel.iter().enumerate() {
                    let xx = (x as i64 + k as i64 - rad).clamp(0, w as i64 - 1) as usize;
                    s += kv * src[y * w + xx];
                }
                line[x] = s;
            }
        }
    });
    img.par_chunks_mut(w).enumerate().for_each(|(y, line)| {
        let ty = y / ts;
        for tx in 0..tw {
            if !mask[ty * tw + tx] {
                continue;
            }
            for x in tx * ts..((tx + 1) * ts).min(w) {
                let mut s = 0.0f32;
                for (k, kv) in kernel.iter().enumerate() {
                    let yy = (y as i64 + k as i64 - rad).clamp(0, h as i64 - 1) as usize;
                    s += kv * tmp[yy * w + x];
                }
                line[x] = s;
            }
        }
    });
}

/// Renders one image: reflectance ([`render_reflectance`]), PSF, illumination, vignetting,
/// noise (seeded by `seed` and `stream`, so the image is the same for a seed whatever the
/// number of threads), quantisation.
#[must_use]
#[allow(clippy::too_many_arguments)]
pub fn render_image<L: LensModel + Sync>(
    lens: &L,
    width: u32,
    height: u32,
    pose: &RenderPose,
    prints: &[Print],
    o: &RenderOptions,
    motion_px: [f64; 2],
    seed: u64,
    stream: u64,
) -> RenderedImage {
    let (w, h) = (width as usize, height as usize);
    let mut refl = render_reflectance(lens, width, height, pose, prints, o, motion_px);
    let motion = motion_px[0].hypot(motion_px[1]);
    let boxes: Vec<(i64, i64, i64, i64)> = prints
        .iter()
        .filter_map(|p| print_box(lens, pose, p, width, height, motion))
        .collect();
    blur_regions(&mut refl, w, h, o.psf_sigma_px, &boxes);
    let maxv = if o.bit_depth >= 16 { 65535.0 } else { 255.0 };
    let gain = maxv / o.full_well_e;
    let (cx, cy) = ((w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0);
    let half_diag2 = (cx * cx + cy * cy).max(1.0);
    let (ds, dc) = o.illumination_direction_rad.sin_cos();
    let ramp_scale = 1.0 / (w as f64).max(h as f64).max(1.0);
    let mut data = vec![0u16; w * h];
    data.par_chunks_mut(w).enumerate().for_each(|(y, line)| {
        let mut rng = Rng::new(seed, stream.wrapping_mul(1 << 24).wrapping_add(y as u64));
        let dy = y as f64 - cy;
        for (x, out) in line.iter_mut().enumerate() {
            let dx = x as f64 - cx;
            let illum = 1.0 + o.illumination_gradient * (dx * dc + dy * ds) * ramp_scale;
            let vig = 1.0 - o.vignetting * (dx * dx + dy * dy) / half_diag2;
            let e = o.full_well_e * o.exposure * illum * vig * f64::from(refl[y * w + x]);
            let e = if o.noise {
                e + e.max(0.0).sqrt() * rng.normal() + o.read_noise_e * rng.normal()
            } else {
                e
            };
            *out = (e * gain).round().clamp(0.0, maxv) as u16;
        }
    });
    RenderedImage {
        width,
        height,
        bit_depth: if o.bit_depth >= 16 { 16 } else { 8 },
        data,
    }
}
