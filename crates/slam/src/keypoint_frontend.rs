//! Keypoint odometry and keypoint place recognition (radar-keypoints).
//!
//! Place recognition: the ring-sector place embedding of each keyframe scan
//! (`radar_keypoints::place::place_embedding`, rotation invariant) for the index, and
//! `radar_keypoints::loop_closure::LoopCloser` (keypoint descriptors, Hough vote over a full
//! turn, robust weighted SVD, verification) for the metric closure at any rotation. Each
//! keyframe keeps a compact copy of its scan for later registration: power max-pooled over
//! `bin_decimation` range bins up to the range the registration image covers (about 66 KB
//! per keyframe for a 400-azimuth Navtech scan with the defaults).

use std::collections::VecDeque;

use radar_io::{PolarScan, RelativePose};
use radar_keypoints::loop_closure::LoopCloser;
use radar_keypoints::motion::Sweep;
use radar_keypoints::place::{place_embedding, RingSectorConfig};
use radar_keypoints::KeypointError;

use crate::components::{Odometry, PlaceDescription, PlaceRecognition, Registration};
use crate::frontends::PlaceRecognitionConfig;
use crate::{Result, SlamConfig, SlamError};

/// Keypoint odometry (radar-keypoints) and the health of its last estimate.
struct Keypoint(
    radar_keypoints::odometry::KeypointOdometry,
    Option<radar_odom::FrameHealth>,
);

impl Odometry for Keypoint {
    fn process(&mut self, scan: &PolarScan) -> Result<Option<RelativePose>> {
        use radar_odom::{FrameHealth, HealthReason};
        let before = self.0.stats();
        let r = self
            .0
            .process(scan)
            .map_err(|e| SlamError::Odometry(e.to_string()))?;
        let after = self.0.stats();
        // a failure returns the motion prior; a recovery came from the any-rotation search
        self.1 = Some(if after.failures > before.failures {
            FrameHealth::failed(HealthReason::WeakPeak)
        } else if after.recoveries > before.recoveries {
            FrameHealth::doubtful(HealthReason::Recovered)
        } else {
            FrameHealth::OK
        });
        Ok(r)
    }

    fn health(&self) -> Option<radar_odom::FrameHealth> {
        self.1
    }
}

/// Keypoint odometry built from `config.odometry.keypoints`.
pub(crate) fn build_odometry(config: &SlamConfig) -> Result<Box<dyn Odometry>> {
    let odom = radar_keypoints::odometry::KeypointOdometry::new(config.odometry.keypoints.clone())
        .map_err(|e| SlamError::Config(format!("odometry.keypoints: {e}")))?;
    Ok(Box::new(Keypoint(odom, None)))
}

/// What a keyframe keeps for registration: its compact scan and the twist it was swept at.
#[derive(Debug, Clone, PartialEq)]
pub struct SweptScan {
    /// The compact copy of the scan (see the module documentation).
    pub scan: PolarScan,
    /// Body twist during the sweep, `(vx, vy, omega)`: m/s, m/s, rad/s, sensor frame (zeros:
    /// standing still, or unknown).
    pub twist: [f64; 3],
}

impl SweptScan {
    /// The sweep for motion compensation (`None` when the scan's timing is unusable).
    pub fn sweep(&self) -> Option<Sweep> {
        Sweep::of(&self.scan, self.twist)
    }
}

/// A prepared frame and its sweep, cached by first-row timestamp.
type Prepared = (i64, radar_keypoints::Frame, Option<Sweep>);

/// Place embeddings and any-rotation registration from radar-keypoints.
pub struct KeypointPlaces {
    config: PlaceRecognitionConfig,
    ring: RingSectorConfig,
    closer: LoopCloser,
    /// The last query's prepared frame, keyed by its first-row timestamp.
    query_frame: Option<Prepared>,
    /// Recently registered candidates' prepared frames, keyed by first-row timestamp, the
    /// most recently used last (consecutive queries on a revisit mostly register against the
    /// same few old keyframes).
    candidate_frames: VecDeque<Prepared>,
}

/// Candidate frames kept for reuse: about 1.7 MB each with the defaults (201 x 201 pixels
/// of 9-value descriptors). On the simulated 9 km traversal 8 of them serve 442 of the 962
/// registrations.
const CANDIDATE_FRAMES_KEPT: usize = 8;

impl KeypointPlaces {
    /// Builds the front end for `config`.
    pub fn new(config: &PlaceRecognitionConfig) -> Result<Self> {
        config.validate().map_err(SlamError::Config)?;
        let closer = LoopCloser::new(config.closer_config())
            .map_err(|e| SlamError::Config(format!("place_recognition: {e}")))?;
        let ring = config.ring_sector();
        Ok(KeypointPlaces {
            config: config.clone(),
            ring,
            closer,
            query_frame: None,
            candidate_frames: VecDeque::with_capacity(CANDIDATE_FRAMES_KEPT + 1),
        })
    }

    /// The compact copy of a scan kept per keyframe (see the module documentation).
    fn compact(&self, scan: &PolarScan) -> PolarScan {
        let f = self.config.bin_decimation.max(1);
        let half = self.config.resolution_m * self.config.width_px as f64 / 2.0;
        let max_range = half * std::f64::consts::SQRT_2 + scan.range_resolution * f as f64;
        let used = ((max_range / scan.range_resolution).ceil() as usize).min(scan.bins);
        let bins = used.div_ceil(f).max(1);
        let mut power = Vec::with_capacity(scan.rows() * bins);
        for i in 0..scan.rows() {
            let row = &scan.row(i)[..used];
            power.extend(row.chunks(f).map(|c| c.iter().copied().max().unwrap_or(0)));
            power.resize((i + 1) * bins, 0);
        }
        PolarScan {
            timestamps: scan.timestamps.clone(),
            encoders: scan.encoders.clone(),
            valid_bytes: scan.valid_bytes.clone(),
            power,
            bins,
            range_resolution: scan.range_resolution * f as f64,
        }
    }
}

impl KeypointPlaces {
    /// `place` prepared for registration: its frame and, for motion compensation, its sweep
    /// (also the query side of map localisation).
    pub fn prepare(
        &mut self,
        place: &SweptScan,
    ) -> Result<(radar_keypoints::Frame, Option<Sweep>)> {
        let frame = self
            .closer
            .frame(&place.scan)
            .map_err(|e| SlamError::LoopClosure(e.to_string()))?;
        Ok((frame, place.sweep()))
    }
}

impl PlaceRecognition for KeypointPlaces {
    type Place = SweptScan;

    fn describe(
        &mut self,
        scan: &PolarScan,
        twist: [f64; 3],
    ) -> Result<PlaceDescription<SweptScan>> {
        let embedding = place_embedding(scan, &self.ring)
            .map_err(|e| SlamError::LoopClosure(format!("place embedding: {e}")))?;
        Ok(PlaceDescription {
            embedding,
            place: SweptScan {
                scan: self.compact(scan),
                twist,
            },
        })
    }

    fn register(
        &mut self,
        query: &SweptScan,
        candidate: &SweptScan,
    ) -> Result<Option<Registration>> {
        // The query is registered against several candidates in a row: prepare it once.
        let key = query.scan.first_timestamp();
        if self.query_frame.as_ref().map(|(k, ..)| *k) != Some(key) {
            let (frame, sweep) = self.prepare(query)?;
            self.query_frame = Some((key, frame, sweep));
        }
        let candidate_key = candidate.scan.first_timestamp();
        match self
            .candidate_frames
            .iter()
            .position(|(k, ..)| *k == candidate_key)
        {
            Some(i) => {
                let used = self.candidate_frames.remove(i).expect("index just found");
                self.candidate_frames.push_back(used);
            }
            None => {
                let (frame, sweep) = self.prepare(candidate)?;
                self.candidate_frames
                    .push_back((candidate_key, frame, sweep));
                if self.candidate_frames.len() > CANDIDATE_FRAMES_KEPT {
                    self.candidate_frames.pop_front();
                }
            }
        }
        let (Some((_, query_frame, query_sweep)), Some((_, candidate_frame, candidate_sweep))) =
            (&self.query_frame, self.candidate_frames.back())
        else {
            return Ok(None);
        };
        // T_candidate_query: the query (b) in the candidate's frame (a); compensated when
        // both sweeps are known
        let sweeps = candidate_sweep.as_ref().zip(query_sweep.as_ref());
        match self
            .closer
            .register_frames(candidate_frame, query_frame, sweeps)
        {
            Ok(m) => Ok(Some(Registration {
                pose: m.pose,
                covariance: m.covariance,
                inlier_weight: m.inlier_weight,
                residual_m: m.residual_m,
            })),
            // No consistent registration: not a closure.
            Err(KeypointError::NoConsensus(_)) => Ok(None),
            Err(e) => Err(SlamError::LoopClosure(e.to_string())),
        }
    }
}
