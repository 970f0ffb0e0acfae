"""Measures the per-scan cost of the pipeline driven from Python against `radar-slam run`
on the same drive, and the import time. Usage:

    python python/examples/overhead.py DATASET [--bin target/release/radar-slam]

Prints one line per way of running (wall seconds, seconds per scan); numbers depend on the
machine's load: run each a few times."""

import argparse
import os
import subprocess
import sys
import tempfile
import time


def main():
    p = argparse.ArgumentParser()
    p.add_argument("dataset")
    p.add_argument("--bin", default=os.path.join(os.path.dirname(__file__), "..", "..", "target", "debug", "radar-slam"))
    p.add_argument("--repeat", type=int, default=2)
    args = p.parse_args()
    t = time.perf_counter()
    import radar_slam as rs  # noqa: E402

    print(f"import radar_slam: {1e3 * (time.perf_counter() - t):.0f} ms")
    n = len(rs.Dataset(args.dataset))
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.repeat):
            t = time.perf_counter()
            subprocess.run([args.bin, "run", args.dataset, "-o", os.path.join(tmp, "cli"), "-q"], check=True, capture_output=True)
            cli = time.perf_counter() - t
            t = time.perf_counter()
            rs.run(args.dataset, os.path.join(tmp, "py"))
            py_run = time.perf_counter() - t
            t = time.perf_counter()
            slam = rs.Slam()
            for scan in rs.Dataset(args.dataset):
                slam.process(scan)
            slam.finish()
            py_steps = time.perf_counter() - t
            for name, s in [("radar-slam run (process)", cli), ("radar_slam.run", py_run), ("Dataset + Slam.process loop", py_steps)]:
                print(f"try {k + 1}: {name:<28} {s:7.2f} s  {1e3 * s / n:6.1f} ms/scan  ({n} scans)")
    sys.stdout.flush()


if __name__ == "__main__":
    main()
