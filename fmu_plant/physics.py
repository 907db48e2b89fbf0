"""The electropneumatic bench's physics, written once (docs/model.md §2, §2.1 and §2.2).

Everything here works on plain floats, on NumPy arrays and on CasADi symbols (``SX``/``MX``):
the same functions build the FMU's symbolic model (:mod:`fmu_plant.bench_model`) and the
controller's nominal model (:mod:`controller.nominal`). Pressures are absolute, in Pa.

Public API
----------
``BENCH_PARAMETERS``, ``BUILD_CONSTANTS``
    the parameter tables of docs/model.md §2.2, with units; ``bench_defaults()`` as a ``dict``.
``qhat(pu, pd, T)``
    ISO 6358 mass flow per unit sonic conductance (kg/s per m^3/(s Pa)), eq. (2.1).
``flow_terms_iso(p, T, C_max, C_leak, u_max)``
    the exact affine split ``(phi, psi_plus, psi_minus)`` of the ISO 6358 edge.
``POLY`` / ``polynomial_fit()``
    the 5th-order fits ``Qin5``, ``Qout5`` (coefficients in powers of p in bar).
``flow_terms_poly(p, T, C_max, C_leak, u_max)``
    ``(phi, psi_plus, psi_minus)`` of the paper's polynomial model (1).
``edge_flow(w, p, params)``
    the mass flow ``q(w, p)`` into one chamber for either model, docs/model.md §2.1.
``balance_pressure()``
    the chamber pressure where the ISO model's ``phi(p) = 0`` (the bench's rest pressure).
``lugre_g``, ``lugre_dz``, ``lugre_force``, ``lugre_relax``, ``lugre_violation``
    the LuGre friction of docs/model.md §9: its Stribeck curve, bristle ODE, force, the bristle's
    exact move over a step at a held velocity, and the check of its parameter ranges.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction
from functools import lru_cache
from typing import Any

import numpy as np

try:  # CasADi is a hard dependency of the project, but the float path must not need it.
    import casadi as ca

    _CASADI_TYPES: tuple[type, ...] = (ca.SX, ca.MX, ca.DM)
except ImportError:  # pragma: no cover - casadi is in the project's dependencies
    ca = None
    _CASADI_TYPES = ()


INF = math.inf


@dataclass(frozen=True)
class Parameter:
    """One row of a parameter table: name as in docs/model.md §2.2, default value, unit, meaning,
    and the values allowed.

    ``minimum <= value <= maximum``, or ``minimum < value`` with ``open_minimum`` (a mass, a volume:
    "> 0"). The bounds are docs/model.md §2.2's ranges where it sets one and physical limits
    otherwise; the FMU declares them (``min``/``max`` in modelDescription.xml) and refuses values
    outside them. ``nominal`` is the magnitude of a typical value (FMI ``nominal``), by default
    ``|value|``.
    """

    name: str
    value: float
    unit: str
    description: str
    minimum: float = -INF
    maximum: float = INF
    open_minimum: bool = False
    nominal: float | None = None

    def violation(self, value: float) -> str | None:
        """Why ``value`` is not allowed (``"must be > 0 kg"``), or ``None`` when it is."""
        return bound_violation(value, self.minimum, self.maximum, self.open_minimum, self.unit)


def bound_violation(value: float, minimum: float, maximum: float, open_minimum: bool, unit: str) -> str | None:
    """Why ``value`` is outside ``[minimum, maximum]`` (``(minimum, maximum]`` with ``open_minimum``)."""
    unit = f" {unit}" if unit and unit != "1" else ""
    if not math.isfinite(value):
        return "must be finite"
    if value < minimum or (open_minimum and value == minimum):
        return f"must be {'>' if open_minimum else '>='} {minimum:g}{unit}"
    if value > maximum:
        return f"must be <= {maximum:g}{unit}"
    return None


#: Parameters of the bench FMU that a user may set (docs/model.md §2.2), SI units, absolute pressures.
#: The allowed values are docs/model.md §2.2's "accepted" column where a bound is a single number
#: (its "0 or >= 1e-4" of tau_valve and "u_db < u_max" are the scenario's checks), and u_max at most
#: 100 V, a servodistributor's command range; the calibration ranges are narrower and not enforced.
BENCH_PARAMETERS: tuple[Parameter, ...] = (
    Parameter("M", 3.4, "kg", "moving mass of the carriage and both rods", 0.0, open_minimum=True),
    Parameter("V0", 3.4e-4, "m3", "half-cylinder volume of each chamber", 0.0, open_minimum=True),
    Parameter("S", 0.0045, "m2", "piston area", 0.0, open_minimum=True),
    Parameter("b_v", 50.0, "N.s/m", "viscous friction coefficient", 0.0),
    Parameter("k", 1.2, "1", "polytropic constant", 0.0, open_minimum=True),
    Parameter("r", 287.0, "J/(kg.K)", "gas constant of air", 0.0, open_minimum=True),
    Parameter("T", 293.0, "K", "chamber temperature of the bench", 0.0, open_minimum=True),
    Parameter("C_max", 3e-8, "m3/(s.Pa)", "sonic conductance of one metering edge fully open", 0.0,
              open_minimum=True),
    Parameter("C_leak", 3e-10, "m3/(s.Pa)", "null-position leakage conductance of one edge", 0.0),
    Parameter("u_max", 10.0, "V", "servodistributor command limit", 0.0, 100.0, open_minimum=True),
    Parameter("phi_scale", 1.0, "1", "uncertainty factor on the leakage flow phi", 0.0),
    Parameter("psi_scale", 1.0, "1", "uncertainty factor on the controlled flow psi", 0.0),
    Parameter("F_c", 0.0, "N", "Coulomb friction force", 0.0, nominal=50.0),
    Parameter("v_s", 1e-3, "m/s", "tanh smoothing velocity of the Coulomb friction", 0.0, open_minimum=True),
    Parameter("sigma0", 1e6, "N/m", "LuGre bristle stiffness (friction_model lugre)", 1e4, 1e7),
    Parameter("sigma1", 1e3, "N.s/m", "LuGre bristle damping (friction_model lugre; at most 2*sqrt(sigma0*M))",
              0.0),
    Parameter("F_s", 0.0, "N", "LuGre static friction force (friction_model lugre; F_c..2*F_c)", 0.0,
              nominal=75.0),
    Parameter("v_st", 1e-2, "m/s", "LuGre Stribeck velocity (friction_model lugre)", 1e-3, 5e-2),
    Parameter("tau_valve", 0.0, "s", "servodistributor time constant (0, or at least 1e-4 s)", 0.0, nominal=1.5e-3),
    Parameter("u_db", 0.0, "V", "servodistributor dead band half-width (below u_max)", 0.0, nominal=0.3),
    Parameter("y_stop", 0.072, "m", "end-stop position", 0.0, open_minimum=True),
    Parameter("k_stop", 1e7, "N/m", "end-stop stiffness", 0.0, open_minimum=True),
    Parameter("c_stop", 1.2e7, "N.s/m2", "end-stop Hunt-Crossley damping", 0.0),
)

#: The plausible ranges (SI units) inside which a calibration may move the bench's unmodelled
#: effects (docs/model.md §2.2); ``tau_valve`` may also be 0, no lag at all.
PLAUSIBLE_RANGES: dict[str, tuple[float, float]] = {
    "phi_scale": (0.85, 1.15),
    "psi_scale": (0.95, 1.05),
    "F_c": (0.0, 150.0),
    "tau_valve": (1e-4, 5e-3),
    "u_db": (0.0, 0.5),
    "T": (283.0, 313.0),
}

#: Constants of the build (docs/model.md §2.2): the polynomial fit depends on them, so changing one is
#: another build of the FMU, not a parameter.
BUILD_CONSTANTS: tuple[Parameter, ...] = (
    Parameter("p_s", 7e5, "Pa", "supply pressure"),
    Parameter("p_atm", 1.013e5, "Pa", "exhaust (atmospheric) pressure"),
    Parameter("rho0", 1.185, "kg/m3", "ISO 6358 reference density"),
    Parameter("T0", 293.15, "K", "ISO 6358 reference temperature"),
    Parameter("b_cr", 0.3, "1", "ISO 6358 critical pressure ratio"),
    Parameter("b_lam", 0.999, "1", "ISO 6358-1:2013 laminar pressure ratio"),
)

FLOW_MODELS: dict[str, int] = {"polynomial": 0, "iso6358": 1}
"""The bench's ``flow_model`` parameter: name -> the FMU's Integer value (docs/model.md §3)."""

FRICTION_MODELS: dict[str, int] = {"tanh": 0, "lugre": 1}
"""The bench's ``friction_model`` parameter: name -> the FMU's Integer value (docs/model.md §9)."""

#: With the LuGre friction ``F_c >= 5 N`` keeps ``g(v) >= F_c`` away from 0 (docs/model.md §9); the
#: fixed ranges of its parameters are their rows' bounds, the others are :func:`lugre_violation`'s.
LUGRE_F_C_MIN = 5.0

#: Degree and fitting grid of the polynomial model (docs/model.md §2.1).
POLY_ORDER = 5
POLY_GRID_POINTS = 601
POLY_RANGE_BAR = (1.0, 7.0)
PA_PER_BAR = 1e5

#: The operating domain of the paper (section II): pressures, position, velocity. Leaving it is
#: modelled physics (end-stop contact, a compressed closed chamber): the FMU warns, docs/model.md §2.2.
DOMAIN = {"p_min": 1e5, "p_max": 7e5, "y_max": 0.072, "v_max": 1.0}

#: The model's validity (docs/model.md §2.2): a finite state, every chamber pressure > 0 Pa, every
#: chamber volume > 0 (``|y| < V0/S``) and ``|v| <= v_max``. Outside it the equations mean nothing
#: (a negative pressure, a negative volume): the FMU fails the step.
VALIDITY = {"p_min": 0.0, "v_max": 10.0}

_C = {p.name: p.value for p in BUILD_CONSTANTS}
P_S, P_ATM, RHO0, T0, B_CR, B_LAM = (_C[n] for n in ("p_s", "p_atm", "rho0", "T0", "b_cr", "b_lam"))


def bench_defaults() -> dict[str, float]:
    """The bench's default parameter values of docs/model.md §2.2, by name."""
    return {p.name: p.value for p in BENCH_PARAMETERS}


# --------------------------------------------------------------------------------------------
# Elementary operations that dispatch on floats, NumPy arrays or CasADi symbols.
# --------------------------------------------------------------------------------------------


def _is_symbolic(*xs: Any) -> bool:
    return any(isinstance(x, _CASADI_TYPES) for x in xs)


def _fmin(a: Any, b: Any) -> Any:
    return ca.fmin(a, b) if _is_symbolic(a, b) else np.minimum(a, b)


def _fmax(a: Any, b: Any) -> Any:
    return ca.fmax(a, b) if _is_symbolic(a, b) else np.maximum(a, b)


def _sqrt(a: Any) -> Any:
    return ca.sqrt(a) if _is_symbolic(a) else np.sqrt(a)


def _where(c: Any, a: Any, b: Any) -> Any:
    if _is_symbolic(c, a, b):
        return ca.if_else(c, a, b)
    return np.where(c, a, b)


def _scalar(x: Any) -> Any:
    """Plain Python floats stay floats (NumPy would turn them into 0-d arrays)."""
    return float(x) if isinstance(x, np.ndarray) and x.ndim == 0 else x


# --------------------------------------------------------------------------------------------
# ISO 6358 characteristic, docs/model.md §2.1
# --------------------------------------------------------------------------------------------

#: Value of the subsonic branch at the laminar ratio, so that the laminar branch joins it.
_R_LAM = (B_LAM - B_CR) / (1.0 - B_CR)
_F_LAM = math.sqrt(1.0 - _R_LAM * _R_LAM)  # a product, not ** 2: Python's float power calls the C library


def flow_function(x: Any) -> Any:
    """ISO 6358 flow function ``f(x)`` of the pressure ratio ``x = pd/pu`` in ``[0, 1]``.

    ``f = 1`` (choked, ``x <= b_cr``), ``sqrt(1 - ((x - b_cr)/(1 - b_cr))^2)`` (subsonic,
    ``b_cr < x <= b_lam``), ``(1 - x)/(1 - b_lam) * f(b_lam)`` (laminar, ``b_lam < x <= 1``).

    The subsonic branch is evaluated at ``x`` clipped to ``[b_cr, b_lam]``, which gives the choked
    value 1 below ``b_cr`` and keeps the square root away from 0, so that CasADi's derivatives of
    both branches stay finite everywhere.
    """
    xs = _fmin(_fmax(x, B_CR), B_LAM)
    subsonic = _sqrt(1.0 - ((xs - B_CR) / (1.0 - B_CR)) ** 2)
    laminar = (1.0 - x) / (1.0 - B_LAM) * _F_LAM
    return _scalar(_where(x <= B_LAM, subsonic, laminar))


def qhat(pu: Any, pd: Any, T: Any = T0) -> Any:
    """Mass flow per unit sonic conductance from ``pu`` to ``pd`` (kg/s per m^3/(s Pa)).

    docs/model.md §2.1: ``qhat(pu, pd) = rho0 * pu * sqrt(T0/T) * f(pd/pu)`` for ``pu >= pd`` and
    ``-qhat(pd, pu)`` otherwise, so that flow reverses when the pressures do.
    """
    hi = _fmax(pu, pd)
    lo = _fmin(pu, pd)
    magnitude = RHO0 * hi * _sqrt(T0 / T) * flow_function(lo / hi)
    return _scalar(_where(pu >= pd, magnitude, -magnitude))


def flow_terms_iso(p: Any, T: Any, C_max: Any, C_leak: Any, u_max: Any) -> tuple[Any, Any, Any]:
    """Exact affine split of the ISO 6358 edge, docs/model.md §2.1: ``q = phi(p) + psi(p, sign w) * w``.

    Returns ``(phi, psi_plus, psi_minus)`` with ``phi = C_leak*(qhat(p_s,p) - qhat(p,p_atm))``,
    ``psi_plus = C_max/u_max*qhat(p_s,p)`` (kg/(s V), supply to chamber, used when ``w > 0``) and
    ``psi_minus = C_max/u_max*qhat(p,p_atm)`` (chamber to exhaust, used when ``w < 0``).
    """
    q_in = qhat(P_S, p, T)
    q_out = qhat(p, P_ATM, T)
    return C_leak * (q_in - q_out), C_max / u_max * q_in, C_max / u_max * q_out


# --------------------------------------------------------------------------------------------
# The paper's 5th-order polynomial model, docs/model.md §2.1
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PolynomialFit:
    """Least-squares 5th-order fits of ``Qin(p) = qhat(p_s, p)`` and ``Qout(p) = qhat(p, p_atm)``.

    Coefficients are in increasing powers of ``p`` in bar (``c[0] + c[1]*p_bar + ...``), for the
    flow per unit conductance at ``T = T0`` in kg/s per m^3/(s Pa). ``max_error_rel`` is the fit's
    largest error on the grid relative to the largest value of ``Qin`` and ``Qout``.
    """

    q_in: tuple[float, ...]
    q_out: tuple[float, ...]
    max_error_rel: float
    max_error_in_rel: float
    max_error_out_rel: float


def exact_least_squares(x: np.ndarray, y: np.ndarray, order: int) -> tuple[float, ...]:
    """The least-squares polynomial of degree ``order`` through ``(x, y)``, computed exactly.

    The normal equations are formed and solved in rational arithmetic from the exact values of the
    doubles ``x`` and ``y``, and each coefficient is then rounded to the nearest double: the result
    is the true least-squares solution, rounded once, and the same bits on every machine. A LAPACK
    solve (``numpy.linalg.lstsq``) is not: OpenBLAS picks its kernels by CPU, and on this
    ill-conditioned Vandermonde system the coefficients differ from one CPU to another around their
    13th digit (docs/model.md §5.1), enough to send the chaotic nominal runs elsewhere.
    """
    xs = [Fraction(float(v)) for v in x]
    ys = [Fraction(float(v)) for v in y]
    n = order + 1
    powers = [[Fraction(1)] * len(xs)]
    for _ in range(2 * order):
        powers.append([p * xi for p, xi in zip(powers[-1], xs)])
    moments = [sum(row) for row in powers]
    A = [[moments[i + j] for j in range(n)] + [sum(p * yi for p, yi in zip(powers[i], ys))] for i in range(n)]
    for col in range(n):  # Gauss-Jordan elimination; exact, so any nonzero pivot will do
        pivot = next(r for r in range(col, n) if A[r][col] != 0)
        A[col], A[pivot] = A[pivot], A[col]
        for r in range(n):
            if r != col and A[r][col] != 0:
                f = A[r][col] / A[col][col]
                A[r] = [a - f * b for a, b in zip(A[r], A[col])]
    return tuple(float(A[i][n] / A[i][i]) for i in range(n))


@lru_cache(maxsize=1)
def polynomial_fit() -> PolynomialFit:
    """Compute the fit of docs/model.md §2.1: 601 uniform points of [1, 7] bar, least squares, order 5
    (:func:`exact_least_squares`)."""
    p_bar = np.linspace(*POLY_RANGE_BAR, POLY_GRID_POINTS)
    p = p_bar * PA_PER_BAR
    q_in = np.asarray(qhat(P_S, p), dtype=float)
    q_out = np.asarray(qhat(p, P_ATM), dtype=float)
    c_in = exact_least_squares(p_bar, q_in, POLY_ORDER)
    c_out = exact_least_squares(p_bar, q_out, POLY_ORDER)
    scale = max(q_in.max(), q_out.max())
    err_in = float(np.max(np.abs(horner(c_in, p_bar) - q_in)) / scale)
    err_out = float(np.max(np.abs(horner(c_out, p_bar) - q_out)) / scale)
    return PolynomialFit(
        q_in=c_in,
        q_out=c_out,
        max_error_rel=max(err_in, err_out),
        max_error_in_rel=err_in,
        max_error_out_rel=err_out,
    )


def horner(coefficients: tuple[float, ...], x: Any) -> Any:
    """``sum(c[i] * x**i)`` by Horner's rule; plain arithmetic, so any numeric or symbolic type."""
    acc: Any = coefficients[-1]
    for c in reversed(coefficients[:-1]):
        acc = acc * x + c
    return acc


def q_in_poly(p: Any) -> Any:
    """``Qin5(p)``: the polynomial fit of ``qhat(p_s, p)`` at ``T0`` (``p`` in Pa)."""
    return horner(polynomial_fit().q_in, p / PA_PER_BAR)


def q_out_poly(p: Any) -> Any:
    """``Qout5(p)``: the polynomial fit of ``qhat(p, p_atm)`` at ``T0`` (``p`` in Pa)."""
    return horner(polynomial_fit().q_out, p / PA_PER_BAR)


def flow_terms_poly(p: Any, T: Any, C_max: Any, C_leak: Any, u_max: Any) -> tuple[Any, Any, Any]:
    """``(phi, psi_plus, psi_minus)`` of the paper's polynomial model (1), docs/model.md §2.1.

    ``phi = C_leak*(Qin5 - Qout5)*sqrt(T0/T)``, ``psi+ = C_max/u_max*Qin5*sqrt(T0/T)``,
    ``psi- = C_max/u_max*Qout5*sqrt(T0/T)``.
    """
    temp = _sqrt(T0 / T)
    q_in = q_in_poly(p) * temp
    q_out = q_out_poly(p) * temp
    return C_leak * (q_in - q_out), C_max / u_max * q_in, C_max / u_max * q_out


def flow_terms(flow_model: Any, p: Any, T: Any, C_max: Any, C_leak: Any, u_max: Any) -> tuple[Any, Any, Any]:
    """``(phi, psi_plus, psi_minus)`` for ``flow_model`` 0 (polynomial) or 1 (iso6358).

    ``flow_model`` may be a name (``"iso6358"``), an int, or a CasADi symbol (then both models are
    built and selected at run time, as in the FMU).
    """
    if isinstance(flow_model, str):
        flow_model = FLOW_MODELS[flow_model]
    if _is_symbolic(flow_model):
        iso = flow_terms_iso(p, T, C_max, C_leak, u_max)
        poly = flow_terms_poly(p, T, C_max, C_leak, u_max)
        return tuple(ca.if_else(flow_model >= 0.5, a, b) for a, b in zip(iso, poly))  # type: ignore[return-value]
    if int(flow_model) == FLOW_MODELS["iso6358"]:
        return flow_terms_iso(p, T, C_max, C_leak, u_max)
    if int(flow_model) == FLOW_MODELS["polynomial"]:
        return flow_terms_poly(p, T, C_max, C_leak, u_max)
    raise ValueError(f"flow_model must be 0 (polynomial) or 1 (iso6358), got {flow_model!r}")


def edge_flow(
    w: Any,
    p: Any,
    *,
    flow_model: Any,
    T: Any,
    C_max: Any,
    C_leak: Any,
    u_max: Any,
    phi_scale: Any = 1.0,
    psi_scale: Any = 1.0,
) -> Any:
    """Mass flow ``q(w, p)`` into a chamber at ``p`` through an edge opened by ``w`` (kg/s), docs/model.md §2.1.

    ``q = phi_scale*phi(p) + psi_scale*psi(p, sign w)*w`` with ``psi = psi_plus`` for ``w > 0`` and
    ``psi_minus`` for ``w < 0``. For the ISO model this is the same as the conductance form of docs/model.md §2.1
    ``phi_scale*C_leak*(qhat(p_s,p) - qhat(p,p_atm)) + psi_scale*(C_in - C_leak)*qhat(p_s,p)
    - psi_scale*(C_out - C_leak)*qhat(p,p_atm)``.
    """
    phi, psi_plus, psi_minus = flow_terms(flow_model, p, T, C_max, C_leak, u_max)
    opening_in = _fmax(w, 0.0)
    opening_out = _fmin(w, 0.0)
    return _scalar(phi_scale * phi + psi_scale * (psi_plus * opening_in + psi_minus * opening_out))


def balance_pressure(tol: float = 1e-3) -> float:
    """Chamber pressure (Pa) where the ISO leakage flows balance, ``phi(p) = 0`` (docs/model.md §2.2).

    Found by bisection on ``qhat(p_s, p) - qhat(p, p_atm)``, which falls monotonically in ``p``.
    """
    lo, hi = P_ATM, P_S
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if qhat(P_S, mid) - qhat(mid, P_ATM) > 0.0:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


# --------------------------------------------------------------------------------------------
# Servodistributor and mechanics, docs/model.md §2
# --------------------------------------------------------------------------------------------


def sign(x: Any) -> Any:
    """``sign(x)`` with ``sign(0) = 0`` (docs/model.md §4), for floats, arrays and CasADi symbols."""
    if _is_symbolic(x):
        return ca.sign(x)
    return _scalar(np.sign(x))


def dead_band(u: Any, u_max: Any, u_db: Any) -> Any:
    """Clip to ``[-u_max, u_max]`` then remove the spool overlap ``u_db`` (docs/model.md §2).

    ``w = sign(u)*max(|u| - u_db, 0)*u_max/(u_max - u_db)``, so a full command still opens fully.
    """
    uc = _fmin(_fmax(u, -u_max), u_max)
    mag = _fmax(_fmax(uc, -uc) - u_db, 0.0) * u_max / (u_max - u_db)
    return _scalar(sign(uc) * mag)


def chamber_volumes(y: Any, V0: Any, S: Any) -> tuple[Any, Any]:
    """Volumes ``(V_P, V_N) = (V0 + S*y, V0 - S*y)`` of the main actuator (m^3), paper section II."""
    return V0 + S * y, V0 - S * y


def end_stop_force(y: Any, v: Any, y_stop: Any, k_stop: Any, c_stop: Any) -> Any:
    """Hunt-Crossley end-stop force on the carriage (N), docs/model.md §2.

    ``min(0, -k*d - c*d*v)`` with ``d = y - y_stop`` beyond the upper stop, ``max(0, k*d - c*d*v)``
    with ``d = -y - y_stop`` beyond the lower stop, 0 in between: continuous at first contact and
    never pulling the carriage back into the stop.
    """
    d_up = _fmax(y - y_stop, 0.0)
    d_low = _fmax(-y - y_stop, 0.0)
    upper = _fmin(0.0, -k_stop * d_up - c_stop * d_up * v)
    lower = _fmax(0.0, k_stop * d_low - c_stop * d_low * v)
    return _scalar(upper + lower)


def coulomb_friction(v: Any, F_c: Any, v_s: Any) -> Any:
    """Smoothed Coulomb friction ``F_c*tanh(v/v_s)`` (N), docs/model.md §2."""
    tanh = ca.tanh if _is_symbolic(v, F_c) else np.tanh
    return _scalar(F_c * tanh(v / v_s))


def _exp(x: Any) -> Any:
    return ca.exp(x) if _is_symbolic(x) else np.exp(x)


def _abs(x: Any) -> Any:
    return ca.fabs(x) if _is_symbolic(x) else np.abs(x)


def lugre_g(v: Any, F_c: Any, F_s: Any, v_st: Any) -> Any:
    """Stribeck curve of the LuGre model, ``g(v) = F_c + (F_s - F_c)*exp(-(v/v_st)^2)`` (N), docs/model.md §9."""
    return _scalar(F_c + (F_s - F_c) * _exp(-((v / v_st) ** 2)))


def lugre_dz(v: Any, z: Any, sigma0: Any, F_c: Any, F_s: Any, v_st: Any) -> Any:
    """Bristle ODE ``dz/dt = v - sigma0*|v|*z/g(v)`` (m/s), docs/model.md §9."""
    return _scalar(v - sigma0 * _abs(v) * z / lugre_g(v, F_c, F_s, v_st))


def lugre_force(z: Any, dz: Any, sigma0: Any, sigma1: Any) -> Any:
    """LuGre friction force ``F_f = sigma0*z + sigma1*dz/dt`` (N) opposing the motion, docs/model.md §9."""
    return _scalar(sigma0 * z + sigma1 * dz)


def lugre_relax(z: Any, dy: Any, dt: Any, sigma0: Any, F_c: Any, F_s: Any, v_st: Any) -> Any:
    """The bristle state after ``dt`` at the held velocity ``v = dy/dt`` (m), docs/model.md §9.

    With ``v`` held the bristle ODE is linear in ``z`` and its solution is exact:
    ``z_ss + (z - z_ss)*exp(-sigma0*|v|/g(v)*dt)`` with ``z_ss = sign(v)*g(v)/sigma0``, written as
    ``z*e + sign(dy)*g/sigma0*(1 - e)``, ``e = exp(-sigma0*|dy|/g)``, which needs no division by
    ``v`` and tends to ``z + dy`` when ``sigma0*|dy|/g`` is small (the bristle moves with the
    carriage). Stable at any ``dt``: ``0 < e <= 1``. ``dy`` is the carriage's move over the step,
    so ``v`` is its mean velocity there.
    """
    g = lugre_g(dy / dt, F_c, F_s, v_st)
    decay = _exp(-sigma0 * _abs(dy) / g)
    return _scalar(z * decay + sign(dy) * g / sigma0 * (1.0 - decay))


def lugre_violation(params: dict[str, float]) -> tuple[str, str] | None:
    """``(name, why)`` when a bench with ``friction_model: lugre`` and ``params`` is outside the
    ranges of docs/model.md §9 that depend on other parameters, or ``None``.

    ``F_c >= 5`` N, ``F_s`` in ``F_c..2*F_c``, ``sigma1`` in ``0..2*sqrt(sigma0*M)`` N s/m (up to
    the bristle's critical damping); ``sigma0`` in 1e4..1e7 N/m and ``v_st`` in 1e-3..5e-2 m/s are
    the bounds of their rows in ``BENCH_PARAMETERS``, for either friction model.
    """
    lugre = "with friction_model lugre"
    F_c, F_s = params["F_c"], params["F_s"]
    if F_c < LUGRE_F_C_MIN:
        return "F_c", f"must be >= {LUGRE_F_C_MIN:g} N {lugre} (got {F_c:g})"
    if not F_c <= F_s <= 2.0 * F_c:
        return "F_s", f"must be in F_c..2*F_c = {F_c:g}..{2.0 * F_c:g} N {lugre} (got {F_s:g})"
    sigma1_max = 2.0 * math.sqrt(params["sigma0"] * params["M"])
    if not 0.0 <= params["sigma1"] <= sigma1_max:
        return "sigma1", (f"must be in 0..2*sqrt(sigma0*M) = 0..{sigma1_max:.6g} N s/m {lugre} "
                          f"(got {params['sigma1']:g})")
    return None


#: ``h_lim`` of the LuGre model as a fraction of the bristle's period scale ``sqrt(M/sigma0)``: with
#: damping up to ``3*sigma1/M`` (``|dz/dt| <= 3|v|`` since ``g`` varies by at most 2) and ``sigma1``
#: up to ``2*sqrt(sigma0*M)``, ``|lambda*h| <= 6*LUGRE_STEP`` stays inside RK4's real stability limit 2.78.
LUGRE_STEP = 0.25


def step_limit(h_max: Any, tau_valve: Any, F_c: Any, M: Any, v_s: Any, lugre: Any, sigma0: Any) -> Any:
    """Internal RK4 step limit ``h_lim`` (s), docs/model.md §3 and §9.

    ``h_lim = min(h_max, tau_valve/2 if tau_valve > 0, M*v_s/F_c if F_c > 0)``: half the valve
    lag and the friction's time constant ``M*v_s/F_c`` keep RK4 inside its stability region.
    With the LuGre friction (``lugre`` true) the tanh term is absent and ``0.25*sqrt(M/sigma0)``,
    a quarter of the bristle's time scale (:data:`LUGRE_STEP`), takes its place; the bristle's own
    fast relaxation needs no limit (:func:`lugre_relax` is exact).
    """
    big = 1e30
    lag = _where(tau_valve > 0, tau_valve / 2.0, big)
    fric = _where(F_c > 0, M * v_s / _fmax(F_c, 1e-300), big)
    bristle = LUGRE_STEP * _sqrt(M / sigma0)
    return _scalar(_fmin(h_max, _fmin(lag, _where(lugre, bristle, fric))))
