"""The C stepper (``cosim/execution/c/kernel.c``): the step plan carried out in C on FMU slaves.

:class:`Kernel` binds :class:`~cosim.execution.slaves.DirectFMUSlave` instances and the run's step
plan (:func:`cosim.execution.algorithm.step_plan`) to the kernel once. Then either
``kernel.call(kernel.context, row)`` does one macro step, the plan's operations in order, on the
bus (a ctypes array of doubles shared with Python) and records the row, with the controller's
outputs put on the bus by Python; or, with a compiled controller bound by
:meth:`Kernel.set_controller`, :meth:`Kernel.run_chunk` does a whole chunk of steps in one call,
the controller included.

:class:`KernelStepper` is the :class:`~cosim.execution.stepper.Stepper` over it. It makes the
same FMI calls with the same values, in the same order, as the reference loop
(:class:`~cosim.execution.stepper.PythonStepper`), so results are bit-identical; it removes the
Python work between those calls. The kernel is built with the machine's C compiler on first use,
cached by the hash of its source, under ``build/native/`` of the project.
"""

from __future__ import annotations

import ctypes
import warnings
from ctypes import POINTER, c_double, c_int, c_longlong, c_size_t, c_uint, c_void_p
from functools import lru_cache
from operator import itemgetter
from pathlib import Path

import numpy as np

from controller.base import ControlOutput, Measurement, Reference
from fmu_plant.build import BuildError, native_library

from .algorithm import GET, SET, STEP, Op, step_times
from .calls import CALLS, RECORD
from .slaves import FMI2_DISCARD, SlaveError, SlaveTerminated
from .stepper import Between, System, bad_output, controller_error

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
        ("applied_first", c_size_t),
    ]


class _Op(ctypes.Structure):
    _fields_ = [("code", c_int), ("slave", c_int)]


class _Context(ctypes.Structure):
    _fields_ = [
        ("slaves", POINTER(_Slave)),
        ("n_slaves", c_size_t),
        ("bus", POINTER(c_double)),
        ("n_bus", c_size_t),
        ("t0", c_double),
        ("h", c_double),
        ("k0", c_size_t),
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
        ("ops", POINTER(_Op)),
        ("n_ops", c_size_t),
        ("where", c_void_p),
    ]


@lru_cache(maxsize=1)
def library() -> ctypes.CDLL:
    """Compile (once, cached by content hash) and load the kernel."""
    lib = ctypes.CDLL(str(native_library(SOURCE, "the stepping kernel")))
    lib.cosim_macro_step.argtypes = (POINTER(_Context), c_size_t)
    lib.cosim_macro_step.restype = c_int
    lib.cosim_run_chunk.argtypes = (POINTER(_Context), c_size_t, POINTER(c_size_t))
    lib.cosim_run_chunk.restype = c_int
    return lib


class Kernel:
    """The kernel bound to a set of slaves (``inputs``: for each, the bus index feeding each of its
    inputs; ``out_first``: where its outputs start on the bus), a step plan, a bus and a block of
    rows to record into."""

    CALLS = CALLS[:4]  # its failed_call codes

    def __init__(self, slaves, inputs, out_first, n_bus: int, t0: float, h: float, plan: tuple[Op, ...], block: int,
                 sources: list[int] = (), nanosecond_grid: tuple[int, int] | None = None) -> None:
        self._lib = library()
        self.slaves = slaves
        self.bus = (c_double * n_bus)()
        n_in = sum(len(p) for p in inputs)
        self.row_len = n_bus + n_in
        self.n_bus = n_bus
        self.rows = np.zeros((block, self.row_len))
        self._keep = []  # ctypes buffers the C side points into
        structs = (_Slave * len(slaves))()
        applied_first = 0
        #: where each slave's inputs sit in a recorded row, after the bus
        self.applied_first: list[int] = []
        for s, slave, wired, first in zip(structs, slaves, inputs, out_first):
            self.applied_first.append(applied_first)
            s.component = slave._component.value
            s.set_real = ctypes.cast(slave._c_set, c_void_p).value
            s.get_real = ctypes.cast(slave._c_get, c_void_p).value
            s.do_step = ctypes.cast(slave._c_step, c_void_p).value
            s.n_in, s.n_out, s.out_first, s.applied_first = len(wired), len(slave.outputs), first, applied_first
            applied_first += len(wired)
            src = (c_size_t * len(wired))(*wired)
            values = (c_double * len(wired))()
            s.in_vr, s.in_src, s.in_values, s.out_vr = slave._in_vrs, src, values, slave._out_vrs
            self._keep += [src, values]
        self._structs = structs
        #: Values of the sources for the current chunk, one row per source (see :meth:`load_sources`).
        self.source_values = np.zeros((len(sources), block))
        self._source_index = (c_size_t * len(sources))(*sources)
        self._ctx = _Context(structs, len(slaves), self.bus, n_bus, t0, h, 0,
                             self.rows.ctypes.data_as(POINTER(c_double)), self.row_len,
                             len(sources), self._source_index,
                             self.source_values.ctypes.data_as(POINTER(c_double)), block, -1, -1)
        #: Nanoseconds spent per part when timing is on: ``[0]`` the compiled controller, then each slave.
        self.ns = np.zeros(1 + len(slaves))
        self._ctx.ns = self.ns.ctypes.data_as(POINTER(c_double))
        if nanosecond_grid is not None:  # (start, step) in ns: libcosim's communication points
            self._ctx.start_ns, self._ctx.step_ns = nanosecond_grid
        self._ops = (_Op * len(plan))(*((op.code, op.slave) for op in plan))
        self._ctx.ops, self._ctx.n_ops = self._ops, len(plan)
        self._ctx.where = RECORD.address  # the call under way, for a supervising process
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


class KernelStepper:
    """The :class:`~cosim.execution.stepper.Stepper` of the C kernel, for FMU slaves
    (:class:`~cosim.execution.slaves.DirectFMUSlave`).

    With the controller's compiled twin (``Controller.native()``, bit-identical to its ``step``),
    or no controller, the kernel runs a whole chunk in one call (:attr:`whole_chunks`: no Python
    runs between two steps, so a message or a signal is looked at after the chunk). Otherwise
    Python calls the controller at each step, before the kernel's step: only the controller
    outputs wired to a slave (the command, ``controller.u``) go onto the C bus each step, the
    others into the recorded rows once per chunk.
    """

    def __init__(self, system: System, plan: tuple[Op, ...], bus: list[float], block: int,
                 compiled_controller: bool = True, timing: bool = False) -> None:
        self.system, self.plan = system, tuple(plan)
        grid = (round(system.t0 * 1e9), round(system.h * 1e9)) if system.nanosecond_grid else None
        first = [o0 for o0, _ in system.outputs]
        self.kernel = kernel = Kernel(system.slaves, system.inputs, first, system.n_bus, system.t0, system.h, plan,
                                      block, sources=system.sources, nanosecond_grid=grid)
        kernel.bus[:] = bus
        ctrl = system.control
        self.twin = compiled_twin(ctrl.controller) if ctrl is not None and compiled_controller else None
        kernel.set_timing(timing)
        self._timing = timing
        if self.twin is not None:
            kernel.set_controller(self.twin, ctrl.measured, ctrl.outputs[0])
        self.whole_chunks = self.twin is not None or ctrl is None
        self._times = step_times(system.t0, system.h, system.nanosecond_grid)

    def bus(self) -> list[float]:
        return self.kernel.bus[:]

    def close(self) -> None:
        """Give the compiled controller's state back to the Python controller."""
        if self.twin is not None:
            self.twin.write_back()

    def timings(self) -> dict[str, float]:
        """The parts the kernel called and timed: the slaves, and the controller if compiled."""
        if not self._timing:
            return {}
        names = ["controller", *(s.name for s in self.system.slaves)]
        return {n: ns * 1e-9 for i, (n, ns) in enumerate(zip(names, self.kernel.ns)) if i > 0 or self.twin}

    def _failure(self, status: int, k: int) -> Exception:
        """The error of a kernel call that failed at step ``k``: a :class:`SlaveError` naming the
        slave and its FMI call, with ``steps_done = k``, or a ``RuntimeError`` if the compiled
        controller stopped the run."""
        index, what = self.kernel.failure()
        t = self.system.t0 + k * self.system.h
        if index < 0:
            return RuntimeError(f"{what} failed with status {status} at t = {t:.9g} s")
        slave = self.system.slaves[index]
        if what == "fmi2DoStep" and status == FMI2_DISCARD and slave.terminated():
            t_k, h_k = self._times(k)
            ended = SlaveTerminated(slave.name, t, slave.completed(t_k, h_k))
            if not ended.completed:  # the run ends at t_k: the bus recorded there
                ended.steps_done = k
                ended.final_bus = self.kernel.rows[k - self.kernel._ctx.k0, : self.system.n_bus].tolist()
                return ended
            try:  # it computed the step: the others complete it too, and the run ends at t_{k+1}
                self._complete_step(k, index)
            except SlaveError as exc:
                exc.steps_done = k  # type: ignore[attr-defined]
                return exc
            ended.steps_done, ended.time = k + 1, self._times(k + 1)[0]
            ended.final_bus = self.kernel.bus[: self.system.n_bus]
            return ended
        exc = SlaveError(f"{slave.name}: {what} failed at t = {t:.9g} s{slave._last_message()}")
        exc.steps_done = k  # type: ignore[attr-defined]
        return exc

    def _complete_step(self, k: int, index: int) -> None:
        """The operations of step ``k``'s plan after slave ``index``'s ``fmi2DoStep`` (which
        ended the simulation having computed the step), carried out in Python on the kernel's bus
        and row, as the reference loop does."""
        kernel, s = self.kernel, self.system
        t, h = self._times(k)
        row = kernel.rows[k - kernel._ctx.k0]
        for code, i in self.plan[self.plan.index(Op(STEP, index)) + 1:]:
            slave = s.slaves[i]
            if code == SET:
                values = [kernel.bus[j] for j in s.inputs[i]]
                first = s.n_bus + kernel.applied_first[i]
                row[first:first + len(values)] = values
                slave.set_inputs(values)
            elif code == STEP:
                try:
                    slave.do_step(t, h)
                except SlaveTerminated:  # the first to end it is the one said
                    pass
            elif code == GET:
                o0, o1 = s.outputs[i]
                kernel.bus[o0:o1] = slave.get_outputs()

    def run_chunk(self, k0, k1, sources, reference, between: Between):
        kernel = self.kernel
        if self.whole_chunks:
            kernel.load_chunk(sources, k0, k1, reference=reference)
            status, done = kernel.run_chunk(k1 - k0)
            failure = self._failure(status, k0 + done) if status else None
            if isinstance(failure, SlaveTerminated):
                done = failure.steps_done - k0  # the step it computed is done
            return kernel.rows[:done], failure
        kernel.load_chunk(sources, k0, k1)
        return self._steps_python_controller(k0, k1, reference, between)

    def _steps_python_controller(self, k0: int, k1: int, reference: np.ndarray, between: Between):
        """The chunk's steps with the controller called from Python: one kernel call per step."""
        kernel, ctrl = self.kernel, self.system.control
        bus, call, context, times = kernel.bus, kernel.call, kernel.context, self._times
        measure = itemgetter(*ctrl.measured)
        c0 = ctrl.outputs[0]
        control_step = ctrl.controller.step
        make_reference, make_measurement = Reference._make, Measurement._make
        ref_rows = reference.T.tolist()
        controls: list[ControlOutput] = []
        for k in range(k0, k1):
            t = times(k)[0]
            try:
                out = control_step(t, make_measurement(measure(bus)), make_reference(ref_rows[k - k0]))
            except Exception as exc:  # a user controller's error: the steps before it are kept
                failure = controller_error(ctrl.controller, t, k, f"{type(exc).__name__}: {exc}")
                failure.__cause__ = exc
                return self._hand_over(k0, controls, k - k0, failure)
            # the command is checked here, the other fields when the chunk's rows are written
            fast = type(out) is ControlOutput and type(out[0]) is float
            if not fast and (why := bad_output(out)) is not None:
                return self._hand_over(k0, controls, k - k0, controller_error(ctrl.controller, t, k, why))
            bus[c0] = out[0]
            controls.append(out)
            status = call(context, k - k0)
            if status:
                failure = self._failure(status, k)
                if isinstance(failure, SlaveTerminated) and failure.completed:
                    return self._hand_over(k0, controls, k - k0 + 1, failure)
                controls.pop()
                return self._hand_over(k0, controls, k - k0, failure)
            if (failure := between(k)) is not None:
                return self._hand_over(k0, controls, k - k0 + 1, failure)
        return self._hand_over(k0, controls, k1 - k0, None)

    def _hand_over(self, k0: int, controls: list[ControlOutput], n_rows: int, failure: Exception | None):
        """The chunk's first ``n_rows`` rows with the controller's outputs written in, and the
        failure; a field that is not a number stops them at its step, with its error."""
        ctrl = self.system.control
        c0, c1 = ctrl.outputs[0], ctrl.outputs[-1] + 1
        rows = self.kernel.rows
        if n_rows:
            try:
                rows[:n_rows, c0:c1] = controls[:n_rows]
            except (TypeError, ValueError):  # a field that is not a number: keep the rows before it
                found = next(((j, why) for j, out in enumerate(controls) if (why := bad_output(out))), None)
                if found is None:
                    raise
                j, why = found
                rows_before, _ = self._hand_over(k0, controls, j, None)
                t = self.system.t0 + (k0 + j) * self.system.h
                return rows_before, controller_error(ctrl.controller, t, k0 + j, why)
        return rows[:n_rows], failure


def compiled_twin(controller):
    """The controller's compiled twin, if it has one. One that cannot be built (no compiler, a
    compile error) leaves the controller to Python, with a warning."""
    native = getattr(controller, "native", None)
    if native is None:
        return None
    try:
        return native()
    except BuildError as exc:
        warnings.warn(f"the controller runs in Python: {exc}", RuntimeWarning, stacklevel=4)
        return None
