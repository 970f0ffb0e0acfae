//! PlaceIndex: exact top-k cosine search against a naive reference, on both the sequential
//! and the parallel path; invalid input.

use radar_pose_graph::PlaceIndex;

/// Deterministic pseudo-random values in [-1, 1).
fn values(seed: u64, n: usize) -> Vec<f32> {
    let mut s = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    (0..n)
        .map(|_| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
        })
        .collect()
}

fn naive(data: &[Vec<f32>], q: &[f32], exclude: usize, k: usize) -> Vec<usize> {
    let norm = |v: &[f32]| v.iter().map(|x| (*x as f64).powi(2)).sum::<f64>().sqrt();
    let mut scored: Vec<(usize, f64)> = data[..data.len().saturating_sub(exclude)]
        .iter()
        .enumerate()
        .map(|(i, v)| {
            (
                i,
                v.iter()
                    .zip(q)
                    .map(|(a, b)| *a as f64 * *b as f64)
                    .sum::<f64>()
                    / (norm(v) * norm(q)),
            )
        })
        .collect();
    scored.sort_by(|a, b| b.1.total_cmp(&a.1));
    scored.into_iter().take(k).map(|x| x.0).collect()
}

fn check(n: usize, dim: usize) {
    let data: Vec<Vec<f32>> = (0..n).map(|i| values(i as u64, dim)).collect();
    let mut index = PlaceIndex::new(dim);
    for (i, v) in data.iter().enumerate() {
        assert_eq!(index.add(v), i);
    }
    assert_eq!(index.len(), n);
    for (qi, &(exclude, k)) in [(0usize, 5usize), (30, 10), (n - 3, 7), (0, n + 5)]
        .iter()
        .enumerate()
    {
        // A query close to a stored place plus noise, and a random one.
        let mut q = data[(qi * 7919) % n].clone();
        for (x, e) in q.iter_mut().zip(values(1000 + qi as u64, dim)) {
            *x += 0.3 * e;
        }
        for query in [q, values(5000 + qi as u64, dim)] {
            let got = index.query(&query, exclude, k);
            let want = naive(&data, &query, exclude, k);
            assert_eq!(got.len(), want.len());
            // Same set in the same order, allowing swaps of near-ties (f32 vs f64 scores).
            for (g, w) in got.iter().zip(&want) {
                if g.0 != *w {
                    let sw = naive(&data, &query, exclude, n)
                        .iter()
                        .position(|x| x == w)
                        .unwrap();
                    let sg = naive(&data, &query, exclude, n)
                        .iter()
                        .position(|x| *x == g.0)
                        .unwrap();
                    assert!(sw.abs_diff(sg) <= 1, "rank mismatch {g:?} vs {w}");
                }
            }
            assert!(got.windows(2).all(|p| p[0].1 >= p[1].1));
            assert!(got
                .iter()
                .all(|(i, s)| *i < n - exclude.min(n) && (-1.0001..=1.0001).contains(s)));
        }
    }
}

#[test]
fn sequential_path_matches_naive_search() {
    check(500, 37);
}

#[test]
fn parallel_path_matches_naive_search() {
    // 20000 x 128 values: above the parallel threshold, several chunks.
    check(20_000, 128);
}

#[test]
fn invalid_embeddings() {
    let mut index = PlaceIndex::new(4);
    assert!(index.try_add(&[1.0, 2.0]).is_err());
    assert!(index.try_add(&[0.0; 4]).is_err());
    assert!(index.try_add(&[f32::INFINITY, 0.0, 0.0, 0.0]).is_err());
    assert_eq!(index.add(&[1.0, 2.0]), 0);
    assert_eq!(index.add(&[0.0, 0.0, 1.0, 0.0]), 1);
    assert_eq!(index.invalid_count(), 1);
    // The invalid place never matches; the valid one does.
    assert_eq!(index.query(&[0.0, 0.0, 1.0, 0.0], 0, 1), vec![(1, 1.0)]);
    assert!(index.query(&[1.0, 0.0], 0, 1).is_empty());
    assert!(index.try_query(&[f32::NAN; 4], 0, 1).is_err());
    assert!(index.query(&[1.0, 0.0, 0.0, 0.0], 0, 0).is_empty());
}
