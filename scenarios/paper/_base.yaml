# The paper's experiment (section IV) on the bench with its unmodelled effects (docs/model.md §2.2).
# The controller's gains, lam, the eps bands and the references are the paper's; only the bench's
# unmodelled effects below may be calibrated, inside docs/model.md §2.2's plausible ranges.
name: paper-base
description: paper experiment, bench with unmodelled effects (common part of the four runs)
duration: 60.0
step: 2.0e-4            # macro step = controller sampling period Ts (s), paper section IV-A
master:
  order: gauss-seidel
reference:
  kind: paper           # y_ref of section IV: two sines and a constant, 60 s
load:
  kind: sine            # F_ref = 500 sin(0.34 pi t) N, tracked by the load PID FMU
  amplitude: 500.0
  frequency: 0.17
# Calibrated by the fidelity search (docs/reproduction.md, "The search"): `cosim calibrate
# scenarios/calibration/paper-fidelity.yaml`, CMA-ES over docs/model.md §2.2's ranges and §9's choices,
# 592 evaluations; of the 17 benches that met every band of §8 and §9, the one farthest inside them.
bench:
  flow_model: iso6358   # the bench's truth: ISO 6358 flows, while the controller knows the polynomial fit
  phi_scale: 1.094      # leakage flow 9 % above the nominal: worn spool lands
  psi_scale: 0.9639     # controlled flow 4 % below the nominal: conductance tolerance of the valves
  tau_valve: 5.722e-4   # servodistributor spool lag (s): a 280 Hz proportional valve, a fast one
  u_db: 0.3168          # spool overlap (V): 3 % of the stroke, hurts small commands
  T: 301.1              # chamber air at 28 °C (K): a warm laboratory, air warmed by the compressor
  # seal friction as LuGre (§9): a breakaway force about twice the sliding one, as elastomer seals have
  friction_model: lugre
  F_c: 94.36            # Coulomb (sliding) friction of seals and guides (N): 3.5 % of the 2.7 kN stall force
  F_s: 183.0            # static (breakaway) force (N): 1.94 F_c
  v_st: 1.169e-3        # Stribeck velocity (m/s): the breakaway force falls off within about 1 mm/s
  sigma0: 2.224e+5      # bristle stiffness (N/m): 0.8 mm of pre-sliding travel at the breakaway force
  sigma1: 4.148         # bristle damping (N s/m): 0.24 % of critical, the bristles barely damped
controller:
  k1: 3000.0
  k2: 1500.0
  lam: 15.0
  u_max: 10.0
sensing:
  mode: differentiator  # v and a estimated from y by a Levant differentiator, as on the paper's bench
  order: 3              # model.md §9's third-order one: y', y'' and y''' with L bounding |y''''|
  L: 338.1              # m/s^4
  y_noise: 4.595e-6     # position sensor noise (m, std): a linear encoder's interpolation error
  y_quant: 1.187e-6     # position quantisation step (m): a 1 um encoder
  p_noise: 52.92        # pressure sensor noise (Pa, std): 0.01 % of a 0-10 bar transducer's span
seed: 1
