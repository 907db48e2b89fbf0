"""A run folder's ``index.html``: its status, its metrics beside the paper's Table I and its figures,
one page a browser opens from the disk (no server, no script, no file outside the folder)."""

from __future__ import annotations

import json
from html import escape
from pathlib import Path
from typing import Any

from ..execution.files import atomic_write
from .table import METRICS, PAPER_TABLE, alpha_text

NAME = "index.html"
#: The figures in the order the page shows them, with what each is (the paper's figure numbers).
CAPTIONS = {
    "fig7_overview": "Position, error, command and exponent (the paper's Fig. 7)",
    "fig3_position": "Position tracking (Fig. 3)",
    "fig4_error": "Tracking error (Fig. 4)",
    "fig5_command": "Control input (Fig. 5)",
    "fig6_alpha_zoom": "Exponent alpha, every sample (Fig. 6)",
    "fig2_F_ext": "External force on the rod (Fig. 2)",
    "chambers": "Chamber pressures (absolute)",
}


def paper_row(metrics: dict[str, Any], law: str | None) -> list[tuple[str, Any, Any]]:
    """Table I's row of a run: ``(label, this run's value, the paper's value or None)`` per metric;
    the paper's values only for one of its four laws."""
    paper = PAPER_TABLE.get(law or "", {})
    return [(label, metrics.get(key), paper.get(key)) for key, label in METRICS]


def _number(value: Any) -> str:
    return "-" if not isinstance(value, int | float) else f"{value:.4g}"


def _shown(label: str, value: Any, law: str | None) -> str:
    """This run's value in the table: Mean(alpha) of a law that fixes alpha says so (``0 (fixed)``)."""
    return alpha_text(law, value, _number(value)) if label == dict(METRICS)["mean_alpha"] else _number(value)


def page(metrics: dict[str, Any], law: str | None, files: list[str]) -> str:
    """The HTML of a run's page: ``files`` are the names of the figures in the folder."""
    name = escape(str(metrics.get("scenario", "run")))
    status = escape(str(metrics.get("status")))
    rows = "".join(f"<tr><td>{escape(label)}</td><td>{_shown(label, value, law)}</td><td>{_number(paper)}</td></tr>"
                   for label, value, paper in paper_row(metrics, law))
    shown = sorted((f for f in files if Path(f).stem in CAPTIONS), key=lambda f: list(CAPTIONS).index(Path(f).stem))
    figures = "".join(f'<figure><img src="{escape(f)}" alt="{escape(CAPTIONS[Path(f).stem])}">'
                      f"<figcaption>{escape(CAPTIONS[Path(f).stem])}</figcaption></figure>" for f in shown)
    error = f"<p class=error>{escape(str(metrics['error']))}</p>" if metrics.get("error") else ""
    others = "".join(f'<li><a href="{escape(f)}">{escape(f)}</a></li>' for f in files
                     if f not in shown and f != "metrics.json")  # linked once, below
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{name}</title>
<style>body{{font-family:sans-serif;max-width:62em;margin:1em auto;padding:0 1em}}
table{{border-collapse:collapse}}td,th{{border:1px solid #bbb;padding:.2em .6em;text-align:right}}
td:first-child{{text-align:left}}img{{max-width:100%}}figure{{margin:1.5em 0}}.error{{color:#a00}}</style>
</head><body>
<h1>{name}: {status}</h1>{error}
<p>{metrics.get("steps")} of {metrics.get("steps_planned")} steps, {_number(metrics.get("simulated_s"))} s simulated
in {_number(metrics.get("wall_s"))} s.</p>
<table><tr><th>metric</th><th>this run</th><th>paper's Table I</th></tr>{rows}</table>
{figures}
<ul>{others}<li><a href="metrics.json">metrics.json</a></li></ul>
<pre>{escape(json.dumps({k: v for k, v in metrics.items() if not isinstance(v, dict | list)}, indent=1))}</pre>
</body></html>
"""


def write(out: Path, metrics: dict[str, Any], law: str | None) -> Path:
    """Write ``out/index.html`` for the run whose ``metrics.json`` says ``metrics`` (atomically)."""
    files = [f for f in metrics.get("files", []) if f != NAME]
    path = out / NAME
    atomic_write(path, page(metrics, law, files))
    return path
