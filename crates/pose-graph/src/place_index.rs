//! Loop-closure candidate search: exact cosine similarity over stored place embeddings.

use rayon::prelude::*;

use crate::error::{PoseGraphError, Result};

/// Rows scored per parallel task.
const CHUNK_ROWS: usize = 2048;
/// Below this many multiply-adds a query runs on the calling thread.
const PARALLEL_WORK: usize = 1 << 21;

/// Place embeddings (f32 vectors of a fixed dimension, stored L2-normalised) with exact
/// best-cosine queries that exclude the most recent places (the recent past always looks
/// alike). Brute force over contiguous rows with a dot product the compiler vectorises,
/// split over rayon tasks for large indices: a 256-d query over 100k places is a few ms.
#[derive(Clone, Debug)]
pub struct PlaceIndex {
    dim: usize,
    data: Vec<f32>,
    invalid: usize,
}

#[inline]
fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0.0f32; 16];
    let mut ca = a.chunks_exact(16);
    let mut cb = b.chunks_exact(16);
    for (x, y) in (&mut ca).zip(&mut cb) {
        for l in 0..16 {
            acc[l] += x[l] * y[l];
        }
    }
    let tail: f32 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| x * y)
        .sum();
    acc.iter().sum::<f32>() + tail
}

/// Keeps the `k` best `(index, score)` sorted by descending score (ties: lower index first).
fn push_top(top: &mut Vec<(usize, f32)>, k: usize, item: (usize, f32)) {
    if top.len() == k && top.last().is_some_and(|l| l.1 >= item.1) {
        return;
    }
    let pos = top.partition_point(|t| t.1 > item.1 || (t.1 == item.1 && t.0 < item.0));
    top.insert(pos, item);
    top.truncate(k);
}

impl PlaceIndex {
    /// An empty index for embeddings of `dim` values.
    pub fn new(dim: usize) -> Self {
        Self {
            dim,
            data: Vec::new(),
            invalid: 0,
        }
    }

    /// Embedding dimension.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Number of places stored.
    pub fn len(&self) -> usize {
        self.data.len() / self.dim.max(1)
    }

    /// True when no place is stored.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Places stored as "matches nothing" because their embedding was invalid (see [`Self::add`]).
    pub fn invalid_count(&self) -> usize {
        self.invalid
    }

    fn normalised(&self, embedding: &[f32]) -> Result<Vec<f32>> {
        if embedding.len() != self.dim || self.dim == 0 {
            return Err(PoseGraphError::InvalidArgument(format!(
                "embedding has {} values, the index holds {}",
                embedding.len(),
                self.dim
            )));
        }
        if embedding.iter().any(|v| !v.is_finite()) {
            return Err(PoseGraphError::NonFinite {
                what: "place embedding".into(),
            });
        }
        let norm = embedding
            .iter()
            .map(|v| (*v as f64) * (*v as f64))
            .sum::<f64>()
            .sqrt();
        if norm == 0.0 {
            return Err(PoseGraphError::InvalidArgument(
                "place embedding is all zeros".into(),
            ));
        }
        Ok(embedding
            .iter()
            .map(|v| (*v as f64 / norm) as f32)
            .collect())
    }

    /// Stores a place and returns its index (0, 1, 2, ... in insertion order). Errors on a
    /// wrong dimension, non-finite values or an all-zero embedding.
    pub fn try_add(&mut self, embedding: &[f32]) -> Result<usize> {
        let v = self.normalised(embedding)?;
        self.data.extend_from_slice(&v);
        Ok(self.len() - 1)
    }

    /// Stores a place and returns its index. An invalid embedding (wrong dimension, non-finite,
    /// all zeros) still takes an index, so indices stay aligned with the caller's frames, but
    /// is stored as zeros: it never matches (cosine 0) and is counted by
    /// [`Self::invalid_count`]. Use [`Self::try_add`] to get the error instead.
    pub fn add(&mut self, embedding: &[f32]) -> usize {
        match self.try_add(embedding) {
            Ok(k) => k,
            Err(_) => {
                self.invalid += 1;
                self.data.extend(std::iter::repeat_n(0.0, self.dim.max(1)));
                self.len() - 1
            }
        }
    }

    /// The `k` stored places most similar to `embedding` (cosine similarity, descending),
    /// among all but the `exclude_recent` most recently added. Errors on an invalid query.
    pub fn try_query(
        &self,
        embedding: &[f32],
        exclude_recent: usize,
        k: usize,
    ) -> Result<Vec<(usize, f32)>> {
        let q = self.normalised(embedding)?;
        let searchable = self.len().saturating_sub(exclude_recent);
        if k == 0 || searchable == 0 {
            return Ok(Vec::new());
        }
        let rows = &self.data[..searchable * self.dim];
        let scan = |(c, chunk): (usize, &[f32])| {
            let mut top = Vec::with_capacity(k + 1);
            for (r, row) in chunk.chunks_exact(self.dim).enumerate() {
                push_top(&mut top, k, (c * CHUNK_ROWS + r, dot(&q, row)));
            }
            top
        };
        let chunks = rows.chunks(CHUNK_ROWS * self.dim).enumerate();
        let partial: Vec<Vec<(usize, f32)>> = if rows.len() >= PARALLEL_WORK {
            rows.par_chunks(CHUNK_ROWS * self.dim)
                .enumerate()
                .map(scan)
                .collect()
        } else {
            chunks.map(scan).collect()
        };
        let mut top = Vec::with_capacity(k + 1);
        for item in partial.into_iter().flatten() {
            push_top(&mut top, k, item);
        }
        Ok(top)
    }

    /// As [`Self::try_query`], returning no matches for an invalid query (wrong dimension,
    /// non-finite or all-zero embedding).
    pub fn query(&self, embedding: &[f32], exclude_recent: usize, k: usize) -> Vec<(usize, f32)> {
        self.try_query(embedding, exclude_recent, k)
            .unwrap_or_default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_best_matches_excluding_recent() {
        let mut idx = PlaceIndex::new(3);
        assert_eq!(idx.add(&[1.0, 0.0, 0.0]), 0);
        assert_eq!(idx.add(&[0.0, 2.0, 0.0]), 1);
        assert_eq!(idx.add(&[1.0, 1.0, 0.0]), 2);
        assert_eq!(idx.add(&[1.0, 0.1, 0.0]), 3);
        let r = idx.query(&[3.0, 0.0, 0.0], 0, 2);
        assert_eq!(r.iter().map(|x| x.0).collect::<Vec<_>>(), vec![0, 3]);
        assert!((r[0].1 - 1.0).abs() < 1e-6);
        let r = idx.query(&[3.0, 0.0, 0.0], 1, 2);
        assert_eq!(r.iter().map(|x| x.0).collect::<Vec<_>>(), vec![0, 2]);
        assert!(idx.query(&[1.0, 0.0, 0.0], 4, 3).is_empty());
        assert!(idx.try_query(&[1.0, 0.0], 0, 1).is_err());
        assert_eq!(idx.add(&[f32::NAN, 0.0, 0.0]), 4);
        assert_eq!(idx.invalid_count(), 1);
    }
}
