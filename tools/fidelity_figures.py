"""The paper-fidelity search's figures and tables, from its evaluations (docs/reproduction.md, "The search").

    python tools/fidelity_figures.py [OUT] [--figures docs/figures]

OUT is the search's output folder (default ``results/calibrations/paper-fidelity``, what
``cosim calibrate scenarios/calibration/paper-fidelity.yaml`` writes). Reads every evaluation
in ``OUT/evaluations/``, prints the number of evaluations, the best point (the lowest loss; among
ties, the farthest inside the bands) with its Table I and bands, and writes:

* ``fidelity-pareto.png``: each evaluation's switching Mean(alpha) in motion against the summed
  miss of every other band (the loss without the alpha bands), the front of the points no other
  point beats on both; and against the band that conflicts with it most (``--against``);
* ``fidelity-mechanisms.png``: the switching law's Mean(alpha) in motion against each searched
  value, the choices as one column of points per value, coloured by the loss.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

ALPHA = "Mean(alpha) switching in motion"
#: The alpha bands: the front is alpha in motion against every band but these.
ALPHA_BANDS = (ALPHA, "Mean(alpha) switching")


def load(out: Path) -> list[dict]:
    """The evaluations that ran (status ok), each with its point, loss, band values and runs."""
    found = []
    for path in sorted((out / "evaluations").glob("*.json")):
        entry = json.loads(path.read_text(encoding="utf-8"))
        if entry.get("status") == "ok" and entry.get("runs"):
            found.append(entry)
    return found


def misses(entry: dict) -> dict[str, float]:
    """Each band's residual share of the loss (its misses, in its unit, squared and summed)."""
    from cosim.reports import table

    return {rule.name: sum((m / rule.unit) ** 2 for m in rule.misses(entry["runs"]))
            for rule in (*table.BANDS, *table.MOTION_BANDS)}


def margin(entry: dict) -> float:
    """How far inside every band the point is: the least distance to a band's edge, in the band's unit
    (negative outside a band)."""
    from cosim.reports import table

    least = math.inf
    for rule in (*table.BANDS, *table.MOTION_BANDS):
        for term in rule.terms:
            v = table.value_of(term, entry["runs"])
            least = min(least, min(v - rule.lo, rule.hi - v) / rule.unit)
    return least


def front(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Indices of the points no other point beats on both (higher ``x``, lower ``y``), by ``x``."""
    order = np.argsort(-x, kind="stable")
    keep, best = [], math.inf
    for i in order:
        if y[i] < best:
            keep.append(i)
            best = y[i]
    return np.array(keep[::-1], dtype=int)


def main() -> None:
    import matplotlib

    from cosim.reports import table

    matplotlib.use("Agg")  # files only, whatever the display
    import matplotlib.pyplot as plt

    from cosim.reports.plots import _save

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("out", nargs="?", default=str(ROOT / "results" / "calibrations" / "paper-fidelity"))
    p.add_argument("--figures", default=str(ROOT / "docs" / "figures"))
    p.add_argument("--against", default=None, help="the band drawn against alpha in motion (default: the one "
                                                    "whose miss rises most with it along the front)")
    args = p.parse_args()
    out, figures = Path(args.out), Path(args.figures)
    entries = load(out)
    if not entries:
        sys.exit(f"{out}/evaluations: no evaluation that ran")
    losses = np.array([e["loss"] for e in entries])
    # the lowest loss; among points that tie (several inside every band, loss 0), the one farthest inside
    chosen = min(range(len(entries)), key=lambda i: (losses[i], -margin(entries[i])))
    best = entries[chosen]
    report = json.loads((out / "calibration.json").read_text()) if (out / "calibration.json").is_file() else {}
    print(f"{len(entries)} evaluations that ran in {out}/evaluations"
          + (f"; the last calibration.json: {report.get('evaluations')} evaluations, {report.get('wall_s', 0):.0f} s "
             f"on {report.get('workers')} worker(s), {report.get('status')}" if report else ""))
    tied = int(np.sum(losses == losses[chosen]))
    print(f"\nbest point (loss {best['loss']:.4g}; {tied} point(s) at that loss, this one the farthest inside "
          f"the bands: least margin {margin(best):.4g} of a band's unit; evaluation {best.get('key', '?')}):")
    for key, value in best["point"].items():
        print(f"  {key} = {value}")
    print()
    print(table.markdown(best["runs"], title="Table I at the best point"))

    m = [misses(e) for e in entries]
    alpha = np.array([table.value_of("switching.by_phase.motion.mean_alpha", e["runs"]) for e in entries])
    others = np.array([sum(v for k, v in mi.items() if k not in ALPHA_BANDS) for mi in m])
    on_front = front(alpha, others)
    names = [k for k in m[0] if k not in ALPHA_BANDS]
    against = args.against or max(names, key=lambda k: np.ptp([m[i][k] for i in on_front]))
    rule = next(r for r in (*table.BANDS, *table.MOTION_BANDS) if r.name == against)
    # an ordering's term drawn: the one the front misses most
    term = max(rule.terms, key=lambda t: sum(rule.misses(entries[i]["runs"])[rule.terms.index(t)] for i in on_front))
    y2 = np.array([table.value_of(term, e["runs"]) for e in entries])
    print(f"front (alpha in motion up, the other bands' miss down): {len(on_front)} points")
    for i in on_front:
        print(f"  alpha motion {alpha[i]:.3f}  other bands' miss {others[i]:.4g}  {against}: {y2[i]:.4g}  "
              f"loss {losses[i]:.4g}")

    fig, axes = plt.subplots(1, 2, figsize=(11.0, 4.4))
    ax = axes[0]
    ax.scatter(alpha, others, s=8, c="0.6", label="each evaluation")
    ax.plot(alpha[on_front], others[on_front], "o-", ms=4, color="tab:red", label="front")
    ax.axvline(0.35, color="tab:green", ls="--", label="band: >= 0.35")
    ax.set_yscale("symlog", linthresh=1e-3)
    ax.set_xlabel("switching Mean(alpha) in motion")
    ax.set_ylabel("summed miss of the other bands (loss share)")
    ax.legend(fontsize=8)
    ax = axes[1]
    ax.scatter(alpha, y2, s=8, c="0.6")
    ax.plot(alpha[on_front], y2[on_front], "o-", ms=4, color="tab:red")
    ax.axvline(0.35, color="tab:green", ls="--")
    for bound in (rule.lo, rule.hi):
        if math.isfinite(bound):
            ax.axhline(bound, color="tab:green", ls=":")
    ax.set_xlabel("switching Mean(alpha) in motion")
    ax.set_ylabel(against if len(rule.terms) == 1 else f"{against}:\n{term}", fontsize=8)
    fig.suptitle(f"paper-fidelity search: {len(entries)} evaluations, the front between the bands in conflict")
    fig.tight_layout()
    print(_save(fig, figures / "fidelity-pareto.png"))

    keys = list(best["point"])
    cols = 4
    rows = math.ceil(len(keys) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.5 * rows), squeeze=False)
    colour = np.log10(losses + 1e-4)  # a loss of 0 (inside every band) drawn as 1e-4
    for ax, key in zip(axes.flat, keys, strict=False):
        values = [e["point"][key] for e in entries]
        if isinstance(values[0], str) or key.rsplit(".", 1)[-1] in ("order", "filter", "delay_samples", "mode"):
            labels = sorted({str(v) for v in values})
            jitter = np.random.default_rng(0).uniform(-0.15, 0.15, len(values))  # the points of one value apart
            x = np.array([labels.index(str(v)) for v in values]) + jitter
            ax.set_xticks(range(len(labels)), labels)
        else:
            x = np.array(values, dtype=float)
            if key.endswith((".L", ".w_f", ".sigma0", ".v_st")):
                ax.set_xscale("log")
        ax.scatter(x, alpha, s=6, c=colour, cmap="viridis_r")
        i = chosen
        ax.plot([x[i]], [alpha[i]], "*", ms=10, color="tab:red")
        ax.axhline(0.35, color="tab:green", ls="--", lw=0.8)
        ax.set_title(key, fontsize=8)
        ax.tick_params(labelsize=7)
    for ax in list(axes.flat)[len(keys):]:
        ax.set_visible(False)
    for ax in axes[:, 0]:
        ax.set_ylabel("switching alpha, motion", fontsize=8)
    fig.suptitle("what each searched value does to the switching law's Mean(alpha) in motion "
                 "(colour: log10(loss + 1e-4), yellow the lowest; star: the best point)")
    fig.tight_layout()
    print(_save(fig, figures / "fidelity-mechanisms.png"))


if __name__ == "__main__":
    main()
