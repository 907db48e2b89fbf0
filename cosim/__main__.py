"""``python -m cosim`` is the ``cosim`` command."""

import gc
import sys


def main() -> int:
    """The ``cosim`` command (the console script): a ``cosim run`` or ``cosim sweep`` first forks
    the process that will draw its figures, before the modules load (:mod:`cosim.reports.drawing`);
    a ``cosim sweep`` or ``cosim calibrate`` on a local cluster then starts the server its worker
    processes will be forked from, which imports their modules meanwhile (:mod:`cosim.studies.prefork`).

    When the command is done, the objects it made are frozen out of the garbage collector
    (``gc.freeze``): the interpreter's exit then skips the full collections of everything the
    command imported (numpy, CasADi, pydantic, Dask: about 0.45 s of a ``cosim sweep`` on this
    project's machine, docs/performance.md). The exit still joins the threads, runs the ``atexit``
    handlers and frees what is not in a reference cycle; the command's files are all closed by then."""
    # deferred: the drawing process and the fork server start before the command's modules load
    from .reports import drawing
    from .studies import prefork

    drawing.start(sys.argv[1:])
    prefork.start(sys.argv[1:])
    from .cli import main as cli_main  # deferred: loaded after the forks above (CasADi, NumPy: about 0.6 s)

    try:
        return cli_main()
    finally:
        prefork.stop()
        gc.freeze()


if __name__ == "__main__":
    sys.exit(main())
