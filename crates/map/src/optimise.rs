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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::store::{Keyframe, MapEdge, Session};
    use radar_io::{PolarScan, Pose2};

    fn keyframe(id: u32, session: u32, pose: Pose2) -> Keyframe {
        Keyframe {
            id,
            session,
            radar_timestamp: id as i64,
            timestamp: id as i64,
            pose,
            embedding: vec![1.0],
            scan: PolarScan {
                timestamps: vec![0],
                encoders: vec![0],
                valid_bytes: vec![255],
                power: vec![0],
                bins: 1,
                range_resolution: 0.0432,
            }
            .into(),
            twist: [0.0; 3],
        }
    }

    fn edge(kind: EdgeKind, source: u32, target: u32, measurement: Pose2) -> MapEdge {
        MapEdge {
            kind,
            source,
            target,
            measurement,
            information: Matrix3::from_diagonal(&nalgebra::Vector3::new(400.0, 400.0, 4e4)),
        }
    }

    /// Session 0 along a street (stored at the truth), session 1 in the next lane stored with
    /// a drift, joined by true inter-session closures and one false one; session 2 joined to
    /// nothing.
    fn two_sessions() -> (Map, Vec<Pose2>) {
        let mut map = Map::new(Default::default());
        for id in 0..3 {
            map.sessions.push(Session {
                id,
                name: format!("s{id}"),
                source: "synthetic".into(),
                scans: 10,
                first_radar_timestamp: 0,
                last_radar_timestamp: 0,
            });
        }
        let mut truth = Vec::new();
        for lane in 0..2u32 {
            for i in 0..10 {
                let t = Pose2::new(nalgebra::Vector2::new(2.5 * i as f64, lane as f64), 0.0);
                let drift = Pose2::new(nalgebra::Vector2::new(0.0, 0.04 * (lane * i) as f64), 0.0);
                map.keyframes.push(keyframe(lane * 10 + i, lane, drift * t));
                truth.push(t);
            }
        }
        let base = truth.len() as u32;
        for i in 0..2u32 {
            let p = Pose2::new(nalgebra::Vector2::new(100.0 + i as f64, 0.0), 0.0);
            map.keyframes.push(keyframe(base + i, 2, p));
            truth.push(p);
        }
        let rel = |a: usize, b: usize, truth: &[Pose2]| truth[a].inverse() * truth[b];
        for lane in 0..2usize {
            for i in 1..10 {
                let (a, b) = (lane * 10 + i - 1, lane * 10 + i);
                map.edges.push(edge(
                    EdgeKind::Odometry,
                    a as u32,
                    b as u32,
                    rel(a, b, &truth),
                ));
            }
        }
        for i in (0..10).step_by(2) {
            map.edges.push(edge(
                EdgeKind::InterSession,
                i,
                10 + i,
                rel(i as usize, 10 + i as usize, &truth),
            ));
        }
        // an aliased place accepted by mistake: keyframe 2 "is" keyframe 17, 12.5 m off
        map.edges
            .push(edge(EdgeKind::InterSession, 2, 17, rel(2, 12, &truth)));
        map.edges.push(edge(
            EdgeKind::Odometry,
            base,
            base + 1,
            rel(20, 21, &truth),
        ));
        (map, truth)
    }

    #[test]
    fn merged_sessions_become_consistent_and_a_false_closure_is_removed() {
        let (mut map, truth) = two_sessions();
        let first = map.keyframes[0].pose;
        let edges = map.edges.len();
        let report = map.optimise(&OptimiseConfig::default()).unwrap();
        assert_eq!(report.rejected, 1, "{report:?}");
        assert_eq!(map.edges.len(), edges - 1);
        assert!(!map.edges.iter().any(|e| e.source == 2 && e.target == 17));
        assert_eq!(report.disconnected, 2, "{report:?}");
        assert!(
            report.final_chi2 < 1e-6 && report.initial_chi2 > 100.0,
            "{report:?}"
        );
        assert_eq!(map.keyframes[0].pose, first, "the map frame moved");
        for (k, t) in map.keyframes.iter().zip(&truth) {
            let e = (k.pose.translation.vector - t.translation.vector).norm();
            assert!(e < 1e-3, "keyframe {}: {e:.4} m from the truth", k.id);
        }
        // a second optimisation of a consistent map changes nothing
        let again = map.optimise(&OptimiseConfig::default()).unwrap();
        assert_eq!(again.rejected, 0);
        assert!(again.max_moved_m < 1e-6, "{again:?}");
    }

    #[test]
    fn bad_settings_name_the_key() {
        let (mut map, _) = two_sessions();
        let bad = OptimiseConfig {
            chi2_threshold: -1.0,
            ..OptimiseConfig::default()
        };
        let err = map.optimise(&bad).unwrap_err().to_string();
        assert!(err.contains("optimise.chi2_threshold"), "{err}");
    }
}
