//! Building the pipeline's parts from [`SlamConfig`]: adapters from the odometry, keypoint
//! and pose-graph crates to the traits the pipeline drives.

use nalgebra::Matrix3;
use radar_io::{PolarScan, Pose2, RelativePose};
use radar_pose_graph::{EdgeId, EdgeKind, NodeId, PoseGraph};
use serde::{Deserialize, Serialize};

use crate::components::{Odometry, PlaceDescription, PlaceRecognition, Registration};
use crate::config::{OdometryMethod, SlamConfig};
use crate::graph::GraphBackend;
use crate::place_index::PlaceSearch;
use crate::{Result, SlamError};

/// Azimuth sectors of the place embedding's ring-sector grid (6 degrees each).
pub const EMBEDDING_SECTORS: usize = 60;

/// Place recognition for loop closure.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlaceRecognitionConfig {
    /// Cartesian resolution of the images described and registered, metres per pixel.
    /// Default 0.5.
    pub resolution_m: f64,
    /// Their width and height, pixels (0.5 m * 201 px = +-50 m). Default 201.
    pub width_px: usize,
    /// Reflector height relative to the antenna for the slant-range projection of those
    /// images, metres (`radar_io::CartesianConfig::slant_height_m`; keep it equal to
    /// `odometry.dense.slant_height_m`, so closures and odometry see one geometry).
    /// Default 0. A map stores the value it was built with.
    pub slant_height_m: f64,
    /// Range bins max-pooled together in the compact scan kept per keyframe. Default 8
    /// (0.35 m bins for the Navtech's 4.32 cm).
    pub bin_decimation: usize,
    /// Range covered by the place embedding's rings, metres. Default 80.0.
    pub embedding_max_range_m: f64,
    /// Range rings of the place embedding (`radar_keypoints::RingSectorConfig::rings`).
    /// Default 40 (2 m each).
    pub embedding_rings: usize,
    /// Fourier harmonics per ring in the place embedding
    /// (`RingSectorConfig::harmonics`). Default 14.
    pub embedding_harmonics: usize,
    /// Every ring of the place embedding normalised on its own, so a vehicle alongside
    /// cannot outweigh the rest (`RingSectorConfig::ring_normalised`). Default true. A map
    /// stores the embedding settings it was built with; maps written before these keys
    /// existed are read with the earlier 20 rings, 6 harmonics, no ring normalisation.
    pub embedding_ring_normalised: bool,
    /// Registration acceptance: at least this many inlier keypoint matches. Default 30.
    pub min_inliers: usize,
    /// Registration acceptance: at most this weighted RMS inlier residual, metres.
    /// Default 0.6.
    pub max_residual_m: f64,
}

impl Default for PlaceRecognitionConfig {
    fn default() -> Self {
        PlaceRecognitionConfig {
            resolution_m: 0.5,
            width_px: 201,
            slant_height_m: 0.0,
            bin_decimation: 8,
            embedding_max_range_m: 80.0,
            embedding_rings: 40,
            embedding_harmonics: 14,
            embedding_ring_normalised: true,
            min_inliers: 30,
            max_residual_m: 0.6,
        }
    }
}

impl PlaceRecognitionConfig {
    /// The any-rotation registration settings of these loop closures (also used to verify
    /// closures to a prior map, so both are checked alike).
    pub fn closer_config(&self) -> radar_keypoints::LoopClosureConfig {
        let defaults = radar_keypoints::LoopClosureConfig::default();
        radar_keypoints::LoopClosureConfig {
            resolution_m: self.resolution_m,
            width_px: self.width_px,
            slant_height_m: self.slant_height_m,
            registration: radar_keypoints::RegistrationConfig {
                max_residual_m: self.max_residual_m,
                min_inliers: self.min_inliers,
                ..defaults.registration.clone()
            },
            ..defaults
        }
    }

    /// The place embedding's ring-sector settings; the sector count is fixed at
    /// [`EMBEDDING_SECTORS`] (every map so far was described with it).
    pub fn ring_sector(&self) -> radar_keypoints::RingSectorConfig {
        radar_keypoints::RingSectorConfig {
            rings: self.embedding_rings,
            sectors: EMBEDDING_SECTORS,
            harmonics: self.embedding_harmonics,
            max_range_m: self.embedding_max_range_m,
            ring_normalised: self.embedding_ring_normalised,
        }
    }

    /// These settings with the place embedding of `ring` (its rings, harmonics, range and
    /// normalisation), e.g. `RingSectorConfig::LEGACY` to query a map described before
    /// ring normalisation. `ring.sectors` must be [`EMBEDDING_SECTORS`] (the configuration
    /// has no key for it).
    pub fn with_embedding(&self, ring: &radar_keypoints::RingSectorConfig) -> Self {
        debug_assert_eq!(ring.sectors, EMBEDDING_SECTORS);
        PlaceRecognitionConfig {
            embedding_rings: ring.rings,
            embedding_harmonics: ring.harmonics,
            embedding_max_range_m: ring.max_range_m,
            embedding_ring_normalised: ring.ring_normalised,
            ..self.clone()
        }
    }

    /// The keys whose values differ between `self` and `other` among those that decide
    /// what a keyframe's stored description is (its embedding and compact scan: image
    /// geometry, bin decimation, embedding settings); the registration's acceptance bars
    /// (`min_inliers`, `max_residual_m`) are not among them. Empty when descriptions made
    /// with either can be compared.
    pub fn description_differences(&self, other: &Self) -> Vec<&'static str> {
        // every field named, so a new one needs a decision here
        let PlaceRecognitionConfig {
            resolution_m,
            width_px,
            slant_height_m,
            bin_decimation,
            embedding_max_range_m,
            embedding_rings,
            embedding_harmonics,
            embedding_ring_normalised,
            min_inliers: _,
            max_residual_m: _,
        } = other;
        let same = [
            ("resolution_m", self.resolution_m == *resolution_m),
            ("width_px", self.width_px == *width_px),
            ("slant_height_m", self.slant_height_m == *slant_height_m),
            ("bin_decimation", self.bin_decimation == *bin_decimation),
            (
                "embedding_max_range_m",
                self.embedding_max_range_m == *embedding_max_range_m,
            ),
            ("embedding_rings", self.embedding_rings == *embedding_rings),
            (
                "embedding_harmonics",
                self.embedding_harmonics == *embedding_harmonics,
            ),
            (
                "embedding_ring_normalised",
                self.embedding_ring_normalised == *embedding_ring_normalised,
            ),
        ];
        same.iter().filter(|(_, s)| !s).map(|(k, _)| *k).collect()
    }

    /// Checks value ranges, naming the key.
    pub fn validate(&self) -> std::result::Result<(), String> {
        if !(self.resolution_m.is_finite() && self.resolution_m > 0.0) {
            return Err(format!(
                "place_recognition.resolution_m must be > 0, got {}",
                self.resolution_m
            ));
        }
        if !(self.slant_height_m.is_finite() && self.slant_height_m.abs() < 20.0) {
            return Err(format!(
                "place_recognition.slant_height_m must be within +-20 m, got {}",
                self.slant_height_m
            ));
        }
        if self.bin_decimation == 0 {
            return Err("place_recognition.bin_decimation must be >= 1".into());
        }
        for (key, v) in [
            ("embedding_max_range_m", self.embedding_max_range_m),
            ("max_residual_m", self.max_residual_m),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("place_recognition.{key} must be > 0, got {v}"));
            }
        }
        if !(1..=1000).contains(&self.embedding_rings) {
            return Err(format!(
                "place_recognition.embedding_rings must be in 1..=1000, got {}",
                self.embedding_rings
            ));
        }
        // with no harmonic a normalised ring is a constant and the embedding all zeros
        if !(1..EMBEDDING_SECTORS / 2).contains(&self.embedding_harmonics) {
            return Err(format!(
                "place_recognition.embedding_harmonics must be in 1..{}, got {}",
                EMBEDDING_SECTORS / 2,
                self.embedding_harmonics
            ));
        }
        if self.width_px < 16 {
            return Err(format!(
                "place_recognition.width_px must be >= 16, got {}",
                self.width_px
            ));
        }
        Ok(())
    }
}

/// Dense Masking-by-Moving odometry (radar-odom).
struct Dense(radar_odom::DenseOdometry);

impl Odometry for Dense {
    fn process(&mut self, scan: &PolarScan) -> Result<Option<RelativePose>> {
        self.0
            .process(scan)
            .map_err(|e| SlamError::Odometry(e.to_string()))
    }

    fn health(&self) -> Option<radar_odom::FrameHealth> {
        self.0.last_health()
    }
}

/// The odometry `config.odometry` selects.
pub(crate) fn build_odometry(config: &SlamConfig) -> Result<Box<dyn Odometry>> {
    match config.odometry.method {
        OdometryMethod::Dense => {
            let odom = radar_odom::DenseOdometry::new(config.odometry.dense.clone())
                .map_err(|e| SlamError::Config(format!("odometry.dense: {e}")))?;
            Ok(Box::new(Dense(odom)))
        }
        OdometryMethod::Keypoints => crate::keypoint_frontend::build_odometry(config),
    }
}

/// The place recognition `config.place_recognition` selects.
pub(crate) fn build_place_recognition(
    config: &SlamConfig,
) -> Result<crate::keypoint_frontend::KeypointPlaces> {
    crate::keypoint_frontend::KeypointPlaces::new(&config.place_recognition)
}

/// radar-pose-graph's exact cosine index, created at the first embedding's dimension.
pub(crate) struct Places(Option<radar_pose_graph::PlaceIndex>);

impl PlaceSearch for Places {
    fn add(&mut self, embedding: &[f32]) {
        self.0
            .get_or_insert_with(|| radar_pose_graph::PlaceIndex::new(embedding.len()))
            .add(embedding);
    }

    fn query(&self, embedding: &[f32], exclude_recent: usize, k: usize) -> Vec<(usize, f32)> {
        // An invalid query embedding (zeros, wrong size) matches nothing.
        self.0
            .as_ref()
            .and_then(|i| i.try_query(embedding, exclude_recent, k).ok())
            .unwrap_or_default()
    }
}

pub(crate) fn build_place_index(_config: &SlamConfig) -> Result<Places> {
    Ok(Places(None))
}

/// radar-pose-graph's optimiser, node 0 anchored.
pub(crate) struct Graph {
    graph: PoseGraph,
    optimizer: radar_pose_graph::OptimizerConfig,
}

impl GraphBackend for Graph {
    type Edge = EdgeId;

    fn add_node(&mut self, initial: Pose2) -> usize {
        let id = self.graph.add_node(initial);
        if id.0 == 0 {
            // Anchoring node 0 of a fresh graph cannot fail.
            let _ = self.graph.set_anchor(id);
        }
        id.0
    }

    fn add_edge(
        &mut self,
        from: usize,
        to: usize,
        measurement: Pose2,
        information: Matrix3<f64>,
        loop_closure: bool,
    ) -> Result<EdgeId> {
        let kind = if loop_closure {
            EdgeKind::LoopClosure
        } else {
            EdgeKind::Odometry
        };
        self.graph
            .add_edge(NodeId(from), NodeId(to), measurement, information, kind)
            .map_err(|e| SlamError::PoseGraph(e.to_string()))
    }

    fn remove_edge(&mut self, edge: EdgeId) -> Result<()> {
        self.graph
            .remove_edge(edge)
            .map(|_| ())
            .map_err(|e| SlamError::PoseGraph(e.to_string()))
    }

    fn set_pose(&mut self, node: usize, pose: Pose2) -> Result<()> {
        self.graph
            .set_pose(NodeId(node), pose)
            .map_err(|e| SlamError::PoseGraph(e.to_string()))
    }

    fn optimise(&mut self) -> Result<()> {
        self.graph
            .optimise(&self.optimizer)
            .map(|_| ())
            .map_err(|e| SlamError::PoseGraph(e.to_string()))
    }

    fn pose(&self, node: usize) -> Pose2 {
        self.graph.poses()[node]
    }
}

pub(crate) fn build_graph(config: &SlamConfig) -> Result<Graph> {
    Ok(Graph {
        graph: PoseGraph::new(),
        optimizer: config.pose_graph.optimizer.to_optimizer_config(),
    })
}

/// A place recognition that never finds anything (loop closure disabled, or tests).
pub struct NoPlaceRecognition;

impl PlaceRecognition for NoPlaceRecognition {
    type Place = ();

    fn describe(&mut self, _scan: &PolarScan, _twist: [f64; 3]) -> Result<PlaceDescription<()>> {
        Ok(PlaceDescription {
            embedding: vec![0.0],
            place: (),
        })
    }

    fn register(&mut self, _: &(), _: &()) -> Result<Option<Registration>> {
        Ok(None)
    }
}
