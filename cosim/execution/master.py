"""The co-simulation master: slaves, a sampled controller, sources and named connections.

The master owns a *bus*: one float per signal, named ``block.variable`` (``bench.y``,
``load_pid.u_load``, ``controller.u``, ``F_ref``). Connections copy a bus signal into a slave input
before the slave steps. Time is ``t_k = t0 + k*h`` from the integer step counter ``k`` (or, with
:attr:`Master.nanosecond_grid`, libcosim's whole nanoseconds).

:meth:`Master.run` sets the slaves up (and initialises them, exchanging the connections if
asked), then has a stepper carry out the macro steps, chunk by chunk, and hands each chunk's rows
to the observers. What one macro step does, in which order, is the step plan of
:mod:`cosim.execution.algorithm` (docs/model.md §5: Gauss-Seidel or Jacobi), computed once per
run; the stepper is the reference loop in Python (:class:`~cosim.execution.stepper.PythonStepper`)
or the C kernel (:class:`~cosim.execution.kernel.KernelStepper`, when every slave is an FMU
called directly), which carry out the same plan with the same values: the same bits.

Observers receive the macro steps a chunk at a time, ``observe_rows(rows, n_bus)``: each row the
bus as it was at ``t_k`` (after the controller, at the plan's ``RECORD``), then the inputs each
slave was given for the step.

A slave's log message of status error or worse stops the run (:class:`SlaveError`, the message
its reason), as does a warning that the bench left the operating domain when
:attr:`Master.on_out_of_domain` is ``"fail"``; the run's steps up to that message are kept.
SIGINT and SIGTERM stop the run at the next step (:class:`Interrupted`; with the compiled
controller, at the end of the chunk, a few hundredths of a second).
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Literal, Protocol

import numpy as np

from controller.base import Controller, ControlOutput, Measurement
from controller.reference import Chunks, as_chunks

from .algorithm import ORDERS, Order, step_plan
from .kernel import KernelStepper
from .recorder import CHUNK
from .signals import StopSignals
from .slaves import DOMAIN_PREFIX, FMI2_ERROR, DirectFMUSlave, Slave, SlaveError
from .stepper import ControllerBlock, ControllerError, PythonStepper, Stepper, System, bad_output, controller_error

__all__ = ["ControllerError", "Interrupted", "Master", "Observer", "Order", "bad_output", "controller_error"]


class Observer(Protocol):
    """Receives the macro steps, a chunk at a time; see the module docstring for the rows."""

    def observe_rows(self, rows: np.ndarray, n_bus: int) -> None: ...


class Interrupted(RuntimeError):
    """The run was stopped by the user (Ctrl-C or SIGTERM) at a macro step."""


def _interrupted(stop: StopSignals, done: int, n_steps: int) -> Interrupted:
    exc = Interrupted(f"interrupted by {stop.name} after {done} of {n_steps} steps")
    exc.steps_done = done  # type: ignore[attr-defined]
    return exc


@dataclass
class Master:
    """Steps the slaves and the controller; see the module docstring for the order."""

    step: float
    order: Order = "gauss-seidel"
    start_time: float = 0.0
    native: bool = True  # use the C kernel's stepper when every slave allows it
    #: with the C kernel, call the controller's compiled twin (``Controller.native()``) if it has one
    compiled_controller: bool = True
    #: with the C kernel, sum the time spent in each part into :attr:`timings` (for the benchmark)
    timing: bool = False
    #: seconds per part of the last run, when :attr:`timing` is set and the C kernel ran
    timings: dict[str, float] = field(default_factory=dict)
    #: a slave's warning that the bench left the operating domain: ``"warn"`` lists it with the
    #: results, ``"fail"`` stops the run there
    on_out_of_domain: Literal["warn", "fail"] = "warn"
    #: before the first step, let each slave in order take its inputs from the bus and give its
    #: outputs once (the start values resolved as far as the order allows; no slave steps); under
    #: Jacobi, the same after the last step, so that :attr:`final_bus` is consistent as every row is
    settle: bool = False
    #: exchange the connections in initialisation mode, as libcosim does: every slave enters
    #: initialisation mode and gives its outputs; then, as many times as there are slaves, each
    #: slave in order takes its inputs from the bus and gives its outputs; then every slave exits
    #: initialisation mode. An FMU's start state may then depend on its inputs (the bench's valve
    #: opening starts from the first command instead of from the input's start value). Needs
    #: slaves with ``enter_initialization`` and ``exit_initialization`` (the FMU slaves).
    exchange_in_initialization: bool = False
    #: communication points on a grid of whole nanoseconds, as libcosim computes them:
    #: ``t_k = (t0_ns + k*h_ns)/1e9`` and each step's size ``t_{k+1} - t_k`` (which varies in its
    #: last bits), instead of ``t_k = t0 + k*h`` with the one size ``h``
    nanosecond_grid: bool = False
    #: the slaves' names in the order they step (docs/model.md §5), ``None``: the order they were
    #: added; under Jacobi, ``again``: those given their inputs once more after the row is
    #: recorded (:func:`~cosim.execution.algorithm.step_plan`)
    sequence: list[str] | None = None
    again: tuple[str, ...] = ()
    #: the bus after the last macro step of the last run (the signals at ``t_N``; under Jacobi
    #: with :attr:`settle`, the direct feedthrough resolved at ``t_N`` in the sequence, as in every row)
    final_bus: list[float] = field(default_factory=list)
    slaves: list[Slave] = field(default_factory=list)
    signals: list[str] = field(default_factory=list)
    _connections: list[tuple[str, str]] = field(default_factory=list)
    _sources: dict[str, Chunks] = field(default_factory=dict)
    _controller_cfg: tuple[Controller, str, Callable[[int], np.ndarray] | np.ndarray] | None = None
    #: (slave, status, time, text) of each message of status warning or worse, as it is logged
    _events: list[tuple[str, int, float | None, str]] = field(default_factory=list)

    def __post_init__(self) -> None:
        if self.order not in ORDERS:
            raise ValueError(f"order must be 'gauss-seidel' or 'jacobi', not {self.order!r}")
        if not self.step > 0:
            raise ValueError(f"the macro step must be > 0 (got {self.step})")

    # -- building the system -------------------------------------------------------------------
    def add_slave(self, slave: Slave) -> None:
        if any(s.name == slave.name for s in self.slaves):
            raise ValueError(f"a slave named {slave.name!r} exists already")
        slave.index = len(self.slaves)  # for the record of the call under way (calls.py)
        self.slaves.append(slave)
        self.signals += [f"{slave.name}.{o}" for o in slave.outputs]

    def add_source(self, name: str, values: np.ndarray | Chunks) -> None:
        """A signal given at every sample ``t_k``, for example ``F_ref``: an array (``values[k]``)
        or a function ``values(k0, k1)`` giving samples ``k0 .. k1-1`` (computed chunk by chunk)."""
        self._sources[name] = as_chunks(values)
        self.signals.append(name)

    def set_controller(self, controller: Controller, plant: str, reference: np.ndarray | Chunks) -> None:
        """Sample ``controller`` every step on ``plant``'s outputs y, v, a, p_P, p_N.

        ``reference``: ``y_ref`` and its first three derivatives at ``t_k``, an array of shape
        ``(4, N)`` or a function ``reference(k0, k1)`` giving shape ``(4, k1 - k0)``.
        Its outputs are on the bus as ``controller.u``, ``controller.sigma``, ...
        """
        self._controller_cfg = (controller, plant, reference)
        self.signals += [f"controller.{f}" for f in ControlOutput._fields]

    def connect(self, source: str, target: str) -> None:
        """Feed bus signal ``source`` (``block.variable``) into slave input ``target``."""
        self._connections.append((source, target))

    # -- running ---------------------------------------------------------------------------------
    def _index(self, name: str, what: str) -> int:
        try:
            return self.signals.index(name)
        except ValueError:
            raise ValueError(f"{what}: no signal {name!r}; known: {', '.join(self.signals)}") from None

    def _inputs(self) -> list[list[int]]:
        """For each slave, the bus index feeding each of its inputs."""
        inputs: list[list[int]] = []
        wired = {}
        for source, target in self._connections:
            wired[target] = self._index(source, f"connect({source!r}, {target!r})")
        for slave in self.slaves:
            feeds = []
            for inp in slave.inputs:
                key = f"{slave.name}.{inp}"
                if key not in wired:
                    raise ValueError(f"input {key} is not connected")
                feeds.append(wired[key])
            inputs.append(feeds)
        known_inputs = {f"{s.name}.{i}" for s in self.slaves for i in s.inputs}
        for target in wired:
            if target not in known_inputs:
                raise ValueError(f"connect(..., {target!r}): no such slave input")
        return inputs

    def run(
        self,
        n_steps: int,
        parameters: dict[str, dict[str, float]] | None = None,
        observers: Sequence[Observer] = (),
        progress: Callable[[int], None] | None = None,
        stop: StopSignals | None = None,
        terminate: bool = True,
    ) -> int:
        """Set the slaves up, run ``n_steps`` macro steps, terminate; return the steps done.
        ``terminate=False``: leave the slaves to the caller's :meth:`terminate` (after it saved
        the results: a foreign FMU may crash in ``fmi2FreeInstance``).

        Raises :class:`SlaveError` or :class:`Interrupted` with ``.steps_done`` set, after the
        observers have seen every completed step. ``stop``: the caller's signal handling (entered
        by the caller), if it covers more than the run; by default the run handles SIGINT and
        SIGTERM itself. A signal that comes after the last step does not interrupt the run.
        """
        parameters = parameters or {}
        self.timings = {}
        for name in parameters:
            if all(s.name != name for s in self.slaves):
                raise ValueError(f"parameters given for unknown slave {name!r}")
        system = self._system(n_steps)
        bus = [0.0] * system.n_bus
        own = contextlib.ExitStack()  # the run's own signal handling, unless the caller's covers it
        if stop is None:
            stop = own.enter_context(StopSignals())
        self._events.clear()
        for slave in self.slaves:
            log = getattr(slave, "log", None)
            if log is not None:
                log.listener = self._events
        k = 0
        try:
            self._initialize(system, parameters, bus)
            alarm = self._alarm()
            if alarm is not None:  # an error or domain warning at initialisation
                raise self._alarm_error(alarm, 0)
            if stop.signal is not None:  # a signal before the first step
                exc = Interrupted(f"interrupted by {stop.name} before the first step")
                exc.steps_done = 0  # type: ignore[attr-defined]
                raise exc
            stepper = self.stepper(system, bus)
            try:
                k = self._drive(stepper, system, n_steps, observers, progress, stop)
            finally:
                self.final_bus = list(stepper.bus())
                stepper.close()
                self.timings = stepper.timings()
            if self.order == "jacobi" and self.settle:  # t_N resolved as every row was
                self._resolve(system, self.final_bus)
        except SlaveError as exc:
            if not hasattr(exc, "steps_done"):  # failed in setup, before any step
                exc.steps_done = 0  # type: ignore[attr-defined]
            raise
        finally:
            own.close()
            if terminate:
                self.terminate()
        return k

    def terminate(self) -> None:
        """Every slave terminated (and freed, unless kept for reuse), its log detached."""
        for slave in self.slaves:
            slave.terminate()
            log = getattr(slave, "log", None)
            if log is not None:
                log.listener = None
    def _order(self) -> list[int]:
        """The slaves' indices in :attr:`sequence`."""
        if self.sequence is None:
            return list(range(len(self.slaves)))
        names = [s.name for s in self.slaves]
        if sorted(self.sequence) != sorted(names):
            raise ValueError(f"sequence {self.sequence} must name the slaves {names} once each")
        return [names.index(n) for n in self.sequence]

    def _resolve(self, system: System, bus: list) -> None:
        """The direct feedthrough at the bus's time: each slave in the sequence given its inputs
        from ``bus`` and its outputs read onto it (Jacobi's ``SET i, GET i``, at ``t_N``)."""
        for i in self._order():
            slave = self.slaves[i]
            if system.inputs[i]:
                slave.set_inputs([bus[j] for j in system.inputs[i]])
                self._read_outputs(slave, bus)

    def _system(self, n_steps: int) -> System:
        """The run's wiring, checked: the bus index of every input, source and measurement."""
        inputs = self._inputs()
        outputs = []
        for slave in self.slaves:
            first = self.signals.index(f"{slave.name}.{slave.outputs[0]}") if slave.outputs else 0
            outputs.append((first, first + len(slave.outputs)))
        for name, v in self._sources.items():
            if v(n_steps - 1, n_steps).shape[-1] != 1:
                raise ValueError(f"the source {name!r} has fewer than {n_steps} samples")
        ctrl = None
        if self._controller_cfg is not None:
            h = self.step
            controller, plant, reference = self._controller_cfg
            if abs(getattr(controller, "Ts", h) - h) > 1e-12 * h:
                raise ValueError(f"the controller samples at Ts = {controller.Ts} s, the master steps at {h} s")
            measured = [self._index(f"{plant}.{n}", "controller") for n in Measurement._fields]
            outs = [self._index(f"controller.{n}", "controller") for n in ControlOutput._fields]
            ctrl = ControllerBlock(controller, measured, as_chunks(reference), outs)
            if ctrl.reference(n_steps - 1, n_steps).shape[-1] != 1:
                raise ValueError("the reference is shorter than the run")
            try:
                controller.reset()
            except Exception as exc:
                raise controller_error(controller, None, 0, f"{type(exc).__name__}: {exc}") from exc
        return System(list(self.slaves), inputs, outputs, [self._index(n, "source") for n in self._sources], ctrl,
                      len(self.signals), self.start_time, self.step, self.nanosecond_grid,
                      typed=any(getattr(s, "typed", False) for s in self.slaves))

    def stepper(self, system: System, bus: list[float]) -> Stepper:
        """The stepper of the run: the C kernel's when :meth:`uses_native`, else the reference loop."""
        names = [s.name for s in self.slaves]
        plan = step_plan(self.order, len(system.slaves), self._order(), [names.index(n) for n in self.again])
        if self.uses_native():
            return KernelStepper(system, plan, bus, CHUNK, compiled_controller=self.compiled_controller,
                                 timing=self.timing)
        return PythonStepper(system, plan, bus)

    def _drive(self, stepper: Stepper, system: System, n_steps: int, observers: Sequence[Observer],
               progress: Callable[[int], None] | None, stop: StopSignals) -> int:
        """The macro steps, a chunk of ``CHUNK`` at a time: the sources' and the reference's
        samples for the chunk computed (so memory does not grow with the run length), the stepper
        run on them, its rows handed to the observers; then the error that stopped it, if any."""
        events = self._events

        def between(k: int) -> Exception | None:  # after step k, for a stepper that stops between steps
            if events and (alarm := self._alarm()) is not None:
                return self._alarm_error(alarm, k + 1)
            if stop.signal is not None and k + 1 < n_steps:
                return _interrupted(stop, k + 1, n_steps)
            return None

        sources = list(self._sources.values())
        ctrl = system.control
        for k0 in range(0, n_steps, CHUNK):
            k1 = min(k0 + CHUNK, n_steps)
            reference = ctrl.reference(k0, k1) if ctrl is not None else None
            rows, failure = stepper.run_chunk(k0, k1, [v(k0, k1) for v in sources], reference, between)
            if failure is None and events and (alarm := self._alarm()) is not None:
                # a chunk run in one call: its steps up to the message, from the message's time
                rows = rows[: self._steps_until(alarm, k0, len(rows))]
                failure = self._alarm_error(alarm, k0 + len(rows))
            for obs in observers:
                obs.observe_rows(rows, system.n_bus)
            if failure is not None:
                raise failure
            if stop.signal is not None and k1 < n_steps:
                raise _interrupted(stop, k1, n_steps)
            if progress is not None:
                progress(k1)
        return n_steps

    def _initialize(self, system: System, parameters: dict[str, dict[str, float]], bus: list[float]) -> None:
        """Every slave set up at ``t0`` with its parameters, its outputs on the bus; with
        :attr:`exchange_in_initialization`, the connections exchanged in initialisation mode; with
        :attr:`settle`, each slave in order given its inputs and asked its outputs once."""
        t0, inputs = self.start_time, system.inputs
        if self.exchange_in_initialization:
            self._initialize_exchanging(t0, parameters, inputs, bus)
        else:
            for slave in self.slaves:
                slave.setup(t0, parameters.get(slave.name, {}))
                self._read_outputs(slave, bus)
        if self.settle:
            for i in self._order():
                self.slaves[i].set_inputs([bus[j] for j in inputs[i]])
                self._read_outputs(self.slaves[i], bus)

    def _read_outputs(self, slave: Slave, bus: list[float]) -> None:
        if not slave.outputs:
            return
        first = self.signals.index(f"{slave.name}.{slave.outputs[0]}")
        bus[first:first + len(slave.outputs)] = slave.get_outputs()

    def _initialize_exchanging(self, t0: float, parameters: dict[str, dict[str, float]], inputs: list[list[int]],
                               bus: list[float]) -> None:
        """Initialise with the connections exchanged in initialisation mode (see
        :attr:`exchange_in_initialization`). ``len(self.slaves)`` passes in order reach the fixed
        point of any system whose direct feedthrough chains are shorter than that, whatever the
        order (libcosim makes as many Jacobi iterations, which reach the same point)."""
        for slave in self.slaves:
            if not hasattr(slave, "enter_initialization"):
                raise ValueError(f"exchange_in_initialization: the slave {slave.name!r} has no initialisation mode")
        for slave in self.slaves:
            slave.enter_initialization(t0, parameters.get(slave.name, {}))
            self._read_outputs(slave, bus)
        for _ in self.slaves:
            for i in self._order():
                self.slaves[i].set_inputs([bus[j] for j in inputs[i]])
                self._read_outputs(self.slaves[i], bus)
        for slave in self.slaves:
            slave.exit_initialization()
            self._read_outputs(slave, bus)

    def messages(self) -> list[dict]:
        """The messages of status warning or worse the slaves logged in the last run (each once,
        see :class:`~cosim.execution.slaves.SlaveLog`)."""
        out = []
        for slave in self.slaves:
            log = getattr(slave, "log", None)
            if log is not None:
                out += log.messages()
        return out

    def _alarm(self) -> tuple[str, int, float | None, str] | None:
        """The first of the messages logged since the last look that stops the run (an error, or
        a domain warning under ``on_out_of_domain: fail``), or ``None``; the others are only
        listed with the results."""
        events = list(self._events)
        self._events.clear()
        for event in events:
            _, status, _, text = event
            if status >= FMI2_ERROR or (self.on_out_of_domain == "fail" and text.startswith(DOMAIN_PREFIX)):
                return event
        return None

    def _alarm_error(self, alarm: tuple[str, int, float | None, str], steps_done: int) -> SlaveError:
        slave, status, _, text = alarm
        why = " (master.on_out_of_domain: fail)" if status < FMI2_ERROR else ""
        exc = SlaveError(f"{slave}: {text}{why}")
        exc.steps_done = steps_done  # type: ignore[attr-defined]
        return exc

    def _steps_until(self, alarm: tuple[str, int, float | None, str], k0: int, ran: int) -> int:
        """How many of a chunk's ``ran`` steps (from step ``k0``) the C kernel made up to the
        message ``alarm``, from its time (the end of the step that logged it); all without one."""
        time = alarm[2]
        if time is None:
            return ran
        return min(ran, max(0, round((time - self.start_time) / self.step) - k0))

    def uses_native(self, observers: Sequence[Observer] = ()) -> bool:
        """Whether :meth:`run` takes the C kernel's stepper: asked for, every slave a
        :class:`~cosim.execution.slaves.DirectFMUSlave`, and no slave fed by a controller output
        other than ``controller.u``. Otherwise the reference loop, which does the same steps, runs.
        (``observers``: unused, every observer takes blocks of rows.)"""
        return (
            self.native
            and bool(self.slaves)
            and all(isinstance(s, DirectFMUSlave) for s in self.slaves)
            and all(src == "controller.u" or not src.startswith("controller.") for src, _ in self._connections)
        )
