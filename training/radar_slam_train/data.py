"""Oxford-layout radar datasets, read with radar-slam's conventions (DESIGN.md section 2).

- Polar PNG: one row per azimuth; bytes 0-7 int64 LE timestamp (us), 8-9 uint16 LE encoder
  (azimuth = c / 5600 * 2 pi), byte 10 valid (== 255), then the power bins (uint8).
- Bin k is centred at (k + 0.5) * range_resolution (default 0.0432 m, the SDK's).
- Cartesian pixel (row i, col j): x = (c - i) res (forward, up), y = (j - c) res (right).
- gt/radar_odometry.csv: (x, y, yaw) = T_{k-1,k}, the later scan's pose in the earlier one's
  frame, keyed by (destination_radar_timestamp = k-1, source_radar_timestamp = k).

Two Cartesian conversions:

- :func:`cartesian_sdk` reproduces the SDK's `radar_polar_to_cartesian` (exact bilinear, as
  OpenCV 5 and `radar-slam cart` compute it) to 1e-5.
- :class:`OdometryGrid` reproduces the image the dense odometry feeds its mask model
  (`radar-odom`'s matcher conversion without motion compensation): raw power / 255, bins
  nearer than `min_range_m` zeroed, range averaged over blocks of round(res / range_res)
  bins, bilinear between azimuths and pooled bins, only the disk of radius c filled.

Nothing here loads a whole traversal: scans are decoded on demand (:class:`ScanCache` keeps
a bounded number of converted images).
"""

from __future__ import annotations

import csv
import math
import os
import zlib
from collections import OrderedDict
from dataclasses import dataclass
from typing import Iterator, Sequence

import numpy as np

ENCODER_SIZE = 5600
SDK_RANGE_RESOLUTION = 0.0432
HEADER_BYTES = 11


class DataError(ValueError):
    """Bad input: the message names the file and what is wrong."""


@dataclass
class PolarScan:
    """One decoded polar scan."""

    timestamps: np.ndarray  # int64 [rows], UNIX us of each azimuth
    encoders: np.ndarray  # uint16 [rows]
    valid: np.ndarray  # bool [rows]
    power: np.ndarray  # uint8 [rows, bins]
    range_resolution: float = SDK_RANGE_RESOLUTION

    @property
    def azimuths(self) -> np.ndarray:
        """float32 radians, as the SDK returns them (computed in float64, then cast)."""
        return (self.encoders.astype(np.float64) / ENCODER_SIZE * 2 * np.pi).astype(np.float32)

    @property
    def first_timestamp(self) -> int:
        return int(self.timestamps[0])

    @property
    def mid_timestamp(self) -> int:
        return int(math.ceil((int(self.timestamps[0]) + int(self.timestamps[-1])) / 2))


def read_polar_png(path: str, range_resolution: float = SDK_RANGE_RESOLUTION) -> PolarScan:
    """Decodes an Oxford polar PNG (8-bit grey) and validates its layout."""
    from PIL import Image

    try:
        with Image.open(path) as im:
            if im.mode != "L":
                raise DataError(f"{path}: PNG mode {im.mode}, expected 8-bit grey (L)")
            raw = np.asarray(im, dtype=np.uint8)
    except (OSError, SyntaxError) as e:
        raise DataError(f"{path}: not a readable PNG ({e})") from e
    if raw.ndim != 2 or raw.shape[0] < 2 or raw.shape[1] <= HEADER_BYTES:
        raise DataError(f"{path}: image {raw.shape} too small for a radar scan (>= 2 rows, > 11 cols)")
    ts = np.ascontiguousarray(raw[:, 0:8]).view("<i8").reshape(-1).astype(np.int64)
    enc = np.ascontiguousarray(raw[:, 8:10]).view("<u2").reshape(-1).astype(np.uint16)
    if np.any(enc >= ENCODER_SIZE):
        raise DataError(f"{path}: encoder counter {int(enc.max())} >= {ENCODER_SIZE}")
    valid = raw[:, 10] == 255
    return PolarScan(ts, enc, valid, raw[:, HEADER_BYTES:].copy(), range_resolution)


def read_label_png(path: str) -> np.ndarray:
    """The simulator's per-bin labels (0 noise, 1 static, 2 moving), uint8 [rows, bins]."""
    from PIL import Image

    with Image.open(path) as im:
        return np.asarray(im, dtype=np.uint8).copy()


def _bilinear(img: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Exact bilinear sampling of img[v, u] (row v, column u), zero outside (OpenCV 5 remap
    with BORDER_CONSTANT 0)."""
    h, w = img.shape
    u0 = np.floor(u).astype(np.int64)
    v0 = np.floor(v).astype(np.int64)
    fu = (u - u0).astype(np.float64)
    fv = (v - v0).astype(np.float64)
    out = np.zeros(u.shape, np.float64)
    for dv, wv in ((0, 1 - fv), (1, fv)):
        for du, wu in ((0, 1 - fu), (1, fu)):
            r, c = v0 + dv, u0 + du
            ok = (r >= 0) & (r < h) & (c >= 0) & (c < w)
            vals = np.where(ok, img[np.clip(r, 0, h - 1), np.clip(c, 0, w - 1)], 0.0)
            out += wv * wu * vals
    return out


def cartesian_sdk(scan: PolarScan, resolution: float, width: int, crossover: bool = True) -> np.ndarray:
    """The SDK's `radar_polar_to_cartesian` (float32 grid, exact bilinear) -> float32 [w, w]."""
    az = scan.azimuths
    fft = scan.power.astype(np.float32) / np.float32(255.0)
    rr = np.float32(scan.range_resolution)
    res = float(resolution)
    m = (width // 2) * res if width % 2 == 1 else (width / 2 - 0.5) * res
    coords = np.linspace(-m, m, width, dtype=np.float32)
    Y, X = np.meshgrid(coords, -coords)
    rng = np.sqrt(Y * Y + X * X)
    ang = np.arctan2(Y, X)
    ang = ang + (ang < 0).astype(np.float32) * np.float32(2.0 * np.pi)
    u = (rng - rr / np.float32(2)) / rr
    v = (ang - az[0]) / (az[1] - az[0])
    u = np.where(u < 0, np.float32(0), u).astype(np.float32)
    if crossover:
        fft = np.concatenate([fft[-1:], fft, fft[:1]], axis=0)
        v = (v + np.float32(1)).astype(np.float32)
    return _bilinear(fft, u, v.astype(np.float32)).astype(np.float32)


class OdometryGrid:
    """The dense odometry's polar -> Cartesian map (radar-odom `PolarToCartesian`), built once
    per azimuth layout, applied to any per-bin quantity (power / 255 or a label indicator)."""

    def __init__(self, scan: PolarScan, resolution: float, width: int, min_range_m: float = 2.0):
        rows = scan.power.shape[0]
        bins = scan.power.shape[1]
        az0 = scan.encoders[0] / ENCODER_SIZE * 2 * np.pi
        az1 = scan.encoders[1] / ENCODER_SIZE * 2 * np.pi
        step = az1 - az0
        nominal = 2 * np.pi / rows
        if not (0.5 * nominal < step < 1.5 * nominal):
            raise DataError(f"azimuth step {step:.5f} rad between the first two rows is far from 2 pi / {rows}")
        rr = scan.range_resolution
        self.layout = (rows, bins, int(scan.encoders[0]), int(scan.encoders[1]), rr)
        self.width = width
        self.pool = max(int(round(resolution / rr)), 1)
        prr = self.pool * rr
        c = float(width // 2)
        max_range = c * resolution + 2.0 * prr
        self.pooled_bins = min(int(math.ceil(max_range / prr)) + 2, -(-bins // self.pool))
        self.used_bins = self.pooled_bins * self.pool
        self.near = min(int(math.ceil(min_range_m / rr)), self.used_bins)
        i, j = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(width, dtype=np.float64), indexing="ij")
        di, dj = i - c, j - c
        x = (c - i) * resolution
        y = (j - c) * resolution
        rng = np.sqrt(x * x + y * y)
        ang = np.arctan2(y, x)
        ang = np.where(ang < 0, ang + 2 * np.pi, ang)
        u = np.maximum((rng - prr / 2) / prr, 0.0)
        v = (ang - az0) / step
        b0 = np.floor(u)
        keep = (di * di + dj * dj <= c * c) & (b0 < self.pooled_bins)
        vf = np.floor(v)
        self.out = (i * width + j)[keep].astype(np.int64)
        self.r0 = np.mod(vf[keep].astype(np.int64), rows)
        self.r1 = np.mod(vf[keep].astype(np.int64) + 1, rows)
        self.wr = (v - vf)[keep].astype(np.float32)
        self.b0 = b0[keep].astype(np.int64)
        self.wb = (u - b0)[keep].astype(np.float32)

    def fits(self, scan: PolarScan) -> bool:
        return self.layout == (
            scan.power.shape[0],
            scan.power.shape[1],
            int(scan.encoders[0]),
            int(scan.encoders[1]),
            scan.range_resolution,
        )

    def convert(self, polar: np.ndarray) -> np.ndarray:
        """polar: float32 [rows, bins] (e.g. power / 255) -> float32 [w, w]."""
        rows = polar.shape[0]
        p = np.zeros((rows, self.used_bins), np.float32)
        n = min(self.used_bins, polar.shape[1])
        p[:, :n] = polar[:, :n]
        p[:, : self.near] = 0.0
        pooled = p.reshape(rows, self.pooled_bins, self.pool).sum(axis=2) * np.float32(1.0 / self.pool)
        pooled = np.concatenate([pooled, np.zeros((rows, 1), np.float32)], axis=1)

        def row(r):
            a = pooled[r, self.b0]
            b = pooled[r, self.b0 + 1]
            return a + (b - a) * self.wb

        a, b = row(self.r0), row(self.r1)
        out = np.zeros(self.width * self.width, np.float32)
        out[self.out] = a + (b - a) * self.wr
        return out.reshape(self.width, self.width)


@dataclass(frozen=True)
class Pair:
    """Two scans of one dataset and the gt pose T_{earlier,later} (x, y metres; yaw radians)."""

    dataset: int
    earlier: int  # scan index
    later: int
    pose: tuple  # (x, y, yaw)


def k_strongest(power: np.ndarray, k: int, peak_window_bins: int = 0) -> np.ndarray:
    """radar-odom's classical mask (`k_strongest = k`, no CFAR, `min_power = 0`): per azimuth
    the k strongest bins with power > 0, ties at the threshold keeping the nearer bins; with
    `peak_window_bins = w > 0`, of those only each return's peak (a kept bin stays when no
    kept bin within w bins before it is as strong and none within w bins after it is
    stronger, `keep_peaks` in radar-odom). uint8 [rows, bins] -> float32 `power / 255` of the
    kept bins, 0 elsewhere."""
    p = np.asarray(power)
    out = np.zeros(p.shape, np.float32)
    if k <= 0:
        return p.astype(np.float32) / np.float32(255.0)
    # a stable sort of -power puts equal powers in range order: the first k are the kept ones
    order = np.argsort(-p.astype(np.int16), axis=1, kind="stable")[:, :k]
    vals = np.take_along_axis(p, order, axis=1)
    rows = np.repeat(np.arange(p.shape[0])[:, None], order.shape[1], axis=1)
    keep = vals > 0
    out[rows[keep], order[keep]] = vals[keep].astype(np.float32) / np.float32(255.0)
    if peak_window_bins > 0:
        for r in range(p.shape[0]):
            bins = np.flatnonzero(out[r])
            v = p[r, bins]
            for i, (b, x) in enumerate(zip(bins, v)):
                lo = np.searchsorted(bins, b - peak_window_bins)
                hi = np.searchsorted(bins, b + peak_window_bins, side="right")
                if (v[lo:i] >= x).any() or (v[i + 1 : hi] > x).any():
                    out[r, b] = 0.0
    return out


def compose(a: Sequence[float], b: Sequence[float]) -> tuple:
    """SE(2) a * b for (x, y, yaw) poses."""
    ca, sa = math.cos(a[2]), math.sin(a[2])
    return (a[0] + ca * b[0] - sa * b[1], a[1] + sa * b[0] + ca * b[1], math.atan2(math.sin(a[2] + b[2]), math.cos(a[2] + b[2])))


class Dataset:
    """An Oxford-layout folder: radar/<ts>.png, radar.timestamps (or the PNG names), gt/.

    Only the scan list and the gt table are held in memory; scans are read on demand."""

    def __init__(self, root: str, range_resolution: float = SDK_RANGE_RESOLUTION):
        self.root = root
        self.range_resolution = range_resolution
        radar = os.path.join(root, "radar")
        if not os.path.isdir(radar):
            raise DataError(f"{root}: no radar/ folder (not an Oxford-layout dataset)")
        ts_file = os.path.join(root, "radar.timestamps")
        if os.path.isfile(ts_file):
            with open(ts_file) as f:
                stamps = [int(line.split()[0]) for line in f if line.strip()]
        else:
            stamps = sorted(int(n[:-4]) for n in os.listdir(radar) if n.endswith(".png"))
        self.timestamps = [t for t in stamps if os.path.isfile(os.path.join(radar, f"{t}.png"))]
        if len(self.timestamps) < 2:
            raise DataError(f"{root}: fewer than 2 scans in radar/")
        self.gt = {}
        gt_file = os.path.join(root, "gt", "radar_odometry.csv")
        if os.path.isfile(gt_file):
            with open(gt_file) as f:
                for rec in csv.DictReader(f):
                    key = (int(rec["destination_radar_timestamp"]), int(rec["source_radar_timestamp"]))
                    self.gt[key] = (float(rec["x"]), float(rec["y"]), float(rec["yaw"]))
        self.has_labels = os.path.isdir(os.path.join(root, "labels"))

    def __len__(self) -> int:
        return len(self.timestamps)

    def scan_path(self, k: int) -> str:
        return os.path.join(self.root, "radar", f"{self.timestamps[k]}.png")

    def label_path(self, k: int) -> str:
        return os.path.join(self.root, "labels", f"{self.timestamps[k]}.png")

    def read(self, k: int) -> PolarScan:
        return read_polar_png(self.scan_path(k), self.range_resolution)

    def step_pose(self, k: int):
        """gt T_{k-1,k}, or None."""
        return self.gt.get((self.timestamps[k - 1], self.timestamps[k]))

    def pairs(self, max_gap: int = 1, index: int = 0) -> list[Pair]:
        """Pairs (k - s, k) for s = 1..max_gap with gt chained through every step between
        (consecutive, and keyframe-spaced as the dense odometry matches them: a keyframe is
        up to 8 scans back)."""
        out = []
        steps = [self.step_pose(k) if k > 0 else None for k in range(len(self))]
        for k in range(1, len(self)):
            pose = (0.0, 0.0, 0.0)
            for s in range(1, max_gap + 1):
                e = k - s
                if e < 0 or steps[e + 1] is None:
                    break
                pose = compose(steps[e + 1], pose)
                out.append(Pair(index, e, k, pose))
        return out


class ScanCache:
    """Bounded LRU of converted Cartesian images (and label targets), keyed by (dataset, k)."""

    def __init__(
        self,
        datasets: Sequence[Dataset],
        resolution: float,
        width: int,
        capacity: int = 64,
        min_range_m: float = 2.0,
        disk_dir: str | None = None,
        k_strongest: int = 0,
        peak_window_bins: int = 0,
    ):
        """`disk_dir`: optionally also keep every converted image as a float16 .npy there
        (decoding a 3768-bin PNG costs ~60 ms, reading the .npy well under 1 ms); memory
        stays bounded by `capacity` either way. `k_strongest` > 0: :meth:`batch` also gives
        each scan's classical mask image (:func:`k_strongest` over the bins the grid reaches,
        as radar-odom masks before converting), the image a `gates = classical` model's
        mask multiplies."""
        self.datasets = list(datasets)
        self.disk_dir = disk_dir
        self.resolution = resolution
        self.width = width
        self.capacity = capacity
        self.min_range_m = min_range_m
        self.k_strongest = k_strongest
        self.peak_window_bins = peak_window_bins
        self._grid: OdometryGrid | None = None
        self._cache: OrderedDict = OrderedDict()

    def _grid_for(self, scan: PolarScan) -> OdometryGrid:
        if self._grid is None or not self._grid.fits(scan):
            self._grid = OdometryGrid(scan, self.resolution, self.width, self.min_range_m)
        return self._grid

    def image(self, d: int, k: int, labels: bool = False, classical: bool = False) -> np.ndarray:
        """The scan's power image (`labels`: its static label fractions; `classical`: the
        k-strongest mask's image)."""
        key = (d, k, labels, classical)
        if key in self._cache:
            self._cache.move_to_end(key)
            return self._cache[key]
        ds = self.datasets[d]
        disk = None
        if self.disk_dir:
            tag = f"{os.path.basename(os.path.normpath(ds.root))}-{zlib.crc32(os.path.abspath(ds.root).encode()):08x}"
            what = "_labels" if labels else (f"_k{self.k_strongest}w{self.peak_window_bins}" if classical else "")
            name = f"{ds.timestamps[k]}{what}_{self.resolution}_{self.width}_{self.min_range_m}.npy"
            disk = os.path.join(self.disk_dir, tag, name)
            if os.path.isfile(disk):
                img = np.load(disk).astype(np.float32)
                self._remember(key, img)
                return img
        scan = ds.read(k)
        grid = self._grid_for(scan)
        if labels:
            if not ds.has_labels:
                raise DataError(f"{ds.root}: no labels/ folder (simulate with --labels)")
            lab = read_label_png(ds.label_path(k))
            if lab.shape != scan.power.shape:
                raise DataError(f"{ds.label_path(k)}: labels {lab.shape} do not match the scan {scan.power.shape}")
            img = grid.convert((lab == 1).astype(np.float32))
        elif classical:
            img = grid.convert(k_strongest(scan.power[:, : grid.used_bins], self.k_strongest, self.peak_window_bins))
        else:
            img = grid.convert(scan.power.astype(np.float32) / np.float32(255.0))
        if disk:
            os.makedirs(os.path.dirname(disk), exist_ok=True)
            img = img.astype(np.float16).astype(np.float32)  # the same values from disk or not
            tmp = f"{disk}.{os.getpid()}.tmp.npy"  # runs sharing a cache must not share a temporary
            np.save(tmp, img.astype(np.float16))
            os.replace(tmp, disk)
        self._remember(key, img)
        return img

    def _remember(self, key, img):
        self._cache[key] = img
        if len(self._cache) > self.capacity:
            self._cache.popitem(last=False)

    def batch(self, pairs: Sequence[Pair], labels: bool = False):
        """(earlier [B,W,W], later [B,W,W], poses [B,3]) float32; with labels, the static
        label fractions of both instead of nothing."""
        e = np.stack([self.image(p.dataset, p.earlier) for p in pairs])
        l_ = np.stack([self.image(p.dataset, p.later) for p in pairs])
        if self.k_strongest > 0:  # [B, 2, W, W]: (power, classical mask image)
            e = np.stack([e, np.stack([self.image(p.dataset, p.earlier, classical=True) for p in pairs])], axis=1)
            l_ = np.stack([l_, np.stack([self.image(p.dataset, p.later, classical=True) for p in pairs])], axis=1)
        poses = np.array([p.pose for p in pairs], np.float32)
        if labels:
            le = np.stack([self.image(p.dataset, p.earlier, True) for p in pairs])
            ll = np.stack([self.image(p.dataset, p.later, True) for p in pairs])
            return e, l_, poses, le, ll
        return e, l_, poses


class PolarCache:
    """Bounded LRU of decoded polar scans (power truncated to the bins a Cartesian grid of
    `width` px at `resolution` m/px can reach), and their SDK Cartesian images
    (:func:`cartesian_sdk`, what radar-io's `CartesianGrid` and so the Rust keypoint front end
    feeds a keypoint model), optionally rotated about the sensor by a whole number of
    azimuth rows (exact: the rows' power is rolled, the encoders kept, so content at azimuth
    a appears at a + rows * step)."""

    def __init__(self, datasets: Sequence[Dataset], resolution: float, width: int, capacity: int = 256):
        self.datasets = list(datasets)
        self.resolution = resolution
        self.width = width
        self.capacity = capacity
        self._cache: OrderedDict = OrderedDict()

    def scan(self, d: int, k: int) -> PolarScan:
        key = (d, k)
        if key in self._cache:
            self._cache.move_to_end(key)
            return self._cache[key]
        s = self.datasets[d].read(k)
        reach = math.sqrt(2.0) * (self.width / 2 + 1) * self.resolution
        bins = min(s.power.shape[1], int(math.ceil(reach / s.range_resolution)) + 3)
        s = PolarScan(s.timestamps, s.encoders, s.valid, np.ascontiguousarray(s.power[:, :bins]), s.range_resolution)
        self._cache[key] = s
        if len(self._cache) > self.capacity:
            self._cache.popitem(last=False)
        return s

    def row_step(self, d: int, k: int) -> float:
        """Azimuth step between rows (radians), from the first two encoders."""
        s = self.scan(d, k)
        return float((int(s.encoders[1]) - int(s.encoders[0])) / ENCODER_SIZE * 2 * np.pi)

    def image(self, d: int, k: int, roll: int = 0) -> np.ndarray:
        """float32 [w, w]: the SDK Cartesian image, rotated by `roll` azimuth rows."""
        s = self.scan(d, k)
        if roll:
            s = PolarScan(s.timestamps, s.encoders, s.valid, np.roll(s.power, roll, axis=0), s.range_resolution)
        return cartesian_sdk(s, self.resolution, self.width)


def iterate_pairs(pairs: Sequence[Pair], seed: int, start_step: int, batch: int) -> Iterator[tuple[int, list[Pair]]]:
    """Batches of pairs, a deterministic function of (seed, step): resuming at `start_step`
    gives exactly the batches an uninterrupted run would have drawn."""
    step = start_step
    while True:
        rng = np.random.default_rng([seed, step])
        idx = rng.choice(len(pairs), size=batch, replace=len(pairs) < batch)
        yield step, [pairs[i] for i in idx]
        step += 1
