//! `Dataset`: a dataset folder (Oxford, Boreas or MulRan layout, detected), indexable and
//! iterable, with its ground truth.

use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

use numpy::{IntoPyArray, PyArray1};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::scan::Scan;
use crate::to_py;

/// A dataset folder: ``len(ds)`` scans, ``ds[i]`` decodes scan ``i`` (a ``Scan``), iterating
/// decodes them in order. ``gt`` is the ground truth ``T_{k-1,k}`` as columns (the timestamps,
/// ``x``, ``y``, ``yaw``), or None. Opening checks the folder as ``radar-slam info`` does.
#[pyclass(frozen, module = "radar_slam")]
pub struct Dataset {
    pub(crate) inner: Arc<radar_io::Dataset>,
    pub(crate) path: PathBuf,
}

#[pymethods]
impl Dataset {
    #[new]
    fn new(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        let inner = py
            .detach(|| radar_io::Dataset::open(&path))
            .map_err(to_py)?;
        Ok(Dataset {
            inner: Arc::new(inner),
            path,
        })
    }

    fn __len__(&self) -> usize {
        self.inner.len()
    }

    fn __getitem__(&self, py: Python<'_>, index: isize) -> PyResult<Scan> {
        let n = self.inner.len() as isize;
        let i = if index < 0 { index + n } else { index };
        if i < 0 || i >= n {
            return Err(pyo3::exceptions::PyIndexError::new_err(format!(
                "scan index {index} out of range: the dataset has {n} scans"
            )));
        }
        let inner = &self.inner;
        let scan = py.detach(|| inner.read_scan(i as usize)).map_err(to_py)?;
        Ok(Scan { inner: scan })
    }

    fn __iter__(&self) -> DatasetIter {
        DatasetIter {
            dataset: self.inner.clone(),
            next: AtomicUsize::new(0),
        }
    }

    /// The folder.
    #[getter]
    fn path(&self) -> PathBuf {
        self.path.clone()
    }

    /// The layout found: "oxford", "boreas" or "mulran".
    #[getter]
    fn format(&self) -> &'static str {
        self.inner.format().name()
    }

    /// Metres per range bin of this dataset's radar.
    #[getter]
    fn range_resolution(&self) -> f64 {
        self.inner.range_resolution()
    }

    /// Radar timestamp (first row, the PNG's name) of every scan, UNIX us (int64).
    #[getter]
    fn timestamps<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i64>> {
        let t: Vec<i64> = self
            .inner
            .scans()
            .iter()
            .map(|s| s.radar_timestamp)
            .collect();
        t.into_pyarray(py)
    }

    /// Problems found when opening (missing files, gaps...), one line each.
    #[getter]
    fn problems(&self) -> Vec<String> {
        self.inner
            .problems()
            .iter()
            .map(|p| p.to_string())
            .collect()
    }

    /// Ground truth `T_{k-1,k}` as columns, or None.
    #[getter]
    fn gt<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        self.inner
            .ground_truth()
            .map(|g| crate::poses::relatives_to_columns(py, g))
            .transpose()
    }

    fn __repr__(&self) -> String {
        format!(
            "Dataset({:?}, format={}, scans={})",
            self.path.display().to_string(),
            self.inner.format().name(),
            self.inner.len()
        )
    }
}

/// Iterates a `Dataset`'s scans in order (a scan that cannot be decoded raises
/// `RadarSlamError` naming the file).
#[pyclass(frozen, module = "radar_slam")]
pub struct DatasetIter {
    dataset: Arc<radar_io::Dataset>,
    next: AtomicUsize,
}

#[pymethods]
impl DatasetIter {
    fn __iter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __next__(&self, py: Python<'_>) -> PyResult<Option<Scan>> {
        let i = self.next.fetch_add(1, Ordering::SeqCst);
        if i >= self.dataset.len() {
            return Ok(None);
        }
        let dataset = &self.dataset;
        let scan = py.detach(|| dataset.read_scan(i)).map_err(to_py)?;
        Ok(Some(Scan { inner: scan }))
    }
}
