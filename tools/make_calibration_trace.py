"""Make the synthetic measured trace of ``scenarios/calibration/``: ``python tools/make_calibration_trace.py``.

A stand-in for a recording on a real bench (docs/calibration.md): the logger starts with the bench
at rest and both valves at 0 V for :data:`REST` seconds, then the paper's switching law runs
closed loop on a bench with known values of ``F_c``, ``tau_valve``, ``u_db`` and ``phi_scale``
(:data:`TRUE_BENCH`), its controller sampling at the trace's step, from the state the rest left.
The trace keeps what a data logger on that bench records at each sample: the commands ``u`` and
``u_load`` as applied over the sample, and the position and the four pressures as sensed, with
sensor noise (:data:`NOISE`, seeded). ``cosim calibrate scenarios/calibration/synthetic.yaml`` then has to
find :data:`TRUE_BENCH` again.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from cosim import scenario as sc  # noqa: E402

#: The bench values the calibration must recover (inside docs/model.md §2.2's ranges).
TRUE_BENCH = {"F_c": 80.0, "tau_valve": 2.0e-3, "u_db": 0.2, "phi_scale": 1.05}
#: The recorded bench's other values, and the controller's sensing: those of the first reproduction's
#: paper scenarios (docs/reproduction.md), under which the shipped trace was recorded; fixed here, so
#: that the paper scenarios' later calibration does not change the recording.
RECORDED_BENCH = {"flow_model": "iso6358", "phi_scale": 1.15, "psi_scale": 0.95, "F_c": 50.0,
                  "tau_valve": 1.5e-3, "u_db": 0.3}
RECORDED_SENSING = {"mode": "differentiator", "order": 2, "filter": 0, "L": 1000.0,
                    "y_noise": 0.0, "y_quant": 0.0, "p_noise": 0.0}
#: Sensor noise, standard deviations in SI units: a 5 um position sensor, 1 kPa pressure sensors.
NOISE = {"y": 5e-6, "p_P": 1e3, "p_N": 1e3, "p_P_load": 1e3, "p_N_load": 1e3}
COLUMNS = ("time", "u", "u_load", "y", "p_P", "p_N", "p_P_load", "p_N_load")
STEP = 1e-3  # s: the logger's (and the controller's) sampling period
DURATION = 6.0  # s of closed loop
REST = 0.2  # s at rest before it: the calibration takes its start state from these samples
SEED = 2026


def make_trace(out: Path, duration: float = DURATION, step: float = STEP, seed: int = SEED,
               bench: dict[str, float] | None = None) -> Path:
    """Run the rest and the closed loop; write the noisy measured trace to ``out`` (CSV); return ``out``."""
    from cosim.execution.run import run_scenario
    from cosim.execution.slaves import DirectFMUSlave
    from cosim.fmus import build_all

    data = sc.load(ROOT / "scenarios" / "paper" / "switching.yaml").resolved()
    data |= {"name": "calibration-truth", "duration": duration, "step": step,
             "output": {"trace": False, "plots": False}}
    data["bench"] = {**RECORDED_BENCH, **(TRUE_BENCH if bench is None else bench)}
    data["sensing"] = {**data["sensing"], **RECORDED_SENSING}
    scenario = sc.from_data(data)
    rest = DirectFMUSlave(build_all()["ElectropneumaticBench"], "bench", inputs=("u", "u_load"),
                          outputs=("y", "v", "p_P", "p_N", "p_P_load", "p_N_load"))
    n_rest = round(REST / step)
    at_rest = np.empty((n_rest + 1, len(rest.outputs)))
    rest.setup(0.0, sc.bench_parameters(scenario.bench))
    try:
        at_rest[0] = rest.get_outputs()
        for k in range(n_rest):  # both valves at 0 V: only the leakage flows
            rest.set_inputs((0.0, 0.0))
            rest.do_step(k * step, step)
            at_rest[k + 1] = rest.get_outputs()
    finally:
        rest.terminate()
    end = dict(zip(rest.outputs, at_rest[-1], strict=True))
    data["bench"] |= {f"{name}_start": float(end[name]) for name in rest.outputs}
    with tempfile.TemporaryDirectory(prefix="cosim-trace-") as tmp:
        result = run_scenario(sc.from_data(data), Path(tmp), plots=False)
    if not result.ok:
        raise SystemExit(f"make_calibration_trace: the closed-loop run failed: {result.error}")
    rng = np.random.default_rng(seed)
    loop = {name: np.asarray(result.trace[name], dtype=float) for name in COLUMNS}
    sensed = {name: at_rest[:-1, rest.outputs.index(name)] for name in COLUMNS[3:]}
    trace = {name: np.concatenate([sensed.get(name, np.zeros(n_rest)), loop[name]]) for name in COLUMNS}
    trace["time"] = np.arange(trace["time"].size) * step
    for name, std in NOISE.items():
        trace[name] = trace[name] + rng.normal(0.0, std, trace[name].size)
    table = np.column_stack([trace[name] for name in COLUMNS])
    out.parent.mkdir(parents=True, exist_ok=True)
    np.savetxt(out, table, delimiter=",", header=",".join(COLUMNS), comments="", fmt="%.9g")
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=ROOT / "scenarios" / "calibration" / "synthetic.csv")
    p.add_argument("--duration", type=float, default=DURATION, help="seconds recorded")
    args = p.parse_args()
    print(make_trace(args.out, args.duration))


if __name__ == "__main__":
    main()
