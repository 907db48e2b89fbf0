"""Execution: one co-simulation run. The master and its slaves (FMU and plain-Python), the native
stepping kernel, the references the run is driven by, the recorder that observes it, and
:func:`run.run_scenario` that puts them together for one scenario."""

import signal


def stop_signals() -> tuple[signal.Signals, ...]:
    """The signals that stop a command or a run, SIGINT and SIGTERM, less any this process
    ignores: one it inherited ignored (a job that a non-interactive shell started with ``&``
    ignores SIGINT) must stay ignored, so its handler is left as it is."""
    return tuple(s for s in (signal.SIGINT, signal.SIGTERM) if signal.getsignal(s) is not signal.SIG_IGN)
