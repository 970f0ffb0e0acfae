//! The loop-detection thread: place embedding -> index candidates (excluding the recent past)
//! -> metric registration at any rotation -> geometric verification.
//!
//! Keyframes arrive in order and each is answered before the next is looked at, so the
//! closures found for a keyframe depend only on the keyframes before it, never on timing.

use std::time::Instant;

use crossbeam_channel::{Receiver, Sender};
use serde::{Deserialize, Serialize};

use crate::closure_support::SupportWindow;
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
    /// Candidates taken from the place index per query (best cosine first). Default 2.
    pub candidates: usize,
    /// Query (and index) every this many keyframes; the others are only graph nodes.
    /// Default 2.
    pub query_every_keyframes: usize,
    /// Candidates below this cosine similarity are not registered. Default 0.91, for the
    /// ring-normalised embedding (`place_recognition.embedding_ring_normalised`): over the
    /// queries of five simulated days (4-20 vehicles, three worlds) the similarity of each
    /// query's best true match (within 5 m) has median 0.94 and 10th percentile 0.90, its
    /// best false one (beyond 30 m) median 0.89; at 0.91, 83 % of queries keep their true
    /// match above the bar and 2.4 % have a false one above it, where the earlier
    /// embedding at 0.95 kept 56 % with 2.7 % false. Verification at any rotation,
    /// compensating each scan's sweep, refuses the look-alikes that pass. A configuration
    /// with `RingSectorConfig::LEGACY`'s embedding needs the earlier 0.95.
    pub min_similarity: f32,
    /// A registration needs at least this inlier weight (keypoint registration: the inlier
    /// share of the match weight, in [0, 1]). Default 0.8.
    pub min_inlier_weight: f64,
    /// ... and at most this RMS residual over inliers, metres. Default 0.3.
    pub max_residual_m: f64,
    /// ... and the two keyframes at most this far apart, metres (radar overlap). Default 40.0.
    pub max_offset_m: f64,
    /// Also register the `proximity_candidates` keyframes nearest to the query's current
    /// pose estimate among those within `proximity_radius_m + proximity_drift_fraction *
    /// (path travelled since the candidate)`, whatever their embedding similarity (as long
    /// as it is at least `proximity_min_similarity`). Default 2 (0 disables).
    pub proximity_candidates: usize,
    /// Base search radius of proximity candidates, metres. Default 15.0.
    pub proximity_radius_m: f64,
    /// Growth of the proximity radius with the path travelled since the candidate (the
    /// odometry drift to allow for). Default 0.05 (5 %).
    pub proximity_drift_fraction: f64,
    /// Proximity candidates need at least this embedding similarity. Default 0.88 (a
    /// permissive floor: the candidates are already near the estimate and verified; on six
    /// simulated drives 0.88 gave 4-348 closures, none false, and 0.85 one false closure;
    /// the earlier embedding used 0.9).
    pub proximity_min_similarity: f32,
    /// A registration below the strong thresholds but with at least this inlier weight (and
    /// at most `weak_max_residual_m`) is accepted only when closures within
    /// `consistency_window` query keyframes agree with it through the odometry between them
    /// (see `weak_min_support`). Default 0.6.
    pub weak_min_inlier_weight: f64,
    /// Residual limit of such weak closures, metres. Default 0.36.
    pub weak_max_residual_m: f64,
    /// Weak closures with the two keyframes farther apart than this are rejected (as
    /// `Distance`), metres: the registration images overlap less as the offset grows and weak
    /// registrations get biased. On the simulated 9 km traversal weak closures at 30-40 m
    /// were 7 within 1 m / 3 degrees, 8 off by 1-5 m (three of them accepted, agreeing with
    /// each other) and 9 false; below 30 m, 97 good and 2 off by 1-5 m. Default 30.0.
    pub weak_max_offset_m: f64,
    /// A weak closure is accepted once closures in the window against at least this many
    /// distinct earlier keyframes (other than its own match) agree with it. Default 1 (with
    /// `weak_needs_strong_anchor`, that one must be a strong closure).
    pub weak_min_support: usize,
    /// Count the support of a weak closure in distinct matched keyframes, excluding its own
    /// match: registrations against one earlier scan share its ambiguity (a symmetric
    /// intersection fools them all the same way) and are one piece of evidence. `false`
    /// counts every agreeing closure. Default true.
    pub weak_support_distinct_matches: bool,
    /// At least one agreeing closure must be strong: weak registrations alone never open a
    /// new link between two parts of the map (an aliased street gives a whole cluster of
    /// mutually consistent weak closures against consecutive old keyframes: 225 m / 80
    /// degrees off on the simulated 9 km traversal; no strong registration was false there).
    /// Default true.
    pub weak_needs_strong_anchor: bool,
    /// Query keyframes within which weak closures must agree. Default 12.
    pub consistency_window: usize,
    /// Largest disagreement of the cycle closure1 * odometry = odometry * closure2, metres.
    /// Default 1.0 (and 2 degrees).
    pub consistency_max_error_m: f64,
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
            candidates: 2,
            query_every_keyframes: 2,
            min_similarity: 0.91,
            min_inlier_weight: 0.8,
            max_residual_m: 0.3,
            max_offset_m: 40.0,
            proximity_candidates: 2,
            proximity_radius_m: 15.0,
            proximity_drift_fraction: 0.05,
            proximity_min_similarity: 0.88,
            weak_min_inlier_weight: 0.6,
            weak_max_residual_m: 0.36,
            weak_max_offset_m: 30.0,
            weak_min_support: 1,
            weak_support_distinct_matches: true,
            weak_needs_strong_anchor: true,
            consistency_window: 12,
            consistency_max_error_m: 1.0,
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
            ("proximity_radius_m", self.proximity_radius_m),
            ("weak_max_offset_m", self.weak_max_offset_m),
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
        if self.query_every_keyframes == 0 {
            return Err("loop_closure.query_every_keyframes must be >= 1".into());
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
    // Odometry pose of every keyframe (chained edges), for the consistency of weak closures.
    let mut odometry: Vec<radar_io::Pose2> = Vec::new();
    let mut support = SupportWindow::default();
    for job in jobs {
        let prev = odometry
            .last()
            .copied()
            .unwrap_or_else(radar_io::Pose2::identity);
        odometry.push(match &job.edge {
            Some(e) => prev * e.measurement,
            None => radar_io::Pose2::identity(),
        });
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
                Known {
                    indexed: &indexed,
                    places: &places,
                    odometry: &odometry,
                },
                &job,
                scan,
            );
            in_flight.fetch_sub(1, std::sync::atomic::Ordering::SeqCst);
            let (place, mut found) = match result {
                Ok(v) => v,
                Err(e) => {
                    // The graph thread reports it; stop here.
                    let _ = graph.send(GraphJob::failed(job, e));
                    return Ok(());
                }
            };
            candidates = found.candidates;
            closures = std::mem::take(&mut found.accepted);
            rejected = std::mem::take(&mut found.rejected);
            support.add_strong(&closures);
            for c in std::mem::take(&mut found.weak) {
                let taken = closures
                    .iter()
                    .any(|x| x.query_keyframe == c.query_keyframe);
                closures.extend(support.offer_weak(&config, &odometry, c, taken));
            }
            // Weak closures that left the window unconfirmed are rejected.
            rejected.extend(support.expire(&config, job.keyframe));
            indexed.push(IndexedKeyframe {
                keyframe: job.keyframe,
                frame: job.frame,
                radar_timestamp: job.radar_timestamp,
                timestamp: job.timestamp,
                estimate: job.estimate,
                path_m: job.path_m,
                embedding: found.embedding,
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
    estimate: radar_io::Pose2,
    path_m: f64,
    embedding: Vec<f32>,
}

fn cosine(a: &[f32], b: &[f32]) -> f32 {
    if a.len() != b.len() {
        return 0.0;
    }
    let dot: f32 = a.iter().zip(b).map(|(x, y)| x * y).sum();
    let na: f32 = a.iter().map(|x| x * x).sum::<f32>().sqrt();
    let nb: f32 = b.iter().map(|x| x * x).sum::<f32>().sqrt();
    if na > 0.0 && nb > 0.0 {
        dot / (na * nb)
    } else {
        0.0
    }
}

struct Found {
    weak: Vec<LoopClosure>,
    embedding: Vec<f32>,
    candidates: usize,
    accepted: Vec<LoopClosure>,
    rejected: Vec<(LoopClosure, Rejection)>,
}

/// What the loop thread knows about the keyframes before the query.
struct Known<'a, Place> {
    /// Indexed (queried) keyframes, in time order.
    indexed: &'a [IndexedKeyframe],
    /// Their places, same order.
    places: &'a [Place],
    /// Dead-reckoned pose of every keyframe so far, the query's included.
    odometry: &'a [radar_io::Pose2],
}

fn detect<P: PlaceRecognition, S: PlaceSearch>(
    config: &LoopClosureConfig,
    recogniser: &mut P,
    index: &mut S,
    known: Known<'_, P::Place>,
    job: &KeyframeJob,
    scan: &radar_io::PolarScan,
) -> crate::Result<(P::Place, Found)> {
    let Known {
        indexed,
        places,
        odometry,
    } = known;
    let description = recogniser.describe(scan, job.twist)?;
    let mut found = Found {
        weak: Vec::new(),
        embedding: Vec::new(),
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
            let mut hits: Vec<(usize, f32)> = index
                .query(&description.embedding, exclude_recent, config.candidates)
                .into_iter()
                .filter(|&(entry, s)| entry < old && s >= config.min_similarity)
                .collect();
            // Proximity candidates: nearest to the current estimate within the drift radius.
            let here = job.estimate.translation.vector;
            let mut near: Vec<(f64, usize)> = indexed[..old]
                .iter()
                .enumerate()
                .filter_map(|(entry, k)| {
                    let d = (k.estimate.translation.vector - here).norm();
                    let radius = config.proximity_radius_m
                        + config.proximity_drift_fraction * (job.path_m - k.path_m).max(0.0);
                    (d <= radius).then_some((d, entry))
                })
                .collect();
            near.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            let mut taken = 0;
            for (_, entry) in near {
                if taken == config.proximity_candidates {
                    break;
                }
                if hits.iter().any(|h| h.0 == entry) {
                    continue;
                }
                let s = cosine(&description.embedding, &indexed[entry].embedding);
                if s >= config.proximity_min_similarity {
                    hits.push((entry, s));
                    taken += 1;
                }
            }
            let mut verified = Vec::new();
            for (entry, similarity) in hits {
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
                    odometry_prediction: match (
                        odometry.get(candidate.keyframe),
                        odometry.get(job.keyframe),
                    ) {
                        (Some(m), Some(q)) => m.inverse() * q,
                        _ => radar_io::Pose2::identity(),
                    },
                    path_between_m: (job.path_m - candidate.path_m).max(0.0),
                };
                let strong = reg.inlier_weight >= config.min_inlier_weight
                    && reg.residual_m <= config.max_residual_m;
                let weak = reg.inlier_weight >= config.weak_min_inlier_weight
                    && reg.residual_m <= config.weak_max_residual_m;
                let offset_m = reg.pose.translation.vector.norm();
                if offset_m > config.max_offset_m {
                    found.rejected.push((closure, Rejection::Distance));
                } else if strong {
                    verified.push(closure);
                } else if weak && offset_m > config.weak_max_offset_m {
                    found.rejected.push((closure, Rejection::Distance));
                } else if weak {
                    found.weak.push(closure);
                } else {
                    found.rejected.push((closure, Rejection::Geometry));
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
    found.embedding = description.embedding;
    Ok((description.place, found))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::components::{PlaceDescription, Registration};
    use nalgebra::Matrix3;
    use radar_io::{pose_from_xyyaw, PolarScan, Pose2};

    /// Every keyframe looks the same; every registration returns `offset_m` ahead with the
    /// given support (strong from 0.8).
    struct Fixed {
        offset_m: f64,
        inlier_weight: f64,
    }

    impl PlaceRecognition for Fixed {
        type Place = ();
        fn describe(&mut self, _: &PolarScan, _: [f64; 3]) -> crate::Result<PlaceDescription<()>> {
            Ok(PlaceDescription {
                embedding: vec![1.0, 0.0],
                place: (),
            })
        }
        fn register(&mut self, _: &(), _: &()) -> crate::Result<Option<Registration>> {
            Ok(Some(Registration {
                pose: pose_from_xyyaw(self.offset_m, 0.0, 0.0),
                covariance: Matrix3::identity() * 0.01,
                inlier_weight: self.inlier_weight,
                // Within the strong limit for strong support, the weak one otherwise.
                residual_m: if self.inlier_weight >= 0.8 { 0.2 } else { 0.32 },
            }))
        }
    }

    struct All(usize);

    impl PlaceSearch for All {
        fn add(&mut self, _: &[f32]) {
            self.0 += 1;
        }
        fn query(&self, _: &[f32], exclude_recent: usize, k: usize) -> Vec<(usize, f32)> {
            (0..self.0.saturating_sub(exclude_recent))
                .take(k)
                .map(|i| (i, 1.0))
                .collect()
        }
    }

    fn scan() -> PolarScan {
        PolarScan {
            timestamps: vec![0; 4],
            encoders: vec![0, 1400, 2800, 4200],
            valid_bytes: vec![255; 4],
            power: vec![0; 16],
            bins: 4,
            range_resolution: 0.0432,
        }
    }

    fn detect_one(offset_m: f64, inlier_weight: f64) -> Found {
        let config = LoopClosureConfig {
            proximity_candidates: 0,
            ..Default::default()
        };
        let mut recogniser = Fixed {
            offset_m,
            inlier_weight,
        };
        let old = IndexedKeyframe {
            keyframe: 0,
            frame: 0,
            radar_timestamp: 0,
            timestamp: 0,
            estimate: Pose2::identity(),
            path_m: 0.0,
            embedding: vec![1.0, 0.0],
        };
        let job = KeyframeJob {
            keyframe: 50,
            frame: 400,
            radar_timestamp: 100_000_000,
            timestamp: 100_000_000,
            edge: None,
            scan: None,
            twist: [0.0; 3],
            estimate: Pose2::identity(),
            path_m: 500.0,
        };
        let odometry = vec![Pose2::identity(); 51];
        let (_, found) = detect(
            &config,
            &mut recogniser,
            &mut All(1),
            Known {
                indexed: &[old],
                places: &[()],
                odometry: &odometry,
            },
            &job,
            &scan(),
        )
        .unwrap();
        found
    }

    #[test]
    fn weak_registrations_far_apart_are_rejected_strong_ones_are_not() {
        let config = LoopClosureConfig::default();
        let near = detect_one(config.weak_max_offset_m - 5.0, 0.65);
        assert_eq!(near.weak.len(), 1);
        let far = detect_one(config.weak_max_offset_m + 5.0, 0.65);
        assert!(far.weak.is_empty());
        assert_eq!(far.rejected.len(), 1);
        assert_eq!(far.rejected[0].1, Rejection::Distance);
        // A strong registration at the same offset is verified (within max_offset_m).
        let strong = detect_one(config.weak_max_offset_m + 5.0, 0.9);
        assert_eq!(strong.accepted.len(), 1);
        let too_far = detect_one(config.max_offset_m + 1.0, 0.9);
        assert_eq!(too_far.rejected[0].1, Rejection::Distance);
    }
}
