//! Marginal covariance of a pose from the sparse information matrix at the current estimate.

use nalgebra::Matrix3;

use crate::error::{PoseGraphError, Result};
use crate::graph::{NodeId, PoseGraph};
use crate::kernel::RobustKernel;
use crate::optimizer::ResidualForm;
use crate::solver::{linearize, prepare_structure, states_of, Problem, FIXED};

impl PoseGraph {
    /// Marginal covariance of `node`'s pose (over the additive `(x, y, yaw)` perturbation in
    /// the world frame; m^2, m rad, rad^2) relative to the fixed node: the 3x3 block of
    /// `H^-1` at the current poses (Laplace approximation, no robust kernels). Zero for the
    /// fixed node. Costs one sparse factorisation and three solves; call it after
    /// [`PoseGraph::optimise`] (it reuses the cached symbolic analysis).
    pub fn marginal_covariance(&mut self, node: NodeId) -> Result<Matrix3<f64>> {
        self.check_node(node)?;
        self.check_connected()?;
        let mut problem = Problem::new(self, RobustKernel::None, RobustKernel::None);
        let v = problem.var_of[node.0];
        if v == FIXED {
            return Ok(Matrix3::zeros());
        }
        let (mut cache, _, _) = prepare_structure(self.cache.take(), &mut problem)?;
        let x = states_of(self);
        let n = problem.vars * 3;
        let mut vals = vec![0.0; cache.pattern.nnz()];
        let mut b = vec![0.0; n];
        linearize(
            &problem,
            &x,
            ResidualForm::G2o,
            &cache.pattern,
            &mut vals,
            &mut b,
        );
        let ok = cache.chol.factor(&cache.pattern, &vals);
        let result = if ok {
            let mut rhs = vec![0.0; n * 3];
            for k in 0..3 {
                rhs[k * n + v as usize * 3 + k] = 1.0;
            }
            cache.chol.solve_in_place(&mut rhs, 3);
            let o = v as usize * 3;
            let m = Matrix3::from_fn(|r, c| rhs[c * n + o + r]);
            Ok((m + m.transpose()) * 0.5)
        } else {
            Err(PoseGraphError::Factorisation(
                "information matrix is not positive definite".into(),
            ))
        };
        self.cache = Some(cache);
        result
    }
}
