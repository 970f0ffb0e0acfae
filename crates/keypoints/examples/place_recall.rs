//! Cross-session place recognition recall@1 of the classical ring-sector embedding and, when
//! a keypoint model is given, of the learned one (max-pooled descriptors, Under the Radar).
//!
//! Every scan of the mapping traversal is the database, every scan of the query traversal (the
//! same simulated world: `radar-slam simulate --world-seed`) a query; the top-1 database scan
//! by cosine similarity is correct within 5 m of the query (`gt/world_poses.csv`). Queries
//! with no database scan within 5 m are left out (and counted).
//!
//! `cargo run --release -p radar-keypoints --example place_recall -- <mapping dataset>
//! <query dataset> [keypoints.onnx]` prints one JSON line per embedding.

use std::path::Path;

use nalgebra::Vector2;
use radar_io::cartesian::CartesianGrid;
use radar_io::dataset::Dataset;
use radar_keypoints::{max_pooled_embedding, place_embedding, LearnedDetector, RingSectorConfig};

/// Each scan's embedding and world position.
struct Traversal {
    positions: Vec<Vector2<f64>>,
    classical: Vec<Vec<f32>>,
    learned: Vec<Vec<f32>>,
}

fn load(dir: &str, detector: Option<&LearnedDetector>) -> Traversal {
    let world = radar_sim::read_world_poses(&Path::new(dir).join("gt/world_poses.csv"))
        .expect("gt/world_poses.csv (a simulated dataset)");
    let data = Dataset::open(Path::new(dir)).expect("dataset");
    assert_eq!(world.len(), data.len(), "{dir}: one world pose per scan");
    let ring = RingSectorConfig::default();
    let mut grid: Option<CartesianGrid> = None;
    let mut t = Traversal {
        positions: Vec::new(),
        classical: Vec::new(),
        learned: Vec::new(),
    };
    for (i, w) in world.iter().enumerate() {
        let scan = data.read_scan(i).expect("scan");
        t.positions.push(w.pose.translation.vector);
        t.classical
            .push(place_embedding(&scan, &ring).expect("ring-sector embedding"));
        if let Some(det) = detector {
            let cfg = det.geometry().cartesian_config(0.0);
            if !grid.as_ref().is_some_and(|g| g.fits(&scan)) {
                grid = Some(CartesianGrid::for_scan(cfg, &scan).expect("grid"));
            }
            let image = grid.as_ref().expect("grid").convert(&scan);
            let frame = det.process(&image).expect("keypoint model");
            t.learned.push(max_pooled_embedding(&frame));
        }
    }
    t
}

/// (recall@1, queries with a true match, queries left out).
fn recall(
    db: &Traversal,
    q: &Traversal,
    emb: impl Fn(&Traversal) -> &Vec<Vec<f32>>,
) -> (f64, usize, usize) {
    let (mut hits, mut queries, mut left_out) = (0usize, 0usize, 0usize);
    for (p, e) in q.positions.iter().zip(emb(q)) {
        if !db.positions.iter().any(|d| (d - p).norm() <= 5.0) {
            left_out += 1;
            continue;
        }
        queries += 1;
        let best = emb(db)
            .iter()
            .enumerate()
            .map(|(k, d)| (k, d.iter().zip(e).map(|(a, b)| a * b).sum::<f32>()))
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(k, _)| k);
        if best.is_some_and(|k| (db.positions[k] - p).norm() <= 5.0) {
            hits += 1;
        }
    }
    (hits as f64 / queries.max(1) as f64, queries, left_out)
}

fn main() {
    let a: Vec<String> = std::env::args().collect();
    assert!(
        a.len() == 3 || a.len() == 4,
        "usage: place_recall <mapping dataset> <query dataset> [keypoints.onnx]"
    );
    let detector = a
        .get(3)
        .map(|m| LearnedDetector::load(m, None).expect("keypoint model"));
    let db = load(&a[1], detector.as_ref());
    let q = load(&a[2], detector.as_ref());
    let (r, n, out) = recall(&db, &q, |t| &t.classical);
    println!("{{\"embedding\": \"ring-sector\", \"recall_at_1\": {r:.4}, \"queries\": {n}, \"left_out\": {out}}}");
    if let Some(m) = a.get(3) {
        let (r, n, out) = recall(&db, &q, |t| &t.learned);
        println!("{{\"embedding\": \"learned {m}\", \"recall_at_1\": {r:.4}, \"queries\": {n}, \"left_out\": {out}}}");
    }
}
