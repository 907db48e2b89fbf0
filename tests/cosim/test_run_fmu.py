"""End-to-end runs on the FMUs: the CLI's outputs, interruption, failure, and the fast path."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from cosim import scenario as sc
from cosim.execution.recorder import TRACE_COLUMNS
from cosim.execution.run import default_slaves, run_scenario
from cosim.execution.slaves import FMUSlave
from tests.bits import same_bits

pytestmark = pytest.mark.fmu


def short(path=sc.DEFAULT_SCENARIO, **over) -> sc.Scenario:
    data = sc.load(path).resolved()
    data.update({"duration": 1.0, "output": {"plots": False, "trace": False, "every": 1}})
    data.update(over)
    return sc.from_data(data)


def test_cosim_run_writes_the_promised_files(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "cosim", "run", "--duration", "0.5", "--out", str(out)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "paper-switching: ok after 2500 of 2500 steps" in proc.stdout
    header = (out / "trace.csv").read_text().split("\n", 1)[0]
    assert tuple(header.split(",")) == TRACE_COLUMNS
    metrics = json.loads((out / "metrics.json").read_text())
    for key in ("energy", "mean_abs_error", "std_u", "mean_alpha", "status", "steps", "wall_s"):
        assert key in metrics
    assert metrics["status"] == "ok" and metrics["steps"] == 2500
    rerun = sc.load(out / "scenario.yaml")  # the resolved scenario reruns the same run
    assert rerun.duration == 0.5 and rerun.controller.type == "switching"
    for fig in ("fig2_F_ext", "fig3_position", "fig4_error", "fig5_command", "fig6_alpha_zoom", "fig7_overview"):
        assert (out / f"{fig}.png").stat().st_size > 10_000


def test_ctrl_c_keeps_the_trace_and_says_why(tmp_path):
    out = tmp_path / "run"
    # 600 s simulated take several seconds even on the compiled path: the signal arrives mid-run
    proc = subprocess.Popen([sys.executable, "-m", "cosim", "run", "--duration", "600", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while not list(out.glob(".trace.csv.*part")) and time.time() < deadline:
        time.sleep(0.05)
    time.sleep(0.5)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130
    assert "interrupted" in err
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "interrupted" and 0 < metrics["steps"] < 3_000_000
    rows = (out / "trace.csv").read_text().splitlines()
    assert len(rows) - 1 == metrics["steps"]
    assert not [p for p in os.listdir(out) if p.endswith(".part")]


def test_a_failing_fmu_fails_the_run_with_its_reason(tmp_path):
    # an end stop far stiffer than the internal RK4 step can integrate, hit at 1 m/s
    s = short(bench={"k_stop": 1e15, "y_start": 0.0719, "v_start": 1.0})
    result = run_scenario(s, tmp_path)
    assert result.status == "failed"
    # the first step ends beyond 10 m/s: outside the model's validity (docs/model.md §2.2)
    assert result.error.startswith("bench: fmi2DoStep failed at t = 0 s")
    assert "model validity left: v = " in result.error and "at t = 0.0002 s" in result.error
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["status"] == "failed" and metrics["error"] == result.error


@pytest.mark.parametrize(
    ("order", "law", "sensing", "duration"),
    [
        ("gauss-seidel", "switching", {}, 2.5),  # 12 500 steps: across a chunk of the C kernel
        ("jacobi", "switching", {}, 1.0),
        ("gauss-seidel", "continuous", {"y_noise": 2e-6, "p_quant": 50.0}, 2.5),
        ("jacobi", "twisting", {"mode": "ideal", "p_noise": 100.0}, 1.0),
    ],
)
def test_fast_paths_are_bit_identical_to_plain_fmpy(order, law, sensing, duration):
    # three paths: C kernel + compiled controller (the default), C kernel + Python controller,
    # and the unoptimised one: FMPy's FMU2Slave stepped by the Python loop with the Python controller
    def scenario(compiled: bool) -> sc.Scenario:
        return short(master={"order": order, "compiled_controller": compiled}, controller={"type": law},
                     sensing=sensing, duration=duration)

    fast = run_scenario(scenario(True), None, timing=True)
    python_law = run_scenario(scenario(False), None, timing=True)
    plain = run_scenario(scenario(True), None, slaves=default_slaves(scenario(True), slave_class=FMUSlave))
    assert fast.ok and python_law.ok and plain.ok
    assert "controller" in fast.metrics["timings_s"]  # the kernel did call the compiled twin
    assert "controller" not in python_law.metrics["timings_s"]
    for c in TRACE_COLUMNS:
        same_bits(fast.trace[c], plain.trace[c], c)
        same_bits(python_law.trace[c], plain.trace[c], c)
    assert fast.metrics["energy"] == python_law.metrics["energy"] == plain.metrics["energy"]
    assert fast.trace["time"].size == round(duration / 2e-4)
    assert 0.0 < np.mean(plain.trace["alpha"]) < 1.0 or law == "twisting"


class FailingController:
    """A user controller that commands 0 V, then NaN (which the bench refuses) or raises, at one step."""

    Ts = 2e-4

    def __init__(self, at: int, how: str) -> None:
        self.at, self.how, self.k = at, how, 0

    def reset(self) -> None:
        self.k = 0

    def step(self, t, measured, reference):
        from controller.base import ControlOutput

        k, self.k = self.k, self.k + 1
        if k == self.at:
            if self.how == "raise":
                raise ArithmeticError(f"broken at step {k}")
            return ControlOutput(float("nan"))
        return ControlOutput(0.0)


@pytest.mark.parametrize("at", [0, 5, 10_000, 12_345])
@pytest.mark.parametrize("how", ["nan", "raise"])
def test_a_python_controller_failing_midway_keeps_every_step_before(at, how):
    s = short(duration=2.6)
    result = run_scenario(s, None, controller=FailingController(at, how))
    assert result.status == "failed"
    if how == "nan":
        assert result.error.startswith(f"bench: fmi2SetReal failed at t = {at * 2e-4:.9g} s"), result.error
    else:
        assert result.error == (f"controller tests.cosim.test_run_fmu:FailingController at t = {at * 2e-4:.9g} s: "
                                f"ArithmeticError: broken at step {at}")
    assert result.metrics["steps"] == at and result.trace["time"].size == at


@pytest.mark.parametrize("compiled", [True, False])
def test_the_kernel_calls_the_compiled_controller_unless_told_not_to(compiled):
    from cosim.execution.run import build_master, make_controller

    s = short(duration=0.1, master={"compiled_controller": compiled})
    bench, pid = default_slaves(s)
    master, _, _ = build_master(s, bench, pid, make_controller(s))
    master.timing = True
    assert master.run(s.n_steps, {bench.name: sc.bench_parameters(s.bench), pid.name: dict(s.load.pid)}) == s.n_steps
    # the kernel times the parts it calls: the controller only when it is the compiled twin
    expected = {"controller", "load_pid", "bench"} if compiled else {"load_pid", "bench"}
    assert set(master.timings) == expected
    assert all(v > 0.0 for v in master.timings.values())


def test_load_none_runs_without_the_pid():
    s = short(load={"kind": "none"}, controller={"type": "linear"})
    result = run_scenario(s, None)
    assert result.ok
    np.testing.assert_array_equal(result.trace["u_load"], 0.0)


def test_theorem_bounds_on_the_bench_the_controller_knows_find_b_equal_to_one():
    # nominal bench (its flows are the controller's polynomial, no lag, no dead band), ideal sensing:
    # Phi_true/Phi_nom is 1 up to rounding, so the glue (parameters, valve opening, signs) is right
    from cosim.execution.run import theorem_bounds

    s = short(sc.SCENARIO_ROOT / "paper" / "nominal-switching.yaml", sensing={"mode": "ideal"})
    est, k1, k2, eps_s, eps_sd = theorem_bounds(run_scenario(s, None), t_from=0.2)
    assert (k1, k2, eps_s, eps_sd) == (3000.0, 1500.0, 0.01, 0.9)
    stats = est.all_samples
    assert stats.n > 0
    assert abs(stats.b_min - 1.0) < 1e-12 and abs(stats.b_max - 1.0) < 1e-12
