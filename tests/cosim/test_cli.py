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
