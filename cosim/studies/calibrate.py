"""Calibration: fit the bench to a measured trace or to target metrics (``cosim calibrate``).

:func:`run_calibration` reads a calibration file (format in :mod:`cosim.studies.calibrate_schema`,
procedure in docs/calibration.md), searches the identified parameters inside their bounds and writes::

    <out>/calibration.json      parameters, 95 % intervals, loss, evaluations, status, wall_s
    <out>/calibrated.yaml       a scenario fragment with the bench values, for ``extends:``
    <out>/fit.png               measured beside simulated per fitted column, with the residual
    <out>/convergence.png       the loss of every evaluation and the best so far
    <out>/evaluations/<hash>.*  every evaluation, so that a rerun resumes where this one stopped

**Trace mode** is output-error identification. The measured ``u`` and ``u_load`` drive the bench
FMU open loop, each held over its sample (the macro step is the trace's step ``h``), from the first
sample's position and pressures (the mean of the first ``start_samples``, for a recording that
begins at rest), at rest. With ``N`` compared samples, the residual of column ``c``
at sample ``k`` and the loss are::

    r_ck = (x_sim_c(t_k) - x_meas_c(t_k)) / (s_c * sqrt(N))       s_c: the spread (std) of column c
    loss = sum_c sum_k r_ck^2 = sum_c MSE_c / s_c^2

so a column contributes 1 when the model only gets its mean right, and about ``noise^2/s_c^2``
at the true bench. **Metrics mode** runs the target scenarios instead; each goal's residual is
``weight * miss / scale``, with ``miss`` the distance to the target or outside the band.

Both optimisers search ``z = (x - lo)/(hi - lo)`` in ``[0, 1]``: ``least_squares`` is SciPy's
bounded trust region (``trf``) on the residual vector, its Jacobian by forward differences of
:data:`FD_STEP` whose ``p`` points run in parallel; ``cma`` is CMA-ES (the ``cma`` package) on the
loss, one population per generation in parallel. ``evaluations`` bounds the runs of the model, the
``p + 1`` of the final Jacobian included. The 95 % interval of parameter ``i`` is
``x_i +- 1.96 sqrt(s^2 [(J^T J)^-1]_ii)``, ``s^2 = loss/(m - p)`` over the ``m`` residuals, from the
Jacobian at the optimum; a parameter whose interval is wider than its bounds, or that lies along a
direction the Jacobian does not see, is "not identifiable".

:func:`evaluate` is the worker's task: a pure function of the problem's plain data and a point.
"""

from __future__ import annotations

import atexit
import contextlib
import hashlib
import json
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .. import scenario as sc
from ..execution.files import atomic_write, replacing
from ..execution.folder import RunFolder
from ..execution.run import OutputError
from ..execution.slaves import DirectFMUSlave
from ..fmus import build_all
from ..reports import calibration_figures, table
from .calibrate_schema import Calibration, CalibrationError, checked_bench, checked_trace, load_calibration
from .cluster import ClusterError, Pool, fmu_folder, open_pool, run_batch, stopped
from .relative import applied
from .sweep import Progress
from .sweep_schema import nest

#: Forward-difference step of the Jacobian, as a fraction of each parameter's bounds.
#: The scenario fragment of the identified values, in the calibration's folder.
CALIBRATED_NAME = "calibrated.yaml"
FD_STEP = 1e-3
#: The residual of every sample at a point whose run failed: a loss far above any fit's.
BAD_RESIDUAL = 1e3
#: 95 % two-sided quantile of the normal distribution.
Z_95 = 1.959964
#: Singular values below this fraction of the largest are directions the data do not see.
RANK_TOLERANCE = 1e-8
#: The bench FMU's start values set from a trace's first sample.
START_VALUES = {"y": "y_start", "p_P": "p_P_start", "p_N": "p_N_start", "p_P_load": "p_P_load_start",
                "p_N_load": "p_N_load_start"}
CALIBRATION_OUTPUT = {"output": {"trace": False, "plots": False}}


class _BudgetSpent(Exception):
    """The optimiser asked for more evaluations than the budget left."""


@dataclass
class CalibrationResult:
    """What a calibration found, and the files it wrote."""

    calibration: Calibration
    parameters: dict[str, float]
    intervals: dict[str, list[float] | str]
    loss: float | None
    loss_start: float | None
    evaluations: int
    run_now: int
    status: str
    message: str
    wall_s: float
    workers: int
    out_dir: Path
    details: dict[str, Any] = field(default_factory=dict)
    history: list[float | None] = field(default_factory=list)  # the loss of each evaluation, in order
    residuals: np.ndarray | None = None  # at the optimum
    files: list[Path] = field(default_factory=list)
    values: dict[str, Any] = field(default_factory=dict)  # the parameters as the bench takes them (relative:)

    @property
    def ok(self) -> bool:
        return self.status != "failed"

    def as_json(self) -> dict[str, Any]:
        cal = self.calibration
        return {
            "name": cal.name, "mode": "trace" if cal.trace is not None else "metrics",
            "method": cal.optimizer.method, "parameters": self.parameters, "intervals": self.intervals,
            **({"relative": cal.relative, "values": self.values} if cal.relative else {}),
            "bounds": {k: list(v) for k, v in cal.parameters.items()}, "choices": cal.choices, "loss": self.loss,
            "loss_start": self.loss_start, "evaluations": self.evaluations, "evaluations_run_now": self.run_now,
            "status": self.status, "message": self.message, "wall_s": self.wall_s, "workers": self.workers,
            **self.details,
        }


# ------------------------------------------------------------------------------------------
# The problem as plain data, and one evaluation: the worker's task
# ------------------------------------------------------------------------------------------


def trace_problem(cal: Calibration, columns: dict[str, np.ndarray], source: str, fmu_dir: str) -> dict[str, Any]:
    """Trace mode's plain data: the held inputs, the measured columns, their spreads, the bench."""
    start = {START_VALUES[name]: float(np.mean(values[: cal.start_samples]))
             for name, values in columns.items() if name in START_VALUES}
    try:
        bench = checked_bench({**cal.bench, **start, "v_start": 0.0})
    except ValueError as exc:
        raise CalibrationError(f"{source}:2: the first sample is not a start the bench can take: {exc}") from None
    n = columns["time"].size
    return {
        "kind": "trace", "step": float((columns["time"][-1] - columns["time"][0]) / (n - 1)),
        "u": columns["u"][:-1], "u_load": columns["u_load"][:-1], "bench": bench, "fit": list(cal.fit),
        "measured": {c: columns[c][1:] for c in cal.fit}, "spread": {c: float(np.std(columns[c])) for c in cal.fit},
        "fmu_dir": fmu_dir, **({"relative": dict(cal.relative)} if cal.relative else {}),
    }


def metrics_problem(cal: Calibration, source: Path, fmu_dir: str) -> dict[str, Any]:
    """Metrics mode's plain data: each target's resolved scenario (checked at the start point)."""
    targets = []
    for i, target in enumerate(cal.targets or []):
        base_where: sc.Where = {}
        data = sc.read(source.parent / target.scenario, base_where)
        data = sc.merge(sc.merge(data, CALIBRATION_OUTPUT), nest(target.overrides))
        data = sc.merge(data, {"bench": dict(cal.bench)})
        label = f"targets.{i} ({target.scenario})"
        start = start_point(cal)
        # the start point, and each choice's every value there: a value a scenario refuses is named now
        for point in [start, *({**start, k: v} for k, values in cal.choices.items() for v in values)]:
            try:
                sc.from_data(sc.merge(data, nest(applied(point, cal.relative, data.get("bench", {})))),
                             base_where, str(source.parent / target.scenario))
            except sc.ScenarioError as exc:
                raise CalibrationError(f"{exc} [{label}]") from None
        goals = {path: goal.model_dump() | {"unit": goal.unit} for path, goal in target.metrics.items()}
        targets.append({"data": data, "metrics": goals, "label": label, "name": target.name or f"target{i}"})
    relations = [{"label": f"relations.{i}", "expressions": [r.expression], "band": r.band, "target": r.target,
                  "weight": r.weight, "unit": r.unit} for i, r in enumerate(cal.relations)]
    if cal.acceptance:  # the bands as cosim.reports.table defines them, so that they live in one place
        relations += [{"label": rule.name, "expressions": list(rule.terms), "band": [rule.lo, rule.hi],
                       "target": None, "weight": 1.0, "unit": rule.unit}
                      for rule in (*table.BANDS, *table.MOTION_BANDS)]
    return {"kind": "metrics", "targets": targets, "relations": relations, "fmu_dir": fmu_dir,
            **({"relative": dict(cal.relative)} if cal.relative else {})}


def base_bench(problem: dict[str, Any]) -> dict[str, Any]:
    """The bench a point is applied to in the report: the trace's, or the first target scenario's."""
    return problem["bench"] if problem["kind"] == "trace" else problem["targets"][0]["data"].get("bench", {})


def residual_count(problem: dict[str, Any]) -> int:
    if problem["kind"] == "trace":
        return len(problem["u"]) * len(problem["fit"])
    return (sum(len(t["metrics"]) for t in problem["targets"])
            + sum(len(r["expressions"]) for r in problem["relations"]))


def _miss(value: float, band: list[float] | None, target: float | None) -> float:
    """The distance of ``value`` to the band (0 inside), or to the target."""
    if band is not None:
        return max(band[0] - value, 0.0, value - band[1])
    return value - target


def evaluate(problem: dict[str, Any], point: dict[str, float]) -> dict[str, Any]:
    """Run the model at ``point`` (dotted key -> value); return its residuals and loss.

    Pure: plain data in, plain data out, nothing written. A run that fails, or a point the bench
    refuses, is returned with ``status: failed`` and the reason; it is a bad point, not an error.
    """
    wall0 = time.perf_counter()
    try:
        if problem["kind"] == "trace":
            residuals, extra = _trace_residuals(problem, point), {}
        else:
            residuals, extra = _metric_residuals(problem, point)
    except _MissingMetric as exc:
        return {"status": "failed", "error": str(exc), "missing_metric": True, "loss": None, "residuals": None}
    except Exception as exc:  # a bad point: the optimiser is told, the search goes on
        return {"status": "failed", "error": f"{type(exc).__name__}: {exc}", "loss": None, "residuals": None}
    if not np.all(np.isfinite(residuals)):
        return {"status": "failed", "error": "non-finite residuals", "loss": None, "residuals": None}
    return {"status": "ok", "error": None, "loss": float(residuals @ residuals), "residuals": residuals,
            "wall_s": time.perf_counter() - wall0, **extra}


#: This process's bench FMU per (file, outputs), a reusable slave: unpacked and instantiated once,
#: reset for each evaluation (unpacking costs as much as a few thousand steps); freed at exit.
_BENCHES: dict[tuple[str, tuple[str, ...]], Any] = {}


def _bench(fmus: str, outputs: tuple[str, ...]) -> Any:
    key = (str(fmu_folder(fmus) / "ElectropneumaticBench.fmu"), outputs)
    if key not in _BENCHES:
        _BENCHES[key] = DirectFMUSlave(key[0], "bench", inputs=("u", "u_load"), outputs=outputs, reuse=True)
        if len(_BENCHES) == 1:
            atexit.register(lambda: [b.close() for b in _BENCHES.values()])
    return _BENCHES[key]


def _trace_residuals(problem: dict[str, Any], point: dict[str, float]) -> np.ndarray:
    fit = problem["fit"]
    point = applied(point, problem.get("relative", {}), problem["bench"])
    parameters = checked_bench({**problem["bench"], **{k.partition(".")[2]: v for k, v in point.items()}})
    bench = _bench(problem["fmu_dir"], tuple(fit))
    h, u, u_load = problem["step"], problem["u"].tolist(), problem["u_load"].tolist()
    simulated = np.empty((len(u), len(fit)))
    bench.setup(0.0, parameters)  # fmi2Reset of the kept instance, or a new one after a failure
    try:
        for k in range(len(u)):  # t_k = k*h from the step counter; the inputs held over [t_k, t_k+1)
            bench.set_inputs((u[k], u_load[k]))
            bench.do_step(k * h, h)
            simulated[k] = bench.get_outputs()
    finally:
        bench.terminate()
    scale = math.sqrt(len(u))
    return np.concatenate([(simulated[:, j] - problem["measured"][c]) / (problem["spread"][c] * scale)
                           for j, c in enumerate(fit)])


class _MissingMetric(KeyError):
    def __str__(self) -> str:
        return str(self.args[0])


def metric_value(metrics: dict[str, Any], path: str) -> float:
    """The metric at the dotted ``path`` (``by_phase.motion.mean_alpha``) of a run's metrics."""
    node: Any = metrics
    for i, part in enumerate(path.split(".")):
        if not isinstance(node, dict) or part not in node:
            here = ".".join(path.split(".")[:i]) or "the metrics"
            known = ", ".join(sorted(node)) if isinstance(node, dict) else "nothing: not a mapping"
            raise _MissingMetric(f"no metric {path!r}: {here} has {known}")
        node = node[part]
    if node is None or isinstance(node, bool) or not isinstance(node, int | float):
        raise ValueError(f"metric {path} is {node!r}, not a number")
    return float(node)


def _metric_residuals(problem: dict[str, Any], point: dict[str, float]) -> tuple[np.ndarray, dict[str, Any]]:
    residuals, achieved, runs = [], [], {}
    for target in problem["targets"]:
        model_point = applied(point, problem.get("relative", {}), target["data"].get("bench", {}))
        data = sc.merge(target["data"], nest(model_point))
        sensing = data.get("sensing", {})
        lo, hi = sc.l_range(sensing)
        if sensing.get("mode", "differentiator") == "differentiator" and not lo <= sensing.get("L", lo) <= hi:
            raise ValueError(f"sensing.L = {sensing['L']:.6g} is outside {lo:g}..{hi:g}, the range of this "
                             "differentiator (docs/model.md §2.2, §9)")
        # one run on this process's reusable slaves, as a sweep's batch runs them
        [result] = run_batch([data], fmus=problem["fmu_dir"])
        metrics = result["metrics"]
        if metrics["status"] == "interrupted":  # a signal stopped the run (in this process): the search stops
            raise stopped(metrics)
        if metrics["status"] != "ok":
            raise RuntimeError(f"{target['label']}: {metrics['status']}: {metrics.get('error')}")
        runs[target["name"]] = metrics
        values = {}
        for path, goal in target["metrics"].items():
            value = values[path] = metric_value(metrics, path)
            residuals.append(goal["weight"] * _miss(value, goal["band"], goal["target"]) / goal["unit"])
        achieved.append(values)
    related = {}
    for relation in problem["relations"]:
        for expression in relation["expressions"]:  # a metric the runs do not have is the file's error
            for path in table.names_in(expression):
                metric_value(runs, ".".join(path))
        values = [table.value_of(e, runs) for e in relation["expressions"]]
        related[relation["label"]] = values
        residuals += [relation["weight"] * _miss(v, relation["band"], relation["target"]) / relation["unit"]
                      for v in values]
    return np.asarray(residuals, dtype=float), {"metrics": achieved, "relations": related, "runs": runs}


# ------------------------------------------------------------------------------------------
# Evaluations: cached by point, run here or on Dask
# ------------------------------------------------------------------------------------------


def _fingerprint(problem: dict[str, Any]) -> str:
    """What an evaluation depends on besides the point: the data and the bench FMU's bytes."""
    digest = hashlib.sha256()
    fmu = Path(problem["fmu_dir"]) / "ElectropneumaticBench.fmu"
    digest.update(fmu.read_bytes())

    def add(value: Any) -> None:
        if isinstance(value, np.ndarray):
            digest.update(np.ascontiguousarray(value, dtype=float).tobytes())
        elif isinstance(value, dict):
            for key in sorted(value):
                if key != "fmu_dir":
                    digest.update(key.encode())
                    add(value[key])
        elif isinstance(value, list):
            for item in value:
                add(item)
        else:
            digest.update(json.dumps(value).encode())

    add(problem)
    return digest.hexdigest()


class Evaluations:
    """Every evaluation of one calibration: remembered, cached in ``folder`` by the hash of the
    point, counted against the budget; new ones go to ``submit`` (in order, results in order)."""

    def __init__(self, problem: dict[str, Any], folder: Path, budget: int,
                 submit: Callable[[list[dict[str, float]]], list[dict[str, Any]]], bar: Progress) -> None:
        self.problem, self.folder, self.budget, self.submit, self.bar = problem, folder, budget, submit, bar
        self.identity = _fingerprint(problem)
        self.bad = np.full(residual_count(problem), BAD_RESIDUAL)
        self.seen: dict[str, dict[str, Any]] = {}
        self.history: list[tuple[dict[str, float], float | None]] = []
        self.run_now = 0
        folder.mkdir(parents=True, exist_ok=True)

    def key(self, point: dict[str, float]) -> str:
        text = json.dumps({k: v if isinstance(v, str) else float(v).hex() for k, v in point.items()}, sort_keys=True)
        return hashlib.sha256((self.identity + text).encode()).hexdigest()[:16]

    def _load(self, key: str, residuals: bool) -> dict[str, Any] | None:
        try:
            entry = json.loads((self.folder / f"{key}.json").read_text(encoding="utf-8"))
            if entry.get("status") == "ok" and residuals:
                entry["residuals"] = np.load(self.folder / f"{key}.npy")
        except (OSError, ValueError):
            return None
        return entry

    def _save(self, key: str, point: dict[str, float], result: dict[str, Any]) -> None:
        try:
            if result["residuals"] is not None:
                with replacing(self.folder / f"{key}.npy") as tmp, tmp.open("wb") as f:
                    np.save(f, result["residuals"])
            entry = {"point": point, **{k: v for k, v in result.items() if k != "residuals"}}
            atomic_write(self.folder / f"{key}.json", json.dumps(entry, indent=1) + "\n")
        except OSError as exc:  # a full disk: the evaluations saved so far stay for a rerun
            raise OutputError(f"{self.folder}: cannot save an evaluation: {exc.strerror or exc}") from None

    def run(self, points: list[dict[str, float]], residuals: bool = True) -> list[dict[str, Any]]:
        """The results at ``points``; ``residuals``: the search needs the residual vectors."""
        keys = [self.key(p) for p in points]
        new = {k: p for k, p in zip(keys, points, strict=True)
               if k not in self.seen or (residuals and self.seen[k]["status"] == "ok"
                                         and self.seen[k].get("residuals") is None)}
        fresh = [k for k in new if k not in self.seen]
        if len(self.seen) + len(fresh) > self.budget:
            raise _BudgetSpent
        todo = []
        for k, p in new.items():
            cached = self._load(k, residuals)
            if cached is not None and (cached.get("residuals") is not None or not residuals
                                       or cached["status"] != "ok"):
                self._record(k, p, cached)
            else:
                todo.append(k)
        results = self.submit([new[k] for k in todo]) if todo else []
        for k, result in zip(todo, results, strict=True):
            if result.get("missing_metric"):  # a mistake in the file, found at the first run: nothing kept
                with contextlib.suppress(OSError):
                    self.folder.rmdir()  # only if empty: earlier evaluations stay
                raise CalibrationError(f"the target metrics: {result['error']}")
            self._save(k, new[k], result)
            self.run_now += 1
            self._record(k, new[k], result)
        return [self.seen[k] for k in keys]

    def _record(self, key: str, point: dict[str, float], result: dict[str, Any]) -> None:
        if key not in self.seen:
            self.history.append((point, result["loss"]))
            self.bar.update(result["status"])
        self.seen[key] = result

    def residuals(self, result: dict[str, Any]) -> np.ndarray:
        return result["residuals"] if result["status"] == "ok" else self.bad

    def best(self) -> tuple[dict[str, float], float] | None:
        ok = [(p, loss) for p, loss in self.history if loss is not None]
        return min(ok, key=lambda item: item[1]) if ok else None


def _submit_in_process(problem: dict[str, Any]) -> Callable[[list[dict[str, float]]], list[dict[str, Any]]]:
    return lambda points: [evaluate(problem, p) for p in points]


def _submit_pool(pool: Pool, problem: dict[str, Any]) -> Callable[[list[dict[str, float]]], list[dict[str, Any]]]:
    # the workers find the FMUs by the digest the pool's plugin installed them under, and get
    # the problem (the trace) once each
    shared = pool.share({**problem, "fmu_dir": pool.digest})

    def submit(points: list[dict[str, float]]) -> list[dict[str, Any]]:
        # an evaluation that could not run (its worker lost) is a bad point: the search goes on
        return [{"loss": None, "residuals": None, **r} for r in pool.each(evaluate, shared, points)]

    return submit


# ------------------------------------------------------------------------------------------
# The optimisers, in z = (x - lo)/(hi - lo)
# ------------------------------------------------------------------------------------------


def start_point(cal: Calibration) -> dict[str, Any]:
    """``optimizer.start`` where given, else the middle of the bounds (of their logarithms for a
    parameter searched in log scale) and, for a choice, the value in the middle of its coordinate
    (``z = 0.5``), from which cma's first generations draw every value."""
    middle = {k: math.sqrt(lo * hi) if k in cal.optimizer.log else (lo + hi) / 2
              for k, (lo, hi) in cal.parameters.items()}
    central = {k: values[len(values) // 2] for k, values in cal.choices.items()}
    return {k: cal.optimizer.start.get(k, v) for k, v in {**middle, **central}.items()}


class _Space:
    """The map between the unit box ``z`` and the parameters' values: linear in the bounds, or in
    their logarithms (``optimizer.log``); a choice of ``n`` values owns ``[i/n, (i+1)/n)`` for its
    ``i``-th value, so that cma searches it as one more coordinate, rounded."""

    def __init__(self, cal: Calibration) -> None:
        self.keys = cal.keys
        self.choices = cal.choices
        self.log = np.array([k in cal.optimizer.log for k in cal.parameters])
        bounds = np.array([cal.parameters[k] for k in cal.parameters], dtype=float)
        bounds[self.log] = np.log(bounds[self.log])
        self.lo, self.width = bounds[:, 0], bounds[:, 1] - bounds[:, 0]

    def point(self, z: np.ndarray) -> dict[str, Any]:
        z = np.clip(np.asarray(z, dtype=float), 0.0, 1.0)
        n = self.lo.size
        x = self.lo + self.width * z[:n]
        x[self.log] = np.exp(x[self.log])
        point: dict[str, Any] = {k: float(v) for k, v in zip(self.keys[:n], x, strict=True)}
        for (key, values), zi in zip(self.choices.items(), z[n:], strict=True):
            point[key] = values[min(int(zi * len(values)), len(values) - 1)]
        return point

    def z(self, point: dict[str, Any]) -> np.ndarray:
        n = self.lo.size
        x = np.array([point[k] for k in self.keys[:n]], dtype=float)
        x[self.log] = np.log(x[self.log])
        chosen = [(values.index(point[key]) + 0.5) / len(values) for key, values in self.choices.items()]
        return np.concatenate([(x - self.lo) / self.width, chosen])


def jacobian(ev: Evaluations, space: _Space, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(r(z), dr/dz)`` by forward differences (backward at the upper bound), the ``p`` shifted
    points evaluated together."""
    steps = np.where(z + FD_STEP <= 1.0, FD_STEP, -FD_STEP)
    shifted = [z + np.eye(z.size)[i] * steps[i] for i in range(z.size)]
    results = ev.run([space.point(z)] + [space.point(s) for s in shifted])
    r0 = ev.residuals(results[0])
    return r0, np.column_stack([(ev.residuals(r) - r0) / s for r, s in zip(results[1:], steps, strict=True)])


def _least_squares(cal: Calibration, ev: Evaluations, space: _Space) -> tuple[str, str]:
    from scipy.optimize import least_squares

    def fun(z: np.ndarray) -> np.ndarray:
        return ev.residuals(ev.run([space.point(z)])[0])

    try:
        res = least_squares(fun, space.z(start_point(cal)), jac=lambda z: jacobian(ev, space, z)[1],
                            bounds=(0.0, 1.0), method="trf", x_scale=1.0)
    except _BudgetSpent:
        return "evaluation budget spent", f"stopped after {len(ev.seen)} evaluations"
    return ("converged" if res.status > 0 else "stopped"), res.message


def _cma(cal: Calibration, ev: Evaluations, space: _Space) -> tuple[str, str]:
    import cma

    # its own random stream, so that nothing else drawing from NumPy's changes the path a rerun
    # follows through the cache
    rng = np.random.default_rng(cal.optimizer.seed)
    # Diagonal decoding (dd-CMA, Akimoto and Hansen 2020) adapts a scale per coordinate on top of
    # the covariance, much faster than the covariance learns it. The bounds' box scales the
    # coordinates badly: on the synthetic trace the loss's curvature along u_db is 2000 times that
    # along phi_scale (condition 1.5e4, 28 once each coordinate is rescaled), and plain CMA-ES
    # spent its 400 evaluations learning that scale (docs/calibration.md, "The optimisers").
    options = {"bounds": [0.0, 1.0], "seed": cal.optimizer.seed, "verbose": -9, "tolx": 1e-5,
               "maxfevals": ev.budget, "randn": lambda *shape: rng.standard_normal(shape),
               "CMA_diagonal_decoding": int(cal.optimizer.diagonal_decoding)}
    z0 = space.z(start_point(cal))
    for j, key in enumerate(cal.choices, start=len(cal.parameters)):
        if key not in cal.optimizer.start:  # the middle of the coordinate: every value about as likely
            z0[j] = 0.5
    es = cma.CMAEvolutionStrategy(z0.tolist(), 0.25, options)
    bad_loss = float(ev.bad @ ev.bad)
    try:
        ev.run([start_point(cal)], residuals=False)  # the loss at the start, as least_squares has it
        while not es.stop():
            population = es.ask()
            results = ev.run([space.point(np.asarray(z)) for z in population], residuals=False)
            es.tell(population, [r["loss"] if r["status"] == "ok" else bad_loss for r in results])
    except _BudgetSpent:
        return "evaluation budget spent", f"stopped after {len(ev.seen)} evaluations"
    stops = es.stop()
    if "maxfevals" in stops:
        return "evaluation budget spent", f"stopped after {len(ev.seen)} evaluations"
    return "converged", ", ".join(f"{k} = {v}" for k, v in stops.items())


def intervals(space: _Space, x: dict[str, float], r: np.ndarray, J: np.ndarray) -> dict[str, list[float] | str]:
    """95 % intervals from the Jacobian ``J = dr/dz`` at the optimum (see the module docstring)."""
    m, p = J.shape
    s2 = float(r @ r) / (m - p) if m > p else math.inf
    _, singular, vt = np.linalg.svd(J, full_matrices=False)
    seen = singular > RANK_TOLERANCE * singular[0] if singular[0] > 0 else np.zeros(singular.size, bool)
    out: dict[str, list[float] | str] = {}
    for i, key in enumerate(space.keys):
        blind = np.any(~seen & (vt[:, i] ** 2 > 1e-6))
        var_z = math.inf if blind else float(np.sum(vt[seen, i] ** 2 / singular[seen] ** 2))
        half_z = Z_95 * math.sqrt(s2 * var_z) if math.isfinite(var_z) else math.inf
        if not half_z <= 0.5:  # wider than the bounds: the data cannot tell
            out[key] = "not identifiable"
        else:
            half = half_z * space.width[i]
            out[key] = [float(x[key] - half), float(x[key] + half)]  # plain floats (the same values)
    return out


# ------------------------------------------------------------------------------------------
# The whole calibration
# ------------------------------------------------------------------------------------------


def run_calibration(
    path: str | Path,
    out_dir: str | Path | None = None,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    in_process: bool = False,
    timeout: float = 60.0,
    progress: bool | None = None,
    fmu_dir: str | Path | None = None,
) -> CalibrationResult:
    """Run the calibration file ``path``; write its results into ``out_dir`` (see the module doc).

    ``out_dir`` defaults to ``results/calibrations/<name>``. ``scheduler``, ``workers`` and
    ``in_process`` choose where the evaluations run, and ``timeout`` how long to wait for a worker,
    as for :func:`cosim.studies.sweep.run_sweep`: on a :func:`~cosim.studies.cluster.open_pool`, the
    workers sharing nothing with this process but Dask.
    """
    path = sc.found_or_as_given(Path(path))  # a path, or a shipped calibration's name
    cal, _ = load_calibration(path)
    columns = checked_trace(cal, path.parent / cal.trace) if cal.trace is not None else None
    out = Path(out_dir) if out_dir is not None else Path("results") / "calibrations" / cal.name
    fmus = build_all(fmu_dir) if fmu_dir is not None else build_all()
    built = str(Path(fmus["ElectropneumaticBench"]).resolve().parent)
    if columns is not None:
        problem = trace_problem(cal, columns, str(path.parent / cal.trace), built)
    else:
        problem = metrics_problem(cal, path, built)
    with RunFolder(out, results=()):  # before any evaluation: checked (OutputError), one calibration a folder
        space = _Space(cal)
        bar = Progress(cal.optimizer.evaluations, sys.stderr.isatty() if progress is None else progress,
                        f"{cal.name} ({cal.optimizer.method})")
        wall0 = time.perf_counter()
        try:
            if in_process:
                result = _search(cal, problem, out, space, _submit_in_process(problem), bar, wall0, 1)
            else:
                try:
                    with open_pool(scheduler, workers, timeout, built) as pool:
                        if pool.unable is not None:
                            raise CalibrationError(pool.unable)
                        result = _search(cal, problem, out, space, _submit_pool(pool, problem), bar, wall0,
                                         pool.workers)
                except ClusterError as exc:
                    raise CalibrationError(str(exc)) from None
        finally:
            bar.close()
        try:
            result.files = write_outputs(result, problem, out)
        except OSError as exc:  # a full disk: the evaluations are saved, a rerun writes these from them
            raise OutputError(f"{out}: cannot write the results: {exc.strerror or exc}") from None
        return result


def _search(cal: Calibration, problem: dict[str, Any], out: Path, space: _Space,
            submit: Callable[[list[dict[str, float]]], list[dict[str, Any]]], bar: Progress,
            wall0: float, workers: int) -> CalibrationResult:
    p = len(space.keys)
    budget = cal.optimizer.evaluations
    ev = Evaluations(problem, out / "evaluations", max(budget - (p + 1), 1), submit, bar)
    status, message = (_least_squares if cal.optimizer.method == "least_squares" else _cma)(cal, ev, space)
    best = ev.best()
    start = ev.history[0][1] if ev.history else None  # both optimisers evaluate the start first
    if best is None:
        errors = {r["error"] for r in ev.seen.values()}
        return CalibrationResult(cal, {}, {}, None, start, len(ev.seen), ev.run_now, "failed",
                                 "no evaluation ran: " + "; ".join(sorted(e for e in errors if e))[:300],
                                 time.perf_counter() - wall0, workers, out)
    x, loss = best
    ev.budget = budget  # the final Jacobian may use what the search left
    try:
        r, J = jacobian(ev, space, space.z(x))
        found = intervals(space, x, r, J)
    except _BudgetSpent:
        found = dict.fromkeys(space.keys, "not computed: the evaluation budget is spent")
    at_best = ev.run([x])[0]
    details: dict[str, Any] = {}
    if problem["kind"] == "trace":
        n = len(problem["u"])
        details["rms"] = {c: float(np.sqrt(np.mean((at_best["residuals"][j * n:(j + 1) * n] * problem["spread"][c]
                                                     * math.sqrt(n)) ** 2))) for j, c in enumerate(problem["fit"])}
    else:
        details.update({k: at_best.get(k) for k in ("metrics", "relations", "runs")})
    return CalibrationResult(cal, x, found, loss, start, len(ev.seen), ev.run_now, status, message,
                             time.perf_counter() - wall0, workers, out, details,
                             [loss for _, loss in ev.history], at_best["residuals"],
                             values=applied(x, cal.relative, base_bench(problem)))


# ------------------------------------------------------------------------------------------
# Outputs
# ------------------------------------------------------------------------------------------


def calibrated_fragment(result: CalibrationResult) -> str:
    """``calibrated.yaml``: the known and the identified values, as a scenario's ``bench:`` (and
    ``sensing:``) for a scenario to ``extends:``; in trace mode every bench value (the FMU's defaults
    for those not given), so that the scenario extending it runs the bench the trace was fitted with."""
    cal = result.calibration
    known = dict(cal.bench)
    if cal.trace is not None:
        # the whole bench the trace was fitted with, the FMU's defaults included: over a scenario
        # whose bench differs (another friction model, another temperature) it is still that bench
        known = {name: row.start for name, row in sc.BENCH_ROWS.items()
                 if not name.endswith("_start")} | known
    named = {key: {v: k for k, v in values.items()} for key, values in sc.NAMED.items()}
    bench = {k: (named[k][int(v)] if k in named and not isinstance(v, str) else v) for k, v in known.items()}
    fragment = sc.merge({"bench": bench}, nest(result.values or result.parameters))
    what = f"the trace {cal.trace}" if cal.trace is not None else "the target metrics"
    head = (f"# Identified by `cosim calibrate` ({cal.optimizer.method}, {result.status}, loss {result.loss:.6g})\n"
            f"# from {what} of calibration {cal.name!r}. A scenario takes these values with\n"
            f"# `extends: [its_base.yaml, {CALIBRATED_NAME}]` beside this file, its base a path or a\n"
            f"# shipped scenario's name (paper/switching.yaml).\n")
    return head + yaml.safe_dump(fragment, sort_keys=False)


def write_outputs(result: CalibrationResult, problem: dict[str, Any], out: Path) -> list[Path]:
    """``calibration.json`` always; ``calibrated.yaml`` and the figures when a point ran."""
    out.mkdir(parents=True, exist_ok=True)
    files = [out / "calibration.json"]
    atomic_write(files[0], json.dumps(result.as_json(), indent=2, allow_nan=False) + "\n")
    if not result.ok:
        return files
    files.append(out / CALIBRATED_NAME)
    atomic_write(files[-1], calibrated_fragment(result))
    files.append(calibration_figures.fit(result, problem, out / "fit.png"))
    files.append(calibration_figures.convergence(result, out / "convergence.png"))
    return files


def summary(result: CalibrationResult) -> str:
    """The text ``cosim calibrate`` prints at the end."""
    cal = result.calibration
    lines = [f"calibration {cal.name} ({cal.optimizer.method}): {result.status} after {result.evaluations} "
             f"evaluations ({result.run_now} run now) in {result.wall_s:.1f} s on {result.workers} worker(s); "
             + (f"loss {result.loss:.4g} (start {result.loss_start:.4g})" if result.loss is not None
                else result.message)]
    for key, value in result.parameters.items():
        interval = result.intervals.get(key)
        shown = f"[{interval[0]:.4g}, {interval[1]:.4g}]" if isinstance(interval, list) else str(interval)
        if key in cal.choices:
            lines.append(f"  {key:<20} {value!s:>12}   one of {cal.choices[key]}")
            continue
        lo, hi = cal.parameters[key]
        lines.append(f"  {key:<20} {value:>12.5g}   95 %: {shown:<26} bounds [{lo:g}, {hi:g}]"
                     + (f" x {cal.relative[key]} = {result.values[key]:.5g}" if key in cal.relative else ""))
    lines.append(f"  results in {result.out_dir}/ ({', '.join(p.name for p in result.files)})")
    return "\n".join(lines)
