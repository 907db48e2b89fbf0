"""SlidingModeController.fmu under hostile states, inputs and steps (issue 25's controller FMU).

Each case runs in a child process (tests/fmu/scripts/controller_faults.py forks one per case
under an alarm), so a segfault or a hang is a counted outcome, not a dead test run. Every case
must end in fmi2Error with a logged message, or in a finite continuation at fmi2OK.
"""

from __future__ import annotations

import collections
import json
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.fmu
SCRIPT = Path(__file__).parent / "scripts" / "controller_faults.py"
ROOT = Path(__file__).resolve().parents[2]


def faults(fmus, *args: str) -> dict:
    proc = subprocess.run([sys.executable, str(SCRIPT), str(fmus["SlidingModeController"]), *args],
                          capture_output=True, text=True, timeout=1200, cwd=ROOT, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout)


def bad(report: dict) -> dict[str, str]:
    return {case: how for case, how in report["results"].items() if how not in ("refused", "finite")}


def test_random_corruptions_of_a_serialized_state_are_refused_or_continue_finite(fmus):
    report = faults(fmus, "random", "400", "2025")
    counts = collections.Counter(report["results"].values())
    assert bad(report) == {}, counts
    assert report["results"]["the state itself"] == "finite"
    assert counts["refused"] >= 200, counts  # most bytes are checked fields: 341 of 401 refused, measured
    messages = [m for case, m in report["messages"].items() if report["results"][case] == "refused"]
    assert all(m and "\n" not in m for m in messages)


def test_every_word_of_a_serialized_state_set_to_hostile_patterns_is_refused_or_continues_finite(fmus):
    report = faults(fmus, "words")
    assert bad(report) == {}, collections.Counter(report["results"].values())


def test_a_corrupted_level_count_is_refused_naming_the_field(fmus):
    # the differentiator's level count (the byte that segfaulted the next step, issue 25)
    report = faults(fmus, "field", "n_levels", "100")
    assert report["results"] == {"n_levels = 100": "refused", "the state itself": "finite"}
    assert "n_levels" in report["messages"]["n_levels = 100"]


def test_inputs_of_1e308_give_fmi2error_not_nan(fmus):
    report = faults(fmus, "huge-input")
    assert report["results"] == {"1e308": "refused", "-1e308": "refused", "the state itself": "finite"}
    assert "not finite" in report["messages"]["1e308"]


def test_a_step_of_too_many_samples_is_refused(fmus):
    report = faults(fmus, "huge-step")
    assert report["results"] == {"1e12 samples": "refused", "the state itself": "finite"}
    assert "samples" in report["messages"]["1e12 samples"]
