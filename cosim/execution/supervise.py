"""Someone else's FMUs in a supervised child process: a crash or a hang in a binary ends the run,
not the command (docs/model.md §5.2).

:func:`run_supervised` forks. The child steps the FMUs (``work``), sending each chunk of recorded
rows through a pipe as the master hands it over, then its result, and only then terminates and
frees the FMUs (``after``), so that a binary that crashes in ``fmi2FreeInstance`` cannot lose a
finished run. The parent keeps what no child can lose: the rows, given to its observer (the
recorder: the trace file and the metrics' sums) as they come, the output folder's lock, its
reserve and ``metrics.json`` (:class:`~cosim.execution.folder.RunFolder`), the temporary folder the
child unpacks the FMUs into (removed by the parent however the child ends) and the signals. A
SIGINT or SIGTERM is passed on to the child, which stops at its next step as a run in one process
does; a child that does not end within :data:`GRACE_S` (an FMU looping in ``fmi2DoStep``) is
killed. A child that died says nothing: the parent reads which FMI call of which component it
died in from :data:`cosim.execution.calls.RECORD`, memory the two share.

Cost: one fork per run, the rows copied once through the pipe (formatting them stays on the
parent's side, as the trace writer's thread would in one process), and two stores per FMI call
in the C kernel; ``benchmarks/bench_isolation.py`` measures it against the same run in one process.
"""

from __future__ import annotations

import os
import pickle
import select
import signal
import struct
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .calls import CALLS, CONTROLLER, DO_STEP, GET_REAL, NO_CALL, RECORD, SET_REAL
from .signals import StopSignals

#: Seconds a child is given to stop after a signal was passed on to it (or to leave after it sent
#: its result) before it is killed.
GRACE_S = 3.0
#: The child's exit code when it could not send its result (a bug of the master, not an FMU's).
NO_RESULT = 70


@dataclass
class Death:
    """How the child ended other than by sending its result and leaving: the signal or exit code,
    and the call it was in (``component``, ``call``, ``step`` as in
    :class:`~cosim.execution.calls.CallRecord`, ``-1`` where none); ``killed``: by the parent,
    after a stop signal and :data:`GRACE_S`; ``after_result``: the result had been sent."""

    signal: int | None
    exit_code: int | None
    component: int
    call: int
    step: int
    killed: bool = False
    after_result: bool = False

    @property
    def how(self) -> str:
        if self.signal is not None:
            return signal.Signals(self.signal).name
        return f"exit code {self.exit_code}"

    def describe(self, names: list[str], time_of: Callable[[int], float]) -> str:
        """One line: who, in which call, when, how."""
        who = names[self.component] if 0 <= self.component < len(names) else None
        stepping = self.call in (SET_REAL, DO_STEP, GET_REAL, CONTROLLER)  # the step cell is the kernel's
        when = f" at t = {time_of(self.step):.9g} s" if self.step >= 0 and stepping else ""
        if self.call == NO_CALL or (who is None and self.call != CALLS.index("the compiled controller")):
            after = f" after a call of {who}" if who else ""
            return f"the simulation's process died ({self.how}) outside any FMU call{after}{when}"
        what = f"{who}: {CALLS[self.call]}" if who else CALLS[self.call]
        if self.killed:
            return f"{what} did not return{when} within {GRACE_S:g} s of the signal; its process was killed"
        return f"{what} crashed{when} ({self.how}); the simulation's process died"


class RowSender:
    """The child's observer: each chunk of rows sent to the parent as it is handed over."""

    def __init__(self, fd: int) -> None:
        self._fd = fd

    def observe_rows(self, rows, n_bus: int) -> None:
        if not rows.shape[0]:
            return
        if rows.dtype == np.float64:  # the usual rows: their bytes as they are
            _send(self._fd, ROWS, memoryview(np.ascontiguousarray(rows)).cast("B"))
        else:  # a typed system's rows of Python objects (strings, booleans)
            _send(self._fd, OBJECT_ROWS, pickle.dumps(rows, protocol=pickle.HIGHEST_PROTOCOL))


ROWS, OBJECT_ROWS, RESULT = b"R", b"O", b"D"
_HEADER = struct.Struct("<cQ")  # the frame's kind and its payload's length


def _send(fd: int, kind: bytes, payload) -> None:
    view = memoryview(_HEADER.pack(kind, len(payload)) + bytes(payload)) if len(payload) < 1 << 16 else None
    if view is None:
        _write_all(fd, memoryview(_HEADER.pack(kind, len(payload))))
        view = memoryview(payload)
    _write_all(fd, view)


def _write_all(fd: int, view: memoryview) -> None:
    while view:
        view = view[os.write(fd, view):]


def run_supervised(work: Callable[[RowSender], Any], after: Callable[[], None], stop: StopSignals,
                   tmpdir: Path, on_rows: Callable[[np.ndarray], None], row_len: int,
                   grace: float = GRACE_S) -> tuple[Any, Death | None]:
    """``work(sender)`` in a forked child, then ``after()`` there; returns ``(result, death)``.

    ``work`` hands its rows (``row_len`` doubles each) to ``sender.observe_rows``; the parent gives
    each chunk to ``on_rows`` as it arrives (an exception ``on_rows`` raises, a full disk, kills
    the child and is raised here). ``result`` is what ``work`` returned (an exception it
    raised is raised here), or ``None`` if the child died first; ``death`` is ``None`` when the
    child left cleanly. The child makes its temporary files under ``tmpdir`` (the caller removes
    it). ``stop`` must be entered: its signals are passed on to the child."""
    RECORD.clear()
    read_end, write_end = os.pipe()
    for stream in (sys.stdout, sys.stderr):
        stream.flush()
    pid = os.fork()
    if pid == 0:  # pragma: no cover - the child (its coverage is the tests' subprocesses')
        _child(work, after, read_end, write_end, tmpdir)
    os.close(write_end)
    frames = _Frames(on_rows, row_len)
    exit_status, killed, left_late = _supervise(pid, read_end, frames, stop, grace)
    if frames.error is not None:
        raise frames.error
    death = None
    # exit code 0 without the result is a death too: an FMU that calls exit(0) in a call ends the child
    if os.WIFSIGNALED(exit_status) or os.WEXITSTATUS(exit_status) != 0 or left_late or frames.result is None:
        component, call, step = RECORD.read()
        sig = os.WTERMSIG(exit_status) if os.WIFSIGNALED(exit_status) else None
        code = os.WEXITSTATUS(exit_status) if os.WIFEXITED(exit_status) else None
        death = Death(sig, code, component, call, step, killed=killed or left_late)
    if frames.result is None:  # it died before sending it
        return None, death
    if death is not None:
        death.after_result = True
    ok, value = pickle.loads(frames.result)
    if not ok:
        raise value
    return value, death


class _Frames:
    """The parent's side of the pipe: frames parsed as bytes come, rows handed on."""

    def __init__(self, on_rows: Callable[[np.ndarray], None], row_len: int) -> None:
        self._buffer = bytearray()
        self._on_rows, self._row_len = on_rows, row_len
        self.result: bytes | None = None
        self.error: Exception | None = None

    def feed(self, block: bytes) -> None:
        buf = self._buffer
        buf += block
        start = 0
        while len(buf) - start >= _HEADER.size:
            kind, n = _HEADER.unpack_from(buf, start)
            end = start + _HEADER.size + n
            if len(buf) < end:
                break
            payload = bytes(buf[start + _HEADER.size:end])
            if kind == RESULT:
                self.result = payload
            elif self.error is None:
                try:
                    rows = pickle.loads(payload) if kind == OBJECT_ROWS else \
                        np.frombuffer(payload, dtype=float).reshape(-1, self._row_len)
                    self._on_rows(rows)
                except Exception as exc:  # the observer's (a full disk): raised once the child is gone
                    self.error = exc
            start = end
        del buf[:start]


def _child(work, after, read_end: int, write_end: int, tmpdir: Path) -> None:
    code = 0
    try:
        os.close(read_end)
        tempfile.tempdir = str(tmpdir)
        try:
            payload = pickle.dumps((True, work(RowSender(write_end))), protocol=pickle.HIGHEST_PROTOCOL)
        except BaseException as exc:  # sent to the parent, raised there
            payload = pickle.dumps((False, _picklable(exc)), protocol=pickle.HIGHEST_PROTOCOL)
        _send(write_end, RESULT, payload)
        os.close(write_end)
        after()
    except BaseException:
        code = NO_RESULT
    finally:
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        finally:
            os._exit(code)


def _picklable(exc: BaseException) -> BaseException:
    """``exc`` if it survives a pickle round trip, else a ``RuntimeError`` saying it."""
    try:
        pickle.loads(pickle.dumps(exc))
        return exc
    except Exception:
        return RuntimeError(f"{type(exc).__name__}: {exc}")


def _supervise(pid: int, read_end: int, frames: _Frames, stop: StopSignals, grace: float) -> tuple[int, bool, bool]:
    """Take the child's frames while it runs; pass a stop signal on, kill it ``grace`` seconds
    later, or ``grace`` seconds after its result if it does not leave. Returns the wait status,
    whether it was killed after a signal, whether after its result."""
    pidfd = os.pidfd_open(pid) if hasattr(os, "pidfd_open") else None
    reading, forwarded_at, result_at = True, None, None
    killed = left_late = False
    try:
        while True:
            now = time.monotonic()
            if frames.error is not None and not killed:  # nothing more can be kept: the run ends here
                killed = True
                _kill(pid, signal.SIGKILL)
            if stop.signal is not None and forwarded_at is None:
                forwarded_at = now
                _kill(pid, stop.signal)
            if frames.result is not None and result_at is None:
                result_at = now
            starts = [t for t in (forwarded_at, result_at) if t is not None]
            if starts and now > min(starts) + grace and not (killed or left_late):
                if frames.result is None:
                    killed = True
                else:
                    left_late = True
                _kill(pid, signal.SIGKILL)
            waiting = ([read_end] if reading else []) + ([pidfd] if pidfd is not None else [])
            ready, _, _ = select.select(waiting, [], [], 0.05)
            if reading and read_end in ready:
                block = os.read(read_end, 1 << 20)
                if block:
                    frames.feed(block)
                else:
                    reading = False
            done, status = os.waitpid(pid, os.WNOHANG)
            if done:
                while reading and (block := os.read(read_end, 1 << 20)):
                    frames.feed(block)
                return status, killed, left_late
    finally:
        os.close(read_end)
        if pidfd is not None:
            os.close(pidfd)


def _kill(pid: int, sig: int) -> None:
    try:
        os.kill(pid, sig)
    except ProcessLookupError:
        pass
