"""Sweeps: file validation, Monte Carlo draws, runs in process and on a LocalCluster, resume."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from cosim import cli
from cosim.execution.folder import RunFolder
from cosim.studies import sweep as sw
from cosim.studies.cluster import run_batch
from cosim.studies.sweep_schema import SweepError, check_path

PAPER = Path(__file__).resolve().parents[2] / "scenarios" / "paper"
SWITCHING = PAPER / "switching.yaml"
TWISTING = PAPER / "twisting.yaml"


def write(folder: Path, text: str, name: str = "sweep.yaml") -> Path:
    path = folder / name
    path.write_text(text)
    return path


def grid_sweep(folder: Path, values: str = "[0.01, 0.02]", extra: str = "") -> Path:
    return write(folder, f"""\
name: small
base: {SWITCHING}
overrides:
  duration: 0.5
grid:
  controller.eps_s: {values}
{extra}""")


def read_table(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


# ------------------------------------------------------------------------------------------
# Sweep files (no FMU needed)
# ------------------------------------------------------------------------------------------

HEADER = f"name: bad\nbase: {SWITCHING}\n"


@pytest.mark.parametrize(
    "body, line, expect",
    [
        ("colour: red\n", 3, "colour: unknown key; known: name, description, base"),
        ("grid:\n  controller.eps: [0.1]\n", 4, "grid.controller.eps: unknown scenario key 'controller.eps'"),
        ("grid:\n  bench.mass: [1.0]\n", 4, "grid.bench.mass: must name one bench parameter"),
        ("grid:\n  controller: [1.0]\n", 4, "grid.controller: controller is a section: must name one of its keys"),
        ("grid:\n  duration: []\n", 4, "grid.duration: must hold at least 1 item(s)"),
        ("monte_carlo:\n  count: 4\n  parameters:\n    bench.F_c: {gauss: [0, 1]}\n", 6,
         "monte_carlo.parameters.bench.F_c.gauss: unknown key; known: uniform, normal, choice, loguniform"),
        ("monte_carlo:\n  count: 4\n  parameters:\n    bench.F_c: {uniform: [2, 1]}\n", 6,
         "monte_carlo.parameters.bench.F_c.uniform: must be finite [lo, hi] with lo <= hi"),
        ("monte_carlo:\n  count: 4\n  parameters:\n    bench.F_c: {uniform: [0, 1], choice: [1]}\n", 6,
         "monte_carlo.parameters.bench.F_c: must name exactly one distribution"),
        ("monte_carlo:\n  count: 4\n  parameters:\n    bench.T: {normal: {mean: 293}}\n", 6,
         "monte_carlo.parameters.bench.T.normal.std: required key missing"),
        ("monte_carlo:\n  count: 0\n  parameters:\n    bench.T: {choice: [293]}\n", 4,
         "monte_carlo.count: must be >= 1 (got 0)"),
        ("monte_carlo:\n  count: 2\n  parameters:\n    controller.k1: {choice: [1.0]}\n", 6,
         "monte_carlo.parameters.controller.k1: Monte Carlo draws the bench, sensing, load and seed only"),
        ("overrides:\n  name: other\n", 4, "overrides.name: name is set by the base scenario"),
    ],
)
def test_bad_sweep_files_are_refused_with_file_line_and_key(tmp_path, body, line, expect):
    path = write(tmp_path, HEADER + body)
    with pytest.raises(SweepError) as exc:
        sw.plan(path)
    message = str(exc.value)
    assert message.startswith(f"{path}:{line}: "), message
    assert expect in message
    assert "\n" not in message


def test_a_bad_value_in_one_generated_run_refuses_the_whole_sweep(tmp_path):
    path = grid_sweep(tmp_path, values="[0.01, -0.02]")
    with pytest.raises(SweepError) as exc:
        sw.plan(path)
    assert str(exc.value) == (
        f"{path}:6: controller.eps_s: must be > 0 (got -0.02) "
        f"[run 1 of {SWITCHING} (controller.eps_s=-0.02)]"
    )


def test_a_bad_override_points_at_the_sweep_file(tmp_path):
    path = write(tmp_path, HEADER + "overrides:\n  bench.M: -1.0\n")
    with pytest.raises(SweepError, match=rf"^{path}:4: bench\.M: must be > 0 kg \(got -1\) \[run 0 of"):
        sw.plan(path)


def test_a_missing_base_is_refused(tmp_path):
    path = write(tmp_path, "name: bad\nbase: [no-such.yaml]\n")
    with pytest.raises(SweepError, match=rf"^{path}:2: base\.0: no such scenario file 'no-such\.yaml'"):
        sw.plan(path)


def test_two_bases_of_the_same_name_are_refused(tmp_path):
    (tmp_path / "copy.yaml").write_text(SWITCHING.read_text().replace("extends: _base.yaml",
                                                                      f"extends: {PAPER / '_base.yaml'}"))
    path = write(tmp_path, f"name: twins\nbase:\n  - {SWITCHING}\n  - copy.yaml\n")
    with pytest.raises(SweepError, match=rf"^{path}:2: base: copy.yaml and .* both named 'paper-switching'"):
        sw.plan(path)


def test_the_cli_refuses_a_bad_sweep_with_exit_2_and_one_line(tmp_path, capsys):
    path = write(tmp_path, HEADER + "grid:\n  bench.nope: [1]\n")
    assert cli.main(["sweep", str(path), "--in-process"]) == cli.EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert err.startswith(f"cosim: {path}:4: grid.bench.nope: ") and len(err.strip().splitlines()) == 1


def test_a_second_sweep_into_a_folder_in_use_is_refused_in_one_line(tmp_path, capsys):
    out = tmp_path / "out"
    with RunFolder(out):  # another sweep (or run) holds the folder
        assert cli.main(["sweep", str(grid_sweep(tmp_path)), "--out", str(out), "--in-process"]) == cli.EXIT_RUN_FAILED
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "another run is writing into this folder" in err[0], err
    assert not (out / "runs").exists() and not (out / "sweep.csv").exists()  # nothing ran


@pytest.mark.parametrize("flag, message", [
    (["--timeout", "0"], "cosim sweep: --timeout must be > 0 (got 0.0)"),
    (["--in-process", "--scheduler", "tcp://127.0.0.1:1"],
     "cosim sweep: give either --in-process or --scheduler, not both"),
])
def test_the_cli_refuses_bad_cluster_options_in_one_line(tmp_path, capsys, flag, message):
    assert cli.main(["sweep", str(grid_sweep(tmp_path)), *flag]) == cli.EXIT_BAD_INPUT
    assert capsys.readouterr().err.strip() == message


@pytest.mark.parametrize("dotted", ["duration", "controller.eps_s", "bench.F_c", "load.pid.Kp",
                                    "sensing.L", "controller.params.gain", "master.order", "seed"])
def test_known_scenario_paths_are_accepted(dotted):
    assert check_path(dotted) is None


def mc_runs(folder: Path, count: int = 6, seed: int = 3) -> list[sw.Run]:
    text = f"""\
name: mc
base: [{SWITCHING}, {TWISTING}]
overrides:
  duration: 0.5
  bench.friction_model: tanh    # the paper bench's LuGre ties F_s to F_c, which this draws alone
monte_carlo:
  count: {count}
  seed: {seed}
  parameters:
    bench.F_c: {{uniform: [0.0, 150.0]}}
    bench.T: {{normal: {{mean: 298.0, std: 3.0}}}}
    bench.tau_valve: {{choice: [0.0, 1.5e-3]}}
    sensing.L: {{loguniform: [1.0e+3, 1.0e+5]}}
"""
    return sw.plan(write(folder, text, f"mc-{count}-{seed}.yaml"))[1]


def test_monte_carlo_draws_are_reproducible_identical_across_bases_and_inside_bounds(tmp_path):
    runs = mc_runs(tmp_path)
    assert len(runs) == 12
    switching = [r.parameters for r in runs if r.base == "paper-switching"]
    twisting = [r.parameters for r in runs if r.base == "paper-twisting"]
    assert switching == twisting
    assert [r.parameters for r in mc_runs(tmp_path)] == [r.parameters for r in runs]
    assert [r.parameters for r in mc_runs(tmp_path, seed=4)] != [r.parameters for r in runs]
    assert [r.parameters for r in mc_runs(tmp_path, count=3)][:3] == switching[:3]
    assert len({p["bench.F_c"] for p in switching}) == 6
    for p in switching:
        assert 0.0 <= p["bench.F_c"] <= 150.0 and 1e3 <= p["sensing.L"] <= 1e5
        assert p["bench.tau_valve"] in (0.0, 1.5e-3)
    assert all(r.data["bench"]["F_c"] == r.parameters["bench.F_c"] for r in runs)
    assert all(r.data["output"] == {"every": 1, "plots": False, "figure_format": "png", "trace": False,
                                    "format": "csv"} for r in runs)


LUGRE_SWEEP = f"""\
name: lugre
base: [{SWITCHING}, {TWISTING}]
overrides:
  duration: 0.5
monte_carlo:
  count: 8
  seed: 5
  parameters:
    bench.F_c: {{uniform: [5.0, 150.0]}}
    bench.F_s: {{uniform: [1.0, 2.0]}}
    bench.sigma1: {{uniform: [0.0, 1.0]}}
relative:
  bench.F_s: bench.F_c
  bench.sigma1: 2 * (bench.sigma0 * bench.M) ** 0.5
"""


def test_relative_keys_vary_friction_on_the_lugre_bench(tmp_path):
    """F_c drawn over 5..150 N on the paper's LuGre bench: F_s drawn alone would leave [F_c, 2 F_c]
    (the base's 183 N is outside it below 91.5 N); as a factor of F_c every run is a bench §9 allows."""
    runs = sw.plan(write(tmp_path, LUGRE_SWEEP))[1]
    assert len(runs) == 16
    for run in runs:
        bench, drawn = run.data["bench"], run.parameters
        assert bench["friction_model"] == "lugre" and bench["F_c"] == drawn["bench.F_c"]
        assert bench["F_s"] == drawn["bench.F_s"] * drawn["bench.F_c"]  # factor times the expression
        assert bench["F_c"] <= bench["F_s"] <= 2 * bench["F_c"]
        assert bench["sigma1"] == drawn["bench.sigma1"] * 2 * (bench["sigma0"] * 3.4) ** 0.5  # M's default
    assert len({r.data["bench"]["F_s"] for r in runs}) == 8  # the same 8 benches for both bases
    # without relative: the base's F_s = 183 N, refused on the first bench with F_c below 91.5 N
    alone = write(tmp_path, LUGRE_SWEEP.split("relative:")[0].replace("    bench.F_s: {uniform: [1.0, 2.0]}\n", "")
                  .replace("    bench.sigma1: {uniform: [0.0, 1.0]}\n", ""), "alone.yaml")
    with pytest.raises(SweepError, match=r"bench\.F_s: must be in F_c\.\.2\*F_c"):
        sw.plan(alone)


def test_a_relative_factor_the_bench_refuses_names_the_run_and_the_line(tmp_path):
    path = write(tmp_path, f"""\
name: lugre-grid
base: {SWITCHING}
grid:
  bench.F_c: [50.0, 100.0]
  bench.F_s: [1.5, 2.5]
relative:
  bench.F_s: bench.F_c
""")
    with pytest.raises(SweepError) as exc:
        sw.plan(path)
    assert str(exc.value) == (f"{path}:5: bench.F_s: must be in F_c..2*F_c = 50..100 N with friction_model lugre "
                              f"(got 125) [run 1 of {SWITCHING} (bench.F_c=50.0, bench.F_s=2.5 x bench.F_c)]")


@pytest.mark.parametrize("entry, expect", [
    ("bench.F_s: bench.F_c", "relative.bench.F_s: bench.F_s is not one of the swept keys"),
    ("bench.F_c: sensing.L", "relative.bench.F_c: sensing.L: the expression is over bench values"),
    ("bench.F_c: 2 * bench.F_c", "relative.bench.F_c: bench.F_c: a relative parameter's expression cannot use"),
    ("bench.F_c: bench.M(", "relative.bench.F_c: not an expression"),
    ("bench.F_c: bench.friction_model", "relative.bench.F_c: bench.friction_model: the expression is over bench"),
    ("sensing.L: bench.M", "relative.sensing.L: relative values apply to bench values only"),
])
def test_bad_relative_entries_are_refused_with_file_line_and_key(tmp_path, entry, expect):
    path = write(tmp_path, HEADER + f"grid:\n  bench.F_c: [50.0]\n  sensing.L: [1.0e+4]\nrelative:\n  {entry}\n")
    with pytest.raises(SweepError) as exc:
        sw.plan(path)
    assert str(exc.value).startswith(f"{path}:7: {expect}"), str(exc.value)
    assert "\n" not in str(exc.value)


def test_a_sweep_file_s_every_relative_problem_is_reported_together(tmp_path):
    path = write(tmp_path, HEADER + "grid:\n  bench.F_c: [50.0]\nrelative:\n  bench.F_s: bench.F_c\n"
                                    "  bench.F_c: bench.M(\n")
    with pytest.raises(SweepError) as exc:
        sw.plan(path)
    lines = str(exc.value).splitlines()
    assert [line.split(": ")[1] for line in lines] == ["relative.bench.F_s", "relative.bench.F_c"], lines


def test_run_hashes_follow_the_resolved_scenario(tmp_path):
    runs = sw.plan(grid_sweep(tmp_path, values="[0.01, 0.02, 0.01]"))[1]
    assert runs[0].hash == runs[2].hash != runs[1].hash
    assert runs[0].hash == sw.scenario_hash(runs[0].data) and len(runs[0].hash) == 16


def test_the_pareto_front_keeps_the_points_nothing_beats_on_both_metrics():
    points = [(3.0, 1.0), (1.0, 3.0), (2.0, 2.0), (2.5, 2.5), (4.0, 0.5), (1.5, 3.5)]
    from cosim.reports.sweep_figures import pareto_front

    assert pareto_front(points) == [(1.0, 3.0), (2.0, 2.0), (3.0, 1.0), (4.0, 0.5)]


def test_a_run_that_raises_is_recorded_as_failed_with_its_reason(tmp_path):
    data = {"name": "broken", "bench": {"M": -1.0}}
    [result] = run_batch([data], want=("files",))  # fails before it needs an FMU
    metrics = result["metrics"]
    assert metrics["status"] == "failed"
    assert "ScenarioError" in metrics["error"] and "bench.M" in metrics["error"]
    assert sorted(result["files"]) == ["metrics.json", "scenario.yaml"]
    run = sw.Run(0, "broken", {}, data, sw.scenario_hash(data))
    assert sw.write_run(tmp_path / "run", run, result) == metrics
    assert json.loads((tmp_path / "run" / "metrics.json").read_text())["status"] == "failed"



def test_the_client_writes_a_worker_s_files_as_they_came_and_makes_only_the_missing_ones(tmp_path, monkeypatch):
    import yaml

    data = {"name": "one", "duration": 0.1}
    run = sw.Run(0, "one", {}, data, sw.scenario_hash(data))
    emitted = []
    dump_all = yaml.dump_all  # what yaml.dump and yaml.safe_dump both call
    monkeypatch.setattr(yaml, "dump_all", lambda *a, **k: emitted.append(a) or dump_all(*a, **k))
    metrics = {"status": "ok", "energy": 1.0}
    sent = {"scenario.yaml": b"name: one\n", "metrics.json": b"{}\n"}
    sw.write_run(tmp_path / "whole", run, {"metrics": metrics, "files": sent})
    assert {n: (tmp_path / "whole" / n).read_bytes() for n in sent} == sent and not emitted
    sw.write_run(tmp_path / "bare", run, {"metrics": metrics})  # a run that never reached a worker
    assert yaml.safe_load((tmp_path / "bare" / "scenario.yaml").read_text()) == data and len(emitted) == 1
    assert json.loads((tmp_path / "bare" / "metrics.json").read_text()) == metrics
    (tmp_path / "bare" / "trace.csv").write_text("an older run's trace\n")  # a rerun into a folder in use
    sw.write_run(tmp_path / "bare", run, {"metrics": metrics, "files": sent})
    assert sorted(p.name for p in (tmp_path / "bare").iterdir()) == ["metrics.json", "scenario.yaml"]

# ------------------------------------------------------------------------------------------
# Runs (need the FMUs)
# ------------------------------------------------------------------------------------------


@pytest.mark.fmu
def test_the_summary_says_a_twisting_base_s_alpha_is_fixed(tmp_path):
    """The sweep's summary printed mean_alpha 0 for a twisting base as if it were a result (issue 27)."""
    path = write(tmp_path, f"""\
name: laws
base: [{SWITCHING}, {TWISTING}]
overrides:
  duration: 0.2
grid:
  controller.k1: [2500.0]
""")
    result = sw.run_sweep(path, tmp_path / "out", in_process=True, progress=False)
    rows = {line.split()[0]: line.split() for line in sw.summary(result).splitlines()[2:4]}
    assert rows["paper-twisting"][4:6] == ["0", "(fixed)"], rows
    assert "(fixed)" not in rows["paper-switching"] and float(rows["paper-switching"][4]) > 0
    assert result.laws == {"paper-switching": "switching", "paper-twisting": "twisting"}


def test_in_process_grid_writes_one_row_per_run_and_the_plots(tmp_path):
    out = tmp_path / "out"
    result = sw.run_sweep(grid_sweep(tmp_path), out, in_process=True, progress=False)
    rows = read_table(out / "sweep.csv")
    assert [r["controller.eps_s"] for r in rows] == ["0.01", "0.02"]
    assert all(r["status"] == "ok" for r in rows)
    assert all(float(r["energy"]) > 0 and float(r["mean_abs_error"]) > 0 for r in rows)
    assert rows[0]["energy"] != rows[1]["energy"]
    for row in rows:
        folder = out / "runs" / row["hash"]
        assert sorted(p.name for p in folder.iterdir()) == ["metrics.json", "scenario.yaml"]
    assert (out / "pareto.png").stat().st_size > 0 and (out / "spread.png").stat().st_size > 0
    assert (result.ok, result.failed, result.ran, result.skipped) == (2, 0, 2, 0)
    assert "2 runs, 2 ok, 0 failed; 0 skipped" in sw.summary(result)


@pytest.mark.fmu
def test_a_local_cluster_of_two_workers_gives_the_in_process_numbers(tmp_path):
    path = grid_sweep(tmp_path)
    remote = sw.run_sweep(path, tmp_path / "dask", workers=2, progress=False)
    local = sw.run_sweep(path, tmp_path / "local", in_process=True, progress=False)
    assert remote.workers == 2 and remote.ran == 2
    assert len(read_table(tmp_path / "dask" / "sweep.csv")) == 2
    assert (tmp_path / "dask" / "pareto.png").exists() and (tmp_path / "dask" / "spread.png").exists()
    for a, b in zip(remote.rows, local.rows, strict=True):
        assert a["status"] == "ok"
        assert {k: a[k] for k in sw.METRICS} == {k: b[k] for k in sw.METRICS}  # bitwise


def left_in_session(session: int, grace_s: float = 2.0) -> list[str]:
    """The command lines of the processes still in ``session`` (a command started with
    ``start_new_session``: every process it started) after up to ``grace_s`` seconds: the grace
    is for multiprocessing's resource tracker, which ends when it sees its parent's pipe close."""
    import os
    import time

    import psutil

    deadline = time.monotonic() + grace_s
    while True:
        left = []
        for p in psutil.process_iter(["cmdline"]):
            try:
                if os.getsid(p.pid) == session:
                    left.append(" ".join(p.info["cmdline"] or [])[:120])
            except OSError:  # gone meanwhile
                pass
        if not left or time.monotonic() > deadline:
            return left
        time.sleep(0.05)


@pytest.mark.fmu
def test_the_sweep_command_leaves_no_process_behind_and_its_files_whole(tmp_path):
    """The local cluster closes while the plots are drawn (on a thread the exit waits for), and
    the command's exit skips the final garbage collections (``gc.freeze``): after the command,
    no process it started may still run, no FMU unzipped by its workers stays in their temporary
    folder, and every file is whole."""
    import os
    import subprocess
    import sys

    path = grid_sweep(tmp_path)
    scratch = tmp_path / "tmp"  # the command's and its workers' temporary folders
    scratch.mkdir()
    proc = subprocess.Popen([sys.executable, "-m", "cosim", "sweep", str(path), "--workers", "2", "--out",
                             str(tmp_path / "out")], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True,  # its session holds every process it starts
                            env={**os.environ, "TMPDIR": str(scratch)})
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    assert left_in_session(proc.pid) == []
    assert list(scratch.glob("cosim-*")) == []  # the workers' unzipped FMUs went with them
    assert "sweep small: 2 runs, 2 ok, 0 failed; 0 skipped" in out
    assert [row["status"] for row in read_table(tmp_path / "out" / "sweep.csv")] == ["ok", "ok"]
    for name in ("pareto.png", "spread.png"):
        assert (tmp_path / "out" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.fmu
def test_ctrl_c_on_the_terminal_mid_sweep_keeps_what_ran_and_leaves_no_process(tmp_path):
    """A Ctrl-C on the terminal reaches the whole process group (the command, its drawing process,
    its cluster's workers): the command writes the table with the runs not done ``pending`` and
    the figures of those done, exits 130, and leaves no process and no temporary file."""
    import os
    import signal
    import subprocess
    import sys
    import time


    path = write(tmp_path, f"""\
name: long
base: {SWITCHING}
overrides:
  duration: 4.0
grid:
  controller.eps_s: [0.005, 0.01, 0.015, 0.02, 0.025, 0.03, 0.035, 0.04, 0.045, 0.05, 0.055, 0.06]
""")
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "cosim", "sweep", str(path), "--workers", "2", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    deadline = time.monotonic() + 240
    while not list(out.glob("runs/*/metrics.json")) and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.05)
    assert proc.poll() is None, "the sweep ended before a run was done: make its runs longer"
    os.killpg(proc.pid, signal.SIGINT)  # as the terminal does: to every process of its group
    _, stderr = proc.communicate(timeout=240)
    assert proc.returncode == 130, stderr
    assert stderr.strip().splitlines()[-1] == "cosim: interrupted by SIGINT", stderr
    assert "Traceback" not in stderr, stderr
    statuses = [row["status"] for row in read_table(out / "sweep.csv")]
    assert len(statuses) == 12 and "ok" in statuses and "pending" in statuses, statuses
    assert set(statuses) <= {"ok", "pending"}, statuses
    for name in ("pareto.png", "spread.png"):  # of the runs done
        assert (out / name).read_bytes()[:4] == b"\x89PNG"
    assert not list(out.glob("**/.*.part")) and not list(out.glob("**/*.tmp*"))
    assert left_in_session(proc.pid) == []


@pytest.mark.fmu
def test_a_failing_run_is_recorded_and_the_others_go_on(tmp_path):
    # an internal step limit of 1e-13 s cannot split the 0.2 ms macro step: valid, but the FMU
    # refuses its first fmi2DoStep
    path = grid_sweep(tmp_path, extra="  bench.h_max: [5.0e-5, 1.0e-13]\n")
    result = sw.run_sweep(path, tmp_path / "out", in_process=True, progress=False)
    statuses = [(r["controller.eps_s"], r["bench.h_max"], r["status"]) for r in result.rows]
    assert statuses == [(0.01, 5e-5, "ok"), (0.01, 1e-13, "failed"),
                        (0.02, 5e-5, "ok"), (0.02, 1e-13, "failed")]
    for row in result.rows:
        if row["status"] == "failed":
            assert "cannot split h" in row["error"] and row["energy"] is not None
    table = read_table(tmp_path / "out" / "sweep.csv")
    assert [r["status"] for r in table] == ["ok", "failed", "ok", "failed"]
    assert "4 runs, 2 ok, 2 failed" in sw.summary(result)


@pytest.mark.fmu
def test_resume_skips_the_runs_done_and_retries_failed_ones_only_when_asked(tmp_path):
    out = tmp_path / "out"
    path = grid_sweep(tmp_path, extra="  bench.h_max: [5.0e-5, 1.0e-13]\n")
    first = sw.run_sweep(path, out, in_process=True, progress=False)
    mtimes = {p: p.stat().st_mtime_ns for p in out.glob("runs/*/metrics.json")}
    assert (first.ran, first.skipped, len(mtimes)) == (4, 0, 4)

    figures = {p: p.stat().st_mtime_ns for p in (out / "pareto.png", out / "spread.png")}
    again = sw.run_sweep(path, out, in_process=True, progress=False)
    assert (again.ran, again.skipped) == (0, 4)
    assert {p: p.stat().st_mtime_ns for p in mtimes} == mtimes
    assert {p: p.stat().st_mtime_ns for p in figures} == figures  # nothing new: not drawn again
    assert "4 skipped (done before), none left to run" in sw.summary(again)
    assert [r["status"] for r in again.rows] == [r["status"] for r in first.rows]

    retried = sw.run_sweep(path, out, in_process=True, retry_failed=True, progress=False)
    assert (retried.ran, retried.skipped) == (2, 2)
    changed = {p for p in mtimes if p.stat().st_mtime_ns != mtimes[p]}
    assert {json.loads(p.read_text())["status"] for p in changed} == {"failed"} and len(changed) == 2

    grown = grid_sweep(tmp_path, values="[0.01, 0.02, 0.04]", extra="  bench.h_max: [5.0e-5]\n")
    extended = sw.run_sweep(grown, out, in_process=True, progress=False)
    assert (extended.ran, extended.skipped) == (1, 2)


@pytest.mark.fmu
def test_figures_that_cannot_be_drawn_are_one_line_and_the_table_is_kept(tmp_path, capsys, monkeypatch):
    import errno

    from cosim.reports import sweep_figures

    def full(data, out):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(sweep_figures, "write", full)
    path = grid_sweep(tmp_path, values="[0.01]")
    assert cli.main(["sweep", str(path), "--in-process", "--out", str(tmp_path / "out")]) == cli.EXIT_RUN_FAILED
    err = capsys.readouterr().err
    assert err.strip() == (f"cosim sweep: --out {tmp_path / 'out'}: cannot draw the figures: "
                           "[Errno 28] No space left on device"), err
    assert [row["status"] for row in read_table(tmp_path / "out" / "sweep.csv")] == ["ok"]


@pytest.mark.fmu
def test_the_cli_runs_a_sweep_and_exits_1_when_a_run_failed(tmp_path, capsys):
    path = grid_sweep(tmp_path, values="[0.01]", extra="  bench.h_max: [5.0e-5, 1.0e-13]\n")
    argv = ["sweep", str(path), "--in-process", "--out", str(tmp_path / "out")]
    assert cli.main(argv) == cli.EXIT_RUN_FAILED
    out, err = capsys.readouterr()
    assert "sweep small: 2 runs, 1 ok, 1 failed; 0 skipped" in out and "paper-switching" in out
    assert err.strip() == "cosim sweep: 1 of 2 runs failed (see sweep.csv)"
