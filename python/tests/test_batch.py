"""radar_slam.batch on a local Ray instance with 2 CPUs: 4 short simulated traversals give the
CLI's outputs byte for byte (``run``, and ``odometry`` + ``eval``), and a corrupt folder is
reported while the rest finish.

Ray's start-up takes a few seconds; the traversals are 5 s (19 scans) each, so the whole test
takes about a minute on a loaded 2-core machine."""

import json
import os

import pytest

from pytest_fixtures import missing

RUN_FILES = ["odometry.csv", "poses.csv", "poses_kitti.txt", "poses_tum.txt",
             "loop_closures.csv", "run.mcap", "trajectory.png"]


@pytest.fixture(scope="module")
def ray():
    try:
        import ray
    except ImportError:
        missing("the ray package (pip install ray)")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


@pytest.fixture(scope="module")
def drives(cli, tmp_path_factory):
    """Four 5 s simulated traversals (19 scans each) and a corrupt folder, third in the list."""
    root = tmp_path_factory.mktemp("data")
    datasets = []
    for seed in (41, 42, 43, 44):
        d = root / f"drive-{seed}"
        cli("simulate", "-o", d, "--duration", "5", "--seed", seed, "--traffic", "4")
        datasets.append(str(d))
    corrupt = root / "corrupt"
    (corrupt / "radar").mkdir(parents=True)
    (corrupt / "radar" / "1547131046353776.png").write_bytes(b"not a png")
    (corrupt / "radar.timestamps").write_text("garbage line\n")
    datasets.insert(2, str(corrupt))
    return datasets, str(corrupt)


def test_four_traversals_and_a_corrupt_one(ray, cli, drives, tmp_path):
    import radar_slam
    from radar_slam import batch

    datasets, corrupt = drives

    out = tmp_path / "batch"
    rc = batch.main([*datasets, "-o", str(out)])
    assert rc == 1  # one traversal failed
    rows = json.loads((out / "batch.json").read_text())["traversals"]
    assert [os.path.basename(r["output"]) for r in rows] == [os.path.basename(d) for d in datasets]
    failed = [r for r in rows if not r["ok"]]
    assert len(failed) == 1 and failed[0]["dataset"] == str(corrupt)
    expected_error = cli("run", corrupt, "-o", tmp_path / "cli-corrupt", "-q", check=False)
    assert failed[0]["error"] == expected_error.stderr.strip().splitlines()[-1][len("error: "):]

    for r in rows:
        if not r["ok"]:
            continue
        # 19 scans, about 35 m: ATE, but no KITTI drift (segments of 100 m and more)
        assert r["scans"] == len(radar_slam.Dataset(r["dataset"])) and 0 < r["ate_m"] < 5
        assert r["drift_percent"] is None and r["scans_per_s"] > 0
        cli_out = tmp_path / "cli" / os.path.basename(r["output"])
        cli("run", r["dataset"], "-o", cli_out, "-q")
        for f in RUN_FILES:
            assert (cli_out / f).read_bytes() == open(os.path.join(r["output"], f), "rb").read(), f
    table = (out / "batch.txt").read_text()
    assert "overall (4 of 5 ok)" in table and "FAILED" in table and "traversals/hour" in table


@pytest.mark.parametrize("method", ["dense", "keypoints"])
def test_odometry_mode_writes_the_cli_odometry_and_eval(ray, cli, drives, tmp_path, method):
    from radar_slam import batch

    datasets, corrupt = drives
    out = tmp_path / "batch"
    rc = batch.main([*datasets, "-o", str(out), "--mode", "odometry", "--method", method])
    assert rc == 1
    rows = json.loads((out / "batch.json").read_text())["traversals"]
    failed = [r for r in rows if not r["ok"]]
    assert len(failed) == 1 and failed[0]["dataset"] == corrupt
    for r in rows:
        if not r["ok"]:
            continue
        csv_cli = tmp_path / "cli" / (os.path.basename(r["output"]) + ".csv")
        csv_cli.parent.mkdir(exist_ok=True)
        cli("odometry", r["dataset"], "-o", csv_cli, "--method", method, "-q")
        assert csv_cli.read_bytes() == open(os.path.join(r["output"], "odometry.csv"), "rb").read()
        expected = json.loads(cli("eval", r["dataset"], csv_cli, "--json").stdout)
        got = json.loads(open(os.path.join(r["output"], "eval.json")).read())
        # the same report; only the poses' path differs
        expected["inputs"][0]["poses"] = got["inputs"][0]["poses"]
        assert got == expected
        assert r["scans"] == 19 and 0 < r["ate_m"] < 5 and r["mean_d2"] > 0
    table = (out / "batch.txt").read_text()
    assert "overall (4 of 5 ok)" in table and "d^2" in table
