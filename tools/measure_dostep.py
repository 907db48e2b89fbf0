"""Measure the cost of one fmi2DoStep of each FMU (microseconds), 0.2 ms communication step.

The bench runs with the paper's unmodelled effects (iso6358, phi_scale = 1.15, psi_scale = 0.95,
F_c = 50 N, tau_valve = 1.5e-3 s, u_db = 0.3 V: h_lim = min(5e-5, 7.5e-4, 6.8e-5) = 5e-5 s, so 4 RK4
substeps per step); the PID at its defaults. The FMU's C function is called through ctypes (FMPy's raw
``fmi2DoStep``), so the figure includes about 1 us of ctypes call overhead, measured separately
with ``fmi2GetTypesPlatform``-like trivial calls and printed beside it.

Usage: python tools/measure_dostep.py [--steps N] [--out build/fmus] [--prebuilt]

``--prebuilt`` times the FMUs already in ``--out`` as they are (no build), e.g. an older build kept
for a before/after comparison.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from cosim.fmus import build_all

H = 2e-4
PAPER = {"flow_model": 1, "phi_scale": 1.15, "psi_scale": 0.95, "F_c": 50.0, "tau_valve": 1.5e-3, "u_db": 0.3}


def measure(
    fmu_path: str, params: dict[str, float], inputs: dict[str, float], steps: int
) -> tuple[float, float]:
    folder = extract(fmu_path, tempfile.mkdtemp())
    try:
        md = read_model_description(folder)
        vr = {v.name: v.valueReference for v in md.modelVariables}
        types = {v.name: v.type for v in md.modelVariables}
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier)
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        for name, value in params.items():
            if types[name] == "Integer":
                fmu.setInteger([vr[name]], [int(value)])
            else:
                fmu.setReal([vr[name]], [value])
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        fmu.setReal([vr[n] for n in inputs], list(inputs.values()))
        raw_step = fmu.fmi2DoStep
        component = fmu.component
        best = float("inf")
        for repeat in range(3):
            start = time.perf_counter()
            for k in range(steps):
                raw_step(component, (repeat * steps + k) * H, H, 1)
            best = min(best, (time.perf_counter() - start) / steps)
        status = fmu.fmi2GetRealStatus
        ctypes_cost = float("inf")
        from ctypes import byref, c_double

        value = c_double()
        for _ in range(3):
            start = time.perf_counter()
            for _ in range(steps):
                status(component, 2, byref(value))  # fmi2LastSuccessfulTime: a trivial call
            ctypes_cost = min(ctypes_cost, (time.perf_counter() - start) / steps)
        fmu.terminate()
        fmu.freeInstance()
        return best * 1e6, ctypes_cost * 1e6
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--out", default="build/fmus")
    parser.add_argument("--prebuilt", action="store_true", help="time the FMUs in --out without building")
    args = parser.parse_args()
    if args.prebuilt:
        fmus = {name: Path(args.out) / f"{name}.fmu" for name in ("ElectropneumaticBench", "LoadForcePID")}
    else:
        fmus = build_all(args.out)
    for name, params, inputs in (
        ("ElectropneumaticBench", PAPER, {"u": 2.0, "u_load": -1.0}),
        ("LoadForcePID", {}, {"F_ref": 100.0, "F_meas": 20.0}),
    ):
        us, overhead = measure(str(fmus[name]), params, inputs, args.steps)
        print(f"{name}: {us:.2f} us per fmi2DoStep of {H * 1e3:g} ms "
              f"(ctypes call overhead ~{overhead:.2f} us)")


if __name__ == "__main__":
    main()
