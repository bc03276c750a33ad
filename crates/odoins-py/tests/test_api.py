"""Errors, options, the GIL, and the README's example."""

import pathlib
import re
import threading
import time

import numpy as np
import pytest

import odoins

README = pathlib.Path(__file__).resolve().parents[1] / "README.md"


def test_a_nan_is_refused_naming_table_line_and_field(drive):
    imu, odo, truth = drive
    bad = imu.copy()
    bad.loc[5, "dtheta_y_rad"] = np.nan
    with pytest.raises(odoins.InputError) as e:
        odoins.align(bad, odo, sensors=truth.attrs["sensors"])
    # Row 5 is line 7: the header is line 1.
    assert str(e.value).startswith("imu: line 7, field `dtheta_y_rad`"), str(e.value)
    assert "odoins-api" not in str(e.value)
    assert isinstance(e.value, ValueError)


def test_a_missing_or_non_numeric_column_is_named(drive):
    imu, odo, _ = drive
    with pytest.raises(odoins.InputError, match="missing column `speed_mps`"):
        odoins.align(imu, odo.drop(columns=["speed_mps", "dist_m"]))
    texty = odo.drop(columns=["dist_m"]).astype({"speed_mps": str})
    with pytest.raises(odoins.InputError, match="column `speed_mps` is not numeric"):
        odoins.align(imu, texty)


def test_options_are_checked(drive):
    imu, odo, _ = drive
    with pytest.raises(TypeError, match="unknown option"):
        odoins.align(imu, odo, imu_axis="frd")
    with pytest.raises(odoins.InputError, match="left-handed"):
        odoins.align(imu, odo, imu_axes="rfd")
    with pytest.raises(odoins.InputError, match="initial_heading_sigma_deg"):
        odoins.align(imu, odo, initial_heading_deg=10.0, initial_heading_sigma_deg=45.0)
    with pytest.raises(odoins.InputError, match=r"sensors \(dict\).*lat_deg"):
        odoins.align(imu, odo, sensors={"location": {"lat_deg": 95.0, "lon_deg": 0.0, "height_m": 0.0}})
    with pytest.raises(odoins.InputError, match="unknown field"):
        odoins.align(imu, odo, sensors={"noise": {"gyro_arw": 0.001}})


def test_a_drive_without_a_type1_stretch_is_an_alignment_error():
    # A drive that only stands still: no TYPE1 window for the pre-calibration.
    n = 3000
    t = (np.arange(n) + 1) * 0.01
    dv_up = np.full(n, 9.806 * 0.01)
    zeros = np.zeros(n)
    imu = {"t_s": t, "dtheta_x_rad": zeros, "dtheta_y_rad": zeros, "dtheta_z_rad": zeros,
           "dv_x_mps": zeros, "dv_y_mps": zeros, "dv_z_mps": dv_up}
    odo = {"t_s": t, "speed_mps": zeros}
    with pytest.raises(odoins.AlignmentError, match="not observable"):
        odoins.align(imu, odo)


def test_the_gil_is_released_while_aligning(drive):
    imu, odo, truth = drive
    done = threading.Event()
    result = {}

    def work():
        result["r"] = odoins.align(imu, odo, sensors=truth.attrs["sensors"])
        done.set()

    worker = threading.Thread(target=work)
    ticks = 0
    t0 = time.perf_counter()
    worker.start()
    # Python bytecode runs here only while the worker does not hold the GIL.
    while not done.is_set():
        ticks += 1
        time.sleep(0.001)
    worker.join()
    elapsed = time.perf_counter() - t0
    assert "r" in result
    # Held for the whole run, the loop would tick about once; released, about
    # once a millisecond (allow for a slow machine: a tenth of that).
    assert ticks > 0.1 * elapsed * 1000, (ticks, elapsed)


def test_simulate_takes_toml_text_and_a_seed():
    text = odoins.scenario_sensors()
    assert "location" in text and "noise" in text
    a = odoins.simulate(seed=2)[0]
    b = odoins.simulate(seed=3)[0]
    assert not np.array_equal(a["dtheta_x_rad"].to_numpy(), b["dtheta_x_rad"].to_numpy())
    toml = a.attrs.get("scenario_toml") or odoins.simulate(seed=2)[2].attrs["scenario_toml"]
    again = odoins.simulate(toml, seed=2)[0]
    np.testing.assert_array_equal(again.to_numpy(), a.to_numpy())
    with pytest.raises(odoins.InputError, match="config"):
        odoins.simulate("[not a scenario]\nx = 1\n")


def readme_python_blocks():
    return re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


def test_the_readme_example_runs():
    blocks = readme_python_blocks()
    assert blocks, "the README has a python example"
    namespace = {}
    for block in blocks:
        exec(compile(block, str(README), "exec"), namespace)
