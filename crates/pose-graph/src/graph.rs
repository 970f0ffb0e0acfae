//! The SE(2) pose graph: nodes (poses), between edges, anchors and priors.

use std::fmt;

use nalgebra::Matrix3;

use crate::error::{PoseGraphError, Result};
use crate::se2::Pose2;
use crate::solver::SolverCache;

/// Index of a pose node in a [`PoseGraph`] (dense, in insertion order, starting at 0).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct NodeId(pub usize);

/// Identifier of an edge of a [`PoseGraph`] (stable: removing an edge never renumbers others).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct EdgeId(pub usize);

impl fmt::Display for NodeId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)
    }
}

impl fmt::Display for EdgeId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "#{}", self.0)
    }
}

/// What an edge comes from; robust kernels and outlier rejection apply per kind.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum EdgeKind {
    /// Sequential odometry between consecutive poses (trusted).
    Odometry,
    /// A loop closure from place recognition and registration (may be wrong).
    LoopClosure,
}

/// A between edge: the measured pose of node `to` in the frame of node `from`.
#[derive(Clone, Debug, PartialEq)]
pub struct Edge {
    /// The node whose frame the measurement is expressed in (`i`).
    pub from: NodeId,
    /// The measured node (`j`).
    pub to: NodeId,
    /// Measured `T_i_j` (metres, radians): `Z ~ X_i^-1 X_j`.
    pub measurement: Pose2,
    /// 3x3 information (inverse covariance) over the error `(x, y, yaw)`, in m^-2, m^-1 rad^-1
    /// and rad^-2; symmetric positive definite.
    pub information: Matrix3<f64>,
    /// Odometry or loop closure.
    pub kind: EdgeKind,
    /// Scale of the information, 1 by default; 0 disables the edge (used by outlier rejection
    /// and by callers that down-weight doubtful closures).
    pub weight: f64,
}

/// A unary prior: the node's pose is measured directly in the world frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Prior {
    /// The constrained node.
    pub node: NodeId,
    /// Measured world pose `T_w_node` (metres, radians).
    pub pose: Pose2,
    /// 3x3 information over `(x, y, yaw)` of `t2v(Z^-1 X)`, symmetric positive definite.
    pub information: Matrix3<f64>,
}

/// An SE(2) pose graph: poses `T_w_i` (world frame, metres/radians), between edges, anchored
/// (fixed) nodes and priors. Optimise it with [`PoseGraph::optimise`]; add nodes and edges and
/// optimise again to update it incrementally (warm-started from the current poses, with the
/// sparse symbolic analysis reused whenever the structure allows).
#[derive(Debug, Default)]
pub struct PoseGraph {
    pub(crate) poses: Vec<Pose2>,
    pub(crate) edges: Vec<Option<Edge>>,
    pub(crate) anchor: Option<NodeId>,
    pub(crate) priors: Vec<Prior>,
    pub(crate) cache: Option<SolverCache>,
}

impl Clone for PoseGraph {
    fn clone(&self) -> Self {
        Self {
            poses: self.poses.clone(),
            edges: self.edges.clone(),
            anchor: self.anchor,
            priors: self.priors.clone(),
            cache: None,
        }
    }
}

pub(crate) fn check_information(
    information: &Matrix3<f64>,
    what: impl Fn() -> String,
) -> Result<()> {
    if information.iter().any(|v| !v.is_finite()) {
        return Err(PoseGraphError::NonFinite {
            what: format!("information of {}", what()),
        });
    }
    let sym = (information - information.transpose()).abs().max();
    if sym > 1e-9 * information.abs().max().max(1.0) || information.cholesky().is_none() {
        return Err(PoseGraphError::NotPositiveDefinite { what: what() });
    }
    Ok(())
}

pub(crate) fn check_pose(pose: &Pose2, what: impl Fn() -> String) -> Result<()> {
    let ok = pose.translation.x.is_finite()
        && pose.translation.y.is_finite()
        && pose.rotation.re.is_finite()
        && pose.rotation.im.is_finite();
    if ok {
        Ok(())
    } else {
        Err(PoseGraphError::NonFinite { what: what() })
    }
}

impl PoseGraph {
    /// An empty graph.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a pose node with initial estimate `T_w_node` and returns its id.
    pub fn add_node(&mut self, pose: Pose2) -> NodeId {
        self.poses.push(pose);
        NodeId(self.poses.len() - 1)
    }

    /// Adds a between edge `from -> to` with measured `T_from_to` and its 3x3 information
    /// (see [`Edge`]). Repeated edges between the same pair are allowed (they add up).
    ///
    /// Errors: unknown node, self loop, non-finite values, information that is not symmetric
    /// positive definite.
    pub fn add_edge(
        &mut self,
        from: NodeId,
        to: NodeId,
        measurement: Pose2,
        information: Matrix3<f64>,
        kind: EdgeKind,
    ) -> Result<EdgeId> {
        self.check_node(from)?;
        self.check_node(to)?;
        if from == to {
            return Err(PoseGraphError::SelfLoop(from));
        }
        check_pose(&measurement, || {
            format!("measurement of edge {from} -> {to}")
        })?;
        check_information(&information, || format!("edge {from} -> {to}"))?;
        self.edges.push(Some(Edge {
            from,
            to,
            measurement,
            information,
            kind,
            weight: 1.0,
        }));
        Ok(EdgeId(self.edges.len() - 1))
    }

    /// Removes an edge and returns it. Its id is never reused.
    pub fn remove_edge(&mut self, id: EdgeId) -> Result<Edge> {
        self.edges
            .get_mut(id.0)
            .and_then(Option::take)
            .ok_or(PoseGraphError::UnknownEdge(id))
    }

    /// Scales an edge's information by `weight` (>= 0; 0 disables it, 1 restores it).
    pub fn set_edge_weight(&mut self, id: EdgeId, weight: f64) -> Result<()> {
        if !(weight.is_finite() && weight >= 0.0) {
            return Err(PoseGraphError::InvalidArgument(format!(
                "edge weight must be finite and >= 0, got {weight}"
            )));
        }
        self.edge_mut(id)?.weight = weight;
        Ok(())
    }

    /// Fixes `node` at its current pose (the gauge). Without an anchor or prior the first node
    /// is fixed. Setting a new anchor replaces the old one.
    pub fn set_anchor(&mut self, node: NodeId) -> Result<()> {
        self.check_node(node)?;
        self.anchor = Some(node);
        Ok(())
    }

    /// The explicitly anchored node, if any.
    pub fn anchor(&self) -> Option<NodeId> {
        self.anchor
    }

    /// Adds a prior on `node`'s world pose with the given information (see [`Prior`]).
    pub fn add_prior(
        &mut self,
        node: NodeId,
        pose: Pose2,
        information: Matrix3<f64>,
    ) -> Result<()> {
        self.check_node(node)?;
        check_pose(&pose, || format!("prior pose of node {node}"))?;
        check_information(&information, || format!("prior on node {node}"))?;
        self.priors.push(Prior {
            node,
            pose,
            information,
        });
        Ok(())
    }

    /// The priors added so far.
    pub fn priors(&self) -> &[Prior] {
        &self.priors
    }

    /// Number of nodes.
    pub fn node_count(&self) -> usize {
        self.poses.len()
    }

    /// Number of edges that have not been removed.
    pub fn edge_count(&self) -> usize {
        self.edges.iter().flatten().count()
    }

    /// Current pose estimates `T_w_i`, indexed by [`NodeId`].
    pub fn poses(&self) -> &[Pose2] {
        &self.poses
    }

    /// Current pose of one node.
    pub fn pose(&self, node: NodeId) -> Result<Pose2> {
        self.poses
            .get(node.0)
            .copied()
            .ok_or(PoseGraphError::UnknownNode(node))
    }

    /// Overwrites a node's pose estimate (e.g. to re-initialise).
    pub fn set_pose(&mut self, node: NodeId, pose: Pose2) -> Result<()> {
        check_pose(&pose, || format!("pose of node {node}"))?;
        *self
            .poses
            .get_mut(node.0)
            .ok_or(PoseGraphError::UnknownNode(node))? = pose;
        Ok(())
    }

    /// One edge.
    pub fn edge(&self, id: EdgeId) -> Result<&Edge> {
        self.edges
            .get(id.0)
            .and_then(Option::as_ref)
            .ok_or(PoseGraphError::UnknownEdge(id))
    }

    fn edge_mut(&mut self, id: EdgeId) -> Result<&mut Edge> {
        self.edges
            .get_mut(id.0)
            .and_then(Option::as_mut)
            .ok_or(PoseGraphError::UnknownEdge(id))
    }

    /// All edges that have not been removed, with their ids, in insertion order.
    pub fn edges(&self) -> impl Iterator<Item = (EdgeId, &Edge)> {
        self.edges
            .iter()
            .enumerate()
            .filter_map(|(k, e)| e.as_ref().map(|e| (EdgeId(k), e)))
    }

    pub(crate) fn check_node(&self, node: NodeId) -> Result<()> {
        if node.0 < self.poses.len() {
            Ok(())
        } else {
            Err(PoseGraphError::UnknownNode(node))
        }
    }

    /// The node fixed during optimisation: the anchor, else the first node when there is no
    /// prior, else none (the priors fix the gauge).
    pub(crate) fn fixed_node(&self) -> Option<NodeId> {
        match self.anchor {
            Some(a) => Some(a),
            None if self.priors.is_empty() && !self.poses.is_empty() => Some(NodeId(0)),
            None => None,
        }
    }

    /// Checks that every node is connected to the fixed node or a prior through active edges.
    pub(crate) fn check_connected(&self) -> Result<()> {
        let n = self.poses.len();
        if n == 0 {
            return Err(PoseGraphError::Empty);
        }
        let mut adjacency_count = vec![0usize; n + 1];
        for (_, e) in self.edges().filter(|(_, e)| e.weight > 0.0) {
            adjacency_count[e.from.0 + 1] += 1;
            adjacency_count[e.to.0 + 1] += 1;
        }
        for k in 0..n {
            adjacency_count[k + 1] += adjacency_count[k];
        }
        let mut fill = adjacency_count.clone();
        let mut neighbours = vec![0usize; adjacency_count[n]];
        for (_, e) in self.edges().filter(|(_, e)| e.weight > 0.0) {
            neighbours[fill[e.from.0]] = e.to.0;
            fill[e.from.0] += 1;
            neighbours[fill[e.to.0]] = e.from.0;
            fill[e.to.0] += 1;
        }
        let mut seen = vec![false; n];
        let mut stack: Vec<usize> = self.fixed_node().map(|a| a.0).into_iter().collect();
        stack.extend(self.priors.iter().map(|p| p.node.0));
        for &s in &stack {
            seen[s] = true;
        }
        while let Some(v) = stack.pop() {
            for &w in &neighbours[adjacency_count[v]..adjacency_count[v + 1]] {
                if !seen[w] {
                    seen[w] = true;
                    stack.push(w);
                }
            }
        }
        let unreachable = seen.iter().filter(|s| !**s).count();
        if unreachable > 0 {
            let first = NodeId(seen.iter().position(|s| !*s).unwrap_or(0));
            return Err(PoseGraphError::Disconnected { unreachable, first });
        }
        Ok(())
    }
}
