//! Whole sessions through the crate API: map a drive, or localise a drive against a map.
//!
//! Both run the embeddable [`Slam`] pipeline on scans in time order; mapping records its
//! keyframes ([`SessionRecorder`]), localisation feeds each scan and its odometry to a
//! [`Localiser`]. The command line (`radar-slam map build`, `radar-slam map localise`) is a
//! thin layer over these.

use radar_io::PolarScan;
use radar_slam::{Slam, SlamConfig, SlamResult};

use crate::build::{SessionData, SessionRecorder};
use crate::error::Result;
use crate::localise::{LocalisationConfig, LocalisationStats, Localiser, MapPose};
use crate::store::Map;

/// Runs SLAM over `scans` and returns the session for a map (`name`, `source` as listed in
/// the map) with the run's result. Keyframes are described with `config.place_recognition`.
pub fn map_session(
    scans: impl IntoIterator<Item = Result<PolarScan>>,
    config: &SlamConfig,
    name: &str,
    source: &str,
) -> Result<(SessionData, SlamResult)> {
    let mut slam = Slam::new(config.clone())?;
    let mut recorder = SessionRecorder::new(&config.place_recognition)?;
    for scan in scans {
        let scan = scan?;
        let update = slam.process(scan.clone())?;
        recorder.observe(&scan, &update)?;
    }
    let result = slam.finish()?;
    let data = recorder.finish(&result, name, source)?;
    Ok((data, result))
}

/// Localises every scan of `scans` against `map` (odometry from [`Slam`] with `config`):
/// one [`MapPose`] per scan, the counters, and the odometry run's result.
pub fn localise_session(
    scans: impl IntoIterator<Item = Result<PolarScan>>,
    config: &SlamConfig,
    map: Map,
    localisation: &LocalisationConfig,
) -> Result<(Vec<MapPose>, LocalisationStats, SlamResult)> {
    let mut slam = Slam::new(config.clone())?;
    let mut localiser = Localiser::new(map, localisation.clone())?;
    let mut poses = Vec::new();
    for scan in scans {
        let scan = scan?;
        let update = slam.process(scan.clone())?;
        poses.push(localiser.process(&scan, update.odometry.as_ref())?);
    }
    let result = slam.finish()?;
    Ok((poses, localiser.stats().clone(), result))
}

/// The map-frame poses of scans before the first fix, carried back from it along the
/// odometry (`odometry[k - 1]` = `T_{k-1,k}`): every scan gets a pose once any is fixed.
/// Returned poses keep `localised = false`.
pub fn backfill(poses: &mut [MapPose], odometry: &[radar_io::RelativePose]) {
    let Some(first) = poses.iter().position(|p| p.pose.is_some()) else {
        return;
    };
    let mut pose = poses[first].pose.expect("found above");
    for k in (0..first).rev() {
        if let Some(r) = odometry.get(k) {
            pose *= r.pose.inverse();
        }
        poses[k].pose = Some(pose);
        poses[k].covariance = poses[first].covariance;
    }
}
