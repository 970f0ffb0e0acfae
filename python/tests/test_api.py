"""radar_slam against the real tiny Oxford scans, the SDK golden outputs and the CLI."""

import csv
import os
import shutil

import numpy as np
import pytest

import radar_slam as rs

RUN_FILES = ["odometry.csv", "poses.csv", "poses_kitti.txt", "poses_tum.txt",
             "loop_closures.csv", "run.mcap", "trajectory.png"]


def scan_paths(tiny):
    d = os.path.join(tiny, "radar")
    return [os.path.join(d, f) for f in sorted(os.listdir(d)) if f.endswith(".png")]


def test_read_scan_matches_the_sdk_rows(tiny):
    path = scan_paths(tiny)[0]
    scan = rs.read_scan(path)
    stem = os.path.basename(path)[:-4]
    with open(os.path.join(tiny, "golden", "rows", f"{stem}.csv")) as f:
        rows = list(csv.DictReader(f))
    assert scan.rows == len(rows) == 400
    assert scan.radar_timestamp == int(stem)
    np.testing.assert_array_equal(scan.timestamps, [int(r["timestamp_us"]) for r in rows])
    np.testing.assert_array_equal(scan.encoders, [int(r["encoder_counter"]) for r in rows])
    np.testing.assert_array_equal(scan.azimuths, [float(r["azimuth_rad_f64"]) for r in rows])
    np.testing.assert_array_equal(scan.valid, [r["valid"] == "1" for r in rows])
    assert scan.power.shape == (400, scan.bins) and scan.power.dtype == np.uint8
    assert scan.range_resolution == pytest.approx(0.0432)


@pytest.mark.parametrize("res", [0.25, 0.5])
def test_to_cartesian_equals_the_sdk_golden(tiny, res):
    for stem in ["1547131046353776", "1547131046606586"]:
        scan = rs.read_scan(os.path.join(tiny, "radar", f"{stem}.png"))
        image = rs.to_cartesian(scan, resolution=res, width=501)
        golden = np.load(os.path.join(tiny, "golden", "cart_opencv5", f"{stem}_cart_res{res}_w501.npy"))
        assert image.dtype == np.float32 and image.shape == golden.shape == (501, 501)
        # the Rust golden test's bound (radar-io tests/cartesian_golden.rs)
        assert np.abs(image - golden).max() <= 1e-5


def test_dataset_len_iter_and_gt(tiny):
    ds = rs.Dataset(tiny)
    assert len(ds) == len(scan_paths(tiny)) and ds.format == "oxford"
    scans = list(ds)
    assert [s.radar_timestamp for s in scans] == list(ds.timestamps)
    assert ds[-1].radar_timestamp == scans[-1].radar_timestamp
    gt = ds.gt
    assert gt is not None and len(gt["x"]) > 0
    assert gt["x"].dtype == np.float64 and gt["source_radar_timestamp"].dtype == np.int64


def test_odometry_equals_the_cli(tiny, cli, tmp_path):
    csv_path = tmp_path / "odometry.csv"
    cli("odometry", tiny, "-o", csv_path, "-q")
    expected = rs.read_odometry_csv(csv_path)
    poses = list(rs.odometry(tiny))
    got = rs.poses_to_columns(poses)
    for k in expected:
        np.testing.assert_array_equal(got[k], expected[k], err_msg=k)
    with open(csv_path) as f:
        rows = list(csv.DictReader(f))
    assert [p["quality"]["verdict"] for p in poses] == [r["health"] for r in rows]
    assert [p["quality"]["reason"] for p in poses] == [r["health_reason"] for r in rows]
    cov = np.array([p["covariance"] for p in poses])
    assert cov.shape == (len(rows), 3, 3) and np.all(np.linalg.eigvalsh(cov) > 0)


def test_keypoint_odometry_and_odometry_file_equal_the_cli(tiny, cli, tmp_path):
    cli_csv, py_csv = tmp_path / "cli.csv", tmp_path / "py.csv"
    cli("odometry", tiny, "-o", cli_csv, "--method", "keypoints", "-q")
    report = rs.odometry_file(tiny, py_csv, method="keypoints")
    assert py_csv.read_bytes() == cli_csv.read_bytes()
    n = len(rs.Dataset(tiny))
    assert report["scans"] == n and report["poses"] == n - 1 and report["method"] == "keypoints"
    assert report["result_lines"][0].startswith(f"{n} scans, {n - 1} relative poses written to ")
    expected = rs.read_odometry_csv(cli_csv)
    got = rs.poses_to_columns(list(rs.odometry(tiny, method="keypoints")))
    for k in expected:
        np.testing.assert_array_equal(got[k], expected[k], err_msg=k)
    with pytest.raises(rs.RadarSlamError, match="expected `dense` or `keypoints`"):
        rs.Odometry(method="icp")


def test_evaluate_equals_cli_eval(tiny, cli, tmp_path):
    import json

    csv_path = tmp_path / "odometry.csv"
    cli("odometry", tiny, "-o", csv_path, "-q")
    expected = json.loads(cli("eval", tiny, csv_path, "--json").stdout)
    assert rs.evaluate(tiny, str(csv_path)) == expected
    in_memory = rs.evaluate(rs.Dataset(tiny), list(rs.odometry(tiny)), name=str(csv_path))
    assert in_memory == expected


def compare_runs(a, b):
    for f in RUN_FILES:
        with open(os.path.join(a, f), "rb") as x, open(os.path.join(b, f), "rb") as y:
            assert x.read() == y.read(), f"{f} differs"


def test_run_writes_the_cli_outputs(tiny, cli, tmp_path):
    cli("run", tiny, "-o", tmp_path / "cli", "-q")
    summary = rs.run(tiny, tmp_path / "py")
    compare_runs(tmp_path / "cli", tmp_path / "py")
    assert summary["scans_processed"] == len(rs.Dataset(tiny))
    assert summary["optimised_metrics"] is not None
    assert summary["result_lines"][0].startswith(f"{len(rs.Dataset(tiny))} of ")


def test_slam_step_by_step_equals_run(tiny, tmp_path):
    summary = rs.run(tiny, tmp_path / "py")
    slam = rs.Slam()
    updates = [slam.process(s) for s in rs.Dataset(tiny)]
    result = slam.finish()
    assert [u["frame"] for u in updates] == list(range(len(updates)))
    expected = rs.read_odometry_csv(tmp_path / "py" / "poses.csv")
    got = result["relative"]
    assert len(got["x"]) == summary["scans_processed"] - 1
    for k in expected:
        np.testing.assert_array_equal(got[k], expected[k], err_msg=k)
    assert result["poses"].shape == (summary["scans_processed"], 3)
    np.testing.assert_array_equal(result["radar_timestamps"], rs.Dataset(tiny).timestamps)
    with pytest.raises(rs.RadarSlamError, match="already finished"):
        slam.finish()


def test_simulated_drive_python_and_cli_agree(drive, cli, tmp_path):
    py_drive = tmp_path / "drive"
    rs.simulate(py_drive, seed=31, duration=7, traffic=6)
    for sub in ["radar.timestamps", "gt/radar_odometry.csv"]:
        with open(os.path.join(drive, sub), "rb") as a, open(py_drive / sub, "rb") as b:
            assert a.read() == b.read(), sub
    cli("run", drive, "-o", tmp_path / "cli", "-q")
    rs.run(str(py_drive), tmp_path / "py")
    compare_runs(tmp_path / "cli", tmp_path / "py")


def test_simulate_layouts_and_another_day_match_the_cli(cli, tmp_path):
    """simulate's layout and same-world keywords write what the CLI's flags write."""
    args = dict(seed=35, duration=3, traffic=2, world_seed=7, reverse=True, start_offset=40.0)
    flags = ["--seed", "35", "--duration", "3", "--traffic", "2", "--world-seed", "7",
             "--reverse", "--start-offset", "40"]
    for layout, files in [
        ("oxford", ["radar.timestamps", "gt/radar_odometry.csv", "gt/world_poses.csv"]),
        ("boreas", ["applanix/radar_poses.csv"]),
        ("mulran", ["global_pose.csv"]),
    ]:
        py_out, cli_out = tmp_path / f"py_{layout}", tmp_path / f"cli_{layout}"
        summary = rs.simulate(py_out, layout=layout, **args)
        cli("simulate", "-o", cli_out, "--layout", layout, *flags)
        assert summary["scans"] == len(rs.Dataset(py_out)) > 0
        assert rs.Dataset(py_out).format == layout
        for sub in files:
            assert (py_out / sub).read_bytes() == (cli_out / sub).read_bytes(), (layout, sub)
    with pytest.raises(rs.RadarSlamError, match="unknown dataset format"):
        rs.simulate(tmp_path / "bad", duration=1, layout="kitti")


def cli_error(result):
    """What the CLI printed after `error: ` (possibly several lines)."""
    assert result.returncode != 0
    at = result.stderr.find("error: ")
    assert at == 0 or result.stderr[at - 1] == "\n", result.stderr
    return result.stderr[at + len("error: "):].rstrip("\n")


def py_error(e):
    return str(e.value).rstrip("\n")


def test_bad_input_raises_the_cli_message(tiny, cli, tmp_path):
    missing = tmp_path / "nowhere"
    with pytest.raises(rs.RadarSlamError) as e:
        rs.run(missing, tmp_path / "out")
    assert py_error(e) == cli_error(cli("run", missing, "-o", tmp_path / "out2", "-q", check=False))

    bad = tmp_path / "1547131046353776.png"
    bad.write_bytes(b"\x89PNG\r\n\x1a\n this is not a scan")
    with pytest.raises(rs.RadarSlamError) as e:
        rs.read_scan(bad)
    assert py_error(e) == cli_error(cli("cart", bad, "-o", tmp_path / "c.npy", check=False))

    config = tmp_path / "bad.toml"
    config.write_text("[output]\nno_such_key = 1\n")
    with pytest.raises(rs.RadarSlamError) as e:
        rs.run(tiny, tmp_path / "out3", config=config)
    assert py_error(e) == cli_error(cli("run", tiny, "-o", tmp_path / "out4", "-c", config, "-q", check=False))
    with pytest.raises(rs.RadarSlamError, match="no_such_key"):
        rs.Slam({"output": {"no_such_key": 1}})
    with pytest.raises(rs.RadarSlamError, match="no_such_key"):
        rs.Odometry({"no_such_key": 1})


def test_a_corrupt_scan_is_skipped_like_the_cli(tiny, cli, tmp_path):
    broken = tmp_path / "broken"
    shutil.copytree(tiny, broken, ignore=shutil.ignore_patterns("golden"))
    victim = sorted((broken / "radar").iterdir())[3]
    victim.write_bytes(victim.read_bytes()[:2000])
    cli("run", broken, "-o", tmp_path / "cli", "-q")
    summary = rs.run(broken, tmp_path / "py")
    compare_runs(tmp_path / "cli", tmp_path / "py")
    assert len(summary["scans_skipped"]) == 1 and summary["scans_skipped"][0]["index"] == 3


def test_configs_as_dict_and_toml_path_agree(tiny, tmp_path):
    config = tmp_path / "run.toml"
    config.write_text("[output]\nmcap = false\nplot = false\n")
    a = rs.run(tiny, tmp_path / "a", config=config)
    b = rs.run(tiny, tmp_path / "b", config={"output": {"mcap": False, "plot": False}})
    assert a["outputs"] == b["outputs"] and "run.mcap" not in a["outputs"]
    for f in ["poses.csv", "odometry.csv"]:
        assert (tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes()
    assert "[output]" in rs.default_config()


def test_ctrl_c_stops_a_run_and_keeps_its_outputs(cli, tmp_path):
    """SIGINT during radar_slam.run (the GIL released, the run on a worker thread): the run
    stops after the current scan, writes every output and raises KeyboardInterrupt."""
    import json
    import signal
    import threading

    data = tmp_path / "drive"
    cli("simulate", "-o", data, "--duration", "60", "--seed", "33", "--traffic", "2")
    rows_file = tmp_path / "out" / "odometry.csv"
    done = threading.Event()

    def interrupt_once_running():
        # SIGINT as soon as the run has written a few rows (a fixed delay races a fast machine)
        while not done.is_set():
            if rows_file.exists() and rows_file.read_text().count("\n") >= 4:
                os.kill(os.getpid(), signal.SIGINT)
                return
            done.wait(0.005)

    # Python's own Ctrl-C handler, as in an interactive session (a process started in the
    # background by a script inherits SIGINT ignored, and Python then installs none)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    watcher = threading.Thread(target=interrupt_once_running, daemon=True)
    watcher.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            rs.run(data, tmp_path / "out")
    finally:
        done.set()
        watcher.join()
        signal.signal(signal.SIGINT, previous)
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["interrupted"]
    assert 1 < summary["scans_processed"] < len(rs.Dataset(data))
    odometry = rs.read_odometry_csv(tmp_path / "out" / "odometry.csv")
    assert 0 < len(odometry["x"]) < summary["scans_processed"] + 1
    for f in ("poses.csv", "run.mcap", "trajectory.png"):
        assert (tmp_path / "out" / f).stat().st_size > 0, f
