//! The pose-graph thread: keyframe nodes, odometry and loop-closure edges, optimisation after
//! every keyframe that brought closures, and the chi-square consistency check on closures.

use std::sync::Arc;
use std::time::Instant;

use crossbeam_channel::{Receiver, Sender};
use nalgebra::{Matrix3, Vector3};
use radar_io::Pose2;

use crate::messages::{GraphJob, GraphResult};
use crate::types::Rejection;
use crate::uncertainty::information_from_covariance;
use crate::SlamError;

/// What the graph thread needs from a pose-graph optimiser.
pub(crate) trait GraphBackend: Send + 'static {
    /// Opaque edge handle.
    type Edge: Copy + Send;
    /// Adds a node with an initial guess; nodes are numbered 0, 1, ... (keyframe indices).
    fn add_node(&mut self, initial: Pose2) -> usize;
    /// Adds a between-edge `T_from_to` with its information matrix.
    fn add_edge(
        &mut self,
        from: usize,
        to: usize,
        measurement: Pose2,
        information: Matrix3<f64>,
        loop_closure: bool,
    ) -> crate::Result<Self::Edge>;
    /// Removes an edge.
    fn remove_edge(&mut self, edge: Self::Edge) -> crate::Result<()>;
    /// Replaces a node's current estimate (the optimiser's next starting point).
    fn set_pose(&mut self, node: usize, pose: Pose2) -> crate::Result<()>;
    /// Optimises all nodes (node 0 held fixed).
    fn optimise(&mut self) -> crate::Result<()>;
    /// The current estimate of a node.
    fn pose(&self, node: usize) -> Pose2;
}

/// Parameters of the graph thread not owned by the optimiser itself.
#[derive(Debug, Clone)]
pub(crate) struct GraphSettings {
    pub max_chi2: f64,
    pub covariance_floor: f64,
    /// Drain and batch queued keyframes before optimising (real-time mode).
    pub coalesce: bool,
}

/// An odometry edge whose translation standard deviation exceeds this, metres, says the
/// track was lost across it (radar-odom gives a failed match the matcher's whole reach, about
/// 50 m): the keyframes after it are placed by the first loop closure that spans it.
pub(crate) const LOST_EDGE_SIGMA_M: f64 = 10.0;

/// Keyframes whose incoming odometry edge is lost (see [`LOST_EDGE_SIGMA_M`]) and not yet
/// re-localised by a loop closure.
#[derive(Debug, Default)]
pub(crate) struct LostEdges {
    nodes: Vec<usize>,
}

/// The chi-square error of a between-edge for the current node estimates.
pub(crate) fn chi2(
    from: &Pose2,
    to: &Pose2,
    measurement: &Pose2,
    information: &Matrix3<f64>,
) -> f64 {
    let error = measurement.inverse() * from.inverse() * to;
    let e = Vector3::new(
        error.translation.vector.x,
        error.translation.vector.y,
        error.rotation.angle(),
    );
    (e.transpose() * information * e)[(0, 0)]
}

/// Runs the graph thread until `jobs` closes.
pub(crate) fn run<G: GraphBackend>(
    settings: GraphSettings,
    mut graph: G,
    jobs: Receiver<GraphJob>,
    results: Sender<GraphResult>,
) {
    let mut estimates: Vec<Pose2> = Vec::new();
    let mut lost = LostEdges::default();
    while let Ok(first) = jobs.recv() {
        let mut batch = vec![first];
        if settings.coalesce {
            batch.extend(jobs.try_iter());
        }
        let result = step(&settings, &mut graph, &mut estimates, &mut lost, batch);
        let failed = result.error.is_some();
        if results.send(result).is_err() || failed {
            return;
        }
    }
}

fn step<G: GraphBackend>(
    settings: &GraphSettings,
    graph: &mut G,
    estimates: &mut Vec<Pose2>,
    lost: &mut LostEdges,
    batch: Vec<GraphJob>,
) -> GraphResult {
    let mut out = GraphResult {
        through_keyframe: batch.last().map(|j| j.keyframe).unwrap_or(0),
        poses: None,
        accepted: Vec::new(),
        rejected: Vec::new(),
        queries: 0,
        candidates: 0,
        detection_s: 0.0,
        optimisation_s: 0.0,
        optimisations: 0,
        error: None,
    };
    let mut new_closures = Vec::new();
    for job in batch {
        if let Some(e) = job.error {
            out.error = Some(e);
            return out;
        }
        out.queries += job.queried as usize;
        out.candidates += job.candidates;
        out.detection_s += job.detection_s;
        out.rejected.extend(job.rejected);
        // Node and odometry edge.
        let initial = match (&job.edge, estimates.last()) {
            (Some(edge), Some(prev)) => prev * edge.measurement,
            _ => Pose2::identity(),
        };
        let node = graph.add_node(initial);
        debug_assert_eq!(node, job.keyframe);
        estimates.push(initial);
        if let Some(edge) = &job.edge {
            let c = &edge.covariance;
            if c[(0, 0)].max(c[(1, 1)]) > LOST_EDGE_SIGMA_M * LOST_EDGE_SIGMA_M {
                lost.nodes.push(node);
            }
            let info = information_from_covariance(&edge.covariance, settings.covariance_floor);
            if let Err(e) = graph.add_edge(node - 1, node, edge.measurement, info, false) {
                out.error = Some(e);
                return out;
            }
        }
        new_closures.extend(job.closures);
    }
    if new_closures.is_empty() {
        return out;
    }
    let started = Instant::now();
    // Re-localisation: a closure spanning a lost edge moves every keyframe after that edge
    // rigidly onto the closure (the optimiser cannot find a teleport of tens of metres and
    // degrees from the dead-reckoned start); undone if the check below rejects the closure.
    let mut moved: Vec<(usize, usize, Vec<Pose2>)> = Vec::new();
    for (i, c) in new_closures.iter().enumerate() {
        let spanned = lost
            .nodes
            .iter()
            .rposition(|&l| c.match_keyframe < l && l <= c.query_keyframe);
        let Some(at) = spanned else { continue };
        let first = lost.nodes.remove(at);
        let (Some(m), Some(q)) = (
            estimates.get(c.match_keyframe),
            estimates.get(c.query_keyframe),
        ) else {
            continue;
        };
        let correction = m * c.pose * q.inverse();
        let before: Vec<Pose2> = estimates[first..].to_vec();
        for (k, e) in estimates.iter_mut().enumerate().skip(first) {
            *e = correction * *e;
            if let Err(err) = graph.set_pose(k, *e) {
                out.error = Some(err);
                return out;
            }
        }
        moved.push((i, first, before));
    }
    let mut edges = Vec::new();
    for c in &new_closures {
        let info = information_from_covariance(&c.covariance, settings.covariance_floor);
        match graph.add_edge(c.match_keyframe, c.query_keyframe, c.pose, info, true) {
            Ok(e) => edges.push((e, info)),
            Err(e) => {
                out.error = Some(e);
                return out;
            }
        }
    }
    let mut keep = vec![true; new_closures.len()];
    // Optimise; drop the worst inconsistent closure and re-optimise until all pass.
    loop {
        if let Err(e) = graph.optimise() {
            out.error = Some(e);
            return out;
        }
        out.optimisations += 1;
        let worst = new_closures
            .iter()
            .zip(&edges)
            .enumerate()
            .filter(|(i, _)| keep[*i])
            .map(|(i, (c, (_, info)))| {
                let from = graph.pose(c.match_keyframe);
                let to = graph.pose(c.query_keyframe);
                (i, chi2(&from, &to, &c.pose, info))
            })
            .filter(|(_, x)| !(x.is_finite() && *x <= settings.max_chi2))
            .max_by(|a, b| a.1.total_cmp(&b.1));
        let Some((i, _)) = worst else { break };
        keep[i] = false;
        if let Err(e) = graph.remove_edge(edges[i].0) {
            out.error = Some(e);
            return out;
        }
    }
    // a re-localising closure that was rejected: put its keyframes back and optimise again
    let undone: Vec<&(usize, usize, Vec<Pose2>)> =
        moved.iter().filter(|(i, _, _)| !keep[*i]).collect();
    for (_, first, before) in &undone {
        for (k, p) in before.iter().enumerate() {
            if let Err(e) = graph.set_pose(first + k, *p) {
                out.error = Some(e);
                return out;
            }
        }
        lost.nodes.push(*first);
    }
    lost.nodes.sort_unstable();
    if !undone.is_empty() {
        if let Err(e) = graph.optimise() {
            out.error = Some(e);
            return out;
        }
        out.optimisations += 1;
    }
    for (c, k) in new_closures.into_iter().zip(keep) {
        if k {
            out.accepted.push(c);
        } else {
            out.rejected.push((c, Rejection::Consistency));
        }
    }
    for (i, e) in estimates.iter_mut().enumerate() {
        *e = graph.pose(i);
    }
    out.poses = Some(Arc::new(estimates.clone()));
    out.optimisation_s = started.elapsed().as_secs_f64();
    out
}

/// Converts a panic payload of a worker thread into an error.
pub(crate) fn worker_panic(name: &str, payload: Box<dyn std::any::Any + Send>) -> SlamError {
    let msg = payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "panic".into());
    SlamError::Worker(format!("{name} thread panicked: {msg}"))
}
