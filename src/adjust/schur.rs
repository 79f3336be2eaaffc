//! Block structure of the normal equations and the Schur-complement linear solver.
//!
//! Unknowns are split into *cameras* (every free non-point block, plus point blocks that share
//! a residual with another point block) and *points* (eliminated). With H = JᵀJ and g = Jᵀr in
//! Jacobi-scaled variables, the damped system
//! ```text
//! [U + μD_c   W      ] [δc]   [−g_c]
//! [Wᵀ         V + μD_p] [δp] = [−g_p]
//! ```
//! is reduced to S δc = −g_c + W V⁻¹ g_p with S = U + μD_c − W V⁻¹ Wᵀ; then
//! δp = −V⁻¹(g_p + Wᵀ δc). V is block diagonal (one small block per point, inverted by
//! Cholesky), S is stored as the lower triangle of a block-sparse CSC matrix whose pattern
//! comes from co-observation, factorised densely (faer LLT) or sparsely (faer sparse
//! Cholesky, AMD ordering; symbolic analysis once per solve, numeric factorisation per step).

// Index loops are the clearest form of these small dense kernels.
#![allow(clippy::needless_range_loop)]

use super::error::AdjustError;
use super::problem::{BlockKind, Problem};
use super::summary::LinearSolverType;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, CholeskySymbolicParams, SymbolicCholesky, SymmetricOrdering,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::{Conj, Mat, MatMut, Par, Side};
use rayon::prelude::*;

/// Role of a parameter block.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Role {
    Cam(usize),
    Point(usize),
    Const,
}

/// One block slot of one residual.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Slot {
    pub role: Role,
    /// Offset of this slot's Jacobian block in the residual's Jacobian buffer.
    pub joff: usize,
    /// Block size.
    pub n: usize,
    /// Camera–point pair (for camera slots of residuals with a point), else `usize::MAX`.
    pub pair: usize,
}

/// A pointer that may be shared between threads writing disjoint ranges.
#[derive(Clone, Copy)]
struct SyncPtr(*mut f64);
// SAFETY: only used to hand disjoint sub-slices of one buffer to parallel tasks.
unsafe impl Send for SyncPtr {}
unsafe impl Sync for SyncPtr {}
impl SyncPtr {
    /// # Safety
    /// `off..off+len` must be in bounds and not accessed by any other task concurrently.
    #[allow(clippy::mut_from_ref)]
    unsafe fn slice<'a>(self, off: usize, len: usize) -> &'a mut [f64] {
        std::slice::from_raw_parts_mut(self.0.add(off), len)
    }
}

/// Largest number of camera blocks for the dense row lookup table.
const ROW_LOOKUP_MAX: usize = 2048;

/// out (na × nb, row-major) += xᵀ y with x: m × na and y: m × nb (row-major).
#[inline(always)]
fn atb_add_fixed<const M: usize, const NA: usize, const NB: usize>(
    x: &[f64],
    y: &[f64],
    out: &mut [f64],
) {
    let (x, y, out) = (&x[..M * NA], &y[..M * NB], &mut out[..NA * NB]);
    for l in 0..M {
        for a in 0..NA {
            let xa = x[l * NA + a];
            let row = &mut out[a * NB..a * NB + NB];
            let yl = &y[l * NB..l * NB + NB];
            for b in 0..NB {
                row[b] += xa * yl[b];
            }
        }
    }
}

/// out[b] += Σ_l j[l·n + b]·r[l] for b < n: the gradient contribution Jᵀr of one residual's
/// m × n Jacobian block (row-major), each component summed over l before it is added.
#[inline]
fn jt_r_add(j: &[f64], r: &[f64], m: usize, n: usize, out: &mut [f64]) {
    for (b, o) in out.iter_mut().enumerate().take(n) {
        let mut acc = 0.0;
        for l in 0..m {
            acc += j[l * n + b] * r[l];
        }
        *o += acc;
    }
}

/// out (na × nb) += xᵀ y (dynamic sizes, with fast paths for BAL-like shapes).
#[inline]
pub(crate) fn atb_add(x: &[f64], y: &[f64], m: usize, na: usize, nb: usize, out: &mut [f64]) {
    match (m, na, nb) {
        (2, 9, 9) => atb_add_fixed::<2, 9, 9>(x, y, out),
        (2, 9, 3) => atb_add_fixed::<2, 9, 3>(x, y, out),
        (2, 3, 3) => atb_add_fixed::<2, 3, 3>(x, y, out),
        (2, 6, 3) => atb_add_fixed::<2, 6, 3>(x, y, out),
        (2, 6, 6) => atb_add_fixed::<2, 6, 6>(x, y, out),
        // Camera calibration: intrinsics (4, 5, 8, 10, 12 parameters) × pose (6) / point (3) /
        // board warp (2), with poses or points eliminated.
        (2, 12, 12) => atb_add_fixed::<2, 12, 12>(x, y, out),
        (2, 12, 6) => atb_add_fixed::<2, 12, 6>(x, y, out),
        (2, 12, 3) => atb_add_fixed::<2, 12, 3>(x, y, out),
        (2, 2, 12) => atb_add_fixed::<2, 2, 12>(x, y, out),
        (2, 2, 6) => atb_add_fixed::<2, 2, 6>(x, y, out),
        (2, 2, 2) => atb_add_fixed::<2, 2, 2>(x, y, out),
        (2, 8, 8) => atb_add_fixed::<2, 8, 8>(x, y, out),
        (2, 8, 6) => atb_add_fixed::<2, 8, 6>(x, y, out),
        (2, 8, 3) => atb_add_fixed::<2, 8, 3>(x, y, out),
        (2, 6, 8) => atb_add_fixed::<2, 6, 8>(x, y, out),
        (2, 5, 5) => atb_add_fixed::<2, 5, 5>(x, y, out),
        (2, 5, 6) => atb_add_fixed::<2, 5, 6>(x, y, out),
        (2, 6, 5) => atb_add_fixed::<2, 6, 5>(x, y, out),
        (2, 10, 10) => atb_add_fixed::<2, 10, 10>(x, y, out),
        (2, 10, 6) => atb_add_fixed::<2, 10, 6>(x, y, out),
        (2, 6, 10) => atb_add_fixed::<2, 6, 10>(x, y, out),
        _ => {
            for l in 0..m {
                for a in 0..na {
                    let xa = x[l * na + a];
                    for b in 0..nb {
                        out[a * nb + b] += xa * y[l * nb + b];
                    }
                }
            }
        }
    }
}

/// Adds (`SUB` = false) or subtracts (`SUB` = true) the product xᵀy of x: L × NI and
/// y: L × NJ (row-major) into one block of the CSC lower-triangle value array `s`: column b of
/// the block starts at `s[cp[b] + NJ − b + pref]` (`off = Some(pref)`, a block below the
/// diagonal block, rows 0..NI) or at `s[cp[b]]` (`off = None`, the diagonal block, rows
/// b..NI only). `cp` holds the column pointers of the block's NJ columns. Entry (a, b) is
/// Σ_l x[l,a]·y[l,b] summed in the order l = 0, 1, … (as in [`atb_add`]).
#[inline(always)]
fn block_update_fixed<const SUB: bool, const L: usize, const NI: usize, const NJ: usize>(
    x: &[f64],
    y: &[f64],
    s: &mut [f64],
    cp: &[usize],
    off: Option<usize>,
) {
    let (x, y, cp) = (&x[..L * NI], &y[..L * NJ], &cp[..NJ]);
    if off.is_none() && NI == NJ && NI * NJ <= 144 {
        // Diagonal block: the full product along contiguous rows (vectorised), then its
        // lower triangle.
        let mut t = [0.0; 144];
        for b in 0..NJ {
            let yb: [f64; L] = std::array::from_fn(|l| y[l * NJ + b]);
            let col = &mut t[b * NI..b * NI + NI];
            for a in 0..NI {
                let mut acc = x[a] * yb[0];
                for l in 1..L {
                    acc += x[l * NI + a] * yb[l];
                }
                col[a] = acc;
            }
        }
        for b in 0..NJ {
            let col = &mut s[cp[b]..cp[b] + NI - b];
            for (out, &acc) in col.iter_mut().zip(&t[b * NI + b..b * NI + NI]) {
                if SUB {
                    *out -= acc;
                } else {
                    *out += acc;
                }
            }
        }
        return;
    }
    for b in 0..NJ {
        let yb: [f64; L] = std::array::from_fn(|l| y[l * NJ + b]);
        let (base, a0) = match off {
            Some(pref) => (cp[b] + NJ - b + pref, 0),
            None => (cp[b], b),
        };
        let col = &mut s[base..base + NI - a0];
        for (a, out) in (a0..NI).zip(col.iter_mut()) {
            let mut acc = x[a] * yb[0];
            for l in 1..L {
                acc += x[l * NI + a] * yb[l];
            }
            if SUB {
                *out -= acc;
            } else {
                *out += acc;
            }
        }
    }
}

/// [`block_update_fixed`] with run-time sizes and fast paths for BAL-like shapes.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn block_update<const SUB: bool>(
    x: &[f64],
    y: &[f64],
    l: usize,
    ni: usize,
    nj: usize,
    s: &mut [f64],
    cp: &[usize],
    off: Option<usize>,
) {
    match (l, ni, nj) {
        (2, 9, 9) => block_update_fixed::<SUB, 2, 9, 9>(x, y, s, cp, off),
        (3, 9, 9) => block_update_fixed::<SUB, 3, 9, 9>(x, y, s, cp, off),
        (2, 6, 6) => block_update_fixed::<SUB, 2, 6, 6>(x, y, s, cp, off),
        (3, 6, 6) => block_update_fixed::<SUB, 3, 6, 6>(x, y, s, cp, off),
        // Camera calibration (U assembly): intrinsics (4, 5, 8, 10, 12 parameters), poses (6),
        // board warps (2).
        (2, 12, 12) => block_update_fixed::<SUB, 2, 12, 12>(x, y, s, cp, off),
        (2, 12, 6) => block_update_fixed::<SUB, 2, 12, 6>(x, y, s, cp, off),
        (2, 6, 12) => block_update_fixed::<SUB, 2, 6, 12>(x, y, s, cp, off),
        (2, 2, 12) => block_update_fixed::<SUB, 2, 2, 12>(x, y, s, cp, off),
        (2, 12, 2) => block_update_fixed::<SUB, 2, 12, 2>(x, y, s, cp, off),
        (2, 2, 6) => block_update_fixed::<SUB, 2, 2, 6>(x, y, s, cp, off),
        (2, 6, 2) => block_update_fixed::<SUB, 2, 6, 2>(x, y, s, cp, off),
        (2, 2, 2) => block_update_fixed::<SUB, 2, 2, 2>(x, y, s, cp, off),
        (2, 8, 8) => block_update_fixed::<SUB, 2, 8, 8>(x, y, s, cp, off),
        (2, 8, 6) => block_update_fixed::<SUB, 2, 8, 6>(x, y, s, cp, off),
        (2, 6, 8) => block_update_fixed::<SUB, 2, 6, 8>(x, y, s, cp, off),
        (2, 5, 5) => block_update_fixed::<SUB, 2, 5, 5>(x, y, s, cp, off),
        (2, 5, 6) => block_update_fixed::<SUB, 2, 5, 6>(x, y, s, cp, off),
        (2, 6, 5) => block_update_fixed::<SUB, 2, 6, 5>(x, y, s, cp, off),
        (2, 10, 10) => block_update_fixed::<SUB, 2, 10, 10>(x, y, s, cp, off),
        (2, 10, 6) => block_update_fixed::<SUB, 2, 10, 6>(x, y, s, cp, off),
        (2, 6, 10) => block_update_fixed::<SUB, 2, 6, 10>(x, y, s, cp, off),
        (2, 4, 4) => block_update_fixed::<SUB, 2, 4, 4>(x, y, s, cp, off),
        (2, 4, 6) => block_update_fixed::<SUB, 2, 4, 6>(x, y, s, cp, off),
        (2, 6, 4) => block_update_fixed::<SUB, 2, 6, 4>(x, y, s, cp, off),
        _ => {
            for b in 0..nj {
                let (base, a0) = match off {
                    Some(pref) => (cp[b] + nj - b + pref, 0),
                    None => (cp[b], b),
                };
                for a in a0..ni {
                    let mut acc = x[a] * y[b];
                    for k in 1..l {
                        acc += x[k * ni + a] * y[k * nj + b];
                    }
                    let out = &mut s[base + a - a0];
                    if SUB {
                        *out -= acc;
                    } else {
                        *out += acc;
                    }
                }
            }
        }
    }
}

/// Static structure of a problem for the Schur solver (built once per solve).
pub(crate) struct Structure {
    pub roles: Vec<Role>,
    pub cam_block: Vec<usize>,
    pub cam_off: Vec<usize>,
    pub cam_size: Vec<usize>,
    pub nc: usize,
    pub pt_block: Vec<usize>,
    pub pt_off: Vec<usize>,
    pub pt_size: Vec<usize>,
    pub np: usize,
    pub v_off: Vec<usize>,
    pub v_len: usize,
    pub pair_cam: Vec<usize>,
    pub w_off: Vec<usize>,
    pub w_len: usize,
    /// Pairs of point p: `pt_pair_start[p]..pt_pair_start[p+1]`.
    pub pt_pair_start: Vec<usize>,
    /// Active residuals (indices into the problem).
    pub active: Vec<usize>,
    /// Slots per residual (empty for inactive residuals).
    pub slots: Vec<Vec<Slot>>,
    /// Residual components per residual.
    pub m: Vec<usize>,
    /// Point residuals: CSR over points of (residual, point slot).
    pub pt_res_start: Vec<usize>,
    pub pt_res: Vec<(usize, usize)>,
    /// Camera residuals: CSR over cameras of (residual, slot).
    pub cam_res_start: Vec<usize>,
    pub cam_res: Vec<(usize, usize)>,
    /// Camera points: CSR over cameras of (point, pair).
    pub cam_pts_start: Vec<usize>,
    pub cam_pts: Vec<(usize, usize)>,
    /// Row blocks of each column block (sorted, first is the diagonal) and their prefix.
    pub col_rows: Vec<Vec<usize>>,
    pub col_pref: Vec<Vec<usize>>,
    pub col_ptr: Vec<usize>,
    /// Dense lookup `row_lookup[j * ncam + i]` = index of block i in `col_rows[j]` (or
    /// `usize::MAX`), when ncam ≤ [`ROW_LOOKUP_MAX`]; empty otherwise.
    pub row_lookup: Vec<usize>,
    pub row_idx: Vec<usize>,
    pub cam_fixed: Vec<bool>,
    pub pt_fixed: Vec<bool>,
    /// Coordinates held by the linear solver: fixed ones plus those a datum definition
    /// holds (minimal constraints of the inner-constraint datum, see `super::datum`).
    /// Held coordinates that are not fixed keep their Jacobian columns.
    pub cam_held: Vec<bool>,
    pub pt_held: Vec<bool>,
    pub num_residual_components: usize,
}

impl Structure {
    pub(crate) fn new(problem: &Problem) -> Self {
        let nb = problem.blocks.len();
        let active: Vec<usize> = (0..problem.residuals.len())
            .filter(|&i| problem.residuals[i].active)
            .collect();
        // A point block sharing a residual with another point block is kept as a camera.
        let mut demote = vec![false; nb];
        for &r in &active {
            let pts: Vec<usize> = problem.residuals[r]
                .blocks
                .iter()
                .map(|b| b.0)
                .filter(|&b| {
                    problem.blocks[b].kind == BlockKind::Point && !problem.blocks[b].constant
                })
                .collect();
            if pts.len() > 1 {
                pts.iter().for_each(|&b| demote[b] = true);
            }
        }
        let mut roles = vec![Role::Const; nb];
        let (mut cam_block, mut cam_off, mut cam_size, mut cam_fixed) =
            (vec![], vec![], vec![], vec![]);
        let (mut pt_block, mut pt_off, mut pt_size, mut pt_fixed) =
            (vec![], vec![], vec![], vec![]);
        let (mut nc, mut np) = (0, 0);
        let (mut v_off, mut v_len) = (vec![], 0);
        for (b, blk) in problem.blocks.iter().enumerate() {
            let n = blk.values.len();
            if blk.constant || n == 0 {
                continue;
            }
            if blk.kind == BlockKind::Point && !demote[b] {
                roles[b] = Role::Point(pt_block.len());
                pt_block.push(b);
                pt_off.push(np);
                pt_size.push(n);
                pt_fixed.extend_from_slice(&blk.fixed);
                v_off.push(v_len);
                v_len += n * n;
                np += n;
            } else {
                roles[b] = Role::Cam(cam_block.len());
                cam_block.push(b);
                cam_off.push(nc);
                cam_size.push(n);
                cam_fixed.extend_from_slice(&blk.fixed);
                nc += n;
            }
        }
        let ncam = cam_block.len();
        let npt = pt_block.len();
        // Residual slots and point/camera incidence.
        let mut slots = vec![Vec::new(); problem.residuals.len()];
        let mut m = vec![0; problem.residuals.len()];
        let mut pt_res_lists: Vec<Vec<(usize, usize)>> = vec![Vec::new(); npt];
        let mut cam_res_lists: Vec<Vec<(usize, usize)>> = vec![Vec::new(); ncam];
        let mut num_residual_components = 0;
        for &r in &active {
            let rb = &problem.residuals[r];
            m[r] = rb.inv_sigma.len();
            num_residual_components += m[r];
            let mut joff = 0;
            let mut sl = Vec::with_capacity(rb.blocks.len());
            for (s, (b, &n)) in rb.blocks.iter().zip(&rb.sizes).enumerate() {
                let role = roles[b.0];
                match role {
                    Role::Point(p) => pt_res_lists[p].push((r, s)),
                    Role::Cam(c) => cam_res_lists[c].push((r, s)),
                    Role::Const => {}
                }
                sl.push(Slot {
                    role,
                    joff,
                    n,
                    pair: usize::MAX,
                });
                joff += m[r] * n;
            }
            slots[r] = sl;
        }
        // Camera-point pairs, grouped by point.
        let mut pair_cam = vec![];
        let mut w_off = vec![];
        let mut w_len = 0;
        let mut pt_pair_start = vec![0];
        let mut cam_pts_lists: Vec<Vec<(usize, usize)>> = vec![Vec::new(); ncam];
        for p in 0..npt {
            let mut cams: Vec<usize> = vec![];
            for &(r, _) in &pt_res_lists[p] {
                for s in &slots[r] {
                    if let Role::Cam(c) = s.role {
                        cams.push(c);
                    }
                }
            }
            cams.sort_unstable();
            cams.dedup();
            let first = pair_cam.len();
            for &c in &cams {
                cam_pts_lists[c].push((p, pair_cam.len()));
                pair_cam.push(c);
                w_off.push(w_len);
                w_len += cam_size[c] * pt_size[p];
            }
            for &(r, _) in &pt_res_lists[p] {
                for s in slots[r].iter_mut() {
                    if let Role::Cam(c) = s.role {
                        // cams is sorted: binary search for the pair.
                        if let Ok(k) = cams.binary_search(&c) {
                            s.pair = first + k;
                        }
                    }
                }
            }
            pt_pair_start.push(pair_cam.len());
        }
        // Column row-block lists (lower triangle, i ≥ j).
        let mut col_rows: Vec<Vec<usize>> = (0..ncam).map(|j| vec![j]).collect();
        for &r in &active {
            let cams: Vec<usize> = slots[r]
                .iter()
                .filter_map(|s| match s.role {
                    Role::Cam(c) => Some(c),
                    _ => None,
                })
                .collect();
            for &a in &cams {
                for &b in &cams {
                    if a > b {
                        col_rows[b].push(a);
                    }
                }
            }
        }
        for p in 0..npt {
            let cams = &pair_cam[pt_pair_start[p]..pt_pair_start[p + 1]];
            for (k, &b) in cams.iter().enumerate() {
                for &a in &cams[k + 1..] {
                    col_rows[b].push(a);
                }
            }
        }
        let mut col_pref = Vec::with_capacity(ncam);
        for rows in col_rows.iter_mut() {
            rows[1..].sort_unstable();
            rows.dedup();
            let mut pref = vec![0; rows.len()];
            let mut acc = 0;
            for k in 1..rows.len() {
                pref[k] = acc;
                acc += cam_size[rows[k]];
            }
            col_pref.push(pref);
        }
        let mut col_ptr = vec![0];
        let mut row_idx = vec![];
        for j in 0..ncam {
            let nj = cam_size[j];
            for b in 0..nj {
                for a in b..nj {
                    row_idx.push(cam_off[j] + a);
                }
                for &i in &col_rows[j][1..] {
                    for a in 0..cam_size[i] {
                        row_idx.push(cam_off[i] + a);
                    }
                }
                col_ptr.push(row_idx.len());
            }
        }
        let csr = |lists: Vec<Vec<(usize, usize)>>| {
            let mut start = vec![0];
            let mut all = vec![];
            for l in lists {
                all.extend(l);
                start.push(all.len());
            }
            (start, all)
        };
        let (pt_res_start, pt_res) = csr(pt_res_lists);
        let (cam_res_start, cam_res) = csr(cam_res_lists);
        let (cam_pts_start, cam_pts) = csr(cam_pts_lists);
        let mut row_lookup = vec![];
        if ncam <= ROW_LOOKUP_MAX {
            row_lookup = vec![usize::MAX; ncam * ncam];
            for (j, rows) in col_rows.iter().enumerate() {
                for (k, &i) in rows.iter().enumerate() {
                    row_lookup[j * ncam + i] = k;
                }
            }
        }
        Structure {
            roles,
            cam_block,
            cam_off,
            cam_size,
            nc,
            pt_block,
            pt_off,
            pt_size,
            np,
            v_off,
            v_len,
            pair_cam,
            w_off,
            w_len,
            pt_pair_start,
            active,
            slots,
            m,
            pt_res_start,
            pt_res,
            cam_res_start,
            cam_res,
            cam_pts_start,
            cam_pts,
            col_rows,
            col_pref,
            col_ptr,
            row_lookup,
            row_idx,
            cam_held: cam_fixed.clone(),
            pt_held: pt_fixed.clone(),
            cam_fixed,
            pt_fixed,
            num_residual_components,
        }
    }

    /// Index of block `i` in `col_rows[j]`.
    #[inline]
    pub(crate) fn find_row(&self, j: usize, i: usize) -> Option<usize> {
        if i == j {
            return Some(0);
        }
        if !self.row_lookup.is_empty() {
            let k = self.row_lookup[j * self.cam_block.len() + i];
            return (k != usize::MAX).then_some(k);
        }
        self.col_rows[j][1..].binary_search(&i).ok().map(|k| k + 1)
    }

    /// Range of point `p`'s W (and E) blocks in the pair buffers.
    #[inline]
    pub(crate) fn pair_range(&self, p: usize) -> (usize, usize) {
        let at = |q: usize| self.w_off.get(q).copied().unwrap_or(self.w_len);
        (at(self.pt_pair_start[p]), at(self.pt_pair_start[p + 1]))
    }

    pub(crate) fn nnz(&self) -> usize {
        self.row_idx.len()
    }
}

/// Evaluated (whitened, loss-corrected) residuals and Jacobians, one per residual block.
pub(crate) struct Evals {
    pub r: Vec<Vec<f64>>,
    pub j: Vec<Vec<f64>>,
}

#[allow(clippy::large_enum_variant)]
enum Factor {
    Dense(Mat<f64>),
    Sparse {
        symbolic: SymbolicCholesky<usize>,
        l_values: Vec<f64>,
        mem: MemBuffer,
        pattern: SymbolicSparseColMat<usize>,
    },
}

/// Normal-equation blocks and the workspaces of the Schur solver (allocated once).
pub(crate) struct System {
    pub v: Vec<f64>,
    pub w: Vec<f64>,
    pub gp: Vec<f64>,
    pub gc: Vec<f64>,
    pub u: Vec<f64>,
    pub dc: Vec<f64>,
    pub dp: Vec<f64>,
    pub sc: Vec<f64>,
    pub sp: Vec<f64>,
    vinv: Vec<f64>,
    e: Vec<f64>,
    vg: Vec<f64>,
    s: Vec<f64>,
    rhs: Vec<f64>,
    /// Scaled step, cameras then points.
    pub xc: Vec<f64>,
    pub xp: Vec<f64>,
    factor: Factor,
    par: Par,
    pub used: LinearSolverType,
    /// One thread: the assembly and the reduction run as plain loops in memory order (residual
    /// by residual, point by point) instead of rayon tasks per camera column.
    serial: bool,
    /// Unscaled ‖g‖∞ of the last assembly.
    pub gradient_max_norm: f64,
}

/// Cholesky inverse of a small SPD n×n row-major matrix `a` into `out`; false if not PD,
/// numerically included: a pivot below 1e-13 of its diagonal entry (a rank-deficient block
/// that rounding made barely positive, e.g. a point seen by one ray).
pub(crate) fn inv_spd(a: &mut [f64], n: usize, out: &mut [f64]) -> bool {
    // In-place lower Cholesky.
    for j in 0..n {
        let ajj = a[j * n + j];
        let mut d = ajj;
        for k in 0..j {
            d -= a[j * n + k] * a[j * n + k];
        }
        if d.is_nan() || d <= 1e-13 * ajj.abs() || !d.is_finite() {
            return false;
        }
        let d = d.sqrt();
        a[j * n + j] = d;
        for i in j + 1..n {
            let mut s = a[i * n + j];
            for k in 0..j {
                s -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = s / d;
        }
    }
    // Invert L (lower) in place into out's lower part, then out = L⁻ᵀ L⁻¹.
    out.fill(0.0);
    for j in 0..n {
        out[j * n + j] = 1.0 / a[j * n + j];
        for i in j + 1..n {
            let mut s = 0.0;
            for k in j..i {
                s -= a[i * n + k] * out[k * n + j];
            }
            out[i * n + j] = s / a[i * n + i];
        }
    }
    // out currently holds Linv (lower). Compute Linvᵀ Linv.
    let mut small = [0.0; 36];
    let big: Vec<f64>;
    let linv: &[f64] = if n <= 6 {
        small[..n * n].copy_from_slice(out);
        &small[..n * n]
    } else {
        big = out.to_vec();
        &big
    };
    for i in 0..n {
        for j in 0..=i {
            let mut s = 0.0;
            for k in i..n {
                s += linv[k * n + i] * linv[k * n + j];
            }
            out[i * n + j] = s;
            out[j * n + i] = s;
        }
    }
    true
}

/// Eliminates point `p` for λ = `mu`: `vinv` = (V + μD)⁻¹ (held coordinates decoupled),
/// `vg` = V⁻¹g_p (zero on held coordinates) and `e` = the point's E = V⁻¹Wᵀ blocks (all its
/// pairs, laid out as in W). Returns `false` if the damped block is not positive definite.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn eliminate_point(
    st: &Structure,
    p: usize,
    mu: f64,
    v: &[f64],
    w: &[f64],
    gp: &[f64],
    dp: &[f64],
    vinv: &mut [f64],
    e: &mut [f64],
    vg: &mut [f64],
) -> bool {
    let n = st.pt_size[p];
    let o = st.pt_off[p];
    let mut vd = [0.0; 36];
    let mut big;
    let vd: &mut [f64] = if n <= 6 {
        &mut vd[..n * n]
    } else {
        big = vec![0.0; n * n];
        &mut big
    };
    vd.copy_from_slice(&v[st.v_off[p]..st.v_off[p] + n * n]);
    for a in 0..n {
        if st.pt_held[o + a] {
            for b in 0..n {
                vd[a * n + b] = 0.0;
                vd[b * n + a] = 0.0;
            }
            vd[a * n + a] = 1.0;
        } else {
            vd[a * n + a] += mu * dp[o + a];
        }
    }
    if !inv_spd(vd, n, vinv) {
        return false;
    }
    for a in 0..n {
        vg[a] = if st.pt_held[o + a] {
            0.0
        } else {
            (0..n).map(|b| vinv[a * n + b] * gp[o + b]).sum()
        };
    }
    let (q0, q1) = (st.pt_pair_start[p], st.pt_pair_start[p + 1]);
    let e0 = st.pair_range(p).0;
    let any_held = st.pt_held[o..o + n].iter().any(|&h| h);
    for q in q0..q1 {
        let nc = st.cam_size[st.pair_cam[q]];
        let wq = &w[st.w_off[q]..st.w_off[q] + nc * n];
        let eq = &mut e[st.w_off[q] - e0..st.w_off[q] - e0 + n * nc];
        if n == 3 && !any_held {
            // Fast path of the loop below (same sums in the same order).
            let vi: [f64; 9] = std::array::from_fn(|t| vinv[t]);
            for b in 0..nc {
                let wb = &wq[b * 3..b * 3 + 3];
                for k in 0..3 {
                    eq[k * nc + b] =
                        0.0 + vi[k * 3] * wb[0] + vi[k * 3 + 1] * wb[1] + vi[k * 3 + 2] * wb[2];
                }
            }
            continue;
        }
        for k in 0..n {
            // A held coordinate does not move: its row of E is zero (its W column need not
            // be, for coordinates held by a datum definition).
            let held = st.pt_held[o + k];
            for b in 0..nc {
                let mut acc = 0.0;
                if !held {
                    for l in 0..n {
                        acc += vinv[k * n + l] * wq[b * n + l];
                    }
                }
                eq[k * nc + b] = acc;
            }
        }
    }
    true
}

/// U (lower triangle) and g_c residual by residual, for one thread; returns ‖g_c‖∞. Every
/// entry receives the same terms in the same order (ascending residual) as in the parallel
/// per-column assembly, so both give the same result.
fn assemble_cams_serial(st: &Structure, ev: &Evals, u: &mut [f64], gc: &mut [f64]) -> f64 {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2 (checked just above).
        return unsafe { assemble_cams_serial_avx2(st, ev, u, gc) };
    }
    assemble_cams_serial_body(st, ev, u, gc)
}

/// [`assemble_cams_serial`] compiled with AVX2 enabled (no FMA: bit-identical results).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn assemble_cams_serial_avx2(
    st: &Structure,
    ev: &Evals,
    u: &mut [f64],
    gc: &mut [f64],
) -> f64 {
    assemble_cams_serial_body(st, ev, u, gc)
}

#[inline(always)]
fn assemble_cams_serial_body(st: &Structure, ev: &Evals, u: &mut [f64], gc: &mut [f64]) -> f64 {
    u.fill(0.0);
    gc.fill(0.0);
    for &r in &st.active {
        let m = st.m[r];
        let jac = &ev.j[r];
        let res = &ev.r[r];
        let slots = &st.slots[r];
        for sj in slots {
            let Role::Cam(j) = sj.role else { continue };
            let nj = sj.n;
            let c0 = st.cam_off[j];
            let jj = &jac[sj.joff..sj.joff + m * nj];
            jt_r_add(jj, res, m, nj, &mut gc[c0..c0 + nj]);
            let cp = &st.col_ptr[c0..c0 + nj];
            for t in slots {
                let Role::Cam(i) = t.role else { continue };
                if i < j {
                    continue;
                }
                let Some(k) = st.find_row(j, i) else { continue };
                let ni = t.n;
                let ji = &jac[t.joff..t.joff + m * ni];
                let off = (k != 0).then(|| st.col_pref[j][k]);
                block_update::<false>(ji, jj, m, ni, nj, u, cp, off);
            }
        }
    }
    gc.iter().fold(0.0f64, |x, g| x.max(g.abs()))
}

/// [`System::reduce_serial`] compiled with AVX2 enabled (wider vectors for the block
/// kernels; no FMA, so the results are bit-identical to the baseline build).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn reduce_serial_avx2(sys: &mut System, st: &Structure, mu: f64) -> bool {
    reduce_serial_body(sys, st, mu)
}

#[inline(always)]
fn reduce_serial_body(sys: &mut System, st: &Structure, mu: f64) -> bool {
    let System {
        v,
        w,
        gp,
        dp,
        vinv,
        e,
        vg,
        s,
        rhs,
        u,
        gc,
        dc,
        ..
    } = sys;
    s.copy_from_slice(u);
    for c in 0..st.nc {
        rhs[c] = -gc[c];
        s[st.col_ptr[c]] += mu * dc[c];
    }
    // W blocks of the current point, transposed (n × n_c each, same offsets as in W − e0),
    // so that the update kernel runs along contiguous rows.
    let mut wt: Vec<f64> = Vec::new();
    for p in 0..st.pt_block.len() {
        let n = st.pt_size[p];
        let o = st.pt_off[p];
        let (e0, e1) = st.pair_range(p);
        let ok = eliminate_point(
            st,
            p,
            mu,
            v,
            w,
            gp,
            dp,
            &mut vinv[st.v_off[p]..st.v_off[p] + n * n],
            &mut e[e0..e1],
            &mut vg[o..o + n],
        );
        if !ok {
            return false;
        }
        let (q0, q1) = (st.pt_pair_start[p], st.pt_pair_start[p + 1]);
        wt.clear();
        wt.resize(e1 - e0, 0.0);
        for q in q0..q1 {
            let nc = st.cam_size[st.pair_cam[q]];
            let wq = &w[st.w_off[q]..st.w_off[q] + nc * n];
            let tq = &mut wt[st.w_off[q] - e0..st.w_off[q] - e0 + n * nc];
            for a in 0..nc {
                for l in 0..n {
                    tq[l * nc + a] = wq[a * n + l];
                }
            }
        }
        let vgp = &vg[o..o + n];
        for qj in q0..q1 {
            let j = st.pair_cam[qj];
            let nj = st.cam_size[j];
            let c0 = st.cam_off[j];
            let wj = &w[st.w_off[qj]..st.w_off[qj] + nj * n];
            for b in 0..nj {
                let mut acc = 0.0;
                for l in 0..n {
                    acc += wj[b * n + l] * vgp[l];
                }
                rhs[c0 + b] += acc;
            }
            let ej = &e[st.w_off[qj]..st.w_off[qj] + n * nj];
            let cp = &st.col_ptr[c0..c0 + nj];
            // Pairs of a point are sorted by camera, so i ≥ j ⇔ qi ≥ qj.
            for qi in qj..q1 {
                let i = st.pair_cam[qi];
                let Some(k) = st.find_row(j, i) else { continue };
                let ni = st.cam_size[i];
                let ti = &wt[st.w_off[qi] - e0..st.w_off[qi] - e0 + n * ni];
                let off = (k != 0).then(|| st.col_pref[j][k]);
                block_update::<true>(ti, ej, n, ni, nj, s, cp, off);
            }
        }
    }
    for c in 0..st.nc {
        if st.cam_held[c] {
            let (lo, hi) = (st.col_ptr[c], st.col_ptr[c + 1]);
            s[lo..hi].fill(0.0);
            s[lo] = 1.0;
            rhs[c] = 0.0;
        }
    }
    true
}

/// Inputs of the per-column reduction of the parallel path (see [`System::reduce`]).
struct ReduceColumn<'a> {
    u: &'a [f64],
    w: &'a [f64],
    e: &'a [f64],
    vg: &'a [f64],
    gc: &'a [f64],
    dc: &'a [f64],
}

impl ReduceColumn<'_> {
    /// Column block j of S (`s` = its CSC values, from `col_ptr[cam_off[j]]`) and its
    /// right-hand side `rhs`.
    fn run(&self, st: &Structure, j: usize, mu: f64, s: &mut [f64], rhs: &mut [f64]) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            return unsafe { self.run_avx2(st, j, mu, s, rhs) };
        }
        self.run_body(st, j, mu, s, rhs);
    }

    /// [`ReduceColumn::run`] compiled with AVX2 (no FMA: bit-identical results).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn run_avx2(&self, st: &Structure, j: usize, mu: f64, s: &mut [f64], rhs: &mut [f64]) {
        self.run_body(st, j, mu, s, rhs);
    }

    #[inline(always)]
    fn run_body(&self, st: &Structure, j: usize, mu: f64, s: &mut [f64], rhs: &mut [f64]) {
        let ReduceColumn {
            u,
            w,
            e,
            vg,
            gc,
            dc,
        } = *self;
        let nj = st.cam_size[j];
        let c0 = st.cam_off[j];
        let (lo, hi) = (st.col_ptr[c0], st.col_ptr[c0 + nj]);
        s.copy_from_slice(&u[lo..hi]);
        for b in 0..nj {
            rhs[b] = -gc[c0 + b];
            s[st.col_ptr[c0 + b] - lo] += mu * dc[c0 + b];
        }
        // Column pointers relative to `s`.
        let cp: Vec<usize> = st.col_ptr[c0..c0 + nj].iter().map(|&x| x - lo).collect();
        // W_i transposed (n × n_i), so that the kernel runs along contiguous rows.
        let mut wt: Vec<f64> = Vec::with_capacity(36);
        for &(p, qj) in &st.cam_pts[st.cam_pts_start[j]..st.cam_pts_start[j + 1]] {
            let n = st.pt_size[p];
            let o = st.pt_off[p];
            let wj = &w[st.w_off[qj]..st.w_off[qj] + nj * n];
            for b in 0..nj {
                let mut acc = 0.0;
                for l in 0..n {
                    acc += wj[b * n + l] * vg[o + l];
                }
                rhs[b] += acc;
            }
            let ej = &e[st.w_off[qj]..st.w_off[qj] + n * nj];
            // Pairs of a point are sorted by camera, so i ≥ j ⇔ qi ≥ qj.
            for qi in qj..st.pt_pair_start[p + 1] {
                let i = st.pair_cam[qi];
                let Some(k) = st.find_row(j, i) else { continue };
                let ni = st.cam_size[i];
                let wi = &w[st.w_off[qi]..st.w_off[qi] + ni * n];
                wt.clear();
                wt.resize(n * ni, 0.0);
                for a in 0..ni {
                    for l in 0..n {
                        wt[l * ni + a] = wi[a * n + l];
                    }
                }
                let off = (k != 0).then(|| st.col_pref[j][k]);
                block_update::<true>(&wt, ej, n, ni, nj, s, &cp, off);
            }
        }
        for b in 0..nj {
            if st.cam_held[c0 + b] {
                let base = st.col_ptr[c0 + b] - lo;
                let end = st.col_ptr[c0 + b + 1] - lo;
                s[base..end].fill(0.0);
                s[base] = 1.0;
                rhs[b] = 0.0;
            }
        }
    }
}

/// Column block j of U (`u` = its CSC values, from `col_ptr[cam_off[j]]`) and its g_c
/// range `gc`, for the parallel path; returns max |g_c| over the block.
fn assemble_cam_column(st: &Structure, ev: &Evals, j: usize, u: &mut [f64], gc: &mut [f64]) -> f64 {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2 (checked just above).
        return unsafe { assemble_cam_column_avx2(st, ev, j, u, gc) };
    }
    assemble_cam_column_body(st, ev, j, u, gc)
}

/// [`assemble_cam_column`] compiled with AVX2 (no FMA: bit-identical results).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn assemble_cam_column_avx2(
    st: &Structure,
    ev: &Evals,
    j: usize,
    u: &mut [f64],
    gc: &mut [f64],
) -> f64 {
    assemble_cam_column_body(st, ev, j, u, gc)
}

#[inline(always)]
fn assemble_cam_column_body(
    st: &Structure,
    ev: &Evals,
    j: usize,
    u: &mut [f64],
    gc: &mut [f64],
) -> f64 {
    let nj = st.cam_size[j];
    let c0 = st.cam_off[j];
    let lo = st.col_ptr[c0];
    u.fill(0.0);
    gc.fill(0.0);
    // Column pointers relative to `u`.
    let cp: Vec<usize> = st.col_ptr[c0..c0 + nj].iter().map(|&x| x - lo).collect();
    for &(r, s) in &st.cam_res[st.cam_res_start[j]..st.cam_res_start[j + 1]] {
        let m = st.m[r];
        let jac = &ev.j[r];
        let res = &ev.r[r];
        let sj = st.slots[r][s];
        let jj = &jac[sj.joff..sj.joff + m * nj];
        jt_r_add(jj, res, m, nj, gc);
        for t in &st.slots[r] {
            let Role::Cam(i) = t.role else { continue };
            if i < j {
                continue;
            }
            let Some(k) = st.find_row(j, i) else { continue };
            let ni = t.n;
            let ji = &jac[t.joff..t.joff + m * ni];
            let off = (k != 0).then(|| st.col_pref[j][k]);
            block_update::<false>(ji, jj, m, ni, nj, u, &cp, off);
        }
    }
    gc.iter().fold(0.0f64, |x, g| x.max(g.abs()))
}

impl System {
    pub(crate) fn new(
        st: &Structure,
        kind: LinearSolverType,
        dense_max: usize,
        threads: usize,
    ) -> Result<Self, AdjustError> {
        let used = match kind {
            LinearSolverType::Auto => {
                if st.nc <= dense_max {
                    LinearSolverType::DenseSchur
                } else {
                    LinearSolverType::SparseSchur
                }
            }
            k => k,
        };
        let par = if threads > 1 {
            Par::rayon(threads)
        } else {
            Par::Seq
        };
        let factor = if used == LinearSolverType::DenseSchur {
            Factor::Dense(Mat::zeros(st.nc, st.nc))
        } else {
            let pattern = SymbolicSparseColMat::new_checked(
                st.nc,
                st.nc,
                st.col_ptr.clone(),
                None,
                st.row_idx.clone(),
            );
            let symbolic = factorize_symbolic_cholesky(
                pattern.as_ref(),
                Side::Lower,
                SymmetricOrdering::Amd,
                CholeskySymbolicParams::default(),
            )
            .map_err(|e| AdjustError::Symbolic {
                reason: format!("{e:?}"),
            })?;
            let req = symbolic
                .factorize_numeric_llt_scratch::<f64>(par, Default::default())
                .or(symbolic.solve_in_place_scratch::<f64>(1, par));
            let mem = MemBuffer::try_new(req).map_err(|e| AdjustError::Symbolic {
                reason: format!("{e:?}"),
            })?;
            Factor::Sparse {
                l_values: vec![0.0; symbolic.len_val()],
                symbolic,
                mem,
                pattern,
            }
        };
        let e_len: usize = st.w_len;
        Ok(System {
            v: vec![0.0; st.v_len],
            w: vec![0.0; st.w_len],
            gp: vec![0.0; st.np],
            gc: vec![0.0; st.nc],
            u: vec![0.0; st.nnz()],
            dc: vec![0.0; st.nc],
            dp: vec![0.0; st.np],
            sc: vec![1.0; st.nc],
            sp: vec![1.0; st.np],
            vinv: vec![0.0; st.v_len],
            e: vec![0.0; e_len],
            vg: vec![0.0; st.np],
            s: vec![0.0; st.nnz()],
            rhs: vec![0.0; st.nc],
            xc: vec![0.0; st.nc],
            xp: vec![0.0; st.np],
            factor,
            par,
            used,
            serial: threads <= 1,
            gradient_max_norm: 0.0,
        })
    }

    /// Builds U, W, V, g from the evaluated Jacobians, applies Jacobi scaling (if `scale`)
    /// and the LM diagonal clamp.
    pub(crate) fn assemble(
        &mut self,
        st: &Structure,
        ev: &Evals,
        scale: bool,
        dmin: f64,
        dmax: f64,
    ) {
        let uptr = SyncPtr(self.u.as_mut_ptr());
        let gcptr = SyncPtr(self.gc.as_mut_ptr());
        // Cameras: U (lower) and g_c, per column block (disjoint column ranges).
        let gmax_c = if self.serial {
            assemble_cams_serial(st, ev, &mut self.u, &mut self.gc)
        } else {
            (0..st.cam_block.len())
                .into_par_iter()
                .map(|j| {
                    let nj = st.cam_size[j];
                    let c0 = st.cam_off[j];
                    let (lo, hi) = (st.col_ptr[c0], st.col_ptr[c0 + nj]);
                    // SAFETY: column block j owns u[lo..hi] and gc[c0..c0+nj].
                    let u = unsafe { uptr.slice(lo, hi - lo) };
                    let gc = unsafe { gcptr.slice(c0, nj) };
                    assemble_cam_column(st, ev, j, u, gc)
                })
                .reduce(|| 0.0, f64::max)
        };
        // Camera scaling.
        for c in 0..st.nc {
            let d = self.u[st.col_ptr[c]];
            self.sc[c] = if scale {
                1.0 / (1.0 + d.max(0.0).sqrt())
            } else {
                1.0
            };
        }
        let sc = &self.sc;
        // Scale U and g_c.
        {
            let rows = &st.row_idx;
            let cp = &st.col_ptr;
            let uptr = SyncPtr(self.u.as_mut_ptr());
            (0..st.nc).into_par_iter().for_each(|c| {
                // SAFETY: column c owns u[cp[c]..cp[c+1]].
                let u = unsafe { uptr.slice(cp[c], cp[c + 1] - cp[c]) };
                for (x, &r) in u.iter_mut().zip(&rows[cp[c]..cp[c + 1]]) {
                    *x *= sc[r] * sc[c];
                }
            });
            for c in 0..st.nc {
                self.gc[c] *= sc[c];
                let d = self.u[st.col_ptr[c]];
                self.dc[c] = d.clamp(dmin, dmax);
            }
        }
        // Points: V, W, g_p, scaling.
        let vptr = SyncPtr(self.v.as_mut_ptr());
        let wptr = SyncPtr(self.w.as_mut_ptr());
        let gpptr = SyncPtr(self.gp.as_mut_ptr());
        let spptr = SyncPtr(self.sp.as_mut_ptr());
        let dpptr = SyncPtr(self.dp.as_mut_ptr());
        let gmax_p = (0..st.pt_block.len())
            .into_par_iter()
            .map(|p| {
                let n = st.pt_size[p];
                let o = st.pt_off[p];
                let (q0, q1) = (st.pt_pair_start[p], st.pt_pair_start[p + 1]);
                // SAFETY: point p owns its V block, its pairs' W blocks and its g_p range.
                let v = unsafe { vptr.slice(st.v_off[p], n * n) };
                let gp = unsafe { gpptr.slice(o, n) };
                let spv = unsafe { spptr.slice(o, n) };
                let dpv = unsafe { dpptr.slice(o, n) };
                let wend = if q1 < st.w_off.len() {
                    st.w_off[q1]
                } else {
                    st.w_len
                };
                let wstart = if q0 < st.w_off.len() {
                    st.w_off[q0]
                } else {
                    st.w_len
                };
                let w = unsafe { wptr.slice(wstart, wend - wstart) };
                v.fill(0.0);
                gp.fill(0.0);
                w.fill(0.0);
                for &(r, s) in &st.pt_res[st.pt_res_start[p]..st.pt_res_start[p + 1]] {
                    let m = st.m[r];
                    let jac = &ev.j[r];
                    let res = &ev.r[r];
                    let sp = st.slots[r][s];
                    let jp = &jac[sp.joff..sp.joff + m * n];
                    jt_r_add(jp, res, m, n, gp);
                    atb_add(jp, jp, m, n, n, v);
                    for t in &st.slots[r] {
                        let Role::Cam(_) = t.role else { continue };
                        let nc = t.n;
                        let jc = &jac[t.joff..t.joff + m * nc];
                        let wq = &mut w[st.w_off[t.pair] - wstart..][..nc * n];
                        atb_add(jc, jp, m, nc, n, wq);
                    }
                }
                let gmax = gp.iter().fold(0.0f64, |x, g| x.max(g.abs()));
                for a in 0..n {
                    spv[a] = if scale {
                        1.0 / (1.0 + v[a * n + a].max(0.0).sqrt())
                    } else {
                        1.0
                    };
                }
                for a in 0..n {
                    gp[a] *= spv[a];
                    for b in 0..n {
                        v[a * n + b] *= spv[a] * spv[b];
                    }
                    dpv[a] = v[a * n + a].clamp(dmin, dmax);
                }
                for q in q0..q1 {
                    let c = st.pair_cam[q];
                    let nc = st.cam_size[c];
                    let co = st.cam_off[c];
                    let wq = &mut w[st.w_off[q] - wstart..][..nc * n];
                    for a in 0..nc {
                        for b in 0..n {
                            wq[a * n + b] *= sc[co + a] * spv[b];
                        }
                    }
                }
                gmax
            })
            .reduce(|| 0.0, f64::max);
        self.gradient_max_norm = gmax_c.max(gmax_p);
    }

    /// Solves the damped system for λ = `mu`; the scaled step is left in `xc`, `xp`.
    /// Returns `false` if a factorisation failed (not positive definite).
    pub(crate) fn solve(&mut self, st: &Structure, mu: f64) -> bool {
        if !self.reduce(st, mu) {
            return false;
        }
        self.xc.copy_from_slice(&self.rhs);
        if st.nc > 0 && !self.factor_and_solve(st) {
            return false;
        }
        self.back_substitute(st)
    }

    /// Eliminates the points for λ = `mu`: V⁻¹, E = V⁻¹Wᵀ, and the reduced system S with its
    /// right-hand side. Returns `false` if a point block is not positive definite.
    pub(crate) fn reduce(&mut self, st: &Structure, mu: f64) -> bool {
        if self.serial {
            if !self.reduce_serial(st, mu) {
                return false;
            }
            self.zero_held_rows(st);
            return true;
        }
        // Points: (V + μD)⁻¹, E = V⁻¹Wᵀ, V⁻¹g.
        let vinvp = SyncPtr(self.vinv.as_mut_ptr());
        let ep = SyncPtr(self.e.as_mut_ptr());
        let vgp = SyncPtr(self.vg.as_mut_ptr());
        let (v, w, gp, dp) = (&self.v, &self.w, &self.gp, &self.dp);
        let ok = (0..st.pt_block.len()).into_par_iter().all(|p| {
            let n = st.pt_size[p];
            let o = st.pt_off[p];
            let (e0, e1) = st.pair_range(p);
            // SAFETY: point p owns its V⁻¹ block, its pairs' E blocks and its vg range.
            let vinv = unsafe { vinvp.slice(st.v_off[p], n * n) };
            let vg = unsafe { vgp.slice(o, n) };
            let e = unsafe { ep.slice(e0, e1 - e0) };
            eliminate_point(st, p, mu, v, w, gp, dp, vinv, e, vg)
        });
        if !ok {
            return false;
        }
        // Cameras: S and the reduced right-hand side, per column block.
        let sptr = SyncPtr(self.s.as_mut_ptr());
        let rptr = SyncPtr(self.rhs.as_mut_ptr());
        let (u, e, vg, gc, dc, w) = (&self.u, &self.e, &self.vg, &self.gc, &self.dc, &self.w);
        (0..st.cam_block.len()).into_par_iter().for_each(|j| {
            let nj = st.cam_size[j];
            let c0 = st.cam_off[j];
            let (lo, hi) = (st.col_ptr[c0], st.col_ptr[c0 + nj]);
            // SAFETY: column block j owns s[lo..hi] and rhs[c0..c0+nj].
            let s = unsafe { sptr.slice(lo, hi - lo) };
            let rhs = unsafe { rptr.slice(c0, nj) };
            let col = ReduceColumn {
                u,
                w,
                e,
                vg,
                gc,
                dc,
            };
            col.run(st, j, mu, s, rhs);
        });
        self.zero_held_rows(st);
        true
    }

    /// Held camera rows inside other columns of S: zeroed (their own columns are already
    /// unit columns).
    fn zero_held_rows(&mut self, st: &Structure) {
        if st.cam_held.iter().any(|&f| f) {
            for c in 0..st.nc {
                for k in st.col_ptr[c] + 1..st.col_ptr[c + 1] {
                    if st.cam_held[st.row_idx[k]] {
                        self.s[k] = 0.0;
                    }
                }
            }
        }
    }

    /// [`System::reduce`] for one thread: point by point, each point's elimination followed
    /// at once by its S and right-hand-side updates (while its W and E blocks are in cache).
    /// Every entry of S receives the same terms in the same order (ascending point) as in
    /// the parallel per-column reduction.
    fn reduce_serial(&mut self, st: &Structure, mu: f64) -> bool {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            return unsafe { reduce_serial_avx2(self, st, mu) };
        }
        reduce_serial_body(self, st, mu)
    }

    /// Back-substitution after the reduced solve: δp = −V⁻¹g_p − E δc.
    fn back_substitute(&mut self, st: &Structure) -> bool {
        let xpp = SyncPtr(self.xp.as_mut_ptr());
        let (e, vg, xc) = (&self.e, &self.vg, &self.xc);
        (0..st.pt_block.len()).into_par_iter().for_each(|p| {
            let n = st.pt_size[p];
            let o = st.pt_off[p];
            // SAFETY: point p owns xp[o..o+n].
            let xp = unsafe { xpp.slice(o, n) };
            for a in 0..n {
                xp[a] = -vg[o + a];
            }
            for q in st.pt_pair_start[p]..st.pt_pair_start[p + 1] {
                let c = st.pair_cam[q];
                let nc = st.cam_size[c];
                let co = st.cam_off[c];
                let eq = &e[st.w_off[q]..st.w_off[q] + n * nc];
                for a in 0..n {
                    let mut acc = 0.0;
                    for b in 0..nc {
                        acc += eq[a * nc + b] * xc[co + b];
                    }
                    xp[a] -= acc;
                }
            }
        });
        self.xc.iter().chain(&self.xp).all(|x| x.is_finite())
    }

    fn factor_and_solve(&mut self, st: &Structure) -> bool {
        let nc = st.nc;
        match &mut self.factor {
            Factor::Dense(m) => {
                for c in 0..nc {
                    for k in st.col_ptr[c]..st.col_ptr[c + 1] {
                        let r = st.row_idx[k];
                        m[(r, c)] = self.s[k];
                        m[(c, r)] = self.s[k];
                    }
                }
                let Ok(llt) = m.llt(Side::Lower) else {
                    return false;
                };
                let mut x = MatMut::from_column_major_slice_mut(&mut self.xc, nc, 1);
                use faer::linalg::solvers::SolveCore;
                llt.solve_in_place_with_conj(Conj::No, x.as_mut());
                true
            }
            Factor::Sparse {
                symbolic,
                l_values,
                mem,
                pattern,
            } => {
                let a = SparseColMatRef::new(pattern.as_ref(), &self.s);
                let stack = MemStack::new(mem);
                let Ok(llt) = symbolic.factorize_numeric_llt(
                    l_values,
                    a,
                    Side::Lower,
                    Default::default(),
                    self.par,
                    stack,
                    Default::default(),
                ) else {
                    return false;
                };
                let x = MatMut::from_column_major_slice_mut(&mut self.xc, nc, 1);
                llt.solve_in_place_with_conj(Conj::No, x, self.par, MemStack::new(mem));
                true
            }
        }
    }

    /// The undamped scaled reduced matrix S(μ=0) as a dense symmetric matrix, after a call to
    /// [`System::solve`] with `mu = 0`.
    pub(crate) fn dense_s(&self, st: &Structure) -> Mat<f64> {
        let mut m = Mat::zeros(st.nc, st.nc);
        for c in 0..st.nc {
            for k in st.col_ptr[c]..st.col_ptr[c + 1] {
                let r = st.row_idx[k];
                m[(r, c)] = self.s[k];
                m[(c, r)] = self.s[k];
            }
        }
        m
    }

    /// (V + μD)⁻¹ block of point p (scaled), valid after [`System::solve`].
    pub(crate) fn vinv(&self, st: &Structure, p: usize) -> &[f64] {
        let n = st.pt_size[p];
        &self.vinv[st.v_off[p]..st.v_off[p] + n * n]
    }
}

impl System {
    /// E block of pair q given its sizes (n_p × n_c row-major, unscaled when assembled with
    /// scaling off), valid after [`System::solve`].
    pub(crate) fn e_of(&self, st: &Structure, q: usize, np: usize, nc: usize) -> &[f64] {
        &self.e[st.w_off[q]..st.w_off[q] + np * nc]
    }
}

impl System {
    /// y = Ñ x with Ñ the undamped (scaled) normal matrix of the last [`System::assemble`]:
    /// `yc = U xc + W xp`, `yp = Wᵀ xc + V xp`.
    pub(crate) fn mul_normal(
        &self,
        st: &Structure,
        xc: &[f64],
        xp: &[f64],
        yc: &mut [f64],
        yp: &mut [f64],
    ) {
        yc.fill(0.0);
        yp.fill(0.0);
        for c in 0..st.nc {
            for k in st.col_ptr[c]..st.col_ptr[c + 1] {
                let r = st.row_idx[k];
                yc[r] += self.u[k] * xc[c];
                if r != c {
                    yc[c] += self.u[k] * xc[r];
                }
            }
        }
        for p in 0..st.pt_block.len() {
            let n = st.pt_size[p];
            let o = st.pt_off[p];
            let v = &self.v[st.v_off[p]..st.v_off[p] + n * n];
            for a in 0..n {
                yp[o + a] += (0..n).map(|b| v[a * n + b] * xp[o + b]).sum::<f64>();
            }
            for q in st.pt_pair_start[p]..st.pt_pair_start[p + 1] {
                let c = st.pair_cam[q];
                let (ncs, co) = (st.cam_size[c], st.cam_off[c]);
                let wq = &self.w[st.w_off[q]..st.w_off[q] + ncs * n];
                for a in 0..ncs {
                    for b in 0..n {
                        yc[co + a] += wq[a * n + b] * xp[o + b];
                        yp[o + b] += wq[a * n + b] * xc[co + a];
                    }
                }
            }
        }
    }
}
