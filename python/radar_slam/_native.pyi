"""Type stubs of radar_slam._native (the pyo3 module); see the package docstring."""

import os
from typing import Any, Iterator, Mapping, Optional, Sequence, Union

import numpy as np
import numpy.typing as npt

PathLike = Union[str, os.PathLike[str]]
Config = Union[None, PathLike, Mapping[str, Any]]

__version__: str

class RadarSlamError(Exception):
    """Bad input or a failed run; the message is the one `radar-slam` prints after `error:`."""

class Scan:
    """One polar scan: a row per azimuth, a column per range bin (copies as numpy arrays)."""

    @property
    def timestamps(self) -> npt.NDArray[np.int64]:
        """Per-row timestamps, UNIX microseconds."""
    @property
    def azimuths(self) -> npt.NDArray[np.float64]:
        """Per-row azimuths, radians in [0, 2 pi), clockwise from forward."""
    @property
    def valid(self) -> npt.NDArray[np.bool_]:
        """Per-row validity (valid byte 255)."""
    @property
    def encoders(self) -> npt.NDArray[np.uint16]:
        """Per-row encoder counters, 0..5600."""
    @property
    def power(self) -> npt.NDArray[np.uint8]:
        """Power, rows x bins, as recorded (SDK fft_data = power / 255)."""
    @property
    def range_resolution(self) -> float:
        """Metres per range bin."""
    @property
    def radar_timestamp(self) -> int:
        """First row's timestamp (the PNG's name), UNIX us."""
    @property
    def rows(self) -> int: ...
    @property
    def bins(self) -> int: ...

class Dataset:
    """A dataset folder (Oxford, Boreas or MulRan layout, detected)."""

    def __init__(self, path: PathLike) -> None: ...
    def __len__(self) -> int: ...
    def __getitem__(self, index: int) -> Scan: ...
    def __iter__(self) -> Iterator[Scan]: ...
    @property
    def path(self) -> str: ...
    @property
    def format(self) -> str:
        """"oxford", "boreas" or "mulran"."""
    @property
    def range_resolution(self) -> float: ...
    @property
    def timestamps(self) -> npt.NDArray[np.int64]:
        """Radar timestamp of every scan, UNIX us."""
    @property
    def problems(self) -> list[str]: ...
    @property
    def gt(self) -> Optional[dict[str, np.ndarray]]:
        """Ground truth T_{k-1,k} as columns (four timestamps, x, y, yaw), or None."""

class DatasetIter(Iterator[Scan]):
    def __next__(self) -> Scan: ...

class Odometry:
    """Radar odometry (radar-slam odometry): method "dense" (default) or "keypoints"; config
    None, a dict or the method's TOML path."""

    def __init__(self, config: Config = None, method: str = "dense") -> None: ...
    def process(self, scan: Scan) -> Optional[dict[str, Any]]:
        """None for the first scan, then T_{k-1,k}: timestamps, pose [x, y, yaw],
        covariance (3x3), quality {verdict, reason}."""

class Slam:
    """The SLAM pipeline of radar-slam run, scan by scan."""

    def __init__(self, config: Config = None) -> None: ...
    def process(self, scan: Scan) -> dict[str, Any]: ...
    def finish(self) -> dict[str, Any]: ...

def read_scan(path: PathLike) -> Scan:
    """Reads one polar scan PNG (Oxford layout)."""

def to_cartesian(
    scan: Scan, resolution: float = 0.25, width: int = 501, interpolate_crossover: bool = True
) -> npt.NDArray[np.float32]:
    """The SDK's Cartesian image (width x width, forward up, right to the right)."""

def odometry_file(
    dataset: PathLike,
    output: PathLike,
    config: Config = None,
    method: str = "dense",
    quiet: bool = True,
) -> dict[str, Any]:
    """radar-slam odometry: writes its CSV to `output` (byte for byte), returns scans, poses,
    unreadable, failed, wall_s, scans_per_s, health and result_lines."""

def run(
    dataset: PathLike,
    output: PathLike,
    config: Config = None,
    max_scans: Optional[int] = None,
    quiet: bool = True,
) -> dict[str, Any]:
    """radar-slam run: writes its outputs into `output`, returns summary.json as a dict."""

def evaluate(
    dataset: PathLike,
    poses_name: PathLike,
    step_frames: int = 4,
    lengths: Optional[Sequence[float]] = None,
    source_timestamp: Optional[npt.NDArray[np.int64]] = None,
    destination_timestamp: Optional[npt.NDArray[np.int64]] = None,
    source_radar_timestamp: Optional[npt.NDArray[np.int64]] = None,
    destination_radar_timestamp: Optional[npt.NDArray[np.int64]] = None,
    x: Optional[npt.NDArray[np.float64]] = None,
    y: Optional[npt.NDArray[np.float64]] = None,
    yaw: Optional[npt.NDArray[np.float64]] = None,
    covariance: Optional[npt.NDArray[np.float64]] = None,
) -> dict[str, Any]:
    """radar-slam eval --json of one estimate: the columns, or (without them) the CSV
    `poses_name`."""

def simulate(
    output: PathLike,
    seed: int = 1,
    duration: Optional[float] = None,
    traffic: float = 4.0,
    route: str = "loop",
    config: Config = None,
    labels: bool = False,
    world_seed: Optional[int] = None,
    reverse: bool = False,
    start_offset: float = 0.0,
    layout: str = "oxford",
) -> dict[str, Any]:
    """radar-slam simulate (layout "oxford", "boreas" or "mulran"; world_seed / reverse /
    start_offset for the same world on another day); returns the simulator's summary."""

def default_config() -> str:
    """The documented default run configuration (TOML)."""
