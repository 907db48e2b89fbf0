# The bench exactly as the controller's nominal model knows it (docs/model.md §2.2): no unmodelled effects.
name: nominal-bench
bench:
  flow_model: polynomial
  phi_scale: 1.0
  psi_scale: 1.0
  F_c: 0.0
  tau_valve: 0.0
  u_db: 0.0
  T: 293.0
  friction_model: tanh  # with F_c = 0: no friction at all
sensing:                # ideal sensors; the controller's differentiator stays
  y_noise: 0.0
  y_quant: 0.0
  p_noise: 0.0
