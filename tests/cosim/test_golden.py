"""Golden traces of the shipped paper scenarios: band comparison per signal, metrics, determinism.

Regenerate with ``python -m cosim.studies.golden --regen`` after a reviewed change of behaviour.
"""

from __future__ import annotations

import numpy as np
import pytest

from cosim import scenario as sc
from cosim.execution.recorder import TRACE_COLUMNS
from cosim.execution.run import run_scenario
from cosim.studies import golden

pytestmark = pytest.mark.fmu

SCENARIOS = golden.golden_scenarios()


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_run_matches_its_golden_trace(path):
    s = golden.golden_variant(path)
    folder = golden.GOLDEN_DIR / s.name
    assert (folder / "trace.csv").exists(), f"no golden for {s.name}: run python -m cosim.studies.golden --regen"
    result = run_scenario(s, None)
    assert result.ok, result.error
    problems = golden.compare(result.trace, result.metrics, folder)
    assert not problems, "\n".join(problems)


def test_the_comparison_catches_a_change_of_behaviour():
    folder = golden.GOLDEN_DIR / "paper-switching"
    ref = golden.read_trace(folder / "trace.csv")
    metrics = __import__("json").loads((folder / "metrics.json").read_text())
    assert golden.compare(ref, metrics, folder) == []
    shifted = {k: v.copy() for k, v in ref.items()}
    window = (shifted["time"] > 30) & (shifted["time"] < 31)
    shifted["y"][window] += 1e-3  # a 1 mm excursion for one second, at rest
    moving = (shifted["time"] > 50) & (shifted["time"] < 51)
    shifted["u"][moving] *= 1.5  # chattering 50 % stronger, in motion
    problems = golden.compare(shifted, {**metrics, "energy": metrics["energy"] * 1.01}, folder)
    assert any(p.startswith("y:") for p in problems)
    assert any(p.startswith("u:") for p in problems)
    assert any(p.startswith("metric energy") for p in problems)


#: Changes a user could make by mistake in the paper's switching scenario, each of which the
#: golden comparison must report (docs/model.md §5.1).
MISTAKES = {
    "k1 5 % off": {"controller": {"k1": 3000.0 * 1.05}},
    "eps_s halved": {"controller": {"eps_s": 0.005}},
    "valve lag doubled": {"bench": {"tau_valve": 2 * 0.0005722}},
    "one step of delay": {"controller": {"delay_samples": 1}},
}


@pytest.mark.slow
@pytest.mark.parametrize("change", MISTAKES.values(), ids=MISTAKES.keys())
def test_the_comparison_catches_a_users_mistake(change):
    path = next(p for p in SCENARIOS if p.stem == "switching")
    data = golden.golden_variant(path).resolved()
    for section, values in change.items():
        assert set(values) <= set(data[section]), "the mistake must change a key the scenario has"
        data[section] = {**data[section], **values}
    result = run_scenario(sc.from_data(data), None)
    assert result.ok, result.error
    problems = golden.compare(result.trace, result.metrics, golden.GOLDEN_DIR / data["name"])
    # the metrics move far outside their tolerance, not just across it
    ref = __import__("json").loads((golden.GOLDEN_DIR / data["name"] / "metrics.json").read_text())
    departure = abs(result.metrics["energy"] / ref["energy"] - 1.0)
    assert any(p.startswith("metric energy") for p in problems) and departure > 100 * golden.METRIC_RTOL["energy"]


def test_two_runs_on_one_machine_are_bit_identical():
    data = sc.load(sc.DEFAULT_SCENARIO).resolved()
    s = sc.from_data({**data, "duration": 3.0, "output": {"plots": False, "trace": False}})
    a, b = run_scenario(s, None), run_scenario(s, None)
    for c in TRACE_COLUMNS:
        np.testing.assert_array_equal(a.trace[c], b.trace[c], err_msg=c)
    for key in ("energy", "mean_abs_error", "std_u", "mean_alpha"):
        assert a.metrics[key] == b.metrics[key]
