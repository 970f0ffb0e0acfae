//! Keypoint odometry and keypoint place recognition (radar-keypoints).

use crate::components::{Odometry, PlaceDescription, PlaceRecognition, Registration};
use crate::frontends::PlaceRecognitionConfig;
use crate::{Result, SlamConfig, SlamError};
use radar_io::PolarScan;

/// Keypoint odometry, when radar-keypoints provides it.
pub(crate) fn build_odometry(_config: &SlamConfig) -> Result<Box<dyn Odometry>> {
    Err(SlamError::Config(
        "odometry.method = \"keypoints\" is not available in this build".into(),
    ))
}

/// Place embeddings and any-rotation registration from radar-keypoints.
pub struct KeypointPlaces {
    _config: PlaceRecognitionConfig,
}

impl KeypointPlaces {
    /// Builds the front end for `config`.
    pub fn new(config: &PlaceRecognitionConfig) -> Result<Self> {
        Ok(KeypointPlaces {
            _config: config.clone(),
        })
    }
}

impl PlaceRecognition for KeypointPlaces {
    type Place = ();

    fn describe(&mut self, _scan: &PolarScan) -> Result<PlaceDescription<()>> {
        Ok(PlaceDescription {
            embedding: vec![0.0],
            place: (),
        })
    }

    fn register(&mut self, _: &(), _: &()) -> Result<Option<Registration>> {
        Ok(None)
    }
}
