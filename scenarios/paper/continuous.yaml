# Controller (8)-(15): continuous exponent adaptation, paper section V.
name: paper-continuous
description: continuous exponent law (8)-(15), k = 15, eps_s = 0.01, eps_sd = 0.7
extends: _base.yaml
controller:
  type: continuous
  k_alpha: 15.0
  eps_s: 0.01
  eps_sd: 0.7
