"""The signals that stop a run or a command, SIGINT and SIGTERM, and their handling while a run goes.

This module loads nothing heavy: the command line imports it before anything else.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time


def stop_signals() -> tuple[signal.Signals, ...]:
    """The signals that stop a command or a run, SIGINT and SIGTERM, less any this process
    ignores: one it inherited ignored (a job that a non-interactive shell started with ``&``
    ignores SIGINT) must stay ignored, so its handler is left as it is."""
    return tuple(s for s in (signal.SIGINT, signal.SIGTERM) if signal.getsignal(s) is not signal.SIG_IGN)


class StopSignals:
    """SIGINT and SIGTERM, handled alike while it is entered (in the main thread): the first
    signal is noted in :attr:`signal`, for the run to stop at its next step and keep what it has.

    Inside :meth:`raising`, a signal raises ``KeyboardInterrupt`` at once instead (once), for work
    that can be dropped halfway, such as drawing figures. Elsewhere a thread does not handle
    signals and :attr:`signal` stays ``None``.
    """

    def __init__(self) -> None:
        self.signal: int | None = None
        self._raise = False
        self._previous: dict[int, object] = {}

    @property
    def name(self) -> str:
        return signal.Signals(self.signal).name if self.signal is not None else ""

    def _note(self, signum, _frame) -> None:
        if self.signal is None:
            self.signal = signum
        if self._raise:
            self._raise = False
            raise KeyboardInterrupt

    def __enter__(self) -> StopSignals:
        if threading.current_thread() is threading.main_thread():
            for sig in stop_signals():
                self._previous[sig] = signal.signal(sig, self._note)
        return self

    def __exit__(self, *exc) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler if handler is not None else signal.SIG_DFL)
        self._previous.clear()

    def raising(self) -> _Raising:
        return _Raising(self)


class _Raising:
    def __init__(self, stop: StopSignals) -> None:
        self._stop = stop

    def __enter__(self) -> None:
        self._stop._raise = True
        if self._stop.signal is not None:  # it came before: stop now
            self._stop._raise = False
            raise KeyboardInterrupt

    def __exit__(self, *exc) -> None:
        self._stop._raise = False


#: The environment variable of the test hook :func:`hold_for_test` (tests/cosim/test_reliability.py).
HOLD_ENV = "COSIM_TEST_HOLD"


def hold_for_test(point: str, stop: StopSignals) -> None:
    """A test hook: with ``COSIM_TEST_HOLD=<point>`` in the environment, say so on stderr and wait
    here (60 s at most) for a signal, so that a test can send one at this moment of a run.
    Points: ``setup`` (before the first step), ``trace`` (after the last step, before the trace
    is closed), ``figures`` (before the figures)."""
    if os.environ.get(HOLD_ENV) != point:
        return
    sys.stderr.write(f"cosim: test hold at {point}\n")  # one write: a signal cannot fall between text and newline
    sys.stderr.flush()
    deadline = time.monotonic() + 60
    while stop.signal is None and time.monotonic() < deadline:
        time.sleep(0.01)
