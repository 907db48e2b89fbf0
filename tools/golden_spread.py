"""The spread of the goldens' metrics under last-bit perturbations: ``python tools/golden_spread.py``.

For each golden scenario (its seed fixed), runs the golden itself and an ensemble of copies whose
start state differs in one last bit (one chamber's start pressure moved by one ulp up or down,
each of the four chambers in turn: 8 members), and prints, per metric, the largest relative
departure from the golden's value. The goldens compare metrics to a relative 1e-6
(cosim.studies.golden.METRIC_RTOL): this table says how that tolerance compares with what one last
bit does, scenario by scenario (docs/model.md §5.1). About 30 s per scenario on one core; ``--jobs 2``
runs two at a time. ``--scenario NAME`` (repeatable) restricts it.
"""

from __future__ import annotations

import argparse
import math
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from cosim import scenario as sc  # noqa: E402
from cosim.execution.run import run_scenario  # noqa: E402
from cosim.studies import golden  # noqa: E402
from fmu_plant.bench_model import P_START  # noqa: E402

METRICS = ("energy", "mean_abs_error", "std_u", "mean_alpha")
CHAMBERS = ("p_P_start", "p_N_start", "p_P_load_start", "p_N_load_start")


def members(path: Path) -> list[tuple[str, sc.Scenario]]:
    base = golden.golden_variant(path)
    data = base.resolved()
    data["output"] = {**data["output"], "trace": False}
    out = [("golden", sc.from_data(data))]
    for key in CHAMBERS:
        start = float(data["bench"].get(key, P_START))
        for direction in (math.inf, -math.inf):
            bench = {**data["bench"], key: math.nextafter(start, direction)}
            out.append((f"{key} {'+' if direction > 0 else '-'}1 ulp", sc.from_data({**data, "bench": bench})))
    return out


def spread(path: Path) -> tuple[str, dict[str, float], dict[str, float]]:
    runs = [(label, run_scenario(s, None).metrics) for label, s in members(path)]
    ref = runs[0][1]
    worst = {}
    for key in METRICS:
        if ref.get(key) is None:
            continue
        scale = abs(ref[key]) or 1.0  # Mean(alpha) of twisting is 0: absolute there
        worst[key] = max(abs(m[key] - ref[key]) / scale for _, m in runs[1:])
    return path.stem, {k: ref[k] for k in METRICS if ref.get(k) is not None}, worst


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--jobs", type=int, default=1)
    p.add_argument("--scenario", action="append", help="a golden's stem (nominal-twisting, switching, ...)")
    args = p.parse_args(argv)
    paths = [q for q in golden.golden_scenarios() if not args.scenario or q.stem in args.scenario]
    with ProcessPoolExecutor(args.jobs) as pool:
        results = list(pool.map(spread, paths))
    print(f"| golden | {' | '.join(METRICS)} |")
    print(f"|---|{'---|' * len(METRICS)}")
    for name, values, worst in results:
        cells = [f"{values[k]:.6g}: {worst[k]:.1e}" if k in worst else "-" for k in METRICS]
        print(f"| {name} | {' | '.join(cells)} |")
    print(f"(value: largest relative departure over {2 * len(CHAMBERS)} one-ulp start perturbations; "
          f"the goldens' tolerance is {golden.METRIC_RTOL['energy']:g})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
