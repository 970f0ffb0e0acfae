//! Loop-closure outlier rejection: a dynamic-covariance-scaling solve followed by a chi2
//! consistency check and a plain least-squares refinement without the rejected closures.

use crate::error::Result;
use crate::graph::{EdgeId, EdgeKind, PoseGraph};
use crate::kernel::RobustKernel;
use crate::optimizer::{Initialisation, OptimizationReport, OptimizerConfig, ResidualForm};
use crate::solver::{factor_chi2, states_of, Problem};

/// Parameters of [`PoseGraph::optimise_rejecting_outliers`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OutlierRejectionConfig {
    /// DCS `phi` for loop closures in the robust solve (chi2 units). Default 1 (Agarwal et al.).
    pub dcs_phi: f64,
    /// A loop closure whose chi2 at the robust solution exceeds this is rejected (weight set
    /// to 0). Default 16.27, the 99.9 % quantile of chi2 with 3 degrees of freedom.
    pub chi2_threshold: f64,
}

impl Default for OutlierRejectionConfig {
    fn default() -> Self {
        Self {
            dcs_phi: 1.0,
            chi2_threshold: 16.27,
        }
    }
}

/// Outcome of [`PoseGraph::optimise_rejecting_outliers`].
#[derive(Clone, Debug, PartialEq)]
pub struct OutlierRejectionReport {
    /// The DCS solve.
    pub robust: OptimizationReport,
    /// The least-squares refinement after rejection.
    pub refined: OptimizationReport,
    /// Loop closures rejected (their weight is now 0; restore with `set_edge_weight`).
    pub rejected: Vec<EdgeId>,
}

impl PoseGraph {
    /// chi2 `e^T Omega e` of one edge at the current poses (weight applied, no kernel).
    pub fn edge_chi2(&self, id: EdgeId, form: ResidualForm) -> Result<f64> {
        let e = self.edge(id)?;
        let mut single = PoseGraph::new();
        single.poses = vec![self.poses[e.from.0], self.poses[e.to.0]];
        let mut copy = e.clone();
        copy.from = crate::NodeId(0);
        copy.to = crate::NodeId(1);
        single.edges.push(Some(copy));
        let problem = Problem::new(&single, RobustKernel::None, RobustKernel::None);
        Ok(problem
            .factors
            .first()
            .map_or(0.0, |f| factor_chi2(f, &states_of(&single), form)))
    }

    /// Optimises with loop closures under dynamic covariance scaling (so wrong closures barely
    /// pull), rejects every loop closure still inconsistent with the result
    /// (`chi2 > chi2_threshold`), and refines by plain least squares (odometry kernel of
    /// `config` kept) from the robust solution. Survives a large fraction of random wrong
    /// closures (tested with as many wrong closures as half the true ones on M3500 and
    /// city10000).
    pub fn optimise_rejecting_outliers(
        &mut self,
        config: &OptimizerConfig,
        rejection: &OutlierRejectionConfig,
    ) -> Result<OutlierRejectionReport> {
        let robust_config = OptimizerConfig {
            loop_closure_kernel: RobustKernel::Dcs {
                phi: rejection.dcs_phi,
            },
            ..*config
        };
        let robust = self.optimise(&robust_config)?;
        let candidates: Vec<EdgeId> = self
            .edges()
            .filter(|(_, e)| e.kind == EdgeKind::LoopClosure && e.weight > 0.0)
            .map(|(id, _)| id)
            .collect();
        let mut rejected = Vec::new();
        for id in candidates {
            if self.edge_chi2(id, config.residual)? > rejection.chi2_threshold {
                self.set_edge_weight(id, 0.0)?;
                rejected.push(id);
            }
        }
        let refine_config = OptimizerConfig {
            loop_closure_kernel: RobustKernel::None,
            initialisation: Initialisation::Current,
            ..*config
        };
        let refined = self.optimise(&refine_config)?;
        Ok(OutlierRejectionReport {
            robust,
            refined,
            rejected,
        })
    }
}
