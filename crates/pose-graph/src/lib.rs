#![warn(missing_docs)]
//! Sparse SE(2) pose-graph optimisation and the loop-closure index.
//!
//! * [`PoseGraph`]: nodes (`T_w_i`, metres / radians), between edges `T_i_j` with 3x3
//!   information, anchor and priors, edge kinds and ids ([`EdgeKind`], [`EdgeId`]).
//! * [`PoseGraph::optimise`]: Gauss-Newton or Levenberg-Marquardt with analytic Jacobians,
//!   block-sparse normal equations assembled in place and faer's sparse Cholesky (block AMD
//!   ordering and symbolic analysis once, reused across iterations and incremental updates).
//! * Robustness: [`RobustKernel`] (Huber, Cauchy, DCS) and
//!   [`PoseGraph::optimise_rejecting_outliers`] (DCS solve + chi2 consistency check).
//! * [`PoseGraph::marginal_covariance`]: the marginal of one pose.
//! * [`g2o`]: reading and writing `VERTEX_SE2` / `EDGE_SE2` files.
//! * [`PlaceIndex`]: exact cosine search over place embeddings, excluding the recent past.
//!
//! Error convention (g2o `EdgeSE2`): `e = t2v(Z^-1 X_i^-1 X_j)`, `chi2 = sum e^T Omega e`;
//! [`ResidualForm::Logmap`] gives GTSAM's `BetweenFactor<Pose2>` error instead.

mod covariance;
mod error;
pub mod g2o;
mod graph;
mod init;
mod kernel;
pub mod metrics;
mod optimizer;
pub mod outliers;
mod place_index;
mod robust;
pub mod se2;
mod solver;
mod sparse;

pub use error::{PoseGraphError, Result};
pub use graph::{Edge, EdgeId, EdgeKind, NodeId, PoseGraph, Prior};
pub use kernel::RobustKernel;
pub use optimizer::{
    Algorithm, Initialisation, LmConfig, OptimizationReport, OptimizerConfig, ResidualForm,
    StopReason,
};
pub use place_index::PlaceIndex;
pub use robust::{OutlierRejectionConfig, OutlierRejectionReport};
pub use se2::Pose2;
