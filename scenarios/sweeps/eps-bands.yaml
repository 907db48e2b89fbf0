# The switching law (8)-(9) with its two bands varied around the paper's eps_s = 0.01, eps_sd = 0.9
# by factors of two: how the bands trade energy for tracking error on the paper's bench.
name: eps-bands
description: switching law, grid over eps_s and eps_sd, 10 s runs
base: ../paper/switching.yaml
overrides:
  duration: 10.0
grid:
  controller.eps_s: [0.005, 0.01, 0.02, 0.04]
  controller.eps_sd: [0.45, 0.9, 1.8, 3.6]
