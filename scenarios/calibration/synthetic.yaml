# Trace-mode calibration of the synthetic bench recording next to this file (docs/calibration.md).
# synthetic.csv was made by `python tools/make_calibration_trace.py`: 6 s of the paper's switching
# law closed loop at 1 ms on a bench with F_c = 80 N, tau_valve = 2 ms, u_db = 0.2 V and
# phi_scale = 1.05, recorded with 5 um of noise on y and 1 kPa on each pressure.
name: synthetic
description: recover F_c, tau_valve, u_db and phi_scale from a noisy closed-loop recording
trace: synthetic.csv
fit: [y, p_P, p_N, p_P_load, p_N_load]
bench:                  # the values known on this bench: the first reproduction's paper bench (docs/calibration.md)
  flow_model: iso6358
  psi_scale: 0.95
parameters:             # bounds: docs/model.md §2.2's plausible ranges
  bench.F_c: [0.0, 150.0]
  bench.tau_valve: [1.0e-4, 5.0e-3]
  bench.u_db: [0.0, 0.5]
  bench.phi_scale: [0.85, 1.15]
start_samples: 200      # the first 0.2 s, at rest: the start state is their mean
optimizer: {method: least_squares, evaluations: 400}
