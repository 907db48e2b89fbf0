"""The master on mock slaves: step order, clock, zero-order hold, recorder, failures."""

from __future__ import annotations

import json

import numpy as np
import pytest

from cosim import scenario as sc
from cosim.execution.master import Master
from cosim.execution.recorder import TRACE_COLUMNS
from cosim.execution.run import run_scenario

from .mock import CountingPID, PDController, mock_bench


def small_scenario(**over) -> sc.Scenario:
    data = {"name": "mock", "duration": 0.5, "step": 1e-3, "reference": {"kind": "sine", "amplitude": 0.01,
            "frequency": 1.0}, "output": {"plots": False}}
    data.update(over)
    return sc.from_data(data)


def run_mock(tmp_path=None, **over):
    scen = small_scenario(**over)
    pid = CountingPID()
    ctrl = PDController(scen.step)
    result = run_scenario(scen, tmp_path, slaves=(mock_bench(), pid), controller=ctrl)
    return result, pid, ctrl


@pytest.mark.parametrize("order, lag", [("gauss-seidel", 0), ("jacobi", 1)])
def test_bench_sees_pid_output_after_its_step_under_gauss_seidel_and_before_under_jacobi(order, lag):
    result, _pid, _ = run_mock(master={"order": order})
    # The counting PID outputs how many steps it has done; in step k the bench gets k+1 (GS) or k (Jacobi).
    k = np.arange(result.trace["time"].size)
    np.testing.assert_array_equal(result.trace["u_load"], k + 1 - lag)
    assert result.metrics["order"] == order


def test_time_is_an_integer_step_counter_times_the_step():
    _result, pid, ctrl = run_mock(duration=1.0, step=1e-4)
    k = np.arange(10_000)
    assert pid.times == (k * 1e-4).tolist()  # exact: k*h, never a float sum
    assert [t for t, _ in ctrl.calls] == (k * 1e-4).tolist()


def test_controller_is_sampled_once_per_step_on_the_outputs_at_t_k():
    result, _, ctrl = run_mock()
    assert len(ctrl.calls) == result.metrics["steps"] == 500
    # the controller saw y(t_k): the recorded y at t_k equals what it was given
    np.testing.assert_array_equal([m.y for _, m in ctrl.calls], result.trace["y"])
    assert ctrl.calls[0][1].y == 0.0


def test_metrics_use_every_step_whatever_the_recording_rate(tmp_path):
    full, _, _ = run_mock()
    sparse, _, _ = run_mock(output={"every": 7, "plots": False})
    assert sparse.trace["time"].size == len(range(0, 500, 7))
    for key in ("energy", "mean_abs_error", "std_u", "mean_alpha"):
        assert sparse.metrics[key] == full.metrics[key]
    u = full.trace["u"]
    assert full.metrics["energy"] == pytest.approx(np.sum(u**2) * 1e-3, rel=1e-12)
    assert full.metrics["std_u"] == pytest.approx(np.std(u), rel=1e-9)
    mean_abs_e = np.mean(np.abs(full.trace["y"] - full.trace["y_ref"]))
    assert full.metrics["mean_abs_error"] == pytest.approx(mean_abs_e, rel=1e-12)


def test_outputs_written_and_trace_at_full_precision(tmp_path):
    result, _, _ = run_mock(tmp_path)
    header = (tmp_path / "trace.csv").read_text().splitlines()[0].split(",")
    assert tuple(header) == TRACE_COLUMNS
    data = np.loadtxt(tmp_path / "trace.csv", delimiter=",", skiprows=1)
    np.testing.assert_array_equal(data[:, TRACE_COLUMNS.index("y")], result.trace["y"])
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["status"] == "ok" and metrics["steps"] == 500
    rerun = sc.load(tmp_path / "scenario.yaml")
    assert rerun.resolved() == small_scenario().resolved()
    assert not list(tmp_path.glob(".*part"))


def test_failure_midway_keeps_the_trace_and_says_why(tmp_path):
    scen = small_scenario()
    result = run_scenario(scen, tmp_path, slaves=(mock_bench(fail_at=0.2), CountingPID()),
                          controller=PDController(scen.step))
    assert result.status == "failed"
    assert "scripted failure" in result.error
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["status"] == "failed" and "bench" in metrics["error"]
    rows = (tmp_path / "trace.csv").read_text().splitlines()
    assert len(rows) - 1 == metrics["steps"] == 200  # the steps done before t = 0.2 s


def test_unconnected_input_and_unknown_signal_are_refused():
    master = Master(step=1e-3)
    master.add_slave(mock_bench())
    with pytest.raises(ValueError, match=r"bench\.u is not connected"):
        master.run(1)
    master.connect("nowhere.u", "bench.u")
    with pytest.raises(ValueError, match=r"no signal 'nowhere\.u'"):
        master.run(1)


def test_two_runs_are_bit_identical():
    a, _, _ = run_mock()
    b, _, _ = run_mock()
    for c in TRACE_COLUMNS:
        np.testing.assert_array_equal(a.trace[c], b.trace[c])


class RaisingController(PDController):
    """A user controller with a bug: it raises at step 200."""

    def step(self, t, measured, reference):
        if len(self.calls) == 200:
            raise ZeroDivisionError("division by zero in the user's law")
        return super().step(t, measured, reference)


def test_a_controller_that_raises_fails_the_run_and_keeps_the_trace(tmp_path):
    scen = small_scenario()
    result = run_scenario(scen, tmp_path, slaves=(mock_bench(), CountingPID()), controller=RaisingController(scen.step))
    assert result.status == "failed"
    assert result.error == ("controller tests.cosim.test_master:RaisingController at t = 0.2 s: "
                            "ZeroDivisionError: division by zero in the user's law")
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["status"] == "failed" and metrics["steps"] == 200
    assert len((tmp_path / "trace.csv").read_text().splitlines()) - 1 == 200


def test_steps_done_of_a_failure_counts_the_completed_steps():
    from cosim.execution.slaves import SlaveError

    master = Master(step=1e-3)
    bench = mock_bench(fail_at=0.0105)
    master.add_slave(bench)
    master.add_source("u", np.zeros(100))
    master.connect("u", "bench.u")
    master.connect("u", "bench.u_load")
    with pytest.raises(SlaveError) as info:
        master.run(100)
    assert info.value.steps_done == 11


def test_a_slave_without_inputs_steps():
    from cosim.execution.slaves import PythonSlave

    clock = PythonSlave("clock", (), ("t",), [0.0], lambda x, u, p: [1.0], lambda x, u, p: [x[0]])
    master = Master(step=0.1)
    master.add_slave(clock)
    assert master.run(10) == 10


def test_a_stale_trace_is_removed_when_a_rerun_records_none(tmp_path):
    run_mock(tmp_path)
    assert (tmp_path / "trace.csv").exists()
    run_mock(tmp_path, output={"trace": False, "plots": False})
    assert not (tmp_path / "trace.csv").exists()
    assert json.loads((tmp_path / "metrics.json").read_text())["status"] == "ok"


def test_the_nanosecond_grid_gives_libcosims_points_and_step_sizes():
    """The Python loop (the C kernel's is tested with FMUs in tests/fmu/test_ssp.py): t_k = k*h_ns/1e9,
    each step t_{k+1} - t_k long."""
    from cosim.execution.slaves import PythonSlave

    calls: list[tuple[float, float]] = []

    class Clock(PythonSlave):
        def do_step(self, t, h):
            calls.append((t, h))
            super().do_step(t, h)

    master = Master(step=2e-4, nanosecond_grid=True)
    master.add_slave(Clock("clock", (), ("t",), [0.0], lambda x, u, p: [1.0], lambda x, u, p: [x[0]]))
    assert not master.uses_native()
    master.run(5000)
    t = np.arange(5001) * 200_000 / 1e9
    assert [c[0] for c in calls] == t[:-1].tolist()
    assert [c[1] for c in calls] == np.diff(t).tolist()
    assert len({h for _, h in calls}) > 1  # the sizes differ in their last bits


def test_exchange_in_initialization_needs_slaves_with_an_initialisation_mode():
    master = Master(step=1e-3, exchange_in_initialization=True)
    master.add_slave(mock_bench())
    master.add_source("u", np.zeros(10))
    master.connect("u", "bench.u")
    master.connect("u", "bench.u_load")
    with pytest.raises(ValueError, match="the slave 'bench' has no initialisation mode"):
        master.run(10)
