"""A sweep's figures (cosim.reports.sweep_figures): one per core where the process can fork, and
drawn by the drawing process a `cosim sweep` forks at its start (cosim.reports.drawing).

The checks that fork run in a new interpreter: a process forks only where no other thread is
alive, which the test process need not be (a Dask cluster of an earlier test leaves threads)."""

from __future__ import annotations

import os
import signal
from pathlib import Path

import numpy as np

from cosim.reports import sweep_figures as sf

from . import forks as fork_checks
from .forks import counting_forks, reaped


def table() -> sf.SweepFigures:
    """A grid sweep's table of two bases: positive metrics, one run failed, one without alpha."""
    rng = np.random.default_rng(7)
    rows = []
    for base in ("paper-switching", "paper-twisting"):
        for i, eps in enumerate((0.01, 0.02, 0.04)):
            rows.append({"hash": f"{base}-{i}", "index": i, "base": base, "controller.eps_s": eps,
                         "energy": float(rng.uniform(50, 150)), "mean_abs_error": float(rng.uniform(1e-4, 1e-3)),
                         "std_u": float(rng.uniform(0.5, 2.0)), "mean_alpha": float(rng.uniform(0, 1)),
                         "status": "ok", "error": None, "wall_s": 0.1})
    rows[2] |= {"status": "failed", "error": "RuntimeError: test", "energy": None, "mean_abs_error": None}
    rows[4]["mean_alpha"] = float("nan")
    return sf.SweepFigures("test-grid", rows, ("controller.eps_s",), grid=True)


def in_a_new_interpreter(check: str, folder: Path) -> dict:
    return fork_checks.in_a_new_interpreter("test_sweep_figures", check, folder, timeout=300)


def pixels(path: Path) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(path))


def drawn_here_with_a_child(folder: str) -> dict:
    forks = counting_forks()
    files = sf.write(table(), Path(folder))
    return {"forks": len(forks), "reaped": all(map(reaped, forks)), "files": [p.name for p in files]}


def test_a_child_draws_the_spread_while_the_process_draws_the_front_and_both_are_whole(tmp_path):
    report = in_a_new_interpreter("drawn_here_with_a_child", tmp_path)
    assert report == {"forks": 1, "reaped": True, "files": ["pareto.png", "spread.png"]}
    for name in report["files"]:
        assert pixels(tmp_path / name).shape[2] in (3, 4)
    assert not list(tmp_path.glob(".*.part"))


def test_with_another_thread_alive_both_are_drawn_here_and_equal_the_forked_ones(tmp_path):
    import threading

    forked = tmp_path / "forked"
    forked.mkdir()
    in_a_new_interpreter("drawn_here_with_a_child", forked)
    stop = threading.Event()
    alive = threading.Thread(target=stop.wait, daemon=True)
    alive.start()
    try:
        forks = []
        fork = os.fork
        os.fork = lambda: forks.append(1) or fork()
        try:
            files = sf.write(table(), tmp_path)
        finally:
            os.fork = fork
    finally:
        stop.set()
    assert forks == [] and [p.name for p in files] == ["pareto.png", "spread.png"]
    for name in ("pareto.png", "spread.png"):
        assert np.array_equal(pixels(tmp_path / name), pixels(tmp_path / "forked" / name)), name


def test_a_sweep_with_no_run_ok_has_no_figure(tmp_path):
    data = table()
    none_ok = sf.SweepFigures(data.name, [r | {"status": "failed"} for r in data.rows], data.swept, data.grid)
    assert sf.write(none_ok, tmp_path) == [] and not list(tmp_path.iterdir())


def drawn_by_the_drawing_process(folder: str) -> dict:
    from cosim.reports import drawing

    drawing.start(["sweep", "sweep.yaml"])
    pid = drawing._DRAWER.pid
    there = Path(folder) / "there"
    there.mkdir()
    files = drawing.draw_sweep(table(), there)
    here = sf.write(table(), Path(folder))
    same = [bool(np.array_equal(pixels(a), pixels(b))) for a, b in zip(files, here, strict=True)]
    return {"pid": pid, "me": os.getpid(), "reaped": reaped(pid), "files": [p.name for p in files],
            "same": same, "again": drawing.running()}


def test_the_drawing_process_of_a_sweep_draws_the_figures_this_process_would(tmp_path):
    report = in_a_new_interpreter("drawn_by_the_drawing_process", tmp_path)
    assert report["pid"] != report["me"] and report["reaped"] and not report["again"]
    assert report["files"] == ["pareto.png", "spread.png"]
    assert report["same"] == [True, True]  # pixel for pixel
    assert not list(tmp_path.glob("**/.*.part"))


def a_dead_drawing_process(folder: str) -> dict:
    from cosim.reports import drawing

    drawing.start(["sweep", "sweep.yaml"])
    os.kill(drawing._DRAWER.pid, signal.SIGKILL)
    return {"files": [p.name for p in drawing.draw_sweep(table(), Path(folder))]}


def test_a_drawing_process_that_died_leaves_the_sweep_s_figures_to_the_sweep(tmp_path):
    assert in_a_new_interpreter("a_dead_drawing_process", tmp_path) == {"files": ["pareto.png", "spread.png"]}
    assert all(pixels(tmp_path / name).size for name in ("pareto.png", "spread.png"))


def which_commands_fork(folder: str) -> dict:
    from cosim.reports import drawing

    forks = {}
    for argv in (["validate", "x.yaml"], ["sweep", "--help"], [], ["calibrate", "c.yaml"], ["sweep", "s.yaml"],
                 ["run"]):
        drawing.start(argv)
        forks[" ".join(argv)] = drawing.running()
        drawing.dismiss()
    return forks


def test_only_a_run_and_a_sweep_fork_a_drawing_process(tmp_path):
    assert in_a_new_interpreter("which_commands_fork", tmp_path) == {
        "validate x.yaml": False, "sweep --help": False, "": False, "calibrate c.yaml": False,
        "sweep s.yaml": True, "run": True}


def test_the_front_labels_stay_in_the_axes_and_apart(tmp_path, monkeypatch):
    """Twelve front points crowded at the top left and reaching the right edge (the eps-bands
    sweep's shape): every label drawn inside the axes, none over another."""
    energy = np.geomspace(1.0, 400.0, 12)
    error = np.concatenate([np.geomspace(1e-2, 8e-3, 8), np.geomspace(7e-3, 1e-4, 4)])
    rows = [{"base": "paper-switching", "status": "ok", "energy": float(x), "mean_abs_error": float(y),
             "std_u": 1.0, "mean_alpha": 0.5, "controller.eps_s": 0.001 * (i + 1), "controller.eps_sd": 0.9 * (i + 1)}
            for i, (x, y) in enumerate(zip(energy, error, strict=True))]
    data = sf.SweepFigures("crowded", rows, ("controller.eps_s", "controller.eps_sd"), grid=True)
    kept = {}
    original = sf._label_points

    def spy(fig, ax, points, labels):
        kept["texts"] = original(fig, ax, points, labels)
        kept["fig"], kept["ax"] = fig, ax
        return kept["texts"]

    monkeypatch.setattr(sf, "_label_points", spy)
    sf.pareto(data, tmp_path)
    renderer = kept["fig"].canvas.get_renderer()
    axes = kept["ax"].get_window_extent(renderer)
    boxes = [t.get_window_extent(renderer) for t in kept["texts"]]
    assert len(boxes) == 12
    for i, box in enumerate(boxes):
        assert axes.x0 <= box.x0 and box.x1 <= axes.x1 and axes.y0 <= box.y0 and box.y1 <= axes.y1, i
        assert not any(box.overlaps(other) for other in boxes[:i]), i
