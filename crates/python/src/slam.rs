//! `Slam`: the full pipeline (odometry, keyframes, loop closures, pose graph), scan by scan.

use std::sync::Mutex;

use numpy::{IntoPyArray, PyArray1, PyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use radar_io::{pose_to_xyyaw, Pose2, StampedPose};
use radar_slam::SlamConfig;

use crate::config::ConfigText;
use crate::scan::Scan;
use crate::to_py;

/// The SLAM pipeline of ``radar-slam run``, scan by scan.
///
/// ``config``: None (defaults), a dict, or the path of a run configuration TOML (its
/// ``[output]`` section, if any, is ignored here). ``process(scan)`` returns the update as a
/// dict (``frame``, ``radar_timestamp``, ``timestamp``, ``pose`` and ``odometry_pose`` as
/// [x, y, yaw] in the first scan's frame, ``keyframe``, ``loop_closures``,
/// ``trajectory_updated``, ``odometry`` (the relative pose dict or None)); ``finish()``
/// optimises and returns the result (``radar_timestamps``, ``timestamps``, ``poses`` (N x 3),
/// ``relative`` (its steps ``T_{k-1,k}`` as columns, ``poses.csv``),
/// ``odometry`` (columns), ``keyframes``, ``loop_closures``, ``stats``).
#[pyclass(frozen, module = "radar_slam")]
pub struct Slam {
    inner: Mutex<Option<radar_slam::Slam>>,
}

fn xyyaw_rows<'py>(py: Python<'py>, poses: &[Pose2]) -> Bound<'py, PyArray2<f64>> {
    let a = ndarray::Array2::from_shape_fn((poses.len(), 3), |(i, j)| pose_to_xyyaw(&poses[i])[j]);
    a.into_pyarray(py)
}

fn stamps<'py>(
    py: Python<'py>,
    t: &[StampedPose],
    f: fn(&StampedPose) -> i64,
) -> Bound<'py, PyArray1<i64>> {
    t.iter().map(f).collect::<Vec<i64>>().into_pyarray(py)
}

#[pymethods]
impl Slam {
    #[new]
    #[pyo3(signature = (config = None))]
    fn new(py: Python<'_>, config: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        let config = ConfigText::from_py(config)?.parse(|t| {
            Ok::<SlamConfig, anyhow::Error>(radar_session::RunConfig::from_toml(t)?.slam)
        })?;
        let inner = py.detach(|| radar_slam::Slam::new(config)).map_err(to_py)?;
        Ok(Slam {
            inner: Mutex::new(Some(inner)),
        })
    }

    /// Processes one scan (a copy of it goes to the pipeline).
    fn process<'py>(
        &self,
        py: Python<'py>,
        scan: PyRef<'py, Scan>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let polar = scan.inner.clone();
        let mut guard = self
            .inner
            .lock()
            .map_err(|_| to_py(anyhow::anyhow!("the pipeline failed in another thread")))?;
        let slam = guard
            .as_mut()
            .ok_or_else(|| to_py(radar_slam::SlamError::Finished))?;
        let u = py.detach(|| slam.process(polar)).map_err(to_py)?;
        let d = PyDict::new(py);
        d.set_item("frame", u.frame)?;
        d.set_item("radar_timestamp", u.radar_timestamp)?;
        d.set_item("timestamp", u.timestamp)?;
        d.set_item("pose", pose_to_xyyaw(&u.pose).to_vec().into_pyarray(py))?;
        d.set_item(
            "odometry_pose",
            pose_to_xyyaw(&u.odometry_pose).to_vec().into_pyarray(py),
        )?;
        d.set_item("keyframe", u.keyframe)?;
        d.set_item("loop_closures", u.loop_closures.len())?;
        d.set_item("trajectory_updated", u.trajectory_updated)?;
        match &u.odometry {
            Some(r) => d.set_item("odometry", crate::poses::relative_to_dict(py, r, u.health)?)?,
            None => d.set_item("odometry", py.None())?,
        }
        Ok(d)
    }

    /// Waits for the background work, optimises once more and returns the result; the
    /// pipeline takes no more scans after this.
    fn finish<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let slam = self
            .inner
            .lock()
            .map_err(|_| to_py(anyhow::anyhow!("the pipeline failed in another thread")))?
            .take()
            .ok_or_else(|| to_py(radar_slam::SlamError::Finished))?;
        let r = py.detach(move || slam.finish()).map_err(to_py)?;
        let d = PyDict::new(py);
        d.set_item(
            "radar_timestamps",
            stamps(py, &r.trajectory, |p| p.radar_timestamp),
        )?;
        d.set_item("timestamps", stamps(py, &r.trajectory, |p| p.timestamp))?;
        let poses: Vec<Pose2> = r.trajectory.iter().map(|p| p.pose).collect();
        d.set_item("poses", xyyaw_rows(py, &poses))?;
        let odo: Vec<Pose2> = r.odometry_trajectory.iter().map(|p| p.pose).collect();
        d.set_item("odometry_poses", xyyaw_rows(py, &odo))?;
        d.set_item(
            "odometry",
            crate::poses::relatives_to_columns(py, &r.odometry)?,
        )?;
        let relative = radar_session::output::poses::relative_poses(&r.trajectory);
        d.set_item(
            "relative",
            crate::poses::relatives_to_columns(py, &relative)?,
        )?;
        let kf: Vec<Pose2> = r.keyframes.iter().map(|(_, p)| *p).collect();
        d.set_item(
            "keyframes",
            r.keyframes.iter().map(|(i, _)| *i).collect::<Vec<usize>>(),
        )?;
        d.set_item("keyframe_poses", xyyaw_rows(py, &kf))?;
        d.set_item("loop_closures", r.loop_closures.len())?;
        let stats = serde_json::to_string(&r.stats).map_err(to_py)?;
        d.set_item("stats", py.import("json")?.call_method1("loads", (stats,))?)?;
        Ok(d)
    }
}
