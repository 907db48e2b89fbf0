"""Issue 25's hostile inputs to calibrations and sweeps, each a case that failed before: impossible
traces fitted with exit 0, validate calling valid what calibrate refuses, a byte-order mark, a
file's contents quoted in a message, --workers without bound, a scheduler that is not an address."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
SYNTHETIC = ROOT / "scenarios" / "calibration" / "synthetic.csv"
SECRET = "root:$y$j9T$SECRETHASHxyz$abc:19000:0:99999:7:::"


def limited_memory() -> None:
    """A command that reads a device without end fails with MemoryError, not the machine's memory."""
    import resource

    resource.setrlimit(resource.RLIMIT_DATA, (4 * 2**30, 4 * 2**30))


def cosim(*args, cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "cosim", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=timeout, preexec_fn=limited_memory)


def calibration(folder: Path, trace: str, extra: str = "") -> Path:
    path = folder / "cal.yaml"
    path.write_text(f"name: c\ntrace: {trace}\nfit: [y, p_P, p_N]\nparameters:\n  bench.F_c: [0.0, 150.0]\n"
                    f"optimizer: {{method: least_squares, evaluations: 3}}\n{extra}")
    return path


def synthetic_rows(transform=None, rows: int = 400) -> str:
    lines = SYNTHETIC.read_text().splitlines()
    header, body = lines[0], lines[1:rows + 1]
    if transform is not None:
        names = header.split(",")
        table = np.array([[float(x) for x in line.split(",")] for line in body])
        transform(names, table)
        body = [",".join(repr(float(x)) for x in row) for row in table]
    return "\n".join([header, *body]) + "\n"


def both_refuse(tmp_path: Path, expected: str) -> None:
    """calibrate and validate refuse the file alike: exit 2, one line naming the file, nothing run."""
    for args in (("calibrate", "cal.yaml", "--in-process", "--out", "out"), ("validate", "cal.yaml")):
        proc = cosim(*args, cwd=tmp_path)
        assert proc.returncode == 2, (args, proc.stdout, proc.stderr)
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and expected in lines[0], (args, lines)
        assert "Traceback" not in proc.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(("what", "transform", "expected"), [
    ("y in millimetres", lambda n, t: t.__setitem__((slice(None), n.index("y")), t[:, n.index("y")] * 1e3),
     "column y"),
    ("a command of +50 V", lambda n, t: t.__setitem__((slice(300, 301), n.index("u")), 50.0), "column u"),
    ("pressures in bar", lambda n, t: [t.__setitem__((slice(None), n.index(c)), t[:, n.index(c)] * 1e-5)
                                       for c in ("p_P", "p_N", "p_P_load", "p_N_load")], "column p_P"),
])
def test_every_sample_is_checked_against_the_bench(tmp_path, what, transform, expected):
    (tmp_path / "trace.csv").write_text(synthetic_rows(transform))
    calibration(tmp_path, "trace.csv")
    both_refuse(tmp_path, expected)


def test_a_later_sample_out_of_range_is_found_with_its_row(tmp_path):
    def late(names, table):
        table[350, names.index("y")] = 0.5  # 0.5 m on a 0.144 m stroke, at row 352 of the file

    (tmp_path / "trace.csv").write_text(synthetic_rows(late))
    calibration(tmp_path, "trace.csv")
    both_refuse(tmp_path, "trace.csv:352: column y: 0.5 is outside what the bench can give")


def test_validate_refuses_what_calibrate_refuses_start_samples(tmp_path):
    (tmp_path / "trace.csv").write_text(synthetic_rows(rows=50 + 1))
    calibration(tmp_path, "trace.csv", "start_samples: 200\n")
    both_refuse(tmp_path, "start_samples (200) leaves no sample to fit")


def test_a_byte_order_mark_is_accepted(tmp_path):
    (tmp_path / "trace.csv").write_bytes(b"\xef\xbb\xbf" + synthetic_rows().encode())
    calibration(tmp_path, "trace.csv")
    proc = cosim("validate", "cal.yaml", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "a valid calibration" in proc.stdout


@pytest.mark.parametrize("kind", ["calibration trace", "sweep base", "scenario"])
def test_a_file_that_is_not_what_it_should_be_is_named_never_quoted(tmp_path, kind):
    secret = tmp_path / "shadow"
    secret.write_text(f"{SECRET}\ndaemon:*:19000:0:99999:7:::\n")
    if kind == "calibration trace":
        calibration(tmp_path, str(secret))
        args = ("calibrate", "cal.yaml", "--in-process")
    elif kind == "sweep base":
        (tmp_path / "sw.yaml").write_text(f"name: s\nbase: {secret}\ngrid:\n  controller.k1: [1.0]\n")
        args = ("sweep", "sw.yaml", "--in-process")
    else:
        args = ("run", str(secret))
    proc = cosim(*args, cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert str(secret) in proc.stderr  # named, with the line
    for fragment in ("SECRETHASH", "root:", "daemon", "99999"):
        assert fragment not in proc.stderr + proc.stdout, proc.stderr


def test_workers_beyond_the_machine_are_refused_with_why(tmp_path):
    (tmp_path / "sw.yaml").write_text("name: s\nbase: paper/switching.yaml\noverrides: {duration: 0.2}\n"
                                      "grid:\n  controller.k1: [2000.0]\n")
    proc = cosim("sweep", "sw.yaml", "--workers", "150", cwd=tmp_path, timeout=60)
    assert proc.returncode == 2
    line = proc.stderr.strip()
    assert line.count("\n") == 0 and "--workers 150" in line and "serves at most" in line
    assert not (tmp_path / "results").exists()


@pytest.mark.parametrize("address", ["not a url", "tcp://127.0.0.1", "tcp://host:port"])
def test_a_scheduler_that_is_not_an_address_is_one_line(tmp_path, address):
    (tmp_path / "sw.yaml").write_text("name: s\nbase: paper/switching.yaml\ngrid:\n  controller.k1: [2000.0]\n")
    proc = cosim("sweep", "sw.yaml", "--scheduler", address, cwd=tmp_path, timeout=60)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.strip().count("\n") == 0 and "not a Dask scheduler address" in proc.stderr
    assert "Traceback" not in proc.stderr


# ------------------------------------------------------------------------------------------
# Found by the adversarial pass (tools/adversarial_pass.py), each failing before
# ------------------------------------------------------------------------------------------


def test_validate_of_a_device_named_fmu_is_one_line(tmp_path):
    # FMPy's validator read /dev/zero to its end (its MemoryError came back as an empty "problem")
    (tmp_path / "zero.fmu").symlink_to("/dev/zero")
    proc = cosim("validate", "zero.fmu", cwd=tmp_path, timeout=120)
    assert proc.returncode == 2, proc.stderr[-500:]
    assert proc.stderr.splitlines() == ["cosim validate: zero.fmu: not a regular file"]


@pytest.mark.parametrize("command", [("run",), ("sweep", "sw.yaml"), ("calibrate", "cal.yaml")])
def test_an_empty_out_is_refused_not_taken_for_the_default_folder(tmp_path, command):
    # `--out ""` wrote the run into results/<name>, a folder the user never named
    (tmp_path / "sw.yaml").write_text("name: s\nbase: paper/switching.yaml\ngrid:\n  controller.k1: [2000.0]\n")
    calibration(tmp_path, str(SYNTHETIC))
    proc = cosim(*command, "--out", "", cwd=tmp_path, timeout=120)
    assert proc.returncode == 2, proc.stderr[-500:]
    assert proc.stderr.splitlines() == [f"cosim {command[0]}: --out: an empty path names no folder"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cal.yaml", "sw.yaml"]


def test_a_column_named_twice_is_named(tmp_path):
    # "a column is named twice": which one, the user had to find
    text = synthetic_rows()
    header, rest = text.split("\n", 1)
    (tmp_path / "trace.csv").write_text(header + ",y\n" + "".join(line + ",0.0\n" for line in rest.splitlines()))
    calibration(tmp_path, "trace.csv")
    both_refuse(tmp_path, "trace.csv:1: column y is named twice in the header")


def test_a_sweep_whose_scheduler_cannot_be_reached_writes_nothing(tmp_path):
    # exit 2, and a sweep.csv of pending rows was written into --out all the same
    (tmp_path / "sw.yaml").write_text("name: s\nbase: paper/switching.yaml\noverrides: {duration: 0.02}\n"
                                      "grid:\n  controller.k1: [2000.0]\n")
    proc = cosim("sweep", "sw.yaml", "--scheduler", "tcp://127.0.0.1:9", "--timeout", "3", "--out", "out",
                 cwd=tmp_path, timeout=120)
    assert proc.returncode == 2, proc.stderr
    [line] = proc.stderr.splitlines()
    assert line.startswith("cosim: cannot reach the Dask scheduler tcp://127.0.0.1:9")
    assert not (tmp_path / "out").exists() or list((tmp_path / "out").iterdir()) == []


@pytest.mark.fmu
def test_a_local_cluster_leaves_nothing_in_the_temporary_folder(tmp_path):
    # Dask's dask-scratch-space (with the FMUs the workers installed) stayed in TMPDIR after the sweep
    (tmp_path / "sw.yaml").write_text("name: s\nbase: paper/switching.yaml\n"
                                      "overrides: {duration: 0.02, output: {plots: false}}\n"
                                      "grid:\n  controller.k1: [2000.0]\n")
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    proc = subprocess.run([sys.executable, "-m", "cosim", "sweep", "sw.yaml", "--workers", "1", "--out", "out"],
                          capture_output=True, text=True, cwd=tmp_path, timeout=300,
                          env={**os.environ, "TMPDIR": str(scratch)})
    assert proc.returncode == 0, proc.stderr
    assert list(scratch.iterdir()) == []


def held_sweep(tmp_path: Path, *options: str) -> tuple[subprocess.Popen, Path, Path]:
    """A sweep of two short runs with figures, held at its first run's setup (COSIM_TEST_HOLD)."""
    (tmp_path / "sw.yaml").write_text("name: s\nbase: paper/switching.yaml\n"
                                      "overrides: {duration: 0.02, output: {plots: true}}\n"
                                      "grid:\n  controller.k1: [2000.0, 3000.0]\n")
    scratch, err = tmp_path / "tmp", tmp_path / "err.txt"
    scratch.mkdir()
    env = {**os.environ, "TMPDIR": str(scratch), "COSIM_TEST_HOLD": "setup"}
    with err.open("w") as f:
        proc = subprocess.Popen([sys.executable, "-m", "cosim", "sweep", "sw.yaml", *options, "--out", "out"],
                                cwd=tmp_path, env=env, stdout=subprocess.DEVNULL, stderr=f,
                                preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 120
    while "test hold at setup" not in err.read_text():
        assert time.monotonic() < deadline and proc.poll() is None, err.read_text()
        time.sleep(0.05)
    return proc, err, scratch


@pytest.mark.fmu
def test_sigterm_stopping_an_in_process_sweep_exits_143(tmp_path):
    # the run noted SIGTERM, the sweep re-raised a plain KeyboardInterrupt: "interrupted by SIGINT", 130
    proc, err, _ = held_sweep(tmp_path, "--in-process")
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=120) == 128 + signal.SIGTERM, err.read_text()
    lines = [ln for ln in err.read_text().splitlines() if "test hold" not in ln]
    assert lines == ["cosim: interrupted by SIGTERM"]


@pytest.mark.fmu
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_sweep_stopped_while_a_worker_runs_leaves_nothing_in_the_temporary_folder(tmp_path, sig):
    # the worker, stopped with its cluster in the middle of a run, left the run's folder (cosim-run-*)
    proc, err, scratch = held_sweep(tmp_path, "--workers", "1")
    proc.send_signal(sig)
    assert proc.wait(timeout=120) == 128 + sig, err.read_text()
    assert list(scratch.iterdir()) == []


@pytest.mark.fmu
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_during_a_metrics_calibrations_run_stops_the_calibration(tmp_path, sig):
    # the interrupted run was taken for a bad point: "no evaluation ran", exit 1
    (tmp_path / "s.yaml").write_text("name: q\nextends: paper/switching.yaml\nduration: 0.2\n"
                                     "output: {plots: false}\n")
    (tmp_path / "cal.yaml").write_text("name: c\ntargets:\n  - scenario: s.yaml\n    metrics: {energy: {target: 0.5}}\n"
                                       "parameters:\n  bench.u_db: [0.0, 0.5]\n"
                                       "optimizer: {method: least_squares, evaluations: 3}\n")
    err = tmp_path / "err.txt"
    with err.open("w") as f:
        proc = subprocess.Popen([sys.executable, "-m", "cosim", "calibrate", "cal.yaml", "--in-process",
                                 "--out", "out"], cwd=tmp_path, env={**os.environ, "COSIM_TEST_HOLD": "setup"},
                                stdout=subprocess.DEVNULL, stderr=f,
                                preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 120
    while "test hold at setup" not in err.read_text():
        assert time.monotonic() < deadline and proc.poll() is None, err.read_text()
        time.sleep(0.05)
    proc.send_signal(sig)
    assert proc.wait(timeout=120) == 128 + sig, err.read_text()
    lines = [ln for ln in err.read_text().splitlines() if "test hold" not in ln]
    assert lines == [f"cosim: interrupted by {signal.Signals(sig).name}"]


def test_the_api_refuses_an_out_that_is_a_file_and_no_workers_with_its_one_error(tmp_path):
    # cosim.run(out=a file) raised NotAFolderError, which cosim does not export; cosim.sweep(workers=0)
    # ran the sweep on one worker a core, as if no number were given
    import cosim

    (tmp_path / "f").write_text("x")
    with pytest.raises(cosim.ScenarioError, match=r"^out: .*f: is a file, not a folder$"):
        cosim.run("paper/switching", duration=0.02, out=tmp_path / "f")
    (tmp_path / "sw.yaml").write_text("name: s\nbase: paper/switching.yaml\ngrid:\n  controller.k1: [2000.0]\n")
    for workers in (0, -3, 1.5):
        with pytest.raises(cosim.ScenarioError, match=r"^workers: must be a whole number of at least 1"):
            cosim.sweep(tmp_path / "sw.yaml", workers=workers, out=tmp_path / "out")
        with pytest.raises(cosim.ScenarioError, match=r"^workers: "):
            cosim.calibrate(SYNTHETIC.with_suffix(".yaml"), workers=workers, out=tmp_path / "cal")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f", "sw.yaml"]


@pytest.mark.fmu
def test_a_metric_no_run_has_is_refused_leaving_no_folder_of_evaluations(tmp_path):
    # refused in one line, exit 2, after the first run; its empty evaluations/ folder was left in --out
    (tmp_path / "cal.yaml").write_text(f"name: c\ntargets:\n  - scenario: {ROOT}/scenarios/paper/switching.yaml\n"
                                       "    overrides: {duration: 0.2}\n    metrics: {happiness: {target: 1.0}}\n"
                                       "parameters:\n  bench.u_db: [0.0, 0.5]\n"
                                       "optimizer: {method: least_squares, evaluations: 2}\n")
    proc = cosim("calibrate", "cal.yaml", "--in-process", "--out", "out", cwd=tmp_path, timeout=120)
    assert proc.returncode == 2, proc.stderr
    [line] = proc.stderr.splitlines()
    assert "no metric 'happiness'" in line
    assert not (tmp_path / "out").exists() or list((tmp_path / "out").iterdir()) == []
