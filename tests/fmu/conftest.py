"""Fixtures of the FMU tests: the FMUs are built once per session into build/fmus."""

from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from cosim.fmus import build_all

ROOT = Path(__file__).resolve().parents[2]
INSTALL_SCRIPT = ROOT / "tools" / "install-system-deps.sh"


@pytest.fixture(scope="session")
def fmus() -> dict[str, Path]:
    """``{"ElectropneumaticBench": path, "LoadForcePID": path}``, built (or reused) once."""
    return build_all(ROOT / "build" / "fmus")


@pytest.fixture(scope="session")
def fmus3() -> dict[str, Path]:
    """The same four FMUs as FMI 3.0 archives, in build/fmus/fmi3, built (or reused) once."""
    return build_all(ROOT / "build" / "fmus", fmi=3)


@pytest.fixture(scope="session")
def bench_fmu(fmus: dict[str, Path]) -> Path:
    return fmus["ElectropneumaticBench"]


@pytest.fixture(scope="session")
def pid_fmu(fmus: dict[str, Path]) -> Path:
    return fmus["LoadForcePID"]


def _importable_in_subprocess(module: str) -> bool:
    probe = subprocess.run([sys.executable, "-c", f"import {module}"], capture_output=True, check=False)
    return probe.returncode == 0


@pytest.fixture(scope="session")
def system_deps() -> None:
    """Make libcosimpy and ecospy usable: run tools/install-system-deps.sh when they are not.

    Skips (naming the script) when a library is missing and the script cannot be run here.
    """
    for module in ("libcosimpy", "ecospy"):
        if importlib.util.find_spec(module) is None:
            pytest.skip(f"{module} is not installed (pip install '.[test]', then run {INSTALL_SCRIPT})")
    if _importable_in_subprocess("libcosimpy") and _importable_in_subprocess("ecospy"):
        ecos_bin = Path(importlib.util.find_spec("ecospy").origin).parent / "binaries"  # type: ignore[union-attr]
        if all(os.access(p, os.X_OK) for p in ecos_bin.iterdir() if p.name in ("ecos", "proxyfmu")):
            return
    if os.geteuid() != 0 or shutil.which("apt-get") is None:
        pytest.skip(f"ecospy needs libtbb12 and executable helpers: run {INSTALL_SCRIPT} as root")
    result = subprocess.run([str(INSTALL_SCRIPT)], capture_output=True, text=True, check=False)
    if result.returncode != 0:
        pytest.skip(f"{INSTALL_SCRIPT} failed: {result.stderr.strip()}")


@pytest.fixture(scope="session", autouse=True)
def _remove_unzipped_fmus():
    """Remove the folders the tests' FMI driver extracted the FMUs into."""
    yield
    from .fmi import cleanup

    cleanup()
