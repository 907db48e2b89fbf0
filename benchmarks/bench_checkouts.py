"""The paper switching run, 60 s, from two checkouts side by side.

    python benchmarks/bench_checkouts.py OLD_CHECKOUT NEW_CHECKOUT [--reps 5]

Prints each checkout's median and fastest wall time of ``run_scenario`` (no folder, no trace, no
figures: the simulation itself) over interleaved repetitions, each in a fresh process after a warm
run there (the FMUs built, the libraries loaded), the energy each gives (equal to the bit when a
change keeps the behaviour) and the ratio of the medians, new over old. Each checkout runs its own
code (``sys.path`` starts with it) and builds into its own ``build/``; this is how a restructuring
is shown to keep the paper run's speed (docs/performance.md's machines vary 3x: only the ratio of
one invocation means something).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys

CHILD = r"""
import json, sys, time
sys.path.insert(0, sys.argv[1])
import cosim.scenario as sc
from cosim.execution.run import run_scenario

s = sc.load(sc.DEFAULT_SCENARIO)
data = s.resolved()
data["output"] = {**data["output"], "trace": False, "plots": False}
s = sc.from_data(data)
run_scenario(s, None, keep_trace=False)
t = time.perf_counter()
r = run_scenario(s, None, keep_trace=False)
print(json.dumps({"wall": time.perf_counter() - t, "energy": r.metrics["energy"]}))
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("old")
    parser.add_argument("new")
    parser.add_argument("--reps", type=int, default=5)
    args = parser.parse_args()
    checkouts = (args.old, args.new)
    walls: dict[str, list[float]] = {c: [] for c in checkouts}
    energy: dict[str, float] = {}
    for rep in range(args.reps):
        for checkout in checkouts if rep % 2 == 0 else checkouts[::-1]:  # alternate who goes first
            out = subprocess.run([sys.executable, "-c", CHILD, checkout], capture_output=True, text=True,
                                 cwd=checkout, check=True)
            result = json.loads(out.stdout.strip().splitlines()[-1])
            walls[checkout].append(result["wall"])
            energy[checkout] = result["energy"]
    for checkout in checkouts:
        print(f"{checkout}: median {statistics.median(walls[checkout]):.3f} s, fastest {min(walls[checkout]):.3f} s, "
              f"energy {energy[checkout]!r}")
    ratio = statistics.median(walls[args.new]) / statistics.median(walls[args.old])
    print(f"new / old (medians): {ratio:.3f}")


if __name__ == "__main__":
    main()
