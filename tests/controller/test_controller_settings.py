"""One table of the controller's and the sensing chain's signs and ranges (controller/settings.py):
the scenario schema, the factory and the controller FMU's variable table all refuse what it refuses."""

from __future__ import annotations

import pytest

from controller import settings
from controller.factory import make_controller, make_sensing
from controller.fmus import paper_reference, sliding_mode_controller
from controller.reference import LOAD_PARAMETERS
from cosim import scenario as sc

TS = 2e-4
ROWS = [(row, "controller") for row in settings.LAW_SETTINGS] + [(row, "sensing") for row in settings.SENSING_SETTINGS]


@pytest.mark.parametrize("row, section", ROWS, ids=[row.name for row, _ in ROWS])
def test_the_schema_the_factory_and_the_fmu_refuse_what_the_row_refuses(row, section):
    refused = row.minimum if row.open_minimum else row.minimum - 1.0
    allowed = row.value if row.value > row.minimum else row.minimum + 1.0
    with pytest.raises(sc.ScenarioError, match=f"{section}.{row.name}: must be {'>' if row.open_minimum else '>='} 0"):
        sc.from_data({"name": "x", section: {row.name: refused}})
    sc.from_data({"name": "x", section: {row.name: allowed}})
    build = (lambda v: make_controller({"type": "continuous", row.name: v}, None, TS, 0)) if section == "controller" \
        else (lambda v: make_sensing({row.name: v}, TS, 0))
    with pytest.raises(ValueError, match=f"^{section}.{row.name} must be finite and"):
        build(refused)
    build(allowed)
    v = sliding_mode_controller().variable(row.name)
    assert (v.minimum, v.maximum, v.open_minimum, v.start, v.unit) == \
        (row.minimum, row.maximum, row.open_minimum, row.value, row.unit)


@pytest.mark.parametrize("name", list(settings.CHOICES))
def test_the_choices_are_the_schemas_and_the_factorys(name):
    section = "controller" if name in ("type", "delay_samples") else "sensing"
    for value in settings.CHOICES[name]:
        if name == "type":
            make_controller({"type": value}, None, TS, 0)
        elif section == "controller":
            make_controller({"type": "switching", name: value}, None, TS, 0)
        else:
            make_sensing({name: value}, TS, 0)
        sc.from_data({"name": "x", section: {name: value}})
    with pytest.raises(sc.ScenarioError):
        sc.from_data({"name": "x", section: {name: 7}})


def test_the_load_defaults_are_the_scenarios_and_the_reference_fmus():
    load = sc.LoadConfig()
    assert (load.amplitude, load.frequency, load.phase, load.offset) == tuple(p.value for p in LOAD_PARAMETERS)
    fmu = paper_reference()
    for p in LOAD_PARAMETERS:
        v = fmu.variable(p.name)
        assert (v.start, v.unit, v.minimum) == (p.value, p.unit, p.minimum)
    with pytest.raises(sc.ScenarioError, match=r"load\.frequency: must be >= 0"):
        sc.from_data({"name": "x", "load": {"frequency": -0.1}})
