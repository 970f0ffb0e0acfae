//! Localisation against a prior map, from the first scan, with no initial guess.
//!
//! 1. **Search** (not localised): the scan's place embedding is looked up among the map's
//!    keyframe embeddings (top `candidates`); each candidate is registered at any rotation
//!    ([`radar_keypoints::LoopCloser`], the loop closures' verification, compensating the
//!    motion distortion of both scans with their sweeps' twists: the query's from its
//!    odometry increment, the keyframe's stored in the map) and every accepted
//!    registration as strong as a strong loop closure (`fix_min_inlier_weight`,
//!    `fix_max_residual_m`) is a hypothesis `T_map_scan = T_map_keyframe * T_keyframe_scan`.
//! 2. **Guard against false fixes**: a hypothesis is refused when another accepted one
//!    farther than `ambiguity_distance_m` has nearly as much support (`ambiguity_ratio`:
//!    an aliased street), and a fix needs `confirmations` hypotheses from successive
//!    searches that agree once carried forward by odometry (within `confirm_gate_m` /
//!    `confirm_gate_deg`). One lucky registration never localises the vehicle.
//! 3. **Tracking** (localised): the pose is carried forward by odometry with first-order
//!    covariance propagation; every `closure_every_scans` scans the nearest map keyframe
//!    within `closure_radius_m` of the prediction is registered, and a registration that
//!    agrees with the prediction (gate: `closure_gate_m` / `closure_gate_deg` or three
//!    standard deviations, whichever is larger) corrects it (Kalman update on (x, y, yaw)).
//!    After `lost_after_m` of travel without a closure the scan is reported as not
//!    localised (odometry only) and searching starts again.
//!
//! Frames (DESIGN.md sections 2 and 2c): map frame = the frame of the map's first session's
//! first scan; poses `T_map_scan` at scan mid-times; covariances over (x, y, yaw) metres and
//! radians, parameter convention of `radar_slam::uncertainty`.

use std::collections::VecDeque;

use nalgebra::{Matrix3, Vector3};
use radar_io::{PolarScan, Pose2, RelativePose, TimestampUs};
use radar_keypoints::loop_closure::LoopCloser;
use radar_keypoints::motion::{velocity_of, Sweep};
use radar_keypoints::place::{RingSectorConfig, RingSectorDescriptor};
use radar_keypoints::Frame;
use radar_pose_graph::PlaceIndex;
use radar_slam::uncertainty::{compose_with_covariance, symmetrise};
use radar_slam::{KeypointPlaces, PlaceRecognition};
use serde::{Deserialize, Serialize};

use crate::error::{MapError, Result};
use crate::store::Map;

/// Settings of [`Localiser`] (`[localisation]` of the configuration).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LocalisationConfig {
    /// Map keyframes (most similar embeddings) registered per search. Default 5.
    pub candidates: usize,
    /// The embedding's nearest this many map keyframes are re-ranked by the ring-sector
    /// grid's correlation at its best circular shift (Scan Context's second stage, on the
    /// compact scans) before the first `candidates` are registered; 0 = embedding order.
    /// Cross-session recall@1 on held-out worlds 311-313 (the ring-normalised embedding):
    /// 0.91 / 1.00 / 1.00 by the embedding alone, 0.99 / 1.00 / 1.00 re-ranking 50 (the
    /// earlier embedding: 0.69 / 0.92 / 0.91 and 0.95 / 0.99 / 0.99). Default 50.
    pub rerank_candidates: usize,
    /// Agreeing hypotheses from successive searches needed for a fix. Default 2.
    pub confirmations: usize,
    /// A search's registration becomes a hypothesis only with at least this inlier share of
    /// its match weight (as a strong loop closure, `loop_closure.min_inlier_weight`): at the
    /// true place 0.96 typically, between similar streets of different simulated worlds
    /// 0.40-0.66. Default 0.8.
    pub fix_min_inlier_weight: f64,
    /// ... and at most this RMS inlier residual, metres (`loop_closure.max_residual_m`).
    /// Default 0.3.
    pub fix_max_residual_m: f64,
    /// Two hypotheses agree when within this distance, metres... Default 1.5.
    pub confirm_gate_m: f64,
    /// ... and this yaw, degrees. Default 5.0.
    pub confirm_gate_deg: f64,
    /// A hypothesis is ambiguous when another accepted one at least this far away, metres,
    /// ... Default 10.0.
    pub ambiguity_distance_m: f64,
    /// ... has at least this share of its support (inlier count). Default 0.8.
    pub ambiguity_ratio: f64,
    /// Scans between map-closure attempts while tracking (1 = every scan). Default 2.
    pub closure_every_scans: usize,
    /// Map keyframes within this distance of the predicted position are closure
    /// candidates, metres. Default 25.0.
    pub closure_radius_m: f64,
    /// A closure is used when it agrees with the prediction within this distance, metres
    /// (or three standard deviations of the prediction, when larger). Default 2.0.
    pub closure_gate_m: f64,
    /// ... and this yaw, degrees (or three standard deviations). Default 5.0.
    pub closure_gate_deg: f64,
    /// Uncertainty of a map keyframe's pose added to each closure, metres (and this value
    /// in degrees for yaw). Default 0.05.
    pub map_keyframe_sigma_m: f64,
    /// Travel without a closure after which a scan is no longer localised, metres.
    /// Default 60.0.
    pub lost_after_m: f64,
    /// Odometry covariance used when odometry gives none: standard deviation per scan,
    /// metres (and a tenth of it in radians). Default 0.05.
    pub default_odometry_sigma_m: f64,
}

impl Default for LocalisationConfig {
    fn default() -> Self {
        LocalisationConfig {
            candidates: 5,
            rerank_candidates: 50,
            confirmations: 2,
            fix_min_inlier_weight: 0.8,
            fix_max_residual_m: 0.3,
            confirm_gate_m: 1.5,
            confirm_gate_deg: 5.0,
            ambiguity_distance_m: 10.0,
            ambiguity_ratio: 0.8,
            closure_every_scans: 2,
            closure_radius_m: 25.0,
            closure_gate_m: 2.0,
            closure_gate_deg: 5.0,
            map_keyframe_sigma_m: 0.05,
            lost_after_m: 60.0,
            default_odometry_sigma_m: 0.05,
        }
    }
}

impl LocalisationConfig {
    /// Checks value ranges, naming the key.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(MapError::Invalid(format!("localisation.{m}")));
        if self.candidates == 0 || self.confirmations == 0 || self.closure_every_scans == 0 {
            return bad(format!(
                "candidates ({}), confirmations ({}) and closure_every_scans ({}) must be >= 1",
                self.candidates, self.confirmations, self.closure_every_scans
            ));
        }
        if !(0.0..=1.0).contains(&self.fix_min_inlier_weight) {
            return bad(format!(
                "fix_min_inlier_weight must be in [0, 1], got {}",
                self.fix_min_inlier_weight
            ));
        }
        for (k, v) in [
            ("confirm_gate_m", self.confirm_gate_m),
            ("confirm_gate_deg", self.confirm_gate_deg),
            ("ambiguity_distance_m", self.ambiguity_distance_m),
            ("fix_max_residual_m", self.fix_max_residual_m),
            ("closure_radius_m", self.closure_radius_m),
            ("closure_gate_m", self.closure_gate_m),
            ("closure_gate_deg", self.closure_gate_deg),
            ("map_keyframe_sigma_m", self.map_keyframe_sigma_m),
            ("lost_after_m", self.lost_after_m),
            ("default_odometry_sigma_m", self.default_odometry_sigma_m),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(format!("{k} must be > 0, got {v}"));
            }
        }
        if !(0.0..=1.0).contains(&self.ambiguity_ratio) {
            return bad(format!(
                "ambiguity_ratio must be in [0, 1], got {}",
                self.ambiguity_ratio
            ));
        }
        Ok(())
    }
}

/// A registration of the current scan against a map keyframe.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapClosure {
    /// The map keyframe's id.
    pub keyframe: u32,
    /// `T_map_scan` the registration gives, metres and radians.
    pub pose: Pose2,
    /// Inlier keypoint matches.
    pub inliers: usize,
    /// Inlier share of the match weight, in `[0, 1]`.
    pub inlier_weight: f64,
    /// RMS inlier residual, metres.
    pub residual_m: f64,
    /// Covariance of `pose`'s (x, y, yaw) (registration and map keyframe uncertainty).
    pub covariance: Matrix3<f64>,
}

/// The localiser's answer for one scan.
#[derive(Debug, Clone, PartialEq)]
pub struct MapPose {
    /// 0-based scan index in processing order.
    pub frame: usize,
    /// First-row timestamp (PNG name), UNIX us.
    pub radar_timestamp: TimestampUs,
    /// `T_map_scan`; `None` before the first fix.
    pub pose: Option<Pose2>,
    /// Covariance of the pose's (x, y, yaw), metres and radians (zero without a pose).
    pub covariance: Matrix3<f64>,
    /// Whether the pose is anchored to the map (a fix, and a closure within
    /// `lost_after_m`); false = odometry only, or no pose.
    pub localised: bool,
    /// The map closure used at this scan (the fix itself, or a tracking correction).
    pub closure: Option<MapClosure>,
}

/// Counters of a localisation run.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct LocalisationStats {
    /// Scans processed.
    pub scans: usize,
    /// Scans reported localised.
    pub localised: usize,
    /// Index of the first localised scan.
    pub first_fix_frame: Option<usize>,
    /// Fixes (first and after being lost).
    pub fixes: usize,
    /// Map closures used while tracking.
    pub closures: usize,
    /// Closures refused by the gate.
    pub closures_gated: usize,
    /// Search hypotheses refused as ambiguous.
    pub ambiguous: usize,
    /// Search registrations refused as hypotheses, weaker than `fix_min_inlier_weight` /
    /// `fix_max_residual_m`.
    pub weak: usize,
    /// Registrations tried.
    pub registrations: usize,
    /// Map keyframes skipped because their stored scan could not be read, decoded or
    /// prepared for registration (a damaged map file): each is a rejected candidate, not
    /// the end of the run.
    pub unreadable_scans: usize,
    /// The first such error, for the report.
    pub unreadable_first: Option<String>,
    /// Time spent describing and registering, seconds.
    pub registration_s: f64,
}

#[derive(Debug, Clone, Copy)]
struct Hypothesis {
    pose: Pose2,
    covariance: Matrix3<f64>,
    agreeing: usize,
}

#[derive(Debug, Clone, Copy)]
struct Track {
    pose: Pose2,
    covariance: Matrix3<f64>,
    since_closure_m: f64,
    scans_since_attempt: usize,
}

/// Ring-sector grids kept for re-ranking (about 4.8 kB each with the defaults); the cache
/// starts again when full.
const GRIDS_KEPT: usize = 4096;

/// A scan prepared for registration: its frame and sweep.
type Prepared = (Frame, Option<Sweep>);

/// Map keyframe frames kept prepared for registration (about 1.7 MB each at the defaults).
const FRAMES_KEPT: usize = 24;

/// Localisation against a prior [`Map`] (see the module documentation).
pub struct Localiser {
    map: Map,
    config: LocalisationConfig,
    places: KeypointPlaces,
    closer: LoopCloser,
    index: PlaceIndex,
    frames: VecDeque<(u32, Prepared)>,
    /// Ring-sector grids of the map keyframes' compact scans met in searches (re-ranking).
    grids: std::collections::HashMap<u32, RingSectorDescriptor>,
    /// Their settings (the place embedding's).
    ring: RingSectorConfig,
    track: Option<Track>,
    /// Mid-time of the previous scan, UNIX us.
    last_mid: Option<TimestampUs>,
    pending: Option<Hypothesis>,
    frame: usize,
    stats: LocalisationStats,
}

impl Localiser {
    /// A localiser on `map` (its keyframes are indexed once here).
    pub fn new(map: Map, config: LocalisationConfig) -> Result<Self> {
        config.validate()?;
        if map.keyframes.is_empty() {
            return Err(MapError::Invalid("the map has no keyframes".into()));
        }
        let places = KeypointPlaces::new(&map.place_recognition)?;
        let closer = LoopCloser::new(map.place_recognition.closer_config())
            .map_err(|e| MapError::Invalid(format!("place_recognition: {e}")))?;
        let mut index = PlaceIndex::new(map.keyframes[0].embedding.len());
        for k in &map.keyframes {
            index.add(&k.embedding);
        }
        let ring = map.place_recognition.ring_sector();
        Ok(Localiser {
            map,
            config,
            places,
            closer,
            index,
            frames: VecDeque::new(),
            grids: std::collections::HashMap::new(),
            ring,
            track: None,
            last_mid: None,
            pending: None,
            frame: 0,
            stats: LocalisationStats::default(),
        })
    }

    /// The map localised against.
    pub fn map(&self) -> &Map {
        &self.map
    }

    /// The map localised against, given back (e.g. to merge the session into it).
    pub fn into_map(self) -> Map {
        self.map
    }

    /// Counters so far.
    pub fn stats(&self) -> &LocalisationStats {
        &self.stats
    }

    /// Localises one scan; `odometry` is `T_{k-1,k}` from the previous scan (`None` for the
    /// first scan, or when the odometry has none).
    pub fn process(
        &mut self,
        scan: &PolarScan,
        odometry: Option<&RelativePose>,
    ) -> Result<MapPose> {
        let frame = self.frame;
        self.frame += 1;
        self.stats.scans += 1;
        let (step, step_cov) = match odometry {
            Some(r) => (
                r.pose,
                r.covariance
                    .unwrap_or_else(|| self.default_odometry_covariance()),
            ),
            None => (Pose2::identity(), Matrix3::zeros()),
        };
        let mid = scan.mid_timestamp();
        // the sweep's twist: the increment into this scan over the time it took (a scan is
        // registered when it arrives; the map's keyframes have their twist centred, which
        // a localiser waiting one scan for it would gain back only in turns, at the cost of
        // carrying every closure one odometry step: measured, the tracking error relative
        // to the map p95 0.08 -> 0.14 m)
        let twist = match (self.last_mid, odometry) {
            (Some(t0), Some(r)) => velocity_of(&r.pose, (mid - t0) as f64 * 1e-6),
            _ => [0.0; 3],
        };
        self.last_mid = Some(mid);
        let travelled = step.translation.vector.norm();
        // carry everything forward by odometry
        if let Some(t) = self.track.as_mut() {
            (t.pose, t.covariance) =
                compose_with_covariance(&t.pose, &t.covariance, &step, &step_cov);
            t.since_closure_m += travelled;
            t.scans_since_attempt += 1;
        }
        if let Some(h) = self.pending.as_mut() {
            (h.pose, h.covariance) =
                compose_with_covariance(&h.pose, &h.covariance, &step, &step_cov);
        }
        let lost = self
            .track
            .is_some_and(|t| t.since_closure_m > self.config.lost_after_m);
        let mut closure = None;
        if self.track.is_none() || lost {
            closure = self.search(scan, twist)?;
        } else if self
            .track
            .is_some_and(|t| t.scans_since_attempt >= self.config.closure_every_scans)
        {
            closure = self.close(scan, twist)?;
        }
        let radar_timestamp = scan.first_timestamp();
        let out = match self.track {
            Some(t) => {
                let localised = t.since_closure_m <= self.config.lost_after_m;
                if localised {
                    self.stats.localised += 1;
                    self.stats.first_fix_frame.get_or_insert(frame);
                }
                MapPose {
                    frame,
                    radar_timestamp,
                    pose: Some(t.pose),
                    covariance: t.covariance,
                    localised,
                    closure,
                }
            }
            None => MapPose {
                frame,
                radar_timestamp,
                pose: None,
                covariance: Matrix3::zeros(),
                localised: false,
                closure: None,
            },
        };
        Ok(out)
    }

    fn default_odometry_covariance(&self) -> Matrix3<f64> {
        let s = self.config.default_odometry_sigma_m;
        Matrix3::from_diagonal(&Vector3::new(s * s, s * s, (0.1 * s).powi(2)))
    }

    /// The prepared frame of map keyframe `id`.
    fn keyframe_frame(&mut self, id: u32) -> Result<usize> {
        if let Some(i) = self.frames.iter().position(|(k, ..)| *k == id) {
            let f = self.frames.remove(i).expect("index just found");
            self.frames.push_back(f);
        } else {
            let scan = self.map.scan(id)?;
            let f = self
                .closer
                .frame(&scan)
                .map_err(|e| MapError::Invalid(format!("map keyframe {id}: {e}")))?;
            let sweep = Sweep::of(&scan, self.map.keyframes[id as usize].twist);
            self.frames.push_back((id, (f, sweep)));
            if self.frames.len() > FRAMES_KEPT {
                self.frames.pop_front();
            }
        }
        Ok(self.frames.len() - 1)
    }

    /// Counts a map keyframe whose stored scan could not be read.
    fn unreadable(&mut self, e: MapError) {
        self.stats.unreadable_scans += 1;
        self.stats
            .unreadable_first
            .get_or_insert_with(|| e.to_string());
    }

    /// Registers the prepared query against map keyframe `id`: `T_map_scan` when verified.
    fn register(
        &mut self,
        (query, query_sweep): &Prepared,
        id: u32,
    ) -> Result<Option<(MapClosure, Matrix3<f64>)>> {
        let at = match self.keyframe_frame(id) {
            Ok(at) => at,
            Err(e) => {
                self.unreadable(e);
                return Ok(None);
            }
        };
        self.stats.registrations += 1;
        let (_, (frame, sweep)) = &self.frames[at];
        let sweeps = sweep.as_ref().zip(query_sweep.as_ref());
        let m = match self.closer.register_frames(frame, query, sweeps) {
            Ok(m) => m,
            Err(radar_keypoints::KeypointError::NoConsensus(_)) => return Ok(None),
            Err(e) => return Err(MapError::Invalid(format!("registration: {e}"))),
        };
        let kf = &self.map.keyframes[id as usize];
        let s = self.config.map_keyframe_sigma_m;
        let kf_cov = Matrix3::from_diagonal(&Vector3::new(s * s, s * s, s.to_radians().powi(2)));
        let (pose, cov) = compose_with_covariance(&kf.pose, &kf_cov, &m.pose, &m.covariance);
        Ok(Some((
            MapClosure {
                keyframe: id,
                pose,
                inliers: m.inliers,
                inlier_weight: m.inlier_weight,
                residual_m: m.residual_m,
                covariance: cov,
            },
            cov,
        )))
    }

    /// `candidates` (map keyframe, similarity) re-ordered by the ring-sector grid
    /// correlation of the keyframes' compact scans with the query's `compact` scan, best
    /// first.
    fn rerank(
        &mut self,
        compact: &PolarScan,
        candidates: Vec<(usize, f32)>,
    ) -> Result<Vec<(usize, f32)>> {
        let grid = |scan: &PolarScan, ring: &RingSectorConfig| {
            RingSectorDescriptor::from_scan(scan, ring)
                .map_err(|e| MapError::Invalid(format!("ring-sector grid: {e}")))
        };
        let query = grid(compact, &self.ring)?;
        if self.grids.len() > GRIDS_KEPT {
            self.grids.clear();
        }
        let mut scored = Vec::with_capacity(candidates.len());
        for (id, similarity) in candidates {
            if !self.grids.contains_key(&(id as u32)) {
                match self.map.scan(id as u32) {
                    Ok(scan) => {
                        let g = grid(scan.as_ref(), &self.ring)?;
                        self.grids.insert(id as u32, g);
                    }
                    Err(e) => {
                        // ranked last; its registration reports it
                        self.unreadable(e);
                        scored.push((f64::NEG_INFINITY, id, similarity));
                        continue;
                    }
                }
            }
            let g = &self.grids[&(id as u32)];
            let score = g.yaw_to(&query).map_or(f64::NEG_INFINITY, |(_, c)| c);
            scored.push((score, id, similarity));
        }
        // best correlation first; ties in the embedding's order (a stable sort)
        scored.sort_by(|a, b| b.0.total_cmp(&a.0));
        Ok(scored.into_iter().map(|(_, id, s)| (id, s)).collect())
    }

    /// Place recognition + verification + the false-fix guards.
    fn search(&mut self, scan: &PolarScan, twist: [f64; 3]) -> Result<Option<MapClosure>> {
        let started = std::time::Instant::now();
        let d = self.places.describe(scan, twist)?;
        let query = self.places.prepare(&d.place)?;
        let pool = self.config.rerank_candidates.max(self.config.candidates);
        let mut candidates = self.index.query(&d.embedding, 0, pool);
        if self.config.rerank_candidates > 0 {
            candidates = self.rerank(&d.place.scan, candidates)?;
        }
        candidates.truncate(self.config.candidates);
        let mut hyps: Vec<(MapClosure, Matrix3<f64>)> = Vec::new();
        for (id, _) in candidates {
            if let Some(h) = self.register(&query, id as u32)? {
                if h.0.inlier_weight >= self.config.fix_min_inlier_weight
                    && h.0.residual_m <= self.config.fix_max_residual_m
                {
                    hyps.push(h);
                } else {
                    self.stats.weak += 1;
                }
            }
        }
        self.stats.registration_s += started.elapsed().as_secs_f64();
        let Some(best) = hyps.iter().max_by_key(|h| h.0.inliers).copied() else {
            return Ok(None);
        };
        let far_rival = hyps.iter().any(|h| {
            (h.0.pose.translation.vector - best.0.pose.translation.vector).norm()
                > self.config.ambiguity_distance_m
                && h.0.inliers as f64 >= self.config.ambiguity_ratio * best.0.inliers as f64
        });
        if far_rival {
            self.stats.ambiguous += 1;
            self.pending = None;
            return Ok(None);
        }
        let agree = |a: &Pose2, b: &Pose2| {
            let d = a.inverse() * b;
            d.translation.vector.norm() <= self.config.confirm_gate_m
                && d.rotation.angle().abs() <= self.config.confirm_gate_deg.to_radians()
        };
        let agrees = self.pending.is_some_and(|p| agree(&p.pose, &best.0.pose));
        let agreeing = if agrees {
            self.pending.map_or(1, |p| p.agreeing + 1)
        } else {
            1
        };
        if agreeing >= self.config.confirmations {
            self.pending = None;
            self.track = Some(Track {
                pose: best.0.pose,
                covariance: best.1,
                since_closure_m: 0.0,
                scans_since_attempt: 0,
            });
            self.stats.fixes += 1;
            Ok(Some(best.0))
        } else {
            self.pending = Some(Hypothesis {
                pose: best.0.pose,
                covariance: best.1,
                agreeing,
            });
            Ok(None)
        }
    }

    /// A tracking correction from the nearest map keyframe, gated by the prediction.
    fn close(&mut self, scan: &PolarScan, twist: [f64; 3]) -> Result<Option<MapClosure>> {
        let Some(track) = self.track else {
            return Ok(None);
        };
        if let Some(t) = self.track.as_mut() {
            t.scans_since_attempt = 0;
        }
        let p = track.pose.translation.vector;
        let nearest = self
            .map
            .keyframes
            .iter()
            .map(|k| (k.id, (k.pose.translation.vector - p).norm()))
            .filter(|(_, d)| *d <= self.config.closure_radius_m)
            .min_by(|a, b| a.1.total_cmp(&b.1));
        let Some((id, _)) = nearest else {
            return Ok(None);
        };
        let started = std::time::Instant::now();
        let d = self.places.describe(scan, twist)?;
        let query = self.places.prepare(&d.place)?;
        let reg = self.register(&query, id)?;
        self.stats.registration_s += started.elapsed().as_secs_f64();
        let Some((closure, r)) = reg else {
            return Ok(None);
        };
        // innovation in the (x, y, yaw) parameters
        let v = closure.pose.translation.vector - p;
        let dyaw = (closure.pose.rotation * track.pose.rotation.inverse()).angle();
        let nu = Vector3::new(v.x, v.y, dyaw);
        let sigma_xy = (track.covariance[(0, 0)] + track.covariance[(1, 1)])
            .max(0.0)
            .sqrt();
        let sigma_yaw = track.covariance[(2, 2)].max(0.0).sqrt();
        let gate_m = self.config.closure_gate_m.max(3.0 * sigma_xy);
        let gate_yaw = self
            .config
            .closure_gate_deg
            .to_radians()
            .max(3.0 * sigma_yaw);
        if v.norm() > gate_m || dyaw.abs() > gate_yaw {
            self.stats.closures_gated += 1;
            return Ok(None);
        }
        let s = track.covariance + r;
        let Some(s_inv) = s.try_inverse() else {
            return Ok(None);
        };
        let k = track.covariance * s_inv;
        let dx = k * nu;
        let corrected = Pose2::new(
            nalgebra::Vector2::new(p.x + dx.x, p.y + dx.y),
            track.pose.rotation.angle() + dx.z,
        );
        let cov = symmetrise(&((Matrix3::identity() - k) * track.covariance));
        self.track = Some(Track {
            pose: corrected,
            covariance: cov,
            since_closure_m: 0.0,
            scans_since_attempt: 0,
        });
        self.stats.closures += 1;
        Ok(Some(closure))
    }
}
