"""The FMU's ``documentation/index.html``: equations, limits, variable table, polynomial fit (docs/model.md §3).

The page is generated from the same :class:`~fmu_plant.model.ModelDefinition` as the FMU: the
equations are the model module's docstring and :attr:`~fmu_plant.model.ModelDefinition.extra_docs`
(reStructuredText, rendered to HTML by docutils), the limits and the variable table are the
model's, and the polynomial coefficients come from :func:`fmu_plant.physics.polynomial_fit` (the
numbers the controller's nominal model uses too). The page needs no other file.
"""

from __future__ import annotations

import inspect
import math
from html import escape

from docutils.core import publish_parts
from docutils.writers import html5_polyglot

from . import physics
from .model import ModelDefinition

_STYLE = (
    "body{font-family:sans-serif;max-width:60em;margin:2em auto}"
    "table{border-collapse:collapse}td,th{border:1px solid #999;padding:2px 6px;text-align:left}"
    "pre{background:#f4f4f4;padding:1em}"
)
#: The Python cross-reference roles of the docstrings, rendered as code (docutils knows no Sphinx).
_ROLES = "".join(f".. role:: {r}(literal)\n" for r in ("func", "class", "mod", "meth", "attr", "data")) + "\n"


def rst_to_html(text: str) -> str:
    """The HTML body of the reStructuredText ``text``; a markup error raises (no raw reST shipped)."""
    settings = {"halt_level": 2, "report_level": 2, "output_encoding": "unicode", "doctitle_xform": False}
    return publish_parts(_ROLES + inspect.cleandoc(text), writer=html5_polyglot.Writer(),
                         settings_overrides=settings)["body"]


def _row(cells: list[str], tag: str = "td") -> str:
    return "<tr>" + "".join(f"<{tag}>{escape(c)}</{tag}>" for c in cells) + "</tr>"


def _range(minimum: float, maximum: float, open_minimum: bool) -> str:
    low = "" if minimum == -math.inf else f"{minimum:g} {'<' if open_minimum else '<='} "
    high = "" if maximum == math.inf else f" <= {maximum:g}"
    return f"{low}x{high}" if low or high else ""


def variables_table(model: ModelDefinition) -> str:
    """HTML table of the variables: name, causality, variability, type, start, unit, range, description."""
    rows = [_row(["name", "causality", "variability", "type", "start", "unit", "allowed", "description"], "th")]
    for v in model.variables:
        start = "" if v.start is None else repr(v.start)
        desc = v.description
        allowed = _range(v.minimum, v.maximum, v.open_minimum)
        if v.enum:
            desc += " (" + ", ".join(f"{k} = {n}" for k, n in sorted(v.enum.items())) + ")"
            allowed = f"{min(v.enum)} .. {max(v.enum)}"
        rows.append(_row([v.name, v.causality, v.variability, v.type, start, v.unit, allowed, desc]))
    return "<table>\n" + "\n".join(rows) + "\n</table>"


def _bound(x: object) -> str:
    return f"{x:g}" if isinstance(x, float | int) else str(x)


def limits_section(model: ModelDefinition) -> list[str]:
    """What "model validity" and "operating domain" mean for this FMU, with its limits."""
    if not model.limits_list:
        return []

    def table(kind: str) -> str:
        rows = [_row(["variable", "allowed", "unit"], "th")]
        for lim in model.limits_list:
            if lim.kind == kind:
                rel = "<" if lim.strict else "<="
                allowed = f"{_bound(lim.lower)} {rel} {lim.name} {rel} {_bound(lim.upper)}"
                rows.append(_row([lim.name, allowed, lim.unit]))
        return "<table>\n" + "\n".join(rows) + "\n</table>"

    return [
        "<h2>Model validity and operating domain</h2>",
        "<p>After the initialisation and after every step the FMU checks its state against two sets of "
        "limits (docs/model.md §2.2).</p>",
        "<p><b>Model validity</b>: where the equations mean something (a finite state, positive pressures, "
        "positive chamber volumes, a bounded speed). Leaving it ends the simulation: <code>fmi2DoStep</code> "
        "(or <code>fmi2ExitInitializationMode</code>) returns <code>fmi2Error</code> and logs, with status "
        "fmi2Error and category logStatusError, <code>model validity left: &lt;variable&gt; = &lt;value&gt; "
        "&lt;unit&gt; &lt;relation&gt; &lt;bound&gt; at t = &lt;time&gt; s</code>.</p>",
        table("validity"),
        "<p><b>Operating domain</b>: the range the paper's bench works in. Outside it the model is still valid "
        "(end-stop contact and a compressed closed chamber are modelled physics), so the FMU goes on and "
        "returns <code>fmi2Warning</code> for the step, logging once per variable and side per instance "
        "(again after <code>fmi2Reset</code>), with status fmi2Warning and category logStatusWarning, "
        "<code>operating domain left: &lt;variable&gt; = &lt;value&gt; &lt;unit&gt; &lt;relation&gt; "
        "&lt;bound&gt; at t = &lt;time&gt; s</code>.</p>",
        table("domain"),
        "<p>Parameters and inputs outside their allowed values (the column <i>allowed</i> below, the "
        "<code>min</code>/<code>max</code> of modelDescription.xml) are refused when set, with "
        "<code>fmi2Error</code> and a message naming the variable, the value and the bound.</p>",
    ]


def polynomial_table() -> str:
    """HTML table of the 5th-order fits ``Qin5``, ``Qout5`` (powers of p in bar) and their error."""
    fit = physics.polynomial_fit()
    rows = [_row(["power of p (bar)", "Qin5 coefficient", "Qout5 coefficient"], "th")]
    for i, (a, b) in enumerate(zip(fit.q_in, fit.q_out, strict=True)):
        rows.append(_row([str(i), f"{a:.17g}", f"{b:.17g}"]))
    return (
        "<table>\n" + "\n".join(rows) + "\n</table>\n"
        f"<p>Flows per unit sonic conductance at T0 = {physics.T0} K, kg/s per m^3/(s Pa); least squares on "
        f"{physics.POLY_GRID_POINTS} uniform points of "
        f"[{physics.POLY_RANGE_BAR[0]}, {physics.POLY_RANGE_BAR[1]}] bar. "
        f"Largest fit error relative to the largest flow: {fit.max_error_rel:.4g} "
        f"(Qin: {fit.max_error_in_rel:.4g}, Qout: {fit.max_error_out_rel:.4g}).</p>"
    )


def documentation_html(model: ModelDefinition) -> str:
    """The whole documentation page of ``model``'s FMU."""
    parts = [
        "<!DOCTYPE html>",
        f"<html><head><meta charset=\"utf-8\"><title>{escape(model.name)}</title>"
        f"<style>{_STYLE}</style></head><body>",
        f"<h1>{escape(model.name)}</h1>",
        f"<p>{escape(model.description)}. {escape(model.summary())}</p>" if hasattr(model, "summary") else
        f"<p>{escape(model.description)}. FMI 2.0 Co-Simulation"
        + (" and Model Exchange" if model.model_exchange else "")
        + ", built by fmu_plant from a CasADi model, with directional derivatives from CasADi's forward "
        "automatic differentiation. Co-Simulation integrates internally with classical RK4, the communication "
        "step split into ceil(h/h_lim) equal substeps, inputs held over the step"
        + ("; Model Exchange gives the importer's integrator the state derivatives (no event indicators)"
           if model.model_exchange else "") + ".</p>",
        "<h2>Equations</h2>",
        rst_to_html(model.equations_rst),
    ]
    for title, text in model.extra_docs.items():
        parts += [f"<h3>{escape(title)}</h3>", rst_to_html(text)]
    parts += [
        "<h2>States</h2>",
        f"<p>{escape(', '.join(model.states) or 'none (a discrete state only)')}</p>",
        *limits_section(model),
        "<h2>Variables</h2>",
        variables_table(model),
    ]
    if "flow_model" in model.parameters:
        parts += ["<h2>Polynomial flow model (paper model 1)</h2>", polynomial_table()]
    parts.append("</body></html>\n")
    return "\n".join(parts)
