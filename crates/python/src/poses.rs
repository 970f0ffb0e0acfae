//! Relative poses `T_{k-1,k}` between Python and Rust: one pose as a dict, many as a dict of
//! numpy columns (the gt CSV's columns: timestamps int64 UNIX us, x / y metres, yaw radians,
//! our frame: x forward, y right, yaw positive = right turn).

use numpy::{IntoPyArray, PyReadonlyArray1, PyReadonlyArray3};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use radar_io::{pose_from_xyyaw, pose_to_xyyaw, RelativePose};
use radar_odom::FrameHealth;

/// The timestamp columns, in the gt CSV's order.
const TIMESTAMPS: [&str; 4] = [
    "source_timestamp",
    "destination_timestamp",
    "source_radar_timestamp",
    "destination_radar_timestamp",
];

fn timestamps(r: &RelativePose) -> [i64; 4] {
    [
        r.source_timestamp,
        r.destination_timestamp,
        r.source_radar_timestamp,
        r.destination_radar_timestamp,
    ]
}

/// One pose: the four timestamps, `pose` (array [x, y, yaw]), `covariance` (3x3 array or
/// None) and `quality` ({"verdict", "reason"} or None).
pub(crate) fn relative_to_dict<'py>(
    py: Python<'py>,
    r: &RelativePose,
    health: Option<FrameHealth>,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (k, v) in TIMESTAMPS.iter().zip(timestamps(r)) {
        d.set_item(k, v)?;
    }
    d.set_item("pose", pose_to_xyyaw(&r.pose).to_vec().into_pyarray(py))?;
    match &r.covariance {
        Some(c) => {
            let a = ndarray::Array2::from_shape_fn((3, 3), |(i, j)| c[(i, j)]);
            d.set_item("covariance", a.into_pyarray(py))?;
        }
        None => d.set_item("covariance", py.None())?,
    }
    match health {
        Some(h) => {
            let q = PyDict::new(py);
            q.set_item("verdict", h.verdict.as_str())?;
            q.set_item("reason", h.reason.as_str())?;
            d.set_item("quality", q)?;
        }
        None => d.set_item("quality", py.None())?,
    }
    Ok(d)
}

/// Many poses as columns: the four timestamps (int64), `x`, `y`, `yaw` (float64) and
/// `covariance` (N x 3 x 3, NaN where a pose has none).
pub(crate) fn relatives_to_columns<'py>(
    py: Python<'py>,
    poses: &[RelativePose],
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (i, k) in TIMESTAMPS.iter().enumerate() {
        let col: Vec<i64> = poses.iter().map(|r| timestamps(r)[i]).collect();
        d.set_item(k, col.into_pyarray(py))?;
    }
    for (i, k) in ["x", "y", "yaw"].iter().enumerate() {
        let col: Vec<f64> = poses.iter().map(|r| pose_to_xyyaw(&r.pose)[i]).collect();
        d.set_item(k, col.into_pyarray(py))?;
    }
    let cov = ndarray::Array3::from_shape_fn((poses.len(), 3, 3), |(k, i, j)| {
        poses[k].covariance.map_or(f64::NAN, |c| c[(i, j)])
    });
    d.set_item("covariance", cov.into_pyarray(py))?;
    Ok(d)
}

/// Relative poses from columns (the Python layer makes them from any accepted shape).
pub(crate) fn relatives_from_columns(
    stamps: [PyReadonlyArray1<'_, i64>; 4],
    xyyaw: [PyReadonlyArray1<'_, f64>; 3],
    covariance: Option<PyReadonlyArray3<'_, f64>>,
) -> PyResult<Vec<RelativePose>> {
    let s: Vec<&[i64]> = stamps
        .iter()
        .map(|a| a.as_slice())
        .collect::<Result<_, _>>()?;
    let p: Vec<&[f64]> = xyyaw
        .iter()
        .map(|a| a.as_slice())
        .collect::<Result<_, _>>()?;
    let n = s[0].len();
    let cov = covariance.as_ref().map(|c| c.as_array());
    if s.iter().any(|c| c.len() != n)
        || p.iter().any(|c| c.len() != n)
        || cov.as_ref().is_some_and(|c| c.shape() != [n, 3, 3])
    {
        return Err(crate::to_py(anyhow::anyhow!(
            "poses: every column must have the same length (covariance N x 3 x 3)"
        )));
    }
    Ok((0..n)
        .map(|i| RelativePose {
            source_timestamp: s[0][i],
            destination_timestamp: s[1][i],
            source_radar_timestamp: s[2][i],
            destination_radar_timestamp: s[3][i],
            pose: pose_from_xyyaw(p[0][i], p[1][i], p[2][i]),
            covariance: cov.as_ref().and_then(|c| {
                let m = nalgebra::Matrix3::from_fn(|r, k| c[[i, r, k]]);
                m.iter().all(|v| v.is_finite()).then_some(m)
            }),
        })
        .collect())
}
