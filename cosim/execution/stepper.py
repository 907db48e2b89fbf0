"""Steppers: what carries out the macro steps of a run, one chunk of steps at a time.

A stepper is given the run's step plan (:func:`cosim.execution.algorithm.step_plan`) and does
what it says, step after step; :class:`~cosim.execution.master.Master` drives it chunk by chunk
and hands each chunk's rows to the observers. Two steppers implement :class:`Stepper`:

* :class:`PythonStepper`, the reference: the loop below, in plain Python, calling each slave's
  ``set_inputs``/``do_step``/``get_outputs`` and the controller's ``step`` (any slave, any
  controller). It is the co-simulation as docs/model.md §5 states it, to be read against the
  FMI standard.
* :class:`cosim.execution.kernel.KernelStepper`, the fast path: the same plan carried out by the C
  kernel on FMU slaves, bit-identical to the reference (tests/cosim/test_run_fmu.py compares whole
  traces), the controller called from Python at every step or, compiled, by the kernel.
"""

from __future__ import annotations

import numbers
import reprlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from itertools import chain
from operator import itemgetter
from typing import Protocol

import numpy as np

from controller.base import Controller, ControlOutput, Measurement, Reference
from controller.reference import Chunks

from .algorithm import CONTROL, GET, RECORD, SET, SOURCES, STEP, Op, step_times
from .slaves import Slave, SlaveError, SlaveTerminated

#: ``between(k)``: the master's look after step ``k`` (a message that stops the run, a signal),
#: the exception to stop with, or ``None`` to go on.
Between = Callable[[int], Exception | None]


class ControllerError(RuntimeError):
    """The controller's ``reset`` or ``step`` raised, or ``step`` returned something other than a
    :class:`ControlOutput` of numbers. ``str()`` names the controller's class as a scenario's
    ``controller.type`` does and the time; ``steps_done`` counts the steps before it."""


def controller_error(controller: Controller, t: float | None, k: int, why: str) -> ControllerError:
    """``controller package.module:Class at t = ... s: why``; ``t = None``: in ``reset()``."""
    cls = type(controller)
    when = "in reset()" if t is None else f"at t = {t:.9g} s"
    exc = ControllerError(f"controller {cls.__module__}:{cls.__qualname__} {when}: {why}")
    exc.steps_done = k  # type: ignore[attr-defined]
    return exc


#: The field types of a ControlOutput every field of which is a float (the laws' usual output).
ALL_FLOATS = (float,) * len(ControlOutput._fields)


def bad_output(out: object) -> str | None:
    """Why ``out``, returned by a controller's ``step``, is not a :class:`ControlOutput` of
    numbers (``TypeError: ...``), or ``None`` if it is one."""
    if not isinstance(out, ControlOutput):
        return f"TypeError: step() returned {type(out).__name__}, not ControlOutput"
    for name, value in zip(ControlOutput._fields, out):
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            return f"TypeError: step() returned {name} = {reprlib.repr(value)}, not a number"
    return None


@dataclass
class ControllerBlock:
    """The sampled controller as the master wires it."""

    controller: Controller
    measured: list[int]  # bus indices of y, v, a, p_P, p_N
    reference: Chunks  # (4, n) per chunk: y_ref and its derivatives at t_k
    outputs: list[int]  # bus indices of controller.u, sigma, ... (contiguous)


@dataclass
class System:
    """What a stepper steps: the slaves, the bus and where each slave reads and writes it."""

    slaves: list[Slave]
    inputs: list[list[int]]  #: for each slave, the bus index feeding each of its inputs
    outputs: list[tuple[int, int]]  #: for each slave, the bus slice ``[o0, o1)`` of its outputs
    sources: list[int]  #: the bus index of each source
    control: ControllerBlock | None
    n_bus: int
    t0: float
    h: float
    nanosecond_grid: bool = False
    #: some slave exchanges values that are not doubles (Integer, Boolean, String): the rows are
    #: arrays of Python objects (the reference loop only, :class:`~cosim.execution.slaves.TypedFMUSlave`)
    typed: bool = False

    @property
    def row_len(self) -> int:
        """A recorded row: the bus at ``t_k``, then the inputs given to each slave in turn."""
        return self.n_bus + sum(len(p) for p in self.inputs)


class Stepper(Protocol):
    """Carries out the step plan, one chunk of steps per call."""

    def run_chunk(self, k0: int, k1: int, sources: list[np.ndarray], reference: np.ndarray | None,
                  between: Between) -> tuple[np.ndarray, Exception | None]:
        """Steps ``k0 .. k1-1``: ``sources`` the sources' samples for them, ``reference`` (shape
        ``(4, k1 - k0)``) the controller's. Returns the rows of the steps done (each the bus at
        ``t_k``, then the inputs given to the slaves) and the error that stopped it (a
        :class:`SlaveError`, a :class:`ControllerError`, what ``between`` returned), or ``None``.
        A stepper that stops between steps asks ``between(k)`` after each step ``k``; one that
        runs a chunk in one call (:attr:`whole_chunks`) does not, and the master looks after it."""

    whole_chunks: bool

    def bus(self) -> list[float]:
        """The signals now (after the last step done)."""

    def timings(self) -> dict[str, float]:
        """Seconds spent per part, if the stepper timed them."""

    def close(self) -> None:
        """The run's stepping is over (the state it kept elsewhere given back)."""


class PythonStepper:
    """The reference loop: the plan carried out in Python (see the module doc)."""

    whole_chunks = False

    def __init__(self, system: System, plan: Sequence[Op], bus: list[float]) -> None:
        self.system, self.plan = system, tuple(plan)
        self._bus = bus
        # inputs gathered with itemgetter (a tuple of values whatever their number)
        self._gather = [itemgetter(*p) if len(p) > 1 else (lambda b, i=p[0]: (b[i],)) if p else (lambda b: ())
                        for p in system.inputs]
        self._times = step_times(system.t0, system.h, system.nanosecond_grid)

    def bus(self) -> list[float]:
        return self._bus

    def timings(self) -> dict[str, float]:
        return {}

    def close(self) -> None:
        pass

    def run_chunk(self, k0, k1, sources, reference, between):
        s, bus, times = self.system, self._bus, self._times
        slaves, gather, outputs = s.slaves, self._gather, s.outputs
        sources = [(i, v.tolist()) for i, v in zip(s.sources, sources)]
        ctrl = s.control
        if ctrl is not None:
            measure, (c0, c1) = itemgetter(*ctrl.measured), (ctrl.outputs[0], ctrl.outputs[-1] + 1)
            ref_rows = reference.T.tolist()
        rows: list[list[float]] = []
        k = k0
        try:
            for k in range(k0, k1):
                row = k - k0
                t, h = times(k)
                applied: list[tuple[float, ...]] = [()] * len(slaves)
                ended = None  # a slave that computed this step, then ended the simulation
                for code, i in self.plan:
                    if code == SET:
                        applied[i] = gather[i](bus)
                        slaves[i].set_inputs(applied[i])
                    elif code == STEP:
                        try:
                            slaves[i].do_step(t, h)
                        except SlaveTerminated as exc:
                            if not exc.completed:
                                raise
                            ended = ended or exc  # the others complete the step too
                    elif code == GET:
                        o0, o1 = outputs[i]
                        bus[o0:o1] = slaves[i].get_outputs()
                    elif code == RECORD:
                        recorded = bus[:]
                    elif code == SOURCES:
                        for j, values in sources:
                            bus[j] = values[row]
                    elif code == CONTROL and ctrl is not None:
                        bus[c0:c1] = self._control(ctrl, t, k, Measurement._make(measure(bus)),
                                                   Reference._make(ref_rows[row]))
                rows.append(recorded + list(chain.from_iterable(applied)))
                if ended is not None:  # the run ends at t_{k+1}, the step done
                    ended.steps_done, ended.time, ended.final_bus = k + 1, times(k + 1)[0], bus[: s.n_bus]
                    return self._rows(rows), ended
                if (failure := between(k)) is not None:
                    return self._rows(rows), failure
        except SlaveTerminated as exc:  # a slave ended the simulation in the step from t_k: the run ends there
            exc.steps_done, exc.final_bus = k, recorded[: s.n_bus]
            return self._rows(rows), exc
        except Exception as exc:  # a slave's or the controller's: the steps before it are kept
            if isinstance(exc, SlaveError | ControllerError) and not hasattr(exc, "steps_done"):
                exc.steps_done = k  # type: ignore[attr-defined]
            return self._rows(rows), exc
        return self._rows(rows), None

    @staticmethod
    def _control(ctrl: ControllerBlock, t: float, k: int, measured: Measurement, reference: Reference):
        """The controller's outputs at step ``k``, checked; a :class:`ControllerError` if it raised."""
        try:
            out = ctrl.controller.step(t, measured, reference)
        except Exception as exc:  # a user controller's error
            raise controller_error(ctrl.controller, t, k, f"{type(exc).__name__}: {exc}") from exc
        # the usual output (every field a float) is taken without bad_output's per-field checks
        usual = type(out) is ControlOutput and tuple(map(type, out)) == ALL_FLOATS
        if not usual and (why := bad_output(out)) is not None:
            raise controller_error(ctrl.controller, t, k, why)
        return out

    def _rows(self, rows: list[list[float]]) -> np.ndarray:
        dtype = object if self.system.typed else float
        return np.array(rows, dtype=dtype) if rows else np.zeros((0, self.system.row_len), dtype=dtype)
