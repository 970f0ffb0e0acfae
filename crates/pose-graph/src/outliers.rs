//! Synthetic wrong loop closures, for robustness tests and benchmarks.

use nalgebra::{Isometry2, Vector2};

use crate::error::Result;
use crate::graph::{EdgeId, EdgeKind, NodeId, PoseGraph};

/// SplitMix64: a tiny deterministic generator (no dependency, reproducible across platforms).
struct SplitMix64(u64);

impl SplitMix64 {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn below(&mut self, n: usize) -> usize {
        (self.uniform() * n as f64) as usize % n.max(1)
    }
}

/// Adds `count` random wrong loop closures: node pairs drawn uniformly (at least 10 apart),
/// measurements uniform in `[-10, 10]` m and `[-pi, pi)` rad, each with the information of a
/// randomly chosen existing loop closure (or odometry edge when there is none), so they look
/// as confident as real closures. Returns their ids. Deterministic for a given `seed`.
pub fn inject_false_loop_closures(
    graph: &mut PoseGraph,
    count: usize,
    seed: u64,
) -> Result<Vec<EdgeId>> {
    let n = graph.node_count();
    let mut infos: Vec<_> = graph
        .edges()
        .filter(|(_, e)| e.kind == EdgeKind::LoopClosure)
        .map(|(_, e)| e.information)
        .collect();
    if infos.is_empty() {
        infos = graph.edges().map(|(_, e)| e.information).collect();
    }
    if n < 12 || infos.is_empty() {
        return Err(crate::PoseGraphError::InvalidArgument(
            "need at least 12 nodes and one edge to inject false loop closures".into(),
        ));
    }
    let mut rng = SplitMix64(seed);
    let mut ids = Vec::with_capacity(count);
    while ids.len() < count {
        let i = rng.below(n);
        let j = rng.below(n);
        if i.abs_diff(j) < 10 {
            continue;
        }
        let z = Isometry2::new(
            Vector2::new(rng.uniform() * 20.0 - 10.0, rng.uniform() * 20.0 - 10.0),
            (rng.uniform() * 2.0 - 1.0) * std::f64::consts::PI,
        );
        let info = infos[rng.below(infos.len())];
        ids.push(graph.add_edge(NodeId(i), NodeId(j), z, info, EdgeKind::LoopClosure)?);
    }
    Ok(ids)
}
