"""Benchmark of sweeps on Dask: scaling from 1 to 2 workers, and a projection to 100 and 1000.

    python benchmarks/bench_sweep.py [--reps 3] [--duration 5] [--baseline CHECKOUT]

The sweep is ``scenarios/sweeps/eps-bands.yaml`` (the switching law over a 4 x 4 grid of its bands)
with its runs cut to ``--duration`` seconds. Measured in one invocation, each figure the median of
``--reps`` repetitions, each sweep into a fresh folder, the one-way and two-way figures of each
comparison alternated within each repetition (the machine is shared and a VM's speed drifts from
minute to minute: the load average is printed before and after):

* the ceiling: one ``cosim run`` loop's rate, 1 / the median master loop (``wall_s``) of the
  sweep's runs run one after the other in this process;
* the machine's own parallel ceiling, without Dask: the sweep's runs as plain ``cosim run`` loops
  (``run_scenario``, one after the other) in one child process, against the same runs split
  between two child processes started together (each warmed by a run first): what two cores give
  two plain loops, against which the 2-worker speed-up of Dask is judged;
* warm cluster: a ``LocalCluster`` of 1 and one of 2 single-threaded workers, both up at once and
  each warmed by one sweep (imports, FMUs installed, C kernels compiled), then
  ``run_sweep(..., scheduler=address)`` on each in turn, once per repetition: the
  runs' part (``SweepResult.wall_s``: pool, probe, batches, files written by the client), and the
  call whole (planning, table and plots included); runs per second per worker as a fraction of
  the ceiling;
* the command on the warm cluster: ``cosim sweep --scheduler ADDRESS`` in a child process (its
  interpreter, imports, planning, the runs, the plots and its exit), alternated likewise;
* the whole command: ``cosim sweep --workers N`` in a child process, start-up, its own cluster
  and the plots included;
* with ``--baseline CHECKOUT`` (a worktree of an older commit, ``git worktree add ../old COMMIT``),
  the whole command of that checkout and of this one, alternated within each repetition: a
  change's gain measured side by side;
* the whole command's fixed part: the same command on the same 16 runs cut to
  :data:`FLOOR_DURATION` (the runs' own cost nearly nil): its interpreter, imports, FMUs checked,
  cluster, planning, table, figures and exit. With the fixed part ``S`` the same for 1 and 2
  workers and the runs ``R`` (1 worker) halved exactly, the speed-up ``(S + R) / (S + R/2)``
  reaches 1.5 only where ``S <= R / 2``: the benchmark prints both (an estimate: the fixed part
  and the runs are timed in separate blocks of the invocation);
* the costs behind the projection, on the warm 2-worker cluster: the per-run cost on a worker
  outside the master loop (``total_s - wall_s``), the round trip of an empty batch (the per-task
  cost as this machine sees it: client, scheduler, worker and back), the client's cost per run
  (unpickling is in the round trip; writing its files is timed here), and Dask's documented
  per-task cost of the scheduler, about 1 ms ("Each task suffers about 1ms of overhead",
  https://distributed.dask.org/en/latest/ , Motivation), which is serial in the scheduler.

Projection, for a sweep large enough to give every worker :data:`~cosim.studies.cluster.BATCHES_PER_WORKER`
full batches (``b`` runs each, capped by :data:`~cosim.studies.cluster.MAX_BATCH_STEPS`)::

    runs/s(W) = min( W / (t_run + t_overhead + t_task / b),   the workers
                     b / t_scheduler,                          the scheduler, 1 ms a task
                     1 / t_client )                            the client writing each run's files

and it stops scaling at the W where the first term meets the smaller of the other two.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

EPS_BANDS = ROOT / "scenarios" / "sweeps" / "eps-bands.yaml"
DASK_TASK_S = 1e-3  # https://distributed.dask.org/en/latest/ : "Each task suffers about 1ms of overhead"


def sweep_file(folder: Path, duration: float, file: str = "sweep.yaml") -> Path:
    """eps-bands.yaml with its runs cut to ``duration`` and its base given by absolute path."""
    data = yaml.safe_load(EPS_BANDS.read_text())
    data["name"] = f"{data['name']}-{duration:g}s"
    data["base"] = str((EPS_BANDS.parent / data["base"]).resolve())
    data["overrides"] = {**data.get("overrides", {}), "duration": duration}
    path = folder / file
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


#: each run's simulated time in the sweep that measures the whole command's fixed part (s)
FLOOR_DURATION = 0.01


def load() -> str:
    return "load average " + " / ".join(f"{v:.2f}" for v in os.getloadavg()) + f" on {os.cpu_count()} cores"


def ceiling(path: Path) -> tuple[float, list[float], int]:
    """1 / the median master loop of the sweep's runs, each run alone as ``cosim run`` does it;
    the loops; a run's macro steps."""
    from cosim import scenario as sc
    from cosim.execution.run import run_scenario
    from cosim.studies.cluster import n_steps
    from cosim.studies.sweep import plan

    runs = plan(path)[1]
    walls = [run_scenario(sc.from_data(run.data), keep_trace=False).metrics["wall_s"] for run in runs]
    return 1.0 / statistics.median(walls), walls, n_steps(runs[0].data)


def loop_child(path: Path, part: int, parts: int) -> None:
    """In a child process: run every ``parts``-th run of the sweep from ``part`` as ``cosim run``
    does, one after the other, once the parent says go (after a first run to warm up); print the
    time they took and their master loops as JSON."""
    from cosim import scenario as sc
    from cosim.execution.run import run_scenario
    from cosim.studies.sweep import plan

    runs = plan(path)[1][part::parts]
    run_scenario(sc.from_data(runs[0].data), keep_trace=False)  # imports, FMUs unzipped, C kernels loaded
    print("ready", flush=True)
    sys.stdin.readline()
    t0 = time.perf_counter()
    loops = [run_scenario(sc.from_data(run.data), keep_trace=False).metrics["wall_s"] for run in runs]
    print(json.dumps({"wall_s": time.perf_counter() - t0, "loops_s": loops}), flush=True)


def side_by_side(path: Path, parts: int) -> list[dict]:
    """The sweep's runs split between ``parts`` child processes (:func:`loop_child`) started
    together; each child's figures."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    children = [subprocess.Popen([sys.executable, __file__, "--loop-child", str(path), str(part), str(parts)],
                                 stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env)
                for part in range(parts)]
    try:
        for child in children:
            assert child.stdout.readline().strip() == "ready", "a loop child did not start"
        for child in children:
            child.stdin.write("go\n")
            child.stdin.flush()
        figures = [json.loads(child.stdout.readline()) for child in children]
    finally:
        for child in children:
            child.stdin.close()
            child.wait(timeout=900)
    assert all(child.returncode == 0 for child in children)
    return figures


def machine_ceiling(path: Path, reps: int) -> dict:
    """The sweep's runs as plain loops in one process and in two side by side: the medians over
    ``reps`` of the time for all of them (two processes: the later one to finish) and of the
    master loops."""
    alone, pair = [], []
    for _ in range(reps):  # alternated: a machine whose speed drifts affects both alike
        alone.append(side_by_side(path, 1))
        pair.append(side_by_side(path, 2))
    return {"alone_s": statistics.median(f[0]["wall_s"] for f in alone),
            "pair_s": statistics.median(max(c["wall_s"] for c in f) for f in pair),
            "loop_alone_s": statistics.median(x for f in alone for x in f[0]["loops_s"]),
            "loop_pair_s": statistics.median(x for f in pair for c in f for x in c["loops_s"])}


def warm_clusters(path: Path, sizes: tuple[int, ...], reps: int, tmp: Path) -> dict[int, dict]:
    """The runs' part and the whole call of ``reps`` sweeps on a warm cluster of each size in
    ``sizes``, all up at once and used in turn, one sweep each per repetition (a machine whose
    speed drifts, as a shared VM's does from minute to minute, then weighs on every size alike);
    with the costs behind the projection measured on the largest."""
    import contextlib

    from cosim.studies import cluster as cl
    from cosim.studies.sweep import plan, run_sweep, write_run

    with contextlib.ExitStack() as stack:
        address = {n: stack.enter_context(cl.local_cluster(n)).scheduler_address for n in sizes}
        for n in sizes:
            run_sweep(path, tmp / f"warm-{n}", scheduler=address[n], progress=False)
        runs_s: dict[int, list[float]] = {n: [] for n in sizes}
        call_s: dict[int, list[float]] = {n: [] for n in sizes}
        command_s: dict[int, list[float]] = {n: [] for n in sizes}
        for rep in range(reps):
            for n in sizes:
                t0 = time.perf_counter()
                result = run_sweep(path, tmp / f"w{n}-{rep}", scheduler=address[n], progress=False)
                call_s[n].append(time.perf_counter() - t0)
                runs_s[n].append(result.wall_s)
                assert result.ok == len(result.rows), result.rows
            for n in sizes:
                command_s[n].append(command(path, ["--scheduler", address[n]], tmp / f"wc{n}-{rep}"))
        figures = {n: {"runs_s": statistics.median(runs_s[n]), "call_s": statistics.median(call_s[n]),
                       "command_s": statistics.median(command_s[n]), "n_runs": len(result.rows)} for n in sizes}
        f = figures[max(sizes)]
        runs = plan(path)[1]
        with cl.open_pool(address[max(sizes)]) as pool:
            results = dict(pool.map([r.data for r in runs], want=("files",)))
            f["overhead_s"] = statistics.median(results[i]["total_s"] - results[i]["metrics"]["wall_s"]
                                                for i in results)
            f["loop_s"] = statistics.median(results[i]["metrics"]["wall_s"] for i in results)
            round_trips = []
            for _ in range(30):
                t0 = time.perf_counter()
                pool.client.submit(cl.run_batch, [], ("files",), pool.digest, pure=False).result()
                round_trips.append(time.perf_counter() - t0)
            f["task_s"] = statistics.median(round_trips)
        writes = []
        for rep in range(5):  # the median of 5 passes over the runs: one pass is 16 short calls
            t0 = time.perf_counter()
            for i, run in enumerate(runs):
                write_run(tmp / f"client-{rep}" / run.hash, run, results[i])
            writes.append((time.perf_counter() - t0) / len(runs))
        f["client_s"] = statistics.median(writes)
    return figures


def command(path: Path, options: list[str], out: Path, root: Path = ROOT) -> float:
    """Wall time of ``cosim sweep PATH OPTIONS --out OUT`` in a child process, start to exit, with
    the package of the checkout ``root``."""
    env = {**os.environ, "PYTHONPATH": str(root)}
    t0 = time.perf_counter()
    # in root: `python -m` puts the working folder first on sys.path, before PYTHONPATH
    proc = subprocess.run([sys.executable, "-m", "cosim", "sweep", str(path), *options, "--out", str(out)],
                          capture_output=True, text=True, env=env, timeout=900, cwd=root)
    wall = time.perf_counter() - t0
    assert proc.returncode == 0, proc.stderr
    return wall


def package_of(root: Path) -> Path:
    """Where a command run as :func:`command` runs it imports ``cosim`` from."""
    proc = subprocess.run([sys.executable, "-c", "import cosim; print(cosim.__file__)"], capture_output=True,
                          text=True, env={**os.environ, "PYTHONPATH": str(root)}, cwd=root, check=True)
    return Path(proc.stdout.strip()).resolve()


def whole_commands(path: Path, sizes: tuple[int, ...], reps: int, tmp: Path, roots: tuple[Path, ...] = (ROOT,)
                   ) -> dict[tuple[Path, int], float]:
    """Median wall time of ``cosim sweep --workers N`` (its own local cluster) in a child process,
    into fresh folders, for each checkout in ``roots`` and each N in ``sizes``, alternated within
    each repetition: ``{(root, N): s}``."""
    times: dict[tuple[Path, int], list[float]] = {(root, n): [] for root in roots for n in sizes}
    for k, root in enumerate(roots):
        where = package_of(root)
        assert where.is_relative_to(root.resolve()), f"a command in {root} would import cosim from {where}"
        if root != ROOT:  # a checkout's first command builds its FMUs and kernels: not timed
            command(path, ["--workers", "1"], tmp / f"cmd-{k}-warm", root)
    for rep in range(reps):
        for k, root in enumerate(roots):
            for n in sizes:
                times[root, n].append(command(path, ["--workers", str(n)], tmp / f"cmd-{k}-{n}-{rep}", root))
    return {key: statistics.median(t) for key, t in times.items()}


def projection(f: dict, n_steps: int) -> list[str]:
    from cosim.studies.cluster import MAX_BATCH_STEPS

    b = max(1, MAX_BATCH_STEPS // n_steps)
    per_run = f["loop_s"] + f["overhead_s"] + f["task_s"] / b
    scheduler = b / DASK_TASK_S
    client = 1.0 / f["client_s"]
    limit = min(scheduler, client)
    lines = [f"projection (a sweep of at least 4 batches of b = {b} runs per worker): a worker does "
             f"1 / ({f['loop_s'] * 1e3:.1f} + {f['overhead_s'] * 1e3:.1f} + {f['task_s'] * 1e3:.1f}/{b}) ms "
             f"= {1 / per_run:.1f} runs/s; the scheduler caps at b / 1 ms = {scheduler:.0f} runs/s, "
             f"the client at 1 / {f['client_s'] * 1e3:.2f} ms = {client:.0f} runs/s"]
    for w in (1, 2, 100, 1000):
        rate = min(w / per_run, limit)
        lines.append(f"  {w:>5} workers: {rate:9.1f} runs/s, {rate / (w / per_run):6.1%} of {w} x one worker")
    bound = "the client writing the runs' files" if client < scheduler else "the scheduler's 1 ms per task"
    lines.append(f"  stops scaling at about {limit * per_run:.0f} workers, bound by {bound}")
    return lines


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--reps", type=int, default=3)
    p.add_argument("--duration", type=float, default=5.0, help="each run's simulated time (s)")
    p.add_argument("--baseline", type=Path, metavar="CHECKOUT",
                   help="another checkout (a git worktree of an older commit) whose whole command is timed "
                        "alternately with this one's")
    p.add_argument("--loop-child", nargs=3, metavar=("SWEEP", "PART", "PARTS"), help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.loop_child:
        sweep, part, parts = args.loop_child
        loop_child(Path(sweep), int(part), int(parts))
        return
    print(f"before: {load()}")
    with tempfile.TemporaryDirectory(prefix="bench-sweep-") as tmp_name:
        tmp = Path(tmp_name)
        path = sweep_file(tmp, args.duration)
        rate, walls, n_steps = ceiling(path)
        print(f"{len(walls)} runs of {args.duration:g} s ({n_steps} steps); ceiling (one cosim run loop): "
              f"{rate:.1f} runs/s (median master loop {statistics.median(walls) * 1e3:.1f} ms)")
        machine = machine_ceiling(path, args.reps)
        warm = warm_clusters(path, (1, 2), args.reps, tmp)
        cmd = {n: s for (_, n), s in whole_commands(path, (1, 2), args.reps, tmp).items()}
        floor = {n: s for (_, n), s in whole_commands(sweep_file(tmp, FLOOR_DURATION, "floor.yaml"), (1, 2),
                                                     args.reps, tmp / "floor").items()}
        print(f"{'':<40}{'1 worker':>12}{'2 workers':>12}{'speed-up':>10}")
        rows = [("warm cluster, the runs", "runs_s"), ("warm cluster, the call (+plots)", "call_s")]
        for label, key in rows:
            a, b = warm[1][key], warm[2][key]
            print(f"{label:<40}{a:>11.2f}s{b:>11.2f}s{a / b:>9.2f}x")
        a, b = warm[1]["command_s"], warm[2]["command_s"]
        print(f"{'warm cluster, cosim sweep --scheduler':<40}{a:>11.2f}s{b:>11.2f}s{a / b:>9.2f}x")
        print(f"{'whole command, cosim sweep --workers':<40}{cmd[1]:>11.2f}s{cmd[2]:>11.2f}s{cmd[1] / cmd[2]:>9.2f}x")
        print(f"{f'whole command, runs of {FLOOR_DURATION:g} s':<40}{floor[1]:>11.2f}s{floor[2]:>11.2f}s"
              f"{floor[1] / floor[2]:>9.2f}x")
        r1 = warm[1]["runs_s"]
        print(f"the whole command's fixed part (its runs of {FLOOR_DURATION:g} s): {floor[1]:.2f} s with 1 worker, "
              f"{floor[2]:.2f} s with 2; with the runs ({r1:.2f} s on 1 warm worker) halved exactly, 1.5x needs "
              f"a fixed part of at most {r1 / 2:.2f} s; the fixed parts measured allow about "
              f"{(floor[1] + r1) / (floor[2] + r1 / 2):.2f}x")
        if args.baseline is not None:
            base = args.baseline.resolve()
            side = whole_commands(path, (1, 2), args.reps, tmp / "side", (base, ROOT))
            for root, label in ((base, f"baseline {base.name}"), (ROOT, "this checkout")):
                a, b = side[root, 1], side[root, 2]
                print(f"{f'whole command, {label}':<40}{a:>11.2f}s{b:>11.2f}s{a / b:>9.2f}x")
        machine_x = machine["alone_s"] / machine["pair_s"]
        dask_x = warm[1]["runs_s"] / warm[2]["runs_s"]
        print(f"the machine's parallel ceiling (no Dask): the {len(walls)} runs as plain loops take "
              f"{machine['alone_s']:.2f} s in one process, {machine['pair_s']:.2f} s split between two side by "
              f"side: {machine_x:.2f}x (master loop {machine['loop_alone_s'] * 1e3:.1f} ms alone, "
              f"{machine['loop_pair_s'] * 1e3:.1f} ms side by side); Dask's 2-worker speed-up of the runs, "
              f"{dask_x:.2f}x, is {dask_x / machine_x:.0%} of it")
        for n in (1, 2):
            per_worker = warm[n]["n_runs"] / warm[n]["runs_s"] / n
            print(f"{n} worker(s): {per_worker:.1f} runs/s per worker = {per_worker / rate:.2f} of the ceiling")
        f = warm[2]
        print(f"costs: master loop {f['loop_s'] * 1e3:.1f} ms a run; on the worker outside it "
              f"{f['overhead_s'] * 1e3:.2f} ms a run; an empty batch's round trip {f['task_s'] * 1e3:.2f} ms; "
              f"the client writing a run's files {f['client_s'] * 1e3:.2f} ms; Dask's documented per-task "
              f"cost {DASK_TASK_S * 1e3:.0f} ms")
        print("\n".join(projection(f, n_steps)))
    print(f"after: {load()}")


if __name__ == "__main__":
    main()
