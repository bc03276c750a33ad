"""odoins from Python: odometer-aided strapdown INS in-motion alignment.

The functions take pandas DataFrames (or dicts of NumPy arrays) whose columns
follow the CSV files of the ``odoins`` command line, and run the same reader and
pipeline in Rust (``odoins::api``), without the GIL:

- ``imu``: ``t_s`` and increments ``dtheta_{x,y,z}_rad, dv_{x,y,z}_mps`` (row k
  integrates over (t_{k-1}, t_k]) or rates ``gyro_{x,y,z}_radps, acc_{x,y,z}_mps2``;
- ``odo``: ``t_s`` and ``speed_mps`` (or ``dist_m`` increments, or ``cum_dist_m``).

Columns are found by name, in any order; other numeric columns are ignored, as
are non-numeric ones (an extra CSV column is ignored too) and the DataFrame's
index. Errors name the table, the line and the field; line 1 is the header, so
row ``i`` (0-based) is line ``i + 2``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from typing import Any, Optional, Union

import numpy as np
import pandas as pd

from . import _native
from ._native import AlignmentError, InputError

__all__ = [
    "align",
    "observe",
    "simulate",
    "scenario_sensors",
    "history_columns",
    "InputError",
    "AlignmentError",
    "__version__",
]

__version__ = _native.__version__

#: The keyword options of ``align`` (those of ``observe`` are the first six):
#: the ``odoins align`` flags of the same names.
INPUT_OPTIONS = (
    "imu_axes",
    "time_column",
    "odo_speed_column",
    "wheels",
    "max_imu_gap_s",
    "max_odo_gap_s",
)
ALIGN_OPTIONS = INPUT_OPTIONS + ("initial_heading_deg", "initial_heading_sigma_deg")

Table = Union[pd.DataFrame, Mapping]
SensorsArg = Union[None, Mapping, str, "os.PathLike[str]"]


def _columns(frame: Table, name: str) -> tuple[list[tuple[str, bytes]], list[str]]:
    """The numeric columns as (name, float64 bytes), and the names skipped."""
    if isinstance(frame, pd.DataFrame):
        items = frame.items()
    elif isinstance(frame, Mapping):
        items = frame.items()
    else:
        raise TypeError(
            f"{name}: expected a pandas DataFrame or a dict of arrays, got {type(frame).__name__}"
        )
    out, skipped = [], []
    for column, values in items:
        arr = np.asarray(values)
        if arr.dtype.kind not in "biuf":
            skipped.append(str(column))
            continue
        if arr.ndim != 1:
            raise InputError(f"{name}: column `{column}` has {arr.ndim} dimensions, expected 1")
        out.append((str(column), np.ascontiguousarray(arr, dtype=np.float64).tobytes()))
    return out, skipped


def _frame(columns: list[tuple[str, bytes]]) -> pd.DataFrame:
    return pd.DataFrame(
        {n: np.frombuffer(b, dtype=np.float64).copy() for n, b in columns}
    )


def _sensors(sensors: SensorsArg) -> tuple[str, Optional[str]]:
    if sensors is None:
        return "none", None
    if isinstance(sensors, Mapping):
        return "json", json.dumps(sensors)
    if isinstance(sensors, (str, os.PathLike)):
        return "path", os.fspath(sensors)
    raise TypeError(
        f"sensors: expected None, a dict or a path to a sensors TOML, got {type(sensors).__name__}"
    )


def _options(options: dict[str, Any], allowed: tuple[str, ...], what: str) -> dict[str, Any]:
    unknown = sorted(set(options) - set(allowed))
    if unknown:
        raise TypeError(f"{what}: unknown option(s) {unknown}; known: {list(allowed)}")
    opts = {k: v for k, v in options.items() if v is not None}
    if "wheels" in opts:
        w = opts["wheels"]
        opts["wheels"] = [w] if isinstance(w, str) else [str(x) for x in w]
    for k in ("max_imu_gap_s", "max_odo_gap_s", "initial_heading_deg", "initial_heading_sigma_deg"):
        if k in opts:
            opts[k] = float(opts[k])
    return opts


def _explain_skipped(err: InputError, skipped: dict[str, list[str]]) -> InputError:
    """A missing column that was given but not numeric: say so."""
    text = str(err)
    for table, names in skipped.items():
        for n in names:
            if f"missing column `{n}`" in text:
                return InputError(f"{table}: column `{n}` is not numeric ({text})")
    return err


def _run(fn, imu: Table, odo: Table, sensors: SensorsArg, opts: dict[str, Any]):
    imu_cols, imu_skipped = _columns(imu, "imu")
    odo_cols, odo_skipped = _columns(odo, "odo")
    kind, value = _sensors(sensors)
    try:
        return fn(imu_cols, odo_cols, kind, value, **opts)
    except InputError as e:
        raise _explain_skipped(e, {"imu": imu_skipped, "odo": odo_skipped}) from None


def align(
    imu: Table, odo: Table, sensors: SensorsArg = None, **options: Any
) -> tuple[dict, pd.DataFrame]:
    """Calibrates the odometer and aligns the INS, as ``odoins align``.

    ``sensors``: None (defaults; the ``sensors_file_given`` health check then
    fails, as without ``--sensors``), a dict with the sections of a sensors TOML
    (``{"location": {...}, "noise": {...}, "columns": ..., "units": ...,
    "input": ...}``), or the path of a sensors TOML file.

    ``options``: ``imu_axes`` (e.g. ``"frd"``), ``time_column``,
    ``odo_speed_column``, ``wheels`` (list of column names), ``max_imu_gap_s``,
    ``max_odo_gap_s``, ``initial_heading_deg``, ``initial_heading_sigma_deg``:
    the CLI flags of the same names.

    Returns ``(report, history)``: the JSON report ``align --report`` writes
    (schema ``odoins-report/1``) as a dict, and the filter's history, one row per
    second, with the columns of ``history_columns()``. A run whose health is
    ``degraded`` or ``failed`` returns normally (the CLI's exit code 3): check
    ``report["health"]["status"]``. Raises ``InputError`` (bad input, the CLI's
    exit 2) or ``AlignmentError`` (the pipeline failed on valid input, exit 1).
    """
    opts = _options(options, ALIGN_OPTIONS, "align")
    report, history = _run(_native.align, imu, odo, sensors, opts)
    return json.loads(report), _frame(history)


def observe(imu: Table, odo: Table, sensors: SensorsArg = None, **options: Any) -> dict:
    """Segments, observability metrics and per-state verdicts, as
    ``odoins observe --report`` writes them (schema ``odoins-observe/1``), as a
    dict. ``sensors`` and the
    reading ``options`` (the first six of ``align``'s) as for ``align``."""
    opts = _options(options, INPUT_OPTIONS, "observe")
    return json.loads(_run(_native.observe, imu, odo, sensors, opts))


def _config(config: Union[None, str, "os.PathLike[str]"]) -> tuple[Optional[str], str]:
    """A scenario as (TOML text, name): a path (``os.PathLike``, or a ``str``
    without a newline or ``=``) is read; any other ``str`` is the TOML itself."""
    if config is None:
        return None, "config"
    if isinstance(config, os.PathLike) or (
        isinstance(config, str) and "\n" not in config and "=" not in config
    ):
        path = os.fspath(config)
        try:
            with open(path, encoding="utf-8") as f:
                return f.read(), path
        except OSError as e:
            raise InputError(f"{path}: {e.strerror}") from None
    if isinstance(config, str):
        return config, "config (TOML text)"
    raise TypeError(f"config: expected None, TOML text or a path, got {type(config).__name__}")


def simulate(
    config: Union[None, str, "os.PathLike[str]"] = None, seed: int = 1
) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    """Simulates a scenario, as ``odoins simulate``: ``(imu, odo, truth)``
    DataFrames with the columns and values of its ``imu.csv``, ``odo.csv`` and
    ``truth.csv``.

    ``config``: None (the embedded paper_table1 drive), a scenario TOML text,
    or a path to one. ``truth.attrs`` holds ``"params"`` (``truth.json``: the
    true sensor parameters), ``"sensors"`` (the data sheet to align with, as a
    dict for ``align(..., sensors=...)``) and ``"scenario_toml"``.
    """
    text, name = _config(config)
    imu, odo, truth, params, sensors, scenario = _native.simulate(text, name, int(seed))
    truth_frame = _frame(truth)
    truth_frame.attrs["params"] = json.loads(params)
    truth_frame.attrs["sensors"] = json.loads(sensors)
    truth_frame.attrs["scenario_toml"] = scenario
    return _frame(imu), _frame(odo), truth_frame


def scenario_sensors(config: Union[None, str, "os.PathLike[str]"] = None) -> dict:
    """The sensors data sheet of a scenario, as ``odoins simulate`` writes it to
    ``sensors.toml`` (a dict for ``align(..., sensors=...)``)."""
    text, name = _config(config)
    return json.loads(_native.scenario_sensors(text, name))


def history_columns() -> list[str]:
    """The columns of ``align``'s history, in order (see the crate README)."""
    return list(_native.history_columns())
