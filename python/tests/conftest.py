"""Shared fixtures of the radar_slam package tests: the real Oxford tiny sample, the
radar-slam binary (for parity with the CLI) and short simulated drives.
(`tiny` and the binary's path from scripts/pytest_fixtures.py, shared with training/tests).
"""

import os
import subprocess
import sys

import pytest

REPO = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
sys.path.insert(0, os.path.join(REPO, "scripts"))
from pytest_fixtures import missing, radar_slam_bin, tiny  # noqa: E402,F401  (fixtures)


@pytest.fixture(scope="session")
def cli(radar_slam_bin):
    """Runs the radar-slam binary; returns the CompletedProcess (text)."""

    def run(*args, check=True):
        return subprocess.run([radar_slam_bin, *map(str, args)], check=check, capture_output=True, text=True)

    return run


@pytest.fixture(scope="session")
def drive(tmp_path_factory, cli):
    """A short simulated drive (7 s, 28 scans, traffic) written by the CLI."""
    out = tmp_path_factory.mktemp("sim") / "drive"
    cli("simulate", "-o", out, "--duration", "7", "--seed", "31", "--traffic", "6")
    return str(out)
