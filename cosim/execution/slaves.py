"""Co-simulation slaves behind one small protocol: FMUs through FMPy, and plain-Python slaves.

Call order (the master keeps it; a slave may rely on it):

1. ``setup(start_time, parameters)`` once: instantiate, set parameters, initialise. An FMU slave
   offers its two halves too, ``enter_initialization`` and ``exit_initialization``, between which
   ``set_inputs`` and ``get_outputs`` act in initialisation mode.
2. Every macro step ``k``: ``set_inputs(values)`` (in the order of ``inputs``), possibly
   ``get_outputs()`` (then at ``t_k``, reflecting the inputs just set: direct feedthrough),
   ``do_step(t_k, h)``, then ``get_outputs()`` at ``t_{k+1}``.
3. ``terminate()`` once, also after a failure; it frees what ``setup`` acquired (a reusable
   FMU slave keeps its instance for the next ``setup``; ``close()`` frees it).

Every failure of a slave is raised as :class:`SlaveError`, naming the slave.

A slave may keep a :class:`SlaveLog` as its ``log``: what it logged of status warning or worse.
The master lists those messages with the run's results and stops the run on an error, or on a
warning that the bench left its operating domain when asked to (docs/model.md §2.2).
"""

from __future__ import annotations

import atexit
import functools
import itertools
import math
import os
import re
import shutil
import tempfile
import weakref
from collections.abc import Callable, Mapping, Sequence
from ctypes import byref, c_double, c_int, c_size_t, c_uint, c_void_p
from multiprocessing import util
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.logging import addLoggerProxy

from .calls import (
    DO_STEP,
    ENTER_INIT,
    EXIT_INIT,
    FREE,
    GET_REAL,
    INSTANTIATE,
    PARAMETERS,
    RECORD,
    RESET,
    SET_REAL,
    SETUP,
    TERMINATE,
)


class SlaveError(RuntimeError):
    """A slave refused a call or failed a step; ``str()`` names the slave and the time."""


class SlaveTerminated(Exception):
    """A slave ended the simulation itself: its ``fmi2DoStep`` returned ``fmi2Discard`` and
    ``fmi2GetBooleanStatus(fmi2Terminated)`` is true (FMI 2.0 §4.2.3). Not a failure. ``completed``:
    its ``fmi2LastSuccessfulTime`` is the step's end ``t + h`` (it computed the step, then ended, as
    the Reference FMUs' Stair does); then every other slave completes the step too and the run ends
    at ``t + h``; else it ends at ``t``, the communication point the step started from. The stepper
    sets ``steps_done``, ``time`` and ``final_bus`` (the bus at that time)."""

    def __init__(self, slave: str, time: float, completed: bool = False) -> None:
        super().__init__(f"{slave} ended the simulation (fmi2Terminated) in the step from t = {time:.9g} s")
        self.slave, self.time, self.completed = slave, time, completed
        self.steps_done = 0
        self.final_bus: list | None = None


#: fmi2Status fmi2Discard, and fmi2StatusKind fmi2Terminated
FMI2_DISCARD, FMI2_TERMINATED = 2, 3
#: fmi2StatusKind of fmi2GetRealStatus
FMI2_LAST_SUCCESSFUL_TIME = 2


#: How the bench FMU's messages begin when its state leaves the paper's operating domain (logged
#: with status fmi2Warning) and the model's validity (fmi2Error), docs/model.md §2.2.
DOMAIN_PREFIX = "operating domain left: "
VALIDITY_PREFIX = "model validity left: "
#: fmi2Status by value
STATUS_NAMES = ("ok", "warning", "discard", "error", "fatal", "pending")
FMI2_WARNING, FMI2_ERROR = 1, 3
_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_AT_TIME = re.compile(rf"\bat t = ({_NUMBER}) s\b")
_NUMBERS = re.compile(_NUMBER)


class SlaveLog:
    """The messages of status warning or worse one slave logged during a run.

    Each message is kept once: messages that differ only in their numbers (the time
    ``at t = ... s``, a value) count as one, with the first one's text and time and a count; at
    most ``MAX_MESSAGES`` different ones, then only counted. ``listener``, when set (by the
    master), receives ``(slave, status, time, text)`` of each such message as it comes, so that
    the master can stop the run at once.
    """

    MAX_MESSAGES = 100

    def __init__(self, slave: str) -> None:
        self.slave = slave
        self.listener: list[tuple[str, int, float | None, str]] | None = None
        self.clear()

    def clear(self) -> None:
        """Forget the messages (a new run begins); the listener stays."""
        self.last = ""  # the last message of any status
        self.last_error = ""  # the last of status error or worse
        self.dropped = 0
        self._messages: dict[tuple[int, str], dict[str, Any]] = {}

    def add(self, status: int, text: str) -> None:
        self.last = text
        if status < FMI2_WARNING:
            return
        if status >= FMI2_ERROR:
            self.last_error = text
        at = _AT_TIME.search(text)
        time = float(at.group(1)) if at else None
        key = (status, _NUMBERS.sub("#", text))
        entry = self._messages.get(key)
        if entry is not None:
            entry["count"] += 1
        elif len(self._messages) < self.MAX_MESSAGES:
            name = STATUS_NAMES[status] if status < len(STATUS_NAMES) else str(status)
            self._messages[key] = {"slave": self.slave, "status": name, "time": time, "message": text, "count": 1}
        else:
            self.dropped += 1
        if self.listener is not None:
            self.listener.append((self.slave, status, time, text))

    def messages(self) -> list[dict[str, Any]]:
        """The messages kept, in the order they first came."""
        return [dict(m) for m in self._messages.values()]

    def why(self) -> str:
        """`` (the message)`` that explains a failure: the last error, else the last message."""
        text = self.last_error or self.last
        return f" ({text})" if text else ""


@runtime_checkable
class Slave(Protocol):
    """What the master needs of a slave (see the module docstring for the call order)."""

    name: str
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]

    def setup(self, start_time: float, parameters: Mapping[str, float]) -> None: ...

    def set_inputs(self, values: Sequence[float]) -> None: ...

    def do_step(self, t: float, h: float) -> None: ...

    def get_outputs(self) -> list[float]: ...

    def terminate(self) -> None: ...


#: The causalities whose start value a binding may set before initialisation (FMI 2.0 allows
#: fmi2Set* on parameters and inputs in the instantiated state).
BINDABLE = ("parameter", "input")


def _set(fmu: FMU2Slave, var: Any, value: Any) -> None:
    """Set ``var`` (of any FMI 2.0 type) to ``value`` through FMPy; a value of the wrong kind is a
    ``ValueError`` naming it."""
    vr = [var.valueReference]
    if var.type == "Real":
        fmu.setReal(vr, [float(value)])
    elif var.type in ("Integer", "Enumeration"):
        if isinstance(value, float) and not value.is_integer():
            raise ValueError(f"{var.name}: {value!r} is not an integer")
        fmu.setInteger(vr, [int(value)])
    elif var.type == "Boolean":
        fmu.setBoolean(vr, [bool(value)])
    elif var.type == "String":
        fmu.setString(vr, [str(value)])
    else:
        raise ValueError(f"{var.name}: variables of type {var.type} cannot be set")


class FMUSlave:
    """An FMI 2.0 Co-Simulation FMU driven through FMPy's ``FMU2Slave``.

    ``inputs`` and ``outputs`` select and order the variables the master exchanges (default: all
    inputs and outputs of the model description; locals may be named as outputs too).

    ``reuse``: keep the FMU instance from one run to the next. ``terminate()`` then ends a run with
    ``fmi2Terminate`` only, and the next ``setup()`` starts from ``fmi2Reset`` (which returns the
    instance to its just-instantiated state, every variable at its start value) instead of
    unzipping, loading and instantiating the FMU again; :meth:`close` frees the instance. A run on
    a reset instance gives the same bits as a run on a fresh one (``tests/cosim/test_cluster.py``).
    """

    def __init__(
        self,
        path: str | Path,
        name: str,
        inputs: Sequence[str] | None = None,
        outputs: Sequence[str] | None = None,
        logger: Callable[[str], None] | None = None,
        reuse: bool = False,
    ) -> None:
        self.path = Path(path)
        self.name = name
        if not self.path.exists():
            raise SlaveError(f"{name}: no FMU at {self.path} (build it with 'cosim build-fmu')")
        self.description = read_model_description(str(self.path))
        self._vars = {v.name: v for v in self.description.modelVariables}
        self.inputs = tuple(inputs) if inputs is not None else tuple(
            v.name for v in self.description.modelVariables if v.causality == "input"
        )
        self.outputs = tuple(outputs) if outputs is not None else tuple(
            v.name for v in self.description.modelVariables if v.causality == "output"
        )
        for n in self.inputs + self.outputs:
            if n not in self._vars:
                raise SlaveError(f"{name}: the FMU has no variable {n!r}")
        self._in_vr = [self._vars[n].valueReference for n in self.inputs]
        self._out_vr = [self._vars[n].valueReference for n in self.outputs]
        self._logger = logger
        self.reuse = reuse
        self._fmu = None
        self._unzipdir: str | None = None
        self.log = SlaveLog(name)
        #: its place among the master's slaves, for the record of the call under way (calls.py)
        self.index = -1

    def _log(self, status: int, message: bytes | str) -> None:
        # Called by the FMU, through FMPy's proxy and the dispatcher, from any FMI call, the C kernel's included.
        text = message.decode(errors="replace") if isinstance(message, bytes) else str(message)
        self.log.add(status, text)
        if self._logger is not None:
            self._logger(f"{self.name}: {text}")

    def setup(self, start_time: float, parameters: Mapping[str, float]) -> None:
        self.enter_initialization(start_time, parameters)
        self.exit_initialization()

    def enter_initialization(self, start_time: float, parameters: Mapping[str, float]) -> None:
        """The first half of :meth:`setup`: instantiate, set the parameters, enter initialisation
        mode. Until :meth:`exit_initialization`, ``set_inputs`` and ``get_outputs`` act on the
        FMU in initialisation mode (the master's ``exchange_in_initialization``)."""
        if not self._reset():
            self._instantiate()
        fmu = self._fmu
        try:
            RECORD.enter(self.index, SETUP)
            fmu.setupExperiment(startTime=start_time)
            RECORD.enter(self.index, PARAMETERS)
            for key, value in parameters.items():
                var = self._vars.get(key)
                if var is None or var.causality not in BINDABLE:
                    raise SlaveError(f"{self.name}: the FMU has no parameter or input {key!r}")
                _set(fmu, var, value)
            RECORD.enter(self.index, ENTER_INIT)
            fmu.enterInitializationMode()
        except SlaveError:
            raise
        except ValueError as exc:
            raise SlaveError(f"{self.name}: {exc}") from None
        except Exception as exc:
            raise SlaveError(f"{self.name}: initialisation failed: {self._why(exc)}") from None
        finally:
            RECORD.left()

    def exit_initialization(self) -> None:
        """The second half of :meth:`setup`: ``fmi2ExitInitializationMode``."""
        try:
            RECORD.enter(self.index, EXIT_INIT)
            self._fmu.exitInitializationMode()
        except Exception as exc:
            raise SlaveError(f"{self.name}: initialisation failed: {self._why(exc)}") from None
        finally:
            RECORD.left()

    def _reset(self) -> bool:
        """Bring a kept instance back to its instantiated state; ``False`` when there is none
        (or it refused the reset and was freed)."""
        if self._fmu is None:
            return False
        self.log.clear()
        try:
            RECORD.enter(self.index, RESET)
            self._fmu.reset()
        except Exception:
            self.close()
            return False
        finally:
            RECORD.left()
        return True

    def _instantiate(self) -> None:
        self.log.clear()
        self._unzipdir = extract(str(self.path), tempfile.mkdtemp(prefix=f"cosim-{self.name}-"))
        _unzipped(self._unzipdir)
        RECORD.enter(self.index, INSTANTIATE)  # loading the binary runs its initialisers
        try:
            fmu = FMU2Slave(
                guid=self.description.guid,
                unzipDirectory=self._unzipdir,
                modelIdentifier=self.description.coSimulation.modelIdentifier,
                instanceName=self.name,
            )
        except Exception as exc:
            raise SlaveError(f"{self.name}: its binary cannot be loaded: {exc}") from None
        finally:
            RECORD.left()
        self._fmu = fmu
        # The FMU's log lines are kept (self.log) so a failure can say why; the callback
        # structure must live as long as the instance. FMPy's proxy (which formats printf-style
        # messages) forwards every FMU's messages to the logger registered last, one for the whole
        # process: that logger is one dispatcher that lives as long as the process and finds the
        # slave from the componentEnvironment each instance passes back.
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = _log_dispatcher()
        self._callbacks.componentEnvironment = _register_logging(self)
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(byref(self._callbacks))  # formats the FMU's printf-style messages
        try:
            RECORD.enter(self.index, INSTANTIATE)
            fmu.instantiate(callbacks=self._callbacks, loggingOn=False)
        except Exception as exc:
            raise SlaveError(f"{self.name}: initialisation failed: {self._why(exc)}") from None
        finally:
            RECORD.left()

    def _why(self, exc: Exception) -> str:
        return f"{exc}{self.log.why()}"

    def set_inputs(self, values: Sequence[float]) -> None:
        RECORD.enter(self.index, SET_REAL)
        try:
            self._fmu.setReal(self._in_vr, values)
        finally:
            RECORD.left()

    def do_step(self, t: float, h: float) -> None:
        RECORD.enter(self.index, DO_STEP)
        try:
            self._fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        except Exception as exc:
            if getattr(exc, "status", None) == FMI2_DISCARD and self.terminated():
                raise SlaveTerminated(self.name, t, self.completed(t, h)) from None
            raise SlaveError(f"{self.name}: step at t = {t:.9g} s failed: {self._why(exc)}") from None
        finally:
            RECORD.left()

    def completed(self, t: float, h: float) -> bool:
        """Whether the FMU computed the step from ``t`` to its end before it ended the simulation:
        its ``fmi2GetRealStatus(fmi2LastSuccessfulTime)`` is ``t + h`` (to 1e-9 of ``h``); an FMU
        that cannot say has not."""
        try:
            last = self._fmu.getRealStatus(FMI2_LAST_SUCCESSFUL_TIME)
        except Exception:
            return False
        return abs(last - (t + h)) <= 1e-9 * h

    def terminated(self) -> bool:
        """Whether the FMU says it ended the simulation (``fmi2GetBooleanStatus(fmi2Terminated)``),
        asked after a step returned ``fmi2Discard``; an FMU that cannot say has not."""
        try:
            return self._fmu.getBooleanStatus(FMI2_TERMINATED)
        except Exception:
            return False

    def get_outputs(self) -> list[float]:
        RECORD.enter(self.index, GET_REAL)
        try:
            return self._fmu.getReal(self._out_vr)
        finally:
            RECORD.left()

    def terminate(self) -> None:
        if self.reuse and self._fmu is not None:
            try:
                RECORD.enter(self.index, TERMINATE)
                self._fmu.terminate()
                return
            except Exception:
                pass  # an instance that cannot end its run cleanly is not reused
            finally:
                RECORD.left()
        self.close()

    def close(self) -> None:
        """Free the instance and its unzipped folder (what :meth:`terminate` does unless ``reuse``)."""
        fmu, self._fmu = self._fmu, None
        if fmu is not None:
            try:
                RECORD.enter(self.index, TERMINATE)
                fmu.terminate()
            except Exception:
                pass
            try:
                RECORD.enter(self.index, FREE)
                fmu.freeInstance()
            except Exception:
                pass
            finally:
                RECORD.left()
        if self._unzipdir is not None:
            shutil.rmtree(self._unzipdir, ignore_errors=True)
            _UNZIPPED.discard(self._unzipdir)
            self._unzipdir = None


#: The folders FMUs were unzipped into and not yet removed: a slave kept for reuse (a Dask
#: worker's, :mod:`cosim.studies.cluster`) is never closed, so they are removed at the process's
#: exit. Only the folders: an instance is not freed there (a daemon thread may still step it).
_UNZIPPED: set[str] = set()
#: the process that registered :func:`_remove_unzipped` with multiprocessing
_finalized_in: int | None = None


def _unzipped(folder: str) -> None:
    """Remember ``folder`` for removal at exit. A process forked by multiprocessing (a Dask worker
    forked from the fork server, :mod:`cosim.studies.prefork`) leaves by ``os._exit``, without
    the ``atexit`` handlers, but after multiprocessing's own finalisers: register there too, once
    per process (a fork starts with the registry emptied)."""
    global _finalized_in
    _UNZIPPED.add(folder)
    if _finalized_in != os.getpid():
        util.Finalize(None, _remove_unzipped, exitpriority=10)
        _finalized_in = os.getpid()


@atexit.register
def _remove_unzipped() -> None:
    for folder in list(_UNZIPPED):
        shutil.rmtree(folder, ignore_errors=True)
    _UNZIPPED.clear()


_logging_slaves: weakref.WeakValueDictionary[int, FMUSlave] = weakref.WeakValueDictionary()
_logging_keys = itertools.count(1)


def _register_logging(slave: FMUSlave) -> int:
    """The componentEnvironment under which ``slave``'s instance logs."""
    key = next(_logging_keys)
    _logging_slaves[key] = slave
    return key


@functools.cache
def _log_dispatcher():
    """The process's one FMU logger: hands each message to the slave whose instance sent it."""
    def dispatch(environment, instance_name, status, category, message):
        slave = _logging_slaves.get(environment or 0)
        if slave is not None:
            slave._log(status, message)

    return fmi2CallbackLoggerTYPE(dispatch)


class PythonSlave:
    """A slave made of plain Python functions, for tests and quick models.

    ``derivative(x, u, params) -> dx`` and ``output(x, u, params) -> y`` work on lists of floats;
    ``do_step`` integrates with ``substeps`` RK4 steps, inputs held (zero-order hold).
    """

    def __init__(
        self,
        name: str,
        inputs: Sequence[str],
        outputs: Sequence[str],
        x0: Sequence[float],
        derivative: Callable[[list[float], Sequence[float], Mapping[str, float]], list[float]],
        output: Callable[[list[float], Sequence[float], Mapping[str, float]], list[float]],
        substeps: int = 1,
    ) -> None:
        self.name = name
        self.inputs = tuple(inputs)
        self.outputs = tuple(outputs)
        self._x0 = list(x0)
        self._f = derivative
        self._g = output
        self._substeps = substeps
        self.x: list[float] = list(x0)
        self.u: list[float] = [0.0] * len(self.inputs)
        self.params: dict[str, float] = {}
        self.time = 0.0

    def setup(self, start_time: float, parameters: Mapping[str, float]) -> None:
        self.time = start_time
        self.x = list(self._x0)
        self.params = dict(parameters)

    def set_inputs(self, values: Sequence[float]) -> None:
        if any(not math.isfinite(v) for v in values):
            raise SlaveError(f"{self.name}: non-finite input {list(values)}")
        self.u = list(values)

    def do_step(self, t: float, h: float) -> None:
        if abs(t - self.time) > 1e-6 * h:
            raise SlaveError(
                f"{self.name}: communication point {t:.16g} differs from the slave's time {self.time:.16g}"
            )
        dt = h / self._substeps
        x = self.x
        for _ in range(self._substeps):
            k1 = self._f(x, self.u, self.params)
            k2 = self._f([a + dt / 2 * b for a, b in zip(x, k1)], self.u, self.params)
            k3 = self._f([a + dt / 2 * b for a, b in zip(x, k2)], self.u, self.params)
            k4 = self._f([a + dt * b for a, b in zip(x, k3)], self.u, self.params)
            x = [a + dt / 6 * (b + 2 * c + 2 * d + e) for a, b, c, d, e in zip(x, k1, k2, k3, k4)]
        if any(not math.isfinite(v) for v in x):
            raise SlaveError(f"{self.name}: the state became non-finite at t = {t + h:.9g} s")
        self.x = x
        self.time = t + h

    def get_outputs(self) -> list[float]:
        return list(self._g(self.x, self.u, self.params))

    def terminate(self) -> None:
        """Nothing to free."""


class TypedFMUSlave(FMUSlave):
    """An FMU whose exchanged variables may be of any FMI 2.0 type: Real, Integer, Enumeration,
    Boolean, String. ``set_inputs`` and ``get_outputs`` take and give Python values in the order
    of ``inputs`` and ``outputs`` (``float``, ``int``, ``bool``, ``str``), one FMI call per type
    present. It runs on the reference loop only (the C kernel exchanges doubles), so a system
    uses it only for the components that have a variable that is not Real."""

    typed = True

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._in_groups = self._groups(self.inputs)
        self._out_groups = self._groups(self.outputs)
        self.types = {n: self._vars[n].type for n in (*self.inputs, *self.outputs)}

    def _groups(self, names: Sequence[str]) -> list[tuple[str, list[int], list[int]]]:
        """``(kind, positions, value references)`` per FMI type among ``names``."""
        groups: dict[str, tuple[list[int], list[int]]] = {}
        for position, name in enumerate(names):
            var = self._vars[name]
            kind = "Integer" if var.type == "Enumeration" else var.type
            positions, refs = groups.setdefault(kind, ([], []))
            positions.append(position)
            refs.append(var.valueReference)
        return [(kind, positions, refs) for kind, (positions, refs) in groups.items()]

    def set_inputs(self, values: Sequence[Any]) -> None:
        fmu = self._fmu
        try:
            for kind, positions, refs in self._in_groups:
                given = [values[p] for p in positions]
                if kind == "Real":
                    fmu.setReal(refs, given)
                elif kind == "Integer":
                    fmu.setInteger(refs, [int(v) for v in given])
                elif kind == "Boolean":
                    fmu.setBoolean(refs, [bool(v) for v in given])
                else:
                    fmu.setString(refs, [str(v) for v in given])
        except Exception as exc:
            raise SlaveError(f"{self.name}: setting its inputs {list(values)} failed: {self._why(exc)}") from None

    def get_outputs(self) -> list[Any]:
        fmu = self._fmu
        out: list[Any] = [None] * len(self.outputs)
        try:
            for kind, positions, refs in self._out_groups:
                if kind == "Real":
                    got: list[Any] = fmu.getReal(refs)
                elif kind == "Integer":
                    got = fmu.getInteger(refs)
                elif kind == "Boolean":
                    got = [bool(v) for v in fmu.getBoolean(refs)]
                else:
                    got = [v.decode("utf-8", errors="replace") if v is not None else "" for v in fmu.getString(refs)]
                for p, v in zip(positions, got):
                    out[p] = v
        except Exception as exc:
            raise SlaveError(f"{self.name}: reading its outputs failed: {self._why(exc)}") from None
        return out


class DirectFMUSlave(FMUSlave):
    """The same FMU as :class:`FMUSlave`, with the per-step calls made straight into its binary.

    Setup, parameters and teardown go through FMPy; ``set_inputs``, ``do_step`` and
    ``get_outputs`` call ``fmi2SetReal``, ``fmi2DoStep`` and ``fmi2GetReal`` through ctypes on
    buffers allocated once, without FMPy's per-call array building and wrappers. The binary and
    the values passed are the same, so results are bit-identical to :class:`FMUSlave`'s.
    """

    #: The FMI functions its failures name (an FMI 3.0 slave's are FMI 3.0's: cosim.execution.fmi3).
    SET_REAL, GET_REAL = "fmi2SetReal", "fmi2GetReal"

    def enter_initialization(self, start_time: float, parameters: Mapping[str, float]) -> None:
        super().enter_initialization(start_time, parameters)
        dll = self._fmu.dll
        # Fresh function objects: FMPy's own carry argtypes and Python wrappers.
        self._c_set = dll._FuncPtr(("fmi2SetReal", dll))
        self._c_get = dll._FuncPtr(("fmi2GetReal", dll))
        self._c_step = dll._FuncPtr(("fmi2DoStep", dll))
        self._c_step.argtypes = (c_void_p, c_double, c_double, c_int)
        self._component = c_void_p(self._fmu.component)
        n_in, n_out = len(self._in_vr), len(self._out_vr)
        self._in_vrs = (c_uint * n_in)(*self._in_vr)
        self._in_vals = (c_double * n_in)()
        self._out_vrs = (c_uint * n_out)(*self._out_vr)
        self._out_vals = (c_double * n_out)()
        self._n_in, self._n_out = c_size_t(n_in), c_size_t(n_out)

    def set_inputs(self, values: Sequence[float]) -> None:
        buf = self._in_vals
        for i, value in enumerate(values):
            buf[i] = value
        RECORD.enter(self.index, SET_REAL)
        status = self._c_set(self._component, self._in_vrs, self._n_in, buf)
        RECORD.left()
        if status > 1:  # > fmi2Warning
            raise SlaveError(f"{self.name}: {self.SET_REAL} refused {list(values)}{self._last_message()}")

    def do_step(self, t: float, h: float) -> None:
        RECORD.enter(self.index, DO_STEP)
        status = self._c_step(self._component, t, h, 1)
        RECORD.left()
        if status > 1:
            if status == FMI2_DISCARD and self.terminated():
                raise SlaveTerminated(self.name, t, self.completed(t, h))
            raise SlaveError(f"{self.name}: step at t = {t:.9g} s failed{self._last_message()}")

    def get_outputs(self) -> list[float]:
        RECORD.enter(self.index, GET_REAL)
        status = self._c_get(self._component, self._out_vrs, self._n_out, self._out_vals)
        RECORD.left()
        if status > 1:
            raise SlaveError(f"{self.name}: {self.GET_REAL} failed{self._last_message()}")
        return self._out_vals[:]

    def _last_message(self) -> str:
        return self.log.why()
