"""The Python API, for notebooks and scripts: ``import cosim`` (docs/python.md).

Each function takes what the command line takes and returns its results as objects:

* :func:`run` one scenario -> :class:`Result` (status, metrics, the trace as a pandas DataFrame,
  the resolved scenario, :meth:`Result.plot`);
* :func:`load` a scenario, with overrides, validated as a file is;
* :func:`sweep` a sweep file -> :class:`SweepResult` (its table as a DataFrame);
* :func:`calibrate` a calibration file -> the calibration's result;
* :func:`table` the paper's Table I from the four paper scenarios -> :class:`TableResult`.

A scenario is named as the command line names it: a path, or a shipped scenario's name as
``extends:`` finds it (``"paper/switching"``), from any folder; or a :class:`~cosim.scenario.Scenario`
already loaded. Overrides are the scenario's own keys (``duration=10.0, bench={"F_c": 80.0},
controller={"k1": 2500.0}``), merged as a variant file's are and validated with it: every problem
is one line of the one :class:`~cosim.scenario.ScenarioError` raised. Nothing is written unless
``out`` is given.
"""

from __future__ import annotations

import tempfile
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from . import scenario as sc
from .execution.run import NotAFolderError, RunResult, run_scenario
from .reports import index_page
from .reports import table as table_report
from .reports.run_figures import RUN_FIGURES
from .scenario import Scenario, ScenarioError

if TYPE_CHECKING:  # pandas and matplotlib load when a trace or a figure is asked for
    import pandas
    from matplotlib.figure import Figure

__all__ = ["Result", "Scenario", "ScenarioError", "SweepResult", "TableResult", "calibrate", "load", "run",
           "sweep", "table"]

#: The trace's columns and their units (docs/python.md), in the order of the DataFrame.
TRACE_UNITS = {
    "y": "m", "y_ref": "m", "e_y": "m", "u": "V", "alpha": "1", "sigma": "m/s", "sigma_dot": "m/s2",
    "v": "m/s", "a": "m/s2", "v_hat": "m/s", "a_hat": "m/s2", "p_P": "Pa", "p_N": "Pa", "p_P_load": "Pa",
    "p_N_load": "Pa", "F_ext": "N", "F_ref": "N", "u_load": "V",
}


def load(scenario: str | Path | Scenario = "paper/switching", **overrides: Any) -> Scenario:
    """The scenario ``scenario`` (a path, a shipped name, or a loaded one) with ``overrides``
    (the scenario's keys, nested as in a file) merged over it; raises :class:`ScenarioError`
    listing every problem, one line each."""
    if isinstance(scenario, Scenario):
        if not overrides:
            return scenario
        data = sc.merge(scenario.resolved(), overrides)
        where = {leaf: ("override", None) for leaf in sc.leaves(overrides)}
        return sc.from_data(data, where, scenario.name)
    if not isinstance(scenario, str | Path):
        raise ScenarioError(f"scenario: must be a path, a shipped scenario's name or a Scenario "
                            f"(got {type(scenario).__name__})")
    return sc.load(scenario, overrides or None, label="override")


@dataclass
class Result:
    """One run's results. ``status`` is ``ok``, ``failed`` or ``interrupted``; ``metrics`` is what
    ``metrics.json`` holds; ``scenario`` the resolved scenario; ``files`` what was written (only
    with ``out``)."""

    run: RunResult

    @property
    def status(self) -> str:
        return self.run.status

    @property
    def ok(self) -> bool:
        return self.run.ok

    @property
    def error(self) -> str | None:
        return self.run.error

    @property
    def metrics(self) -> dict[str, Any]:
        return self.run.metrics

    @property
    def scenario(self) -> Scenario:
        return self.run.scenario

    @property
    def files(self) -> list[Path]:
        return list(self.run.files)

    @property
    def trace(self) -> pandas.DataFrame:
        """Every recorded step as a DataFrame indexed by ``time`` (s), one column a signal
        (:data:`TRACE_UNITS`); ``e_y = y - y_ref`` (the trace file's ``e``). pandas is imported here,
        on first use."""
        import pandas  # deferred: about 0.3 s, and only a notebook that reads the trace needs it

        columns = {k: np.asarray(v) for k, v in self.run.trace.items()}
        time = columns.pop("time")
        if "e" in columns:  # the trace file's e: the tracking error e_y = y - y_ref of docs/model.md §7
            columns["e_y"] = columns.pop("e")
        ordered = [c for c in TRACE_UNITS if c in columns] + [c for c in columns if c not in TRACE_UNITS]
        return pandas.DataFrame({c: columns[c] for c in ordered}, index=pandas.Index(time, name="time"))

    def plot(self, fig: Figure | None = None, label: str | None = None) -> Figure:
        """The paper's figures 3 to 5 and the exponent on one figure (position and reference,
        tracking error, command, alpha against time); drawn onto ``fig``'s four axes if given, so
        that a second run overlays the first (``label`` names it in the legend). Returns the figure."""
        import matplotlib.pyplot as plt  # deferred: about 0.5 s, only for a figure

        trace = self.trace
        if fig is None:
            fig, _ = plt.subplots(4, 1, sharex=True, figsize=(8.0, 8.5), layout="constrained")
            fig.axes[0].plot(trace.index, trace["y_ref"] * 1e3, color="0.4", lw=1.0, ls="--", label="y_ref")
        label = label or self.scenario.name
        axes = fig.axes
        axes[0].plot(trace.index, trace["y"] * 1e3, lw=0.9, label=label)
        axes[1].plot(trace.index, trace["e_y"] * 1e3, lw=0.7, label=label)
        axes[2].plot(trace.index, trace["u"], lw=0.5, label=label)
        axes[3].plot(trace.index, trace["alpha"], lw=0.5, label=label)
        for ax, name in zip(axes, ("position y (mm)", "error e_y = y - y_ref (mm)", "command u (V)",
                                   "exponent alpha (1)"), strict=True):
            ax.set_ylabel(name)
            ax.grid(True, alpha=0.3)
        axes[0].legend(fontsize=8, loc="upper right")
        axes[-1].set_xlabel("time (s)")
        return fig

    def __repr__(self) -> str:
        m = self.metrics
        shown = ", ".join(f"{k}={m[k]:.4g}" for k in ("energy", "mean_abs_error", "std_u", "mean_alpha")
                          if isinstance(m.get(k), float))
        return f"<Result {self.scenario.name}: {self.status}, {m.get('steps')} steps; {shown}>"


def run(scenario: str | Path | Scenario = "paper/switching", *, out: str | Path | None = None,
        plots: bool | None = None, **overrides: Any) -> Result:
    """Run ``scenario`` with ``overrides`` (see :func:`load`); the trace is kept in memory.

    ``out``: a folder to write ``trace.csv``, ``metrics.json``, ``scenario.yaml`` and the figures
    into, with the command's guarantees (one run a folder, whole rows on any ending); without it
    nothing is written. ``plots``: draw the figures into ``out`` (default: as the scenario says).
    Raises :class:`ScenarioError` for a bad scenario or override; a run that fails is a
    :class:`Result` whose ``status`` says so."""
    loaded = load(scenario, **overrides)
    try:
        result = run_scenario(loaded, out, plots=plots, keep_trace=True, figures=RUN_FIGURES, page=index_page.write)
    except NotAFolderError as exc:  # a mistake in the call, refused before the run: the API's one error type
        raise ScenarioError(f"out: {exc}") from None
    if result.page_error:
        warnings.warn(f"{Path(out) / index_page.NAME}: {result.page_error}", stacklevel=2)
    return Result(result)


@dataclass
class SweepResult:
    """A sweep's results: ``table`` (one row per run, as ``sweep.csv``), the study's own result
    (:class:`cosim.studies.sweep.SweepResult`) as ``result``."""

    result: Any

    @property
    def table(self) -> pandas.DataFrame:
        import pandas  # deferred: see Result.trace

        return pandas.DataFrame(self.result.rows)

    @property
    def ok(self) -> int:
        return self.result.ok

    @property
    def failed(self) -> int:
        return self.result.failed


def _check_workers(workers: int | None) -> None:
    """``workers`` as the command's --workers: a local cluster of none ran the sweep on one per core."""
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ScenarioError(f"workers: must be a whole number of at least 1 (got {workers!r})")


def sweep(path: str | Path, *, out: str | Path | None = None, workers: int | None = None,
          scheduler: str | None = None, in_process: bool = False, retry_failed: bool = False) -> SweepResult:
    """Run the sweep file ``path`` (a path, or a shipped one's name: ``"sweeps/eps-bands"``; see
    docs/sweeps.md) on a local cluster of ``workers`` processes,
    on ``scheduler``, or with ``in_process`` one run after the other here. Without ``out`` the runs'
    folders go to a temporary folder, removed at the end; the table stays in the result."""
    from .studies.sweep import run_sweep  # deferred: Dask, about 0.25 s

    _check_workers(workers)
    path = sc.find(path)
    if out is not None:
        return SweepResult(run_sweep(path, out, scheduler=scheduler, workers=workers, in_process=in_process,
                                     retry_failed=retry_failed, progress=False))
    with tempfile.TemporaryDirectory(prefix="cosim-sweep-") as tmp:
        return SweepResult(run_sweep(path, tmp, scheduler=scheduler, workers=workers, in_process=in_process,
                                     retry_failed=retry_failed, progress=False))


def calibrate(path: str | Path, *, out: str | Path | None = None, workers: int | None = None,
              scheduler: str | None = None, in_process: bool = False) -> Any:
    """Run the calibration file ``path`` (a path, or a shipped one's name:
    ``"calibration/synthetic"``; docs/calibration.md); returns its
    :class:`cosim.studies.calibrate.CalibrationResult` (``parameters``, ``intervals``, ``loss``,
    ``status``). Without ``out`` its files go to a temporary folder, removed at the end."""
    from .studies.calibrate import run_calibration  # deferred: Dask and SciPy, about 0.25 s

    _check_workers(workers)
    path = sc.find(path)
    if out is not None:
        return run_calibration(path, out, scheduler=scheduler, workers=workers, in_process=in_process,
                               progress=False)
    with tempfile.TemporaryDirectory(prefix="cosim-calibration-") as tmp:
        return run_calibration(path, tmp, scheduler=scheduler, workers=workers, in_process=in_process,
                               progress=False)


@dataclass
class TableResult:
    """Table I: ``results`` the four runs by law, ``rows`` the table as text cells (the first row
    the header), ``bands`` the acceptance bands of docs/model.md §8, whose ``holds`` means something
    only when :attr:`comparable` (60 s runs)."""

    results: dict[str, Result]
    rows: list[list[str]]
    bands: list[table_report.Band]

    @property
    def frame(self) -> pandas.DataFrame:
        import pandas  # deferred: see Result.trace

        return pandas.DataFrame(self.rows[1:], columns=self.rows[0]).set_index("metric")

    @property
    def comparable(self) -> bool:
        """Whether the runs are the paper's 60 s, the only length the bands and the paper's columns hold for."""
        return all(r.scenario.duration == 60.0 for r in self.results.values())

    def markdown(self) -> str:
        """Table I and its bands as ``cosim table`` writes them (no verdict unless the runs are 60 s)."""
        note = "" if self.comparable else (
            "Note: runs that are not the paper's 60 s; the paper's columns and the bands are for 60 s runs "
            "and are not comparable with these.")
        return table_report.markdown({law: r.metrics for law, r in self.results.items()}, note=note,
                                     comparable=self.comparable)


def table(*, nominal: bool = False, out: str | Path | None = None, **overrides: Any) -> TableResult:
    """Run the four paper scenarios (``nominal``: their nominal-bench variants) with ``overrides``
    applied to each (``duration=10.0`` for a quick look) and return Table I."""
    prefix = "nominal-" if nominal else ""
    results = {}
    for law in table_report.LAWS:
        folder = Path(out) / f"paper-{prefix}{law}" if out is not None else None
        results[law] = run(f"paper/{prefix}{law}", out=folder, **overrides)
    metrics = {law: r.metrics for law, r in results.items()}
    return TableResult(results, table_report.table_rows(metrics), table_report.acceptance(metrics))
