//! Robust loss functions ρ(s) of the squared whitened residual norm s = ‖r/σ‖².
//!
//! Conventions follow Ceres (`loss_function.h`): ρ(0) = 0, ρ'(0) = 1, and `evaluate` returns
//! [ρ(s), ρ'(s), ρ''(s)]. The cost of a residual block is ½ρ(s).
//!
//! The solver applies the loss with Ceres's *corrector* (Triggs et al., "Bundle adjustment —
//! a modern synthesis", §4.3): residual and Jacobian are rescaled so that the Gauss–Newton
//! model matches the first two derivatives of ρ. When ρ'' ≤ 0 — which is always the case for
//! [`Loss::Huber`] and [`Loss::Cauchy`] — the Triggs correction reduces, as in Ceres, to the
//! plain IRLS weight √ρ'(s) on residual and Jacobian.

use super::error::AdjustError;

/// A robust loss ρ on the squared whitened norm `s` (dimensionless, in units of σ²).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Loss {
    /// Huber: ρ(s) = s for s ≤ a², 2a√s − a² beyond. `a` in units of σ (e.g. 1.345 or 3).
    Huber {
        /// Threshold in σ units.
        a: f64,
    },
    /// Cauchy: ρ(s) = a²·ln(1 + s/a²). `a` in units of σ.
    Cauchy {
        /// Scale in σ units.
        a: f64,
    },
}

impl Loss {
    /// Checks the scale parameter.
    ///
    /// # Errors
    /// [`AdjustError::LossScale`] if the scale is not finite and positive.
    pub fn validate(&self) -> Result<(), AdjustError> {
        let a = match *self {
            Loss::Huber { a } | Loss::Cauchy { a } => a,
        };
        if a.is_finite() && a > 0.0 {
            Ok(())
        } else {
            Err(AdjustError::LossScale { value: a })
        }
    }

    /// [ρ(s), ρ'(s), ρ''(s)] at the squared whitened norm `s ≥ 0`.
    #[must_use]
    pub fn evaluate(&self, s: f64) -> [f64; 3] {
        match *self {
            Loss::Huber { a } => {
                let b = a * a;
                if s > b {
                    let r = s.sqrt();
                    let rho1 = (a / r).max(f64::MIN_POSITIVE);
                    [2.0 * a * r - b, rho1, -rho1 / (2.0 * s)]
                } else {
                    [s, 1.0, 0.0]
                }
            }
            Loss::Cauchy { a } => {
                let b = a * a;
                let c = 1.0 / b;
                let sum = 1.0 + s * c;
                let inv = 1.0 / sum;
                [b * sum.ln(), inv.max(f64::MIN_POSITIVE), -c * inv * inv]
            }
        }
    }
}

/// Ceres's corrector: scales to apply to residual and Jacobian for a loss.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Corrector {
    pub sqrt_rho1: f64,
    pub residual_scaling: f64,
    pub alpha_sq_norm: f64,
}

impl Corrector {
    /// From the squared norm `s` and [ρ, ρ', ρ''].
    pub(crate) fn new(s: f64, rho: [f64; 3]) -> Self {
        let sqrt_rho1 = rho[1].sqrt();
        if s == 0.0 || rho[2] <= 0.0 {
            return Corrector {
                sqrt_rho1,
                residual_scaling: sqrt_rho1,
                alpha_sq_norm: 0.0,
            };
        }
        let d = 1.0 + 2.0 * s * rho[2] / rho[1];
        let alpha = 1.0 - d.sqrt();
        Corrector {
            sqrt_rho1,
            residual_scaling: sqrt_rho1 / (1.0 - alpha),
            alpha_sq_norm: alpha / s,
        }
    }

    /// Corrects a row-major m × n Jacobian `j` given the (uncorrected) residual `r`.
    pub(crate) fn correct_jacobian(&self, r: &[f64], j: &mut [f64], n: usize) {
        if self.alpha_sq_norm == 0.0 {
            j.iter_mut().for_each(|x| *x *= self.sqrt_rho1);
            return;
        }
        let m = r.len();
        for c in 0..n {
            let mut rtj = 0.0;
            for i in 0..m {
                rtj += r[i] * j[i * n + c];
            }
            for i in 0..m {
                j[i * n + c] = self.sqrt_rho1 * (j[i * n + c] - self.alpha_sq_norm * r[i] * rtj);
            }
        }
    }
}
