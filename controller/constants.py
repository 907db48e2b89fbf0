"""Every constant of the control law and the sensing chain, computed once, here (docs/controllers.md).

The law (:mod:`controller.sliding`), its sensing (:mod:`controller.sensing`) and its nominal model
(:mod:`controller.nominal`) call these functions when they are built; the compiled twin
(:mod:`controller.compiled`) copies what they computed into its C state. ``SlidingModeController.fmu``
computes them in C from its own parameters, since an importing tool may change a parameter before
initialisation: that C is *generated* from these same functions (:func:`c_derivation`, written into
the FMU's ``smc_constants.h``), by running them on symbols instead of floats. Each operation the
Python performs on a parameter becomes the same IEEE operation in C, in the same order (the C is
built with ``-ffp-contract=off``); ``ops.sqrt`` and ``ops.pow`` are ``sqrt`` (correctly rounded
everywhere) and the portable ``pm_pow`` of ``fmu_plant/c/portable_math.h`` on both sides; numbers
that do not depend on a parameter (the polynomial fit, Levant's lambdas, ``1/r``) are computed once
by Python and written as exact literals. So the FMU gives the Python bits for every parameter value
(tests/fmu/test_controller_fmu.py), and no formula is written twice.

The functions return the values of ``smc_state``'s constant fields by name
(:data:`controller.layout.SMC_STATE`). What selects a branch (the law, the sensing mode, the
differentiator's order, filtering order and Taylor terms, the delay) is an integer the C switches
on; a parameter's value can never decide a branch (the symbols refuse ``bool()``).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from fmu_plant import physics, portable

#: Levant's recursive coefficients ``lambda_0 .. lambda_5``: a differentiator of total order ``n``
#: uses ``lambda_n, ..., lambda_0`` from its first line to its last (A. Levant, "Higher-order
#: sliding modes, differentiation and output-feedback control", Int. J. Control 76, 2003, for
#: ``n <= 4``; A. Levant and M. Livne, "Robust exact filtering differentiators", European Journal
#: of Control 55, 2020, for ``n = 5``).
LEVANT_LAMBDAS = (1.1, 1.5, 2.0, 3.0, 5.0, 7.0)

#: How ``|e|^p`` is computed for each exponent ``p`` of the recursion, the same way in Python and
#: in C: ``sign`` (p = 0), ``sqrt`` (1/2), ``cbrt(e*e)`` (2/3), ``pow`` otherwise.
POWER_SIGN, POWER_SQRT, POWER_CBRT2, POWER_POW = 0, 1, 2, 3

#: The codes of ``smc_state.policy`` and ``smc_state.mode`` (the enums of ``sliding_mode.c``).
TWISTING, LINEAR, SWITCHING, CONTINUOUS = 0, 1, 2, 3
IDEAL, DIFFERENTIATOR, LINEAR_FILTER = 0, 1, 2


class FloatOps:
    """The functions of a derivation on floats (the Python law's)."""

    sqrt = staticmethod(math.sqrt)
    pow = staticmethod(portable.pow)

    @staticmethod
    def positive_any(*xs: float) -> bool:
        return any(x > 0.0 for x in xs)


FLOAT = FloatOps()


# ------------------------------------------------------------------------------------------
# The derivation
# ------------------------------------------------------------------------------------------


def law(policy: int, k1: Any, k2: Any, lam: Any, u_max: Any, eps_s: Any, eps_sd: Any, k_alpha: Any,
        Ts: Any) -> dict[str, Any]:
    """Eqs. (2), (8) and the command limit; the bands of eqs. (9) and (15) for the laws that have
    them, the rate and period of eq. (15)'s integrator for the continuous one (0 otherwise)."""
    out: dict[str, Any] = {"policy": policy, "k1": k1, "k2": k2, "lam": lam, "u_max": u_max}
    if policy in (SWITCHING, CONTINUOUS):
        out |= {"eps_s": eps_s, "eps_sd": eps_sd}
    if policy == CONTINUOUS:
        out |= {"k_alpha": k_alpha, "Ts_alpha": Ts}
    return out


def flow_gain(S: Any, k: Any, r: Any, T: Any, M: Any) -> Any:
    """``S*k*r*T/M``: the gain from a chamber's mass flow over its volume to ``sigma''`` (eq. 3)."""
    return S * k * r * T / M


def flow_coefficients(S: Any, k: Any, r: Any, T: Any, M: Any, C_max: Any, C_leak: Any, u_max: Any,
                      phi_scale: Any, psi_scale: Any, ops: Any = FLOAT) -> dict[str, tuple[Any, ...]]:
    """The coefficients, in increasing powers of ``p`` in bar, of ``flow_gain*phi``,
    ``flow_gain*psi_plus`` and ``flow_gain*psi_minus`` (docs/model.md §2.1 and §4): the polynomial
    fit's times the factors of :func:`fmu_plant.physics.flow_terms_poly` (``C_leak*sqrt(T0/T)``,
    ``C_max/u_max*sqrt(T0/T)``) and the uncertainty scales."""
    fit = physics.polynomial_fit()
    g = flow_gain(S, k, r, T, M)
    temp = ops.sqrt(physics.T0 / T)
    phi_c = phi_scale * C_leak * temp * g
    psi_c = psi_scale * C_max / u_max * temp * g
    return {
        "phi": tuple(phi_c * (ci - co) for ci, co in zip(fit.q_in, fit.q_out, strict=True)),
        "plus": tuple(psi_c * c for c in fit.q_in),
        "minus": tuple(psi_c * c for c in fit.q_out),
    }


def psi_terms(M: Any, S: Any, k: Any, b_v: Any, lam: Any) -> dict[str, Any]:
    """The factors of ``Psi_nom``'s velocity term, ``S^2*k/M``, and force term, ``(M*lam - b_v)/M^2``
    (eq. 3, docs/model.md §4)."""
    return {"c_v": S * S * k / M, "c_f": (M * lam - b_v) / (M * M)}


def _power_kind(num: int, den: int) -> int:
    if num == 0:
        return POWER_SIGN
    if (num, den) == (1, 2):
        return POWER_SQRT
    if (num, den) == (2, 3):
        return POWER_CBRT2
    return POWER_POW


def _root(L: Any, r: int, ops: Any) -> Any:
    """``L^(1/r)`` (``sqrt`` for r = 2, as the second-order differentiator always had it)."""
    if r == 1:
        return L
    if r == 2:
        return ops.sqrt(L)
    return ops.pow(L, 1.0 / r)


def levant(L: Any, Ts: Any, order: int, filter: int, taylor: bool, ops: Any = FLOAT) -> dict[str, Any]:
    """Levant's differentiator of ``order`` with ``filter`` filtering levels
    (:class:`controller.sensing.LevantDifferentiator`): per level ``j = 0 .. n`` (``n = order +
    filter``) the coefficient ``lambda_{n-j}*L^(1/(n+1-j))``, the exponent ``(n-j)/(n+1-j)`` and how
    the power is computed; the Taylor terms ``Ts^m/m!`` for ``m = 0 .. order`` (0 without them, and
    for ``m < 2``, unused)."""
    n = order + filter
    return {
        "n_levels": n + 1,
        "n_filter": filter,
        "coefficient": tuple(LEVANT_LAMBDAS[n - j] * _root(L, n + 1 - j, ops) for j in range(n + 1)),
        "exponent": tuple((n - j) / (n + 1 - j) for j in range(n + 1)),
        "power": tuple(_power_kind(n - j, n + 1 - j) for j in range(n + 1)),
        "taylor": tuple(portable.ipow(Ts, m) / math.factorial(m) if taylor and m >= 2 else 0.0
                        for m in range(order + 1)),
        "Ts": Ts,
    }


def state_variable_filter(w_f: Any, Ts: Any) -> dict[str, Any]:
    """The filter ``Y(s)/(s/w_f + 1)^3`` (:class:`controller.sensing.StateVariableFilter`): its
    characteristic polynomial's ``w_f^3``, ``3*w_f^2``, ``3*w_f``, the step and ``Ts^2/2``."""
    return {
        "svf": (portable.ipow(w_f, 3), 3.0 * portable.ipow(w_f, 2), 3.0 * w_f),
        "Ts": Ts,
        "half_Ts2": 0.5 * Ts * Ts,
    }


def sensor_corruption(y_noise: Any, y_quant: Any, p_noise: Any, p_quant: Any, ops: Any = FLOAT) -> dict[str, Any]:
    """Whether the measurements are corrupted at all (noise or quantisation), and the steps."""
    return {"corrupts": ops.positive_any(y_noise, y_quant, p_noise, p_quant), "y_quant": y_quant, "p_quant": p_quant}


# ------------------------------------------------------------------------------------------
# The FMU's parameters -> smc_state (the parts its generated C is made of)
# ------------------------------------------------------------------------------------------


def _law_part(p: Mapping[str, Any], ops: Any) -> dict[str, Any]:
    return law(p["type"], p["k1"], p["k2"], p["lam"], p["u_max"], p["eps_s"], p["eps_sd"], p["k_alpha"], p["Ts"])


def _nominal_part(p: Mapping[str, Any], ops: Any) -> dict[str, Any]:
    n = {key: p[f"nominal_{key}"] for key in ("M", "V0", "S", "b_v", "k", "r", "T", "C_max", "C_leak", "u_max",
                                               "phi_scale", "psi_scale")}
    return {
        **flow_coefficients(n["S"], n["k"], n["r"], n["T"], n["M"], n["C_max"], n["C_leak"], n["u_max"],
                            n["phi_scale"], n["psi_scale"], ops),
        "V0": n["V0"], "S": n["S"], **psi_terms(n["M"], n["S"], n["k"], n["b_v"], p["lam"]), "b_v": n["b_v"],
    }


def _sensing_part(p: Mapping[str, Any], ops: Any) -> dict[str, Any]:
    mode = p["sensing"]
    if mode == DIFFERENTIATOR:
        return {"mode": mode, **levant(p["L"], p["Ts"], p["order"], p["filter"], bool(p["taylor"]), ops)}
    if mode == LINEAR_FILTER:
        return {"mode": mode, **state_variable_filter(p["w_f"], p["Ts"])}
    return {"mode": mode}


def _noise_part(p: Mapping[str, Any], ops: Any) -> dict[str, Any]:
    return sensor_corruption(p["y_noise"], p["y_quant"], p["p_noise"], p["p_quant"], ops)


def _timing_part(p: Mapping[str, Any], ops: Any) -> dict[str, Any]:
    return {"delay": p["delay_samples"]}


#: ``SlidingModeController.fmu``'s derivation: what each part computes, and the Integer or
#: Enumeration parameters it branches on.
PARTS: tuple[tuple[str, tuple[str, ...], Callable[[Mapping[str, Any], Any], dict[str, Any]]], ...] = (
    ("the law, eqs. (2), (8), (9), (15)", ("type",), _law_part),
    ("the nominal model, docs/model.md §4", (), _nominal_part),
    ("the sensing chain", ("sensing", "order", "filter", "taylor"), _sensing_part),
    ("sensor noise and quantisation", (), _noise_part),
    ("timing (docs/model.md §9)", ("delay_samples",), _timing_part),
)


def smc_constants(p: Mapping[str, Any], ops: Any = FLOAT) -> dict[str, Any]:
    """``smc_state``'s constants for the FMU parameters ``p`` (by name): what the FMU's generated C
    computes from them."""
    out: dict[str, Any] = {}
    for _, _, part in PARTS:
        out |= part(p, ops)
    return out


# ------------------------------------------------------------------------------------------
# The same operations in C
# ------------------------------------------------------------------------------------------


class CExpr:
    """A double computed in C: the node of an expression tree that records, in order, the
    operations a derivation performs on it (Python's own evaluation order, so the C's)."""

    __slots__ = ("args", "op")

    def __init__(self, op: str, *args: Any) -> None:
        self.op = op  # "+", "-", "*", "/", "neg", a function's C name, a comparison, or a leaf's text
        self.args = args

    def __add__(self, other: Any) -> CExpr:
        return CExpr("+", self, other)

    def __radd__(self, other: Any) -> CExpr:
        return CExpr("+", other, self)

    def __sub__(self, other: Any) -> CExpr:
        return CExpr("-", self, other)

    def __rsub__(self, other: Any) -> CExpr:
        return CExpr("-", other, self)

    def __mul__(self, other: Any) -> CExpr:
        return CExpr("*", self, other)

    def __rmul__(self, other: Any) -> CExpr:
        return CExpr("*", other, self)

    def __truediv__(self, other: Any) -> CExpr:
        return CExpr("/", self, other)

    def __rtruediv__(self, other: Any) -> CExpr:
        return CExpr("/", other, self)

    def __neg__(self) -> CExpr:
        return CExpr("neg", self)

    def __bool__(self) -> bool:
        raise TypeError("a derivation branched on a parameter's value: branch on a selector (an integer) only")

    def _refuse(self, other: Any) -> bool:
        raise TypeError("a derivation compared a parameter's value: use ops.positive_any")

    __eq__ = __ne__ = __lt__ = __le__ = __gt__ = __ge__ = _refuse  # type: ignore[assignment]
    __hash__ = object.__hash__


class COps:
    """The functions of a derivation in C: what :class:`FloatOps` calls, by the same name."""

    @staticmethod
    def sqrt(x: Any) -> CExpr:
        return CExpr("sqrt", x)

    @staticmethod
    def pow(x: Any, y: Any) -> CExpr:
        return CExpr("pm_pow", x, y)

    @staticmethod
    def positive_any(*xs: Any) -> CExpr:
        return CExpr("||", *(CExpr(">", x, 0.0) for x in xs))


C_OPS = COps()


def _literal(x: Any) -> str:
    if isinstance(x, bool):
        return str(int(x))
    value = float(x)
    if not math.isfinite(value):
        raise ValueError(f"a derivation gave the constant {value!r}")
    return repr(value)


class _Emitter:
    """C statements for the values of one branch: a temporary for each expression used twice."""

    def __init__(self) -> None:
        self.lines: list[str] = []
        self.names: dict[int, str] = {}
        self.uses: dict[int, int] = {}

    def count(self, x: Any) -> None:
        if not isinstance(x, CExpr) or not x.args:
            return
        self.uses[id(x)] = self.uses.get(id(x), 0) + 1
        if self.uses[id(x)] == 1:
            for a in x.args:
                self.count(a)

    def text(self, x: Any) -> str:
        if not isinstance(x, CExpr):
            return _literal(x)
        if not x.args:
            return x.op
        if id(x) in self.names:
            return self.names[id(x)]
        a = [self.text(arg) for arg in x.args]
        if x.op == "neg":
            out = f"(-{a[0]})"
        elif x.op == "||":
            out = "(" + " || ".join(a) + ")"
        elif x.op in ("+", "-", "*", "/", ">"):
            out = f"({a[0]} {x.op} {a[1]})"
        else:
            out = f"{x.op}({', '.join(a)})"
        if self.uses.get(id(x), 0) > 1:
            name = f"t{len(self.names)}"
            self.names[id(x)] = name
            self.lines.append(f"const double {name} = {out};")
            return name
        return out


def _statements(values: Mapping[str, Any], types: Mapping[str, str]) -> list[str]:
    emitter = _Emitter()
    for value in values.values():
        for x in value if isinstance(value, tuple) else (value,):
            emitter.count(x)
    assignments = []
    for name, value in values.items():
        cast = "(int)" if types[name] == "int" else ""
        items = value if isinstance(value, tuple) else (value,)
        for i, x in enumerate(items):
            target = f"c->{name}[{i}]" if isinstance(value, tuple) else f"c->{name}"
            text = str(int(x)) if types[name] == "int" and not isinstance(x, CExpr) else emitter.text(x)
            assignments.append(f"{target} = {cast if isinstance(x, CExpr) else ''}{text};")
    if not emitter.lines:
        return assignments
    return ["{", *(f"    {line}" for line in emitter.lines + assignments), "}"]  # the temporaries' scope


def c_derivation(parameters: Sequence[str], domains: Mapping[str, Sequence[int]],
                 types: Mapping[str, str]) -> list[str]:
    """``smc_derive(c, p)``: :data:`PARTS` as C statements, each part traced once per value of its
    selectors (``domains``, the values of the Integer and Enumeration parameters) with the other
    ``parameters`` as symbols, as a ``switch`` where the branches differ. Returns 1 for a selector
    outside its values. ``types`` are the C types of ``smc_state``'s fields."""
    lines = [
        "/* Generated by controller.constants from its derivation (do not edit): smc_state's constants",
        " * from the parameters p, by the Python's operations in its order. 0, or 1 for a selector",
        " * outside its values. */",
        "static int smc_derive(smc_state *c, const double *p) {",
    ]
    symbols = {name: CExpr(f"p[P_{name}]") for name in parameters if name not in domains}
    for title, selectors, part in PARTS:
        lines.append(f"    /* {title} */")
        lines += _branches(part, selectors, {}, symbols, domains, types, "    ")
    lines += ["    return 0;", "}"]
    return lines


def _branches(part: Callable, selectors: tuple[str, ...], fixed: dict[str, int], symbols: Mapping[str, CExpr],
              domains: Mapping[str, Sequence[int]], types: Mapping[str, str], indent: str) -> list[str]:
    combinations = [dict(zip(selectors, values, strict=True))
                    for values in itertools.product(*(domains[s] for s in selectors))]
    bodies = [_statements(part({**symbols, **fixed, **combo}, C_OPS), types) for combo in combinations]
    if all(body == bodies[0] for body in bodies):
        return [indent + line for line in bodies[0]]
    head, rest = selectors[0], selectors[1:]
    lines = [f"{indent}switch ((int)p[P_{head}]) {{"]
    for value in domains[head]:
        lines.append(f"{indent}case {value}: {{")
        lines += _branches(part, rest, {**fixed, head: value}, symbols, domains, types, indent + "    ")
        lines += [f"{indent}    break;", f"{indent}}}"]
    lines += [f"{indent}default:", f"{indent}    return 1;", f"{indent}}}"]
    return lines
