"""``python -m fmu_plant build [--out DIR] [--force]``: build this package's two FMUs (the bench and
its load PID) and print their paths; all four: ``cosim build-fmu``."""

from __future__ import annotations

import argparse
import sys

from .build import RECIPES, BuildError, build_fmus


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m fmu_plant", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    b = sub.add_parser("build", help="build ElectropneumaticBench.fmu and LoadForcePID.fmu")
    b.add_argument("--out", default="build/fmus", help="output folder (default build/fmus)")
    b.add_argument("--force", action="store_true", help="rebuild even when the cache is up to date")
    args = parser.parse_args(argv)
    try:
        paths = build_fmus(RECIPES, args.out, force=args.force)
    except BuildError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    for path in paths.values():
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
