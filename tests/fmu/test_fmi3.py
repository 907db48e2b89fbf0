"""The FMI 3.0 archives (build/fmus/fmi3, fmu_plant.fmi3 and fmu_plant/c/fmi3_wrapper.c): FMPy's
checker and simulator accept them, they compute the FMI 2.0 archives' bits, they carry the FMI 2.0
archives' units, ranges and types, and the one core's state machine, value checks and FMU-state
validation answer through the FMI 3.0 entry points."""

from __future__ import annotations

import ctypes
import os
import shutil
import subprocess
import zipfile
from ctypes import byref, c_bool, c_double, c_int, c_int64, c_size_t, c_uint32, c_void_p
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Model, FMU3Slave, fmi3LogMessageCallback
from fmpy.validation import validate_fmu

from cosim.fmus import RECIPES
from fmu_plant import build, platforms

from .fmi import unzipped

pytestmark = pytest.mark.fmu
NAMES = ("ElectropneumaticBench", "LoadForcePID", "PaperReference", "SlidingModeController")
H = 2e-4


@pytest.mark.parametrize("name", NAMES)
def test_fmpy_validates_each_fmi3_archive(fmus3, name):
    assert read_model_description(str(fmus3[name])).fmiVersion == "3.0"
    assert validate_fmu(str(fmus3[name])) == []


@pytest.mark.parametrize("name", NAMES)
def test_each_fmi3_archive_carries_both_platforms_and_its_sources(fmus3, name):
    with zipfile.ZipFile(fmus3[name]) as zf:
        files = set(zf.namelist())
    assert f"binaries/x86_64-linux/{name}.so" in files
    assert f"binaries/x86_64-windows/{name}.dll" in files or not any(f.endswith(".dll") for f in files)
    assert {"sources/fmi3_wrapper.c", "sources/fmi2_wrapper_core.h", "sources/buildDescription.xml",
            "documentation/index.html"} <= files


@pytest.mark.parametrize("name", NAMES)
def test_fmpy_simulates_each_fmi3_archive_as_co_simulation(fmus3, fmus, name):
    """simulate_fmu on the FMI 3.0 archive gives the FMI 2.0 archive's result, bit for bit."""
    three = simulate_fmu(str(fmus3[name]), fmi_type="CoSimulation", stop_time=0.05, output_interval=H)
    two = simulate_fmu(str(fmus[name]), fmi_type="CoSimulation", stop_time=0.05, output_interval=H)
    assert len(three) == 251
    assert three.dtype.names == two.dtype.names
    for column in two.dtype.names:
        assert np.array_equal(three[column], two[column]), column


def test_fmpy_simulates_the_fmi3_bench_as_model_exchange_with_cvode(fmus3, fmus):
    """The bench's Model Exchange through FMPy's CVode: the same trajectory as the FMI 2.0 archive's,
    and the Co-Simulation's RK4 one within 1 % (FMPy samples the two interfaces a little apart)."""
    kw = {"fmi_type": "ModelExchange", "solver": "CVode", "stop_time": 0.05, "output_interval": H,
          "start_values": {"u": 2.0}}
    three = simulate_fmu(str(fmus3["ElectropneumaticBench"]), **kw)
    two = simulate_fmu(str(fmus["ElectropneumaticBench"]), **kw)
    cs = simulate_fmu(str(fmus3["ElectropneumaticBench"]), fmi_type="CoSimulation", stop_time=0.05,
                      output_interval=H, start_values={"u": 2.0})
    assert len(three) == len(cs)
    assert abs(three["y"][-1]) > 1e-4  # it moved
    for column in ("y", "v", "p_P"):
        assert np.array_equal(three[column], two[column]), column
        scale = np.max(np.abs(cs[column]))
        assert np.max(np.abs(three[column] - cs[column])) < 1e-2 * scale, column


# ----------------------------------------------------------------------------------------------
# The same bits as FMI 2.0, driven through FMPy's low-level classes
# ----------------------------------------------------------------------------------------------


class Pair:
    """One FMU's FMI 2.0 and FMI 3.0 archives instantiated side by side, with the FMI 3.0 log kept."""

    def __init__(self, fmu2, fmu3, name: str) -> None:
        self.md2 = read_model_description(str(fmu2))
        self.md3 = read_model_description(str(fmu3))
        self.log: list[tuple[int, str]] = []
        self.two = FMU2Slave(guid=self.md2.guid, unzipDirectory=str(unzipped(fmu2)),
                             modelIdentifier=name, instanceName="two")
        self.two.instantiate()
        self.three = FMU3Slave(guid=self.md3.guid, unzipDirectory=str(unzipped(fmu3)),
                               modelIdentifier=name, instanceName="three")
        self.three.instantiate(logMessage=lambda env, status, category, message:
                               self.log.append((status, message.decode())))
        self.vars2 = {v.name: v for v in self.md2.modelVariables}
        self.vars3 = {v.name: v for v in self.md3.modelVariables}

    def set(self, name: str, value) -> None:
        v2, v3 = self.vars2[name], self.vars3[name]
        if v2.type == "Real":
            self.two.setReal([v2.valueReference], [value])
            self.three.setFloat64([v3.valueReference], [value])
        else:
            self.two.setInteger([v2.valueReference], [value])
            (self.three.setInt64 if v3.type == "Enumeration" else self.three.setInt32)([v3.valueReference], [value])

    def free(self) -> None:
        for fmu in (self.two, self.three):
            fmu.terminate()
            fmu.freeInstance()


#: Per FMU: its integer parameters to set (an Int32, an Enumeration where it has one) and its inputs.
SETTINGS = {
    "ElectropneumaticBench": {"F_c": 20.0, "F_s": 30.0, "friction_model": 1, "flow_model": 0},
    "LoadForcePID": {},
    "PaperReference": {},
    "SlidingModeController": {"type": 3, "sensing": 0, "order": 3, "seed": 7},
}


def varied(k: int, i: int, rng: np.random.Generator) -> float:
    """A command that sweeps, steps and jitters: sines of two frequencies, a square wave, noise."""
    t = k * H
    return (3.0 * np.sin(2 * np.pi * (1.3 + i) * t) + 1.5 * np.sign(np.sin(2 * np.pi * 7.0 * t + i))
            + 0.5 * rng.standard_normal())


@pytest.mark.parametrize("name", NAMES)
def test_fmi3_gives_the_fmi2_outputs_bit_for_bit(fmus, fmus3, name):
    """3000 steps of a varied command into both archives: every Float64 value equal to the FMI 2.0
    Real of the same name, bit for bit, at every step (the bench's 59 variables, states and
    derivatives included)."""
    pair = Pair(fmus[name], fmus3[name], name)
    real = [v.name for v in pair.md2.modelVariables if v.type == "Real"]
    vr2 = [pair.vars2[n].valueReference for n in real]
    vr3 = [pair.vars3[n].valueReference for n in real]
    inputs = [v.name for v in pair.md2.modelVariables if v.causality == "input"]
    scale = {n: (1e4 if n.startswith("p_") else 0.01) if name == "SlidingModeController" else 1.0 for n in inputs}
    pair.two.setupExperiment(startTime=0.0)
    pair.three.enterInitializationMode(startTime=0.0)
    pair.two.enterInitializationMode()
    for key, value in SETTINGS[name].items():
        pair.set(key, value)
    pair.two.exitInitializationMode()
    pair.three.exitInitializationMode()
    rng = np.random.default_rng(30)
    differing = []
    try:
        for k in range(3000):
            for i, n in enumerate(inputs):
                value = scale[n] * varied(k, i, rng) + (1e5 if n.startswith("p_") else 0.0)
                pair.set(n, value)
            pair.two.doStep(k * H, H)
            pair.three.doStep(k * H, H)
            a = np.array(pair.two.getReal(vr2))
            b = np.array(pair.three.getFloat64(vr3))
            if not np.array_equal(a.view(np.uint64), b.view(np.uint64)):
                differing.append((k, [n for n, x, y in zip(real, a, b, strict=True) if x != y]))
        time = pair.three.getFloat64([pair.vars3["time"].valueReference])[0]
    finally:
        pair.free()
    assert differing == []
    assert time == pytest.approx(3000 * H, rel=1e-12)
    assert pair.log == [] or all(status <= 1 for status, _ in pair.log)


def test_fmi3_directional_derivatives_are_the_fmi2_ones(fmus, fmus3):
    pair = Pair(fmus["ElectropneumaticBench"], fmus3["ElectropneumaticBench"], "ElectropneumaticBench")
    try:
        pair.two.setupExperiment(startTime=0.0)
        pair.two.enterInitializationMode()
        pair.three.enterInitializationMode(startTime=0.0)
        pair.two.exitInitializationMode()
        pair.three.exitInitializationMode()
        for fmu, set_ in ((pair.two, pair.two.setReal), (pair.three, pair.three.setFloat64)):
            set_([0], [4.0])
            fmu.doStep(0.0, 0.01)
        unknowns = [pair.vars2[n].valueReference for n in ("y", "v", "a", "p_P", "F_ext")]
        knowns = [pair.vars2["u"].valueReference, pair.vars2["p_P"].valueReference]
        two = pair.two.getDirectionalDerivative(unknowns, knowns, [1.0, 0.5])
        three = pair.three.getDirectionalDerivative(unknowns, knowns, [1.0, 0.5])
    finally:
        pair.free()
    assert any(x != 0.0 for x in two)
    assert np.array_equal(np.array(two).view(np.uint64), np.array(three).view(np.uint64))


# ----------------------------------------------------------------------------------------------
# The model description: what the FMI 2.0 one says, in FMI 3.0's words
# ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", NAMES)
def test_fmi3_description_keeps_the_fmi2_units_ranges_and_types(fmus, fmus3, name):
    md2, md3 = read_model_description(str(fmus[name])), read_model_description(str(fmus3[name]))
    assert md3.guid != md2.guid  # each archive has its own token
    vars3 = {v.name: v for v in md3.modelVariables}
    assert vars3.pop("time").causality == "independent"
    refs = [v.valueReference for v in md3.modelVariables]
    assert len(refs) == len(set(refs))  # unique across types
    types = {"Real": "Float64", "Integer": "Int32", "Enumeration": "Enumeration"}
    for v2 in md2.modelVariables:
        v3 = vars3[v2.name]
        assert v3.type == types[v2.type], v2.name
        for attr in ("causality", "variability", "initial", "description", "unit", "displayUnit", "min", "max",
                     "nominal", "start"):
            assert getattr(v3, attr) == getattr(v2, attr), (v2.name, attr)
        if v2.declaredType is not None:
            items2 = [(i.name, i.value) for i in v2.declaredType.items]
            assert [(i.name, i.value) for i in v3.declaredType.items] == items2
        if v2.derivative is not None:
            assert v3.derivative.name == v2.derivative.name
    units2 = {u.name: (u.baseUnit, [(d.name, d.factor) for d in u.displayUnits]) for u in md2.unitDefinitions}
    units3 = {u.name: (u.baseUnit, [(d.name, d.factor) for d in u.displayUnits]) for u in md3.unitDefinitions}
    exponents = ("kg", "m", "s", "A", "K", "mol", "cd", "rad", "factor", "offset")

    def base(b):
        return tuple(getattr(b, e, None) for e in exponents)

    assert {k: (base(b), d) for k, (b, d) in units3.items() if k in units2} == {
        k: (base(b), d) for k, (b, d) in units2.items()}
    names = {"outputs": md2.outputs, "derivatives": md2.derivatives, "initialUnknowns": md2.initialUnknowns}
    for key, unknowns2 in names.items():
        unknowns3 = getattr(md3, key)
        assert [u.variable.name for u in unknowns3] == [u.variable.name for u in unknowns2], key
        assert [sorted(d.name for d in u.dependencies) for u in unknowns3] == [
            sorted(d.name for d in u.dependencies) for u in unknowns2], key
    assert (md3.modelExchange is not None) == (md2.modelExchange is not None)
    page = zipfile.ZipFile(fmus3[name]).read("documentation/index.html").decode()
    assert "FMI 3.0" in page and "FMI 2.0 Co-Simulation" not in page


# ----------------------------------------------------------------------------------------------
# The core's refusals through the FMI 3.0 entry points
# ----------------------------------------------------------------------------------------------


def raw(lib, name: str, restype=c_int):
    """The function ``name`` of the FMU's library without FMPy's argument types and checks."""
    f = lib._FuncPtr((name, lib))
    f.restype = restype
    return f


def _slave(fmu, name, log):
    md = read_model_description(str(fmu))
    slave = FMU3Slave(guid=md.guid, unzipDirectory=str(unzipped(fmu)), modelIdentifier=name, instanceName="x")
    slave.instantiate(logMessage=lambda env, status, category, message: log.append((status, message.decode())))
    return slave, {v.name: v.valueReference for v in md.modelVariables}


def test_fmi3_instantiation_is_refused_for_what_the_archive_does_not_offer(fmus3, fmus):
    """Model Exchange of a Co-Simulation-only archive, Scheduled Execution, event mode and a wrong
    (or the FMI 2.0 archive's) token: no instance, one logged line saying why."""
    log: list[tuple[int, str]] = []
    callback = fmi3LogMessageCallback(lambda env, status, category, message: log.append((status, message.decode())))
    fmu = fmus3["LoadForcePID"]
    md = read_model_description(str(fmu))
    model = FMU3Model(guid=md.guid, unzipDirectory=str(unzipped(fmu)), modelIdentifier="LoadForcePID",
                      instanceName="x")
    lib = model.dll
    me, cs, se = (raw(lib, f"fmi3Instantiate{kind}", c_void_p)
                  for kind in ("ModelExchange", "CoSimulation", "ScheduledExecution"))
    token = md.guid.encode()
    assert not me(b"x", token, b"", 0, 0, None, callback)
    assert log[-1] == (3, "fmi3InstantiateModelExchange: LoadForcePID supports Co-Simulation only.")
    assert not se(b"x", token, b"", 0, 0, None, callback, None, None, None)
    assert "does not offer Scheduled Execution" in log[-1][1]
    assert not cs(b"x", token, b"", 0, 0, 1, 0, None, c_size_t(0), None, callback, None)
    assert "has no event mode" in log[-1][1]
    fmi2_guid = read_model_description(str(fmus["LoadForcePID"])).guid.encode()
    assert not cs(b"x", fmi2_guid, b"", 0, 0, 0, 0, None, c_size_t(0), None, callback, None)
    assert log[-1][1].startswith("fmi3InstantiateCoSimulation: wrong GUID")
    instance = cs(b"x", token, b"", 0, 0, 0, 0, None, c_size_t(0), None, callback, None)
    assert instance
    raw(lib, "fmi3FreeInstance", None)(c_void_p(instance))
    bench = fmus3["ElectropneumaticBench"]
    md = read_model_description(str(bench))
    model = FMU3Model(guid=md.guid, unzipDirectory=str(unzipped(bench)), modelIdentifier="ElectropneumaticBench",
                      instanceName="me")
    model.instantiate()  # the bench offers Model Exchange
    model.freeInstance()


def test_fmi3_calls_in_the_wrong_state_are_refused_and_named(fmus3):
    log: list[tuple[int, str]] = []
    slave, vr = _slave(fmus3["ElectropneumaticBench"], "ElectropneumaticBench", log)
    inst = c_void_p(slave.component)
    do_step, set_float64, set_int64, update, configure = (raw(slave.dll, f) for f in (
        "fmi3DoStep", "fmi3SetFloat64", "fmi3SetInt64", "fmi3UpdateDiscreteStates", "fmi3EnterConfigurationMode"))
    flag, last = c_bool(), c_double()
    try:
        assert do_step(inst, c_double(0.0), c_double(H), 1, byref(flag), byref(flag), byref(flag),
                              byref(last)) == 3
        assert log[-1] == (3, "fmi3DoStep must not be called in state instantiated.")
        slave.enterInitializationMode(startTime=0.0)
        slave.exitInitializationMode()
        values = (c_double * 1)(1.0)
        refs = (c_uint32 * 1)(vr["M"])
        assert set_float64(inst, refs, c_size_t(1), values, c_size_t(1)) == 3
        assert log[-1][1] == "fmi3SetFloat64: M is a fixed parameter and cannot be set after initialisation."
        refs[0] = vr["u"]
        assert set_float64(inst, refs, c_size_t(1), values, c_size_t(2)) == 3
        assert "1 value references" in log[-1][1]
        values[0] = float("nan")
        assert set_float64(inst, refs, c_size_t(1), values, c_size_t(1)) == 3
        assert log[-1][1] == "fmi3SetFloat64: refused the non-finite value nan for u."
        values[0] = 1e3
        assert set_float64(inst, refs, c_size_t(1), values, c_size_t(1)) == 3
        assert log[-1][1].startswith("fmi3SetFloat64: u = 1000 V is outside its range")
        refs[0] = vr["time"]
        assert set_float64(inst, refs, c_size_t(1), values, c_size_t(1)) == 3
        assert "time is the independent variable" in log[-1][1]
        ints = (c_int64 * 1)(1)
        refs[0] = vr["flow_model"]
        assert set_int64(inst, refs, c_size_t(1), ints, c_size_t(1)) == 3  # an Int32, not an Enumeration
        assert log[-1][1] == f"fmi3SetInt64: unknown Enumeration value reference {vr['flow_model']}."
        assert update(inst, *(byref(flag) for _ in range(5)), byref(last)) == 3
        assert "belongs to Model Exchange; this instance is Co-Simulation" in log[-1][1]
        assert configure(inst) == 3
        assert "no structural parameters" in log[-1][1]
        slave.doStep(0.0, H)
        assert slave.getFloat64([vr["time"]]) == [H]
        slave.terminate()
        assert do_step(inst, c_double(H), c_double(H), 1, byref(flag), byref(flag), byref(flag),
                              byref(last)) == 3
        assert log[-1] == (3, "fmi3DoStep must not be called in state terminated.")
    finally:
        slave.freeInstance()
    assert all("fmi2" not in message for _, message in log)


def test_fmi3_enumerations_are_int64_and_range_checked(fmus3):
    log: list[tuple[int, str]] = []
    slave, vr = _slave(fmus3["SlidingModeController"], "SlidingModeController", log)
    try:
        assert slave.getInt64([vr["type"], vr["sensing"]]) == [2, 1]
        assert slave.getInt32([vr["order"]]) == [2]
        slave.setInt64([vr["type"]], [3])
        assert slave.getInt64([vr["type"]]) == [3]
        with pytest.raises(Exception, match="fmi3SetInt64"):
            slave.setInt64([vr["type"]], [9])
        assert log[-1][1] == "fmi3SetInt64: type = 9 is outside its allowed range 0..3."
        with pytest.raises(Exception, match="fmi3SetInt64"):
            slave.setInt64([vr["type"]], [2**40])
        with pytest.raises(Exception, match="fmi3GetInt32"):
            slave.getInt32([vr["type"]])
    finally:
        slave.freeInstance()


def test_fmi3_fmu_state_round_trip_and_the_core_validation(fmus3, fmus):
    """Get, serialize, deserialize and set an FMU state: the run continues with the same bits; a
    corrupted state, a short one and the FMI 2.0 archive's state are refused with the core's reasons."""
    log: list[tuple[int, str]] = []
    slave, vr = _slave(fmus3["ElectropneumaticBench"], "ElectropneumaticBench", log)
    outputs = [vr[n] for n in ("y", "v", "p_P", "time")]
    try:
        slave.enterInitializationMode(startTime=0.0)
        slave.exitInitializationMode()
        slave.setFloat64([vr["u"]], [3.0])
        for k in range(50):
            slave.doStep(k * H, H)
        state = slave.getFMUState()
        data = slave.serializeFMUState(state)
        for k in range(50, 100):
            slave.doStep(k * H, H)
        first = slave.getFloat64(outputs)
        restored = slave.deserializeFMUState(data)
        slave.setFMUState(restored)
        assert slave.getFloat64([vr["time"]]) == pytest.approx([50 * H])
        for k in range(50, 100):
            slave.doStep(k * H, H)
        assert slave.getFloat64(outputs) == first
        bad = bytearray(data)
        bad[20] ^= 0x40  # inside the GUID
        with pytest.raises(Exception, match="fmi3DeserializeFMUState"):
            slave.deserializeFMUState(bytes(bad))
        assert "the FMU state is not one of this FMU: its GUID is" in log[-1][1]
        with pytest.raises(Exception, match="fmi3DeserializeFMUState"):
            slave.deserializeFMUState(data[:-1])
        assert "bytes given" in log[-1][1]
        two = FMU2Slave(guid=read_model_description(str(fmus["ElectropneumaticBench"])).guid,
                        unzipDirectory=str(unzipped(fmus["ElectropneumaticBench"])),
                        modelIdentifier="ElectropneumaticBench", instanceName="two")
        two.instantiate()
        try:
            fmi2_state = two.serializeFMUstate(two.getFMUstate())
        finally:
            two.freeInstance()
        with pytest.raises(Exception, match="fmi3DeserializeFMUState"):
            slave.deserializeFMUState(fmi2_state)
        slave.freeFMUState(state)
        slave.freeFMUState(restored)
    finally:
        slave.freeInstance()


@pytest.mark.parametrize("name", NAMES)
def test_fmi3_binaries_export_the_fmi3_api_only_and_the_cache_key_covers_the_sources(fmus3, fmus, name, tmp_path):
    """The FMI 2.0 functions are the FMI 3.0 layer's static ones: not exported by the .so or the
    DLL; every shipped source that is not generated is part of the FMI 3.0 build's cache key,
    which is not the FMI 2.0 build's."""
    with zipfile.ZipFile(fmus3[name]) as zf:
        shipped = {Path(n).name for n in zf.namelist() if n.startswith("sources/")}
        (tmp_path / f"{name}.so").write_bytes(zf.read(f"binaries/x86_64-linux/{name}.so"))
        dll = f"binaries/x86_64-windows/{name}.dll"
        if dll in zf.namelist():
            (tmp_path / f"{name}.dll").write_bytes(zf.read(dll))
            exports = platforms.pe_tables(tmp_path / f"{name}.dll").exports
            assert len(exports) == 75 and all(e.startswith("fmi3") for e in exports)
    lib = ctypes.CDLL(str(tmp_path / f"{name}.so"))
    assert lib.fmi3DoStep and lib.fmi3InstantiateModelExchange
    for hidden in ("fmi2GetReal", "fmi2Instantiate", "fmi2DoStep"):
        with pytest.raises(AttributeError):
            getattr(lib, hidden)
    generated = {"model_config.h", "fmi3_config.h", "buildDescription.xml", "smc_state.h", "smc_constants.h",
                 f"{name}_equations.c", f"{name}_equations.h"}
    keyed = {f.name for f in build.source_files(RECIPES[name], 3)}
    assert shipped - generated <= keyed
    assert "fmi3_wrapper.c" in keyed and "fmi3_wrapper.c" not in {f.name for f in build.source_files(RECIPES[name])}
    cc = build.find_compiler()
    assert build.content_hash(RECIPES[name], cc, 3) != build.content_hash(RECIPES[name], cc)


# ----------------------------------------------------------------------------------------------
# An independent FMI 3.0 importer: the Reference FMUs' fmusim (tools/build-fmusim.sh)
# ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("name", "interface"), [
    ("ElectropneumaticBench", "cs"), ("ElectropneumaticBench", "me"), ("LoadForcePID", "cs"),
    ("PaperReference", "cs"), ("SlidingModeController", "cs"),
])
def test_fmusim_accepts_and_runs_each_fmi3_archive(fmus3, fmus, tmp_path, name, interface):
    """fmusim (Reference FMUs v0.0.38) validates each FMI 3.0 archive's modelDescription.xml against
    its FMI 3.0 schema and checks its variables and ModelStructure, then simulates it: Co-Simulation
    gives FMPy's FMI 2.0 results to fmusim's 16 printed digits, the bench's Model Exchange with
    fmusim's CVode (tolerance 1e-9) the Co-Simulation's RK4 trajectory within 1e-5, and nothing is
    logged at warning or above."""
    fmusim = os.environ.get("FMUSIM") or shutil.which("fmusim")
    if not fmusim:
        pytest.skip("fmusim is not installed ($FMUSIM or fmusim on PATH); tools/build-fmusim.sh builds it from "
                    "the Reference FMUs' sources")
    start = {"ElectropneumaticBench": {"u": 2.0}, "LoadForcePID": {"F_ref": 100.0},
             "SlidingModeController": {"y_ref": 0.01, "dy_ref": 0.02}}.get(name, {})
    out = tmp_path / "out.csv"
    args = [fmusim, "--interface-type", interface, "--stop-time", "0.05", "--output-interval", str(H),
            "--log-level", "warning", "--output-file", str(out)]
    if interface == "me":
        args += ["--solver", "cvode", "--tolerance", "1e-9"]
    for key, value in start.items():
        args += ["--start-value", key, repr(value)]
    proc = subprocess.run([*args, str(fmus3[name])], capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode == 0, (proc.stdout + proc.stderr)[-2000:]
    assert proc.stdout.strip() == "" and proc.stderr.strip() == ""
    theirs = np.genfromtxt(out, delimiter=",", names=True)
    ours = simulate_fmu(str(fmus[name]), fmi_type="CoSimulation", stop_time=0.05, output_interval=H,
                        start_values=start)
    assert len(theirs) == len(ours) == 251
    assert theirs.dtype.names == ours.dtype.names
    nonzero = False
    for column in ours.dtype.names[1:]:
        scale = max(np.max(np.abs(ours[column])), 1e-300)
        error = np.max(np.abs(theirs[column] - ours[column])) / scale
        assert error < (1e-5 if interface == "me" else 1e-15), column
        nonzero |= bool(np.any(ours[column] != 0.0))
    assert nonzero
