//! `Scan`, `read_scan` and `to_cartesian`: one polar scan and its SDK Cartesian image.

use std::path::PathBuf;

use numpy::{IntoPyArray, PyArray1, PyArray2};
use pyo3::prelude::*;
use radar_io::cartesian::{CartesianConfig, CartesianGrid};
use radar_io::PolarScan;

use crate::to_py;

/// One polar radar scan (Navtech, Oxford layout): a row per azimuth, a column per range bin.
///
/// Arrays are copies (numpy): ``timestamps`` (int64, UNIX us per row), ``azimuths``
/// (float64 rad, clockwise from forward, as the SDK computes them before its float32 cast),
/// ``valid`` (bool per row, SDK ``valid``), ``encoders`` (uint16), ``power`` (uint8,
/// rows x bins, as recorded; the SDK's ``fft_data`` is ``power / 255``).
#[pyclass(frozen, module = "radar_slam")]
pub struct Scan {
    pub(crate) inner: PolarScan,
}

#[pymethods]
impl Scan {
    /// Per-row timestamps, UNIX microseconds (int64).
    #[getter]
    fn timestamps<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i64>> {
        self.inner.timestamps.clone().into_pyarray(py)
    }

    /// Per-row azimuths, radians in [0, 2 pi) (float64).
    #[getter]
    fn azimuths<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.inner.azimuths().into_pyarray(py)
    }

    /// Per-row validity: a real reading (valid byte 255), not an interpolated row.
    #[getter]
    fn valid<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        let v: Vec<bool> = (0..self.inner.rows())
            .map(|i| self.inner.is_valid(i))
            .collect();
        v.into_pyarray(py)
    }

    /// Per-row encoder counters, 0..5600 (uint16).
    #[getter]
    fn encoders<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<u16>> {
        self.inner.encoders.clone().into_pyarray(py)
    }

    /// Power returns, rows x bins (uint8).
    #[getter]
    fn power<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<u8>>> {
        let a = ndarray::Array2::from_shape_vec(
            (self.inner.rows(), self.inner.bins),
            self.inner.power.clone(),
        )
        .map_err(to_py)?;
        Ok(a.into_pyarray(py))
    }

    /// Metres per range bin (bin k is centred at (k + 0.5) * range_resolution).
    #[getter]
    fn range_resolution(&self) -> f64 {
        self.inner.range_resolution
    }

    /// The first row's timestamp (the PNG's name), UNIX us.
    #[getter]
    fn radar_timestamp(&self) -> i64 {
        self.inner.first_timestamp()
    }

    /// Number of azimuth rows.
    #[getter]
    fn rows(&self) -> usize {
        self.inner.rows()
    }

    /// Range bins per row.
    #[getter]
    fn bins(&self) -> usize {
        self.inner.bins
    }

    fn __repr__(&self) -> String {
        format!(
            "Scan(radar_timestamp={}, rows={}, bins={}, range_resolution={})",
            self.inner.first_timestamp(),
            self.inner.rows(),
            self.inner.bins,
            self.inner.range_resolution
        )
    }
}

/// Reads one polar scan PNG in the Oxford layout (as `radar-slam cart` does).
#[pyfunction]
pub(crate) fn read_scan(py: Python<'_>, path: PathBuf) -> PyResult<Scan> {
    let inner = py.detach(|| PolarScan::read_png(&path)).map_err(to_py)?;
    Ok(Scan { inner })
}

/// The SDK's Cartesian image of `scan` (``radar_polar_to_cartesian``): float32, width x width,
/// forward up, right to the right, radar on the centre pixel, values power / 255.
#[pyfunction]
#[pyo3(signature = (scan, resolution = 0.25, width = 501, interpolate_crossover = true))]
pub(crate) fn to_cartesian<'py>(
    py: Python<'py>,
    scan: PyRef<'py, Scan>,
    resolution: f64,
    width: usize,
    interpolate_crossover: bool,
) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let polar = &scan.inner;
    let config = CartesianConfig {
        resolution_m: resolution,
        width_px: width,
        interpolate_crossover,
        slant_height_m: 0.0,
    };
    let image = py
        .detach(|| {
            let grid = CartesianGrid::for_scan(config, polar).map_err(|e| {
                anyhow::Error::new(e).context(format!(
                    "cannot make a Cartesian grid for the scan at {}",
                    polar.first_timestamp()
                ))
            })?;
            anyhow::Ok(grid.convert(polar))
        })
        .map_err(to_py)?;
    Ok(image.into_pyarray(py))
}
