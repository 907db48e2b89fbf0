"""The C state of the compiled law, ``smc_state``, as one table (docs/controllers.md, "The compiled twin").

:data:`SMC_STATE` lists the fields of ``smc_state`` in their order. From it come the C struct
(:func:`header`, the generated ``smc_state.h`` that ``controller/c/sliding_mode.c`` includes, in
the twin's build and in ``SlidingModeController.fmu``'s sources), the ctypes mirror
(:func:`ctypes_structure`, :class:`controller.compiled.State`) and the FMU's check of a restored
state (:func:`check_function`). No copy of the layout is kept by hand.

Each field has a role:

``constant``
    computed from the settings by :mod:`controller.constants` when the law is built; a restored FMU
    state must hold, bit for bit, what its parameters give;
``state``
    what the samples advance; ``check`` is the C condition a restored value must meet (``x`` the
    value, ``i`` its index in an array, ``c`` the struct);
``scratch``
    set by the caller before the samples that read it (the noise of the current chunk): the FMU
    clears them after each sample, so a restored state holds zeros there.
"""

from __future__ import annotations

import ctypes
import re
from dataclasses import dataclass
from typing import Literal

from . import constants

Role = Literal["constant", "state", "scratch"]

#: The differentiator's levels at most: order 3 plus filtering order 2, plus one.
MAX_LEVELS = 6

#: C type -> ctypes type of a field.
CTYPES = {"int": ctypes.c_int, "double": ctypes.c_double, "size_t": ctypes.c_size_t,
          "const double *": ctypes.POINTER(ctypes.c_double)}


@dataclass(frozen=True)
class Field:
    """One field of ``smc_state``: name, C type, length (arrays; 0 for a scalar), role, the C
    condition a restored ``state`` field meets, and the comment the header gives it (units)."""

    name: str
    type: str
    length: int = 0
    role: Role = "constant"
    check: str = ""
    comment: str = ""


#: The levels of the differentiator (or the filter's three states) a state uses; the others stay 0.
USED_LEVELS = "(c->mode == DIFFERENTIATOR ? c->n_levels : c->mode == LINEAR_FILTER ? 3 : 0)"

SMC_STATE: tuple[Field, ...] = (
    Field("policy", "int", comment="eq. (2), (8) and the command limit: the exponent policy (0 twisting, "
                                   "1 linear, 2 switching, 3 continuous)"),
    Field("k1", "double", comment="gain of eq. (8) on sigma (m/s3)"),
    Field("k2", "double", comment="gain of eq. (8) on sigma_dot (m/s3)"),
    Field("lam", "double", comment="slope of the sliding variable, eq. (2) (1/s)"),
    Field("u_max", "double", comment="command limit (V)"),
    Field("eps_s", "double", comment="eqs. (9) and (15): band on |sigma| (m/s), 0 for the laws without bands"),
    Field("eps_sd", "double", comment="band on |sigma_dot| (m/s2)"),
    Field("k_alpha", "double", comment="rate of eq. (15) (1/s), 0 unless continuous"),
    Field("Ts_alpha", "double", comment="period of eq. (15)'s integrator (s), 0 unless continuous"),
    Field("alpha", "double", role="state", check="x >= 0.0 && x <= 1.0",
          comment="the continuous exponent's state alpha_k, in [0, 1]"),
    Field("phi", "double", 6, comment="nominal model (docs/model.md §4): flow_gain*phi, in powers of p in bar"),
    Field("plus", "double", 6, comment="flow_gain*psi_plus"),
    Field("minus", "double", 6, comment="flow_gain*psi_minus"),
    Field("V0", "double", comment="half-cylinder volume (m3)"),
    Field("S", "double", comment="piston area (m2)"),
    Field("c_v", "double", comment="velocity term of Psi_nom, S^2*k/M"),
    Field("c_f", "double", comment="force term of Psi_nom, (M*lam - b_v)/M^2"),
    Field("b_v", "double", comment="viscous friction (N.s/m)"),
    Field("mode", "int", comment="sensing: 0 ideal, 1 differentiator, 2 linear filter"),
    Field("n_levels", "int", comment="the differentiator's levels n + 1 (n_filter filtering levels, then "
                                     "z_0 .. z_order)"),
    Field("n_filter", "int", comment="its filtering order"),
    Field("coefficient", "double", MAX_LEVELS, comment="per level: lambda_{n-j}*L^(1/(n+1-j))"),
    Field("exponent", "double", MAX_LEVELS, comment="per level: (n-j)/(n+1-j)"),
    Field("power", "int", MAX_LEVELS, comment="per level: how |e|^p is computed (controller.constants.POWER_*)"),
    Field("taylor", "double", MAX_LEVELS, comment="the Taylor terms Ts^m/m!"),
    Field("svf", "double", 3, comment="the linear filter's w_f^3, 3*w_f^2, 3*w_f"),
    Field("Ts", "double", comment="the estimators' Euler step (s)"),
    Field("half_Ts2", "double", comment="Ts^2/2 (s2)"),
    Field("s", "double", MAX_LEVELS, role="state",
          check=f"isfinite(x) && ((c->started && i < {USED_LEVELS}) || x == 0.0)",
          comment="the state: the differentiator's levels or the filter's x1, x2, x3 (0 before the first "
                  "sample and past the levels used)"),
    Field("started", "int", role="state", check="x == 0 || x == 1",
          comment="1 once the first sample has set the state"),
    Field("corrupts", "int", comment="sensing: 1 if there is noise or quantisation"),
    Field("noise_y", "const double *", role="scratch", comment="noise samples of the current chunk (m)"),
    Field("noise_pP", "const double *", role="scratch", comment="(Pa)"),
    Field("noise_pN", "const double *", role="scratch", comment="(Pa)"),
    Field("i_noise", "size_t", role="scratch", comment="the next sample of the chunk"),
    Field("n_noise", "size_t", role="scratch", comment="how many samples were drawn"),
    Field("y_quant", "double", comment="position quantisation step (m), 0: none"),
    Field("p_quant", "double", comment="pressure quantisation step (Pa), 0: none"),
    Field("delay", "int", comment="timing: delay_samples, 0 or 1"),
    Field("u_held", "double", role="state", check="isfinite(x) && fabs(x) <= c->u_max",
          comment="the command computed at the last sample, applied at this one (V)"),
)

FIELDS = {f.name: f for f in SMC_STATE}
CONSTANTS = tuple(f.name for f in SMC_STATE if f.role == "constant")
STATES = tuple(f.name for f in SMC_STATE if f.role == "state")


def _declaration(f: Field) -> str:
    star = f.type.endswith("*")
    base = f.type[:-1].rstrip() if star else f.type
    return f"{base} {'*' if star else ''}{f.name}{f'[{f.length}]' if f.length else ''};"


def header() -> str:
    """``smc_state.h``: the struct, field for field as :data:`SMC_STATE` gives it."""
    lines = [
        "/* Generated by controller.layout from its table SMC_STATE: do not edit. The state of the compiled",
        " * law (controller/c/sliding_mode.c), field for field, and the size of its arrays. */",
        "#ifndef SMC_STATE_H",
        "#define SMC_STATE_H",
        "",
        "#include <stddef.h>",
        "",
        f"#define MAX_LEVELS {MAX_LEVELS}",
        "/* the codes of policy, mode and power (controller.constants) */",
        "enum {" + ", ".join(f"{n} = {getattr(constants, n)}" for n in ("TWISTING", "LINEAR", "SWITCHING",
                                                                           "CONTINUOUS")) + "};",
        "enum {" + ", ".join(f"{n} = {getattr(constants, n)}" for n in ("IDEAL", "DIFFERENTIATOR",
                                                                           "LINEAR_FILTER")) + "};",
        "enum {" + ", ".join(f"{n} = {getattr(constants, n)}" for n in ("POWER_SIGN", "POWER_SQRT", "POWER_CBRT2",
                                                                           "POWER_POW")) + "};",
        "",
        "typedef struct {",
    ]
    for f in SMC_STATE:
        lines.append(f"    {_declaration(f):<34}/* {f.role}: {f.comment} */" if f.comment
                     else f"    {_declaration(f)}")
    lines += ["} smc_state;", "", "#endif /* SMC_STATE_H */", ""]
    return "\n".join(lines)


def ctypes_structure() -> type[ctypes.Structure]:
    """The ctypes mirror of ``smc_state``."""
    fields = [(f.name, CTYPES[f.type] * f.length if f.length else CTYPES[f.type]) for f in SMC_STATE]
    return type("State", (ctypes.Structure,), {"_fields_": fields, "__doc__": "``smc_state``, from the table "
                                               "controller.layout.SMC_STATE."})


def check_function() -> list[str]:
    """Two C functions: ``smc_state_out_of_range(c)``, the first state field of ``c`` outside its
    range, and ``smc_state_problem(c, derived)``, the first field of a restored ``c`` that is wrong:
    a constant other than ``derived``'s (what the parameters give) bit for bit, a scratch field not
    zero, a state out of its range. Each returns the field's name, or NULL."""
    lines = [
        "/* Generated by controller.layout from its table SMC_STATE: the first state field of c outside",
        " * its range, or NULL. */",
        "static const char *smc_state_out_of_range(const smc_state *c) {",
        "    int i;",
        "    (void)i;",
    ]
    for f in SMC_STATE:
        if f.role != "state":
            continue
        if f.length:
            lines.append(f"    for (i = 0; i < {f.length}; i++)")
            lines.append(f"        if (!({_substitute(f.check, f'c->{f.name}[i]')})) return \"{f.name}\";")
        else:
            lines.append(f"    if (!({_substitute(f.check, f'c->{f.name}')})) return \"{f.name}\";")
    lines += [
        "    return NULL;",
        "}",
        "",
        "/* Generated by controller.layout from its table SMC_STATE: the first field of the restored state c",
        " * that is wrong (a constant other than the parameters give, derived; a scratch field not cleared;",
        " * a state out of its range), or NULL. */",
        "static const char *smc_state_problem(const smc_state *c, const smc_state *derived) {",
        "    static const smc_state zero;",
    ]
    for f in SMC_STATE:
        other = {"constant": "derived->", "scratch": "zero."}.get(f.role)
        if other:
            lines.append(f"    if (memcmp(&c->{f.name}, &{other}{f.name}, sizeof c->{f.name})) return \"{f.name}\";")
    lines += ["    return smc_state_out_of_range(c); /* after the constants, which the ranges read */", "}"]
    return lines


def _substitute(check: str, value: str) -> str:
    """``check`` with the value ``x`` replaced by ``value`` (``x`` as a whole word only)."""
    return re.sub(r"\bx\b", value, check)
