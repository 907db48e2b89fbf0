"""Generate an FMU's build sources from a :class:`~fmu_plant.model.ModelDefinition`.

Three products, all written into a build folder (they are build products, never committed):

1. ``<id>_equations.c`` / ``.h``: the C of the model's CasADi functions, from
   :class:`casadi.CodeGenerator`, renamed with the model prefix (``<id>_rk4_substep``,
   ``<id>_outputs``, ``<id>_initial``, ``<id>_h_lim``, ``<id>_limits``). The wrapper calls them
   through CasADi's core API ``fname(arg, res, iw, w, mem)`` with the sizes of ``fname_work()``.
   For a model with selector parameters (:attr:`ModelDefinition.selectors`, the bench's
   ``flow_model`` and ``friction_model``), each function is generated once per combination of the
   values of the selectors it depends on, with the values substituted:
   ``<id>_rk4_substep_flow_model_0_friction_model_1``, ``<id>_h_lim_friction_model_0``.
2. ``model_config.h``: identifier, GUID, sizes ``N_X, N_U, N_P, N_Y``, the value-reference enum,
   the tables mapping each Real/Integer value reference to ``(kind, index)``, default start
   values, names for log messages, and the table ``MODEL_FUNCTION_ROWS`` of the functions to call:
   one row per combination of the selectors' values (``N_VARIANTS`` rows, the last selector
   varying fastest), a single row without selectors. It is the only model-specific input of the generic wrapper
   ``fmu_plant/c/fmi2_cs_wrapper.c``.
3. ``modelDescription.xml``: FMI 2.0 Co-Simulation, with units, log categories, source files and a
   ModelStructure whose dependencies come from the model's Jacobian sparsity
   (:meth:`ModelDefinition.output_dependencies`, :meth:`ModelDefinition.initial_dependencies`).

Value references are numbered per type (FMI 2.0): the Real variables in table order from 0, the
Integer variables (``flow_model``) from 0 too. The GUID is a hash of the model description's
content, so that a changed model is a different FMU.
"""

from __future__ import annotations

import hashlib
import math
import re
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import escape, quoteattr

import casadi as ca

from .model import ModelDefinition, Variable
from .physics import bound_violation

#: The CasADi functions of a model that the wrapper calls, in this order.
FUNCTIONS = ("rk4_substep", "outputs", "initial", "h_lim", "limits", "rhs", "directional")
WRAPPER_SOURCE = Path(__file__).parent / "c" / "fmi2_cs_wrapper.c"
#: What the CasADi and the sampled wrapper share (included by both, shipped in ``sources/``).
WRAPPER_CORE = Path(__file__).parent / "c" / "fmi2_wrapper_core.h"
#: The portable elementary functions the generated equations call (docs/model.md §5.1), shipped in ``sources/``.
PORTABLE_MATH = Path(__file__).parent / "c" / "portable_math.h"
LOG_CATEGORIES = {
    "logStatusWarning": "warnings: the state left the paper's operating domain (once per variable and side)",
    "logStatusError": "errors: refused calls and values, the state left the model's validity, wrong state",
    "logEvents": "informational messages: initialisation and reset (only with logging on)",
}
#: Unit strings of the variable table -> FMI 2.0 BaseUnit exponents (kg, m, s, A, K, mol, cd, rad).
BASE_UNITS: dict[str, dict[str, int]] = {
    "1": {},
    "V": {"kg": 1, "m": 2, "s": -3, "A": -1},
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "Pa": {"kg": 1, "m": -1, "s": -2},
    "N": {"kg": 1, "m": 1, "s": -2},
    "kg": {"kg": 1},
    "m2": {"m": 2},
    "m3": {"m": 3},
    "N.s/m": {"kg": 1, "s": -1},
    "J/(kg.K)": {"m": 2, "s": -2, "K": -1},
    "K": {"K": 1},
    "m3/(s.Pa)": {"kg": -1, "m": 4, "s": 1},
    "s": {"s": 1},
    "N/m": {"kg": 1, "s": -2},
    "N.s/m2": {"kg": 1, "m": -1, "s": -1},
    "kg/m3": {"kg": 1, "m": -3},
    "V/N": {"kg": 0, "m": 1, "s": -1, "A": -1},
    "V/(N.s)": {"m": 1, "s": -2, "A": -1},
    "V.s/N": {"m": 1, "A": -1},
    "N.s": {"kg": 1, "m": 1, "s": -1},
    "Pa/s": {"kg": 1, "m": -1, "s": -3},
    "V/s": {"kg": 1, "m": 2, "s": -4, "A": -1},
    "m/s3": {"m": 1, "s": -3},
    "1/s": {"s": -1},
    "Hz": {"s": -1},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
}


#: Display units of modelDescription.xml: unit -> (display unit, factor), value_display = factor*value.
DISPLAY_UNITS: dict[str, tuple[str, float]] = {"Pa": ("bar", 1e-5), "m": ("mm", 1e3), "m/s": ("mm/s", 1e3)}


@dataclass(frozen=True)
class Provenance:
    """The attributes of ``fmiModelDescription`` that say where an FMU comes from."""

    version: str
    author: str
    license: str
    generation_date: str = ""  # xs:dateTime; left out of the GUID, so a date alone changes no GUID


@dataclass(frozen=True)
class GeneratedSources:
    """Paths of the generated files of one model, and its GUID."""

    model_identifier: str
    guid: str
    source_dir: Path
    equations_c: Path
    equations_h: Path
    model_config_h: Path
    model_description: Path


# ----------------------------------------------------------------------------------------------
# Value references
# ----------------------------------------------------------------------------------------------


def base_type(v: Variable) -> str:
    """The FMI 2.0 base type of ``v``: an Enumeration is read and set as an Integer."""
    return "Integer" if v.type == "Enumeration" else v.type


def value_references(model: ModelDefinition) -> dict[str, int]:
    """Value reference of each variable: numbered per type, in table order."""
    counters: dict[str, int] = {}
    refs: dict[str, int] = {}
    for v in model.variables:
        refs[v.name] = counters.get(base_type(v), 0)
        counters[base_type(v)] = refs[v.name] + 1
    return refs


def _kind_and_index(model: ModelDefinition, v: Variable) -> tuple[str, int]:
    """Where the wrapper finds a variable: input ``u``, parameter ``p``, calculated ``y`` or constant."""
    if v.causality == "input":
        return "KIND_INPUT", model.inputs.index(v.name)
    if v.causality == "parameter":
        return "KIND_PARAMETER", model.parameters.index(v.name)
    if v.variability == "constant":
        return "KIND_CONSTANT", [c.name for c in model.constants].index(v.name)
    if v.name in model.state_locals:
        return "KIND_STATE", model.states.index(v.state)  # type: ignore[arg-type]
    if v.name in model.derivative_locals:
        return "KIND_DERIVATIVE", model.states.index(v.derivative)  # type: ignore[arg-type]
    return "KIND_CALCULATED", model.calculated.index(v.name)


# ----------------------------------------------------------------------------------------------
# 1. The C of the equations
# ----------------------------------------------------------------------------------------------


def c_function_name(model: ModelDefinition, name: str, values: dict[str, int] | None = None) -> str:
    """``<id>_<name>``, or ``<id>_<name>_<selector>_<value>...`` for a specialised function."""
    suffix = "".join(f"_{selector}_{value}" for selector, value in (values or {}).items())
    return f"{model.name}_{name}{suffix}"


def _own_values(model: ModelDefinition, name: str, variant: dict[str, int]) -> dict[str, int]:
    """The values of ``variant`` of the selectors the function ``name`` depends on."""
    return {s: variant[s] for s in model.selectors_of(name)}


def function_variants(model: ModelDefinition) -> list[dict[str, str]]:
    """The rows of the wrapper's function table: for each variant, the C name of each function.

    A model without selectors has one row. A function names only the selectors it depends on, so
    rows that differ in another selector share it.
    """
    return [
        {name: c_function_name(model, name, _own_values(model, name, variant)) for name in FUNCTIONS}
        for variant in model.variants()
    ]


def prefixed_function(model: ModelDefinition, name: str, values: dict[str, int] | None = None) -> ca.Function:
    """The model's CasADi function ``name`` renamed ``<id>_<name>`` with dense outputs.

    Dense outputs make the generated function write every entry of its result, so the wrapper's
    arrays map one to one onto the variable table. With ``values``, the function is the one
    specialised for those values of the selector parameters (:meth:`ModelDefinition.specialised`).
    """
    fn: ca.Function = model.specialised(name, values) if values else getattr(model, name)
    sym_in = fn.sx_in()
    sym_out = [ca.densify(o) for o in fn.call(sym_in)]
    return ca.Function(c_function_name(model, name, values), sym_in, sym_out, fn.name_in(), fn.name_out())


#: CasADi's ``casadi_fmax``/``casadi_fmin`` return libm's ``fmax``/``fmin``, which the compiler
#: cannot inline without ``-ffinite-math-only`` (NaN rules): a library call for every min/max of
#: the RK4 substep, half its cost. They are replaced by the same C99 rule written out (the larger,
#: resp. smaller, operand; the one that is not NaN; ``y`` when they are equal, ``+-0`` included,
#: as glibc's x86-64 ``fmax``/``fmin`` do), which compiles to a few branch-free instructions and
#: gives the same bits on every platform.
INLINE_MIN_MAX = {
    "  return fmax(x, y);\n": "  return x > y || y != y ? x : y; /* fmax, inlined by fmu_plant.codegen */\n",
    "  return fmin(x, y);\n": "  return x < y || y != y ? x : y; /* fmin, inlined by fmu_plant.codegen */\n",
}


#: The C library's functions that CasADi's generated C may call whose last bit a platform may
#: choose: each is replaced by its portable twin of ``portable_math.h`` (:func:`portable_calls`).
PORTABLE_CALLS = {"exp": "pm_exp", "log": "pm_log", "tanh": "pm_tanh", "sin": "pm_sin", "cos": "pm_cos",
                  "cbrt": "pm_cbrt", "expm1": "pm_expm1"}
#: Functions of the C library that are exact on every IEEE 754 platform, so may stay.
EXACT_CALLS = ("sqrt", "fabs", "floor", "ceil", "fmin", "fmax", "copysign", "ldexp", "frexp")
_CALL = re.compile(r"(?<![\w.])([a-z][a-z0-9]*)\(")
_C_LIBRARY_MATH = ("exp", "exp2", "expm1", "log", "log2", "log10", "log1p", "pow", "tanh", "sinh", "cosh",
                   "asinh", "acosh", "atanh", "sin", "cos", "tan", "asin", "acos", "atan", "atan2", "cbrt",
                   "erf", "erfc", "hypot", "tgamma", "lgamma")


def portable_calls(c_text: str) -> str:
    """``c_text`` calling ``portable_math.h`` instead of the C library's transcendental functions.

    The bench's closed loop is chaotic, so one last bit that a CPU's libm variant gives otherwise
    becomes another trajectory (docs/model.md §5.1). Raises ``ValueError`` if a C library function
    with no portable twin is left (``pow``, ``atan2``, ...: give it one first)."""
    c_text = _CALL.sub(lambda m: f"{PORTABLE_CALLS[m.group(1)]}(" if m.group(1) in PORTABLE_CALLS else m.group(0),
                       c_text)
    left = sorted({m.group(1) for m in _CALL.finditer(c_text)} & set(_C_LIBRARY_MATH))
    if left:
        raise ValueError(f"the generated C calls {', '.join(left)} of the C library, which has no portable twin "
                         f"in {PORTABLE_MATH.name}: its last bit would depend on the platform")
    include = f'#include "{PORTABLE_MATH.name}"\n'
    return c_text if include in c_text else c_text.replace("#include <math.h>\n", f"#include <math.h>\n\n{include}", 1)


def inline_min_max(c_text: str) -> str:
    """``c_text`` with CasADi's ``casadi_fmax``/``casadi_fmin`` inlined (:data:`INLINE_MIN_MAX`)."""
    for call, inline in INLINE_MIN_MAX.items():
        if c_text.count(call) > 1:
            n = c_text.count(call)
            raise ValueError(f"the generated C has {n} lines {call.strip()!r}, expected at most one")
        c_text = c_text.replace(call, inline)
    return c_text


#: A function definition of CasADi's generated C, on one line: ``int f(int a, double* b) {``.
_DEFINITION = re.compile(r"^(?:static |CASADI_SYMBOL_EXPORT )?[A-Za-z_][\w ]*[ *](\w+)\(([^()]*)\) \{$")


def mark_unused_parameters(c_text: str) -> str:
    """``c_text`` with ``(void)name;`` opening each function for each parameter its body never uses.

    CasADi's generated functions share one signature (``arg, res, iw, w, mem``) whether or not
    they use every argument; the casts make ``-Wall -Wextra`` (``-Wunused-parameter``) quiet
    without hiding any other warning.
    """
    lines = c_text.split("\n")
    out: list[str] = []
    i = 0
    while i < len(lines):
        line = lines[i]
        out.append(line)
        match = _DEFINITION.match(line)
        i += 1
        if not match or match.group(2).strip() in ("", "void"):
            continue
        end = lines.index("}", i)  # the generated C closes a function with "}" alone on its line
        body = "\n".join(lines[i:end])
        names = [re.findall(r"\w+", param)[-1] for param in match.group(2).split(",")]
        out += [f"  (void){name};" for name in names if not re.search(rf"\b{name}\b", body)]
    return "\n".join(out)


def generate_equations(model: ModelDefinition, out_dir: Path) -> tuple[Path, Path]:
    """Write ``<id>_equations.c`` and ``.h`` with CasADi's code generator (min/max inlined, unused
    parameters marked, the portable functions called: :func:`portable_calls`)."""
    base = f"{model.name}_equations"
    cg = ca.CodeGenerator(f"{base}.c", {"with_header": True})
    for name in FUNCTIONS:
        own = [_own_values(model, name, variant) for variant in model.variants()]
        for values in [v for i, v in enumerate(own) if v not in own[:i]]:  # each specialisation once
            cg.add(prefixed_function(model, name, values))
    cg.generate(str(out_dir) + "/")
    eq_c = out_dir / f"{base}.c"
    eq_c.write_text(portable_calls(mark_unused_parameters(inline_min_max(eq_c.read_text()))))
    return eq_c, out_dir / f"{base}.h"


# ----------------------------------------------------------------------------------------------
# 2. model_config.h
# ----------------------------------------------------------------------------------------------


def c_double(x: float) -> str:
    return repr(float(x)) if float(x) == float(x) else "NAN"


def c_string(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _c_bound(x: float) -> str:
    return "INFINITY" if x == math.inf else "-INFINITY" if x == -math.inf else c_double(x)


def var_table(model: ModelDefinition, type_: str) -> list[str]:
    """Rows ``{kind, index, name, unit, min, max, open_min}`` of the variables of type ``type_``."""
    rows = []
    for v in model.variables:
        if base_type(v) == type_:
            kind, index = _kind_and_index(model, v)
            rows.append(
                f"    {{{kind}, {index}, {c_string(v.name)}, {c_string(v.unit)}, {_c_bound(v.minimum)}, "
                f"{_c_bound(v.maximum)}, {int(v.open_minimum)}}},"
            )
    return rows


def _limit_table(model: ModelDefinition) -> list[str]:
    """The ``model_config.h`` lines of the limits (rows of ``limits(x, p)``), or ``NO_LIMITS``."""
    rows = model.limits_list
    if not rows:
        return ["#define N_LIMITS 0", "#define NO_LIMITS 1"]
    return [
        "/* The rows of limits(x, p): values l[i], lower bounds l[N_LIMITS + i], upper l[2*N_LIMITS + i]. */",
        f"#define N_LIMITS {len(rows)}",
        "static const LimitInfo LIMITS[N_LIMITS] = {",
        *[f"    {{{c_string(r.name)}, {c_string(r.unit)}, LIMIT_{r.kind.upper()}, {int(r.strict)}}}," for r in rows],
        "};",
    ]


def _function_table(model: ModelDefinition, rows: list[dict[str, str]]) -> list[str]:
    """The ``model_config.h`` lines of the function table (and of the selectors, if any)."""
    lines = [
        "/* The model's CasADi functions (core API: fname(arg, res, iw, w, mem), fname_work), one row",
        f" * per variant, in the order {', '.join(FUNCTIONS)}.",
    ]
    if not model.selectors:
        lines.append(" * A single variant: the model has no selector parameter. */")
    else:
        values = [model.selector_values(s) for s in model.selectors]
        lines += [
            f" * Rows for the Integer parameters {', '.join(model.selectors)} (p[SELECTOR_INDEX[k]]): row",
            " * sum_k (value_k - SELECTOR_MIN[k]) * prod_{j>k} SELECTOR_COUNT[j], the last varying fastest;",
            " * the wrapper selects the row whenever one of them is set, reset or restored. */",
            f"#define N_SELECTORS {len(model.selectors)}",
            "static const int SELECTOR_INDEX[N_SELECTORS] = {"
            + ", ".join(str(model.parameters.index(s)) for s in model.selectors) + "};",
            "static const int SELECTOR_MIN[N_SELECTORS] = {" + ", ".join(str(v[0]) for v in values) + "};",
            "static const int SELECTOR_COUNT[N_SELECTORS] = {" + ", ".join(str(len(v)) for v in values) + "};",
        ]
    lines += [f"#define N_VARIANTS {len(rows)}", "#define MODEL_FUNCTION_ROWS \\"]
    table = []  # the macro's lines end in a backslash, its cells and rows are comma separated
    for row in rows:
        cells = [f"CASADI_FUNCTION({row[name]})" for name in FUNCTIONS]
        table.append("    {" + ", \\\n     ".join(cells) + "}")
    lines.append(", \\\n".join(table))
    return lines


def model_config_header(model: ModelDefinition, guid: str) -> str:
    """The text of ``model_config.h`` for ``model``."""
    refs = value_references(model)
    n = {
        "N_X": len(model.states), "N_U": len(model.inputs), "N_P": len(model.parameters),
        "N_Y": len(model.calculated), "N_CONST": len(model.constants),
        "N_REAL": sum(v.type == "Real" for v in model.variables),
        "N_INTEGER": sum(v.type == "Integer" for v in model.variables),
    }
    ints = [v for v in model.variables if v.type == "Integer"]
    rows = function_variants(model)
    lines = [
        f"/* Generated by fmu_plant.codegen from the ModelDefinition {model.name}: do not edit. */",
        "#ifndef MODEL_CONFIG_H",
        "#define MODEL_CONFIG_H",
        "",
        f'#include "{model.name}_equations.h"',
        "",
        f"#define MODEL_IDENTIFIER {model.name}",
        f"#define MODEL_GUID {c_string(guid)}",
        *[f"#define {k} {v}" for k, v in n.items()],
        "",
        *_function_table(model, rows),
        "",
        *_limit_table(model),
        "",
        "/* Real value references. */",
        "typedef enum {",
        *[f"    vr_{re.sub(r'[^0-9A-Za-z_]', '_', v.name).strip('_')} = {refs[v.name]}," for v in model.variables
          if v.type == "Real"],
        "} RealValueReference;",
        "",
        "/* Integer value references (numbered separately, FMI 2.0 value references are per type). */",
        "typedef enum {",
        *([f"    vr_int_{v.name} = {refs[v.name]}," for v in ints] or ["    vr_int_none_ = -1,"]),
        "} IntegerValueReference;",
        "",
        "/* Where each variable lives: kind (input u, parameter p, calculated y, constant) and index. */",
        "static const VariableInfo REAL_VARIABLES[N_REAL] = {",
        *var_table(model, "Real"),
        "};",
    ]
    if ints:
        lines += [
            "static const VariableInfo INTEGER_VARIABLES[N_INTEGER] = {",
            *var_table(model, "Integer"),
            "};",
            "/* Allowed range of each Integer variable (its documented values). */",
            "static const int INTEGER_MIN[N_INTEGER] = {"
            + ", ".join(str(min(v.enum or {0: ""})) for v in ints) + "};",
            "static const int INTEGER_MAX[N_INTEGER] = {"
            + ", ".join(str(max(v.enum or {0: ""})) for v in ints) + "};",
        ]
    else:
        lines += ["#define NO_INTEGER_VARIABLES 1"]
    defaults = model.defaults()
    lines += [
        "",
        "/* Default start values. */",
        "static const double U_START[N_U] = {"
        + ", ".join(c_double(model.variable(n).start or 0.0) for n in model.inputs) + "};",
        "static const double P_START[N_P] = {"
        + ", ".join(c_double(defaults[n]) for n in model.parameters) + "};",
    ]
    if model.constants:
        lines.append(
            "static const double CONSTANTS[N_CONST] = {"
            + ", ".join(c_double(c.start) for c in model.constants) + "};"  # type: ignore[arg-type]
        )
    else:
        lines.append("#define NO_CONSTANTS 1")
    state_vr = {model.state_variable(s): i for i, s in enumerate(model.states)} if model.model_exchange else {}
    lines += [
        "/* For each Real value reference, the state it holds or -1 (the directional derivatives' seeds). */",
        "static const int STATE_OF_REAL[N_REAL] = {"
        + ", ".join(str(state_vr.get(v.name, -1)) for v in model.variables if v.type == "Real") + "};",
    ]
    if model.model_exchange:
        lines += [
            "/* Model Exchange is offered; the nominal of each state. */",
            "#define MODEL_EXCHANGE 1",
            "static const double STATE_NOMINALS[N_X] = {"
            + ", ".join(c_double(_nominal(model.variable(model.state_variable(s)))) for s in model.states) + "};",
        ]
    lines += [
        "static const char *const STATE_NAMES[N_X] = {"
        + ", ".join(c_string(s) for s in model.states) + "};",
        "",
        "#endif /* MODEL_CONFIG_H */",
        "",
    ]
    return "\n".join(lines)


# ----------------------------------------------------------------------------------------------
# 3. modelDescription.xml
# ----------------------------------------------------------------------------------------------


def _initial(v: Variable) -> str | None:
    if v.causality == "input":
        return None
    if v.causality == "parameter" or v.variability == "constant":
        return "exact"
    return "calculated"


def _start_text(v: Variable) -> str:
    if base_type(v) == "Integer":
        return str(int(v.start))  # type: ignore[arg-type]
    return repr(float(v.start))  # type: ignore[arg-type]


def _description(v: Variable) -> str:
    """The table's description, with the meaning of each value of an enumeration and an open
    minimum (``min`` in the XML is inclusive: ``M > 0`` is ``min="0.0"`` plus "(> 0)")."""
    if v.enum:
        values = [f"{k} = {name}" for k, name in sorted(v.enum.items())]
        if not all(value in v.description for value in values):
            return f"{v.description} ({', '.join(values)})"
    if v.open_minimum:
        return f"{v.description} (> {v.minimum:g})"
    return v.description


def _nominal(v: Variable) -> float:
    """FMI ``nominal``: the table's, else ``|start|``, else 1."""
    if v.nominal is not None:
        return float(v.nominal)
    return abs(float(v.start)) if v.start else 1.0  # type: ignore[arg-type]


def _scalar_variable(v: Variable, ref: int, index: int, derivative_of: int | None = None) -> str:
    attrs = [
        f"name={quoteattr(v.name)}", f"valueReference=\"{ref}\"", f"description={quoteattr(_description(v))}",
        f"causality=\"{v.causality}\"", f"variability=\"{v.variability}\"",
    ]
    initial = _initial(v)
    if initial:
        attrs.append(f"initial=\"{initial}\"")
    type_attrs = []
    if v.type == "Real" and v.unit:
        type_attrs.append(f"unit={quoteattr(v.unit)}")
        if v.unit in DISPLAY_UNITS:
            type_attrs.append(f"displayUnit={quoteattr(DISPLAY_UNITS[v.unit][0])}")
    if v.type == "Real" and v.causality in ("parameter", "input"):
        type_attrs += [f'{k}="{x!r}"' for k, x in (("min", v.minimum), ("max", v.maximum)) if math.isfinite(x)]
    if v.type == "Real" and (v.causality in ("parameter", "input") or v.nominal is not None):
        type_attrs.append(f'nominal="{_nominal(v)!r}"')
    if v.derivative is not None and derivative_of is not None:
        type_attrs.append(f'derivative="{derivative_of}"')
    if v.type == "Integer" and v.enum:
        type_attrs += [f"min=\"{min(v.enum)}\"", f"max=\"{max(v.enum)}\""]
    if v.type == "Enumeration":
        type_attrs.insert(0, f"declaredType={quoteattr(enumeration_type(v))}")
    if v.start is not None and initial != "calculated":
        type_attrs.append(f"start=\"{_start_text(v)}\"")
    return (
        f"    <!-- index {index} -->\n"
        f"    <ScalarVariable {' '.join(attrs)}>\n"
        f"      <{v.type}{' ' if type_attrs else ''}{' '.join(type_attrs)}/>\n"
        f"    </ScalarVariable>"
    )


def _unit_definitions(model: ModelDefinition) -> list[str]:
    units = sorted({v.unit for v in model.variables if v.type == "Real" and v.unit})
    lines = ["  <UnitDefinitions>"]
    for unit in units:
        if unit not in BASE_UNITS:
            raise ValueError(f"{model.name}: unit {unit!r} has no base-unit definition in codegen.BASE_UNITS")
        exps = " ".join(f'{k}="{e}"' for k, e in BASE_UNITS[unit].items() if e)
        display = ""
        if unit in DISPLAY_UNITS:
            name, factor = DISPLAY_UNITS[unit]
            display = f"<DisplayUnit name={quoteattr(name)} factor=\"{factor!r}\"/>"
        lines.append(f"    <Unit name={quoteattr(unit)}><BaseUnit{' ' if exps else ''}{exps}/>{display}</Unit>")
    lines.append("  </UnitDefinitions>")
    return lines


def enumeration_type(v: Variable) -> str:
    """The name of the TypeDefinitions entry of the Enumeration variable ``v``."""
    return f"{v.name[0].upper()}{v.name[1:]}Type"


def _type_definitions(model: ModelDefinition) -> list[str]:
    enums = [v for v in model.variables if v.type == "Enumeration"]
    if not enums:
        return []
    lines = ["  <TypeDefinitions>"]
    for v in enums:
        lines += [f"    <SimpleType name={quoteattr(enumeration_type(v))}>", "      <Enumeration>"]
        lines += [f"        <Item name={quoteattr(n)} value=\"{k}\"/>" for k, n in sorted((v.enum or {}).items())]
        lines += ["      </Enumeration>", "    </SimpleType>"]
    return [*lines, "  </TypeDefinitions>"]


def model_description_xml(model: ModelDefinition, guid: str, source_files: list[str], provenance: Provenance) -> str:
    """The text of ``modelDescription.xml`` for ``model``: FMI 2.0 Co-Simulation, and Model Exchange
    when the model offers it (one FMU with both interfaces, as the Reference FMUs are)."""
    refs = value_references(model)
    index = {v.name: i + 1 for i, v in enumerate(model.variables)}  # ModelStructure indices are 1-based
    out_deps = model.output_dependencies()
    init_deps = model.initial_dependencies()
    outputs = [v.name for v in model.variables if v.causality == "output"]
    derivatives: dict[str, list[str]] = {}
    initial_unknowns = dict.fromkeys(outputs)
    attributes = (
        ' canGetAndSetFMUstate="true" canSerializeFMUstate="true" canNotUseMemoryManagementFunctions="false"'
        # the hand-written models (fmu_plant.handwritten) have no Jacobian to give
        + (' providesDirectionalDerivative="true"' if getattr(model, "provides_directional_derivative", True) else "")
    )
    sources = ["    <SourceFiles>", *[f"      <File name={quoteattr(f)}/>" for f in source_files], "    </SourceFiles>"]
    model_exchange: list[str] = []
    if model.model_exchange:
        model.check_model_exchange()
        derivatives = model.derivative_dependencies()
        init_deps = {**init_deps, **model.initial_state_dependencies()}
        initial_unknowns.update(dict.fromkeys(model.state_variable(s) for s in model.states))
        initial_unknowns.update(dict.fromkeys(derivatives))
        model_exchange = [f'  <ModelExchange modelIdentifier="{model.name}"{attributes}>', *sources,
                          "  </ModelExchange>"]
    derivative_of = (
        {model.derivative_variable(s): index[model.state_variable(s)] for s in model.states}
        if model.model_exchange else {}
    )

    def deps(names: list[str]) -> str:
        return " ".join(str(index[n]) for n in sorted(names, key=index.__getitem__))

    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        "<fmiModelDescription",
        '  fmiVersion="2.0"',
        f"  modelName={quoteattr(model.name)}",
        f"  guid={quoteattr(guid)}",
        f"  description={quoteattr(model.description)}",
        f"  author={quoteattr(provenance.author)}",
        f"  version={quoteattr(provenance.version)}",
        f"  license={quoteattr(provenance.license)}",
        '  generationTool="fmu_plant (CasADi ' + ca.__version__ + ')"',
        *([f"  generationDateAndTime={quoteattr(provenance.generation_date)}"] if provenance.generation_date else []),
        '  variableNamingConvention="flat"',
        '  numberOfEventIndicators="0">',
        *model_exchange,
        f'  <CoSimulation modelIdentifier="{model.name}" canHandleVariableCommunicationStepSize="true"{attributes}>',
        *sources,
        "  </CoSimulation>",
        *_unit_definitions(model),
        *_type_definitions(model),
        "  <LogCategories>",
        *[f"    <Category name=\"{k}\" description={quoteattr(d)}/>" for k, d in LOG_CATEGORIES.items()],
        "  </LogCategories>",
        "  <DefaultExperiment startTime=\"0.0\" stopTime=\"1.0\" stepSize=\"0.0002\"/>",
        "  <ModelVariables>",
        *[_scalar_variable(v, refs[v.name], index[v.name], derivative_of.get(v.name)) for v in model.variables],
        "  </ModelVariables>",
        "  <ModelStructure>",
        "    <Outputs>",
        *[f"      <Unknown index=\"{index[n]}\" dependencies=\"{deps(out_deps[n])}\"/>" for n in outputs],
        "    </Outputs>",
        *(["    <Derivatives>"] if derivatives else []),
        *[f"      <Unknown index=\"{index[n]}\" dependencies=\"{deps(d)}\"/>" for n, d in derivatives.items()],
        *(["    </Derivatives>"] if derivatives else []),
        "    <InitialUnknowns>",  # in the order of the variables, as FMI 2.0 requires
        *[f"      <Unknown index=\"{index[n]}\" dependencies=\"{deps(init_deps[n])}\"/>"
          for n in sorted(initial_unknowns, key=index.__getitem__)],
        "    </InitialUnknowns>",
        "  </ModelStructure>",
        "</fmiModelDescription>",
        "",
    ]
    return "\n".join(lines)


def guid_of(text_without_guid: str) -> str:
    """A GUID-shaped SHA-256 digest of the model description's content."""
    h = hashlib.sha256(text_without_guid.encode()).hexdigest()
    return "{" + f"{h[:8]}-{h[8:12]}-{h[12:16]}-{h[16:20]}-{h[20:32]}" + "}"


# ----------------------------------------------------------------------------------------------
# All of it
# ----------------------------------------------------------------------------------------------


def generate(model: ModelDefinition, source_dir: Path, provenance: Provenance) -> GeneratedSources:
    """Write the equations' C, ``model_config.h`` and ``modelDescription.xml`` of ``model``.

    ``source_dir`` receives the C sources and headers (it becomes the FMU's ``sources/``);
    ``modelDescription.xml`` is written beside it, into ``source_dir.parent``.
    """
    for v in model.variables:  # the wrapper trusts its defaults: they must be allowed values
        if v.type == "Real" and v.start is not None and v.causality in ("parameter", "input"):
            why = bound_violation(float(v.start), v.minimum, v.maximum, v.open_minimum, v.unit)
            if why:
                raise ValueError(f"{model.name}: the default {v.name} = {v.start} {why}")
    source_dir.mkdir(parents=True, exist_ok=True)
    eq_c, eq_h = generate_equations(model, source_dir)
    source_files = [WRAPPER_SOURCE.name, eq_c.name]
    undated = Provenance(provenance.version, provenance.author, provenance.license)
    guid = guid_of(model_description_xml(model, "", source_files, undated) + eq_c.read_text())
    xml_path = source_dir.parent / "modelDescription.xml"
    xml_path.write_text(model_description_xml(model, guid, source_files, provenance))
    config = source_dir / "model_config.h"
    config.write_text(model_config_header(model, guid))
    return GeneratedSources(model.name, guid, source_dir, eq_c, eq_h, config, xml_path)


def escape_html(text: str) -> str:
    """HTML-escape ``text`` (shared by :mod:`fmu_plant.documentation`)."""
    return escape(text)
