"""radar-slam from Python: radar odometry and SLAM for spinning FMCW radar (Navtech), numpy in
and out.

Frames follow the project's conventions: x forward, y right, yaw positive = right turn;
relative poses are ``T_{k-1,k}`` (the Oxford ground-truth convention); timestamps are UNIX
microseconds (int64). Heavy calls release the GIL. Errors raise :class:`RadarSlamError`
with the message ``radar-slam`` prints after ``error:``.

>>> import radar_slam as rs
>>> ds = rs.Dataset("data/tiny")
>>> odo = rs.Odometry()
>>> poses = [p for p in (odo.process(s) for s in ds) if p is not None]
>>> report = rs.evaluate(ds, poses)          # as `radar-slam eval --json`
>>> summary = rs.run("data/tiny", "out/tiny")  # as `radar-slam run`, same files
"""

from __future__ import annotations

import os
from typing import Any, Iterable, Mapping, Optional, Sequence, Union

import numpy as np

from . import _native
from ._native import (
    Dataset,
    Odometry,
    RadarSlamError,
    Scan,
    Slam,
    default_config,
    odometry_file,
    read_scan,
    run,
    simulate,
    to_cartesian,
)

__version__ = _native.__version__

__all__ = [
    "Dataset",
    "Odometry",
    "RadarSlamError",
    "Scan",
    "Slam",
    "default_config",
    "evaluate",
    "odometry_file",
    "poses_to_columns",
    "read_odometry_csv",
    "read_scan",
    "run",
    "simulate",
    "to_cartesian",
]

_STAMPS = (
    "source_timestamp",
    "destination_timestamp",
    "source_radar_timestamp",
    "destination_radar_timestamp",
)

PathLike = Union[str, "os.PathLike[str]"]


def read_odometry_csv(path: PathLike) -> dict:
    """Reads a ground-truth-format CSV (``odometry.csv``, ``poses.csv``,
    ``gt/radar_odometry.csv``) into columns: the four timestamps (int64) and ``x``, ``y``,
    ``yaw`` (float64). Floats read back exactly what radar-slam wrote."""
    import csv

    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    cols: dict = {k: np.array([int(r[k]) for r in rows], dtype=np.int64) for k in _STAMPS}
    for k in ("x", "y", "yaw"):
        cols[k] = np.array([float(r[k]) for r in rows], dtype=np.float64)
    return cols


def poses_to_columns(poses: Any) -> dict:
    """Relative poses ``T_{k-1,k}`` in any accepted shape as columns: a dict of columns (as
    ``Dataset.gt`` or ``Slam.finish()["odometry"]``), a list of pose dicts (as
    ``Odometry.process`` returns), or the path of a gt-format CSV."""
    if isinstance(poses, (str, os.PathLike)):
        return read_odometry_csv(poses)
    if isinstance(poses, Mapping):
        cols = {k: np.asarray(poses[k], dtype=np.int64) for k in _STAMPS}
        for k in ("x", "y", "yaw"):
            cols[k] = np.asarray(poses[k], dtype=np.float64)
        if poses.get("covariance") is not None:
            cols["covariance"] = np.asarray(poses["covariance"], dtype=np.float64)
        return cols
    rows = [p for p in poses if p is not None]
    cols = {k: np.array([p[k] for p in rows], dtype=np.int64) for k in _STAMPS}
    xyyaw = np.array([np.asarray(p["pose"], dtype=np.float64) for p in rows]).reshape(-1, 3)
    cols["x"], cols["y"], cols["yaw"] = (np.ascontiguousarray(xyyaw[:, i]) for i in range(3))
    nan = np.full((3, 3), np.nan)
    cov = [nan if p.get("covariance") is None else np.asarray(p["covariance"], dtype=np.float64) for p in rows]
    cols["covariance"] = np.array(cov).reshape(-1, 3, 3)
    return cols


def evaluate(
    dataset: Union["Dataset", PathLike],
    poses: Any,
    step_frames: int = 4,
    lengths: Optional[Sequence[float]] = None,
    name: Optional[str] = None,
) -> dict:
    """Evaluates relative poses against the dataset's ground truth: the report of
    ``radar-slam eval --json`` (``inputs``, ``options``, ``report`` with KITTI drift, ATE and
    per-frame errors) as a dict.

    ``dataset``: a :class:`Dataset`, a dataset folder or a gt CSV. ``poses``: see
    :func:`poses_to_columns`. ``lengths``: drift segment lengths, metres (default 100..800).
    ``name``: what the report calls the poses (default: their CSV path, or ``<poses>``).
    """
    path = dataset.path if isinstance(dataset, Dataset) else dataset
    lengths = None if lengths is None else [float(v) for v in lengths]
    if isinstance(poses, (str, os.PathLike)):
        # the CSV as the CLI reads it (covariance columns included)
        return _native.evaluate(path, os.fspath(poses), step_frames=step_frames, lengths=lengths)
    c = poses_to_columns(poses)
    columns = {k: np.ascontiguousarray(c[k]) for k in (*_STAMPS, "x", "y", "yaw")}
    if "covariance" in c:
        columns["covariance"] = np.ascontiguousarray(c["covariance"])
    return _native.evaluate(path, name or "<poses>", step_frames=step_frames, lengths=lengths, **columns)


def odometry(dataset: Union["Dataset", PathLike], config: Any = None, method: str = "dense") -> Iterable[dict]:
    """Runs :class:`Odometry` (``method`` ``"dense"`` or ``"keypoints"``) over every scan of
    ``dataset`` and yields each relative pose (:func:`odometry_file` writes the CLI's CSV)."""
    ds = dataset if isinstance(dataset, Dataset) else Dataset(dataset)
    odo = Odometry(config, method=method)
    for scan in ds:
        pose = odo.process(scan)
        if pose is not None:
            yield pose


__all__.append("odometry")
