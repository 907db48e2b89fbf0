"""Scenario files: strict YAML, a base with small variants (``extends:``), a JSON schema.

A scenario describes one run (docs/model.md §5 and §7). Its top-level keys are ``name``,
``description``, ``extends``, ``duration``, ``step``, ``master``, ``reference``, ``load``,
``bench``, ``controller``, ``sensing``, ``output`` and ``seed``. Unknown keys, wrong types and
physically impossible values are refused before anything runs, by :class:`ScenarioError`, which
lists every problem (up to 20), one a line, each naming the file, the line and the key path::

    scenarios/paper/bad.yaml:12: bench.M: must be > 0 kg (got -3.4)
    scenarios/paper/bad.yaml:14: bench.Fc: unknown bench parameter; did you mean 'F_c'?

``extends: base.yaml`` merges the file over its base: mappings merge key by key, everything else
is replaced. ``extends: [a.yaml, b.yaml]`` merges ``b`` over ``a``, then the file over both. A base
is looked for relative to the file, then in the shipped ``scenarios/`` folder, so that a file
anywhere may say ``extends: paper/switching.yaml``. A file that changes ``controller.type`` keeps
only the base's controller keys that mean the same for its law (see :func:`merge`).

Files over 1 MB, YAML aliases that expand past 10 000 values, nesting deeper than 64 levels and
chains of ``extends`` longer than 64 files are refused in one line before anything is built.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, ValidationInfo, field_validator, model_validator

from controller import reference as refs
from controller.factory import CONTROLLER_DEFAULTS, EPS_DEFAULTS, load_user_class
from controller.settings import CHOICES, DEFAULT_CHOICES
from controller.settings import ROWS as _ROWS
from fmu_plant import bench_model, pid_model
from fmu_plant import physics as ph
from fmu_plant.model import Variable

SCENARIO_ROOT = Path(__file__).resolve().parent.parent / "scenarios"
DEFAULT_SCENARIO = SCENARIO_ROOT / "paper" / "switching.yaml"


#: Limits on what a scenario or sweep file may ask of the reader, so that a hostile or mistaken
#: file is refused at once instead of exhausting memory or the stack.
MAX_FILE_BYTES = 1_000_000      # a scenario is a few dozen keys; 1 MB is far beyond any real one
MAX_ALIAS_NODES = 10_000        # values reached again through YAML aliases (a 9-level bomb is 10^9)
MAX_NESTING = 64                # mappings and lists inside one another
MAX_EXTENDS = 64                # files in one chain of ``extends``
MAX_PROBLEMS = 20               # problems shown at once


class ScenarioError(ValueError):
    """A scenario that cannot run. ``str()`` has one line per problem, each
    ``file:line: key.path: reason`` (at most :data:`MAX_PROBLEMS`, then a count of the rest);
    ``problems`` holds them all."""

    def __init__(self, problems: str | list[str]) -> None:
        self.problems = [problems] if isinstance(problems, str) else list(problems)
        shown = self.problems[:MAX_PROBLEMS]
        if len(self.problems) > MAX_PROBLEMS:
            shown.append(f"... and {len(self.problems) - MAX_PROBLEMS} more problems")
        super().__init__("\n".join(shown))


class Invalid(ValueError):
    """Raised by a validator with every problem it found, each a key path below the validated
    field (``()`` for the field itself) and a message in the schema's wording (``must be ...``)."""

    def __init__(self, *problems: tuple[tuple[str, ...], str]) -> None:
        super().__init__("; ".join(message for _, message in problems))
        self.problems = problems


#: a scenario's or sweep's name: it names its output folder, so it may not be "." or "..", hidden
#: or read as an option
NAME_PATTERN = r"^[A-Za-z0-9_][A-Za-z0-9_.\-]*$"


class Strict(BaseModel):
    # strict: no bool or text turned into a number (YAML reads `off` as false); no NaN or infinity.
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)


PositiveFloat = Annotated[float, Field(gt=0)]
NonNegativeFloat = Annotated[float, Field(ge=0)]


class MasterConfig(Strict):
    """How the master orders the slaves in a macro step (docs/model.md §5)."""

    order: Literal["gauss-seidel", "jacobi"] = Field(
        "gauss-seidel",
        description="gauss-seidel: the bench takes the PID's output after its step; jacobi: before",
    )
    compiled_controller: bool = Field(
        True,
        description="call a built-in law's compiled twin from the C stepping kernel (bit-identical to "
        "its Python step, several times faster); false: call the Python step at every sample",
    )
    on_out_of_domain: Literal["warn", "fail"] = Field(
        "warn",
        description="the bench left the paper's operating domain (docs/model.md §2.2): warn lists it in "
        "metrics.json and on stderr; fail stops the run there (status failed)",
    )


class ReferenceConfig(Strict):
    """The position reference: the paper's, a sine or a constant (m, Hz, rad)."""

    kind: Literal["paper", "sine", "constant"] = "paper"
    amplitude: float = Field(0.04, description="sine amplitude (m)")
    frequency: NonNegativeFloat = Field(0.15, description="sine frequency (Hz)")
    phase: float = Field(0.0, description="sine phase (rad)")
    offset: float = Field(0.0, description="offset (m); the value of a constant reference")

    @model_validator(mode="after")
    def _inside_stroke(self) -> ReferenceConfig:
        reach = abs(self.offset) + (abs(self.amplitude) if self.kind == "sine" else 0.0)
        if self.kind != "paper" and reach >= ph.DOMAIN["y_max"]:
            key = "amplitude" if self.kind == "sine" and self.amplitude else "offset"
            raise Invalid(((key,), f"must keep the reference inside the end stops at {ph.DOMAIN['y_max']} m "
                                   f"(it reaches {reach:g} m)"))
        return self


PID_PARAMETER_NAMES = tuple(v.name for v in pid_model.PID_PARAMETERS)
PID_ROWS = {v.name: v for v in pid_model.PID_PARAMETERS}


def _bounds(row: ph.Parameter) -> dict[str, float]:
    """pydantic's constraints for a table's row: ``gt``/``ge`` its minimum, ``le`` its maximum."""
    bounds: dict[str, float] = {}
    if math.isfinite(row.minimum):
        bounds["gt" if row.open_minimum else "ge"] = row.minimum
    if math.isfinite(row.maximum):
        bounds["le"] = row.maximum
    return bounds


def _setting(row: ph.Parameter, description: str | None = None, default: Any = ...) -> Any:
    """A field with the default (or ``default``), meaning, unit and allowed values of a table's row
    (:mod:`controller.settings`, :data:`controller.reference.LOAD_PARAMETERS`)."""
    text = f"{row.description if description is None else description} ({row.unit or '1'})"
    return Field(row.value if default is ... else default, description=text, **_bounds(row))


_LOAD = {row.name: row for row in refs.LOAD_PARAMETERS}


class LoadConfig(Strict):
    """The perturbation: the load actuator's force reference and its PID (N, Hz)."""

    kind: Literal["sine", "constant", "none"] = Field("sine", description="none: u_load held at 0")
    amplitude: float = _setting(_LOAD["F_amplitude"], "F_ref amplitude")
    frequency: float = _setting(_LOAD["F_frequency"], "F_ref frequency, 0.34 pi rad/s by default")
    phase: float = _setting(_LOAD["F_phase"], "F_ref phase")
    offset: float = _setting(_LOAD["F_offset"], "F_ref offset; the value of a constant reference")
    pid: dict[str, Any] = Field(
        default_factory=dict, description="LoadForcePID parameters by FMU name",
        json_schema_extra={"additionalProperties": False,
                           "properties": {v.name: {"type": "number", "description": f"{v.description} ({v.unit})"}
                                          for v in pid_model.PID_PARAMETERS}},
    )

    @field_validator("pid")
    @classmethod
    def _known_pid_parameters(cls, value: dict[str, Any]) -> dict[str, float]:
        out: dict[str, float] = {}
        problems = []
        for key, val in value.items():
            problem = (_unknown_name(key, PID_PARAMETER_NAMES, "LoadForcePID parameter")
                       or _row_problem(PID_ROWS[key], val))
            if problem:
                problems.append(((key,), problem))
            else:
                out[key] = float(val)
        if problems:
            raise Invalid(*problems)
        return out


BENCH_PARAMETERS = tuple(v for v in bench_model.variables() if v.causality == "parameter")
BENCH_PARAMETER_NAMES = tuple(v.name for v in BENCH_PARAMETERS)
BENCH_ROWS = {v.name: v for v in BENCH_PARAMETERS}

#: The bench's Integer parameters that a scenario may give by name, and their names by code.
NAMED = {"flow_model": ph.FLOW_MODELS, "friction_model": ph.FRICTION_MODELS}
NAME_OF = {key: {code: name for name, code in named.items()} for key, named in NAMED.items()}
#: A chamber is filled from the supply and vented to the atmosphere: it cannot start outside
#: [p_atm, p_s]. A start speed beyond the paper's operating domain |v| <= 1 m/s would leave the
#: domain at the first step, so it is refused too, though the model holds up to higher speeds.
_START_PRESSURES = {"p_P_start", "p_N_start", "p_P_load_start", "p_N_load_start"}
V_START_MAX = ph.DOMAIN["v_max"]


def _unknown_name(key: str, known: tuple[str, ...], what: str) -> str | None:
    """Why ``key`` is not one of ``known`` (with the closest name, or the list), or ``None``."""
    if key in known:
        return None
    close = close_match(key, known)
    return f"unknown {what}; " + (f"did you mean {close!r}?" if close else f"known: {', '.join(known)}")


def _row_problem(row: Variable, value: Any) -> str | None:
    """Why ``value`` cannot be the FMU parameter ``row``: not a number, or outside the bounds of its
    row in the FMU's table (docs/model.md §2.2, the FMU's ``min``/``max``), or ``None``."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return f"must be a number (got {_short_repr(value)})"
    why = ph.bound_violation(value, row.minimum, row.maximum, row.open_minimum, row.unit)
    return f"{why} (got {float(value):g})" if why else None


def _bench_problem(key: str, value: Any) -> str | None:
    """Why ``value`` cannot be the bench parameter ``key`` on its own, or ``None``."""
    if key in NAMED:
        named = NAMED[key]
        if (isinstance(value, str) and value in named) or (
                isinstance(value, int | float) and not isinstance(value, bool) and value in named.values()):
            return None
        return f"must be one of {', '.join(named)} (got {_short_repr(value)})"
    problem = _row_problem(BENCH_ROWS[key], value)
    if problem:
        return problem
    if key in _START_PRESSURES and not ph.P_ATM <= value <= ph.P_S:
        return (f"must be within [{ph.P_ATM:g}, {ph.P_S:g}] Pa, between the atmosphere and the supply "
                f"(got {float(value):g})")
    if key == "v_start" and abs(value) > V_START_MAX:
        return (f"must be within [-{V_START_MAX:g}, {V_START_MAX:g}] m/s, the paper's operating domain "
                f"(got {float(value):g})")
    if key == "tau_valve" and 0 < value < 1e-4:
        return f"must be 0 or at least 1e-4 s (got {float(value)})"
    return None


def check_bench(overrides: dict[str, Any]) -> dict[str, float]:
    """Validate bench parameter overrides by their FMU names (docs/model.md §2.2); return them as
    floats. Raises :class:`Invalid` with every problem found.

    ``flow_model`` and ``friction_model`` may be given by name (``iso6358``, ``lugre``) or by their
    Integer values; ``friction_model: lugre`` also needs the ranges of docs/model.md §9.
    """
    out: dict[str, float] = {}
    problems = []
    for key, value in overrides.items():
        problem = _unknown_name(key, BENCH_PARAMETER_NAMES, "bench parameter") or _bench_problem(key, value)
        if problem:
            problems.append(((key,), problem))
        else:
            out[key] = float(NAMED[key].get(value, value) if key in NAMED else value)
    # the ranges that depend on two parameters, reported with the others: each checked when the
    # values it reads are valid (a bad one is its own problem already)
    bad = {path[0] for path, _ in problems}
    merged = ph.bench_defaults() | out

    def valid(*names: str) -> bool:
        return not bad.intersection(names)

    if valid("u_db", "u_max") and merged["u_db"] >= merged["u_max"]:
        problems.append((("u_db",), f"must be below u_max = {merged['u_max']:g} V (got {merged['u_db']:g})"))
    if valid("y_start", "y_stop") and abs(out.get("y_start", 0.0)) >= merged["y_stop"]:
        problems.append((("y_start",), f"must be inside the end stops, |y_start| < y_stop = "
                                       f"{merged['y_stop']:g} m (got {out['y_start']:g})"))
    if out.get("friction_model") == ph.FRICTION_MODELS["lugre"] and valid("F_c", "F_s"):
        # sigma1's range reads sigma0 and M: with either bad, F_c and F_s are checked alone (sigma1 = 0 passes)
        damping = valid("sigma0", "sigma1", "M")
        if lugre := ph.lugre_violation(merged if damping else {**merged, "sigma1": 0.0}):
            problems.append(((lugre[0],), lugre[1]))
    if problems:
        raise Invalid(*problems)
    return out


def bench_parameters(bench: Mapping[str, Any]) -> dict[str, float]:
    """A scenario's ``bench`` as the bench FMU takes it (docs/model.md §3): every value a number,
    ``flow_model`` and ``friction_model`` their Integer codes (``iso6358`` 1, ``lugre`` 1)."""
    return {key: float(NAMED[key][v] if key in NAMED and isinstance(v, str) else v) for key, v in bench.items()}


def _bench_json_schema() -> dict[str, Any]:
    """The bench mapping's JSON schema: one property per FMU parameter, with its unit."""
    properties: dict[str, Any] = {}
    for v in BENCH_PARAMETERS:
        prop: dict[str, Any] = {"type": "number", "description": f"{v.description} ({v.unit or '1'})"}
        lo, hi, open_lo = v.minimum, v.maximum, v.open_minimum  # the FMU's bounds, or the scenario's narrower
        if v.name in _START_PRESSURES:
            lo, hi, open_lo = ph.P_ATM, ph.P_S, False
        elif v.name == "v_start":
            lo, hi = -V_START_MAX, V_START_MAX
        if math.isfinite(lo):
            prop["exclusiveMinimum" if open_lo else "minimum"] = lo
        if math.isfinite(hi):
            prop["maximum"] = hi
        if v.name in NAMED:
            prop = {"enum": [*NAMED[v.name], *NAMED[v.name].values()], "description": v.description}
        properties[v.name] = prop
    return {"additionalProperties": False, "properties": properties}


PAPER_LAWS = CHOICES["type"]
#: The gains every paper law has (docs/model.md §4), and its timing (§9); a user class takes its
#: own under ``params``.
PAPER_GAINS = ("k1", "k2", "lam", "u_max", "delay_samples")
#: The keys that belong to one law: dropped from a base whose ``controller.type`` a file changes.
LAW_KEYS = ("eps_s", "eps_sd", "k_alpha", "params")


class ControllerConfig(Strict):
    """The controller: a paper law by name or a user class ``"module:Class"`` with ``params``.

    Gains by the names of docs/model.md §4; a gain left out takes the paper's value for that law
    (k1 = 3000, k2 = 1500, lam = 15 1/s, u_max = 10 V, switching eps 0.01/0.9,
    continuous eps 0.01/0.7 and k_alpha = 15). The gains apply to the paper laws only: a user
    class receives ``params`` (and ``Ts``) and nothing else.
    """

    type: str = Field(DEFAULT_CHOICES["type"], description="twisting | linear | switching | continuous | module:Class")
    k1: float | None = _setting(_ROWS["k1"], default=None)
    k2: float | None = _setting(_ROWS["k2"], default=None)
    lam: float | None = _setting(_ROWS["lam"], "sliding-surface slope lambda", default=None)
    eps_s: float | None = _setting(_ROWS["eps_s"], default=None)
    eps_sd: float | None = _setting(_ROWS["eps_sd"], default=None)
    k_alpha: float | None = _setting(_ROWS["k_alpha"], "rate k of eq. (15)", default=None)
    u_max: float | None = _setting(_ROWS["u_max"], "command saturation", default=None)
    delay_samples: Literal[CHOICES["delay_samples"]] | None = Field(  # type: ignore[valid-type]
        None, description="1: the command computed at t_k is applied at t_{k+1} (docs/model.md §9); default 0"
    )
    params: dict[str, Any] = Field(default_factory=dict, description="keyword arguments of a user class")

    @field_validator("type")
    @classmethod
    def _known_type(cls, value: str) -> str:
        if value not in PAPER_LAWS and ":" not in value:
            raise ValueError(f"must be {', '.join(PAPER_LAWS)} or 'package.module:ClassName' (got {value!r})")
        if value not in PAPER_LAWS:  # imported now, so that a failure names this key's line
            load_user_class(value)
        return value

    @model_validator(mode="after")
    def _keys_of_the_law(self) -> ControllerConfig:
        if self.type in PAPER_LAWS:
            if self.params:
                raise Invalid((("params",), "must be left out for a paper law: params are a user class's"))
            return self
        given = [key for key in (*PAPER_GAINS, *LAW_KEYS) if key != "params" and getattr(self, key) is not None]
        if given:
            raise Invalid(*(((key,), "applies to the paper laws only; a user class takes its parameters "
                                     "under controller.params") for key in given))
        return self


class SensingConfig(Strict):
    """How the controller senses the bench (docs/model.md §4): SI units, noise as standard deviations."""

    mode: Literal[CHOICES["mode"]] = DEFAULT_CHOICES["mode"]  # type: ignore[valid-type]
    L: float = _setting(_ROWS["L"])
    order: Literal[CHOICES["order"]] = Field(  # type: ignore[valid-type]
        DEFAULT_CHOICES["order"], description="differentiator order: 2 (y', y''), 3 (also y''')")
    filter: Literal[CHOICES["filter"]] = Field(  # type: ignore[valid-type]
        DEFAULT_CHOICES["filter"], description="differentiator filtering order (Levant and Livne)")
    w_f: float = _setting(_ROWS["w_f"], "linear: corner of the filter Y(s)/(s/w_f + 1)^3")
    y_noise: float = _setting(_ROWS["y_noise"], "position noise std")
    y_quant: float = _setting(_ROWS["y_quant"])
    p_noise: float = _setting(_ROWS["p_noise"], "pressure noise std")
    p_quant: float = _setting(_ROWS["p_quant"])


#: The plausible ranges (SI units) inside which a calibration may move the sensing (docs/model.md §2.2).
SENSING_RANGES: dict[str, tuple[float, float]] = {
    "y_noise": (0.0, 20e-6),
    "y_quant": (0.0, 10e-6),
    "p_noise": (0.0, 2e3),
    "L": (1e3, 1e5),
    "w_f": (300.0, 5000.0),  # sensing.mode: linear's corner (rad/s), docs/model.md §9
}
#: ``sensing.L`` of docs/model.md §9's differentiators (``order: 3``, or ``filter`` 1 or 2); §4's
#: (order 2, no filtering) keeps §2.2's range, :data:`SENSING_RANGES`.
SECOND_ROUND_L: tuple[float, float] = (1e2, 1e6)


def l_range(sensing: Mapping[str, Any]) -> tuple[float, float]:
    """The range a calibration may move ``sensing.L`` in, for the chain ``sensing`` describes."""
    if sensing.get("order", 2) == 2 and sensing.get("filter", 0) == 0:
        return SENSING_RANGES["L"]
    return SECOND_ROUND_L


class OutputConfig(Strict):
    """What a run writes. Metrics always use every macro step, whatever ``every`` says."""

    every: Annotated[int, Field(ge=1)] = Field(1, description="record every n-th macro step")
    plots: bool = True
    figure_format: Literal["png", "svg", "pdf"] = Field("png", description="file format of the figures")
    trace: bool = True
    format: Literal["csv", "parquet"] = Field(
        "csv", description="the trace's file: trace.csv, or trace.parquet (zstd; smaller, faster to write)"
    )


#: Macro steps a run may have at most (a scenario's and an SSP archive's).
MAX_STEPS = 10**10


def steps_problem(duration: float, step: float, written: set[str]) -> tuple[tuple[str, ...], str] | None:
    """What is wrong with ``duration`` and ``step`` together (a run is a whole number of steps, at
    least one, at most 1e10), as ``(key path, reason)``, or ``None``; ``written``: the keys the
    file gave (the step is blamed unless only the duration was written)."""
    n = duration / step
    if not math.isfinite(n) or n > MAX_STEPS:
        return ("step",), f"must give at most {MAX_STEPS:.0e} steps of the duration (got {n:g})"
    if abs(n - round(n)) > 1e-6:
        if "step" not in written and "duration" in written:
            return ("duration",), (f"must be a whole number of steps of {step:.10g} s "
                                   f"(got {duration:.10g} s: {n:.10g} steps)")
        return ("step",), (f"must divide the duration {duration:.10g} s into whole steps "
                           f"(got {step:.10g} s: {n:.10g} steps)")
    if round(n) < 1:
        return ("step",), f"must not exceed the duration {duration:g} s (got {step:g} s)"
    return None


class Scenario(Strict):
    """One co-simulation run; see the module docstring for the file format."""

    name: str = Field(..., min_length=1, pattern=NAME_PATTERN)
    description: str = ""
    extends: str | list[str] | None = Field(
        None, description="base scenario file(s), relative to this one or to the shipped scenarios/ folder; "
        "later ones override earlier ones"
    )
    duration: PositiveFloat = Field(60.0, description="simulated time (s)")
    step: PositiveFloat = Field(2e-4, description="macro step = controller sampling period Ts (s)")
    master: MasterConfig = MasterConfig()
    reference: ReferenceConfig = ReferenceConfig()
    load: LoadConfig = LoadConfig()
    bench: dict[str, Any] = Field(default_factory=dict, description="bench FMU parameters by name (docs/model.md §2.2)",
                                  json_schema_extra=_bench_json_schema())
    controller: ControllerConfig = ControllerConfig()
    sensing: SensingConfig = SensingConfig()
    output: OutputConfig = OutputConfig()
    seed: Annotated[int, Field(ge=0)] = 0

    @field_validator("bench")
    @classmethod
    def _bench(cls, value: dict[str, Any]) -> dict[str, float | str]:
        # the models by name (flow_model: iso6358), as a file writes them and as scenario.bench
        # shows them; the FMU takes their Integer codes, bench_parameters(scenario.bench)
        return {key: NAME_OF[key][int(v)] if key in NAMED else v for key, v in check_bench(value).items()}

    @model_validator(mode="after")
    def _steps(self, info: ValidationInfo) -> Scenario:
        # the keys written last (an override, a --set, a model_copy) are the ones to blame, else the file's
        written = (info.context or {}).get("written") or self.model_fields_set
        problem = steps_problem(self.duration, self.step, written)
        if problem is not None:
            raise Invalid(problem)
        return self

    def model_copy(self, *, update: Mapping[str, Any] | None = None, deep: bool = False) -> Scenario:
        """A copy with ``update``'s keys replaced, validated as a file is: pydantic's own copy skips
        validation, so an impossible value (a duration that is not a whole number of steps) would
        reach a run. Raises :class:`ScenarioError` in the scenario's one-line form."""
        if not update:
            return super().model_copy(deep=deep)
        plain = {k: v.model_dump(exclude_unset=True) if isinstance(v, BaseModel) else v for k, v in update.items()}
        # merged as a variant file's keys are: a mapping key by key (controller={"k1": ...} keeps the law)
        data = merge(self.model_dump(exclude_unset=True), plain)
        fields_set = set(self.model_fields_set) | set(update)
        label = f"{self.name} (model_copy)"
        where = {leaf: (label, None) for leaf in leaves(plain)}
        try:
            copy = type(self).model_validate(data, context={"written": set(plain)})
        except ValidationError as exc:
            raise ScenarioError(error_lines(with_steps(problems(exc, type(self)), data, set(plain)), where,
                                            label)) from None
        object.__setattr__(copy, "__pydantic_fields_set__", fields_set)
        return copy

    @property
    def n_steps(self) -> int:
        """Number of macro steps ``N = duration/step``."""
        return round(self.duration / self.step)

    def resolved(self) -> dict[str, Any]:
        """The scenario as plain data with every default filled in and no ``extends``."""
        data = self.model_dump(mode="json")
        data.pop("extends", None)
        ctrl = data["controller"]
        if ctrl["type"] in EPS_DEFAULTS:  # a paper law: its gains, explicit; the others dropped
            applies = {"k1", "k2", "lam", "u_max"}
            applies |= {"eps_s", "eps_sd"} if ctrl["type"] in ("switching", "continuous") else set()
            applies |= {"k_alpha"} if ctrl["type"] == "continuous" else set()
            defaults = {**CONTROLLER_DEFAULTS, **EPS_DEFAULTS[ctrl["type"]]}
            for key in ("k1", "k2", "lam", "eps_s", "eps_sd", "k_alpha", "u_max"):
                if key not in applies:
                    ctrl.pop(key)
                elif ctrl[key] is None:
                    ctrl[key] = defaults[key]
            if ctrl["delay_samples"] is None:
                ctrl["delay_samples"] = 0
            if not ctrl["params"]:
                ctrl.pop("params")
        else:  # a user class: its type and params, and any key common to every controller
            for key in (*PAPER_GAINS, *LAW_KEYS):
                if ctrl.get(key) is None:
                    ctrl.pop(key, None)
        return data

    def to_yaml(self) -> str:
        """The resolved scenario as YAML (``scenario.yaml``): ``yaml.safe_dump``'s text, written by
        libyaml's emitter when PyYAML has it (the same text, about 8x faster than the Python one:
        a sweep's worker writes one a run)."""
        return yaml.dump(self.resolved(), Dumper=SAFE_DUMPER, sort_keys=False)


# ------------------------------------------------------------------------------------------
# YAML with line numbers
# ------------------------------------------------------------------------------------------

Where = dict[tuple[str, ...], tuple[str, int]]
SAFE_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)


class _Loader(yaml.SafeLoader):
    """SafeLoader that also reads ``2e-4`` as a float (YAML 1.1 asks for ``2.0e-4``)."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(
        r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
        |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
        |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
        |[-+]?\.(?:inf|Inf|INF)
        |\.(?:nan|NaN|NAN))$""",
        re.X,
    ),
    list("-+0123456789."),
)


def read_text(path: Path, what: str = "scenario") -> str:
    """The text of a scenario or sweep file; refused in one line if unreadable, not UTF-8 or over
    :data:`MAX_FILE_BYTES` (read no further than that, whatever the file's size)."""
    try:
        with path.open("rb") as f:
            raw = f.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read the {what}: {exc.strerror}") from None
    if len(raw) > MAX_FILE_BYTES:
        raise ScenarioError(f"{path}: too large for a {what} file (over {MAX_FILE_BYTES // 1_000_000} MB)")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{path}: not a UTF-8 text file (byte {exc.start})") from None


def load_model(path: Path, what: str, model: type[BaseModel], error: type[Exception]) -> tuple[Any, Where]:
    """Read the YAML file ``path`` (a ``what``: sweep, calibration) into the strict ``model``; return it
    with the line of every key path. Every problem is raised as ``error`` with one line each,
    ``file:line: key.path: reason``, as scenario files report them."""
    source = str(path)
    where: Where = {}
    try:
        node = compose(read_text(path, what), source)
        if node is None:
            raise error(f"{source}:1: the file is empty")
        if not isinstance(node, yaml.MappingNode):
            raise error(f"{source}:{node.start_mark.line + 1}: a {what} is a mapping of keys")
        data = to_data(node, source, (), where)
    except ScenarioError as exc:
        raise error(exc.problems) from None
    try:
        return model.model_validate(data), where
    except ValidationError as exc:
        raise error(error_lines(problems(exc, model), where, source)) from None


def compose(text: str, source: str) -> yaml.Node | None:
    try:
        return yaml.compose(text, Loader=_Loader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = mark.line + 1 if mark is not None else 0
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ScenarioError(f"{source}:{line}: not valid YAML: {problem}") from None
    except RecursionError:  # PyYAML composes nested collections recursively
        raise ScenarioError(f"{source}: nested deeper than Python can read") from None


class _Walk:
    """What one :func:`to_data` walk has seen: YAML aliases share nodes, so a node met again is
    an alias being expanded, and those are counted against :data:`MAX_ALIAS_NODES`."""

    def __init__(self) -> None:
        self.seen: set[int] = set()
        self.repeated = 0
        self.constructor = _Loader("")  # one for the walk: building a loader costs more than a value


def to_data(node: yaml.Node, source: str, path: tuple[str, ...], where: Where, walk: _Walk | None = None) -> Any:
    """Plain data from a YAML node, recording the line of every key path in ``where``."""
    walk = walk or _Walk()
    line = node.start_mark.line + 1
    if id(node) in walk.seen:
        walk.repeated += 1
        if walk.repeated > MAX_ALIAS_NODES:  # named by the top-level key whose value grew so large
            top = where.get(path[:1], (source, line))[1]
            raise ScenarioError(f"{source}:{top}: {'.'.join(path[:1]) or '(top level)'}: YAML aliases expand to "
                                f"more than {MAX_ALIAS_NODES} values")
    walk.seen.add(id(node))
    if len(path) > MAX_NESTING:
        raise ScenarioError(f"{source}:{line}: nested deeper than {MAX_NESTING} levels")
    where[path] = (source, line)
    if isinstance(node, yaml.MappingNode):
        out: dict[str, Any] = {}
        for key_node, value_node in node.value:
            if not isinstance(key_node, yaml.ScalarNode):
                raise ScenarioError(f"{source}:{key_node.start_mark.line + 1}: keys must be plain text")
            key = key_node.value
            if key in out:
                raise ScenarioError(f"{source}:{key_node.start_mark.line + 1}: {'.'.join((*path, key))}: duplicate key")
            where[(*path, key)] = (source, key_node.start_mark.line + 1)
            out[key] = to_data(value_node, source, (*path, key), where, walk)
            where[(*path, key)] = (source, key_node.start_mark.line + 1)
        return out
    if isinstance(node, yaml.SequenceNode):
        return [to_data(v, source, (*path, str(i)), where, walk) for i, v in enumerate(node.value)]
    try:
        return walk.constructor.construct_object(node)
    except Exception as exc:  # PyYAML's constructors raise anything on a bad tagged value (!!int abc)
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ScenarioError(f"{source}:{line}: {'.'.join(path) or '(top level)'}: not a value: {problem}") from None


def _merge_mappings(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge_mappings(out[key], value)
        else:
            out[key] = value
    return out


def merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``over`` merged over ``base``: mappings key by key, everything else replaced.

    If ``over`` changes ``controller.type``, the base's keys that belong to its law go (the eps
    bands, ``k_alpha``, ``params``), and so do the paper gains unless both types are paper laws:
    a variant may then name its own class over a paper scenario, and a paper law's bands never
    leak into another's.
    """
    out = _merge_mappings(base, over)
    below, above = base.get("controller"), over.get("controller")
    if isinstance(below, dict) and isinstance(above, dict) and "type" in above:
        old, new = below.get("type", ControllerConfig().type), above["type"]
        if old != new:
            dropped = set(LAW_KEYS)
            if old not in PAPER_LAWS or new not in PAPER_LAWS:
                dropped |= set(PAPER_GAINS)
            out["controller"] = _merge_mappings({k: v for k, v in below.items() if k not in dropped}, above)
    return out


def find_base(path: Path, name: str) -> Path | None:
    """The file ``extends: name`` means in ``path``: relative to it, else to the shipped scenarios."""
    for folder in (path.parent, SCENARIO_ROOT):
        candidate = (folder / name).resolve()
        if candidate.is_file():
            return candidate
    return None


def read(path: Path, where: Where, chain: tuple[Path, ...] = ()) -> dict[str, Any]:
    source = str(path)
    if path.resolve() in chain:
        raise ScenarioError(f"{source}:1: extends: circular ({' -> '.join(str(p) for p in (*chain, path))})")
    node = compose(read_text(path), source)
    if node is None:
        raise ScenarioError(f"{source}:1: the file is empty")
    if not isinstance(node, yaml.MappingNode):
        raise ScenarioError(f"{source}:{node.start_mark.line + 1}: a scenario is a mapping of keys")
    own: Where = {}
    data = to_data(node, source, (), own)
    bases = data.get("extends")
    if bases is None:
        where.update(own)
        return data
    if isinstance(bases, str):  # one base, or a list: later bases override earlier ones
        bases = [bases]
    line = own[("extends",)][1]
    if not isinstance(bases, list) or not all(isinstance(b, str) for b in bases):
        raise ScenarioError(f"{source}:{line}: extends: must be a file name or a list of file names")
    if len(chain) >= MAX_EXTENDS:
        raise ScenarioError(f"{source}:{line}: extends: must be at most {MAX_EXTENDS} files deep "
                            f"(this file is {len(chain) + 1} deep, from {chain[0]})")
    merged: dict[str, Any] = {}
    for base_name in bases:  # later bases override earlier ones, the file itself overrides all
        base_path = find_base(path, base_name)
        if base_path is None:
            raise ScenarioError(
                f"{source}:{line}: extends: no such file {base_name!r} (looked for "
                f"{(path.parent / base_name).resolve()} and {SCENARIO_ROOT / base_name}: paths are relative "
                "to the scenario file or to the shipped scenarios/ folder)"
            )
        base = read(base_path, where, (*chain, path.resolve()))
        for key in ("name", "description", "extends"):  # a file's own: not inherited
            base.pop(key, None)
            where.pop((key,), None)  # so that an error on them points at this file, not the base
        merged = merge(merged, base)
    where.update(own)  # the variant's own keys point at the variant
    return merge(merged, data)


def _known_prefix(where: Where, loc: tuple[Any, ...]) -> tuple[str, ...]:
    """The longest start of the key path ``loc`` whose line ``where`` knows."""
    path = tuple(str(p) for p in loc)
    while path and path not in where:
        path = path[:-1]
    return path


def locate(where: Where, loc: tuple[Any, ...], fallback: str) -> str:
    source, line = where.get(_known_prefix(where, loc), (fallback, None))
    return source if line is None else f"{source}:{line}"


_UNION_TAGS = {"float", "int", "str", "bool", "none"}


def _clean_loc(loc: tuple[Any, ...]) -> tuple[str, ...]:
    """The key path of a pydantic error, without the tags it adds for the members of a union
    (``float``, ``list[str]``, ``function-after[...]``)."""
    return tuple(str(p) for p in loc if str(p) not in _UNION_TAGS and "[" not in str(p))


def _short_repr(value: Any, limit: int = 40) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def close_match(name: str, known: Any) -> str | None:
    """The name in ``known`` closest to ``name``, case aside (``Fc`` -> ``F_c``), or ``None``."""
    import difflib

    lowered = {k.lower(): k for k in known}
    close = difflib.get_close_matches(name.lower(), list(lowered), n=1)
    return lowered[close[0]] if close else None


def _model_at(model: Any, loc: tuple[str, ...]) -> Any:
    """The pydantic model that the key path ``loc`` names inside ``model``, or ``None``."""
    import typing

    parts = list(loc)
    while parts:
        field = getattr(model, "model_fields", {}).get(parts.pop(0))
        if field is None:
            return None
        args = typing.get_args(field.annotation)
        if typing.get_origin(field.annotation) is dict:  # a mapping of models: skip its key
            if not parts:
                return None
            parts.pop(0)
        candidates = [a for a in (field.annotation, *args) if isinstance(a, type)]
        model = next((a for a in candidates if issubclass(a, BaseModel)), None)
    return model


def unknown_key(model: Any, loc: tuple[str, ...]) -> str:
    """``unknown key`` with the closest key the section at ``loc[:-1]`` has, or the list of them."""
    section = _model_at(model, loc[:-1])
    known = tuple(getattr(section, "model_fields", ()))
    close = close_match(loc[-1], known) if loc else None
    if close:
        return f"unknown key; did you mean {close!r}?"
    return f"unknown key; known: {', '.join(known)}" if known else "unknown key"


#: pydantic's error types in the schema's wording, one style for every message.
_WORDING = {
    "greater_than": "must be > {gt}",
    "greater_than_equal": "must be >= {ge}",
    "less_than": "must be < {lt}",
    "less_than_equal": "must be <= {le}",
    "finite_number": "must be finite",
    "float_type": "must be a number",
    "float_parsing": "must be a number",
    "int_type": "must be a whole number",
    "int_parsing": "must be a whole number",
    "int_from_float": "must be a whole number",
    "bool_type": "must be true or false",
    "bool_parsing": "must be true or false",
    "string_type": "must be text",
    "literal_error": "must be {expected}",
    "string_too_short": "must not be empty",
    "too_short": "must hold at least {min_length} item(s)",
    "too_long": "must hold at most {max_length} item(s)",
    "dict_type": "must be a mapping of keys",
    "model_type": "must be a mapping of keys",
    "model_attributes_type": "must be a mapping of keys",
    "list_type": "must be a list",
    "tuple_type": "must be a list",
    "missing": "required key missing",
}


def problems(exc: ValidationError, model: Any) -> list[tuple[tuple[str, ...], str]]:
    """Every problem of a pydantic error on ``model``, as (key path, message), once per key path."""
    out: dict[tuple[str, ...], str] = {}
    for err in exc.errors():
        loc = _clean_loc(err["loc"])
        error = (err.get("ctx") or {}).get("error")
        if isinstance(error, Invalid):
            for sub, message in error.problems:
                out.setdefault((*loc, *sub), message)
            continue
        kind = err["type"]
        if kind == "extra_forbidden":
            message = unknown_key(model, loc)
        elif kind == "string_pattern_mismatch" and err["ctx"]["pattern"] == NAME_PATTERN:
            message = "must be letters, digits, '_', '.' and '-' only, and not begin with '.' or '-'"
        elif kind in _WORDING:
            ctx = {k: f"{v:g}" if isinstance(v, float) else v for k, v in (err.get("ctx") or {}).items()}
            message = _WORDING[kind].format(**ctx)
        else:
            message = err["msg"].removeprefix("Value error, ").replace("Input should be", "must be")
        scalar = not isinstance(err.get("input"), dict | list)
        if kind not in ("missing", "extra_forbidden") and "got" not in message and scalar:
            message += f" (got {_short_repr(err['input'])})"
        out.setdefault(loc, message)
    return list(out.items())


#: A key as a scenario, sweep or calibration writes one (or a list index): shown in a message as it
#: is. Anything else is some other file's text (a YAML file can be any file a key names), never shown.
KEY_TEXT = re.compile(r"[A-Za-z_][A-Za-z0-9_.\-]{0,63}|\d{1,6}")


def shown_key(part: str) -> str:
    """``part`` of a key path as a message shows it: itself if it reads as a key, else a placeholder."""
    return part if KEY_TEXT.fullmatch(part) else "(a line that is not a key)"


def error_lines(found: list[tuple[tuple[str, ...], str]], where: Where, source: str) -> list[str]:
    """``file:line: key.path: message`` for each problem, in the order of the files' lines. A key
    that is not a key's text is not quoted (:func:`shown_key`): the file is named with the line."""
    located = []
    for loc, message in found:
        place = where.get(_known_prefix(where, loc), (source, 0))  # sorted by file, then line
        key = ".".join(shown_key(str(p)) for p in loc) if loc else "(top level)"
        located.append((place, f"{locate(where, loc, source)}: {key}: {message}"))
    return [text for _, text in sorted(located, key=lambda item: item[0])]


def with_steps(found: list[tuple[tuple[str, ...], str]], data: Any, written: set[str]) -> list:
    """``found`` and the steps' problem: pydantic checks the whole only when the parts are valid, so a
    file with another mistake would not say that its step does not divide its duration."""
    if not any(loc[:1] in (("duration",), ("step",)) for loc, _ in found) and isinstance(data, dict):
        duration, step = data.get("duration", 60.0), data.get("step", 2e-4)
        # a whole number is a duration too (`duration: 10`): strict pydantic takes an int for a float
        if all(isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x) and x > 0
               for x in (duration, step)):
            extra = steps_problem(duration, step, written)
            if extra is not None:
                return [*found, extra]
    return found


def from_data(data: dict[str, Any], where: Where | None = None, source: str = "<scenario>",
              written: set[str] | None = None) -> Scenario:
    """Validate plain data into a :class:`Scenario`; errors name the key path (and line, if known).
    ``written``: the top-level keys set last (overrides), blamed first for the steps' problem."""
    where = where or {}
    try:
        return Scenario.model_validate(data, context={"written": written} if written else None)
    except ValidationError as exc:
        found = with_steps(problems(exc, Scenario), data, written or set(data))
        raise ScenarioError(error_lines(found, where, source)) from None


def find(name: str | Path) -> Path:
    """The file ``name`` means: a path (absolute, or from the current folder), else a shipped
    file's name as ``extends:`` finds it (``paper/switching`` or ``paper/switching.yaml``, under
    ``scenarios/``; sweeps and calibrations too: ``sweeps/eps-bands``), from any folder, also as
    the docs write it from the checkout (``scenarios/sweeps/eps-bands.yaml``). Refused in one line,
    naming where it looked."""
    path = Path(name)
    tried = [path] if path.is_absolute() else [path, SCENARIO_ROOT / path]
    if not path.is_absolute() and path.parts[:1] == (SCENARIO_ROOT.name,):  # as the docs write it, from the checkout
        tried.append(SCENARIO_ROOT.joinpath(*path.parts[1:]))
    for candidate in tried:
        for file in (candidate, candidate.with_name(candidate.name + ".yaml")):
            if file.is_file():
                return file
    looked = " and ".join(str(t) for t in tried)
    raise ScenarioError(f"{name}: no such scenario file (looked for {looked}, with and without .yaml; "
                        "`cosim list` shows the shipped ones)")


def found_or_as_given(path: Path) -> Path:
    """``path`` if it exists, else the shipped file it names (:func:`find`), else ``path`` as given:
    the readers of sweep and calibration files take the commands' names too, and word a missing
    file their own way."""
    if path.exists():
        return path
    try:
        return find(path)
    except ScenarioError:
        return path


def parse_sets(items: Sequence[str], option: str = "--set") -> dict[str, Any]:
    """``key.path=value`` settings (the command line's ``--set``) as nested data; each value is read
    as YAML reads a value in a file (``2.5e3`` a number, ``lugre`` a text, ``[1, 2]`` a list)."""
    data: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        path = key.strip().split(".")
        if not sep or not all(p.strip() for p in path):
            raise ScenarioError(f"{option} {item!r}: must be key.path=value (for example controller.k1=2500)")
        try:
            node = yaml.compose(text or "null", Loader=_Loader)
            value = to_data(node, option, (), {}) if node is not None else None
        except (yaml.YAMLError, ScenarioError):
            raise ScenarioError(f"{option} {item!r}: the value is not a YAML value") from None
        _set_path(data, [p.strip() for p in path], value, f"{option} {item!r}")
    return data


def _set_path(data: dict[str, Any], path: list[str], value: Any, what: str) -> None:
    here = data
    for i, part in enumerate(path[:-1]):
        nxt = here.setdefault(part, {})
        if not isinstance(nxt, dict):
            raise ScenarioError(f"{what}: {'.'.join(path[:i + 1])} is set to a value and has no keys")
        here = nxt
    here[path[-1]] = value


def leaves(data: Mapping[str, Any], prefix: tuple[str, ...] = ()) -> list[tuple[str, ...]]:
    out: list[tuple[str, ...]] = []
    for key, value in data.items():
        path = (*prefix, str(key))
        out += leaves(value, path) if isinstance(value, Mapping) and value else [path]
    return out


def load(path: str | Path, overrides: Mapping[str, Any] | None = None, *, label: str = "override") -> Scenario:
    """Read, merge (``extends``) and validate a scenario file (:func:`find` resolves ``path``).

    ``overrides``: the scenario's own keys, nested (``{"duration": 10.0, "controller": {"k1":
    2500.0}}``), merged over the file as a variant's keys are; validated with the file, a problem
    named ``<label> key.path`` (the command line's ``--set``)."""
    path = find(path)
    where: Where = {}
    data = read(path, where)
    if overrides:
        if not isinstance(overrides, Mapping):
            raise ScenarioError(f"{label}: must be a mapping of the scenario's keys (got {_short_repr(overrides)})")
        data = merge(data, dict(overrides))
        for leaf in leaves(overrides):
            for depth in range(1, len(leaf) + 1):
                where[leaf[:depth]] = (label, None)
        return from_data(data, where, str(path), written=set(overrides))
    return from_data(data, where, str(path))


def json_schema() -> str:
    """The JSON schema of a scenario file, as printed by ``cosim schema``."""
    return json.dumps(Scenario.model_json_schema(), indent=2)


def shipped() -> list[Path]:
    """Every runnable scenario shipped under ``scenarios/`` (sweeps, calibrations and ``_`` fragments
    excluded)."""
    return sorted(
        p for p in SCENARIO_ROOT.rglob("*.yaml")
        if not {"sweeps", "calibration"} & set(p.parts) and not p.name.startswith("_")
    )
