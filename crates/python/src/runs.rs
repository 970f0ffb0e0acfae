//! Whole-dataset calls: `run` (the session of `radar-slam run`), `evaluate` (`radar-slam
//! eval`) and `simulate` (`radar-slam simulate`, Oxford layout). Each releases the GIL.

use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use numpy::{PyReadonlyArray1, PyReadonlyArray3};
use pyo3::prelude::*;
use radar_eval::{DriftOptions, EvalOptions};
use radar_session::evaluation::{evaluate_estimates, EvalInput};
use radar_session::simulate::SimulateRequest;
use radar_session::{FolderSource, RunConfig, Session};
use radar_sim::SimConfig;

use crate::config::ConfigText;
use crate::to_py;

/// JSON text as Python objects.
fn json_to_py<'py>(py: Python<'py>, text: &str) -> PyResult<Bound<'py, PyAny>> {
    py.import("json")?.call_method1("loads", (text,))
}

/// Runs the whole pipeline over a dataset folder and writes the outputs of
/// ``radar-slam run`` into ``output`` (the same files, byte for byte but for the timings in
/// ``summary.json``). Returns ``summary.json`` as a dict plus ``result_lines`` (what the CLI
/// prints). Raises ``RadarSlamError`` on bad input, and after writing the outputs when the
/// run stopped early (too many unreadable scans), with the CLI's message. Ctrl-C stops the
/// run after the current scan, writes every output (``summary.json`` says ``interrupted``)
/// and raises ``KeyboardInterrupt``.
#[pyfunction]
#[pyo3(signature = (dataset, output, config = None, max_scans = None, quiet = true))]
pub(crate) fn run<'py>(
    py: Python<'py>,
    dataset: PathBuf,
    output: PathBuf,
    config: Option<&Bound<'py, PyAny>>,
    max_scans: Option<usize>,
    quiet: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let config = ConfigText::from_py(config)?.parse(RunConfig::from_toml)?;
    let stop = Arc::new(AtomicBool::new(false));
    let outcome = crate::interruptible(py, &stop, || {
        let mut source = FolderSource::open(&dataset, max_scans, config.output.decode_threads)?;
        Session::builder(&config, &output)
            .quiet(quiet)
            .max_scans(max_scans)
            .standard_sinks()
            .stop_flag(stop.clone())
            .build()?
            .run(&mut source)
    })?
    .map_err(to_py)?;
    if let Some(reason) = outcome.stop_reason {
        return Err(to_py(anyhow::anyhow!("{reason}")));
    }
    let mut summary = serde_json::to_value(&outcome.summary).map_err(to_py)?;
    summary["result_lines"] = serde_json::to_value(radar_session::output::summary::result_lines(
        &outcome.summary,
    ))
    .map_err(to_py)?;
    json_to_py(py, &summary.to_string())
}

/// Evaluates relative poses against a dataset's ground truth, as ``radar-slam eval --json``
/// (the Python wrapper takes poses in any accepted shape and makes these columns; without
/// columns, ``poses_name`` is the poses' CSV, read as the CLI reads it).
#[pyfunction]
#[pyo3(signature = (dataset, poses_name, step_frames = 4, lengths = None, source_timestamp = None, destination_timestamp = None, source_radar_timestamp = None, destination_radar_timestamp = None, x = None, y = None, yaw = None, covariance = None))]
#[allow(clippy::too_many_arguments)] // the keyword arguments of the Python function
pub(crate) fn evaluate<'py>(
    py: Python<'py>,
    dataset: PathBuf,
    poses_name: PathBuf,
    step_frames: usize,
    lengths: Option<Vec<f64>>,
    source_timestamp: Option<PyReadonlyArray1<'py, i64>>,
    destination_timestamp: Option<PyReadonlyArray1<'py, i64>>,
    source_radar_timestamp: Option<PyReadonlyArray1<'py, i64>>,
    destination_radar_timestamp: Option<PyReadonlyArray1<'py, i64>>,
    x: Option<PyReadonlyArray1<'py, f64>>,
    y: Option<PyReadonlyArray1<'py, f64>>,
    yaw: Option<PyReadonlyArray1<'py, f64>>,
    covariance: Option<PyReadonlyArray3<'py, f64>>,
) -> PyResult<Bound<'py, PyAny>> {
    let estimate = match (
        source_timestamp,
        destination_timestamp,
        source_radar_timestamp,
        destination_radar_timestamp,
        x,
        y,
        yaw,
    ) {
        (Some(a), Some(b), Some(c), Some(d), Some(x), Some(y), Some(yaw)) => Some(
            crate::poses::relatives_from_columns([a, b, c, d], [x, y, yaw], covariance)?,
        ),
        (None, None, None, None, None, None, None) => None,
        _ => {
            return Err(pyo3::exceptions::PyTypeError::new_err(
                "give every pose column or none (then poses_name is the CSV)",
            ))
        }
    };
    let options = EvalOptions {
        drift: DriftOptions {
            step_frames,
            lengths_m: lengths.unwrap_or_else(|| (1..=8).map(|k| 100.0 * k as f64).collect()),
        },
    };
    let inputs = [EvalInput {
        dataset,
        poses: poses_name,
        estimate,
    }];
    let text = py
        .detach(|| {
            let out = evaluate_estimates(&inputs, options)?;
            anyhow::Ok(serde_json::to_string(&out)?)
        })
        .map_err(to_py)?;
    json_to_py(py, &text)
}

/// Simulates a radar traversal into ``output``, as ``radar-slam simulate`` does with the
/// same arguments: ``route`` ``"loop"`` or a gt CSV, ``world_seed`` / ``reverse`` /
/// ``start_offset`` (metres) for the same world on another day, ``layout`` ``"oxford"``,
/// ``"boreas"`` or ``"mulran"``, ``config`` a simulator config dict or JSON path (as
/// ``--config``). Returns the simulator's summary (``--json``) as a dict.
#[pyfunction]
#[pyo3(signature = (output, seed = 1, duration = None, traffic = 4.0, route = "loop".to_string(), config = None, labels = false, world_seed = None, reverse = false, start_offset = 0.0, layout = "oxford"))]
#[allow(clippy::too_many_arguments)] // the keyword arguments of the Python function
pub(crate) fn simulate<'py>(
    py: Python<'py>,
    output: PathBuf,
    seed: u64,
    duration: Option<f64>,
    traffic: f64,
    route: String,
    config: Option<&Bound<'py, PyAny>>,
    labels: bool,
    world_seed: Option<u64>,
    reverse: bool,
    start_offset: f64,
    layout: &str,
) -> PyResult<Bound<'py, PyAny>> {
    let config = ConfigText::from_py(config)?
        .parse_json(|t| serde_json::from_str::<SimConfig>(t).map_err(anyhow::Error::from))?;
    let layout: radar_io::DatasetFormat = layout
        .parse()
        .map_err(|e: radar_io::IoError| to_py(anyhow::Error::from(e)))?;
    let request = SimulateRequest {
        config,
        route,
        seed,
        world_seed,
        reverse,
        start_offset_m: start_offset,
        traffic,
        duration_s: duration,
        labels,
        layout,
        ..SimulateRequest::new(output)
    };
    let text = py
        .detach(|| {
            let outcome = radar_session::simulate::simulate(&request, &|_| {}, &|_, _| {})?;
            anyhow::Ok(serde_json::to_string(&outcome.summary)?)
        })
        .map_err(to_py)?;
    json_to_py(py, &text)
}
