//! `radar-slam run` with maps (issue 16): `--save-map` writes the session as a new map,
//! `--map` localises it against a prior map (`poses_map.csv`, `localisation.json`), and
//! `--update-map` merges it into that map. Sinks of the session (radar-session); the work is in
//! radar-map.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::Context as _;
use radar_io::{PolarScan, Pose2};
use radar_map::{
    LocalisationConfig, Localiser, Map, MapPose, MergeConfig, SessionMerger, SessionRecorder,
};
use radar_session::{FinishEvent, ScanEvent, Sink, SinkOutcome};

/// Records the session's keyframes; at the end saves them as a new map (`--save-map`).
pub struct MapWriter {
    path: PathBuf,
    name: String,
    recorder: SessionRecorder,
    last: Option<PolarScan>,
}

impl MapWriter {
    /// A writer of `path` for a session read from `name` (the dataset folder or service).
    pub fn new(
        path: &Path,
        name: &str,
        config: &radar_slam::PlaceRecognitionConfig,
    ) -> anyhow::Result<Self> {
        Ok(MapWriter {
            path: path.to_path_buf(),
            name: name.to_string(),
            recorder: SessionRecorder::new(config)?,
            last: None,
        })
    }
}

impl Sink for MapWriter {
    fn decoded(&mut self, _index: usize, scan: &PolarScan) {
        self.last = Some(scan.clone());
    }

    fn scan(&mut self, e: &ScanEvent) -> radar_session::Result<()> {
        if let Some(scan) = &self.last {
            self.recorder
                .observe(scan, e.update)
                .map_err(anyhow::Error::from)?;
        }
        Ok(())
    }

    fn finish(self: Box<Self>, e: &FinishEvent) -> radar_session::Result<SinkOutcome> {
        let this = *self;
        let config = this.recorder.place_recognition().clone();
        let data = this
            .recorder
            .finish(e.result, e.input_name, &this.name)
            .map_err(anyhow::Error::from)?;
        let mut map = Map::new(config);
        map.add_session(data, &Pose2::identity())
            .map_err(anyhow::Error::from)?;
        map.save(&this.path).map_err(anyhow::Error::from)?;
        Ok(SinkOutcome {
            lines: vec![format!(
                "map: {} keyframes saved to {}",
                map.keyframes.len(),
                this.path.display()
            )],
            ..Default::default()
        })
    }
}

/// Localises every scan against a prior map (`--map`); with `update`, merges the session
/// into it at the end (`--update-map`); with a publisher (`--publish`), sends every map pose
/// as it is computed (`PoseKind::Localised`, frame `prior_map`, the localised flag).
pub struct MapLocaliser {
    publisher: Option<Arc<radar_ipc::PosePublisher>>,
    published: u64,
    path: PathBuf,
    name: String,
    localiser: Localiser,
    merger: Option<(SessionMerger, MergeConfig)>,
    poses: Vec<MapPose>,
    last: Option<PolarScan>,
}

impl MapLocaliser {
    /// Loads the map at `path`; `name`: the dataset folder or service of this session.
    pub fn new(
        path: &Path,
        name: &str,
        update: bool,
        localisation: &LocalisationConfig,
        merge: &MergeConfig,
        publisher: Option<Arc<radar_ipc::PosePublisher>>,
    ) -> anyhow::Result<Self> {
        let map = Map::load(path)?;
        let merger = if update {
            Some((SessionMerger::new(&map)?, merge.clone()))
        } else {
            None
        };
        Ok(MapLocaliser {
            publisher,
            published: 0,
            path: path.to_path_buf(),
            name: name.to_string(),
            localiser: Localiser::new(map, localisation.clone())?,
            merger,
            poses: Vec::new(),
            last: None,
        })
    }
}

impl Sink for MapLocaliser {
    fn decoded(&mut self, _index: usize, scan: &PolarScan) {
        self.last = Some(scan.clone());
    }

    fn scan(&mut self, e: &ScanEvent) -> radar_session::Result<()> {
        let Some(scan) = self.last.take() else {
            return Ok(());
        };
        let p = self
            .localiser
            .process(&scan, e.update.odometry.as_ref())
            .map_err(anyhow::Error::from)?;
        if let (Some(publisher), Some(pose)) = (&self.publisher, p.pose) {
            let stamped = radar_io::StampedPose {
                radar_timestamp: e.update.radar_timestamp,
                timestamp: e.update.timestamp,
                pose,
                covariance: Some(p.covariance),
            };
            match publisher.publish_localised(&stamped, p.localised) {
                Ok(_) => self.published += 1,
                Err(err) => {
                    e.progress
                        .println(&format!("prior-map pose publishing stopped: {err}"));
                    self.publisher = None;
                }
            }
        }
        if let Some((m, _)) = self.merger.as_mut() {
            m.observe(&scan, e.update, &p)
                .map_err(anyhow::Error::from)?;
        }
        self.poses.push(p);
        Ok(())
    }

    fn finish(self: Box<Self>, e: &FinishEvent) -> radar_session::Result<SinkOutcome> {
        let mut this = *self;
        let stats = this.localiser.stats().clone();
        let mut lines = vec![format!(
            "map: first fix at scan {}, {:.1} % of {} scans localised, {} map closures",
            stats
                .first_fix_frame
                .map_or("-".to_string(), |f| f.to_string()),
            100.0 * stats.localised as f64 / stats.scans.max(1) as f64,
            stats.scans,
            stats.closures
        )];
        let map_world = super::map::map_world_pose(this.localiser.map());
        // errors against the simulator's world frame, when both drives are simulated
        let metrics = map_world.and_then(|t_world_map| {
            super::map::world_poses(Path::new(&this.name))
                .map(|gt| radar_map::evaluate(&this.poses, &gt, &t_world_map, 5.0))
        });
        radar_map::backfill(&mut this.poses, &e.result.odometry);
        super::map::write_poses_map(&e.output.join("poses_map.csv"), &this.poses)?;
        let summary = serde_json::json!({
            "map": this.path.display().to_string(),
            "stats": stats,
            "metrics_vs_world_gt": metrics,
        });
        let json = e.output.join("localisation.json");
        std::fs::write(
            &json,
            serde_json::to_string_pretty(&summary).map_err(anyhow::Error::from)?,
        )
        .with_context(|| format!("writing {}", json.display()))?;
        let mut files = vec!["poses_map.csv".to_string(), "localisation.json".to_string()];
        if let Some((merger, merge)) = this.merger.take() {
            let mut map = this.localiser.into_map();
            let report = merger
                .finish(e.result, e.input_name, &this.name, &mut map, &merge)
                .map_err(anyhow::Error::from)?;
            map.save(&this.path).map_err(anyhow::Error::from)?;
            lines.push(format!(
                "map: session {} merged into {}: {} keyframes added, {} thinned, {} inter-session edges",
                report.session,
                this.path.display(),
                report.added,
                report.thinned,
                report.inter_session_edges
            ));
            if let Some(o) = &report.optimisation {
                lines.push(format!(
                    "map: re-optimised {} keyframes / {} edges: chi2 {:.1} -> {:.1}, {} closures rejected, largest move {:.2} m, {} surveyed keyframes held, {:.2} s",
                    o.nodes, o.edges, o.initial_chi2, o.final_chi2, o.rejected, o.max_moved_m, o.held, o.time_s
                ));
            }
            files.push(this.path.display().to_string());
        }
        if this.published > 0 {
            lines.push(format!(
                "map: published {} prior-map poses (kind localised, frame prior_map)",
                this.published
            ));
        }
        if let Some(m) = metrics {
            lines.push(format!(
                "map: vs gt/world_poses.csv: median {:.3} m, p95 {:.3} m, {} false fixes",
                m.position_error_median_m, m.position_error_p95_m, m.false_fixes
            ));
        }
        Ok(SinkOutcome {
            files,
            lines,
            ..Default::default()
        })
    }
}
