# Linear state feedback: law (8) with alpha = 1.
name: paper-linear
description: linear state feedback, alpha = 1
extends: _base.yaml
controller:
  type: linear
