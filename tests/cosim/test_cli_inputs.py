"""Bad scenario and sweep files at the command line: exit 2 and one line per problem, fast and
small whatever the file asks for; `cosim list`, `schema`, `validate` and `build-fmu --out`."""

from __future__ import annotations

import json
import resource
import subprocess
import sys
from pathlib import Path

import pytest

from cosim import cli

SWITCHING = Path(__file__).resolve().parents[2] / "scenarios" / "paper" / "switching.yaml"


def refused(argv: list[str], capsys) -> list[str]:
    """Run the CLI, check it exits 2 with nothing on stdout; return the lines of stderr."""
    assert cli.main(argv) == cli.EXIT_BAD_INPUT
    out, err = capsys.readouterr()
    assert out == "" and "Traceback" not in err
    return err.strip().splitlines()


ALIAS_BOMB = "name: bomb\n" + "a0: &a0 [x, x, x, x, x, x, x, x, x]\n" + "".join(
    f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 9)}]\n" for i in range(1, 9)) + "description: *a8\n"


def test_a_nine_level_alias_bomb_is_refused_in_one_line_and_small_memory(tmp_path):
    for kind in ("run", "sweep"):
        path = tmp_path / f"{kind}.yaml"
        path.write_text(ALIAS_BOMB)
        proc = subprocess.run([sys.executable, "-m", "cosim", kind, str(path)],
                              capture_output=True, text=True, timeout=120)
        assert proc.returncode == 2
        assert proc.stderr.strip().splitlines() == [
            f"cosim: {path}:6: a4: YAML aliases expand to more than 10000 values"]
    # the children's peak resident memory: the interpreter and its imports, not the 9^9 expansion
    assert resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss < 600_000  # kB


def test_files_over_one_megabyte_are_refused(tmp_path, capsys):
    big = "name: big\ndescription: '" + "x" * 2_000_000 + "'\n"
    (tmp_path / "big.yaml").write_text(big)
    assert refused(["run", str(tmp_path / "big.yaml")], capsys) == [
        f"cosim: {tmp_path / 'big.yaml'}: too large for a scenario file (over 1 MB)"]
    assert refused(["sweep", str(tmp_path / "big.yaml")], capsys) == [
        f"cosim: {tmp_path / 'big.yaml'}: too large for a sweep file (over 1 MB)"]


def test_extends_1500_deep_is_refused_in_one_line(tmp_path, capsys):
    for i in range(1500):
        (tmp_path / f"f{i}.yaml").write_text(f"name: f{i}\nextends: f{i + 1}.yaml\n")
    (tmp_path / "f1500.yaml").write_text("name: last\n")
    [line] = refused(["run", str(tmp_path / "f0.yaml")], capsys)
    assert line.startswith(f"cosim: {tmp_path / 'f64.yaml'}:2: extends: must be at most 64 files deep")


@pytest.mark.parametrize(
    "body, line",
    [
        ("step: 7.0e-4\n", "3: step: must divide the duration 60 s into whole steps (got 0.0007 s: 85714.28571 steps)"),
        ("bench:\n  p_P_start: 1.0e+9\n", "4: bench.p_P_start: must be within [101300, 700000] Pa, between the "
                                          "atmosphere and the supply (got 1e+09)"),
        ("bench:\n  p_P_start: 1000\n", "4: bench.p_P_start: must be within [101300, 700000] Pa, between the "
                                        "atmosphere and the supply (got 1000)"),
        ("bench:\n  v_start: 2.0\n",
         "4: bench.v_start: must be within [-1, 1] m/s, the paper's operating domain (got 2)"),
        ("bench:\n  y_start: -0.1\n", "4: bench.y_start: must be inside the end stops, |y_start| < y_stop = "
                                      "0.072 m (got -0.1)"),
        ("bench:\n  Fc: 10\n", "4: bench.Fc: unknown bench parameter; did you mean 'F_c'?"),
        ("controller:\n  type: controller.pid:PositionPID\n  k1: 3000\n",
         "5: controller.k1: applies to the paper laws only; a user class takes its parameters under "
         "controller.params"),
    ],
)
def test_bad_values_exit_2_with_the_line(tmp_path, capsys, body, line):
    path = tmp_path / "bad.yaml"
    path.write_text(f"name: bad\nextends: {SWITCHING}\n{body}")
    assert refused(["run", str(path)], capsys) == [f"cosim: {path}:{line}"]


def test_a_controller_that_does_not_import_names_the_line_of_controller_type(tmp_path, capsys, monkeypatch):
    monkeypatch.syspath_prepend(str(tmp_path))
    (tmp_path / "cosim_test_broken_law.py").write_text("import math\nimport no_such_dependency_xyz\n")
    (tmp_path / "cosim_test_raising_law.py").write_text("raise RuntimeError('no licence file')\n")
    base = tmp_path / "base.yaml"
    base.write_text(f"name: base\nextends: {SWITCHING}\ncontroller:\n  type: cosim_test_broken_law:Law\n")
    child = tmp_path / "child.yaml"
    child.write_text("name: child\nextends: base.yaml\nduration: 1.0\n")
    broken = (f"cosim: {base}:4: controller.type: cannot import module 'cosim_test_broken_law': ModuleNotFoundError: "
              f"No module named 'no_such_dependency_xyz', at {tmp_path / 'cosim_test_broken_law.py'}:2 "
              "(got 'cosim_test_broken_law:Law')")
    assert refused(["run", str(child)], capsys) == [broken]  # the line is the base file's, which names it
    assert refused(["validate", str(child)], capsys) == [broken]
    path = tmp_path / "raising.yaml"
    path.write_text(f"name: raising\nextends: {SWITCHING}\n\ncontroller: {{type: 'cosim_test_raising_law:Law'}}\n")
    assert refused(["run", str(path)], capsys) == [
        f"cosim: {path}:4: controller.type: cannot import module 'cosim_test_raising_law': RuntimeError: no licence "
        f"file, at {tmp_path / 'cosim_test_raising_law.py'}:1 (got 'cosim_test_raising_law:Law')"]


def test_three_mistakes_give_three_lines(tmp_path, capsys):
    path = tmp_path / "three.yaml"
    path.write_text(f"name: three\nextends: {SWITCHING}\nbench:\n  Fc: 10\nsensing:\n  L: -1\nduraton: 3\n")
    assert refused(["run", str(path)], capsys) == [
        f"cosim: {path}:4: bench.Fc: unknown bench parameter; did you mean 'F_c'?",
        f"cosim: {path}:6: sensing.L: must be > 0 (got -1)",
        f"cosim: {path}:7: duraton: unknown key; did you mean 'duration'?",
    ]
    assert refused(["validate", str(path)], capsys)[0] == f"cosim: {path}:4: bench.Fc: unknown bench parameter; " \
                                                          "did you mean 'F_c'?"


@pytest.mark.parametrize(
    "body, line",
    [
        ("monte_carlo:\n  count: 1e8\n  parameters:\n    bench.F_c: {uniform: [0, 100]}\n",
         "4: monte_carlo.count: must be <= 10000 (got 100000000.0)"),
        ("monte_carlo:\n  count: 6000\n  parameters:\n    bench.F_c: {uniform: [0, 100]}\n",
         "4: monte_carlo.count: must give at most 10000 runs (got 1.2e+04 over 2 base(s))"),
        ("grid:\n" + "".join(f"  bench.{k}: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]\n" for k in ("F_c", "M", "T", "k", "r")),
         "3: grid: must give at most 10000 runs (got 2e+05 over 2 base(s))"),
        ("grid:\n  bench.Fc: [1]\n", "4: grid.bench.Fc: must name one bench parameter, bench.<name>; "
                                     "did you mean 'bench.F_c'?"),
    ],
)
def test_sweeps_too_large_or_misspelt_are_refused_fast(tmp_path, capsys, body, line):
    path = tmp_path / "sweep.yaml"
    path.write_text(f"name: big\nbase: [{SWITCHING}, {SWITCHING.with_name('twisting.yaml')}]\n{body}")
    assert refused(["sweep", str(path), "--in-process"], capsys) == [f"cosim: {path}:{line}"]


def test_list_has_headers_and_the_sweeps(capsys):
    assert cli.main(["list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split() == ["scenario", "controller", "description"]
    assert any(line.startswith("paper/switching.yaml ") and " switching " in line for line in lines)
    sweeps = lines.index(next(line for line in lines if line.startswith("sweep ")))
    assert lines[sweeps - 1] == "" and lines[sweeps].split()[-2:] == ["runs", "description"]
    eps = next(line for line in lines[sweeps:] if line.startswith("sweeps/eps-bands.yaml"))
    assert eps.split()[1] == "16"  # the 4 x 4 grid on one base
    assert "invalid" not in "\n".join(lines)


def test_schema_prints_the_scenario_the_sweep_or_the_calibration_schema(capsys):
    assert cli.main(["schema"]) == 0
    scenario = json.loads(capsys.readouterr().out)
    assert scenario["properties"]["bench"]["properties"]["F_c"]["description"] == "Coulomb friction force (N)"
    assert cli.main(["schema", "sweep"]) == 0
    sweep = json.loads(capsys.readouterr().out)
    assert sweep["title"] == "Sweep" and "monte_carlo" in sweep["properties"]
    assert cli.main(["schema", "calibration"]) == 0
    calibration = json.loads(capsys.readouterr().out)
    assert calibration["title"] == "Calibration" and "relative" in calibration["properties"]


def test_validate_checks_a_scenario_and_a_sweep_without_running(tmp_path, capsys):
    assert cli.main(["validate", str(SWITCHING)]) == 0
    assert capsys.readouterr().out.strip() == (f"{SWITCHING}: a valid scenario, 300000 steps of 0.0002 s "
                                               "(switching controller)")
    sweep = SWITCHING.parents[1] / "sweeps" / "eps-bands.yaml"
    assert cli.main(["validate", str(sweep)]) == 0
    assert capsys.readouterr().out.strip() == f"{sweep}: a valid sweep, 16 runs of ../paper/switching.yaml"


def test_validate_checks_a_calibration_as_a_calibration(tmp_path, capsys):
    shipped = SWITCHING.parents[1] / "calibration" / "synthetic.yaml"
    assert cli.main(["validate", str(shipped)]) == 0
    assert capsys.readouterr().out.strip() == f"{shipped}: a valid calibration, 4 parameters (trace mode)"
    bad = tmp_path / "cal.yaml"
    bad.write_text(f"name: x\ntrace: {shipped.with_suffix('.csv')}\nfit: [y]\nparameters:\n  bench.Fc: [0, 1]\n")
    assert cli.main(["validate", str(bad)]) == cli.EXIT_BAD_INPUT
    err = capsys.readouterr().err.splitlines()
    assert f"cosim: {bad}:5: parameters.bench.Fc: must name one bench parameter, bench.<name>; " \
           "did you mean 'bench.F_c'?" in err
    assert not any("unknown key; known: name, description, extends" in line for line in err)  # not as a scenario


def test_build_fmu_out_naming_a_file_fails_before_building(tmp_path, capsys):
    taken = tmp_path / "file"
    taken.write_text("")
    proc = subprocess.run([sys.executable, "-m", "cosim", "build-fmu", "--out", str(taken)],
                          capture_output=True, text=True, timeout=120)
    assert (proc.returncode, proc.stdout) == (cli.EXIT_BAD_INPUT, "")
    assert proc.stderr.splitlines() == [f"cosim build-fmu: --out {taken}: is a file, not a folder"]
    assert cli.main(["build-fmu", "--out", str(taken / "sub")]) == cli.EXIT_BAD_INPUT
    out, err = capsys.readouterr()
    assert out == ""
    assert err.splitlines() == [f"cosim build-fmu: --out {taken / 'sub'}: {taken} is a file, not a folder"]
    assert taken.read_text() == ""


@pytest.mark.fmu
def test_build_fmu_out_copies_the_fmus_and_says_where(tmp_path, capsys):
    out = tmp_path / "fmus"
    assert cli.main(["build-fmu", "--out", str(out)]) == 0
    paths = dict(line.split(": ", 1) for line in capsys.readouterr().out.strip().splitlines())
    names = ("ElectropneumaticBench", "LoadForcePID", "PaperReference", "SlidingModeController")
    assert paths == {**{name: str(out / f"{name}.fmu") for name in names},
                     **{f"{name} (FMI 3.0)": str(out / "fmi3" / f"{name}.fmu") for name in names}}
    assert sorted(p.name for p in out.iterdir()) == [f"{name}.fmu" for name in names] + ["fmi3"]
    assert sorted(p.name for p in (out / "fmi3").iterdir()) == [f"{name}.fmu" for name in names]
    assert cli.main(["validate", paths["ElectropneumaticBench"]]) == 0
    assert cli.main(["validate", paths["ElectropneumaticBench (FMI 3.0)"]]) == 0
    capsys.readouterr()
    assert cli.main(["build-fmu", "--fmi", "2", "--out", str(tmp_path / "two")]) == 0
    assert sorted(p.name for p in (tmp_path / "two").iterdir()) == [f"{name}.fmu" for name in names]


def test_build_fmu_force_does_not_say_cached(tmp_path, monkeypatch):
    """The build's message for a forced rebuild (checked on a fake model so nothing compiles)."""
    import logging

    from fmu_plant import build

    records: list[str] = []

    class Keep(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            records.append(record.getMessage())

    monkeypatch.setattr(build, "find_compiler", lambda: "cc")
    monkeypatch.setattr(build, "content_hash", lambda recipe, cc: "digest")
    monkeypatch.setattr(build, "_build_in", lambda recipe, cc, work, fmu: fmu.write_bytes(b"fmu"))
    fake = build.Recipe("Fake", lambda: None)
    handler = Keep()
    build.log.addHandler(handler)
    old_level = build.log.level
    build.log.setLevel(logging.INFO)
    try:
        build.build_fmu(fake, tmp_path)
        build.build_fmu(fake, tmp_path)  # cached: silent
        build.build_fmu(fake, tmp_path, force=True)
    finally:
        build.log.removeHandler(handler)
        build.log.setLevel(old_level)
    assert records == [f"building Fake.fmu into {tmp_path} (once: it is cached)",
                       f"building Fake.fmu into {tmp_path} (forced: the cache is not used)"]
