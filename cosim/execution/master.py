"""The co-simulation master: slaves, a sampled controller, sources and named connections.

The master owns a *bus*: one float per signal, named ``block.variable`` (``bench.y``,
``load_pid.u_load``, ``controller.u``, ``F_ref``). Connections copy a bus signal into a slave input
before the slave steps. Time is ``t_k = t0 + k*h`` from the integer step counter ``k`` (or, with
:attr:`Master.nanosecond_grid`, libcosim's whole nanoseconds).

One macro step ``k`` (docs/model.md §5), for the slaves in the order they were added:

Gauss-Seidel (default)
    1. the controller reads its measurements from the bus (the slaves' outputs at ``t_k``) and
       the sources at ``t_k``; its command is held over ``[t_k, t_{k+1})`` (zero-order hold);
    2. each slave in turn takes its inputs from the bus, as it is at that moment, steps to
       ``t_{k+1}`` and writes its outputs back: a slave later in the order sees the outputs an
       earlier one produced in this step (the bench sees ``u_load(t_{k+1})``).
Jacobi
    1. as above;
    2. each slave takes its inputs from the bus and writes its outputs at ``t_k`` (direct
       feedthrough resolved in order); then every slave steps; then every slave writes its
       outputs at ``t_{k+1}``: every slave sees values at ``t_k`` only (the bench sees
       ``u_load(t_k)``).

Observers are called once per macro step, after it, with the bus as it was at ``t_k`` (after the
controller), the controller's output and the inputs each slave was given for the step.

A slave's log message of status error or worse stops the run (:class:`SlaveError`, the message
its reason), as does a warning that the bench left the operating domain when
:attr:`Master.on_out_of_domain` is ``"fail"``; the run's steps up to that message are kept.
SIGINT and SIGTERM stop the run at the next step (:class:`Interrupted`).
"""

from __future__ import annotations

import contextlib
import numbers
import reprlib
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from operator import itemgetter
from typing import Literal, Protocol

import numpy as np

from controller.base import Controller, ControlOutput, Measurement, Reference
from controller.reference import Chunks, as_chunks

from .recorder import CHUNK
from .signals import StopSignals
from .slaves import DOMAIN_PREFIX, FMI2_ERROR, Slave, SlaveError

Order = Literal["gauss-seidel", "jacobi"]


class Observer(Protocol):
    """Receives every macro step; see the module docstring for what it is given."""

    def observe(self, k: int, bus_k: list[float], control: ControlOutput, applied: list[list[float]]) -> None: ...


class Interrupted(RuntimeError):
    """The run was stopped by the user (Ctrl-C or SIGTERM) at a macro step."""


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
_ALL_FLOATS = (float,) * len(ControlOutput._fields)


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
class _ControllerBlock:
    controller: Controller
    measured: list[int]  # bus indices of y, v, a, p_P, p_N
    reference: Chunks  # (4, n) per chunk: y_ref and its derivatives at t_k
    outputs: list[int]  # bus indices of controller.u, sigma, ...


@dataclass
class Master:
    """Steps the slaves and the controller; see the module docstring for the order."""

    step: float
    order: Order = "gauss-seidel"
    start_time: float = 0.0
    native: bool = True  # use the C stepping kernel when every slave and observer allows it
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
    #: outputs once (the start values resolved as far as the order allows; no slave steps)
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
    #: the bus after the last macro step of the last run (the signals at ``t_N``)
    final_bus: list[float] = field(default_factory=list)
    slaves: list[Slave] = field(default_factory=list)
    signals: list[str] = field(default_factory=list)
    _connections: list[tuple[str, str]] = field(default_factory=list)
    _sources: dict[str, Chunks] = field(default_factory=dict)
    _controller: _ControllerBlock | None = None
    _controller_cfg: tuple[Controller, str, Callable[[int], np.ndarray] | np.ndarray] | None = None
    #: (slave, status, time, text) of each message of status warning or worse, as it is logged
    _events: list[tuple[str, int, float | None, str]] = field(default_factory=list)

    def __post_init__(self) -> None:
        if self.order not in ("gauss-seidel", "jacobi"):
            raise ValueError(f"order must be 'gauss-seidel' or 'jacobi', not {self.order!r}")
        if not self.step > 0:
            raise ValueError(f"the macro step must be > 0 (got {self.step})")

    # -- building the system -------------------------------------------------------------------
    def add_slave(self, slave: Slave) -> None:
        if any(s.name == slave.name for s in self.slaves):
            raise ValueError(f"a slave named {slave.name!r} exists already")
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

    def _plans(self) -> list[list[int]]:
        """For each slave, the bus index feeding each of its inputs."""
        plans: list[list[int]] = []
        wired = {}
        for source, target in self._connections:
            wired[target] = self._index(source, f"connect({source!r}, {target!r})")
        for slave in self.slaves:
            plan = []
            for inp in slave.inputs:
                key = f"{slave.name}.{inp}"
                if key not in wired:
                    raise ValueError(f"input {key} is not connected")
                plan.append(wired[key])
            plans.append(plan)
        known_inputs = {f"{s.name}.{i}" for s in self.slaves for i in s.inputs}
        for target in wired:
            if target not in known_inputs:
                raise ValueError(f"connect(..., {target!r}): no such slave input")
        return plans

    def run(
        self,
        n_steps: int,
        parameters: dict[str, dict[str, float]] | None = None,
        observers: Sequence[Observer] = (),
        progress: Callable[[int], None] | None = None,
        stop: StopSignals | None = None,
    ) -> int:
        """Set the slaves up, run ``n_steps`` macro steps, terminate; return the steps done.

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
        plans = self._plans()
        h, t0 = self.step, self.start_time
        bus = [0.0] * len(self.signals)
        src = [(self._index(n, "source"), v) for n, v in self._sources.items()]
        for name, v in self._sources.items():
            if v(n_steps - 1, n_steps).shape[-1] != 1:
                raise ValueError(f"the source {name!r} has fewer than {n_steps} samples")
        ctrl = None
        if self._controller_cfg is not None:
            controller, plant, reference = self._controller_cfg
            if abs(getattr(controller, "Ts", h) - h) > 1e-12 * h:
                raise ValueError(f"the controller samples at Ts = {controller.Ts} s, the master steps at {h} s")
            measured = [self._index(f"{plant}.{n}", "controller") for n in Measurement._fields]
            outputs = [self._index(f"controller.{n}", "controller") for n in ControlOutput._fields]
            ctrl = _ControllerBlock(controller, measured, as_chunks(reference), outputs)
            if ctrl.reference(n_steps - 1, n_steps).shape[-1] != 1:
                raise ValueError("the reference is shorter than the run")
            try:
                controller.reset()
            except Exception as exc:
                raise controller_error(controller, None, 0, f"{type(exc).__name__}: {exc}") from exc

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
            if self.exchange_in_initialization:
                self._initialize_exchanging(t0, parameters, plans, bus)
            else:
                for slave in self.slaves:
                    slave.setup(t0, parameters.get(slave.name, {}))
                    self._read_outputs(slave, bus)
            if self.settle:
                for slave, plan in zip(self.slaves, plans):
                    slave.set_inputs([bus[i] for i in plan])
                    self._read_outputs(slave, bus)
            alarm = self._alarm()
            if alarm is not None:  # an error or domain warning at initialisation
                raise self._alarm_error(alarm, 0)
            if stop.signal is not None:  # a signal before the first step
                exc = Interrupted(f"interrupted by {stop.name} before the first step")
                exc.steps_done = 0  # type: ignore[attr-defined]
                raise exc
            loop = self._loop_native if self.uses_native(observers) else self._loop
            try:
                k = loop(n_steps, bus, plans, src, ctrl, observers, progress, stop)
            finally:
                self.final_bus = list(bus)
        except SlaveError as exc:
            if not hasattr(exc, "steps_done"):  # failed in setup, before any step
                exc.steps_done = 0  # type: ignore[attr-defined]
            raise
        finally:
            own.close()
            for slave in self.slaves:
                slave.terminate()
                log = getattr(slave, "log", None)
                if log is not None:
                    log.listener = None
        return k

    def _times(self) -> Callable[[int], tuple[float, float]]:
        """``k -> (t_k, size of step k)`` on the run's time grid (see :attr:`nanosecond_grid`)."""
        h, t0 = self.step, self.start_time
        if not self.nanosecond_grid:
            return lambda k: (t0 + k * h, h)
        t0_ns, h_ns = round(t0 * 1e9), round(h * 1e9)
        return lambda k: ((t0_ns + k * h_ns) / 1e9, (t0_ns + (k + 1) * h_ns) / 1e9 - (t0_ns + k * h_ns) / 1e9)

    def _read_outputs(self, slave: Slave, bus: list[float]) -> None:
        if not slave.outputs:
            return
        first = self.signals.index(f"{slave.name}.{slave.outputs[0]}")
        bus[first:first + len(slave.outputs)] = slave.get_outputs()

    def _initialize_exchanging(self, t0: float, parameters: dict[str, dict[str, float]], plans: list[list[int]],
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
            for slave, plan in zip(self.slaves, plans):
                slave.set_inputs([bus[i] for i in plan])
                self._read_outputs(slave, bus)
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
        """Whether :meth:`run` takes the C kernel: asked for, every slave a
        :class:`~cosim.execution.slaves.DirectFMUSlave`, every observer able to take blocks of rows, and no
        slave fed by a controller output other than ``controller.u``. Otherwise the Python loop,
        which does the same steps, runs."""
        from .slaves import DirectFMUSlave

        return (
            self.native
            and bool(self.slaves)
            and all(isinstance(s, DirectFMUSlave) for s in self.slaves)
            and all(hasattr(o, "observe_rows") for o in observers)
            and all(src == "controller.u" or not src.startswith("controller.") for src, _ in self._connections)
        )

    def _loop(self, n_steps, bus, plans, src, ctrl, observers, progress, stop) -> int:
        """The macro steps. Each slave's outputs (and the controller's) sit contiguously on the bus,
        so they are written with one slice assignment; inputs are gathered with ``itemgetter``.
        Reference rows and sources are converted to Python floats one chunk at a time, so memory
        does not grow with the run length."""
        h, t0 = self.step, self.start_time
        grid, times = self.nanosecond_grid, self._times()
        jacobi = self.order == "jacobi"
        stepping = []
        for slave, plan in zip(self.slaves, plans):
            first = self.signals.index(f"{slave.name}.{slave.outputs[0]}")
            if len(plan) > 1:
                gather = itemgetter(*plan)
            elif plan:
                gather = lambda b, i=plan[0]: (b[i],)  # noqa: E731 - itemgetter of one index returns no tuple
            else:
                gather = lambda b: ()  # noqa: E731

            stepping.append((slave, gather, first, first + len(slave.outputs)))
        if ctrl is not None:
            measure = itemgetter(*ctrl.measured)
            c0 = ctrl.outputs[0]
            c1 = c0 + len(ctrl.outputs)
            control_step = ctrl.controller.step
        nan_output = ControlOutput(float("nan"))
        events = self._events
        chunk = CHUNK
        k = 0
        try:
            for k0 in range(0, n_steps, chunk):
                k1 = min(k0 + chunk, n_steps)
                ref_rows = ctrl.reference(k0, k1).T.tolist() if ctrl is not None else None
                src_rows = [(i, v(k0, k1).tolist()) for i, v in src]
                for k in range(k0, k1):
                    if grid:
                        t, h = times(k)
                    else:
                        t = t0 + k * h
                    for i, values in src_rows:
                        bus[i] = values[k - k0]
                    if ctrl is not None:
                        try:
                            out = control_step(t, Measurement._make(measure(bus)), Reference._make(ref_rows[k - k0]))
                        except Exception as exc:  # a user controller's error: the steps before it are kept
                            raise controller_error(ctrl.controller, t, k, f"{type(exc).__name__}: {exc}") from exc
                        # the usual output (every field a float) is taken without bad_output's
                        # per-field checks, which cost more than the rest of this step's Python
                        usual = type(out) is ControlOutput and tuple(map(type, out)) == _ALL_FLOATS
                        if not usual and (why := bad_output(out)) is not None:
                            raise controller_error(ctrl.controller, t, k, why)
                        bus[c0:c1] = out
                    else:
                        out = nan_output
                    bus_k = bus[:]
                    applied = []
                    if jacobi:
                        for slave, gather, o0, o1 in stepping:
                            values = gather(bus)
                            slave.set_inputs(values)
                            applied.append(values)
                            bus[o0:o1] = slave.get_outputs()
                        bus_k = bus[:]
                        for slave, _, _, _ in stepping:
                            slave.do_step(t, h)
                        for slave, _, o0, o1 in stepping:
                            bus[o0:o1] = slave.get_outputs()
                    else:
                        for slave, gather, o0, o1 in stepping:
                            values = gather(bus)
                            slave.set_inputs(values)
                            applied.append(values)
                            slave.do_step(t, h)
                            bus[o0:o1] = slave.get_outputs()
                    for obs in observers:
                        obs.observe(k, bus_k, out, applied)
                    if events and (alarm := self._alarm()) is not None:
                        raise self._alarm_error(alarm, k + 1)
                    if stop.signal is not None and k + 1 < n_steps:
                        raise Interrupted(f"interrupted by {stop.name} after {k + 1} of {n_steps} steps")
                if progress is not None:
                    progress(k1)
            k = n_steps
        except Interrupted as exc:
            exc.steps_done = k + 1  # type: ignore[attr-defined]
            raise
        except SlaveError as exc:
            if not hasattr(exc, "steps_done"):
                exc.steps_done = k  # type: ignore[attr-defined]
            raise
        return k

    def _loop_native(self, n_steps, bus_list, plans, src, ctrl, observers, progress, stop) -> int:
        """The same macro steps as :meth:`_loop`, the slaves' part done by the C kernel.

        :class:`~cosim.execution.kernel.Kernel` copies the sources onto the bus, gathers the inputs, calls
        the FMUs in the same order with the same values, writes their outputs on the bus and
        records each row (bus at ``t_k``, then the inputs given). Observers receive the rows one
        chunk at a time through ``observe_rows(rows, n_bus)``.

        If the controller has a compiled twin (``Controller.native()``, bit-identical to its
        ``step``) and :attr:`compiled_controller` is set, the kernel calls it too and runs a whole
        chunk in one call (:meth:`_chunks_compiled`). Otherwise Python calls the controller at
        each step: only the controller outputs wired to a slave (the command) go onto the C bus
        each step; the others are written into the recorded rows once per chunk.
        """
        from .kernel import Kernel

        h, t0 = self.step, self.start_time
        first = [self.signals.index(f"{s.name}.{s.outputs[0]}") for s in self.slaves]
        grid = (round(t0 * 1e9), round(h * 1e9)) if self.nanosecond_grid else None
        kernel = Kernel(self.slaves, plans, first, len(bus_list), t0, h, self.order == "jacobi", CHUNK,
                        sources=[i for i, _ in src], nanosecond_grid=grid)
        bus = kernel.bus
        bus[:] = bus_list
        twin = self._compiled_twin(ctrl)
        kernel.set_timing(self.timing)
        if twin is not None:
            kernel.set_controller(twin, ctrl.measured, ctrl.outputs[0])
        try:
            if twin is not None or ctrl is None:
                return self._chunks_compiled(kernel, n_steps, src, ctrl, observers, progress, stop)
            return self._steps_python_controller(kernel, n_steps, src, ctrl, observers, progress, stop)
        finally:
            bus_list[:] = bus[:]  # the caller's bus: the signals after the last step
            if twin is not None:
                twin.write_back()
            if self.timing:  # the parts the kernel called: the slaves, and the controller if compiled
                names = ["controller", *(s.name for s in self.slaves)]
                self.timings = {n: ns * 1e-9 for i, (n, ns) in enumerate(zip(names, kernel.ns)) if i > 0 or twin}

    def _compiled_twin(self, ctrl):
        """The controller's compiled twin, if asked for and it has one. One that cannot be built
        (no compiler, a compile error) leaves the controller to Python, with a warning."""
        native = getattr(ctrl.controller, "native", None) if ctrl is not None else None
        if not self.compiled_controller or native is None:
            return None
        from fmu_plant.build import BuildError

        try:
            return native()
        except BuildError as exc:
            warnings.warn(f"the controller runs in Python: {exc}", RuntimeWarning, stacklevel=3)
            return None

    def _kernel_failure(self, kernel, status: int, k: int) -> Exception:
        """The error of a kernel call that failed at step ``k``: a :class:`SlaveError` naming the
        slave and its FMI call, with ``steps_done = k``, or a ``RuntimeError`` if the compiled
        controller stopped the run."""
        index, what = kernel.failure()
        t = self.start_time + k * self.step
        if index < 0:
            return RuntimeError(f"{what} failed with status {status} at t = {t:.9g} s")
        slave = self.slaves[index]
        exc = SlaveError(f"{slave.name}: {what} failed at t = {t:.9g} s{slave._last_message()}")
        exc.steps_done = k  # type: ignore[attr-defined]
        return exc

    def _steps_python_controller(self, kernel, n_steps, src, ctrl, observers, progress, stop) -> int:
        """The macro steps with the controller called from Python: one kernel call per step."""
        h, t0 = self.step, self.start_time
        grid, times = self.nanosecond_grid, self._times()
        bus = kernel.bus
        call, context = kernel.call, kernel.context
        controls: list[ControlOutput] = []
        measure = itemgetter(*ctrl.measured)
        c0 = ctrl.outputs[0]
        c1 = c0 + len(ctrl.outputs)
        control_step = ctrl.controller.step

        def hand_over(n_rows: int) -> None:
            if n_rows:
                try:
                    kernel.rows[:n_rows, c0:c1] = controls[:n_rows]
                except (TypeError, ValueError):  # a field that is not a number: keep the rows before it
                    found = next(((j, why) for j, out in enumerate(controls) if (why := bad_output(out))), None)
                    if found is None:
                        raise
                    j, why = found
                    hand_over(j)
                    raise controller_error(ctrl.controller, t0 + (k0 + j) * h, k0 + j, why) from None
            for obs in observers:
                obs.observe_rows(kernel.rows[:n_rows], kernel.n_bus)
            controls.clear()

        make_reference = Reference._make
        make_measurement = Measurement._make
        events = self._events
        for k0 in range(0, n_steps, CHUNK):
            k1 = min(k0 + CHUNK, n_steps)
            ref_rows = ctrl.reference(k0, k1).T.tolist()
            kernel.load_chunk([v(k0, k1) for _, v in src], k0, k1)
            for k in range(k0, k1):
                t = times(k)[0] if grid else t0 + k * h
                try:
                    out = control_step(t, make_measurement(measure(bus)), make_reference(ref_rows[k - k0]))
                except Exception as exc:  # a user controller's error: the steps before it are kept
                    hand_over(k - k0)
                    raise controller_error(ctrl.controller, t, k, f"{type(exc).__name__}: {exc}") from exc
                # the command is checked here, the other fields when the chunk's rows are written
                fast = type(out) is ControlOutput and type(out[0]) is float
                if not fast and (why := bad_output(out)) is not None:
                    hand_over(k - k0)
                    raise controller_error(ctrl.controller, t, k, why)
                bus[c0] = out[0]
                controls.append(out)
                status = call(context, k - k0)
                if status:
                    controls.pop()
                    hand_over(k - k0)
                    raise self._kernel_failure(kernel, status, k)
                if events and (alarm := self._alarm()) is not None:
                    hand_over(k - k0 + 1)
                    raise self._alarm_error(alarm, k + 1)
                if stop.signal is not None and k + 1 < n_steps:
                    hand_over(k - k0 + 1)
                    exc = Interrupted(f"interrupted by {stop.name} after {k + 1} of {n_steps} steps")
                    exc.steps_done = k + 1  # type: ignore[attr-defined]
                    raise exc
            hand_over(k1 - k0)
            if progress is not None:
                progress(k1)
        return n_steps

    def _chunks_compiled(self, kernel, n_steps, src, ctrl, observers, progress, stop) -> int:
        """The macro steps with the controller compiled (or absent): one kernel call per chunk.

        A stop signal is honoured at the end of the chunk it arrives in (10 000 steps, a few
        hundredths of a second)."""
        for k0 in range(0, n_steps, CHUNK):
            k1 = min(k0 + CHUNK, n_steps)
            kernel.load_chunk([v(k0, k1) for _, v in src], k0, k1,
                              reference=ctrl.reference(k0, k1) if ctrl is not None else None)
            status, done = kernel.run_chunk(k1 - k0)
            alarm = self._alarm() if self._events else None
            if alarm is not None and not status:
                done = self._steps_until(alarm, k0, done)
            for obs in observers:
                obs.observe_rows(kernel.rows[:done], kernel.n_bus)
            if status:
                raise self._kernel_failure(kernel, status, k0 + done)
            if alarm is not None:
                raise self._alarm_error(alarm, k0 + done)
            if stop.signal is not None and k1 < n_steps:
                exc = Interrupted(f"interrupted by {stop.name} after {k1} of {n_steps} steps")
                exc.steps_done = k1  # type: ignore[attr-defined]
                raise exc
            if progress is not None:
                progress(k1)
        return n_steps
