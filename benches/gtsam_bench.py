#!/usr/bin/env python3
"""GTSAM vs radar-pose-graph on the 2D pose-graph benchmark files, in the same run.

GTSAM (Python wheel): readG2o, a tight prior on the first pose, LM and GN with at most 100
iterations and relative / absolute error decrease 1e-5; the time is `optimize()` only (best of
--repeat). chi2 = 2 x GTSAM's error (sum of squared whitened residuals).

Ours: `--ours` names a command taking `FILE --json [--method gn] [--init chordal]` and
printing one JSON object (`radar-slam pgo` or the `pgo_table --json` example); its reported
time covers the whole optimisation (structure, ordering, iterations), best of --repeat.

    .venv/bin/python benches/gtsam_bench.py --ours "target/release/radar-slam pgo" \
        [--data ../shared/data/posegraph] [--repeat 3] [--files CSAIL,M3500]
"""

import argparse
import json
import os
import shlex
import subprocess
import sys
import time

# (file, methods, reference minimum, use chordal initialisation for ours too)
DATASETS = [
    ("CSAIL.g2o", ("lm", "gn"), 40.55, False),
    ("intel.g2o", ("lm", "gn"), 45.00, False),
    ("M3500.g2o", ("lm", "gn"), 137.91, False),
    ("kitti_00.g2o", ("lm", "gn"), 98.32, False),
    ("city10000.g2o", ("lm", "gn"), 511.99, False),
    ("ais2klinik.g2o", ("lm", "gn"), 172.8, False),
    ("ais2klinik.g2o", ("lm", "gn"), 172.8, True),
    ("MITb.g2o", ("lm",), 41.2, True),
    ("M3500a.g2o", ("lm",), 948.7, True),
    ("M3500b.g2o", ("lm",), 2055.0, True),
    ("M3500c.g2o", ("lm",), 2787.0, True),
]

def run_gtsam(path, method, repeat):
    import gtsam

    graph, initial = gtsam.readG2o(path, False)
    prior = gtsam.noiseModel.Diagonal.Sigmas([1e-6, 1e-6, 1e-8])
    graph.add(gtsam.PriorFactorPose2(0, initial.atPose2(0), prior))
    best = None
    for _ in range(repeat):
        if method == "lm":
            params = gtsam.LevenbergMarquardtParams()
        else:
            params = gtsam.GaussNewtonParams()
        params.setMaxIterations(100)
        params.setRelativeErrorTol(1e-5)
        params.setAbsoluteErrorTol(1e-5)
        if method == "lm":
            opt = gtsam.LevenbergMarquardtOptimizer(graph, initial, params)
        else:
            opt = gtsam.GaussNewtonOptimizer(graph, initial, params)
        t0 = time.perf_counter()
        try:
            result = opt.optimize()
        except RuntimeError as e:
            return {"error": str(e).strip().splitlines()[0]}
        dt = (time.perf_counter() - t0) * 1e3
        row = {
            "initial_chi2": 2.0 * graph.error(initial),
            "final_chi2": 2.0 * graph.error(result),
            "iterations": opt.iterations(),
            "time_ms": dt,
        }
        if best is None or dt < best["time_ms"]:
            best = row
    return best

def run_ours(cmd, path, method, chordal, repeat):
    best = None
    args = shlex.split(cmd) + [path, "--json", "--method", method]
    if chordal:
        args += ["--init", "chordal"]
    for _ in range(repeat):
        out = subprocess.run(args, capture_output=True, text=True)
        if out.returncode != 0:
            return {"error": out.stderr.strip()}
        row = json.loads(out.stdout)
        if best is None or row["time_ms"] < best["time_ms"]:
            best = row
    return best

def main():
    here = os.path.dirname(os.path.abspath(__file__))
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default=os.path.join(here, "..", "..", "shared", "data", "posegraph"))
    ap.add_argument("--ours", default=os.path.join(here, "..", "target", "release", "radar-slam") + " pgo")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--files", default="", help="comma-separated subset (names without .g2o)")
    ap.add_argument("--no-gtsam", action="store_true")
    a = ap.parse_args()
    subset = {f + ".g2o" for f in a.files.split(",") if f}
    print("| file | method | reference | GTSAM chi2 | GTSAM iters | GTSAM ms | ours chi2 | ours iters | ours ms | ours within 0.1 % | speed-up |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|---|---:|")
    for name, methods, ref, chordal in DATASETS:
        if subset and name not in subset:
            continue
        path = os.path.join(a.data, name)
        if not os.path.exists(path):
            print(f"skipping {name}: {path} not found", file=sys.stderr)
            continue
        for method in methods:
            g = None if a.no_gtsam else run_gtsam(path, method, a.repeat)
            o = run_ours(a.ours, path, method, chordal, a.repeat)
            if "error" in o:
                ours = f"error: {o['error']}"
                print(f"| {name} | {method} | {ref} | ... | {ours} |")
                continue
            ok = abs(o["final_chi2"] - ref) <= 1e-3 * ref or o["final_chi2"] < ref
            if g and "error" in g:
                gt, speed = f"fails ({g['error']}) | - | -", "-"
            elif g:
                gt = f"{g['final_chi2']:.3f} | {g['iterations']} | {g['time_ms']:.1f}"
                speed = f"{g['time_ms'] / o['time_ms']:.1f}x"
            else:
                gt, speed = "- | - | -", "-"

            label = method + ("+chordal" if chordal else "")
            print(
                f"| {name} | {label} | {ref} | {gt} | {o['final_chi2']:.3f} | {o['iterations']} | "
                f"{o['time_ms']:.1f} | {'yes' if ok else 'NO'} | {speed} |",
                flush=True,
            )

if __name__ == "__main__":
    main()
