"""Golden traces: the shipped paper scenarios' traces, produced by the code and compared in bands.

``python -m cosim.studies.golden --regen`` runs every shipped paper scenario and writes
``tests/golden/<scenario>/trace.csv`` and ``metrics.json``; the diff is reviewed, never edited by
hand. :func:`compare` checks a fresh run against them, signal by signal, inside a tolerance band
widened around steep changes (FMPy's ``validate_signal``), and the metrics to a relative tolerance.

The goldens record every ``GOLDEN_EVERY``-th macro step (20 ms), which keeps them small enough to
review; the metrics always come from every step.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import scenario as sc
from ..execution.recorder import TRACE_COLUMNS
from ..execution.run import run_scenario
from ..reports.run_figures import RUN_FIGURES

GOLDEN_DIR = Path(__file__).resolve().parents[2] / "tests" / "golden"
GOLDEN_EVERY = 100


@dataclass(frozen=True)
class Band:
    """Band of ``validate_signal``: ``dy`` is the half-height as a fraction of the golden signal's
    range, ``dx`` the width in recorded samples over which the band follows the signal's min/max."""

    dy: float
    dx: int


#: Per-signal tolerances. Smooth signals get tight bands; signals that chatter at the sampling
#: rate (the command, the exponent, sigma_dot, accelerations) are sampled every 20 ms at an
#: arbitrary phase of the chattering, so their band is the chattering envelope over 0.5 s
#: (dx = 25 samples) with a small margin: it catches a change of the chattering's amplitude or a
#: saturation, not the phase of each switch.
TOLERANCES: dict[str, Band] = {
    "time": Band(1e-12, 1),  # integer step counter times the step: exact
    "y_ref": Band(1e-9, 1),  # closed form
    "F_ref": Band(1e-9, 1),  # closed form
    "y": Band(2e-3, 3),  # 2e-3 of the 80 mm stroke used: 160 um, well above any tracking change
    "e": Band(0.05, 5),  # 5 % of the error's range: a tracking change of the law shows up here
    "v": Band(0.02, 5),
    "v_hat": Band(0.02, 5),
    "sigma": Band(0.05, 10),
    "F_ext": Band(0.01, 3),  # the load loop is smooth: 1 % of its 1000 N range
    "u_load": Band(0.02, 5),
    "p_P": Band(0.01, 5),
    "p_N": Band(0.01, 5),
    "p_P_load": Band(0.01, 3),
    "p_N_load": Band(0.01, 3),
    "u": Band(0.05, 25),  # chattering: envelope over 0.5 s
    "alpha": Band(0.05, 25),
    "sigma_dot": Band(0.05, 25),
    "a": Band(0.05, 25),
    "a_hat": Band(0.05, 25),
}

#: Metrics compared, with their relative tolerance (docs/model.md §5.1). A run gives the golden's
#: bits on every machine (the portable functions; tests/portability proves it under a perturbed
#: libm), so the tolerance only has to absorb what one last bit of the start state does: at most
#: 3e-13 on the six goldens that forget it (tools/golden_spread.py), 3000 times below 1e-9, while
#: the mistakes of test_golden.py move the energy by 6 % and more. The two chaotic nominal
#: goldens (twisting, continuous) turn one bit into 3e-4: no tolerance tells that from a change of
#: behaviour there, so they hold only because the bits are the same everywhere.
METRIC_RTOL = {"energy": 1e-9, "mean_abs_error": 1e-9, "std_u": 1e-9, "mean_alpha": 1e-9, "steps": 0.0}


def golden_scenarios() -> list[Path]:
    """The scenarios that have goldens: every shipped paper scenario."""
    return [p for p in sc.shipped() if p.parent.name == "paper"]


def golden_variant(path: Path) -> sc.Scenario:
    """The scenario as the goldens record it: every ``GOLDEN_EVERY``-th step, no figures."""
    s = sc.load(path)
    data = s.resolved()
    data["output"] = {**data["output"], "every": GOLDEN_EVERY, "plots": False, "trace": True}
    return sc.from_data(data)


def read_trace(path: Path) -> dict[str, np.ndarray]:
    table = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    header = path.read_text(encoding="ascii").split("\n", 1)[0].split(",")
    return {c: table[:, i] for i, c in enumerate(header)}


def compare(trace: dict[str, np.ndarray], metrics: dict, golden: Path) -> list[str]:
    """Problems of a run against the golden in folder ``golden`` (empty: it matches)."""
    from fmpy.util import validate_signal

    ref = read_trace(golden / "trace.csv")
    ref_metrics = json.loads((golden / "metrics.json").read_text())
    problems = []
    if set(ref) != set(TRACE_COLUMNS):
        problems.append(f"columns differ: {sorted(set(ref) ^ set(TRACE_COLUMNS))}")
    n = ref["time"].size
    if trace["time"].size != n:
        return [*problems, f"{trace['time'].size} samples, the golden has {n}"]
    t = ref["time"]
    for name in TRACE_COLUMNS:
        tol = TOLERANCES[name]
        y_ref, y = ref[name].copy(), trace[name]
        if np.all(np.isnan(y_ref)) and np.all(np.isnan(y)):
            continue  # a signal this controller does not have
        if np.any(np.isnan(y_ref) != np.isnan(y)):
            problems.append(f"{name}: NaN where the golden has a value, or the reverse")
            continue
        _, _, _, outside = validate_signal(t, y, t.copy(), y_ref, num=n, dx=tol.dx, dy=tol.dy)
        if np.any(outside):
            first = int(np.argmax(outside))
            problems.append(f"{name}: {int(outside.sum())} of {n} samples outside the band "
                            f"(first at t = {t[first]:.4g} s: {y[first]:.6g} vs {y_ref[first]:.6g})")
    compared = [(key, metrics.get(key), ref_metrics.get(key), rtol) for key, rtol in METRIC_RTOL.items()]
    # the metrics by phase (docs/model.md §9), once the golden has them (goldens written before
    # they existed have none: regenerating adds them)
    for phase, ref_phase in ref_metrics.get("by_phase", {}).items():
        got = metrics.get("by_phase", {}).get(phase, {})
        compared += [(f"{key} ({phase})", got.get(key), ref_phase.get(key), METRIC_RTOL[key]) for key in ref_phase]
    for name, a, b, rtol in compared:
        if (a is None) != (b is None) or (a is not None and abs(a - b) > rtol * abs(b)):
            problems.append(f"metric {name}: {a!r}, golden {b!r} (rtol {rtol})")
    return problems


def regenerate(out: Path = GOLDEN_DIR) -> list[Path]:
    """Run every golden scenario and write its trace and metrics under ``out``."""
    written = []
    for path in golden_scenarios():
        s = golden_variant(path)
        folder = out / s.name
        tmp = out / f".{s.name}.new"
        shutil.rmtree(tmp, ignore_errors=True)
        result = run_scenario(s, tmp, figures=RUN_FIGURES)
        if not result.ok:
            raise SystemExit(f"cosim.studies.golden: {s.name} failed: {result.error}")
        keep = {k: result.metrics[k] for k in ("energy", "mean_abs_error", "max_abs_error", "std_u",
                                               "mean_u", "mean_alpha", "steps", "status", "order", "by_phase")
                if k in result.metrics}
        (tmp / "metrics.json").write_text(json.dumps(keep, indent=2) + "\n")
        (tmp / "scenario.yaml").unlink()
        shutil.rmtree(folder, ignore_errors=True)
        tmp.rename(folder)
        written.append(folder)
        print(f"{s.name}: energy {keep['energy']:.4g}, mean|e| {keep['mean_abs_error']:.3g}, "
              f"std(u) {keep['std_u']:.3g}, mean(alpha) {keep['mean_alpha']}", file=sys.stderr)
    return written


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m cosim.studies.golden", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--regen", action="store_true", help="rerun the scenarios and rewrite tests/golden/")
    p.add_argument("--out", default=str(GOLDEN_DIR), help="golden folder (default: tests/golden)")
    args = p.parse_args(argv)
    if not args.regen:
        p.print_help()
        return 2
    for folder in regenerate(Path(args.out)):
        print(folder)
    return 0


if __name__ == "__main__":
    sys.exit(main())
