"""The two hand-written FMUs of the closed loop: ``PaperReference`` and ``SlidingModeController``.

Both are FMI 2.0 Co-Simulation FMUs made of the generic sampled wrapper
``fmu_plant/c/fmi2_sampled_wrapper.c`` (see its header for the step semantics; what it shares with
the CasADi wrapper is in ``fmu_plant/c/fmi2_wrapper_core.h``) and one model C file. What the CasADi
models get from :mod:`fmu_plant.codegen` these get too, from the same code: the variable table
(:class:`~fmu_plant.model.Variable`, by role :class:`~fmu_plant.model.VariableTable`) generates
``modelDescription.xml``, the value-reference tables of ``model_config.h`` and the documentation
page; the only difference is that the direct feedthrough is declared in the table
(:attr:`SampledModel.dependencies`), read from the C, since there is no symbolic expression to
differentiate.

``PaperReference`` (no inputs)
    ``y_ref`` and its first three derivatives, the paper's position reference
    (:func:`cosim.execution.reference.paper_position_reference`, the segments written into
    ``model_config.h`` from it), and the load reference ``F_ref = F_offset + F_amplitude
    sin(2 pi F_frequency t + F_phase)``, evaluated at the FMU's time as the master evaluates them.
``SlidingModeController``
    ``controller/c/sliding_mode.c``, the compiled twin of the Python law (eqs. 2, 5, 8, 9, 15),
    sampled every ``Ts``. Its parameters are the law's and the sensing chain's settings and the
    nominal model's physical parameters (defaults from :func:`controller.nominal.nominal_parameters`);
    the polynomial fit's coefficients (:func:`fmu_plant.physics.polynomial_fit`) are constants of
    the build. Sensor noise is drawn in C: xoshiro256** (Blackman and Vigna) seeded through
    splitmix64 from ``seed``, normal samples by Marsaglia's polar method (docs/model.md §9).
"""

from __future__ import annotations

import inspect
import math
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

from . import codegen, physics
from .model import Variable, VariableTable

PACKAGE_DIR = Path(__file__).parent
WRAPPER_SOURCE = PACKAGE_DIR / "c" / "fmi2_sampled_wrapper.c"
CONTROLLER_TWIN = PACKAGE_DIR.parent / "controller" / "c" / "sliding_mode.c"
#: The portable functions and the sensor noise (fmu_plant.portable, docs/model.md §5.1), shipped in sources/.
PORTABLE_MATH = codegen.PORTABLE_MATH
SENSOR_NOISE = PACKAGE_DIR / "c" / "sensor_noise.h"

LAW_TYPES = {0: "twisting", 1: "linear", 2: "switching", 3: "continuous"}
SENSING_TYPES = {0: "ideal", 1: "differentiator", 2: "linear"}


@dataclass(frozen=True)
class SampledModel(VariableTable):
    """Variable table, declared dependencies and C sources of one hand-written FMU.

    ``dependencies`` gives, for each output, the inputs and parameters it depends on at the
    current time (inputs: direct feedthrough, the ModelStructure's Outputs; both: its
    InitialUnknowns). ``sources`` are the model's C files (the first is ``MODEL_SOURCE``), copied
    into the FMU's ``sources/``; ``config_lines`` are model constants for ``model_config.h``.
    """

    name: str
    description: str
    variables: tuple[Variable, ...]
    dependencies: dict[str, tuple[str, ...]]
    sources: tuple[Path, ...]
    config_lines: tuple[str, ...]
    equations_html: str
    period: str | None = None  # the parameter holding the sample period, if the model is sampled
    states: tuple[str, ...] = ()
    selector: None = None
    model_exchange: bool = False
    provides_directional_derivative: bool = False
    limits_list: tuple = ()
    state_locals: tuple[str, ...] = ()  # no continuous states: no variable is one
    derivative_locals: tuple[str, ...] = ()
    extra_docs: dict[str, str] = field(default_factory=dict)
    law_rst: str = ""  # reStructuredText shown before the literal block (the Python law's docstring)

    @property
    def equations_rst(self) -> str:
        """The equations as a reStructuredText literal block, for the documentation page."""
        lines = "\n".join(f"    {line}" if line.strip() else "" for line in self.equations_html.strip().splitlines())
        law = f"{self.law_rst}\n\n" if self.law_rst else ""
        # the closing paragraph keeps the block indented through docs.rst_to_html's cleandoc
        return f"{law}What the C computes::\n\n{lines}\n\nSee docs/model.md §3 and the C in sources/."

    def summary(self) -> str:
        """The documentation page's sentence on the FMU's kind."""
        timing = ("Sampled every Ts: a communication step must be a multiple of Ts" if self.period
                  else "Evaluated at the FMU's time")
        return f"FMI 2.0 Co-Simulation, built by fmu_plant from hand-written C (fmu_plant.sampled). {timing}."

    @property
    def calculated(self) -> tuple[str, ...]:
        return self._names("output")

    @property
    def constants(self) -> tuple[Variable, ...]:
        return ()

    def output_dependencies(self) -> dict[str, list[str]]:
        return {n: [d for d in self.dependencies[n] if d in self.inputs] for n in self.calculated}

    def initial_dependencies(self) -> dict[str, list[str]]:
        return {n: list(self.dependencies[n]) for n in self.calculated}


# ----------------------------------------------------------------------------------------------
# PaperReference
# ----------------------------------------------------------------------------------------------

#: The load reference's defaults: the paper's ``F_ref = 500 sin(0.34 pi t)`` N (0.17 Hz).
LOAD_DEFAULTS = {"F_amplitude": 500.0, "F_frequency": 0.17, "F_phase": 0.0, "F_offset": 0.0}


@lru_cache(maxsize=1)
def paper_reference() -> SampledModel:
    """The ``PaperReference`` FMU's model."""
    from cosim.execution.reference import paper_position_reference

    segments = paper_position_reference(math.inf).segments
    rows = [
        "    {" + ", ".join(codegen._c_double(x) if math.isfinite(x) else "INFINITY"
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
        Variable("F_amplitude", "parameter", "fixed", LOAD_DEFAULTS["F_amplitude"], "N", "amplitude of F_ref"),
        Variable("F_frequency", "parameter", "fixed", LOAD_DEFAULTS["F_frequency"], "Hz", "frequency of F_ref"),
        Variable("F_phase", "parameter", "fixed", LOAD_DEFAULTS["F_phase"], "rad", "phase of F_ref"),
        Variable("F_offset", "parameter", "fixed", LOAD_DEFAULTS["F_offset"], "N", "offset of F_ref"),
    )
    return SampledModel(
        name="PaperReference",
        description="The paper's position reference with its exact derivatives and the load reference "
                    "(docs/model.md §5)",
        variables=variables,
        dependencies={**{n: () for n in ref}, "F_ref": load},
        sources=(PACKAGE_DIR / "c" / "paper_reference.c", PORTABLE_MATH),
        config_lines=(f"#define PI {codegen._c_double(math.pi)} /* numpy's pi */", f"#define N_SEGMENTS {len(rows)}",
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
def sliding_mode_controller() -> SampledModel:
    """The ``SlidingModeController`` FMU's model."""
    from controller.factory import CONTROLLER_DEFAULTS, EPS_DEFAULTS, SENSING_DEFAULTS
    from controller.nominal import nominal_parameters
    from controller.sensing import LEVANT_LAMBDAS

    nominal = nominal_parameters()
    units = {p.name: p.unit for p in physics.BENCH_PARAMETERS}
    described = {p.name: p.description for p in physics.BENCH_PARAMETERS}
    c, s = CONTROLLER_DEFAULTS, SENSING_DEFAULTS
    law = ("type", "k1", "k2", "lam", "u_max", "eps_s", "eps_sd", "k_alpha", "Ts")
    sensing = ("sensing", "L", "order", "filter", "taylor", "w_f", "y_noise", "y_quant", "p_noise", "p_quant",
               "seed", "delay_samples")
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
        Variable("type", "parameter", "fixed", 2, "", "the law", type="Enumeration", enum=LAW_TYPES),
        Variable("k1", "parameter", "fixed", c["k1"], "m/s3", "gain of eq. (8) on sigma"),
        Variable("k2", "parameter", "fixed", c["k2"], "m/s3", "gain of eq. (8) on sigma_dot"),
        Variable("lam", "parameter", "fixed", c["lam"], "1/s", "slope of the sliding variable, eq. (2)"),
        Variable("u_max", "parameter", "fixed", c["u_max"], "V", "command limit"),
        Variable("eps_s", "parameter", "fixed", EPS_DEFAULTS["switching"]["eps_s"], "m/s",
                 "band on sigma, eqs. (9) and (15)"),
        Variable("eps_sd", "parameter", "fixed", EPS_DEFAULTS["switching"]["eps_sd"], "m/s2",
                 "band on sigma_dot, eqs. (9) and (15)"),
        Variable("k_alpha", "parameter", "fixed", c["k_alpha"], "1/s", "rate of the continuous exponent, eq. (15)"),
        Variable("Ts", "parameter", "fixed", 2e-4, "s", "sample period (steps must be multiples)"),
        Variable("sensing", "parameter", "fixed", 1, "", "the sensing chain", type="Enumeration",
                 enum=SENSING_TYPES),
        Variable("L", "parameter", "fixed", s["L"], "m/s3", "Levant differentiator's bound of |y'''|"),
        Variable("order", "parameter", "fixed", s["order"], "", "the differentiator's order", type="Integer",
                 enum={2: "second", 3: "third"}),
        Variable("filter", "parameter", "fixed", s["filter"], "", "the differentiator's filtering order",
                 type="Integer", enum={0: "none", 1: "first", 2: "second"}),
        Variable("taylor", "parameter", "fixed", 1, "", "the differentiator's Taylor terms (Livne-Levant)",
                 type="Integer", enum={0: "off", 1: "on"}),
        Variable("w_f", "parameter", "fixed", s["w_f"], "rad/s", "the linear state-variable filter's bandwidth"),
        Variable("y_noise", "parameter", "fixed", s["y_noise"], "m", "position noise standard deviation"),
        Variable("y_quant", "parameter", "fixed", s["y_quant"], "m", "position quantisation step (0: none)"),
        Variable("p_noise", "parameter", "fixed", s["p_noise"], "Pa", "pressure noise standard deviation"),
        Variable("p_quant", "parameter", "fixed", s["p_quant"], "Pa", "pressure quantisation step (0: none)"),
        Variable("seed", "parameter", "fixed", 0, "", "seed of the noise generator (>= 0)", type="Integer"),
        Variable("delay_samples", "parameter", "fixed", 0, "", "the command of t_k applied at t_k+1 (1) or at t_k (0)",
                 type="Integer", enum={0: "none", 1: "one sample"}),
        *(Variable(f"nominal_{k}", "parameter", "fixed", float(nominal[k]), units[k],
                   f"nominal model: {described[k]}") for k in NOMINAL_KEYS),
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
    fit = physics.polynomial_fit()
    return SampledModel(
        name="SlidingModeController",
        description="The paper's sliding-mode position controller with its sensing chain, sampled every Ts "
                    "(docs/model.md §4)",
        variables=variables,
        dependencies=dependencies,
        sources=(PACKAGE_DIR / "c" / "sliding_mode_fmu.c", CONTROLLER_TWIN, PORTABLE_MATH, SENSOR_NOISE),
        config_lines=(
            "/* Levant's coefficients lambda_0 .. lambda_5 (controller.sensing.LEVANT_LAMBDAS). */",
            "static const double LEVANT_LAMBDAS[6] = {"
            + ", ".join(codegen._c_double(x) for x in LEVANT_LAMBDAS) + "};",
            "/* The polynomial fit's coefficients Qin5, Qout5 (powers of p in bar) and T0 (fmu_plant.physics). */",
            "static const double Q_IN[6] = {" + ", ".join(codegen._c_double(x) for x in fit.q_in) + "};",
            "static const double Q_OUT[6] = {" + ", ".join(codegen._c_double(x) for x in fit.q_out) + "};",
            f"#define FIT_T0 {codegen._c_double(physics.T0)}",
        ),
        law_rst=_controller_law(),
        equations_html=_controller_equations(),
        period="Ts",
    )


def _controller_law() -> str:
    """The Python law's docstring up to its parameters, reStructuredText rendered as such."""
    from controller.sliding import SlidingModeController

    return inspect.cleandoc((SlidingModeController.__doc__ or "").split("Parameters")[0])


def _controller_equations() -> str:
    return (
        "Sampling: at each sample t_k the inputs are read, the law gives u_k, held over [t_k, t_k + Ts).\n"
        "Setting an input recomputes the outputs from the current state (direct feedthrough); fmi2DoStep\n"
        "advances the differentiator and the continuous exponent by h/Ts samples.\n"
        "Noise: xoshiro256** seeded with four outputs of splitmix64(seed); normals by Marsaglia's polar\n"
        "method, in the order y, p_P, p_N at each sample; then quantisation q*floor(x/q + 1/2).\n"
    )


MODELS = {"PaperReference": paper_reference, "SlidingModeController": sliding_mode_controller}


# ----------------------------------------------------------------------------------------------
# Generation
# ----------------------------------------------------------------------------------------------


def config_header(model: SampledModel, guid: str) -> str:
    """``model_config.h`` for the sampled wrapper."""
    refs = codegen.value_references(model)
    ints = [v for v in model.variables if codegen.base_type(v) == "Integer"]
    lines = [
        f"/* Generated by fmu_plant.sampled from the model {model.name}: do not edit. */",
        "#ifndef MODEL_CONFIG_H",
        "#define MODEL_CONFIG_H",
        f"#define MODEL_IDENTIFIER {model.name}",
        f"#define MODEL_GUID {codegen._c_string(guid)}",
        f'#define MODEL_SOURCE "{model.sources[0].name}"',
        f"#define N_U {len(model.inputs)}",
        f"#define U_SIZE {max(len(model.inputs), 1)}",
        f"#define N_P {len(model.parameters)}",
        f"#define N_Y {len(model.calculated)}",
        f"#define N_REAL {sum(v.type == 'Real' for v in model.variables)}",
        f"#define N_INTEGER {len(ints)}",
        *[f"#define U_{n} {i}" for i, n in enumerate(model.inputs)],
        *[f"#define P_{n} {i}" for i, n in enumerate(model.parameters)],
        *[f"#define Y_{n} {i}" for i, n in enumerate(model.calculated)],
    ]
    if model.period:
        lines += [f"#define SAMPLE_INDEX P_{model.period}", f"#define SAMPLE_VR {refs[model.period]}"]
    lines += ["static const VariableInfo REAL_VARIABLES[N_REAL] = {", *codegen._var_table(model, "Real"), "};"]
    if ints:
        lines += [
            "static const VariableInfo INTEGER_VARIABLES[N_INTEGER] = {", *codegen._var_table(model, "Integer"), "};",
            "/* Allowed range: the documented values, or 0..INT_MAX (a seed). */",
            "static const int INTEGER_MIN[N_INTEGER] = {" + ", ".join(str(min(v.enum or {0: ""})) for v in ints) + "};",
            "static const int INTEGER_MAX[N_INTEGER] = {"
            + ", ".join(str(max(v.enum)) if v.enum else "2147483647" for v in ints) + "};",
        ]
    else:
        lines.append("#define NO_INTEGER_VARIABLES 1")
    defaults = model.defaults()
    lines += [
        "static const double U_START[U_SIZE] = {"
        + (", ".join(codegen._c_double(model.variable(n).start or 0.0) for n in model.inputs) or "0.0") + "};",
        "static const double P_START[N_P] = {" + ", ".join(codegen._c_double(defaults[n]) for n in model.parameters)
        + "};",
        *model.config_lines,
        "#endif /* MODEL_CONFIG_H */",
        "",
    ]
    return "\n".join(lines)


def generate(model: SampledModel, source_dir: Path, provenance: codegen.Provenance) -> str:
    """Write the sources, ``model_config.h`` and ``modelDescription.xml`` of ``model``; return its GUID."""
    import shutil

    source_dir.mkdir(parents=True, exist_ok=True)
    c_files = (WRAPPER_SOURCE, codegen.WRAPPER_CORE, *model.sources)
    for src in c_files:
        shutil.copy(src, source_dir / src.name)
    source_files = [WRAPPER_SOURCE.name]
    content = "".join(p.read_text() for p in c_files)
    undated = codegen.Provenance(provenance.version, provenance.author, provenance.license)
    guid = codegen.guid_of(codegen.model_description_xml(model, "", source_files, undated) + content
                           + config_header(model, ""))
    (source_dir.parent / "modelDescription.xml").write_text(
        codegen.model_description_xml(model, guid, source_files, provenance))
    (source_dir / "model_config.h").write_text(config_header(model, guid))
    return guid
