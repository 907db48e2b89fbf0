# The paper's twisting run on the nominal bench: what the unmodelled effects do, by comparison.
name: paper-nominal-twisting
description: twisting law on the nominal bench (no unmodelled effects)
extends: [twisting.yaml, _nominal-bench.yaml]
