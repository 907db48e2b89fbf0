"""A small FMI 2.0 CS driver for the tests: FMPy's low-level FMU2Slave with captured log messages.

``Instance(fmu, name, params)`` instantiates, sets parameters (``flow_model`` as Integer),
initialises and exposes ``set``, ``get``, ``step`` with the time kept as an integer step counter.
"""

from __future__ import annotations

import shutil
import tempfile
from ctypes import byref
from pathlib import Path

import numpy as np
from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.logging import addLoggerProxy

_UNZIPPED: dict[Path, Path] = {}
#: Every logger callback handed to FMPy's logger proxy, kept for the process: the proxy forwards
#: the messages of every proxied callback structure (FMPy's defaults included) to the logger it was
#: given last, so a freed one would be called after its instance is gone.
_LOGGERS: list[object] = []


def unzipped(fmu: Path) -> Path:
    """Extract ``fmu`` once per process (the folder is removed at exit by the OS temp cleaner)."""
    fmu = Path(fmu)
    if fmu not in _UNZIPPED:
        _UNZIPPED[fmu] = Path(extract(str(fmu), tempfile.mkdtemp(prefix=fmu.stem)))
    return _UNZIPPED[fmu]


def cleanup() -> None:
    for folder in _UNZIPPED.values():
        shutil.rmtree(folder, ignore_errors=True)
    _UNZIPPED.clear()


class Instance:
    """One FMU instance driven directly through the FMI 2.0 C API."""

    def __init__(self, fmu: Path, name: str = "inst", params: dict[str, float] | None = None,
                 start_time: float = 0.0, initialize: bool = True) -> None:
        folder = unzipped(fmu)
        self.md = read_model_description(str(folder))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.types = {v.name: v.type for v in self.md.modelVariables}
        self.log: list[tuple[int, str, str]] = []  # (status, category, message)

        def logger(env, instance_name, status, category, message):
            self.log.append((status, category.decode(), message.decode(errors="replace")))

        self._callbacks = fmi2CallbackFunctions()
        self._logger = fmi2CallbackLoggerTYPE(logger)
        _LOGGERS.append(self._logger)
        self._callbacks.logger = self._logger
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(byref(self._callbacks))
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=str(folder),
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate(callbacks=self._callbacks)
        self.t0 = start_time
        self.k = 0
        self.h = 0.0
        self.fmu.setupExperiment(startTime=start_time)
        if params:
            self.set(**params)
        if initialize:
            self.fmu.enterInitializationMode()
            self.fmu.exitInitializationMode()

    def set(self, **values: float) -> None:
        for name, value in values.items():
            if self.types[name] in ("Integer", "Enumeration"):
                self.fmu.setInteger([self.vr[name]], [int(value)])
            else:
                self.fmu.setReal([self.vr[name]], [float(value)])

    def get(self, *names: str) -> np.ndarray:
        return np.array(self.fmu.getReal([self.vr[n] for n in names]))

    @property
    def time(self) -> float:
        return self.t0 + self.k * self.h

    def step(self, h: float) -> None:
        """One fmi2DoStep of ``h`` from the current time (integer counter when h is constant)."""
        if h != self.h:
            self.t0, self.k, self.h = self.time, 0, h
        self.fmu.doStep(currentCommunicationPoint=self.time, communicationStepSize=h)
        self.k += 1

    def errors(self) -> list[str]:
        return [m for s, _, m in self.log if s >= 3]

    def warnings(self) -> list[str]:
        return [m for s, _, m in self.log if s == 1]

    def free(self) -> None:
        """Free the instance (FMPy's freeInstance also releases this instance's dlopen of the library)."""
        self.fmu.freeInstance()
