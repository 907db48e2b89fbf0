"""What the supervised child process costs: the paper's SSP export run with its FMUs isolated
(the default of ``cosim run FILE.ssp``) and in this process (``--in-process``), side by side.

    python benchmarks/bench_isolation.py [--reps 5] [--duration 60]

Exports the paper switching scenario as SSP once, then runs it ``--reps`` times each way,
alternating which goes first, each into its own output folder with its trace written (as the
command does). Prints the median and fastest wall time of :func:`run_ssp` each way, the
difference per macro step and the ratio of the medians, and checks that both give the same
energy, to the bit. The isolated run's costs: the fork, the rows copied through the pipe, the
parent's recorder (the two stores per FMI call in the C kernel are in both runs: compare
checkouts with ``benchmarks/bench_checkouts.py`` for those).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from cosim import scenario as sc
from cosim.execution.ssp import export_ssp, run_ssp
from cosim.fmus import build_all


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reps", type=int, default=5)
    parser.add_argument("--duration", type=float, default=60.0)
    args = parser.parse_args()
    scenario = sc.load(sc.DEFAULT_SCENARIO).model_copy(update={"duration": args.duration})
    with tempfile.TemporaryDirectory(prefix="bench-isolation-") as tmp:
        archive = export_ssp(scenario, Path(tmp) / "paper.ssp", build_all())
        run_ssp(archive, Path(tmp) / "warm", duration=0.2)  # the kernel built, the libraries loaded
        walls: dict[bool, list[float]] = {True: [], False: []}
        energy: dict[bool, float] = {}
        steps = 0
        for rep in range(args.reps):
            for isolate in (True, False) if rep % 2 == 0 else (False, True):
                t = time.perf_counter()
                result = run_ssp(archive, Path(tmp) / f"run-{rep}-{isolate}", keep_trace=False, isolate=isolate)
                walls[isolate].append(time.perf_counter() - t)
                assert result.ok, result.error
                energy[isolate], steps = result.metrics["energy"], result.metrics["steps"]
    for isolate, label in ((False, "in this process"), (True, "isolated (child process)")):
        w = walls[isolate]
        print(f"{label:26s} median {statistics.median(w):7.3f} s  fastest {min(w):7.3f} s  "
              f"energy {energy[isolate]!r}")
    extra = statistics.median(walls[True]) - statistics.median(walls[False])
    print(f"isolation: {extra * 1e3:+.1f} ms over {steps} steps, {extra / steps * 1e6:+.3f} us per step; "
          f"median ratio isolated/in-process {statistics.median(walls[True]) / statistics.median(walls[False]):.3f}")
    print("same energy to the bit" if energy[True] == energy[False] else "ENERGIES DIFFER")


if __name__ == "__main__":
    main()
