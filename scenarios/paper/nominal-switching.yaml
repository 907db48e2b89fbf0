# The paper's switching run on the nominal bench: what the unmodelled effects do, by comparison.
name: paper-nominal-switching
description: switching law on the nominal bench (no unmodelled effects)
extends: [switching.yaml, _nominal-bench.yaml]
