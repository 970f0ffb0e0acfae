//! Cross-session place recognition in heavy traffic (issue 16): the place embedding of a
//! scan taken on another day, with 20 moving vehicles in range, must find the map keyframe
//! at the same place. The ring-normalised embedding (the default) against the earlier one
//! (`RingSectorConfig::LEGACY`), on the same simulated drives, ranked as map localisation
//! ranks its candidates.

use radar_keypoints::RingSectorDescriptor;
use radar_sim::{SimConfig, Simulator, TraversalConfig};
use radar_slam::{KeypointPlaces, PlaceRecognition, PlaceRecognitionConfig, SweptScan};

fn traversal(world_seed: u64, seed: u64, seconds: f64, traffic: f64, offset_m: f64) -> Simulator {
    Simulator::new(SimConfig {
        traversal: TraversalConfig {
            world_seed: Some(world_seed),
            start_offset_m: offset_m,
            ..TraversalConfig::default()
        },
        ..SimConfig::quick(seconds, seed, traffic)
    })
    .unwrap()
}

/// Recall@1 as the localiser ranks (the embedding's nearest `rerank_candidates` re-ordered
/// by the ring-sector grid correlation on the compact scans) and by the embedding alone: the
/// share of `queries`' scans whose best `database` scan (every 2nd) lies within 5 m of it in
/// the world, over the queries with a database scan within 5 m.
fn recall_at_1(
    config: &PlaceRecognitionConfig,
    database: &Simulator,
    queries: &Simulator,
) -> (f64, f64) {
    let mut places = KeypointPlaces::new(config).unwrap();
    let ring = config.ring_sector();
    let grid = |place: &SweptScan| RingSectorDescriptor::from_scan(&place.scan, &ring).unwrap();
    // (embedding, ring-sector grid of the compact scan, world position)
    let db: Vec<_> = (0..database.len())
        .step_by(2)
        .map(|k| {
            let s = database.scan(k);
            let d = places.describe(&s.scan, [0.0; 3]).unwrap();
            let g = grid(&d.place);
            (d.embedding, g, s.pose.translation.vector)
        })
        .collect();
    let (mut hits, mut embedding_hits, mut asked) = (0, 0, 0);
    for k in 0..queries.len() {
        let s = queries.scan(k);
        // only places the map has seen
        let p = s.pose.translation.vector;
        if !db.iter().any(|d| (d.2 - p).norm() <= 5.0) {
            continue;
        }
        asked += 1;
        let q = places.describe(&s.scan, [0.0; 3]).unwrap();
        let mut ranked: Vec<(f32, usize)> = db
            .iter()
            .enumerate()
            .map(|(i, d)| (radar_keypoints::place::cosine(&d.0, &q.embedding), i))
            .collect();
        ranked.sort_by(|a, b| b.0.total_cmp(&a.0));
        ranked.truncate(radar_map::LocalisationConfig::default().rerank_candidates);
        let correct = |i: usize| (db[i].2 - p).norm() <= 5.0;
        embedding_hits += correct(ranked[0].1) as usize;
        let qg = grid(&q.place);
        let best = ranked
            .iter()
            .map(|&(_, i)| (db[i].1.yaw_to(&qg).unwrap().1, i))
            .max_by(|a, b| a.0.total_cmp(&b.0))
            .unwrap();
        hits += correct(best.1) as usize;
    }
    assert!(
        asked >= queries.len() / 2,
        "{asked} of {} queries on the map",
        queries.len()
    );
    (
        hits as f64 / asked as f64,
        embedding_hits as f64 / asked as f64,
    )
}

/// (re-ranked, embedding alone) recall@1 of the default and of the legacy embedding.
type Recalls = ((f64, f64), (f64, f64));

#[test]
fn a_scan_in_heavy_traffic_finds_its_place_on_a_quiet_day_s_map() {
    let legacy_config = PlaceRecognitionConfig::default()
        .with_embedding(&radar_keypoints::RingSectorConfig::LEGACY);
    let mut recalls: Vec<Recalls> = Vec::new();
    for world in [61, 62] {
        // the map's day: 4 vehicles; the query's: 20, started 15 m along the route
        let mapping = traversal(world, 1, 40.0, 4.0, 0.0);
        let day2 = traversal(world, 2, 25.0, 20.0, 15.0);
        let new = recall_at_1(&PlaceRecognitionConfig::default(), &mapping, &day2);
        let legacy = recall_at_1(&legacy_config, &mapping, &day2);
        eprintln!(
            "world {world}: recall@1 {:.3} (embedding alone {:.3}); legacy embedding {:.3} ({:.3})",
            new.0, new.1, legacy.0, legacy.1
        );
        assert!(
            new.0 >= 0.93,
            "world {world}: recall@1 {:.3} in traffic",
            new.0
        );
        recalls.push((new, legacy));
    }
    let mean =
        |pick: fn(&Recalls) -> f64| recalls.iter().map(pick).sum::<f64>() / recalls.len() as f64;
    let (new, legacy) = (mean(|r| r.0 .0), mean(|r| r.1 .0));
    let (new_alone, legacy_alone) = (mean(|r| r.0 .1), mean(|r| r.1 .1));
    assert!(new >= 0.95, "recall@1 {new:.3} in traffic ({recalls:?})");
    assert!(
        new >= legacy + 0.05,
        "re-ranked: ring-normalised {new:.3} vs legacy {legacy:.3}"
    );
    // the embedding itself, before re-ranking (0.65 / 0.84 against 0.14 / 0.40 measured)
    assert!(
        new_alone >= legacy_alone + 0.2,
        "embedding alone: ring-normalised {new_alone:.3} vs legacy {legacy_alone:.3}"
    );
}
