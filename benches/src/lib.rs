//! Shared helpers for the benchmarks (locating the real data).
