"""Scenario files: strict validation with file, line and key path; extends; the JSON schema."""

from __future__ import annotations

import json
import math
import textwrap

import jsonschema
import pytest
import yaml

from cosim import scenario as sc


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


@pytest.mark.parametrize("path", sc.shipped(), ids=lambda p: p.name)
def test_every_shipped_scenario_is_valid_and_its_resolved_form_reruns_the_same(path, tmp_path):
    s = sc.load(path)
    again = write(tmp_path, "resolved.yaml", s.to_yaml())
    assert sc.load(again).resolved() == s.resolved()
    assert None not in s.resolved()["controller"].values()  # every gain that applies is explicit
    assert s.to_yaml() == yaml.safe_dump(s.resolved(), sort_keys=False)  # libyaml's text is Python's


@pytest.mark.parametrize(
    "body, where, message",
    [
        ("name: x\nbench:\n  M: -3.4\n", ":3: bench.M:", "must be > 0"),
        ("name: x\nstep: 0\n", ":2: step:", "must be > 0 (got 0)"),
        ("name: x\ncontroller:\n  type: switching\n  eps_s: -0.01\n", ":4: controller.eps_s:",
         "must be > 0 (got -0.01)"),
        ("name: x\ncontroller:\n  gain: 3\n", ":3: controller.gain:", "unknown key"),
        ("name: x\nduraton: 3\n", ":2: duraton:", "unknown key; did you mean 'duration'?"),
        ("name: x\nmaster:\n  compiled_controler: false\n", ":3: master.compiled_controler:",
         "unknown key; did you mean 'compiled_controller'?"),
        ("name: x\nmaster:\n  compiled_controller: 'yes'\n", ":3: master.compiled_controller:",
         "must be true or false (got 'yes')"),
        ("name: x\nduration: three\n", ":2: duration:", "must be a number (got 'three')"),
        ("name: x\nbench:\n  tau_valve: 5.0e-5\n", ":3: bench.tau_valve:", "must be 0 or at least 1e-4"),
        ("name: x\nbench:\n  flow_model: laminar\n", ":3: bench.flow_model:", "iso6358"),
        ("name: x\nbench:\n  friction_model: coulomb\n", ":3: bench.friction_model:", "tanh, lugre"),
        ("name: x\nbench:\n  friction_model: lugre\n  F_c: 4\n  F_s: 6\n", ":4: bench.F_c:", "must be >= 5 N"),
        ("name: x\nbench:\n  friction_model: lugre\n  F_c: 50\n  F_s: 101\n", ":5: bench.F_s:",
         "must be in F_c..2*F_c = 50..100 N with friction_model lugre (got 101)"),
        ("name: x\nbench:\n  friction_model: lugre\n  F_c: 50\n  F_s: 49\n", ":5: bench.F_s:", "50..100 N"),
        ("name: x\nbench:\n  friction_model: lugre\n  F_c: 50\n", ":2: bench.F_s:", "(got 0)"),
        ("name: x\nbench:\n  friction_model: lugre\n  F_c: 50\n  F_s: 60\n  sigma0: 2.0e+7\n",
         ":6: bench.sigma0:", "must be <= 1e+07 N/m (got 2e+07)"),
        ("name: x\nbench:\n  sigma0: 1000\n", ":3: bench.sigma0:", "must be >= 10000 N/m (got 1000)"),
        ("name: x\nbench:\n  friction_model: lugre\n  F_c: 50\n  F_s: 60\n  sigma1: 3700\n",
         ":6: bench.sigma1:", "0..2*sqrt(sigma0*M) = 0..3687.82 N s/m"),
        ("name: x\nbench:\n  friction_model: 1\n  F_c: 50\n  F_s: 60\n  v_st: 1.0e-4\n",
         ":6: bench.v_st:", "must be >= 0.001 m/s (got 0.0001)"),
        ("name: x\nbench:\n  V1: 1\n", ":3: bench.V1:", "unknown bench parameter"),
        ("name: x\nload:\n  pid:\n    Kq: 1\n", ":4: load.pid.Kq:", "unknown LoadForcePID parameter"),
        ("name: x\ncontroller:\n  type: fuzzy\n", ":3: controller.type:",
         "must be twisting, linear, switching, continuous or 'package.module:ClassName' (got 'fuzzy')"),
        ("name: x\nduration: 1.00001\nstep: 1.0e-3\n", ":3: step:",
         "must divide the duration 1.00001 s into whole steps"),
        ("name: x\nseed: -1\n", ":2: seed:", "must be >= 0 (got -1)"),
        ("description: no name\n", ":1: name:", "required key missing"),
        ("name: x\nname: y\n", ":2: name:", "duplicate key"),
        ("name: x\nbench: [1, 2\n", ":3:", "not valid YAML"),
        ("name: x\nduration: .inf\n", ":2: duration:", "finite"),
        ("name: x\nreference:\n  kind: sine\n  amplitude: .nan\n", ":4: reference.amplitude:", "finite"),
        ("name: x\ncontroller:\n  k1: .inf\n", ":3: controller.k1:", "finite"),
        ("name: x\nbench:\n  M: true\n", ":3: bench.M:", "number"),
        ("name: x\ncontroller:\n  k1: '3000'\n", ":3: controller.k1:", "must be a number (got '3000')"),
        ("name: x\nreference:\n  amplitude: off\n", ":3: reference.amplitude:", "must be a number (got False)"),
        ("name: x\noutput:\n  plots: 'yes'\n", ":3: output.plots:", "must be true or false"),
        ("name: x\nseed: !!int abc\n", ":2: seed:", "not a value: invalid literal"),
        ("name: x\ndescription: !!python/name:os.system\n", ":2: description:", "not a value: could not determine"),
        ("name: x\nduration: 100.00009\n", ":2: duration:", "must be a whole number of steps of 0.0002 s"),
        ("name: '..'\n", ":1: name:", "not begin with '.' or '-'"),  # it names the output folder
        ("name: -x\n", ":1: name:", "not begin with '.' or '-'"),
    ],
)
def test_bad_scenarios_are_refused_with_file_line_and_key_path(tmp_path, body, where, message):
    path = write(tmp_path, "bad.yaml", body)
    with pytest.raises(sc.ScenarioError) as info:
        sc.load(path)
    text = str(info.value)
    assert text.startswith(str(path)), text
    assert where in text and message in text, text
    assert "\n" not in text


def test_extends_merges_mappings_and_points_errors_at_the_file_that_has_the_key(tmp_path):
    write(tmp_path, "base.yaml", "name: base\nbench:\n  F_c: 50\n  M: 3.4\ncontroller:\n  type: twisting\n")
    write(tmp_path, "mix.yaml", "name: mix\nbench:\n  tau_valve: 2.0e-3\n")
    child = write(tmp_path, "child.yaml", "name: child\nextends: [base.yaml, mix.yaml]\nbench:\n  M: 4.0\n")
    s = sc.load(child)
    assert s.bench == {"F_c": 50.0, "M": 4.0, "tau_valve": 2e-3}
    assert s.controller.type == "twisting" and s.name == "child"
    write(tmp_path, "bad_base.yaml", "name: b\nbench:\n  F_c: -1\n")
    bad = write(tmp_path, "bad_child.yaml", "name: c\nextends: bad_base.yaml\n")
    with pytest.raises(sc.ScenarioError, match=r"bad_base\.yaml:3: bench\.F_c: must be >= 0"):
        sc.load(bad)
    loop = write(tmp_path, "loop.yaml", "name: l\nextends: loop.yaml\n")
    with pytest.raises(sc.ScenarioError, match="circular"):
        sc.load(loop)
    nameless = write(tmp_path, "nameless.yaml", "extends: base.yaml\nduration: 3\n")
    with pytest.raises(sc.ScenarioError, match=r"nameless\.yaml:1: name: required key missing"):
        sc.load(nameless)  # a name is a file's own: the error points at the variant, not the base
    missing = write(tmp_path, "missing.yaml", "name: m\nextends: nothere.yaml\n")
    with pytest.raises(sc.ScenarioError, match=r"missing\.yaml:2: extends: no such file"):
        sc.load(missing)


def test_exponent_notation_reads_as_a_number(tmp_path):
    s = sc.load(write(tmp_path, "e.yaml", "name: e\nstep: 1e-4\nduration: 1\nbench:\n  tau_valve: 2e-3\n"))
    assert s.step == 1e-4 and s.bench["tau_valve"] == 2e-3


def test_json_schema_accepts_resolved_scenarios_and_rejects_unknown_keys():
    schema = json.loads(sc.json_schema())
    jsonschema.Draft202012Validator.check_schema(schema)
    for path in sc.shipped():
        jsonschema.validate(yaml.safe_load(sc.load(path).to_yaml()), schema)
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate({"name": "x", "controller": {"gain": 1}}, schema)
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate({"name": "x", "step": -1}, schema)


def test_a_file_that_is_not_text_is_refused_in_one_line(tmp_path):
    path = tmp_path / "binary.yaml"
    path.write_bytes(b"name: x\n\xff\xfe\n")
    with pytest.raises(sc.ScenarioError, match=r"binary\.yaml: not a UTF-8 text file"):
        sc.load(path)


def test_the_nominal_bench_scenario_is_the_controllers_nominal_model():
    """scenarios/paper/_nominal-bench.yaml restates controller.nominal's parameters as data;
    this keeps the two in step."""
    from controller.nominal import nominal_parameters
    from fmu_plant import physics

    bench = sc.load(sc.SCENARIO_ROOT / "paper" / "nominal-switching.yaml").resolved()["bench"]
    nominal = nominal_parameters()
    for key, value in bench.items():
        if key == "friction_model":  # no friction at all (F_c = 0): the tanh model of §2
            assert value == "tanh" and bench["F_c"] == 0.0
        elif key not in ("sigma0", "sigma1", "F_s", "v_st"):  # LuGre's, inactive under tanh
            assert value == nominal[key], key
    differs = {k for k, v in nominal.items() if k in physics.bench_defaults() and v != physics.bench_defaults()[k]}
    assert differs <= set(bench)  # every nominal change from the defaults is in the scenario


def test_every_problem_is_shown_one_a_line_with_file_line_and_key_path(tmp_path):
    path = write(tmp_path, "three.yaml", """\
        name: three
        duration: -1
        bench:
          Fc: 50
          M: 0
        controller:
          lamda: 15
        """)
    with pytest.raises(sc.ScenarioError) as info:
        sc.load(path)
    assert str(info.value).splitlines() == [
        f"{path}:2: duration: must be > 0 (got -1)",
        f"{path}:4: bench.Fc: unknown bench parameter; did you mean 'F_c'?",
        f"{path}:5: bench.M: must be > 0 kg (got 0)",
        f"{path}:7: controller.lamda: unknown key; did you mean 'lam'?",
    ]


def test_at_most_twenty_problems_are_listed_then_a_count(tmp_path):
    body = "name: many\nbench:\n" + "".join(f"  X{i}: 1\n" for i in range(25))
    with pytest.raises(sc.ScenarioError) as info:
        sc.load(write(tmp_path, "many.yaml", body))
    lines = str(info.value).splitlines()
    assert len(info.value.problems) == 25 and len(lines) == 21
    assert all(": bench.X" in line and "unknown bench parameter" in line for line in lines[:20])
    assert lines[20] == "... and 5 more problems"


def test_no_message_keeps_pydantics_wording(tmp_path):
    body = ("name: 'a b'\nduration: x\nstep: true\nseed: 1.5\nmaster:\n  order: sideways\n"
            "output:\n  every: 0\n  plots: 2\nreference: 3\n")
    with pytest.raises(sc.ScenarioError) as info:
        sc.load(write(tmp_path, "words.yaml", body))
    lines = str(info.value).splitlines()
    assert len(lines) == 8
    for line in lines:
        assert ": must be " in line and "should" not in line, line


@pytest.mark.parametrize(
    "bench, message",
    [
        ("p_P_start: 1.0e+9", "bench.p_P_start: must be within [101300, 700000] Pa, between the atmosphere "
                              "and the supply (got 1e+09)"),
        ("p_P_start: 1000", "bench.p_P_start: must be within [101300, 700000] Pa"),
        ("p_N_load_start: 8.0e+5", "bench.p_N_load_start: must be within [101300, 700000] Pa"),
        ("v_start: -5", "bench.v_start: must be within [-1, 1] m/s, the paper's operating domain (got -5)"),
        ("y_start: 0.08", "bench.y_start: must be inside the end stops, |y_start| < y_stop = 0.072 m (got 0.08)"),
        ("u_db: 12", "bench.u_db: must be below u_max = 10 V (got 12)"),
    ],
)
def test_start_values_outside_the_supply_range_or_the_domain_are_refused(tmp_path, bench, message):
    path = write(tmp_path, "start.yaml", f"name: s\nbench:\n  {bench}\n")
    with pytest.raises(sc.ScenarioError) as info:
        sc.load(path)
    assert str(info.value).startswith(f"{path}:3: {message}"), str(info.value)


def _outside(row) -> list[float]:
    """Values just outside the bounds of an FMU parameter's row (on an open minimum: the minimum)."""
    below = row.minimum if row.open_minimum else row.minimum - max(1.0, abs(row.minimum))
    return [v for v in (below, row.maximum + max(1.0, abs(row.maximum))) if math.isfinite(v)]


def test_every_bench_and_pid_parameter_is_checked_by_its_fmu_rows_bounds(tmp_path):
    # the FMUs' tables hold the bounds (their min/max): the scenario refuses what the FMU would,
    # with the table's words and unit, Kp < 0 and u_max > 100 V as well as M <= 0
    from fmu_plant import bench_model, physics, pid_model

    checked = 0
    bench = [v for v in bench_model.variables() if v.causality == "parameter"]
    for section, rows in (("bench", bench), ("load.pid", pid_model.PID_PARAMETERS)):
        for row in rows:
            name = row.name
            if name in ("p_P_start", "p_N_start", "p_P_load_start", "p_N_load_start", "v_start"):
                continue  # narrower ranges of the scenario's own (test above)
            for value in _outside(row):
                outer, _, inner = section.partition(".")
                body = f"{outer}:\n  {inner}:\n    {name}: {value!r}\n" if inner else f"{outer}:\n  {name}: {value!r}\n"
                with pytest.raises(sc.ScenarioError) as info:
                    sc.load(write(tmp_path, "bound.yaml", f"name: b\n{body}"))
                why = physics.bound_violation(value, row.minimum, row.maximum, row.open_minimum, row.unit)
                line = 4 if inner else 3
                assert str(info.value) == f"{tmp_path / 'bound.yaml'}:{line}: {section}.{name}: {why} (got {value:g})"
                checked += 1
    assert checked >= 30  # every bench and PID row with a bound, not a few


def test_start_values_on_the_bounds_are_accepted(tmp_path):
    from fmu_plant import physics

    s = sc.load(write(tmp_path, "edge.yaml", f"name: e\nbench:\n  p_P_start: {physics.P_ATM}\n"
                                             f"  p_N_start: {physics.P_S}\n  v_start: 1.0\n  y_start: -0.0719\n"))
    assert s.bench["p_P_start"] == physics.P_ATM and s.bench["v_start"] == 1.0


def test_a_step_that_does_not_divide_the_duration_points_at_the_step_where_it_is_set(tmp_path):
    write(tmp_path, "base.yaml", "name: b\nduration: 1.0\nstep: 3.0e-4\n")
    path = write(tmp_path, "child.yaml", "name: c\nextends: base.yaml\n")
    with pytest.raises(sc.ScenarioError, match=r"base\.yaml:3: step: must divide the duration 1 s into whole "
                                               r"steps \(got 0\.0003 s: 3333\.333333 steps\)$"):
        sc.load(path)


def test_a_file_with_several_errors_reports_every_one_the_step_and_the_bench_s_cross_checks_too(tmp_path):
    """A whole-number duration (`duration: 10`) with a step that does not divide it, beside other
    mistakes: once the step's problem was said only when it was the file's only one (issue 27), and
    the bench's ranges that depend on two values only when every bench value was valid."""
    path = write(tmp_path, "several.yaml", """\
        name: several
        extends: paper/switching.yaml
        duration: 10
        step: 3.0e-4
        bench:
          M: -1.0
          F_s: 250.0
          u_db: 12.0
        controller:
          k1: -5.0
        """)
    with pytest.raises(sc.ScenarioError) as info:
        sc.load(path)
    assert str(info.value).splitlines() == [
        f"{path}:4: step: must divide the duration 10 s into whole steps (got 0.0003 s: 33333.33333 steps)",
        f"{path}:6: bench.M: must be > 0 kg (got -1)",
        f"{path}:7: bench.F_s: must be in F_c..2*F_c = 94.36..188.72 N with friction_model lugre (got 250)",
        f"{path}:8: bench.u_db: must be below u_max = 10 V (got 12)",
        f"{path}:10: controller.k1: must be > 0 (got -5.0)",
    ]
    # alone, each is the same line; a value that is bad on its own is not blamed twice
    alone = write(tmp_path, "alone.yaml", "name: a\nduration: 10\nstep: 3.0e-4\n")
    with pytest.raises(sc.ScenarioError, match=r"alone\.yaml:3: step: must divide the duration 10 s"):
        sc.load(alone)
    bad_f_c = write(tmp_path, "bad_f_c.yaml", "name: b\nextends: paper/switching.yaml\nbench:\n  F_c: -1.0\n")
    with pytest.raises(sc.ScenarioError) as info:
        sc.load(bad_f_c)
    assert str(info.value) == f"{bad_f_c}:4: bench.F_c: must be >= 0 N (got -1)"


def test_files_over_one_megabyte_are_refused_without_being_read(tmp_path):
    path = tmp_path / "big.yaml"
    path.write_text("name: big\ndescription: '" + "x" * 2_000_000 + "'\n")
    with pytest.raises(sc.ScenarioError) as info:
        sc.load(path)
    assert str(info.value) == f"{path}: too large for a scenario file (over 1 MB)"


def test_a_chain_of_extends_deeper_than_64_is_refused_in_one_line(tmp_path):
    for i in range(1500):
        (tmp_path / f"f{i}.yaml").write_text(f"name: f{i}\nextends: f{i + 1}.yaml\n")
    (tmp_path / "f1500.yaml").write_text("name: last\n")
    with pytest.raises(sc.ScenarioError) as info:
        sc.load(tmp_path / "f0.yaml")
    assert str(info.value).startswith(f"{tmp_path / 'f64.yaml'}:2: extends: must be at most 64 files deep")
    assert "\n" not in str(info.value)
    for i in range(1434, 1501):  # 64 deep is fine
        (tmp_path / f"f{i}.yaml").write_text(f"name: f{i}\nextends: f{i + 1}.yaml\n" if i < 1500 else "name: l\n")
    assert sc.load(tmp_path / "f1436.yaml").name == "f1436"


def test_nesting_and_recursive_aliases_are_refused_in_one_line(tmp_path):
    deep = write(tmp_path, "deep.yaml", "name: d\ndescription: " + "[" * 100 + "]" * 100 + "\n")
    with pytest.raises(sc.ScenarioError, match=r"deep\.yaml:2: nested deeper than 64 levels$"):
        sc.load(deep)
    deeper = write(tmp_path, "deeper.yaml", "name: d\ndescription: " + "[" * 100_000 + "]" * 100_000 + "\n")
    with pytest.raises(sc.ScenarioError, match=r"deeper\.yaml: nested deeper than Python can read$"):
        sc.load(deeper)
    loop = write(tmp_path, "loop.yaml", "name: l\ndescription: &a [*a]\n")
    with pytest.raises(sc.ScenarioError, match=r"loop\.yaml:2: (nested deeper|YAML aliases)"):
        sc.load(loop)


def test_a_few_aliases_are_fine(tmp_path):
    s = sc.load(write(tmp_path, "alias.yaml", "name: a\nbench: &b {F_c: 20.0}\nload:\n  pid: {}\n"
                                              "reference: {kind: constant, offset: 0.01}\n"))
    assert s.bench == {"F_c": 20.0}


def test_changing_the_controller_type_drops_the_base_law_keys(tmp_path):
    write(tmp_path, "base.yaml", "name: b\ncontroller:\n  type: switching\n  k1: 2500\n  eps_s: 0.02\n"
                                 "  eps_sd: 1.2\n")
    cont = sc.load(write(tmp_path, "cont.yaml", "name: c\nextends: base.yaml\ncontroller: {type: continuous}\n"))
    assert cont.resolved()["controller"] == {"type": "continuous", "k1": 2500.0, "k2": 1500.0, "lam": 15.0,
                                             "eps_s": 0.01, "eps_sd": 0.7, "k_alpha": 15.0, "u_max": 10.0,
                                             "delay_samples": 0}
    same = sc.load(write(tmp_path, "same.yaml", "name: s\nextends: base.yaml\ncontroller: {type: switching}\n"))
    assert (same.controller.eps_s, same.controller.eps_sd) == (0.02, 1.2)  # same law: every key kept
    mine = sc.load(write(tmp_path, "mine.yaml", "name: m\nextends: base.yaml\n"
                                                "controller: {type: 'controller.pid:PositionPID', params: {Kp: 1}}\n"))
    assert mine.resolved()["controller"] == {"type": "controller.pid:PositionPID", "params": {"Kp": 1}}
    back = sc.load(write(tmp_path, "back.yaml", "name: k\nextends: mine.yaml\ncontroller: {type: twisting}\n"))
    assert back.controller.params == {} and back.controller.k1 is None


def test_a_user_class_refuses_the_paper_gains_and_a_paper_law_refuses_params(tmp_path):
    path = write(tmp_path, "gain.yaml", "name: g\ncontroller:\n  type: 'controller.pid:PositionPID'\n"
                                        "  k1: 3000\n  eps_s: 0.01\n")
    with pytest.raises(sc.ScenarioError) as info:
        sc.load(path)
    assert str(info.value).splitlines() == [
        f"{path}:4: controller.k1: applies to the paper laws only; a user class takes its parameters "
        "under controller.params",
        f"{path}:5: controller.eps_s: applies to the paper laws only; a user class takes its parameters "
        "under controller.params",
    ]
    path = write(tmp_path, "params.yaml", "name: p\ncontroller:\n  type: twisting\n  params: {Kp: 1}\n")
    with pytest.raises(sc.ScenarioError, match=r"params\.yaml:4: controller\.params: must be left out for a paper"):
        sc.load(path)


def test_extends_finds_the_shipped_scenarios_from_anywhere(tmp_path):
    s = sc.load(write(tmp_path, "mine.yaml", "name: mine\nextends: paper/twisting.yaml\nduration: 1.0\n"))
    shipped = sc.load(sc.SCENARIO_ROOT / "paper" / "twisting.yaml").resolved()
    assert s.resolved() == {**shipped, "name": "mine", "description": "", "duration": 1.0}
    missing = write(tmp_path, "missing.yaml", "name: m\nextends: paper/nothere.yaml\n")
    with pytest.raises(sc.ScenarioError, match=r"missing\.yaml:2: extends: no such file 'paper/nothere\.yaml'"):
        sc.load(missing)


def docs_example() -> str:
    """The user-controller scenario of docs/controllers.md, as written there."""
    import re

    text = (sc.SCENARIO_ROOT.parent / "docs" / "controllers.md").read_text()
    blocks = [b for b in re.findall(r"```yaml\n(.*?)```", text, re.S) if "controller.pid:PositionPID" in b]
    assert len(blocks) == 1, "docs/controllers.md has one user-controller scenario"
    return blocks[0]


@pytest.mark.fmu
def test_the_docs_user_controller_example_runs_as_written(tmp_path):
    import subprocess
    import sys

    path = tmp_path / "my-pid.yaml"
    path.write_text(docs_example())
    assert "extends: paper/switching.yaml" in path.read_text()
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "cosim", "run", str(path), "--duration", "0.2", "--out", str(out)],
                          capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert proc.returncode == 0, proc.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "ok" and metrics["steps"] == 1000
    ran = yaml.safe_load((out / "scenario.yaml").read_text())
    assert ran["controller"] == {"type": "controller.pid:PositionPID", "params": {"Kp": 300.0, "Ki": 100.0, "Kd": 10.0}}
    assert ran["bench"] == sc.load(sc.SCENARIO_ROOT / "paper" / "switching.yaml").resolved()["bench"]


def test_a_lugre_bench_is_accepted_by_name_and_resolves_to_its_name(tmp_path):
    body = "name: x\nbench:\n  friction_model: lugre\n  F_c: 50\n  F_s: 100\n  sigma0: 1.0e+7\n  v_st: 0.05\n"
    s = sc.load(write(tmp_path, "lugre.yaml", body))
    assert s.bench["friction_model"] == "lugre" and sc.bench_parameters(s.bench)["friction_model"] == 1.0
    assert s.resolved()["bench"]["friction_model"] == "lugre"
    # the LuGre ranges bind only the LuGre model: a tanh bench keeps F_c = 0
    assert sc.load(write(tmp_path, "tanh.yaml", "name: x\nbench:\n  friction_model: tanh\n")).bench == {
        "friction_model": "tanh"}


def test_the_bench_shows_its_models_by_name_and_the_fmu_gets_their_codes(tmp_path):
    """scenario.bench (a notebook's view of the scenario, repr included) said flow_model 1.0 and
    friction_model 1.0 where the file said iso6358 and lugre (issue 27); a code in the file is shown
    by its name too. The FMU's Integer parameters take the codes (docs/model.md §3)."""
    s = sc.load("paper/switching")
    assert s.bench["flow_model"] == "iso6358" and s.bench["friction_model"] == "lugre"
    assert "'flow_model': 'iso6358'" in repr(s) and "'friction_model': 'lugre'" in repr(s)
    fmu = sc.bench_parameters(s.bench)
    assert fmu["flow_model"] == 1.0 and fmu["friction_model"] == 1.0 and fmu["F_c"] == s.bench["F_c"]
    assert all(isinstance(v, float) for v in fmu.values())
    coded = sc.load(write(tmp_path, "coded.yaml", "name: c\nbench:\n  flow_model: 0\n  friction_model: 0\n"))
    assert coded.bench == {"flow_model": "polynomial", "friction_model": "tanh"}
    assert sc.bench_parameters(coded.bench) == {"flow_model": 0.0, "friction_model": 0.0}
    again = s.model_copy(update={"bench": {"friction_model": "tanh"}})  # merged, validated, by name again
    assert again.bench["friction_model"] == "tanh" and again.bench["flow_model"] == "iso6358"
