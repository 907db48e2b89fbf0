"""Benchmark of the paper's switching scenario: the project's master against a plain FMPy loop.

    python benchmarks/bench_paper.py [--reps 3] [--no-long]

Measured in one invocation, each run in its own child process (so its peak memory is its own),
the median of ``--reps`` repetitions (the machine is shared and noisy):

* ``cosim``: :func:`cosim.execution.run.run_scenario` on the paper switching scenario, two FMUs and the
  controller, recording every macro step and streaming the trace CSV to disk: the default path,
  where the C stepping kernel calls the FMUs and the controller's compiled twin
  (``controller/c/sliding_mode.c``) and runs 10 000 steps per call;
* ``cosim-py``: the same with ``master.compiled_controller: false``: the kernel calls the FMUs,
  Python calls the controller's ``step`` at every sample;
* ``fmpy``: the same system stepped by a plain loop of FMPy's ``FMU2Slave.setReal`` /
  ``doStep`` / ``getReal`` from Python with the same (Python) controller, recording every step in
  memory (no CSV) with its clock started after the FMUs are loaded, both of which favour it.
  This is the unoptimised path: the three energies must be equal bit for bit.

It prints wall time, real-time factor, microseconds per macro step and peak resident memory for
6 s and 60 s (and 600 s, ``cosim`` only, unless ``--no-long``); then, from a 60 s ``cosim`` run
with ``timing=True``, the split per macro step into the compiled controller, each FMU (timed by
the C kernel around each call), the recorder and the master's own glue, and the trace writer's
CPU on its own thread; the Python controller's ``step`` timed alone on the same inputs; and the
same split of the plain FMPy loop, from a 60 s run of it with each call wrapped in a timer.
Memory: the trace streams to disk (``keep_trace=False``), so a longer run needs no more memory.
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

SCENARIO = ROOT / "scenarios" / "paper" / "switching.yaml"


def _scenario(duration: float, trace: bool, compiled: bool = True):
    from cosim import scenario as sc

    data = sc.load(SCENARIO).resolved()
    data.update(duration=duration, output={"every": 1, "plots": False, "trace": trace})
    data["master"] = {**data.get("master", {}), "compiled_controller": compiled}
    return sc.from_data(data)


def _peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def child_cosim(duration: float, compiled: bool = True, timing: bool = False) -> dict:
    from cosim.execution.run import run_scenario

    s = _scenario(duration, trace=True, compiled=compiled)
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        result = run_scenario(s, out, keep_trace=False, timing=timing)
        wall = time.perf_counter() - t0
        size = (Path(out) / "trace.csv").stat().st_size
    return {"wall": wall, "steps": s.n_steps, "peak_mb": _peak_mb(), "energy": result.metrics["energy"],
            "trace_mb": size / 1e6, "status": result.status, "loop_wall": result.metrics["wall_s"],
            "timings": result.metrics.get("timings_s")}


def child_cosim_py(duration: float) -> dict:
    return child_cosim(duration, compiled=False)


def _timed(fn, parts: dict, key: str):
    """``fn`` with the time spent in it summed into ``parts[key]``."""
    clock = time.perf_counter

    def timed(*args):
        start = clock()
        result = fn(*args)
        parts[key] += clock() - start
        return result

    return timed


def child_fmpy_split(duration: float) -> dict:
    return child_fmpy(duration, timing=True)


def child_fmpy(duration: float, timing: bool = False) -> dict:
    """The plain FMPy loop: set inputs, step, get outputs, for both FMUs, from Python.

    With ``timing``, each call is wrapped to sum its time per part (controller, each FMU,
    recording); the wrappers add their own cost, so that run is not the one whose wall time counts."""
    import numpy as np
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    from controller.base import Measurement, Reference
    from cosim.execution.recorder import CHUNK, MetricSums
    from cosim.execution.run import load_reference, make_controller, position_reference
    from cosim.fmus import build_all
    from cosim.scenario import bench_parameters

    s = _scenario(duration, trace=False)
    paths = build_all()
    fmus = {}
    for name, path in paths.items():
        md = read_model_description(str(path))
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)),
                        modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        vr = {v.name: v.valueReference for v in md.modelVariables}
        fmus[name] = (fmu, vr, {v.name: v.type for v in md.modelVariables})
    bench, bvr, btypes = fmus["ElectropneumaticBench"]
    pid, pvr, _ = fmus["LoadForcePID"]
    for fmu in (bench, pid):
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
    for key, value in bench_parameters(s.bench).items():
        if btypes[key] == "Integer":
            bench.setInteger([bvr[key]], [int(value)])
        else:
            bench.setReal([bvr[key]], [float(value)])
    for fmu in (bench, pid):
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
    controller = make_controller(s)
    controller.reset()
    ref = position_reference(s).T.tolist()
    F_ref = load_reference(s).tolist()
    out_vr = [bvr[n] for n in ("y", "v", "a", "p_P", "p_N", "F_ext")]
    in_vr, pid_in, pid_out = [bvr["u"], bvr["u_load"]], [pvr["F_ref"], pvr["F_meas"]], [pvr["u_load"]]
    h = s.step
    y, v, a, p_P, p_N, F_ext = bench.getReal(out_vr)
    rows = []
    calls = {"controller": [controller.step], "load_pid FMU": [pid.setReal, pid.doStep, pid.getReal],
             "bench FMU": [bench.setReal, bench.doStep, bench.getReal], "recording": [rows.append]}
    parts = dict.fromkeys(calls, 0.0)
    if timing:
        calls = {key: [_timed(fn, parts, key) for fn in fns] for key, fns in calls.items()}
    ((control,), (pid_set, pid_step, pid_get), (bench_set, bench_step, bench_get), (record,)) = calls.values()
    t0 = time.perf_counter()
    for k in range(s.n_steps):
        t = k * h
        c = control(t, Measurement(y, v, a, p_P, p_N), Reference._make(ref[k]))
        pid_set(pid_in, [F_ref[k], F_ext])
        pid_step(t, h)
        (u_load,) = pid_get(pid_out)
        bench_set(in_vr, [c.u, u_load])
        bench_step(t, h)
        record((t, y, c.u, c.alpha, F_ext, u_load))
        y, v, a, p_P, p_N, F_ext = bench_get(out_vr)
    table = np.array(rows)
    sums = MetricSums()  # summed chunk by chunk as the recorder does, so equal runs give equal bits
    for k0 in range(0, len(rows), CHUNK):
        block = table[k0:k0 + CHUNK]
        sums.add(np.ascontiguousarray(block[:, 2]), np.zeros(len(block)), np.ascontiguousarray(block[:, 3]))
    energy = sums.metrics(h)["energy"]
    wall = time.perf_counter() - t0
    for fmu in (bench, pid):
        fmu.terminate()
        fmu.freeInstance()
    return {"wall": wall, "steps": s.n_steps, "peak_mb": _peak_mb(), "energy": energy, "status": "ok",
            "parts": {key: seconds / s.n_steps * 1e6 for key, seconds in parts.items()} if timing else None}


def child_split(duration: float) -> dict:
    """The parts of a full run, timed inside it, and the Python controller's step timed alone."""
    from controller.base import Measurement, Reference
    from cosim.execution.run import make_controller, position_reference, run_scenario

    full = child_cosim(duration, timing=True)
    n = full["steps"]
    parts = {name: seconds / n * 1e6 for name, seconds in full["timings"].items()}
    s = _scenario(duration, trace=False)
    tr = run_scenario(s, None).trace
    c = make_controller(s)
    c.reset()
    ref = position_reference(s).T.tolist()
    meas = list(zip(*(tr[k].tolist() for k in Measurement._fields)))
    t0 = time.perf_counter()
    for k in range(n):
        c.step(k * s.step, Measurement._make(meas[k]), Reference._make(ref[k]))
    python_step = (time.perf_counter() - t0) / n * 1e6
    # metrics' wall_s ends when the trace is written: the master loop is that less the wait for the writer
    loop = full["loop_wall"] - full["timings"]["waiting for the trace writer"]
    return {"parts": parts, "loop_us": loop / n * 1e6, "wall_us": full["wall"] / n * 1e6,
            "python_step_us": python_step}


def _child(kind: str, duration: float) -> dict:
    proc = subprocess.run([sys.executable, __file__, "--child", kind, str(duration)], capture_output=True,
                          text=True, check=False)
    if proc.returncode != 0:
        raise SystemExit(f"bench_paper: the {kind} run of {duration} s failed:\n{proc.stderr}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


KERNEL_PARTS = ("controller", "load_pid", "bench")
LABELS = {"controller": "controller (compiled)", "load_pid": "load_pid FMU", "bench": "bench FMU"}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--reps", type=int, default=3, help="repetitions; the median is printed (default 3)")
    p.add_argument("--no-long", action="store_true", help="skip the 600 s runs")
    p.add_argument("--child", nargs=2, metavar=("KIND", "DURATION"), help=argparse.SUPPRESS)
    args = p.parse_args()
    children = {"cosim": child_cosim, "cosim-py": child_cosim_py, "fmpy": child_fmpy, "split": child_split,
                "fmpy-split": child_fmpy_split}
    if args.child:
        kind, duration = args.child[0], float(args.child[1])
        print(json.dumps(children[kind](duration)))
        return
    from cosim.fmus import build_all

    build_all()
    print(f"paper switching scenario, median of {args.reps} (each run in its own process)\n")
    print(f"{'path':<9} {'simulated':>9} {'wall (s)':>9} {'x real time':>12} {'us/step':>8} {'peak MB':>8}")
    results = {}
    for duration in (6.0, 60.0, *(() if args.no_long else (600.0,))):
        for kind in ("cosim", "cosim-py", "fmpy") if duration < 600 else ("cosim",):
            runs = [_child(kind, duration) for _ in range(args.reps)]
            wall = statistics.median(r["wall"] for r in runs)
            peak = statistics.median(r["peak_mb"] for r in runs)
            results[(kind, duration)] = (wall, runs[0])
            print(f"{kind:<9} {duration:>8.0f}s {wall:>9.3f} {duration / wall:>12.1f} "
                  f"{wall / runs[0]['steps'] * 1e6:>8.2f} {peak:>8.0f}")
    ours, plain = results[("cosim", 60.0)], results[("fmpy", 60.0)]
    energies = {kind: results[(kind, 60.0)][1]["energy"] for kind in ("cosim", "cosim-py", "fmpy")}
    print(f"\ncosim vs plain FMPy loop at 60 s: {plain[0] / ours[0]:.2f}x faster "
          f"(cosim-py: {plain[0] / results[('cosim-py', 60.0)][0]:.2f}x)")
    print(f"energies of the three paths equal bit for bit: {len(set(energies.values())) == 1} ({energies['cosim']!r})")
    print(f"trace CSV of the 60 s run: {ours[1]['trace_mb']:.0f} MB, streamed to disk")
    for (d0, d1) in ((6.0, 60.0), (60.0, 600.0)):
        if ("cosim", d1) in results:  # linear cost: wall = fixed + per step * steps
            w0, w1 = results[("cosim", d0)][0], results[("cosim", d1)][0]
            n0, n1 = results[("cosim", d0)][1]["steps"], results[("cosim", d1)][1]["steps"]
            per_step = (w1 - w0) / (n1 - n0)
            print(f"cosim from {d0:.0f} s to {d1:.0f} s: {per_step * 1e6:.2f} us per added step, "
                  f"fixed cost {w0 - per_step * n0:.2f} s")
    split = _child("split", 60.0)
    parts = split["parts"]
    kernel = sum(parts[k] for k in KERNEL_PARTS)
    print("\nper macro step, timed inside a 60 s cosim run (timing on: about 0.3 us of clock reads a step):")
    for name in KERNEL_PARTS:
        print(f"  {LABELS[name]:<38} {parts[name]:6.2f} us")
    print(f"  {'recorder (metrics, queueing the CSV)':<38} {parts['recorder']:6.2f} us")
    glue = split["loop_us"] - kernel - parts["recorder"]
    print(f"  {'master glue (rest of the loop)':<38} {glue:6.2f} us")
    print(f"  {'= the master loop':<38} {split['loop_us']:6.2f} us")
    print(f"  {'waiting for the trace writer':<38} {parts['waiting for the trace writer']:6.2f} us")
    print(f"  {'whole run_scenario':<38} {split['wall_us']:6.2f} us")
    print(f"  {'trace writer (2nd thread, CPU)':<38} {parts['trace writer (its own thread, CPU)']:6.2f} us")
    print(f"  {'Python controller step, alone':<38} {split['python_step_us']:6.2f} us (what compiling it saves)")
    plain_split = _child("fmpy-split", 60.0)
    print("\nper macro step in the plain FMPy loop, each call timed inside a 60 s run (by Python wrappers):")
    for name, us in plain_split["parts"].items():
        print(f"  {name:<38} {us:6.2f} us")
    rest = plain_split["wall"] / plain_split["steps"] * 1e6 - sum(plain_split["parts"].values())
    print(f"  {'loop, tuples and the wrappers':<38} {rest:6.2f} us")


if __name__ == "__main__":
    main()
