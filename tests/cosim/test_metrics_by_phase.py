"""Metrics by phase of the paper's reference (docs/model.md §9): MetricSums, metrics.json, Table I."""

from __future__ import annotations

import json

import numpy as np
import pytest

from cosim import scenario as sc
from cosim.execution.recorder import PAPER_PHASES, MetricSums
from cosim.execution.run import run_scenario
from cosim.reports import table
from cosim.studies import golden

from .mock import CountingPID, PDController, mock_bench

H = 0.25  # a step in binary fractions: t_k = k*H falls exactly on 20 s and 40 s


def synthetic() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """60 s: in motion u = +-2 alternating, e = 1 mm, alpha = 0.25; at rest u = 0.5, e = -3 mm, alpha = 1."""
    t = np.arange(240) * H
    rest = (t >= 20.0) & (t < 40.0)
    u = np.where(rest, 0.5, np.where(np.arange(240) % 2 == 0, 2.0, -2.0))
    e = np.where(rest, -3e-3, 1e-3)
    alpha = np.where(rest, 1.0, 0.25)
    return t, u, e, alpha


def test_metric_sums_split_a_known_input_by_phase() -> None:
    t, u, e, alpha = synthetic()
    sums = MetricSums(PAPER_PHASES)
    for lo, hi in ((0, 37), (37, 81), (81, 160), (160, 161), (161, 240)):  # chunks across both borders
        sums.add(u[lo:hi], e[lo:hi], alpha[lo:hi], t[lo:hi])
    m = sums.metrics(H)
    motion, rest = m["by_phase"]["motion"], m["by_phase"]["rest"]
    assert set(motion) == set(rest) == {"energy", "mean_abs_error", "std_u", "mean_alpha"}
    # 160 samples in motion, 80 at rest; each phase's energy over its own samples only
    assert motion == pytest.approx({"energy": 160 * 4.0 * H, "mean_abs_error": 1e-3, "std_u": 2.0, "mean_alpha": 0.25})
    assert rest == pytest.approx({"energy": 80 * 0.25 * H, "mean_abs_error": 3e-3, "std_u": 0.0, "mean_alpha": 1.0})
    assert m["energy"] == pytest.approx(motion["energy"] + rest["energy"])
    whole = MetricSums()
    whole.add(u, e, alpha)
    assert {k: v for k, v in m.items() if k != "by_phase"} == pytest.approx(whole.metrics(H))
    assert "by_phase" not in whole.metrics(H)


def test_a_phase_without_samples_and_a_missing_clock() -> None:
    t, u, e, alpha = synthetic()
    sums = MetricSums(PAPER_PHASES)
    sums.add(u[:80], e[:80], alpha[:80], t[:80])  # 20 s: no sample at rest yet
    assert sums.metrics(H)["by_phase"]["rest"] == {"energy": 0.0, "mean_abs_error": None, "std_u": None,
                                                    "mean_alpha": None}
    with pytest.raises(ValueError, match="times"):
        sums.add(u, e, alpha)


def _mock_run(reference: dict, tmp_path=None):
    s = sc.from_data({"name": "mock", "duration": 60.0, "step": 0.01, "reference": reference,
                      "output": {"plots": False}})
    return run_scenario(s, tmp_path, slaves=(mock_bench(), CountingPID()), controller=PDController(s.step))


def test_a_run_on_the_paper_reference_writes_its_phases(tmp_path) -> None:
    result = _mock_run({"kind": "paper"}, tmp_path)
    assert result.ok, result.error
    written = json.loads((tmp_path / "metrics.json").read_text())["by_phase"]
    tr = result.trace
    for name, inside in (("motion", (tr["time"] < 20.0) | (tr["time"] >= 40.0)),
                         ("rest", (tr["time"] >= 20.0) & (tr["time"] < 40.0))):
        u = tr["u"][inside]
        assert written[name]["energy"] == pytest.approx(np.sum(u * u) * 0.01, rel=1e-12)
        assert written[name]["mean_abs_error"] == pytest.approx(np.mean(np.abs(tr["e"][inside])), rel=1e-12)
        assert written[name]["std_u"] == pytest.approx(np.std(u), rel=1e-9)
        assert written[name]["mean_alpha"] == pytest.approx(1.0)
    assert _mock_run({"kind": "sine", "amplitude": 0.01, "frequency": 0.1}).metrics.get("by_phase") is None


def _with_phases(m: dict) -> dict:
    """Table I's four laws, each with made-up metrics in motion."""
    moving = {"switching": (90.0, 5e-4, 1.4, 0.5), "twisting": (100.0, 2e-4, 2.0, 0.0),
              "linear": (10.0, 1e-2, 0.5, 1.0), "continuous": (80.0, 6e-4, 1.3, 0.3)}
    return {law: {**m[law], "by_phase": {"motion": dict(zip(("energy", "mean_abs_error", "std_u", "mean_alpha"),
                                                            moving[law])), "rest": {}}} for law in table.LAWS}


def test_table_shows_the_rows_and_bands_in_motion() -> None:
    m = {law: dict(values) for law, values in table.PAPER_TABLE.items()}
    assert "in motion" not in table.markdown(m) and table.motion_acceptance(m) == []
    text = table.markdown(_with_phases(m))
    assert "| Energy, in motion | 90.00 | 100.00 | 10.00 | 80.00 | - | - | - | - |" in text
    assert "| Mean(alpha), in motion | 0.5 | 0 (fixed) | 1 (fixed) | 0.3 | - | - | - | - |" in text
    bands = {b.name: b for b in table.motion_acceptance(_with_phases(m))}
    assert bands["Mean(alpha) switching in motion"].holds
    assert not bands["Energy switching / twisting in motion"].holds  # 0.9 > 0.85
    assert "simulation in motion" in table.csv_text(_with_phases(m))


def test_golden_comparison_checks_phases_only_once_the_golden_has_them(tmp_path) -> None:
    folder = golden.GOLDEN_DIR / "paper-switching"
    ref = golden.read_trace(folder / "trace.csv")
    metrics = {k: v for k, v in json.loads((folder / "metrics.json").read_text()).items() if k != "by_phase"}
    phases = {"motion": {"energy": 50.0, "mean_abs_error": 4e-4, "std_u": 1.5, "mean_alpha": 0.4}, "rest": {}}
    with_phases = {**metrics, "by_phase": phases}
    for name, golden_metrics in (("before", metrics), ("after", with_phases)):  # the golden regenerated
        (tmp_path / name).mkdir()
        (tmp_path / name / "trace.csv").write_text((folder / "trace.csv").read_text())
        (tmp_path / name / "metrics.json").write_text(json.dumps(golden_metrics))
    assert golden.compare(ref, with_phases, tmp_path / "before") == []  # a golden without phases
    assert golden.compare(ref, with_phases, tmp_path / "after") == []
    changed = {**with_phases, "by_phase": {**phases, "motion": {**phases["motion"], "energy": 51.0}}}
    assert [p for p in golden.compare(ref, changed, tmp_path / "after") if "(motion)" in p] == [
        f"metric energy (motion): 51.0, golden 50.0 (rtol {golden.METRIC_RTOL['energy']:g})"]
    assert golden.compare(ref, changed, tmp_path / "before") == []
