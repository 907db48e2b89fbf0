# Robustness of the four paper controllers (docs/model.md §2.2): the same 16 random benches for each, drawn
# over the plausible ranges of the bench's unmodelled effects and of its sensors, on the paper's bench
# (its LuGre seal friction, docs/model.md §9). The controllers' gains, lam and eps bands stay the paper's.
name: robustness
description: Monte Carlo of the four paper controllers over docs/model.md §2.2's uncertainty ranges, LuGre friction, 10 s runs
base:
  - ../paper/switching.yaml
  - ../paper/twisting.yaml
  - ../paper/linear.yaml
  - ../paper/continuous.yaml
overrides:
  duration: 10.0
monte_carlo:
  count: 16
  seed: 2026
  parameters:
    bench.phi_scale: {uniform: [0.85, 1.15]}     # leakage flow factor
    bench.psi_scale: {uniform: [0.95, 1.05]}     # controlled flow factor
    bench.F_c: {uniform: [5.0, 150.0]}           # Coulomb (sliding) friction (N); LuGre needs F_c >= 5 N
    bench.F_s: {uniform: [1.0, 2.0]}             # breakaway force, a factor of F_c (relative: below)
    bench.tau_valve: {uniform: [1.0e-4, 5.0e-3]} # servodistributor lag (s)
    bench.u_db: {uniform: [0.0, 0.5]}            # servodistributor dead band half-width (V)
    bench.T: {uniform: [283.0, 313.0]}           # chamber temperature (K)
    sensing.y_noise: {uniform: [0.0, 2.0e-5]}    # position sensor noise std (m)
    sensing.p_noise: {uniform: [0.0, 2.0e+3]}    # pressure sensor noise std (Pa)
relative:
  # LuGre's F_s must stay within [F_c, 2 F_c] (docs/model.md §9): drawn as F_s / F_c, whatever F_c is drawn
  bench.F_s: bench.F_c
