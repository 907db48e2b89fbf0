"""Calibration: file and trace validation, bad points, recovery of known bench values, resume,
metrics mode, Dask."""

from __future__ import annotations

import importlib.util
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from cosim import cli
from cosim import scenario as sc
from cosim.execution.folder import RunFolder
from cosim.studies import calibrate as cb
from cosim.studies.calibrate_schema import CalibrationError, load_calibration

ROOT = Path(__file__).resolve().parents[2]
SWITCHING = ROOT / "scenarios" / "paper" / "switching.yaml"
PARAMETERS = {"bench.F_c": [0.0, 150.0], "bench.tau_valve": [1.0e-4, 5.0e-3], "bench.u_db": [0.0, 0.5],
              "bench.phi_scale": [0.85, 1.15]}
#: cma's budget to recover the four (with its default seed; docs/calibration.md, "The optimisers")
#: CMA-ES's evaluations in test_cma_recovers_the_bench. Its largest error (phi_scale, the parameter
#: the trace shows least), measured over the recording's noise seed 2026..2028 and CMA's seed 1, 2:
#: 0.3 % to 8.3 % of the range at 250 evaluations (two of six over the 5 % bound), 0.7 % to 1.6 % at
#: 500 (the four worst of those six): 500 gives the bound a 3x margin.
CMA_BUDGET = 500


def _tool():
    path = ROOT / "tools" / "make_calibration_trace.py"
    spec = importlib.util.spec_from_file_location("make_calibration_trace", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def write_calibration(folder: Path, trace: str = "trace.csv", method: str = "least_squares",
                      evaluations: int = 400, parameters: dict | None = None, extra: str = "",
                      fit: tuple[str, ...] = ("y", "p_P", "p_N"), start_samples: int = 1,
                      known: dict | None = None) -> Path:
    body = {"name": "test", "trace": trace, "fit": list(fit), "start_samples": start_samples,
            "bench": {"flow_model": "iso6358", "psi_scale": 0.95, **(known or {})},
            "parameters": parameters or PARAMETERS,
            "optimizer": {"method": method, "evaluations": evaluations}}
    path = folder / "calibration.yaml"
    path.write_text(yaml.safe_dump(body, sort_keys=False) + extra)
    return path


def write_trace(folder: Path, n: int = 100, header: str = "time,u,u_load,y,p_P,p_N", change=None) -> Path:
    t = np.arange(n) * 1e-3
    table = np.column_stack([t, np.sin(t), 0 * t, 1e-3 * np.sin(3 * t), 5e5 + 1e4 * np.sin(t), 5e5 - 1e4 * np.sin(t)])
    if change is not None:
        change(table)
    path = folder / "trace.csv"
    np.savetxt(path, table[:, : len(header.split(","))], delimiter=",", header=header, comments="", fmt="%.9g")
    return path


# ------------------------------------------------------------------------------------------
# Bad input: one line, exit 2, before any FMU is built
# ------------------------------------------------------------------------------------------


def _nan(table):
    table[40, 3] = np.nan


def _backwards(table):
    table[30, 0] = table[29, 0]


def _jitter(table):
    table[30, 0] += 3e-4


@pytest.mark.parametrize(
    "trace_kw, cal_kw, expect",
    [
        ({"header": "time,u,u_load,y,p_P"}, {}, "trace.csv:1: missing column(s) p_N"),
        ({"change": _nan}, {}, "trace.csv:42: column y: nan is not a finite number"),
        ({"change": _backwards}, {}, "trace.csv:32: column time: not increasing"),
        ({"change": _jitter}, {}, "trace.csv:32: column time: not uniform"),
        ({"n": 20}, {}, "20 samples: too short to fit; record at least 50"),
        ({"n": 0}, {}, "trace.csv:2: no rows of values under the header"),
        ({}, {"parameters": {"bench.F_c": [0.0, 200.0]}},
         "parameters.bench.F_c: bounds [0.0, 200.0] leave the range docs/model.md §2.2 allows, [0.0, 150.0]"),
        ({}, {"parameters": {"bench.tau_valve": [0.0, 5e-3]}}, "(or 0: no lag, not a bound)"),
        ({}, {"parameters": {"bench.u_db": [0.4, 0.1]}}, "bounds must be [lo, hi] with lo < hi"),
        ({}, {"parameters": {"bench.mass": [1.0, 2.0]}}, "parameters.bench.mass: must name one bench parameter"),
        ({}, {"parameters": {"bench.M": [-1.0, 2.0]}}, "the bound -1.0 is outside the bench's domain: M: must be > 0"),
        ({}, {"parameters": {"sensing.L": [1e3, 1e4]}}, "a trace identifies bench values only"),
        ({}, {"parameters": {"bench.psi_scale": [0.96, 1.0]}}, "also given as a known value in bench"),
        ({}, {"trace": "missing.csv"}, "trace: no such file 'missing.csv'"),
        ({}, {"method": "simplex"}, "optimizer.method: must be 'least_squares' or 'cma'"),
        ({}, {"extra": "targets:\n  - {scenario: x.yaml, metrics: {energy: {target: 1.0}}}\n"},
         "give either trace (with fit) or targets"),
        ({}, {"extra": "colour: red\n"}, "colour: unknown key"),
        ({}, {"method": "cma", "parameters": {"bench.F_c": [0.0, 150.0]}}, "cma searches two parameters or more"),
        ({}, {"start_samples": 100}, "trace.csv: start_samples (100) leaves no sample to fit"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, trace_kw, cal_kw, expect):
    write_trace(tmp_path, **trace_kw)
    path = write_calibration(tmp_path, **cal_kw)
    assert cli.main(["calibrate", str(path), "--out", str(tmp_path / "out"), "--in-process"]) == 2
    err = capsys.readouterr().err
    assert expect in err
    assert err.count("\n") == 1
    assert not (tmp_path / "out").exists()


def test_bad_input_line_numbers_point_at_the_key(tmp_path):
    write_trace(tmp_path)
    path = write_calibration(tmp_path, parameters={"bench.F_c": [0.0, 100.0], "bench.u_db": [0.0, 0.9]})
    with pytest.raises(CalibrationError, match=r"calibration.yaml:\d+: parameters.bench.u_db: bounds \[0.0, 0.9\]"):
        load_calibration(path)
    line = next(i for i, text in enumerate(path.read_text().splitlines(), 1) if "bench.u_db" in text)
    with pytest.raises(CalibrationError, match=f"calibration.yaml:{line}:"):
        load_calibration(path)


def test_bad_input_in_a_subprocess_has_no_traceback(tmp_path):
    write_trace(tmp_path, header="time,u,y,p_P,p_N,p_P_load")
    path = write_calibration(tmp_path)
    proc = subprocess.run([sys.executable, "-m", "cosim", "calibrate", str(path), "--in-process"],
                          capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [f"cosim: {tmp_path / 'trace.csv'}:1: missing column(s) u_load "
                                                "(the header has: time, u, y, p_P, p_N, p_P_load)"]


def test_dotted_metric_paths():
    metrics = {"energy": 3.0, "by_phase": {"motion": {"mean_alpha": 0.6}, "rest": None}}
    assert cb.metric_value(metrics, "energy") == 3.0
    assert cb.metric_value(metrics, "by_phase.motion.mean_alpha") == 0.6
    with pytest.raises(KeyError, match=re.escape("no metric 'by_phase.motion.alpha': by_phase.motion has mean_alpha")):
        cb.metric_value(metrics, "by_phase.motion.alpha")
    with pytest.raises(ValueError, match=re.escape("metric by_phase.rest is None, not a number")):
        cb.metric_value(metrics, "by_phase.rest")


def test_calibration_files_are_not_listed_as_scenarios():
    assert not [p for p in sc.shipped() if "calibration" in p.parts]


# ------------------------------------------------------------------------------------------
# With the bench FMU
# ------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    """A synthetic recording: 0.2 s at rest, then 3 s of the paper's switching law closed loop on
    the bench of the tool's true values, with the tool's sensor noise.

    3 s, not 2: on 2 s of this noise the data themselves put phi_scale 4.7 % of its bounds from
    the true value (least_squares's optimum, the true value just outside its 95 % interval), so a
    5 % test there would measure the noise more than the optimiser; on 3 s, 1.2 %."""
    folder = tmp_path_factory.mktemp("calibration")
    _tool().make_trace(folder / "trace.csv", duration=3.0)
    return folder


def write_synthetic(folder: Path, **kw) -> Path:
    rest = round(_tool().REST / _tool().STEP)
    return write_calibration(folder, fit=("y", "p_P", "p_N", "p_P_load", "p_N_load"), start_samples=rest, **kw)


def _recovered(path: Path) -> dict:
    report = json.loads((path / "calibration.json").read_text())
    true = _tool().TRUE_BENCH
    return report, {k: abs(v - true[k.partition(".")[2]]) / (PARAMETERS[k][1] - PARAMETERS[k][0])
                    for k, v in report["parameters"].items()}


@pytest.mark.fmu
def test_a_failing_point_is_a_bad_point_not_a_crash(synthetic):
    cal, _ = load_calibration(write_synthetic(synthetic))
    from cosim.fmus import build_all
    from cosim.studies.calibrate_schema import read_trace

    fmu_dir = str(Path(build_all()["ElectropneumaticBench"]).parent)
    problem = cb.trace_problem(cal, read_trace(synthetic / "trace.csv", cal.fit), "trace.csv", fmu_dir)
    bad = cb.evaluate(problem, {"bench.tau_valve": 5e-5})  # the bench refuses a lag below 0.1 ms
    assert bad["status"] == "failed" and "tau_valve: must be 0 or at least 1e-4 s" in bad["error"]
    gone = cb.evaluate({**problem, "fmu_dir": str(synthetic / "nowhere")}, {})
    assert gone["status"] == "failed" and "no FMU" in gone["error"]
    true = {f"bench.{k}": v for k, v in _tool().TRUE_BENCH.items()}
    good = cb.evaluate(problem, true)
    assert good["status"] == "ok" and good["residuals"].size == 5 * 3199
    # the process's bench FMU is reset between evaluations: the same point, the same bits
    assert cb.evaluate(problem, {"bench.F_c": 10.0})["loss"] > 10 * good["loss"]
    np.testing.assert_array_equal(cb.evaluate(problem, true)["residuals"], good["residuals"])


@pytest.mark.fmu
def test_least_squares_recovers_the_bench_and_a_rerun_resumes(synthetic, tmp_path, capsys):
    path = write_synthetic(synthetic)
    out = tmp_path / "out"
    assert cli.main(["calibrate", str(path), "--out", str(out), "--in-process"]) == 0
    report, errors = _recovered(out)
    assert report["status"] == "converged"
    assert max(errors.values()) < 0.05, errors
    assert all(isinstance(v, list) and v[0] < v[1] for v in report["intervals"].values()), report["intervals"]
    assert report["loss"] < 0.1 * report["loss_start"]
    for name in ("calibrated.yaml", "fit.png", "convergence.png"):
        assert (out / name).stat().st_size > 0
    # the fragment is a base a scenario extends
    (tmp_path / "use.yaml").write_text(f"name: use\nextends: [{SWITCHING}, {out / 'calibrated.yaml'}]\n")
    bench = sc.load(tmp_path / "use.yaml").bench
    assert {k: bench[k.partition(".")[2]] for k in report["parameters"]} == report["parameters"]
    # a rerun walks the same path from the cache: the same answer, nothing run again
    capsys.readouterr()
    assert cli.main(["calibrate", str(path), "--out", str(out), "--in-process"]) == 0
    again = json.loads((out / "calibration.json").read_text())
    assert again["parameters"] == report["parameters"]
    assert again["evaluations_run_now"] == 0 and again["evaluations"] == report["evaluations"]
    assert "(0 run now)" in capsys.readouterr().out


@pytest.mark.fmu
@pytest.mark.slow  # 500 runs of the 3 s recording: about a minute on 2 cores
def test_cma_recovers_the_bench(synthetic, tmp_path):
    path = write_synthetic(synthetic, method="cma", evaluations=CMA_BUDGET)
    assert cli.main(["calibrate", str(path), "--out", str(tmp_path / "out"), "--in-process"]) == 0
    report, errors = _recovered(tmp_path / "out")
    assert report["evaluations"] <= CMA_BUDGET
    assert max(errors.values()) < 0.05, errors
    # the generations are drawn again from the seed: a rerun finds every point in the cache
    assert cli.main(["calibrate", str(path), "--out", str(tmp_path / "out"), "--in-process"]) == 0
    again, _ = _recovered(tmp_path / "out")
    assert again["evaluations_run_now"] == 0 and again["parameters"] == report["parameters"]


@pytest.mark.fmu
def test_a_parameter_the_trace_cannot_see_is_not_identifiable(synthetic, tmp_path):
    # the carriage stays 30 mm from the end stops: their stiffness changes nothing in the trace
    path = write_synthetic(synthetic, parameters={"bench.k_stop": [5e6, 2e7], "bench.u_db": [0.0, 0.5]},
                             evaluations=12)
    assert cli.main(["calibrate", str(path), "--out", str(tmp_path / "out"), "--in-process"]) == 0
    report = json.loads((tmp_path / "out" / "calibration.json").read_text())
    assert report["intervals"]["bench.k_stop"] == "not identifiable"
    assert isinstance(report["intervals"]["bench.u_db"], list)


@pytest.mark.fmu
def test_metrics_mode_finds_the_friction_of_a_target_error(tmp_path):
    from cosim.execution.run import run_scenario

    # with ideal sensing, the linear law's tracking error over the first 0.4 s grows smoothly with
    # the friction (the differentiator's chattering makes it rough at 0.1 N)
    linear = ROOT / "scenarios" / "paper" / "linear.yaml"
    data = sc.load(linear).resolved() | {"duration": 0.4, "output": {"trace": False, "plots": False}}
    data["sensing"] = {**data["sensing"], "mode": "ideal"}
    data["bench"] = {**data["bench"], "F_c": 30.0, "friction_model": "tanh"}  # Coulomb friction, no stiction
    error = run_scenario(sc.from_data(data)).metrics["mean_abs_error"]
    body = {"name": "metrics", "parameters": {"bench.F_c": [0.0, 150.0]}, "bench": {"friction_model": "tanh"},
            "targets": [{"scenario": str(linear), "overrides": {"duration": 0.4, "sensing.mode": "ideal"},
                         "metrics": {"mean_abs_error": {"target": error},
                                     "std_u": {"band": [0.0, 100.0], "weight": 0.5}}}],
            "optimizer": {"evaluations": 40}}
    path = tmp_path / "metrics.yaml"
    path.write_text(yaml.safe_dump(body))
    assert cli.main(["calibrate", str(path), "--out", str(tmp_path / "out"), "--in-process"]) == 0
    report = json.loads((tmp_path / "out" / "calibration.json").read_text())
    assert abs(report["parameters"]["bench.F_c"] - 30.0) < 0.05 * 150.0, report
    assert report["metrics"][0]["mean_abs_error"] == pytest.approx(error, rel=0.02)
    # a metric path the runs do not have is bad input
    body["targets"][0]["metrics"] = {"by_phase.moving.mean_alpha": {"band": [0.5, 0.85]}}
    path.write_text(yaml.safe_dump(body))
    assert cli.main(["calibrate", str(path), "--out", str(tmp_path / "out2"), "--in-process"]) == 2


@pytest.mark.fmu
@pytest.mark.slow
def test_two_dask_workers_give_the_in_process_answer(synthetic, tmp_path):
    path = write_synthetic(synthetic, parameters={"bench.u_db": [0.0, 0.5], "bench.tau_valve": [1e-4, 5e-3]},
                             evaluations=40)
    assert cli.main(["calibrate", str(path), "--out", str(tmp_path / "here"), "--in-process"]) == 0
    # in a subprocess: a local Dask cluster leaves threads in its client's process (Dask's offload
    # thread), and this one's later tests fork
    proc = subprocess.run([sys.executable, "-m", "cosim", "calibrate", str(path), "--out", str(tmp_path / "dask"),
                           "--workers", "2"], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    here, dask = (json.loads((tmp_path / d / "calibration.json").read_text()) for d in ("here", "dask"))
    assert dask["parameters"] == here["parameters"] and dask["workers"] == 2


# ------------------------------------------------------------------------------------------
# Relations across targets, the table's bands as goals, choices and log-scale coordinates
# ------------------------------------------------------------------------------------------


def write_metrics_calibration(folder: Path, **change) -> Path:
    linear = str(ROOT / "scenarios" / "paper" / "linear.yaml")
    body = {"name": "relations",
            "targets": [{"name": "a", "scenario": linear, "overrides": {"duration": 0.2}},
                        {"name": "b", "scenario": linear, "overrides": {"duration": 0.2, "controller.k1": 2000.0}}],
            "relations": [{"expression": "a.energy / b.energy", "band": [0.0, 0.5]}],
            # tanh friction: the paper bench's LuGre ties F_s to F_c, which this search moves alone
            "bench": {"friction_model": "tanh"},
            "parameters": {"bench.F_c": [0.0, 150.0], "sensing.L": [1e3, 1e5]},
            "choices": {"controller.delay_samples": [0, 1]},
            "optimizer": {"method": "cma", "evaluations": 12, "log": ["sensing.L"]}}
    for key, value in change.items():
        body[key] = value
    path = folder / "relations.yaml"
    path.write_text(yaml.safe_dump(body, sort_keys=False))
    return path


@pytest.mark.parametrize(
    "change, expect",
    [
        ({"relations": [{"expression": "c.energy", "band": [0, 1]}]},
         "relations.0.expression: no target named 'c' (the targets' names: a, b)"),
        ({"relations": [{"expression": "a.energy(1)", "band": [0, 1]}]}, "only numbers, dotted names and"),
        ({"acceptance": True}, "acceptance: no target named 'switching'"),
        ({"choices": {"controller.delay_samples": [0]}}, "choices.controller.delay_samples: "),
        ({"choices": {"sensing.colour": [0, 1]}}, "choices.sensing.colour: "),
        ({"optimizer": {"method": "least_squares", "evaluations": 12}}, "choices are searched by cma only"),
        ({"optimizer": {"method": "cma", "log": ["bench.F_c"]}}, "optimizer.log.0: bench.F_c: a log scale needs"),
        ({"optimizer": {"method": "cma", "start": {"controller.delay_samples": 2}}}, "2 is not one of [0, 1]"),
        ({"relations": [], "targets": [{"scenario": str(SWITCHING)}]}, "metrics mode needs a goal"),
        ({"relative": {"bench.F_s": "bench.F_c"}}, "relative.bench.F_s: bench.F_s is not one of the parameters"),
        ({"relative": {"bench.F_c": "sensing.L"}}, "relative.bench.F_c: sensing.L: the expression is over bench"),
        ({"relative": {"bench.F_c": "2 * bench.F_c"}}, "cannot use a relative parameter"),
        ({"relative": {"bench.F_c": "bench.M("}}, "relative.bench.F_c: not an expression"),
    ],
)
def test_metrics_mode_bad_input_is_one_line_and_exit_2(tmp_path, capsys, change, expect):
    path = write_metrics_calibration(tmp_path, **change)
    assert cli.main(["calibrate", str(path), "--out", str(tmp_path / "out"), "--in-process"]) == 2
    err = capsys.readouterr().err
    assert expect in err, err
    assert err.count("\n") == 1


def test_the_search_space_rounds_choices_and_maps_logs():
    cal, _ = load_calibration(ROOT / "scenarios" / "calibration" / "paper-fidelity.yaml")
    space = cb._Space(cal)
    start = cb.start_point(cal)
    back = space.point(space.z(start))
    assert back.keys() == start.keys()
    for key, value in start.items():
        assert back[key] == (value if isinstance(value, str) else pytest.approx(value, rel=1e-12)), key
    z = np.zeros(len(cal.keys))
    assert space.point(z)["sensing.L"] == pytest.approx(1e2)  # docs/model.md §9's range
    assert space.point(z + 0.5)["sensing.L"] == pytest.approx(1e4)  # the middle of the logarithms
    assert space.point(z + 0.5)["bench.F_c"] == pytest.approx(75.0)
    assert [space.point(z + f)["sensing.filter"] for f in (0.0, 0.34, 0.67, 1.0)] == [0, 1, 2, 2]
    assert [space.point(z + f)["sensing.mode"] for f in (0.49, 0.5)] == ["differentiator", "linear"]


@pytest.mark.fmu
def test_relations_and_choices_in_a_search_that_resumes(tmp_path):
    path = write_metrics_calibration(tmp_path)
    out = tmp_path / "out"
    assert cli.main(["calibrate", str(path), "--out", str(out), "--in-process"]) == 0
    report = json.loads((out / "calibration.json").read_text())
    assert report["parameters"]["controller.delay_samples"] in (0, 1)
    runs = report["runs"]
    ratio = runs["a"]["energy"] / runs["b"]["energy"]
    assert report["relations"]["relations.0"] == [pytest.approx(ratio)]
    assert report["loss"] == pytest.approx(max(ratio - 0.5, 0.0) ** 2 / 0.5 ** 2)
    assert "delay_samples: " in (out / "calibrated.yaml").read_text()
    again = cb.run_calibration(path, out, in_process=True, progress=False)
    assert again.run_now == 0 and again.parameters == report["parameters"]


def test_a_second_calibration_into_a_folder_in_use_is_refused_in_one_line(tmp_path, capsys):
    path = write_metrics_calibration(tmp_path)
    out = tmp_path / "out"
    with RunFolder(out):  # another calibration (or run) holds the folder
        assert cli.main(["calibrate", str(path), "--out", str(out), "--in-process"]) == cli.EXIT_RUN_FAILED
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "another run is writing into this folder" in err[0], err
    assert not (out / "evaluations").exists() and not (out / "calibration.json").exists()  # nothing ran


def lugre_calibration(folder: Path) -> Path:
    """F_s searched as a factor of F_c (``relative:``), on a LuGre bench, in two short runs."""
    return write_metrics_calibration(
        folder, parameters={"bench.F_c": [10.0, 100.0], "bench.F_s": [1.0, 2.0], "sensing.L": [1e2, 1e6]},
        relative={"bench.F_s": "bench.F_c"}, choices={"sensing.order": [2, 3]}, bench={},
        targets=[{"name": n, "scenario": str(ROOT / "scenarios" / "paper" / "linear.yaml"),
                  "overrides": {"duration": 0.2, "bench.friction_model": "lugre", **extra}}
                 for n, extra in (("a", {}), ("b", {"controller.k1": 2000.0}))],
        optimizer={"method": "cma", "evaluations": 8, "log": ["sensing.L"], "seed": 3})


@pytest.mark.fmu
def test_a_relative_parameter_is_its_factor_times_its_expression(tmp_path):
    path = lugre_calibration(tmp_path)
    out = tmp_path / "out"
    assert cli.main(["calibrate", str(path), "--out", str(out), "--in-process"]) == 0
    report = json.loads((out / "calibration.json").read_text())
    factor, F_c = report["parameters"]["bench.F_s"], report["parameters"]["bench.F_c"]
    assert 1.0 <= factor <= 2.0 and report["relative"] == {"bench.F_s": "bench.F_c"}
    assert report["values"]["bench.F_s"] == pytest.approx(factor * F_c, rel=1e-15)
    fragment = yaml.safe_load((out / "calibrated.yaml").read_text())
    assert fragment["bench"]["F_s"] == pytest.approx(factor * F_c, rel=1e-15)  # what a scenario takes
    # the runs had the bench the factor means: every run of the search is one §9 allows
    cal, _ = load_calibration(path)
    problem = cb.metrics_problem(cal, path, _fmu_dir())
    point = {"bench.F_c": 40.0, "bench.F_s": 1.5, "sensing.L": 1e4, "sensing.order": 2}
    assert cb.evaluate(problem, point)["status"] == "ok"
    assert cb.applied(point, cal.relative, {})["bench.F_s"] == 60.0
    beyond = cb.evaluate(problem, {**point, "bench.F_s": 2.5})  # 100 N > 2 F_c: the bench refuses it
    assert beyond["status"] == "failed" and "F_s" in beyond["error"], beyond


def _fmu_dir() -> str:
    from cosim.fmus import build_all

    return str(Path(build_all()["ElectropneumaticBench"]).parent)


@pytest.mark.fmu
def test_the_differentiators_l_is_held_to_its_chains_range(tmp_path):
    cal, _ = load_calibration(lugre_calibration(tmp_path))
    problem = cb.metrics_problem(cal, tmp_path / "relations.yaml", _fmu_dir())
    point = {"bench.F_c": 40.0, "bench.F_s": 1.5, "sensing.L": 300.0}
    refused = cb.evaluate(problem, {**point, "sensing.order": 2})  # §4's differentiator: 1e3..1e5
    assert refused["status"] == "failed" and "sensing.L = 300 is outside 1000..100000" in refused["error"]
    assert cb.evaluate(problem, {**point, "sensing.order": 3})["status"] == "ok"  # §9's: 1e2..1e6


@pytest.mark.parametrize("m", [16, 40])
def test_intervals_at_a_point_inside_every_band(m):
    # a metrics search that meets every band ends where the residuals and their Jacobian are all 0,
    # with fewer residuals than parameters (16 goals, 20 coordinates): nothing is identifiable
    cal, _ = load_calibration(ROOT / "scenarios" / "calibration" / "paper-fidelity.yaml")
    space = cb._Space(cal)
    x = cb.start_point(cal)
    found = cb.intervals(space, x, np.zeros(m), np.zeros((m, len(space.keys))))
    assert found == dict.fromkeys(space.keys, "not identifiable")


def test_plain_cma_is_a_choice_and_the_fidelity_search_ran_it():
    cal, _ = load_calibration(ROOT / "scenarios" / "calibration" / "paper-fidelity.yaml")
    assert cal.optimizer.diagonal_decoding is False  # the path that found scenarios/paper/_base.yaml
    synthetic, _ = load_calibration(ROOT / "scenarios" / "calibration" / "synthetic.yaml")
    assert synthetic.optimizer.diagonal_decoding is True  # the default
