"""The control side's two FMUs: ``PaperReference`` and ``SlidingModeController``.

Both are hand-written C models packaged by :mod:`fmu_plant.handwritten` (the generic sampled
wrapper, the generation of ``modelDescription.xml``, ``model_config.h`` and the documentation
page); this module gives their variable tables, declared dependencies and constants, from the
controller package's own tables, so that no number is written twice.

``PaperReference`` (no inputs)
    ``y_ref`` and its first three derivatives, the paper's position reference
    (:func:`controller.reference.paper_position_reference`, the segments written into
    ``model_config.h`` from it), and the load reference ``F_ref = F_offset + F_amplitude
    sin(2 pi F_frequency t + F_phase)``, evaluated at the FMU's time as the master evaluates them.
``SlidingModeController``
    ``controller/c/sliding_mode.c``, the compiled twin of the Python law (eqs. 2, 5, 8, 9, 15),
    sampled every ``Ts``. Its parameters are the law's and the sensing chain's settings (defaults,
    units and allowed values from :mod:`controller.settings`) and the nominal model's physical
    parameters (defaults from :func:`controller.nominal.nominal_parameters`, ranges from
    :data:`fmu_plant.physics.BENCH_PARAMETERS`). Its ``smc_constants.h`` computes ``smc_state``'s
    constants from them with C generated from :mod:`controller.constants` (the polynomial fit's
    coefficients, :func:`fmu_plant.physics.polynomial_fit`, folded in as constants of the build), and
    its ``smc_state.h`` is :mod:`controller.layout`'s. Sensor noise is drawn in C: xoshiro256**
    (Blackman and Vigna) seeded through splitmix64 from ``seed``, normal samples by Marsaglia's
    polar method (docs/model.md §9).

``RECIPES`` gives them to :func:`fmu_plant.build.build_fmus` (the four FMUs together:
:func:`cosim.fmus.build_all`).
"""

from __future__ import annotations

import dataclasses
import inspect
import math
from functools import lru_cache
from pathlib import Path

from fmu_plant import codegen, physics
from fmu_plant.build import Recipe
from fmu_plant.handwritten import PORTABLE_MATH, SENSOR_NOISE, HandWrittenModel
from fmu_plant.model import Variable

from . import constants, layout, settings
from .nominal import nominal_parameters
from .reference import LOAD_DEFAULTS, LOAD_PARAMETERS, paper_position_reference
from .sliding import SlidingModeController

PACKAGE_DIR = Path(__file__).parent
FMU_PLANT_C = PACKAGE_DIR.parent / "fmu_plant" / "c"
CONTROLLER_TWIN = PACKAGE_DIR / "c" / "sliding_mode.c"

LAW_TYPES = dict(enumerate(settings.LAW_TYPES))
SENSING_TYPES = dict(enumerate(settings.SENSING_MODES))
__all__ = ["LOAD_DEFAULTS", "MEASURED", "MODELS", "NOMINAL_KEYS", "OUTPUTS", "RECIPES", "REFERENCE",
           "paper_reference", "sliding_mode_controller"]


def parameter(row: physics.Parameter, description: str | None = None, name: str | None = None) -> Variable:
    """The FMU parameter of a table's row: its default, unit, meaning and allowed values."""
    return Variable(name or row.name, "parameter", "fixed", row.value, row.unit,
                    row.description if description is None else description, minimum=row.minimum,
                    maximum=row.maximum, open_minimum=row.open_minimum, nominal=row.nominal)


@lru_cache(maxsize=1)
def paper_reference() -> HandWrittenModel:
    """The ``PaperReference`` FMU's model."""
    segments = paper_position_reference(math.inf).segments
    rows = [
        "    {" + ", ".join(codegen.c_double(x) if math.isfinite(x) else "INFINITY"
                            for x in (s.start, s.end, s.amplitude, s.frequency, s.phase, s.offset)) + "},"
        for s in segments
    ]
    ref = ("y_ref", "dy_ref", "ddy_ref", "dddy_ref")
    units = ("m", "m/s", "m/s2", "m/s3")
    load = tuple(LOAD_DEFAULTS)
    variables = (
        *(Variable(n, "output", "continuous", None, u, f"position reference, derivative {i} (exact)")
          for i, (n, u) in enumerate(zip(ref, units, strict=True))),
        Variable("F_ref", "output", "continuous", None, "N", "load force reference"),
        *(parameter(row) for row in LOAD_PARAMETERS),
    )
    return HandWrittenModel(
        name="PaperReference",
        description="The paper's position reference with its exact derivatives and the load reference "
                    "(docs/model.md §5)",
        variables=variables,
        dependencies={**{n: () for n in ref}, "F_ref": load},
        sources=(FMU_PLANT_C / "paper_reference.c", PORTABLE_MATH),
        config_lines=(f"#define PI {codegen.c_double(math.pi)} /* numpy's pi */", f"#define N_SEGMENTS {len(rows)}",
                      "/* start, end (s), amplitude (m), frequency (Hz), phase (rad), offset (m) */",
                      "static const double SEGMENTS[N_SEGMENTS][6] = {", *rows, "};"),
        equations_html=(
            "y_ref  = 0.04 sin(0.15 pi t + pi)  for 0 <= t < 20 s\n"
            "y_ref  = 0                         for 20 <= t < 40 s\n"
            "y_ref  = 0.04 sin(0.3 pi t)        for t >= 40 s\n"
            "the n-th derivative of A sin(w t + phi) is A w^n sin(w t + phi + n pi/2), w = 2 pi f\n"
            "F_ref  = F_offset + F_amplitude sin(2 pi F_frequency t + F_phase)\n"
            "evaluated at the FMU's time t = t0 + n*h (n communication steps of equal length h)."
        ),
    )


# ----------------------------------------------------------------------------------------------
# SlidingModeController
# ----------------------------------------------------------------------------------------------

#: The nominal model's physical parameters the controller reads (docs/model.md §4).
NOMINAL_KEYS = ("M", "V0", "S", "b_v", "k", "r", "T", "C_max", "C_leak", "u_max", "phi_scale", "psi_scale")
MEASURED = ("y", "v", "a", "p_P", "p_N")
REFERENCE = ("y_ref", "dy_ref", "ddy_ref", "dddy_ref")
OUTPUTS = ("u", "alpha", "sigma", "sigma_dot", "v_hat", "a_hat")


@lru_cache(maxsize=1)
def sliding_mode_controller() -> HandWrittenModel:
    """The ``SlidingModeController`` FMU's model."""
    nominal = nominal_parameters()
    bench_rows = {p.name: p for p in physics.BENCH_PARAMETERS}
    rows = settings.ROWS
    law = ("type", "k1", "k2", "lam", "u_max", "eps_s", "eps_sd", "k_alpha", "Ts")
    sensing = ("sensing", "L", "order", "filter", "taylor", "w_f", "y_noise", "y_quant", "p_noise", "p_quant",
               "seed", "delay_samples")
    default = settings.DEFAULT_CHOICES
    variables = (
        Variable("y", "input", "continuous", 0.0, "m", "measured position (before noise)"),
        Variable("v", "input", "continuous", 0.0, "m/s", "velocity (read with ideal sensing only)"),
        Variable("a", "input", "continuous", 0.0, "m/s2", "acceleration (read with ideal sensing only)"),
        Variable("p_P", "input", "continuous", physics.P_ATM, "Pa", "pressure of chamber P"),
        Variable("p_N", "input", "continuous", physics.P_ATM, "Pa", "pressure of chamber N"),
        Variable("y_ref", "input", "continuous", 0.0, "m", "position reference"),
        Variable("dy_ref", "input", "continuous", 0.0, "m/s", "its first derivative"),
        Variable("ddy_ref", "input", "continuous", 0.0, "m/s2", "its second derivative"),
        Variable("dddy_ref", "input", "continuous", 0.0, "m/s3", "its third derivative"),
        Variable("u", "output", "discrete", None, "V", "servodistributor command, held over the sample"),
        Variable("alpha", "output", "discrete", None, "1", "homogeneity exponent of eq. (8)"),
        Variable("sigma", "output", "discrete", None, "m/s", "sliding variable, eq. (2)"),
        Variable("sigma_dot", "output", "discrete", None, "m/s2", "its derivative"),
        Variable("v_hat", "output", "discrete", None, "m/s", "velocity estimate"),
        Variable("a_hat", "output", "discrete", None, "m/s2", "acceleration estimate"),
        Variable("type", "parameter", "fixed", settings.LAW_TYPES.index(default["type"]), "", "the law",
                 type="Enumeration", enum=LAW_TYPES),
        *(parameter(rows[name]) for name in ("k1", "k2", "lam", "u_max", "eps_s", "eps_sd", "k_alpha")),
        parameter(rows["Ts"], "sample period (steps must be multiples)"),
        Variable("sensing", "parameter", "fixed", settings.SENSING_MODES.index(default["mode"]), "",
                 "the sensing chain", type="Enumeration", enum=SENSING_TYPES),
        parameter(rows["L"], "Levant differentiator's bound of |y^(order+1)|"),
        Variable("order", "parameter", "fixed", default["order"], "", "the differentiator's order", type="Integer",
                 enum={2: "second", 3: "third"}),
        Variable("filter", "parameter", "fixed", default["filter"], "", "the differentiator's filtering order",
                 type="Integer", enum={0: "none", 1: "first", 2: "second"}),
        Variable("taylor", "parameter", "fixed", 1, "", "the differentiator's Taylor terms (Livne-Levant)",
                 type="Integer", enum={0: "off", 1: "on"}),
        parameter(rows["w_f"], "the linear state-variable filter's bandwidth"),
        *(parameter(rows[name]) for name in ("y_noise", "y_quant", "p_noise", "p_quant")),
        Variable("seed", "parameter", "fixed", 0, "", "seed of the noise generator (>= 0)", type="Integer"),
        Variable("delay_samples", "parameter", "fixed", default["delay_samples"], "",
                 "the command of t_k applied at t_k+1 (1) or at t_k (0)", type="Integer",
                 enum={0: "none", 1: "one sample"}),
        *(dataclasses.replace(parameter(bench_rows[k], f"nominal model: {bench_rows[k].description}",
                                        f"nominal_{k}"), start=float(nominal[k])) for k in NOMINAL_KEYS),
    )
    # What each output reads, in smc_step: sigma needs v_hat and y; sigma_dot a_hat and v_hat; u
    # and alpha everything. v_hat, a_hat are the inputs v, a with ideal sensing; the
    # differentiator's estimates at t_k come from the samples before t_k (no feedthrough of y).
    params = law + sensing + tuple(f"nominal_{k}" for k in NOMINAL_KEYS)
    dependencies = {
        "u": MEASURED + REFERENCE + params,
        "alpha": MEASURED[:3] + REFERENCE[:3] + params,
        "sigma": ("y", "v", "y_ref", "dy_ref", *params),
        "sigma_dot": ("v", "a", "dy_ref", "ddy_ref", *params),
        "v_hat": ("v", *params),
        "a_hat": ("a", *params),
    }
    params_table = tuple(v.name for v in variables if v.causality == "parameter")
    domains = {v.name: tuple(sorted(v.enum)) for v in variables if v.causality == "parameter" and v.enum}
    types = {f.name: f.type for f in layout.SMC_STATE}
    derivation = ("/* Generated by controller.fmus: smc_state's constants from the parameters",
                  " * (controller.constants) and the check of a restored smc_state (controller.layout).",
                  " * Included by sliding_mode_fmu.c. */",
                  "#ifndef SMC_CONSTANTS_H", "#define SMC_CONSTANTS_H", "",
                  *constants.c_derivation(params_table, domains, types), "",
                  *layout.check_function(), "", "#endif /* SMC_CONSTANTS_H */", "")
    return HandWrittenModel(
        name="SlidingModeController",
        description="The paper's sliding-mode position controller with its sensing chain, sampled every Ts "
                    "(docs/model.md §4)",
        variables=variables,
        dependencies=dependencies,
        sources=(FMU_PLANT_C / "sliding_mode_fmu.c", CONTROLLER_TWIN, PORTABLE_MATH, SENSOR_NOISE),
        config_lines=(),
        generated=(("smc_state.h", layout.header()), ("smc_constants.h", "\n".join(derivation))),
        law_rst=_controller_law(),
        equations_html=_controller_equations(),
        period="Ts",
    )


def _controller_law() -> str:
    """The Python law's docstring up to its parameters, reStructuredText rendered as such."""
    return inspect.cleandoc((SlidingModeController.__doc__ or "").split("Parameters")[0])


def _controller_equations() -> str:
    return (
        "Sampling: at each sample t_k the inputs are read, the law gives u_k, held over [t_k, t_k + Ts).\n"
        "Setting an input recomputes the outputs from the current state (direct feedthrough); fmi2DoStep\n"
        "advances the differentiator and the continuous exponent by h/Ts samples.\n"
        "Noise: xoshiro256** seeded with four outputs of splitmix64(seed); normals by Marsaglia's polar\n"
        "method, in the order y, p_P, p_N at each sample; then quantisation q*floor(x/q + 1/2).\n"
    )


#: The modules whose code, tables and docstrings make these FMUs' files (their build's cache key).
PYTHON_SOURCES = (*sorted(PACKAGE_DIR.glob("*.py")),)

MODELS = {"PaperReference": paper_reference, "SlidingModeController": sliding_mode_controller}
RECIPES = {name: Recipe(name, factory, PYTHON_SOURCES) for name, factory in MODELS.items()}


