"""Benchmark of the paper's switching scenario: the project's master against a plain FMPy loop.

    python benchmarks/bench_paper.py [--reps 3] [--long]

Measured in one invocation, each run in its own child process (so its peak memory is its own),
the median of ``--reps`` repetitions (the machine is shared and noisy):

* ``cosim``: :func:`cosim.run.run_scenario` on the paper switching scenario, two FMUs and the
  controller, recording every macro step and streaming the trace CSV to disk (the fast path:
  direct FMU calls from the native stepping kernel);
* ``fmpy``: the same system stepped by a plain loop of FMPy's ``FMU2Slave.setReal`` /
  ``doStep`` / ``getReal`` from Python with the same controller, recording every step in memory
  (no CSV, which favours it); its energy must equal ours bit for bit (same system, same order).

It prints wall time, real-time factor and microseconds per macro step for 6 s and 60 s (and 600 s
with ``--long``, ours only), the split per macro step into controller, each FMU and recording
(each timed alone on the inputs the full run recorded), and the peak resident memory. Memory: the
trace streams to disk (``keep_trace=False``), so a longer run needs no more memory.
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


def _scenario(duration: float, trace: bool):
    from cosim import scenario as sc

    data = sc.load(SCENARIO).resolved()
    data.update(duration=duration, output={"every": 1, "plots": False, "trace": trace})
    return sc.from_data(data)


def _peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def child_cosim(duration: float) -> dict:
    from cosim.run import run_scenario

    s = _scenario(duration, trace=True)
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        result = run_scenario(s, out, keep_trace=False)
        wall = time.perf_counter() - t0
        size = (Path(out) / "trace.csv").stat().st_size
    return {"wall": wall, "steps": s.n_steps, "peak_mb": _peak_mb(), "energy": result.metrics["energy"],
            "trace_mb": size / 1e6, "status": result.status}


def child_fmpy(duration: float) -> dict:
    """The plain FMPy loop: set inputs, step, get outputs, for both FMUs, from Python."""
    import numpy as np
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    from controller.base import Measurement, Reference
    from cosim.recorder import CHUNK, MetricSums
    from cosim.run import load_reference, make_controller, position_reference
    from fmu_plant.build import build_all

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
    for key, value in s.bench.items():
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
    t0 = time.perf_counter()
    for k in range(s.n_steps):
        t = k * h
        c = controller.step(t, Measurement(y, v, a, p_P, p_N), Reference._make(ref[k]))
        pid.setReal(pid_in, [F_ref[k], F_ext])
        pid.doStep(t, h)
        (u_load,) = pid.getReal(pid_out)
        bench.setReal(in_vr, [c.u, u_load])
        bench.doStep(t, h)
        rows.append((t, y, c.u, c.alpha, F_ext, u_load))
        y, v, a, p_P, p_N, F_ext = bench.getReal(out_vr)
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
    return {"wall": wall, "steps": s.n_steps, "peak_mb": _peak_mb(), "energy": energy, "status": "ok"}


def child_split(duration: float) -> dict:
    """Each part alone, on the inputs a full run recorded: controller, bench FMU, PID FMU, recorder."""
    import numpy as np

    from controller.base import Measurement, Reference
    from cosim.recorder import CHUNK, Recorder
    from cosim.run import build_master, default_slaves, make_controller, position_reference, run_scenario

    s = _scenario(duration, trace=False)
    tr = run_scenario(s, None).trace
    n = s.n_steps
    out = {}
    c = make_controller(s)
    c.reset()
    ref = position_reference(s).T.tolist()
    meas = list(zip(*(tr[k].tolist() for k in Measurement._fields)))
    t0 = time.perf_counter()
    for k in range(n):
        c.step(k * s.step, Measurement._make(meas[k]), Reference._make(ref[k]))
    out["controller"] = (time.perf_counter() - t0) / n * 1e6
    bench, pid = default_slaves(s)
    bench.setup(0.0, dict(s.bench))
    pid.setup(0.0, {})
    for slave, inputs, name in ((pid, ("F_ref", "F_ext"), "load_pid FMU"), (bench, ("u", "u_load"), "bench FMU")):
        values = list(zip(*(tr[k].tolist() for k in inputs)))
        t0 = time.perf_counter()
        for k in range(n):
            slave.set_inputs(values[k])
            slave.do_step(k * s.step, s.step)
            slave.get_outputs()
        out[name] = (time.perf_counter() - t0) / n * 1e6
        slave.terminate()
    bench, pid = default_slaves(s)
    master, y_ref, columns = build_master(s, bench, pid, c)
    n_bus = len(master.signals)
    rows = np.random.default_rng(0).standard_normal((CHUNK, n_bus + 4))
    with tempfile.TemporaryDirectory() as tmp:
        rec = Recorder(step=s.step, columns=columns, reference=y_ref, csv_path=Path(tmp) / "t.csv", keep=False)
        t0 = time.perf_counter()
        for _ in range(n // CHUNK):
            rec.observe_rows(rows, n_bus)
        rec.close()
        out["recording (with CSV)"] = (time.perf_counter() - t0) / n * 1e6
    return out


def _child(kind: str, duration: float) -> dict:
    proc = subprocess.run([sys.executable, __file__, "--child", kind, str(duration)], capture_output=True,
                          text=True, check=False)
    if proc.returncode != 0:
        raise SystemExit(f"bench_paper: the {kind} run of {duration} s failed:\n{proc.stderr}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--reps", type=int, default=3, help="repetitions; the median is printed")
    p.add_argument("--long", action="store_true", help="also 600 s (ours only; about a minute a repetition)")
    p.add_argument("--child", nargs=2, metavar=("KIND", "DURATION"), help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.child:
        kind, duration = args.child[0], float(args.child[1])
        print(json.dumps({"cosim": child_cosim, "fmpy": child_fmpy, "split": child_split}[kind](duration)))
        return
    from fmu_plant.build import build_all

    build_all()
    print(f"paper switching scenario, median of {args.reps} (each run in its own process)\n")
    print(f"{'path':<8} {'simulated':>9} {'wall (s)':>9} {'x real time':>12} {'us/step':>8} {'peak MB':>8}")
    results = {}
    for duration in (6.0, 60.0, *((600.0,) if args.long else ())):
        for kind in ("cosim", "fmpy") if duration < 600 else ("cosim",):
            runs = [_child(kind, duration) for _ in range(args.reps if duration < 600 else 1)]
            wall = statistics.median(r["wall"] for r in runs)
            peak = statistics.median(r["peak_mb"] for r in runs)
            results[(kind, duration)] = (wall, runs[0])
            print(f"{kind:<8} {duration:>8.0f}s {wall:>9.3f} {duration / wall:>12.1f} "
                  f"{wall / runs[0]['steps'] * 1e6:>8.2f} {peak:>8.0f}")
    ratio = results[("fmpy", 60.0)][0] / results[("cosim", 60.0)][0]
    same = results[("fmpy", 60.0)][1]["energy"] == results[("cosim", 60.0)][1]["energy"]
    print(f"\ncosim vs plain FMPy loop at 60 s: {ratio:.2f}x faster; energies equal bit for bit: {same}")
    print(f"trace CSV of the 60 s run: {results[('cosim', 60.0)][1]['trace_mb']:.0f} MB, streamed to disk")
    split = _child("split", 60.0)
    print("\nper macro step, each part timed alone on the recorded inputs (60 s):")
    for name, us in split.items():
        print(f"  {name:<22} {us:6.2f} us")
    total = results[("cosim", 60.0)][0] / 300_000 * 1e6
    print(f"  {'sum of the parts':<22} {sum(split.values()):6.2f} us (the full run: {total:.2f} us)")


if __name__ == "__main__":
    main()
