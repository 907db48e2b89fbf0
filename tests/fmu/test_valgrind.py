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


@pytest.fixture(scope="module")
def driver(tmp_path_factory) -> Path:
    exe = tmp_path_factory.mktemp("valgrind") / "driver"
    cc = find_compiler().split()
    subprocess.run([*cc, "-std=c99", "-Wall", "-Wextra", "-Werror", "-g", "-I", str(FMI_HEADER_DIR),
                    str(DRIVER), "-o", str(exe), "-ldl", "-lm"], check=True)
    return exe


@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind is not installed (apt-get install it)")
@pytest.mark.parametrize("name, input_name", [("ElectropneumaticBench", "u"), ("LoadForcePID", "F_ref"),
                                              ("SlidingModeController", "y_ref")])
def test_memcheck_clean(fmus, driver, tmp_path, name, input_name):
    md = read_model_description(str(fmus[name]))
    with zipfile.ZipFile(fmus[name]) as zf:
        lib = tmp_path / f"{name}.so"
        lib.write_bytes(zf.read(f"binaries/linux64/{name}.so"))
    n_real = sum(v.type == "Real" for v in md.modelVariables)
    input_vr = next(v.valueReference for v in md.modelVariables if v.name == input_name)
    proc = subprocess.run(
        ["valgrind", "--tool=memcheck", "--error-exitcode=99", "--leak-check=full",
         "--errors-for-leak-kinds=definite", "--track-origins=yes",
         str(driver), str(lib), md.guid, str(input_vr), str(n_real)],
        capture_output=True, text=True, timeout=300, check=False,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stdout.strip() == ("model exchange ok" if md.modelExchange else "ok")
    assert "ERROR SUMMARY: 0 errors" in proc.stderr


DRIVER3 = Path(__file__).parent / "valgrind_driver3.c"


@pytest.fixture(scope="module")
def driver3(tmp_path_factory) -> Path:
    exe = tmp_path_factory.mktemp("valgrind3") / "driver3"
    cc = find_compiler().split()
    subprocess.run([*cc, "-std=c99", "-Wall", "-Wextra", "-Werror", "-g", "-I", str(FMI_HEADER_DIR),
                    str(DRIVER3), "-o", str(exe), "-ldl", "-lm"], check=True)
    return exe


@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind is not installed (apt-get install it)")
@pytest.mark.parametrize("name, input_name", [("ElectropneumaticBench", "u"), ("LoadForcePID", "F_ref"),
                                              ("SlidingModeController", "y_ref")])
def test_memcheck_clean_fmi3(fmus3, driver3, tmp_path, name, input_name):
    """The FMI 3.0 archives' entry points (fmu_plant/c/fmi3_wrapper.c on the one core) under memcheck."""
    md = read_model_description(str(fmus3[name]))
    assert md.fmiVersion == "3.0"
    with zipfile.ZipFile(fmus3[name]) as zf:
        lib = tmp_path / f"{name}.so"
        lib.write_bytes(zf.read(f"binaries/x86_64-linux/{name}.so"))
    n_float64 = sum(v.type == "Float64" and v.causality != "independent" for v in md.modelVariables)
    assert next(v.valueReference for v in md.modelVariables if v.causality == "independent") == n_float64
    input_vr = next(v.valueReference for v in md.modelVariables if v.name == input_name)
    proc = subprocess.run(
        ["valgrind", "--tool=memcheck", "--error-exitcode=99", "--leak-check=full",
         "--errors-for-leak-kinds=definite", "--track-origins=yes",
         str(driver3), str(lib), md.guid, str(input_vr), str(n_float64)],
        capture_output=True, text=True, timeout=300, check=False,
    )
    assert proc.returncode == 0, proc.stdout[-1000:] + proc.stderr[-3000:]
    assert proc.stdout.strip() == ("model exchange ok" if md.modelExchange else "ok")
    assert "ERROR SUMMARY: 0 errors" in proc.stderr
