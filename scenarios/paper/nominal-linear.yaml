# The paper's linear run on the nominal bench: what the unmodelled effects do, by comparison.
name: paper-nominal-linear
description: linear law on the nominal bench (no unmodelled effects)
extends: [linear.yaml, _nominal-bench.yaml]
