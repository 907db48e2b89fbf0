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
which a fork server would otherwise not pass on. The server ends when the command's process does
(multiprocessing closes the pipe it watches; a command that ends before the server's imports are
done, which takes the client longer than the server, leaves it to end when they are).

Only the ``cosim`` command starts it: :func:`cosim.studies.sweep.run_sweep` called from Python
starts its workers the usual way (spawned), unless the caller called :func:`start` first.
"""

from __future__ import annotations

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
    "cosim.execution.native",
    "controller.native",
    "cosim.studies.cluster",
)
#: the commands that may start a local cluster
COMMANDS = ("sweep", "calibrate")
#: what ``distributed.nanny.pre-spawn-environ`` sets by default before a worker process starts
#: (an environment variable already set is kept, as Dask does)
PRE_SPAWN_ENVIRON = {"MALLOC_TRIM_THRESHOLD_": "65536", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
                     "OPENBLAS_NUM_THREADS": "1"}
#: the hash seed Dask's nanny gives its workers when none is set
HASH_SEED = "6640"

_started = False


def wanted(argv: list[str]) -> bool:
    """Whether the command line ``argv`` (without the program) may start a local cluster."""
    if not argv or argv[0] not in COMMANDS:
        return False
    for arg in argv[1:]:
        if arg in ("--scheduler", "--in-process", "-h", "--help") or arg.startswith("--scheduler="):
            return False
    return True


def start(argv: list[str] | None = None) -> bool:
    """Start the fork server if the command line ``argv`` (default ``sys.argv[1:]``) may start a
    local cluster; return whether it runs. Call it before the process starts a thread: the server
    is a fresh interpreter, but its start forks this process."""
    global _started
    if _started:
        return True
    if not wanted(sys.argv[1:] if argv is None else argv):
        return False
    import multiprocessing

    if "forkserver" not in multiprocessing.get_all_start_methods():  # Windows: spawned workers
        return False
    from multiprocessing import forkserver

    multiprocessing.set_forkserver_preload(list(PRELOAD))
    added = {key: value for key, value in PRE_SPAWN_ENVIRON.items() if key not in os.environ}
    if os.environ.get("PYTHONHASHSEED") in (None, "0"):
        added["PYTHONHASHSEED"] = HASH_SEED
    kept = {key: os.environ.get(key) for key in added}
    os.environ.update(added)
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        forkserver.ensure_running()
        _started = True
    except (OSError, ImportError):  # no fork server (no temporary folder for its socket): spawned workers
        _started = False
    finally:
        signal.signal(signal.SIGINT, previous)
        for key, value in kept.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
    return _started


def dask_config() -> dict[str, str]:
    """The Dask configuration under which this process's local clusters start their workers:
    ``distributed.worker.multiprocessing-method: forkserver`` once :func:`start` started the
    server, else nothing (Dask's default, ``spawn``, or the user's own setting)."""
    return {"distributed.worker.multiprocessing-method": "forkserver"} if _started else {}
