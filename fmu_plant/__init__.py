"""``fmu_plant``: the electropneumatic bench and its load PID as FMI 2.0 FMUs (Co-Simulation; the
bench offers Model Exchange too, both with directional derivatives), and the FMU build every FMU
of the project goes through (the controller's and the reference's too, given by the layer above:
:mod:`controller.fmus`, all four together :func:`cosim.fmus.build_all`). This package imports
nothing of ``controller`` or ``cosim`` (docs/architecture.md).

Public API
----------
``build_fmus(RECIPES, out_dir="build/fmus", force=False) -> dict[str, Path]``
    generate, compile and zip ``ElectropneumaticBench.fmu`` and ``LoadForcePID.fmu`` (any
    :class:`~fmu_plant.build.Recipe`; cached by a content hash; :class:`BuildError` with a
    one-line message when no C compiler is found).
``bench()``, ``load_pid()``
    the :class:`~fmu_plant.model.ModelDefinition` of each FMU (variable table and CasADi
    functions ``rhs``, ``outputs``, ``initial``, ``h_lim``, ``limits``, ``rk4_substep``).
``linearize(overrides, x_op, u_op) -> (A, B, C, D)``
    the bench's Jacobians at an operating point (state order in :mod:`fmu_plant.linearize`).
``physics``
    the one source of the bench's equations and parameters (docs/model.md §2).

Command line: ``python -m fmu_plant build [--out DIR] [--force]``.
"""

from . import physics
from .bench_model import bench
from .build import RECIPES, BuildError, build_fmus
from .linearize import linearize
from .pid_model import load_pid

__all__ = ["RECIPES", "BuildError", "bench", "build_fmus", "linearize", "load_pid", "physics"]
