"""A run's output folder and what it guarantees, in one place: :class:`RunFolder`.

Every command that writes a run's results into a folder (``cosim run SCENARIO``, ``cosim run
FILE.ssp``; designed for ``calibrate`` and ``sweep`` too) enters a :class:`RunFolder`:

* **checked** before anything runs: made if missing, written into once (a file in its place or
  above it, a read-only disk: :class:`OutputError` in one line);
* **one folder, one run**: the folder's lock file (``.cosim.lock``, ``flock``: the kernel releases
  it when its process ends, even by SIGKILL) is held from start to end, and another run into it
  is refused (:class:`OutputError` naming the holder's pid);
* **no leftovers**: the temporary files of a run that was killed (``.*.part``) are removed once
  the lock is held, and, at :meth:`RunFolder.start`, an earlier run's results (the trace files
  and whatever its ``metrics.json`` listed), so that none sits beside this run's;
* **room to say why**: :attr:`RESERVE_BYTES` are kept on the disk from the start, released just
  before the last ``metrics.json`` is written, so that a full disk still lets the run say so;
* **whole files**: every result is written under a temporary name and renamed into place
  (:mod:`cosim.execution.files`); a file streamed as the run goes (the trace, whose
  :class:`~cosim.execution.recorder.TraceWriter` keeps it to whole rows) is written under
  :meth:`RunFolder.temporary` and kept by :meth:`RunFolder.keep`;
* **``metrics.json`` on every ending**: it says ``running`` from the start (:meth:`RunFolder.start`),
  then :meth:`RunFolder.finish` writes the run's, listing its files; a disk too full even for that
  leaves no ``metrics.json`` saying ``running`` and tells the caller why;
* **temporaries cleaned up** on leaving, however the run ends (its reserve, its unfinished parts),
  and the lock file removed before the lock is released.

Signals are the caller's to handle (:class:`~cosim.execution.signals.StopSignals`), for the
whole of the ``with`` block, so that a signal at any moment still ends in ``metrics.json``.
"""

from __future__ import annotations

import fcntl
import json
import os
import tempfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from .files import atomic_write, make_ordinary, temp_name

#: The lock file of an output folder (``flock``: the kernel releases it when its process ends, however).
LOCK_NAME = ".cosim.lock"
#: Disk space a run keeps from its start for ``metrics.json``, so that a full disk still lets it say why.
RESERVE_BYTES = 256 * 1024
#: The trace's file by format; an earlier run's trace is removed whatever this run writes.
TRACE_FILES = {"csv": "trace.csv", "parquet": "trace.parquet"}
METRICS = "metrics.json"


class OutputError(Exception):
    """An output folder a run cannot write into, or one another run is using; ``str()`` is one line."""


class NotAFolderError(OutputError):
    """An output folder that is a file, or is under one: a mistake in the command, not the disk's."""


def check_output_folder(out: Path) -> None:
    """Make ``out`` if missing and check that a run can write into it; else raise
    :class:`OutputError` in one line (a file there or above it: :class:`NotAFolderError`; a read-only
    disk, no permission)."""
    for folder in (out, *out.parents):
        if os.path.lexists(folder):
            if not folder.is_dir():
                what = "" if folder == out else f"{folder} "
                raise NotAFolderError(f"{out}: {what}is a file, not a folder")
            break
    try:
        out.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=out, prefix=".cosim-probe.", suffix=".part")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise OutputError(f"{out}: cannot write into this folder: {exc.strerror or exc}") from None


def metrics_text(metrics: dict[str, Any]) -> str:
    """``metrics.json``'s text."""
    return json.dumps(metrics, indent=2, allow_nan=False) + "\n"


def _lock(out: Path) -> int:
    """Hold ``out``'s lock (its open descriptor), or refuse if another run holds it. A run that
    locked a lock file since removed (by the run that held it, leaving) takes the new one."""
    path = out / LOCK_NAME
    while True:
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise OutputError(f"{out}: cannot write into this folder: {exc.strerror or exc}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip()
            os.close(fd)
            by = f" (pid {holder})" if holder else ""
            raise OutputError(f"{out}: another run is writing into this folder{by}; one folder, one run") from None
        try:
            if os.fstat(fd).st_ino == os.stat(path).st_ino:
                break
        except FileNotFoundError:
            pass
        os.close(fd)
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
    except OSError:  # the pid only serves the message above: a full disk must not stop the run
        pass
    return fd


class RunFolder:
    """One run's output folder (see the module doc): ``with RunFolder(out) as folder: ...``.

    ``results``: the names of this kind of run's result files, removed at :meth:`start` whatever
    an earlier ``metrics.json`` says (by default the trace files).
    """

    def __init__(self, path: str | Path, results: Iterable[str] = TRACE_FILES.values()) -> None:
        self.path = Path(path)
        self.results = tuple(results)
        self._kept: list[Path] = []  # streamed files kept (the trace)
        self._written: list[Path] = []  # files written whole (scenario.yaml)
        self._metrics: list[Path] = []  # metrics.json, once written by finish
        self._added: list[Path] = []  # files written by others (the figures)
        self._fd: int | None = None
        self._temporaries: list[Path] = []
        self._reserve: Path | None = None

    # -- entering and leaving ---------------------------------------------------------------------
    def __enter__(self) -> RunFolder:
        check_output_folder(self.path)
        self._fd = _lock(self.path)
        try:
            for stale in self.path.glob(".*.part"):
                if stale.is_file():
                    stale.unlink(missing_ok=True)
        except BaseException:
            self._release()
            raise
        return self

    def __exit__(self, *exc) -> None:
        for path in (self._reserve, *self._temporaries):
            if path is not None:
                path.unlink(missing_ok=True)
        self._reserve = None
        self._temporaries.clear()
        self._release()

    def _release(self) -> None:
        if self._fd is not None:
            (self.path / LOCK_NAME).unlink(missing_ok=True)
            os.close(self._fd)
            self._fd = None

    # -- the run's files --------------------------------------------------------------------------
    @property
    def files(self) -> list[Path]:
        """The run's files, as :meth:`finish` lists them in ``metrics.json``: the streamed ones
        (the trace), those written whole, ``metrics.json``, then those others wrote (figures)."""
        return [*self._kept, *self._written, *self._metrics, *self._added]

    def error(self, exc: OSError) -> OutputError:
        """The one line of a folder the run could not start writing into."""
        return OutputError(f"{self.path}: cannot write the run's results: {exc.strerror or exc}")

    def start(self, files: dict[str, str | bytes], running: dict[str, Any]) -> None:
        """Begin the run: the reserve kept, an earlier run's results removed, ``files`` (name ->
        text) written and a ``metrics.json`` saying ``running`` (``running`` its content).
        Raises ``OSError`` (a full or read-only disk; :meth:`error` words it)."""
        self._reserve = temp_name(self.path / ".reserve")
        self._reserve.write_bytes(bytes(RESERVE_BYTES))
        self._forget_previous()
        for name, text in files.items():
            self.write(name, text)
        atomic_write(self.path / METRICS, metrics_text(running))

    def _forget_previous(self) -> None:
        try:
            earlier = json.loads((self.path / METRICS).read_text(encoding="utf-8")).get("files", [])
        except (OSError, ValueError, AttributeError):
            earlier = []
        for name in {*self.results, *(n for n in earlier if isinstance(n, str))}:
            if name == Path(name).name and not name.startswith("."):
                (self.path / name).unlink(missing_ok=True)

    def write(self, name: str, text: str | bytes) -> Path:
        """``name`` written whole (atomically), one of the run's files."""
        path = self.path / name
        atomic_write(path, text)
        return self._add(self._written, path)

    def temporary(self, name: str) -> Path:
        """A temporary name for a file streamed as the run goes (the trace), to :meth:`keep` at
        the end; removed on leaving if it was not kept."""
        part = temp_name(self.path / name)
        self._temporaries.append(part)
        return part

    def keep(self, part: Path, name: str) -> Path | None:
        """The streamed file ``part`` renamed into place as ``name`` (if it exists: a Parquet
        trace cut short is removed), one of the run's files."""
        if part in self._temporaries:
            self._temporaries.remove(part)
        if not part.exists():
            return None
        make_ordinary(part)
        os.replace(part, self.path / name)
        return self._add(self._kept, self.path / name)

    def add(self, paths: Iterable[Path]) -> None:
        """Files written into the folder by others for the run (its figures)."""
        for path in paths:
            self._add(self._added, Path(path))

    def _add(self, files: list[Path], path: Path) -> Path:
        if path not in self.files:
            files.append(path)
        return path

    def finish(self, metrics: dict[str, Any]) -> str | None:
        """The run's ``metrics.json``, listing its files (``metrics["files"]``, set here), written
        whole; the reserve is released first, for it. Returns ``None``, or why it could not be
        written (a full disk): then no ``metrics.json`` is left saying ``running``. May be
        called again (after the figures, say)."""
        if self._reserve is not None:
            self._reserve.unlink(missing_ok=True)
            self._reserve = None
        path = self.path / METRICS
        self._metrics = [path]
        metrics["files"] = [p.name for p in self.files]
        try:
            atomic_write(path, metrics_text(metrics))
        except OSError as exc:
            path.unlink(missing_ok=True)
            self._metrics = []
            return f"metrics.json could not be written: {exc.strerror or exc}"
        return None
