"""The paper's figures of a run (Figs. 2-7) and the chamber pressures, drawn from reduced data.

A run's trace is long (300 000 samples for the paper's 60 s at Ts = 0.2 ms) and a figure is
about a thousand pixels wide. While the run streams, the recorder feeds every macro step, chunk
by chunk, to an :class:`Envelope`: for each pixel column of the figure, the min, the max and the
mean of each plotted signal. A signal is drawn as its min-max band, filled lightly, so that no
peak is lost, and its mean per column as a line, which shows the trend of a chattering signal
(the command ``u``, the exponent ``alpha``, the error at the twisting law's frequency) where
every sample drawn would paint a solid band. Memory and drawing time are then the same for a
run of 6 s or of 600 s. The exponent's zoom (Fig. 6) is short and keeps every sample.

Files, in ``output.figure_format`` (png, svg or pdf), each written atomically:

* ``fig2_F_ext``: the load force ``F_ext`` and the load PID's reference ``F_ref`` (N);
* ``fig3_position``: the position ``y`` and its reference ``y_ref`` (mm);
* ``fig4_error``: the tracking error ``e_y = y - y_ref`` (mm);
* ``fig5_command``: the control input ``u`` (V);
* ``fig6_alpha_zoom``: the exponent ``alpha`` for 22.5 <= t <= 23 s, every sample, as the paper's Fig. 6;
  where the law does not switch there in this run, the half-second where it switches most, said in
  the title;
* ``fig7_overview``: position, error, command and ``alpha`` stacked, as the paper's Fig. 7;
* ``chambers``: the chamber pressures ``p_P`` and ``p_N`` (bar).
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..execution.files import replacing

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from ..scenario import Scenario

#: The window of the paper's Fig. 6 (s).
ZOOM = (22.5, 23.0)
#: Figure width (in) and resolution of the raster format (dots per inch).
WIDTH_IN, DPI = 8.0, 120
#: Columns of the run's envelope: one per pixel of the figure's width.
COLUMNS = int(WIDTH_IN * DPI)
#: Samples of the zoom window kept one per column, i.e. every sample (2500 at Ts = 0.2 ms); a
#: shorter step reduces the window to this many columns.
ZOOM_COLUMNS = 20_000
#: The signals reduced over the whole run, and those of the zoom.
RUN_SIGNALS = ("time", "y_ref", "y", "e", "u", "alpha", "F_ref", "F_ext", "p_P", "p_N")
ZOOM_SIGNALS = ("time", "alpha")
FORMATS = ("png", "svg", "pdf")

#: How the paper names the laws (section III and IV): what the figures' titles say.
LAW_NAMES = {
    "switching": "switching law (8)-(9)",
    "continuous": "continuous law (8)-(15)",
    "twisting": "twisting algorithm",
    "linear": "linear state feedback",
}
REFERENCE, MEASURED, SECOND = "tab:red", "tab:blue", "tab:orange"
BAND_ALPHA = 0.25


IMPORT_THREAD = "cosim-import-matplotlib"


def import_matplotlib() -> None:
    """Import what the figures draw with (Agg canvases: no display needed).

    It takes about a second on this project's machine: :meth:`FigureData.for_scenario` and the
    sweeps start it on a thread, so that it overlaps the runs (a loop in C without the GIL, or
    the client waiting for its workers).
    The drawing functions import the same modules where they use them, which waits for an import
    still under way (Python's import lock) and costs a dictionary look-up afterwards.
    """
    # The figures draw on Agg canvases of their own (FigureCanvasAgg): the process's backend is left
    # as it is, so a notebook's inline figures still show after a run or a sweep drew its files.
    # loaded now, used by the drawing functions
    import matplotlib.backends.backend_agg
    import matplotlib.figure
    import matplotlib.legend  # noqa: F401


def import_matplotlib_meanwhile() -> None:
    """Start :func:`import_matplotlib` on a daemon thread, to overlap what comes before the figures."""
    threading.Thread(target=import_matplotlib, name=IMPORT_THREAD, daemon=True).start()


class Envelope:
    """Min, max and mean of signals per column of a window of samples, fed chunk by chunk.

    Samples ``k_start <= k < k_stop`` fall in ``columns`` columns of equal length,
    ``c = (k - k_start) * columns // (k_stop - k_start)``, whatever the chunks they come in.
    A window shorter than ``columns`` samples has one sample per column. A NaN in a column makes
    its min, max and mean NaN (as numpy's ``min`` over that column's samples), so it shows as a gap.
    """

    def __init__(self, signals: Sequence[str], k_start: int, k_stop: int, columns: int) -> None:
        self.signals = tuple(signals)
        self.k_start, self.k_stop = k_start, max(k_start, k_stop)
        self.columns = max(1, min(columns, self.k_stop - self.k_start))
        shape = (len(self.signals), self.columns)
        self._min = np.full(shape, np.inf)
        self._max = np.full(shape, -np.inf)
        self._sum = np.zeros(shape)
        self._count = np.zeros(self.columns, dtype=np.int64)

    def column(self, k: np.ndarray) -> np.ndarray:
        """The column of each sample index in the window."""
        return (k - self.k_start) * self.columns // (self.k_stop - self.k_start)

    def add(self, k0: int, values: Mapping[str, np.ndarray]) -> None:
        """Fold samples ``k0, k0 + 1, ...`` of every signal (each an array of one length)."""
        n = len(values[self.signals[0]])
        lo, hi = max(k0, self.k_start), min(k0 + n, self.k_stop)
        if lo >= hi:
            return
        cols = self.column(np.arange(lo, hi))
        starts = np.flatnonzero(np.diff(cols, prepend=-1))  # where each column's run begins
        ids = cols[starts]
        block = np.stack([values[s][lo - k0:hi - k0] for s in self.signals])
        self._min[:, ids] = np.minimum(self._min[:, ids], np.minimum.reduceat(block, starts, axis=1))
        self._max[:, ids] = np.maximum(self._max[:, ids], np.maximum.reduceat(block, starts, axis=1))
        self._sum[:, ids] += np.add.reduceat(block, starts, axis=1)
        self._count[ids] += np.diff(np.append(starts, hi - lo))

    @property
    def filled(self) -> np.ndarray:
        """Which columns have samples (a run cut short leaves the last ones empty)."""
        return self._count > 0

    def min(self, signal: str) -> np.ndarray:
        return self._min[self.signals.index(signal), self.filled]

    def max(self, signal: str) -> np.ndarray:
        return self._max[self.signals.index(signal), self.filled]

    def mean(self, signal: str) -> np.ndarray:
        filled = self.filled
        return self._sum[self.signals.index(signal), filled] / self._count[filled]


class BusiestWindow:
    """The window of ``length`` samples (windows aligned on multiples of ``length`` from ``k = 0``)
    in which ``signal`` changes value most often, kept sample by sample, fed chunk by chunk as
    :class:`Envelope` is: memory is two windows whatever the run's length. Ties go to the earliest.
    For Fig. 6: the exponent where the law switches most, when the paper's window does not show it."""

    def __init__(self, signal: str, length: int) -> None:
        self.signal, self.length = signal, max(1, length)
        self._k = 0  # the first sample of the window being filled
        self._time: list[np.ndarray] = []
        self._values: list[np.ndarray] = []
        self.best: tuple[int, np.ndarray, np.ndarray] | None = None  # k_start, time, values
        self.best_changes = 0

    def add(self, k0: int, values: Mapping[str, np.ndarray]) -> None:
        time, signal = np.asarray(values["time"]), np.asarray(values[self.signal])
        i = 0
        while i < signal.size:
            room = self._k + self.length - (k0 + i)
            take = min(room, signal.size - i)
            self._time.append(time[i:i + take])
            self._values.append(signal[i:i + take])
            i += take
            if take == room:
                self._close()

    def _close(self) -> None:
        values = np.concatenate(self._values)
        changes = int(np.count_nonzero(values[1:] != values[:-1]))
        if changes > self.best_changes:
            self.best, self.best_changes = (self._k, np.concatenate(self._time), values), changes
        self._k += self.length
        self._time, self._values = [], []

    def envelope(self, columns: int) -> Envelope | None:
        """The busiest whole window as an :class:`Envelope` (one sample a column), or ``None`` if
        the signal never changes in a whole window."""
        if self.best is None:
            return None
        k, time, values = self.best
        env = Envelope(("time", self.signal), k, k + time.size, columns)
        env.add(k, {"time": time, self.signal: values})
        return env


def _window(t0: float, t1: float, step: float, n_steps: int) -> tuple[int, int]:
    """The sample indices ``k`` with ``t0 <= k * step <= t1``, within the run."""
    k0 = int(np.ceil(t0 / step - 1e-9))
    k1 = int(np.floor(t1 / step + 1e-9)) + 1
    return min(k0, n_steps), min(k1, n_steps)


@dataclass
class FigureData:
    """What the figures of one run are drawn from: its envelopes, filled by the recorder."""

    title: str  #: what the run is, e.g. "switching law (8)-(9)"
    scenario: str  #: the scenario's name, shown small as the figures' provenance
    duration: float  #: the run's planned duration (s): the time axis
    run: Envelope  #: RUN_SIGNALS over the whole run, COLUMNS columns
    zoom: Envelope  #: ZOOM_SIGNALS over the ZOOM window, every sample
    zoom_planned: bool  #: whether the run was long enough to reach the zoom window
    #: the window of the zoom's length where alpha switches most: Fig. 6 when it does not in ZOOM
    busiest: BusiestWindow | None = None

    @classmethod
    def for_scenario(cls, scenario: Scenario) -> FigureData:
        n, step = scenario.n_steps, scenario.step
        kind = scenario.controller.type
        k0, k1 = _window(*ZOOM, step, n)
        return cls(
            title=LAW_NAMES.get(kind, f"controller {kind}"),
            scenario=scenario.name,
            duration=n * step,
            run=Envelope(RUN_SIGNALS, 0, n, COLUMNS),
            zoom=Envelope(ZOOM_SIGNALS, k0, k1, ZOOM_COLUMNS),
            zoom_planned=k1 > k0,
            busiest=BusiestWindow("alpha", round((ZOOM[1] - ZOOM[0]) / step)),
        )

    @property
    def reducers(self) -> tuple[Envelope, Envelope]:
        """What the recorder feeds with every chunk of macro steps."""
        return (self.run, self.zoom) + ((self.busiest,) if self.busiest is not None else ())


def save_figure(fig, path: Path, fmt: str = "png") -> Path:
    """Write ``fig`` to ``path`` through a unique temporary file (a reader never sees half a figure)."""
    import matplotlib

    # zlib's fastest level: a quarter less time encoding than the default (6), files about 12 % larger
    options = {"pil_kwargs": {"compress_level": 1}} if fmt == "png" else {}
    try:
        # an SVG keeps its texts as text (searchable, editable), not as paths
        with replacing(path) as tmp, matplotlib.rc_context({"svg.fonttype": "none"}):
            fig.savefig(tmp, dpi=DPI, format=fmt, **options)
    finally:
        if fig.canvas.manager is not None:  # a pyplot figure (the sweeps' plots): let pyplot forget it
            import matplotlib.pyplot as plt

            plt.close(fig)
    return path


#: Margins around the axes (in): room for the y label, the title, the x label and the legend.
LEFT, RIGHT, TOP, BOTTOM, GAP = 0.85, 0.15, 0.4, 0.85, 0.12


def _figure(rows: int, height: float) -> tuple[Figure, list]:
    """A figure of ``rows`` axes of ``height`` inches sharing the time axis.

    Within :func:`_sheets`, a shape already drawn comes back as that figure, cleared of the last
    one's data: its axes and ticks are built once and the tick labels measured once, about a
    fifth of a figure's time.
    """
    shapes = getattr(_SHEETS, "by_shape", None)
    if shapes is not None and (rows, height) in shapes:
        fig, axes = shapes[rows, height]
        _clear(fig, axes)
        return fig, axes
    fig, axes = _new_figure(rows, height)
    if shapes is not None:
        shapes[rows, height] = fig, axes
    return fig, axes


def _new_figure(rows: int, height: float) -> tuple[Figure, list]:
    """A bare Figure (not pyplot's: no figure manager to keep), with fixed margins: constrained
    layout, which measures every text before drawing it, about doubled a figure's time.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    total = TOP + BOTTOM + rows * height + (rows - 1) * GAP
    fig = Figure(figsize=(WIDTH_IN, total), dpi=DPI)
    FigureCanvasAgg(fig)  # PNG saves then reuse one renderer, and the text measures it caches
    fig.subplots_adjust(left=LEFT / WIDTH_IN, right=1 - RIGHT / WIDTH_IN, top=1 - TOP / total,
                        bottom=BOTTOM / total, hspace=GAP / height)
    axes = fig.subplots(rows, 1, sharex=True, squeeze=False)[:, 0]
    for ax in axes:
        ax.grid(True, alpha=0.3, lw=0.5)
        ax.margins(x=0)
        # labels at fixed places, aligned: placing them from the tick labels' sizes measures
        # every tick label of every axis sharing x
        ax.yaxis.set_label_coords(-(LEFT - 0.3) / (WIDTH_IN - LEFT - RIGHT), 0.5)
    axes[-1].set_xlabel("time t (s)")
    axes[-1].xaxis.set_label_coords(0.5, -0.3 / height)
    return fig, list(axes)


def _clear(fig: Figure, axes: list) -> None:
    """Remove what the last figure drew on this one (data, texts, legend); keep axes and ticks."""
    for artist in [*fig.legends, *fig.texts]:
        artist.remove()
    for ax in axes:
        for artist in [*ax.lines, *ax.collections, *ax.texts]:
            artist.remove()
        ax.relim()  # no data left: the next figure's data set the limits
        ax.set_autoscaley_on(True)


#: The figures of one :func:`paper_figures` call in this thread, by shape (see :func:`_figure`).
_SHEETS = threading.local()
#: Figures built ahead by :func:`prepare`, by shape, for the next :func:`_sheets` to start with.
_PREPARED: dict[tuple[int, float], tuple[Figure, list]] = {}


def prepare(shapes: Sequence[tuple[int, float]]) -> None:
    """Build a figure of each shape ``(rows, height)`` and draw it once, empty, for the next
    :func:`paper_figures` call of this process (and the child it forks, a copy of this memory).

    A process's first figure pays for loading the font, building the axes and laying out their
    tick labels, about a third of its time: the drawing process of ``cosim run``
    (:mod:`cosim.reports.drawing`) pays it while the run's modules load.
    """
    for shape in shapes:
        fig, axes = _new_figure(*shape)
        fig.canvas.draw()
        _PREPARED[shape] = fig, axes


@contextlib.contextmanager
def _sheets():
    """Reuse a figure for each shape drawn again within (see :func:`_figure`); forget them after."""
    _SHEETS.by_shape = dict(_PREPARED)  # each prepared figure serves one call (and a forked child)
    _PREPARED.clear()
    try:
        yield
    finally:
        _SHEETS.by_shape = None


def _band(ax, env: Envelope, signal: str, scale: float, color: str, fmt: str, steps: bool = False) -> None:
    """The signal's min-max band per column, filled lightly, and its mean per column as a line."""
    t = env.mean("time")
    where = {"step": "post"} if steps else {}
    ax.fill_between(t, env.min(signal) * scale, env.max(signal) * scale, color=color, alpha=BAND_ALPHA,
                    lw=0, rasterized=fmt != "png", **where)
    ax.plot(t, env.mean(signal) * scale, color=color, lw=0.9, drawstyle="steps-post" if steps else "default")


def _reference(ax, env: Envelope, signal: str, scale: float) -> None:
    ax.plot(env.mean("time"), env.mean(signal) * scale, color=REFERENCE, ls=":", lw=1.4)


def _legend(fig: Figure, entries: list[tuple[object, str]]) -> None:
    """One row of legend below the axes, never on the data."""
    handles, labels = zip(*entries, strict=True)
    fig.legend(handles, labels, loc="lower center", bbox_to_anchor=(0.5, 0.0), ncol=len(entries),
               frameon=False, fontsize=8.5)


def _line(color: str, ls: str = "-"):
    from matplotlib.lines import Line2D

    return Line2D([], [], color=color, ls=ls, lw=1.4 if ls == ":" else 0.9)


def _patch(color: str):
    from matplotlib.patches import Patch

    return Patch(color=color, alpha=BAND_ALPHA, lw=0)


def _titles(fig: Figure, what: str, data: FigureData) -> None:
    # a text as suptitle draws it: a figure reused for the next one then removes all its texts
    fig.text(0.5, 1 - 0.08 / fig.get_figheight(), f"{what}, {data.title}", ha="center", va="top", fontsize=11)
    fig.text(0.995, 0.005, f"scenario {data.scenario}", ha="right", va="bottom", fontsize=7, color="0.45")


def _has_alpha(env: Envelope) -> bool:
    return env.filled.any() and not np.all(np.isnan(env.mean("alpha")))


#: The stacked panels: key, y label, the reference drawn dotted (or None), the signal, its scale.
PANELS = {
    "position": ("position y (mm)", "y_ref", "y", 1e3),
    "error": ("tracking error e_y (mm)", None, "e", 1e3),
    "command": ("control input u (V)", None, "u", 1.0),
    "alpha": ("exponent α", None, "alpha", 1.0),
    "force": ("load force (N)", "F_ref", "F_ext", 1.0),
}


SYMBOLS = {"y_ref": "reference y_ref", "F_ref": "PID reference F_ref", "F_ext": "F_ext", "y": "y",
           "e": "e_y", "u": "u", "alpha": "α"}


def _binary(env: Envelope, signal: str) -> bool:
    """Whether the signal only ever takes the values 0 and 1 (the switching law's alpha)."""
    return bool(np.isin(env.min(signal), (0.0, 1.0)).all() and np.isin(env.max(signal), (0.0, 1.0)).all())


def _alpha_panel(ax, data: FigureData) -> None:
    """alpha over the whole run: a min-max band of a signal that jumps between 0 and 1 fills the
    panel and says nothing, so the panel shows alpha's mean over each pixel column's time, named as
    what it is: for the switching law (alpha is 0 or 1) the share of that time spent in the linear
    algorithm."""
    env = data.run
    t = env.mean("time")
    width = data.duration / env.columns
    ax.plot(t, env.mean("alpha"), color=MEASURED, lw=0.9)
    if _binary(env, "alpha"):
        ax.set_ylabel(f"share of each {width * 1e3:.3g} ms\nwith α = 1 (linear)", fontsize=8.5)
    else:
        ax.set_ylabel(f"α, mean over\neach {width * 1e3:.3g} ms", fontsize=8.5)
    ax.set_xlim(0.0, data.duration)
    ax.set_ylim(-0.05, 1.05)


def _panel(ax, data: FigureData, key: str, fmt: str) -> None:
    if key == "alpha":
        _alpha_panel(ax, data)
        return
    ylabel, ref, signal, scale = PANELS[key]
    _band(ax, data.run, signal, scale, MEASURED, fmt)
    if ref is not None:  # over the measured signal, as the paper draws it
        _reference(ax, data.run, ref, scale)
    ax.set_ylabel(ylabel)
    ax.set_xlim(0.0, data.duration)


def _legend_for(fig: Figure, key: str) -> None:
    ref, signal = PANELS[key][1], PANELS[key][2]
    entries = [(_line(REFERENCE, ":"), SYMBOLS[ref])] if ref else []
    entries += [(_line(MEASURED), f"{SYMBOLS[signal]}: mean per pixel column"), (_patch(MEASURED), "min to max")]
    _legend(fig, entries)


def _single(data: FigureData, out: Path, fmt: str, name: str, key: str, what: str) -> Path:
    fig, (ax,) = _figure(1, 2.9)
    _panel(ax, data, key, fmt)
    _legend_for(fig, key)
    _titles(fig, what, data)
    return save_figure(fig, out / f"{name}.{fmt}", fmt)


def _switches(env: Envelope) -> bool:
    """Whether alpha takes more than one value in the window."""
    return _has_alpha(env) and bool(np.nanmax(env.max("alpha")) > np.nanmin(env.min("alpha")))


def _zoom(data: FigureData, out: Path, fmt: str) -> Path:
    """Fig. 6: alpha every sample over the paper's window (22.5 to 23 s); where the law does not
    switch there in this run, over the window of the same length where it switches most, said in
    the title, so that the figure shows what the paper's shows: the law switching."""
    fig, (ax,) = _figure(1, 2.9)
    env, where = data.zoom, f"{ZOOM[0]:g} s ≤ t ≤ {ZOOM[1]:g} s (the paper's window)"
    busiest = data.busiest.envelope(ZOOM_COLUMNS) if data.busiest is not None else None
    if not _switches(env) and busiest is not None:
        t = busiest.mean("time")
        env = busiest
        where = f"{t[0]:.4g} s ≤ t ≤ {t[-1]:.4g} s, where it switches most"
        ax.set_title(f"{data.busiest.best_changes} switches here; none in the paper's window, "
                     f"{ZOOM[0]:g} s ≤ t ≤ {ZOOM[1]:g} s, in this run", fontsize=8.5, color="0.3")
    if _has_alpha(env):
        t = env.mean("time")
        ax.set_xlim(t[0], t[-1])
        _band(ax, env, "alpha", 1.0, MEASURED, fmt, steps=True)
    else:
        ax.set_xlim(*ZOOM)
        why = ("the run ends before 22.5 s" if not data.zoom_planned or not data.zoom.filled.any()
               else f"the {data.title} has no exponent alpha")
        ax.text(0.5, 0.5, f"no alpha to show: {why}", ha="center", va="center", transform=ax.transAxes)
    ax.set_ylabel("exponent α")
    ax.set_xlabel("time t (s)")
    ax.set_ylim(-0.05, 1.05)
    _titles(fig, f"Exponent α every sample for {where}", data)
    return save_figure(fig, out / f"fig6_alpha_zoom.{fmt}", fmt)


def _overview(data: FigureData, out: Path, fmt: str) -> Path:
    keys = ["position", "error", "command"] + (["alpha"] if _has_alpha(data.run) else [])
    fig, axes = _figure(len(keys), 1.9)
    for ax, key in zip(axes, keys, strict=True):
        _panel(ax, data, key, fmt)
    _legend(fig, [(_line(REFERENCE, ":"), "reference y_ref"),
                  (_line(MEASURED), "signal: mean per pixel column"), (_patch(MEASURED), "min to max")])
    _titles(fig, "Position, error, command" + (" and exponent α" if "alpha" in keys else ""), data)
    return save_figure(fig, out / f"fig7_overview.{fmt}", fmt)


def _chambers(data: FigureData, out: Path, fmt: str) -> Path:
    fig, (ax,) = _figure(1, 2.9)
    for pressure, color in (("p_P", MEASURED), ("p_N", SECOND)):
        _band(ax, data.run, pressure, 1e-5, color, fmt)
    ax.set_ylabel("absolute pressure (bar)")
    ax.set_xlim(0.0, data.duration)
    _legend(fig, [(_line(MEASURED), "p_P: mean per pixel column"), (_line(SECOND), "p_N"),
                  (_patch("0.5"), "min to max")])
    _titles(fig, "Chamber pressures", data)
    return save_figure(fig, out / f"chambers.{fmt}", fmt)


#: The figures, by file name: what draws each.
FIGURES = {
    "fig2_F_ext": partial(_single, name="fig2_F_ext", key="force", what="External force on the rod"),
    "fig3_position": partial(_single, name="fig3_position", key="position", what="Position tracking"),
    "fig4_error": partial(_single, name="fig4_error", key="error", what="Tracking error"),
    "fig5_command": partial(_single, name="fig5_command", key="command", what="Control input"),
    "fig6_alpha_zoom": _zoom,
    "fig7_overview": _overview,
    "chambers": _chambers,
}
#: Drawn by a second process where one can be forked: about half the drawing time (the overview's
#: four axes, a third of it, the load force and the zoom; the parent draws the four other panels).
SECOND_HALF = ("fig2_F_ext", "fig6_alpha_zoom", "fig7_overview")


def fork_to_draw(draw: Callable[[], object]) -> int | None:
    """Call ``draw`` in a forked child; its pid, or None where forking is not safe.

    A fork copies only the thread that calls it: with any other thread alive (a Dask worker's,
    an import still under way) a lock it holds would stay held in the child, so the caller then
    draws everything itself, one figure after the other. The child ignores Ctrl-C (the parent
    stops it) and leaves by ``os._exit``: nothing of the parent's (its ``finally`` blocks, its
    exit handlers, a lock file) runs in it; its exit code is 0 once ``draw`` returned.
    """
    if not hasattr(os, "fork") or threading.active_count() > 1:
        return None
    pid = os.fork()
    if pid:
        return pid
    code = 1
    try:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        draw()
        code = 0
    finally:
        os._exit(code)


def stop_child(child: int, out: Path, names: Sequence[str]) -> None:
    """Stop a drawing child of :func:`fork_to_draw` and remove the temporary files of the figures
    ``names`` it may have left in ``out``."""
    os.kill(child, signal.SIGKILL)
    os.waitpid(child, 0)
    for name in names:
        for tmp in out.glob(f".{name}.*.part"):
            tmp.unlink(missing_ok=True)


def _fork_second_half(data: FigureData, out: Path, fmt: str) -> int | None:
    """Draw :data:`SECOND_HALF` in a forked child (:func:`fork_to_draw`); its pid, or None."""

    def second_half() -> None:
        with _sheets():
            for name in SECOND_HALF:
                FIGURES[name](data, out, fmt)

    return fork_to_draw(second_half)


def paper_figures(data: FigureData, out: Path, fmt: str = "png") -> list[Path]:
    """Draw the figures of one run into ``out`` in format ``fmt``; return the files written.

    On a machine that can fork, a child process draws :data:`SECOND_HALF` while this one draws
    the rest: the drawing is matplotlib's Python code, which one process runs on one core.
    """
    if fmt not in FORMATS:
        raise ValueError(f"figure format {fmt!r}: must be one of {', '.join(FORMATS)}")
    import_matplotlib()
    if not data.run.filled.any():
        return []
    for thread in threading.enumerate():
        if thread.name == IMPORT_THREAD:
            thread.join()  # its import is done (the line above waited for it): let it end
    child = _fork_second_half(data, out, fmt)
    mine = [name for name in FIGURES if child is None or name not in SECOND_HALF]
    with _sheets():
        try:
            files = {name: FIGURES[name](data, out, fmt) for name in mine}
        except BaseException:
            if child is not None:
                _stop(child, out)
            raise
        if child is not None:
            try:
                _, status = os.waitpid(child, 0)
            except BaseException:  # Ctrl-C while the child draws: stop it, no zombie, no temporary file
                _stop(child, out)
                raise
            if os.waitstatus_to_exitcode(status) != 0:  # draw them here, to raise the child's error
                files.update({name: FIGURES[name](data, out, fmt) for name in SECOND_HALF})
            files.update({name: out / f"{name}.{fmt}" for name in SECOND_HALF})
    return [files[name] for name in FIGURES]


def _stop(child: int, out: Path) -> None:
    """Stop the child drawing :data:`SECOND_HALF`, its temporary files removed."""
    stop_child(child, out, SECOND_HALF)
