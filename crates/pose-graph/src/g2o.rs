//! g2o text format for SE(2) graphs: `VERTEX_SE2 id x y theta`,
//! `EDGE_SE2 i j dx dy dtheta I11 I12 I13 I22 I23 I33` (measurement `T_i_j`, information upper
//! triangle row by row over `(x, y, theta)`), and `FIX id`.
//!
//! Node ids are mapped to [`NodeId`]s in increasing id order. Files without vertices get
//! their initial guess by composing edges from the first node (odometry edges first, i.e.
//! the odometry chain where there is one), as g2o and GTSAM's `readG2o` do. Edges between
//! consecutive ids are [`EdgeKind::Odometry`], all others [`EdgeKind::LoopClosure`].

use std::collections::{HashMap, VecDeque};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry2, Matrix3, Vector2};

use crate::error::{PoseGraphError, Result};
use crate::graph::{check_information, EdgeKind, NodeId, PoseGraph};
use crate::se2::{pose_to_vector, Pose2};

/// Reads a g2o file into a graph (node `k` = the k-th smallest vertex id).
pub fn read(path: impl AsRef<Path>) -> Result<PoseGraph> {
    Ok(read_with_ids(path)?.0)
}

/// Reads a g2o file; also returns the file's vertex id of each node.
pub fn read_with_ids(path: impl AsRef<Path>) -> Result<(PoseGraph, Vec<i64>)> {
    let path = path.as_ref();
    let text = std::fs::read_to_string(path).map_err(|error| PoseGraphError::Io {
        path: path.to_path_buf(),
        error,
    })?;
    parse(&text, path)
}

struct RawEdge {
    line: usize,
    i: i64,
    j: i64,
    measurement: Pose2,
    information: Matrix3<f64>,
}

/// Parses g2o text; `path` only names the source in errors.
pub fn parse(text: &str, path: &Path) -> Result<(PoseGraph, Vec<i64>)> {
    let err = |line: usize, reason: String| PoseGraphError::Parse {
        path: PathBuf::from(path),
        line,
        reason,
    };
    let mut vertices: HashMap<i64, (usize, Pose2)> = HashMap::new();
    let mut edges = Vec::new();
    let mut fixed = Vec::new();
    for (k, raw) in text.lines().enumerate() {
        let line = k + 1;
        let content = raw.split('#').next().unwrap_or("").trim();
        if content.is_empty() {
            continue;
        }
        let mut fields = content.split_whitespace();
        let tag = fields.next().unwrap_or("");
        let rest: Vec<&str> = fields.collect();
        let expect = |n: usize| -> Result<()> {
            if rest.len() == n {
                Ok(())
            } else {
                Err(err(
                    line,
                    format!("{tag} needs {n} values after the tag, found {}", rest.len()),
                ))
            }
        };
        let id = |s: &str| -> Result<i64> {
            s.parse::<i64>()
                .map_err(|_| err(line, format!("bad vertex id '{s}'")))
        };
        let num = |s: &str| -> Result<f64> {
            let v = s
                .parse::<f64>()
                .map_err(|_| err(line, format!("bad number '{s}'")))?;
            if v.is_finite() {
                Ok(v)
            } else {
                Err(err(line, format!("value '{s}' is not finite")))
            }
        };
        match tag {
            "VERTEX_SE2" => {
                expect(4)?;
                let v = id(rest[0])?;
                let pose =
                    Isometry2::new(Vector2::new(num(rest[1])?, num(rest[2])?), num(rest[3])?);
                if vertices.insert(v, (line, pose)).is_some() {
                    return Err(err(line, format!("vertex {v} defined twice")));
                }
            }
            "EDGE_SE2" => {
                expect(11)?;
                let (i, j) = (id(rest[0])?, id(rest[1])?);
                if i == j {
                    return Err(err(
                        line,
                        format!("edge {i} -> {j} connects a vertex to itself"),
                    ));
                }
                let m: Vec<f64> = rest[2..].iter().map(|s| num(s)).collect::<Result<_>>()?;
                let measurement = Isometry2::new(Vector2::new(m[0], m[1]), m[2]);
                let information =
                    Matrix3::new(m[3], m[4], m[5], m[4], m[6], m[7], m[5], m[7], m[8]);
                check_information(&information, String::new)
                    .map_err(|_| err(line, "information matrix is not positive definite".into()))?;
                edges.push(RawEdge {
                    line,
                    i,
                    j,
                    measurement,
                    information,
                });
            }
            "FIX" => {
                expect(1)?;
                fixed.push((line, id(rest[0])?));
            }
            other => {
                return Err(err(
                    line,
                    format!("unsupported element '{other}' (only VERTEX_SE2, EDGE_SE2, FIX)"),
                ))
            }
        }
    }
    let mut ids: Vec<i64> = vertices
        .keys()
        .copied()
        .chain(edges.iter().flat_map(|e| [e.i, e.j]))
        .collect();
    ids.sort_unstable();
    ids.dedup();
    if ids.is_empty() {
        return Err(PoseGraphError::Empty);
    }
    let index: HashMap<i64, usize> = ids.iter().enumerate().map(|(k, &v)| (v, k)).collect();
    let mut poses: Vec<Option<Pose2>> = ids.iter().map(|v| vertices.get(v).map(|p| p.1)).collect();
    let mut graph = PoseGraph::new();
    if poses.iter().all(Option::is_none) {
        poses[0] = Some(Pose2::identity());
    }
    compose_missing(&mut poses, &edges, &index, &ids, path)?;
    for p in &poses {
        graph.add_node(p.unwrap_or_else(Pose2::identity));
    }
    for e in &edges {
        let kind = if (e.i - e.j).abs() == 1 {
            EdgeKind::Odometry
        } else {
            EdgeKind::LoopClosure
        };
        graph
            .add_edge(
                NodeId(index[&e.i]),
                NodeId(index[&e.j]),
                e.measurement,
                e.information,
                kind,
            )
            .map_err(|x| err(e.line, x.to_string()))?;
    }
    if let Some(&(line, f)) = fixed.first() {
        let node = index
            .get(&f)
            .ok_or_else(|| err(line, format!("FIX names unknown vertex {f}")))?;
        graph.set_anchor(NodeId(*node))?;
    }
    Ok((graph, ids))
}

/// Fills nodes without a vertex by composing edges outward from the known ones, odometry
/// edges before loop closures (0-1 breadth-first search).
fn compose_missing(
    poses: &mut [Option<Pose2>],
    edges: &[RawEdge],
    index: &HashMap<i64, usize>,
    ids: &[i64],
    path: &Path,
) -> Result<()> {
    if poses.iter().all(Option::is_some) {
        return Ok(());
    }
    let n = poses.len();
    let mut adjacency: Vec<Vec<(usize, usize, bool)>> = vec![Vec::new(); n];
    for (k, e) in edges.iter().enumerate() {
        let (a, b) = (index[&e.i], index[&e.j]);
        adjacency[a].push((b, k, true));
        adjacency[b].push((a, k, false));
    }
    // 0-1 BFS: odometry edges cost 0, loop closures 1; a node's pose is composed from its
    // parent when it is popped (its distance is final then).
    let mut dist = vec![usize::MAX; n];
    let mut parent: Vec<Option<(usize, usize, bool)>> = vec![None; n];
    let mut queue: VecDeque<usize> = VecDeque::new();
    for k in (0..n).filter(|&k| poses[k].is_some()) {
        dist[k] = 0;
        queue.push_back(k);
    }
    let mut done = vec![false; n];
    while let Some(a) = queue.pop_front() {
        if done[a] {
            continue;
        }
        done[a] = true;
        if let Some((p, k, forward)) = parent[a] {
            let e = &edges[k];
            let pp = poses[p].unwrap_or_else(Pose2::identity);
            poses[a] = Some(if forward {
                pp * e.measurement
            } else {
                pp * e.measurement.inverse()
            });
        }
        for &(b, k, forward) in &adjacency[a] {
            let e = &edges[k];
            let w = usize::from((e.i - e.j).abs() != 1);
            if done[b] || dist[a] + w >= dist[b] {
                continue;
            }
            dist[b] = dist[a] + w;
            parent[b] = Some((a, k, forward));
            if w == 0 {
                queue.push_front(b);
            } else {
                queue.push_back(b);
            }
        }
    }
    let missing: Vec<usize> = (0..n).filter(|&k| poses[k].is_none()).collect();
    if let Some(&first) = missing.first() {
        return Err(PoseGraphError::Parse {
            path: PathBuf::from(path),
            line: 0,
            reason: format!(
                "the graph is disconnected: {} vertex(es) without a pose cannot be reached from the first vertex (first: {})",
                missing.len(),
                ids[first]
            ),
        });
    }
    Ok(())
}

/// Formats a graph as g2o text with vertex ids `ids[k]` for node `k` (or `k` when `None`).
/// Disabled edges (weight 0) are left out; weights are folded into the information.
pub fn to_string(graph: &PoseGraph, ids: Option<&[i64]>) -> String {
    let id = |k: usize| ids.and_then(|v| v.get(k).copied()).unwrap_or(k as i64);
    let mut s = String::with_capacity(graph.node_count() * 60 + graph.edge_count() * 120);
    for (k, p) in graph.poses().iter().enumerate() {
        let v = pose_to_vector(p);
        let _ = writeln!(s, "VERTEX_SE2 {} {} {} {}", id(k), v.x, v.y, v.z);
    }
    for (_, e) in graph.edges().filter(|(_, e)| e.weight > 0.0) {
        let z = pose_to_vector(&e.measurement);
        let m = e.information * e.weight;
        let _ = writeln!(
            s,
            "EDGE_SE2 {} {} {} {} {} {} {} {} {} {} {}",
            id(e.from.0),
            id(e.to.0),
            z.x,
            z.y,
            z.z,
            m[(0, 0)],
            m[(0, 1)],
            m[(0, 2)],
            m[(1, 1)],
            m[(1, 2)],
            m[(2, 2)]
        );
    }
    if let Some(a) = graph.anchor() {
        let _ = writeln!(s, "FIX {}", id(a.0));
    }
    s
}

/// Writes a graph to a g2o file (atomically: a temporary file renamed into place).
pub fn write(path: impl AsRef<Path>, graph: &PoseGraph) -> Result<()> {
    write_with_ids(path, graph, None)
}

/// Writes a graph with the given vertex ids (as returned by [`read_with_ids`]).
pub fn write_with_ids(
    path: impl AsRef<Path>,
    graph: &PoseGraph,
    ids: Option<&[i64]>,
) -> Result<()> {
    let path = path.as_ref();
    let io = |error| PoseGraphError::Io {
        path: path.to_path_buf(),
        error,
    };
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = PathBuf::from(tmp);
    std::fs::write(&tmp, to_string(graph, ids)).map_err(io)?;
    std::fs::rename(&tmp, path).map_err(io)
}
