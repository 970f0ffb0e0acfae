//! Re-optimisation of a map's multi-session pose graph (`--update-map`).
//!
//! Every keyframe of every session is a node (initial estimate: its stored map-frame pose);
//! every stored edge is a between-edge with its information: odometry as trusted edges,
//! loop closures and inter-session closures as closures under dynamic covariance scaling,
//! then a chi-square consistency check and a least-squares refinement without the
//! inconsistent ones ([`radar_pose_graph::PoseGraph::optimise_rejecting_outliers`], the
//! robust solve the `pgo` command and the benchmarks use). The first session's first
//! keyframe (id 0) is fixed: it defines the map frame. Closures rejected as inconsistent
//! are removed from the map.

use nalgebra::Matrix3;
use radar_pose_graph::{
    EdgeKind as GraphEdgeKind, NodeId, OptimizerConfig, OutlierRejectionConfig, PoseGraph,
    ResidualForm,
};
use serde::{Deserialize, Serialize};

use crate::error::{MapError, Result};
use crate::store::{EdgeKind, Map};

/// Settings of [`Map::optimise`] (`[merge.optimise]` of the run configuration).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OptimiseConfig {
    /// Levenberg-Marquardt iterations per solve. Default 100.
    pub max_iterations: usize,
    /// DCS `phi` on closures in the robust solve (chi2 units). Default 1.0.
    pub dcs_phi: f64,
    /// A closure whose chi2 at the robust solution exceeds this is inconsistent and removed.
    /// Default 16.27 (the 99.9 % quantile of chi2 with 3 degrees of freedom).
    pub chi2_threshold: f64,
}

impl Default for OptimiseConfig {
    fn default() -> Self {
        OptimiseConfig {
            max_iterations: 100,
            dcs_phi: 1.0,
            chi2_threshold: 16.27,
        }
    }
}

impl OptimiseConfig {
    /// Checks value ranges, naming the field.
    pub fn validate(&self) -> Result<()> {
        if self.max_iterations == 0 {
            return Err(MapError::Invalid(
                "optimise.max_iterations must be >= 1".into(),
            ));
        }
        for (k, v) in [
            ("dcs_phi", self.dcs_phi),
            ("chi2_threshold", self.chi2_threshold),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(MapError::Invalid(format!(
                    "optimise.{k} must be > 0, got {v}"
                )));
            }
        }
        Ok(())
    }
}

/// What [`Map::optimise`] did.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct OptimiseReport {
    /// Keyframes (nodes) in the graph.
    pub nodes: usize,
    /// Edges in the graph.
    pub edges: usize,
    /// chi2 (`sum e^T Omega e` over all edges) at the stored poses.
    pub initial_chi2: f64,
    /// chi2 at the solution, over the edges kept.
    pub final_chi2: f64,
    /// Closures removed from the map as inconsistent with the rest.
    pub rejected: usize,
    /// Keyframes not connected to the first one by any edge (kept where they were).
    pub disconnected: usize,
    /// Largest keyframe displacement, metres.
    pub max_moved_m: f64,
    /// Wall time, seconds.
    pub time_s: f64,
}

/// Information of the prior that holds a keyframe unconnected to keyframe 0 in place.
const HOLD_INFORMATION: f64 = 1e6;

impl Map {
    /// Re-optimises the whole multi-session pose graph and rewrites every keyframe's pose
    /// from the solution (see the module documentation). Keyframe 0 stays where it is.
    pub fn optimise(&mut self, config: &OptimiseConfig) -> Result<OptimiseReport> {
        config.validate()?;
        let started = std::time::Instant::now();
        let n = self.keyframes.len();
        let mut report = OptimiseReport {
            nodes: n,
            edges: self.edges.len(),
            ..Default::default()
        };
        if n < 2 || self.edges.is_empty() {
            return Ok(report);
        }
        let pg =
            |e: radar_pose_graph::PoseGraphError| MapError::Invalid(format!("map pose graph: {e}"));
        let mut graph = PoseGraph::new();
        for k in &self.keyframes {
            graph.add_node(k.pose);
        }
        graph.set_anchor(NodeId(0)).map_err(pg)?;
        let mut ids = Vec::with_capacity(self.edges.len());
        for e in &self.edges {
            let kind = match e.kind {
                EdgeKind::Odometry => GraphEdgeKind::Odometry,
                EdgeKind::LoopClosure | EdgeKind::InterSession => GraphEdgeKind::LoopClosure,
            };
            let id = graph
                .add_edge(
                    NodeId(e.source as usize),
                    NodeId(e.target as usize),
                    e.measurement,
                    e.information,
                    kind,
                )
                .map_err(pg)?;
            ids.push(id);
        }
        // keyframes no edge path joins to keyframe 0 are held where they are
        let mut reached = vec![false; n];
        reached[0] = true;
        let mut stack = vec![0usize];
        let mut adjacent = vec![Vec::new(); n];
        for e in &self.edges {
            adjacent[e.source as usize].push(e.target as usize);
            adjacent[e.target as usize].push(e.source as usize);
        }
        while let Some(v) = stack.pop() {
            for &w in &adjacent[v] {
                if !reached[w] {
                    reached[w] = true;
                    stack.push(w);
                }
            }
        }
        for (i, k) in self.keyframes.iter().enumerate() {
            if !reached[i] {
                report.disconnected += 1;
                graph
                    .add_prior(
                        NodeId(i),
                        k.pose,
                        Matrix3::from_diagonal_element(HOLD_INFORMATION),
                    )
                    .map_err(pg)?;
            }
        }
        report.initial_chi2 = graph.chi2(ResidualForm::G2o);
        let optimiser = OptimizerConfig {
            max_iterations: config.max_iterations,
            ..Default::default()
        };
        let rejection = OutlierRejectionConfig {
            dcs_phi: config.dcs_phi,
            chi2_threshold: config.chi2_threshold,
            // the stored poses are already a good start (localised, not dead-reckoned)
            stages: 1,
            ..Default::default()
        };
        let out = graph
            .optimise_rejecting_outliers(&optimiser, &rejection)
            .map_err(pg)?;
        report.final_chi2 = graph.chi2(ResidualForm::G2o);
        for (k, p) in self.keyframes.iter_mut().zip(graph.poses()) {
            let moved = (p.translation.vector - k.pose.translation.vector).norm();
            report.max_moved_m = report.max_moved_m.max(moved);
            k.pose = *p;
        }
        let rejected: std::collections::HashSet<_> = out.rejected.iter().copied().collect();
        let mut i = 0;
        self.edges.retain(|_| {
            let keep = !rejected.contains(&ids[i]);
            i += 1;
            keep
        });
        report.rejected = rejected.len();
        report.time_s = started.elapsed().as_secs_f64();
        Ok(report)
    }
}
