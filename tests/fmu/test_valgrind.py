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
