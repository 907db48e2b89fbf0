"""Scenarios run on Dask workers that share nothing with the client but Dask.

The sweeps (:mod:`cosim.studies.sweep`) and the calibration use this module; a worker needs only
the installed package (and a C compiler, as everywhere the package runs, for its stepping kernel
and compiled controllers, built once per machine into ``~/.cache/pneumatic-cosim``).

What travels, and what does not:

* the FMUs go to every worker once, as bytes, in the :class:`FMUBundle` worker plugin (also to
  workers that join later); the worker writes them under its machine's Dask scratch folder in
  ``cosim-fmus/<digest>/``, ``<digest>`` being the content hash of the FMUs' bytes, so a second
  worker on the machine, or a second sweep with the same FMUs, finds them there;
* a task carries a batch of resolved scenarios as plain data (dicts, never a path);
* a task returns, per run, its metrics, and when asked its files (``metrics.json``,
  ``scenario.yaml``, ``trace.csv`` and the figures, as bytes) or its trace (arrays); the client
  alone writes them anywhere.

The API, for the client side::

    with open_pool(scheduler=None, workers=2, timeout=60.0, fmu_dir=folder) as pool:
        for i, result in pool.map(scenarios, want=("metrics",)):
            ...  # result of scenarios[i], in the order the batches finish

:func:`open_pool` connects to ``scheduler`` (or starts a local cluster of ``workers`` processes),
waits up to ``timeout`` seconds for a worker, installs the FMUs of ``fmu_dir`` and has every
worker probe that it can run them (:func:`probe`: import, FMUs loaded, C kernel compiled). It
raises :class:`ClusterError` (one line) when the scheduler cannot be reached or has no worker in
time; when no worker can serve, the pool's :attr:`Pool.unable` says why, in one line, and
:meth:`Pool.map` fails every run with that reason. :meth:`Pool.map` groups the runs into batches
(:func:`batches`, sized from their ``n_steps``, the costliest started first), one task each, and
yields ``(index, result)``; a batch whose worker is lost is run again by Dask elsewhere; one that
cannot run at all (a worker that cannot unpickle it, killed too often) fails its runs with the
reason.
Other work (a calibration's evaluations) goes through :meth:`Pool.share` and :meth:`Pool.each`.

For the worker side (and the client's in-process mode), :func:`run_batch` runs scenarios one
after the other with FMU slaves instantiated once per process and thread and reset between runs
(``fmi2Reset``: the same bits as a run alone). A result is a dict::

    {"metrics": {...},                  # always: cosim run's metrics.json, with status and error
     "files": {"metrics.json": b"..."}, # with "files" in want: the run folder's files as bytes
     "trace": {"time": array, ...},     # with "trace" in want: the recorded trace (every step kept)
     "total_s": 0.071}                  # this run's time on the worker, its set-up included
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import re
import shutil
import signal
import socket
import tempfile
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from distributed.diagnostics.plugin import WorkerPlugin

from controller.compiled import library as controller_library

from .. import scenario as sc
from ..execution.kernel import library
from ..execution.run import default_slaves, folder_files, run_scenario
from ..execution.slaves import DirectFMUSlave
from ..fmus import build_all
from ..reports.run_figures import RUN_FIGURES
from . import prefork

FMU_IDS = ("ElectropneumaticBench", "LoadForcePID")
WANTS = frozenset({"metrics", "files", "trace"})
#: batches per worker a map aims at, so that the last batches to finish leave little idle time
BATCHES_PER_WORKER = 4
#: the most steps a batch holds (about 2 s of runs on this project's reference machine), so that
#: a lost worker costs little and the progress bar moves
MAX_BATCH_STEPS = 800_000


class ClusterError(RuntimeError):
    """The cluster cannot serve: unreachable, no worker in time; the message is one line."""


# ------------------------------------------------------------------------------------------
# The worker side
# ------------------------------------------------------------------------------------------

#: digest -> folder of the FMUs installed in this process (by the plugin or :func:`install_fmus`)
_INSTALLED: dict[str, Path] = {}
#: digest -> this process's answer to :func:`probe` for those FMUs, once it passed
_PROBED: dict[str, str] = {}
_local = threading.local()


class FMUBundle(WorkerPlugin):
    """The FMUs' bytes, written once to each worker's local disk, cached there by content hash."""

    idempotent = True  # registering the same FMUs again (a second sweep) sends nothing

    def __init__(self, fmus: dict[str, bytes]) -> None:
        self.fmus = dict(sorted(fmus.items()))
        digest = hashlib.sha256()
        for name, data in self.fmus.items():
            digest.update(name.encode() + b"\0" + hashlib.sha256(data).digest())
        self.digest = digest.hexdigest()[:16]
        self.name = f"cosim-fmus-{self.digest}"

    @classmethod
    def from_folder(cls, folder: str | Path) -> FMUBundle:
        """The two FMUs of ``folder`` (``ElectropneumaticBench.fmu``, ``LoadForcePID.fmu``)."""
        return cls({f"{name}.fmu": (Path(folder) / f"{name}.fmu").read_bytes() for name in FMU_IDS})

    def setup(self, worker) -> None:
        # the parent of a worker's own folder is its machine's scratch space, shared by its workers
        install_fmus(self, Path(worker.local_directory).parent)
        # the worker's temporary files (a run's folder, its FMUs unpacked) in its own folder: a worker
        # stopped in the middle of a run (Ctrl-C on the sweep) left them in TMPDIR; this folder goes
        # with the worker, and a local cluster's scratch space with the cluster (_close_cluster)
        tempfile.tempdir = worker.local_directory


def install_fmus(bundle: FMUBundle, root: Path) -> Path:
    """Write ``bundle``'s FMUs into ``root/cosim-fmus/<digest>/`` unless there already; return the
    folder. Each file is written to a temporary name and renamed, so a file present is whole."""
    folder = root / "cosim-fmus" / bundle.digest
    folder.mkdir(parents=True, exist_ok=True)
    for name, data in bundle.fmus.items():
        target = folder / name
        if not target.exists() or target.stat().st_size != len(data):
            fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{name}.")
            with os.fdopen(fd, "wb") as f:
                f.write(data)
            os.replace(tmp, target)
    _INSTALLED[bundle.digest] = folder
    return folder


def fmu_folder(fmus: str | Path | None) -> Path | None:
    """The folder of the FMUs ``fmus`` names: a digest installed in this process, or a folder
    (``None``: the package's own build, made if needed)."""
    if fmus is None:
        return None
    if isinstance(fmus, str) and fmus in _INSTALLED:
        return _INSTALLED[fmus]
    folder = Path(fmus)
    if not (folder / f"{FMU_IDS[0]}.fmu").exists():
        raise FileNotFoundError(f"no FMU {FMU_IDS[0]}.fmu in {fmus} on {socket.gethostname()} "
                                "(a Dask worker gets them from the pool's FMU plugin)")
    return folder


def _slaves(folder: Path | None, with_pid: bool, scenario) -> tuple:
    """This thread's reusable slaves for ``folder`` (made on first use)."""
    cache = _local.__dict__.setdefault("slaves", {})
    key = (folder, with_pid)
    if key not in cache:
        cache[key] = default_slaves(scenario, folder, reuse=True)
    return cache[key]


def _discard(folder: Path | None, with_pid: bool) -> None:
    """Free this thread's slaves of ``folder``: a run that failed leaves them in no known state."""
    for slave in _local.__dict__.get("slaves", {}).pop((folder, with_pid), ()):
        if slave is not None:
            slave.close()


def run_batch(
    scenarios: Sequence[dict[str, Any]], want: Sequence[str] = ("metrics",), fmus: str | Path | None = None
) -> list[dict[str, Any]]:
    """Run resolved scenarios (``Scenario.resolved()`` dicts) one after the other; one result each
    (format in the module docstring), in order. ``fmus``: see :func:`fmu_folder`.

    The FMU slaves are made once per process and thread and reset between runs. A run that raises
    is a result with status ``failed`` and the exception as its error; the batch goes on. A run
    stopped by Ctrl-C (status ``interrupted``) ends the batch there.
    """
    unknown = set(want) - WANTS
    if unknown:
        raise ValueError(f"want: unknown {sorted(unknown)}; known: {sorted(WANTS)}")
    folder = fmu_folder(fmus)
    results = []
    for data in scenarios:
        result = _run_one(data, set(want), folder)
        results.append(result)
        if result["metrics"].get("status") == "interrupted":
            break
    return results


def stopped(metrics: dict[str, Any]) -> KeyboardInterrupt:
    """The stop of a sweep or calibration run in this process, whose run a signal interrupted: a
    KeyboardInterrupt with that signal (``signum``; the command exits 128 + it). A SIGTERM was said
    as SIGINT (exit 130), and a calibration took its interrupted run for a bad point (exit 1)."""
    found = re.search(r"interrupted by (SIG[A-Z]+)", metrics.get("error") or "")
    stop = KeyboardInterrupt()
    stop.signum = signal.Signals[found.group(1)] if found else signal.SIGINT
    return stop


def _run_one(data: dict[str, Any], want: set[str], folder: Path | None) -> dict[str, Any]:
    t0 = time.perf_counter()
    result: dict[str, Any] = {}
    with_pid = data.get("load", {}).get("kind", "none") != "none"
    try:
        scenario = sc.from_data(data)
        with_pid = scenario.load.kind != "none"
        slaves = _slaves(folder, with_pid, scenario)
        if "files" in want and (scenario.output.trace or scenario.output.plots):
            run, result["files"] = _run_in_folder(scenario, slaves, keep_trace="trace" in want)
        else:  # a sweep's usual run: its two small files made in memory, no folder to write and read back
            run = run_scenario(scenario, None, slaves=slaves, keep_trace="trace" in want, figures=RUN_FIGURES)
            if "files" in want:
                result["files"] = folder_files(run)
        result["metrics"] = run.metrics
        if "trace" in want:
            result["trace"] = run.trace
        if run.status != "ok":
            _discard(folder, with_pid)
    except Exception as exc:  # one run's failure must not stop the batch
        _discard(folder, with_pid)
        result["metrics"] = {"status": "failed", "error": f"{type(exc).__name__}: {exc}", "wall_s": None}
        if "files" in want:
            result["files"] = {"metrics.json": (json.dumps(result["metrics"], indent=2) + "\n").encode(),
                               "scenario.yaml": yaml.dump(data, Dumper=sc.SAFE_DUMPER, sort_keys=False).encode()}
    result["total_s"] = time.perf_counter() - t0
    return result


def _run_in_folder(scenario, slaves: tuple, keep_trace: bool) -> tuple[Any, dict[str, bytes]]:
    """A run with a trace file or figures, into a temporary folder; the run and its files as bytes."""
    with tempfile.TemporaryDirectory(prefix="cosim-run-") as tmp:
        # the figures are drawn from data reduced as the run streams, never from the trace
        run = run_scenario(scenario, tmp, slaves=slaves, keep_trace=keep_trace, figures=RUN_FIGURES)
        # hidden files are the run's own (its folder lock, its disk reserve), not results
        files = {p.name: p.read_bytes() for p in sorted(Path(tmp).iterdir())
                 if p.is_file() and not p.name.startswith(".")}
    return run, files


def probe(fmus: str | Path | None) -> str:
    """What a worker says when asked whether it can run the bench: loads both FMUs (instantiate,
    initialise, free), the C stepping kernel and the compiled controller (compiled here the first
    time); returns ``host pid``. Raises what stops it.

    FMUs installed by digest are content-addressed: a process that passed the probe for a digest
    answers at once the next time (a second sweep on a warm cluster), without loading them again."""
    if isinstance(fmus, str) and fmus in _PROBED:
        return _PROBED[fmus]
    folder = fmu_folder(fmus)
    if folder is None:
        folder = Path(build_all()[FMU_IDS[0]]).parent
    for name in FMU_IDS:
        slave = DirectFMUSlave(folder / f"{name}.fmu", name)
        try:
            slave.setup(0.0, {})
        finally:
            slave.close()
    library()
    controller_library()
    answer = f"{socket.gethostname()} {os.getpid()}"
    if isinstance(fmus, str) and fmus in _INSTALLED:
        _PROBED[fmus] = answer
    return answer


# ------------------------------------------------------------------------------------------
# The client side
# ------------------------------------------------------------------------------------------


def n_steps(data: dict[str, Any]) -> int:
    """A resolved scenario's macro steps, its expected cost."""
    return max(1, round(float(data["duration"]) / float(data["step"])))


def batches(costs: Sequence[int], workers: int, max_steps: int = MAX_BATCH_STEPS) -> list[list[int]]:
    """Consecutive runs grouped into batches: about :data:`BATCHES_PER_WORKER` per worker, none
    above ``max_steps`` unless one run alone is; returns the runs' indices per batch, the
    costliest batch first (equal ones in order).

    :meth:`Pool.map` gives them Dask priorities in this order, so the longest batches start
    first and the last to finish are short ones: the idle time at the end of a map (its tail) is
    about the cost of a short batch, not of the longest (longest processing time first)."""
    target = min(max_steps, math.ceil(sum(costs) / max(1, workers * BATCHES_PER_WORKER)))
    groups: list[list[int]] = []
    load = 0
    for i, cost in enumerate(costs):
        if groups and load + cost <= target:
            groups[-1].append(i)
            load += cost
        else:
            groups.append([i])
            load = cost
    return sorted(groups, key=lambda group: -sum(costs[i] for i in group))


def reason(exc: BaseException) -> str:
    """One line saying why: the root of the exception's chain (a missing module, not Dask's wrapper)."""
    while exc.__cause__ is not None:
        exc = exc.__cause__
    # Dask hands back an error it could not unpickle as a bare Exception of its repr
    text = str(exc) if type(exc) is Exception else f"{type(exc).__name__}: {exc}"
    return text.strip().splitlines()[0]


def failed(reason: str) -> dict[str, Any]:
    """The result of a run that could not run, with its reason."""
    return {"metrics": {"status": "failed", "error": reason, "wall_s": None}}


@dataclass
class Pool:
    """A Dask client whose workers were given the FMUs and probed (made by :func:`open_pool`)."""

    client: Any
    address: str
    digest: str
    #: address -> "host pid" of the workers that passed :func:`probe`
    serving: dict[str, str]
    #: address -> reason of the workers that did not
    refused: dict[str, str]

    @property
    def workers(self) -> int:
        return len(self.serving)

    @property
    def unable(self) -> str | None:
        """Why no worker can serve (one line), or ``None``."""
        if self.serving:
            return None
        address, reason = next(iter(self.refused.items()))
        return (f"no worker of the Dask scheduler {self.address} can run the bench "
                f"({len(self.refused)} tried); {address}: {reason}")

    def share(self, data: Any) -> Any:
        """``data`` sent to every serving worker once; the Dask future to hand to :meth:`each`
        (keep it as long as the calls need it)."""
        where = {"workers": list(self.serving)} if self.refused else {}
        [future] = self.client.scatter([data], broadcast=True, hash=False, **where)
        return future

    def each(self, fn: Callable[[Any, Any], dict[str, Any]], shared: Any, items: Sequence[Any]
             ) -> list[dict[str, Any]]:
        """``fn(shared, item)`` for every item on the serving workers, results in order; ``shared``:
        best a future of :meth:`share`. A call that cannot run (its worker lost too often) gives
        ``{"status": "failed", "error": why}``. For work that is not a scenario (a calibration's
        evaluations)."""
        if self.unable is not None:
            return [{"status": "failed", "error": self.unable}] * len(items)
        where = {"workers": list(self.serving)} if self.refused else {}
        futures = [self.client.submit(fn, shared, item, pure=False, **where) for item in items]
        try:
            results = []
            for future in futures:
                try:
                    results.append(future.result())
                except Exception as exc:
                    results.append({"status": "failed", "error": reason(exc)})
            return results
        finally:
            _cancel_pending(self.client, futures)

    def map(self, scenarios: Sequence[dict[str, Any]], want: Sequence[str] = ("metrics",)
            ) -> Iterator[tuple[int, dict[str, Any]]]:
        """Run ``scenarios`` in batches; yield ``(index, result)`` as batches finish. Leaving the
        loop early (Ctrl-C, ``break``) cancels the batches not done."""
        from distributed import as_completed

        if self.unable is not None:
            for i in range(len(scenarios)):
                yield i, failed(self.unable)
            return
        groups = batches([n_steps(s) for s in scenarios], self.workers)
        # workers that failed the probe get no batch; otherwise any worker, newcomers included
        where = {"workers": list(self.serving)} if self.refused else {}
        futures = {}
        for rank, group in enumerate(groups):
            batch = [scenarios[i] for i in group]
            key = f"cosim-batch-{hashlib.sha256(repr(batch).encode()).hexdigest()[:16]}-{len(futures)}"
            futures[self.client.submit(run_batch, batch, tuple(want), self.digest, key=key, pure=False,
                                       priority=len(groups) - rank, **where)] = group
        try:
            for future in as_completed(futures):
                group = futures[future]
                try:
                    results = future.result()
                except Exception as exc:  # the batch could not run (lost too often, unpicklable)
                    results = [failed(reason(exc))] * len(group)
                yield from zip(group, results)
        finally:
            _cancel_pending(self.client, futures)


def _cancel_pending(client, futures) -> None:
    """Cancel the futures not done (a loop left early); the done ones are only let go: a cancel
    is a round trip to the scheduler, and a future dropped is released without one."""
    pending = [future for future in futures if not future.done()]
    if pending:
        client.cancel(pending)


@contextlib.contextmanager
def _ignore_ctrl_c() -> Iterator[None]:
    """Ignore SIGINT while local worker processes start, so that they inherit it: a Ctrl-C on the
    terminal reaches the whole process group, and stopping the workers is the client's job."""
    import signal

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _probe_all(client, digest: str, timeout: float) -> tuple[dict[str, str], dict[str, str]]:
    """Every worker's answer to :func:`probe` within ``timeout``: (serving, refused with why).

    Out of band (``Client.run``), not as a task: a worker that cannot unpickle a task message
    (the package missing) dies of it, while ``run`` returns the error."""
    from concurrent.futures import ThreadPoolExecutor
    from concurrent.futures import TimeoutError as Late

    addresses = list(client.scheduler_info(n_workers=-1).get("workers", {}))
    pool = ThreadPoolExecutor(1)
    answers = pool.submit(client.run, probe, digest, on_error="return")
    try:
        replies = answers.result(timeout=timeout)
    except Late:
        replies = {}
    finally:
        pool.shutdown(wait=False)
    serving, refused = {}, {}
    for address in addresses:
        reply = replies.get(address)
        if isinstance(reply, str):
            serving[address] = reply
        elif isinstance(reply, BaseException):
            refused[address] = reason(reply)
        else:
            refused[address] = f"did not answer within {timeout:g} s"
    return serving, refused


#: the threads closing pools opened with ``close_later`` (see :func:`wait_closed`)
_CLOSING: list[threading.Thread] = []


#: The scratch folder of each local cluster open (local_cluster), by the cluster's id.
_SCRATCH: dict[int, str] = {}


def _close(client, cluster) -> None:
    """Close a pool's client, then its local cluster (if it started one) and its scratch folder."""
    try:
        client.close()
    finally:
        if cluster is not None:
            _close_cluster(cluster)


def _close_cluster(cluster) -> None:
    try:
        cluster.close()
    finally:
        scratch = _SCRATCH.pop(id(cluster), None)
        if scratch is not None:
            shutil.rmtree(scratch, ignore_errors=True)


def _close_quietly(client, cluster) -> None:
    with contextlib.suppress(Exception):  # closing is not a result: a failure to close says nothing of the runs
        _close(client, cluster)


def wait_closed(timeout: float | None = None) -> None:
    """Wait for the pools opened with ``close_later`` to be closed (their workers stopped)."""
    while _CLOSING:
        _CLOSING.pop().join(timeout)


def local_cluster(workers: int):
    """A ``LocalCluster`` of ``workers`` single-threaded processes on 127.0.0.1, the dashboard on a
    free port, its workers ignoring SIGINT (:func:`_ignore_ctrl_c`) and forked from the fork
    server if the ``cosim`` command started one (:mod:`cosim.studies.prefork`)."""
    import logging

    import dask
    from distributed import LocalCluster

    dask.config.set(prefork.dask_config())  # for the nannies' restarts too, not only their start
    # the cluster's scratch space (its dask-scratch-space, the FMUs the workers install) in a folder
    # of its own, removed when the cluster closes (_close): it was left in the temporary folder
    scratch = tempfile.mkdtemp(prefix="cosim-dask-")
    try:
        with _ignore_ctrl_c(), dask.config.set({"temporary-directory": scratch}):
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                                   dashboard_address="127.0.0.1:0", local_directory=scratch,
                                   # a worker's ERROR lines are its heartbeat failing while the cluster stops
                                   # (after Ctrl-C, on a loaded machine: a traceback on the user's terminal);
                                   # a run's own failure comes back as its result, not as a log line
                                   silence_logs=logging.CRITICAL)
    except BaseException:
        shutil.rmtree(scratch, ignore_errors=True)
        raise
    _SCRATCH[id(cluster)] = scratch
    return cluster


@contextlib.contextmanager
def open_pool(scheduler: str | None = None, workers: int | None = None, timeout: float = 60.0,
              fmu_dir: str | Path | None = None, close_later: bool = False) -> Iterator[Pool]:
    """A :class:`Pool` on ``scheduler`` or on a local cluster of ``workers`` single-threaded
    processes (default: one per core); see the module docstring. Closes what it opened: at once,
    or with ``close_later`` on a thread (a local cluster's workers take a few tenths of a second
    to stop, time the caller can spend drawing), which :func:`wait_closed` joins and which the
    interpreter waits for at exit (it is not a daemon), so no worker outlives the command."""
    from distributed import Client

    if fmu_dir is None:
        fmu_dir = Path(build_all()[FMU_IDS[0]]).parent
    bundle = FMUBundle.from_folder(fmu_dir)
    cluster = None
    where = scheduler or "(local cluster)"
    try:
        if scheduler is None:
            cluster = local_cluster(workers or os.cpu_count() or 1)
            client = Client(cluster)
        else:
            client = Client(scheduler, timeout=min(timeout, 10.0))
    except (OSError, TimeoutError) as exc:
        if cluster is not None:
            _close_cluster(cluster)
        raise ClusterError(f"cannot reach the Dask scheduler {where}: {exc}") from None
    try:
        try:
            client.wait_for_workers(1, timeout=timeout)
        except TimeoutError:
            raise ClusterError(f"the Dask scheduler {where} has no workers (waited {timeout:g} s; "
                               "start some with 'dask worker ADDRESS' or give --timeout)") from None
        with contextlib.suppress(Exception):  # which worker failed, and why, the probe says
            client.register_plugin(bundle)
        serving, refused = _probe_all(client, bundle.digest, timeout)
        yield Pool(client, where, bundle.digest, serving, refused)
    finally:
        if close_later:
            closing = threading.Thread(target=_close_quietly, args=(client, cluster), name="cosim-close-pool")
            closing.start()
            _CLOSING.append(closing)
        else:
            _close(client, cluster)
