"""The figures of ``cosim run`` and ``cosim sweep`` drawn by a process of their own, started before
the command's modules load.

On a machine of two cores a run's master loop takes one and its trace writer most of the other.
matplotlib's import (about half a second) and a process's first figure (its fonts, its axes, a few
tenths more) then compete with them, on a thread of the run's process, for both the cores and
the GIL. So ``cosim run`` forks, before it imports anything heavy, a drawing process
(:func:`start`): while the command loads its modules on one core, that process imports matplotlib
and builds the figures' shapes on the other (:func:`~cosim.reports.plots.prepare`), then sleeps on a
pipe through the run. At the end the run sends it the reduced data of its figures
(:class:`~cosim.reports.plots.FigureData`, a few hundred kilobytes) and the folder; it draws them
with :func:`~cosim.reports.plots.paper_figures` (which forks once more to draw half of them on the
second core) and answers with the files written, or with the error that stopped it.

A ``cosim sweep`` forks one likewise: it imports matplotlib while the sweep loads its modules and
starts its cluster, and at the end draws ``pareto.png`` and ``spread.png`` from the sweep's table
(:func:`draw_sweep`, :func:`cosim.reports.sweep_figures.write`: one figure per core); the sweep's
own process has Dask's threads alive, so it could neither fork nor draw them side by side.

Where it cannot help, the run draws its figures itself, as any other caller of
:func:`~cosim.execution.run.run_scenario` does: no ``fork`` (Windows), another thread alive, a
command other than ``run`` and ``sweep``, or the drawing process gone (killed, out of memory) or silent for
:data:`ANSWER_TIMEOUT_S` (stopped, hung: it is then stopped for good) before it answered.
It ignores Ctrl-C (the run decides, and on an interrupt stops it and its child, removing their
temporary files) and leaves by ``os._exit``; a command that ends without figures (no plots asked,
bad input) stops it at once (:func:`dismiss`).
"""

from __future__ import annotations

import atexit
import os
import pickle
import select
import signal
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

# This module is imported by the ``cosim`` command before anything heavy, so that it can fork the
# drawing process early: its imports of plots and sweep_figures (NumPy, about 0.13 s cold on this
# project's machine, python -X importtime) wait until a figure is asked for.
if TYPE_CHECKING:
    from .plots import FigureData
    from .sweep_figures import SweepFigures

#: The figures' shapes built ahead (see :func:`cosim.reports.plots.prepare`): a single panel, and the
#: overview of four panels that the paper's laws with an exponent get.
SHAPES = ((1, 2.9), (4, 1.9))
#: The commands that fork a drawing process
COMMANDS = ("run", "sweep")
#: How long the run waits for the drawing process's answer (s): the figures take about a second;
#: one that has not answered by then is taken as hung, stopped, and the run draws them itself.
ANSWER_TIMEOUT_S = 120.0


class FigureError(RuntimeError):
    """The drawing process could not draw the figures; the message is its error, ``Type: text``."""


@dataclass
class _Drawer:
    pid: int
    send: int  #: the pipe to it: the run's figures, then closed
    receive: int  #: the pipe from it: its answer, then closed

    def ask(self, message: bytes, timeout: float) -> tuple[str, object] | None:
        """Send ``message``, wait for the answer; None if the process died without one. Raises
        TimeoutError if it has not answered within ``timeout`` seconds (stopped, or hung)."""
        deadline = time.monotonic() + timeout

        def wait(readable: list[int], writable: list[int]) -> None:
            if not any(select.select(readable, writable, [], max(0.0, deadline - time.monotonic()))[:2]):
                raise TimeoutError(f"the drawing process did not answer within {timeout:g} s")

        try:
            os.set_blocking(self.send, False)
            view = memoryview(message)
            while view:
                wait([], [self.send])
                try:
                    view = view[os.write(self.send, view):]
                except BlockingIOError:
                    continue
        except BrokenPipeError:
            pass  # it is gone: its answer is empty
        finally:
            os.close(self.send)
        parts = []
        with os.fdopen(self.receive, "rb", buffering=0) as answers:
            while True:
                wait([answers.fileno()], [])
                part = answers.read(1 << 16)
                if not part:
                    break
                parts.append(part)
        self.reap()
        answer = b"".join(parts)
        try:
            return pickle.loads(answer) if answer else None
        except (pickle.UnpicklingError, EOFError):
            return None  # cut short: it died while answering

    def stop(self, out: Path, names: Sequence[str]) -> None:
        """Kill it and its child (its own process group) and remove the temporary files they left
        of the figures ``names``."""
        self.kill()
        for name in names:
            for tmp in out.glob(f".{name}.*.part"):
                tmp.unlink(missing_ok=True)

    def kill(self) -> None:
        """SIGKILL to its process group (it and the child it forks), and to it alone in case it was
        stopped before it made that group; then reap it."""
        for send in (os.killpg, os.kill):
            try:
                send(self.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        self.reap()

    def reap(self) -> None:
        try:
            os.waitpid(self.pid, 0)
        except ChildProcessError:
            pass


_DRAWER: _Drawer | None = None


def start(argv: Sequence[str]) -> None:
    """Fork the drawing process if ``argv`` (the command's arguments) is a ``cosim run`` or
    ``cosim sweep`` that may draw figures and this process can fork safely; call it before the
    heavy imports."""
    global _DRAWER
    if (_DRAWER is not None or not argv or argv[0] not in COMMANDS or {"-h", "--help"} & set(argv)
            or not hasattr(os, "fork") or threading.active_count() > 1):
        return
    to_drawer, from_run = os.pipe()
    to_run, from_drawer = os.pipe()
    sys.stdout.flush()
    sys.stderr.flush()
    pid = os.fork()
    if pid == 0:
        os.close(from_run)
        os.close(to_run)
        _serve(argv[0], to_drawer, from_drawer)
    os.close(to_drawer)
    os.close(from_drawer)
    _DRAWER = _Drawer(pid, from_run, to_run)
    atexit.register(dismiss)  # a command that ends without figures (bad input, say) need not wait for it


def running() -> bool:
    """Whether a drawing process waits for this process's figures."""
    return _DRAWER is not None


def figure_data(scenario) -> FigureData:
    """The reducers a run of ``scenario`` fills for its figures
    (:meth:`cosim.reports.plots.FigureData.for_scenario`); with no drawing process waiting,
    matplotlib starts loading now on a thread (:func:`cosim.reports.plots.import_matplotlib_meanwhile`),
    while the run steps."""
    from .plots import FigureData, import_matplotlib_meanwhile  # deferred: see the imports above

    if not running():  # a drawing process imports it in its own
        import_matplotlib_meanwhile()
    return FigureData.for_scenario(scenario)


def draw(data: FigureData, out: Path, fmt: str) -> list[Path]:
    """The run's figures drawn into ``out``: by the drawing process if one waits, else here."""
    from .plots import FIGURES, paper_figures  # deferred: see the imports above

    return _ask(("run", data, str(out), fmt), out, FIGURES, lambda: paper_figures(data, out, fmt))


def draw_sweep(data: SweepFigures, out: Path) -> list[Path]:
    """A sweep's figures drawn into ``out``: by the drawing process if one waits, else here."""
    from .sweep_figures import NAMES, write  # deferred: see the imports above

    return _ask(("sweep", data, str(out)), out, NAMES, lambda: write(data, out))


def _ask(request: tuple, out: Path, names: Sequence[str], here) -> list[Path]:
    """``request`` sent to the drawing process, its answer: the files it wrote. ``here()`` draws
    them in this process instead: with no drawing process, or one that died or hung."""
    global _DRAWER
    drawer, _DRAWER = _DRAWER, None
    if drawer is None:
        return here()
    try:
        answer = drawer.ask(pickle.dumps(request, protocol=pickle.HIGHEST_PROTOCOL), ANSWER_TIMEOUT_S)
    except TimeoutError:  # hung (or stopped): stop it, draw them here
        drawer.stop(out, names)
        answer = None
    except BaseException:  # Ctrl-C or SIGTERM while it draws: stop it, leave no half-written file
        drawer.stop(out, names)
        raise
    if answer is None:  # it died or hung: draw them here
        return here()
    kind, value = answer
    if kind == "error":
        raise FigureError(value)
    return [Path(p) for p in value]


def dismiss() -> None:
    """The run draws no figures: stop the drawing process now rather than let it finish preparing."""
    global _DRAWER
    drawer, _DRAWER = _DRAWER, None
    if drawer is not None:
        os.close(drawer.send)
        os.close(drawer.receive)
        drawer.kill()


def _serve(command: str, receive: int, send: int) -> None:
    """The drawing process of ``command``: prepare, wait for the figures, draw them, answer;
    never returns."""
    code = 1
    try:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        os.setpgid(0, 0)  # the run stops it and the child it forks together
        from . import plots, sweep_figures  # deferred: see the imports above

        plots.import_matplotlib()
        if command == "run":
            plots.prepare(SHAPES)
        else:
            sweep_figures.prepare()
        with os.fdopen(receive, "rb") as requests:
            request = requests.read()
        if not request:  # the command ended without figures
            code = 0
            return
        kind, data, out, *fmt = pickle.loads(request)
        try:
            if kind == "run":
                files = plots.paper_figures(data, Path(out), *fmt)
            else:
                files = sweep_figures.write(data, Path(out))
            answer = ("files", [str(p) for p in files])
        except Exception as exc:
            answer = ("error", f"{type(exc).__name__}: {exc}")
        with os.fdopen(send, "wb") as answers:
            answers.write(pickle.dumps(answer))
        code = 0
    finally:
        os._exit(code)
