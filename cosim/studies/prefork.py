"""The local cluster's worker processes, forked from a server that imported their modules while
the command was starting.

A ``cosim sweep`` or ``cosim calibrate`` on a local cluster (no ``--scheduler``, no
``--in-process``) spends about 1.5 s of its start in the workers' own imports (Dask's
distributed, numpy, the package's execution modules), one fresh interpreter per worker, after the
client has done the same imports and built the FMUs. :func:`start`, called by the ``cosim``
command before it loads its own modules, starts multiprocessing's fork server with those modules
to preload: it imports them on the other core while the client imports and plans; the local
cluster's nannies then ask it for their worker processes (Dask's
``distributed.worker.multiprocessing-method: forkserver``), each a fork of a process that has
imported everything. The measurements are in docs/sweeps.md ("The workers forked").

The server is started with SIGINT ignored, so its workers ignore it as spawned ones do (a Ctrl-C
on the terminal reaches the whole process group, and stopping the workers is the client's job),
and with the environment Dask's nanny gives a spawned worker by default
(``distributed.nanny.pre-spawn-environ``: one BLAS thread, malloc trimming, a fixed hash seed),
which a fork server would otherwise not pass on. The command kills and reaps it when it is done
(:func:`stop`). Dask's setting stays in force for the whole life of the process's local
clusters, so that a worker its nanny restarts (one that died) is forked from the server too, and
ignores SIGINT as its first did.

Only the ``cosim`` command starts it: :func:`cosim.studies.sweep.run_sweep` called from Python
starts its workers the usual way (spawned), unless the caller called :func:`start` first.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys

#: the modules a worker process needs, imported once in the fork server
PRELOAD = (
    "distributed",
    "distributed.nanny",
    "yaml",
    "cosim.scenario",
    "cosim.execution.run",
    "cosim.execution.slaves",
    "cosim.execution.kernel",
    "controller.compiled",
    "cosim.studies.cluster",
)
#: the commands that may start a local cluster
COMMANDS = ("sweep", "calibrate")
#: what ``distributed.nanny.pre-spawn-environ`` sets by default before a worker process starts
#: (an environment variable already set is kept, as Dask does)
PRE_SPAWN_ENVIRON = {"MALLOC_TRIM_THRESHOLD_": "65536", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
                     "OPENBLAS_NUM_THREADS": "1"}
#: the hash seed Dask's nanny gives its workers (unless its own configuration sets one)
HASH_SEED = "6640"

_started = False


def wanted(argv: list[str]) -> bool:
    """Whether the command line ``argv`` (without the program) may start a local cluster."""
    if not argv or argv[0] not in COMMANDS:
        return False
    for arg in argv[1:]:
        option = arg.split("=", 1)[0]
        # argparse takes any unambiguous prefix of an option (--sched, --in)
        if arg.startswith("--") and len(option) > 2 and any(
                name.startswith(option) for name in ("--scheduler", "--in-process", "--help")):
            return False
        if arg == "-h":
            return False
    return True


def start(argv: list[str] | None = None) -> bool:
    """Start the fork server if the command line ``argv`` (default ``sys.argv[1:]``) may start a
    local cluster; return whether it runs. Only from the main thread (it ignores SIGINT while the
    server starts, so that the server and its children inherit that); the ``cosim`` command calls
    it after forking its drawing process, which must not hold the server's pipe."""
    global _started
    if _started:
        return True
    if not wanted(sys.argv[1:] if argv is None else argv):
        return False
    import multiprocessing
    import threading

    if threading.current_thread() is not threading.main_thread():  # signals are the main thread's
        return False
    if "forkserver" not in multiprocessing.get_all_start_methods():  # Windows: spawned workers
        return False
    from multiprocessing import forkserver

    multiprocessing.set_forkserver_preload(list(PRELOAD))
    added = {key: value for key, value in PRE_SPAWN_ENVIRON.items() if key not in os.environ}
    added["PYTHONHASHSEED"] = HASH_SEED  # as Dask's nanny: its config, not the environment, may change it
    kept = {key: os.environ.get(key) for key in added}
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        os.environ.update(added)
        forkserver.ensure_running()
        _started = True
    except OSError:  # no fork server (no temporary folder for its socket): spawned workers
        _started = False
    finally:
        signal.signal(signal.SIGINT, previous)
        for key, value in kept.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
    return _started


def stop() -> None:
    """Kill the fork server, if :func:`start` started it, and reap it: the ``cosim`` command's
    last act, when the workers forked from it are gone. Else the server, which holds the
    command's standard output and error, would spend 0.2-0.35 s shutting its interpreter down
    after the command ended (while a pipe reading the command's output waits for it), or go on
    importing if the command ended first. Never raises."""
    global _started
    if not _started:
        return
    _started = False
    from multiprocessing import forkserver

    server = forkserver._forkserver  # multiprocessing's own: the one the nannies forked from
    pid = getattr(server, "_forkserver_pid", None)
    if pid is None:
        return
    with contextlib.suppress(OSError):
        os.kill(pid, signal.SIGKILL)  # it holds nothing that needs its exit: a socket, removed below
    with contextlib.suppress(Exception):
        server._stop()  # closes its pipe, reaps it, removes its socket


def dask_config() -> dict[str, str]:
    """The Dask configuration under which this process's local clusters start (and restart) their workers:
    ``distributed.worker.multiprocessing-method: forkserver`` once :func:`start` started the
    server, else nothing (Dask's default, ``spawn``, or the user's own setting)."""
    return {"distributed.worker.multiprocessing-method": "forkserver"} if _started else {}
