"""`python -m radar_slam_train evaluate`: the experiment table, by calling the Rust binary.

For every held-out dataset and every mask (`raw`, `classical`, or a model file), runs
`radar-slam odometry <dataset> -o <csv> --mask <mask>` then `radar-slam eval <dataset> <csv>
--json`, and prints a markdown table: pooled KITTI drift (%), deg per 100 m, ATE, mean d^2,
and the odometry's speed (scans/s as the CLI prints it).

With `method="keypoints"` the masks are keypoint front ends instead: `classical` (the
default hand-made detector) or a keypoint model file, given to
`radar-slam odometry --method keypoints --config <toml>` as `[odometry.keypoints] model`.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import tempfile


def _front_end_args(mask: str, method: str, workdir: str) -> list:
    if method == "dense":
        return ["--mask", mask]
    if method != "keypoints":
        raise RuntimeError(f"method {method!r}: expected dense or keypoints")
    if mask == "classical":
        return ["--method", "keypoints"]
    if not mask.endswith(".onnx"):
        raise RuntimeError(f"keypoint front end {mask!r}: expected classical or an .onnx keypoint model")
    toml = os.path.join(workdir, f"kp_{os.path.basename(mask)}.toml")
    with open(toml, "w") as f:
        f.write(f"[odometry]\nmethod = \"keypoints\"\n\n[odometry.keypoints]\nmodel = {json.dumps(os.path.abspath(mask))}\n")
    return ["--method", "keypoints", "--config", toml]


def run_one(binary: str, dataset: str, mask: str, workdir: str, extra=(), method: str = "dense") -> dict:
    csv_path = os.path.join(workdir, f"{os.path.basename(os.path.normpath(dataset))}_{method}_{os.path.basename(mask)}.csv")
    odo = subprocess.run(
        [binary, "odometry", dataset, "-o", csv_path, *_front_end_args(mask, method, workdir), *extra],
        capture_output=True,
        text=True,
    )
    if odo.returncode != 0:
        raise RuntimeError(f"radar-slam odometry {dataset} ({method}, {mask}) failed:\n{odo.stderr[-2000:]}")
    rate = re.findall(r"\(([\d.]+) scans/s\)", odo.stderr)
    ev = subprocess.run([binary, "eval", dataset, csv_path, "--json"], capture_output=True, text=True)
    if ev.returncode != 0:
        raise RuntimeError(f"radar-slam eval {dataset} {csv_path} failed:\n{ev.stderr[-2000:]}")
    rep = json.loads(ev.stdout)["report"]
    pooled = rep["drift"]["pooled"] or {}
    maha = rep.get("mahalanobis") or {}
    return {
        "dataset": dataset,
        "mask": mask,
        "method": method,
        "drift_pct": pooled.get("translation_pct"),
        "deg_per_100m": pooled.get("rotation_deg_per_100m"),
        "ate_m": rep.get("ate_rmse_m"),
        "d2": (maha.get("d2") or {}).get("mean"),
        "scans_per_s": float(rate[-1]) if rate else None,
        "path_m": rep.get("path_length_m"),
    }


def table(rows: list[dict]) -> str:
    def f(v, d):
        return "n/a" if v is None else f"{v:.{d}f}"

    out = ["| dataset | method | mask / front end | drift % | deg/100 m | ATE m | mean d^2 | scans/s |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append(
            f"| {os.path.basename(os.path.normpath(r['dataset']))} | {r.get('method', 'dense')} | {os.path.basename(r['mask'])} | {f(r['drift_pct'], 3)} | "
            f"{f(r['deg_per_100m'], 3)} | {f(r['ate_m'], 2)} | {f(r['d2'], 2)} | {f(r['scans_per_s'], 1)} |"
        )
    return "\n".join(out)


def evaluate(binary: str, datasets: list[str], masks: list[str], json_out: str | None = None, extra=(), method: str = "dense") -> str:
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for d in datasets:
            for m in masks:
                rows.append(run_one(binary, d, m, tmp, extra, method))
    if json_out:
        with open(json_out, "w") as fh:
            json.dump(rows, fh, indent=1)
    return table(rows)
