"""One run of a scenario: the bench system assembled, stepped, recorded and written out.

:func:`run_scenario` is the API the CLI, the table, the sweeps and the tests call. It returns a
:class:`RunResult` (trace, metrics, scenario, status) and, given an output folder, writes
``trace.csv`` (or ``trace.parquet``), ``metrics.json``, ``scenario.yaml`` and the figures there,
each atomically (under a unique temporary name, then renamed).

Whatever stops a run, the folder ends with its complete results, or with a trace of whole rows
and a ``metrics.json`` whose ``status`` (``failed``, ``interrupted``), ``error`` and
``stopped_while`` say why and whose ``steps`` are the steps in the trace:

* a slave's error, a user controller's exception, non-finite metrics: ``failed``;
* SIGINT or SIGTERM, at any moment: ``interrupted``, the steps done so far kept;
* a full disk: ``failed``, the trace cut back to its last whole chunk, the metrics over the steps
  in it; room for ``metrics.json`` is kept from the start of the run.

One folder, one run: a run holds the folder's lock file (``.cosim.lock``, ``flock``, released when
the process ends, even by SIGKILL) and another run into it is refused. A run starts by removing
an earlier run's trace and figures and the temporary files of a run that was killed, then writes
``scenario.yaml`` and a ``metrics.json`` saying ``running``.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import math
import os
import platform
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from controller import reference as refs
from controller.base import Controller, ControlOutput

from ..scenario import Scenario, ScenarioError
from .files import atomic_write, make_ordinary, temp_name
from .master import ControllerError, Interrupted, Master
from .recorder import PAPER_PHASES, MetricSums, Recorder, TraceError
from .signals import StopSignals
from .slaves import DirectFMUSlave, FMUSlave, Slave, SlaveError

BENCH_OUTPUTS = ("y", "v", "a", "p_P", "p_N", "p_P_load", "p_N_load", "F_ext")


@dataclass
class RunResult:
    """What a run produced; ``status`` is ``ok``, ``failed`` or ``interrupted``."""

    scenario: Scenario
    trace: dict[str, np.ndarray]
    metrics: dict[str, Any]
    status: str
    error: str | None = None
    out_dir: Path | None = None
    files: list[Path] = field(default_factory=list)
    #: the signal that interrupted the run (SIGINT, SIGTERM), if one did
    signal: int | None = None
    figures: Any = None  #: the reduced data the figures were drawn from (cosim.reports.plots.FigureData)

    @property
    def ok(self) -> bool:
        return self.status == "ok"


def position_signal(scenario: Scenario) -> refs.PiecewiseSine:
    """The scenario's ``y_ref`` as a signal."""
    cfg = scenario.reference
    if cfg.kind == "paper":
        return refs.paper_position_reference(scenario.duration)
    if cfg.kind == "sine":
        return refs.sine_reference(cfg.amplitude, cfg.frequency, cfg.phase, cfg.offset)
    return refs.constant_reference(cfg.offset)


def load_signal(scenario: Scenario) -> refs.PiecewiseSine:
    """The scenario's ``F_ref`` as a signal (0 when the load is ``none``)."""
    cfg = scenario.load
    if cfg.kind == "sine":
        return refs.sine_reference(cfg.amplitude, cfg.frequency, cfg.phase, cfg.offset)
    return refs.constant_reference(cfg.offset if cfg.kind == "constant" else 0.0)


def position_reference(scenario: Scenario) -> np.ndarray:
    """``y_ref`` and its first three derivatives at every sample, shape ``(4, N)``."""
    return position_signal(scenario).evaluate(np.arange(scenario.n_steps) * scenario.step, order=3)


def load_reference(scenario: Scenario) -> np.ndarray:
    """``F_ref`` at every sample (N)."""
    return load_signal(scenario).evaluate(np.arange(scenario.n_steps) * scenario.step, 0)[0]


def make_controller(scenario: Scenario) -> Controller:
    """The scenario's controller (a paper law or a user class) with its sensing chain."""
    from controller.factory import make_controller as factory

    cfg = scenario.controller.model_dump(exclude_none=True)
    if not cfg.get("params"):
        cfg.pop("params", None)
    try:
        return factory(cfg, scenario.sensing.model_dump(), Ts=scenario.step, seed=scenario.seed)
    except (ValueError, TypeError, ImportError, AttributeError) as exc:
        raise ScenarioError(f"{scenario.name}: controller: {exc}") from None


def default_slaves(
    scenario: Scenario, fmu_dir: Path | None = None, slave_class: type[FMUSlave] = DirectFMUSlave,
    reuse: bool = False,
) -> tuple[Slave, Slave | None]:
    """The bench FMU and (unless the load is ``none``) the load-PID FMU, built if needed.

    ``slave_class`` is :class:`DirectFMUSlave` (the fast path) or :class:`FMUSlave` (plain FMPy,
    the baseline of the benchmark); both give bit-identical results. ``reuse``: slaves that keep
    their FMU instance from one run to the next (reset in between, see :class:`FMUSlave`).
    """
    from cosim.fmus import build_all

    paths = build_all() if fmu_dir is None else {
        "ElectropneumaticBench": fmu_dir / "ElectropneumaticBench.fmu",
        "LoadForcePID": fmu_dir / "LoadForcePID.fmu",
    }
    bench = slave_class(paths["ElectropneumaticBench"], "bench", inputs=("u", "u_load"), outputs=BENCH_OUTPUTS,
                        reuse=reuse)
    pid = None
    if scenario.load.kind != "none":
        pid = slave_class(paths["LoadForcePID"], "load_pid", inputs=("F_ref", "F_meas"), outputs=("u_load",),
                          reuse=reuse)
    return bench, pid


def build_master(
    scenario: Scenario, bench: Slave, pid: Slave | None, controller: Controller
) -> tuple[Master, refs.Chunks, dict[str, tuple[str, int]]]:
    """Wire the system of docs/model.md §5: controller -> bench.u, F_ref/F_ext -> PID -> bench.u_load."""
    master = Master(step=scenario.step, order=scenario.master.order,
                    compiled_controller=scenario.master.compiled_controller)
    # Evaluated chunk by chunk as the run goes, so memory is flat in the run length.
    y_ref = refs.sampled(position_signal(scenario), scenario.step, order=3)
    F_ref = refs.sampled(load_signal(scenario), scenario.step, order=0)
    if pid is not None:
        master.add_slave(pid)
    master.add_slave(bench)
    master.add_source("F_ref", F_ref)
    master.set_controller(controller, plant=bench.name, reference=y_ref)
    master.connect("controller.u", f"{bench.name}.u")
    if pid is not None:
        master.connect("F_ref", f"{pid.name}.F_ref")
        master.connect(f"{bench.name}.F_ext", f"{pid.name}.F_meas")
        master.connect(f"{pid.name}.u_load", f"{bench.name}.u_load")
        applied_u_load = 2 + 1  # pid takes (F_ref, F_meas), then the bench (u, u_load)
    else:
        master.add_source("zero", refs.sampled(refs.constant_reference(0.0), scenario.step, order=0))
        master.connect("zero", f"{bench.name}.u_load")
        applied_u_load = 1
    sig = master.signals.index
    columns: dict[str, tuple[str, int]] = {
        "y_ref": ("ref", 0),
        "F_ref": ("bus", sig("F_ref")),
        "u_load": ("applied", applied_u_load),
    }
    for name in ControlOutput._fields:
        columns[name] = ("bus", sig(f"controller.{name}"))
    for name in ("y", "F_ext", "p_P", "p_N", "p_P_load", "p_N_load", "v", "a"):
        columns[name] = ("bus", sig(f"{bench.name}.{name}"))
    return master, y_ref, columns


class OutputError(Exception):
    """An output folder a run cannot write into, or one another run is using; ``str()`` is one line."""


class NotAFolderError(OutputError):
    """An output folder that is a file, or is under one: a mistake in the command, not the disk's."""


#: The lock file of an output folder (``flock``: the kernel releases it when its process ends, however).
LOCK_NAME = ".cosim.lock"
#: Disk space a run keeps from its start for ``metrics.json``, so that a full disk still lets it say why.
RESERVE_BYTES = 256 * 1024
TRACE_FILES = {"csv": "trace.csv", "parquet": "trace.parquet"}
#: The environment variable of the test hook :func:`_hold` (tests/cosim/test_reliability.py).
HOLD_ENV = "COSIM_TEST_HOLD"


def check_output_folder(out: Path) -> None:
    """Make ``out`` if missing and check that a run can write into it; else raise
    :class:`OutputError` in one line (a file there or above it: :class:`NotAFolderError`; a read-only
    disk, no permission)."""
    for folder in (out, *out.parents):
        if os.path.lexists(folder):
            if not folder.is_dir():
                what = "" if folder == out else f"{folder} "
                raise NotAFolderError(f"{out}: {what}is a file, not a folder")
            break
    try:
        out.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=out, prefix=".cosim-probe.", suffix=".part")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise OutputError(f"{out}: cannot write into this folder: {exc.strerror or exc}") from None


def metrics_text(metrics: dict[str, Any]) -> str:
    """``metrics.json``'s text."""
    return json.dumps(metrics, indent=2, allow_nan=False) + "\n"


def _write_metrics(out: Path, metrics: dict[str, Any]) -> None:
    atomic_write(out / "metrics.json", metrics_text(metrics))


@contextlib.contextmanager
def _one_run(out: Path) -> Iterator[None]:
    """Hold ``out``'s lock for a run, or refuse if another run holds it. Temporary files left
    there (by a run that was killed) are removed once the lock is held. The lock file is removed
    before it is released; a run that locked a file since removed takes the new one."""
    path = out / LOCK_NAME
    while True:
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise OutputError(f"{out}: cannot write into this folder: {exc.strerror or exc}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip()
            os.close(fd)
            by = f" (pid {holder})" if holder else ""
            raise OutputError(f"{out}: another run is writing into this folder{by}; one folder, one run") from None
        try:
            if os.fstat(fd).st_ino == os.stat(path).st_ino:
                break
        except FileNotFoundError:
            pass
        os.close(fd)
    try:
        try:
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        except OSError:  # the pid only serves the message above: a full disk must not stop the run
            pass
        for stale in out.glob(".*.part"):
            if stale.is_file():
                stale.unlink(missing_ok=True)
        yield
    finally:
        path.unlink(missing_ok=True)
        os.close(fd)


def _forget_previous(out: Path) -> None:
    """Remove an earlier run's trace and figures from ``out`` (the files its metrics.json lists),
    so that none of them sits beside this run's results."""
    try:
        earlier = json.loads((out / "metrics.json").read_text(encoding="utf-8")).get("files", [])
    except (OSError, ValueError, AttributeError):
        earlier = []
    for name in {*TRACE_FILES.values(), *(n for n in earlier if isinstance(n, str))}:
        if name == Path(name).name and not name.startswith("."):
            (out / name).unlink(missing_ok=True)


def _hold(point: str, stop: StopSignals) -> None:
    """A test hook: with ``COSIM_TEST_HOLD=<point>`` in the environment, say so on stderr and wait
    here (60 s at most) for a signal, so that a test can send one at this moment of the run.
    Points: ``setup`` (before the first step), ``trace`` (after the last step, before the trace
    is closed), ``figures`` (before the figures)."""
    if os.environ.get(HOLD_ENV) != point:
        return
    print(f"cosim: test hold at {point}", file=sys.stderr, flush=True)
    deadline = time.monotonic() + 60
    while stop.signal is None and time.monotonic() < deadline:
        time.sleep(0.01)


def run_scenario(
    scenario: Scenario,
    out_dir: str | Path | None = None,
    *,
    slaves: tuple[Slave, Slave | None] | None = None,
    controller: Controller | None = None,
    progress: Callable[[int], None] | None = None,
    plots: bool | None = None,
    keep_trace: bool = True,
    timing: bool = False,
) -> RunResult:
    """Run ``scenario``; write its results into ``out_dir`` when given (see the module doc).

    ``keep_trace``: keep the recorded trace in memory (``RunResult.trace``) as well as on disk
    (the default). With ``keep_trace=False`` the trace is not kept (``RunResult.trace`` has no
    rows): it only streams to the trace file, if the run writes one, and memory stays flat in the
    run length. The figures never need the trace: they are drawn from envelopes reduced while the
    run streams.

    ``timing``: sum the time spent in each part (the compiled controller and each FMU, timed by
    the C kernel, then the recorder and the trace writer) into ``metrics["timings_s"]``; the clock
    reads cost about 0.3 us a step.

    Raises :class:`OutputError` before anything runs if ``out_dir`` cannot take the results or
    another run is writing into it. SIGINT and SIGTERM (in the main thread) are handled alike
    from start to end: the run stops at its next step and writes what it has, status
    ``interrupted``; one during the figures stops them.
    """
    out = Path(out_dir) if out_dir is not None else None
    with StopSignals() as stop, contextlib.ExitStack() as folder:
        if out is not None:
            check_output_folder(out)
            folder.enter_context(_one_run(out))
        return _run(scenario, out, stop, slaves=slaves, controller=controller, progress=progress,
                    plots=plots, keep_trace=keep_trace, timing=timing)


def _run(scenario: Scenario, out: Path | None, stop: StopSignals, *, slaves, controller, progress, plots,
         keep_trace, timing) -> RunResult:
    controller = controller or make_controller(scenario)
    bench, pid = slaves or default_slaves(scenario)
    master, y_ref, columns = build_master(scenario, bench, pid, controller)
    master.timing = timing
    master.on_out_of_domain = scenario.master.on_out_of_domain
    fmt = scenario.output.format
    trace_name = TRACE_FILES[fmt]
    draw = plots if plots is not None else scenario.output.plots
    figures = None
    if draw and out is not None:
        from ..reports import drawing

        figures = drawing.figure_data(scenario)
    else:
        from ..reports import drawing

        drawing.dismiss()  # a cosim run's drawing process (cosim.reports.drawing) has nothing to do
    reserve = part = None
    recorder_args = dict(step=scenario.step, columns=columns, reference=y_ref, every=scenario.output.every,
                         keep=keep_trace, trace_format=fmt, trace_name=trace_name,
                         sums=MetricSums(PAPER_PHASES if scenario.reference.kind == "paper" else None),
                         reducers=figures.reducers if figures is not None else ())
    try:
        if out is not None:
            reserve = temp_name(out / ".reserve")
            reserve.write_bytes(bytes(RESERVE_BYTES))
            _forget_previous(out)
            atomic_write(out / "scenario.yaml", scenario.to_yaml())
            _write_metrics(out, {"status": "running", "scenario": scenario.name, "pid": os.getpid(),
                                 "steps_planned": scenario.n_steps})
            part = temp_name(out / trace_name) if scenario.output.trace else None
        recorder = Recorder(**recorder_args, csv_path=part)
    except OSError as exc:
        for path in (reserve, part):
            if path is not None:
                path.unlink(missing_ok=True)
        raise OutputError(f"{out}: cannot write the run's results: {exc.strerror or exc}") from None
    parameters = {bench.name: dict(scenario.bench)}
    if pid is not None:
        parameters[pid.name] = dict(scenario.load.pid)
    status, error, stage = "ok", None, "stepping"
    trace_failed = False
    wall0 = time.perf_counter()
    _hold("setup", stop)
    try:
        master.run(scenario.n_steps, parameters, observers=[recorder], progress=progress, stop=stop)
    except Interrupted as exc:
        status, error = "interrupted", str(exc)
    except TraceError:
        pass  # said below, by close()
    except (SlaveError, ControllerError) as exc:
        status, error = "failed", str(exc)
    except Exception as exc:  # a bug: keep what was computed, say why
        status, error = "failed", f"{type(exc).__name__}: {exc}"
    _hold("trace", stop)
    steps = trace_rows = None
    try:
        recorder.close()
    except TraceError as exc:  # a full disk: the metrics are those of the steps in the file
        trace_failed, trace_rows = True, exc.rows
        status, stage = "failed", "writing the trace"
        error = f"{error}; {exc}" if error else str(exc)
        recorder.sums = exc.written if exc.written is not None else type(recorder.sums)()
        steps = recorder.sums.n
    if steps is None:
        steps = recorder.steps
    if stop.signal is not None and status == "ok":  # it came after the last step
        status, stage = "interrupted", "writing the trace"
        error = (f"interrupted by {stop.name} after the last step, while the trace was written; "
                 f"all {steps} steps are in it")
    wall = time.perf_counter() - wall0  # the simulation and its trace written, as a user waits for them
    values = recorder.sums.metrics(scenario.step)
    diverged = [k for k, v in values.items() if isinstance(v, float) and not math.isfinite(v)]
    if diverged and status == "ok":
        status, stage = "failed", "computing the metrics"
        error = "non-finite metrics: " + ", ".join(f"{k} = {values[k]}" for k in diverged) + \
            " (the command or the state overflowed)"
    metrics: dict[str, Any] = {
        **values,
        "status": status,
        "error": error,
        "steps": steps,
        "steps_planned": scenario.n_steps,
        "simulated_s": steps * scenario.step,
        "wall_s": wall,
        "real_time_factor": steps * scenario.step / wall if wall > 0 else None,
        "order": scenario.master.order,
        "scenario": scenario.name,
        "python": platform.python_version(),
        "warnings": master.messages(),
    }
    if status != "ok":
        metrics["stopped_while"] = stage
    if timing:  # where the time went, in seconds (the C kernel's parts, then the recorder's)
        metrics["timings_s"] = {
            **{name: float(v) for name, v in master.timings.items()},
            "recorder": recorder.busy_s,
            "trace writer (its own thread, CPU)": recorder.writer_cpu_s,
            "waiting for the trace writer": recorder.close_wait_s,
        }
    metrics = {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in metrics.items()}
    trace = recorder.trace()
    if trace_failed:  # what is in memory beyond the file is not the run's result
        trace = {c: v[:trace_rows] for c, v in trace.items()}
    result = RunResult(scenario, trace, metrics, status, error, out, signal=stop.signal, figures=figures)
    if out is None:
        return result
    reserve.unlink(missing_ok=True)  # its room is for what follows
    if part is not None and part.exists():
        make_ordinary(part)
        os.replace(part, out / trace_name)
        result.files.append(out / trace_name)
    result.files += [out / "scenario.yaml", out / "metrics.json"]
    _finish(result, out)
    if figures is not None and status != "interrupted" and not trace_failed:
        from ..reports import drawing

        try:
            with stop.raising():
                _hold("figures", stop)
                result.files += drawing.draw(figures, out, scenario.output.figure_format)
        except KeyboardInterrupt:
            why = f"interrupted by {stop.name} while drawing the figures"
            result.signal = stop.signal
            if result.status == "ok":
                result.status = metrics["status"] = "interrupted"
                result.error = metrics["error"] = f"{why}; the trace and the metrics are complete"
                metrics["stopped_while"] = "drawing the figures"
            else:  # a failed run's figures: its failure stays the reason
                result.error = metrics["error"] = f"{result.error}; {why}"
        except drawing.FigureError as exc:  # the drawing process's error, "Type: text" as below
            metrics["plot_error"] = str(exc)
        except Exception as exc:  # the run and its numbers stand without figures
            metrics["plot_error"] = f"{type(exc).__name__}: {exc}"
        _finish(result, out)
    return result


def folder_files(result: RunResult) -> dict[str, bytes]:
    """The files a run into a folder would have written, for a run made without one
    (``out_dir=None``) whose scenario writes no trace and draws no figures: ``scenario.yaml`` and
    ``metrics.json``, the same bytes (``metrics["files"]`` set as :func:`_finish` sets it)."""
    output = result.scenario.output
    if output.trace or output.plots:
        raise ValueError(f"{result.scenario.name}: a run with a trace file or figures needs its folder")
    names = ["scenario.yaml", "metrics.json"]
    result.metrics["files"] = names
    return dict(zip(names, (result.scenario.to_yaml().encode(), metrics_text(result.metrics).encode()),
                    strict=True))


def _finish(result: RunResult, out: Path) -> None:
    """Write ``metrics.json`` listing the run's files; if it cannot be written (a full disk),
    remove the one that says ``running`` and say why in the result."""
    result.metrics["files"] = [p.name for p in result.files]
    try:
        _write_metrics(out, result.metrics)
    except OSError as exc:
        (out / "metrics.json").unlink(missing_ok=True)
        result.files = [p for p in result.files if p.name != "metrics.json"]
        reason = f"metrics.json could not be written: {exc.strerror or exc}"
        if result.status == "ok":
            result.status = result.metrics["status"] = "failed"
        result.error = result.metrics["error"] = f"{result.error}; {reason}" if result.error else reason


def theorem_bounds(result: RunResult, t_from: float = 1.0):
    """Theorem 1's inputs along a run: ``(estimate, k1, k2, eps_s, eps_sd)``.

    ``estimate`` is :func:`controller.theorem.estimate_bounds` on the run's trace (which must be
    kept in memory at every step), with the run's bench parameters, its law's gains and the
    reference's exact derivatives. A law without bands (twisting, linear) is checked with the
    switching law's bands, the paper's (0.01, 0.9).
    """
    from controller.factory import EPS_DEFAULTS
    from controller.theorem import estimate_bounds
    from fmu_plant import physics

    s = result.scenario
    ref = position_reference(s)[:, : result.trace["time"].size]
    trace = {**result.trace, "t": result.trace["time"], "dy_ref": ref[1], "ddy_ref": ref[2], "dddy_ref": ref[3]}
    params = {**physics.bench_defaults(), "flow_model": physics.FLOW_MODELS["iso6358"], **s.bench}
    params["flow_model"] = int(params["flow_model"])
    c = {**EPS_DEFAULTS["switching"], **s.resolved()["controller"]}
    est = estimate_bounds(trace, params, lam=c["lam"], k1=c["k1"], k2=c["k2"], t_from=t_from)
    return est, c["k1"], c["k2"], c["eps_s"], c["eps_sd"]
