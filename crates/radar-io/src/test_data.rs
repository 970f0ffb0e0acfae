//! Locating the real test data outside the repository.
//!
//! The sample lives outside the repository at `../shared/data/oxford` (DESIGN.md section 8).
//! `RADAR_SLAM_OXFORD` overrides the location. When it is absent, tests skip with a message,
//! unless `RADAR_SLAM_REQUIRE_REAL_DATA=1`, where its absence is a failure.

use std::path::PathBuf;

/// The workspace root (the folder holding the top-level `Cargo.toml`).
pub fn workspace_root() -> PathBuf {
    // crates/radar-io -> workspace root
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The Oxford sample root (`.../oxford`, holding `tiny/` and `full_seq_1/`), or `None`
/// (after printing why) when it is absent and not required.
///
/// # Panics
/// When the data is absent and `RADAR_SLAM_REQUIRE_REAL_DATA=1`.
pub fn oxford_root() -> Option<PathBuf> {
    let root = std::env::var_os("RADAR_SLAM_OXFORD")
        .map(PathBuf::from)
        .unwrap_or_else(|| workspace_root().join("../shared/data/oxford"));
    if root.join("tiny/radar").is_dir() {
        return Some(root);
    }
    if std::env::var("RADAR_SLAM_REQUIRE_REAL_DATA").as_deref() == Ok("1") {
        panic!(
            "real Oxford data required (RADAR_SLAM_REQUIRE_REAL_DATA=1) but not found at {}",
            root.display()
        );
    }
    eprintln!("skipped: real Oxford data not found at {}", root.display());
    None
}

/// The tiny 11-scan Oxford dataset folder, if present (see [`oxford_root`]).
pub fn oxford_tiny() -> Option<PathBuf> {
    oxford_root().map(|r| r.join("tiny"))
}

/// The pose-graph benchmark folder `../shared/data/posegraph`, if present.
pub fn posegraph_root() -> Option<PathBuf> {
    let root = std::env::var_os("RADAR_SLAM_POSEGRAPH")
        .map(PathBuf::from)
        .unwrap_or_else(|| workspace_root().join("../shared/data/posegraph"));
    if root.join("M3500.g2o").is_file() {
        return Some(root);
    }
    if std::env::var("RADAR_SLAM_REQUIRE_REAL_DATA").as_deref() == Ok("1") {
        panic!(
            "pose-graph data required but not found at {}",
            root.display()
        );
    }
    eprintln!("skipped: pose-graph data not found at {}", root.display());
    None
}
