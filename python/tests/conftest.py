"""Shared fixtures: the repository, the `maple` binary, a third-party C plugin."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def recorded_path(variable: str, record_name: str) -> Path:
    """$variable, else the path scripts/setup_python.sh recorded in this venv's
    `record_name` file; a missing one fails the test saying what to run."""
    if variable in os.environ:
        path = Path(os.environ[variable])
    else:
        record = Path(sys.prefix) / record_name
        if not record.is_file():
            pytest.fail(f"{record} is missing: run scripts/setup_python.sh, then this venv's python")
        path = Path(record.read_text().strip())
    if not path.is_file():
        pytest.fail(f"{path} is missing: run scripts/setup_python.sh first")
    return path


@pytest.fixture(scope="session")
def maple_bin() -> Path:
    """$MAPLE_BIN, else the `maple` binary of the build scripts/setup_python.sh
    installed into this venv (its plugins are the package's)."""
    return recorded_path("MAPLE_BIN", "maple-bin")


@pytest.fixture(scope="session")
def gym_plugin() -> Path:
    """$MAPLE_GYM_PLUGIN, else the Gymnasium plugin scripts/setup_python.sh built against this venv."""
    return recorded_path("MAPLE_GYM_PLUGIN", "maple-gym-plugin")


@pytest.fixture(scope="session")
def c_plugin(tmp_path_factory) -> Path:
    """The C example plugin (CPointMass-v0), compiled like a third party would."""
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.fail("no C compiler (cc or gcc) on PATH")
    out = tmp_path_factory.mktemp("cplugin") / "point_mass_plugin.so"
    subprocess.run(
        [
            cc, "-O2", "-shared", "-fPIC", "-I", str(ROOT / "env_plugins/abi/include"),
            str(ROOT / "env_plugins/examples/c_point_mass/point_mass.c"), "-lm", "-o", str(out),
        ],
        check=True,
    )
    return out
