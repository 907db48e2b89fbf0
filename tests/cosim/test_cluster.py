"""Runs on Dask workers that share nothing with the client: reused FMU slaves give the bits of a
run alone; a real cluster (a scheduler and two workers in their own processes, folders and view of
the disk) runs a sweep end to end, survives a killed worker, runs a calibration's evaluations, and
says in one line when it cannot serve."""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import signal
import site
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from cosim import scenario as sc
from cosim.execution.run import run_scenario
from cosim.studies import cluster
from cosim.studies import sweep as sw
from tests.bits import same_bits

pytestmark = pytest.mark.fmu

CHECKOUT = Path(__file__).resolve().parents[2]
SWITCHING = CHECKOUT / "scenarios" / "paper" / "switching.yaml"


def scenario_data(duration: float = 0.3, **changes) -> dict:
    data = sc.load(SWITCHING).resolved()
    data.update({"duration": duration, "output": {"plots": False, "trace": False, "every": 1}})
    for dotted, value in changes.items():
        section, key = dotted.split("__")
        data[section] = {**data[section], key: value}
    return data


# ------------------------------------------------------------------------------------------
# Reused slaves, batches (in this process)
# ------------------------------------------------------------------------------------------


def test_runs_on_reset_slaves_give_the_bits_of_a_run_alone(fmu_dir):
    a = scenario_data()
    b = scenario_data(bench__F_c=120.0, controller__eps_s=0.03)
    broken = scenario_data(bench__h_max=1e-13)  # the FMU refuses its first step
    no_load = {**scenario_data(), "load": {"kind": "none"}}
    alone = {name: run_scenario(sc.from_data(d), slaves=None) for name, d in
             (("a", a), ("b", b), ("no_load", no_load))}
    # broken runs on the reused bench of a after no_load instantiated its own: its FMU's message
    # must still reach it
    order = ["a", "no_load", "broken", "a", "b", "no_load", "b", "a"]
    named = {"a": a, "b": b, "broken": broken, "no_load": no_load}
    batch = cluster.run_batch([named[n] for n in order], want=("trace",), fmus=str(fmu_dir))
    assert [r["metrics"]["status"] for r in batch] == ["failed" if n == "broken" else "ok" for n in order]
    assert "cannot split h" in batch[2]["metrics"]["error"]
    for name, result in zip(order, batch, strict=True):
        if name == "broken":
            continue
        reference = alone[name]
        assert set(result["trace"]) == set(reference.trace)
        for column, values in reference.trace.items():
            same_bits(result["trace"][column], values, f"{name}: {column}")
        skip = {"wall_s", "real_time_factor"}
        assert {k: v for k, v in result["metrics"].items() if k not in skip} == \
               {k: v for k, v in reference.metrics.items() if k not in skip}


def test_an_fmus_messages_reach_its_own_slave_among_namesakes_reused_or_freed(fmu_dir):
    # one process, several instances all named "bench" (a worker's reused slaves, a calibration's
    # bench, a probe): a message goes to the slave whose instance logged it, whichever was set up
    # last, whichever was freed
    from cosim.execution.slaves import DirectFMUSlave

    def leave_domain(slave):  # the end stop at 1 m/s: |y| passes 0.072 m in the first step
        for k in range(3):
            slave.set_inputs((0.0, 0.0))
            slave.do_step(k * 1e-3, 1e-3)
        slave.terminate()

    path = fmu_dir / "ElectropneumaticBench.fmu"
    at_the_stop = {"y_start": 0.0719, "v_start": 1.0}
    a, b = (DirectFMUSlave(path, "bench", reuse=True) for _ in range(2))
    a.setup(0.0, at_the_stop)
    b.setup(0.0, {})
    leave_domain(a)
    assert [m["message"].split(" = ")[0] for m in a.log.messages()] == ["operating domain left: y"]
    assert b.log.messages() == []
    b.close()
    fresh = DirectFMUSlave(path, "bench")
    fresh.setup(0.0, {})
    fresh.terminate()
    a.setup(0.0, at_the_stop)  # fmi2Reset: the instance logs as before
    leave_domain(a)
    assert len(a.log.messages()) == 1 and b.log.messages() == [] and fresh.log.messages() == []
    a.close()


def test_a_runs_files_made_on_a_worker_are_those_a_run_into_a_folder_writes(fmu_dir, tmp_path):
    # without a trace or figures the worker makes the two files in memory; with a trace it runs
    # into a folder of its own and reads them back
    plain = scenario_data()
    traced = {**plain, "output": {**plain["output"], "trace": True}}
    batch = cluster.run_batch([plain, traced], want=("files",), fmus=str(fmu_dir))
    for data, result in zip((plain, traced), batch, strict=True):
        out = tmp_path / str(data["output"]["trace"])
        alone = run_scenario(sc.from_data(data), out, keep_trace=False)
        written = {p.name: p.read_bytes() for p in out.iterdir() if not p.name.startswith(".")}
        assert sorted(result["files"]) == sorted(written) == sorted(alone.metrics["files"])
        skip = {"wall_s", "real_time_factor"}
        for name, data_bytes in written.items():
            if name == "metrics.json":
                here, there = (json.loads(b) for b in (result["files"][name], data_bytes))
                assert {k: v for k, v in here.items() if k not in skip} == \
                       {k: v for k, v in there.items() if k not in skip}
                assert result["files"][name] == run_path_metrics(here, there)
            else:
                assert result["files"][name] == data_bytes, name
        assert alone.trace["time"].size == 0  # keep_trace=False: the trace only went to its file
    assert sorted(batch[0]["files"]) == ["metrics.json", "scenario.yaml"]
    metrics_only = run_scenario(sc.from_data(plain), keep_trace=False)  # no folder: metrics, no rows
    assert metrics_only.trace["time"].size == 0 and metrics_only.metrics["energy"] == alone.metrics["energy"]


def run_path_metrics(here: dict, there: dict) -> bytes:
    """``there``'s metrics.json text with ``here``'s timings: the bytes a worker must have sent."""
    from cosim.execution.run import metrics_text

    return metrics_text({k: here[k] if k in ("wall_s", "real_time_factor") else v
                         for k, v in there.items()}).encode()


def test_the_slaves_are_instantiated_once_per_thread_and_reset_between_runs(fmu_dir):
    a = scenario_data(0.1)
    cluster.run_batch([a], fmus=str(fmu_dir))
    bench, pid = cluster._local.slaves[(fmu_dir, True)]
    instances = bench._fmu, pid._fmu
    cluster.run_batch([a, a], fmus=str(fmu_dir))
    assert cluster._local.slaves[(fmu_dir, True)] == (bench, pid)
    assert (bench._fmu, pid._fmu) == instances


def test_a_worker_that_passed_the_probe_for_installed_fmus_answers_at_once_and_a_refusal_is_not_kept(
        fmu_dir, tmp_path, monkeypatch):
    from cosim.execution import slaves

    monkeypatch.setattr(cluster, "_INSTALLED", {})
    monkeypatch.setattr(cluster, "_PROBED", {})
    good = cluster.FMUBundle.from_folder(fmu_dir)
    cluster.install_fmus(good, tmp_path)
    answer = cluster.probe(good.digest)
    assert answer.endswith(f" {os.getpid()}")

    def no_more_loading(*args, **kwargs):
        raise AssertionError("the FMUs were loaded again")

    with monkeypatch.context() as m:
        m.setattr(slaves.DirectFMUSlave, "__init__", no_more_loading)
        assert cluster.probe(good.digest) == answer
        with pytest.raises(AssertionError, match="loaded again"):  # a folder is not content-addressed
            cluster.probe(str(fmu_dir))
    broken = cluster.FMUBundle({f"{name}.fmu": b"not a zip" for name in cluster.FMU_IDS})
    cluster.install_fmus(broken, tmp_path)
    for _ in range(2):
        with pytest.raises(Exception, match="zip"):
            cluster.probe(broken.digest)
    assert set(cluster._PROBED) == {good.digest}


def test_batches_follow_the_runs_cost_the_costliest_first():
    assert cluster.batches([10] * 16, workers=2) == [[2 * i, 2 * i + 1] for i in range(8)]
    assert cluster.batches([10] * 4, workers=2) == [[0], [1], [2], [3]]
    assert cluster.batches([100, 1, 1, 1, 100], workers=1) == [[0], [4], [1, 2, 3]]
    assert cluster.batches([10] * 20, workers=1, max_steps=30) == [[*range(i, min(i + 3, 20))]
                                                                    for i in range(0, 20, 3)]
    # a sweep over the run length: the long runs start first, the short ones fill the end
    costs = [1000 * (1 + i % 4) for i in range(16)]
    groups = cluster.batches(costs, workers=2)
    loads = [sum(costs[i] for i in group) for group in groups]
    assert loads == sorted(loads, reverse=True) and sorted(i for g in groups for i in g) == list(range(16))
    assert max(loads) <= math.ceil(sum(costs) / (2 * cluster.BATCHES_PER_WORKER))
    # one long run last in the file: started first, it no longer finishes alone at the end
    costs = [1] * 12 + [8]
    groups = cluster.batches(costs, workers=2)
    assert groups[0] == [12]
    assert makespan(costs, groups, 2) == 11 < makespan(costs, sorted(groups), 2) == 14


def makespan(costs: list[int], groups: list[list[int]], workers: int) -> int:
    """When the last batch ends, each batch going to the first worker free, in order (as
    :meth:`Pool.map`'s priorities have Dask start them)."""
    free = [0] * workers
    for group in groups:
        free[free.index(min(free))] += sum(costs[i] for i in group)
    return max(free)


# ------------------------------------------------------------------------------------------
# A local cluster's workers, forked from the server the cosim command starts (cosim.studies.prefork)
# ------------------------------------------------------------------------------------------


def test_only_a_command_that_may_start_a_local_cluster_starts_the_fork_server():
    from cosim.studies import prefork

    assert prefork.wanted(["sweep", "s.yaml"]) and prefork.wanted(["calibrate", "c.yaml", "--workers", "2"])
    assert prefork.wanted(["sweep", "s.yaml", "--out", "scheduler"])  # a folder's name, not the option
    for argv in ([], ["run"], ["run", "--scheduler", "x"], ["sweep", "s.yaml", "--scheduler", "tcp://h:8786"],
                 ["sweep", "s.yaml", "--scheduler=tcp://h:8786"], ["calibrate", "c.yaml", "--in-process"],
                 ["sweep", "s.yaml", "--sched", "tcp://h:8786"], ["sweep", "s.yaml", "--in"],  # argparse's prefixes
                 ["sweep", "-h"], ["sweep", "--he"], ["golden"]):
        assert not prefork.wanted(argv), argv


def _local_workers(folder: str, prestart: bool) -> dict:
    """Where a local cluster's two workers come from and what they inherited, and their runs'
    metrics against the same runs in this process (run in a new interpreter)."""
    import psutil

    from cosim.fmus import build_all
    from cosim.studies import prefork

    started = prefork.start(["sweep", "s.yaml", "--workers", "2"]) if prestart else False
    fmus = Path(build_all()["ElectropneumaticBench"]).parent
    runs = [scenario_data(0.2, controller__eps_s=eps) for eps in (0.01, 0.02, 0.04)]
    with cluster.open_pool(workers=2, timeout=120, fmu_dir=fmus) as pool:
        client = pool.client
        parents = list(client.run(os.getppid).values())
        handlers = client.run(signal.getsignal, signal.SIGINT).values()
        seen = {
            "started": started,
            "serving": pool.workers,
            "parents": [" ".join(psutil.Process(p).cmdline()) for p in parents],
            "parents_parent_is_me": [psutil.Process(p).ppid() == os.getpid() for p in parents],
            "parent_is_me": [p == os.getpid() for p in parents],
            "sigint_ignored": [int(h) == int(signal.SIG_IGN) for h in handlers],
            # the server imported numpy: with OpenBLAS told to use one thread it has no pool of threads
            "parents_threads": [psutil.Process(p).num_threads() for p in parents],
            "on_workers": [r["metrics"] for _, r in sorted(pool.map(runs))],
        }
        if not prestart:
            return seen | {"here": [r["metrics"] for r in cluster.run_batch(runs, fmus=str(fmus))]}
        # a worker that dies is restarted by its nanny: forked again, and ignoring SIGINT again
        victim = next(iter(client.run(os.getpid).values()))
        os.kill(victim, signal.SIGKILL)
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            pids = [p for p in client.run(os.getpid, on_error="return").values() if isinstance(p, int)]
            if len(pids) == 2 and victim not in pids:
                break
            time.sleep(0.2)
        seen["restarted_parents"] = [" ".join(psutil.Process(p).cmdline())
                                     for p in client.run(os.getppid, on_error="return").values() if isinstance(p, int)]
        seen["restarted_sigint_ignored"] = [int(h) == int(signal.SIG_IGN) for h in client.run(
            signal.getsignal, signal.SIGINT, on_error="return").values() if not isinstance(h, BaseException)]
    seen["here"] = [r["metrics"] for r in cluster.run_batch(runs, fmus=str(fmus))]
    return seen


def forked_local_workers(folder: str) -> dict:
    return _local_workers(folder, prestart=True)


def spawned_local_workers(folder: str) -> dict:
    return _local_workers(folder, prestart=False)


def _same_runs(seen: dict) -> None:
    def without_time(metrics: dict) -> dict:
        return {k: v for k, v in metrics.items() if k not in ("wall_s", "real_time_factor")}

    assert [m["status"] for m in seen["on_workers"]] == ["ok"] * 3
    assert [without_time(m) for m in seen["on_workers"]] == [without_time(m) for m in seen["here"]]


def test_a_local_clusters_workers_forked_from_the_server_ignore_ctrl_c_and_give_the_runs_bits(tmp_path):
    from tests.cosim.forks import in_a_new_interpreter

    seen = in_a_new_interpreter("test_cluster", "forked_local_workers", tmp_path)
    assert seen["started"] and seen["serving"] == 2
    assert all("forkserver" in cmdline for cmdline in seen["parents"]), seen["parents"]
    assert seen["parents_parent_is_me"] == [True, True]  # the server is the command's child
    assert seen["sigint_ignored"] == [True, True]  # a Ctrl-C is the client's to handle
    assert seen["parents_threads"] == [1, 1]  # OpenBLAS's one thread, as Dask's nanny sets before a spawn
    assert len(seen["restarted_parents"]) == 2
    assert all("forkserver" in cmdline for cmdline in seen["restarted_parents"]), seen["restarted_parents"]
    assert seen["restarted_sigint_ignored"] == [True, True]
    _same_runs(seen)


def test_without_the_server_a_local_clusters_workers_are_spawned_as_dask_does(tmp_path):
    from tests.cosim.forks import in_a_new_interpreter

    seen = in_a_new_interpreter("test_cluster", "spawned_local_workers", tmp_path)
    assert not seen["started"] and seen["serving"] == 2
    assert seen["parent_is_me"] == [True, True]
    assert seen["sigint_ignored"] == [True, True]
    _same_runs(seen)


def test_the_calibrate_command_on_its_own_local_cluster_gives_the_in_process_answer(tmp_path):
    """``cosim calibrate`` without ``--scheduler``: its own local cluster of 2 workers (forked
    from the fork server, as the tests above check); the answer is the in-process one, and
    nothing it started outlives it: the fork server is gone when the command is (killed and
    reaped, not left to shut its interpreter down while the command's pipes wait for it)."""
    from cosim.studies import calibrate as cb
    from tests.cosim.test_calibrate import _tool, write_calibration
    from tests.cosim.test_sweep import left_in_session

    tool = _tool()
    tool.make_trace(tmp_path / "trace.csv", duration=0.4)
    path = write_calibration(tmp_path, parameters={"bench.u_db": [0.0, 0.5]}, evaluations=10,
                             fit=("y", "p_P", "p_N"), start_samples=round(tool.REST / tool.STEP))
    here = cb.run_calibration(path, tmp_path / "here", in_process=True, progress=False)
    temp = tmp_path / "tmp"
    temp.mkdir()
    with (tmp_path / "stderr.txt").open("w") as err:  # a file: a pipe's end would wait for the server too
        proc = subprocess.Popen([sys.executable, "-m", "cosim", "calibrate", str(path), "--workers", "2",
                                 "--out", str(tmp_path / "there")], stdout=subprocess.DEVNULL, stderr=err,
                                cwd=tmp_path, start_new_session=True, env={**os.environ, "TMPDIR": str(temp)})
    assert proc.wait(timeout=600) == 0, (tmp_path / "stderr.txt").read_text()
    assert [c for c in left_in_session(proc.pid, grace_s=0.0) if "forkserver" in c] == []
    there = json.loads((tmp_path / "there" / "calibration.json").read_text())
    assert here.ok and there["status"] == here.status and there["workers"] == 2
    assert there["parameters"] == here.parameters and there["loss"] == here.loss
    assert left_in_session(proc.pid) == []
    assert [p.name for p in temp.iterdir() if p.name.startswith("cosim-")] == []


def test_run_batch_refuses_an_unknown_want():
    with pytest.raises(ValueError, match=r"want: unknown \['plots'\]; known"):
        cluster.run_batch([], want=("plots",))


@pytest.fixture(scope="module")
def fmu_dir() -> Path:
    from cosim.fmus import build_all

    return Path(build_all()["ElectropneumaticBench"]).resolve().parent


# ------------------------------------------------------------------------------------------
# A real cluster: separate processes, their own folders, the checkout and --out out of sight
# ------------------------------------------------------------------------------------------


def _unshare_works() -> str | None:
    if shutil.which("unshare") is None or shutil.which("dask") is None:
        return "needs unshare(1) and the dask command"
    probe = subprocess.run(["unshare", "--mount", "--map-root-user", "sh", "-c", "mount -t tmpfs none /mnt"],
                           capture_output=True, text=True)
    return None if probe.returncode == 0 else f"unshare --mount is not permitted here: {probe.stderr.strip()}"


def _hidden_paths(client_dir: Path) -> list[Path]:
    """What a worker must not see: this checkout, the folder the editable install points at, and the
    client's folder (sweep file and --out); each as :func:`_out_of_sight` hides it."""
    import importlib.util

    hidden = {CHECKOUT, client_dir}
    spec = importlib.util.find_spec("cosim")
    if spec is not None and spec.origin:
        hidden.add(Path(spec.origin).resolve().parents[1])
    for site_dir in site.getsitepackages():
        for finder in Path(site_dir).glob("__editable___pneumatic_cosim*_finder.py"):
            hidden |= {Path(p).resolve().parent for p in _mapping_paths(finder.read_text())}
    folders = set().union(*(_out_of_sight(p) for p in hidden if p.is_dir()))
    return sorted(folders)  # a folder that is not there is out of sight already


def _out_of_sight(folder: Path) -> set[Path]:
    """``folder`` hidden whole, or, where it holds the virtual environment the tests run in (the
    README's ``python3 -m venv .venv`` in the checkout), every folder in it but that one: the
    workers run on that environment's interpreter and packages."""
    prefix = Path(sys.prefix).resolve()
    if not prefix.is_relative_to(folder):
        return {folder}
    keep = folder / prefix.relative_to(folder).parts[0]
    return {p for p in folder.iterdir() if p.is_dir() and p != keep}


def _mapping_paths(finder_source: str) -> list[str]:
    import ast

    for node in ast.walk(ast.parse(finder_source)):
        targets = node.targets if isinstance(node, ast.Assign) else [node.target] if isinstance(node, ast.AnnAssign) \
            else []
        if any(getattr(t, "id", "") == "MAPPING" for t in targets) and node.value is not None:
            return list(ast.literal_eval(node.value).values())
    return []


class Cluster:
    """``dask scheduler`` and ``dask worker`` processes, each in its own folder under ``root``."""

    def __init__(self, root: Path, hidden: list[Path]) -> None:
        self.root = root
        self.hidden = hidden
        self.procs: dict[str, subprocess.Popen] = {}
        self.site = root / "site"  # the installed package: a copy of its three packages, nothing else
        for package in ("cosim", "controller", "fmu_plant"):
            shutil.copytree(CHECKOUT / package, self.site / package,
                            ignore=shutil.ignore_patterns("__pycache__", "*.so", "build"))
        (root / "cache").mkdir()
        self.scheduler_file = root / "scheduler.json"
        # Dask's scheduler unpickles the task graph, so it needs the package too
        self.start("scheduler", ["dask", "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                                 "--scheduler-file", str(self.scheduler_file)], self.site)
        deadline = time.monotonic() + 60
        while not self.scheduler_file.exists():
            assert time.monotonic() < deadline, "the scheduler did not start"
            time.sleep(0.05)
        time.sleep(0.2)  # the file is written before it is complete
        self.address = json.loads(self.scheduler_file.read_text())["address"]

    def start(self, name: str, command: list[str], pythonpath: Path | None = None) -> subprocess.Popen:
        folder = self.root / name
        folder.mkdir()
        mounts = "".join(f"mount -t tmpfs none '{p}' && " for p in self.hidden)
        env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH",)}
        env |= {"XDG_CACHE_HOME": str(self.root / "cache"), "PYTHONPATH": str(pythonpath or self.root / "empty"),
                "PYTHONDONTWRITEBYTECODE": "1"}
        with (folder / "log.txt").open("w") as log:  # the process keeps its own copy of the handle
            proc = subprocess.Popen(["unshare", "--mount", "--map-root-user", "sh", "-c", f'{mounts}exec "$@"',
                                     "sh", sys.executable, "-m", *command],  # this environment's interpreter
                                    cwd=folder, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
        self.procs[name] = proc
        return proc

    def worker(self, name: str, pythonpath: Path | None = None) -> subprocess.Popen:
        return self.start(name, ["dask", "worker", self.address, "--nthreads", "1", "--no-nanny", "--no-dashboard",
                                 "--name", name, "--local-directory", str(self.root / name / "scratch")],
                          pythonpath if pythonpath is not None else self.site)

    def kill(self, name: str) -> None:
        proc = self.procs.pop(name)
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)

    def close(self) -> None:
        for name in list(self.procs):
            proc = self.procs.pop(name)
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGTERM)
                try:
                    proc.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    os.killpg(proc.pid, signal.SIGKILL)
                    proc.wait()


@pytest.fixture
def dask_cluster(tmp_path):
    reason = _unshare_works()
    if reason:
        pytest.skip(reason)
    client_dir = tmp_path / "client"
    client_dir.mkdir()
    (tmp_path / "cluster").mkdir()
    (tmp_path / "cluster" / "empty").mkdir()
    c = Cluster(tmp_path / "cluster", _hidden_paths(client_dir))
    c.client_dir = client_dir
    yield c
    c.close()


def read_rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def _client(address: str):
    from distributed import Client

    return Client(address, timeout=30)


def _wait_for_workers(address: str, n: int) -> None:
    with _client(address) as client:
        client.wait_for_workers(n, timeout=60)


def sweep_file(folder: Path, values: list[float], duration: float) -> Path:
    path = folder / "sweep.yaml"
    path.write_text(f"name: on-a-cluster\nbase: {SWITCHING}\noverrides:\n  duration: {duration}\n"
                    f"  output.trace: true\ngrid:\n  controller.eps_s: {values}\n")
    return path


def test_a_sweep_on_a_cluster_that_sees_neither_the_checkout_nor_out_survives_a_killed_worker(dask_cluster):
    c = dask_cluster
    c.worker("w1")
    c.worker("w2")
    _wait_for_workers(c.address, 2)
    with _client(c.address) as client:  # the workers' view: no checkout, no --out, the package from the copy
        seen = client.run(lambda paths: [os.listdir(p) for p in paths], [str(p) for p in c.hidden])
        assert all(not any(v) for v in seen.values()), seen  # each an empty tmpfs
        assert c.client_dir in c.hidden
        assert all(any(CHECKOUT / f == h or (CHECKOUT / f).is_relative_to(h) for h in c.hidden)
                   for f in ("cosim", "controller", "fmu_plant", "scenarios")), c.hidden
        where = client.run(lambda: __import__("cosim").__file__)
        assert all(w.startswith(str(c.site)) for w in where.values()), where
        names = {info["name"]: a for a, info in client.scheduler_info(n_workers=-1)["workers"].items()}
    values = [0.005 + 0.001 * i for i in range(8)]
    path = sweep_file(c.client_dir, values, duration=0.6)
    out = c.client_dir / "out"
    killed: dict[str, object] = {}

    def kill_w1_while_it_holds_a_batch() -> None:
        with _client(c.address) as watcher:
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline:
                held = watcher.processing(workers=[names["w1"]]).get(names["w1"], [])
                if any("cosim-batch" in str(k) for k in held) and any(out.glob("runs/*/metrics.json")):
                    c.kill("w1")
                    killed["held"] = held
                    return
                time.sleep(0.005)

    killer = threading.Thread(target=kill_w1_while_it_holds_a_batch)
    killer.start()
    result = sw.run_sweep(path, out, scheduler=c.address, progress=False, timeout=30)
    killer.join()
    assert killed, "w1 was never seen holding a batch after a first result"
    assert (result.ok, result.failed, len(result.rows)) == (8, 0, 8)
    rows = read_rows(out / "sweep.csv")
    assert [float(r["controller.eps_s"]) for r in rows] == values and {r["status"] for r in rows} == {"ok"}
    for row in rows:  # the trace came back as bytes, and the client wrote it
        folder = out / "runs" / row["hash"]
        assert sorted(p.name for p in folder.iterdir()) == ["metrics.json", "scenario.yaml", "trace.csv"]
        assert len((folder / "trace.csv").read_text().splitlines()) == 3000 + 1
    alone = run_scenario(sc.from_data(sw.plan(path)[1][5].data))
    assert float(rows[5]["energy"]) == alone.metrics["energy"]
    assert (out / "pareto.png").exists() and not any(c.root.glob("**/sweep.csv"))


def test_a_calibration_on_a_cluster_that_sees_neither_the_trace_nor_the_fmus_gives_the_in_process_answer(
        dask_cluster):
    from cosim.studies import calibrate as cb
    from tests.cosim.test_calibrate import _tool, write_calibration

    c = dask_cluster
    c.worker("w1")
    c.worker("w2")
    _wait_for_workers(c.address, 2)
    tool = _tool()
    tool.make_trace(c.client_dir / "trace.csv", duration=0.4)  # the trace stays on the client's side
    path = write_calibration(c.client_dir, parameters={"bench.u_db": [0.0, 0.5]}, evaluations=12,
                             fit=("y", "p_P", "p_N"), start_samples=round(tool.REST / tool.STEP))
    here = cb.run_calibration(path, c.client_dir / "here", in_process=True, progress=False)
    there = cb.run_calibration(path, c.client_dir / "there", scheduler=c.address, timeout=30, progress=False)
    assert here.ok and there.ok, (here.message, there.message)
    assert there.parameters == here.parameters and there.loss == here.loss and there.workers == 2
    assert there.run_now == len(list((c.client_dir / "there" / "evaluations").glob("*.json"))) > 2
    assert not any(c.root.glob("**/calibration.json")) and not any(c.root.glob("**/evaluations"))


def test_a_scheduler_without_workers_says_so_in_one_line_within_the_timeout(dask_cluster):
    c = dask_cluster
    path = sweep_file(c.client_dir, [0.01], duration=0.2)
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-m", "cosim", "sweep", str(path), "--scheduler", c.address,
                           "--timeout", "2", "--out", str(c.client_dir / "out")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.strip() == (f"cosim: the Dask scheduler {c.address} has no workers (waited 2 s; "
                                   "start some with 'dask worker ADDRESS' or give --timeout)")
    assert time.monotonic() - t0 < 60


def test_workers_that_cannot_import_the_package_fail_the_runs_with_their_reason(dask_cluster):
    c = dask_cluster
    c.worker("w1", pythonpath=c.root / "empty")  # the package is not installed there
    _wait_for_workers(c.address, 1)
    path = sweep_file(c.client_dir, [0.01, 0.02], duration=0.2)
    proc = subprocess.run([sys.executable, "-m", "cosim", "sweep", str(path), "--scheduler", c.address,
                           "--timeout", "10", "--out", str(c.client_dir / "out")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert lines[0].startswith(f"cosim sweep: no worker of the Dask scheduler {c.address} can run the bench "
                               "(1 tried); tcp://"), lines
    assert "No module named 'cosim" in lines[0]
    assert lines[1] == "cosim sweep: 2 of 2 runs failed (see sweep.csv)"
    rows = read_rows(c.client_dir / "out" / "sweep.csv")
    assert [r["status"] for r in rows] == ["failed", "failed"]
    assert all("No module named 'cosim" in r["error"] for r in rows)


def test_workers_that_cannot_load_the_fmus_are_refused_with_their_reason(dask_cluster, tmp_path):
    c = dask_cluster
    c.worker("w1")
    _wait_for_workers(c.address, 1)
    broken = tmp_path / "broken-fmus"
    broken.mkdir()
    for name in cluster.FMU_IDS:
        (broken / f"{name}.fmu").write_bytes(b"not a zip")
    with cluster.open_pool(c.address, timeout=30, fmu_dir=broken) as pool:
        assert pool.workers == 0 and "BadZipFile" in pool.unable and "\n" not in pool.unable
        results = dict(pool.map([scenario_data(0.2)]))
    assert results[0]["metrics"]["status"] == "failed" and results[0]["metrics"]["error"] == pool.unable


def test_leaving_a_map_early_cancels_the_batches_not_done_and_lets_the_done_ones_go(dask_cluster):
    c = dask_cluster
    c.worker("w1")
    _wait_for_workers(c.address, 1)
    scenarios = [scenario_data(0.4, controller__eps_s=0.01 * (i + 1)) for i in range(4)]

    def batch_tasks(pool) -> list[str]:
        return [k for k in pool.client.run_on_scheduler(lambda dask_scheduler: list(dask_scheduler.tasks))
                if "cosim-batch" in str(k)]

    with cluster.open_pool(c.address, timeout=30) as pool:
        results = pool.map(scenarios)
        _, first = next(results)
        assert first["metrics"]["status"] == "ok" and len(batch_tasks(pool)) == 4
        results.close()  # as a Ctrl-C or a break leaves the loop
        deadline = time.monotonic() + 30
        while batch_tasks(pool) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert batch_tasks(pool) == []
