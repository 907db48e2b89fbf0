"""The native stepping kernel (``cosim/execution/c/kernel.c``): the master's per-step calls in C.

:class:`Kernel` binds :class:`~cosim.execution.slaves.DirectFMUSlave` instances to the kernel once. Then
either ``kernel.call(kernel.context, row)`` does one macro step of every slave, in the master's
order, from the bus (a ctypes array of doubles shared with Python) and records the row, with the
controller's command put on the bus by Python; or, with a compiled controller bound by
:meth:`Kernel.set_controller`, :meth:`Kernel.run_chunk` does a whole chunk of steps in one call,
the controller included. The kernel makes the same FMI calls with the same values as
:meth:`cosim.execution.master.Master._loop`, so results are bit-identical; it removes the Python work
between those calls. It is built with the machine's C compiler on first use, cached by the hash
of its source, under ``build/native/`` of the project.
"""

from __future__ import annotations

import ctypes
from ctypes import POINTER, c_double, c_int, c_longlong, c_size_t, c_uint, c_void_p
from functools import lru_cache
from pathlib import Path

import numpy as np

SOURCE = Path(__file__).resolve().parent / "c" / "kernel.c"


class _Slave(ctypes.Structure):
    _fields_ = [
        ("component", c_void_p),
        ("set_real", c_void_p),
        ("get_real", c_void_p),
        ("do_step", c_void_p),
        ("n_in", c_size_t),
        ("in_vr", POINTER(c_uint)),
        ("in_src", POINTER(c_size_t)),
        ("in_values", POINTER(c_double)),
        ("n_out", c_size_t),
        ("out_vr", POINTER(c_uint)),
        ("out_first", c_size_t),
    ]


class _Context(ctypes.Structure):
    _fields_ = [
        ("slaves", POINTER(_Slave)),
        ("n_slaves", c_size_t),
        ("bus", POINTER(c_double)),
        ("n_bus", c_size_t),
        ("t0", c_double),
        ("h", c_double),
        ("k0", c_size_t),
        ("jacobi", c_int),
        ("rows", POINTER(c_double)),
        ("row_len", c_size_t),
        ("n_sources", c_size_t),
        ("source_index", POINTER(c_size_t)),
        ("source_values", POINTER(c_double)),
        ("chunk", c_size_t),
        ("failed_slave", c_int),
        ("failed_call", c_int),
        ("control", c_void_p),
        ("control_state", c_void_p),
        ("measured_index", POINTER(c_size_t)),
        ("reference", POINTER(c_double)),
        ("control_first", c_size_t),
        ("timing", c_int),
        ("ns", POINTER(c_double)),
        ("start_ns", c_longlong),
        ("step_ns", c_longlong),
    ]


@lru_cache(maxsize=1)
def library() -> ctypes.CDLL:
    """Compile (once, cached by content hash) and load the kernel."""
    from fmu_plant.build import native_library

    lib = ctypes.CDLL(str(native_library(SOURCE, "the stepping kernel")))
    lib.cosim_macro_step.argtypes = (POINTER(_Context), c_size_t)
    lib.cosim_macro_step.restype = c_int
    lib.cosim_run_chunk.argtypes = (POINTER(_Context), c_size_t, POINTER(c_size_t))
    lib.cosim_run_chunk.restype = c_int
    return lib


class Kernel:
    """The kernel bound to a set of slaves, a bus and a block of rows to record into."""

    CALLS = ("fmi2SetReal", "fmi2DoStep", "fmi2GetReal", "the compiled controller")

    def __init__(self, slaves, plans, out_first, n_bus: int, t0: float, h: float, jacobi: bool, block: int,
                 sources: list[int] = (), nanosecond_grid: tuple[int, int] | None = None) -> None:
        self._lib = library()
        self.slaves = slaves
        self.bus = (c_double * n_bus)()
        n_in = sum(len(p) for p in plans)
        self.row_len = n_bus + n_in
        self.n_bus = n_bus
        self.rows = np.zeros((block, self.row_len))
        self._keep = []  # ctypes buffers the C side points into
        structs = (_Slave * len(slaves))()
        for s, slave, plan, first in zip(structs, slaves, plans, out_first):
            s.component = slave._component.value
            s.set_real = ctypes.cast(slave._c_set, c_void_p).value
            s.get_real = ctypes.cast(slave._c_get, c_void_p).value
            s.do_step = ctypes.cast(slave._c_step, c_void_p).value
            s.n_in, s.n_out, s.out_first = len(plan), len(slave.outputs), first
            src = (c_size_t * len(plan))(*plan)
            values = (c_double * len(plan))()
            s.in_vr, s.in_src, s.in_values, s.out_vr = slave._in_vrs, src, values, slave._out_vrs
            self._keep += [src, values]
        self._structs = structs
        #: Values of the sources for the current chunk, one row per source (see :meth:`load_sources`).
        self.source_values = np.zeros((len(sources), block))
        self._source_index = (c_size_t * len(sources))(*sources)
        self._ctx = _Context(structs, len(slaves), self.bus, n_bus, t0, h, 0, int(jacobi),
                             self.rows.ctypes.data_as(POINTER(c_double)), self.row_len,
                             len(sources), self._source_index,
                             self.source_values.ctypes.data_as(POINTER(c_double)), block, -1, -1)
        #: Nanoseconds spent per part when timing is on: ``[0]`` the compiled controller, then each slave.
        self.ns = np.zeros(1 + len(slaves))
        self._ctx.ns = self.ns.ctypes.data_as(POINTER(c_double))
        if nanosecond_grid is not None:  # (start, step) in ns: libcosim's communication points
            self._ctx.start_ns, self._ctx.step_ns = nanosecond_grid
        self.reference = np.zeros((block, 4))
        self._ctx.reference = self.reference.ctypes.data_as(POINTER(c_double))
        self.twin = None
        #: ``call(context, row)``: macro step ``k0 + row`` from ``t = t0 + (k0 + row)*h``, recorded
        #: into ``rows[row]``; returns 0 or the failing FMI status (then see :meth:`failure`).
        self.context = ctypes.byref(self._ctx)
        self.call = self._lib.cosim_macro_step

    def set_controller(self, twin, measured: list[int], first: int) -> None:
        """Call the compiled controller ``twin`` (see :meth:`controller.base.Controller.native`)
        at every step: its measurements from the bus indices ``measured``, its outputs onto the
        bus from index ``first``."""
        self.twin = twin
        self._measured = (c_size_t * len(measured))(*measured)
        self._ctx.control, self._ctx.control_state = twin.function, twin.state
        self._ctx.measured_index = self._measured
        self._ctx.control_first = first

    def set_timing(self, on: bool) -> None:
        """Sum the time spent per part into :attr:`ns` (costs two clock reads per call)."""
        self._ctx.timing = int(on)

    def load_chunk(self, values: list[np.ndarray], k0: int, k1: int, reference: np.ndarray | None = None) -> None:
        """Start the chunk of steps ``k0 .. k1-1``; ``values`` are the sources' samples for it and
        ``reference`` (shape ``(4, k1 - k0)``) the compiled controller's reference."""
        self._ctx.k0 = k0
        for i, v in enumerate(values):
            self.source_values[i, : k1 - k0] = v
        if reference is not None:
            self.reference[: k1 - k0] = reference.T
        if self.twin is not None:
            self.twin.begin_chunk(k1 - k0)

    def run_chunk(self, n: int) -> tuple[int, int]:
        """Steps ``0 .. n-1`` of the chunk in one call; returns ``(status, steps done)``."""
        done = c_size_t(0)
        status = self._lib.cosim_run_chunk(self.context, n, ctypes.byref(done))
        return status, done.value

    def failure(self) -> tuple[int, str]:
        """The slave index and the FMI call of the last failure (``-1`` and "the compiled
        controller" when the controller stopped the run)."""
        return self._ctx.failed_slave, self.CALLS[self._ctx.failed_call]
