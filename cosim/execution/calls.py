"""Which FMI call of which component is under way: the record a supervising process reads after
the process running the FMUs died inside one (:mod:`cosim.execution.supervise`, docs/model.md §5.2).

:data:`RECORD` is three 64-bit cells in an anonymous shared mapping, inherited by a forked child:
the component's index in the master's slaves, the call's code (an index into :data:`CALLS`, or
:data:`NO_CALL` once it returned) and the macro step. Every FMI call the master makes is noted
before it is made and marked returned after: by the C kernel (``cosim/execution/c/kernel.c``,
through the context's ``where`` pointer: two stores a call, the cost of which
``benchmarks/bench_isolation.py`` measures) and by the FMU slaves' Python calls
(:mod:`cosim.execution.slaves`). A child that crashes leaves the call it died in there.
"""

from __future__ import annotations

import ctypes
import mmap

#: The calls by code; the kernel's four come first, in its order (``failed_call``).
CALLS = (
    "fmi2SetReal",
    "fmi2DoStep",
    "fmi2GetReal",
    "the compiled controller",
    "loading its binary (fmi2Instantiate)",
    "fmi2SetupExperiment",
    "setting its parameters",
    "fmi2EnterInitializationMode",
    "fmi2ExitInitializationMode",
    "fmi2Terminate",
    "fmi2FreeInstance",
    "fmi2Reset",
)
SET_REAL, DO_STEP, GET_REAL, CONTROLLER, INSTANTIATE, SETUP, PARAMETERS, ENTER_INIT, EXIT_INIT, TERMINATE, FREE, \
    RESET = range(len(CALLS))
#: The call cell once the call returned.
NO_CALL = -1


class CallRecord:
    """The three cells (component, call, step) in memory shared with forked children."""

    def __init__(self) -> None:
        self._map = mmap.mmap(-1, 3 * 8)  # anonymous, MAP_SHARED: a forked child writes what the parent reads
        self.cells = (ctypes.c_longlong * 3).from_buffer(self._map)
        self.clear()

    @property
    def address(self) -> int:
        """The cells' address, for the C kernel's ``where``."""
        return ctypes.addressof(self.cells)

    def clear(self) -> None:
        self.cells[0], self.cells[1], self.cells[2] = -1, NO_CALL, -1

    def enter(self, component: int, call: int) -> None:
        """``component`` is making ``call`` (the step cell is the kernel's to set)."""
        self.cells[0] = component
        self.cells[1] = call

    def left(self) -> None:
        """The call returned."""
        self.cells[1] = NO_CALL

    def read(self) -> tuple[int, int, int]:
        """(component, call, step) as last noted: ``-1`` where nothing was."""
        return self.cells[0], self.cells[1], self.cells[2]


#: The process's record: one supervised run at a time reads it (:mod:`cosim.execution.supervise`).
RECORD = CallRecord()
