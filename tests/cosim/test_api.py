"""The Python API (docs/python.md): its examples as written, the tutorial notebook, and what it promises."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import cosim
from cosim import cli
from cosim import scenario as sc

ROOT = Path(__file__).resolve().parents[2]
PYTHON_MD = ROOT / "docs" / "python.md"
TUTORIAL = ROOT / "docs" / "tutorial.ipynb"


def examples() -> list[str]:
    return re.findall(r"```python\n(.*?)```", PYTHON_MD.read_text(encoding="utf-8"), re.S)


def test_the_docs_have_examples():
    assert len(examples()) >= 5


@pytest.mark.parametrize("index", range(len(examples())))
def test_each_example_of_python_md_runs_as_written_from_any_folder(index, tmp_path):
    proc = subprocess.run([sys.executable, "-c", examples()[index]], capture_output=True, text=True,
                          cwd=tmp_path, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stdout.strip(), "every example prints what it shows"
    assert list(tmp_path.iterdir()) == [], "without out=, nothing is written"


def test_the_tutorial_runs_and_is_stored_without_outputs(tmp_path):
    nbformat = pytest.importorskip("nbformat", reason="nbformat is in the test extras: pip install -e '.[test]'")
    nbclient = pytest.importorskip("nbclient", reason="nbclient is in the test extras: pip install -e '.[test]'")
    stored = json.loads(TUTORIAL.read_text(encoding="utf-8"))
    code = [c for c in stored["cells"] if c["cell_type"] == "code"]
    assert code and all(not c["outputs"] and c["execution_count"] is None for c in code)
    nb = nbformat.reads(TUTORIAL.read_text(encoding="utf-8"), as_version=4)
    nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                            resources={"metadata": {"path": str(tmp_path)}}).execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    images = [sum("image/png" in o.get("data", {}) for o in c.outputs) for c in nb.cells if c.cell_type == "code"]
    plotting = [i for i, c in enumerate(c for c in nb.cells if c.cell_type == "code") if ".plot" in c.source]
    # each figure shown once, the sweep's too: a sweep run in the notebook leaves its inline backend alone
    assert [images[i] for i in plotting] == [1] * len(plotting) and len(plotting) >= 2, images


@pytest.fixture(scope="module")
def short():
    return cosim.run("paper/switching", duration=0.4, controller={"k1": 2500.0})


def test_run_with_overrides_is_the_file_with_those_keys(short, tmp_path):
    assert short.ok and short.scenario.controller.k1 == 2500.0 and short.scenario.duration == 0.4
    variant = tmp_path / "variant.yaml"
    variant.write_text("name: variant\nextends: paper/switching.yaml\nduration: 0.4\ncontroller: {k1: 2500.0}\n")
    from_file = cosim.run(variant)
    for key in ("energy", "mean_abs_error", "std_u", "mean_alpha"):
        assert from_file.metrics[key] == short.metrics[key], key


def test_the_trace_is_a_dataframe_indexed_by_time(short):
    trace = short.trace
    assert trace.index.name == "time" and len(trace) == short.metrics["steps"] == 2000
    assert np.array_equal(trace.index.to_numpy(), short.run.trace["time"])
    assert np.array_equal(trace["e_y"].to_numpy(), short.run.trace["e"])  # docs/model.md §7's e_y
    assert np.array_equal(trace["e_y"], trace["y"] - trace["y_ref"])  # computed so: the same bits
    assert "e" not in trace.columns
    assert set(cosim.api.TRACE_UNITS) <= set(trace.columns)


def test_plot_overlays_a_second_run(short):
    other = cosim.run("paper/switching", duration=0.4)
    fig = short.plot(label="a")
    assert other.plot(fig, label="b") is fig
    assert len(fig.axes) == 4 and len(fig.axes[0].lines) == 3  # y_ref, a, b


def test_every_problem_is_listed_in_one_exception():
    with pytest.raises(cosim.ScenarioError) as info:
        cosim.run("paper/switching", controller={"k1": -1.0, "k2": "fast"}, step=3.3e-4)
    lines = str(info.value).splitlines()
    assert len(lines) == 3, lines
    assert any("controller.k1" in line and "must be > 0" in line for line in lines)
    assert any("controller.k2" in line for line in lines)
    assert any(line.split(": ")[1] == "step" for line in lines)  # reported with the others, not alone


def test_an_impossible_copy_never_reaches_a_run():
    scenario = cosim.load("paper/twisting")
    with pytest.raises(cosim.ScenarioError, match=r"duration|step"):
        scenario.model_copy(update={"duration": 1.00003})
    with pytest.raises(cosim.ScenarioError, match="controller"):
        scenario.model_copy(update={"controller": {"type": "no-such-law"}})
    copy = scenario.model_copy(update={"duration": 2.0})
    assert copy.n_steps == 10000 and copy.controller == scenario.controller
    assert scenario.model_copy() == scenario


def test_a_copy_merges_as_a_variant_file_does():
    twisting = cosim.load("paper/twisting", duration=1.0)
    copy = twisting.model_copy(update={"controller": {"k1": 2500.0}})
    assert copy.controller.type == "twisting" and copy.controller.k1 == 2500.0
    assert copy.controller.k2 == twisting.controller.k2 and copy.controller.lam == twisting.controller.lam
    with pytest.raises(cosim.ScenarioError, match=r"bench\.F_s"):  # the bench's cross-checks see the whole bench
        twisting.model_copy(update={"bench": {"F_c": 50.0}})
    assert twisting.model_copy(update={"bench": {"F_c": 100.0}}).bench == {**twisting.bench, "F_c": 100.0}


def test_an_overridden_duration_is_blamed_not_the_files_step():
    with pytest.raises(cosim.ScenarioError) as info:
        cosim.load("paper/switching", duration=1.00003)
    assert str(info.value).startswith("override: duration: must be a whole number of steps"), str(info.value)


def test_a_loaded_scenario_takes_overrides():
    scenario = cosim.load("paper/linear", duration=1.0)
    again = cosim.load(scenario, controller={"k1": 1000.0})
    assert again.controller.k1 == 1000.0 and again.duration == 1.0 and again.controller.type == "linear"


def test_shipped_names_are_found_from_any_folder(monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    for name in ("paper/switching", "paper/switching.yaml", "sweeps/eps-bands", "calibration/synthetic.yaml"):
        assert sc.find(name).is_file()
    with pytest.raises(sc.ScenarioError, match="no such scenario file"):
        sc.find("paper/nope")
    local = tmp_path / "paper" / "switching.yaml"  # a file of the user's own comes first
    local.parent.mkdir()
    local.write_text("name: mine\nextends: paper/switching.yaml\nduration: 0.2\n")
    assert sc.find("paper/switching") == Path("paper/switching.yaml")
    assert cosim.load("paper/switching").name == "mine"


@pytest.mark.parametrize("written", ["scenarios/sweeps/robustness.yaml", "scenarios/paper/switching",
                                     "scenarios/calibration/paper-fidelity.yaml"])
def test_the_docs_paths_from_the_checkout_work_from_any_folder(monkeypatch, tmp_path, capsys, written):
    """docs/sweeps.md, docs/reproduction.md and the README write `cosim sweep
    scenarios/sweeps/robustness.yaml`: run from a folder outside the checkout (a new user's pass,
    issue 27) it was no such file."""
    monkeypatch.chdir(tmp_path)
    assert sc.find(written) == sc.SCENARIO_ROOT / Path(written).relative_to("scenarios").with_suffix(".yaml")
    assert cli.main(["validate", written]) == 0, capsys.readouterr().err


def test_the_python_sweep_and_calibration_readers_take_the_names_too(monkeypatch, tmp_path):
    """docs/sweeps.md's `plan("scenarios/sweeps/eps-bands.yaml")`, from a folder outside the checkout."""
    from cosim.studies.calibrate_schema import load_calibration
    from cosim.studies.sweep import plan

    monkeypatch.chdir(tmp_path)
    assert len(plan("scenarios/sweeps/eps-bands.yaml")[1]) == 16
    assert len(plan("sweeps/robustness")[1]) == 64
    assert load_calibration("calibration/synthetic")[0].name == "synthetic"


def test_import_cosim_loads_nothing_heavy():
    code = "import sys, cosim; print(sorted(m for m in ('numpy', 'casadi', 'fmpy', 'pandas') if m in sys.modules))"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True)
    assert proc.stdout.strip() == "[]"


def run_cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "cosim", *args], capture_output=True, text=True, cwd=cwd, timeout=300)


def test_cli_set_is_validated_like_the_file(tmp_path):
    bad = run_cli("run", "paper/switching", "--set", "controller.k1=-5", "--set", "step=3.3e-4", cwd=tmp_path)
    assert bad.returncode == 2, bad.stderr
    lines = bad.stderr.strip().splitlines()
    assert lines == ["cosim: --set: controller.k1: must be > 0 (got -5)",
                     "cosim: --set: step: must divide the duration 60 s into whole steps "
                     "(got 0.00033 s: 181818.1818 steps)"], lines
    malformed = run_cli("run", "--set", "controller.k1", cwd=tmp_path)
    assert malformed.returncode == 2 and "must be key.path=value" in malformed.stderr
    assert list(tmp_path.iterdir()) == []


def test_cli_set_runs_the_variant(tmp_path):
    proc = run_cli("run", "paper/twisting.yaml", "--duration", "0.2", "--set", "controller.k1=2600",
                   "--set", "sensing.y_noise=1e-6", "--out", "out", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    written = sc.load(tmp_path / "out" / "scenario.yaml")
    assert written.controller.k1 == 2600.0 and written.sensing.y_noise == 1e-6


def test_cli_set_on_export_ssp_and_table_is_checked_before_anything_runs(tmp_path):
    for args in (("export-ssp", "paper/switching", "--out", "x.ssp", "--set", "bench.no_such=1"),
                 ("table", "--duration", "0.2", "--set", "controller.k1=-1")):
        proc = run_cli(*args, cwd=tmp_path)
        assert proc.returncode == 2, (args, proc.stderr)
        assert proc.stderr.count("\n") >= 1 and "--set" in proc.stderr, proc.stderr
    assert list(tmp_path.iterdir()) == []


def test_bands_of_runs_that_are_not_60_s_have_no_verdict():
    from cosim.reports import table

    metrics = {law: json.loads((ROOT / "tests" / "golden" / f"paper-{law}" / "metrics.json").read_text())
               for law in table.LAWS}
    judged = table.markdown(metrics)
    unjudged = table.markdown(metrics, note="runs of 10 s", comparable=False)
    band_rows = [line for line in unjudged.splitlines() if line.startswith("| ") and line.count("|") == 5][1:]
    assert band_rows and all(line.endswith("| n/a (not a 60 s run) |") for line in band_rows if "band" not in line)
    assert "**no**" not in unjudged and ("yes |" in judged or "**no**" in judged)


def test_cosim_list_shows_the_calibrations(tmp_path):
    proc = run_cli("list", cwd=tmp_path)
    assert proc.returncode == 0
    assert "calibration/synthetic.yaml" in proc.stdout and "calibration/paper-fidelity.yaml" in proc.stdout


def test_a_run_folder_has_an_index_page_of_its_figures_and_metrics(tmp_path):
    proc = run_cli("run", "paper/switching", "--duration", "0.4", "--out", "out", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    out = tmp_path / "out"
    html = (out / "index.html").read_text(encoding="utf-8")
    metrics = json.loads((out / "metrics.json").read_text())
    linked = re.findall(r'(?:src|href)="([^"]+)"', html)
    assert {f for f in metrics["files"] if f.endswith(".png")} <= set(linked)
    assert all((out / f).is_file() for f in linked), "every link reaches a file of the folder"
    assert f"{metrics['energy']:.4g}" in html and "paper-switching: ok" in html
    assert "7 figures and index.html" in proc.stdout
    assert "paper's Table I" not in proc.stdout  # a 0.4 s run is not compared with the 60 s table
    # metrics.json lists every file of the folder, the page too (issue 27: it was missing), so that
    # the next run into the folder removes it with the rest: an interrupted run leaves no stale page
    assert metrics["files"][-1] == "index.html"
    assert sorted(metrics["files"]) == sorted(p.name for p in out.iterdir() if not p.name.startswith("."))


def test_the_api_s_run_lists_its_page_in_metrics_json(tmp_path):
    result = cosim.run("paper/switching", out=tmp_path / "api", duration=0.2, plots=False)
    listed = json.loads((tmp_path / "api" / "metrics.json").read_text())["files"]
    assert listed == result.metrics["files"] == ["trace.csv", "scenario.yaml", "metrics.json", "index.html"]
    assert (tmp_path / "api" / "index.html").is_file()


def test_the_documented_calibration_commands_work_from_any_folder(tmp_path):
    """docs/calibration.md's example, as written: calibrate the shipped synthetic recording, then
    run the paper's law on the bench it found, through the fragment it wrote."""
    text = (ROOT / "docs" / "calibration.md").read_text(encoding="utf-8")
    block = text.split("## The example: a synthetic bench recording", 1)[1].split("```bash\n", 1)[1].split("```")[0]
    commands = [line for line in block.splitlines() if line.strip()]
    assert commands[0].startswith("cosim calibrate") and commands[-1].startswith("cosim run")
    script = "\n".join(f"{sys.executable} -m {c}" if c.startswith("cosim ") else c for c in commands)
    script = script.replace("cosim run results/calibrations/synthetic/run.yaml",
                            "cosim run results/calibrations/synthetic/run.yaml --duration 0.4")
    proc = subprocess.run(["bash", "-euc", script], capture_output=True, text=True, cwd=tmp_path, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    run = sc.load(tmp_path / "results" / "on-the-calibrated-bench" / "scenario.yaml")
    found = json.loads((tmp_path / "results" / "calibrations" / "synthetic" / "calibration.json").read_text())
    assert run.bench["F_c"] == found["parameters"]["bench.F_c"]
