"""Memcheck of the FMU binaries through a small C driver (no Python under valgrind): the bench, the PID
and the controller (its restored-state checks and generated derivation included)."""

from __future__ import annotations

import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description

from fmu_plant.build import FMI_HEADER_DIR, find_compiler

pytestmark = pytest.mark.fmu
DRIVER = Path(__file__).parent / "valgrind_driver.c"
DRIVER3 = Path(__file__).parent / "valgrind_driver3.c"
CASES = [("ElectropneumaticBench", "u"), ("LoadForcePID", "F_ref"), ("SlidingModeController", "y_ref")]
needs_valgrind = pytest.mark.skipif(shutil.which("valgrind") is None,
                                    reason="valgrind is not installed (apt-get install it)")


def compiled(source: Path, folder: Path) -> Path:
    exe = folder / source.stem
    cc = find_compiler().split()
    subprocess.run([*cc, "-std=c99", "-Wall", "-Wextra", "-Werror", "-g", "-I", str(FMI_HEADER_DIR),
                    str(source), "-o", str(exe), "-ldl", "-lm"], check=True)
    return exe


@pytest.fixture(scope="module")
def driver(tmp_path_factory) -> Path:
    return compiled(DRIVER, tmp_path_factory.mktemp("valgrind"))


@pytest.fixture(scope="module")
def driver3(tmp_path_factory) -> Path:
    return compiled(DRIVER3, tmp_path_factory.mktemp("valgrind3"))


def memcheck(driver: Path, fmu: Path, platform: str, md, input_name: str, n_real: int, tmp_path: Path) -> None:
    """``driver`` on the FMU's binary under memcheck: no error, no definite leak, its whole run."""
    with zipfile.ZipFile(fmu) as zf:
        lib = tmp_path / f"{fmu.stem}.so"
        lib.write_bytes(zf.read(f"binaries/{platform}/{fmu.stem}.so"))
    input_vr = next(v.valueReference for v in md.modelVariables if v.name == input_name)
    proc = subprocess.run(
        ["valgrind", "--tool=memcheck", "--error-exitcode=99", "--leak-check=full",
         "--errors-for-leak-kinds=definite", "--track-origins=yes",
         str(driver), str(lib), md.guid, str(input_vr), str(n_real)],
        capture_output=True, text=True, timeout=300, check=False,
    )
    assert proc.returncode == 0, proc.stdout[-1000:] + proc.stderr[-3000:]
    assert proc.stdout.strip() == ("model exchange ok" if md.modelExchange else "ok")
    assert "ERROR SUMMARY: 0 errors" in proc.stderr


@needs_valgrind
@pytest.mark.parametrize("name, input_name", CASES)
def test_memcheck_clean(fmus, driver, tmp_path, name, input_name):
    md = read_model_description(str(fmus[name]))
    memcheck(driver, fmus[name], "linux64", md, input_name, sum(v.type == "Real" for v in md.modelVariables),
             tmp_path)


@needs_valgrind
@pytest.mark.parametrize("name, input_name", CASES)
def test_memcheck_clean_fmi3(fmus3, driver3, tmp_path, name, input_name):
    """The FMI 3.0 archives' entry points (fmu_plant/c/fmi3_wrapper.c on the one core) under memcheck."""
    md = read_model_description(str(fmus3[name]))
    assert md.fmiVersion == "3.0"
    n_float64 = sum(v.type == "Float64" and v.causality != "independent" for v in md.modelVariables)
    assert next(v.valueReference for v in md.modelVariables if v.causality == "independent") == n_float64
    memcheck(driver3, fmus3[name], "x86_64-linux", md, input_name, n_float64, tmp_path)
