//! Typed errors of the pose-graph crate.

use std::path::PathBuf;

use crate::graph::{EdgeId, NodeId};

/// Everything that can go wrong while building, reading or optimising a pose graph.
#[derive(Debug, thiserror::Error)]
pub enum PoseGraphError {
    /// A node id that was never added to the graph.
    #[error("unknown node {0}")]
    UnknownNode(NodeId),
    /// An edge id that was never added or has been removed.
    #[error("unknown or removed edge {0}")]
    UnknownEdge(EdgeId),
    /// An edge from a node to itself carries no relative information.
    #[error("edge {0} -> {0} connects a node to itself")]
    SelfLoop(NodeId),
    /// A pose, measurement or information value is NaN or infinite.
    #[error("{what} is not finite")]
    NonFinite {
        /// What was checked, e.g. "measurement of edge 3 -> 4".
        what: String,
    },
    /// An information matrix that is not symmetric positive definite.
    #[error("information matrix of {what} is not symmetric positive definite")]
    NotPositiveDefinite {
        /// What was checked, e.g. "edge 3 -> 4".
        what: String,
    },
    /// Some nodes are not connected (through edges or priors) to an anchored node, so their
    /// poses are undetermined.
    #[error(
        "the graph is disconnected: {unreachable} node(s) are not connected to an anchor \
         or prior (first: node {first})"
    )]
    Disconnected {
        /// Number of nodes not reachable from any anchored node or prior.
        unreachable: usize,
        /// The smallest unreachable node.
        first: NodeId,
    },
    /// The graph has no nodes.
    #[error("the graph has no nodes")]
    Empty,
    /// The sparse Cholesky factorisation failed (the normal equations are not positive
    /// definite, e.g. because of extreme or degenerate information matrices).
    #[error("sparse Cholesky factorisation failed: {0}")]
    Factorisation(String),
    /// A malformed line in a g2o file.
    #[error("{}:{line}: {reason}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong with the line.
        reason: String,
    },
    /// A file could not be read or written.
    #[error("{}: {error}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error (shown in the message, not chained).
        error: std::io::Error,
    },
    /// A configuration value or argument outside its valid range.
    #[error("invalid argument: {0}")]
    InvalidArgument(String),
}

/// Result type of this crate.
pub type Result<T, E = PoseGraphError> = std::result::Result<T, E>;
