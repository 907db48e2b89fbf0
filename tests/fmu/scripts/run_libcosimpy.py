"""Run the bench and the PID (connected) in libcosimpy; print the last values as JSON.

Run in a subprocess by the tests: a broken FMU crashes libcosimpy's process.
Usage: run_libcosimpy.py BENCH.fmu PID.fmu
"""

import json
import sys

from fmpy import read_model_description
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimObserver import CosimObserver
from libcosimpy.CosimSlave import CosimLocalSlave

bench_path, pid_path = sys.argv[1:3]
vr_b = {v.name: v.valueReference for v in read_model_description(bench_path).modelVariables}
vr_p = {v.name: v.valueReference for v in read_model_description(pid_path).modelVariables}
log_output_level(CosimLogLevel.WARNING)
execution = CosimExecution.from_step_size(step_size=int(2e5))  # 0.2 ms in ns
bench = execution.add_local_slave(CosimLocalSlave(fmu_path=bench_path, instance_name="bench"))
pid = execution.add_local_slave(CosimLocalSlave(fmu_path=pid_path, instance_name="pid"))
execution.real_initial_value(bench, vr_b["u"], 1.0)
execution.real_initial_value(pid, vr_p["F_ref"], 200.0)
execution.connect_real_variables(bench, vr_b["F_ext"], pid, vr_p["F_meas"])
execution.connect_real_variables(pid, vr_p["u_load"], bench, vr_b["u_load"])
observer = CosimObserver.create_last_value()
execution.add_observer(observer)
execution.simulate_until(int(0.2e9))
outputs = ["y", "v", "a", "p_P", "p_N", "p_P_load", "p_N_load", "F_ext"]
values = observer.last_real_values(bench, [vr_b[n] for n in outputs])
pid_out = observer.last_real_values(pid, [vr_p["u_load"]])
print(json.dumps({"bench": dict(zip(outputs, values, strict=True)), "u_load": pid_out[0]}))
