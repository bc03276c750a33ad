"""The Python package against the `odoins` binary on the same simulated drive:
the same estimates to 1e-12, the same observability analysis, the same files."""

import json
import math

import numpy as np
import pandas as pd

import odoins
from conftest import run_cli

TOL = 1e-12


def numbers(value, prefix=""):
    """Every number of a JSON value, by its path."""
    if isinstance(value, dict):
        for k, v in value.items():
            yield from numbers(v, f"{prefix}.{k}")
    elif isinstance(value, list):
        for i, v in enumerate(value):
            yield from numbers(v, f"{prefix}[{i}]")
    elif isinstance(value, (int, float)) and not isinstance(value, bool):
        yield prefix, float(value)


def shape(value):
    """The value with every number replaced by None: its keys, lengths and strings."""
    if isinstance(value, dict):
        return {k: shape(v) for k, v in value.items()}
    if isinstance(value, list):
        return [shape(v) for v in value]
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return None
    return value


def assert_close(got, want, what):
    g, w = dict(numbers(got)), dict(numbers(want))
    assert g.keys() == w.keys(), f"{what}: keys differ: {sorted(g.keys() ^ w.keys())}"
    assert g, f"{what}: no numbers compared"
    for path, x in w.items():
        y = g[path]
        if math.isnan(x):
            assert math.isnan(y), f"{what}{path}: {y} vs NaN"
            continue
        assert abs(y - x) <= TOL * max(1.0, abs(x)), f"{what}{path}: python {y!r} vs cli {x!r}"


def test_align_equals_the_cli_to_1e_12(cli, drive_files, aligned, tmp_path):
    report_path = tmp_path / "report.json"
    run_cli(
        cli,
        "align",
        "--imu", str(drive_files / "imu.csv"),
        "--odo", str(drive_files / "odo.csv"),
        "--sensors", str(drive_files / "sensors.toml"),
        "--report", str(report_path),
        "--quiet",
    )
    want = json.loads(report_path.read_text())
    got, history = aligned
    assert got["schema"] == want["schema"] == "odoins-report/1"
    assert got["command"] == want["command"] == "align"
    for key in ("estimates", "pre_calibration", "filter", "segments", "indistinguishable_set"):
        assert_close(got[key], want[key], key)
    assert got["observability"] == want["observability"]
    assert got["health"]["status"] == want["health"]["status"] == "ok"
    assert_close(got["health"], want["health"], "health")
    assert got["events"] == want["events"]
    for key in ("rate_hz", "samples", "duration_s", "imu_resampled", "odo_resampled", "start_mode"):
        assert got["input"][key] == want["input"][key], key
    # The estimates are not trivially equal: the filter moved k away from 1.
    k = got["estimates"]["odometer_scale_k"]
    assert abs(k - 1.0) > 1e-4 and len(history) > 0


def test_the_history_ends_at_the_reports_estimates(aligned, drive):
    report, history = aligned
    assert list(history.columns) == odoins.history_columns()
    duration = report["input"]["duration_s"]
    # One row per second of the drive.
    assert abs(len(history) - duration) <= 2, (len(history), duration)
    assert np.all(np.diff(history["t_s"]) > 0)
    last = history.iloc[-1]
    est = report["estimates"]
    assert abs(last["t_s"] - duration) < 1.0 + 1e-9
    assert abs(last["odometer_scale_k"] - est["odometer_scale_k"]) < 1e-7
    assert abs(last["alpha_z_arcmin"] - est["mounting_arcmin"]["alpha_z"]) < 1e-3
    assert abs(last["lever_arm_x_m"] - est["lever_arm_m"]["x"]) < 1e-5
    sk = est["sigma_odometer_scale_k"]
    assert abs(last["sigma_k"] - sk) < 0.01 * sk
    # σ of k shrinks as the drive goes on.
    assert history["sigma_k"].iloc[-1] < 0.1 * history["sigma_k"].iloc[0]
    # Heading in [0, 360) and near the truth at the end.
    truth = drive[2]
    err = (last["heading_deg"] - truth["heading_deg"].iloc[-1] + 180.0) % 360.0 - 180.0
    assert abs(err) < 0.1, err


def test_observe_equals_the_cli(cli, drive_files, drive, tmp_path):
    imu, odo, truth = drive
    got = odoins.observe(imu, odo, sensors=truth.attrs["sensors"])
    report_path = tmp_path / "analysis.json"
    run_cli(
        cli,
        "observe",
        "--imu", str(drive_files / "imu.csv"),
        "--odo", str(drive_files / "odo.csv"),
        "--sensors", str(drive_files / "sensors.toml"),
        "--report", str(report_path),
    )
    want = json.loads(report_path.read_text())
    assert got["schema"] == want["schema"] == "odoins-observe/1"
    assert got["command"] == want["command"] == "observe"
    # Everything but the wall-clock timings and the names of the inputs (tables
    # here, files there) is the same, number for number.
    compared = 0
    for key in sorted(want.keys() - {"timings", "input"}):
        assert shape(got[key]) == shape(want[key]), key
        if dict(numbers(want[key])):
            assert_close(got[key], want[key], key)
            compared += 1
    assert compared >= 3, "segments, indistinguishable set and analysis hold numbers"
    assert got.keys() == want.keys()
    assert got["timings"].keys() == want["timings"].keys()
    for key in want["input"].keys() - {"source"}:
        if key == "noise_estimated":
            assert_close(got["input"][key], want["input"][key], key)
        else:
            assert got["input"][key] == want["input"][key], key
    assert got["observability"] and got["segments"]


def test_simulate_equals_the_cli_files(cli, drive, tmp_path):
    run_cli(cli, "simulate", "--seed", "1", "--out", str(tmp_path), "--quiet")
    for frame, name in zip(drive, ("imu", "odo", "truth")):
        # Parsed as text, then by NumPy (correctly rounded in every pandas version).
        want = pd.read_csv(tmp_path / f"{name}.csv", dtype=str).astype(np.float64)
        assert list(frame.columns) == list(want.columns), name
        assert len(frame) == len(want) > 1000, name
        np.testing.assert_array_equal(frame.to_numpy(), want.to_numpy(), err_msg=name)
    params = json.loads((tmp_path / "truth.json").read_text())
    assert drive[2].attrs["params"] == params


def test_a_dict_of_arrays_and_a_sensors_path_give_the_same_report(drive, drive_files, aligned):
    imu, odo, _ = drive
    as_dicts = ({c: imu[c].to_numpy() for c in imu}, {c: odo[c].to_numpy() for c in odo})
    report, history = odoins.align(*as_dicts, sensors=drive_files / "sensors.toml")
    assert_close(report["estimates"], aligned[0]["estimates"], "estimates")
    pd.testing.assert_frame_equal(history, aligned[1])
