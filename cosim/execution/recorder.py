"""The recorder: an observer that computes the metrics from every macro step and keeps a trace.

Rows are gathered in chunks of ``CHUNK`` macro steps. At the end of each chunk the metrics'
running sums take the whole chunk (docs/model.md §5: never a decimated record), and the rows kept by the
output's ``every`` are appended to the trace CSV on disk (by :class:`TraceWriter`, on a background
thread) and, if asked, to the in-memory trace; the figures' reducers take the whole chunk. Memory is
flat in the run length unless the trace is kept in memory.

Metrics (docs/model.md §5), over the samples ``k = 0 .. N-1``:

* ``energy = sum(u_k^2) * h`` (eq. 14 under zero-order hold);
* ``mean_abs_error = mean(|y(t_k) - y_ref(t_k)|)`` with the bench's true position;
* ``std_u``: population standard deviation of ``u`` (chunks merged with Chan's formula);
* ``mean_alpha``: mean of the exponent (``None`` for a controller without one).

With the paper's reference the same four metrics are also kept per phase (docs/model.md §9),
``by_phase: {motion: {...}, rest: {...}}`` (:data:`PAPER_PHASES`), each over its own samples
(the energy summed over the phase only).
"""

from __future__ import annotations

import copy
import math
import os
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from controller.reference import Chunks, as_chunks

#: The trace's columns, in file order (issue 4's interface).
TRACE_COLUMNS = (
    "time", "y_ref", "y", "e", "u", "alpha", "sigma", "sigma_dot", "F_ref", "F_ext",
    "p_P", "p_N", "p_P_load", "p_N_load", "u_load", "v", "v_hat", "a", "a_hat",
)

CHUNK = 10_000

#: The phases of the paper's reference (docs/model.md §9), as half-open intervals ``[t0, t1)`` of
#: ``t_k = k*h`` (s), compared as the reference compares its segments' bounds.
PAPER_PHASES: dict[str, tuple[tuple[float, float], ...]] = {
    "motion": ((0.0, 20.0), (40.0, 60.0)),
    "rest": ((20.0, 40.0),),
}
#: The metrics each phase gets.
PHASE_METRICS = ("energy", "mean_abs_error", "std_u", "mean_alpha")


class TraceError(OSError):
    """Writing the trace failed (a full disk, say). ``rows`` whole rows are in the file, which ends
    on the last of them; ``written`` is the recorder's tag of the last chunk written (the
    metrics' sums over the steps in the file), ``None`` if no chunk was."""

    def __init__(self, message: str, rows: int, written) -> None:
        super().__init__(message)
        self.rows = rows
        self.written = written


class TraceWriter:
    """Appends chunks of the trace to a file, CSV or Parquet, on a background thread.

    Formatting floats at full precision is the costly part of a CSV trace (about 14 us a row with
    ``numpy.savetxt``); pyarrow's CSV writer formats each float as its shortest round-trip
    decimal in C++ and, writing to its own file object, releases the GIL, so on a second core the
    writing overlaps the run. Parquet (``fmt="parquet"``) stores the doubles as they are, one row
    group per chunk, compressed with zstd: smaller and faster to write (docs/performance.md).

    Chunks are written in order by one thread. If a write fails, nothing more is written, a CSV
    file is cut back to the end of its last whole chunk (a truncation needs no free space), a
    Parquet file (unreadable without its footer) is removed; :meth:`append` raises
    :class:`TraceError` once, so that the run stops, and :meth:`close` raises it again.
    """

    #: Chunks queued at most; past that, append waits, so memory stays flat if the disk is slow.
    MAX_PENDING = 4

    def __init__(self, path: Path, columns: tuple[str, ...], fmt: str = "csv", name: str | None = None) -> None:
        # pyarrow when a trace is written, not at import: 80 ms (pyarrow.csv 90, pyarrow.parquet
        # 290, python -X importtime here) that a run without a trace file (a sweep's) never needs
        import pyarrow as pa

        if fmt not in ("csv", "parquet"):
            raise ValueError(f"trace format must be csv or parquet, not {fmt!r}")
        self.path = Path(path)
        self.name = name or self.path.name  # the file's name for messages (it may be written under a temporary one)
        self.columns = columns
        self.format = fmt
        # A native file: pyarrow writes it without taking the GIL (a Python file object would).
        self._file = pa.OSFile(str(path), "wb")
        self._parquet = None
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="trace-writer")
        self._pending: list = []
        #: CPU seconds the writer thread has spent formatting and writing (for the benchmark).
        self.cpu_s = 0.0
        self.rows = 0  # whole rows in the file
        self.written = None  # the tag of the last chunk written
        self._end = 0  # bytes of the file up to its last whole chunk
        self.error: TraceError | None = None
        self._raised = False
        if fmt == "csv":
            self._pending.append(self._pool.submit(self._guarded, self._header))

    def _header(self) -> None:
        self._file.write((",".join(self.columns) + "\n").encode("ascii"))

    def _guarded(self, write, *args) -> None:
        if self.error is not None:
            return
        try:
            write(*args)
            self._end = self._file.tell()
        except Exception as exc:
            self._fail(exc)

    def _write(self, columns: list[np.ndarray], tag) -> None:
        import pyarrow as pa  # deferred: see __init__
        import pyarrow.csv as pa_csv

        start = time.thread_time()
        arrow = pa.table(dict(zip(self.columns, columns)))  # contiguous columns: wrapped, not copied
        if self.format == "csv":
            pa_csv.write_csv(arrow, self._file, pa_csv.WriteOptions(include_header=False))
        else:
            import pyarrow.parquet as pq  # deferred: see __init__, and only a Parquet trace needs it

            if self._parquet is None:
                # doubles rarely repeat: no dictionary; their bytes split by significance compress
                # better (5.1 MB against 7.4 MB for 10 s of the paper run, at 40 % of the CPU)
                # (the doubles only: a typed SSP trace's integer, boolean and string columns as they are)
                split = [f.name for f in arrow.schema if pa.types.is_floating(f.type)]
                self._parquet = pq.ParquetWriter(self._file, arrow.schema, compression="zstd", use_dictionary=False,
                                                 use_byte_stream_split=split)
            self._parquet.write_table(arrow)
        self.rows += arrow.num_rows
        self.written = tag
        self.cpu_s += time.thread_time() - start  # one writer thread: no race

    def _fail(self, exc: Exception) -> None:
        what = os.strerror(exc.errno) if isinstance(exc, OSError) and exc.errno else str(exc).splitlines()[0]
        try:
            self._file.close()
        except Exception:
            pass
        if self.format == "csv":
            os.truncate(self.path, self._end)
            kept = f"{self.name} ends on its row {self.rows}, the last whole one"
        else:
            self.path.unlink(missing_ok=True)
            self.rows = 0
            kept = f"{self.name} removed: a Parquet file cut short cannot be read"
        self.error = TraceError(f"writing the trace failed: {what} ({kept})", self.rows, self.written)

    def append(self, columns: list[np.ndarray], tag=None) -> None:
        """Queue one chunk, given as one contiguous array per column; ``tag`` (the recorder's
        sums after it) is :attr:`written` once the chunk is in the file."""
        while self._pending and (self._pending[0].done() or len(self._pending) >= self.MAX_PENDING):
            self._pending.pop(0).result()  # waits if needed
        if self.error is not None:
            if not self._raised:
                self._raised = True
                raise self.error
            return
        self._pending.append(self._pool.submit(self._guarded, self._write, columns, tag))

    def close(self) -> None:
        self._pool.shutdown(wait=True)
        self._pending.clear()
        if self.error is None:
            try:
                if self._parquet is not None:
                    self._parquet.close()
                self._file.close()
            except Exception as exc:
                self._fail(exc)
        if self.error is not None:
            raise self.error


def _finite(value: float | None) -> float | None:
    """``None`` for a non-finite metric (a run that broke down), as metrics.json has it."""
    return None if value is None or not math.isfinite(value) else value


@dataclass
class MetricSums:
    """Running sums of the metrics, merged chunk by chunk.

    ``phases`` (name -> intervals ``[t0, t1)`` of time, s), if given, keeps the sums of each
    phase's own samples as well; :meth:`add` then needs the samples' times ``t``.
    """

    phases: dict[str, tuple[tuple[float, float], ...]] | None = None
    n: int = 0
    sum_u2: float = 0.0
    sum_abs_e: float = 0.0
    max_abs_e: float = 0.0
    mean_u: float = 0.0
    m2_u: float = 0.0
    sum_alpha: float = 0.0
    alpha_defined: bool = True
    by_phase: dict[str, MetricSums] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.by_phase = {name: MetricSums() for name in self.phases or {}}

    def add(self, u: np.ndarray, e: np.ndarray, alpha: np.ndarray, t: np.ndarray | None = None) -> None:
        """Fold in a chunk of samples: commands ``u`` (V), errors ``e`` (m), exponents ``alpha``
        and, with phases, their times ``t`` (s)."""
        if self.phases:
            if t is None:
                raise ValueError("MetricSums with phases needs the samples' times")
            for name, intervals in self.phases.items():
                inside = np.zeros(t.shape, dtype=bool)
                for t0, t1 in intervals:
                    inside |= (t >= t0) & (t < t1)
                self.by_phase[name].add(u[inside], e[inside], alpha[inside])
        n_b = u.size
        if n_b == 0:
            return
        mean_b = float(np.mean(u))
        m2_b = float(np.sum((u - mean_b) ** 2))
        n_a = self.n
        delta = mean_b - self.mean_u
        total = n_a + n_b
        self.mean_u += delta * n_b / total
        self.m2_u += m2_b + delta * delta * n_a * n_b / total
        self.n = total
        self.sum_u2 += float(np.sum(u * u))  # not np.dot: BLAS kernels sum in CPU-chosen orders
        abs_e = np.abs(e)
        self.sum_abs_e += float(np.sum(abs_e))
        self.max_abs_e = max(self.max_abs_e, float(np.max(abs_e)))
        if np.any(np.isnan(alpha)):
            self.alpha_defined = False
        else:
            self.sum_alpha += float(np.sum(alpha))

    def metrics(self, h: float) -> dict[str, Any]:
        """The metrics of docs/model.md §5 for step ``h`` (s), and ``by_phase`` with phases."""
        if self.n == 0:
            out: dict[str, Any] = {"energy": 0.0, "mean_abs_error": None, "max_abs_error": None,
                                   "std_u": None, "mean_u": None, "mean_alpha": None}
        else:
            out = {
                "energy": self.sum_u2 * h,
                "mean_abs_error": self.sum_abs_e / self.n,
                "max_abs_error": self.max_abs_e,
                "std_u": math.sqrt(self.m2_u / self.n),
                "mean_u": self.mean_u,
                "mean_alpha": self.sum_alpha / self.n if self.alpha_defined else None,
            }
        if self.phases:
            out["by_phase"] = {name: {k: _finite(v) for k, v in sums.metrics(h).items() if k in PHASE_METRICS}
                               for name, sums in self.by_phase.items()}
        return out


@dataclass
class Recorder:
    """Observer of :class:`cosim.execution.master.Master` for the bench system.

    ``columns`` maps each trace column to where it is found: ``("bus", i)`` a bus signal at
    ``t_k``, ``("applied", j)`` the ``j``-th input given to the slaves for the step (flattened),
    ``("ref", r)`` row ``r`` of the reference array; ``time`` and ``e`` are derived.

    ``reducers`` take every macro step's columns, chunk by chunk, whatever ``every`` and ``keep``
    say: ``add(k0, columns)`` with the samples from ``k0`` (the figures' envelopes,
    :class:`cosim.reports.plots.Envelope`, drawn without keeping the trace).
    """

    step: float
    columns: dict[str, tuple[str, int]]
    reference: np.ndarray | Chunks  # y_ref and its derivatives: (4, N), or (4, n) per chunk
    every: int = 1
    csv_path: Path | None = None
    keep: bool = True
    trace_format: str = "csv"  # the file at csv_path: csv or parquet
    trace_name: str | None = None  # its name in messages
    reducers: tuple = ()
    sums: MetricSums = field(default_factory=MetricSums)
    _k0: int = 0
    _chunks: list[np.ndarray] = field(default_factory=list)
    _writer: TraceWriter | None = None
    #: seconds spent in the recorder by the master's thread, and by the trace writer's (CPU), and
    #: waiting at :meth:`close` for the writer to finish (for the benchmark's split)
    busy_s: float = 0.0
    writer_cpu_s: float = 0.0
    close_wait_s: float = 0.0

    def __post_init__(self) -> None:
        missing = [c for c in TRACE_COLUMNS if c not in self.columns and c not in ("time", "e")]
        if missing:
            raise ValueError(f"the recorder has no source for {', '.join(missing)}")
        if self.csv_path is not None:
            self._writer = TraceWriter(self.csv_path, TRACE_COLUMNS, self.trace_format, self.trace_name)

    def observe_rows(self, rows: np.ndarray, n_bus: int) -> None:
        """A block of steps at once (from the master's stepper): each row is the bus at ``t_k``
        followed by the inputs given to the slaves. Blocks come in chunks of ``CHUNK`` steps."""
        start = time.perf_counter()
        if rows.shape[0]:
            self._fold(rows[:, :n_bus], rows[:, n_bus:])
        self.busy_s += time.perf_counter() - start

    def _fold(self, bus: np.ndarray, applied: np.ndarray) -> None:
        n = bus.shape[0]
        k = np.arange(self._k0, self._k0 + n)
        ref = as_chunks(self.reference)(self._k0, self._k0 + n)
        cols: dict[str, np.ndarray] = {"time": k * self.step}
        for name, (kind, i) in self.columns.items():
            column = {"bus": bus, "applied": applied}[kind][:, i] if kind != "ref" else ref[i]
            cols[name] = np.ascontiguousarray(column)  # same sums whatever the row layout
        cols["e"] = cols["y"] - cols["y_ref"]
        with np.errstate(over="ignore", invalid="ignore"):  # a diverging run: its metrics say so
            self.sums.add(cols["u"], cols["e"], cols["alpha"], cols["time"])
        for reducer in self.reducers:
            reducer.add(self._k0, cols)
        keep = (k % self.every) == 0
        kept = [cols[c] if self.every == 1 else cols[c][keep] for c in TRACE_COLUMNS]
        if self.keep:
            self._chunks.append(np.column_stack(kept))
        if self._writer is not None:
            self._writer.append(kept, copy.deepcopy(self.sums))  # the sums over the steps on disk
        self._k0 += n

    def close(self) -> None:
        """Close the trace file; raises :class:`TraceError` if writing it failed."""
        if self._writer is not None:
            start = time.perf_counter()
            try:
                self._writer.close()
            finally:
                self.close_wait_s = time.perf_counter() - start
                self.writer_cpu_s = self._writer.cpu_s
                self._writer = None

    @property
    def steps(self) -> int:
        return self._k0

    def trace(self) -> dict[str, np.ndarray]:
        """The recorded trace as arrays by column name."""
        table = np.concatenate(self._chunks) if self._chunks else np.zeros((0, len(TRACE_COLUMNS)))
        return {c: table[:, i] for i, c in enumerate(TRACE_COLUMNS)}
