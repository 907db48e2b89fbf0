"""Execution: one co-simulation run. The step order (:mod:`.algorithm`), the master that drives a
stepper over it (:mod:`.master`: the Python reference loop of :mod:`.stepper`, or the C kernel of
:mod:`.kernel`), the slaves (FMU and plain-Python), the recorders that observe a run, the output
folder's guarantees (:mod:`.folder`), the signals that stop a run, and :func:`run.run_scenario` and
:func:`ssp.run_ssp` that put them together. Nothing here imports the reports, the studies or the
command line: what draws a run's figures is given to it (:class:`run.Figures`)."""
