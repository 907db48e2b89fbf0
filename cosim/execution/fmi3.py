"""FMI 3.0 Co-Simulation FMUs as slaves of the master and its C kernel, beside the FMI 2.0 ones.

:class:`FMI3Slave` is :class:`~cosim.execution.slaves.DirectFMUSlave` for an FMI 3.0 archive: FMPy's
``FMU3Slave`` loads, instantiates (``fmi3InstantiateCoSimulation``, no event mode), sets the
parameters (``fmi3SetFloat64``; ``fmi3SetInt32`` for an Int32, ``fmi3SetInt64`` for an
Enumeration) and initialises (``fmi3EnterInitializationMode`` with the start time); the per-step
calls go straight into the binary through ``cosim/execution/c/fmi3_shim.c``. The kernel calls
``set_real(component, vr, n, values)``, ``get_real`` and ``do_step(component, t, h, 1)``, the
shapes of ``fmi2SetReal``/``fmi2GetReal``/``fmi2DoStep``; FMI 3.0's take the number of values and
four output arguments more, so the slave hands the kernel the shim's three functions and, as the
component, an :class:`_Fmi3Calls` holding the instance and the FMU's three function pointers: one
direct C call more per FMI call, no Python on the step's path. A step that ends early, asks for
event handling or for the simulation's end is a failed step (this fixed-step master cannot honour
it; these FMUs never ask).

The FMU's log reaches the slave's :class:`~cosim.execution.slaves.SlaveLog` through FMI 3.0's
logger, one per instance (its messages are plain text), so a failure says why as an FMI 2.0 one does.
"""

from __future__ import annotations

import tempfile
from collections.abc import Mapping
from ctypes import CDLL, Structure, addressof, c_double, c_int, c_size_t, c_uint, c_void_p, cast
from functools import lru_cache
from pathlib import Path

from fmpy import extract
from fmpy.fmi3 import FMU3Slave

from fmu_plant.build import native_library

from .calls import ENTER_INIT, INSTANTIATE, PARAMETERS, RECORD
from .slaves import DirectFMUSlave, SlaveError, _unzipped

SHIM = Path(__file__).resolve().parent / "c" / "fmi3_shim.c"


def is_fmi3(description) -> bool:
    """Whether FMPy's model description ``description`` is of an FMI 3.0 FMU."""
    return str(description.fmiVersion).startswith("3.")


class _Fmi3Calls(Structure):
    """What the shim's functions take as their component: fmi3_shim.c's ``Fmi3Slave``."""

    _fields_ = [("instance", c_void_p), ("set_float64", c_void_p), ("get_float64", c_void_p), ("do_step", c_void_p)]


@lru_cache(maxsize=1)
def shim() -> CDLL:
    """Compile (once, cached by content hash) and load the shim."""
    return CDLL(str(native_library(SHIM, "the FMI 3.0 call shim")))


class FMI3Slave(DirectFMUSlave):
    """An FMI 3.0 Co-Simulation FMU, its steps made by the C kernel as an FMI 2.0 one's are."""

    SET_REAL, GET_REAL = "fmi3SetFloat64", "fmi3GetFloat64"

    def __init__(self, path, name, inputs=None, outputs=None, logger=None, reuse: bool = False) -> None:
        super().__init__(path, name, inputs, outputs, logger, reuse)
        if not is_fmi3(self.description):
            raise SlaveError(f"{name}: {self.path.name} is an FMI {self.description.fmiVersion} FMU, not FMI 3.0")
        if self.description.coSimulation is None:
            raise SlaveError(f"{name}: {self.path.name} offers no Co-Simulation")

    def _instantiate(self) -> None:
        self.log.clear()
        self._unzipdir = extract(str(self.path), tempfile.mkdtemp(prefix=f"cosim-{self.name}-"))
        _unzipped(self._unzipdir)
        RECORD.enter(self.index, INSTANTIATE)
        try:
            fmu = FMU3Slave(guid=self.description.guid, unzipDirectory=self._unzipdir,
                            modelIdentifier=self.description.coSimulation.modelIdentifier, instanceName=self.name)
        except Exception as exc:
            raise SlaveError(f"{self.name}: its binary cannot be loaded: {exc}") from None
        finally:
            RECORD.left()
        self._fmu = fmu
        try:
            RECORD.enter(self.index, INSTANTIATE)
            fmu.instantiate(loggingOn=False, logMessage=self._log_message)
        except Exception as exc:
            raise SlaveError(f"{self.name}: initialisation failed: {self._why(exc)}") from None
        finally:
            RECORD.left()

    def _log_message(self, environment, status, category, message) -> None:
        self._log(status, message)

    def enter_initialization(self, start_time: float, parameters: Mapping[str, float]) -> None:
        """Instantiate (or reset), set the parameters, ``fmi3EnterInitializationMode``; then bind the
        kernel's calls (see the module docstring)."""
        if not self._reset():
            self._instantiate()
        fmu = self._fmu
        try:
            RECORD.enter(self.index, PARAMETERS)
            for key, value in parameters.items():
                var = self._vars.get(key)
                if var is None or var.causality != "parameter":
                    raise SlaveError(f"{self.name}: the FMU has no parameter {key!r}")
                if var.type == "Enumeration":
                    fmu.setInt64([var.valueReference], [int(value)])
                elif var.type == "Int32":
                    fmu.setInt32([var.valueReference], [int(value)])
                else:
                    fmu.setFloat64([var.valueReference], [float(value)])
            RECORD.enter(self.index, ENTER_INIT)
            fmu.enterInitializationMode(startTime=start_time)
        except SlaveError:
            raise
        except Exception as exc:
            raise SlaveError(f"{self.name}: initialisation failed: {self._why(exc)}") from None
        finally:
            RECORD.left()
        self._bind()

    def _bind(self) -> None:
        dll, lib = self._fmu.dll, shim()
        address = {f: cast(dll._FuncPtr((f, dll)), c_void_p).value
                   for f in ("fmi3SetFloat64", "fmi3GetFloat64", "fmi3DoStep")}
        self._calls = _Fmi3Calls(self._fmu.component, address["fmi3SetFloat64"], address["fmi3GetFloat64"],
                                 address["fmi3DoStep"])
        self._component = c_void_p(addressof(self._calls))  # the shim's component; self._calls keeps it alive
        self._c_set = lib._FuncPtr(("fmi3_shim_set_real", lib))
        self._c_get = lib._FuncPtr(("fmi3_shim_get_real", lib))
        self._c_step = lib._FuncPtr(("fmi3_shim_do_step", lib))
        self._c_step.argtypes = (c_void_p, c_double, c_double, c_int)
        n_in, n_out = len(self._in_vr), len(self._out_vr)
        self._in_vrs = (c_uint * n_in)(*self._in_vr)
        self._in_vals = (c_double * n_in)()
        self._out_vrs = (c_uint * n_out)(*self._out_vr)
        self._out_vals = (c_double * n_out)()
        self._n_in, self._n_out = c_size_t(n_in), c_size_t(n_out)
