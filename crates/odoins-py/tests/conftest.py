"""Shared fixtures: the `odoins` binary the results are compared with, and one
simulated drive aligned once per session (an alignment of the default 600 s drive
takes about a second)."""

import os
import pathlib
import subprocess

import pytest

import odoins

REPO = pathlib.Path(__file__).resolve().parents[3]


@pytest.fixture(scope="session")
def cli() -> pathlib.Path:
    """The CLI binary: $ODOINS_BIN, else the workspace's target/debug/odoins
    (built by `cargo test --workspace` / `cargo build -p odoins`)."""
    target = os.environ.get("CARGO_TARGET_DIR", str(REPO / "target"))
    path = pathlib.Path(os.environ.get("ODOINS_BIN", pathlib.Path(target) / "debug" / "odoins"))
    if not path.is_file():
        pytest.fail(f"no odoins binary at {path}: run `cargo build -p odoins` or set ODOINS_BIN")
    return path


def run_cli(cli: pathlib.Path, *args: str) -> subprocess.CompletedProcess:
    p = subprocess.run([str(cli), *args], capture_output=True, text=True, timeout=600)
    assert p.returncode in (0, 3), f"odoins {' '.join(args)}: exit {p.returncode}\n{p.stderr}"
    return p


@pytest.fixture(scope="session")
def drive():
    """The default scenario, seed 1, as DataFrames."""
    return odoins.simulate(seed=1)


@pytest.fixture(scope="session")
def drive_files(drive, tmp_path_factory):
    """The drive written as the CLI's CSV files by pandas, with its sensors TOML."""
    imu, odo, truth = drive
    d = tmp_path_factory.mktemp("drive")
    imu.to_csv(d / "imu.csv", index=False)
    odo.to_csv(d / "odo.csv", index=False)
    (d / "sensors.toml").write_text(toml_of(truth.attrs["sensors"]))
    return d


@pytest.fixture(scope="session")
def aligned(drive):
    imu, odo, truth = drive
    return odoins.align(imu, odo, sensors=truth.attrs["sensors"])


def toml_of(sections: dict) -> str:
    """A sensors dict (sections of scalars and lists) as TOML text."""
    lines = []
    for name, table in sections.items():
        if table is None:
            continue
        lines.append(f"[{name}]")
        for k, v in table.items():
            if v is None:
                continue
            if isinstance(v, str):
                lines.append(f'{k} = "{v}"')
            elif isinstance(v, list):
                lines.append(f"{k} = [" + ", ".join(f'"{x}"' for x in v) + "]")
            else:
                lines.append(f"{k} = {v!r}")
    return "\n".join(lines) + "\n"
