//! Errors of the least-squares engine.

use super::problem::BlockId;

/// Errors of [`crate::adjust`]: building a problem, configuring or running the solver, and
/// the statistics steps.
#[derive(Debug, thiserror::Error)]
pub enum AdjustError {
    /// A block handle does not belong to this problem.
    #[error("unknown parameter block {block:?}")]
    UnknownBlock {
        /// The offending handle.
        block: BlockId,
    },
    /// A parameter index is outside its block.
    #[error("parameter index {index} out of range for block {block:?} of size {size}")]
    ParameterIndex {
        /// The block.
        block: BlockId,
        /// The index given.
        index: usize,
        /// The block size.
        size: usize,
    },
    /// A residual's declared block sizes do not match the blocks passed.
    #[error("residual expects {expected} values in slot {slot} but block {block:?} has {found}")]
    BlockSize {
        /// Slot (position of the block in the residual's block list).
        slot: usize,
        /// The block.
        block: BlockId,
        /// What the residual expects.
        expected: usize,
        /// What the block has.
        found: usize,
    },
    /// The same block appears twice in one residual.
    #[error("block {block:?} appears twice in one residual")]
    DuplicateBlock {
        /// The block.
        block: BlockId,
    },
    /// A residual touches too many blocks or has no residual rows.
    #[error("invalid residual shape: {reason}")]
    ResidualShape {
        /// What is wrong.
        reason: String,
    },
    /// A standard deviation is not finite and positive.
    #[error("sigma {value} of residual component {index} must be finite and > 0")]
    Sigma {
        /// Component index.
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// A robust-loss scale is not finite and positive.
    #[error("loss scale {value} must be finite and > 0")]
    LossScale {
        /// The offending value.
        value: f64,
    },
    /// An option of [`super::SolverOptions`] is out of range.
    #[error("invalid solver option `{field}`: {reason}")]
    InvalidOption {
        /// Field name.
        field: &'static str,
        /// Why it is invalid.
        reason: String,
    },
    /// A residual could not be evaluated (returned `false` or non-finite values) at the
    /// initial parameters, so the problem cannot be solved.
    #[error("residual {residual} cannot be evaluated at the initial parameters")]
    InitialEvaluation {
        /// Index of the residual block.
        residual: usize,
    },
    /// Building the thread pool failed.
    #[error("cannot build a thread pool: {reason}")]
    ThreadPool {
        /// The rayon message.
        reason: String,
    },
    /// The sparse symbolic factorisation failed (out of memory).
    #[error("sparse symbolic factorisation failed: {reason}")]
    Symbolic {
        /// The faer message.
        reason: String,
    },
    /// The normal matrix is singular (datum defect or an unobserved parameter), so the
    /// covariance cannot be computed.
    #[error("normal matrix is singular: {reason}")]
    Singular {
        /// What failed.
        reason: String,
    },
    /// The problem has no redundancy (observations ≤ unknowns), so σ0 is undefined.
    #[error("no redundancy: {observations} observations, {unknowns} unknowns")]
    NoRedundancy {
        /// Number of observation components.
        observations: usize,
        /// Number of free unknowns.
        unknowns: usize,
    },
}
