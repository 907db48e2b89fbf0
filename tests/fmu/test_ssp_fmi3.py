"""FMI 3.0 Co-Simulation FMUs in `cosim run FILE.ssp` (cosim.execution.fmi3): the closed loop
exported with the FMI 3.0 archives runs under the C kernel and gives the FMI 2.0 export's results
bit for bit, alone and mixed with FMI 2.0 components in one system; `cosim export-ssp --fmi 3`."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description

from cosim.execution import ssp
from cosim.execution.fmi3 import FMI3Slave
from cosim.execution.master import Master
from cosim.execution.slaves import DirectFMUSlave, SlaveError
from cosim.execution.ssp import export_ssp, run_ssp

from .test_ssp import scenario

pytestmark = pytest.mark.fmu
ROOT = Path(__file__).resolve().parents[2]
NAMES = ("SlidingModeController", "LoadForcePID", "ElectropneumaticBench", "PaperReference")


def _equal(a, b) -> None:
    assert a.ok and b.ok, (a.error, b.error)
    assert sorted(a.trace) == sorted(b.trace)
    for key in a.trace:
        assert np.array_equal(a.trace[key], b.trace[key]), key
    for key in ("energy", "mean_abs_error", "std_u", "mean_alpha", "steps"):
        assert a.metrics[key] == b.metrics[key], key


@pytest.mark.parametrize("order", ["gauss-seidel", "jacobi"])
def test_the_fmi3_export_runs_as_the_fmi2_export_bit_for_bit(fmus, fmus3, tmp_path, order):
    s = scenario("continuous", sensing={"mode": "differentiator"}, master={"order": order})
    two = run_ssp(export_ssp(s, tmp_path / "two.ssp", fmus))
    three_ssp = export_ssp(s, tmp_path / "three.ssp", fmus3)
    with zipfile.ZipFile(three_ssp) as zf:
        for name in NAMES:
            assert read_model_description(zf.open(f"resources/{name}.fmu")).fmiVersion == "3.0"
    three = run_ssp(three_ssp)
    assert abs(two.trace["bench.y"]).max() > 1e-3  # the loop moved the bench
    _equal(two, three)


def test_fmi3_and_fmi2_components_mixed_in_one_system(fmus, fmus3, tmp_path):
    """The bench and the reference FMI 3.0, the controller and the load PID FMI 2.0: the same bits."""
    s = scenario("switching")
    mixed = {**fmus, "ElectropneumaticBench": fmus3["ElectropneumaticBench"],
             "PaperReference": fmus3["PaperReference"]}
    archive = export_ssp(s, tmp_path / "mixed.ssp", mixed)
    with zipfile.ZipFile(archive) as zf:
        versions = {n: read_model_description(zf.open(f"resources/{n}.fmu")).fmiVersion for n in NAMES}
    assert versions == {"SlidingModeController": "2.0", "LoadForcePID": "2.0", "ElectropneumaticBench": "3.0",
                        "PaperReference": "3.0"}
    slaves = ssp._system_master(ssp._read(archive, tmp_path / "unpacked"), archive, None, None, None, False, False,
                                False)[0].slaves
    assert [type(x).__name__ for x in slaves] == ["DirectFMUSlave", "DirectFMUSlave", "FMI3Slave", "FMI3Slave"]
    _equal(run_ssp(export_ssp(s, tmp_path / "two.ssp", fmus)), run_ssp(archive, isolate=False))


def test_the_kernel_steps_fmi3_slaves(fmus3):
    """The master hands FMI 3.0 slaves to the C kernel (the fast path), as it does FMI 2.0 ones."""
    master = Master(step=2e-4, order="gauss-seidel", settle=True)
    bench = FMI3Slave(fmus3["ElectropneumaticBench"], "bench", inputs=("u",), outputs=("y",))
    assert isinstance(bench, DirectFMUSlave)
    master.add_slave(bench)
    assert master.uses_native()


def test_an_fmi3_slave_refuses_an_fmi2_archive_and_names_its_failures(fmus, fmus3):
    with pytest.raises(SlaveError, match=r"is an FMI 2\.0 FMU, not FMI 3\.0"):
        FMI3Slave(fmus["LoadForcePID"], "pid")
    controller = FMI3Slave(fmus3["SlidingModeController"], "controller", inputs=("y",), outputs=("u",))
    controller.setup(0.0, {"type": 1, "order": 3})
    try:
        assert len(controller.get_outputs()) == 1
        with pytest.raises(SlaveError, match=r"step at t = 0 s failed.*not a multiple of the sample period"):
            controller.do_step(0.0, 3e-4)
        with pytest.raises(SlaveError, match=r"controller: fmi3SetFloat64 refused \[nan\] \(fmi3SetFloat64: refused "
                                             r"the non-finite value nan for y\.\)"):
            controller.set_inputs([float("nan")])
        with pytest.raises(SlaveError, match="no parameter"):
            controller.setup(0.0, {"nope": 1.0})
    finally:
        controller.close()


def _cosim(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "cosim", *args], capture_output=True, text=True, cwd=cwd,
                          env=env, timeout=600, check=False)


def test_cli_export_ssp_fmi3_and_run(tmp_path):
    s = tmp_path / "s.yaml"
    s.write_text(f"extends: {ROOT / 'scenarios' / 'paper' / 'switching.yaml'}\nname: s\nduration: 0.1\n")
    for fmi in ("2", "3"):
        done = _cosim("export-ssp", str(s), "--out", f"s{fmi}.ssp", "--fmi", fmi, cwd=tmp_path)
        assert done.returncode == 0, done.stderr
        done = _cosim("run", f"s{fmi}.ssp", "--out", f"r{fmi}", cwd=tmp_path)
        assert done.returncode == 0, done.stderr
    with zipfile.ZipFile(tmp_path / "s3.ssp") as zf:
        assert read_model_description(zf.open("resources/ElectropneumaticBench.fmu")).fmiVersion == "3.0"
    m2, m3 = (json.loads((tmp_path / f"r{fmi}" / "metrics.json").read_text()) for fmi in ("2", "3"))
    assert m3["status"] == "ok" and m3["steps"] == 500
    assert m2["energy"] == m3["energy"] and m2["mean_abs_error"] == m3["mean_abs_error"]
    assert (tmp_path / "r2" / "trace.csv").read_text() == (tmp_path / "r3" / "trace.csv").read_text()
    refused = _cosim("export-ssp", str(s), "--out", "x.ssp", "--fmi", "3", "--integer-enumerations", cwd=tmp_path)
    assert refused.returncode == 2 and refused.stderr.count("\n") == 1 and not (tmp_path / "x.ssp").exists()
