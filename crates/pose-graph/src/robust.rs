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
    /// Maximum DCS + check + refine rounds; each later round starts from the previous
    /// refined solution with all closures re-admitted, and the loop stops early when the
    /// rejected set no longer changes. Default 3.
    pub max_rounds: usize,
    /// Time-ordered stages of the robust initialisation (1 = a single DCS solve from the
    /// current poses). Default 8.
    pub stages: usize,
}

impl Default for OutlierRejectionConfig {
    fn default() -> Self {
        Self {
            dcs_phi: 1.0,
            chi2_threshold: 16.27,
            max_rounds: 3,
            stages: 8,
        }
    }
}

/// Outcome of [`PoseGraph::optimise_rejecting_outliers`].
#[derive(Clone, Debug, PartialEq)]
pub struct OutlierRejectionReport {
    /// The DCS solve of the last round.
    pub robust: OptimizationReport,
    /// The least-squares refinement of the last round.
    pub refined: OptimizationReport,
    /// Rounds run.
    pub rounds: usize,
    /// Wall time of the whole call (staged initialisation and all rounds).
    pub total_time: std::time::Duration,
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
        let t0 = std::time::Instant::now();
        let robust_config = OptimizerConfig {
            loop_closure_kernel: RobustKernel::Dcs {
                phi: rejection.dcs_phi,
            },
            relative_tolerance: config.relative_tolerance.min(1e-6),
            ..*config
        };
        let refine_config = OptimizerConfig {
            loop_closure_kernel: RobustKernel::None,
            initialisation: Initialisation::Current,
            ..*config
        };
        let candidates: Vec<EdgeId> = self
            .edges()
            .filter(|(_, e)| e.kind == EdgeKind::LoopClosure && e.weight > 0.0)
            .map(|(id, _)| id)
            .collect();
        if rejection.stages > 1 {
            self.staged_robust_initialisation(&robust_config, rejection.stages)?;
        }
        let mut rejected: Vec<EdgeId> = Vec::new();
        let round_config = OptimizerConfig {
            initialisation: Initialisation::Current,
            ..robust_config
        };
        let mut rounds = 0;
        loop {
            rounds += 1;
            for &id in &rejected {
                self.set_edge_weight(id, 1.0)?;
            }
            let robust = self.optimise(&round_config)?;
            let mut now = Vec::new();
            for &id in &candidates {
                if self.edge_chi2(id, config.residual)? > rejection.chi2_threshold {
                    self.set_edge_weight(id, 0.0)?;
                    now.push(id);
                }
            }
            let refined = self.optimise(&refine_config)?;
            let stable = now == rejected;
            rejected = now;
            if stable || rounds >= rejection.max_rounds.max(1) {
                return Ok(OutlierRejectionReport {
                    robust,
                    refined,
                    rejected,
                    rounds,
                    total_time: t0.elapsed(),
                });
            }
        }
    }

    /// Time-ordered robust initialisation: optimises the prefixes `0..n k / stages` of the
    /// graph (nodes in index order, edges inside the prefix) under `config` (DCS on loop
    /// closures), each new part initialised by chaining the initial guess's relative motion
    /// onto the optimised pose of the node before it. True closures then always meet a
    /// nearby estimate, so DCS tells them apart from wrong ones as a live SLAM system would.
    fn staged_robust_initialisation(
        &mut self,
        config: &OptimizerConfig,
        stages: usize,
    ) -> Result<()> {
        let n = self.poses.len();
        let initial = self.poses.clone();
        let mut done = 0usize;
        for stage in 1..=stages {
            let end = (n * stage).div_ceil(stages).max(2).min(n);
            for k in done.max(1)..end {
                let step = initial[k - 1].inverse() * initial[k];
                self.poses[k] = self.poses[k - 1] * step;
            }
            if stage == stages {
                break;
            }
            let mut sub = PoseGraph::new();
            for p in &self.poses[..end] {
                sub.add_node(*p);
            }
            if let Some(a) = self.fixed_node().filter(|a| a.0 < end) {
                sub.set_anchor(a)?;
            }
            for p in self.priors.iter().filter(|p| p.node.0 < end) {
                sub.priors.push(p.clone());
            }
            for (_, e) in self.edges().filter(|(_, e)| e.from.0 < end && e.to.0 < end) {
                sub.edges.push(Some(e.clone()));
            }
            if sub.check_connected().is_ok() {
                sub.optimise(config)?;
                self.poses[..end].copy_from_slice(sub.poses());
            }
            done = end;
        }
        Ok(())
    }
}
