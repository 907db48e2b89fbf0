"""Issue 26: a master for anyone's FMUs. Systems of small FMUs the tests build themselves
(tests/fmu/toys.py), in SSP archives written as another tool would (no master annotation of this
project): every FMI 2.0 type traced and connected, input start values bound, a component with no
outputs, the sequence from the graph, algebraic loops refused, an FMU that ends the simulation,
the default step from the FMUs; and (issue 25) FMUs this master cannot run, refused in one line.
Each test failed on the code before."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from cosim.execution.ssp import SSPError, run_ssp

from . import toys

pytestmark = pytest.mark.fmu
ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def fmus(tmp_path_factory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("toys")
    return {t.name: toys.build(t, folder) for t in (toys.COUNTER, toys.SIGNALS, toys.PASSTHROUGH, toys.DECAY,
                                                     toys.GAIN, toys.INTEGRATOR, toys.TERMINATOR, toys.FINISHER,
                                                     toys.SINK)}


def cosim(*args: str, cwd: Path, tmpdir: Path | None = None) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    if tmpdir is not None:
        env["TMPDIR"] = str(tmpdir)
    return subprocess.run([sys.executable, "-m", "cosim", *args], capture_output=True, text=True, cwd=cwd, env=env,
                          timeout=300, check=False)


# -- every type ------------------------------------------------------------------------------------


def test_a_counter_with_integer_outputs_only_runs_on_its_default_step_into_a_typed_trace(fmus, tmp_path):
    path = toys.ssp(tmp_path / "counter.ssp", {"counter": fmus["Counter"]}, [],
                    {"counter": {"increment": ("Integer", 3)}})
    result = run_ssp(path, tmp_path / "out")
    assert result.ok, result.error
    m = result.metrics
    assert m["step"] == 0.1 and m["step_from"] == "the FMUs' DefaultExperiment stepSize" and m["steps"] == 10
    assert m["trace"] == "trace.parquet" and m["types"] == {"counter.count": "Integer", "counter.twice": "Integer"}
    table = pq.read_table(tmp_path / "out" / "trace.parquet")
    assert str(table.schema.field("counter.count").type) == "int32"
    assert table.column("counter.count").to_pylist() == list(range(0, 33, 3))
    assert table.column("counter.twice").to_pylist() == list(range(0, 66, 6))
    assert json.loads((tmp_path / "out" / "metrics.json").read_text())["files"] == ["trace.parquet", "metrics.json"]


def test_boolean_string_enumeration_and_integer_signals_pass_through_connections(fmus, tmp_path):
    path = toys.ssp(tmp_path / "pass.ssp", {"through": fmus["Passthrough"], "signals": fmus["Signals"],
                                            "counter": fmus["Counter"]},
                    [("signals", "flag", "through", "b_in"), ("signals", "word", "through", "s_in"),
                     ("signals", "mode", "through", "e_in"), ("counter", "count", "through", "n_in")], stop=0.5)
    result = run_ssp(path, tmp_path / "out")
    assert result.ok, result.error
    t = result.trace
    assert t["signals.flag"].tolist() == [False, True, False, True, False, True]
    assert t["signals.word"].tolist() == ["even", "odd", "even", "odd", "even", "odd"]
    for out, source in (("b_out", "signals.flag"), ("s_out", "signals.word"), ("e_out", "signals.mode"),
                        ("n_out", "counter.count")):
        assert t[f"through.{out}"].tolist() == t[source].tolist(), out  # the sources step first: same row
    table = pq.read_table(tmp_path / "out" / "trace.parquet")
    assert [str(table.schema.field(f"through.{n}").type) for n in ("b_out", "s_out", "e_out", "n_out")] == \
        ["bool", "string", "int32", "int32"]
    assert table.column("through.s_out").to_pylist() == t["signals.word"].tolist()
    assert result.metrics["sequence"] == ["signals", "counter", "through"]


def test_a_connection_of_two_types_is_one_line_naming_both_ends(fmus, tmp_path):
    path = toys.ssp(tmp_path / "mixed.ssp", {"counter": fmus["Counter"], "through": fmus["Passthrough"]},
                    [("counter", "count", "through", "b_in")])
    with pytest.raises(SSPError, match=r"mixed\.ssp: connection counter\.count -> through\.b_in: "
                                       r"counter\.count is Integer, through\.b_in is Boolean"):
        run_ssp(path)


def test_an_input_start_value_is_bound_like_a_parameter(fmus, tmp_path):
    path = toys.ssp(tmp_path / "gain.ssp", {"gain": fmus["Gain"]}, [],
                    {"gain": {"u": ("Real", 3.0), "c": ("Real", 0.5)}})
    result = run_ssp(path)
    assert result.ok, result.error
    assert np.all(result.trace["gain.y"] == 2.0 * 3.0 + 0.5)


def test_boolean_and_string_inputs_take_their_bound_start_values(fmus, tmp_path):
    path = toys.ssp(tmp_path / "bound.ssp", {"through": fmus["Passthrough"]}, [],
                    {"through": {"b_in": ("Boolean", "true"), "s_in": ("String", "bound text"),
                                 "e_in": ("Enumeration", 2), "n_in": ("Integer", -7)}})
    result = run_ssp(path)
    assert result.ok, result.error
    t = result.trace
    assert set(t["through.b_out"].tolist()) == {True} and set(t["through.s_out"].tolist()) == {"bound text"}
    assert set(t["through.e_out"].tolist()) == {2} and set(t["through.n_out"].tolist()) == {-7}


@pytest.mark.parametrize(("binding", "expected"), [
    ({"y": ("Real", 1.0)}, "the binding 'y' is not a parameter or an input of Gain.fmu"),
    ({"g": ("String", "abc")}, "the binding 'g': 'abc' is not a Real value, as Gain.fmu declares it"),
    ({"g": ("Boolean", "true")}, "the binding 'g': True is not a Real value"),
], ids=["output", "string-for-real", "boolean-for-real"])
def test_a_binding_that_cannot_be_applied_is_one_line(fmus, tmp_path, binding, expected):
    path = toys.ssp(tmp_path / "bad.ssp", {"gain": fmus["Gain"]}, [], {"gain": binding})
    with pytest.raises(SSPError, match=r"bad\.ssp: component 'gain': ") as refused:
        run_ssp(path)
    assert expected in str(refused.value)


def test_a_component_without_outputs_runs(fmus, tmp_path):
    path = toys.ssp(tmp_path / "sink.ssp", {"sink": fmus["Sink"], "decay": fmus["Decay"]},
                    [("decay", "x", "sink", "u")])
    result = run_ssp(path)
    assert result.ok, result.error
    assert set(result.trace) == {"time", "decay.x"} and result.metrics["steps"] == 10


# -- the sequence from the graph -------------------------------------------------------------------

CHAIN = [("decay", "x", "first", "u"), ("first", "y", "second", "u"), ("second", "y", "sum", "u")]


def chain(fmus, folder: Path, names: list[str]) -> Path:
    kinds = {"decay": "Decay", "first": "Gain", "second": "Gain", "sum": "Integrator"}
    return toys.ssp(folder / f"{'-'.join(names)}.ssp", {n: fmus[kinds[n]] for n in names}, CHAIN, stop=2.0)


@pytest.mark.parametrize("order", ["gauss-seidel", "jacobi"])
def test_a_feedthrough_chain_written_backwards_runs_as_written_forwards(fmus, tmp_path, order):
    forward = run_ssp(chain(fmus, tmp_path, ["decay", "first", "second", "sum"]), order=order)
    backward = run_ssp(chain(fmus, tmp_path, ["sum", "second", "first", "decay"]), order=order)
    assert forward.ok and backward.ok
    assert backward.metrics["sequence"] == forward.metrics["sequence"] == ["decay", "first", "second", "sum"]
    assert backward.metrics["sequence_from"] == "graph"
    for name in ("decay.x", "first.y", "second.y", "sum.x"):
        assert np.array_equal(forward.trace[name], backward.trace[name]), name
    # every row consistent, the last one included: each gain's output is 2 times its input's source
    t = forward.trace
    assert np.array_equal(t["first.y"], 2 * t["decay.x"]) and np.array_equal(t["second.y"], 4 * t["decay.x"])
    # the integrator sums the chain's output over each step (Gauss-Seidel: at t_{k+1}, Jacobi: at t_k)
    x = t["second.y"]
    steps = x[1:] if order == "gauss-seidel" else x[:-1]
    assert np.array_equal(t["sum.x"][1:], np.cumsum(0.1 * steps))  # x += h u, summed in the same order


def test_the_file_order_is_kept_when_asked(fmus, tmp_path):
    backward = run_ssp(chain(fmus, tmp_path, ["sum", "second", "first", "decay"]), sequence="file")
    assert backward.metrics["sequence"] == ["sum", "second", "first", "decay"]
    assert backward.metrics["sequence_from"] == "file"
    t = backward.trace  # a step of delay per link, as written
    assert np.array_equal(t["second.y"][2:], 4 * t["decay.x"][:-2]) and t["second.y"][1] != 4 * t["decay.x"][1]


def test_the_sequence_and_the_jacobi_plan_it_gives():
    """algorithm.sequence: needs first, preferences where they leave a choice, the file's order last;
    a cycle of preferences broken at the first component in the file that needs nothing left."""
    from cosim.execution.algorithm import GET, RECORD, SET, STEP, Op, sequence, step_plan

    assert sequence(["c", "b", "a"], {"b": {"a"}, "c": {"b"}}, {}) == ["a", "b", "c"]
    assert sequence(["x", "y"], {}, {"x": {"y"}, "y": {"x"}}) == ["x", "y"]
    assert sequence(["ctrl", "plant"], {"ctrl": {"plant"}}, {"plant": {"ctrl"}}) == ["plant", "ctrl"]
    plan = step_plan("jacobi", 2, [1, 0], again=[1])
    assert plan[2:] == (Op(SET, 1), Op(GET, 1), Op(SET, 0), Op(GET, 0), Op(RECORD), Op(SET, 1), Op(STEP, 1),
                        Op(STEP, 0), Op(GET, 1), Op(GET, 0))
    with pytest.raises(ValueError, match="is not an order of the 2 slaves"):
        step_plan("gauss-seidel", 2, [0, 0])


@pytest.mark.parametrize(("components", "connections", "loop"), [
    ({"gain": "Gain"}, [("gain", "y", "gain", "u")], "gain.y -> gain.u -> gain.y"),
    ({"a": "Gain", "b": "Gain"}, [("a", "y", "b", "u"), ("b", "y", "a", "u")], "a.y -> b.u -> b.y -> a.u -> a.y"),
], ids=["self", "ring"])
def test_an_algebraic_loop_is_refused_in_one_line_naming_it(fmus, tmp_path, components, connections, loop):
    path = toys.ssp(tmp_path / "loop.ssp", {n: fmus[k] for n, k in components.items()}, connections)
    done = cosim("run", str(path), "--out", "out", cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.splitlines()
    assert len(lines) == 1 and "loop.ssp: an algebraic loop" in lines[0] and f": {loop};" in lines[0], lines
    assert not (tmp_path / "out").exists()


def test_an_output_without_declared_dependencies_depends_on_every_input(fmus, tmp_path):
    """FMI 2.0 §2.2.8: no ``dependencies`` attribute, every input; so a gain declaring none is a loop
    wired to itself, and a chain written backwards is still put in order."""
    undeclared = toys.Toy("Undeclared", tuple(toys.Var(v.name, v.type, v.causality, v.start, None)
                                              if v.causality == "output" else v for v in toys.GAIN.variables),
                          calc=toys.GAIN.calc)
    fmu = toys.build(undeclared, tmp_path)
    looped = toys.ssp(tmp_path / "self.ssp", {"gain": fmu}, [("gain", "y", "gain", "u")])
    with pytest.raises(SSPError, match=r"an algebraic loop .*: gain\.y -> gain\.u -> gain\.y;"):
        run_ssp(looped)
    backward = toys.ssp(tmp_path / "back.ssp", {"second": fmu, "first": fmu, "decay": fmus["Decay"]}, CHAIN[:2])
    assert run_ssp(backward).metrics["sequence"] == ["decay", "first", "second"]


def test_a_cycle_through_a_component_without_feedthrough_is_no_loop(fmus, tmp_path):
    path = toys.ssp(tmp_path / "ring.ssp", {"gain": fmus["Gain"], "sum": fmus["Integrator"]},
                    [("gain", "y", "sum", "u"), ("sum", "x", "gain", "u")], {"sum": {"u": ("Real", 0.0)}})
    result = run_ssp(path)
    assert result.ok, result.error
    assert result.metrics["sequence"] == ["sum", "gain"]


# -- an FMU that ends the simulation ---------------------------------------------------------------


@pytest.mark.parametrize("native", [True, False], ids=["kernel", "python"])
def test_an_fmu_that_terminates_ends_the_run_cleanly_at_that_time(fmus, tmp_path, native, monkeypatch):
    if not native:  # the reference loop: the same ending
        from cosim.execution.master import Master

        monkeypatch.setattr(Master, "uses_native", lambda self, observers=(): False)
    path = toys.ssp(tmp_path / "stop.ssp", {"stopper": fmus["Terminator"], "sum": fmus["Integrator"]},
                    [("stopper", "t_out", "sum", "u")])
    result = run_ssp(path, tmp_path / "out")
    assert result.ok and result.status == "terminated", result.error
    m = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert m["status"] == "terminated" and m["terminated"] == {"component": "stopper", "time": 3 * 0.1}  # t_3
    assert m["steps"] == 3 and m["steps_planned"] == 10 and "stopped_while" not in m
    assert np.allclose(result.trace["time"], [0.0, 0.1, 0.2, 0.3])
    assert np.allclose(result.trace["stopper.t_out"], [0.0, 0.1, 0.2, 0.3])


@pytest.mark.parametrize("native", [True, False])
def test_an_fmu_that_computes_its_last_step_then_terminates_ends_the_run_after_it(fmus, tmp_path, native,
                                                                                   monkeypatch):
    """As FMPy does with the Reference FMUs' Stair: the step the FMU computed (fmi2LastSuccessfulTime
    t + h) is completed by every component and recorded, and the run ends at its end (it ended at
    the step's start before)."""
    if not native:
        from cosim.execution.master import Master

        monkeypatch.setattr(Master, "uses_native", lambda self, observers=(): False)
    path = toys.ssp(tmp_path / "stop.ssp", {"stopper": fmus["Finisher"], "sum": fmus["Integrator"]},
                    [("stopper", "t_out", "sum", "u")])
    result = run_ssp(path, tmp_path / "out")
    assert result.status == "terminated", result.error
    m = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert m["terminated"] == {"component": "stopper", "time": 3 * 0.1} and m["steps"] == 3  # t_3: the step done
    assert np.allclose(result.trace["time"], [0.0, 0.1, 0.2, 0.3])
    assert np.allclose(result.trace["stopper.t_out"], [0.0, 0.1, 0.2, 0.3])  # its outputs at t_3 recorded
    # the integrator stepped too in the last step: its sum at t_3 integrates t_out over the three steps
    reference = run_ssp(toys.ssp(tmp_path / "go.ssp", {"stopper": fmus["Terminator"], "sum": fmus["Integrator"]},
                                 [("stopper", "t_out", "sum", "u")], bindings={"stopper": {"stop_at": ("Real", 1.0)}},
                                 stop=0.3), tmp_path / "go")
    assert reference.status == "ok" and len(reference.trace["time"]) == 4
    assert result.trace["sum.x"][-1] == reference.trace["sum.x"][-1] > 0


def test_cosim_run_of_an_fmu_that_terminates_exits_0_and_says_when(fmus, tmp_path):
    path = toys.ssp(tmp_path / "stop.ssp", {"stopper": fmus["Terminator"]}, [])
    done = cosim("run", str(path), "--out", "out", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "terminated by stopper at t = 0.3 s after 3 of 10 steps" in done.stdout


# -- another tool's SSP ----------------------------------------------------------------------------


def test_cosim_run_takes_an_upper_case_ssp_a_folder_and_a_bare_ssd_and_says_its_step(fmus, tmp_path):
    path = toys.ssp(tmp_path / "COUNTER.SSP", {"counter": fmus["Counter"]}, [])
    folder = tmp_path / "unpacked"
    zipfile.ZipFile(path).extractall(folder)
    bare = tmp_path / "bare"
    shutil.copytree(folder, bare)
    (bare / "SystemStructure.ssd").rename(bare / "counter.ssd")
    for source, out in ((path, "a"), (folder, "b"), (bare / "counter.ssd", "c")):
        done = cosim("run", str(source), "--out", out, cwd=tmp_path)
        assert done.returncode == 0, done.stderr
        assert "step 0.1 s (the FMUs' DefaultExperiment stepSize)" in done.stdout
        assert json.loads((tmp_path / out / "metrics.json").read_text())["steps"] == 10
    done = cosim("run", str(path), "--out", "d", "--sequence", "file", cwd=tmp_path)
    assert done.returncode == 0 and "sequence counter" in done.stdout, done.stderr
    assert json.loads((tmp_path / "d" / "metrics.json").read_text())["sequence_from"] == "file"


def test_fmus_that_disagree_on_their_default_step_need_step(fmus, tmp_path):
    slow = toys.build(toys.Toy("Slow", toys.DECAY.variables, step=toys.DECAY.step, step_size=0.2), tmp_path)
    path = toys.ssp(tmp_path / "two.ssp", {"fast": fmus["Decay"], "slow": slow}, [])
    with pytest.raises(SSPError, match=r"give --step \(the FMUs' DefaultExperiment stepSize differ: "
                                       r"fast 0\.1 s, slow 0\.2 s\)"):
        run_ssp(path)
    assert run_ssp(path, step=0.1).metrics["step_from"] == "--step"


# -- FMUs this master cannot run (issue 25) --------------------------------------------------------

GAIN_DESCRIPTION = toys.model_description(toys.GAIN, "g")


@pytest.mark.parametrize(("build", "expected"), [
    (dict(platform="win64"), "no binaries/linux64/Gain.so for this platform (linux64); it has binaries for win64 only"),
    (dict(binaries=False), "it has no binaries"),
    (dict(description=GAIN_DESCRIPTION.replace("<CoSimulation", "<ModelExchange")),
     "the FMU is Model Exchange only"),
    (dict(description='<?xml version="1.0"?><fmiModelDescription fmiVersion="1.0" modelName="Gain" '
                      'modelIdentifier="Gain" guid="g"><ModelVariables/></fmiModelDescription>'), "an FMI 1.0 FMU"),
    (dict(description='<?xml version="1.0"?><fmiModelDescription fmiVersion="3.0" modelName="Gain" '
                      'instantiationToken="g"><CoSimulation modelIdentifier="Gain"/><ModelVariables>'
                      '<Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>'
                      '<Float64 name="y" valueReference="1" causality="output"/></ModelVariables>'
                      '<ModelStructure><Output valueReference="1"/></ModelStructure></fmiModelDescription>'),
     "no binaries/x86_64-linux/Gain.so for this platform (x86_64-linux); it has binaries for linux64 only"),
    (dict(description='<?xml version="1.0"?><fmiModelDescription fmiVersion="3.0" modelName="Gain" '
                      'instantiationToken="g"><ModelExchange modelIdentifier="Gain"/><ModelVariables/>'
                      '<ModelStructure/></fmiModelDescription>'), "the FMU is Model Exchange only"),
    (dict(description="<fmiModelDescription fmiVersion="), "modelDescription.xml is not XML"),
    (dict(description=GAIN_DESCRIPTION.replace("<Real start=\"0.0\"/>", "", 1)), "invalid modelDescription.xml"),
    (dict(entries={"/tmp/evil.txt": b"x"}), "the entry '/tmp/evil.txt' is outside the FMU's folder"),
    (dict(entries={"resources/../../evil.txt": b"x"}), "is outside the FMU's folder"),
], ids=["win64-only", "no-binaries", "model-exchange", "fmi1", "fmi3-no-binary", "fmi3-me",
    "not-xml", "invalid", "absolute", "dotdot"])
def test_an_fmu_this_master_cannot_run_is_one_line_naming_the_archive_and_component(tmp_path, build, expected):
    fmu = toys.build(toys.GAIN, tmp_path / "fmus", **build)
    path = toys.ssp(tmp_path / "bad.ssp", {"bad_one": fmu}, [])
    tmpdir = tmp_path / "tmp"
    tmpdir.mkdir()
    done = cosim("run", str(path), "--out", "out", cwd=tmp_path, tmpdir=tmpdir)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.splitlines()
    assert len(lines) == 1 and "Traceback" not in done.stderr, lines
    assert "bad.ssp: component 'bad_one' (Gain.fmu)" in lines[0] and expected in lines[0], lines[0]
    assert list(tmpdir.iterdir()) == [] and not (tmp_path / "out").exists()
