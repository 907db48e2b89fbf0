# The paper's continuous run on the nominal bench: what the unmodelled effects do, by comparison.
name: paper-nominal-continuous
description: continuous law on the nominal bench (no unmodelled effects)
extends: [continuous.yaml, _nominal-bench.yaml]
