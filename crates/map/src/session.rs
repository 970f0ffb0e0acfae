//! Whole sessions through the crate API: map a drive, localise a drive against a map, or
//! localise it and merge it into the map ([`update_map`]).
//!
//! Both run the embeddable [`Slam`] pipeline on scans in time order; mapping records its
//! keyframes ([`SessionRecorder`]), localisation feeds each scan and its odometry to a
//! [`Localiser`]. The command line (`radar-slam map build`, `radar-slam map localise`) is a
//! thin layer over these.

use radar_io::PolarScan;
use std::path::Path;

use radar_slam::{Slam, SlamConfig, SlamResult, Update};

use crate::build::{MergeConfig, MergeReport, SessionData, SessionMerger, SessionRecorder};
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

/// The embeddable pipeline with a prior map: [`Slam`] (odometry, its own keyframes and loop
/// closures) with a [`Localiser`] against the map on every scan, and optionally the session
/// recorded for merging into the map at the end. For a vehicle that loads its map at start:
///
/// ```no_run
/// # fn main() -> radar_map::Result<()> {
/// use radar_map::{LocalisationConfig, MapSlam};
/// let mut slam = MapSlam::open(
///     radar_slam::SlamConfig::default(),
///     "street.map".as_ref(),
///     &LocalisationConfig::default(),
///     None, // or Some(MergeConfig::default()) to merge the drive into the map at the end
/// )?;
/// # let scans: Vec<radar_io::PolarScan> = Vec::new();
/// for scan in scans {
///     let out = slam.process(scan)?;
///     if let (true, Some(pose)) = (out.map_pose.localised, out.map_pose.pose) {
///         println!("T_map_scan {pose}"); // the map's frame: its first session's first scan
///     }
/// }
/// let done = slam.finish("today", "sensor")?;
/// # let _ = done; Ok(()) }
/// ```
pub struct MapSlam {
    slam: Slam,
    localiser: Localiser,
    merger: Option<(SessionMerger, MergeConfig)>,
}

/// What [`MapSlam::process`] gives for one scan.
#[derive(Debug, Clone)]
pub struct MapUpdate {
    /// The pipeline's update (odometry, its own optimised pose, keyframes, closures).
    pub update: Update,
    /// The scan's pose in the prior map's frame.
    pub map_pose: MapPose,
}

/// What [`MapSlam::finish`] gives.
#[derive(Debug, Clone)]
pub struct MapSlamResult {
    /// The pipeline's final result (in the session's own frame).
    pub result: SlamResult,
    /// The localisation counters.
    pub stats: LocalisationStats,
    /// The map: as loaded, or with the session merged (not saved: [`Map::save`] it).
    pub map: Map,
    /// What the merge did, when merging.
    pub merge: Option<MergeReport>,
}

impl MapSlam {
    /// The pipeline with `config`, localising against `map`; with `merge`, the session is
    /// recorded and merged into the map by [`MapSlam::finish`].
    pub fn new(
        config: SlamConfig,
        map: Map,
        localisation: &LocalisationConfig,
        merge: Option<MergeConfig>,
    ) -> Result<Self> {
        let merger = match merge {
            Some(m) => {
                m.validate()?;
                Some((SessionMerger::new(&map)?, m))
            }
            None => None,
        };
        Ok(MapSlam {
            slam: Slam::new(config)?,
            localiser: Localiser::new(map, localisation.clone())?,
            merger,
        })
    }

    /// As [`MapSlam::new`] with the map loaded from `path` ([`Map::load`]).
    pub fn open(
        config: SlamConfig,
        path: &Path,
        localisation: &LocalisationConfig,
        merge: Option<MergeConfig>,
    ) -> Result<Self> {
        Self::new(config, Map::load(path)?, localisation, merge)
    }

    /// Processes one scan: the pipeline, then localisation with its odometry.
    pub fn process(&mut self, scan: PolarScan) -> Result<MapUpdate> {
        let update = self.slam.process(scan.clone())?;
        let map_pose = self.localiser.process(&scan, update.odometry.as_ref())?;
        if let Some((m, _)) = self.merger.as_mut() {
            m.observe(&scan, &update, &map_pose)?;
        }
        Ok(MapUpdate { update, map_pose })
    }

    /// The map localised against.
    pub fn map(&self) -> &Map {
        self.localiser.map()
    }

    /// Localisation counters so far.
    pub fn stats(&self) -> &LocalisationStats {
        self.localiser.stats()
    }

    /// Finishes the pipeline and, when merging, merges the session into the map (`name`,
    /// `source`: how the session is listed; unused otherwise).
    pub fn finish(self, name: &str, source: &str) -> Result<MapSlamResult> {
        let result = self.slam.finish()?;
        let stats = self.localiser.stats().clone();
        let mut map = self.localiser.into_map();
        let merge = match self.merger {
            Some((m, config)) => Some(m.finish(&result, name, source, &mut map, &config)?),
            None => None,
        };
        Ok(MapSlamResult {
            result,
            stats,
            map,
            merge,
        })
    }
}

/// Runs [`MapSlam`] over `scans`: the map pose of every scan and the finished result.
fn run_map_slam(
    scans: impl IntoIterator<Item = Result<PolarScan>>,
    mut slam: MapSlam,
    name: &str,
    source: &str,
) -> Result<(Vec<MapPose>, MapSlamResult)> {
    let mut poses = Vec::new();
    for scan in scans {
        poses.push(slam.process(scan?)?.map_pose);
    }
    Ok((poses, slam.finish(name, source)?))
}

/// Localises every scan of `scans` against `map` (odometry from [`Slam`] with `config`):
/// one [`MapPose`] per scan, the counters, and the odometry run's result.
pub fn localise_session(
    scans: impl IntoIterator<Item = Result<PolarScan>>,
    config: &SlamConfig,
    map: Map,
    localisation: &LocalisationConfig,
) -> Result<(Vec<MapPose>, LocalisationStats, SlamResult)> {
    let slam = MapSlam::new(config.clone(), map, localisation, None)?;
    let (poses, done) = run_map_slam(scans, slam, "", "")?;
    Ok((poses, done.stats, done.result))
}

/// What [`update_map`] gives back.
#[derive(Debug, Clone)]
pub struct UpdatedMap {
    /// The map with the session merged (not saved: [`Map::save`] it, one transaction).
    pub map: Map,
    /// One [`MapPose`] per scan of the session, as localised while it ran.
    pub poses: Vec<MapPose>,
    /// The localisation counters.
    pub stats: LocalisationStats,
    /// What the merge did (thinning, inter-session edges, re-optimisation).
    pub report: MergeReport,
}

/// Localises every scan of `scans` against `map` (as [`localise_session`]) and merges the
/// session into it ([`Map::merge_session`] with `merge`: thinning, inter-session edges,
/// re-optimisation of the multi-session graph); `name`, `source`: how the session is listed.
pub fn update_map(
    scans: impl IntoIterator<Item = Result<PolarScan>>,
    config: &SlamConfig,
    map: Map,
    localisation: &LocalisationConfig,
    merge: &MergeConfig,
    name: &str,
    source: &str,
) -> Result<UpdatedMap> {
    let slam = MapSlam::new(config.clone(), map, localisation, Some(merge.clone()))?;
    let (poses, done) = run_map_slam(scans, slam, name, source)?;
    Ok(UpdatedMap {
        map: done.map,
        poses,
        stats: done.stats,
        report: done.merge.unwrap_or_default(),
    })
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
