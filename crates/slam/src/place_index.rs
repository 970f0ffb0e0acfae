//! The place index the loop-detection thread searches.

/// A growing set of L2-normalised embeddings searchable by cosine similarity.
pub(crate) trait PlaceSearch: Send + 'static {
    /// Adds an embedding; entries are numbered 0, 1, ... in insertion order.
    fn add(&mut self, embedding: &[f32]);
    /// The `k` most similar entries, best first, ignoring the `exclude_recent` newest ones.
    fn query(&self, embedding: &[f32], exclude_recent: usize, k: usize) -> Vec<(usize, f32)>;
}
