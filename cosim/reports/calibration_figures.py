"""The figures of a calibration (docs/calibration.md): ``fit.png`` and ``convergence.png``.

Drawn by :func:`cosim.studies.calibrate.run_calibration` from its result; this module reads the
result's fields only, so that reports stay below the studies (docs/architecture.md).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from .plots import save_figure

_UNITS = {"y": (1e3, "mm"), "F_ext": (1.0, "N")} | {c: (1e-5, "bar") for c in ("p_P", "p_N", "p_P_load", "p_N_load")}


def _subplots(rows: int, columns: int, figsize: tuple[float, float], sharex: bool = False):
    """A figure on an Agg canvas of its own and its axes (squeezed to a 2-d array): the process's
    matplotlib backend is left as it is (a notebook's inline figures keep showing)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # deferred: matplotlib, about 0.5 s
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)
    return fig, fig.subplots(rows, columns, sharex=sharex, squeeze=False)


def fit(result: Any, problem: dict[str, Any], path: Path) -> Path:
    """``fit.png``: the calibrated bench against the measured trace (a trace fit: each channel and its
    error over time), or each metric target and relation against its band or goal (a metrics fit).
    ``result`` is a :class:`cosim.studies.calibrate.CalibrationResult`, ``problem`` its problem."""
    if problem["kind"] == "metrics":
        goals = [(t["label"], key, goal, got[key])
                 for t, got in zip(problem["targets"], result.details["metrics"], strict=True)
                 for key, goal in t["metrics"].items()]
        goals += [(r["label"], expression, r, value) for r in problem["relations"]
                  for expression, value in zip(r["expressions"], result.details["relations"][r["label"]], strict=True)]
        fig, axes = _subplots(len(goals), 1, (7.0, 1.0 + 0.9 * len(goals)))
        for ax, (label, key, goal, value) in zip(axes[:, 0], goals, strict=True):
            if goal["band"] is not None:
                lo, hi = goal["band"]
                reach = abs(value - (lo if math.isfinite(lo) else hi)) + goal["unit"]  # a one-sided band, drawn
                ax.axvspan(lo if math.isfinite(lo) else hi - reach, hi if math.isfinite(hi) else lo + reach,
                           color="tab:green", alpha=0.3, label="band")
            else:
                ax.axvline(goal["target"], color="tab:green", lw=2, label="target")
            ax.plot([value], [0], "o", color="tab:blue", label="calibrated")
            ax.set_yticks([])
            ax.set_title(f"{label}: {key}", fontsize=8)
        axes[0, 0].legend(fontsize=7)
        fig.tight_layout()
        return save_figure(fig, path)
    fit, n, h = problem["fit"], len(problem["u"]), problem["step"]
    t = np.arange(1, n + 1) * h
    fig, axes = _subplots(2, len(fit), (4.2 * len(fit), 5.5), sharex=True)
    for j, c in enumerate(fit):
        factor, unit = _UNITS[c]
        error = result.residuals[j * n:(j + 1) * n] * problem["spread"][c] * math.sqrt(n)
        measured = problem["measured"][c]
        axes[0, j].plot(t, measured * factor, lw=0.6, color="0.5", label="measured")
        axes[0, j].plot(t, (measured + error) * factor, lw=0.9, color="tab:blue", label="simulated")
        axes[0, j].set_ylabel(f"{c} ({unit})")
        axes[0, j].set_title(f"{c}: rms error {result.details['rms'][c] * factor:.3g} {unit}", fontsize=9)
        axes[1, j].plot(t, error * factor, lw=0.6, color="tab:red")
        axes[1, j].set_ylabel(f"simulated - measured ({unit})")
        axes[1, j].set_xlabel("time (s)")
        for ax in axes[:, j]:
            ax.grid(True, alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(f"{result.calibration.name}: the bench at the calibrated values, open loop on the measured inputs")
    fig.tight_layout()
    return save_figure(fig, path)


def convergence(result: Any, path: Path) -> Path:
    """``convergence.png``: the loss of each evaluation and the best so far."""
    losses = np.array([np.nan if v is None else v for v in result.history], dtype=float)
    index = np.arange(1, losses.size + 1)
    fig, axes = _subplots(1, 1, (7.0, 4.0))
    ax = axes[0, 0]
    ax.plot(index, losses, ".", ms=3, color="0.5", label="each evaluation")
    ax.plot(index, np.fmin.accumulate(np.where(np.isnan(losses), np.inf, losses)), color="tab:blue",
            label="best so far")
    if np.nanmin(losses) > 0:
        ax.set_yscale("log")
    ax.set_xlabel("evaluation")
    ax.set_ylabel("loss")
    ax.set_title(f"{result.calibration.name}: {result.calibration.optimizer.method}, {result.status}")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path)
