"""One run of a scenario: the bench system assembled, stepped, recorded and written out.

:func:`run_scenario` is the API the CLI, the table, the sweeps and the tests call. It returns a
:class:`RunResult` (trace, metrics, scenario, status) and, given an output folder, writes
``trace.csv`` (or ``trace.parquet``), ``metrics.json``, ``scenario.yaml`` there, each atomically
(under a unique temporary name, then renamed), and the figures if the caller gives a drawer
(:class:`Figures`; ``cosim run`` gives the reports', :data:`cosim.reports.run_figures.RUN_FIGURES`).

The parts of a run: :func:`wire` (the scenario's system on a :class:`~.master.Master`),
:class:`~.folder.RunFolder` (the output folder's guarantees), :func:`_step` (the master run with
the recorder), :func:`outcome` (the status and the metrics, from whatever ended the run), then the
trace kept and ``metrics.json`` written by the folder, and the figures (:func:`_draw`).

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
``scenario.yaml`` and a ``metrics.json`` saying ``running`` (:mod:`cosim.execution.folder`).
"""

from __future__ import annotations

import contextlib
import math
import os
import platform
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from controller import reference as refs
from controller import theorem
from controller.base import Controller, ControlOutput
from controller.factory import EPS_DEFAULTS
from controller.factory import make_controller as controller_from_config
from fmu_plant import physics

from ..fmus import build_all
from ..scenario import Scenario, ScenarioError, bench_parameters
from .folder import (
    LOCK_NAME,
    RESERVE_BYTES,
    TRACE_FILES,
    NotAFolderError,
    OutputError,
    RunFolder,
    check_output_folder,
    metrics_text,
)
from .master import ControllerError, Interrupted, Master
from .recorder import PAPER_PHASES, MetricSums, Recorder, TraceError
from .signals import HOLD_ENV, StopSignals, hold_for_test
from .slaves import DirectFMUSlave, FMUSlave, Slave, SlaveError

__all__ = ["BENCH_OUTPUTS", "HOLD_ENV", "LOCK_NAME", "RESERVE_BYTES", "TRACE_FILES", "Figures", "NotAFolderError",
           "OutputError", "RunResult", "build_master", "check_output_folder", "default_slaves", "folder_files",
           "make_controller", "metrics_text", "run_scenario", "theorem_bounds", "wire"]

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
    figures: Any = None  #: the reduced data the figures were drawn from (what :meth:`Figures.prepare` gave)
    #: why the folder's page (``index.html``) could not be written (a full disk), if it could not
    page_error: str | None = None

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
    cfg = scenario.controller.model_dump(exclude_none=True)
    if not cfg.get("params"):
        cfg.pop("params", None)
    try:
        return controller_from_config(cfg, scenario.sensing.model_dump(), Ts=scenario.step, seed=scenario.seed)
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


class Figures(Protocol):
    """What draws a run's figures, after its trace, from data reduced while the run streams: the
    run asks nothing else of it (the project's drawer is :data:`cosim.reports.run_figures.RUN_FIGURES`,
    which ``cosim run`` passes)."""

    #: the drawer's own error, whose message is whole (``Type: text``); others are worded here
    error: type[Exception]

    def prepare(self, scenario: Scenario) -> Any:
        """The data the figures are drawn from, with its ``reducers`` (fed every chunk of steps)."""

    def draw(self, data: Any, out: Path, fmt: str) -> list[Path]:
        """The figures drawn from ``data`` into ``out``; the files written."""

    def skip(self) -> None:
        """This run draws none (a drawing process waiting for them may stop)."""


#: What writes a run folder's page (the project's is :func:`cosim.reports.index_page.write`) from the
#: run's final metrics and its law's name, into the folder given; returns the file it wrote.
Page = Callable[[Path, dict[str, Any], str], Path]


@dataclass
class Wiring:
    """A scenario's system, wired (:func:`wire`): the master, the reference, the trace's columns
    and the slaves' parameters."""

    master: Master
    reference: refs.Chunks
    columns: dict[str, tuple[str, int]]
    parameters: dict[str, dict[str, float]]


def wire(scenario: Scenario, slaves: tuple[Slave, Slave | None] | None = None,
         controller: Controller | None = None, timing: bool = False) -> Wiring:
    """The scenario's system: its controller and slaves (the defaults unless given) on a master."""
    controller = controller or make_controller(scenario)
    bench, pid = slaves or default_slaves(scenario)
    master, y_ref, columns = build_master(scenario, bench, pid, controller)
    master.timing = timing
    master.on_out_of_domain = scenario.master.on_out_of_domain
    parameters = {bench.name: bench_parameters(scenario.bench)}
    if pid is not None:
        parameters[pid.name] = dict(scenario.load.pid)
    return Wiring(master, y_ref, columns, parameters)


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
    figures: Figures | None = None,
    page: Page | None = None,
) -> RunResult:
    """Run ``scenario``; write its results into ``out_dir`` when given (see the module doc).

    ``keep_trace``: keep the recorded trace in memory (``RunResult.trace``) as well as on disk
    (the default). With ``keep_trace=False`` the trace is not kept (``RunResult.trace`` has no
    rows): it only streams to the trace file, if the run writes one, and memory stays flat in the
    run length. The figures never need the trace: they are drawn from envelopes reduced while the
    run streams.

    ``figures``: the drawer of the run's figures (:class:`Figures`), drawn into ``out_dir`` when
    ``plots`` (by default the scenario's ``output.plots``) says so; without one, none are drawn.
    ``page``: the writer of the folder's page (:data:`Page`, ``index.html``), written after the
    figures from the final metrics, one of the run's files (``metrics.json`` lists it and the next
    run into the folder removes it); none for a run interrupted. A page that cannot be written (a
    full disk) leaves the run as it is: ``RunResult.page_error`` says why.

    ``timing``: sum the time spent in each part (the compiled controller and each FMU, timed by
    the C kernel, then the recorder and the trace writer) into ``metrics["timings_s"]``; the clock
    reads cost about 0.3 us a step.

    Raises :class:`OutputError` before anything runs if ``out_dir`` cannot take the results or
    another run is writing into it. SIGINT and SIGTERM (in the main thread) are handled alike
    from start to end: the run stops at its next step and writes what it has, status
    ``interrupted``; one during the figures stops them.
    """
    out = Path(out_dir) if out_dir is not None else None
    with StopSignals() as stop, contextlib.ExitStack() as stack:
        folder = stack.enter_context(RunFolder(out)) if out is not None else None
        return _run(scenario, folder, stop, wire(scenario, slaves, controller, timing), progress=progress,
                    draw=(plots if plots is not None else scenario.output.plots), keep_trace=keep_trace,
                    timing=timing, figures=figures, page=page)


def _run(scenario: Scenario, folder: RunFolder | None, stop: StopSignals, wiring: Wiring, *, progress, draw: bool,
         keep_trace: bool, timing: bool, figures: Figures | None, page: Page | None = None) -> RunResult:
    data = None
    if figures is not None:
        if draw and folder is not None:
            data = figures.prepare(scenario)
        else:
            figures.skip()
    recorder, part = _start(scenario, folder, wiring, keep_trace, data)
    wall0 = time.perf_counter()
    hold_for_test("setup", stop)
    status, error = _step(scenario, wiring, recorder, progress, stop)
    hold_for_test("trace", stop)
    metrics, trace, trace_failed = outcome(scenario, wiring.master, recorder, status, error, stop, wall0, timing)
    result = RunResult(scenario, trace, metrics, metrics["status"], metrics["error"],
                       folder.path if folder is not None else None, signal=stop.signal, figures=data)
    if folder is not None:
        if part is not None:
            folder.keep(part, TRACE_FILES[scenario.output.format])
        _finish(result, folder)
        if data is not None and result.status != "interrupted" and not trace_failed:
            _draw(result, folder, stop, figures)
        if page is not None and result.status != "interrupted":
            _page(result, folder, page)
    return result


def _page(result: RunResult, folder: RunFolder, page: Page) -> None:
    """The folder's page written from the final metrics, then ``metrics.json`` again, listing it."""
    try:
        folder.add([page(folder.path, result.metrics, result.scenario.controller.type)])
    except OSError as exc:  # the run and its files stand without their page
        result.page_error = f"not written: {exc.strerror or exc}"
        return
    _finish(result, folder)


def _start(scenario: Scenario, folder: RunFolder | None, wiring: Wiring, keep_trace: bool,
           data: Any) -> tuple[Recorder, Path | None]:
    """The recorder of the run and the temporary name its trace streams to; with a folder, the
    run's start written into it (scenario.yaml, metrics.json saying running)."""
    fmt = scenario.output.format
    part = None
    recorder_args = dict(step=scenario.step, columns=wiring.columns, reference=wiring.reference,
                         every=scenario.output.every, keep=keep_trace, trace_format=fmt, trace_name=TRACE_FILES[fmt],
                         sums=MetricSums(PAPER_PHASES if scenario.reference.kind == "paper" else None),
                         reducers=data.reducers if data is not None else ())
    if folder is None:
        return Recorder(**recorder_args), None
    try:
        folder.start({"scenario.yaml": scenario.to_yaml()},
                     {"status": "running", "scenario": scenario.name, "pid": os.getpid(),
                      "steps_planned": scenario.n_steps})
        part = folder.temporary(TRACE_FILES[fmt]) if scenario.output.trace else None
        return Recorder(**recorder_args, csv_path=part), part
    except OSError as exc:
        raise folder.error(exc) from None


def _step(scenario: Scenario, wiring: Wiring, recorder: Recorder, progress,
          stop: StopSignals) -> tuple[str, str | None]:
    """The master run with the recorder observing it: ``(status, error)`` of its ending."""
    try:
        wiring.master.run(scenario.n_steps, wiring.parameters, observers=[recorder], progress=progress, stop=stop)
    except Interrupted as exc:
        return "interrupted", str(exc)
    except TraceError:
        pass  # said by outcome(), when the recorder closes
    except (SlaveError, ControllerError) as exc:
        return "failed", str(exc)
    except Exception as exc:  # a bug: keep what was computed, say why
        return "failed", f"{type(exc).__name__}: {exc}"
    return "ok", None


def outcome(scenario: Scenario, master: Master, recorder: Recorder, status: str, error: str | None,
            stop: StopSignals, wall0: float,
            timing: bool = False) -> tuple[dict[str, Any], dict[str, np.ndarray], bool]:
    """The run's ``metrics.json``, its trace and whether writing the trace failed, from how the
    stepping ended (``status``, ``error``): the trace closed (a full disk cuts it back to its
    whole rows, and the metrics are then those of the steps in it), a signal after the last step,
    metrics that are not finite. ``wall0``: the clock (``time.perf_counter``) at the start."""
    stage = "stepping"
    steps = trace_rows = None
    trace_failed = False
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
    return metrics, trace, trace_failed


def _draw(result: RunResult, folder: RunFolder, stop: StopSignals, figures: Figures) -> None:
    """The figures drawn into the folder, then ``metrics.json`` again (listing them, or saying why
    they are not there: a signal, the drawer's error)."""
    metrics = result.metrics
    try:
        with stop.raising():
            hold_for_test("figures", stop)
            folder.add(figures.draw(result.figures, folder.path, result.scenario.output.figure_format))
    except KeyboardInterrupt:
        why = f"interrupted by {stop.name} while drawing the figures"
        result.signal = stop.signal
        if result.status == "ok":
            result.status = metrics["status"] = "interrupted"
            result.error = metrics["error"] = f"{why}; the trace and the metrics are complete"
            metrics["stopped_while"] = "drawing the figures"
        else:  # a failed run's figures: its failure stays the reason
            result.error = metrics["error"] = f"{result.error}; {why}"
    except figures.error as exc:  # the drawer's own error, "Type: text" as below
        metrics["plot_error"] = str(exc)
    except Exception as exc:  # the run and its numbers stand without figures
        metrics["plot_error"] = f"{type(exc).__name__}: {exc}"
    _finish(result, folder)


def folder_files(result: RunResult) -> dict[str, bytes]:
    """The files a run into a folder would have written, for a run made without one
    (``out_dir=None``) whose scenario writes no trace and draws no figures: ``scenario.yaml`` and
    ``metrics.json``, the same bytes (``metrics["files"]`` set as :meth:`RunFolder.finish` sets it)."""
    output = result.scenario.output
    if output.trace or output.plots:
        raise ValueError(f"{result.scenario.name}: a run with a trace file or figures needs its folder")
    names = ["scenario.yaml", "metrics.json"]
    result.metrics["files"] = names
    return dict(zip(names, (result.scenario.to_yaml().encode(), metrics_text(result.metrics).encode()),
                    strict=True))


def _finish(result: RunResult, folder: RunFolder) -> None:
    """Write ``metrics.json`` listing the run's files; if it cannot be written (a full disk),
    no ``metrics.json`` says ``running`` and the result says why."""
    reason = folder.finish(result.metrics)
    result.files = folder.files
    if reason is not None:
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
    s = result.scenario
    ref = position_reference(s)[:, : result.trace["time"].size]
    trace = {**result.trace, "t": result.trace["time"], "dy_ref": ref[1], "ddy_ref": ref[2], "dddy_ref": ref[3]}
    params = {**physics.bench_defaults(), "flow_model": physics.FLOW_MODELS["iso6358"], **bench_parameters(s.bench)}
    params["flow_model"] = int(params["flow_model"])
    c = {**EPS_DEFAULTS["switching"], **s.resolved()["controller"]}
    est = theorem.estimate_bounds(trace, params, lam=c["lam"], k1=c["k1"], k2=c["k2"], t_from=t_from)
    return est, c["k1"], c["k2"], c["eps_s"], c["eps_sd"]
