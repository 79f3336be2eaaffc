//! Chessboard inner corners: saddle points of the smoothed image (negative Hessian
//! determinant), a lattice grown from a seed by linear extrapolation, the corner order of
//! OpenCV's `findChessboardCorners`, and gradient-orthogonality subpixel refinement (the
//! criterion of OpenCV's `cornerSubPix`).
//!
//! **Order** (checked against OpenCV 4.6 on the `left*.jpg` set, see
//! `tests/data/opencv_calib/README.md`): row-major with `pattern_width` corners per row; corner 0
//! is the board corner whose diagonal neighbour square (between corners 0, 1, W and W+1) is
//! dark, and rows advance so that `(c1 − c0) × (cW − c0) > 0` in pixel coordinates (clockwise on
//! the screen). When the colours cannot decide (the colouring is symmetric under a half turn:
//! both pattern dimensions even, or both odd), the first row is the upper one. For even×even
//! patterns that is OpenCV's rule too; for odd×odd patterns (e.g. 5×7) OpenCV's choice comes
//! from its internal contour order and is not reproduced: on OpenCV's `chess1..7.jpg` our
//! order is the reverse of OpenCV's on 6 of 7 images (OpenCV's own test accepts either).
//! Pixel convention: OpenCV's (centre of the top-left pixel at (0, 0)).

use super::image::{GrayImage, GrayImageF32, Pixel};

/// Errors of [`detect_chessboard`].
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ChessboardError {
    /// The pattern size is too small.
    #[error("chessboard pattern {width}x{height} inner corners: expected at least 2x2")]
    BadPattern {
        /// Inner corners per row.
        width: usize,
        /// Inner corners per column.
        height: usize,
    },
}

/// Options of [`detect_chessboard`].
#[derive(Debug, Clone)]
pub struct ChessboardOptions {
    /// Inner corners per row (OpenCV `patternSize.width`).
    pub pattern_width: usize,
    /// Inner corners per column (OpenCV `patternSize.height`).
    pub pattern_height: usize,
    /// Half size of the subpixel window, px (OpenCV `winSize`, e.g. 5 for an 11 × 11 window).
    pub subpix_half_window: usize,
    /// Stop the subpixel iteration when the corner moves less than this, px.
    pub subpix_eps_px: f64,
    /// Maximum subpixel iterations.
    pub subpix_max_iter: usize,
}

impl ChessboardOptions {
    /// Options for a board with `width × height` inner corners, window 5, converged refinement.
    #[must_use]
    pub fn new(width: usize, height: usize) -> Self {
        Self {
            pattern_width: width,
            pattern_height: height,
            subpix_half_window: 5,
            subpix_eps_px: 1e-3,
            subpix_max_iter: 100,
        }
    }
}

fn gaussian_blur<P: Pixel>(img: &GrayImage<P>, sigma: f64) -> Vec<f32> {
    let (w, h) = (img.width(), img.height());
    let rad = (3.0 * sigma).ceil() as isize;
    let k: Vec<f32> = (-rad..=rad)
        .map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp() as f32)
        .collect();
    let ks: f32 = k.iter().sum();
    let k: Vec<f32> = k.iter().map(|v| v / ks).collect();
    let src = img.data();
    let mut tmp = vec![0f32; w * h];
    for y in 0..h {
        let row = &src[y * w..(y + 1) * w];
        for x in 0..w {
            let mut s = 0.0;
            for (j, kv) in k.iter().enumerate() {
                let xx = (x as isize + j as isize - rad).clamp(0, w as isize - 1) as usize;
                s += kv * row[xx].to_f32();
            }
            tmp[y * w + x] = s;
        }
    }
    let mut out = vec![0f32; w * h];
    for y in 0..h {
        for (j, kv) in k.iter().enumerate() {
            let yy = (y as isize + j as isize - rad).clamp(0, h as isize - 1) as usize;
            let (o, t) = (&mut out[y * w..(y + 1) * w], &tmp[yy * w..(yy + 1) * w]);
            for x in 0..w {
                o[x] += kv * t[x];
            }
        }
    }
    out
}

/// An X-junction test on a circle of radius `rho`: 16 samples, classified against their mean,
/// change class exactly 4 times, opposite samples agree, and the contrast is clear.
fn is_x_junction(b: &[f32], w: usize, h: usize, x: usize, y: usize, rho: f64) -> bool {
    let mut v = [0f32; 16];
    for (k, vk) in v.iter_mut().enumerate() {
        let a = std::f64::consts::TAU * k as f64 / 16.0;
        let px = (x as f64 + rho * a.cos()).round();
        let py = (y as f64 + rho * a.sin()).round();
        if px < 0.0 || py < 0.0 || px as usize >= w || py as usize >= h {
            return false;
        }
        *vk = b[py as usize * w + px as usize];
    }
    let mean = v.iter().sum::<f32>() / 16.0;
    let dev = v.iter().map(|x| (x - mean).abs()).sum::<f32>() / 16.0;
    if dev < 8.0 {
        return false;
    }
    let cls: Vec<bool> = v.iter().map(|&x| x > mean).collect();
    let changes = (0..16).filter(|&k| cls[k] != cls[(k + 1) % 16]).count();
    let opposite = (0..8).filter(|&k| cls[k] == cls[k + 8]).count();
    changes == 4 && opposite >= 6
}

/// Saddle candidates: local maxima of Ixy² − Ixx·Iyy on the smoothed image that pass the
/// X-junction test.
fn saddle_candidates(
    b: &[f32],
    w: usize,
    h: usize,
    nms: usize,
    rho: f64,
) -> Vec<(usize, usize, f32)> {
    let mut r = vec![0f32; w * h];
    let mut maxr = 0f32;
    for y in 1..h - 1 {
        for x in 1..w - 1 {
            let i = y * w + x;
            let ixx = b[i + 1] - 2.0 * b[i] + b[i - 1];
            let iyy = b[i + w] - 2.0 * b[i] + b[i - w];
            let ixy = 0.25 * (b[i + w + 1] - b[i + w - 1] - b[i - w + 1] + b[i - w - 1]);
            let v = ixy * ixy - ixx * iyy;
            if v > 0.0 {
                r[i] = v;
                maxr = maxr.max(v);
            }
        }
    }
    let thr = 0.01 * maxr;
    let mut out = Vec::new();
    for y in nms..h.saturating_sub(nms) {
        for x in nms..w.saturating_sub(nms) {
            let v = r[y * w + x];
            if v <= thr {
                continue;
            }
            let mut is_max = true;
            'win: for yy in y - nms..=y + nms {
                for xx in x - nms..=x + nms {
                    let u = r[yy * w + xx];
                    if u > v || (u == v && (yy, xx) < (y, x)) {
                        is_max = false;
                        break 'win;
                    }
                }
            }
            if is_max && is_x_junction(b, w, h, x, y, rho) {
                out.push((x, y, v));
            }
        }
    }
    out.sort_by(|a, b| b.2.total_cmp(&a.2));
    out.truncate(4000);
    out
}

/// OpenCV-style `cornerSubPix`: the point q minimising Σ m·(∇I(p)·(q − p))² over a
/// (2·win+1)² window with Gaussian weights m = exp(−(dx/win)² − (dy/win)²); gradients by
/// central differences of the bilinearly resampled window. Returns `None` if it leaves the
/// window.
/// `img` may hold any sample type ([`GrayImage<P>`]: `u8`, `u16`, `f32`), read on the 8-bit
/// scale, so an 8-bit image is never widened.
/// [`corner_subpix_with_sigma`] also gives the standard error of q.
#[must_use]
pub fn corner_subpix<P: Pixel>(
    img: &GrayImage<P>,
    start: (f64, f64),
    win: usize,
    eps_px: f64,
    max_iter: usize,
) -> Option<(f64, f64)> {
    corner_subpix_with_sigma(img, start, win, eps_px, max_iter).map(|c| (c.x, c.y))
}

/// A refined chessboard corner: position and standard error (sigma2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChessboardCorner {
    /// Corner position, px, OpenCV convention (centre of the top-left pixel at (0, 0)).
    pub x: f64,
    /// See `x`.
    pub y: f64,
    /// Standard error of `x` and of `y` (per coordinate), px: see [`corner_subpix_with_sigma`].
    pub sigma_px: f64,
    /// Whether the subpixel refinement succeeded (else the corner is the integer saddle
    /// point of the smoothed image and `sigma_px` is [`UNREFINED_CORNER_SIGMA_PX`]).
    pub refined: bool,
}

/// Model floor of the refined corner, px per coordinate: the bias of the gradient-orthogonality
/// criterion on noise-free corners that the noise propagation cannot show (pixel integration
/// and the grid phase of the bilinear resampling, blur against the window, lens curvature
/// across the window). Measured on noise-free supersampled 16-bit renderings (blur 0.5–1.5 px,
/// viewing angles 0–60°, `tests/sigma2.rs` with seeds 1–3): RMS corner error 0.0205 px per
/// axis (BENCHMARKS.md "σ honesty, chessboards and dot sizes (sigma2)").
pub const CORNER_MODEL_FLOOR_PX: f64 = 0.02;

/// σ of a corner whose subpixel refinement failed, px per coordinate: the saddle point is
/// found on the pixel grid of the smoothed image, so its error is at least the rounding
/// error (1/√12 px), taken as 0.5 px.
pub const UNREFINED_CORNER_SIGMA_PX: f64 = 0.5;

/// [`corner_subpix`] with the standard error of the result (sigma2).
///
/// The corner q solves F(q) = Σ m·gᵢ·(gᵢ·oᵢ) = 0 (oᵢ the integer offsets of the window's
/// samples from q, gᵢ their gradients). Its covariance is the first-order propagation of the
/// image noise through that equation: dq = A⁻¹·(∂F/∂I)·dI with A = Σ m·gᵢ·gᵢᵀ, where ∂F/∂I is
/// taken exactly through the central differences and the bilinear resampling, so the
/// correlation they give neighbouring samples is accounted for, and the pixel noise σₙ
/// is estimated from the window itself: an X-junction is point-symmetric about its corner, so
/// I(q + o) − I(q − o) (disjoint pixels for every o ≠ 0) is noise alone, of variance
/// 2·σₙ²·Σw² (w the bilinear weights); σₙ² = median of the squared differences / 0.455 (the
/// median of χ²₁), robust against the few asymmetric samples (a neighbouring board edge, a
/// speck). σ per coordinate = √(trace(cov)/2), with [`CORNER_MODEL_FLOOR_PX`] added in
/// quadrature. The noise is assumed independent between pixels (true of sensor noise; on
/// JPEG or demosaiced images it is correlated and σ is then optimistic).
///
/// Returns `None` if the refinement leaves the window or the window leaves the image.
#[must_use]
pub fn corner_subpix_with_sigma<P: Pixel>(
    img: &GrayImage<P>,
    start: (f64, f64),
    win: usize,
    eps_px: f64,
    max_iter: usize,
) -> Option<ChessboardCorner> {
    let win_i = win as isize;
    let n = 2 * win + 1;
    let wf = win as f64;
    let mut mask = vec![0f64; n * n];
    for i in 0..n {
        let y = (i as f64 - wf) / wf;
        for j in 0..n {
            let x = (j as f64 - wf) / wf;
            mask[i * n + j] = (-(x * x) - y * y).exp();
        }
    }
    let m = n + 2;
    let mut sub = vec![0f64; m * m];
    let mut q = start;
    // The normal matrix of the last iteration and where its window was sampled.
    let (mut a, mut b, mut c) = (0.0, 0.0, 0.0);
    let mut sampled_at = q;
    for _ in 0..max_iter {
        sampled_at = q;
        for i in 0..m {
            for j in 0..m {
                let x = q.0 + (j as isize - win_i - 1) as f64;
                let y = q.1 + (i as isize - win_i - 1) as f64;
                sub[i * m + j] = f64::from(img.sample(x, y)?);
            }
        }
        let (mut bb1, mut bb2) = (0.0, 0.0);
        (a, b, c) = (0.0, 0.0, 0.0);
        for i in 0..n {
            let py = i as f64 - wf;
            for j in 0..n {
                let px = j as f64 - wf;
                let k = (i + 1) * m + (j + 1);
                let gx = sub[k + 1] - sub[k - 1];
                let gy = sub[k + m] - sub[k - m];
                let mm = mask[i * n + j];
                let (gxx, gxy, gyy) = (gx * gx * mm, gx * gy * mm, gy * gy * mm);
                a += gxx;
                b += gxy;
                c += gyy;
                bb1 += gxx * px + gxy * py;
                bb2 += gxy * px + gyy * py;
            }
        }
        let det = a * c - b * b;
        if det.abs() < 1e-12 {
            return None;
        }
        let dx = (c * bb1 - b * bb2) / det;
        let dy = (-b * bb1 + a * bb2) / det;
        q = (q.0 + dx, q.1 + dy);
        if (q.0 - start.0).abs() > wf || (q.1 - start.1).abs() > wf {
            return None;
        }
        if dx * dx + dy * dy <= eps_px * eps_px {
            break;
        }
    }
    let sigma_px = corner_sigma_px(&sub, &mask, win, sampled_at, (a, b, c))?;
    Some(ChessboardCorner {
        x: q.0,
        y: q.1,
        sigma_px,
        refined: true,
    })
}

/// The standard error of the corner of [`corner_subpix_with_sigma`] from its last window
/// `sub` ((2·win+3)² bilinear samples at `at` + integer offsets), the `mask` and the normal
/// matrix (a, b, c) = Σ m·(gx², gx·gy, gy²).
fn corner_sigma_px(
    sub: &[f64],
    mask: &[f64],
    win: usize,
    at: (f64, f64),
    (a, b, c): (f64, f64, f64),
) -> Option<f64> {
    let n = 2 * win + 1;
    let m = n + 2;
    let wf = win as f64;
    // ∂F/∂sub: F = Σ mask·g·(g·o); dF = Σ mask·[(g·o)·I + g·oᵀ]·dg, dg = central differences.
    let mut dfd = vec![[0f64; 2]; m * m];
    for i in 0..n {
        let oy = i as f64 - wf;
        for j in 0..n {
            let ox = j as f64 - wf;
            let k = (i + 1) * m + (j + 1);
            let gx = sub[k + 1] - sub[k - 1];
            let gy = sub[k + m] - sub[k - m];
            let mm = mask[i * n + j];
            let go = gx * ox + gy * oy;
            // Columns of the 2 × 2 matrix: ∂F/∂gx and ∂F/∂gy.
            let col_x = [mm * (go + gx * ox), mm * gy * ox];
            let col_y = [mm * gx * oy, mm * (go + gy * oy)];
            for t in 0..2 {
                dfd[k + 1][t] += col_x[t];
                dfd[k - 1][t] -= col_x[t];
                dfd[k + m][t] += col_y[t];
                dfd[k - m][t] -= col_y[t];
            }
        }
    }
    // Through the bilinear resampling (the same weights for every sample) to the pixels.
    let fx = at.0 - at.0.floor();
    let fy = at.1 - at.1.floor();
    let w = [
        (1.0 - fx) * (1.0 - fy),
        fx * (1.0 - fy),
        (1.0 - fx) * fy,
        fx * fy,
    ];
    let sum_w2: f64 = w.iter().map(|v| v * v).sum();
    let (mut s00, mut s01, mut s11) = (0.0, 0.0, 0.0);
    for r in 0..=m {
        for cc in 0..=m {
            let mut f = [0f64; 2];
            for (dr, dc, wv) in [(0, 0, w[0]), (0, 1, w[1]), (1, 0, w[2]), (1, 1, w[3])] {
                // Pixel (r, cc) enters sample (r − dr, cc − dc) with weight wv.
                if r >= dr && cc >= dc && r - dr < m && cc - dc < m {
                    let d = dfd[(r - dr) * m + (cc - dc)];
                    f[0] += wv * d[0];
                    f[1] += wv * d[1];
                }
            }
            s00 += f[0] * f[0];
            s01 += f[0] * f[1];
            s11 += f[1] * f[1];
        }
    }
    // Pixel noise from the point symmetry of the X-junction.
    let mut d2: Vec<f64> = Vec::with_capacity(m * m / 2);
    let centre = m / 2;
    for i in 0..m {
        for j in 0..m {
            let (di, dj) = (i as isize - centre as isize, j as isize - centre as isize);
            // Each pair once: the half plane (di > 0) or (di = 0, dj > 0).
            if di > 0 || (di == 0 && dj > 0) {
                let (i2, j2) = (
                    (centre as isize - di) as usize,
                    (centre as isize - dj) as usize,
                );
                let d = sub[i * m + j] - sub[i2 * m + j2];
                d2.push(d * d);
            }
        }
    }
    d2.sort_by(f64::total_cmp);
    let med = if d2.is_empty() {
        return None;
    } else if d2.len() % 2 == 1 {
        d2[d2.len() / 2]
    } else {
        0.5 * (d2[d2.len() / 2 - 1] + d2[d2.len() / 2])
    };
    let noise_var = med / 0.4549 / (2.0 * sum_w2);
    // cov = σₙ²·A⁻¹·S·A⁻¹.
    let det = a * c - b * b;
    if !(det.abs() > 1e-12) {
        return None;
    }
    let inv = [[c / det, -b / det], [-b / det, a / det]];
    let s = [[s00, s01], [s01, s11]];
    let mut cov = [[0f64; 2]; 2];
    for (r, row) in cov.iter_mut().enumerate() {
        for (cc, v) in row.iter_mut().enumerate() {
            let mut acc = 0.0;
            for k in 0..2 {
                for l in 0..2 {
                    acc += inv[r][k] * s[k][l] * inv[l][cc];
                }
            }
            *v = noise_var * acc;
        }
    }
    let sigma = (0.5 * (cov[0][0] + cov[1][1])).max(0.0).sqrt();
    sigma
        .is_finite()
        .then(|| sigma.hypot(CORNER_MODEL_FLOOR_PX))
}

/// Grows a lattice from `seed`; returns grid coordinates → candidate index.
fn grow_grid(
    pts: &[(f64, f64)],
    seed: usize,
) -> Option<std::collections::HashMap<(i32, i32), usize>> {
    use std::collections::{HashMap, HashSet, VecDeque};
    let p0 = pts[seed];
    let d2 = |a: (f64, f64), b: (f64, f64)| (a.0 - b.0).powi(2) + (a.1 - b.1).powi(2);
    let mut near: Vec<(f64, usize)> = pts
        .iter()
        .enumerate()
        .filter(|&(i, _)| i != seed)
        .map(|(i, &p)| (d2(p, p0), i))
        .collect();
    near.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (_, n1) = *near.first()?;
    let u = (pts[n1].0 - p0.0, pts[n1].1 - p0.1);
    let lu = (u.0 * u.0 + u.1 * u.1).sqrt();
    let n2 = near.iter().take(8).find(|&&(dd, i)| {
        let v = (pts[i].0 - p0.0, pts[i].1 - p0.1);
        let lv = dd.sqrt();
        let cosang = (u.0 * v.0 + u.1 * v.1) / (lu * lv);
        cosang.abs() < 0.5 && lv < 2.0 * lu
    })?;
    let v = (pts[n2.1].0 - p0.0, pts[n2.1].1 - p0.1);
    let mut grid: HashMap<(i32, i32), usize> = HashMap::new();
    let mut used: HashSet<usize> = HashSet::new();
    grid.insert((0, 0), seed);
    grid.insert((1, 0), n1);
    grid.insert((0, 1), n2.1);
    used.extend([seed, n1, n2.1]);
    let mut queue: VecDeque<(i32, i32)> = VecDeque::from(vec![(0, 0), (1, 0), (0, 1)]);
    while let Some((i, j)) = queue.pop_front() {
        let p = pts[grid[&(i, j)]];
        for (di, dj) in [(1, 0), (-1, 0), (0, 1), (0, -1)] {
            let key = (i + di, j + dj);
            if grid.contains_key(&key) {
                continue;
            }
            // Step: continue the line through the opposite neighbour if known, else use the
            // step of a neighbouring row/column, else the seed step.
            let step = if let Some(&o) = grid.get(&(i - di, j - dj)) {
                (p.0 - pts[o].0, p.1 - pts[o].1)
            } else {
                let side = [(dj, di), (-dj, -di)].iter().find_map(|&(si, sj)| {
                    let a = grid.get(&(i + si, j + sj))?;
                    let b = grid.get(&(i + si + di, j + sj + dj))?;
                    Some((pts[*b].0 - pts[*a].0, pts[*b].1 - pts[*a].1))
                });
                side.unwrap_or(if di != 0 {
                    (u.0 * f64::from(di), u.1 * f64::from(di))
                } else {
                    (v.0 * f64::from(dj), v.1 * f64::from(dj))
                })
            };
            let pred = (p.0 + step.0, p.1 + step.1);
            let r2 = 0.35 * 0.35 * (step.0 * step.0 + step.1 * step.1);
            let mut best: Option<(f64, usize)> = None;
            for (k, &q) in pts.iter().enumerate() {
                let dd = d2(q, pred);
                if dd < r2 && !used.contains(&k) && best.is_none_or(|(bd, _)| dd < bd) {
                    best = Some((dd, k));
                }
            }
            if let Some((_, k)) = best {
                grid.insert(key, k);
                used.insert(k);
                queue.push_back(key);
            }
        }
        if grid.len() > 20000 {
            return None;
        }
    }
    Some(grid)
}

/// The grid restricted to its only fully populated `pw × ph` (or `ph × pw`) window, which
/// drops stray junctions attached beyond the board's edge; `None` if there is no such window or
/// more than one.
fn unique_window(
    grid: std::collections::HashMap<(i32, i32), usize>,
    pw: usize,
    ph: usize,
) -> Option<std::collections::HashMap<(i32, i32), usize>> {
    if grid.len() < pw * ph {
        return None;
    }
    let imin = grid.keys().map(|k| k.0).min()?;
    let imax = grid.keys().map(|k| k.0).max()?;
    let jmin = grid.keys().map(|k| k.1).min()?;
    let jmax = grid.keys().map(|k| k.1).max()?;
    let mut found: Option<(i32, i32, i32, i32)> = None;
    let mut count = 0;
    let dims = if pw == ph {
        vec![(pw as i32, ph as i32)]
    } else {
        vec![(pw as i32, ph as i32), (ph as i32, pw as i32)]
    };
    for (di, dj) in dims {
        for oi in imin..=imax - di + 1 {
            for oj in jmin..=jmax - dj + 1 {
                let full = (oi..oi + di).all(|i| (oj..oj + dj).all(|j| grid.contains_key(&(i, j))));
                if full {
                    count += 1;
                    found = Some((oi, oj, di, dj));
                }
            }
        }
    }
    if count != 1 {
        return None;
    }
    let (oi, oj, di, dj) = found?;
    Some(
        grid.into_iter()
            .filter(|(k, _)| k.0 >= oi && k.0 < oi + di && k.1 >= oj && k.1 < oj + dj)
            .collect(),
    )
}

/// Detects the inner corners of a `pattern_width × pattern_height` chessboard.
///
/// Returns `Ok(None)` if no complete board is found, else the corners in OpenCV's order (see
/// the module documentation), refined to subpixel, px, OpenCV pixel convention.
/// `img` may hold any sample type ([`GrayImage<P>`]: `u8`, `u16`, `f32`), read on the 8-bit
/// scale, so an 8-bit image is never widened (the blurred copies of the search are `f32`).
/// [`detect_chessboard_corners`] also gives every corner's standard error.
///
/// # Errors
/// [`ChessboardError::BadPattern`] for fewer than 2 corners in either direction.
pub fn detect_chessboard<P: Pixel>(
    img: &GrayImage<P>,
    options: &ChessboardOptions,
) -> Result<Option<Vec<(f64, f64)>>, ChessboardError> {
    Ok(detect_chessboard_corners(img, options)?
        .map(|cs| cs.into_iter().map(|c| (c.x, c.y)).collect()))
}

/// [`detect_chessboard`] with every corner's standard error ([`corner_subpix_with_sigma`];
/// a corner whose refinement failed keeps its saddle point with
/// [`UNREFINED_CORNER_SIGMA_PX`]). Same order, pixel convention and errors.
///
/// # Errors
/// [`ChessboardError::BadPattern`] for fewer than 2 corners in either direction.
pub fn detect_chessboard_corners<P: Pixel>(
    img: &GrayImage<P>,
    options: &ChessboardOptions,
) -> Result<Option<Vec<ChessboardCorner>>, ChessboardError> {
    let (pw, ph) = (options.pattern_width, options.pattern_height);
    if pw < 2 || ph < 2 {
        return Err(ChessboardError::BadPattern {
            width: pw,
            height: ph,
        });
    }
    let (w, h) = (img.width(), img.height());
    if w < 16 || h < 16 {
        return Ok(None);
    }
    for sigma in [1.5, 2.0, 3.0, 4.5, 6.0] {
        let b = gaussian_blur(img, sigma);
        let cands = saddle_candidates(
            &b,
            w,
            h,
            (3.0 * sigma).ceil() as usize + 2,
            (2.0 * sigma + 1.5).max(3.0),
        );
        if cands.len() < pw * ph {
            continue;
        }
        let pts: Vec<(f64, f64)> = cands.iter().map(|c| (c.0 as f64, c.1 as f64)).collect();
        let blurred = GrayImageF32::new(w, h, b).ok();
        for seed in 0..cands.len().min(60) {
            let Some(grid) = grow_grid(&pts, seed) else {
                continue;
            };
            let Some(grid) = unique_window(grid, pw, ph) else {
                continue;
            };
            let imin = grid.keys().map(|k| k.0).min().unwrap_or(0);
            let jmin = grid.keys().map(|k| k.1).min().unwrap_or(0);
            let ni = (grid.keys().map(|k| k.0).max().unwrap_or(0) - imin + 1) as usize;
            let nj = (grid.keys().map(|k| k.1).max().unwrap_or(0) - jmin + 1) as usize;
            // Arrange as rows of `pw` corners.
            let at = |c: usize, r: usize| -> Option<(f64, f64)> {
                let key = if ni == pw && nj == ph {
                    (imin + c as i32, jmin + r as i32)
                } else {
                    (imin + r as i32, jmin + c as i32)
                };
                grid.get(&key).map(|&k| pts[k])
            };
            if !((ni == pw && nj == ph) || (ni == ph && nj == pw)) {
                continue;
            }
            let raw: Option<Vec<(f64, f64)>> = (0..ph)
                .flat_map(|r| (0..pw).map(move |c| (c, r)))
                .map(|(c, r)| at(c, r))
                .collect();
            let Some(raw) = raw else {
                continue;
            };
            if !squares_alternate(&raw, pw, ph, blurred.as_ref()) {
                continue;
            }
            let Some(ordered) = order_like_opencv(&raw, pw, ph, blurred.as_ref()) else {
                continue;
            };
            let mut out = Vec::with_capacity(ordered.len());
            for p in ordered {
                let q = corner_subpix_with_sigma(
                    img,
                    p,
                    options.subpix_half_window,
                    options.subpix_eps_px,
                    options.subpix_max_iter,
                )
                .unwrap_or(ChessboardCorner {
                    x: p.0,
                    y: p.1,
                    sigma_px: UNREFINED_CORNER_SIGMA_PX,
                    refined: false,
                });
                out.push(q);
            }
            return Ok(Some(out));
        }
    }
    Ok(None)
}

/// The squares between the corners must alternate dark and light like a chessboard: the two
/// colour classes differ by ≥ 20 grey levels and every square lies clearly on its side.
fn squares_alternate(raw: &[(f64, f64)], pw: usize, ph: usize, img: Option<&GrayImageF32>) -> bool {
    let Some(img) = img else {
        return false;
    };
    let mut vals = Vec::with_capacity((pw - 1) * (ph - 1));
    for r in 0..ph - 1 {
        for c in 0..pw - 1 {
            let p = [
                raw[r * pw + c],
                raw[r * pw + c + 1],
                raw[(r + 1) * pw + c],
                raw[(r + 1) * pw + c + 1],
            ];
            let x = p.iter().map(|q| q.0).sum::<f64>() / 4.0;
            let y = p.iter().map(|q| q.1).sum::<f64>() / 4.0;
            let Some(v) = img.sample(x, y) else {
                return false;
            };
            vals.push(((r + c) % 2, f64::from(v)));
        }
    }
    let mean = |k: usize| {
        let (s, n) = vals
            .iter()
            .filter(|v| v.0 == k)
            .fold((0.0, 0usize), |(s, n), v| (s + v.1, n + 1));
        s / n.max(1) as f64
    };
    let (m0, m1) = (mean(0), mean(1));
    let d = (m0 - m1).abs();
    if d < 20.0 {
        return false;
    }
    let mid = 0.5 * (m0 + m1);
    vals.iter().all(|&(k, v)| {
        let m = if k == 0 { m0 } else { m1 };
        (v - mid) * (m - mid) > 0.0 && (v - mid).abs() >= 0.25 * d
    })
}

/// Chooses among the four row-major orderings with `pw` corners per row (flips of rows and
/// columns; transposition is fixed by `pw`) the one OpenCV returns.
fn order_like_opencv(
    raw: &[(f64, f64)],
    pw: usize,
    ph: usize,
    blurred: Option<&GrayImageF32>,
) -> Option<Vec<(f64, f64)>> {
    let img = blurred?;
    let mut best: Option<(i32, Vec<(f64, f64)>)> = None;
    for (fc, fr) in [(false, false), (true, false), (false, true), (true, true)] {
        let g: Vec<(f64, f64)> = (0..ph)
            .flat_map(|r| (0..pw).map(move |c| (r, c)))
            .map(|(r, c)| {
                let rr = if fr { ph - 1 - r } else { r };
                let cc = if fc { pw - 1 - c } else { c };
                raw[rr * pw + cc]
            })
            .collect();
        let c0 = g[0];
        let u = (g[1].0 - c0.0, g[1].1 - c0.1);
        let v = (g[pw].0 - c0.0, g[pw].1 - c0.1);
        if u.0 * v.1 - u.1 * v.0 <= 0.0 {
            continue;
        }
        // Diagonal square of corner 0 against its row neighbour square.
        let s0 = img.sample(c0.0 + 0.5 * (u.0 + v.0), c0.1 + 0.5 * (u.1 + v.1))?;
        let c1 = g[1];
        let u1 = (g[2 % pw].0 - c1.0, g[2 % pw].1 - c1.1);
        let v1 = (g[pw + 1].0 - c1.0, g[pw + 1].1 - c1.1);
        let s1 = img.sample(c1.0 + 0.5 * (u1.0 + v1.0), c1.1 + 0.5 * (u1.1 + v1.1))?;
        let mut score = if s0 < s1 { 2 } else { 0 };
        // Tie-break: first row above the last one.
        if g[(ph - 1) * pw].1 >= c0.1 {
            score += 1;
        }
        if best.as_ref().is_none_or(|(bs, _)| score > *bs) {
            best = Some((score, g));
        }
    }
    best.map(|b| b.1)
}

/// The corners of [`detect_chessboard`] as [`Detection`](super::Detection)s for the detection
/// output contract: `kind: chessboard`, `id` = row-major corner index (OpenCV's order),
/// `sigma_px`, `radius_px` and `confidence` left at 0, 0 and 1 (positions only: no σ).
/// [`chessboard_corner_detections`] gives the corners of [`detect_chessboard_corners`] with
/// their σ; a `sigma_px` of 0 means "no estimate" to the calibration
/// (`calib::workflow::input_from_chessboard_detections` then uses 1 px).
#[must_use]
pub fn chessboard_detections(corners: &[(f64, f64)]) -> Vec<super::Detection> {
    let cs: Vec<ChessboardCorner> = corners
        .iter()
        .map(|&(x, y)| ChessboardCorner {
            x,
            y,
            sigma_px: 0.0,
            refined: true,
        })
        .collect();
    let mut d = chessboard_corner_detections(&cs);
    for t in &mut d {
        t.confidence = 1.0;
    }
    d
}

/// Reference σ of [`chessboard_corner_detections`]' confidence, px: a corner of this σ has
/// confidence ½.
pub const CORNER_CONFIDENCE_SIGMA_PX: f64 = 0.1;

/// The corners of [`detect_chessboard_corners`] as [`Detection`](super::Detection)s:
/// `kind: chessboard`, `id` = row-major corner index (OpenCV's order), `sigma_px` the corner's
/// standard error (px per coordinate), `radius_px` 0, `confidence` =
/// 1 / (1 + (σ / [`CORNER_CONFIDENCE_SIGMA_PX`])²) for a refined corner (≈ 1 for a sharp,
/// low-noise corner, ½ at σ = 0.1 px) and 0 for one whose subpixel refinement failed.
#[must_use]
pub fn chessboard_corner_detections(corners: &[ChessboardCorner]) -> Vec<super::Detection> {
    corners
        .iter()
        .enumerate()
        .map(|(i, c)| super::Detection {
            id: Some(i as u32),
            family: None,
            kind: super::DetectionKind::Chessboard,
            x: c.x,
            y: c.y,
            sigma_px: c.sigma_px,
            radius_px: 0.0,
            confidence: if c.refined {
                1.0 / (1.0 + (c.sigma_px / CORNER_CONFIDENCE_SIGMA_PX).powi(2))
            } else {
                0.0
            },
            polarity: None,
            ellipse: None,
            code: None,
        })
        .collect()
}
