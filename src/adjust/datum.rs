//! Datum by inner constraints: the free-network solution.
//!
//! # What it is
//! A network of object points observed only by relative measurements (image rays, distances)
//! has a datum defect: a similarity transformation of all points (with the cameras moved along)
//! leaves every residual unchanged — 7 parameters (3 translations, 3 rotations, 1 scale), or 6
//! when a distance observation (scale bar, [`super::Problem::add_distance`]) or a known
//! distance fixes the scale. The normal matrix N = JᵀJ then has a null space spanned by the
//! columns of G (n × d, d = 7 or 6), N·G = 0.
//!
//! The datum can be defined
//! - **by control points**: priors on point coordinates ([`super::Problem::add_prior`]) or
//!   fixed coordinates; several control points over-determine the datum and bend the shape
//!   towards the control;
//! - **by minimal constraints**: fix exactly d coordinates ([`super::Problem::fix_parameters`],
//!   e.g. X, Y, Z of one point, X, Y, Z of a second and one coordinate of a third); the shape is
//!   not affected, the σ depend on the choice;
//! - **by inner constraints** ([`super::Problem::set_inner_constraints`], this module): the
//!   constraints Eᵀ·δx = 0 with E = G restricted to the chosen network points (zero on every
//!   other parameter): no net translation, rotation (and scale) of the network points with
//!   respect to their approximate coordinates. Among all datum definitions, this one gives the
//!   **minimum trace of the covariance of the network points** (the partial minimum-trace
//!   solution; with all points chosen, the classical free-network adjustment).
//!
//! # How it is computed
//! The engine never forms the singular system. It holds d well-chosen network coordinates
//! (a minimal constraint chosen by pivoted Gram–Schmidt on the rows of G, so that the held
//! coordinates are well conditioned) and solves the reduced system as usual; then it moves the
//! solution along the null space into the inner-constraint datum with Baarda's
//! S-transformation P = I − G (EᵀG)⁻¹ Eᵀ:
//! - each Levenberg–Marquardt step δ is replaced by P·δ (J·G = 0, so the model decrease is the
//!   same; the network's centroid is preserved exactly, its orientation and scale to first
//!   order per iteration);
//! - the covariance of the minimal-constraint solution Q_min is replaced by P·Q_min·Pᵀ
//!   (non-point block dense, point blocks per point, through the Schur complement).
//!
//! The point part of G is analytic (the motion of each network point under an infinitesimal
//! similarity, about the centroid, in coordinates reduced to unit RMS radius); the part of G
//! on every other parameter (cameras, intrinsics, non-network points) is the least-squares
//! response to it, −N_RR⁻¹ N_RF G_F, obtained with the same Schur solver. The engine then
//! checks N·G ≈ 0: if a direction is not a null vector of the problem (e.g. the scale is
//! defined by a scale bar but a 7-parameter defect was declared, or the poses have priors) it
//! reports [`AdjustError::NoDatumDefect`] naming the direction.
//!
//! Datum-invariant quantities — residuals, cost, σ0, redundancy numbers, distances between
//! points (with a 6-parameter defect), shape (ratios of distances, angles) — are those of any
//! minimal-constraint solution. The redundancy counts the defect: r = n − u + d.
//!
//! # Assumptions
//! Network blocks are 3-vectors of coordinates in one Cartesian frame, with no fixed
//! parameter; at least three points, not collinear. Any other block must be determined once
//! the datum is fixed (e.g. each camera sees enough points).

use super::error::AdjustError;
use super::problem::{BlockId, BlockKind, Problem};
use super::schur::{Role, Structure, System};

/// Which similarity parameters the network leaves undetermined.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DatumDefect {
    /// 7 parameters: translation, rotation and scale (only directions and image rays).
    Similarity,
    /// 6 parameters: translation and rotation (the scale is defined, e.g. by a scale bar).
    Rigid,
}

impl DatumDefect {
    /// Number of datum parameters d (7 or 6).
    #[must_use]
    pub fn size(self) -> usize {
        match self {
            DatumDefect::Similarity => 7,
            DatumDefect::Rigid => 6,
        }
    }
}

/// Names of the datum directions, in the column order of G.
pub const DATUM_DIRECTIONS: [&str; 7] = [
    "translation x",
    "translation y",
    "translation z",
    "rotation about x",
    "rotation about y",
    "rotation about z",
    "scale",
];

/// The datum of a free network by inner constraints: see the [module docs](self).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct InnerConstraints {
    /// The network points (3-coordinate blocks) whose covariance trace is minimised.
    pub points: Vec<BlockId>,
    /// The defect: 7 (similarity) or 6 (rigid, scale defined).
    pub defect: DatumDefect,
}

/// Where a scalar unknown lives in the Schur structure.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Loc {
    /// Index into the camera (reduced-system) unknowns.
    Cam(usize),
    /// Index into the point unknowns.
    Pt(usize),
}

/// The inner-constraint datum of one solve: network coordinates and the held ones.
pub(crate) struct DatumPlan {
    blocks: Vec<usize>,
    locs: Vec<[Loc; 3]>,
    /// d = 7 or 6.
    pub d: usize,
    held: Vec<Loc>,
}

/// The null space at one linearisation point, and the projection data.
pub(crate) struct NullSpace {
    pub d: usize,
    /// Null vectors in the system's (scaled) variables: column k of the camera part is
    /// `gc[k * nc..(k + 1) * nc]`, of the point part `gp[k * np..(k + 1) * np]`.
    pub gc: Vec<f64>,
    pub gp: Vec<f64>,
    /// Rows of E (analytic G on the network coordinates, unscaled).
    pub e_rows: Vec<(Loc, [f64; 7])>,
    /// A = (EᵀG)⁻¹, d × d row-major (unscaled G).
    pub a: Vec<f64>,
}

/// Rows of the analytic G for points `x` (each 3 coordinates): per point, 3 rows of 7.
fn analytic_rows(x: &[[f64; 3]]) -> Result<Vec<[[f64; 7]; 3]>, AdjustError> {
    let n = x.len() as f64;
    let mut c = [0.0; 3];
    for p in x {
        for i in 0..3 {
            c[i] += p[i] / n;
        }
    }
    let rho = (x
        .iter()
        .map(|p| (0..3).map(|i| (p[i] - c[i]).powi(2)).sum::<f64>())
        .sum::<f64>()
        / n)
        .sqrt();
    if !(rho.is_finite() && rho > 0.0) {
        return Err(AdjustError::InvalidDatum {
            block: None,
            reason: format!("the network points have no extent (RMS radius {rho})"),
        });
    }
    Ok(x.iter()
        .map(|p| {
            let v = [
                (p[0] - c[0]) / rho,
                (p[1] - c[1]) / rho,
                (p[2] - c[2]) / rho,
            ];
            // Rotation about axis k moves the point by e_k × v.
            let rot = [[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]];
            let mut rows = [[0.0; 7]; 3];
            for (i, row) in rows.iter_mut().enumerate() {
                row[i] = 1.0;
                for k in 0..3 {
                    row[3 + k] = rot[k][i];
                }
                row[6] = v[i];
            }
            rows
        })
        .collect())
}

impl DatumPlan {
    /// Validates the inner constraints against the structure and chooses the held
    /// coordinates at the current parameters.
    pub(crate) fn new(
        problem: &Problem,
        st: &Structure,
        ic: &InnerConstraints,
    ) -> Result<Self, AdjustError> {
        let d = ic.defect.size();
        let mut blocks = Vec::with_capacity(ic.points.len());
        let mut locs = Vec::with_capacity(ic.points.len());
        for &b in &ic.points {
            let Some(blk) = problem.blocks.get(b.0) else {
                return Err(AdjustError::UnknownBlock { block: b });
            };
            let bad = |reason: &str| AdjustError::InvalidDatum {
                block: Some(b),
                reason: reason.to_string(),
            };
            if blk.values.len() != 3 {
                return Err(bad("a network point must have 3 coordinates"));
            }
            if blk.constant || blk.fixed.iter().any(|&f| f) {
                return Err(bad(
                    "a network point must be free (a fixed coordinate already defines the datum)",
                ));
            }
            let loc = match st.roles[b.0] {
                Role::Cam(k) => {
                    let o = st.cam_off[k];
                    [Loc::Cam(o), Loc::Cam(o + 1), Loc::Cam(o + 2)]
                }
                Role::Point(p) => {
                    let o = st.pt_off[p];
                    [Loc::Pt(o), Loc::Pt(o + 1), Loc::Pt(o + 2)]
                }
                Role::Const => return Err(bad("a network point must be free")),
            };
            if blocks.contains(&b.0) {
                return Err(bad("a network point is listed twice"));
            }
            blocks.push(b.0);
            locs.push(loc);
        }
        if blocks.len() < 3 {
            return Err(AdjustError::InvalidDatum {
                block: None,
                reason: format!(
                    "{} network points: inner constraints need at least 3 (not collinear)",
                    blocks.len()
                ),
            });
        }
        let x: Vec<[f64; 3]> = blocks
            .iter()
            .map(|&b| {
                let v = &problem.blocks[b].values;
                [v[0], v[1], v[2]]
            })
            .collect();
        let rows = analytic_rows(&x)?;
        // Pivoted Gram–Schmidt on the rows of G: d coordinates whose rows span the datum
        // space as well as possible.
        let mut basis: Vec<Vec<f64>> = Vec::with_capacity(d);
        let mut held = Vec::with_capacity(d);
        let mut used = vec![false; 3 * blocks.len()];
        for _ in 0..d {
            let mut best: Option<(usize, f64, Vec<f64>)> = None;
            for (idx, used_k) in used.iter().enumerate() {
                if *used_k {
                    continue;
                }
                let mut r: Vec<f64> = rows[idx / 3][idx % 3][..d].to_vec();
                for q in &basis {
                    let dot: f64 = r.iter().zip(q).map(|(a, b)| a * b).sum();
                    r.iter_mut().zip(q).for_each(|(a, b)| *a -= dot * b);
                }
                let nrm = r.iter().map(|a| a * a).sum::<f64>().sqrt();
                if best.as_ref().is_none_or(|b| nrm > b.1) {
                    best = Some((idx, nrm, r));
                }
            }
            match best {
                Some((idx, nrm, r)) if nrm > 1e-6 => {
                    used[idx] = true;
                    basis.push(r.iter().map(|a| a / nrm).collect());
                    held.push(locs[idx / 3][idx % 3]);
                }
                _ => {
                    return Err(AdjustError::InvalidDatum {
                        block: None,
                        reason: "the network points are collinear: their similarity \
                                 transformations are not all distinguishable"
                            .into(),
                    })
                }
            }
        }
        Ok(DatumPlan {
            blocks,
            locs,
            d,
            held,
        })
    }

    /// Marks the held coordinates in the structure (the linear solver keeps them at 0).
    pub(crate) fn hold(&self, st: &mut Structure) {
        for l in &self.held {
            match *l {
                Loc::Cam(i) => st.cam_held[i] = true,
                Loc::Pt(i) => st.pt_held[i] = true,
            }
        }
    }

    /// The null space G at the problem's current parameters, from the system assembled
    /// there (scaled or not). Uses `sys` as workspace (its step is overwritten; its gradient
    /// is restored).
    ///
    /// # Errors
    /// [`AdjustError::Singular`] when the problem with the held coordinates is singular,
    /// [`AdjustError::NoDatumDefect`] when a datum direction is not a null vector.
    pub(crate) fn null_space(
        &self,
        problem: &Problem,
        st: &Structure,
        sys: &mut System,
    ) -> Result<NullSpace, AdjustError> {
        let (nc, np, d) = (st.nc, st.np, self.d);
        let x: Vec<[f64; 3]> = self
            .blocks
            .iter()
            .map(|&b| {
                let v = &problem.blocks[b].values;
                [v[0], v[1], v[2]]
            })
            .collect();
        let rows = analytic_rows(&x)?;
        let mut e_rows = Vec::with_capacity(3 * rows.len());
        for (loc, r) in self.locs.iter().zip(&rows) {
            for i in 0..3 {
                e_rows.push((loc[i], r[i]));
            }
        }
        let (sc, sp) = (sys.sc.clone(), sys.sp.clone());
        let scale = |l: Loc| match l {
            Loc::Cam(i) => sc[i],
            Loc::Pt(i) => sp[i],
        };
        let saved = (sys.gc.clone(), sys.gp.clone());
        let mut gc = vec![0.0; nc * d];
        let mut gp = vec![0.0; np * d];
        let (mut yc, mut yp) = (vec![0.0; nc], vec![0.0; np]);
        let mut result = Ok(());
        for k in 0..d {
            let (mut hc, mut hp) = (vec![0.0; nc], vec![0.0; np]);
            for &(l, r) in &e_rows {
                if self.held.contains(&l) {
                    let v = r[k] / scale(l);
                    match l {
                        Loc::Cam(i) => hc[i] = v,
                        Loc::Pt(i) => hp[i] = v,
                    }
                }
            }
            // The free unknowns answer the held motion: Ñ_RR g_R = −Ñ_RF ĝ_F (the solver
            // returns −Ñ_RR⁻¹·gradient).
            sys.mul_normal(st, &hc, &hp, &mut yc, &mut yp);
            sys.gc.copy_from_slice(&yc);
            sys.gp.copy_from_slice(&yp);
            if !sys.solve(st, 0.0) {
                result = Err(AdjustError::Singular {
                    reason: "with the datum held by minimal constraints, the normal matrix \
                             is still singular: a parameter other than the datum is \
                             undetermined"
                        .into(),
                    parameters: super::covariance::diagnose(st, sys),
                });
                break;
            }
            let ck = &mut gc[k * nc..(k + 1) * nc];
            for i in 0..nc {
                ck[i] = sys.xc[i] + hc[i];
            }
            let pk = &mut gp[k * np..(k + 1) * np];
            for i in 0..np {
                pk[i] = sys.xp[i] + hp[i];
            }
            // N·g ≈ 0? Compare gᵀÑg with the energy of the held motion alone.
            sys.mul_normal(st, ck, pk, &mut yc, &mut yp);
            let energy: f64 = ck.iter().zip(&yc).map(|(a, b)| a * b).sum::<f64>()
                + pk.iter().zip(&yp).map(|(a, b)| a * b).sum::<f64>();
            sys.mul_normal(st, &hc, &hp, &mut yc, &mut yp);
            let base: f64 = hc.iter().zip(&yc).map(|(a, b)| a * b).sum::<f64>()
                + hp.iter().zip(&yp).map(|(a, b)| a * b).sum::<f64>();
            let ratio = energy / base.max(f64::MIN_POSITIVE);
            if ratio.is_nan() || ratio.abs() > 1e-6 {
                result = Err(AdjustError::NoDatumDefect {
                    direction: DATUM_DIRECTIONS[k],
                    ratio,
                });
                break;
            }
        }
        sys.gc.copy_from_slice(&saved.0);
        sys.gp.copy_from_slice(&saved.1);
        result?;
        // A = (EᵀG)⁻¹ with unscaled G.
        let mut m = nalgebra::DMatrix::<f64>::zeros(d, d);
        for &(l, r) in &e_rows {
            for k in 0..d {
                let g = match l {
                    Loc::Cam(i) => gc[k * nc + i] * sys.sc[i],
                    Loc::Pt(i) => gp[k * np + i] * sys.sp[i],
                };
                for j in 0..d {
                    m[(j, k)] += r[j] * g;
                }
            }
        }
        let inv = m.try_inverse().ok_or_else(|| AdjustError::Singular {
            reason: "EᵀG of the inner constraints is singular".into(),
            parameters: Vec::new(),
        })?;
        let a = (0..d * d).map(|i| inv[(i / d, i % d)]).collect();
        Ok(NullSpace {
            d,
            gc,
            gp,
            e_rows,
            a,
        })
    }
}

impl NullSpace {
    /// Replaces the system's (scaled) step by its S-transformation P·δ into the
    /// inner-constraint datum.
    #[allow(clippy::needless_range_loop)]
    pub(crate) fn project_step(&self, st: &Structure, sys: &mut System) {
        let (nc, np, d) = (st.nc, st.np, self.d);
        let mut b = [0.0; 7];
        for &(l, r) in &self.e_rows {
            let delta = match l {
                Loc::Cam(i) => sys.xc[i] * sys.sc[i],
                Loc::Pt(i) => sys.xp[i] * sys.sp[i],
            };
            for k in 0..d {
                b[k] += r[k] * delta;
            }
        }
        let mut alpha = [0.0; 7];
        for j in 0..d {
            alpha[j] = (0..d).map(|k| self.a[j * d + k] * b[k]).sum();
        }
        for k in 0..d {
            let ak = alpha[k];
            for i in 0..nc {
                sys.xc[i] -= self.gc[k * nc + i] * ak;
            }
            for i in 0..np {
                sys.xp[i] -= self.gp[k * np + i] * ak;
            }
        }
    }
}

/// Checks that a block list is usable as network points (existence, size, kind not
/// required): used by [`Problem::set_inner_constraints`].
pub(crate) fn validate_points(problem: &Problem, points: &[BlockId]) -> Result<(), AdjustError> {
    for &b in points {
        let blk = problem
            .blocks
            .get(b.0)
            .ok_or(AdjustError::UnknownBlock { block: b })?;
        if blk.values.len() != 3 {
            return Err(AdjustError::InvalidDatum {
                block: Some(b),
                reason: format!(
                    "a network point must have 3 coordinates, this block has {}{}",
                    blk.values.len(),
                    if blk.kind == BlockKind::Point {
                        ""
                    } else {
                        " (and is not a point block)"
                    }
                ),
            });
        }
    }
    if points.len() < 3 {
        return Err(AdjustError::InvalidDatum {
            block: None,
            reason: format!(
                "{} network points: inner constraints need at least 3 (not collinear)",
                points.len()
            ),
        });
    }
    Ok(())
}
