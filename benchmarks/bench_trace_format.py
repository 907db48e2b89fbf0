"""The trace's two formats on the paper's 60 s switching run: size on disk and time to write.

    python benchmarks/bench_trace_format.py [--reps 3] [--duration 60]

For each format (``output.format: csv``, ``parquet``), ``--reps`` runs of
:func:`cosim.execution.run.run_scenario` with every step recorded (300 000 rows of 19 doubles
for 60 s) and no figures, each in its own child process, then the median of:

* the trace file's size;
* the trace writer's CPU time on its own thread (formatting and writing: the write cost itself,
  most of which overlaps the run on a second core);
* the run's wall time (the simulation and the trace written) and, as the baseline measured in the
  same invocation, the same run with no trace (``output.trace: false``).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

SCENARIO = ROOT / "scenarios" / "paper" / "switching.yaml"


def child(fmt: str, duration: float) -> dict:
    from cosim import scenario as sc
    from cosim.execution.run import TRACE_FILES, run_scenario

    data = sc.load(SCENARIO).resolved()
    trace = fmt != "none"
    data.update(duration=duration, output={"every": 1, "plots": False, "trace": trace,
                                           "format": fmt if trace else "csv"})
    with tempfile.TemporaryDirectory() as out:
        result = run_scenario(sc.from_data(data), out, keep_trace=False, timing=True)
        assert result.ok, result.error
        size = (Path(out) / TRACE_FILES[fmt]).stat().st_size if trace else 0
    return {"size_mb": size / 1e6, "wall_s": result.metrics["wall_s"],
            "writer_cpu_s": result.metrics["timings_s"]["trace writer (its own thread, CPU)"]}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--reps", type=int, default=3)
    p.add_argument("--duration", type=float, default=60.0)
    p.add_argument("--child", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.child:
        print(json.dumps(child(args.child, args.duration)))
        return
    from cosim.fmus import build_all

    build_all()
    rows = {}
    for fmt in ("none", "csv", "parquet"):
        runs = []
        for _ in range(args.reps):
            proc = subprocess.run([sys.executable, __file__, "--child", fmt, "--duration", str(args.duration)],
                                  capture_output=True, text=True, check=True)
            runs.append(json.loads(proc.stdout.splitlines()[-1]))
        rows[fmt] = {k: statistics.median(r[k] for r in runs) for k in runs[0]}
    print(f"paper switching scenario, {args.duration:g} s, every step recorded, median of {args.reps}\n")
    print(f"{'trace':<10}{'size MB':>9}{'writer CPU s':>14}{'run wall s':>12}")
    for fmt, label in (("none", "no trace"), ("csv", "csv"), ("parquet", "parquet")):
        r = rows[fmt]
        print(f"{label:<10}{r['size_mb']:>9.1f}{r['writer_cpu_s']:>14.2f}{r['wall_s']:>12.2f}")
    csv, pq = rows["csv"], rows["parquet"]
    print(f"\nparquet against csv: {csv['size_mb'] / pq['size_mb']:.1f}x smaller, "
          f"{csv['writer_cpu_s'] / pq['writer_cpu_s']:.1f}x less writer CPU")


if __name__ == "__main__":
    main()
