//! The standard outputs of `radar-slam run` as [`Sink`]s, one per file (group), in the order
//! [`crate::SessionBuilder::standard_sinks`] adds them.

use nalgebra::Point2;
use radar_io::{PolarScan, Pose2, StampedPose};
use radar_slam::{Slam, SlamResult};

use crate::error::Result;
use crate::output::foxglove::{McapSink, Record};
use crate::output::loops;
use crate::output::odometry_csv::OdometryCsv;
use crate::output::plot::{self, PlotInput};
use crate::output::poses;
use crate::output::scan_image::ScanImager;
use crate::output::settings::OutputConfig;
use crate::sink::{FinishEvent, ScanEvent, Sink, SinkOutcome};
use std::path::Path;

/// `odometry.csv`, row by row as the scans are processed.
pub struct OdometryCsvSink(OdometryCsv);

impl OdometryCsvSink {
    /// Creates `<output>/odometry.csv` with its header.
    pub fn create(output: &Path) -> Result<Self> {
        Ok(OdometryCsvSink(OdometryCsv::create(
            output.join("odometry.csv"),
        )?))
    }
}

impl Sink for OdometryCsvSink {
    fn scan(&mut self, event: &ScanEvent) -> Result<()> {
        if let Some(r) = &event.update.odometry {
            self.0.write(r, event.update.health)?;
        }
        Ok(())
    }

    fn finish(self: Box<Self>, _event: &FinishEvent) -> Result<SinkOutcome> {
        self.0.finish()?;
        Ok(files(&["odometry.csv"]))
    }
}

/// `poses.csv`, `poses_kitti.txt`, `poses_tum.txt`: the optimised trajectory, at the end.
pub struct TrajectorySink;

impl Sink for TrajectorySink {
    fn finish(self: Box<Self>, event: &FinishEvent) -> Result<SinkOutcome> {
        poses::write_trajectory_files(event.output, &event.result.trajectory)?;
        Ok(files(&["poses.csv", "poses_kitti.txt", "poses_tum.txt"]))
    }
}

/// `loop_closures.csv`: every registered candidate, accepted or rejected, at the end.
pub struct LoopClosuresSink;

impl Sink for LoopClosuresSink {
    fn finish(self: Box<Self>, event: &FinishEvent) -> Result<SinkOutcome> {
        loops::write(
            &event.output.join("loop_closures.csv"),
            &event.result.loop_closures,
            &event.result.rejected_closures,
        )?;
        Ok(files(&["loop_closures.csv"]))
    }
}

/// `run.mcap`: scan images, poses, keypoints and health per scan, the keyframe trajectory
/// and loop closures as they change, and the final ones.
pub struct McapOutput {
    writer: McapSink,
    imager: ScanImager,
    config: OutputConfig,
    /// The image of the scan being processed, when one is due.
    image: Option<(Vec<u8>, usize, usize)>,
    trajectory_dirty: bool,
}

impl McapOutput {
    /// Creates `<output>/run.mcap`.
    pub fn create(output: &Path, config: &OutputConfig) -> Result<Self> {
        Ok(McapOutput {
            writer: McapSink::create(&output.join("run.mcap"))?,
            imager: ScanImager::from_config(config),
            config: config.clone(),
            image: None,
            trajectory_dirty: false,
        })
    }
}

impl Sink for McapOutput {
    fn decoded(&mut self, index: usize, scan: &PolarScan) {
        let every = self.config.mcap_image_every_scans;
        self.image = if every > 0 && index % every == 0 {
            self.imager.image(scan).ok()
        } else {
            None
        };
    }

    fn scan(&mut self, event: &ScanEvent) -> Result<()> {
        let (update, slam, out) = (event.update, event.slam, &self.config);
        let keypoints = slam
            .keypoints()
            .into_iter()
            .take(out.mcap_max_keypoints)
            .map(|(p, _)| {
                let q = update.pose * Point2::new(p[0], p[1]);
                [q.x, q.y]
            })
            .collect();
        self.writer.send(Record::Scan {
            time_us: update.timestamp,
            image: self.image.take(),
            pose: update.pose,
            odometry_pose: update.odometry_pose,
            keypoints,
            health: update.health,
        })?;
        self.trajectory_dirty |= update.keyframe.is_some() || update.trajectory_updated;
        let due = out.mcap_trajectory_every_scans > 0
            && update.frame % out.mcap_trajectory_every_scans == 0;
        if due && self.trajectory_dirty {
            self.writer.send(Record::Trajectory {
                time_us: update.timestamp,
                poses: slam.keyframe_trajectory(),
            })?;
            self.trajectory_dirty = false;
        }
        if !update.loop_closures.is_empty() {
            self.writer.send(Record::Loops {
                time_us: update.timestamp,
                segments: loop_segments_live(slam),
            })?;
        }
        Ok(())
    }

    fn finish(self: Box<Self>, event: &FinishEvent) -> Result<SinkOutcome> {
        let time_us = event.last_time_us;
        self.writer.send(Record::Trajectory {
            time_us,
            poses: event.result.keyframes.iter().map(|(_, p)| *p).collect(),
        })?;
        self.writer.send(Record::Loops {
            time_us,
            segments: loop_segments(event.result),
        })?;
        let messages = self.writer.finish()?;
        Ok(SinkOutcome {
            messages,
            ..files(&["run.mcap"])
        })
    }
}

/// `trajectory.png`: odometry, optimised trajectory, gt and loop closures, top view.
pub struct PlotSink;

impl Sink for PlotSink {
    fn finish(self: Box<Self>, event: &FinishEvent) -> Result<SinkOutcome> {
        let result = event.result;
        let xy = |t: &[StampedPose]| -> Vec<[f64; 2]> {
            t.iter()
                .map(|p| [p.pose.translation.vector.x, p.pose.translation.vector.y])
                .collect()
        };
        let gt = ground_truth_positions(event.gt_by_timestamp, result);
        let title = format!(
            "{}: {} scans, {} loop closures",
            event.input_name,
            result.trajectory.len(),
            result.loop_closures.len()
        );
        plot::write(
            &event.output.join("trajectory.png"),
            &PlotInput {
                odometry: &xy(&result.odometry_trajectory),
                optimised: &xy(&result.trajectory),
                ground_truth: gt.as_deref(),
                loops: &loop_segments(result),
                title: &title,
            },
        )?;
        Ok(files(&["trajectory.png"]))
    }
}

fn files(names: &[&str]) -> SinkOutcome {
    SinkOutcome {
        files: names.iter().map(|s| s.to_string()).collect(),
        ..Default::default()
    }
}

fn loop_segments_live(slam: &Slam) -> Vec<([f64; 2], [f64; 2])> {
    let kf = slam.keyframe_trajectory();
    slam.loop_closures()
        .iter()
        .filter_map(|c| segment(kf.get(c.match_keyframe)?, kf.get(c.query_keyframe)?))
        .collect()
}

fn loop_segments(result: &SlamResult) -> Vec<([f64; 2], [f64; 2])> {
    result
        .loop_closures
        .iter()
        .filter_map(|c| {
            segment(
                &result.keyframes.get(c.match_keyframe)?.1,
                &result.keyframes.get(c.query_keyframe)?.1,
            )
        })
        .collect()
}

fn segment(a: &Pose2, b: &Pose2) -> Option<([f64; 2], [f64; 2])> {
    let (a, b) = (a.translation.vector, b.translation.vector);
    Some(([a.x, a.y], [b.x, b.y]))
}

/// Ground-truth positions of the processed scans, in the first processed scan's frame.
fn ground_truth_positions(
    by_ts: &std::collections::HashMap<i64, Pose2>,
    result: &SlamResult,
) -> Option<Vec<[f64; 2]>> {
    if by_ts.is_empty() {
        return None;
    }
    let first = result.trajectory.first()?;
    let origin = by_ts.get(&first.radar_timestamp)?.inverse();
    let out: Vec<[f64; 2]> = result
        .trajectory
        .iter()
        .filter_map(|p| by_ts.get(&p.radar_timestamp))
        .map(|g| {
            let t = (origin * g).translation.vector;
            [t.x, t.y]
        })
        .collect();
    (out.len() > 1).then_some(out)
}
