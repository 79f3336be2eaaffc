//! The problem model: parameter blocks and residual blocks.

use super::datum::{validate_points, DatumDefect, InnerConstraints};
use super::error::AdjustError;
use super::loss::Loss;
use super::residual::{Distance, Prior, Residual};

/// Largest number of parameter blocks one residual may touch.
pub const MAX_BLOCKS_PER_RESIDUAL: usize = 16;

/// Typed handle of a parameter block, returned by [`Problem::add_block`] and
/// [`Problem::add_point_block`]; valid only for the problem that issued it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize)]
pub struct BlockId(pub(crate) usize);

impl BlockId {
    /// Position of the block in insertion order.
    #[must_use]
    pub fn index(self) -> usize {
        self.0
    }
}

/// Typed handle of a residual block, returned by [`Problem::add_residual`] and friends.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize)]
pub struct ResidualId(pub(crate) usize);

impl ResidualId {
    /// Position of the residual in insertion order.
    #[must_use]
    pub fn index(self) -> usize {
        self.0
    }
}

/// Role of a parameter block in the linear solver.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum BlockKind {
    /// A "point" block, eliminated by the Schur complement (each residual should touch at most
    /// one point block; a point block that shares a residual with another point block is kept
    /// in the reduced system instead).
    Point,
    /// Any other block ("camera", intrinsics, boresight, …): kept in the reduced system.
    Other,
}

/// Standard deviations of the components of a residual block (whitening r_w = r/σ).
#[derive(Clone, Debug, PartialEq)]
pub enum Sigma {
    /// σ = 1 for every component.
    Unit,
    /// One σ for every component.
    Uniform(f64),
    /// One σ per component.
    PerComponent(Vec<f64>),
}

#[derive(Debug)]
pub(crate) struct Block {
    pub values: Vec<f64>,
    pub fixed: Vec<bool>,
    pub constant: bool,
    pub kind: BlockKind,
}

pub(crate) struct ResidualBlock {
    pub func: Box<dyn Residual>,
    pub blocks: Vec<BlockId>,
    pub sizes: Vec<usize>,
    pub inv_sigma: Vec<f64>,
    pub loss: Option<Loss>,
    pub active: bool,
}

/// A sparse nonlinear least-squares problem: minimise ½Σ_i ρ_i(‖r_i(x)/σ_i‖²) over the free
/// parameters of its blocks. See the [module docs](crate::adjust).
///
/// Parameters are stored per block as `Vec<f64>`; [`crate::adjust::solve`] updates them in
/// place.
#[derive(Default)]
pub struct Problem {
    pub(crate) blocks: Vec<Block>,
    pub(crate) residuals: Vec<ResidualBlock>,
    pub(crate) datum: Option<InnerConstraints>,
}

impl std::fmt::Debug for Problem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Problem")
            .field("blocks", &self.blocks.len())
            .field("residuals", &self.residuals.len())
            .finish()
    }
}

impl Problem {
    /// An empty problem.
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    fn push_block(&mut self, values: Vec<f64>, kind: BlockKind) -> BlockId {
        let n = values.len();
        self.blocks.push(Block {
            values,
            fixed: vec![false; n],
            constant: false,
            kind,
        });
        BlockId(self.blocks.len() - 1)
    }

    /// Adds a block kept in the reduced system (camera, intrinsics, …) with initial values.
    pub fn add_block(&mut self, values: Vec<f64>) -> BlockId {
        self.push_block(values, BlockKind::Other)
    }

    /// Adds a point block (typically 3 coordinates), eliminated by the Schur complement.
    pub fn add_point_block(&mut self, values: Vec<f64>) -> BlockId {
        self.push_block(values, BlockKind::Point)
    }

    fn block(&self, b: BlockId) -> Result<&Block, AdjustError> {
        self.blocks
            .get(b.0)
            .ok_or(AdjustError::UnknownBlock { block: b })
    }

    fn block_mut(&mut self, b: BlockId) -> Result<&mut Block, AdjustError> {
        self.blocks
            .get_mut(b.0)
            .ok_or(AdjustError::UnknownBlock { block: b })
    }

    /// Number of parameter blocks.
    #[must_use]
    pub fn num_blocks(&self) -> usize {
        self.blocks.len()
    }

    /// Number of residual blocks (active or not).
    #[must_use]
    pub fn num_residual_blocks(&self) -> usize {
        self.residuals.len()
    }

    /// Current values of a block.
    ///
    /// # Errors
    /// [`AdjustError::UnknownBlock`].
    pub fn values(&self, b: BlockId) -> Result<&[f64], AdjustError> {
        Ok(&self.block(b)?.values)
    }

    /// Overwrites the values of a block (same length).
    ///
    /// # Errors
    /// [`AdjustError::UnknownBlock`], [`AdjustError::ParameterIndex`] on a length mismatch.
    pub fn set_values(&mut self, b: BlockId, v: &[f64]) -> Result<(), AdjustError> {
        let blk = self.block_mut(b)?;
        if blk.values.len() != v.len() {
            return Err(AdjustError::ParameterIndex {
                block: b,
                index: v.len(),
                size: blk.values.len(),
            });
        }
        blk.values.copy_from_slice(v);
        Ok(())
    }

    /// Kind of a block.
    ///
    /// # Errors
    /// [`AdjustError::UnknownBlock`].
    pub fn kind(&self, b: BlockId) -> Result<BlockKind, AdjustError> {
        Ok(self.block(b)?.kind)
    }

    /// Makes a whole block constant (or variable again).
    ///
    /// # Errors
    /// [`AdjustError::UnknownBlock`].
    pub fn set_constant(&mut self, b: BlockId, constant: bool) -> Result<(), AdjustError> {
        self.block_mut(b)?.constant = constant;
        Ok(())
    }

    /// Whether a block is constant.
    ///
    /// # Errors
    /// [`AdjustError::UnknownBlock`].
    pub fn is_constant(&self, b: BlockId) -> Result<bool, AdjustError> {
        Ok(self.block(b)?.constant)
    }

    /// Fixes (holds at their current values) the parameters `indices` of block `b`.
    ///
    /// # Errors
    /// [`AdjustError::UnknownBlock`], [`AdjustError::ParameterIndex`].
    pub fn fix_parameters(&mut self, b: BlockId, indices: &[usize]) -> Result<(), AdjustError> {
        self.set_fixed(b, indices, true)
    }

    /// Frees parameters fixed by [`Problem::fix_parameters`].
    ///
    /// # Errors
    /// [`AdjustError::UnknownBlock`], [`AdjustError::ParameterIndex`].
    pub fn free_parameters(&mut self, b: BlockId, indices: &[usize]) -> Result<(), AdjustError> {
        self.set_fixed(b, indices, false)
    }

    fn set_fixed(&mut self, b: BlockId, indices: &[usize], v: bool) -> Result<(), AdjustError> {
        let blk = self.block_mut(b)?;
        let size = blk.values.len();
        if let Some(&index) = indices.iter().find(|&&i| i >= size) {
            return Err(AdjustError::ParameterIndex {
                block: b,
                index,
                size,
            });
        }
        for &i in indices {
            blk.fixed[i] = v;
        }
        Ok(())
    }

    /// Whether parameter `i` of block `b` is held fixed (by fixing or a constant block).
    ///
    /// # Errors
    /// [`AdjustError::UnknownBlock`], [`AdjustError::ParameterIndex`].
    pub fn is_fixed(&self, b: BlockId, i: usize) -> Result<bool, AdjustError> {
        let blk = self.block(b)?;
        match blk.fixed.get(i) {
            Some(&f) => Ok(f || blk.constant),
            None => Err(AdjustError::ParameterIndex {
                block: b,
                index: i,
                size: blk.values.len(),
            }),
        }
    }

    /// Adds a residual block over `blocks` with the standard deviations `sigma` of its
    /// components and an optional robust loss.
    ///
    /// # Errors
    /// Unknown blocks, a block listed twice, sizes that differ from
    /// [`Residual::block_sizes`], more than [`MAX_BLOCKS_PER_RESIDUAL`] blocks, no residual
    /// component, invalid σ or loss scale.
    pub fn add_residual(
        &mut self,
        func: impl Residual + 'static,
        blocks: &[BlockId],
        sigma: Sigma,
        loss: Option<Loss>,
    ) -> Result<ResidualId, AdjustError> {
        self.add_boxed_residual(Box::new(func), blocks, sigma, loss)
    }

    /// [`Problem::add_residual`] for an already boxed residual.
    ///
    /// # Errors
    /// As [`Problem::add_residual`].
    pub fn add_boxed_residual(
        &mut self,
        func: Box<dyn Residual>,
        blocks: &[BlockId],
        sigma: Sigma,
        loss: Option<Loss>,
    ) -> Result<ResidualId, AdjustError> {
        let m = func.num_residuals();
        let sizes = func.block_sizes();
        if m == 0 || blocks.is_empty() || blocks.len() > MAX_BLOCKS_PER_RESIDUAL {
            return Err(AdjustError::ResidualShape {
                reason: format!(
                    "{m} components over {} blocks (need ≥ 1 and 1..={MAX_BLOCKS_PER_RESIDUAL})",
                    blocks.len()
                ),
            });
        }
        if sizes.len() != blocks.len() {
            return Err(AdjustError::ResidualShape {
                reason: format!(
                    "residual declares {} blocks, {} given",
                    sizes.len(),
                    blocks.len()
                ),
            });
        }
        for (slot, (&b, &n)) in blocks.iter().zip(&sizes).enumerate() {
            let found = self.block(b)?.values.len();
            if found != n {
                return Err(AdjustError::BlockSize {
                    slot,
                    block: b,
                    expected: n,
                    found,
                });
            }
            if blocks[..slot].contains(&b) {
                return Err(AdjustError::DuplicateBlock { block: b });
            }
        }
        let sig = match sigma {
            Sigma::Unit => vec![1.0; m],
            Sigma::Uniform(s) => vec![s; m],
            Sigma::PerComponent(v) => v,
        };
        if sig.len() != m {
            return Err(AdjustError::ResidualShape {
                reason: format!("{} sigmas for {m} components", sig.len()),
            });
        }
        if let Some((index, &value)) = sig
            .iter()
            .enumerate()
            .find(|(_, s)| !(s.is_finite() && **s > 0.0))
        {
            return Err(AdjustError::Sigma { index, value });
        }
        if let Some(l) = &loss {
            l.validate()?;
        }
        self.residuals.push(ResidualBlock {
            func,
            blocks: blocks.to_vec(),
            sizes,
            inv_sigma: sig.iter().map(|s| 1.0 / s).collect(),
            loss,
            active: true,
        });
        Ok(ResidualId(self.residuals.len() - 1))
    }

    /// Adds a prior (pseudo-observation) `x[indices[k]] = values[k] ± sigmas[k]` on block `b`:
    /// used for control points and weighted datum definition.
    ///
    /// # Errors
    /// Unknown block, index out of range, length mismatch, invalid σ.
    pub fn add_prior(
        &mut self,
        b: BlockId,
        indices: &[usize],
        values: &[f64],
        sigmas: &[f64],
    ) -> Result<ResidualId, AdjustError> {
        let size = self.block(b)?.values.len();
        if let Some(&index) = indices.iter().find(|&&i| i >= size) {
            return Err(AdjustError::ParameterIndex {
                block: b,
                index,
                size,
            });
        }
        if values.len() != indices.len() {
            return Err(AdjustError::ResidualShape {
                reason: format!("{} values for {} indices", values.len(), indices.len()),
            });
        }
        self.add_residual(
            Prior {
                block_size: size,
                indices: indices.to_vec(),
                values: values.to_vec(),
            },
            &[b],
            Sigma::PerComponent(sigmas.to_vec()),
            None,
        )
    }

    /// Adds a distance observation (scale bar) ‖a − b‖ = `distance` ± `sigma` between two
    /// 3-parameter blocks.
    ///
    /// # Errors
    /// As [`Problem::add_residual`].
    pub fn add_distance(
        &mut self,
        a: BlockId,
        b: BlockId,
        distance: f64,
        sigma: f64,
    ) -> Result<ResidualId, AdjustError> {
        self.add_residual(Distance { distance }, &[a, b], Sigma::Uniform(sigma), None)
    }

    /// Defines the datum of a free network by inner constraints on `points` (3-coordinate
    /// blocks, free, at least 3 not collinear): the solver and [`crate::adjust::statistics`]
    /// then return the minimum-trace solution of these points (see [`crate::adjust::datum`]).
    /// `defect` says which similarity parameters the observations leave free: 7
    /// ([`DatumDefect::Similarity`]) or 6 with the scale defined ([`DatumDefect::Rigid`]).
    ///
    /// # Errors
    /// [`AdjustError::UnknownBlock`], [`AdjustError::InvalidDatum`] for a block that is not a
    /// 3-vector or fewer than 3 points. Fixed parameters, collinear points and a defect that
    /// the observations do not have are reported by the solver.
    pub fn set_inner_constraints(
        &mut self,
        points: &[BlockId],
        defect: DatumDefect,
    ) -> Result<(), AdjustError> {
        validate_points(self, points)?;
        self.datum = Some(InnerConstraints {
            points: points.to_vec(),
            defect,
        });
        Ok(())
    }

    /// Removes the inner-constraint datum (the datum is then defined by fixings and priors).
    pub fn clear_inner_constraints(&mut self) {
        self.datum = None;
    }

    /// The inner-constraint datum, if set.
    #[must_use]
    pub fn inner_constraints(&self) -> Option<&InnerConstraints> {
        self.datum.as_ref()
    }

    /// Activates or deactivates a residual block (deactivated blocks are ignored by the
    /// solver; used by data snooping to reject observations).
    ///
    /// # Errors
    /// [`AdjustError::ResidualShape`] for an unknown id.
    pub fn set_residual_active(&mut self, r: ResidualId, active: bool) -> Result<(), AdjustError> {
        match self.residuals.get_mut(r.0) {
            Some(rb) => {
                rb.active = active;
                Ok(())
            }
            None => Err(AdjustError::ResidualShape {
                reason: format!("unknown residual {}", r.0),
            }),
        }
    }

    /// Whether a residual block is active.
    #[must_use]
    pub fn is_residual_active(&self, r: ResidualId) -> bool {
        self.residuals.get(r.0).is_some_and(|rb| rb.active)
    }

    /// The blocks a residual touches.
    #[must_use]
    pub fn residual_blocks(&self, r: ResidualId) -> Option<&[BlockId]> {
        self.residuals.get(r.0).map(|rb| rb.blocks.as_slice())
    }

    /// Evaluates the whitened residual vector r/σ (before the loss) of residual block `r` at
    /// the current parameters; `None` if it cannot be evaluated.
    #[must_use]
    pub fn whitened_residual(&self, r: ResidualId) -> Option<Vec<f64>> {
        let rb = self.residuals.get(r.0)?;
        let params: Vec<&[f64]> = rb
            .blocks
            .iter()
            .map(|b| self.blocks[b.0].values.as_slice())
            .collect();
        let mut out = vec![0.0; rb.inv_sigma.len()];
        if !rb.func.evaluate(&params, &mut out, None) {
            return None;
        }
        out.iter_mut().zip(&rb.inv_sigma).for_each(|(x, s)| *x *= s);
        out.iter().all(|x| x.is_finite()).then_some(out)
    }

    /// The cost ½Σρ(‖r/σ‖²) over active residuals at the current parameters, or `None` if a
    /// residual cannot be evaluated.
    #[must_use]
    pub fn cost(&self) -> Option<f64> {
        let mut c = 0.0;
        for (i, rb) in self.residuals.iter().enumerate() {
            if !rb.active {
                continue;
            }
            let r = self.whitened_residual(ResidualId(i))?;
            let s: f64 = r.iter().map(|x| x * x).sum();
            c += 0.5 * rb.loss.map_or(s, |l| l.evaluate(s)[0]);
        }
        Some(c)
    }
}
