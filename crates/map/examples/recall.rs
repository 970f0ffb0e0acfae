//! Cross-session place recognition recall@N (UtR Fig. 5 style): the map's keyframes (one
//! traversal) are the database, every scan of another traversal of the same simulated world
//! is a query; a candidate within 5 m of the query (by `gt/world_poses.csv`) is correct.
//! Queries with no database keyframe within 5 m are left out (and counted). Candidates are
//! ranked as the localiser ranks them: the embedding's nearest `rerank_candidates`
//! re-ordered by the ring-sector grid correlation; recall by the embedding alone is printed
//! beside it.
//!
//! `cargo run -p radar-map --example recall -- <map> <mapping dataset> <query dataset>
//! <out prefix>` writes `<prefix>.csv` (N, recall), `<prefix>.svg`, `<prefix>_queries.csv`
//! (each query's rank of the first correct candidate, 0 when none in the first 25, and the
//! distances to the nearest and to the top-ranked keyframe), and prints recall@1.

use std::path::Path;

use radar_keypoints::place::RingSectorDescriptor;
use radar_map::Map;
use radar_pose_graph::PlaceIndex;
use radar_slam::{KeypointPlaces, PlaceRecognition};

const MAX_N: usize = 25;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    assert!(
        a.len() == 5,
        "usage: recall <map> <mapping dataset> <query dataset> <out prefix>"
    );
    let map = Map::load(Path::new(&a[1])).unwrap();
    let world =
        |d: &str| radar_sim::read_world_poses(&Path::new(d).join("gt/world_poses.csv")).unwrap();
    let wa = world(&a[2]);
    let wb = world(&a[3]);
    let by_ts: std::collections::HashMap<i64, radar_io::Pose2> =
        wa.iter().map(|p| (p.radar_timestamp, p.pose)).collect();
    let db: Vec<nalgebra::Vector2<f64>> = map
        .keyframes
        .iter()
        .map(|k| by_ts[&k.radar_timestamp].translation.vector)
        .collect();
    let mut index = PlaceIndex::new(map.keyframes[0].embedding.len());
    for k in &map.keyframes {
        index.add(&k.embedding);
    }
    let data = radar_io::dataset::Dataset::open(&a[3]).unwrap();
    let mut places = KeypointPlaces::new(&map.place_recognition).unwrap();
    // the localiser's second stage: the embedding's nearest `rerank` keyframes re-ordered
    // by the ring-sector grid's best-shift correlation on the compact scans
    // (`RECALL_RERANK=<n>` tries another pool size)
    let rerank = std::env::var("RECALL_RERANK")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(radar_map::LocalisationConfig::default().rerank_candidates);
    let ring = map.place_recognition.ring_sector();
    let grids: Vec<RingSectorDescriptor> = map
        .keyframes
        .iter()
        .map(|k| RingSectorDescriptor::from_scan(&map.scan(k.id).unwrap(), &ring).unwrap())
        .collect();
    let mut embedding_hits = [0usize; MAX_N];
    let mut hits = [0usize; MAX_N];
    let (mut queries, mut no_truth) = (0usize, 0usize);
    let started = std::time::Instant::now();
    // per query: rank (1-based) of the first correct candidate after re-ranking and by the
    // embedding alone (0: none in the first MAX_N), distance to the nearest database keyframe
    let mut per_query = String::from("query,rerank_rank,embedding_rank,nearest_m,top1_m\n");
    for (i, w) in wb.iter().enumerate() {
        let p = w.pose.translation.vector;
        if !db.iter().any(|q| (q - p).norm() <= 5.0) {
            no_truth += 1;
            continue;
        }
        let scan = data.read_scan(i).unwrap();
        let d = places.describe(&scan, [0.0; 3]).unwrap();
        let top = index.query(&d.embedding, 0, MAX_N.max(rerank));
        let q = RingSectorDescriptor::from_scan(&d.place.scan, &ring).unwrap();
        let mut ranked: Vec<(f64, usize)> = top
            .iter()
            .take(rerank)
            .map(|&(id, _)| (grids[id].yaw_to(&q).unwrap().1, id))
            .collect();
        ranked.sort_by(|a, b| b.0.total_cmp(&a.0));
        let reranked: Vec<usize> = ranked
            .into_iter()
            .map(|(_, id)| id)
            .chain(top.iter().skip(rerank).map(|&(id, _)| id))
            .collect();
        queries += 1;
        let rank = |order: &[usize]| {
            order
                .iter()
                .take(MAX_N)
                .position(|id| (db[*id] - p).norm() <= 5.0)
                .map_or(0, |r| r + 1)
        };
        let nearest = db
            .iter()
            .map(|q| (q - p).norm())
            .fold(f64::INFINITY, f64::min);
        let embedding_order: Vec<usize> = top.iter().map(|&(id, _)| id).collect();
        let (reranked_at, embedding_at) = (rank(&reranked), rank(&embedding_order));
        per_query.push_str(&format!(
            "{i},{reranked_at},{embedding_at},{nearest:.2},{:.2}\n",
            (db[reranked[0]] - p).norm()
        ));
        // recall@N counts the query for every N from its rank on
        for (at, counts) in [
            (embedding_at, &mut embedding_hits),
            (reranked_at, &mut hits),
        ] {
            if at > 0 {
                for h in counts.iter_mut().skip(at - 1) {
                    *h += 1;
                }
            }
        }
    }
    let recall: Vec<f64> = hits
        .iter()
        .map(|&h| h as f64 / queries.max(1) as f64)
        .collect();
    let mut csv = String::from("n,recall\n");
    for (n, r) in recall.iter().enumerate() {
        csv.push_str(&format!("{},{r:.4}\n", n + 1));
    }
    std::fs::write(format!("{}.csv", a[4]), csv).unwrap();
    std::fs::write(format!("{}_queries.csv", a[4]), per_query).unwrap();
    // a plain SVG line plot, recall against N
    let (w, h, m) = (480.0, 320.0, 40.0);
    let lo = (recall[0] - 0.05).clamp(0.0, 0.9).min(0.9);
    let x = |n: usize| m + (n as f64 - 1.0) / (MAX_N as f64 - 1.0) * (w - 2.0 * m);
    let y = |r: f64| h - m - (r - lo) / (1.0 - lo) * (h - 2.0 * m);
    let pts: Vec<String> = recall
        .iter()
        .enumerate()
        .map(|(n, r)| format!("{:.1},{:.1}", x(n + 1), y(*r)))
        .collect();
    let svg = format!(
        "<svg xmlns='http://www.w3.org/2000/svg' width='{w}' height='{h}' font-family='sans-serif' font-size='12'>\
<rect width='100%' height='100%' fill='white'/>\
<line x1='{m}' y1='{b}' x2='{r}' y2='{b}' stroke='black'/><line x1='{m}' y1='{m}' x2='{m}' y2='{b}' stroke='black'/>\
<text x='{cx}' y='{tb}'>N (candidates)</text><text x='4' y='{m}'>{one:.2}</text><text x='4' y='{b}'>{lo:.2}</text>\
<text x='{m}' y='{tt}'>cross-session recall@N within 5 m: @1 = {r1:.3} ({queries} queries)</text>\
<polyline fill='none' stroke='#d03020' stroke-width='2' points='{pts}'/></svg>\n",
        b = h - m,
        r = w - m,
        cx = w / 2.0 - 40.0,
        tb = h - 8.0,
        tt = m - 12.0,
        one = 1.0,
        r1 = recall[0],
        pts = pts.join(" ")
    );
    std::fs::write(format!("{}.svg", a[4]), svg).unwrap();
    println!(
        "recall@1 {:.4} recall@5 {:.4} recall@25 {:.4} (re-ranking {rerank}; by the embedding alone {:.4} / {:.4} / {:.4}) over {queries} queries ({no_truth} without a database keyframe within 5 m), {:.1} ms per query",
        recall[0],
        recall[4],
        recall[MAX_N - 1],
        embedding_hits[0] as f64 / queries.max(1) as f64,
        embedding_hits[4] as f64 / queries.max(1) as f64,
        embedding_hits[MAX_N - 1] as f64 / queries.max(1) as f64,
        started.elapsed().as_secs_f64() * 1e3 / queries.max(1) as f64
    );
}
