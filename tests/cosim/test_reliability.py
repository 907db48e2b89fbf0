"""A run under faults: signals at any moment, a full disk, two runs in one folder, a killed run,
output folders that cannot be written, the FMUs' warnings and errors, a diverging command, and
the trace's two formats.

Signals, the full disk and SIGKILL are sent to ``python -m cosim`` in a subprocess. A signal at a
given moment uses the test hook ``COSIM_TEST_HOLD=<point>`` (cosim.execution.signals.hold_for_test): the
process says ``cosim: test hold at <point>`` on stderr and waits there for the signal. The full
disk and the read-only disk are small tmpfs mounted in a mount namespace of their own
(``unshare -m``, as root), skipped with the reason where that is not allowed.
"""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from controller.base import Controller, ControlOutput
from cosim import cli
from cosim import scenario as sc
from cosim.execution.recorder import TRACE_COLUMNS
from cosim.execution.run import LOCK_NAME, OutputError, run_scenario
from cosim.execution.slaves import DOMAIN_PREFIX, VALIDITY_PREFIX, PythonSlave, SlaveLog

from .mock import CountingPID, PDController, mock_bench

ROOT = Path(__file__).resolve().parents[2]
SWITCHING = sc.SCENARIO_ROOT / "paper" / "switching.yaml"


# ------------------------------------------------------------------------------------------
# Helpers
# ------------------------------------------------------------------------------------------


def scenario_file(folder: Path, name: str = "quick", **keys: str) -> Path:
    """A scenario extending the paper's switching run, ``keys`` given as YAML text."""
    body = {"duration": "1.0", "output": "{plots: false}", **keys}
    path = folder / f"{name}.yaml"
    path.write_text(f"name: {name}\nextends: {SWITCHING}\n" + "".join(f"{k}: {v}\n" for k, v in body.items()))
    return path


def ignore_sigint() -> None:
    """As a non-interactive shell starts a job with ``&``: SIGINT ignored, inherited by the child."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def start(args: list[str], tmp_path: Path, hold: str | None = None,
          sigint_ignored: bool = False, env: dict[str, str] | None = None) -> tuple[subprocess.Popen, Path]:
    """``python -m cosim args`` in the background, stderr into a file (returned) and stdout into
    the same name with ``.out``; ``sigint_ignored``: started with SIGINT ignored; ``env``: added
    to the environment."""
    err = tmp_path / f"stderr-{time.monotonic_ns()}.txt"
    env = {**os.environ, **(env or {})}
    env.pop("COSIM_TEST_HOLD", None)
    if hold:
        env["COSIM_TEST_HOLD"] = hold
    with err.open("w") as f, err.with_suffix(".out").open("w") as o:
        proc = subprocess.Popen([sys.executable, "-m", "cosim", *args], stdout=o, stderr=f, env=env, cwd=ROOT,
                                preexec_fn=ignore_sigint if sigint_ignored else None)
    return proc, err


def wait_until(condition, timeout: float = 120.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.02)


def cosim_lines(err: Path) -> list[str]:
    """stderr without the build's lines (the first run of a fresh checkout compiles)."""
    return [line for line in err.read_text().splitlines() if " (once: it is cached)" not in line]


def trace_rows(path: Path) -> list[list[str]]:
    """The trace's rows after its header, each checked to be whole (every column a number)."""
    with path.open(newline="") as f:
        rows = list(csv.reader(f))
    assert tuple(rows[0]) == TRACE_COLUMNS
    for row in rows[1:]:
        assert len(row) == len(TRACE_COLUMNS), row
        assert all(math.isfinite(float(x)) or x == "nan" for x in row)  # float() refuses a number cut short
    return rows[1:]


def assert_consistent(out: Path, status: str) -> dict:
    """The folder holds a trace of whole rows and metrics.json with ``status`` and ``steps`` equal
    to its rows; no temporary file, no lock file."""
    leftovers = [p.name for p in out.iterdir() if p.name.startswith(".")]
    assert leftovers == [], leftovers
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == status, metrics
    assert len(trace_rows(out / "trace.csv")) == metrics["steps"]
    return metrics


def namespace_with_tmpfs() -> None:
    """Skip unless this process may mount a tmpfs in a mount namespace of its own."""
    if shutil.which("unshare") is None:
        pytest.skip("no unshare(1) here to mount a small file system")
    probe = subprocess.run(["unshare", "-m", "sh", "-c", "mount -t tmpfs -o size=1m tmpfs /mnt"],
                           capture_output=True, text=True)
    if probe.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs in a mount namespace here: {probe.stderr.strip()}")


def in_namespace(script: str, mount: Path, options: str, tmp_path: Path) -> subprocess.CompletedProcess:
    """Run the shell ``script`` with a tmpfs (``options``) mounted on ``mount``, in a namespace of
    its own: the mount vanishes with it."""
    mount.mkdir(exist_ok=True)
    env = {**os.environ}
    env.pop("COSIM_TEST_HOLD", None)
    return subprocess.run(["unshare", "-m", "sh", "-c", f"mount -t tmpfs -o {options} tmpfs {mount} && {script}"],
                          capture_output=True, text=True, cwd=ROOT, env=env, timeout=600)


# ------------------------------------------------------------------------------------------
# Signals
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_while_importing_says_one_line_and_writes_nothing(tmp_path, sig):
    out = tmp_path / "run"
    proc, err = start(["run", "--out", str(out)], tmp_path, hold="import")
    wait_until(lambda: "test hold at import" in err.read_text())
    proc.send_signal(sig)
    assert proc.wait(timeout=60) == 128 + sig
    assert cosim_lines(err) == ["cosim: test hold at import",
                                f"cosim: interrupted by {signal.Signals(sig).name} while starting"]
    assert not out.exists()


@pytest.mark.fmu
@pytest.mark.parametrize(
    ("point", "sig", "steps", "stopped_while"),
    [
        ("setup", signal.SIGTERM, 0, "stepping"),
        ("loop", signal.SIGINT, None, "stepping"),
        ("loop", signal.SIGTERM, None, "stepping"),
        ("trace", signal.SIGINT, 5000, "writing the trace"),
        ("figures", signal.SIGTERM, 5000, "drawing the figures"),
    ],
)
def test_a_signal_at_any_moment_leaves_whole_rows_and_says_what_happened(tmp_path, point, sig, steps,
                                                                         stopped_while):
    out = tmp_path / "run"
    duration, plots = ("60", "false") if point == "loop" else ("1.0", "true")
    path = scenario_file(tmp_path, duration=duration, output=f"{{plots: {plots}}}")
    proc, err = start(["run", str(path), "--out", str(out)], tmp_path, hold=None if point == "loop" else point)
    if point == "loop":  # some chunks of the trace are written: the loop is running
        wait_until(lambda: any(p.stat().st_size > 100_000 for p in out.glob(".trace.csv.*.part")))
    else:
        wait_until(lambda: f"test hold at {point}" in err.read_text())
    proc.send_signal(sig)
    assert proc.wait(timeout=120) == 128 + sig, err.read_text()
    stdout = err.with_suffix(".out").read_text()
    name = signal.Signals(sig).name
    lines = [line for line in cosim_lines(err) if "test hold" not in line]
    assert len(lines) == 1 and lines[0].startswith(f"cosim: quick: interrupted: interrupted by {name}"), lines
    metrics = assert_consistent(out, "interrupted")
    assert metrics["stopped_while"] == stopped_while
    if steps is None:
        assert 0 < metrics["steps"] < 300_000
        assert f"after {metrics['steps']} of 300000 steps" in metrics["error"]
    else:
        assert metrics["steps"] == steps
    if steps == 5000:  # the loop had finished: the summary must not say it was cut short
        assert "after 5000 of 5000 steps" not in stdout + metrics["error"]
        assert f"interrupted while {stopped_while}" in stdout
    assert not list(out.glob("*.png")) or point == "figures"


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_while_a_sweep_starts_leaves_no_folder_of_the_fork_server(tmp_path, sig):
    """A local sweep starts the fork server its workers will come from (cosim.studies.prefork),
    which listens on a socket in a folder of the temporary space; a signal while the modules load
    ends the command by ``os._exit``, past multiprocessing's own clean-up: the command removes it."""
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    proc, err = start(["sweep", str(ROOT / "scenarios" / "sweeps" / "eps-bands.yaml"), "--workers", "2",
                       "--out", str(tmp_path / "out")], tmp_path, hold="import", env={"TMPDIR": str(scratch)})
    wait_until(lambda: "test hold at import" in err.read_text())
    assert list(scratch.glob("pymp-*")), "the fork server did not start"
    proc.send_signal(sig)
    assert proc.wait(timeout=60) == 128 + sig
    assert cosim_lines(err) == ["cosim: test hold at import",
                                f"cosim: interrupted by {signal.Signals(sig).name} while starting"]
    assert list(scratch.iterdir()) == []


def still_running_after_sigint(proc: subprocess.Popen) -> bool:
    proc.send_signal(signal.SIGINT)
    time.sleep(1.0)  # time enough for a handler to stop it
    return proc.poll() is None


def test_a_process_started_with_sigint_ignored_keeps_ignoring_it_while_starting(tmp_path):
    out = tmp_path / "run"
    proc, err = start(["run", "--out", str(out)], tmp_path, hold="import", sigint_ignored=True)
    wait_until(lambda: "test hold at import" in err.read_text())
    assert still_running_after_sigint(proc)
    proc.send_signal(signal.SIGTERM)  # SIGTERM, not ignored, still stops it
    assert proc.wait(timeout=60) == 128 + signal.SIGTERM
    assert cosim_lines(err) == ["cosim: test hold at import", "cosim: interrupted by SIGTERM while starting"]


@pytest.mark.fmu
def test_a_run_started_with_sigint_ignored_keeps_ignoring_it_while_it_runs(tmp_path):
    out = tmp_path / "run"
    path = scenario_file(tmp_path, duration="0.2")
    proc, err = start(["run", str(path), "--out", str(out)], tmp_path, hold="setup", sigint_ignored=True)
    wait_until(lambda: "test hold at setup" in err.read_text())
    assert still_running_after_sigint(proc)
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=120) == 128 + signal.SIGTERM
    # the run notes the first signal it handles: SIGTERM, the SIGINT never reached it
    assert assert_consistent(out, "interrupted")["error"] == "interrupted by SIGTERM before the first step"


def test_the_cli_and_the_run_leave_an_ignored_sigint_ignored():
    from cosim.execution.signals import StopSignals

    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with cli._signals_alike():
            assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
            assert signal.getsignal(signal.SIGTERM) is cli._raise_stopped
            with StopSignals() as stop:
                assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
                assert signal.getsignal(signal.SIGTERM) == stop._note
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, previous)


# ------------------------------------------------------------------------------------------
# A full disk
# ------------------------------------------------------------------------------------------


@pytest.mark.fmu
@pytest.mark.fmu
def test_a_calibration_on_a_full_disk_is_one_line_and_leaves_no_temporary_file(tmp_path):
    namespace_with_tmpfs()
    shipped = sc.SCENARIO_ROOT / "calibration"
    calibration = tmp_path / "cal.yaml"  # one evaluation: its 31 kB of residuals fill the disk
    calibration.write_text((shipped / "synthetic.yaml").read_text()
                           .replace("trace: synthetic.csv", f"trace: {shipped / 'synthetic.csv'}")
                           .replace("evaluations: 400", "evaluations: 1"))
    mount = tmp_path / "disk"
    script = (f"{sys.executable} -m cosim calibrate {calibration} --out {mount}/cal --in-process "
              f"2> {tmp_path}/err; echo $? > {tmp_path}/rc; ls -A {mount}/cal/evaluations > {tmp_path}/left")
    proc = in_namespace(script, mount, "size=100k", tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "rc").read_text().strip() == "1"
    [line] = cosim_lines(tmp_path / "err")
    assert line.startswith(f"cosim calibrate: --out {mount}/cal/evaluations: cannot save an evaluation: "), line
    assert (tmp_path / "left").read_text() == ""


@pytest.mark.slow
def test_a_full_disk_leaves_whole_rows_and_metrics_in_a_new_and_in_an_earlier_runs_folder(tmp_path):
    namespace_with_tmpfs()
    mount, kept = tmp_path / "disk", tmp_path / "kept"
    cosim = f"{sys.executable} -m cosim run"
    kept.mkdir()
    script = (  # the earlier run is whole, with its figures; the second one into its folder fills the disk
        f"{cosim} --out {mount}/new > {tmp_path}/new.out 2> {tmp_path}/new.err; echo $? > {tmp_path}/new.rc; "
        f"mv {mount}/new {kept}/new && {cosim} --duration 1 --out {mount}/earlier > /dev/null 2>&1 && "
        f"{cosim} --out {mount}/earlier > {tmp_path}/earlier.out 2> {tmp_path}/earlier.err; "
        f"echo $? > {tmp_path}/earlier.rc; cp -a {mount}/earlier {kept}/earlier"
    )
    proc = in_namespace(script, mount, "size=8m", tmp_path)
    assert proc.returncode == 0, proc.stderr
    for case in ("new", "earlier"):
        assert (tmp_path / f"{case}.rc").read_text().strip() == "1"
        lines = cosim_lines(tmp_path / f"{case}.err")
        assert len(lines) == 1 and "No space left on device" in lines[0], lines
        assert "Traceback" not in (tmp_path / f"{case}.err").read_text()
        metrics = assert_consistent(kept / case, "failed")
        assert "writing the trace failed: No space left on device" in metrics["error"]
        assert metrics["stopped_while"] == "writing the trace"
        assert 10_000 <= metrics["steps"] < 300_000  # 8 MB: about 4 s of the 60 s at every step
        assert math.isfinite(metrics["energy"]) and metrics["energy"] > 0
        assert not list((kept / case).glob("*.png"))


# ------------------------------------------------------------------------------------------
# One folder, one run
# ------------------------------------------------------------------------------------------


@pytest.mark.fmu
def test_a_second_run_into_a_folder_in_use_is_refused_in_one_line(tmp_path):
    out = tmp_path / "run"
    first, err = start(["run", str(scenario_file(tmp_path)), "--out", str(out)], tmp_path, hold="setup")
    wait_until(lambda: "test hold at setup" in err.read_text())
    second = subprocess.run([sys.executable, "-m", "cosim", "run", str(scenario_file(tmp_path)), "--out", str(out)],
                            capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert second.returncode == 1
    lines = cosim_lines_text(second.stderr)
    assert len(lines) == 1 and "another run is writing into this folder" in lines[0], lines
    with pytest.raises(OutputError, match="another run is writing into this folder"):  # the API refuses too
        run_scenario(sc.load(scenario_file(tmp_path)), out)
    first.send_signal(signal.SIGINT)
    assert first.wait(timeout=120) == 130
    assert_consistent(out, "interrupted")  # the first run's results, untouched by the others
    run_scenario(sc.load(scenario_file(tmp_path, duration="0.2")), out)  # the folder is free again
    assert_consistent(out, "ok")


def cosim_lines_text(text: str) -> list[str]:
    return [line for line in text.splitlines() if " (once: it is cached)" not in line]


def test_two_runs_in_one_process_into_one_folder_exclude_each_other(tmp_path):
    from cosim.execution.folder import RunFolder

    with RunFolder(tmp_path), pytest.raises(OutputError, match="one folder, one run"):
        # flock locks an open file: a second open of the lock file conflicts, in one process too
        run_scenario(sc.from_data({"name": "m", "duration": 0.01, "step": 1e-3}), tmp_path,
                     slaves=(mock_bench(), CountingPID()), controller=PDController(1e-3))
    assert not (tmp_path / LOCK_NAME).exists()


@pytest.mark.fmu
def test_the_temporary_trace_of_a_killed_run_is_removed_by_the_next_run(tmp_path):
    out = tmp_path / "run"
    proc, _ = start(["run", str(scenario_file(tmp_path, duration="60")), "--out", str(out)], tmp_path)
    wait_until(lambda: any(p.stat().st_size > 100_000 for p in out.glob(".trace.csv.*.part")))
    proc.kill()
    proc.wait(timeout=60)
    assert list(out.glob(".trace.csv.*.part"))
    assert json.loads((out / "metrics.json").read_text())["status"] == "running"  # not an earlier "ok"
    rerun = subprocess.run([sys.executable, "-m", "cosim", "run", str(scenario_file(tmp_path, duration="0.2")),
                            "--out", str(out)], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert rerun.returncode == 0, rerun.stderr  # the killed run's lock went with it
    assert_consistent(out, "ok")


def test_temporary_names_are_unique_and_results_replace_in_one_step(tmp_path):
    from cosim.execution.files import replacing

    target = tmp_path / "fig.png"
    with replacing(target) as a, replacing(target) as b:
        assert a != b and a.name.startswith(".fig.png.") and a.suffix == ".part"
        a.write_text("a")
        b.write_text("b")
    assert target.read_text() in ("a", "b") and not list(tmp_path.glob(".*"))
    with pytest.raises(RuntimeError), replacing(target) as c:
        c.write_text("half")
        raise RuntimeError
    assert target.read_text() in ("a", "b") and not list(tmp_path.glob(".*"))


def test_atomic_write_makes_an_ordinary_file_whole_or_leaves_the_old_one(tmp_path, monkeypatch):
    import errno

    from cosim.execution import files

    target = tmp_path / "metrics.json"
    files.atomic_write(target, "caf\u00e9\n")
    assert target.read_bytes() == "caf\u00e9\n".encode()
    umask = os.umask(0)
    os.umask(umask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~umask  # as any result file, not mkstemp's 0600
    with pytest.raises(TypeError, match="takes str or bytes, not int"):
        files.atomic_write(target, 5)
    import types

    def short(fd, data):  # a write that takes at most 4 KiB a call, as a pipe or a signal may cut it
        return os.write(fd, bytes(data[:4096]))

    # files.os only (not the os module of the whole process, where other threads may write)
    monkeypatch.setattr(files, "os", types.SimpleNamespace(**{**vars(os), "write": short}))
    big = bytes(range(256)) * 1200  # 300 kB, 74 short writes
    files.atomic_write(target, big)
    assert target.read_bytes() == big

    def full(fd, data):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(files, "os", types.SimpleNamespace(**{**vars(os), "write": full}))
    with pytest.raises(OSError, match="No space left"):
        files.atomic_write(target, b"new")
    assert target.read_bytes() == big and not list(tmp_path.glob(".*"))  # the old file, no temporary


# ------------------------------------------------------------------------------------------
# Output folders that cannot be written
# ------------------------------------------------------------------------------------------


def test_out_naming_a_file_or_under_a_file_is_one_line_before_any_run(tmp_path, capsys):
    a_file = tmp_path / "taken"
    a_file.write_text("not a folder")
    for out, expect in ((a_file, "is a file"), (a_file / "run", f"{a_file} is a file")):
        assert cli.main(["run", "--out", str(out)]) == 1
        assert capsys.readouterr().err.splitlines() == [f"cosim: --out {out}: {expect}, not a folder"]
    assert cli.main(["table", "--out", str(a_file / "table")]) == 1
    assert len(capsys.readouterr().err.splitlines()) == 1
    calibration, cal_out = sc.SCENARIO_ROOT / "calibration" / "synthetic.yaml", a_file / "cal"
    assert cli.main(["calibrate", str(calibration), "--out", str(cal_out), "--in-process"]) == 1
    expect = f"cosim calibrate: --out {cal_out}: {a_file} is a file, not a folder"
    assert capsys.readouterr().err.splitlines() == [expect]
    assert a_file.read_text() == "not a folder"


def test_read_only_out_for_a_run_a_table_and_a_sweep_is_one_line_before_any_run(tmp_path):
    namespace_with_tmpfs()
    mount = tmp_path / "ro"
    sweep = tmp_path / "sweep.yaml"
    sweep.write_text(f"name: small\nbase: {SWITCHING}\noverrides:\n  duration: 0.2\ngrid:\n"
                     "  controller.eps_s: [0.01, 0.02]\n")
    cosim = f"{sys.executable} -m cosim"
    commands = {"run": f"run --out {mount}/run", "table": f"table --out {mount}/table",
                "sweep": f"sweep {sweep} --out {mount}/sweep --in-process", "here": f"run --out {mount}"}
    script = "; ".join(f"{cosim} {c} > {tmp_path}/{k}.out 2> {tmp_path}/{k}.err; echo $? > {tmp_path}/{k}.rc"
                       for k, c in commands.items())
    proc = in_namespace(script, mount, "ro,size=1m", tmp_path)
    assert proc.returncode == 0, proc.stderr
    for key in commands:
        assert (tmp_path / f"{key}.rc").read_text().strip() == "1", key
        lines = cosim_lines(tmp_path / f"{key}.err")
        assert len(lines) == 1 and "Read-only file system" in lines[0], (key, lines)
        assert (tmp_path / f"{key}.out").read_text() == ""  # nothing ran


# ------------------------------------------------------------------------------------------
# The FMUs' messages: warnings listed, errors and (if asked) leaving the domain fail the run
# ------------------------------------------------------------------------------------------


class LoggingBench(PythonSlave):
    """The mock bench logging as the bench FMU does: a domain warning each step past ``y_warn``,
    a validity error (status fmi2Error) past ``y_error``."""

    def __init__(self, y_warn: float = 1e-4, y_error: float = float("inf")) -> None:
        base = mock_bench()
        super().__init__(base.name, base.inputs, base.outputs, base._x0, base._f, base._g)
        self.log = SlaveLog(self.name)
        self.y_warn, self.y_error = y_warn, y_error

    def do_step(self, t, h):
        super().do_step(t, h)
        y = self.x[0]
        if y > self.y_error:
            self.log.add(3, f"{VALIDITY_PREFIX}y = {y:.6g} m above {self.y_error} m at t = {t + h:.6g} s "
                            "(docs/model.md §2.2)")
        elif y > self.y_warn:
            self.log.add(1, f"{DOMAIN_PREFIX}y = {y:.6g} m above {self.y_warn} m at t = {t + h:.6g} s "
                            "(docs/model.md §2.2)")


def logging_run(tmp_path, bench: LoggingBench, **master):
    scen = sc.from_data({"name": "mock", "duration": 0.5, "step": 1e-3, "output": {"plots": False},
                         "reference": {"kind": "sine", "amplitude": 0.01, "frequency": 1.0}, "master": master})
    return run_scenario(scen, tmp_path, slaves=(bench, CountingPID()), controller=PDController(scen.step))


def test_fmu_warnings_are_listed_once_with_their_time_and_slave(tmp_path):
    result = logging_run(tmp_path, LoggingBench())
    assert result.status == "ok"
    (warning,) = json.loads((tmp_path / "metrics.json").read_text())["warnings"]
    assert warning["slave"] == "bench" and warning["status"] == "warning"
    assert warning["message"].startswith(f"{DOMAIN_PREFIX}y = ")
    assert warning["count"] > 1  # logged at many steps, listed once with the first time
    first = result.trace["time"][result.trace["y"] > 1e-4][0]
    assert warning["time"] == pytest.approx(first)  # the end of the step that left, as the FMU says


def test_a_validity_error_fails_the_run_with_the_fmus_message_and_keeps_the_trace(tmp_path):
    result = logging_run(tmp_path, LoggingBench(y_error=2e-4))
    assert result.status == "failed"
    assert result.error.startswith(f"bench: {VALIDITY_PREFIX}y = ")
    metrics = assert_consistent(tmp_path, "failed")
    assert metrics["error"] == result.error
    # stopped by the step from the last row: it left y <= 2e-4 m at its start, above at its end
    assert metrics["steps"] < 500 and result.trace["y"].max() <= 2e-4
    assert [w["status"] for w in metrics["warnings"]] == ["warning", "error"]


def test_on_out_of_domain_fail_stops_the_run_at_the_domain_warning(tmp_path):
    warned = logging_run(tmp_path / "warn", LoggingBench())
    result = logging_run(tmp_path / "fail", LoggingBench(), on_out_of_domain="fail")
    assert result.status == "failed"
    assert result.error.startswith(f"bench: {DOMAIN_PREFIX}") and "on_out_of_domain: fail" in result.error
    steps = assert_consistent(tmp_path / "fail", "failed")["steps"]
    # the first row beyond the bound is at t_j: the step from t_{j-1} left the domain, the last one run
    assert steps == int(np.argmax(warned.trace["y"] > 1e-4)) > 0


def test_on_out_of_domain_takes_warn_or_fail_only():
    with pytest.raises(sc.ScenarioError, match=r"master\.on_out_of_domain"):
        sc.from_data({"name": "x", "master": {"on_out_of_domain": "ignore"}})


def domain_leaving_bench(**over) -> sc.Scenario:
    """The paper's run started at the end stop at 1 m/s: |y| passes 0.072 m, the domain's bound."""
    data = sc.load(SWITCHING).resolved()
    data.update({"duration": 0.2, "output": {"plots": False, "trace": False}})
    data["bench"] = {**data["bench"], "y_start": 0.0719, "v_start": 1.0}
    data["master"] = {**data["master"], **over}
    return sc.from_data(data)


@pytest.mark.fmu
@pytest.mark.parametrize("path", ["kernel+compiled", "kernel+python", "fmpy"])
def test_the_bench_fmus_warning_reaches_metrics_from_the_c_kernel_and_fmpy(tmp_path, path):
    # the FMU logs from inside fmi2DoStep, called by the C kernel (a chunk at a time, or a step at
    # a time around a Python controller) or by FMPy: the callback must fire on every path
    from cosim.execution.run import default_slaves
    from cosim.execution.slaves import FMUSlave

    scen = domain_leaving_bench(compiled_controller=path == "kernel+compiled")
    slaves = default_slaves(scen, slave_class=FMUSlave) if path == "fmpy" else None
    result = run_scenario(scen, tmp_path, slaves=slaves)
    assert result.status == "ok", result.error
    warnings = json.loads((tmp_path / "metrics.json").read_text())["warnings"]
    assert {(w["slave"], w["status"]) for w in warnings} == {("bench", "warning")}


@pytest.mark.fmu
def test_the_bench_fmu_says_operating_domain_left_with_its_time_and_can_fail_the_run(tmp_path):
    # Written against the bench FMU's message prefixes (docs/model.md §2.2): passes once the FMU
    # logs "operating domain left: ... at t = <time> s (docs/model.md §2.2)".
    result = run_scenario(domain_leaving_bench(), tmp_path / "warn")
    assert result.status == "ok"
    domain = [w for w in result.metrics["warnings"] if w["message"].startswith(DOMAIN_PREFIX)]
    assert domain and all(w["message"].endswith("(docs/model.md §2.2)") for w in domain)
    first = min(w["time"] for w in domain)
    assert 0 < first <= 0.2
    failed = run_scenario(domain_leaving_bench(on_out_of_domain="fail"), tmp_path / "fail")
    assert failed.status == "failed" and failed.error.startswith(f"bench: {DOMAIN_PREFIX}")
    assert abs(failed.metrics["steps"] - first / 2e-4) <= 1  # stopped at the step that left


@pytest.mark.fmu
def test_cosim_run_prints_the_fmus_warnings_one_line_each(tmp_path):
    data = domain_leaving_bench().resolved()
    path = tmp_path / "leaving.yaml"
    path.write_text(sc.yaml.safe_dump({**data, "name": "leaving"}))
    proc = subprocess.run([sys.executable, "-m", "cosim", "run", str(path), "--out", str(tmp_path / "run")],
                          capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert proc.returncode == 0, proc.stderr
    lines = cosim_lines_text(proc.stderr)
    assert lines and all(line.startswith("cosim: leaving: bench: warning: ") for line in lines), lines


def test_cosim_run_caps_the_warnings_it_prints(capsys):
    warnings = [{"slave": "bench", "status": "warning", "message": f"m{i}", "time": None, "count": 1}
                for i in range(25)]
    error = {"slave": "bench", "status": "error", "message": "model validity left: v", "time": 1.0, "count": 1}
    result = type("R", (), {"metrics": {"warnings": [error, *warnings], "error": "bench: model validity left: v"},
                            "out_dir": Path("out"), "scenario": type("S", (), {"name": "s"})})
    cli._print_warnings(result)
    err = capsys.readouterr().err.splitlines()
    assert err[0] == "cosim: s: bench: warning: m0"  # the failure's own message is its failure line
    assert len(err) == cli.MAX_WARNINGS_SHOWN + 1 and err[-1] == "cosim: s: 15 more FMU messages in out/metrics.json"


# ------------------------------------------------------------------------------------------
# A diverging command
# ------------------------------------------------------------------------------------------


class Huge(Controller):
    """A controller whose command is 1e300 V."""

    def __init__(self, Ts: float) -> None:
        self.Ts = Ts

    def reset(self) -> None:
        pass

    def step(self, t, measured, reference) -> ControlOutput:
        return ControlOutput(1e300)


def saturating_bench() -> PythonSlave:
    """The mock bench, its command clipped to +-10 V, as the bench's servodistributor is."""
    base = mock_bench()
    return PythonSlave(base.name, base.inputs, base.outputs, base._x0,
                       lambda x, u, p: base._f(x, [max(-10.0, min(10.0, u[0])), u[1]], p), base._g)


def test_non_finite_metrics_fail_the_run_without_a_numpy_warning(tmp_path):
    scen = sc.from_data({"name": "huge", "duration": 0.05, "step": 1e-3, "output": {"plots": False}})
    result = run_scenario(scen, tmp_path, slaves=(saturating_bench(), CountingPID()), controller=Huge(1e-3))
    assert result.status == "failed"  # pytest turns a numpy RuntimeWarning into an error
    assert result.error.startswith("non-finite metrics: energy = inf")
    metrics = assert_consistent(tmp_path, "failed")
    assert metrics["energy"] is None and metrics["error"] == result.error


@pytest.mark.fmu
def test_cosim_run_of_a_controller_returning_1e300_fails_in_one_line(tmp_path):
    data = {**sc.load(SWITCHING).resolved(), "name": "quick", "duration": 0.1, "output": {"plots": False},
            "controller": {"type": "tests.cosim.test_reliability:Huge"}}
    del data["sensing"]  # Huge takes no sensing chain
    path = tmp_path / "quick.yaml"
    path.write_text(sc.yaml.safe_dump(data))
    proc = subprocess.run([sys.executable, "-W", "default", "-m", "cosim", "run", str(path), "--out",
                           str(tmp_path / "run")], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert proc.returncode == 1
    lines = cosim_lines_text(proc.stderr)
    assert len(lines) == 1 and lines[0].startswith("cosim: quick: failed: "), lines
    assert json.loads((tmp_path / "run" / "metrics.json").read_text())["status"] == "failed"


# ------------------------------------------------------------------------------------------
# A user controller that raises or returns the wrong thing
# ------------------------------------------------------------------------------------------


class Faulty(Controller):
    """A user controller that commands 0 V and, at step ``at``, raises or returns something other
    than a ControlOutput of numbers (``how``). It takes the scenario's sensing chain and ignores it."""

    def __init__(self, Ts: float, at: int = 0, how: str = "raise", sensing=None) -> None:
        self.Ts, self.at, self.how, self.k = Ts, at, how, 0

    def reset(self) -> None:
        if self.how == "reset":
            raise OSError("calibration table missing")
        self.k = 0

    def step(self, t, measured, reference):
        k, self.k = self.k, self.k + 1
        if k < self.at:
            return ControlOutput(0.0)
        return {"raise": lambda: ControlOutput(1.0 / 0.0), "float": lambda: 0.0,
                "u": lambda: ControlOutput("0.5"), "sigma": lambda: ControlOutput(0.0, sigma=[1.0])}[self.how]()


FAULTS = {
    "raise": "ZeroDivisionError: float division by zero",
    "float": "TypeError: step() returned float, not ControlOutput",
    "u": "TypeError: step() returned u = '0.5', not a number",
    "sigma": "TypeError: step() returned sigma = [1.0], not a number",
}


@pytest.mark.parametrize("how", FAULTS)
def test_a_controller_failing_names_itself_and_the_time_and_keeps_the_steps_before(tmp_path, how):
    """The Python master (mock slaves); the C kernel's path is the subprocess test below."""
    scen = sc.from_data({"name": "faulty", "duration": 0.05, "step": 1e-3, "output": {"plots": False}})
    out = tmp_path / "run"
    result = run_scenario(scen, out, slaves=(mock_bench(), CountingPID()), controller=Faulty(1e-3, 17, how))
    assert result.error == f"controller tests.cosim.test_reliability:Faulty at t = 0.017 s: {FAULTS[how]}"
    metrics = assert_consistent(out, "failed")
    assert metrics["error"] == result.error and metrics["steps"] == 17


def test_a_controller_whose_reset_raises_fails_the_run_before_any_step(tmp_path):
    scen = sc.from_data({"name": "faulty", "duration": 0.05, "step": 1e-3, "output": {"plots": False}})
    result = run_scenario(scen, tmp_path, slaves=(mock_bench(), CountingPID()), controller=Faulty(1e-3, 0, "reset"))
    assert result.error == ("controller tests.cosim.test_reliability:Faulty in reset(): "
                            "OSError: calibration table missing")
    assert assert_consistent(tmp_path, "failed")["steps"] == 0


@pytest.mark.fmu
@pytest.mark.parametrize("how", FAULTS)
def test_a_controller_failing_midway_on_the_c_kernel_keeps_whole_rows_up_to_it(tmp_path, how):
    # step 10617 is inside the second chunk of rows (10 000 steps each) of a run of 11 000; a field
    # other than u is checked when the chunk's rows are written, the failure still named at its step
    scen = sc.load(scenario_file(tmp_path, duration="2.2"))
    out = tmp_path / "run"
    result = run_scenario(scen, out, controller=Faulty(scen.step, 10617, how))
    assert result.error == f"controller tests.cosim.test_reliability:Faulty at t = 2.1234 s: {FAULTS[how]}"
    metrics = assert_consistent(out, "failed")
    assert metrics["error"] == result.error and metrics["steps"] == 10617


@pytest.mark.fmu
def test_cosim_run_of_a_controller_that_raises_says_which_and_when_and_exits_1(tmp_path):
    path = scenario_file(tmp_path, duration="0.1",
                         controller="{type: tests.cosim.test_reliability:Faulty, params: {at: 123}}")
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "cosim", "run", str(path), "--out", str(out)],
                          capture_output=True, text=True, cwd=ROOT, timeout=300)
    error = f"controller tests.cosim.test_reliability:Faulty at t = 0.0246 s: {FAULTS['raise']}"
    assert (proc.returncode, cosim_lines_text(proc.stderr)) == (1, [f"cosim: quick: failed: {error}"])
    metrics = assert_consistent(out, "failed")
    assert metrics["error"] == error and metrics["steps"] == 123


# ------------------------------------------------------------------------------------------
# The trace's format; the table's traces
# ------------------------------------------------------------------------------------------


@pytest.mark.fmu
def test_a_parquet_trace_holds_the_same_numbers_as_the_csv_trace(tmp_path):
    import pyarrow.parquet as pq

    data = sc.load(SWITCHING).resolved()
    data.update({"duration": 2.5, "output": {"plots": False}})  # across a chunk of 10 000 steps
    csv_run = run_scenario(sc.from_data(data), tmp_path / "csv")
    data["output"]["format"] = "parquet"
    parquet_run = run_scenario(sc.from_data(data), tmp_path / "parquet")
    assert not (tmp_path / "parquet" / "trace.csv").exists()
    table = pq.read_table(tmp_path / "parquet" / "trace.parquet")
    assert tuple(table.column_names) == TRACE_COLUMNS and table.num_rows == 12_500
    assert table.schema.field("y").type == "double"
    from_csv = np.loadtxt(tmp_path / "csv" / "trace.csv", delimiter=",", skiprows=1)
    for i, name in enumerate(TRACE_COLUMNS):
        np.testing.assert_array_equal(table.column(name).to_numpy(), from_csv[:, i])
    assert parquet_run.metrics["energy"] == csv_run.metrics["energy"]
    assert parquet_run.metrics["files"][0] == "trace.parquet"
    assert (tmp_path / "parquet" / "trace.parquet").stat().st_size < (tmp_path / "csv" / "trace.csv").stat().st_size


@pytest.mark.fmu
@pytest.mark.parametrize("keep", [False, True])
def test_cosim_table_keeps_its_traces_only_if_asked(tmp_path, keep, capsys):
    from cosim.reports.table import LAWS

    for law in LAWS:  # the paper's four scenarios, without figures (they are not the point here)
        (tmp_path / f"{law}.yaml").write_text(f"name: {law}\nextends: {SWITCHING.parent / law}.yaml\n"
                                              "output: {plots: false}\n")
    out = tmp_path / "table"
    argv = ["table", "--scenarios", str(tmp_path), "--duration", "0.1", "--out", str(out)]
    argv += ["--keep-traces"] if keep else []
    assert cli.main(argv) == 0
    runs = sorted(p for p in out.iterdir() if p.is_dir())
    assert len(runs) == 4 and (out / "table.md").exists()
    assert [(r / "trace.csv").exists() for r in runs] == [keep] * 4
    assert all((r / "metrics.json").exists() for r in runs)
