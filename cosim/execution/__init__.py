"""Execution: one co-simulation run. The master and its slaves (FMU and plain-Python), the C
stepping kernel (:mod:`.kernel`), the recorder that observes a run, the signals that stop one, and
:func:`run.run_scenario` that puts them together for one scenario."""
