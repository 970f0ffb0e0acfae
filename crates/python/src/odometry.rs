//! `Odometry`: the radar odometry of `radar-slam odometry`, scan by scan, and
//! `odometry_file`, the whole command (its CSV byte for byte).

use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::sync::Mutex;

use pyo3::prelude::*;
use pyo3::types::PyDict;
use radar_keypoints::KeypointOdometryConfig;
use radar_odom::DenseOdometryConfig;
use radar_session::{FrontEnd, OdometryMethod};

use crate::config::ConfigText;
use crate::scan::Scan;
use crate::to_py;

/// The front end `method` ("dense" or "keypoints") with `config` (None, a dict or the path
/// of a TOML: for dense a dense odometry configuration, for keypoints a run configuration,
/// of which `[odometry.keypoints]` is used, as the CLI's `odometry --config`).
fn front_end(
    py: Python<'_>,
    config: Option<&Bound<'_, PyAny>>,
    method: &str,
) -> PyResult<FrontEnd> {
    let method: OdometryMethod = method.parse().map_err(to_py)?;
    let config = ConfigText::from_py(config)?;
    match method {
        OdometryMethod::Dense => {
            let c = config
                .parse(|t| DenseOdometryConfig::from_toml_str(t).map_err(anyhow::Error::from))?;
            py.detach(|| FrontEnd::dense(c)).map_err(to_py)
        }
        OdometryMethod::Keypoints => {
            // as `radar-slam odometry --method keypoints --config`: a run configuration's
            // [odometry.keypoints]
            let c: KeypointOdometryConfig = config
                .parse(|t| Ok(radar_slam::SlamConfig::from_toml(t)?))
                .map(|c: radar_slam::SlamConfig| c.odometry.keypoints)?;
            py.detach(|| FrontEnd::keypoints(c)).map_err(to_py)
        }
    }
}

/// Radar odometry, as ``radar-slam odometry`` runs it: ``method="dense"``
/// (Masking-by-Moving, the default) or ``"keypoints"`` (Under the Radar).
///
/// ``config``: None (defaults), a dict, or the path of a TOML, as ``radar-slam odometry
/// --config`` takes it (dense: a dense odometry configuration, e.g. from ``radar-slam
/// calibrate``; keypoints: a run configuration, of which ``[odometry.keypoints]`` is used).
/// ``process(scan)`` returns None for the first scan, then the relative pose ``T_{k-1,k}``
/// as a dict: the four timestamps, ``pose`` ([x, y, yaw], metres and radians),
/// ``covariance`` (3x3) and ``quality`` ({"verdict": "ok"|"doubtful"|"failed", "reason":
/// ...}).
#[pyclass(frozen, module = "radar_slam")]
pub struct Odometry {
    inner: Mutex<FrontEnd>,
}

#[pymethods]
impl Odometry {
    #[new]
    #[pyo3(signature = (config = None, method = "dense"))]
    fn new(py: Python<'_>, config: Option<&Bound<'_, PyAny>>, method: &str) -> PyResult<Self> {
        Ok(Odometry {
            inner: Mutex::new(front_end(py, config, method)?),
        })
    }

    /// Registers `scan` against the previous one; None for the first scan.
    fn process<'py>(
        &self,
        py: Python<'py>,
        scan: PyRef<'py, Scan>,
    ) -> PyResult<Option<Bound<'py, PyDict>>> {
        let polar = &scan.inner;
        let mut odometry = self
            .inner
            .lock()
            .map_err(|_| to_py(anyhow::anyhow!("the odometry failed in another thread")))?;
        let odometry: &mut FrontEnd = &mut odometry;
        let (relative, health) = py.detach(|| odometry.process(polar)).map_err(to_py)?;
        relative
            .map(|r| crate::poses::relative_to_dict(py, &r, health))
            .transpose()
    }
}

/// Runs ``radar-slam odometry`` over the dataset folder ``dataset`` and writes its CSV to
/// ``output`` (the same file, byte for byte; rows written as they come). ``method`` and
/// ``config`` as :class:`Odometry`. Returns what the run did as a dict: ``scans``,
/// ``poses``, ``unreadable``, ``failed``, ``wall_s``, ``scans_per_s``, ``health``
/// (verdict and reason counts, flagged scans), ``interrupted`` and ``result_lines`` (what
/// the CLI prints). Ctrl-C ends it after the current scan, the rows so far written, and
/// raises ``KeyboardInterrupt``.
#[pyfunction]
#[pyo3(signature = (dataset, output, config = None, method = "dense", quiet = true))]
pub(crate) fn odometry_file<'py>(
    py: Python<'py>,
    dataset: PathBuf,
    output: PathBuf,
    config: Option<&Bound<'py, PyAny>>,
    method: &str,
    quiet: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let front = front_end(py, config, method)?;
    let stop = AtomicBool::new(false);
    let text = crate::interruptible(py, &stop, || {
        let report = radar_session::run_odometry(&dataset, &output, front, quiet, Some(&stop))?;
        let mut value = serde_json::to_value(&report)?;
        value["result_lines"] = serde_json::to_value(report.result_lines())?;
        anyhow::Ok(value.to_string())
    })?
    .map_err(to_py)?;
    py.import("json")?.call_method1("loads", (text,))
}
