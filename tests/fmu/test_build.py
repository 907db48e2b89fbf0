"""The FMUs as files: validation, contents, cache, reproducibility, other FMI tools, rebuild."""

from __future__ import annotations

import json
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from cosim.fmus import RECIPES, build_all
from fmu_plant import build
from fmu_plant.__main__ import main as cli_main

from .fmi import Instance

pytestmark = pytest.mark.fmu
SCRIPTS = Path(__file__).parent / "scripts"
BENCH_OUTPUTS = ("y", "v", "a", "p_P", "p_N", "p_P_load", "p_N_load", "F_ext")


@pytest.mark.parametrize("name", ["ElectropneumaticBench", "LoadForcePID"])
def test_fmpy_validate_reports_no_problem(fmus, name):
    assert validate_fmu(str(fmus[name])) == []


@pytest.mark.parametrize("name", ["ElectropneumaticBench", "LoadForcePID"])
def test_fmu_contents(fmus, name):
    with zipfile.ZipFile(fmus[name]) as zf:
        names = set(zf.namelist())
        dates = {info.date_time for info in zf.infolist()}
        html = zf.read("documentation/index.html").decode()
    md = read_model_description(str(fmus[name]))
    sources = md.buildConfigurations[0].sourceFileSets[0].sourceFiles
    assert {"modelDescription.xml", f"binaries/linux64/{name}.so", "documentation/index.html"} <= names
    assert {f"sources/{f}" for f in sources} <= names
    assert {"sources/fmi2Functions.h", "sources/model_config.h", f"sources/{name}_equations.h"} <= names
    assert dates == {build.ZIP_DATE}
    assert md.coSimulation.canHandleVariableCommunicationStepSize
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    assert all(v.unit is not None or v.type == "Integer" for v in md.modelVariables)
    assert "<table>" in html and "Equations" in html


@pytest.mark.parametrize("name", ["ElectropneumaticBench", "LoadForcePID"])
def test_min_max_are_inlined_in_the_equations(fmus, name):
    """No libm fmax/fmin call per min/max (codegen.INLINE_MIN_MAX): the substep's main cost."""
    with zipfile.ZipFile(fmus[name]) as zf:
        c_text = zf.read(f"sources/{name}_equations.c").decode()
    assert "fmax(x, y)" not in c_text and "fmin(x, y)" not in c_text
    assert c_text.count("inlined by fmu_plant.codegen") == 2


def test_bench_documents_polynomial_and_constants(bench_fmu):
    from fmu_plant import physics

    md = read_model_description(str(bench_fmu))
    by_name = {v.name: v for v in md.modelVariables}
    for c in physics.BUILD_CONSTANTS:
        v = by_name[c.name]
        assert (v.causality, v.variability, float(v.start)) == ("local", "constant", c.value)
    flow = by_name["flow_model"]
    assert flow.type == "Integer"
    assert "0 = polynomial" in flow.description and "1 = iso6358" in flow.description
    with zipfile.ZipFile(bench_fmu) as zf:
        html = zf.read("documentation/index.html").decode()
    fit = physics.polynomial_fit()
    assert f"{fit.q_in[5]:.17g}" in html and f"{fit.max_error_rel:.4g}" in html


def test_cache_reuses_and_build_is_reproducible(fmus, tmp_path):
    stamp_before = {n: p.stat().st_mtime_ns for n, p in fmus.items()}
    again = build_all(fmus["LoadForcePID"].parent)
    assert {n: p.stat().st_mtime_ns for n, p in again.items()} == stamp_before
    fresh = build_all(tmp_path / "a", force=True)
    for name, path in fresh.items():
        assert path.read_bytes() == fmus[name].read_bytes(), f"{name}: the same sources gave different bytes"


GENERATION = """
import json, sys, tempfile
from pathlib import Path
from fmu_plant import build, codegen, documentation, handwritten

def project_modules():  # the checkout's own, not those of a virtual environment inside it (.venv)
    files = (Path(m.__file__).resolve() for m in list(sys.modules.values()) if getattr(m, "__file__", None))
    env = Path(sys.prefix).resolve()
    return {f.relative_to(build.CHECKOUT).as_posix() for f in files
            if f.is_relative_to(build.CHECKOUT) and not f.is_relative_to(env)}

seen = {}
def recipes():  # fmu_plant's own first, before the layer above is imported
    yield from build.RECIPES.items()
    from controller import fmus
    yield from fmus.RECIPES.items()

for model_id, recipe in recipes():  # modules pile up: each model is charged for more
    with tempfile.TemporaryDirectory() as tmp:
        sources = Path(tmp) / "sources"
        model = recipe.model()
        if recipe.handwritten:
            handwritten.generate(model, sources, build.provenance(recipe))
        else:
            codegen.generate(model, sources, build.provenance(recipe))
        documentation.documentation_html(model)
        seen[model_id] = sorted(project_modules())
print(json.dumps(seen))
"""


def test_the_cache_key_covers_every_module_a_build_runs_and_every_file_it_ships(fmus):
    # a fresh interpreter that only generates the FMUs: the project's modules it imported are the
    # build's Python inputs (code, tables, docstrings rendered into the documentation)
    proc = subprocess.run([sys.executable, "-c", GENERATION], capture_output=True, text=True, timeout=600,
                          cwd=build.CHECKOUT, check=True)
    imported = json.loads(proc.stdout)
    assert "controller/sliding.py" in imported["SlidingModeController"]  # its docstring is in the documentation
    for model_id, modules in imported.items():
        keyed = {f.relative_to(build.CHECKOUT).as_posix() for f in build.source_files(RECIPES[model_id])
                 if f.is_relative_to(build.CHECKOUT)}
        assert set(modules) <= keyed, (model_id, set(modules) - keyed)
        with zipfile.ZipFile(fmus[model_id]) as zf:  # every C file and header shipped is keyed or generated
            shipped = {Path(n).name for n in zf.namelist() if n.startswith("sources/")}
        generated = {"model_config.h", f"{model_id}_equations.c", f"{model_id}_equations.h",
                     *(name for name, _ in getattr(RECIPES[model_id].model(), "generated", ()))}
        assert shipped - generated <= {f.name for f in build.source_files(RECIPES[model_id])}, model_id


def test_a_change_of_any_input_of_the_build_gives_a_new_key(monkeypatch, tmp_path):
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1000")  # the date aside: the key must see the change itself
    cc = build.find_compiler()
    for model_id, recipe in RECIPES.items():
        real = build.source_files(recipe)
        copies = [tmp_path / model_id / (f.relative_to(build.CHECKOUT) if f.is_relative_to(build.CHECKOUT)
                                         else Path("fmpy") / f.name) for f in real]
        for f, copy in zip(real, copies):
            copy.parent.mkdir(parents=True, exist_ok=True)
            copy.write_bytes(f.read_bytes())
        with monkeypatch.context() as m:
            m.setattr(build, "source_files", lambda _model_id, files=copies: files)
            m.setattr(build, "compiler_version", lambda _cc: "cc 1.0")
            m.setattr(build, "CHECKOUT", tmp_path / model_id)
            base = build.content_hash(recipe, cc)
            keys = {base}
            for copy in copies:  # a comment or a docstring is a change as much as code
                original = copy.read_bytes()
                copy.write_bytes(original + b"\n")
                keys.add(build.content_hash(recipe, cc))
                copy.write_bytes(original)
            assert len(keys) == len(copies) + 1, model_id
            assert build.content_hash(recipe, cc) == base
    base = build.content_hash(RECIPES["SlidingModeController"], cc)
    changed = {"cc": build.content_hash(RECIPES["SlidingModeController"], f"{cc} -m64")}
    for what, target, name, value in [
        ("flags", build, "COMMON_FLAGS", (*build.COMMON_FLAGS, "-g")),
        ("python", build.platform, "python_version", lambda: "3.99.0"),
        ("docutils", build.metadata, "version",
         lambda dist, version=build.metadata.version: "0.0" if dist == "docutils" else version(dist)),
    ]:
        with monkeypatch.context() as m:
            m.setattr(target, name, value)
            changed[what] = build.content_hash(RECIPES["SlidingModeController"], cc)
    assert base not in changed.values() and len(set(changed.values())) == len(changed), changed


def test_no_compiler_is_one_clear_line(monkeypatch, tmp_path, capsys):
    monkeypatch.setenv("CC", "no-such-cc-compiler")
    assert cli_main(["build", "--out", str(tmp_path), "--force"]) == 1
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "no-such-cc-compiler" in err and "compiler" in err


@pytest.mark.parametrize("name", ["ElectropneumaticBench", "LoadForcePID"])
def test_fmpy_simulate_runs(fmus, name):
    result = simulate_fmu(str(fmus[name]), stop_time=0.2, output_interval=2e-4,
                          start_values={"u": 2.0} if name == "ElectropneumaticBench" else {"F_ref": 50.0})
    assert len(result) == 1001
    for field in result.dtype.names:
        assert np.all(np.isfinite(result[field]))
    if name == "ElectropneumaticBench":
        assert result["y"][-1] > 1e-3
    else:
        assert result["u_load"][-1] == pytest.approx(0.01 * 50 + 0.05 * 50 * 0.2, rel=1e-9)


def _run_script(script: str, fmus) -> dict:
    proc = subprocess.run(
        [sys.executable, str(SCRIPTS / script), str(fmus["ElectropneumaticBench"]),
         str(fmus["LoadForcePID"])],
        capture_output=True, text=True, timeout=120, check=False,
    )
    assert proc.returncode == 0, f"{script} exited with {proc.returncode}: {proc.stderr[-2000:]}"
    line = next(line for line in reversed(proc.stdout.splitlines()) if line.startswith("{"))
    return json.loads(line)


@pytest.mark.parametrize("script", ["run_libcosimpy.py", "run_ecospy.py"])
def test_other_fmi_tools_run_bench_and_pid(fmus, system_deps, script):
    result = _run_script(script, fmus)
    values = np.array([result["bench"][n] for n in BENCH_OUTPUTS] + [result["u_load"]])
    assert np.all(np.isfinite(values))
    assert result["bench"]["y"] > 1e-3  # u = 1 V moves the carriage towards +y
    assert result["bench"]["F_ext"] > 0  # the PID pushes towards its reference of 200 N


def test_fmpy_rebuilds_from_shipped_sources(bench_fmu, tmp_path):
    """FMPy's CMake build of sources/ gives a binary with the same outputs as the shipped one."""
    from fmpy import extract
    from fmpy.build import build_platform_binary

    folder = Path(extract(str(bench_fmu), str(tmp_path / "unzipped")))
    shipped = folder / "binaries" / "linux64" / "ElectropneumaticBench.so"
    original = shipped.read_bytes()
    shipped.unlink()
    subprocess_log = tmp_path / "cmake"
    subprocess_log.mkdir()
    build_platform_binary(folder, build_dir=subprocess_log)
    assert shipped.is_file() and shipped.read_bytes() != original
    rebuilt = tmp_path / "rebuilt.fmu"
    with zipfile.ZipFile(rebuilt, "w") as zf:
        for p in sorted(folder.rglob("*")):
            if p.is_file():
                zf.write(p, p.relative_to(folder).as_posix())
    traces = []
    for fmu in (bench_fmu, rebuilt):
        inst = Instance(fmu, params={"F_c": 50.0, "tau_valve": 1.5e-3})
        rows = []
        for k in range(500):
            inst.set(u=3.0 * np.sin(20 * k * 2e-4), u_load=-1.0)
            inst.step(2e-4)
            rows.append(inst.get(*BENCH_OUTPUTS))
        inst.free()
        traces.append(np.array(rows))
    print(f"rebuilt binary: max |difference| = {np.max(np.abs(traces[1] - traces[0])):.3g}")
    np.testing.assert_allclose(traces[1], traces[0], rtol=1e-12, atol=1e-15)


def test_concurrent_builds_into_one_folder_give_working_fmus(tmp_path):
    """Two processes forcing a build into the same folder: the lock serialises them."""
    cmd = [sys.executable, "-m", "fmu_plant", "build", "--force", "--out", str(tmp_path)]
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for _ in range(2)]
    for proc in procs:
        _, err = proc.communicate(timeout=300)
        assert proc.returncode == 0, err
    for name in ("ElectropneumaticBench", "LoadForcePID"):
        fmu = tmp_path / f"{name}.fmu"
        assert validate_fmu(str(fmu)) == []
        inst = Instance(fmu)
        inst.step(2e-4)
        inst.free()
    assert not list(tmp_path.glob(".*.tmp")) and not list(tmp_path.glob(f".{name}-*"))


@pytest.mark.parametrize("name", ["ElectropneumaticBench", "LoadForcePID", "SlidingModeController", "PaperReference"])
def test_documentation_is_html_without_raw_rest(fmus, name):
    with zipfile.ZipFile(fmus[name]) as zf:
        html = zf.read("documentation/index.html").decode()
    body = html.split("<body>", 1)[1]
    for raw in ("``", "::\n", ":func:", ":class:", ":mod:"):
        assert raw not in body, f"raw reStructuredText {raw!r} in {name}'s documentation"
    assert '<pre class="literal-block">' in body  # the equations' literal blocks, rendered
    if name == "ElectropneumaticBench":
        assert "<b>Model validity</b>" in body and "<b>Operating domain</b>" in body
        assert "-0.072 &lt;= y &lt;= 0.072" in body and "-10 &lt;= v &lt;= 10" in body


def test_rst_markup_errors_fail_the_build():
    from docutils.utils import SystemMessage

    from fmu_plant.documentation import rst_to_html

    assert rst_to_html(":func:`edge_flow`") == '<p><span class="func docutils literal">edge_flow</span></p>\n'
    with pytest.raises(SystemMessage):
        rst_to_html("``unclosed literal")


@pytest.mark.parametrize("name", ["ElectropneumaticBench", "LoadForcePID"])
def test_model_description_says_version_author_license_date_and_display_units(fmus, name):
    from importlib.metadata import version

    md = read_model_description(str(fmus[name]))
    assert md.version == version("pneumatic-cosim") and md.license == "MIT" and md.author
    assert md.generationDateAndTime.endswith("Z") and md.generationDateAndTime[:2] == "20"
    display = {u.name: {d.name: d.factor for d in u.displayUnits} for u in md.unitDefinitions}
    by_name = {v.name: v for v in md.modelVariables}
    if name == "ElectropneumaticBench":
        assert display["Pa"] == {"bar": 1e-5} and display["m"] == {"mm": 1e3} and display["m/s"] == {"mm/s": 1e3}
        assert (by_name["p_P"].displayUnit, by_name["y"].displayUnit, by_name["v"].displayUnit) == ("bar", "mm", "mm/s")


def test_generation_date_follows_source_date_epoch(monkeypatch):
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1000")
    assert build.provenance(RECIPES["LoadForcePID"]).generation_date == "1970-01-01T00:16:40Z"
    monkeypatch.delenv("SOURCE_DATE_EPOCH")
    newest = max(int(f.stat().st_mtime) for f in build.source_files(RECIPES["LoadForcePID"]))
    from datetime import UTC, datetime

    expected = datetime.fromtimestamp(newest, UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
    assert build.provenance(RECIPES["LoadForcePID"]).generation_date == expected


@pytest.mark.parametrize("name", ["ElectropneumaticBench", "LoadForcePID"])
def test_shipped_sources_compile_clean_under_strict_warnings(fmus, name, tmp_path):
    """sources/ as another tool would compile it: -Wall -Wextra -Wpedantic, every warning an error."""
    with zipfile.ZipFile(fmus[name]) as zf:
        zf.extractall(tmp_path, [n for n in zf.namelist() if n.startswith("sources/")])
    sources = tmp_path / "sources"
    cc = build.find_compiler().split()
    for c_file in sorted(sources.glob("*.c")):
        proc = subprocess.run(
            [*cc, "-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-I", str(sources), "-c", str(c_file),
             "-o", str(tmp_path / f"{c_file.stem}.o")],
            capture_output=True, text=True, check=False,
        )
        assert proc.returncode == 0 and "warning" not in proc.stderr, f"{c_file.name}: {proc.stderr[-2000:]}"


def test_unused_parameters_are_marked_and_used_ones_are_not():
    from fmu_plant.codegen import mark_unused_parameters

    c_text = "static int f(const double** arg, double* w, int mem) {\n  return (int)arg[0][0];\n}\nint g(void) {\n}"
    marked = mark_unused_parameters(c_text)
    assert marked.splitlines()[1:3] == ["  (void)w;", "  (void)mem;"]
    assert "(void)arg;" not in marked and marked.endswith("int g(void) {\n}")
