"""The paper's Table I from simulation, beside the paper's numbers, and docs/model.md §8's acceptance bands.

When the runs carry metrics by phase (the paper's reference, docs/model.md §9), the table gets the
four metrics in motion (0..20 s and 40..60 s) under Table I's rows, and the two bands of §9 in
motion; the paper gives no such split, so its columns are empty there.
"""

from __future__ import annotations

import ast
import csv
import io
import math
import operator
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

#: The paper's Table I and section V-B (docs/model.md §6): energy, Mean(|e_y|) (m), Std(u) (V), Mean(alpha).
PAPER_TABLE: dict[str, dict[str, float | None]] = {
    "switching": {"energy": 164.02, "mean_abs_error": 4.39e-4, "std_u": 1.65, "mean_alpha": 0.67},
    "twisting": {"energy": 411.68, "mean_abs_error": 2.46e-4, "std_u": 2.62, "mean_alpha": None},
    "linear": {"energy": 28.06, "mean_abs_error": 1.52e-2, "std_u": 0.68, "mean_alpha": None},
    "continuous": {"energy": 137.16, "mean_abs_error": 4.83e-4, "std_u": 1.51, "mean_alpha": 0.38},
}
LAWS = ("switching", "twisting", "linear", "continuous")
#: The laws whose exponent is fixed (docs/model.md §4): alpha = 0 is the twisting algorithm, alpha = 1
#: the linear one. Their Mean(alpha) is that value by construction, not a result: Table I has none
#: ("-"), and the simulation's is shown with the word (:func:`alpha_text`).
FIXED_ALPHA = {"twisting": 0.0, "linear": 1.0}
METRICS = (("energy", "Energy"), ("mean_abs_error", "Mean(|e_y|) (m)"), ("std_u", "Std(u) (V)"),
           ("mean_alpha", "Mean(alpha)"))
#: The phase whose rows the table shows, with its label (docs/model.md §9).
MOTION = ("motion", "in motion")


@dataclass(frozen=True)
class Band:
    """One acceptance band of docs/model.md §8 (or §9), with the value found and whether it holds."""

    name: str
    value: float | None
    holds: bool
    wanted: str


@dataclass(frozen=True)
class Rule:
    """A band as data: each of ``terms`` (an expression over ``<law>.<metric path>``, see
    :func:`value_of`) must lie in ``[lo, hi]``; several terms are an ordering, each ratio above 1."""

    name: str
    terms: tuple[str, ...]
    lo: float
    hi: float
    wanted: str

    def misses(self, m: Mapping[str, Any]) -> list[float]:
        """How far each term is outside ``[lo, hi]`` (0 inside), for a search towards the band."""
        values = [value_of(term, m) for term in self.terms]
        return [max(self.lo - v, 0.0, v - self.hi) if math.isfinite(v) else math.inf for v in values]

    @property
    def unit(self) -> float:
        """The miss that counts as 1: the band's width, or its finite bound for a one-sided band."""
        width = self.hi - self.lo
        return width if math.isfinite(width) and width > 0 else abs(self.lo if math.isfinite(self.lo) else self.hi)

    def band(self, m: Mapping[str, Any]) -> Band:
        values = [value_of(term, m) for term in self.terms]
        if len(values) > 1:  # an ordering: strict, as "a < b < c" says
            return Band(self.name, None, all(v > self.lo for v in values), self.wanted)
        return Band(self.name, values[0], self.lo <= values[0] <= self.hi, self.wanted)


_e, _E, _s = "mean_abs_error", "energy", "std_u"
INF = math.inf
#: docs/model.md §8's bands on the four laws' metrics (Table I's values, laws by name).
BANDS: tuple[Rule, ...] = (
    Rule("Mean|e| twisting < switching < linear",
         (f"switching.{_e} / twisting.{_e}", f"linear.{_e} / switching.{_e}"), 1.0, INF, "ordered"),
    Rule("Mean|e| linear / switching", (f"linear.{_e} / switching.{_e}",), 10.0, INF, ">= 10"),
    Rule("Mean|e| switching / twisting", (f"switching.{_e} / twisting.{_e}",), -INF, 3.0, "<= 3"),
    Rule("Energy linear < switching < twisting",
         (f"switching.{_E} / linear.{_E}", f"twisting.{_E} / switching.{_E}"), 1.0, INF, "ordered"),
    Rule("Std(u) linear < switching < twisting",
         (f"switching.{_s} / linear.{_s}", f"twisting.{_s} / switching.{_s}"), 1.0, INF, "ordered"),
    Rule("energy saving of switching vs twisting", (f"1 - switching.{_E} / twisting.{_E}",), 0.40, 0.80, "40..80 %"),
    Rule("Std(u) saving of switching vs twisting", (f"1 - switching.{_s} / twisting.{_s}",), 0.20, 0.60, "20..60 %"),
    Rule("Mean(alpha) switching", ("switching.mean_alpha",), 0.5, 0.85, "0.5..0.85"),
    Rule("Mean(alpha) continuous", ("continuous.mean_alpha",), 0.2, 0.6, "0.2..0.6"),
    Rule("Energy continuous <= switching", (f"continuous.{_E} / switching.{_E}",), -INF, 1.0, "ratio <= 1"),
    Rule("Mean|e| continuous <= 2x switching", (f"continuous.{_e} / switching.{_e}",), -INF, 2.0, "ratio <= 2"),
)
#: docs/model.md §9's bands in motion: switching's Mean(alpha) and its energy against twisting's.
MOTION_BANDS: tuple[Rule, ...] = (
    Rule("Mean(alpha) switching in motion", ("switching.by_phase.motion.mean_alpha",), 0.35, INF, ">= 0.35"),
    Rule("Energy switching / twisting in motion",
         (f"switching.by_phase.motion.{_E} / twisting.by_phase.motion.{_E}",), -INF, 0.85, "<= 0.85"),
)

_OPERATORS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul, ast.Div: operator.truediv,
              ast.Pow: operator.pow, ast.USub: operator.neg, ast.UAdd: operator.pos}


def _path(node: ast.expr) -> list[str] | None:
    if isinstance(node, ast.Name):
        return [node.id]
    if isinstance(node, ast.Attribute):
        head = _path(node.value)
        return None if head is None else [*head, node.attr]
    return None


def check_expression(expression: str) -> str | None:
    """Why ``expression`` is not an arithmetic expression over dotted names and numbers, or ``None``."""
    try:
        tree = ast.parse(expression, mode="eval")
    except SyntaxError as exc:
        return f"not an expression: {exc.msg}"
    for node in ast.walk(tree.body):
        if isinstance(node, ast.Attribute | ast.Name | ast.Load) or type(node) in _OPERATORS:
            continue
        if isinstance(node, ast.BinOp | ast.UnaryOp) or (isinstance(node, ast.Constant)
                                                          and isinstance(node.value, int | float)):
            continue
        return f"{ast.unparse(node)!r}: only numbers, dotted names and + - * / ** are allowed"
    return None


def names_in(expression: str) -> list[list[str]]:
    """The dotted names of ``expression`` (``switching.by_phase.motion.energy``), split at the dots."""
    found: list[list[str]] = []

    def visit(node: ast.AST) -> None:
        path = _path(node) if isinstance(node, ast.Attribute | ast.Name) else None
        if path is not None:
            found.append(path)
            return
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(ast.parse(expression, mode="eval").body)
    return found


def value_of(expression: str, m: Mapping[str, Any]) -> float:
    """``expression`` (checked by :func:`check_expression`) over ``m``: a dotted name is a path into
    ``m`` (``switching.by_phase.motion.energy`` is ``m["switching"]["by_phase"]["motion"]["energy"]``);
    a missing or ``None`` metric, or a division by zero, gives NaN."""

    def ev(node: ast.expr) -> float:
        if isinstance(node, ast.Constant):
            return float(node.value)
        if isinstance(node, ast.BinOp):
            left, right = ev(node.left), ev(node.right)
            try:
                return float(_OPERATORS[type(node.op)](left, right))
            except ZeroDivisionError:
                return math.nan
        if isinstance(node, ast.UnaryOp):
            return float(_OPERATORS[type(node.op)](ev(node.operand)))
        value: Any = m
        for part in _path(node) or []:
            value = value.get(part) if isinstance(value, Mapping) else None
        return math.nan if value is None or isinstance(value, bool) else float(value)

    return ev(ast.parse(expression, mode="eval").body)


def acceptance(m: Mapping[str, Mapping[str, Any]]) -> list[Band]:
    """docs/model.md §8's bands (:data:`BANDS`) on the four laws' metrics (keys: the laws' names)."""
    return [rule.band(m) for rule in BANDS]


def motion(m: Mapping[str, Mapping[str, Any]]) -> dict[str, Mapping[str, Any]] | None:
    """Each law's metrics in motion, or ``None`` if a run has no metrics by phase."""
    if not all("by_phase" in m[law] for law in LAWS):
        return None
    return {law: m[law]["by_phase"][MOTION[0]] for law in LAWS}


def motion_acceptance(m: Mapping[str, Mapping[str, Any]]) -> list[Band]:
    """docs/model.md §9's bands in motion (:data:`MOTION_BANDS`); empty if the runs have no metrics by phase."""
    if motion(m) is None:
        return []
    return [rule.band(m) for rule in MOTION_BANDS]


def alpha_text(law: str | None, value: Any, number: str) -> str:
    """``number``, the text of a run's Mean(alpha), with ``(fixed)`` when ``law`` fixes alpha at
    that value (:data:`FIXED_ALPHA`): ``0 (fixed)`` for twisting, ``1 (fixed)`` for linear."""
    fixed = FIXED_ALPHA.get(law or "")
    return f"{number} (fixed)" if fixed is not None and value == fixed else number


def _fmt(value: Any, key: str, law: str | None = None) -> str:
    if value is None:
        return "-"
    if key == "mean_abs_error":
        return f"{value:.3g}"
    if key == "mean_alpha":
        return alpha_text(law, value, f"{value:.4g}")
    return f"{value:.4g}" if key != "energy" else f"{value:.2f}"


def table_rows(m: Mapping[str, Mapping[str, Any]]) -> list[list[str]]:
    rows = [["metric", *[f"{law} (sim)" for law in LAWS], *[f"{law} (paper)" for law in LAWS]]]
    for key, label in METRICS:
        rows.append([label, *[_fmt(m[law].get(key), key, law) for law in LAWS],
                     *[_fmt(PAPER_TABLE[law][key], key) for law in LAWS]])
    moving = motion(m)
    if moving is not None:
        for key, label in METRICS:
            rows.append([f"{label}, {MOTION[1]}", *[_fmt(moving[law].get(key), key, law) for law in LAWS],
                         *["-" for _ in LAWS]])
    return rows


def _cell(text: str) -> str:
    return text.replace("|", "\\|")  # a literal pipe would split the Markdown cell


def _band_value(b: Band) -> str:
    if b.value is None:
        return "-"
    if b.wanted.endswith("%"):
        return f"{100 * b.value:.1f} %"
    return f"{b.value:.4g}"


def _verdict(b: Band, comparable: bool) -> str:
    if not comparable:  # a band is a claim about the paper's 60 s runs; another length has no verdict
        return "n/a (not a 60 s run)"
    return "yes" if b.holds else "**no**"


def markdown(m: Mapping[str, Mapping[str, Any]], title: str = "Table I", note: str = "",
             comparable: bool = True) -> str:
    """Table I as Markdown, then the acceptance bands; ``comparable=False`` (runs that are not the
    paper's 60 s) shows each band's value without a verdict."""
    rows = [[_cell(c) for c in r] for r in table_rows(m)]
    out = [f"## {title}: simulation beside the paper", "", *([note, ""] if note else []),
           "| " + " | ".join(rows[0]) + " |",
           "|" + "---|" * len(rows[0])]
    out += ["| " + " | ".join(r) + " |" for r in rows[1:]]
    out += ["", "### Acceptance bands (docs/model.md §8)", "", "| band | value | wanted | holds |", "|---|---|---|---|"]
    for b in acceptance(m):
        out.append(f"| {_cell(b.name)} | {_band_value(b)} | {b.wanted} | {_verdict(b, comparable)} |")
    in_motion = motion_acceptance(m)
    if in_motion:
        out += ["", "### In motion (docs/model.md §9)", "", "| band | value | wanted | holds |", "|---|---|---|---|"]
        for b in in_motion:
            out.append(f"| {_cell(b.name)} | {_band_value(b)} | {b.wanted} | {_verdict(b, comparable)} |")
    return "\n".join(out) + "\n"


def csv_text(m: Mapping[str, Mapping[str, Any]]) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["law", "source", *[k for k, _ in METRICS]])
    moving = motion(m)
    for law in LAWS:
        writer.writerow([law, "simulation", *[repr(m[law].get(k)) if m[law].get(k) is not None else ""
                                              for k, _ in METRICS]])
        writer.writerow([law, "paper", *[PAPER_TABLE[law][k] if PAPER_TABLE[law][k] is not None else ""
                                         for k, _ in METRICS]])
        if moving is not None:
            writer.writerow([law, f"simulation {MOTION[1]}",
                             *[repr(moving[law].get(k)) if moving[law].get(k) is not None else "" for k, _ in METRICS]])
    return buf.getvalue()


def write(m: Mapping[str, Mapping[str, Any]], out: Path, title: str = "Table I", note: str = "",
          comparable: bool = True) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    files = []
    for name, text in (("table.md", markdown(m, title, note, comparable)), ("table.csv", csv_text(m))):
        tmp = out / f".{name}.part"
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, out / name)
        files.append(out / name)
    return files
