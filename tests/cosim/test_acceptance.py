"""docs/model.md §8's acceptance bands of Table I and §9's bands in motion, asserted from the golden runs
of the paper scenarios.

The goldens are the calibrated bench's runs (scenarios/paper/_base.yaml), the bench the fidelity
search found inside docs/model.md §2.2's ranges and §9's choices (docs/reproduction.md, "The search").
Every band is asserted; none is an expected failure.
"""

from __future__ import annotations

import json
import math

import pytest

from cosim.reports import table
from cosim.studies import golden


def golden_metrics() -> dict[str, dict]:
    return {law: json.loads((golden.GOLDEN_DIR / f"paper-{law}" / "metrics.json").read_text())
            for law in table.LAWS}


BANDS = [rule.name for rule in (*table.BANDS, *table.MOTION_BANDS)]


@pytest.mark.parametrize("band", BANDS)
def test_golden_runs_meet_the_acceptance_band(band):
    m = golden_metrics()
    assert table.motion(m) is not None, "the golden metrics have no by_phase: regenerate them by the command"
    found = {b.name: b for b in (*table.acceptance(m), *table.motion_acceptance(m))}[band]
    assert found.holds, f"{band}: {found.value} (wanted {found.wanted})"


def test_the_bands_can_fail():
    m = golden_metrics()
    swapped = {**m, "switching": m["twisting"], "twisting": m["switching"]}
    assert not all(b.holds for b in table.acceptance(swapped))


def test_the_paper_meets_its_own_bands_and_a_miss_is_measured():
    paper = {law: dict(values) for law, values in table.PAPER_TABLE.items()}
    assert all(b.holds for b in table.acceptance(paper)), table.acceptance(paper)
    for rule in table.BANDS:
        assert rule.misses(paper) == [0.0] * len(rule.terms), rule.name
    # the switching law's energy raised to 0.7 of twisting's: the saving (30 %) misses 40 % by 0.1,
    # and the continuous law's energy is now below the switching law's
    paper["switching"]["energy"] = 0.7 * paper["twisting"]["energy"]
    saving = next(r for r in table.BANDS if r.name == "energy saving of switching vs twisting")
    assert saving.misses(paper) == [pytest.approx(0.1)]
    assert saving.unit == pytest.approx(0.4)
    assert [b.name for b in table.acceptance(paper) if not b.holds] == [saving.name]
    # an ordering is two ratios above 1; each reversal is its own miss
    paper["linear"]["energy"] = 2 * paper["switching"]["energy"]
    order = next(r for r in table.BANDS if r.name == "Energy linear < switching < twisting")
    assert order.misses(paper) == [pytest.approx(0.5), 0.0]


def test_expressions_read_dotted_paths_and_nothing_else():
    m = {"a": {"energy": 2.0, "by_phase": {"motion": {"energy": 0.5}}, "mean_alpha": None}}
    assert table.value_of("1 - a.by_phase.motion.energy / a.energy", m) == 0.75
    assert table.value_of("a.energy ** 2 - -1", m) == 5.0
    assert math.isnan(table.value_of("a.mean_alpha", m)) and math.isnan(table.value_of("a.colour", m))
    assert math.isnan(table.value_of("a.energy / (a.energy - 2)", m))
    assert table.names_in("1 - a.by_phase.motion.energy / b.energy") == [["a", "by_phase", "motion", "energy"],
                                                                         ["b", "energy"]]
    for bad in ("__import__('os')", "a.energy if a else 1", "[a.energy]", "a.energy; 1"):
        assert table.check_expression(bad), bad
