"""The figures' reducer (min, max and mean per pixel column), the figure formats, and the figures
of a run drawn from the reduced data rather than from the trace."""

from __future__ import annotations

import itertools
import os
import subprocess
import sys
import threading
from functools import partial
from pathlib import Path

import numpy as np
import pytest

from cosim import scenario as sc
from cosim.reports import plots
from cosim.reports.plots import Envelope, FigureData
from cosim.studies import golden

from . import forks as fork_checks
from .forks import counting_forks, reaped
from .mock import PDController, mock_bench
from .test_master import small_scenario

ROOT = Path(__file__).resolve().parents[2]


def column_slices(n: int, columns: int) -> list[slice]:
    """Column c holds the samples k with c <= k * columns / n < c + 1, found without the reducer's formula."""
    bounds = [int(np.ceil(c * n / columns)) for c in range(columns + 1)]
    return [slice(a, b) for a, b in itertools.pairwise(bounds)]


def feed(env: Envelope, values: dict[str, np.ndarray], sizes) -> Envelope:
    k0 = 0
    for size in sizes:
        env.add(k0, {s: v[k0:k0 + size] for s, v in values.items()})
        k0 += size
    return env


@pytest.fixture
def chattering():
    rng = np.random.default_rng(7)
    n = 10_007  # not a multiple of the columns: columns of two lengths
    t = np.arange(n) * 1e-3
    u = np.sign(rng.standard_normal(n)) * 3.0 + np.sin(t)  # a chattering command
    return {"time": t, "u": u, "y": np.cos(t)}


def test_min_max_and_mean_per_column_are_numpys_over_the_same_slices(chattering):
    n, columns = chattering["time"].size, 97
    env = feed(Envelope(("time", "u", "y"), 0, n, columns), chattering, [n])
    slices = column_slices(n, columns)
    for s in ("u", "y"):
        np.testing.assert_array_equal(env.min(s), [chattering[s][sl].min() for sl in slices])
        np.testing.assert_array_equal(env.max(s), [chattering[s][sl].max() for sl in slices])
        np.testing.assert_allclose(env.mean(s), [chattering[s][sl].mean() for sl in slices], rtol=1e-12)
    np.testing.assert_allclose(env.mean("time"), [chattering["time"][sl].mean() for sl in slices], rtol=1e-12)


def test_a_one_sample_peak_survives_the_reduction(chattering):
    n, k_peak = chattering["time"].size, 4321
    values = {**chattering, "u": np.zeros(n)}
    values["u"][k_peak] = 9.5
    env = feed(Envelope(("time", "u"), 0, n, 50), values, [n])
    column = int(env.column(np.array([k_peak]))[0])
    assert env.max("u")[column] == 9.5 and np.count_nonzero(env.max("u")) == 1
    assert env.mean("u")[column] == pytest.approx(9.5 / (column_slices(n, 50)[column].stop
                                                         - column_slices(n, 50)[column].start))


def test_chunk_boundaries_do_not_matter(chattering):
    n = chattering["time"].size
    whole = feed(Envelope(("time", "u", "y"), 0, n, 200), chattering, [n])
    rng = np.random.default_rng(3)
    sizes = list(rng.integers(1, 160, size=100))  # some shorter than a column (50 samples), some longer
    sizes.append(n - sum(sizes))
    assert sizes[-1] > 0
    chunked = feed(Envelope(("time", "u", "y"), 0, n, 200), chattering, sizes)
    for s in ("u", "y"):
        np.testing.assert_array_equal(chunked.min(s), whole.min(s))
        np.testing.assert_array_equal(chunked.max(s), whole.max(s))
        np.testing.assert_allclose(chunked.mean(s), whole.mean(s), rtol=1e-12)


def test_a_window_keeps_every_sample_when_shorter_than_its_columns(chattering):
    n = chattering["time"].size
    env = feed(Envelope(("time", "u"), 2000, 2500, 20_000), chattering, [3000] * 3 + [n - 9000])
    np.testing.assert_array_equal(env.mean("u"), chattering["u"][2000:2500])
    np.testing.assert_array_equal(env.min("u"), env.max("u"))


def test_a_run_cut_short_leaves_its_last_columns_out_and_a_nan_shows_as_a_gap(chattering):
    n = chattering["time"].size
    values = {**chattering, "y": chattering["y"].copy()}
    values["y"][5] = np.nan
    env = feed(Envelope(("time", "y"), 0, n, 100), {s: v[:n // 2] for s, v in values.items()}, [n // 2])
    assert env.filled.sum() == 50 and env.mean("time").max() < values["time"][n // 2]
    assert np.isnan(env.min("y")[0]) and np.isnan(env.mean("y")[0]) and not np.isnan(env.min("y")[1:]).any()


def run_with_figures(tmp_path, **output):
    """A short run on the mock bench into ``tmp_path``, figures on, the trace not kept in memory."""
    from cosim.execution.run import run_scenario
    from cosim.reports.run_figures import RUN_FIGURES

    scen = small_scenario(output={"plots": True, "every": 1, **output})
    result = run_scenario(scen, tmp_path, slaves=(mock_bench(), None), controller=PDController(scen.step),
                          keep_trace=False, figures=RUN_FIGURES)
    return scen, result


def test_a_run_draws_its_figures_from_the_reduced_data_without_keeping_the_trace(tmp_path):
    scen, result = run_with_figures(tmp_path)
    assert result.ok and result.trace["time"].size == 0  # nothing kept in memory
    names = {p.name for p in result.files}
    for fig in ("fig2_F_ext", "fig3_position", "fig4_error", "fig5_command", "fig6_alpha_zoom",
                "fig7_overview", "chambers"):
        assert f"{fig}.png" in names and (tmp_path / f"{fig}.png").read_bytes()[:4] == b"\x89PNG"
    # what was drawn is the run's every sample reduced per column: the trace on disk says the same
    trace = golden.read_trace(tmp_path / "trace.csv")
    env = result.figures.run
    assert env.columns == min(plots.COLUMNS, scen.n_steps)
    slices = column_slices(scen.n_steps, env.columns)
    for s in ("y", "e", "u", "F_ext"):
        np.testing.assert_allclose(env.max(s), [trace[s][sl].max() for sl in slices], rtol=1e-15, atol=0)
        np.testing.assert_allclose(env.min(s), [trace[s][sl].min() for sl in slices], rtol=1e-15, atol=0)


def test_output_figure_format_chooses_the_files_format(tmp_path):
    run_with_figures(tmp_path, figure_format="svg")
    written = sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(("fig", "chambers")))
    assert len(written) == 7 and all(name.endswith(".svg") for name in written)
    assert all((tmp_path / name).read_bytes()[:5] == b"<?xml" for name in written)
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".part")]


def test_an_unknown_figure_format_is_refused_naming_the_key(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("name: x\noutput:\n  figure_format: jpg\n")
    with pytest.raises(sc.ScenarioError) as info:
        sc.load(path)
    assert ":3: output.figure_format:" in str(info.value) and "\n" not in str(info.value)


def test_a_run_too_short_for_the_zoom_says_so_in_fig6(tmp_path):
    scen = small_scenario()
    data = FigureData.for_scenario(scen)
    assert not data.zoom_planned and data.zoom.columns == 1
    t = np.arange(scen.n_steps) * scen.step
    data.run.add(0, {s: np.sin(t) if s != "time" else t for s in plots.RUN_SIGNALS})
    plots.FIGURES["fig6_alpha_zoom"](data, tmp_path, "svg")
    assert "the run ends before 22.5 s" in (tmp_path / "fig6_alpha_zoom.svg").read_text()
    with pytest.raises(ValueError, match="figure format 'jpg'"):
        plots.paper_figures(data, tmp_path, "jpg")


def reduced_data() -> FigureData:
    """The reduced data of a 2 s run (every signal a sine), without running anything."""
    scen = small_scenario(duration=2.0)
    data = FigureData.for_scenario(scen)
    t = np.arange(scen.n_steps) * scen.step
    data.run.add(0, {s: np.sin(t) if s != "time" else t for s in plots.RUN_SIGNALS})
    return data


@pytest.fixture
def reduced():
    return reduced_data()


def test_figures_drawn_on_one_reused_figure_are_those_drawn_each_alone(tmp_path, reduced):
    from PIL import Image

    # a fixed y range (the zoom's) between two autoscaled ones, and ranges of every size
    names = ["fig3_position", "fig6_alpha_zoom", "chambers", "fig5_command"]
    alone, reused = tmp_path / "alone", tmp_path / "reused"
    alone.mkdir()
    reused.mkdir()
    for name in names:
        plots.FIGURES[name](reduced, alone, "png")
    with plots._sheets():
        for name in names:
            plots.FIGURES[name](reduced, reused, "png")
    for name in names:
        a, b = (np.asarray(Image.open(folder / f"{name}.png")) for folder in (alone, reused))
        assert a.shape == b.shape and np.array_equal(a, b), name


def stub(data, out, fmt, name="stub"):
    """A figure drawn in no time: the tests of the drawing's control flow need no drawing."""
    path = out / f"{name}.{fmt}"
    path.write_text("stub")
    return path


def in_a_new_interpreter(check: str, folder: Path) -> dict:
    """What ``check`` (a function of this module) reports, run in a new interpreter on ``folder``."""
    return fork_checks.in_a_new_interpreter("test_plots", check, folder)


def forked_drawing(folder: str) -> dict:
    forks = counting_forks()
    files = plots.paper_figures(reduced_data(), Path(folder), "pdf")
    return {"forks": len(forks), "reaped": all(map(reaped, forks)), "files": [p.name for p in files]}


def test_a_forked_child_draws_half_the_figures_and_the_files_are_whole(tmp_path):
    report = in_a_new_interpreter("forked_drawing", tmp_path)
    assert report["forks"] == 1 and report["reaped"]
    assert report["files"] == [f"{name}.pdf" for name in plots.FIGURES]
    assert all((tmp_path / name).read_bytes()[:4] == b"%PDF" for name in report["files"])
    assert not list(tmp_path.glob(".*.part"))


def stub_all(monkeypatch) -> None:
    for name in plots.FIGURES:
        monkeypatch.setitem(plots.FIGURES, name, partial(stub, name=name))


def test_with_another_thread_alive_the_figures_are_drawn_without_forking(tmp_path, reduced, monkeypatch):
    stub_all(monkeypatch)
    monkeypatch.setattr(os, "fork", lambda: pytest.fail("forked with a thread alive"))
    release = threading.Event()
    other = threading.Thread(target=release.wait)
    other.start()
    try:
        files = plots.paper_figures(reduced, tmp_path, "svg")
    finally:
        release.set()
        other.join()
    assert [p.name for p in files] == [f"{name}.svg" for name in plots.FIGURES]


def stub_figures(**broken) -> None:
    """Every figure a stub, but those given, each replaced by a function raising the exception given."""
    def raising(exc, data, out, fmt):
        raise exc

    for name in plots.FIGURES:
        plots.FIGURES[name] = partial(raising, broken[name]) if name in broken else partial(stub, name=name)


def failing_child(folder: str) -> dict:
    forks = counting_forks()
    stub_figures(fig7_overview=RuntimeError("the overview cannot be drawn"))
    try:
        plots.paper_figures(reduced_data(), Path(folder))
    except RuntimeError as exc:
        return {"forks": len(forks), "reaped": all(map(reaped, forks)), "error": str(exc)}
    return {"forks": len(forks), "error": None}


def test_a_figure_failing_in_the_child_raises_its_error_in_the_parent(tmp_path):
    report = in_a_new_interpreter("failing_child", tmp_path)
    assert report == {"forks": 1, "reaped": True, "error": "the overview cannot be drawn"}


def interrupted_parent(folder: str) -> dict:
    forks = counting_forks()
    stub_figures(fig3_position=KeyboardInterrupt())  # the parent's first figure
    try:
        plots.paper_figures(reduced_data(), Path(folder))
    except KeyboardInterrupt:
        return {"forks": len(forks), "reaped": all(map(reaped, forks)), "interrupted": True}
    return {"forks": len(forks), "interrupted": False}


def test_ctrl_c_in_the_parent_stops_the_child_and_leaves_no_temporary_file(tmp_path):
    report = in_a_new_interpreter("interrupted_parent", tmp_path)
    assert report == {"forks": 1, "reaped": True, "interrupted": True}
    assert not list(tmp_path.glob(".*.part"))


# The drawing process of `cosim run` (cosim.reports.drawing), each check in a new interpreter:
# the process forks only where no other thread is alive.

def drawn_by_the_drawing_process(folder: str) -> dict:
    from PIL import Image

    from cosim.reports import drawing

    drawing.start(["run", "--out", folder])
    pid = drawing._DRAWER.pid
    there = Path(folder) / "there"
    there.mkdir()
    files = drawing.draw(reduced_data(), there, "png")
    here = plots.paper_figures(reduced_data(), Path(folder), "png")  # this process draws them too
    same = [np.array_equal(np.asarray(Image.open(a)), np.asarray(Image.open(b))) for a, b in zip(files, here)]
    return {"pid": pid, "me": os.getpid(), "reaped": reaped(pid), "files": [p.name for p in files],
            "same": same, "again": drawing.running()}


def test_the_drawing_process_draws_the_figures_this_process_would(tmp_path):
    report = in_a_new_interpreter("drawn_by_the_drawing_process", tmp_path)
    assert report["pid"] != report["me"] and report["reaped"] and not report["again"]
    assert report["files"] == [f"{name}.png" for name in plots.FIGURES]
    assert report["same"] == [True] * len(plots.FIGURES)  # pixel for pixel
    assert not list(tmp_path.glob("**/.*.part"))


def a_dead_drawing_process(folder: str) -> dict:
    import signal

    from cosim.reports import drawing

    drawing.start(["run"])
    os.kill(drawing._DRAWER.pid, signal.SIGKILL)
    stub_figures()
    return {"files": [p.name for p in drawing.draw(reduced_data(), Path(folder), "svg")]}


def test_a_drawing_process_that_died_leaves_the_figures_to_the_run(tmp_path):
    assert in_a_new_interpreter("a_dead_drawing_process", tmp_path) == {
        "files": [f"{name}.svg" for name in plots.FIGURES]}



def a_hung_drawing_process(folder: str) -> dict:
    import signal
    import time

    from cosim.reports import drawing

    drawing.start(["run"])
    pid = drawing._DRAWER.pid
    os.kill(pid, signal.SIGSTOP)  # alive, but it will never answer
    drawing.ANSWER_TIMEOUT_S = 1.0
    stub_figures()
    t0 = time.monotonic()
    files = drawing.draw(reduced_data(), Path(folder), "svg")
    return {"files": [p.name for p in files], "reaped": reaped(pid), "waited": time.monotonic() - t0}


def test_a_hung_drawing_process_is_stopped_and_the_run_draws_the_figures(tmp_path):
    report = in_a_new_interpreter("a_hung_drawing_process", tmp_path)
    assert report["files"] == [f"{name}.svg" for name in plots.FIGURES] and report["reaped"]
    assert 1.0 <= report["waited"] < 30

def a_failing_drawing_process(folder: str) -> dict:
    from cosim.reports import drawing

    drawing.start(["run"])
    pid = drawing._DRAWER.pid
    try:
        drawing.draw(reduced_data(), Path(folder), "bmp")
    except drawing.FigureError as exc:
        return {"error": str(exc), "reaped": reaped(pid)}
    return {"error": None}


def test_the_drawing_process_s_error_reaches_the_run_with_its_type(tmp_path):
    assert in_a_new_interpreter("a_failing_drawing_process", tmp_path) == {
        "error": "ValueError: figure format 'bmp': must be one of png, svg, pdf", "reaped": True}


def ctrl_c_while_the_drawing_process_draws(folder: str) -> dict:
    import signal
    import time

    from cosim.reports import drawing

    drawing.start(["run"])
    pid = drawing._DRAWER.pid
    out = Path(folder)

    def interrupt_once_it_draws() -> None:  # its first temporary file: it is drawing
        deadline = time.monotonic() + 60
        while not list(out.glob(".*.part")) and time.monotonic() < deadline:
            time.sleep(0.002)
        os.kill(os.getpid(), signal.SIGINT)

    threading.Thread(target=interrupt_once_it_draws, daemon=True).start()
    try:
        drawing.draw(reduced_data(), out, "pdf")
    except KeyboardInterrupt:
        left = sorted(p.name for p in out.iterdir())
        time.sleep(1.5)  # a child still drawing would write more meanwhile
        return {"interrupted": True, "reaped": reaped(pid), "left": left,
                "later": sorted(p.name for p in out.iterdir())}
    return {"interrupted": False}


def test_ctrl_c_while_the_drawing_process_draws_stops_it_and_its_child(tmp_path):
    report = in_a_new_interpreter("ctrl_c_while_the_drawing_process_draws", tmp_path)
    assert report["interrupted"] and report["reaped"]
    assert not [n for n in report["left"] if n.endswith(".part")]
    assert report["later"] == report["left"]  # nothing written after the stop
    assert len(report["left"]) < len(plots.FIGURES)


def test_cosim_run_without_figures_leaves_no_drawing_process(tmp_path):
    path = tmp_path / "quiet.yaml"
    path.write_text(f"extends: {ROOT / 'scenarios' / 'paper' / 'switching.yaml'}\nname: quiet\n"
                    "duration: 0.05\noutput:\n  plots: false\n")
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "cosim", "run", str(path), "--out", str(out)], capture_output=True,
                          text=True, timeout=300, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    assert not list(out.glob("*.png"))
    mine = []
    for cmdline in Path("/proc").glob("[0-9]*/cmdline"):
        try:
            if str(out).encode() in cmdline.read_bytes():
                mine.append(cmdline.parent.name)
        except OSError:
            pass  # a process that ended meanwhile
    assert not mine  # the drawing process ended with the run


def test_the_busiest_window_is_found_whatever_the_chunks():
    from cosim.reports.plots import BusiestWindow

    rng = np.random.default_rng(7)
    n, length = 10_000, 500
    alpha = np.ones(n)
    alpha[3000:3500:7] = 0.0  # window 6 switches most (two changes per zero)
    alpha[8000:8500:50] = 0.0
    time = np.arange(n) * 2e-4
    for cuts in ([n], [*sorted(rng.choice(np.arange(1, n), 40, replace=False).tolist()), n]):
        window, k = BusiestWindow("alpha", length), 0
        for end in cuts:
            window.add(k, {"time": time[k:end], "alpha": alpha[k:end]})
            k = end
        k0, t, values = window.best
        assert k0 == 3000 and np.array_equal(values, alpha[3000:3500]) and np.array_equal(t, time[3000:3500])
        assert window.best_changes == np.count_nonzero(np.diff(alpha[3000:3500]))
        env = window.envelope(20_000)
        assert env.columns == 500 and np.array_equal(env.mean("alpha"), alpha[3000:3500])
    flat = BusiestWindow("alpha", length)
    flat.add(0, {"time": time, "alpha": np.ones(n)})
    assert flat.envelope(20_000) is None
