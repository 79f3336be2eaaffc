//! A PhotoModeler-compatible centre of uncoded dots: the background-subtracted grey-value
//! centroid inside the dot's ellipse grown by a margin. An alternative to the default centre
//! (the centre of the ellipse fitted to the dot's edge), off unless called.
//!
//! PhotoModeler marks circular targets whose diameter exceeds its "Sub-pixel method threshold
//! size" preference with a centroid method, smaller ones by least-squares template matching,
//! and by default on the green channel of colour images
//! (<https://photomodeler.com/downloads/OnlineHelp/pages/lsm-vs-centroid-methods.html>); its
//! exact weighting and window are not published. This module implements the textbook form:
//! for a dark dot, weight `w = max(0, B − I)` for every pixel whose centre lies inside the
//! dot's fitted ellipse grown by `margin_px` along both semi-axes, where `B` is the median of
//! the pixels in a ring around the dot (between the ellipse grown by `background_inner_px`
//! and by `background_outer_px`); a light dot uses `max(0, I − B)`. The centre is `Σ w p / Σ w`
//! over pixel centres `p` (OpenCV convention: the centre of the top-left pixel is (0, 0)).
//!
//! Like the ellipse centre, the centroid is that of the dot's *image*: it carries the
//! perspective (eccentricity) bias of a tilted dot and is not corrected for it (the same as
//! PhotoModeler's marks, see `BENCHMARKS.md`). Its noise is larger than the edge fit's
//! (every pixel of the window contributes its noise with a lever arm up to the window
//! radius), and an uneven background inside the window pulls it. Measured against simulator
//! truth in `tests/pm3.rs` (`centroid_option_against_simulator_truth`).

use super::{Detection, DetectionKind, GrayImage, Pixel, Polarity};

/// Options of [`centroid_dot_centres`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CentroidOptions {
    /// Growth of the fitted ellipse's semi-axes for the centroid window, px (≥ 0).
    pub margin_px: f64,
    /// Growth of the semi-axes where the background ring starts, px (> `margin_px`).
    pub background_inner_px: f64,
    /// Growth of the semi-axes where the background ring ends, px (> `background_inner_px`).
    pub background_outer_px: f64,
}

impl Default for CentroidOptions {
    /// Margin 2 px, background ring 6–10 px beyond the ellipse (the settings of the
    /// experiment on DBAT's PhotoModeler-sheet images in `BENCHMARKS.md`).
    fn default() -> Self {
        Self {
            margin_px: 2.0,
            background_inner_px: 6.0,
            background_outer_px: 10.0,
        }
    }
}

/// Invalid [`CentroidOptions`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("centroid options: {field} = {value} ({expected})")]
pub struct CentroidOptionsError {
    /// The field.
    pub field: &'static str,
    /// Its value.
    pub value: f64,
    /// What it must be.
    pub expected: &'static str,
}

impl CentroidOptions {
    /// Checks the options.
    ///
    /// # Errors
    /// [`CentroidOptionsError`] naming the first field out of range.
    pub fn validate(&self) -> Result<(), CentroidOptionsError> {
        let bad = |field, value, expected| {
            Err(CentroidOptionsError {
                field,
                value,
                expected,
            })
        };
        if !(self.margin_px >= 0.0 && self.margin_px.is_finite()) {
            return bad("margin_px", self.margin_px, "finite, >= 0");
        }
        if !(self.background_inner_px > self.margin_px && self.background_inner_px.is_finite()) {
            return bad(
                "background_inner_px",
                self.background_inner_px,
                "finite, > margin_px",
            );
        }
        if !(self.background_outer_px > self.background_inner_px
            && self.background_outer_px.is_finite())
        {
            return bad(
                "background_outer_px",
                self.background_outer_px,
                "finite, > background_inner_px",
            );
        }
        Ok(())
    }
}

/// Replaces the centre (`x`, `y`) of every uncoded dot in `targets` that has a fitted ellipse
/// and a polarity by its background-subtracted grey-value centroid in `img` (see the module
/// documentation); other targets, and dots whose background ring leaves the image or whose
/// weights vanish, are left as they are. The ellipse itself is not changed. Returns how many
/// centres were replaced.
///
/// Apply it to the detector's output *instead of* the plain-dot eccentricity correction
/// (`DetectOptions::plain_dot_lens`): the centroid replaces whatever centre the dot had.
///
/// # Errors
/// [`CentroidOptionsError`] for invalid options.
pub fn centroid_dot_centres<P: Pixel>(
    img: &GrayImage<P>,
    targets: &mut [Detection],
    options: &CentroidOptions,
) -> Result<usize, CentroidOptionsError> {
    options.validate()?;
    let mut moved = 0;
    for d in targets.iter_mut() {
        if d.kind != DetectionKind::Uncoded {
            continue;
        }
        let (Some(e), Some(pol)) = (d.ellipse, d.polarity) else {
            continue;
        };
        if let Some((x, y)) = centroid(img, &e, pol, options) {
            d.x = x;
            d.y = y;
            moved += 1;
        }
    }
    Ok(moved)
}

/// The centroid of one dot; `None` when its background ring leaves the image or no pixel
/// has weight.
fn centroid<P: Pixel>(
    img: &GrayImage<P>,
    e: &super::ellipse::Ellipse,
    pol: Polarity,
    o: &CentroidOptions,
) -> Option<(f64, f64)> {
    let (a, b) = (e.semi_major_px, e.semi_minor_px);
    if !(a.is_finite() && b.is_finite() && a > 0.0 && b > 0.0) {
        return None;
    }
    let reach = a + o.background_outer_px + 1.0;
    let (x0, x1) = ((e.cx - reach).floor(), (e.cx + reach).ceil());
    let (y0, y1) = ((e.cy - reach).floor(), (e.cy + reach).ceil());
    if x0 < 0.0 || y0 < 0.0 || x1 >= img.width() as f64 || y1 >= img.height() as f64 {
        return None;
    }
    let (s, c) = e.angle_rad.sin_cos();
    // Squared normalised radius of p in the ellipse grown by g.
    let rho2 = |px: f64, py: f64, g: f64| {
        let (dx, dy) = (px - e.cx, py - e.cy);
        let (u, v) = (c * dx + s * dy, -s * dx + c * dy);
        (u / (a + g)).powi(2) + (v / (b + g)).powi(2)
    };
    let (x0, x1, y0, y1) = (x0 as usize, x1 as usize, y0 as usize, y1 as usize);
    let mut ring = Vec::new();
    for row in y0..=y1 {
        for col in x0..=x1 {
            let (px, py) = (col as f64, row as f64);
            if rho2(px, py, o.background_inner_px) > 1.0
                && rho2(px, py, o.background_outer_px) <= 1.0
            {
                ring.push(img.get(col, row)?);
            }
        }
    }
    if ring.is_empty() {
        return None;
    }
    ring.sort_by(f32::total_cmp);
    let bg = f64::from(ring[ring.len() / 2]);
    let (mut sw, mut sx, mut sy) = (0.0f64, 0.0f64, 0.0f64);
    for row in y0..=y1 {
        for col in x0..=x1 {
            let (px, py) = (col as f64, row as f64);
            if rho2(px, py, o.margin_px) > 1.0 {
                continue;
            }
            let v = f64::from(img.get(col, row)?);
            let w = match pol {
                Polarity::BlackOnWhite => bg - v,
                Polarity::WhiteOnBlack => v - bg,
            }
            .max(0.0);
            sw += w;
            sx += w * px;
            sy += w * py;
        }
    }
    (sw > 0.0).then(|| (sx / sw, sy / sw))
}
