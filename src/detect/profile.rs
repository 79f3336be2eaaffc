//! Blurred-profile model of a code ring (issue 4: zero ids on distractors, "reject, never
//! guess").
//!
//! The angular profile of a ring read along the sampling circle (`qm` in `detect::coded`:
//! normalised, 0 = dot colour, 1 = background, sample `i` at print angle 2π(i + ½)/m,
//! counter-clockwise on the print) is modelled for a grid of `n` equal sectors as the printed
//! run pattern (a code of `n` bits, the phase free) with fitted dark and bright levels,
//! convolved with a Gaussian blur of fitted σ (px, across each sector edge in the image).
//! Where the blur is a large part of a narrow run or of the ring band (small dots, heavy
//! blur, oblique views), the half-level crossings of the profile are not where the print's
//! edges are and transition-based grid fits can confuse sector counts; the model reproduces
//! the blurred profile itself, so another family's ring read on this family's grid leaves a
//! residual that the model of its own sector count does not.
//!
//! Geometry: the ring is sampled at `rho` dot radii on the ellipse-normalised circle, image
//! point `c + rho·A·(cos φ, −sin φ)` (`A` maps the unit circle onto the dot ellipse, px,
//! OpenCV pixel convention). A sector edge at print angle θ is the image line through the
//! centre along `A·(cos θ, −sin θ)`; a sample at φ lies `rho·|det A|·sin(φ − θ)/|A·(cos θ,
//! −sin θ)|` px from it, so the edge's blur σ px is σ·|A·u(θ)|/(rho·|det A|) in angle.

use super::coded::{ceil_i64, floor_exact, rem_euclid_near};
use std::f64::consts::{PI, TAU};

/// Phases per sector width tried before the local refinement.
const PHASES_PER_SECTOR: usize = 24;
/// Blur σ range searched (px across an edge): from nearly sharp to more than any scene the
/// detector reads rings in (the vote fails well before).
const BLUR_MIN_PX: f64 = 0.3;
/// Upper end of the blur σ range, px.
const BLUR_MAX_PX: f64 = 3.0;
/// Refinement rounds (phase, blur, bit flips).
const ROUNDS: usize = 3;
/// The own grid explains a profile clearly better than another sector count when
/// [`GridVerdict::ratio`] is at least this ...
pub(super) const CLEAR_RATIO: f64 = 1.5;
/// On dots of a mean radius from `PROFILE_SMALL_RADIUS_PX` (`detect::coded`, 3.75 px) the
/// model's own error is well below the differences between grids, so the own grid need only
/// be not worse than every other ([`GridVerdict::ratio`] at least this).
pub(super) const NOT_WORSE_RATIO: f64 = 1.0;
/// ... with this noise floor (normalised profile units, RMS): residuals below it cannot tell
/// grids apart.
pub(super) const NOISE_FLOOR: f64 = 0.01;
/// The highest empty-sector (paper) level ([`GridFit::bright`]) a ring of a small dot can
/// have, normalised (1 = the median of the white gap between dot and ring). The gap's middle
/// lies within ~1σ of the blurred dot and ring edges along the minor axis of a small oblique
/// dot, so its median is darker than the paper, but by less than a fifth: own-family fits of
/// the rendered rings of `tests/recall8.rs` (mean radius 2.6–3.9 px, 62–70°, blur σ 0.8–1
/// px) stay at ≤ 1.19 (1,675 reads). A narrow run of a wrong grid is compensated by a
/// brighter paper (the area of a blurred one-sector gap is its width times the contrast):
/// other-family rings read with a narrower gap fit at 1.28–1.37 (wrongid9).
pub(super) const SMALL_DOT_BRIGHT_MAX: f64 = 1.25;
/// Two fits are the same printed ring when their edges agree to this fraction of the narrower
/// sector ([`same_ring`]); the narrowest real difference, a 12-sector gap against a 14-sector
/// one, moves each edge by 0.083 of a 14-sector.
const SAME_EDGE_SECTORS: f64 = 0.04;

/// The sampling circle of a ring profile: the dot ellipse's affine map `a` (px per unit of
/// the normalised frame, image y down) and the sampling radius `rho` (dot radii).
#[derive(Debug, Clone, Copy)]
pub(super) struct RingFrame {
    /// Maps the unit circle onto the dot ellipse (px), as `Ellipse::affine`.
    pub a: [[f64; 2]; 2],
    /// Sampling radius in dot radii (the ring band's middle).
    pub rho: f64,
}

impl RingFrame {
    /// Image px per radian of print angle, measured across (perpendicular to) a sector edge
    /// at print angle `theta`.
    fn px_per_rad_across(&self, theta: f64) -> f64 {
        let (s, c) = theta.sin_cos();
        let (ux, uy) = (c, -s);
        let x = self.a[0][0] * ux + self.a[0][1] * uy;
        let y = self.a[1][0] * ux + self.a[1][1] * uy;
        let det = (self.a[0][0] * self.a[1][1] - self.a[0][1] * self.a[1][0]).abs();
        let len = x.hypot(y);
        if len > 0.0 {
            self.rho * det / len
        } else {
            0.0
        }
    }
}

/// The best blurred-profile model of a ring profile on a grid of `sectors` equal sectors.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct GridFit {
    /// Number of sectors of the grid.
    pub sectors: usize,
    /// Print angle (turns, in [0, 1)) where sector 0 starts.
    pub phase_turns: f64,
    /// Bit `s` set: sector `s` (counter-clockwise from the phase) is filled (dot colour).
    pub code: u32,
    /// Fitted Gaussian blur σ, px across the sector edges.
    pub blur_px: f64,
    /// Fitted level of a wide filled run (normalised profile units).
    pub dark: f64,
    /// Fitted level of a wide empty run.
    pub bright: f64,
    /// RMS residual of the profile samples (normalised units).
    pub rms: f64,
}

impl GridFit {
    /// Whether the fit's empty-sector level is one the ring can have: above the lowest level
    /// `bright_min` the fit may use (a fit held at that bound wanted a darker paper, i.e. its
    /// empty runs are wider than the ring's: another grid's gap explained by this one's wider
    /// one) and at most `bright_max` (see [`SMALL_DOT_BRIGHT_MAX`]).
    #[must_use]
    pub fn bright_plausible(&self, bright_min: f64, bright_max: f64) -> bool {
        self.bright > bright_min && self.bright <= bright_max
    }

    /// The sector edges of the fit: (print angle in turns, +1 where a filled run starts).
    #[must_use]
    pub fn edges(&self) -> Vec<(f64, f64)> {
        edges_of(self.code, self.sectors, self.phase_turns)
            .into_iter()
            .map(|(t, d)| (t / TAU, d))
            .collect()
    }
}

/// The standard normal distribution function (Abramowitz & Stegun 7.1.26 for erf, absolute
/// error below 1.5·10⁻⁷).
fn norm_cdf(z: f64) -> f64 {
    let x = z.abs() / std::f64::consts::SQRT_2;
    let t = 1.0 / (1.0 + 0.327_591_1 * x);
    let poly = t
        * (0.254_829_592
            + t * (-0.284_496_736
                + t * (1.421_413_741 + t * (-1.453_152_027 + t * 1.061_405_429))));
    let erfc = poly * (-x * x).exp();
    if z >= 0.0 {
        1.0 - 0.5 * erfc
    } else {
        0.5 * erfc
    }
}

/// The sector edges of `code` on `n` sectors starting at `phase_turns`: (print angle, rad;
/// +1 where a filled run starts, −1 where it ends).
fn edges_of(code: u32, n: usize, phase_turns: f64) -> Vec<(f64, f64)> {
    let bit = |s: usize| code & (1 << (s % n)) != 0;
    (0..n)
        .filter(|&s| bit(s) != bit(s + n - 1))
        .map(|s| {
            let t = (phase_turns + s as f64 / n as f64).rem_euclid(1.0);
            (TAU * t, if bit(s) { 1.0 } else { -1.0 })
        })
        .collect()
}

/// Blurred steps further than this many σ from a sample are taken as sharp (Φ(−5) ≈ 3·10⁻⁷).
const STEP_CUT_SIGMAS: f64 = 5.0;

/// The model's filled fraction at the sample angles `phis` (rad, increasing around the circle
/// but for one wrap, nearly evenly spaced) of the run pattern `code` on `n` sectors from
/// `phase_turns` with its `edges` (rad, direction; [`edges_of`]) blurred by `blur_px`: 1 inside
/// a wide filled run, 0 inside a wide empty one, the Gaussian-blurred run pattern in between.
/// The sharp pattern plus, for each edge, its blurred step minus its sharp step at the samples
/// within [`STEP_CUT_SIGMAS`] of it (found by walking from the sample nearest the edge; the
/// correction is zero beyond). Writes into `out`.
#[allow(clippy::too_many_arguments)]
fn filled_fraction(
    phis: &[f64],
    code: u32,
    n: usize,
    phase_turns: f64,
    edges: &[(f64, f64)],
    scales: &[f64],
    blur_px: f64,
    out: &mut Vec<f64>,
) {
    let m = phis.len();
    out.clear();
    let nf = n as f64;
    out.extend(phis.iter().map(|&phi| {
        // `rem_euclid` and `floor` below without libm calls (the same values).
        let pos = rem_euclid_near((phi / TAU - phase_turns) * nf, nf);
        let s = (pos as usize).min(n - 1);
        if code >> s & 1 == 1 {
            1.0
        } else {
            0.0
        }
    }));
    if m == 0 {
        return;
    }
    let wrap = |x: f64| x - TAU * floor_exact((x + PI) / TAU);
    let phi0 = phis[0];
    let spacing = TAU / m as f64;
    for (&(theta, dir), &scale) in edges.iter().zip(scales) {
        let k = scale / blur_px.max(1e-6);
        let reach = STEP_CUT_SIGMAS / k.max(1e-9);
        let i0 = (wrap(theta - phi0).rem_euclid(TAU) / spacing).round() as usize % m;
        let mut add = |j: usize| -> f64 {
            let d = wrap(phis[j] - theta);
            if d.abs() <= reach {
                let sharp = if d >= 0.0 { 1.0 } else { 0.0 };
                out[j] += dir * (norm_cdf(k * d) - sharp);
            }
            d
        };
        // Forward from the nearest sample while within reach ahead, then backward.
        let mut steps = 0;
        let mut j = i0;
        while steps < m && add(j) <= reach {
            j = (j + 1) % m;
            steps += 1;
        }
        let mut j = (i0 + m - 1) % m;
        while steps < m && add(j) >= -reach {
            j = (j + m - 1) % m;
            steps += 1;
        }
    }
}

/// Least squares `qm ≈ bright + (dark − bright)·f` with `bright ≥ bright_min`: (dark,
/// bright, residual sum of squares).
fn fit_levels(qm: &[f64], f: &[f64], bright_min: f64) -> (f64, f64, f64) {
    let n = qm.len() as f64;
    let (sf, sq) = (f.iter().sum::<f64>(), qm.iter().sum::<f64>());
    let sff: f64 = f.iter().map(|v| v * v).sum();
    let sfq: f64 = f.iter().zip(qm).map(|(a, b)| a * b).sum();
    let den = n * sff - sf * sf;
    let (mut b, mut c) = if den.abs() > 1e-12 {
        let c = (n * sfq - sf * sq) / den;
        ((sq - c * sf) / n, c)
    } else {
        (sq / n, 0.0)
    };
    if b < bright_min {
        // qm − bright_min ≈ c·f.
        b = bright_min;
        c = if sff > 0.0 { (sfq - b * sf) / sff } else { 0.0 };
    }
    let rss: f64 = f
        .iter()
        .zip(qm)
        .map(|(&fv, &q)| (q - b - c * fv).powi(2))
        .sum();
    (b + c, b, rss)
}

/// Where the profile's samples lie on the print, for the radial part of the model: the
/// samples are taken on the sampling ellipse (the dot's gradient fit, whose axes the blur
/// biases by a few per cent on a small oblique dot), and mapped through the dot's own ellipse
/// (its blur-aware intensity fit where there is one) to print angle and print radius. The
/// profile `qm` is the mean of `circles` sampling circles; sample `i` of circle `j` lies at
/// print radius `rhos[i·circles + j]` (dot radii) and, on the middle circle, at print angle
/// `phis[i]` (rad).
#[derive(Debug, Clone)]
pub(super) struct RingSamples {
    phis: Vec<f64>,
    rhos: Vec<f64>,
    circles: usize,
    /// Image px per unit of print radius (across the ring's circles) at each sample.
    radial_px: Vec<f64>,
    /// The printed band (inner, outer radius, dot radii).
    band: (f64, f64),
    /// Mean of (print angle − sampling angle), rad: turns a phase found on the sample indices
    /// into the print frame (the two ellipses' axis angles may differ by anything on a nearly
    /// circular dot).
    offset_rad: f64,
}

impl RingSamples {
    /// The samples at angles `phis` (rad, counter-clockwise on the print, evenly spaced) on
    /// the circles of radii `circle_rhos` (dot radii) of the sampling ellipse (`centre`, `a`,
    /// image point `centre + rho·a·(cos φ, −sin φ)`), mapped through the dot ellipse
    /// (`dot_centre`, `dot_a`); `band` is the printed ring (dot radii). `None` if `dot_a` is
    /// singular or there are no samples or circles.
    #[must_use]
    pub fn new(
        centre: (f64, f64),
        a: &[[f64; 2]; 2],
        circle_rhos: &[f64],
        phis: &[f64],
        dot_centre: (f64, f64),
        dot_a: &[[f64; 2]; 2],
        band: (f64, f64),
    ) -> Option<RingSamples> {
        let det = dot_a[0][0] * dot_a[1][1] - dot_a[0][1] * dot_a[1][0];
        let k = circle_rhos.len();
        if det.abs() < 1e-12 || k == 0 || phis.is_empty() {
            return None;
        }
        let inv = [
            [dot_a[1][1] / det, -dot_a[0][1] / det],
            [-dot_a[1][0] / det, dot_a[0][0] / det],
        ];
        let mid = k / 2;
        let mut out = RingSamples {
            phis: Vec::with_capacity(phis.len()),
            rhos: Vec::with_capacity(phis.len() * k),
            circles: k,
            radial_px: Vec::with_capacity(phis.len()),
            band,
            offset_rad: 0.0,
        };
        let (mut sx, mut sy) = (0.0, 0.0);
        for &phi in phis {
            let (s, co) = phi.sin_cos();
            let (ux, uy) = (co, -s);
            let mut print_angle = 0.0;
            for (j, &rho) in circle_rhos.iter().enumerate() {
                let dx = centre.0 + rho * (a[0][0] * ux + a[0][1] * uy) - dot_centre.0;
                let dy = centre.1 + rho * (a[1][0] * ux + a[1][1] * uy) - dot_centre.1;
                let vx = inv[0][0] * dx + inv[0][1] * dy;
                let vy = inv[1][0] * dx + inv[1][1] * dy;
                out.rhos.push(vx.hypot(vy));
                if j == mid {
                    print_angle = (-vy).atan2(vx).rem_euclid(TAU);
                }
            }
            // px per unit of print radius = |det A| / |A·u⊥| (u⊥ the tangent direction).
            // u = (cos θ, −sin θ) has the tangent direction u⊥ = (sin θ, cos θ).
            let (tx, ty) = print_angle.sin_cos();
            let wx = dot_a[0][0] * tx + dot_a[0][1] * ty;
            let wy = dot_a[1][0] * tx + dot_a[1][1] * ty;
            out.radial_px.push(det.abs() / wx.hypot(wy).max(1e-12));
            let d = print_angle - phi;
            sx += d.cos();
            sy += d.sin();
            out.phis.push(print_angle);
        }
        out.offset_rad = sy.atan2(sx);
        Some(out)
    }
}

/// Spacing (in ln σ) of the blur values of a [`RadialTable`]: the radial factors are smooth
/// in the blur (Φ(x) against ln σ has a second derivative below 0.5), so tabulated once per
/// ring at this spacing and interpolated linearly they are within ~0.001 of the exact values.
const RADIAL_TABLE_LN_STEP: f64 = 0.1;

/// The radial factors of a ring's samples (see [`RingSamples`]) tabulated over the blur range:
/// per blur value and sample, the ring band's share of a filled sector under the blur (mean
/// over the circles) and the dot's blurred spread (what the dot, 0 in `qm`'s units, darkens
/// the sample by: added back to `qm` before the levels are fitted).
#[derive(Debug, Clone)]
pub(super) struct RadialTable {
    ln_lo: f64,
    ln_step: f64,
    /// Number of blur values.
    t_n: usize,
    m: usize,
    /// `share[t·m + i]`, `spread[t·m + i]` at blur value `t`.
    share: Vec<f64>,
    spread: Vec<f64>,
}

impl RadialTable {
    /// The table of `geom` over `limits`' blur range.
    #[must_use]
    pub fn new(geom: &RingSamples, limits: ModelLimits) -> RadialTable {
        let (lo, hi) = limits.blur_range_px;
        let (ln_lo, ln_hi) = (lo.ln(), hi.max(lo * 1.001).ln());
        let t_n = ((ln_hi - ln_lo) / RADIAL_TABLE_LN_STEP).ceil() as usize + 1;
        let ln_step = (ln_hi - ln_lo) / (t_n - 1) as f64;
        let m = geom.phis.len();
        let (ri, ro) = geom.band;
        let inv_k = 1.0 / geom.circles as f64;
        let mut share = Vec::with_capacity(t_n * m);
        let mut spread = Vec::with_capacity(t_n * m);
        for t in 0..t_n {
            let blur = (ln_lo + ln_step * t as f64).exp();
            for i in 0..m {
                let z = geom.radial_px[i] / blur;
                let (mut sh, mut dot) = (0.0, 0.0);
                for &rho in &geom.rhos[i * geom.circles..(i + 1) * geom.circles] {
                    sh += norm_cdf((rho - ri) * z) - norm_cdf((rho - ro) * z);
                    dot += norm_cdf((1.0 - rho) * z);
                }
                share.push(sh * inv_k);
                spread.push(dot * inv_k);
            }
        }
        RadialTable {
            ln_lo,
            ln_step,
            t_n,
            m,
            share,
            spread,
        }
    }

    /// Interpolated (share, spread) at `blur_px` into the two buffers.
    fn at(&self, blur_px: f64, share: &mut Vec<f64>, spread: &mut Vec<f64>) {
        let x = ((blur_px.max(1e-6).ln() - self.ln_lo) / self.ln_step)
            .clamp(0.0, (self.t_n - 1) as f64);
        let t = (x.floor() as usize).min(self.t_n - 2);
        let w = x - t as f64;
        let (a, b) = (t * self.m, (t + 1) * self.m);
        share.clear();
        spread.clear();
        share.extend((0..self.m).map(|i| self.share[a + i] * (1.0 - w) + self.share[b + i] * w));
        spread.extend((0..self.m).map(|i| self.spread[a + i] * (1.0 - w) + self.spread[b + i] * w));
    }
}

/// Reusable buffers and the fixed inputs of one profile's fits.
struct Fitter<'a> {
    qm: &'a [f64],
    frame: RingFrame,
    radial: Option<&'a RadialTable>,
    bright_min: f64,
    phis: Vec<f64>,
    f: Vec<f64>,
    scales: Vec<f64>,
    /// The blur of the radial factors below (NaN: none yet).
    radial_blur: f64,
    /// Per sample: the ring band's share of a filled sector (1 without geometry).
    share: Vec<f64>,
    /// Per sample: `qm` plus the dot's blurred spread.
    target: Vec<f64>,
    evals: usize,
}

impl Fitter<'_> {
    /// The radial factors for `blur_px` (kept while the phase and code searches keep the
    /// blur).
    fn radial(&mut self, blur_px: f64) {
        if blur_px == self.radial_blur {
            return;
        }
        self.radial_blur = blur_px;
        let Some(table) = self.radial else {
            self.share.clear();
            self.share.resize(self.qm.len(), 1.0);
            self.target.clear();
            self.target.extend_from_slice(self.qm);
            return;
        };
        let mut spread = std::mem::take(&mut self.target);
        table.at(blur_px, &mut self.share, &mut spread);
        for (v, &q) in spread.iter_mut().zip(self.qm) {
            *v += q;
        }
        self.target = spread;
    }

    /// (dark, bright, rss) of `code` on `n` sectors at `phase_turns` under `blur_px`.
    fn eval(&mut self, code: u32, n: usize, phase_turns: f64, blur_px: f64) -> (f64, f64, f64) {
        self.evals += 1;
        let edges = edges_of(code, n, phase_turns);
        if edges.is_empty() {
            return (f64::NAN, f64::NAN, f64::INFINITY);
        }
        self.radial(blur_px);
        self.scales.clear();
        for &(t, _) in &edges {
            self.scales.push(self.frame.px_per_rad_across(t));
        }
        let mut f = std::mem::take(&mut self.f);
        filled_fraction(
            &self.phis,
            code,
            n,
            phase_turns,
            &edges,
            &self.scales,
            blur_px,
            &mut f,
        );
        for (v, &sh) in f.iter_mut().zip(&self.share) {
            *v *= sh;
        }
        let r = fit_levels(&self.target, &f, self.bright_min);
        self.f = f;
        r
    }
}

/// Sector means of `qm` on `n` sectors from sample position `phase` (samples): the code with
/// every sector whose mean is below `level` filled, and the sum of |mean − `level`| (how
/// decided).
fn code_at(qm: &[f64], n: usize, phase: f64, level: f64) -> (u32, f64) {
    let m = qm.len() as i64;
    let width = qm.len() as f64 / n as f64;
    let mut code = 0u32;
    let mut score = 0.0;
    for s in 0..n {
        let lo = ceil_i64(phase + s as f64 * width - 0.5);
        let hi = ceil_i64(phase + (s + 1) as f64 * width - 0.5);
        let sum: f64 = (lo..hi).map(|j| qm[j.rem_euclid(m) as usize]).sum();
        let mean = sum / (hi - lo).max(1) as f64;
        if mean < level {
            code |= 1 << s;
        }
        score += (mean - level).abs();
    }
    (code, score)
}

/// Golden-section minimum of `g` on [lo, hi] (`iters` steps): (argument, value).
fn golden(mut g: impl FnMut(f64) -> f64, lo: f64, hi: f64, iters: usize) -> (f64, f64) {
    let r = 0.5 * (5f64.sqrt() - 1.0);
    let (mut a, mut b) = (lo, hi);
    let mut x1 = b - r * (b - a);
    let mut x2 = a + r * (b - a);
    let (mut f1, mut f2) = (g(x1), g(x2));
    for _ in 0..iters {
        if f1 <= f2 {
            b = x2;
            x2 = x1;
            f2 = f1;
            x1 = b - r * (b - a);
            f1 = g(x1);
        } else {
            a = x1;
            x1 = x2;
            f1 = f2;
            x2 = a + r * (b - a);
            f2 = g(x2);
        }
    }
    if f1 <= f2 {
        (x1, f1)
    } else {
        (x2, f2)
    }
}

/// What the model may assume about the ring: the blur σ range (px across an edge) and the
/// lowest bright level (normalised; an empty sector lies between the white gap, which is 1 by
/// the normalisation, and the white quiet zone, so it is at least about as bright as the gap).
#[derive(Debug, Clone, Copy)]
pub(super) struct ModelLimits {
    /// (lowest, highest) blur σ, px.
    pub blur_range_px: (f64, f64),
    /// Lowest bright level.
    pub bright_min: f64,
}

impl ModelLimits {
    /// The limits when the dot's edge blur `dot_blur_px` (Gaussian σ, px, e.g. from the
    /// dot's intensity fit) is known: the ring's edges have the same blur up to the sampling's
    /// own smoothing and an anisotropic blur, so σ within [0.75, 1.33]× the dot's (within
    /// [`BLUR_MIN_PX`], [`BLUR_MAX_PX`]); unknown or not finite: the whole range.
    #[must_use]
    pub fn with_dot_blur(dot_blur_px: Option<f64>, bright_min: f64) -> ModelLimits {
        let full = (BLUR_MIN_PX, BLUR_MAX_PX);
        let blur_range_px = match dot_blur_px {
            Some(b) if b.is_finite() && b > 0.0 => {
                let lo = (0.75 * b).clamp(BLUR_MIN_PX, BLUR_MAX_PX);
                let hi = (1.33 * b).clamp(BLUR_MIN_PX, BLUR_MAX_PX);
                if hi > lo * 1.01 {
                    (lo, hi)
                } else {
                    full
                }
            }
            _ => full,
        };
        ModelLimits {
            blur_range_px,
            bright_min,
        }
    }
}

/// The best blurred-profile model of the ring profile `qm` (see the module documentation) on
/// a grid of `n` sectors: phase, code, blur σ (within `limits`) and the two levels (bright
/// at least `limits.bright_min`). Started at the phase whose sector means are most decided (of
/// `PHASES_PER_SECTOR` per sector), then `ROUNDS` rounds of a golden-section search of the
/// phase (± half a sector), of the blur, and of single bit flips (kept when they lower the
/// residual), so that a wrong grid gets its best pattern too. Returns the fit and the number
/// of model evaluations; `None` if `n` is 0 or above 31, `qm` has fewer than 2 samples per
/// sector, or no phase gives a pattern with both filled and empty sectors.
pub(super) fn fit_grid(
    qm: &[f64],
    n: usize,
    frame: RingFrame,
    geom: Option<(&RingSamples, &RadialTable)>,
    limits: ModelLimits,
) -> Option<(GridFit, usize)> {
    if n == 0
        || n > 31
        || qm.len() < 2 * n
        || geom.is_some_and(|(g, t)| g.phis.len() != qm.len() || t.m != qm.len())
    {
        return None;
    }
    let m = qm.len();
    let width = m as f64 / n as f64;
    let full = (1u32 << n) - 1;
    // Halfway between the profile's extremes: under heavy blur a one-sector run never
    // reaches ½.
    let (lo, hi) = qm
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    let level = 0.5 * (lo + hi);
    let (mut phase_s, mut code) = (0.0, 0u32);
    let mut best_score = f64::NEG_INFINITY;
    for t in 0..PHASES_PER_SECTOR {
        let p = width * t as f64 / PHASES_PER_SECTOR as f64;
        let (c, sc) = code_at(qm, n, p, level);
        if c != 0 && c != full && sc > best_score {
            best_score = sc;
            phase_s = p;
            code = c;
        }
    }
    if code == 0 || code == full {
        return None;
    }
    let mut fitter = Fitter {
        qm,
        frame,
        radial: geom.map(|(_, t)| t),
        bright_min: limits.bright_min,
        phis: geom.map_or_else(
            || (0..m).map(|i| TAU * (i as f64 + 0.5) / m as f64).collect(),
            |(g, _)| g.phis.clone(),
        ),
        f: Vec::with_capacity(m),
        scales: Vec::new(),
        radial_blur: f64::NAN,
        share: Vec::with_capacity(m),
        target: Vec::with_capacity(m),
        evals: 0,
    };
    // Sample position p starts the grid at sampling angle position p, i.e. print angle p/m
    // turns plus the sampling-to-print offset.
    let mut phase = phase_s / m as f64 + geom.map_or(0.0, |(g, _)| g.offset_rad / TAU);
    let (blur_lo, blur_hi) = limits.blur_range_px;
    let mut blur = (blur_lo * blur_hi).sqrt();
    let mut rss = fitter.eval(code, n, phase, blur).2;
    let sector = 1.0 / n as f64;
    for round in 0..ROUNDS {
        let half = if round == 0 { 0.5 } else { 0.15 } * sector;
        let (p, v) = golden(
            |p| fitter.eval(code, n, p, blur).2,
            phase - half,
            phase + half,
            if round == 0 { 14 } else { 9 },
        );
        if v < rss {
            phase = p;
            rss = v;
        }
        let (lb, v) = golden(
            |lb| fitter.eval(code, n, phase, lb.exp()).2,
            blur_lo.ln(),
            blur_hi.ln(),
            12,
        );
        if v < rss {
            blur = lb.exp();
            rss = v;
        }
        let mut flipped = false;
        for s in 0..n {
            let c = code ^ (1 << s);
            if c == 0 || c == full {
                continue;
            }
            let v = fitter.eval(c, n, phase, blur).2;
            if v < rss {
                code = c;
                rss = v;
                flipped = true;
            }
        }
        // Swaps of neighbouring unequal sectors: a run one sector off (e.g. a one-sector gap
        // at the wrong place) takes two flips, each of which alone may fit worse.
        for s in 0..n {
            let t = (s + 1) % n;
            if (code >> s & 1) == (code >> t & 1) {
                continue;
            }
            let c = code ^ (1 << s) ^ (1 << t);
            let v = fitter.eval(c, n, phase, blur).2;
            if v < rss {
                code = c;
                rss = v;
                flipped = true;
            }
        }
        if round > 0 && !flipped {
            break;
        }
    }
    let (dark, bright, rss) = fitter.eval(code, n, phase, blur);
    let dof = (m as f64 - 4.0).max(1.0);
    Some((
        GridFit {
            sectors: n,
            phase_turns: phase.rem_euclid(1.0),
            code,
            blur_px: blur,
            dark,
            bright,
            rms: (rss / dof).sqrt(),
        },
        fitter.evals,
    ))
}

/// Whether two fits describe the same printed ring: as many edges, each edge of one within a
/// `SAME_EDGE_SECTORS` of the narrower sector of an edge of the other with the same direction. A ring of
/// one family that is also, exactly, a ring of another (transitions on boundaries common to
/// both grids) cannot be told apart by any profile: it does not count as a competing grid.
#[must_use]
pub(super) fn same_ring(a: &GridFit, b: &GridFit) -> bool {
    let (ea, eb) = (a.edges(), b.edges());
    if ea.len() != eb.len() {
        return false;
    }
    let tol = SAME_EDGE_SECTORS / a.sectors.max(b.sectors) as f64;
    let dist = |x: f64, y: f64| {
        let d = (x - y).rem_euclid(1.0);
        d.min(1.0 - d)
    };
    ea.iter()
        .all(|&(t, d)| eb.iter().any(|&(u, e)| e == d && dist(t, u) <= tol))
}

/// The verdict of the blurred-profile comparison of a ring read on `own` sectors.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct GridVerdict {
    /// The model on the own grid.
    pub own: GridFit,
    /// The best model on another sector count that is not the same printed ring (`None` if
    /// every other grid fails or gives the same ring).
    pub rival: Option<GridFit>,
    /// (rival RMS² + floor²) / (own RMS² + floor²): how much better the own grid explains the
    /// profile (infinite without a rival).
    pub ratio: f64,
    /// Model evaluations spent (cost).
    pub evals: usize,
}

/// Fits the profile `qm` on the `own` sector count and on every other count of `others`
/// (duplicates and `own` skipped) and compares the residuals with the noise floor `floor`
/// (normalised units, RMS): see [`GridVerdict`]. `None` if the own grid cannot be fitted.
pub(super) fn compare_grids(
    qm: &[f64],
    own: usize,
    others: &[usize],
    frame: RingFrame,
    geom: Option<&RingSamples>,
    limits: ModelLimits,
    floor: f64,
) -> Option<GridVerdict> {
    let table = geom.map(|g| RadialTable::new(g, limits));
    let geom = geom.zip(table.as_ref());
    let (own_fit, mut evals) = fit_grid(qm, own, frame, geom, limits)?;
    let mut seen = vec![own];
    let mut rival: Option<GridFit> = None;
    for &n in others {
        if seen.contains(&n) {
            continue;
        }
        seen.push(n);
        let Some((fit, e)) = fit_grid(qm, n, frame, geom, limits) else {
            continue;
        };
        evals += e;
        if same_ring(&own_fit, &fit) {
            continue;
        }
        if rival.as_ref().is_none_or(|r| fit.rms < r.rms) {
            rival = Some(fit);
        }
    }
    let f2 = floor * floor;
    let ratio = rival.as_ref().map_or(f64::INFINITY, |r| {
        (r.rms * r.rms + f2) / (own_fit.rms * own_fit.rms + f2)
    });
    Some(GridVerdict {
        own: own_fit,
        rival,
        ratio,
        evals,
    })
}

#[cfg(test)]
mod tests {
    use super::{
        compare_grids, fit_grid, norm_cdf, ModelLimits, RingFrame, CLEAR_RATIO, NOISE_FLOOR,
    };
    use std::f64::consts::TAU;

    /// A frontal frame: dot radius `r` px, sampling radius `rho` dot radii.
    fn frontal(r: f64, rho: f64) -> RingFrame {
        RingFrame {
            a: [[r, 0.0], [0.0, r]],
            rho,
        }
    }

    /// The blurred profile of `code` on `n` sectors at `phase` turns, sampled at `m` points,
    /// computed independently by numerical convolution along the circle (frontal frame, px per
    /// radian `px_per_rad`), between levels `dark` and `bright`.
    #[allow(clippy::too_many_arguments)]
    fn reference_profile(
        code: u32,
        n: usize,
        phase: f64,
        m: usize,
        blur_px: f64,
        px_per_rad: f64,
        dark: f64,
        bright: f64,
    ) -> Vec<f64> {
        let filled = |turn: f64| {
            let pos = ((turn - phase).rem_euclid(1.0) * n as f64).floor() as usize % n;
            code & (1 << pos) != 0
        };
        let sig_turns = blur_px / px_per_rad / TAU;
        (0..m)
            .map(|i| {
                let t = (i as f64 + 0.5) / m as f64;
                let k = 4000;
                let (mut acc, mut wsum) = (0.0, 0.0);
                for j in 0..=k {
                    let x = -6.0 + 12.0 * j as f64 / k as f64;
                    let w = (-0.5 * x * x).exp();
                    wsum += w;
                    if filled(t + x * sig_turns) {
                        acc += w;
                    }
                }
                let f = acc / wsum;
                bright + (dark - bright) * f
            })
            .collect()
    }

    /// No blur prior, no bright floor.
    fn free() -> ModelLimits {
        ModelLimits::with_dot_blur(None, f64::NEG_INFINITY)
    }

    /// The detector's limits: the dot blur known, empty sectors at least 0.97.
    fn known(blur: f64) -> ModelLimits {
        ModelLimits::with_dot_blur(Some(blur), 0.97)
    }

    #[test]
    fn normal_cdf_matches_known_values() {
        assert!((norm_cdf(0.0) - 0.5).abs() < 1e-7);
        assert!((norm_cdf(1.0) - 0.841_344_746).abs() < 2e-7);
        assert!((norm_cdf(-1.959_963_985) - 0.025).abs() < 2e-7);
    }

    /// A synthetic blurred profile of known grid, phase, levels and blur is recovered: the
    /// code (up to the rotation the phase absorbs), the phase to 1/100 of a sector, the blur
    /// to 10 %, the levels to 0.01, and a residual at the reference's discretisation level.
    #[test]
    fn blurred_profile_of_known_grid_is_recovered() {
        let cases = [
            (0b0000_1011_0110u32, 12usize, 0.013, 1.2, 3.0, 0.25, 0.95),
            (0b1111_1110_1111, 12, 0.051, 0.8, 6.0, 0.05, 1.0),
            (0b00_1110_0110_1001, 14, 0.030, 1.5, 2.5, 0.3, 1.02),
            (0b0110_1100_0101_1001, 16, 0.002, 0.6, 8.0, 0.0, 1.0),
        ];
        for &(code, n, phase, blur, r, dark, bright) in &cases {
            let rho = 2.875;
            let m = 12 * 12;
            let qm = reference_profile(code, n, phase, m, blur, rho * r, dark, bright);
            let (fit, _) = fit_grid(&qm, n, frontal(r, rho), None, free()).expect("fit");
            // Same edges in turns (the code may be rotated against `phase` by whole sectors).
            let expected = super::edges_of(code, n, phase);
            let got = fit.edges();
            assert_eq!(got.len(), expected.len(), "{fit:?}");
            for &(t, d) in &expected {
                let t = t / TAU;
                let ok = got.iter().any(|&(u, e)| {
                    let dd = (u - t).rem_euclid(1.0);
                    e == d && dd.min(1.0 - dd) < 0.01 / n as f64
                });
                assert!(ok, "edge {t} missing in {fit:?}");
            }
            assert!(
                (fit.blur_px / blur - 1.0).abs() < 0.1,
                "{fit:?} blur {blur}"
            );
            assert!((fit.dark - dark).abs() < 0.01, "{fit:?}");
            assert!((fit.bright - bright).abs() < 0.01, "{fit:?}");
            assert!(fit.rms < 0.003, "{fit:?}");
        }
    }

    /// Another grid's profile is told apart: rings of 12, 14 and 16 sectors (one narrow gap,
    /// few or many transitions) on dots of 4–6 px under blur σ 1.0–1.5 px with ±1 % noise are
    /// explained clearly better (ratio ≥ `CLEAR_RATIO`) by their own sector count's model than by the
    /// other's, and read on the other grid the ratio is below its inverse. On a dot of 2.5 px under blur
    /// 1.2 px the one-gap 14-sector ring is not told apart from a 12-sector one (the blurred
    /// dip of a 25.7° gap and that of a 30° gap with a little less blur and depth differ by
    /// less than the noise): the ratio stays below `CLEAR_RATIO`, which is why the detector
    /// rejects rather than reads when the own grid is not clearly better.
    #[test]
    fn profile_of_another_sector_count_is_told_apart() {
        let cases = [
            (0b11_1111_1011_1111u32, 14usize, 12usize, 1.2, 6.0),
            (0b11_1111_1011_1111, 14, 16, 1.5, 6.0),
            (0b1111_1101_1111, 12, 14, 1.0, 4.0),
            (0b0000_1111_0011, 12, 14, 1.3, 5.0),
            (0b0011_0111_0001_1011, 16, 14, 1.0, 4.0),
        ];
        let mut state = 0x9E37_79B9_7F4A_7C15u64;
        let mut noisy = |code: u32, n: usize, blur: f64, r: f64| {
            let rho = 2.875;
            let mut qm = reference_profile(code, n, 0.021, 144, blur, rho * r, 0.3, 1.0);
            for v in &mut qm {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                *v += 0.02 * ((state % 1001) as f64 / 1000.0 - 0.5);
            }
            qm
        };
        for &(code, n, other, blur, r) in &cases {
            let qm = noisy(code, n, blur, r);
            let v = compare_grids(
                &qm,
                n,
                &[other],
                frontal(r, 2.875),
                None,
                known(blur),
                NOISE_FLOOR,
            )
            .expect("fit");
            assert!(v.ratio > CLEAR_RATIO, "own {n} vs {other}: {v:?}");
            let w = compare_grids(
                &qm,
                other,
                &[n],
                frontal(r, 2.875),
                None,
                known(blur),
                NOISE_FLOOR,
            )
            .expect("fit");
            assert!(w.ratio < 1.0 / CLEAR_RATIO, "read on {other}: {w:?}");
        }
        let qm = noisy(0b11_1111_1011_1111, 14, 1.2, 2.5);
        let w = compare_grids(
            &qm,
            12,
            &[14],
            frontal(2.5, 2.875),
            None,
            free(),
            NOISE_FLOOR,
        )
        .expect("fit");
        assert!(w.ratio < CLEAR_RATIO, "tiny dot read on 12: {w:?}");
    }
}
