"""The closed loop as FMUs and SSP: PaperReference.fmu, SlidingModeController.fmu, export-ssp, run FILE.ssp.

The proofs: the exported SSP is valid SSP 1.0 (FMPy's schemas); `cosim run FILE.ssp` equals the
native scenario run bit for bit (Gauss-Seidel and Jacobi, ideal and differentiated sensing); the
controller FMU's declared direct feedthrough is the one it has; libcosimpy runs the paper's SSP
as this master does under libcosim's step semantics, and FMPy runs it too; the FMU Compliance
Checker finds nothing in the four FMUs.
"""

from __future__ import annotations

import csv
import json
import math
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
from fmpy.fmi1 import FMICallException

from controller import reference as refs
from controller.fmus import MEASURED, REFERENCE
from cosim import scenario as sc
from cosim.execution import ssp
from cosim.execution.run import run_scenario
from cosim.execution.ssp import SSPError, export_ssp, run_ssp

from .fmi import Instance

pytestmark = pytest.mark.fmu
ROOT = Path(__file__).resolve().parents[2]
SCRIPTS = Path(__file__).parent / "scripts"
SCHEMA = Path(__import__("fmpy").__file__).parent / "ssp" / "schema" / "SystemStructureDescription.xsd"
H = 2e-4
LIBCOSIM_ORDER = ["bench", "controller", "load_pid", "reference"]


def scenario(name: str = "switching", duration: float = 0.4, **changes) -> sc.Scenario:
    """A paper scenario with noise-free sensors, short (the paper's noise, which the controller FMU
    draws from the native run's generator, is compared in ``test_the_paper_run_with_its_noise``)."""
    data = sc.load(ROOT / "scenarios" / "paper" / f"{name}.yaml").resolved()
    data["sensing"] = {**data["sensing"], "y_noise": 0.0, "y_quant": 0.0, "p_noise": 0.0}
    for key, value in changes.items():
        data[key] = {**data[key], **value} if isinstance(value, dict) else value
    return sc.from_data({**data, "duration": duration}, source="test")


@pytest.fixture(scope="module")
def exported(fmus, tmp_path_factory) -> Path:
    return export_ssp(scenario(), tmp_path_factory.mktemp("ssp") / "switching.ssp", fmus)


# -- the two new FMUs ------------------------------------------------------------------------


def test_fmpy_validate_finds_no_problem(fmus):
    from fmpy.validation import validate_fmu

    for name in ("PaperReference", "SlidingModeController"):
        assert validate_fmu(str(fmus[name])) == [], name


def test_paper_reference_fmu_equals_the_masters_reference_bit_for_bit(fmus):
    inst = Instance(fmus["PaperReference"])
    h = 0.01
    rows = []
    for _ in range(6000):  # 60 s: the three segments and both jumps
        rows.append(inst.get(*REFERENCE, "F_ref"))
        inst.step(h)
    got = np.array(rows).T
    t = np.arange(6000) * h
    assert np.array_equal(got[:4], refs.paper_position_reference().evaluate(t, 3))
    assert np.array_equal(got[4], refs.sine_reference(500.0, 0.17).evaluate(t, 0)[0])


def test_controller_refuses_a_step_that_is_not_a_multiple_of_ts(fmus):
    inst = Instance(fmus["SlidingModeController"], params={"Ts": H})
    with pytest.raises(FMICallException):
        inst.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=1.5 * H)
    assert any("not a multiple of the sample period Ts" in e for e in inst.errors())
    inst.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=3 * H)  # three samples: accepted


def _outputs(inst: Instance) -> np.ndarray:
    return inst.get("u", "alpha", "sigma", "sigma_dot", "v_hat", "a_hat")


def test_a_step_of_n_samples_is_n_samples_with_the_inputs_held(fmus):
    inputs = {"y": 1e-3, "v": 0.01, "a": 0.1, "p_P": 5.3e5, "p_N": 5.2e5, "y_ref": 2e-3, "dy_ref": 0.01}
    one, two = (Instance(fmus["SlidingModeController"], params={"type": 3}) for _ in range(2))
    for inst in (one, two):
        inst.set(**inputs)
    for _ in range(4):
        one.step(H)
    two.step(4 * H)
    assert np.array_equal(_outputs(one), _outputs(two))


def test_declared_direct_feedthrough_is_the_observed_one(fmus):
    """Perturb each input at t = 0 (both sensing chains, the continuous law): the outputs that
    change are exactly those whose ModelStructure lists the input."""
    from fmpy import read_model_description

    md = read_model_description(str(fmus["SlidingModeController"]))
    declared = {u.variable.name: {d.name for d in u.dependencies} for u in md.outputs}
    base = {"y": 1e-3, "v": 0.02, "a": 0.3, "p_P": 5.3e5, "p_N": 5.2e5, "y_ref": 2e-3, "dy_ref": 0.01,
            "ddy_ref": 0.1, "dddy_ref": 1.0}
    observed: dict[str, set[str]] = {n: set() for n in declared}
    for law in (2, 3):  # switching: alpha from the bands; continuous: alpha a state
        for sensing in (0, 1):
            inst = Instance(fmus["SlidingModeController"], params={"sensing": sensing, "type": law,
                                                                    "eps_s": 1.0, "eps_sd": 10.0})
            inst.set(**base)
            before = _outputs(inst)
            for name in (*MEASURED, *REFERENCE):
                inst.set(**{name: base[name] * 1.5})
                after = _outputs(inst)
                inst.set(**{name: base[name]})
                for out, b, a in zip(("u", "alpha", "sigma", "sigma_dot", "v_hat", "a_hat"), before, after,
                                     strict=True):
                    if a != b:
                        observed[out].add(name)
    assert {k: sorted(v) for k, v in observed.items() if k != "alpha"} == \
        {k: sorted(v) for k, v in declared.items() if k != "alpha"}
    assert observed["alpha"] <= declared["alpha"]  # eq. (9)'s bands: a jump needs a crossing


def test_noise_is_drawn_from_the_seed(fmus):
    def run(seed: int) -> np.ndarray:
        inst = Instance(fmus["SlidingModeController"], params={"seed": seed, "y_noise": 1e-5, "p_noise": 100.0})
        inst.set(p_P=5.3e5, p_N=5.2e5)
        rows = []
        for _ in range(200):
            inst.step(H)
            rows.append(_outputs(inst))
        return np.array(rows)

    a, b, c = run(1), run(1), run(2)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
    assert np.all(np.isfinite(a))


def test_an_enumeration_outside_its_items_is_refused(fmus):
    inst = Instance(fmus["SlidingModeController"], initialize=False)
    with pytest.raises(FMICallException):
        inst.set(type=4)
    assert any("type = 4 is outside its allowed range 0..3" in e for e in inst.errors())


# -- the SSP ---------------------------------------------------------------------------------


def test_exported_ssp_is_valid_ssp_1_0(exported):
    from lxml import etree

    with zipfile.ZipFile(exported) as zf:
        names = set(zf.namelist())
        ssd = etree.fromstring(zf.read("SystemStructure.ssd"))
    assert {f"resources/{n}.fmu" for n in ("SlidingModeController", "LoadForcePID", "ElectropneumaticBench",
                                            "PaperReference")} <= names
    schema = etree.XMLSchema(file=str(SCHEMA))
    assert schema.validate(ssd), schema.error_log
    ns = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription"}
    assert [c.get("name") for c in ssd.iterfind(".//ssd:Component", ns)] == \
        ["controller", "load_pid", "bench", "reference"]
    assert len(ssd.findall(".//ssd:Connection", ns)) == 13


@pytest.mark.parametrize("order", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("sensing", ["ideal", "differentiator"])
def test_ssp_run_equals_the_native_run_bit_for_bit(fmus, tmp_path, order, sensing):
    s = scenario("continuous", sensing={"mode": sensing}, master={"order": order})
    native = run_scenario(s, plots=False)
    ssp = run_ssp(export_ssp(s, tmp_path / "x.ssp", fmus))
    n = native.trace["y"].size
    assert ssp.ok and n == s.n_steps
    assert np.array_equal(native.trace["y"], ssp.trace["bench.y"][:n])
    assert np.array_equal(native.trace["F_ext"], ssp.trace["bench.F_ext"][:n])
    shift = 1 if order == "gauss-seidel" else 0  # a Gauss-Seidel row holds the command of the step before
    assert np.array_equal(native.trace["u"], ssp.trace["controller.u"][shift:n + shift])
    for key in ("energy", "mean_abs_error", "std_u", "mean_alpha"):
        assert native.metrics[key] == ssp.metrics[key], key


def test_the_exported_system_steps_in_its_file_order_on_the_c_kernel(exported, tmp_path):
    """The export keeps its order (its controller samples and holds, which no ModelStructure says;
    docs/model.md §5) and every signal is Real: trace.csv, and the C kernel steps it."""
    system = ssp._read(exported, tmp_path)
    master, _, details = ssp._system_master(system, exported, None, None, None, False, False, False)
    assert master.uses_native() and master.again == ()
    assert system.sequence == "file" and details["sequence"] == ["controller", "load_pid", "bench", "reference"]
    assert details["sequence_from"] == "file" and set(details["types"].values()) == {"Real"}
    graph = ssp._system_master(system, exported, None, None, None, False, False, False, "graph")[2]
    assert graph["sequence"] == ["reference", "bench", "controller", "load_pid"]  # what the graph alone gives
    result = run_ssp(exported, tmp_path / "out")
    assert result.metrics["trace"] == "trace.csv" and "types" not in result.metrics
    assert result.metrics["step_from"] == "the master annotation"


@pytest.mark.slow
def test_the_paper_run_with_its_noise_equals_its_ssp_export_bit_for_bit(fmus, tmp_path):
    """The shipped paper switching scenario, 60 s with its sensor noise: the controller FMU and the
    native run draw from one generator (docs/model.md §5.1), so the export gives the run's bits."""
    s = sc.load(ROOT / "scenarios" / "paper" / "switching.yaml")
    assert s.sensing.y_noise > 0 and s.sensing.p_noise > 0
    native = run_scenario(s, plots=False)
    ssp = run_ssp(export_ssp(s, tmp_path / "paper.ssp", fmus))
    n = native.trace["y"].size
    assert ssp.ok and n == s.n_steps == 300_000
    assert np.array_equal(native.trace["y"], ssp.trace["bench.y"][:n])
    assert np.array_equal(native.trace["u"], ssp.trace["controller.u"][1:n + 1])
    for key in ("energy", "mean_abs_error", "std_u", "mean_alpha"):
        assert native.metrics[key] == ssp.metrics[key], key


def _documented_fmpy_call() -> str:
    """The code block of docs/model.md that runs an exported archive in FMPy with its bindings."""
    text = (ROOT / "docs" / "model.md").read_text()
    start = text.index("# FMPy: simulate an exported archive with the scenario's parameters")
    return text[start:text.index("```", start)]


def test_the_documented_fmpy_call_applies_the_archives_bindings(fmus, tmp_path, monkeypatch):
    import fmpy.ssp.simulation as fmpy_ssp

    s = scenario("switching", duration=0.02)
    path = export_ssp(s, tmp_path / "switching.ssp", fmus)
    applied = []
    real = fmpy_ssp.set_value
    monkeypatch.setattr(fmpy_ssp, "set_value", lambda c, name, value: (applied.append((c.name, name, value)),
                                                                       real(c, name, value))[1])
    code = _documented_fmpy_call().replace("stop_time=1.0", "stop_time=0.02")
    namespace: dict = {}
    monkeypatch.chdir(tmp_path)
    exec(code, namespace)
    bound = {(p.name.partition(".")[0], p.name.partition(".")[2]): p.value
             for p in namespace["bindings"]("switching.ssp").parameters}
    assert {("bench", "phi_scale"), ("bench", "F_c"), ("controller", "y_noise")} <= set(bound)
    bench_values = {name: float(v) for c, name, v in applied if c == "bench" and name in ("phi_scale", "F_c")}
    assert bench_values == {"phi_scale": s.bench["phi_scale"], "F_c": s.bench["F_c"]}
    assert {(c, name) for c, name, _ in applied} >= set(bound)  # every binding reached its FMU
    # and it matters: with FMPy's defaults the bench is another one
    plain = fmpy_ssp.simulate_ssp(str(path), stop_time=0.02, step_size=H)
    assert not np.array_equal(plain["bench.y"], namespace["result"]["bench.y"])


@pytest.mark.parametrize("changes", [
    {"sensing": {"mode": "linear", "w_f": 500.0}},
    {"sensing": {"mode": "differentiator", "order": 3, "filter": 2}},
    {"controller": {"delay_samples": 1}},
], ids=["linear-filter", "order-3-filter-2", "delay"])
def test_ssp_run_equals_the_native_run_with_every_sensing_chain(fmus, tmp_path, changes):
    s = scenario("switching", **changes)
    native = run_scenario(s, plots=False)
    ssp = run_ssp(export_ssp(s, tmp_path / "x.ssp", fmus))
    n = native.trace["y"].size
    assert np.array_equal(native.trace["y"], ssp.trace["bench.y"][:n])
    assert np.array_equal(native.trace["v_hat"], ssp.trace["controller.v_hat"][1:n + 1])
    assert native.metrics["energy"] == ssp.metrics["energy"]


def _cosim(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "cosim", *args], capture_output=True, text=True, cwd=cwd,
                          env=env, timeout=300, check=False)


@pytest.mark.slow
def test_cli_export_and_run(tmp_path):
    s = tmp_path / "s.yaml"
    s.write_text(f"extends: {ROOT / 'scenarios' / 'paper' / 'switching.yaml'}\nname: s\nduration: 0.2\n")
    assert _cosim("export-ssp", str(s), "--out", "s.ssp", cwd=tmp_path).returncode == 0
    done = _cosim("run", "s.ssp", "--out", "r", "--order", "jacobi", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    metrics = json.loads((tmp_path / "r" / "metrics.json").read_text())
    assert metrics["status"] == "ok" and metrics["steps"] == 1000 and metrics["order"] == "jacobi"
    header = (tmp_path / "r" / "trace.csv").read_text().splitlines()[0].split(",")
    assert {"time", "bench.y", "controller.u", "reference.F_ref", "load_pid.u_load"} <= set(header)
    failed = _cosim("run", "s.ssp", "--out", "r2", "--duration", "0.0006", "--step", "3e-4", cwd=tmp_path)
    assert failed.returncode == 1
    assert "controller: fmi2DoStep failed" in failed.stderr and "not a multiple" in failed.stderr
    missing = _cosim("run", "none.ssp", cwd=tmp_path)
    assert missing.returncode == 2 and missing.stderr.count("\n") == 1 and "none.ssp" in missing.stderr
    lc = _cosim("export-ssp", str(s), "--out", "lc.ssp", "--component-order", "bench,controller,load_pid,reference",
                "--integer-enumerations", cwd=tmp_path)
    assert lc.returncode == 0, lc.stderr
    done = _cosim("run", "lc.ssp", "--out", "r3", "--order", "jacobi", "--exchange-in-initialization",
                  "--nanosecond-grid", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    metrics = json.loads((tmp_path / "r3" / "metrics.json").read_text())
    assert metrics["components"][0] == "bench" and metrics["exchange_in_initialization"] and metrics["nanosecond_grid"]
    wrong = _cosim("export-ssp", str(s), "--out", "w.ssp", "--component-order", "bench,controller", cwd=tmp_path)
    assert wrong.returncode == 2 and wrong.stderr.count("\n") == 1 and "component_order must name" in wrong.stderr
    yaml_run = _cosim("run", str(s), "--nanosecond-grid", cwd=tmp_path)
    assert yaml_run.returncode == 2 and yaml_run.stderr.count("\n") == 1 and "apply to an .ssp file" in yaml_run.stderr
    other = tmp_path / "sine.yaml"
    other.write_text(f"extends: {s}\nname: sine\nreference: {{kind: sine}}\n")
    refused = _cosim("export-ssp", str(other), "--out", "x.ssp", cwd=tmp_path)
    assert refused.returncode == 2 and "reference.kind" in refused.stderr and not (tmp_path / "x.ssp").exists()


def test_a_broken_ssd_is_one_line(tmp_path):
    bad = tmp_path / "bad.ssp"
    with zipfile.ZipFile(bad, "w") as zf:
        zf.writestr("SystemStructure.ssd", "<ssd:SystemStructureDescription")
    done = _cosim("run", str(bad), cwd=tmp_path)
    assert done.returncode == 2 and "SystemStructure.ssd: not XML" in done.stderr and "Traceback" not in done.stderr


def test_archives_that_cannot_run_or_be_written_are_one_line_naming_them(exported, fmus, tmp_path, monkeypatch):
    with pytest.raises(SSPError, match="the duration must be finite"):
        run_ssp(exported, duration=math.inf)
    missing = tmp_path / "missing.ssp"  # the bench's FMU left out of the archive
    with zipfile.ZipFile(exported) as src, zipfile.ZipFile(missing, "w") as dst:
        for info in src.infolist():
            if info.filename != "resources/ElectropneumaticBench.fmu":
                dst.writestr(info, src.read(info))
    with pytest.raises(SSPError, match=r"missing\.ssp: SystemStructure\.ssd: component 'bench'"):
        run_ssp(missing)
    monkeypatch.setattr(ssp, "MAX_UNPACKED_BYTES", 1000)  # a zip bomb, without making one
    with pytest.raises(SSPError, match=r"unpacks to .* more than"):
        run_ssp(exported)
    monkeypatch.undo()
    (tmp_path / "taken.ssp").mkdir()
    with pytest.raises(SSPError, match=r"--out .*taken\.ssp: cannot write the archive"):
        export_ssp(scenario(), tmp_path / "taken.ssp", fmus)
    assert not list(tmp_path.glob(".*.part"))


def _start_cosim(args: list[str], tmp_path: Path, hold: str | None = None) -> tuple[subprocess.Popen, Path]:
    """``python -m cosim args`` in the background, stderr into a file (returned)."""
    err = tmp_path / f"stderr-{len(list(tmp_path.glob('stderr-*')))}.txt"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    env.pop("COSIM_TEST_HOLD", None)
    if hold:
        env["COSIM_TEST_HOLD"] = hold
    with err.open("w") as f:
        proc = subprocess.Popen([sys.executable, "-m", "cosim", *args], stdout=subprocess.DEVNULL, stderr=f,
                                env=env, cwd=tmp_path)
    return proc, err


def _wait_until(condition, timeout: float = 120.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.02)


def _whole_rows(trace: Path) -> tuple[list[str], list[list[str]]]:
    """The trace's header and rows, each row checked to be whole (every column a number)."""
    with trace.open(newline="") as f:
        header, *rows = list(csv.reader(f))
    for row in rows:
        assert len(row) == len(header), row
        assert all(math.isfinite(float(x)) or x == "nan" for x in row)  # float() refuses a number cut short
    return header, rows


def test_a_second_ssp_run_into_a_folder_in_use_is_refused_in_one_line(exported, tmp_path):
    out = tmp_path / "run"
    first, err = _start_cosim(["run", str(exported), "--out", str(out)], tmp_path, hold="setup")
    _wait_until(lambda: "test hold at setup" in err.read_text())
    second = _cosim("run", str(exported), "--out", str(out), cwd=tmp_path)
    assert second.returncode == 1, second.stderr  # the exit code of a scenario run into a folder in use
    lines = second.stderr.splitlines()
    assert len(lines) == 1 and "another run is writing into this folder" in lines[0], lines
    assert "Traceback" not in second.stderr
    first.send_signal(signal.SIGTERM)
    assert first.wait(timeout=120) == 128 + signal.SIGTERM
    metrics = json.loads((out / "metrics.json").read_text())  # the first run's, untouched by the second
    assert metrics["status"] == "interrupted" and metrics["steps"] == 0
    assert [p.name for p in out.iterdir() if p.name.startswith(".")] == []
    again = _cosim("run", str(exported), "--out", str(out), cwd=tmp_path)  # the folder is free again
    assert again.returncode == 0, again.stderr
    assert json.loads((out / "metrics.json").read_text())["status"] == "ok"


def test_sigterm_during_an_ssp_run_keeps_whole_rows_and_says_interrupted(exported, tmp_path):
    out = tmp_path / "run"
    proc, err = _start_cosim(["run", str(exported), "--out", str(out), "--duration", "60"], tmp_path)
    _wait_until(lambda: any(p.stat().st_size > 200_000 for p in out.glob(".trace.csv.*.part")))
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=120) == 128 + signal.SIGTERM
    lines = err.read_text().splitlines()
    assert len(lines) == 1 and "interrupted by SIGTERM" in lines[0], lines
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "interrupted" and metrics["stopped_while"] == "stepping"
    assert 0 < metrics["steps"] < metrics["steps_planned"] == 300_000
    header, rows = _whole_rows(out / "trace.csv")
    assert header[0] == "time" and len(rows) == metrics["steps"]  # no row past the last step done
    assert metrics["files"] == ["trace.csv", "metrics.json"]
    assert [p.name for p in out.iterdir() if p.name.startswith(".")] == []  # no .part, no lock


def test_a_signal_after_the_last_step_keeps_the_finished_ssp_run(exported, tmp_path):
    out = tmp_path / "run"
    proc, err = _start_cosim(["run", str(exported), "--out", str(out)], tmp_path, hold="trace")
    _wait_until(lambda: "test hold at trace" in err.read_text())
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=120) == 128 + signal.SIGINT
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "interrupted" and metrics["stopped_while"] == "writing the trace"
    assert metrics["steps"] == metrics["steps_planned"] == 2000 and "all 2000 steps are in it" in metrics["error"]
    _, rows = _whole_rows(out / "trace.csv")
    assert len(rows) == 2001  # t_0 .. t_N: the finished run's every point
    assert math.isfinite(metrics["energy"]) and metrics["energy"] > 0
    assert [p.name for p in out.iterdir() if p.name.startswith(".")] == []


def test_a_full_disk_during_an_ssp_run_keeps_whole_rows_and_their_metrics(exported, tmp_path):
    """Issue 25: the paper metrics of the rows the file kept (they were omitted), one line, exit 1."""
    from tests.cosim.test_reliability import in_namespace, namespace_with_tmpfs

    namespace_with_tmpfs()
    mount = tmp_path / "disk"
    script = (f"{sys.executable} -m cosim run {exported} --duration 60 --out {mount}/run 2> {tmp_path}/err; "
              f"echo $? > {tmp_path}/rc; cp -a {mount}/run {tmp_path}/kept")
    proc = in_namespace(script, mount, "size=16m", tmp_path)  # a chunk of 10 000 rows is about 5 MB
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "rc").read_text().strip() == "1"
    err = (tmp_path / "err").read_text()
    assert "Traceback" not in err and len(err.splitlines()) == 1 and "No space left on device" in err, err
    metrics = json.loads((tmp_path / "kept" / "metrics.json").read_text())
    assert metrics["status"] == "failed" and metrics["stopped_while"] == "writing the trace"
    _, rows = _whole_rows(tmp_path / "kept" / "trace.csv")
    assert 10_000 <= metrics["steps"] == len(rows) < 300_000
    # the metrics are those of the rows in the file: recomputed from the native run's first steps
    native = run_scenario(scenario(duration=metrics["steps"] * 2e-4), None)
    assert metrics["energy"] == native.metrics["energy"]
    assert metrics["max_abs_error"] == native.metrics["max_abs_error"]


def test_an_ssp_run_streams_the_trace_it_keeps_in_memory(exported, tmp_path):
    """The trace file holds the in-memory trace's every row, t_0 .. t_N, at full precision."""
    kept = run_ssp(exported, tmp_path / "a")
    streamed = run_ssp(exported, tmp_path / "b", keep_trace=False)
    assert kept.ok and streamed.ok and streamed.trace["time"].size == 0
    assert (tmp_path / "a" / "trace.csv").read_bytes() == (tmp_path / "b" / "trace.csv").read_bytes()
    header, rows = _whole_rows(tmp_path / "a" / "trace.csv")
    assert len(rows) == kept.metrics["steps"] + 1 == kept.trace["time"].size
    data = np.array(rows, dtype=float)
    for j, name in enumerate(header):
        assert np.array_equal(data[:, j], kept.trace[name]), name
    assert {k: v for k, v in kept.metrics.items() if k != "wall_s"} == json.loads(
        (tmp_path / "b" / "metrics.json").read_text())


# -- other tools -----------------------------------------------------------------------------


def test_exchange_in_initialization_changes_only_an_fmu_whose_start_depends_on_its_inputs(fmus, tmp_path):
    """With the inputs set in initialisation mode the bench's valve opening starts from the first
    command (its start value is w(u), docs/model.md §2): the nominal bench has no valve lag, so
    the run is the native one bit for bit; the paper bench's lagged valve starts elsewhere."""
    nominal = scenario("nominal-switching")
    assert nominal.bench["tau_valve"] == 0.0
    native = run_scenario(nominal, plots=False)
    exchanged = run_ssp(export_ssp(nominal, tmp_path / "n.ssp", fmus), exchange_in_initialization=True)
    n = native.trace["y"].size
    assert exchanged.metrics["exchange_in_initialization"] is True
    assert np.array_equal(native.trace["y"], exchanged.trace["bench.y"][:n])
    assert np.array_equal(native.trace["u"], exchanged.trace["controller.u"][1:n + 1])
    assert native.metrics["energy"] == exchanged.metrics["energy"]
    paper = export_ssp(scenario("switching"), tmp_path / "p.ssp", fmus)
    after, during = (run_ssp(paper, exchange_in_initialization=x).trace["bench.y"] for x in (False, True))
    assert after[0] == during[0] and np.max(np.abs(after - during)) > 1e-6


def test_the_nanosecond_grid_is_libcosims_time_arithmetic(fmus, tmp_path):
    """Communication points k*h_ns/1e9 and step sizes t_{k+1} - t_k: the trace's times are those
    points, and the run differs from the one on t_k = k*h only in the last bits."""
    path = export_ssp(scenario("nominal-switching", duration=0.2), tmp_path / "g.ssp", fmus)
    grid, plain = run_ssp(path, nanosecond_grid=True), run_ssp(path)
    k = np.arange(1001)
    assert np.array_equal(grid.trace["time"], k * 200_000 / 1e9)
    assert grid.metrics["nanosecond_grid"] is True
    assert not np.array_equal(grid.trace["bench.y"], plain.trace["bench.y"])
    assert np.max(np.abs(grid.trace["bench.y"] - plain.trace["bench.y"])) < 1e-12


def _libcosimpy_y(path: Path, duration: float) -> np.ndarray:
    """``bench.y`` at every communication point of libcosimpy's run of the archive ``path``."""
    folder = path.with_suffix("")
    zipfile.ZipFile(path).extractall(folder)
    proc = subprocess.run([sys.executable, str(SCRIPTS / "run_ssp_libcosimpy.py"), str(folder), repr(duration),
                           repr(H)], capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return np.array(json.loads(proc.stdout.splitlines()[-1])["y"])


@pytest.mark.slow
def test_libcosimpy_runs_the_paper_ssp_as_this_master_does(fmus, system_deps, tmp_path):
    """libcosim's fixed-step algorithm steps every FMU on the outputs of the step before (this
    master's Jacobi with the bench first), sets the connected inputs in initialisation mode
    (``exchange_in_initialization``) and steps on whole nanoseconds (``nanosecond_grid``). The
    paper's switching run, 5 s: the same ``y`` to 1e-9 m; without either option it is not."""
    s = scenario("switching", duration=5.0)
    assert s.bench["tau_valve"] > 0.0
    path = export_ssp(s, tmp_path / "lc.ssp", fmus, component_order=LIBCOSIM_ORDER)
    y = _libcosimpy_y(path, 5.0)

    def ours(exchange: bool, grid: bool) -> np.ndarray:
        return run_ssp(path, order="jacobi", exchange_in_initialization=exchange, nanosecond_grid=grid).trace["bench.y"]

    same = ours(True, True)
    assert y.shape == same.shape
    assert np.max(np.abs(y - same)) < 1e-9
    assert np.max(np.abs(same)) > 1e-2  # the carriage followed the reference
    assert np.max(np.abs(y - ours(False, True))) > 1e-6  # the valve starts closed
    assert np.max(np.abs(y - ours(True, False))) > 1e-9  # last bits of time, grown by the switching law


@pytest.mark.slow
def test_libcosimpy_applies_the_law_type_of_an_integer_enumerations_export(fmus, system_deps, tmp_path):
    """libcosim drops Enumeration variables and their bindings: the twisting law's archive runs
    the FMU's default law (switching) there. With the enumerations declared Integers it runs the
    twisting law, as this master does; this master runs both archives alike, bit for bit."""
    from fmpy.validation import validate_fmu

    s = scenario("twisting", duration=0.5)
    plain, integer = (export_ssp(s, tmp_path / f"{name}.ssp", fmus, component_order=LIBCOSIM_ORDER,
                                 integer_enumerations=name == "integer") for name in ("plain", "integer"))
    ours = run_ssp(integer, order="jacobi", exchange_in_initialization=True, nanosecond_grid=True).trace["bench.y"]
    assert np.array_equal(ours, run_ssp(plain, order="jacobi", exchange_in_initialization=True,
                                        nanosecond_grid=True).trace["bench.y"])
    assert np.max(np.abs(_libcosimpy_y(integer, 0.5) - ours)) < 1e-9
    assert np.max(np.abs(_libcosimpy_y(plain, 0.5) - ours)) > 1e-6
    with zipfile.ZipFile(integer) as zf:
        (tmp_path / "controller.fmu").write_bytes(zf.read("resources/SlidingModeController.fmu"))
    assert validate_fmu(str(tmp_path / "controller.fmu")) == []
    variables = ssp._variables(tmp_path / "controller.fmu")
    assert (variables["type"].type, variables["type"].min, variables["type"].max, variables["type"].start) == \
        ("Integer", "0", "3", "2")


@pytest.mark.parametrize("integer_enumerations", [False, True], ids=["enumerations", "integers"])
def test_fmpy_simulate_ssp_runs_it(fmus, tmp_path, integer_enumerations):
    """FMPy's loop is libcosim's, with every connector starting at 0: the bench gets 0 V in the first
    step and, in the second, the controller's command for inputs all 0 (p = 0 Pa): it starts two
    steps late; the trajectories stay within 0.5 mm over 0.2 s. No option of this master gives
    FMPy's start (its outputs are not read before the first step), so the band stays."""
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import Parameter, ParameterSet, read_ssd

    path = export_ssp(scenario("nominal-switching", duration=0.2), tmp_path / "f.ssp", fmus,
                      component_order=LIBCOSIM_ORDER, integer_enumerations=integer_enumerations)
    bindings = ParameterSet(name="bindings")
    for comp in read_ssd(str(path)).system.elements:  # FMPy applies only a ParameterSet it is given
        for b in comp.parameterBindings:
            for ps in b.parameterValues:
                bindings.parameters += [Parameter(name=f"{comp.name}.{p.name}", type=p.type, value=p.value)
                                        for p in ps.parameters]
    result = simulate_ssp(str(path), stop_time=0.2, step_size=H, parameter_set=bindings)
    ours = run_ssp(path, order="jacobi").trace["bench.y"]
    theirs = result["bench.y"][:1000]  # FMPy's row k is after the step from t_k
    assert result["bench.u"][0] == 0.0  # the command of step 1, from the controller's inputs at 0
    assert np.max(np.abs(theirs - ours[1:1001])) < 5e-4
    assert 1e-4 < np.max(np.abs(ours)) < 2e-2  # the carriage moved


@pytest.mark.parametrize(("name", "interface"), [
    ("ElectropneumaticBench", "cs"), ("ElectropneumaticBench", "me"), ("LoadForcePID", "cs"),
    ("PaperReference", "cs"), ("SlidingModeController", "cs"),
])
def test_fmu_compliance_checker(fmus, tmp_path, name, interface):
    """The FMU Compliance Checker (fmi-library 2.0.3) on every FMU, co-simulation, and the bench's
    model exchange (its explicit Euler at the macro step): 0 warnings and 0 errors found, none logged."""
    checker = os.environ.get("FMU_COMPLIANCE_CHECKER") or shutil.which("fmuCheck.linux64")
    if not checker:
        pytest.skip("FMUComplianceChecker is not installed (fmuCheck.linux64 on PATH or $FMU_COMPLIANCE_CHECKER); "
                    "it builds from modelica-tools/FMUComplianceChecker and fmi-library 2.0.3")
    unzipped = tmp_path / "fmu"
    unzipped.mkdir()  # where the checker unzips the FMU
    proc = subprocess.run([checker, "-k", interface, "-h", "2e-4", "-s", "0.2", "-l", "3",
                           "-o", str(tmp_path / "out.csv"), "-z", str(unzipped), str(fmus[name])],
                          capture_output=True, text=True, timeout=120, check=False)
    report = proc.stdout + proc.stderr
    assert proc.returncode == 0, report[-2000:]
    assert "0 warning(s) and error(s)" in report, report[-2000:]  # what the FMU logged
    assert "\t0 Warning(s)\n\t0 Error(s)" in report, report[-2000:]  # what the checker found
