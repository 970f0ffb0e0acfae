//! The default configuration as a commented TOML document (`radar-slam config --print-default`).
//!
//! The values come from serialising the defaults, so they can never drift from the code; the
//! comments come from [`DOCS`], one line per key of this crate's sections (a test checks that
//! every key has one). Sections owned by other crates get a pointer to their rustdoc.

use std::fmt::Write as _;

use crate::{Result, SlamConfig, SlamError};

/// One line of documentation per key (`section.key`) and per section of [`SlamConfig`].
pub const DOCS: &[(&str, &str)] = &[
    ("odometry", "Frame-to-frame odometry, on the caller's thread."),
    ("odometry.method", "\"dense\" (Masking by Moving correlation) or \"keypoints\" (keypoint matching + weighted SVD)."),
    ("odometry.dense", "Dense odometry (method = \"dense\"): see radar_odom::DenseOdometryConfig for each key. A learned mask: [odometry.dense.mask] kind = \"learned\", model = \"models/mask_labels_small.onnx\" (label-supervised) or \"models/mask_mbym_small.onnx\" (pose-supervised), or \"models/mask_gate_small.onnx\" (pose-supervised, gates the classical mask: its metadata says gates = classical and the odometry matches the k-strongest image times its mask), or \"models/mask_mbym_dual_small.onnx\" (pose-supervised, dual input: masks each matched pair together; pairs are then matched consecutively, without keyframes); shipped models and their measured figures: models/README.md."),
    ("odometry.keypoints", "Keypoint odometry (method = \"keypoints\"): see radar_keypoints::odometry::KeypointOdometryConfig. The learned front end (Under the Radar): model = \"models/keypoints_utr_small.onnx\" (also read by `radar-slam odometry --method keypoints --config <this file>`); its measured figures: models/README.md."),
    ("keyframes", "When a scan becomes a keyframe: a pose-graph node and a loop-closure query."),
    ("keyframes.min_distance_m", "New keyframe once the path since the last one is at least this long, metres."),
    ("keyframes.min_rotation_deg", "... or once the yaw change since the last one is at least this, degrees."),
    ("keyframes.max_scans_between", "... or after this many scans (0 disables)."),
    ("loop_closure", "Loop detection: embedding -> index candidates -> registration at any rotation -> checks."),
    ("loop_closure.enabled", "Detect loop closures at all."),
    ("loop_closure.exclude_recent_s", "Keyframes closer in time than this to the query are never candidates, seconds."),
    ("loop_closure.candidates", "Candidates taken from the place index per query."),
    ("loop_closure.query_every_keyframes", "Query (and index) every this many keyframes; the others are only graph nodes."),
    ("loop_closure.min_similarity", "Candidates below this cosine similarity are not registered."),
    ("loop_closure.min_inlier_weight", "A registration needs at least this summed inlier weight..."),
    ("loop_closure.max_residual_m", "... and at most this RMS inlier residual, metres..."),
    ("loop_closure.max_offset_m", "... and the two keyframes at most this far apart, metres."),
    ("loop_closure.proximity_candidates", "Also register this many keyframes nearest to the current estimate (within the drift radius)."),
    ("loop_closure.proximity_radius_m", "Base radius of proximity candidates, metres."),
    ("loop_closure.proximity_drift_fraction", "Radius growth per metre travelled since the candidate (allowed drift)."),
    ("loop_closure.proximity_min_similarity", "Proximity candidates need at least this embedding similarity."),
    ("loop_closure.weak_min_inlier_weight", "Weaker registrations (at least this inlier weight) are accepted only with agreeing support (weak_min_support, weak_needs_strong_anchor)."),
    ("loop_closure.weak_max_residual_m", "Residual limit of such weak closures, metres."),
    ("loop_closure.weak_max_offset_m", "Weak closures between keyframes farther apart than this are rejected, metres (less overlap, biased registration)."),
    ("loop_closure.weak_min_support", "A weak closure needs agreeing closures in the window against at least this many distinct earlier keyframes."),
    ("loop_closure.weak_support_distinct_matches", "Count support in distinct matched keyframes other than the closure's own (registrations against one old scan are one piece of evidence)."),
    ("loop_closure.weak_needs_strong_anchor", "At least one agreeing closure must be strong: weak registrations alone never link two parts of the map."),
    ("loop_closure.consistency_window", "Query keyframes within which two weak closures must agree."),
    ("loop_closure.consistency_max_error_m", "Largest disagreement of the two closures' cycle, metres (and 2 degrees)."),
    ("loop_closure.max_closures_per_keyframe", "Accept at most this many closures per query keyframe."),
    ("loop_closure.max_chi2", "Closures with a larger chi-square error after optimisation are removed (3 dof, 16.27 = 99.9%)."),
    ("loop_closure.covariance_scale", "Multiplies the registration covariance of closures (>= 1 trusts them less)."),
    ("place_recognition", "Place embeddings and registration used for loop closure."),
    ("pose_graph", "Pose graph over keyframes."),
    ("pose_graph.covariance_floor", "Covariance eigenvalues are raised to at least this before inversion, m^2 / rad^2."),
    ("pose_graph.default_odometry_sigma_m", "Translation sigma for odometry without covariance, metres per scan."),
    ("pose_graph.default_odometry_sigma_deg", "Yaw sigma for odometry without covariance, degrees per scan."),
    ("pose_graph.optimizer", "The Levenberg-Marquardt optimiser (radar_pose_graph)."),
    ("pose_graph.optimizer.max_iterations", "Maximum iterations per optimisation."),
    ("pose_graph.optimizer.relative_tolerance", "Stop when an iteration lowers the cost by less than this fraction."),
    ("pose_graph.optimizer.loop_kernel", "Robust kernel on loop-closure edges: \"none\", \"cauchy\", \"huber\" or \"dcs\"."),
    ("pose_graph.optimizer.kernel_scale", "Kernel scale (Cauchy c / Huber delta in whitened units, DCS phi in chi2 units)."),
    ("place_recognition.resolution_m", "Cartesian resolution of the images described and registered, metres per pixel."),
    ("place_recognition.width_px", "Their width and height, pixels."),
    ("place_recognition.slant_height_m", "Reflector height relative to the antenna for the slant-range projection of those images, metres (keep it equal to odometry.dense.slant_height_m)."),
    ("place_recognition.bin_decimation", "Range bins max-pooled together in the compact scan kept per keyframe."),
    ("place_recognition.embedding_max_range_m", "Range covered by the place embedding's rings, metres."),
    ("place_recognition.embedding_rings", "Range rings of the place embedding."),
    ("place_recognition.embedding_harmonics", "Fourier harmonics of the sector profile kept per ring in the place embedding."),
    ("place_recognition.embedding_ring_normalised", "Normalise each ring of the place embedding on its own (a vehicle alongside cannot outweigh the rest)."),
    ("place_recognition.min_inliers", "Registration acceptance: at least this many inlier keypoint matches."),
    ("place_recognition.max_residual_m", "Registration acceptance: at most this weighted RMS inlier residual, metres."),
    ("threading", "Background threads (loop detection, optimisation)."),
    ("threading.deterministic", "Apply background results a fixed number of scans after their keyframe (outputs independent of timing); false: apply when ready, never wait."),
    ("threading.result_delay_scans", "Scans between a keyframe and the application of its result (deterministic mode)."),
    ("threading.loop_queue_capacity", "Keyframes waiting for loop detection at most."),
];

/// The default [`SlamConfig`] as TOML with comments.
pub fn documented_default_toml() -> Result<String> {
    let value = toml::Value::try_from(SlamConfig::default())
        .map_err(|e| SlamError::Config(e.to_string()))?;
    let mut out = String::from(
        "# radar-slam configuration: every key with its default value.\n\
         # A file needs only the keys it changes; unknown keys are errors.\n",
    );
    if let toml::Value::Table(t) = &value {
        for (key, v) in t {
            out.push_str(&document_section(key, v, DOCS));
        }
    }
    Ok(out)
}

/// One section (`[path]`, then its keys, then its sub-sections), commented from `docs`.
pub fn document_section(path: &str, value: &toml::Value, docs: &[(&str, &str)]) -> String {
    let mut out = String::new();
    let doc = |p: &str| docs.iter().find(|(k, _)| *k == p).map(|(_, d)| *d);
    let toml::Value::Table(table) = value else {
        return out;
    };
    out.push('\n');
    if let Some(d) = doc(path) {
        let _ = writeln!(out, "# {d}");
    }
    let _ = writeln!(out, "[{path}]");
    let (tables, scalars): (Vec<_>, Vec<_>) = table
        .iter()
        .partition(|(_, v)| matches!(v, toml::Value::Table(_)));
    for (key, v) in scalars {
        let p = format!("{path}.{key}");
        if let Some(d) = doc(&p) {
            let _ = writeln!(out, "# {d}");
        }
        let _ = writeln!(out, "{key} = {v}");
    }
    for (key, v) in tables {
        out.push_str(&document_section(&format!("{path}.{key}"), v, docs));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn keys(prefix: &str, v: &toml::Value, out: &mut Vec<String>) {
        if let toml::Value::Table(t) = v {
            for (k, v) in t {
                let p = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                out.push(p.clone());
                keys(&p, v, out);
            }
        }
    }

    #[test]
    fn the_documented_default_parses_back_to_the_default() {
        let text = documented_default_toml().unwrap();
        let parsed = SlamConfig::from_toml(&text).unwrap();
        assert_eq!(parsed, SlamConfig::default());
    }

    #[test]
    fn every_key_of_our_sections_is_documented() {
        let v = toml::Value::try_from(SlamConfig::default()).unwrap();
        let mut all = Vec::new();
        keys("", &v, &mut all);
        let foreign = ["odometry.dense.", "odometry.keypoints."];
        for k in all {
            if foreign.iter().any(|f| k.starts_with(f)) {
                continue;
            }
            assert!(
                DOCS.iter().any(|(d, _)| *d == k),
                "no documentation for {k}"
            );
        }
    }
}
