"""``relative:`` of sweep and calibration files: a bench value given as a factor of an expression.

A range that depends on another value, such as LuGre's ``F_s`` in ``[F_c, 2 F_c]`` or ``sigma1`` up
to the critical damping ``2 sqrt(sigma0 M)`` (docs/model.md §9), cannot be a fixed range: drawn or
searched alone, ``F_s`` would leave ``[F_c, 2 F_c]`` whenever ``F_c`` moves. ``relative:`` maps the
parameter to an arithmetic expression over bench values (``bench.F_s: bench.F_c``); the values the
file gives it (a calibration's bounds, a sweep's grid values or distribution) are then the factor's,
and the bench gets the factor times the expression, evaluated at each point over the point's own
values, the scenario's bench and the bench's defaults (docs/model.md §2.2)::

    F_s = factor * F_c                              (factor in [1, 2]: every point is a bench §9 allows)
    sigma1 = factor * 2 * (sigma0 * M) ** 0.5       (factor in [0, 1]: up to the critical damping)

One implementation for ``cosim sweep`` and ``cosim calibrate``: :func:`problem` checks an entry,
:func:`applied` turns a point's factors into the bench's values.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

from fmu_plant import physics as ph

from ..reports import table

#: How a file's schema describes the key (sweep and calibration files alike).
DESCRIPTION = ("parameters whose values are factors of an expression over bench values "
               "(bench.F_s: bench.F_c gives F_s / F_c); the bench gets the factor times the expression")


def problem(key: str, expression: str, varied: Iterable[str], relative: Mapping[str, str],
            what: str = "the parameters") -> str | None:
    """Why ``relative: {key: expression}`` cannot be applied, or ``None``: the key must be one of the
    ``varied`` keys (a calibration's parameters, a sweep's swept keys) and a bench value, and the
    expression arithmetic over bench values (the bench's own, varied or known) that are not
    relative themselves."""
    syntax = table.check_expression(expression)
    if syntax:
        return syntax
    if key not in set(varied):
        return f"{key} is not one of {what}"
    if not key.startswith("bench."):
        return "relative values apply to bench values only (bench.<name>)"
    defaults = ph.bench_defaults()
    for path in table.names_in(expression):
        name = ".".join(path)
        if len(path) != 2 or path[0] != "bench" or path[1] not in defaults:
            return f"{name}: the expression is over bench values (bench.<name>, docs/model.md §2.2)"
        if name == key or name in relative:
            return f"{name}: a relative parameter's expression cannot use a relative parameter"
    return None


def applied(point: dict[str, Any], relative: Mapping[str, str], bench: Mapping[str, Any]) -> dict[str, Any]:
    """The point as the model takes it: a ``relative`` parameter's factor times the value of its
    expression over the bench (the bench's defaults, then ``bench``, then the point's own values).
    A value that is not a number (a mistake the scenario's check names) leaves the factor as it is."""
    if not relative:
        return point
    values = {**ph.bench_defaults(), **bench,
              **{k.partition(".")[2]: v for k, v in point.items() if k.startswith("bench.") and k not in relative}}
    out = dict(point)
    for key, expression in relative.items():
        if key not in point:
            continue
        try:
            out[key] = point[key] * table.value_of(expression, {"bench": values})
        except (TypeError, ValueError):
            pass
    return out
