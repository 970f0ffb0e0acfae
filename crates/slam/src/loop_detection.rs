//! The loop-detection thread: place embedding -> index candidates (excluding the recent past)
//! -> metric registration at any rotation -> geometric verification.
//!
//! Keyframes arrive in order and each is answered before the next is looked at, so the
//! closures found for a keyframe depend only on the keyframes before it, never on timing.

use std::time::Instant;

use crossbeam_channel::{Receiver, Sender};
use serde::{Deserialize, Serialize};

use crate::components::PlaceRecognition;
use crate::messages::{GraphJob, KeyframeJob};
use crate::place_index::PlaceSearch;
use crate::types::{LoopClosure, Rejection};

/// Loop-closure detection and verification parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LoopClosureConfig {
    /// Detect loop closures at all. Default true.
    pub enabled: bool,
    /// Keyframes closer in time than this to the query are never candidates, seconds
    /// (DESIGN.md section 4 uses 30 s). Default 30.0.
    pub exclude_recent_s: f64,
    /// Candidates taken from the place index per query (best cosine first). Default 3.
    pub candidates: usize,
    /// Candidates below this cosine similarity are not registered. Default 0.5.
    pub min_similarity: f32,
    /// A registration needs at least this summed inlier weight. Default 20.0.
    pub min_inlier_weight: f64,
    /// ... and at most this RMS residual over inliers, metres. Default 1.0.
    pub max_residual_m: f64,
    /// ... and the two keyframes at most this far apart, metres (radar overlap). Default 40.0.
    pub max_offset_m: f64,
    /// Accept at most this many closures per query keyframe (best support first). Default 1.
    pub max_closures_per_keyframe: usize,
    /// Closures whose chi-square error after optimisation exceeds this are removed again
    /// (3 dof: 16.27 is the 99.9% quantile; set a larger value to trust registration more).
    /// Default 16.27.
    pub max_chi2: f64,
    /// Multiplies the registration covariance of closures (>= 1 trusts them less). Default 1.0.
    pub covariance_scale: f64,
}

impl Default for LoopClosureConfig {
    fn default() -> Self {
        LoopClosureConfig {
            enabled: true,
            exclude_recent_s: 30.0,
            candidates: 3,
            min_similarity: 0.5,
            min_inlier_weight: 20.0,
            max_residual_m: 1.0,
            max_offset_m: 40.0,
            max_closures_per_keyframe: 1,
            max_chi2: 16.27,
            covariance_scale: 1.0,
        }
    }
}

impl LoopClosureConfig {
    /// Checks the values, naming the offending key.
    pub fn validate(&self) -> Result<(), String> {
        let positive = [
            ("exclude_recent_s", self.exclude_recent_s),
            ("max_residual_m", self.max_residual_m),
            ("max_offset_m", self.max_offset_m),
            ("max_chi2", self.max_chi2),
            ("covariance_scale", self.covariance_scale),
        ];
        for (key, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("loop_closure.{key} must be > 0, got {v}"));
            }
        }
        if !(self.min_inlier_weight.is_finite() && self.min_inlier_weight >= 0.0) {
            return Err(format!(
                "loop_closure.min_inlier_weight must be >= 0, got {}",
                self.min_inlier_weight
            ));
        }
        if !(-1.0..=1.0).contains(&self.min_similarity) {
            return Err(format!(
                "loop_closure.min_similarity must be in [-1, 1], got {}",
                self.min_similarity
            ));
        }
        Ok(())
    }
}

/// Runs the loop-detection thread until `jobs` closes; forwards every keyframe (with its
/// closures and rejections) to the graph thread in order.
pub(crate) fn run<P: PlaceRecognition, S: PlaceSearch>(
    config: LoopClosureConfig,
    mut recogniser: P,
    mut index: S,
    jobs: Receiver<KeyframeJob>,
    graph: Sender<GraphJob>,
    in_flight: std::sync::Arc<std::sync::atomic::AtomicUsize>,
) -> crate::Result<()> {
    // Per indexed entry: keyframe index, frame, radar timestamp, mid timestamp.
    let mut indexed: Vec<IndexedKeyframe> = Vec::new();
    let mut places: Vec<P::Place> = Vec::new();
    for job in jobs {
        let mut closures = Vec::new();
        let mut rejected = Vec::new();
        let mut candidates = 0;
        let mut detection_s = 0.0;
        let queried = job.scan.is_some();
        if let Some(scan) = &job.scan {
            let started = Instant::now();
            let result = detect(
                &config,
                &mut recogniser,
                &mut index,
                &indexed,
                &places,
                &job,
                scan,
            );
            in_flight.fetch_sub(1, std::sync::atomic::Ordering::SeqCst);
            let (place, found) = match result {
                Ok(v) => v,
                Err(e) => {
                    // The graph thread reports it; stop here.
                    let _ = graph.send(GraphJob::failed(job, e));
                    return Ok(());
                }
            };
            candidates = found.candidates;
            closures = found.accepted;
            rejected = found.rejected;
            indexed.push(IndexedKeyframe {
                keyframe: job.keyframe,
                frame: job.frame,
                radar_timestamp: job.radar_timestamp,
                timestamp: job.timestamp,
            });
            places.push(place);
            detection_s = started.elapsed().as_secs_f64();
        }
        let out = GraphJob {
            keyframe: job.keyframe,
            edge: job.edge,
            queried,
            candidates,
            closures,
            rejected,
            detection_s,
            error: None,
        };
        if graph.send(out).is_err() {
            break;
        }
    }
    Ok(())
}

struct IndexedKeyframe {
    keyframe: usize,
    frame: usize,
    radar_timestamp: radar_io::TimestampUs,
    timestamp: radar_io::TimestampUs,
}

struct Found {
    candidates: usize,
    accepted: Vec<LoopClosure>,
    rejected: Vec<(LoopClosure, Rejection)>,
}

fn detect<P: PlaceRecognition, S: PlaceSearch>(
    config: &LoopClosureConfig,
    recogniser: &mut P,
    index: &mut S,
    indexed: &[IndexedKeyframe],
    places: &[P::Place],
    job: &KeyframeJob,
    scan: &radar_io::PolarScan,
) -> crate::Result<(P::Place, Found)> {
    let description = recogniser.describe(scan)?;
    let mut found = Found {
        candidates: 0,
        accepted: Vec::new(),
        rejected: Vec::new(),
    };
    if config.enabled && !indexed.is_empty() {
        let horizon = job.timestamp - (config.exclude_recent_s * 1e6) as i64;
        // Entries are in time order: the recent ones are a suffix.
        let old = indexed.partition_point(|k| k.timestamp < horizon);
        let exclude_recent = indexed.len() - old;
        if old > 0 {
            let hits = index.query(&description.embedding, exclude_recent, config.candidates);
            let mut verified = Vec::new();
            for (entry, similarity) in hits {
                if entry >= old || similarity < config.min_similarity {
                    continue;
                }
                found.candidates += 1;
                let Some(reg) = recogniser.register(&description.place, &places[entry])? else {
                    continue;
                };
                let candidate = &indexed[entry];
                let closure = LoopClosure {
                    query_keyframe: job.keyframe,
                    match_keyframe: candidate.keyframe,
                    query_frame: job.frame,
                    match_frame: candidate.frame,
                    query_radar_timestamp: job.radar_timestamp,
                    match_radar_timestamp: candidate.radar_timestamp,
                    pose: reg.pose,
                    covariance: reg.covariance * config.covariance_scale,
                    similarity,
                    inlier_weight: reg.inlier_weight,
                    residual_m: reg.residual_m,
                };
                if !(reg.inlier_weight >= config.min_inlier_weight
                    && reg.residual_m <= config.max_residual_m)
                {
                    found.rejected.push((closure, Rejection::Geometry));
                } else if reg.pose.translation.vector.norm() > config.max_offset_m {
                    found.rejected.push((closure, Rejection::Distance));
                } else {
                    verified.push(closure);
                }
            }
            // Best support first; ties by older match for a fixed order.
            verified.sort_by(|a, b| {
                b.inlier_weight
                    .total_cmp(&a.inlier_weight)
                    .then(a.match_keyframe.cmp(&b.match_keyframe))
            });
            verified.truncate(config.max_closures_per_keyframe);
            found.accepted = verified;
        }
    }
    index.add(&description.embedding);
    Ok((description.place, found))
}
