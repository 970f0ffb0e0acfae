"""Shared fixtures of the radar_slam package tests: the real Oxford tiny sample, the
radar-slam binary (for parity with the CLI) and short simulated drives.

The real data is found at $RADAR_SLAM_OXFORD/tiny or ../shared/data/oxford/tiny beside the
repository; the binary at $RADAR_SLAM_BIN or target/debug/radar-slam. Without them the tests
that need them are skipped, except under CI (CI=true) or RADAR_SLAM_REQUIRE_REAL_DATA=1,
where a missing input fails.
"""

import os
import shutil
import subprocess

import pytest

REPO = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))


def _required():
    return os.environ.get("CI") == "true" or os.environ.get("RADAR_SLAM_REQUIRE_REAL_DATA") == "1"


def _missing(what):
    if _required():
        pytest.fail(f"{what} is required here (CI / RADAR_SLAM_REQUIRE_REAL_DATA)")
    pytest.skip(f"{what} not found")


@pytest.fixture(scope="session")
def tiny():
    base = os.environ.get("RADAR_SLAM_OXFORD") or os.path.join(REPO, "..", "shared", "data", "oxford")
    path = os.path.join(base, "tiny")
    if not os.path.isdir(os.path.join(path, "radar")):
        _missing(f"the real Oxford tiny sample ({path})")
    return os.path.abspath(path)


@pytest.fixture(scope="session")
def cli():
    """Runs the radar-slam binary; returns the CompletedProcess (text)."""
    path = os.environ.get("RADAR_SLAM_BIN") or os.path.join(REPO, "target", "debug", "radar-slam")
    if not os.path.isfile(path):
        path = shutil.which("radar-slam")
        if not path:
            _missing("the radar-slam binary (cargo build -p radar-slam-cli)")

    def run(*args, check=True):
        return subprocess.run([path, *map(str, args)], check=check, capture_output=True, text=True)

    return run


@pytest.fixture(scope="session")
def drive(tmp_path_factory, cli):
    """A short simulated drive (7 s, 28 scans, traffic) written by the CLI."""
    out = tmp_path_factory.mktemp("sim") / "drive"
    cli("simulate", "-o", out, "--duration", "7", "--seed", "31", "--traffic", "6")
    return str(out)
