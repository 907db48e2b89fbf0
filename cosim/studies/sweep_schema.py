"""Sweep files: many runs of one or more base scenarios, a grid or a Monte Carlo (docs/model.md §7).

A sweep file is strict YAML, refused like a scenario with one line ``file:line: key.path: reason``
per problem. Its keys::

    name: robustness                   # the default output folder is results/sweeps/<name>/
    description: ...
    base: [../paper/switching.yaml, ../paper/twisting.yaml]   # relative to this file, else to the shipped scenarios/
    overrides:                         # scenario keys applied to every run (dotted or nested)
      duration: 10.0
    grid:                              # either a cartesian product of values ...
      controller.eps_s: [0.005, 0.01]
    monte_carlo:                       # ... or random draws, reproducible from the seed
      count: 16
      seed: 7
      parameters:
        bench.F_c: {uniform: [5.0, 150.0]}  # LuGre (the paper bench) needs F_c >= 5 N
        bench.T: {normal: {mean: 298.0, std: 5.0}}
        bench.tau_valve: {choice: [0.0, 1.5e-3]}
        sensing.L: {loguniform: [1.0e+3, 1.0e+5]}
        bench.F_s: {uniform: [1.0, 2.0]}
    relative:                          # swept values that are factors (cosim.studies.relative)
      bench.F_s: bench.F_c             # F_s = factor * F_c: LuGre's [F_c, 2 F_c] (docs/model.md §9)

Dotted keys name scenario keys (``controller.eps_s``, ``bench.F_c``, ``load.pid.Kp``); an unknown
one is refused. Monte Carlo draws the bench, its sensing, the load and the noise ``seed`` only: the
controllers are compared on the same benches, never tuned. ``relative`` maps a swept bench
parameter to an expression over bench values, as a calibration's does: its grid values or its
distribution are then the factor's, and each run's bench gets the factor times the expression
(over the run's own values, the base's bench with the overrides, the bench's defaults). A sweep
is at most 10 000 runs (:data:`MAX_RUNS`); the file limits of scenario files (1 MB, aliases) hold for sweeps too.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, model_validator

from .. import scenario as sc
from . import relative as relative_values

#: Runs one sweep file may ask for: 10 000 runs of 60 s are days of work for a few cores, and
#: expanding and checking them all before the first starts still takes only seconds.
MAX_RUNS = 10_000


class SweepError(sc.ScenarioError):
    """A sweep that cannot run; ``str()`` has one line per problem: ``file:line: key.path: reason``."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Normal(_Strict):
    """Parameters of a normal distribution."""

    mean: float
    std: Annotated[float, Field(ge=0)]


DISTRIBUTIONS = ("uniform", "normal", "choice", "loguniform")


class Distribution(_Strict):
    """Exactly one of ``uniform: [lo, hi]``, ``normal: {mean, std}``, ``choice: [...]``,
    ``loguniform: [lo, hi]`` (``0 < lo``)."""

    uniform: tuple[float, float] | None = None
    normal: Normal | None = None
    choice: Annotated[list[Any], Field(min_length=1)] | None = None
    loguniform: tuple[Annotated[float, Field(gt=0)], Annotated[float, Field(gt=0)]] | None = None

    @model_validator(mode="after")
    def _exactly_one(self) -> Distribution:
        given = [kind for kind in DISTRIBUTIONS if getattr(self, kind) is not None]
        if len(given) != 1:
            kinds = ", ".join(DISTRIBUTIONS)
            raise sc.Invalid(((), f"must name exactly one distribution of {kinds} (got {len(given)})"))
        bounds = self.uniform or self.loguniform
        if bounds is not None and not (math.isfinite(bounds[0]) and math.isfinite(bounds[1])
                                       and bounds[0] <= bounds[1]):
            raise sc.Invalid(((given[0],), f"must be finite [lo, hi] with lo <= hi (got {list(bounds)})"))
        return self

    @property
    def kind(self) -> str:
        return next(kind for kind in DISTRIBUTIONS if getattr(self, kind) is not None)


class MonteCarlo(_Strict):
    """``count`` draws of ``parameters`` from numpy's Generator seeded by ``seed``."""

    count: Annotated[int, Field(ge=1, le=MAX_RUNS)]
    seed: Annotated[int, Field(ge=0)] = 0
    parameters: Annotated[dict[str, Distribution], Field(min_length=1)]


class Sweep(_Strict):
    """One sweep file; see the module docstring for the format."""

    name: str = Field(..., min_length=1, pattern=sc.NAME_PATTERN)
    description: str = ""
    base: str | Annotated[list[str], Field(min_length=1)] = Field(
        ..., description="base scenario file(s), relative to the sweep file or to the shipped scenarios/ folder"
    )
    overrides: dict[str, Any] = Field(default_factory=dict, description="scenario keys set in every run")
    grid: Annotated[dict[str, Annotated[list[Any], Field(min_length=1)]], Field(min_length=1)] | None = None
    monte_carlo: MonteCarlo | None = None
    relative: dict[str, str] = Field(default_factory=dict, description=relative_values.DESCRIPTION)

    @model_validator(mode="after")
    def _grid_or_monte_carlo(self) -> Sweep:
        if self.grid is not None and self.monte_carlo is not None:
            raise sc.Invalid((("monte_carlo",), "must be left out when grid is given: a sweep is a grid "
                                                "or a Monte Carlo, not both"))
        if self.run_count > MAX_RUNS:
            key = ("grid",) if self.grid is not None else ("monte_carlo", "count")
            raise sc.Invalid((key, f"must give at most {MAX_RUNS} runs (got {self.run_count:.4g} over "
                                   f"{len(self.bases)} base(s))"))
        return self

    @property
    def bases(self) -> list[str]:
        return [self.base] if isinstance(self.base, str) else list(self.base)

    @property
    def run_count(self) -> int:
        """Runs the sweep asks for: the points of the grid or the draws, times the bases."""
        if self.grid is not None:
            per_base = math.prod(len(values) for values in self.grid.values())
        else:
            per_base = self.monte_carlo.count if self.monte_carlo is not None else 1
        return per_base * len(self.bases)

    @property
    def swept(self) -> list[str]:
        """The dotted keys that vary from run to run, in file order."""
        if self.grid is not None:
            return list(self.grid)
        if self.monte_carlo is not None:
            return list(self.monte_carlo.parameters)
        return []


# ------------------------------------------------------------------------------------------
# Dotted scenario key paths
# ------------------------------------------------------------------------------------------

_SET_BY_BASE = ("name", "description", "extends")
MONTE_CARLO_SECTIONS = ("bench", "sensing", "load", "seed")


def check_path(dotted: str) -> str | None:
    """Why ``dotted`` is not a scenario key a sweep may set, or ``None`` when it is one."""
    parts = dotted.split(".")
    if any(not p for p in parts):
        return "empty part in the dotted key"
    if parts[0] in _SET_BY_BASE:
        return f"{parts[0]} is set by the base scenario"
    model: type[BaseModel] = sc.Scenario
    for i, part in enumerate(parts):
        here = ".".join(parts[: i + 1])
        if part not in model.model_fields:
            close = sc.close_match(part, model.model_fields)
            hint = (f"did you mean {'.'.join((*parts[:i], close))!r}?" if close
                    else f"known: {', '.join(model.model_fields)}")
            return f"unknown scenario key {here!r}; {hint}"
        rest = parts[i + 1:]
        if here in ("bench", "load.pid"):
            names, what = ((sc.BENCH_PARAMETER_NAMES, "bench parameter") if here == "bench"
                           else (sc.PID_PARAMETER_NAMES, "PID parameter"))
            if len(rest) == 1 and rest[0] in names:
                return None
            close = sc.close_match(rest[0], names) if len(rest) == 1 else None
            hint = f"did you mean {f'{here}.{close}'!r}?" if close else f"known: {', '.join(names)}"
            return f"must name one {what}, {here}.<name>; {hint}"
        if here == "controller.params":
            return None if rest else "must name a keyword of the controller class, controller.params.<name>"
        annotation = model.model_fields[part].annotation
        if isinstance(annotation, type) and issubclass(annotation, BaseModel):
            if not rest:
                return f"{here} is a section: must name one of its keys ({', '.join(annotation.model_fields)})"
            model = annotation
            continue
        return f"{here} has no sub-keys" if rest else None
    return None


def nest(dotted: dict[str, Any]) -> dict[str, Any]:
    """``{"a.b": 1, "a": {"c": 2}}`` -> ``{"a": {"b": 1, "c": 2}}`` (nested mappings merged)."""
    out: dict[str, Any] = {}
    for key, value in dotted.items():
        *head, last = key.split(".")
        node = out
        for part in head:
            node = node.setdefault(part, {})
        if isinstance(value, dict) and isinstance(node.get(last), dict):
            node[last] = sc.merge(node[last], nest(value))
        else:
            node[last] = nest(value) if isinstance(value, dict) else value
    return out


# ------------------------------------------------------------------------------------------
# Loading
# ------------------------------------------------------------------------------------------


def _check_keys(sweep: Sweep, where: sc.Where, source: str) -> None:
    """Every swept and overridden key names a scenario key a sweep may set; every base exists."""
    found: list[tuple[tuple[str, ...], str]] = []
    for key in sweep.swept:
        section = "grid" if sweep.grid is not None else "monte_carlo"
        path = (section, key) if section == "grid" else (section, "parameters", key)
        problem = check_path(key)
        if problem:
            found.append((path, problem))
        elif section == "monte_carlo" and key.split(".")[0] not in MONTE_CARLO_SECTIONS:
            found.append((path, "Monte Carlo draws the bench, sensing, load and seed only; "
                                "vary the controller with a grid"))
    for key in sweep.overrides:
        if key.split(".")[0] in _SET_BY_BASE:
            found.append((("overrides", key), f"{key.split('.')[0]} is set by the base scenario"))
    for key, expression in sweep.relative.items():
        problem = relative_values.problem(key, expression, sweep.swept, sweep.relative, "the swept keys")
        if problem:
            found.append((("relative", key), problem))
    for i, base in enumerate(sweep.bases):
        if sc.find_base(Path(source), base) is None:
            path = ("base",) if isinstance(sweep.base, str) else ("base", str(i))
            found.append((path, f"no such scenario file {base!r} (relative to the sweep file or to the "
                                "shipped scenarios/ folder)"))
    if found:
        raise SweepError(sc.error_lines(found, where, source))


def load_sweep(path: str | Path) -> tuple[Sweep, sc.Where]:
    """Read and validate a sweep file; return it with the line of every key path."""
    path = sc.found_or_as_given(Path(path))  # a path, or a shipped file's name (cosim.scenario.find)
    source = str(path)
    sweep, where = sc.load_model(path, "sweep", Sweep, SweepError)
    _check_keys(sweep, where, source)
    return sweep, where


def json_schema() -> str:
    """The JSON schema of a sweep file, as printed by ``cosim schema sweep``."""
    return json.dumps(Sweep.model_json_schema(), indent=2)


def shipped() -> list[Path]:
    """The sweep files shipped under ``scenarios/sweeps/``."""
    return sorted((sc.SCENARIO_ROOT / "sweeps").glob("*.yaml"))
