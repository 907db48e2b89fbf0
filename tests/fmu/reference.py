"""Independent reference solutions of the bench for the numerics tests.

``cvodes_reference`` integrates the model's own ``rhs`` with CasADi's variable-step CVODES at
``rtol = 1e-12`` over each constant-input interval, restarting at every input change, so the
fixed-step RK4 of the FMU is compared with a high-accuracy integration of the same equations.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from fmu_plant.model import ModelDefinition


def cvodes_reference(model: ModelDefinition, p: list[float], x0: np.ndarray,
                     segments: list[tuple[float, np.ndarray]], n_grid: int) -> tuple[np.ndarray, np.ndarray]:
    """States at ``n_grid`` equally spaced times inside each segment ``(duration, u)``.

    Returns ``(t, X)``: times from 0 (segment starts excluded, ends included) and states by row.
    """
    pu = ca.vertcat(model.u, model.p)
    dae = {"x": model.x, "p": pu, "ode": model.rhs_expr}
    opts = {"abstol": 1e-12, "reltol": 1e-12, "max_num_steps": 10_000_000}
    integrators: dict[float, ca.Function] = {}
    t0, x = 0.0, np.asarray(x0, dtype=float)
    times, states = [], []
    for duration, u in segments:
        if duration not in integrators:
            grid = [duration * (i + 1) / n_grid for i in range(n_grid)]
            integrators[duration] = ca.integrator("reference", "cvodes", dae, 0.0, grid, opts)
        xf = np.array(integrators[duration](x0=x, p=np.concatenate([u, p]))["xf"])
        for i in range(n_grid):
            times.append(t0 + duration * (i + 1) / n_grid)
            states.append(xf[:, i])
        x = xf[:, -1]
        t0 += duration
    return np.array(times), np.array(states)
