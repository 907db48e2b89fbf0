"""The figures of a sweep, ``pareto.png`` and ``spread.png``, drawn from its table's rows alone.

This module imports matplotlib only when it draws, and nothing of the sweeps' own (Dask, the
scenario schema: about 1.5 s of imports), so that the drawing process a ``cosim sweep`` forks at
its start (:mod:`cosim.reports.drawing`) can draw them. :func:`write` draws the two figures on two
cores where it can fork (a process with no other thread alive, such as that drawing process).

Bare Figures with fixed margins, labels and titles at fixed places and the legend below the
axes: a tight layout measures every tick label, and a legend put where it hides fewest points
measures it against every point; the two took most of the plots' time.
"""

from __future__ import annotations

import math
import os
import threading
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .plots import DPI, IMPORT_THREAD, fork_to_draw, import_matplotlib, save_figure, stop_child

#: The metrics of a run that the sweep's table and figures show (``metrics.json``'s keys)
METRICS = ("energy", "mean_abs_error", "std_u", "mean_alpha")
METRIC_LABELS = {"energy": "Energy (V^2 s)", "mean_abs_error": "Mean(|e_y|) (m)", "std_u": "Std(u) (V)",
                 "mean_alpha": "Mean(alpha)"}
#: The figures, by file name without its extension
NAMES = ("pareto", "spread")


@dataclass(frozen=True)
class SweepFigures:
    """What the figures show: the sweep's name, the rows of its table (``sweep.csv``'s, as dicts
    with ``base``, ``status``, the swept keys and :data:`METRICS`), the swept keys, and whether
    the sweep is a grid (its points on the Pareto front are then named)."""

    name: str
    rows: list[dict[str, Any]]
    swept: tuple[str, ...]
    grid: bool

    @property
    def ok(self) -> int:
        return sum(r["status"] == "ok" for r in self.rows)


def ok_values(rows: list[dict[str, Any]], base: str, key: str) -> list[float]:
    return [r[key] for r in rows if r["base"] == base and r["status"] == "ok" and finite(r[key])]


def finite(value: Any) -> bool:
    return isinstance(value, int | float) and math.isfinite(value)


def bases(rows: list[dict[str, Any]]) -> list[str]:
    """The base names in the order of the sweep file."""
    return list(dict.fromkeys(r["base"] for r in rows))


def pareto_front(points: Iterable[tuple[float, float]]) -> list[tuple[float, float]]:
    """The points no other point beats on both coordinates (lower is better), by the first one."""
    front: list[tuple[float, float]] = []
    for x, y in sorted(points):
        if not front or y < front[-1][1]:
            front.append((x, y))
    return front


#: The Pareto plot's layout (in): width, axes height, margins (left: the log axis's labels;
#: right: the labels of the front's last points), one legend row.
PARETO_WIDTH_IN, PARETO_AXES_IN, LEGEND_ROW_IN = 7.0, 4.0, 0.25
PARETO_LEFT_IN, PARETO_RIGHT_IN, PARETO_TOP_IN, PARETO_BOTTOM_IN = 1.1, 0.8, 0.45, 0.6
LEGEND_COLUMNS = 4


def _plain_log_labels(axis) -> None:
    """A log axis labelled ``3e-04``, ``12`` in plain text: the default ``3x10^-4`` is mathtext,
    which parsing took about a third of the plots' time."""
    from matplotlib.ticker import LogFormatter

    axis.set_major_formatter(LogFormatter(labelOnlyBase=False))
    axis.set_minor_formatter(LogFormatter(labelOnlyBase=False))


def _fixed_places(ax, left: float, below: float) -> None:
    """The y label ``left`` of the axes and the x label ``below`` them (fractions of the axes):
    placing them from the tick labels measures every tick label at every draw. A title given
    its ``y`` is not moved either (see its call)."""
    ax.yaxis.set_label_coords(-left, 0.5)
    ax.xaxis.set_label_coords(0.5, -below)


def prepare() -> None:
    """Draw a figure with a title and a legend once, empty: a process's first figure pays for
    loading the font and the Agg machinery; the drawing process pays it while the sweep starts
    (and the child it forks for ``spread.png`` inherits it)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    import_matplotlib()
    fig = Figure(figsize=(2.0, 2.0), dpi=DPI)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.plot([1.0, 2.0], [1.0, 2.0], label="0.5")
    ax.set_title("title")
    fig.legend(frameon=False)
    fig.canvas.draw()


def pareto(data: SweepFigures, out: Path) -> Path:
    """``pareto.png``: energy against the mean tracking error of every ``ok`` run, per base, and
    the Pareto front of them all."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    import_matplotlib()  # already done, or under way on its thread: wait for it
    rows, names = data.rows, bases(data.rows)
    legend_rows = math.ceil((len(names) + 1) / LEGEND_COLUMNS)
    height = PARETO_AXES_IN + PARETO_TOP_IN + PARETO_BOTTOM_IN + LEGEND_ROW_IN * legend_rows
    fig = Figure(figsize=(PARETO_WIDTH_IN, height), dpi=DPI)
    FigureCanvasAgg(fig)
    fig.subplots_adjust(left=PARETO_LEFT_IN / PARETO_WIDTH_IN, right=1 - PARETO_RIGHT_IN / PARETO_WIDTH_IN,
                        top=1 - PARETO_TOP_IN / height,
                        bottom=(PARETO_BOTTOM_IN + LEGEND_ROW_IN * legend_rows) / height)
    ax = fig.add_subplot()
    everything: list[tuple[float, float]] = []
    point_of: dict[tuple[float, float], dict[str, Any]] = {}
    for name in names:
        pts = [(r["energy"], r["mean_abs_error"]) for r in rows if r["base"] == name and r["status"] == "ok"
               and finite(r["energy"]) and finite(r["mean_abs_error"])]
        everything += pts
        point_of |= {(r["energy"], r["mean_abs_error"]): r for r in rows if r["base"] == name}
        if pts:
            ax.scatter(*zip(*pts, strict=True), s=18, alpha=0.75, label=name)
    front = pareto_front(everything)
    if front:
        ax.step(*zip(*front, strict=True), where="post", color="black", lw=1.2, ls="--", label="Pareto front")
        ax.scatter(*zip(*front, strict=True), s=60, facecolors="none", edgecolors="black")
    if everything and min(min(p) for p in everything) > 0:
        ax.set_xscale("log")
        ax.set_yscale("log")
        _plain_log_labels(ax.xaxis)
        _plain_log_labels(ax.yaxis)
    ax.set_xlabel(METRIC_LABELS["energy"])
    ax.set_ylabel(METRIC_LABELS["mean_abs_error"])
    _fixed_places(ax, 0.75 / (PARETO_WIDTH_IN - PARETO_LEFT_IN - PARETO_RIGHT_IN), 0.35 / PARETO_AXES_IN)
    ax.set_title(f"{data.name}: energy vs tracking error (lower left is better)", y=1.0)
    ax.grid(True, which="both", alpha=0.3)
    if data.grid and len(front) <= 12:  # name the grid points on the front, the axes' limits now fixed
        labels = [", ".join(f"{k.rsplit('.', 1)[-1]}={point_of[x, y][k]:g}" if finite(point_of[x, y][k])
                            else f"{k.rsplit('.', 1)[-1]}={point_of[x, y][k]}" for k in data.swept) for x, y in front]
        _label_points(fig, ax, front, labels)
    # below the axes, never on the points
    fig.legend(*ax.get_legend_handles_labels(), loc="lower center", bbox_to_anchor=(0.5, 0.0),
               ncol=LEGEND_COLUMNS, frameon=False, fontsize=8)
    return save_figure(fig, out / "pareto.png")


#: Where a point's label may go, in points from the point (x, y), tried in this order.
LABEL_OFFSETS = ((5, 3), (5, -9), (-5, 3), (-5, -9), (5, 12), (-5, 12), (5, -18), (-5, -18), (5, 21), (-5, 21),
                 (5, -27), (-5, -27))


def _label_points(fig, ax, points: list[tuple[float, float]], labels: list[str]) -> list:
    """Label each point beside it, at the first offset of :data:`LABEL_OFFSETS` where the label lies
    inside the axes and over no label placed before (measured on the drawn text), else at the last
    place tried; returns the annotations."""
    renderer = fig.canvas.get_renderer()
    ax.autoscale_view()
    inside = ax.get_window_extent(renderer)
    placed, texts = [], []
    for (x, y), label in zip(points, labels, strict=True):
        for dx, dy in LABEL_OFFSETS:
            text = ax.annotate(label, (x, y), xytext=(dx, dy), textcoords="offset points", fontsize=7,
                               ha="left" if dx > 0 else "right", va="bottom")
            box = text.get_window_extent(renderer)
            fits = (inside.x0 <= box.x0 and box.x1 <= inside.x1 and inside.y0 <= box.y0 and box.y1 <= inside.y1
                    and not any(box.overlaps(other) for other in placed))
            if fits or (dx, dy) == LABEL_OFFSETS[-1]:
                placed.append(box)
                texts.append(text)
                break
            text.remove()
    return texts


def spread(data: SweepFigures, out: Path) -> Path:
    """``spread.png``: a box plot of each metric per base over its ``ok`` runs."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    import_matplotlib()
    rows, names = data.rows, bases(data.rows)
    fig = Figure(figsize=(10.0, 7.0), dpi=DPI)
    FigureCanvasAgg(fig)
    # room for the log axes' labels, the rotated base names and each panel's title
    fig.subplots_adjust(left=0.08, right=0.98, top=0.9, bottom=0.1, wspace=0.22, hspace=0.42)
    for ax, key in zip(fig.subplots(2, 2).flat, METRICS, strict=True):
        values = [ok_values(rows, name, key) for name in names]
        shown = [i for i, v in enumerate(values) if v]
        if shown:
            ax.boxplot([values[i] for i in shown], positions=range(len(shown)))
            ax.set_xticks(range(len(shown)), [names[i] for i in shown], rotation=15, fontsize=8)
            if key in ("energy", "mean_abs_error") and min(min(values[i]) for i in shown) > 0:
                ax.set_yscale("log")
                _plain_log_labels(ax.yaxis)
        _fixed_places(ax, 0.15, 0.15)  # no axis labels: nothing to place from the tick labels
        ax.set_title(METRIC_LABELS[key], fontsize=10, y=1.0)
        ax.grid(True, axis="y", which="both", alpha=0.3)
    fig.suptitle(f"{data.name}: spread of the metrics per base ({data.ok} runs ok)")
    return save_figure(fig, out / "spread.png")




def write(data: SweepFigures, out: Path) -> list[Path]:
    """Both figures into ``out`` (none if no run finished ``ok``); the files written.

    Where it can fork (:func:`~cosim.reports.plots.fork_to_draw`), a child draws ``spread.png``
    while this process draws ``pareto.png``; a child that failed leaves its figure to this
    process, which then raises the error."""
    if not any(r["status"] == "ok" for r in data.rows):
        return []
    import_matplotlib()
    for thread in threading.enumerate():
        if thread.name == IMPORT_THREAD:
            thread.join()  # its import is done (the line above waited for it): let it end
    child = fork_to_draw(lambda: spread(data, out))
    try:
        files = [pareto(data, out)]
    except BaseException:
        if child is not None:
            stop_child(child, out, ("spread",))
        raise
    if child is None:
        return [*files, spread(data, out)]
    try:
        _, status = os.waitpid(child, 0)
    except BaseException:  # Ctrl-C while the child draws: stop it, no zombie, no temporary file
        stop_child(child, out, ("spread",))
        raise
    if os.waitstatus_to_exitcode(status) != 0:
        spread(data, out)  # draw it here, to raise the child's error
    return [*files, out / "spread.png"]
