"""Fixtures shared by the two pytest suites (python/tests and training/tests): the real
Oxford tiny sample and the radar-slam binary.

The real data is found at $RADAR_SLAM_OXFORD/tiny or ../shared/data/oxford/tiny beside the
repository; the binary at $RADAR_SLAM_BIN, target/debug/radar-slam or on PATH. Without them
the tests that need them are skipped, except under CI (CI=true) or
RADAR_SLAM_REQUIRE_REAL_DATA=1, where a missing input fails.
"""

import os
import shutil

import pytest

REPO = os.path.abspath(os.path.join(os.path.dirname(__file__), ".."))


def missing(what):
    """Skips the test, or fails it where the input is required."""
    if os.environ.get("CI") == "true" or os.environ.get("RADAR_SLAM_REQUIRE_REAL_DATA") == "1":
        pytest.fail(f"{what} is required here (CI / RADAR_SLAM_REQUIRE_REAL_DATA)")
    pytest.skip(f"{what} not found")


@pytest.fixture(scope="session")
def tiny():
    base = os.environ.get("RADAR_SLAM_OXFORD") or os.path.join(REPO, "..", "shared", "data", "oxford")
    path = os.path.join(base, "tiny")
    if not os.path.isdir(os.path.join(path, "radar")):
        missing(f"the real Oxford tiny sample ({path})")
    return os.path.abspath(path)


@pytest.fixture(scope="session")
def radar_slam_bin():
    path = os.environ.get("RADAR_SLAM_BIN") or os.path.join(REPO, "target", "debug", "radar-slam")
    if not os.path.isfile(path):
        found = shutil.which("radar-slam")
        if not found:
            missing(f"the radar-slam binary ({path}; cargo build -p radar-slam-cli)")
        path = found
    return path
