//! Residual blocks: the [`Residual`] trait and the built-in residual types (priors, distance
//! constraints).

/// Row-major Jacobian blocks of one residual block, one per parameter block, in the order of
/// the blocks given to [`super::Problem::add_residual`].
///
/// Block `k` is an `m × n_k` row-major matrix (`m` = [`Residual::num_residuals`], `n_k` = size
/// of parameter block `k`): entry `(i, c)` is ∂r_i/∂x_c at index `i * n_k + c`. The values are
/// those of the *unwhitened* residual; the solver divides by σ itself.
#[derive(Debug)]
pub struct Jacobians<'a> {
    data: &'a mut [f64],
    sizes: &'a [usize],
    num_residuals: usize,
}

impl<'a> Jacobians<'a> {
    /// Wraps a buffer of `num_residuals * Σ sizes` values.
    ///
    /// Returns `None` if the buffer has the wrong length.
    #[must_use]
    pub fn new(data: &'a mut [f64], sizes: &'a [usize], num_residuals: usize) -> Option<Self> {
        (data.len() == num_residuals * sizes.iter().sum::<usize>()).then_some(Jacobians {
            data,
            sizes,
            num_residuals,
        })
    }

    /// Number of parameter blocks.
    #[must_use]
    pub fn num_blocks(&self) -> usize {
        self.sizes.len()
    }

    /// The row-major `m × n_k` Jacobian block `k`, or `None` if `k` is out of range.
    pub fn block_mut(&mut self, k: usize) -> Option<&mut [f64]> {
        if k >= self.sizes.len() {
            return None;
        }
        let start = self.num_residuals * self.sizes[..k].iter().sum::<usize>();
        let len = self.num_residuals * self.sizes[k];
        self.data.get_mut(start..start + len)
    }
}

/// A residual function r(x_0, …, x_{k−1}) of `m` components over `k` parameter blocks, with
/// analytic Jacobians.
///
/// The solver whitens `r` with the σ given when the residual is added (r_w = r/σ per
/// component) and minimises ½Σρ(‖r_w‖²). Implementations must be pure (same inputs, same
/// outputs) and thread-safe: residuals are evaluated in parallel.
pub trait Residual: Send + Sync {
    /// Number of residual components `m`.
    fn num_residuals(&self) -> usize;

    /// Expected size of each parameter block, in order (checked when the residual is added).
    fn block_sizes(&self) -> Vec<usize>;

    /// Evaluates the residuals into `residuals` (length `m`) and, when `jacobians` is given,
    /// all Jacobian blocks. `params[k]` holds the current values of block `k`.
    ///
    /// Returns `false` when the residual cannot be evaluated at these parameters (e.g. a point
    /// behind a camera); the solver then rejects the step (or fails at the initial point).
    fn evaluate(
        &self,
        params: &[&[f64]],
        residuals: &mut [f64],
        jacobians: Option<&mut Jacobians<'_>>,
    ) -> bool;
}

/// A prior (pseudo-observation) on some parameters of one block: `r_k = x[index_k] − value_k`.
///
/// Added by [`super::Problem::add_prior`], with one σ per prior component.
#[derive(Clone, Debug)]
pub struct Prior {
    /// Size of the block.
    pub block_size: usize,
    /// Parameter indices inside the block.
    pub indices: Vec<usize>,
    /// Observed values (same units as the parameters).
    pub values: Vec<f64>,
}

impl Residual for Prior {
    fn num_residuals(&self) -> usize {
        self.indices.len()
    }
    fn block_sizes(&self) -> Vec<usize> {
        vec![self.block_size]
    }
    fn evaluate(&self, p: &[&[f64]], r: &mut [f64], j: Option<&mut Jacobians<'_>>) -> bool {
        let Some(x) = p.first() else { return false };
        for (k, (&i, &v)) in self.indices.iter().zip(&self.values).enumerate() {
            match x.get(i) {
                Some(xi) => r[k] = xi - v,
                None => return false,
            }
        }
        if let Some(j) = j {
            if let Some(b) = j.block_mut(0) {
                b.fill(0.0);
                for (k, &i) in self.indices.iter().enumerate() {
                    b[k * self.block_size + i] = 1.0;
                }
            }
        }
        true
    }
}

/// A distance observation between two 3-vectors (scale bar): r = ‖a − b‖ − d, in the units of
/// the points. Fails to evaluate when a = b.
#[derive(Clone, Copy, Debug)]
pub struct Distance {
    /// Observed distance d.
    pub distance: f64,
}

impl Residual for Distance {
    fn num_residuals(&self) -> usize {
        1
    }
    fn block_sizes(&self) -> Vec<usize> {
        vec![3, 3]
    }
    fn evaluate(&self, p: &[&[f64]], r: &mut [f64], j: Option<&mut Jacobians<'_>>) -> bool {
        let (Some(a), Some(b)) = (p.first(), p.get(1)) else {
            return false;
        };
        let d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
        let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        if n == 0.0 || !n.is_finite() {
            return false;
        }
        r[0] = n - self.distance;
        if let Some(j) = j {
            if let Some(ja) = j.block_mut(0) {
                for c in 0..3 {
                    ja[c] = d[c] / n;
                }
            }
            if let Some(jb) = j.block_mut(1) {
                for c in 0..3 {
                    jb[c] = -d[c] / n;
                }
            }
        }
        true
    }
}
