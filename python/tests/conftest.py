"""Shared fixtures: the repository, the `maple` binary, a third-party C plugin."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def maple_bin() -> Path:
    """$MAPLE_BIN, else the `maple` binary of the build scripts/setup_python.sh
    installed into this venv (its plugins are the package's)."""
    if "MAPLE_BIN" in os.environ:
        path = Path(os.environ["MAPLE_BIN"])
    else:
        record = Path(sys.prefix) / "maple-bin"
        if not record.is_file():
            pytest.fail(f"{record} is missing: run scripts/setup_python.sh, then this venv's python")
        path = Path(record.read_text().strip())
    if not path.is_file():
        pytest.fail(f"{path} is missing: run scripts/setup_python.sh first")
    return path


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
