//! Candidate blobs: a local min/max threshold on tiles, then connected components of the dark
//! and of the bright pixels, from run-length encoded rows, in horizontal bands in parallel.
//!
//! The threshold follows AprilTag's idea: the image is cut into `tile × tile` tiles, the
//! minimum and maximum of each tile are dilated over the neighbouring tiles, and a pixel is
//! *dark* below the mid-value, *bright* above it, and *unknown* where the local contrast is
//! below `min_contrast` (flat regions, such as the interior of a large dot, stay unknown;
//! components are then annuli, whose centroid and extent are still good starting values).
//!
//! The local contrast is measured on 2 × 2 box means, not on single pixels: a tile is known
//! when the minimum and maximum of the 2 × 2 box sums over its dilated window differ by at
//! least `4 · min_contrast` (the box at pixel (x, y) covers x..=x + 1, y..=y + 1, clamped to
//! the image). Pixel noise of σ grey levels spreads the pixel range of a 40 × 40 window by
//! about ±3.3 σ but the box means' by half that, so a flat background with the noise of a
//! real or simulated camera (σ ≈ 2: pixel range ≈ 13 grey levels, above the default contrast
//! of 12) stays unknown instead of breaking into millions of one-pixel runs and noise
//! components; a real edge keeps nearly its whole contrast in the box means. The box range
//! is at most four times the pixel range, so a tile known by this rule was known by the pixel
//! rule too, and the threshold itself is still the pixels' mid-value.
//!
//! ## 8-bit images
//! For `u8` samples the whole classification is integer: the tile minimum `lo` and maximum
//! `hi` are bytes, and `v < (lo + hi) / 2` is exactly `v < ⌈(lo + hi) / 2⌉`, so a pixel is
//! classified by one byte comparison against a per-tile threshold byte (expanded once per tile
//! row into a row of thresholds and a row of "contrast reached" masks, then compared a whole
//! row at a time, which the compiler vectorises). The 8-bit thresholds are computed inside the
//! labelling bands, each tile row's just before its rows are classified, from the raw
//! statistics of the `2k + 1` tile rows around it (kept in a small ring, and shared by
//! consecutive bands of one rayon job), so the image is read from memory once and each row
//! is classified while it is still in the cache (the thresholds of a tile row are those of
//! the whole-grid dilation, so the result does not depend on the band layout). The 2 × 2 box
//! sums (at most 1020) are `i16`, which the x86-64 baseline's min / max instructions take;
//! where the CPU has AVX2 the same kernels run compiled for it (chosen at run time,
//! bit-identical). `u16` and `f32` samples are compared as
//! `f32` on the 8-bit scale; the result is the same definition for every type. (The 8-bit
//! path is chosen at run time by downcasting the generic image, so callers need no extra
//! bound.)
//!
//! ## Memory
//! Nothing of image size is allocated here: the threshold lives on the coarse tile grid (one
//! or two values per 8 × 8 tile; for 8-bit images only `2k + 1` tile rows per rayon job, plus
//! a few rows of column statistics), and labelling is union-find over runs rather than a label
//! per pixel. The image is cut into horizontal bands of [`BAND_ROWS`] rows, labelled
//! independently in parallel (rayon) with band buffers (one row of classes, the runs, their
//! parents and moment accumulators) that are reused from band to band within a rayon job and
//! freed at the end. A component
//! that touches neither the first nor the last row of its band (or whose band edge is the
//! image edge) is complete there and is filtered at once; one that touches a band edge is
//! *open*: the band returns its partial moments and the runs of its first and last rows, and
//! after all bands the open parts are stitched across each seam (union-find over the parts
//! whose boundary runs overlap with the same class) and their moments summed. The moments are
//! integer sums, so the result is exactly that of a labelling of the whole image, whatever the
//! band layout. Peak memory is therefore a few bands' runs (a small fraction of the image),
//! independent of the image height.

use super::image::{GrayImage, Pixel};
use rayon::prelude::*;
use std::any::Any;

/// Rows of image labelled by one band.
pub(crate) const BAND_ROWS: usize = 512;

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
#[derive(Clone, Copy, Debug, PartialEq)]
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

/// Moment sums of (part of) a component, in integers so that partial sums of the bands add
/// up exactly, in any order: `n` pixels, `sx2` = 2 Σx, `sy` = Σy, `sxx` = Σx², `sxy2` =
/// 2 Σxy, `syy` = Σy² (wrapping: only components far too large to be kept could overflow),
/// the bounding box, and `top_x`, the column of the component's first pixel in raster order
/// (on row `y0`), which identifies it.
#[derive(Clone, Copy, Debug)]
struct Acc {
    n: u64,
    sx2: u64,
    sy: u64,
    sxx: u64,
    sxy2: u64,
    syy: u64,
    x0: u32,
    y0: u32,
    x1: u32,
    y1: u32,
    top_x: u32,
    dark: bool,
}

impl Acc {
    const EMPTY: Acc = Acc {
        n: 0,
        sx2: 0,
        sy: 0,
        sxx: 0,
        sxy2: 0,
        syy: 0,
        x0: u32::MAX,
        y0: u32::MAX,
        x1: 0,
        y1: 0,
        top_x: u32::MAX,
        dark: false,
    };

    /// Adds run `run` of row `y`; runs of one component must come in raster order for `top_x`.
    #[inline]
    fn add_run(&mut self, run: Run, y: u32) {
        let (s, e) = (u64::from(run.start), u64::from(run.end()));
        let n = e - s;
        let sx2 = n.wrapping_mul(s + e - 1);
        // Σ x² over s..e = T(e) − T(s) with T(m) = (m − 1) m (2m − 1) / 6 = Σ x² over 0..m.
        let t = |m: u64| {
            if m == 0 {
                0
            } else {
                (m - 1).wrapping_mul(m).wrapping_mul(2 * m - 1) / 6
            }
        };
        let yy = u64::from(y);
        if self.n == 0 {
            self.y0 = y;
            self.top_x = run.start;
            self.dark = run.dark();
        }
        self.x0 = self.x0.min(run.start);
        self.x1 = self.x1.max(run.end() - 1);
        self.y1 = self.y1.max(y);
        self.n = self.n.wrapping_add(n);
        self.sx2 = self.sx2.wrapping_add(sx2);
        self.sy = self.sy.wrapping_add(n.wrapping_mul(yy));
        self.sxx = self.sxx.wrapping_add(t(e).wrapping_sub(t(s)));
        self.sxy2 = self.sxy2.wrapping_add(sx2.wrapping_mul(yy));
        self.syy = self.syy.wrapping_add(n.wrapping_mul(yy * yy));
    }

    /// Adds the sums of another part of the same component.
    fn merge(&mut self, o: &Acc) {
        if (o.y0, o.top_x) < (self.y0, self.top_x) {
            self.y0 = o.y0;
            self.top_x = o.top_x;
        }
        self.x0 = self.x0.min(o.x0);
        self.x1 = self.x1.max(o.x1);
        self.y1 = self.y1.max(o.y1);
        self.n = self.n.wrapping_add(o.n);
        self.sx2 = self.sx2.wrapping_add(o.sx2);
        self.sy = self.sy.wrapping_add(o.sy);
        self.sxx = self.sxx.wrapping_add(o.sxx);
        self.sxy2 = self.sxy2.wrapping_add(o.sxy2);
        self.syy = self.syy.wrapping_add(o.syy);
    }
}

/// The size filters and the image size a kept component is checked against.
#[derive(Clone, Copy)]
struct Filters {
    min_area: u32,
    min_extent: u32,
    max_extent: u32,
    w: usize,
    h: usize,
}

impl Filters {
    /// The blob of a complete component, `None` if it fails a size filter or touches the
    /// image border. Sums below 2⁵³ (any component small enough to be kept, in images up to
    /// tens of thousands of pixels wide) convert to `f64` exactly, so the moments are those
    /// of a floating-point summation over the pixels in any order.
    fn blob(&self, e: &Acc) -> Option<Blob> {
        if e.n == 0 {
            return None;
        }
        let wx = e.x1 - e.x0 + 1;
        let wy = e.y1 - e.y0 + 1;
        if e.n < u64::from(self.min_area)
            || wx.max(wy) > self.max_extent
            || wx.min(wy) < self.min_extent
            || e.x0 == 0
            || e.y0 == 0
            || e.x1 as usize + 1 >= self.w
            || e.y1 as usize + 1 >= self.h
        {
            return None;
        }
        let n = e.n as f64;
        let cx = 0.5 * e.sx2 as f64 / n;
        let cy = e.sy as f64 / n;
        Some(Blob {
            dark: e.dark,
            area: e.n as u32,
            cx,
            cy,
            sxx: e.sxx as f64 / n - cx * cx,
            sxy: 0.5 * e.sxy2 as f64 / n - cx * cy,
            syy: e.syy as f64 / n - cy * cy,
            x0: e.x0,
            y0: e.y0,
            x1: e.x1,
            y1: e.y1,
        })
    }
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

/// Calls `link(i, j)` for every pair of runs `a[i]`, `b[j]` of two consecutive rows (each
/// sorted by column) that overlap in a column and have the same class (4-connectivity).
#[inline]
fn overlapping_runs(a: &[Run], b: &[Run], mut link: impl FnMut(usize, usize)) {
    let (mut i, mut j) = (0, 0);
    while i < a.len() && j < b.len() {
        let ra = a[i];
        let rb = b[j];
        if ra.start < rb.end() && rb.start < ra.end() && ra.dark() == rb.dark() {
            link(i, j);
        }
        if ra.end() < rb.end() {
            i += 1;
        } else {
            j += 1;
        }
    }
}

/// Separable dilation of a `tw × th` tile grid over `2k + 1` tiles in each direction (clipped
/// at the grid's edges) with the commutative, associative, idempotent `op` (min or max): each
/// pass combines whole rows with shifted copies, which the compiler vectorises.
fn dilate<T: Copy>(src: &[T], tw: usize, th: usize, k: usize, op: impl Fn(T, T) -> T) -> Vec<T> {
    let mut tmp = src.to_vec();
    for (s, t) in src.chunks_exact(tw).zip(tmp.chunks_exact_mut(tw)) {
        dilate_row_into(s, k, t, &op);
    }
    let mut out = tmp.clone();
    for d in 1..=k.min(th - 1) {
        for ty in 0..th - d {
            let (a, b) = (
                &tmp[ty * tw..(ty + 1) * tw],
                &tmp[(ty + d) * tw..(ty + d + 1) * tw],
            );
            for (o, &v) in out[ty * tw..(ty + 1) * tw].iter_mut().zip(b) {
                *o = op(*o, v);
            }
            for (o, &v) in out[(ty + d) * tw..(ty + d + 1) * tw].iter_mut().zip(a) {
                *o = op(*o, v);
            }
        }
    }
    out
}

/// The dilated tile statistics of an image of any sample type, on the 8-bit scale (`f32`),
/// row-major on the tile grid: the pixel minimum and maximum (which set the threshold) and
/// the minimum and maximum of the 2 × 2 box sums (which decide whether a tile is known, see
/// the module documentation).
struct FloatTiles {
    lo: Vec<f32>,
    hi: Vec<f32>,
    box_lo: Vec<f32>,
    box_hi: Vec<f32>,
    tw: usize,
}

/// The 2 × 2 box sums of row `y`: `out[x] = (v(x, y) + v(x, y + 1)) + (v(x + 1, y) +
/// v(x + 1, y + 1))`, the column and row indices clamped to the image (so the last column
/// and the last row count twice); in this order of summation for `f32`.
fn box_sums_f32<P: Pixel>(img: &GrayImage<P>, y: usize, col: &mut Vec<f32>, out: &mut Vec<f32>) {
    let yn = (y + 1).min(img.height() - 1);
    col.clear();
    col.extend(
        img.row(y)
            .iter()
            .zip(img.row(yn))
            .map(|(&a, &b)| a.to_f32() + b.to_f32()),
    );
    out.clear();
    out.extend(col.windows(2).map(|p| p[0] + p[1]));
    if let Some(&last) = col.last() {
        out.push(last + last);
    }
}

/// Per-tile statistics ([`FloatTiles`]) dilated over `k` tiles in each direction, for any
/// sample type (compared as `f32`).
fn tile_thresholds<P: Pixel>(img: &GrayImage<P>, tile: usize, k: usize) -> FloatTiles {
    let w = img.width();
    let h = img.height();
    let tw = w.div_ceil(tile);
    let th = h.div_ceil(tile);
    let mut mins = vec![0f32; tw * th];
    let mut maxs = vec![0f32; tw * th];
    let mut bmins = vec![0f32; tw * th];
    let mut bmaxs = vec![0f32; tw * th];
    mins.par_chunks_mut(tw)
        .zip(maxs.par_chunks_mut(tw))
        .zip(bmins.par_chunks_mut(tw).zip(bmaxs.par_chunks_mut(tw)))
        .enumerate()
        .for_each_init(
            || (Vec::new(), Vec::new()),
            |(col, sums): &mut (Vec<f32>, Vec<f32>), (ty, ((mn, mx), (bmn, bmx)))| {
                mn.fill(f32::INFINITY);
                mx.fill(f32::NEG_INFINITY);
                bmn.fill(f32::INFINITY);
                bmx.fill(f32::NEG_INFINITY);
                for y in ty * tile..((ty + 1) * tile).min(h) {
                    for (tx, chunk) in img.row(y).chunks(tile).enumerate() {
                        let (a, b) = P::min_max(chunk);
                        mn[tx] = mn[tx].min(a);
                        mx[tx] = mx[tx].max(b);
                    }
                    box_sums_f32(img, y, col, sums);
                    for (tx, chunk) in sums.chunks(tile).enumerate() {
                        for &v in chunk {
                            bmn[tx] = bmn[tx].min(v);
                            bmx[tx] = bmx[tx].max(v);
                        }
                    }
                }
            },
        );
    FloatTiles {
        lo: dilate(&mins, tw, th, k, f32::min),
        hi: dilate(&maxs, tw, th, k, f32::max),
        box_lo: dilate(&bmins, tw, th, k, f32::min),
        box_hi: dilate(&bmaxs, tw, th, k, f32::max),
        tw,
    }
}

#[cfg(test)]
/// Per-tile thresholds of an 8-bit image ([`threshold_u8`] of the dilated tile minimum and
/// maximum and of the dilated range of the 2 × 2 box sums), row-major on the tile grid, and
/// the grid's width in tiles.
fn tile_thresholds_u8(
    img: &GrayImage<u8>,
    tile: usize,
    k: usize,
    min_contrast: f32,
) -> (Vec<Option<u8>>, usize) {
    let w = img.width();
    let h = img.height();
    let tw = w.div_ceil(tile);
    let th = h.div_ceil(tile);
    let mut mins = vec![0u8; tw * th];
    let mut maxs = vec![0u8; tw * th];
    let mut bmins = vec![0u16; tw * th];
    let mut bmaxs = vec![0u16; tw * th];
    #[derive(Default)]
    struct Cols {
        vmin: Vec<u8>,
        vmax: Vec<u8>,
        col: Vec<u16>,
        smin: Vec<u16>,
        smax: Vec<u16>,
    }
    mins.par_chunks_mut(tw)
        .zip(maxs.par_chunks_mut(tw))
        .zip(bmins.par_chunks_mut(tw).zip(bmaxs.par_chunks_mut(tw)))
        .enumerate()
        .for_each_init(
            Cols::default,
            |c: &mut Cols, (ty, ((mn, mx), (bmn, bmx)))| {
                // Column-wise min / max over the tile's rows (whole rows: vectorised), then
                // per tile across its columns; the same for the 2 × 2 box sums (exact in u16).
                let y0 = ty * tile;
                let y1 = (y0 + tile).min(h);
                c.vmin.clear();
                c.vmin.extend_from_slice(img.row(y0));
                c.vmax.clear();
                c.vmax.extend_from_slice(img.row(y0));
                c.smin.clear();
                c.smin.resize(w, u16::MAX);
                c.smax.clear();
                c.smax.resize(w, 0);
                for y in y0..y1 {
                    let row = img.row(y);
                    if y > y0 {
                        for ((a, b), &v) in c.vmin.iter_mut().zip(c.vmax.iter_mut()).zip(row) {
                            *a = (*a).min(v);
                            *b = (*b).max(v);
                        }
                    }
                    let below = img.row((y + 1).min(h - 1));
                    c.col.clear();
                    c.col.extend(
                        row.iter()
                            .zip(below)
                            .map(|(&a, &b)| u16::from(a) + u16::from(b)),
                    );
                    let last = c.col[w - 1];
                    c.col.push(last);
                    for (((a, b), p), q) in c
                        .smin
                        .iter_mut()
                        .zip(c.smax.iter_mut())
                        .zip(&c.col)
                        .zip(&c.col[1..])
                    {
                        let s = p + q;
                        *a = (*a).min(s);
                        *b = (*b).max(s);
                    }
                }
                for (((m, x), a), b) in mn
                    .iter_mut()
                    .zip(mx.iter_mut())
                    .zip(c.vmin.chunks(tile))
                    .zip(c.vmax.chunks(tile))
                {
                    *m = a.iter().copied().fold(u8::MAX, u8::min);
                    *x = b.iter().copied().fold(u8::MIN, u8::max);
                }
                for (((m, x), a), b) in bmn
                    .iter_mut()
                    .zip(bmx.iter_mut())
                    .zip(c.smin.chunks(tile))
                    .zip(c.smax.chunks(tile))
                {
                    *m = a.iter().copied().fold(u16::MAX, u16::min);
                    *x = b.iter().copied().fold(u16::MIN, u16::max);
                }
            },
        );
    let lo = dilate(&mins, tw, th, k, u8::min);
    let hi = dilate(&maxs, tw, th, k, u8::max);
    let blo = dilate(&bmins, tw, th, k, u16::min);
    let bhi = dilate(&bmaxs, tw, th, k, u16::max);
    let thr = lo
        .iter()
        .zip(&hi)
        .zip(blo.iter().zip(&bhi))
        .map(|((&lo, &hi), (&blo, &bhi))| {
            threshold_u8(lo, hi, f32::from(bhi - blo) >= 4.0 * min_contrast)
        })
        .collect();
    (thr, tw)
}

/// The threshold byte of a tile with (dilated) minimum `lo` and maximum `hi`: `None`
/// (unknown) unless `known` (the range of its 2 × 2 box sums reaches 4 · `min_contrast`, the
/// rule of the other sample types), else `⌈(lo + hi) / 2⌉`, so that `v < thr` ⇔
/// `v < (lo + hi) / 2` exactly.
#[inline]
fn threshold_u8(lo: u8, hi: u8, known: bool) -> Option<u8> {
    if known {
        Some(((u16::from(lo) + u16::from(hi) + 1) >> 1) as u8)
    } else {
        None
    }
}

/// The SIMD level of the 8-bit kernels, chosen once per call at run time: the same integer
/// code compiled for the x86-64 baseline (SSE2) or, where the CPU has it, with AVX2 enabled
/// (twice the lanes); the results are bit-identical (integer arithmetic only), which a unit
/// test checks. The binary stays portable: no `target-cpu` is assumed.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Kernels {
    Plain,
    #[cfg(target_arch = "x86_64")]
    Avx2,
}

impl Kernels {
    fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            return Kernels::Avx2;
        }
        Kernels::Plain
    }
}

/// Column buffers of the 8-bit statistics pass over one tile row (`w` values each): the
/// column-wise minimum and maximum of the pixels, the horizontal pair sums of the previous
/// and the current row, the column-wise minimum and maximum of the 2 × 2 box sums, and
/// scratch of [`fold_tiles`].
#[derive(Default)]
struct Cols8 {
    vmin: Vec<u8>,
    vmax: Vec<u8>,
    ta: Vec<u8>,
    tb: Vec<u8>,
    hprev: Vec<i16>,
    hnext: Vec<i16>,
    smin: Vec<i16>,
    smax: Vec<i16>,
}

/// `out[x] = v(x) + v(x + 1)` with the column clamped to the row (the last counts twice).
#[inline(always)]
fn pair_sums(row: &[u8], out: &mut [i16]) {
    let w = row.len();
    for ((o, &a), &b) in out[..w - 1].iter_mut().zip(&row[..w - 1]).zip(&row[1..]) {
        *o = i16::from(a) + i16::from(b);
    }
    out[w - 1] = 2 * i16::from(row[w - 1]);
}

/// `out[t]` = `op` over the columns `v[t · tile..(t + 1) · tile]` (the last tile clipped to
/// the row), for an associative, commutative, idempotent `op` (min or max): windows of
/// doubling length over whole rows (`m[x] = op(m[x], m[x + l])`, vectorised), then the tile
/// window as two overlapping windows of the largest power of two `l ≤ tile`; `a` and `b`
/// are scratch.
#[inline(always)]
fn fold_tiles<T: Copy>(
    v: &[T],
    tile: usize,
    out: &mut [T],
    a: &mut Vec<T>,
    b: &mut Vec<T>,
    op: impl Fn(T, T) -> T + Copy,
) {
    let full = v.len() / tile;
    if full < out.len() {
        let s = full * tile;
        out[full] = v[s..].iter().copied().fold(v[s], op);
    }
    if full == 0 {
        return;
    }
    let m = full * tile;
    a.clear();
    a.extend_from_slice(&v[..m]);
    let mut l = 1;
    // Invariant: a[x] = op over v[x..x + l], for x + l <= m.
    while 2 * l <= tile {
        b.clear();
        b.extend(
            a[..a.len() - l]
                .iter()
                .zip(&a[l..])
                .map(|(&x, &y)| op(x, y)),
        );
        std::mem::swap(a, b);
        l *= 2;
    }
    for (t, o) in out[..full].iter_mut().enumerate() {
        let s = t * tile;
        *o = op(a[s], a[s + tile - l]);
    }
}

/// The raw (not dilated) statistics of tile row `r` of an 8-bit image, `tw` tiles: the
/// pixel minimum `lo` and maximum `hi`, and the minimum `blo` and maximum `bhi` of the 2 × 2
/// box sums (at most 4 · 255, exact in `i16`, for which the x86-64 baseline has min / max
/// instructions; rows and columns clamped to the image as in [`box_sums_f32`]). Column-wise
/// over the tile's rows first (whole rows: vectorised), then per tile across its columns.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn tile_row_stats_body(
    img: &GrayImage<u8>,
    tile: usize,
    r: usize,
    c: &mut Cols8,
    lo: &mut [u8],
    hi: &mut [u8],
    blo: &mut [i16],
    bhi: &mut [i16],
) {
    let (w, h) = (img.width(), img.height());
    let y0 = r * tile;
    let y1 = (y0 + tile).min(h);
    c.vmin.clear();
    c.vmin.extend_from_slice(img.row(y0));
    c.vmax.clear();
    c.vmax.extend_from_slice(img.row(y0));
    c.hprev.resize(w, 0);
    c.hnext.resize(w, 0);
    c.smin.clear();
    c.smin.resize(w, i16::MAX);
    c.smax.clear();
    c.smax.resize(w, i16::MIN);
    pair_sums(img.row(y0), &mut c.hprev);
    for y in y0..y1 {
        // Box at row y: rows y and y + 1 (clamped).
        let below = img.row((y + 1).min(h - 1));
        if y + 1 < y1 {
            for ((a, b), &v) in c.vmin.iter_mut().zip(c.vmax.iter_mut()).zip(below) {
                *a = (*a).min(v);
                *b = (*b).max(v);
            }
        }
        pair_sums(below, &mut c.hnext);
        for (((a, b), &p), &q) in c
            .smin
            .iter_mut()
            .zip(c.smax.iter_mut())
            .zip(&c.hprev)
            .zip(&c.hnext)
        {
            let s = p + q;
            *a = (*a).min(s);
            *b = (*b).max(s);
        }
        std::mem::swap(&mut c.hprev, &mut c.hnext);
    }
    fold_tiles(&c.vmin, tile, lo, &mut c.ta, &mut c.tb, u8::min);
    fold_tiles(&c.vmax, tile, hi, &mut c.ta, &mut c.tb, u8::max);
    fold_tiles(&c.smin, tile, blo, &mut c.hprev, &mut c.hnext, i16::min);
    fold_tiles(&c.smax, tile, bhi, &mut c.hprev, &mut c.hnext, i16::max);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[allow(clippy::too_many_arguments)]
unsafe fn tile_row_stats_avx2(
    img: &GrayImage<u8>,
    tile: usize,
    r: usize,
    c: &mut Cols8,
    lo: &mut [u8],
    hi: &mut [u8],
    blo: &mut [i16],
    bhi: &mut [i16],
) {
    tile_row_stats_body(img, tile, r, c, lo, hi, blo, bhi);
}

/// Row classes from the per-pixel thresholds `thr` and masks `mask` (0 = unknown, 1 =
/// bright, 2 = dark): `(1 + (v < thr)) & mask`.
#[inline(always)]
fn classify_row_body(row: &[u8], thr: &[u8], mask: &[u8], class: &mut [u8]) {
    for (((c, &v), &t), &m) in class.iter_mut().zip(row).zip(thr).zip(mask) {
        *c = (1 + u8::from(v < t)) & m;
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn classify_row_avx2(row: &[u8], thr: &[u8], mask: &[u8], class: &mut [u8]) {
    classify_row_body(row, thr, mask, class);
}

/// The state of the fused 8-bit pass of one rayon job: the raw statistics of the last
/// `2k + 1` tile rows computed (a ring: tile row `r` in slot `r % (2k + 1)`), so that the
/// thresholds of a band's tile rows are computed just ahead of the rows classified (the
/// image rows are read from memory once and are still in the cache when classified), and
/// consecutive bands of one job share their margin rows.
#[derive(Default)]
struct Fused8 {
    cols: Cols8,
    lo: Vec<u8>,
    hi: Vec<u8>,
    blo: Vec<i16>,
    bhi: Vec<i16>,
    /// Tile rows `rows.0..rows.1` are in the ring.
    rows: (usize, usize),
    vlo: Vec<u8>,
    vhi: Vec<u8>,
    vblo: Vec<i16>,
    vbhi: Vec<i16>,
    dlo: Vec<u8>,
    dhi: Vec<u8>,
    dblo: Vec<i16>,
    dbhi: Vec<i16>,
}

/// The parameters of the fused 8-bit pass.
#[derive(Clone, Copy)]
struct Fused8Params {
    tile: usize,
    k: usize,
    /// The smallest range of 2 × 2 box sums (0..=1020) that makes a tile known:
    /// `f32::from(range) >= 4 · min_contrast`, evaluated once per value (1021: never).
    min_box_range: i16,
    kernels: Kernels,
}

impl Fused8Params {
    fn new(tile: usize, k: usize, min_contrast: f32, kernels: Kernels) -> Self {
        let min_box_range = (0..=1020i16)
            .find(|&d| f32::from(d) >= 4.0 * min_contrast)
            .unwrap_or(1021);
        Fused8Params {
            tile,
            k,
            min_box_range,
            kernels,
        }
    }
}

/// `out[i] = op` over `v[i − k..=i + k]` (clipped to the row), by shifted copies.
fn dilate_row<T: Copy>(v: &[T], k: usize, out: &mut Vec<T>, op: impl Fn(T, T) -> T) {
    out.clear();
    out.extend_from_slice(v);
    dilate_row_into(v, k, out, op);
}

/// [`dilate_row`] into `out`, which holds a copy of `v`.
fn dilate_row_into<T: Copy>(v: &[T], k: usize, out: &mut [T], op: impl Fn(T, T) -> T) {
    let n = v.len();
    for d in 1..=k.min(n - 1) {
        for (o, &x) in out[..n - d].iter_mut().zip(&v[d..]) {
            *o = op(*o, x);
        }
        for (o, &x) in out[d..].iter_mut().zip(&v[..n - d]) {
            *o = op(*o, x);
        }
    }
}

/// `out` = `op` over the tile rows `rows` of a ring of `n` slots of `tw` values (tile row `r`
/// in slot `r % n`), row by row from the first: the vertical dilation of
/// [`Fused8::thresholds`].
fn fold_ring_rows<T: Copy>(
    ring: &[T],
    rows: std::ops::Range<usize>,
    (n, tw): (usize, usize),
    out: &mut Vec<T>,
    op: impl Fn(T, T) -> T,
) {
    let slot = |r: usize| &ring[(r % n) * tw..(r % n + 1) * tw];
    out.clear();
    out.extend_from_slice(slot(rows.start));
    for r in rows.start + 1..rows.end {
        for (o, &v) in out.iter_mut().zip(slot(r)) {
            *o = op(*o, v);
        }
    }
}

impl Fused8 {
    /// Expands the thresholds of tile row `ty` into one threshold byte `thr` and one mask
    /// byte `mask` (3 = known, 0 = unknown) per pixel: the raw statistics of the tile rows
    /// `ty − k..=ty + k` (computing those not in the ring), dilated vertically then
    /// horizontally (min and max commute, so this is the separable dilation of the whole
    /// grid), then [`threshold_u8`]'s rule.
    fn thresholds(
        &mut self,
        img: &GrayImage<u8>,
        p: Fused8Params,
        ty: usize,
        thr: &mut Vec<u8>,
        mask: &mut Vec<u8>,
    ) {
        let (w, h) = (img.width(), img.height());
        let (tile, k) = (p.tile, p.k);
        let (tw, th) = (w.div_ceil(tile), h.div_ceil(tile));
        let n = 2 * k + 1;
        if self.lo.len() != n * tw {
            self.lo.resize(n * tw, 0);
            self.hi.resize(n * tw, 0);
            self.blo.resize(n * tw, 0);
            self.bhi.resize(n * tw, 0);
            self.rows = (0, 0);
        }
        let (r0, r1) = (ty.saturating_sub(k), (ty + k + 1).min(th));
        let (a, b) = self.rows;
        // The ring's rows are reused when the window moved forward over them.
        let start = if a <= r0 && r0 <= b && b <= r1 { b } else { r0 };
        for r in start..r1 {
            let s = (r % n) * tw..(r % n + 1) * tw;
            let (lo, hi) = (&mut self.lo[s.clone()], &mut self.hi[s.clone()]);
            let (blo, bhi) = (&mut self.blo[s.clone()], &mut self.bhi[s]);
            match p.kernels {
                Kernels::Plain => {
                    tile_row_stats_body(img, tile, r, &mut self.cols, lo, hi, blo, bhi)
                }
                #[cfg(target_arch = "x86_64")]
                // SAFETY: `Kernels::Avx2` is only chosen when the CPU has AVX2.
                Kernels::Avx2 => unsafe {
                    tile_row_stats_avx2(img, tile, r, &mut self.cols, lo, hi, blo, bhi)
                },
            }
        }
        self.rows = (r0, r1);
        fold_ring_rows(&self.lo, r0..r1, (n, tw), &mut self.vlo, u8::min);
        fold_ring_rows(&self.hi, r0..r1, (n, tw), &mut self.vhi, u8::max);
        fold_ring_rows(&self.blo, r0..r1, (n, tw), &mut self.vblo, i16::min);
        fold_ring_rows(&self.bhi, r0..r1, (n, tw), &mut self.vbhi, i16::max);
        dilate_row(&self.vlo, k, &mut self.dlo, u8::min);
        dilate_row(&self.vhi, k, &mut self.dhi, u8::max);
        dilate_row(&self.vblo, k, &mut self.dblo, i16::min);
        dilate_row(&self.vbhi, k, &mut self.dbhi, i16::max);
        thr.resize(tw * tile, 0);
        mask.resize(tw * tile, 0);
        for ((((t, m), (&lo, &hi)), &blo), &bhi) in thr
            .chunks_exact_mut(tile)
            .zip(mask.chunks_exact_mut(tile))
            .zip(self.dlo.iter().zip(&self.dhi))
            .zip(&self.dblo)
            .zip(&self.dbhi)
        {
            let v = threshold_u8(lo, hi, bhi - blo >= p.min_box_range);
            t.fill(v.unwrap_or(0));
            m.fill(if v.is_some() { 3 } else { 0 });
        }
        thr.truncate(w);
        mask.truncate(w);
    }
}

/// Classifies row `y` of an 8-bit image into `s.class` (0 = unknown, 1 = bright, 2 = dark),
/// computing the thresholds of its tile row when it enters one ([`Fused8::thresholds`]).
fn classify_fused_u8(img: &GrayImage<u8>, p: Fused8Params, y: usize, s: &mut Scratch) {
    let ty = y / p.tile;
    if s.tile_row != Some(ty) {
        s.fused.thresholds(img, p, ty, &mut s.thr, &mut s.mask);
        s.tile_row = Some(ty);
    }
    let row = img.row(y);
    s.class.resize(row.len(), 0);
    match p.kernels {
        Kernels::Plain => classify_row_body(row, &s.thr, &s.mask, &mut s.class),
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `Kernels::Avx2` is only chosen when the CPU has AVX2.
        Kernels::Avx2 => unsafe { classify_row_avx2(row, &s.thr, &s.mask, &mut s.class) },
    }
}

/// Band-local scratch of a row classifier: the class row and, for 8-bit images, the current
/// tile row's thresholds expanded to one per pixel.
#[derive(Default)]
struct Scratch {
    class: Vec<u8>,
    tile_row: Option<usize>,
    thr: Vec<u8>,
    mask: Vec<u8>,
    fused: Fused8,
}

#[cfg(test)]
/// Classifies row `y` of an 8-bit image into `s.class` (0 = unknown, 1 = bright, 2 = dark).
fn classify_u8(
    img: &GrayImage<u8>,
    thr: &[Option<u8>],
    tw: usize,
    tile: usize,
    y: usize,
    s: &mut Scratch,
) {
    let row = img.row(y);
    let w = row.len();
    let ty = y / tile;
    if s.tile_row != Some(ty) {
        s.thr.clear();
        s.mask.clear();
        for &t in &thr[ty * tw..(ty + 1) * tw] {
            s.thr.extend(std::iter::repeat_n(t.unwrap_or(0), tile));
            s.mask
                .extend(std::iter::repeat_n(if t.is_some() { 3 } else { 0 }, tile));
        }
        s.thr.truncate(w);
        s.mask.truncate(w);
        s.tile_row = Some(ty);
    }
    s.class.resize(w, 0);
    // Dark: 2, bright: 1, unknown: masked to 0.
    for (((c, &v), &t), &m) in s.class.iter_mut().zip(row).zip(&s.thr).zip(&s.mask) {
        *c = (1 + u8::from(v < t)) & m;
    }
}

/// Classifies row `y` of an image of any sample type into `s.class` from the dilated tile
/// statistics `t` (`f32` on the 8-bit scale).
fn classify_float<P: Pixel>(
    img: &GrayImage<P>,
    t: &FloatTiles,
    tile: usize,
    min_contrast: f32,
    y: usize,
    s: &mut Scratch,
) {
    let row = img.row(y);
    let t0 = (y / tile) * t.tw;
    s.class.resize(row.len(), 0);
    for ((tx, chunk), cls) in row.chunks(tile).enumerate().zip(s.class.chunks_mut(tile)) {
        let i = t0 + tx;
        if t.box_hi[i] - t.box_lo[i] < 4.0 * min_contrast {
            cls.fill(0);
        } else {
            let mid = 0.5 * (t.lo[i] + t.hi[i]);
            for (c, &v) in cls.iter_mut().zip(chunk) {
                *c = 1 + u8::from(v.to_f32() < mid);
            }
        }
    }
}

/// The end (exclusive) of the run of value `c` that starts at `s` in `class`: compares eight
/// bytes at a time (the first byte that differs is the lowest non-zero byte of the XOR), and
/// once eight bytes matched, 32 at a time (long runs: mostly the unknown background).
#[inline]
fn run_end(class: &[u8], s: usize, c: u8) -> usize {
    let w = class.len();
    let pattern = u64::from_le_bytes([c; 8]);
    let diff = |x: usize| {
        let mut b = [0u8; 8];
        b.copy_from_slice(&class[x..x + 8]);
        u64::from_le_bytes(b) ^ pattern
    };
    let mut x = s + 1;
    while x + 8 <= w {
        let d = diff(x);
        if d != 0 {
            return x + (d.trailing_zeros() / 8) as usize;
        }
        x += 8;
        while x + 32 <= w && (diff(x) | diff(x + 8) | diff(x + 16) | diff(x + 24)) == 0 {
            x += 32;
        }
    }
    while x < w && class[x] == c {
        x += 1;
    }
    x
}

/// Appends the runs of the known (dark or bright) pixels of a class row.
fn push_runs(class: &[u8], runs: &mut Vec<Run>) {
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
/// result is sorted by (top row, left column, class, first pixel) so that it does not depend
/// on the band layout.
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
    find_blobs_with(
        img,
        tile,
        k,
        min_contrast,
        (min_area, min_extent, max_extent),
        band_rows,
        Kernels::detect(),
    )
}

/// [`find_blobs_banded`] with the given 8-bit kernels; `filters` = (minimum area, minimum
/// extent, maximum extent).
fn find_blobs_with<P: Pixel>(
    img: &GrayImage<P>,
    tile: usize,
    k: usize,
    min_contrast: f32,
    (min_area, min_extent, max_extent): (u32, u32, u32),
    band_rows: usize,
    kernels: Kernels,
) -> Vec<Blob> {
    let tile = tile.max(2);
    let filters = Filters {
        min_area,
        min_extent,
        max_extent,
        w: img.width(),
        h: img.height(),
    };
    if let Some(img8) = (img as &dyn Any).downcast_ref::<GrayImage<u8>>() {
        let p = Fused8Params::new(tile, k, min_contrast, kernels);
        label_image(
            img8.height(),
            band_rows,
            filters,
            |y: usize, s: &mut Scratch| classify_fused_u8(img8, p, y, s),
        )
    } else {
        let t = tile_thresholds(img, tile, k);
        label_image(
            img.height(),
            band_rows,
            filters,
            |y: usize, s: &mut Scratch| classify_float(img, &t, tile, min_contrast, y, s),
        )
    }
}

/// What one band returns: the components complete in it that pass the filters (with their
/// first pixel's column, for the final order), and its open parts with the runs of its first
/// and last rows (the index of each run's part in `top_part` / `bottom_part`).
struct BandOut {
    blobs: Vec<(u32, Blob)>,
    parts: Vec<Acc>,
    top: Vec<Run>,
    top_part: Vec<u32>,
    bottom: Vec<Run>,
    bottom_part: Vec<u32>,
}

/// Labels the `h` rows in bands of `band_rows` (in parallel), stitches the open parts across
/// the seams and returns the kept blobs in (top row, left column, class, first pixel) order.
fn label_image<F>(h: usize, band_rows: usize, filters: Filters, classify: F) -> Vec<Blob>
where
    F: Fn(usize, &mut Scratch) + Sync,
{
    let band_rows = band_rows.max(1);
    let bands = h.div_ceil(band_rows);
    let outs: Vec<BandOut> = (0..bands)
        .into_par_iter()
        .map_init(BandBuffers::default, |buf, b| {
            let rows = (b * band_rows, ((b + 1) * band_rows).min(h));
            label_band(rows, filters, &classify, buf)
        })
        .collect();
    // Stitch: union-find over all open parts, linked across each seam.
    let mut base = Vec::with_capacity(outs.len());
    let mut parts: Vec<Acc> = Vec::new();
    for o in &outs {
        base.push(parts.len() as u32);
        parts.extend_from_slice(&o.parts);
    }
    let mut parent: Vec<u32> = (0..parts.len() as u32).collect();
    for b in 1..outs.len() {
        let (up, down) = (&outs[b - 1], &outs[b]);
        overlapping_runs(&up.bottom, &down.top, |i, j| {
            union(
                &mut parent,
                base[b - 1] + up.bottom_part[i],
                base[b] + down.top_part[j],
            );
        });
    }
    // Roots are the lowest indices of their sets, so a part's root comes before it.
    for i in 0..parts.len() {
        let r = find(&mut parent, i as u32) as usize;
        if r != i {
            let p = parts[i];
            parts[r].merge(&p);
        }
    }
    let stitched: Vec<(u32, Blob)> = parts
        .iter()
        .enumerate()
        .filter(|&(i, _)| parent[i] as usize == i)
        .filter_map(|(_, p)| filters.blob(p).map(|b| (p.top_x, b)))
        .collect();
    // Sort (top row, left column, class, first pixel), packed into one integer, with the
    // blob's list (a band's, or the stitched one) and index, then gather.
    let lists: Vec<&[(u32, Blob)]> = outs
        .iter()
        .map(|o| o.blobs.as_slice())
        .chain([stitched.as_slice()])
        .collect();
    let mut order: Vec<(u128, u32, u32)> = Vec::with_capacity(lists.iter().map(|l| l.len()).sum());
    for (li, list) in lists.iter().enumerate() {
        order.extend(list.iter().enumerate().map(|(i, (top_x, b))| {
            let key = (u128::from(b.y0) << 65)
                | (u128::from(b.x0) << 33)
                | (u128::from(b.dark) << 32)
                | u128::from(*top_x);
            (key, li as u32, i as u32)
        }));
    }
    order.sort_unstable_by_key(|&(key, _, _)| key);
    order
        .iter()
        .map(|&(_, li, i)| lists[li as usize][i as usize].1.clone())
        .collect()
}

/// The buffers of [`label_band`], reused from band to band (one set per rayon job), so that
/// their memory is not requested from the system (and faulted in) again for every band.
#[derive(Default)]
struct BandBuffers {
    scratch: Scratch,
    runs: Vec<Run>,
    offsets: Vec<u32>,
    parent: Vec<u32>,
    slot: Vec<u32>,
    open: Vec<bool>,
    acc: Vec<Acc>,
    part_of: Vec<u32>,
}

/// Labels rows `rows.0..rows.1`: complete components are filtered into blobs, those touching
/// a band edge inside the image are returned as open parts (see [`BandOut`]).
fn label_band<F>(
    rows: (usize, usize),
    filters: Filters,
    classify: &F,
    buf: &mut BandBuffers,
) -> BandOut
where
    F: Fn(usize, &mut Scratch),
{
    let BandBuffers {
        scratch,
        runs,
        offsets,
        parent,
        slot,
        open,
        acc,
        part_of,
    } = buf;
    // Sized for the previous band's runs (the buffers are reused across bands).
    runs.clear();
    // offsets[r] = first run of row rows.0 + r.
    let nrows = rows.1 - rows.0;
    offsets.clear();
    for y in rows.0..rows.1 {
        offsets.push(runs.len() as u32);
        classify(y, scratch);
        push_runs(&scratch.class, runs);
    }
    offsets.push(runs.len() as u32);
    parent.clear();
    parent.extend(0..runs.len() as u32);
    for r in 1..nrows {
        let (a0, a1) = (offsets[r - 1] as usize, offsets[r] as usize);
        let b1 = offsets[r + 1] as usize;
        overlapping_runs(&runs[a0..a1], &runs[a1..b1], |i, j| {
            let (i, j) = ((a0 + i) as u32, (a1 + j) as u32);
            // A run of the lower row not linked yet is alone in its set: attach it directly.
            if parent[j as usize] == j {
                parent[j as usize] = find(parent, i);
            } else {
                union(parent, i, j);
            }
        });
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
    let comp = &*parent;
    // Areas first, so that moment accumulators exist only for components large enough to be
    // kept or open; `slot` then maps a component to its accumulator (u32::MAX: none).
    const OPEN: u32 = u32::MAX;
    slot.clear();
    slot.resize(ncomp as usize, 0);
    for (i, r) in runs.iter().enumerate() {
        let a = &mut slot[comp[i] as usize];
        *a = a.saturating_add(r.end() - r.start).min(OPEN - 1);
    }
    let top_open = rows.0 > 0;
    let bottom_open = rows.1 < filters.h;
    let first_row = 0..offsets[1] as usize;
    let last_row = offsets[nrows - 1] as usize..runs.len();
    if top_open {
        for i in first_row.clone() {
            slot[comp[i] as usize] = OPEN;
        }
    }
    if bottom_open {
        for i in last_row.clone() {
            slot[comp[i] as usize] = OPEN;
        }
    }
    let mut nacc = 0u32;
    open.clear();
    for a in slot.iter_mut() {
        let is_open = *a == OPEN;
        *a = if is_open || *a >= filters.min_area {
            open.push(is_open);
            nacc += 1;
            nacc - 1
        } else {
            u32::MAX
        };
    }
    acc.clear();
    acc.resize(nacc as usize, Acc::EMPTY);
    for r in 0..nrows {
        let y = (rows.0 + r) as u32;
        for i in offsets[r] as usize..offsets[r + 1] as usize {
            let k = slot[comp[i] as usize];
            if k != u32::MAX {
                acc[k as usize].add_run(runs[i], y);
            }
        }
    }
    // Open accumulators become parts, numbered in order.
    part_of.clear();
    part_of.resize(nacc as usize, u32::MAX);
    let mut parts = Vec::new();
    let mut blobs = Vec::new();
    for (k, e) in acc.iter().enumerate() {
        if open[k] {
            part_of[k] = parts.len() as u32;
            parts.push(*e);
        } else if let Some(b) = filters.blob(e) {
            blobs.push((e.top_x, b));
        }
    }
    let boundary = |range: std::ops::Range<usize>, on: bool| -> (Vec<Run>, Vec<u32>) {
        if !on {
            return (Vec::new(), Vec::new());
        }
        let r = runs[range.clone()].to_vec();
        let p = range
            .map(|i| part_of[slot[comp[i] as usize] as usize])
            .collect();
        (r, p)
    };
    let (top, top_part) = boundary(first_row, top_open);
    let (bottom, bottom_part) = boundary(last_row, bottom_open);
    BandOut {
        blobs,
        parts,
        top,
        top_part,
        bottom,
        bottom_part,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detect::test_rng::Lcg;

    /// A synthetic image with dots of many sizes (some across band boundaries), long bars
    /// taller than several bands, and pseudo-random texture.
    fn scene(w: usize, h: usize) -> GrayImage<u8> {
        let mut data = vec![200u8; w * h];
        let mut rng = Lcg(12345);
        let mut rnd = || {
            let state = rng.next_u64();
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
        let mut rng = Lcg(99);
        for len in [1usize, 7, 8, 9, 17, 64, 200, 1000] {
            for run_scale in [1u64, 3, 12, 40, 150] {
                let mut class = Vec::with_capacity(len);
                let mut c = 0u8;
                while class.len() < len {
                    let state = rng.next_u64();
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

    /// The reference: per-pixel classes straight from the definition (the min / max of the
    /// pixels, and of the 2 × 2 box sums, of the `(2k + 1)²` tiles around the pixel's tile, as
    /// `f32`), a flood fill per
    /// component (4-connected) with a label per pixel, moments summed per pixel in `f64`,
    /// the same filters, ordered by (top row, left column, class, first pixel in raster order).
    fn naive_blobs<P: Pixel>(
        img: &GrayImage<P>,
        tile: usize,
        k: usize,
        min_contrast: f32,
        (min_area, min_extent, max_extent): (u32, u32, u32),
    ) -> Vec<Blob> {
        let (w, h) = (img.width(), img.height());
        let (tw, th) = (w.div_ceil(tile), h.div_ceil(tile));
        let mut tmin = vec![f32::INFINITY; tw * th];
        let mut tmax = vec![f32::NEG_INFINITY; tw * th];
        for y in 0..h {
            for x in 0..w {
                let v = img.row(y)[x].to_f32();
                let t = (y / tile) * tw + x / tile;
                tmin[t] = tmin[t].min(v);
                tmax[t] = tmax[t].max(v);
            }
        }
        // 2 × 2 box sums, indices clamped to the image, summed as (v(x, y) + v(x, y + 1)) +
        // (v(x + 1, y) + v(x + 1, y + 1)).
        let mut bmin = vec![f32::INFINITY; tw * th];
        let mut bmax = vec![f32::NEG_INFINITY; tw * th];
        for y in 0..h {
            for x in 0..w {
                let v = |xx: usize, yy: usize| img.row(yy.min(h - 1))[xx.min(w - 1)].to_f32();
                let s = (v(x, y) + v(x, y + 1)) + (v(x + 1, y) + v(x + 1, y + 1));
                let t = (y / tile) * tw + x / tile;
                bmin[t] = bmin[t].min(s);
                bmax[t] = bmax[t].max(s);
            }
        }
        let mut class = vec![0u8; w * h];
        for y in 0..h {
            for x in 0..w {
                let (tx, ty) = (x / tile, y / tile);
                let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
                let (mut blo, mut bhi) = (f32::INFINITY, f32::NEG_INFINITY);
                for yy in ty.saturating_sub(k)..=(ty + k).min(th - 1) {
                    for xx in tx.saturating_sub(k)..=(tx + k).min(tw - 1) {
                        lo = lo.min(tmin[yy * tw + xx]);
                        hi = hi.max(tmax[yy * tw + xx]);
                        blo = blo.min(bmin[yy * tw + xx]);
                        bhi = bhi.max(bmax[yy * tw + xx]);
                    }
                }
                class[y * w + x] = if bhi - blo < 4.0 * min_contrast {
                    0
                } else if img.row(y)[x].to_f32() < 0.5 * (lo + hi) {
                    2
                } else {
                    1
                };
            }
        }
        let mut seen = vec![false; w * h];
        let mut out = Vec::new();
        for start in 0..w * h {
            let c = class[start];
            if c == 0 || seen[start] {
                continue;
            }
            let mut stack = vec![start];
            seen[start] = true;
            let (mut n, mut sx, mut sy, mut sxx, mut sxy, mut syy) =
                (0f64, 0f64, 0f64, 0f64, 0f64, 0f64);
            let (mut x0, mut y0, mut x1, mut y1) = (u32::MAX, u32::MAX, 0, 0);
            while let Some(i) = stack.pop() {
                let (x, y) = (i % w, i / w);
                let (xf, yf) = (x as f64, y as f64);
                n += 1.0;
                sx += xf;
                sy += yf;
                sxx += xf * xf;
                sxy += xf * yf;
                syy += yf * yf;
                x0 = x0.min(x as u32);
                x1 = x1.max(x as u32);
                y0 = y0.min(y as u32);
                y1 = y1.max(y as u32);
                let mut push = |j: usize| {
                    if class[j] == c && !seen[j] {
                        seen[j] = true;
                        stack.push(j);
                    }
                };
                if x > 0 {
                    push(i - 1);
                }
                if x + 1 < w {
                    push(i + 1);
                }
                if y > 0 {
                    push(i - w);
                }
                if y + 1 < h {
                    push(i + w);
                }
            }
            let (wx, wy) = (x1 - x0 + 1, y1 - y0 + 1);
            if n < f64::from(min_area)
                || wx.max(wy) > max_extent
                || wx.min(wy) < min_extent
                || x0 == 0
                || y0 == 0
                || x1 as usize + 1 >= w
                || y1 as usize + 1 >= h
            {
                continue;
            }
            let (cx, cy) = (sx / n, sy / n);
            // `start` is the component's first pixel in raster order.
            out.push((
                (y0, x0, c == 2, (start % w) as u32),
                Blob {
                    dark: c == 2,
                    area: n as u32,
                    cx,
                    cy,
                    sxx: sxx / n - cx * cx,
                    sxy: sxy / n - cx * cy,
                    syy: syy / n - cy * cy,
                    x0,
                    y0,
                    x1,
                    y1,
                },
            ));
        }
        out.sort_by_key(|(key, _)| *key);
        out.into_iter().map(|(_, b)| b).collect()
    }

    /// Every field, the moments bit for bit.
    fn full_key(b: &Blob) -> (u32, u32, u32, u32, bool, u32, [u64; 5]) {
        (
            b.y0,
            b.x0,
            b.y1,
            b.x1,
            b.dark,
            b.area,
            [b.cx, b.cy, b.sxx, b.sxy, b.syy].map(f64::to_bits),
        )
    }

    /// `find_blobs_banded` with every band height in `bands` equals the naive reference.
    fn check_against_naive<P: Pixel>(
        img: &GrayImage<P>,
        min_contrast: f32,
        filters: (u32, u32, u32),
        bands: &[usize],
        what: &str,
    ) -> usize {
        let reference: Vec<_> = naive_blobs(img, 8, 2, min_contrast, filters)
            .iter()
            .map(full_key)
            .collect();
        for &band in bands {
            let got: Vec<_> = find_blobs_banded(
                img,
                8,
                2,
                min_contrast,
                filters.0,
                filters.1,
                filters.2,
                band,
            )
            .iter()
            .map(full_key)
            .collect();
            assert_eq!(
                got.len(),
                reference.len(),
                "{what}: count, band {band} rows"
            );
            for (g, r) in got.iter().zip(&reference) {
                assert_eq!(g, r, "{what}: band {band} rows");
            }
        }
        reference.len()
    }

    /// Adversarial binary shapes (dark 20 / bright 230 on a textured 180–196 background): a
    /// one-pixel-wide square spiral crossing many seams, one-pixel bridges between dots
    /// (4-connected: a diagonal contact alone does not join), combs whose teeth join only
    /// far below (components that split and merge across several seams), a ring (a bright
    /// hole inside a dark component), and shapes touching the image border.
    fn adversarial(w: usize, h: usize) -> Vec<u8> {
        let mut d = vec![128u8; w * h];
        let mut rng = Lcg(777);
        for v in d.iter_mut() {
            let state = rng.next_u64();
            *v = 180 + ((state >> 33) % 17) as u8;
        }
        let mut set = |x: usize, y: usize, v: u8| {
            if x < w && y < h {
                d[y * w + x] = v;
            }
        };
        // Square spiral, one pixel wide, gap of 2 between turns.
        let (mut x, mut y) = (60usize, 60usize);
        let mut len = 2usize;
        let dirs = [(1i64, 0i64), (0, 1), (-1, 0), (0, -1)];
        'spiral: for turn in 0..40 {
            let (dx, dy) = dirs[turn % 4];
            for _ in 0..len {
                set(x, y, 20);
                let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                if nx < 2 || ny < 2 || nx as usize >= 118 || ny as usize >= 118 {
                    break 'spiral;
                }
                (x, y) = (nx as usize, ny as usize);
            }
            if turn % 2 == 1 {
                len += 3;
            }
        }
        // Dots joined by a one-pixel vertical bridge, and a pair touching only diagonally.
        for (cx, cy) in [(150usize, 20usize), (150, 60), (190, 30)] {
            for yy in cy - 4..=cy + 4 {
                for xx in cx - 4..=cx + 4 {
                    set(xx, yy, 20);
                }
            }
        }
        for yy in 24..56 {
            set(150, yy, 20);
        }
        for i in 0..6 {
            set(200 + i, 40 + i, 230);
            set(201 + i, 40 + i, 230);
        }
        for i in 0..6 {
            set(206 - i, 60 + i, 20);
        }
        // Combs: teeth of 1 and 2 px going down from a bar, joined by a bar far below.
        for x in 130..220 {
            set(x, 80, 20);
            set(x, 160, 20);
        }
        for x in (130..220).step_by(4) {
            for yy in 80..160 {
                set(x, yy, 20);
                if x % 8 == 2 {
                    set(x + 1, yy, 20);
                }
            }
        }
        // A ring: bright hole in a dark disc.
        for yy in 170..200usize {
            for xx in 20..50usize {
                let r2 = (xx as i64 - 35).pow(2) + (yy as i64 - 185).pow(2);
                if r2 <= 196 {
                    set(xx, yy, if r2 <= 36 { 230 } else { 20 });
                }
            }
        }
        // Touching the top and the left border (dropped), and one pixel from the bottom and
        // right borders (kept).
        for yy in 0..10 {
            for xx in 225..231 {
                set(xx, yy, 20);
            }
        }
        for yy in 130..140 {
            for xx in 0..5 {
                set(xx, yy, 20);
            }
        }
        for yy in 190..h - 1 {
            for xx in 228..w - 1 {
                set(xx, yy, 20);
            }
        }
        d
    }

    #[test]
    fn integer_threshold_equals_the_f32_rule() {
        for lo in 0..=255u8 {
            for hi in lo..=255u8 {
                assert_eq!(threshold_u8(lo, hi, false), None);
                let (lf, hf) = (f32::from(lo), f32::from(hi));
                let t = threshold_u8(lo, hi, true).expect("known");
                for v in 0..=255u8 {
                    assert_eq!(
                        v < t,
                        f32::from(v) < 0.5 * (lf + hf),
                        "v {v} lo {lo} hi {hi}"
                    );
                }
            }
        }
    }

    /// Gaussian-like noise of σ ≈ 2.2 grey levels on a flat background (the simulator's is 2): its
    /// pixel range over a 40 × 40 window exceeds a contrast of 12, but the range of its 2 × 2
    /// box sums stays below 4 × 12, so the background is unknown (no noise components), while
    /// a dot of contrast 30 on it is still found whole.
    #[test]
    fn pixel_noise_does_not_make_a_flat_background_known() {
        let (w, h) = (240usize, 200usize);
        let mut rng = Lcg(31);
        let mut d: Vec<u8> = (0..w * h)
            .map(|_| {
                // Sum of 4 uniform values in 0..4: range 0..=12, σ = √5 ≈ 2.2.
                let mut s = 0u32;
                for _ in 0..4 {
                    let state = rng.next_u64();
                    s += ((state >> 33) % 4) as u32;
                }
                (100 + s) as u8
            })
            .collect();
        let img = GrayImage::new(w, h, d.clone()).expect("sizes");
        let (lo, hi) = u8::min_max(img.data());
        assert!(hi - lo >= 12.0, "noise too weak for the test: {lo}..{hi}");
        assert!(find_blobs(&img, 8, 2, 12.0, 1, 1, 1000).is_empty());
        let (cx, cy, r) = (120.0f64, 100.0f64, 6.0f64);
        for y in 0..h {
            for x in 0..w {
                if (x as f64 - cx).powi(2) + (y as f64 - cy).powi(2) <= r * r {
                    d[y * w + x] -= 30;
                }
            }
        }
        let img = GrayImage::new(w, h, d).expect("sizes");
        let blobs = find_blobs(&img, 8, 2, 12.0, 4, 2, 100);
        let dots: Vec<_> = blobs.iter().filter(|b| b.dark && b.area > 50).collect();
        assert_eq!(dots.len(), 1, "{blobs:?}");
        assert!((dots[0].cx - cx).abs() < 0.5 && (dots[0].cy - cy).abs() < 0.5);
        assert!((100..=125).contains(&dots[0].area), "area {}", dots[0].area);
        check_against_naive(&img, 12.0, (1, 1, 1000), &[1, 7, 64], "noisy dot");
    }

    #[test]
    fn labelling_equals_a_naive_flood_fill_on_u8_u16_f32_images() {
        let bands = [1, 2, 3, 7, 13, 64, 10_000];
        // Uniform noise: every grey value occurs, so pixels equal to a tile's mid-value (the
        // off-by-one cases of the integer threshold) occur too.
        let mut rng = Lcg(4242);
        let noise: Vec<u8> = (0..150 * 120)
            .map(|_| {
                let state = rng.next_u64();
                (state >> 56) as u8
            })
            .collect();
        let noise = GrayImage::new(150, 120, noise).expect("sizes");
        let n = check_against_naive(&noise, 8.0, (1, 1, 1000), &bands, "u8 noise");
        assert!(n > 500, "noise too poor: {n} blobs");
        let img = scene(300, 260);
        let u8_data = img.data().to_vec();
        for (filters, at_least) in [((1, 1, 1000), 30), ((4, 2, 40), 10), ((10, 3, 20), 5)] {
            let n = check_against_naive(&img, 12.0, filters, &bands, "u8 scene");
            assert!(n >= at_least, "scene too poor: {n} blobs");
        }
        // 16-bit: the 8-bit values scaled, plus low bits that change the f32 thresholds.
        let d16: Vec<u16> = u8_data
            .iter()
            .enumerate()
            .map(|(i, &v)| u16::from(v) * 257 + (i % 200) as u16)
            .collect();
        let img16 = GrayImage::new(300, 260, d16).expect("sizes");
        check_against_naive(&img16, 12.0, (4, 2, 40), &bands, "u16 scene");
        // f32 with fractional values and a few NaN pixels (never dark, and ignored by the
        // tile minimum and maximum).
        let df: Vec<f32> = u8_data
            .iter()
            .enumerate()
            .map(|(i, &v)| {
                if i % 997 == 5 {
                    f32::NAN
                } else {
                    f32::from(v) + (i % 7) as f32 * 0.37
                }
            })
            .collect();
        let imgf = GrayImage::new(300, 260, df).expect("sizes");
        check_against_naive(&imgf, 12.0, (4, 2, 40), &bands, "f32 scene");
    }

    #[test]
    fn labelling_equals_a_naive_flood_fill_on_adversarial_shapes() {
        let (w, h) = (240, 210);
        let d = adversarial(w, h);
        let bands = [1, 2, 3, 5, 8, 17, 64, 10_000];
        let img = GrayImage::new(w, h, d.clone()).expect("sizes");
        let n = check_against_naive(&img, 40.0, (1, 1, 1000), &bands, "u8 shapes");
        assert!(n >= 8, "shapes too few: {n}");
        // The spiral is one component, found whole whatever the band height.
        let blobs = find_blobs_banded(&img, 8, 2, 40.0, 1, 1, 1000, 3);
        assert!(
            blobs
                .iter()
                .any(|b| b.dark && b.x1 - b.x0 >= 50 && b.y1 - b.y0 >= 50 && b.area > 1000),
            "no spiral: {:?}",
            blobs
                .iter()
                .filter(|b| b.dark && b.area > 100)
                .map(|b| (b.x0, b.y0, b.x1, b.y1, b.area))
                .collect::<Vec<_>>()
        );
        // The two dots and their one-pixel bridge are one component; the one-pixel diagonal
        // is six (4-connectivity).
        assert!(blobs
            .iter()
            .any(|b| b.dark && (b.x0, b.y0, b.x1, b.y1) == (146, 16, 154, 64) && b.area == 193));
        let diagonal = blobs
            .iter()
            .filter(|b| {
                b.dark && b.area == 1 && (201..=206).contains(&b.x0) && (60..66).contains(&b.y0)
            })
            .count();
        assert_eq!(
            diagonal,
            6,
            "{:?}",
            blobs
                .iter()
                .filter(|b| b.x0 > 190 && b.x0 < 215 && b.y0 > 50 && b.y0 < 70)
                .collect::<Vec<_>>()
        );
        let imgf = GrayImage::new(w, h, d.iter().map(|&v| f32::from(v)).collect()).expect("sizes");
        check_against_naive(&imgf, 40.0, (1, 1, 1000), &bands, "f32 shapes");
        let img16 =
            GrayImage::new(w, h, d.iter().map(|&v| u16::from(v) * 257).collect()).expect("sizes");
        check_against_naive(&img16, 40.0, (1, 1, 1000), &bands, "u16 shapes");
    }

    #[test]
    fn tiny_and_flat_images() {
        // One row, one column, a flat image (every pixel unknown), sizes not multiple of 8.
        for (w, h) in [(1usize, 1usize), (5, 1), (1, 9), (3, 3), (17, 11)] {
            let d: Vec<u8> = (0..w * h)
                .map(|i| if i % 3 == 0 { 10 } else { 200 })
                .collect();
            let img = GrayImage::new(w, h, d).expect("sizes");
            check_against_naive(&img, 8.0, (1, 1, 100), &[1, 2, 4, 100], "tiny");
        }
        let flat = GrayImage::new(40, 30, vec![77u8; 1200]).expect("sizes");
        assert!(find_blobs_banded(&flat, 8, 2, 1.0, 1, 1, 100, 7).is_empty());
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

    /// The kernels to test: the plain ones, and the AVX2 ones where the CPU has AVX2.
    fn all_kernels() -> Vec<Kernels> {
        let mut k = vec![Kernels::Plain];
        if Kernels::detect() != Kernels::Plain {
            k.push(Kernels::detect());
        }
        k
    }

    /// Test images for the 8-bit kernels: uniform noise (every grey value, box sums up to
    /// 1020), the dot scene, the adversarial shapes, saturated blocks of 0 and 255, and sizes
    /// that are not multiples of the tile.
    fn u8_images() -> Vec<(&'static str, GrayImage<u8>)> {
        let mut rng = Lcg(5150);
        let mut noise = |w: usize, h: usize| -> GrayImage<u8> {
            let d = (0..w * h)
                .map(|_| {
                    let state = rng.next_u64();
                    (state >> 56) as u8
                })
                .collect();
            GrayImage::new(w, h, d).expect("sizes")
        };
        let mut blocks = vec![128u8; 90 * 70];
        for (i, v) in blocks.iter_mut().enumerate() {
            let (x, y) = (i % 90, i / 90);
            if (x / 5 + y / 7) % 3 == 0 {
                *v = 255;
            } else if (x / 3 + y / 4) % 4 == 0 {
                *v = 0;
            }
        }
        vec![
            ("noise", noise(150, 120)),
            ("noise odd", noise(61, 43)),
            ("one row", noise(37, 1)),
            ("one column", noise(1, 29)),
            ("scene", scene(300, 260)),
            (
                "shapes",
                GrayImage::new(240, 210, adversarial(240, 210)).expect("sizes"),
            ),
            ("blocks", GrayImage::new(90, 70, blocks).expect("sizes")),
        ]
    }

    /// The fused pass (thresholds computed per tile row inside the bands, a ring of tile rows
    /// reused across bands) classifies every row exactly as the two-pass reference (whole
    /// grid of thresholds, then rows), with the plain and the AVX2 kernels, whatever the band
    /// height and the order in which one job meets the bands.
    #[test]
    fn fused_classes_equal_the_two_pass_classes() {
        let mut checked = 0usize;
        for (what, img) in u8_images() {
            let (w, h) = (img.width(), img.height());
            for (tile, k) in [(8usize, 2usize), (8, 0), (3, 1), (5, 3), (16, 1)] {
                for min_contrast in [8.0f32, 12.0, 40.0, 0.0, -1.0, 255.5, f32::NAN] {
                    let (thr, tw) = tile_thresholds_u8(&img, tile, k, min_contrast);
                    let mut s = Scratch::default();
                    let reference: Vec<Vec<u8>> = (0..h)
                        .map(|y| {
                            classify_u8(&img, &thr, tw, tile, y, &mut s);
                            s.class.clone()
                        })
                        .collect();
                    for kernels in all_kernels() {
                        let p = Fused8Params::new(tile, k, min_contrast, kernels);
                        for band in [1usize, 3, 7, 13, 64, h] {
                            let bands: Vec<usize> = (0..h.div_ceil(band)).collect();
                            // Forward, backward, and every other band then the rest.
                            let orders = [
                                bands.clone(),
                                bands.iter().rev().copied().collect(),
                                bands
                                    .iter()
                                    .step_by(2)
                                    .chain(bands.iter().skip(1).step_by(2))
                                    .copied()
                                    .collect::<Vec<_>>(),
                            ];
                            for order in &orders {
                                let mut s = Scratch::default();
                                for &b in order {
                                    let rows = b * band..((b + 1) * band).min(h);
                                    for (y, want) in rows.clone().zip(&reference[rows]) {
                                        classify_fused_u8(&img, p, y, &mut s);
                                        assert_eq!(s.class.len(), w);
                                        assert!(
                                            s.class == *want,
                                            "{what}: row {y}, tile {tile}, k {k}, contrast \
                                             {min_contrast}, {kernels:?}, band {band}"
                                        );
                                        checked += 1;
                                    }
                                }
                            }
                        }
                    }
                }
            }
        }
        assert!(checked > 100_000, "{checked} rows");
    }

    /// The AVX2 kernels give the plain kernels' raw tile statistics and row classes, bit for
    /// bit (the CPU running the tests may lack AVX2: then only the plain ones are tested, by
    /// the test above).
    #[test]
    fn avx2_kernels_equal_the_plain_ones() {
        let kernels = Kernels::detect();
        if kernels == Kernels::Plain {
            eprintln!("no AVX2 on this CPU: plain kernels only");
            return;
        }
        for (what, img) in u8_images() {
            let (w, h) = (img.width(), img.height());
            for tile in [2usize, 3, 8, 16, 40] {
                let (tw, th) = (w.div_ceil(tile), h.div_ceil(tile));
                for r in 0..th {
                    let mut out = Vec::new();
                    for kern in [Kernels::Plain, kernels] {
                        let mut c = Cols8::default();
                        let (mut lo, mut hi) = (vec![0u8; tw], vec![0u8; tw]);
                        let (mut blo, mut bhi) = (vec![0i16; tw], vec![0i16; tw]);
                        match kern {
                            Kernels::Plain => tile_row_stats_body(
                                &img, tile, r, &mut c, &mut lo, &mut hi, &mut blo, &mut bhi,
                            ),
                            #[cfg(target_arch = "x86_64")]
                            Kernels::Avx2 => unsafe {
                                tile_row_stats_avx2(
                                    &img, tile, r, &mut c, &mut lo, &mut hi, &mut blo, &mut bhi,
                                )
                            },
                        }
                        out.push((lo, hi, blo, bhi));
                    }
                    assert_eq!(out[0], out[1], "{what}: tile {tile}, tile row {r}");
                    // The box sums are those of the definition (clamped 2 × 2 boxes).
                    let (_, _, blo, bhi) = &out[0];
                    for tx in 0..tw {
                        let (mut mn, mut mx) = (i16::MAX, i16::MIN);
                        for y in r * tile..((r + 1) * tile).min(h) {
                            for x in tx * tile..((tx + 1) * tile).min(w) {
                                let v = |xx: usize, yy: usize| {
                                    i16::from(img.row(yy.min(h - 1))[xx.min(w - 1)])
                                };
                                let s = v(x, y) + v(x, y + 1) + v(x + 1, y) + v(x + 1, y + 1);
                                mn = mn.min(s);
                                mx = mx.max(s);
                            }
                        }
                        assert_eq!((blo[tx], bhi[tx]), (mn, mx), "{what}: tile {tx}, {r}");
                    }
                }
            }
            let mut rng = 77u32;
            let mut next = || {
                rng = rng.wrapping_mul(1664525).wrapping_add(1013904223);
                (rng >> 24) as u8
            };
            let row: Vec<u8> = (0..w).map(|_| next()).collect();
            let thr: Vec<u8> = (0..w).map(|_| next()).collect();
            let mask: Vec<u8> = (0..w).map(|_| if next() < 128 { 3 } else { 0 }).collect();
            let (mut a, mut b) = (vec![9u8; w], vec![9u8; w]);
            classify_row_body(&row, &thr, &mask, &mut a);
            #[cfg(target_arch = "x86_64")]
            unsafe {
                classify_row_avx2(&row, &thr, &mask, &mut b)
            };
            assert_eq!(a, b, "{what}");
            for i in 0..w {
                let want = if mask[i] == 0 {
                    0
                } else if row[i] < thr[i] {
                    2
                } else {
                    1
                };
                assert_eq!(a[i], want);
            }
        }
        // Whole labelling, both kernels.
        let img = scene(400, 700);
        let plain = find_blobs_with(&img, 8, 2, 12.0, (4, 2, 40), 64, Kernels::Plain);
        let fast = find_blobs_with(&img, 8, 2, 12.0, (4, 2, 40), 64, kernels);
        assert!(plain.len() > 20);
        assert_eq!(
            plain.iter().map(full_key).collect::<Vec<_>>(),
            fast.iter().map(full_key).collect::<Vec<_>>()
        );
    }

    #[test]
    fn fold_tiles_equals_a_plain_fold() {
        let mut rng = Lcg(3);
        let (mut a, mut b) = (Vec::new(), Vec::new());
        for n in [1usize, 2, 5, 8, 9, 16, 17, 63, 64, 200] {
            let v: Vec<i16> = (0..n)
                .map(|_| {
                    let state = rng.next_u64();
                    (state >> 52) as i16 - 2048
                })
                .collect();
            for tile in [1usize, 2, 3, 5, 7, 8, 9, 16, 40] {
                let mut out = vec![0i16; n.div_ceil(tile)];
                fold_tiles(&v, tile, &mut out, &mut a, &mut b, i16::min);
                let want: Vec<i16> = v.chunks(tile).map(|c| *c.iter().min().unwrap()).collect();
                assert_eq!(out, want, "min, n {n} tile {tile}");
                fold_tiles(&v, tile, &mut out, &mut a, &mut b, i16::max);
                let want: Vec<i16> = v.chunks(tile).map(|c| *c.iter().max().unwrap()).collect();
                assert_eq!(out, want, "max, n {n} tile {tile}");
            }
        }
    }
}
