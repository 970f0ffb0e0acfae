"""Shared fixtures: the real Oxford tiny sample and the radar-slam binary.
(`tiny` and `radar_slam_bin` from scripts/pytest_fixtures.py, shared with python/tests).
"""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

REPO = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
sys.path.insert(0, os.path.join(REPO, "scripts"))
from pytest_fixtures import missing, radar_slam_bin, tiny  # noqa: E402,F401  (fixtures)


@pytest.fixture(scope="session")
def sim_labels(tmp_path_factory, radar_slam_bin):
    """A 3 s simulated drive with traffic and per-bin labels (made by the Rust simulator)."""
    out = tmp_path_factory.mktemp("sim") / "drive"
    subprocess.run(
        [radar_slam_bin, "simulate", "-o", str(out), "--duration", "3", "--seed", "77", "--traffic", "10", "--labels"],
        check=True,
        capture_output=True,
    )
    return str(out)


def kill_and_resume(command, args, tmp_path, steps):
    """Runs `python -m radar_slam_train <command> <args>` uninterrupted (ref.onnx), then again
    killed with SIGKILL as soon as its second checkpoint is on disk and resumed (run.onnx);
    checks the resumed run said where it resumed and validated. Returns (ref, run) paths."""
    env = dict(os.environ, PYTHONPATH=os.path.join(os.path.dirname(__file__), ".."))
    cmd = [sys.executable, "-m", "radar_slam_train", command] + args
    ref = tmp_path / "ref.onnx"
    subprocess.run(cmd + ["--out", str(ref)], check=True, env=env, capture_output=True)
    out = tmp_path / "run.onnx"
    ckpt = str(out) + ".ckpt.npz"
    proc = subprocess.Popen(cmd + ["--out", str(out)], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.time() + 300
    while time.time() < deadline:
        if os.path.isfile(ckpt) and int(np.load(ckpt)["step"]) >= 2:
            break
        if proc.poll() is not None:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    # Read after the kill: the run may write one more checkpoint between the poll and the signal.
    killed_at = int(np.load(ckpt)["step"])
    assert proc.returncode == -signal.SIGKILL, "the run finished before it could be killed"
    assert not out.exists() and 2 <= killed_at < steps
    res = subprocess.run(cmd + ["--out", str(out)], check=True, env=env, capture_output=True, text=True)
    assert f"steps {killed_at}..{steps}" in res.stderr
    assert "validation pose loss" in res.stderr
    return ref, out
