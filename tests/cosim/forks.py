"""Helpers of the tests that fork (the figures' children, the drawing process): such a check runs
in a new interpreter, since a process forks only where no other thread is alive, which the test
process need not be (a Dask cluster started by an earlier test leaves threads behind)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def in_a_new_interpreter(module: str, check: str, folder: Path, timeout: float = 600) -> dict:
    """What ``check`` (a function of the test module ``module``, e.g. ``"test_plots"``) returns,
    JSON, run on ``folder`` in a new interpreter."""
    code = (f"import json, sys; from tests.cosim.{module} import {check}; "
            f"print(json.dumps({check}(sys.argv[1])))")
    proc = subprocess.run([sys.executable, "-c", code, str(folder)], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.splitlines()[-1])


def counting_forks() -> list[int]:
    """Make ``os.fork`` note each child's pid (in a process of its own: nothing to undo)."""
    forks: list[int] = []
    fork = os.fork

    def counting_fork():
        pid = fork()
        if pid:
            forks.append(pid)
        return pid

    os.fork = counting_fork
    return forks


def reaped(pid: int) -> bool:
    """Whether the child ``pid`` has been waited for (it is no zombie)."""
    try:
        os.waitpid(pid, os.WNOHANG)
    except ChildProcessError:
        return True
    return False
