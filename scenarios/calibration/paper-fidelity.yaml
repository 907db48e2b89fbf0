# The paper's bands (docs/model.md §8 and §9) as one search over the whole allowed space
# (docs/reproduction.md, "The search"): the bench's calibration ranges of docs/model.md §2.2, the
# sensing noise and quantisation, and §9's choices of sensing, timing and friction. The goals are cosim.reports.table's bands themselves (acceptance: true), over the four
# paper laws run for 60 s on the same bench. Rerun: cosim calibrate scenarios/calibration/paper-fidelity.yaml
name: paper-fidelity
description: every band of docs/model.md §8 and §9 at once, over §2.2's ranges and §9's choices
targets:
  - {name: switching, scenario: ../paper/switching.yaml}
  - {name: twisting, scenario: ../paper/twisting.yaml}
  - {name: linear, scenario: ../paper/linear.yaml}
  - {name: continuous, scenario: ../paper/continuous.yaml}
acceptance: true
parameters:
  bench.phi_scale: [0.85, 1.15]      # leakage flow scale (-)
  bench.psi_scale: [0.95, 1.05]      # controlled flow scale (-)
  bench.F_c: [0.0, 150.0]            # Coulomb friction (N)
  bench.tau_valve: [1.0e-4, 5.0e-3]  # spool lag (s)
  bench.u_db: [0.0, 0.5]             # spool dead band (V)
  bench.T: [283.0, 313.0]            # chamber temperature (K)
  sensing.y_noise: [0.0, 2.0e-5]     # position noise std (m)
  sensing.y_quant: [0.0, 1.0e-5]     # position quantisation step (m)
  sensing.p_noise: [0.0, 2.0e+3]     # pressure noise std (Pa)
  sensing.L: [1.0e+2, 1.0e+6]        # differentiator bound (m/s^3, m/s^4 at order 3): §9's range; §4's
                                     # differentiator (order 2, filter 0) is held to 1e3..1e5 point by point
  sensing.w_f: [300.0, 5000.0]       # linear filter corner (rad/s)
  # LuGre (friction_model: lugre, docs/model.md §9), its dependent ranges searched as factors (relative:
  # below), so that every point is a bench §9 allows; only F_c below 5 N is refused (a bad point)
  bench.sigma0: [1.0e+4, 1.0e+7]     # bristle stiffness (N/m)
  bench.sigma1: [0.0, 1.0]           # bristle damping, times the critical 2 sqrt(sigma0 M)
  bench.F_s: [1.0, 2.0]              # static (breakaway) force, times F_c
  bench.v_st: [1.0e-3, 5.0e-2]       # Stribeck velocity (m/s)
relative:
  bench.sigma1: 2 * (bench.sigma0 * bench.M) ** 0.5
  bench.F_s: bench.F_c
choices:
  sensing.mode: [differentiator, linear]
  sensing.order: [2, 3]
  sensing.filter: [0, 1, 2]
  controller.delay_samples: [0, 1]
  bench.friction_model: [tanh, lugre]
optimizer:
  method: cma
  evaluations: 600
  seed: 1
  log: [sensing.L, sensing.w_f, bench.sigma0, bench.v_st]
  diagonal_decoding: false           # plain CMA-ES, as the search that found scenarios/paper/_base.yaml ran:
                                     # the same path through the cache, so a rerun resumes it
  start:                             # the first reproduction's bench, where the search began
    bench.phi_scale: 1.15
    bench.psi_scale: 0.95
    bench.F_c: 50.0
    bench.tau_valve: 1.5e-3
    bench.u_db: 0.3
    bench.T: 293.0
    sensing.y_noise: 0.0
    sensing.y_quant: 0.0
    sensing.p_noise: 0.0
    sensing.L: 1000.0
    sensing.w_f: 1000.0
    bench.sigma0: 1.0e+6               # the bench's LuGre defaults (docs/model.md §2.2)
    bench.sigma1: 0.27                 # 1e3 N s/m at sigma0 = 1e6 N/m, M = 3.4 kg
    bench.F_s: 1.5                     # 75 N at F_c = 50 N
    bench.v_st: 1.0e-2
