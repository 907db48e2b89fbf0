"""Produce every number of docs/reproduction.md: ``python tools/reproduction.py`` (about 5 minutes).

Runs, on two processes:

1. the four paper scenarios on the calibrated bench (Table I, docs/model.md §8's bands, the figures);
2. the four nominal-bench variants;
3. the sensitivity table: the calibrated bench with each unmodelled effect removed in turn;
4. the calibration scan of the first reproduction: the points tried around its bench (docs/model.md §2.2's
   starting values and moves inside the allowed ranges), with the bands each satisfies;
5. Theorem 1 with ``a_M``, ``b_m``, ``b_M`` estimated along the calibrated switching and twisting runs.

Writes ``docs/reproduction-results.md`` and copies the switching run's figures to ``docs/figures/``.
"""

from __future__ import annotations

import shutil
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from cosim import scenario as sc  # noqa: E402
from cosim.reports import table  # noqa: E402

PAPER = ROOT / "scenarios" / "paper"
OUT = ROOT / "results" / "reproduction"
DOCS = ROOT / "docs"

_BENCH = sc.load(PAPER / "_base.yaml").bench
_SENSING = sc.load(PAPER / "_base.yaml").sensing

#: Each unmodelled effect and open choice of the calibrated bench, and what "removed" means for it.
EFFECTS = {
    "ISO 6358 flows (-> the controller's polynomial)": {"bench": {"flow_model": "polynomial"}},
    f"leakage x{_BENCH['phi_scale']:g} (phi_scale -> 1)": {"bench": {"phi_scale": 1.0}},
    f"controlled flow x{_BENCH['psi_scale']:g} (psi_scale -> 1)": {"bench": {"psi_scale": 1.0}},
    f"chamber temperature {_BENCH['T']:g} K (T -> 293 K)": {"bench": {"T": 293.0}},
    "LuGre friction (-> tanh, same F_c)": {"bench": {"friction_model": "tanh"}},
    f"friction {_BENCH['F_c']:g} N (-> none)": {"bench": {"friction_model": "tanh", "F_c": 0.0}},
    f"valve lag {_BENCH['tau_valve'] * 1e3:g} ms (tau_valve -> 0)": {"bench": {"tau_valve": 0.0}},
    f"dead band {_BENCH['u_db']:g} V (u_db -> 0)": {"bench": {"u_db": 0.0}},
    "sensor noise and quantisation (-> none)": {"sensing": {"y_noise": 0.0, "y_quant": 0.0, "p_noise": 0.0}},
    f"third-order differentiator, L = {_SENSING.L:g} (-> second order, L = 1000)":
        {"sensing": {"order": 2, "L": 1000.0}},
    "differentiator (sensing -> ideal v, a)": {"sensing": {"mode": "ideal"}},
}

#: The first reproduction's bench, before the fidelity search (docs/reproduction.md): the calibration
#: scan below moves around it.
FIRST_BENCH = {
    "bench": {"phi_scale": 1.15, "psi_scale": 0.95, "F_c": 50.0, "tau_valve": 1.5e-3, "u_db": 0.3, "T": 293.0,
              "friction_model": "tanh"},
    "sensing": {"order": 2, "L": 1000.0, "y_noise": 0.0, "y_quant": 0.0, "p_noise": 0.0},
}

#: The calibration scan of the first reproduction: docs/model.md §2.2's starting point, then moves
#: inside the allowed ranges, each applied to :data:`FIRST_BENCH`.
SCAN = {
    "docs/model.md §2.2 starting values (u_db = 0)": {"bench": {"u_db": 0.0}},
    "u_db = 0.15 V": {"bench": {"u_db": 0.15}},
    "u_db = 0.3 V (the first reproduction's bench)": {},
    "u_db = 0.5 V": {"bench": {"u_db": 0.5}},
    "u_db = 0.3, F_c = 150 N": {"bench": {"F_c": 150.0}},
    "u_db = 0.3, tau_valve = 5 ms, F_c = 150 N": {"bench": {"tau_valve": 5e-3, "F_c": 150.0}},
    "u_db = 0.3, tau_valve = 0.8 ms": {"bench": {"tau_valve": 0.8e-3}},
    "u_db = 0.3, psi_scale = 1.05": {"bench": {"psi_scale": 1.05}},
    "u_db = 0.3, phi_scale = 0.85": {"bench": {"phi_scale": 0.85}},
    "u_db = 0.3, T = 313 K": {"bench": {"T": 313.0}},
    "u_db = 0.3, L = 1800": {"sensing": {"L": 1800.0}},
    "u_db = 0.3, L = 3000": {"sensing": {"L": 3000.0}},
    "u_db = 0.3, pressure noise 2 kPa": {"sensing": {"p_noise": 2000.0}},
    "u_db = 0, F_c = 150 N, tau_valve = 5 ms": {"bench": {"u_db": 0.0, "F_c": 150.0, "tau_valve": 5e-3}},
    "u_db = 0, tau_valve = 5 ms": {"bench": {"u_db": 0.0, "tau_valve": 5e-3}},
}
SCAN = {label: {key: {**FIRST_BENCH.get(key, {}), **change.get(key, {})} for key in {*FIRST_BENCH, *change}}
        for label, change in SCAN.items()}


DURATION: float | None = None  # --duration, for a quick look; the document uses the scenarios' 60 s


def _scenario(path: Path, change: dict) -> sc.Scenario:
    data = sc.load(path).resolved()
    if DURATION is not None:
        data["duration"] = DURATION
    for key, over in change.items():
        data[key] = {**data[key], **over}
    return sc.from_data(data)


def _run(job: tuple[str, dict, str | None, bool, float | None]) -> dict:
    global DURATION
    path, change, out, theorem, DURATION = job
    from cosim.execution.run import run_scenario
    from cosim.reports.run_figures import RUN_FIGURES

    s = _scenario(Path(path), change)
    if out is None:
        s = sc.from_data({**s.resolved(), "output": {"every": 1, "plots": False, "trace": False}})
    result = run_scenario(s, out, figures=RUN_FIGURES)
    metrics = {k: result.metrics[k] for k in ("energy", "mean_abs_error", "std_u", "mean_alpha", "status", "wall_s")}
    if theorem:
        metrics["theorem"] = _theorem(result)
    return metrics


def _theorem(result) -> str:
    from cosim.execution.run import theorem_bounds

    est, k1, k2, eps_s, eps_sd = theorem_bounds(result, t_from=1.0)
    lines = [f"Observed after 1 s: max |sigma| = {est.observed_sigma_max:.4g} m/s, "
             f"max |sigma_dot| = {est.observed_sigma_dot_max:.4g} m/s^2", ""]
    for label, stats in (("all samples", est.all_samples), ("velocity reversals excluded", est.excluding_reversals)):
        lines.append(f"*{label}* ({stats.n} samples): max |a| = {stats.a_max:.4g}, 99th percentile "
                     f"{stats.a_p99:.4g} m/s^3; b in [{stats.b_min:.4g}, {stats.b_max:.4g}], "
                     f"1st-99th percentile [{stats.b_p01:.4g}, {stats.b_p99:.4g}]")
        for robust in (False, True):
            check = stats.check(k1, k2, eps_s, eps_sd, robust=robust)
            lines += ["", f"with the {'percentiles' if robust else 'extremes'}:", "", "```",
                      check.summary(), "```"]
        lines.append("")
    return "\n".join(lines)


def _metrics_table(rows: dict[str, dict[str, dict]]) -> list[str]:
    out = ["| variant | law | Energy | Mean(\\|e\\|) (m) | Std(u) (V) | Mean(alpha) |", "|---|---|---|---|---|---|"]
    for label, by_law in rows.items():
        for law in table.LAWS:
            m = by_law[law]
            alpha = "-" if m["mean_alpha"] is None else f"{m['mean_alpha']:.3f}"
            out.append(f"| {label if law == 'switching' else ''} | {law} | {m['energy']:.2f} | "
                       f"{m['mean_abs_error']:.3g} | {m['std_u']:.3f} | {alpha} |")
    return out


def _bands_table(rows: dict[str, dict[str, dict]]) -> list[str]:
    names = [b.name for b in table.acceptance(next(iter(rows.values())))]
    out = ["| variant | " + " | ".join(f"B{i + 1}" for i in range(len(names))) + " | bands held |",
           "|---|" + "---|" * (len(names) + 1)]
    for label, by_law in rows.items():
        bands = table.acceptance(by_law)
        shown = [f"{b.value:.3g}" if b.value is not None else ("ok" if b.holds else "no") for b in bands]
        cells = [text if b.holds else f"**{text}**" for text, b in zip(shown, bands)]
        out.append(f"| {label} | " + " | ".join(cells) + f" | {sum(b.holds for b in bands)}/{len(bands)} |")
    out += ["", "Bands: " + "; ".join(f"B{i + 1} = {n} ({b.wanted})" for i, (n, b) in
                                      enumerate(zip(names, table.acceptance(next(iter(rows.values()))))))]
    return out


def main() -> None:
    import argparse

    from cosim.fmus import build_all

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--duration", type=float, help="shorter runs for a quick look (the document uses 60 s)")
    p.add_argument("--out", default=str(DOCS / "reproduction-results.md"), help="the generated page")
    args = p.parse_args()

    build_all()
    jobs, keys = [], []
    for law in table.LAWS:
        jobs.append((str(PAPER / f"{law}.yaml"), {}, str(OUT / f"paper-{law}"), law in ("switching", "twisting"),
                     args.duration))
        keys.append(("calibrated", law))
        jobs.append((str(PAPER / f"nominal-{law}.yaml"), {}, None, False, args.duration))
        keys.append(("nominal", law))
    for label, change in {**EFFECTS, **{f"scan: {k}": v for k, v in SCAN.items()}}.items():
        for law in table.LAWS:
            jobs.append((str(PAPER / f"{law}.yaml"), change, None, False, args.duration))
            keys.append((label, law))
    results: dict[str, dict[str, dict]] = {}
    with ProcessPoolExecutor(2) as pool:
        for (label, law), metrics in zip(keys, pool.map(_run, jobs)):
            results.setdefault(label, {})[law] = metrics
            print(f"{label:<50} {law:<10} E {metrics['energy']:8.2f} e {metrics['mean_abs_error']:.3g} "
                  f"{metrics['status']}", file=sys.stderr)
    cal, nom = results.pop("calibrated"), results.pop("nominal")
    scan = {k.removeprefix("scan: "): v for k, v in results.items() if k.startswith("scan: ")}
    sens = {"calibrated bench (all effects)": cal, **{k: v for k, v in results.items() if not k.startswith("scan: ")}}

    figures = Path(args.out).parent / "figures"
    figures.mkdir(parents=True, exist_ok=True)
    for law in table.LAWS:
        for png in (OUT / f"paper-{law}").glob("fig*.png"):
            # all of the switching run's; the others' Figs. 3-5, and Fig. 7 of the continuous law as the paper's
            if law == "switching" or png.name in ("fig3_position.png", "fig4_error.png", "fig5_command.png") or (
                    law == "continuous" and png.name == "fig7_overview.png"):
                shutil.copy(png, figures / f"{law}-{png.name}")

    text = ["# Reproduction results (generated by tools/reproduction.py: do not edit)", "",
            table.markdown(cal, "Table I, calibrated bench"), table.markdown(nom, "Table I, nominal bench"),
            "## Sensitivity: each unmodelled effect removed in turn", "", *_metrics_table(sens), "",
            *_bands_table(sens), "", "## Calibration scan", "", *_bands_table(scan), "", *_metrics_table(scan), "",
            "## Theorem 1 along the calibrated runs", ""]
    for law in ("switching", "twisting"):
        text += [f"### {law}", "", cal[law]["theorem"], ""]
    Path(args.out).write_text("\n".join(text) + "\n")
    print(args.out)


if __name__ == "__main__":
    main()
