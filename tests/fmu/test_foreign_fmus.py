"""Issue 25's foreign FMUs: a binary that aborts, writes through NULL, exits or hangs, in any FMI
call, ends the run and not the command. Each case ran ``cosim run FILE.ssp`` into a crash with no
message and no metrics.json (rc 134/139), or a hang deaf to SIGTERM, before the supervised run
(cosim/execution/supervise.py): now one line naming the component and the call, metrics.json with
the status and the steps done, the trace's whole rows, nothing left in TMPDIR.

The FMUs are built here from tests/fmu/c/faulty_fmu.c (``y = x + t``): CI needs nothing fetched.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from cosim.execution import ssp

from . import faulty

pytestmark = pytest.mark.fmu

H, N = 1e-3, 30_000  # 30 s in steps of 1 ms: three of the master's chunks of 10 000 steps
FAULT_STEP = 25_000  # in the third chunk: the first two are in the trace
FAULTS = {"none": 0, "instantiate": 1, "step_segv": 2, "step_hang": 3, "terminate": 4, "free": 5, "step_exit": 6,
          "nan": 11, "step_exit0": 20}


def build_fmu(folder: Path, fault: str) -> Path:
    return faulty.build(folder / f"{fault}.fmu", FAULTS[fault], FAULT_STEP)


@pytest.fixture(scope="module")
def archives(tmp_path_factory) -> dict[str, Path]:
    """For each fault, a system of two: ``good`` (no fault) feeding ``faulty`` (that fault)."""
    if shutil.which("gcc") is None:
        pytest.skip("no C compiler")
    folder = tmp_path_factory.mktemp("faulty")
    good = build_fmu(folder, "none")
    out = {}
    for fault in FAULTS:
        fmu = build_fmu(folder, fault)
        comps = [ssp.Component("good", good), ssp.Component("faulty", fmu)]
        text = ssp.ssd_text(f"faulty-{fault}", comps, [("good", "y", "faulty", "x")], N * H, H, "gauss-seidel")
        archive = folder / f"{fault}.ssp"
        with zipfile.ZipFile(archive, "w") as zf:
            zf.writestr("SystemStructure.ssd", text.replace(f"resources/{fmu.name}", "resources/faulty.fmu")
                        .replace(f"resources/{good.name}", "resources/good.fmu"))
            zf.write(good, "resources/good.fmu")
            zf.write(fmu, "resources/faulty.fmu")
        out[fault] = archive
    return out


def start(archive: Path, tmp_path: Path, *extra: str) -> tuple[subprocess.Popen, Path]:
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    env = {**os.environ, "TMPDIR": str(tmp)}
    proc = subprocess.Popen([sys.executable, "-m", "cosim", "run", str(archive), "--out", "out", *extra],
                            cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    return proc, tmp


def finished(proc: subprocess.Popen, tmp: Path, timeout: float = 120) -> tuple[int, str]:
    _, stderr = proc.communicate(timeout=timeout)
    assert list(tmp.iterdir()) == [], "the run left temporary files"
    assert "Traceback" not in stderr, stderr
    return proc.returncode, stderr


def trace_rows(folder: Path) -> np.ndarray:
    text = (folder / "trace.csv").read_text()
    assert text.startswith("time,good.y,faulty.y\n") and text.endswith("\n")
    data = np.array([[float(v) for v in line.split(",")] for line in text.splitlines()[1:]]).reshape(-1, 3)
    # every row whole: good.y = t_k (y = x + t with x = 0), faulty.y = good.y(t_{k-1}) + t_k
    if len(data):
        k = np.arange(len(data))
        np.testing.assert_allclose(data[:, 0], k * H, rtol=0, atol=1e-9)
        np.testing.assert_allclose(data[:, 1], k * H, rtol=0, atol=1e-9)
    return data


@pytest.mark.parametrize(("fault", "call", "when"), [
    ("instantiate", "faulty: loading its binary (fmi2Instantiate) crashed", "SIGABRT"),
    ("step_segv", f"faulty: fmi2DoStep crashed at t = {FAULT_STEP * H:g} s", "SIGSEGV"),
    ("step_exit", f"faulty: fmi2DoStep crashed at t = {FAULT_STEP * H:g} s", "exit code 3"),
    # exit(0): the child left cleanly without its result, a traceback before (the adversarial pass)
    ("step_exit0", f"faulty: fmi2DoStep crashed at t = {FAULT_STEP * H:g} s", "exit code 0"),
])
def test_a_crash_while_running_is_one_line_and_keeps_the_whole_rows(archives, tmp_path, fault, call, when):
    proc, tmp = start(archives[fault], tmp_path)
    rc, stderr = finished(proc, tmp)
    assert rc == 1, stderr
    lines = [ln for ln in stderr.splitlines() if ln.startswith("cosim:")]
    assert len(lines) == 1 and call in lines[0] and when in lines[0], stderr
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert metrics["status"] == "failed" and call in metrics["error"]
    rows = trace_rows(tmp_path / "out")
    assert metrics["steps"] == len(rows)
    if fault != "instantiate":  # the chunks before the faulty one were written
        assert 10_000 <= len(rows) <= FAULT_STEP
        assert metrics["stopped_while"] == "stepping"
    else:
        assert len(rows) == 0 and metrics["stopped_while"] == "setting up"


@pytest.mark.parametrize("fault", ["terminate", "free"])
def test_a_crash_after_the_last_step_keeps_the_finished_run(archives, tmp_path, fault):
    call = {"terminate": "fmi2Terminate", "free": "fmi2FreeInstance"}[fault]
    proc, tmp = start(archives[fault], tmp_path)
    rc, stderr = finished(proc, tmp)
    assert rc == 0, stderr
    assert f"warning: after the run, faulty: {call} crashed" in stderr
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert metrics["status"] == "ok" and metrics["steps"] == N
    assert any(call in w for w in metrics["warnings"])
    assert len(trace_rows(tmp_path / "out")) == N + 1


def test_sigterm_ends_an_fmu_that_hangs_within_seconds(archives, tmp_path):
    proc, tmp = start(archives["step_hang"], tmp_path)
    metrics_file = tmp_path / "out" / "metrics.json"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:  # past its first chunks (20 000 rows): hanging in the third
        parts = list((tmp_path / "out").glob(".*.part")) if metrics_file.exists() else []
        if any(p.stat().st_size > 20_000 * 10 for p in parts if p.exists()):
            break
        time.sleep(0.1)
    time.sleep(0.5)
    sent = time.monotonic()
    proc.send_signal(signal.SIGTERM)
    rc, stderr = finished(proc, tmp, timeout=30)
    assert time.monotonic() - sent < 10
    assert rc == 128 + signal.SIGTERM, stderr
    assert "interrupted by SIGTERM: faulty: fmi2DoStep did not return at t = 25 s" in stderr
    metrics = json.loads(metrics_file.read_text())
    assert metrics["status"] == "interrupted"
    assert metrics["steps"] == len(trace_rows(tmp_path / "out")) >= 10_000


def test_the_fmus_run_in_this_process_when_asked(archives, tmp_path):
    """``--in-process`` (for a debugger) gives the same trace; ``isolated`` says which ran."""
    runs = {}
    for flag in ((), ("--in-process",)):
        folder = tmp_path / ("in" if flag else "out")
        folder.mkdir()
        proc, tmp = start(archives["none"], folder, *flag)
        rc, stderr = finished(proc, tmp)
        assert rc == 0, stderr
        runs[bool(flag)] = (json.loads((folder / "out" / "metrics.json").read_text()),
                            (folder / "out" / "trace.csv").read_bytes())
    assert runs[False][0]["isolated"] is True and runs[True][0]["isolated"] is False
    assert runs[False][1] == runs[True][1]


def test_an_output_that_is_not_a_number_at_fmi2ok_is_not_reported_as_fine(archives, tmp_path):
    """y = NaN from step 25 000 on, each step fmi2OK: the run ends, with a warning naming the signal
    and when (it ended ok without a word)."""
    proc, tmp = start(archives["nan"], tmp_path)
    rc, stderr = finished(proc, tmp)
    assert rc == 0, stderr
    assert f"warning: faulty.y is not a finite number from t = {FAULT_STEP * H + H:.9g} s (nan)" in stderr, stderr
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert any(w.startswith("faulty.y is not a finite number") for w in metrics["warnings"])
    assert not any(w.startswith("good.y") for w in metrics["warnings"])

