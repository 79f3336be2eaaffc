//! Candidate blobs: a local min/max threshold on tiles, then connected components of the dark
//! and of the bright pixels, in one linear pass over run-length encoded rows.
//!
//! The threshold follows AprilTag's idea: the image is cut into `tile × tile` tiles, the
//! minimum and maximum of each tile are dilated over the neighbouring tiles, and a pixel is
//! *dark* below the mid-value, *bright* above it, and *unknown* where the local contrast is
//! below `min_contrast` (flat regions, such as the interior of a large dot, stay unknown;
//! components are then annuli, whose centroid and extent are still good starting values).
//! Rows are classified in parallel (rayon); labelling is union-find over runs, so memory is
//! proportional to the number of runs, not of pixels.

use super::image::GrayImageF32;
use rayon::prelude::*;

/// A connected component of dark (`dark = true`) or bright pixels, with its moments.
#[derive(Debug, Clone)]
pub(crate) struct Blob {
    /// Dark component (candidate of a black dot on white) or bright one.
    pub dark: bool,
    /// Number of pixels.
    pub area: u32,
    /// Centroid (OpenCV pixel convention).
    pub cx: f64,
    /// Centroid.
    pub cy: f64,
    /// Central second moments per pixel.
    pub sxx: f64,
    /// Central second moments per pixel.
    pub sxy: f64,
    /// Central second moments per pixel.
    pub syy: f64,
    /// Bounding box, inclusive.
    pub x0: u32,
    /// Bounding box, inclusive.
    pub y0: u32,
    /// Bounding box, inclusive.
    pub x1: u32,
    /// Bounding box, inclusive.
    pub y1: u32,
}

#[derive(Clone, Copy)]
struct Run {
    row: u32,
    start: u32,
    end: u32, // exclusive
    dark: bool,
}

#[derive(Clone, Copy, Default)]
struct Acc {
    n: f64,
    sx: f64,
    sy: f64,
    sxx: f64,
    sxy: f64,
    syy: f64,
    x0: u32,
    y0: u32,
    x1: u32,
    y1: u32,
}

fn find(parent: &mut [u32], mut i: u32) -> u32 {
    while parent[i as usize] != i {
        let p = parent[i as usize];
        parent[i as usize] = parent[p as usize];
        i = p;
    }
    i
}

fn union(parent: &mut [u32], a: u32, b: u32) {
    let ra = find(parent, a);
    let rb = find(parent, b);
    if ra != rb {
        let (lo, hi) = if ra < rb { (ra, rb) } else { (rb, ra) };
        parent[hi as usize] = lo;
    }
}

/// Per-tile (min, max) dilated over `k` tiles in each direction.
fn tile_thresholds(img: &GrayImageF32, tile: usize, k: usize) -> (Vec<f32>, Vec<f32>, usize) {
    let w = img.width();
    let h = img.height();
    let tw = w.div_ceil(tile);
    let th = h.div_ceil(tile);
    let data = img.data();
    let mut mins = vec![0f32; tw * th];
    let mut maxs = vec![0f32; tw * th];
    mins.par_chunks_mut(tw)
        .zip(maxs.par_chunks_mut(tw))
        .enumerate()
        .for_each(|(ty, (mn, mx))| {
            mn.fill(f32::INFINITY);
            mx.fill(f32::NEG_INFINITY);
            for y in ty * tile..((ty + 1) * tile).min(h) {
                let row = &data[y * w..(y + 1) * w];
                for (tx, chunk) in row.chunks(tile).enumerate() {
                    let (mut a, mut b) = (mn[tx], mx[tx]);
                    for &v in chunk {
                        a = a.min(v);
                        b = b.max(v);
                    }
                    mn[tx] = a;
                    mx[tx] = b;
                }
            }
        });
    // Separable dilation (min of mins, max of maxs) over (2k+1) tiles.
    let dilate = |src: &[f32], is_min: bool| -> Vec<f32> {
        let mut tmp = vec![0f32; tw * th];
        for ty in 0..th {
            for tx in 0..tw {
                let lo = tx.saturating_sub(k);
                let hi = (tx + k).min(tw - 1);
                let s = &src[ty * tw + lo..=ty * tw + hi];
                tmp[ty * tw + tx] = if is_min {
                    s.iter().copied().fold(f32::INFINITY, f32::min)
                } else {
                    s.iter().copied().fold(f32::NEG_INFINITY, f32::max)
                };
            }
        }
        let mut out = vec![0f32; tw * th];
        for ty in 0..th {
            let lo = ty.saturating_sub(k);
            let hi = (ty + k).min(th - 1);
            for tx in 0..tw {
                let mut v = if is_min {
                    f32::INFINITY
                } else {
                    f32::NEG_INFINITY
                };
                for yy in lo..=hi {
                    let t = tmp[yy * tw + tx];
                    v = if is_min { v.min(t) } else { v.max(t) };
                }
                out[ty * tw + tx] = v;
            }
        }
        out
    };
    (dilate(&mins, true), dilate(&maxs, false), tw)
}

/// Finds dark and bright connected components (4-connected) whose bounding box is between
/// `min_extent` and `max_extent` pixels and whose area is at least `min_area`.
pub(crate) fn find_blobs(
    img: &GrayImageF32,
    tile: usize,
    k: usize,
    min_contrast: f32,
    min_area: u32,
    min_extent: u32,
    max_extent: u32,
) -> Vec<Blob> {
    let w = img.width();
    let h = img.height();
    let tile = tile.max(2);
    let (mins, maxs, tw) = tile_thresholds(img, tile, k);
    let data = img.data();
    // Classify and run-length encode each row in parallel.
    let rows: Vec<Vec<Run>> = (0..h)
        .into_par_iter()
        .map(|y| {
            let ty = y / tile;
            let row = &data[y * w..(y + 1) * w];
            let mut runs = Vec::new();
            let mut cur: Option<(u32, bool)> = None;
            for (x, &v) in row.iter().enumerate() {
                let t = ty * tw + x / tile;
                let (lo, hi) = (mins[t], maxs[t]);
                let class = if hi - lo < min_contrast {
                    None
                } else {
                    Some(v < 0.5 * (lo + hi))
                };
                match (cur, class) {
                    (Some((s, d)), Some(c)) if d == c => {
                        let _ = s;
                    }
                    (Some((s, d)), _) => {
                        runs.push(Run {
                            row: y as u32,
                            start: s,
                            end: x as u32,
                            dark: d,
                        });
                        cur = class.map(|c| (x as u32, c));
                    }
                    (None, Some(c)) => cur = Some((x as u32, c)),
                    (None, None) => {}
                }
            }
            if let Some((s, d)) = cur {
                runs.push(Run {
                    row: y as u32,
                    start: s,
                    end: w as u32,
                    dark: d,
                });
            }
            runs
        })
        .collect();
    let mut offsets = Vec::with_capacity(h + 1);
    let mut total = 0usize;
    for r in &rows {
        offsets.push(total);
        total += r.len();
    }
    offsets.push(total);
    let runs: Vec<Run> = rows.into_iter().flatten().collect();
    let mut parent: Vec<u32> = (0..runs.len() as u32).collect();
    for y in 1..h {
        let (a0, a1) = (offsets[y - 1], offsets[y]);
        let (b0, b1) = (offsets[y], offsets[y + 1]);
        let (mut i, mut j) = (a0, b0);
        while i < a1 && j < b1 {
            let ra = runs[i];
            let rb = runs[j];
            if ra.start < rb.end && rb.start < ra.end && ra.dark == rb.dark {
                union(&mut parent, i as u32, j as u32);
            }
            if ra.end < rb.end {
                i += 1;
            } else {
                j += 1;
            }
        }
    }
    // Accumulate moments per root.
    let mut acc: Vec<Acc> = vec![Acc::default(); runs.len()];
    let mut root_of = vec![0u32; runs.len()];
    for i in 0..runs.len() {
        let r = find(&mut parent, i as u32);
        root_of[i] = r;
        let run = runs[i];
        let n = f64::from(run.end - run.start);
        let y = f64::from(run.row);
        let a = f64::from(run.start);
        let b = f64::from(run.end - 1);
        let sx = n * (a + b) * 0.5;
        // Σ x² over a..=b
        let sq = |m: f64| m * (m + 1.0) * (2.0 * m + 1.0) / 6.0;
        let sxx = sq(b) - if a > 0.0 { sq(a - 1.0) } else { 0.0 };
        let e = &mut acc[r as usize];
        if e.n == 0.0 {
            e.x0 = run.start;
            e.x1 = run.end - 1;
            e.y0 = run.row;
            e.y1 = run.row;
        } else {
            e.x0 = e.x0.min(run.start);
            e.x1 = e.x1.max(run.end - 1);
            e.y0 = e.y0.min(run.row);
            e.y1 = e.y1.max(run.row);
        }
        e.n += n;
        e.sx += sx;
        e.sy += n * y;
        e.sxx += sxx;
        e.sxy += sx * y;
        e.syy += n * y * y;
    }
    let mut out = Vec::new();
    for i in 0..runs.len() {
        if root_of[i] != i as u32 {
            continue;
        }
        let e = acc[i];
        let wx = e.x1 - e.x0 + 1;
        let wy = e.y1 - e.y0 + 1;
        if e.n < f64::from(min_area)
            || wx.max(wy) > max_extent
            || wx.min(wy) < min_extent
            || e.x0 == 0
            || e.y0 == 0
            || e.x1 as usize + 1 >= w
            || e.y1 as usize + 1 >= h
        {
            continue;
        }
        let cx = e.sx / e.n;
        let cy = e.sy / e.n;
        out.push(Blob {
            dark: runs[i].dark,
            area: e.n as u32,
            cx,
            cy,
            sxx: e.sxx / e.n - cx * cx,
            sxy: e.sxy / e.n - cx * cy,
            syy: e.syy / e.n - cy * cy,
            x0: e.x0,
            y0: e.y0,
            x1: e.x1,
            y1: e.y1,
        });
    }
    out
}
