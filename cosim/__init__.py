"""``cosim``: co-simulation of the perturbed electropneumatic bench under sliding-mode control.

The package is the Python API (:mod:`cosim.api`, docs/python.md)::

    import cosim
    result = cosim.run("paper/switching", duration=10.0, controller={"k1": 2500.0})
    result.metrics["energy"], result.trace["y"], result.plot()

``run``, ``load``, ``sweep``, ``calibrate``, ``table``, ``Result`` and ``ScenarioError`` are
loaded on first use: ``import cosim`` is also the first import of the ``cosim`` command, which
forks its drawing process before anything heavy loads (:mod:`cosim.reports.drawing`), and the API
loads CasADi, NumPy and FMPy (about 0.6 s).
"""

from __future__ import annotations

from typing import Any

__all__ = ["Result", "Scenario", "ScenarioError", "SweepResult", "TableResult", "calibrate", "load", "run",
           "sweep", "table"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        from . import api  # deferred: see the module docstring

        return getattr(api, name)
    raise AttributeError(f"module 'cosim' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *__all__])
