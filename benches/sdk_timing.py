#!/usr/bin/env python3
"""Time the official Oxford SDK approach on the same files as `benches/benches/io.rs`.

`load_radar` and `radar_polar_to_cartesian` are re-implemented from the SDK's documented
behaviour (robotcar-dataset-sdk python/radar.py, see
../shared/data/oxford/tiny/golden/README.md): cv2.imread + numpy views for decoding, and a
float32 sample map built per call plus cv2.remap(INTER_LINEAR) for the Cartesian image,
exactly as the SDK does it (it recomputes the map on every call).

Usage (from the workspace root, after `cargo bench -p radar-benches --bench io`):
    .venv/bin/python benches/sdk_timing.py [--data ../shared/data/oxford/tiny]
        [--criterion target/criterion] [--json]
Prints ms per scan for each stage and, when criterion results are found, the ratio
SDK time / radar-io time.
"""

import argparse
import json
import os
import sys
import time

import cv2
import numpy as np

SCAN = "1547131046353776.png"
RADAR_RESOLUTION = np.array([0.0432], np.float32)
ENCODER_SIZE = 5600


def load_radar(path):
    """The SDK's load_radar: timestamps, azimuths (f32), valid, fft_data (f32 / 255)."""
    raw = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
    if raw is None:
        raise ValueError(f"{path}: cannot read")
    timestamps = raw[:, :8].copy().view(np.int64)
    azimuths = (raw[:, 8:10].copy().view(np.uint16) / float(ENCODER_SIZE) * 2 * np.pi).astype(
        np.float32
    )
    valid = raw[:, 10:11] == 255
    fft_data = raw[:, 11:].astype(np.float32)[:, :, np.newaxis] / 255.0
    return timestamps, azimuths, valid, fft_data, RADAR_RESOLUTION


def radar_polar_to_cartesian(
    azimuths, fft_data, radar_resolution, cart_resolution, cart_pixel_width, interpolate_crossover=True
):
    """The SDK's radar_polar_to_cartesian (map recomputed per call, as in the SDK)."""
    if (cart_pixel_width % 2) == 0:
        cart_min_range = (cart_pixel_width / 2 - 0.5) * cart_resolution
    else:
        cart_min_range = cart_pixel_width // 2 * cart_resolution
    coords = np.linspace(-cart_min_range, cart_min_range, cart_pixel_width, dtype=np.float32)
    Y, X = np.meshgrid(coords, -coords)
    sample_range = np.sqrt(Y * Y + X * X)
    sample_angle = np.arctan2(Y, X)
    sample_angle += (sample_angle < 0).astype(np.float32) * 2.0 * np.pi
    azimuth_step = azimuths[1] - azimuths[0]
    sample_u = (sample_range - radar_resolution / 2) / radar_resolution
    sample_v = (sample_angle - azimuths[0]) / azimuth_step
    sample_u[sample_u < 0] = 0
    if interpolate_crossover:
        fft_data = np.concatenate((fft_data[-1:], fft_data, fft_data[:1]), 0)
        sample_v = sample_v + 1
    polar_to_cart_warp = np.stack((sample_u, sample_v), -1)
    return np.expand_dims(cv2.remap(fft_data, polar_to_cart_warp, None, cv2.INTER_LINEAR), -1)


def best_ms(fn, repeats, min_time=1.0):
    """Median over batches of the time per call, ms (after one warm-up call)."""
    fn()
    times = []
    start = time.perf_counter()
    while len(times) < repeats or time.perf_counter() - start < min_time:
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1e3)
        if len(times) > 2000:
            break
    return float(np.median(times))


def criterion_ms(root, group, name, elements=1):
    """Median from criterion's estimates.json, ms per element, or None."""
    p = os.path.join(root, group, name, "new", "estimates.json")
    if not os.path.isfile(p):
        return None
    with open(p) as f:
        est = json.load(f)
    return est["median"]["point_estimate"] / 1e6 / elements


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=os.path.join(here, "..", "..", "shared", "data", "oxford", "tiny"))
    ap.add_argument("--criterion", default=os.path.join(here, "..", "target", "criterion"))
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    args = ap.parse_args()
    radar = os.path.join(args.data, "radar")
    if not os.path.isdir(radar):
        print(f"skipped: no Oxford data at {args.data}", file=sys.stderr)
        return 0
    scan = os.path.join(radar, SCAN)
    files = sorted(os.path.join(radar, f) for f in os.listdir(radar) if f.endswith(".png"))
    _, az, _, fft, res = load_radar(scan)

    # sanity: the re-implementation reproduces the golden image (OpenCV 5 is exact bilinear)
    golden = os.path.join(args.data, "golden", f"cart_opencv{cv2.__version__[0]}",
                          SCAN.replace(".png", "_cart_res0.25_w501.npy"))
    if os.path.isfile(golden):
        diff = np.abs(radar_polar_to_cartesian(az, fft, res, 0.25, 501)[..., 0] - np.load(golden)).max()
        assert diff < 1e-6, f"SDK re-implementation differs from golden by {diff}"

    sdk = {
        "decode": best_ms(lambda: load_radar(scan), args.repeats),
        "cartesian_0.25m_501px": best_ms(
            lambda: radar_polar_to_cartesian(az, fft, res, 0.25, 501), args.repeats),
        "cartesian_0.4m_251px": best_ms(
            lambda: radar_polar_to_cartesian(az, fft, res, 0.4, 251), args.repeats),
        "folder_read": best_ms(lambda: [load_radar(f) for f in files], 5) / len(files),
    }
    ours = {
        "decode": criterion_ms(args.criterion, "decode", "read_png"),
        "cartesian_0.25m_501px": criterion_ms(args.criterion, "cartesian", "convert_0.25m_501px"),
        "cartesian_0.4m_251px": criterion_ms(args.criterion, "cartesian", "convert_0.4m_251px"),
        "folder_read": criterion_ms(args.criterion, "dataset", "stream_tiny_11_scans", len(files)),
    }
    report = {
        "machine_cores": os.cpu_count(),
        "numpy": np.__version__,
        "opencv": cv2.__version__,
        "sdk_ms_per_scan": sdk,
        "radar_io_ms_per_scan": ours,
        "sdk_over_radar_io": {k: (sdk[k] / v if v else None) for k, v in ours.items()},
    }
    if args.json:
        print(json.dumps(report))
    else:
        print(f"{'stage':<24}{'SDK ms/scan':>14}{'radar-io ms/scan':>18}{'ratio':>8}")
        for k in sdk:
            o = ours[k]
            ratio = f"{sdk[k] / o:.1f}x" if o else "-"
            o_text = f"{o:.3f}" if o else "(not run)"
            print(f"{k:<24}{sdk[k]:>14.3f}{o_text:>18}{ratio:>8}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
