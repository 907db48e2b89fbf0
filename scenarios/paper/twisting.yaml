# Twisting algorithm: law (8) with alpha = 0.
name: paper-twisting
description: twisting algorithm, alpha = 0
extends: _base.yaml
controller:
  type: twisting
