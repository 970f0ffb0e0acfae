//! `radar_slam._native`: the Rust side of the `radar_slam` Python package (pyo3).
//!
//! Every heavy call (decoding, conversion, odometry, SLAM, a whole run, evaluation,
//! simulation) releases the GIL. Errors raise `radar_slam.RadarSlamError` with the message
//! `radar-slam` prints after `error:`. The Python layer (`python/radar_slam/__init__.py`)
//! adds the conveniences (configs as dicts or TOML paths, poses in several shapes) and the
//! type stubs are `python/radar_slam/_native.pyi`.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use pyo3::prelude::*;

mod config;
mod dataset;
mod odometry;
mod poses;
mod runs;
mod scan;
mod slam;

pyo3::create_exception!(
    _native,
    RadarSlamError,
    pyo3::exceptions::PyException,
    "Bad input or a failed run; the message is the one `radar-slam` prints after `error:`."
);

/// An error for Python, with anyhow's whole chain (`{:#}`), as the CLI prints it.
pub(crate) fn to_py(e: impl Into<anyhow::Error>) -> PyErr {
    RadarSlamError::new_err(format!("{:#}", e.into()))
}

/// Runs `work` on a worker thread with the GIL released and checks for Python signals
/// (Ctrl-C) every 50 ms meanwhile. On a signal it raises `stop` (which `work` must watch),
/// waits for `work` to finish what it has (outputs written) and returns the signal's
/// exception (`KeyboardInterrupt`).
pub(crate) fn interruptible<T: Send>(
    py: Python<'_>,
    stop: &AtomicBool,
    work: impl FnOnce() -> T + Send,
) -> PyResult<T> {
    std::thread::scope(|scope| {
        let handle = scope.spawn(work);
        let mut interrupted = None;
        loop {
            let finished = py.detach(|| {
                let until = Instant::now() + Duration::from_millis(50);
                while !handle.is_finished() && Instant::now() < until {
                    std::thread::sleep(Duration::from_millis(2));
                }
                handle.is_finished()
            });
            if finished {
                break;
            }
            if interrupted.is_none() {
                if let Err(e) = py.check_signals() {
                    stop.store(true, Ordering::SeqCst);
                    interrupted = Some(e);
                }
            }
        }
        let out = handle
            .join()
            .map_err(|_| to_py(anyhow::anyhow!("the radar-slam worker thread panicked")))?;
        match interrupted {
            Some(e) => Err(e),
            None => Ok(out),
        }
    })
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("RadarSlamError", m.py().get_type::<RadarSlamError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<scan::Scan>()?;
    m.add_class::<dataset::Dataset>()?;
    m.add_class::<dataset::DatasetIter>()?;
    m.add_class::<odometry::Odometry>()?;
    m.add_class::<slam::Slam>()?;
    m.add_function(wrap_pyfunction!(scan::read_scan, m)?)?;
    m.add_function(wrap_pyfunction!(scan::to_cartesian, m)?)?;
    m.add_function(wrap_pyfunction!(odometry::odometry_file, m)?)?;
    m.add_function(wrap_pyfunction!(runs::run, m)?)?;
    m.add_function(wrap_pyfunction!(runs::evaluate, m)?)?;
    m.add_function(wrap_pyfunction!(runs::simulate, m)?)?;
    m.add_function(wrap_pyfunction!(config::default_config, m)?)?;
    Ok(())
}
