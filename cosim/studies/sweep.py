"""Sweeps: many runs of the paper's bench on Dask's distributed scheduler (``cosim sweep``).

:func:`run_sweep` reads a sweep file (format in :mod:`cosim.studies.sweep_schema`), expands it into runs,
validates every run's scenario before any starts, runs the ones not done yet and writes::

    <out>/runs/<hash>/metrics.json, scenario.yaml   one folder per run (trace and plots off by default)
    <out>/sweep.csv                                 one row per run: parameters, metrics, status
    <out>/pareto.png                                energy vs Mean(|e_y|) per base, Pareto front
    <out>/spread.png                                box plots of each metric per base

``<hash>`` is the first 16 hex digits of the sha256 of the run's resolved scenario as canonical
JSON, so a rerun skips the runs whose ``metrics.json`` says ``ok`` (and failed ones, unless
``retry_failed``). A run that fails or raises is recorded with its reason; the others go on.

Runs go to a :class:`~distributed.LocalCluster` (one single-threaded worker process per core) by
default, to an existing scheduler given its address, or run one after the other in this process
(``in_process``, for tests and debugging). Workers share nothing with the client but Dask
(:mod:`cosim.studies.cluster`): they get the FMUs' bytes once and batches of resolved scenarios,
and send back each run's files as bytes; only the client writes ``<out>``.
"""

from __future__ import annotations

import csv
import hashlib
import io
import itertools
import json
import math
import os
import statistics
import sys
import time
import zlib
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .. import scenario as sc
from ..execution.files import atomic_write
from ..execution.folder import RunFolder
from ..execution.run import TRACE_FILES, OutputError, make_controller
from ..fmus import build_all
from ..reports import drawing, table
from ..reports.plots import import_matplotlib_meanwhile
from ..reports.sweep_figures import METRICS, SweepFigures, bases, ok_values
from .cluster import ClusterError, open_pool, run_batch, stopped, wait_closed
from .relative import applied
from .sweep_schema import Distribution, MonteCarlo, Sweep, SweepError, load_sweep, nest

SWEEP_OUTPUT_DEFAULTS = {"output": {"trace": False, "plots": False}}


@dataclass(frozen=True)
class Run:
    """One run of a sweep: a base scenario with the swept parameters of point ``index`` set.

    ``index`` is the grid point or Monte Carlo draw, the same for every base, so rows with equal
    ``index`` compare the controllers on the same bench.
    """

    index: int
    base: str
    parameters: dict[str, Any]
    data: dict[str, Any]
    hash: str


@dataclass
class SweepResult:
    """What a sweep produced: one row per run, the counts and the files written."""

    sweep: Sweep
    rows: list[dict[str, Any]]
    out_dir: Path
    ran: int
    skipped: int
    wall_s: float
    workers: int
    #: why no worker of the cluster could run the bench (its runs failed with that reason)
    unable: str | None = None
    files: list[Path] = field(default_factory=list)
    #: each base's controller type (a paper law's name, or module:Class), as the summary words alpha
    laws: dict[str, str] = field(default_factory=dict)

    @property
    def ok(self) -> int:
        return sum(r["status"] == "ok" for r in self.rows)

    @property
    def failed(self) -> int:
        return len(self.rows) - self.ok


# ------------------------------------------------------------------------------------------
# Expanding a sweep into runs
# ------------------------------------------------------------------------------------------


def draw(dist: Distribution, rng: np.random.Generator) -> Any:
    """One value of ``dist`` as a plain Python value."""
    if dist.uniform is not None:
        return float(rng.uniform(*dist.uniform))
    if dist.normal is not None:
        return float(rng.normal(dist.normal.mean, dist.normal.std))
    if dist.loguniform is not None:
        lo, hi = dist.loguniform
        return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
    assert dist.choice is not None
    return dist.choice[int(rng.integers(len(dist.choice)))]


def draws(mc: MonteCarlo) -> list[dict[str, Any]]:
    """The ``count`` Monte Carlo points. Draw ``i`` of parameter ``key`` comes from its own stream
    ``SeedSequence(seed, spawn_key=(i, crc32(key)))``: it does not change when ``count`` grows or
    another parameter is added, and every base gets the same benches."""
    points = []
    for i in range(mc.count):
        point = {}
        for key, dist in mc.parameters.items():
            stream = np.random.SeedSequence(mc.seed, spawn_key=(i, zlib.crc32(key.encode())))
            point[key] = draw(dist, np.random.default_rng(stream))
        points.append(point)
    return points


def points(sweep: Sweep) -> list[dict[str, Any]]:
    """The swept values of every run of one base: the grid's cartesian product (the last key
    varying fastest), the Monte Carlo draws, or one empty point."""
    if sweep.grid is not None:
        keys = list(sweep.grid)
        return [dict(zip(keys, values, strict=True)) for values in itertools.product(*sweep.grid.values())]
    if sweep.monte_carlo is not None:
        return draws(sweep.monte_carlo)
    return [{}]


def scenario_hash(resolved: dict[str, Any]) -> str:
    """First 16 hex digits of the sha256 of the resolved scenario as canonical JSON."""
    text = json.dumps(resolved, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _sweep_lines(where: sc.Where, sweep: Sweep) -> sc.Where:
    """Scenario key paths -> the sweep file's line that sets them (overrides and swept keys)."""
    lines: sc.Where = {}
    for path, loc in where.items():
        if path[:1] == ("overrides",) and len(path) > 1:
            lines[tuple(".".join(path[1:]).split("."))] = loc
    for key in sweep.swept:
        path = ("grid", key) if sweep.grid is not None else ("monte_carlo", "parameters", key)
        lines[tuple(key.split("."))] = where[path]
    return lines


def expand(sweep: Sweep, where: sc.Where, source: str | Path) -> list[Run]:
    """Every run of the sweep, each scenario validated (and its controller built once).

    Raises :class:`SweepError` naming the run, its parameters and the key at the first bad run.
    """
    folder = Path(source).parent
    sweep_lines = _sweep_lines(where, sweep)
    overrides = nest(sweep.overrides)
    runs: list[Run] = []
    names: dict[str, str] = {}
    swept_points = points(sweep)
    for base in sweep.bases:
        base_where: sc.Where = {}
        # relative to the sweep file, else a shipped scenario's name, as extends: finds it
        base_data = sc.read(sc.find_base(Path(source), base) or folder / base, base_where)
        run_where = {**base_where, **sweep_lines}
        for index, point in enumerate(swept_points):
            data = sc.merge(sc.merge(base_data, SWEEP_OUTPUT_DEFAULTS), overrides)
            # a relative key's value is a factor: the bench gets it times its expression (cosim.studies.relative)
            bench = data.get("bench") if isinstance(data.get("bench"), dict) else {}
            data = sc.merge(data, nest(applied(point, sweep.relative, bench)))
            label = f"run {index} of {base}" + (f" ({_values(point, sweep.relative)})" if point else "")
            try:
                scenario = sc.from_data(data, run_where, str(folder / base))
                make_controller(scenario)
            except sc.ScenarioError as exc:
                raise SweepError([f"{line} [{label}]" for line in exc.problems]) from None
            if names.setdefault(scenario.name, base) != base:
                raise SweepError(f"{sc.locate(where, ('base',), str(source))}: base: {base} and "
                                 f"{names[scenario.name]} are both named "
                                 f"{scenario.name!r}; the table tells bases apart by name")
            resolved = scenario.resolved()
            runs.append(Run(index, scenario.name, point, resolved, scenario_hash(resolved)))
    return runs


def _values(point: dict[str, Any], relative: dict[str, str]) -> str:
    return ", ".join(f"{k}={v!r}" + (f" x {relative[k]}" if k in relative else "") for k, v in point.items())


def plan(path: str | Path) -> tuple[Sweep, list[Run]]:
    """Read, validate and expand a sweep file (a path, or a shipped one's name) without running anything."""
    path = sc.found_or_as_given(Path(path))
    sweep, where = load_sweep(path)
    return sweep, expand(sweep, where, path)


# ------------------------------------------------------------------------------------------
# Running
# ------------------------------------------------------------------------------------------


def write_run(folder: Path, run: Run, result: dict[str, Any]) -> dict[str, Any]:
    """Write one run's files, as :func:`~cosim.studies.cluster.run_batch` returned them, into
    ``folder`` (each atomically, ``metrics.json`` last: resume trusts it); return its metrics. A run
    that never reached a worker gets its scenario and its failure written here."""
    fresh = not folder.exists()  # a new folder holds no older run's trace
    folder.mkdir(parents=True, exist_ok=True)
    metrics = result["metrics"]
    files = dict(result.get("files") or {})
    # made here only when missing (setdefault would make them for every run: Python's YAML emitter
    # was most of the client's time per run, the bound of a large cluster, docs/sweeps.md)
    if "scenario.yaml" not in files:
        files["scenario.yaml"] = yaml.dump(run.data, Dumper=sc.SAFE_DUMPER, sort_keys=False).encode()
    if "metrics.json" not in files:
        files["metrics.json"] = (json.dumps(metrics, indent=2) + "\n").encode()
    for trace in () if fresh else TRACE_FILES.values():
        if trace not in files and (folder / trace).exists():
            (folder / trace).unlink()  # an older run's trace would not match these metrics
    for name in sorted(files, key=lambda n: n == "metrics.json"):
        atomic_write(folder / name, files[name])
    return metrics


def previous_metrics(folder: Path) -> dict[str, Any] | None:
    """The metrics an earlier sweep left in ``folder``, or ``None`` (missing or unreadable)."""
    try:
        metrics = json.loads((folder / "metrics.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return metrics if isinstance(metrics, dict) else None


def previous_text(path: Path) -> str | None:
    """The text of ``path``, or ``None`` if it cannot be read."""
    try:
        return path.read_text(encoding="utf-8")
    except (OSError, ValueError):
        return None


def _reusable(metrics: dict[str, Any] | None, retry_failed: bool) -> bool:
    if metrics is None:
        return False
    return metrics.get("status") == "ok" or (metrics.get("status") == "failed" and not retry_failed)


class Progress:
    """tqdm bar of the runs (done, failed, left) on a terminal; silent otherwise."""

    def __init__(self, total: int, enabled: bool, label: str) -> None:
        self.failed = 0
        self.bar = None
        if enabled and total:
            from tqdm import tqdm

            self.bar = tqdm(total=total, desc=label, unit="run", file=sys.stderr, leave=False)

    def update(self, status: str) -> None:
        self.failed += status != "ok"
        if self.bar is not None:
            self.bar.update(1)
            left = self.bar.total - self.bar.n
            self.bar.set_postfix_str(f"failed {self.failed}, left {left}")

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _in_process(tasks: list[tuple[Run, Path]], fmu_dir: str, done: Callable[[Run, dict], None]) -> None:
    """The runs one after the other in this process, on the same reused slaves as a worker's;
    Ctrl-C stops after recording the current run."""
    for run, _folder in tasks:
        result = run_batch([run.data], want=("files",), fmus=fmu_dir)[0]
        done(run, result)
        if result["metrics"].get("status") == "interrupted":  # Ctrl-C reached the master, not us
            raise stopped(result["metrics"])



def _on_dask(tasks: list[tuple[Run, Path]], fmu_dir: str, done: Callable[[Run, dict], None],
             scheduler: str | None, workers: int, timeout: float) -> tuple[int, str | None]:
    """The runs in batches on a local cluster of ``workers`` processes or on ``scheduler``; return
    the number of workers that served them and, if none could, why."""
    try:
        with open_pool(scheduler, workers, timeout, fmu_dir, close_later=True) as pool:
            for i, result in pool.map([run.data for run, _ in tasks], want=("files",)):
                done(tasks[i][0], result)
            return pool.workers, pool.unable
    except ClusterError as exc:
        raise SweepError(str(exc)) from None


def run_sweep(
    path: str | Path,
    out_dir: str | Path | None = None,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    in_process: bool = False,
    retry_failed: bool = False,
    progress: bool | None = None,
    fmu_dir: str | Path | None = None,
    timeout: float = 60.0,
) -> SweepResult:
    """Run the sweep file ``path``; write the runs, ``sweep.csv`` and the plots into ``out_dir``.

    ``out_dir`` defaults to ``results/sweeps/<sweep name>``. ``scheduler`` is the address of a
    running Dask scheduler; without it a local cluster of ``workers`` processes (default: one per
    core) is started, or, with ``in_process``, the runs go one after the other in this process.
    ``timeout``: how long to wait for a first worker (and for the workers' probe) before saying
    the cluster cannot serve. ``progress`` shows a bar (default: when stderr is a terminal). The
    FMUs are built here, once, into ``fmu_dir`` (default ``build/fmus``) and sent to the workers.
    Raises :class:`SweepError` for a bad file, an unreachable scheduler or one without workers.
    """
    sweep, runs = plan(path)
    out = Path(out_dir) if out_dir is not None else Path("results") / "sweeps" / sweep.name
    with RunFolder(out, results=()):  # before any run: checked (OutputError), and locked: one sweep per folder
        workers = 1 if in_process else (workers or os.cpu_count() or 1)
        results: dict[str, dict[str, Any]] = {}
        tasks: list[tuple[Run, Path]] = []
        seen: set[str] = set()
        for run in runs:
            if run.hash in seen:
                continue  # two points that resolve to the same scenario run once
            seen.add(run.hash)
            folder = out / "runs" / run.hash
            earlier = previous_metrics(folder)
            if _reusable(earlier, retry_failed):
                results[run.hash] = earlier
            else:
                tasks.append((run, folder))
        if tasks and not drawing.running():  # the plots follow: matplotlib's import overlaps the runs
            import_matplotlib_meanwhile()
        skipped = len(results)
        fmus = build_all(fmu_dir) if fmu_dir is not None else build_all()
        fmu_folder = str(Path(fmus["ElectropneumaticBench"]).resolve().parent)
        bar = Progress(len(tasks), sys.stderr.isatty() if progress is None else progress, sweep.name)
        folders = {run.hash: folder for run, folder in tasks}

        def done(run: Run, result: dict[str, Any]) -> None:
            metrics = write_run(folders[run.hash], run, result)
            results[run.hash] = metrics
            bar.update(metrics.get("status", "failed"))

        unable = None
        wall0 = time.perf_counter()
        unreached = False
        try:
            if in_process:
                _in_process(tasks, fmu_folder, done)
            elif tasks:
                workers, unable = _on_dask(tasks, fmu_folder, done, scheduler, workers, timeout)
        except SweepError:  # no scheduler, or none with workers: refused, and no table of nothing written
            unreached = True
            raise
        finally:
            bar.close()
            result = SweepResult(sweep, table_rows(sweep, runs, results), out, len(results) - skipped, skipped,
                                 time.perf_counter() - wall0, workers, unable=unable,
                                 laws=_laws(runs))
            try:
                if not (unreached and not results):
                    out.mkdir(parents=True, exist_ok=True)
                    table_before = previous_text(out / "sweep.csv")
                    result.files.append(write_table(result, out / "sweep.csv"))
                    figures = [out / "pareto.png", out / "spread.png"]
                    unchanged = result.ran == 0 and table_before == previous_text(out / "sweep.csv")
                    if unchanged and all(f.is_file() for f in figures):
                        result.files += figures  # nothing new to draw (drawing them takes seconds)
                    else:
                        try:
                            result.files += write_plots(result, out)  # while the pool closes (its workers stopping)
                        except (drawing.FigureError, OSError) as exc:  # the table and the runs are written
                            raise OutputError(f"{out}: cannot draw the figures: {exc}") from exc
            finally:
                wait_closed()
        return result


# ------------------------------------------------------------------------------------------
# Table, plots, summary
# ------------------------------------------------------------------------------------------


def table_rows(sweep: Sweep, runs: Iterable[Run], results: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per run; a run without results (the sweep was interrupted) has status ``pending``."""
    rows = []
    for run in runs:
        m = results.get(run.hash, {"status": "pending"})
        row: dict[str, Any] = {"hash": run.hash, "index": run.index, "base": run.base}
        row |= {key: run.parameters.get(key) for key in sweep.swept}
        row |= {key: m.get(key) for key in METRICS}
        row |= {"status": m.get("status", "failed"), "error": m.get("error"), "wall_s": m.get("wall_s")}
        rows.append(row)
    return rows


def write_table(result: SweepResult, path: Path) -> Path:
    """``sweep.csv``, full precision, written atomically."""
    buffer = io.StringIO()
    columns = ["hash", "index", "base", *result.sweep.swept, *METRICS, "status", "error", "wall_s"]
    writer = csv.DictWriter(buffer, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    for row in result.rows:
        writer.writerow({k: "" if v is None else v for k, v in row.items()})
    atomic_write(path, buffer.getvalue())
    return path


def figure_data(result: SweepResult) -> SweepFigures:
    """What ``pareto.png`` and ``spread.png`` show of ``result`` (:mod:`cosim.reports.sweep_figures`)."""
    return SweepFigures(result.sweep.name, result.rows, tuple(result.sweep.swept), result.sweep.grid is not None)


def write_plots(result: SweepResult, out: Path) -> list[Path]:
    """``pareto.png`` and ``spread.png`` of the runs that finished ``ok`` (none if no run did): by
    the drawing process ``cosim sweep`` forked at its start if one waits, else here."""
    return drawing.draw_sweep(figure_data(result), out)


def medians(rows: list[dict[str, Any]]) -> dict[str, dict[str, float | None]]:
    """Per base, the median of each metric over its ``ok`` runs (``None`` if there is none)."""
    return {name: {key: (statistics.median(v) if (v := ok_values(rows, name, key)) else None)
                   for key in METRICS} for name in bases(rows)}


def _laws(runs: Iterable[Run]) -> dict[str, str]:
    """Each base's controller type, for the bases whose runs all have one (a grid may vary it)."""
    seen: dict[str, set[str]] = {}
    for run in runs:
        seen.setdefault(run.base, set()).add(run.data["controller"]["type"])
    return {base: next(iter(types)) for base, types in seen.items() if len(types) == 1}


def _cell(key: str, value: float, law: str | None) -> str:
    return table.alpha_text(law, value, f"{value:.4g}") if key == "mean_alpha" else f"{value:.4g}"


def summary(result: SweepResult) -> str:
    """The text ``cosim sweep`` prints at the end: counts, per-base medians, failures, files."""
    total = len(result.rows)
    now = (f"{result.ran} run now in {result.wall_s:.1f} s on {result.workers} worker(s)" if result.ran
           else "none left to run")
    lines = [f"sweep {result.sweep.name}: {total} runs, {result.ok} ok, {result.failed} failed; "
             f"{result.skipped} skipped (done before), {now}"]
    header = f"  {'median of ok runs':<22}" + "".join(f"{k:>16}" for k in METRICS) + f"{'ok/runs':>10}"
    lines.append(header)
    for name, values in medians(result.rows).items():
        n = sum(r["base"] == name for r in result.rows)
        ok = sum(r["base"] == name and r["status"] == "ok" for r in result.rows)
        # a base whose law fixes alpha says so, as cosim run does (0 (fixed) for twisting)
        cells = "".join(f"{'-' if v is None else _cell(key, v, result.laws.get(name)):>16}"
                        for key, v in values.items())
        lines.append(f"  {name:<22}{cells}{f'{ok}/{n}':>10}")
    failed = [r for r in result.rows if r["status"] != "ok"]
    for row in failed[:5]:
        lines.append(f"  {row['status']}: {row['base']} run {row['index']} ({row['hash']}): {row['error']}")
    if len(failed) > 5:
        lines.append(f"  ... and {len(failed) - 5} more, see sweep.csv")
    lines.append(f"  results in {result.out_dir}/ ({', '.join(p.name for p in result.files)})")
    return "\n".join(lines)
