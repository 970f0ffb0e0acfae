"""Many traversals as Ray tasks: ``radar-slam run`` (or ``odometry`` + ``eval``) over every
dataset folder, each task one traversal with its outputs in its own folder, failures
reported per traversal without stopping the others, and one table (drift, ATE, scans/s per
traversal and overall).

Ray does the distribution (no scheduler of our own): on a laptop the tasks run on a local
Ray instance (``ray.init()``); on a cluster start Ray (``ray start --head`` on one machine,
``ray start --address <head>:6379`` on the others) and pass ``address="auto"`` (or
``--address auto``). Every machine needs ``radar_slam`` installed and the dataset paths
visible (a shared file system).

    python -m radar_slam.batch DATASET... -o OUT [--mode run|odometry] [--method dense|keypoints]
        [--config run.toml] [--max-scans N] [--address auto] [--num-cpus N]

Outputs: ``OUT/<dataset name>/`` (``--mode run``, the default: the files of ``radar-slam
run``, metrics of the optimised trajectory; ``--mode odometry``: ``odometry.csv`` as
``radar-slam odometry`` writes it and ``eval.json``, the report of ``radar-slam eval
--json``), ``OUT/batch.json`` (every row) and ``OUT/batch.txt`` (the table, also printed).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import asdict, dataclass, field
from typing import Any, List, Optional, Sequence

__all__ = ["TraversalResult", "output_folders", "run_batch", "format_table", "main", "MODES"]

#: What each traversal runs: the whole pipeline, or odometry then evaluation.
MODES = ("run", "odometry")


@dataclass
class TraversalResult:
    """One traversal's row of the table (metrics of the optimised trajectory against gt)."""

    dataset: str
    output: str
    ok: bool
    error: Optional[str] = None
    scans: int = 0
    wall_s: float = 0.0
    scans_per_s: float = 0.0
    path_length_m: float = 0.0
    drift_percent: Optional[float] = None
    drift_deg_per_100m: Optional[float] = None
    ate_m: Optional[float] = None
    #: mean squared Mahalanobis distance of the odometry's errors (``--mode odometry``)
    mean_d2: Optional[float] = None
    summary: dict = field(default_factory=dict, repr=False)


def _metrics(report: dict) -> tuple:
    """(drift %, drift deg/100 m, ATE m, mean d^2) of an evaluation report (``eval --json``'s
    ``report``); None without gt, drift None on a path shorter than the shortest KITTI
    segment (100 m), d^2 None without covariances."""
    pooled = (report.get("drift") or {}).get("pooled") or {}
    d2 = ((report.get("mahalanobis") or {}).get("d2") or {}).get("mean")
    return pooled.get("translation_pct"), pooled.get("rotation_deg_per_100m"), report.get("ate_rmse_m"), d2


def _run(dataset: str, output: str, config: Any, max_scans: Optional[int], method: str) -> dict:
    """``radar-slam run``: the row's fields from ``summary.json`` (optimised trajectory)."""
    import radar_slam

    if method != "dense":
        raise ValueError("--method applies to --mode odometry (run takes the method from its config)")
    summary = radar_slam.run(dataset, output, config=config, max_scans=max_scans, quiet=True)
    drift, rot, ate, _ = _metrics((summary.get("optimised_metrics") or {}).get("report") or {})
    return dict(scans=summary["scans_processed"], wall_s=summary["wall_s"], scans_per_s=summary["scans_per_s"],
                path_length_m=summary["path_length_m"], drift_percent=drift, drift_deg_per_100m=rot,
                ate_m=ate, summary=summary)


def _odometry(dataset: str, output: str, config: Any, max_scans: Optional[int], method: str) -> dict:
    """``radar-slam odometry`` then ``radar-slam eval --json`` (``eval.json``; no gt: no
    metrics)."""
    import radar_slam

    if max_scans is not None:
        raise ValueError("--max-scans applies to --mode run")
    os.makedirs(output, exist_ok=True)
    csv_path = os.path.join(output, "odometry.csv")
    report = radar_slam.odometry_file(dataset, csv_path, config=config, method=method, quiet=True)
    row = dict(scans=report["scans"], wall_s=report["wall_s"], scans_per_s=report["scans_per_s"], summary=report)
    if radar_slam.Dataset(dataset).gt is not None:
        ev = radar_slam.evaluate(dataset, csv_path)
        with open(os.path.join(output, "eval.json"), "w") as f:
            json.dump(ev, f, indent=1)
        drift, rot, ate, d2 = _metrics(ev["report"])
        row.update(path_length_m=ev["report"]["path_length_m"], drift_percent=drift, drift_deg_per_100m=rot,
                   ate_m=ate, mean_d2=d2)
    return row


def run_traversal(dataset: str, output: str, config: Any = None, max_scans: Optional[int] = None,
                  mode: str = "run", method: str = "dense") -> TraversalResult:
    """Runs one traversal (``mode``: ``"run"``, or ``"odometry"`` with ``method`` ``"dense"``
    or ``"keypoints"``) and returns its row; a bad traversal gives a row with ``ok=False``
    and the CLI's message, never an exception."""
    started = time.perf_counter()
    try:
        if mode not in MODES:
            raise ValueError(f"mode {mode!r}: expected one of {', '.join(MODES)}")
        fields = (_run if mode == "run" else _odometry)(dataset, output, config, max_scans, method)
    except Exception as e:  # noqa: BLE001 - every failure becomes the traversal's row
        return TraversalResult(dataset=dataset, output=output, ok=False, error=f"{e}",
                               wall_s=time.perf_counter() - started)
    return TraversalResult(dataset=dataset, output=output, ok=True, **fields)


def output_folders(datasets: Sequence[str], output_root: str) -> List[str]:
    """One folder per traversal under ``output_root``, named after the dataset folder
    (``_2``, ``_3``... when two folders have the same name)."""
    seen: dict = {}
    out = []
    for d in datasets:
        name = os.path.basename(os.path.normpath(os.path.abspath(d))) or "run"
        seen[name] = seen.get(name, 0) + 1
        out.append(os.path.join(output_root, name if seen[name] == 1 else f"{name}_{seen[name]}"))
    return out


def run_batch(
    datasets: Sequence[str],
    output_root: str,
    config: Any = None,
    max_scans: Optional[int] = None,
    address: Optional[str] = None,
    num_cpus: Optional[int] = None,
    cpus_per_task: float = 1.0,
    mode: str = "run",
    method: str = "dense",
) -> List[TraversalResult]:
    """Runs every traversal as a Ray task and returns the rows in the order given.

    ``mode``: ``"run"`` (``radar-slam run``) or ``"odometry"`` (``radar-slam odometry`` with
    ``method``, then ``eval``); ``config`` is then that method's odometry TOML or dict.

    ``address``: None starts (or joins) a local Ray instance with ``num_cpus`` CPUs;
    ``"auto"`` or ``"<host>:6379"`` joins a cluster. Ray is initialised only when it is not
    already. ``cpus_per_task``: Ray CPUs reserved per traversal (the pipeline itself uses a
    second thread for decoding and loop closure).
    """
    import ray

    if not ray.is_initialized():
        kwargs: dict = {"include_dashboard": False, "log_to_driver": False}
        if address is not None:
            kwargs["address"] = address
        elif num_cpus is not None:
            kwargs["num_cpus"] = num_cpus
        ray.init(**kwargs)
    task = ray.remote(num_cpus=cpus_per_task, max_retries=0)(run_traversal)
    outputs = output_folders(datasets, output_root)
    config = os.path.abspath(config) if isinstance(config, (str, os.PathLike)) else config
    futures = [task.remote(os.path.abspath(d), os.path.abspath(o), config, max_scans, mode, method)
               for d, o in zip(datasets, outputs)]
    rows = []
    for d, o, f in zip(datasets, outputs, futures):
        try:
            rows.append(ray.get(f))
        except Exception as e:  # noqa: BLE001 - a worker that died is that traversal's failure
            rows.append(TraversalResult(dataset=os.path.abspath(d), output=os.path.abspath(o), ok=False,
                                        error=f"ray task failed: {e}"))
    return rows


def _fmt(v: Optional[float], digits: int) -> str:
    return "-" if v is None else f"{v:.{digits}f}"


def format_table(rows: Sequence[TraversalResult], elapsed_s: Optional[float] = None) -> str:
    """The table: one line per traversal, then the overall line (scans/s over the summed
    pipeline time, drift and ATE averaged over the traversals with gt) and the failures."""
    lines = [f"{'traversal':<28} {'scans':>6} {'scans/s':>8} {'drift %':>8} {'deg/100m':>9} {'ATE m':>7} "
             f"{'d^2':>5}  status"]
    for r in rows:
        name = os.path.basename(r.output)
        status = "ok" if r.ok else f"FAILED: {r.error}"
        lines.append(f"{name:<28} {r.scans:>6} {_fmt(r.scans_per_s if r.ok else None, 1):>8} "
                     f"{_fmt(r.drift_percent, 2):>8} {_fmt(r.drift_deg_per_100m, 2):>9} {_fmt(r.ate_m, 2):>7} "
                     f"{_fmt(r.mean_d2, 2):>5}  {status}")
    ok = [r for r in rows if r.ok]
    scans = sum(r.scans for r in ok)
    wall = sum(r.wall_s for r in ok)

    def mean(vals):
        vals = [v for v in vals if v is not None]
        return sum(vals) / len(vals) if vals else None

    lines.append(f"{'overall (' + str(len(ok)) + ' of ' + str(len(rows)) + ' ok)':<28} {scans:>6} "
                 f"{_fmt(scans / wall if wall > 0 else None, 1):>8} {_fmt(mean(r.drift_percent for r in ok), 2):>8} "
                 f"{_fmt(mean(r.drift_deg_per_100m for r in ok), 2):>9} {_fmt(mean(r.ate_m for r in ok), 2):>7} "
                 f"{_fmt(mean(r.mean_d2 for r in ok), 2):>5}")
    if elapsed_s is not None and rows:
        lines.append(f"{len(rows)} traversals in {elapsed_s:.1f} s wall: "
                     f"{3600.0 * len(rows) / max(elapsed_s, 1e-9):.0f} traversals/hour, "
                     f"{scans / max(elapsed_s, 1e-9):.1f} scans/s")
    return "\n".join(lines) + "\n"


def main(argv: Optional[Sequence[str]] = None) -> int:
    """``python -m radar_slam.batch``: exit status 1 when any traversal failed."""
    p = argparse.ArgumentParser(prog="python -m radar_slam.batch", description=__doc__.split("\n\n")[0])
    p.add_argument("datasets", nargs="+", help="dataset folders (one traversal each)")
    p.add_argument("-o", "--output", required=True, help="output root: one folder per traversal")
    p.add_argument("--mode", choices=MODES, default="run",
                   help="run: radar-slam run (default); odometry: radar-slam odometry, then eval")
    p.add_argument("--method", choices=("dense", "keypoints"), default="dense",
                   help="odometry front end (--mode odometry)")
    p.add_argument("-c", "--config", help="run configuration TOML (radar-slam config --print-default); "
                   "with --mode odometry the method's odometry TOML")
    p.add_argument("--max-scans", type=int, help="process at most this many scans per traversal")
    p.add_argument("--address", help="Ray cluster address ('auto' after `ray start`); default: local Ray")
    p.add_argument("--num-cpus", type=int, help="CPUs of the local Ray instance (default: all)")
    args = p.parse_args(argv)
    started = time.perf_counter()
    rows = run_batch(args.datasets, args.output, config=args.config, max_scans=args.max_scans,
                     address=args.address, num_cpus=args.num_cpus, mode=args.mode, method=args.method)
    elapsed = time.perf_counter() - started
    table = format_table(rows, elapsed)
    os.makedirs(args.output, exist_ok=True)
    with open(os.path.join(args.output, "batch.txt"), "w") as f:
        f.write(table)
    with open(os.path.join(args.output, "batch.json"), "w") as f:
        json.dump({"elapsed_s": elapsed, "traversals": [asdict(r) for r in rows]}, f, indent=1)
    sys.stdout.write(table)
    return 0 if all(r.ok for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
