"""The data reader against the SDK's golden outputs and `radar-slam cart` on real scans."""

import csv
import math
import os
import subprocess

import numpy as np
import pytest

from radar_slam_train.data import (
    DataError,
    Dataset,
    OdometryGrid,
    ScanCache,
    cartesian_sdk,
    compose,
    k_strongest,
    read_polar_png,
)

SCAN = "1547131046353776"


def test_polar_header_matches_the_sdk_rows(tiny):
    scan = read_polar_png(os.path.join(tiny, "radar", f"{SCAN}.png"))
    with open(os.path.join(tiny, "golden", "rows", f"{SCAN}.csv")) as f:
        rows = list(csv.DictReader(f))
    assert scan.power.shape == (len(rows), 3768)
    assert [int(r["timestamp_us"]) for r in rows] == scan.timestamps.tolist()
    assert [int(r["encoder_counter"]) for r in rows] == scan.encoders.tolist()
    assert [r["valid"] == "1" for r in rows] == scan.valid.tolist()
    sdk = np.array([float(r["azimuth_rad_sdk_f32"]) for r in rows], np.float32)
    assert np.array_equal(scan.azimuths, sdk)
    assert scan.first_timestamp == int(SCAN)


@pytest.mark.parametrize("res,suffix,crossover", [(0.25, "", True), (0.5, "", True), (0.25, "_nocrossover", False)])
def test_cartesian_matches_the_sdk_golden_images(tiny, res, suffix, crossover):
    scan = read_polar_png(os.path.join(tiny, "radar", f"{SCAN}.png"))
    golden = np.load(os.path.join(tiny, "golden", "cart_opencv5", f"{SCAN}_cart_res{res}_w501{suffix}.npy"))
    cart = cartesian_sdk(scan, res, 501, crossover)
    assert np.abs(cart - golden).max() <= 1e-5


def test_cartesian_matches_radar_slam_cart(tiny, radar_slam_bin, tmp_path):
    """The same grid as radar-io at the odometry's 0.4 m/px, 251 px, on two real scans."""
    for name in sorted(os.listdir(os.path.join(tiny, "radar")))[:2]:
        png = os.path.join(tiny, "radar", name)
        out = tmp_path / (name + ".npy")
        subprocess.run(
            [radar_slam_bin, "cart", png, "-o", str(out), "--resolution", "0.4", "--width", "251"],
            check=True,
            capture_output=True,
        )
        rust = np.load(out)
        ours = cartesian_sdk(read_polar_png(png), 0.4, 251)
        assert rust.shape == ours.shape == (251, 251)
        assert np.abs(rust - ours).max() <= 1e-5
        assert ours.max() > 0.3  # a real scan, not an empty image


def test_odometry_grid_keeps_the_disk_and_the_power_scale(tiny):
    scan = read_polar_png(os.path.join(tiny, "radar", f"{SCAN}.png"))
    grid = OdometryGrid(scan, 0.4, 251)
    img = grid.convert(scan.power.astype(np.float32) / 255)
    c = 125
    assert img[0, 0] == 0 and img[c, c] == 0  # outside the disk; inside min_range 2 m
    assert 0.3 < img.max() <= 1.0
    # away from the centre, it is close to the SDK image (same grid, pooled range)
    sdk = cartesian_sdk(scan, 0.4, 251)
    ring = np.zeros_like(img, bool)
    ii, jj = np.mgrid[:251, :251]
    r = np.hypot(ii - c, jj - c)
    ring[(r > 20) & (r < 120)] = True
    assert abs(img[ring].mean() - sdk[ring].mean()) < 0.1 * sdk[ring].mean()


def test_pairs_chain_the_ground_truth(tiny):
    d = Dataset(tiny)
    one = {(p.earlier, p.later): p.pose for p in d.pairs(1)}
    assert len(one) == len(d) - 1
    for p in d.pairs(3):
        pose = (0.0, 0.0, 0.0)
        for k in range(p.earlier + 1, p.later + 1):
            pose = compose(pose, one[(k - 1, k)])
        assert np.allclose(p.pose, pose, atol=1e-12)
    # the vehicle drives forward (x > 0), about 2.4 m in the first 0.25 s step
    assert 2.0 < one[(0, 1)][0] < 3.0


def test_k_strongest_keeps_k_per_azimuth_nearest_first_on_ties(tiny):
    # radar-odom's rule (crates/radar-odom/src/mask.rs): power > 0 only, ties keep the nearer bins
    row = np.array([[5, 7, 7, 7, 3, 0, 7], [0, 0, 2, 0, 0, 0, 0]], np.uint8)
    kept = k_strongest(row, 2) * 255
    assert np.allclose(kept[0], [0, 7, 7, 0, 0, 0, 0])
    assert np.allclose(kept[1], [0, 0, 2, 0, 0, 0, 0])  # fewer than k above 0: all of them
    scan = read_polar_png(Dataset(tiny).scan_path(0))
    m = k_strongest(scan.power, 40)
    n = (m > 0).sum(axis=1)
    assert (n == 40).all()
    # every kept bin is at least as strong as every dropped one in its azimuth
    p = scan.power.astype(int)
    assert (np.where(m > 0, p, 999).min(axis=1) >= np.where(m > 0, -1, p).max(axis=1)).all()
    assert np.allclose(m[m > 0], p[m > 0] / 255.0)
    # peaks (radar-odom keep_peaks): an earlier kept bin as strong, or a later one stronger,
    # within the window drops a bin
    row = np.zeros((1, 60), np.uint8)
    for b, v in [(10, 100), (12, 120), (15, 120), (40, 90), (45, 80), (52, 85)]:
        row[0, b] = v
    peaks = k_strongest(row, 10, peak_window_bins=5)[0]
    assert list(np.flatnonzero(peaks)) == [12, 40, 52]


def test_cache_is_bounded(tiny):
    d = Dataset(tiny)
    cache = ScanCache([d], 1.6, 63, capacity=3)
    for k in range(len(d)):
        cache.image(0, k)
    assert len(cache._cache) == 3


def test_bad_input_names_the_file(tmp_path):
    (tmp_path / "radar").mkdir()
    bad = tmp_path / "radar" / "1.png"
    bad.write_bytes(b"not a png")
    with pytest.raises(DataError, match="1.png"):
        read_polar_png(str(bad))
    with pytest.raises(DataError, match="fewer than 2 scans"):
        Dataset(str(tmp_path))
    with pytest.raises(DataError, match="no radar/"):
        Dataset(str(tmp_path / "nowhere"))
