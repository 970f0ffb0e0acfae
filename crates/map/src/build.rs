//! Turning a SLAM session into map keyframes and edges.
//!
//! A [`SessionRecorder`] watches a [`radar_slam::Slam`] run: for every scan that became a
//! keyframe it keeps the keyframe's place embedding and compact scan (the same description
//! the pipeline's loop detection uses, [`radar_slam::KeypointPlaces`]), so the full scans need
//! not be kept. [`SessionRecorder::finish`] takes the run's [`SlamResult`] (optimised keyframe
//! poses, odometry, loop closures) and gives a [`SessionData`]: keyframes in the session's
//! frame (its first scan), odometry edges between consecutive keyframes (odometry chained
//! with first-order covariance propagation) and loop-closure edges, ready for
//! [`Map::add_session`].

use nalgebra::Matrix3;
use radar_io::{PolarScan, Pose2, TimestampUs};
use radar_keypoints::motion::velocity_of;
use radar_slam::uncertainty::{compose_with_covariance, information_from_covariance, symmetrise};
use radar_slam::{KeypointPlaces, PlaceRecognition, PlaceRecognitionConfig, SlamResult, Update};

use serde::{Deserialize, Serialize};

use crate::error::{MapError, Result};
use crate::localise::{MapClosure, MapPose};
use crate::optimise::{OptimiseConfig, OptimiseReport};
use crate::store::{EdgeKind, Keyframe, Map, MapEdge, Session};

/// Smallest covariance eigenvalue when edge covariances become information (m^2, rad^2).
const COVARIANCE_FLOOR: f64 = 1e-6;

/// One keyframe's description taken while the session ran.
#[derive(Debug, Clone)]
struct Described {
    frame: usize,
    radar_timestamp: TimestampUs,
    timestamp: TimestampUs,
    embedding: Vec<f32>,
    scan: PolarScan,
    twist: [f64; 3],
}

/// Records the keyframes of a running session (see the module documentation).
pub struct SessionRecorder {
    places: KeypointPlaces,
    config: PlaceRecognitionConfig,
    described: Vec<Described>,
    scans: usize,
    first_radar_timestamp: Option<TimestampUs>,
    last_radar_timestamp: TimestampUs,
    /// The previous update (whose keyframe's twist the next increment centres).
    previous: Option<PreviousUpdate>,
}

/// What the recorder keeps of the previous update: its mid-time, its odometry increment
/// with the mid-time before it, and whether it was a keyframe.
type PreviousUpdate = (TimestampUs, Option<(Pose2, TimestampUs)>, bool);

/// A finished session: keyframes in the session's frame and the edges between them.
#[derive(Debug, Clone)]
pub struct SessionData {
    /// Session name and source (its id is set when added to a map).
    pub session: Session,
    /// Keyframes with `pose` = `T_session_keyframe`; ids are 0.. within the session.
    pub keyframes: Vec<Keyframe>,
    /// Edges between the session's keyframes (ids within the session).
    pub edges: Vec<MapEdge>,
    /// Scan index of each keyframe within the session.
    pub keyframe_frames: Vec<usize>,
    /// The place recognition settings its keyframes were described with (a map takes only
    /// sessions described as its own keyframes are).
    pub place_recognition: PlaceRecognitionConfig,
}

impl SessionRecorder {
    /// A recorder describing keyframes with `place_recognition` (a map's keyframes must all
    /// be described alike: use the map's [`Map::place_recognition`] when adding to one).
    pub fn new(place_recognition: &PlaceRecognitionConfig) -> Result<Self> {
        Ok(SessionRecorder {
            places: KeypointPlaces::new(place_recognition)?,
            config: place_recognition.clone(),
            described: Vec::new(),
            scans: 0,
            first_radar_timestamp: None,
            last_radar_timestamp: 0,
            previous: None,
        })
    }

    /// Takes note of one processed scan and the pipeline's update for it; describes it when it
    /// became a keyframe.
    pub fn observe(&mut self, scan: &PolarScan, update: &Update) -> Result<()> {
        self.scans += 1;
        self.first_radar_timestamp
            .get_or_insert(update.radar_timestamp);
        self.last_radar_timestamp = update.radar_timestamp;
        // a keyframe's sweep twist centred on it once the next increment is known, as the
        // pipeline's loop detection takes it
        let before = self
            .previous
            .and_then(|(t, ..)| update.odometry.as_ref().map(|r| (r.pose, t)));
        if let Some((_, Some((p0, t0)), true)) = self.previous {
            if let (Some(r), Some(d)) = (&update.odometry, self.described.last_mut()) {
                d.twist = velocity_of(&(p0 * r.pose), (update.timestamp - t0) as f64 * 1e-6);
            }
        }
        self.previous = Some((update.timestamp, before, update.keyframe.is_some()));
        if let Some(k) = update.keyframe {
            if k != self.described.len() {
                return Err(MapError::Invalid(format!(
                    "keyframe {k} observed after {} keyframes: feed every update in order",
                    self.described.len()
                )));
            }
            let d = self.places.describe(scan, update.twist)?;
            self.described.push(Described {
                frame: update.frame,
                radar_timestamp: update.radar_timestamp,
                timestamp: update.timestamp,
                embedding: d.embedding,
                scan: d.place.scan,
                twist: d.place.twist,
            });
        }
        Ok(())
    }

    /// The place recognition settings the keyframes were described with.
    pub fn place_recognition(&self) -> &PlaceRecognitionConfig {
        &self.config
    }

    /// The session's keyframes and edges from the finished run (`name`, `source`: how the
    /// session is listed in the map).
    pub fn finish(self, result: &SlamResult, name: &str, source: &str) -> Result<SessionData> {
        if result.keyframes.len() != self.described.len() {
            return Err(MapError::Invalid(format!(
                "the run has {} keyframes but {} were observed",
                result.keyframes.len(),
                self.described.len()
            )));
        }
        let mut keyframes = Vec::with_capacity(self.described.len());
        let mut frames = Vec::with_capacity(self.described.len());
        for (i, (d, (frame, pose))) in self
            .described
            .into_iter()
            .zip(&result.keyframes)
            .enumerate()
        {
            if d.frame != *frame {
                return Err(MapError::Invalid(format!(
                    "keyframe {i}: observed at scan {}, the run says scan {frame}",
                    d.frame
                )));
            }
            frames.push(*frame);
            keyframes.push(Keyframe {
                id: i as u32,
                session: 0,
                radar_timestamp: d.radar_timestamp,
                timestamp: d.timestamp,
                pose: *pose,
                embedding: d.embedding,
                scan: d.scan.into(),
                twist: d.twist,
            });
        }
        // odometry between consecutive keyframes: the relative poses of the scans between
        // them chained (odometry[k - 1] is T_{k-1,k})
        let mut edges = Vec::new();
        for w in 0..keyframes.len().saturating_sub(1) {
            let (a, b) = (frames[w], frames[w + 1]);
            let mut pose = Pose2::identity();
            let mut cov = Matrix3::zeros();
            for k in (a + 1)..=b {
                let Some(r) = result.odometry.get(k - 1) else {
                    break;
                };
                let c = r
                    .covariance
                    .unwrap_or_else(|| Matrix3::from_diagonal_element(1e-2));
                (pose, cov) = compose_with_covariance(&pose, &cov, &r.pose, &c);
            }
            edges.push(MapEdge {
                kind: EdgeKind::Odometry,
                source: w as u32,
                target: w as u32 + 1,
                measurement: pose,
                information: information_from_covariance(&cov, COVARIANCE_FLOOR),
            });
        }
        for c in &result.loop_closures {
            edges.push(MapEdge {
                kind: EdgeKind::LoopClosure,
                source: c.match_keyframe as u32,
                target: c.query_keyframe as u32,
                measurement: c.pose,
                information: information_from_covariance(&c.covariance, COVARIANCE_FLOOR),
            });
        }
        Ok(SessionData {
            session: Session {
                id: 0,
                name: name.to_string(),
                source: source.to_string(),
                scans: self.scans,
                first_radar_timestamp: self.first_radar_timestamp.unwrap_or(0),
                last_radar_timestamp: self.last_radar_timestamp,
                surveyed: false,
            },
            keyframes,
            edges,
            keyframe_frames: frames,
            place_recognition: self.config,
        })
    }
}

impl SessionData {
    /// Replaces the keyframe poses with surveyed ones, for a map whose geometry comes from
    /// a reference trajectory (e.g. an INS, or a dataset's ground truth) instead of the
    /// session's own SLAM estimate, whose drift would otherwise be every later drive's
    /// localisation error against the world.
    ///
    /// `survey` holds `(radar_timestamp, T_ref_scan)` in any one frame; each keyframe's pose
    /// becomes `T_ref_first^-1 T_ref_keyframe` (the session frame stays its first scan), and
    /// each odometry edge's measurement the surveyed relative pose, with its information
    /// unchanged (the graph agrees with the survey), and the session is marked
    /// [`Session::surveyed`]: a later merge holds these keyframes at their surveyed poses
    /// ([`crate::OptimiseConfig::surveyed_std_m`]). Loop-closure edges stay as measured.
    /// Errors when the survey lacks the session's first scan or a keyframe's timestamp.
    pub fn use_surveyed_poses(&mut self, survey: &[(TimestampUs, Pose2)]) -> Result<()> {
        let index: std::collections::HashMap<TimestampUs, Pose2> = survey.iter().copied().collect();
        let first = self.session.first_radar_timestamp;
        let origin = index.get(&first).ok_or_else(|| {
            MapError::Invalid(format!(
                "the surveyed poses have no pose for the session's first scan {first}"
            ))
        })?;
        let origin_inv = origin.inverse();
        let missing: Vec<TimestampUs> = self
            .keyframes
            .iter()
            .map(|k| k.radar_timestamp)
            .filter(|t| !index.contains_key(t))
            .collect();
        if let Some(t) = missing.first() {
            return Err(MapError::Invalid(format!(
                "the surveyed poses miss {} of {} keyframes (first: scan {t})",
                missing.len(),
                self.keyframes.len()
            )));
        }
        let poses: Vec<Pose2> = self
            .keyframes
            .iter()
            .map(|k| origin_inv * index[&k.radar_timestamp])
            .collect();
        for (k, p) in self.keyframes.iter_mut().zip(&poses) {
            k.pose = *p;
        }
        for e in &mut self.edges {
            if e.kind == EdgeKind::Odometry {
                e.measurement = poses[e.source as usize].inverse() * poses[e.target as usize];
            }
        }
        self.session.surveyed = true;
        Ok(())
    }
}

impl Map {
    /// Adds a session whose frame is at `t_map_session` in the map frame (identity for the
    /// first session, which defines the map frame): its keyframes get new ids after the
    /// map's, map-frame poses, and the session's id. Returns the new session's id. A
    /// surveyed session ([`Session::surveyed`]) is held at `t_map_session * survey` by every
    /// later re-optimisation, so `t_map_session` must come from the same survey (exact), not
    /// from an estimate. Refuses a session described with other place recognition settings
    /// than the map's, naming the keys.
    pub fn add_session(&mut self, data: SessionData, t_map_session: &Pose2) -> Result<u32> {
        self.check_description(&data)?;
        let sid = self.sessions.len() as u32;
        let base = self.keyframes.len() as u32;
        self.sessions.push(Session {
            id: sid,
            ..data.session
        });
        for k in data.keyframes {
            self.keyframes.push(Keyframe {
                id: base + k.id,
                session: sid,
                pose: t_map_session * k.pose,
                ..k
            });
        }
        for e in data.edges {
            self.edges.push(MapEdge {
                source: base + e.source,
                target: base + e.target,
                ..e
            });
        }
        Ok(sid)
    }

    /// Refuses a session whose keyframes were described with other place recognition
    /// settings than the map's (their embeddings or compact scans would not compare with
    /// the map's, even where their lengths agree), naming the keys that differ.
    fn check_description(&self, data: &SessionData) -> Result<()> {
        let differ = self
            .place_recognition
            .description_differences(&data.place_recognition);
        if differ.is_empty() {
            return Ok(());
        }
        Err(MapError::Invalid(format!(
            "the session was described with other place_recognition settings than the map ({}): describe it with the map's place_recognition",
            differ.join(", ")
        )))
    }
}

/// What [`Map::merge_session`] did.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct MergeReport {
    /// The new session's id.
    pub session: u32,
    /// Its keyframes added to the map.
    pub added: usize,
    /// Its keyframes left out because the map already had one there.
    pub thinned: usize,
    /// Inter-session edges added (direct closures of kept keyframes, and edges through the
    /// closures of left-out ones).
    pub inter_session_edges: usize,
    /// The re-optimisation of the merged graph (`None` when [`MergeConfig::reoptimise`] is
    /// false).
    pub optimisation: Option<OptimiseReport>,
}

/// How [`Map::merge_session`] merges a session (`--update-map`; `[merge]` of the run
/// configuration).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MergeConfig {
    /// A new keyframe this close to a keyframe of an earlier session, metres, ... Default 2.0.
    pub thin_radius_m: f64,
    /// ... and within this yaw, degrees, adds nothing and is left out. Default 180 (position
    /// only): a spinning radar sees all around and the localiser registers at any rotation,
    /// so a keyframe of the same place driven the other way adds nothing either (with 20,
    /// one reversed drive of ten nearly doubled a merged map: README "Maps").
    pub thin_yaw_deg: f64,
    /// Re-optimise the merged multi-session graph ([`Map::optimise`] with `optimise`); false
    /// keeps the old keyframes where they are and the new ones at their localised poses.
    /// Default true.
    pub reoptimise: bool,
    /// The re-optimisation (`[merge.optimise]`).
    pub optimise: OptimiseConfig,
}

impl Default for MergeConfig {
    fn default() -> Self {
        MergeConfig {
            thin_radius_m: 2.0,
            thin_yaw_deg: 180.0,
            reoptimise: true,
            optimise: OptimiseConfig::default(),
        }
    }
}

impl MergeConfig {
    /// Checks value ranges, naming the field.
    pub fn validate(&self) -> Result<()> {
        for (k, v) in [
            ("thin_radius_m", self.thin_radius_m),
            ("thin_yaw_deg", self.thin_yaw_deg),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(MapError::Invalid(format!(
                    "merge.{k} must be >= 0, got {v}"
                )));
            }
        }
        self.optimise.validate()
    }
}

/// `T_b_a = T_a_b^-1` with first-order propagation of the (x, y, yaw) covariance (the
/// parameter convention of [`compose_with_covariance`]).
pub(crate) fn inverse_with_covariance(a_b: &Pose2, cov: &Matrix3<f64>) -> (Pose2, Matrix3<f64>) {
    let inv = a_b.inverse();
    let (c, s) = (a_b.rotation.cos_angle(), a_b.rotation.sin_angle());
    let t = inv.translation.vector;
    // t' = -R^T t, yaw' = -yaw
    let j = Matrix3::new(-c, -s, t.y, s, -c, -t.x, 0.0, 0.0, -1.0);
    (inv, symmetrise(&(j * cov * j.transpose())))
}

/// A verified registration of a new session's keyframe against a map keyframe.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InterSessionClosure {
    /// The keyframe's index within the new session.
    pub session_keyframe: usize,
    /// The map keyframe's id.
    pub map_keyframe: u32,
    /// `T_mapkeyframe_sessionkeyframe`, metres and radians.
    pub pose: Pose2,
    /// Covariance of `pose`'s (x, y, yaw).
    pub covariance: Matrix3<f64>,
}

impl Map {
    /// Adds a session localised against this map: each keyframe at its localised map pose
    /// (`map_poses[i]`; `None` = carried from the nearest localised one by the session's own
    /// poses), inter-session edges from `closures`, and thinning: a new keyframe within
    /// `config.thin_radius_m` and `config.thin_yaw_deg` of a keyframe of an earlier session
    /// adds nothing and is left out, so the map grows with the area covered, not with the
    /// number of drives. What the left-out keyframes measured is kept as edges: consecutive
    /// anchors (kept keyframes, and the map keyframes that left-out keyframes registered
    /// against) are joined by the session's chained odometry. With `config.reoptimise` the
    /// whole multi-session graph is then re-optimised ([`Map::optimise`]) and every
    /// keyframe's pose rewritten from the solution; nothing is saved here (save the map once
    /// afterwards: one transaction).
    pub fn merge_session(
        &mut self,
        data: SessionData,
        map_poses: &[Option<Pose2>],
        closures: &[InterSessionClosure],
        config: &MergeConfig,
    ) -> Result<MergeReport> {
        config.validate()?;
        self.check_description(&data)?;
        let (thin_radius_m, thin_yaw_deg) = (config.thin_radius_m, config.thin_yaw_deg);
        let n = data.keyframes.len();
        if map_poses.len() != n {
            return Err(MapError::Invalid(format!(
                "{} map poses for {n} keyframes",
                map_poses.len()
            )));
        }
        let Some(anchor) = (0..n).find(|&i| map_poses[i].is_some()) else {
            return Err(MapError::Invalid(
                "the session was never localised against the map: nothing to merge".into(),
            ));
        };
        // map poses for all: localised ones as they are, the others carried by the
        // session's own trajectory from the last localised keyframe before (or the first)
        let mut poses = Vec::with_capacity(n);
        let mut last = anchor;
        for i in 0..n {
            if map_poses[i].is_some() {
                last = i;
            }
            let t = map_poses[last].expect("localised")
                * data.keyframes[last].pose.inverse()
                * data.keyframes[i].pose;
            poses.push(map_poses[i].unwrap_or(t));
        }
        let old = self.keyframes.len();
        let redundant = |p: &Pose2| {
            self.keyframes[..old].iter().any(|k| {
                let d = k.pose.inverse() * p;
                d.translation.vector.norm() <= thin_radius_m
                    && d.rotation.angle().abs() <= thin_yaw_deg.to_radians()
            })
        };
        let keep: Vec<bool> = poses.iter().map(|p| !redundant(p)).collect();
        let sid = self.sessions.len() as u32;
        self.sessions.push(Session {
            id: sid,
            // its keyframes are at their localised poses, not at a survey's
            surveyed: false,
            ..data.session
        });
        let mut new_id = vec![None; n];
        for (i, k) in data.keyframes.into_iter().enumerate() {
            if keep[i] {
                let id = self.keyframes.len() as u32;
                new_id[i] = Some(id);
                self.keyframes.push(Keyframe {
                    id,
                    session: sid,
                    pose: poses[i],
                    ..k
                });
            }
        }
        // The session's constraints survive thinning: walking the session in order, every
        // kept keyframe and every left-out keyframe with a closure to the map is an anchor
        // (the kept node itself, or the map keyframe it registered against), and consecutive
        // anchors are joined by the session's chained odometry between them. Kept -> kept is
        // plain odometry; an edge through a closure is inter-session (it carries this
        // session's view of the map's geometry into the graph even when every keyframe of a
        // re-traversal is thinned).
        let odometry: Vec<Option<&MapEdge>> = (0..n)
            .map(|i| {
                data.edges
                    .iter()
                    .find(|e| e.kind == EdgeKind::Odometry && e.target as usize == i)
            })
            .collect();
        let mut first_closure: Vec<Option<&InterSessionClosure>> = vec![None; n];
        for c in closures {
            if c.session_keyframe < n
                && (c.map_keyframe as usize) < old
                && first_closure[c.session_keyframe].is_none()
            {
                first_closure[c.session_keyframe] = Some(c);
            }
        }
        let mut derived = 0;
        // previous anchor: (node, T_node_keyframe, its covariance, whether a kept keyframe)
        let mut prev: Option<(u32, Pose2, Matrix3<f64>, bool)> = None;
        let (mut chain, mut chain_cov) = (Pose2::identity(), Matrix3::zeros());
        for i in 0..n {
            if let Some(e) = odometry[i] {
                let c = e
                    .information
                    .try_inverse()
                    .unwrap_or_else(|| Matrix3::from_diagonal_element(1.0));
                (chain, chain_cov) =
                    compose_with_covariance(&chain, &chain_cov, &e.measurement, &c);
            }
            let here = match (new_id[i], first_closure[i]) {
                (Some(id), _) => Some((id, Pose2::identity(), Matrix3::zeros(), true)),
                (None, Some(c)) => Some((c.map_keyframe, c.pose, c.covariance, false)),
                (None, None) => None,
            };
            let Some((node, t_node_i, cov_node_i, kept)) = here else {
                continue;
            };
            if let Some((p, t_p_ip, cov_p, p_kept)) = prev {
                if p != node {
                    // T_p_node = T_p_ip * T_ip_i * T_node_i^-1
                    let (a, ca) = compose_with_covariance(&t_p_ip, &cov_p, &chain, &chain_cov);
                    let (inv, cinv) = inverse_with_covariance(&t_node_i, &cov_node_i);
                    let (m, cm) = compose_with_covariance(&a, &ca, &inv, &cinv);
                    let kind = if p_kept && kept {
                        EdgeKind::Odometry
                    } else {
                        derived += 1;
                        EdgeKind::InterSession
                    };
                    self.edges.push(MapEdge {
                        kind,
                        source: p,
                        target: node,
                        measurement: m,
                        information: information_from_covariance(&cm, COVARIANCE_FLOOR),
                    });
                }
            }
            prev = Some((node, t_node_i, cov_node_i, kept));
            (chain, chain_cov) = (Pose2::identity(), Matrix3::zeros());
        }
        for e in data
            .edges
            .iter()
            .filter(|e| e.kind == EdgeKind::LoopClosure)
        {
            if let (Some(a), Some(b)) = (new_id[e.source as usize], new_id[e.target as usize]) {
                self.edges.push(MapEdge {
                    source: a,
                    target: b,
                    ..e.clone()
                });
            }
        }
        let mut inter = 0;
        for c in closures {
            if let Some(Some(b)) = new_id.get(c.session_keyframe) {
                if (c.map_keyframe as usize) < old {
                    self.edges.push(MapEdge {
                        kind: EdgeKind::InterSession,
                        source: c.map_keyframe,
                        target: *b,
                        measurement: c.pose,
                        information: information_from_covariance(&c.covariance, COVARIANCE_FLOOR),
                    });
                    inter += 1;
                }
            }
        }
        let added = new_id.iter().filter(|x| x.is_some()).count();
        let optimisation = if config.reoptimise {
            Some(self.optimise(&config.optimise)?)
        } else {
            None
        };
        Ok(MergeReport {
            session: sid,
            added,
            thinned: n - added,
            inter_session_edges: inter + derived,
            optimisation,
        })
    }
}

/// Records a session localised against a map, for merging into it (`--update-map`): its
/// keyframes (a [`SessionRecorder`] with the map's place recognition) and, for each one, the
/// localised map pose and the map closure of its scan.
pub struct SessionMerger {
    recorder: SessionRecorder,
    fixes: Vec<(Option<Pose2>, Option<MapClosure>)>,
}

impl SessionMerger {
    /// A merger for a session localised against `map`.
    pub fn new(map: &Map) -> Result<Self> {
        Ok(SessionMerger {
            recorder: SessionRecorder::new(&map.place_recognition)?,
            fixes: Vec::new(),
        })
    }

    /// Takes note of one processed scan, the pipeline's update and the localiser's answer
    /// for it ([`crate::Localiser::process`]).
    pub fn observe(&mut self, scan: &PolarScan, update: &Update, pose: &MapPose) -> Result<()> {
        self.recorder.observe(scan, update)?;
        if update.keyframe.is_some() {
            self.fixes
                .push((pose.pose.filter(|_| pose.localised), pose.closure));
        }
        Ok(())
    }

    /// Merges the finished session into `map` ([`Map::merge_session`] with `config`); `name`
    /// and `source`: how the session is listed.
    pub fn finish(
        self,
        result: &SlamResult,
        name: &str,
        source: &str,
        map: &mut Map,
        config: &MergeConfig,
    ) -> Result<MergeReport> {
        let data = self.recorder.finish(result, name, source)?;
        let poses: Vec<Option<Pose2>> = self.fixes.iter().map(|f| f.0).collect();
        let closures: Vec<InterSessionClosure> = self
            .fixes
            .iter()
            .enumerate()
            .filter_map(|(i, (_, c))| {
                let c = c.as_ref()?;
                let kf = map.keyframes.get(c.keyframe as usize)?;
                // the closure's covariance is over T_map_scan: rotate its translation block
                // into the map keyframe's frame for T_keyframe_scan
                let r = kf.pose.rotation.to_rotation_matrix();
                let mut rot = Matrix3::identity();
                rot.fixed_view_mut::<2, 2>(0, 0).copy_from(r.matrix());
                Some(InterSessionClosure {
                    session_keyframe: i,
                    map_keyframe: c.keyframe,
                    pose: kf.pose.inverse() * c.pose,
                    covariance: symmetrise(&(rot.transpose() * c.covariance * rot)),
                })
            })
            .collect();
        map.merge_session(data, &poses, &closures, config)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inverse_covariance_matches_finite_differences() {
        let p = Pose2::new(nalgebra::Vector2::new(3.0, -1.5), 0.7);
        let cov = Matrix3::new(0.04, 0.01, 0.002, 0.01, 0.09, -0.003, 0.002, -0.003, 0.001);
        let (inv, c) = inverse_with_covariance(&p, &cov);
        assert!((inv * p).translation.vector.norm() < 1e-12);
        // numerical Jacobian of (x, y, yaw) -> inverse's (x, y, yaw)
        let v = |q: &Pose2| {
            nalgebra::Vector3::new(q.translation.x, q.translation.y, q.rotation.angle())
        };
        let mut j = Matrix3::zeros();
        let h = 1e-6;
        for k in 0..3 {
            let mut d = v(&p);
            d[k] += h;
            let q = Pose2::new(nalgebra::Vector2::new(d.x, d.y), d.z).inverse();
            j.set_column(k, &((v(&q) - v(&inv)) / h));
        }
        let expected = j * cov * j.transpose();
        assert!((expected - c).abs().max() < 1e-6, "{expected} vs {c}");
    }
}
