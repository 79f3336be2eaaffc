//! Candidate blobs: a local min/max threshold on tiles, then connected components of the dark
//! and of the bright pixels, from run-length encoded rows, in horizontal bands in parallel.
//!
//! The threshold follows AprilTag's idea: the image is cut into `tile × tile` tiles, the
//! minimum and maximum of each tile are dilated over the neighbouring tiles, and a pixel is
//! *dark* below the mid-value, *bright* above it, and *unknown* where the local contrast is
//! below `min_contrast` (flat regions, such as the interior of a large dot, stay unknown;
//! components are then annuli, whose centroid and extent are still good starting values).
//!
//! ## Memory
//! Nothing of image size is allocated here: the threshold lives on the coarse tile grid
//! (two `f32` per 8 × 8 tile, 1/16 of the 8-bit image), and labelling is union-find over runs
//! rather than a label per pixel. The image is cut into horizontal bands of [`BAND_ROWS`]
//! rows, each extended by one row above and `max_extent + 1` rows below; bands are labelled
//! independently in parallel (rayon) with band-local buffers (one row of classes, the runs,
//! their parents and moment accumulators) that are freed when the band is done. A band keeps
//! only the components whose top row lies in its own rows and that touch neither extended
//! edge: a component no taller than `max_extent` that starts in the band lies entirely inside
//! the extended band, so it is found whole, exactly once, as by a labelling of the whole
//! image; a component touching an extended edge either starts in another band (one reaching
//! above the band's first row crosses the row above it) or is taller than `max_extent` and
//! would be dropped anyway. Peak memory is therefore a few bands' runs
//! (a small fraction of the image), independent of the image height.

use super::image::{GrayImage, Pixel};
use rayon::prelude::*;

/// Rows of image owned by one labelling band (plus one row above and the overlap below).
pub(crate) const BAND_ROWS: usize = 1024;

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

/// One run of equal class in a row: columns `start..end`, the class in the top bit of `end`.
#[derive(Clone, Copy)]
struct Run {
    start: u32,
    end_dark: u32,
}

const DARK_BIT: u32 = 1 << 31;

impl Run {
    #[inline]
    fn end(self) -> u32 {
        self.end_dark & !DARK_BIT
    }
    #[inline]
    fn dark(self) -> bool {
        self.end_dark & DARK_BIT != 0
    }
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
fn tile_thresholds<P: Pixel>(
    img: &GrayImage<P>,
    tile: usize,
    k: usize,
) -> (Vec<f32>, Vec<f32>, usize) {
    let w = img.width();
    let h = img.height();
    let tw = w.div_ceil(tile);
    let th = h.div_ceil(tile);
    let mut mins = vec![0f32; tw * th];
    let mut maxs = vec![0f32; tw * th];
    mins.par_chunks_mut(tw)
        .zip(maxs.par_chunks_mut(tw))
        .enumerate()
        .for_each(|(ty, (mn, mx))| {
            mn.fill(f32::INFINITY);
            mx.fill(f32::NEG_INFINITY);
            for y in ty * tile..((ty + 1) * tile).min(h) {
                for (tx, chunk) in img.row(y).chunks(tile).enumerate() {
                    let (a, b) = P::min_max(chunk);
                    mn[tx] = mn[tx].min(a);
                    mx[tx] = mx[tx].max(b);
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

/// The end (exclusive) of the run of value `c` that starts at `s` in `class`: compares eight
/// bytes at a time (the first byte that differs is the lowest non-zero byte of the XOR).
#[inline]
fn run_end(class: &[u8], s: usize, c: u8) -> usize {
    let w = class.len();
    let pattern = u64::from_le_bytes([c; 8]);
    let mut x = s + 1;
    while x + 8 <= w {
        let mut b = [0u8; 8];
        b.copy_from_slice(&class[x..x + 8]);
        let diff = u64::from_le_bytes(b) ^ pattern;
        if diff != 0 {
            return x + (diff.trailing_zeros() / 8) as usize;
        }
        x += 8;
    }
    while x < w && class[x] == c {
        x += 1;
    }
    x
}

/// Classifies one row and appends its runs: per tile, the mid-value and whether the local
/// contrast reaches `min_contrast`; classes 0 = unknown, 1 = bright, 2 = dark.
#[allow(clippy::too_many_arguments)]
fn row_runs<P: Pixel>(
    row: &[P],
    tile_row_lo: &[f32],
    tile_row_hi: &[f32],
    tile: usize,
    min_contrast: f32,
    class: &mut Vec<u8>,
    runs: &mut Vec<Run>,
) {
    class.resize(row.len(), 0);
    for ((tx, chunk), cls) in row.chunks(tile).enumerate().zip(class.chunks_mut(tile)) {
        let (lo, hi) = (tile_row_lo[tx], tile_row_hi[tx]);
        if hi - lo < min_contrast {
            cls.fill(0);
        } else {
            let mid = 0.5 * (lo + hi);
            for (c, &v) in cls.iter_mut().zip(chunk) {
                *c = 1 + u8::from(v.to_f32() < mid);
            }
        }
    }
    let w = class.len();
    let mut x = 0usize;
    while x < w {
        let c = class[x];
        let s = x;
        x = run_end(class, x, c);
        if c != 0 {
            runs.push(Run {
                start: s as u32,
                end_dark: x as u32 | if c == 2 { DARK_BIT } else { 0 },
            });
        }
    }
}

/// Finds dark and bright connected components (4-connected) whose bounding box is between
/// `min_extent` and `max_extent` pixels and whose area is at least `min_area`, and that do not
/// touch the image border. Bands of rows in parallel (see the module documentation); the
/// result is sorted by (top row, left column) so that it does not depend on the band layout.
pub(crate) fn find_blobs<P: Pixel>(
    img: &GrayImage<P>,
    tile: usize,
    k: usize,
    min_contrast: f32,
    min_area: u32,
    min_extent: u32,
    max_extent: u32,
) -> Vec<Blob> {
    find_blobs_banded(
        img,
        tile,
        k,
        min_contrast,
        min_area,
        min_extent,
        max_extent,
        BAND_ROWS,
    )
}

/// [`find_blobs`] with bands of `band_rows` rows (the result does not depend on it).
#[allow(clippy::too_many_arguments)]
fn find_blobs_banded<P: Pixel>(
    img: &GrayImage<P>,
    tile: usize,
    k: usize,
    min_contrast: f32,
    min_area: u32,
    min_extent: u32,
    max_extent: u32,
    band_rows: usize,
) -> Vec<Blob> {
    let h = img.height();
    let tile = tile.max(2);
    let band_rows = band_rows.max(1);
    let (mins, maxs, tw) = tile_thresholds(img, tile, k);
    let overlap = max_extent as usize + 1;
    let bands = h.div_ceil(band_rows);
    let mut out: Vec<Blob> = (0..bands)
        .into_par_iter()
        .flat_map_iter(|b| {
            let core = (b * band_rows, ((b + 1) * band_rows).min(h));
            // One row above the core suffices: a component reaching above the core passes
            // through that row, touches the cut edge and is not this band's; only below must
            // a component starting in the core be found whole.
            let ext = (core.0.saturating_sub(1), (core.1 + overlap).min(h));
            label_band(
                img,
                (&mins, &maxs, tw, tile),
                min_contrast,
                core,
                ext,
                (min_area, min_extent, max_extent),
            )
        })
        .collect();
    out.sort_by_key(|b| (b.y0, b.x0, b.dark));
    out
}

/// Labels rows `ext.0..ext.1` and returns the components owned by the band (top row in
/// `core.0..core.1`, not touching a cut extended edge) that pass the size filters.
fn label_band<P: Pixel>(
    img: &GrayImage<P>,
    (mins, maxs, tw, tile): (&[f32], &[f32], usize, usize),
    min_contrast: f32,
    core: (usize, usize),
    ext: (usize, usize),
    (min_area, min_extent, max_extent): (u32, u32, u32),
) -> Vec<Blob> {
    let w = img.width();
    let h = img.height();
    let mut class = Vec::with_capacity(w);
    let mut runs: Vec<Run> = Vec::new();
    // offsets[r] = first run of row ext.0 + r.
    let mut offsets: Vec<u32> = Vec::with_capacity(ext.1 - ext.0 + 1);
    for y in ext.0..ext.1 {
        offsets.push(runs.len() as u32);
        let t = (y / tile) * tw;
        row_runs(
            img.row(y),
            &mins[t..t + tw],
            &maxs[t..t + tw],
            tile,
            min_contrast,
            &mut class,
            &mut runs,
        );
    }
    offsets.push(runs.len() as u32);
    let mut parent: Vec<u32> = (0..runs.len() as u32).collect();
    for r in 1..ext.1 - ext.0 {
        let (a0, a1) = (offsets[r - 1] as usize, offsets[r] as usize);
        let (b0, b1) = (offsets[r] as usize, offsets[r + 1] as usize);
        let (mut i, mut j) = (a0, b0);
        while i < a1 && j < b1 {
            let ra = runs[i];
            let rb = runs[j];
            if ra.start < rb.end() && rb.start < ra.end() && ra.dark() == rb.dark() {
                union(&mut parent, i as u32, j as u32);
            }
            if ra.end() < rb.end() {
                i += 1;
            } else {
                j += 1;
            }
        }
    }
    // Component numbers: parents always point to lower indices (the root is the lowest run
    // of its component), so one increasing pass turns `parent` into compact component ids.
    let mut ncomp = 0u32;
    for i in 0..parent.len() {
        let p = parent[i] as usize;
        parent[i] = if p == i {
            ncomp += 1;
            ncomp - 1
        } else {
            parent[p]
        };
    }
    let comp = parent;
    // Areas first, so that moment accumulators (64 bytes) exist only for components large
    // enough to be kept; `slot` then maps a component to its accumulator (u32::MAX: none).
    let mut slot = vec![0u32; ncomp as usize];
    for (i, r) in runs.iter().enumerate() {
        let a = &mut slot[comp[i] as usize];
        *a = a.saturating_add(r.end() - r.start);
    }
    let mut nacc = 0u32;
    for a in &mut slot {
        *a = if *a >= min_area {
            nacc += 1;
            nacc - 1
        } else {
            u32::MAX
        };
    }
    let mut acc: Vec<Acc> = vec![Acc::default(); nacc as usize];
    let mut first_run = vec![0u32; nacc as usize];
    for r in 0..ext.1 - ext.0 {
        let y = (ext.0 + r) as u32;
        let yf = f64::from(y);
        for i in offsets[r] as usize..offsets[r + 1] as usize {
            let k = slot[comp[i] as usize];
            if k == u32::MAX {
                continue;
            }
            let run = runs[i];
            let end = run.end();
            let n = f64::from(end - run.start);
            let a = f64::from(run.start);
            let b = f64::from(end - 1);
            let sx = n * (a + b) * 0.5;
            // Σ x² over a..=b
            let sq = |m: f64| m * (m + 1.0) * (2.0 * m + 1.0) / 6.0;
            let sxx = sq(b) - if a > 0.0 { sq(a - 1.0) } else { 0.0 };
            let e = &mut acc[k as usize];
            if e.n == 0.0 {
                first_run[k as usize] = i as u32;
                e.x0 = run.start;
                e.x1 = end - 1;
                e.y0 = y;
                e.y1 = y;
            } else {
                e.x0 = e.x0.min(run.start);
                e.x1 = e.x1.max(end - 1);
                e.y1 = e.y1.max(y);
            }
            e.n += n;
            e.sx += sx;
            e.sy += n * yf;
            e.sxx += sxx;
            e.sxy += sx * yf;
            e.syy += n * yf * yf;
        }
    }
    let mut out = Vec::new();
    for (k, e) in acc.iter().enumerate() {
        if e.n == 0.0 {
            continue;
        }
        let (y0, y1) = (e.y0 as usize, e.y1 as usize);
        // Ownership: starts in the core rows; a component touching a cut extended edge is
        // incomplete here (and either owned by another band or too tall).
        if y0 < core.0
            || y0 >= core.1
            || (ext.0 > 0 && y0 == ext.0)
            || (ext.1 < h && y1 + 1 == ext.1)
        {
            continue;
        }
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
            dark: runs[first_run[k] as usize].dark(),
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A synthetic image with dots of many sizes (some across band boundaries), long bars
    /// taller than any band overlap, and pseudo-random texture.
    fn scene(w: usize, h: usize) -> GrayImage<u8> {
        let mut data = vec![200u8; w * h];
        let mut state = 12345u64;
        let mut rnd = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 33) as u32
        };
        for v in &mut data {
            *v = 180 + (rnd() % 40) as u8;
        }
        for k in 0..400 {
            let cx = (rnd() as usize % w) as f64;
            let cy = if k % 4 == 0 {
                // On a band boundary.
                (((rnd() as usize % (h / 64)) + 1) * 64) as f64 - 0.5
            } else {
                (rnd() as usize % h) as f64
            };
            let r = 1.5 + f64::from(rnd() % 300) / 10.0;
            let dark = rnd() % 3 != 0;
            for y in (cy - r).max(0.0) as usize..((cy + r + 1.0) as usize).min(h) {
                for x in (cx - r).max(0.0) as usize..((cx + r + 1.0) as usize).min(w) {
                    let d2 = (x as f64 - cx).powi(2) + (y as f64 - cy).powi(2);
                    if d2 <= r * r {
                        data[y * w + x] = if dark { 20 } else { 250 };
                    }
                }
            }
        }
        // Vertical bars crossing several bands.
        for x in [37usize, 38, 200, 201, 202] {
            for y in 10..h - 10 {
                data[y * w + x] = 10;
            }
        }
        GrayImage::new(w, h, data).expect("sizes")
    }

    fn key(b: &Blob) -> (u32, u32, u32, u32, bool, u32, u64, u64) {
        (
            b.y0,
            b.x0,
            b.y1,
            b.x1,
            b.dark,
            b.area,
            b.cx.to_bits(),
            b.cy.to_bits(),
        )
    }

    #[test]
    fn run_end_equals_a_byte_by_byte_scan() {
        let mut state = 99u64;
        for len in [1usize, 7, 8, 9, 17, 64, 200] {
            for run_scale in [1u64, 3, 12, 40] {
                let mut class = Vec::with_capacity(len);
                let mut c = 0u8;
                while class.len() < len {
                    state = state
                        .wrapping_mul(6364136223846793005)
                        .wrapping_add(1442695040888963407);
                    let n = 1 + ((state >> 33) % run_scale) as usize;
                    c = (c + 1 + ((state >> 20) % 2) as u8) % 3;
                    class.extend(std::iter::repeat_n(c, n.min(len - class.len())));
                }
                for s in 0..len {
                    let c = class[s];
                    let naive = s + class[s..].iter().position(|&v| v != c).unwrap_or(len - s);
                    assert_eq!(run_end(&class, s, c), naive, "len {len} start {s}");
                }
            }
        }
    }

    #[test]
    fn banded_labelling_equals_whole_image_labelling() {
        let img = scene(400, 700);
        for (min_area, min_extent, max_extent) in [(4, 2, 40), (2, 1, 90), (10, 3, 20)] {
            let whole =
                find_blobs_banded(&img, 8, 2, 12.0, min_area, min_extent, max_extent, 10_000);
            assert!(whole.len() > 20, "scene too poor: {} blobs", whole.len());
            for band in [13, 64, 100, 256] {
                let banded =
                    find_blobs_banded(&img, 8, 2, 12.0, min_area, min_extent, max_extent, band);
                let a: Vec<_> = whole.iter().map(key).collect();
                let b: Vec<_> = banded.iter().map(key).collect();
                assert_eq!(a, b, "band {band} rows, max_extent {max_extent}");
            }
        }
    }
}
