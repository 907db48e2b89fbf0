"""Calibration files (``cosim calibrate``): the schema and the measured trace (docs/calibration.md).

A calibration file is strict YAML, refused with one line ``file:line: key.path: reason`` like a
scenario. Trace mode::

    name: my-bench                 # the default output folder is results/calibrations/<name>/
    trace: measured.csv            # relative to this file; columns time, u, u_load and any of FIT_COLUMNS
    fit: [y, p_P, p_N]             # the columns compared
    bench: {T: 295.0}              # known bench values; the others keep their defaults
    parameters:                    # identified, each with its bounds
      bench.F_c: [0.0, 150.0]
      bench.tau_valve: [1.0e-4, 5.0e-3]
    optimizer: {method: least_squares, evaluations: 400, seed: 1}   # or method: cma

Metrics mode replaces ``trace`` and ``fit`` by ``targets``: scenarios (relative to this file),
each with ``overrides`` (dotted scenario keys) and ``metrics``, a mapping from a dotted path into
the run's ``metrics.json`` (``mean_abs_error``, ``by_phase.motion.mean_alpha``) to a ``target``
value or a ``band: [lo, hi]``, a ``weight`` and a ``scale``.

``relative`` maps a bench parameter to an expression over bench values (``bench.F_s: bench.F_c``):
its bounds are then factors, and the bench gets the factor times the expression at each point
(:mod:`cosim.studies.relative`, shared with sweep files).

Bounds must lie inside the ranges docs/model.md §2.2 lets a calibration move a value
(:data:`fmu_plant.physics.PLAUSIBLE_RANGES`, :data:`cosim.scenario.SENSING_RANGES`); a bench
value without such a range must stay inside the bench's own domain at both bounds.
"""

from __future__ import annotations

import json
import re
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field, field_validator, model_validator

from fmu_plant import physics as ph

from .. import scenario as sc
from ..reports import table
from . import relative as relative_values
from .sweep_schema import check_path

#: A column name of a trace header; the first line's length read at most.
COLUMN_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_.]*")
MAX_HEADER_CHARS = 4096

#: Trace columns that can be fitted: the bench FMU's outputs a bench's sensors measure.
FIT_COLUMNS = ("y", "p_P", "p_N", "p_P_load", "p_N_load", "F_ext")
#: Columns every trace has: the time (s) and the two commands applied over each sample (V).
INPUT_COLUMNS = ("time", "u", "u_load")
#: Fewest samples a trace may have: below this the fit says more about the noise than the bench.
MIN_SAMPLES = 50
#: Relative tolerance on the time step of a trace written with a fixed sampling period.
STEP_TOLERANCE = 1e-6


class CalibrationError(sc.ScenarioError):
    """A calibration that cannot run; ``str()`` is one line: ``file:line: key.path: reason``."""


Bounds = Annotated[list[float], Field(min_length=2, max_length=2, description="[lo, hi]")]


class Optimizer(sc.Strict):
    """The search: SciPy's bounded trust region or CMA-ES, with a budget of FMU evaluations."""

    method: Literal["least_squares", "cma"] = "least_squares"
    evaluations: Annotated[int, Field(ge=1)] = Field(400, description="most runs of the model, Jacobians included")
    seed: Annotated[int, Field(ge=1)] = Field(1, description="CMA-ES's random seed (cma reads 0 as the clock)")
    start: dict[str, float | int | str] = Field(
        default_factory=dict, description="start values; default: mid-bounds, a choice's first value"
    )
    log: list[str] = Field(default_factory=list, description="parameters searched in log scale (bounds > 0)")
    diagonal_decoding: bool = Field(
        True, description="cma: learn each coordinate's scale apart from the covariance (dd-CMA, Akimoto and "
                          "Hansen 2020); false: plain CMA-ES, as the paper-fidelity search ran"
    )


class MetricGoal(sc.Strict):
    """One target metric: a value to reach or a band to fall into, with its weight and scale."""

    target: float | None = None
    band: Bounds | None = None
    weight: Annotated[float, Field(gt=0)] = 1.0
    scale: Annotated[float, Field(gt=0)] | None = Field(
        None, description="what one unit of miss is worth; default |target| (or 1), the band's width"
    )

    @model_validator(mode="after")
    def _target_or_band(self) -> MetricGoal:
        if (self.target is None) == (self.band is None):
            raise ValueError("give either target or band")
        if self.band is not None and not self.band[0] <= self.band[1]:
            raise ValueError(f"band: needs lo <= hi (got {list(self.band)})")
        return self

    @property
    def unit(self) -> float:
        """The miss that counts as 1 in the residual."""
        if self.scale is not None:
            return self.scale
        if self.band is not None:
            return self.band[1] - self.band[0] or 1.0
        return abs(self.target) or 1.0


class Target(sc.Strict):
    """A scenario run in metrics mode and what its metrics should be."""

    name: str | None = Field(None, pattern=r"^[A-Za-z_][A-Za-z0-9_]*$",
                             description="how relations name this target's metrics")
    scenario: str = Field(..., description="scenario file, relative to the calibration file")
    overrides: dict[str, Any] = Field(default_factory=dict, description="dotted scenario keys set for this run")
    metrics: dict[str, MetricGoal] = Field(default_factory=dict)


class Relation(MetricGoal):
    """A goal on an expression over named targets' metrics (``1 - switching.energy / twisting.energy``)."""

    expression: str = Field(..., min_length=1)

    @field_validator("expression")
    @classmethod
    def _arithmetic(cls, value: str) -> str:
        problem = table.check_expression(value)
        if problem:
            raise ValueError(problem)
        return value


class Calibration(sc.Strict):
    """One calibration file; see the module docstring for the format."""

    name: str = Field(..., min_length=1, pattern=r"^[A-Za-z0-9_.\-]+$")
    description: str = ""
    trace: str | None = Field(None, description="measured trace (CSV), relative to this file")
    fit: Annotated[list[str], Field(min_length=1)] | None = Field(None, description="trace columns compared")
    start_samples: Annotated[int, Field(ge=1)] = Field(
        1, description="the start position and pressures: the mean of this many first samples (a recording "
                       "that begins at rest averages its sensor noise away)"
    )
    targets: Annotated[list[Target], Field(min_length=1)] | None = None
    bench: dict[str, float | int | str] = Field(default_factory=dict, description="known bench values")
    relations: list[Relation] = Field(default_factory=list, description="goals across named targets")
    acceptance: bool = Field(False, description="docs/model.md §8 and §9's bands (cosim.reports.table) as goals, "
                                                "over targets named switching, twisting, linear, continuous")
    parameters: Annotated[dict[str, Bounds], Field(min_length=1)]
    choices: dict[str, Annotated[list[float | int | str], Field(min_length=2)]] = Field(
        default_factory=dict, description="discrete values searched (cma: a coordinate rounded to a choice)"
    )
    relative: dict[str, str] = Field(default_factory=dict, description=relative_values.DESCRIPTION)
    optimizer: Optimizer = Optimizer()

    @field_validator("bench")
    @classmethod
    def _bench(cls, value: dict[str, Any]) -> dict[str, float]:
        return sc.check_bench(value)

    @field_validator("fit")
    @classmethod
    def _fit(cls, value: list[str]) -> list[str]:
        for name in value:
            if name not in FIT_COLUMNS:
                raise ValueError(f"{name!r} cannot be fitted; the columns are {', '.join(FIT_COLUMNS)}")
        if len(set(value)) != len(value):
            raise ValueError("a column is named twice")
        return value

    @model_validator(mode="after")
    def _one_mode(self) -> Calibration:
        if (self.trace is None) == (self.targets is None):
            raise ValueError("give either trace (with fit) or targets")
        if self.trace is not None and self.fit is None:
            raise ValueError("trace mode needs fit: the columns compared")
        if self.targets is not None and self.fit is not None:
            raise ValueError("fit applies to a trace; metrics mode compares the targets' metrics")
        if self.optimizer.method == "cma" and len(self.parameters) + len(self.choices) < 2:
            raise ValueError("cma searches two parameters or more; use least_squares for one")
        if self.targets is None and (self.relations or self.acceptance or self.choices):
            raise ValueError("relations, acceptance and choices apply to metrics mode (targets)")
        if self.choices and self.optimizer.method != "cma":
            raise ValueError("choices are searched by cma only (a finite difference does not see a choice)")
        if self.targets is not None and not (self.relations or self.acceptance
                                             or any(t.metrics for t in self.targets)):
            raise ValueError("metrics mode needs a goal: targets' metrics, relations or acceptance")
        return self

    @property
    def keys(self) -> list[str]:
        """The searched parameters' dotted keys, in file order, the choices last."""
        return [*self.parameters, *self.choices]


def checked_bench(values: dict[str, Any]) -> dict[str, float]:
    """:func:`cosim.scenario.check_bench`, its problems in one message that names the keys."""
    try:
        return sc.check_bench(values)
    except sc.Invalid as exc:
        raise ValueError("; ".join(f"{'.'.join(path)}: {message}" for path, message in exc.problems)) from None


def check_parameter(key: str, bounds: Bounds, trace_mode: bool, known_bench: dict[str, float],
                    relative: bool = False) -> str | None:
    """Why ``key: bounds`` cannot be identified, or ``None``. The bounds of a ``relative`` parameter
    are factors: the bench checks the value they give at each point (a point it refuses is a bad one)."""
    section, _, name = key.partition(".")
    if trace_mode and section != "bench":
        return "a trace identifies bench values only (bench.<name>)"
    if section not in ("bench", "sensing"):
        return "calibration moves bench and sensing values only (bench.<name>, sensing.<name>)"
    problem = check_path(key)
    if problem:
        return problem
    if section == "bench" and name in known_bench:
        return f"also given as a known value in bench: {name} = {known_bench[name]}"
    lo, hi = bounds
    if not lo < hi:
        return f"bounds must be [lo, hi] with lo < hi (got {list(bounds)})"
    if relative:
        return None if section == "bench" else "relative bounds apply to bench values only (bench.<name>)"
    allowed = ph.PLAUSIBLE_RANGES.get(name) if section == "bench" else sc.SENSING_RANGES.get(name)
    if key == "sensing.L":  # the widest, §9's: each point is held to its chain's range (sc.l_range)
        allowed = sc.SECOND_ROUND_L
    if allowed is not None:
        if lo < allowed[0] or hi > allowed[1]:
            return (f"bounds {list(bounds)} leave the range docs/model.md §2.2 allows, "
                    f"{list(allowed)}" + (" (or 0: no lag, not a bound)" if name == "tau_valve" else ""))
        return None
    if section == "sensing":
        return f"sensing.{name} is not calibrated; these are: {', '.join(sc.SENSING_RANGES)}"
    if name == "flow_model":
        return "flow_model is a choice, not a value to fit"
    for value in bounds:
        try:
            checked_bench({**known_bench, name: value})
        except ValueError as exc:
            return f"the bound {value} is outside the bench's domain: {exc}"
    return None


def load_calibration(path: str | Path) -> tuple[Calibration, sc.Where]:
    """Read and validate a calibration file; return it with the line of every key path.

    Raises :class:`CalibrationError` with every problem found, one ``file:line: key: reason`` each."""
    path = sc.found_or_as_given(Path(path))  # a path, or a shipped file's name (cosim.scenario.find)
    source = str(path)
    calibration, where = sc.load_model(path, "calibration", Calibration, CalibrationError)
    found: list[tuple[tuple[str, ...], str]] = []
    for key, bounds in calibration.parameters.items():
        problem = check_parameter(key, bounds, calibration.trace is not None, calibration.bench,
                                  key in calibration.relative)
        if problem:
            found.append((("parameters", key), problem))
    for key, expression in calibration.relative.items():
        problem = relative_values.problem(key, expression, calibration.parameters, calibration.relative)
        if problem:
            found.append((("relative", key), problem))
    for key in calibration.choices:
        problem = check_path(key) or (f"also searched in parameters: {key}" if key in calibration.parameters else None)
        if problem:
            found.append((("choices", key), problem))
    for key, value in calibration.optimizer.start.items():
        if key in calibration.choices:
            if value not in calibration.choices[key]:
                found.append((("optimizer", "start", key), f"{value!r} is not one of {calibration.choices[key]}"))
        elif key not in calibration.parameters:
            found.append((("optimizer", "start", key), "not one of the parameters identified"))
        elif isinstance(value, str) or not calibration.parameters[key][0] <= value <= calibration.parameters[key][1]:
            found.append((("optimizer", "start", key), f"{value} is outside its bounds {calibration.parameters[key]}"))
    for i, key in enumerate(calibration.optimizer.log):
        if key not in calibration.parameters:
            found.append((("optimizer", "log", str(i)), f"{key} is not one of the parameters"))
        elif calibration.parameters[key][0] <= 0:
            found.append((("optimizer", "log", str(i)), f"{key}: a log scale needs bounds > 0"))
    names = [t.name for t in calibration.targets or [] if t.name is not None]
    if len(set(names)) != len(names):
        found.append((("targets",), "a target name is given twice"))
    needed = [(("acceptance",), [law for law in table.LAWS if law not in names])] if calibration.acceptance else []
    for i, relation in enumerate(calibration.relations):
        needed.append((("relations", str(i), "expression"),
                       list(dict.fromkeys(p[0] for p in table.names_in(relation.expression) if p[0] not in names))))
    for where_, missing in needed:
        if missing:
            found.append((where_, f"no target named {', '.join(map(repr, missing))} "
                                  f"(the targets' names: {', '.join(names) or 'none'})"))
    if calibration.trace is not None and not (path.parent / calibration.trace).is_file():
        found.append((("trace",), f"no such file {calibration.trace!r} (relative to the calibration file)"))
    for i, target in enumerate(calibration.targets or []):
        if not (path.parent / target.scenario).is_file():
            found.append((("targets", str(i), "scenario"),
                          f"no such scenario file {target.scenario!r} (relative to the calibration file)"))
        for key in target.overrides:
            problem = check_path(key)
            if problem:
                found.append((("targets", str(i), "overrides", key), problem))
    if found:
        raise CalibrationError(sc.error_lines(found, where, source))
    return calibration, where


def read_trace(path: Path, fit: list[str]) -> dict[str, np.ndarray]:
    """The columns of a measured trace that a fit needs, checked: ``time``, ``u``, ``u_load``, ``fit``,
    and whichever start values (``y``, pressures) it has. Raises :class:`CalibrationError`."""
    source = str(path)
    try:
        # utf-8-sig: a byte-order mark (a CSV saved by Excel) is not part of the first column's name
        with path.open(encoding="utf-8-sig") as f:
            header = [name.strip() for name in f.readline(MAX_HEADER_CHARS).split(",")]
            with warnings.catch_warnings():  # no row at all: said below in one line, not as a warning
                warnings.filterwarnings("ignore", "loadtxt: input contained no data", UserWarning)
                table = np.loadtxt(f, delimiter=",", ndmin=2)
    except OSError as exc:
        raise CalibrationError(f"{source}: cannot read the trace: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise CalibrationError(f"{source}: not a UTF-8 text file (byte {exc.start})") from None
    except ValueError as exc:
        # numpy's message quotes the line: the file's contents stay out of the message (it may be
        # any file the YAML names), only where it failed
        where = re.search(r"at row (\d+)", str(exc))
        row = f":{int(where.group(1)) + 2}" if where else ""
        raise CalibrationError(f"{source}{row}: not a CSV table of numbers under a header of column names") from None
    if not all(COLUMN_NAME.fullmatch(name) for name in header):
        raise CalibrationError(f"{source}:1: the first line is not a CSV header of column names "
                               f"(time, u, u_load, {', '.join(FIT_COLUMNS)})")
    twice = [name for i, name in enumerate(header) if name in header[:i]]
    if twice:  # a column name (checked above), not the file's text: named
        raise CalibrationError(f"{source}:1: column {twice[0]} is named twice in the header")
    needed = [*INPUT_COLUMNS, *fit]
    missing = [name for name in needed if name not in header]
    if missing:
        raise CalibrationError(f"{source}:1: missing column(s) {', '.join(missing)} (the header has: "
                               f"{', '.join(header)})")
    if table.size == 0:
        raise CalibrationError(f"{source}:2: no rows of values under the header")
    if table.shape[1] != len(header):
        raise CalibrationError(f"{source}:2: {table.shape[1]} values a row for {len(header)} columns")
    used = [name for name in header if name in (*INPUT_COLUMNS, *FIT_COLUMNS)]
    columns = {name: table[:, header.index(name)] for name in used}
    for name, values in columns.items():
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            raise CalibrationError(f"{source}:{bad[0] + 2}: column {name}: {values[bad[0]]} is not a finite number")
    n = table.shape[0]
    if n < MIN_SAMPLES:
        raise CalibrationError(f"{source}: {n} samples: too short to fit; record at least {MIN_SAMPLES}")
    time = columns["time"]
    steps = np.diff(time)
    if np.any(steps <= 0):
        row = int(np.flatnonzero(steps <= 0)[0]) + 1
        raise CalibrationError(f"{source}:{row + 2}: column time: not increasing "
                               f"({time[row - 1]!r} then {time[row]!r})")
    h = (time[-1] - time[0]) / (n - 1)
    off = np.abs(steps - h) > STEP_TOLERANCE * h
    if np.any(off):
        row = int(np.flatnonzero(off)[0]) + 1
        raise CalibrationError(f"{source}:{row + 2}: column time: not uniform (step {steps[row - 1]:.9g} s at "
                               f"t = {time[row]:.9g} s, the mean step is {h:.9g} s)")
    for name in fit:
        if not np.ptp(columns[name]) > 0:
            raise CalibrationError(f"{source}: column {name} is constant: there is nothing to fit in it")
    return columns


def sample_problem(columns: dict[str, np.ndarray], bench: Mapping[str, Any]) -> str | None:
    """Where a measured trace leaves what the bench can be (every sample, not the first only), as
    ``row: column: why``, or ``None``: the position inside the end stops (``|y| <= y_stop``, 5 %
    for the sensor's noise), the commands inside ``+-u_max``, the pressures absolute, in Pa,
    between half the atmosphere and the supply (5 % of it for noise). Units are the usual mistake
    (millimetres, bar): the message says which were meant."""
    values = {**ph.bench_defaults(), **bench}
    y_stop, u_max = float(values["y_stop"]), float(values["u_max"])
    limits = {"y": (-1.05 * y_stop, 1.05 * y_stop, f"m, inside the end stops |y| <= y_stop = {y_stop:g} m"),
              "u": (-u_max, u_max, f"V, inside +-u_max = {u_max:g} V"),
              "u_load": (-u_max, u_max, f"V, inside +-u_max = {u_max:g} V")}
    for name in ("p_P", "p_N", "p_P_load", "p_N_load"):
        limits[name] = (0.5 * ph.P_ATM, 1.05 * ph.P_S, f"Pa absolute, between {0.5 * ph.P_ATM:g} and the supply "
                                                       f"{ph.P_S:g} Pa")
    for name, (lo, hi, meant) in limits.items():
        if name not in columns:
            continue
        bad = np.flatnonzero((columns[name] < lo) | (columns[name] > hi))
        if bad.size:
            return (f"{bad[0] + 2}: column {name}: {columns[name][bad[0]]:.6g} is outside what the bench can give "
                    f"({bad.size} of {columns[name].size} samples); values in {meant}")
    return None


def checked_trace(cal: Calibration, path: Path) -> dict[str, np.ndarray]:
    """The measured trace of ``cal`` (file ``path``), with every check a calibration makes before it
    runs (``cosim validate`` calls this too, so what it calls valid, calibrate takes): the file
    (:func:`read_trace`), ``start_samples`` against its length, every sample against the bench."""
    columns = read_trace(path, list(cal.fit))
    if cal.start_samples >= columns["time"].size:
        raise CalibrationError(f"{path}: start_samples ({cal.start_samples}) leaves no sample to fit "
                               f"(the trace has {columns['time'].size})")
    problem = sample_problem(columns, cal.bench)
    if problem is not None:
        raise CalibrationError(f"{path}:{problem}")
    return columns


def json_schema() -> str:
    """The JSON schema of a calibration file, as printed by ``cosim schema calibration``."""
    return json.dumps(Calibration.model_json_schema(), indent=2)
