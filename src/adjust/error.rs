//! Errors of the least-squares engine.

use super::covariance::ParamRef;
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
    #[error(
        "normal matrix is singular: {reason}{}",
        singular_parameters(parameters)
    )]
    Singular {
        /// What failed.
        reason: String,
        /// The parameters that make up the undetermined direction, largest share first
        /// (empty when not diagnosed).
        parameters: Vec<ParamRef>,
    },
    /// The inner-constraint datum cannot be used with these blocks.
    #[error("invalid inner-constraint datum{}: {reason}", block.map(|b| format!(" (block {})", b.index())).unwrap_or_default())]
    InvalidDatum {
        /// The offending block, if one.
        block: Option<BlockId>,
        /// What is wrong.
        reason: String,
    },
    /// A datum direction declared by the inner constraints is determined by the observations
    /// (not a null vector of the normal matrix), e.g. the scale with a scale bar.
    #[error("the datum direction `{direction}` is determined by the observations (relative energy {ratio:e}): declare a smaller defect (scale defined: DatumDefect::Rigid) or remove the inner constraints")]
    NoDatumDefect {
        /// The direction (`scale`, `translation x`, …).
        direction: &'static str,
        /// gᵀNg relative to the energy of the held coordinates' motion (0 for a true defect).
        ratio: f64,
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

fn singular_parameters(p: &[ParamRef]) -> String {
    if p.is_empty() {
        return String::new();
    }
    let list: Vec<String> = p
        .iter()
        .map(|q| format!("block {} parameter {}", q.block.index(), q.index))
        .collect();
    format!(" (undetermined direction: {})", list.join(", "))
}
