"""The FMI 2.0 behaviour of the wrapper: FMU state, instances, refusals, errors, warnings."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from .fmi import Instance

pytestmark = pytest.mark.fmu
H = 2e-4
BENCH_OUTPUTS = ("y", "v", "a", "p_P", "p_N", "p_P_load", "p_N_load", "F_ext")
PAPER = {"phi_scale": 1.15, "psi_scale": 0.95, "F_c": 50.0, "tau_valve": 1.5e-3}


def command(k: int) -> dict[str, float]:
    """A deterministic command sequence that exercises the valves in both directions."""
    t = k * H
    return {"u": 4.0 * math.sin(31.0 * t) + 0.5, "u_load": -2.0 * math.cos(17.0 * t)}


def run(inst: Instance, k0: int, n: int) -> np.ndarray:
    rows = []
    for k in range(k0, k0 + n):
        inst.set(**command(k))
        inst.step(H)
        rows.append(inst.get(*BENCH_OUTPUTS))
    return np.array(rows)


def test_get_set_fmu_state_continues_bit_for_bit(bench_fmu):
    inst = Instance(bench_fmu, params=PAPER)
    run(inst, 0, 300)
    saved = inst.fmu.getFMUstate()
    reference = run(inst, 300, 400)
    inst.fmu.setFMUstate(saved)
    inst.k = 300
    replay = run(inst, 300, 400)
    inst.fmu.freeFMUstate(saved)
    inst.free()
    assert np.array_equal(replay, reference)


def test_serialized_state_continues_bit_for_bit_in_another_instance(bench_fmu):
    first = Instance(bench_fmu, "first", params=PAPER)
    run(first, 0, 300)
    state = first.fmu.getFMUstate()
    blob = first.fmu.serializeFMUstate(state)
    first.fmu.freeFMUstate(state)
    reference = run(first, 300, 400)
    second = Instance(bench_fmu, "second")
    restored = second.fmu.deSerializeFMUstate(blob)
    second.fmu.setFMUstate(restored)
    second.fmu.freeFMUstate(restored)
    second.k = 300
    second.h = H
    replay = run(second, 300, 400)
    assert np.array_equal(replay, reference)
    # a corrupted header is refused with a logged reason
    bad = bytearray(blob)
    bad[8] ^= 0xFF  # the version field
    with pytest.raises(FMICallException):
        second.fmu.deSerializeFMUstate(bytes(bad))
    assert any("not one of this FMU: version 253" in m and "expected version 2" in m for m in second.errors())
    first.free()
    second.free()


def test_two_instances_with_different_parameters_do_not_interfere(bench_fmu):
    params_a, params_b = PAPER, {"M": 5.0, "flow_model": 0}
    solo_a = Instance(bench_fmu, "solo_a", params=params_a)
    ref_a = run(solo_a, 0, 300)
    solo_a.free()
    solo_b = Instance(bench_fmu, "solo_b", params=params_b)
    ref_b = run(solo_b, 0, 300)
    solo_b.free()
    a = Instance(bench_fmu, "a", params=params_a)
    b = Instance(bench_fmu, "b", params=params_b)
    rows_a, rows_b = [], []
    for k in range(300):
        rows_a.append(run(a, k, 1)[0])
        rows_b.append(run(b, k, 1)[0])
    assert np.array_equal(np.array(rows_a), ref_a)
    assert np.array_equal(np.array(rows_b), ref_b)
    assert not np.array_equal(ref_a, ref_b)
    a.free()
    b.free()


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_non_finite_input_is_refused_with_a_message(bench_fmu, pid_fmu, bad):
    for fmu, name in ((bench_fmu, "u_load"), (pid_fmu, "F_meas")):
        inst = Instance(fmu)
        before = inst.get(name)
        with pytest.raises(FMICallException) as err:
            inst.set(**{name: bad})
        assert err.value.status == 3
        assert any(name in m and "non-finite" in m for m in inst.errors())
        assert np.array_equal(inst.get(name), before)
        inst.free()


def test_fixed_parameter_after_initialisation_is_refused(bench_fmu):
    inst = Instance(bench_fmu)
    with pytest.raises(FMICallException):
        inst.set(M=2.0)
    assert any("M is a fixed parameter" in m for m in inst.errors())
    with pytest.raises(FMICallException):
        inst.set(flow_model=0)
    inst.free()


def test_flow_model_outside_its_values_is_refused(bench_fmu):
    inst = Instance(bench_fmu, initialize=False)
    with pytest.raises(FMICallException):
        inst.set(flow_model=2)
    assert any("flow_model = 2" in m for m in inst.errors())
    inst.free()


def test_communication_point_mismatch_is_refused(bench_fmu):
    inst = Instance(bench_fmu)
    inst.step(H)
    with pytest.raises(FMICallException):
        inst.fmu.doStep(currentCommunicationPoint=H + 2e-6 * H, communicationStepSize=H)
    msg = inst.errors()[-1]
    assert "currentCommunicationPoint" in msg and repr(H + 2e-6 * H) in msg and repr(H) in msg
    inst.fmu.doStep(currentCommunicationPoint=H + 0.5e-6 * H, communicationStepSize=H)  # inside the tolerance
    inst.free()


def test_non_finite_step_is_an_error_and_keeps_the_previous_state(bench_fmu):
    """A mass of 1e-300 kg makes the first substep's acceleration overflow to a non-finite state."""
    inst = Instance(bench_fmu, params={"M": 1e-300, "h_max": 1.0, "p_P_start": 6e5})
    before = inst.get(*BENCH_OUTPUTS)
    assert np.all(np.isfinite(before))
    with pytest.raises(FMICallException) as err:
        inst.step(1e-3)
    assert err.value.status == 3
    assert any(m.startswith("model validity left: the state") and "non-finite" in m for m in inst.errors())
    after = inst.get(*BENCH_OUTPUTS)
    assert np.array_equal(after, before)
    inst.free()


def test_huge_step_with_tiny_mass_is_an_error_with_finite_outputs(bench_fmu):
    inst = Instance(bench_fmu, params={"M": 1e-6, "h_max": 1.0, "y_start": 0.05})
    inst.set(u=10.0)
    before = inst.get(*BENCH_OUTPUTS)
    with pytest.raises(FMICallException):
        for _ in range(50):
            inst.step(0.1)
    after = inst.get(*BENCH_OUTPUTS)
    assert np.all(np.isfinite(after))
    assert inst.errors()
    assert not np.array_equal(after, before) or inst.k == 0
    inst.free()


def test_leaving_the_operating_domain_warns_once_per_variable_and_side(bench_fmu):
    inst = Instance(bench_fmu, params={"flow_model": 1})
    inst.set(u=10.0, u_load=-10.0)  # both actuators push towards +y, into the end stop
    start = inst.fmu.getFMUstate()
    outside = 0
    for _ in range(5000):
        inst.step(H)
        outside += inst.get("y")[0] > 0.072
    assert outside > 1000  # many steps pressed into the stop, outside |y| <= 72 mm
    first = inst.warnings()
    inst.fmu.setFMUstate(start)  # going back in time does not repeat the warnings of this instance
    inst.k = 0
    for _ in range(2000):
        inst.step(H)
    inst.fmu.freeFMUstate(start)
    warnings = inst.warnings()
    assert warnings == first
    assert any(m.startswith("operating domain left: y = ") and " m > 0.072 at t = " in m for m in warnings)
    sides = [(m.split(" = ")[0], " > " in m) for m in warnings]
    assert len(sides) == len(set(sides))  # each variable and side once
    assert all(category == "logStatusWarning" for status, category, _ in inst.log if status == 1)
    inst.free()


def test_wrong_state_calls_are_refused(bench_fmu):
    inst = Instance(bench_fmu, initialize=False)
    with pytest.raises(FMICallException):
        inst.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=H)
    assert any("fmi2DoStep must not be called in state instantiated" in m for m in inst.errors())
    inst.fmu.enterInitializationMode()
    inst.fmu.exitInitializationMode()
    inst.fmu.terminate()
    with pytest.raises(FMICallException):
        inst.step(H)
    inst.fmu.reset()
    inst.fmu.enterInitializationMode()
    inst.fmu.exitInitializationMode()
    inst.k = 0
    inst.step(H)
    inst.free()


def test_reset_restores_defaults(bench_fmu):
    inst = Instance(bench_fmu, params={"M": 7.0})
    inst.set(u=2.0)
    inst.step(H)
    inst.fmu.reset()
    assert inst.get("M", "u").tolist() == [3.4, 0.0]
    inst.free()


def test_co_simulation_directional_derivative_matches_the_model_structure(bench_fmu):
    """The bench's outputs do not depend directly on its inputs (ModelStructure): d/du is 0."""
    inst = Instance(bench_fmu, params=PAPER)
    run(inst, 0, 50)
    outputs = [inst.vr[n] for n in BENCH_OUTPUTS]
    assert inst.fmu.getDirectionalDerivative(outputs, [inst.vr["u"], inst.vr["u_load"]], [1.0, 1.0]) == [0.0] * 8
    dp_P = inst.fmu.getDirectionalDerivative([inst.vr["a"]], [inst.vr["p_P"]], [1.0])[0]
    assert dp_P == pytest.approx(0.0045 / 3.4, rel=1e-12)  # a = (S*(p_P - p_N) - ...)/M
    inst.free()


@pytest.mark.parametrize("model_id", ["ElectropneumaticBench", "LoadForcePID", "PaperReference",
                                      "SlidingModeController"])
def test_every_fmu_has_the_shared_core(fmus, model_id):
    """fmu_plant/c/fmi2_wrapper_core.h serves both wrappers: each FMU accepts the log categories its
    modelDescription.xml declares, logs its reset, names what is wrong with a foreign FMU state and
    refuses NULL arrays."""
    inst = Instance(fmus[model_id])
    declared = [c.name for c in inst.md.logCategories]
    assert set(declared) == {"logStatusWarning", "logStatusError", "logEvents"}
    inst.fmu.setDebugLogging(True, declared)
    with pytest.raises(FMICallException):
        inst.fmu.setDebugLogging(True, ["logAll"])
    assert inst.errors()[-1] == 'fmi2SetDebugLogging: unknown log category "logAll".'
    state = inst.fmu.getFMUstate()
    blob = bytearray(inst.fmu.serializeFMUstate(state))
    inst.fmu.freeFMUstate(state)
    blob[8] ^= 0xFF  # the version field
    with pytest.raises(FMICallException):
        inst.fmu.deSerializeFMUstate(bytes(blob))
    assert "fmi2DeSerializeFMUstate: the FMU state is not one of this FMU: version" in inst.errors()[-1]
    with pytest.raises(FMICallException):
        inst.fmu.fmi2GetInteger(inst.fmu.component, None, 1, None)
    inst.fmu.reset()
    assert inst.log[-1] == (0, "logEvents", "Reset to the instantiated state with default values.")
    inst.free()
