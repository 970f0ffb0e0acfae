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
//!
//! Keyframes of surveyed sessions ([`crate::Session::surveyed`]: poses from a reference
//! trajectory, in the map frame) keep their surveyed poses: in the solve each is held by a
//! prior there with the survey's accuracy ([`OptimiseConfig::surveyed_std_m`],
//! [`OptimiseConfig::surveyed_std_deg`]), so the other sessions are fitted to the survey,
//! and its stored pose is not rewritten from the solution (the next merge's prior is the
//! survey again, not the last solution: no creep over many merges). SLAM sessions carry
//! their odometry's bias (about -0.3 % in scale with a few vehicles, a yaw bias that grows
//! with traffic), which without this moved a surveyed 230 m map's keyframes by up to 0.82 m
//! in nine merges (README "Maps", world 401).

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
    /// Position accuracy of surveyed keyframes, metres (the standard deviation of the prior
    /// that holds each of them). Default 0.02.
    pub surveyed_std_m: f64,
    /// Heading accuracy of surveyed keyframes, degrees. Default 0.05.
    pub surveyed_std_deg: f64,
}

impl Default for OptimiseConfig {
    fn default() -> Self {
        OptimiseConfig {
            max_iterations: 100,
            dcs_phi: 1.0,
            chi2_threshold: 16.27,
            surveyed_std_m: 0.02,
            surveyed_std_deg: 0.05,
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
            ("surveyed_std_m", self.surveyed_std_m),
            ("surveyed_std_deg", self.surveyed_std_deg),
        ] {
            if !(v.is_finite() && v >= 1e-6) {
                return Err(MapError::Invalid(format!(
                    "optimise.{k} must be >= 1e-6, got {v}"
                )));
            }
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
    /// chi2 (`sum e^T Omega e` over all edges, and the surveyed keyframes' priors) at the
    /// stored poses.
    pub initial_chi2: f64,
    /// chi2 at the solution, over the edges kept and the priors.
    pub final_chi2: f64,
    /// Closures removed from the map as inconsistent with the rest.
    pub rejected: usize,
    /// Keyframes not connected to the first one by any edge (kept where they were).
    pub disconnected: usize,
    /// Keyframes of surveyed sessions, held at their surveyed poses (priors in the solve;
    /// their stored poses unchanged).
    pub held: usize,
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
        let surveyed: Vec<bool> = self
            .keyframes
            .iter()
            .map(|k| {
                self.sessions
                    .get(k.session as usize)
                    .is_some_and(|s| s.surveyed)
            })
            .collect();
        for (i, k) in self.keyframes.iter().enumerate() {
            if !reached[i] && !surveyed[i] {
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
        let survey = Matrix3::from_diagonal(&nalgebra::Vector3::new(
            config.surveyed_std_m.powi(-2),
            config.surveyed_std_m.powi(-2),
            config.surveyed_std_deg.to_radians().powi(-2),
        ));
        for (i, k) in self.keyframes.iter().enumerate() {
            if surveyed[i] && i != 0 {
                report.held += 1;
                graph.add_prior(NodeId(i), k.pose, survey).map_err(pg)?;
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
        for ((k, p), held) in self.keyframes.iter_mut().zip(graph.poses()).zip(&surveyed) {
            if *held {
                continue;
            }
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

    /// An empty map with sessions 0-2, session 0 `surveyed` as given.
    fn three_sessions(surveyed: bool) -> Map {
        let mut map = Map::new(Default::default());
        for id in 0..3 {
            map.sessions.push(Session {
                id,
                name: format!("s{id}"),
                source: "synthetic".into(),
                scans: 10,
                first_radar_timestamp: 0,
                last_radar_timestamp: 0,
                surveyed: surveyed && id == 0,
            });
        }
        map
    }

    /// Session 0 along a street (stored at the truth), session 1 in the next lane stored with
    /// a drift, joined by true inter-session closures and one false one; session 2 joined to
    /// nothing.
    fn two_sessions() -> (Map, Vec<Pose2>) {
        let mut map = three_sessions(false);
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

    /// A street surveyed as session 0 (`surveyed` as given) and two SLAM sessions over it
    /// whose edges between its keyframes carry their odometry's bias (1 % short, 0.1 deg
    /// left per edge), as a merge derives them. Returns the map and the truth.
    fn surveyed_street(surveyed: bool) -> (Map, Vec<Pose2>) {
        let mut map = three_sessions(surveyed);
        let truth: Vec<Pose2> = (0..10)
            .map(|i| Pose2::new(nalgebra::Vector2::new(2.5 * i as f64, 0.0), 0.0))
            .collect();
        for (i, t) in truth.iter().enumerate() {
            map.keyframes.push(keyframe(i as u32, 0, *t));
        }
        for i in 1..10u32 {
            let (a, b) = (truth[i as usize - 1], truth[i as usize]);
            map.edges
                .push(edge(EdgeKind::Odometry, i - 1, i, a.inverse() * b));
            for _ in 1..3 {
                let biased = Pose2::new(
                    nalgebra::Vector2::new(2.5 * 0.99, 0.0),
                    -0.1f64.to_radians(),
                );
                map.edges
                    .push(edge(EdgeKind::InterSession, i - 1, i, biased));
            }
        }
        (map, truth)
    }

    #[test]
    fn surveyed_keyframes_hold_against_biased_sessions() {
        let worst = |map: &Map, truth: &[Pose2]| {
            map.keyframes
                .iter()
                .zip(truth)
                .map(|(k, t)| (k.pose.translation.vector - t.translation.vector).norm())
                .fold(0.0, f64::max)
        };
        let (mut slam, truth) = surveyed_street(false);
        let report = slam.optimise(&OptimiseConfig::default()).unwrap();
        assert_eq!(report.held, 0);
        // two of three measurements of each edge are biased: the street bends and shrinks
        assert!(worst(&slam, &truth) > 0.1, "{report:?}");
        let (mut surveyed, truth) = surveyed_street(true);
        let report = surveyed.optimise(&OptimiseConfig::default()).unwrap();
        assert_eq!(report.held, 9, "{report:?}");
        assert_eq!(worst(&surveyed, &truth), 0.0, "{report:?}");
        // ... and again: the prior is the survey, not the last solution, so merge after
        // merge nothing creeps (re-centred priors would ratchet along the shared bias)
        for _ in 0..5 {
            surveyed.optimise(&OptimiseConfig::default()).unwrap();
        }
        assert_eq!(worst(&surveyed, &truth), 0.0);
        // the held keyframes keep the biased edges' residuals: they are not rejected as
        // closures (they are consistent within their own uncertainty) and still in the map
        assert_eq!(report.rejected, 0);
        assert_eq!(surveyed.edges.len(), 27);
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
        let bad = OptimiseConfig {
            surveyed_std_m: 0.0,
            ..OptimiseConfig::default()
        };
        let err = map.optimise(&bad).unwrap_err().to_string();
        assert!(err.contains("optimise.surveyed_std_m"), "{err}");
    }
}
