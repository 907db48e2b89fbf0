"""Benchmark of ``cosim run`` end to end, figures included, against the simulation's own wall time.

    python benchmarks/bench_run_figures.py [--reps 3] [--long 600]

Measured in one invocation, on the paper's switching scenario recording every macro step, the
median of ``--reps`` repetitions (the machine is shared and noisy):

* ``cosim run`` as a user types it, in a child process: its end-to-end wall time (interpreter
  start to exit: imports, FMUs loaded, the run, the trace, the figures) and its peak resident
  memory (the child's own, from ``wait4``), for a 60 s run and a ``--long`` one;
* the simulation's own wall time, the baseline: ``wall_s`` of that run's ``metrics.json`` (the
  loop and its trace written to disk);
* the same ``cosim run`` with ``output.plots: false``: the figures' share of the end-to-end time
  is the difference (matplotlib's import and the first figure's set-up are made by the drawing
  process while the command starts, see cosim.reports.drawing, so it is less than drawing them),
  and its simulation time, untouched by the import, a second baseline;
* the CPU time of each child (user and system, all its threads and its drawing child): on a
  shared machine wall times follow the load, CPU times much less;
* the figures drawn again, in this process, from the reduced data of a 60 s run, in each of the
  three formats (matplotlib already imported): the drawing alone.

The target is end-to-end / simulation <= 2 for the 60 s run, and the long run's peak memory
within 1.3x of the 60 s run's (the figures are drawn from envelopes reduced as the run streams;
``cosim run`` keeps no trace in memory).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

SCENARIO = ROOT / "scenarios" / "paper" / "switching.yaml"


def cosim_run(scenario: Path, duration: float, out: Path) -> dict:
    """``python -m cosim run`` in a child process: wall time, the child's peak RSS, its metrics."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))}
    start = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "cosim", "run", str(scenario), "--duration", f"{duration:g}",
                             "--out", str(out)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - start
    proc.returncode = os.waitstatus_to_exitcode(status)
    err = proc.stderr.read().decode() if proc.stderr else ""
    if proc.returncode != 0:
        raise SystemExit(f"cosim run failed ({proc.returncode}): {err}")
    metrics = json.loads((out / "metrics.json").read_text())
    figures = sorted(p.name for p in out.iterdir() if p.suffix == ".png")
    return {"end_to_end": wall, "sim": metrics["wall_s"], "cpu": usage.ru_utime + usage.ru_stime,
            "peak_mb": usage.ru_maxrss / 1024.0, "figures": figures}


def drawing_times(reps: int, tmp: Path) -> dict[str, float]:
    """The figures of a 60 s run drawn again from its reduced data, per format (median of ``reps``)."""
    from cosim import scenario as sc
    from cosim.execution.run import run_scenario
    from cosim.reports.plots import FORMATS, paper_figures
    from cosim.reports.run_figures import RUN_FIGURES

    result = run_scenario(sc.load(SCENARIO), tmp / "in-process", keep_trace=False, figures=RUN_FIGURES)
    times = {}
    for fmt in FORMATS:
        runs = []
        for _ in range(reps):
            start = time.perf_counter()
            paper_figures(result.figures, tmp / "in-process", fmt)
            runs.append(time.perf_counter() - start)
        times[fmt] = statistics.median(runs)
    return times


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--reps", type=int, default=3, help="repetitions of each measurement (the median is shown)")
    p.add_argument("--long", type=float, default=600.0, help="the long run's duration (s) for the memory check")
    args = p.parse_args()

    from cosim.fmus import build_all

    build_all()  # built once here, not inside the first run's clock
    with tempfile.TemporaryDirectory() as folder:
        tmp = Path(folder)
        no_plots = tmp / "no-plots.yaml"
        no_plots.write_text(f"name: paper-switching-no-plots\nextends: {SCENARIO}\noutput:\n  plots: false\n")
        rows: dict[str, list[dict]] = {"60 s": [], "60 s, no figures": [], f"{args.long:g} s": []}
        for i in range(args.reps):
            rows["60 s"].append(cosim_run(SCENARIO, 60.0, tmp / f"run60-{i}"))
            rows["60 s, no figures"].append(cosim_run(no_plots, 60.0, tmp / f"np60-{i}"))
        rows[f"{args.long:g} s"].append(cosim_run(SCENARIO, args.long, tmp / "long"))  # once: it is long
        drawing = drawing_times(args.reps, tmp)

    med = {name: {key: statistics.median(r[key] for r in runs) for key in ("end_to_end", "sim", "cpu", "peak_mb")}
           for name, runs in rows.items()}
    print(f"cosim run, paper switching scenario, every step recorded; median of {args.reps} "
          f"({os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} at the end)")
    print(f"  {'run':<20}{'end to end (s)':>16}{'simulation (s)':>16}{'ratio':>8}{'CPU (s)':>10}"
          f"{'peak RSS (MB)':>15}")
    for name, m in med.items():
        print(f"  {name:<20}{m['end_to_end']:>16.2f}{m['sim']:>16.2f}{m['end_to_end'] / m['sim']:>8.2f}"
              f"{m['cpu']:>10.2f}{m['peak_mb']:>15.0f}")
    full, bare = med["60 s"], med["60 s, no figures"]
    share = full["end_to_end"] - bare["end_to_end"]
    print(f"  figures in the 60 s cosim run (end to end with minus without): {share:.2f} s"
          f" for {len(rows['60 s'][0]['figures'])} files")
    print("  the same figures drawn again in process from the reduced data: "
          + ", ".join(f"{fmt} {t:.2f} s" for fmt, t in drawing.items()))
    ratio = full["end_to_end"] / full["sim"]
    memory = med[f"{args.long:g} s"]["peak_mb"] / full["peak_mb"]
    print(f"  end to end / simulation, 60 s: {ratio:.2f} (target <= 2); against the simulation of the run "
          f"without figures (no drawing process waits beside it there): "
          f"{full['end_to_end'] / bare['sim']:.2f}")
    print(f"  peak RSS {args.long:g} s / 60 s: {memory:.2f} (target <= 1.3)")


if __name__ == "__main__":
    main()
