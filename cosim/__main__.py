"""``python -m cosim`` is the ``cosim`` command."""

import sys


def main() -> int:
    """The ``cosim`` command (the console script): a ``cosim run`` first forks the process that
    will draw its figures, before the modules load (:mod:`cosim.reports.drawing`)."""
    from .reports import drawing

    drawing.start(sys.argv[1:])
    from .cli import main as cli_main

    return cli_main()


if __name__ == "__main__":
    sys.exit(main())
