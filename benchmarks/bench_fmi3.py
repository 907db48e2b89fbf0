"""What the FMI 3.0 route of the master costs: the paper's closed loop exported with the FMI 2.0 and
with the FMI 3.0 archives, each run by `run_ssp` in this process, alternated.

    python benchmarks/bench_fmi3.py [--reps 5] [--duration 4]

The FMI 3.0 components are ``cosim.execution.fmi3.FMI3Slave``s: the C kernel calls
``cosim/execution/c/fmi3_shim.c``, which calls ``fmi3SetFloat64``/``fmi3GetFloat64``/``fmi3DoStep``
of the FMU (one direct call more per FMI call), and the FMU's FMI 3.0 layer calls the core's FMI 2.0
functions. Prints the median and fastest wall time per macro step each way and checks that both give
the same energy, to the bit. Each run is timed whole (the archive unpacked, the FMUs loaded, set up,
stepped) and, with the master's ``timing``, its FMI calls alone (the sum of ``timings_s``): the
difference of the two is the setup's.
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
    parser.add_argument("--duration", type=float, default=4.0)
    args = parser.parse_args()
    root = Path(__file__).resolve().parents[1]
    data = sc.load(root / "scenarios" / "paper" / "switching.yaml").resolved()
    scenario = sc.from_data({**data, "duration": args.duration}, source="bench_fmi3")
    folder = Path(tempfile.mkdtemp(prefix="bench-fmi3-"))
    archives = {fmi: export_ssp(scenario, folder / f"fmi{fmi}.ssp", build_all(fmi=fmi)) for fmi in (2, 3)}
    times: dict[int, list[float]] = {2: [], 3: []}
    calls: dict[int, list[float]] = {2: [], 3: []}
    energy: dict[int, float] = {}
    for rep in range(args.reps):
        for fmi in ((2, 3) if rep % 2 == 0 else (3, 2)):
            start = time.perf_counter()
            result = run_ssp(archives[fmi], isolate=False, keep_trace=False, timing=True)
            times[fmi].append(time.perf_counter() - start)
            calls[fmi].append(sum(result.metrics["timings_s"].values()))
            energy[fmi] = result.metrics["energy"]
    steps = scenario.n_steps
    for fmi in (2, 3):
        print(f"FMI {fmi}.0: median {statistics.median(times[fmi]) / steps * 1e6:.2f} us, fastest "
              f"{min(times[fmi]) / steps * 1e6:.2f} us per macro step ({steps} steps, {args.reps} runs); "
              f"the FMI calls: median {statistics.median(calls[fmi]) / steps * 1e6:.2f} us, fastest "
              f"{min(calls[fmi]) / steps * 1e6:.2f} us")
    print(f"the same energy, to the bit: {energy[2] == energy[3]} ({energy[2]!r})")


if __name__ == "__main__":
    main()
