"""Run the bench and the PID (connected) in ecospy; print the last values as JSON.

Run in a subprocess by the tests: a broken FMU crashes ecospy's process.
Usage: run_ecospy.py BENCH.fmu PID.fmu
"""

import json
import sys

from ecospy import EcosSimulation, EcosSimulationStructure

bench_path, pid_path = sys.argv[1:3]
outputs = ["y", "v", "a", "p_P", "p_N", "p_P_load", "p_N_load", "F_ext"]
with EcosSimulationStructure() as ss:
    ss.add_model("bench", bench_path)
    ss.add_model("pid", pid_path)
    ss.make_real_connection("bench::F_ext", "pid::F_meas")
    ss.make_real_connection("pid::u_load", "bench::u_load")
    ss.add_parameter_set("initial", {"bench::u": 1.0, "pid::F_ref": 200.0})
    with EcosSimulation(structure=ss, step_size=2e-4) as sim:
        sim.init(parameter_set="initial")
        sim.step_until(0.2)
        result = {
            "bench": {n: sim.get_real(f"bench::{n}") for n in outputs},
            "u_load": sim.get_real("pid::u_load"),
            "time": sim.get_time(),
        }
        sim.terminate()
print(json.dumps(result))
