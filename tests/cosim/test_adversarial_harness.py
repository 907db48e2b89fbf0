"""tools/adversarial_pass.py (issue 25's adversarial pass, run by hand: about 15 min) stays runnable:
a few of its cheapest cases, run and judged as the pass does, are handled; its judge calls a
traceback, a crash, a quoted secret and a second line what they are."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def harness():
    spec = importlib.util.spec_from_file_location("adversarial_pass", ROOT / "tools" / "adversarial_pass.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["adversarial_pass"] = module
    spec.loader.exec_module(module)
    return module


CHEAP = [
    ("scenario", "an empty file"),
    ("scenario", "--set without ="),
    ("scenario", "run a missing file"),
    ("python API", "run(nokey=1)"),
]


def test_the_cheapest_cases_run_and_are_handled(harness, tmp_path):
    cases = {(c.surface, c.name): c for c in harness.all_cases()}
    assert len(cases) == len(harness.all_cases())  # names are unique within a surface
    for key in CHEAP:
        verdict, why, _, _ = harness.run_case(cases[key], tmp_path / f"{len(list(tmp_path.iterdir())):03d}")
        assert verdict == "handled", (key, why)


def test_the_pass_has_at_least_the_first_passs_cases_on_each_surface(harness):
    counts: dict[str, int] = {}
    for case in harness.all_cases():
        counts[case.surface] = counts.get(case.surface, 0) + 1
    # issue 25's first pass: SSP 85, foreign FMUs 20, calibrations 77, sweeps 24 (the controller
    # FMU's 43 are the outcomes of its script's runs, counted when it runs)
    assert counts["ssp"] >= 85 and counts["foreign FMU"] >= 20
    assert counts["calibration"] >= 77 and counts["sweep"] >= 24


def test_the_judge_calls_bad_what_breaks_the_rules(harness, tmp_path):
    work, tmp = tmp_path / "work", tmp_path / "tmp"
    work.mkdir()
    tmp.mkdir()
    spec = harness.Spec(["run", "x.yaml"], names=("x.yaml",))

    def verdict(rc, stderr, stdout=""):
        return harness.judge(spec, work, tmp, {}, harness.Outcome(rc, stdout, stderr, 0.1), None)

    assert verdict(2, "cosim: x.yaml:1: the file is empty\n") is None
    assert "traceback" in verdict(1, "Traceback (most recent call last):\n  x\nValueError: y\n")
    assert "crashed" in verdict(-11, "")
    assert "secret" in verdict(2, f"cosim: x.yaml: {harness.MARK}\n")
    assert "2 lines" in verdict(2, "cosim: x.yaml: a\ncosim: x.yaml: b\n")
    assert "exit 0" in verdict(0, "")
    (tmp / "left.part").write_text("x")
    assert "TMPDIR" in verdict(2, "cosim: x.yaml:1: the file is empty\n")
