# Controller (8)-(9): switches between twisting (alpha = 0) and linear (alpha = 1), paper section III.
name: paper-switching
description: switching law (8)-(9), eps_s = 0.01, eps_sd = 0.9
extends: _base.yaml
controller:
  type: switching
  eps_s: 0.01
  eps_sd: 0.9
