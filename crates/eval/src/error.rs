//! Typed errors of the evaluation functions.

/// Why a metric could not be computed from the given trajectories.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EvalError {
    /// The ground truth and the estimate do not have the same number of items.
    #[error("{what}: ground truth has {gt} items but the estimate has {est}")]
    LengthMismatch {
        /// Which inputs (e.g. "poses", "covariances").
        what: &'static str,
        /// Number of ground-truth items.
        gt: usize,
        /// Number of estimated items.
        est: usize,
    },
    /// Too few items for the metric (e.g. no poses at all).
    #[error("{what}: need at least {needed} items, got {got}")]
    TooFew {
        /// Which metric or input.
        what: &'static str,
        /// Minimum number of items.
        needed: usize,
        /// Number of items given.
        got: usize,
    },
    /// A pose, covariance or position contains NaN or infinity.
    #[error("{what} {index} is not finite")]
    NonFinite {
        /// Which input (e.g. "ground-truth pose").
        what: &'static str,
        /// 0-based index of the offending item.
        index: usize,
    },
    /// An option is out of its valid range.
    #[error("invalid option: {0}")]
    InvalidOption(String),
}

/// Result alias of this crate.
pub type Result<T, E = EvalError> = std::result::Result<T, E>;
