"""The ``cosim`` command line. It only parses arguments and calls the API; see ``cosim --help``."""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from pathlib import Path

from .execution.signals import stop_signals  # loads nothing heavy


def _stopped_while_starting(signum, _frame) -> None:
    # Ctrl-C or SIGTERM while the modules load: nothing is written yet; one line, no traceback.
    print(f"cosim: interrupted by {signal.Signals(signum).name} while starting", file=sys.stderr)
    # os._exit skips multiprocessing's finalisers: remove the folder of the fork server's socket
    # (cosim.studies.prefork) here, if the command made one
    tempdir = sys.modules["multiprocessing.process"].current_process()._config.get("tempdir") \
        if "multiprocessing.process" in sys.modules else None
    if tempdir:
        import shutil

        shutil.rmtree(tempdir, ignore_errors=True)
    os._exit(128 + signum)


_STARTING = {}
if threading.current_thread() is threading.main_thread():
    _STARTING = {s: signal.signal(s, _stopped_while_starting) for s in stop_signals()}
if os.environ.get("COSIM_TEST_HOLD") == "import":  # test hook, see cosim.execution.signals.HOLD_ENV
    sys.stderr.write("cosim: test hold at import\n")  # one write: a signal cannot fall between text and newline
    sys.stderr.flush()
    time.sleep(60)
# Loaded under the handler above (hence the noqa: E402). Every module of the project a command uses is
# imported here but two: cosim.studies.sweep and cosim.studies.calibrate load Dask's distributed
# (about 0.25 s measured with time.perf_counter after the rest, on this project's 2-core machine),
# which only `cosim sweep`, `cosim calibrate` and `cosim validate SWEEP` need: they import them.
from controller.compiled import library as controller_library  # noqa: E402
from fmu_plant.build import BuildError, log  # noqa: E402

from . import scenario as sc  # noqa: E402
from .execution.kernel import library as kernel_library  # noqa: E402
from .execution.run import (  # noqa: E402
    NotAFolderError,
    OutputError,
    check_output_folder,
    make_controller,
    run_scenario,
)
from .execution.ssp import SSPError, export_ssp, run_ssp  # noqa: E402
from .fmus import build_all  # noqa: E402
from .reports import index_page, table  # noqa: E402
from .reports.run_figures import RUN_FIGURES  # noqa: E402
from .studies import sweep_schema  # noqa: E402
from .studies.calibrate_schema import checked_trace, load_calibration  # noqa: E402
from .studies.calibrate_schema import json_schema as calibration_schema  # noqa: E402

for _sig, _handler in _STARTING.items():
    signal.signal(_sig, _handler)

EXIT_OK, EXIT_RUN_FAILED, EXIT_BAD_INPUT, EXIT_BUILD = 0, 1, 2, 3
#: FMU warnings printed by `cosim run` at most (metrics.json lists them all)
MAX_WARNINGS_SHOWN = 10

DESCRIPTION = """\
Co-simulation of the perturbed electropneumatic bench of Tahoumi, Plestan, Ghanes and Barbot:
a sliding-mode controller (twisting, linear, switching or continuous exponent) steps the bench
FMU every 0.2 ms while a PID FMU drives the load actuator.

Start with `cosim run` (the paper's switching run, results in results/paper-switching/), then
`cosim table` (the paper's Table I from simulation). Scenarios are YAML files: `cosim list`
shows the shipped ones, the sweeps and the calibrations by their names (taken from any folder),
`cosim schema` prints their JSON schema, `cosim validate` checks a scenario, a sweep, a
calibration or an FMU without running anything.
"""


def _each_line(prefix: str, text: str) -> str:
    """``prefix`` before every line of ``text`` (a scenario error has one line per problem)."""
    return "\n".join(f"{prefix}{line}" for line in text.splitlines())


class CliError(Exception):
    """A one-line error for the user, with its exit code."""

    def __init__(self, message: str, code: int = EXIT_BAD_INPUT) -> None:
        super().__init__(message)
        self.code = code


def _progress(total: int, label: str):
    """A tqdm progress bar on a terminal, nothing otherwise."""
    if not sys.stderr.isatty():
        return None, lambda: None
    from tqdm import tqdm

    tqdm.monitor_interval = 0  # no monitor thread: the figures fork only where no other thread runs
    bar = tqdm(total=total, desc=label, unit="step", unit_scale=True, leave=False, file=sys.stderr)

    def update(done: int) -> None:
        bar.update(done - bar.n)

    return update, bar.close


def _with_duration(scenario: sc.Scenario, duration: float | None) -> sc.Scenario:
    if duration is None:
        return scenario
    if not duration > 0:
        raise CliError(f"cosim: --duration: must be > 0 (got {duration})")
    try:
        return sc.from_data({**scenario.resolved(), "duration": duration}, source="--duration")
    except sc.ScenarioError as exc:
        raise CliError(_each_line("cosim: ", str(exc))) from None


def _load(path: str | None, sets: Sequence[str] = ()) -> tuple[sc.Scenario, Path]:
    """The scenario a command names (a file, or a shipped scenario's name: :func:`cosim.scenario.find`)
    with its ``--set key.path=value`` settings, validated with the file."""
    source = sc.find(path) if path else sc.DEFAULT_SCENARIO
    return sc.load(source, sc.parse_sets(sets), label="--set"), source


class _Stopped(KeyboardInterrupt):
    """SIGINT or SIGTERM outside a run (while building, say)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


def _raise_stopped(signum, _frame) -> None:
    raise _Stopped(signum)


@contextlib.contextmanager
def _signals_alike() -> Iterator[None]:
    """SIGTERM stops a command as Ctrl-C does (a run handles both itself, see run_scenario)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {s: signal.signal(s, _raise_stopped) for s in stop_signals()}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _exit_code(result) -> int:
    if result.status == "interrupted":
        return 128 + (result.signal or signal.SIGINT)
    return EXIT_RUN_FAILED if not result.ok else EXIT_OK


@contextlib.contextmanager
def _output_errors(prefix: str = "cosim: ") -> Iterator[None]:
    """An output folder that cannot take the results, or is in use: one line, exit 1."""
    try:
        yield
    except OutputError as exc:
        raise CliError(f"{prefix}{exc}", EXIT_RUN_FAILED) from None


def _check_out(out: Path) -> None:
    with _output_errors("cosim: --out "):
        check_output_folder(out)


def _print_warnings(result) -> None:
    """The FMUs' warnings of the run on stderr, one line each, at most MAX_WARNINGS_SHOWN."""
    reason = result.metrics.get("error") or ""  # printed as the failure: not twice
    shown = [w for w in result.metrics.get("warnings") or [] if w["message"] not in reason]
    for w in shown[:MAX_WARNINGS_SHOWN]:
        times = f" ({w['count']} times)" if w["count"] > 1 else ""
        print(f"cosim: {result.scenario.name}: {w['slave']}: {w['status']}: {w['message']}{times}", file=sys.stderr)
    if len(shown) > MAX_WARNINGS_SHOWN:
        print(f"cosim: {result.scenario.name}: {len(shown) - MAX_WARNINGS_SHOWN} more FMU messages in "
              f"{result.out_dir / 'metrics.json' if result.out_dir else 'the metrics'}", file=sys.stderr)


def _summary(result) -> str:
    m = result.metrics
    done = f"{m['steps']} of {m['steps_planned']} steps"
    head = f"{m['status']} after {done}"
    if m["status"] != "ok" and m["steps"] == m["steps_planned"]:  # stopped after the last step
        head = f"{m['status']} while {m.get('stopped_while', 'finishing')}, {done} done"
    lines = [f"{result.scenario.name}: {head} "
             f"({m['simulated_s']:.4g} s simulated in {m['wall_s']:.3g} s wall, "
             f"{(m['real_time_factor'] or 0):.1f}x real time)"]
    law, sc_ = result.scenario.controller.type, result.scenario
    # Table I's row of a paper law, the paper's value beside, for the paper's 60 s runs only
    paper = table.PAPER_TABLE.get(law) if sc_.duration == 60.0 and sc_.reference.kind == "paper" else None
    for key, label, unit in (("energy", "Energy", ""), ("mean_abs_error", "Mean(|e_y|)", " m"),
                             ("std_u", "Std(u)", " V"), ("mean_alpha", "Mean(alpha)", "")):
        value = m.get(key)
        shown = f"{'-' if value is None else f'{value:.4g}'}{unit}"
        if key == "mean_alpha" and value is not None:  # a law's own alpha said as such, not a result
            shown = table.alpha_text(law, value, shown)
        beside = paper.get(key) if paper else None
        lines.append((f"  {label:<12} {shown:<14}" + (f" (paper's Table I, {law}: {beside:.4g}{unit})"
                                                      if beside is not None else "")).rstrip())
    if result.out_dir is not None:
        figures = [f for f in m.get("files", []) if f.endswith((".png", ".svg", ".pdf"))]
        page = f" and {index_page.NAME}" if index_page.NAME in m.get("files", []) else ""
        lines.append(f"  results in {result.out_dir}/" + (f": {len(figures)} figures{page}" if figures else ""))
    return "\n".join(lines)


def _show_builds() -> None:
    """Print what the build compiles (the FMUs, the C kernel, the compiled controller) to stderr,
    once per process; a cached build prints nothing."""
    import logging

    if not log.handlers:
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter("cosim: %(message)s"))
        log.addHandler(handler)
        log.setLevel(logging.INFO)
        log.propagate = False


def _build_fmus(force: bool = False, fmi: int = 2) -> dict[str, Path]:
    _show_builds()
    try:
        paths = build_all(force=force, fmi=fmi)
        kernel_library()  # compiled here rather than inside the first run's timing
        controller_library()
        return paths
    except BuildError as exc:
        raise CliError(f"cosim: cannot build the FMUs and C kernels: {exc}", EXIT_BUILD) from None


def cmd_run_ssp(args: argparse.Namespace) -> int:
    if args.set:
        raise CliError("cosim: --set applies to a scenario; an .ssp sets its parameters in its bindings")
    out = Path(args.out) if args.out else Path("results") / (Path(args.scenario).stem or "ssp")
    for name in ("duration", "step"):
        value = getattr(args, name)
        if value is not None and not value > 0:
            raise CliError(f"cosim: --{name}: must be > 0 (got {value})")
    try:
        result = run_ssp(args.scenario, out, duration=args.duration, step=args.step, order=args.order,
                         exchange_in_initialization=args.exchange_in_initialization,
                         nanosecond_grid=args.nanosecond_grid, keep_trace=False, sequence=args.sequence,
                         isolate=not args.in_process)
    except SSPError as exc:
        raise CliError(f"cosim: {exc}") from None
    except OutputError as exc:  # a folder that cannot take the run, or one in use: as `cosim run SCENARIO`
        raise CliError(f"cosim: {exc}", EXIT_RUN_FAILED) from None
    m = result.metrics
    ended = m["status"]
    if "terminated" in m:  # an FMU ended the simulation: a clean end
        ended = f"terminated by {m['terminated']['component']} at t = {m['terminated']['time']:.9g} s"
    print(f"{m['system']}: {ended} after {m['steps']} of {m['steps_planned']} steps ({m['order']}, "
          f"step {m['step']!r} s ({m['step_from']}), sequence {', '.join(m['sequence'])} ({m['sequence_from']})); "
          f"results in {out}/")
    for warning in m.get("warnings", []):
        print(f"cosim: {args.scenario}: warning: {warning}", file=sys.stderr)
    if not result.ok:
        print(f"cosim: {args.scenario}: {result.status}: {result.error}", file=sys.stderr)
        return _exit_code(result)
    return EXIT_OK


def cmd_export_ssp(args: argparse.Namespace) -> int:
    scenario, _ = _load(args.scenario, args.set)
    if args.fmi == 3 and args.integer_enumerations:
        raise CliError("cosim export-ssp: --integer-enumerations rewrites FMI 2.0 archives (for libcosim); "
                       "not with --fmi 3")
    paths = _build_fmus(fmi=args.fmi)
    try:
        order = args.component_order.split(",") if args.component_order else None
        print(export_ssp(scenario, args.out, paths, component_order=order,
                         integer_enumerations=args.integer_enumerations))
    except SSPError as exc:
        raise CliError(f"cosim: {exc}") from None
    return EXIT_OK


def is_ssp(name: str | None) -> bool:
    """Whether ``cosim run NAME`` names an SSP: an ``.ssp`` archive (any case), a bare ``.ssd``,
    or a folder holding ``SystemStructure.ssd`` (an unpacked archive); else a scenario."""
    if not name:
        return False
    path = Path(name)
    return path.suffix.lower() in (".ssp", ".ssd") or (path.is_dir() and (path / "SystemStructure.ssd").is_file())


def cmd_run(args: argparse.Namespace) -> int:
    if is_ssp(args.scenario):
        return cmd_run_ssp(args)
    if (args.step is not None or args.order is not None or args.exchange_in_initialization or args.nanosecond_grid
            or args.sequence is not None or args.in_process):
        raise CliError("cosim: --step, --order, --sequence, --exchange-in-initialization, --nanosecond-grid and "
                       "--in-process apply to an .ssp file; a scenario sets its step and order in master:")
    scenario, _ = _load(args.scenario, args.set)
    scenario = _with_duration(scenario, args.duration)
    out = Path(args.out) if args.out else Path("results") / scenario.name
    _check_out(out)
    _build_fmus()
    update, close = _progress(scenario.n_steps, scenario.name)
    try:
        with _output_errors():
            result = run_scenario(scenario, out, progress=update, keep_trace=False, figures=RUN_FIGURES,
                                  page=index_page.write)
    finally:
        close()
    if result.page_error:  # a disk that cannot take the page is a warning: the run stands
        print(f"cosim: {out / index_page.NAME}: {result.page_error}", file=sys.stderr)
    print(_summary(result))
    _print_warnings(result)
    if not result.ok:
        print(f"cosim: {scenario.name}: {result.status}: {result.error}", file=sys.stderr)
        return _exit_code(result)
    if "plot_error" in result.metrics:
        print(f"cosim: {scenario.name}: the figures failed: {result.metrics['plot_error']}", file=sys.stderr)
    return EXIT_OK


def cmd_table(args: argparse.Namespace) -> int:
    folder = Path(args.scenarios)
    prefix = "nominal-" if args.nominal else ""
    out = Path(args.out)
    sets = sc.parse_sets(args.set)
    scenarios = {}
    for law in table.LAWS:  # all four checked, with their --set, before anything is made
        path = folder / f"{prefix}{law}.yaml"
        if not path.exists():
            raise CliError(f"cosim table: {path}: no such scenario")
        scenarios[law] = (path, _with_duration(sc.load(path, sets, label="--set"), args.duration))
    _check_out(out)
    _build_fmus()
    metrics = {}
    failed = []
    for law, (path, scenario) in scenarios.items():
        if not args.keep_traces:  # Table I needs the metrics only; a trace is 100 MB a run
            data = scenario.resolved()
            scenario = sc.from_data({**data, "output": {**data["output"], "trace": False}}, source=str(path))
        update, close = _progress(scenario.n_steps, scenario.name)
        try:
            with _output_errors():
                result = run_scenario(scenario, out / scenario.name, progress=update, keep_trace=False,
                                      figures=RUN_FIGURES)
        finally:
            close()
        print(_summary(result), file=sys.stderr)
        _print_warnings(result)
        if result.status == "interrupted":  # the user asked to stop: no further run, no table
            print(f"cosim table: {scenario.name}: {result.error}", file=sys.stderr)
            return _exit_code(result)
        if not result.ok:
            failed.append(f"{scenario.name}: {result.error}")
        metrics[law] = result.metrics
    note = ""
    if args.duration is not None and args.duration != 60.0:
        note = (f"Note: runs of {args.duration:g} s; the paper's columns and the bands are for 60 s runs "
                "and are not comparable with these.")
        print(f"cosim table: {note}", file=sys.stderr)
    files = table.write(metrics, out, "Table I (nominal bench)" if args.nominal else "Table I", note,
                        comparable=not note)
    print(files[0].read_text())
    print(f"written: {', '.join(str(f) for f in files)}", file=sys.stderr)
    if failed:
        print("cosim table: failed runs: " + "; ".join(failed), file=sys.stderr)
        return EXIT_RUN_FAILED
    return EXIT_OK


def _copy_fmus(paths: dict[str, Path], out: Path) -> dict[str, Path]:
    """Copy the built FMUs into ``out`` (each replaced whole, never half-written)."""
    import os
    import shutil

    copies = {}
    for name, path in paths.items():
        target = out / path.name
        tmp = out / f".{path.name}.{os.getpid()}.tmp"
        try:
            shutil.copyfile(path, tmp)
            os.replace(tmp, target)
        except OSError as exc:
            tmp.unlink(missing_ok=True)
            raise CliError(f"cosim build-fmu: --out {out}: cannot write {target.name}: {exc.strerror}",
                           EXIT_RUN_FAILED) from None
        copies[name] = target
    return copies


def cmd_build(args: argparse.Namespace) -> int:
    out = Path(args.out) if args.out else None
    if out is not None:  # checked before the build, which takes half a minute the first time
        try:
            check_output_folder(out)
        except NotAFolderError as exc:
            raise CliError(f"cosim build-fmu: --out {exc}") from None
        except OutputError as exc:
            raise CliError(f"cosim build-fmu: --out {exc}", EXIT_RUN_FAILED) from None
    versions = (2, 3) if args.fmi == "both" else (int(args.fmi),)
    for fmi in versions:
        paths = _build_fmus(force=args.force, fmi=fmi)
        if out is not None:
            target = out / "fmi3" if fmi == 3 else out
            target.mkdir(exist_ok=True)
            paths = _copy_fmus(paths, target)
        for name, path in paths.items():
            print(f"{name}{' (FMI 3.0)' if fmi == 3 else ''}: {path}")
    return EXIT_OK


def _kind(path: Path) -> str:
    """What the YAML file ``path`` is: a sweep (it has ``base:``), a calibration (``trace:`` or
    ``targets:``) or a scenario."""
    import yaml

    node = sc.compose(sc.read_text(path, "YAML"), str(path))
    keys = {key.value for key, _ in node.value} if isinstance(node, yaml.MappingNode) else set()
    return "sweep" if "base" in keys else "calibration" if keys & {"trace", "targets"} else "scenario"


def _validate_yaml(path: Path) -> int:
    kind = _kind(path)
    if kind == "calibration":
        cal, _ = load_calibration(path)
        if cal.trace is not None:
            checked_trace(cal, path.parent / cal.trace)  # calibrate's own checks: valid here is runnable
        print(f"{path}: a valid calibration, {len(cal.parameters)} parameters "
              f"({'trace' if cal.trace is not None else 'metrics'} mode)")
    elif kind == "sweep":
        from .studies.sweep import plan  # deferred: Dask, see the imports above

        sweep, runs = plan(path)
        print(f"{path}: a valid sweep, {len(runs)} runs of {', '.join(sweep.bases)}")
    else:
        scenario = sc.load(path)
        make_controller(scenario)  # a user class: imported and built, as the run will
        print(f"{path}: a valid scenario, {scenario.n_steps} steps of {scenario.step:g} s "
              f"({scenario.controller.type} controller)")
    return EXIT_OK


def cmd_validate(args: argparse.Namespace) -> int:
    from fmpy.validation import validate_fmu

    path = Path(args.file)
    if path.suffix != ".fmu" and not path.exists():  # a shipped file's name, as `cosim run` takes it
        try:
            path = sc.find(args.file)
        except sc.ScenarioError as exc:
            raise CliError(f"cosim validate: {exc}") from None
    if not path.exists():
        raise CliError(f"cosim validate: {path}: no such file")
    if not path.is_file():  # a folder, or a device: /dev/zero would be read without end
        raise CliError(f"cosim validate: {path}: not a regular file")
    if path.suffix in (".yaml", ".yml"):
        return _validate_yaml(path)
    if path.suffix != ".fmu":
        raise CliError(f"cosim validate: {path}: give a scenario, sweep or calibration .yaml, or an .fmu")
    try:
        problems = validate_fmu(str(path))
    except Exception as exc:
        raise CliError(f"cosim validate: {path}: {exc}") from None
    for p in problems:
        print(f"{path}: {p}")
    print(f"{path}: {len(problems)} problem(s)")
    return EXIT_OK if not problems else EXIT_RUN_FAILED


def cmd_list(args: argparse.Namespace) -> int:
    root = sc.SCENARIO_ROOT  # the names as any command takes them, from any folder
    print(f"{'scenario':<42} {'controller':<11} description")
    for path in sc.shipped():
        try:
            s = sc.load(path)
            print(f"{path.relative_to(root)!s:<42} {s.controller.type:<11} {s.description}")
        except sc.ScenarioError as exc:
            print(f"{path.relative_to(root)!s:<42} {'invalid':<11} {str(exc).splitlines()[0]}")
    print(f"\n{'sweep':<42} {'runs':<11} description")
    for path in sweep_schema.shipped():
        try:
            w, _ = sweep_schema.load_sweep(path)
            print(f"{path.relative_to(root)!s:<42} {w.run_count:<11} {w.description}")
        except sc.ScenarioError as exc:
            print(f"{path.relative_to(root)!s:<42} {'invalid':<11} {str(exc).splitlines()[0]}")
    print(f"\n{'calibration':<42} {'mode':<11} description")
    for path in sorted((sc.SCENARIO_ROOT / "calibration").glob("*.yaml")):
        try:
            cal, _ = load_calibration(path)
            mode = "trace" if cal.trace is not None else "metrics"
            print(f"{path.relative_to(root)!s:<42} {mode:<11} {cal.description}")
        except sc.ScenarioError as exc:
            print(f"{path.relative_to(root)!s:<42} {'invalid':<11} {str(exc).splitlines()[0]}")
    print(f"\nEach runs by its name, from any folder (cosim run paper/twisting); the files are in {root}/")
    return EXIT_OK


def cmd_schema(args: argparse.Namespace) -> int:
    if args.kind == "sweep":
        print(sweep_schema.json_schema())
    elif args.kind == "calibration":
        print(calibration_schema())
    else:
        print(sc.json_schema())
    return EXIT_OK


#: What one worker of a local cluster needs: a share of a core, and about this much memory (measured:
#: about 26 MB a worker process before it loads the bench, 90-110 MB once it runs; with margin).
WORKER_BYTES = 160 * 2**20
WORKERS_PER_CORE = 4


def _available_bytes() -> int | None:
    """The memory the kernel says is available (Linux's MemAvailable), or None where unknown."""
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def max_local_workers() -> tuple[int, str]:
    """The most workers a local cluster of this machine can serve, and why: its cores and memory."""
    cores = os.cpu_count() or 1
    limit, why = WORKERS_PER_CORE * cores, f"{cores} cores ({WORKERS_PER_CORE} workers a core at most)"
    free = _available_bytes()
    if free is not None and free // WORKER_BYTES < limit:
        limit = max(1, free // WORKER_BYTES)
        why = f"{free / 2**30:.1f} GiB of memory available ({WORKER_BYTES // 2**20} MiB a worker)"
    return limit, why


def _check_dask_options(args: argparse.Namespace) -> None:
    if args.workers is not None and args.workers < 1:
        raise CliError(f"cosim {args.command}: --workers must be at least 1 (got {args.workers})")
    if args.in_process and args.scheduler:
        raise CliError(f"cosim {args.command}: give either --in-process or --scheduler, not both")
    if not args.timeout > 0:
        raise CliError(f"cosim {args.command}: --timeout must be > 0 (got {args.timeout})")
    if args.workers is not None and not args.scheduler and not args.in_process:
        limit, why = max_local_workers()
        if args.workers > limit:
            raise CliError(f"cosim {args.command}: --workers {args.workers}: a local cluster on this machine "
                           f"serves at most {limit} ({why}); for more, start workers elsewhere and give --scheduler")
    if args.scheduler:
        # deferred: Dask's distributed, about 0.25 s, loaded by the sweep and the calibration anyway
        from distributed.comm.addressing import parse_address, parse_host_port

        try:
            scheme, location = parse_address(args.scheduler)
            if scheme in ("tcp", "tls"):
                parse_host_port(location)
        except (ValueError, TypeError) as exc:
            raise CliError(f"cosim {args.command}: --scheduler {args.scheduler!r}: not a Dask scheduler address "
                           f"(tcp://host:8786): {exc}") from None


def _add_dask_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="address of a running Dask scheduler (tcp://host:8786)")
    p.add_argument("--workers", type=int, help="workers of the local cluster (default: one per core)")
    p.add_argument("--in-process", action="store_true",
                   help="run one after the other in this process (debug)")
    p.add_argument("--timeout", type=float, default=60.0, metavar="SECONDS",
                   help="how long to wait for a Dask worker able to run the bench (default: 60)")


def cmd_sweep(args: argparse.Namespace) -> int:

    from .studies.sweep import run_sweep, summary  # deferred: Dask, see the imports above

    _check_dask_options(args)
    try:
        with _output_errors("cosim sweep: --out "):
            result = run_sweep(sc.find(args.sweep), args.out, scheduler=args.scheduler, workers=args.workers,
                               in_process=args.in_process, retry_failed=args.retry_failed,
                               timeout=args.timeout)
    except BuildError as exc:
        raise CliError(f"cosim: cannot build the FMUs and C kernels: {exc}", EXIT_BUILD) from None
    print(summary(result))
    if result.unable:
        print(f"cosim sweep: {result.unable}", file=sys.stderr)
    if result.failed:
        print(f"cosim sweep: {result.failed} of {len(result.rows)} runs failed (see sweep.csv)",
              file=sys.stderr)
        return EXIT_RUN_FAILED
    return EXIT_OK


def cmd_calibrate(args: argparse.Namespace) -> int:
    from .studies.calibrate import run_calibration, summary  # deferred: Dask, see the imports above

    _check_dask_options(args)
    try:
        with _output_errors("cosim calibrate: --out "):
            result = run_calibration(sc.find(args.calibration), args.out, scheduler=args.scheduler,
                                     workers=args.workers,
                                     in_process=args.in_process, timeout=args.timeout)
    except BuildError as exc:
        raise CliError(f"cosim: cannot build the FMUs and C kernels: {exc}", EXIT_BUILD) from None
    print(summary(result))
    if not result.ok:
        print(f"cosim calibrate: {result.message}", file=sys.stderr)
        return EXIT_RUN_FAILED
    return EXIT_OK


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="cosim", description=DESCRIPTION,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    r = sub.add_parser("run", help="run one scenario (default: the paper's switching run)",
                       description="Run one scenario and write trace.csv, metrics.json, scenario.yaml and "
                                   "the paper's figures into the output folder.")
    default = sc.DEFAULT_SCENARIO.relative_to(sc.SCENARIO_ROOT.parent)
    r.add_argument("scenario", nargs="?", help="scenario YAML (a path, or a shipped one's name as `cosim list` "
                   f"shows it, from any folder) or SSP archive (.ssp) (default: {default})")
    r.add_argument("--out", help="output folder (default: results/<scenario name>)")
    r.add_argument("--duration", type=float, help="override the simulated time (s)")
    r.add_argument("--set", action="append", default=[], metavar="KEY.PATH=VALUE",
                   help="set one of the scenario's keys, as a variant file would (repeatable), e.g. "
                        "--set controller.k1=2500 --set bench.F_c=80; validated with the file")
    r.add_argument("--step", type=float,
                   help="an .ssp's communication step (s) (default: the file's, else the stepSize its FMUs agree on)")
    r.add_argument("--order", choices=("gauss-seidel", "jacobi"), help="an .ssp's stepping order (default: the file's)")
    r.add_argument("--sequence", choices=("graph", "file"),
                   help="an .ssp: the components step in the order of the connections and the FMUs' direct "
                        "dependencies (graph) or as the file lists them (file) (default: file for this project's "
                        "exports, graph for others)")
    r.add_argument("--exchange-in-initialization", action="store_true",
                   help="an .ssp: set every connected input from its source's output in initialisation mode, "
                        "before fmi2ExitInitializationMode, as libcosim does (default: only after it, as the "
                        "native run does)")
    r.add_argument("--nanosecond-grid", action="store_true",
                   help="an .ssp: communication points in whole nanoseconds, t_k = k*h_ns/1e9, each step "
                        "t_{k+1} - t_k long, as libcosim computes them (default: t_k = k*h, every step h)")
    r.add_argument("--in-process", action="store_true",
                   help="an .ssp: run its FMUs in this process, not in the supervised child process that "
                        "survives an FMU's crash or hang (for a debugger)")
    r.set_defaults(func=cmd_run)
    x = sub.add_parser("export-ssp", help="write a scenario as an SSP 1.0 archive of four FMUs",
                       description="Write the scenario's system (controller, load PID, bench, references) as an "
                                   "SSP 1.0 archive any SSP tool can run; `cosim run FILE.ssp` runs it.")
    x.add_argument("scenario", help="scenario YAML")
    x.add_argument("--out", required=True, metavar="FILE.ssp", help="the archive to write")
    x.add_argument("--set", action="append", default=[], metavar="KEY.PATH=VALUE",
                   help="set one of the scenario's keys, as a variant file would (repeatable), e.g. "
                        "--set controller.k1=2500 --set bench.F_c=80; validated with the file")
    x.add_argument("--component-order", metavar="A,B,C,D",
                   help="the components' order in the file (default: controller,load_pid,bench,reference, the "
                        "one that reproduces the native run; bench,controller,load_pid,reference steps as "
                        "libcosim does under --order jacobi)")
    x.add_argument("--integer-enumerations", action="store_true",
                   help="declare the FMUs' Enumeration parameters (the law type, the sensing chain) as Integers "
                        "in the archive's copies, for libcosim, which ignores Enumeration variables and their "
                        "bindings (the binary is unchanged)")
    x.add_argument("--fmi", type=int, choices=(2, 3), default=2,
                   help="the FMI version of the archived FMUs (default 2; 3: the FMI 3.0 archives of build/fmus/fmi3)")
    x.set_defaults(func=cmd_export_ssp)
    t = sub.add_parser("table", help="the paper's Table I from the four paper scenarios",
                       description="Run the four paper scenarios and write Table I (Markdown and CSV) beside "
                                   "the paper's numbers, with docs/model.md §8's acceptance bands.")
    t.add_argument("--scenarios", default=str(sc.SCENARIO_ROOT / "paper"), help="folder of the paper scenarios")
    t.add_argument("--nominal", action="store_true", help="use the nominal-bench variants")
    t.add_argument("--out", default="results/table", help="output folder (default: results/table)")
    t.add_argument("--duration", type=float, help="override the simulated time (s), for a quick look")
    t.add_argument("--set", action="append", default=[], metavar="KEY.PATH=VALUE",
                   help="set a key of each of the four scenarios, as a variant file would (repeatable), e.g. "
                        "--set controller.k1=2500 --set bench.F_c=80; validated with the file")
    t.add_argument("--keep-traces", action="store_true",
                   help="write each run's trace too (about 100 MB of CSV per 60 s run; off: metrics and figures)")
    t.set_defaults(func=cmd_table)
    b = sub.add_parser("build-fmu", help="build the bench, PID, controller and reference FMUs (cached in build/fmus)",
                       description="Build the four FMUs into the cache build/fmus (again only when their sources "
                                   "changed, or with --force) and print where they are.")
    b.add_argument("--force", action="store_true", help="rebuild the FMUs even if the cached ones are current")
    b.add_argument("--out", metavar="DIR", help="also copy the FMUs into DIR (made if missing; FMI 3.0 into DIR/fmi3)")
    b.add_argument("--fmi", choices=("2", "3", "both"), default="both",
                   help="which archives: FMI 2.0 (build/fmus), FMI 3.0 (build/fmus/fmi3) or both (the default)")
    b.set_defaults(func=cmd_build)
    v = sub.add_parser("validate", help="check a scenario, sweep or calibration YAML, or an FMU's model description",
                       description="Check a scenario, sweep or calibration file (every problem, one a line) "
                                   "or an FMU's model description (with FMPy), without running anything.")
    v.add_argument("file", help="a scenario, sweep or calibration .yaml, or an .fmu")
    v.set_defaults(func=cmd_validate)
    sub.add_parser("list", help="list the shipped scenarios, sweeps and calibrations").set_defaults(func=cmd_list)
    s = sub.add_parser("schema", help="print the JSON schema of scenario (or sweep, or calibration) files")
    s.add_argument("kind", nargs="?", choices=("scenario", "sweep", "calibration"), default="scenario",
                   help="which files (default: scenario)")
    s.set_defaults(func=cmd_schema)
    w = sub.add_parser("sweep", help="many runs (a grid or a Monte Carlo) on Dask",
                       description="Run a sweep file on a local Dask cluster (one worker per core), "
                                   "an existing scheduler or in this process; write runs/<hash>/, "
                                   "sweep.csv, pareto.png and spread.png. Runs already done are skipped.")
    w.add_argument("sweep", help="sweep YAML, e.g. scenarios/sweeps/robustness.yaml")
    w.add_argument("--out", help="output folder (default: results/sweeps/<sweep name>)")
    _add_dask_options(w)
    w.add_argument("--retry-failed", action="store_true", help="rerun the runs that failed before")
    w.set_defaults(func=cmd_sweep)
    c = sub.add_parser("calibrate", help="fit the bench to a measured trace or to target metrics",
                       description="Identify bench values from a measured trace (output error, open loop on "
                                   "the measured commands) or from target metrics of scenarios; write "
                                   "calibration.json, calibrated.yaml, fit.png and convergence.png. "
                                   "Evaluations already done are reused. See docs/calibration.md.")
    c.add_argument("calibration", help="calibration YAML, e.g. scenarios/calibration/synthetic.yaml")
    c.add_argument("--out", help="output folder (default: results/calibrations/<name>)")
    _add_dask_options(c)
    c.set_defaults(func=cmd_calibrate)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    p = parser()
    args = p.parse_args(argv)
    if args.command is None:
        p.print_help()
        return EXIT_BAD_INPUT
    if getattr(args, "out", None) == "":  # not the default folder: an empty name is no folder at all
        print(f"cosim {args.command}: --out: an empty path names no folder", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        with _signals_alike():
            return args.func(args)
    except sc.ScenarioError as exc:
        print(_each_line("cosim: ", str(exc)), file=sys.stderr)
        return EXIT_BAD_INPUT
    except CliError as exc:
        print(str(exc), file=sys.stderr)
        return exc.code
    except KeyboardInterrupt as exc:
        signum = getattr(exc, "signum", signal.SIGINT)
        print(f"cosim: interrupted by {signal.Signals(signum).name}", file=sys.stderr)
        return 128 + signum
    except BrokenPipeError:  # `cosim list | head`: the reader left; say nothing more
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
