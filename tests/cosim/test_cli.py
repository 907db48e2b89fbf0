"""The CLI with a table of argv cases: exit codes and one-line errors, never a traceback."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import pytest

from cosim import cli
from cosim import scenario as sc

ROOT = sc.SCENARIO_ROOT.parent


@pytest.mark.parametrize(
    "argv, code, stream, expect",
    [
        (["--help"], 0, "out", "cosim run"),
        (["run", "--help"], 0, "out", "--out"),
        ([], 2, "out", "COMMAND"),
        (["run", "no/such.yaml"], 2, "err", "no/such.yaml: no such scenario file (looked for no/such.yaml and "),
        (["validate", "no/such.fmu"], 2, "err", "no/such.fmu: no such file"),
        (["list"], 0, "out", "\npaper/switching.yaml "),
        (["schema"], 0, "out", '"title": "Scenario"'),
        (["calibrate", "--help"], 0, "out", "--scheduler"),
        (["calibrate", "no/such.yaml"], 2, "err", "no/such.yaml: no such scenario file"),
        (["calibrate", "x.yaml", "--workers", "0"], 2, "err", "cosim calibrate: --workers must be at least 1"),
        (["calibrate", "x.yaml", "--in-process", "--scheduler", "tcp://h:1"], 2, "err",
         "cosim calibrate: give either --in-process or --scheduler, not both"),
    ],
)
def test_cli_cases(argv, code, stream, expect, capsys):
    try:
        got = cli.main(argv)
    except SystemExit as exc:  # argparse's --help
        got = exc.code
    out, err = capsys.readouterr()
    assert got == code
    text = out if stream == "out" else err
    assert expect in text
    if stream == "err":
        assert len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_bad_scenario_exits_2_with_one_line_and_no_traceback(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\nbench:\n  M: -1\n")
    proc = subprocess.run([sys.executable, "-m", "cosim", "run", str(bad)], capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.strip() == f"cosim: {bad}:3: bench.M: must be > 0 kg (got -1)"


def test_schema_command_prints_json(capsys):
    assert cli.main(["schema"]) == 0
    schema = json.loads(capsys.readouterr().out)
    assert "controller" in schema["properties"]


@pytest.mark.fmu
def test_build_fmu_and_validate_commands(capsys):
    assert cli.main(["build-fmu"]) == 0
    out = capsys.readouterr().out
    paths = dict(line.split(": ", 1) for line in out.strip().splitlines())
    names = {"ElectropneumaticBench", "LoadForcePID", "PaperReference", "SlidingModeController"}
    assert set(paths) == names | {f"{name} (FMI 3.0)" for name in names}  # --fmi both, the default
    assert all("/fmi3/" in path for name, path in paths.items() if name.endswith("(FMI 3.0)"))
    for path in paths.values():
        assert cli.main(["validate", path]) == 0
        assert capsys.readouterr().out.strip().endswith("0 problem(s)")


def test_validate_takes_the_shipped_names_from_any_folder(tmp_path, capsys, monkeypatch):
    """`cosim list` says each shipped file runs by its name from any folder; `cosim validate
    paper/switching.yaml` said "no such file" outside the checkout (issue 27, a new user's pass)."""
    monkeypatch.chdir(tmp_path)
    for name, kind in (("paper/switching.yaml", "scenario"), ("paper/twisting", "scenario"),
                       ("sweeps/eps-bands.yaml", "sweep"), ("calibration/synthetic", "calibration")):
        assert cli.main(["validate", name]) == 0, name
        out = capsys.readouterr().out
        assert f"a valid {kind}" in out and str(sc.SCENARIO_ROOT) in out, out
    assert cli.main(["validate", "paper/no-such"]) == 2
    assert capsys.readouterr().err.startswith("cosim validate: paper/no-such: no such scenario file (looked for")


def test_validate_reports_a_broken_fmu(tmp_path, capsys):
    broken = tmp_path / "broken.fmu"
    broken.write_bytes(b"not a zip")
    assert cli.main(["validate", str(broken)]) == 2
    err = capsys.readouterr().err
    assert "broken.fmu" in err and len(err.strip().splitlines()) == 1
    assert cli.main(["validate", str(ROOT / "README.md")]) == 2  # neither YAML nor an FMU
    assert capsys.readouterr().err.splitlines() == [
        f"cosim validate: {ROOT / 'README.md'}: give a scenario, sweep or calibration .yaml, or an .fmu"]


def test_duration_must_be_positive(capsys):
    assert cli.main(["run", "--duration", "-1"]) == 2
    assert capsys.readouterr().err.strip() == "cosim: --duration: must be > 0 (got -1.0)"


def test_list_into_a_closed_pipe_exits_quietly():
    proc = subprocess.run(f"{sys.executable} -m cosim list | head -1", shell=True, capture_output=True, text=True)
    assert proc.returncode == 0
    assert "Traceback" not in proc.stderr and "BrokenPipe" not in proc.stderr


@pytest.mark.parametrize("law, fixed", [("twisting", "0 (fixed)"), ("linear", "1 (fixed)"), ("switching", None)])
def test_a_run_of_a_law_that_fixes_alpha_says_so(tmp_path, capsys, law, fixed):
    """`cosim run` printed Mean(alpha) 0 for a twisting run as if it were a result (issue 27); Table I
    has none for twisting and linear, whose alpha is fixed: the run's, its page's and the table's
    value says fixed."""
    from cosim.reports import table

    assert cli.main(["run", f"paper/{law}", "--duration", "0.2", "--out", str(tmp_path / law)]) == 0
    line = next(x for x in capsys.readouterr().out.splitlines() if "Mean(alpha)" in x)
    page = (tmp_path / law / "index.html").read_text(encoding="utf-8")
    if fixed is None:  # the switching law's alpha is a result: a number, no word
        assert "fixed" not in line and "(fixed)" not in page
    else:
        assert line.split() == ["Mean(alpha)", *fixed.split()], line
        assert f"<tr><td>Mean(alpha)</td><td>{fixed}</td><td>-</td></tr>" in page
    m = {name: dict(values) for name, values in table.PAPER_TABLE.items()}
    m["twisting"]["mean_alpha"], m["linear"]["mean_alpha"] = 0.0, 1.0
    assert "| Mean(alpha) | 0.67 | 0 (fixed) | 1 (fixed) | 0.38 | 0.67 | - | - | 0.38 |" in table.markdown(m)


def test_table_markdown_escapes_pipes_and_shows_savings_in_percent():
    from cosim.reports import table

    m = {law: dict(values) for law, values in table.PAPER_TABLE.items()}
    text = table.markdown(m)
    # every row of a Markdown table has as many unescaped pipes as its header
    for block in text.split("\n\n"):
        rows = [line for line in block.splitlines() if line.startswith("|")]
        widths = {len(re.findall(r"(?<!\\)\|", line)) for line in rows}
        assert len(widths) <= 1, block
    assert "Mean(\\|e_y\\|) (m)" in text
    assert "| energy saving of switching vs twisting | 60.2 % | 40..80 % | yes |" in text
