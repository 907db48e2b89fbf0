"""The figures of one run as the run's drawer (:class:`cosim.execution.run.Figures`).

The run (``cosim.execution``) draws nothing itself: the commands above it pass this drawer, and
the run gives it the data its recorder reduced (:class:`~cosim.reports.plots.FigureData`) once
the trace is written. It draws through the drawing process a command forked ahead, if one waits
(:mod:`cosim.reports.drawing`), else in this process.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from ..scenario import Scenario
from . import drawing

if TYPE_CHECKING:  # the figures' modules wait until a figure is asked for (see cosim.reports.drawing)
    from .plots import FigureData


class RunFigures:
    """The paper's figures of a run (Figs. 2-7 and the pressures, :func:`cosim.reports.plots.paper_figures`)."""

    error = drawing.FigureError

    def prepare(self, scenario: Scenario) -> FigureData:
        return drawing.figure_data(scenario)

    def draw(self, data: FigureData, out: Path, fmt: str) -> list[Path]:
        return drawing.draw(data, out, fmt)

    def skip(self) -> None:
        drawing.dismiss()  # a cosim run's drawing process has nothing to do


#: The drawer ``cosim run``, ``cosim table``, the sweeps and the goldens pass to ``run_scenario``.
RUN_FIGURES = RunFigures()
