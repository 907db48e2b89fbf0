"""The settings of the controller and the sensing chain, with their signs and ranges, in one table
(docs/model.md §4 and §9, docs/controllers.md "The built-in keys").

As :data:`fmu_plant.physics.BENCH_PARAMETERS` does for the bench, each row gives a setting's name,
default, unit, meaning and allowed values; the scenario schema (``cosim/scenario.py``'s
``ControllerConfig`` and ``SensingConfig``), the factory (:func:`controller.factory.make_controller`)
and ``SlidingModeController.fmu`` (its variables' ``min``/``max`` in ``modelDescription.xml``,
which its wrapper enforces when a value is set and when a state is restored) all read them here.
The settings that take one of a few values (the law, the sensing mode, the differentiator's
orders, the delay) are :data:`CHOICES`.
"""

from __future__ import annotations

import math
import numbers
from typing import Any

from fmu_plant.physics import Parameter

#: The paper's laws, in the order of their codes (``smc_state.policy``, the FMU's ``type``).
LAW_TYPES = ("twisting", "linear", "switching", "continuous")
#: The sensing modes, in the order of their codes (``smc_state.mode``, the FMU's ``sensing``).
SENSING_MODES = ("ideal", "differentiator", "linear")
DIFFERENTIATOR_ORDERS = (2, 3)
FILTER_ORDERS = (0, 1, 2)
#: ``controller.delay_samples`` (docs/model.md §9): 0, no delay, by default.
DELAY_SAMPLES = (0, 1)

#: The gains and bands of the paper's laws (docs/model.md §4). ``eps_s``/``eps_sd``'s defaults are
#: the switching law's; each law's own are :data:`EPS_DEFAULTS`.
LAW_SETTINGS: tuple[Parameter, ...] = (
    Parameter("k1", 3000.0, "m/s3", "gain of eq. (8) on sigma", 0.0, open_minimum=True),
    Parameter("k2", 1500.0, "m/s3", "gain of eq. (8) on sigma_dot", 0.0, open_minimum=True),
    Parameter("lam", 15.0, "1/s", "slope of the sliding variable, eq. (2)", 0.0, open_minimum=True),
    Parameter("eps_s", 0.01, "m/s", "band on sigma, eqs. (9) and (15)", 0.0, open_minimum=True),
    Parameter("eps_sd", 0.9, "m/s2", "band on sigma_dot, eqs. (9) and (15)", 0.0, open_minimum=True),
    Parameter("k_alpha", 15.0, "1/s", "rate of the continuous exponent, eq. (15)", 0.0, open_minimum=True),
    Parameter("u_max", 10.0, "V", "command limit", 0.0, open_minimum=True),
)

#: ``(eps_s, eps_sd)`` per law (docs/model.md §4); the laws without bands use the switching values.
EPS_DEFAULTS: dict[str, dict[str, float]] = {
    "twisting": {"eps_s": 0.01, "eps_sd": 0.9},
    "linear": {"eps_s": 0.01, "eps_sd": 0.9},
    "switching": {"eps_s": 0.01, "eps_sd": 0.9},
    "continuous": {"eps_s": 0.01, "eps_sd": 0.7},
}

#: The sensing chain's numbers (docs/model.md §4 and §9), SI units, noise as standard deviations.
SENSING_SETTINGS: tuple[Parameter, ...] = (
    Parameter("L", 1e3, "m/s3", "differentiator: bound of |y^(order+1)| (in m/s4 for order 3)", 0.0,
              open_minimum=True),
    Parameter("w_f", 1e3, "rad/s", "linear: corner of the filter Y(s)/(s/w_f + 1)^3 (at most 1/Ts: stability)",
              0.0, open_minimum=True),
    Parameter("y_noise", 0.0, "m", "position noise standard deviation", 0.0),
    Parameter("y_quant", 0.0, "m", "position quantisation step (0: none)", 0.0),
    Parameter("p_noise", 0.0, "Pa", "pressure noise standard deviation", 0.0),
    Parameter("p_quant", 0.0, "Pa", "pressure quantisation step (0: none)", 0.0),
)

#: The sample period, the master's macro step (s).
SAMPLE_PERIOD = Parameter("Ts", 2e-4, "s", "sample period", 0.0, open_minimum=True)

#: The settings that take one of a few values: their values, and the default of each.
CHOICES: dict[str, tuple[Any, ...]] = {
    "type": LAW_TYPES,
    "delay_samples": DELAY_SAMPLES,
    "mode": SENSING_MODES,
    "order": DIFFERENTIATOR_ORDERS,
    "filter": FILTER_ORDERS,
}
DEFAULT_CHOICES: dict[str, Any] = {"type": "switching", "delay_samples": 0, "mode": "differentiator", "order": 2,
                                   "filter": 0}

ROWS: dict[str, Parameter] = {p.name: p for p in (*LAW_SETTINGS, *SENSING_SETTINGS, SAMPLE_PERIOD)}


def violation(name: str, value: Any) -> str | None:
    """Why ``value`` cannot be the setting ``name`` (``"must be finite and > 0"``), or ``None``."""
    if name in CHOICES:
        allowed = CHOICES[name]
        return None if not isinstance(value, bool) and value in allowed else \
            f"must be one of {', '.join(map(str, allowed))}"
    row = ROWS[name]
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        return "must be a number"
    x = float(value)
    if not math.isfinite(x) or x < row.minimum or (row.open_minimum and x == row.minimum):
        return f"must be finite and {'>' if row.open_minimum else '>='} {row.minimum:g}"
    if x > row.maximum:
        return f"must be finite and <= {row.maximum:g}"
    return None


def check(**values: Any) -> None:
    """Raise :class:`ValueError` (``"lam must be finite and > 0, got -1"``) for the first of the
    settings ``values`` (by name) that its row refuses: the classes' own check of their arguments."""
    for name, value in values.items():
        problem = violation(name, value)
        if problem:
            raise ValueError(f"{name} {problem}, got {value!r}")


def filter_violation(w_f: float, Ts: float) -> str | None:
    """The linear filter's stability, ``w_f*Ts <= 1`` (:class:`controller.sensing.StateVariableFilter`)."""
    if w_f * Ts > 1.0:
        return f"must be at most 1/Ts = {1.0 / Ts:g} rad/s (the filter's stability)"
    return None
